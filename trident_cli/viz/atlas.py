"""The atlas recording of `trident sweep`: a sweep's table drawn in Rerun (:mod:`trident_cli.sweep`
computes the table and its summary; this module only draws them).

Entity paths: atlas/<group>/stability/{unfolded_stable,folded,not_stable,singular,invalid,paper,axes} and
atlas/<group>/speed/{points,paper,axes} (kappa directions on the unit sphere, one group per value of the other
swept keys, e.g. per epsilon), atlas/<group>/fold/{points,folded,paper,axes} (stable points coloured by how
near a hinge comes to +-pi), atlas/grid/{stability,speed} (2-D product sweeps: heat maps with labelled axes),
atlas/summary (Markdown).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from trident_cli.viz.rrd import write_atomically

__all__ = [
    "ATLAS_MAX_POINTS",
    "ATLAS_TIMELINE",
    "KAPPA_COLS",
    "atlas_blueprint",
    "atlas_columns",
    "atlas_markdown",
    "group_mask",
    "groups_of",
    "log_atlas",
    "log_markers",
    "log_sphere",
    "slug",
    "sphere_views",
    "table_column",
    "write_atlas_recording",
]

#: The timeline of a live atlas: how many points were finished when a chunk's points were logged.
ATLAS_TIMELINE = "sweep_points"
#: The swept columns of a gait's kappa direction (k12, k23, k31: the sphere views' x, y, z).
KAPPA_COLS = ["gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"]
#: Anchors of the viridis colour map (dark purple -> yellow).
_VIRIDIS = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], dtype=float)
#: Most points drawn per entity (larger sweeps are thinned evenly for the picture; the table has them all).
ATLAS_MAX_POINTS = 200_000


def _cmap(t: np.ndarray) -> np.ndarray:
    """Viridis colours (uint8 RGB) of t in [0, 1] (NaN: grey)."""
    t = np.asarray(t, dtype=float)
    x = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(x.astype(int), len(_VIRIDIS) - 2)
    f = (x - i)[..., None]
    rgb = _VIRIDIS[i] * (1 - f) + _VIRIDIS[i + 1] * f
    rgb[~np.isfinite(t)] = (90, 90, 90)
    return rgb.astype(np.uint8)


def _norm(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``v`` scaled so that [lo, hi] is [0, 1] (all 0.5 when the range is empty)."""
    return (v - lo) / (hi - lo) if hi > lo else np.full_like(v, 0.5)


def _thin(idx: np.ndarray) -> np.ndarray:
    """Every n-th of ``idx``, so that at most :data:`ATLAS_MAX_POINTS` are drawn."""
    if idx.size <= ATLAS_MAX_POINTS:
        return idx
    return idx[:: math.ceil(idx.size / ATLAS_MAX_POINTS)]


def slug(label: str) -> str:
    """A group's label as an entity path part (``epsilon = 0.2`` -> ``epsilon=0.2``)."""
    s = "".join(c if c.isalnum() or c in "-_." else "_" for c in label.replace(" = ", "="))
    return s.strip("_") or "all"


def atlas_markdown(info: dict) -> str:
    """The finished atlas's summary (``atlas/summary``): the sweep, each group's counts and fastest gait, a legend."""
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


def _static_emit(rr, rec):
    """Log an atlas entity's points once, static (the finished atlas)."""

    def emit(entity: str, positions: np.ndarray, colors: np.ndarray, radius: float) -> None:
        rec.log(entity, rr.Points3D(positions, colors=colors, radii=radius), static=True)

    return emit


def log_markers(rr, rec, base: str, info: dict) -> None:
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


def sphere_views(rr, base: str, label: str, live: bool = False) -> list:
    """A group's three sphere views (stability, speed, fold distance); ``live``: every chunk's points so far."""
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


def log_sphere(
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
    emit = emit or _static_emit(rr, rec)
    ok = status[sel] == "ok"

    def points(entity: str, idx: np.ndarray, colors, radius: float) -> None:
        idx = _thin(idx)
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
        lambda i: _cmap(_norm(cols["rate"][i], lo, hi)),
        0.022,
    )
    points(f"{st}/folded", sel[ok & stable[sel] & ~ustable[sel]], (110, 110, 110), 0.011)
    points(f"{st}/not_stable", sel[ok & ~stable[sel]], (235, 235, 235), 0.011)
    points(f"{st}/singular", sel[status[sel] == "singular"], (255, 40, 40), 0.02)
    points(f"{st}/invalid", sel[status[sel] == "invalid"], (255, 0, 255), 0.02)
    sp = f"{base}/speed"
    slo, shi = ranges["speed"]
    points(f"{sp}/points", sel[ok & ~ustable[sel]], lambda i: _cmap(_norm(cols["speed"][i], slo, shi)), 0.012)
    points(
        f"{sp}/unfolded_stable",
        sel[ok & ustable[sel]],
        lambda i: _cmap(_norm(cols["speed"][i], slo, shi)),
        0.022,
    )
    # the fold: stable points by their least fold distance over [0, pi/2] (purple: at +-pi, yellow: a right
    # angle or more); the folded ones (within the fold margin) drawn larger
    fo = f"{base}/fold"
    has = ok & stable[sel] & np.isfinite(cols["fold_min"][sel])

    def fcol(i):
        return _cmap(_norm(cols["fold_min"][i], 0.0, np.pi / 2))

    points(f"{fo}/points", sel[has & ustable[sel]], fcol, 0.012)
    points(f"{fo}/folded", sel[has & ~ustable[sel]], fcol, 0.022)
    if markers:
        log_markers(rr, rec, base, info)
    return sphere_views(rr, base, ranges["label"])


def _log_grid(rr, rec, table, info: dict, cols: dict) -> list:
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
        t = _norm(v, lo, hi)
        img = _cmap(1.0 - t if invert else t)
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


def table_column(table, name, fill=np.nan):
    """A column of ``table`` as an array, its nulls ``fill``."""
    c = table.column(name).combine_chunks()
    if c.null_count:
        c = c.fill_null(fill)
    return np.asarray(c.to_numpy(zero_copy_only=False))


def _list_column(table, name, width):
    """A list column of ``table`` (lists of ``width``) as a (rows, width) array, NaN where null."""
    c = table.column(name).combine_chunks()
    out = np.full((len(c), width), np.nan)
    valid = ~np.asarray(c.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    if valid.any():
        out[valid] = np.asarray(c.flatten().to_numpy(zero_copy_only=False), dtype=float).reshape(-1, width)
    return out


def atlas_columns(table, info: dict) -> dict:
    """The columns the atlas draws, as arrays (rows of ``table``); ``u``: the unit kappa directions (or None)."""
    P = table.num_rows
    cols = {"status": table_column(table, "status", "")}
    if info["mode"] != "reshape":
        cols["stable"] = table_column(table, "stable", False).astype(bool)
        cols["unfolded_stable"] = table_column(table, "unfolded_stable", False).astype(bool)
        cols["speed"] = table_column(table, "speed")
        mult = _list_column(table, "multipliers_abs", 3)
        # the closest any hinge's attracting orbit comes to +-pi along the cycle (NaN: no column, or no attractor)
        fdm = (
            _list_column(table, "fold_distance_min", 3)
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
        sc = _list_column(table, "shape_change_per_cycle", 6)
        cols["stable"] = np.zeros(P, bool)
        cols["unfolded_stable"] = np.zeros(P, bool)
        cols["speed"] = np.linalg.norm(sc, axis=1)  # the picture's "speed": |shape change| per cycle
        cols["max_mult"] = np.full(P, np.nan)
        cols["fold_min"] = np.full(P, np.nan)
    # attraction rate log10(1 - max|mu|), larger is faster (yellow)
    with np.errstate(divide="ignore", invalid="ignore"):
        cols["rate"] = np.log10(np.maximum(1e-16, 1.0 - cols["max_mult"]))
    cols["u"] = None
    if all(c in table.column_names for c in KAPPA_COLS) and P:
        k = np.stack([table_column(table, c) for c in KAPPA_COLS], axis=1)
        nk = np.linalg.norm(k, axis=1, keepdims=True)
        cols["u"] = np.divide(k, nk, out=np.zeros_like(k), where=nk > 0)
    return cols


def _colour_ranges(cols: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """The colour ranges: the rate over its 2nd..98th percentiles (unfolded stable points), the speed of ok points."""
    um = cols["unfolded_stable"] & np.isfinite(cols["rate"])
    mlo, mhi = tuple(float(q) for q in np.percentile(cols["rate"][um], [2, 98])) if um.any() else (0.0, 1.0)
    okm = (cols["status"] == "ok") & np.isfinite(cols["speed"])
    slo, shi = (float(cols["speed"][okm].min()), float(cols["speed"][okm].max())) if okm.any() else (0.0, 1.0)
    return (mlo, mhi), (slo, shi)


def groups_of(info: dict) -> list[dict]:
    """The groups (one per value of the other swept keys) from the summary, else the spec, else one of all points."""
    return (info.get("summary") or {}).get("groups") or info.get("groups") or [{"label": "all points", "values": {}}]


def group_mask(table, g: dict) -> np.ndarray:
    """The rows of ``table`` in group ``g`` (its swept values)."""
    mask = np.ones(table.num_rows, bool)
    for c, v in g["values"].items():
        mask &= table_column(table, c) == v
    return mask


def log_atlas(rr, rec, table, info: dict, *, markers: bool = True) -> list:
    """Log the finished atlas of ``table`` (static) and return its views."""
    P = table.num_rows
    cols = atlas_columns(table, info)
    views: list = []
    if cols["u"] is not None:
        (mlo, mhi), (slo, shi) = _colour_ranges(cols)
        for g in groups_of(info):
            base = f"atlas/{slug(g['label'])}"
            views += log_sphere(
                rr,
                rec,
                base,
                cols["u"],
                np.flatnonzero(group_mask(table, g)),
                cols,
                info,
                {"rate": (mlo, mhi), "speed": (slo, shi), "label": g["label"]},
                markers=markers,
            )
    if len(info.get("axes") or []) == 2 and all(len(a["columns"]) == 1 for a in info["axes"]) and P:
        views += _log_grid(rr, rec, table, info, cols)
    return views


def atlas_blueprint(rr, views: list, *, live: bool = False):
    """The atlas layout: the views in a grid beside the summary; ``live``: the panels collapsed, the atlas timeline."""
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
    """Write the atlas of a sweep table (see ``trident_cli.sweep``) as a Rerun recording; returns the path.

    ``spec_info`` is :func:`trident_cli.sweep.spec.spec_info` with its ``summary``
    (:func:`trident_cli.sweep.atlas.atlas_summary`).  Written to a temporary file and renamed, like
    :func:`write_recording`.
    """
    import rerun as rr

    info = spec_info

    def log(rec) -> None:
        views = log_atlas(rr, rec, table, info)
        rec.send_blueprint(atlas_blueprint(rr, views), make_active=False, make_default=True)
        rec.send_recording_name(f"{info['name']} atlas")
        rec.log("atlas/summary", rr.TextDocument(atlas_markdown(info), media_type=rr.MediaType.MARKDOWN), static=True)

    return write_atomically(Path(path), f"{info['name']}-atlas", "trident.record.atlas", log)
