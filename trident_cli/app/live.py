"""Live streaming: what the runs hand to a :class:`trident_cli.viz.live.LiveRecording` while they go (the
chunks of a simulation as the recording's rows, progress as text, and a preview before anything has run)."""

from __future__ import annotations

import numpy as np

from trident_cli.app.results import Progress
from trident_cli.dynamics.result import SimulationResult
from trident_cli.model.gait import area_rule
from trident_cli.model.kinematics import CASE_BASE, CASE_ROOT

#: Cycles per simulation chunk when a run streams live (a few milliseconds of work each: the viewer sees
#: the robot move; the stream itself sends at most every ``record.LIVE_EMIT_S``).
LIVE_CHUNK_CYCLES = 8


class LiveFeed:
    """``simulate(on_chunk=...)``: the chunks of a simulation as rows of the run's recording.

    The recording's rows are those of :meth:`trident_cli.app.results.RunResult.recording_data`: a lead-in's
    (``prefix``), then the cycles' without their first row (it repeats the lead-in's last, as
    :func:`~trident_cli.dynamics.result.concatenate` drops it); the Poincare samples are the cycles'.
    """

    def __init__(self, live, prefix: SimulationResult | None = None) -> None:
        self.live = live
        self.prefix = prefix
        self.offset = 0  #: recording row of the simulation's row 0
        self.drop = 0  #: leading rows of the simulation's first chunk that the recording does not have

    def __call__(self, first: int, t, xi, u, k0: int, poincare) -> None:
        if first == 0 and self.prefix is not None:
            p = self.prefix
            self.live.add(0, p.t, p.xi, p.u, emit=False)  # sent with the cycles' start
            self.offset, self.drop = len(p.t) - 1, 1
        d = self.drop if first == 0 else 0
        self.live.add(self.offset + first + d, t[d:], xi[d:], u[d:], k0, poincare)


def live_chunks(live, prefix: SimulationResult | None = None) -> dict:
    """The ``simulate`` keywords of a live run (none without one)."""
    if live is None:
        return {}
    return {"on_chunk": LiveFeed(live, prefix), "chunk_cycles": LIVE_CHUNK_CYCLES}


def live_progress(progress: Progress | None, live, what: str) -> Progress:
    """``progress`` that also streams to ``live`` as text (``what``: the name of an unnamed stage)."""

    def both(done: int, total: int, stage: str | None = None) -> None:
        if progress is not None:
            if stage is None:
                progress(done, total)
            else:
                progress(done, total, stage)
        live.progress(done, total, stage or what)

    return both


def live_preview(sc, cycles: int):
    """What a live recording expects to show before the run has anything (its provisional blueprint):
    the start posture, an extent from the first-order prediction or the goal, the planned cycles, phases
    and per-cycle plots."""
    from trident_cli.viz.trace import RecordingData

    geom, xi0 = sc.geometry(), sc.xi0()
    n = geom.n_shape
    states = [xi0]
    goal, phases, series, fixed = None, [], {}, None
    if sc.mode == "translate":
        case = CASE_ROOT
        fixed = np.zeros(3 * (geom.N - 1)) if geom.N > 1 else None
        if sc.translate is not None and sc.translate.goal is not None:
            goal = np.array(sc.translate.goal, dtype=float)
        else:
            step = None
            if sc.translate is not None and sc.translate.direction is not None:
                step = np.zeros(3)
                step[: len(sc.translate.direction)] = sc.translate.direction
            elif sc.explicit_gait() is not None:
                try:
                    step = area_rule(geom, xi0, sc.explicit_gait(), CASE_ROOT)[n:]
                except Exception:  # noqa: BLE001 - only a preview
                    step = None
            if step is not None and np.all(np.isfinite(step)):
                end = xi0.copy()
                end[n : n + 2] += cycles * step[:2]
                states.append(end)
    else:
        case = CASE_BASE
        r = sc.reshape
        if r is None or sc.explicit_gait() is not None:
            phases = [(0, "open loop")]
            if geom.N >= 2:
                series = {"hinge_spread": np.zeros(0), "hinge_to_minus_pi": np.zeros(0)}
        elif r.method == "paper":
            from trident_cli.control.reshape import approach_cycles

            phases = [(0, "M1 approach"), (approach_cycles(r.approach_cycles, cycles), "M2 transfer")]
            series = {f"distance/log10_{k}": np.zeros(0) for k in ("M1", "M2", "ref")}
        else:
            phases = [(0, "exact")]
            series = {"distance/log10_ref": np.zeros(0)}
    states = np.array(states)
    return RecordingData(
        name=sc.name,
        geometry=geom,
        case=case,
        times=np.zeros(len(states)),
        states=states,
        inputs=np.zeros((len(states), 3)),
        poincare=np.array([xi0] * (2 if cycles >= 1 else 1)),
        hinge_fixed_point=fixed,
        goal=goal,
        phases=phases,
        cycle_series=series,
    )
