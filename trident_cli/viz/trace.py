"""The trace of a run that every view shares (the Rerun recordings and the figures): pure data, no Rerun.

:class:`RecordingData` is what a view shows; :func:`robot_frames` places the robot's parts in the world
for every state row and :func:`cycle_start_times` recovers the times of the Poincare samples xi(kT);
:func:`check_data` says whether a :class:`RecordingData` is well formed before anything is drawn.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trident_cli.model.geometry import VERTEX_ANGLES, Geometry, link_headings

__all__ = ["RecordingData", "check_data", "cycle_start_times", "robot_frames"]


@dataclass
class RecordingData:
    """Everything a recording shows (pure data; arrays are not modified).

    ``states`` rows are xi = [phi (3N, joint by joint: phi_11 phi_21 phi_31 phi_12 ...), x, y, theta0];
    ``poincare`` rows are xi(kT), k = 0..K.  ``hinge_fixed_point`` is the exact hinge fixed point
    (3(N-1),) = [phi_12, phi_22, phi_32, ...]; with ``contraction_rate`` rho the distance plot shows the
    predicted ``log10(d0) + k log10(rho)``.  ``predicted_displacement`` is (K, 3) or (3,) per cycle,
    [dx, dy, dtheta] in the world frame (rows beyond the K cycles run, e.g. of a run that stopped early,
    are left out; so are values of ``cycle_series`` beyond k = K).  ``phases`` are (cycle at which a phase
    begins, name).
    ``cycle_series`` are extra per-cycle plots, entity name -> (K+1,) values (non-finite values are
    left out).  ``cycle_times`` (K+1,) are the times of the Poincare samples; if ``None`` they are
    recovered from ``times``/``states`` when the samples are rows of ``states`` (as with
    :func:`trident_cli.dynamics.simulate.simulate`), otherwise the per-cycle data are on the ``cycle``
    timeline only.
    """

    name: str
    geometry: Geometry
    case: int
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    poincare: np.ndarray
    hinge_fixed_point: np.ndarray | None = None
    contraction_rate: float | None = None
    predicted_displacement: np.ndarray | None = None
    requested_displacement: np.ndarray | None = None
    goal: np.ndarray | None = None
    design_log: str = ""
    phases: list[tuple[int, str]] = field(default_factory=list)
    cycle_series: dict[str, np.ndarray] = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    cycle_times: np.ndarray | None = None


def robot_frames(geom: Geometry, states: np.ndarray) -> dict[str, np.ndarray]:
    """World positions of the robot's parts for every state row, vectorised over time.

    Equal to :func:`trident_cli.model.geometry.world_points` row by row: ``states`` (M, 3N+3) ->
    ``centre`` (M, 2), ``vertices`` (M, 3, 2), ``joints`` (M, 3, N+1, 2), ``wheels`` (M, 3, N, 2),
    ``headings`` (M, 3, N) (world headings of the links).
    """
    states = np.asarray(states, dtype=float)
    n = geom.n_shape
    theta = states[:, n + 2]
    centre = states[:, n : n + 2]
    headings = link_headings(geom, states[:, :n]) + theta[:, None, None]  # (M, 3, N)
    e = np.stack([np.cos(headings), np.sin(headings)], axis=-1)  # (M, 3, N, 2)
    va = VERTEX_ANGLES[None, :] + theta[:, None]  # (M, 3)
    vertices = centre[:, None, :] + geom.body_radius * np.stack([np.cos(va), np.sin(va)], axis=-1)
    joints = np.concatenate(
        [vertices[:, :, None, :], vertices[:, :, None, :] + geom.link_length * np.cumsum(e, axis=2)], axis=2
    )
    wheels = joints[:, :, :-1, :] + geom.wheel_offset * e
    return {"centre": centre, "vertices": vertices, "joints": joints, "wheels": wheels, "headings": headings}


def cycle_start_times(times: np.ndarray, states: np.ndarray, poincare: np.ndarray) -> np.ndarray | None:
    """Times of the Poincare samples when they are rows of ``states`` at a fixed stride, else ``None``.

    The samples may start anywhere in ``states`` (e.g. after a lead-in phase), but must then be every
    s-th row, as :func:`trident_cli.dynamics.simulate.simulate` produces them.
    """
    times = np.asarray(times, dtype=float)
    states = np.asarray(states, dtype=float)
    poincare = np.asarray(poincare, dtype=float)
    K = len(poincare) - 1
    if len(times) == 0 or K < 0:
        return None
    starts = np.flatnonzero(np.all(states == poincare[0], axis=1))
    if starts.size == 0:
        return None
    first = int(starts[0])
    if K == 0:
        return times[[first]].copy()
    hits = first + np.flatnonzero(np.all(states[first:] == poincare[1], axis=1))
    for h in hits:
        s = int(h) - first
        if s <= 0 or first + s * K >= len(states):
            continue
        idx = first + np.arange(K + 1) * s
        if np.array_equal(states[idx], poincare):
            return times[idx].copy()
    return None


def check_data(data: RecordingData) -> None:
    """Raise ``ValueError`` unless ``data`` is well formed: shapes, the case, finite non-decreasing times."""
    geom = data.geometry
    n = geom.n_state
    if not isinstance(data.name, str) or not data.name.strip():
        raise ValueError("RecordingData.name must be a non-empty string")
    if data.case not in (1, 2):
        raise ValueError(f"RecordingData.case must be 1 or 2, got {data.case!r}")
    t = np.asarray(data.times)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times must be a non-empty 1-D array, got shape {t.shape}")
    M = t.size
    if np.asarray(data.states).shape != (M, n):
        raise ValueError(f"states must have shape ({M}, {n}), got {np.asarray(data.states).shape}")
    if np.asarray(data.inputs).shape != (M, 3):
        raise ValueError(f"inputs must have shape ({M}, 3), got {np.asarray(data.inputs).shape}")
    P = np.asarray(data.poincare)
    if P.ndim != 2 or P.shape[1] != n or P.shape[0] < 1:
        raise ValueError(f"poincare must have shape (K+1, {n}), got {P.shape}")
    K = P.shape[0] - 1
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("times must be finite and non-decreasing")
    if data.hinge_fixed_point is not None and np.asarray(data.hinge_fixed_point).shape != (3 * (geom.N - 1),):
        raise ValueError(
            f"hinge_fixed_point must have shape ({3 * (geom.N - 1)},), got {np.asarray(data.hinge_fixed_point).shape}"
        )
    if data.predicted_displacement is not None:
        s = np.asarray(data.predicted_displacement).shape
        if not (s == (3,) or (len(s) == 2 and s[1] == 3)):
            raise ValueError(f"predicted_displacement must have shape (3,) or (K, 3), got {s}")
    if data.requested_displacement is not None and np.asarray(data.requested_displacement).shape != (3,):
        raise ValueError("requested_displacement must have shape (3,)")
    if data.goal is not None and np.asarray(data.goal).shape not in ((2,), (3,)):
        raise ValueError("goal must have shape (2,) or (3,)")
    for name, v in data.cycle_series.items():
        if not isinstance(name, str) or not name.strip("/"):
            raise ValueError(f"cycle_series names must be non-empty strings, got {name!r}")
        if np.asarray(v).ndim != 1:
            raise ValueError(f"cycle_series[{name!r}] must be 1-D (one value per cycle), got {np.asarray(v).shape}")
    if data.cycle_times is not None and np.asarray(data.cycle_times).shape != (K + 1,):
        raise ValueError(f"cycle_times must have shape ({K + 1},)")
    for item in data.phases:
        if len(item) != 2 or int(item[0]) != item[0]:
            raise ValueError(f"phases must be (cycle, name) pairs, got {item!r}")
