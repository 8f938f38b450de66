"""Publication figures of trident runs: the paper's Figs. 3-8 redrawn from the simulator's data.

Pure functions: data in, a :class:`matplotlib.figure.Figure` out (never pyplot, so no figure leaks into
a global registry and nothing here changes matplotlib's global state); :func:`save_figure` writes one
file atomically (the paper's set: :func:`trident_cli.app.paper_figures.write_paper_figures`).  matplotlib
is an optional extra (``pip install "trident[figures]"``): it is imported inside the functions, and when it
is missing every function raises :class:`FiguresUnavailable` with the command that installs it.

Every drawing function takes any run (a :class:`trident_cli.viz.trace.RecordingData`), so the same code
draws the paper's scenarios and a user's own (``trident translate --figure out.png``)::

    draw_translation(data, equilibrium=..., exact_hinge=...)   # Fig. 3: x, y, theta0; phi_.1; phi_.2 against t
    draw_top_view(data)                                         # Fig. 4: path of P, robot to scale every few cycles
    draw_hinges(data, reference=-np.pi)                         # Fig. 5: hinges against t, distance to -pi per cycle
    draw_reshape(paper, exact, phase=0)                         # Figs. 6-7: Procedure 2's Step 3 / Step 4, exact beside
    draw_postures(data, target=...)                             # Fig. 8: initial and final posture to scale

Units: lengths are in the geometry's unit (the paper's: the body's circumradius is 1), angles in radians,
time in seconds (the gait's omega is in rad/s).  Series are named as in the paper (phi_11, ..., theta_0),
each line carries a ``gid`` (e.g. ``"a-phi_12"``; in SVG output it becomes the element's id) so that its
data can be found again: the drawn data are the run's arrays themselves, never resampled.
"""

from __future__ import annotations

import math
import os
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from trident_cli.model.geometry import Geometry, world_points
from trident_cli.viz.trace import RecordingData, cycle_start_times

if TYPE_CHECKING:  # pragma: no cover - only for the annotations
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "FORMATS",
    "PNG_DPI",
    "FigureWriteError",
    "FiguresUnavailable",
    "Marks",
    "TranslationColumn",
    "draw_hinges",
    "draw_postures",
    "draw_reshape",
    "draw_run",
    "draw_top_view",
    "draw_translation",
    "draw_translation_columns",
    "check_format",
    "require_matplotlib",
    "save_figure",
]

#: Output formats (matplotlib's names; also the file suffixes).
FORMATS = ("png", "svg", "pdf")
LENGTH_UNIT = "length unit"  #: the geometry's unit of length (the paper's body radius is 1)
#: The resolution of PNG output (dots per inch).
PNG_DPI = 200

# colours (the recordings' palette, record.py): branch 1 red, 2 green, 3 blue
_BRANCH = ("#e6554b", "#3fa34d", "#468ceb")
_POSE = ("#4287f5", "#f5822a", "#aa5ae6")  # x, y, theta0
_BODY_FACE = "#f5b428"
_BODY_EDGE = "#8a5a00"
_PATH = "#0097a7"
_MARK = "#444444"
_SWITCH = "#c2185b"
_SHADE = "#e8e8e8"


class FiguresUnavailable(RuntimeError):
    """matplotlib (the optional extra ``trident[figures]``) is not installed."""


def _mpl():
    """Import matplotlib lazily (an optional extra); raise :class:`FiguresUnavailable` if it is missing."""
    try:
        import matplotlib  # noqa: F401  (the parent first: a missing package fails here, not half-way)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.patches import Polygon
    except ImportError as e:
        raise FiguresUnavailable(
            f"figures need matplotlib, which is not installed ({e}); install the extra: pip install 'trident[figures]'"
        ) from None
    return {"Figure": Figure, "Canvas": FigureCanvasAgg, "Line2D": Line2D, "Polygon": Polygon}


def require_matplotlib() -> None:
    """Raise :class:`FiguresUnavailable` now if matplotlib is missing (before anything is run or drawn)."""
    _mpl()


def _new_figure(width: float, height: float, layout: str = "constrained") -> Figure:
    """A figure on its own Agg canvas (no pyplot: nothing registered globally, freed with the object).

    ``layout="compressed"`` for equal-aspect (to scale) axes: constrained layout that also closes the gaps
    a fixed aspect leaves, so that no label is pushed off the figure."""
    m = _mpl()
    fig = m["Figure"](figsize=(width, height), layout=layout)
    m["Canvas"](fig)
    return fig


# ---------------------------------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Marks:
    """What a figure marks besides a run's own data (all optional; each figure uses the ones it knows).

    ``equilibrium``: the first-order hinge equilibrium phi_.2* (eq. (19), (25)), (3(N-1),).
    ``exact_hinge``: the exact periodic orbit's hinge at the section t = kT (default: the run's
    ``hinge_fixed_point``).  ``target``: the reference shape phi^ref (3N,) of a reshape (eq. (27)).
    ``hinge_vicinity``: phi_.2^# of eq. (30) (a number or (3(N-1),)).  ``reference``: one angle the hinges
    are compared with in :func:`draw_hinges` (Fig. 5: -pi).
    """

    equilibrium: np.ndarray | None = None
    exact_hinge: np.ndarray | None = None
    target: np.ndarray | None = None
    hinge_vicinity: float | np.ndarray | None = None
    reference: float | None = None

    @classmethod
    def of(cls, value: Marks | Mapping[str, Any] | None) -> Marks:
        """A :class:`Marks` from itself, a plain mapping of its fields, or ``None`` (no marks)."""
        if value is None:
            return cls()
        if isinstance(value, Marks):
            return value
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - names)
        if unknown:
            raise ValueError(f"unknown marks {unknown}; known: {sorted(names)}")
        return cls(**dict(value))


@dataclass(frozen=True)
class TranslationColumn:
    """One column of :func:`draw_translation_columns`: a run and what to mark on its hinge panel."""

    data: RecordingData
    equilibrium: np.ndarray | None = None  #: phi_.2* (eq. (25)), drawn dashed
    exact_hinge: np.ndarray | None = None  #: exact orbit's hinge at t = kT; None: ``data.hinge_fixed_point``
    title: str | None = None


def _arrays(data: RecordingData) -> tuple[Geometry, np.ndarray, np.ndarray, np.ndarray]:
    """(geometry, times, states, poincare) as float arrays, with their shapes checked."""
    geom = data.geometry
    t = np.asarray(data.times, dtype=float)
    X = np.asarray(data.states, dtype=float)
    P = np.asarray(data.poincare, dtype=float)
    if t.ndim != 1 or t.size == 0 or X.shape != (t.size, geom.n_state):
        raise ValueError(f"{data.name}: times (M,) and states (M, {geom.n_state}) expected, got {t.shape}, {X.shape}")
    if P.ndim != 2 or P.shape[1] != geom.n_state or P.shape[0] < 1:
        raise ValueError(f"{data.name}: poincare (K+1, {geom.n_state}) expected, got {P.shape}")
    return geom, t, X, P


def _cycle_times(data: RecordingData) -> np.ndarray | None:
    """Times of the Poincare samples xi(kT): given, or recovered from the trajectory (as the recordings do)."""
    if data.cycle_times is not None:
        return np.asarray(data.cycle_times, dtype=float)
    return cycle_start_times(data.times, data.states, data.poincare)


def _hinge_vector(geom: Geometry, v, what: str) -> np.ndarray | None:
    """A per-hinge vector (3(N-1),) from a number or a vector, or None."""
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    nh = geom.n_shape - 3
    if a.ndim == 0:
        return np.full(nh, float(a))
    if a.shape != (nh,):
        raise ValueError(f"{what} must be a number or have shape ({nh},), got {a.shape}")
    return a


def _target_vector(geom: Geometry, v) -> np.ndarray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.shape != (geom.n_shape,):
        raise ValueError(f"target must have shape ({geom.n_shape},), got {a.shape}")
    return a


# ---------------------------------------------------------------------------------------------------
# labels
# ---------------------------------------------------------------------------------------------------


def _joint_name(geom: Geometry, k: int) -> tuple[str, str]:
    """(mathtext label, gid) of shape entry k: joints are ordered joint by joint, phi[3j + i] = phi_{i+1, j+1}."""
    j, i = divmod(k, 3)
    return rf"$\varphi_{{{i + 1}{j + 1}}}$", f"phi_{i + 1}{j + 1}"


def _group(j: int) -> str:
    """The paper's name of joint group j (0-based): phi_.1 roots, phi_.2 hinges, ..."""
    return rf"$\varphi_{{\cdot {j + 1}}}$"


_POSE_NAMES = ((r"$x$", "x"), (r"$y$", "y"), (r"$\theta_0$", "theta0"))


def _legend(ax: Axes, handles=None, **kw) -> None:
    """A legend outside the axes on the right (never over the data; constrained layout makes room)."""
    if handles is None:
        handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            borderaxespad=0.0,
            frameon=False,
            fontsize="small",
            handlelength=1.8,
            **kw,
        )


def _status_note(data: RecordingData) -> str:
    """A note for a run that stopped early (the figure then shows only part of it).  A goal not reached is
    no note: the data and the marks show it."""
    return {"singular": " (stopped at a singular posture)", "interrupted": " (interrupted)"}.get(data.status, "")


# ---------------------------------------------------------------------------------------------------
# Fig. 3: time responses of a translation
# ---------------------------------------------------------------------------------------------------


def draw_translation(
    data: RecordingData,
    *,
    equilibrium: np.ndarray | None = None,
    exact_hinge: np.ndarray | None = None,
    title: str | None = None,
) -> Figure:
    """The time responses of a run, as in the paper's Fig. 3 (Sec. IV-B).

    (a) the configuration: the position x, y and the heading theta_0 (two panels, one unit each); (b) the
    roots phi_.1; (c) the hinges phi_.2 (and further joints for N > 2, dashed, dotted), with the first-order
    equilibrium ``equilibrium`` = phi_.2* of eq. (25) dashed and the exact periodic orbit's hinge at the
    section t = kT dotted (``exact_hinge``, default ``data.hinge_fixed_point``), the Poincare samples
    xi(kT) as dots.  A centring lead-in before cycle 0 is shaded.  Works for any run (Case 1 or 2).
    """
    return draw_translation_columns(
        [TranslationColumn(data=data, equilibrium=equilibrium, exact_hinge=exact_hinge, title=title)]
    )


def draw_translation_columns(columns: Sequence[TranslationColumn], *, suptitle: str | None = None) -> Figure:
    """Fig. 3 for several runs side by side (e.g. the centred paper gait beside the literal one).

    One column per run, rows as in :func:`draw_translation`, the rows' y ranges shared so that the runs
    compare at a glance.  The columns' line gids are prefixed ``a-``, ``b-``, ...
    """
    columns = list(columns)
    if not columns:
        raise ValueError("draw_translation_columns needs at least one column")
    geoms = [_arrays(c.data)[0] for c in columns]
    rows = 4 if any(g.N >= 2 for g in geoms) else 3
    ncol = len(columns)
    ratios = [1.0, 0.8, 1.0, 1.4][:rows]  # the hinges, with their marks, get the most room
    fig = _new_figure((4.8 if ncol == 1 else 3.5 * ncol) + 1.4, 2.0 * sum(ratios) + 0.7)
    axes = fig.subplots(rows, ncol, sharex="col", sharey="row", squeeze=False, height_ratios=ratios)
    legends: list[dict[str, Any]] = [{} for _ in range(rows)]  # one per row, naming what any column draws
    for c, col in enumerate(columns):
        for r, hs in enumerate(_translation_column(axes[:, c], col, chr(ord("a") + c), first=(c == 0))):
            for h in hs:
                legends[r].setdefault(h.get_label(), h)
    for r in range(rows):
        _legend(axes[r, -1], list(legends[r].values()))
    if suptitle:
        fig.suptitle(suptitle, fontsize="medium")
    return fig


def _translation_column(axes, col: TranslationColumn, tag: str, *, first: bool) -> list[list]:
    """Draw one run into a column of axes; returns each row's legend handles."""
    data = col.data
    geom, t, X, P = _arrays(data)
    ct = _cycle_times(data)
    axes[0].set_title((col.title or data.name) + _status_note(data), fontsize="medium")
    legends = _pose_rows(axes, data, geom, t, X, tag, first=first)
    # (b) roots, (c) hinges (and outer joints), one colour per branch
    for r, ax in enumerate(axes[2:], start=2):
        joints = [0] if r == 2 else list(range(1, geom.N))
        handles = _joint_row(ax, geom, t, X, joints, tag, first=first)
        if r == 3:
            handles += _hinge_marks(ax, col, geom, ct, P, tag)
        legends.append(handles)
    for r, ax in enumerate(axes):
        _shade_lead_in(ax, t, ct, f"{tag}-lead-in-{r}")
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.margins(x=0.01)
    axes[-1].set_xlabel(r"time $t$ [s]")
    return legends


def _pose_rows(axes, data: RecordingData, geom: Geometry, t, X, tag: str, *, first: bool) -> list[list]:
    """Fig. 3 (a), the configuration: the position (a length) and the heading (an angle) on their own axes,
    a goal run's goal dashed in each coordinate's colour; returns the two rows' legend handles."""
    ix = geom.ix
    for k in range(3):
        lab, gid = _POSE_NAMES[k]
        axes[0 if k < 2 else 1].plot(t, X[:, ix + k], color=_POSE[k], lw=1.1, label=lab, gid=f"{tag}-{gid}")
    if first:
        axes[0].set_ylabel(rf"$x$, $y$ [{LENGTH_UNIT}]")
        axes[1].set_ylabel(r"$\theta_0$ [rad]")
    legends = [axes[0].get_legend_handles_labels()[0], axes[1].get_legend_handles_labels()[0]]
    if data.goal is not None:
        Line2D = _mpl()["Line2D"]
        goal = np.asarray(data.goal, dtype=float)
        for k, v in enumerate(goal):
            axes[0 if k < 2 else 1].axhline(
                v, color=_POSE[k], ls="--", lw=1.0, zorder=3, gid=f"{tag}-goal-{_POSE_NAMES[k][1]}"
            )
        for r in range(1 if goal.size == 2 else 2):
            legends[r].append(Line2D([], [], color=_MARK, ls="--", lw=1.0, label="goal"))
    return legends


def _joint_row(ax: Axes, geom: Geometry, t, X, joints: list[int], tag: str, *, first: bool) -> list:
    """Fig. 3 (b) or (c): the joint groups ``joints`` against time (one colour per branch, one line style
    per group); returns the row's legend handles."""
    styles = ["-", "--", ":"]
    for jj, j in enumerate(joints):
        for i in range(3):
            k = 3 * j + i
            lab, gid = _joint_name(geom, k)
            ax.plot(t, X[:, k], color=_BRANCH[i], lw=1.1, ls=styles[jj % 3], label=lab, gid=f"{tag}-{gid}")
    if first:
        ax.set_ylabel(", ".join(_group(j) for j in joints) + " [rad]")
    handles, _ = ax.get_legend_handles_labels()
    return handles


def _hinge_marks(ax: Axes, col: TranslationColumn, geom: Geometry, ct, P, tag: str) -> list:
    """The hinge panel's marks: the Poincare samples xi(kT) as dots, the first-order equilibrium phi_.2*
    (eq. (25)) dashed, the exact orbit's hinge at t = kT dotted; returns their legend handles."""
    Line2D = _mpl()["Line2D"]
    has_hinges = geom.N >= 2
    exact_hinge = col.exact_hinge if col.exact_hinge is not None else col.data.hinge_fixed_point
    exact = _hinge_vector(geom, exact_hinge, "exact_hinge") if has_hinges else None
    eq = _hinge_vector(geom, col.equilibrium, "equilibrium") if has_hinges else None
    handles = []
    if ct is not None and len(ct) == len(P):
        for i in range(3, geom.n_shape):
            ax.plot(
                ct,
                P[:, i],
                ls="none",
                marker="o",
                ms=2.4,
                mfc=_BRANCH[i % 3],
                mec="#212121",
                mew=0.4,
                zorder=4,
                gid=f"{tag}-poincare-{_joint_name(geom, i)[1]}",
            )
        handles.append(
            Line2D([], [], ls="none", marker="o", ms=3, mfc=_MARK, mec="#212121", mew=0.4, label=r"samples at $t = kT$")
        )
    if eq is not None:
        for h, v in enumerate(eq):
            ax.axhline(v, color=_BRANCH[h % 3], ls="--", lw=1.0, zorder=3, gid=f"{tag}-equilibrium-{h}")
        handles.append(Line2D([], [], color=_MARK, ls="--", lw=1.0, label=r"$\varphi_{\cdot 2}^{*}$ (first order)"))
    if exact is not None:
        for h, v in enumerate(exact):
            ax.axhline(v, color=_BRANCH[h % 3], ls=":", lw=1.6, zorder=3, gid=f"{tag}-exact-{h}")
        handles.append(Line2D([], [], color=_MARK, ls=":", lw=1.6, label="exact orbit at $t = kT$"))
    return handles


def _shade_lead_in(ax: Axes, t: np.ndarray, ct: np.ndarray | None, gid: str) -> None:
    """Shade the centring lead-in (the trajectory before cycle 0, :func:`trident_cli.model.gait.lead_in`)."""
    if ct is not None and len(ct) and ct[0] > t[0]:
        ax.axvspan(t[0], ct[0], color=_SHADE, lw=0, zorder=0, gid=gid)


# ---------------------------------------------------------------------------------------------------
# the robot to scale (Figs. 4 and 8)
# ---------------------------------------------------------------------------------------------------


def _draw_robot(
    ax: Axes,
    geom: Geometry,
    xi: np.ndarray,
    *,
    alpha: float = 1.0,
    gid: str = "robot",
    ghost: bool = False,
    zorder: float = 2.0,
) -> None:
    """The robot at state ``xi`` to scale: body triangle, links (one colour per branch), wheels, P.

    Positions from :func:`trident_cli.model.geometry.world_points`; a wheel is a short thick segment centred on
    its axle point along its link (it rolls along the link, eq. (1)).  ``ghost``: a dashed grey outline
    (a target posture).
    """
    m = _mpl()
    wp = world_points(geom, xi)
    edge = "#616161" if ghost else _BODY_EDGE
    ax.add_patch(
        m["Polygon"](
            wp["vertices"],
            closed=True,
            facecolor="none" if ghost else _BODY_FACE,
            edgecolor=edge,
            lw=1.0,
            ls="--" if ghost else "-",
            alpha=alpha,
            zorder=zorder,
            gid=f"{gid}-body",
        )
    )
    half = 0.125 * geom.link_length  # drawn wheel length: a quarter of the link
    for i in range(3):
        c = "#616161" if ghost else _BRANCH[i]
        J = wp["joints"][i]
        ax.plot(
            J[:, 0],
            J[:, 1],
            color=c,
            lw=0.9 if ghost else 1.6,
            ls=(0, (3, 2)) if ghost else "-",
            alpha=alpha,
            zorder=zorder + 0.1,
            solid_capstyle="round",
            gid=f"{gid}-branch{i + 1}",
        )
        if ghost:
            continue
        for j in range(geom.N):
            w, h = wp["wheels"][i, j], wp["headings"][i, j]
            d = half * np.array([math.cos(h), math.sin(h)])
            ax.plot(
                [w[0] - d[0], w[0] + d[0]],
                [w[1] - d[1], w[1] + d[1]],
                color="#212121",
                lw=3.2,
                alpha=alpha,
                zorder=zorder + 0.2,
                solid_capstyle="butt",
                gid=f"{gid}-wheel{i + 1}{j + 1}",
            )
    if not ghost:
        ax.plot(*wp["centre"], marker="o", ms=3.0, color="#212121", alpha=alpha, zorder=zorder + 0.3, gid=f"{gid}-P")
        front = wp["vertices"][1]  # vertex 2, the front: theta_0 is its heading
        ax.plot(
            *front, marker="o", ms=3.0, mfc="white", mec="#212121", alpha=alpha, zorder=zorder + 0.3, gid=f"{gid}-front"
        )


def _robot_extent(geom: Geometry, states: Iterable[np.ndarray]) -> tuple[float, float, float, float]:
    pts = []
    for xi in states:
        wp = world_points(geom, xi)
        pts += [wp["joints"].reshape(-1, 2), wp["vertices"]]
    a = np.concatenate(pts)
    a = a[np.all(np.isfinite(a), axis=1)]
    return float(a[:, 0].min()), float(a[:, 0].max()), float(a[:, 1].min()), float(a[:, 1].max())


def _set_extent(ax: Axes, ext: tuple[float, float, float, float], pad: float) -> None:
    """Equal-aspect limits around ``ext``: to scale, one length unit the same on both axes."""
    x0, x1, y0, y1 = ext
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal", adjustable="box")


def _branch_legend(ax: Axes, geom: Geometry, extra=()) -> None:
    Line2D = _mpl()["Line2D"]
    hs = [
        Line2D(
            [],
            [],
            color=_BRANCH[i],
            lw=1.6,
            label=f"branch {i + 1} (" + ", ".join(_joint_name(geom, 3 * j + i)[0] for j in range(geom.N)) + ")",
        )
        for i in range(3)
    ]
    hs.append(Line2D([], [], color="#212121", lw=3.2, solid_capstyle="butt", label="wheels"))
    hs.append(Line2D([], [], ls="none", marker="o", ms=3, color="#212121", label="P (centre)"))
    hs.append(Line2D([], [], ls="none", marker="o", ms=3, mfc="white", mec="#212121", label="front (vertex 2)"))
    _legend(ax, hs + list(extra))


def draw_top_view(data: RecordingData, *, every: int | None = None, title: str | None = None) -> Figure:
    """The run seen from above, as in the paper's Fig. 4: the path of P with the robot drawn to scale at the
    Poincare samples xi(kT) for k = 0, every, 2 every, ... and at the end (older postures fainter).

    ``every`` defaults to about a sixth of the cycles.  Equal aspect: to scale.  The goal of a goal run
    (``data.goal``) is marked.
    """
    geom, _, X, P = _arrays(data)
    _mpl()
    ix = geom.ix
    every = _every(every, len(P) - 1)
    drawn, labels = _top_view_postures(X, P, every)
    ext = list(_robot_extent(geom, drawn + [X[0]]))
    if data.goal is not None:
        g = np.asarray(data.goal, dtype=float)
        ext = [min(ext[0], g[0]), max(ext[1], g[0]), min(ext[2], g[1]), max(ext[3], g[1])]
    w, h = ext[1] - ext[0], ext[3] - ext[2]
    width = 7.0
    fig = _new_figure(width, min(max(2.5, (width - 2.2) * (h + 1) / (w + 1) + 0.8), 8.0), layout="compressed")
    ax = fig.add_subplot()
    for c, xi in enumerate(drawn):
        a = 0.25 + 0.75 * (c / max(1, len(drawn) - 1))
        _draw_robot(ax, geom, xi, alpha=a, gid=f"robot{c}", zorder=2.0 + 0.5 * c)
    path = ax.plot(X[:, ix], X[:, ix + 1], color=_PATH, lw=0.8, zorder=20, label="path of P", gid="path")[0]
    _label_postures(ax, [xi[ix : ix + 2] for xi in drawn], labels, 0.06 * max(ext[1] - ext[0], ext[3] - ext[2]))
    extra = [path]
    if data.goal is not None:
        g = np.asarray(data.goal, dtype=float)
        extra.append(
            ax.plot(g[0], g[1], marker="*", ms=10, color=_SWITCH, ls="none", zorder=22, label="goal", gid="goal")[0]
        )
    _set_extent(ax, tuple(ext), 0.4)
    ax.set_xlabel(rf"$x$ [{LENGTH_UNIT}]")
    ax.set_ylabel(rf"$y$ [{LENGTH_UNIT}]")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_title(
        f"{title or data.name + ': seen from above'}\nrobot every {every} cycles{_status_note(data)}", fontsize="medium"
    )
    _branch_legend(ax, geom, extra)
    return fig


def _every(every, K: int) -> int:
    """The cycles between two drawn postures: ``every`` checked, default about a sixth of the K cycles."""
    if every is None:
        every = max(1, round(K / 6))
    if int(every) != every or every < 1:
        raise ValueError(f"every must be a whole number >= 1, got {every!r}")
    return int(every)


def _top_view_postures(X: np.ndarray, P: np.ndarray, every: int) -> tuple[list[np.ndarray], list[str]]:
    """The states drawn from above, xi(kT) for k = 0, every, ..., and the end, with their labels."""
    K = len(P) - 1
    ks = list(range(0, K + 1, every))
    drawn = [P[k] for k in ks]
    labels = [f"$k = {k}$" for k in ks]
    if not np.array_equal(X[-1], P[ks[-1]]):
        # the end: the last sample when ``every`` does not divide K, or where a run stopped early
        drawn.append(X[-1])
        labels.append(f"$k = {K}$" if np.array_equal(X[-1], P[-1]) else "end")
    return drawn, labels


def _label_postures(ax: Axes, centres: list[np.ndarray], labels: list[str], gap: float) -> None:
    """Labels below P, on a light box (the path of P oscillates across P's own height).  Where the robots
    stand closer than ``gap`` only some are labelled, always the first and the last, so that none overlap."""

    def far(c: int, d: int) -> bool:
        return bool(np.linalg.norm(centres[c] - centres[d]) >= gap)

    labels = list(labels)
    last = len(centres) - 1
    keep = [last]
    for c in range(last - 1, 0, -1):
        if far(c, keep[-1]):
            keep.append(c)
    if last > 0:
        if far(0, keep[-1]):
            keep.append(0)
        elif len(keep) > 1:
            keep[-1] = 0  # the first rather than the one next to it
        else:
            labels[last] = f"{labels[0]}, {labels[last]}"  # the robot barely moved: one label for both
    for c in sorted(keep):
        ax.annotate(
            labels[c],
            centres[c],
            xytext=(0, -9),
            textcoords="offset points",
            fontsize="x-small",
            ha="center",
            va="top",
            zorder=21,
            color="#212121",
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
        )


def draw_postures(data: RecordingData, *, target: np.ndarray | None = None, title: str | None = None) -> Figure:
    """The initial and the final posture of a run drawn to scale side by side, as in the paper's Fig. 8.

    The initial posture is ``data.states[0]``, the final ``data.states[-1]``; both panels share their
    (equal-aspect) axes.  ``target`` (phi^ref, (3N,)): the target shape at the initial pose, drawn as a
    dashed outline in the final panel.
    """
    geom, t, X, _ = _arrays(data)
    n = geom.n_shape
    tgt = _target_vector(geom, target)
    first, last = X[0], X[-1]
    ghost = None if tgt is None else np.concatenate([tgt, first[n:]])
    ext = _robot_extent(geom, [first, last] + ([ghost] if ghost is not None else []))
    fig = _new_figure(7.6, 3.9, layout="compressed")
    axes = fig.subplots(1, 2, sharex=True, sharey=True, squeeze=False)[0]
    Line2D = _mpl()["Line2D"]
    for ax, xi, name, gid in ((axes[0], first, "initial", "initial"), (axes[1], last, "final", "final")):
        _draw_robot(ax, geom, xi, gid=gid)
        tm = t[0] if gid == "initial" else t[-1]
        shape = ", ".join(f"{0.0 if abs(v) < 0.005 else v:.2f}" for v in xi[:n])  # no "-0.00"
        ax.set_title(f"{name} posture, $t$ = {tm:.0f} s\n" + rf"$\varphi$ = [{shape}]", fontsize="small")
        _set_extent(ax, ext, 0.4)
        ax.set_xlabel(rf"$x$ [{LENGTH_UNIT}]")
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[0].set_ylabel(rf"$y$ [{LENGTH_UNIT}]")
    extra = []
    if ghost is not None:
        # on top, thin: where the final posture matches the target the dashes lie on the links
        _draw_robot(axes[1], geom, ghost, ghost=True, gid="target", zorder=5.0)
        extra.append(Line2D([], [], color="#616161", ls=(0, (3, 2)), lw=0.9, label=r"target $\varphi^{\mathrm{ref}}$"))
    _branch_legend(axes[1], geom, extra)
    fig.suptitle((title or f"{data.name}: initial and final posture") + _status_note(data), fontsize="medium")
    return fig


# ---------------------------------------------------------------------------------------------------
# Fig. 5: the hinges
# ---------------------------------------------------------------------------------------------------


def draw_hinges(
    data: RecordingData,
    *,
    reference: float | None = None,
    reference_label: str | None = None,
    equilibrium: np.ndarray | None = None,
    exact_hinge: np.ndarray | None = None,
    title: str | None = None,
) -> Figure:
    """The hinges phi_.2 (and further joints) against time, as in the paper's Fig. 5 (Sec. V-A).

    ``reference`` (e.g. -pi, the folded hinge of Fig. 5): drawn as a line, and a second panel shows each
    hinge's distance to it at the Poincare samples, |phi_i2(kT) - reference| (not wrapped: what the hinge
    still travels along its continuous path), on a log scale: Fig. 5's "quickly in initial stage, but decay
    gradually", the double root of eq. (29) at -pi.
    ``equilibrium`` (phi_.2*, dashed) and ``exact_hinge`` (default ``data.hinge_fixed_point``, dotted) as in
    :func:`draw_translation`.
    """
    geom, t, X, P = _arrays(data)
    if geom.N < 2:
        raise ValueError(f"{data.name}: the robot has one link per branch, so no hinges to draw")
    n = geom.n_shape
    ct = _cycle_times(data)
    Line2D = _mpl()["Line2D"]
    rows = 2 if reference is not None else 1
    ratios = [1.3, 1.0][:rows]
    fig = _new_figure(7.0, 2.6 * sum(ratios) + 0.5)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False, height_ratios=ratios)[:, 0]
    ax = axes[0]
    styles = ["-", "--", ":"]
    for k in range(3, n):
        lab, gid = _joint_name(geom, k)
        ax.plot(t, X[:, k], color=_BRANCH[k % 3], ls=styles[(k // 3 - 1) % 3], lw=1.1, label=lab, gid=gid)
    handles, _ = ax.get_legend_handles_labels()
    eq = _hinge_vector(geom, equilibrium, "equilibrium")
    exact = _hinge_vector(geom, exact_hinge if exact_hinge is not None else data.hinge_fixed_point, "exact_hinge")
    if eq is not None:
        for h, v in enumerate(eq):
            ax.axhline(v, color=_BRANCH[h % 3], ls="--", lw=0.9, gid=f"equilibrium-{h}")
        handles.append(Line2D([], [], color=_MARK, ls="--", lw=0.9, label=r"$\varphi_{\cdot 2}^{*}$ (first order)"))
    if exact is not None:
        for h, v in enumerate(exact):
            ax.axhline(v, color=_BRANCH[h % 3], ls=":", lw=1.4, gid=f"exact-{h}")
        handles.append(Line2D([], [], color=_MARK, ls=":", lw=1.4, label="exact orbit at $t = kT$"))
    if reference is not None:
        rl = reference_label or _angle_label(reference)
        handles.append(ax.axhline(reference, color=_MARK, ls="--", lw=1.0, label=rl, gid="reference"))
    ax.set_ylabel(", ".join(_group(j) for j in range(1, geom.N)) + " [rad]")
    ax.set_title((title or f"{data.name}: hinge joint angles") + _status_note(data), fontsize="medium")
    _legend(ax, handles)
    if reference is not None:
        ax2 = axes[1]
        if ct is None or len(ct) != len(P):
            raise ValueError(f"{data.name}: the Poincare samples' times are unknown (give RecordingData.cycle_times)")
        for k in range(3, n):
            lab, gid = _joint_name(geom, k)
            # not wrapped: the distance the hinge still has to travel along its own (continuous) path, the
            # one the upper panel shows (a hinge at +2 heading down to -pi is 2 + pi away, not pi - 2)
            d = np.abs(P[:, k] - reference)
            ax2.semilogy(
                ct,
                np.maximum(d, 1e-16),
                color=_BRANCH[k % 3],
                ls=styles[(k // 3 - 1) % 3],
                lw=1.1,
                marker="o",
                ms=1.8,
                label=lab,
                gid=f"distance-{gid}",
            )
        ref = _angle_label(reference).strip("$")
        diff = f"+ {ref[1:]}" if ref.startswith("-") else f"- {ref}"
        ax2.set_ylabel(rf"$|\varphi_{{i2}}(kT) {diff}|$ [rad]")
        ax2.grid(True, which="both", lw=0.4, alpha=0.5)
    for r, a in enumerate(axes):
        _shade_lead_in(a, t, ct, f"lead-in-{r}")
        a.margins(x=0.01)
    ax.grid(True, lw=0.4, alpha=0.5)
    axes[-1].set_xlabel(r"time $t$ [s]")
    return fig


def _angle_label(v: float) -> str:
    """A mathtext name of an angle: multiples of pi/4 as fractions of pi, others as decimals."""
    q = v / (np.pi / 4)
    if abs(q - round(q)) > 1e-9:
        return f"${v:.3g}$"
    num, den = round(q), 4
    g = math.gcd(num, den) or 1
    num, den = num // g, den // g
    if num == 0:
        return "$0$"
    sign = "-" if num < 0 else ""
    a = abs(num)
    top = r"\pi" if a == 1 else rf"{a}\pi"
    return f"${sign}{top}$" if den == 1 else f"${sign}{top}/{den}$"


# ---------------------------------------------------------------------------------------------------
# Figs. 6-7: Procedure 2 (and the exact reshape beside it)
# ---------------------------------------------------------------------------------------------------


def _phase_windows(data: RecordingData, ct: np.ndarray | None, t: np.ndarray) -> list[tuple[str, int, float, float]]:
    """(name, first cycle, start time, end time) of each phase of ``data.phases`` (at least one: the run)."""
    ph = sorted((int(c), str(nm)) for c, nm in data.phases)
    if not ph:
        return [("run", 0, float(t[0]), float(t[-1]))]
    K = len(np.asarray(data.poincare)) - 1
    out = []
    for p, (c, nm) in enumerate(ph):
        if c > K:
            raise ValueError(
                f"{data.name}: phase {nm!r} begins at cycle {c}, but the run ended after {K} cycles ({data.status})"
            )
        if ct is None:
            raise ValueError(f"{data.name}: the Poincare samples' times are unknown (give RecordingData.cycle_times)")
        end = float(t[-1]) if p + 1 == len(ph) or ph[p + 1][0] > K else float(ct[ph[p + 1][0]])
        out.append((nm, c, float(ct[c]), end))
    return out


def draw_reshape(
    paper_data: RecordingData,
    exact_data: RecordingData | None = None,
    *,
    phase: int | str | None = None,
    target: np.ndarray | None = None,
    hinge_vicinity: float | np.ndarray | None = None,
    exact_target: np.ndarray | None = None,
    title: str | None = None,
) -> Figure:
    """The shape during a reshape, as in the paper's Figs. 6 (Procedure 2, Step 3) and 7 (Step 4), Sec. V-C.

    Rows: the roots phi_.1 and the hinges phi_.2 against time.  The left column is ``paper_data``; its
    phases (``data.phases``, e.g. (0, "M1 approach"), (20, "M2 transfer")) are separated by vertical lines
    at the switch, labelled with the cycle.  ``phase`` (an index into the phases or a name) draws only that
    phase's time window (Fig. 6: phase 0, Fig. 7: phase 1); ``None`` draws the whole run.  Marked:
    ``hinge_vicinity`` = phi_.2^# of eq. (30) (dash-dot, the set M1 of eq. (31)), ``target`` = phi^ref
    (dashed).  ``exact_data`` (the exact reshape) is drawn beside it for comparison, whole, with
    ``exact_target`` (default ``target``).  The rows share their y range across the columns.
    """
    geom, t, _, P = _arrays(paper_data)
    if geom.N < 2:
        raise ValueError(f"{paper_data.name}: draw_reshape needs hinges (two or more links per branch)")
    windows = _phase_windows(paper_data, _cycle_times(paper_data), t)
    sel, lo, hi = _phase_window(paper_data, windows, phase, t)
    cols = [
        ("a", paper_data, (lo, hi), _target_vector(geom, target), _hinge_vector(geom, hinge_vicinity, "hinge_vicinity"))
    ]
    if exact_data is not None:
        eg, et, _, _ = _arrays(exact_data)
        if eg.n_shape != geom.n_shape:
            raise ValueError("the exact run's robot has a different number of joints")
        etgt = _target_vector(eg, exact_target if exact_target is not None else target)
        cols.append(("b", exact_data, (float(et[0]), float(et[-1])), etgt, None))
    fig = _new_figure(3.7 * len(cols) + 1.6, 5.6)
    axes = fig.subplots(2, len(cols), sharey="row", squeeze=False)
    row_handles: list[dict[str, Any]] = [{}, {}]  # one legend per row, naming what any column draws
    for c, (tag, data, (a, b), tg, sh) in enumerate(cols):
        for r in range(2):
            handles = _reshape_panel(axes[r, c], r, tag, data, (a, b), tg, sh)
            if c == 0:
                sw = _mark_switches(axes[r, c], windows, a, b, ("roots", "hinges")[r], label=(r == 0))
                if sw is not None:
                    handles.append(sw)
            for h in handles:
                row_handles[r].setdefault(h.get_label(), h)
            axes[r, c].set_ylabel((", ".join(_group(j) for j in _reshape_groups(data, r)) + " [rad]") if c == 0 else "")
            _finish_reshape_panel(axes[r, c], data, (a, b), f"{tag}-lead-in-{r}")
        axes[1, c].set_xlabel(r"time $t$ [s]")
        axes[0, c].set_title(_reshape_head(data, c, sel, windows, len(P) - 1) + _status_note(data), fontsize="medium")
    for r in range(2):
        _legend(axes[r, -1], list(row_handles[r].values()))
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def _phase_window(data: RecordingData, windows, phase: int | str | None, t) -> tuple[int | None, float, float]:
    """(index of the phase drawn or None for the whole run, its start and end times)."""
    if phase is None:
        return None, float(t[0]), float(t[-1])
    names = [w[0] for w in windows]
    if isinstance(phase, str):
        if phase not in names:
            raise ValueError(f"{data.name}: no phase {phase!r}; phases: {names}")
        sel = names.index(phase)
    else:
        if not 0 <= int(phase) < len(windows):
            raise ValueError(f"{data.name}: phase index {phase} out of range; phases: {names}")
        sel = int(phase)
    return sel, windows[sel][2], windows[sel][3]


def _reshape_groups(data: RecordingData, r: int) -> list[int]:
    """The joint groups of row r: the roots (row 0), the hinges and outer joints (row 1)."""
    return [0] if r == 0 else list(range(1, data.geometry.N))


def _reshape_panel(ax: Axes, r: int, tag: str, data: RecordingData, window, tg, sh) -> list:
    """Row r of one column of Figs. 6-7: the joints in the time window, the target phi^ref dashed, phi_.2^#
    (eq. (30)) dash-dot on the hinges; returns the panel's legend handles."""
    Line2D = _mpl()["Line2D"]
    g_, tt, XX, _ = _arrays(data)
    a, b = window
    mask = (tt >= a) & (tt <= b)
    styles = ["-", "--", ":"]
    for jj, j in enumerate(_reshape_groups(data, r)):
        for i in range(3):
            k = 3 * j + i
            lab, gid = _joint_name(g_, k)
            ax.plot(tt[mask], XX[mask, k], color=_BRANCH[i], ls=styles[jj % 3], lw=1.1, label=lab, gid=f"{tag}-{gid}")
    handles, _ = ax.get_legend_handles_labels()
    if tg is not None:
        ks = list(range(3)) if r == 0 else list(range(3, g_.n_shape))
        _hlines(ax, tg[ks], ks, "--", f"{tag}-target")
        handles.append(Line2D([], [], color=_MARK, ls="--", lw=1.0, label=r"$\varphi^{\mathrm{ref}}$"))
    if r == 1 and sh is not None:
        _hlines(ax, sh, list(range(3, g_.n_shape)), "-.", f"{tag}-vicinity")
        handles.append(Line2D([], [], color=_MARK, ls="-.", lw=1.0, label=r"$\varphi_{\cdot 2}^{\#}$ (set $M_1$)"))
    return handles


def _finish_reshape_panel(ax: Axes, data: RecordingData, window, gid: str) -> None:
    """Grid, the time window's limits, the lead-in shaded."""
    a, b = window
    ax.grid(True, lw=0.4, alpha=0.5)
    # a small margin, so that a switch on the window's edge is not hidden by the spine
    span = max(b - a, 1e-9)
    ax.set_xlim(a - 0.03 * span, b + 0.03 * span)
    _shade_lead_in(ax, np.asarray(data.times, dtype=float), _cycle_times(data), gid)


def _reshape_head(data: RecordingData, c: int, sel: int | None, windows, K: int) -> str:
    """A column's title: the phase drawn and its cycles (left), the whole exact run (right)."""
    if c != 0:
        return f"{data.name}: {len(np.asarray(data.poincare)) - 1} cycles"
    if sel is None:
        return data.name
    nm, c0, _, _ = windows[sel]
    c1 = windows[sel + 1][1] if sel + 1 < len(windows) else K
    return f"{nm}: cycles {c0}–{c1}"


def _hlines(ax: Axes, values: np.ndarray, joints: list[int], ls: str, gid: str) -> None:
    """Horizontal marks, one per joint in its branch's colour; a value several joints share is drawn once,
    grey (one line in one colour would seem to concern one branch only).  gids ``<gid>-<joint index>``."""
    values = np.asarray(values, dtype=float)
    for v in np.unique(values):
        ks = [k for k, x in zip(joints, values) if x == v]
        color = _BRANCH[ks[0] % 3] if len(ks) == 1 else _MARK
        ax.axhline(v, color=color, ls=ls, lw=1.0, zorder=3, gid=f"{gid}-" + "-".join(str(k) for k in ks))


def _mark_switches(ax: Axes, windows, a: float, b: float, row: str, *, label: bool):
    """Vertical lines where one phase switches to the next (Procedure 2: Step 3 -> Step 4); the handle or None."""
    h = None
    for p in range(1, len(windows)):
        nm, c, ts, _ = windows[p]
        if a - 1e-9 <= ts <= b + 1e-9:
            h = ax.axvline(ts, color=_SWITCH, lw=1.2, ls="-", gid=f"{row}-switch-{p}", label=f"switch ($k$ = {c})")
            if label:
                before = ts >= b - 1e-9  # the switch ends the window: write on its left
                ax.annotate(
                    f"switch to {nm}",
                    (ts, 1.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(-3 if before else 3, -3),
                    textcoords="offset points",
                    ha="right" if before else "left",
                    va="top",
                    fontsize="x-small",
                    color=_SWITCH,
                )
    return h


# ---------------------------------------------------------------------------------------------------
# one figure for any run (``--figure``)
# ---------------------------------------------------------------------------------------------------


def draw_run(data: RecordingData, marks: Marks | Mapping[str, Any] | None = None) -> Figure:
    """The figure that fits a run (for ``trident translate|reshape --figure``).

    Case 2 (translation) -> :func:`draw_translation` (Fig. 3); Case 1 (reshaping: the pose returns every
    cycle, the shape is the story) -> :func:`draw_reshape` of the whole run, phases and switches marked
    (Figs. 6-7); a robot without hinges -> :func:`draw_translation`.
    """
    mk = Marks.of(marks)
    if data.case == 1 and data.geometry.N >= 2:
        return draw_reshape(data, target=mk.target, hinge_vicinity=mk.hinge_vicinity)
    return draw_translation(data, equilibrium=mk.equilibrium, exact_hinge=mk.exact_hinge)


# ---------------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------------


class FigureWriteError(OSError):
    """A figure could not be written (e.g. a full disk): nothing of it is left behind; ``written`` holds the
    figures that were complete before it."""

    def __init__(self, path: Path, err: OSError, written: list[Path]) -> None:
        super().__init__(err.errno, err.strerror or str(err), str(path))
        self.path, self.written = path, list(written)


def check_format(fmt: str) -> str:
    """The format name of ``fmt`` (png, svg, pdf; any case, a leading dot allowed), or ValueError."""
    f = str(fmt).lower().lstrip(".")
    if f not in FORMATS:
        raise ValueError(f"unknown figure format {fmt!r}; use one of {', '.join(FORMATS)}")
    return f


def save_figure(fig: Figure, path: str | os.PathLike, fmt: str | None = None, *, dpi: int = PNG_DPI) -> Path:
    """Write ``fig`` to ``path`` atomically and return the path.

    ``fmt`` (png, svg, pdf) defaults to the path's suffix.  The file is written next to ``path`` under a
    temporary name and renamed onto it when complete, so an existing figure is never half-written and a
    failure leaves it as it was.  The output is reproducible: the same figure gives the same bytes (no
    creation date in the metadata, fixed SVG id salt).
    """
    path = Path(path)
    f = check_format(fmt if fmt is not None else (path.suffix or "."))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    meta = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[f]
    import matplotlib

    # SVG ids are salted with a random uuid unless svg.hashsalt is set: fix it (for this call only) so that
    # the same figure gives the same file
    rc = {"svg.hashsalt": "trident"} if f == "svg" else {}
    try:
        with open(tmp, "xb") as fh, matplotlib.rc_context(rc):
            fig.savefig(fh, format=f, dpi=dpi, metadata=meta)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
