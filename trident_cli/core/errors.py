"""Statuses and error classes, from one place.

Every run (simulation, control algorithm, application run) ends with one of :data:`STATUSES`; the
command line maps each to its exit code (``trident_cli.cli.exits``).  Library code raises the errors
below; it never installs signal handlers (a caller that wants to stop a run passes a ``cancel``
callable, which the library reads at safe points).
"""

from __future__ import annotations

#: The run met its target and its accuracy.
OK = "ok"
#: The run ended, but its goal or target was not reached (or its accuracy target was not met).
NOT_REACHED = "not_reached"
#: A Case-2 run stopped at a singular posture (everything up to there is kept).
SINGULAR = "singular"
#: Stopped early by the caller (``cancel``), e.g. Ctrl-C or SIGTERM at the command line.
INTERRUPTED = "interrupted"
#: The input cannot be used (file, syntax, validation, a singular start, an unwritable output).
INVALID_INPUT = "invalid_input"
#: The adaptive integrator could not continue (step size underflow on an extreme input).
FAILED = "failed"
#: A bug in trident: an exception nobody anticipated.
ERROR = "error"

STATUSES = (OK, NOT_REACHED, SINGULAR, INTERRUPTED, INVALID_INPUT, FAILED, ERROR)


class TridentError(Exception):
    """Base class of the errors trident raises on purpose (never for a bug)."""


class InvalidInput(TridentError, ValueError):
    """An input that cannot be used; the message is one paragraph naming the input and the fix."""


class DesignError(TridentError, RuntimeError):
    """A per-cycle design could not be made (the loops it needs diverge): too few cycles for the move."""


class Cancelled(TridentError):
    """The caller's ``cancel`` check asked a computation to stop; what was finished is in ``partial``."""

    def __init__(self, message: str = "cancelled", partial=None) -> None:
        super().__init__(message)
        self.partial = partial


def check_cancel(cancel, partial=None) -> None:
    """Raise :class:`Cancelled` when ``cancel`` (a callable or None) says so."""
    if cancel is not None and cancel():
        raise Cancelled(partial=partial)
