"""Compiled kernels of the maps: the root loop's postures (Case 2).  The roots follow the gait in closed form
(eq. (14)), the body twist solves the proximal 3x3 block (eq. (8)), each hinge's Riccati coefficients (a, b,
c) of (M1) follow (:mod:`trident_cli.maps.joint_maps` derives them), and the loop's singularity margin is the
block's smallest singular value.  Generic over real or complex roots where noted (the first order's
complex step).  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.maps._layout import BETA, MARGIN_PARABOLA_ITERS, P_D, P_EPS, P_K1, P_K2, P_OM, P_PHI1, P_RB
from trident_cli.model._twist import proximal_twist


@njit(cache=True, error_model="numpy")
def twist_case2(phi1, u, rb, d, beta, tw, cpsi, spsi, cphi, sphi):
    """Body twist (vx, vy, omega) into ``tw`` from the three proximal wheels, A_prox [v, w] = -d u.

    Also writes cos/sin of psi_i1 = beta_i + phi_i1 and of phi_i1.  Returns the block's determinant.
    Generic over real or complex ``phi1`` (complex step for the first-order brackets).
    """
    for i in range(3):
        cphi[i] = np.cos(phi1[i])
        sphi[i] = np.sin(phi1[i])
        cb = beta[0, i]
        sb = beta[1, i]
        cpsi[i] = cb * cphi[i] - sb * sphi[i]
        spsi[i] = sb * cphi[i] + cb * sphi[i]
    # rows [n_i, e_i . W_i1] with n = (-sin psi, cos psi), e . W = rb cos(phi_i1) + d
    tw[0], tw[1], tw[2], det = proximal_twist(
        -spsi[0],
        cpsi[0],
        rb * cphi[0] + d,
        -spsi[1],
        cpsi[1],
        rb * cphi[1] + d,
        -spsi[2],
        cpsi[2],
        rb * cphi[2] + d,
        -d * u[0],
        -d * u[1],
        -d * u[2],
    )
    return det


@njit(cache=True, error_model="numpy")
def _node_margin(det, cpsi, spsi, cphi, rb, d):
    """sigma_min of the proximal block from the node's cos/sin (as :func:`prox_margin`, no trig)."""
    return _margin_rows(
        -spsi[0], cpsi[0], rb * cphi[0] + d, -spsi[1], cpsi[1], rb * cphi[1] + d, -spsi[2], cpsi[2], rb * cphi[2] + d
    )[1]


@njit(cache=True, error_model="numpy")
def hinge_abc(u, tw, cpsi, spsi, sphi, rb, L, d, coef):
    """(a, b, c) of every hinge: s = phidot_i1 + omega, a = -s, b = -(L - d) s / d,
    c = (e_i1 . v + omega rb sin phi_i1) / d (see maps.py for the derivation)."""
    for i in range(3):
        s = u[i] + tw[2]
        coef[3 * i] = -s
        coef[3 * i + 1] = -(L - d) * s / d
        coef[3 * i + 2] = (cpsi[i] * tw[0] + spsi[i] * tw[1] + tw[2] * rb * sphi[i]) / d


@njit(cache=True, error_model="numpy")
def gait_roots(phi10, K1, K2, eps, om, t, phi1, u):
    """phi_.1(t) = phi_.1(0) + eps (K1 (cos wt - 1) + K2 sin wt) and u(t) = eps w (-K1 sin wt + K2 cos wt)."""
    gait_roots_cs(phi10, K1, K2, eps, om, np.cos(om * t), np.sin(om * t), phi1, u)


@njit(cache=True, error_model="numpy")
def gait_roots_cs(phi10, K1, K2, eps, om, c, s, phi1, u):
    """:func:`gait_roots` from c = cos(wt), s = sin(wt) (the node phases do not depend on the gait)."""
    for k in range(3):
        phi1[k] = phi10[k] + eps * (K1[k] * (c - 1.0) + K2[k] * s)
        u[k] = eps * om * (-K1[k] * s + K2[k] * c)


@njit(cache=True, error_model="numpy")
def sym3_max_eig(b00, b01, b02, b11, b12, b22):
    """Largest eigenvalue of a symmetric 3x3 matrix (trigonometric closed form, well conditioned)."""
    p1 = b01 * b01 + b02 * b02 + b12 * b12
    q = (b00 + b11 + b22) / 3.0
    p2 = (b00 - q) ** 2 + (b11 - q) ** 2 + (b22 - q) ** 2 + 2.0 * p1
    if p2 <= 0.0:
        return q
    p = np.sqrt(p2 / 6.0)
    m00 = (b00 - q) / p
    m11 = (b11 - q) / p
    m22 = (b22 - q) / p
    m01 = b01 / p
    m02 = b02 / p
    m12 = b12 / p
    r = 0.5 * (m00 * (m11 * m22 - m12 * m12) - m01 * (m01 * m22 - m12 * m02) + m02 * (m01 * m12 - m11 * m02))
    r = min(1.0, max(-1.0, r))
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0)


@njit(cache=True, error_model="numpy")
def prox_margin(phi1, rb, d, beta):
    """(det, smallest singular value) of the proximal block at roots ``phi1``; ``beta`` (2, 3) holds
    cos and sin of the vertex angles.

    sigma_min = |det| / sigma_max(adj A): the largest singular value is well conditioned, whereas the
    smallest computed directly from A^T A would lose half its digits near a singular posture.
    """
    c0 = np.cos(phi1[0])
    s0 = np.sin(phi1[0])
    c1 = np.cos(phi1[1])
    s1 = np.sin(phi1[1])
    c2 = np.cos(phi1[2])
    s2 = np.sin(phi1[2])
    return _margin_rows(
        -(beta[1, 0] * c0 + beta[0, 0] * s0),
        beta[0, 0] * c0 - beta[1, 0] * s0,
        rb * c0 + d,
        -(beta[1, 1] * c1 + beta[0, 1] * s1),
        beta[0, 1] * c1 - beta[1, 1] * s1,
        rb * c1 + d,
        -(beta[1, 2] * c2 + beta[0, 2] * s2),
        beta[0, 2] * c2 - beta[1, 2] * s2,
        rb * c2 + d,
    )


@njit(cache=True, error_model="numpy")
def _margin_rows(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    """(det, sigma_min) of the 3x3 matrix with these entries (see :func:`prox_margin`)."""
    # cofactor matrix
    k00 = a11 * a22 - a12 * a21
    k01 = a12 * a20 - a10 * a22
    k02 = a10 * a21 - a11 * a20
    k10 = a02 * a21 - a01 * a22
    k11 = a00 * a22 - a02 * a20
    k12 = a01 * a20 - a00 * a21
    k20 = a01 * a12 - a02 * a11
    k21 = a02 * a10 - a00 * a12
    k22 = a00 * a11 - a01 * a10
    det = a00 * k00 + a01 * k01 + a02 * k02
    lam = sym3_max_eig(
        k00 * k00 + k10 * k10 + k20 * k20,
        k00 * k01 + k10 * k11 + k20 * k21,
        k00 * k02 + k10 * k12 + k20 * k22,
        k01 * k01 + k11 * k11 + k21 * k21,
        k01 * k02 + k11 * k12 + k21 * k22,
        k02 * k02 + k12 * k12 + k22 * k22,
    )
    if lam <= 0.0:
        return det, 0.0
    return det, abs(det) / np.sqrt(lam)


@njit(cache=True, error_model="numpy")
def _loop_margin_at(phi10, K1, K2, eps, om, t, rb, d, beta, phi1, u):
    gait_roots(phi10, K1, K2, eps, om, t, phi1, u)
    return prox_margin(phi1, rb, d, beta)[1]


@njit(cache=True, error_model="numpy")
def loop_margin(par, nodes, m):
    """Smallest singularity margin over the root loop of gait ``par`` (:data:`PAR`) from the first ``m``
    nodes of ``nodes`` (3, >= m): the proximal determinant, the margin and the time at each node; and when.

    A change of sign (or a zero) of the proximal determinant between nodes is a crossing: margin 0.
    Otherwise the smallest of the node margins (computed during the integration, SVD-free:
    :func:`_node_margin`), then successive parabolic interpolation
    between the neighbours of the best node (the margin is smooth there).  Returns (margin, time).
    """
    phi10, K1, K2 = par[P_PHI1 : P_PHI1 + 3], par[P_K1 : P_K1 + 3], par[P_K2 : P_K2 + 3]
    eps, om, rb, d = par[P_EPS], par[P_OM], par[P_RB], par[P_D]
    dets, fro2, t_nodes = nodes[0], nodes[1], nodes[2]
    phi1 = np.empty(3)
    u = np.empty(3)
    sgn0 = dets[0]
    for k in range(m):
        if not dets[k] * sgn0 > 0.0:
            return 0.0, t_nodes[k]
    T = 2.0 * np.pi / om
    kb = 0
    best = np.inf
    for k in range(m):
        if fro2[k] < best:
            best = fro2[k]
            kb = k
    # successive parabolic interpolation on the bracket of the best node's neighbours (the margin is
    # smooth and quadratic at its minimum); a vertex outside the bracket ends the refinement
    xa = t_nodes[kb - 1] if kb > 0 else t_nodes[m - 1] - T
    xc = t_nodes[kb + 1] if kb < m - 1 else t_nodes[0] + T
    xb = t_nodes[kb]
    fa = _loop_margin_at(phi10, K1, K2, eps, om, xa, rb, d, BETA, phi1, u)
    fb = best
    fc = _loop_margin_at(phi10, K1, K2, eps, om, xc, rb, d, BETA, phi1, u)
    tb = xb
    for _ in range(MARGIN_PARABOLA_ITERS):
        den = (xb - xa) * (fb - fc) - (xb - xc) * (fb - fa)
        if den == 0.0:
            break
        xv = xb - 0.5 * ((xb - xa) ** 2 * (fb - fc) - (xb - xc) ** 2 * (fb - fa)) / den
        if not (xa < xv < xc) or xv == xb:
            break
        fv = _loop_margin_at(phi10, K1, K2, eps, om, xv, rb, d, BETA, phi1, u)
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
            best = fb
            tb = xb
    return best, tb % T
