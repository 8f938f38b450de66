"""The Case-2 closed-form maps of :mod:`trident_cli.maps.joint_maps` in numpy: the route of single runs, which needs
no compilation (the compiled kernels of :mod:`trident_cli.maps._kernels` serve batches and sweeps).

Nothing here is public API.  The mathematics is that of :mod:`trident_cli.maps.joint_maps`: each hinge obeys the
Riccati equation (M1), linearised as Ydot = X(t) Y with X = [[c/2, (a+b)/2], [-(a-b)/2, -c/2]], and the
body-frame pose obeys theta' = w, p' = R(theta) v, both with coefficients known in t (the roots follow
Gait.integral exactly and (v, w) solves the proximal 3x3 block, eq. (8)).  Because the systems are
LINEAR with known coefficients, every 6-stage Gauss-Legendre step's propagator is independent of the
others: X is evaluated at all stage nodes at once, every step's 12x12 collocation system is solved in
one batched ``np.linalg.solve``, and the one-cycle matrix is the ordered product of the steps'
propagators (a short loop of batched 2x2 products).  The pose's collocation is explicit (a cumulative
sum).  Classification, first order and the orbits follow the compiled kernels statement for statement
(scalar code on a handful of numbers).  Case 1 (:func:`case1_point`) couples each hinge to its root's
trajectory nonlinearly, so it keeps the kernels' explicit DOP853 steps, a loop over the steps on arrays of
the three branches.  ``tests/test_maps_numpy.py`` holds every output of this route to the compiled one to
~1e-12 and both to the general integrator.

The input and output of :func:`case2_flat` have the named layouts of :mod:`trident_cli.maps._layout` (``PAR``,
``OUT``), as the compiled ``case2_flat``'s, so :mod:`trident_cli.maps.joint_maps` unpacks either the same way.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from trident_cli.maps._layout import (  # noqa: F401 - the constants of both routes (closed_form reads ST_*, N_*)
    BETA,
    C1_LADDER,
    CLASS_ELLIPTIC,
    CLASS_HYPERBOLIC,
    CLASS_IDENTITY,
    CLASS_NONE,
    CLASS_PARABOLIC,
    COMPLEX_STEP,
    FOLD_STEPS,
    GL_A,
    GL_B,
    GL_C,
    GL_STAGES,
    MARGIN_PARABOLA_ITERS,
    MAX_STEPS,
    N_OUT,
    N_PAR,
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
    O_LAM,
    O_M,
    O_MULT,
    O_NCYC,
    O_NFO,
    O_POSE,
    O_RHO,
    O_ROT,
    O_SCAL,
    O_SE2,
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
    P_THR,
    P_TOL,
    PAR,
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
from trident_cli.model.geometry import wrap

_PI2 = 2.0 * np.pi


def _quiet(f):
    """Non-finite intermediate numbers are results here (a loop through a singular posture, a hostile
    geometry: the statuses report them), as in the kernels' error_model="numpy": no RuntimeWarning."""

    @functools.wraps(f)
    def g(*args, **kwargs):
        with np.errstate(all="ignore"):
            return f(*args, **kwargs)

    return g


# ---------------------------------------------------------------------------------------------------
# coefficients at many times at once


def roots_and_rates(phi10, K1, K2, eps, om, t):
    """phi_.1(t) = phi_.1(0) + eps (K1 (cos wt - 1) + K2 sin wt) and u(t) (Gait.integral, eq. (14)): (M, 3) each."""
    c = np.cos(om * np.asarray(t, dtype=float))[..., None]
    s = np.sin(om * np.asarray(t, dtype=float))[..., None]
    return phi10 + eps * (K1 * (c - 1.0) + K2 * s), eps * om * (-K1 * s + K2 * c)


def _rows(phi1, rb, d):
    """Rows [n_i, e_i . W_i1] of the proximal block at roots ``phi1`` (..., 3) and cos/sin of psi_i1, phi_i1."""
    cphi, sphi = np.cos(phi1), np.sin(phi1)
    cpsi = BETA[0] * cphi - BETA[1] * sphi
    spsi = BETA[1] * cphi + BETA[0] * sphi
    return (-spsi, cpsi, rb * cphi + d), cpsi, spsi, cphi, sphi


def twist(phi1, u, rb, d):
    """Body twist (vx, vy, w) (..., 3) from A_prox [v, w] = -d u by Cramer's rule (as
    :func:`trident_cli.dynamics._kernels.proximal_twist`), the block's determinant and the rows' cos/sin."""
    (c0, c1, c2), cpsi, spsi, cphi, sphi = _rows(phi1, rb, d)
    a00, a10, a20 = c0[..., 0], c0[..., 1], c0[..., 2]
    a01, a11, a21 = c1[..., 0], c1[..., 1], c1[..., 2]
    a02, a12, a22 = c2[..., 0], c2[..., 1], c2[..., 2]
    b0, b1, b2 = -d * u[..., 0], -d * u[..., 1], -d * u[..., 2]
    k00 = a11 * a22 - a12 * a21
    k01 = a12 * a20 - a10 * a22
    k02 = a10 * a21 - a11 * a20
    det = a00 * k00 + a01 * k01 + a02 * k02
    vx = (k00 * b0 + (a02 * a21 - a01 * a22) * b1 + (a01 * a12 - a02 * a11) * b2) / det
    vy = (k01 * b0 + (a00 * a22 - a02 * a20) * b1 + (a02 * a10 - a00 * a12) * b2) / det
    w = (k02 * b0 + (a01 * a20 - a00 * a21) * b1 + (a00 * a11 - a01 * a10) * b2) / det
    return np.stack([vx, vy, w], axis=-1), det, cpsi, spsi, sphi


def hinge_abc(u, tw, cpsi, spsi, sphi, rb, L, d):
    """(a, b, c) (..., 3) of (M1): s = phidot_i1 + w, a = -s, b = -(L - d) s / d,
    c = (e_i1 . v + w rb sin phi_i1) / d."""
    s = u + tw[..., 2:3]
    c = (cpsi * tw[..., 0:1] + spsi * tw[..., 1:2] + tw[..., 2:3] * rb * sphi) / d
    return -s, -(L - d) * s / d, c


def sym3_max_eig(B: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of symmetric 3x3 matrices (..., 3, 3) by the trigonometric closed form (as the
    compiled ``sym3_max_eig``: the same rounding, so that both routes find the loop's minimum alike)."""
    b00, b01, b02, b11, b12, b22 = B[..., 0, 0], B[..., 0, 1], B[..., 0, 2], B[..., 1, 1], B[..., 1, 2], B[..., 2, 2]
    p1 = b01 * b01 + b02 * b02 + b12 * b12
    q = (b00 + b11 + b22) / 3.0
    p2 = (b00 - q) ** 2 + (b11 - q) ** 2 + (b22 - q) ** 2 + 2.0 * p1
    p = np.sqrt(np.where(p2 > 0.0, p2, 1.0) / 6.0)
    m00, m11, m22, m01, m02, m12 = (b00 - q) / p, (b11 - q) / p, (b22 - q) / p, b01 / p, b02 / p, b12 / p
    r = 0.5 * (m00 * (m11 * m22 - m12 * m12) - m01 * (m01 * m22 - m12 * m02) + m02 * (m01 * m12 - m11 * m02))
    r = np.clip(r, -1.0, 1.0)
    return np.where(p2 > 0.0, q + 2.0 * p * np.cos(np.arccos(r) / 3.0), q)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3,), written out: the same products as np.cross, without its per-call overhead
    (most of a single run's end-of-run margin)."""
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


@_quiet
def prox_margin(phi1, rb, d):
    """(det, smallest singular value) of the proximal block at roots ``phi1`` (..., 3): sigma_min = |det| /
    sigma_max(adj A), well conditioned near a singular posture (as the compiled ``prox_margin``)."""
    (c0, c1, c2), *_ = _rows(np.asarray(phi1, dtype=float), rb, d)
    A = np.stack([c0, c1, c2], axis=-1)  # (..., 3 rows, 3 cols)
    det = np.linalg.det(A)
    adj = np.stack(
        [_cross(A[..., 1, :], A[..., 2, :]), _cross(A[..., 2, :], A[..., 0, :]), _cross(A[..., 0, :], A[..., 1, :])],
        axis=-2,
    )  # rows: cofactors
    lam = sym3_max_eig(np.swapaxes(adj, -1, -2) @ adj)
    sig = np.where(lam > 0.0, np.abs(det) / np.sqrt(np.where(lam > 0.0, lam, 1.0)), 0.0)
    return det, sig


# ---------------------------------------------------------------------------------------------------
# the fold (pure functions of arrays, public through trident_cli.maps.joint_maps; the compiled twins are
# trident_cli.maps._fold.fold_offset, fold_min_periodic and fold_min_along, held to these by tests/test_maps.py)


def fold_distance(phi) -> np.ndarray:
    """pi - |phi| (phi wrapped): the angle between the distal link and the proximal link's backward
    direction, 0 when the branch lies folded back on itself (phi_i2 = +-pi).  Vectorised."""
    return np.pi - np.abs(wrap(np.asarray(phi, dtype=float)))


def _fold_offset(Y: np.ndarray, phi) -> np.ndarray:
    """Signed phi(t_k) - pi (wrapped) of the hinge orbit through ``phi``: Y (..., 2, 2) applied to
    (sin phi/2, cos phi/2), formed as 2 atan2(-y1, y0) (accurate at the fold, where y1 -> 0)."""
    y = Y @ np.array([np.sin(0.5 * phi), np.cos(0.5 * phi)])
    return wrap(2.0 * np.arctan2(-y[..., 1], y[..., 0]))


def fold_min_periodic(s) -> float:
    """The least |s(t)| over one period from signed fold offsets ``s`` (n,) at n equally spaced times
    (s[n] = s[0]): 0 when s changes sign between two samples (the orbit passes through the fold), else
    the smallest sample refined by the vertex of the parabola through a discrete minimum and its two
    neighbours (error O(h^3) in the step h, against O(h^2) for the bare samples).  Steps of pi or more
    are the wrap at phi = 0, the far side of the circle: neither a crossing nor smooth."""
    s = np.asarray(s, dtype=float)
    a, e = np.roll(s, 1), np.roll(s, -1)
    if np.any((s * e <= 0.0) & (np.abs(s - e) < np.pi)):
        return 0.0
    smooth = (np.abs(a - s) < np.pi) & (np.abs(e - s) < np.pi)
    at_min = smooth & (np.abs(s) <= np.abs(a)) & (np.abs(s) <= np.abs(e))
    curv = a - 2.0 * s + e
    ok = at_min & (curv * s > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        sv = np.where(ok, s - (e - a) ** 2 / (8.0 * np.where(ok, curv, 1.0)), s)
    if np.any(ok & (sv * s <= 0.0)):
        return 0.0
    return float(min(np.min(np.abs(s)), np.min(np.abs(sv))))


def fold_distance_along(Ys, phi) -> float:
    """The least fold distance along one cycle of the hinge orbit through ``phi`` at t = 0: the
    step propagators' products ``Ys`` (n+1, 2, 2) (Ys[0] = I, Ys[k] = the fundamental matrix of (M1)'s
    linearisation at the k-th of n equal steps, Ys[n] the one-cycle Mobius matrix) applied to the
    vector (sin phi/2, cos phi/2), then :func:`fold_min_periodic`.  For a fixed point of the map the
    samples are periodic (Ys[n] maps the vector to a multiple of itself).  Pass n >= :data:`FOLD_STEPS`."""
    Ys = np.asarray(Ys, dtype=float)
    return fold_min_periodic(_fold_offset(Ys[:-1], float(phi)))


# ---------------------------------------------------------------------------------------------------
# Gauss-Legendre integration of the hinge fundamental matrices and the pose


@_quiet
def integrate(phi10, K1, K2, eps, om, rb, L, d, n: int, t_end: float | None = None, want_margin: bool = True):
    """Case 2 over [0, t_end] (default one period) in ``n`` 6-stage Gauss-Legendre steps.

    Returns (Ys (n+1, 3, 2, 2) the hinge fundamental matrices at the step ends (Ys[0] = I), poses (n+1, 3)
    the body-frame pose from the identity, dets (n s,) the proximal determinant at the nodes, margins
    (n s,) the margin there (None unless ``want_margin``), node times (n s,))."""
    s = GL_STAGES
    T = _PI2 / om if t_end is None else float(t_end)
    h = T / n
    tn = ((np.arange(n)[:, None] + GL_C[None, :]) * h).ravel()
    phi1, u = roots_and_rates(phi10, K1, K2, eps, om, tn)
    tw, det, cpsi, spsi, sphi = twist(phi1, u, rb, d)
    a, b, c = hinge_abc(u, tw, cpsi, spsi, sphi, rb, L, d)
    # the generator per node and branch, [[c/2, (a+b)/2], [-(a-b)/2, -c/2]]; -(a-b)/2 = s (2d - L)/(2d),
    # exactly 0 for L = 2d (z = infinity is fixed)
    G = np.empty((n, s, 3, 2, 2))
    G[..., 0, 0] = (0.5 * c).reshape(n, s, 3)
    G[..., 0, 1] = (0.5 * (a + b)).reshape(n, s, 3)
    G[..., 1, 0] = (-0.5 * a * (2.0 * d - L) / d).reshape(n, s, 3)
    G[..., 1, 1] = (-0.5 * c).reshape(n, s, 3)
    Phi = step_propagators(G, h)  # (n, 3, 2, 2)
    Ys = np.empty((n + 1, 3, 2, 2))
    Ys[0] = np.eye(2)
    for k in range(n):
        Ys[k + 1] = Phi[k] @ Ys[k]
    poses = _pose(tw.reshape(n, s, 3), h, n)
    margins = prox_margin(phi1, rb, d)[1] if want_margin else None
    return Ys, poses, det, margins, tn


def step_propagators(G: np.ndarray, h: float) -> np.ndarray:
    """Every step's Gauss-Legendre propagator of Y' = G(t) Y from Y = I, at once: G (n, s, B, 2, 2) at the
    nodes -> (n, B, 2, 2).  The stages Z_i solve Z_i - h sum_j a_ij G_j Z_j = I; Phi = I + h sum_i b_i G_i Z_i."""
    n, s, B = G.shape[:3]
    Gb = np.moveaxis(G, 2, 1)  # (n, B, s, 2, 2)
    blocks = -h * GL_A[None, None, :, :, None, None] * Gb[:, :, None, :, :, :]  # (n, B, i, j, 2, 2)
    blocks[:, :, np.arange(s), np.arange(s)] += np.eye(2)
    Mbig = blocks.transpose(0, 1, 2, 4, 3, 5).reshape(n, B, 2 * s, 2 * s)
    rhs = np.broadcast_to(np.tile(np.eye(2), (s, 1)), (n, B, 2 * s, 2))
    Z = np.linalg.solve(Mbig, rhs).reshape(n, B, s, 2, 2)
    return np.eye(2) + h * np.einsum("i,nbiqr,nbirc->nbqc", GL_B, Gb, Z)


def _pose(V: np.ndarray, h: float, n: int) -> np.ndarray:
    """Collocation of the triangular system theta' = w, p' = R(theta) v from the identity (explicit: the
    stages of theta are known): V (n, s, 3) the twist at the nodes -> poses (n+1, 3) at the step ends."""
    w = V[..., 2]
    th0 = np.concatenate([[0.0], np.cumsum(h * (w @ GL_B))])  # theta at the step starts (and the end)
    thi = th0[:-1, None] + h * (w @ GL_A.T)  # stage values
    ci, si = np.cos(thi), np.sin(thi)
    dx = h * ((ci * V[..., 0] - si * V[..., 1]) @ GL_B)
    dy = h * ((si * V[..., 0] + ci * V[..., 1]) @ GL_B)
    out = np.zeros((n + 1, 3))
    out[1:, 0] = np.cumsum(dx)
    out[1:, 1] = np.cumsum(dy)
    out[:, 2] = th0
    return out


def lift(Ys: np.ndarray, b: int, v0: float, v1: float, S=((1.0, 0.0), (0.0, 1.0))) -> float:
    """Continuous arg of S Y_k v over the step ends k (its total change), as the compiled ``_lift_vector``."""
    w0 = Ys[:, b, 0, 0] * v0 + Ys[:, b, 0, 1] * v1
    w1 = Ys[:, b, 1, 0] * v0 + Ys[:, b, 1, 1] * v1
    ang = np.arctan2(S[1][0] * w0 + S[1][1] * w1, S[0][0] * w0 + S[0][1] * w1)
    return float(np.sum(wrap(np.diff(ang))))


# ---------------------------------------------------------------------------------------------------
# classification (scalar: a handful of numbers per branch)


def _eigvec(e, be, ga, sq_signed):
    r0a = e - sq_signed
    r1b = -e - sq_signed
    if r0a * r0a + be * be >= ga * ga + r1b * r1b:
        return be, -r0a
    return r1b, -ga


def classify(Ys: np.ndarray, b: int, ptol: float):
    """Branch ``b``'s one-cycle matrix Ys[-1, b]: (class, rotation number, fixed points (2,), multipliers (2,),
    eigenvalues (2,)), as the compiled ``classify`` (see there and :mod:`trident_cli.maps.joint_maps`)."""
    al, be, ga, de = (float(x) for x in Ys[-1, b].ravel())
    tr = al + de
    fp, mult, lam = np.full(2, np.nan), np.full(2, np.nan), np.full(2, np.nan)
    if not (np.isfinite(tr) and np.isfinite(be) and np.isfinite(ga)):
        return CLASS_NONE, np.nan, fp, mult, lam
    e = 0.5 * (al - de)
    disc = e * e + be * ga
    sgn = 1.0 if tr > 0 else -1.0
    if abs(disc) <= ptol:
        if abs(e) + abs(be) + abs(ga) <= ptol:
            return CLASS_IDENTITY, (0.0 if tr > 0 else np.nan), fp, mult, lam
        v0, v1 = _eigvec(e, be, ga, 0.0)
        fp[0], mult[0], lam[0] = wrap(2.0 * np.arctan2(v0, v1)), 1.0, sgn
        return CLASS_PARABOLIC, -lift(Ys, b, v0, v1) / np.pi, fp, mult, lam
    if disc > 0.0:
        sq = np.sqrt(disc)
        lam_big = 0.5 * tr + sgn * sq
        lam_small = 1.0 / lam_big
        v0, v1 = _eigvec(e, be, ga, sgn * sq)
        w0, w1 = _eigvec(e, be, ga, -sgn * sq)
        fp[:] = wrap(2.0 * np.arctan2(v0, v1)), wrap(2.0 * np.arctan2(w0, w1))
        mult[:] = 1.0 / (lam_big * lam_big), 1.0 / (lam_small * lam_small)
        lam[:] = lam_big, lam_small
        return CLASS_HYPERBOLIC, -lift(Ys, b, v0, v1) / np.pi, fp, mult, lam
    return CLASS_ELLIPTIC, _elliptic_rotation(Ys, b, al, be, ga, de), fp, mult, lam


def _elliptic_rotation(Ys, b, al, be, ga, de) -> float:
    """Rotation number of an elliptic map: Q = +-J (M - M^-1) is an invariant definite form, S = sqrt(Q)
    conjugates M to a rotation by theta_r, and the lifted angle of S Y(t) e is theta_r + 2 pi k exactly."""
    q00, q01, q11 = 2.0 * ga, de - al, -2.0 * be
    if q00 < 0.0:
        q00, q01, q11 = -q00, -q01, -q11
    sd = np.sqrt(max(q00 * q11 - q01 * q01, 0.0))
    nrm = np.sqrt(q00 + q11 + 2.0 * sd)
    s00, s01, s11 = (q00 + sd) / nrm, q01 / nrm, (q11 + sd) / nrm
    inv = 1.0 / (s00 * s11 - s01 * s01)
    m00 = s00 * al + s01 * ga
    m10 = s01 * al + s11 * ga
    r00 = (m00 * s11 - (s00 * be + s01 * de) * s01) * inv
    r10 = (m10 * s11 - (s01 * be + s11 * de) * s01) * inv
    th_r = np.arctan2(r10, r00)
    tot = lift(Ys, b, 1.0, 0.0, ((s00, s01), (s01, s11)))
    k = np.round((tot - th_r) / _PI2)
    return float(-(th_r + _PI2 * k) / np.pi)


# ---------------------------------------------------------------------------------------------------
# first order (eq. (19)-(22), (25))


def _generator(phi1, u, rb, L, d):
    tw, _, cpsi, spsi, sphi = twist(phi1, u, rb, d)
    return np.stack(hinge_abc(u, tw, cpsi, spsi, sphi, rb, L, d), axis=-1)  # (3 branches, 3 coefficients)


def first_order_abc(phi10, K1, K2, rb, L, d) -> np.ndarray:
    """Per branch (A, B, C) (3, 3) of the hinge row of [g_bar1, g_bar2] (eq. (25), without pi eps^2): the
    directional derivatives by complex step and the sl(2) bracket of the generators (as the kernels)."""
    pc = np.asarray(phi10, dtype=complex)
    g1 = _generator(pc, K1.astype(complex), rb, L, d)
    g2 = _generator(pc, K2.astype(complex), rb, L, d)
    dK1g2 = _generator(pc + 1j * COMPLEX_STEP * K1, K2.astype(complex), rb, L, d)
    dK2g1 = _generator(pc + 1j * COMPLEX_STEP * K2, K1.astype(complex), rb, L, d)
    abc = (dK1g2.imag - dK2g1.imag) / COMPLEX_STEP
    (a1, b1, c1), (a2, b2, c2) = g1.real.T, g2.real.T
    abc[:, 0] += b1 * c2 - b2 * c1
    abc[:, 1] += a1 * c2 - a2 * c1
    abc[:, 2] += a2 * b1 - a1 * b2
    return abc


def first_order_roots(A, B, C, scale, marg_tol):
    """Roots of A + B cos + C sin on the circle and the slopes there: (count, roots (2,), slopes (2,))."""
    R = np.sqrt(B * B + C * C)
    roots, slopes = np.full(2, np.nan), np.full(2, np.nan)
    if R == 0.0 or abs(A) > R * (1.0 + 1e-12):
        return 0, roots, slopes
    c0 = np.arctan2(C, B)
    if abs(abs(A) - R) <= marg_tol * R:
        roots[0], slopes[0] = wrap(c0 + (np.pi if A > 0 else 0.0)), 0.0
        return 1, roots, slopes
    w = np.arccos(min(1.0, max(-1.0, -A / R)))
    for q in range(2):
        r = c0 + (w if q == 0 else -w)
        roots[q] = wrap(r)
        slopes[q] = scale * (-B * np.sin(r) + C * np.cos(r))
    return 2, roots, slopes


def first_order_pick(abc, eps, K1, K2, near):
    """The stable first-order equilibrium nearest ``near`` and its spectral radius (NaN when a branch has
    none), as the compiled ``first_order_pick``."""
    scale = np.pi * eps * eps
    marg = min(1e-9, 1e-6 * scale * (np.linalg.norm(K1) * np.linalg.norm(K2) + 1e-300))
    out, rho = np.full(3, np.nan), 0.0
    for i in range(3):
        nr, roots, slopes = first_order_roots(scale * abc[i, 0], scale * abc[i, 1], scale * abc[i, 2], 1.0, 1e-9)
        best, pick, a_pick = np.inf, np.nan, np.nan
        if nr == 2:
            for q in range(2):
                a = abs(1.0 + slopes[q])
                dist = abs(wrap(roots[q] - near[i]))
                if a < 1.0 - marg and dist < best:
                    best, pick, a_pick = dist, roots[q], a
        if not np.isfinite(pick):
            return np.full(3, np.nan), np.nan
        out[i] = pick
        rho = max(rho, a_pick)
    return out, rho


# ---------------------------------------------------------------------------------------------------
# the loop's margin, the ladder, one gait's analysis


@_quiet
def loop_margin(phi10, K1, K2, eps, om, rb, d, dets, margins, tn):
    """Smallest margin over the root loop from the node values, refined by successive parabolic
    interpolation between the best node's neighbours (as the compiled ``loop_margin``): (margin, time)."""
    m = dets.size
    if not np.all(dets * dets[0] > 0.0):
        return 0.0, float(tn[int(np.argmax(~(dets * dets[0] > 0.0)))])
    T = _PI2 / om

    def at(t):
        return float(prox_margin(roots_and_rates(phi10, K1, K2, eps, om, np.array([t]))[0], rb, d)[1][0])

    kb = int(np.argmin(margins))
    best = float(margins[kb])
    xa = tn[kb - 1] if kb > 0 else tn[m - 1] - T
    xc = tn[kb + 1] if kb < m - 1 else tn[0] + T
    xb, fa, fb, fc = tn[kb], at(xa), best, at(xc)
    tb = xb
    for _ in range(MARGIN_PARABOLA_ITERS):
        den = (xb - xa) * (fb - fc) - (xb - xc) * (fb - fa)
        if den == 0.0:
            break
        xv = xb - 0.5 * ((xb - xa) ** 2 * (fb - fc) - (xb - xc) ** 2 * (fb - fa)) / den
        if not (xa < xv < xc) or xv == xb:
            break
        fv = at(xv)
        if fv < fb:
            if xv < xb:
                xc, fc = xb, fb
            else:
                xa, fa = xb, fb
            xb, fb = xv, fv
        elif xv < xb:
            xa, fa = xv, fv
        else:
            xc, fc = xv, fv
        if fb < best:
            best, tb = fb, xb
    return best, float(tb % T)


def root_loop_margin(phi10, K1, K2, eps, om, rb, d):
    """The loop margin exactly as the maps take it (the nodes of their first rung, then :func:`loop_margin`),
    from the roots alone: (margin, time)."""
    n = STEP_LADDER[0]
    tn = ((np.arange(n)[:, None] + GL_C[None, :]) * (_PI2 / om / n)).ravel()
    phi1, u = roots_and_rates(phi10, K1, K2, eps, om, tn)
    _, det, *_ = twist(phi1, u, rb, d)
    return loop_margin(phi10, K1, K2, eps, om, rb, d, det, prox_margin(phi1, rb, d)[1], tn)


def _change(Ya, pa, Yb, pb) -> float:
    """Largest change of the one-cycle matrices (relative to their size) and of the pose."""
    big = np.maximum(1.0, np.max(np.abs(Yb), axis=(1, 2)))
    e = max(
        float(np.max(np.abs(Ya - Yb) / big[:, None, None])),
        float(np.max(np.abs(pa - pb) / np.maximum(1.0, np.abs(pb)))),
    )
    return e if np.isfinite(e) else np.inf


def ladder(phi10, K1, K2, eps, om, rb, L, d, threshold, tol):
    """The step ladder of the compiled ``case2_point_work``: (scal (N_SCAL,), Ys, poses of the accepted run)."""
    scal = np.full(N_SCAL, np.nan)
    na = STEP_LADDER[0]
    Ya, pa, dets, margins, tn = integrate(phi10, K1, K2, eps, om, rb, L, d, na)
    scal[SCAL_MARGIN], scal[SCAL_T_MARGIN] = loop_margin(phi10, K1, K2, eps, om, rb, d, dets, margins, tn)
    if not scal[SCAL_MARGIN] > threshold:
        scal[SCAL_STATUS] = ST_SINGULAR
        return scal, None, None
    err, nb, Yb, pb = np.inf, na, Ya, pa
    for nb in STEP_LADDER[1:]:
        Yb, pb, *_ = integrate(phi10, K1, K2, eps, om, rb, L, d, nb, want_margin=False)
        ch = _change(Ya[na], pa[na], Yb[nb], pb[nb])
        err = ch / ((nb / na) ** (2 * GL_STAGES) - 1.0)
        if err <= tol and ch <= 1e-8:
            break
        Ya, pa, na = Yb, pb, nb
    scal[SCAL_STEPS], scal[SCAL_ERR] = nb, err
    dets_end = Yb[nb, :, 0, 0] * Yb[nb, :, 1, 1] - Yb[nb, :, 0, 1] * Yb[nb, :, 1, 0]
    if not (err <= UNRESOLVED_ERR and np.all(np.abs(dets_end - 1.0) <= UNRESOLVED_DET)):
        scal[SCAL_STATUS] = ST_UNRESOLVED
        return scal, None, None
    scal[SCAL_STATUS] = ST_OK
    return scal, Yb, pb


def _valid(par) -> bool:
    eps, om, rb, L, d = par[P_EPS], par[P_OM], par[P_RB], par[P_L], par[P_D]
    ok = np.isfinite(eps) and eps >= 0.0 and np.isfinite(om) and om > 0.0
    ok = ok and all(np.isfinite(x) and x > 0.0 for x in (rb, L, d))
    return bool(ok and np.all(np.isfinite(par[P_PHI1 : P_K2 + 3])))


@_quiet
def point(par):
    """One gait's analysis from ``par`` (the layout of the compiled ``case2_flat``): (out (N_OUT,), Ys, poses),
    Ys and poses those of the accepted integration (None unless the status is ok)."""
    out = np.full(N_OUT, np.nan)
    out[O_NCYC] = 0.0
    if not _valid(par):
        out[O_SCAL + SCAL_STATUS] = ST_INVALID
        return out, None, None
    phi10, K1, K2 = par[PAR.slice("PHI1")].copy(), par[PAR.slice("K1")].copy(), par[PAR.slice("K2")].copy()
    eps, om, rb, L, d = (float(par[i]) for i in (P_EPS, P_OM, P_RB, P_L, P_D))
    scal, Ys, poses = ladder(phi10, K1, K2, eps, om, rb, L, d, par[P_THR], par[P_TOL])
    out[O_SCAL : O_SCAL + N_SCAL] = scal
    if scal[SCAL_STATUS] != ST_OK:
        return out, None, None
    _fill(out, par, Ys, poses[-1], first_order_abc(phi10, K1, K2, rb, L, d))
    _fill_fold(
        out,
        Ys
        if Ys.shape[0] > FOLD_STEPS
        else integrate(phi10, K1, K2, eps, om, rb, L, d, FOLD_STEPS, want_margin=False)[0],
    )
    return out, Ys, poses


def _fill_fold(out, Ys) -> None:
    """The least fold distance along the cycle of every fixed point's orbit (O_FDMIN, [branch, fixed point]),
    from at least FOLD_STEPS step-end matrices (as the compiled ``fold_propagators`` takes them)."""
    for b in range(3):
        for r in range(2):
            phi = out[O_FP + 2 * b + r]
            if np.isfinite(phi):
                out[O_FDMIN + 2 * b + r] = fold_distance_along(Ys[:, b], phi)


def _fill(out, par, Ys, pose, abc) -> None:
    """The maps, classes, first order, orbits and pose step of an accepted run into ``out``."""
    cls = np.empty(3, dtype=int)
    fp, mult = np.empty((3, 2)), np.empty((3, 2))
    for b in range(3):
        cls[b], out[O_ROT + b], fp[b], mult[b], lam = classify(Ys, b, par[P_PTOL])
        out[O_FP + 2 * b : O_FP + 2 * b + 2], out[O_MULT + 2 * b : O_MULT + 2 * b + 2] = fp[b], mult[b]
        out[O_LAM + 2 * b : O_LAM + 2 * b + 2] = lam
    out[O_M : O_M + 12] = Ys[-1].ravel()
    out[O_POSE : O_POSE + 3] = pose
    out[O_CLS : O_CLS + 3] = cls
    out[O_ABC : O_ABC + 9] = abc.ravel()
    eps = par[P_EPS]
    out[O_EPS] = eps
    scale = np.pi * eps * eps
    for b in range(3):
        nr, roots, slopes = first_order_roots(scale * abc[b, 0], scale * abc[b, 1], scale * abc[b, 2], 1.0, 1e-9)
        out[O_NFO + b] = nr
        out[O_FOR + 2 * b : O_FOR + 2 * b + 2], out[O_FOS + 2 * b : O_FOS + 2 * b + 2] = roots, slopes
    all_h = bool(np.all(cls == CLASS_HYPERBOLIC))
    near = fp[:, 0] if all_h else par[P_H0 : P_H0 + 3]
    out[O_FOP : O_FOP + 3], out[O_RHO] = first_order_pick(abc, eps, par[PAR.slice("K1")], par[PAR.slice("K2")], near)
    nfp = [2 if c == CLASS_HYPERBOLIC else (1 if c == CLASS_PARABOLIC else 0) for c in cls]
    nc = 0
    for i0 in range(nfp[0]):
        for i1 in range(nfp[1]):
            for i2 in range(nfp[2]):
                idx = (i0, i1, i2)
                out[O_CYC_H + 3 * nc : O_CYC_H + 3 * nc + 3] = [fp[b, idx[b]] for b in range(3)]
                out[O_CYC_MU + 3 * nc : O_CYC_MU + 3 * nc + 3] = [mult[b, idx[b]] for b in range(3)]
                nc += 1
    out[O_NCYC] = nc
    c0, s0 = np.cos(par[P_TH0]), np.sin(par[P_TH0])
    out[O_DISP : O_DISP + 3] = c0 * pose[0] - s0 * pose[1], s0 * pose[0] + c0 * pose[1], pose[2]
    cg, sg = np.cos(pose[2]), np.sin(pose[2])
    out[O_SE2 : O_SE2 + 9] = cg, -sg, pose[0], sg, cg, pose[1], 0.0, 0.0, 1.0


@_quiet
def case2_flat(par) -> np.ndarray:
    """Everything :func:`trident_cli.maps.joint_maps.gait_maps` reports for Case 2 (the compiled
    ``case2_flat``'s output)."""
    return point(np.asarray(par, dtype=float))[0]


# ---------------------------------------------------------------------------------------------------
# closed-form simulation (Case 2, fixed gait; see trident_cli.dynamics.closed_form)


def wrap_breaks(M: np.ndarray) -> np.ndarray:
    """Angles x where the one-cycle map's wrapped increment F(x) - x jumps (F(x) = x + pi mod 2 pi): the
    roots of alpha z^2 + (beta + gamma) z + delta = 0 as directions (as the compiled ``_wrap_breaks``)."""
    A, B, C = M[0, 0], M[0, 1] + M[1, 0], M[1, 1]
    disc = B * B - 4.0 * A * C
    if not disc > 0.0:
        return np.zeros(0)
    sq = np.sqrt(disc)
    q = -0.5 * (B + (sq if B >= 0.0 else -sq))
    return np.array([wrap(2.0 * np.arctan2(q, A)), wrap(2.0 * np.arctan2(C, q))])


def _arc_turns(Ys: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Branch b's break angles and the integer turns of the lifted one-cycle increment on each arc."""
    M = Ys[-1, b]
    brk = wrap_breaks(M)
    if brk.size == 2:
        span = (brk[1] - brk[0]) % _PI2
        xs = [brk[0] + 0.5 * span, brk[1] + 0.5 * (_PI2 - span)]
    else:
        xs = [0.0]
    turns = np.zeros(2)
    for arc, x in enumerate(xs):
        v0, v1 = np.sin(0.5 * x), np.cos(0.5 * x)
        D = -2.0 * lift(Ys, b, v0, v1)
        Fx = 2.0 * np.arctan2(M[0, 0] * v0 + M[0, 1] * v1, M[1, 0] * v0 + M[1, 1] * v1)
        turns[arc] = np.round((D - wrap(Fx - x)) / _PI2)
    return brk, turns


def _cycle_vectors(M: np.ndarray, v0: np.ndarray, K: int) -> np.ndarray:
    """Unit vectors of M^k v0, k = 0..K (the hinge's start vector of every cycle), by doubling: the map acts
    on directions, so each power of M is rescaled (no overflow however strongly it contracts)."""
    V = v0[None, :] / np.linalg.norm(v0)
    P = M / np.max(np.abs(M))
    while V.shape[0] < K + 1:
        W = V @ P.T
        V = np.concatenate([V, W / np.linalg.norm(W, axis=1, keepdims=True)])
        P = P @ P
        P = P / np.max(np.abs(P))
    return V[: K + 1]


@_quiet
def closed_run(par, S: int, K: int, t0: float, samples_steps: int | None = None):
    """K cycles from the maps, S samples per cycle (the compiled ``closed_run``'s outputs): (info, Tt (K S + 1,),
    X (K S + 1, 9), U, Pn (K + 1, 9)); a status other than ok returns only ``info``."""
    par = np.asarray(par, dtype=float)
    info = np.full(N_SCAL + 1, np.nan)
    out, Ys, poses = point(par) if _valid(par) else (None, None, None)
    if out is None:
        info[SCAL_STATUS] = ST_INVALID
        return info, None, None, None, None
    info[:N_SCAL] = out[O_SCAL : O_SCAL + N_SCAL]
    if info[SCAL_STATUS] != ST_OK:
        return info, None, None, None, None
    phi10, K1, K2 = par[PAR.slice("PHI1")], par[PAR.slice("K1")], par[PAR.slice("K2")]
    eps, om, rb, L, d = (float(par[i]) for i in (P_EPS, P_OM, P_RB, P_L, P_D))
    n, T = int(info[SCAL_STEPS]), _PI2 / om
    if n % S:
        # the samples must fall on step ends: refine to the next multiple of S (more steps, smaller error)
        n = S * (-(-n // S))
        Ys, poses, *_ = integrate(phi10, K1, K2, eps, om, rb, L, d, n, T, want_margin=False)
    info[N_SCAL] = n
    m = np.arange(1, S + 1) * (n // S)
    tj = np.arange(S + 1) * T / S
    phi1, uu = roots_and_rates(phi10, K1, K2, eps, om, tj)
    phi1[S] = phi10  # the roots return exactly
    X = np.empty((K * S + 1, 9))
    Tt = t0 + np.concatenate([[0.0], (np.arange(K)[:, None] * T + tj[None, 1:]).ravel()])
    U = np.concatenate([uu[:1], np.tile(uu[1:], (K, 1))])
    X[0, :6] = np.concatenate([phi10, par[P_H0 : P_H0 + 3]])
    X[0, 6:] = par[P_POSE0 : P_POSE0 + 3]
    X[1:, :3] = np.tile(phi1[1:], (K, 1))
    _pose_samples(X, poses, m, K, S)
    for b in range(3):
        _hinge_samples(X, Ys, b, m, K, S)
    return info, Tt, X, U, X[::S].copy()


def _pose_samples(X, poses, m, K, S) -> None:
    """World pose at every sample: W_k g(tau), W_k the cycle start (W_{k+1} = W_k g, sequential sums)."""
    g = poses[-1]
    th = X[0, 8] + np.concatenate([[0.0], np.cumsum(np.full(K, g[2]))])
    ct, st = np.cos(th[:-1]), np.sin(th[:-1])
    x = X[0, 6] + np.concatenate([[0.0], np.cumsum(ct * g[0] - st * g[1])])
    y = X[0, 7] + np.concatenate([[0.0], np.cumsum(st * g[0] + ct * g[1])])
    gx, gy, gt = poses[m, 0], poses[m, 1], poses[m, 2]
    X[1:, 6] = (x[:-1, None] + ct[:, None] * gx - st[:, None] * gy).ravel()
    X[1:, 7] = (y[:-1, None] + st[:, None] * gx + ct[:, None] * gy).ravel()
    X[1:, 8] = (th[:-1, None] + gt).ravel()
    X[S::S, 6], X[S::S, 7], X[S::S, 8] = x[1:], y[1:], th[1:]


def _hinge_samples(X, Ys, b, m, K, S) -> None:
    """Branch b's continuous hinge angle at every sample: within a cycle unwrapped from the previous sample,
    at the cycle's end the wrapped increment plus the arc's integer turns (exactly the lifted increment)."""
    h0 = X[0, 3 + b]
    V = _cycle_vectors(Ys[-1, b], np.array([np.sin(0.5 * h0), np.cos(0.5 * h0)]), K)  # (K+1, 2)
    start = wrap(2.0 * np.arctan2(V[:, 0], V[:, 1]))
    start[0] = wrap(h0)
    brk, turns = _arc_turns(Ys, b)
    arc = np.zeros(K, dtype=int)
    if brk.size == 2:
        span = (brk[1] - brk[0]) % _PI2
        arc = np.where((start[:-1] - brk[0]) % _PI2 < span, 0, 1)
    W = np.einsum("jqr,kr->kjq", Ys[m, b], V[:-1])  # (K, S, 2) the vectors at the samples
    ang = 2.0 * np.arctan2(W[..., 0], W[..., 1])
    inc = wrap(ang[:, -1] - start[:-1]) + _PI2 * turns[arc]
    hinge = h0 + np.concatenate([[0.0], np.cumsum(inc)])
    prev = np.concatenate([start[:-1, None], ang[:, : S - 2]], axis=1)[:, : S - 1]  # the previous sample's angle
    rows = hinge[:-1, None] + np.cumsum(wrap(ang[:, : S - 1] - prev), axis=1)
    full = np.concatenate([rows, hinge[1:, None]], axis=1)
    X[1:, 3 + b] = full.ravel()


@_quiet
def state_at(par, tau: float, steps: int = 64) -> np.ndarray:
    """xi(tau) within the first cycle, from the fundamental solution over [0, tau] (the start hinges at
    par[P_H0 :], the start pose at par[P_POSE0 :])."""
    xi0 = np.concatenate([par[PAR.slice("PHI1")], par[P_H0 : P_H0 + 3], par[P_POSE0 : P_POSE0 + 3]])
    if tau == 0.0:
        return xi0
    phi10, K1, K2 = par[PAR.slice("PHI1")], par[PAR.slice("K1")], par[PAR.slice("K2")]
    eps, om, rb, L, d = (float(par[i]) for i in (P_EPS, P_OM, P_RB, P_L, P_D))
    Ys, poses, *_ = integrate(phi10, K1, K2, eps, om, rb, L, d, steps, float(tau), want_margin=False)
    return _state_from(xi0, roots_and_rates(phi10, K1, K2, eps, om, np.array([tau]))[0][0], Ys, poses[-1])


def _state_from(xi0, phi1, Ys, g) -> np.ndarray:
    """The state from xi0 at the end of Ys: roots ``phi1``, hinges lifted continuously through the step ends
    (phi = 2 atan2(y1, y2), so dphi = -2 d arg y), pose xi0's pose times g."""
    out = np.empty(9)
    out[:3] = phi1
    for b in range(3):
        out[3 + b] = xi0[3 + b] - 2.0 * lift(Ys, b, np.sin(xi0[3 + b] / 2), np.cos(xi0[3 + b] / 2))
    c, s = np.cos(xi0[8]), np.sin(xi0[8])
    out[6:] = [xi0[6] + c * g[0] - s * g[1], xi0[7] + s * g[0] + c * g[1], xi0[8] + g[2]]
    return out


# ---------------------------------------------------------------------------------------------------
# Case 1: the roots' and hinges' fundamental matrices with the explicit DOP853 weights (as the compiled
# case1_point: each hinge depends on its root's trajectory nonlinearly, which rules out the linear solve)


def _case1_rhs(t, Y, K1, K2, eps, om, th0, rb, L, d, v0):
    """d/dt of Y (8, 3): rows R00 R01 R10 R11 H00 H01 H10 H11, columns the branches; R' = X_root R,
    H' = X_hinge(phi_1(t)) H with X = [[c/2, (a+b)/2], [-(a-b)/2, -c/2]] (see the kernel's _case1_rhs: the
    body-frame base velocity v = R(theta0(t))^T u_xy, the root's angle that of R_b v0_b)."""
    c, s = math.cos(om * t), math.sin(om * t)
    a = eps * om
    ux, uy, w = (a * (K2[q] * c - K1[q] * s) for q in range(3))
    th = th0 + eps * (K1[2] * (c - 1.0) + K2[2] * s)
    ct, st = math.cos(th), math.sin(th)
    vx, vy = ct * ux + st * uy, -st * ux + ct * uy
    cb, sb = BETA
    br = -((-sb * vx + cb * vy) + w * rb) / d
    cr = (cb * vx + sb * vy) / d
    out = np.empty_like(Y)
    x00, x01, x10 = 0.5 * cr, 0.5 * (br - w), 0.5 * (w + br)  # a = -w: (a+b)/2, -(a-b)/2
    out[0:2] = x00 * Y[0:2] + x01 * Y[2:4]
    out[2:4] = x10 * Y[0:2] - x00 * Y[2:4]
    y1 = Y[0] * v0[0] + Y[1] * v0[1]
    y2 = Y[2] * v0[0] + Y[3] * v0[1]
    r2 = y1 * y1 + y2 * y2
    cf, sf = (y2 * y2 - y1 * y1) / r2, 2.0 * y1 * y2 / r2
    sh = -w + br * cf + cr * sf + w
    chh = ((cb * cf - sb * sf) * vx + (sb * cf + cb * sf) * vy + w * rb * sf) / d
    bh = -(L - d) * sh / d
    h00, h01, h10 = 0.5 * chh, 0.5 * (bh - sh), -0.5 * (-sh - bh)
    out[4:6] = h00 * Y[4:6] + h01 * Y[6:8]
    out[6:8] = h10 * Y[4:6] - h00 * Y[6:8]
    return out


def case1_integrate(K1, K2, eps, om, th0, rb, L, d, v0, n, tab):
    """One Case-1 cycle in n DOP853 steps: the root and hinge matrices at every step end (n+1, 3, 2, 2) each."""
    tab_a, tab_b, tab_c = tab
    h = _PI2 / om / n
    K1, K2 = [float(x) for x in K1], [float(x) for x in K2]
    v0 = np.ascontiguousarray(np.asarray(v0, dtype=float).T)  # (2, 3)
    Y = np.zeros((8, 3))
    Y[[0, 3, 4, 7]] = 1.0
    out = np.empty((n + 1, 8, 3))
    out[0] = Y
    ns = tab_b.size
    ks = np.empty((ns, 24))
    ha, hb = h * tab_a, h * tab_b
    for k in range(n):
        t0 = k * h
        for st in range(ns):
            ys = (Y.ravel() + ha[st, :st] @ ks[:st]).reshape(8, 3) if st else Y
            ks[st] = _case1_rhs(t0 + tab_c[st] * h, ys, K1, K2, eps, om, th0, rb, L, d, v0).ravel()
        Y = Y + (hb @ ks).reshape(8, 3)
        out[k + 1] = Y
    M = out.reshape(n + 1, 2, 2, 2, 3).transpose(1, 0, 4, 2, 3)  # (root/hinge, k, branch, 2, 2)
    return np.ascontiguousarray(M[0]), np.ascontiguousarray(M[1])


@_quiet
def case1_point(xi0, K1, K2, eps, om, rb, L, d, tab, tol, ptol):
    """Case-1 maps of one gait from ``xi0`` (the compiled case1_point's outputs): (M (6, 2, 2), cls (6,), fp,
    mult, lam (6, 2), rot (6,), dphi (6,), scal (N_SCAL,)); rows 0-2 the roots, 3-5 the hinges."""
    M, fp, mult, lam = np.full((6, 2, 2), np.nan), *(np.full((6, 2), np.nan) for _ in range(3))
    cls, rot, dphi, scal = np.full(6, CLASS_NONE), np.full(6, np.nan), np.full(6, np.nan), np.full(N_SCAL, np.nan)
    xi0, K1, K2 = (np.asarray(x, dtype=float) for x in (xi0, K1, K2))
    ok = np.isfinite(eps) and eps >= 0.0 and np.isfinite(om) and om > 0.0
    ok = ok and all(np.isfinite(x) and x > 0.0 for x in (rb, L, d))
    if not (ok and np.all(np.isfinite(xi0[:9])) and np.all(np.isfinite(K1)) and np.all(np.isfinite(K2))):
        scal[SCAL_STATUS] = ST_INVALID
        return M, cls, fp, mult, lam, rot, dphi, scal
    v0 = np.stack([np.sin(0.5 * xi0[:3]), np.cos(0.5 * xi0[:3])], axis=1)
    args = (K1, K2, eps, om, xi0[8], rb, L, d, v0)
    na = C1_LADDER[0]
    Yr, Yh = case1_integrate(*args, na, tab)
    err, nb, pz = np.inf, na, np.zeros(3)
    for nb in C1_LADDER[1:]:
        Yr2, Yh2 = case1_integrate(*args, nb, tab)
        ch = max(_change(Yr[na], pz, Yr2[nb], pz), _change(Yh[na], pz, Yh2[nb], pz))
        err = ch / ((nb / na) ** 8 - 1.0)
        if err <= tol and ch <= 1e-8:
            break
        Yr, Yh, na = Yr2, Yh2, nb
    scal[SCAL_STEPS], scal[SCAL_ERR] = nb, err
    det = [Y[-1, :, 0, 0] * Y[-1, :, 1, 1] - Y[-1, :, 0, 1] * Y[-1, :, 1, 0] for Y in (Yr2, Yh2)]
    if not (err <= UNRESOLVED_ERR and np.all(np.abs(np.concatenate(det) - 1.0) <= UNRESOLVED_DET)):
        scal[SCAL_STATUS] = ST_UNRESOLVED
        return M, cls, fp, mult, lam, rot, dphi, scal
    scal[SCAL_STATUS] = ST_OK
    for q in range(3):
        for j, Y in enumerate((Yr2, Yh2)):
            row = q + 3 * j
            M[row] = Y[-1, q]
            cls[row], rot[row], fp[row], mult[row], lam[row] = classify(Y, q, ptol)
        dphi[q] = -2.0 * lift(Yr2, q, v0[q, 0], v0[q, 1])
        dphi[3 + q] = -2.0 * lift(Yh2, q, np.sin(0.5 * xi0[3 + q]), np.cos(0.5 * xi0[3 + q]))
    return M, cls, fp, mult, lam, rot, dphi, scal
