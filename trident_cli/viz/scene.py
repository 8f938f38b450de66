"""A run logged into a Rerun stream: its entity paths, its static styling and the robot's motion.

What a run's recording holds (all logged in columns with ``send_columns``, never one call per step):

* ``world/...``: the robot in 2D as it moves -- ``world/robot/body`` (the triangle),
  ``world/robot/branch{i}/link{j}``, ``world/robot/branch{i}/wheel{j}`` (a short thick segment along
  its link), ``world/robot/centre`` (P), ``world/robot/vertices`` (labelled 1, 2, 3),
  ``world/path`` (the path of P so far), ``world/goal``, ``world/axes`` and ``world/grid``;
* time series on the timeline ``sim_time`` (seconds): ``joints/root/phi_i1``,
  ``joints/hinge/phi_ij`` (j >= 2), ``pose/x``, ``pose/y``, ``pose/theta0``, ``inputs/u1..u3``;
  each series' display name carries its unit, e.g. ``phi_11 [rad]``;
* the per-cycle data on the timeline ``cycle`` (:mod:`trident_cli.viz.cycles`);
* ``design`` (a markdown document: status, message, design_log) and ``log/status``;
* the layout (:mod:`trident_cli.viz.blueprint`).

Rerun's 2D views put +y down and ignore view coordinates; so ``world`` carries a static
``Transform3D(scale=[1, -1, 1])`` and the robot view has its origin at ``/``: the logged data stay the
true world coordinates (what the selection panel and a reader of the file see), only the picture is
mirrored so that +y points up.  ``world/axes`` draws the +x and +y arrows (upper right corner) and
``world/grid`` labels its lines with their true coordinates.

Every step takes a :class:`Scene` (the stream, the data and what is derived from them) and logs through
``scene.rr``; this module never imports Rerun itself.
"""

from __future__ import annotations

import math

import numpy as np

from trident_cli.viz.trace import RecordingData, cycle_start_times, robot_frames

__all__ = [
    "CYCLE_TIMELINE",
    "TIMELINE",
    "Scene",
    "log_robot",
    "log_static",
    "log_text",
    "log_time_series",
    "log_transform",
    "margin",
    "series",
    "shade",
    "strips_column",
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
BRANCH_COLORS = [(230, 85, 75), (80, 190, 90), (70, 140, 235)]  # branch 1 red, 2 green, 3 blue
WHEEL_COLOR = (235, 235, 235)
BODY_COLOR = (245, 180, 40)
CENTRE_COLOR = (255, 255, 255)
PATH_COLOR = (0, 200, 220)
GOAL_COLOR = (255, 60, 200)
GRID_COLOR = (70, 70, 70)
X_COLOR = (255, 90, 90)
Y_COLOR = (90, 255, 90)
XYZ_COLORS = [(66, 135, 245), (245, 130, 40), (170, 90, 230)]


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


def margin(extent: tuple[float, float, float, float]) -> tuple[float, float]:
    """(span, m): the larger side of the scene and the margin framed around it (view bounds, grid, axes)."""
    x0, x1, y0, y1 = extent
    span = max(x1 - x0, y1 - y0, 1e-6)
    return span, 0.08 * span + 0.5


_COMPUTE = object()


class Scene:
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


# the logging steps ------------------------------------------------------------------------------


def strips_column(rr, strips: np.ndarray):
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


def log_transform(scene: Scene) -> None:
    """The mirrored world frame (+y up in Rerun's y-down 2D views; see the module docstring)."""
    scene.style("world", scene.rr.Transform3D(scale=[1.0, -1.0, 1.0]))


def log_static(scene: Scene) -> None:
    """What does not move: the world frame, the labelled grid, the +x/+y arrows and the goal."""
    log_transform(scene)
    x0, x1, y0, y1 = scene.extent
    span, m = margin(scene.extent)
    step = _nice_step(span + 2 * m)
    gx = np.arange(math.floor((x0 - m) / step), math.ceil((x1 + m) / step) + 1) * step
    gy = np.arange(math.floor((y0 - m) / step), math.ceil((y1 + m) / step) + 1) * step
    _log_grid(scene, gx, gy, m)
    _log_axes(scene, 0.8 * step, m)
    if scene.data.goal is not None:
        _log_goal(scene, np.asarray(scene.data.goal, dtype=float))


def _log_grid(scene: Scene, gx: np.ndarray, gy: np.ndarray, m: float) -> None:
    """The grid lines at ``gx``, ``gy`` and their labels (true coordinates) just inside the framed region."""
    rr, rec = scene.rr, scene.rec
    x0, x1, y0, y1 = scene.extent
    lines = [[[x, gy[0]], [x, gy[-1]]] for x in gx] + [[[gx[0], y], [gx[-1], y]] for y in gy]
    rec.log(
        "world/grid",
        rr.LineStrips2D(lines, colors=[GRID_COLOR], radii=rr.Radius.ui_points(0.5), draw_order=0.0),
        static=True,
    )
    lx = [x for x in gx if x0 - m < x < x1 + m]
    ly = [y for y in gy if y0 - 0.3 * m < y < y1 + m]
    labels = [f"x={x:g}" for x in lx] + [f"y={y:g}" for y in ly]
    pos = [[x, y0 - 0.45 * m] for x in lx] + [[x0 - 0.7 * m, y] for y in ly]
    rec.log(
        "world/grid/labels",
        rr.Points2D(pos, labels=labels, colors=[(150, 150, 150)], radii=rr.Radius.ui_points(0.01), show_labels=True),
        static=True,
    )


def _log_axes(scene: Scene, a: float, m: float) -> None:
    """The +x / +y arrows (length ``a``) in the upper right corner of the framed region, clear of the start pose."""
    rr = scene.rr
    _, x1, _, y1 = scene.extent
    o = [x1 + m - 1.3 * a, y1 + m - 1.3 * a]
    scene.rec.log(
        "world/axes",
        rr.Arrows2D(
            vectors=[[a, 0.0], [0.0, a]],
            origins=[o, o],
            colors=[X_COLOR, Y_COLOR],
            labels=["+x", "+y"],
            radii=rr.Radius.ui_points(2.0),
            show_labels=True,
            draw_order=5.0,
        ),
        static=True,
    )


def _log_goal(scene: Scene, g: np.ndarray) -> None:
    """The goal (x, y) and, when it has one, its heading theta0 as an arrow."""
    rr, rec = scene.rr, scene.rec
    rec.log(
        "world/goal",
        rr.Points2D([g[:2]], labels=["goal"], colors=[GOAL_COLOR], radii=0.25, show_labels=True, draw_order=15.0),
        static=True,
    )
    if g.shape == (3,):
        rec.log(
            "world/goal/heading",
            rr.Arrows2D(
                vectors=[[1.5 * math.cos(g[2]), 1.5 * math.sin(g[2])]],
                origins=[g[:2]],
                colors=[GOAL_COLOR],
                radii=rr.Radius.ui_points(2.0),
                draw_order=15.0,
            ),
            static=True,
        )


def log_robot(scene: Scene, start: int = 0, k_start: int = 0) -> None:
    """The robot's rows ``start ..`` (and the cycle starts ``k_start ..``), their styles once."""
    f = {key: v[start:] for key, v in scene.frames.items()}
    if len(f["centre"]):
        index = scene.sample_index(slice(start, None))
        _log_body(scene, f, index)
        _log_branches(scene, f, index)
    _log_path(scene, start)
    if scene.K >= 1 and scene.K >= k_start:
        _log_cycle_starts(scene, k_start)


def _log_body(scene: Scene, f: dict[str, np.ndarray], index: list) -> None:
    """The body (a closed triangle through the three root joints), its numbered vertices and the centre P."""
    rr, rec = scene.rr, scene.rec
    v = f["vertices"]
    body = np.concatenate([v, v[:, :1]], axis=1)
    scene.style(
        "world/robot/body", rr.LineStrips2D.from_fields(colors=[BODY_COLOR], radii=BODY_RADIUS, draw_order=30.0)
    )
    rec.send_columns("world/robot/body", indexes=index, columns=strips_column(rr, body))
    scene.style(
        "world/robot/vertices",
        rr.Points2D.from_fields(
            labels=["1", "2", "3"], colors=[BODY_COLOR], radii=0.09, show_labels=True, draw_order=31.0
        ),
    )
    rec.send_columns(
        "world/robot/vertices",
        indexes=index,
        columns=rr.Points2D.columns(positions=v.reshape(-1, 2)).partition(np.full(len(v), 3)),
    )
    scene.style(
        "world/robot/centre",
        rr.Points2D.from_fields(colors=[CENTRE_COLOR], radii=0.1, labels=["P"], draw_order=32.0),
    )
    rec.send_columns("world/robot/centre", indexes=index, columns=rr.Points2D.columns(positions=f["centre"]))


def _log_branches(scene: Scene, f: dict[str, np.ndarray], index: list) -> None:
    """Every link of every branch, and its wheel: a segment of :data:`WHEEL_LENGTH` along the link."""
    rr, rec = scene.rr, scene.rec
    j, w, h = f["joints"], f["wheels"], f["headings"]
    half = 0.5 * WHEEL_LENGTH * np.stack([np.cos(h), np.sin(h)], axis=-1)
    for i in range(3):
        color = BRANCH_COLORS[i]
        for k in range(scene.N):
            link = f"world/robot/branch{i + 1}/link{k + 1}"
            scene.style(link, rr.LineStrips2D.from_fields(colors=[color], radii=LINK_RADIUS, draw_order=40.0))
            rec.send_columns(link, indexes=index, columns=strips_column(rr, j[:, i, k : k + 2, :]))
            wheel = f"world/robot/branch{i + 1}/wheel{k + 1}"
            seg = np.stack([w[:, i, k] - half[:, i, k], w[:, i, k] + half[:, i, k]], axis=1)
            scene.style(wheel, rr.LineStrips2D.from_fields(colors=[WHEEL_COLOR], radii=WHEEL_RADIUS, draw_order=45.0))
            rec.send_columns(wheel, indexes=index, columns=strips_column(rr, seg))


def _log_path(scene: Scene, start: int) -> None:
    """The path of P so far: one segment per sample (from the one before), shown from the start up to the cursor."""
    rr = scene.rr
    c = scene.frames["centre"]
    scene.style("world/path", rr.LineStrips2D.from_fields(colors=[PATH_COLOR], radii=PATH_RADIUS, draw_order=20.0))
    first = max(start, 1)
    if len(c) > first:
        seg = np.stack([c[first - 1 : -1], c[first:]], axis=1)
        scene.rec.send_columns(
            "world/path", indexes=scene.sample_index(slice(first, None)), columns=strips_column(rr, seg)
        )


def _log_cycle_starts(scene: Scene, k_start: int) -> None:
    """P at the start of every cycle k >= ``k_start`` (the Poincare samples), shown like the path."""
    rr = scene.rr
    ix = scene.geom.ix
    scene.style(
        "world/path/cycle_starts", rr.Points2D.from_fields(colors=[(190, 250, 255)], radii=0.05, draw_order=21.0)
    )
    scene.rec.send_columns(
        "world/path/cycle_starts",
        indexes=scene.cycle_index(np.arange(k_start, scene.K + 1)),
        columns=rr.Points2D.columns(positions=scene.poincare[k_start:, ix : ix + 2]),
    )


def series(
    scene: Scene,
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
    """One plotted series: its style once (lines, or points), then its ``values`` on ``index``."""
    rr, rec = scene.rr, scene.rec
    if points:
        scene.style(entity, rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[2.5]))
    else:
        kw = {"interpolation_mode": "StepAfter"} if step else {}
        # zoomed out, many samples share a pixel: show their min-max envelope, not their average
        # (which would flatten the oscillation within a cycle)
        scene.style(
            entity, rr.SeriesLines(names=[name], colors=[color], widths=[width], aggregation_policy="MinMax", **kw)
        )
    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def log_time_series(scene: Scene, start: int = 0) -> None:
    """The joints phi_ij, the pose (x, y, theta0) and the inputs u of rows ``start ..`` on ``sim_time``."""
    N, S, U = scene.N, scene.states[start:], scene.inputs[start:]
    if not len(S):
        return
    index = [scene.rr.TimeColumn(TIMELINE, duration=scene.times[start:])]
    for jj in range(N):
        for i in range(3):
            label = f"phi_{i + 1}{jj + 1}"
            group = "root" if jj == 0 else "hinge"
            color = shade(BRANCH_COLORS[i], jj)
            series(scene, f"joints/{group}/{label}", f"{label} [rad]", color, index, S[:, 3 * jj + i])
    ix = scene.geom.ix
    series(scene, "pose/x", "x", XYZ_COLORS[0], index, S[:, ix])
    series(scene, "pose/y", "y", XYZ_COLORS[1], index, S[:, ix + 1])
    series(scene, "pose/theta0", "theta0 [rad]", XYZ_COLORS[2], index, S[:, ix + 2])
    if scene.data.case == 1:
        names = ["dx/dt", "dy/dt", "dtheta0/dt [rad/s]"]
        colors = XYZ_COLORS
    else:
        names = [f"dphi_{i + 1}1/dt [rad/s]" for i in range(3)]
        colors = BRANCH_COLORS
    for k in range(3):
        series(scene, f"inputs/u{k + 1}", f"u{k + 1} = {names[k]}", colors[k], index, U[:, k])


def shade(color, level: int):
    """A lighter shade of ``color`` for deeper joints / predictions."""
    t = min(0.55, 0.28 * level)
    return tuple(int(round(c + (255 - c) * t)) for c in color)


_LEVELS = {"ok": "INFO", "interrupted": "WARN"}


def _design_markdown(scene: Scene) -> str:
    d, g = scene.data, scene.geom
    case = "1 (reshape: u = base velocity)" if d.case == 1 else "2 (translate: u = root joint rates)"
    lines = [
        f"# {d.name}",
        "",
        f"**status:** `{d.status}`" + (f" -- {d.message}" if d.message else ""),
        "",
        f"- case {case}",
        f"- geometry: body radius {g.body_radius:g}, link length {g.link_length:g}, wheel offset "
        f"{g.wheel_offset:g}, {g.N} link(s) per branch",
        f"- {len(scene.times)} samples, t = {scene.times[0]:g} .. {scene.times[-1]:g} s; {scene.K} cycle(s)",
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


def log_text(scene: Scene) -> None:
    """The design notes (``design``) and the run's status (``log/status``)."""
    rr, rec, d = scene.rr, scene.rec, scene.data
    rec.log("design", rr.TextDocument(_design_markdown(scene), media_type=rr.MediaType.MARKDOWN), static=True)
    # the status arrives with the last sample (a text log view lists temporal rows only)
    level = _LEVELS.get(d.status, "ERROR")
    text = f"status {d.status}" + (f": {d.message}" if d.message else "")
    index = [rr.TimeColumn(TIMELINE, duration=scene.times[-1:])]
    last = scene.K if scene.sample_cycle is None else max(scene.K, int(scene.sample_cycle[-1]))
    index.append(rr.TimeColumn(CYCLE_TIMELINE, sequence=[last]))
    rec.send_columns("log/status", indexes=index, columns=rr.TextLog.columns(text=[text], level=[level]))
