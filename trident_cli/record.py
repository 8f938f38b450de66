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
failure never leaves a half-written recording and never destroys an existing one.
"""

from __future__ import annotations

import math
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .geometry import VERTEX_ANGLES, Geometry, link_headings, wrap

__all__ = ["RecordingData", "write_recording", "robot_frames", "cycle_start_times", "TIMELINE", "CYCLE_TIMELINE"]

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
    :func:`trident_cli.simulate.simulate`), otherwise the per-cycle data are on the ``cycle``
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

    Equal to :func:`trident_cli.geometry.world_points` row by row: ``states`` (M, 3N+3) ->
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
    s-th row, as :func:`trident_cli.simulate.simulate` produces them.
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
    from rerun.error_utils import catch_and_log_exceptions

    _check(data)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    rec = rr.RecordingStream(data.name, recording_id=uuid.uuid4())
    try:
        # strict: a Rerun usage error raises (and aborts the write) instead of becoming a warning
        with catch_and_log_exceptions(context="trident.record", strict=True):
            ctx = _Context(rr, rec, data)
            rec.save(tmp, default_blueprint=ctx.blueprint())
            rec.send_recording_name(data.name)
            _log_static(ctx)
            _log_robot(ctx)
            _log_time_series(ctx)
            _log_cycles(ctx)
            _log_text(ctx)
            rec.flush()
        rec.disconnect()
        if not tmp.exists() or tmp.stat().st_size == 0:
            raise RuntimeError(
                "Rerun wrote no data (is logging disabled, e.g. by the environment variable RERUN=off?)"
            )
        os.replace(tmp, path)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            tmp.unlink(missing_ok=True)
        raise
    return path


class _Context:
    """What the logging steps share: the stream, the data, derived arrays and the time columns."""

    def __init__(self, rr, rec, data: RecordingData) -> None:
        self.rr = rr
        self.rec = rec
        self.data = data
        self.geom = data.geometry
        self.N = data.geometry.N
        self.times = np.asarray(data.times, dtype=float)
        self.states = np.asarray(data.states, dtype=float)
        self.inputs = np.asarray(data.inputs, dtype=float)
        self.poincare = np.asarray(data.poincare, dtype=float)
        self.K = len(self.poincare) - 1
        self.frames = robot_frames(self.geom, self.states)
        ct = data.cycle_times if data.cycle_times is not None else cycle_start_times(
            self.times, self.states, self.poincare)
        self.cycle_times = None if ct is None else np.asarray(ct, dtype=float)
        self.extent = _scene_extent(self.frames, data.goal)
        # the cycle index of every sample: rows in ((k-1)T, kT] belong to k, so that at cycle k the
        # robot view shows the state xi(kT) exactly
        self.sample_cycle = (
            None if self.cycle_times is None
            else np.searchsorted(self.cycle_times, self.times, side="left").astype(np.int64)
        )
        self.hinge_names = [f"phi_{i + 1}{j + 1}" for j in range(1, self.N) for i in range(3)]
        self.extra_groups = sorted({name.strip("/").split("/")[0] for name in data.cycle_series})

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
    def blueprint(self):
        rrb = self.rr.blueprint
        x0, x1, y0, y1 = self.extent
        span = max(x1 - x0, y1 - y0, 1e-6)
        m = 0.08 * span + 0.5
        # the view's frame is the root, where y is mirrored (see the module docstring)
        bounds = rrb.VisualBounds2D(x_range=[x0 - m, x1 + m], y_range=[-(y1 + m), -(y0 - m)])
        from_start = rrb.TimeRangeBoundary.infinite()
        # the path so far: everything from the start up to the time cursor, on either timeline
        ranges = [rrb.VisibleTimeRange(tl, start=from_start, end=rrb.TimeRangeBoundary.cursor_relative())
                  for tl in (TIMELINE, CYCLE_TIMELINE)]
        robot = rrb.Spatial2DView(
            origin="/",
            contents="+ /world/**",
            name="robot (x right, y up)",
            visual_bounds=bounds,
            overrides={"/world/path": rrb.VisibleTimeRanges(ranges),
                       "/world/path/cycle_starts": rrb.VisibleTimeRanges(ranges)},
        )
        case_label = "base velocity" if self.data.case == 1 else "root rates"
        whole = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())

        def plot(origin: str, name: str, contents=None):
            # every plot shows its whole data range on whichever timeline is active
            kw = {} if contents is None else {"contents": contents}
            return rrb.TimeSeriesView(origin=origin, name=name, axis_x=rrb.TimeAxis(view_range=whole),
                                      plot_legend=rrb.PlotLegend(corner="RightTop"), **kw)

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
                cycle_views.append(plot(origin="/cycles/hinge", name="hinges at the Poincare section (k-th cycle start) [rad]"))
            if self.data.hinge_fixed_point is not None or "distance" in self.extra_groups:
                cycle_views.append(plot(origin="/cycles/distance",
                                                      name="log10 |phi.2(kT) - phi.2*| (distance to the hinge fixed point)"))
            if self.K >= 1:
                cycle_views += [
                    plot(origin="/cycles/displacement",
                                       contents=["+ /cycles/displacement/dx/**", "+ /cycles/displacement/dy/**"],
                                       name="displacement per cycle: dx, dy (world)"),
                    plot(origin="/cycles/displacement/dtheta",
                                       name="displacement per cycle: dtheta0 [rad]"),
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
            rrb.Horizontal(rrb.Vertical(robot, notes, row_shares=[2.6, 1.4]), rrb.Tabs(*tabs, active_tab=0),
                           column_shares=[1.15, 1.0]),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="expanded", timeline=TIMELINE, play_state="paused"),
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


def _log_static(ctx: _Context) -> None:
    rr, rec, data = ctx.rr, ctx.rec, ctx.data
    rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    x0, x1, y0, y1 = ctx.extent
    span = max(x1 - x0, y1 - y0, 1e-6)
    m = 0.08 * span + 0.5
    step = _nice_step(span + 2 * m)
    gx = np.arange(math.floor((x0 - m) / step), math.ceil((x1 + m) / step) + 1) * step
    gy = np.arange(math.floor((y0 - m) / step), math.ceil((y1 + m) / step) + 1) * step
    lines = [[[x, gy[0]], [x, gy[-1]]] for x in gx] + [[[gx[0], y], [gx[-1], y]] for y in gy]
    rec.log("world/grid", rr.LineStrips2D(lines, colors=[_GRID_COLOR], radii=rr.Radius.ui_points(0.5),
                                          draw_order=0.0), static=True)

    def fmt(v: float) -> str:
        return f"{v:g}"

    # coordinate labels just inside the framed region (the blueprint's visual bounds), true values
    lx = [x for x in gx if x0 - m < x < x1 + m]
    ly = [y for y in gy if y0 - 0.3 * m < y < y1 + m]
    labels = [f"x={fmt(x)}" for x in lx] + [f"y={fmt(y)}" for y in ly]
    pos = [[x, y0 - 0.45 * m] for x in lx] + [[x0 - 0.7 * m, y] for y in ly]
    rec.log("world/grid/labels", rr.Points2D(pos, labels=labels, colors=[(150, 150, 150)],
                                             radii=rr.Radius.ui_points(0.01), show_labels=True), static=True)
    # the +x / +y directions, in the upper right corner of the framed region (clear of the start pose)
    a = 0.8 * step
    o = [x1 + m - 1.3 * a, y1 + m - 1.3 * a]
    rec.log("world/axes", rr.Arrows2D(vectors=[[a, 0.0], [0.0, a]], origins=[o, o],
                                      colors=[_X_COLOR, _Y_COLOR], labels=["+x", "+y"],
                                      radii=rr.Radius.ui_points(2.0), show_labels=True, draw_order=5.0),
            static=True)
    if data.goal is not None:
        g = np.asarray(data.goal, dtype=float)
        rec.log("world/goal", rr.Points2D([g[:2]], labels=["goal"], colors=[_GOAL_COLOR], radii=0.25,
                                          show_labels=True, draw_order=15.0), static=True)
        if g.shape == (3,):
            rec.log("world/goal/heading", rr.Arrows2D(vectors=[[1.5 * math.cos(g[2]), 1.5 * math.sin(g[2])]],
                                                      origins=[g[:2]], colors=[_GOAL_COLOR],
                                                      radii=rr.Radius.ui_points(2.0), draw_order=15.0), static=True)


def _log_robot(ctx: _Context) -> None:
    rr, rec, f, N = ctx.rr, ctx.rec, ctx.frames, ctx.N
    index = ctx.sample_index()
    # the body: a closed triangle through the three root joints
    v = f["vertices"]
    body = np.concatenate([v, v[:, :1]], axis=1)
    rec.log("world/robot/body", rr.LineStrips2D.from_fields(colors=[_BODY_COLOR], radii=BODY_RADIUS,
                                                            draw_order=30.0), static=True)
    rec.send_columns("world/robot/body", indexes=index, columns=_strips_column(rr, body))
    rec.log("world/robot/vertices", rr.Points2D.from_fields(labels=["1", "2", "3"], colors=[_BODY_COLOR],
                                                            radii=0.09, show_labels=True, draw_order=31.0),
            static=True)
    rec.send_columns("world/robot/vertices", indexes=index,
                     columns=rr.Points2D.columns(positions=v.reshape(-1, 2)).partition(np.full(len(v), 3)))
    rec.log("world/robot/centre", rr.Points2D.from_fields(colors=[_CENTRE_COLOR], radii=0.1, labels=["P"],
                                                          draw_order=32.0), static=True)
    rec.send_columns("world/robot/centre", indexes=index, columns=rr.Points2D.columns(positions=f["centre"]))
    j, w, h = f["joints"], f["wheels"], f["headings"]
    half = 0.5 * WHEEL_LENGTH * np.stack([np.cos(h), np.sin(h)], axis=-1)
    for i in range(3):
        color = _BRANCH_COLORS[i]
        for k in range(N):
            link = f"world/robot/branch{i + 1}/link{k + 1}"
            rec.log(link, rr.LineStrips2D.from_fields(colors=[color], radii=LINK_RADIUS, draw_order=40.0),
                    static=True)
            rec.send_columns(link, indexes=index, columns=_strips_column(rr, j[:, i, k : k + 2, :]))
            wheel = f"world/robot/branch{i + 1}/wheel{k + 1}"
            seg = np.stack([w[:, i, k] - half[:, i, k], w[:, i, k] + half[:, i, k]], axis=1)
            rec.log(wheel, rr.LineStrips2D.from_fields(colors=[_WHEEL_COLOR], radii=WHEEL_RADIUS, draw_order=45.0),
                    static=True)
            rec.send_columns(wheel, indexes=index, columns=_strips_column(rr, seg))
    # the path of P so far: one segment per sample, shown from the start up to the cursor (blueprint)
    c = f["centre"]
    rec.log("world/path", rr.LineStrips2D.from_fields(colors=[_PATH_COLOR], radii=PATH_RADIUS, draw_order=20.0),
            static=True)
    if len(c) >= 2:
        seg = np.stack([c[:-1], c[1:]], axis=1)
        rec.send_columns("world/path", indexes=ctx.sample_index(slice(1, None)), columns=_strips_column(rr, seg))
    # P at the start of every cycle (the Poincare samples), shown the same way
    if ctx.K >= 1:
        ix = ctx.geom.ix
        rec.log("world/path/cycle_starts", rr.Points2D.from_fields(colors=[(190, 250, 255)], radii=0.05,
                                                                    draw_order=21.0),
                static=True)
        rec.send_columns("world/path/cycle_starts", indexes=ctx.cycle_index(np.arange(ctx.K + 1)),
                         columns=rr.Points2D.columns(positions=ctx.poincare[:, ix : ix + 2]))


def _series(ctx: _Context, entity: str, name: str, color, index, values, *, width: float = 1.5,
            points: bool = False, step: bool = False) -> None:
    rr, rec = ctx.rr, ctx.rec
    if points:
        rec.log(entity, rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[2.5]), static=True)
    else:
        kw = {"interpolation_mode": "StepAfter"} if step else {}
        # zoomed out, many samples share a pixel: show their min-max envelope, not their average
        # (which would flatten the oscillation within a cycle)
        rec.log(entity, rr.SeriesLines(names=[name], colors=[color], widths=[width], aggregation_policy="MinMax",
                                       **kw), static=True)
    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def _log_time_series(ctx: _Context) -> None:
    N, S, U = ctx.N, ctx.states, ctx.inputs
    index = [ctx.rr.TimeColumn(TIMELINE, duration=ctx.times)]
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


def _log_cycles(ctx: _Context) -> None:
    data, N, K, P = ctx.data, ctx.N, ctx.K, ctx.poincare
    ks = np.arange(K + 1)
    all_idx = ctx.cycle_index(ks)
    if K >= 1 and N > 1:
        fixed = None if data.hinge_fixed_point is None else np.asarray(data.hinge_fixed_point, dtype=float)
        ends = ctx.cycle_index(np.array([0, K]))
        for h, label in enumerate(ctx.hinge_names):
            i = h % 3
            level = h // 3  # 0 for phi_i2, 1 for phi_i3, ...
            _series(ctx, f"cycles/hinge/{label}", f"{label}(kT) [rad]", _shade(_BRANCH_COLORS[i], level), all_idx,
                    P[:, 3 + h], points=True)
            if fixed is not None:
                _series(ctx, f"cycles/hinge/{label}_fixed", f"{label}* [rad]",
                        _shade(_BRANCH_COLORS[i], level + 2), ends, [fixed[h], fixed[h]], width=1.0)
        if fixed is not None:
            d = np.linalg.norm(wrap(P[:, 3 : 3 * N] - fixed[None, :]), axis=1)
            with np.errstate(divide="ignore"):
                ld = np.log10(d)
            ok = np.isfinite(ld)
            if ok.any():
                _series(ctx, "cycles/distance/log10_measured", "measured",
                        (240, 240, 240), ctx.cycle_index(ks[ok]), ld[ok], width=2.0)
            rho = data.contraction_rate
            if rho is not None and np.isfinite(rho) and rho > 0 and d[0] > 0:
                pred = math.log10(d[0]) + ks * math.log10(rho)
                _series(ctx, "cycles/distance/log10_predicted", f"predicted: log10 d0 + k log10 rho, rho={rho:.4g}",
                        (250, 160, 60), all_idx, pred, width=1.5)
    if K >= 1:
        ix = ctx.geom.ix
        meas = P[1:, ix : ix + 3] - P[:-1, ix : ix + 3]
        kc = ks[:-1]
        idx = ctx.cycle_index(kc)
        pred = None
        if data.predicted_displacement is not None:
            pd = np.asarray(data.predicted_displacement, dtype=float)
            # a run that stopped early has fewer cycles than were planned: show the ones it made
            pred = np.broadcast_to(pd, (K, 3)) if pd.ndim == 1 else pd[:K]
        req = None if data.requested_displacement is None else np.asarray(data.requested_displacement, dtype=float)
        ends = ctx.cycle_index(np.array([0, K - 1])) if K > 1 else idx
        for c, (key, unit) in enumerate([("dx", ""), ("dy", ""), ("dtheta", " [rad]")]):
            color = _XYZ_COLORS[c]
            _series(ctx, f"cycles/displacement/{key}/measured", f"{key} measured{unit}", color, idx, meas[:, c],
                    width=2.0)
            if pred is not None and len(pred):
                _series(ctx, f"cycles/displacement/{key}/predicted", f"{key} predicted{unit}",
                        _shade(color, 2), ctx.cycle_index(kc[: len(pred)]), pred[:, c], width=1.2)
            if req is not None:
                vals = [req[c]] * (2 if K > 1 else 1)
                _series(ctx, f"cycles/displacement/{key}/requested", f"{key} requested{unit}", (200, 200, 200), ends,
                        vals, width=1.0)
    if data.phases:
        starts = sorted((int(k), str(name)) for k, name in data.phases)
        phase_of = np.full(K + 1, np.nan)
        for p, (k0, _) in enumerate(starts):
            phase_of[ks >= k0] = p
        ok = np.isfinite(phase_of)
        legend = ", ".join(f"{p}={name}" for p, (_, name) in enumerate(starts))
        if ok.any():
            _series(ctx, "cycles/phase", f"phase ({legend})", (220, 220, 120), ctx.cycle_index(ks[ok]), phase_of[ok],
                    step=True)
        rr = ctx.rr
        pk = np.array([k for k, _ in starts], dtype=np.int64)
        inside = (pk >= 0) & (pk <= max(K, 0))
        if inside.any():
            texts = [f"cycle {k}: phase '{name}' begins" for (k, name), keep in zip(starts, inside) if keep]
            ctx.rec.send_columns("log/phases", indexes=ctx.cycle_index(pk[inside]),
                                 columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)))
    for name, values in data.cycle_series.items():
        v = np.asarray(values, dtype=float)[: K + 1]  # value k at cycle k; beyond the run's K: left out
        ok = np.isfinite(v)
        if ok.any():
            ent = "cycles/" + name.strip("/")
            _series(ctx, ent, name.strip("/").split("/")[-1], (180, 220, 255), ctx.cycle_index(ks[: len(v)][ok]),
                    v[ok])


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


# ---- sweep atlas ----
# The atlas recording of `trident sweep` (trident_cli.sweep computes the table and its summary; this
# section only draws them).  Entity paths: atlas/<group>/stability/{unfolded_stable,folded,not_stable,
# singular,invalid,paper,axes} and atlas/<group>/speed/{points,paper,axes} (kappa directions on the unit
# sphere, one group per value of the other swept keys, e.g. per epsilon), atlas/grid/{stability,speed}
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
    return idx[:: int(math.ceil(idx.size / ATLAS_MAX_POINTS))]


def _atlas_slug(label: str) -> str:
    s = "".join(c if c.isalnum() or c in "-_." else "_" for c in label.replace(" = ", "="))
    return s.strip("_") or "all"


def _atlas_markdown(info: dict) -> str:
    s = info.get("summary") or {}
    lines = [f"# {info['name']}: stability atlas", "",
             f"- {info['points']:,} points: {info['describe']}", f"- mode: {info['mode']}",
             f"- sweep file: `{info['source']}`, trident {info['version']}", ""]
    for g in s.get("groups", []):
        lines.append(f"## {g['label']}")
        lines.append(f"- {g['points']:,} points: {g['ok']:,} ok, {g['singular']:,} singular, {g['invalid']:,} invalid")
        if "unfolded_stable" in g:
            lines.append(f"- stable (every hinge attracted): {g['stable']:,}; **unfolded stable: {g['unfolded_stable']:,} "
                         f"({100 * g['fraction_unfolded_stable']:.1f} %)**")
        f = g.get("fastest")
        if f:
            k = "" if f.get("kappa") is None else " kappa = [" + ", ".join(f"{v:.4f}" for v in f["kappa"]) + "],"
            lines.append(f"- fastest unfolded stable gait: point {f['point']},{k} speed {f['speed']:.4g} per unit time, "
                         f"displacement per cycle [" + ", ".join(f"{v:.4f}" for v in f["displacement_per_cycle"])
                         + f"], max |mu| {f['max_multiplier']:.4f}")
            if "angle_to_paper_deg" in f:
                lines.append(f"  - {f['angle_to_paper_deg']:.1f} deg from the paper's kappa direction"
                             + (f", {f['speed_over_paper']:.2f} x its speed" if "speed_over_paper" in f else ""))
        p = g.get("nearest_paper")
        if p:
            mm = "" if p["max_multiplier"] is None else f", max |mu| {p['max_multiplier']:.4f}"
            lines.append(f"- nearest the paper's kappa ({p['angle_deg']:.2f} deg off): point {p['point']}, {p['status']}, "
                         f"{'unfolded stable' if p['unfolded_stable'] else ('stable, folded' if p['stable'] else 'not stable')}"
                         f", speed {p['speed']:.4g}{mm}")
        lines.append("")
    lines += ["## Legend", "",
              "- sphere views: each point is a kappa direction (k12, k23, k31 on the x, y, z axes; the arrows are "
              "the axes); the big yellow point is the paper's kappa",
              "- stability: unfolded stable points coloured by max |mu| (yellow: fastest attraction, purple: slowest); "
              "small grey: stable but a hinge attracted to the folded posture +-pi; small white: not stable; red: "
              "singular root loop; magenta: invalid",
              "- speed: every analysed point coloured by |(dx, dy)| / T (yellow: fastest); unfolded stable points drawn "
              "larger", ""]
    return "\n".join(lines)


def _atlas_sphere(rr, rec, base: str, u: np.ndarray, sel: np.ndarray, cols: dict, info: dict, ranges: dict) -> list:
    rrb = rr.blueprint
    status, stable, ustable = cols["status"], cols["stable"], cols["unfolded_stable"]
    paper = np.asarray(info.get("paper_kappa") or [0.3381, -0.3381, 0.0], dtype=float)
    paper = paper / np.linalg.norm(paper) * 1.04
    axes = rr.Arrows3D(vectors=np.eye(3) * 1.3, origins=np.zeros((3, 3)), colors=[(200, 200, 200)] * 3,
                       labels=["k12", "k23", "k31"], radii=0.006)
    ok = status[sel] == "ok"

    def points(entity: str, idx: np.ndarray, colors, radius: float) -> None:
        idx = _atlas_thin(idx)
        if idx.size:
            rec.log(entity, rr.Points3D(u[idx], colors=colors(idx) if callable(colors) else [colors] * idx.size,
                                        radii=radius), static=True)

    st = f"{base}/stability"
    lo, hi = ranges["mult"]
    points(f"{st}/unfolded_stable", sel[ok & ustable[sel]],
           lambda i: _atlas_cmap(_atlas_norm(hi - cols["max_mult"][i], 0.0, hi - lo)), 0.022)
    points(f"{st}/folded", sel[ok & stable[sel] & ~ustable[sel]], (110, 110, 110), 0.011)
    points(f"{st}/not_stable", sel[ok & ~stable[sel]], (235, 235, 235), 0.011)
    points(f"{st}/singular", sel[status[sel] == "singular"], (255, 40, 40), 0.02)
    points(f"{st}/invalid", sel[status[sel] == "invalid"], (255, 0, 255), 0.02)
    sp = f"{base}/speed"
    slo, shi = ranges["speed"]
    points(f"{sp}/points", sel[ok & ~ustable[sel]], lambda i: _atlas_cmap(_atlas_norm(cols["speed"][i], slo, shi)), 0.012)
    points(f"{sp}/unfolded_stable", sel[ok & ustable[sel]],
           lambda i: _atlas_cmap(_atlas_norm(cols["speed"][i], slo, shi)), 0.022)
    for v in (st, sp):
        rec.log(f"{v}/paper", rr.Points3D([paper], colors=[(255, 220, 0)], radii=0.05, labels=["paper"],
                                          show_labels=True), static=True)
        rec.log(f"{v}/axes", axes, static=True)
    return [rrb.Spatial3DView(origin=f"/{st}", name=f"max |mu| -- {ranges['label']}"),
            rrb.Spatial3DView(origin=f"/{sp}", name=f"speed -- {ranges['label']}")]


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
            ("speed", cols["speed"], cols["status"] == "ok", False)):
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
        pos = [(-0.5, r + 0.5) for r in rows] + [(c + 0.5, n0 + 0.5) for c in colsx]
        labels = [f"{a0['key']} = {v0[r]:.4g}" for r in rows] + [f"{a1['key']} = {v1[c]:.4g}" for c in colsx]
        rec.log(f"{ent}/axis_labels", rr.Points2D(pos, labels=labels, radii=0.01, colors=[(255, 255, 255)] * len(pos),
                                                  show_labels=True), static=True)
        what = "max |mu| of unfolded stable points (yellow: fastest attraction; grey: none)" if invert else \
            "speed (yellow: fastest; grey: not ok)"
        views.append(rrb.Spatial2DView(origin=f"/{ent}",
                                       name=f"{what}; rows {a0['key']} {lo:.3g}..{hi:.3g}"[:120]))
    return views


def write_atlas_recording(path: Path, table, spec_info: dict) -> Path:
    """Write the atlas of a sweep table (see ``trident_cli.sweep``) as a Rerun recording; returns the path.

    ``spec_info`` is :func:`trident_cli.sweep.spec_info` with its ``summary``
    (:func:`trident_cli.sweep.atlas_summary`).  Written to a temporary file and renamed, like
    :func:`write_recording`.
    """
    import rerun as rr
    from rerun.error_utils import catch_and_log_exceptions

    rrb = rr.blueprint
    info = spec_info
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    names = table.column_names

    def col(name, fill=np.nan):
        c = table.column(name).combine_chunks()
        if c.null_count:
            c = c.fill_null(fill)
        return np.asarray(c.to_numpy(zero_copy_only=False))

    def lcol(name, width):
        c = table.column(name).combine_chunks()
        out = np.full((len(c), width), np.nan)
        valid = ~np.asarray(c.is_null().to_numpy(zero_copy_only=False), dtype=bool)
        if valid.any():
            out[valid] = np.asarray(c.flatten().to_numpy(zero_copy_only=False), dtype=float).reshape(-1, width)
        return out

    translate = info["mode"] != "reshape"
    P = table.num_rows
    cols = {"status": col("status", "")}
    if translate:
        cols["stable"] = col("stable", False).astype(bool)
        cols["unfolded_stable"] = col("unfolded_stable", False).astype(bool)
        cols["speed"] = col("speed")
        mult = lcol("multipliers_abs", 3)
        with np.errstate(invalid="ignore"):
            cols["max_mult"] = np.where(np.all(np.isnan(mult), axis=1), np.nan, np.nanmax(np.nan_to_num(mult, nan=-1), 1))
    else:
        sc = lcol("shape_change_per_cycle", 6)
        cols["stable"] = np.zeros(P, bool)
        cols["unfolded_stable"] = np.zeros(P, bool)
        cols["speed"] = np.linalg.norm(sc, axis=1)  # the picture's "speed": |shape change| per cycle
        cols["max_mult"] = np.full(P, np.nan)
    rec = rr.RecordingStream(f"{info['name']}-atlas", recording_id=uuid.uuid4())
    views: list = []
    kcols = ["gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"]
    try:
        with catch_and_log_exceptions(context="trident.record.atlas", strict=True):
            if all(c in names for c in kcols) and P:
                k = np.stack([col(c) for c in kcols], axis=1)
                nk = np.linalg.norm(k, axis=1, keepdims=True)
                u = np.divide(k, nk, out=np.zeros_like(k), where=nk > 0)
                groups = (info.get("summary") or {}).get("groups") or [{"label": "all points", "values": {}}]
                um = cols["unfolded_stable"] & np.isfinite(cols["max_mult"])
                mlo, mhi = ((float(cols["max_mult"][um].min()), float(cols["max_mult"][um].max())) if um.any()
                            else (0.0, 1.0))
                okm = (cols["status"] == "ok") & np.isfinite(cols["speed"])
                slo, shi = ((float(cols["speed"][okm].min()), float(cols["speed"][okm].max())) if okm.any()
                            else (0.0, 1.0))
                for g in groups:
                    mask = np.ones(P, bool)
                    for c, v in g["values"].items():
                        mask &= col(c) == v
                    base = f"atlas/{_atlas_slug(g['label'])}"
                    views += _atlas_sphere(rr, rec, base, u, np.flatnonzero(mask), cols, info,
                                           {"mult": (mlo, mhi), "speed": (slo, shi), "label": g["label"]})
            if len(info.get("axes") or []) == 2 and all(len(a["columns"]) == 1 for a in info["axes"]) and P:
                views += _atlas_grid(rr, rec, table, info, cols)
            summary = rrb.TextDocumentView(origin="/atlas/summary", name="summary")
            layout = rrb.Horizontal(rrb.Grid(*views), summary, column_shares=[3, 1]) if views else summary
            rec.save(tmp, default_blueprint=rrb.Blueprint(layout, collapse_panels=True))
            rec.send_recording_name(f"{info['name']} atlas")
            # the logging calls above were buffered in memory; save() writes them and what follows
            rec.log("atlas/summary", rr.TextDocument(_atlas_markdown(info), media_type=rr.MediaType.MARKDOWN),
                    static=True)
            rec.flush()
        rec.disconnect()
        if not tmp.exists() or tmp.stat().st_size == 0:
            raise RuntimeError("Rerun wrote no data (is logging disabled, e.g. by the environment variable RERUN=off?)")
        os.replace(tmp, path)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            tmp.unlink(missing_ok=True)
        raise
    return path
