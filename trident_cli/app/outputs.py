"""The one check every output goes through, before anything runs.

Every command names its outputs (``translate``/``reshape``: ``--out`` and ``--figure``; ``figures``: every
figure under ``--out-dir``; ``sweep``: its table and its atlas recording) and its inputs (the scenario or
sweep file) to :func:`check_outputs`, which refuses, with :class:`~trident_cli.core.errors.InvalidInput` (exit 2,
one paragraph naming the option, the path and the fix):

* a name that is not valid UTF-8 (bytes that Python holds as surrogate escapes): the JSON, the recording
  and the table name their files as text;
* a name too long for the temporary name the file is first written under (``.NAME.<32 hex>.tmp`` next to
  it, then renamed: :data:`TMP_EXTRA` bytes more than the name), or a path too long for the system;
* a directory, a FIFO, a socket or a device where a regular file is wanted (a rename would replace it);
* a folder that is missing and cannot be made, or that takes no new file (read-only, ``/proc``, no
  permission);
* an output that is the same file as an input or as another output, after resolving symlinks (and hard
  links: the same device and inode), or the file stdout is sent to (``> out.rrd``).

An output whose last component is a symlink is followed: the file it points to is what is checked and
replaced (the link stays), so a link to an input is found, and the link is not turned into a file.
Missing folders are made here (as the writers did before: the default ``recordings/``, ``--out-dir``), once
every output passed the other checks, so that a refused command leaves nothing behind.
"""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from trident_cli.core.errors import InvalidInput

#: Bytes a temporary name adds to the file's name: "." + name + "." + 32 hex digits + ".tmp".
TMP_EXTRA = 38
#: Longest shown path in a message (a message stays one readable paragraph).
SHOWN = 120


@dataclass(frozen=True)
class Output:
    """An output the command will write: its path, the option that names it, and what it is."""

    path: Path
    option: str  #: "--out", "--figure", "--out-dir" ...: what the user changes to fix it
    what: str = "output"  #: "recording", "figure", "table", "atlas recording": for the message
    fix: str = ""  #: an extra way out, e.g. "or pass --no-record"


def shown(p: os.PathLike | str) -> str:
    """A path for a message: undecodable bytes and control characters (a newline, ESC) as \\xNN escapes, so
    that the message stays one line and the terminal is not driven by a name; long paths cut."""
    s = os.fsencode(p).decode("utf-8", "backslashreplace")
    s = "".join(c if c.isprintable() else f"\\x{ord(c):02x}" if ord(c) < 256 else f"\\u{ord(c):04x}" for c in s)
    return s if len(s) <= SHOWN else s[: SHOWN - 20] + "…" + s[-19:]


def check_outputs(outputs: Iterable[Output], inputs: Sequence[tuple[str, os.PathLike | str]] = ()) -> list[Path]:
    """Check every output (see the module docstring); return the paths to write, in order (a final symlink
    resolved).  ``inputs``: (what, path) pairs, e.g. ``("the scenario file", path)``."""
    outs = list(outputs)
    paths = [_check_one(o) for o in outs]
    _check_distinct(outs, paths, inputs)
    for o, p in zip(outs, paths):  # only now is anything made: a refused command leaves nothing behind
        _check_folder(o, p)
    return paths


def _check_distinct(outs: list[Output], paths: list[Path], inputs) -> None:
    """No output is an input, and no two outputs are one file."""
    seen: list[tuple[Output, Path]] = []
    for o, p in zip(outs, paths):
        for what, q in inputs:
            if q is not None and _same(p, Path(q)):
                raise InvalidInput(
                    f"{o.option} {shown(o.path)}: is the same file as {what} {shown(q)}; writing the "
                    f"{o.what} there would destroy it. Give another path for {o.option}."
                )
        if _is_stdout(p):
            raise InvalidInput(
                f"{o.option} {shown(o.path)}: is the file stdout is sent to (the shell's > "
                f"{shown(o.path)}); the {o.what} would replace the report, or the report the "
                f"{o.what}. Send stdout elsewhere, or give another path for {o.option}."
            )
        for o2, p2 in seen:
            if _same(p, p2):
                raise InvalidInput(
                    f"{o.option} {shown(o.path)}: is the same file as {o2.option} {shown(o2.path)}; "
                    f"the {o.what} would overwrite the {o2.what}. Give the two different paths."
                )
        seen.append((o, p))


def sweep_outputs(table: Path, source, record: bool) -> tuple[Path, Path | None]:
    """A sweep's table and, with ``record``, its atlas recording (the table's name with .rrd), checked against the
    sweep file ``source`` and each other; a symlinked table is followed first (its atlas goes next to the file
    it points to).  Returns (table, atlas or None)."""
    if Path(table).suffix != ".parquet":
        raise InvalidInput(f"--out {shown(table)}: the table is a Parquet file; give a path ending in .parquet.")
    inputs = [("the sweep file", source)]
    table = check_outputs([Output(table, "--out", "table")], inputs)[0]
    if not record:
        return table, None
    atlas = Output(
        table.with_suffix(".rrd"), "--out", "atlas recording (the table's name with .rrd)", "Or pass --no-record."
    )
    return table, check_outputs([Output(table, "--out", "table"), atlas], inputs)[1]


def check_output(out: Output) -> Path:
    """One output alone (no comparison with inputs or other outputs)."""
    return check_outputs([out])[0]


def _same(a: Path, b: Path) -> bool:
    """Whether two paths name one file: the same path after resolving symlinks, or the same inode."""
    try:
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        sa, sb = os.stat(a), os.stat(b)
    except (OSError, ValueError):
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def _is_stdout(p: Path) -> bool:
    """Whether ``p`` is the regular file that file descriptor 1 writes to."""
    try:
        out, st = os.fstat(1), os.stat(p)
    except (OSError, ValueError):
        return False
    return stat.S_ISREG(out.st_mode) and (out.st_dev, out.st_ino) == (st.st_dev, st.st_ino)


def _fail(o: Output, p: Path, why: str, fix: str) -> InvalidInput:
    link = f" (a link to {shown(p)})" if Path(o.path) != p else ""
    return InvalidInput(f"{o.option} {shown(o.path)}{link}: {why}. {fix}" + (f" {o.fix}" if o.fix else ""))


def _check_one(o: Output) -> Path:
    p = Path(o.path)
    if "\x00" in str(p):  # no file system takes it (a library caller's path: argv cannot hold one)
        raise _fail(o, p, "the name holds a NUL byte", "Give a name without one.")
    try:
        str(p).encode("utf-8")
    except UnicodeEncodeError:
        raise _fail(
            o, p, "the name is not valid UTF-8 (the bytes shown as \\xNN)", f"Give a UTF-8 name for the {o.what}."
        ) from None
    try:
        if p.is_symlink():  # follow a link: replace the file it points to, not the link
            p = Path(os.path.realpath(p))
    except OSError:
        pass
    _check_length(o, p)
    _check_kind(o, p)
    return p


def _name_max(folder: Path) -> tuple[int, int]:
    """NAME_MAX and PATH_MAX of the nearest existing ancestor of ``folder`` (it may not exist yet)."""
    while True:
        try:
            if folder.exists() or folder == folder.parent:
                break
        except OSError:
            pass
        folder = folder.parent
    out = []
    for name, default in (("PC_NAME_MAX", 255), ("PC_PATH_MAX", 4096)):
        try:
            out.append(os.pathconf(folder, name))
        except (OSError, ValueError, AttributeError):
            out.append(default)
    return out[0], out[1]


def _check_length(o: Output, p: Path) -> None:
    name_max, path_max = _name_max(p.parent)
    n = len(os.fsencode(p.name))
    if n + TMP_EXTRA > name_max:
        raise _fail(
            o,
            p,
            f"the file name is {n} bytes long; with the temporary name trident writes first (and "
            f"then renames) it must stay within {name_max - TMP_EXTRA} bytes on this file system",
            "Choose a shorter name.",
        )
    full = len(os.fsencode(os.path.abspath(p))) + TMP_EXTRA
    if full >= path_max:
        raise _fail(
            o,
            p,
            f"the path is {full - TMP_EXTRA} bytes long, too long for this system ({path_max} bytes "
            "with the temporary name)",
            "Choose a shorter path.",
        )


def _check_kind(o: Output, p: Path) -> None:
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return
    except NotADirectoryError:
        raise _fail(
            o,
            p,
            "cannot write there: a part of its folder path is a file, not a folder",
            "Give a path in an existing folder (or one trident can make).",
        ) from None
    except OSError as e:
        raise _fail(o, p, f"cannot be used ({e.strerror or e})", "Choose another path.") from None
    if stat.S_ISDIR(st.st_mode):
        raise _fail(o, p, "is a directory", f"Give a file path for the {o.what}, or move the directory away.")
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a FIFO (named pipe)"
            if stat.S_ISFIFO(st.st_mode)
            else "a socket"
            if stat.S_ISSOCK(st.st_mode)
            else "a device"
        )
        raise _fail(
            o,
            p,
            f"exists and is {kind}, not a regular file; trident writes a new file and renames it "
            "into place, which would replace it",
            "Give a new path or a regular file.",
        )


def _check_folder(o: Output, p: Path) -> None:
    folder = p.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise _fail(
            o, p, f"cannot write there: the folder {shown(folder)} is a file, not a folder", "Give a path in a folder."
        ) from None
    except OSError as e:
        raise _fail(
            o,
            p,
            f"cannot write there: the folder {shown(folder)} does not exist and cannot be made ({e.strerror or e})",
            "Make it first, or choose another folder.",
        ) from None
    probe = folder / f".{p.name[:100]}.probe-{os.getpid()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        verb = "replaced" if p.exists() else "written"
        # a folder that exists but answers "No such file" to a new name (/proc/self) refuses new files: say so
        why = "its file system refuses new files" if e.errno == errno.ENOENT else (e.strerror or str(e))
        raise _fail(
            o,
            p,
            f"cannot be {verb}: the folder {shown(folder)} takes no new file ({why}), and trident "
            "writes a new file there first and renames it into place",
            "Choose a path in a writable folder.",
        ) from None
