"""SIGINT and SIGTERM, from the first moment of the console script to its last.

While the program starts, a signal leaves at once (nothing ran).  During a run the first Ctrl-C or SIGTERM
asks the run to stop at its next safe point (it keeps and records what it has), a second one stops at once;
while the results are written and printed signals are held back, so the report is never cut in half and
always tells what was written; after the report they are ignored.  Only the standard library is imported
here: :func:`install_early` runs before the rest of the command line is imported.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable

from trident_cli.cli.exits import EXIT_INTERRUPTED, EXIT_TERMINATED

SIGNAL_EXIT = {signal.SIGINT: EXIT_INTERRUPTED, signal.SIGTERM: EXIT_TERMINATED}
SIGNAL_NAME = {signal.SIGINT: "interrupted (Ctrl-C)", signal.SIGTERM: "terminated (SIGTERM)"}


def _early_signal(signum, frame) -> None:  # pragma: no cover - exercised by a subprocess test
    """A signal while the program is still starting: nothing ran or was written, so leave at once."""
    if "--json" in sys.argv[1:]:
        os.write(
            1,
            b'{"status": "interrupted", "message": "'
            + SIGNAL_NAME[signum].encode()
            + b' while starting; nothing was run or written"}\n',
        )
    os.write(2, b"trident: " + SIGNAL_NAME[signum].encode() + b" while starting; nothing was run or written\n")
    os._exit(SIGNAL_EXIT[signum])


def install_early() -> None:
    """Launched as the console script, leave at once on a signal: the imports of the command line take ~0.1 s,
    and a Ctrl-C then must not print a traceback."""
    if os.path.basename(sys.argv[0]) in ("trident", "trident.exe", "trident-script.py"):
        for sig in SIGNAL_EXIT:
            signal.signal(sig, _early_signal)


def ignore_all() -> None:
    """Ignore SIGINT and SIGTERM from here on (everything is said, or is being said by a hard stop)."""
    for sig in SIGNAL_EXIT:
        signal.signal(sig, signal.SIG_IGN)


class Signals:
    """SIGINT and SIGTERM while a command runs.

    ``mode``: "raise" (nothing to keep: stop at once), "flag" (a run that reads :meth:`cancel` at safe
    points: the first signal asks it to stop, a second stops at once), "defer" (results are being written
    or printed: only note it).
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self.count = 0  #: signals received (a served viewer waits for the next one)
        self.late = 0  #: signals received while results were written: they cut a blocked wait short
        self.mode = "raise"
        self.installed = False
        #: In "flag" mode, called on the second signal instead of raising (a sweep while Dask works in this
        #: process, where an exception could interrupt Dask mid-call): it reports and leaves the process.
        self.hard_stop: Callable[[], None] | None = None

    def install(self) -> None:
        """Handle SIGINT and SIGTERM here (from the main thread only: Python allows no other)."""
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in SIGNAL_EXIT:
                signal.signal(sig, self._handle)
            self.installed = True

    def _handle(self, signum, frame) -> None:
        """The handler: count the signal, keep the first, then act by :attr:`mode`."""
        self.count += 1
        first = self.received is None
        if first:
            self.received = signum
        if self.mode == "defer":
            self.late += 1
        if self.mode == "defer" or (self.mode == "flag" and first):
            return
        if self.mode == "flag" and self.hard_stop is not None:
            self.hard_stop()  # it leaves the process, or holds the stop for a moment when leaving is unsafe
            return
        raise KeyboardInterrupt

    def cancel(self) -> bool:
        """What a run reads at its safe points: whether a signal asked it to stop."""
        return self.received is not None

    def exit_code(self) -> int:
        """The exit code of the first signal received (130 for Ctrl-C when none was)."""
        return SIGNAL_EXIT.get(self.received, EXIT_INTERRUPTED)

    def what(self) -> str:
        """The first signal received, in words for a message."""
        return SIGNAL_NAME.get(self.received, SIGNAL_NAME[signal.SIGINT])


#: The process's signals (one process, one set of handlers).
state = Signals()


def kill_local_workers() -> None:
    """SIGKILL the local cluster's worker processes.  Left to die with this process, they would first see the
    scheduler go and log a traceback on the stderr they share; a part one was writing is a temporary file,
    which the next run removes."""
    import multiprocessing

    for child in multiprocessing.active_children():
        with contextlib.suppress(OSError):
            os.kill(child.pid, signal.SIGKILL)


def unlink_semaphores() -> None:
    """What a normal exit runs first (multiprocessing's finalizers of priority >= 0): the semaphores of the local
    cluster's process handles unlinked, or multiprocessing's resource tracker warns about them on stderr."""
    from multiprocessing import util

    util._run_finalizers(0)
