"""Start-up of the command line, cold and warm (issue 15, part 2).  Run by hand, not by pytest::

    python bench/bench_startup.py             # 3 trials of each, about 1 minute on a quiet 2-core machine
    python bench/bench_startup.py --trials 5
    python bench/bench_startup.py --json out.json

Every trial is a fresh subprocess of the installed console script ``trident``.  A *cold* trial gets a
fresh, empty HOME (so a fresh user cache directory) and a fresh, empty NUMBA_CACHE_DIR: the first run
after an install.  A *warm* trial reuses one HOME and NUMBA_CACHE_DIR that a first run has filled.
Reported per workload: the median over the trials of the wall time and of the child's user + system CPU
time (the machine may be shared: CPU time is what the command itself costs, wall time includes waiting
for a core), and whether a compile notice appeared on stderr.

Workloads (the goals of issue 15 in brackets):

* ``trident translate`` (default scenario, records a .rrd) cold [<= 2 s, at least <= 4 s];
* ``trident analyze`` cold [<= 2 s, at least <= 4 s];
* ``trident translate`` warm and ``trident translate --no-record --json`` warm [<= 0.6 s, at least <= 1 s];
* ``trident --help`` [<= 0.3 s].

PYTHONDONTWRITEBYTECODE is removed from the children's environment (a user's default: Python keeps
its bytecode); everything else is inherited.  The machine is named (``lscpu``'s model name, CPUs).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _report import fmt_t, table

WORKLOADS = [
    # name, argv, cold, goal (s), least accepted (s)
    ("translate (records), cold", ["translate", "--out", "{tmp}/run.rrd"], True, 2.0, 4.0),
    ("analyze, cold", ["analyze", "--json"], True, 2.0, 4.0),
    ("translate (records), warm", ["translate", "--out", "{tmp}/run.rrd"], False, 0.6, 1.0),
    ("translate --no-record --json, warm", ["translate", "--no-record", "--json"], False, 0.6, 1.0),
    ("analyze --json, warm", ["analyze", "--json"], False, None, None),
    ("--help", ["--help"], False, 0.3, 0.3),
]


def machine() -> str:
    """``lscpu``'s model name and CPU count (or what platform knows)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        info = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
        return f"{info.get('Model name', '?').strip()}, {info.get('CPU(s)', '?').strip()} CPUs"
    except (OSError, subprocess.CalledProcessError):  # pragma: no cover - no lscpu
        import platform

        return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"


def _trident() -> str:
    exe = Path(sys.executable).with_name("trident")
    return str(exe) if exe.exists() else (shutil.which("trident") or "trident")


def run_once(argv: list[str], home: str, cache: str, tmp: str) -> dict:
    """One subprocess: wall time, the child's user + system CPU time, exit code, compile notice seen."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(HOME=home, NUMBA_CACHE_DIR=cache, XDG_CACHE_HOME=os.path.join(home, ".cache"))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    tic = time.perf_counter()
    p = subprocess.run(
        [_trident(), *[a.format(tmp=tmp) for a in argv]], env=env, capture_output=True, text=True, cwd=tmp
    )
    wall = time.perf_counter() - tic
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, "rc": p.returncode, "notice": "compiling" in p.stderr}


def measure(trials: int) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="trident-startup-") as root:
        warm_home, warm_cache = os.path.join(root, "warm-home"), os.path.join(root, "warm-cache")
        os.makedirs(warm_home)
        run_once(["translate", "--out", "{tmp}/run.rrd"], warm_home, warm_cache, root)  # fill the warm cache
        run_once(["analyze", "--json"], warm_home, warm_cache, root)
        for name, argv, cold, goal, least in WORKLOADS:
            res = []
            for i in range(trials):
                if cold:
                    tag = f"{name[:9]}-{i}"
                    home, cache = os.path.join(root, f"home-{tag}"), os.path.join(root, f"cache-{tag}")
                    os.makedirs(home)
                else:
                    home, cache = warm_home, warm_cache
                res.append(run_once(argv, home, cache, root))
            rows.append(
                {
                    "workload": name,
                    "goal_s": goal,
                    "least_s": least,
                    "wall_s": statistics.median(r["wall"] for r in res),
                    "cpu_s": statistics.median(r["cpu"] for r in res),
                    "walls": [r["wall"] for r in res],
                    "cpus": [r["cpu"] for r in res],
                    "exit_codes": sorted({r["rc"] for r in res}),
                    "compile_notice": any(r["notice"] for r in res),
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = ap.parse_args()
    name = machine()
    load = os.getloadavg()
    print(f"machine: {name}; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; python {sys.version.split()[0]}")
    rows = measure(args.trials)
    table(
        f"start-up, median of {args.trials} trials (wall; user + sys CPU of the child)",
        ["workload", "wall", "cpu", "goal (least)", "exit", "compiles"],
        [
            [
                r["workload"],
                fmt_t(r["wall_s"]),
                fmt_t(r["cpu_s"]),
                "-" if r["goal_s"] is None else f"{r['goal_s']:g} s ({r['least_s']:g} s)",
                ",".join(map(str, r["exit_codes"])),
                "yes" if r["compile_notice"] else "no",
            ]
            for r in rows
        ],
    )
    if args.json is not None:
        args.json.write_text(
            json.dumps({"machine": name, "load_average": load, "trials": args.trials, "rows": rows}, indent=2)
        )


if __name__ == "__main__":
    main()
