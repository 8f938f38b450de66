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

from trident_cli.analysis.stability import Equilibrium, first_order_equilibria
from trident_cli.core import errors
from trident_cli.dynamics.general import accuracy_warning, choose_steps, one_cycle, simulate_input, step_choice
from trident_cli.dynamics.result import SimulationResult, concatenate
from trident_cli.dynamics.simulate import simulate
from trident_cli.model import lie
from trident_cli.model.gait import MAX_LOOP, Gait, Kappa, area_rule, lead_in
from trident_cli.model.geometry import Geometry, rotation, wrap
from trident_cli.model.kinematics import CASE_ROOT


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


def start_of_cycles(
    geom: Geometry, xi: np.ndarray, gait: Gait, centered: bool, threshold: float, t0: float = 0.0
) -> CycleStart:
    """Run the lead-in of a centred gait (see :func:`trident_cli.model.gait.lead_in`), or nothing.

    The lead-in is the gait (K1' = -K1/2, K2' = 0) for half a cycle, a Case-2 problem with known coefficients:
    two links per branch, it comes from the same fundamental solutions as the cycles
    (:func:`trident_cli.dynamics.closed_form.simulate_span`, nothing to compile); otherwise, or where those are not
    resolved, from adaptive DOP853 (:func:`trident_cli.dynamics.simulate.simulate_input`)."""
    if not centered:
        return CycleStart(xi=np.asarray(xi, dtype=float), lead_in=None)
    g, duration = lead_in(gait)
    if geom.N == 2:
        from trident_cli.dynamics import closed_form
        from trident_cli.maps import joint_maps as maps

        try:
            res = closed_form.simulate_span(geom, xi, g, duration, threshold=threshold, t0=t0)
            return CycleStart(xi=res.xi_end, lead_in=res)
        except maps.MapsUnavailable:
            pass
    res = simulate_input(
        geom, xi, lambda t: g.input(t - t0), (t0, t0 + duration), CASE_ROOT, threshold=threshold, rtol=1e-12, atol=1e-13
    )
    return CycleStart(xi=res.xi_end, lead_in=res)


def exact_displacement(geom: Geometry, xi: np.ndarray, gait: Gait, steps: int | None = None) -> np.ndarray:
    """World-frame [dx, dy, dtheta0] of one cycle of ``gait`` from ``xi`` (the exact flow).

    Two links per branch: from the closed-form SE(2) step of :mod:`trident_cli.maps.joint_maps` (one integration of the
    body twist, which depends on phi_.1 alone); otherwise, or when ``steps`` is given, or where the maps are
    not resolved (a loop at a singular posture), one cycle of the general integrator."""
    xi = np.asarray(xi, dtype=float)
    from trident_cli.maps import joint_maps as maps

    if geom.N == 2 and steps is None:
        a = maps.gait_maps(geom, xi, gait, CASE_ROOT, threshold=0.0)
        if a.status == "ok" and np.all(np.isfinite(a.displacement_per_cycle)):
            return np.array(a.displacement_per_cycle, dtype=float)
    return (one_cycle(geom, xi, gait, CASE_ROOT, steps) - xi)[geom.n_shape :]


def _checked_displacement(
    geom: Geometry, xi: np.ndarray, gait: Gait, threshold: float, steps: int | None
) -> np.ndarray | None:
    """The exact world displacement of one cycle, or None when the cycle's root loop reaches a singular posture
    (margin at or below ``threshold``).  Two links per branch: one compiled call of the closed-form maps settles
    both (the margin over the loop and the SE(2) step); otherwise a scan of the loop and one integrated cycle."""
    from trident_cli.maps import joint_maps as maps

    if geom.N == 2 and steps is None:
        a = maps.gait_maps(geom, xi, gait, CASE_ROOT, threshold=threshold)
        if a.status == "singular" or not a.margin_min > threshold:
            return None
        if a.status == "ok" and np.all(np.isfinite(a.displacement_per_cycle)):
            return np.array(a.displacement_per_cycle, dtype=float)
    if maps.loop_min_margin(geom, xi, gait)[0] <= threshold:
        return None
    return exact_displacement(geom, xi, gait, steps)


@dataclass
class TranslateDesign:
    """The outcome of Procedure 1 (with or without the exact correction) at one state."""

    request: np.ndarray  #: (3,) world [dx, dy, dtheta0] per cycle
    kappa_first_order: Kappa  #: Step 1, eq. (24)
    kappa: Kappa  #: after the exact correction (equal to the above when exact=False)
    gait: Gait  #: Step 3-4: the canonical K1, K2 of kappa
    centered: bool
    predicted: np.ndarray  #: (3,) first-order world displacement per cycle (area rule at the loop's centre)
    exact: np.ndarray  #: (3,) exact world displacement of one cycle from the cycle start
    equilibria: list[Equilibrium]  #: Step 2, eq. (25), at the loop centre's phi_.1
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
    gait = Gait.from_kappa(k0, epsilon, omega)
    start = start_of_cycles(geom, xi, gait, centered, threshold)
    warnings: list[str] = []
    # two links per branch: the closed-form SE(2) step needs no step count
    steps = None if geom.N == 2 else choose_steps(geom, start.xi, gait, CASE_ROOT)
    fit = _Correction(kappa=k0, gait=gait, start=start, iterations=0, converged=not exact)
    if exact:
        fit = _correct_kappa(geom, xi, req, fit, epsilon, omega, centered, threshold, tol, max_iter, steps, warnings)
    kap, gait, start, it, converged = fit.kappa, fit.gait, fit.start, fit.iterations, fit.converged
    # first order at the loop's centre: the cycle start, or for a centred gait the initial posture (the lead-in
    # centres the loop there, and the heading oscillates about the initial one)
    centre = xi if centered else start.xi
    predicted = area_rule(geom, centre, gait, CASE_ROOT)[n:]
    exact_d = exact_displacement(geom, start.xi, gait, steps)
    eqs = first_order_equilibria(geom, centre[:3], gait, CASE_ROOT) if with_equilibria else []
    return TranslateDesign(
        request=req,
        kappa_first_order=k0,
        kappa=kap,
        gait=gait,
        centered=centered,
        predicted=predicted,
        exact=exact_d,
        equilibria=eqs,
        iterations=it,
        converged=converged,
        cycle_start=start.xi,
        warnings=warnings,
        lead_in=start.lead_in,
    )


@dataclass
class _Correction:
    """Where the exact correction of kappa stands: the gait, its cycles' start, iterations, converged."""

    kappa: Kappa
    gait: Gait
    start: CycleStart
    iterations: int
    converged: bool


def _correct_kappa(
    geom: Geometry,
    xi: np.ndarray,
    req: np.ndarray,
    fit: _Correction,
    epsilon: float,
    omega: float,
    centered: bool,
    threshold: float,
    tol: float,
    max_iter: int,
    steps: int | None,
    warnings: list[str],
) -> _Correction:
    """The exact correction of Procedure 1's kappa: quasi-Newton on the exact one-cycle displacement with the
    first-order matrix of eq. (24) as Jacobian, from ``fit`` (the first-order design).  It keeps its best iterate
    and never runs away: an iterate whose root loop reaches a singular posture, or too large a loop, or a
    diverging step, ends it (said in ``warnings``)."""
    n = geom.n_shape
    kap, gait, start, it, converged = fit.kappa, fit.gait, fit.start, 0, False
    M = eq24_matrix(geom, start.xi[:3], epsilon)
    best = None  # (error, kappa)
    while it < max_iter:
        it += 1
        loop = epsilon * np.sqrt(np.linalg.norm(kap.pairs))
        if not loop <= MAX_LOOP:
            break
        d = _checked_displacement(geom, start.xi, gait, threshold, steps)
        if d is None:
            break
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
        warnings.append(
            "the first-order design already reaches a singular posture or needs too large a loop: "
            "the request is too large for one cycle (ask less per cycle, or a larger epsilon)"
        )
    elif not converged:
        warnings.append(
            f"the exact correction stopped at a displacement error of {best[0]:.2e} (a singular "
            "posture, too large a loop or divergence ahead); the best iterate is used"
        )
    if best is not None and best[1] is not kap:
        kap = best[1]
        gait = Gait.from_kappa(kap, epsilon, omega)
        start = start_of_cycles(geom, xi, gait, centered, threshold)
    return _Correction(kappa=kap, gait=gait, start=start, iterations=it, converged=converged)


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
    cancel: Callable[[], bool] | None = None,
    on_chunk: Callable[..., None] | None = None,
) -> GoalRun:
    """Closed loop, cycle by cycle: at each Poincare sample request the pose error, bounded to
    ``max_step`` (length) and ``max_turn`` (rad) per cycle, design exactly, run one cycle; stop when
    within ``tolerance`` (and ``heading_tolerance`` when the goal has a heading).  ``cancel()`` is
    read before every cycle: True ends the run there (status "interrupted"), keeping the cycles run.

    ``on_chunk(first, t, xi, u, k0, poincare)``: as :func:`~trident_cli.dynamics.simulate.simulate`'s, with the rows
    and Poincare samples of the merged result (row 0 of a later cycle repeats the previous cycle's end and
    is left out, as :func:`~trident_cli.dynamics.result.concatenate` drops it); called as every cycle's simulation
    goes, then with the cycle's end (a row the chunks did not have, e.g. a singular stop)."""
    goal = np.asarray(goal, dtype=float)
    n = geom.n_shape
    xi = np.asarray(xi0, dtype=float).copy()
    trace = _GoalTrace()
    ending = "out of cycles"
    steps = 0
    for k in range(max_cycles + 1):
        dist, herr = goal_errors(goal, xi, n)
        trace.errs.append(dist)
        trace.herrs.append(herr)
        if dist <= tolerance and abs(herr) <= heading_tolerance:
            ending = "reached"
            break
        if k == max_cycles:
            break
        if cancel is not None and cancel():
            ending = "interrupted"
            break
        request = goal_request(goal, xi, n, max_step, max_turn)
        d = design(geom, xi, request, epsilon, omega, threshold=threshold, with_equilibria=(k == 0))
        feed = None if on_chunk is None else _GoalFeed(on_chunk, trace.rows, trace.cycles_done, bool(trace.parts))
        t0 = trace.parts[-1].t_end if trace.parts else 0.0
        part, steps = _goal_cycle(geom, xi, d.gait, steps, samples_per_cycle, threshold, t0, feed)
        if feed is not None:
            feed.end(part)
        trace.add(part, d)
        if part.status != errors.OK:
            ending = "stopped"
            break
        xi = part.xi_end
        if progress is not None:
            progress(k + 1, max_cycles)
    return trace.run(geom, xi, epsilon, omega, max_cycles, ending)


@dataclass
class _GoalTrace:
    """What the goal mode has run so far: each cycle's simulation and design, and the errors at every Poincare
    sample."""

    parts: list[SimulationResult] = field(default_factory=list)
    designs: list[TranslateDesign] = field(default_factory=list)
    errs: list[float] = field(default_factory=list)
    herrs: list[float] = field(default_factory=list)
    rows: int = 0  #: rows of the merged result so far (for on_chunk)
    cycles_done: int = 0  #: cycles of the merged result so far

    def add(self, part: SimulationResult, d: TranslateDesign) -> None:
        """One cycle run: its rows (a later cycle's row 0 repeats the previous end) join the merged result."""
        self.rows += len(part.t) - (1 if self.parts else 0)
        self.cycles_done += part.cycles
        self.parts.append(part)
        self.designs.append(d)

    def run(self, geom: Geometry, xi: np.ndarray, epsilon: float, omega: float, max_cycles: int, ending: str):
        """The :class:`GoalRun`: the cycles merged, with the status and message of how the loop ended
        ("reached", "interrupted", "stopped" by a cycle's own status, or "out of cycles")."""
        merged = (
            concatenate(self.parts)
            if self.parts
            else simulate(geom, xi, Gait(np.zeros(3), np.zeros(3), epsilon, omega), 0, CASE_ROOT)
        )
        errs = self.errs
        if ending == "interrupted":
            merged.status, merged.message = errors.INTERRUPTED, f"interrupted after {merged.cycles} cycles"
        elif ending != "stopped":
            merged.status = errors.OK
            merged.message = (
                f"goal reached in {merged.cycles} cycles (error {errs[-1]:.2e})"
                if ending == "reached"
                else f"goal not reached within {max_cycles} cycles (error {errs[-1]:.2e})"
            )
        return GoalRun(
            result=merged,
            schedule=[d.gait for d in self.designs[: merged.cycles]],
            designs=self.designs,
            reached=ending == "reached",
            errors=np.array(errs),
            heading_errors=np.array(self.herrs),
        )


class _GoalFeed:
    """One goal cycle's ``simulate(on_chunk=...)`` as rows of the merged run (see :func:`run_goal`)."""

    def __init__(self, on_chunk: Callable[..., None], rows: int, cycles: int, later: bool) -> None:
        self.on_chunk = on_chunk
        self.drop = 1 if later else 0  # a later cycle's row 0 and Poincare sample 0 repeat the previous end
        self.row0 = rows - self.drop  # merged row of the part's row 0
        self.k00 = cycles  # merged Poincare sample of the part's sample 0
        self.rows_seen = 0  # part rows handed over so far
        self.k_seen = 0  # part Poincare samples handed over so far

    def __call__(self, first: int, t, xi, u, k0: int, poincare) -> None:
        d = max(self.drop - first, 0)
        dk = max(self.drop - k0, 0)
        self.on_chunk(self.row0 + first + d, t[d:], xi[d:], u[d:], self.k00 + k0 + dk, poincare[dk:])
        self.rows_seen = first + len(t)
        self.k_seen = k0 + len(poincare)

    def end(self, part: SimulationResult) -> None:
        """The part's rows from the last one handed over (it may have changed) and any samples not yet given."""
        a = max(self.rows_seen - 1, self.drop)
        ka = max(self.k_seen, self.drop)
        if a < len(part.t) or ka < len(part.poincare):
            self.on_chunk(self.row0 + a, part.t[a:], part.xi[a:], part.u[a:], self.k00 + ka, part.poincare[ka:])


def _goal_cycle(
    geom: Geometry,
    xi: np.ndarray,
    gait: Gait,
    steps: int,
    samples_per_cycle: int,
    threshold: float,
    t0: float,
    on_chunk: Callable[..., None] | None = None,
) -> tuple[SimulationResult, int]:
    """One cycle of the goal mode: one closed-form integration of its gait (two links per branch), or with the
    general integrator a step count of its own, never fewer than before (so that the trajectory's sampling
    stays at least as fine)."""
    if geom.N == 2:
        from trident_cli.maps.joint_maps import MapsUnavailable

        try:
            return simulate(
                geom,
                xi,
                gait,
                1,
                CASE_ROOT,
                samples_per_cycle=samples_per_cycle,
                threshold=threshold,
                t0=t0,
                on_chunk=on_chunk,
                route="closed",
            ), steps
        except MapsUnavailable:
            pass  # a loop so near a singular posture that the maps are not resolved: integrate it
    choice = step_choice(geom, xi, gait, CASE_ROOT)
    steps = max(steps, choice.steps)
    part = simulate(
        geom,
        xi,
        gait,
        1,
        CASE_ROOT,
        steps_per_cycle=steps,
        samples_per_cycle=samples_per_cycle,
        threshold=threshold,
        t0=t0,
        on_chunk=on_chunk,
    )
    if not choice.met:
        part.warnings.append(accuracy_warning(choice))
    part.cycle_error = choice.error
    return part, steps
