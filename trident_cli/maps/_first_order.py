"""Compiled kernels of the maps: the first order (eq. (19)-(22), (25)), Delta phi_i2 = pi eps^2 (A + B cos phi
+ C sin phi) per branch: the coefficients from the sl(2) bracket of the hinge generators, the roots on the
circle, and the stable equilibrium nearest a given hinge.  The one implementation of the N = 2, Case-2 first
order: :mod:`trident_cli.maps._numpy` and :func:`trident_cli.analysis.stability.first_order_equilibria`
follow it.  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.maps._classify import wrap
from trident_cli.maps._layout import COMPLEX_STEP
from trident_cli.maps._posture import hinge_abc, twist_case2


@njit(cache=True, error_model="numpy")
def _hinge_generator_c(phi1c, uvec, rb, L, d, beta, out):
    """(a, b, c) of the three hinges for input ``uvec`` at complex roots (complex step)."""
    tw = np.empty(3, dtype=np.complex128)
    cpsi = np.empty(3, dtype=np.complex128)
    spsi = np.empty(3, dtype=np.complex128)
    cphi = np.empty(3, dtype=np.complex128)
    sphi = np.empty(3, dtype=np.complex128)
    uc = np.empty(3, dtype=np.complex128)
    for k in range(3):
        uc[k] = uvec[k]
    twist_case2(phi1c, uc, rb, d, beta, tw, cpsi, spsi, cphi, sphi)
    hinge_abc(uc, tw, cpsi, spsi, sphi, rb, L, d, out)


@njit(cache=True, error_model="numpy")
def first_order_abc(phi10, K1, K2, rb, L, d, beta, abc):
    """Per branch (A, B, C) (3, 3) of the hinge row of [g_bar1, g_bar2] (eq. (25), without pi eps^2).

    With g_bar_m's hinge row alpha_m + beta_m cos + gamma_m sin (coefficients of phi_.1) and its root
    rows K_m, [g1, g2]^h = D_K1 g2^h - D_K2 g1^h + (d g2^h / d phi) g1^h - (d g1^h / d phi) g2^h; the
    last two terms are the sl(2) bracket: constant beta1 gamma2 - beta2 gamma1, cos (alpha1 gamma2 -
    alpha2 gamma1), sin (alpha2 beta1 - alpha1 beta2).  D_K by complex step (exact to rounding).
    """
    pc = np.empty(3, dtype=np.complex128)
    g1 = np.empty(9, dtype=np.complex128)
    g2 = np.empty(9, dtype=np.complex128)
    dK1g2 = np.empty(9, dtype=np.complex128)
    dK2g1 = np.empty(9, dtype=np.complex128)
    for k in range(3):
        pc[k] = phi10[k]
    _hinge_generator_c(pc, K1, rb, L, d, beta, g1)
    _hinge_generator_c(pc, K2, rb, L, d, beta, g2)
    for k in range(3):
        pc[k] = phi10[k] + 1j * COMPLEX_STEP * K1[k]
    _hinge_generator_c(pc, K2, rb, L, d, beta, dK1g2)
    for k in range(3):
        pc[k] = phi10[k] + 1j * COMPLEX_STEP * K2[k]
    _hinge_generator_c(pc, K1, rb, L, d, beta, dK2g1)
    for i in range(3):
        a1 = g1[3 * i].real
        b1 = g1[3 * i + 1].real
        c1 = g1[3 * i + 2].real
        a2 = g2[3 * i].real
        b2 = g2[3 * i + 1].real
        c2 = g2[3 * i + 2].real
        for q in range(3):
            abc[i, q] = (dK1g2[3 * i + q].imag - dK2g1[3 * i + q].imag) / COMPLEX_STEP
        abc[i, 0] += b1 * c2 - b2 * c1
        abc[i, 1] += a1 * c2 - a2 * c1
        abc[i, 2] += a2 * b1 - a1 * b2


@njit(cache=True, error_model="numpy")
def first_order_roots(A, B, C, scale, marg_tol, roots, slopes):
    """Roots of A + B cos + C sin on the circle and the slopes Delta' there (already scaled).

    Returns the number of roots (0, 1 = double root, 2).  A double root (R = |A| within the tolerance)
    gets slope 0: marginal.
    """
    R = np.sqrt(B * B + C * C)
    roots[0] = np.nan
    roots[1] = np.nan
    slopes[0] = np.nan
    slopes[1] = np.nan
    if R == 0.0 or abs(A) > R * (1.0 + 1e-12):
        return 0
    c0 = np.arctan2(C, B)
    if abs(abs(A) - R) <= marg_tol * R:
        roots[0] = wrap(c0 + (np.pi if A > 0 else 0.0))
        slopes[0] = 0.0
        return 1
    w = np.arccos(min(1.0, max(-1.0, -A / R)))
    for q in range(2):
        r = c0 + (w if q == 0 else -w)
        roots[q] = wrap(r)
        slopes[q] = scale * (-B * np.sin(r) + C * np.cos(r))
    return 2


@njit(cache=True, error_model="numpy")
def first_order_pick(abc, eps, K1, K2, near, out_h):
    """The stable first-order equilibrium nearest ``near`` (per branch, the decoupled roots) into
    ``out_h`` and its spectral radius; NaN when some branch has no stable root.  Marginal (double
    roots, or |1 + Delta'| within min(1e-9, 1e-6 pi eps^2 |K1||K2|) of 1) is not stable, as in
    :func:`trident_cli.analysis.stability.first_order_equilibria`."""
    scale = np.pi * eps * eps
    nk1 = np.sqrt(K1[0] ** 2 + K1[1] ** 2 + K1[2] ** 2)
    nk2 = np.sqrt(K2[0] ** 2 + K2[1] ** 2 + K2[2] ** 2)
    marg = min(1e-9, 1e-6 * scale * (nk1 * nk2 + 1e-300))
    roots = np.empty(2)
    slopes = np.empty(2)
    rho = 0.0
    for i in range(3):
        nr = first_order_roots(scale * abc[i, 0], scale * abc[i, 1], scale * abc[i, 2], 1.0, 1e-9, roots, slopes)
        best = np.inf
        pick = np.nan
        a_pick = np.nan
        if nr == 2:
            for q in range(2):
                a = abs(1.0 + slopes[q])
                if a < 1.0 - marg:
                    dist = abs(wrap(roots[q] - near[i]))
                    if dist < best:
                        best = dist
                        pick = roots[q]
                        a_pick = a
        if not np.isfinite(pick):
            for q in range(3):
                out_h[q] = np.nan
            return np.nan
        out_h[i] = pick
        rho = max(rho, a_pick)
    return rho
