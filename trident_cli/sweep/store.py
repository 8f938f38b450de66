"""The part store ``<out>.parts/``: one Parquet file per finished chunk, a manifest, resume, and the assembly of
the final table; every file written under a temporary name, flushed to disk, and renamed."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import stat
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from trident_cli.app.scenario import ScenarioError
from trident_cli.core.meta import __version__
from trident_cli.sweep.lock import _LOCK_FILE, PartsLock
from trident_cli.sweep.schema import STATUS_NAMES
from trident_cli.sweep.spec import SweepSpec

#: The file in the parts folder by which a worker recognises the caller's file system.
_TOKEN_FILE = ".token"


def _shares_parts(folder: str, token: str) -> bool:
    try:
        with _open_regular(Path(folder) / _TOKEN_FILE) as f:  # never a FIFO's read, which would wait
            return f.read(64).decode() == token
    except (OSError, UnicodeDecodeError):
        return False


def parts_dir(out: Path) -> Path:
    return Path(str(out) + ".parts")


def _part_path(parts: Path, i: int) -> Path:
    return parts / f"chunk-{i:07d}.parquet"


#: The names the sweep writes into the parts folder: only these are ever read or removed there (a file put
#: there by hand is left alone).  Temporary names end in a 32-digit hex token.
_OWN_NAMES = re.compile(
    r"(chunk-[0-9]{7,}\.parquet|manifest\.json|\.token|\.lock"
    r"|\.(chunk-[0-9]{7,}\.parquet|manifest|token)\.[0-9a-f]{32}\.tmp)"
)
_CHUNK_NAME = re.compile(r"chunk-([0-9]{7,})\.parquet")


#: A manifest is a few hundred bytes: a larger one is not the sweep's.
_MAX_MANIFEST_BYTES = 1 << 16


class NotRegular(OSError):
    """A name in the parts folder that is not a regular file (a FIFO, socket, device, folder or symlink)."""


def _kind(st: os.stat_result) -> str:
    m = st.st_mode
    for test, name in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISCHR, "a device"),
        (stat.S_ISBLK, "a device"),
    ):
        if test(m):
            return name
    return "not a regular file"


def _open_regular(path: Path):
    """``path`` opened for reading as a binary file object, only if it is a regular file.

    Opened with O_NONBLOCK and O_NOFOLLOW and checked with fstat, so that a FIFO (whose open or read would
    wait for a writer that never comes), a device or a symlink is refused, never read: :class:`NotRegular`."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as e:
        if e.errno == errno.ELOOP:  # O_NOFOLLOW met a symlink
            raise NotRegular(e.errno, "a symbolic link", str(path)) from None
        raise
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise NotRegular(errno.EINVAL, _kind(st), str(path))
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def _remove_own(path: Path) -> None:
    """Remove one of the sweep's names, whatever is there (a folder put under a part's name too)."""
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    except FileNotFoundError:
        pass


@contextlib.contextmanager
def atomic_write(path: Path, stem: str | None = None, *, replace_folder: bool = False) -> Iterator[Path]:
    """Write ``path`` atomically: the block writes the temporary file it is given (``.<stem>.<32 hex>.tmp`` next
    to ``path``; ``stem``: the file's name), which is then flushed to disk (a full disk may only say so here,
    with delayed allocation) and renamed over whatever is at ``path`` (a FIFO there is replaced, never opened;
    with ``replace_folder``, a folder there, one of the sweep's own names, is removed first).  On any failure
    or interruption the temporary file is removed and ``path`` is left as it was."""
    tmp = path.with_name(f".{stem or path.name}.{uuid.uuid4().hex}.tmp")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if replace_folder and path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_small(path: Path, text: str) -> None:
    """A small file of the parts folder (the manifest, the token), written atomically."""
    with atomic_write(path, path.name.lstrip(".").removesuffix(".json"), replace_folder=True) as tmp:
        tmp.write_text(text)


def _atomic_write_table(table, path: Path) -> None:
    """A part, written atomically.  Without dictionaries and column statistics: a part is read once, whole, by
    the assembly, and they cost a third of its writing time.  With page checksums: a part damaged on disk is
    found when it is read (:func:`_check_part`), not assembled."""
    import pyarrow.parquet as pq

    with atomic_write(path, replace_folder=True) as tmp:
        pq.write_table(table, tmp, use_dictionary=False, write_statistics=False, write_page_checksum=True)


def _read_part(path: Path):
    """A whole part file (one file: without the dataset layer of ``pq.read_table``, which costs as much again),
    its page checksums verified; only a regular file is opened."""
    import pyarrow.parquet as pq

    with _open_regular(path) as fh, pq.ParquetFile(fh, page_checksum_verification=True) as f:
        return f.read()


def _part_metadata(spec: SweepSpec, i: int) -> dict[bytes, bytes]:
    """A part's metadata: the sweep's (its text's SHA-256, the version), and which chunk it is (its point range),
    so that a part renamed, swapped or copied under another chunk's name proves itself wrong."""
    start, stop = spec.chunk_range(i)
    return {**spec.metadata(), b"trident.chunk": str(i).encode(), b"trident.points": f"{start}:{stop}".encode()}


def _check_part(spec: SweepSpec, i: int, path: Path) -> str | None:
    """Why the file at ``path`` is not chunk ``i`` of this sweep, or None: its footer's metadata and row count
    are compared with the chunk's first (a foreign file is not read further), then it is read whole (page
    checksums verified) and its columns, point indices and swept values are compared."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    start, stop = spec.chunk_range(i)
    try:
        with _open_regular(path) as fh, pq.ParquetFile(fh, page_checksum_verification=True) as f:
            why = _check_part_footer(spec, start, stop, f.metadata)
            if why is not None:
                return why
            t = f.read()
    except NotRegular as e:
        return f"it is {e.strerror}"
    except (OSError, ValueError, EOFError, pa.ArrowException) as e:
        return f"it cannot be read ({' '.join(str(e).split())[:160]})"
    if not t.schema.equals(spec.schema(), check_metadata=False):
        return "its columns are not the sweep's"
    if t.num_rows != stop - start or not np.array_equal(t.column("point").to_numpy(), np.arange(start, stop)):
        return f"its point column is not {start} to {stop - 1}"
    values = np.concatenate(spec.swept_values(start, stop), axis=1) if spec.params else np.zeros((stop - start, 0))
    for j, c in enumerate(spec.swept_columns):
        if not np.array_equal(t.column(c).to_numpy(zero_copy_only=False), values[:, j]):
            return f"its {c} values are not the chunk's"
    return None


def _check_part_footer(spec: SweepSpec, start: int, stop: int, md) -> str | None:
    """Why a part's footer (:class:`pyarrow.parquet.FileMetaData`) is not that of points start..stop-1 of this sweep."""
    meta = md.metadata or {}
    if meta.get(b"trident.sweep_sha256") != spec.hash.encode():
        return "it belongs to another sweep file (its SHA-256 differs)"
    if meta.get(b"trident.version") != __version__.encode():
        return "it was computed by another trident version"
    if meta.get(b"trident.points") != f"{start}:{stop}".encode():
        return f"it holds points {meta.get(b'trident.points', b'?').decode(errors='replace')}, not {start}:{stop}"
    if md.num_rows != stop - start:
        return f"it has {md.num_rows} rows, not {stop - start}"
    return None


def _manifest(spec: SweepSpec) -> dict:
    return {
        "sweep_sha256": spec.hash,
        "trident_version": __version__,
        "points": spec.n_points,
        "chunk": spec.chunk,
        "chunks": spec.n_chunks,
        "source": spec.source,
    }


def _chunk_files(parts: Path) -> dict[int, Path]:
    """The names of parts in the folder (whatever they are), by chunk index."""
    out = {}
    for p in parts.iterdir():
        m = _CHUNK_NAME.fullmatch(p.name)
        if m:
            out[int(m.group(1))] = p
    return out


def _read_manifest(spec: SweepSpec, parts: Path) -> dict | None:
    """The manifest of an earlier run (a JSON object), or None when there is none or it cannot be used."""
    try:
        with _open_regular(parts / "manifest.json") as f:
            man = json.loads(f.read(_MAX_MANIFEST_BYTES + 1)[:_MAX_MANIFEST_BYTES].decode("utf-8"))
    except (OSError, ValueError):
        return None
    return man if isinstance(man, dict) else None


def _prepare_parts(spec: SweepSpec, parts: Path, resume: bool, force: bool) -> tuple[dict[int, Path], list[str]]:
    """Make the (locked) parts folder ready; returns the reusable parts (chunk index -> path) and, for the
    report, why each part that failed a check is computed again.  Only the sweep's own names are touched."""
    found = _chunk_files(parts)
    if not resume:
        if found and not force:  # nothing finished (stopped before its first chunk): nothing to keep
            raise ScenarioError(
                f"{spec.source}: {parts} holds {len(found)} finished chunk(s) of an earlier run; pass "
                "--resume to reuse them and compute only the rest, or --force to discard them and "
                "start again."
            )
        _clear_parts(parts, keep_lock=True)
        found = {}
    if found:
        man = _read_manifest(spec, parts)
        if man is None:
            raise ScenarioError(
                f"{spec.source}: {parts} has no readable manifest.json (a JSON object, as the sweep "
                "writes it), so its parts cannot be checked against the sweep file; remove the folder "
                "(or pass --force) to start again."
            )
        if man.get("sweep_sha256") != spec.hash:
            raise ScenarioError(
                f"{spec.source}: cannot resume: the sweep file changed since the parts in {parts} "
                "were computed (its SHA-256 differs). Restore the file, or pass --force to discard "
                "the parts and start again."
            )
        if man.get("trident_version") != __version__:
            raise ScenarioError(
                f"{spec.source}: cannot resume: the parts in {parts} were computed by trident "
                f"{man.get('trident_version')}, this is {__version__}. Pass --force to start again."
            )
    for p in parts.iterdir():  # the temporary files of a run that stopped
        if p.name.endswith(".tmp") and _OWN_NAMES.fullmatch(p.name):
            _remove_own(p)
    reuse: dict[int, Path] = {}
    rejected: list[str] = []
    for i, p in sorted(found.items()):
        why = _check_part(spec, i, p) if 0 <= i < spec.n_chunks else "there is no such chunk"
        if why is None:
            reuse[i] = p
        else:
            rejected.append(f"{p.name} ({why})")
            _remove_own(p)
    _write_small(parts / "manifest.json", json.dumps(_manifest(spec), indent=1))
    return reuse, rejected


def _clear_parts(parts: Path, keep_lock: bool = False) -> None:
    """Remove the sweep's own files from the parts folder (never a file put there by hand)."""
    for p in list(parts.iterdir()):
        if _OWN_NAMES.fullmatch(p.name) and not (keep_lock and p.name == _LOCK_FILE):
            _remove_own(p)


def _remove_parts(parts: Path) -> list[str]:
    """After a finished sweep: the sweep's files, then the folder if nothing else is in it (through a symlinked
    folder: its target, then the link).  Returns the names of the files it holds that the sweep did not write."""
    _clear_parts(parts)
    others = sorted(p.name for p in parts.iterdir())
    if others:
        return others
    target = parts.resolve() if parts.is_symlink() else parts
    try:
        target.rmdir()
        if parts.is_symlink():
            parts.unlink()
    except OSError:
        pass
    return []


def _kept_points(spec: SweepSpec, parts: Path) -> int:
    """The points of the finished parts in the folder (what ``--resume`` will reuse)."""
    n = 0
    for i in _chunk_files(parts) if parts.is_dir() else {}:
        a, b = spec.chunk_range(i)
        n += max(0, b - a)
    return n


def _finished(spec: SweepSpec, out: Path) -> bool:
    """Whether ``out`` is the complete table of this sweep file (same text hash and trident version)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        with _open_regular(out) as fh:
            md = pq.read_metadata(fh)
    except (OSError, ValueError, pa.ArrowException):
        return False
    meta = md.metadata or {}
    return (
        meta.get(b"trident.sweep_sha256") == spec.hash.encode()
        and meta.get(b"trident.version") == __version__.encode()
        and md.num_rows == spec.n_points
    )


def _counts(table) -> dict[str, int]:
    import pyarrow.compute as pc

    st = table.column("status")
    out = {s: int(pc.sum(pc.equal(st, s)).as_py() or 0) for s in STATUS_NAMES}
    for c in ("stable", "unfolded_stable"):
        out[c] = int(pc.sum(table.column(c)).as_py() or 0) if c in table.column_names else 0
    return out


def _assemble(spec: SweepSpec, parts: Path, out: Path) -> dict[str, int]:
    """The final table from the parts, in chunk order, written atomically; returns the counts."""
    import pyarrow.parquet as pq

    schema = spec.schema()
    out.parent.mkdir(parents=True, exist_ok=True)
    counts = {k: 0 for k in (*STATUS_NAMES, "stable", "unfolded_stable")}
    with atomic_write(out) as tmp, pq.ParquetWriter(tmp, schema) as w:
        for i in range(spec.n_chunks):
            t = _read_part(_part_path(parts, i)).replace_schema_metadata(schema.metadata)
            if not t.schema.equals(schema, check_metadata=False):
                t = t.cast(schema)
            for k, v in _counts(t).items():
                counts[k] += v
            w.write_table(t, row_group_size=max(1, t.num_rows))
    return counts


def _open_parts(spec: SweepSpec, out: Path, parts: Path, resume: bool, force: bool):
    """The parts folder, made and locked (a second sweep on the same --out is refused here, at once), and
    prepared: (the lock, the reusable parts, why the others are computed again)."""
    if parts.is_symlink() and not parts.exists():
        raise ScenarioError(f"{spec.source}: {parts} is a symbolic link to nothing; remove it or choose another --out.")
    if parts.exists() and not parts.is_dir():
        raise ScenarioError(
            f"{spec.source}: {parts} exists and is {_kind(parts.lstat())}, not the folder of the "
            "sweep's parts; remove it or choose another --out."
        )
    lock = PartsLock(parts, spec.source)
    made = not parts.exists()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        parts.mkdir(exist_ok=True)
        lock.acquire()
        reuse, rejected = _prepare_parts(spec, parts, resume, force)
    except BaseException as e:
        if lock.fd is not None:
            _close_parts(parts, lock, False)
        elif made:  # refused before it was ours (another sweep holds it): only the empty folder made here
            with contextlib.suppress(OSError):
                parts.rmdir()
        if isinstance(e, OSError):
            raise ScenarioError(
                f"{spec.source}: cannot write the output {out} ({e.strerror or e}). Choose another --out."
            ) from None
        raise
    return lock, reuse, rejected


def _close_parts(parts: Path, lock: PartsLock, finished: bool) -> None:
    """At the end of a run: the parts folder removed when the sweep finished or kept nothing (only what the
    sweep wrote; a folder holding other files stays), and the lock released."""
    with contextlib.suppress(OSError):
        if finished or not _chunk_files(parts):
            _remove_parts(parts)
    lock.release()


def _parts_failure(spec: SweepSpec, parts: Path, what: str, reason: str) -> ScenarioError:
    kept = _kept_points(spec, parts)
    return ScenarioError(
        f"{spec.source}: cannot write {what} ({reason}); the {kept:,} points finished are kept in "
        f"{parts}: make room (free some space, or choose another --out) and run again with --resume."
    )
