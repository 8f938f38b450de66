"""Everything that talks to the terminal: the Typer commands, progress, JSON output and exit codes."""

from __future__ import annotations

import typer

from . import __version__

app = typer.Typer(
    name="trident",
    help="Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Model, analyse and drive the double-linked trident snake robot (Ishikawa & Fujino)."""


@app.command()
def version() -> None:
    """Print the version."""
    typer.echo(__version__)


def main() -> None:
    app()
