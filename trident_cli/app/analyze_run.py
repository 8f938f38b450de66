"""``trident analyze`` on a scenario: the gait its first cycle runs (as the run would design it) and the
:class:`~trident_cli.analysis.report.AnalysisReport` of its initial state."""

from __future__ import annotations

import numpy as np

from trident_cli.model.gait import Gait
from trident_cli.model.kinematics import CASE_ROOT


def scenario_gait(sc) -> tuple[Gait, str, np.ndarray, list[str]]:
    """The gait a scenario's first cycle runs, where it comes from, the cycle start state, warnings."""
    from trident_cli.control import translate as tr

    geom, xi0 = sc.geometry(), sc.xi0()
    g = sc.explicit_gait()
    if g is not None:
        start = tr.start_of_cycles(
            geom, xi0, g, sc.gait.centered and sc.case == CASE_ROOT, sc.robot.singularity_threshold
        )
        return g, ("explicit" if sc.gait.K1 is not None else "kappa"), start.xi, []
    if sc.translate is not None:
        t = sc.translate
        req = (
            np.array(t.direction)
            if t.direction is not None
            else tr.goal_request(np.array(t.goal), xi0, geom.n_shape, t.max_step, t.max_turn)
        )
        d = tr.design(
            geom,
            xi0,
            req,
            sc.gait.epsilon,
            sc.gait.omega,
            centered=sc.gait.centered,
            threshold=sc.robot.singularity_threshold,
            with_equilibria=False,
        )
        src = "procedure 1 (exact correction)" + (" for the goal's first cycle" if t.goal is not None else "")
        return d.gait, src, d.cycle_start, d.warnings
    g, src = _reshape_first_gait(sc)
    return g, src, xi0, []


def _reshape_first_gait(sc) -> tuple[Gait, str]:
    """The gait of a reshape scenario's first cycle, as planned (``trident analyze`` does not run the whole
    procedure): Procedure 2's first-order Step 3, or the exact method's first shooting block."""
    from trident_cli.control.reshape import approach_cycles, exact_reshape, first_order_plan, world_gait

    geom, xi0, r = sc.geometry(), sc.xi0(), sc.reshape
    eps, om = sc.gait.epsilon, sc.gait.omega
    target = np.array(r.target_shape, dtype=float)
    if r.method == "exact":
        sched = exact_reshape(geom, xi0, target, eps, om, 4, tolerance=r.tolerance).schedule
        if not sched:
            return Gait(np.zeros(3), np.zeros(3), eps, om), "exact reshape: already at the target"
        return sched[0], "exact reshape (first shooting block)"
    k_a = approach_cycles(r.approach_cycles, sc.gait.cycles)
    _, kap = first_order_plan(geom, xi0, target, r.hinge_vicinity, eps, k_a, max(sc.gait.cycles - k_a, 1))
    th = float(xi0[geom.n_shape + 2])
    return world_gait(Gait.from_kappa(kap, eps, om), th), "procedure 2, Step 3 to first order (eq. (28), (33), (34))"


def run_analyze(sc):
    """``trident analyze`` on a scenario: the :class:`~trident_cli.analysis.report.AnalysisReport` of its initial
    state and first gait."""
    from trident_cli.analysis.report import analyze_gait

    gait, src, start, warnings = scenario_gait(sc)
    goal_mode = sc.translate is not None and sc.translate.goal is not None  # the goal mode ignores centring
    centred = sc.gait.centered and sc.case == CASE_ROOT and not goal_mode
    return analyze_gait(
        sc.geometry(),
        sc.xi0(),
        gait,
        sc.case,
        name=sc.name,
        gait_source=src,
        cycle_start=start,
        threshold=sc.robot.singularity_threshold,
        warnings=warnings,
        first_order_at=sc.xi0() if centred else None,
    )
