"""The runs behind the paper's figures: the shipped scenarios each figure needs, and the marks drawn on them."""

from __future__ import annotations

from trident_cli.app.load import load
from trident_cli.app.reshape_run import run_reshape
from trident_cli.app.results import Cancel, Progress, RunResult, TranslateRun
from trident_cli.app.translate_run import run_translate
from trident_cli.core import errors
from trident_cli.core.errors import Cancelled


def figure_marks(run: RunResult) -> dict:
    """The marks a figure of ``run`` draws besides its data (first-order equilibrium, exact orbit, target)."""
    if isinstance(run, TranslateRun):
        near = run.nearest_equilibrium()
        return {
            "equilibrium": None if near is None else near.hinge,
            "exact_hinge": None if run.orbit is None else run.orbit.hinge,
        }
    marks = {"target": run.target if run.method != "open loop" else None}
    if run.method == "paper":
        marks["hinge_vicinity"] = run.sc.reshape.hinge_vicinity
    return marks


def paper_figure_runs(
    only: list[str] | None = None, progress: Progress | None = None, cancel: Cancel | None = None
) -> tuple[dict, dict]:
    """Run the shipped scenarios the paper's figures need (only those of ``only``, default all):
    ``(runs, marks)`` keyed as :func:`trident_cli.viz.figures.write_paper_figures` takes them."""
    from trident_cli.app.scenario import default_scenario_path
    from trident_cli.viz.figures import FIGURE_RUNS, PAPER_FIGURES, PAPER_SCENARIOS

    wanted = set()
    for fig in only or PAPER_FIGURES:
        needs, extras = FIGURE_RUNS[fig]
        for spec in needs + extras:
            wanted.update(k for k in spec.split("|") if k in PAPER_SCENARIOS)
    runs_, marks = {}, {}
    for key in sorted(wanted):
        sc = load(
            default_scenario_path(PAPER_SCENARIOS[key]),
            "reshape" if key.startswith("fig6") or key == "fig5" else "translate",
        )
        run = (run_translate if sc.mode == "translate" else run_reshape)(sc, progress=progress, cancel=cancel)
        if run.status == errors.INTERRUPTED:
            raise Cancelled(f"interrupted while running {PAPER_SCENARIOS[key]}")
        runs_[key], marks[key] = run.recording_data(), figure_marks(run)
    return runs_, marks
