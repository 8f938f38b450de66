"""The options that several commands share (Typer's ``Annotated`` parameters), the same in each."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

ScenarioArg = Annotated[
    Path | None,
    typer.Argument(
        help="scenario file (.toml); default: the paper's scenario shipped with trident", show_default=False
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="print one JSON object on stdout instead of the report")]
OutOpt = Annotated[
    Path | None, typer.Option("--out", help="recording path (default: recordings/<name>.rrd)", show_default=False)
]
CyclesOpt = Annotated[
    int | None, typer.Option("--cycles", help="override gait.cycles (1 to 1,000,000)", show_default=False)
]
NoRecordOpt = Annotated[bool, typer.Option("--no-record", help="do not write a recording")]
OpenOpt = Annotated[bool, typer.Option("--open", help="open the recording in the Rerun viewer")]
FigureOpt = Annotated[
    Path | None,
    typer.Option(
        "--figure",
        help="also draw the run as a figure (.png, .svg or .pdf; needs the figures extra)",
        show_default=False,
    ),
]
_LIVE = "Live viewing"
SpawnOpt = Annotated[
    bool,
    typer.Option(
        "--spawn",
        rich_help_panel=_LIVE,
        help="start a Rerun viewer (the `rerun` that comes with rerun-sdk) and stream the run to it while it goes",
    ),
]
ConnectOpt = Annotated[
    bool,
    typer.Option(
        "--connect",
        rich_help_panel=_LIVE,
        help="stream the run while it goes to a Rerun viewer that is already running, at --url",
    ),
]
UrlOpt = Annotated[
    str | None,
    typer.Option(
        "--url",
        rich_help_panel=_LIVE,
        show_default=False,
        help="the viewer's address for --connect (default: rerun+http://127.0.0.1:9876/proxy, Rerun's local address)",
    ),
]
ServeOpt = Annotated[
    bool,
    typer.Option(
        "--serve",
        rich_help_panel=_LIVE,
        help="serve a web viewer and stream the run to it (for a machine without a "
        "display); its URL is printed on stderr; it keeps serving after the run "
        "until Ctrl-C",
    ),
]
GrpcPortOpt = Annotated[
    int,
    typer.Option(
        "--grpc-port",
        rich_help_panel=_LIVE,
        min=1,
        max=65535,
        help="port of the viewer that --spawn starts, or of --serve's gRPC server",
    ),
]
WebPortOpt = Annotated[
    int, typer.Option("--web-port", rich_help_panel=_LIVE, min=1, max=65535, help="port of --serve's web viewer")
]
