"""Live streaming to a Rerun viewer (``--spawn`` / ``--connect`` / ``--serve``), tested the way a user sees it.

A headless viewer (``rerun.experimental.ViewerClient.spawn(headless=True)``) receives a `trident translate
--connect` run that goes on in a subprocess; its state (``get_state``) must show the ``sim_time`` timeline
growing before the command has finished, and at the end the run's entities and blueprint.  Failures: an
unreachable address (exit 2 before the run, nothing written), a viewer killed mid-run (the run and the file
go on, a warning says what happened).  The live file itself equals :func:`write_recording`'s file of the
same run, row for row.

Nothing here depends on the machine's speed: the command is held at a progress report (the test-only
``TRIDENT_TEST_HOLD``, see tests/cli_helpers.py ``Hold``) while the test looks at the viewer, closes it or
sends a signal, and every wait is for an event (with only a hang guard, :data:`env_helpers.HANG_GUARD`).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pytest
import rerun as rr
from cli_helpers import Hold
from env_helpers import HANG_GUARD, PatientViewer, wait_for
from env_helpers import free_port as _free_port
from env_helpers import headless_viewer_missing as _headless_viewer_missing

from trident_cli.app import load, reshape_run, translate_run
from trident_cli.viz.live import LiveRecording
from trident_cli.viz.rrd import write_recording
from trident_cli.viz.scene import CYCLE_TIMELINE, TIMELINE
from trident_cli.viz.viewer import viewer_executable

TRIDENT = str(Path(sys.executable).with_name("trident"))

#: Three links per branch: the general integrator, in chunks (the paper's robot runs the closed form, which
#: hands a whole run over in milliseconds).  Centred: a lead-in comes before the cycles.
N3_SCENARIO = """\
name = "live-three-links"
description = "explicit gait, three links per branch, centred"

[robot]
links_per_branch = 3

[initial]
shape = ["pi/2", 0, "-pi/2", 0, 0, 0, 0, 0, 0]
pose = [0, 0, 0]

[gait]
epsilon = 0.2
omega = 1.0
cycles = 40
K1 = [0, -0.69, 0]
K2 = [0.49, 0, 0.49]
centered = true
"""


@pytest.fixture
def n3(tmp_path) -> Path:
    p = tmp_path / "n3.toml"
    p.write_text(N3_SCENARIO)
    return p


@pytest.fixture
def viewer():
    """A headless Rerun viewer on a free port (skipped only where the Vulkan renderer is missing, and then not
    under CI)."""
    from rerun.experimental import ViewerClient

    missing = _headless_viewer_missing()
    if missing:
        if "CI" in os.environ:
            pytest.fail(f"CI is set, so the live viewer tests must run: {missing}")
        pytest.skip(missing)
    v = PatientViewer(
        ViewerClient.spawn(
            headless=True, port=_free_port(), hide_welcome_screen=True, executable_path=viewer_executable()
        )
    )
    try:
        yield v
    finally:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a test may have quit it already
            try:
                v.quit()
            except Exception:  # noqa: BLE001
                pass


def _start(args: list, tmp_path: Path, hold: Hold | None = None) -> tuple[subprocess.Popen, Path, Path]:
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    proc = subprocess.Popen(
        [TRIDENT, *map(str, args)],
        stdout=out.open("w"),
        stderr=err.open("w"),
        cwd=tmp_path,
        start_new_session=True,
        env=None if hold is None else hold.env(),
    )
    return proc, out, err


def _held_with_data(proc: subprocess.Popen, hold: Hold) -> tuple[int, int]:
    """Hold the command at its first progress report with something done (data sent to the viewer, the run
    not finished): (done, total) of that report.  The command stays held."""
    done, total, _ = hold.until(proc, lambda done, total, stage: done > 0)
    assert done < total, f"held at {done} of {total}: the run has nothing left to stream"
    return done, total


def _end(proc: subprocess.Popen) -> None:
    """Wait for the command to end (after a failed check: kill it, a held command would wait for ever)."""
    try:
        proc.wait(timeout=HANG_GUARD)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _one_json(path: Path) -> dict:
    text = path.read_text().strip()
    assert len(text.splitlines()) == 1, f"stdout must be exactly one JSON object, got: {text[:500]}"
    return json.loads(text)


def _sim_time_end(state, name: str) -> int | None:
    for r in state.recordings:
        if name in str(r.store_id):
            for tl in r.timelines:
                if tl.name == TIMELINE:
                    return tl.end
    return None


def _blueprint_view_names(path: Path) -> set[str]:
    """The view names of the last blueprint in a recording file."""
    reader = rr.chunk.RrdReader(path)
    bps = reader.blueprints()
    names: set[str] = set()
    for chunk in reader.stream(store=bps[-1]):
        rb = chunk.to_record_batch()
        for col in rb.schema.names:
            if col.endswith("display_name"):
                names.update(x[0] for x in rb.column(col).to_pylist() if x)
    return names


def _content(path: Path) -> dict:
    """Every entity's rows (components and timelines), order-free, without the recording's start time."""
    out: dict = {}
    for ch in rr.chunk.RrdReader(path).stream():
        if ch.entity_path == "/__properties":
            continue
        rb = ch.to_record_batch()
        cols = sorted(n for n in rb.schema.names if n not in ("log_time", "log_tick") and not n.startswith("rerun."))
        rows = out.setdefault((ch.entity_path, ch.is_static), [])
        for c in cols:
            col = rb.column(c)
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            rb = rb.set_column(rb.schema.get_field_index(c), c, col)
        for row in rb.select(cols).to_pylist():
            rows.append(json.dumps(row, sort_keys=True, default=str))
    return {k: sorted(v) for k, v in out.items()}


# --- the live file is the file -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "mode,scenario,cycles", [("translate", "n3", 40), ("reshape", "reshape_exact.toml", None), ("reshape", None, 30)]
)
def test_live_file_equals_the_written_file(mode, scenario, cycles, n3, tmp_path):
    """Streamed chunk by chunk (a lead-in, then the cycles), the live file holds exactly the rows and the
    blueprint that write_recording writes for the same run, plus the planning log (Procedure 2's progress)."""
    from trident_cli.app.scenario import default_scenario_path

    path = n3 if scenario == "n3" else None if scenario is None else default_scenario_path(scenario)
    sc = load.load(path, mode)
    live = LiveRecording(sc.name, tmp_path / "live.rrd")
    run = (translate_run.run_translate if mode == "translate" else reshape_run.run_reshape)(
        sc, cycles=cycles, live=live
    )
    assert live.known[0] > 1
    data = run.recording_data()
    assert live.finish(data) == tmp_path / "live.rrd"
    live.close()
    assert live.warnings == []
    write_recording(tmp_path / "batch.rrd", data)
    a, b = _content(tmp_path / "live.rrd"), _content(tmp_path / "batch.rrd")
    assert set(a) - set(b) <= {("/log/planning", False)}
    assert set(b) <= set(a)
    for key in b:
        assert a[key] == b[key], f"{key}: the live file differs from the written file"
    assert _blueprint_view_names(tmp_path / "live.rrd") == _blueprint_view_names(tmp_path / "batch.rrd")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")) == []
    planning = [json.loads(r)["TextLog:text"][0] for r in a.get(("/log/planning", False), [])]
    if mode == "reshape" and scenario is None:  # Procedure 2: its Gauss-Newton iterations, then its cycles
        assert any("planning the switch onto M2" in t for t in planning), planning
        assert "cycles: 30 of 30" in planning, planning
    elif mode == "reshape":
        assert any("designing the schedule" in t for t in planning), planning


def test_live_without_a_finish_leaves_no_file(tmp_path):
    target = tmp_path / "run.rrd"
    target.write_bytes(b"old recording")
    with LiveRecording("x", target):
        pass
    assert target.read_bytes() == b"old recording"
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]


# --- failures before the run -------------------------------------------------------------------------


def test_unreachable_connect_is_exit_2_before_the_run(tmp_path):
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    proc = subprocess.run(
        [TRIDENT, "translate", "--connect", "--url", url, "--out", tmp_path / "x.rrd", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=HANG_GUARD,
    )
    assert proc.returncode == 2, proc.stderr
    obj = json.loads(proc.stdout)
    assert len(proc.stdout.strip().splitlines()) == 1
    assert obj["status"] == "invalid_input"
    assert url in obj["message"] and "Nothing was run" in obj["message"]
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--spawn", "--connect"], "choose one of"),
        (["--url", "rerun+http://127.0.0.1:9/proxy"], "add --connect"),
        (["--connect", "--url", "http://example.org"], "not a Rerun viewer address"),
    ],
)
def test_inconsistent_live_options_are_exit_2(args, needle, tmp_path):
    from cli_helpers import invoke

    res = invoke(["translate", *args, "--out", tmp_path / "x.rrd", "--json"])
    assert res.exit_code == 2, res.output
    obj = json.loads(res.stdout)
    assert obj["status"] == "invalid_input" and needle in obj["message"]
    assert list(tmp_path.iterdir()) == []


# --- the way a user sees it: a headless viewer --------------------------------------------------------


def test_connect_streams_while_the_run_goes(viewer, n3, tmp_path):
    # the command is held after its first chunk: the viewer must have the run's beginning while the command
    # waits mid-run, and the rest once it has finished
    hold = Hold(tmp_path / "hold")
    proc, out, err = _start(
        ["translate", n3, "--connect", "--url", viewer.url, "--cycles", 1500, "--out", tmp_path / "live.rrd", "--json"],
        tmp_path,
        hold,
    )
    try:
        _held_with_data(proc, hold)
        mid = wait_for(
            "the run's beginning in the viewer", lambda: _sim_time_end(viewer.get_state(), "live-three-links")
        )
        assert proc.poll() is None
        mid_shot = viewer.take_screenshot()
        hold.release()
    finally:
        _end(proc)
    assert proc.returncode == 0, err.read_text()
    obj = _one_json(out)
    assert obj["status"] == "ok" and obj["recording"] == str(tmp_path / "live.rrd") and obj["warnings"] == []
    # the finished state: the run's entities, the final blueprint (the same as the file's)

    def finished():
        st = viewer.get_state()
        names = {v.name for v in st.views}
        return (st, names) if "robot (x right, y up)" in names and "design" in names else None

    st, names = wait_for("the final blueprint in the viewer", finished)
    (rec,) = [r for r in st.recordings if "live-three-links" in str(r.store_id)]
    schema = viewer.get_recording_schema(rec.store_id)
    ents = {e.entity_path for e in schema.entities}
    for e in (
        "/world/robot/body",
        "/world/robot/branch1/link3",
        "/world/path",
        "/world/grid",
        "/joints/root/phi_11",
        "/cycles/hinge/phi_13",
        "/design",
        "/log/status",
    ):
        assert e in ents, f"{e} missing from the viewer; has {sorted(ents)[:20]}…"
    # the viewer's views are the file's blueprint's (whose names also include its two tabs)
    in_file = _blueprint_view_names(tmp_path / "live.rrd") - {"motion (sim_time)", "limit cycle (per cycle)"}
    assert names == in_file
    assert _sim_time_end(st, "live-three-links") > mid > 0, "sim_time did not grow after the mid-run look"
    views = [v for v in st.views if v.view_class == "2D"]
    assert views and all(v.reports == [] for v in views)
    (tmp_path / "end.png").write_bytes(viewer.take_screenshot())
    (tmp_path / "mid.png").write_bytes(mid_shot)
    if os.environ.get("TRIDENT_LIVE_SHOTS"):
        for name in ("mid.png", "end.png"):
            if (tmp_path / name).exists():
                Path(os.environ["TRIDENT_LIVE_SHOTS"], name).write_bytes((tmp_path / name).read_bytes())


def _close_viewer_midway(proc: subprocess.Popen, hold: Hold, viewer, reached, out: Path, err: Path, rrd: Path) -> dict:
    """Close the viewer, as its user would, while the command is held mid-run and ``reached()`` says its data
    are in the viewer; the command must go on to exit 0 with one warning that names the viewer and the file it
    still wrote.  Its JSON."""
    try:
        _held_with_data(proc, hold)
        wait_for("the command's data in the viewer", reached)
        assert proc.poll() is None
        viewer.quit()  # waits until the viewer's processes are gone (the fixture's quit() then finds none: fine)
        hold.release()
    finally:
        _end(proc)
    assert proc.returncode == 0, err.read_text()
    obj = _one_json(out)
    warns = [w for w in obj["warnings"] if "went away" in w]
    assert len(warns) == 1 and viewer.url in warns[0] and str(rrd) in warns[0]
    assert "warning: the Rerun viewer at" in err.read_text()
    return obj


def test_a_viewer_closing_mid_run_does_not_stop_the_run(viewer, n3, tmp_path):
    hold = Hold(tmp_path / "hold")
    proc, out, err = _start(
        ["translate", n3, "--connect", "--url", viewer.url, "--cycles", 2000, "--out", tmp_path / "live.rrd", "--json"],
        tmp_path,
        hold,
    )
    obj = _close_viewer_midway(
        proc,
        hold,
        viewer,
        lambda: _sim_time_end(viewer.get_state(), "live-three-links") is not None,
        out,
        err,
        tmp_path / "live.rrd",
    )
    assert obj["status"] == "ok" and obj["cycles"] == 2000
    text = err.read_text()
    if "RUST_LOG" not in os.environ:  # said once by trident, not by Rerun on every flush tick
        assert "Failed to flush" not in text and "ERROR" not in text, text
    path = tmp_path / "live.rrd"
    assert path.stat().st_size > 0 and obj["recording"] == str(path)
    # the file holds the whole run
    k = []
    for ch in rr.chunk.RrdReader(path).stream():
        if ch.entity_path == "/world/path/cycle_starts" and not ch.is_static:
            k.extend(ch.to_record_batch().column(CYCLE_TIMELINE).to_pylist())
    assert sorted(k) == list(range(2001))


def test_serve_keeps_serving_until_ctrl_c(viewer, tmp_path):
    grpc_port, web_port = _free_port(), _free_port()
    proc, out, err = _start(
        [
            "translate",
            "--serve",
            "--grpc-port",
            grpc_port,
            "--web-port",
            web_port,
            "--cycles",
            20,
            "--no-record",
            "--json",
        ],
        tmp_path,
    )
    try:
        wait_for("'press Ctrl-C' on stderr", lambda: "press Ctrl-C" in err.read_text() or proc.poll() is not None)
        assert proc.poll() is None, err.read_text()
        text = err.read_text()
        assert f"http://127.0.0.1:{web_port}/?url=" in text
        obj = _one_json(out)  # the report is out, the server still up
        assert obj["status"] == "ok" and obj["recording"] is None
        viewer.open(f"rerun+http://127.0.0.1:{grpc_port}/proxy")
        wait_for(
            "the served run in the viewer",
            lambda: _sim_time_end(viewer.get_state(), "paper-fig3-translation") is not None,
        )
        assert proc.poll() is None  # still serving
        proc.send_signal(signal.SIGINT)
    finally:
        _end(proc)
    assert proc.returncode == 0
    assert list(p.name for p in tmp_path.iterdir() if p.suffix == ".rrd") == []


def test_ctrl_c_mid_stream_keeps_the_run_and_the_file(viewer, n3, tmp_path):
    hold = Hold(tmp_path / "hold")
    proc, out, err = _start(
        ["translate", n3, "--connect", "--url", viewer.url, "--cycles", 3000, "--out", tmp_path / "live.rrd", "--json"],
        tmp_path,
        hold,
    )
    try:
        done, total = _held_with_data(proc, hold)
        wait_for(
            "the run's beginning in the viewer",
            lambda: _sim_time_end(viewer.get_state(), "live-three-links") is not None,
        )
        proc.send_signal(signal.SIGINT)
        hold.release()
    finally:
        _end(proc)
    assert proc.returncode == 130, err.read_text()
    obj = _one_json(out)
    # it stops at the safe point after the signal: with the cycles of the report it was held at
    assert obj["status"] == "interrupted" and 0 < obj["cycles"] == done < total == 3000
    assert (tmp_path / "live.rrd").stat().st_size > 0 and not list(tmp_path.glob(".*.tmp"))
