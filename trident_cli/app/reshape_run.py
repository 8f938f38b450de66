"""``trident reshape`` on a scenario: an explicit gait open loop, Procedure 2 or the exact method, gathered into a
:class:`~trident_cli.app.results.ReshapeRun` with its verdict."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trident_cli.app.live import live_chunks, live_preview, live_progress
from trident_cli.app.load import check_cycles
from trident_cli.app.results import Cancel, Progress, ReshapeRun, clock, finish_warnings
from trident_cli.core import errors
from trident_cli.core.errors import Cancelled, DesignError
from trident_cli.dynamics.result import SimulationResult
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import wrap
from trident_cli.model.kinematics import CASE_BASE


def run_reshape(
    sc,
    cycles: int | None = None,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    samples_per_cycle: int = 32,
    live=None,
) -> ReshapeRun:
    """Run a reshape scenario: an explicit gait open loop (no [reshape] table), Procedure 2, or the exact method.
    ``live``: as for :func:`trident_cli.app.translate_run.run_translate` (the planning's progress streams as it
    goes, then the motion)."""
    check_cycles(cycles)
    geom, xi0 = sc.geometry(), sc.xi0()
    max_cycles = sc.gait.cycles if cycles is None else int(cycles)
    if live is not None:
        live.start(live_preview(sc, max_cycles))
        progress = live_progress(progress, live, "designing the schedule: cycles")
    t0 = clock()
    dsn = _design_reshape(sc, max_cycles, progress, cancel)
    if sc.gait.centered:
        dsn.warnings.insert(0, "gait.centered applies to translation (Case 2) only; it is ignored here")
    design_s = clock() - t0
    eps, om = sc.gait.epsilon, sc.gait.omega
    res = (
        simulate(
            geom,
            xi0,
            dsn.schedule,
            len(dsn.schedule),
            CASE_BASE,
            samples_per_cycle=samples_per_cycle,
            cancel=cancel,
            **live_chunks(live),
        )
        if dsn.schedule
        else simulate(geom, xi0, Gait(np.zeros(3), np.zeros(3), eps, om), 0, CASE_BASE)
    )
    if live is not None:
        live.send()
    run = _reshape_outcome(sc, dsn, res, max_cycles)
    run.design_s = design_s
    finish_warnings(run)
    return run


@dataclass
class _ReshapeDesign:
    """The designed schedule of a reshape run, and how its design ended."""

    schedule: list[Gait]
    phases: dict[str, int]
    distances: dict[str, list[float]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    plan: dict = field(default_factory=dict)
    already: bool = False  #: nothing to do: the shape is already within tolerance
    interrupted: bool = False
    failed: str = ""


def _design_reshape(sc, max_cycles: int, progress, cancel) -> _ReshapeDesign:
    from trident_cli.app.scenario import ScenarioError
    from trident_cli.control.reshape import approach_cycles, exact_reshape, procedure2

    geom, xi0, r = sc.geometry(), sc.xi0(), sc.reshape
    eps, om = sc.gait.epsilon, sc.gait.omega
    g = sc.explicit_gait()
    if g is not None:
        return _ReshapeDesign(schedule=[g] * max_cycles, phases={"open loop": 0})
    if r.method == "paper" and max_cycles < 2:
        raise ScenarioError(
            f"gait.cycles (or --cycles) = {max_cycles}: Procedure 2 needs at least 2 cycles, one "
            "for each phase (M1 approach, M2 transfer); give more, e.g. the paper's 120."
        )
    target = np.array(r.target_shape, dtype=float)
    k_a = approach_cycles(r.approach_cycles, max_cycles)
    dsn = _ReshapeDesign(
        schedule=[], phases={"M1 approach": 0, "M2 transfer": k_a} if r.method == "paper" else {"exact": 0}
    )
    if _shape_error(geom, xi0, target) <= r.tolerance:
        dsn.already = True  # nothing to design: a round trip would only lose accuracy
        return dsn
    try:
        if r.method == "paper":
            p2 = procedure2(
                geom,
                xi0,
                target,
                r.hinge_vicinity,
                eps,
                om,
                cycles=max_cycles,
                k_a=k_a,
                k_b=max_cycles - k_a,
                progress=progress,
                cancel=cancel,
            )
            dsn.schedule, dsn.phases, dsn.distances, dsn.warnings, dsn.plan = (
                p2.schedule,
                p2.phases,
                p2.distances,
                p2.warnings,
                p2.plan,
            )
        else:
            ex = exact_reshape(
                geom, xi0, target, eps, om, max_cycles, tolerance=r.tolerance, progress=progress, cancel=cancel
            )
            dsn.schedule, dsn.distances, dsn.warnings = ex.schedule, ex.distances, ex.warnings
    except Cancelled as c:
        dsn.interrupted = True  # keep what was designed (the exact method designs block by block)
        if c.partial is not None:
            dsn.schedule, dsn.distances = list(c.partial.schedule), dict(c.partial.distances)
    except DesignError as e:
        dsn.failed = str(e)
    return dsn


def _shape_error(geom, xi: np.ndarray, target: np.ndarray) -> float:
    return float(np.max(np.abs(wrap(target - xi[: geom.n_shape]))))


def _reshape_outcome(sc, dsn: _ReshapeDesign, res: SimulationResult, max_cycles: int) -> ReshapeRun:
    """Status and message of a reshape run, by what was asked and what happened."""
    geom, r = sc.geometry(), sc.reshape
    n = geom.n_shape
    method = "open loop" if r is None or sc.explicit_gait() is not None else r.method
    target = sc.xi0()[:n].copy() if method == "open loop" else np.array(r.target_shape, dtype=float)
    err = _shape_error(geom, res.xi_end, target) if method != "open loop" else float("nan")
    tol = r.tolerance if r is not None else float("nan")
    status, msg, reached = _reshape_verdict(dsn, res, method, err, tol, max_cycles)
    P = res.poincare
    dist = _reshape_distances(geom, dsn, res, method)
    return ReshapeRun(
        sc=sc,
        result=res,
        schedule=dsn.schedule[: res.cycles],
        status=status,
        message=msg,
        simulate_s=res.integrate_s,
        warnings=list(dsn.warnings),
        phases=dsn.phases,
        method=method,
        target=target,
        final_shape_error=err,
        pose_drift=float(np.max(np.abs(P[:, n:] - P[0, n:]))),
        reached=reached,
        distances={k: np.log10(np.maximum(np.asarray(v, dtype=float), 1e-16)) for k, v in dist.items()},
        plan=dsn.plan,
    )


def _reshape_verdict(
    dsn: _ReshapeDesign, res: SimulationResult, method: str, err: float, tol: float, max_cycles: int
) -> tuple[str, str, bool]:
    name = "Procedure 2" if method == "paper" else "the exact reshape"
    if dsn.already:
        return (
            errors.OK,
            f"the shape is already within tolerance {tol:g} of the target (error {err:.2e} rad): nothing to do.",
            True,
        )
    if dsn.failed:
        return (
            errors.NOT_REACHED,
            (
                f"{name} could not be planned in {max_cycles} cycles: {dsn.failed}; give more "
                "cycles (gait.cycles or --cycles)"
            ),
            False,
        )
    if dsn.interrupted:
        return (
            errors.INTERRUPTED,
            (
                f"interrupted while designing, after {res.cycles} designed cycles"
                + ("" if not np.isfinite(err) else f" (shape error {err:.2e} rad)")
            ),
            False,
        )
    if res.status != errors.OK:
        return res.status, res.message, False
    if method == "open loop":
        return errors.OK, f"ran the gait open loop for {res.cycles} cycles.", True
    if err <= tol:
        how = (
            f"({dsn.phases['M2 transfer']} + {res.cycles - dsn.phases['M2 transfer']} cycles, its plan of the "
            f"switch onto M2 {'converged' if dsn.plan.get('plan_converged') else 'did not converge'})"
            if method == "paper"
            else f"in {res.cycles} cycles"
        )
        return errors.OK, f"{name} reached the target {how}: shape error {err:.2e} rad.", True
    if method == "paper":
        how = "converged" if dsn.plan.get("plan_converged") else "did not converge"
        return (
            errors.NOT_REACHED,
            (
                f"Procedure 2 ended {err:.2e} rad from the target shape, more than "
                f"reshape.tolerance = {tol:g} (its plan of the switch onto M2 {how}): "
                "to first order each hinge is slaved to its root, "
                "so Procedure 2 reaches a target only through O(eps^3) drift. Use "
                'method = "exact" for an exact reshape, or try another split '
                "(reshape.approach_cycles) or more cycles."
            ),
            False,
        )
    best = min(dsn.distances.get("ref", [err]))
    return (
        errors.NOT_REACHED,
        (
            f"target not reached within {max_cycles} cycles: best shape error {best:.2e} rad "
            f"(final {err:.2e}); give more cycles (gait.cycles or --cycles)."
        ),
        False,
    )


def _reshape_distances(geom, dsn: _ReshapeDesign, res: SimulationResult, method: str) -> dict[str, list[float]]:
    if method == "open loop" and geom.N >= 2:
        # how the hinges gather: their spread, and their distance to the folded posture -pi (Fig. 5)
        h = res.poincare[:, 3 : geom.n_shape]
        return {
            "hinge_spread": list(np.max(h, axis=1) - np.min(h, axis=1)),
            "hinge_to_minus_pi": list(np.max(np.abs(wrap(h + np.pi)), axis=1)),
        }
    # the designed distances stop where the run did (an interrupted or singular run)
    return {k: v[: res.cycles + 1] for k, v in dsn.distances.items()}
