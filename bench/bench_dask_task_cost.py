"""What one Dask task costs the calling process of a local cluster (why `trident sweep` groups chunks into tasks).

Run by hand, not by pytest, from the repository root::

    python bench/bench_dask_task_cost.py          # about a minute

A local cluster as ``trident sweep`` starts it (worker processes, one thread each, the scheduler and the nannies in
this process), with Dask's default settings and with trident's (``trident_cli.sweep.LOCAL_DASK_CONFIG``).  At
rest for 5 s: the CPU time of this process (``os.times``: all its threads, i.e. the scheduler, the nannies and the
client) and of each worker.  Then 200 tasks that each spin for 30 ms, submitted as the sweep submits them (a few
per worker in flight, the next one when one finishes; ``as_completed``), and again all at once with
``client.map``: this process's CPU time per task.  On 2 cores every millisecond of it is taken from the workers.
"""

from __future__ import annotations

import logging
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _report import table  # noqa: E402

N_TASKS = 200
TASK_S = 0.03


def spin(i: int) -> int:
    t = time.perf_counter()
    while time.perf_counter() - t < TASK_S:
        pass
    return i


def cpu() -> float:
    t = os.times()
    return t.user + t.system


def windowed(client, n_workers: int) -> None:
    from distributed import as_completed

    queue, live, ac = list(range(N_TASKS)), set(), as_completed()
    window = max(4, 3 * n_workers)

    def submit():
        while queue and len(live) < window:
            f = client.submit(spin, queue.pop(), pure=False)
            live.add(f)
            ac.add(f)

    submit()
    while live:
        batch = ac.next_batch(block=False) if ac.has_ready() else []
        if not batch:
            time.sleep(0.02)
            continue
        for f in batch:
            live.discard(f)
            f.result()
            f.release()
        submit()


def mapped(client, n_workers: int) -> None:
    from distributed import as_completed

    for f in as_completed(client.map(spin, range(N_TASKS), pure=False)):
        f.result()


def main() -> None:
    import dask
    from distributed import Client, LocalCluster

    from trident_cli.sweep import LOCAL_DASK_CONFIG

    rows = []
    for label, cfg in (("Dask's defaults", {}), ("trident's", LOCAL_DASK_CONFIG)):
        for n in (1, 2):
            with dask.config.set(cfg):
                cl = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
                client = Client(cl)
            try:
                client.run(lambda: 0)
                time.sleep(1.0)
                w0, c0 = client.run(cpu), cpu()
                time.sleep(5.0)
                w1, rest = client.run(cpu), (cpu() - c0) / 5.0
                workers = " ".join(f"{100 * (w1[k] - w0[k]) / 5.0:.1f} %" for k in w0)
                for name, how in (("one at a time (as the sweep)", windowed), ("all at once (client.map)", mapped)):
                    c0, t0 = cpu(), time.perf_counter()
                    how(client, n)
                    wall, used = time.perf_counter() - t0, cpu() - c0
                    rows.append(
                        [
                            label,
                            str(n),
                            f"{100 * rest:.1f} %",
                            workers,
                            name,
                            f"{1e3 * used / N_TASKS:.1f}",
                            f"{wall:.2f}",
                            f"{N_TASKS * TASK_S / n:.2f}",
                        ]
                    )
            finally:
                client.close()
                cl.close()
    la = os.getloadavg()
    table(
        f"Dask, local cluster; {N_TASKS} tasks of {1e3 * TASK_S:.0f} ms each (load {la[0]:.2f})",
        [
            "settings",
            "workers",
            "caller CPU at rest",
            "each worker at rest",
            "tasks submitted",
            "caller CPU ms per task",
            "wall s",
            "ideal wall s",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
