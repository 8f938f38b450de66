"""The peers of ``bench_peers.py``, all on the same model (not a benchmark itself).

Model: the paper's translation gait (Sec. IV-B), Case 2 (u = root joint rates), geometry body radius 1,
L = 2, d = 1, vertex angles -120, 0, +120 deg; K1 = [0, -0.69, 0], K2 = [0.49, 0, 0.49], eps = 0.2,
omega = 1, u(t) = K1 ubar1 + K2 ubar2 with ubar = eps omega [-sin omega t, cos omega t]; from
xi0 = [pi/2, 0, -pi/2, 0, 0, 0, 0, 0, 0].  The N = 3 variant adds a third link per branch (same L, d),
starting straight (all hinges 0).

The right-hand side in closed form (the same formulas as ``trident_cli.dynamics._kernels.rhs``, written out for
N = 2 and N = 3, no loop over links, no matrix solve):

* psi_i1 = beta_i + phi_i1; the proximal wheel's rows a_i = [-sin psi_i1, cos psi_i1, e_i1 . W_i1] with
  e_i1 . W_i1 = rb cos(phi_i1) + d.  The body twist (vx, vy, om) in the body frame solves
  a (vx, vy, om) = -d u: an explicit 3x3 Cramer solve.
* Hinge j of branch i (psi_ij its body-frame heading, P_ij its joint position): the no-slip relation
  -d psidot_ij = -sin psi_ij vx + cos psi_ij vy + om (cos psi_ij P_ij,x + sin psi_ij P_ij,y + d)
  + L sum_{m<j} psidot_im cos(psi_ij - psi_im), and phidot_ij = psidot_ij - psidot_i,j-1.
* Pose: xdot = cos th vx - sin th vy, ydot = sin th vx + cos th vy, thdot = om.

Peers (each at the loosest tolerance of a ladder that meets the accuracy target, see ``bench_peers.py``):

a. ``scipy``: pure-Python scalar closed form (``math``, no numpy in the RHS) in ``solve_ivp(DOP853)``.
b. ``numbalsoda``: ``numbalsoda.dop853`` (Hairer's DOP853, compiled) on a numba ``cfunc`` RHS.
c. ``diffrax``: ``diffeqsolve(Dopri8, PIDController)``, ``jax.jit``, float64 (compile time apart).
d. ``baseline``: ``bench/_baseline.py``'s matrix form (``constraint_matrices`` + ``np.linalg.solve``)
   in ``solve_ivp(DOP853)``.
e. ``trident``: ``trident_cli.dynamics.simulate.simulate`` (general fixed-step integrator), and the closed-form
   route when it exists (``closed_route()``).

Optional packages are imported lazily; ``available()`` says which peers can run and why not.
"""

from __future__ import annotations

import inspect
import math
import time

import numpy as np
from _baseline import EPS, GEOM, K1, K2, OMEGA, XI0, T, rhs_matrix

RB, LL, DD = float(GEOM.body_radius), float(GEOM.link_length), float(GEOM.wheel_offset)
BETA = (-2.0 * math.pi / 3.0, 0.0, 2.0 * math.pi / 3.0)
CB = tuple(math.cos(b) for b in BETA)
SB = tuple(math.sin(b) for b in BETA)
# u(t) = EO (-K1 sin(om t) + K2 cos(om t)), per component
EO = EPS * OMEGA
A1 = tuple(-EO * float(k) for k in K1)  # coefficient of sin(om t)
A2 = tuple(EO * float(k) for k in K2)  # coefficient of cos(om t)

XI0_N3 = np.array([np.pi / 2, 0.0, -np.pi / 2] + [0.0] * 6 + [0.0, 0.0, 0.0])


def geometry(N: int):
    from trident_cli.model.geometry import Geometry

    return Geometry(body_radius=RB, link_length=LL, wheel_offset=DD, links_per_branch=N)


def gait():
    from trident_cli.model.gait import Gait

    return Gait(K1, K2, EPS, OMEGA)


def xi0(N: int) -> np.ndarray:
    return XI0.copy() if N == 2 else XI0_N3.copy()


# ---------------------------------------------------------------------------------------------
# a. pure-Python closed form (N = 2)


def rhs_py(t, y):
    """xi_dot for N = 2, Case 2, as a list (scalar ``math`` only)."""
    s_, c_ = math.sin(OMEGA * t), math.cos(OMEGA * t)
    u0 = A1[0] * s_ + A2[0] * c_
    u1 = A1[1] * s_ + A2[1] * c_
    u2 = A1[2] * s_ + A2[2] * c_
    p0, p1, p2 = y[0], y[1], y[2]
    # proximal links: psi_i1 = beta_i + phi_i1
    c0, s0 = math.cos(BETA[0] + p0), math.sin(BETA[0] + p0)
    c1, s1 = math.cos(p1), math.sin(p1)  # beta_2 = 0
    c2, s2 = math.cos(BETA[2] + p2), math.sin(BETA[2] + p2)
    e0 = RB * math.cos(p0) + DD
    e1 = RB * c1 + DD
    e2 = RB * math.cos(p2) + DD
    # Cramer on rows [-s_i, c_i, e_i] (vx, vy, om) = -d u_i
    m00 = c1 * e2 - e1 * c2
    m01 = e1 * (-s2) - (-s1) * e2
    m02 = (-s1) * c2 - c1 * (-s2)
    det = -s0 * m00 + c0 * m01 + e0 * m02
    b0, b1, b2 = -DD * u0, -DD * u1, -DD * u2
    inv = 1.0 / det
    vx = (m00 * b0 + (e0 * c2 - c0 * e2) * b1 + (c0 * e1 - e0 * c1) * b2) * inv
    vy = (m01 * b0 + ((-s0) * e2 - e0 * (-s2)) * b1 + (e0 * (-s1) - (-s0) * e1) * b2) * inv
    om = (m02 * b0 + (c0 * (-s2) - (-s0) * c2) * b1 + ((-s0) * c1 - c0 * (-s1)) * b2) * inv
    # hinges: psi_i2 = psi_i1 + phi_i2, joint at P = rb (cb, sb) + L (c_i1, s_i1)
    q0, q1, q2 = y[3], y[4], y[5]
    cq0, sq0 = math.cos(q0), math.sin(q0)
    cq1, sq1 = math.cos(q1), math.sin(q1)
    cq2, sq2 = math.cos(q2), math.sin(q2)
    h0c, h0s = c0 * cq0 - s0 * sq0, s0 * cq0 + c0 * sq0
    h1c, h1s = c1 * cq1 - s1 * sq1, s1 * cq1 + c1 * sq1
    h2c, h2s = c2 * cq2 - s2 * sq2, s2 * cq2 + c2 * sq2
    w0 = h0c * (RB * CB[0] + LL * c0) + h0s * (RB * SB[0] + LL * s0) + DD
    w1 = h1c * (RB + LL * c1) + h1s * (LL * s1) + DD
    w2 = h2c * (RB * CB[2] + LL * c2) + h2s * (RB * SB[2] + LL * s2) + DD
    r0 = -(-h0s * vx + h0c * vy + om * w0 + LL * u0 * cq0) / DD
    r1 = -(-h1s * vx + h1c * vy + om * w1 + LL * u1 * cq1) / DD
    r2 = -(-h2s * vx + h2c * vy + om * w2 + LL * u2 * cq2) / DD
    th = y[8]
    ct, st = math.cos(th), math.sin(th)
    return [u0, u1, u2, r0 - u0, r1 - u1, r2 - u2, ct * vx - st * vy, st * vx + ct * vy, om]


def solve_scipy(rhs, y0: np.ndarray, t_eval: np.ndarray, rtol: float, atol: float) -> tuple[np.ndarray, int]:
    """``solve_ivp(DOP853)`` from 0 to t_eval[-1], states at ``t_eval`` (M, n) and nfev."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
    if sol.status != 0:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return sol.y.T, int(sol.nfev)


def run_scipy(y0, t_eval, rtol, atol):
    return solve_scipy(rhs_py, y0, t_eval, rtol, atol)[0]


def run_baseline(y0, t_eval, rtol, atol):
    return solve_scipy(rhs_matrix, y0, t_eval, rtol, atol)[0]


# ---------------------------------------------------------------------------------------------
# b. numbalsoda on a numba cfunc (N = 2 and N = 3)

_NBL: dict = {}


def _build_numbalsoda():
    import numba as nb
    from numba import cfunc, njit
    from numbalsoda import dop853, lsoda_sig

    rb, L, d, om_g = RB, LL, DD, OMEGA
    a1, a2, cb, sb = A1, A2, CB, SB

    @njit(inline="always")
    def twist(c0, s0, c1, s1, c2, s2, e0, e1, e2, u0, u1, u2):
        m00 = c1 * e2 - e1 * c2
        m01 = -e1 * s2 + s1 * e2
        m02 = -s1 * c2 + c1 * s2
        det = -s0 * m00 + c0 * m01 + e0 * m02
        b0, b1, b2 = -d * u0, -d * u1, -d * u2
        inv = 1.0 / det
        vx = (m00 * b0 + (e0 * c2 - c0 * e2) * b1 + (c0 * e1 - e0 * c1) * b2) * inv
        vy = (m01 * b0 + (-s0 * e2 + e0 * s2) * b1 + (-e0 * s1 + s0 * e1) * b2) * inv
        om = (m02 * b0 + (-c0 * s2 + s0 * c2) * b1 + (-s0 * c1 + c0 * s1) * b2) * inv
        return vx, vy, om

    @njit(inline="always")
    def f2(t, y, dy):
        sw, cw = math.sin(om_g * t), math.cos(om_g * t)
        u0 = a1[0] * sw + a2[0] * cw
        u1 = a1[1] * sw + a2[1] * cw
        u2 = a1[2] * sw + a2[2] * cw
        c0, s0 = math.cos(cb_ang0 + y[0]), math.sin(cb_ang0 + y[0])
        c1, s1 = math.cos(y[1]), math.sin(y[1])
        c2, s2 = math.cos(cb_ang2 + y[2]), math.sin(cb_ang2 + y[2])
        vx, vy, om = twist(
            c0, s0, c1, s1, c2, s2, rb * math.cos(y[0]) + d, rb * c1 + d, rb * math.cos(y[2]) + d, u0, u1, u2
        )
        cq0, sq0 = math.cos(y[3]), math.sin(y[3])
        cq1, sq1 = math.cos(y[4]), math.sin(y[4])
        cq2, sq2 = math.cos(y[5]), math.sin(y[5])
        h0c, h0s = c0 * cq0 - s0 * sq0, s0 * cq0 + c0 * sq0
        h1c, h1s = c1 * cq1 - s1 * sq1, s1 * cq1 + c1 * sq1
        h2c, h2s = c2 * cq2 - s2 * sq2, s2 * cq2 + c2 * sq2
        w0 = h0c * (rb * cb[0] + L * c0) + h0s * (rb * sb[0] + L * s0) + d
        w1 = h1c * (rb + L * c1) + h1s * (L * s1) + d
        w2 = h2c * (rb * cb[2] + L * c2) + h2s * (rb * sb[2] + L * s2) + d
        r0 = -(-h0s * vx + h0c * vy + om * w0 + L * u0 * cq0) / d
        r1 = -(-h1s * vx + h1c * vy + om * w1 + L * u1 * cq1) / d
        r2 = -(-h2s * vx + h2c * vy + om * w2 + L * u2 * cq2) / d
        ct, st = math.cos(y[8]), math.sin(y[8])
        dy[0] = u0
        dy[1] = u1
        dy[2] = u2
        dy[3] = r0 - u0
        dy[4] = r1 - u1
        dy[5] = r2 - u2
        dy[6] = ct * vx - st * vy
        dy[7] = st * vx + ct * vy
        dy[8] = om

    @njit(inline="always")
    def branch3(c1, s1, px, py, q, p, vx, vy, om, u):
        """Branch with 3 links: root heading (c1, s1) at vertex (px, py), hinges q, p; returns the
        two hinge rates."""
        # link 2
        cq, sq = math.cos(q), math.sin(q)
        c2, s2 = c1 * cq - s1 * sq, s1 * cq + c1 * sq
        jx, jy = px + L * c1, py + L * s1
        w2 = c2 * jx + s2 * jy + d
        r2 = -(-s2 * vx + c2 * vy + om * w2 + L * u * cq) / d
        # link 3
        cp, sp = math.cos(p), math.sin(p)
        c3, s3 = c2 * cp - s2 * sp, s2 * cp + c2 * sp
        kx, ky = jx + L * c2, jy + L * s2
        w3 = c3 * kx + s3 * ky + d
        # cos(psi_3 - psi_1) = c3 c1 + s3 s1, cos(psi_3 - psi_2) = cos p
        r3 = -(-s3 * vx + c3 * vy + om * w3 + L * u * (c3 * c1 + s3 * s1) + L * r2 * cp) / d
        return r2 - u, r3 - r2

    @njit(inline="always")
    def f3(t, y, dy):
        sw, cw = math.sin(om_g * t), math.cos(om_g * t)
        u0 = a1[0] * sw + a2[0] * cw
        u1 = a1[1] * sw + a2[1] * cw
        u2 = a1[2] * sw + a2[2] * cw
        c0, s0 = math.cos(cb_ang0 + y[0]), math.sin(cb_ang0 + y[0])
        c1, s1 = math.cos(y[1]), math.sin(y[1])
        c2, s2 = math.cos(cb_ang2 + y[2]), math.sin(cb_ang2 + y[2])
        vx, vy, om = twist(
            c0, s0, c1, s1, c2, s2, rb * math.cos(y[0]) + d, rb * c1 + d, rb * math.cos(y[2]) + d, u0, u1, u2
        )
        g0, k0 = branch3(c0, s0, rb * cb[0], rb * sb[0], y[3], y[6], vx, vy, om, u0)
        g1, k1 = branch3(c1, s1, rb, 0.0, y[4], y[7], vx, vy, om, u1)
        g2, k2 = branch3(c2, s2, rb * cb[2], rb * sb[2], y[5], y[8], vx, vy, om, u2)
        ct, st = math.cos(y[11]), math.sin(y[11])
        dy[0] = u0
        dy[1] = u1
        dy[2] = u2
        dy[3] = g0
        dy[4] = g1
        dy[5] = g2
        dy[6] = k0
        dy[7] = k1
        dy[8] = k2
        dy[9] = ct * vx - st * vy
        dy[10] = st * vx + ct * vy
        dy[11] = om

    @cfunc(lsoda_sig, cache=True)
    def rhs2(t, y_, dy_, p_):
        cnt = nb.carray(p_, (1,))
        cnt[0] += 1.0  # counts the calls (in dop853's data array)
        f2(t, nb.carray(y_, (9,)), nb.carray(dy_, (9,)))

    @cfunc(lsoda_sig, cache=True)
    def rhs3(t, y_, dy_, p_):
        cnt = nb.carray(p_, (1,))
        cnt[0] += 1.0
        f3(t, nb.carray(y_, (12,)), nb.carray(dy_, (12,)))

    from scipy.integrate._ivp import dop853_coefficients as dc

    tab_a = np.ascontiguousarray(dc.A[:12, :12], dtype=float)
    tab_b = np.ascontiguousarray(dc.B, dtype=float)
    tab_c = np.ascontiguousarray(dc.C[:12], dtype=float)

    def make_ref(f):
        @njit(cache=True)
        def ref(y0, cycles, steps, every, out):
            """Fixed-step DOP853 (8th-order weights) with Kahan-compensated state updates and cycle-local
            time: round-off does not accumulate over the 10^6 steps of a long run (the heading reaches
            hundreds of radians, where plain summation loses ~1e-8; sin(omega t) at t ~ 6e4 is off by
            ~1e-12 per call).  ``out`` gets the state every
            ``every`` steps, from step 0."""
            n = y0.shape[0]
            y = y0.copy()
            comp = np.zeros(n)
            k = np.empty((12, n))
            ys = np.empty(n)
            du = np.empty(n)
            h = 2.0 * math.pi / om_g / steps
            out[0] = y
            w = 1
            for _cyc in range(cycles):
                for st in range(steps):
                    t = st * h  # cycle-local time (u is periodic): no rounding of a large t
                    for i in range(12):
                        for q in range(n):
                            acc = 0.0
                            for r in range(i):
                                acc += tab_a[i, r] * k[r, q]
                            ys[q] = y[q] + h * acc
                        f(t + tab_c[i] * h, ys, du)
                        for q in range(n):
                            k[i, q] = du[q]
                    for q in range(n):
                        inc = 0.0
                        for i in range(12):
                            inc += tab_b[i] * k[i, q]
                        # Kahan: y += h * inc
                        yv = h * inc - comp[q]
                        tnew = y[q] + yv
                        comp[q] = (tnew - y[q]) - yv
                        y[q] = tnew
                    if (st + 1) % every == 0:
                        out[w] = y
                        w += 1
            return w

        return ref

    _NBL.update(dop853=dop853, ptr={2: rhs2.address, 3: rhs3.address}, ref={2: make_ref(f2), 3: make_ref(f3)})


cb_ang0, cb_ang2 = BETA[0], BETA[2]


def run_numbalsoda(y0, t_eval, rtol, atol, N: int = 2, counter: np.ndarray | None = None):
    """numbalsoda.dop853 on the compiled RHS: states at ``t_eval`` (M, n).  ``counter`` (1,) receives
    the number of RHS calls (the cfunc counts them in dop853's ``data`` array)."""
    if not _NBL:
        _build_numbalsoda()
    mx = int(max(10_000, 400 * t_eval[-1] / T))  # total step cap of Hairer's code
    data = np.zeros(1) if counter is None else counter
    usol, ok = _NBL["dop853"](
        _NBL["ptr"][N],
        np.ascontiguousarray(y0, dtype=float),
        np.ascontiguousarray(t_eval, dtype=float),
        data=data,
        rtol=rtol,
        atol=atol,
        mxstep=mx,
    )
    if not ok:
        raise RuntimeError("numbalsoda dop853 failed")
    return usol


REF_STEPS = 128  # per cycle: truncation ~1e-17 per cycle here (4^8 below 32 steps' ~1e-12)


def run_reference(N: int, cycles: int, spc: int, steps: int = REF_STEPS) -> np.ndarray:
    """The reference: states at t = k T / spc, k = 0 .. cycles * spc, by the compensated fixed-step
    DOP853 at ``REF_STEPS`` steps per cycle on the compiled closed-form RHS (``spc`` divides REF_STEPS)."""
    if not _NBL:
        _build_numbalsoda()
    if steps % spc:
        raise ValueError(f"samples per cycle {spc} must divide {steps}")
    out = np.empty((cycles * spc + 1, 3 * N + 3))
    _NBL["ref"][N](xi0(N), cycles, steps, steps // spc, out)
    return out


def numbalsoda_compile_s() -> float:
    t = time.perf_counter()
    _build_numbalsoda()
    run_numbalsoda(XI0, np.array([0.0, T]), 1e-6, 1e-6)
    run_numbalsoda(XI0_N3, np.array([0.0, T]), 1e-6, 1e-6, N=3)
    run_reference(2, 1, 1)
    run_reference(3, 1, 1)
    return time.perf_counter() - t


# ---------------------------------------------------------------------------------------------
# c. diffrax Dopri8 (jit, float64), N = 2

_DFX: dict = {}


def _build_diffrax():
    import jax

    jax.config.update("jax_enable_x64", True)
    import diffrax
    import jax.numpy as jnp

    a1, a2, cb, sb = (jnp.asarray(v) for v in (A1, A2, CB, SB))
    beta = jnp.asarray(BETA)
    rb, L, d = RB, LL, DD

    def field(t, y, args):
        u = a1 * jnp.sin(OMEGA * t) + a2 * jnp.cos(OMEGA * t)
        psi = beta + y[0:3]
        c, s = jnp.cos(psi), jnp.sin(psi)
        e = rb * jnp.cos(y[0:3]) + d
        (c0, c1, c2), (s0, s1, s2), (e0, e1, e2) = c, s, e
        m00 = c1 * e2 - e1 * c2
        m01 = -e1 * s2 + s1 * e2
        m02 = -s1 * c2 + c1 * s2
        det = -s0 * m00 + c0 * m01 + e0 * m02
        b0, b1, b2 = -d * u[0], -d * u[1], -d * u[2]
        vx = (m00 * b0 + (e0 * c2 - c0 * e2) * b1 + (c0 * e1 - e0 * c1) * b2) / det
        vy = (m01 * b0 + (-s0 * e2 + e0 * s2) * b1 + (-e0 * s1 + s0 * e1) * b2) / det
        om = (m02 * b0 + (-c0 * s2 + s0 * c2) * b1 + (-s0 * c1 + c0 * s1) * b2) / det
        cq, sq = jnp.cos(y[3:6]), jnp.sin(y[3:6])
        hc, hs = c * cq - s * sq, s * cq + c * sq
        w = hc * (rb * cb + L * c) + hs * (rb * sb + L * s) + d
        r = -(-hs * vx + hc * vy + om * w + L * u * cq) / d
        ct, st = jnp.cos(y[8]), jnp.sin(y[8])
        return jnp.concatenate([u, r - u, jnp.stack([ct * vx - st * vy, st * vx + ct * vy, om])])

    term = diffrax.ODETerm(field)
    solver = diffrax.Dopri8()

    def make(max_steps):
        @jax.jit
        def solve(y0, ts, rtol, atol):
            sol = diffrax.diffeqsolve(
                term,
                solver,
                t0=0.0,
                t1=ts[-1],
                dt0=None,
                y0=y0,
                saveat=diffrax.SaveAt(ts=ts),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                max_steps=max_steps,
                throw=False,
            )
            return sol.ys, sol.result == diffrax.RESULTS.successful

        return solve

    _DFX.update(make=make, jnp=jnp, solvers={})


def diffrax_solver(n_cycles: float):
    """The jitted solve for runs of about ``n_cycles`` cycles (one compile per max_steps and ts shape)."""
    if not _DFX:
        _build_diffrax()
    ms = int(2 ** math.ceil(math.log2(max(4096, 200 * n_cycles))))
    if ms not in _DFX["solvers"]:
        _DFX["solvers"][ms] = _DFX["make"](ms)
    return _DFX["solvers"][ms]


def run_diffrax(y0, t_eval, rtol, atol):
    solve = diffrax_solver(t_eval[-1] / T)
    ys, ok = solve(y0, t_eval, rtol, atol)
    ys = np.asarray(ys.block_until_ready())
    if not bool(ok):
        raise RuntimeError("diffrax did not finish (max_steps?)")
    return ys


def diffrax_compile_s(t_eval: np.ndarray) -> float:
    """Seconds of the first call with this ``t_eval`` shape (trace + XLA compile + one run)."""
    t = time.perf_counter()
    run_diffrax(XI0, t_eval, 1e-6, 1e-6)
    return time.perf_counter() - t


# ---------------------------------------------------------------------------------------------
# e. trident


def run_trident(N, cycles, samples_per_cycle, steps_per_cycle=None):
    """``simulate(...)`` as a user calls it; returns (Poincare samples, trajectory t, trajectory xi, steps)."""
    from trident_cli.dynamics.simulate import simulate

    r = simulate(
        geometry(N), xi0(N), gait(), cycles, 2, steps_per_cycle=steps_per_cycle, samples_per_cycle=samples_per_cycle
    )
    if r.status != "ok":
        raise RuntimeError(f"trident: {r.status}: {r.message}")
    return r.poincare, r.t, r.xi, r.steps_per_cycle


def closed_route():
    """HOOK for the closed-form route (issue 9, another engineer's work): a callable
    ``f(cycles, samples_per_cycle) -> SimulationResult`` on the N = 2 model, and how it was found;
    or (None, why not).  Looks for ``trident_cli.dynamics.closed_form.simulate_closed(geom, xi0, gait, cycles,
    samples_per_cycle=...)``, then for ``simulate(..., route="closed")``."""
    try:
        from trident_cli.dynamics.closed_form import simulate_closed  # type: ignore[import-not-found]

        def f(cycles, spc):
            return simulate_closed(geometry(2), xi0(2), gait(), cycles, samples_per_cycle=spc)

        return f, "trident_cli.dynamics.closed_form.simulate_closed"
    except ImportError as exc:
        why = f"trident_cli.dynamics.closed_form.simulate_closed: {exc}"
    from trident_cli.dynamics.simulate import simulate

    if "route" in inspect.signature(simulate).parameters:

        def g(cycles, spc):
            return simulate(geometry(2), xi0(2), gait(), cycles, 2, samples_per_cycle=spc, route="closed")

        return g, 'simulate(..., route="closed")'
    return None, why + '; simulate() has no "route" keyword'


# ---------------------------------------------------------------------------------------------


IMPORT_S: dict[str, float] = {}  #: seconds to import each optional peer (filled by available())


def available() -> dict[str, str | None]:
    """Peer name -> None if it can run, else why not."""
    out: dict[str, str | None] = {"scipy": None, "baseline": None, "trident": None}
    try:
        t = time.perf_counter()
        import numbalsoda  # noqa: F401

        IMPORT_S["numbalsoda"] = time.perf_counter() - t
        out["numbalsoda"] = None
    except Exception as exc:  # an ImportError, or a failed load of its shared library
        out["numbalsoda"] = f"{type(exc).__name__}: {exc}"
    try:
        t = time.perf_counter()
        import diffrax  # noqa: F401
        import jax  # noqa: F401

        IMPORT_S["diffrax"] = time.perf_counter() - t
        out["diffrax"] = None
    except Exception as exc:
        out["diffrax"] = f"{type(exc).__name__}: {exc}"
    return out


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    v = {}
    for p in ("numpy", "scipy", "numba", "numbalsoda", "jax", "jaxlib", "diffrax", "equinox", "trident"):
        try:
            v[p] = version(p)
        except PackageNotFoundError:
            v[p] = "-"
    return v
