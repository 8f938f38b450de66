"""The command line: commands, rendering, signals and progress (the only code that talks to the terminal).

``main`` is the console script ``trident``; ``app`` is its Typer application (for ``typer.testing.CliRunner``).
The modules, from the top down: ``commands`` (the Typer application, thin commands, ``main``); ``drive``
(translate, reshape), ``sweeping`` (sweep), ``paper_figures`` (figures); ``viewer`` (live streams, --open);
``report`` (one JSON object, the message, the exit code), ``render`` (rich tables), ``progress``, ``options``;
``signals``; ``exits`` (the exit codes) and ``streams`` (stdout and stderr).
"""

from trident_cli.cli import signals

signals.install_early()  # first: a signal during the imports below (~0.1 s) leaves at once, without a traceback

from trident_cli.cli.commands import app, main  # noqa: E402

__all__ = ["app", "main"]
