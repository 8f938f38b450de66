"""Benchmark of writing a long run's recording (``trident_cli.viz.rrd.write_recording``).

Run by hand, not by pytest::

    python bench/bench_record.py              # about 20 s: 1000 cycles, 5 timed writes
    python bench/bench_record.py --repeats 9

Workload: the run of ``tests/test_record.py::test_thousand_cycles_write_every_sample`` (which checks that the
file holds every sample; this script times it): the paper's translation gait, Case 2, 1000 cycles at 32 steps
and 32 samples per cycle (32,001 samples), written with the same RecordingData.  One untimed write first
(Rerun's import and its first recording stream), then ``--repeats`` timed writes, each to a new file.

Goal (formerly a wall-clock assertion in the test, which made the suite depend on the machine's speed and
load): the median write under :data:`GOAL_S` seconds.  The verdict is printed, not asserted; the exit status is
0 either way.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
from _report import fmt_t, table  # noqa: E402

GOAL_S = 3.0


def _data(cycles: int):
    """The RecordingData of the test's run (tests/test_record.py, ``_data``)."""
    from trident_cli.dynamics.simulate import simulate
    from trident_cli.model.gait import Gait
    from trident_cli.model.geometry import Geometry
    from trident_cli.viz.trace import RecordingData

    xi0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    res = simulate(Geometry(), xi0, Gait([0, -0.69, 0], [0.49, 0, 0.49], 0.2, 1.0), cycles, case=2, steps_per_cycle=32)
    return res, RecordingData(
        name="bench_record",
        geometry=Geometry(),
        case=2,
        times=res.t,
        states=res.xi,
        inputs=res.u,
        poincare=res.poincare,
        hinge_fixed_point=res.poincare[-1, 3:6],
        contraction_rate=0.8,
        predicted_displacement=np.array([-0.1005, 0.0, 0.0]),
        requested_displacement=np.array([-0.1, 0.0, 0.0]),
        goal=np.array([-2.0, 1.0]),
        design_log="kappa = [-0.338, 0, 0.338]",
        phases=[(0, "translate")],
        status=res.status,
        message=res.message,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, rerun-sdk {version('rerun-sdk')}; "
        f"{platform.machine()} {platform.processor() or ''}, {os.cpu_count()} CPUs; load average "
        f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    from trident_cli.viz.rrd import write_recording

    res, data = _data(args.cycles)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_recording(Path(tmp) / "warm.rrd", data)
        first = time.perf_counter() - t0
        times, sizes = [], []
        for i in range(max(1, args.repeats)):
            path = Path(tmp) / f"run{i}.rrd"
            t0 = time.perf_counter()
            write_recording(path, data)
            times.append(time.perf_counter() - t0)
            sizes.append(path.stat().st_size)
    med = statistics.median(times)
    table(
        f"write_recording, {args.cycles} cycles, {len(res.t):,} samples ({sizes[0] / 1e6:.1f} MB)",
        ["write", "time"],
        [
            ["first (untimed in the median)", fmt_t(first)],
            [f"median of {len(times)}", fmt_t(med)],
            ["range", f"{fmt_t(min(times))} - {fmt_t(max(times))}"],
            ["per sample", fmt_t(med / len(res.t))],
        ],
    )
    print(f"\ngoal: median < {GOAL_S:.1f} s: {'met' if med < GOAL_S else 'NOT MET'} ({fmt_t(med)})")


if __name__ == "__main__":
    main()
