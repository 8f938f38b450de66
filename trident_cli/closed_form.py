"""Simulation of Case 2 under a fixed gait from the closed-form one-cycle maps (two links per branch).

In Case 2 the roots return after every cycle, each hinge's one-cycle map is the Mobius map M_i of
tan(phi_i2 / 2) and the body moves by the fixed SE(2) element g every cycle (:mod:`trident_cli.maps`).
So after k cycles the hinge vector is M_i^k (sin, cos)(phi_i2(0) / 2) and the pose is W_0 g^k; within a
cycle, at phase tau, the hinge vector is Y_i(tau) times the cycle's start vector and the pose is
W_k g(tau), with Y_i(tau), g(tau) the one-cycle fundamental solution, integrated once.  The cost is one
integration per gait plus a few operations per sample, whatever the number of cycles.

The hinge angles are continuous, as :func:`trident_cli.simulate.simulate` reports them: each cycle's
increment is the wrapped one plus the integer number of turns, which is constant on each of the (at
most two) arcs of starts separated by the points where M_i's wrapped increment jumps (F(x) = x + pi:
a quadratic), and is found once per gait by following the angle through the cycle.  Within a cycle,
samples are unwrapped from the previous one (they lie on step ends of the integration, never farther
apart than a step).

Singularity: the margin depends on phi_.1 alone, so it is settled once, over the loop.  A loop reaching
``threshold`` stops the run in its first cycle at the first time the margin falls to the threshold (or
the proximal determinant changes sign), with status "singular", everything up to there kept, as
``simulate()`` does.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from . import maps
from .gait import Gait
from .geometry import Geometry
from .simulate import DEFAULT_THRESHOLD, SimulationResult


def _par(geom: Geometry, xi0: np.ndarray, gait: Gait, threshold: float) -> np.ndarray:
    k = maps._k()
    par = np.zeros(k.N_PAR + 3)
    par[0:3] = xi0[0:3]
    par[3:6] = gait.K1
    par[6:9] = gait.K2
    par[9:17] = (gait.epsilon, gait.omega, geom.body_radius, geom.link_length, geom.wheel_offset, threshold,
                 maps.CYCLE_TOL, maps.PARABOLIC_TOL)
    par[17:20] = xi0[3:6]
    par[k.P_TH0] = xi0[8]
    par[k.N_PAR : k.N_PAR + 3] = xi0[6:9]
    return par


def simulate_closed(geom: Geometry, xi0, gait: Gait, cycles: int, *, samples_per_cycle: int = 32,
                    threshold: float = DEFAULT_THRESHOLD, t0: float = 0.0) -> SimulationResult:
    """Case 2 (u = root rates), one gait for ``cycles`` cycles, from the closed-form maps.

    Returns the :class:`~trident_cli.simulate.SimulationResult` of ``simulate(geom, xi0, gait, cycles, 2,
    samples_per_cycle=...)``: ``samples_per_cycle`` samples per cycle at equal phases (the last on the
    cycle's end), the Poincare samples xi(kT), status "ok" or "singular".  ``steps_per_cycle`` reports
    the integration's step count (the samples' grid).  Raises
    :class:`~trident_cli.maps.MapsUnavailable` for N != 2 and
    :class:`~trident_cli.kinematics.SingularPostureError` for a start at or below ``threshold``.
    """
    maps._require_two_links(geom)
    xi0 = np.ascontiguousarray(np.asarray(xi0, dtype=float).reshape(-1))
    if xi0.size != geom.n_state or not np.all(np.isfinite(xi0)):
        raise ValueError(f"xi0 must be {geom.n_state} finite numbers, got shape {xi0.shape}")
    S, K = int(samples_per_cycle), int(cycles)
    if S < 1 or K < 0:
        raise ValueError(f"need samples_per_cycle >= 1 and cycles >= 0, got {samples_per_cycle}, {cycles}")
    k = maps._k()
    tic = time.perf_counter()
    Tt, X, U, P = np.empty(K * S + 1), np.empty((K * S + 1, 9)), np.empty((K * S + 1, 3)), np.empty((K + 1, 9))
    info = np.empty(k.N_SCAL + 1)
    k.closed_run(_par(geom, xi0, gait, threshold), S, K, float(t0), Tt, X, U, P, info)
    t_int = time.perf_counter() - tic
    status = int(info[0])
    if status == k.ST_SINGULAR:
        return _singular(geom, xi0, gait, K, S, threshold, t0, t_int)
    if status == k.ST_UNRESOLVED:
        raise maps.MapsUnavailable(f"the root loop passes so near a singular posture (margin {info[1]:.3e}) that "
                                   "the maps are not resolved; use trident_cli.simulate.simulate")
    if status != k.ST_OK:
        raise ValueError("invalid gait or geometry (non-finite or non-positive numbers)")
    msg = f"completed {K} cycles (closed form)"
    m_end = float(k.prox_margin(X[-1, :3], geom.body_radius, geom.wheel_offset, k.BETA)[1])
    return SimulationResult(Tt, X, U, P, K, "ok", msg, X[-1].copy(), float(Tt[-1]), 2, int(info[k.N_SCAL]), m_end,
                            t_int)


def _first_hit(geom: Geometry, xi0: np.ndarray, gait: Gait, threshold: float) -> float:
    """First cycle-local time the margin falls to ``threshold`` or the proximal determinant changes sign,
    on a grid of 1441 phases refined by bisection (the roots follow Gait.integral exactly)."""
    k = maps._k()
    rb, d = geom.body_radius, geom.wheel_offset

    def bad(t: float, sign0: float) -> bool:
        det, m = k.prox_margin(xi0[:3] + gait.integral(t), rb, d, k.BETA)
        return bool(np.sign(det) != sign0 or m <= threshold)

    sign0 = np.sign(k.prox_margin(xi0[:3], rb, d, k.BETA)[0])
    grid = np.linspace(0.0, gait.period, 1441)
    for a, b in itertools.pairwise(grid):
        if bad(b, sign0):
            for _ in range(60):
                m = 0.5 * (a + b)
                a, b = (a, m) if bad(m, sign0) else (m, b)
            return float(b)
    return float(gait.period)  # pragma: no cover  (the loop was found singular)


def _singular(geom, xi0, gait, K, S, threshold, t0, t_int) -> SimulationResult:
    """The run stops in its first cycle at the first hit: the samples before it and the state there."""
    from .kinematics import SingularPostureError, explain_singularity

    k = maps._k()
    if k.prox_margin(xi0[:3], geom.body_radius, geom.wheel_offset, k.BETA)[1] <= threshold:
        raise SingularPostureError(explain_singularity(geom, xi0[: geom.n_shape]).message)
    hit = _first_hit(geom, xi0, gait, threshold)
    T = gait.period
    taus = [j * T / S for j in range(S + 1) if j * T / S < hit] + [hit]
    xs = np.array([_state_at(geom, xi0, gait, tau) for tau in taus])
    us = gait.input(np.array(taus))
    xi_end = xs[-1]
    m_end = float(k.prox_margin(xi_end[:3], geom.body_radius, geom.wheel_offset, k.BETA)[1])
    msg = (f"stopped at t = {t0 + hit:.6g} during cycle 1 of {K}: singularity margin {m_end:.3e} "
           f"(threshold {threshold:.1e}). " + explain_singularity(geom, xi_end[: geom.n_shape]).message)
    return SimulationResult(t0 + np.array(taus), xs, us, xi0[None].copy(), 0, "singular", msg, xi_end.copy(),
                            float(t0 + hit), 2, 0, m_end, t_int)


def _state_at(geom: Geometry, xi0: np.ndarray, gait: Gait, tau: float, steps: int = 64) -> np.ndarray:
    """xi(tau) within the first cycle, from the fundamental solution over [0, tau]."""
    k = maps._k()
    if tau == 0.0:
        return xi0.copy()
    Ys, poses = np.empty((steps + 1, 3, 2, 2)), np.empty((steps + 1, 3))
    scratch = [np.empty(steps * k.GL_STAGES) for _ in range(3)]
    k.case2_integrate(xi0[:3], gait.K1, gait.K2, gait.epsilon, gait.omega, geom.body_radius, geom.link_length,
                      geom.wheel_offset, k.BETA, k.GL_C, k.GL_A, k.GL_B, steps, Ys, poses, *scratch, float(tau))
    out = np.empty(9)
    out[:3] = xi0[:3] + gait.integral(tau)
    for b in range(3):
        # the continuous lift of the angle through the steps (phi = 2 atan2(y1, y2), so dphi = -2 d arg y)
        tot = k._lift_vector(Ys, b, np.sin(xi0[3 + b] / 2), np.cos(xi0[3 + b] / 2), 1.0, 0.0, 0.0, 1.0)
        out[3 + b] = xi0[3 + b] - 2.0 * tot
    c, s = np.cos(xi0[8]), np.sin(xi0[8])
    g = poses[steps]
    out[6:] = [xi0[6] + c * g[0] - s * g[1], xi0[7] + s * g[0] + c * g[1], xi0[8] + g[2]]
    return out
