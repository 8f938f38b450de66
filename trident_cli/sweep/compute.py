"""The compute loop: the chunks not reused, run as Dask tasks and written as parts as they finish."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trident_cli.sweep.cluster import _Cluster, task_size
from trident_cli.sweep.evaluate import evaluate_chunk, warm_worker
from trident_cli.sweep.spec import SweepSpec
from trident_cli.sweep.store import (
    _TOKEN_FILE,
    _atomic_write_table,
    _part_metadata,
    _part_path,
    _parts_failure,
    _read_part,
    _shares_parts,
    _write_small,
)


def _compute_chunks(
    spec: SweepSpec, chunks: tuple[int, ...], evaluator: Callable, parts: tuple[str, str] | None = None
) -> list[tuple[int, Any, float]]:
    """The task run on a worker: the given chunks evaluated one by one, as (i, table or rows, seconds).

    ``parts`` = (folder, token): while this worker sees that folder with the caller's token file in it (it
    shares the caller's file system, as the workers of a local cluster or of a cluster on one machine or
    a shared disk do), it writes each part itself (atomically) as soon as it is done, and returns only its
    row count; otherwise it returns the table for the caller to write.  The token is read again before
    every part: a task left running by a stopped run never writes into the folder of a later one.  A part
    that cannot be written (a full disk) comes back as a :class:`PartWriteError`, not as a failed task (whose
    traceback Dask would print)."""
    done = []
    for i in chunks:
        t = time.perf_counter()
        start, stop = spec.chunk_range(i)
        table = evaluator(spec.points(start, stop))
        if parts is not None and _shares_parts(*parts):
            try:
                _atomic_write_table(
                    table.replace_schema_metadata(_part_metadata(spec, i)), _part_path(Path(parts[0]), i)
                )
                table = table.num_rows
            except OSError as e:
                table = PartWriteError(path=str(_part_path(Path(parts[0]), i)), reason=e.strerror or str(e))
        done.append((i, table, time.perf_counter() - t))
        if isinstance(table, PartWriteError):
            break
    return done


@dataclass(frozen=True)
class PartWriteError:
    """A part a worker could not write: where, and the system's reason."""

    path: str
    reason: str


@dataclass
class _Run:
    """What the compute loop did."""

    done: int  #: points done (reused ones included)
    status: str = "ok"
    chunks: list[int] = field(default_factory=list)
    n_tasks: int = 0
    n_workers: int = 0
    address: str | None = None
    compute_s: float = 0.0


def _compute(
    spec: SweepSpec,
    parts: Path,
    todo: list[int],
    run: _Run,
    *,
    scheduler,
    workers,
    progress,
    cancel,
    evaluator,
    on_chunk,
    stage=None,
) -> threading.Thread:
    """The chunks ``todo`` computed on Dask and written as parts; returns the thread closing the cluster.

    ``stage("cluster")`` while the cluster starts (a local one launches its worker processes then: leaving the
    process at that moment breaks a launch half-way), ``stage("compute")`` once it runs."""
    cl = _start_cluster(scheduler, workers, spec.source, stage)
    try:
        run.n_workers, run.address = cl.n_workers, cl.address
        tasks = _Tasks(spec, parts, run, cl.client, evaluator, progress=progress, on_chunk=on_chunk)
        tasks.prepare()
        tasks.run(todo, cancel)
    except BaseException:
        cl.__exit__(None, None, None)
        raise
    # closing a local cluster takes a second or two (its processes exit): it runs while the table is
    # assembled, and run_sweep waits for it before returning
    closer = threading.Thread(target=cl.__exit__, args=(None, None, None), name="trident-sweep-close")
    closer.start()
    return closer


def _start_cluster(scheduler: str | None, workers: int | None, source: str, stage) -> _Cluster:
    """The cluster entered, with ``stage("cluster")`` before and ``stage("compute")`` after."""
    if stage is not None:
        stage("cluster")
    try:
        return _Cluster(scheduler, workers, source).__enter__()
    finally:
        if stage is not None:
            stage("compute")


class _Tasks:
    """The chunks as Dask tasks on ``client``: at most a few tasks per worker in flight, each of
    :func:`task_size` chunks, consumed as they complete and written as parts (by the workers that share this
    file system, else here)."""

    def __init__(self, spec: SweepSpec, parts: Path, run: _Run, client, evaluator: Callable, *, progress, on_chunk):
        self.spec, self.parts, self.state, self.client, self.evaluator = spec, parts, run, client, evaluator
        self.progress, self.on_chunk = progress, on_chunk
        self.window = max(4, 3 * run.n_workers)
        self.key = uuid.uuid4().hex[:8]
        self.live: dict[Any, tuple[int, ...]] = {}
        self.timed: list[float] = []  # seconds per chunk, as the workers measured them
        self.queue: list[int] = []

    def prepare(self) -> None:
        """The spec sent to every worker, the workers warmed, and the token by which a worker recognises this
        file system written into the parts folder."""
        spec, parts, client = self.spec, self.parts, self.client
        # the spec holds every axis' values (a 20,000-direction sphere pickles to ~0.5 MB): sent to every
        # worker once, not with each task
        self.spec_f = client.scatter(spec, broadcast=True, hash=False)
        if self.evaluator is evaluate_chunk:
            client.run(warm_worker, spec)  # every worker at once: part of starting them, not of the compute
        # workers that share this file system (a local cluster, one machine, a shared disk) write their
        # parts themselves; the others send their tables here
        token = uuid.uuid4().hex
        try:
            _write_small(parts / _TOKEN_FILE, token)
        except OSError as e:
            raise _parts_failure(spec, parts, f"the parts in {parts}", e.strerror or str(e)) from None
        self.worker_parts = (str(parts.resolve()), token)

    def run(self, todo: list[int], cancel) -> None:
        """Submit and consume the tasks until every chunk is done or ``cancel()`` says stop (the status
        "interrupted"); the tasks still in flight are then cancelled."""
        from distributed import as_completed

        self.queue = list(reversed(todo))
        self.ac = as_completed()
        tc = time.perf_counter()
        try:
            self.submit()
            while self.live:
                if cancel is not None and cancel():
                    self.state.status = "interrupted"
                    break
                batch = self.ac.next_batch(block=False) if self.ac.has_ready() else []
                if not batch:
                    time.sleep(0.02)  # the workers need the cores more than this loop needs to be quick
                    continue
                for f in batch:
                    self.collect(f)
                self.submit()
        finally:
            self.state.compute_s = time.perf_counter() - tc
            for f in list(self.live):
                f.cancel()
            self.live.clear()

    def submit(self) -> None:
        """Tasks submitted until the window is full, each of :func:`task_size` chunks by the chunk time so far."""
        run = self.state
        while self.queue and len(self.live) < self.window:
            k = task_size(len(self.queue), run.n_workers, float(np.median(self.timed)) if self.timed else None)
            chunks = tuple(self.queue.pop() for _ in range(min(k, len(self.queue))))
            f = self.client.submit(
                _compute_chunks,
                self.spec_f,
                chunks,
                self.evaluator,
                self.worker_parts,
                key=f"trident-sweep-{self.key}-{chunks[0]}-{len(chunks)}",
                pure=False,
            )
            self.live[f] = chunks
            self.ac.add(f)
            run.n_tasks += 1

    def collect(self, f) -> None:
        """A finished task's chunks: each written (if the worker did not), passed on, timed and counted."""
        chunks = self.live.pop(f)
        results = f.result()
        f.release()
        assert [r[0] for r in results] == list(chunks[: len(results)])
        for i, table, seconds in results:
            self.finish(i, table)
            self.timed.append(seconds)
            self.state.done += self.spec.chunk_range(i)[1] - self.spec.chunk_range(i)[0]
            if self.progress is not None:
                self.progress(self.state.done, self.spec.n_points)

    def finish(self, i: int, table: Any) -> None:
        """Chunk ``i`` done: its part written here unless the worker wrote it, then given to ``on_chunk``."""
        spec, parts = self.spec, self.parts
        path = _part_path(parts, i)
        if isinstance(table, PartWriteError):
            raise _parts_failure(spec, parts, f"the part {table.path}", table.reason)
        if not isinstance(table, int):  # the worker could not write the part itself
            try:
                _atomic_write_table(table.replace_schema_metadata(_part_metadata(spec, i)), path)
            except OSError as e:
                raise _parts_failure(spec, parts, f"the part {path}", e.strerror or str(e)) from None
        if self.on_chunk is not None:
            if isinstance(table, int):  # the worker wrote it: read it back (one chunk, small)
                table = _read_part(path)
            self.on_chunk(table.replace_schema_metadata(None))
        self.state.chunks.append(i)
