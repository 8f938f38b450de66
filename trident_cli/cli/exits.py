"""The exit codes, the same for every command, and the one each status of a run ends with.

0 done; 1 ran, but the goal or target was not reached within ``gait.cycles`` (or Procedure 2 ended beyond
``reshape.tolerance``); 2 bad input (file, syntax, validation, command-line arguments, a posture singular at
the start, an unwritable output, a bad environment variable, a stdout that is closed or fails); 3 stopped early
at a singular posture; 130 interrupted (Ctrl-C), 143 terminated (SIGTERM); 141 stdout's reader left (a closed
pipe, 128 + SIGPIPE, :data:`trident_cli.cli.streams.EXIT_PIPE_CLOSED`: the rest of the report is dropped
quietly, files written stay); 70 a bug.
"""

from __future__ import annotations

from trident_cli.core import errors

EXIT_OK, EXIT_NOT_REACHED, EXIT_BAD_INPUT, EXIT_SINGULAR, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: SIGTERM: 128 + 15, as a shell reports it.
EXIT_TERMINATED = 143
#: A bug in trident (an exception nobody anticipated): EX_SOFTWARE of sysexits.h.
EXIT_INTERNAL = 70
#: The exit code of each status of :mod:`trident_cli.core.errors`.
EXIT_OF_STATUS = {
    errors.OK: EXIT_OK,
    errors.NOT_REACHED: EXIT_NOT_REACHED,
    errors.SINGULAR: EXIT_SINGULAR,
    errors.INTERRUPTED: EXIT_INTERRUPTED,
    errors.INVALID_INPUT: EXIT_BAD_INPUT,
    errors.FAILED: EXIT_NOT_REACHED,
    errors.ERROR: EXIT_INTERNAL,
}
