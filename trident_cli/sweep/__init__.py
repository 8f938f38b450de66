"""Sweeps: a stability atlas of the gait space, computed in chunks on Dask.

A sweep file is a scenario file (every scenario key keeps its meaning: the robot, the initial state
and the gait are the *base point*) plus a ``[sweep]`` table that says which keys vary::

    [sweep]
    mode = "translate"        # Case 2 (u = root rates); "reshape": Case 1
    chunk = 2000              # points per chunk (a part file; a task runs one or more chunks)
    [sweep.axes]              # the cartesian product of the axes, in file order (the last varies fastest)
    "gait.epsilon" = [0.1, 0.2]
    "gait.kappa" = { sphere = 500, norm = 0.478 }       # Fibonacci directions on |kappa| = norm
    "initial.shape.0" = { linspace = [-1.0, 1.0, 21] }  # or logspace = [a, b, n] (a to b, geometric)
    "robot.link_length" = [1.5, 2.0, 3.0]

or ``[sweep.random]`` with ``samples``, ``seed`` and ``"key" = [low, high]`` (uniform), ``"gait.kappa" =
{ sphere = "random", norm = r }`` (uniform directions).  Point ``i`` of a random sweep depends only on
(seed, key, i), never on the chunk size or the workers.

Each point's gait is the canonical (K1, K2) of its kappa (:func:`trident_cli.model.gait.canonical_K`, on arrays)
unless K1 and K2 are given explicitly. The points of a chunk are generated on the worker (:meth:`SweepSpec.points`)
and analysed by one evaluator (:func:`evaluate_chunk`, on :func:`trident_cli.maps.joint_maps.analyze_batch`), which
returns a :class:`pyarrow.Table` with the columns of :meth:`SweepSpec.schema`.

:func:`run_sweep` submits the chunks as Dask futures, one or more chunks per task (:func:`task_size`: guided
self-scheduling, so that Dask's cost per task stays small and the workers finish together), at most a few tasks per
worker in flight; it consumes them with ``as_completed``, and each finished chunk is written at once to
``<out>.parts/`` (:func:`~trident_cli.sweep.store.atomic_write`: a temporary file, synced to disk and renamed) by
the worker or, when the worker does not share this file system, here. The parts carry the SHA-256 of the sweep
file's text, their chunk's point range and page checksums; ``resume=True`` refuses a changed file and reuses only
the parts that prove to be their chunk (:func:`~trident_cli.sweep.store._check_part`: read whole, metadata, columns,
point indices and swept values), computing the others again. Only regular files are opened there (never a FIFO or a
device), only the sweep's own names are removed, and the folder is locked
(:class:`~trident_cli.sweep.lock.PartsLock`) while a sweep writes into it. When every chunk is done the final
Parquet file is assembled from the parts in chunk order (one row group per chunk) under a temporary name and
renamed; the parts are then removed. The table is therefore the same, row for row, however many workers ran it and
in whatever order.

This package installs no signal handlers: ``cancel`` is a callable the caller sets (e.g. on Ctrl-C), and
``stage`` tells the caller when an exception raised into the main thread is safe; a ``KeyboardInterrupt``
keeps the finished parts and propagates.

The modules, from the top down (each imports only from those below it):

* :mod:`~trident_cli.sweep.run`        :func:`run_sweep`: the parts folder locked and prepared, the chunks computed,
  the table assembled, the atlas written; :class:`SweepResult`
* :mod:`~trident_cli.sweep.compute`    the compute loop on Dask, and the task a worker runs
* :mod:`~trident_cli.sweep.atlas`      the atlas' summary and recording of a finished table
* :mod:`~trident_cli.sweep.cluster`    the Dask cluster (local or named), :func:`task_size`
* :mod:`~trident_cli.sweep.store`      the part store: parts, manifest, checks, resume, assembly, atomic writes
* :mod:`~trident_cli.sweep.lock`       the lock of a parts folder
* :mod:`~trident_cli.sweep.evaluate`   a chunk of points -> its table (:func:`evaluate_chunk`)
* :mod:`~trident_cli.sweep.spec`       :class:`SweepSpec`: :func:`parse_sweep`, :func:`load_sweep`
* :mod:`~trident_cli.sweep.points`     axes, random keys, counting before building, the points of a chunk
* :mod:`~trident_cli.sweep.keys`       the sweepable keys and their validators
* :mod:`~trident_cli.sweep.schema`     the Arrow schema of the table
* :mod:`~trident_cli.sweep.sweep_file` the ``[sweep]`` table's pydantic models and the JSON Schema
"""

from trident_cli.sweep.atlas import atlas_groups, atlas_inputs, atlas_summary, write_atlas
from trident_cli.sweep.cluster import LOCAL_DASK_CONFIG, WORKER_ENV, task_size
from trident_cli.sweep.evaluate import evaluate_chunk, table_from_analysis, warm_worker
from trident_cli.sweep.points import Points, fibonacci_sphere
from trident_cli.sweep.run import SweepResult, run_sweep
from trident_cli.sweep.spec import SweepSpec, default_output, load_sweep, parse_sweep, spec_info
from trident_cli.sweep.store import parts_dir
from trident_cli.sweep.sweep_file import sweep_schema

__all__ = [
    "LOCAL_DASK_CONFIG",
    "WORKER_ENV",
    "Points",
    "SweepResult",
    "SweepSpec",
    "atlas_groups",
    "atlas_inputs",
    "atlas_summary",
    "default_output",
    "evaluate_chunk",
    "fibonacci_sphere",
    "load_sweep",
    "parse_sweep",
    "parts_dir",
    "run_sweep",
    "spec_info",
    "sweep_schema",
    "table_from_analysis",
    "task_size",
    "warm_worker",
    "write_atlas",
]
