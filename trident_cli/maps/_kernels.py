"""Compiled (numba) kernels of the closed-form one-cycle maps (two links per branch): the entry points.

Nothing here is public API: :mod:`trident_cli.maps.joint_maps` wraps them and documents the mathematics, and
:mod:`trident_cli.core.compile_notice` announces the first compilation of this module (it loads the rest).
One gait's analysis (:func:`case2_flat`) and a closed-form run (:func:`closed_run`) are defined here; the
batches come from :mod:`trident_cli.maps._batch` (Case 2) and :mod:`trident_cli.maps._case1`.  Inputs and
outputs are flat vectors with the named layouts of :mod:`trident_cli.maps._layout`.

The work, by module: ``_posture`` (the proximal block, the roots' loop, its margin), ``_classify`` (a
one-cycle Mobius matrix's class, fixed points, multipliers, rotation number), ``_first_order`` (eq. (19)-(25)),
``_case2`` (Gauss-Legendre collocation, the step ladder, one gait), ``_fold`` (the fold along an orbit),
``_batch``, ``_case1`` (DOP853, Case 1).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.maps._batch import case2_batch
from trident_cli.maps._case1 import case1_batch, case1_point
from trident_cli.maps._case2 import case2_integrate, case2_point_work, point_buffers
from trident_cli.maps._classify import lift_vector, vector_angle, wrap
from trident_cli.maps._first_order import first_order_pick, first_order_roots
from trident_cli.maps._fold import fold_min_along, fold_propagators
from trident_cli.maps._layout import (
    CLASS_HYPERBOLIC,
    CLASS_PARABOLIC,
    GL_B,
    N_OUT,
    N_SCAL,
    O_ABC,
    O_CLS,
    O_CYC_H,
    O_CYC_MU,
    O_DISP,
    O_EPS,
    O_FDMIN,
    O_FOP,
    O_FOR,
    O_FOS,
    O_FP,
    O_MULT,
    O_NCYC,
    O_NFO,
    O_POSE,
    O_RHO,
    O_SCAL,
    O_SE2,
    P_EPS,
    P_H0,
    P_K1,
    P_K2,
    P_OM,
    P_PHI1,
    P_POSE0,
    P_TH0,
    SCAL_STATUS,
    SCAL_STEPS,
    ST_OK,
)
from trident_cli.maps._posture import gait_roots

__all__ = ["case1_batch", "case1_point", "case2_batch", "case2_flat", "closed_run"]

# ---------------------------------------------------------------------------------------------
# one gait: everything in one compiled call, two arguments (numba's per-argument unboxing is a large
# part of a small call's cost)


@njit(cache=True, error_model="numpy")
def _first_order_fields(par, out):
    """First order: the roots and slopes per branch, and the stable equilibrium nearest the exact attractor
    when every branch has one, else nearest the start's hinges."""
    eps = par[P_EPS]
    out[O_EPS] = eps
    scale = np.pi * eps * eps
    abc = out[O_ABC : O_ABC + 9].reshape((3, 3)).copy()
    roots = np.empty(2)
    slopes = np.empty(2)
    for b in range(3):
        out[O_NFO + b] = first_order_roots(
            scale * abc[b, 0], scale * abc[b, 1], scale * abc[b, 2], 1.0, 1e-9, roots, slopes
        )
        for r in range(2):
            out[O_FOR + 2 * b + r] = roots[r]
            out[O_FOS + 2 * b + r] = slopes[r]
    near = np.empty(3)
    all_h = True
    for b in range(3):
        all_h = all_h and out[O_CLS + b] == CLASS_HYPERBOLIC
    for b in range(3):
        near[b] = out[O_FP + 2 * b] if all_h else par[P_H0 + b]
    pick = np.empty(3)
    out[O_RHO] = first_order_pick(abc, eps, par[P_K1 : P_K1 + 3], par[P_K2 : P_K2 + 3], near, pick)
    for b in range(3):
        out[O_FOP + b] = pick[b]


@njit(cache=True, error_model="numpy")
def _orbit_fields(out):
    """Every exact orbit: one per combination of the branches' fixed points (branch 1's slowest)."""
    nfp = np.zeros(3, dtype=np.int64)
    for b in range(3):
        c = out[O_CLS + b]
        nfp[b] = 2 if c == CLASS_HYPERBOLIC else (1 if c == CLASS_PARABOLIC else 0)
    nc = 0
    for i0 in range(nfp[0]):
        for i1 in range(nfp[1]):
            for i2 in range(nfp[2]):
                idx = (i0, i1, i2)
                for b in range(3):
                    out[O_CYC_H + 3 * nc + b] = out[O_FP + 2 * b + idx[b]]
                    out[O_CYC_MU + 3 * nc + b] = out[O_MULT + 2 * b + idx[b]]
                nc += 1
    out[O_NCYC] = nc


@njit(cache=True, error_model="numpy")
def _pose_fields(par, out):
    """The world displacement from the start heading, and the body-frame SE(2) element (row major)."""
    pose = out[O_POSE : O_POSE + 3]
    c0 = np.cos(par[P_TH0])
    s0 = np.sin(par[P_TH0])
    out[O_DISP] = c0 * pose[0] - s0 * pose[1]
    out[O_DISP + 1] = s0 * pose[0] + c0 * pose[1]
    out[O_DISP + 2] = pose[2]
    cg = np.cos(pose[2])
    sg = np.sin(pose[2])
    se2 = (cg, -sg, pose[0], sg, cg, pose[1], 0.0, 0.0, 1.0)
    for q in range(9):
        out[O_SE2 + q] = se2[q]


@njit(cache=True, error_model="numpy")
def case2_flat(par, out):
    """Everything :func:`trident_cli.maps.joint_maps.gait_maps` reports for Case 2, from ``par``
    (:data:`PAR`) into ``out`` (:data:`OUT`): the maps, their classes and fixed points, the pose step, the
    loop margin, the first-order roots and the nearest stable equilibrium, every exact orbit, and the least
    fold distance along the cycle of every fixed point's orbit (O_FDMIN, [branch, fixed point]).  A status
    other than ok leaves NaN everywhere but the scalars (and no orbit)."""
    work, nodes, pwork = point_buffers()
    case2_point_work(par, out, work, nodes, pwork)
    scal = out[O_SCAL : O_SCAL + N_SCAL].copy()
    if scal[SCAL_STATUS] != ST_OK:
        out[:] = np.nan
        out[O_SCAL : O_SCAL + N_SCAL] = scal
        out[O_NCYC] = 0.0
        return
    for q in range(O_FOR, N_OUT):
        out[q] = np.nan  # the fields below (first order, orbits, pose, fold), not yet written
    out[O_RHO] = np.nan
    Yf = fold_propagators(par, int(scal[SCAL_STEPS]), work, nodes, pwork)
    for b in range(3):
        for r in range(2):
            fp = out[O_FP + 2 * b + r]
            if np.isfinite(fp):
                out[O_FDMIN + 2 * b + r] = fold_min_along(Yf, b, fp)
    _first_order_fields(par, out)
    _orbit_fields(out)
    _pose_fields(par, out)


# ---------------------------------------------------------------------------------------------
# closed-form simulation (Case 2, fixed gait)


@njit(cache=True, error_model="numpy")
def _wrap_breaks(al, be, ga, de, out):
    """Angles x where the one-cycle map's wrapped increment F(x) - x jumps, i.e. F(x) = x + pi (mod 2 pi):
    with z = tan(x/2), tan((x + pi)/2) = -1/z, so alpha z^2 + (beta + gamma) z + delta = 0 (homogeneous in
    (sin, cos)(x/2), so that x = pi is not lost).  Returns how many (0 or 2; a double root counts 0)."""
    A = al
    B = be + ga
    C = de
    disc = B * B - 4.0 * A * C
    if not disc > 0.0:
        return 0
    sq = np.sqrt(disc)
    q = -0.5 * (B + (sq if B >= 0.0 else -sq))
    # roots of A y1^2 + B y1 y2 + C y2^2 = 0 as directions (y1, y2): (q, A) and (C, q)
    out[0] = wrap(2.0 * np.arctan2(q, A))
    out[1] = wrap(2.0 * np.arctan2(C, q))
    return 2


@njit(cache=True, error_model="numpy")
def _run_matrices(par, S, work, pwork, nb):
    """The step-end hinge matrices and body-frame poses of the accepted run (``nb`` steps), refined to the
    next multiple of S steps when the samples would not fall on step ends (more steps, smaller error)."""
    if nb % S == 0:
        return work[0][: nb + 1], pwork[0][: nb + 1], nb
    n = S * ((nb + S - 1) // S)
    Ys = np.empty((n + 1, 3, 2, 2))
    poses = np.empty((n + 1, 3))
    case2_integrate(par, n, Ys, poses, np.empty((3, n * GL_B.shape[0])), 2.0 * np.pi / par[P_OM])
    return Ys, poses, n


@njit(cache=True, error_model="numpy")
def _arc_turns(Ys, brk, nbrk, turns):
    """Per branch: where the wrapped one-cycle increment jumps (``brk``, ``nbrk`` of them) and the integer
    turns of the lifted increment on each arc between (``turns``)."""
    n = Ys.shape[0] - 1
    tmp = np.empty(2)
    for b in range(3):
        al = Ys[n, b, 0, 0]
        be = Ys[n, b, 0, 1]
        ga = Ys[n, b, 1, 0]
        de = Ys[n, b, 1, 1]
        nbrk[b] = _wrap_breaks(al, be, ga, de, tmp)
        brk[b, 0] = tmp[0]
        brk[b, 1] = tmp[1]
        for arc in range(2 if nbrk[b] == 2 else 1):
            if nbrk[b] == 2:
                span = (brk[b, 1] - brk[b, 0]) % (2.0 * np.pi)
                x = brk[b, 0] + 0.5 * span if arc == 0 else brk[b, 1] + 0.5 * (2.0 * np.pi - span)
            else:
                x = 0.0
            v0 = np.sin(0.5 * x)
            v1 = np.cos(0.5 * x)
            D = -2.0 * lift_vector(Ys, b, v0, v1, 1.0, 0.0, 0.0, 1.0)
            Fx = vector_angle(al * v0 + be * v1, ga * v0 + de * v1)
            turns[b, arc] = np.round((D - wrap(Fx - x)) / (2.0 * np.pi))


@njit(cache=True, error_model="numpy")
def _root_samples(par, S, T, phi1, uu):
    """Roots and inputs at the phases j T / S of a cycle, j = 0..S (the roots return exactly at j = S)."""
    phi10 = par[P_PHI1 : P_PHI1 + 3]
    tmp3 = np.empty(3)
    tmpu = np.empty(3)
    for j in range(S + 1):
        gait_roots(phi10, par[P_K1 : P_K1 + 3], par[P_K2 : P_K2 + 3], par[P_EPS], par[P_OM], j * T / S, tmp3, tmpu)
        for q in range(3):
            phi1[j, q] = phi10[q] if j == S else tmp3[q]
            uu[j, q] = tmpu[q]


@njit(cache=True, error_model="numpy")
def _start_row(par, t0, uu, Tt, X, U, Pn, v, hinge):
    """The run's first sample (the start state), and each hinge's unit vector and lifted angle."""
    for b in range(3):
        hinge[b] = par[P_H0 + b]
        v[b, 0] = np.sin(0.5 * hinge[b])
        v[b, 1] = np.cos(0.5 * hinge[b])
    for q in range(3):
        X[0, q] = par[P_PHI1 + q]
        X[0, 3 + q] = hinge[q]
        U[0, q] = uu[0, q]
        Pn[0, q] = par[P_PHI1 + q]
        Pn[0, 3 + q] = hinge[q]
        X[0, 6 + q] = par[P_POSE0 + q]
        Pn[0, 6 + q] = par[P_POSE0 + q]
    Tt[0] = t0


@njit(cache=True, error_model="numpy")
def _hinge_sample(Ys, m, b, j, S, row, X, v, hinge, brk, nbrk, turns):
    """Branch b's hinge at sample ``row`` (phase j of S, step end m): within the cycle continuous from the
    previous sample; at the cycle's end the wrapped increment plus the arc's integer turns (exactly the
    lifted increment), and the hinge's unit vector moves on to the next cycle."""
    w0 = Ys[m, b, 0, 0] * v[b, 0] + Ys[m, b, 0, 1] * v[b, 1]
    w1 = Ys[m, b, 1, 0] * v[b, 0] + Ys[m, b, 1, 1] * v[b, 1]
    a_new = vector_angle(w0, w1)
    if j < S:
        X[row, 3 + b] = X[row - 1, 3 + b] + wrap(a_new - X[row - 1, 3 + b])
        return
    xw = wrap(hinge[b])
    arc = 0
    if nbrk[b] == 2:
        span = (brk[b, 1] - brk[b, 0]) % (2.0 * np.pi)
        arc = 0 if (xw - brk[b, 0]) % (2.0 * np.pi) < span else 1
    hinge[b] += wrap(a_new - xw) + 2.0 * np.pi * turns[b, arc]
    X[row, 3 + b] = hinge[b]
    nr = np.sqrt(w0 * w0 + w1 * w1)
    v[b, 0] = w0 / nr
    v[b, 1] = w1 / nr


@njit(cache=True, error_model="numpy")
def closed_run(par, S, K, t0, Tt, X, U, Pn, info):
    """K cycles of Case 2 under one gait from the maps, S samples per cycle (see closed_form.py).

    ``par`` (:data:`RUN_PAR`): :data:`PAR` with the start hinges at P_H0 and the start pose at P_POSE0.
    Writes times ``Tt`` (K S + 1,), states ``X`` (K S + 1, 9), inputs ``U``, Poincare samples ``Pn``
    (K + 1, 9); ``info`` = [status, margin, t_margin, steps, error estimate, samples' steps].  A status
    other than ok writes nothing but ``info``.
    """
    work, nodes, pwork = point_buffers()
    out = np.empty(N_OUT)
    case2_point_work(par, out, work, nodes, pwork)
    for q in range(N_SCAL):
        info[q] = out[O_SCAL + q]
    if out[O_SCAL + SCAL_STATUS] != ST_OK:
        return
    T = 2.0 * np.pi / par[P_OM]
    Ys, poses, n = _run_matrices(par, S, work, pwork, int(out[O_SCAL + SCAL_STEPS]))
    info[N_SCAL] = n
    every = n // S
    brk = np.empty((3, 2))
    nbrk = np.zeros(3, dtype=np.int64)
    turns = np.zeros((3, 2))
    _arc_turns(Ys, brk, nbrk, turns)
    phi1 = np.empty((S + 1, 3))
    uu = np.empty((S + 1, 3))
    _root_samples(par, S, T, phi1, uu)
    v = np.empty((3, 2))
    hinge = np.empty(3)
    _start_row(par, t0, uu, Tt, X, U, Pn, v, hinge)
    x, y, th = X[0, 6], X[0, 7], X[0, 8]
    row = 0
    for k in range(K):
        ct = np.cos(th)
        st = np.sin(th)
        for j in range(1, S + 1):
            row += 1
            m = j * every
            Tt[row] = t0 + k * T + j * T / S
            for q in range(3):
                X[row, q] = phi1[j, q]
                U[row, q] = uu[j, q]
            gx = poses[m, 0]
            gy = poses[m, 1]
            X[row, 6] = x + ct * gx - st * gy
            X[row, 7] = y + st * gx + ct * gy
            X[row, 8] = th + poses[m, 2]
            for b in range(3):
                _hinge_sample(Ys, m, b, j, S, row, X, v, hinge, brk, nbrk, turns)
        x, y, th = X[row, 6], X[row, 7], X[row, 8]
        for q in range(9):
            Pn[k + 1, q] = X[row, q]
