"""Live streaming: a run's recording sent to a Rerun viewer while the run goes, and written to a file.

:class:`LiveRecording` reads in three parts: opening (the viewer found or started by
:mod:`trident_cli.viz.viewer`, the two streams opened), emitting (rows received into a
:class:`_Trajectory`, sent as a window of the scene every :data:`LIVE_EMIT_S` seconds) and ending (the
file written by :func:`trident_cli.viz.rrd.save_rrd`, the last data flushed to the viewer, each wait bounded).
"""

from __future__ import annotations

import time
import uuid
from pathlib import Path

import numpy as np

from trident_cli.viz.blueprint import run_blueprint
from trident_cli.viz.cycles import log_cycles
from trident_cli.viz.rrd import save_rrd
from trident_cli.viz.scene import TIMELINE, Scene, log_robot, log_static, log_text, log_time_series, log_transform
from trident_cli.viz.trace import RecordingData, check_data, cycle_start_times
from trident_cli.viz.viewer import (
    LIVE_CLOSE_S,
    LIVE_FLUSH_S,
    LiveError,
    bounded,
    check_connect,
    reachable,
    serve_viewer,
    spawn_viewer,
)

__all__ = ["LIVE_EMIT_S", "LiveRecording"]

#: The longest pause between two live emissions while rows arrive (seconds).
LIVE_EMIT_S = 0.1


class _Tee:
    """Every logging call to each stream in turn: the file and the viewer get the same messages, in the same
    order; a viewer that went away is dropped without touching the file's stream."""

    def __init__(self, streams: list) -> None:
        self.streams = streams

    def _all(self, name: str, *args, **kw) -> None:
        for s in list(self.streams):
            getattr(s, name)(*args, **kw)

    def log(self, *args, **kw) -> None:
        self._all("log", *args, **kw)

    def send_columns(self, *args, **kw) -> None:
        self._all("send_columns", *args, **kw)

    def send_recording_name(self, *args, **kw) -> None:
        self._all("send_recording_name", *args, **kw)

    def send_blueprint(self, *args, **kw) -> None:
        self._all("send_blueprint", *args, **kw)


class _Trajectory:
    """The rows (t, xi, u) and the Poincare samples xi(kT) received so far; a later call may replace rows."""

    def __init__(self) -> None:
        self.n = 0  # rows known (the last one may still change)
        self.T = np.empty(0)
        self.X = np.empty((0, 0))
        self.U = np.empty((0, 3))
        self.P: list[np.ndarray] = []

    def put_rows(self, first: int, t, xi, u) -> None:
        """Rows ``first ..`` (they replace the rows known from ``first`` on); the arrays grow by doubling."""
        end = first + len(t)
        if end > len(self.T):
            cap = max(end, 2 * len(self.T), 256)
            T, X, U = np.empty(cap), np.empty((cap, self.X.shape[1])), np.empty((cap, 3))
            T[: self.n], X[: self.n], U[: self.n] = self.T[: self.n], self.X[: self.n], self.U[: self.n]
            self.T, self.X, self.U = T, X, U
        self.T[first:end], self.X[first:end], self.U[first:end] = t, xi, u
        self.n = end

    def put_samples(self, k0: int, poincare) -> None:
        """Poincare samples ``k0 ..`` (they replace the samples known from ``k0`` on)."""
        del self.P[k0:]
        self.P.extend(np.array(row, dtype=float) for row in np.asarray(poincare, dtype=float))

    def starts_with(self, scene: Scene, n: int, k: int) -> bool:
        """Whether the first ``n`` rows and ``k`` samples known are the first ones of ``scene``'s data."""
        return (
            len(scene.times) >= n
            and np.array_equal(scene.times[:n], self.T[:n])
            and np.array_equal(scene.states[:n], self.X[:n])
            and np.array_equal(scene.inputs[:n], self.U[:n])
            and (k == 0 or np.array_equal(scene.poincare[:k], np.array(self.P[:k])))
        )


class LiveRecording:
    """A recording streamed to a Rerun viewer while the run goes, and written to a file at the same time.

    One logging call goes to two :class:`rerun.RecordingStream` objects with the same application and
    recording id: one encodes into memory (written to ``path`` by :meth:`finish`, as
    :func:`~trident_cli.viz.rrd.write_recording` writes: a temporary file, checked, renamed), the other streams
    to the viewer (``connect``: a running viewer's gRPC address; ``spawn``: a viewer started here; ``serve``: a
    gRPC server and a web viewer hosted here).  So the file and the stream hold the same rows and the same
    blueprints.  What is sent when:

    * :meth:`start` -- the recording name, the mirrored world frame and a provisional blueprint (the layout
      of what the run is expected to show);
    * :meth:`progress` -- planning progress, as text (``log/planning``, on ``sim_time`` at the start and on
      the ``planning`` sequence timeline);
    * :meth:`add` -- the trajectory and the Poincare samples as the simulation produces
      them, sent at most every :data:`LIVE_EMIT_S` seconds: the robot, its path, the time series, the hinges
      at the section, the displacement per cycle (rows that may still change -- the last one -- wait);
    * :meth:`finish` -- with the run's :class:`RecordingData`: the rows not yet sent, everything that needs
      the whole run (grid, goal, fixed point, distances, predictions, phases, design, status) and the final
      blueprint (the same as ``write_recording``'s).  The rows sent before must be the beginning of the
      data's rows; they are checked, and a difference is reported in :attr:`warnings`.

    A viewer that goes away mid-run is noticed (its address stops answering, or a flush fails): the stream
    to it stops, the run and the file go on, and a warning says so (:attr:`warnings`, and ``on_warning``).
    ``connect`` must answer as a gRPC server before anything runs (:func:`~trident_cli.viz.viewer.handshake`),
    so that a socket which only accepts is not taken for a viewer.  Every wait on the viewer is bounded
    (:data:`~trident_cli.viz.viewer.LIVE_FLUSH_S`, :data:`~trident_cli.viz.viewer.LIVE_CLOSE_S`) and ends early
    when ``stop()`` becomes true (e.g. a signal arrived); :attr:`stopped` then says so.  The file's bytes are
    encoded in memory and written by :func:`~trident_cli.viz.rrd.save_rrd` at :meth:`finish`.
    """

    def __init__(
        self,
        name: str,
        path: Path | None = None,
        *,
        connect: str | None = None,
        spawn: bool = False,
        serve: bool = False,
        grpc_port: int = 9876,
        web_port: int = 9090,
        on_warning=None,
        probe_timeout: float = 2.0,
        stop=None,
    ) -> None:
        if sum(map(bool, (connect, spawn, serve))) > 1:
            raise LiveError("choose one of --spawn, --connect and --serve.")
        self.name = name
        self.path = None if path is None else Path(path)
        self.warnings: list[str] = []
        self.on_warning = on_warning
        self.web_url: str | None = None
        self.url: str | None = None
        self.kind = "connect" if connect else "spawn" if spawn else "serve" if serve else None
        self._address: tuple[str, int] | None = None
        self._finished = False
        self._viewer = None
        self._file = None
        self._encoded = None  # the file stream's bytes (a rerun.BinaryStream)
        self.stop = stop
        #: True when a wait on the viewer was cut short by ``stop()``
        self.stopped = False
        rid = str(uuid.uuid4())
        if connect:
            self.url, self._address = connect, check_connect(connect, probe_timeout)
        elif spawn:
            self.url, self._address = spawn_viewer(name, rid, grpc_port, probe_timeout)
        self._open_streams(rid, grpc_port, web_port)
        self.rec = _Tee([s for s in (self._file, self._viewer) if s is not None])
        self.styled: set = set()
        self._rows = _Trajectory()
        self._sent = 0  # rows sent
        self._k_sent = 0  # Poincare samples sent (0 until there is a complete cycle)
        self._sent_cycle: list[np.ndarray] = []
        self._last_emit = 0.0
        self._planning = 0
        self._data: RecordingData | None = None

    def _open_streams(self, rid: str, grpc_port: int, web_port: int) -> None:
        """The viewer's stream (connected, or served here) and the file's (encoding into memory); on failure
        whatever was opened is closed and the error is a :class:`LiveError`."""
        import rerun as rr

        cfg = rr.ChunkBatcherConfig(flush_tick=LIVE_EMIT_S)
        try:
            if self.kind is not None:
                self._viewer = rr.RecordingStream(self.name, recording_id=rid, batcher_config=cfg)
                if self.kind == "serve":
                    self.url, self.web_url = serve_viewer(self._viewer, grpc_port, web_port)
                else:
                    self._viewer.connect_grpc(self.url)
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = rr.RecordingStream(self.name, recording_id=rid, batcher_config=cfg)
                self._encoded = self._file.binary_stream()
        except LiveError:
            self.close()
            raise
        except Exception as e:  # noqa: BLE001
            self.close()
            raise LiveError(f"could not open the live stream ({type(e).__name__}: {e}). Nothing was run.") from None

    # the viewer -------------------------------------------------------------------------------------
    @property
    def streaming(self) -> bool:
        """True while the viewer stream is open."""
        return self._viewer is not None

    @property
    def serving(self) -> bool:
        return self.kind == "serve" and self._viewer is not None

    def warn(self, message: str) -> None:
        if message not in self.warnings:
            self.warnings.append(message)
            if self.on_warning is not None:
                self.on_warning(message)

    def _viewer_gone(self, why: str) -> None:
        if self._viewer is None:
            return
        viewer, self._viewer = self._viewer, None
        self.rec.streams = [s for s in self.rec.streams if s is not viewer]
        self._wait(viewer.disconnect, LIVE_CLOSE_S)  # it is gone already: whatever it says
        where = self.url or "the viewer"
        self.warn(
            f"the Rerun viewer at {where} went away during the run ({why}) after {self._sent_note()}; "
            "streaming stopped there, the run went on"
            + (
                f" and the recording {self.path} holds all of it"
                if self.path is not None
                else " (no file: --no-record)"
            )
        )

    def _sent_note(self) -> str:
        """What had been sent (for the warning of a viewer that went away)."""
        return f"{self._sent} samples and {max(self._k_sent - 1, 0)} cycles"

    def _wait(self, call, seconds: float) -> str | None:
        """:func:`~trident_cli.viz.viewer.bounded` with this stream's ``stop``; notes in :attr:`stopped` a wait
        that it cut short."""
        why = bounded(call, seconds, self.stop)
        if why == "stopped":
            self.stopped = True
        return why

    def _check_viewer(self) -> None:
        if self._viewer is None or self._address is None:
            return
        why = reachable(*self._address, 0.5)
        if why is not None:
            self._viewer_gone(f"its address stopped answering: {why}")

    def _flush(self) -> None:
        """Start sending now, do not wait; but a viewer that takes nothing makes even that block once Rerun's
        queue to it is full (in native code, where no signal reaches Python): so that wait is bounded."""
        for s in list(self.rec.streams):
            if s is not self._viewer:
                s.flush(timeout_sec=0.0)
                continue
            why = self._wait(lambda s=s: s.flush(timeout_sec=0.0), LIVE_FLUSH_S)
            if why is not None:
                self._viewer_gone(
                    "stopped by a signal"
                    if why == "stopped"
                    else f"it took no data for {LIVE_FLUSH_S:g} s"
                    if why == "timeout"
                    else why
                )

    # emitting ---------------------------------------------------------------------------------------
    def start(self, preview: RecordingData) -> None:
        """The recording's name, the world frame and a provisional blueprint from ``preview`` (what the run is
        expected to show: its start posture, the expected extent, the planned cycles)."""
        import rerun as rr

        scene = Scene(rr, self.rec, preview, styled=self.styled)
        self.rec.send_recording_name(self.name)
        log_transform(scene)
        self.rec.send_blueprint(run_blueprint(scene, live=True), make_active=True, make_default=True)
        self._geom, self._case = preview.geometry, preview.case
        self._rows.X = np.empty((0, preview.geometry.n_state))
        self._flush()

    def progress(self, done: int, total: int, stage: str | None = None) -> None:
        """Planning progress (a named ``stage``) as a text log; cycle progress shows as motion instead."""
        import rerun as rr

        if stage is None or self._finished:
            return
        now = time.monotonic()
        if done not in (1, total) and now - self._last_emit < LIVE_EMIT_S:
            return
        self._last_emit = now
        self._planning += 1
        text = f"{stage}: {done} of {total}"
        self.rec.send_columns(
            "log/planning",
            indexes=[rr.TimeColumn("planning", sequence=[self._planning]), rr.TimeColumn(TIMELINE, duration=[0.0])],
            columns=rr.TextLog.columns(text=[text], level=["INFO"]),
        )
        self._flush()
        self._check_viewer()

    def add(
        self,
        first: int | None = None,
        t=None,
        xi=None,
        u=None,
        k0: int | None = None,
        poincare=None,
        *,
        emit: bool = True,
    ) -> None:
        """Trajectory rows ``first ..`` of the recording (they replace the rows known from ``first`` on) and
        Poincare samples ``k0 ..``; sent (``emit``) when :data:`LIVE_EMIT_S` has passed since the last emission."""
        if self._finished:
            return
        if first is not None and len(t):
            first = int(first)
            if first < self._sent:
                raise ValueError(f"rows from {first}: rows up to {self._sent} were sent already")
            self._rows.put_rows(first, t, xi, u)
        if k0 is not None:
            if int(k0) < self._k_sent:
                raise ValueError(f"Poincare samples from {k0}: samples up to {self._k_sent} were sent already")
            self._rows.put_samples(int(k0), poincare)
        if emit:
            self._maybe_emit()

    def send(self) -> None:
        """Send what is known now (e.g. when a simulation ended), whenever the last emission was."""
        if not self._finished:
            self._maybe_emit(force=True)

    @property
    def known(self) -> tuple[int, int]:
        """(trajectory rows, Poincare samples) received so far."""
        return self._rows.n, len(self._rows.P)

    def _maybe_emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_emit < LIVE_EMIT_S:
            return
        self._last_emit = now
        self._emit()
        self._flush()
        self._check_viewer()

    def _emit(self) -> None:
        """Send the rows known except the last (it may change) and the Poincare samples known: a window of the
        scene from the last row sent (the path's next segment starts there) to the last settled row."""
        import rerun as rr

        rows = self._rows
        settled = rows.n - 1
        if settled <= self._sent and len(rows.P) <= self._k_sent:
            return
        T, X = rows.T[: rows.n], rows.X[: rows.n]
        P = np.array(rows.P) if rows.P else np.empty((0, X.shape[1]))
        ct = cycle_start_times(T, X, P) if len(P) else None
        a0 = max(self._sent - 1, 0)
        hi = max(settled, self._sent)
        win = RecordingData(
            name=self.name,
            geometry=self._geom,
            case=self._case,
            times=T[a0:hi],
            states=X[a0:hi],
            inputs=rows.U[a0:hi],
            poincare=P if len(P) else X[:1],
        )
        scene = Scene(rr, self.rec, win, cycle_times=ct, styled=self.styled)
        start = self._sent - a0
        if hi > self._sent:
            log_robot(scene, start=start, k_start=self._k_sent if len(P) else 10**12)
            log_time_series(scene, start=start)
            self._sent_cycle.append(
                np.full(hi - self._sent, -1) if scene.sample_cycle is None else scene.sample_cycle[start:]
            )
            self._sent = hi
        elif len(P):
            log_robot(scene, start=len(scene.times), k_start=self._k_sent)
        if len(P) >= 2:
            log_cycles(scene, k_start=self._k_sent, final=False)
            self._k_sent = len(P)

    # ending -----------------------------------------------------------------------------------------
    def finish(self, data: RecordingData) -> Path | None:
        """Send what is left of ``data`` and the final blueprint; write the file (renamed onto ``path``) and
        return its path (None without a file).  The viewer stream stays open until :meth:`close`."""
        import rerun as rr
        from rerun.error_utils import catch_and_log_exceptions

        check_data(data)
        if self._finished:
            raise RuntimeError("this live recording is finished already")
        self._finished = True
        try:
            with catch_and_log_exceptions(context="trident.record.live", strict=True):
                scene = Scene(rr, self.rec, data, styled=self.styled)
                n, k = self._sent, self._k_sent
                if not self._sent_matches(scene):
                    self.warn(
                        "the live stream's first samples differ from the run's final data (a bug in trident; "
                        "please report it): the recording holds both"
                    )
                self.rec.send_blueprint(run_blueprint(scene), make_active=True, make_default=True)
                log_static(scene)
                log_robot(scene, start=min(n, len(scene.times)), k_start=k)
                log_time_series(scene, start=min(n, len(scene.times)))
                log_cycles(scene, k_start=k, final=True)
                log_text(scene)
            self._data = data
        except BaseException:
            self.close()
            raise
        return self._end_streams()

    def _sent_matches(self, scene: Scene) -> bool:
        """Whether the rows and samples sent are the beginning of the final data's, on the same cycles."""
        n, k = self._sent, self._k_sent
        same = self._rows.starts_with(scene, n, k)
        if same and n:
            sent_cycle = np.concatenate(self._sent_cycle)
            mine = np.full(n, -1) if scene.sample_cycle is None else scene.sample_cycle[:n]
            same = np.array_equal(sent_cycle, mine)
        return same

    def _end_streams(self) -> Path | None:
        """Write the file (renamed onto ``path``) and send the viewer what is left; returns the file's path."""
        try:
            self._write_file()
        except BaseException:
            self.close()
            raise
        if self._viewer is not None:
            self._check_viewer()
        if self._viewer is not None:
            self._flush_last()
        return self.path

    def _write_file(self) -> None:
        """The file's bytes to ``path`` (:func:`~trident_cli.viz.rrd.save_rrd`); its stream is closed after."""
        if self._file is not None:
            save_rrd(self._encoded, self.path)
            self._file.disconnect()  # a memory sink: nothing to wait for
            self._file = self._encoded = None
            self.rec.streams = [s for s in self.rec.streams if s is self._viewer]

    def _flush_last(self) -> None:
        """The last data to the viewer, within :data:`~trident_cli.viz.viewer.LIVE_FLUSH_S` (or until ``stop()``)."""
        viewer = self._viewer
        why = self._wait(lambda: viewer.flush(timeout_sec=LIVE_FLUSH_S), LIVE_FLUSH_S + 1.0)
        if why is not None:
            self._viewer_gone(
                "the last data could not be sent: "
                + (
                    "stopped by a signal"
                    if why == "stopped"
                    else f"it took none within {LIVE_FLUSH_S:g} s"
                    if why == "timeout"
                    else why
                )
            )

    def close(self) -> None:
        """End the stream (and a served viewer), each wait bounded; without :meth:`finish` no file is written."""
        if self._file is not None:
            try:
                self._file.disconnect()  # a memory sink: nothing to wait for
            except Exception:  # noqa: BLE001, S110 - closing anyway
                pass
        if self._viewer is not None:
            self._wait(self._viewer.disconnect, LIVE_CLOSE_S)
        self._file = self._viewer = self._encoded = None

    def __enter__(self) -> LiveRecording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
