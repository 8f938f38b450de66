"""Running a sweep: the file checked, the parts folder locked and prepared, the chunks computed, the table
assembled and the atlas written; see the package's docstring."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trident_cli.app.scenario import ScenarioError
from trident_cli.sweep.atlas import _atlas_after_table
from trident_cli.sweep.compute import _compute, _Run
from trident_cli.sweep.evaluate import evaluate_chunk
from trident_cli.sweep.points import Points
from trident_cli.sweep.spec import SweepSpec, default_output, load_sweep
from trident_cli.sweep.store import (
    _assemble,
    _close_parts,
    _counts,
    _finished,
    _kept_points,
    _open_parts,
    _parts_failure,
    _read_part,
    parts_dir,
)

#: A sweep with more points than this needs ``force=True``.
MAX_POINTS = 10**9
#: The most chunks a sweep may have, even with ``force=True``: the caller keeps one entry per chunk in memory.
MAX_CHUNKS = 10**7


@dataclass
class SweepResult:
    """What a sweep did (``as_json`` gives the keys of ``trident sweep --json``)."""

    status: str  #: "ok" or "interrupted"
    message: str
    points: int
    computed: int
    reused: int
    ok: int
    singular: int
    invalid: int
    stable: int
    unfolded_stable: int
    output: str | None
    recording: str | None
    workers: int
    scheduler: str
    total_s: float
    compute_s: float
    chunks_computed: list[int] = field(default_factory=list)  #: which chunks ran (not in the JSON)
    tasks: int = 0  #: how many Dask tasks ran them (not in the JSON)

    @property
    def points_per_s(self) -> float:
        return self.computed / self.compute_s if self.compute_s > 0 else 0.0

    def as_json(self) -> dict:
        return {
            "status": self.status,
            "message": self.message,
            "points": self.points,
            "computed": self.computed,
            "reused": self.reused,
            "ok": self.ok,
            "singular": self.singular,
            "invalid": self.invalid,
            "stable": self.stable,
            "unfolded_stable": self.unfolded_stable,
            "output": self.output,
            "recording": self.recording,
            "workers": self.workers,
            "scheduler": self.scheduler,
            "timing": {"total_s": self.total_s, "compute_s": self.compute_s, "points_per_s": self.points_per_s},
        }


def run_sweep(
    spec_path_or_model: str | Path | SweepSpec,
    *,
    out: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    record: bool = True,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    evaluator: Callable[[Points], Any] | None = None,
    on_chunk: Callable[[Any], None] | None = None,
    stage: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run a sweep to a Parquet table (and an atlas recording); see the module docstring.

    ``progress(done, total)`` is called with the points done (first with the reused ones, then after
    every chunk).  ``cancel()`` is polled while chunks run: when it returns True the chunks in flight are
    cancelled and a result with status ``"interrupted"`` is returned (finished chunks are kept in the
    parts folder for ``resume``).  ``evaluator`` (default :func:`evaluate_chunk`) maps a
    :class:`Points` to its table; it is for tests.  ``on_chunk(table)`` is called here, in the caller's process,
    with every finished chunk's :class:`pyarrow.Table` (rows of the final table, without its metadata) as it
    arrives: first the chunks reused by ``resume`` (or, when the table is complete already, its chunks), then each
    chunk computed, in the order they finish (e.g. to stream the atlas while the sweep goes).  ``stage(name)`` says
    when an exception raised into this thread by a signal handler is safe: from "assemble" (every chunk is done:
    the table is next) to "close" (the cluster's close is awaited), this thread runs no Dask call and joins no
    thread; at any other time such an exception could interrupt Dask mid-call, or Python's ``Thread.join`` (which
    then takes a running thread for finished), and the caller may prefer to leave the process at once.  Raises
    :class:`ScenarioError` for bad input (exit 2), including a second sweep on the same ``out`` (the parts
    folder is locked while a sweep writes there), a part that cannot be written (a full disk; the parts
    finished are kept) and a table that cannot be written.
    """
    t0 = time.perf_counter()
    spec = spec_path_or_model if isinstance(spec_path_or_model, SweepSpec) else load_sweep(spec_path_or_model)
    evaluator = evaluator or evaluate_chunk
    _check_size(spec, workers, force)
    out = _checked_output(spec, Path(out) if out is not None else default_output(spec), record)
    parts = parts_dir(out)
    if resume and not parts.exists() and _finished(spec, out):
        # the table of this very file is already there (e.g. the run stopped while recording): nothing to compute
        return _complete_already(
            spec, out, t0, scheduler=scheduler, record=record, progress=progress, on_chunk=on_chunk
        )
    lock, reuse, rejected = _open_parts(spec, out, parts, resume, force)
    finished = False
    try:
        res = _run_locked(
            spec,
            out,
            parts,
            reuse,
            rejected,
            t0,
            scheduler=scheduler,
            workers=workers,
            record=record,
            progress=progress,
            cancel=cancel,
            evaluator=evaluator,
            on_chunk=on_chunk,
            stage=stage,
        )
        finished = res.status == "ok"
        return res
    finally:
        _close_parts(parts, lock, finished)


def _check_size(spec: SweepSpec, workers: int | None, force: bool) -> None:
    """Refuse a sweep too large to run (:data:`MAX_POINTS` unless forced, :data:`MAX_CHUNKS`) or no workers."""
    if workers is not None and workers < 1:
        raise ScenarioError(f"{spec.source}: --workers must be at least 1 (got {workers}).")
    if spec.n_points > MAX_POINTS and not force:
        raise ScenarioError(
            f"{spec.source}: the sweep has {spec.n_points:,} points ({spec.describe()}), more than "
            f"{MAX_POINTS:,}: shrink the axes (or samples), or pass --force to run it anyway."
        )
    if spec.n_chunks > MAX_CHUNKS:
        raise ScenarioError(
            f"{spec.source}: the sweep has {spec.n_chunks:,} chunks of {spec.chunk:,} points, more "
            f"than {MAX_CHUNKS:,} (each is a part file): raise [sweep] chunk."
        )


def _checked_output(spec: SweepSpec, out: Path, record: bool) -> Path:
    """The table's path, after the one check of every output (trident_cli.app.outputs), before anything is
    computed."""
    from trident_cli.app.outputs import sweep_outputs
    from trident_cli.core.errors import InvalidInput

    try:
        return sweep_outputs(out, spec.source, record)[0]
    except InvalidInput as e:
        raise ScenarioError(str(e)) from None


def _complete_already(spec: SweepSpec, out: Path, t0: float, *, scheduler, record, progress, on_chunk) -> SweepResult:
    """The result of a sweep whose table ``out`` is complete already: its chunks passed on, its atlas written."""
    import pyarrow.parquet as pq

    counts = _counts(
        pq.read_table(out, columns=[c for c in ("status", "stable", "unfolded_stable") if c in spec.schema().names])
    )
    if on_chunk is not None:
        f = pq.ParquetFile(out)
        for g in range(f.num_row_groups):  # one row group per chunk
            on_chunk(f.read_row_group(g).replace_schema_metadata(None))
    if progress is not None:
        progress(spec.n_points, spec.n_points)
    recording = _atlas_after_table(spec, out) if record else None
    return SweepResult(
        status="ok",
        message=f"{spec.n_points:,} points: the table {out} of this sweep file is complete; nothing to compute",
        points=spec.n_points,
        computed=0,
        reused=spec.n_points,
        **_status_counts(counts),
        output=str(out),
        recording=recording,
        workers=0,
        scheduler=scheduler or "local",
        total_s=time.perf_counter() - t0,
        compute_s=0.0,
        chunks_computed=[],
    )


def _status_counts(counts: dict[str, int]) -> dict[str, int]:
    """The counts of a table as :class:`SweepResult`'s fields."""
    return {k: counts[k] for k in ("ok", "singular", "invalid", "stable", "unfolded_stable")}


def _run_locked(
    spec: SweepSpec,
    out: Path,
    parts: Path,
    reuse: dict[int, Path],
    rejected: list[str],
    t0: float,
    *,
    scheduler,
    workers,
    record,
    progress,
    cancel,
    evaluator,
    on_chunk,
    stage,
) -> SweepResult:
    """The chunks not reused, computed on Dask; then the table assembled (the parts folder is locked)."""
    todo = [i for i in range(spec.n_chunks) if i not in reuse]
    reused = sum(spec.chunk_range(i)[1] - spec.chunk_range(i)[0] for i in reuse)
    if on_chunk is not None and reuse:
        for i in sorted(reuse):
            on_chunk(_read_part(reuse[i]).replace_schema_metadata(None))
    if progress is not None:
        progress(reused, spec.n_points)
    run = _Run(done=reused)
    closer: threading.Thread | None = None
    if todo and not (cancel is not None and cancel()):
        closer = _compute(
            spec,
            parts,
            todo,
            run,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
            cancel=cancel,
            evaluator=evaluator,
            on_chunk=on_chunk,
            stage=stage,
        )
    elif todo:
        run.status = "interrupted"
    try:
        if run.status == "interrupted":
            if closer is not None:
                closer.join()  # a local cluster's workers finish the chunk they are on, or are stopped, first
            return _interrupted(spec, parts, run, reused, _redone(rejected), t0, scheduler)
        if stage is not None:
            stage("assemble")  # no Dask call in this thread (nor a join of `closer`) until stage "close"
        try:
            counts = _assemble(spec, parts, out)
        except OSError as e:
            raise _parts_failure(spec, parts, f"the output {out}", e.strerror or str(e)) from None
        recording = _atlas_after_table(spec, out) if record else None
        if stage is not None:
            stage("close")
    finally:
        if closer is not None:
            closer.join()
    return _done(spec, out, run, reused, counts, recording, _redone(rejected), t0, scheduler)


def _redone(rejected: list[str]) -> str:
    """The report's note on the parts that failed a check (the first five named), or ""."""
    if not rejected:
        return ""
    return (
        f"; {len(rejected)} part file(s) failed a check, so they were discarded and their chunks computed "
        "again: " + ", ".join(rejected[:5]) + (f" and {len(rejected) - 5} more" if len(rejected) > 5 else "")
    )


def _interrupted(
    spec: SweepSpec, parts: Path, run: _Run, reused: int, redo: str, t0: float, scheduler: str | None
) -> SweepResult:
    """The result of a run stopped before every chunk was done: the finished parts are kept for --resume."""
    total, computed = spec.n_points, run.done - reused
    kept = _kept_points(spec, parts)
    return SweepResult(
        status="interrupted",
        message=f"interrupted: {run.done:,} of {total:,} points done ({computed:,} "
        f"computed now); {kept:,} points, with the chunks finished while it stopped, are kept in "
        f"{parts} (run again with --resume to compute only the rest){redo}",
        points=total,
        computed=computed,
        reused=reused,
        ok=0,
        singular=0,
        invalid=0,
        stable=0,
        unfolded_stable=0,
        output=None,
        recording=None,
        workers=run.n_workers,
        scheduler=run.address or scheduler or "local",
        total_s=time.perf_counter() - t0,
        compute_s=run.compute_s,
        chunks_computed=sorted(run.chunks),
        tasks=run.n_tasks,
    )


def _done(
    spec: SweepSpec,
    out: Path,
    run: _Run,
    reused: int,
    counts: dict[str, int],
    recording: str | None,
    redo: str,
    t0: float,
    scheduler: str | None,
) -> SweepResult:
    """The result of a finished run: the table ``out`` (and its atlas ``recording``) and what they hold."""
    total, computed = spec.n_points, run.done - reused
    msg = (
        f"{total:,} points ({computed:,} computed, {reused:,} reused): {counts['ok']:,} ok, "
        f"{counts['singular']:,} singular, {counts['invalid']:,} invalid; {counts['stable']:,} stable, "
        f"{counts['unfolded_stable']:,} unfolded stable; table {out}{redo}"
    )
    return SweepResult(
        status="ok",
        message=msg,
        points=total,
        computed=computed,
        reused=reused,
        **_status_counts(counts),
        output=str(out),
        recording=recording,
        workers=run.n_workers,
        scheduler=run.address or scheduler or "local",
        total_s=time.perf_counter() - t0,
        compute_s=run.compute_s,
        chunks_computed=sorted(run.chunks),
        tasks=run.n_tasks,
    )
