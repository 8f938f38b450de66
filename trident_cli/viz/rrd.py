"""A ``.rrd`` file: a run's recording written whole, or not at all.

Pure data in, one ``.rrd`` file out::

    write_recording(Path("out/paper.rrd"), RecordingData(name="paper", geometry=geom, case=2, ...))

The file holds the layout (:mod:`trident_cli.viz.blueprint`), the run (:mod:`trident_cli.viz.scene`) and its
per-cycle data (:mod:`trident_cli.viz.cycles`).  It is written to a temporary file next to ``path`` and
renamed onto it only when complete, so a failure never leaves a half-written recording and never destroys an
existing one: Rerun encodes the recording into memory, and this module writes the bytes, syncs them and
checks the file (its size and its RRD footer) before the rename (:func:`save_rrd`).
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

from trident_cli.core.errors import InvalidInput
from trident_cli.viz.blueprint import run_blueprint
from trident_cli.viz.cycles import log_cycles
from trident_cli.viz.scene import Scene, log_robot, log_static, log_text, log_time_series
from trident_cli.viz.trace import RecordingData, check_data

__all__ = [
    "ENCODE_TIMEOUT_S",
    "RRD_FOOTER_MAGIC",
    "RecordingNotWritten",
    "save_rrd",
    "write_atomically",
    "write_recording",
]


def write_recording(path: Path, data: RecordingData) -> Path:
    """Write ``data`` as a Rerun recording (with its blueprint) to ``path`` and return the path.

    The parent directory is created if missing.  The file is written next to ``path`` under a
    temporary name and renamed onto ``path`` when complete: on any failure the temporary file is
    removed and an existing file at ``path`` is left as it was.
    """
    import rerun as rr

    check_data(data)

    def log(rec) -> None:
        scene = Scene(rr, rec, data)
        rec.send_blueprint(
            run_blueprint(scene), make_active=False, make_default=True
        )  # what save(default_blueprint=) sends
        rec.send_recording_name(data.name)
        log_static(scene)
        log_robot(scene)
        log_time_series(scene)
        log_cycles(scene)
        log_text(scene)

    return write_atomically(Path(path), data.name, "trident.record", log)


def write_atomically(path: Path, name: str, context: str, log) -> Path:
    """Run ``log(rec)`` on a new stream that encodes into memory, then write the bytes (:func:`save_rrd`);
    on any failure remove the temporary file and leave an existing ``path`` as it was.

    Why not Rerun's file sink (``save``): on a full disk its writer thread dies and ``save``/``flush`` can block
    for ever in native code, where no signal reaches Python; its "No space left on device" goes to stderr only,
    and a file cut short (no footer) is left to be renamed into place.  Here every write is Python's, so an
    error is an ``OSError`` at once."""
    import rerun as rr
    from rerun.error_utils import catch_and_log_exceptions

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _not_written(path, e) from None
    rec = rr.RecordingStream(name, recording_id=uuid.uuid4())
    encoded = rec.binary_stream()  # before anything is logged: the stream holds every message
    try:
        # strict: a Rerun usage error raises (and aborts the write) instead of becoming a warning
        with catch_and_log_exceptions(context=context, strict=True):
            log(rec)
        save_rrd(encoded, path)
    finally:
        rec.disconnect()  # a memory sink: nothing to wait for
    return path


class RecordingNotWritten(InvalidInput, OSError):
    """The recording file could not be written (a full disk, a read-only folder, a directory in the way, ...):
    a bad output for the user (exit 2 at the CLI) and an ``OSError`` for a caller; the old file is kept."""


#: The longest wait for Rerun to encode what was logged into memory (seconds; no I/O is involved).
ENCODE_TIMEOUT_S = 120.0
#: How every complete .rrd stream ends: the footer's magic and its version (Rerun 0.41's RRD format).
RRD_FOOTER_MAGIC = b"RRF2FOOT"
_WRITE_BLOCK = 1 << 20


def _tmp_name(path: Path) -> Path:
    """A fresh temporary name next to ``path`` (the name is cut so that it stays as short as ``path``'s own)."""
    return path.with_name(f".{path.name[:200]}.{uuid.uuid4().hex}.tmp")


def save_rrd(encoded, path: Path) -> None:
    """The bytes of ``encoded`` (a :class:`rerun.BinaryStream`, read once: one footer) to a temporary file next
    to ``path``, synced, checked (:func:`_check_rrd_file`) and renamed onto ``path``; on any failure the
    temporary file is removed and an existing ``path`` is left as it was."""
    data = encoded.read(flush=True, flush_timeout_sec=ENCODE_TIMEOUT_S)
    if not data:
        raise RuntimeError("Rerun wrote no data (is logging disabled, e.g. by the environment variable RERUN=off?)")
    if data[-12:-4] != RRD_FOOTER_MAGIC:
        raise RuntimeError("Rerun's encoding ended without the RRD footer (the recording would be incomplete)")
    tmp = _tmp_name(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "xb") as f:  # x: a fresh file of ours, never one placed there
            view = memoryview(data)
            for i in range(0, len(view), _WRITE_BLOCK):
                f.write(view[i : i + _WRITE_BLOCK])
            f.flush()
            os.fsync(f.fileno())  # a full disk may only say so here (delayed allocation)
        _check_rrd_file(tmp, data)
        os.replace(tmp, path)
    except OSError as e:
        _remove(tmp)
        raise _not_written(path, e) from None
    except BaseException:
        _remove(tmp)
        raise


def _remove(tmp: Path) -> None:
    """Remove a temporary file if it is there (on a read-only filesystem even unlink fails: it was never made)."""
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass


def _not_written(path: Path, e: OSError) -> RecordingNotWritten:
    return RecordingNotWritten(
        f"could not write the recording {path} ({e.strerror or e}); an old file there is kept. "
        "Free some space or choose another --out, or pass --no-record."
    )


def _check_rrd_file(tmp: Path, data: bytes) -> None:
    """The file as written holds ``data``: its size, and its last block (the footer) read back."""
    size = tmp.stat().st_size
    if size != len(data):
        raise OSError(f"the file holds {size:,} of {len(data):,} bytes (the disk is full?)")
    tail = min(len(data), 1 << 16)
    with open(tmp, "rb") as f:
        f.seek(size - tail)
        if f.read(tail) != data[-tail:]:
            raise OSError("the file's end read back differs from what was written (the RRD footer is not intact)")
