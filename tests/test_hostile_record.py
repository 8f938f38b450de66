"""Hostile conditions for the recordings and the live streams (issue 16), tried the way a user meets them.

* Full disks: a real, small filesystem (a tmpfs of a given size where this process may mount one; else each
  file of the command limited in size by RLIMIT_FSIZE, which fails a write the same way, with an OSError).
  A recording that does not fit is exit 2 with the old file kept and no temporary file left, whatever the
  room (a few KiB up to all but the footer); one that fits is accepted by ``rerun rrd verify`` (an
  independent reader), so the check of completeness refuses nothing it should keep.
* Fake servers on 127.0.0.1 (an HTTP/1 server, sockets that close, send garbage, stay silent or never accept,
  a gRPC-looking server that takes no data): none is taken for a viewer (exit 2 before the run, nothing
  written, a message naming --url); a server that shakes hands and then takes nothing bounds the run's end,
  and a signal while waiting for it ends the process with its code and one JSON object.
* Control characters in --url, and --open without a display.

No wall-clock asserts: the subprocesses' timeouts only turn a hang into a failure.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
import uuid
from pathlib import Path

import pytest

rr = pytest.importorskip("rerun")

from env_helpers import free_port  # noqa: E402

from trident_cli.viz.atlas import write_atlas_recording  # noqa: E402
from trident_cli.viz.rrd import RecordingNotWritten, write_recording  # noqa: E402
from trident_cli.viz.trace import RecordingData  # noqa: E402
from trident_cli.viz.viewer import handshake, viewer_executable  # noqa: E402

TRIDENT = str(Path(sys.executable).with_name("trident"))
RERUN = viewer_executable()
HANG_GUARD = 120  # seconds: only to fail instead of hanging

#: Three links per branch: the general integrator, in chunks (slow enough to be signalled mid-run).
N3 = """\
name = "hostile-n3"
[robot]
links_per_branch = 3
[initial]
shape = ["pi/2", 0, "-pi/2", 0, 0, 0, 0, 0, 0]
[gait]
epsilon = 0.2
omega = 1.0
cycles = 40
K1 = [0, -0.69, 0]
K2 = [0.49, 0, 0.49]
"""

SWEEP = """\
name = "hostile-sweep"
[initial]
shape = ["pi/2", 0, "-pi/2", 0, 0, 0]
[gait]
epsilon = 0.2
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
chunk = 7
[sweep.axes]
"gait.epsilon" = [0.1, 0.2]
"gait.kappa" = { sphere = 12, norm = 0.478 }
"""


def _one_json(text: str) -> dict:
    lines = text.strip().splitlines()
    assert len(lines) == 1, f"stdout must be exactly one JSON object, got: {text[:500]!r}"
    return json.loads(lines[0])


def _run(args, cwd: Path, env: dict | None = None, preexec=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [TRIDENT, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=HANG_GUARD,
        preexec_fn=preexec,
        check=False,
    )


def _verify(path: Path) -> subprocess.CompletedProcess:
    """Rerun's own reader of .rrd files (an independent check of completeness).  In a session of its own, so that
    the hang guard ends the verifier too, not only the ``rerun`` launcher that started it."""
    proc = subprocess.Popen(
        [RERUN, "rrd", "verify", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=HANG_GUARD)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _tmp_files(d: Path) -> list[str]:
    return sorted(p.name for p in d.rglob("*") if p.name.endswith(".tmp"))


# --- small filesystems ----------------------------------------------------------------------------------------


class Room:
    """A directory with room for about ``size`` bytes per file: a tmpfs of that size, or (where no tmpfs can be
    mounted) a plain directory whose writers run under RLIMIT_FSIZE = ``size`` (``preexec``)."""

    def __init__(self, base: Path, size: int) -> None:
        self.dir = base / f"room-{uuid.uuid4().hex[:8]}"
        self.dir.mkdir()
        self.size = size
        self.mounted = False
        self.preexec = None

    def __enter__(self) -> Room:
        if hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("mount"):
            r = subprocess.run(
                ["mount", "-t", "tmpfs", "-o", f"size={self.size}", "tmpfs", str(self.dir)],
                capture_output=True,
                timeout=30,
                check=False,
            )
            self.mounted = r.returncode == 0
        if not self.mounted:
            if not hasattr(resource, "RLIMIT_FSIZE"):
                pytest.skip("neither a tmpfs can be mounted here (not root) nor RLIMIT_FSIZE set: no small disk")
            size = self.size

            def limit() -> None:  # Python ignores SIGXFSZ, so a write beyond the limit is an OSError (EFBIG)
                resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

            self.preexec = limit
        return self

    def __exit__(self, *exc) -> None:
        if self.mounted:
            subprocess.run(["umount", "-l", str(self.dir)], capture_output=True, timeout=30, check=False)


@pytest.fixture(scope="module")
def full_size(tmp_path_factory) -> int:
    """The size of the default translate run's recording, written where there is room (the truth to compare)."""
    d = tmp_path_factory.mktemp("full")
    proc = _run(["translate", "--out", d / "x.rrd", "--json"], d)
    assert proc.returncode == 0, proc.stderr
    assert _verify(d / "x.rrd").returncode == 0
    return (d / "x.rrd").stat().st_size


@pytest.mark.parametrize("room", ["32k", "48k", "64k", "half", "all but the footer"])
def test_a_recording_that_does_not_fit_is_exit_2_and_keeps_the_old_file(room, full_size, tmp_path):
    size = {
        "32k": 32 << 10,
        "48k": 48 << 10,
        "64k": 64 << 10,
        "half": full_size // 2,
        "all but the footer": full_size - 8192,
    }[room]
    size -= size % 4096  # whole pages: what a tmpfs counts
    with Room(tmp_path, size) as r:
        old = r.dir / "x.rrd"
        old.write_bytes(b"old recording")
        proc = _run(["translate", "--out", old, "--json"], tmp_path, preexec=r.preexec)
        assert proc.returncode == 2, proc.stderr
        obj = _one_json(proc.stdout)
        assert obj["status"] == "invalid_input" and "could not write the recording" in obj["message"]
        assert str(old) in obj["message"] and obj["recording"] is None
        assert old.read_bytes() == b"old recording"
        assert sorted(p.name for p in r.dir.iterdir()) == ["x.rrd"], "a temporary file was left"
        assert "Traceback" not in proc.stderr


def test_a_recording_with_room_to_spare_is_complete(full_size, tmp_path):
    """The same check on a filesystem just large enough: exit 0, and Rerun's reader accepts the file."""
    with Room(tmp_path, full_size + (256 << 10)) as r:
        proc = _run(["translate", "--out", r.dir / "x.rrd", "--json"], tmp_path, preexec=r.preexec)
        assert proc.returncode == 0, proc.stderr
        assert _one_json(proc.stdout)["recording"] == str(r.dir / "x.rrd")
        assert (r.dir / "x.rrd").stat().st_size > full_size // 2  # the same run (its timings vary by a few bytes)
        v = _verify(r.dir / "x.rrd")
        assert v.returncode == 0, v.stderr
        assert _tmp_files(r.dir) == []


def test_the_live_file_on_a_full_disk_is_exit_2(tmp_path):
    """--connect to a real gRPC endpoint (a served stream of our own) with --out on a full disk."""
    server = rr.RecordingStream("hostile-sink", recording_id=uuid.uuid4())
    url = server.serve_grpc(grpc_port=free_port())
    try:
        with Room(tmp_path, 64 << 10) as r:
            old = r.dir / "x.rrd"
            old.write_bytes(b"old recording")
            proc = _run(["translate", "--connect", "--url", url, "--out", old, "--json"], tmp_path, preexec=r.preexec)
            assert proc.returncode == 2, proc.stderr
            obj = _one_json(proc.stdout)
            assert obj["status"] == "invalid_input" and "could not write the recording" in obj["message"]
            assert old.read_bytes() == b"old recording"
            assert sorted(p.name for p in r.dir.iterdir()) == ["x.rrd"]
    finally:
        server.disconnect()


def test_the_atlas_recording_does_not_fit(tmp_path):
    """write_atlas_recording (the sweep's atlas) on a full disk: an OSError, the old file kept, nothing left."""
    import pyarrow.parquet as pq

    from trident_cli import sweep

    src = tmp_path / "s.toml"
    src.write_text(SWEEP)
    spec = sweep.load_sweep(src)
    table_path = tmp_path / "t.parquet"
    proc = _run(["sweep", src, "--out", table_path, "--no-record", "--workers", 1, "--json"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    table, info = sweep.atlas_inputs(spec, table_path)
    assert pq.read_table(table_path).num_rows == table.num_rows
    whole = write_atlas_recording(tmp_path / "a.rrd", table, info)
    assert _verify(whole).returncode == 0
    with Room(tmp_path, 32 << 10) as r:
        if not r.mounted:
            pytest.skip("in-process writes need a mounted tmpfs (RLIMIT_FSIZE would limit this test process)")
        assert whole.stat().st_size > r.size  # the room is too small for the atlas
        old = r.dir / "a.rrd"
        old.write_bytes(b"old atlas")
        with pytest.raises(OSError):
            write_atlas_recording(old, table, info)
        assert old.read_bytes() == b"old atlas"
        assert sorted(p.name for p in r.dir.iterdir()) == ["a.rrd"]


@pytest.mark.parametrize("obstacle", ["a directory in the way", "a file for a folder", "a read-only filesystem"])
def test_other_failures_to_write_are_one_error_and_leave_nothing(obstacle, tmp_path):
    """Other members of the class: whatever stops the write, an OSError that is bad input (RecordingNotWritten,
    exit 2 at the CLI), the obstacle left as it was and no temporary file."""
    import numpy as np

    from trident_cli.core import errors
    from trident_cli.model.geometry import Geometry

    n = Geometry().n_state
    data = RecordingData(
        name="x",
        geometry=Geometry(),
        case=2,
        times=np.linspace(0, 1, 5),
        states=np.zeros((5, n)),
        inputs=np.zeros((5, 3)),
        poincare=np.zeros((1, n)),
    )
    with contextlib.ExitStack() as stack:
        if obstacle == "a directory in the way":
            target = tmp_path / "x.rrd"
            target.mkdir()
        elif obstacle == "a file for a folder":
            (tmp_path / "f").write_text("a file")
            target = tmp_path / "f" / "x.rrd"
        else:
            ro = tmp_path / "ro"
            ro.mkdir()
            if (
                os.geteuid() != 0
                or subprocess.run(
                    ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)], capture_output=True, timeout=30
                ).returncode
                != 0
            ):
                pytest.skip("a read-only filesystem needs root to mount a tmpfs")
            stack.callback(subprocess.run, ["umount", "-l", str(ro)], capture_output=True, timeout=30)
            target = ro / "x.rrd"
        before = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*"))
        with pytest.raises(RecordingNotWritten) as info:
            write_recording(target, data)
        assert isinstance(info.value, OSError) and isinstance(info.value, errors.InvalidInput)
        assert str(target) in str(info.value) and "\n" not in str(info.value)
        assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == before


def test_a_sweep_whose_atlas_does_not_fit_is_exit_2(tmp_path):
    """The table (about 25 kB) fits, the atlas (about 120 kB) does not: exit 2, the old atlas kept, nothing left."""
    (tmp_path / "s.toml").write_text(SWEEP)
    with Room(tmp_path, 96 << 10) as r:
        old = r.dir / "t.rrd"
        old.write_bytes(b"old atlas")
        proc = _run(
            ["sweep", "s.toml", "--out", r.dir / "t.parquet", "--workers", 1, "--json"], tmp_path, preexec=r.preexec
        )
        assert old.read_bytes() == b"old atlas"
        assert _tmp_files(r.dir) == []
        assert proc.returncode == 2, proc.stderr
        obj = _one_json(proc.stdout)
        assert obj["status"] == "invalid_input" and f"could not write the recording {old}" in obj["message"]
        assert "--no-record" in obj["message"] and "Traceback" not in proc.stderr
        # the table was complete before the atlas was tried: it is kept, and the message says so
        assert f"the table {r.dir / 't.parquet'} is complete and kept" in obj["message"]
        import pyarrow.parquet as pq

        assert pq.read_table(r.dir / "t.parquet").num_rows == 24


# --- fake servers ---------------------------------------------------------------------------------------------

#: An empty HTTP/2 SETTINGS frame: what a gRPC server sends first.
SETTINGS = b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


class FakeServer:
    """A TCP server on 127.0.0.1 that treats each connection with ``behave(conn)``; ``seen`` is set at the first
    connection, ``received`` counts the bytes its clients sent."""

    def __init__(self, behave, *, listen: bool = True, accept: bool = True) -> None:
        self.behave = behave
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.url = f"rerun+http://127.0.0.1:{self.port}/proxy"
        self.seen = threading.Event()
        self.received = 0
        self.conns: list[socket.socket] = []
        self.accept = accept
        if listen:
            self.sock.listen(64)
        if listen and accept:
            threading.Thread(target=self._loop, daemon=True).start()

    def _loop(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            self.seen.set()
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        with contextlib.suppress(OSError):
            self.behave(self, conn)

    def drain(self, conn: socket.socket) -> None:
        """Read and drop everything, never answer."""
        while True:
            data = conn.recv(65536)
            if not data:
                return
            self.received += len(data)

    def close(self) -> None:
        self.sock.close()
        for c in self.conns:
            with contextlib.suppress(OSError):
                c.close()


def _http1(server, conn):
    conn.recv(65536)
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
    conn.close()


def _closes(server, conn):
    conn.close()


def _garbage(server, conn):
    conn.sendall(bytes(range(256)) * 4)
    server.drain(conn)


def _headers_frame(server, conn):  # a well-formed HTTP/2 frame, but not the SETTINGS a server must send first
    conn.sendall(b"\x00\x00\x00\x01\x04\x00\x00\x00\x01")
    server.drain(conn)


def _silent(server, conn):
    server.drain(conn)


def _settings_then_silent(server, conn):  # looks like a gRPC server, then takes nothing
    conn.sendall(SETTINGS)
    server.drain(conn)


def _takes_everything_answers_nothing(server, conn):
    """A gRPC-looking server that lets the client send as much as it likes (the largest windows of HTTP/2) and
    reads it all, but never answers a call: the run streams to it, and the stream's end waits for ever."""
    big = (1 << 31) - 1
    settings = b"\x00\x00\x06\x04\x00\x00\x00\x00\x00" + b"\x00\x04" + big.to_bytes(4, "big")  # INITIAL_WINDOW_SIZE
    window = b"\x00\x00\x04\x08\x00\x00\x00\x00\x00" + (big - 65535).to_bytes(4, "big")  # WINDOW_UPDATE on stream 0
    conn.sendall(settings + window)
    server.drain(conn)


NOT_VIEWERS = {
    "http1": _http1,
    "closes": _closes,
    "garbage": _garbage,
    "headers frame": _headers_frame,
    "silent": _silent,
}


@pytest.fixture
def server_of(request):
    made: list[FakeServer] = []

    def make(behave, **kw) -> FakeServer:
        s = FakeServer(behave, **kw)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def _not_a_viewer(proc: subprocess.CompletedProcess, url: str, cwd: Path, keep: set[str]) -> None:
    assert proc.returncode == 2, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "invalid_input"
    assert url in obj["message"] and "--url" in obj["message"] and "Nothing was run" in obj["message"]
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert {p.name for p in cwd.iterdir()} == keep, "something was written"


@pytest.mark.parametrize("kind", [*NOT_VIEWERS, "never accepts", "not listening"])
def test_translate_refuses_what_is_not_a_viewer(kind, server_of, tmp_path):
    if kind == "never accepts":  # listening, never accepting: the kernel completes the TCP handshake anyway
        s = server_of(None, accept=False)
    elif kind == "not listening":
        s = server_of(None, listen=False)
    else:
        s = server_of(NOT_VIEWERS[kind])
    proc = _run(["translate", "--connect", "--url", s.url, "--out", tmp_path / "x.rrd", "--json"], tmp_path)
    _not_a_viewer(proc, s.url, tmp_path, set())


@pytest.mark.parametrize("kind", ["http1", "silent", "headers frame"])
def test_sweep_refuses_what_is_not_a_viewer(kind, server_of, tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    s = server_of(NOT_VIEWERS[kind])
    proc = _run(["sweep", "s.toml", "--connect", "--url", s.url, "--out", tmp_path / "t.parquet", "--json"], tmp_path)
    _not_a_viewer(proc, s.url, tmp_path, {"s.toml"})


def test_https_to_a_plain_server_is_not_a_viewer(server_of, tmp_path):
    s = server_of(_settings_then_silent)
    url = f"rerun+https://127.0.0.1:{s.port}/proxy"
    proc = _run(["translate", "--connect", "--url", url, "--out", tmp_path / "x.rrd", "--json"], tmp_path)
    _not_a_viewer(proc, url, tmp_path, set())


def test_spawn_onto_a_port_taken_by_something_else(server_of, tmp_path):
    s = server_of(_http1)
    proc = _run(["translate", "--spawn", "--grpc-port", s.port, "--out", tmp_path / "x.rrd", "--json"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "invalid_input" and f"port {s.port}" in obj["message"] and "--grpc-port" in obj["message"]
    assert list(tmp_path.iterdir()) == []


def test_the_handshake_accepts_a_real_grpc_server():
    """The other side of the check: Rerun's own gRPC server (what a viewer runs) passes it."""
    server = rr.RecordingStream("hostile-sink", recording_id=uuid.uuid4())
    port = free_port()
    server.serve_grpc(grpc_port=port)
    try:
        assert handshake("127.0.0.1", port, 10.0) is None
    finally:
        server.disconnect()


# --- a peer that shakes hands and then takes nothing ------------------------------------------------------------


def test_a_peer_that_takes_nothing_bounds_the_end_of_the_run(server_of, tmp_path):
    """It passes the handshake, then never reads: the run completes, the file is whole, and the wait on the
    stream is given up with a warning (exit 0), instead of blocking in the stream's disconnect for ever."""
    s = server_of(_settings_then_silent)
    proc = _run(["translate", "--connect", "--url", s.url, "--out", tmp_path / "x.rrd", "--json"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "ok" and obj["recording"] == str(tmp_path / "x.rrd")
    assert len(obj["warnings"]) == 1 and s.url in obj["warnings"][0] and "could not be sent" in obj["warnings"][0]
    assert _verify(tmp_path / "x.rrd").returncode == 0
    assert _tmp_files(tmp_path) == []


def test_a_sweep_to_a_peer_that_takes_nothing_ends(server_of, tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    s = server_of(_settings_then_silent)
    proc = _run(
        ["sweep", "s.toml", "--connect", "--url", s.url, "--out", tmp_path / "t.parquet", "--workers", 1, "--json"],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "ok" and obj["recording"] == str(tmp_path / "t.rrd")
    assert any(s.url in w for w in obj["warnings"])
    assert _verify(tmp_path / "t.rrd").returncode == 0
    assert _tmp_files(tmp_path) == []


@pytest.mark.parametrize(
    "command,sig,code",
    [("translate", signal.SIGINT, 130), ("translate", signal.SIGTERM, 143), ("sweep", signal.SIGINT, 130)],
)
def test_a_signal_while_waiting_on_the_peer_ends_the_process(command, sig, code, server_of, tmp_path):
    """The run is complete and its file written when the last wait on the stream begins: a signal then ends
    the process at once with the signal's code, one JSON object saying so, and the whole file."""
    s = server_of(_settings_then_silent)
    if command == "sweep":
        (tmp_path / "s.toml").write_text(SWEEP)
        rrd, args = tmp_path / "t.rrd", ["sweep", "s.toml", "--out", "t.parquet", "--workers", "1"]
    else:
        rrd, args = tmp_path / "x.rrd", ["translate", "--out", "x.rrd"]
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    proc = subprocess.Popen(
        [TRIDENT, *args, "--connect", "--url", s.url, "--json"],
        stdout=out.open("w"),
        stderr=err.open("w"),
        cwd=tmp_path,
        start_new_session=True,
    )
    try:
        _wait_for(lambda: rrd.exists() or proc.poll() is not None)  # the file is written first, then the wait
        assert proc.poll() is None, err.read_text()
        proc.send_signal(sig)
        proc.wait(timeout=HANG_GUARD)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err.read_text()
    obj = _one_json(out.read_text())
    assert (
        obj["status"] == "interrupted"
        and f"the {'sweep' if command == 'sweep' else 'run'} itself was complete" in obj["message"]
    )
    assert Path(tmp_path, obj["recording"]) == rrd and _verify(rrd).returncode == 0
    assert _tmp_files(tmp_path) == []
    assert "Traceback" not in err.read_text()


def test_a_peer_that_stops_taking_data_mid_run_is_dropped(server_of, tmp_path):
    """A long run to a peer whose HTTP/2 window (64 KiB) fills: Rerun's queue to it fills and its flush blocks
    mid-run; the bounded wait drops the stream with a warning and the run goes on to the end, file and all."""
    (tmp_path / "n3.toml").write_text(N3)
    s = server_of(_settings_then_silent)
    proc = _run(
        ["translate", "n3.toml", "--cycles", 3000, "--connect", "--url", s.url, "--out", "x.rrd", "--json"], tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "ok" and obj["cycles"] == 3000 and len(obj["poincare"]) == 3001
    assert len(obj["warnings"]) == 1 and s.url in obj["warnings"][0]
    # (the file is ~100 MB, too long for `rerun rrd verify` here; the full-disk tests verify smaller ones)
    with open(tmp_path / "x.rrd", "rb") as f:
        f.seek(-12, os.SEEK_END)
        assert f.read(8) == b"RRF2FOOT"


def test_two_signals_while_the_stream_is_stuck_stop_at_once(server_of, tmp_path):
    """Two SIGTERMs once the peer's window is nearly full (the stream is about to block): exit 143 and one
    JSON object, wherever the run was, instead of a process that only SIGKILL ends."""
    (tmp_path / "n3.toml").write_text(N3)
    s = server_of(_settings_then_silent)
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    proc = subprocess.Popen(
        [
            TRIDENT,
            "translate",
            "n3.toml",
            "--cycles",
            "100000",
            "--connect",
            "--url",
            s.url,
            "--out",
            "x.rrd",
            "--json",
        ],
        stdout=out.open("w"),
        stderr=err.open("w"),
        cwd=tmp_path,
        start_new_session=True,
    )
    try:
        _wait_for(lambda: s.received > 60000 or proc.poll() is not None)
        assert proc.poll() is None, err.read_text()
        proc.send_signal(signal.SIGTERM)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=HANG_GUARD)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err.read_text()
    assert _one_json(out.read_text())["status"] == "interrupted"
    assert _tmp_files(tmp_path) == [] and "Traceback" not in err.read_text()


def test_a_signal_mid_run_on_a_full_disk_is_the_signal_s_code(server_of, tmp_path):
    """Ctrl-C mid-run (the peer saw the stream's connection), then the recording does not fit: exit 130, one
    JSON object that says both, no temporary file."""
    (tmp_path / "n3.toml").write_text(N3)
    s = server_of(_takes_everything_answers_nothing)
    with Room(tmp_path, 64 << 10) as r:
        out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
        proc = subprocess.Popen(
            [
                TRIDENT,
                "translate",
                "n3.toml",
                "--cycles",
                "200000",
                "--connect",
                "--url",
                s.url,
                "--out",
                str(r.dir / "x.rrd"),
                "--json",
            ],
            stdout=out.open("w"),
            stderr=err.open("w"),
            cwd=tmp_path,
            start_new_session=True,
            preexec_fn=r.preexec,
        )
        try:
            _wait_for(lambda: s.received > 1 << 20 or proc.poll() is not None)  # samples stream: the run goes
            assert proc.poll() is None, err.read_text()
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=HANG_GUARD)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 130, err.read_text()
        obj = _one_json(out.read_text())
        assert obj["status"] == "interrupted" and "could not write the recording" in obj["message"]
        assert list(r.dir.iterdir()) == []


def _wait_for(cond) -> None:
    """Wait for an event (not for a time): ``cond()`` true, polled; the hang guard only turns a hang into a failure."""
    import time

    deadline = time.monotonic() + HANG_GUARD
    while not cond():
        assert time.monotonic() < deadline, "the event never came"
        time.sleep(0.02)


# --- messages ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["\n", "\r\n", "\t", "\x1b[31m", "\x7f", "\u2028"])
@pytest.mark.parametrize("with_connect", [True, False])
def test_control_characters_in_url_never_split_a_message(bad, with_connect, tmp_path):
    url = f"rerun+http://127.0.0.1:{free_port()}/pro{bad}xy"
    args = ["translate", *(["--connect"] if with_connect else []), "--url", url, "--out", tmp_path / "x.rrd", "--json"]
    proc = _run(args, tmp_path)
    assert proc.returncode == 2, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "invalid_input" and "--url" in obj["message"]
    assert bad not in obj["message"] and len(proc.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("display", [None, ":93", "127.0.0.1:93", "wayland-93"])
def test_open_without_a_display_warns_in_one_line(display, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    if display is not None:
        env["WAYLAND_DISPLAY" if display.startswith("wayland") else "DISPLAY"] = display
        if display == ":93":
            assert not Path("/tmp/.X11-unix/X93").exists()
    proc = _run(["translate", "--out", tmp_path / "x.rrd", "--open", "--json"], tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "ok"
    warns = [w for w in obj["warnings"] if w.startswith("--open")]
    assert len(warns) == 1 and "display" in warns[0] and str(tmp_path / "x.rrd") in warns[0]
    lines = proc.stderr.strip().splitlines()
    assert lines == [f"trident: warning: {warns[0]}"], proc.stderr


def test_a_display_that_answers_is_one(tmp_path, monkeypatch):
    """The other side of --open's check: a Wayland socket that exists, or an X server that accepts on 6000 + N."""
    from trident_cli.cli import viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    wl = socket.socket(socket.AF_UNIX)
    wl.bind(str(tmp_path / "wl-0"))
    monkeypatch.setenv("WAYLAND_DISPLAY", str(tmp_path / "wl-0"))
    assert viewer.no_display() is None
    monkeypatch.setenv("WAYLAND_DISPLAY", str(tmp_path / "wl-1"))
    assert "no display answers" in viewer.no_display()
    monkeypatch.delenv("WAYLAND_DISPLAY")
    x = socket.socket()
    x.bind(("127.0.0.1", 0))
    port = x.getsockname()[1]
    if port <= 6000:
        pytest.skip("the free port is below 6000: no X display number maps to it")
    x.listen(1)
    monkeypatch.setenv("DISPLAY", f"127.0.0.1:{port - 6000}.0")
    assert viewer.no_display() is None
    x.close()
    wl.close()
    assert "no display answers" in viewer.no_display()


def test_a_control_character_in_a_sweep_s_url(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    proc = _run(
        [
            "sweep",
            "s.toml",
            "--connect",
            "--url",
            f"rerun+http://127.0.0.1:{free_port()}/\nproxy",
            "--out",
            tmp_path / "t.parquet",
            "--json",
        ],
        tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    obj = _one_json(proc.stdout)
    assert obj["status"] == "invalid_input" and "/\\nproxy" in obj["message"] and "\n" not in obj["message"]
    assert len(proc.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]
