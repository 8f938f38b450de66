"""sweep: a stability atlas on Dask to Parquet, streamed live when asked, and what a signal does in each stage.

A first signal asks the sweep to stop after the chunks under way (they are kept for ``--resume``); a second
one stops at once, in the way each stage allows (:func:`_stages`).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

import typer

from trident_cli.app import environment
from trident_cli.cli import report, signals, viewer
from trident_cli.cli.progress import PointsProgress
from trident_cli.core import errors

_SWEEP_KEPT = "the chunks finished so far are kept, run again with --resume to finish"


def run_sweep_command(
    sweep_file: Path,
    out: Path | None,
    scheduler: str | None,
    workers: int | None,
    resume: bool,
    force: bool,
    json_: bool,
    no_record: bool,
    live: dict,
) -> None:
    """Check the outputs and open the viewer before anything is computed; run the sweep; finish the atlas; report;
    exit."""

    def body() -> None:
        want = viewer.live_wanted(live)
        environment.check("numba", "dask", "tmp", *(["rerun"] if want or not no_record else []))
        from trident_cli import sweep as sw

        stream = None
        spec = sw.load_sweep(sweep_file)
        table_out, atlas_out = _sweep_outputs(
            sweep_file, sw.default_output(spec) if out is None else Path(out), no_record
        )
        if want:
            # before the sweep: an unreachable viewer is exit 2, nothing computed
            stream = viewer.open_live(live, f"{spec.name}-atlas", atlas_out, kind="atlas")
        try:
            res = _compute(
                spec,
                table_out,
                stream,
                json_,
                scheduler=scheduler,
                workers=workers,
                resume=resume,
                force=force,
                record=not no_record and stream is None,
            )
            signals.state.mode = "defer"
            if stream is not None and res.status == errors.OK:
                _finish_atlas(spec, stream, res)
            _conclude(res, stream, json_)
        finally:
            if stream is not None:
                stream.close()

    report.guard(json_, body)


def _sweep_outputs(sweep_file: Path, table: Path, no_record: bool) -> tuple[Path, Path | None]:
    """The sweep's table and atlas recording, checked before anything is computed or a viewer opened
    (:func:`trident_cli.app.outputs.sweep_outputs`: a table not ending in .parquet included)."""
    from trident_cli.app import outputs

    return outputs.sweep_outputs(table, sweep_file, not no_record)


def _compute(
    spec,
    table_out: Path,
    stream,
    json_: bool,
    *,
    scheduler: str | None,
    workers: int | None,
    resume: bool,
    force: bool,
    record: bool,
):
    """Run the sweep with its progress bar, a first signal read at safe points and a second one handled by stage
    (:func:`_stages`); its chunks go to the live atlas as they finish."""
    from trident_cli import sweep as sw

    if stream is not None:
        info = sw.spec_info(spec)
        info["groups"] = sw.atlas_groups(spec)
        stream.start(info)
    prog = PointsProgress(not json_, "sweep")
    signals.state.mode = "flag"
    stage = _stages(json_)
    stage("start")
    try:
        return sw.run_sweep(
            spec,
            out=table_out,
            scheduler=scheduler,
            workers=workers,
            resume=resume,
            force=force,
            record=record,
            progress=prog,
            cancel=signals.state.cancel,
            on_chunk=None if stream is None else stream.add,
            stage=stage,
        )
    except KeyboardInterrupt:
        raise report.CliFailure(
            errors.INTERRUPTED, f"{signals.state.what()} twice: stopped at once; {_SWEEP_KEPT}"
        ) from None
    finally:
        signals.state.hard_stop = None
        prog.close()


def _finish_atlas(spec, stream, res) -> None:
    """The live atlas finished from the whole table and written; a signal that cut its last wait short says so."""
    from trident_cli import sweep as sw

    table, info = sw.atlas_inputs(spec, Path(res.output))
    try:
        path = stream.finish(table, info)
    except (OSError, ValueError, RuntimeError) as e:
        raise report.CliFailure(
            errors.INVALID_INPUT,
            str(e) if isinstance(e, errors.InvalidInput) else f"could not write the atlas recording ({e}).",
            res.as_json(),
        ) from None
    res.recording = None if path is None else str(path)
    if viewer.cut_short(stream, "sweep"):
        res.status, res.message = errors.INTERRUPTED, viewer.cut_short(stream, "sweep")


def _conclude(res, stream, json_: bool) -> NoReturn:
    """Report the sweep (a signal past the last chunk changes nothing but the message) and exit; with --serve,
    keep serving first."""
    report.written.extend(p for p in (res.output, res.recording) if p is not None and res.status == errors.OK)
    if signals.state.received is not None and res.status == errors.OK:  # past the last chunk: nothing to stop
        res.message += (
            f"; {signals.state.what()} came too late to stop the sweep: every chunk was done, so the "
            "table was finished and the exit code is 0"
        )
    payload = res.as_json()
    if stream is not None:
        payload["warnings"] = list(stream.warnings)
    if not json_:
        typer.echo(res.message)
    viewer.then_serve(stream, lambda: report.finish(res.status, res.message, json_, payload))


def _stages(json_mode: bool) -> Callable[[str], None]:
    """What a second signal does in each stage of a sweep: from "assemble" to "close" no Dask call runs in this
    thread, so it may raise (the assembly then removes its temporary table); while the cluster starts ("cluster")
    it is held until the cluster runs ("compute"): leaving while multiprocessing launches a worker breaks the
    launch on stderr; at any other time it leaves at once."""
    held = []

    def exit_now() -> None:
        _exit_now(json_mode)

    def stage(name: str) -> None:
        if name == "cluster":
            signals.state.hard_stop = lambda: held.append(True)
        elif name == "assemble":
            signals.state.hard_stop = None
        else:
            signals.state.hard_stop = exit_now
            if held:
                exit_now()

    return stage


def _exit_now(json_mode: bool) -> NoReturn:
    """A second signal while a sweep's Dask calls run in this thread: report and leave the process at once.

    Raising there would interrupt Dask mid-call (distributed then prints an UnboundLocalError traceback from
    its event loop).  Nothing is lost: every finished part is already on disk (written under a temporary
    name and renamed), and the kernel releases the parts folder's lock.  Raw writes: the handler may run
    while the main thread is inside a write to stderr."""
    signals.ignore_all()  # a third signal must not start a second report (signals are process-wide)
    message = report.short(f"{signals.state.what()} twice: stopped at once; {_SWEEP_KEPT}")
    first = report.claim_json()
    with contextlib.suppress(OSError):
        if json_mode and first:
            os.write(1, (json.dumps({"status": errors.INTERRUPTED, "message": message}) + "\n").encode())
        os.write(2, f"trident: {message}\n".encode(errors="replace"))
    # the workers are killed last, just before leaving: a nanny that saw its worker die would start another,
    # with new semaphores that nothing unlinks (the resource tracker then warns about them on stderr)
    with contextlib.suppress(Exception):
        signals.unlink_semaphores()
    with contextlib.suppress(Exception):
        signals.kill_local_workers()
    os._exit(signals.state.exit_code())
