"""The layout of a run's recording (a Rerun blueprint, sent inside the file and to a live viewer).

Left: the robot view over the design notes and the log; right: two tabs of plots, the motion on
``sim_time`` and the limit cycle per cycle.  Every plot shows its whole data range on whichever timeline
is active; the robot view frames the whole scene, mirrored so that +y points up (:mod:`trident_cli.viz.scene`).
"""

from __future__ import annotations

from trident_cli.viz.scene import CYCLE_TIMELINE, TIMELINE, Scene, margin

__all__ = ["run_blueprint"]


def run_blueprint(scene: Scene, *, live: bool = False):
    """The layout; ``live``: the time cursor follows the newest data (a provisional live blueprint)."""
    rrb = scene.rr.blueprint
    time_views = _motion_views(scene)
    cycle_views = _cycle_views(scene)
    notes = rrb.Tabs(
        rrb.TextDocumentView(origin="/design", name="design"),
        rrb.TextLogView(origin="/log", name="log"),
    )
    tabs = [rrb.Grid(*time_views, grid_columns=2, name="motion (sim_time)")]
    if cycle_views:
        tabs.append(rrb.Grid(*cycle_views, grid_columns=2, name="limit cycle (per cycle)"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(_robot_view(scene), notes, row_shares=[2.6, 1.4]),
            rrb.Tabs(*tabs, active_tab=0),
            column_shares=[1.15, 1.0],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=TIMELINE, play_state="following" if live else "paused"),
    )


def _robot_view(scene: Scene):
    """The robot in 2D, framed around the whole scene; the path so far up to the time cursor."""
    rrb = scene.rr.blueprint
    x0, x1, y0, y1 = scene.extent
    _, m = margin(scene.extent)
    # the view's frame is the root, where y is mirrored (see trident_cli.viz.scene)
    bounds = rrb.VisualBounds2D(x_range=[x0 - m, x1 + m], y_range=[-(y1 + m), -(y0 - m)])
    from_start = rrb.TimeRangeBoundary.infinite()
    # the path so far: everything from the start up to the time cursor, on either timeline
    ranges = [
        rrb.VisibleTimeRange(tl, start=from_start, end=rrb.TimeRangeBoundary.cursor_relative())
        for tl in (TIMELINE, CYCLE_TIMELINE)
    ]
    return rrb.Spatial2DView(
        origin="/",
        contents="+ /world/**",
        name="robot (x right, y up)",
        visual_bounds=bounds,
        overrides={
            "/world/path": rrb.VisibleTimeRanges(ranges),
            "/world/path/cycle_starts": rrb.VisibleTimeRanges(ranges),
        },
    )


def _plot(rrb, origin: str, name: str, contents=None):
    """A time series view that shows its whole data range on whichever timeline is active."""
    whole = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    kw = {} if contents is None else {"contents": contents}
    return rrb.TimeSeriesView(
        origin=origin,
        name=name,
        axis_x=rrb.TimeAxis(view_range=whole),
        plot_legend=rrb.PlotLegend(corner="RightTop"),
        **kw,
    )


def _motion_views(scene: Scene) -> list:
    """The plots on ``sim_time``: root joints, hinges (N > 1), the position and heading of P, the inputs."""
    rrb = scene.rr.blueprint
    case_label = "base velocity" if scene.data.case == 1 else "root rates"
    views = [_plot(rrb, origin="/joints/root", name="root joints phi_i1 [rad]")]
    if scene.N > 1:
        views.append(_plot(rrb, origin="/joints/hinge", name="hinge joints phi_ij, j>=2 [rad]"))
    views += [
        _plot(rrb, origin="/pose", contents=["+ /pose/x", "+ /pose/y"], name="position of P: x, y"),
        _plot(rrb, origin="/pose", contents=["+ /pose/theta0"], name="heading theta0 [rad]"),
        _plot(rrb, origin="/inputs", name=f"inputs u ({case_label})"),
    ]
    return views


def _cycle_views(scene: Scene) -> list:
    """The plots per cycle (:mod:`trident_cli.viz.cycles`), then one per group of extra cycle series."""
    rrb = scene.rr.blueprint
    data = scene.data
    views = []
    if not (scene.K >= 1 or data.cycle_series):
        return views
    if scene.N > 1:
        views.append(_plot(rrb, origin="/cycles/hinge", name="hinges at the Poincare section (k-th cycle start) [rad]"))
    if data.hinge_fixed_point is not None or "distance" in scene.extra_groups:
        views.append(
            _plot(rrb, origin="/cycles/distance", name="log10 |phi.2(kT) - phi.2*| (distance to the hinge fixed point)")
        )
    if scene.K >= 1:
        views += [
            _plot(
                rrb,
                origin="/cycles/displacement",
                contents=["+ /cycles/displacement/dx/**", "+ /cycles/displacement/dy/**"],
                name="displacement per cycle: dx, dy (world)",
            ),
            _plot(rrb, origin="/cycles/displacement/dtheta", name="displacement per cycle: dtheta0 [rad]"),
        ]
    if data.phases:
        views.append(_plot(rrb, origin="/cycles/phase", name="phase"))
    covered = {str(v.origin) for v in views if v.contents == "$origin/**"}
    for g in scene.extra_groups:
        if f"/cycles/{g}" in covered:
            continue  # e.g. "distance/..." joins the distance plot
        names = sorted(n.strip("/") for n in data.cycle_series if n.strip("/").split("/")[0] == g)
        views.append(_plot(rrb, origin=f"/cycles/{g}", name=g, contents=[f"+ /cycles/{n}" for n in names]))
    return views
