"""What a command tells when it ends: exactly one JSON object on stdout per process (with ``--json``), a
one-paragraph message on stderr unless it is done, and the exit code of its status (:mod:`trident_cli.cli.exits`).

:func:`guard` runs a command's body and turns every anticipated failure into that report; :class:`Group` does
the same for the argument parser's errors, and for a stdout that cannot take the report
(:mod:`trident_cli.cli.streams`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import NoReturn

import typer

try:  # typer >= 0.22 vendors click as typer._click: its exceptions are what the parser raises
    from typer._click import exceptions as _parser_errors
except ImportError:  # pragma: no cover - an older typer on the real click
    from click import exceptions as _parser_errors
from typer.core import TyperGroup

from trident_cli.cli import signals
from trident_cli.cli.exits import EXIT_BAD_INPUT, EXIT_OF_STATUS, EXIT_OK
from trident_cli.cli.streams import EXIT_PIPE_CLOSED, StdoutLost
from trident_cli.core import errors

#: The longest message printed (a message stays one readable paragraph).
MAX_MESSAGE = 2000

_emitted = False  # one JSON object per process, whatever happens
#: The files written so far (named when stdout fails afterwards).
written: list[str] = []


class CliFailure(Exception):
    """A failure to report: a status, a one-paragraph message and an exit code."""

    def __init__(self, status: str, message: str, payload: dict | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.payload = payload or {}


def short(message: str) -> str:
    """The message as one paragraph of at most :data:`MAX_MESSAGE` characters."""
    message = " ".join(str(message).split())
    if len(message) <= MAX_MESSAGE:
        return message
    return message[: MAX_MESSAGE - 60].rstrip() + f" … ({len(message) - MAX_MESSAGE + 60} more characters)"


def claim_json() -> bool:
    """Take the process's one JSON object: True the first time (the caller writes it), False after."""
    global _emitted
    if _emitted:
        return False
    _emitted = True
    return True


def emit_json(obj: dict) -> None:
    """Write ``obj`` as the process's JSON object on stdout (nothing if one was written already)."""
    from trident_cli.app.json_out import write_json

    if not claim_json():
        return
    try:
        write_json(obj, sys.stdout)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader left (e.g. `| head`): nothing more to say on stdout
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces the closed stream for the rest of the run


def err(message: str) -> None:
    """One line on stderr, ``trident: message``."""
    try:
        typer.echo(f"trident: {message}", err=True)
    except OSError:  # stderr itself fails (2>/dev/full): there is nowhere left to tell; the exit code still does
        pass


def _report(status: str, message: str, json_mode: bool, payload: dict | None = None, code: int | None = None) -> int:
    """Print the outcome (JSON on stdout when asked, the message on stderr unless done) and return the exit code."""
    if status not in EXIT_OF_STATUS:  # an unknown status is a bug, and said so
        status, message = errors.ERROR, f"internal error (unknown status {status!r}): {message}"
    message = short(message)
    if code is None:
        code = EXIT_OF_STATUS[status]
    if json_mode:
        base = {"status": status, "message": message}
        base.update(payload or {})
        emit_json(base)
    if code != EXIT_OK:
        err(message)
    return code


def finish(status: str, message: str, json_mode: bool, payload: dict | None = None) -> NoReturn:
    """Report the outcome and exit with its code (an interruption by a signal: that signal's code)."""
    code = None
    if status == errors.INTERRUPTED and signals.state.received is not None:
        code = signals.state.exit_code()
    raise typer.Exit(_report(status, message, json_mode, payload, code))


def guard(json_mode: bool, body: Callable[[], None], failure_payload: dict | None = None) -> None:
    """Run a command body, turning every anticipated failure into a message and an exit code."""
    from trident_cli.app.scenario import ScenarioError
    from trident_cli.model.kinematics import SingularPostureError

    global _emitted
    _emitted = False
    signals.state.mode = "raise"  # nothing of this command is kept yet: a signal stops it at once
    try:
        body()
    except (typer.Exit, StdoutLost):
        raise
    except CliFailure as f:
        payload = dict(failure_payload or {})
        payload.update(f.payload)
        finish(f.status, f.message, json_mode, payload)
    except (ScenarioError, errors.InvalidInput) as e:
        finish(errors.INVALID_INPUT, str(e), json_mode, failure_payload)
    except SingularPostureError as e:
        finish(errors.INVALID_INPUT, f"the initial posture cannot be used: {e}", json_mode, failure_payload)
    except errors.Cancelled as e:
        signals.state.mode = "defer"
        finish(errors.INTERRUPTED, f"{signals.state.what()}: {e}; nothing was written", json_mode, failure_payload)
    except KeyboardInterrupt:
        signals.state.mode = "defer"
        finish(
            errors.INTERRUPTED,
            f"{signals.state.what()} before the run could keep anything: nothing was written",
            json_mode,
            failure_payload,
        )
    except Exception as e:  # noqa: BLE001 - the last line of defence: no traceback for the user
        finish(
            errors.ERROR,
            f"internal error, a bug in trident ({type(e).__name__}: {e}); please report it with the scenario file",
            json_mode,
            failure_payload,
        )
    finally:
        # the command has ended (its report is out, or on its way in the exception): a later signal, e.g. the
        # second of a double Ctrl-C arriving while the process exits, is only counted, never raised where no
        # handler is left to turn it into the documented exit code
        signals.state.mode = "defer"


def _stdout_lost(e: StdoutLost) -> int:
    """stdout cannot take the report (see :mod:`trident_cli.cli.streams`): quietly 141 when its reader left, else
    exit 2 with one line on stderr; the files written so far stay."""
    if e.pipe_closed:
        return EXIT_PIPE_CLOSED
    kept = f"; written and kept: {', '.join(written)}" if written else ""
    err(f"cannot write the report to stdout ({e}){kept}. Send stdout to a file or a pipe that can take it.")
    return EXIT_BAD_INPUT


class Group(TyperGroup):
    """Argument-parser errors follow the same rules as every other error: exit 2, one paragraph, and with
    ``--json`` exactly one JSON object on stdout."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        global _emitted
        _emitted = False
        written.clear()
        argv = list(sys.argv[1:] if args is None else args)
        try:
            code = self._outcome(argv, prog_name, complete_var, **extra)
            if standalone_mode:
                sys.stdout.flush()  # a pipe's last block is written here: its failure is reported like any other
        except StdoutLost as e:  # also while an error above was being reported
            code = _stdout_lost(e)
        if standalone_mode:
            sys.exit(code)
        return code

    def _outcome(self, argv: list[str], prog_name, complete_var, **extra) -> int:
        json_mode = "--json" in argv
        try:
            rv = super().main(args=argv, prog_name=prog_name, complete_var=complete_var, standalone_mode=False, **extra)
            return rv if isinstance(rv, int) else 0
        except _parser_errors.NoArgsIsHelpError as e:
            typer.echo(e.ctx.get_help() if e.ctx is not None else str(e))
            return EXIT_OK
        except _parser_errors.UsageError as e:
            cmd = e.ctx.command_path if e.ctx is not None else "trident"
            return _report(errors.INVALID_INPUT, f"{e.format_message()} (see `{cmd} --help`)", json_mode)
        except (typer.Abort, KeyboardInterrupt):
            return _report(
                errors.INTERRUPTED,
                f"{signals.state.what()}; nothing was written",
                json_mode,
                code=signals.state.exit_code(),
            )
        except _parser_errors.ClickException as e:
            return _report(errors.INVALID_INPUT, e.format_message(), json_mode)
