"""Rerun recordings of a trident simulation (the only module of the project that talks to Rerun).

Pure data in, one ``.rrd`` file out::

    write_recording(Path("out/paper.rrd"), RecordingData(name="paper", geometry=geom, case=2, ...))

What the file holds (all logged in columns with ``send_columns``, never one call per step):

* a blueprint (the layout) inside the file: the robot view, the time series, the per-cycle plots and
  the design notes;
* ``world/...``: the robot in 2D as it moves -- ``world/robot/body`` (the triangle),
  ``world/robot/branch{i}/link{j}``, ``world/robot/branch{i}/wheel{j}`` (a short thick segment along
  its link), ``world/robot/centre`` (P), ``world/robot/vertices`` (labelled 1, 2, 3),
  ``world/path`` (the path of P so far), ``world/goal``, ``world/axes`` and ``world/grid``;
* time series on the timeline ``sim_time`` (seconds): ``joints/root/phi_i1``,
  ``joints/hinge/phi_ij`` (j >= 2), ``pose/x``, ``pose/y``, ``pose/theta0``, ``inputs/u1..u3``;
  each series' display name carries its unit, e.g. ``phi_11 [rad]``;
* per-cycle data on the timeline ``cycle`` (sequence k = 0..K; also placed on ``sim_time`` at the
  cycle's start time when that is known): ``cycles/hinge/...`` (Poincare samples of the hinges and
  the fixed point), ``cycles/distance/...`` (log10 distance to the fixed point beside the predicted
  ``log10(d0) + k log10(rho)``), ``cycles/displacement/{dx,dy,dtheta}/{measured,predicted,requested}``
  (the displacement of cycle k, from xi(kT) to xi((k+1)T), logged at k), ``cycles/phase`` and
  ``log/phases``, and ``cycles/<name>`` for every extra ``cycle_series``;
* ``design`` (a markdown document: status, message, design_log) and ``log/status``.

Rerun's 2D views put +y down and ignore view coordinates; so ``world`` carries a static
``Transform3D(scale=[1, -1, 1])`` and the robot view has its origin at ``/``: the logged data stay the
true world coordinates (what the selection panel and a reader of the file see), only the picture is
mirrored so that +y points up.  ``world/axes`` draws the +x and +y arrows (upper right corner) and
``world/grid`` labels its lines with their true coordinates.

The file is written to a temporary file next to ``path`` and renamed onto it only when complete, so a
failure never leaves a half-written recording and never destroys an existing one: Rerun encodes the
recording into memory, and this module writes the bytes, syncs them and checks the file (its size and its
RRD footer) before the rename (:func:`_save_rrd`).  Live streams check that a viewer answers before a run,
and every wait on one is bounded (:func:`_bounded`).
"""

from __future__ import annotations

import math
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trident_cli.core.errors import InvalidInput
from trident_cli.model.geometry import VERTEX_ANGLES, Geometry, link_headings, wrap

__all__ = [
    "RecordingData",
    "write_recording",
    "robot_frames",
    "cycle_start_times",
    "TIMELINE",
    "CYCLE_TIMELINE",
    "LiveRecording",
    "LiveAtlas",
    "LiveError",
    "DEFAULT_URL",
    "viewer_executable",
    "write_atlas_recording",
    "ATLAS_TIMELINE",
    "RecordingNotWritten",
    "abandoned",
    "printable",
]

#: The simulation-time timeline (a duration timeline, seconds).
TIMELINE = "sim_time"
#: The per-cycle timeline (a sequence timeline, k = 0..K).
CYCLE_TIMELINE = "cycle"

#: Length and thickness of the drawn wheels (in the geometry's length unit).
WHEEL_LENGTH = 0.5
WHEEL_RADIUS = 0.09
LINK_RADIUS = 0.045
BODY_RADIUS = 0.05
PATH_RADIUS = 0.015

# colours (RGB) -------------------------------------------------------------------------------------
_BRANCH_COLORS = [(230, 85, 75), (80, 190, 90), (70, 140, 235)]  # branch 1 red, 2 green, 3 blue
_WHEEL_COLOR = (235, 235, 235)
_BODY_COLOR = (245, 180, 40)
_CENTRE_COLOR = (255, 255, 255)
_PATH_COLOR = (0, 200, 220)
_GOAL_COLOR = (255, 60, 200)
_GRID_COLOR = (70, 70, 70)
_X_COLOR = (255, 90, 90)
_Y_COLOR = (90, 255, 90)
_XYZ_COLORS = [(66, 135, 245), (245, 130, 40), (170, 90, 230)]


@dataclass
class RecordingData:
    """Everything a recording shows (pure data; arrays are not modified).

    ``states`` rows are xi = [phi (3N, joint by joint: phi_11 phi_21 phi_31 phi_12 ...), x, y, theta0];
    ``poincare`` rows are xi(kT), k = 0..K.  ``hinge_fixed_point`` is the exact hinge fixed point
    (3(N-1),) = [phi_12, phi_22, phi_32, ...]; with ``contraction_rate`` rho the distance plot shows the
    predicted ``log10(d0) + k log10(rho)``.  ``predicted_displacement`` is (K, 3) or (3,) per cycle,
    [dx, dy, dtheta] in the world frame (rows beyond the K cycles run, e.g. of a run that stopped early,
    are left out; so are values of ``cycle_series`` beyond k = K).  ``phases`` are (cycle at which a phase begins, name).
    ``cycle_series`` are extra per-cycle plots, entity name -> (K+1,) values (non-finite values are
    left out).  ``cycle_times`` (K+1,) are the times of the Poincare samples; if ``None`` they are
    recovered from ``times``/``states`` when the samples are rows of ``states`` (as with
    :func:`trident_cli.dynamics.simulate.simulate`), otherwise the per-cycle data are on the ``cycle``
    timeline only.
    """

    name: str
    geometry: Geometry
    case: int
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    poincare: np.ndarray
    hinge_fixed_point: np.ndarray | None = None
    contraction_rate: float | None = None
    predicted_displacement: np.ndarray | None = None
    requested_displacement: np.ndarray | None = None
    goal: np.ndarray | None = None
    design_log: str = ""
    phases: list[tuple[int, str]] = field(default_factory=list)
    cycle_series: dict[str, np.ndarray] = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    cycle_times: np.ndarray | None = None


# ---------------------------------------------------------------------------------------------------
# pure helpers (no Rerun)
# ---------------------------------------------------------------------------------------------------


def robot_frames(geom: Geometry, states: np.ndarray) -> dict[str, np.ndarray]:
    """World positions of the robot's parts for every state row, vectorised over time.

    Equal to :func:`trident_cli.model.geometry.world_points` row by row: ``states`` (M, 3N+3) ->
    ``centre`` (M, 2), ``vertices`` (M, 3, 2), ``joints`` (M, 3, N+1, 2), ``wheels`` (M, 3, N, 2),
    ``headings`` (M, 3, N) (world headings of the links).
    """
    states = np.asarray(states, dtype=float)
    n = geom.n_shape
    theta = states[:, n + 2]
    centre = states[:, n : n + 2]
    headings = link_headings(geom, states[:, :n]) + theta[:, None, None]  # (M, 3, N)
    e = np.stack([np.cos(headings), np.sin(headings)], axis=-1)  # (M, 3, N, 2)
    va = VERTEX_ANGLES[None, :] + theta[:, None]  # (M, 3)
    vertices = centre[:, None, :] + geom.body_radius * np.stack([np.cos(va), np.sin(va)], axis=-1)
    joints = np.concatenate(
        [vertices[:, :, None, :], vertices[:, :, None, :] + geom.link_length * np.cumsum(e, axis=2)], axis=2
    )
    wheels = joints[:, :, :-1, :] + geom.wheel_offset * e
    return {"centre": centre, "vertices": vertices, "joints": joints, "wheels": wheels, "headings": headings}


def cycle_start_times(times: np.ndarray, states: np.ndarray, poincare: np.ndarray) -> np.ndarray | None:
    """Times of the Poincare samples when they are rows of ``states`` at a fixed stride, else ``None``.

    The samples may start anywhere in ``states`` (e.g. after a lead-in phase), but must then be every
    s-th row, as :func:`trident_cli.dynamics.simulate.simulate` produces them.
    """
    times = np.asarray(times, dtype=float)
    states = np.asarray(states, dtype=float)
    poincare = np.asarray(poincare, dtype=float)
    K = len(poincare) - 1
    if len(times) == 0 or K < 0:
        return None
    starts = np.flatnonzero(np.all(states == poincare[0], axis=1))
    if starts.size == 0:
        return None
    first = int(starts[0])
    if K == 0:
        return times[[first]].copy()
    hits = first + np.flatnonzero(np.all(states[first:] == poincare[1], axis=1))
    for h in hits:
        s = int(h) - first
        if s <= 0 or first + s * K >= len(states):
            continue
        idx = first + np.arange(K + 1) * s
        if np.array_equal(states[idx], poincare):
            return times[idx].copy()
    return None


def _nice_step(span: float, target_lines: int = 8) -> float:
    raw = max(span, 1e-9) / target_lines
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if raw <= m * mag:
            return m * mag
    return 10.0 * mag


def _scene_extent(frames: dict[str, np.ndarray], goal: np.ndarray | None) -> tuple[float, float, float, float]:
    pts = [frames["joints"].reshape(-1, 2), frames["centre"].reshape(-1, 2)]
    if goal is not None:
        pts.append(np.asarray(goal, dtype=float)[None, :2])
    allp = np.concatenate(pts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if allp.size == 0:
        return -1.0, 1.0, -1.0, 1.0
    x0, y0 = allp.min(axis=0)
    x1, y1 = allp.max(axis=0)
    return float(x0), float(x1), float(y0), float(y1)


def _check(data: RecordingData) -> None:
    geom = data.geometry
    n = geom.n_state
    if not isinstance(data.name, str) or not data.name.strip():
        raise ValueError("RecordingData.name must be a non-empty string")
    if data.case not in (1, 2):
        raise ValueError(f"RecordingData.case must be 1 or 2, got {data.case!r}")
    t = np.asarray(data.times)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times must be a non-empty 1-D array, got shape {t.shape}")
    M = t.size
    if np.asarray(data.states).shape != (M, n):
        raise ValueError(f"states must have shape ({M}, {n}), got {np.asarray(data.states).shape}")
    if np.asarray(data.inputs).shape != (M, 3):
        raise ValueError(f"inputs must have shape ({M}, 3), got {np.asarray(data.inputs).shape}")
    P = np.asarray(data.poincare)
    if P.ndim != 2 or P.shape[1] != n or P.shape[0] < 1:
        raise ValueError(f"poincare must have shape (K+1, {n}), got {P.shape}")
    K = P.shape[0] - 1
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("times must be finite and non-decreasing")
    if data.hinge_fixed_point is not None and np.asarray(data.hinge_fixed_point).shape != (3 * (geom.N - 1),):
        raise ValueError(
            f"hinge_fixed_point must have shape ({3 * (geom.N - 1)},), got {np.asarray(data.hinge_fixed_point).shape}"
        )
    if data.predicted_displacement is not None:
        s = np.asarray(data.predicted_displacement).shape
        if not (s == (3,) or (len(s) == 2 and s[1] == 3)):
            raise ValueError(f"predicted_displacement must have shape (3,) or (K, 3), got {s}")
    if data.requested_displacement is not None and np.asarray(data.requested_displacement).shape != (3,):
        raise ValueError("requested_displacement must have shape (3,)")
    if data.goal is not None and np.asarray(data.goal).shape not in ((2,), (3,)):
        raise ValueError("goal must have shape (2,) or (3,)")
    for name, v in data.cycle_series.items():
        if not isinstance(name, str) or not name.strip("/"):
            raise ValueError(f"cycle_series names must be non-empty strings, got {name!r}")
        if np.asarray(v).ndim != 1:
            raise ValueError(f"cycle_series[{name!r}] must be 1-D (one value per cycle), got {np.asarray(v).shape}")
    if data.cycle_times is not None and np.asarray(data.cycle_times).shape != (K + 1,):
        raise ValueError(f"cycle_times must have shape ({K + 1},)")
    for item in data.phases:
        if len(item) != 2 or int(item[0]) != item[0]:
            raise ValueError(f"phases must be (cycle, name) pairs, got {item!r}")


# ---------------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------------


def write_recording(path: Path, data: RecordingData) -> Path:
    """Write ``data`` as a Rerun recording (with its blueprint) to ``path`` and return the path.

    The parent directory is created if missing.  The file is written next to ``path`` under a
    temporary name and renamed onto ``path`` when complete: on any failure the temporary file is
    removed and an existing file at ``path`` is left as it was.
    """
    import rerun as rr

    _check(data)

    def log(rec) -> None:
        ctx = _Context(rr, rec, data)
        rec.send_blueprint(ctx.blueprint(), make_active=False, make_default=True)  # what save(default_blueprint=) sends
        rec.send_recording_name(data.name)
        _log_static(ctx)
        _log_robot(ctx)
        _log_time_series(ctx)
        _log_cycles(ctx)
        _log_text(ctx)

    return _write_atomically(Path(path), data.name, "trident.record", log)


def _write_atomically(path: Path, name: str, context: str, log) -> Path:
    """Run ``log(rec)`` on a new stream that encodes into memory, then write the bytes (:func:`_save_rrd`);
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
        _save_rrd(encoded, path)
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


def _save_rrd(encoded, path: Path) -> None:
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


_COMPUTE = object()


class _Context:
    """What the logging steps share: the stream, the data, derived arrays and the time columns."""

    def __init__(self, rr, rec, data: RecordingData, *, cycle_times=_COMPUTE, styled: set | None = None) -> None:
        self.rr = rr
        self.rec = rec
        self.data = data
        #: entities whose static style was logged (a live recording logs each style once, chunk after chunk)
        self.styled = set() if styled is None else styled
        self.geom = data.geometry
        self.N = data.geometry.N
        self.times = np.asarray(data.times, dtype=float)
        self.states = np.asarray(data.states, dtype=float)
        self.inputs = np.asarray(data.inputs, dtype=float)
        self.poincare = np.asarray(data.poincare, dtype=float)
        self.K = len(self.poincare) - 1
        self.frames = robot_frames(self.geom, self.states)
        if cycle_times is not _COMPUTE:
            ct = cycle_times  # a window of a live recording: the cycle times of the whole run so far
        else:
            ct = (
                data.cycle_times
                if data.cycle_times is not None
                else cycle_start_times(self.times, self.states, self.poincare)
            )
        self.cycle_times = None if ct is None else np.asarray(ct, dtype=float)
        self.extent = _scene_extent(self.frames, data.goal)
        # the cycle index of every sample: rows in ((k-1)T, kT] belong to k, so that at cycle k the
        # robot view shows the state xi(kT) exactly
        self.sample_cycle = (
            None
            if self.cycle_times is None
            else np.searchsorted(self.cycle_times, self.times, side="left").astype(np.int64)
        )
        self.hinge_names = [f"phi_{i + 1}{j + 1}" for j in range(1, self.N) for i in range(3)]
        self.extra_groups = sorted({name.strip("/").split("/")[0] for name in data.cycle_series})

    def style(self, entity: str, archetype) -> None:
        """Log an entity's static style, once."""
        if entity not in self.styled:
            self.styled.add(entity)
            self.rec.log(entity, archetype, static=True)

    # time columns -----------------------------------------------------------------------------
    def sample_index(self, sl: slice = slice(None)) -> list:
        rr = self.rr
        cols = [rr.TimeColumn(TIMELINE, duration=self.times[sl])]
        if self.sample_cycle is not None:
            cols.append(rr.TimeColumn(CYCLE_TIMELINE, sequence=self.sample_cycle[sl]))
        return cols

    def cycle_index(self, ks: np.ndarray) -> list:
        rr = self.rr
        ks = np.asarray(ks, dtype=np.int64)
        cols = [rr.TimeColumn(CYCLE_TIMELINE, sequence=ks)]
        if self.cycle_times is not None and ks.size and ks.max() < len(self.cycle_times):
            cols.append(rr.TimeColumn(TIMELINE, duration=self.cycle_times[ks]))
        return cols

    # the blueprint ----------------------------------------------------------------------------
    def blueprint(self, *, live: bool = False):
        """The layout; ``live``: the time cursor follows the newest data (a provisional live blueprint)."""
        rrb = self.rr.blueprint
        x0, x1, y0, y1 = self.extent
        span = max(x1 - x0, y1 - y0, 1e-6)
        m = 0.08 * span + 0.5
        # the view's frame is the root, where y is mirrored (see the module docstring)
        bounds = rrb.VisualBounds2D(x_range=[x0 - m, x1 + m], y_range=[-(y1 + m), -(y0 - m)])
        from_start = rrb.TimeRangeBoundary.infinite()
        # the path so far: everything from the start up to the time cursor, on either timeline
        ranges = [
            rrb.VisibleTimeRange(tl, start=from_start, end=rrb.TimeRangeBoundary.cursor_relative())
            for tl in (TIMELINE, CYCLE_TIMELINE)
        ]
        robot = rrb.Spatial2DView(
            origin="/",
            contents="+ /world/**",
            name="robot (x right, y up)",
            visual_bounds=bounds,
            overrides={
                "/world/path": rrb.VisibleTimeRanges(ranges),
                "/world/path/cycle_starts": rrb.VisibleTimeRanges(ranges),
            },
        )
        case_label = "base velocity" if self.data.case == 1 else "root rates"
        whole = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())

        def plot(origin: str, name: str, contents=None):
            # every plot shows its whole data range on whichever timeline is active
            kw = {} if contents is None else {"contents": contents}
            return rrb.TimeSeriesView(
                origin=origin,
                name=name,
                axis_x=rrb.TimeAxis(view_range=whole),
                plot_legend=rrb.PlotLegend(corner="RightTop"),
                **kw,
            )

        time_views = [plot(origin="/joints/root", name="root joints phi_i1 [rad]")]
        if self.N > 1:
            time_views.append(plot(origin="/joints/hinge", name="hinge joints phi_ij, j>=2 [rad]"))
        time_views += [
            plot(origin="/pose", contents=["+ /pose/x", "+ /pose/y"], name="position of P: x, y"),
            plot(origin="/pose", contents=["+ /pose/theta0"], name="heading theta0 [rad]"),
            plot(origin="/inputs", name=f"inputs u ({case_label})"),
        ]
        cycle_views = []
        if self.K >= 1 or self.data.cycle_series:
            if self.N > 1:
                cycle_views.append(
                    plot(origin="/cycles/hinge", name="hinges at the Poincare section (k-th cycle start) [rad]")
                )
            if self.data.hinge_fixed_point is not None or "distance" in self.extra_groups:
                cycle_views.append(
                    plot(
                        origin="/cycles/distance", name="log10 |phi.2(kT) - phi.2*| (distance to the hinge fixed point)"
                    )
                )
            if self.K >= 1:
                cycle_views += [
                    plot(
                        origin="/cycles/displacement",
                        contents=["+ /cycles/displacement/dx/**", "+ /cycles/displacement/dy/**"],
                        name="displacement per cycle: dx, dy (world)",
                    ),
                    plot(origin="/cycles/displacement/dtheta", name="displacement per cycle: dtheta0 [rad]"),
                ]
            if self.data.phases:
                cycle_views.append(plot(origin="/cycles/phase", name="phase"))
            covered = {str(v.origin) for v in cycle_views if v.contents == "$origin/**"}
            for g in self.extra_groups:
                if f"/cycles/{g}" in covered:
                    continue  # e.g. "distance/..." joins the distance plot
                names = sorted(n.strip("/") for n in self.data.cycle_series if n.strip("/").split("/")[0] == g)
                cycle_views.append(plot(origin=f"/cycles/{g}", name=g, contents=[f"+ /cycles/{n}" for n in names]))
        notes = rrb.Tabs(
            rrb.TextDocumentView(origin="/design", name="design"),
            rrb.TextLogView(origin="/log", name="log"),
        )
        tabs = [rrb.Grid(*time_views, grid_columns=2, name="motion (sim_time)")]
        if cycle_views:
            tabs.append(rrb.Grid(*cycle_views, grid_columns=2, name="limit cycle (per cycle)"))
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(robot, notes, row_shares=[2.6, 1.4]),
                rrb.Tabs(*tabs, active_tab=0),
                column_shares=[1.15, 1.0],
            ),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="expanded", timeline=TIMELINE, play_state="following" if live else "paused"),
        )


# the logging steps ------------------------------------------------------------------------------


def _strips_column(rr, strips: np.ndarray):
    """A LineStrips2D strips column of one strip per row, ``strips`` (rows, points, 2).

    Built directly as an Arrow list array (about ten times faster than ``LineStrips2D.columns``);
    falls back to ``LineStrips2D.columns`` if this Rerun's component type differs.
    """
    import pyarrow as pa

    rows, npts, _ = strips.shape
    batch_type = rr.components.LineStrip2DBatch._ARROW_DATATYPE
    try:
        flat = pa.array(np.ascontiguousarray(strips, dtype=np.float32).reshape(-1), type=pa.float32())
        points = pa.FixedSizeListArray.from_arrays(flat, type=batch_type.value_type)
        offsets = pa.array(np.arange(0, rows * npts + 1, npts, dtype=np.int32))
        arr = pa.ListArray.from_arrays(offsets, points, type=batch_type)
    except (pa.ArrowException, AttributeError, TypeError, ValueError):
        return rr.LineStrips2D.columns(strips=strips)
    return [rr.ComponentColumn(rr.LineStrips2D.descriptor_strips(), rr.components.LineStrip2DBatch(arr))]


def _log_transform(ctx: _Context) -> None:
    ctx.style("world", ctx.rr.Transform3D(scale=[1.0, -1.0, 1.0]))


def _log_static(ctx: _Context) -> None:
    rr, rec, data = ctx.rr, ctx.rec, ctx.data
    _log_transform(ctx)
    x0, x1, y0, y1 = ctx.extent
    span = max(x1 - x0, y1 - y0, 1e-6)
    m = 0.08 * span + 0.5
    step = _nice_step(span + 2 * m)
    gx = np.arange(math.floor((x0 - m) / step), math.ceil((x1 + m) / step) + 1) * step
    gy = np.arange(math.floor((y0 - m) / step), math.ceil((y1 + m) / step) + 1) * step
    lines = [[[x, gy[0]], [x, gy[-1]]] for x in gx] + [[[gx[0], y], [gx[-1], y]] for y in gy]
    rec.log(
        "world/grid",
        rr.LineStrips2D(lines, colors=[_GRID_COLOR], radii=rr.Radius.ui_points(0.5), draw_order=0.0),
        static=True,
    )

    def fmt(v: float) -> str:
        return f"{v:g}"

    # coordinate labels just inside the framed region (the blueprint's visual bounds), true values
    lx = [x for x in gx if x0 - m < x < x1 + m]
    ly = [y for y in gy if y0 - 0.3 * m < y < y1 + m]
    labels = [f"x={fmt(x)}" for x in lx] + [f"y={fmt(y)}" for y in ly]
    pos = [[x, y0 - 0.45 * m] for x in lx] + [[x0 - 0.7 * m, y] for y in ly]
    rec.log(
        "world/grid/labels",
        rr.Points2D(pos, labels=labels, colors=[(150, 150, 150)], radii=rr.Radius.ui_points(0.01), show_labels=True),
        static=True,
    )
    # the +x / +y directions, in the upper right corner of the framed region (clear of the start pose)
    a = 0.8 * step
    o = [x1 + m - 1.3 * a, y1 + m - 1.3 * a]
    rec.log(
        "world/axes",
        rr.Arrows2D(
            vectors=[[a, 0.0], [0.0, a]],
            origins=[o, o],
            colors=[_X_COLOR, _Y_COLOR],
            labels=["+x", "+y"],
            radii=rr.Radius.ui_points(2.0),
            show_labels=True,
            draw_order=5.0,
        ),
        static=True,
    )
    if data.goal is not None:
        g = np.asarray(data.goal, dtype=float)
        rec.log(
            "world/goal",
            rr.Points2D([g[:2]], labels=["goal"], colors=[_GOAL_COLOR], radii=0.25, show_labels=True, draw_order=15.0),
            static=True,
        )
        if g.shape == (3,):
            rec.log(
                "world/goal/heading",
                rr.Arrows2D(
                    vectors=[[1.5 * math.cos(g[2]), 1.5 * math.sin(g[2])]],
                    origins=[g[:2]],
                    colors=[_GOAL_COLOR],
                    radii=rr.Radius.ui_points(2.0),
                    draw_order=15.0,
                ),
                static=True,
            )


def _log_robot(ctx: _Context, start: int = 0, k_start: int = 0) -> None:
    """The robot's rows ``start ..`` (and the cycle starts ``k_start ..``), their styles once."""
    rr, rec, N = ctx.rr, ctx.rec, ctx.N
    f = {key: v[start:] for key, v in ctx.frames.items()}
    index = ctx.sample_index(slice(start, None))
    if len(f["centre"]):
        # the body: a closed triangle through the three root joints
        v = f["vertices"]
        body = np.concatenate([v, v[:, :1]], axis=1)
        ctx.style(
            "world/robot/body", rr.LineStrips2D.from_fields(colors=[_BODY_COLOR], radii=BODY_RADIUS, draw_order=30.0)
        )
        rec.send_columns("world/robot/body", indexes=index, columns=_strips_column(rr, body))
        ctx.style(
            "world/robot/vertices",
            rr.Points2D.from_fields(
                labels=["1", "2", "3"], colors=[_BODY_COLOR], radii=0.09, show_labels=True, draw_order=31.0
            ),
        )
        rec.send_columns(
            "world/robot/vertices",
            indexes=index,
            columns=rr.Points2D.columns(positions=v.reshape(-1, 2)).partition(np.full(len(v), 3)),
        )
        ctx.style(
            "world/robot/centre",
            rr.Points2D.from_fields(colors=[_CENTRE_COLOR], radii=0.1, labels=["P"], draw_order=32.0),
        )
        rec.send_columns("world/robot/centre", indexes=index, columns=rr.Points2D.columns(positions=f["centre"]))
        j, w, h = f["joints"], f["wheels"], f["headings"]
        half = 0.5 * WHEEL_LENGTH * np.stack([np.cos(h), np.sin(h)], axis=-1)
        for i in range(3):
            color = _BRANCH_COLORS[i]
            for k in range(N):
                link = f"world/robot/branch{i + 1}/link{k + 1}"
                ctx.style(link, rr.LineStrips2D.from_fields(colors=[color], radii=LINK_RADIUS, draw_order=40.0))
                rec.send_columns(link, indexes=index, columns=_strips_column(rr, j[:, i, k : k + 2, :]))
                wheel = f"world/robot/branch{i + 1}/wheel{k + 1}"
                seg = np.stack([w[:, i, k] - half[:, i, k], w[:, i, k] + half[:, i, k]], axis=1)
                ctx.style(
                    wheel, rr.LineStrips2D.from_fields(colors=[_WHEEL_COLOR], radii=WHEEL_RADIUS, draw_order=45.0)
                )
                rec.send_columns(wheel, indexes=index, columns=_strips_column(rr, seg))
    # the path of P so far: one segment per sample (from the one before), shown from the start up to the cursor
    c = ctx.frames["centre"]
    ctx.style("world/path", rr.LineStrips2D.from_fields(colors=[_PATH_COLOR], radii=PATH_RADIUS, draw_order=20.0))
    first = max(start, 1)
    if len(c) > first:
        seg = np.stack([c[first - 1 : -1], c[first:]], axis=1)
        rec.send_columns("world/path", indexes=ctx.sample_index(slice(first, None)), columns=_strips_column(rr, seg))
    # P at the start of every cycle (the Poincare samples), shown the same way
    if ctx.K >= 1 and ctx.K >= k_start:
        ix = ctx.geom.ix
        ctx.style(
            "world/path/cycle_starts", rr.Points2D.from_fields(colors=[(190, 250, 255)], radii=0.05, draw_order=21.0)
        )
        rec.send_columns(
            "world/path/cycle_starts",
            indexes=ctx.cycle_index(np.arange(k_start, ctx.K + 1)),
            columns=rr.Points2D.columns(positions=ctx.poincare[k_start:, ix : ix + 2]),
        )


def _series(
    ctx: _Context,
    entity: str,
    name: str,
    color,
    index,
    values,
    *,
    width: float = 1.5,
    points: bool = False,
    step: bool = False,
) -> None:
    rr, rec = ctx.rr, ctx.rec
    if points:
        ctx.style(entity, rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[2.5]))
    else:
        kw = {"interpolation_mode": "StepAfter"} if step else {}
        # zoomed out, many samples share a pixel: show their min-max envelope, not their average
        # (which would flatten the oscillation within a cycle)
        ctx.style(
            entity, rr.SeriesLines(names=[name], colors=[color], widths=[width], aggregation_policy="MinMax", **kw)
        )
    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def _log_time_series(ctx: _Context, start: int = 0) -> None:
    N, S, U = ctx.N, ctx.states[start:], ctx.inputs[start:]
    if not len(S):
        return
    index = [ctx.rr.TimeColumn(TIMELINE, duration=ctx.times[start:])]
    for jj in range(N):
        for i in range(3):
            label = f"phi_{i + 1}{jj + 1}"
            group = "root" if jj == 0 else "hinge"
            color = _shade(_BRANCH_COLORS[i], jj)
            _series(ctx, f"joints/{group}/{label}", f"{label} [rad]", color, index, S[:, 3 * jj + i])
    ix = ctx.geom.ix
    _series(ctx, "pose/x", "x", _XYZ_COLORS[0], index, S[:, ix])
    _series(ctx, "pose/y", "y", _XYZ_COLORS[1], index, S[:, ix + 1])
    _series(ctx, "pose/theta0", "theta0 [rad]", _XYZ_COLORS[2], index, S[:, ix + 2])
    if ctx.data.case == 1:
        names = ["dx/dt", "dy/dt", "dtheta0/dt [rad/s]"]
        colors = _XYZ_COLORS
    else:
        names = [f"dphi_{i + 1}1/dt [rad/s]" for i in range(3)]
        colors = _BRANCH_COLORS
    for k in range(3):
        _series(ctx, f"inputs/u{k + 1}", f"u{k + 1} = {names[k]}", colors[k], index, U[:, k])


def _shade(color, level: int):
    """A lighter shade of ``color`` for deeper joints / predictions."""
    t = min(0.55, 0.28 * level)
    return tuple(int(round(c + (255 - c) * t)) for c in color)


def _log_cycles(ctx: _Context, k_start: int = 0, final: bool = True) -> None:
    """The per-cycle data: the Poincare samples ``k_start ..`` (and the displacements they complete) and,
    when ``final``, what needs the whole run (fixed point, distances, predictions, phases, extra series)."""
    data, N, K, P = ctx.data, ctx.N, ctx.K, ctx.poincare
    ks = np.arange(K + 1)
    all_idx = ctx.cycle_index(ks)
    if K >= 1 and N > 1:
        fixed = None if data.hinge_fixed_point is None or not final else np.asarray(data.hinge_fixed_point, dtype=float)
        ends = ctx.cycle_index(np.array([0, K]))
        new = ctx.cycle_index(ks[k_start:])
        for h, label in enumerate(ctx.hinge_names):
            i = h % 3
            level = h // 3  # 0 for phi_i2, 1 for phi_i3, ...
            if k_start <= K:
                _series(
                    ctx,
                    f"cycles/hinge/{label}",
                    f"{label}(kT) [rad]",
                    _shade(_BRANCH_COLORS[i], level),
                    new,
                    P[k_start:, 3 + h],
                    points=True,
                )
            if fixed is not None:
                _series(
                    ctx,
                    f"cycles/hinge/{label}_fixed",
                    f"{label}* [rad]",
                    _shade(_BRANCH_COLORS[i], level + 2),
                    ends,
                    [fixed[h], fixed[h]],
                    width=1.0,
                )
        if fixed is not None:
            d = np.linalg.norm(wrap(P[:, 3 : 3 * N] - fixed[None, :]), axis=1)
            with np.errstate(divide="ignore"):
                ld = np.log10(d)
            ok = np.isfinite(ld)
            if ok.any():
                _series(
                    ctx,
                    "cycles/distance/log10_measured",
                    "measured",
                    (240, 240, 240),
                    ctx.cycle_index(ks[ok]),
                    ld[ok],
                    width=2.0,
                )
            rho = data.contraction_rate
            if rho is not None and np.isfinite(rho) and rho > 0 and d[0] > 0:
                pred = math.log10(d[0]) + ks * math.log10(rho)
                _series(
                    ctx,
                    "cycles/distance/log10_predicted",
                    f"predicted: log10 d0 + k log10 rho, rho={rho:.4g}",
                    (250, 160, 60),
                    all_idx,
                    pred,
                    width=1.5,
                )
    if K >= 1:
        ix = ctx.geom.ix
        meas = P[1:, ix : ix + 3] - P[:-1, ix : ix + 3]
        kc = ks[:-1]
        d0 = max(k_start - 1, 0)  # displacement k needs sample k + 1: the ones the new samples complete
        idx = ctx.cycle_index(kc[d0:])
        pred = None
        if data.predicted_displacement is not None and final:
            pd = np.asarray(data.predicted_displacement, dtype=float)
            # a run that stopped early has fewer cycles than were planned: show the ones it made
            pred = np.broadcast_to(pd, (K, 3)) if pd.ndim == 1 else pd[:K]
        req = (
            None
            if data.requested_displacement is None or not final
            else np.asarray(data.requested_displacement, dtype=float)
        )
        ends = ctx.cycle_index(np.array([0, K - 1])) if K > 1 else ctx.cycle_index(kc)
        for c, (key, unit) in enumerate([("dx", ""), ("dy", ""), ("dtheta", " [rad]")]):
            color = _XYZ_COLORS[c]
            if d0 < K:
                _series(
                    ctx,
                    f"cycles/displacement/{key}/measured",
                    f"{key} measured{unit}",
                    color,
                    idx,
                    meas[d0:, c],
                    width=2.0,
                )
            if pred is not None and len(pred):
                _series(
                    ctx,
                    f"cycles/displacement/{key}/predicted",
                    f"{key} predicted{unit}",
                    _shade(color, 2),
                    ctx.cycle_index(kc[: len(pred)]),
                    pred[:, c],
                    width=1.2,
                )
            if req is not None:
                vals = [req[c]] * (2 if K > 1 else 1)
                _series(
                    ctx,
                    f"cycles/displacement/{key}/requested",
                    f"{key} requested{unit}",
                    (200, 200, 200),
                    ends,
                    vals,
                    width=1.0,
                )
    if not final:
        return
    if data.phases:
        starts = sorted((int(k), str(name)) for k, name in data.phases)
        phase_of = np.full(K + 1, np.nan)
        for p, (k0, _) in enumerate(starts):
            phase_of[ks >= k0] = p
        ok = np.isfinite(phase_of)
        legend = ", ".join(f"{p}={name}" for p, (_, name) in enumerate(starts))
        if ok.any():
            _series(
                ctx,
                "cycles/phase",
                f"phase ({legend})",
                (220, 220, 120),
                ctx.cycle_index(ks[ok]),
                phase_of[ok],
                step=True,
            )
        rr = ctx.rr
        pk = np.array([k for k, _ in starts], dtype=np.int64)
        inside = (pk >= 0) & (pk <= max(K, 0))
        if inside.any():
            texts = [f"cycle {k}: phase '{name}' begins" for (k, name), keep in zip(starts, inside) if keep]
            ctx.rec.send_columns(
                "log/phases",
                indexes=ctx.cycle_index(pk[inside]),
                columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)),
            )
    for name, values in data.cycle_series.items():
        v = np.asarray(values, dtype=float)[: K + 1]  # value k at cycle k; beyond the run's K: left out
        ok = np.isfinite(v)
        if ok.any():
            ent = "cycles/" + name.strip("/")
            _series(ctx, ent, name.strip("/").split("/")[-1], (180, 220, 255), ctx.cycle_index(ks[: len(v)][ok]), v[ok])


_LEVELS = {"ok": "INFO", "interrupted": "WARN"}


def _design_markdown(ctx: _Context) -> str:
    d, g = ctx.data, ctx.geom
    case = "1 (reshape: u = base velocity)" if d.case == 1 else "2 (translate: u = root joint rates)"
    lines = [
        f"# {d.name}",
        "",
        f"**status:** `{d.status}`" + (f" -- {d.message}" if d.message else ""),
        "",
        f"- case {case}",
        f"- geometry: body radius {g.body_radius:g}, link length {g.link_length:g}, wheel offset "
        f"{g.wheel_offset:g}, {g.N} link(s) per branch",
        f"- {len(ctx.times)} samples, t = {ctx.times[0]:g} .. {ctx.times[-1]:g} s; {ctx.K} cycle(s)",
    ]
    if d.contraction_rate is not None:
        lines.append(f"- predicted contraction rate rho = {d.contraction_rate:.6g}")
    if d.phases:
        lines.append("- phases: " + ", ".join(f"'{n}' from cycle {int(k)}" for k, n in sorted(d.phases)))
    lines += [
        "",
        "Robot view: +x right, +y up (world coordinates; the view is mirrored for Rerun's y-down 2D views).",
    ]
    if d.design_log.strip():
        lines += ["", "## Design", "", d.design_log.strip()]
    return "\n".join(lines) + "\n"


def _log_text(ctx: _Context) -> None:
    rr, rec, d = ctx.rr, ctx.rec, ctx.data
    rec.log("design", rr.TextDocument(_design_markdown(ctx), media_type=rr.MediaType.MARKDOWN), static=True)
    # the status arrives with the last sample (a text log view lists temporal rows only)
    level = _LEVELS.get(d.status, "ERROR")
    text = f"status {d.status}" + (f": {d.message}" if d.message else "")
    index = [rr.TimeColumn(TIMELINE, duration=ctx.times[-1:])]
    last = ctx.K if ctx.sample_cycle is None else max(ctx.K, int(ctx.sample_cycle[-1]))
    index.append(rr.TimeColumn(CYCLE_TIMELINE, sequence=[last]))
    rec.send_columns("log/status", indexes=index, columns=rr.TextLog.columns(text=[text], level=[level]))


# ---------------------------------------------------------------------------------------------------
# live streaming: the same recording, sent while the run goes
# ---------------------------------------------------------------------------------------------------

#: Rerun's local gRPC address (what a viewer started with `rerun` listens on).
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
#: The longest pause between two live emissions while rows arrive (seconds).
LIVE_EMIT_S = 0.1


class LiveError(InvalidInput):
    """A viewer cannot be reached, started or served (before anything ran): bad input, exit 2 at the CLI."""


def viewer_executable() -> str | None:
    """The ``rerun`` viewer that comes with rerun-sdk: next to the running Python, else on PATH."""
    import shutil
    import sys

    for name in ("rerun", "rerun.exe"):
        sibling = Path(sys.executable).with_name(name)
        if sibling.exists():
            return str(sibling)
    return shutil.which("rerun")


def printable(text: str) -> str:
    """``text`` with its control characters (newlines, tabs, escapes, ...) written as escapes: one line, always."""
    import unicodedata

    return "".join(
        c if unicodedata.category(c)[0] != "C" else c.encode("unicode_escape").decode("ascii") for c in str(text)
    )


def _grpc_address(url: str) -> tuple[str, int]:
    """(host, port) of a ``rerun://``, ``rerun+http://`` or ``rerun+https://`` URL ending in ``/proxy``."""
    from urllib.parse import urlsplit

    if printable(url) != url:  # (urlsplit would drop a newline or a tab silently; Rerun would not)
        raise LiveError(
            f"--url {printable(url)}: the address holds a control character (shown escaped); give "
            f"one like {DEFAULT_URL}."
        )
    try:
        u = urlsplit(url)
        port = u.port
    except ValueError as e:
        raise LiveError(f"--url {url}: not a Rerun address ({e}); give e.g. {DEFAULT_URL}.") from None
    if u.scheme not in ("rerun", "rerun+http", "rerun+https") or not u.hostname or u.path.rstrip("/") != "/proxy":
        raise LiveError(
            f"--url {url}: not a Rerun viewer address; give one of the form {DEFAULT_URL} "
            "(scheme rerun://, rerun+http:// or rerun+https://, path /proxy)."
        )
    return u.hostname, port or (443 if u.scheme == "rerun+https" else 9876 if u.scheme == "rerun" else 80)


def _reachable(host: str, port: int, timeout: float) -> str | None:
    """None if something accepts a TCP connection at host:port, else the reason."""
    import socket

    try:
        with socket.create_connection((host, port), timeout=timeout):
            return None
    except OSError as e:
        return e.strerror or str(e) or type(e).__name__


#: HTTP/2's connection preface and an empty SETTINGS frame: how a gRPC client (Rerun's SDK) opens a connection.
_H2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _handshake(host: str, port: int, timeout: float, tls: bool = False) -> str | None:
    """None if a gRPC server (what a Rerun viewer is: gRPC over HTTP/2) answers at host:port, else the reason.

    A server of HTTP/2 must answer the client's preface with its own SETTINGS frame first (RFC 9113,
    Sec. 3.4); an HTTP/1 server, a socket that closes, sends anything else or stays silent for ``timeout``
    seconds is not a viewer, whatever accepts the TCP connection."""
    import socket

    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as e:
        return e.strerror or str(e) or type(e).__name__
    try:
        if tls:
            import ssl

            ctx = ssl.create_default_context()
            ctx.set_alpn_protocols(["h2"])
            sock = ctx.wrap_socket(sock, server_hostname=host)
        sock.sendall(_H2_HELLO)
        got = b""
        while len(got) < 9:
            sock.settimeout(max(deadline - time.monotonic(), 0.001))
            part = sock.recv(9 - len(got))
            if not part:
                return (
                    "something accepts connections there but closed this one without answering"
                    if not got
                    else f"something there answered {printable(got.decode('latin-1'))!r} and closed the connection"
                )
            got += part
    except TimeoutError:
        return f"something accepts connections there but sent nothing within {timeout:g} s"
    except OSError as e:
        return f"the connection failed: {e.strerror or e}"
    finally:
        sock.close()
    if got[3] != 0x04 or got[4] & 0x1 or got[5:9] != bytes(4):  # type SETTINGS, not an ACK, on stream 0
        hint = " (an HTTP/1 server?)" if got.startswith(b"HTTP/") else ""
        return (
            f"what answers there does not speak gRPC (HTTP/2){hint}: its first bytes were "
            f"{printable(got.decode('latin-1'))!r}"
        )
    return None


#: Streams whose closing was given up (still blocked inside Rerun; see :func:`abandoned`).
_ABANDONED: list = []
#: The longest wait for a viewer to take the last data, and then to close its connection (seconds).
LIVE_FLUSH_S = 5.0
LIVE_CLOSE_S = 3.0


def abandoned() -> int:
    """How many viewer streams could not be closed within their bound (their Rerun threads still block).

    A process with such a stream must end with ``os._exit`` once it has said what it has to say: Rerun's own
    exit handler would wait on the stream for ever."""
    return len(_ABANDONED)


def _bounded(call, seconds: float, stop=None) -> str | None:
    """Run ``call()`` in a daemon thread, waiting at most ``seconds`` (less if ``stop()`` becomes true): None
    if it returned, else why not ("timeout", "stopped" or its error).  Rerun's blocking calls release the GIL,
    so the main thread waits here in short steps and a signal's handler runs at once; a call given up keeps
    its stream alive in :data:`_ABANDONED` and Rerun's exit handler is unregistered (it would wait for it)."""
    import threading

    box: dict = {}

    def run() -> None:
        try:
            call()
        except Exception as e:  # noqa: BLE001 - reported to the caller
            box["error"] = e

    th = threading.Thread(target=run, name="trident-rerun-wait", daemon=True)
    th.start()
    deadline = time.monotonic() + seconds
    why = "timeout"
    try:
        while th.is_alive():
            th.join(0.02)
            if stop is not None and stop():
                why = "stopped"
                break
            if time.monotonic() >= deadline:
                break
    finally:
        if th.is_alive():
            import rerun as rr

            _ABANDONED.append(call)
            rr.unregister_shutdown()
    if th.is_alive():
        return why
    return None if "error" not in box else (str(box["error"]) or type(box["error"]).__name__)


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


class LiveRecording:
    """A recording streamed to a Rerun viewer while the run goes, and written to a file at the same time.

    One logging call goes to two :class:`rerun.RecordingStream` objects with the same application and
    recording id: one encodes into memory (written to ``path`` by :meth:`finish`, as :func:`write_recording`
    writes: a temporary file, checked, renamed), the other streams to the viewer (``connect``: a running viewer's gRPC
    address; ``spawn``: a viewer started here; ``serve``: a gRPC server and a web viewer hosted here).  So the
    file and the stream hold the same rows and the same blueprints.  What is sent when:

    * :meth:`start` -- the recording name, the mirrored world frame and a provisional blueprint (the layout
      of what the run is expected to show);
    * :meth:`progress` -- planning progress, as text (``log/planning``, on ``sim_time`` at the start and on
      the ``planning`` sequence timeline);
    * :meth:`add` -- the trajectory and the Poincare samples as the simulation produces
      them, sent at most every :data:`LIVE_EMIT_S` seconds: the robot, its path, the time series, the hinges
      at the section, the displacement per cycle (rows that may still change -- the last one -- wait);
    * :meth:`finish` -- with the run's :class:`RecordingData`: the rows not yet sent, everything that needs
      the whole run (grid, goal, fixed point, distances, predictions, phases, design, status) and the final
      blueprint (the same as :func:`write_recording`'s).  The rows sent before must be the beginning of the
      data's rows; they are checked, and a difference is reported in :attr:`warnings`.

    A viewer that goes away mid-run is noticed (its address stops answering, or a flush fails): the stream
    to it stops, the run and the file go on, and a warning says so (:attr:`warnings`, and ``on_warning``).
    ``connect`` must answer as a gRPC server before anything runs (:func:`_handshake`), so that a socket
    which only accepts is not taken for a viewer.  Every wait on the viewer is bounded (:data:`LIVE_FLUSH_S`,
    :data:`LIVE_CLOSE_S`) and ends early when ``stop()`` becomes true (e.g. a signal arrived); :attr:`stopped`
    then says so.  The file's bytes are encoded in memory and written by :func:`_save_rrd` at :meth:`finish`.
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
        import rerun as rr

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
        cfg = rr.ChunkBatcherConfig(flush_tick=LIVE_EMIT_S)
        if connect:
            self.url = connect
            self._address = _grpc_address(connect)
            why = _handshake(*self._address, probe_timeout, tls=connect.startswith("rerun+https:"))
            if why is not None:
                raise LiveError(
                    f"--connect: no Rerun viewer answers at {connect} ({why}). Start one first "
                    f"(`rerun` listens on {DEFAULT_URL}), give its address with --url, or use --spawn "
                    "to start one, or --serve for a web viewer. Nothing was run."
                )
        elif spawn:
            exe = viewer_executable()
            if exe is None:
                raise LiveError(
                    "--spawn: the Rerun viewer executable `rerun` (part of rerun-sdk) was found neither "
                    "next to this Python nor on PATH; reinstall rerun-sdk, or start a viewer yourself "
                    "and use --connect. Nothing was run."
                )
            self.url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
            self._address = ("127.0.0.1", grpc_port)
            if _reachable(*self._address, 0.5) is None:  # something listens there: use it if it is a viewer
                why = _handshake(*self._address, probe_timeout)
                if why is not None:
                    raise LiveError(
                        f"--spawn: port {grpc_port} is taken, and not by a Rerun viewer ({why}); stop "
                        "what listens there or choose another --grpc-port. Nothing was run."
                    )
            else:
                try:
                    # (spawn() reads whether logging is enabled from a recording: give it one, not the global)
                    rr.spawn(
                        port=grpc_port,
                        connect=False,
                        executable_path=exe,
                        detach_process=True,
                        recording=rr.RecordingStream(name, recording_id=rid),
                    )
                except Exception as e:  # noqa: BLE001 - whatever the spawn says, one paragraph for the user
                    raise LiveError(
                        f"--spawn: could not start the Rerun viewer {exe} ({e}). Nothing was run."
                    ) from None
                why = _reachable(*self._address, probe_timeout) or _handshake(*self._address, probe_timeout)
                if why is not None:
                    raise LiveError(
                        f"--spawn: the Rerun viewer {exe} did not start listening on {self.url} ({why}): "
                        "is there no display (DISPLAY, WAYLAND_DISPLAY) or no graphics driver? On a machine "
                        "without a display use --serve and open its URL elsewhere. Nothing was run."
                    )
        try:
            if self.kind is not None:
                self._viewer = rr.RecordingStream(name, recording_id=rid, batcher_config=cfg)
                if self.kind == "serve":
                    for port, what in ((grpc_port, "gRPC"), (web_port, "web viewer")):
                        if _reachable("127.0.0.1", port, 0.3) is None:
                            raise LiveError(
                                f"--serve: port {port} (for the {what}) is already in use; stop what "
                                "listens there or choose other ports (--grpc-port, --web-port). "
                                "Nothing was run."
                            )
                    self.url = self._viewer.serve_grpc(grpc_port=grpc_port)
                    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.url)
                    from urllib.parse import quote

                    self.web_url = f"http://127.0.0.1:{web_port}/?url={quote(self.url, safe='')}"
                else:
                    self._viewer.connect_grpc(self.url)
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = rr.RecordingStream(name, recording_id=rid, batcher_config=cfg)
                self._encoded = self._file.binary_stream()
        except LiveError:
            self.close()
            raise
        except Exception as e:  # noqa: BLE001
            self.close()
            raise LiveError(f"could not open the live stream ({type(e).__name__}: {e}). Nothing was run.") from None
        self.rec = _Tee([s for s in (self._file, self._viewer) if s is not None])
        self.styled: set = set()
        self._n = 0  # rows known (the last one may still change)
        self._sent = 0  # rows sent
        self._k_sent = 0  # Poincare samples sent (0 until there is a complete cycle)
        self._T = np.empty(0)
        self._X = np.empty((0, 0))
        self._U = np.empty((0, 3))
        self._P: list[np.ndarray] = []
        self._sent_cycle: list[np.ndarray] = []
        self._last_emit = 0.0
        self._planning = 0
        self._data: RecordingData | None = None

    # ----------------------------------------------------------------------------------------------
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
        """:func:`_bounded` with this stream's ``stop``; notes in :attr:`stopped` a wait that it cut short."""
        why = _bounded(call, seconds, self.stop)
        if why == "stopped":
            self.stopped = True
        return why

    def _check_viewer(self) -> None:
        if self._viewer is None or self._address is None:
            return
        why = _reachable(*self._address, 0.5)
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

    # ----------------------------------------------------------------------------------------------
    def start(self, preview: RecordingData) -> None:
        """The recording's name, the world frame and a provisional blueprint from ``preview`` (what the run is
        expected to show: its start posture, the expected extent, the planned cycles)."""
        import rerun as rr

        ctx = _Context(rr, self.rec, preview, styled=self.styled)
        self.rec.send_recording_name(self.name)
        _log_transform(ctx)
        self.rec.send_blueprint(ctx.blueprint(live=True), make_active=True, make_default=True)
        self._geom, self._case = preview.geometry, preview.case
        n = preview.geometry.n_state
        self._X = np.empty((0, n))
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
            end = first + len(t)
            if end > len(self._T):
                cap = max(end, 2 * len(self._T), 256)
                T, X, U = np.empty(cap), np.empty((cap, self._X.shape[1])), np.empty((cap, 3))
                T[: self._n], X[: self._n], U[: self._n] = self._T[: self._n], self._X[: self._n], self._U[: self._n]
                self._T, self._X, self._U = T, X, U
            self._T[first:end], self._X[first:end], self._U[first:end] = t, xi, u
            self._n = end
        if k0 is not None:
            if int(k0) < self._k_sent:
                raise ValueError(f"Poincare samples from {k0}: samples up to {self._k_sent} were sent already")
            del self._P[int(k0) :]
            self._P.extend(np.array(row, dtype=float) for row in np.asarray(poincare, dtype=float))
        if emit:
            self._maybe_emit()

    def send(self) -> None:
        """Send what is known now (e.g. when a simulation ended), whenever the last emission was."""
        if not self._finished:
            self._maybe_emit(force=True)

    @property
    def known(self) -> tuple[int, int]:
        """(trajectory rows, Poincare samples) received so far."""
        return self._n, len(self._P)

    def _maybe_emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_emit < LIVE_EMIT_S:
            return
        self._last_emit = now
        self._emit()
        self._flush()
        self._check_viewer()

    def _emit(self) -> None:
        """Send the rows known except the last (it may change) and the Poincare samples known."""
        import rerun as rr

        settled = self._n - 1
        if settled <= self._sent and len(self._P) <= self._k_sent:
            return
        T, X = self._T[: self._n], self._X[: self._n]
        P = np.array(self._P) if self._P else np.empty((0, X.shape[1]))
        ct = cycle_start_times(T, X, P) if len(P) else None
        a0 = max(self._sent - 1, 0)
        hi = max(settled, self._sent)
        win = RecordingData(
            name=self.name,
            geometry=self._geom,
            case=self._case,
            times=T[a0:hi],
            states=X[a0:hi],
            inputs=self._U[a0:hi],
            poincare=P if len(P) else X[:1],
        )
        ctx = _Context(rr, self.rec, win, cycle_times=ct, styled=self.styled)
        start = self._sent - a0
        if hi > self._sent:
            _log_robot(ctx, start=start, k_start=self._k_sent if len(P) else 10**12)
            _log_time_series(ctx, start=start)
            self._sent_cycle.append(
                np.full(hi - self._sent, -1) if ctx.sample_cycle is None else ctx.sample_cycle[start:]
            )
            self._sent = hi
        elif len(P):
            _log_robot(ctx, start=len(ctx.times), k_start=self._k_sent)
        if len(P) >= 2:
            _log_cycles(ctx, k_start=self._k_sent, final=False)
            self._k_sent = len(P)

    # ----------------------------------------------------------------------------------------------
    def finish(self, data: RecordingData) -> Path | None:
        """Send what is left of ``data`` and the final blueprint; write the file (renamed onto ``path``) and
        return its path (None without a file).  The viewer stream stays open until :meth:`close`."""
        import rerun as rr
        from rerun.error_utils import catch_and_log_exceptions

        _check(data)
        if self._finished:
            raise RuntimeError("this live recording is finished already")
        self._finished = True
        try:
            with catch_and_log_exceptions(context="trident.record.live", strict=True):
                ctx = _Context(rr, self.rec, data, styled=self.styled)
                n, k = self._sent, self._k_sent
                same = (
                    len(ctx.times) >= n
                    and np.array_equal(ctx.times[:n], self._T[:n])
                    and np.array_equal(ctx.states[:n], self._X[:n])
                    and np.array_equal(ctx.inputs[:n], self._U[:n])
                    and (k == 0 or np.array_equal(ctx.poincare[:k], np.array(self._P[:k])))
                )
                if same and n:
                    sent_cycle = np.concatenate(self._sent_cycle)
                    mine = np.full(n, -1) if ctx.sample_cycle is None else ctx.sample_cycle[:n]
                    same = np.array_equal(sent_cycle, mine)
                if not same:
                    self.warn(
                        "the live stream's first samples differ from the run's final data (a bug in trident; "
                        "please report it): the recording holds both"
                    )
                self.rec.send_blueprint(ctx.blueprint(), make_active=True, make_default=True)
                _log_static(ctx)
                _log_robot(ctx, start=min(n, len(ctx.times)), k_start=k)
                _log_time_series(ctx, start=min(n, len(ctx.times)))
                _log_cycles(ctx, k_start=k, final=True)
                _log_text(ctx)
            self._data = data
        except BaseException:
            self.close()
            raise
        return self._end_streams()

    def _end_streams(self) -> Path | None:
        """Write the file (renamed onto ``path``) and send the viewer what is left; returns the file's path."""
        try:
            if self._file is not None:
                _save_rrd(self._encoded, self.path)
                self._file.disconnect()  # a memory sink: nothing to wait for
                self._file = self._encoded = None
                self.rec.streams = [s for s in self.rec.streams if s is self._viewer]
        except BaseException:
            self.close()
            raise
        if self._viewer is not None:
            self._check_viewer()
        if self._viewer is not None:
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
        return self.path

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


# ---- sweep atlas ----
# The atlas recording of `trident sweep` (trident_cli.sweep.runner computes the table and its summary; this
# section only draws them).  Entity paths: atlas/<group>/stability/{unfolded_stable,folded,not_stable,
# singular,invalid,paper,axes} and atlas/<group>/speed/{points,paper,axes} (kappa directions on the unit
# sphere, one group per value of the other swept keys, e.g. per epsilon), atlas/<group>/fold/{points,
# folded,paper,axes} (stable points coloured by how near a hinge comes to +-pi), atlas/grid/{stability,speed}
# (2-D product sweeps: heat maps with labelled axes), atlas/summary (Markdown).

#: Anchors of the viridis colour map (dark purple -> yellow).
_VIRIDIS = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], dtype=float)
#: Most points drawn per entity (larger sweeps are thinned evenly for the picture; the table has them all).
ATLAS_MAX_POINTS = 200_000


def _atlas_cmap(t: np.ndarray) -> np.ndarray:
    """Viridis colours (uint8 RGB) of t in [0, 1] (NaN: grey)."""
    t = np.asarray(t, dtype=float)
    x = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(x.astype(int), len(_VIRIDIS) - 2)
    f = (x - i)[..., None]
    rgb = _VIRIDIS[i] * (1 - f) + _VIRIDIS[i + 1] * f
    rgb[~np.isfinite(t)] = (90, 90, 90)
    return rgb.astype(np.uint8)


def _atlas_norm(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (v - lo) / (hi - lo) if hi > lo else np.full_like(v, 0.5)


def _atlas_thin(idx: np.ndarray) -> np.ndarray:
    if idx.size <= ATLAS_MAX_POINTS:
        return idx
    return idx[:: math.ceil(idx.size / ATLAS_MAX_POINTS)]


def _atlas_slug(label: str) -> str:
    s = "".join(c if c.isalnum() or c in "-_." else "_" for c in label.replace(" = ", "="))
    return s.strip("_") or "all"


def _atlas_markdown(info: dict) -> str:
    s = info.get("summary") or {}
    lines = [
        f"# {info['name']}: stability atlas",
        "",
        f"- {info['points']:,} points: {info['describe']}",
        f"- mode: {info['mode']}",
        f"- sweep file: `{info['source']}`, trident {info['version']}",
        "",
    ]
    for g in s.get("groups", []):
        lines.append(f"## {g['label']}")
        lines.append(f"- {g['points']:,} points: {g['ok']:,} ok, {g['singular']:,} singular, {g['invalid']:,} invalid")
        if "unfolded_stable" in g:
            lines.append(
                f"- stable (every hinge attracted): {g['stable']:,}; **unfolded stable: {g['unfolded_stable']:,} "
                f"({100 * g['fraction_unfolded_stable']:.1f} %)**"
            )
            if g.get("fold_margin"):
                lo, hi = g["fold_margin"]
                m = f"{lo:.4f}" if hi == lo else f"{lo:.4f} to {hi:.4f}"
                lines.append(
                    f"- folded (stable, but a hinge comes within the fold margin {m} rad of +-pi along its "
                    f"cycle): {g['folded']:,}"
                )
        f = g.get("fastest")
        if f:
            k = "" if f.get("kappa") is None else " kappa = [" + ", ".join(f"{v:.4f}" for v in f["kappa"]) + "],"
            lines.append(
                f"- fastest unfolded stable gait: point {f['point']},{k} speed {f['speed']:.4g} per unit time, "
                f"displacement per cycle ["
                + ", ".join(f"{v:.4f}" for v in f["displacement_per_cycle"])
                + f"], max |mu| {f['max_multiplier']:.4f}"
            )
            if "angle_to_paper_deg" in f:
                lines.append(
                    f"  - {f['angle_to_paper_deg']:.1f} deg from the paper's kappa direction"
                    + (f", {f['speed_over_paper']:.2f} x its speed" if "speed_over_paper" in f else "")
                )
        p = g.get("nearest_paper")
        if p:
            mm = "" if p["max_multiplier"] is None else f", max |mu| {p['max_multiplier']:.4f}"
            lines.append(
                f"- nearest the paper's kappa ({p['angle_deg']:.2f} deg off): point {p['point']}, {p['status']}, "
                f"{'unfolded stable' if p['unfolded_stable'] else ('stable, folded' if p['stable'] else 'not stable')}"
                f", speed {p['speed']:.4g}{mm}"
            )
        lines.append("")
    lines += [
        "## Legend",
        "",
        (
            "- sphere views: each point is a kappa direction (k12, k23, k31 on the x, y, z axes; the arrows are "
            "the axes); the big cyan point is the paper's kappa"
        ),
        (
            "- stability: unfolded stable points coloured by log10(1 - max |mu|) (yellow: fastest attraction, "
            "purple: slowest; 2nd to 98th percentile); small grey: stable but a hinge attracted to the folded "
            "posture +-pi; small white: not stable; red: singular root loop; magenta: invalid"
        ),
        (
            "- speed: every analysed point coloured by |(dx, dy)| / T (yellow: fastest); unfolded stable points "
            "drawn larger"
        ),
        (
            "- fold distance: stable points coloured by the least pi - |phi_i2| of any hinge along its attracting "
            "cycle, from 0 (purple: the links lie back on each other) to pi/2 or more (yellow); the folded ones "
            "(within the fold margin, a wheel touching the other link) drawn larger"
        ),
        "",
    ]
    return "\n".join(lines)


def _atlas_static_emit(rr, rec):
    """Log an atlas entity's points once, static (the finished atlas)."""

    def emit(entity: str, positions: np.ndarray, colors: np.ndarray, radius: float) -> None:
        rec.log(entity, rr.Points3D(positions, colors=colors, radii=radius), static=True)

    return emit


def _atlas_markers(rr, rec, base: str, info: dict) -> None:
    """The paper's kappa and the axes in a group's two sphere views."""
    paper = np.asarray(info.get("paper_kappa") or [0.3381, -0.3381, 0.0], dtype=float)
    paper = paper / np.linalg.norm(paper) * 1.04
    axes = rr.Arrows3D(
        vectors=np.eye(3) * 1.3,
        origins=np.zeros((3, 3)),
        colors=[(200, 200, 200)] * 3,
        labels=["k12", "k23", "k31"],
        radii=0.006,
    )
    for v in (f"{base}/stability", f"{base}/speed", f"{base}/fold"):
        rec.log(
            f"{v}/paper",
            rr.Points3D([paper], colors=[(0, 230, 255)], radii=0.05, labels=["paper"], show_labels=True),
            static=True,
        )
        rec.log(f"{v}/axes", axes, static=True)


def _atlas_sphere_views(rr, base: str, label: str, live: bool = False) -> list:
    rrb = rr.blueprint
    # live: the points of every chunk so far (logged on ATLAS_TIMELINE), whatever the time cursor
    kw = (
        {
            "time_ranges": [
                rrb.VisibleTimeRange(
                    ATLAS_TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
                )
            ]
        }
        if live
        else {}
    )
    return [
        rrb.Spatial3DView(origin=f"/{base}/stability", name=f"max |mu| -- {label}", **kw),
        rrb.Spatial3DView(origin=f"/{base}/speed", name=f"speed -- {label}", **kw),
        rrb.Spatial3DView(origin=f"/{base}/fold", name=f"fold distance -- {label}", **kw),
    ]


def _atlas_sphere(
    rr,
    rec,
    base: str,
    u: np.ndarray,
    sel: np.ndarray,
    cols: dict,
    info: dict,
    ranges: dict,
    *,
    emit=None,
    markers: bool = True,
) -> list:
    """A group's points on the sphere of kappa directions (``sel``: its rows), by stability and by speed;
    ``emit(entity, positions, colors, radius)`` logs them (default: static), ``markers``: also the paper's
    kappa and the axes.  Returns the group's two views."""
    status, stable, ustable = cols["status"], cols["stable"], cols["unfolded_stable"]
    emit = emit or _atlas_static_emit(rr, rec)
    ok = status[sel] == "ok"

    def points(entity: str, idx: np.ndarray, colors, radius: float) -> None:
        idx = _atlas_thin(idx)
        if idx.size:
            emit(
                entity,
                u[idx],
                colors(idx) if callable(colors) else np.array([colors] * idx.size, dtype=np.uint8),
                radius,
            )

    st = f"{base}/stability"
    lo, hi = ranges["rate"]
    points(
        f"{st}/unfolded_stable",
        sel[ok & ustable[sel]],
        lambda i: _atlas_cmap(_atlas_norm(cols["rate"][i], lo, hi)),
        0.022,
    )
    points(f"{st}/folded", sel[ok & stable[sel] & ~ustable[sel]], (110, 110, 110), 0.011)
    points(f"{st}/not_stable", sel[ok & ~stable[sel]], (235, 235, 235), 0.011)
    points(f"{st}/singular", sel[status[sel] == "singular"], (255, 40, 40), 0.02)
    points(f"{st}/invalid", sel[status[sel] == "invalid"], (255, 0, 255), 0.02)
    sp = f"{base}/speed"
    slo, shi = ranges["speed"]
    points(
        f"{sp}/points", sel[ok & ~ustable[sel]], lambda i: _atlas_cmap(_atlas_norm(cols["speed"][i], slo, shi)), 0.012
    )
    points(
        f"{sp}/unfolded_stable",
        sel[ok & ustable[sel]],
        lambda i: _atlas_cmap(_atlas_norm(cols["speed"][i], slo, shi)),
        0.022,
    )
    # the fold: stable points by their least fold distance over [0, pi/2] (purple: at +-pi, yellow: a right
    # angle or more); the folded ones (within the fold margin) drawn larger
    fo = f"{base}/fold"
    has = ok & stable[sel] & np.isfinite(cols["fold_min"][sel])
    fcol = lambda i: _atlas_cmap(_atlas_norm(cols["fold_min"][i], 0.0, np.pi / 2))
    points(f"{fo}/points", sel[has & ustable[sel]], fcol, 0.012)
    points(f"{fo}/folded", sel[has & ~ustable[sel]], fcol, 0.022)
    if markers:
        _atlas_markers(rr, rec, base, info)
    return _atlas_sphere_views(rr, base, ranges["label"])


def _atlas_grid(rr, rec, table, info: dict, cols: dict) -> list:
    """Heat maps of a 2-D product sweep: max |mu| of the unfolded stable points, and speed."""
    rrb = rr.blueprint
    a0, a1 = info["axes"]
    n0, n1 = a0["size"], a1["size"]
    v0 = np.asarray(table.column(a0["columns"][0]).to_numpy(zero_copy_only=False)).reshape(n0, n1)[:, 0]
    v1 = np.asarray(table.column(a1["columns"][0]).to_numpy(zero_copy_only=False)).reshape(n0, n1)[0, :]
    views = []
    for name, values, mask, invert in (
        ("stability", cols["max_mult"], cols["unfolded_stable"], True),
        ("speed", cols["speed"], cols["status"] == "ok", False),
    ):
        v = np.where(mask, values, np.nan).reshape(n0, n1)
        fin = v[np.isfinite(v)]
        lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)
        t = _atlas_norm(v, lo, hi)
        img = _atlas_cmap(1.0 - t if invert else t)
        ent = f"atlas/grid/{name}"
        rec.log(f"{ent}/image", rr.Image(img), static=True)
        # axis labels: rows are the first axis (top to bottom), columns the second (left to right)
        rows = sorted({0, n0 // 2, n0 - 1})
        colsx = sorted({0, n1 // 2, n1 - 1})
        pos = [(-0.5, r + 0.5) for r in rows] + [(c + 0.5, n0 + 1.5) for c in colsx]
        labels = [f"{a0['key']} = {v0[r]:.4g}" for r in rows] + [f"{a1['key']} = {v1[c]:.4g}" for c in colsx]
        rec.log(
            f"{ent}/axis_labels",
            rr.Points2D(pos, labels=labels, radii=0.01, colors=[(255, 255, 255)] * len(pos), show_labels=True),
            static=True,
        )
        what = (
            "max |mu| of unfolded stable points (yellow: fastest attraction; grey: none)"
            if invert
            else "speed (yellow: fastest; grey: not ok)"
        )
        views.append(
            rrb.Spatial2DView(
                origin=f"/{ent}", name=f"{what}, {lo:.4g} .. {hi:.4g}; rows: {a0['key']}, columns: {a1['key']}"
            )
        )
    return views


#: The timeline of a live atlas: how many points were finished when a chunk's points were logged.
ATLAS_TIMELINE = "sweep_points"
_KAPPA_COLS = ["gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"]


def _tcol(table, name, fill=np.nan):
    c = table.column(name).combine_chunks()
    if c.null_count:
        c = c.fill_null(fill)
    return np.asarray(c.to_numpy(zero_copy_only=False))


def _tlcol(table, name, width):
    c = table.column(name).combine_chunks()
    out = np.full((len(c), width), np.nan)
    valid = ~np.asarray(c.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    if valid.any():
        out[valid] = np.asarray(c.flatten().to_numpy(zero_copy_only=False), dtype=float).reshape(-1, width)
    return out


def _atlas_cols(table, info: dict) -> dict:
    """The columns the atlas draws, as arrays (rows of ``table``); ``u``: the unit kappa directions (or None)."""
    P = table.num_rows
    cols = {"status": _tcol(table, "status", "")}
    if info["mode"] != "reshape":
        cols["stable"] = _tcol(table, "stable", False).astype(bool)
        cols["unfolded_stable"] = _tcol(table, "unfolded_stable", False).astype(bool)
        cols["speed"] = _tcol(table, "speed")
        mult = _tlcol(table, "multipliers_abs", 3)
        # the closest any hinge's attracting orbit comes to +-pi along the cycle (NaN: no column, or no attractor)
        fdm = (
            _tlcol(table, "fold_distance_min", 3)
            if "fold_distance_min" in table.column_names
            else np.full((P, 3), np.nan)
        )
        with np.errstate(invalid="ignore"):
            cols["fold_min"] = np.where(
                np.all(np.isnan(fdm), axis=1), np.nan, np.nanmin(np.nan_to_num(fdm, nan=9.0), 1)
            )
        with np.errstate(invalid="ignore"):
            cols["max_mult"] = np.where(
                np.all(np.isnan(mult), axis=1), np.nan, np.nanmax(np.nan_to_num(mult, nan=-1), 1)
            )
    else:
        sc = _tlcol(table, "shape_change_per_cycle", 6)
        cols["stable"] = np.zeros(P, bool)
        cols["unfolded_stable"] = np.zeros(P, bool)
        cols["speed"] = np.linalg.norm(sc, axis=1)  # the picture's "speed": |shape change| per cycle
        cols["max_mult"] = np.full(P, np.nan)
        cols["fold_min"] = np.full(P, np.nan)
    # attraction rate log10(1 - max|mu|), larger is faster (yellow)
    with np.errstate(divide="ignore", invalid="ignore"):
        cols["rate"] = np.log10(np.maximum(1e-16, 1.0 - cols["max_mult"]))
    cols["u"] = None
    if all(c in table.column_names for c in _KAPPA_COLS) and P:
        k = np.stack([_tcol(table, c) for c in _KAPPA_COLS], axis=1)
        nk = np.linalg.norm(k, axis=1, keepdims=True)
        cols["u"] = np.divide(k, nk, out=np.zeros_like(k), where=nk > 0)
    return cols


def _atlas_ranges(cols: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """The colour ranges: the rate over its 2nd..98th percentiles (unfolded stable points), the speed of ok points."""
    um = cols["unfolded_stable"] & np.isfinite(cols["rate"])
    mlo, mhi = tuple(float(q) for q in np.percentile(cols["rate"][um], [2, 98])) if um.any() else (0.0, 1.0)
    okm = (cols["status"] == "ok") & np.isfinite(cols["speed"])
    slo, shi = (float(cols["speed"][okm].min()), float(cols["speed"][okm].max())) if okm.any() else (0.0, 1.0)
    return (mlo, mhi), (slo, shi)


def _atlas_groups(info: dict) -> list[dict]:
    return (info.get("summary") or {}).get("groups") or info.get("groups") or [{"label": "all points", "values": {}}]


def _atlas_group_mask(table, g: dict) -> np.ndarray:
    mask = np.ones(table.num_rows, bool)
    for c, v in g["values"].items():
        mask &= _tcol(table, c) == v
    return mask


def _atlas_log(rr, rec, table, info: dict, *, markers: bool = True) -> list:
    """Log the finished atlas of ``table`` (static) and return its views."""
    P = table.num_rows
    cols = _atlas_cols(table, info)
    views: list = []
    if cols["u"] is not None:
        (mlo, mhi), (slo, shi) = _atlas_ranges(cols)
        for g in _atlas_groups(info):
            base = f"atlas/{_atlas_slug(g['label'])}"
            views += _atlas_sphere(
                rr,
                rec,
                base,
                cols["u"],
                np.flatnonzero(_atlas_group_mask(table, g)),
                cols,
                info,
                {"rate": (mlo, mhi), "speed": (slo, shi), "label": g["label"]},
                markers=markers,
            )
    if len(info.get("axes") or []) == 2 and all(len(a["columns"]) == 1 for a in info["axes"]) and P:
        views += _atlas_grid(rr, rec, table, info, cols)
    return views


def _atlas_blueprint(rr, views: list, *, live: bool = False):
    rrb = rr.blueprint
    summary = rrb.TextDocumentView(origin="/atlas/summary", name="summary")
    layout = rrb.Horizontal(rrb.Grid(*views), summary, column_shares=[3, 1]) if views else summary
    if not live:
        return rrb.Blueprint(layout, collapse_panels=True)
    return rrb.Blueprint(
        layout,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=ATLAS_TIMELINE),
    )


def write_atlas_recording(path: Path, table, spec_info: dict) -> Path:
    """Write the atlas of a sweep table (see ``trident_cli.sweep.runner``) as a Rerun recording; returns the path.

    ``spec_info`` is :func:`trident_cli.sweep.runner.spec_info` with its ``summary``
    (:func:`trident_cli.sweep.runner.atlas_summary`).  Written to a temporary file and renamed, like
    :func:`write_recording`.
    """
    import rerun as rr

    info = spec_info

    def log(rec) -> None:
        views = _atlas_log(rr, rec, table, info)
        rec.send_blueprint(_atlas_blueprint(rr, views), make_active=False, make_default=True)
        rec.send_recording_name(f"{info['name']} atlas")
        rec.log("atlas/summary", rr.TextDocument(_atlas_markdown(info), media_type=rr.MediaType.MARKDOWN), static=True)

    return _write_atomically(Path(path), f"{info['name']}-atlas", "trident.record.atlas", log)


class LiveAtlas(LiveRecording):
    """A sweep's atlas streamed to a Rerun viewer as its chunks finish, and written to a file at the same time
    (the viewer and file streams of :class:`LiveRecording`: the same rows, the same blueprints).

    * :meth:`start` -- the recording name, the paper's kappa and the axes of every group, a provisional
      blueprint (the sphere views show the points of every chunk so far) and a first summary;
    * :meth:`add` -- one finished chunk's table: its points on the kappa sphere of their group, logged on
      the :data:`ATLAS_TIMELINE` sequence (the points finished so far) with the colour ranges of the points
      seen so far (at most :data:`ATLAS_MAX_POINTS` per sweep: larger sweeps are thinned by point index),
      and the running counts in the summary; the stream is flushed at once (Rerun's batcher sends at least
      every :data:`LIVE_EMIT_S` seconds);
    * :meth:`finish` -- the whole table: the finished atlas, static and exactly as
      :func:`write_atlas_recording` logs it (static data shadow the provisional rows of the same entities,
      so the viewer and the file show the finished atlas), its blueprint and summary; then the file is
      renamed onto ``path``.

    A viewer that goes away mid-sweep stops the stream only: the sweep and the file go on, and a warning
    says so.  The grid views of a 2-D sweep (heat maps) come with :meth:`finish`.
    """

    def __init__(self, name: str, path: Path | None = None, **kw) -> None:
        super().__init__(name, path, **kw)
        self._points = 0  # points received
        self._chunks = 0
        self._info: dict | None = None
        self._stride = 1
        self._seen: dict[str, list] = {"rate": [], "speed": []}  # thinned values of the points so far
        self._counts = {"ok": 0, "singular": 0, "invalid": 0, "stable": 0, "unfolded_stable": 0}
        self._last_check = 0.0

    def _sent_note(self) -> str:
        return f"{self._points:,} points in {self._chunks} chunk(s)"

    def start(self, info: dict) -> None:
        """``info``: :func:`trident_cli.sweep.runner.spec_info` with ``groups`` (:func:`trident_cli.sweep.runner.atlas_groups`)."""
        import rerun as rr

        self._info = info
        self._stride = max(1, math.ceil(int(info.get("points") or 0) / ATLAS_MAX_POINTS))
        self.rec.send_recording_name(f"{info['name']} atlas")
        views: list = []
        if all(c in (info.get("swept_columns") or []) for c in _KAPPA_COLS):
            for g in _atlas_groups(info):
                base = f"atlas/{_atlas_slug(g['label'])}"
                _atlas_markers(rr, self.rec, base, info)
                views += _atlas_sphere_views(rr, base, g["label"], live=True)
        self.rec.send_blueprint(_atlas_blueprint(rr, views, live=True), make_active=True, make_default=True)
        self._summary()
        self._flush()

    def _summary(self) -> None:
        import rerun as rr

        info, c = self._info, self._counts
        total = int(info.get("points") or 0)
        lines = [
            f"# {info['name']}: stability atlas (running)",
            "",
            f"- {self._points:,} of {total:,} points done ({self._chunks} chunk(s)): {info['describe']}",
            f"- {c['ok']:,} ok, {c['singular']:,} singular, {c['invalid']:,} invalid",
        ]
        if info["mode"] != "reshape":
            lines.append(f"- stable: {c['stable']:,}; unfolded stable: {c['unfolded_stable']:,}")
        lines += ["", "Colours use the ranges of the points done so far; the finished atlas replaces them."]
        self.rec.send_columns(
            "atlas/summary",
            indexes=[rr.TimeColumn(ATLAS_TIMELINE, sequence=[self._points])],
            columns=rr.TextDocument.columns(text=["\n".join(lines)], media_type=[rr.MediaType.MARKDOWN]),
        )

    def add(self, table) -> None:  # type: ignore[override]
        """One finished chunk's table (rows of the sweep's table, in any order of chunks)."""
        import rerun as rr

        if self._finished or self._info is None or table.num_rows == 0:
            return
        info = self._info
        cols = _atlas_cols(table, info)
        self._points += table.num_rows
        self._chunks += 1
        for key in ("ok", "singular", "invalid"):
            self._counts[key] += int(np.sum(cols["status"] == key))
        self._counts["stable"] += int(cols["stable"].sum())
        self._counts["unfolded_stable"] += int(cols["unfolded_stable"].sum())
        if cols["u"] is not None:
            keep = (_tcol(table, "point").astype(np.int64) % self._stride) == 0
            um = keep & cols["unfolded_stable"] & np.isfinite(cols["rate"])
            okm = keep & (cols["status"] == "ok") & np.isfinite(cols["speed"])
            self._seen["rate"].append(cols["rate"][um])
            self._seen["speed"].append(cols["speed"][okm])
            rates, speeds = np.concatenate(self._seen["rate"]), np.concatenate(self._seen["speed"])
            ranges = (
                (tuple(float(q) for q in np.percentile(rates, [2, 98])) if rates.size else (0.0, 1.0)),
                ((float(speeds.min()), float(speeds.max())) if speeds.size else (0.0, 1.0)),
            )
            index = [rr.TimeColumn(ATLAS_TIMELINE, sequence=[self._points])]

            def emit(entity: str, positions: np.ndarray, colors: np.ndarray, radius: float) -> None:
                n = len(positions)
                self.rec.send_columns(
                    entity,
                    indexes=index,
                    columns=rr.Points3D.columns(
                        positions=positions, colors=colors, radii=np.full(n, radius, dtype=np.float32)
                    ).partition([n]),
                )

            for g in _atlas_groups(info):
                sel = np.flatnonzero(keep & _atlas_group_mask(table, g))
                if sel.size:
                    _atlas_sphere(
                        rr,
                        self.rec,
                        f"atlas/{_atlas_slug(g['label'])}",
                        cols["u"],
                        sel,
                        cols,
                        info,
                        {"rate": ranges[0], "speed": ranges[1], "label": g["label"]},
                        emit=emit,
                        markers=False,
                    )
        self._summary()
        self._flush()
        now = time.monotonic()
        if now - self._last_check >= LIVE_EMIT_S:
            self._last_check = now
            self._check_viewer()

    def send(self) -> None:  # nothing is held back: every chunk is sent when it arrives
        return

    def finish(self, table, info: dict) -> Path | None:  # type: ignore[override]
        """The finished atlas of the whole ``table`` (``info`` with its ``summary``, as for
        :func:`write_atlas_recording`) and its blueprint; write the file and return its path (None without)."""
        import rerun as rr
        from rerun.error_utils import catch_and_log_exceptions

        if self._finished:
            raise RuntimeError("this live atlas is finished already")
        self._finished = True
        try:
            with catch_and_log_exceptions(context="trident.record.live_atlas", strict=True):
                started = self._info is not None
                views = _atlas_log(rr, self.rec, table, info, markers=not started)
                self.rec.send_blueprint(_atlas_blueprint(rr, views), make_active=True, make_default=True)
                if not started:
                    self.rec.send_recording_name(f"{info['name']} atlas")
                self.rec.log(
                    "atlas/summary",
                    rr.TextDocument(_atlas_markdown(info), media_type=rr.MediaType.MARKDOWN),
                    static=True,
                )
        except BaseException:
            self.close()
            raise
        return self._end_streams()
