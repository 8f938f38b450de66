"""Compiled kernels of the maps, Case 2: Gauss-Legendre collocation of the three hinge fundamental matrices
and the body-frame pose over one cycle, on a ladder of step counts, and the one-gait analysis that every
Case-2 entry point starts from (:func:`case2_point_work`).

The hinge systems Y' = X(t) Y are linear, so each collocation step is one small linear solve, and the
collocation of a linear Hamiltonian (sl(2) = sp(2)) system keeps det Y = 1 exactly.  A gait is read from a
:data:`trident_cli.maps._layout.PAR` vector; the analysis is written into the fields of an
:data:`trident_cli.maps._layout.OUT` vector.  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.maps._classify import classify
from trident_cli.maps._first_order import first_order_abc
from trident_cli.maps._layout import (
    BETA,
    CLASS_NONE,
    GL_A,
    GL_B,
    GL_C,
    MAX_STEPS,
    N_SCAL,
    O_ABC,
    O_CLS,
    O_FP,
    O_LAM,
    O_M,
    O_MULT,
    O_POSE,
    O_ROT,
    O_SCAL,
    P_D,
    P_EPS,
    P_K1,
    P_K2,
    P_L,
    P_OM,
    P_PHI1,
    P_PTOL,
    P_RB,
    P_THR,
    P_TOL,
    PHASES,
    SCAL_ERR,
    SCAL_MARGIN,
    SCAL_STATUS,
    SCAL_STEPS,
    SCAL_T_MARGIN,
    ST_INVALID,
    ST_OK,
    ST_SINGULAR,
    ST_UNRESOLVED,
    STEP_LADDER,
    UNRESOLVED_DET,
    UNRESOLVED_ERR,
)
from trident_cli.maps._posture import _node_margin, gait_roots_cs, hinge_abc, loop_margin, twist_case2

# ---------------------------------------------------------------------------------------------
# one collocation step


@njit(cache=True, error_model="numpy", inline="always")
def _stage_system(G, h, Mw, Rw, gl_a, gl_b):
    """The stage equations Z_i - h sum_j a_ij G_j Z_j = I as 2x2 blocks: Mw (s, s, 4), right-hand sides Rw (s, 4)."""
    s = gl_b.shape[0]
    for i in range(s):
        for j in range(s):
            ha = -h * gl_a[i, j]
            Mw[i, j, 0] = ha * G[j, 0]
            Mw[i, j, 1] = ha * G[j, 1]
            Mw[i, j, 2] = ha * G[j, 2]
            Mw[i, j, 3] = ha * G[j, 3]
        Mw[i, i, 0] += 1.0
        Mw[i, i, 3] += 1.0
        Rw[i, 0] = 1.0
        Rw[i, 1] = 0.0
        Rw[i, 2] = 0.0
        Rw[i, 3] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _eliminate(Mw, Rw, gl_b):
    """Forward 2x2-block Gaussian elimination without pivoting: block row k <- P_k^-1 row k (P_k the pivot
    block), then row k removed from the rows below it."""
    s = gl_b.shape[0]
    for k in range(s):
        p0 = Mw[k, k, 0]
        p1 = Mw[k, k, 1]
        p2 = Mw[k, k, 2]
        p3 = Mw[k, k, 3]
        idet = 1.0 / (p0 * p3 - p1 * p2)
        i0 = p3 * idet
        i1 = -p1 * idet
        i2 = -p2 * idet
        i3 = p0 * idet
        for j in range(k + 1, s):
            m0 = Mw[k, j, 0]
            m1 = Mw[k, j, 1]
            m2 = Mw[k, j, 2]
            m3 = Mw[k, j, 3]
            Mw[k, j, 0] = i0 * m0 + i1 * m2
            Mw[k, j, 1] = i0 * m1 + i1 * m3
            Mw[k, j, 2] = i2 * m0 + i3 * m2
            Mw[k, j, 3] = i2 * m1 + i3 * m3
        r0 = Rw[k, 0]
        r1 = Rw[k, 1]
        r2 = Rw[k, 2]
        r3 = Rw[k, 3]
        Rw[k, 0] = i0 * r0 + i1 * r2
        Rw[k, 1] = i0 * r1 + i1 * r3
        Rw[k, 2] = i2 * r0 + i3 * r2
        Rw[k, 3] = i2 * r1 + i3 * r3
        for i in range(k + 1, s):
            l0 = Mw[i, k, 0]
            l1 = Mw[i, k, 1]
            l2 = Mw[i, k, 2]
            l3 = Mw[i, k, 3]
            for j in range(k + 1, s):
                Mw[i, j, 0] -= l0 * Mw[k, j, 0] + l1 * Mw[k, j, 2]
                Mw[i, j, 1] -= l0 * Mw[k, j, 1] + l1 * Mw[k, j, 3]
                Mw[i, j, 2] -= l2 * Mw[k, j, 0] + l3 * Mw[k, j, 2]
                Mw[i, j, 3] -= l2 * Mw[k, j, 1] + l3 * Mw[k, j, 3]
            Rw[i, 0] -= l0 * Rw[k, 0] + l1 * Rw[k, 2]
            Rw[i, 1] -= l0 * Rw[k, 1] + l1 * Rw[k, 3]
            Rw[i, 2] -= l2 * Rw[k, 0] + l3 * Rw[k, 2]
            Rw[i, 3] -= l2 * Rw[k, 1] + l3 * Rw[k, 3]


@njit(cache=True, error_model="numpy", inline="always")
def _back_substitute(Mw, Rw, gl_b):
    """The stage values Z_i into Rw (s, 4) from the eliminated (unit upper block-triangular) system."""
    s = gl_b.shape[0]
    for k in range(s - 2, -1, -1):
        for j in range(k + 1, s):
            Rw[k, 0] -= Mw[k, j, 0] * Rw[j, 0] + Mw[k, j, 1] * Rw[j, 2]
            Rw[k, 1] -= Mw[k, j, 0] * Rw[j, 1] + Mw[k, j, 1] * Rw[j, 3]
            Rw[k, 2] -= Mw[k, j, 2] * Rw[j, 0] + Mw[k, j, 3] * Rw[j, 2]
            Rw[k, 3] -= Mw[k, j, 2] * Rw[j, 1] + Mw[k, j, 3] * Rw[j, 3]


@njit(cache=True, error_model="numpy")
def gl_step_propagator(G, h, Mw, Rw, Phi, gl_a, gl_b):
    """Phi (2, 2) = one Gauss-Legendre collocation step of Y' = G(t) Y from Y = I.

    ``G`` (s, 4): the generator [g00, g01, g10, g11] at the s nodes.  The stage values Z_i solve
    Z_i - h sum_j a_ij G_j Z_j = I, and Phi = I + h sum_i b_i G_i Z_i.  The system is solved by 2x2-block
    Gaussian elimination without pivoting: its diagonal blocks I - h a_ii G_i are near the identity
    at any step size the ladder accepts (a step too large to be solved this way gives non-finite
    numbers, a large change between rungs, and a finer rung).  ``Mw`` (s, s, 4), ``Rw`` (s, 4): scratch.
    """
    s = gl_b.shape[0]
    _stage_system(G, h, Mw, Rw, gl_a, gl_b)
    _eliminate(Mw, Rw, gl_b)
    _back_substitute(Mw, Rw, gl_b)
    p00 = 1.0
    p01 = 0.0
    p10 = 0.0
    p11 = 1.0
    for i in range(s):
        hb = h * gl_b[i]
        p00 += hb * (G[i, 0] * Rw[i, 0] + G[i, 1] * Rw[i, 2])
        p01 += hb * (G[i, 0] * Rw[i, 1] + G[i, 1] * Rw[i, 3])
        p10 += hb * (G[i, 2] * Rw[i, 0] + G[i, 3] * Rw[i, 2])
        p11 += hb * (G[i, 2] * Rw[i, 1] + G[i, 3] * Rw[i, 3])
    Phi[0, 0] = p00
    Phi[0, 1] = p01
    Phi[1, 0] = p10
    Phi[1, 1] = p11


# ---------------------------------------------------------------------------------------------
# one cycle (or a part of one) in n steps


@njit(cache=True, error_model="numpy")
def case2_integrate(par, n, Ys, pose, nodes, t_end=-1.0):
    """See :func:`case2_integrate_cs`: over [0, t_end] (default one period) in n steps, computing the
    node phases' cos and sin itself; ``pose`` (n+1, 3) receives the pose at every step end."""
    s = GL_B.shape[0]
    om = par[P_OM]
    if t_end < 0.0:
        t_end = 2.0 * np.pi / om
    h = t_end / n
    cs = np.empty((2, n * s))
    for k in range(n):
        for i in range(s):
            ph = om * (k + GL_C[i]) * h
            cs[0, k * s + i] = np.cos(ph)
            cs[1, k * s + i] = np.sin(ph)
    case2_integrate_cs(par, n, h, cs, Ys, pose, nodes, True)


@njit(cache=True, error_model="numpy", inline="always")
def _pose_step(h, Vn, pose, gl_a, gl_b):
    """One step of the pose's collocation (theta' = w, p' = R(theta) v: triangular, so explicit) from the
    twist at the nodes ``Vn`` (s, 3); ``pose`` [x, y, theta] is advanced in place."""
    s = gl_b.shape[0]
    x = pose[0]
    y = pose[1]
    th = pose[2]
    thn = th
    for i in range(s):
        thi = thn
        for j in range(s):
            thi += h * gl_a[i, j] * Vn[j, 2]
        ci = np.cos(thi)
        si = np.sin(thi)
        x += h * gl_b[i] * (ci * Vn[i, 0] - si * Vn[i, 1])
        y += h * gl_b[i] * (si * Vn[i, 0] + ci * Vn[i, 1])
        th += h * gl_b[i] * Vn[i, 2]
    pose[0] = x
    pose[1] = y
    pose[2] = th


@njit(cache=True, error_model="numpy")
def case2_integrate_cs(par, n, h, cs, Ys, poses, nodes, want_margin):
    """Case 2 of gait ``par`` over [0, n h] in ``n`` Gauss-Legendre steps of length h (``cs`` (2, n s): cos,
    sin of the node phases omega t).

    Writes the hinge fundamental matrices at every step end into ``Ys`` (>= n+1, 3, 2, 2) (Ys[0] = I),
    the body-frame pose [x, y, theta] (from the identity) at every step end into ``poses`` (>= n+1, 3),
    and at every node (n*s of them) the proximal determinant, the margin (when ``want_margin``) and the
    time into ``nodes`` (3, >= n s) (for the margin search).  At each node: the roots, the body twist and
    each hinge's generator X = [[c/2, (a+b)/2], [-(a-b)/2, -c/2]] of (M1).
    """
    # the method's tables as ordinary arrays: read as numba's frozen constants the stage loops compiled
    # about 5-10% slower (measured on the compiled one-gait call and the batch)
    gl_a, gl_b, gl_c, beta = GL_A.copy(), GL_B.copy(), GL_C.copy(), BETA.copy()
    s = gl_b.shape[0]
    phi10, K1, K2 = par[P_PHI1 : P_PHI1 + 3], par[P_K1 : P_K1 + 3], par[P_K2 : P_K2 + 3]
    eps, om, rb, L, d = par[P_EPS], par[P_OM], par[P_RB], par[P_L], par[P_D]
    w = np.empty((8, 3))
    phi1, u, tw, cpsi, spsi, cphi, sphi = w[0], w[1], w[2], w[3], w[4], w[5], w[6]
    coef = np.empty(9)
    G = np.empty((3, s, 4))
    Vn = np.empty((s, 3))
    Mw = np.empty((s, s, 4))
    Rw = np.empty((s, 4))
    Phi = np.empty((2, 2))
    pose = np.zeros(3)
    _identity_start(Ys, poses)
    for k in range(n):
        t0 = k * h
        for i in range(s):
            q = k * s + i
            gait_roots_cs(phi10, K1, K2, eps, om, cs[0, q], cs[1, q], phi1, u)
            det = twist_case2(phi1, u, rb, d, beta, tw, cpsi, spsi, cphi, sphi)
            nodes[0, q] = det
            nodes[2, q] = t0 + gl_c[i] * h
            if want_margin:
                nodes[1, q] = _node_margin(det, cpsi, spsi, cphi, rb, d)
            hinge_abc(u, tw, cpsi, spsi, sphi, rb, L, d, coef)
            for b in range(3):
                a_ = coef[3 * b]
                b_ = coef[3 * b + 1]
                c_ = coef[3 * b + 2]
                G[b, i, 0] = 0.5 * c_
                G[b, i, 1] = 0.5 * (a_ + b_)
                # -(a - b)/2 = s (2d - L) / (2d), s = -a: exactly 0 for L = 2d (z = infinity is fixed)
                G[b, i, 2] = -0.5 * a_ * (2.0 * d - L) / d
                G[b, i, 3] = -0.5 * c_
            Vn[i, 0] = tw[0]
            Vn[i, 1] = tw[1]
            Vn[i, 2] = tw[2]
        _pose_step(h, Vn, pose, gl_a, gl_b)
        poses[k + 1, 0] = pose[0]
        poses[k + 1, 1] = pose[1]
        poses[k + 1, 2] = pose[2]
        for b in range(3):
            gl_step_propagator(G[b], h, Mw, Rw, Phi, gl_a, gl_b)
            for r in range(2):
                for q in range(2):
                    Ys[k + 1, b, r, q] = Phi[r, 0] * Ys[k, b, 0, q] + Phi[r, 1] * Ys[k, b, 1, q]


@njit(cache=True, error_model="numpy", inline="always")
def _identity_start(Ys, poses):
    """Ys[0] = I for every branch, poses[0] = 0."""
    for b in range(3):
        Ys[0, b, 0, 0] = 1.0
        Ys[0, b, 0, 1] = 0.0
        Ys[0, b, 1, 0] = 0.0
        Ys[0, b, 1, 1] = 1.0
    poses[0, 0] = 0.0
    poses[0, 1] = 0.0
    poses[0, 2] = 0.0


# ---------------------------------------------------------------------------------------------
# the step ladder and one gait's analysis


@njit(cache=True, error_model="numpy")
def unimodular(Y, n):
    """Every branch's Y[n] has det 1 within UNRESOLVED_DET."""
    for b in range(3):
        det = Y[n, b, 0, 0] * Y[n, b, 1, 1] - Y[n, b, 0, 1] * Y[n, b, 1, 0]
        if not abs(det - 1.0) <= UNRESOLVED_DET:
            return False
    return True


@njit(cache=True, error_model="numpy")
def change(Ya, na, pa, Yb, nb, pb):
    """Largest change of the one-cycle matrices (relative to their size) and of the pose."""
    e = 0.0
    for b in range(3):
        big = 1.0
        for r in range(2):
            for q in range(2):
                big = max(big, abs(Yb[nb, b, r, q]))
        for r in range(2):
            for q in range(2):
                e = max(e, abs(Ya[na, b, r, q] - Yb[nb, b, r, q]) / big)
    for q in range(3):
        e = max(e, abs(pa[q] - pb[q]) / max(1.0, abs(pb[q])))
    if not np.isfinite(e):
        return np.inf
    return e


@njit(cache=True)
def point_buffers():
    """Scratch of one :func:`case2_point_work` call (one set per thread, reused point after point): the
    two stacks of step-end matrices, the node table and the two stacks of poses."""
    s = GL_B.shape[0]
    return (np.empty((2, MAX_STEPS + 1, 3, 2, 2)), np.empty((3, MAX_STEPS * s)), np.empty((2, MAX_STEPS + 1, 3)))


@njit(cache=True, error_model="numpy")
def clear_point(out, rows):
    """The map fields of ``rows`` branches and the scalars of ``out`` set to "not computed" (NaN, CLASS_NONE):
    what a point keeps when its analysis stops early."""
    for q in range(rows):
        out[O_CLS + q] = CLASS_NONE
        out[O_ROT + q] = np.nan
        for r in range(2):
            out[O_FP + 2 * q + r] = np.nan
            out[O_MULT + 2 * q + r] = np.nan
            out[O_LAM + 2 * q + r] = np.nan
            out[O_M + 4 * q + 2 * r] = np.nan
            out[O_M + 4 * q + 2 * r + 1] = np.nan
    for r in range(N_SCAL):
        out[O_SCAL + r] = np.nan


@njit(cache=True, error_model="numpy")
def _valid(par):
    """Finite positive dimensions and frequency, a finite non-negative amplitude, finite roots and K."""
    eps, om, rb, L, d = par[P_EPS], par[P_OM], par[P_RB], par[P_L], par[P_D]
    ok = np.isfinite(eps) and eps >= 0.0 and np.isfinite(om) and om > 0.0
    ok = ok and np.isfinite(rb) and rb > 0.0 and np.isfinite(L) and L > 0.0 and np.isfinite(d) and d > 0.0
    for q in range(3):
        ok = ok and np.isfinite(par[P_PHI1 + q]) and np.isfinite(par[P_K1 + q]) and np.isfinite(par[P_K2 + q])
    return ok


@njit(cache=True, error_model="numpy")
def _ladder(par, out, work, nodes, pwork):
    """Finer rungs of the step ladder after the first (in work[0], pwork[0]) until the estimated error of
    the finer of two consecutive counts, change / (ratio^(2s) - 1), is below the target (and the change
    itself below 1e-8, so that the estimate is in its asymptotic regime).  The accepted run ends in
    work[0], pwork[0]; its step count and error estimate go into the scalars.  Returns the step count."""
    s = GL_B.shape[0]
    T = 2.0 * np.pi / par[P_OM]
    tol = par[P_TOL]
    Ya, Yb, pa, pb = work[0], work[1], pwork[0], pwork[1]
    parity = 0
    na = STEP_LADDER[0]
    err = np.inf
    nb = na
    for r in range(1, len(STEP_LADDER)):
        nb = STEP_LADDER[r]
        case2_integrate_cs(par, nb, T / nb, PHASES[r], Yb, pb, nodes, False)
        ch = change(Ya, na, pa[na], Yb, nb, pb[nb])
        err = ch / ((nb / na) ** (2 * s) - 1.0)
        # the last rung is accepted as it is (its error estimate decides the status): swapping after it would
        # leave the caller the coarser run
        if err <= tol and ch <= 1e-8 or r == len(STEP_LADDER) - 1:
            break
        Ya, Yb = Yb, Ya
        pa, pb = pb, pa
        parity = 1 - parity
        na = nb
    if parity == 0:
        # the caller finds the final step ends in work[0], pwork[0]
        for k in range(nb + 1):
            for q in range(3):
                pa[k, q] = pb[k, q]
                for r in range(2):
                    Ya[k, q, r, 0] = Yb[k, q, r, 0]
                    Ya[k, q, r, 1] = Yb[k, q, r, 1]
    out[O_SCAL + SCAL_STEPS] = nb
    out[O_SCAL + SCAL_ERR] = err
    return nb


@njit(cache=True, error_model="numpy")
def _accept(par, out, Y, pose, nb):
    """The accepted run's one-cycle matrices Y[nb], pose step, classes, fixed points, multipliers,
    eigenvalues, rotation numbers and first-order coefficients into ``out``."""
    out[O_SCAL + SCAL_STATUS] = ST_OK
    ptol = par[P_PTOL]
    for q in range(3):
        out[O_POSE + q] = pose[q]
        for r in range(2):
            out[O_M + 4 * q + 2 * r] = Y[nb, q, r, 0]
            out[O_M + 4 * q + 2 * r + 1] = Y[nb, q, r, 1]
        fp = out[O_FP + 2 * q : O_FP + 2 * q + 2]
        mult = out[O_MULT + 2 * q : O_MULT + 2 * q + 2]
        lam = out[O_LAM + 2 * q : O_LAM + 2 * q + 2]
        c, rot = classify(Y[: nb + 1], q, ptol, fp, mult, lam)
        out[O_CLS + q] = c
        out[O_ROT + q] = rot
    abc = np.empty((3, 3))
    first_order_abc(
        par[P_PHI1 : P_PHI1 + 3], par[P_K1 : P_K1 + 3], par[P_K2 : P_K2 + 3], par[P_RB], par[P_L], par[P_D], BETA, abc
    )
    for q in range(3):
        for r in range(3):
            out[O_ABC + 3 * q + r] = abc[q, r]


@njit(cache=True, error_model="numpy")
def case2_point_work(par, out, work, nodes, pwork):
    """The exact one-cycle analysis of one Case-2 gait ``par`` (N = 2) into ``out`` (:data:`OUT`).

    The loop margin is settled on the first rung's nodes: a loop at or below the threshold is "singular"
    and nothing else is computed.  Then the ladder (:func:`_ladder`); a run whose error estimate or
    determinant is not resolved is "unresolved".  Written: the scalars [status, margin, t_margin, steps,
    error estimate], the maps (:func:`_accept`); the pose and first-order fields stay NaN unless ok.
    ``work`` (2, MAX_STEPS+1, 3, 2, 2), ``nodes`` (3, MAX_STEPS*s) and ``pwork`` (2, MAX_STEPS+1, 3):
    scratch (:func:`point_buffers`); on return work[0][:steps+1] and pwork[0][:steps+1] hold the hinge
    matrices and the body-frame pose at every step end of the accepted run.
    """
    s = GL_B.shape[0]
    clear_point(out, 3)
    for q in range(3):
        out[O_POSE + q] = np.nan
        for r in range(3):
            out[O_ABC + 3 * q + r] = np.nan
    if not _valid(par):
        out[O_SCAL + SCAL_STATUS] = ST_INVALID
        return
    na = STEP_LADDER[0]
    case2_integrate_cs(par, na, 2.0 * np.pi / par[P_OM] / na, PHASES[0], work[0], pwork[0], nodes, True)
    mg, tm = loop_margin(par, nodes, na * s)
    out[O_SCAL + SCAL_MARGIN] = mg
    out[O_SCAL + SCAL_T_MARGIN] = tm
    if not mg > par[P_THR]:
        out[O_SCAL + SCAL_STATUS] = ST_SINGULAR
        return
    nb = _ladder(par, out, work, nodes, pwork)
    if not (out[O_SCAL + SCAL_ERR] <= UNRESOLVED_ERR and unimodular(work[0], nb)):
        out[O_SCAL + SCAL_STATUS] = ST_UNRESOLVED
        return
    _accept(par, out, work[0], pwork[0][nb], nb)
