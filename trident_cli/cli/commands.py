"""The Typer application: the commands, each a thin layer that checks its options and calls its run, and the
console script ``main``.

The commands only load, call :mod:`trident_cli.app` (its ``*_run`` modules) (through :mod:`trident_cli.cli.drive`,
:mod:`trident_cli.cli.sweeping`, :mod:`trident_cli.cli.paper_figures`), print and exit with the codes of
:mod:`trident_cli.cli.exits`; :mod:`trident_cli.cli.signals` says what Ctrl-C and SIGTERM do, and
:mod:`trident_cli.cli.report` what is printed.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from trident_cli.app import environment
from trident_cli.cli import render, report, signals
from trident_cli.cli.drive import drive
from trident_cli.cli.exits import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK
from trident_cli.cli.options import (
    ConnectOpt,
    CyclesOpt,
    FigureOpt,
    GrpcPortOpt,
    JsonOpt,
    NoRecordOpt,
    OpenOpt,
    OutOpt,
    ScenarioArg,
    ServeOpt,
    SpawnOpt,
    UrlOpt,
    WebPortOpt,
)
from trident_cli.cli.paper_figures import draw_paper_figures
from trident_cli.cli.sweeping import run_sweep_command
from trident_cli.core import errors
from trident_cli.core.meta import __version__

app = typer.Typer(
    name="trident",
    cls=report.Group,
    help="Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: rendering it with rich imports ~0.15 s of modules for a screen of text
)


@app.callback()
def _root() -> None:
    """Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino)."""


@app.command()
def version() -> None:
    """Print the version."""
    typer.echo(__version__)


@app.command()
def schema(sweep_: Annotated[bool, typer.Option("--sweep", help="the schema of sweep files instead")] = False) -> None:
    """Print the JSON Schema of the scenario format, or with --sweep of the sweep format (for editors)."""
    if sweep_:
        from trident_cli.sweep import sweep_schema

        typer.echo(json.dumps(sweep_schema(), indent=2))
        return
    from trident_cli.app.scenario import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))


@app.command()
def analyze(scenario: ScenarioArg = None, json_: JsonOpt = False) -> None:
    """Analyse a scenario: LARC rank, singularity margin, gait, area-rule prediction, equilibria, exact orbit."""

    def body() -> None:
        from trident_cli.app.analyze_run import run_analyze
        from trident_cli.app.load import load

        environment.check("numba")
        rep = run_analyze(load(scenario, "analyze"))
        signals.state.mode = "defer"
        if json_:
            out = {"status": errors.OK, "message": "analysis complete"}
            out.update(rep.as_json())
            report.emit_json(out)
        else:
            render.print_analysis(rep)

    report.guard(json_, body)


@app.command()
def translate(
    scenario: ScenarioArg = None,
    out: OutOpt = None,
    cycles: CyclesOpt = None,
    no_record: NoRecordOpt = False,
    json_: JsonOpt = False,
    open_: OpenOpt = False,
    figure: FigureOpt = None,
    spawn: SpawnOpt = False,
    connect: ConnectOpt = False,
    url: UrlOpt = None,
    serve: ServeOpt = False,
    grpc_port: GrpcPortOpt = 9876,
    web_port: WebPortOpt = 9090,
) -> None:
    """Procedure 1: design a translation gait (or run an explicit one, or reach a goal), simulate, record.

    With --spawn, --connect or --serve the run streams to a Rerun viewer while it goes (the file is still
    written, unless --no-record).
    """
    drive(
        "translate",
        scenario,
        out,
        cycles,
        no_record,
        json_,
        open_,
        figure,
        dict(spawn=spawn, connect=connect, url=url, serve=serve, grpc_port=grpc_port, web_port=web_port),
    )


@app.command()
def reshape(
    scenario: ScenarioArg = None,
    out: OutOpt = None,
    cycles: CyclesOpt = None,
    no_record: NoRecordOpt = False,
    json_: JsonOpt = False,
    open_: OpenOpt = False,
    figure: FigureOpt = None,
    spawn: SpawnOpt = False,
    connect: ConnectOpt = False,
    url: UrlOpt = None,
    serve: ServeOpt = False,
    grpc_port: GrpcPortOpt = 9876,
    web_port: WebPortOpt = 9090,
) -> None:
    """Procedure 2 (or the exact method, or an explicit gait): change the shape with the pose unchanged.

    Procedure 2 splits gait.cycles into an M1 approach of reshape.approach_cycles (default gait.cycles // 6, a
    split tuned on the paper's problem only) and an M2 transfer; it ends with status not_reached (exit 1) when
    its final error exceeds reshape.tolerance. method = "exact" reaches a target exactly. With --spawn,
    --connect or --serve the planning's progress and then the motion stream to a Rerun viewer as they come.
    """
    drive(
        "reshape",
        scenario,
        out,
        cycles,
        no_record,
        json_,
        open_,
        figure,
        dict(spawn=spawn, connect=connect, url=url, serve=serve, grpc_port=grpc_port, web_port=web_port),
    )


@app.command()
def figures(
    out_dir: Annotated[Path, typer.Option("--out-dir", help="folder for fig3 ... fig8")] = Path("figures"),
    format_: Annotated[str, typer.Option("--format", help="png, svg or pdf")] = "png",
    only: Annotated[
        str | None, typer.Option("--only", help="comma-separated subset, e.g. fig3,fig5", show_default=False)
    ] = None,
    json_: JsonOpt = False,
) -> None:
    """Redraw the paper's Figs. 3-8 from the shipped scenarios as publication figures (needs the figures extra)."""
    draw_paper_figures(out_dir, format_, only, json_)


@app.command()
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="sweep file (.toml): a scenario file with a [sweep] table")],
    out: Annotated[
        Path | None, typer.Option("--out", help="the table (default: recordings/<name>.parquet)", show_default=False)
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="a running Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)",
            show_default=False,
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            min=1,
            max=4096,
            help="local worker processes (default: one per core); with --scheduler, wait for this many",
            show_default=False,
        ),
    ] = None,
    resume: Annotated[bool, typer.Option("--resume", help="reuse the finished chunks of an interrupted run")] = False,
    force: Annotated[bool, typer.Option("--force", help="run over 10^9 points, or discard old chunks")] = False,
    json_: JsonOpt = False,
    no_record: Annotated[bool, typer.Option("--no-record", help="do not write the atlas recording")] = False,
    spawn: SpawnOpt = False,
    connect: ConnectOpt = False,
    url: UrlOpt = None,
    serve: ServeOpt = False,
    grpc_port: GrpcPortOpt = 9876,
    web_port: WebPortOpt = 9090,
) -> None:
    """A stability atlas of the gait space: the exact analysis of every point of a sweep, on Dask, to Parquet.

    With --spawn, --connect or --serve the atlas streams to a Rerun viewer as chunks finish (the atlas file is
    still written, unless --no-record).
    """
    live = dict(spawn=spawn, connect=connect, url=url, serve=serve, grpc_port=grpc_port, web_port=web_port)
    run_sweep_command(sweep_file, out, scheduler, workers, resume, force, json_, no_record, live)


def main() -> None:
    """The console script: its standard streams (:mod:`trident_cli.cli.streams`), handlers for SIGINT and SIGTERM,
    a line before a first compilation, then the commands (each checks the environment variables it uses first:
    :mod:`trident_cli.app.environment`)."""
    from trident_cli.cli import streams
    from trident_cli.core import compile_notice

    if streams.install():
        report.err(
            "stdout is closed, so the report has nowhere to go; nothing was run. Redirect it instead (e.g. "
            ">/dev/null to discard the report)."
        )
        sys.exit(EXIT_BAD_INPUT)

    signals.state.install()
    compile_notice.set_hook(lambda line: typer.echo(line, err=True))  # once, before a first compilation
    try:
        app()
    except SystemExit as e:
        # everything is said: a signal from here on must not change the exit code (at shutdown Python puts
        # the default handlers back, and a late SIGINT would end the process as -2)
        signals.ignore_all()
        record = sys.modules.get("trident_cli.viz.viewer")
        if record is not None and record.abandoned():
            # a viewer stream is still blocked inside Rerun, whose exit handler would wait for it for ever:
            # everything was said, so leave now, with the code
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(e.code if isinstance(e.code, int) else EXIT_INTERNAL if e.code else EXIT_OK)
        raise
