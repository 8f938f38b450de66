"""Tests of the Rerun recording (trident_cli.viz.rrd and its scene): read-back, blueprint, atomic writes, the viewer."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from env_helpers import PatientViewer, wait_for
from env_helpers import free_port as _free_port
from env_helpers import headless_viewer_missing as _headless_viewer_missing

from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry, world_points
from trident_cli.viz import rrd as rrd_module
from trident_cli.viz import scene
from trident_cli.viz.rrd import write_recording
from trident_cli.viz.scene import CYCLE_TIMELINE, TIMELINE, WHEEL_LENGTH
from trident_cli.viz.trace import RecordingData, cycle_start_times, robot_frames
from trident_cli.viz.viewer import viewer_executable

XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
GAIT = Gait([0, -0.69, 0], [0.49, 0, 0.49], 0.2, 1.0)

#: colours of the robot view (must match trident_cli.viz.scene)
BRANCH_COLORS = scene.BRANCH_COLORS
BODY_COLOR = scene.BODY_COLOR
WHEEL_COLOR = scene.WHEEL_COLOR


def _run(cycles: int = 6, **kw):
    return simulate(Geometry(), XI0, GAIT, cycles, case=2, **kw)


def _data(res, **kw) -> RecordingData:
    P = res.poincare
    fields = dict(
        name="test_translate",
        geometry=Geometry(),
        case=2,
        times=res.t,
        states=res.xi,
        inputs=res.u,
        poincare=P,
        hinge_fixed_point=np.array([1.03, 0.28, -1.01]),
        contraction_rate=0.8,
        predicted_displacement=np.array([-0.1005, 0.0, 0.0]),
        requested_displacement=np.array([-0.1, 0.0, 0.0]),
        goal=np.array([-2.0, 1.0]),
        design_log="kappa = [-0.338, 0, 0.338]\n\n**warning**: none",
        phases=[(0, "translate"), (3, "hold")],
        cycle_series={"distance/log10_M1": np.linspace(0, -1, len(P))},
        status=res.status,
        message=res.message,
    )
    fields.update(kw)
    return RecordingData(**fields)


@pytest.fixture(scope="module")
def sim():
    return _run(6)


@pytest.fixture(scope="module")
def rrd(sim, tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("rec") / "run.rrd", _data(sim))


def _entity_rows(path: Path, entity: str, column: str, timeline: str = TIMELINE):
    """(times, values) of an entity's temporal rows, from the file (all chunks, sorted by time)."""
    reader = rr.chunk.RrdReader(path)
    ts, vs = [], []
    for chunk in reader.stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        ts.append(rb.column(timeline).cast(pa.int64()).to_numpy())
        vs.append(rb.column(column).to_pylist())
    assert ts, f"no temporal rows for {entity}"
    t = np.concatenate(ts)
    values = [v for part in vs for v in part]
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def _static_rows(path: Path, entity: str) -> dict:
    reader = rr.chunk.RrdReader(path)
    out = {}
    for chunk in reader.stream():
        if chunk.entity_path == entity and chunk.is_static:
            rb = chunk.to_record_batch()
            for name in rb.schema.names:
                out[name] = rb.column(name).to_pylist()
    return out


# --- pure helpers ----------------------------------------------------------------------------------


@pytest.mark.parametrize("N", [1, 2, 3])
def test_robot_frames_match_world_points(N):
    geom = Geometry(body_radius=1.3, link_length=1.7, wheel_offset=0.6, links_per_branch=N)
    rng = np.random.default_rng(N)
    states = rng.normal(size=(7, geom.n_state))
    f = robot_frames(geom, states)
    for m in range(len(states)):
        w = world_points(geom, states[m])
        for key in ("vertices", "joints", "wheels", "headings", "centre"):
            np.testing.assert_allclose(f[key][m], w[key], atol=1e-12, err_msg=key)


def test_cycle_start_times(sim):
    ct = cycle_start_times(sim.t, sim.xi, sim.poincare)
    T = 2 * np.pi / GAIT.omega
    np.testing.assert_allclose(ct, T * np.arange(len(sim.poincare)), rtol=0, atol=1e-9)
    assert cycle_start_times(sim.t, sim.xi, sim.poincare + 1.0) is None
    # after a lead-in (the CLI concatenates one before the cycles), the samples are still found
    lead_t, lead_x = np.linspace(-3.0, -0.5, 5), np.tile(sim.xi[0] + 0.5, (5, 1))
    ct = cycle_start_times(np.r_[lead_t, sim.t], np.vstack([lead_x, sim.xi]), sim.poincare)
    np.testing.assert_allclose(ct, T * np.arange(len(sim.poincare)), rtol=0, atol=1e-9)


# --- the file --------------------------------------------------------------------------------------


def test_joint_series_read_back_exactly(rrd, sim):
    geom = Geometry()
    for j in range(geom.N):
        for i in range(3):
            group = "root" if j == 0 else "hinge"
            t, v = _entity_rows(rrd, f"/joints/{group}/phi_{i + 1}{j + 1}", "Scalars:scalars")
            values = np.array([x[0] for x in v])
            np.testing.assert_array_equal(values, sim.xi[:, geom.joint_index(i, j)])  # float64, exact
            np.testing.assert_allclose(t * 1e-9, sim.t, rtol=0, atol=1e-9)
    _, v = _entity_rows(rrd, "/pose/theta0", "Scalars:scalars")
    np.testing.assert_array_equal([x[0] for x in v], sim.xi[:, geom.ix + 2])
    # the series are named with their units
    assert _static_rows(rrd, "/joints/root/phi_11")["SeriesLines:names"] == [["phi_11 [rad]"]]


def test_robot_geometry_read_back(rrd, sim):
    geom = Geometry()
    _, strips = _entity_rows(rrd, "/world/robot/branch2/link2", "LineStrips2D:strips")
    assert len(strips) == len(sim.t)
    for m in (0, len(sim.t) // 2, len(sim.t) - 1):
        w = world_points(geom, sim.xi[m])
        np.testing.assert_allclose(np.array(strips[m][0]), w["joints"][1, 1:3], atol=1e-5)  # float32
    _, wheels = _entity_rows(rrd, "/world/robot/branch1/wheel1", "LineStrips2D:strips")
    seg = np.array(wheels[0][0])
    assert np.linalg.norm(seg[1] - seg[0]) == pytest.approx(WHEEL_LENGTH, abs=1e-5)
    np.testing.assert_allclose(seg.mean(axis=0), world_points(geom, sim.xi[0])["wheels"][0, 0], atol=1e-5)
    # y up: the world is mirrored in y for Rerun's y-down 2D view, the data themselves are not
    scale = _static_rows(rrd, "/world")["Transform3D:scale"]
    assert scale == [[[1.0, -1.0, 1.0]]]


def test_cycle_data(rrd, sim):
    K = len(sim.poincare) - 1
    k, v = _entity_rows(rrd, "/cycles/displacement/dx/measured", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    np.testing.assert_array_equal(k, np.arange(K))
    np.testing.assert_allclose([x[0] for x in v], np.diff(sim.poincare[:, 6]), rtol=0, atol=0)
    k, v = _entity_rows(rrd, "/cycles/hinge/phi_22", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    np.testing.assert_array_equal([x[0] for x in v], sim.poincare[:, 4])
    k, v = _entity_rows(rrd, "/cycles/distance/log10_predicted", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    d0 = np.linalg.norm(sim.poincare[0, 3:6] - np.array([1.03, 0.28, -1.01]))
    np.testing.assert_allclose([x[0] for x in v], np.log10(d0) + np.arange(K + 1) * np.log10(0.8), atol=1e-12)
    k, v = _entity_rows(rrd, "/cycles/phase", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    assert [x[0] for x in v] == [0, 0, 0, 1, 1, 1, 1]
    k, v = _entity_rows(rrd, "/cycles/distance/log10_M1", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    assert len(v) == K + 1
    # the per-cycle data are also on sim_time, at the cycle start times
    t, _ = _entity_rows(rrd, "/cycles/hinge/phi_22", "Scalars:scalars")
    np.testing.assert_allclose(t * 1e-9, 2 * np.pi * np.arange(K + 1), atol=1e-9)
    doc = _static_rows(rrd, "/design")["TextDocument:text"][0][0]
    assert "kappa = [-0.338, 0, 0.338]" in doc and "completed 6 cycles" in doc


def test_a_run_shorter_than_planned(sim, tmp_path):
    K = len(sim.poincare) - 1
    planned = np.tile([-0.1, 0.0, 0.0], (K + 4, 1))  # predictions for cycles the run did not make
    path = write_recording(
        tmp_path / "short.rrd",
        _data(sim, predicted_displacement=planned, status="singular", cycle_series={"extra/s": np.arange(K + 4.0)}),
    )
    k, _ = _entity_rows(path, "/cycles/displacement/dx/predicted", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    np.testing.assert_array_equal(k, np.arange(K))
    k, _ = _entity_rows(path, "/cycles/extra/s", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    np.testing.assert_array_equal(k, np.arange(K + 1))
    _, v = _entity_rows(path, "/log/status", "TextLog:text")
    assert v[-1] == [f"status singular: {sim.message}"] and "completed 6 cycles" in sim.message


def test_blueprint_is_in_the_file(rrd):
    reader = rr.chunk.RrdReader(rrd)
    (rec,) = reader.recordings()
    (bp,) = reader.blueprints()
    assert rec.application_id == bp.application_id == "test_translate"
    names = set()
    for chunk in reader.stream(store=bp):
        rb = chunk.to_record_batch()
        for col in rb.schema.names:
            if col.endswith("display_name"):
                names.update(x[0] for x in rb.column(col).to_pylist() if x)
    assert {"robot (x right, y up)", "root joints phi_i1 [rad]", "design"} <= names
    assert any(n.startswith("log10 |phi.2(kT) - phi.2*|") for n in names)


def test_writes_into_a_missing_directory(sim, tmp_path):
    target = tmp_path / "a" / "b" / "run.rrd"
    assert write_recording(target, _data(sim)) == target
    assert target.stat().st_size > 0
    assert sorted(p.name for p in target.parent.iterdir()) == ["run.rrd"]


def test_failure_mid_write_keeps_the_old_file(sim, tmp_path, monkeypatch):
    target = tmp_path / "run.rrd"
    target.write_bytes(b"old recording")

    def boom(ctx):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(rrd_module, "log_cycles", boom)  # after the robot and the time series were sent
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_recording(target, _data(sim))
    assert target.read_bytes() == b"old recording"
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]
    fresh = tmp_path / "new" / "fresh.rrd"
    with pytest.raises(RuntimeError):
        write_recording(fresh, _data(sim))
    assert list(fresh.parent.iterdir()) == []


def test_bad_data_is_rejected_before_writing(sim, tmp_path):
    with pytest.raises(ValueError, match="states"):
        write_recording(tmp_path / "x.rrd", _data(sim, states=sim.xi[:, :5]))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("N", [1, 3])
def test_generic_links_per_branch(N, tmp_path):
    geom = Geometry(links_per_branch=N)
    xi0 = np.zeros(geom.n_state)
    xi0[:3] = [np.pi / 2, 0, -np.pi / 2]
    res = simulate(geom, xi0, GAIT, 3, case=2)
    data = RecordingData(
        name=f"n{N}",
        geometry=geom,
        case=2,
        times=res.t,
        states=res.xi,
        inputs=res.u,
        poincare=res.poincare,
        hinge_fixed_point=None if N == 1 else np.zeros(3 * (N - 1)),
    )
    path = write_recording(tmp_path / "n.rrd", data)
    ents = {c.entity_path for c in rr.chunk.RrdReader(path).stream()}
    for i in range(1, 4):
        for j in range(1, N + 1):
            assert f"/world/robot/branch{i}/link{j}" in ents and f"/world/robot/branch{i}/wheel{j}" in ents
        assert f"/world/robot/branch{i}/link{N + 1}" not in ents
    _, v = _entity_rows(path, "/joints/root/phi_31", "Scalars:scalars")
    np.testing.assert_array_equal([x[0] for x in v], res.xi[:, 2])


def test_thousand_cycles_write_every_sample(tmp_path):
    """A long run (32,000 samples) is written whole: every sample and every cycle read back.  (How fast:
    bench/bench_record.py, which times this very write.)"""
    res = _run(1000, steps_per_cycle=32)
    assert len(res.t) > 30_000
    data = _data(res, hinge_fixed_point=res.poincare[-1, 3:6], cycle_series={})
    path = write_recording(tmp_path / "big.rrd", data)
    t, v = _entity_rows(path, "/joints/root/phi_31", "Scalars:scalars")
    np.testing.assert_allclose(t * 1e-9, res.t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal([x[0] for x in v], res.xi[:, 2])
    k, v = _entity_rows(path, "/cycles/hinge/phi_12", "Scalars:scalars", timeline=CYCLE_TIMELINE)
    np.testing.assert_array_equal(k, np.arange(1001))
    np.testing.assert_array_equal([x[0] for x in v], res.poincare[:, 3])


# --- end to end: the headless viewer draws the robot -----------------------------------------------


def _count(img: np.ndarray, color, tol: int = 12) -> tuple[int, np.ndarray | None]:
    mask = np.all(np.abs(img - np.asarray(color)) <= tol, axis=2)
    ys, xs = np.nonzero(mask)
    return int(mask.sum()), (np.array([xs.mean(), ys.mean()]) if mask.any() else None)


def test_headless_viewer_draws_the_robot(rrd, tmp_path):
    from PIL import Image
    from rerun.experimental import ViewerClient

    missing = _headless_viewer_missing()
    if missing:
        if "CI" in os.environ:
            pytest.fail(f"CI is set, so the viewer test must run: {missing}")
        pytest.skip(missing)
    viewer = PatientViewer(
        ViewerClient.spawn(
            headless=True, port=_free_port(), hide_welcome_screen=True, executable_path=viewer_executable()
        )
    )
    try:
        viewer.open(str(rrd))
        wait_for("the recording loaded in the viewer", lambda: not viewer.get_state().loading)
        viewer.set_time(TIMELINE, duration=0.0, play_state="paused")
        (view,) = [v for v in viewer.get_state().views if v.view_class == "2D"]
        assert view.reports == []

        def drawn():  # the first screenshot may come before the viewer has drawn the frame
            png = viewer.take_screenshot(view.view_id)
            img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
            counts = [_count(img, c) for c in (*BRANCH_COLORS, BODY_COLOR, WHEEL_COLOR)]
            return (png, img, counts) if all(n > 100 for n, _ in counts) else None

        png, img, counts = wait_for("the robot drawn in the viewer (every colour on > 100 pixels)", drawn, poll=0.5)
        (tmp_path / "robot_view.png").write_bytes(png)
    finally:
        viewer.quit()
    (n1, c1), (n2, c2), (n3, c3), (nb, cb), (nw, _) = counts
    assert min(n1, n2, n3, nb, nw) > 100, f"robot not drawn: pixel counts {[n for n, _ in counts]}"
    assert img.shape[0] > 200 and img.shape[1] > 200
    # the right way up at t = 0: branch 2 points along +x (right of the body), branch 1 is lower-left
    # (larger image row) and branch 3 upper-left
    assert c2[0] > cb[0] + 20
    assert c1[1] > cb[1] + 20 > c3[1] + 40
