"""figures: the paper's Figs. 3-8 redrawn from the shipped scenarios (the figures extra)."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from trident_cli.app import environment
from trident_cli.cli import report, signals
from trident_cli.cli.progress import Progress
from trident_cli.core import errors


def draw_paper_figures(out_dir: Path, format_: str, only: str | None, json_: bool) -> None:
    """Check the format, the figures asked for and every output path; run the scenarios; write; report; exit."""

    def body() -> None:
        from trident_cli.app import paper_figures as PF

        environment.check("numba", "figures", "tmp")
        fmt, picks = _chosen(format_, only)
        targets = _targets(picks, out_dir, fmt)
        prog = Progress(not json_, "figures")
        signals.state.mode = "flag"
        t0 = time.perf_counter()
        try:
            data, marks = PF.paper_figure_runs(picks, progress=prog, cancel=signals.state.cancel)
        finally:
            prog.close()
        signals.state.mode = "defer"
        written = _write(data, marks, out_dir, fmt, picks, targets)
        report.written.extend(str(w) for w in written)
        msg = f"wrote {len(written)} figure(s) to {out_dir} in {time.perf_counter() - t0:.1f} s"
        if not json_:
            for w in written:
                typer.echo(str(w))
        report.finish(errors.OK, msg, json_, {"figures": [str(w) for w in written], "format": fmt})

    report.guard(json_, body)


def _chosen(format_: str, only: str | None) -> tuple[str, list[str]]:
    """The format and the figures asked for (in the paper's order, no duplicates, as they are written), once
    matplotlib is known to be there."""
    from trident_cli.app import paper_figures as PF
    from trident_cli.viz import figures as F

    fmt = format_.lower().lstrip(".")
    if fmt not in F.FORMATS:
        raise errors.InvalidInput(f"--format {format_}: choose one of {', '.join(F.FORMATS)}.")
    picks = [p.strip() for p in only.split(",") if p.strip()] if only else list(PF.PAPER_FIGURES)
    bad = [p for p in picks if p not in PF.PAPER_FIGURES]
    if bad or not picks:
        raise errors.InvalidInput(f"--only {only}: name figures among {', '.join(PF.PAPER_FIGURES)}.")
    try:
        F.require_matplotlib()
    except F.FiguresUnavailable as e:
        raise errors.InvalidInput(str(e)) from None
    return fmt, [p for p in PF.PAPER_FIGURES if p in picks]


def _targets(picks: list[str], out_dir: Path, fmt: str) -> dict:
    """Every figure's path, checked before anything runs (not only the first: a later one may be a directory)."""
    from trident_cli.app import outputs

    return dict(
        zip(
            picks,
            outputs.check_outputs(
                [outputs.Output(Path(out_dir) / f"{p}.{fmt}", "--out-dir", f"figure {p}") for p in picks]
            ),
        )
    )


def _write(data, marks, out_dir: Path, fmt: str, picks: list[str], targets: dict) -> list:
    """Write the figures; one that cannot be written is exit 2, and the message names those that were kept."""
    from trident_cli.app import outputs
    from trident_cli.app import paper_figures as PF
    from trident_cli.viz import figures as F

    try:
        return PF.write_paper_figures(data, out_dir, fmt, picks, marks=marks, targets=targets)
    except F.FigureWriteError as e:
        kept = (
            f" The figure(s) written before it are complete and kept: {', '.join(map(str, e.written))}."
            if e.written
            else " No figure was written."
        )
        raise report.CliFailure(
            errors.INVALID_INPUT,
            f"--out-dir {outputs.shown(out_dir)}: could not write "
            f"{outputs.shown(e.path)} ({e.strerror}); "
            f"nothing of it was left behind.{kept} Free some space or choose "
            "another --out-dir.",
            {"figures": [str(w) for w in e.written], "format": fmt},
        ) from None
