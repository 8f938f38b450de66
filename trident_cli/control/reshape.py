"""Reshaping (Case 1, u = base velocity): Procedure 2 of the paper, made exact, and a multi-cycle
shooting method beyond it.

In Case 1 the input integrates to zero over every cycle, so the pose returns exactly while the
shape changes.  Two facts shape the design: the root joints evolve from phi_.1 and the gait alone
(each root's rate depends on the body twist and its own angle), and the hinge i from phi_i1,
phi_i2 and the gait.

Procedure 2 (Sec. V), as implemented here (``method = "paper"``):

* Steps 1-2 to first order, as the paper plans them: kappa[l] of eq. (34) along a straight hinge
  path from phi_.2^# to phi_.2^ref, D_k of eq. (33), and phi_.1^M = phi_.1^ref - D_k (a fixed point:
  the hinge matrix of (34) depends on the roots too).
* Phase A, the M1 approach (Step 3): ``k_A`` cycles (default a sixth of them, see
  :func:`approach_cycles`) move phi_.1 from phi_.1[0] to phi_.1^M in equal steps, with kappa from eq. (28) solved every cycle on the exact per-cycle map, while the hinges
  settle towards phi_.2^# (eq. (30), (31)).
* Phase B, the M2 transfer (Step 4): ``k_B`` cycles in which kappa[l] moves the hinges by the
  remaining distance to phi_.2^ref over the remaining cycles (eq. (34) in closed loop: equal steps
  when on track), solved on the exact per-cycle map.
* D_k is predicted exactly: by running the phase-B law itself on the exact per-cycle map from the
  switch state, so the transfer lands where it was predicted to land.  The switch state is steered
  onto M = M1 n M2 by choosing phase A's end point phi_.1^M and a waypoint half-way through it:
  a minimal-norm Gauss-Newton solve for the six that make the predicted end land on phi_.1^ref.

Why Procedure 2 cannot be exact: to first order each hinge is slaved to its own root.  In Case 1 the
hinge rows of [g12 g23 g31] are the root rows scaled per branch, G2 = diag(c(phi)) G1 (tested), so
dphi_i2 = c_i(phi_i1, phi_i2) dphi_i1 whatever the gait: every branch moves along a fixed curve of its
(root, hinge) plane.  The transfer then retraces, to first order, the curve that the approach came
along, and where it ends does not depend on phi_.1^M: only the O(eps^3) drift, largest where the hinges
creep near -pi (c -> 0 there: the double root), moves a branch onto another curve.  That is why the
paper's D_k (first order) misses, and why the transfer needs many cycles near phi_.2^#: with an even
split of 120 cycles the exact plan ends 0.22 rad off, with a short approach (20 + 100) 0.0017 rad
(see the README for the numbers).

The exact method (``method = "exact"``) runs blocks of ``block`` cycles; in each it solves, by
Gauss-Newton with minimal-norm steps, for all 6 * block gait parameters (K1, K2 of every cycle) that
bring the shape to an intermediate target (at most ``max_block_step`` rad away per joint, the
target itself at the end), with derivatives exact to rounding (complex-step through the integrator)
and |K| bounded by ``max_gain``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import lie
from ..errors import DesignError, check_cancel
from ..gait import MAX_LOOP, Gait, Kappa
from ..geometry import Geometry, wrap
from ..kinematics import CASE_BASE, rotation3
from ..simulate import choose_steps, flow_derivatives, one_cycle


def world_gait(body: Gait, theta0: float) -> Gait:
    """The world-frame input (Case 1 runs u = wdot in the world) of a body-frame gait at heading theta0."""
    R = rotation3(theta0)
    return Gait(R @ body.K1, R @ body.K2, body.epsilon, body.omega)


def first_order_matrices(geom: Geometry, xi: np.ndarray, epsilon: float) -> tuple[np.ndarray, np.ndarray]:
    """pi eps^2 [g12 g23 g31] restricted to the roots (eq. (28)) and to the hinges (eq. (29)), at theta0 = 0.

    Columns: k12, k23, k31.  The roots' matrix is constant (CONVENTIONS.md); the hinges' depends on phi.
    """
    n = geom.n_shape
    x = np.array(xi, dtype=float)
    x[n:] = 0.0
    G = np.pi * epsilon**2 * lie.bracket_values(geom, x, CASE_BASE, ["12", "23", "31"])
    return G[:3], G[3:n]


@dataclass
class CycleDesign:
    gait: Gait  #: world-frame gait actually run
    kappa: Kappa  #: body-frame kappa
    xi_next: np.ndarray  #: exact state after the cycle
    iterations: int
    residual: float
    jacobian: np.ndarray  #: d(rows' change)/d kappa, exact at some iterate (reused by the next cycle)


class _Solver:
    """Per-cycle exact solve of kappa for a wanted change of the roots or of the hinges.

    Newton's method on kappa (body frame) with the exact Jacobian: d(shape after one cycle)/d[K1; K2]
    by complex-step differentiation through the integrator, times dK/dkappa of the canonical map
    (forward-mode AD); backtracking keeps every step an improvement.  The first guess is the
    first-order solution of eq. (28) or (29).
    """

    def __init__(self, geom: Geometry, epsilon: float, omega: float, steps: int) -> None:
        self.geom, self.eps, self.om, self.steps = geom, epsilon, omega, steps
        self._G1: np.ndarray | None = None

    def first_order(self, xi: np.ndarray, rows: str) -> np.ndarray:
        if rows == "roots":  # constant (eq. (28)): computed once
            if self._G1 is None:
                self._G1 = first_order_matrices(self.geom, xi, self.eps)[0]
            return self._G1
        return first_order_matrices(self.geom, xi, self.eps)[1]

    def _evaluate(self, xi: np.ndarray, kap: np.ndarray, sl: slice, jac: bool):
        from ..gait import canonical_K_jacobian

        n = self.geom.n_shape
        th = float(xi[n + 2])
        kappa = Kappa.from_pairs(kap)
        loop = self.eps * np.sqrt(np.linalg.norm(kap))  # eps |K|: the loop's size in the inputs' units
        if not loop <= MAX_LOOP:
            raise DesignError(f"the cycle would need a loop of size eps |K| = {loop:.3g} > {MAX_LOOP:g}")
        g = world_gait(Gait.from_kappa(kappa, self.eps, self.om), th)
        if not jac:
            return g, one_cycle(self.geom, xi, g, CASE_BASE, self.steps), None
        R = rotation3(th)
        W = np.zeros((6, 6))
        W[:3, :3] = R
        W[3:, 3:] = R
        nxt, JK = flow_derivatives(self.geom, xi, g, CASE_BASE, self.steps, np.zeros((self.geom.n_state, 6)), W)
        return g, nxt, JK[sl] @ canonical_K_jacobian(kappa)

    def solve(self, xi: np.ndarray, want: np.ndarray, rows: str, tol: float = 1e-11, max_iter: int = 30,
              guess: CycleDesign | None = None) -> CycleDesign:
        """kappa whose exact cycle from ``xi`` changes ``rows`` ("roots" or "hinges") by ``want``.

        ``guess``: the previous cycle's design; its kappa and Jacobian start the iteration (the
        Jacobian is refreshed only when a step fails to improve), which makes a run of similar
        cycles cheap.
        """
        n = self.geom.n_shape
        sl = slice(0, 3) if rows == "roots" else slice(3, n)
        if not (np.all(np.isfinite(xi)) and np.all(np.isfinite(want))):
            raise DesignError("a cycle was asked of a non-finite state")
        if guess is None:
            kap = np.linalg.lstsq(self.first_order(xi, rows), want, rcond=None)[0]
            if not np.any(kap):
                kap = np.full(3, 1e-9)
            g, nxt, J = self._evaluate(xi, kap, sl, True)
            fresh = True
        else:
            kap = guess.kappa.pairs.copy()
            g, nxt, _ = self._evaluate(xi, kap, sl, False)
            J, fresh = guess.jacobian, False
        err = want - (nxt[sl] - xi[sl])
        res = float(np.max(np.abs(err)))
        it = 0
        for it in range(1, max_iter + 1):
            if res < tol:
                break
            if not (np.all(np.isfinite(J)) and np.all(np.isfinite(err))):
                raise DesignError(f"the cycle's loop diverged (|kappa| = {np.linalg.norm(kap):.3g})")
            step = np.linalg.lstsq(J, err, rcond=None)[0]
            lam, improved = 1.0, False
            while lam > 1e-4:
                kq = kap + lam * step
                try:
                    gq, nq, _ = self._evaluate(xi, kq, sl, False)
                except DesignError:
                    lam *= 0.5
                    continue
                eq = want - (nq[sl] - xi[sl])
                rq = float(np.max(np.abs(eq)))
                if np.all(np.isfinite(eq)) and rq < res:
                    improved = True
                    break
                lam *= 0.5
            if not improved:
                if fresh:
                    break
                _, _, J = self._evaluate(xi, kap, sl, True)
                fresh = True
                continue
            slow = rq > 0.05 * res
            kap, g, nxt, err, res = kq, gq, nq, eq, rq
            if (lam < 1.0 or slow) and not fresh and res >= tol:
                # a stale Jacobian converges slowly: refresh it once
                _, _, J = self._evaluate(xi, kap, sl, True)
                fresh = True
        return CycleDesign(g, Kappa.from_pairs(kap), nxt, it, res, J)


def transfer(solver: _Solver, xi: np.ndarray, k: int, phi2_ref: np.ndarray) -> tuple[list[CycleDesign], np.ndarray]:
    """The phase-B law (eq. (34) in closed loop) for k cycles from ``xi`` on the exact map.

    Returns the cycle designs and the end state.  It is both the predictor D_k (eq. (33)): the roots'
    displacement ``end[:3] - xi[:3]``, and what phase B runs.
    """
    n = solver.geom.n_shape
    x = np.asarray(xi, dtype=float).copy()
    out: list[CycleDesign] = []
    for j in range(k):
        want = wrap(phi2_ref - x[3:n]) / (k - j)
        d = solver.solve(x, want, "hinges", guess=out[-1] if out else None)
        out.append(d)
        x = d.xi_next
    return out, x


def _shape_error(geom: Geometry, xi: np.ndarray, target: np.ndarray) -> float:
    return float(np.max(np.abs(wrap(target - xi[: geom.n_shape]))))


@dataclass
class Procedure2Result:
    """What Procedure 2 designs (see the module docstring)."""

    schedule: list[Gait]  #: world-frame gaits, one per cycle (approach, then transfer)
    phases: dict[str, int]  #: phase name -> cycle at which it begins
    distances: dict[str, list[float]]  #: per-cycle distances to M1, M2 and phi_ref (rad)
    warnings: list[str]
    plan: dict  #: first-order and exact phi_.1^M, the waypoint, the switch hinges, the switch residuals


class _Planner:
    """Phase A (two legs of equal root steps, through a waypoint W to phi_.1^M) and phase B (the transfer)
    on the exact per-cycle map, from one start."""

    def __init__(self, solver: _Solver, x0: np.ndarray, k_a: int, k_b: int, phi2_ref: np.ndarray) -> None:
        self.solver, self.x0, self.k_a, self.k_b, self.phi2_ref = solver, x0, k_a, k_b, phi2_ref
        self.k1 = k_a // 2

    def leg(self, state: np.ndarray, goal: np.ndarray, cycles: int, guess: CycleDesign | None):
        out: list[CycleDesign] = []
        for i in range(cycles):
            d = self.solver.solve(state, (goal - state[:3]) / (cycles - i), "roots", guess=out[-1] if out else guess)
            out.append(d)
            state = d.xi_next
        return out, state

    def plan(self, p: np.ndarray):
        """(phase-A designs, phase-B designs, switch state, end state) for p = [W, phi_.1^M]."""
        a1, s1 = self.leg(self.x0, p[:3], self.k1, None)
        a2, sw = self.leg(s1, p[3:], self.k_a - self.k1, a1[-1] if a1 else None)
        b, end = transfer(self.solver, sw, self.k_b, self.phi2_ref)
        return a1 + a2, b, sw, end

    def residual(self, p: np.ndarray, phi1_ref: np.ndarray):
        A, B, sw, end = self.plan(p)
        return phi1_ref - end[:3], (A, B, sw, end)

    def trial(self, p: np.ndarray, phi1_ref: np.ndarray):
        try:
            return self.residual(p, phi1_ref)
        except DesignError:
            return np.full(3, np.inf), None


def procedure2(
    geom: Geometry,
    xi0: np.ndarray,
    target: np.ndarray,
    phi2_sharp: float | np.ndarray,
    epsilon: float,
    omega: float,
    *,
    cycles: int = 120,
    k_a: int | None = None,
    k_b: int | None = None,
    tol: float = 1e-9,
    max_iter: int = 12,
    progress: Callable[..., None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> Procedure2Result:
    """Procedure 2 (see the module docstring) in ``cycles`` cycles: ``k_a`` of M1 approach (default
    :func:`approach_cycles`, the same default as the command line: ``cycles // 6``, tuned on the paper's
    problem only) and ``k_b`` of M2 transfer (default: the rest; given, it overrides ``cycles``).

    ``cancel()`` is read at every planning iteration (True raises :class:`~trident_cli.errors.Cancelled`).
    """
    if geom.N != 2:
        raise ValueError("Procedure 2 is defined for two links per branch (phi_.1 and phi_.2)")
    k_a = approach_cycles(k_a, cycles) if k_a is not None or k_b is None else approach_cycles(None, cycles)
    k_b = max(1, cycles - k_a) if k_b is None else int(k_b)
    n = geom.n_shape
    sharp = np.broadcast_to(np.asarray(phi2_sharp, dtype=float), (3,)).copy()
    target = np.asarray(target, dtype=float)
    x0 = np.asarray(xi0, dtype=float).copy()
    # Steps 1-2 as the paper plans them, to first order: the first guess of phi_.1^M
    M0, _ = first_order_plan(geom, x0, target, sharp, epsilon, k_a, k_b)
    solver = _Solver(geom, epsilon, omega, 32)
    probe = solver.solve(np.concatenate([M0, sharp, x0[n:]]), wrap(target[3:n] - sharp) / k_b, "hinges")
    solver = _Solver(geom, epsilon, omega, max(16, choose_steps(geom, x0, probe.gait, CASE_BASE)))
    planner = _Planner(solver, x0, k_a, k_b, target[3:n])
    p, f, f_first, best = _solve_switch(planner, np.concatenate([0.5 * (x0[:3] + M0), M0]), target[:3], tol,
                                        max_iter, progress, cancel)
    warnings: list[str] = []
    if f >= tol:
        warnings.append(f"the switch onto M2 was solved only to {f:.1e} rad (the final root error): to first "
                        "order each hinge is slaved to its root, so phi_.1^M steers the end only at O(eps^3)")
    A, B, sw, end = best
    schedule, dist = _replay(geom, x0, A + B, k_a, p[3:], sharp, target, end, progress)
    far = float(np.max(np.abs(wrap(sw[3:n] - sharp))))
    if far > 0.3:
        warnings.append(f"the hinges were {far:.2f} rad from phi_.2^# at the switch to M2 (M1 not reached)")
    plan = {"phi1_M_first_order": M0, "phi1_M": p[3:], "waypoint": p[:3], "switch_hinges": sw[3:n],
            "switch_residual_first_order_plan": f_first, "switch_residual": f}
    return Procedure2Result(schedule, {"M1 approach": 0, "M2 transfer": k_a}, dist, warnings, plan)


def _solve_switch(planner: _Planner, p: np.ndarray, phi1_ref: np.ndarray, tol: float, max_iter: int, progress,
                  cancel):
    """Step 3 on the exact map: phase A's waypoint and end point such that the switch state lies on M2, i.e.
    the transfer from it lands on phi_ref (minimal-norm Gauss-Newton, difference Jacobian).

    Returns (p, final residual, the first plan's residual, the best plan)."""
    r, best = planner.residual(p, phi1_ref)
    f = f_first = float(np.max(np.abs(r)))
    for it in range(max_iter):
        check_cancel(cancel)
        if progress is not None:
            progress(it, max_iter, "planning the switch onto M2 (Gauss-Newton)")
        if f < tol:
            break
        h = 1e-6
        J = np.stack([(planner.trial(p + h * e, phi1_ref)[0] - r) / h for e in np.eye(6)], axis=1)
        if not np.all(np.isfinite(J)):
            break
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        lam = 1.0
        while lam > 1e-3:
            q = p + lam * step
            rq, bq = planner.trial(q, phi1_ref)
            fq = float(np.max(np.abs(rq)))
            if np.all(np.isfinite(rq)) and fq < f:
                break
            lam *= 0.5
        else:
            break
        p, r, best, f = q, rq, bq, fq
    return p, f, f_first, best


def _replay(geom: Geometry, x0: np.ndarray, designs: list[CycleDesign], k_a: int, M: np.ndarray, sharp: np.ndarray,
            target: np.ndarray, end: np.ndarray, progress) -> tuple[list[Gait], dict[str, list[float]]]:
    """The schedule of the chosen plan and its per-cycle distances to M1, M2 and phi_ref.

    Phase A heads for M; in phase B, M2 is where the transfer's remaining displacement ends on phi_ref.
    Through phase B that distance stays the switch's residual: M2 is invariant under the transfer law (as
    the paper says of (34)), so it is constant there, and 0 only when the switch was solved exactly."""
    n = geom.n_shape
    phi1_ref = target[:3]
    dist: dict[str, list[float]] = {"M1": [], "M2": [], "ref": []}
    schedule: list[Gait] = []
    state = x0
    for j, d in enumerate(designs):
        m2 = M if j < k_a else phi1_ref - (end[:3] - state[:3])
        dist["M1"].append(float(np.max(np.abs(wrap(state[3:n] - sharp)))))
        dist["M2"].append(float(np.max(np.abs(state[:3] - m2))))
        dist["ref"].append(_shape_error(geom, state, target))
        schedule.append(d.gait)
        state = d.xi_next
        if progress is not None:
            progress(j + 1, len(designs), "cycles")
    dist["M1"].append(float(np.max(np.abs(wrap(state[3:n] - sharp)))))
    dist["M2"].append(float(np.max(np.abs(state[:3] - phi1_ref))))
    dist["ref"].append(_shape_error(geom, state, target))
    return schedule, dist


@dataclass
class ExactReshapeResult:
    """What the exact reshape designs."""

    schedule: list[Gait]  #: world-frame gaits, one per cycle
    distances: dict[str, list[float]]  #: "ref": the shape error after every cycle (rad, max over joints)
    reached: bool
    warnings: list[str]


def exact_reshape(
    geom: Geometry,
    xi0: np.ndarray,
    target: np.ndarray,
    epsilon: float,
    omega: float,
    max_cycles: int,
    *,
    tolerance: float = 1e-3,
    block: int = 4,
    max_block_step: float = 0.6,
    max_gain: float = 7.0,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> ExactReshapeResult:
    """Closed-loop multi-cycle shooting on the exact per-cycle map (see the module docstring).

    ``cancel()`` is read before every block: True raises :class:`~trident_cli.errors.Cancelled` whose
    ``partial`` is the result so far (the blocks designed before it).
    """
    n = geom.n_shape
    x = np.asarray(xi0, dtype=float).copy()
    target = np.asarray(target, dtype=float)
    steps = 48
    schedule: list[Gait] = []
    dist = {"ref": [_shape_error(geom, x, target)]}
    warnings: list[str] = []
    rng = np.random.default_rng(12345)  # a fixed, generic first guess: reproducible runs
    p = rng.normal(scale=0.5, size=6 * block)
    reached = dist["ref"][-1] <= tolerance
    while not reached and len(schedule) < max_cycles:
        check_cancel(cancel, ExactReshapeResult(schedule, dist, reached, warnings))
        m = min(block, max_cycles - len(schedule))  # the last block may be shorter
        err = wrap(target - x[:n])
        scale = min(1.0, max_block_step * m / block / float(np.max(np.abs(err))))
        goal = x[:n] + scale * err
        p, xs, ok = _shoot(geom, x, goal, p[: 6 * m], epsilon, omega, m, steps, max_gain)
        if not np.all(np.isfinite(xs[-1])):
            raise DesignError(f"the shooting block starting at cycle {len(schedule)} diverges (its loops are too "
                              "large for this robot's dimensions at this epsilon); reduce gait.epsilon")
        if not ok:
            warnings.append(f"shooting did not converge in the block starting at cycle {len(schedule)}")
        th = float(x[n + 2])
        for c in range(m):
            schedule.append(world_gait(Gait(p[6 * c : 6 * c + 3], p[6 * c + 3 : 6 * c + 6], epsilon, omega), th))
            dist["ref"].append(_shape_error(geom, xs[c + 1], target))
        x = xs[-1]
        reached = dist["ref"][-1] <= tolerance
        if progress is not None:
            progress(len(schedule), max_cycles)
        if (not ok and scale == 1.0) or p.size < 6 * block:
            p = rng.normal(scale=0.5, size=6 * block)
    return ExactReshapeResult(schedule, dist, reached, warnings)


def _shoot(geom, x0, goal, p0, eps, om, block, steps, max_gain, tol=1e-10, max_iter=30):
    """Gauss-Newton (minimal-norm steps, backtracking) on the block's 6*block gait parameters."""
    n = geom.n_shape
    th = float(x0[n + 2])
    R = rotation3(th)
    p = np.clip(p0.copy(), -max_gain, max_gain)

    def run(p):
        xs = [x0]
        Js_state, Js_par = [], []
        for c in range(block):
            g = Gait(R @ p[6 * c : 6 * c + 3], R @ p[6 * c + 3 : 6 * c + 6], eps, om)
            V = np.zeros((geom.n_state, n + 6))
            V[:n, :n] = np.eye(n)
            W = np.zeros((6, n + 6))
            W[:3, n:n + 3] = R
            W[3:, n + 3:] = R
            xe, J = flow_derivatives(geom, xs[-1], g, CASE_BASE, steps, V, W)
            xs.append(xe)
            Js_state.append(J[:n, :n])
            Js_par.append(J[:n, n:])
        # chain rule: d x_end / d p_c = M_{block-1} ... M_{c+1} . dPhi_c/dp_c
        Jp = np.zeros((n, 6 * block))
        acc = np.eye(n)
        for c in range(block - 1, -1, -1):
            Jp[:, 6 * c : 6 * c + 6] = acc @ Js_par[c]
            acc = acc @ Js_state[c]
        return xs, Jp

    xs, Jp = run(p)
    F = xs[-1][:n] - goal
    f = float(np.max(np.abs(F)))
    for _ in range(max_iter):
        if f < tol:
            return p, xs, True
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(Jp))):
            return p, xs, False  # the block's loops diverge: no step to take (and LAPACK must not see a NaN)
        step = np.linalg.lstsq(Jp, -F, rcond=None)[0]
        lam = 1.0
        while lam > 1e-3:
            q = np.clip(p + lam * step, -max_gain, max_gain)
            xq, Jq = run(q)
            Fq = xq[-1][:n] - goal
            fq = float(np.max(np.abs(Fq)))
            if np.all(np.isfinite(Fq)) and np.all(np.isfinite(Jq)) and (fq < f or not np.isfinite(f)):
                p, xs, Jp, F, f = q, xq, Jq, Fq, fq
                break
            lam *= 0.5
        else:
            return p, xs, False
    return p, xs, f < tol


def first_order_plan(geom: Geometry, xi0: np.ndarray, target: np.ndarray, phi2_sharp, epsilon: float, k_a: int,
                     k_b: int) -> tuple[np.ndarray, Kappa]:
    """Procedure 2 as the paper plans it, to first order: phi_.1^M from D_k(phi_.2^ref, phi_.2^#) of eq. (33)
    with kappa[l] of eq. (34) along a straight hinge path, and the phase-A kappa of eq. (28).

    Returns (phi_.1^M, the phase-A kappa).  The hinges' matrix of eq. (34) is evaluated along the planned
    path (roots moving with the accumulated D, hinges in equal steps from phi_.2^# to phi_.2^ref).
    """
    n = geom.n_shape
    sharp = np.broadcast_to(np.asarray(phi2_sharp, dtype=float), (3,))
    phi1_ref, phi2_ref = target[:3], target[3:n]
    G1, _ = first_order_matrices(geom, xi0, epsilon)

    def D(M: np.ndarray) -> np.ndarray:
        x = np.concatenate([M, sharp, np.zeros(3)])
        tot = np.zeros(3)
        step = wrap(phi2_ref - sharp) / k_b
        for _ in range(k_b):
            _, G2 = first_order_matrices(geom, x, epsilon)
            dphi1 = G1 @ np.linalg.solve(G2, step)
            tot += dphi1
            x[:3] += dphi1
            x[3:n] += step
        return tot

    M = np.asarray(xi0[:3], dtype=float).copy()
    for _ in range(20):
        M_new = phi1_ref - D(M)
        if np.max(np.abs(M_new - M)) < 1e-10:
            M = M_new
            break
        M = M_new
    kap = Kappa.from_pairs(np.linalg.solve(G1, (M - xi0[:3]) / k_a))
    return M, kap


def approach_cycles(given: int | None, cycles: int) -> int:
    """Cycles of Procedure 2's M1 approach: as given (capped so that the transfer keeps one), else cycles // 6.

    Why a short approach: to first order the transfer retraces the approach's curve (see the module
    docstring), so what brings the end onto phi_ref is the O(eps^3) drift of the transfer's cycles near
    phi_.2^#. Measured on the paper's problem (eps = 0.1, 120 cycles): an even split 60 + 60 ends 0.22 rad
    off, 40 + 80 0.034 rad, 20 + 100 0.0017 rad, with the hinges still within 0.3 rad of phi_.2^# at the switch.
    """
    if given is not None:
        return max(1, min(int(given), cycles - 1))
    return max(1, cycles // 6)
