"""trident against its peers, side by side in one process, at equal accuracy.

Run by hand, not by pytest, from the repository root::

    python bench/bench_peers.py            # full run, 6-8 minutes on a shared 2-CPU VM
    python bench/bench_peers.py --quick    # 30-40 s (most of it numbalsoda's import and numba compiling):
                                           # 3 runs; trident and numbalsoda only; 10^3 long cycles

The model, the right-hand sides and the peers are in ``bench/_peers.py``.  Procedure:

1. A reference per workload: a fixed-step DOP853 (its 8th-order weights) at 128 steps per cycle on the
   compiled closed-form RHS, with Kahan-compensated state updates and cycle-local time, so that round-off
   does not pile up over 10^6 steps (``_peers.run_reference``).  Checked against itself at 64 steps and
   against numbalsoda at rtol = atol = 1e-13 (both differences are printed in each table's title).
2. Accuracy targets, measured against the reference in the max-norm over the whole state (angles in rad,
   position in units of the body radius): (A) the final state within 1e-6; (B) every Poincare sample
   xi(kT) within 1e-8.  B is not applied to the 10^4-cycle run: there the heading reaches -159 rad and
   the pose amplifies any 1e-12 difference in the joints into ~1e-8 (the reference at 64 and 128 steps
   differ by 1.4e-8), so 1e-8 would measure round-off, not the integrators.
3. Each adaptive peer gets the loosest tolerance of a half-decade ladder (rtol = atol = 1e-3, 3.16e-4, ...,
   1e-13) that meets the target *and* whose next tighter rung meets it too (so that a lucky cancellation at
   one rung is not taken).  trident's fixed-step integrator runs twice: as a user calls it (steps chosen
   automatically, today for 1e-11 per cycle) and at the fewest fixed ``steps_per_cycle`` meeting the target
   by the same rule, so that every row has the same accuracy.
4. Timing: ``--repeats`` rounds; in each round every peer runs once, in a rotated order, so that a slow spell
   of the shared machine weighs on all alike (the slow scipy rows: half as many runs, at least 3).
   Medians of the wall time per cycle, the range (min-max) of the runs, and the median CPU time of the
   process (less sensitive to other processes sharing the cores).  Compile times (numba, jax) are
   excluded from the runs and printed apart.  Ratio columns: the row's median time over trident's (as a
   user calls it) and over numbalsoda's, of the wall times / of the CPU times; above 1 the row is slower.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _peers as P  # noqa: E402
from _report import table  # noqa: E402

T = P.T
LADDER = [10.0 ** (-k / 2) for k in range(6, 27)]  # 1e-3 ... 1e-13
STEP_LADDER = [4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 18, 20, 24, 28, 32, 40, 48, 64, 96]
REF_TOL = 1e-13


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name")), "?")
    except Exception:
        model = platform.processor() or "?"
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (
        f"{model}, {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
        f"Python {platform.python_version()}; {datetime.datetime.now():%Y-%m-%d %H:%M}"
    )


class Workload:
    def __init__(self, name, N, cycles, spc, crit, target):
        self.name, self.N, self.cycles, self.spc, self.crit, self.target = name, N, cycles, spc, crit, target
        self.t_poinc = np.arange(cycles + 1) * T
        self.t_eval = np.arange(cycles * spc + 1) * (T / spc)  # peers' sample times (Poincare every spc-th)
        self.ref = None  # at t_eval

    def errors(self, poinc: np.ndarray) -> tuple[float, float]:
        """(final-state error, max Poincare-sample error) of (cycles+1, n) Poincare samples."""
        rp = self.ref[:: self.spc]
        e = np.abs(poinc - rp).max(axis=1)
        return float(e[-1]), float(e.max())

    def meets(self, poinc) -> bool:
        fin, mx = self.errors(poinc)
        v = fin if self.crit == "final" else mx
        return bool(np.isfinite(v) and v <= self.target)


_PICKED: dict = {}


def pick_tolerance(w: Workload, run, peer: str) -> float | None:
    """The loosest ladder rung that meets the target with its next tighter rung; ``run(tol)`` gives the
    Poincare samples (cycles+1, n).  Cached per (peer, N, cycles, criterion, target)."""
    key = (peer, w.N, w.cycles, w.crit, w.target)
    if key not in _PICKED:
        _PICKED[key] = _pick_tolerance(w, run)
    return _PICKED[key]


def _pick_tolerance(w: Workload, run) -> float | None:
    prev_ok = None
    for tol in LADDER:
        try:
            ok = w.meets(run(tol))
        except Exception:
            ok = False
        if ok and prev_ok is not None:
            return prev_ok
        prev_ok = tol if ok else None
    return prev_ok


def pick_steps(w: Workload) -> int | None:
    key = ("trident", w.N, w.cycles, w.crit, w.target)
    if key not in _PICKED:
        _PICKED[key] = _pick_steps(w)
    return _PICKED[key]


def _pick_steps(w: Workload) -> int | None:
    prev = None
    for m in STEP_LADDER:
        ok = w.meets(P.run_trident(w.N, w.cycles, 1, m)[0])
        if ok and prev is not None:
            return prev
        prev = m if ok else None
    return prev


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def timed2(fn) -> tuple[float, float]:
    """(wall, CPU) seconds of fn(); the CPU time (all the process's threads) is less sensitive to other
    processes taking turns on the same cores."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def _wkc(wc):
    """(wall, None, cpu) from timed2's (wall, cpu)."""
    return wc[0], None, wc[1]


def run_workload(w: Workload, args, avail, compile_s: dict) -> list[list[str]]:
    """Choose the tolerances, time the peers interleaved, return the table rows."""
    every = spc = w.spc
    # the reference and two checks of it: the same at half the steps, and numbalsoda at rtol 1e-13
    w.ref = P.run_reference(w.N, w.cycles, spc)
    half = P.run_reference(w.N, w.cycles, 1, P.REF_STEPS // 2)
    ref_chk = {"half steps": float(np.abs(half - w.ref[::every]).max())}
    if avail["numbalsoda"] is None:
        nb13 = P.run_numbalsoda(P.xi0(w.N), w.t_poinc, REF_TOL, REF_TOL, N=w.N)
        ref_chk["numbalsoda 1e-13"] = float(np.abs(nb13 - w.ref[::every]).max())

    peers = {}  # name -> (label, setting, callable returning Poincare samples, extra info)
    y0 = P.xi0(w.N)

    def poinc_of(states):
        return states[::every]

    # trident as a user calls it, and at the fewest fixed steps that meet the target
    def n_samples(steps=None):
        return (P.run_trident(w.N, w.cycles, spc, steps)[1].size - 1) / w.cycles

    steps_auto = P.run_trident(w.N, w.cycles, 1)[3]
    auto_set = f"auto: {steps_auto} steps" + (f", {n_samples():g} samples/cycle" if spc > 1 else "")
    peers["trident"] = ("trident simulate() (auto steps)", auto_set, lambda: P.run_trident(w.N, w.cycles, spc)[0])
    m = pick_steps(w)
    fixed = [] if m is None else [m]
    if m is not None and spc > 1 and m % spc:
        fixed.append(spc * -(-m // spc))  # the fewest steps that give spc samples per cycle
    for j, mm in enumerate(fixed):
        key = "trident_fixed" if j == 0 else "trident_fixed_spc"
        st = f"{mm} steps" + (f", {n_samples(mm):g} samples/cycle" if spc > 1 else "")
        peers[key] = (
            f"trident simulate(steps_per_cycle={mm})",
            st,
            lambda mm=mm: P.run_trident(w.N, w.cycles, spc, mm)[0],
        )
    if avail["numbalsoda"] is None:
        tol = pick_tolerance(w, lambda r: P.run_numbalsoda(y0, w.t_poinc, r, r, N=w.N), "numbalsoda")
        if tol is not None:
            peers["numbalsoda"] = (
                "numbalsoda dop853, numba cfunc",
                f"rtol=atol={tol:.3g}",
                lambda tol=tol: poinc_of(P.run_numbalsoda(y0, w.t_eval, tol, tol, N=w.N)),
            )
    if w.N == 2 and avail["diffrax"] is None and not args.no_diffrax:
        c1 = P.diffrax_compile_s(w.t_poinc)
        compile_s.setdefault(f"diffrax ({w.cycles + 1} save times)", c1)
        tol = pick_tolerance(w, lambda r: P.run_diffrax(y0, w.t_poinc, r, r), "diffrax")
        if tol is not None:
            if spc != 1:
                compile_s.setdefault(f"diffrax ({w.t_eval.size} save times)", P.diffrax_compile_s(w.t_eval))
            peers["diffrax"] = (
                "diffrax Dopri8, jit, float64",
                f"rtol=atol={tol:.3g}",
                lambda tol=tol: poinc_of(P.run_diffrax(y0, w.t_eval, tol, tol)),
            )
    if w.N == 2 and w.cycles <= args.scipy_max_cycles and not args.no_scipy:
        tol = pick_tolerance(w, lambda r: P.run_scipy(y0, w.t_poinc, r, r), "scipy")
        if tol is not None:
            peers["scipy"] = (
                "scipy DOP853, pure-Python closed form",
                f"rtol=atol={tol:.3g}",
                lambda tol=tol: poinc_of(P.run_scipy(y0, w.t_eval, tol, tol)),
            )
            if not args.no_baseline:
                bc = min(w.cycles, args.baseline_cycles)
                tb = np.arange(bc * spc + 1) * (T / spc)
                peers["baseline"] = (
                    f"baseline: scipy DOP853, matrix form ({bc} cycles)",
                    f"rtol=atol={tol:.3g}",
                    lambda tol=tol, tb=tb: poinc_of(P.run_baseline(y0, tb, tol, tol)),
                )
    closed, why = P.closed_route()
    if w.N == 2 and closed is not None:
        peers["closed"] = (f"trident closed form ({why})", None, lambda: closed(w.cycles, spc).poincare)

    # accuracy of what is timed (one untimed run each, which also warms caches)
    acc = {}
    for k, (_, _, fn, *_) in list(peers.items()):
        try:
            pc = fn()
        except Exception as exc:  # e.g. a route under construction elsewhere: report it, leave it out
            if k == "trident":
                raise
            print(f"  peer {k} failed and is left out: {type(exc).__name__}: {exc}")
            del peers[k]
            continue
        if k == "baseline":
            nb = pc.shape[0]
            e = np.abs(pc - w.ref[::every][:nb]).max(axis=1)
            acc[k] = (float(e[-1]), float(e.max()), True)
        else:
            fin, mx = w.errors(pc)
            acc[k] = (fin, mx, w.meets(pc))
    names = list(peers)
    times: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}
    for r in range(args.repeats):
        order = names[r % len(names) :] + names[: r % len(names)]
        for k in order:
            if k in ("scipy", "baseline") and r >= max(3, args.repeats // 2):
                continue  # the slow ones: at least 3 runs, half as many as the others
            wt, ct = timed2(peers[k][2])
            times[k].append(wt)
            cpu[k].append(ct)
    cyc = {k: (min(w.cycles, args.baseline_cycles) if k == "baseline" else w.cycles) for k in names}
    per = {k: [t / cyc[k] * 1e6 for t in times[k]] for k in names}
    med = {k: statistics.median(per[k]) for k in names}
    medc = {k: statistics.median(cpu[k]) / cyc[k] * 1e6 for k in names}
    ref_n = "numbalsoda" in med
    rows = []
    for k in names:
        label, setting, *_ = peers[k]
        fin, mx, ok = acc[k]
        rows.append(
            [
                label,
                f"{med[k]:.1f}",
                f"{min(per[k]):.1f}-{max(per[k]):.1f}",
                f"{medc[k]:.1f}",
                f"{med[k] / med['trident']:.2f} / {medc[k] / medc['trident']:.2f}",
                f"{med[k] / med['numbalsoda']:.2f} / {medc[k] / medc['numbalsoda']:.2f}" if ref_n else "-",
                setting or "-",
                f"{fin:.1e}",
                f"{mx:.1e}",
                "" if ok else "MISSED",
                str(len(per[k])),
            ]
        )
    if w.N == 2 and closed is None:
        rows.append(["trident closed form", "not available"] + [""] * (len(HEADER) - 2))
    w.info = dict(ref_chk=ref_chk, med=med, medc=medc, per=per, peers=peers, why=why)
    return rows


HEADER = [
    "route",
    "us/cycle",
    "range",
    "cpu us/cycle",
    "x trident (wall/cpu)",
    "x numbalsoda (wall/cpu)",
    "setting",
    "final err",
    "max Poinc. err",
    "",
    "runs",
]


def profile(args, avail, repeats: int) -> None:
    """Where the time goes: steps, RHS evaluations and cost per evaluation, trident against numbalsoda
    (200 cycles, Poincare samples only; the runs interleaved as in the tables)."""
    from trident_cli.dynamics.general import choose_steps

    cyc = 200
    for N in (2, 3):
        g, x0 = P.geometry(N), P.xi0(N)
        steps = P.run_trident(N, cyc, 1)[3]
        runs = {}  # name -> (fn returning (wall, kernel seconds or None), RHS evals per cycle)

        def trident_auto():
            from trident_cli.dynamics.simulate import simulate

            t, c = time.perf_counter(), time.process_time()
            r = simulate(g, x0, P.gait(), cyc, 2, samples_per_cycle=1)
            return time.perf_counter() - t, r.integrate_s, time.process_time() - c

        def trident_fixed(m):
            from trident_cli.dynamics.simulate import simulate

            t, c = time.perf_counter(), time.process_time()
            r = simulate(g, x0, P.gait(), cyc, 2, samples_per_cycle=1, steps_per_cycle=m)
            return time.perf_counter() - t, r.integrate_s, time.process_time() - c

        def choose():
            return _wkc(timed2(lambda: choose_steps(g, x0, P.gait(), 2)))

        runs[f"trident simulate(), auto ({steps} steps)"] = (trident_auto, 12 * steps)
        fixed = sorted({v for (peer, n, c, *_), v in _PICKED.items() if peer == "trident" and n == N and v})
        for m in fixed:
            runs[f"trident simulate(steps_per_cycle={m})"] = (lambda m=m: trident_fixed(m), 12 * m)
        runs["trident choose_steps() alone"] = (choose, None)
        if avail["numbalsoda"] is None:
            tols = sorted(
                {v for (peer, n, c, *_), v in _PICKED.items() if peer == "numbalsoda" and n == N and v}, reverse=True
            ) or [args.prof_tol_a, args.prof_tol_b]
            ts = np.arange(cyc + 1) * T
            for tol in tols:
                cnt = np.zeros(1)
                P.run_numbalsoda(x0, ts, tol, tol, N=N, counter=cnt)
                runs[f"numbalsoda rtol=atol={tol:.3g}"] = (
                    lambda tol=tol: _wkc(timed2(lambda: P.run_numbalsoda(x0, ts, tol, tol, N=N))),
                    cnt[0] / cyc,
                )
        res = {k: [] for k in runs}
        for r in range(repeats):
            for k in list(runs)[r % len(runs) :] + list(runs)[: r % len(runs)]:
                res[k].append(runs[k][0]())
        rows = []
        for k, (_fn, ev) in runs.items():
            wall = statistics.median(x[0] for x in res[k])
            cpu = statistics.median(x[2] for x in res[k])
            kern = [x[1] for x in res[k] if x[1] is not None]
            kern = statistics.median(kern) if kern else None
            if ev is None:  # choose_steps
                rows.append([k, "", "", f"{wall * 1e3:.3f} ms/call", f"{cpu * 1e3:.3f} ms/call", "", ""])
                continue
            # CPU time per evaluation: the call's CPU time, times the kernel's share of the wall time
            inner = cpu * (kern / wall if kern is not None else 1.0)
            rows.append(
                [
                    k,
                    f"{ev:.0f}",
                    f"{inner / cyc / ev * 1e9:.0f}",
                    f"{wall / cyc * 1e6:.1f}",
                    f"{cpu / cyc * 1e6:.1f}",
                    f"{kern / cyc * 1e6:.1f}" if kern is not None else "-",
                    f"{(wall - kern) * 1e3:.2f} ms" if kern is not None else "-",
                ]
            )
        table(
            f"Where the time goes, N = {N} (200 cycles, Poincare samples only; medians of {repeats}, interleaved)",
            [
                "run",
                "RHS evals/cycle",
                "cpu ns/eval",
                "us/cycle (call)",
                "cpu us/cycle",
                "us/cycle (kernel)",
                "outside kernel per call",
            ],
            rows,
        )
    print(
        "  (trident: 12 stages per step; ns/eval = its kernel time, SimulationResult.integrate_s, per RHS "
        "evaluation, the Runge-Kutta update and the per-step singularity check included.  numbalsoda: "
        "its calls of the RHS counted by the cfunc; ns/eval = the whole call per evaluation, its "
        "step-size control and dense output included.  'outside kernel': simulate()'s Python, the step "
        "choice and array set-up.)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a few runs, no diffrax, no baseline, shorter long run")
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--long-cycles", type=int, default=10_000)
    ap.add_argument("--baseline-cycles", type=int, default=20, help="the matrix-form baseline runs this many cycles")
    ap.add_argument("--scipy-max-cycles", type=int, default=200, help="longer workloads skip the scipy rows")
    ap.add_argument("--no-diffrax", action="store_true")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument(
        "--no-scipy", action="store_true", help="no pure-Python scipy rows (their tolerance search is slow)"
    )
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--json", metavar="PATH", help="also write the tables' medians to PATH (JSON)")
    ap.add_argument("--prof-tol-a", type=float, default=10**-8.5)
    ap.add_argument("--prof-tol-b", type=float, default=10**-10.5)
    args = ap.parse_args()
    if args.quick:
        args.repeats, args.long_cycles = 3, 1000
        args.no_diffrax = args.no_baseline = args.no_scipy = args.no_profile = True
    args.repeats = max(args.repeats, 3)

    print("bench_peers:", machine())
    print("versions:", ", ".join(f"{k} {v}" for k, v in P.versions().items()))
    avail = P.available()
    for k, why in avail.items():
        if why is not None:
            print(f"peer {k}: NOT AVAILABLE ({why})")
    compile_s = {f"import {k}": v for k, v in P.IMPORT_S.items()}
    if avail["numbalsoda"] is None:
        compile_s["numbalsoda (numba cfuncs, its njit driver's first call, the reference's compile)"] = (
            P.numbalsoda_compile_s()
        )
    t = time.perf_counter()
    P.run_trident(2, 1, 1)
    P.run_trident(3, 1, 1)
    compile_s["trident (first simulate(): numba import, cache load)"] = time.perf_counter() - t

    A = [
        Workload(f"paper gait, {args.cycles} cycles, Poincare samples only", 2, args.cycles, 1, "final", 1e-6),
        Workload(f"paper gait, {args.cycles} cycles, 32 samples/cycle", 2, args.cycles, 32, "final", 1e-6),
        Workload(
            f"paper gait, {args.long_cycles} cycles, Poincare samples only", 2, args.long_cycles, 1, "final", 1e-6
        ),
    ]
    B = [
        Workload(f"paper gait, {args.cycles} cycles, Poincare samples only", 2, args.cycles, 1, "poinc", 1e-8),
        Workload(f"paper gait, {args.cycles} cycles, 32 samples/cycle", 2, args.cycles, 32, "poinc", 1e-8),
        Workload(
            f"N = 3 links per branch, {args.cycles} cycles, Poincare samples only", 3, args.cycles, 1, "poinc", 1e-8
        ),
    ]
    dump = {"machine": machine(), "versions": P.versions(), "workloads": []}
    for title, ws in (("A: final state within 1e-6", A), ("B: every Poincare sample within 1e-8", B)):
        for w in ws:
            rows = run_workload(w, args, avail, compile_s)
            dump["workloads"].append(
                {
                    "table": title,
                    "workload": w.name,
                    "ref_check": w.info["ref_chk"],
                    "rows": [dict(zip(HEADER, r)) for r in rows],
                }
            )
            chk = ", ".join(f"{k} {v:.1e}" for k, v in w.info["ref_chk"].items())
            table(
                f"{title} -- {w.name}  (reference: compensated fixed-step DOP853, {P.REF_STEPS} steps/cycle; "
                f"it differs from: {chk})",
                HEADER,
                rows,
            )
    table(
        "Compile / first-call times (excluded from the rows above)",
        ["what", "seconds"],
        [[k, f"{v:.2f}"] for k, v in compile_s.items()],
    )
    dump["compile_s"] = compile_s
    if args.json:
        import json

        with open(args.json, "w") as fh:
            json.dump(dump, fh, indent=1)
    if not args.no_profile:
        profile(args, avail, args.repeats)
    _, why = P.closed_route()
    if _ is None:
        print(f"\ntrident closed-form route: not available ({why})")


if __name__ == "__main__":
    main()
