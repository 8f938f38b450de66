"""Benchmark of the limit-cycle analysis of the paper's translation gait (run by hand, not a test).

Times, median of --repeats runs:
  * the first-order equilibria (all roots, their linearisation) and the exact periodic orbit (Newton
    shooting with complex-step monodromy) in this process, steady state;
  * the same in a fresh process, including the imports and numba's cached-kernel load: what a user waits;
  * the whole `trident analyze --json` command in a fresh process.
Goal (the gait-design issue): the exact analysis of the paper gait under 1 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

import numpy as np

from trident_cli.analysis import stability as sb
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry

PHI1 = np.array([np.pi / 2, 0.0, -np.pi / 2])
GAIT = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0)

FRESH = """
import time; t = time.perf_counter()
import numpy as np
from trident_cli.analysis import stability as sb
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry
g = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0); phi1 = np.array([np.pi / 2, 0.0, -np.pi / 2])
eqs = sb.first_order_equilibria(Geometry(), phi1, g, 2)
o = sb.exact_periodic_orbit(Geometry(), phi1, g, sb.nearest_stable(eqs, np.zeros(3)).hinge)
assert o.converged
print(time.perf_counter() - t)
"""


def analysis_once() -> tuple[float, float]:
    geom = Geometry()
    t0 = time.perf_counter()
    eqs = sb.first_order_equilibria(geom, PHI1, GAIT, 2)
    t1 = time.perf_counter()
    orbit = sb.exact_periodic_orbit(geom, PHI1, GAIT, sb.nearest_stable(eqs, np.zeros(3)).hinge)
    t2 = time.perf_counter()
    assert orbit.converged and orbit.residual < 1e-10
    return t1 - t0, t2 - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    analysis_once()  # load the compiled kernels once
    runs = [analysis_once() for _ in range(args.repeats)]
    fo = statistics.median(r[0] for r in runs)
    ex = statistics.median(r[1] for r in runs)
    fresh = statistics.median(
        float(subprocess.run([sys.executable, "-c", FRESH], capture_output=True, text=True, check=True).stdout)
        for _ in range(args.repeats)
    )
    cmd = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-m", "trident_cli", "analyze", "--json"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        cmd.append(time.perf_counter() - t)
        assert json.loads(out)["exact_cycle"] is not None
    print(f"paper translation gait, median of {args.repeats}")
    print(f"  first-order equilibria (8 roots combinations, exact linearisation), steady: {fo * 1e3:8.1f} ms")
    print(f"  exact periodic orbit (Newton, complex-step monodromy), steady:             {ex * 1e3:8.1f} ms")
    print(f"  both in a fresh process, imports and cached-kernel load included:          {fresh * 1e3:8.1f} ms")
    print(
        f"  whole `trident analyze --json` in a fresh process (LARC of g and h too):   {statistics.median(cmd) * 1e3:8.1f} ms"
    )
    print(
        f"verdict: exact analysis under 1 s: {'met' if fo + ex < 1.0 else 'MISSED'} steady ({(fo + ex) * 1e3:.0f} ms), "
        f"{'met' if fresh < 1.0 else 'MISSED'} from a cold process ({fresh * 1e3:.0f} ms)"
    )


if __name__ == "__main__":
    main()
