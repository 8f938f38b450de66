"""The Dask cluster of a sweep (a local one started here, or a running scheduler), and the size of its tasks."""

from __future__ import annotations

import logging
import os
from typing import Self

from trident_cli.app.scenario import ScenarioError
from trident_cli.core import compile_notice


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


#: Seconds to wait for a named scheduler to answer, and for its workers to appear.
CONNECT_TIMEOUT = 10
WORKERS_TIMEOUT = 60

#: Environment of local worker processes: one thread each for the numeric libraries (Dask's
#: parallelism is the processes).
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

#: Dask settings of the local cluster (its scheduler, nannies and workers).  Every Dask server measures its event
#: loop's latency every 20 ms, the nannies poll their workers' memory every 100 ms, the scheduler reads the
#: system's load every 0.5 s and each worker profiles its task thread every 10 ms: diagnostics for a dashboard
#: that nobody sees on a cluster that lives for one sweep, which at rest cost 14% of a core (6% in the calling
#: process, 4% in each worker), 2% with these (bench/bench_dask_task_cost.py), all of it taken from the workers
#: when they hold every core.  A cluster named by ``--scheduler`` keeps its own settings.
LOCAL_DASK_CONFIG = {
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.profile.enabled": False,
}


class _Cluster:
    """A Dask client: on a local cluster started here (closed on exit) or on a running scheduler."""

    def __init__(self, scheduler: str | None, workers: int | None, source: str) -> None:
        self.scheduler, self.workers, self.source = scheduler, workers, source
        self.cluster = None
        self.client = None

    def __enter__(self) -> Self:
        import dask
        from distributed import Client, LocalCluster

        try:
            if self.scheduler is None:
                n = self.workers or _cpu_count()
                # the local workers share this process's numba cache: when it is cold they compile the batch
                # kernels before the first chunk, and that is said once, here (a remote cluster has its own cache)
                compile_notice.before_loading("maps._kernels")
                with dask.config.set(LOCAL_DASK_CONFIG):  # read when the servers start; passed on to the workers
                    # the scheduler's HTTP server (health checks, no dashboard) on a free local port: on its
                    # default, 8787, taken by any other Dask on the machine, it warns on stderr
                    self.cluster = LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        # Dask's own errors (a worker whose heartbeat finds the scheduler closed while a failed
                        # sweep shuts down) are not the user's: what fails in a task comes back as its exception
                        silence_logs=logging.CRITICAL,
                        env=dict(WORKER_ENV),
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    )
                    self.client = Client(self.cluster)
                self.n_workers = n
                self.address = "local"
            else:
                try:
                    self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT)
                except (OSError, TimeoutError, ValueError) as e:
                    raise ScenarioError(
                        f"{self.source}: cannot connect to the Dask scheduler at {self.scheduler} ({e}). "
                        "Check the address (e.g. tcp://host:8786) and that `dask scheduler` runs "
                        "there."
                    ) from None
                want = self.workers or 1
                try:
                    self.client.wait_for_workers(want, timeout=WORKERS_TIMEOUT)
                except TimeoutError:
                    raise ScenarioError(
                        f"{self.source}: the Dask scheduler at {self.scheduler} has fewer than {want} "
                        "worker(s) after 60 s; start `dask worker "
                        f"{self.scheduler}` processes."
                    ) from None
                try:
                    info = self.client.scheduler_info(n_workers=-1)  # all of them (newer distributed)
                except TypeError:  # pragma: no cover - older distributed lists every worker
                    info = self.client.scheduler_info()
                self.n_workers = len(info["workers"])
                self.address = self.scheduler
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


#: A task runs its chunks for about this long at most (by the chunk time measured so far): Dask costs
#: 4-9 ms of the caller's CPU per task on a 2-core machine (bench/bench_dask_task_cost.py), which at half a
#: second is ~1%, while progress, the live atlas and Ctrl-C still answer within a second.
TASK_SECONDS = 0.5


def task_size(remaining: int, n_workers: int, chunk_s: float | None) -> int:
    """How many chunks the next task takes: guided self-scheduling (Polychronopoulos & Kuck, 1987), a
    1/(2n) share of the chunks not yet handed out, so that tasks shrink to single chunks at the end and
    the workers finish together; at most :data:`TASK_SECONDS` of work; one chunk until one is timed."""
    if chunk_s is None or remaining <= 1:
        return 1
    cap = max(1, int(TASK_SECONDS / max(chunk_s, 1e-6)))
    return max(1, min(cap, -(-remaining // (2 * max(1, n_workers)))))
