"""The paper's figure set: which shipped scenario makes each run, which runs each of Figs. 3-8 is drawn from,
and :func:`write_paper_figures`, which draws them (with :mod:`trident_cli.viz.figures`) and writes them.

Which runs make the paper's figures is the application's business (:func:`paper_figure_runs` runs them, with
:func:`figure_marks`); the drawing functions take any run.

What each paper figure is drawn from (the keys of ``runs`` in :func:`write_paper_figures`; the caller runs
the shipped scenarios of ``scenarios/``, see :data:`PAPER_SCENARIOS` and :data:`FIGURE_RUNS`):

=======  ==========================================  ==========================================================
figure   runs (required; optional)                   marks used (``Marks``, keyed like ``runs``)
=======  ==========================================  ==========================================================
fig3     ``fig3``; ``fig3_literal`` (right column)   ``equilibrium`` (phi_.2*, eq. (25)); ``exact_hinge``
                                                     (default ``data.hinge_fixed_point``)
fig4     ``fig4``, else ``fig3``                     --
fig5     ``fig5``                                    ``reference`` (default -pi, the folded hinge)
fig6     ``fig6_paper``; ``fig6_exact`` (beside)     ``hinge_vicinity`` (phi_.2^#, eq. (30)), ``target``
fig7     ``fig6_paper``; ``fig6_exact`` (beside)     ``target`` (phi^ref, eq. (27))
fig8     ``fig8``, else ``fig6_paper``               ``target`` (dashed outline in the final posture)
=======  ==========================================  ==========================================================
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from trident_cli.app.load import load
from trident_cli.app.reshape_run import run_reshape
from trident_cli.app.results import Cancel, Progress, RunResult, TranslateRun
from trident_cli.app.translate_run import run_translate
from trident_cli.core import errors
from trident_cli.core.errors import Cancelled
from trident_cli.viz.figures import (
    PNG_DPI,
    FigureWriteError,
    Marks,
    TranslationColumn,
    check_format,
    draw_hinges,
    draw_postures,
    draw_reshape,
    draw_top_view,
    draw_translation_columns,
    require_matplotlib,
    save_figure,
)

if TYPE_CHECKING:  # pragma: no cover - only for the annotations
    from matplotlib.figure import Figure

    from trident_cli.viz.trace import RecordingData

#: The paper's figures, in order.
PAPER_FIGURES = ("fig3", "fig4", "fig5", "fig6", "fig7", "fig8")
#: The shipped scenario (in ``scenarios/``) whose run each key of ``runs`` holds.
PAPER_SCENARIOS = {
    "fig3": "paper_fig3_translation.toml",  # the paper's gait, centred on the initial posture (lead-in)
    "fig3_literal": "paper_fig3_literal.toml",  # the same gait as printed, not centred
    "fig5": "paper_fig5_hinge_convergence.toml",
    "fig6_paper": "paper_fig6_8_reshape.toml",  # Procedure 2 (phases "M1 approach", "M2 transfer")
    "fig6_exact": "reshape_exact.toml",
}
#: figure -> (keys it needs, keys it uses when present).  ``"fig4|fig3"`` means ``fig4``, else ``fig3``.
FIGURE_RUNS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fig3": (("fig3",), ("fig3_literal",)),
    "fig4": (("fig4|fig3",), ()),
    "fig5": (("fig5",), ()),
    "fig6": (("fig6_paper",), ("fig6_exact",)),
    "fig7": (("fig6_paper",), ("fig6_exact",)),
    "fig8": (("fig8|fig6_paper",), ()),
}


def write_paper_figures(
    runs: Mapping[str, RecordingData],
    out_dir: str | os.PathLike,
    fmt: str = "png",
    only: Iterable[str] | None = None,
    *,
    marks: Mapping[str, Marks | Mapping[str, Any]] | None = None,
    dpi: int = PNG_DPI,
    targets: Mapping[str, str | os.PathLike] | None = None,
) -> list[Path]:
    """Draw the paper's Figs. 3-8 from ``runs`` and write ``<out_dir>/fig3.<fmt>`` ... ``fig8.<fmt>``.

    ``runs`` maps keys to runs (see the module docstring, :data:`FIGURE_RUNS` and :data:`PAPER_SCENARIOS`):
    ``fig3`` (the centred translation), ``fig3_literal`` (as printed), ``fig5``, ``fig6_paper`` (Procedure 2),
    ``fig6_exact`` (the exact reshape), optionally ``fig4``/``fig8`` to draw those from other runs.
    ``marks`` maps the same keys to :class:`~trident_cli.viz.figures.Marks` (or dicts of its fields):
    ``fig3``/``fig3_literal``: ``equilibrium`` (phi_.2*), ``exact_hinge``; ``fig6_paper``: ``target``,
    ``hinge_vicinity``; ``fig6_exact``: ``target``; ``fig5``: ``reference`` (default -pi).  ``only``: a subset
    of :data:`PAPER_FIGURES` (or a comma-separated string).  ``targets`` maps a figure to the path to write
    instead of ``<out_dir>/<name>.<fmt>`` (e.g. the file a symlink there points to).  Everything is checked
    before anything is drawn; returns the written paths in figure order.  Each figure is written atomically
    (:func:`~trident_cli.viz.figures.save_figure`); a figure that cannot be written raises
    :class:`~trident_cli.viz.figures.FigureWriteError`, which names the figures written before it.
    """
    f = check_format(fmt)
    require_matplotlib()  # fail before anything is made when the extra is missing
    want = _wanted(only)
    _check_runs(runs, want)
    mk = {k: Marks.of(v) for k, v in (marks or {}).items()}
    out_dir = Path(out_dir)
    written: list[Path] = []
    for name in want:
        fig = _draw(name, runs, mk)
        target = Path((targets or {}).get(name, out_dir / f"{name}.{f}"))
        try:
            written.append(save_figure(fig, target, f, dpi=dpi))
        except OSError as e:
            raise FigureWriteError(target, e, written) from None
    return written


def _wanted(only: Iterable[str] | str | None) -> list[str]:
    """The figures asked for, checked, in paper order without duplicates (all by default)."""
    if isinstance(only, str):
        only = only.split(",")  # "fig3,fig5", as --only takes it
    want = list(PAPER_FIGURES) if only is None else [str(s).strip() for s in only]
    unknown = [s for s in want if s not in PAPER_FIGURES]
    if unknown or not want:
        raise ValueError(
            f"unknown figure(s) {unknown}; choose from {', '.join(PAPER_FIGURES)}"
            if unknown
            else f"no figures requested; choose from {', '.join(PAPER_FIGURES)}"
        )
    return [s for s in PAPER_FIGURES if s in want]


def _pick(runs: Mapping[str, RecordingData], spec: str) -> RecordingData | None:
    """The run of ``spec``: ``"fig4|fig3"`` is ``fig4``, else ``fig3``; None if there is neither."""
    for key in spec.split("|"):
        if runs.get(key) is not None:
            return runs[key]
    return None


def _check_runs(runs: Mapping[str, RecordingData], want: list[str]) -> None:
    """Every run the figures of ``want`` need is there; else a ValueError naming each with its scenario."""
    missing = [(fig, spec) for fig in want for spec in FIGURE_RUNS[fig][0] if _pick(runs, spec) is None]
    if missing:
        raise ValueError(
            "missing runs: "
            + "; ".join(
                f"{fig} needs {' or '.join(repr(k) for k in spec.split('|'))} (scenario "
                f"{PAPER_SCENARIOS.get(spec.split('|')[-1], '?')})"
                for fig, spec in missing
            )
        )


def _draw(name: str, runs: Mapping[str, RecordingData], mk: Mapping[str, Marks]) -> Figure:
    """The paper's figure ``name`` from its runs and their marks."""

    def m(key: str) -> Marks:
        return mk.get(key, Marks())

    if name == "fig3":
        cols = [_column(runs["fig3"], m("fig3"), "centred on the initial posture")]
        if runs.get("fig3_literal") is not None:
            cols.append(_column(runs["fig3_literal"], m("fig3_literal"), "as printed (not centred)"))
        return draw_translation_columns(cols, suptitle="Fig. 3: translation, time responses")
    if name == "fig4":
        return draw_top_view(_pick(runs, "fig4|fig3"), title="Fig. 4: translation seen from above")
    if name == "fig5":
        ref = m("fig5").reference
        return draw_hinges(
            runs["fig5"],
            reference=-np.pi if ref is None else ref,
            reference_label=r"$-\pi$ (folded)" if ref is None else None,
            title=r"Fig. 5: hinge joint angles under $\kappa_{12} = 0.5$",
        )
    if name in ("fig6", "fig7"):
        p = m("fig6_paper")
        step = "Step 3 (approach, $M_1$)" if name == "fig6" else "Step 4 (transfer, $M_2$)"
        return draw_reshape(
            runs["fig6_paper"],
            runs.get("fig6_exact"),
            phase=0 if name == "fig6" else 1,
            target=p.target,
            hinge_vicinity=p.hinge_vicinity if name == "fig6" else None,
            exact_target=m("fig6_exact").target,
            title=f"Fig. {name[-1]}: shape control, Procedure 2 {step}, exact reshape beside",
        )
    key = "fig8" if runs.get("fig8") is not None else "fig6_paper"  # fig8
    return draw_postures(
        _pick(runs, "fig8|fig6_paper"), target=m(key).target, title="Fig. 8: shape control, initial and final posture"
    )


def _column(data: RecordingData, marks: Marks, title: str) -> TranslationColumn:
    """A column of Fig. 3: a run with its first-order equilibrium and exact orbit marked."""
    return TranslationColumn(data=data, equilibrium=marks.equilibrium, exact_hinge=marks.exact_hinge, title=title)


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
