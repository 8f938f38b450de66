"""The analysis behind ``trident analyze``: controllability, singularity margin, gait design, area-rule
prediction, first-order equilibria, the exact periodic orbit (for two links per branch the closed-form maps'
attracting orbit, beside every orbit and map they give) and the roots' loop margin, gathered into one named report.

Pure numerics: a geometry, a state and a gait in (:func:`analyze_gait`), an :class:`AnalysisReport` out;
:func:`trident_cli.app.analyze_run.run_analyze` feeds it a scenario, the command line only formats it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trident_cli.analysis.stability import (
    MAX_N_EQUILIBRIA,
    Equilibrium,
    PeriodicOrbit,
    exact_orbit,
    exact_unavailable_reason,
    first_order_equilibria,
    hinge_warnings,
    nearest_stable,
)
from trident_cli.maps.joint_maps import loop_min_margin
from trident_cli.model import lie
from trident_cli.model.gait import Gait, area_rule
from trident_cli.model.geometry import Geometry
from trident_cli.model.kinematics import (
    CASE_BASE,
    CASE_ROOT,
    SINGULAR_EPS,
    SingularPostureError,
    explain_singularity,
    singularity_margin,
)


@dataclass
class AnalysisReport:
    """Everything ``trident analyze`` reports about a scenario's initial state and first gait."""

    name: str
    case: int
    xi0: np.ndarray
    larc: lie.LarcResult  #: Case-1 fields g of eq. (10)
    larc_case2: lie.LarcResult | None  #: Case-2 fields h (None at a singular posture)
    singularity_margin: float
    singularity_note: str
    gait: Gait
    gait_source: str  #: "explicit", "kappa", "procedure 1", ...
    cycle_start: np.ndarray  #: the state at which the analysed cycles start (after a lead-in, if any)
    predicted_displacement: np.ndarray  #: (3,) first-order world [dx, dy, dtheta0] per cycle
    exact_displacement: np.ndarray | None  #: (3,) exact first cycle (Case 2 on the exact orbit; Case 1: 0)
    equilibria: list[Equilibrium]
    exact_cycle: PeriodicOrbit | None
    exact_reason: str | None
    warnings: list[str] = field(default_factory=list)
    loop_min_margin: float | None = None  #: Case 2: the smallest margin on the roots' loop
    exact_maps: Any = None  #: the closed-form one-cycle maps (:class:`trident_cli.maps.joint_maps.GaitMaps`), N = 2
    exact_maps_reason: str | None = None  #: why there are none (N != 2), or what their status means

    def maps_json(self) -> dict:
        """The closed-form maps' part of the JSON: every exact orbit and every branch's map (Case 2), the roots'
        and hinges' maps (Case 1: no orbit, the roots drift)."""
        m = self.exact_maps
        if m is None:
            return {
                "exact_cycles": [],
                "branch_maps": [],
                "root_maps": [],
                "exact_maps": None,
                "exact_maps_reason": self.exact_maps_reason,
            }
        fd, fdm, fo = m.fold_distance, m.fold_distance_min, m.folded

        def num(v):
            return float(v) if np.isfinite(v) else None

        return {
            "exact_cycles": [c.as_dict() for c in m.exact_cycles],
            # per branch, the fold of its map's attractor: pi - |phi_i2*| at t = kT, the least along the cycle
            "branch_maps": [
                {**b.as_dict(), "fold_distance": num(fd[i]), "fold_distance_min": num(fdm[i]), "folded": bool(fo[i])}
                for i, b in enumerate(m.branch_maps)
            ],
            "root_maps": [b.as_dict() for b in m.root_maps],
            "exact_maps": {
                "status": m.status,
                "message": m.message,
                "converge_cycles": m.converge_cycles,
                "basins": [b.basin() for b in m.branch_maps],
                "displacement_per_cycle": m.displacement_per_cycle.tolist(),
                "margin_min": m.margin_min,
                "fold_margin": m.fold_margin,
                "fold_distance": [num(v) for v in fd],
                "fold_distance_min": [num(v) for v in fdm],
                "folded": fo.tolist(),
                "unfolded_stable": m.unfolded_stable,
                "shape_change_per_cycle": None
                if m.shape_change_per_cycle is None
                else m.shape_change_per_cycle.tolist(),
            },
            "exact_maps_reason": self.exact_maps_reason,
        }

    def as_json(self) -> dict:
        def sv(r: lie.LarcResult | None):
            return None if r is None else r.singular_values.tolist()

        near = nearest_stable(self.equilibria, self.cycle_start[3 : self.xi0.size - 3])
        return {
            "name": self.name,
            "case": self.case,
            "initial_state": self.xi0.tolist(),
            "larc_rank": self.larc.rank,
            "larc_singular_values": sv(self.larc),
            "larc_rank_case2": None if self.larc_case2 is None else self.larc_case2.rank,
            "larc_singular_values_case2": sv(self.larc_case2),
            "larc_fields": list(self.larc.words),
            "singularity_margin": self.singularity_margin,
            "singularity_note": self.singularity_note,
            "loop_min_margin": self.loop_min_margin,
            "kappa": self.gait.kappa.as_dict(),
            "K1": self.gait.K1.tolist(),
            "K2": self.gait.K2.tolist(),
            "epsilon": self.gait.epsilon,
            "omega": self.gait.omega,
            "gait_source": self.gait_source,
            "predicted_displacement_per_cycle": self.predicted_displacement.tolist(),
            "exact_displacement_per_cycle": None
            if self.exact_displacement is None
            else self.exact_displacement.tolist(),
            "equilibria": [e.as_dict() for e in self.equilibria],
            "equilibrium": None if near is None else near.as_dict(),
            "exact_cycle": None if self.exact_cycle is None else self.exact_cycle.as_dict(),
            "exact_cycle_reason": self.exact_reason,
            **self.maps_json(),
            "warnings": list(self.warnings),
        }


def analyze_gait(
    geom: Geometry,
    xi0: np.ndarray,
    gait: Gait,
    case: int,
    *,
    name: str = "analysis",
    gait_source: str = "explicit",
    cycle_start: np.ndarray | None = None,
    threshold: float = 1e-3,
    warnings: list[str] | None = None,
    first_order_at: np.ndarray | None = None,
) -> AnalysisReport:
    """Analyse the state ``xi0`` (n,) and the gait its first cycle runs from ``cycle_start`` (default
    ``xi0``; a centred gait's lead-in ends elsewhere): see :class:`AnalysisReport`.  The first-order
    prediction and equilibria are made at ``first_order_at`` (default the cycle start; for a centred gait
    the initial posture, the centre of its loop).

    Raises :class:`~trident_cli.model.kinematics.SingularPostureError` when a Case-2 analysis starts at a
    singular posture.
    """
    xi0 = np.asarray(xi0, dtype=float)
    start = xi0 if cycle_start is None else np.asarray(cycle_start, dtype=float)
    warnings = list(warnings or [])
    n = geom.n_shape
    margin, note = _posture_margin(geom, xi0, case, threshold)
    fo = start if first_order_at is None else np.asarray(first_order_at, dtype=float)
    eqs = first_order_equilibria(geom, fo[:3], gait, case, float(fo[n + 2]))
    maps_res, maps_reason = exact_maps(geom, start, gait, case, threshold)
    orbit, reason, exact_d = _exact_cycle(geom, start, gait, case, eqs, maps_res, warnings)
    moving = np.linalg.norm(gait.kappa.pairs) > 0
    if case == CASE_ROOT and 2 <= geom.N <= MAX_N_EQUILIBRIA and moving and not any(e.stable for e in eqs):
        warnings.append("no stable first-order hinge equilibrium: the hinges are not expected to settle")
    warnings.extend(hinge_warnings(eqs, start[3:n]))
    loop_margin = _loop_margin(geom, start, gait, case, threshold, warnings, maps_res)
    return AnalysisReport(
        name=name,
        case=case,
        xi0=xi0,
        larc=lie.larc(geom, xi0, CASE_BASE),
        larc_case2=lie.larc(geom, xi0, CASE_ROOT) if margin > SINGULAR_EPS else None,
        singularity_margin=margin,
        singularity_note=note,
        gait=gait,
        gait_source=gait_source,
        cycle_start=start,
        predicted_displacement=area_rule(geom, fo, gait, case)[n:],
        exact_displacement=exact_d,
        equilibria=eqs,
        exact_cycle=orbit,
        exact_reason=reason,
        warnings=warnings,
        loop_min_margin=loop_margin,
        exact_maps=maps_res,
        exact_maps_reason=maps_reason,
    )


def _posture_margin(geom: Geometry, xi0: np.ndarray, case: int, threshold: float) -> tuple[float, str]:
    """The singularity margin of the initial posture and a note on it; a Case-2 start at or below
    ``threshold`` raises :class:`~trident_cli.model.kinematics.SingularPostureError` (no run could start)."""
    phi = xi0[: geom.n_shape]
    margin = singularity_margin(geom, phi)
    if case == CASE_ROOT and margin <= threshold:
        raise SingularPostureError(explain_singularity(geom, phi).message)
    if margin > threshold:
        return margin, f"regular: margin {margin:.3e} above the stop threshold {threshold:.1e}"
    return margin, explain_singularity(geom, phi).message


def _exact_cycle(
    geom: Geometry,
    start: np.ndarray,
    gait: Gait,
    case: int,
    eqs: list[Equilibrium],
    maps_res,
    warnings: list[str],
) -> tuple[PeriodicOrbit | None, str | None, np.ndarray | None]:
    """The exact periodic orbit of the hinges (Case 2: the maps' attracting orbit for two links per branch,
    Newton shooting for three; :func:`~trident_cli.analysis.stability.exact_orbit`), why there is none, and the
    exact world displacement of the first cycle on it (Case 1: 0, the pose returns exactly)."""
    if case == CASE_BASE:
        return None, exact_unavailable_reason(case), np.zeros(3)  # int u dt = 0 over a cycle
    found = exact_orbit(geom, start, gait, eqs, maps_result=maps_res)
    if geom.N > MAX_N_EQUILIBRIA:
        warnings.append(found.reason)
    orbit = found.orbit
    if orbit is None:
        return None, found.reason, None
    # the orbit's displacement is from pose 0: turn it by the start's heading
    n = geom.n_shape
    exact_d = orbit.displacement_per_cycle.copy()
    c, s = np.cos(start[n + 2]), np.sin(start[n + 2])
    exact_d[:2] = [c * exact_d[0] - s * exact_d[1], s * exact_d[0] + c * exact_d[1]]
    return orbit, None, exact_d


def _loop_margin(
    geom: Geometry, start: np.ndarray, gait: Gait, case: int, threshold: float, warnings: list[str], maps_res=None
) -> float | None:
    """Case 2: the smallest singularity margin on the roots' loop of the first cycle (a warning when a run would
    stop there); None in Case 1, whose roots do not return.  Taken from the maps' analysis when it has one (the
    same computation, :func:`~trident_cli.maps.joint_maps.loop_min_margin`)."""
    if case != CASE_ROOT:
        return None
    if maps_res is not None and np.isfinite(maps_res.margin_min):
        loop_margin, loop_t = maps_res.margin_min, maps_res.margin_time
    else:
        loop_margin, loop_t = loop_min_margin(geom, start, gait)
    if loop_margin <= threshold:
        warnings.append(
            f"the root-joint loop of this gait comes to a singular posture (margin {loop_margin:.1e} "
            f"<= threshold {threshold:g}) at t = {loop_t:.4g} into the first cycle: a run stops there"
        )
    return loop_margin


def exact_maps(geom: Geometry, start: np.ndarray, gait: Gait, case: int, threshold: float):
    """The closed-form one-cycle maps of :mod:`trident_cli.maps.joint_maps` from ``start``, and a note: (result or None,
    reason).  Two links per branch only; a Case-2 loop that reaches a singular posture has no maps."""
    from trident_cli.maps import joint_maps as maps

    try:
        res = maps.gait_maps(geom, start, gait, case, threshold=threshold)
    except maps.MapsUnavailable as e:
        return None, str(e)
    if res.status != "ok":
        return res, res.message
    if case == CASE_BASE:
        return res, (
            "Case 1: the roots' maps are state-independent Mobius maps (generically elliptic: the roots keep "
            "turning, see their rotation numbers); the hinges' maps hold for this roots' start only, so "
            "there is no periodic orbit of the shape to report"
        )
    return res, None
