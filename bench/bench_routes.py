"""The speed of every production route in one process, as one JSON line: to compare two trees side by side.

    python bench/bench_routes.py [--rounds 5]

Run it with each tree's interpreter in turn, in the same minutes (e.g. before and after a restructuring: issue 17's
closing note). It finds the entry points under their names of 0.2 (``trident_cli.gait_maps``, ...) or, in an older
tree, under those of 0.1 (``trident_cli.maps.analyze_gait``, ...). Medians of warm calls; wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _entry_points():
    """(gait_maps, analyze_batch, simulate, Geometry, Gait) under the tree's names."""
    try:
        from trident_cli import Gait, Geometry, analyze_batch, gait_maps, simulate
    except ImportError:  # a tree of 0.1
        from trident_cli.gait import Gait
        from trident_cli.geometry import Geometry
        from trident_cli.maps import analyze_batch
        from trident_cli.maps import analyze_gait as gait_maps
        from trident_cli.simulate import simulate
    return gait_maps, analyze_batch, simulate, Geometry, Gait


def _median_s(fn, n: int) -> float:
    fn()  # warm: kernels loaded, caches filled
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _batch_args(Geometry, Gait, P: int, rng) -> tuple:
    g = Geometry()
    xi = np.tile(np.array([np.pi / 2, 0, -np.pi / 2, 0.1, -0.2, 0.3, 0, 0, 0.0]), (P, 1))
    k1, k2 = rng.uniform(-0.7, 0.7, (P, 3)), rng.uniform(-0.7, 0.7, (P, 3))
    ones = np.ones(P)
    return (g.body_radius * ones, g.link_length * ones, g.wheel_offset * ones, xi, k1, k2, 0.2 * ones, ones)


def _process_s(args: list[str], n: int) -> float:
    exe = Path(sys.executable).with_name("trident")
    return _median_s(lambda: subprocess.run([str(exe), *args], capture_output=True, check=True), n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    gait_maps, analyze_batch, simulate, Geometry, Gait = _entry_points()
    geom, gait = Geometry(), Gait([0, -0.69, 0], [0.49, 0, 0.49], 0.2, 1.0)
    xi0 = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0.0])
    geom3 = Geometry(links_per_branch=3)
    xi3 = np.array([np.pi / 2, 0, -np.pi / 2, 0.2, -0.1, 0.1, 0.1, 0.0, -0.1, 0, 0, 0.0])
    args = _batch_args(Geometry, Gait, 2000, np.random.default_rng(1))
    n = a.rounds
    rows = {
        "gait_maps, numpy route (ms)": 1e3 * _median_s(lambda: gait_maps(geom, xi0, gait), 20 * n),
        "gait_maps, compiled route (ms)": 1e3 * _median_s(lambda: gait_maps(geom, xi0, gait, route="compiled"), 40 * n),
        "simulate, 200 cycles, closed form (ms)": 1e3 * _median_s(lambda: simulate(geom, xi0, gait, 200), 20 * n),
        "simulate, 200 cycles, general, 32 steps (ms)": 1e3
        * _median_s(lambda: simulate(geom, xi0, gait, 200, route="general", steps_per_cycle=32), 5 * n),
        "simulate, N = 3, 50 cycles, general (ms)": 1e3 * _median_s(lambda: simulate(geom3, xi3, gait, 50), 3 * n),
        "analyze_batch, 2,000 points (ms)": 1e3 * _median_s(lambda: analyze_batch(*args), n),
        "trident analyze --json, whole process (ms)": 1e3 * _process_s(["analyze", "--json"], n),
        "trident translate --no-record, whole process (ms)": 1e3 * _process_s(["translate", "--no-record"], n),
    }
    print(json.dumps({k: round(v, 3) for k, v in rows.items()}))


if __name__ == "__main__":
    main()
