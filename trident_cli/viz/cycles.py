"""The per-cycle data of a run's recording, on the timeline ``cycle`` (sequence k = 0..K).

Also placed on ``sim_time`` at the cycle's start time when that is known.  Entities: ``cycles/hinge/...``
(the Poincare samples of the hinges phi_ij(kT), j >= 2, and the fixed point phi.2*), ``cycles/distance/...``
(log10 |phi.2(kT) - phi.2*| beside the predicted ``log10(d0) + k log10(rho)``, rho the contraction rate),
``cycles/displacement/{dx,dy,dtheta}/{measured,predicted,requested}`` (the displacement of cycle k, from
xi(kT) to xi((k+1)T), logged at k), ``cycles/phase`` and ``log/phases``, and ``cycles/<name>`` for every
extra ``cycle_series``.
"""

from __future__ import annotations

import math

import numpy as np

from trident_cli.model.geometry import wrap
from trident_cli.viz.scene import BRANCH_COLORS, XYZ_COLORS, Scene, series, shade

__all__ = ["log_cycles"]


def log_cycles(scene: Scene, k_start: int = 0, final: bool = True) -> None:
    """The per-cycle data: the Poincare samples ``k_start ..`` (and the displacements they complete) and,
    when ``final``, what needs the whole run (fixed point, distances, predictions, phases, extra series)."""
    data = scene.data
    if scene.K >= 1 and scene.N > 1:
        fixed = None if data.hinge_fixed_point is None or not final else np.asarray(data.hinge_fixed_point, dtype=float)
        _log_hinges(scene, k_start, fixed)
        if fixed is not None:
            _log_distance(scene, fixed)
    if scene.K >= 1:
        _log_displacements(scene, k_start, final)
    if not final:
        return
    if data.phases:
        _log_phases(scene)
    _log_extra_series(scene)


def _log_hinges(scene: Scene, k_start: int, fixed: np.ndarray | None) -> None:
    """The hinges phi_ij(kT) of the samples ``k_start ..`` and, with ``fixed``, the fixed point phi.2* as a line."""
    K, P = scene.K, scene.poincare
    ks = np.arange(K + 1)
    ends = scene.cycle_index(np.array([0, K]))
    new = scene.cycle_index(ks[k_start:])
    for h, label in enumerate(scene.hinge_names):
        i = h % 3
        level = h // 3  # 0 for phi_i2, 1 for phi_i3, ...
        if k_start <= K:
            series(
                scene,
                f"cycles/hinge/{label}",
                f"{label}(kT) [rad]",
                shade(BRANCH_COLORS[i], level),
                new,
                P[k_start:, 3 + h],
                points=True,
            )
        if fixed is not None:
            series(
                scene,
                f"cycles/hinge/{label}_fixed",
                f"{label}* [rad]",
                shade(BRANCH_COLORS[i], level + 2),
                ends,
                [fixed[h], fixed[h]],
                width=1.0,
            )


def _log_distance(scene: Scene, fixed: np.ndarray) -> None:
    """log10 d_k, d_k = |phi.2(kT) - phi.2*| (angles wrapped), beside log10 d0 + k log10 rho when rho is known."""
    K, P = scene.K, scene.poincare
    ks = np.arange(K + 1)
    d = np.linalg.norm(wrap(P[:, 3 : 3 * scene.N] - fixed[None, :]), axis=1)
    with np.errstate(divide="ignore"):
        ld = np.log10(d)
    ok = np.isfinite(ld)
    if ok.any():
        series(
            scene,
            "cycles/distance/log10_measured",
            "measured",
            (240, 240, 240),
            scene.cycle_index(ks[ok]),
            ld[ok],
            width=2.0,
        )
    rho = scene.data.contraction_rate
    if rho is not None and np.isfinite(rho) and rho > 0 and d[0] > 0:
        pred = math.log10(d[0]) + ks * math.log10(rho)
        series(
            scene,
            "cycles/distance/log10_predicted",
            f"predicted: log10 d0 + k log10 rho, rho={rho:.4g}",
            (250, 160, 60),
            scene.cycle_index(ks),
            pred,
            width=1.5,
        )


def _log_displacements(scene: Scene, k_start: int, final: bool) -> None:
    """The displacement [dx, dy, dtheta] of every cycle k (xi((k+1)T) - xi(kT)) the samples ``k_start ..``
    complete and, when ``final``, the predicted and the requested ones."""
    data, K, P = scene.data, scene.K, scene.poincare
    ix = scene.geom.ix
    meas = P[1:, ix : ix + 3] - P[:-1, ix : ix + 3]
    kc = np.arange(K + 1)[:-1]
    d0 = max(k_start - 1, 0)  # displacement k needs sample k + 1: the ones the new samples complete
    idx = scene.cycle_index(kc[d0:])
    pred = None
    if data.predicted_displacement is not None and final:
        pd = np.asarray(data.predicted_displacement, dtype=float)
        # a run that stopped early has fewer cycles than were planned: show the ones it made
        pred = np.broadcast_to(pd, (K, 3)) if pd.ndim == 1 else pd[:K]
    req = (
        None
        if data.requested_displacement is None or not final
        else np.asarray(data.requested_displacement, dtype=float)
    )
    ends = scene.cycle_index(np.array([0, K - 1])) if K > 1 else scene.cycle_index(kc)
    for c, (key, unit) in enumerate([("dx", ""), ("dy", ""), ("dtheta", " [rad]")]):
        color = XYZ_COLORS[c]
        if d0 < K:
            series(
                scene,
                f"cycles/displacement/{key}/measured",
                f"{key} measured{unit}",
                color,
                idx,
                meas[d0:, c],
                width=2.0,
            )
        if pred is not None and len(pred):
            series(
                scene,
                f"cycles/displacement/{key}/predicted",
                f"{key} predicted{unit}",
                shade(color, 2),
                scene.cycle_index(kc[: len(pred)]),
                pred[:, c],
                width=1.2,
            )
        if req is not None:
            vals = [req[c]] * (2 if K > 1 else 1)
            series(
                scene,
                f"cycles/displacement/{key}/requested",
                f"{key} requested{unit}",
                (200, 200, 200),
                ends,
                vals,
                width=1.0,
            )


def _log_phases(scene: Scene) -> None:
    """The phase of every cycle (a step plot: 0, 1, ... in the order the phases begin) and a log line at each start."""
    K = scene.K
    ks = np.arange(K + 1)
    starts = sorted((int(k), str(name)) for k, name in scene.data.phases)
    phase_of = np.full(K + 1, np.nan)
    for p, (k0, _) in enumerate(starts):
        phase_of[ks >= k0] = p
    ok = np.isfinite(phase_of)
    legend = ", ".join(f"{p}={name}" for p, (_, name) in enumerate(starts))
    if ok.any():
        series(
            scene,
            "cycles/phase",
            f"phase ({legend})",
            (220, 220, 120),
            scene.cycle_index(ks[ok]),
            phase_of[ok],
            step=True,
        )
    rr = scene.rr
    pk = np.array([k for k, _ in starts], dtype=np.int64)
    inside = (pk >= 0) & (pk <= max(K, 0))
    if inside.any():
        texts = [f"cycle {k}: phase '{name}' begins" for (k, name), keep in zip(starts, inside) if keep]
        scene.rec.send_columns(
            "log/phases",
            indexes=scene.cycle_index(pk[inside]),
            columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)),
        )


def _log_extra_series(scene: Scene) -> None:
    """Every extra ``cycle_series``: value k at cycle k; values beyond the run's K and non-finite ones left out."""
    ks = np.arange(scene.K + 1)
    for name, values in scene.data.cycle_series.items():
        v = np.asarray(values, dtype=float)[: scene.K + 1]
        ok = np.isfinite(v)
        if ok.any():
            ent = "cycles/" + name.strip("/")
            series(
                scene, ent, name.strip("/").split("/")[-1], (180, 220, 255), scene.cycle_index(ks[: len(v)][ok]), v[ok]
            )
