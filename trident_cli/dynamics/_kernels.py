"""Compiled (numba) twins of :func:`trident_cli.model.kinematics.xi_dot` and the fixed-step integrator.

Nothing here is public API: :mod:`trident_cli.dynamics.simulate` wraps it.  The right-hand side exploits the
structure of eq. (1): in Case 1 each branch's joint rates follow from the body twist by forward
substitution (B is lower-triangular per branch, diagonal -d); in Case 2 the three proximal wheels
alone fix the twist (a 3x3 solve by Cramer's rule), then the same substitution gives the hinges.
Compiled code is cached on disk (``cache=True``) so that the command line starts quickly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.model._twist import proximal_twist

STATUS_OK = 0
STATUS_SINGULAR = 1


@njit(cache=True, fastmath=False, error_model="numpy")
def rhs(xi, u, case, N, rb, L, d, beta, out, work):
    """xi_dot = F(xi) u into ``out``; returns the proximal block's determinant (Case 2) or 1.0.

    ``work`` is scratch of shape (4, 3, N): cos psi, sin psi, e.W, psidot.
    """
    n = 3 * N
    cs = work[0]
    sn = work[1]
    ew = work[2]
    pd = work[3]
    for i in range(3):
        psi = beta[i]
        px = rb * np.cos(beta[i])
        py = rb * np.sin(beta[i])
        for j in range(N):
            psi += xi[3 * j + i]
            c = np.cos(psi)
            s = np.sin(psi)
            cs[i, j] = c
            sn[i, j] = s
            ew[i, j] = c * (px + d * c) + s * (py + d * s)
            px += L * c
            py += L * s
    th = xi[n + 2]
    ct = np.cos(th)
    st = np.sin(th)
    det = 1.0
    if case == 1:
        vx = ct * u[0] + st * u[1]
        vy = -st * u[0] + ct * u[1]
        om = u[2]
    else:
        vx, vy, om, det = proximal_twist(
            -sn[0, 0],
            cs[0, 0],
            ew[0, 0],
            -sn[1, 0],
            cs[1, 0],
            ew[1, 0],
            -sn[2, 0],
            cs[2, 0],
            ew[2, 0],
            -d * u[0],
            -d * u[1],
            -d * u[2],
        )
    for i in range(3):
        for j in range(N):
            if case == 2 and j == 0:
                r = u[i]
            else:
                acc = -sn[i, j] * vx + cs[i, j] * vy + om * ew[i, j]
                for m in range(j):
                    acc += L * pd[i, m] * (cs[i, j] * cs[i, m] + sn[i, j] * sn[i, m])
                r = -acc / d
            pd[i, j] = r
            if j == 0:
                out[3 * j + i] = r
            else:
                out[3 * j + i] = r - pd[i, j - 1]
    if case == 1:
        out[n] = u[0]
        out[n + 1] = u[1]
        out[n + 2] = u[2]
    else:
        out[n] = ct * vx - st * vy
        out[n + 1] = st * vx + ct * vy
        out[n + 2] = om
    return det


@njit(cache=True)
def prox_block(xi, N, rb, L, d, beta):
    """The 3x3 proximal-wheel block (rows [n_k, e_k . W_k]) at ``xi``'s shape."""
    a = np.empty((3, 3))
    for i in range(3):
        psi = beta[i] + xi[i]
        c = np.cos(psi)
        s = np.sin(psi)
        a[i, 0] = -s
        a[i, 1] = c
        a[i, 2] = c * (rb * np.cos(beta[i]) + d * c) + s * (rb * np.sin(beta[i]) + d * s)
    return a


@njit(cache=True)
def margin(xi, N, rb, L, d, beta):
    """Smallest singular value of the proximal block at ``xi``'s shape."""
    return np.linalg.svd(prox_block(xi, N, rb, L, d, beta))[1][2]


@njit(cache=True)
def gait_input(K1, K2, eps, omega, tau, u):
    """Eq. (11), (14): u = K1 ubar1 + K2 ubar2, ubar = eps omega [-sin omega tau, cos omega tau]."""
    a = -eps * omega * np.sin(omega * tau)
    b = eps * omega * np.cos(omega * tau)
    for k in range(3):
        u[k] = K1[k] * a + K2[k] * b


@njit(cache=True)
def prox_det_bound(xi, N, rb, L, d, beta):
    """(det, ||A||_F^2) of the proximal block at ``xi``'s shape."""
    a = prox_block(xi, N, rb, L, d, beta)
    fro = 0.0
    for i in range(3):
        fro += 1.0 + a[i, 2] * a[i, 2]
    det = (
        a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
        + a[0, 1] * (a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2])
        + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
    )
    return det, fro


@njit(cache=True)
def is_singular(xi, N, rb, L, d, beta, threshold):
    """margin(xi) <= threshold, paying for the SVD only near singular postures.

    |det| = s1 s2 s3 <= s3 (s1^2 + s2^2) / 2 <= s3 ||A||_F^2 / 2, so |det| > threshold ||A||_F^2 / 2
    proves the margin s3 is above the threshold.
    """
    det, fro = prox_det_bound(xi, N, rb, L, d, beta)
    if abs(det) > threshold * fro * 0.5:
        return False
    return margin(xi, N, rb, L, d, beta) <= threshold


@njit(cache=True)
def rk_step(xi, tau, h, K1, K2, eps, om, case, N, rb, L, d, beta, tab_a, tab_b, tab_c, y, k_st, u, du, work):
    """One explicit Runge-Kutta step of the gait-driven state equation, in place on ``xi``.

    Generic over the state's dtype: with complex ``xi`` (and complex scratch) it propagates a
    complex-step perturbation, which gives the step's exact derivative (see :func:`flow_jvp`).
    Returns True when the proximal determinant (Case 2) changed sign, or vanished, between the
    stages: the step crossed a singular posture even if its end state looks regular.
    """
    n = xi.shape[0]
    s = tab_b.shape[0]
    det0 = 1.0
    crossed = False
    for st in range(s):
        for q in range(n):
            y[q] = xi[q]
        for r in range(st):
            ar = tab_a[st, r]
            if ar != 0.0:
                for q in range(n):
                    y[q] += h * ar * k_st[r, q]
        gait_input(K1, K2, eps, om, tau + tab_c[st] * h, u)
        det = rhs(y, u, case, N, rb, L, d, beta, du, work).real
        if st == 0:
            det0 = det
        elif not det * det0 > 0.0:
            crossed = True
        for q in range(n):
            k_st[st, q] = du[q]
    for st in range(s):
        bs = tab_b[st]
        if bs != 0.0:
            for q in range(n):
                xi[q] += h * bs * k_st[st, q]
    return crossed


#: Size of the complex-step perturbation: small enough that its square vanishes against 1 in
#: double precision (so the imaginary part is the exact directional derivative of every operation),
#: large enough that nothing underflows.
COMPLEX_STEP = 1e-100


@njit(cache=True)
def flow_jvp(xi0, V, W, K1, K2, eps, om, case, N, rb, L, d, beta, steps, tab_a, tab_b, tab_c, x_end, J):
    """One gait cycle from ``xi0`` and its derivatives along m directions.

    Direction c perturbs the initial state by ``V[:, c]`` (n, m) and the gait by ``W[:, c]``
    (6, m: dK1 then dK2).  The derivative is that of the discrete flow itself, propagated by
    complex-step differentiation through every Runge-Kutta stage: no subtraction, so it is exact to
    rounding (forward-mode differentiation of the integrator; for state directions it equals the
    variational equations solved by the same method).  Writes the end state to ``x_end`` (n,) and
    the derivatives to ``J`` (n, m).
    """
    n = xi0.shape[0]
    m = V.shape[1]
    s = tab_b.shape[0]
    T = 2.0 * np.pi / om
    h = T / steps
    xc = np.empty(n, dtype=np.complex128)
    y = np.empty(n, dtype=np.complex128)
    k_st = np.empty((s, n), dtype=np.complex128)
    du = np.empty(n, dtype=np.complex128)
    work = np.empty((4, 3, N), dtype=np.complex128)
    u = np.empty(3, dtype=np.complex128)
    K1c = np.empty(3, dtype=np.complex128)
    K2c = np.empty(3, dtype=np.complex128)
    for col in range(max(m, 1)):
        for q in range(n):
            xc[q] = xi0[q] + 1j * (COMPLEX_STEP * V[q, col] if m > 0 else 0.0)
        for q in range(3):
            K1c[q] = K1[q] + 1j * (COMPLEX_STEP * W[q, col] if m > 0 else 0.0)
            K2c[q] = K2[q] + 1j * (COMPLEX_STEP * W[q + 3, col] if m > 0 else 0.0)
        for step in range(steps):
            rk_step(
                xc, step * h, h, K1c, K2c, eps, om, case, N, rb, L, d, beta, tab_a, tab_b, tab_c, y, k_st, u, du, work
            )
        for q in range(n):
            x_end[q] = xc[q].real
            if m > 0:
                J[q, col] = xc[q].imag / COMPLEX_STEP


@njit(cache=True, inline="always")
def _record(traj_t, traj_x, traj_u, nt, t, xi, K1, K2, eps, om, tau, u):
    """Trajectory sample ``nt``: time t, state xi and the gait's input at cycle-local time tau (eq. (11), (14));
    returns the next sample's index."""
    gait_input(K1, K2, eps, om, tau, u)
    traj_t[nt] = t
    traj_x[nt] = xi
    traj_u[nt] = u
    return nt + 1


@njit(cache=True, inline="always")
def _gait_cycle(xi, K1, K2, eps, om, h, tc, count, nt, case, geo, steps, sample_every, threshold, tab, scratch, traj):
    """One cycle of ``steps`` steps of length h in place on ``xi``, from time tc; ``count`` steps and ``nt``
    samples so far.  Returns (stopped, count, nt, time reached): stopped when a step reached or crossed a
    singular posture (Case 2 with ``threshold > 0``), xi then back at the state before that step."""
    N, rb, L, d, beta = geo
    tab_a, tab_b, tab_c = tab
    y, y0, k_st, u, du, work = scratch
    traj_t, traj_x, traj_u = traj
    n = xi.shape[0]
    cap = traj_t.shape[0]
    for step in range(steps):
        tau = step * h
        for q in range(n):
            y0[q] = xi[q]
        crossed = rk_step(
            xi, tau, h, K1, K2, eps, om, case, N, rb, L, d, beta, tab_a, tab_b, tab_c, y, k_st, u, du, work
        )
        count += 1
        tnow = tau + h
        if case == 2 and threshold > 0.0 and (crossed or is_singular(xi, N, rb, L, d, beta, threshold)):
            # keep the state before the step, for the caller to find where within the step the margin first
            # falls to the threshold
            for q in range(n):
                xi[q] = y0[q]
            if nt < cap and (count - 1) % sample_every != 0:
                nt = _record(traj_t, traj_x, traj_u, nt, tc + tau, xi, K1, K2, eps, om, tau, u)
            return True, count, nt, tc + tau
        if count % sample_every == 0 and nt < cap:
            nt = _record(traj_t, traj_x, traj_u, nt, tc + tnow, xi, K1, K2, eps, om, tnow, u)
    return False, count, nt, tc


@njit(cache=True)
def integrate_gait(
    xi0,
    K1s,
    K2s,
    epss,
    omegas,
    case,
    N,
    rb,
    L,
    d,
    beta,
    steps,
    sample_every,
    threshold,
    tab_a,
    tab_b,
    tab_c,
    poincare,
    traj_t,
    traj_x,
    traj_u,
    t0,
):
    """Integrate cycle by cycle with a fixed-step explicit Runge-Kutta method (tableau a, b, c).

    Cycle k runs the gait (K1s[k], K2s[k], epss[k], omegas[k]) for one period in ``steps`` steps,
    in cycle-local time.  ``poincare[k+1]`` receives xi after cycle k (the caller puts xi0 in
    ``poincare[0]``).  Every ``sample_every`` steps the state, time and input go to ``traj_*``;
    the first sample is xi0 at t0.  In Case 2 with ``threshold > 0`` the run stops before the first
    step that ends at a singularity margin <= threshold or crosses det = 0 on the way; the state
    before that step is the last sample (the caller refines the stop within the step).

    Returns (status, cycles completed, trajectory samples written, time reached).
    """
    n = xi0.shape[0]
    scratch = (np.empty(n), np.empty(n), np.empty((tab_b.shape[0], n)), np.empty(3), np.empty(n), np.empty((4, 3, N)))
    traj = (traj_t, traj_x, traj_u)
    xi = xi0.copy()
    nt = 0
    if traj_t.shape[0] > 0:
        nt = _record(traj_t, traj_x, traj_u, 0, t0, xi, K1s[0], K2s[0], epss[0], omegas[0], 0.0, scratch[3])
    count = 0
    tc = t0
    for cyc in range(K1s.shape[0]):
        T = 2.0 * np.pi / omegas[cyc]
        stopped, count, nt, t_end = _gait_cycle(
            xi,
            K1s[cyc],
            K2s[cyc],
            epss[cyc],
            omegas[cyc],
            T / steps,
            tc,
            count,
            nt,
            case,
            (N, rb, L, d, beta),
            steps,
            sample_every,
            threshold,
            (tab_a, tab_b, tab_c),
            scratch,
            traj,
        )
        if stopped:
            return STATUS_SINGULAR, cyc, nt, t_end
        poincare[cyc + 1] = xi
        tc += T
    return STATUS_OK, K1s.shape[0], nt, tc
