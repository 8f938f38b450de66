"""Benchmark of the whole command ``trident translate`` against the naive ``solve_ivp`` baseline.

Run by hand, not by pytest::

    python bench/bench_translate.py            # full run, about 40 s
    python bench/bench_translate.py --quick    # about 20 s: 5 runs, 5 baseline cycles, no compilation

Workload: ``trident translate --cycles 2000 --no-record --json`` on the default scenario (the paper's
Fig. 3 translation gait, Case 2, K1 = [0, -0.69, 0], K2 = [0.49, 0, 0.49], eps = 0.2, omega = 1, the
workload of bench_simulate.py), timed as the wall time of a fresh subprocess: interpreter start,
imports, numba's cache load, the scenario, the simulation, the analysis after it and the JSON output
are all included.

* baseline: ``solve_ivp(DOP853, rtol=1e-9, atol=1e-11)`` on the matrix form of eq. (7)
  (``bench/_baseline.py``, shared with bench_simulate.py), in a fresh subprocess with its imports
  (numpy, scipy.integrate, trident_cli.model.kinematics).  2000 cycles would take about a minute, so it
  runs ``--baseline-cycles`` cycles and is scaled: once its start-up (interpreter + imports) plus
  2000 / baseline-cycles times its integration.
* integration alone: the baseline's integration scaled to 2000 cycles, against the command's
  ``timing.simulate_s`` (JSON: the time inside the compiled integrator) and against a steady-state
  ``simulate()`` call in this process.

Goals: the whole command >= 20x faster than the baseline (per 2000 cycles, imports included), and
>= 200x for the integration alone.  Also measured: the command's cold start (``trident --help``,
``trident translate --cycles 1``), and (not with --quick) the first-ever run with an empty numba
cache (a fresh temporary NUMBA_CACHE_DIR; the package's own cache is not touched).

The script neither sets nor changes OPENBLAS_CORETYPE; it only prints its value.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.metadata import version  # not `import numba`: the first simulate() call must pay for that
from pathlib import Path

import numpy as np
from _report import fmt_t, table

BENCH_DIR = Path(__file__).resolve().parent
CYCLES = 2000
CMD_GOAL = 20.0
INTEGRATION_GOAL = 200.0
AGREE_TOL = 1e-6  # the baseline and the command must describe the same motion

# The baseline in a fresh interpreter: argv = [bench dir, cycles].  Prints its phases as JSON.
_BASELINE_SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
import numpy as np
import scipy.integrate
from _baseline import BASELINE_TOL, XI0, solve_matrix
t1 = time.perf_counter()
xi, nfev = solve_matrix(XI0, 0.0, int(sys.argv[2]), BASELINE_TOL)
t2 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "integration": t2 - t1, "nfev": nfev, "xi": xi.tolist()}))
"""


# --------------------------------------------------------------------------------------------
# Helpers


def spread(times) -> str:
    t = list(times)
    return f"{fmt_t(min(t))} - {fmt_t(max(t))}"


def verdict(ok: bool) -> str:
    return "goal met" if ok else "GOAL MISSED"


def run(argv: list[str], env: dict) -> tuple[float, str]:
    """Wall time and stdout of a fresh subprocess (it must exit with 0)."""
    t0 = time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True, env=env, check=False)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)!r} exited with {p.returncode}:\n{p.stderr}")
    return dt, p.stdout


def trident_exe() -> str:
    """The `trident` console script next to this interpreter (the venv's), else the one on PATH."""
    exe = Path(sys.executable).with_name("trident")
    if exe.is_file():
        return str(exe)
    found = shutil.which("trident")
    if found is None:
        sys.exit(
            "the `trident` console script was found neither next to this python nor on PATH; "
            "install the project first (pip install -e .)"
        )
    return found


def translate(exe: str, cycles: int, env: dict) -> tuple[float, dict]:
    """Wall time and parsed JSON of `trident translate --cycles N --no-record --json`."""
    dt, out = run([exe, "translate", "--cycles", str(cycles), "--no-record", "--json"], env)
    d = json.loads(out)
    if d.get("status") != "ok" or d.get("cycles") != cycles:
        raise RuntimeError(f"trident translate did not complete {cycles} cycles: {d.get('status')}: {d.get('message')}")
    return dt, d


# --------------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--repeats", type=int, help="timed runs of every measurement, at least 5 (default 7; 5 with --quick)"
    )
    ap.add_argument(
        "--baseline-cycles", type=int, help="cycles of each baseline run, scaled to 2000 (default 20; 5 with --quick)"
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="defaults of 5 runs and 5 baseline cycles; no first-ever run with an empty numba cache",
    )
    args = ap.parse_args()
    runs = max(5, args.repeats if args.repeats is not None else (5 if args.quick else 7))
    nb = max(1, min(CYCLES, args.baseline_cycles if args.baseline_cycles is not None else (5 if args.quick else 20)))
    exe = trident_exe()
    env = dict(os.environ)  # unchanged, OPENBLAS_CORETYPE included

    print(
        f"trident translate benchmark: `trident translate --cycles {CYCLES} --no-record --json`, "
        "default scenario (paper, Fig. 3)"
    )
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {version('scipy')}, "
        f"numba {version('numba')}; {platform.machine()}, {os.cpu_count()} CPUs; "
        f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')}"
    )
    print(f"command: {exe}; {runs} runs of each measurement (median), baseline over {nb} cycles per run")

    # 1. In-process simulate() on exactly the command's inputs (the default scenario's).  Nothing has
    #    touched numba yet, so the first call pays its import and the load of the cached kernels.
    from trident_cli.app.scenario import DEFAULT_TRANSLATE, default_scenario_path, load_scenario
    from trident_cli.dynamics.simulate import simulate
    from trident_cli.model.kinematics import CASE_ROOT

    sc = load_scenario(default_scenario_path(DEFAULT_TRANSLATE))
    geom, xi0, gait = sc.geometry(), sc.xi0(), sc.explicit_gait()
    numba_before = "numba" in sys.modules

    def sim():
        r = simulate(geom, xi0, gait, CYCLES, CASE_ROOT, threshold=sc.robot.singularity_threshold, samples_per_cycle=32)
        if r.status != "ok":
            sys.exit(f"simulate() did not complete: {r.message}")
        return r

    t0 = time.perf_counter()
    r_sim = sim()
    t_first = time.perf_counter() - t0

    # 2. The command and the baseline in fresh subprocesses, and simulate() in this process, taken in
    #    turn, one of each per round, so that a slow spell of the machine weighs on all three alike.
    #    One untimed warm-up of the command first (it fills the package's numba cache if the kernels
    #    changed since the last run, and the OS file cache).  The baseline runs nb cycles.
    t_warm, _ = translate(exe, 1, env)
    cmd, base, t_pure = [], [], []
    for _ in range(runs):
        cmd.append(translate(exe, CYCLES, env))
        wall, out = run([sys.executable, "-c", _BASELINE_SCRIPT, str(BENCH_DIR), str(nb)], env)
        base.append((wall, json.loads(out)))
        t0 = time.perf_counter()
        sim()
        t_pure.append(time.perf_counter() - t0)
    pure = statistics.median(t_pure)
    cmd_wall = statistics.median(c[0] for c in cmd)
    sim_s = statistics.median(c[1]["timing"]["simulate_s"] for c in cmd)
    rest = statistics.median(c[0] - c[1]["timing"]["simulate_s"] for c in cmd)
    poincare = np.array(cmd[-1][1]["poincare"], dtype=float)
    if np.max(np.abs(poincare[-1] - r_sim.xi_end)) > 1e-12:
        print("  WARNING: the command's final state differs from simulate()'s on the scenario's inputs")

    b_wall = statistics.median(b[0] for b in base)
    b_int = statistics.median(b[1]["integration"] for b in base)
    b_fixed = statistics.median(b[0] - b[1]["integration"] for b in base)  # interpreter + imports + exit
    b_imports = statistics.median(b[1]["imports"] for b in base)
    b_per_cycle = b_int / nb
    b_int_full = b_per_cycle * CYCLES
    b_wall_full = b_fixed + b_int_full
    nfev = base[-1][1]["nfev"]
    agree = float(np.max(np.abs(np.array(base[-1][1]["xi"]) - poincare[nb])))

    # 3. Cold start, fresh subprocesses.
    t_pass = statistics.median(run([sys.executable, "-c", "pass"], env)[0] for _ in range(runs))
    t_help = statistics.median(run([exe, "--help"], env)[0] for _ in range(runs))
    one = [translate(exe, 1, env) for _ in range(runs)]
    t_one = statistics.median(o[0] for o in one)
    t_one_sim = statistics.median(o[1]["timing"]["simulate_s"] for o in one)
    compiled = None
    if not args.quick:
        tmp = tempfile.mkdtemp(prefix="trident-bench-numba-")
        try:
            t_comp, d_comp = translate(exe, 1, {**env, "NUMBA_CACHE_DIR": tmp})
            n_files = sum(len(f) for _, _, f in os.walk(tmp))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        compiled = (t_comp, d_comp["timing"]["simulate_s"], n_files)

    # ---- report
    scale = CYCLES / nb
    table(
        f"Whole command vs baseline (fresh subprocesses, wall time, imports included; median of {runs} runs)",
        ["", "cycles", "measured", "range of the runs", f"per {CYCLES} cycles"],
        [
            [
                f"trident translate --cycles {CYCLES} --no-record --json",
                CYCLES,
                fmt_t(cmd_wall),
                spread(c[0] for c in cmd),
                fmt_t(cmd_wall),
            ],
            [
                "  of which: timing.simulate_s (JSON)",
                "",
                fmt_t(sim_s),
                spread(c[1]["timing"]["simulate_s"] for c in cmd),
                fmt_t(sim_s),
            ],
            ["  of which: the rest (interpreter, imports, scenario, analysis, JSON)", "", fmt_t(rest), "", fmt_t(rest)],
            [
                f"baseline solve_ivp DOP853 rtol=1e-9 ({nfev / nb:.0f} rhs/cycle), python -c",
                nb,
                fmt_t(b_wall),
                spread(b[0] for b in base),
                fmt_t(b_wall_full),
            ],
            ["  of which: interpreter + imports + exit (counted once)", "", fmt_t(b_fixed), "", fmt_t(b_fixed)],
            ["    imports alone (numpy, scipy.integrate, trident_cli.model.kinematics)", "", fmt_t(b_imports), "", ""],
            [
                f"  of which: integration (scaled x{scale:g})",
                "",
                fmt_t(b_int),
                spread(b[1]["integration"] for b in base),
                fmt_t(b_int_full),
            ],
        ],
    )
    print(
        f"  note: the baseline runs only {nb} cycles per run (2000 would take about "
        f"{b_wall_full:.0f} s); per 2000 cycles = its start-up once + {scale:g} x its integration."
    )
    print(
        f"  check: baseline state after {nb} cycles vs the command's Poincare sample {nb}: max diff "
        f"{agree:.1e}" + ("" if agree <= AGREE_TOL else "  WARNING: NOT THE SAME MOTION")
    )

    table(
        f"Integration alone, per {CYCLES} cycles (median)",
        ["", "runs", "time", "range of the runs", "ratio"],
        [
            [
                f"baseline integration (scaled from {nb} cycles, {fmt_t(b_per_cycle)} per cycle)",
                runs,
                fmt_t(b_int_full),
                "",
                "1x",
            ],
            ["command's timing.simulate_s", runs, fmt_t(sim_s), "", f"{b_int_full / sim_s:.0f}x"],
            [
                "simulate() in this process, steady state",
                runs,
                fmt_t(pure),
                spread(t_pure),
                f"{b_int_full / pure:.0f}x",
            ],
            [
                "simulate() in this process, first call (numba import, cache load, run)"
                + ("" if not numba_before else " [numba was already imported]"),
                1,
                fmt_t(t_first),
                "",
                f"{b_int_full / t_first:.0f}x",
            ],
        ],
    )
    print(
        "  timing.simulate_s is the time inside the compiled integrator (after its code is loaded); "
        "timing.run_s is the whole run_scenario."
    )

    rows = [
        ['python -c "pass" (interpreter floor)', runs, fmt_t(t_pass), ""],
        ["trident --help", runs, fmt_t(t_help), ""],
        ["trident translate --cycles 1 --no-record --json", runs, fmt_t(t_one), fmt_t(t_one_sim)],
        ["  (the untimed warm-up run before everything, the same command)", 1, fmt_t(t_warm), ""],
    ]
    if compiled is not None:
        rows.append(
            [
                f"same, first-ever run: empty NUMBA_CACHE_DIR (compiles; {compiled[2]} cache files written)",
                1,
                fmt_t(compiled[0]),
                fmt_t(compiled[1]),
            ]
        )
    else:
        rows.append(["same, first-ever run with an empty numba cache", "-", "skipped (--quick)", ""])
    table("Cold start (fresh subprocesses, wall time, median)", ["", "runs", "wall", "timing.simulate_s"], rows)

    r_cmd = b_wall_full / cmd_wall
    r_int = b_int_full / sim_s
    r_pure = b_int_full / pure
    print(f"\nRatios (baseline / trident, per {CYCLES} cycles)")
    print(f"  whole command, imports included: {fmt_t(b_wall_full)} / {fmt_t(cmd_wall)} = {r_cmd:.1f}x")
    print(f"  integration, timing.simulate_s:  {fmt_t(b_int_full)} / {fmt_t(sim_s)} = {r_int:.0f}x")
    print(f"  integration, steady simulate():  {fmt_t(b_int_full)} / {fmt_t(pure)} = {r_pure:.0f}x")
    print(f"\nverdict: whole command >= {CMD_GOAL:.0f}x faster: {r_cmd:.1f}x, {verdict(r_cmd >= CMD_GOAL)}")
    print(
        f"verdict: integration alone (timing.simulate_s) >= {INTEGRATION_GOAL:.0f}x faster: {r_int:.0f}x, "
        f"{verdict(r_int >= INTEGRATION_GOAL)}"
        f" (steady-state simulate(): {r_pure:.0f}x, {verdict(r_pure >= INTEGRATION_GOAL)})"
    )


if __name__ == "__main__":
    main()
