"""The general route of eq. (4) and (8): a compiled fixed-step integrator for any robot and any schedule,
and scipy's adaptive DOP853 for any input.

* :func:`simulate_general` integrates a gait (or one gait per cycle, a *schedule*) cycle by cycle with a
  compiled fixed-step 8th-order Runge-Kutta method (the Dormand-Prince 8(5,3) weights, with a whole number
  of steps per cycle, so every cycle ends exactly on the Poincare section t = kT); the step count is chosen
  by step doubling on the largest-amplitude cycle (:func:`step_choice`) unless given.  It is the route
  :func:`trident_cli.dynamics.simulate.simulate` takes where the closed form does not apply.
* :func:`simulate_input` integrates any input function u(t) with scipy's adaptive DOP853 on the same
  compiled right-hand side (:func:`rhs_function`), with the singularity as a terminal event.
* :func:`one_cycle` is the exact one-cycle map xi(0) -> xi(T) (the public entry the control algorithms
  use), :func:`flow_derivatives` the same with exact derivatives.

In Case 2 a run stops at the first step whose end state's singularity margin is at or below ``threshold``
(status ``"singular"``), keeping everything up to there; the stop is then refined within the step
(:func:`_first_hit`).  Memory stays bounded: the trajectory is decimated to at most ``max_samples``
samples, the Poincare samples are kept in full, and gaits are expanded chunk by chunk.  A ``cancel()``
callable returning True ends the run between chunks with status ``"interrupted"`` (the library installs
no signal handler: that is the caller's).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from trident_cli.core import errors
from trident_cli.dynamics.result import DEFAULT_THRESHOLD, SimulationResult
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import VERTEX_ANGLES, Geometry
from trident_cli.model.kinematics import CASE_ROOT, _check_case, explain_singularity

#: Default error target per cycle for the automatic step count (max-norm change under step doubling).
DEFAULT_CYCLE_TOL = 1e-11
_STEP_LADDER = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024)
#: The most steps per cycle the automatic choice uses; a gait that needs more runs with a warning.
MAX_STEPS = _STEP_LADDER[-1]


def _tableau() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from trident_cli.core import dop853 as dc

    return (
        np.ascontiguousarray(dc.A, dtype=float),
        np.ascontiguousarray(dc.B, dtype=float),
        np.ascontiguousarray(dc.C, dtype=float),
    )


_TABLEAU: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _kernels():
    global _TABLEAU
    if "trident_cli.dynamics._kernels" not in sys.modules:
        from trident_cli.core import compile_notice

        compile_notice.before_loading("dynamics._kernels")
        tic = time.perf_counter()
        from trident_cli.dynamics import _kernels  # noqa: F401 - numba is imported only when something is simulated

        compile_notice.loaded("dynamics._kernels", time.perf_counter() - tic)
    from trident_cli.dynamics import _kernels as k

    if _TABLEAU is None:
        _TABLEAU = _tableau()
    return k, _TABLEAU


def _schedule_arrays(gaits: Sequence[Gait]) -> tuple[np.ndarray, ...]:
    K1s = np.ascontiguousarray([g.K1 for g in gaits], dtype=float).reshape(-1, 3)
    K2s = np.ascontiguousarray([g.K2 for g in gaits], dtype=float).reshape(-1, 3)
    eps = np.ascontiguousarray([g.epsilon for g in gaits], dtype=float)
    om = np.ascontiguousarray([g.omega for g in gaits], dtype=float)
    return K1s, K2s, eps, om


def kernel_geometry(geom: Geometry) -> tuple:
    """The geometry as the compiled kernels take it: (N, body radius, L, d, vertex angles)."""
    return (
        int(geom.N),
        float(geom.body_radius),
        float(geom.link_length),
        float(geom.wheel_offset),
        np.ascontiguousarray(VERTEX_ANGLES, dtype=float),
    )


def margin(geom: Geometry, xi: np.ndarray) -> float:
    """Singularity margin at ``xi`` (compiled; equals :func:`trident_cli.model.kinematics.singularity_margin`)."""
    k, _ = _kernels()
    return float(k.margin(np.ascontiguousarray(xi, dtype=float), *kernel_geometry(geom)))


def one_cycle(geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, steps: int | None = None) -> np.ndarray:
    """The exact one-cycle map: xi(T) (n,) from xi(0) = ``xi0`` under ``gait`` (eq. (4) or (8)).

    ``steps``: fixed steps per cycle (default: :func:`choose_steps`).  No singularity stop: callers that need
    one check the root loop with :func:`trident_cli.maps.joint_maps.loop_min_margin` (Case 2).
    """
    xi0 = np.ascontiguousarray(xi0, dtype=float)
    if steps is None:
        steps = choose_steps(geom, xi0, gait, case)
    k, tab = _kernels()
    arrs = _schedule_arrays([gait])
    P = np.zeros((2, xi0.size))
    P[0] = xi0
    empty = (np.zeros(0), np.zeros((0, xi0.size)), np.zeros((0, 3)))
    k.integrate_gait(xi0, *arrs, int(case), *kernel_geometry(geom), int(steps), 1, 0.0, *tab, P, *empty, 0.0)
    return P[1]


def flow_derivatives(
    geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, steps: int, V: np.ndarray, W: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """One cycle from ``xi0`` and the derivative of its end state along m directions, exact to rounding
    (complex-step forward differentiation through every Runge-Kutta stage).

    Direction c moves the start by ``V[:, c]`` (n, m) and the gait's [K1; K2] by ``W[:, c]`` (6, m;
    default 0).  Returns (xi(T) (n,), derivatives (n, m)).
    """
    k, tab = _kernels()
    V = np.ascontiguousarray(V, dtype=float)
    W = np.zeros((6, V.shape[1])) if W is None else np.ascontiguousarray(W, dtype=float)
    x = np.empty(geom.n_state)
    J = np.empty((geom.n_state, V.shape[1]))
    k.flow_jvp(
        np.ascontiguousarray(xi0, dtype=float),
        V,
        W,
        gait.K1,
        gait.K2,
        float(gait.epsilon),
        float(gait.omega),
        int(case),
        *kernel_geometry(geom),
        int(steps),
        *tab,
        x,
        J,
    )
    return x, J


@dataclass(frozen=True)
class StepChoice:
    """The step count per cycle chosen by step doubling, and whether it meets the error target."""

    steps: int
    error: float  #: max-norm change of one cycle when the steps are doubled (the error estimate)
    tol: float  #: the target, relative to max(1, |xi(T)|)
    met: bool


def step_choice(geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, tol: float = DEFAULT_CYCLE_TOL) -> StepChoice:
    """Smallest step count per cycle from a ladder whose one-cycle result moves by <= ``tol`` when the
    steps are doubled (an 8th-order method: that change is the error estimate).  When even the cap
    :data:`MAX_STEPS` misses the target, the cap is returned with ``met = False``."""
    xi0 = np.ascontiguousarray(xi0, dtype=float)
    seen: dict[int, np.ndarray] = {}

    def run(m: int) -> np.ndarray:
        if m not in seen:
            seen[m] = one_cycle(geom, xi0, gait, case, m)
        return seen[m]

    err = float("inf")
    for n in _STEP_LADDER:
        x, x2 = run(n), run(2 * n)
        if not np.all(np.isfinite(x2)):
            continue
        err = float(np.max(np.abs(x - x2)))
        scale = max(1.0, float(np.max(np.abs(x2))))
        if err <= tol * scale:
            return StepChoice(steps=n, error=err, tol=tol, met=True)
    return StepChoice(steps=MAX_STEPS, error=err, tol=tol, met=False)


def choose_steps(geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, tol: float = DEFAULT_CYCLE_TOL) -> int:
    """The step count of :func:`step_choice` (the cap when the target cannot be met)."""
    return step_choice(geom, xi0, gait, case, tol).steps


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


class _Schedule:
    """One gait repeated, or one gait per cycle, handed to the kernel chunk by chunk (so that a long run
    of one gait never expands it into per-cycle arrays of the whole run)."""

    def __init__(self, gait: Gait | Sequence[Gait], cycles: int | None) -> None:
        self.single = gait if isinstance(gait, Gait) else None
        self.gaits = [] if self.single is not None else list(gait)
        if cycles is None:
            cycles = 1 if self.single is not None else len(self.gaits)
        if self.single is None and len(self.gaits) < cycles:
            raise ValueError(f"the schedule has {len(self.gaits)} gaits for {cycles} cycles")
        self.cycles = int(cycles)
        self.gaits = self.gaits[: self.cycles]

    def __getitem__(self, c: int) -> Gait:
        return self.single if self.single is not None else self.gaits[c]

    def widest(self) -> Gait:
        if self.single is not None:
            return self.single
        amp = [g.epsilon * (np.linalg.norm(g.K1) + np.linalg.norm(g.K2)) * g.omega for g in self.gaits]
        return self.gaits[int(np.argmax(amp))]

    def arrays(self, sl: slice) -> tuple[np.ndarray, ...]:
        if self.single is None:
            return _schedule_arrays(self.gaits[sl])
        m = len(range(*sl.indices(self.cycles)))
        g = self.single
        return (np.tile(g.K1, (m, 1)), np.tile(g.K2, (m, 1)), np.full(m, g.epsilon), np.full(m, g.omega))

    def start_time(self, t0: float, c: int) -> float:
        if self.single is not None:
            return t0 + c * self.single.period
        return t0 + float(sum(g.period for g in self.gaits[:c]))


@dataclass
class _Run:
    """The arrays a run fills, and how far it got."""

    tt: np.ndarray
    tx: np.ndarray
    tu: np.ndarray
    P: np.ndarray
    done: int = 0
    nt: int = 0
    t: float = 0.0
    status: int = 0
    interrupted: bool = False
    integrate_s: float = 0.0


def simulate_general(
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
    cancel: Callable[[], bool] | None = None,
    on_chunk: Callable[..., None] | None = None,
) -> SimulationResult:
    """Integrate eq. (8) (``case=2``) or eq. (4) (``case=1``) with the compiled fixed-step integrator: any N,
    one gait or a schedule.  The arguments are :func:`trident_cli.dynamics.simulate.simulate`'s (there
    ``cycle_tol`` is also ``accuracy``), and so is the result.
    """
    _check_case(case)
    xi0 = np.ascontiguousarray(np.asarray(xi0, dtype=float).reshape(-1))
    if xi0.size != geom.n_state or not np.all(np.isfinite(xi0)):
        raise ValueError(f"xi0 must be {geom.n_state} finite numbers, got shape {xi0.shape}")
    sched = _Schedule(gait, cycles)
    _check_start(geom, xi0, case, threshold)
    if sched.cycles == 0:
        return _empty_result(geom, xi0, case, t0)
    choice = _steps_for(geom, xi0, sched, case, steps_per_cycle, cycle_tol)
    run = _run_chunks(
        geom,
        xi0,
        sched,
        case,
        choice.steps,
        samples_per_cycle,
        max_samples,
        threshold if case == CASE_ROOT else 0.0,
        chunk_cycles,
        progress,
        t0,
        cancel,
        on_chunk,
    )
    return _result(geom, sched, case, choice, run, threshold, t0)


def _check_start(geom: Geometry, xi0: np.ndarray, case: int, threshold: float) -> None:
    from trident_cli.model.kinematics import SingularPostureError

    if case == CASE_ROOT and threshold > 0 and margin(geom, xi0) <= threshold:
        raise SingularPostureError(explain_singularity(geom, xi0[: geom.n_shape]).message)


def _empty_result(geom: Geometry, xi0: np.ndarray, case: int, t0: float) -> SimulationResult:
    return SimulationResult(
        t=np.array([t0]),
        xi=xi0[None].copy(),
        u=np.zeros((1, 3)),
        poincare=xi0[None].copy(),
        cycles=0,
        status=errors.OK,
        message="no cycles to run",
        xi_end=xi0.copy(),
        t_end=t0,
        case=case,
        steps_per_cycle=0,
        margin_end=margin(geom, xi0),
    )


def _steps_for(geom, xi0, sched: _Schedule, case, steps_per_cycle, cycle_tol) -> StepChoice:
    if steps_per_cycle is None:
        return step_choice(geom, xi0, sched.widest(), case, cycle_tol)
    steps = int(steps_per_cycle)
    if steps < 1:
        raise ValueError(f"steps_per_cycle must be >= 1, got {steps_per_cycle}")
    # the caller's choice: not estimated here
    return StepChoice(steps=steps, error=float("nan"), tol=cycle_tol, met=True)


@dataclass(frozen=True)
class _Plan:
    """What every chunk's kernel call shares: the step and sampling grid, the stop, the geometry, the tableau."""

    case: int
    steps: int
    sample_every: int
    chunk_cycles: int
    threshold: float
    g_args: tuple
    tab: tuple


def _plan_run(
    geom, xi0, sched: _Schedule, case, steps, samples_per_cycle, max_samples, threshold, chunk_cycles, t0
) -> tuple[_Plan, _Run]:
    """The plan of a run, and its arrays sized for every sample it can write (the start in ``P[0]``).

    Chunks are whole multiples of the sampling period in cycles, so that every chunk ends on a sample."""
    _, tab = _kernels()
    cycles, n = sched.cycles, xi0.size
    sample_every, chunk_unit = _sampling(steps, cycles, samples_per_cycle, max_samples)
    plan = _Plan(
        case=int(case),
        steps=int(steps),
        sample_every=int(sample_every),
        chunk_cycles=max(chunk_unit, chunk_cycles - chunk_cycles % chunk_unit),
        threshold=float(threshold),
        g_args=kernel_geometry(geom),
        tab=tab,
    )
    cap = (steps * cycles) // sample_every + 2
    run = _Run(tt=np.empty(cap), tx=np.empty((cap, n)), tu=np.empty((cap, 3)), P=np.empty((cycles + 1, n)), t=t0)
    run.P[0] = xi0
    return plan, run


def _load_compiled(k, plan: _Plan, xi0: np.ndarray, run: _Run, t0: float) -> None:
    """Call the kernel on no cycles: its compiled code loads (from numba's disk cache) outside the timing."""
    e3, e1 = np.empty((0, 3)), np.empty(0)
    k.integrate_gait(
        xi0,
        e3,
        e3,
        e1,
        e1,
        plan.case,
        *plan.g_args,
        plan.steps,
        plan.sample_every,
        0.0,
        *plan.tab,
        np.empty((1, xi0.size)),
        run.tt[:0],
        run.tx[:0],
        run.tu[:0],
        float(t0),
    )


def _integrate_chunk(k, plan: _Plan, sched: _Schedule, run: _Run, xi: np.ndarray, m: int) -> tuple[int, int]:
    """The next ``m`` cycles from ``xi`` into ``run``; returns (first row written, first Poincare sample new
    to the caller) for ``on_chunk``.

    Every chunk after the first starts on the previous one's last sample (its end), which it overwrites."""
    Pc = np.empty((m + 1, xi.size))
    Pc[0] = xi
    first = run.nt if run.done == 0 else run.nt - 1
    tic = time.perf_counter()
    run.status, c_done, w, run.t = k.integrate_gait(
        xi,
        *sched.arrays(slice(run.done, run.done + m)),
        plan.case,
        *plan.g_args,
        plan.steps,
        plan.sample_every,
        plan.threshold,
        *plan.tab,
        Pc,
        run.tt[first:],
        run.tx[first:],
        run.tu[first:],
        float(run.t),
    )
    run.integrate_s += time.perf_counter() - tic
    run.nt = first + w
    run.P[run.done + 1 : run.done + 1 + c_done] = Pc[1 : c_done + 1]
    k0 = 0 if run.done == 0 else run.done + 1
    run.done += c_done
    return first, k0


def _run_chunks(
    geom,
    xi0,
    sched: _Schedule,
    case,
    steps,
    samples_per_cycle,
    max_samples,
    threshold,
    chunk_cycles,
    progress,
    t0,
    cancel,
    on_chunk=None,
) -> _Run:
    """The kernel over the cycles, chunk by chunk (progress, cancel and ``on_chunk`` between chunks)."""
    k, _ = _kernels()
    plan, run = _plan_run(geom, xi0, sched, case, steps, samples_per_cycle, max_samples, threshold, chunk_cycles, t0)
    _load_compiled(k, plan, xi0, run, t0)
    xi = xi0.copy()
    while run.done < sched.cycles:
        if cancel is not None and cancel():
            run.interrupted = True
            break
        first, k0 = _integrate_chunk(k, plan, sched, run, xi, min(plan.chunk_cycles, sched.cycles - run.done))
        if on_chunk is not None:
            rows = slice(first, run.nt)
            on_chunk(
                first,
                run.tt[rows].copy(),
                run.tx[rows].copy(),
                run.tu[rows].copy(),
                k0,
                run.P[k0 : run.done + 1].copy(),
            )
        # the next chunk starts at the end of this one: the last Poincare sample, or the state before a stop
        xi = run.P[run.done].copy() if run.status == k.STATUS_OK else run.tx[run.nt - 1].copy()
        if progress is not None:
            progress(run.done, sched.cycles)
        if run.status != k.STATUS_OK:
            break
    return run


def _result(geom, sched: _Schedule, case, choice: StepChoice, run: _Run, threshold, t0) -> SimulationResult:
    k, _ = _kernels()
    cycles, done, nt = sched.cycles, run.done, run.nt
    tt, tx, tu = run.tt, run.tx, run.tu
    if run.status == k.STATUS_OK and tt[nt - 1] != run.t:
        # a thinned trajectory need not end on a sample: the end state is the last Poincare sample
        g_last = sched[max(done - 1, 0)]
        tt[nt], tx[nt], tu[nt] = run.t, run.P[done], g_last.input(g_last.period)
        nt += 1
    warns = [] if choice.met else [accuracy_warning(choice)]
    if run.status == k.STATUS_SINGULAR:
        if not choice.met:  # the whole-cycle estimate passed through the singular posture: it says nothing
            warns = [
                f"the step count ({choice.steps} per cycle) could not be checked against the accuracy target: "
                "the cycle's root loop reaches a singular posture, where the rates grow without bound, so "
                "the states just before the stop are less accurate than the target"
            ]
        return _singular_result(geom, sched, case, choice, run, nt, threshold, t0, warns)
    xi_end = run.P[done].copy()
    if run.interrupted:
        st, msg = errors.INTERRUPTED, f"interrupted after {done} of {cycles} cycles"
    else:
        st, msg = errors.OK, f"completed {cycles} cycles"
    if warns:
        msg += "; " + warns[0]
    return SimulationResult(
        t=tt[:nt].copy(),
        xi=tx[:nt].copy(),
        u=tu[:nt].copy(),
        poincare=run.P[: done + 1].copy(),
        cycles=done,
        status=st,
        message=msg,
        xi_end=xi_end,
        t_end=float(run.t),
        case=case,
        steps_per_cycle=choice.steps,
        margin_end=margin(geom, xi_end),
        integrate_s=run.integrate_s,
        warnings=warns,
        cycle_error=choice.error,
    )


def accuracy_warning(choice: StepChoice) -> str:
    return (
        f"accuracy target not met: even {choice.steps} steps per cycle (the cap) leave an estimated error of "
        f"{choice.error:.1e} per cycle (target {choice.tol:.0e}), so the numbers are not to be trusted; the gait's "
        "loop is too large or too fast for this robot (reduce epsilon, |K1|, |K2| or omega)"
    )


def _singular_result(geom, sched, case, choice, run: _Run, nt, threshold, t0, warns) -> SimulationResult:
    """Finish a run that reached the threshold: at the first instant in the step where the margin falls to it."""
    done, cycles = run.done, sched.cycles
    tt, tx, tu = run.tt, run.tx, run.tu
    xi_end, t = tx[nt - 1].copy(), run.t
    g_c = sched[done]
    tc = sched.start_time(t0, done)
    hit = _first_hit(geom, run.P[done], g_c, t - tc, g_c.period / choice.steps, threshold)
    if hit is not None:
        x_star = _partial_step(geom, xi_end, g_c, t - tc, hit - (t - tc), case)
        tt_, tx_, tu_ = np.append(tt[:nt], tc + hit), np.vstack([tx[:nt], x_star]), np.vstack([tu[:nt], g_c.input(hit)])
        xi_end, t = x_star, tc + hit
    else:
        tt_, tx_, tu_ = tt[:nt], tx[:nt], tu[:nt]
    m_end = margin(geom, xi_end)
    msg = (
        f"stopped at t = {t:.6g} during cycle {done + 1} of {cycles}: singularity margin {m_end:.3e} "
        f"(threshold {threshold:.1e}). " + explain_singularity(geom, xi_end[: geom.n_shape]).message
    )
    return SimulationResult(
        t=tt_.copy(),
        xi=tx_.copy(),
        u=tu_.copy(),
        poincare=run.P[: done + 1].copy(),
        cycles=done,
        status=errors.SINGULAR,
        message=msg,
        xi_end=xi_end.copy(),
        t_end=float(t),
        case=case,
        steps_per_cycle=choice.steps,
        margin_end=m_end,
        integrate_s=run.integrate_s,
        warnings=warns,
        cycle_error=choice.error,
    )


def _first_hit(
    geom: Geometry, xi_cycle: np.ndarray, gait: Gait, tau: float, h: float, threshold: float
) -> float | None:
    """First cycle-local time in [tau, tau + h] where the Case-2 margin falls to ``threshold`` or the
    proximal determinant changes sign, on the roots' closed-form path phi_.1(cycle start) + int_0^t u
    (the margin depends on the roots alone).  None if there is none."""
    k, _ = _kernels()
    g_args = kernel_geometry(geom)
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
    k.rk_step(
        x,
        float(tau),
        float(h),
        gait.K1,
        gait.K2,
        gait.epsilon,
        gait.omega,
        int(case),
        *kernel_geometry(geom),
        *tab,
        np.empty(n),
        np.empty((tab[1].size, n)),
        np.empty(3),
        np.empty(n),
        np.empty((4, 3, geom.N)),
    )
    return x


def rhs_function(geom: Geometry, case: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The compiled state equation as a Python function ``(xi (n,), u (3,)) -> xi_dot (n,)``."""
    k, _ = _kernels()
    g_args = kernel_geometry(geom)
    work = np.empty((4, 3, geom.N))
    _check_case(case)

    def f(xi: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.empty(geom.n_state)
        k.rhs(
            np.ascontiguousarray(xi, dtype=float), np.ascontiguousarray(u, dtype=float), int(case), *g_args, out, work
        )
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

    xi0 = np.asarray(xi0, dtype=float).reshape(-1)
    f = rhs_function(geom, case)
    t0, t1 = map(float, t_span)
    _check_start(geom, xi0, case, threshold)
    events = _singular_events(geom, case, threshold)
    if t_eval is None and period is not None:
        t_eval = t0 + period * np.arange(0, int(np.floor((t1 - t0) / period + 1e-9)) + 1)
    f(xi0, np.asarray(u(t0), dtype=float))  # load the compiled right-hand side outside the timed integration
    tic = time.perf_counter()
    sol = solve_ivp(
        lambda t, y: f(y, u(t)),
        (t0, t1),
        xi0,
        method="DOP853",
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        events=events or None,
        t_eval=t_eval,
        dense_output=period is not None,
    )
    return _input_result(geom, xi0, u, case, period, t0, sol, time.perf_counter() - tic)


def _singular_events(geom: Geometry, case: int, threshold: float) -> list:
    """solve_ivp's terminal events of a Case-2 run: the margin falling to ``threshold``, the proximal
    determinant changing sign (a crossing cannot hide between two steps).  None in Case 1 (an empty list)."""
    if not (case == CASE_ROOT and threshold > 0):
        return []
    k, _ = _kernels()
    g_args = kernel_geometry(geom)

    def singular(t, y):
        return margin(geom, y) - threshold

    def crossing(t, y):
        return k.prox_det_bound(np.ascontiguousarray(y, dtype=float), *g_args)[0]

    singular.terminal = crossing.terminal = True
    singular.direction = -1
    return [singular, crossing]


def _input_result(geom, xi0, u, case, period, t0, sol, t_int) -> SimulationResult:
    """The result of :func:`simulate_input` from solve_ivp's solution: stopped at the first event, if any."""
    ts, ys = sol.t, sol.y.T
    hits = [(float(te[0]), ye[0]) for te, ye in zip(sol.t_events or [], sol.y_events or []) if len(te)]
    t_end = min(hits, key=lambda h: h[0])[0] if hits else float(ts[-1] if ts.size else t0)
    xi_end = sol.sol(t_end) if sol.sol is not None else (ys[-1] if ys.size else xi0)
    if hits:
        xi_end = min(hits, key=lambda h: h[0])[1]
        status = errors.SINGULAR
        msg = f"stopped at t = {t_end:.6g}: " + explain_singularity(geom, xi_end[: geom.n_shape]).message
    elif sol.status != 0:
        status, msg = errors.FAILED, f"the adaptive integrator could not continue: {sol.message}"
    else:
        status, msg = errors.OK, "completed"
    if period is not None:
        kmax = int(np.floor((t_end - t0) / period + 1e-9))
        P = np.array([sol.sol(t0 + k * period) for k in range(kmax + 1)])
    else:
        P, kmax = xi0[None].copy(), 0
    us = np.array([u(t) for t in ts]).reshape(-1, 3)
    return SimulationResult(
        t=ts,
        xi=ys,
        u=us,
        poincare=P,
        cycles=kmax,
        status=status,
        message=msg,
        xi_end=np.asarray(xi_end),
        t_end=t_end,
        case=case,
        steps_per_cycle=0,
        margin_end=margin(geom, xi_end),
        integrate_s=t_int,
    )
