"""The analysis behind ``trident analyze``: controllability, singularity margin, gait design, area-rule
prediction, first-order equilibria and the exact periodic orbit, gathered into one named report.

Pure numerics: a :class:`~trident_cli.scenario.Scenario` in, an :class:`AnalysisReport` out; the
command line only formats it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import lie
from .gait import Gait, area_rule
from .kinematics import (
    CASE_BASE,
    CASE_ROOT,
    SINGULAR_EPS,
    SingularPostureError,
    explain_singularity,
    singularity_margin,
)
from .scenario import Scenario
from .simulate import loop_min_margin
from .stability import (
    Equilibrium,
    PeriodicOrbit,
    exact_periodic_orbit,
    exact_unavailable_reason,
    MAX_N_EQUILIBRIA,
    first_order_equilibria,
    hinge_warnings,
    nearest_stable,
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
            "exact_displacement_per_cycle": None if self.exact_displacement is None else self.exact_displacement.tolist(),
            "equilibria": [e.as_dict() for e in self.equilibria],
            "equilibrium": None if near is None else near.as_dict(),
            "exact_cycle": None if self.exact_cycle is None else self.exact_cycle.as_dict(),
            "exact_cycle_reason": self.exact_reason,
            "warnings": list(self.warnings),
        }


def scenario_gait(sc: Scenario) -> tuple[Gait, str, np.ndarray, list[str]]:
    """The gait a scenario's first cycle runs, where it comes from, the cycle start state, warnings."""
    from .control import translate as tr

    geom = sc.geometry()
    xi0 = sc.xi0()
    g = sc.explicit_gait()
    if g is not None:
        start = tr.start_of_cycles(geom, xi0, g, sc.gait.centered and sc.case == CASE_ROOT,
                                   sc.robot.singularity_threshold)
        return g, ("explicit" if sc.gait.K1 is not None else "kappa"), start.xi, []
    if sc.translate is not None:
        t = sc.translate
        if t.direction is not None:
            req = np.array(t.direction)
        else:
            req = tr.goal_request(np.array(t.goal), xi0, geom.n_shape, t.max_step, t.max_turn)
        d = tr.design(geom, xi0, req, sc.gait.epsilon, sc.gait.omega, centered=sc.gait.centered,
                      threshold=sc.robot.singularity_threshold, with_equilibria=False)
        src = "procedure 1 (exact correction)" + (" for the goal's first cycle" if t.goal is not None else "")
        return d.gait, src, d.cycle_start, d.warnings
    if sc.reshape is not None:
        from .control import reshape as rs

        g, src = rs.first_gait(sc)
        return g, src, xi0, []
    raise ValueError("the scenario has no gait")  # pragma: no cover - the scenario model rules this out


def analyze(sc: Scenario) -> AnalysisReport:
    """Analyse a scenario's initial state and first gait (see :class:`AnalysisReport`).

    Raises :class:`~trident_cli.kinematics.SingularPostureError` when a Case-2 scenario starts at a
    singular posture.
    """
    geom = sc.geometry()
    xi0 = sc.xi0()
    n = geom.n_shape
    margin = singularity_margin(geom, xi0[:n])
    thr = sc.robot.singularity_threshold
    if sc.case == CASE_ROOT and margin <= thr:
        raise SingularPostureError(explain_singularity(geom, xi0[:n]).message)
    note = (f"regular: margin {margin:.3e} above the stop threshold {thr:.1e}" if margin > thr
            else explain_singularity(geom, xi0[:n]).message)
    larc1 = lie.larc(geom, xi0, CASE_BASE)
    larc2 = lie.larc(geom, xi0, CASE_ROOT) if margin > SINGULAR_EPS else None
    gait, src, start, warnings = scenario_gait(sc)
    predicted = area_rule(geom, start, gait, sc.case)[n:]
    eqs = first_order_equilibria(geom, start[:3], gait, sc.case, float(start[n + 2]))
    orbit, reason, exact_d = None, exact_unavailable_reason(sc.case), None
    if sc.case == CASE_BASE:
        exact_d = np.zeros(3)  # int u dt = 0 over a cycle: the pose returns exactly
    elif geom.N < 2:
        reason = "no hinges (one link per branch)"
    elif geom.N > MAX_N_EQUILIBRIA:
        reason = f"first-order equilibria (the exact orbit's starting point) are searched for N <= {MAX_N_EQUILIBRIA} only"
        warnings.append(reason)
    else:
        near = nearest_stable(eqs, start[3:n])
        if near is None:
            reason = "no stable first-order equilibrium to start Newton's method from"
        else:
            orbit = exact_periodic_orbit(geom, start[:3], gait, near.hinge)
            if not orbit.converged:
                reason, orbit = orbit.message, None
            else:
                exact_d = orbit.displacement_per_cycle.copy()
                c, s = np.cos(start[n + 2]), np.sin(start[n + 2])
                exact_d[:2] = [c * exact_d[0] - s * exact_d[1], s * exact_d[0] + c * exact_d[1]]
    moving = np.linalg.norm(gait.kappa.pairs) > 0
    if sc.case == CASE_ROOT and 2 <= geom.N <= MAX_N_EQUILIBRIA and moving and not any(e.stable for e in eqs):
        warnings.append("no stable first-order hinge equilibrium: the hinges are not expected to settle")
    warnings.extend(hinge_warnings(eqs, start[3:n]))
    loop_margin, loop_t = (None, None)
    if sc.case == CASE_ROOT:
        loop_margin, loop_t = loop_min_margin(geom, start, gait)
        if loop_margin <= thr:
            warnings.append(f"the root-joint loop of this gait comes to a singular posture (margin {loop_margin:.1e} "
                            f"<= threshold {thr:g}) at t = {loop_t:.4g} into the first cycle: a run stops there")
    return AnalysisReport(sc.name, sc.case, xi0, larc1, larc2, margin, note, gait, src, start, predicted, exact_d,
                          eqs, orbit, reason, warnings, loop_margin)
