"""The reports of analyze, translate and reshape as rich tables on stdout (rich is imported when one is printed)."""

from __future__ import annotations

from trident_cli.app.text import fmt_vec, num


def kv_table(title: str):
    """A two-column (quantity, value) rich table, the shape of every report here."""
    from rich.table import Table

    t = Table(title=title, header_style="bold")
    t.add_column("quantity")
    t.add_column("value")
    return t


def print_analysis(rep) -> None:
    """`trident analyze`: controllability, the gait, the first-order equilibria, the exact orbit and the maps."""
    from rich.console import Console
    from rich.table import Table

    con = Console()
    d = rep.as_json()
    case = "Case 2 (u = root joint rates, eq. (8))" if rep.case == 2 else "Case 1 (u = base velocity, eq. (4))"
    con.print(f"[bold]trident analyze[/bold]  {rep.name}  —  {case}")
    t = kv_table("Controllability and posture")
    t.add_row("LARC rank, g fields of eq. (10)", f"{rep.larc.rank} / {rep.xi0.size}")
    t.add_row("  singular values (unit fields)", " ".join(f"{s:.3g}" for s in rep.larc.singular_values))
    if rep.larc_case2 is not None:
        t.add_row("LARC rank, h fields", f"{rep.larc_case2.rank} / {rep.xi0.size}")
        t.add_row("  singular values (unit fields)", " ".join(f"{s:.3g}" for s in rep.larc_case2.singular_values))
    t.add_row("singularity margin (Case 2)", f"{rep.singularity_margin:.4g}  ({rep.singularity_note})")
    con.print(t)
    g = kv_table("Gait (eq. (11), (14), (18))")
    k = rep.gait.kappa
    g.add_row("source", rep.gait_source)
    g.add_row("kappa (k12, k23, k31)", fmt_vec([k.k12, k.k23, k.k31]))
    g.add_row("K1", fmt_vec(rep.gait.K1))
    g.add_row("K2", fmt_vec(rep.gait.K2))
    g.add_row("epsilon, omega", f"{rep.gait.epsilon:g}, {rep.gait.omega:g}")
    g.add_row("predicted Δw per cycle (area rule)", fmt_vec(rep.predicted_displacement, 5))
    if rep.exact_displacement is not None:
        g.add_row("exact Δw per cycle (on the orbit)", fmt_vec(rep.exact_displacement, 5))
    con.print(g)
    e = Table(title="First-order hinge equilibria (eq. (19)-(22))", header_style="bold")
    for col in ("phi_.2*", "spectral radius", "verdict", "residual", "root multiplicity"):
        e.add_column(col)
    for eq in rep.equilibria:
        color = {"stable": "green", "unstable": "red", "marginal": "yellow"}[eq.verdict]
        e.add_row(
            fmt_vec(eq.hinge),
            num(eq.spectral_radius, 6),
            f"[{color}]{eq.verdict}[/{color}]",
            f"{eq.residual:.1e}",
            ",".join(map(str, eq.multiplicity)),
        )
    con.print(e)
    if rep.exact_cycle is not None:
        o = rep.exact_cycle
        x = kv_table("Exact periodic orbit of the hinges (Poincaré map, Newton)")
        x.add_row("fixed point phi_.2", fmt_vec(o.hinge, 6))
        x.add_row("Floquet multipliers", ", ".join(f"{num(z.real, 6)}{z.imag:+.2e}j" for z in o.multipliers))
        x.add_row("|multipliers|", fmt_vec([abs(z) for z in o.multipliers], 6))
        x.add_row("Newton", o.message)
        con.print(x)
    else:
        con.print(f"Exact periodic orbit: none ({rep.exact_reason})")
    _print_maps(con, rep)
    for w in d["warnings"]:
        con.print(f"[yellow]warning:[/yellow] {w}")


def _print_maps(con, rep) -> None:
    """The closed-form one-cycle maps of the roots and hinges, and every exact periodic orbit they give."""
    from rich.table import Table

    m = rep.exact_maps
    if m is None or m.status != "ok":
        con.print(f"Closed-form maps: none ({rep.exact_maps_reason})")
        return
    for title, ms in (("roots", m.root_maps), ("hinges", m.branch_maps)):
        if not ms:
            continue
        t = Table(
            title=f"Exact one-cycle maps of the {title} (Möbius maps of tan(φ/2), closed form)", header_style="bold"
        )
        for col in ("branch", "class", "fixed points", "multipliers", "rotation number"):
            t.add_column(col)
        for i, b in enumerate(ms):
            t.add_row(
                str(i + 1),
                b.cls,
                fmt_vec(b.fixed_points, 6),
                fmt_vec(b.multipliers, 6),
                f"{b.rotation_number + 0.0:.6g}",
            )
        con.print(t)
        if title == "hinges":
            for i, b in enumerate(ms):
                con.print(f"  branch {i + 1}: {b.basin()}")
    if m.exact_cycles:
        t = Table(title="Every exact periodic orbit of the hinges", header_style="bold")
        for col in ("phi_.2", "multipliers", "stable"):
            t.add_column(col)
        for c in m.exact_cycles:
            t.add_row(fmt_vec(c.hinge, 6), fmt_vec(c.multipliers, 6), "yes" if c.stable else "no")
        con.print(t)
    if rep.exact_maps_reason:
        con.print(rep.exact_maps_reason)


def print_translate(sc, run, payload: dict) -> None:
    """`trident translate`: the gait, the predicted and measured displacement, the goal, the outputs, the status."""
    from rich.console import Console

    con = Console()
    res = run.result
    t = kv_table(f"trident translate  {sc.name}")
    t.add_row("gait", run.gait_source)
    if payload["kappa"] is not None:
        k = payload["kappa"]
        t.add_row("kappa (k12, k23, k31)", fmt_vec([k["k12"], k["k23"], k["k31"]]))
    if payload["K1"] is not None:
        t.add_row("K1, K2", f"{fmt_vec(payload['K1'])}  {fmt_vec(payload['K2'])}")
    if run.requested is not None:
        t.add_row("requested Δw per cycle", fmt_vec(run.requested, 5))
    t.add_row("predicted Δw per cycle (first order)", fmt_vec(run.predicted, 5))
    if payload["measured_displacement_per_cycle"] is not None:
        t.add_row("measured Δw, first cycle", fmt_vec(payload["measured_displacement_per_cycle"], 5))
    eq = payload["equilibrium"]
    if eq is not None:
        t.add_row("stable hinge equilibrium (first order)", f"{fmt_vec(eq['hinge'])}, ρ = {num(eq['spectral_radius'])}")
    t.add_row("cycles completed", str(res.cycles))
    t.add_row("final pose [x, y, θ0]", fmt_vec(res.xi_end[-3:], 5))
    if run.goal is not None:
        fe = payload["goal"]["final_error"]
        t.add_row(
            "goal",
            f"{fmt_vec(run.goal)}; reached: {run.reached}; error " + (f"{fe:.2e}" if fe is not None else "(none)"),
        )
    t.add_row("time: integration, whole run", f"{run.simulate_s:.3f} s, {run.run_s:.3f} s")
    t.add_row("recording", payload["recording"] or "(none)")
    t.add_row("status", f"{run.status}: {run.message}")
    con.print(t)
    for w in run.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")


def print_reshape(sc, run, payload: dict) -> None:
    """`trident reshape`: the method, the initial, final and target shapes, the pose drift, the outputs, the status."""
    from rich.console import Console

    con = Console()
    res = run.result
    t = kv_table(f"trident reshape  {sc.name}")
    t.add_row("method", run.method)
    t.add_row("phases (first cycle)", ", ".join(f"{k}: {v}" for k, v in run.phases.items()))
    t.add_row("cycles completed", str(res.cycles))
    t.add_row("initial shape", fmt_vec(res.poincare[0, : sc.geometry().n_shape]))
    t.add_row("final shape", fmt_vec(res.xi_end[: sc.geometry().n_shape]))
    if run.method != "open loop":
        t.add_row("target shape", fmt_vec(run.target))
        t.add_row("final shape error (max, rad)", f"{run.final_shape_error:.3e}")
    t.add_row("pose drift", f"{run.pose_drift:.1e}")
    t.add_row("time: design, integration", f"{run.design_s:.2f} s, {run.simulate_s:.3f} s")
    t.add_row("recording", payload["recording"] or "(none)")
    t.add_row("status", f"{run.status}: {run.message}")
    con.print(t)
    for w in run.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")
