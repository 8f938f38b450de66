"""Everything that talks to the terminal: the Typer commands, progress, JSON output, exit codes and signals.

Exit codes, the same for every command: 0 done; 1 ran, but the goal or target was not reached within
``gait.cycles`` (or Procedure 2 ended beyond ``reshape.tolerance``); 2 bad input (file, syntax,
validation, command-line arguments, a posture singular at the start, an unwritable output, a bad
environment variable, a stdout that is closed or fails); 3 stopped early at a singular posture; 130
interrupted (Ctrl-C), 143 terminated (SIGTERM); 141 stdout's reader left (a closed pipe, 128 + SIGPIPE:
the rest of the report is dropped quietly, files written stay); 70 a bug.

The commands only load, call :mod:`trident_cli.app.runs`, print and exit.  Signals: during a run the first
Ctrl-C or SIGTERM asks the run to stop at its next safe point (it keeps and records what it has), a
second one stops at once; while the results are written and printed signals are held back, so the
report is never cut in half and always tells what was written.
"""

from __future__ import annotations

import os
import signal
import sys

_SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
_SIGNAL_NAME = {signal.SIGINT: "interrupted (Ctrl-C)", signal.SIGTERM: "terminated (SIGTERM)"}


def _early_signal(signum, frame) -> None:  # pragma: no cover - exercised by a subprocess test
    """A signal while the program is still starting: nothing ran or was written, so leave at once."""
    if "--json" in sys.argv[1:]:
        os.write(
            1,
            b'{"status": "interrupted", "message": "'
            + _SIGNAL_NAME[signum].encode()
            + b' while starting; nothing was run or written"}\n',
        )
    os.write(2, b"trident: " + _SIGNAL_NAME[signum].encode() + b" while starting; nothing was run or written\n")
    os._exit(_SIGNAL_EXIT[signum])


if os.path.basename(sys.argv[0]) in ("trident", "trident.exe", "trident-script.py"):
    # launched as the console script: the imports below take ~0.1 s, and a Ctrl-C then must not print a traceback
    for _sig in _SIGNAL_EXIT:
        signal.signal(_sig, _early_signal)

import contextlib  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Annotated, NoReturn  # noqa: E402

import typer  # noqa: E402

try:  # typer >= 0.22 vendors click as typer._click: its exceptions are what the parser raises
    from typer._click import exceptions as _parser_errors  # noqa: E402
except ImportError:  # pragma: no cover - an older typer on the real click
    from click import exceptions as _parser_errors  # noqa: E402
from typer.core import TyperGroup  # noqa: E402

from trident_cli.app import environment
from trident_cli.app.text import fmt_vec, num
from trident_cli.cli.streams import EXIT_PIPE_CLOSED, StdoutLost  # noqa: E402
from trident_cli.core import errors  # noqa: E402
from trident_cli.core.meta import __version__

EXIT_OK, EXIT_NOT_REACHED, EXIT_BAD_INPUT, EXIT_SINGULAR, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: SIGTERM: 128 + 15, as a shell reports it.
EXIT_TERMINATED = 143
#: A bug in trident (an exception nobody anticipated): EX_SOFTWARE of sysexits.h.
EXIT_INTERNAL = 70
_EXIT_OF_STATUS = {
    errors.OK: EXIT_OK,
    errors.NOT_REACHED: EXIT_NOT_REACHED,
    errors.SINGULAR: EXIT_SINGULAR,
    errors.INTERRUPTED: EXIT_INTERRUPTED,
    errors.INVALID_INPUT: EXIT_BAD_INPUT,
    errors.FAILED: EXIT_NOT_REACHED,
    errors.ERROR: EXIT_INTERNAL,
}
#: The longest message printed (a message stays one readable paragraph).
MAX_MESSAGE = 2000


class _Signals:
    """SIGINT and SIGTERM while a command runs.

    ``mode``: "raise" (nothing to keep: stop at once), "flag" (a run that reads :meth:`cancel` at safe
    points: the first signal asks it to stop, a second stops at once), "defer" (results are being written
    or printed: only note it).
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self.count = 0  #: signals received (a served viewer waits for the next one)
        self.late = 0  #: signals received while results were written: they cut a blocked wait short
        self.mode = "raise"
        self.installed = False
        #: In "flag" mode, called on the second signal instead of raising (a sweep while Dask works in this
        #: process, where an exception could interrupt Dask mid-call): it reports and leaves the process.
        self.hard_stop: Callable[[], None] | None = None

    def install(self) -> None:
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in _SIGNAL_EXIT:
                signal.signal(sig, self._handle)
            self.installed = True

    def _handle(self, signum, frame) -> None:
        self.count += 1
        first = self.received is None
        if first:
            self.received = signum
        if self.mode == "defer":
            self.late += 1
        if self.mode == "defer" or (self.mode == "flag" and first):
            return
        if self.mode == "flag" and self.hard_stop is not None:
            self.hard_stop()  # it leaves the process, or holds the stop for a moment when leaving is unsafe
            return
        raise KeyboardInterrupt

    def cancel(self) -> bool:
        return self.received is not None

    def exit_code(self) -> int:
        return _SIGNAL_EXIT.get(self.received, EXIT_INTERRUPTED)

    def what(self) -> str:
        return _SIGNAL_NAME.get(self.received, _SIGNAL_NAME[signal.SIGINT])


_signals = _Signals()
_emitted = False  # one JSON object per process, whatever happens
_written: list[str] = []  # the files written so far (named when stdout fails afterwards)


class _Group(TyperGroup):
    """Argument-parser errors follow the same rules as every other error: exit 2, one paragraph, and with
    ``--json`` exactly one JSON object on stdout."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        global _emitted
        _emitted = False
        _written.clear()
        argv = list(sys.argv[1:] if args is None else args)
        try:
            code = self._outcome(argv, prog_name, complete_var, **extra)
            if standalone_mode:
                sys.stdout.flush()  # a pipe's last block is written here: its failure is reported like any other
        except StdoutLost as e:  # also while an error above was being reported
            code = _stdout_lost(e)
        if standalone_mode:
            sys.exit(code)
        return code

    def _outcome(self, argv: list[str], prog_name, complete_var, **extra) -> int:
        json_mode = "--json" in argv
        try:
            rv = super().main(args=argv, prog_name=prog_name, complete_var=complete_var, standalone_mode=False, **extra)
            return rv if isinstance(rv, int) else 0
        except _parser_errors.NoArgsIsHelpError as e:
            typer.echo(e.ctx.get_help() if e.ctx is not None else str(e))
            return EXIT_OK
        except _parser_errors.UsageError as e:
            cmd = e.ctx.command_path if e.ctx is not None else "trident"
            return _report(errors.INVALID_INPUT, f"{e.format_message()} (see `{cmd} --help`)", json_mode)
        except (typer.Abort, KeyboardInterrupt):
            return _report(
                errors.INTERRUPTED, f"{_signals.what()}; nothing was written", json_mode, code=_signals.exit_code()
            )
        except _parser_errors.ClickException as e:
            return _report(errors.INVALID_INPUT, e.format_message(), json_mode)


def _stdout_lost(e: StdoutLost) -> int:
    """stdout cannot take the report (see :mod:`trident_cli.cli.streams`): quietly 141 when its reader left, else
    exit 2 with one line on stderr; the files written so far stay."""
    if e.pipe_closed:
        return EXIT_PIPE_CLOSED
    kept = f"; written and kept: {', '.join(_written)}" if _written else ""
    _err(f"cannot write the report to stdout ({e}){kept}. Send stdout to a file or a pipe that can take it.")
    return EXIT_BAD_INPUT


app = typer.Typer(
    name="trident",
    cls=_Group,
    help="Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: rendering it with rich imports ~0.15 s of modules for a screen of text
)

ScenarioArg = Annotated[
    Path | None,
    typer.Argument(
        help="scenario file (.toml); default: the paper's scenario shipped with trident", show_default=False
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="print one JSON object on stdout instead of the report")]
OutOpt = Annotated[
    Path | None, typer.Option("--out", help="recording path (default: recordings/<name>.rrd)", show_default=False)
]
CyclesOpt = Annotated[
    int | None, typer.Option("--cycles", help="override gait.cycles (1 to 1,000,000)", show_default=False)
]
NoRecordOpt = Annotated[bool, typer.Option("--no-record", help="do not write a recording")]
OpenOpt = Annotated[bool, typer.Option("--open", help="open the recording in the Rerun viewer")]
FigureOpt = Annotated[
    Path | None,
    typer.Option(
        "--figure",
        help="also draw the run as a figure (.png, .svg or .pdf; needs the figures extra)",
        show_default=False,
    ),
]
_LIVE = "Live viewing"
SpawnOpt = Annotated[
    bool,
    typer.Option(
        "--spawn",
        rich_help_panel=_LIVE,
        help="start a Rerun viewer (the `rerun` that comes with rerun-sdk) and stream the run to it while it goes",
    ),
]
ConnectOpt = Annotated[
    bool,
    typer.Option(
        "--connect",
        rich_help_panel=_LIVE,
        help="stream the run while it goes to a Rerun viewer that is already running, at --url",
    ),
]
UrlOpt = Annotated[
    str | None,
    typer.Option(
        "--url",
        rich_help_panel=_LIVE,
        show_default=False,
        help="the viewer's address for --connect (default: rerun+http://127.0.0.1:9876/proxy, Rerun's local address)",
    ),
]
ServeOpt = Annotated[
    bool,
    typer.Option(
        "--serve",
        rich_help_panel=_LIVE,
        help="serve a web viewer and stream the run to it (for a machine without a "
        "display); its URL is printed on stderr; it keeps serving after the run "
        "until Ctrl-C",
    ),
]
GrpcPortOpt = Annotated[
    int,
    typer.Option(
        "--grpc-port",
        rich_help_panel=_LIVE,
        min=1,
        max=65535,
        help="port of the viewer that --spawn starts, or of --serve's gRPC server",
    ),
]
WebPortOpt = Annotated[
    int, typer.Option("--web-port", rich_help_panel=_LIVE, min=1, max=65535, help="port of --serve's web viewer")
]


class CliFailure(Exception):
    """A failure to report: a status, a one-paragraph message and an exit code."""

    def __init__(self, status: str, message: str, payload: dict | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.payload = payload or {}


def _short(message: str) -> str:
    message = " ".join(str(message).split())
    if len(message) <= MAX_MESSAGE:
        return message
    return message[: MAX_MESSAGE - 60].rstrip() + f" … ({len(message) - MAX_MESSAGE + 60} more characters)"


def _emit_json(obj: dict) -> None:
    global _emitted
    from trident_cli.app.runs import write_json

    if _emitted:
        return
    _emitted = True
    try:
        write_json(obj, sys.stdout)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader left (e.g. `| head`): nothing more to say on stdout
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces the closed stream for the rest of the run


def _err(message: str) -> None:
    try:
        typer.echo(f"trident: {message}", err=True)
    except OSError:  # stderr itself fails (2>/dev/full): there is nowhere left to tell; the exit code still does
        pass


def _report(status: str, message: str, json_mode: bool, payload: dict | None = None, code: int | None = None) -> int:
    """Print the outcome (JSON on stdout when asked, the message on stderr unless done) and return the exit code."""
    if status not in _EXIT_OF_STATUS:  # an unknown status is a bug, and said so
        status, message = errors.ERROR, f"internal error (unknown status {status!r}): {message}"
    message = _short(message)
    if code is None:
        code = _EXIT_OF_STATUS[status]
    if json_mode:
        base = {"status": status, "message": message}
        base.update(payload or {})
        _emit_json(base)
    if code != EXIT_OK:
        _err(message)
    return code


def _finish(status: str, message: str, json_mode: bool, payload: dict | None = None) -> NoReturn:
    code = None
    if status == errors.INTERRUPTED and _signals.received is not None:
        code = _signals.exit_code()
    raise typer.Exit(_report(status, message, json_mode, payload, code))


def _guard(json_mode: bool, body: Callable[[], None], failure_payload: dict | None = None) -> None:
    """Run a command body, turning every anticipated failure into a message and an exit code."""
    from trident_cli.app.scenario import ScenarioError
    from trident_cli.model.kinematics import SingularPostureError

    global _emitted
    _emitted = False
    _signals.mode = "raise"  # nothing of this command is kept yet: a signal stops it at once
    try:
        body()
    except (typer.Exit, StdoutLost):
        raise
    except CliFailure as f:
        payload = dict(failure_payload or {})
        payload.update(f.payload)
        _finish(f.status, f.message, json_mode, payload)
    except (ScenarioError, errors.InvalidInput) as e:
        _finish(errors.INVALID_INPUT, str(e), json_mode, failure_payload)
    except SingularPostureError as e:
        _finish(errors.INVALID_INPUT, f"the initial posture cannot be used: {e}", json_mode, failure_payload)
    except errors.Cancelled as e:
        _signals.mode = "defer"
        _finish(errors.INTERRUPTED, f"{_signals.what()}: {e}; nothing was written", json_mode, failure_payload)
    except KeyboardInterrupt:
        _signals.mode = "defer"
        _finish(
            errors.INTERRUPTED,
            f"{_signals.what()} before the run could keep anything: nothing was written",
            json_mode,
            failure_payload,
        )
    except Exception as e:  # noqa: BLE001 - the last line of defence: no traceback for the user
        _finish(
            errors.ERROR,
            f"internal error, a bug in trident ({type(e).__name__}: {e}); please report it with the scenario file",
            json_mode,
            failure_payload,
        )
    finally:
        # the command has ended (its report is out, or on its way in the exception): a later signal, e.g. the
        # second of a double Ctrl-C arriving while the process exits, is only counted, never raised where no
        # handler is left to turn it into the documented exit code
        _signals.mode = "defer"


class _TestHold:
    """Test-only: hold a run at its progress reports until the test that started it releases it.

    Set by the environment variable :data:`TEST_HOLD_ENV` (unset, which is every normal use, this costs one
    ``is None`` test per progress report).  Its value is a folder.  At its n-th progress report (n = 1, 2, ...:
    a safe point, between two chunks, cycles or planning iterations, where ``cancel`` is read next) the run
    writes ``<folder>/held-<n>`` with the report's ``done total stage``, then waits until ``<folder>/go-<n>``
    exists: if that file says ``hold`` it holds again at the next report, else it runs on without holding.
    The subprocess tests use it to act (send a signal, close a viewer, look at a viewer's state) while the run
    is provably under way, instead of guessing how long it takes (tests/cli_helpers.py, ``Hold``).
    """

    def __init__(self, folder: str) -> None:
        self.folder = Path(folder)
        self.n = 0

    def __call__(self, done: int, total: int, stage: str | None) -> None:
        global _test_hold
        self.n += 1
        held = self.folder / f"held-{self.n}"
        tmp = held.with_name(f".{held.name}.tmp")
        tmp.write_text(f"{done} {total} {stage or ''}".strip() + "\n")
        os.replace(tmp, held)  # the test never reads half a line
        go = self.folder / f"go-{self.n}"
        while not go.exists():
            time.sleep(0.005)
        if go.read_text().strip() != "hold":
            _test_hold = None


#: The environment variable of :class:`_TestHold` (read here, once, and nowhere else).
TEST_HOLD_ENV = "TRIDENT_TEST_HOLD"
_test_hold = _TestHold(os.environ[TEST_HOLD_ENV]) if os.environ.get(TEST_HOLD_ENV) else None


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
        if _test_hold is not None:
            _test_hold(done, total, stage)
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < 1.0:
                return
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            self.bar = Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total)
        desc = self.label if stage is None else f"{self.label}: {stage}"
        self.bar.update(self.task, completed=done, total=total, description=desc)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


class _PointsProgress(_Progress):
    """The sweep's bar: points done, points per second (of this run's computing) and the time left."""

    def __call__(self, done: int, total: int, stage: str | None = None) -> None:
        if _test_hold is not None:
            _test_hold(done, total, stage)
        if not self.enabled:
            return
        if self.bar is None:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.first = done  # reused points come first: not part of the rate
            self.bar = Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total, rate="")
        dt = time.perf_counter() - self.t0
        rate = f"{(done - self.first) / dt:,.0f} points/s" if dt > 0 and done > self.first else ""
        self.bar.update(self.task, completed=done, total=total, rate=rate)


def _open_viewer(path: Path) -> str | None:
    """Start the Rerun viewer on ``path``; why it cannot open (one line, a warning), or None."""
    import subprocess

    why = _no_display()
    if why is not None:
        return f"--open: {why}, so the viewer was not started; open the recording where there is one: rerun {path}"
    try:
        subprocess.Popen([sys.executable, "-m", "rerun", str(path)], start_new_session=True)
    except OSError as e:
        return f"--open: could not start the Rerun viewer ({e}); open the recording with: rerun {path}"
    return None


def _no_display() -> str | None:
    """Why no window can open here (Linux and the BSDs: no X11 or Wayland display to reach), or None."""
    import socket

    if not sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return None
    wayland = os.environ.get("WAYLAND_DISPLAY")
    if wayland:
        runtime = os.environ.get("XDG_RUNTIME_DIR") or f"/run/user/{os.getuid()}"
        sock = Path(wayland) if os.path.isabs(wayland) else Path(runtime) / wayland
        if sock.exists():
            return None
    x11 = os.environ.get("DISPLAY", "")
    host, _, number = x11.rpartition(":")
    number = number.split(".")[0]
    if not x11 and not wayland:
        return "there is no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    if number.isdigit():
        if host in ("", "unix") and Path(f"/tmp/.X11-unix/X{number}").exists():
            return None
        if host not in ("", "unix"):
            try:
                with socket.create_connection((host, 6000 + int(number)), timeout=0.5):
                    return None
            except OSError:
                pass
    shown = "; ".join(f"{k}={_printable(os.environ[k])!r}" for k in ("DISPLAY", "WAYLAND_DISPLAY") if os.environ.get(k))
    return f"no display answers ({shown})"


@app.callback()
def _root() -> None:
    """Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino)."""


@app.command()
def version() -> None:
    """Print the version."""
    typer.echo(__version__)


@app.command()
def schema(sweep_: Annotated[bool, typer.Option("--sweep", help="the schema of sweep files instead")] = False) -> None:
    """Print the JSON Schema of the scenario format, or with --sweep of the sweep format (for editors)."""
    if sweep_:
        from trident_cli.sweep import sweep_schema

        typer.echo(json.dumps(sweep_schema(), indent=2))
        return
    from trident_cli.app.scenario import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))


# ---------------------------------------------------------------------------------------------
# analyze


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
    g.add_row("kappa (k12, k23, k31)", fmt_vec([k.k12, k.k23, k.k31]))
    g.add_row("K1", fmt_vec(rep.gait.K1))
    g.add_row("K2", fmt_vec(rep.gait.K2))
    g.add_row("epsilon, omega", f"{rep.gait.epsilon:g}, {rep.gait.omega:g}")
    g.add_row("predicted Δw per cycle (area rule)", fmt_vec(rep.predicted_displacement, 5))
    if rep.exact_displacement is not None:
        g.add_row("exact Δw per cycle (on the orbit)", fmt_vec(rep.exact_displacement, 5))
    con.print(g)
    e = Table(title="First-order hinge equilibria (eq. (19)-(22))", header_style="bold")
    for col in ("phi_.2*", "spectral radius", "verdict", "residual", "root multiplicity"):
        e.add_column(col)
    for eq in rep.equilibria:
        color = {"stable": "green", "unstable": "red", "marginal": "yellow"}[eq.verdict]
        e.add_row(
            fmt_vec(eq.hinge),
            num(eq.spectral_radius, 6),
            f"[{color}]{eq.verdict}[/{color}]",
            f"{eq.residual:.1e}",
            ",".join(map(str, eq.multiplicity)),
        )
    con.print(e)
    if rep.exact_cycle is not None:
        o = rep.exact_cycle
        x = _kv_table("Exact periodic orbit of the hinges (Poincaré map, Newton)")
        x.add_row("fixed point phi_.2", fmt_vec(o.hinge, 6))
        x.add_row("Floquet multipliers", ", ".join(f"{num(z.real, 6)}{z.imag:+.2e}j" for z in o.multipliers))
        x.add_row("|multipliers|", fmt_vec([abs(z) for z in o.multipliers], 6))
        x.add_row("Newton", o.message)
        con.print(x)
    else:
        con.print(f"Exact periodic orbit: none ({rep.exact_reason})")
    _print_maps(con, rep)
    for w in d["warnings"]:
        con.print(f"[yellow]warning:[/yellow] {w}")


def _print_maps(con, rep) -> None:
    from rich.table import Table

    m = rep.exact_maps
    if m is None or m.status != "ok":
        con.print(f"Closed-form maps: none ({rep.exact_maps_reason})")
        return
    for title, ms in (("roots", m.root_maps), ("hinges", m.branch_maps)):
        if not ms:
            continue
        t = Table(
            title=f"Exact one-cycle maps of the {title} (Möbius maps of tan(φ/2), closed form)", header_style="bold"
        )
        for col in ("branch", "class", "fixed points", "multipliers", "rotation number"):
            t.add_column(col)
        for i, b in enumerate(ms):
            t.add_row(
                str(i + 1),
                b.cls,
                fmt_vec(b.fixed_points, 6),
                fmt_vec(b.multipliers, 6),
                f"{b.rotation_number + 0.0:.6g}",
            )
        con.print(t)
        if title == "hinges":
            for i, b in enumerate(ms):
                con.print(f"  branch {i + 1}: {b.basin()}")
    if m.exact_cycles:
        t = Table(title="Every exact periodic orbit of the hinges", header_style="bold")
        for col in ("phi_.2", "multipliers", "stable"):
            t.add_column(col)
        for c in m.exact_cycles:
            t.add_row(fmt_vec(c.hinge, 6), fmt_vec(c.multipliers, 6), "yes" if c.stable else "no")
        con.print(t)
    if rep.exact_maps_reason:
        con.print(rep.exact_maps_reason)


@app.command()
def analyze(scenario: ScenarioArg = None, json_: JsonOpt = False) -> None:
    """Analyse a scenario: LARC rank, singularity margin, gait, area-rule prediction, equilibria, exact orbit."""

    def body() -> None:
        from trident_cli.app.runs import load, run_analyze

        environment.check("numba")
        rep = run_analyze(load(scenario, "analyze"))
        _signals.mode = "defer"
        if json_:
            out = {"status": errors.OK, "message": "analysis complete"}
            out.update(rep.as_json())
            _emit_json(out)
        else:
            _print_analysis(rep)

    _guard(json_, body)


# ---------------------------------------------------------------------------------------------
# translate and reshape


def _drive(
    mode: str,
    scenario: Path | None,
    out: Path | None,
    cycles: int | None,
    no_record: bool,
    json_: bool,
    open_: bool,
    figure: Path | None = None,
    live: dict | None = None,
) -> None:
    """What `translate` and `reshape` share: load the scenario, run it (streaming it live when asked), record,
    report, exit."""

    def body() -> None:
        from trident_cli.app import runs

        want = _live_wanted(live)
        environment.check(
            "numba", *(["figures"] if figure is not None else []), *(["rerun"] if want or not no_record else [])
        )
        runs.check_cycles(cycles)
        sc = runs.load(scenario, mode)
        path, fig_path = _run_outputs(mode, scenario, sc.name, None if no_record else out, no_record, figure)
        stream = _open_live(live, sc.name, path) if want else None  # before the run: an unreachable viewer is exit 2
        try:
            prog = _Progress(not json_, mode)
            _signals.mode = "flag"
            try:
                run = (runs.run_translate if mode == "translate" else runs.run_reshape)(
                    sc, cycles=cycles, progress=prog, cancel=_signals.cancel, **({"live": stream} if stream else {})
                )
            finally:
                prog.close()
            _signals.mode = "defer"  # from here on nothing is lost: write, print, exit
            _then_serve(
                stream,
                lambda: _conclude(
                    mode, run, path, json_, open_, fig_path, stream, None if figure is None else Path(figure).suffix
                ),
            )
        finally:
            if stream is not None:
                stream.close()

    _guard(json_, body)


def _then_serve(stream, report: Callable[[], NoReturn]) -> NoReturn:
    """Report (which exits); with --serve, keep serving the web viewer first, until the next signal."""
    try:
        report()
    except typer.Exit:
        if stream is not None and stream.serving:
            _serve_until_signal(stream)
        raise


def _live_wanted(live: dict | None) -> bool:
    """Whether a live stream is asked for (and the live options are consistent)."""
    if not live:
        return False
    chosen = [f"--{k}" for k in ("spawn", "connect", "serve") if live.get(k)]
    if len(chosen) > 1:
        raise errors.InvalidInput(f"{' and '.join(chosen)}: choose one of --spawn, --connect and --serve.")
    if live.get("url") is not None and not live.get("connect"):
        raise errors.InvalidInput(
            f"--url {_printable(live['url'])}: the address is for --connect; add --connect (or leave --url out)."
        )
    return bool(chosen)


def _open_live(live: dict, name: str, path: Path | None, kind: str = "run"):
    """The live stream (``kind`` "run": a :class:`~trident_cli.viz.record.LiveRecording`, "atlas": a sweep's
    :class:`~trident_cli.viz.record.LiveAtlas`); an unreachable viewer is a :class:`~trident_cli.viz.record.LiveError`."""
    from trident_cli.viz import record

    if "RUST_LOG" not in os.environ and "rerun_bindings" not in sys.modules:
        # a viewer that goes away is reported once, in the run's warnings; not by Rerun on every flush tick
        os.environ["RUST_LOG"] = "warn,re_sdk::recording_stream=off,re_grpc_client=off"

    stream = (record.LiveAtlas if kind == "atlas" else record.LiveRecording)(
        name,
        path,
        connect=(live.get("url") or record.DEFAULT_URL) if live.get("connect") else None,
        spawn=bool(live.get("spawn")),
        serve=bool(live.get("serve")),
        grpc_port=live.get("grpc_port", 9876),
        web_port=live.get("web_port", 9090),
        on_warning=lambda m: _err(f"warning: {m}"),
        stop=lambda: _signals.late > 0,
    )
    if stream.web_url is not None:
        _err(
            f"web viewer: {stream.web_url} (the {'sweep' if kind == 'atlas' else 'run'} streams to it; it keeps "
            f"serving after the {'sweep' if kind == 'atlas' else 'run'} until Ctrl-C)"
        )
    return stream


def _printable(text: str) -> str:
    from trident_cli.viz.record import printable

    return printable(text)


def _cut_short(stream, what: str = "run") -> str | None:
    """What to say when a signal cut the last wait on the viewer short (the run itself was complete), else None."""
    if stream is None or not stream.stopped:
        return None
    return (
        f"{_signals.what()} while the last data went to the viewer at {stream.url}: streaming stopped there; "
        f"the {what} itself was complete"
    )


def _serve_until_signal(stream) -> None:
    """Keep a served web viewer up after the run, until the next Ctrl-C or SIGTERM."""
    _err(f"serving the web viewer at {stream.web_url}; press Ctrl-C to stop")
    seen = _signals.count
    while _signals.count == seen and stream.serving:
        time.sleep(0.1)


def _figure_format(figure: Path, option: str = "--figure") -> None:
    from trident_cli.viz.figures import FORMATS, FiguresUnavailable, _mpl

    suffix = figure.suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise errors.InvalidInput(
            f"{option} {figure}: give a file name ending in " + ", ".join(f".{f}" for f in FORMATS) + "."
        )
    try:
        _mpl()
    except FiguresUnavailable as e:
        raise errors.InvalidInput(f"{option} {figure}: {e}") from None


def _run_outputs(
    mode: str, scenario: Path | None, name: str, out: Path | None, no_record: bool, figure: Path | None
) -> tuple[Path | None, Path | None]:
    """translate's and reshape's outputs (the recording, the figure), checked together against the scenario file
    before the run (:mod:`trident_cli.app.outputs`)."""
    from trident_cli.app import outputs, runs
    from trident_cli.app.scenario import DEFAULT_RESHAPE, DEFAULT_TRANSLATE, default_scenario_path

    wanted = []
    if not no_record:
        wanted.append(outputs.Output(runs.default_output(out, name), "--out", "recording", "Or pass --no-record."))
    if figure is not None:
        _figure_format(figure)
        wanted.append(outputs.Output(Path(figure), "--figure", "figure"))
    src = (
        scenario
        if scenario is not None
        else default_scenario_path(DEFAULT_RESHAPE if mode == "reshape" else DEFAULT_TRANSLATE)
    )
    paths = iter(outputs.check_outputs(wanted, [("the scenario file", src)]))
    return (None if no_record else next(paths)), (None if figure is None else next(paths))


def _write_run_figure(run, fig_path: Path, fmt: str | None = None) -> None:
    """``--figure``: written under a temporary name and renamed (:func:`trident_cli.viz.figures.save_figure`), so a
    full disk leaves nothing half-written; a failure is exit 2 and names what was kept.  ``fmt``: the suffix
    the user typed (checked before the run), which a symlinked target's own name must not override."""
    from trident_cli.app import runs
    from trident_cli.app.outputs import shown
    from trident_cli.viz import figures

    try:
        figures.save_figure(figures.draw_run(run.recording_data(), runs.figure_marks(run)), fig_path, fmt)
    except OSError as e:
        kept = f" The recording {run.recording} was written and is kept." if run.recording is not None else ""
        raise CliFailure(
            errors.INVALID_INPUT,
            f"--figure {shown(fig_path)}: could not write the figure "
            f"({e.strerror or e}); nothing of it was left behind.{kept} Free some "
            "space or choose another path.",
            run.as_json(),
        ) from None
    _written.append(str(fig_path))


def _conclude(
    mode: str,
    run,
    path: Path | None,
    json_: bool,
    open_: bool,
    fig_path: Path | None = None,
    live=None,
    fig_fmt: str | None = None,
) -> NoReturn:
    from trident_cli.viz import record

    if run.status == errors.INTERRUPTED and _signals.received is not None:
        run.message = f"{_signals.what()}: " + run.message
    if live is not None:
        # the stream's own warnings (e.g. a viewer that went away) join the run's, in the recording too
        run.warnings.extend(w for w in live.warnings if w not in run.warnings)
        try:
            run.recording = live.finish(run.recording_data())
        except (OSError, ValueError, RuntimeError) as e:
            raise _write_failed(run, path, e) from None
        run.warnings.extend(w for w in live.warnings if w not in run.warnings)
        if _cut_short(live) and run.status == errors.OK:
            run.status, run.message = errors.INTERRUPTED, _cut_short(live)
    elif path is not None:
        try:
            run.recording = record.write_recording(path, run.recording_data())
        except (OSError, ValueError, RuntimeError) as e:
            raise _write_failed(run, path, e) from None
    if run.recording is not None:
        _written.append(str(run.recording))
    if fig_path is not None:  # after the recording: a figure that cannot be written loses no recording
        _write_run_figure(run, fig_path, fig_fmt)
    payload = run.as_json()
    msg = run.message
    if run.recording is not None and run.status != errors.OK:
        msg = msg.rstrip(". ") + f". The recording {run.recording} holds the run up to there."
    elif run.recording is None and run.status == errors.INTERRUPTED:
        msg = msg.rstrip(". ") + ". No recording was written (--no-record)."
    if not json_:
        (_print_translate if mode == "translate" else _print_reshape)(run.sc, run, payload)
    if open_ and run.recording is not None:
        why = _open_viewer(run.recording)
        if why is not None:
            _err(f"warning: {why}")
            payload.setdefault("warnings", []).append(why)
    _finish(run.status, msg, json_, payload)


def _write_failed(run, path: Path | None, e: Exception) -> CliFailure:
    """The recording could not be written: bad output (exit 2); after a signal, still the signal's code."""
    # (a RecordingNotWritten names the file and the fix itself)
    message = f"--out {path}: " + (
        str(e) if isinstance(e, errors.InvalidInput) else f"could not write the recording ({e})."
    )
    if run.status == errors.INTERRUPTED:  # the user's signal decides the exit code, the message says the rest
        return CliFailure(
            errors.INTERRUPTED, f"{run.message.rstrip('. ')}. {message} Nothing was written.", run.as_json()
        )
    return CliFailure(errors.INVALID_INPUT, message, run.as_json())


@app.command()
def translate(
    scenario: ScenarioArg = None,
    out: OutOpt = None,
    cycles: CyclesOpt = None,
    no_record: NoRecordOpt = False,
    json_: JsonOpt = False,
    open_: OpenOpt = False,
    figure: FigureOpt = None,
    spawn: SpawnOpt = False,
    connect: ConnectOpt = False,
    url: UrlOpt = None,
    serve: ServeOpt = False,
    grpc_port: GrpcPortOpt = 9876,
    web_port: WebPortOpt = 9090,
) -> None:
    """Procedure 1: design a translation gait (or run an explicit one, or reach a goal), simulate, record.

    With --spawn, --connect or --serve the run streams to a Rerun viewer while it goes (the file is still
    written, unless --no-record).
    """
    _drive(
        "translate",
        scenario,
        out,
        cycles,
        no_record,
        json_,
        open_,
        figure,
        dict(spawn=spawn, connect=connect, url=url, serve=serve, grpc_port=grpc_port, web_port=web_port),
    )


def _print_translate(sc, run, payload: dict) -> None:
    from rich.console import Console

    con = Console()
    res = run.result
    t = _kv_table(f"trident translate  {sc.name}")
    t.add_row("gait", run.gait_source)
    if payload["kappa"] is not None:
        k = payload["kappa"]
        t.add_row("kappa (k12, k23, k31)", fmt_vec([k["k12"], k["k23"], k["k31"]]))
    if payload["K1"] is not None:
        t.add_row("K1, K2", f"{fmt_vec(payload['K1'])}  {fmt_vec(payload['K2'])}")
    if run.requested is not None:
        t.add_row("requested Δw per cycle", fmt_vec(run.requested, 5))
    t.add_row("predicted Δw per cycle (first order)", fmt_vec(run.predicted, 5))
    if payload["measured_displacement_per_cycle"] is not None:
        t.add_row("measured Δw, first cycle", fmt_vec(payload["measured_displacement_per_cycle"], 5))
    eq = payload["equilibrium"]
    if eq is not None:
        t.add_row("stable hinge equilibrium (first order)", f"{fmt_vec(eq['hinge'])}, ρ = {num(eq['spectral_radius'])}")
    t.add_row("cycles completed", str(res.cycles))
    t.add_row("final pose [x, y, θ0]", fmt_vec(res.xi_end[-3:], 5))
    if run.goal is not None:
        fe = payload["goal"]["final_error"]
        t.add_row(
            "goal",
            f"{fmt_vec(run.goal)}; reached: {run.reached}; error " + (f"{fe:.2e}" if fe is not None else "(none)"),
        )
    t.add_row("time: integration, whole run", f"{run.simulate_s:.3f} s, {run.run_s:.3f} s")
    t.add_row("recording", payload["recording"] or "(none)")
    t.add_row("status", f"{run.status}: {run.message}")
    con.print(t)
    for w in run.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")


@app.command()
def reshape(
    scenario: ScenarioArg = None,
    out: OutOpt = None,
    cycles: CyclesOpt = None,
    no_record: NoRecordOpt = False,
    json_: JsonOpt = False,
    open_: OpenOpt = False,
    figure: FigureOpt = None,
    spawn: SpawnOpt = False,
    connect: ConnectOpt = False,
    url: UrlOpt = None,
    serve: ServeOpt = False,
    grpc_port: GrpcPortOpt = 9876,
    web_port: WebPortOpt = 9090,
) -> None:
    """Procedure 2 (or the exact method, or an explicit gait): change the shape with the pose unchanged.

    Procedure 2 splits gait.cycles into an M1 approach of reshape.approach_cycles (default gait.cycles // 6, a
    split tuned on the paper's problem only) and an M2 transfer; it ends with status not_reached (exit 1) when
    its final error exceeds reshape.tolerance. method = "exact" reaches a target exactly. With --spawn,
    --connect or --serve the planning's progress and then the motion stream to a Rerun viewer as they come.
    """
    _drive(
        "reshape",
        scenario,
        out,
        cycles,
        no_record,
        json_,
        open_,
        figure,
        dict(spawn=spawn, connect=connect, url=url, serve=serve, grpc_port=grpc_port, web_port=web_port),
    )


def _print_reshape(sc, run, payload: dict) -> None:
    from rich.console import Console

    con = Console()
    res = run.result
    t = _kv_table(f"trident reshape  {sc.name}")
    t.add_row("method", run.method)
    t.add_row("phases (first cycle)", ", ".join(f"{k}: {v}" for k, v in run.phases.items()))
    t.add_row("cycles completed", str(res.cycles))
    t.add_row("initial shape", fmt_vec(res.poincare[0, : sc.geometry().n_shape]))
    t.add_row("final shape", fmt_vec(res.xi_end[: sc.geometry().n_shape]))
    if run.method != "open loop":
        t.add_row("target shape", fmt_vec(run.target))
        t.add_row("final shape error (max, rad)", f"{run.final_shape_error:.3e}")
    t.add_row("pose drift", f"{run.pose_drift:.1e}")
    t.add_row("time: design, integration", f"{run.design_s:.2f} s, {run.simulate_s:.3f} s")
    t.add_row("recording", payload["recording"] or "(none)")
    t.add_row("status", f"{run.status}: {run.message}")
    con.print(t)
    for w in run.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")


# ---------------------------------------------------------------------------------------------
# figures


@app.command()
def figures(
    out_dir: Annotated[Path, typer.Option("--out-dir", help="folder for fig3 ... fig8")] = Path("figures"),
    format_: Annotated[str, typer.Option("--format", help="png, svg or pdf")] = "png",
    only: Annotated[
        str | None, typer.Option("--only", help="comma-separated subset, e.g. fig3,fig5", show_default=False)
    ] = None,
    json_: JsonOpt = False,
) -> None:
    """Redraw the paper's Figs. 3-8 from the shipped scenarios as publication figures (needs the figures extra)."""

    def body() -> None:
        from trident_cli.app import outputs, runs
        from trident_cli.viz import figures as F

        environment.check("numba", "figures", "tmp")
        fmt = format_.lower().lstrip(".")
        if fmt not in F.FORMATS:
            raise errors.InvalidInput(f"--format {format_}: choose one of {', '.join(F.FORMATS)}.")
        picks = [p.strip() for p in only.split(",") if p.strip()] if only else list(F.PAPER_FIGURES)
        bad = [p for p in picks if p not in F.PAPER_FIGURES]
        if bad or not picks:
            raise errors.InvalidInput(f"--only {only}: name figures among {', '.join(F.PAPER_FIGURES)}.")
        try:
            F._mpl()
        except F.FiguresUnavailable as e:
            raise errors.InvalidInput(str(e)) from None
        picks = [p for p in F.PAPER_FIGURES if p in picks]  # paper order, no duplicates, as they are written
        # every figure's path, before anything runs (not only the first: a later one may be a directory)
        targets = dict(
            zip(
                picks,
                outputs.check_outputs(
                    [outputs.Output(Path(out_dir) / f"{p}.{fmt}", "--out-dir", f"figure {p}") for p in picks]
                ),
            )
        )
        prog = _Progress(not json_, "figures")
        _signals.mode = "flag"
        t0 = time.perf_counter()
        try:
            data, marks = runs.paper_figure_runs(picks, progress=prog, cancel=_signals.cancel)
        finally:
            prog.close()
        _signals.mode = "defer"
        try:
            written = F.write_paper_figures(data, out_dir, fmt, picks, marks=marks, targets=targets)
        except F.FigureWriteError as e:
            kept = (
                f" The figure(s) written before it are complete and kept: {', '.join(map(str, e.written))}."
                if e.written
                else " No figure was written."
            )
            raise CliFailure(
                errors.INVALID_INPUT,
                f"--out-dir {outputs.shown(out_dir)}: could not write "
                f"{outputs.shown(e.path)} ({e.strerror}); "
                f"nothing of it was left behind.{kept} Free some space or choose "
                "another --out-dir.",
                {"figures": [str(w) for w in e.written], "format": fmt},
            ) from None
        _written.extend(str(w) for w in written)
        msg = f"wrote {len(written)} figure(s) to {out_dir} in {time.perf_counter() - t0:.1f} s"
        if not json_:
            for w in written:
                typer.echo(str(w))
        _finish(errors.OK, msg, json_, {"figures": [str(w) for w in written], "format": fmt})

    _guard(json_, body)


# ---------------------------------------------------------------------------------------------
# sweep


@app.command()
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="sweep file (.toml): a scenario file with a [sweep] table")],
    out: Annotated[
        Path | None, typer.Option("--out", help="the table (default: recordings/<name>.parquet)", show_default=False)
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="a running Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)",
            show_default=False,
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            min=1,
            max=4096,
            help="local worker processes (default: one per core); with --scheduler, wait for this many",
            show_default=False,
        ),
    ] = None,
    resume: Annotated[bool, typer.Option("--resume", help="reuse the finished chunks of an interrupted run")] = False,
    force: Annotated[bool, typer.Option("--force", help="run over 10^9 points, or discard old chunks")] = False,
    json_: JsonOpt = False,
    no_record: Annotated[bool, typer.Option("--no-record", help="do not write the atlas recording")] = False,
    spawn: SpawnOpt = False,
    connect: ConnectOpt = False,
    url: UrlOpt = None,
    serve: ServeOpt = False,
    grpc_port: GrpcPortOpt = 9876,
    web_port: WebPortOpt = 9090,
) -> None:
    """A stability atlas of the gait space: the exact analysis of every point of a sweep, on Dask, to Parquet.

    With --spawn, --connect or --serve the atlas streams to a Rerun viewer as chunks finish (the atlas file is
    still written, unless --no-record).
    """
    live = dict(spawn=spawn, connect=connect, url=url, serve=serve, grpc_port=grpc_port, web_port=web_port)

    def body() -> None:
        want = _live_wanted(live)
        environment.check("numba", "dask", "tmp", *(["rerun"] if want or not no_record else []))
        from trident_cli import sweep as sw

        stream = None
        spec = sw.load_sweep(sweep_file)
        table_out, atlas_out = _sweep_outputs(
            sweep_file, sw.default_output(spec) if out is None else Path(out), no_record
        )
        if want:
            # before the sweep: an unreachable viewer is exit 2, nothing computed
            stream = _open_live(live, f"{spec.name}-atlas", atlas_out, kind="atlas")
        try:
            if stream is not None:
                info = sw.spec_info(spec)
                info["groups"] = sw.atlas_groups(spec)
                stream.start(info)
            prog = _PointsProgress(not json_, "sweep")
            _signals.mode = "flag"
            stage = _sweep_stages(json_)
            stage("start")
            try:
                res = sw.run_sweep(
                    spec,
                    out=table_out,
                    scheduler=scheduler,
                    workers=workers,
                    resume=resume,
                    force=force,
                    record=not no_record and stream is None,
                    progress=prog,
                    cancel=_signals.cancel,
                    on_chunk=None if stream is None else stream.add,
                    stage=stage,
                )
            except KeyboardInterrupt:
                raise CliFailure(
                    errors.INTERRUPTED, f"{_signals.what()} twice: stopped at once; {_SWEEP_KEPT}"
                ) from None
            finally:
                _signals.hard_stop = None
                prog.close()
            _signals.mode = "defer"
            if stream is not None and res.status == errors.OK:
                table, info = sw.atlas_inputs(spec, Path(res.output))
                try:
                    path = stream.finish(table, info)
                except (OSError, ValueError, RuntimeError) as e:
                    raise CliFailure(
                        errors.INVALID_INPUT,
                        str(e) if isinstance(e, errors.InvalidInput) else f"could not write the atlas recording ({e}).",
                        res.as_json(),
                    ) from None
                res.recording = None if path is None else str(path)
                if _cut_short(stream, "sweep"):
                    res.status, res.message = errors.INTERRUPTED, _cut_short(stream, "sweep")
            _written.extend(p for p in (res.output, res.recording) if p is not None and res.status == errors.OK)
            if _signals.received is not None and res.status == errors.OK:  # past the last chunk: nothing to stop
                res.message += (
                    f"; {_signals.what()} came too late to stop the sweep: every chunk was done, so the "
                    "table was finished and the exit code is 0"
                )
            payload = res.as_json()
            if stream is not None:
                payload["warnings"] = list(stream.warnings)
            if not json_:
                typer.echo(res.message)
            _then_serve(stream, lambda: _finish(res.status, res.message, json_, payload))
        finally:
            if stream is not None:
                stream.close()

    _guard(json_, body)


def _sweep_outputs(sweep_file: Path, table: Path, no_record: bool) -> tuple[Path, Path | None]:
    """The sweep's table and atlas recording, checked before anything is computed or a viewer opened
    (:func:`trident_cli.app.outputs.sweep_outputs`: a table not ending in .parquet included)."""
    from trident_cli.app import outputs

    return outputs.sweep_outputs(table, sweep_file, not no_record)


_SWEEP_KEPT = "the chunks finished so far are kept, run again with --resume to finish"


def _sweep_stages(json_mode: bool) -> Callable[[str], None]:
    """What a second signal does in each stage of a sweep: from "assemble" to "close" no Dask call runs in this
    thread, so it may raise (the assembly then removes its temporary table); while the cluster starts ("cluster")
    it is held until the cluster runs ("compute"): leaving while multiprocessing launches a worker breaks the
    launch on stderr; at any other time it leaves at once."""
    held = []

    def exit_now() -> None:
        _sweep_exit_now(json_mode)

    def stage(name: str) -> None:
        if name == "cluster":
            _signals.hard_stop = lambda: held.append(True)
        elif name == "assemble":
            _signals.hard_stop = None
        else:
            _signals.hard_stop = exit_now
            if held:
                exit_now()

    return stage


def _sweep_exit_now(json_mode: bool) -> NoReturn:
    """A second signal while a sweep's Dask calls run in this thread: report and leave the process at once.

    Raising there would interrupt Dask mid-call (distributed then prints an UnboundLocalError traceback from
    its event loop).  Nothing is lost: every finished part is already on disk (written under a temporary
    name and renamed), and the kernel releases the parts folder's lock.  Raw writes: the handler may run
    while the main thread is inside a write to stderr."""
    global _emitted
    for sig in _SIGNAL_EXIT:  # a third signal must not start a second report (signals are process-wide)
        signal.signal(sig, signal.SIG_IGN)
    message = _short(f"{_signals.what()} twice: stopped at once; {_SWEEP_KEPT}")
    emitted, _emitted = _emitted, True
    with contextlib.suppress(OSError):
        if json_mode and not emitted:
            os.write(1, (json.dumps({"status": errors.INTERRUPTED, "message": message}) + "\n").encode())
        os.write(2, f"trident: {message}\n".encode(errors="replace"))
    # the workers are killed last, just before leaving: a nanny that saw its worker die would start another,
    # with new semaphores that nothing unlinks (the resource tracker then warns about them on stderr)
    with contextlib.suppress(Exception):
        _unlink_semaphores()
    with contextlib.suppress(Exception):
        _kill_local_workers()
    os._exit(_signals.exit_code())


def _kill_local_workers() -> None:
    """SIGKILL the local cluster's worker processes.  Left to die with this process, they would first see the
    scheduler go and log a traceback on the stderr they share; a part one was writing is a temporary file,
    which the next run removes."""
    import multiprocessing

    for child in multiprocessing.active_children():
        with contextlib.suppress(OSError):
            os.kill(child.pid, signal.SIGKILL)


def _unlink_semaphores() -> None:
    """What a normal exit runs first (multiprocessing's finalizers of priority >= 0): the semaphores of the local
    cluster's process handles unlinked, or multiprocessing's resource tracker warns about them on stderr."""
    from multiprocessing import util

    util._run_finalizers(0)


def main() -> None:
    """The console script: its standard streams (:mod:`trident_cli.cli.streams`), handlers for SIGINT and SIGTERM,
    a line before a first compilation, then the commands (each checks the environment variables it uses first:
    :mod:`trident_cli.app.environment`)."""
    from trident_cli.cli import streams
    from trident_cli.core import compile_notice

    if streams.install():
        _err(
            "stdout is closed, so the report has nowhere to go; nothing was run. Redirect it instead (e.g. "
            ">/dev/null to discard the report)."
        )
        sys.exit(EXIT_BAD_INPUT)

    _signals.install()
    compile_notice.set_hook(lambda line: typer.echo(line, err=True))  # once, before a first compilation
    try:
        app()
    except SystemExit as e:
        # everything is said: a signal from here on must not change the exit code (at shutdown Python puts
        # the default handlers back, and a late SIGINT would end the process as -2)
        for sig in _SIGNAL_EXIT:
            signal.signal(sig, signal.SIG_IGN)
        record = sys.modules.get("trident_cli.viz.record")
        if record is not None and record.abandoned():
            # a viewer stream is still blocked inside Rerun, whose exit handler would wait for it for ever:
            # everything was said, so leave now, with the code
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(e.code if isinstance(e.code, int) else EXIT_INTERNAL if e.code else EXIT_OK)
        raise


if __name__ == "__main__":
    main()
