"""Everything that talks to the terminal: the Typer commands, progress, JSON output and exit codes.

Exit codes, the same for every command: 0 done; 1 ran, but the goal or target was not reached within
``gait.cycles``; 2 bad input (file, syntax, validation, a posture singular at the start, an
unwritable output); 3 stopped early at a singular posture; 130 interrupted.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer

from . import __version__

EXIT_OK, EXIT_NOT_REACHED, EXIT_BAD_INPUT, EXIT_SINGULAR, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: A bug in trident (an exception nobody anticipated): EX_SOFTWARE of sysexits.h.
EXIT_INTERNAL = 70
_EXIT_OF_STATUS = {"ok": EXIT_OK, "not_reached": EXIT_NOT_REACHED, "singular": EXIT_SINGULAR,
                   "interrupted": EXIT_INTERRUPTED, "invalid_input": EXIT_BAD_INPUT, "error": EXIT_INTERNAL}

app = typer.Typer(
    name="trident",
    help="Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

ScenarioArg = Annotated[Path | None, typer.Argument(help="scenario file (.toml); default: the paper's scenario shipped with trident",
                                                    show_default=False)]
JsonOpt = Annotated[bool, typer.Option("--json", help="print one JSON object on stdout instead of the report")]
OutOpt = Annotated[Path | None, typer.Option("--out", help="recording path (default: recordings/<name>.rrd)", show_default=False)]
CyclesOpt = Annotated[int | None, typer.Option("--cycles", help="override gait.cycles (>= 1)", show_default=False)]
NoRecordOpt = Annotated[bool, typer.Option("--no-record", help="do not write a recording")]
OpenOpt = Annotated[bool, typer.Option("--open", help="open the recording in the Rerun viewer")]


class CliFailure(Exception):
    """A failure to report: a status, a one-paragraph message and an exit code."""

    def __init__(self, status: str, message: str, payload: dict | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.payload = payload or {}


def _jsonable(x: Any) -> Any:
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x


def _emit_json(obj: dict) -> None:
    sys.stdout.write(json.dumps(_jsonable(obj), indent=None) + "\n")
    sys.stdout.flush()


def _err(message: str) -> None:
    typer.echo(f"trident: {message}", err=True)


def _finish(status: str, message: str, json_mode: bool, payload: dict | None = None) -> NoReturn:
    if status not in _EXIT_OF_STATUS:  # e.g. an integrator failure: not anticipated, so reported as an error
        status, message = "error", f"internal error ({status}): {message}"
    code = _EXIT_OF_STATUS[status]
    if json_mode:
        base = {"status": status, "message": message}
        base.update(payload or {})
        _emit_json(base)
    if code != EXIT_OK:
        _err(message)
    raise typer.Exit(code)


def _guard(json_mode: bool, body: Callable[[], None], failure_payload: dict | None = None) -> None:
    """Run a command body, turning every anticipated failure into a message and an exit code."""
    from .kinematics import SingularPostureError
    from .scenario import ScenarioError

    try:
        body()
    except typer.Exit:
        raise
    except CliFailure as f:
        payload = dict(failure_payload or {})
        payload.update(f.payload)
        _finish(f.status, f.message, json_mode, payload)
    except ScenarioError as e:
        _finish("invalid_input", str(e), json_mode, failure_payload)
    except SingularPostureError as e:
        _finish("invalid_input", f"the initial posture cannot be used: {e}", json_mode, failure_payload)
    except KeyboardInterrupt:
        _finish("interrupted", "interrupted (Ctrl-C) outside the simulation, so no results or recording were kept",
                json_mode, failure_payload)
    except Exception as e:  # noqa: BLE001 - the last line of defence: no traceback for the user
        _finish("error", f"internal error, a bug in trident ({type(e).__name__}: {e}); please report it with the "
                         "scenario file", json_mode, failure_payload)


def _check_cycles(cycles: int | None) -> None:
    if cycles is not None and cycles < 1:
        raise CliFailure("invalid_input", f"--cycles {cycles}: give a whole number of cycles >= 1.")


def _load(path: Path | None, default: str, mode: str):
    from .scenario import ScenarioError, default_scenario_path, load_scenario

    sc = load_scenario(path if path is not None else default_scenario_path(default))
    if sc.mode != mode:
        where = path if path is not None else default
        raise ScenarioError(f"{where}: this is a {sc.mode} scenario (mode = \"{sc.mode}\"); run `trident {sc.mode}` "
                            f"on it, or change its mode.")
    return sc


def _recording_path(out: Path | None, name: str) -> Path:
    import re

    if out is not None:
        p = out
    else:
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "scenario"
        p = Path("recordings") / f"{safe}.rrd"
    if p.exists() and p.is_dir():
        raise CliFailure("invalid_input", f"--out {p}: is a directory; give a file path ending in .rrd.")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        probe = p.parent / f".{p.name}.probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise CliFailure("invalid_input", f"--out {p}: cannot write there ({e.strerror or e}); choose a writable "
                                          "path or pass --no-record.") from None
    return p


class _Progress:
    """A progress bar on stderr that appears only when a run lasts longer than about a second."""

    def __init__(self, enabled: bool, label: str) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label
        self.t0 = time.perf_counter()
        self.bar = None
        self.task = None

    def __call__(self, done: int, total: int, stage: str | None = None) -> None:
        """Progress ``done`` of ``total`` (cycles, or iterations of a named ``stage``)."""
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < 1.0:
                return
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            self.bar = Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                                TimeRemainingColumn(), console=Console(stderr=True), transient=True)
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total)
        desc = self.label if stage is None else f"{self.label}: {stage}"
        self.bar.update(self.task, completed=done, total=total, description=desc)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _open_viewer(path: Path) -> None:
    import subprocess

    try:
        subprocess.Popen([sys.executable, "-m", "rerun", str(path)], start_new_session=True)
    except OSError as e:
        _err(f"could not start the Rerun viewer ({e}); open {path} with `rerun {path}`")


@app.callback()
def _root() -> None:
    """Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino)."""


@app.command()
def version() -> None:
    """Print the version."""
    typer.echo(__version__)


@app.command()
def schema() -> None:
    """Print the JSON Schema of the scenario format (for editors)."""
    from .scenario import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))


# ---------------------------------------------------------------------------------------------
# analyze


def _fmt_vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"


def _kv_table(title: str):
    """A two-column (quantity, value) rich table, the shape of every report here."""
    from rich.table import Table

    t = Table(title=title, header_style="bold")
    t.add_column("quantity")
    t.add_column("value")
    return t


def _print_analysis(rep) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    d = rep.as_json()
    case = "Case 2 (u = root joint rates, eq. (8))" if rep.case == 2 else "Case 1 (u = base velocity, eq. (4))"
    con.print(f"[bold]trident analyze[/bold]  {rep.name}  —  {case}")
    t = _kv_table("Controllability and posture")
    t.add_row("LARC rank, g fields of eq. (10)", f"{rep.larc.rank} / {rep.xi0.size}")
    t.add_row("  singular values (unit fields)", " ".join(f"{s:.3g}" for s in rep.larc.singular_values))
    if rep.larc_case2 is not None:
        t.add_row("LARC rank, h fields", f"{rep.larc_case2.rank} / {rep.xi0.size}")
        t.add_row("  singular values (unit fields)", " ".join(f"{s:.3g}" for s in rep.larc_case2.singular_values))
    t.add_row("singularity margin (Case 2)", f"{rep.singularity_margin:.4g}  ({rep.singularity_note})")
    con.print(t)
    g = _kv_table("Gait (eq. (11), (14), (18))")
    k = rep.gait.kappa
    g.add_row("source", rep.gait_source)
    g.add_row("kappa (k12, k23, k31)", _fmt_vec([k.k12, k.k23, k.k31]))
    g.add_row("K1", _fmt_vec(rep.gait.K1))
    g.add_row("K2", _fmt_vec(rep.gait.K2))
    g.add_row("epsilon, omega", f"{rep.gait.epsilon:g}, {rep.gait.omega:g}")
    g.add_row("predicted Δw per cycle (area rule)", _fmt_vec(rep.predicted_displacement, 5))
    if rep.exact_displacement is not None:
        g.add_row("exact Δw per cycle (on the orbit)", _fmt_vec(rep.exact_displacement, 5))
    con.print(g)
    e = Table(title="First-order hinge equilibria (eq. (19)-(22))", header_style="bold")
    for col in ("phi_.2*", "spectral radius", "verdict", "residual", "root multiplicity"):
        e.add_column(col)
    for eq in rep.equilibria:
        color = {"stable": "green", "unstable": "red", "marginal": "yellow"}[eq.verdict]
        e.add_row(_fmt_vec(eq.hinge), f"{eq.spectral_radius:.6f}", f"[{color}]{eq.verdict}[/{color}]",
                  f"{eq.residual:.1e}", ",".join(map(str, eq.multiplicity)))
    con.print(e)
    if rep.exact_cycle is not None:
        o = rep.exact_cycle
        x = _kv_table("Exact periodic orbit of the hinges (Poincaré map, Newton)")
        x.add_row("fixed point phi_.2", _fmt_vec(o.hinge, 6))
        x.add_row("Floquet multipliers", ", ".join(f"{z.real:.6f}{z.imag:+.2e}j" for z in o.multipliers))
        x.add_row("|multipliers|", _fmt_vec([abs(z) for z in o.multipliers], 6))
        x.add_row("Newton", o.message)
        con.print(x)
    else:
        con.print(f"Exact periodic orbit: none ({rep.exact_reason})")
    for w in d["warnings"]:
        con.print(f"[yellow]warning:[/yellow] {w}")


@app.command()
def analyze(scenario: ScenarioArg = None, json_: JsonOpt = False) -> None:
    """Analyse a scenario: LARC rank, singularity margin, gait, area-rule prediction, equilibria, exact orbit."""

    def body() -> None:
        from .analysis import analyze as run_analysis
        from .scenario import DEFAULT_TRANSLATE, default_scenario_path, load_scenario

        sc = load_scenario(scenario if scenario is not None else default_scenario_path(DEFAULT_TRANSLATE))
        rep = run_analysis(sc)
        if json_:
            out = {"status": "ok", "message": "analysis complete"}
            out.update(rep.as_json())
            _emit_json(out)
        else:
            _print_analysis(rep)

    _guard(json_, body)


# ---------------------------------------------------------------------------------------------
# translate


def _schedule_json(schedule) -> list[dict]:
    return [{"cycle": k, "K1": g.K1.tolist(), "K2": g.K2.tolist(), "epsilon": g.epsilon, "omega": g.omega}
            for k, g in enumerate(schedule)]


def _translate_payload(sc, run, recording: Path | None) -> dict:
    from .stability import nearest_stable

    res = run.result
    n = sc.geometry().n_shape
    P = res.poincare
    first = run.schedule[0] if run.schedule else None
    kappa = first.kappa.as_dict() if first is not None else (run.design.kappa.as_dict() if run.design else None)
    near = nearest_stable(run.equilibria, P[0, 3:n]) if run.equilibria else None
    out = {
        "name": sc.name,
        "final_state": res.xi_end,
        "poincare": P,
        "cycles": res.cycles,
        "kappa": kappa,
        "K1": first.K1 if first is not None else None,
        "K2": first.K2 if first is not None else None,
        "epsilon": sc.gait.epsilon,
        "omega": sc.gait.omega,
        "gait_source": run.gait_source,
        "requested_displacement_per_cycle": run.requested,
        "predicted_displacement_per_cycle": run.predicted,
        "measured_displacement_per_cycle": (P[1, n:] - P[0, n:]) if P.shape[0] > 1 else None,
        "equilibrium": None if near is None else {"hinge": near.hinge, "spectral_radius": near.spectral_radius,
                                                   "stable": near.stable, "verdict": near.verdict},
        "equilibria": [e.as_dict() for e in run.equilibria],
        "timing": {"simulate_s": run.simulate_s, "run_s": run.run_s},
        "recording": str(recording) if recording is not None else None,
        "schedule": _schedule_json(run.schedule),
        "singularity_margin_final": res.margin_end,
        "exact_cycle": None if run.orbit is None else run.orbit.as_dict(),
        "warnings": run.warnings,
    }
    if run.design is not None:
        d = run.design
        out["design"] = {"kappa_first_order": d.kappa_first_order.as_dict(), "kappa_exact": d.kappa.as_dict(),
                         "iterations": d.iterations, "converged": d.converged,
                         "exact_displacement_per_cycle": d.exact}
    if run.lead_in_gait is not None:
        g, dur = run.lead_in_gait
        out["lead_in"] = {"duration": dur, "K1": g.K1, "K2": g.K2, "epsilon": g.epsilon, "omega": g.omega,
                          "note": "input (14) of this gait for t in [0, duration), before cycle 0"}
    if run.goal is not None:
        out["goal"] = {"target": run.goal, "reached": run.reached, "cycles_used": res.cycles,
                       "final_error": float(run.goal_errors[-1]) if run.goal_errors is not None and
                       run.goal_errors.size else None, "tolerance": sc.translate.tolerance}
    return out


def _design_log(sc, run, payload: dict) -> str:
    lines = [f"# {sc.name}", "", sc.description or "", "", f"**gait**: {run.gait_source}"]
    if payload.get("kappa"):
        k = payload["kappa"]
        lines.append(f"- kappa (k12, k23, k31) = {_fmt_vec([k['k12'], k['k23'], k['k31']], 5)}")
        lines.append(f"- K1 = {_fmt_vec(payload['K1'])}, K2 = {_fmt_vec(payload['K2'])}")
    lines.append(f"- epsilon = {sc.gait.epsilon:g}, omega = {sc.gait.omega:g}")
    if run.requested is not None:
        lines.append(f"- requested displacement per cycle = {_fmt_vec(run.requested, 5)}")
    lines.append(f"- predicted (first order) = {_fmt_vec(run.predicted, 5)}")
    if payload.get("measured_displacement_per_cycle") is not None:
        lines.append(f"- measured, first cycle = {_fmt_vec(payload['measured_displacement_per_cycle'], 5)}")
    if "design" in payload:
        d = payload["design"]
        k0 = d["kappa_first_order"]
        lines.append(f"- first-order kappa of eq. (24) = {_fmt_vec([k0['k12'], k0['k23'], k0['k31']], 5)}; exact "
                     f"correction: {d['iterations']} iterations, converged: {d['converged']}")
    lines += ["", "**first-order hinge equilibria** (eq. (25)):", ""]
    for e in run.equilibria:
        lines.append(f"- {_fmt_vec(e.hinge)}: rho = {e.spectral_radius:.6f}, {e.verdict}")
    if run.orbit is not None:
        lines += ["", f"**exact periodic orbit**: hinge {_fmt_vec(run.orbit.hinge, 6)}, |multipliers| "
                      f"{_fmt_vec([abs(z) for z in run.orbit.multipliers], 6)}"]
    lines += ["", f"**singularity margin** at the end: {run.result.margin_end:.4g} (stop threshold "
                  f"{sc.robot.singularity_threshold:g})", "", f"**status**: {run.status}: {run.message}"]
    for w in run.warnings:
        lines.append(f"- warning: {w}")
    return "\n".join(lines)


def _translate_recording_data(sc, run, payload: dict):
    import numpy as np

    from .record import RecordingData
    from .simulate import concatenate

    res = run.result
    full = concatenate([run.lead_in, res]) if run.lead_in is not None and res is not run.lead_in else res
    rho = None
    if run.orbit is not None:
        rho = run.orbit.spectral_radius
    n = sc.geometry().n_shape
    P = res.poincare
    if run.predicted_per_cycle is not None:
        predicted = run.predicted_per_cycle  # goal mode: every cycle has its own design and prediction
    else:
        # one gait: the body-frame prediction turns with the heading each cycle starts at
        th = P[:-1, n + 2] - P[0, n + 2]
        c, s_ = np.cos(th), np.sin(th)
        p = run.predicted
        predicted = np.stack([c * p[0] - s_ * p[1], s_ * p[0] + c * p[1], np.full_like(th, p[2])], axis=1)
    return RecordingData(
        name=sc.name, geometry=sc.geometry(), case=2, times=full.t, states=full.xi, inputs=full.u,
        poincare=res.poincare,
        hinge_fixed_point=None if run.orbit is None else np.asarray(run.orbit.hinge),
        contraction_rate=rho,
        predicted_displacement=predicted,
        requested_displacement=run.requested,
        goal=run.goal,
        design_log=_design_log(sc, run, payload),
        status=run.status, message=run.message,
    )


def _write_recording(path: Path, data) -> Path:
    from . import record

    return record.write_recording(path, data)


def _drive(mode: str, scenario: Path | None, out: Path | None, cycles: int | None, no_record: bool, json_: bool,
           open_: bool) -> None:
    """What `translate` and `reshape` share: load the scenario, run it, record, report, exit."""

    def body() -> None:
        from . import scenario as scn

        if mode == "translate":
            from .control.translate import run_scenario

            default, payload_of, data_of, show = (scn.DEFAULT_TRANSLATE, _translate_payload, _translate_recording_data,
                                                  _print_translate)
        else:
            from .control.reshape import run_scenario

            default, payload_of, data_of, show = (scn.DEFAULT_RESHAPE, _reshape_payload, _reshape_recording_data,
                                                  _print_reshape)
        _check_cycles(cycles)
        sc = _load(scenario, default, mode)
        path = None if no_record else _recording_path(out, sc.name)
        prog = _Progress(not json_, mode)
        try:
            run = run_scenario(sc, cycles=cycles, progress=prog)
        finally:
            prog.close()
        payload = payload_of(sc, run, None)
        written = None
        if path is not None:
            try:
                written = _write_recording(path, data_of(sc, run, payload))
            except (OSError, ValueError, RuntimeError) as e:
                raise CliFailure("invalid_input", f"--out {path}: could not write the recording ({e}).",
                                 payload) from None
            payload["recording"] = str(written)
        msg = run.message
        if written is not None and run.status != "ok":
            msg = msg.rstrip(". ") + f". The recording {written} holds the run up to there."
        if not json_:
            show(sc, run, payload)
        if open_ and written is not None:
            _open_viewer(written)
        _finish(run.status, msg, json_, payload)

    _guard(json_, body)


@app.command()
def translate(scenario: ScenarioArg = None, out: OutOpt = None, cycles: CyclesOpt = None, no_record: NoRecordOpt = False,
              json_: JsonOpt = False, open_: OpenOpt = False) -> None:
    """Procedure 1: design a translation gait (or run an explicit one, or reach a goal), simulate, record."""
    _drive("translate", scenario, out, cycles, no_record, json_, open_)


def _print_translate(sc, run, payload: dict) -> None:
    from rich.console import Console

    con = Console()
    res = run.result
    t = _kv_table(f"trident translate  {sc.name}")
    t.add_row("gait", run.gait_source)
    if payload["kappa"] is not None:
        k = payload["kappa"]
        t.add_row("kappa (k12, k23, k31)", _fmt_vec([k["k12"], k["k23"], k["k31"]]))
        t.add_row("K1, K2", f"{_fmt_vec(payload['K1'])}  {_fmt_vec(payload['K2'])}")
    if run.requested is not None:
        t.add_row("requested Δw per cycle", _fmt_vec(run.requested, 5))
    t.add_row("predicted Δw per cycle (first order)", _fmt_vec(run.predicted, 5))
    if payload["measured_displacement_per_cycle"] is not None:
        t.add_row("measured Δw, first cycle", _fmt_vec(payload["measured_displacement_per_cycle"], 5))
    eq = payload["equilibrium"]
    if eq is not None:
        t.add_row("stable hinge equilibrium (first order)", f"{_fmt_vec(eq['hinge'])}, ρ = {eq['spectral_radius']:.4f}")
    t.add_row("cycles completed", str(res.cycles))
    t.add_row("final pose [x, y, θ0]", _fmt_vec(res.xi_end[-3:], 5))
    if run.goal is not None:
        t.add_row("goal", f"{_fmt_vec(run.goal)}; reached: {run.reached}; error {payload['goal']['final_error']:.2e}")
    t.add_row("time: integration, whole run", f"{run.simulate_s:.3f} s, {run.run_s:.3f} s")
    t.add_row("recording", payload["recording"] or "(none)")
    t.add_row("status", f"{run.status}: {run.message}")
    con.print(t)
    for w in run.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")


# ---------------------------------------------------------------------------------------------
# reshape


def _reshape_payload(sc, run, recording: Path | None) -> dict:
    res = run.result
    first = run.schedule[0] if run.schedule else None
    return {
        "name": sc.name,
        "method": run.method,
        "final_state": res.xi_end,
        "poincare": res.poincare,
        "cycles": res.cycles,
        "kappa": first.kappa.as_dict() if first is not None else None,
        "K1": first.K1 if first is not None else None,
        "K2": first.K2 if first is not None else None,
        "epsilon": sc.gait.epsilon,
        "omega": sc.gait.omega,
        "target_shape": run.target,
        "final_shape_error": run.final_shape_error,
        "reached": run.reached,
        "pose_drift": run.pose_drift,
        "phases": run.phases,
        "plan": run.plan or None,
        "distances_log10": {k: v for k, v in run.distances.items()},
        "timing": {"simulate_s": run.simulate_s, "design_s": run.design_s},
        "recording": str(recording) if recording is not None else None,
        "schedule": _schedule_json(run.schedule),
        "warnings": run.warnings,
    }


def _reshape_recording_data(sc, run, payload: dict):
    from .record import RecordingData

    res = run.result
    lines = [f"# {sc.name}", "", sc.description or "", "", f"**method**: {run.method}",
             f"- epsilon = {sc.gait.epsilon:g}, omega = {sc.gait.omega:g}",
             f"- target shape = {_fmt_vec(run.target)}",
             f"- phases (cycle at which each began): {run.phases}",
             f"- final shape error = {run.final_shape_error:.3e} rad, pose drift = {run.pose_drift:.1e}",
             "", f"**status**: {run.status}: {run.message}"]
    lines += [f"- warning: {w}" for w in run.warnings]
    names = {"M1": "distance/log10_M1", "M2": "distance/log10_M2", "ref": "distance/log10_ref"}
    return RecordingData(
        name=sc.name, geometry=sc.geometry(), case=1, times=res.t, states=res.xi, inputs=res.u,
        poincare=res.poincare, design_log="\n".join(lines),
        phases=sorted((int(c), str(name)) for name, c in run.phases.items()),
        cycle_series={names.get(k, f"distance/log10_{k}"): v for k, v in run.distances.items()},
        status=run.status, message=run.message,
    )


@app.command()
def reshape(scenario: ScenarioArg = None, out: OutOpt = None, cycles: CyclesOpt = None, no_record: NoRecordOpt = False,
            json_: JsonOpt = False, open_: OpenOpt = False) -> None:
    """Procedure 2 (or the exact method, or an explicit gait): change the shape with the pose unchanged."""
    _drive("reshape", scenario, out, cycles, no_record, json_, open_)


def _print_reshape(sc, run, payload: dict) -> None:
    from rich.console import Console

    con = Console()
    res = run.result
    t = _kv_table(f"trident reshape  {sc.name}")
    t.add_row("method", run.method)
    t.add_row("phases (first cycle)", ", ".join(f"{k}: {v}" for k, v in run.phases.items()))
    t.add_row("cycles completed", str(res.cycles))
    t.add_row("initial shape", _fmt_vec(res.poincare[0, : sc.geometry().n_shape]))
    t.add_row("final shape", _fmt_vec(res.xi_end[: sc.geometry().n_shape]))
    if run.method != "open loop":
        t.add_row("target shape", _fmt_vec(run.target))
        t.add_row("final shape error (max, rad)", f"{run.final_shape_error:.3e}")
    t.add_row("pose drift", f"{run.pose_drift:.1e}")
    t.add_row("time: design, integration", f"{run.design_s:.2f} s, {run.simulate_s:.3f} s")
    t.add_row("recording", payload["recording"] or "(none)")
    t.add_row("status", f"{run.status}: {run.message}")
    con.print(t)
    for w in run.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")


def main() -> None:
    app()
if __name__ == "__main__":
    main()
