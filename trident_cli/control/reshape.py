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
  :func:`approach_cycles`) move phi_.1 from phi_.1[0] to phi_.1^M in equal steps, with kappa from eq. (28)
  solved every cycle on the exact per-cycle map, while the hinges settle towards phi_.2^# (eq. (30), (31)).
* Phase B, the M2 transfer (Step 4): ``k_B`` cycles in which kappa[l] moves the hinges by the
  remaining distance to phi_.2^ref over the remaining cycles (eq. (34) in closed loop: equal steps
  when on track), solved on the exact per-cycle map.
* D_k is predicted exactly: by running the phase-B law itself on the exact per-cycle map from the
  switch state, so the transfer lands where it was predicted to land.  The switch state is steered
  onto M = M1 n M2 by choosing phase A's end point phi_.1^M and a waypoint half-way through it:
  damped least squares (Levenberg-Marquardt, truncated SVD with a fixed rank cut) for the six that make the
  predicted end land on phi_.1^ref, with the residual's derivative exact: forward sensitivities through the
  chain of cycles, the implicit function theorem at every per-cycle solve.  The plan says whether it
  converged (``plan_converged``).

Why Procedure 2 is not exact in general: to first order each hinge is slaved to its own root.  In Case 1 the
hinge rows of [g12 g23 g31] are the root rows scaled per branch, G2 = diag(c(phi)) G1 (tested), so
dphi_i2 = c_i(phi_i1, phi_i2) dphi_i1 whatever the gait: every branch moves along a fixed curve of its
(root, hinge) plane.  The transfer then retraces, to first order, the curve that the approach came
along, and where it ends does not depend on phi_.1^M: only the O(eps^3) drift, largest where the hinges
creep near -pi (c -> 0 there: the double root), moves a branch onto another curve.  That is why the
paper's D_k (first order) misses, and why the transfer needs many cycles near phi_.2^#: with an even
split of 120 cycles the exact plan stalls about 0.006 rad off, with a short approach (20 + 100) it converges
(final error ~1e-12 rad; see docs/results.md for the numbers).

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

from trident_cli.core.errors import DesignError, check_cancel
from trident_cli.dynamics.general import choose_steps, flow_derivatives, one_cycle
from trident_cli.model import lie
from trident_cli.model.gait import MAX_LOOP, Gait, Kappa
from trident_cli.model.geometry import Geometry, wrap
from trident_cli.model.kinematics import CASE_BASE, rotation3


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


#: the per-cycle solve's tolerance on the wanted change (rad): a plan is exact where every cycle meets it
INNER_TOL = 1e-11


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
        from trident_cli.model.gait import canonical_K_jacobian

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

    def solve(
        self,
        xi: np.ndarray,
        want: np.ndarray,
        rows: str,
        tol: float = INNER_TOL,
        max_iter: int = 30,
        guess: CycleDesign | None = None,
    ) -> CycleDesign:
        """kappa whose exact cycle from ``xi`` changes ``rows`` ("roots" or "hinges") by ``want``.

        ``guess``: the previous cycle's design; its kappa and Jacobian start the iteration (the
        Jacobian is taken again only when a step fails to improve or converges slowly), which makes a run of
        similar cycles cheap.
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
            stale = False  # J was taken at the current kappa
        else:
            kap = guess.kappa.pairs.copy()
            g, nxt, _ = self._evaluate(xi, kap, sl, False)
            J, stale = guess.jacobian, True
        err = want - (nxt[sl] - xi[sl])
        res = float(np.max(np.abs(err)))
        it = 0
        while it < max_iter:
            it += 1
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
                if not stale:
                    break  # not even the exact Jacobian at this kappa gives a better one
                _, _, J = self._evaluate(xi, kap, sl, True)
                stale = False
                continue
            slow = rq > 0.05 * res
            kap, g, nxt, err, res = kq, gq, nq, eq, rq
            stale = True
            if (lam < 1.0 or slow) and res >= tol:
                # an old Jacobian converges slowly (a chord method): take it again at the new kappa (Newton)
                _, _, J = self._evaluate(xi, kap, sl, True)
                stale = False
        d = CycleDesign(gait=g, kappa=Kappa.from_pairs(kap), xi_next=nxt, iterations=it, residual=res, jacobian=J)
        if res >= tol and guess is not None:
            # the previous cycle's kappa can lead Newton astray where the wanted change turns (phase A's
            # waypoint): start again from the first-order guess, and keep the better of the two
            again = self.solve(xi, want, rows, tol, max_iter)
            if again.residual < res:
                return again
        return d

    def sensitivity(self, xi: np.ndarray, d: CycleDesign, S: np.ndarray, dwant: np.ndarray, rows: str) -> np.ndarray:
        """d(shape after the cycle)/dp, from S = d(shape before)/dp and dwant = d(want)/dp (3, m).

        The implicit function theorem at the solved kappa: rows(Phi(x, K(kappa))) - rows(x) = want(x, p)
        gives B dkappa = dwant - (A - S)[rows], with A = dPhi/dx S and B = dPhi/dK dK/dkappa, both exact
        (complex step through the integrator; the canonical map by forward-mode AD).  The pose returns
        after every Case-1 cycle whatever x and K, so only the shape carries sensitivities."""
        from trident_cli.model.gait import canonical_K_jacobian

        geom, n, m = self.geom, self.geom.n_shape, S.shape[1]
        sl = slice(0, 3) if rows == "roots" else slice(3, n)
        R = rotation3(float(xi[n + 2]))
        dK = canonical_K_jacobian(d.kappa)
        V = np.zeros((geom.n_state, m + 3))
        V[:n, :m] = S
        W = np.zeros((6, m + 3))
        W[:3, m:], W[3:, m:] = R @ dK[:3], R @ dK[3:]
        _, J = flow_derivatives(geom, xi, d.gait, CASE_BASE, self.steps, V, W)
        A, B = J[:n, :m], J[:n, m:]
        try:
            dkap = np.linalg.solve(B[sl], dwant - A[sl] + S[sl])
        except np.linalg.LinAlgError:
            return np.full_like(S, np.nan)  # kappa is not a smooth function of the state here
        return A + B @ dkap


def transfer(solver: _Solver, xi: np.ndarray, k: int, phi2_ref: np.ndarray) -> tuple[list[CycleDesign], np.ndarray]:
    """The phase-B law (eq. (34) in closed loop) for k cycles from ``xi`` on the exact map.

    Returns the cycle designs and the end state.  It is both the predictor D_k (eq. (33)): the roots'
    displacement ``end[:3] - xi[:3]``, and what phase B runs.
    """
    out, x, _ = _transfer(solver, xi, k, phi2_ref, None)
    return out, x


def _transfer(solver: _Solver, xi: np.ndarray, k: int, phi2_ref: np.ndarray, S: np.ndarray | None):
    """:func:`transfer`, and the sensitivity S = d(shape)/dp carried through its cycles (None: not wanted)."""
    n = solver.geom.n_shape
    x = np.asarray(xi, dtype=float).copy()
    out: list[CycleDesign] = []
    for j in range(k):
        d = solver.solve(x, wrap(phi2_ref - x[3:n]) / (k - j), "hinges", guess=out[-1] if out else None)
        if S is not None:
            S = solver.sensitivity(x, d, S, -S[3:n] / (k - j), "hinges")
        out.append(d)
        x = d.xi_next
    return out, x, S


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
    on the exact per-cycle map, from one start; with ``sens=True`` also d(shape)/dp along the whole chain."""

    def __init__(self, solver: _Solver, x0: np.ndarray, k_a: int, k_b: int, phi2_ref: np.ndarray) -> None:
        self.solver, self.x0, self.k_a, self.k_b, self.phi2_ref = solver, x0, k_a, k_b, phi2_ref
        self.k1 = k_a // 2

    def leg(
        self,
        state: np.ndarray,
        goal: np.ndarray,
        cycles: int,
        guess: CycleDesign | None,
        S: np.ndarray | None = None,
        dgoal: np.ndarray | None = None,
    ):
        out: list[CycleDesign] = []
        for i in range(cycles):
            d = self.solver.solve(state, (goal - state[:3]) / (cycles - i), "roots", guess=out[-1] if out else guess)
            if S is not None:
                S = self.solver.sensitivity(state, d, S, (dgoal - S[:3]) / (cycles - i), "roots")
            out.append(d)
            state = d.xi_next
        return out, state, S

    def plan(self, p: np.ndarray, sens: bool = False):
        """(phase-A designs, phase-B designs, switch state, end state, d end-shape/dp or None) for
        p = [W, phi_.1^M]."""
        n = self.solver.geom.n_shape
        S = np.zeros((n, 6)) if sens else None
        e = np.eye(6)
        a1, s1, S = self.leg(self.x0, p[:3], self.k1, None, S, e[:3])
        a2, sw, S = self.leg(s1, p[3:], self.k_a - self.k1, a1[-1] if a1 else None, S, e[3:])
        b, end, S = _transfer(self.solver, sw, self.k_b, self.phi2_ref, S)
        return a1 + a2, b, sw, end, S

    def residual(self, p: np.ndarray, phi1_ref: np.ndarray, sens: bool = False):
        """r(p) = phi_.1^ref - end[:3], the plan, and (``sens``) dr/dp (3, 6), exact to the inner tolerance."""
        A, B, sw, end, S = self.plan(p, sens)
        return phi1_ref - end[:3], (A, B, sw, end), (None if S is None else -S[:3])

    def trial(self, p: np.ndarray, phi1_ref: np.ndarray, sens: bool = False):
        """:meth:`residual`, or an infinite residual where a cycle cannot be designed or, with ``sens``, where an
        inner solve stopped short of its tolerance (there r(p) is not the smooth function whose derivative the
        sensitivities give)."""
        try:
            r, plan, J = self.residual(p, phi1_ref, sens)
        except DesignError:
            return np.full(3, np.inf), None, None
        if sens and not self.exact(plan):
            return np.full(3, np.inf), plan, None
        return r, plan, J

    def exact(self, plan) -> bool:
        """Every cycle of the plan solved to its inner tolerance (:data:`INNER_TOL`)."""
        return all(d.residual < INNER_TOL for d in plan[0] + plan[1])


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
    max_iter: int = 40,
    progress: Callable[..., None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> Procedure2Result:
    """Procedure 2 (see the module docstring) in ``cycles`` cycles: ``k_a`` of M1 approach (default
    :func:`approach_cycles`, the same default as the command line: ``cycles // 6``, tuned on the paper's
    problem only) and ``k_b`` of M2 transfer (default: the rest; given, it overrides ``cycles``).

    Step 3's solve (:func:`_solve_switch`): at most ``max_iter`` trial plans (0: the first-order plan alone),
    converged when the final root error is below ``tol``; ``plan["plan_converged"]`` says whether it was, and
    ``plan["plan_stop"]`` why it stopped.  ``cancel()`` is read at every planning iteration (True raises
    :class:`~trident_cli.core.errors.Cancelled`).
    """
    if geom.N != 2:
        raise ValueError("Procedure 2 is defined for two links per branch (phi_.1 and phi_.2)")
    k_a = approach_cycles(k_a, cycles) if k_a is not None or k_b is None else approach_cycles(None, cycles)
    k_b = max(1, cycles - k_a) if k_b is None else int(k_b)
    n = geom.n_shape
    sharp = np.broadcast_to(np.asarray(phi2_sharp, dtype=float), (3,)).copy()
    target = np.asarray(target, dtype=float)
    x0 = np.asarray(xi0, dtype=float).copy()
    planner, p0 = _first_plan(geom, x0, target, sharp, epsilon, omega, k_a, k_b)
    sol = _solve_switch(planner, p0, target[:3], tol, max_iter, progress, cancel)
    p, f, f_first, best = sol.p, sol.residual, sol.residual_first, sol.best
    M0 = p0[3:]
    warnings: list[str] = []
    if not sol.converged:
        warnings.append(
            f"the switch onto M2 was solved only to {f:.1e} rad (the final root error; the planner "
            f"stopped: {sol.reason}): to first order each hinge is slaved to its root, so phi_.1^M "
            "steers the end only at O(eps^3)"
        )
    A, B, sw, end = best
    schedule, dist = _replay(geom, x0, A + B, k_a, p[3:], sharp, target, end, progress)
    far = float(np.max(np.abs(wrap(sw[3:n] - sharp))))
    if far > 0.3:
        warnings.append(f"the hinges were {far:.2f} rad from phi_.2^# at the switch to M2 (M1 not reached)")
    plan = {
        "phi1_M_first_order": M0,
        "phi1_M": p[3:],
        "waypoint": p[:3],
        "switch_hinges": sw[3:n],
        "switch_residual_first_order_plan": f_first,
        "switch_residual": f,
        "plan_converged": sol.converged,
        "plan_stop": sol.reason,
        "plan_iterations": sol.iterations,
    }
    return Procedure2Result(
        schedule=schedule,
        phases={"M1 approach": 0, "M2 transfer": k_a},
        distances=dist,
        warnings=warnings,
        plan=plan,
    )


def _first_plan(
    geom: Geometry,
    x0: np.ndarray,
    target: np.ndarray,
    sharp: np.ndarray,
    epsilon: float,
    omega: float,
    k_a: int,
    k_b: int,
) -> tuple[_Planner, np.ndarray]:
    """The planner of Procedure 2 and its first guess p0 = [waypoint, phi_.1^M] (Steps 1-2 as the paper plans
    them, to first order; the waypoint half-way), with the step count that the transfer's first cycle needs."""
    n = geom.n_shape
    M0, _ = first_order_plan(geom, x0, target, sharp, epsilon, k_a, k_b)
    solver = _Solver(geom, epsilon, omega, 32)
    probe = solver.solve(np.concatenate([M0, sharp, x0[n:]]), wrap(target[3:n] - sharp) / k_b, "hinges")
    solver = _Solver(geom, epsilon, omega, max(16, choose_steps(geom, x0, probe.gait, CASE_BASE)))
    return _Planner(solver, x0, k_a, k_b, target[3:n]), np.concatenate([0.5 * (x0[:3] + M0), M0])


#: the truncated SVD's relative rank cut of the switch's least squares: singular values below RANK_CUT times the
#: largest are dropped (a fixed cut, so that the step does not depend on LAPACK's rounding-level rcond)
RANK_CUT = 1e-8


@dataclass
class SwitchSolve:
    """How Step 3's Levenberg-Marquardt solve ended (see :func:`_solve_switch`)."""

    p: np.ndarray  #: [waypoint, phi_.1^M]
    residual: float  #: max |r| of the best plan (the final root error)
    residual_first: float  #: max |r| of the first-order plan
    best: tuple  #: (phase-A designs, phase-B designs, switch state, end state) of the best plan
    converged: bool  #: max |r| < tol
    reason: str  #: why it stopped
    iterations: int  #: plans tried after the first


def _lm_step(J: np.ndarray, r: np.ndarray, mu: float) -> np.ndarray:
    """The damped least-squares step argmin |r + J s|^2 + mu |s|^2, on the singular directions above the rank cut
    (truncated SVD): s = -sum_i s_i / (s_i^2 + mu) (u_i . r) v_i."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > RANK_CUT * s[0] if s.size and s[0] > 0 else np.zeros(s.size, bool)
    return -Vt[keep].T @ ((s[keep] / (s[keep] ** 2 + mu)) * (U[:, keep].T @ r))


def _solve_switch(
    planner: _Planner, p: np.ndarray, phi1_ref: np.ndarray, tol: float, max_iter: int, progress, cancel
) -> SwitchSolve:
    """Step 3 on the exact map: phase A's waypoint and end point such that the switch state lies on M2, i.e.
    the transfer from it lands on phi_ref: r(p) = phi_.1^ref - end[:3] = 0, 3 equations in 6 unknowns.

    Levenberg-Marquardt (Nielsen's damping update) on |r|^2 with the exact Jacobian dr/dp
    (:meth:`_Planner.residual`) and a truncated SVD (:data:`RANK_CUT`); a trial plan whose cycles are not all
    solved exactly counts as a failed step.  Converged: max |r| < tol.  Otherwise it stops when it stalls (see
    :func:`_stalled`) or after ``max_iter`` trial plans."""
    r, best, J = planner.residual(p, phi1_ref, sens=max_iter > 0)
    J = J if planner.exact(best) else None  # where an inner solve stopped short, r has no derivative here
    f = f_first = float(np.max(np.abs(r)))
    mu, nu = (1e-3 * float(np.max(np.sum(J * J, axis=0))) if J is not None else 0.0), 2.0
    history = [f]  #: the best max |r| after each trial
    it, reason = 0, "converged" if f < tol else "max_iter"
    while max_iter > 0:
        check_cancel(cancel)
        if progress is not None:
            progress(it, max_iter, "planning the switch onto M2 (Levenberg-Marquardt)")
        reason = "converged" if f < tol else "max_iter" if it >= max_iter else _stalled(history, mu, J, r)
        if reason:
            break
        it += 1
        step = _lm_step(J, r, mu)
        rq, bq, Jq = planner.trial(p + step, phi1_ref, sens=True)
        pred = float(r @ r - np.sum((r + J @ step) ** 2))  # the linear model's decrease of |r|^2
        gain = float(r @ r - rq @ rq) / pred if Jq is not None and np.all(np.isfinite(rq)) and pred > 0 else -1.0
        if gain > 1e-4 and np.all(np.isfinite(Jq)):
            p, r, best, J = p + step, rq, bq, Jq
            f = float(np.max(np.abs(r)))
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
            nu = 2.0
        else:
            mu, nu = mu * nu, 2.0 * nu
        history.append(f)
    return SwitchSolve(
        p=p,
        residual=f,
        residual_first=f_first,
        best=best,
        converged=reason == "converged",
        reason=reason,
        iterations=it,
    )


def _stalled(history: list[float], mu: float, J: np.ndarray | None, r: np.ndarray) -> str:
    """Why the switch's solve should stop short of its tolerance, or "" to go on: "no derivative" (the
    first plan has none: an inner solve stopped short); "stationary" (|J^T r| below 1e-14 |r|: a least-squares
    minimum that is not a solution); "no improving step" (damping beyond 1e12 |J|^2); "stalled" (the best max |r|
    fell by less than 5 % over the last 10 trials: creeping along a kink of r, where an inner solve changes
    branch or fails)."""
    if J is None or not np.all(np.isfinite(J)):
        return "no derivative"
    if float(np.linalg.norm(J.T @ r)) <= 1e-14 * float(np.linalg.norm(r)):
        return "stationary"
    if mu > 1e12 * max(float(np.max(np.sum(J * J, axis=0))), 1e-300):
        return "no improving step"
    if len(history) > 10 and history[-1] > 0.95 * history[-11]:
        return "stalled"
    return ""


def _replay(
    geom: Geometry,
    x0: np.ndarray,
    designs: list[CycleDesign],
    k_a: int,
    M: np.ndarray,
    sharp: np.ndarray,
    target: np.ndarray,
    end: np.ndarray,
    progress,
) -> tuple[list[Gait], dict[str, list[float]]]:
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

    ``cancel()`` is read before every block: True raises :class:`~trident_cli.core.errors.Cancelled` whose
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
        check_cancel(cancel, ExactReshapeResult(schedule=schedule, distances=dist, reached=reached, warnings=warnings))
        m = min(block, max_cycles - len(schedule))  # the last block may be shorter
        err = wrap(target - x[:n])
        scale = min(1.0, max_block_step * m / block / float(np.max(np.abs(err))))
        goal = x[:n] + scale * err
        p, xs, ok = _shoot(geom, x, goal, p[: 6 * m], epsilon, omega, m, steps, max_gain)
        if not np.all(np.isfinite(xs[-1])):
            raise DesignError(
                f"the shooting block starting at cycle {len(schedule)} diverges (its loops are too "
                "large for this robot's dimensions at this epsilon); reduce gait.epsilon"
            )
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
    return ExactReshapeResult(schedule=schedule, distances=dist, reached=reached, warnings=warnings)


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
            W[:3, n : n + 3] = R
            W[3:, n + 3 :] = R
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


def first_order_plan(
    geom: Geometry, xi0: np.ndarray, target: np.ndarray, phi2_sharp, epsilon: float, k_a: int, k_b: int
) -> tuple[np.ndarray, Kappa]:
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
    phi_.2^#. Measured on the paper's problem (eps = 0.1, 120 cycles): the plans of an even split 60 + 60
    (0.006 rad off) and of 40 + 80 (0.12 rad) stall, that of 20 + 100 converges (~1e-12 rad), with the hinges
    still within 0.3 rad of phi_.2^# at the switch.
    """
    if given is not None:
        return max(1, min(int(given), cycles - 1))
    return max(1, cycles // 6)
