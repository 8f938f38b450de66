"""The fast simulator of eq. (4) and (8) under gaits or any input, and its named result.

Contract (kept small, in the spirit of scipy's ``solve_ivp``):

* :func:`simulate` integrates a gait (or one gait per cycle, a *schedule*) cycle by cycle with a
  compiled fixed-step 8th-order Runge-Kutta method (the Dormand-Prince 8(5,3) weights, with a
  whole number of steps per cycle, so every cycle ends exactly on the Poincare section t = kT);
  the step count is chosen by step doubling on the largest-amplitude cycle unless given.
* :func:`simulate_input` integrates any input function u(t) with scipy's adaptive DOP853 on the
  same compiled right-hand side, with the singularity as a terminal event.
* Both return a :class:`SimulationResult`: sample times, states and inputs, the Poincare samples
  xi(kT) (one per completed cycle from k = 0), ``status`` and ``message``.

In Case 2 the run stops at the first step whose end state's singularity margin is at or below
``threshold`` (status ``"singular"``), keeping everything up to there.  Memory stays bounded: the
trajectory is decimated to at most ``max_samples`` samples, the Poincare samples are kept in full.
A Ctrl-C during :func:`simulate` ends the run between chunks with status ``"interrupted"``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .gait import Gait
from .geometry import VERTEX_ANGLES, Geometry
from .kinematics import CASE_ROOT, _check_case, explain_singularity

#: Default stop threshold on the Case-2 singularity margin.
DEFAULT_THRESHOLD = 1e-3
#: Default error target per cycle for the automatic step count (max-norm change under step doubling).
DEFAULT_CYCLE_TOL = 1e-11
_STEP_LADDER = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024)


@dataclass
class SimulationResult:
    """What a simulation returns (arrays are copies the caller owns).

    Attributes:
      t: (M,) sample times; xi: (M, n) states; u: (M, 3) inputs at those times.
      poincare: (K+1, n) xi(kT) for k = 0..K, K = ``cycles`` completed cycles.
      status: "ok", "singular" or "interrupted"; message: a sentence saying what happened.
      xi_end: (n,) the last state reached; t_end: its time.
      steps_per_cycle: the fixed steps used per cycle (0 for :func:`simulate_input`).
      margin_end: the singularity margin at ``xi_end``.
      integrate_s: seconds spent integrating (the compiled kernel's calls, after its code is loaded).
    """

    t: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    poincare: np.ndarray
    cycles: int
    status: str
    message: str
    xi_end: np.ndarray
    t_end: float
    case: int
    steps_per_cycle: int
    margin_end: float
    integrate_s: float = 0.0  #: wall time spent in the integrator itself (no start-up, no step choice)

    @property
    def success(self) -> bool:
        return self.status == "ok"


def _tableau() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from . import _dop853 as dc

    return (np.ascontiguousarray(dc.A, dtype=float), np.ascontiguousarray(dc.B, dtype=float),
            np.ascontiguousarray(dc.C, dtype=float))


_TABLEAU: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _kernels():
    global _TABLEAU
    from . import _kernels as k  # numba is imported only when something is simulated

    if _TABLEAU is None:
        _TABLEAU = _tableau()
    return k, _TABLEAU


def _schedule_arrays(gaits: Sequence[Gait]) -> tuple[np.ndarray, ...]:
    K1s = np.ascontiguousarray([g.K1 for g in gaits], dtype=float).reshape(-1, 3)
    K2s = np.ascontiguousarray([g.K2 for g in gaits], dtype=float).reshape(-1, 3)
    eps = np.ascontiguousarray([g.epsilon for g in gaits], dtype=float)
    om = np.ascontiguousarray([g.omega for g in gaits], dtype=float)
    return K1s, K2s, eps, om


def _geom_args(geom: Geometry) -> tuple:
    return (int(geom.N), float(geom.body_radius), float(geom.link_length), float(geom.wheel_offset),
            np.ascontiguousarray(VERTEX_ANGLES, dtype=float))


def margin(geom: Geometry, xi: np.ndarray) -> float:
    """Singularity margin at ``xi`` (compiled; equals :func:`trident_cli.kinematics.singularity_margin`)."""
    k, _ = _kernels()
    return float(k.margin(np.ascontiguousarray(xi, dtype=float), *_geom_args(geom)))


def _one_cycle(geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, steps: int) -> np.ndarray:
    k, tab = _kernels()
    arrs = _schedule_arrays([gait])
    P = np.zeros((2, xi0.size))
    P[0] = xi0
    empty = (np.zeros(0), np.zeros((0, xi0.size)), np.zeros((0, 3)))
    k.integrate_gait(xi0, *arrs, int(case), *_geom_args(geom), int(steps), 1, 0.0, *tab, P, *empty, 0.0)
    return P[1]


def choose_steps(geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, tol: float = DEFAULT_CYCLE_TOL) -> int:
    """Smallest step count per cycle from a ladder whose one-cycle result moves by <= ``tol`` when
    the steps are doubled (an 8th-order method: that change is the error estimate)."""
    xi0 = np.ascontiguousarray(xi0, dtype=float)
    seen: dict[int, np.ndarray] = {}

    def run(m: int) -> np.ndarray:
        if m not in seen:
            seen[m] = _one_cycle(geom, xi0, gait, case, m)
        return seen[m]

    for n in _STEP_LADDER:
        x, x2 = run(n), run(2 * n)
        if np.all(np.isfinite(x2)) and np.max(np.abs(x - x2)) <= tol * max(1.0, np.max(np.abs(x2))):
            return n
    return _STEP_LADDER[-1]


def _sampling(steps: int, cycles: int, samples_per_cycle: int, max_samples: int) -> tuple[int, int]:
    """(steps between trajectory samples, cycles per chunk multiple) so that samples fall on cycle
    ends, the step count is left as it is, and at most about ``max_samples`` samples are kept."""
    budget = max(max_samples - 1, 1)  # the start sample comes on top of one per sampling point
    want = max(1, min(samples_per_cycle, steps, budget // max(cycles, 1)))
    if budget >= cycles:
        # the smallest divisor of steps giving at most `want` samples per cycle
        every = next(d for d in range(-(-steps // want), steps + 1) if steps % d == 0)
        return every, 1
    per = -(-cycles // budget)  # sample once every `per` cycles
    return steps * per, per


def simulate(
    geom: Geometry,
    xi0: np.ndarray,
    gait: Gait | Sequence[Gait],
    cycles: int | None = None,
    case: int = CASE_ROOT,
    *,
    steps_per_cycle: int | None = None,
    samples_per_cycle: int = 32,
    max_samples: int = 200_000,
    threshold: float = DEFAULT_THRESHOLD,
    cycle_tol: float = DEFAULT_CYCLE_TOL,
    chunk_cycles: int = 200,
    progress: Callable[[int, int], None] | None = None,
    t0: float = 0.0,
) -> SimulationResult:
    """Integrate eq. (8) (``case=2``, u = root rates) or eq. (4) (``case=1``, u = base velocity).

    ``gait``: one :class:`~trident_cli.gait.Gait` repeated for ``cycles`` cycles, or a schedule
    (one gait per cycle; ``cycles`` then defaults to its length).  ``xi0`` (n,) with n = 3N+3.
    ``progress(done, total)`` is called after every chunk of ``chunk_cycles`` cycles.
    A Case-2 start at or below ``threshold`` raises :class:`~trident_cli.kinematics.SingularPostureError`.
    """
    from .kinematics import SingularPostureError

    _check_case(case)
    xi0 = np.ascontiguousarray(np.asarray(xi0, dtype=float).reshape(-1))
    if xi0.size != geom.n_state or not np.all(np.isfinite(xi0)):
        raise ValueError(f"xi0 must be {geom.n_state} finite numbers, got shape {xi0.shape}")
    schedule = [gait] if isinstance(gait, Gait) else list(gait)
    if cycles is None:
        cycles = len(schedule)
    if not isinstance(gait, Gait):
        if len(schedule) < cycles:
            raise ValueError(f"the schedule has {len(schedule)} gaits for {cycles} cycles")
        schedule = schedule[:cycles]
    k, tab = _kernels()
    g_args = _geom_args(geom)
    if case == CASE_ROOT and threshold > 0 and k.margin(xi0, *g_args) <= threshold:
        raise SingularPostureError(explain_singularity(geom, xi0[: geom.n_shape]).message)
    n = xi0.size
    if cycles == 0:
        m = float(k.margin(xi0, *g_args))
        return SimulationResult(np.array([t0]), xi0[None].copy(), np.zeros((1, 3)), xi0[None].copy(), 0, "ok",
                                "no cycles to run", xi0.copy(), t0, case, 0, m)
    if steps_per_cycle is None:
        if isinstance(gait, Gait):
            widest = gait
        else:
            amp = [g.epsilon * (np.linalg.norm(g.K1) + np.linalg.norm(g.K2)) * g.omega for g in schedule]
            widest = schedule[int(np.argmax(amp))]
        steps = choose_steps(geom, xi0, widest, case, cycle_tol)
    else:
        steps = int(steps_per_cycle)
        if steps < 1:
            raise ValueError(f"steps_per_cycle must be >= 1, got {steps_per_cycle}")
    sample_every, chunk_unit = _sampling(steps, cycles, samples_per_cycle, max_samples)
    chunk_cycles = max(chunk_unit, chunk_cycles - chunk_cycles % chunk_unit)
    cap = (steps * cycles) // sample_every + 2
    tt, tx, tu = np.empty(cap), np.empty((cap, n)), np.empty((cap, 3))
    P = np.empty((cycles + 1, n))
    P[0] = xi0
    if isinstance(gait, Gait):
        K1s, K2s = np.tile(gait.K1, (cycles, 1)), np.tile(gait.K2, (cycles, 1))
        eps, om = np.full(cycles, gait.epsilon), np.full(cycles, gait.omega)
    else:
        K1s, K2s, eps, om = _schedule_arrays(schedule)
    done, nt, t, status = 0, 0, t0, k.STATUS_OK
    xi = xi0.copy()
    interrupted = False
    # load the compiled code (from numba's disk cache) outside the timed integration
    k.integrate_gait(xi0, K1s[:0], K2s[:0], eps[:0], om[:0], int(case), *g_args, int(steps), int(sample_every),
                     0.0, *tab, np.empty((1, n)), tt[:0], tx[:0], tu[:0], float(t0))
    t_int = 0.0
    with _InterruptFlag() as stop:
        while done < cycles and not stop.raised:
            m = min(chunk_cycles, cycles - done)
            sl = slice(done, done + m)
            Pc = np.empty((m + 1, n))
            Pc[0] = xi
            # every chunk after the first starts on the previous one's last sample (its end): overwrite it
            first = nt if done == 0 else nt - 1
            tic = time.perf_counter()
            status, c_done, w, t = k.integrate_gait(
                xi, K1s[sl], K2s[sl], eps[sl], om[sl], int(case), *g_args, int(steps), int(sample_every),
                float(threshold if case == CASE_ROOT else 0.0), *tab, Pc,
                tt[first:], tx[first:], tu[first:], float(t),
            )
            t_int += time.perf_counter() - tic
            nt = first + w
            P[done + 1 : done + 1 + c_done] = Pc[1 : c_done + 1]
            done += c_done
            xi = Pc[c_done].copy() if status == k.STATUS_OK else tx[nt - 1].copy()
            if progress is not None:
                progress(done, cycles)
            if status != k.STATUS_OK:
                break
    interrupted = stop.raised
    if status == k.STATUS_OK and tt[nt - 1] != t:
        # a thinned trajectory need not end on a sample: the end state is the last Poincare sample
        g_last = gait if isinstance(gait, Gait) else schedule[done - 1]
        tt[nt], tx[nt], tu[nt] = t, P[done], g_last.input(g_last.period)
        nt += 1
    xi_end = P[done].copy() if status == k.STATUS_OK else tx[nt - 1].copy()
    m_end = float(k.margin(xi_end, *g_args))

    def tc_of(c: int) -> float:
        """Start time of cycle c."""
        return t0 + float(np.sum(2.0 * np.pi / om[:c]))
    if interrupted:
        st, msg = "interrupted", f"interrupted after {done} of {cycles} cycles"
    elif status == k.STATUS_SINGULAR:
        st = "singular"
        g_c = gait if isinstance(gait, Gait) else schedule[done]
        tc = tc_of(done)
        hit = _first_hit(geom, P[done], g_c, t - tc, g_c.period / steps, threshold)
        if hit is not None:
            # finish at the first instant in the step where the margin falls to the threshold
            x_star = _partial_step(geom, xi_end, g_c, t - tc, hit - (t - tc), case)
            tt_, tx_, tu_ = np.append(tt[:nt], tc + hit), np.vstack([tx[:nt], x_star]), np.vstack([tu[:nt], g_c.input(hit)])
            xi_end, t = x_star, tc + hit
            m_end = float(k.margin(xi_end, *g_args))
        else:
            tt_, tx_, tu_ = tt[:nt], tx[:nt], tu[:nt]
        msg = (f"stopped at t = {t:.6g} during cycle {done + 1} of {cycles}: singularity margin {m_end:.3e} "
               f"(threshold {threshold:.1e}). " + explain_singularity(geom, xi_end[: geom.n_shape]).message)
        return SimulationResult(tt_.copy(), tx_.copy(), tu_.copy(), P[: done + 1].copy(), done, st, msg, xi_end.copy(),
                                float(t), case, steps, m_end, t_int)
    else:
        st, msg = "ok", f"completed {cycles} cycles"
    return SimulationResult(tt[:nt].copy(), tx[:nt].copy(), tu[:nt].copy(), P[: done + 1].copy(), done, st, msg,
                            xi_end, float(t), case, steps, m_end, t_int)


class _InterruptFlag:
    """Ctrl-C during a run sets a flag that the chunk loop reads between chunks (so that the
    trajectory and the Poincare samples stay consistent), instead of raising somewhere in between.
    Outside the main thread (where signal handlers cannot be set) it does nothing."""

    def __enter__(self) -> _InterruptFlag:
        import signal
        import threading

        self.raised = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.raised = True

    def __exit__(self, *exc) -> bool:
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        if exc[0] is KeyboardInterrupt:  # raised by other code in the loop (e.g. a progress callback)
            self.raised = True
            return True
        return False


def _first_hit(geom: Geometry, xi_cycle: np.ndarray, gait: Gait, tau: float, h: float, threshold: float
               ) -> float | None:
    """First cycle-local time in [tau, tau + h] where the Case-2 margin falls to ``threshold`` or the
    proximal determinant changes sign, on the roots' closed-form path phi_.1(cycle start) + int_0^t u
    (the margin depends on the roots alone).  None if there is none."""
    k, _ = _kernels()
    g_args = _geom_args(geom)
    x = np.array(xi_cycle, dtype=float)

    def state(s: float) -> np.ndarray:
        x[:3] = xi_cycle[:3] + gait.integral(s)
        return x

    sign0 = np.sign(k.prox_det_bound(state(tau), *g_args)[0])

    def bad(s: float) -> bool:
        det = k.prox_det_bound(state(s), *g_args)[0]
        return bool(np.sign(det) != sign0 or k.margin(state(s), *g_args) <= threshold)

    grid = np.linspace(tau, tau + h, 65)
    for a, b in zip(grid[:-1], grid[1:]):
        if bad(b):
            for _ in range(60):
                m = 0.5 * (a + b)
                a, b = (a, m) if bad(m) else (m, b)
            return float(b)
    return None


def _partial_step(geom: Geometry, xi: np.ndarray, gait: Gait, tau: float, h: float, case: int) -> np.ndarray:
    """One Runge-Kutta step of length h (<= the run's step) from ``xi`` at cycle-local time tau."""
    k, tab = _kernels()
    n = geom.n_state
    x = np.array(xi, dtype=float)
    k.rk_step(x, float(tau), float(h), gait.K1, gait.K2, gait.epsilon, gait.omega, int(case), *_geom_args(geom), *tab,
              np.empty(n), np.empty((tab[1].size, n)), np.empty(3), np.empty(n), np.empty((4, 3, geom.N)))
    return x


def rhs_function(geom: Geometry, case: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The compiled state equation as a Python function ``(xi (n,), u (3,)) -> xi_dot (n,)``."""
    k, _ = _kernels()
    g_args = _geom_args(geom)
    work = np.empty((4, 3, geom.N))
    _check_case(case)

    def f(xi: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.empty(geom.n_state)
        k.rhs(np.ascontiguousarray(xi, dtype=float), np.ascontiguousarray(u, dtype=float), int(case),
              *g_args, out, work)
        return out

    return f


def simulate_input(
    geom: Geometry,
    xi0: np.ndarray,
    u: Callable[[float], np.ndarray],
    t_span: tuple[float, float],
    case: int = CASE_ROOT,
    *,
    period: float | None = None,
    t_eval: np.ndarray | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_step: float = np.inf,
) -> SimulationResult:
    """Integrate eq. (4) or (8) under any input ``u(t) -> (3,)`` with adaptive DOP853.

    ``period``: if given, the Poincare samples are xi(t0 + k period).  In Case 2 the singularity
    margin reaching ``threshold`` is a terminal event.
    """
    from scipy.integrate import solve_ivp

    from .kinematics import SingularPostureError

    xi0 = np.asarray(xi0, dtype=float).reshape(-1)
    f = rhs_function(geom, case)
    t0, t1 = map(float, t_span)
    if case == CASE_ROOT and threshold > 0 and margin(geom, xi0) <= threshold:
        raise SingularPostureError(explain_singularity(geom, xi0[: geom.n_shape]).message)
    events = []
    if case == CASE_ROOT and threshold > 0:
        k, _ = _kernels()
        g_args = _geom_args(geom)

        def singular(t, y):
            return margin(geom, y) - threshold

        def crossing(t, y):  # the signed determinant: a crossing cannot hide between two steps
            return k.prox_det_bound(np.ascontiguousarray(y, dtype=float), *g_args)[0]

        singular.terminal = crossing.terminal = True
        singular.direction = -1
        events.extend([singular, crossing])
    if t_eval is None and period is not None:
        t_eval = t0 + period * np.arange(0, int(np.floor((t1 - t0) / period + 1e-9)) + 1)
    tic = time.perf_counter()
    sol = solve_ivp(lambda t, y: f(y, u(t)), (t0, t1), xi0, method="DOP853", rtol=rtol, atol=atol,
                    max_step=max_step, events=events or None, t_eval=t_eval, dense_output=period is not None)
    t_int = time.perf_counter() - tic
    ts, ys = sol.t, sol.y.T
    hits = [(float(te[0]), ye[0]) for te, ye in zip(sol.t_events or [], sol.y_events or []) if len(te)]
    t_end = min(hits, key=lambda h: h[0])[0] if hits else float(ts[-1] if ts.size else t0)
    xi_end = sol.sol(t_end) if sol.sol is not None else (ys[-1] if ys.size else xi0)
    if hits:
        xi_end = min(hits, key=lambda h: h[0])[1]
        status = "singular"
        msg = f"stopped at t = {t_end:.6g}: " + explain_singularity(geom, xi_end[: geom.n_shape]).message
    elif sol.status != 0:
        status, msg = "failed", sol.message
    else:
        status, msg = "ok", "completed"
    if period is not None:
        kmax = int(np.floor((t_end - t0) / period + 1e-9))
        P = np.array([sol.sol(t0 + k * period) for k in range(kmax + 1)])
    else:
        P, kmax = xi0[None].copy(), 0
    us = np.array([u(t) for t in ts]).reshape(-1, 3)
    return SimulationResult(ts, ys, us, P, kmax, status, msg, np.asarray(xi_end), t_end, case, 0,
                            margin(geom, xi_end), t_int)


def concatenate(parts: Sequence[SimulationResult]) -> SimulationResult:
    """Join consecutive runs (each starting where the previous ended) into one result.

    The first sample and Poincare sample of every later part repeat the previous part's end and are
    dropped; status, message and end state are the last part's.
    """
    if not parts:
        raise ValueError("nothing to concatenate")
    first, last = parts[0], parts[-1]
    t = np.concatenate([first.t] + [p.t[1:] for p in parts[1:]])
    xi = np.concatenate([first.xi] + [p.xi[1:] for p in parts[1:]])
    u = np.concatenate([first.u] + [p.u[1:] for p in parts[1:]])
    P = np.concatenate([first.poincare] + [p.poincare[1:] for p in parts[1:]])
    return SimulationResult(t, xi, u, P, sum(p.cycles for p in parts), last.status, last.message,
                            last.xi_end.copy(), last.t_end, last.case, max(p.steps_per_cycle for p in parts),
                            last.margin_end, sum(p.integrate_s for p in parts))


def loop_min_margin(geom: Geometry, xi: np.ndarray, gait: Gait, samples: int = 721) -> tuple[float, float]:
    """Smallest Case-2 singularity margin on the root joints' loop over one cycle from ``xi``, and when.

    In Case 2 the roots follow phi_.1(t) = phi_.1(0) + int_0^t u exactly, and the margin depends on
    the roots alone, so this needs no simulation.  A change of sign of the proximal determinant between
    two samples is a crossing of a singular posture (margin 0), located by bisection.
    """
    k, _ = _kernels()
    g_args = _geom_args(geom)
    ts = np.linspace(0.0, gait.period, samples)
    x = np.array(xi, dtype=float)

    def at(t: float) -> tuple[float, float]:
        x[:3] = xi[:3] + gait.integral(t)
        return float(k.prox_det_bound(x, *g_args)[0]), float(k.margin(x, *g_args))

    vals = [at(t) for t in ts]
    for (a, (da, _)), (b, (db, _)) in zip(zip(ts[:-1], vals[:-1]), zip(ts[1:], vals[1:])):
        if da * db <= 0:
            for _ in range(60):
                m = 0.5 * (a + b)
                dm = at(m)[0]
                a, b, da = (a, m, da) if da * dm <= 0 else (m, b, dm)
            return 0.0, float(0.5 * (a + b))
    i = int(np.argmin([v[1] for v in vals]))
    return vals[i][1], float(ts[i])
