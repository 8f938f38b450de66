"""Translation (Case 2, u = root joint rates): Procedure 1 of the paper, its exact correction, and a
closed-loop goal mode.

Procedure 1 (Sec. IV-A).  Step 1: kappa from eq. (24), ``alpha = pi eps^2 [h12^w h23^w h31^w] kappa``
at theta0 = 0 (a world request is first rotated into the body frame).  Step 2: the first-order hinge
equilibria of eq. (25) and their stability.  Step 3: K1, K2 from eq. (18) (the canonical pair).
Step 4: u from eq. (11), (14).

Beyond the paper.  In Case 2 the body twist depends on phi_.1 alone, so the pose change over one
cycle, seen from the body frame at the cycle's start, depends only on phi_.1(0) and the gait: not
on the hinges, not on the pose.  The first-order kappa is off by O(eps^3); :func:`design` corrects
it by a quasi-Newton iteration on that exact one-cycle motion (Jacobian: the first-order matrix of
eq. (24)), so that the robot moves as asked.  The goal mode re-designs the gait at every Poincare
sample from the measured pose error, with the request bounded by ``max_step`` per cycle so that
the small-amplitude design stays valid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .. import lie
from ..gait import Gait, Kappa, area_rule, lead_in
from ..geometry import Geometry, rotation
from ..kinematics import CASE_ROOT
from ..simulate import SimulationResult, choose_steps, concatenate, loop_min_margin, simulate, simulate_input
from ..stability import (
    Equilibrium,
    PeriodicOrbit,
    exact_periodic_orbit,
    first_order_equilibria,
    hinge_warnings,
    nearest_stable,
    wrap,
)


#: The largest loop a design may use, eps |K| (rad of the root joints): beyond it small-amplitude design
#: has no meaning.
MAX_LOOP = np.pi


def goal_request(goal: np.ndarray, xi: np.ndarray, n: int, max_step: float, max_turn: float) -> np.ndarray:
    """The goal mode's request for the next cycle: the pose error, at most ``max_step`` (length) and
    ``max_turn`` (rad, only when the goal has a heading)."""
    goal = np.asarray(goal, dtype=float)
    e = goal[:2] - xi[n : n + 2]
    dist = float(np.linalg.norm(e))
    req = np.zeros(3)
    req[:2] = e * min(1.0, max_step / dist) if dist > 0 else 0.0
    if goal.size > 2:
        req[2] = np.clip(float(wrap(goal[2] - xi[n + 2])), -max_turn, max_turn)
    return req


def _body_request(alpha_world: np.ndarray, theta0: float) -> np.ndarray:
    a = np.zeros(3)
    a[: alpha_world.size] = alpha_world
    a[:2] = rotation(theta0).T @ a[:2]
    return a


def eq24_matrix(geom: Geometry, phi1: np.ndarray, epsilon: float) -> np.ndarray:
    """pi eps^2 [h12^w h23^w h31^w] at theta0 = 0 (eq. (24)): body-frame [dx, dy, dtheta0] per unit kappa
    (columns: k12, k23, k31).  Depends on phi_.1 only."""
    n = geom.n_shape
    xi = np.zeros(geom.n_state)
    xi[:3] = phi1
    H = lie.bracket_values(geom, xi, CASE_ROOT, ["12", "23", "31"])[n:]
    return np.pi * epsilon**2 * H


def first_order_kappa(geom: Geometry, xi: np.ndarray, request_world: np.ndarray, epsilon: float) -> Kappa:
    """Step 1 of Procedure 1: kappa solving eq. (24) for a world-frame request [dx, dy(, dtheta0)]."""
    n = geom.n_shape
    a = _body_request(np.asarray(request_world, dtype=float), float(xi[n + 2]))
    return Kappa.from_pairs(np.linalg.solve(eq24_matrix(geom, xi[:3], epsilon), a))


@dataclass
class CycleStart:
    """Where the cycles start: the state after the lead-in of a centred gait (or xi itself)."""

    xi: np.ndarray
    lead_in: SimulationResult | None


def start_of_cycles(geom: Geometry, xi: np.ndarray, gait: Gait, centered: bool, threshold: float,
                    t0: float = 0.0) -> CycleStart:
    """Run the lead-in of a centred gait (see :func:`trident_cli.gait.lead_in`), or nothing."""
    if not centered:
        return CycleStart(np.asarray(xi, dtype=float), None)
    g, duration = lead_in(gait)
    res = simulate_input(geom, xi, lambda t: g.input(t - t0), (t0, t0 + duration), CASE_ROOT, threshold=threshold,
                         rtol=1e-12, atol=1e-13)
    return CycleStart(res.xi_end, res)


def exact_displacement(geom: Geometry, xi: np.ndarray, gait: Gait, steps: int | None = None) -> np.ndarray:
    """World-frame [dx, dy, dtheta0] of one cycle of ``gait`` from ``xi`` (the exact flow)."""
    from ..simulate import _one_cycle

    xi = np.asarray(xi, dtype=float)
    n = geom.n_shape
    if steps is None:
        steps = choose_steps(geom, xi, gait, CASE_ROOT)
    return (_one_cycle(geom, xi, gait, CASE_ROOT, steps) - xi)[n:]


@dataclass
class TranslateDesign:
    """The outcome of Procedure 1 (with or without the exact correction) at one state."""

    request: np.ndarray  #: (3,) world [dx, dy, dtheta0] per cycle
    kappa_first_order: Kappa  #: Step 1, eq. (24)
    kappa: Kappa  #: after the exact correction (equal to the above when exact=False)
    gait: Gait  #: Step 3-4: the canonical K1, K2 of kappa
    centered: bool
    predicted: np.ndarray  #: (3,) first-order world displacement per cycle (area rule at the cycle start)
    exact: np.ndarray  #: (3,) exact world displacement of one cycle from the cycle start
    equilibria: list[Equilibrium]  #: Step 2, eq. (25), at the cycle start's phi_.1
    iterations: int
    converged: bool
    cycle_start: np.ndarray  #: (n,) the state at which the cycles start
    warnings: list[str] = field(default_factory=list)
    lead_in: SimulationResult | None = None  #: the centring lead-in that leads to ``cycle_start``, if any


def design(
    geom: Geometry,
    xi: np.ndarray,
    request_world: np.ndarray,
    epsilon: float,
    omega: float = 1.0,
    *,
    exact: bool = True,
    centered: bool = False,
    threshold: float = 1e-3,
    tol: float = 1e-11,
    max_iter: int = 30,
    with_equilibria: bool = True,
) -> TranslateDesign:
    """Procedure 1 for a world-frame request per cycle [dx, dy] or [dx, dy, dtheta0] at state ``xi``."""
    xi = np.asarray(xi, dtype=float)
    n = geom.n_shape
    req = np.zeros(3)
    r = np.asarray(request_world, dtype=float)
    req[: r.size] = r
    k0 = first_order_kappa(geom, xi, req, epsilon)
    kap = k0
    gait = Gait.from_kappa(kap, epsilon, omega)
    start = start_of_cycles(geom, xi, gait, centered, threshold)
    it, converged = 0, not exact
    warnings: list[str] = []
    steps = choose_steps(geom, start.xi, gait, CASE_ROOT)
    M = eq24_matrix(geom, start.xi[:3], epsilon)
    if exact:
        best = None  # (error, kappa): the iteration keeps its best iterate and never runs away
        for it in range(1, max_iter + 1):
            # an iterate whose root loop reaches a singular posture, or too large a loop, ends the correction
            loop = epsilon * np.sqrt(np.linalg.norm(kap.pairs))
            if not loop <= MAX_LOOP or loop_min_margin(geom, start.xi, gait, 181)[0] <= threshold:
                break
            d = exact_displacement(geom, start.xi, gait, steps)
            err = req - d
            e = float(np.max(np.abs(err))) if np.all(np.isfinite(err)) else np.inf
            if best is not None and not e < 2.0 * best[0]:
                break  # diverging
            if best is None or e < best[0]:
                best = (e, kap)
            if e < tol:
                converged = True
                break
            dk = np.linalg.solve(M, _body_request(err, float(start.xi[n + 2])))
            kap = Kappa.from_pairs(kap.pairs + dk)
            gait = Gait.from_kappa(kap, epsilon, omega)
            if centered:
                # the lead-in depends on K1, so the cycles' start (and eq. (24) there) moves with kappa
                start = start_of_cycles(geom, xi, gait, centered, threshold)
                M = eq24_matrix(geom, start.xi[:3], epsilon)
        if best is None:
            warnings.append("the first-order design already reaches a singular posture or needs too large a loop: "
                            "the request is too large for one cycle (ask less per cycle, or a larger epsilon)")
        elif not converged:
            warnings.append(f"the exact correction stopped at a displacement error of {best[0]:.2e} (a singular "
                            "posture, too large a loop or divergence ahead); the best iterate is used")
        if best is not None and best[1] is not kap:
            kap = best[1]
            gait = Gait.from_kappa(kap, epsilon, omega)
            start = start_of_cycles(geom, xi, gait, centered, threshold)
    predicted = area_rule(geom, start.xi, gait, CASE_ROOT)[n:]
    exact_d = exact_displacement(geom, start.xi, gait, steps)
    eqs = first_order_equilibria(geom, start.xi[:3], gait, CASE_ROOT) if with_equilibria else []
    return TranslateDesign(req, k0, kap, gait, centered, predicted, exact_d, eqs, it, converged, start.xi, warnings,
                           start.lead_in)


@dataclass
class GoalRun:
    """A closed-loop run towards a goal: the per-cycle schedule and the merged simulation."""

    result: SimulationResult
    schedule: list[Gait]
    designs: list[TranslateDesign]
    reached: bool
    errors: np.ndarray  #: (K+1,) position error at each Poincare sample
    heading_errors: np.ndarray  #: (K+1,) heading error (0 when no heading is asked)


def goal_errors(goal: np.ndarray, xi: np.ndarray, n: int) -> tuple[float, float]:
    e = goal[:2] - xi[n : n + 2]
    he = float(wrap(goal[2] - xi[n + 2])) if goal.size > 2 else 0.0
    return float(np.linalg.norm(e)), he


def run_goal(
    geom: Geometry,
    xi0: np.ndarray,
    goal: np.ndarray,
    epsilon: float,
    omega: float,
    max_cycles: int,
    *,
    tolerance: float = 1e-3,
    heading_tolerance: float = 1e-3,
    max_step: float = 0.05,
    max_turn: float = 0.05,
    threshold: float = 1e-3,
    samples_per_cycle: int = 32,
    progress: Callable[[int, int], None] | None = None,
) -> GoalRun:
    """Closed loop, cycle by cycle: at each Poincare sample request the pose error, bounded to
    ``max_step`` (length) and ``max_turn`` (rad) per cycle, design exactly, run one cycle; stop when
    within ``tolerance`` (and ``heading_tolerance`` when the goal has a heading)."""
    goal = np.asarray(goal, dtype=float)
    n = geom.n_shape
    xi = np.asarray(xi0, dtype=float).copy()
    parts: list[SimulationResult] = []
    schedule: list[Gait] = []
    designs: list[TranslateDesign] = []
    errs, herrs = [], []
    reached = False
    steps = 0
    status_stop = None
    try:
        for k in range(max_cycles + 1):
            dist, herr = goal_errors(goal, xi, n)
            errs.append(dist)
            herrs.append(herr)
            if dist <= tolerance and abs(herr) <= heading_tolerance:
                reached = True
                break
            if k == max_cycles:
                break
            req = goal_request(goal, xi, n, max_step, max_turn)
            d = design(geom, xi, req, epsilon, omega, threshold=threshold, with_equilibria=(k == 0))
            # every cycle's loop differs: its own step count (never fewer than the first cycle's, so that the
            # trajectory's sampling stays at least as fine)
            steps = max(steps or 0, choose_steps(geom, xi, d.gait, CASE_ROOT))
            part = simulate(geom, xi, d.gait, 1, CASE_ROOT, steps_per_cycle=steps,
                            samples_per_cycle=samples_per_cycle, threshold=threshold,
                            t0=parts[-1].t_end if parts else 0.0)
            parts.append(part)
            designs.append(d)
            if part.status != "ok":
                status_stop = part
                break
            schedule.append(d.gait)
            xi = part.xi_end
            if progress is not None:
                progress(k + 1, max_cycles)
    except KeyboardInterrupt:
        status_stop = "interrupted"
    if parts:
        merged = concatenate(parts)
    else:
        merged = simulate(geom, xi, Gait(np.zeros(3), np.zeros(3), epsilon, omega), 0, CASE_ROOT)
    if status_stop == "interrupted":
        merged.status, merged.message = "interrupted", f"interrupted after {merged.cycles} cycles"
    elif status_stop is None:
        merged.status = "ok"
        merged.message = (f"goal reached in {merged.cycles} cycles (error {errs[-1]:.2e})" if reached else
                          f"goal not reached within {max_cycles} cycles (error {errs[-1]:.2e})")
    return GoalRun(merged, schedule, designs, reached, np.array(errs), np.array(herrs))


@dataclass
class TranslateRun:
    """Everything ``trident translate`` computed for a scenario (pure data, no presentation)."""

    result: SimulationResult  #: the cycles (Poincare sample 0 is the start of the first cycle)
    lead_in: SimulationResult | None  #: the centring lead-in before the cycles, if any
    lead_in_gait: tuple[Gait, float] | None  #: its input (eq. (14) form) and duration
    schedule: list[Gait]  #: one gait per completed cycle
    gait_source: str
    design: TranslateDesign | None  #: the first cycle's Procedure-1 design (None for an explicit gait)
    equilibria: list[Equilibrium]  #: first-order hinge equilibria at the first cycle's start
    requested: np.ndarray | None  #: (3,) world displacement per cycle asked for (direction mode)
    predicted: np.ndarray  #: (3,) first-order world displacement of the first cycle
    goal: np.ndarray | None
    reached: bool | None
    goal_errors: np.ndarray | None
    status: str  #: "ok", "not_reached", "singular", "interrupted"
    message: str
    simulate_s: float  #: seconds spent integrating (lead-in and cycles; no start-up, design or analysis)
    warnings: list[str] = field(default_factory=list)
    orbit: PeriodicOrbit | None = None  #: exact hinge periodic orbit of an open-loop gait (None in goal mode)
    run_s: float = 0.0  #: wall time of the whole run: start-up, design, simulation and analysis
    predicted_per_cycle: np.ndarray | None = None  #: (K, 3) goal mode: each cycle's first-order prediction


def run_scenario(sc, cycles: int | None = None, progress: Callable[[int, int], None] | None = None,
                 samples_per_cycle: int = 32) -> TranslateRun:
    """Run a translate scenario: an explicit gait open loop, a direction by Procedure 1 (exact), or a goal
    in closed loop.  ``cycles`` overrides ``gait.cycles``."""
    import time

    geom = sc.geometry()
    xi0 = sc.xi0()
    n = geom.n_shape
    thr = sc.robot.singularity_threshold
    ncyc = sc.gait.cycles if cycles is None else int(cycles)
    eps, om = sc.gait.epsilon, sc.gait.omega
    centered = sc.gait.centered
    warnings: list[str] = []
    t_start = time.perf_counter()
    if sc.translate is not None and sc.translate.goal is not None:
        t = sc.translate
        goal = np.array(t.goal, dtype=float)
        if centered:
            warnings.append("gait.centered is ignored in goal mode (the gait changes every cycle)")
        run = run_goal(geom, xi0, goal, eps, om, ncyc, tolerance=t.tolerance, heading_tolerance=t.heading_tolerance,
                       max_step=t.max_step, max_turn=t.max_turn, threshold=thr, samples_per_cycle=samples_per_cycle,
                       progress=progress)
        res = run.result
        d0 = run.designs[0] if run.designs else None
        if res.status == "ok":
            status = "ok" if run.reached else "not_reached"
        else:
            status = res.status
        first = run.schedule[0] if run.schedule else (d0.gait if d0 else Gait(np.zeros(3), np.zeros(3), eps, om))
        predicted = area_rule(geom, xi0, first, CASE_ROOT)[n:]
        for d in run.designs:
            warnings.extend(w for w in d.warnings if w not in warnings)
        if d0 is not None:
            warnings.extend(hinge_warnings(d0.equilibria, xi0[3:n]))
        per_cycle = np.array([d.predicted for d in run.designs[: res.cycles]]).reshape(-1, 3)
        return TranslateRun(res, None, None, run.schedule, "goal mode: procedure 1 (exact) every cycle", d0,
                            d0.equilibria if d0 else [], None, predicted, goal, run.reached, run.errors, status,
                            res.message, res.integrate_s, warnings, None, time.perf_counter() - t_start, per_cycle)
    design_ = None
    requested = None
    g = sc.explicit_gait()
    if g is None:
        requested = np.zeros(3)
        requested[: len(sc.translate.direction)] = sc.translate.direction
        design_ = design(geom, xi0, requested, eps, om, centered=centered, threshold=thr)
        g = design_.gait
        warnings.extend(design_.warnings)
        source = "procedure 1 (exact correction)"
    else:
        source = "explicit" if sc.gait.K1 is not None else "kappa"
    lead_gait = lead_in(g) if centered else None
    # the design already ran the lead-in of its final gait: reuse it
    start = (CycleStart(design_.cycle_start, design_.lead_in) if design_ is not None
             else start_of_cycles(geom, xi0, g, centered, thr))
    lead = start.lead_in
    if lead is not None and lead.status != "ok":
        return TranslateRun(lead, lead, lead_gait, [], source, design_, [], requested,
                            np.zeros(3), None, None, None, lead.status, "during the lead-in: " + lead.message,
                            lead.integrate_s, warnings, None, time.perf_counter() - t_start)
    res = simulate(geom, start.xi, g, ncyc, CASE_ROOT, threshold=thr, samples_per_cycle=samples_per_cycle,
                   progress=progress, t0=lead.t_end if lead is not None else 0.0)
    sim_s = res.integrate_s + (lead.integrate_s if lead is not None else 0.0)
    eqs = design_.equilibria if design_ is not None else first_order_equilibria(geom, start.xi[:3], g, CASE_ROOT)
    predicted = area_rule(geom, start.xi, g, CASE_ROOT)[n:]
    warnings.extend(hinge_warnings(eqs, start.xi[3:n]))
    orbit = None
    near = nearest_stable(eqs, start.xi[3:n]) if geom.N >= 2 else None
    if near is not None:
        orbit = exact_periodic_orbit(geom, start.xi[:3], g, near.hinge)
        if not orbit.converged:
            warnings.append("the exact hinge periodic orbit was not found: " + orbit.message)
            orbit = None
    return TranslateRun(res, lead, lead_gait, [g] * res.cycles, source, design_, eqs, requested, predicted, None,
                        None, None, res.status, res.message, sim_s, warnings, orbit, time.perf_counter() - t_start)
