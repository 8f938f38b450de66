"""translate and reshape: load the scenario, check the outputs, run (streaming it live when asked), write the
recording and the figure, report, exit."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

from trident_cli.app import environment
from trident_cli.cli import render, report, signals, viewer
from trident_cli.cli.progress import Progress
from trident_cli.core import errors


def drive(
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
        from trident_cli.app import load, reshape_run, translate_run

        want = viewer.live_wanted(live)
        environment.check(
            "numba", *(["figures"] if figure is not None else []), *(["rerun"] if want or not no_record else [])
        )
        load.check_cycles(cycles)
        sc = load.load(scenario, mode)
        path, fig_path = _run_outputs(mode, scenario, sc.name, None if no_record else out, no_record, figure)
        stream = (
            viewer.open_live(live, sc.name, path) if want else None
        )  # before the run: an unreachable viewer is exit 2
        try:
            prog = Progress(not json_, mode)
            signals.state.mode = "flag"
            try:
                run = (translate_run.run_translate if mode == "translate" else reshape_run.run_reshape)(
                    sc,
                    cycles=cycles,
                    progress=prog,
                    cancel=signals.state.cancel,
                    **({"live": stream} if stream else {}),
                )
            finally:
                prog.close()
            signals.state.mode = "defer"  # from here on nothing is lost: write, print, exit
            viewer.then_serve(
                stream,
                lambda: _conclude(
                    mode, run, path, json_, open_, fig_path, stream, None if figure is None else Path(figure).suffix
                ),
            )
        finally:
            if stream is not None:
                stream.close()

    report.guard(json_, body)


def _figure_format(figure: Path, option: str = "--figure") -> None:
    """A figure path ends in a format matplotlib writes, and matplotlib is there (else bad input, exit 2)."""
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
    from trident_cli.app import load, outputs
    from trident_cli.app.scenario import DEFAULT_RESHAPE, DEFAULT_TRANSLATE, default_scenario_path

    wanted = []
    if not no_record:
        wanted.append(outputs.Output(load.default_output(out, name), "--out", "recording", "Or pass --no-record."))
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
    from trident_cli.app import paper_figures
    from trident_cli.app.outputs import shown
    from trident_cli.viz import figures

    try:
        figures.save_figure(figures.draw_run(run.recording_data(), paper_figures.figure_marks(run)), fig_path, fmt)
    except OSError as e:
        kept = f" The recording {run.recording} was written and is kept." if run.recording is not None else ""
        raise report.CliFailure(
            errors.INVALID_INPUT,
            f"--figure {shown(fig_path)}: could not write the figure "
            f"({e.strerror or e}); nothing of it was left behind.{kept} Free some "
            "space or choose another path.",
            run.as_json(),
        ) from None
    report.written.append(str(fig_path))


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
    """After the run: the recording (or the live stream's) and the figure written, the report printed, --open, exit."""
    from trident_cli.viz import rrd

    if run.status == errors.INTERRUPTED and signals.state.received is not None:
        run.message = f"{signals.state.what()}: " + run.message
    if live is not None:
        # the stream's own warnings (e.g. a viewer that went away) join the run's, in the recording too
        run.warnings.extend(w for w in live.warnings if w not in run.warnings)
        try:
            run.recording = live.finish(run.recording_data())
        except (OSError, ValueError, RuntimeError) as e:
            raise _write_failed(run, path, e) from None
        run.warnings.extend(w for w in live.warnings if w not in run.warnings)
        if viewer.cut_short(live) and run.status == errors.OK:
            run.status, run.message = errors.INTERRUPTED, viewer.cut_short(live)
    elif path is not None:
        try:
            run.recording = rrd.write_recording(path, run.recording_data())
        except (OSError, ValueError, RuntimeError) as e:
            raise _write_failed(run, path, e) from None
    if run.recording is not None:
        report.written.append(str(run.recording))
    if fig_path is not None:  # after the recording: a figure that cannot be written loses no recording
        _write_run_figure(run, fig_path, fig_fmt)
    payload = run.as_json()
    msg = run.message
    if run.recording is not None and run.status != errors.OK:
        msg = msg.rstrip(". ") + f". The recording {run.recording} holds the run up to there."
    elif run.recording is None and run.status == errors.INTERRUPTED:
        msg = msg.rstrip(". ") + ". No recording was written (--no-record)."
    if not json_:
        (render.print_translate if mode == "translate" else render.print_reshape)(run.sc, run, payload)
    if open_ and run.recording is not None:
        why = viewer.open_viewer(run.recording)
        if why is not None:
            report.err(f"warning: {why}")
            payload.setdefault("warnings", []).append(why)
    report.finish(run.status, msg, json_, payload)


def _write_failed(run, path: Path | None, e: Exception) -> report.CliFailure:
    """The recording could not be written: bad output (exit 2); after a signal, still the signal's code."""
    # (a RecordingNotWritten names the file and the fix itself)
    message = f"--out {path}: " + (
        str(e) if isinstance(e, errors.InvalidInput) else f"could not write the recording ({e})."
    )
    if run.status == errors.INTERRUPTED:  # the user's signal decides the exit code, the message says the rest
        return report.CliFailure(
            errors.INTERRUPTED, f"{run.message.rstrip('. ')}. {message} Nothing was written.", run.as_json()
        )
    return report.CliFailure(errors.INVALID_INPUT, message, run.as_json())
