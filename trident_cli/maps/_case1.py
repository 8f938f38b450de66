"""Compiled kernels of the maps, Case 1: the roots' and hinges' fundamental matrices over one cycle with the
explicit DOP853 weights (the hinge depends on its root's trajectory nonlinearly, which rules out Case 2's
linear collocation solve), their maps, and many points at once.  A point is read from a
:data:`trident_cli.maps._layout.RUN_PAR` vector (the roots, hinges and pose of xi0, the gait, the geometry,
the tolerances).  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from trident_cli.core import dop853
from trident_cli.maps._case2 import change, unimodular
from trident_cli.maps._classify import classify, lift_vector, wrap
from trident_cli.maps._layout import (
    B_BRANCH_CLASS,
    B_ERROR_ESTIMATE,
    B_FOLD_DISTANCE,
    B_FOLDED,
    B_MULTIPLIERS_ABS,
    B_ROOT_CLASS,
    B_ROOT_ROTATION_NUMBER,
    B_SHAPE_CHANGE_PER_CYCLE,
    B_STATUS,
    B_STEPS_PER_CYCLE,
    BETA,
    C1_LADDER,
    CLASS_HYPERBOLIC,
    CLASS_NONE,
    CLASS_PARABOLIC,
    N_SCAL,
    P_D,
    P_EPS,
    P_H0,
    P_K1,
    P_K2,
    P_L,
    P_OM,
    P_PHI1,
    P_POSE0,
    P_PTOL,
    P_RB,
    P_TH0,
    P_TOL,
    SCAL_ERR,
    SCAL_STATUS,
    SCAL_STEPS,
    ST_INVALID,
    ST_OK,
    ST_UNRESOLVED,
    UNRESOLVED_ERR,
)

#: The DOP853 weights (a, b, c) of :mod:`trident_cli.core.dop853`, as the kernels read them.
TAB_A, TAB_B, TAB_C = (np.ascontiguousarray(x, dtype=float) for x in (dop853.A, dop853.B, dop853.C))


@njit(cache=True, error_model="numpy")
def _case1_rhs(t, y, K1, K2, eps, om, th0, rb, L, d, beta, v0, dy):
    """d/dt of [R_b (4), H_b (4)] for b = 0, 1, 2 (y (24,)): R' = X_root R, H' = X_hinge(phi_1(t)) H.

    The base velocity u(t) (eq. (11), (14)) is world-frame; v = R(theta0(t))^T u_xy is its body-frame
    part, theta0(t) = theta0(0) + eps (K1_3 (cos wt - 1) + K2_3 sin wt).  The root's angle is that of
    R_b v0_b (v0_b = (sin, cos)(phi_b1(0) / 2)).
    """
    c = np.cos(om * t)
    s = np.sin(om * t)
    ux = eps * om * (-K1[0] * s + K2[0] * c)
    uy = eps * om * (-K1[1] * s + K2[1] * c)
    w = eps * om * (-K1[2] * s + K2[2] * c)
    th = th0 + eps * (K1[2] * (c - 1.0) + K2[2] * s)
    ct = np.cos(th)
    st = np.sin(th)
    vx = ct * ux + st * uy
    vy = -st * ux + ct * uy
    for b in range(3):
        cb = beta[0, b]
        sb = beta[1, b]
        ar = -w
        br = -((-sb * vx + cb * vy) + w * rb) / d
        cr = (cb * vx + sb * vy) / d
        o = 8 * b
        # X = [[c/2, (a+b)/2], [-(a-b)/2, -c/2]]
        x00 = 0.5 * cr
        x01 = 0.5 * (ar + br)
        x10 = -0.5 * (ar - br)
        for q in range(2):
            dy[o + q] = x00 * y[o + q] + x01 * y[o + 2 + q]
            dy[o + 2 + q] = x10 * y[o + q] - x00 * y[o + 2 + q]
        y1 = y[o] * v0[b, 0] + y[o + 1] * v0[b, 1]
        y2 = y[o + 2] * v0[b, 0] + y[o + 3] * v0[b, 1]
        r2 = y1 * y1 + y2 * y2
        cf = (y2 * y2 - y1 * y1) / r2
        sf = 2.0 * y1 * y2 / r2
        rate = ar + br * cf + cr * sf
        cps = cb * cf - sb * sf
        sps = sb * cf + cb * sf
        sh = rate + w
        ah = -sh
        bh = -(L - d) * sh / d
        chh = (cps * vx + sps * vy + w * rb * sf) / d
        h00 = 0.5 * chh
        h01 = 0.5 * (ah + bh)
        h10 = -0.5 * (ah - bh)
        for q in range(2):
            dy[o + 4 + q] = h00 * y[o + 4 + q] + h01 * y[o + 6 + q]
            dy[o + 6 + q] = h10 * y[o + 4 + q] - h00 * y[o + 6 + q]


@njit(cache=True, error_model="numpy")
def case1_integrate(par, v0, n, Yr, Yh):
    """One Case-1 cycle of gait ``par`` (from the heading P_TH0) in n DOP853 steps; root and hinge matrices at
    every step end into Yr, Yh; ``v0`` (3, 2): (sin, cos) of the roots' start halves."""
    K1, K2 = par[P_K1 : P_K1 + 3], par[P_K2 : P_K2 + 3]
    eps, om, th0, rb, L, d = par[P_EPS], par[P_OM], par[P_TH0], par[P_RB], par[P_L], par[P_D]
    tab_a, tab_b, tab_c = TAB_A, TAB_B, TAB_C
    st_n = tab_b.shape[0]
    h = 2.0 * np.pi / om / n
    y = np.zeros(24)
    for b in range(3):
        y[8 * b] = 1.0
        y[8 * b + 3] = 1.0
        y[8 * b + 4] = 1.0
        y[8 * b + 7] = 1.0
    ks = np.empty((st_n, 24))
    ys = np.empty(24)
    dy = np.empty(24)
    for k in range(n + 1):
        if k > 0:
            t0 = (k - 1) * h
            for st in range(st_n):
                for q in range(24):
                    ys[q] = y[q]
                for r in range(st):
                    ar = tab_a[st, r]
                    if ar != 0.0:
                        for q in range(24):
                            ys[q] += h * ar * ks[r, q]
                _case1_rhs(t0 + tab_c[st] * h, ys, K1, K2, eps, om, th0, rb, L, d, BETA, v0, dy)
                for q in range(24):
                    ks[st, q] = dy[q]
            for st in range(st_n):
                if tab_b[st] != 0.0:
                    for q in range(24):
                        y[q] += h * tab_b[st] * ks[st, q]
        for b in range(3):
            o = 8 * b
            Yr[k, b, 0, 0] = y[o]
            Yr[k, b, 0, 1] = y[o + 1]
            Yr[k, b, 1, 0] = y[o + 2]
            Yr[k, b, 1, 1] = y[o + 3]
            Yh[k, b, 0, 0] = y[o + 4]
            Yh[k, b, 0, 1] = y[o + 5]
            Yh[k, b, 1, 0] = y[o + 6]
            Yh[k, b, 1, 1] = y[o + 7]


@njit(cache=True, error_model="numpy")
def clear_maps(n, M_out, cls_out, fp_out, mult_out, lam_out, rot_out, scal):
    """Rows 0..n-1 of one point's map outputs, and its scal, set to "not computed" (NaN, CLASS_NONE)."""
    for q in range(n):
        cls_out[q] = CLASS_NONE
        rot_out[q] = np.nan
        for r in range(2):
            fp_out[q, r] = np.nan
            mult_out[q, r] = np.nan
            lam_out[q, r] = np.nan
            M_out[q, r, 0] = np.nan
            M_out[q, r, 1] = np.nan
    for r in range(N_SCAL):
        scal[r] = np.nan


@njit(cache=True, error_model="numpy")
def _start(par, xi0):
    """xi0 (9,) of point ``par`` into ``xi0``; True when it and the gait and geometry are valid."""
    for q in range(3):
        xi0[q] = par[P_PHI1 + q]
        xi0[3 + q] = par[P_H0 + q]
        xi0[6 + q] = par[P_POSE0 + q]
    eps, om, rb, L, d = par[P_EPS], par[P_OM], par[P_RB], par[P_L], par[P_D]
    ok = np.isfinite(eps) and eps >= 0.0 and np.isfinite(om) and om > 0.0
    ok = ok and np.isfinite(rb) and rb > 0.0 and np.isfinite(L) and L > 0.0 and np.isfinite(d) and d > 0.0
    for q in range(9):
        ok = ok and np.isfinite(xi0[q])
    for q in range(3):
        ok = ok and np.isfinite(par[P_K1 + q]) and np.isfinite(par[P_K2 + q])
    return ok


@njit(cache=True, error_model="numpy")
def _case1_ladder(par, v0, Yr, Yh, Yr2, Yh2):
    """The step ladder of Case 1 (8th order: error = change / (ratio^8 - 1)) on the four scratch stacks;
    returns (steps, error estimate, the root and hinge matrices of the accepted run)."""
    tol = par[P_TOL]
    pz = np.zeros(3)
    na = C1_LADDER[0]
    case1_integrate(par, v0, na, Yr, Yh)
    nb = na
    err = np.inf
    for r in range(1, len(C1_LADDER)):
        nb = C1_LADDER[r]
        case1_integrate(par, v0, nb, Yr2, Yh2)
        ch = max(change(Yr, na, pz, Yr2, nb, pz), change(Yh, na, pz, Yh2, nb, pz))
        err = ch / ((nb / na) ** 8 - 1.0)
        if err <= tol and ch <= 1e-8 or r == len(C1_LADDER) - 1:  # the last rung as it is (no swap after it)
            break
        Yr, Yr2 = Yr2, Yr
        Yh, Yh2 = Yh2, Yh
        na = nb
    return nb, err, Yr2, Yh2  # the arrays that hold the accepted run (the swaps move it)


@njit(cache=True, error_model="numpy")
def case1_point(par, M_out, cls_out, fp_out, mult_out, lam_out, rot_out, dphi, scal):
    """Case-1 maps of one gait ``par`` (:data:`RUN_PAR`): rows 0-2 of the outputs are the roots, rows 3-5 the
    hinges (given the roots' start).  ``dphi`` (6,): the exact change of the shape over the first cycle
    (continuous lift, phi.1 then phi.2).  scal = [status, nan, nan, steps, error estimate]."""
    clear_maps(6, M_out, cls_out, fp_out, mult_out, lam_out, rot_out, scal)
    for q in range(6):
        dphi[q] = np.nan
    xi0 = np.empty(9)
    if not _start(par, xi0):
        scal[SCAL_STATUS] = ST_INVALID
        return
    v0 = np.empty((3, 2))
    for b in range(3):
        v0[b, 0] = np.sin(0.5 * xi0[b])
        v0[b, 1] = np.cos(0.5 * xi0[b])
    nmax = C1_LADDER[len(C1_LADDER) - 1]
    Yr = np.empty((nmax + 1, 3, 2, 2))
    Yh = np.empty((nmax + 1, 3, 2, 2))
    Yr2 = np.empty((nmax + 1, 3, 2, 2))
    Yh2 = np.empty((nmax + 1, 3, 2, 2))
    nb, err, Yr2, Yh2 = _case1_ladder(par, v0, Yr, Yh, Yr2, Yh2)
    scal[SCAL_STEPS] = nb
    scal[SCAL_ERR] = err
    if not (err <= UNRESOLVED_ERR and unimodular(Yr2, nb) and unimodular(Yh2, nb)):
        scal[SCAL_STATUS] = ST_UNRESOLVED
        return
    scal[SCAL_STATUS] = ST_OK
    for q in range(3):
        for j in range(2):
            Y = Yr2 if j == 0 else Yh2
            row = q + 3 * j
            for r in range(2):
                M_out[row, r, 0] = Y[nb, q, r, 0]
                M_out[row, r, 1] = Y[nb, q, r, 1]
            c, rot = classify(Y[: nb + 1], q, par[P_PTOL], fp_out[row], mult_out[row], lam_out[row])
            cls_out[row] = c
            rot_out[row] = rot
        dphi[q] = -2.0 * lift_vector(Yr2[: nb + 1], q, v0[q, 0], v0[q, 1], 1.0, 0.0, 0.0, 1.0)
        w0 = np.sin(0.5 * xi0[3 + q])
        w1 = np.cos(0.5 * xi0[3 + q])
        dphi[3 + q] = -2.0 * lift_vector(Yh2[: nb + 1], q, w0, w1, 1.0, 0.0, 0.0, 1.0)


@njit(cache=True, error_model="numpy")
def _case1_row(st, cls, fp, mult, rot, dphi, scal, fold_margin, row):
    """One point's row of the batch from its Case-1 maps (:data:`BATCH`)."""
    row[B_STATUS] = st
    row[B_STEPS_PER_CYCLE] = scal[SCAL_STEPS] if st == ST_OK else 0
    row[B_ERROR_ESTIMATE] = scal[SCAL_ERR]
    for q in range(6):
        row[B_SHAPE_CHANGE_PER_CYCLE + q] = dphi[q]
    for i in range(3):
        row[B_ROOT_CLASS + i] = cls[i]
        row[B_ROOT_ROTATION_NUMBER + i] = rot[i]
        row[B_BRANCH_CLASS + i] = cls[3 + i]
        hyp = st == ST_OK and cls[3 + i] == CLASS_HYPERBOLIC
        fd = np.pi - abs(wrap(fp[3 + i, 0])) if hyp else np.nan
        row[B_FOLD_DISTANCE + i] = fd
        row[B_FOLDED + i] = hyp and fd <= fold_margin
        if hyp:
            row[B_MULTIPLIERS_ABS + i] = abs(mult[3 + i, 0])
        elif st == ST_OK and cls[3 + i] == CLASS_PARABOLIC:
            row[B_MULTIPLIERS_ABS + i] = 1.0
        else:
            row[B_MULTIPLIERS_ABS + i] = np.nan


@njit(cache=True, error_model="numpy", parallel=True)
def case1_batch(par, fold_margin, res, chunks):
    """Many Case-1 analyses (``par[p]`` into ``res[p]``) in parallel chunks (see :func:`case1_point`).  There
    is no hinge orbit (the roots drift): a hinge is folded when its map's attractor is within
    ``fold_margin[p]`` of +-pi."""
    P = par.shape[0]
    for ch in prange(chunks):
        lo = (P * ch) // chunks
        hi = (P * (ch + 1)) // chunks
        M = np.empty((6, 2, 2))
        cls = np.empty(6, dtype=np.int64)
        fp = np.empty((6, 2))
        mult = np.empty((6, 2))
        lam = np.empty((6, 2))
        rot = np.empty(6)
        dphi = np.empty(6)
        scal = np.empty(N_SCAL)
        for p in range(lo, hi):
            case1_point(par[p], M, cls, fp, mult, lam, rot, dphi, scal)
            _case1_row(int(scal[SCAL_STATUS]), cls, fp, mult, rot, dphi, scal, fold_margin[p], res[p])
