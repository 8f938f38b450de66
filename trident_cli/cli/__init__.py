"""The command line: commands, rendering, signals and progress (the only code that talks to the terminal).

``main`` is the console script ``trident``; ``app`` is its Typer application (for ``typer.testing.CliRunner``).
"""

from trident_cli.cli.commands import app, main

__all__ = ["app", "main"]
