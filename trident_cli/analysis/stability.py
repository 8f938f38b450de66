"""Limit-cycle analysis of the undriven hinges: first-order approximate equilibria and their stability
(eq. (19)-(22), (25), (29)), and the exact periodic orbit with its Floquet multipliers.

First order.  Under a gait the hinges change per cycle by ``Delta phi_.2 = pi eps^2 [g_bar1, g_bar2]^{phi_.2}``
(eq. (25) in Case 2, (29) in Case 1).  Hinge i's row depends on phi_.1 and phi_i2 alone (each branch's
joints are driven by the body twist, which in Case 2 depends on phi_.1 only), so at fixed phi_.1 the
equation Delta phi_.2 = 0 splits into one scalar equation on the circle per branch.  Each is a
trigonometric polynomial in phi_i2 of low degree, so all its roots, double roots included, are the
roots on the unit circle of one ordinary polynomial (from the FFT of exact samples), polished by
Newton's method.  The linearisation A = I + dDelta/dphi_.2 (eq. (22)) is evaluated by exact
differentiation; its spectral radius gives the verdict ``stable`` (< 1), ``unstable`` (> 1) or
``marginal`` (within 1e-9 of 1, e.g. the double root near -pi of the paper's Fig. 5 gait).

Exact (Case 2).  The root joints return after every cycle, so the hinges have a true Poincare map
P: phi_.2[k] -> phi_.2[k+1] (section at the start of the cycle; the pose drifts, so the orbit is
periodic in the shape only).  Its fixed point is found by Newton's method (shooting) from the
stable first-order equilibrium, with the exact monodromy (the derivative of the discrete flow by
complex-step forward differentiation); the Floquet multipliers are the eigenvalues of its hinge block.
With two links per branch :func:`exact_orbit` takes the orbit from the closed-form maps instead: their
attracting orbit (every orbit is a combination of the branches' Mobius fixed points; nothing to integrate
twice, nothing compiled, no guess), and Newton's method stays the route for N >= 3 and the tests' oracle.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from trident_cli.dynamics.general import flow_derivatives
from trident_cli.model import autodiff as ad
from trident_cli.model import lie
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry, wrap
from trident_cli.model.kinematics import CASE_BASE, CASE_ROOT

#: |rho - 1| at or below this is "marginal".
MARGINAL_TOL = 1e-9
#: A root is reported when |Delta phi_i2| there is below this (times the gait's scale when that exceeds 1).
ROOT_RESIDUAL_TOL = 1e-12
#: Equilibria are searched for up to this many links per branch (N >= 4 is a 3(N-1)-dimensional
#: multistart search, too slow to run by default); beyond it none are reported.
MAX_N_EQUILIBRIA = 3


def verdict(rho: float, tol: float = MARGINAL_TOL) -> str:
    """'stable', 'unstable' or 'marginal' for a spectral radius (or multiplier modulus) rho."""
    if abs(rho - 1.0) <= tol:
        return "marginal"
    return "stable" if rho < 1.0 else "unstable"


def _state(geom: Geometry, phi1: np.ndarray, hinge: np.ndarray, theta0: float) -> list:
    """Component list of xi with the given roots and hinges (hinge entries may be arrays or Duals)."""
    n = geom.n_shape
    comps = [float(a) for a in phi1] + list(hinge)
    if len(comps) != n:
        raise ValueError(f"expected 3 root and {n - 3} hinge angles")
    return comps + [0.0, 0.0, float(theta0)]


def hinge_increment_function(geom: Geometry, phi1: np.ndarray, gait: Gait, case: int, theta0: float = 0.0):
    """The first-order map hinge -> Delta phi_.2 = pi eps^2 [g_bar1, g_bar2]^{phi_.2} (eq. (25), (29)),
    on component lists (floats, arrays or Duals) of the 3N-3 non-root joints."""
    br = lie.area_bracket(geom, gait.K1, gait.K2, case)
    scale = np.pi * gait.epsilon**2
    n = geom.n_shape

    def delta(hinge: list) -> list:
        out = br(_state(geom, phi1, hinge, theta0))
        return [scale * o for o in out[3:n]]

    return delta


@dataclass(frozen=True)
class Equilibrium:
    """A first-order approximate equilibrium of the hinges (eq. (19)) and its linear stability (eq. (22))."""

    hinge: np.ndarray  #: (3N-3,) angles, wrapped to [-pi, pi)
    eigenvalues: np.ndarray  #: of A = I + dDelta/dphi_.2
    spectral_radius: float
    verdict: str  #: "stable", "unstable" or "marginal"
    residual: float  #: max |Delta phi_.2| at ``hinge``
    multiplicity: tuple[int, ...]  #: per branch, 1 for a simple root, 2 for a double root

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    def as_dict(self) -> dict:
        return {
            "hinge": self.hinge.tolist(),
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
            "verdict": self.verdict,
            "residual": self.residual,
            "multiplicity": list(self.multiplicity),
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
        }


def _branch_samples(delta, n_samples: int) -> np.ndarray:
    """(3, n_samples) samples of each branch's Delta phi_i2 on a uniform grid (N = 2)."""
    grid = 2.0 * np.pi * np.arange(n_samples) / n_samples
    vals = delta([grid, grid, grid])  # branches are decoupled: one batch serves all three
    return np.array([np.asarray(v, dtype=float) * np.ones(n_samples) for v in vals])


def _trig_roots(samples: np.ndarray, scale: float) -> list[tuple[float, int]]:
    """All roots on the circle of the trigonometric polynomial sampled uniformly in ``samples``.

    Returns (angle, multiplicity) pairs, polished to machine precision on the Fourier series.
    """
    M = samples.size
    c = np.fft.fft(samples) / M
    D = M // 2 - 1
    mags = np.abs(c)
    cut = 1e-13 * max(mags.max(), scale)
    deg = max([k for k in range(1, D + 1) if mags[k] > cut or mags[-k] > cut], default=0)
    if max(mags[D], mags[-D]) > 1e-10 * max(mags.max(), 1e-300):
        raise RuntimeError("hinge increment is not a low-degree trigonometric polynomial; raise n_samples")
    ks = np.arange(-deg, deg + 1)
    coef = np.array([c[k % M] for k in ks])  # f = sum coef_k e^{i k t}

    def f(t: float, der: int = 0) -> float:
        return float(np.real(np.sum(coef * (1j * ks) ** der * np.exp(1j * ks * t))))

    if deg == 0:
        return []
    # z^deg f(t) = sum coef_k z^(k+deg), a polynomial of degree 2 deg in z = e^{it}
    roots = np.roots(coef[::-1])
    cand = [float(np.angle(z)) for z in roots if abs(abs(z) - 1.0) < 1e-4]
    found: list[tuple[float, int]] = []
    fscale = max(np.sum(np.abs(coef)), 1e-300)
    for t in cand:
        # Newton on f for a simple root, on f' for a double one (where f' vanishes too)
        for _ in range(50):
            d1 = f(t, 1)
            d2 = f(t, 2)
            if abs(d1) > 1e-6 * fscale:
                step = f(t) / d1
            elif abs(d2) > 0:
                step = d1 / d2
            else:
                break
            t -= step
            if abs(step) < 1e-15:
                break
        t = float(wrap(t))
        if abs(f(t)) > 1e-10 * fscale:
            continue
        mult = 1 if abs(f(t, 1)) > 1e-7 * fscale else 2
        if all(abs(wrap(t - s)) > 1e-7 for s, _ in found):
            found.append((t, mult))
    return sorted(found)


def first_order_equilibria(
    geom: Geometry,
    phi1: np.ndarray,
    gait: Gait,
    case: int,
    theta0: float = 0.0,
    *,
    n_samples: int = 64,
    residual_tol: float = ROOT_RESIDUAL_TOL,
) -> list[Equilibrium]:
    """All first-order approximate equilibria phi_.2* of the hinges at root posture ``phi1`` (eq. (19), (25), (29)).

    For N = 2 every root of each branch's scalar equation is found (double roots included) and the
    equilibria are all combinations over the branches: in Case 2 from the maps' closed form
    (:func:`_case2_equilibria`), in Case 1 from exact samples (FFT, then Newton).  For N >= 3 each branch's
    (N-1)-dimensional equation is solved by Newton's method from a grid of starts (complete in practice, not proven).
    Each equilibrium carries the eigenvalues and spectral radius of A = I + dDelta/dphi_.2 and its verdict.
    Roots whose residual is not below ``residual_tol`` are dropped.
    """
    phi1 = np.asarray(phi1, dtype=float)
    if geom.N == 1 or geom.N > MAX_N_EQUILIBRIA:
        return []
    # the size of Delta: pi eps^2 |K1| |K2| (tolerances follow it, so that the roots do not depend on eps)
    scale = np.pi * gait.epsilon**2 * (np.linalg.norm(gait.K1) * np.linalg.norm(gait.K2) + 1e-300)
    if geom.N == 2 and case == CASE_ROOT:
        return _case2_equilibria(geom, phi1, gait, scale, residual_tol)
    delta = hinge_increment_function(geom, phi1, gait, case, theta0)
    if geom.N == 2:
        samples = _branch_samples(delta, n_samples)
        per_branch = [_trig_roots(samples[i], scale) for i in range(3)]
    else:
        per_branch = _multistart_branch_roots(geom, delta)
    out = []
    for combo in itertools.product(*per_branch):
        hinge = np.array([c[0] for c in combo]) if geom.N == 2 else _assemble(geom, [c[0] for c in combo])
        res = float(np.max(np.abs(np.array(delta(list(hinge)), dtype=float))))
        if not res < residual_tol * max(1.0, scale):
            continue
        J = ad.jacobian(delta, hinge)
        out.append(_equilibrium(combo, hinge, np.linalg.eigvals(np.eye(hinge.size) + J), res, scale))
    return out


def _equilibrium(combo, hinge: np.ndarray, eig: np.ndarray, res: float, scale: float) -> Equilibrium:
    """One root of the first-order map, ``combo`` its per-branch roots (angle, multiplicity, ...), with its
    eigenvalues of I + dDelta/dphi_.2 and verdict."""
    rho = float(np.max(np.abs(eig)))
    # a double root is marginal whatever the rounding; otherwise |rho - 1| <= 1e-9 is, except for tiny
    # gaits, where rho - 1 (proportional to the gait's scale) is below 1e-9 for every root
    v = "marginal" if any(c[1] > 1 for c in combo) else verdict(rho, min(MARGINAL_TOL, 1e-6 * scale))
    return Equilibrium(
        hinge=wrap(hinge),
        eigenvalues=eig,
        spectral_radius=rho,
        verdict=v,
        residual=res,
        multiplicity=tuple(int(c[1]) for c in combo),
    )


def _case2_equilibria(geom: Geometry, phi1: np.ndarray, gait: Gait, scale: float, residual_tol: float) -> list:
    """N = 2, Case 2: the equilibria from the closed-form first order of the maps
    (:func:`trident_cli.maps.joint_maps.first_order_branches`): each branch's Delta phi_i2 = A + B cos + C sin
    has its roots in closed form, and A = I + dDelta/dphi_.2 is diagonal (the hinges decouple)."""
    from trident_cli.maps.joint_maps import first_order_branches

    coef, per_branch = first_order_branches(geom, phi1, gait)
    out = []
    for combo in itertools.product(*per_branch):
        hinge = np.array([c[0] for c in combo])
        res = float(np.max(np.abs(coef[:, 0] + coef[:, 1] * np.cos(hinge) + coef[:, 2] * np.sin(hinge))))
        if not res < residual_tol * max(1.0, scale):
            continue
        out.append(_equilibrium(combo, hinge, 1.0 + np.array([c[2] for c in combo]), res, scale))
    return out


def _assemble(geom: Geometry, branch_vectors: list[np.ndarray]) -> np.ndarray:
    """Interleave per-branch hinge vectors (N-1,) into the joint-by-joint order phi_12 phi_22 phi_32 phi_13 ..."""
    m = geom.N - 1
    return np.array([branch_vectors[i][j] for j in range(m) for i in range(3)])


def _multistart_branch_roots(geom: Geometry, delta) -> list[list[tuple[np.ndarray, int]]]:
    m = geom.N - 1
    grid = np.linspace(-np.pi, np.pi, 6, endpoint=False)
    starts = np.array(list(itertools.product(grid, repeat=m)))
    per_branch: list[list[tuple[np.ndarray, int]]] = [[], [], []]
    for x0 in starts:
        # the same start for all branches: they are decoupled, so one Newton run solves all three
        hinge = np.array([x0[j] for j in range(m) for _ in range(3)])
        best = np.inf
        stall = 0
        for _ in range(40):
            F = np.array(delta(list(hinge)), dtype=float)
            f = float(np.max(np.abs(F)))
            stall = stall + 1 if f >= 0.5 * best else 0
            best = min(best, f)
            if stall >= 5 or f < 1e-15:
                break  # not converging from this start (or converged)
            J = ad.jacobian(delta, hinge)
            try:
                step = np.linalg.solve(J, F)
            except np.linalg.LinAlgError:
                break
            hinge = hinge - step
            if np.max(np.abs(step)) < 1e-14:
                break
        F = np.array(delta(list(hinge)), dtype=float)
        for i in range(3):
            idx = [3 * j + i for j in range(m)]
            if np.max(np.abs(F[idx])) < 1e-12:
                v = wrap(hinge[idx])
                if all(np.max(np.abs(wrap(v - w))) > 1e-7 for w, _ in per_branch[i]):
                    per_branch[i].append((v, 1))
    return per_branch


def nearest_stable(equilibria: list[Equilibrium], hinge: np.ndarray) -> Equilibrium | None:
    """The stable equilibrium nearest (on the torus) to ``hinge``, or None."""
    stable = [e for e in equilibria if e.stable]
    if not stable:
        return None
    return min(stable, key=lambda e: float(np.linalg.norm(wrap(e.hinge - np.asarray(hinge)))))


# ---------------------------------------------------------------------------------------------
# Exact analysis


def cycle_map(
    geom: Geometry,
    xi0: np.ndarray,
    gait: Gait,
    case: int = CASE_ROOT,
    steps: int | None = None,
    directions: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One cycle of the exact flow from ``xi0`` and its derivative (the monodromy) along ``directions``.

    ``directions`` (n, m), default the identity (the full n x n monodromy matrix).  Returns
    (xi(T) (n,), D xi(T) / D xi0 . directions (n, m)).
    """
    from trident_cli.dynamics.general import choose_steps

    xi0 = np.asarray(xi0, dtype=float)
    if steps is None:
        steps = choose_steps(geom, xi0, gait, case)
    V = np.eye(geom.n_state) if directions is None else np.asarray(directions, dtype=float)
    return flow_derivatives(geom, xi0, gait, case, steps, V)


@dataclass(frozen=True)
class PeriodicOrbit:
    """The exact periodic orbit of the hinges (Case 2) and its Floquet multipliers."""

    converged: bool
    hinge: np.ndarray  #: (3N-3,) fixed point of the hinge Poincare map, wrapped
    multipliers: np.ndarray  #: eigenvalues of the hinge block of the monodromy matrix
    monodromy: np.ndarray  #: (3N-3, 3N-3) that block
    residual: float  #: max |P(hinge) - hinge|
    iterations: int
    displacement_per_cycle: np.ndarray  #: (3,) [dx, dy, dtheta0] of one cycle on the orbit, from pose 0
    message: str

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.multipliers))) if self.multipliers.size else float("nan")

    def as_dict(self) -> dict:
        return {
            "hinge": self.hinge.tolist(),
            "multipliers": [[float(z.real), float(z.imag)] for z in self.multipliers],
            "multipliers_abs": [float(abs(z)) for z in self.multipliers],
            "spectral_radius": self.spectral_radius,
            "residual": self.residual,
            "iterations": self.iterations,
            "displacement_per_cycle": self.displacement_per_cycle.tolist(),
            "converged": self.converged,
            "message": self.message,
        }


def hinge_poincare_map(
    geom: Geometry, phi1: np.ndarray, hinge: np.ndarray, gait: Gait, steps: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact Poincare map of the hinges in Case 2 and its Jacobian.

    Starts a cycle at roots ``phi1``, hinges ``hinge``, pose 0 (the body-frame dynamics do not
    depend on the pose).  Returns (hinge after one cycle, its Jacobian (3N-3, 3N-3), the full end state).
    """
    n = geom.n_shape
    xi0 = np.concatenate([np.asarray(phi1, dtype=float), np.asarray(hinge, dtype=float), np.zeros(3)])
    V = np.zeros((geom.n_state, n - 3))
    V[3:n, :] = np.eye(n - 3)
    x, J = cycle_map(geom, xi0, gait, CASE_ROOT, steps, V)
    return x[3:n], J[3:n], x


def exact_periodic_orbit(
    geom: Geometry,
    phi1: np.ndarray,
    gait: Gait,
    hinge_guess: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 30,
    steps: int | None = None,
) -> PeriodicOrbit:
    """Fixed point of the exact hinge Poincare map (Case 2) by Newton's method from ``hinge_guess``.

    Converged when the Newton step and the residual |P(h) - h| are both below ``tol``.  The step
    count is chosen once from the guess (see :func:`trident_cli.dynamics.general.choose_steps`).
    """
    from trident_cli.dynamics.general import choose_steps

    if geom.N < 2:
        return PeriodicOrbit(
            converged=False,
            hinge=np.zeros(0),
            multipliers=np.zeros(0, complex),
            monodromy=np.zeros((0, 0)),
            residual=float("nan"),
            iterations=0,
            displacement_per_cycle=np.zeros(3),
            message="no hinges (one link per branch)",
        )
    phi1 = np.asarray(phi1, dtype=float)
    h = np.asarray(hinge_guess, dtype=float).copy()
    m = h.size
    if steps is None:
        steps = choose_steps(geom, np.concatenate([phi1, h, np.zeros(3)]), gait, CASE_ROOT)
    converged = False
    it = 0
    res = float("inf")
    while it < max_iter:
        it += 1
        P, J, _ = hinge_poincare_map(geom, phi1, h, gait, steps)
        F = P - h
        res = float(np.max(np.abs(F)))
        if not np.all(np.isfinite(F)):
            break
        try:
            step = np.linalg.solve(J - np.eye(m), F)
        except np.linalg.LinAlgError:
            break
        h = h - step
        if np.max(np.abs(step)) < tol and res < tol:
            converged = True
            break
        if np.max(np.abs(step)) < tol * 1e-2:
            break
    P, J, x = hinge_poincare_map(geom, phi1, h, gait, steps)
    res = float(np.max(np.abs(P - h)))
    converged = converged or res < tol
    mult = np.linalg.eigvals(J)
    msg = (
        f"Newton converged in {it} iterations, residual {res:.1e}"
        if converged
        else f"Newton did not converge in {it} iterations (residual {res:.1e})"
    )
    return PeriodicOrbit(
        converged=converged,
        hinge=wrap(h),
        multipliers=mult,
        monodromy=J,
        residual=res,
        iterations=it,
        displacement_per_cycle=x[geom.n_shape :],
        message=msg,
    )


@dataclass(frozen=True)
class OrbitSearch:
    """The exact periodic orbit of the Case-2 hinges as :func:`exact_orbit` found it, or why there is none."""

    orbit: PeriodicOrbit | None
    reason: str | None  #: why ``orbit`` is None (None when there is one)
    #: first order predicts an orbit (a stable equilibrium near the start) that the exact route did not find
    failed: bool = False


def exact_orbit(
    geom: Geometry,
    start: np.ndarray,
    gait: Gait,
    equilibria: list[Equilibrium],
    *,
    maps_result=None,
    threshold: float = 0.0,
) -> OrbitSearch:
    """The exact periodic orbit of the Case-2 hinges for cycles that start at ``start`` (n_state,): one route
    per robot.

    Two links per branch: the closed-form maps' attracting orbit (:func:`attracting_orbit`; ``maps_result`` is
    their :class:`~trident_cli.maps.joint_maps.GaitMaps` at ``start``, computed with ``threshold`` when not
    given).  Three links: Newton shooting (:func:`exact_periodic_orbit`) from the stable first-order
    equilibrium of ``equilibria`` nearest the start's hinges.  One link, or more than
    :data:`MAX_N_EQUILIBRIA`: none."""
    start = np.asarray(start, dtype=float)
    if geom.N < 2:
        return OrbitSearch(orbit=None, reason="no hinges (one link per branch)")
    if geom.N == 2:
        if maps_result is None:
            from trident_cli.maps import joint_maps as maps

            maps_result = maps.gait_maps(geom, start, gait, CASE_ROOT, threshold=threshold)
        orbit = attracting_orbit(maps_result)
        if orbit is not None:
            return OrbitSearch(orbit=orbit, reason=None)
        expected = nearest_stable(equilibria, start[3 : geom.n_shape]) is not None
        return OrbitSearch(orbit=None, reason=_no_attractor_reason(maps_result), failed=expected)
    if geom.N > MAX_N_EQUILIBRIA:
        return OrbitSearch(
            orbit=None,
            reason=f"first-order equilibria (the exact orbit's starting point) are searched for N <= "
            f"{MAX_N_EQUILIBRIA} only",
        )
    near = nearest_stable(equilibria, start[3 : geom.n_shape])
    if near is None:
        return OrbitSearch(orbit=None, reason="no stable first-order equilibrium to start Newton's method from")
    orbit = exact_periodic_orbit(geom, start[:3], gait, near.hinge)
    if not orbit.converged:
        return OrbitSearch(orbit=None, reason=orbit.message, failed=True)
    return OrbitSearch(orbit=orbit, reason=None)


def _no_attractor_reason(a) -> str:
    """Why the closed-form maps ``a`` give no attracting orbit: no maps (their status), or a branch whose hinge
    map attracts nothing (parabolic, elliptic or the identity)."""
    if a.status != "ok":
        return a.message
    which = [f"branch {b + 1}'s is {m.cls}" for b, m in enumerate(a.branch_maps) if m.cls != "hyperbolic"]
    return "no attracting exact orbit: of the hinges' one-cycle maps, " + ", ".join(which)


def attracting_orbit(a) -> PeriodicOrbit | None:
    """The attracting orbit of the closed-form maps ``a`` (a :class:`~trident_cli.maps.joint_maps.GaitMaps`,
    Case 2: every branch's map hyperbolic, the combination of their attractors, row 0 of ``cycle_hinges``) as a
    :class:`PeriodicOrbit`, or None when there is none."""
    if a.status != "ok" or not a.attracting:
        return None
    return _maps_orbit(a, 0)


def maps_periodic_orbit(
    geom: Geometry, phi1: np.ndarray, gait: Gait, hinge_guess: np.ndarray, *, threshold: float = 0.0
) -> PeriodicOrbit | None:
    """The exact orbit of the closed-form maps (:mod:`trident_cli.maps.joint_maps`) nearest ``hinge_guess`` (on the
    torus; Newton from the guess converges to it), as a :class:`PeriodicOrbit` (see :func:`_maps_orbit`): the
    tests hold it to Newton's.  None when there are no maps or no orbit."""
    from trident_cli.maps import joint_maps as maps

    xi0 = np.concatenate([np.asarray(phi1, dtype=float), np.zeros(6)])
    try:
        a = maps.gait_maps(geom, xi0, gait, CASE_ROOT, threshold=threshold)
    except maps.MapsUnavailable:
        return None
    if a.status != "ok" or a.cycle_hinges.shape[0] == 0:
        return None
    guess = np.asarray(hinge_guess, dtype=float)
    i = int(np.argmin([np.linalg.norm(wrap(h - guess)) for h in a.cycle_hinges]))
    return _maps_orbit(a, i)


def _maps_orbit(a, i: int) -> PeriodicOrbit:
    """Orbit ``i`` of the closed-form maps ``a`` as a :class:`PeriodicOrbit`: the multipliers are the maps'
    derivatives at their fixed points (real: the hinges decouple), the monodromy their diagonal, the residual
    |P(h) - h| of the maps themselves, ``iterations`` 0."""
    h, mu = a.cycle_hinges[i].copy(), a.cycle_multipliers[i].copy()
    after = np.array([m.apply(h[b])[()] for b, m in enumerate(a.branch_maps)])
    res = float(np.max(np.abs(wrap(after - h))))
    # from pose 0, as Newton's end state: the body-frame SE(2) step (the world step turns with the start's heading)
    body = np.array([a.pose_step[0, 2], a.pose_step[1, 2], a.displacement_per_cycle[2]], dtype=float)
    return PeriodicOrbit(
        converged=True,
        hinge=wrap(h),
        multipliers=mu.astype(complex),
        monodromy=np.diag(mu),
        residual=res,
        iterations=0,
        displacement_per_cycle=body,
        message=f"from the closed-form maps (orbit {i + 1} of {a.cycle_hinges.shape[0]}), residual {res:.1e}",
    )


def exact_unavailable_reason(case: int) -> str | None:
    """Why the exact periodic orbit is not defined for a case, or None when it is."""
    if case == CASE_BASE:
        return (
            "Case 1 (u = base velocity): the root joints are not periodic (they drift every cycle: that is how "
            "the gait reshapes the robot), so the hinges have no exact periodic orbit to compute"
        )
    return None


#: Hinge angles beyond this (rad) count as folded: the links lie back along each other.
FOLDED = 2.8


def hinge_warnings(eqs: list[Equilibrium], hinge0: np.ndarray) -> list[str]:
    """Warnings about where the hinges are expected to settle."""
    near = nearest_stable(eqs, hinge0)
    if near is not None and np.any(np.abs(near.hinge) > FOLDED):
        return [
            f"the stable hinge equilibrium nearest the start, {np.round(near.hinge, 3).tolist()}, is folded "
            "(links back onto each other): the hinges are expected to fold up"
        ]
    return []
