"""The console script's standard streams: a stdout that fails cleanly, and text that any encoding takes.

What the command line does when stdout cannot take the report (the codes are in ``trident_cli.cli.exits``):

* **closed by its reader** (a pipe whose reader left, e.g. ``trident analyze | head -1``): the rest of the
  report is dropped quietly and the exit code is 141, 128 + SIGPIPE, what a shell shows for any tool a
  closed pipe stops (``yes | head -1``); it tells "the reader left" apart from every status of the run.
  It is never 1 ("not reached") nor 70 ("a bug").
* **failing** (``>/dev/full``, an I/O error): exit 2 with one line on stderr, naming the files written.
* **closed** (``>&-``): refused before anything runs, exit 2 (the report has nowhere to go; redirect it to
  /dev/null to discard it).  File descriptors 0-2 that are closed are opened on /dev/null first, so that
  no file trident opens (a recording, a table) can take their number and receive what is printed.

Files written before the report stay as they are: a stdout failure only ends the printing.

stdout and stderr whose encoding is not UTF-8 (``PYTHONIOENCODING=ascii``, ``LANG=C`` with ``PYTHONUTF8=0``)
take every character: those they cannot encode are transliterated (Δ -> D, κ -> kappa, ² -> 2, é -> e) or,
failing that, escaped as ``\\uXXXX``.  The JSON of ``--json`` is ASCII already.
"""

from __future__ import annotations

import codecs
import errno
import io
import os
import sys
import unicodedata

#: The exit code when stdout's reader left: 128 + SIGPIPE.
EXIT_PIPE_CLOSED = 141

#: Characters of trident's reports that NFKD does not reduce to ASCII.
_TRANSLIT = {
    "Δ": "D",
    "δ": "d",
    "κ": "kappa",
    "φ": "phi",
    "θ": "theta",
    "ε": "eps",
    "ω": "omega",
    "ρ": "rho",
    "μ": "mu",
    "π": "pi",
    "ξ": "xi",
    "λ": "lambda",
    "σ": "sigma",
    "—": "--",
    "–": "-",
    "…": "...",
    "×": "x",
    "·": "*",
    "≤": "<=",
    "≥": ">=",
    "±": "+/-",
    "→": "->",
    "←": "<-",
    "√": "sqrt",
    "≈": "~",
    "∞": "inf",
    "°": " deg",
    "‘": "'",
    "’": "'",
    "“": '"',
    "”": '"',
    "−": "-",
    "⋯": "...",
}
ERRORS = "trident-ascii"


def _transliterate(err: UnicodeError) -> tuple[str, int]:
    """Codec error handler: a readable ASCII stand-in for what the stream's encoding cannot take."""
    if not isinstance(err, UnicodeEncodeError):
        raise err
    out = []
    for ch in err.object[err.start : err.end]:
        rep = _TRANSLIT.get(ch)
        if rep is None:
            rep = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode("ascii")
        if not rep:
            rep = f"\\u{ord(ch):04x}" if ord(ch) <= 0xFFFF else f"\\U{ord(ch):08x}"
        out.append(rep)
    return "".join(out), err.end


codecs.register_error(ERRORS, _transliterate)


class StdoutLost(Exception):  # noqa: N818 - not an OSError on purpose: no layer may take it for one
    """stdout cannot take the report: its reader left (``pipe_closed``) or writing fails (a full disk, EIO)."""

    def __init__(self, err: OSError) -> None:
        super().__init__(err.strerror or str(err))
        self.err = err

    @property
    def pipe_closed(self) -> bool:
        return self.err.errno in (errno.EPIPE, errno.ECONNRESET)


class _Raw(io.RawIOBase):
    """File descriptor 1 for the stdout text stream: an OSError on writing becomes :class:`StdoutLost` (once;
    what comes after is dropped), whatever text layer writes (``print``, rich, click's own wrapper of
    ``sys.stdout.buffer``)."""

    def __init__(self, fd: int) -> None:
        super().__init__()
        self._fd = fd
        self.lost = False

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._fd

    def isatty(self) -> bool:
        return os.isatty(self._fd)

    def write(self, b) -> int:
        n = len(memoryview(b).cast("B"))
        if self.lost:
            return n
        try:
            return os.write(self._fd, b)
        except OSError as e:
            self.lost = True
            raise StdoutLost(e) from None


def _reopen_closed_fds() -> bool:
    """Open /dev/null on each of file descriptors 0-2 that is closed; returns whether stdout (1) was closed."""
    closed_out = False
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
            closed_out |= fd == 1
    return closed_out


def install() -> bool:
    """Set up sys.stdout and sys.stderr for the console script (see the module docstring); returns whether
    stdout was closed when the program started (the caller refuses to run then)."""
    closed_out = _reopen_closed_fds()
    old = sys.stdout
    if old is not None and old is not sys.__stdout__:
        return closed_out  # the caller redirected stdout in-process (a test, an embedding program): keep theirs
    encoding = getattr(old, "encoding", None) or "utf-8"
    line = bool(getattr(old, "line_buffering", False))
    if old is not None:
        try:
            old.flush()
        except (OSError, ValueError):
            pass
    sys.stdout = io.TextIOWrapper(io.BufferedWriter(_Raw(1)), encoding=encoding, errors=ERRORS, line_buffering=line)
    if sys.stderr is None:
        sys.stderr = open(2, "w", encoding="utf-8", errors=ERRORS, closefd=False)  # noqa: SIM115
    else:
        try:
            sys.stderr.reconfigure(errors=ERRORS)
        except (AttributeError, ValueError):
            pass
    return closed_out
