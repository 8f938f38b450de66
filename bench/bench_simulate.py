"""Benchmark of the fast simulator (``trident_cli.dynamics.simulate.simulate``) against ``solve_ivp``.

Run by hand, not by pytest::

    python bench/bench_simulate.py            # full run, about half a minute
    python bench/bench_simulate.py --quick    # a few seconds, fewer cycles and runs

Workload: the paper's translation gait (Sec. IV-B), Case 2 (u = root joint rates),
K1 = [0, -0.69, 0], K2 = [0.49, 0, 0.49], epsilon = 0.2, omega = 1, from
xi0 = [pi/2, 0, -pi/2, 0, 0, 0, 0, 0, 0], u(t) = eps omega (-K1 sin(omega t) + K2 cos(omega t)).

* baseline: ``solve_ivp(DOP853, rtol=1e-9, atol=1e-11)`` on the matrix form of eq. (7), written
  the obvious way in ``bench/_baseline.py`` (build A, B, solve the 6x6 system with ``np.linalg.solve``
  at every call); it is slow, so it runs over fewer cycles and is reported per cycle.
* fast path: ``simulate(Geometry(), xi0, Gait(K1, K2, 0.2, 1.0), cycles, case=2)``.
* reference: the same matrix form with ``solve_ivp(DOP853, rtol=1e-12, atol=1e-14)``, run once.

Note: on some machines OPENBLAS_CORETYPE is set in the environment (it pins OpenBLAS's kernel
choice).  This script neither sets nor changes it; it only prints its value, so that runs on
different machines can be compared.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from importlib.metadata import version  # not `import numba`: the first call must pay for that

import numpy as np

# The workload and the baseline (eq. (7) by the matrix route), shared with bench_translate.py.
from _baseline import BASELINE_TOL, EPS, GEOM, K1, K2, OMEGA, REFERENCE_TOL, XI0, T, solve_matrix
from _report import fmt_t, table  # noqa: E402

from trident_cli.dynamics.general import choose_steps
from trident_cli.dynamics.simulate import simulate

# Only the light modules here: trident_cli.dynamics.simulate imports numba (and scipy's DOP853 tableau)
# lazily, at the first simulation, which is what the "first call" row measures.  scipy.integrate
# is imported inside the baseline for the same reason.
from trident_cli.model.gait import Gait

GAIT = Gait(K1, K2, EPS, OMEGA)
CASE = 2
ERROR_GOAL = 1e-6
SPEEDUP_GOAL = 200.0

# One-cycle simulation as the command line would run it, in a fresh interpreter; prints its phases.
# With "--breakdown", numba and scipy's DOP853 tableau (both imported lazily by the first simulation)
# are imported first, each timed, so that the first call is left with loading the compiled kernels.
_COLD_SCRIPT = """
import json, sys, time
ph = {}
t = time.perf_counter()
import numpy as np
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry
ph["import"] = time.perf_counter() - t
if "--breakdown" in sys.argv:
    t = time.perf_counter()
    import numba
    ph["numba"] = time.perf_counter() - t
    t = time.perf_counter()
    import scipy.integrate._ivp.dop853_coefficients
    ph["scipy"] = time.perf_counter() - t
t = time.perf_counter()
r = simulate(Geometry(), np.array([np.pi/2, 0, -np.pi/2, 0, 0, 0, 0, 0, 0]),
             Gait([0, -0.69, 0], [0.49, 0, 0.49], 0.2, 1.0), 1, case=2)
ph["first_call"] = time.perf_counter() - t
from trident_cli.dynamics import _kernels
st = _kernels.integrate_gait.stats
ph.update(status=r.status, hit=sum(st.cache_hits.values()), miss=sum(st.cache_misses.values()))
print(json.dumps(ph))
"""


# --------------------------------------------------------------------------------------------
# Helpers


def timed(fn, runs: int) -> tuple[float, list[float], object]:
    """Median wall time of ``runs`` calls of fn(), all times, and the last result."""
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def run_python(args: list[str], env: dict | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, check=False)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"subprocess {args!r} failed:\n{p.stderr}")
    return dt, p.stdout


def result_nbytes(r) -> int:
    return sum(a.nbytes for a in (r.t, r.xi, r.u, r.poincare, r.xi_end))


def verdict(ok: bool) -> str:
    return "goal met" if ok else "GOAL MISSED"


# --------------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, help="cycles of the fast path and the reference (200)")
    ap.add_argument("--baseline-cycles", type=int, help="cycles of each baseline run (20)")
    ap.add_argument(
        "--repeats", type=int, help="timed runs of the fast path (>= 5); the baseline gets half as many, at least 3 (7)"
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="defaults of 20 cycles, 5 baseline cycles, 5 runs; a 2,000-cycle long run; no compilation from scratch",
    )
    args = ap.parse_args()
    defaults = (20, 5, 5) if args.quick else (200, 20, 7)
    cycles, nb, repeats = (
        d if a is None else a for a, d in zip((args.cycles, args.baseline_cycles, args.repeats), defaults)
    )
    long_cycles = 2_000 if args.quick else 10_000
    cycles = max(1, cycles)
    nb = max(1, min(nb, cycles))
    runs_fast = max(5, repeats)
    runs_base = max(3, runs_fast // 2)
    runs_cold = 3 if args.quick else 5

    print(f"trident simulator benchmark: the paper's translation gait, Case 2, eps={EPS}, omega={OMEGA}, T=2*pi")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {version('scipy')}, "
        f"numba {version('numba')}; {platform.machine()}, {os.cpu_count()} CPUs; "
        f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')}"
    )

    def fast(n: int = cycles, **kw):
        return simulate(GEOM, XI0, GAIT, n, case=CASE, **kw)

    # 1. First call in this (fresh) process: imports numba, loads its on-disk cache of the compiled
    #    kernels (or compiles them), chooses the step count, then runs.  Nothing before it touched numba.
    t0 = time.perf_counter()
    r_fast = fast()
    t_first = time.perf_counter() - t0
    from trident_cli.dynamics import _kernels

    stats = _kernels.integrate_gait.stats
    cache_state = (
        "numba cache hit"
        if sum(stats.cache_hits.values())
        else "compiled (numba cache miss)"
        if sum(stats.cache_misses.values())
        else "unknown"
    )
    if r_fast.status != "ok":
        sys.exit(f"the fast path did not complete: {r_fast.message}")
    steps = r_fast.steps_per_cycle

    # 2. Steady state.
    med_fast, _, r_fast = timed(fast, runs_fast)
    med_fixed, _, _ = timed(lambda: fast(steps_per_cycle=steps), runs_fast)
    med_choose, _, _ = timed(lambda: choose_steps(GEOM, XI0, GAIT, CASE), runs_fast)

    # 3. Baseline over nb cycles.
    med_base, _, (xi_base, nfev_base) = timed(lambda: solve_matrix(XI0, 0.0, nb, BASELINE_TOL), runs_base)

    # 4. Reference, once: to nb cycles (for the baseline's error), then on to `cycles`.
    t0 = time.perf_counter()
    ref_nb, nfev1 = solve_matrix(XI0, 0.0, nb, REFERENCE_TOL)
    ref_end, nfev2 = (ref_nb, 0) if nb == cycles else solve_matrix(ref_nb, nb * T, cycles - nb, REFERENCE_TOL)
    t_ref = time.perf_counter() - t0

    per_fast, per_fixed, per_base = med_fast / cycles, med_fixed / cycles, med_base / nb
    ratio = per_base / per_fast
    table(
        f"Timing (median of the runs; baseline per cycle over {nb} cycles, fast path over {cycles} cycles)",
        ["", "cycles", "runs", "median", "per cycle"],
        [
            [
                f"baseline solve_ivp DOP853 rtol=1e-9 ({nfev_base / nb:.0f} rhs/cycle)",
                nb,
                runs_base,
                fmt_t(med_base),
                fmt_t(per_base),
            ],
            [
                f"fast simulate(), step count chosen ({steps} steps/cycle)",
                cycles,
                runs_fast,
                fmt_t(med_fast),
                fmt_t(per_fast),
            ],
            [f"fast simulate(steps_per_cycle={steps})", cycles, runs_fast, fmt_t(med_fixed), fmt_t(per_fixed)],
            ["choose_steps() alone (part of the chosen-steps row)", "-", runs_fast, fmt_t(med_choose), "-"],
            [
                f"reference solve_ivp DOP853 rtol=1e-12 ({(nfev1 + nfev2) / cycles:.0f} rhs/cycle)",
                cycles,
                1,
                fmt_t(t_ref),
                fmt_t(t_ref / cycles),
            ],
        ],
    )
    print(f"  speed-up per cycle: {ratio:.0f}x (goal >= {SPEEDUP_GOAL:.0f}x: {verdict(ratio >= SPEEDUP_GOAL)})")
    print(f"  note: the baseline runs only {nb} cycles per run (it is slow); its time is reported per cycle.")
    print(
        f"  choosing the step count: {fmt_t(med_choose)}, {100 * med_choose / med_fast:.0f}% of the "
        f"{cycles}-cycle run, {med_choose / per_fixed:.1f} cycles' worth of integration."
    )

    # 5. Accuracy.
    r_nb = fast(nb)
    r_2x = fast(steps_per_cycle=2 * steps)
    err_fast = float(np.max(np.abs(r_fast.xi_end - ref_end)))
    err_fast_nb = float(np.max(np.abs(r_nb.xi_end - ref_nb)))
    err_base = float(np.max(np.abs(xi_base - ref_nb)))
    err_2x = float(np.max(np.abs(r_2x.xi_end - ref_end)))
    table(
        "Final-state error, max |xi - xi_ref| (reference: DOP853 rtol=1e-12 atol=1e-14, matrix form)",
        ["", "cycles", "error"],
        [
            [f"fast simulate() ({steps} steps/cycle)", cycles, f"{err_fast:.2e}"],
            [f"fast simulate() ({steps} steps/cycle)", nb, f"{err_fast_nb:.2e}"],
            ["baseline solve_ivp rtol=1e-9", nb, f"{err_base:.2e}"],
            [f"fast simulate(steps_per_cycle={2 * steps}) (checks the reference)", cycles, f"{err_2x:.2e}"],
        ],
    )
    print(
        f"  fast path over {cycles} cycles: {err_fast:.2e} (goal <= {ERROR_GOAL:.0e}: "
        f"{verdict(err_fast <= ERROR_GOAL)}); final pose x, y, theta0 = "
        f"{ref_end[6]:.4f}, {ref_end[7]:.4f}, {ref_end[8]:.4f}"
    )

    # 6. Long run: time and memory of the result.
    med_long, _, r_long = timed(lambda: fast(long_cycles), 3)
    tracemalloc.start()
    fast(long_cycles)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    max_samples = inspect.signature(simulate).parameters["max_samples"].default
    n = XI0.size
    table(
        f"Memory of the result (trajectory decimated to max_samples = {max_samples:,} samples; "
        "Poincare samples kept in full)",
        ["", "cycles", "time (median of 3)", "per cycle", "samples", "result MB", "peak traced MB"],
        [
            ["fast simulate()", cycles, "-", "-", r_fast.t.size, f"{result_nbytes(r_fast) / 1e6:.2f}", "-"],
            [
                "fast simulate()",
                long_cycles,
                fmt_t(med_long),
                fmt_t(med_long / long_cycles),
                r_long.t.size,
                f"{result_nbytes(r_long) / 1e6:.2f}",
                f"{peak / 1e6:.2f}",
            ],
        ],
    )
    print(
        f"  status {r_long.status!r}: {r_long.message}; {r_long.poincare.shape[0]} Poincare samples. "
        f"Bound: {max_samples * (n + 4) * 8 / 1e6:.1f} MB of trajectory + {(n * 8)} B per cycle."
    )

    # 7. First call, compile and cold start (fresh interpreters).
    env = dict(os.environ)  # unchanged, OPENBLAS_CORETYPE included
    t_pass = statistics.median(run_python(["-c", "pass"], env)[0] for _ in range(runs_cold))
    t_import = statistics.median(
        run_python(["-c", "import trident_cli.dynamics.simulate"], env)[0] for _ in range(runs_cold)
    )

    def cold_runs(*extra: str) -> tuple[float, dict]:
        """Median wall time and median phases of one-cycle simulations in fresh interpreters."""
        out = [run_python(["-c", _COLD_SCRIPT, *extra], env) for _ in range(runs_cold)]
        ph = [json.loads(o[1]) for o in out]
        med = {k: statistics.median(p[k] for p in ph) for k in ph[0] if k not in ("status", "hit", "miss")}
        med["cache"] = "numba cache hit" if all(p["hit"] and not p["miss"] for p in ph) else "numba cache miss"
        return statistics.median(o[0] for o in out), med

    t_cold, ph = cold_runs()
    t_bd, bd = cold_runs("--breakdown")
    rows = [
        [f"first simulate() call in this process ({cache_state})", 1, fmt_t(t_first)],
        ["  of which: the steady-state run (median above)", "", fmt_t(med_fast)],
        ["  of which: lazy imports, cache load or compile, choose steps", "", fmt_t(t_first - med_fast)],
        ['python -c "pass" (interpreter floor)', runs_cold, fmt_t(t_pass)],
        ['python -c "import trident_cli.dynamics.simulate"', runs_cold, fmt_t(t_import)],
        [f"python: one-cycle simulation, wall ({ph['cache']})", runs_cold, fmt_t(t_cold)],
        ["  of which: imports (numpy, trident_cli)", "", fmt_t(ph["import"])],
        ["  of which: the first simulate() call", "", fmt_t(ph["first_call"])],
        ["same, with the first call's lazy imports done (and timed) first", runs_cold, fmt_t(t_bd)],
        ["  import numba", "", fmt_t(bd["numba"])],
        ["  import scipy.integrate (for the DOP853 tableau)", "", fmt_t(bd["scipy"])],
        ["  first simulate() call: load cached kernels + choose steps + run", "", fmt_t(bd["first_call"])],
    ]
    if not args.quick:
        # Compile from scratch: an empty cache directory of our own (the package's cache is not touched).
        tmp = tempfile.mkdtemp(prefix="trident-bench-numba-")
        try:
            t_comp, out = run_python(["-c", _COLD_SCRIPT], {**env, "NUMBA_CACHE_DIR": tmp})
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        p = json.loads(out)
        rows += [
            ["python: one-cycle simulation, empty numba cache (compiles)", 1, fmt_t(t_comp)],
            ["  of which: the first simulate() call (imports + compilation)", "", fmt_t(p["first_call"])],
        ]
    table("Start-up: first call, compilation and cold start (fresh subprocesses, median)", ["", "runs", "time"], rows)


if __name__ == "__main__":
    main()
