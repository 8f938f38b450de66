"""Compiled (numba) kernels of the closed-form one-cycle maps (two links per branch).

Nothing here is public API: :mod:`trident_cli.maps.joint_maps` wraps it and documents the mathematics.  Layout
of the per-branch joint equation phi_dot = a + b cos(phi) + c sin(phi): the coefficients (a, b, c) of
branch i are ``coef[3*i : 3*i+3]``; the Mobius generator is X = [[c/2, (a+b)/2], [-(a-b)/2, -c/2]].

Case 2 integrates the three hinge fundamental matrices and the body-frame pose with Gauss-Legendre
collocation (s stages, order 2s): the hinge systems are linear, so each step is one small linear
solve, and the collocation of a linear Hamiltonian (sl(2) = sp(2)) system keeps det Y = 1 exactly.
Case 1 couples each hinge to its root's trajectory nonlinearly, so it uses the explicit DOP853 weights.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from trident_cli.model._twist import proximal_twist

CLS_HYPERBOLIC = 0
CLS_PARABOLIC = 1
CLS_ELLIPTIC = 2
CLS_IDENTITY = 3
CLS_NONE = -1

ST_OK = 0
ST_SINGULAR = 1
ST_INVALID = 2
ST_UNRESOLVED = 3
#: Above this estimated error per cycle at the ladder's top the maps are not reported (status 3): the
#: loop passes so close to a singular posture that 256 steps do not resolve it.
UNRESOLVED_ERR = 1e-9
#: ... or when a one-cycle matrix's computed determinant is off 1 by more than this: its entries are so
#: large (an extremely strong contraction) that rounding has erased the small singular value, and the
#: trace no longer classifies it.
UNRESOLVED_DET = 1e-6


@njit(cache=True, error_model="numpy")
def _unimodular(Y, n):
    """Every branch's Y[n] has det 1 within UNRESOLVED_DET."""
    for b in range(3):
        det = Y[n, b, 0, 0] * Y[n, b, 1, 1] - Y[n, b, 0, 1] * Y[n, b, 1, 0]
        if not abs(det - 1.0) <= UNRESOLVED_DET:
            return False
    return True


COMPLEX_STEP = 1e-100
#: Parabolic-interpolation steps refining the loop's smallest margin between the best node's neighbours
#: (superlinear on the smooth minimum; the test compares with simulate.loop_min_margin to 1e-5 relative).
MARGIN_PARABOLA_ITERS = 6


# ---------------------------------------------------------------------------------------------
# coefficients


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


# ---------------------------------------------------------------------------------------------
# Case 2: Gauss-Legendre collocation of the hinge fundamental matrices and the pose


@njit(cache=True, error_model="numpy")
def gl_step_propagator(G, h, gl_a, gl_b, Mw, Rw, Phi):
    """Phi (2, 2) = one Gauss-Legendre collocation step of Y' = G(t) Y from Y = I.

    ``G`` (s, 4): the generator [g00, g01, g10, g11] at the s nodes.  The stage values Z_i solve
    Z_i - h sum_j a_ij G_j Z_j = I, and Phi = I + h sum_i b_i G_i Z_i.  The system is solved by 2x2-block
    Gaussian elimination without pivoting: its diagonal blocks I - h a_ii G_i are near the identity
    at any step size the ladder accepts (a step too large to be solved this way gives non-finite
    numbers, a large change between rungs, and a finer rung).  ``Mw`` (s, s, 4), ``Rw`` (s, 4): scratch.
    """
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
        # row k <- P^-1 row k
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
    for k in range(s - 2, -1, -1):
        for j in range(k + 1, s):
            Rw[k, 0] -= Mw[k, j, 0] * Rw[j, 0] + Mw[k, j, 1] * Rw[j, 2]
            Rw[k, 1] -= Mw[k, j, 0] * Rw[j, 1] + Mw[k, j, 1] * Rw[j, 3]
            Rw[k, 2] -= Mw[k, j, 2] * Rw[j, 0] + Mw[k, j, 3] * Rw[j, 2]
            Rw[k, 3] -= Mw[k, j, 2] * Rw[j, 1] + Mw[k, j, 3] * Rw[j, 3]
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


@njit(cache=True, error_model="numpy")
def case2_integrate(
    phi10, K1, K2, eps, om, rb, L, d, beta, gl_c, gl_a, gl_b, n, Ys, pose, dets, fro2, t_nodes, t_end=-1.0
):
    """See :func:`case2_integrate_cs`: over [0, t_end] (default one period) in n steps, computing the
    node phases' cos and sin itself; ``pose`` (n+1, 3) receives the pose at every step end."""
    s = gl_b.shape[0]
    if t_end < 0.0:
        t_end = 2.0 * np.pi / om
    h = t_end / n
    cs = np.empty((2, n * s))
    for k in range(n):
        for i in range(s):
            ph = om * (k + gl_c[i]) * h
            cs[0, k * s + i] = np.cos(ph)
            cs[1, k * s + i] = np.sin(ph)
    case2_integrate_cs(
        phi10, K1, K2, eps, om, rb, L, d, beta, gl_c, gl_a, gl_b, n, h, cs, Ys, pose, dets, fro2, t_nodes, True
    )


@njit(cache=True, error_model="numpy")
def case2_integrate_cs(
    phi10, K1, K2, eps, om, rb, L, d, beta, gl_c, gl_a, gl_b, n, h, cs, Ys, poses, dets, fro2, t_nodes, want_margin
):
    """Case 2 over [0, n h] in ``n`` Gauss-Legendre steps of length h (``beta`` (2, 3): cos, sin of the
    vertex angles; ``cs`` (2, n s): cos, sin of the node phases omega t).

    Writes the hinge fundamental matrices at every step end into ``Ys`` (>= n+1, 3, 2, 2) (Ys[0] = I),
    the body-frame pose [x, y, theta] (from the identity) at every step end into ``poses`` (>= n+1, 3),
    and at every node (n*s of them) the proximal determinant, the block's squared Frobenius norm and
    the time (for the margin search).
    """
    s = gl_b.shape[0]
    phi1 = np.empty(3)
    u = np.empty(3)
    tw = np.empty(3)
    cpsi = np.empty(3)
    spsi = np.empty(3)
    cphi = np.empty(3)
    sphi = np.empty(3)
    coef = np.empty(9)
    G = np.empty((3, s, 4))
    Vn = np.empty((s, 3))
    Mw = np.empty((s, s, 4))
    Rw = np.empty((s, 4))
    Phi = np.empty((2, 2))
    for b in range(3):
        Ys[0, b, 0, 0] = 1.0
        Ys[0, b, 0, 1] = 0.0
        Ys[0, b, 1, 0] = 0.0
        Ys[0, b, 1, 1] = 1.0
    x = 0.0
    y = 0.0
    th = 0.0
    poses[0, 0] = 0.0
    poses[0, 1] = 0.0
    poses[0, 2] = 0.0
    for k in range(n):
        t0 = k * h
        for i in range(s):
            t = t0 + gl_c[i] * h
            q = k * s + i
            gait_roots_cs(phi10, K1, K2, eps, om, cs[0, q], cs[1, q], phi1, u)
            det = twist_case2(phi1, u, rb, d, beta, tw, cpsi, spsi, cphi, sphi)
            dets[q] = det
            t_nodes[q] = t
            if want_margin:
                fro2[q] = _node_margin(det, cpsi, spsi, cphi, rb, d)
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
        # pose: the collocation of the triangular system theta' = w, p' = R(theta) v is explicit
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
        poses[k + 1, 0] = x
        poses[k + 1, 1] = y
        poses[k + 1, 2] = th
        for b in range(3):
            gl_step_propagator(G[b], h, gl_a, gl_b, Mw, Rw, Phi)
            for r in range(2):
                for q in range(2):
                    Ys[k + 1, b, r, q] = Phi[r, 0] * Ys[k, b, 0, q] + Phi[r, 1] * Ys[k, b, 1, q]


# ---------------------------------------------------------------------------------------------
# classification of a one-cycle Mobius matrix


@njit(cache=True, error_model="numpy")
def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, error_model="numpy")
def _lift_vector(Ys, b, v0, v1, s00, s01, s10, s11):
    """Continuous arg of S Y_k v over the step ends k (S = [[s00, s01], [s10, s11]]): total change."""
    n = Ys.shape[0] - 1
    prev = 0.0
    tot = 0.0
    for k in range(n + 1):
        w0 = Ys[k, b, 0, 0] * v0 + Ys[k, b, 0, 1] * v1
        w1 = Ys[k, b, 1, 0] * v0 + Ys[k, b, 1, 1] * v1
        ang = np.arctan2(s10 * w0 + s11 * w1, s00 * w0 + s01 * w1)
        if k > 0:
            tot += _wrap(ang - prev)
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
        return CLS_NONE, np.nan
    e = 0.5 * (al - de)
    disc = e * e + be * ga
    sgn = 1.0 if tr > 0 else -1.0
    if abs(disc) <= parabolic_tol:
        off = abs(e) + abs(be) + abs(ga)
        if off <= parabolic_tol:
            return CLS_IDENTITY, (0.0 if tr > 0 else np.nan)
        v0, v1 = _eigvec(e, be, ga, 0.0)
        fp[0] = _wrap(2.0 * np.arctan2(v0, v1))
        mult[0] = 1.0
        fp_lam[0] = sgn
        tot = _lift_vector(Ys, b, v0, v1, 1.0, 0.0, 0.0, 1.0)
        return CLS_PARABOLIC, -tot / np.pi
    if disc > 0.0:
        sq = np.sqrt(disc)
        lam_big = 0.5 * tr + sgn * sq
        lam_small = 1.0 / lam_big
        v0, v1 = _eigvec(e, be, ga, sgn * sq)
        w0, w1 = _eigvec(e, be, ga, -sgn * sq)
        fp[0] = _wrap(2.0 * np.arctan2(v0, v1))
        fp[1] = _wrap(2.0 * np.arctan2(w0, w1))
        mult[0] = 1.0 / (lam_big * lam_big)
        mult[1] = 1.0 / (lam_small * lam_small)
        fp_lam[0] = lam_big
        fp_lam[1] = lam_small
        tot = _lift_vector(Ys, b, v0, v1, 1.0, 0.0, 0.0, 1.0)
        return CLS_HYPERBOLIC, -tot / np.pi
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
    tot = _lift_vector(Ys, b, 1.0, 0.0, s00, s01, s01, s11)
    k = np.round((tot - th_r) / (2.0 * np.pi))
    return CLS_ELLIPTIC, -(th_r + 2.0 * np.pi * k) / np.pi


# ---------------------------------------------------------------------------------------------
# the fold: how close a hinge orbit comes to +-pi (the numba twins of maps.fold_distance and
# _maps_numpy.fold_distance_along, public through trident_cli.maps.joint_maps; the formulas are documented there)


@njit(cache=True, error_model="numpy")
def fold_offset(y0, y1):
    """Signed angle phi - pi (wrapped) of the hinge vector (y0, y1), phi = 2 atan2(y0, y1): formed as
    2 atan2(-y1, y0), accurate near the fold (y1 -> 0) where phi - pi would cancel."""
    return _wrap(2.0 * np.arctan2(-y1, y0))


@njit(cache=True, error_model="numpy")
def fold_min_periodic(s):
    """The least |s(t)| over one period from the signed fold offsets ``s`` (n,) at n equally spaced
    times (a periodic sample: s[n] = s[0]).  0 when s changes sign between samples (the orbit passes
    through the fold); otherwise the smallest sample, refined by the vertex of the parabola through a
    sample at a discrete minimum and its two neighbours.  Jumps of at least pi (the wrap at phi = 0,
    the far side from the fold) are neither crossings nor smooth."""
    n = s.shape[0]
    best = np.inf
    for k in range(n):
        a = s[k - 1] if k > 0 else s[n - 1]
        c = s[k]
        e = s[k + 1] if k + 1 < n else s[0]
        if c * e <= 0.0 and abs(c - e) < np.pi:
            return 0.0
        ac = abs(c)
        best = min(best, ac)
        if ac <= abs(a) and ac <= abs(e) and abs(a - c) < np.pi and abs(e - c) < np.pi:
            curv = a - 2.0 * c + e
            if curv * c > 0.0:
                sv = c - (e - a) * (e - a) / (8.0 * curv)
                if sv * c <= 0.0:
                    return 0.0
                best = min(best, abs(sv))
    return best


#: Least steps per cycle of the fold samples: the parabola's error is O(h^3), about 1e-3 rad at 12 steps
#: (what the ladder often accepts) and below 1e-5 at 96 (measured against a dense DOP853 run).
FOLD_STEPS = 96
FOLD_RUNG = 7  # STEP_LADDER[FOLD_RUNG] == FOLD_STEPS (the phase table of that rung is reused)


@njit(cache=True, error_model="numpy")
def fold_propagators(phi10, K1, K2, eps, om, rb, L, d, beta, gl_c, gl_a, gl_b, phases, nb, work, nodes, pwork):
    """The step-end matrices the fold samples are taken from: the accepted run's (work[0][:nb+1]) when it
    has at least FOLD_STEPS steps, else one run of FOLD_STEPS steps into work[1] (free once
    :func:`case2_point_work` has returned)."""
    if nb >= FOLD_STEPS:
        return work[0][: nb + 1]
    case2_integrate_cs(
        phi10,
        K1,
        K2,
        eps,
        om,
        rb,
        L,
        d,
        beta,
        gl_c,
        gl_a,
        gl_b,
        FOLD_STEPS,
        2.0 * np.pi / om / FOLD_STEPS,
        phases[FOLD_RUNG],
        work[1],
        pwork[1],
        nodes[0],
        nodes[1],
        nodes[2],
        False,
    )
    return work[1][: FOLD_STEPS + 1]


@njit(cache=True, error_model="numpy")
def fold_min_along(Ys, b, phi):
    """The least fold distance along the cycle of branch ``b``'s hinge orbit through ``phi`` at t = 0:
    the step-end matrices ``Ys`` (n+1, 3, 2, 2) (Ys[0] = I) applied to the vector (sin phi/2, cos phi/2)."""
    n = Ys.shape[0] - 1
    v0 = np.sin(0.5 * phi)
    v1 = np.cos(0.5 * phi)
    s = np.empty(n)
    for k in range(n):
        s[k] = fold_offset(Ys[k, b, 0, 0] * v0 + Ys[k, b, 0, 1] * v1, Ys[k, b, 1, 0] * v0 + Ys[k, b, 1, 1] * v1)
    return fold_min_periodic(s)


# ---------------------------------------------------------------------------------------------
# first order (eq. (19)-(22), (25)): Delta phi_i2 = pi eps^2 (A + B cos phi + C sin phi)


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
        roots[0] = _wrap(c0 + (np.pi if A > 0 else 0.0))
        slopes[0] = 0.0
        return 1
    w = np.arccos(min(1.0, max(-1.0, -A / R)))
    for q in range(2):
        r = c0 + (w if q == 0 else -w)
        roots[q] = _wrap(r)
        slopes[q] = scale * (-B * np.sin(r) + C * np.cos(r))
    return 2


# ---------------------------------------------------------------------------------------------
# margin over the loop


@njit(cache=True, error_model="numpy")
def _loop_margin_at(phi10, K1, K2, eps, om, t, rb, d, beta, phi1, u):
    gait_roots(phi10, K1, K2, eps, om, t, phi1, u)
    return prox_margin(phi1, rb, d, beta)[1]


@njit(cache=True, error_model="numpy")
def loop_margin(phi10, K1, K2, eps, om, rb, d, beta, dets, fro2, t_nodes, m):
    """Smallest singularity margin over the root loop (the first ``m`` nodes), and when.

    A change of sign (or a zero) of the proximal determinant between nodes is a crossing: margin 0.
    Otherwise the smallest of the node margins ``fro2`` (computed during the integration, SVD-free:
    :func:`_node_margin`), then successive parabolic interpolation
    between the neighbours of the best node (the margin is smooth there).  Returns (margin, time).
    """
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
    fa = _loop_margin_at(phi10, K1, K2, eps, om, xa, rb, d, beta, phi1, u)
    fb = best
    fc = _loop_margin_at(phi10, K1, K2, eps, om, xc, rb, d, beta, phi1, u)
    tb = xb
    for _ in range(MARGIN_PARABOLA_ITERS):
        den = (xb - xa) * (fb - fc) - (xb - xc) * (fb - fa)
        if den == 0.0:
            break
        xv = xb - 0.5 * ((xb - xa) ** 2 * (fb - fc) - (xb - xc) ** 2 * (fb - fa)) / den
        if not (xa < xv < xc) or xv == xb:
            break
        fv = _loop_margin_at(phi10, K1, K2, eps, om, xv, rb, d, beta, phi1, u)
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


# ---------------------------------------------------------------------------------------------
# one gait, Case 2: everything in one compiled call

#: Step counts tried in turn; consecutive ones are compared (step doubling / 1.5-fold refinement).
STEP_LADDER = np.array([8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256])
MAX_STEPS = 256
SCAL_STATUS = 0
SCAL_MARGIN = 1
SCAL_T_MARGIN = 2
SCAL_STEPS = 3
SCAL_ERR = 4
N_SCAL = 5


@njit(cache=True, error_model="numpy")
def _change(Ya, na, pa, Yb, nb, pb):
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


@njit(cache=True, error_model="numpy")
def case2_point(
    phi10,
    K1,
    K2,
    eps,
    om,
    rb,
    L,
    d,
    beta,
    gl_c,
    gl_a,
    gl_b,
    phases,
    threshold,
    tol,
    ptol,
    M_out,
    pose_out,
    cls_out,
    fp_out,
    mult_out,
    lam_out,
    rot_out,
    abc_out,
    scal,
):
    """:func:`case2_point_work` with its own scratch."""
    s = gl_b.shape[0]
    work = np.empty((2, MAX_STEPS + 1, 3, 2, 2))
    nodes = np.empty((3, MAX_STEPS * s))
    pwork = np.empty((2, MAX_STEPS + 1, 3))
    case2_point_work(
        phi10,
        K1,
        K2,
        eps,
        om,
        rb,
        L,
        d,
        beta,
        gl_c,
        gl_a,
        gl_b,
        phases,
        threshold,
        tol,
        ptol,
        M_out,
        pose_out,
        cls_out,
        fp_out,
        mult_out,
        lam_out,
        rot_out,
        abc_out,
        scal,
        work,
        nodes,
        pwork,
    )


@njit(cache=True, error_model="numpy")
def _clear_maps(n, M_out, cls_out, fp_out, mult_out, lam_out, rot_out, scal):
    """Rows 0..n-1 of one point's map outputs, and its scal, set to "not computed" (NaN, CLS_NONE): what a
    point keeps when its analysis stops early."""
    for q in range(n):
        cls_out[q] = CLS_NONE
        rot_out[q] = np.nan
        for r in range(2):
            fp_out[q, r] = np.nan
            mult_out[q, r] = np.nan
            lam_out[q, r] = np.nan
            M_out[q, r, 0] = np.nan
            M_out[q, r, 1] = np.nan
    for r in range(N_SCAL):
        scal[r] = np.nan


@njit(cache=True)
def point_buffers(s):
    """Scratch and outputs of one :func:`case2_point_work` call, for ``s``-stage collocation (one set per
    thread, reused point after point): work, nodes, pwork, M, pose, cls, fp, mult, lam, rot, abc, scal."""
    return (
        np.empty((2, MAX_STEPS + 1, 3, 2, 2)),
        np.empty((3, MAX_STEPS * s)),
        np.empty((2, MAX_STEPS + 1, 3)),
        np.empty((3, 2, 2)),
        np.empty(3),
        np.empty(3, dtype=np.int64),
        np.empty((3, 2)),
        np.empty((3, 2)),
        np.empty((3, 2)),
        np.empty(3),
        np.empty((3, 3)),
        np.empty(N_SCAL),
    )


@njit(cache=True, error_model="numpy")
def case2_point_work(
    phi10,
    K1,
    K2,
    eps,
    om,
    rb,
    L,
    d,
    beta,
    gl_c,
    gl_a,
    gl_b,
    phases,
    threshold,
    tol,
    ptol,
    M_out,
    pose_out,
    cls_out,
    fp_out,
    mult_out,
    lam_out,
    rot_out,
    abc_out,
    scal,
    work,
    nodes,
    pwork,
):
    """The exact one-cycle analysis of one Case-2 gait (N = 2).

    Integrates on the step ladder until the estimated error of the finer of two consecutive counts,
    change / (ratio^(2s) - 1), is below ``tol`` (and the change itself below 1e-8, so that the estimate
    is in its asymptotic regime).  The loop margin is settled on the first rung's nodes: a loop at or
    below ``threshold`` is "singular" and nothing else is computed.
    Outputs: M_out (3, 2, 2), pose_out (3,) body frame, per branch class / fixed points / multipliers /
    eigenvalues / rotation number, first-order (A, B, C) (3, 3), scal = [status, margin, t_margin,
    steps, error estimate].  ``work`` (2, MAX_STEPS+1, 3, 2, 2), ``nodes`` (3, MAX_STEPS*s) and ``pwork``
    (2, MAX_STEPS+1, 3): scratch; on return work[0][:steps+1] and pwork[0][:steps+1] hold the hinge
    matrices and the body-frame pose at every step end of the accepted run.
    """
    s = gl_b.shape[0]
    _clear_maps(3, M_out, cls_out, fp_out, mult_out, lam_out, rot_out, scal)
    for q in range(3):
        pose_out[q] = np.nan
        for r in range(3):
            abc_out[q, r] = np.nan
    ok = np.isfinite(eps) and eps >= 0.0 and np.isfinite(om) and om > 0.0
    ok = ok and np.isfinite(rb) and rb > 0.0 and np.isfinite(L) and L > 0.0 and np.isfinite(d) and d > 0.0
    for q in range(3):
        ok = ok and np.isfinite(phi10[q]) and np.isfinite(K1[q]) and np.isfinite(K2[q])
    if not ok:
        scal[SCAL_STATUS] = ST_INVALID
        return
    Ya = work[0]
    Yb = work[1]
    pa = pwork[0]
    pb = pwork[1]
    parity = 0
    dets = nodes[0]
    fro2 = nodes[1]
    tn = nodes[2]
    na = STEP_LADDER[0]
    T = 2.0 * np.pi / om
    case2_integrate_cs(
        phi10, K1, K2, eps, om, rb, L, d, beta, gl_c, gl_a, gl_b, na, T / na, phases[0], Ya, pa, dets, fro2, tn, True
    )
    mg, tm = loop_margin(phi10, K1, K2, eps, om, rb, d, beta, dets, fro2, tn, na * s)
    scal[SCAL_MARGIN] = mg
    scal[SCAL_T_MARGIN] = tm
    if not mg > threshold:
        scal[SCAL_STATUS] = ST_SINGULAR
        return
    err = np.inf
    nb = na
    for r in range(1, STEP_LADDER.shape[0]):
        nb = STEP_LADDER[r]
        case2_integrate_cs(
            phi10,
            K1,
            K2,
            eps,
            om,
            rb,
            L,
            d,
            beta,
            gl_c,
            gl_a,
            gl_b,
            nb,
            T / nb,
            phases[r],
            Yb,
            pb,
            dets,
            fro2,
            tn,
            False,
        )
        ch = _change(Ya, na, pa[na], Yb, nb, pb[nb])
        err = ch / ((nb / na) ** (2 * s) - 1.0)
        if err <= tol and ch <= 1e-8:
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
    scal[SCAL_STEPS] = nb
    scal[SCAL_ERR] = err
    if not (err <= UNRESOLVED_ERR and _unimodular(Yb, nb)):
        scal[SCAL_STATUS] = ST_UNRESOLVED
        return
    scal[SCAL_STATUS] = ST_OK
    for q in range(3):
        pose_out[q] = pb[nb, q]
        for r in range(2):
            M_out[q, r, 0] = Yb[nb, q, r, 0]
            M_out[q, r, 1] = Yb[nb, q, r, 1]
        c, rot = classify(Yb[: nb + 1], q, ptol, fp_out[q], mult_out[q], lam_out[q])
        cls_out[q] = c
        rot_out[q] = rot
    first_order_abc(phi10, K1, K2, rb, L, d, beta, abc_out)


# ---------------------------------------------------------------------------------------------
# batch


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
                    dist = abs(_wrap(roots[q] - near[i]))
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


@njit(cache=True, error_model="numpy", parallel=True)
def case2_batch(
    rb,
    L,
    d,
    xi0,
    K1,
    K2,
    eps,
    om,
    beta,
    gl_c,
    gl_a,
    gl_b,
    phases,
    threshold,
    tol,
    ptol,
    fold_margin,
    conv_factor,
    status,
    margin_min,
    disp,
    branch_class,
    folded,
    fold_dist,
    fold_dist_min,
    stable,
    unfolded_stable,
    hinge_fp,
    mult_abs,
    converge,
    fo_hinge,
    fo_rho,
    steps,
    err,
    chunks,
):
    """Many Case-2 analyses (row p of every array), in ``chunks`` parallel chunks with their own scratch.
    A hinge is folded when its attracting orbit comes within ``fold_margin[p]`` of +-pi along the cycle."""
    P = xi0.shape[0]
    s = gl_b.shape[0]
    for ch in prange(chunks):
        lo = (P * ch) // chunks
        hi = (P * (ch + 1)) // chunks
        work, nodes, pwork, M, pose, cls, fp, mult, lam, rot, abc, scal = point_buffers(s)
        near = np.empty(3)
        for p in range(lo, hi):
            case2_point_work(
                xi0[p, :3],
                K1[p],
                K2[p],
                eps[p],
                om[p],
                rb[p],
                L[p],
                d[p],
                beta,
                gl_c,
                gl_a,
                gl_b,
                phases,
                threshold,
                tol,
                ptol,
                M,
                pose,
                cls,
                fp,
                mult,
                lam,
                rot,
                abc,
                scal,
                work,
                nodes,
                pwork,
            )
            st = int(scal[SCAL_STATUS])
            if st == ST_OK and not (np.isfinite(pose[0]) and np.isfinite(pose[1]) and np.isfinite(pose[2])):
                st = ST_INVALID
            status[p] = st
            margin_min[p] = scal[SCAL_MARGIN]
            steps[p] = scal[SCAL_STEPS] if st == ST_OK else 0
            err[p] = scal[SCAL_ERR]
            c0 = np.cos(xi0[p, 8])
            s0 = np.sin(xi0[p, 8])
            disp[p, 0] = c0 * pose[0] - s0 * pose[1]
            disp[p, 1] = s0 * pose[0] + c0 * pose[1]
            disp[p, 2] = pose[2]
            all_h = st == ST_OK
            any_f = False
            mmax = 0.0
            any_h = False
            for i in range(3):
                any_h = any_h or (st == ST_OK and cls[i] == CLS_HYPERBOLIC)
            Yf = work[0][:1]
            if any_h:
                Yf = fold_propagators(
                    xi0[p, :3],
                    K1[p],
                    K2[p],
                    eps[p],
                    om[p],
                    rb[p],
                    L[p],
                    d[p],
                    beta,
                    gl_c,
                    gl_a,
                    gl_b,
                    phases,
                    int(scal[SCAL_STEPS]),
                    work,
                    nodes,
                    pwork,
                )
            for i in range(3):
                branch_class[p, i] = cls[i] if st == ST_OK else CLS_NONE
                hyp = st == ST_OK and cls[i] == CLS_HYPERBOLIC
                all_h = all_h and hyp
                fold_dist[p, i] = np.nan
                fold_dist_min[p, i] = np.nan
                if hyp:
                    fold_dist[p, i] = np.pi - abs(_wrap(fp[i, 0]))
                    fold_dist_min[p, i] = fold_min_along(Yf, i, fp[i, 0])
                f = hyp and fold_dist_min[p, i] <= fold_margin[p]
                folded[p, i] = f
                any_f = any_f or f
                if hyp:
                    mult_abs[p, i] = abs(mult[i, 0])
                    mmax = max(mmax, abs(mult[i, 0]))
                elif st == ST_OK and cls[i] == CLS_PARABOLIC:
                    mult_abs[p, i] = 1.0
                else:
                    mult_abs[p, i] = np.nan
            stable[p] = all_h
            unfolded_stable[p] = all_h and not any_f
            for i in range(3):
                hinge_fp[p, i] = fp[i, 0] if all_h else np.nan
                near[i] = fp[i, 0] if all_h else xi0[p, 3 + i]
            if all_h and mmax < 1.0 and mmax > 0.0:
                converge[p] = int(np.ceil(np.log(conv_factor) / np.log(mmax)))
            else:
                converge[p] = -1
            if st == ST_OK:
                fo_rho[p] = first_order_pick(abc, eps[p], K1[p], K2[p], near, fo_hinge[p])
            else:
                fo_rho[p] = np.nan
                for i in range(3):
                    fo_hinge[p, i] = np.nan


# ---------------------------------------------------------------------------------------------
# Case 1: the roots' and hinges' fundamental matrices (explicit DOP853 weights; the hinge depends
# on its root's trajectory nonlinearly, which rules out the linear collocation solve)

C1_LADDER = np.array([16, 32, 64, 128, 256])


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
def case1_integrate(K1, K2, eps, om, th0, rb, L, d, beta, v0, n, tab_a, tab_b, tab_c, Yr, Yh):
    """One Case-1 cycle in n DOP853 steps; root and hinge matrices at every step end into Yr, Yh."""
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
                _case1_rhs(t0 + tab_c[st] * h, ys, K1, K2, eps, om, th0, rb, L, d, beta, v0, dy)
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
def case1_point(
    xi0,
    K1,
    K2,
    eps,
    om,
    rb,
    L,
    d,
    beta,
    tab_a,
    tab_b,
    tab_c,
    tol,
    ptol,
    M_out,
    cls_out,
    fp_out,
    mult_out,
    lam_out,
    rot_out,
    dphi,
    scal,
):
    """Case-1 maps of one gait from ``xi0``: rows 0-2 of the outputs are the roots, rows 3-5 the hinges
    (given the roots' start).  ``dphi`` (6,): the exact change of the shape over the first cycle
    (continuous lift, phi.1 then phi.2).  scal = [status, nan, nan, steps, error estimate]."""
    _clear_maps(6, M_out, cls_out, fp_out, mult_out, lam_out, rot_out, scal)
    for q in range(6):
        dphi[q] = np.nan
    ok = np.isfinite(eps) and eps >= 0.0 and np.isfinite(om) and om > 0.0
    ok = ok and np.isfinite(rb) and rb > 0.0 and np.isfinite(L) and L > 0.0 and np.isfinite(d) and d > 0.0
    for q in range(9):
        ok = ok and np.isfinite(xi0[q])
    for q in range(3):
        ok = ok and np.isfinite(K1[q]) and np.isfinite(K2[q])
    if not ok:
        scal[SCAL_STATUS] = ST_INVALID
        return
    v0 = np.empty((3, 2))
    for b in range(3):
        v0[b, 0] = np.sin(0.5 * xi0[b])
        v0[b, 1] = np.cos(0.5 * xi0[b])
    nmax = C1_LADDER[C1_LADDER.shape[0] - 1]
    Yr = np.empty((nmax + 1, 3, 2, 2))
    Yh = np.empty((nmax + 1, 3, 2, 2))
    Yr2 = np.empty((nmax + 1, 3, 2, 2))
    Yh2 = np.empty((nmax + 1, 3, 2, 2))
    pz = np.zeros(3)
    na = C1_LADDER[0]
    case1_integrate(K1, K2, eps, om, xi0[8], rb, L, d, beta, v0, na, tab_a, tab_b, tab_c, Yr, Yh)
    nb = na
    err = np.inf
    for r in range(1, C1_LADDER.shape[0]):
        nb = C1_LADDER[r]
        case1_integrate(K1, K2, eps, om, xi0[8], rb, L, d, beta, v0, nb, tab_a, tab_b, tab_c, Yr2, Yh2)
        ch = max(_change(Yr, na, pz, Yr2, nb, pz), _change(Yh, na, pz, Yh2, nb, pz))
        err = ch / ((nb / na) ** 8 - 1.0)
        if err <= tol and ch <= 1e-8:
            break
        Yr, Yr2 = Yr2, Yr
        Yh, Yh2 = Yh2, Yh
        na = nb
    scal[SCAL_STEPS] = nb
    scal[SCAL_ERR] = err
    if not (err <= UNRESOLVED_ERR and _unimodular(Yr2, nb) and _unimodular(Yh2, nb)):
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
            c, rot = classify(Y[: nb + 1], q, ptol, fp_out[row], mult_out[row], lam_out[row])
            cls_out[row] = c
            rot_out[row] = rot
        dphi[q] = -2.0 * _lift_vector(Yr2[: nb + 1], q, v0[q, 0], v0[q, 1], 1.0, 0.0, 0.0, 1.0)
        w0 = np.sin(0.5 * xi0[3 + q])
        w1 = np.cos(0.5 * xi0[3 + q])
        dphi[3 + q] = -2.0 * _lift_vector(Yh2[: nb + 1], q, w0, w1, 1.0, 0.0, 0.0, 1.0)


@njit(cache=True, error_model="numpy", parallel=True)
def case1_batch(
    rb,
    L,
    d,
    xi0,
    K1,
    K2,
    eps,
    om,
    beta,
    tab_a,
    tab_b,
    tab_c,
    tol,
    ptol,
    fold_margin,
    status,
    branch_class,
    folded,
    fold_dist,
    mult_abs,
    shape_change,
    root_class,
    root_rot,
    steps,
    err,
    chunks,
):
    """Many Case-1 analyses in parallel chunks (see :func:`case1_point`).  There is no hinge orbit (the
    roots drift): a hinge is folded when its map's attractor is within ``fold_margin[p]`` of +-pi."""
    P = xi0.shape[0]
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
            case1_point(
                xi0[p],
                K1[p],
                K2[p],
                eps[p],
                om[p],
                rb[p],
                L[p],
                d[p],
                beta,
                tab_a,
                tab_b,
                tab_c,
                tol,
                ptol,
                M,
                cls,
                fp,
                mult,
                lam,
                rot,
                dphi,
                scal,
            )
            st = int(scal[SCAL_STATUS])
            status[p] = st
            steps[p] = scal[SCAL_STEPS] if st == ST_OK else 0
            err[p] = scal[SCAL_ERR]
            for q in range(6):
                shape_change[p, q] = dphi[q]
            for i in range(3):
                root_class[p, i] = cls[i]
                root_rot[p, i] = rot[i]
                branch_class[p, i] = cls[3 + i]
                hyp = st == ST_OK and cls[3 + i] == CLS_HYPERBOLIC
                fold_dist[p, i] = np.pi - abs(_wrap(fp[3 + i, 0])) if hyp else np.nan
                folded[p, i] = hyp and fold_dist[p, i] <= fold_margin[p]
                if hyp:
                    mult_abs[p, i] = abs(mult[3 + i, 0])
                elif st == ST_OK and cls[3 + i] == CLS_PARABOLIC:
                    mult_abs[p, i] = 1.0
                else:
                    mult_abs[p, i] = np.nan


# ---------------------------------------------------------------------------------------------
# the one-gait entry point: two arguments (numba's per-argument unboxing is a large part of a small
# call's cost), the method's constants frozen into the compiled code


def _gauss_legendre(s):
    """Nodes c, collocation matrix a (a_ij = int_0^c_i l_j) and weights b of s-stage Gauss-Legendre."""
    x, w = np.polynomial.legendre.leggauss(s)
    c = (x + 1.0) / 2.0
    V = np.vander(c, s, increasing=True)  # V[j, k] = c_j^k
    rhs = np.array([[ci ** (k + 1) / (k + 1) for k in range(s)] for ci in c])
    return c, np.ascontiguousarray(rhs @ np.linalg.inv(V)), w / 2.0


GL_STAGES = 6
GL_C, GL_A, GL_B = _gauss_legendre(GL_STAGES)
_VERTEX = np.array([-2.0 * np.pi / 3.0, 0.0, 2.0 * np.pi / 3.0])
BETA = np.ascontiguousarray(np.stack([np.cos(_VERTEX), np.sin(_VERTEX)]))


def _phase_tables_np(gl_c):
    s = gl_c.shape[0]
    out = np.zeros((STEP_LADDER.shape[0], 2, MAX_STEPS * s))
    for r, n in enumerate(STEP_LADDER):
        ph = 2.0 * np.pi * (np.arange(n)[:, None] + gl_c[None, :]).ravel() / n
        out[r, 0, : n * s] = np.cos(ph)
        out[r, 1, : n * s] = np.sin(ph)
    return out


PHASES = _phase_tables_np(GL_C)

# parameter vector of case2_flat
P_PHI1, P_K1, P_K2, P_EPS, P_OM, P_RB, P_L, P_D, P_THR, P_TOL, P_PTOL, P_H0, N_PAR = (
    0,
    3,
    6,
    9,
    10,
    11,
    12,
    13,
    14,
    15,
    16,
    17,
    21,
)
# output vector of case2_flat
O_SCAL, O_RHO, O_M, O_POSE, O_CLS, O_FP, O_MULT, O_LAM, O_ROT, O_ABC = 0, 5, 6, 18, 21, 24, 30, 36, 42, 45
O_FOR, O_FOS, O_FOP, O_NCYC, O_CYC_H, O_CYC_MU, O_NFO, O_DISP, O_SE2, O_EPS, O_FDMIN, N_OUT = (
    54,
    60,
    66,
    69,
    70,
    94,
    118,
    121,
    124,
    133,
    134,
    140,
)
P_TH0 = N_PAR - 1  # the start heading rides in the last parameter slot (see maps._case2_flat)


@njit(cache=True, error_model="numpy")
def case2_flat(par, out):
    """Everything :func:`trident_cli.maps.joint_maps.gait_maps` reports for Case 2, from ``par`` (N_PAR,) into
    ``out`` (N_OUT,) (layout: the O_* offsets): the maps, their classes and fixed points, the pose step,
    the loop margin, the first-order roots and the nearest stable equilibrium, every exact orbit, and
    the least fold distance along the cycle of every fixed point's orbit (O_FDMIN, [branch, fixed point])."""
    work, nodes, pwork, M, pose, cls, fp, mult, lam, rot, abc, scal = point_buffers(GL_B.shape[0])
    case2_point_work(
        par[0:3],
        par[3:6],
        par[6:9],
        par[P_EPS],
        par[P_OM],
        par[P_RB],
        par[P_L],
        par[P_D],
        BETA,
        GL_C,
        GL_A,
        GL_B,
        PHASES,
        par[P_THR],
        par[P_TOL],
        par[P_PTOL],
        M,
        pose,
        cls,
        fp,
        mult,
        lam,
        rot,
        abc,
        scal,
        work,
        nodes,
        pwork,
    )
    out[:] = np.nan
    for q in range(N_SCAL):
        out[O_SCAL + q] = scal[q]
    out[O_NCYC] = 0.0
    if scal[SCAL_STATUS] != ST_OK:
        return
    Yf = fold_propagators(
        par[0:3],
        par[3:6],
        par[6:9],
        par[P_EPS],
        par[P_OM],
        par[P_RB],
        par[P_L],
        par[P_D],
        BETA,
        GL_C,
        GL_A,
        GL_B,
        PHASES,
        int(scal[SCAL_STEPS]),
        work,
        nodes,
        pwork,
    )
    for b in range(3):
        for r in range(2):
            out[O_M + 4 * b + 2 * r] = M[b, r, 0]
            out[O_M + 4 * b + 2 * r + 1] = M[b, r, 1]
            out[O_FP + 2 * b + r] = fp[b, r]
            out[O_MULT + 2 * b + r] = mult[b, r]
            out[O_LAM + 2 * b + r] = lam[b, r]
        out[O_POSE + b] = pose[b]
        out[O_CLS + b] = cls[b]
        out[O_ROT + b] = rot[b]
        for r in range(3):
            out[O_ABC + 3 * b + r] = abc[b, r]
        for r in range(2):
            if np.isfinite(fp[b, r]):
                out[O_FDMIN + 2 * b + r] = fold_min_along(Yf, b, fp[b, r])
    # first order: roots and slopes per branch, and the stable equilibrium nearest the attractor
    eps = par[P_EPS]
    out[O_EPS] = eps
    scale = np.pi * eps * eps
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
        all_h = all_h and cls[b] == CLS_HYPERBOLIC
    for b in range(3):
        # the exact attractor when there is one, else the start's hinges (par[P_H0 : P_H0 + 3])
        near[b] = fp[b, 0] if all_h else par[P_H0 + b]
    pick = np.empty(3)
    out[O_RHO] = first_order_pick(abc, eps, par[3:6], par[6:9], near, pick)
    for b in range(3):
        out[O_FOP + b] = pick[b]
    # every exact orbit: one per combination of the branches' fixed points
    nfp = np.zeros(3, dtype=np.int64)
    for b in range(3):
        nfp[b] = 2 if cls[b] == CLS_HYPERBOLIC else (1 if cls[b] == CLS_PARABOLIC else 0)
    nc = 0
    for i0 in range(nfp[0]):
        for i1 in range(nfp[1]):
            for i2 in range(nfp[2]):
                idx = (i0, i1, i2)
                for b in range(3):
                    out[O_CYC_H + 3 * nc + b] = fp[b, idx[b]]
                    out[O_CYC_MU + 3 * nc + b] = mult[b, idx[b]]
                nc += 1
    out[O_NCYC] = nc
    # the world displacement from the start heading, and the body-frame SE(2) element (row major)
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
    out[0] = _wrap(2.0 * np.arctan2(q, A))
    out[1] = _wrap(2.0 * np.arctan2(C, q))
    return 2


@njit(cache=True, error_model="numpy")
def _angle(w0, w1):
    return 2.0 * np.arctan2(w0, w1)


@njit(cache=True, error_model="numpy")
def closed_run(par, S, K, t0, Tt, X, U, Pn, info):
    """K cycles of Case 2 under one gait from the maps, S samples per cycle (see closed_form.py).

    ``par``: as :func:`case2_flat` with par[P_H0 : P_H0 + 3] the start hinges and par[N_PAR : N_PAR + 3]
    the start pose.  Writes times ``Tt`` (K S + 1,), states ``X`` (K S + 1, 9), inputs ``U``, Poincare
    samples ``Pn`` (K + 1, 9); ``info`` = [status, margin, t_margin, steps, error estimate, samples' steps].
    A status other than ok writes nothing but ``info``.
    """
    s = GL_B.shape[0]
    work, nodes, pwork, M, pose, cls, fp, mult, lam, rot, abc, scal = point_buffers(s)
    phi10 = par[0:3]
    K1 = par[3:6]
    K2 = par[6:9]
    eps = par[P_EPS]
    om = par[P_OM]
    rb = par[P_RB]
    L = par[P_L]
    d = par[P_D]
    case2_point_work(
        phi10,
        K1,
        K2,
        eps,
        om,
        rb,
        L,
        d,
        BETA,
        GL_C,
        GL_A,
        GL_B,
        PHASES,
        par[P_THR],
        par[P_TOL],
        par[P_PTOL],
        M,
        pose,
        cls,
        fp,
        mult,
        lam,
        rot,
        abc,
        scal,
        work,
        nodes,
        pwork,
    )
    for q in range(N_SCAL):
        info[q] = scal[q]
    if scal[SCAL_STATUS] != ST_OK:
        return
    n = int(scal[SCAL_STEPS])
    T = 2.0 * np.pi / om
    Ys = work[0][: n + 1]
    poses = pwork[0][: n + 1]
    if n % S != 0:
        # the samples must fall on step ends: refine to the next multiple of S (more steps, smaller error)
        n = S * ((n + S - 1) // S)
        Ys = np.empty((n + 1, 3, 2, 2))
        poses = np.empty((n + 1, 3))
        case2_integrate(
            phi10,
            K1,
            K2,
            eps,
            om,
            rb,
            L,
            d,
            BETA,
            GL_C,
            GL_A,
            GL_B,
            n,
            Ys,
            poses,
            np.empty(n * s),
            np.empty(n * s),
            np.empty(n * s),
            T,
        )
    info[N_SCAL] = n
    every = n // S
    # per branch: where the wrapped one-cycle increment jumps, and the integer turns on each arc
    brk = np.empty((3, 2))
    nbrk = np.zeros(3, dtype=np.int64)
    turns = np.zeros((3, 2))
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
            D = -2.0 * _lift_vector(Ys, b, v0, v1, 1.0, 0.0, 0.0, 1.0)
            Fx = _angle(al * v0 + be * v1, ga * v0 + de * v1)
            turns[b, arc] = np.round((D - _wrap(Fx - x)) / (2.0 * np.pi))
    # samples within a cycle: roots, inputs, hinge matrices and body-frame pose at phases j T / S
    phi1 = np.empty((S + 1, 3))
    uu = np.empty((S + 1, 3))
    tmp3 = np.empty(3)
    tmpu = np.empty(3)
    for j in range(S + 1):
        gait_roots(phi10, K1, K2, eps, om, j * T / S, tmp3, tmpu)
        for q in range(3):
            phi1[j, q] = phi10[q] if j == S else tmp3[q]  # the roots return exactly
            uu[j, q] = tmpu[q]
    # state of the run: hinge vectors (normalised), lifted hinge angles, world pose
    v = np.empty((3, 2))
    hinge = np.empty(3)
    for b in range(3):
        hinge[b] = par[P_H0 + b]
        v[b, 0] = np.sin(0.5 * hinge[b])
        v[b, 1] = np.cos(0.5 * hinge[b])
    x = par[N_PAR]
    y = par[N_PAR + 1]
    th = par[N_PAR + 2]
    row = 0
    for q in range(3):
        X[0, q] = phi10[q]
        X[0, 3 + q] = hinge[q]
        U[0, q] = uu[0, q]
        Pn[0, q] = phi10[q]
        Pn[0, 3 + q] = hinge[q]
    X[0, 6] = x
    X[0, 7] = y
    X[0, 8] = th
    Pn[0, 6] = x
    Pn[0, 7] = y
    Pn[0, 8] = th
    Tt[0] = t0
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
                w0 = Ys[m, b, 0, 0] * v[b, 0] + Ys[m, b, 0, 1] * v[b, 1]
                w1 = Ys[m, b, 1, 0] * v[b, 0] + Ys[m, b, 1, 1] * v[b, 1]
                a_new = _angle(w0, w1)
                if j < S:
                    # within the cycle: continuous from the previous sample
                    X[row, 3 + b] = X[row - 1, 3 + b] + _wrap(a_new - X[row - 1, 3 + b])
                else:
                    # the cycle's lifted increment, exactly: wrapped increment + the arc's integer turns
                    xw = _wrap(hinge[b])
                    arc = 0
                    if nbrk[b] == 2:
                        span = (brk[b, 1] - brk[b, 0]) % (2.0 * np.pi)
                        arc = 0 if (xw - brk[b, 0]) % (2.0 * np.pi) < span else 1
                    hinge[b] += _wrap(a_new - xw) + 2.0 * np.pi * turns[b, arc]
                    X[row, 3 + b] = hinge[b]
                    nr = np.sqrt(w0 * w0 + w1 * w1)
                    v[b, 0] = w0 / nr
                    v[b, 1] = w1 / nr
        x = X[row, 6]
        y = X[row, 7]
        th = X[row, 8]
        for q in range(9):
            Pn[k + 1, q] = X[row, q]
