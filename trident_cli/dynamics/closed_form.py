"""Simulation of Case 2 under a fixed gait from the closed-form one-cycle maps (two links per branch).

In Case 2 the roots return after every cycle, each hinge's one-cycle map is the Mobius map M_i of
tan(phi_i2 / 2) and the body moves by the fixed SE(2) element g every cycle (:mod:`trident_cli.maps.joint_maps`).
So after k cycles the hinge vector is M_i^k (sin, cos)(phi_i2(0) / 2) and the pose is W_0 g^k; within a
cycle, at phase tau, the hinge vector is Y_i(tau) times the cycle's start vector and the pose is
W_k g(tau), with Y_i(tau), g(tau) the one-cycle fundamental solution, integrated once.  The cost is one
integration per gait plus a few operations per sample, whatever the number of cycles.

The hinge angles are continuous, as :func:`trident_cli.dynamics.simulate.simulate` reports them: each cycle's
increment is the wrapped one plus the integer number of turns, which is constant on each of the (at
most two) arcs of starts separated by the points where M_i's wrapped increment jumps (F(x) = x + pi:
a quadratic), and is found once per gait by following the angle through the cycle.  Within a cycle,
samples are unwrapped from the previous one (they lie on step ends of the integration, never farther
apart than a step).

Singularity: the margin depends on phi_.1 alone, so it is settled once, over the loop.  A loop reaching
``threshold`` stops the run in its first cycle at the first time the margin falls to the threshold (or
the proximal determinant changes sign), with status "singular", everything up to there kept, as
``simulate()`` does.

Routes: by default everything here runs in numpy (:mod:`trident_cli.maps._numpy`: nothing to compile, the
route of single runs); ``route="compiled"`` runs the numba kernel ``closed_run``, which the tests hold the numpy
route to.  :func:`simulate_span` runs a part of a cycle (the lead-in of a centred gait) from the same
fundamental solutions.
"""

from __future__ import annotations

import time

import numpy as np

from trident_cli.dynamics.result import DEFAULT_THRESHOLD, SimulationResult
from trident_cli.maps import joint_maps as maps
from trident_cli.maps._layout import RUN_PAR
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry


def _mn():
    from trident_cli.maps import _numpy as _maps_numpy

    return _maps_numpy


def _compiled_run(par: np.ndarray, S: int, K: int, t0: float):
    """The compiled kernel's run; its code is loaded (or compiled) by a first call outside the timing."""
    k = maps._k()
    Tt, X, U, P = np.empty(K * S + 1), np.empty((K * S + 1, 9)), np.empty((K * S + 1, 3)), np.empty((K + 1, 9))
    info = np.empty(k.N_SCAL + 1)
    k.closed_run(par, S, 0, float(t0), Tt[:1], X[:1], U[:1], P[:1], info.copy())
    tic = time.perf_counter()
    k.closed_run(par, S, K, float(t0), Tt, X, U, P, info)
    return info, Tt, X, U, P, time.perf_counter() - tic


def _par(geom: Geometry, xi0: np.ndarray, gait: Gait, threshold: float) -> np.ndarray:
    """The run's parameter vector: the maps' layout with the start pose (``RUN_PAR``)."""
    return maps.case2_par(geom, xi0, gait, threshold, RUN_PAR)


def simulate_closed(
    geom: Geometry,
    xi0,
    gait: Gait,
    cycles: int,
    *,
    samples_per_cycle: int = 32,
    threshold: float = DEFAULT_THRESHOLD,
    t0: float = 0.0,
    route: str = "numpy",
) -> SimulationResult:
    """Case 2 (u = root rates), one gait for ``cycles`` cycles, from the closed-form maps.

    Returns the :class:`~trident_cli.dynamics.result.SimulationResult` of ``simulate(geom, xi0, gait, cycles, 2,
    samples_per_cycle=...)``: ``samples_per_cycle`` samples per cycle at equal phases (the last on the
    cycle's end), the Poincare samples xi(kT), status "ok" or "singular".  ``steps_per_cycle`` reports
    the integration's step count (the samples' grid).  Raises
    :class:`~trident_cli.maps.joint_maps.MapsUnavailable` for N != 2 and
    :class:`~trident_cli.model.kinematics.SingularPostureError` for a start at or below ``threshold``.
    ``route``: "numpy" (the default: nothing to compile, see :mod:`trident_cli.maps._numpy`) or "compiled"
    (the numba kernel; the tests hold the two to each other).
    """
    maps._require_two_links(geom)
    xi0 = np.ascontiguousarray(np.asarray(xi0, dtype=float).reshape(-1))
    if xi0.size != geom.n_state or not np.all(np.isfinite(xi0)):
        raise ValueError(f"xi0 must be {geom.n_state} finite numbers, got shape {xi0.shape}")
    S, K = int(samples_per_cycle), int(cycles)
    if S < 1 or K < 0:
        raise ValueError(f"need samples_per_cycle >= 1 and cycles >= 0, got {samples_per_cycle}, {cycles}")
    if route not in maps.ROUTES:
        raise ValueError(f"route must be one of {maps.ROUTES}, got {route!r}")
    k = _mn()
    par = _par(geom, xi0, gait, threshold)
    if route == "numpy":
        tic = time.perf_counter()
        info, Tt, X, U, P = k.closed_run(par, S, K, float(t0))
        t_int = time.perf_counter() - tic
    else:
        info, Tt, X, U, P, t_int = _compiled_run(par, S, K, t0)
    status = int(info[0])
    if status == k.ST_SINGULAR:
        return _singular(geom, xi0, gait, K, S, threshold, t0, t_int)
    if status == k.ST_UNRESOLVED:
        raise maps.MapsUnavailable(
            f"the root loop passes so near a singular posture (margin {info[1]:.3e}) that "
            "the maps are not resolved; use trident_cli.dynamics.simulate.simulate"
        )
    if status != k.ST_OK:
        raise ValueError("invalid gait or geometry (non-finite or non-positive numbers)")
    msg = f"completed {K} cycles (closed form)"
    m_end = float(k.prox_margin(X[-1, :3], geom.body_radius, geom.wheel_offset)[1])
    return SimulationResult(
        t=Tt,
        xi=X,
        u=U,
        poincare=P,
        cycles=K,
        status="ok",
        message=msg,
        xi_end=X[-1].copy(),
        t_end=float(Tt[-1]),
        case=2,
        steps_per_cycle=int(info[k.N_SCAL]),
        margin_end=m_end,
        integrate_s=t_int,
    )


def _first_hit(geom: Geometry, xi0: np.ndarray, gait: Gait, threshold: float, t_end: float | None = None) -> float:
    """First time in [0, t_end] (default the period) the margin falls to ``threshold`` or the proximal
    determinant changes sign, on a grid of 1441 phases refined by bisection (the roots follow Gait.integral
    exactly).  ``t_end`` when there is none."""
    k = _mn()
    rb, d = geom.body_radius, geom.wheel_offset
    t_end = gait.period if t_end is None else float(t_end)
    sign0 = np.sign(k.prox_margin(xi0[:3], rb, d)[0])

    def bad(t) -> np.ndarray:
        det, m = k.prox_margin(xi0[:3] + gait.integral(t), rb, d)
        return (np.sign(det) != sign0) | (m <= threshold)

    grid = np.linspace(0.0, t_end, 1441)
    hits = np.flatnonzero(bad(grid[1:]))
    if hits.size == 0:
        return t_end
    a, b = grid[hits[0]], grid[hits[0] + 1]
    for _ in range(60):
        m = 0.5 * (a + b)
        a, b = (a, m) if bad(np.array(m)) else (m, b)
    return float(b)


def _singular(geom, xi0, gait, K, S, threshold, t0, t_int) -> SimulationResult:
    """The run stops in its first cycle at the first hit: the samples before it and the state there."""
    from trident_cli.model.kinematics import SingularPostureError, explain_singularity

    k = _mn()
    if k.prox_margin(xi0[:3], geom.body_radius, geom.wheel_offset)[1] <= threshold:
        raise SingularPostureError(explain_singularity(geom, xi0[: geom.n_shape]).message)
    hit = _first_hit(geom, xi0, gait, threshold)
    T = gait.period
    taus = [j * T / S for j in range(S + 1) if j * T / S < hit] + [hit]
    xs = np.array([_state_at(geom, xi0, gait, tau) for tau in taus])
    us = gait.input(np.array(taus))
    xi_end = xs[-1]
    m_end = float(k.prox_margin(xi_end[:3], geom.body_radius, geom.wheel_offset)[1])
    msg = (
        f"stopped at t = {t0 + hit:.6g} during cycle 1 of {K}: singularity margin {m_end:.3e} "
        f"(threshold {threshold:.1e}). " + explain_singularity(geom, xi_end[: geom.n_shape]).message
    )
    return SimulationResult(
        t=t0 + np.array(taus),
        xi=xs,
        u=us,
        poincare=xi0[None].copy(),
        cycles=0,
        status="singular",
        message=msg,
        xi_end=xi_end.copy(),
        t_end=float(t0 + hit),
        case=2,
        steps_per_cycle=0,
        margin_end=m_end,
        integrate_s=t_int,
    )


def _state_at(geom: Geometry, xi0: np.ndarray, gait: Gait, tau: float, steps: int = 64) -> np.ndarray:
    """xi(tau) within the first cycle, from the fundamental solution over [0, tau]."""
    return _mn().state_at(_par(geom, xi0, gait, 0.0), tau, steps)


def simulate_span(
    geom: Geometry,
    xi0,
    gait: Gait,
    duration: float,
    *,
    threshold: float = DEFAULT_THRESHOLD,
    t0: float = 0.0,
    tol: float = maps.CYCLE_TOL,
) -> SimulationResult:
    """Case 2 under ``gait`` for ``duration`` (any part of a cycle; e.g. the lead-in of a centred gait,
    :func:`trident_cli.model.gait.lead_in`) from the same fundamental solutions as the cycles: the roots follow
    Gait.integral exactly, the hinges are Mobius images of their start, the pose one SE(2) element.

    The step count comes from the ladder (the first whose end state moves by its error estimate below ``tol``
    when refined); the samples are the step ends.  A margin at or below ``threshold`` on the way stops the
    run there (status "singular"), as :func:`trident_cli.dynamics.general.simulate_input` does.  Raises
    :class:`~trident_cli.maps.joint_maps.MapsUnavailable` for N != 2 or a span the ladder does not resolve, and
    :class:`~trident_cli.model.kinematics.SingularPostureError` for a start at or below ``threshold``.
    """
    from trident_cli.model.kinematics import SingularPostureError, explain_singularity

    maps._require_two_links(geom)
    k = _mn()
    xi0 = np.ascontiguousarray(np.asarray(xi0, dtype=float).reshape(-1))
    rb, d = geom.body_radius, geom.wheel_offset
    if threshold > 0 and k.prox_margin(xi0[:3], rb, d)[1] <= threshold:
        raise SingularPostureError(explain_singularity(geom, xi0[: geom.n_shape]).message)
    tic = time.perf_counter()
    t_end = _first_hit(geom, xi0, gait, threshold, duration) if threshold > 0 else float(duration)
    n, Ys, poses = _span_ladder(geom, xi0, gait, t_end, tol)
    tk = np.linspace(0.0, t_end, n + 1)
    X = np.empty((n + 1, 9))
    X[:, :3] = xi0[:3] + gait.integral(tk)
    for b in range(3):
        v = np.array([np.sin(xi0[3 + b] / 2), np.cos(xi0[3 + b] / 2)])
        w = Ys[:, b] @ v
        ang = np.arctan2(w[:, 0], w[:, 1])  # phi = 2 atan2(y1, y2): dphi = 2 d arg
        X[:, 3 + b] = xi0[3 + b] + 2.0 * np.concatenate([[0.0], np.cumsum(k.wrap(np.diff(ang)))])
    c, s = np.cos(xi0[8]), np.sin(xi0[8])
    X[:, 6] = xi0[6] + c * poses[:, 0] - s * poses[:, 1]
    X[:, 7] = xi0[7] + s * poses[:, 0] + c * poses[:, 1]
    X[:, 8] = xi0[8] + poses[:, 2]
    t_int = time.perf_counter() - tic
    m_end = float(k.prox_margin(X[-1, :3], rb, d)[1])
    if t_end < duration:
        status, msg = "singular", f"stopped at t = {t0 + t_end:.6g}: " + explain_singularity(geom, X[-1, :6]).message
    else:
        status, msg = "ok", "completed"
    # steps_per_cycle 0, as simulate_input reports it: a span is not a cycle (its n steps are the samples)
    return SimulationResult(
        t=t0 + tk,
        xi=X,
        u=gait.input(tk),
        poincare=xi0[None].copy(),
        cycles=0,
        status=status,
        message=msg,
        xi_end=X[-1].copy(),
        t_end=float(t0 + t_end),
        case=2,
        steps_per_cycle=0,
        margin_end=m_end,
        integrate_s=t_int,
    )


def _span_ladder(geom: Geometry, xi0: np.ndarray, gait: Gait, t_end: float, tol: float):
    """(steps, Ys, poses) over [0, t_end]: the first rung of the ladder (from 16 steps) whose estimated error,
    the change against the previous rung over (ratio^12 - 1), is below ``tol``."""
    k = _mn()
    args = (xi0[:3], gait.K1, gait.K2, gait.epsilon, gait.omega, geom.body_radius, geom.link_length, geom.wheel_offset)
    ladder = [m for m in k.STEP_LADDER if m >= 16]
    na = ladder[0]
    Ya, pa, *_ = k.integrate(*args, na, t_end, want_margin=False)
    for nb in ladder[1:]:
        Yb, pb, *_ = k.integrate(*args, nb, t_end, want_margin=False)
        ch = k._change(Ya[-1], pa[-1], Yb[-1], pb[-1])
        if ch / ((nb / na) ** (2 * k.GL_STAGES) - 1.0) <= tol and ch <= 1e-8:
            return nb, Yb, pb
        na, Ya, pa = nb, Yb, pb
    raise maps.MapsUnavailable(
        f"the span of {t_end:.6g} s is not resolved within {na} steps (a loop very near a "
        "singular posture); use trident_cli.dynamics.general.simulate_input"
    )
