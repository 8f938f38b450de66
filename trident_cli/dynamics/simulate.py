"""The simulator of eq. (4) and (8) under gaits: one entry, :func:`simulate`, over two routes.

Contract (kept small, in the spirit of scipy's ``solve_ivp``): :func:`simulate` integrates a gait (or one gait
per cycle, a *schedule*) over whole cycles and returns a :class:`~trident_cli.dynamics.result.SimulationResult`:
sample times, states and inputs, the Poincare samples xi(kT) (one per completed cycle from k = 0), ``status``
and ``message`` (statuses from :mod:`trident_cli.core.errors`), and ``warnings`` (e.g. an accuracy target the
step cap could not meet).  It takes one of two routes:

* the closed form (:mod:`trident_cli.dynamics.closed_form`): Case 2, two links per branch, one gait; exact to
  ~1e-13 per cycle at a cost independent of the number of cycles;
* the general integrator (:mod:`trident_cli.dynamics.general`): any robot, any schedule, a compiled fixed-step
  8th-order Runge-Kutta method with a whole number of steps per cycle.

Any other input u(t): :func:`trident_cli.dynamics.general.simulate_input` (adaptive DOP853).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from trident_cli.dynamics.general import DEFAULT_CYCLE_TOL, simulate_general
from trident_cli.dynamics.result import DEFAULT_THRESHOLD, SimulationResult
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry
from trident_cli.model.kinematics import CASE_ROOT, _check_case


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
    cancel: Callable[[], bool] | None = None,
    on_chunk: Callable[..., None] | None = None,
    route: str = "auto",
    accuracy: float | None = None,
) -> SimulationResult:
    """Integrate eq. (8) (``case=2``, u = root rates) or eq. (4) (``case=1``, u = base velocity).

    ``route``: "general" (the compiled fixed-step integrator, any N, any schedule), "closed" (the
    closed-form maps of :mod:`trident_cli.dynamics.closed_form`: Case 2, two links per branch, one gait), or
    "auto" (the default: the closed form where it applies and the samples fit ``max_samples``, else the
    general integrator).  ``accuracy``: the general integrator's error target per cycle (max-norm change
    under step doubling, relative to max(1, |xi|)); default :data:`DEFAULT_CYCLE_TOL` = 1e-11, which the
    reports' exact numbers need (pass e.g. 1e-8 for speed).  The closed form is exact to ~1e-13 per cycle.

    ``gait``: one :class:`~trident_cli.model.gait.Gait` repeated for ``cycles`` cycles, or a schedule
    (one gait per cycle; ``cycles`` then defaults to its length).  ``xi0`` (n,) with n = 3N+3.
    ``progress(done, total)`` is called after every chunk of ``chunk_cycles`` cycles, ``cancel()``
    before every chunk (True ends the run there, status "interrupted").
    ``on_chunk(first, t, xi, u, k0, poincare)`` is called after every integrated chunk with copies of the
    trajectory rows it wrote, rows ``first ..`` of this run's samples (for every chunk after the first,
    row ``first`` is the previous chunk's last row written again: the same time and state, the input
    of the gait that follows), and the Poincare samples ``k0 ..`` it completed (the first chunk's start
    with them, k0 = 0).  Rows before ``first`` are final; the result may add one last row (the end
    state of a thinned trajectory, or the singular stop).
    A Case-2 start at or below ``threshold`` raises :class:`~trident_cli.model.kinematics.SingularPostureError`.
    """
    _check_case(case)
    xi0 = np.ascontiguousarray(np.asarray(xi0, dtype=float).reshape(-1))
    if xi0.size != geom.n_state or not np.all(np.isfinite(xi0)):
        raise ValueError(f"xi0 must be {geom.n_state} finite numbers, got shape {xi0.shape}")
    if accuracy is not None:
        cycle_tol = float(accuracy)
    if route not in ("auto", "closed", "general"):
        raise ValueError(f"route must be 'auto', 'closed' or 'general', got {route!r}")
    closed = _closed_route(
        geom, xi0, gait, cycles, case, route, steps_per_cycle, samples_per_cycle, max_samples, threshold, t0
    )
    if closed is not None:
        if on_chunk is not None:  # the whole run is one chunk
            on_chunk(0, closed.t.copy(), closed.xi.copy(), closed.u.copy(), 0, closed.poincare.copy())
        if progress is not None:
            progress(closed.cycles, closed.cycles)
        return closed
    return simulate_general(
        geom,
        xi0,
        gait,
        cycles,
        case,
        steps_per_cycle=steps_per_cycle,
        samples_per_cycle=samples_per_cycle,
        max_samples=max_samples,
        threshold=threshold,
        cycle_tol=cycle_tol,
        chunk_cycles=chunk_cycles,
        progress=progress,
        t0=t0,
        cancel=cancel,
        on_chunk=on_chunk,
    )


def _closed_route(
    geom, xi0, gait, cycles, case, route, steps_per_cycle, samples_per_cycle, max_samples, threshold, t0
) -> SimulationResult | None:
    """The closed-form run, when the route asks for it or "auto" finds it applies; else None."""
    if route == "general":
        return None
    fits = case == CASE_ROOT and isinstance(gait, Gait) and geom.N == 2 and steps_per_cycle is None
    n_cyc = 1 if cycles is None else int(cycles)
    per = max(1, min(int(samples_per_cycle), (max_samples - 1) // max(n_cyc, 1)))
    if route == "auto" and not (fits and n_cyc >= 1 and (max_samples - 1) >= n_cyc):
        return None
    if route == "closed" and not (case == CASE_ROOT and isinstance(gait, Gait)):
        raise ValueError("route='closed' needs Case 2 (case=2) and one gait")
    from trident_cli.dynamics import closed_form
    from trident_cli.maps import joint_maps as maps

    try:
        return closed_form.simulate_closed(geom, xi0, gait, n_cyc, samples_per_cycle=per, threshold=threshold, t0=t0)
    except maps.MapsUnavailable:
        if route == "closed":
            raise
        return None  # N != 2, or a loop so near a singular posture that the maps are not resolved
