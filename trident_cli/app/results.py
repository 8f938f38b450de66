"""The run results: a scenario's run gathered into a :class:`TranslateRun` or :class:`ReshapeRun` (status,
message, result arrays, design, schedule, timings, warnings), with :meth:`RunResult.as_json` (the documented
``--json`` keys) and :meth:`RunResult.recording_data` (what :mod:`trident_cli.viz.rrd` draws); and what
every run does to finish one (its clock, its warnings).

The application layer (this module, :mod:`~trident_cli.app.translate_run`, :mod:`~trident_cli.app.reshape_run`,
:mod:`~trident_cli.app.analyze_run`) is the one place that turns a validated
:class:`~trident_cli.app.scenario.Scenario` into calls of the pure algorithms (:mod:`trident_cli.control`,
:mod:`trident_cli.dynamics.simulate`, :mod:`trident_cli.analysis.report`).  Nothing here talks to the terminal or
installs a signal handler: the caller passes a ``cancel()`` callable, read at the algorithms' safe points.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trident_cli.analysis.stability import (
    Equilibrium,
    PeriodicOrbit,
    nearest_stable,
)
from trident_cli.app.json_out import schedule_json
from trident_cli.app.text import fmt_vec
from trident_cli.core import compile_notice, errors
from trident_cli.dynamics.result import SimulationResult, concatenate
from trident_cli.model.gait import Gait
from trident_cli.model.kinematics import CASE_BASE, CASE_ROOT

Progress = Callable[..., None]


Cancel = Callable[[], bool]


@dataclass
class RunResult:
    """What ``translate`` and ``reshape`` share: the scenario's run, ready to report and record."""

    sc: Any  #: the scenario that was run
    result: SimulationResult  #: the cycles (Poincare sample 0 is the start of the first cycle)
    schedule: list[Gait]  #: one world-frame gait per completed cycle
    status: str  #: one of :data:`trident_cli.core.errors.STATUSES`
    message: str
    simulate_s: float  #: seconds spent integrating
    warnings: list[str] = field(default_factory=list)
    recording: Path | None = None  #: set by the caller once the recording is written

    @property
    def name(self) -> str:
        return self.sc.name

    def _common_json(self) -> dict:
        res, first = self.result, (self.schedule[0] if self.schedule else None)
        return {
            "name": self.sc.name,
            "final_state": res.xi_end,
            "poincare": res.poincare,
            "cycles": res.cycles,
            "kappa": first.kappa.as_dict() if first is not None else None,
            "K1": first.K1 if first is not None else None,
            "K2": first.K2 if first is not None else None,
            "epsilon": self.sc.gait.epsilon,
            "omega": self.sc.gait.omega,
            "recording": str(self.recording) if self.recording is not None else None,
            "schedule": schedule_json(self.schedule),
            "warnings": list(self.warnings),
        }

    def as_json(self) -> dict:  # pragma: no cover - overridden
        raise NotImplementedError


@dataclass
class TranslateRun(RunResult):
    """Everything ``trident translate`` computed for a scenario (pure data, no presentation)."""

    lead_in: SimulationResult | None = None  #: the centring lead-in before the cycles, if any
    lead_in_gait: tuple[Gait, float] | None = None  #: its input (eq. (14) form) and duration
    gait_source: str = ""
    design: Any = None  #: the first cycle's Procedure-1 design (None for an explicit gait)
    equilibria: list[Equilibrium] = field(default_factory=list)  #: first-order, at the first cycle's start
    requested: np.ndarray | None = None  #: (3,) world displacement per cycle asked for (direction mode)
    predicted: np.ndarray = field(default_factory=lambda: np.zeros(3))  #: (3,) first-order, first cycle
    goal: np.ndarray | None = None
    reached: bool | None = None
    goal_errors: np.ndarray | None = None
    orbit: PeriodicOrbit | None = None  #: exact hinge periodic orbit of an open-loop gait
    run_s: float = 0.0  #: wall time of the whole run: design, simulation and analysis
    predicted_per_cycle: np.ndarray | None = None  #: (K, 3) goal mode: each cycle's first-order prediction

    def measured(self) -> np.ndarray | None:
        P, n = self.result.poincare, self.sc.geometry().n_shape
        return (P[1, n:] - P[0, n:]) if P.shape[0] > 1 else None

    def nearest_equilibrium(self) -> Equilibrium | None:
        n = self.sc.geometry().n_shape
        return nearest_stable(self.equilibria, self.result.poincare[0, 3:n]) if self.equilibria else None

    def as_json(self) -> dict:
        """The documented ``--json`` object of ``trident translate`` (without status and message)."""
        out = self._common_json()
        if out["kappa"] is None and self.design is not None:
            out["kappa"] = self.design.kappa.as_dict()
        near = self.nearest_equilibrium()
        out.update(
            {
                "gait_source": self.gait_source,
                "requested_displacement_per_cycle": self.requested,
                "predicted_displacement_per_cycle": self.predicted,
                "measured_displacement_per_cycle": self.measured(),
                "equilibrium": None
                if near is None
                else {
                    "hinge": near.hinge,
                    "spectral_radius": near.spectral_radius,
                    "stable": near.stable,
                    "verdict": near.verdict,
                },
                "equilibria": [e.as_dict() for e in self.equilibria],
                "timing": {"simulate_s": self.simulate_s, "run_s": self.run_s},
                "singularity_margin_final": self.result.margin_end,
                "exact_cycle": None if self.orbit is None else self.orbit.as_dict(),
            }
        )
        if self.design is not None:
            d = self.design
            out["design"] = {
                "kappa_first_order": d.kappa_first_order.as_dict(),
                "kappa_exact": d.kappa.as_dict(),
                "iterations": d.iterations,
                "converged": d.converged,
                "exact_displacement_per_cycle": d.exact,
            }
        if self.lead_in_gait is not None:
            g, dur = self.lead_in_gait
            out["lead_in"] = {
                "duration": dur,
                "K1": g.K1,
                "K2": g.K2,
                "epsilon": g.epsilon,
                "omega": g.omega,
                "displacement": self.lead_in_displacement(),
                "note": "input (14) of this gait for t in [0, duration), before cycle 0",
            }
        if self.goal is not None:
            errs = self.goal_errors
            out["goal"] = {
                "target": self.goal,
                "reached": self.reached,
                "cycles_used": self.result.cycles,
                "final_error": float(errs[-1]) if errs is not None and errs.size else None,
                "tolerance": self.sc.translate.tolerance,
            }
        return out

    def lead_in_displacement(self) -> np.ndarray | None:
        """World [dx, dy, dtheta0] of the centring lead-in (None without one)."""
        if self.lead_in is None:
            return None
        n = self.sc.geometry().n_shape
        return self.lead_in.xi_end[n:] - self.lead_in.xi[0, n:]

    def predicted_series(self) -> np.ndarray:
        """(K, 3) the first-order world displacement predicted for every cycle run."""
        if self.predicted_per_cycle is not None:
            return self.predicted_per_cycle  # goal mode: every cycle has its own design and prediction
        # one gait: the body-frame prediction turns with the heading each cycle starts at
        P, n = self.result.poincare, self.sc.geometry().n_shape
        th = P[:-1, n + 2] - P[0, n + 2]
        c, s_ = np.cos(th), np.sin(th)
        p = self.predicted
        return np.stack([c * p[0] - s_ * p[1], s_ * p[0] + c * p[1], np.full_like(th, p[2])], axis=1)

    def design_log(self) -> str:
        """The recording's design notes (Markdown)."""
        sc, j = self.sc, self.as_json()
        lines = [f"# {sc.name}", "", sc.description or "", "", f"**gait**: {self.gait_source}"]
        if j.get("kappa"):
            k = j["kappa"]
            lines.append(f"- kappa (k12, k23, k31) = {fmt_vec([k['k12'], k['k23'], k['k31']], 5)}")
        if j.get("K1") is not None:
            lines.append(f"- K1 = {fmt_vec(j['K1'])}, K2 = {fmt_vec(j['K2'])}")
        lines.append(f"- epsilon = {sc.gait.epsilon:g}, omega = {sc.gait.omega:g}")
        lines += self._centring_notes()
        if self.requested is not None:
            lines.append(f"- requested displacement per cycle = {fmt_vec(self.requested, 5)}")
        lines.append(f"- predicted (first order) = {fmt_vec(self.predicted, 5)}")
        if j["measured_displacement_per_cycle"] is not None:
            lines.append(f"- measured, first cycle = {fmt_vec(j['measured_displacement_per_cycle'], 5)}")
        if "design" in j:
            d = j["design"]
            k0 = d["kappa_first_order"]
            lines.append(
                f"- first-order kappa of eq. (24) = {fmt_vec([k0['k12'], k0['k23'], k0['k31']], 5)}; exact "
                f"correction: {d['iterations']} iterations, converged: {d['converged']}"
            )
        lines += ["", "**first-order hinge equilibria** (eq. (25)):", ""]
        lines += [f"- {fmt_vec(e.hinge)}: rho = {e.spectral_radius:.6f}, {e.verdict}" for e in self.equilibria]
        if self.orbit is not None:
            lines += [
                "",
                f"**exact periodic orbit**: hinge {fmt_vec(self.orbit.hinge, 6)}, |multipliers| "
                f"{fmt_vec([abs(z) for z in self.orbit.multipliers], 6)}",
            ]
        lines += [
            "",
            f"**singularity margin** at the end: {self.result.margin_end:.4g} (stop threshold "
            f"{sc.robot.singularity_threshold:g})",
            "",
            f"**status**: {self.status}: {self.message}",
        ]
        lines += [f"- warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _centring_notes(self) -> list[str]:
        if self.lead_in_gait is None:
            return [
                "- not centred (gait.centered = false): the root loop starts at the initial posture, so it is "
                "centred at phi_.1(0) - eps K1; the first-order prediction made at the initial posture describes "
                "a loop centred there, and the robot drifts sideways and turns a little every cycle (the paper's "
                "Fig. 3 literally; see scenarios/paper_fig3_translation.toml for the centred run)"
            ]
        d = self.lead_in_displacement()
        return [
            f"- centred (gait.centered = true): a lead-in of {self.lead_in_gait[1]:.4g} s moves the roots to "
            f"phi_.1(0) + eps K1, so the loop is centred on the initial posture and the robot moves as the "
            f"first-order prediction there says (the paper's description of Fig. 3). The lead-in itself moves "
            f"the robot by {fmt_vec(d, 4)} (x, y, theta0) before cycle 0."
        ]

    def recording_data(self):
        """What the recording shows (see :class:`trident_cli.viz.trace.RecordingData`)."""
        from trident_cli.viz.trace import RecordingData

        res = self.result
        full = concatenate([self.lead_in, res]) if self.lead_in is not None and res is not self.lead_in else res
        return RecordingData(
            name=self.sc.name,
            geometry=self.sc.geometry(),
            case=CASE_ROOT,
            times=full.t,
            states=full.xi,
            inputs=full.u,
            poincare=res.poincare,
            hinge_fixed_point=None if self.orbit is None else np.asarray(self.orbit.hinge),
            contraction_rate=None if self.orbit is None else self.orbit.spectral_radius,
            predicted_displacement=self.predicted_series(),
            requested_displacement=self.requested,
            goal=self.goal,
            design_log=self.design_log(),
            status=self.status,
            message=self.message,
        )


@dataclass
class ReshapeRun(RunResult):
    """Everything ``trident reshape`` computed (pure data)."""

    phases: dict[str, int] = field(default_factory=dict)  #: phase name -> cycle at which it began
    method: str = "open loop"
    target: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: (3N,) phi_ref
    final_shape_error: float = float("nan")  #: max over joints, wrapped
    pose_drift: float = 0.0  #: max |w[k] - w[0]| over the Poincare samples
    reached: bool = False
    distances: dict[str, np.ndarray] = field(default_factory=dict)  #: per-cycle log10 distances
    design_s: float = 0.0  #: seconds spent designing the schedule
    plan: dict = field(default_factory=dict)  #: Procedure 2's plan

    def as_json(self) -> dict:
        """The documented ``--json`` object of ``trident reshape`` (without status and message)."""
        out = self._common_json()
        out.update(
            {
                "method": self.method,
                "target_shape": self.target,
                "final_shape_error": self.final_shape_error,
                "reached": self.reached,
                "pose_drift": self.pose_drift,
                "phases": self.phases,
                "plan": self.plan or None,
                "plan_converged": self.plan.get("plan_converged"),
                "distances_log10": dict(self.distances),
                "timing": {"simulate_s": self.simulate_s, "design_s": self.design_s},
            }
        )
        return out

    def recording_data(self):
        from trident_cli.viz.trace import RecordingData

        res, sc = self.result, self.sc
        lines = [
            f"# {sc.name}",
            "",
            sc.description or "",
            "",
            f"**method**: {self.method}",
            f"- epsilon = {sc.gait.epsilon:g}, omega = {sc.gait.omega:g}",
            f"- target shape = {fmt_vec(self.target)}",
            f"- phases (cycle at which each began): {self.phases}",
            f"- final shape error = {self.final_shape_error:.3e} rad, pose drift = {self.pose_drift:.1e}",
            *_plan_lines(self.plan),
            "",
            f"**status**: {self.status}: {self.message}",
        ]
        lines += [f"- warning: {w}" for w in self.warnings]
        names = {"M1": "distance/log10_M1", "M2": "distance/log10_M2", "ref": "distance/log10_ref"}
        return RecordingData(
            name=sc.name,
            geometry=sc.geometry(),
            case=CASE_BASE,
            times=res.t,
            states=res.xi,
            inputs=res.u,
            poincare=res.poincare,
            design_log="\n".join(lines),
            phases=sorted((int(c), str(name)) for name, c in self.phases.items()),
            cycle_series={names.get(k, f"distance/log10_{k}"): v for k, v in self.distances.items()},
            status=self.status,
            message=self.message,
        )


def _plan_lines(plan: dict) -> list[str]:
    """The design text's lines on Procedure 2's plan (Step 3's switch onto M2): none for other methods."""
    if not plan:
        return []
    how = "converged" if plan.get("plan_converged") else f"not converged (stopped: {plan.get('plan_stop')})"
    return [
        f"- plan: phi_.1^M = {fmt_vec(plan['phi1_M'])}, waypoint = {fmt_vec(plan['waypoint'])}",
        f"- plan: switch residual {plan['switch_residual']:.2e} rad (first-order plan "
        f"{plan['switch_residual_first_order_plan']:.2e}), {how} after {plan.get('plan_iterations')} trial plans",
    ]


def clock() -> float:
    """Seconds, less those spent loading or compiling kernels (reported times never include them)."""
    return time.perf_counter() - compile_notice.kernel_seconds()


def finish_warnings(run: RunResult) -> None:
    """Warnings of the simulation join the run's; an accuracy target not met is said in the message too."""
    for w in run.result.warnings:
        if w not in run.warnings:
            run.warnings.append(w)
    acc = [w for w in run.result.warnings if w.startswith("accuracy target not met")]
    if run.status == errors.SINGULAR:
        acc = []
    if acc and acc[0] not in run.message:
        run.message = run.message.rstrip(". ") + ". Warning: " + acc[0] + "."
