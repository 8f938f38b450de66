"""Compiled kernels of the maps: angles and the classification of a one-cycle Mobius matrix (hyperbolic,
parabolic, elliptic or identity), its fixed points, multipliers and rotation number (the mathematics is in
:mod:`trident_cli.maps.joint_maps`).  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.maps._layout import CLASS_ELLIPTIC, CLASS_HYPERBOLIC, CLASS_IDENTITY, CLASS_NONE, CLASS_PARABOLIC


@njit(cache=True, error_model="numpy")
def wrap(a):
    """The angle ``a`` wrapped to [-pi, pi) (the compiled twin of :func:`trident_cli.model.geometry.wrap`)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, error_model="numpy")
def vector_angle(w0, w1):
    """The hinge angle phi = 2 atan2(y1, y2) of the vector (w0, w1)."""
    return 2.0 * np.arctan2(w0, w1)


@njit(cache=True, error_model="numpy")
def lift_vector(Ys, b, v0, v1, s00, s01, s10, s11):
    """Continuous arg of S Y_k v over the step ends k (S = [[s00, s01], [s10, s11]]): total change."""
    n = Ys.shape[0] - 1
    prev = 0.0
    tot = 0.0
    for k in range(n + 1):
        w0 = Ys[k, b, 0, 0] * v0 + Ys[k, b, 0, 1] * v1
        w1 = Ys[k, b, 1, 0] * v0 + Ys[k, b, 1, 1] * v1
        ang = np.arctan2(s10 * w0 + s11 * w1, s00 * w0 + s01 * w1)
        if k > 0:
            tot += wrap(ang - prev)
        prev = ang
    return tot


@njit(cache=True, error_model="numpy")
def _eigvec(e, be, ga, sq_signed):
    """A null vector of M - lam I for lam = tr/2 + sq_signed (e = (alpha - delta)/2), from the row of
    larger norm (so that z = infinity is not lost).  alpha - lam = e - sq_signed and delta - lam =
    -e - sq_signed are formed without subtracting nearly equal eigenvalue and diagonal entries."""
    r0a = e - sq_signed
    r1b = -e - sq_signed
    if r0a * r0a + be * be >= ga * ga + r1b * r1b:
        return be, -r0a
    return r1b, -ga


@njit(cache=True, error_model="numpy")
def classify(Ys, b, parabolic_tol, fp, mult, fp_lam):
    """Classify branch ``b``'s one-cycle matrix M = Ys[-1, b]; returns (class, rotation number).

    (tr^2 - 4) / 4 = ((alpha - delta)/2)^2 + beta gamma (det M = 1), computed in that form: no
    cancellation near |tr| = 2, where the Fig. 5 maps live.  Hyperbolic (> tol): ``fp`` = [attractor,
    repeller] angles (phi = 2 atan2(y1, y2) of the eigenvectors), ``mult`` = [1/lam_big^2, 1/lam_small^2]
    (the Mobius derivative 1/(gamma z + delta)^2 = 1/lam^2).  Parabolic (within tol): one double fixed
    point, multiplier 1.  Elliptic: none (NaN).  The rotation number (turns of phi per cycle) is the
    continuous lift of the angle: at the fixed point for maps with one, otherwise through the conjugacy
    S M S^-1 = rotation, S the square root of the invariant form.
    """
    n = Ys.shape[0] - 1
    al = Ys[n, b, 0, 0]
    be = Ys[n, b, 0, 1]
    ga = Ys[n, b, 1, 0]
    de = Ys[n, b, 1, 1]
    tr = al + de
    fp[0] = np.nan
    fp[1] = np.nan
    mult[0] = np.nan
    mult[1] = np.nan
    fp_lam[0] = np.nan
    fp_lam[1] = np.nan
    if not (np.isfinite(tr) and np.isfinite(be) and np.isfinite(ga)):
        return CLASS_NONE, np.nan
    e = 0.5 * (al - de)
    disc = e * e + be * ga
    sgn = 1.0 if tr > 0 else -1.0
    if abs(disc) <= parabolic_tol:
        off = abs(e) + abs(be) + abs(ga)
        if off <= parabolic_tol:
            return CLASS_IDENTITY, (0.0 if tr > 0 else np.nan)
        v0, v1 = _eigvec(e, be, ga, 0.0)
        fp[0] = wrap(2.0 * np.arctan2(v0, v1))
        mult[0] = 1.0
        fp_lam[0] = sgn
        tot = lift_vector(Ys, b, v0, v1, 1.0, 0.0, 0.0, 1.0)
        return CLASS_PARABOLIC, -tot / np.pi
    if disc > 0.0:
        sq = np.sqrt(disc)
        lam_big = 0.5 * tr + sgn * sq
        lam_small = 1.0 / lam_big
        v0, v1 = _eigvec(e, be, ga, sgn * sq)
        w0, w1 = _eigvec(e, be, ga, -sgn * sq)
        fp[0] = wrap(2.0 * np.arctan2(v0, v1))
        fp[1] = wrap(2.0 * np.arctan2(w0, w1))
        mult[0] = 1.0 / (lam_big * lam_big)
        mult[1] = 1.0 / (lam_small * lam_small)
        fp_lam[0] = lam_big
        fp_lam[1] = lam_small
        tot = lift_vector(Ys, b, v0, v1, 1.0, 0.0, 0.0, 1.0)
        return CLASS_HYPERBOLIC, -tot / np.pi
    # elliptic: Q = +-J (M - M^-1) is an invariant definite form (M^T Q M = Q); S = sqrt(Q)
    q00 = 2.0 * ga
    q01 = de - al
    q11 = -2.0 * be
    if q00 < 0.0:
        q00 = -q00
        q01 = -q01
        q11 = -q11
    sd = np.sqrt(max(q00 * q11 - q01 * q01, 0.0))
    nrm = np.sqrt(q00 + q11 + 2.0 * sd)
    s00 = (q00 + sd) / nrm
    s01 = q01 / nrm
    s11 = (q11 + sd) / nrm
    # R = S M S^-1 is a rotation by theta_r; the lifted angle of S Y(t) e is theta_r + 2 pi k exactly
    inv = 1.0 / (s00 * s11 - s01 * s01)
    m00 = s00 * al + s01 * ga
    m10 = s01 * al + s11 * ga
    # first column of R = S M S^-1: (S M) times first column of S^-1 = (s11, -s01) * inv
    r00 = (m00 * s11 - (s00 * be + s01 * de) * s01) * inv
    r10 = (m10 * s11 - (s01 * be + s11 * de) * s01) * inv
    th_r = np.arctan2(r10, r00)
    tot = lift_vector(Ys, b, 1.0, 0.0, s00, s01, s01, s11)
    k = np.round((tot - th_r) / (2.0 * np.pi))
    return CLASS_ELLIPTIC, -(th_r + 2.0 * np.pi * k) / np.pi
