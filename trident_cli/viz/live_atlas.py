"""A sweep's atlas streamed live (:class:`LiveAtlas`): the streams of :class:`~trident_cli.viz.live.LiveRecording`,
the drawing of :mod:`trident_cli.viz.atlas`."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from trident_cli.viz.atlas import (
    ATLAS_MAX_POINTS,
    ATLAS_TIMELINE,
    KAPPA_COLS,
    atlas_blueprint,
    atlas_columns,
    atlas_markdown,
    group_mask,
    groups_of,
    log_atlas,
    log_markers,
    log_sphere,
    slug,
    sphere_views,
    table_column,
)
from trident_cli.viz.live import LIVE_EMIT_S, LiveRecording

__all__ = ["LiveAtlas"]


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
      :func:`~trident_cli.viz.atlas.write_atlas_recording` logs it (static data shadow the provisional rows of
      the same entities, so the viewer and the file show the finished atlas), its blueprint and summary; then
      the file is renamed onto ``path``.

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
        """``info``: :func:`trident_cli.sweep.spec.spec_info` with ``groups``
        (:func:`trident_cli.sweep.atlas.atlas_groups`)."""
        import rerun as rr

        self._info = info
        self._stride = max(1, math.ceil(int(info.get("points") or 0) / ATLAS_MAX_POINTS))
        self.rec.send_recording_name(f"{info['name']} atlas")
        views: list = []
        if all(c in (info.get("swept_columns") or []) for c in KAPPA_COLS):
            for g in groups_of(info):
                base = f"atlas/{slug(g['label'])}"
                log_markers(rr, self.rec, base, info)
                views += sphere_views(rr, base, g["label"], live=True)
        self.rec.send_blueprint(atlas_blueprint(rr, views, live=True), make_active=True, make_default=True)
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
        if self._finished or self._info is None or table.num_rows == 0:
            return
        cols = atlas_columns(table, self._info)
        self._count(table, cols)
        if cols["u"] is not None:
            self._draw_chunk(table, cols)
        self._summary()
        self._flush()
        now = time.monotonic()
        if now - self._last_check >= LIVE_EMIT_S:
            self._last_check = now
            self._check_viewer()

    def _count(self, table, cols: dict) -> None:
        """The running counts of the summary: points, chunks, statuses, stable and unfolded stable points."""
        self._points += table.num_rows
        self._chunks += 1
        for key in ("ok", "singular", "invalid"):
            self._counts[key] += int(np.sum(cols["status"] == key))
        self._counts["stable"] += int(cols["stable"].sum())
        self._counts["unfolded_stable"] += int(cols["unfolded_stable"].sum())

    def _draw_chunk(self, table, cols: dict) -> None:
        """A chunk's points (every ``stride``-th point of the sweep) on its groups' spheres, on
        :data:`ATLAS_TIMELINE`, coloured with the ranges of the points drawn so far."""
        import rerun as rr

        keep = (table_column(table, "point").astype(np.int64) % self._stride) == 0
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

        for g in groups_of(self._info):
            sel = np.flatnonzero(keep & group_mask(table, g))
            if sel.size:
                log_sphere(
                    rr,
                    self.rec,
                    f"atlas/{slug(g['label'])}",
                    cols["u"],
                    sel,
                    cols,
                    self._info,
                    {"rate": ranges[0], "speed": ranges[1], "label": g["label"]},
                    emit=emit,
                    markers=False,
                )

    def send(self) -> None:  # nothing is held back: every chunk is sent when it arrives
        return

    def finish(self, table, info: dict) -> Path | None:  # type: ignore[override]
        """The finished atlas of the whole ``table`` (``info`` with its ``summary``, as for
        :func:`~trident_cli.viz.atlas.write_atlas_recording`) and its blueprint; write the file and return its
        path (None without)."""
        import rerun as rr
        from rerun.error_utils import catch_and_log_exceptions

        if self._finished:
            raise RuntimeError("this live atlas is finished already")
        self._finished = True
        try:
            with catch_and_log_exceptions(context="trident.record.live_atlas", strict=True):
                started = self._info is not None
                views = log_atlas(rr, self.rec, table, info, markers=not started)
                self.rec.send_blueprint(atlas_blueprint(rr, views), make_active=True, make_default=True)
                if not started:
                    self.rec.send_recording_name(f"{info['name']} atlas")
                self.rec.log(
                    "atlas/summary",
                    rr.TextDocument(atlas_markdown(info), media_type=rr.MediaType.MARKDOWN),
                    static=True,
                )
        except BaseException:
            self.close()
            raise
        return self._end_streams()
