"""The application layer: a scenario in, a named run result out.

This is the one place that turns a validated :class:`~trident_cli.app.scenario.Scenario` into calls of the
pure algorithms (:mod:`trident_cli.control`, :mod:`trident_cli.dynamics.simulate`, :mod:`trident_cli.analysis.report`)
and gathers what they return into a :class:`TranslateRun` or :class:`ReshapeRun`: status, message,
result arrays, design, schedule, timings and warnings.  A run result offers :meth:`RunResult.as_json`
(the documented ``--json`` keys) and :meth:`RunResult.recording_data` (what :mod:`trident_cli.viz.record`
draws).  Nothing here talks to the terminal or installs a signal handler: the caller passes a
``cancel()`` callable, read at the algorithms' safe points.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trident_cli.analysis.stability import (
    Equilibrium,
    PeriodicOrbit,
    exact_orbit,
    first_order_equilibria,
    hinge_warnings,
    nearest_stable,
)
from trident_cli.app.text import fmt_vec
from trident_cli.core import compile_notice, errors
from trident_cli.core.errors import Cancelled, DesignError, InvalidInput
from trident_cli.dynamics.result import SimulationResult, concatenate
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait, area_rule, lead_in
from trident_cli.model.geometry import wrap
from trident_cli.model.kinematics import CASE_BASE, CASE_ROOT

Progress = Callable[..., None]
Cancel = Callable[[], bool]

#: The largest number of cycles a run may be asked for (gait.cycles and --cycles alike).
MAX_CYCLES = 1_000_000
#: Cycles per simulation chunk when a run streams live (a few milliseconds of work each: the viewer sees
#: the robot move; the stream itself sends at most every ``record.LIVE_EMIT_S``).
LIVE_CHUNK_CYCLES = 8


# ---------------------------------------------------------------------------------------------------
# loading and output paths


def load(path: Path | None, command: str):
    """The scenario of ``path`` (default: the shipped one of ``command``) for ``command``.

    A file that names no mode (no ``mode``, no ``[translate]``/``[reshape]`` table) runs in the mode of
    the command; one that names another mode is refused.
    """
    from trident_cli.app import scenario as scn

    default = scn.DEFAULT_TRANSLATE if command != "reshape" else scn.DEFAULT_RESHAPE
    where = path if path is not None else scn.default_scenario_path(default)
    sc = scn.load_scenario(where, command=command)
    if command in ("translate", "reshape") and sc.mode != command:
        raise scn.ScenarioError(
            f'{where}: this is a {sc.mode} scenario (mode = "{sc.mode}"); run `trident '
            f"{sc.mode}` on it, or change its mode."
        )
    return sc


def check_cycles(cycles: int | None) -> None:
    """``--cycles``: the same bounds as ``gait.cycles``."""
    if cycles is not None and not 1 <= cycles <= MAX_CYCLES:
        raise InvalidInput(
            f"--cycles {cycles}: give a whole number of cycles from 1 to {MAX_CYCLES:,} "
            "(the same bound as gait.cycles)."
        )


def default_output(out: Path | None, name: str, suffix: str = ".rrd") -> Path:
    """``out``, or by default ``recordings/<name><suffix>`` (the name made safe for a file name)."""
    if out is not None:
        return Path(out)
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._")[:100] or "scenario"
    return Path("recordings") / f"{safe}{suffix}"


def output_path(out: Path | None, name: str, suffix: str = ".rrd", option: str = "--out") -> Path:
    """Check, before anything runs, that the output can be written (:func:`trident_cli.app.outputs.check_output`:
    a new path or an existing regular file, a UTF-8 name that fits the file system with its temporary name, in a
    folder that exists or can be made and takes new files).  Default: ``recordings/<name><suffix>``.  Returns
    the path to write (a final symlink followed).  Raises :class:`~trident_cli.core.errors.InvalidInput`."""
    from trident_cli.app.outputs import Output, check_output

    what = "recording" if suffix == ".rrd" else "figure" if option == "--figure" else "output"
    return check_output(
        Output(default_output(out, name, suffix), option, what, "Or pass --no-record." if suffix == ".rrd" else "")
    )


# ---------------------------------------------------------------------------------------------------
# run results


class ScheduleJSON(Sequence):
    """Every completed cycle's world-frame K1, K2, epsilon and omega (replaying them reproduces the run), as
    JSON-ready dicts made on demand: a million-cycle run does not hold a million dicts."""

    def __init__(self, schedule: list[Gait]) -> None:
        self._schedule = schedule

    def __len__(self) -> int:
        return len(self._schedule)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        g = self._schedule[k]
        return {
            "cycle": k % len(self),
            "K1": g.K1.tolist(),
            "K2": g.K2.tolist(),
            "epsilon": g.epsilon,
            "omega": g.omega,
        }


def schedule_json(schedule: list[Gait]) -> ScheduleJSON:
    """The ``schedule`` of the JSON (see :class:`ScheduleJSON`)."""
    return ScheduleJSON(schedule)


def write_json(obj: dict, out) -> None:
    """Write ``obj`` as one line of JSON to the text stream ``out``; large arrays and the schedule are
    written row by row, so that memory stays small whatever the number of cycles."""
    out.write("{")
    for i, (k, v) in enumerate(obj.items()):
        out.write((", " if i else "") + json.dumps(str(k)) + ": ")
        if isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[0] > 1000:
            _write_rows(out, (jsonable(row) for row in v))
        elif isinstance(v, ScheduleJSON):
            _write_rows(out, (v[j] for j in range(len(v))))
        else:
            out.write(json.dumps(jsonable(v)))
    out.write("}\n")


def _write_rows(out, rows) -> None:
    out.write("[")
    for j, row in enumerate(rows):
        out.write((", " if j else "") + json.dumps(row))
    out.write("]")


def jsonable(x: Any) -> Any:
    """``x`` with arrays, numpy scalars and paths made JSON types; non-finite floats become None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple | ScheduleJSON):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x


@dataclass
class RunResult:
    """What ``translate`` and ``reshape`` share: the scenario's run, ready to report and record."""

    sc: Any  #: the scenario that was run
    result: SimulationResult  #: the cycles (Poincare sample 0 is the start of the first cycle)
    schedule: list[Gait]  #: one world-frame gait per completed cycle
    status: str  #: one of :data:`trident_cli.core.errors.STATUSES`
    message: str
    simulate_s: float  #: seconds spent integrating
    warnings: list[str] = field(default_factory=list)
    recording: Path | None = None  #: set by the caller once the recording is written

    @property
    def name(self) -> str:
        return self.sc.name

    def _common_json(self) -> dict:
        res, first = self.result, (self.schedule[0] if self.schedule else None)
        return {
            "name": self.sc.name,
            "final_state": res.xi_end,
            "poincare": res.poincare,
            "cycles": res.cycles,
            "kappa": first.kappa.as_dict() if first is not None else None,
            "K1": first.K1 if first is not None else None,
            "K2": first.K2 if first is not None else None,
            "epsilon": self.sc.gait.epsilon,
            "omega": self.sc.gait.omega,
            "recording": str(self.recording) if self.recording is not None else None,
            "schedule": schedule_json(self.schedule),
            "warnings": list(self.warnings),
        }

    def as_json(self) -> dict:  # pragma: no cover - overridden
        raise NotImplementedError


@dataclass
class TranslateRun(RunResult):
    """Everything ``trident translate`` computed for a scenario (pure data, no presentation)."""

    lead_in: SimulationResult | None = None  #: the centring lead-in before the cycles, if any
    lead_in_gait: tuple[Gait, float] | None = None  #: its input (eq. (14) form) and duration
    gait_source: str = ""
    design: Any = None  #: the first cycle's Procedure-1 design (None for an explicit gait)
    equilibria: list[Equilibrium] = field(default_factory=list)  #: first-order, at the first cycle's start
    requested: np.ndarray | None = None  #: (3,) world displacement per cycle asked for (direction mode)
    predicted: np.ndarray = field(default_factory=lambda: np.zeros(3))  #: (3,) first-order, first cycle
    goal: np.ndarray | None = None
    reached: bool | None = None
    goal_errors: np.ndarray | None = None
    orbit: PeriodicOrbit | None = None  #: exact hinge periodic orbit of an open-loop gait
    run_s: float = 0.0  #: wall time of the whole run: design, simulation and analysis
    predicted_per_cycle: np.ndarray | None = None  #: (K, 3) goal mode: each cycle's first-order prediction

    def measured(self) -> np.ndarray | None:
        P, n = self.result.poincare, self.sc.geometry().n_shape
        return (P[1, n:] - P[0, n:]) if P.shape[0] > 1 else None

    def nearest_equilibrium(self) -> Equilibrium | None:
        n = self.sc.geometry().n_shape
        return nearest_stable(self.equilibria, self.result.poincare[0, 3:n]) if self.equilibria else None

    def as_json(self) -> dict:
        """The documented ``--json`` object of ``trident translate`` (without status and message)."""
        out = self._common_json()
        if out["kappa"] is None and self.design is not None:
            out["kappa"] = self.design.kappa.as_dict()
        near = self.nearest_equilibrium()
        out.update(
            {
                "gait_source": self.gait_source,
                "requested_displacement_per_cycle": self.requested,
                "predicted_displacement_per_cycle": self.predicted,
                "measured_displacement_per_cycle": self.measured(),
                "equilibrium": None
                if near is None
                else {
                    "hinge": near.hinge,
                    "spectral_radius": near.spectral_radius,
                    "stable": near.stable,
                    "verdict": near.verdict,
                },
                "equilibria": [e.as_dict() for e in self.equilibria],
                "timing": {"simulate_s": self.simulate_s, "run_s": self.run_s},
                "singularity_margin_final": self.result.margin_end,
                "exact_cycle": None if self.orbit is None else self.orbit.as_dict(),
            }
        )
        if self.design is not None:
            d = self.design
            out["design"] = {
                "kappa_first_order": d.kappa_first_order.as_dict(),
                "kappa_exact": d.kappa.as_dict(),
                "iterations": d.iterations,
                "converged": d.converged,
                "exact_displacement_per_cycle": d.exact,
            }
        if self.lead_in_gait is not None:
            g, dur = self.lead_in_gait
            out["lead_in"] = {
                "duration": dur,
                "K1": g.K1,
                "K2": g.K2,
                "epsilon": g.epsilon,
                "omega": g.omega,
                "displacement": self.lead_in_displacement(),
                "note": "input (14) of this gait for t in [0, duration), before cycle 0",
            }
        if self.goal is not None:
            errs = self.goal_errors
            out["goal"] = {
                "target": self.goal,
                "reached": self.reached,
                "cycles_used": self.result.cycles,
                "final_error": float(errs[-1]) if errs is not None and errs.size else None,
                "tolerance": self.sc.translate.tolerance,
            }
        return out

    def lead_in_displacement(self) -> np.ndarray | None:
        """World [dx, dy, dtheta0] of the centring lead-in (None without one)."""
        if self.lead_in is None:
            return None
        n = self.sc.geometry().n_shape
        return self.lead_in.xi_end[n:] - self.lead_in.xi[0, n:]

    def predicted_series(self) -> np.ndarray:
        """(K, 3) the first-order world displacement predicted for every cycle run."""
        if self.predicted_per_cycle is not None:
            return self.predicted_per_cycle  # goal mode: every cycle has its own design and prediction
        # one gait: the body-frame prediction turns with the heading each cycle starts at
        P, n = self.result.poincare, self.sc.geometry().n_shape
        th = P[:-1, n + 2] - P[0, n + 2]
        c, s_ = np.cos(th), np.sin(th)
        p = self.predicted
        return np.stack([c * p[0] - s_ * p[1], s_ * p[0] + c * p[1], np.full_like(th, p[2])], axis=1)

    def design_log(self) -> str:
        """The recording's design notes (Markdown)."""
        sc, j = self.sc, self.as_json()
        lines = [f"# {sc.name}", "", sc.description or "", "", f"**gait**: {self.gait_source}"]
        if j.get("kappa"):
            k = j["kappa"]
            lines.append(f"- kappa (k12, k23, k31) = {fmt_vec([k['k12'], k['k23'], k['k31']], 5)}")
        if j.get("K1") is not None:
            lines.append(f"- K1 = {fmt_vec(j['K1'])}, K2 = {fmt_vec(j['K2'])}")
        lines.append(f"- epsilon = {sc.gait.epsilon:g}, omega = {sc.gait.omega:g}")
        lines += self._centring_notes()
        if self.requested is not None:
            lines.append(f"- requested displacement per cycle = {fmt_vec(self.requested, 5)}")
        lines.append(f"- predicted (first order) = {fmt_vec(self.predicted, 5)}")
        if j["measured_displacement_per_cycle"] is not None:
            lines.append(f"- measured, first cycle = {fmt_vec(j['measured_displacement_per_cycle'], 5)}")
        if "design" in j:
            d = j["design"]
            k0 = d["kappa_first_order"]
            lines.append(
                f"- first-order kappa of eq. (24) = {fmt_vec([k0['k12'], k0['k23'], k0['k31']], 5)}; exact "
                f"correction: {d['iterations']} iterations, converged: {d['converged']}"
            )
        lines += ["", "**first-order hinge equilibria** (eq. (25)):", ""]
        lines += [f"- {fmt_vec(e.hinge)}: rho = {e.spectral_radius:.6f}, {e.verdict}" for e in self.equilibria]
        if self.orbit is not None:
            lines += [
                "",
                f"**exact periodic orbit**: hinge {fmt_vec(self.orbit.hinge, 6)}, |multipliers| "
                f"{fmt_vec([abs(z) for z in self.orbit.multipliers], 6)}",
            ]
        lines += [
            "",
            f"**singularity margin** at the end: {self.result.margin_end:.4g} (stop threshold "
            f"{sc.robot.singularity_threshold:g})",
            "",
            f"**status**: {self.status}: {self.message}",
        ]
        lines += [f"- warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _centring_notes(self) -> list[str]:
        if self.lead_in_gait is None:
            return [
                "- not centred (gait.centered = false): the root loop starts at the initial posture, so it is "
                "centred at phi_.1(0) - eps K1; the first-order prediction made at the initial posture describes "
                "a loop centred there, and the robot drifts sideways and turns a little every cycle (the paper's "
                "Fig. 3 literally; see scenarios/paper_fig3_translation.toml for the centred run)"
            ]
        d = self.lead_in_displacement()
        return [
            f"- centred (gait.centered = true): a lead-in of {self.lead_in_gait[1]:.4g} s moves the roots to "
            f"phi_.1(0) + eps K1, so the loop is centred on the initial posture and the robot moves as the "
            f"first-order prediction there says (the paper's description of Fig. 3). The lead-in itself moves "
            f"the robot by {fmt_vec(d, 4)} (x, y, theta0) before cycle 0."
        ]

    def recording_data(self):
        """What the recording shows (see :class:`trident_cli.viz.record.RecordingData`)."""
        from trident_cli.viz.record import RecordingData

        res = self.result
        full = concatenate([self.lead_in, res]) if self.lead_in is not None and res is not self.lead_in else res
        return RecordingData(
            name=self.sc.name,
            geometry=self.sc.geometry(),
            case=CASE_ROOT,
            times=full.t,
            states=full.xi,
            inputs=full.u,
            poincare=res.poincare,
            hinge_fixed_point=None if self.orbit is None else np.asarray(self.orbit.hinge),
            contraction_rate=None if self.orbit is None else self.orbit.spectral_radius,
            predicted_displacement=self.predicted_series(),
            requested_displacement=self.requested,
            goal=self.goal,
            design_log=self.design_log(),
            status=self.status,
            message=self.message,
        )


@dataclass
class ReshapeRun(RunResult):
    """Everything ``trident reshape`` computed (pure data)."""

    phases: dict[str, int] = field(default_factory=dict)  #: phase name -> cycle at which it began
    method: str = "open loop"
    target: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: (3N,) phi_ref
    final_shape_error: float = float("nan")  #: max over joints, wrapped
    pose_drift: float = 0.0  #: max |w[k] - w[0]| over the Poincare samples
    reached: bool = False
    distances: dict[str, np.ndarray] = field(default_factory=dict)  #: per-cycle log10 distances
    design_s: float = 0.0  #: seconds spent designing the schedule
    plan: dict = field(default_factory=dict)  #: Procedure 2's plan

    def as_json(self) -> dict:
        """The documented ``--json`` object of ``trident reshape`` (without status and message)."""
        out = self._common_json()
        out.update(
            {
                "method": self.method,
                "target_shape": self.target,
                "final_shape_error": self.final_shape_error,
                "reached": self.reached,
                "pose_drift": self.pose_drift,
                "phases": self.phases,
                "plan": self.plan or None,
                "plan_converged": self.plan.get("plan_converged"),
                "distances_log10": dict(self.distances),
                "timing": {"simulate_s": self.simulate_s, "design_s": self.design_s},
            }
        )
        return out

    def recording_data(self):
        from trident_cli.viz.record import RecordingData

        res, sc = self.result, self.sc
        lines = [
            f"# {sc.name}",
            "",
            sc.description or "",
            "",
            f"**method**: {self.method}",
            f"- epsilon = {sc.gait.epsilon:g}, omega = {sc.gait.omega:g}",
            f"- target shape = {fmt_vec(self.target)}",
            f"- phases (cycle at which each began): {self.phases}",
            f"- final shape error = {self.final_shape_error:.3e} rad, pose drift = {self.pose_drift:.1e}",
            *_plan_lines(self.plan),
            "",
            f"**status**: {self.status}: {self.message}",
        ]
        lines += [f"- warning: {w}" for w in self.warnings]
        names = {"M1": "distance/log10_M1", "M2": "distance/log10_M2", "ref": "distance/log10_ref"}
        return RecordingData(
            name=sc.name,
            geometry=sc.geometry(),
            case=CASE_BASE,
            times=res.t,
            states=res.xi,
            inputs=res.u,
            poincare=res.poincare,
            design_log="\n".join(lines),
            phases=sorted((int(c), str(name)) for name, c in self.phases.items()),
            cycle_series={names.get(k, f"distance/log10_{k}"): v for k, v in self.distances.items()},
            status=self.status,
            message=self.message,
        )


def _plan_lines(plan: dict) -> list[str]:
    """The design text's lines on Procedure 2's plan (Step 3's switch onto M2): none for other methods."""
    if not plan:
        return []
    how = "converged" if plan.get("plan_converged") else f"not converged (stopped: {plan.get('plan_stop')})"
    return [
        f"- plan: phi_.1^M = {fmt_vec(plan['phi1_M'])}, waypoint = {fmt_vec(plan['waypoint'])}",
        f"- plan: switch residual {plan['switch_residual']:.2e} rad (first-order plan "
        f"{plan['switch_residual_first_order_plan']:.2e}), {how} after {plan.get('plan_iterations')} trial plans",
    ]


# ---------------------------------------------------------------------------------------------------
# live streaming (what runs hand to a trident_cli.viz.record.LiveRecording while they go)


class _LiveFeed:
    """``simulate(on_chunk=...)``: the chunks of a simulation as rows of the run's recording.

    The recording's rows are those of :meth:`RunResult.recording_data`: a lead-in's (``prefix``), then the
    cycles' without their first row (it repeats the lead-in's last, as :func:`~trident_cli.dynamics.result.concatenate`
    drops it); the Poincare samples are the cycles'.
    """

    def __init__(self, live, prefix: SimulationResult | None = None) -> None:
        self.live = live
        self.prefix = prefix
        self.offset = 0  #: recording row of the simulation's row 0
        self.drop = 0  #: leading rows of the simulation's first chunk that the recording does not have

    def __call__(self, first: int, t, xi, u, k0: int, poincare) -> None:
        if first == 0 and self.prefix is not None:
            p = self.prefix
            self.live.add(0, p.t, p.xi, p.u, emit=False)  # sent with the cycles' start
            self.offset, self.drop = len(p.t) - 1, 1
        d = self.drop if first == 0 else 0
        self.live.add(self.offset + first + d, t[d:], xi[d:], u[d:], k0, poincare)


def _live_chunks(live, prefix: SimulationResult | None = None) -> dict:
    """The ``simulate`` keywords of a live run (none without one)."""
    if live is None:
        return {}
    return {"on_chunk": _LiveFeed(live, prefix), "chunk_cycles": LIVE_CHUNK_CYCLES}


def _live_progress(progress: Progress | None, live, what: str) -> Progress:
    """``progress`` that also streams to ``live`` as text (``what``: the name of an unnamed stage)."""

    def both(done: int, total: int, stage: str | None = None) -> None:
        if progress is not None:
            if stage is None:
                progress(done, total)
            else:
                progress(done, total, stage)
        live.progress(done, total, stage or what)

    return both


def _live_preview(sc, cycles: int):
    """What a live recording expects to show before the run has anything (its provisional blueprint):
    the start posture, an extent from the first-order prediction or the goal, the planned cycles, phases
    and per-cycle plots."""
    from trident_cli.viz.record import RecordingData

    geom, xi0 = sc.geometry(), sc.xi0()
    n = geom.n_shape
    states = [xi0]
    goal, phases, series, fixed = None, [], {}, None
    if sc.mode == "translate":
        case = CASE_ROOT
        fixed = np.zeros(3 * (geom.N - 1)) if geom.N > 1 else None
        if sc.translate is not None and sc.translate.goal is not None:
            goal = np.array(sc.translate.goal, dtype=float)
        else:
            step = None
            if sc.translate is not None and sc.translate.direction is not None:
                step = np.zeros(3)
                step[: len(sc.translate.direction)] = sc.translate.direction
            elif sc.explicit_gait() is not None:
                try:
                    step = area_rule(geom, xi0, sc.explicit_gait(), CASE_ROOT)[n:]
                except Exception:  # noqa: BLE001 - only a preview
                    step = None
            if step is not None and np.all(np.isfinite(step)):
                end = xi0.copy()
                end[n : n + 2] += cycles * step[:2]
                states.append(end)
    else:
        case = CASE_BASE
        r = sc.reshape
        if r is None or sc.explicit_gait() is not None:
            phases = [(0, "open loop")]
            if geom.N >= 2:
                series = {"hinge_spread": np.zeros(0), "hinge_to_minus_pi": np.zeros(0)}
        elif r.method == "paper":
            from trident_cli.control.reshape import approach_cycles

            phases = [(0, "M1 approach"), (approach_cycles(r.approach_cycles, cycles), "M2 transfer")]
            series = {f"distance/log10_{k}": np.zeros(0) for k in ("M1", "M2", "ref")}
        else:
            phases = [(0, "exact")]
            series = {"distance/log10_ref": np.zeros(0)}
    states = np.array(states)
    return RecordingData(
        name=sc.name,
        geometry=geom,
        case=case,
        times=np.zeros(len(states)),
        states=states,
        inputs=np.zeros((len(states), 3)),
        poincare=np.array([xi0] * (2 if cycles >= 1 else 1)),
        hinge_fixed_point=fixed,
        goal=goal,
        phases=phases,
        cycle_series=series,
    )


# ---------------------------------------------------------------------------------------------------
# translate


def _clock() -> float:
    """Seconds, less those spent loading or compiling kernels (reported times never include them)."""
    return time.perf_counter() - compile_notice.kernel_seconds()


def run_translate(
    sc,
    cycles: int | None = None,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    samples_per_cycle: int = 32,
    live=None,
) -> TranslateRun:
    """Run a translate scenario: an explicit gait open loop, a direction by Procedure 1 (exact), or a goal
    in closed loop.  ``cycles`` overrides ``gait.cycles``.  ``live``: a :class:`trident_cli.viz.record.LiveRecording`
    to stream the run to while it goes (the caller finishes it with :meth:`RunResult.recording_data`)."""
    check_cycles(cycles)
    ncyc = sc.gait.cycles if cycles is None else int(cycles)
    t_start = _clock()
    if live is not None:
        live.start(_live_preview(sc, ncyc))
    if sc.translate is not None and sc.translate.goal is not None:
        # the goal mode designs and runs one cycle at a time inside control.translate.run_goal: its motion streams
        # cycle by cycle (each cycle's simulation hands its rows over), its progress as text
        if live is not None:
            progress = _live_progress(progress, live, "goal mode: cycles designed and run")
        run = _translate_goal(sc, ncyc, progress, cancel, samples_per_cycle, live)
    else:
        run = _translate_open_loop(sc, ncyc, progress, cancel, samples_per_cycle, live)
    run.run_s = _clock() - t_start
    _finish_warnings(run)
    return run


def _finish_warnings(run: RunResult) -> None:
    """Warnings of the simulation join the run's; an accuracy target not met is said in the message too."""
    for w in run.result.warnings:
        if w not in run.warnings:
            run.warnings.append(w)
    acc = [w for w in run.result.warnings if w.startswith("accuracy target not met")]
    if run.status == errors.SINGULAR:
        acc = []
    if acc and acc[0] not in run.message:
        run.message = run.message.rstrip(". ") + ". Warning: " + acc[0] + "."


def _translate_goal(sc, ncyc: int, progress, cancel, samples_per_cycle: int, live=None) -> TranslateRun:
    from trident_cli.control.translate import run_goal

    geom, xi0, t = sc.geometry(), sc.xi0(), sc.translate
    n = geom.n_shape
    eps, om = sc.gait.epsilon, sc.gait.omega
    goal = np.array(t.goal, dtype=float)
    warnings = ["gait.centered is ignored in goal mode (the gait changes every cycle)"] if sc.gait.centered else []
    g = run_goal(
        geom,
        xi0,
        goal,
        eps,
        om,
        ncyc,
        tolerance=t.tolerance,
        heading_tolerance=t.heading_tolerance,
        max_step=t.max_step,
        max_turn=t.max_turn,
        threshold=sc.robot.singularity_threshold,
        samples_per_cycle=samples_per_cycle,
        progress=progress,
        cancel=cancel,
        on_chunk=None if live is None else _LiveFeed(live),
    )
    if live is not None:
        live.send()
    res = g.result
    d0 = g.designs[0] if g.designs else None
    status = (errors.OK if g.reached else errors.NOT_REACHED) if res.status == errors.OK else res.status
    first = g.designs[0].gait if g.designs else Gait(np.zeros(3), np.zeros(3), eps, om)
    for d in g.designs:
        warnings.extend(w for w in d.warnings if w not in warnings)
    if d0 is not None:
        warnings.extend(hinge_warnings(d0.equilibria, xi0[3:n]))
    per_cycle = np.array([d.predicted for d in g.designs[: res.cycles]]).reshape(-1, 3)
    return TranslateRun(
        sc,
        res,
        g.schedule,
        status,
        res.message,
        res.integrate_s,
        warnings,
        gait_source="goal mode: procedure 1 (exact) every cycle",
        design=d0,
        equilibria=d0.equilibria if d0 else [],
        predicted=area_rule(geom, xi0, first, CASE_ROOT)[n:],
        goal=goal,
        reached=g.reached,
        goal_errors=g.errors,
        predicted_per_cycle=per_cycle,
    )


def _translate_open_loop(sc, ncyc: int, progress, cancel, samples_per_cycle: int, live=None) -> TranslateRun:
    from trident_cli.control.translate import CycleStart, design, start_of_cycles

    geom, xi0 = sc.geometry(), sc.xi0()
    n, thr, centered = geom.n_shape, sc.robot.singularity_threshold, sc.gait.centered
    warnings: list[str] = []
    design_, requested, g = None, None, sc.explicit_gait()
    if g is None:
        requested = np.zeros(3)
        requested[: len(sc.translate.direction)] = sc.translate.direction
        design_ = design(geom, xi0, requested, sc.gait.epsilon, sc.gait.omega, centered=centered, threshold=thr)
        g = design_.gait
        warnings.extend(design_.warnings)
        source = "procedure 1 (exact correction)"
    else:
        source = "explicit" if sc.gait.K1 is not None else "kappa"
    lead_gait = lead_in(g) if centered else None
    # the design already ran the lead-in of its final gait: reuse it
    start = (
        CycleStart(design_.cycle_start, design_.lead_in)
        if design_ is not None
        else start_of_cycles(geom, xi0, g, centered, thr)
    )
    lead = start.lead_in
    if lead is not None and lead.status != errors.OK:
        return TranslateRun(
            sc,
            lead,
            [],
            lead.status,
            "during the lead-in: " + lead.message,
            lead.integrate_s,
            warnings,
            lead_in=lead,
            lead_in_gait=lead_gait,
            gait_source=source,
            design=design_,
            requested=requested,
        )
    res = simulate(
        geom,
        start.xi,
        g,
        ncyc,
        CASE_ROOT,
        threshold=thr,
        samples_per_cycle=samples_per_cycle,
        progress=progress,
        t0=lead.t_end if lead is not None else 0.0,
        cancel=cancel,
        **_live_chunks(live, prefix=lead),
    )
    if live is not None:
        live.send()  # the closed-form route hands the whole run over at once
    # first order at the loop's centre: the cycle start, or for a centred gait the initial posture
    centre = xi0 if centered else start.xi
    eqs = design_.equilibria if design_ is not None else first_order_equilibria(geom, centre[:3], g, CASE_ROOT)
    warnings.extend(hinge_warnings(eqs, start.xi[3:n]))
    orbit = _exact_orbit(geom, start.xi, g, eqs, warnings)
    sim_s = res.integrate_s + (lead.integrate_s if lead is not None else 0.0)
    return TranslateRun(
        sc,
        res,
        [g] * res.cycles,
        res.status,
        res.message,
        sim_s,
        warnings,
        lead_in=lead,
        lead_in_gait=lead_gait,
        gait_source=source,
        design=design_,
        equilibria=eqs,
        requested=requested,
        predicted=area_rule(geom, centre, g, CASE_ROOT)[n:],
        orbit=orbit,
    )


def _exact_orbit(geom, xi: np.ndarray, g: Gait, eqs: list[Equilibrium], warnings: list[str]) -> PeriodicOrbit | None:
    """The exact hinge periodic orbit of an open-loop gait (:func:`~trident_cli.analysis.stability.exact_orbit`: the
    maps' attracting orbit for two links per branch, Newton shooting for three); a Newton search that does not
    converge is said in ``warnings``."""
    found = exact_orbit(geom, xi, g, eqs)
    if found.failed:
        warnings.append("the exact hinge periodic orbit was not found: " + found.reason)
    return found.orbit


# ---------------------------------------------------------------------------------------------------
# reshape


@dataclass
class _ReshapeDesign:
    """The designed schedule of a reshape run, and how its design ended."""

    schedule: list[Gait]
    phases: dict[str, int]
    distances: dict[str, list[float]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    plan: dict = field(default_factory=dict)
    already: bool = False  #: nothing to do: the shape is already within tolerance
    interrupted: bool = False
    failed: str = ""


def run_reshape(
    sc,
    cycles: int | None = None,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    samples_per_cycle: int = 32,
    live=None,
) -> ReshapeRun:
    """Run a reshape scenario: an explicit gait open loop (no [reshape] table), Procedure 2, or the exact method.
    ``live``: as for :func:`run_translate` (the planning's progress streams as it goes, then the motion)."""
    check_cycles(cycles)
    geom, xi0 = sc.geometry(), sc.xi0()
    max_cycles = sc.gait.cycles if cycles is None else int(cycles)
    if live is not None:
        live.start(_live_preview(sc, max_cycles))
        progress = _live_progress(progress, live, "designing the schedule: cycles")
    t0 = _clock()
    dsn = _design_reshape(sc, max_cycles, progress, cancel)
    if sc.gait.centered:
        dsn.warnings.insert(0, "gait.centered applies to translation (Case 2) only; it is ignored here")
    design_s = _clock() - t0
    eps, om = sc.gait.epsilon, sc.gait.omega
    res = (
        simulate(
            geom,
            xi0,
            dsn.schedule,
            len(dsn.schedule),
            CASE_BASE,
            samples_per_cycle=samples_per_cycle,
            cancel=cancel,
            **_live_chunks(live),
        )
        if dsn.schedule
        else simulate(geom, xi0, Gait(np.zeros(3), np.zeros(3), eps, om), 0, CASE_BASE)
    )
    if live is not None:
        live.send()
    run = _reshape_outcome(sc, dsn, res, max_cycles)
    run.design_s = design_s
    _finish_warnings(run)
    return run


def _design_reshape(sc, max_cycles: int, progress, cancel) -> _ReshapeDesign:
    from trident_cli.app.scenario import ScenarioError
    from trident_cli.control.reshape import approach_cycles, exact_reshape, procedure2

    geom, xi0, r = sc.geometry(), sc.xi0(), sc.reshape
    eps, om = sc.gait.epsilon, sc.gait.omega
    g = sc.explicit_gait()
    if g is not None:
        return _ReshapeDesign([g] * max_cycles, {"open loop": 0})
    if r.method == "paper" and max_cycles < 2:
        raise ScenarioError(
            f"gait.cycles (or --cycles) = {max_cycles}: Procedure 2 needs at least 2 cycles, one "
            "for each phase (M1 approach, M2 transfer); give more, e.g. the paper's 120."
        )
    target = np.array(r.target_shape, dtype=float)
    k_a = approach_cycles(r.approach_cycles, max_cycles)
    dsn = _ReshapeDesign([], {"M1 approach": 0, "M2 transfer": k_a} if r.method == "paper" else {"exact": 0})
    if _shape_error(geom, xi0, target) <= r.tolerance:
        dsn.already = True  # nothing to design: a round trip would only lose accuracy
        return dsn
    try:
        if r.method == "paper":
            p2 = procedure2(
                geom,
                xi0,
                target,
                r.hinge_vicinity,
                eps,
                om,
                cycles=max_cycles,
                k_a=k_a,
                k_b=max_cycles - k_a,
                progress=progress,
                cancel=cancel,
            )
            dsn.schedule, dsn.phases, dsn.distances, dsn.warnings, dsn.plan = (
                p2.schedule,
                p2.phases,
                p2.distances,
                p2.warnings,
                p2.plan,
            )
        else:
            ex = exact_reshape(
                geom, xi0, target, eps, om, max_cycles, tolerance=r.tolerance, progress=progress, cancel=cancel
            )
            dsn.schedule, dsn.distances, dsn.warnings = ex.schedule, ex.distances, ex.warnings
    except Cancelled as c:
        dsn.interrupted = True  # keep what was designed (the exact method designs block by block)
        if c.partial is not None:
            dsn.schedule, dsn.distances = list(c.partial.schedule), dict(c.partial.distances)
    except DesignError as e:
        dsn.failed = str(e)
    return dsn


def _shape_error(geom, xi: np.ndarray, target: np.ndarray) -> float:
    return float(np.max(np.abs(wrap(target - xi[: geom.n_shape]))))


def _reshape_outcome(sc, dsn: _ReshapeDesign, res: SimulationResult, max_cycles: int) -> ReshapeRun:
    """Status and message of a reshape run, by what was asked and what happened."""
    geom, r = sc.geometry(), sc.reshape
    n = geom.n_shape
    method = "open loop" if r is None or sc.explicit_gait() is not None else r.method
    target = sc.xi0()[:n].copy() if method == "open loop" else np.array(r.target_shape, dtype=float)
    err = _shape_error(geom, res.xi_end, target) if method != "open loop" else float("nan")
    tol = r.tolerance if r is not None else float("nan")
    status, msg, reached = _reshape_verdict(dsn, res, method, err, tol, max_cycles)
    P = res.poincare
    dist = _reshape_distances(geom, dsn, res, method)
    return ReshapeRun(
        sc,
        res,
        dsn.schedule[: res.cycles],
        status,
        msg,
        res.integrate_s,
        list(dsn.warnings),
        phases=dsn.phases,
        method=method,
        target=target,
        final_shape_error=err,
        pose_drift=float(np.max(np.abs(P[:, n:] - P[0, n:]))),
        reached=reached,
        distances={k: np.log10(np.maximum(np.asarray(v, dtype=float), 1e-16)) for k, v in dist.items()},
        plan=dsn.plan,
    )


def _reshape_verdict(
    dsn: _ReshapeDesign, res: SimulationResult, method: str, err: float, tol: float, max_cycles: int
) -> tuple[str, str, bool]:
    name = "Procedure 2" if method == "paper" else "the exact reshape"
    if dsn.already:
        return (
            errors.OK,
            f"the shape is already within tolerance {tol:g} of the target (error {err:.2e} rad): nothing to do.",
            True,
        )
    if dsn.failed:
        return (
            errors.NOT_REACHED,
            (
                f"{name} could not be planned in {max_cycles} cycles: {dsn.failed}; give more "
                "cycles (gait.cycles or --cycles)"
            ),
            False,
        )
    if dsn.interrupted:
        return (
            errors.INTERRUPTED,
            (
                f"interrupted while designing, after {res.cycles} designed cycles"
                + ("" if not np.isfinite(err) else f" (shape error {err:.2e} rad)")
            ),
            False,
        )
    if res.status != errors.OK:
        return res.status, res.message, False
    if method == "open loop":
        return errors.OK, f"ran the gait open loop for {res.cycles} cycles.", True
    if err <= tol:
        how = (
            f"({dsn.phases['M2 transfer']} + {res.cycles - dsn.phases['M2 transfer']} cycles, its plan of the "
            f"switch onto M2 {'converged' if dsn.plan.get('plan_converged') else 'did not converge'})"
            if method == "paper"
            else f"in {res.cycles} cycles"
        )
        return errors.OK, f"{name} reached the target {how}: shape error {err:.2e} rad.", True
    if method == "paper":
        how = "converged" if dsn.plan.get("plan_converged") else "did not converge"
        return (
            errors.NOT_REACHED,
            (
                f"Procedure 2 ended {err:.2e} rad from the target shape, more than "
                f"reshape.tolerance = {tol:g} (its plan of the switch onto M2 {how}): "
                "to first order each hinge is slaved to its root, "
                "so Procedure 2 reaches a target only through O(eps^3) drift. Use "
                'method = "exact" for an exact reshape, or try another split '
                "(reshape.approach_cycles) or more cycles."
            ),
            False,
        )
    best = min(dsn.distances.get("ref", [err]))
    return (
        errors.NOT_REACHED,
        (
            f"target not reached within {max_cycles} cycles: best shape error {best:.2e} rad "
            f"(final {err:.2e}); give more cycles (gait.cycles or --cycles)."
        ),
        False,
    )


def _reshape_distances(geom, dsn: _ReshapeDesign, res: SimulationResult, method: str) -> dict[str, list[float]]:
    if method == "open loop" and geom.N >= 2:
        # how the hinges gather: their spread, and their distance to the folded posture -pi (Fig. 5)
        h = res.poincare[:, 3 : geom.n_shape]
        return {
            "hinge_spread": list(np.max(h, axis=1) - np.min(h, axis=1)),
            "hinge_to_minus_pi": list(np.max(np.abs(wrap(h + np.pi)), axis=1)),
        }
    # the designed distances stop where the run did (an interrupted or singular run)
    return {k: v[: res.cycles + 1] for k, v in dsn.distances.items()}


# ---------------------------------------------------------------------------------------------------
# analyze


def scenario_gait(sc) -> tuple[Gait, str, np.ndarray, list[str]]:
    """The gait a scenario's first cycle runs, where it comes from, the cycle start state, warnings."""
    from trident_cli.control import translate as tr

    geom, xi0 = sc.geometry(), sc.xi0()
    g = sc.explicit_gait()
    if g is not None:
        start = tr.start_of_cycles(
            geom, xi0, g, sc.gait.centered and sc.case == CASE_ROOT, sc.robot.singularity_threshold
        )
        return g, ("explicit" if sc.gait.K1 is not None else "kappa"), start.xi, []
    if sc.translate is not None:
        t = sc.translate
        req = (
            np.array(t.direction)
            if t.direction is not None
            else tr.goal_request(np.array(t.goal), xi0, geom.n_shape, t.max_step, t.max_turn)
        )
        d = tr.design(
            geom,
            xi0,
            req,
            sc.gait.epsilon,
            sc.gait.omega,
            centered=sc.gait.centered,
            threshold=sc.robot.singularity_threshold,
            with_equilibria=False,
        )
        src = "procedure 1 (exact correction)" + (" for the goal's first cycle" if t.goal is not None else "")
        return d.gait, src, d.cycle_start, d.warnings
    g, src = _reshape_first_gait(sc)
    return g, src, xi0, []


def _reshape_first_gait(sc) -> tuple[Gait, str]:
    """The gait of a reshape scenario's first cycle, as planned (``trident analyze`` does not run the whole
    procedure): Procedure 2's first-order Step 3, or the exact method's first shooting block."""
    from trident_cli.control.reshape import approach_cycles, exact_reshape, first_order_plan, world_gait

    geom, xi0, r = sc.geometry(), sc.xi0(), sc.reshape
    eps, om = sc.gait.epsilon, sc.gait.omega
    target = np.array(r.target_shape, dtype=float)
    if r.method == "exact":
        sched = exact_reshape(geom, xi0, target, eps, om, 4, tolerance=r.tolerance).schedule
        if not sched:
            return Gait(np.zeros(3), np.zeros(3), eps, om), "exact reshape: already at the target"
        return sched[0], "exact reshape (first shooting block)"
    k_a = approach_cycles(r.approach_cycles, sc.gait.cycles)
    _, kap = first_order_plan(geom, xi0, target, r.hinge_vicinity, eps, k_a, max(sc.gait.cycles - k_a, 1))
    th = float(xi0[geom.n_shape + 2])
    return world_gait(Gait.from_kappa(kap, eps, om), th), "procedure 2, Step 3 to first order (eq. (28), (33), (34))"


def run_analyze(sc):
    """``trident analyze`` on a scenario: the :class:`~trident_cli.analysis.report.AnalysisReport` of its initial
    state and first gait."""
    from trident_cli.analysis.report import analyze_gait

    gait, src, start, warnings = scenario_gait(sc)
    goal_mode = sc.translate is not None and sc.translate.goal is not None  # the goal mode ignores centring
    centred = sc.gait.centered and sc.case == CASE_ROOT and not goal_mode
    return analyze_gait(
        sc.geometry(),
        sc.xi0(),
        gait,
        sc.case,
        name=sc.name,
        gait_source=src,
        cycle_start=start,
        threshold=sc.robot.singularity_threshold,
        warnings=warnings,
        first_order_at=sc.xi0() if centred else None,
    )


__all__ = [
    "RunResult",
    "TranslateRun",
    "ReshapeRun",
    "run_translate",
    "run_reshape",
    "run_analyze",
    "load",
    "output_path",
    "check_cycles",
    "jsonable",
    "schedule_json",
    "write_json",
    "scenario_gait",
    "MAX_CYCLES",
]


# ---------------------------------------------------------------------------------------------------
# figures


def figure_marks(run: RunResult) -> dict:
    """The marks a figure of ``run`` draws besides its data (first-order equilibrium, exact orbit, target)."""
    if isinstance(run, TranslateRun):
        near = run.nearest_equilibrium()
        return {
            "equilibrium": None if near is None else near.hinge,
            "exact_hinge": None if run.orbit is None else run.orbit.hinge,
        }
    marks = {"target": run.target if run.method != "open loop" else None}
    if run.method == "paper":
        marks["hinge_vicinity"] = run.sc.reshape.hinge_vicinity
    return marks


def paper_figure_runs(
    only: list[str] | None = None, progress: Progress | None = None, cancel: Cancel | None = None
) -> tuple[dict, dict]:
    """Run the shipped scenarios the paper's figures need (only those of ``only``, default all):
    ``(runs, marks)`` keyed as :func:`trident_cli.viz.figures.write_paper_figures` takes them."""
    from trident_cli.app.scenario import default_scenario_path
    from trident_cli.viz.figures import FIGURE_RUNS, PAPER_FIGURES, PAPER_SCENARIOS

    wanted = set()
    for fig in only or PAPER_FIGURES:
        needs, extras = FIGURE_RUNS[fig]
        for spec in needs + extras:
            wanted.update(k for k in spec.split("|") if k in PAPER_SCENARIOS)
    runs_, marks = {}, {}
    for key in sorted(wanted):
        sc = load(
            default_scenario_path(PAPER_SCENARIOS[key]),
            "reshape" if key.startswith("fig6") or key == "fig5" else "translate",
        )
        run = (run_translate if sc.mode == "translate" else run_reshape)(sc, progress=progress, cancel=cancel)
        if run.status == errors.INTERRUPTED:
            raise Cancelled(f"interrupted while running {PAPER_SCENARIOS[key]}")
        runs_[key], marks[key] = run.recording_data(), figure_marks(run)
    return runs_, marks
