"""``trident translate`` on a scenario: an explicit gait open loop, a direction by Procedure 1 (exact), or a goal
in closed loop, gathered into a :class:`~trident_cli.app.results.TranslateRun`."""

from __future__ import annotations

import numpy as np

from trident_cli.analysis.stability import (
    Equilibrium,
    PeriodicOrbit,
    exact_orbit,
    first_order_equilibria,
    hinge_warnings,
)
from trident_cli.app.live import LiveFeed, live_chunks, live_preview, live_progress
from trident_cli.app.load import check_cycles
from trident_cli.app.results import Cancel, Progress, TranslateRun, clock, finish_warnings
from trident_cli.core import errors
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait, area_rule, lead_in
from trident_cli.model.kinematics import CASE_ROOT


def run_translate(
    sc,
    cycles: int | None = None,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    samples_per_cycle: int = 32,
    live=None,
) -> TranslateRun:
    """Run a translate scenario: an explicit gait open loop, a direction by Procedure 1 (exact), or a goal
    in closed loop.  ``cycles`` overrides ``gait.cycles``.  ``live``: a :class:`trident_cli.viz.live.LiveRecording`
    to stream the run to while it goes (the caller finishes it with
    :meth:`trident_cli.app.results.RunResult.recording_data`)."""
    check_cycles(cycles)
    ncyc = sc.gait.cycles if cycles is None else int(cycles)
    t_start = clock()
    if live is not None:
        live.start(live_preview(sc, ncyc))
    if sc.translate is not None and sc.translate.goal is not None:
        # the goal mode designs and runs one cycle at a time inside control.translate.run_goal: its motion streams
        # cycle by cycle (each cycle's simulation hands its rows over), its progress as text
        if live is not None:
            progress = live_progress(progress, live, "goal mode: cycles designed and run")
        run = _translate_goal(sc, ncyc, progress, cancel, samples_per_cycle, live)
    else:
        run = _translate_open_loop(sc, ncyc, progress, cancel, samples_per_cycle, live)
    run.run_s = clock() - t_start
    finish_warnings(run)
    return run


def _translate_goal(sc, ncyc: int, progress, cancel, samples_per_cycle: int, live=None) -> TranslateRun:
    from trident_cli.control.translate import run_goal

    geom, xi0, t = sc.geometry(), sc.xi0(), sc.translate
    n = geom.n_shape
    eps, om = sc.gait.epsilon, sc.gait.omega
    goal = np.array(t.goal, dtype=float)
    warnings = ["gait.centered is ignored in goal mode (the gait changes every cycle)"] if sc.gait.centered else []
    g = run_goal(
        geom,
        xi0,
        goal,
        eps,
        om,
        ncyc,
        tolerance=t.tolerance,
        heading_tolerance=t.heading_tolerance,
        max_step=t.max_step,
        max_turn=t.max_turn,
        threshold=sc.robot.singularity_threshold,
        samples_per_cycle=samples_per_cycle,
        progress=progress,
        cancel=cancel,
        on_chunk=None if live is None else LiveFeed(live),
    )
    if live is not None:
        live.send()
    res = g.result
    d0 = g.designs[0] if g.designs else None
    status = (errors.OK if g.reached else errors.NOT_REACHED) if res.status == errors.OK else res.status
    first = g.designs[0].gait if g.designs else Gait(np.zeros(3), np.zeros(3), eps, om)
    for d in g.designs:
        warnings.extend(w for w in d.warnings if w not in warnings)
    if d0 is not None:
        warnings.extend(hinge_warnings(d0.equilibria, xi0[3:n]))
    per_cycle = np.array([d.predicted for d in g.designs[: res.cycles]]).reshape(-1, 3)
    return TranslateRun(
        sc=sc,
        result=res,
        schedule=g.schedule,
        status=status,
        message=res.message,
        simulate_s=res.integrate_s,
        warnings=warnings,
        gait_source="goal mode: procedure 1 (exact) every cycle",
        design=d0,
        equilibria=d0.equilibria if d0 else [],
        predicted=area_rule(geom, xi0, first, CASE_ROOT)[n:],
        goal=goal,
        reached=g.reached,
        goal_errors=g.errors,
        predicted_per_cycle=per_cycle,
    )


def _translate_open_loop(sc, ncyc: int, progress, cancel, samples_per_cycle: int, live=None) -> TranslateRun:
    """One gait run open loop: the scenario's, or Procedure 1's for its direction; the cycles start after the
    centring lead-in, if any."""
    from trident_cli.control.translate import CycleStart, start_of_cycles

    geom, xi0 = sc.geometry(), sc.xi0()
    n, thr, centered = geom.n_shape, sc.robot.singularity_threshold, sc.gait.centered
    warnings: list[str] = []
    g, source, design_, requested = _open_loop_gait(sc, warnings)
    lead_gait = lead_in(g) if centered else None
    # the design already ran the lead-in of its final gait: reuse it
    start = (
        CycleStart(xi=design_.cycle_start, lead_in=design_.lead_in)
        if design_ is not None
        else start_of_cycles(geom, xi0, g, centered, thr)
    )
    lead = start.lead_in
    common = {"lead_in": lead, "lead_in_gait": lead_gait, "gait_source": source, "design": design_}
    if lead is not None and lead.status != errors.OK:
        return TranslateRun(
            sc=sc,
            result=lead,
            schedule=[],
            status=lead.status,
            message="during the lead-in: " + lead.message,
            simulate_s=lead.integrate_s,
            warnings=warnings,
            requested=requested,
            **common,
        )
    res = simulate(
        geom,
        start.xi,
        g,
        ncyc,
        CASE_ROOT,
        threshold=thr,
        samples_per_cycle=samples_per_cycle,
        progress=progress,
        t0=lead.t_end if lead is not None else 0.0,
        cancel=cancel,
        **live_chunks(live, prefix=lead),
    )
    if live is not None:
        live.send()  # the closed-form route hands the whole run over at once
    # first order at the loop's centre: the cycle start, or for a centred gait the initial posture
    centre = xi0 if centered else start.xi
    eqs = design_.equilibria if design_ is not None else first_order_equilibria(geom, centre[:3], g, CASE_ROOT)
    warnings.extend(hinge_warnings(eqs, start.xi[3:n]))
    orbit = _exact_orbit(geom, start.xi, g, eqs, warnings)
    return TranslateRun(
        sc=sc,
        result=res,
        schedule=[g] * res.cycles,
        status=res.status,
        message=res.message,
        simulate_s=res.integrate_s + (lead.integrate_s if lead is not None else 0.0),
        warnings=warnings,
        equilibria=eqs,
        requested=requested,
        predicted=area_rule(geom, centre, g, CASE_ROOT)[n:],
        orbit=orbit,
        **common,
    )


def _open_loop_gait(sc, warnings: list[str]):
    """The gait an open-loop run runs, where it comes from, and (direction mode) Procedure 1's design and the
    request: (gait, source, design or None, requested (3,) or None)."""
    g = sc.explicit_gait()
    if g is not None:
        return g, ("explicit" if sc.gait.K1 is not None else "kappa"), None, None
    from trident_cli.control.translate import design

    requested = np.zeros(3)
    requested[: len(sc.translate.direction)] = sc.translate.direction
    d = design(
        sc.geometry(),
        sc.xi0(),
        requested,
        sc.gait.epsilon,
        sc.gait.omega,
        centered=sc.gait.centered,
        threshold=sc.robot.singularity_threshold,
    )
    warnings.extend(d.warnings)
    return d.gait, "procedure 1 (exact correction)", d, requested


def _exact_orbit(geom, xi: np.ndarray, g: Gait, eqs: list[Equilibrium], warnings: list[str]) -> PeriodicOrbit | None:
    """The exact hinge periodic orbit of an open-loop gait (:func:`~trident_cli.analysis.stability.exact_orbit`: the
    maps' attracting orbit for two links per branch, Newton shooting for three); an orbit that first order
    predicts (a stable equilibrium) and the exact route does not find is said in ``warnings``."""
    found = exact_orbit(geom, xi, g, eqs)
    if found.failed:
        warnings.append("the exact hinge periodic orbit was not found: " + found.reason)
    return found.orbit
