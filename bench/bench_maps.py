"""The closed-form maps (issue 9): exact analysis, batch analysis, closed-form simulation, against today's routes.

Run by hand, not by pytest, from the repository root::

    python bench/bench_maps.py            # full run, about 3-5 minutes on a shared 2-CPU VM
    python bench/bench_maps.py --quick    # about 1 minute: 3 rounds, 2,000-point batch, 1,000 long cycles

Sections, all in one process, each timed in rounds (every row once per round, in a rotated order, so that a
slow spell of the shared machine weighs on all rows alike); medians, min-max ranges and CPU-time medians:

a. **Exact analysis of one gait, warm**: ``maps.gait_maps`` (every orbit, multipliers, displacement per
   cycle, loop margin, first order), alone and with ``.as_dict()`` (everything materialised, as ``trident
   analyze --json`` needs it), against today's Newton route (``stability.first_order_equilibria`` +
   ``stability.exact_periodic_orbit`` from the nearest stable first-order equilibrium: one orbit), on the
   paper gait and on a random gait at L = 2, d = 0.5.  The attracting orbit's hinges are checked against
   Newton's.  Goal: <= 50 us.
b. **Batch of random gaits** through ``maps.analyze_batch`` with ``numba.set_num_threads(1)`` and ``(2)``:
   points/s and the speed-up.  Goal: >= 1.8x on 2 cores.
c. **Simulation**, whole ``simulate()`` calls (Python included): the default route (closed form) against the
   general integrator (``route="general", accuracy=tol``) and numbalsoda's DOP853 on a numba cfunc
   (``bench/_peers.py``), each adaptive route at the loosest ``accuracy`` / ``rtol = atol`` of bench_peers'
   half-decade ladder that meets the target with its next tighter rung too: every Poincare sample within
   1e-8 of bench_peers' reference (200 cycles; Poincare samples only, and 32 samples per cycle), the final
   state within 1e-6 (the long run: there 1e-8 per sample is below the reference's own round-off, see
   bench/README.md).  Goals: >= 100x numbalsoda (Poincare only), >= 10x (32 samples per cycle).
d. **General integrator, N = 3** (no closed form), every Poincare sample within 1e-8: within 1.5x of
   numbalsoda.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _peers as P  # noqa: E402
import bench_peers as BP  # noqa: E402
from _report import table  # noqa: E402

XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def rounds(fns: dict, repeats: int) -> dict[str, tuple[list[float], list[float]]]:
    """{name: (wall seconds, CPU seconds)} of ``repeats`` rounds, every fn once per round, rotated order."""
    names = list(fns)
    out = {k: ([], []) for k in names}
    for r in range(repeats):
        for k in names[r % len(names) :] + names[: r % len(names)]:
            t, c = time.perf_counter(), time.process_time()
            fns[k]()
            out[k][0].append(time.perf_counter() - t)
            out[k][1].append(time.process_time() - c)
    return out


def med(x):
    return statistics.median(x)


def rng_str(x, scale=1e6, fmt="{:.1f}"):
    return (fmt + "-" + fmt).format(min(x) * scale, max(x) * scale)


# ---------------------------------------------------------------------------------------------
# a. one gait


def random_gait(seed: int):
    from trident_cli.model.gait import Gait

    r = np.random.default_rng(seed)
    K1, K2 = r.normal(size=3), r.normal(size=3)
    K1 *= 0.69 / np.linalg.norm(K1)
    K2 *= 0.69 / np.linalg.norm(K2)
    return Gait(K1, K2, 0.2, 1.0)


def newton_route(geom, phi1, gait):
    from trident_cli.analysis import stability as sb

    eqs = sb.first_order_equilibria(geom, phi1, gait, 2)
    e = sb.nearest_stable(eqs, np.zeros(3))
    guess = e.hinge if e is not None else (eqs[0].hinge if eqs else np.zeros(3))
    return sb.exact_periodic_orbit(geom, phi1, gait, guess)


def section_a(args) -> dict:
    from trident_cli.maps import _layout
    from trident_cli.maps import joint_maps as maps
    from trident_cli.model.gait import Gait
    from trident_cli.model.geometry import Geometry

    cases = [("paper gait (L = 2, d = 1)", Geometry(), Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0))]
    gr = Geometry(link_length=2.0, wheel_offset=0.5)
    cases.append((f"random gait seed {args.seed} (L = 2, d = 0.5)", gr, random_gait(args.seed)))
    res = {}
    for label, geom, gait in cases:
        an = maps.gait_maps(geom, XI0, gait)  # warm (kernels loaded)
        an.as_dict()
        orb = newton_route(geom, XI0[:3], gait)
        k = maps._k()  # where the time goes: the compiled call alone, on the inputs gait_maps builds
        par = maps.case2_par(geom, XI0, gait, 1e-3)
        buf = np.empty(_layout.N_OUT)
        k.case2_flat(par, buf)
        assert np.allclose(buf[: _layout.N_OUT], maps._case2_flat(geom, XI0, gait, 1e-3), equal_nan=True)
        fns = {
            "maps.gait_maps": lambda: maps.gait_maps(geom, XI0, gait),
            "  its compiled call alone (_kernels.case2_flat)": lambda: k.case2_flat(par, buf),
            "maps.gait_maps(...).as_dict()": lambda: maps.gait_maps(geom, XI0, gait).as_dict(),
            "Newton: first_order_equilibria + exact_periodic_orbit": lambda: newton_route(geom, XI0[:3], gait),
        }
        r = rounds(fns, args.repeats_a)
        base = med(r["maps.gait_maps"][0])
        rows = [
            [k, f"{med(w) * 1e6:,.1f}", rng_str(w, fmt="{:,.1f}"), f"{med(c) * 1e6:,.1f}", f"{med(w) / base:,.0f}x"]
            for k, (w, c) in r.items()
        ]
        classes = [m.cls for m in an.branch_maps]
        att = an.attracting_cycle
        if att is not None and orb.converged:
            d = np.abs((att.hinge - orb.hinge + np.pi) % (2 * np.pi) - np.pi).max()
            mu = np.abs(np.abs(np.sort(np.abs(att.multipliers))) - np.sort(np.abs(orb.multipliers))).max()
            chk = f"attracting orbit vs Newton: hinges {d:.1e}, |mu| {mu:.1e}"
        else:
            chk = (
                f"attracting orbit: {'none' if att is None else att.hinge.round(6).tolist()}; Newton "
                f"{'converged to ' + str(orb.hinge.round(6).tolist()) if orb.converged else 'did not converge'}"
            )
        chk += f"; steps per cycle {an.steps_per_cycle}, error estimate {an.error_estimate:.1e}"
        table(
            f"a. exact analysis of one gait, warm -- {label}: {an.status}, classes {classes}, "
            f"{len(an.exact_cycles)} orbit(s); {chk}  (us per call, {args.repeats_a} rounds)",
            ["route", "us/call", "range", "cpu us", "x gait_maps"],
            rows,
        )
        res[label] = {k: med(w) for k, (w, c) in r.items()}
        res[label + " range"] = {k: (min(w), max(w)) for k, (w, c) in r.items()}
    return res


# ---------------------------------------------------------------------------------------------
# b. batch


def batch_inputs(n: int, seed: int) -> dict:
    r = np.random.default_rng(seed)
    K1, K2 = r.normal(size=(n, 3)), r.normal(size=(n, 3))
    K1 *= (0.69 / np.linalg.norm(K1, axis=1))[:, None]
    K2 *= (0.69 / np.linalg.norm(K2, axis=1))[:, None]
    xi0 = np.tile(XI0, (n, 1))
    return dict(
        body_radius=np.ones(n),
        link_length=np.full(n, 2.0),
        wheel_offset=np.ones(n),
        xi0=xi0,
        K1=K1,
        K2=K2,
        epsilon=r.uniform(0.05, 0.3, n),
        omega=np.ones(n),
    )


def section_b(args) -> dict:
    import numba

    from trident_cli.maps import joint_maps as maps

    inp = batch_inputs(args.batch, args.seed)
    nmax = numba.config.NUMBA_NUM_THREADS
    threads = [t for t in (1, 2) if t <= nmax]
    outs = {}
    for t in threads:  # warm, and the results must not depend on the thread count
        numba.set_num_threads(t)
        outs[t] = maps.analyze_batch(**inp)
    same = all(
        np.array_equal(outs[threads[0]].status, o.status)
        and np.array_equal(outs[threads[0]].hinge_fixed_point, o.hinge_fixed_point, equal_nan=True)
        for o in outs.values()
    )

    def run(t):
        numba.set_num_threads(t)
        maps.analyze_batch(**inp)

    r = rounds({f"{t} thread(s)": (lambda t=t: run(t)) for t in threads}, args.repeats_b)
    numba.set_num_threads(nmax)
    o = outs[threads[0]]
    st = {n: int(np.sum(o.status == c)) for c, n in maps.STATUS_NAMES.items()}
    rows = []
    w1 = r["1 thread(s)"][0]
    for k, (w, c) in r.items():
        rows.append(
            [
                k,
                f"{args.batch / med(w):,.0f}",
                f"{args.batch / max(w):,.0f}-{args.batch / min(w):,.0f}",
                f"{med(w) / args.batch * 1e6:.1f}",
                f"{med(c) / args.batch * 1e6:.1f}",
                f"{med(w1) / med(w):.2f}x",
            ]
        )
    # the speed-up of each round's pair (the two runs of a round share the machine's state)
    pair = [a / b for a, b in zip(w1, r["2 thread(s)"][0])] if "2 thread(s)" in r else []
    table(
        f"b. analyze_batch, {args.batch:,} random gaits (paper geometry and roots, |K1| = |K2| = 0.69, eps in "
        f"[0.05, 0.3]): {st}; stable {int(o.stable.sum())}, unfolded stable {int(o.unfolded_stable.sum())}; "
        f"identical results on 1 and 2 threads: {same}  ({args.repeats_b} rounds)",
        ["numba threads", "points/s", "range", "us/point (wall)", "cpu us/point", "speed-up"],
        rows,
    )
    for k, (w, c) in r.items():  # how much of the machine each run got: CPU seconds per wall second
        print(
            f"  {k}: CPU / wall = {med(c) / med(w):.2f} cores in use (ideal {k[0]}); CPU per point "
            f"{med(c) / med(r['1 thread(s)'][1]):.2f}x the 1-thread run's"
        )
    if pair:
        print(
            f"  speed-up per round (1-thread time / 2-thread time of the same round): median {med(pair):.2f}x, "
            f"range {min(pair):.2f}-{max(pair):.2f}; rounds at or above 1.8x: {sum(x >= 1.8 for x in pair)} of "
            f"{len(pair)} (the other engineers' jobs take one of the 2 cores at times: see 'cores in use')"
        )
    return {
        "points_per_s": {k: args.batch / med(w) for k, (w, c) in r.items()},
        "speedup": med(w1) / med(r["2 thread(s)"][0]) if "2 thread(s)" in r else None,
        "speedup_pairs": (med(pair), min(pair), max(pair)) if pair else None,
    }


# ---------------------------------------------------------------------------------------------
# c. simulation


def sim_fn(N, cycles, spc, route, accuracy=None):
    from trident_cli.dynamics.simulate import simulate

    geom, x0, g = P.geometry(N), P.xi0(N), P.gait()

    def f():
        return simulate(geom, x0, g, cycles, 2, samples_per_cycle=spc, route=route, accuracy=accuracy)

    return f


def section_c(args, workloads, label) -> dict:
    out = {}
    for w in workloads:
        w.ref = P.run_reference(w.N, w.cycles, w.spc)
        y0 = P.xi0(w.N)
        rows_def = {}
        if w.N == 2:
            r0 = sim_fn(2, w.cycles, w.spc, "auto")()
            assert "closed form" in r0.message, r0.message
            rows_def["trident simulate() default (closed form)"] = (sim_fn(2, w.cycles, w.spc, "auto"), "-", r0)
        tol_g = BP.pick_tolerance(w, lambda a: sim_fn(w.N, w.cycles, 1, "general", a)().poincare, "general")
        if tol_g is not None:
            f = sim_fn(w.N, w.cycles, w.spc, "general", tol_g)
            r = f()
            rows_def["trident general integrator"] = (f, f"accuracy={tol_g:.3g}: {r.steps_per_cycle} steps", r)
        fd = sim_fn(w.N, w.cycles, w.spc, "general")
        r = fd()
        rows_def["trident general, default accuracy 1e-11"] = (fd, f"{r.steps_per_cycle} steps", r)
        tol_n = BP.pick_tolerance(w, lambda t: P.run_numbalsoda(y0, w.t_poinc, t, t, N=w.N), "numbalsoda")
        if tol_n is not None:

            def fn(tol=tol_n):
                return P.run_numbalsoda(y0, w.t_eval, tol, tol, N=w.N)

            rows_def["numbalsoda dop853, numba cfunc"] = (fn, f"rtol=atol={tol_n:.3g}", fn())
        acc, samples = {}, {}
        for k, (_, _, res) in rows_def.items():
            if isinstance(res, np.ndarray):
                pc = res[:: w.spc]
                samples[k] = res.shape[0] - 1
            else:
                pc = res.poincare
                samples[k] = res.xi.shape[0] - 1
            fin, mx = w.errors(pc)
            acc[k] = (fin, mx, w.meets(pc))
        r = rounds({k: v[0] for k, v in rows_def.items()}, args.repeats)
        nb = "numbalsoda dop853, numba cfunc"
        cl = "trident simulate() default (closed form)"
        rows = []
        for k, (wt, ct) in r.items():
            fin, mx, ok = acc[k]
            rows.append(
                [
                    k,
                    f"{med(wt) * 1e6:,.1f}",
                    rng_str(wt, fmt="{:,.0f}"),
                    f"{med(ct) * 1e6:,.1f}",
                    f"{med(wt) / med(r[nb][0]):.3g} / {med(ct) / med(r[nb][1]):.3g}" if nb in r else "-",
                    f"{med(r[nb][0]) / med(wt):.3g} / {med(r[nb][1]) / med(ct):.3g}" if nb in r else "-",
                    rows_def[k][1],
                    f"{samples[k] / w.cycles:g}",
                    f"{fin:.1e}",
                    f"{mx:.1e}",
                    "" if ok else "MISSED",
                ]
            )
        crit = "every Poincare sample within" if w.crit == "poinc" else "final state within"
        table(
            f"{label} -- {w.name}, {crit} {w.target:g}  (us per whole call; {args.repeats} rounds; "
            f"tolerances: loosest ladder rung meeting the target)",
            [
                "route",
                "us/call",
                "range",
                "cpu us",
                "x numbalsoda (wall/cpu)",
                "numbalsoda / row (wall/cpu)",
                "setting",
                "samples/cycle",
                "final err",
                "max Poinc. err",
                "",
            ],
            rows,
        )
        out[w.name] = {k: {"wall": med(wt), "cpu": med(ct), "range": (min(wt), max(wt))} for k, (wt, ct) in r.items()}
        if cl in r:  # where the closed form's time goes: its compiled run (integrate_s) against the whole call
            f = rows_def[cl][0]
            kern = med([f().integrate_s for _ in range(args.repeats)])
            print(
                f"  closed form: its compiled run with the result arrays' allocation (SimulationResult.integrate_s, "
                f"median of {args.repeats} further calls) {kern * 1e6:,.1f} us, the whole call above "
                f"{med(r[cl][0]) * 1e6:,.1f} us; {rows_def[cl][2].steps_per_cycle} integration steps per cycle"
            )
        if nb in r and cl in r:
            ratios = sorted(a / b for a, b in zip(r[nb][0], r[cl][0]))
            print(
                f"  numbalsoda / closed form per round: median {med(ratios):.3g}x, range "
                f"{ratios[0]:.3g}-{ratios[-1]:.3g}"
            )
            out[w.name]["nb_over_closed"] = (
                med(r[nb][0]) / med(r[cl][0]),
                med(r[nb][1]) / med(r[cl][1]),
                ratios[0],
                ratios[-1],
            )
        if nb in r and "trident general integrator" in r:
            g = "trident general integrator"
            out[w.name]["general_over_nb"] = (med(r[g][0]) / med(r[nb][0]), med(r[g][1]) / med(r[nb][1]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 rounds, a 2,000-point batch, 1,000 long cycles")
    ap.add_argument("--repeats", type=int, default=9, help="rounds of the simulation tables")
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--long-cycles", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-n3", action="store_true", help="skip section d (N = 3)")
    args = ap.parse_args()
    if args.quick:
        args.repeats, args.batch, args.long_cycles = 3, 2000, 1000
    args.repeats = max(3, args.repeats)
    args.repeats_a = max(7, 4 * args.repeats)  # cheap calls: more rounds
    args.repeats_b = max(5, 2 * args.repeats)  # the 2-core speed-up moves with the load: more rounds
    print("bench_maps:", BP.machine())
    print("versions:", ", ".join(f"{k} {v}" for k, v in P.versions().items()))
    import numba

    print(
        f"numba threads available: {numba.config.NUMBA_NUM_THREADS}; OPENBLAS_CORETYPE="
        f"{os.environ.get('OPENBLAS_CORETYPE', '(unset)')}"
    )
    t = time.perf_counter()
    from trident_cli.maps import joint_maps as maps
    from trident_cli.model.geometry import Geometry

    maps.gait_maps(Geometry(), XI0, P.gait())
    sim_fn(2, 1, 1, "general")()
    first = time.perf_counter() - t
    avail = P.available()
    if avail["numbalsoda"] is not None:
        print(f"numbalsoda NOT AVAILABLE ({avail['numbalsoda']}): its rows are left out")
    else:
        nbc = P.numbalsoda_compile_s()
        print(
            f"excluded: trident's first calls (numba import, cache load) {first:.2f} s; numbalsoda import "
            f"{P.IMPORT_S.get('numbalsoda', float('nan')):.1f} s, its cfuncs and the reference compile {nbc:.1f} s"
        )
    t0 = time.perf_counter()
    ra = section_a(args)
    rb = section_b(args)
    W = BP.Workload
    wc = [
        W("paper gait, 200 cycles, Poincare samples only", 2, 200, 1, "poinc", 1e-8),
        W("paper gait, 200 cycles, 32 samples/cycle (the default)", 2, 200, 32, "poinc", 1e-8),
        W(f"paper gait, {args.long_cycles} cycles, Poincare samples only", 2, args.long_cycles, 1, "final", 1e-6),
    ]
    rc = section_c(args, wc, "c. simulation")
    rd = (
        {}
        if args.no_n3
        else section_c(
            args,
            [W("N = 3, 200 cycles, Poincare samples only", 3, 200, 1, "poinc", 1e-8)],
            "d. general integrator, N = 3",
        )
    )
    print(f"\n(sections took {time.perf_counter() - t0:.0f} s; load now {os.getloadavg()[0]:.2f})")

    # verdicts (issue 9's goals)
    print("\nIssue 9 goals:")
    pa = ra[next(iter(ra))]
    v = pa["maps.gait_maps"]
    print(
        f"  exact analysis of one gait <= 50 us: gait_maps {v * 1e6:.1f} us "
        f"({'met' if v <= 50e-6 else 'MISSED'}); with as_dict() {pa['maps.gait_maps(...).as_dict()'] * 1e6:.1f} us; "
        f"Newton route {pa['Newton: first_order_equilibria + exact_periodic_orbit'] * 1e3:.1f} ms"
    )
    if rb["speedup"] is not None:
        s = rb["speedup"]
        print(f"  batch {args.batch:,} gaits, 2 cores vs 1 >= 1.8x: {s:.2f}x ({'met' if s >= 1.8 else 'MISSED'})")
    for name, goal in ((wc[0].name, 100.0), (wc[1].name, 10.0), (wc[2].name, None)):
        d = rc.get(name, {})
        if "nb_over_closed" in d:
            a, c, lo, hi = d["nb_over_closed"]
            g = "" if goal is None else f" goal >= {goal:g}x: {'met' if a >= goal else 'MISSED'}"
            print(f"  {name}: numbalsoda / closed form {a:.3g}x wall, {c:.3g}x CPU (per round {lo:.3g}-{hi:.3g}){g}")
        if "general_over_nb" in d:
            print(
                f"    general integrator / numbalsoda: {d['general_over_nb'][0]:.2f}x wall, "
                f"{d['general_over_nb'][1]:.2f}x CPU"
            )
    for name, d in rd.items():
        if "general_over_nb" in d:
            a, c = d["general_over_nb"]
            print(
                f"  {name}: general integrator / numbalsoda {a:.2f}x wall, {c:.2f}x CPU; goal <= 1.5x: "
                f"{'met' if a <= 1.5 else 'MISSED'} (wall)"
            )


if __name__ == "__main__":
    main()
