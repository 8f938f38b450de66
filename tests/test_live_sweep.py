"""Live streaming of `trident sweep` (the atlas fills as chunks finish) and of the goal mode of `trident translate`
(the robot moves cycle by cycle), tested the way a user sees it: a headless viewer, the command in a subprocess,
``get_state()`` looked at while the command is held at a progress report (the test-only ``TRIDENT_TEST_HOLD``,
tests/cli_helpers.py ``Hold``), so that nothing depends on the machine's speed.  The live atlas file holds the
finished atlas exactly as :func:`~trident_cli.viz.atlas.write_atlas_recording` writes it (the provisional
per-chunk rows aside), and its final blueprint; the live goal run's file equals
:func:`~trident_cli.viz.rrd.write_recording`'s.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import rerun as rr
from cli_helpers import Hold
from env_helpers import HANG_GUARD, wait_for
from test_live import (  # noqa: F401
    TRIDENT,
    _close_viewer_midway,
    _content,
    _end,
    _free_port,
    _held_with_data,
    _one_json,
    _sim_time_end,
    _start,
    viewer,
)
from test_sweep import SMALL, fake_evaluator, write

from trident_cli import sweep
from trident_cli.app import load, translate_run
from trident_cli.app.scenario import default_scenario_path
from trident_cli.viz.atlas import ATLAS_TIMELINE, write_atlas_recording
from trident_cli.viz.live import LiveRecording
from trident_cli.viz.live_atlas import LiveAtlas
from trident_cli.viz.rrd import write_recording

#: 2 x 20,000 kappa directions in 40 chunks: about three seconds of computing on one worker.
LIVE_SWEEP = """\
name = "live-sweep"
[initial]
shape = ["pi/2", 0, "-pi/2", 0, 0, 0]
[gait]
epsilon = 0.2
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
chunk = 1000
[sweep.axes]
"gait.epsilon" = [0.1, 0.2]
"gait.kappa" = { sphere = 20000, norm = 0.478 }
"""


def _blueprints(path: Path) -> list[set[str]]:
    """The view names of every blueprint in a recording file."""
    reader = rr.chunk.RrdReader(path)
    out = []
    for bp in reader.blueprints():
        names: set[str] = set()
        for chunk in reader.stream(store=bp):
            rb = chunk.to_record_batch()
            for col in rb.schema.names:
                if col.endswith("display_name"):
                    names.update(x[0] for x in rb.column(col).to_pylist() if x)
        out.append(names)
    return out


def _static(path: Path) -> dict:
    return {k: v for k, v in _content(path).items() if k[1]}


def _atlas_end(state, name: str) -> int | None:
    for r in state.recordings:
        if name in str(r.store_id):
            for tl in r.timelines:
                if tl.name == ATLAS_TIMELINE:
                    return tl.end
    return None


# --- the live atlas file is the atlas file ---------------------------------------------------------------


@pytest.mark.parametrize("variant", ["kappa", "grid", "reshape"])
def test_live_atlas_file_holds_the_written_atlas(variant, tmp_path):
    """Chunks fed in any order: the file holds write_atlas_recording's rows (static, they shadow the provisional
    per-chunk rows on the sweep_points timeline) and its blueprint; the groups are known before the first chunk."""
    text = {
        "kappa": SMALL,
        "grid": SMALL.replace('"gait.kappa" = { sphere = 12, norm = 0.478 }\n', ""),
        "reshape": SMALL,
    }[variant]
    spec = sweep.load_sweep(write(tmp_path, text))
    table = fake_evaluator(spec.points(0, spec.n_points))
    if variant == "reshape":  # the same points drawn by their shape change (a reshape table's columns)
        spec = sweep.load_sweep(write(tmp_path, SMALL.replace("[sweep]", '[sweep]\nmode = "reshape"'), "r.toml"))
        from types import SimpleNamespace

        pts = spec.points(0, spec.n_points)
        valid = np.array([m is None for m in pts.invalid])
        n = int(valid.sum())
        an = SimpleNamespace(
            status=np.zeros(n, int),
            shape_change_per_cycle=np.tile(np.arange(6.0), (n, 1)),
            root_class=np.tile([2, 2, 0], (n, 1)),
            root_rotation_number=np.tile([0.1, 0.2, 0.0], (n, 1)),
        )
        table = sweep.table_from_analysis(pts, an, valid)
    info = sweep.spec_info(spec)
    info["summary"] = sweep.atlas_summary(table, info)
    groups = sweep.atlas_groups(spec)
    assert groups == [{"label": g["label"], "values": g["values"]} for g in info["summary"]["groups"]]
    live = LiveAtlas(f"{spec.name}-atlas", tmp_path / "live.rrd")
    start_info = dict(sweep.spec_info(spec), groups=groups)
    live.start(start_info)
    order = list(range(spec.n_chunks))
    random.Random(3).shuffle(order)
    for i in order:
        a, b = spec.chunk_range(i)
        live.add(table.slice(a, b - a))
    assert live.finish(table, info) == tmp_path / "live.rrd"
    live.close()
    assert live.warnings == []
    batch = write_atlas_recording(tmp_path / "batch.rrd", table, info)
    assert _static(tmp_path / "live.rrd") == _static(batch)
    assert not any(not k[1] for k in _content(batch))  # the written atlas is static only
    provisional = {k[0] for k in _content(tmp_path / "live.rrd") if not k[1]}
    assert "/atlas/summary" in provisional
    if variant != "grid":
        assert any(e.endswith("/stability/invalid") for e in provisional)
    (final,) = _blueprints(batch)
    assert final in _blueprints(tmp_path / "live.rrd")
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_atlas_groups_of_the_shipped_atlas():
    spec = sweep.load_sweep(Path(__file__).resolve().parents[1] / "scenarios" / "atlas_paper_kappa.toml")
    assert [g["label"] for g in sweep.atlas_groups(spec)] == ["gait.epsilon = 0.1", "gait.epsilon = 0.2"]


def test_run_sweep_hands_every_chunk_over_reused_ones_first(tmp_path):
    """on_chunk gets every chunk's table in the caller's process: on --resume the reused chunks at the start."""
    p = write(tmp_path, SMALL)
    out = tmp_path / "s.parquet"
    first: list = []
    r = sweep.run_sweep(
        p,
        out=out,
        workers=1,
        record=False,
        evaluator=fake_evaluator,
        on_chunk=first.append,
        cancel=lambda: len(first) >= 2,
    )
    assert r.status == "interrupted" and first
    # run_sweep returns once its local cluster is closed: the chunks in flight have finished or stopped, and
    # the parts folder holds every finished chunk (those handed over, and any that finished while it stopped)
    parts = sorted(int(q.stem.split("-")[1]) for q in sweep.parts_dir(out).glob("chunk-*.parquet"))
    assert {t.column("point").to_pylist()[0] // 7 for t in first} <= set(parts)
    calls: list = []
    marks: list = []
    r2 = sweep.run_sweep(
        p,
        out=out,
        workers=1,
        record=False,
        evaluator=fake_evaluator,
        resume=True,
        on_chunk=lambda t: calls.append(t),
        progress=lambda d, n: marks.append(len(calls)),
    )
    assert r2.status == "ok" and r2.reused == sum(min(48, 7 * (i + 1)) - 7 * i for i in parts)
    # the reused chunks come before the first progress report
    assert marks[0] == len(parts)
    assert [t.column("point").to_pylist()[0] // 7 for t in calls[: len(parts)]] == parts
    got = pa.concat_tables(calls).sort_by("point")
    assert got.equals(pq.read_table(out).replace_schema_metadata(None))
    # a complete table: its chunks, once each
    again: list = []
    sweep.run_sweep(p, out=out, record=False, evaluator=fake_evaluator, resume=True, on_chunk=again.append)
    assert len(again) == 7 and pa.concat_tables(again).equals(got)


# --- failures before the sweep -----------------------------------------------------------------------------


def test_sweep_unreachable_connect_is_exit_2_before_anything_runs(tmp_path):
    p = write(tmp_path, SMALL)
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    proc = subprocess.run(
        [TRIDENT, "sweep", p, "--connect", "--url", url, "--out", tmp_path / "t.parquet", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=HANG_GUARD,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    obj = _one_json_text(proc.stdout)
    assert obj["status"] == "invalid_input" and url in obj["message"] and "Nothing was run" in obj["message"]
    assert "Traceback" not in proc.stderr
    assert sorted(q.name for q in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.parametrize(
    "args,needle",
    [(["--spawn", "--serve"], "choose one of"), (["--url", "rerun+http://127.0.0.1:9/proxy"], "add --connect")],
)
def test_sweep_inconsistent_live_options_are_exit_2(args, needle, tmp_path):
    from cli_helpers import invoke

    p = write(tmp_path, SMALL)
    res = invoke(["sweep", p, *args, "--out", tmp_path / "t.parquet", "--json"])
    assert res.exit_code == 2, res.output
    obj = json.loads(res.stdout)
    assert obj["status"] == "invalid_input" and needle in obj["message"]
    assert sorted(q.name for q in tmp_path.iterdir()) == ["s.toml"]


def _one_json_text(text: str) -> dict:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return json.loads(lines[0])


# --- the way a user sees it: a headless viewer -------------------------------------------------------------


def test_sweep_connect_fills_the_atlas_while_it_goes(viewer, tmp_path):  # noqa: F811
    # held at two progress reports mid-sweep: each time the viewer's atlas must reach exactly the points done
    hold = Hold(tmp_path / "hold")
    p = write(tmp_path, LIVE_SWEEP)
    proc, out, err = _start(
        ["sweep", p, "--connect", "--url", viewer.url, "--workers", 1, "--out", tmp_path / "live.parquet", "--json"],
        tmp_path,
        hold,
    )
    seen = []
    try:
        for k in range(2):
            done, total = _held_with_data(proc, hold)
            seen.append(
                wait_for(
                    f"{done} points in the viewer's atlas",
                    lambda: done if _atlas_end(viewer.get_state(), "live-sweep-atlas") == done else 0,
                )
            )
            if k == 0:
                mid_shot = viewer.take_screenshot()
            hold.release(again=k == 0)
    finally:
        _end(proc)
    assert proc.returncode == 0, err.read_text()
    assert 0 < seen[0] < seen[1] < 40000, f"the atlas did not fill while the sweep went: {seen}"
    obj = _one_json(out)
    rrd = tmp_path / "live.rrd"
    assert obj["status"] == "ok" and obj["points"] == 40000 and obj["recording"] == str(rrd)
    assert obj["warnings"] == []
    assert pq.read_table(tmp_path / "live.parquet").num_rows == 40000
    # the finished state: the atlas' entities and the file's final blueprint
    spec = sweep.load_sweep(p)
    table, info = sweep.atlas_inputs(spec, tmp_path / "live.parquet")
    want = write_atlas_recording(tmp_path / "batch.rrd", table, info)
    (final,) = _blueprints(want)
    assert final in _blueprints(rrd)

    def finished():
        st = viewer.get_state()
        return st if {v.name for v in st.views} == final else None

    st = wait_for("the final blueprint in the viewer", finished)
    (rec,) = [r for r in st.recordings if "live-sweep-atlas" in str(r.store_id)]
    ents = {e.entity_path for e in viewer.get_recording_schema(rec.store_id).entities}
    for e in (
        "/atlas/gait.epsilon_0.1/stability/unfolded_stable",
        "/atlas/gait.epsilon_0.2/speed/points",
        "/atlas/gait.epsilon_0.1/stability/paper",
        "/atlas/summary",
    ):
        assert e in ents, f"{e} missing from the viewer; has {sorted(ents)[:20]}"
    assert _static(rrd) == _static(want)
    assert all(v.reports == [] for v in st.views if v.view_class == "3D")
    shots = os.environ.get("TRIDENT_LIVE_SHOTS")
    if shots:
        Path(shots, "atlas_end.png").write_bytes(viewer.take_screenshot())
        Path(shots, "atlas_mid.png").write_bytes(mid_shot)


def test_a_viewer_closing_mid_sweep_does_not_stop_the_sweep(viewer, tmp_path):  # noqa: F811
    hold = Hold(tmp_path / "hold")
    p = write(tmp_path, LIVE_SWEEP)
    proc, out, err = _start(
        ["sweep", p, "--connect", "--url", viewer.url, "--workers", 1, "--out", tmp_path / "live.parquet", "--json"],
        tmp_path,
        hold,
    )
    obj = _close_viewer_midway(
        proc,
        hold,
        viewer,
        lambda: (_atlas_end(viewer.get_state(), "live-sweep-atlas") or 0) > 0,
        out,
        err,
        tmp_path / "live.rrd",
    )
    assert obj["status"] == "ok" and obj["points"] == 40000
    assert pq.read_table(tmp_path / "live.parquet").num_rows == 40000
    spec = sweep.load_sweep(p)
    table, info = sweep.atlas_inputs(spec, tmp_path / "live.parquet")
    assert _static(tmp_path / "live.rrd") == _static(write_atlas_recording(tmp_path / "b.rrd", table, info))


# --- the goal mode streams its motion -------------------------------------------------------------------------


def test_goal_mode_live_file_equals_the_written_file(tmp_path):
    sc = load.load(default_scenario_path("translate_goal.toml"), "translate")
    live = LiveRecording(sc.name, tmp_path / "live.rrd")
    rows: list[int] = []
    add = live.add

    def spy(first=None, t=None, *a, **kw):
        if first is not None:
            rows.append(first)
        return add(first, t, *a, **kw)

    live.add = spy
    run = translate_run.run_translate(sc, cycles=12, live=live)
    assert run.result.cycles == 12 and len(rows) >= 12 and rows == sorted(rows)
    data = run.recording_data()
    live.finish(data)
    live.close()
    assert live.warnings == []
    write_recording(tmp_path / "batch.rrd", data)
    a, b = _content(tmp_path / "live.rrd"), _content(tmp_path / "batch.rrd")
    assert set(a) - set(b) <= {("/log/planning", False)} and set(b) <= set(a)
    for key in b:
        assert a[key] == b[key], f"{key}: the live file differs from the written file"


def test_goal_mode_connect_moves_cycle_by_cycle(viewer, tmp_path):  # noqa: F811
    # the shipped goal run with a farther goal and shorter steps (about 100 cycles), held after its first
    # cycle: the viewer must have that motion while the command waits, and more once it has finished
    text = default_scenario_path("translate_goal.toml").read_text()
    text = text.replace("goal = [1.0, -0.6, 0.0]", "goal = [3.0, -1.8, 0.0]").replace("cycles = 100", "cycles = 200")
    far = tmp_path / "far_goal.toml"
    far.write_text(text.replace("max_step = 0.05", "max_step = 0.04"))
    hold = Hold(tmp_path / "hold")
    proc, out, err = _start(
        ["translate", far, "--connect", "--url", viewer.url, "--out", tmp_path / "goal.rrd", "--json"], tmp_path, hold
    )
    try:
        done, _ = _held_with_data(proc, hold)
        mid = wait_for(
            "the first cycle's motion in the viewer", lambda: _sim_time_end(viewer.get_state(), "translate-goal")
        )
        assert proc.poll() is None
        hold.release()
    finally:
        _end(proc)
    assert proc.returncode == 0, err.read_text()
    obj = _one_json(out)
    assert obj["status"] == "ok" and obj["goal"]["reached"] and obj["cycles"] > done
    end_s = _sim_time_end(viewer.get_state(), "translate-goal")
    assert 0 < mid < end_s, "the goal run's motion did not arrive as it went"  # what was seen mid-run was a part
