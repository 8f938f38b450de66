"""`trident sweep`: the sweep file, the points, the table, and the Dask plumbing (chunks, order, resume,
determinism across workers, a real `dask scheduler` + `dask worker`), and the table against the single-gait
route.

The plumbing tests run an injected evaluator, :func:`fake_evaluator` (a deterministic function of each
point's inputs, built on :func:`trident_cli.sweep.table_from_analysis` like the real one), so that they test
chunking and ordering, not the numerics; the real evaluator (the default) is tested end to end against
:mod:`trident_cli.analysis.stability` and simulation on a few points once :mod:`trident_cli.maps.joint_maps` exists.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from env_helpers import free_port as _free_port  # noqa: E402
from env_helpers import wait_for

from trident_cli import sweep
from trident_cli.app.scenario import ScenarioError
from trident_cli.model.gait import Kappa, canonical_K
from trident_cli.sweep import cluster as sweep_cluster
from trident_cli.sweep import compute as sweep_compute
from trident_cli.sweep import store as sweep_store

REPO = Path(__file__).resolve().parents[1]
ATLAS = REPO / "scenarios" / "atlas_paper_kappa.toml"

SMALL = """
name = "small"
[initial]
shape = ["pi/2", 0, "-pi/2", 0, 0, 0]
[gait]
epsilon = 0.2
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
chunk = 7
[sweep.axes]
"gait.epsilon" = [0.1, 0.2]
"gait.kappa" = { sphere = 12, norm = 0.478 }
"robot.link_length" = [0.9, 2.0]
"""
#: 2 x 12 x 2 = 48 points in 7 chunks; link_length 0.9 < wheel_offset 1: half the points are invalid.


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def fake_analyze(points: sweep.Points, valid: np.ndarray) -> SimpleNamespace:
    """A BatchAnalysis-shaped result, a deterministic function of each point's inputs alone."""
    K1, K2, eps = points.K1[valid], points.K2[valid], points.epsilon[valid]
    n = int(valid.sum())
    s = np.sin(7.0 * K1[:, 1] + 3.0 * K2[:, 0] + eps)
    status = np.where(s > 0.8, 1, 0)
    stable = s < 0.3
    mult = np.abs(np.stack([np.cos(K1[:, 1]), np.cos(K2[:, 2]), 0.5 + 0.1 * s], 1)) * 0.99
    return SimpleNamespace(
        status=status,
        margin_min=np.abs(s) + 1e-3,
        displacement_per_cycle=np.stack([s, 2 * s, -s], 1) * eps[:, None],
        branch_class=np.tile([0, 1, 2], (n, 1)),
        folded=np.stack([s > 0, s < -0.5, s > 0.5], 1),
        stable=stable,
        unfolded_stable=stable & (s < -0.5),
        hinge_fixed_point=np.stack([s, -s, 0 * s], 1),
        multipliers_abs=mult,
        converge_cycles=np.ceil(np.log(1e-6) / np.log(mult.max(1))),
        first_order_hinge=np.where((s > 0)[:, None], np.stack([s, s, s], 1), np.nan),
        first_order_rho=np.where(s > 0, 0.9, np.nan),
    )


def fake_evaluator(points: sweep.Points) -> pa.Table:
    valid = np.array([m is None for m in points.invalid])
    return sweep.table_from_analysis(points, fake_analyze(points, valid), valid)


def counting_evaluator(log: Path):
    """fake_evaluator that appends each chunk's first point to ``log`` (which chunks ran, across processes)."""

    def ev(points: sweep.Points) -> pa.Table:
        with open(log, "a") as f:
            f.write(f"{int(points.index[0])}\n")
        return fake_evaluator(points)

    return ev


# ---------------------------------------------------------------------------------------------
# the sweep file


def test_shipped_atlas_loads():
    spec = sweep.load_sweep(ATLAS)
    assert spec.mode == "translate" and spec.case == 2
    assert spec.n_points >= 4000
    keys = [a.param.key for a in spec.axes]
    assert keys == ["gait.epsilon", "gait.kappa"]
    assert sorted(spec.axes[0].values[:, 0]) == [0.1, 0.2]
    assert spec.axes[1].size >= 2000
    np.testing.assert_allclose(np.linalg.norm(spec.axes[1].values, axis=1), 0.478, rtol=1e-12)
    geom = spec.base.geometry()
    assert (geom.body_radius, geom.link_length, geom.wheel_offset, geom.N) == (1.0, 2.0, 1.0, 2)
    np.testing.assert_allclose(spec.base.xi0(), [np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0])


def test_sweep_schema_is_the_scenario_schema_plus_sweep():
    schema = sweep.sweep_schema()
    assert {"robot", "initial", "gait", "sweep"} <= set(schema["properties"])
    import jsonschema  # the test extra's: a missing one is a broken test install, not a skip

    jsonschema.validate(tomllib.loads(ATLAS.read_text()), schema)


def test_point_order_is_the_product_in_file_order(tmp_path):
    spec = sweep.load_sweep(write(tmp_path, SMALL))
    assert spec.shape == (2, 12, 2) and spec.n_points == 48 and spec.n_chunks == 7
    pts = spec.points(0, 48)
    expect = list(itertools.product([0.1, 0.2], range(12), [0.9, 2.0]))
    got = list(zip(pts.columns["gait.epsilon"], range(48), pts.columns["robot.link_length"]))
    for (e, k, L), (ge, i, gL) in zip(expect, got):
        assert (ge, gL) == (e, L)
        np.testing.assert_array_equal(
            [pts.columns["gait.kappa.k12"][i], pts.columns["gait.kappa.k23"][i], pts.columns["gait.kappa.k31"][i]],
            spec.axes[1].values[k],
        )
    # a chunk's points are those of the whole, in the same order
    part = spec.points(14, 21)
    np.testing.assert_array_equal(part.K1, pts.K1[14:21])
    np.testing.assert_array_equal(part.index, np.arange(14, 21))
    # cross-field validity per point: wheel_offset 1 > link_length 0.9
    bad = [m is not None for m in pts.invalid]
    assert bad == [L == 0.9 for _, _, L in expect]
    assert "wheel_offset" in pts.invalid[0] and "link_length" in pts.invalid[0]


def test_each_point_runs_the_canonical_pair_of_its_kappa(tmp_path):
    spec = sweep.load_sweep(write(tmp_path, SMALL))
    pts = spec.points(0, 48)
    for i in range(48):
        kap = Kappa(
            pts.columns["gait.kappa.k12"][i], pts.columns["gait.kappa.k23"][i], pts.columns["gait.kappa.k31"][i]
        )
        K1, K2 = canonical_K(kap)
        np.testing.assert_array_equal(pts.K1[i], K1)
        np.testing.assert_array_equal(pts.K2[i], K2)


def test_canonical_K_of_an_array_is_canonical_K_bit_for_bit(rng):
    kap = rng.normal(size=(500, 3))
    kap[0] = [0.0, 0.0, 0.0]
    kap[1] = [0.0, 0.0, 0.7]  # kappa parallel to e_y in the cross order [k23, k31, k12]: e_x is used
    kap[2] = [0.0, 0.0, -1e-300 * 0]
    kap[3] = [0.338, -0.338, 0.0]
    K1, K2 = canonical_K(kap)
    for i in range(len(kap)):
        a, b = canonical_K(Kappa(*kap[i]))
        np.testing.assert_array_equal(K1[i], a)
        np.testing.assert_array_equal(K2[i], b)
    np.testing.assert_allclose(K1[3], [0, -0.69, 0], atol=3e-3)


def test_combinations_are_checked_per_point(tmp_path):
    """Rules that tie two swept keys together make single points invalid, with the rule as their message."""
    p = write(
        tmp_path,
        SMALL.replace(
            '"robot.link_length" = [0.9, 2.0]', '"robot.link_length" = [0.9, 2.0]\n"robot.body_radius" = [1.0, 0.0015]'
        ).replace('"gait.epsilon" = [0.1, 0.2]', '"gait.epsilon" = [0.1, 5.0]'),
    )
    spec = sweep.load_sweep(p)
    pts = spec.points(0, spec.n_points)
    msgs = {m for m in pts.invalid if m is not None}
    assert any("wheel_offset" in m for m in msgs)
    assert any("beyond 1000" in m for m in msgs), msgs
    assert any("loop" in m for m in msgs), msgs  # 5 sqrt(0.478) > pi
    eps, L, rb = pts.epsilon, pts.link_length, pts.body_radius
    expect_ok = (eps == 0.1) & (L == 2.0) & (rb == 1.0)
    assert [m is None for m in pts.invalid] == list(expect_ok)


def test_explicit_K_components_are_swept_as_given(tmp_path):
    p = write(
        tmp_path,
        """
name = "k"
[gait]
K1 = [0, -0.69, 0]
K2 = [0.49, 0, 0.49]
[sweep]
[sweep.axes]
"gait.K1.1" = [-0.5, -0.69]
"gait.K2" = [[0.49, 0, 0.49], [0.1, 0.2, 0.3]]
""",
    )
    spec = sweep.load_sweep(p)
    pts = spec.points(0, spec.n_points)
    assert list(pts.columns) == ["gait.K1.1", "gait.K2.0", "gait.K2.1", "gait.K2.2"]
    np.testing.assert_array_equal(pts.K1, [[0, -0.5, 0]] * 2 + [[0, -0.69, 0]] * 2)
    np.testing.assert_array_equal(pts.K2, [[0.49, 0, 0.49], [0.1, 0.2, 0.3]] * 2)


def test_fibonacci_sphere_is_on_the_sphere_and_roughly_uniform():
    n = 4000
    v = sweep.fibonacci_sphere(n)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-14)
    # octants: each holds an eighth, to within 3%
    oct_ = (v[:, 0] > 0) * 4 + (v[:, 1] > 0) * 2 + (v[:, 2] > 0)
    counts = np.bincount(oct_, minlength=8)
    assert np.all(np.abs(counts - n / 8) < 0.03 * n / 8), counts
    # caps of half-angle 30 deg around random axes hold their area's share (1 - cos 30 deg)/2, to 5%
    rng = np.random.default_rng(3)
    for axis in rng.normal(size=(20, 3)):
        axis /= np.linalg.norm(axis)
        share = np.mean(v @ axis > np.cos(np.pi / 6))
        assert abs(share / ((1 - np.cos(np.pi / 6)) / 2) - 1) < 0.05
    # no clumps: the nearest-neighbour distances are within a factor 1.5 of each other
    sample = v[::40]
    d = np.sqrt(np.maximum(0, 2 - 2 * sample @ v.T))
    d[d < 1e-6] = np.inf  # the point itself (rounding leaves ~1e-8)
    nn = d.min(axis=1)
    assert nn.max() / nn.min() < 1.5


RANDOM = """
name = "rnd"
[gait]
kappa = { k12 = 0.3, k23 = 0, k31 = 0 }
[sweep]
chunk = 1000
[sweep.random]
samples = 10000
seed = 42
"gait.epsilon" = [0.05, 0.25]
"gait.kappa" = { sphere = "random", norm = 0.478 }
"initial.shape.1" = ["-pi/4", "pi/4"]
"""


def test_random_points_are_in_range_and_do_not_depend_on_the_chunking(tmp_path):
    spec = sweep.load_sweep(write(tmp_path, RANDOM))
    assert spec.n_points == 10000
    whole = spec.points(0, 10000)
    pieces = [spec.points(a, b) for a, b in [(0, 3), (3, 4100), (4100, 8193), (8193, 10000)]]
    for c in whole.columns:
        np.testing.assert_array_equal(whole.columns[c], np.concatenate([p.columns[c] for p in pieces]))
    e = whole.columns["gait.epsilon"]
    assert e.min() >= 0.05 and e.max() <= 0.25 and abs(e.mean() - 0.15) < 0.005
    s1 = whole.xi0[:, 1]
    assert s1.min() >= -np.pi / 4 and s1.max() <= np.pi / 4
    k = np.stack([whole.columns[f"gait.kappa.{c}"] for c in ("k12", "k23", "k31")], 1)
    np.testing.assert_allclose(np.linalg.norm(k, axis=1), 0.478, rtol=1e-12)
    assert np.all(np.abs(k.mean(axis=0)) < 0.02)  # uniform directions: mean near 0
    # another seed gives other points; the same file the same ones
    other = sweep.load_sweep(write(tmp_path, RANDOM.replace("seed = 42", "seed = 43"), "o.toml")).points(0, 10)
    assert not np.array_equal(other.columns["gait.epsilon"], e[:10])
    np.testing.assert_array_equal(sweep.load_sweep(write(tmp_path, RANDOM, "r.toml")).points(0, 10).K1, whole.K1[:10])


BAD = [
    ('"gait.epsilom" = [0.1]', ["gait.epsilom", "Did you mean `gait.epsilon`"]),
    ('"robot.link_lenght" = [1.0]', ["robot.link_lenght", "Did you mean `robot.link_length`"]),
    ('"gait.epsilon" = []', ["gait.epsilon", "empty axis"]),
    ('"initial.shape.0" = { linspace = [-1, 1, 0] }', ["initial.shape.0", "empty axis"]),
    ('"gait.epsilon" = [0.1, 0.0]', ["gait.epsilon", "[1]", "greater than 0"]),
    ('"gait.epsilon" = [true]', ["gait.epsilon", "[0]"]),
    ('"initial.shape.0" = ["pi/x"]', ["initial.shape.0", "pi/x"]),
    ('"initial.shape.6" = [0.1]', ["initial.shape.6", "out of range"]),
    ('"gait.epsilon" = { sphere = 10, norm = 1 }', ["gait.epsilon", "gait.kappa only"]),
    ('"gait.kappa" = { sphere = 0, norm = 1 }', ["gait.kappa", "empty axis"]),
    ('"gait.kappa" = { sphere = 10, norm = -1 }', ["gait.kappa", "norm", "> 0"]),
    ('"gait.kappa" = { sphere = 10, nrom = 1 }', ["gait.kappa", "nrom", "Did you mean `norm`"]),
    ('"gait.epsilon" = { linspace = [0.1, 0.2] }', ["gait.epsilon", "linspace", "count"]),
    ('"gait.epsilon" = { logspace = [0.1, 0.2, 2.5] }', ["gait.epsilon", "integer"]),
    ('"robot.links_per_branch" = [1, 2]', ["robot.links_per_branch", "not swept"]),
    ('"gait.cycles" = [1, 2]', ["gait.cycles", "ignored"]),
    ('"gait.kappa.k12" = [0.1]', ["gait.kappa", "gait.kappa.k12", "both swept"]),
    ('"gait.K1.0" = [0.1]', ["gait.K1", "gait.kappa"]),
    ('"robot.link_length" = [2.0, 5000.0]', ["robot.link_length", "[1]", "5000", "within"]),
    ('"initial.pose.2" = { linspace = [0, 1e4, 3] }', ["initial.pose.2", "10000"]),
]


@pytest.mark.parametrize("axis,needles", BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_files_name_the_key(tmp_path, axis, needles):
    text = SMALL.split("[sweep.axes]")[0] + "[sweep.axes]\n" + '"gait.kappa" = { sphere = 12, norm = 0.478 }\n'
    if axis.startswith('"gait.kappa" '):
        text = SMALL.split("[sweep.axes]")[0] + "[sweep.axes]\n"
    p = write(tmp_path, text + axis + "\n")
    with pytest.raises(ScenarioError) as e:
        sweep.load_sweep(p)
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, (needle, msg)


@pytest.mark.parametrize(
    "text,needles",
    [
        ("name = 'x'\n[gait]\nepsilon = 0.1\n", ["no [sweep] table"]),
        (SMALL.replace("chunk = 7", "chunck = 7"), ["sweep.chunck", "Did you mean `chunk`"]),
        (SMALL.replace("chunk = 7", "chunk = 0"), ["sweep.chunk", "greater than or equal to 1"]),
        (SMALL + "[sweep.random]\nsamples = 3\n", ["exactly one of [sweep.axes]", "not both"]),
        (SMALL + "[translate]\ndirection = [0.1, 0]\n", ["[translate]"]),
        (
            SMALL.replace("[sweep]", "[sweep]\nmode = 'reshape'").replace(
                'name = "small"', 'name = "small"\nmode = "translate"'
            ),
            ["disagree"],
        ),
        (
            SMALL.replace("[robot]", "").replace('"robot.link_length" = [0.9, 2.0]', '"robot.wheel_offset" = [3.0]'),
            ["wheel_offset", "link_length"],
        ),
        (
            SMALL.replace("kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }", "").replace(
                '"gait.kappa" = { sphere = 12, norm = 0.478 }', ""
            ),
            ["nothing to run"],
        ),
        (SMALL.replace("[gait]", "[gait]\ncentered = true"), ["gait.centered"]),
        (RANDOM.replace('["-pi/4", "pi/4"]', '["pi/4", "-pi/4"]'), ["initial.shape.1", "must not exceed"]),
        (RANDOM.replace('sphere = "random"', "sphere = 5"), ["gait.kappa", 'sphere = "random"']),
        (RANDOM.replace("samples = 10000", "samples = 0"), ["sweep.random.samples"]),
        ("name = 'x'\n[sweep\n", ["TOML syntax error"]),
    ],
)
def test_bad_sweep_files(tmp_path, text, needles):
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as e:
        sweep.load_sweep(p)
    msg = str(e.value)
    assert msg.startswith(str(p)) and "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="no such"):
        sweep.load_sweep(tmp_path / "nope.toml")


def test_more_than_a_billion_points_needs_force(tmp_path):
    p = write(
        tmp_path,
        SMALL.replace(
            '"robot.link_length" = [0.9, 2.0]',
            '"robot.link_length" = { linspace = [1.0, 2.0, 100000] }\n'
            '"initial.shape.1" = { linspace = [-1.0, 1.0, 1000] }',
        ),
    )
    spec = sweep.load_sweep(p)
    assert spec.n_points == 2 * 12 * 100000 * 1000
    with pytest.raises(ScenarioError) as e:
        sweep.run_sweep(spec, out=tmp_path / "big.parquet")  # refused before any cluster starts
    assert "--force" in str(e.value) and "robot.link_length" in str(e.value) and str(p) in str(e.value)
    assert not (tmp_path / "big.parquet.parts").exists()


# ---------------------------------------------------------------------------------------------
# the table of a chunk


def test_table_columns_and_nulls(tmp_path):
    spec = sweep.load_sweep(write(tmp_path, SMALL))
    pts = spec.points(0, 48)
    t = fake_evaluator(pts)
    assert t.schema.equals(spec.schema(), check_metadata=False)
    assert t.column_names[:6] == [
        "point",
        "gait.epsilon",
        "gait.kappa.k12",
        "gait.kappa.k23",
        "gait.kappa.k31",
        "robot.link_length",
    ]
    assert t.column_names[6:] == [
        "status",
        "message",
        "K1",
        "K2",
        "margin_min",
        "displacement_per_cycle",
        "speed",
        "branch_class",
        "folded",
        "stable",
        "unfolded_stable",
        "hinge_fixed_point",
        "multipliers_abs",
        "converge_cycles",
        "first_order_hinge",
        "first_order_rho",
        "fold_distance",
        "fold_distance_min",
        "fold_margin",
    ]
    rows = t.to_pylist()
    assert {r["status"] for r in rows} <= {"ok", "singular", "invalid"}
    assert {r["status"] for r in rows} == {"ok", "singular", "invalid"}
    for r in rows:
        assert len(r["K1"]) == 3
        if r["status"] == "invalid":
            assert "wheel_offset" in r["message"] and r["stable"] is None and r["margin_min"] is None
        elif r["status"] == "singular":
            assert "singular posture" in r["message"] and r["margin_min"] is not None and r["speed"] is None
        else:
            assert r["message"] == "" and r["branch_class"] == ["hyperbolic", "parabolic", "elliptic"]
            T = 2 * np.pi  # omega = 1
            assert r["speed"] == pytest.approx(np.hypot(*r["displacement_per_cycle"][:2]) / T)
            if r["stable"]:
                assert len(r["hinge_fixed_point"]) == 3 and r["converge_cycles"] >= 1
            else:
                assert r["hinge_fixed_point"] is None and r["multipliers_abs"] is None
                assert r["converge_cycles"] is None
            assert (r["first_order_hinge"] is None) == (r["first_order_rho"] is None)


# ---------------------------------------------------------------------------------------------
# running on Dask


def read(path: Path) -> pa.Table:
    return pq.read_table(path)


@pytest.fixture(scope="module")
def cluster():
    """One local 2-worker cluster for the plumbing tests that pass ``scheduler=`` (started once)."""
    import logging

    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR
    ) as c:
        yield c.scheduler_address


@pytest.fixture(scope="module")
def reference(tmp_path_factory, cluster):
    """The small sweep run uninterrupted on the shared cluster: (sweep file, table, result)."""
    d = tmp_path_factory.mktemp("ref")
    p = write(d, SMALL)
    res = sweep.run_sweep(p, out=d / "ref.parquet", scheduler=cluster, record=False, evaluator=fake_evaluator)
    return p, read(d / "ref.parquet"), res


def test_run_writes_the_table_sorted_with_metadata(reference):
    p, t, res = reference
    assert t.num_rows == 48 and t.column("point").to_pylist() == list(range(48))
    md = t.schema.metadata
    assert md[b"trident.sweep"].decode() == p.read_text()
    assert md[b"trident.version"] == b"0.1.0"
    j = res.as_json()
    assert list(j) == [
        "status",
        "message",
        "points",
        "computed",
        "reused",
        "ok",
        "singular",
        "invalid",
        "stable",
        "unfolded_stable",
        "output",
        "recording",
        "workers",
        "scheduler",
        "timing",
    ]
    assert list(j["timing"]) == ["total_s", "compute_s", "points_per_s"]
    assert j["status"] == "ok" and j["points"] == 48 and j["computed"] == 48 and j["reused"] == 0
    st = t.column("status").to_pylist()
    assert (j["ok"], j["singular"], j["invalid"]) == (st.count("ok"), st.count("singular"), st.count("invalid"))
    assert j["invalid"] == 24
    assert j["stable"] == sum(bool(x) for x in t.column("stable").to_pylist())
    assert j["workers"] == 2 and j["recording"] is None
    json.dumps(j)
    assert not Path(j["output"] + ".parts").exists()
    # one row group per chunk
    assert pq.ParquetFile(j["output"]).num_row_groups == 7


def test_same_table_on_one_and_two_local_workers(tmp_path, reference):
    """The default route (a local cluster started by run_sweep), 1 worker and 2: the same file."""
    p, ref, _ = reference
    r1 = sweep.run_sweep(p, out=tmp_path / "one.parquet", workers=1, record=False, evaluator=fake_evaluator)
    r2 = sweep.run_sweep(p, out=tmp_path / "two.parquet", workers=2, record=False, evaluator=fake_evaluator)
    assert (r1.workers, r2.workers, r1.scheduler) == (1, 2, "local")
    assert read(tmp_path / "one.parquet").equals(ref, check_metadata=True)
    assert (tmp_path / "one.parquet").read_bytes() == (tmp_path / "two.parquet").read_bytes()


def wait_idle(address: str) -> None:
    """Wait until the cluster runs no task (chunks in flight when a run stopped finish on their own)."""
    from distributed import Client

    with Client(address) as c:
        wait_for("the cluster idle", lambda: not any(c.processing().values()), poll=0.05)


def disk_chunks(out: Path) -> set[int]:
    return {int(q.stem.split("-")[1]) for q in sweep.parts_dir(out).glob("chunk-*.parquet")}


def gated_evaluator(gate: Path, first_gated: int):
    """fake_evaluator whose chunks from point ``first_gated`` on wait until the file ``gate`` exists: the test,
    not the machine's speed, decides which chunks can finish before it cancels."""

    def ev(points: sweep.Points) -> pa.Table:
        if int(points.index[0]) >= first_gated:
            wait_for("the test's gate", gate.exists, poll=0.01)
        return fake_evaluator(points)

    return ev


def test_resume_after_cancel_computes_only_the_missing_chunks(tmp_path, cluster, reference):
    _, ref, _ = reference
    p = write(tmp_path, SMALL.replace("chunk = 7", "chunk = 3"))  # 16 chunks
    out = tmp_path / "r.parquet"
    seen = []

    def progress(done, total):
        seen.append(done)

    # chunks 0 and 1 finish; the others wait at the gate until the run is cancelled (after the reports 0, 3, 6),
    # so that some chunks are left to resume however fast the machine is
    gate = tmp_path / "gate"
    try:
        r = sweep.run_sweep(
            p,
            out=out,
            scheduler=cluster,
            record=False,
            evaluator=gated_evaluator(gate, 6),
            progress=progress,
            cancel=lambda: len(seen) >= 3,
        )
    finally:
        gate.touch()  # the chunks in flight finish (and write their parts) once the run has stopped
    assert r.status == "interrupted" and r.output is None and not out.exists()
    assert sorted(r.chunks_computed) == [0, 1]
    wait_idle(cluster)
    done_chunks = disk_chunks(out)  # the finished ones, and those that were in flight and then finished
    assert {0, 1} <= done_chunks and len(done_chunks) < 16
    # without --resume the parts are not silently thrown away
    with pytest.raises(ScenarioError, match="--resume"):
        sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator)
    log = tmp_path / "ran.txt"
    r2 = sweep.run_sweep(p, out=out, scheduler=cluster, resume=True, record=False, evaluator=counting_evaluator(log))
    missing = set(range(16)) - done_chunks
    assert r2.status == "ok" and set(r2.chunks_computed) == missing
    assert sorted(int(x) // 3 for x in log.read_text().split()) == sorted(missing)  # each missing chunk once
    assert r2.reused + r2.computed == 48 and r2.reused == 3 * len(done_chunks)
    assert read(out).equals(ref)  # the same rows as the uninterrupted run (of a file with another chunk size)
    assert not sweep.parts_dir(out).exists()
    # resuming a finished sweep computes nothing and keeps the table
    before = out.read_bytes()
    r3 = sweep.run_sweep(p, out=out, scheduler=cluster, resume=True, record=False, evaluator=fake_evaluator)
    assert (r3.status, r3.computed, r3.reused, r3.ok) == ("ok", 0, 48, r2.ok) and out.read_bytes() == before


def test_resumed_table_is_the_uninterrupted_one_byte_for_byte(tmp_path, cluster, reference):
    p, ref, _ = reference
    out = tmp_path / "b.parquet"
    seen = []
    sweep.run_sweep(
        p,
        out=out,
        scheduler=cluster,
        record=False,
        evaluator=fake_evaluator,
        progress=lambda d, t: seen.append(d),
        cancel=lambda: len(seen) >= 2,
    )
    wait_idle(cluster)
    sweep.run_sweep(p, out=out, scheduler=cluster, resume=True, record=False, evaluator=fake_evaluator)
    assert read(out).equals(ref, check_metadata=True)


def test_keyboard_interrupt_keeps_the_finished_parts(tmp_path, cluster, reference):
    p, ref, _ = reference
    out = tmp_path / "k.parquet"
    calls = []

    def progress(done, total):
        calls.append(done)
        if len(calls) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator, progress=progress)
    wait_idle(cluster)
    kept = disk_chunks(out)
    assert len(kept) >= 2 and not list(sweep.parts_dir(out).glob(".*.tmp"))
    r = sweep.run_sweep(p, out=out, scheduler=cluster, resume=True, record=False, evaluator=fake_evaluator)
    assert r.reused == sum(min(7, 48 - 7 * i) for i in kept) and set(r.chunks_computed) == set(range(7)) - kept
    assert read(out).equals(ref, check_metadata=True)


def test_resume_refuses_a_changed_file_and_force_starts_again(tmp_path, cluster):
    p = write(tmp_path, SMALL)
    out = tmp_path / "c.parquet"
    seen = []
    sweep.run_sweep(
        p,
        out=out,
        scheduler=cluster,
        record=False,
        evaluator=fake_evaluator,
        progress=lambda d, t: seen.append(d),
        cancel=lambda: len(seen) >= 2,
    )
    wait_idle(cluster)
    assert sweep.parts_dir(out).exists()
    p.write_text(SMALL.replace("[0.1, 0.2]", "[0.1, 0.3]"))
    with pytest.raises(ScenarioError) as e:
        sweep.run_sweep(p, out=out, scheduler=cluster, resume=True, record=False, evaluator=fake_evaluator)
    assert "changed" in str(e.value) and str(p) in str(e.value)
    r = sweep.run_sweep(p, out=out, scheduler=cluster, force=True, record=False, evaluator=fake_evaluator)
    assert r.reused == 0 and r.computed == 48 and read(out).column("gait.epsilon").to_pylist()[-1] == 0.3


def _listening(port: int) -> bool:
    import socket

    with socket.socket() as sk:
        return sk.connect_ex(("127.0.0.1", port)) == 0


def test_a_real_dask_scheduler_and_workers_give_the_same_table(tmp_path, reference):
    """`dask scheduler` + `dask worker --nworkers 2` (two worker processes) on 127.0.0.1 (random free ports),
    terminated after."""
    p, ref, _ = reference
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    # the processes import the test double from this folder, as a cluster imports trident from its environment
    env = dict(
        os.environ,
        **sweep.WORKER_ENV,
        PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
    )
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    str(dask),
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    str(port),
                    "--dashboard-address",
                    "127.0.0.1:0",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        )
        wait_for("the dask scheduler listening", lambda: _listening(port) or procs[0].poll() is not None)
        assert procs[0].poll() is None, "the dask scheduler ended"
        procs.append(
            subprocess.Popen(
                [
                    str(dask),
                    "worker",
                    addr,
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        )
        r = sweep.run_sweep(
            p, out=tmp_path / "d.parquet", scheduler=addr, workers=2, record=False, evaluator=fake_evaluator
        )
        assert r.scheduler == addr and r.workers == 2
        assert read(tmp_path / "d.parquet").equals(ref, check_metadata=True)
    finally:
        for pr in reversed(procs):
            pr.terminate()
        for pr in reversed(procs):
            try:
                pr.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pr.kill()
                pr.wait()


def test_no_scheduler_there_is_bad_input(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_cluster, "CONNECT_TIMEOUT", 1)
    p = write(tmp_path, SMALL)
    with pytest.raises(ScenarioError, match="cannot connect"):
        sweep.run_sweep(
            p,
            out=tmp_path / "x.parquet",
            scheduler=f"tcp://127.0.0.1:{_free_port()}",
            record=False,
            evaluator=fake_evaluator,
        )


def test_unwritable_output_is_bad_input(tmp_path):
    p = write(tmp_path, SMALL)
    (tmp_path / "file").write_text("")
    with pytest.raises(ScenarioError, match="cannot write"):
        sweep.run_sweep(p, out=tmp_path / "file" / "x.parquet", record=False, evaluator=fake_evaluator)
    with pytest.raises(ScenarioError, match=".parquet"):
        sweep.run_sweep(p, out=tmp_path / "x.csv", record=False, evaluator=fake_evaluator)


# ---------------------------------------------------------------------------------------------
# the real evaluator (trident_cli.maps.joint_maps) against the single-gait route and simulation

REAL = """
name = "real"
[initial]
shape = ["pi/2", 0, "-pi/2", 0.3, -0.2, 0.1]
pose = [0.5, -0.25, 0.4]
[gait]
omega = 1.3
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
chunk = 5
[sweep.axes]
"gait.epsilon" = [0.1, 0.2]
"gait.kappa" = [{ k12 = 0.3381, k23 = -0.3381, k31 = 0.0 }, { k12 = 0.2, k23 = 0.3, k31 = -0.1 },
                { k12 = -0.1, k23 = -0.3, k31 = 0.25 }, { k12 = 0.0, k23 = 0.45, k31 = 0.1 }]
"robot.link_length" = [2.0, 2.6]
"""


@pytest.fixture(scope="module")
def real_table(tmp_path_factory, cluster):
    d = tmp_path_factory.mktemp("real")
    p = write(d, REAL)
    res = sweep.run_sweep(p, out=d / "real.parquet", scheduler=cluster, record=True)  # the default evaluator
    return sweep.load_sweep(p), read(d / "real.parquet"), res


def _point_scenario(spec, row):
    from trident_cli.app.scenario import parse_scenario

    data = tomllib.loads(spec.text)
    data.pop("sweep")
    data["gait"]["epsilon"] = row["gait.epsilon"]
    data["gait"]["kappa"] = {c: row[f"gait.kappa.{c}"] for c in ("k12", "k23", "k31")}
    data.setdefault("robot", {})["link_length"] = row["robot.link_length"]
    return parse_scenario(data, "point")


def test_real_table_against_simulation_and_analyze(real_table):
    from trident_cli.app.analyze_run import run_analyze
    from trident_cli.dynamics import simulate

    spec, t, res = real_table
    assert res.status == "ok" and res.points == 16 and t.num_rows == 16
    rows = t.to_pylist()
    assert {r["status"] for r in rows} == {"ok"}
    n_orbits = 0
    for r in rows:
        sc = _point_scenario(spec, r)
        geom, xi0, gait = sc.geometry(), sc.xi0(), sc.explicit_gait()
        np.testing.assert_array_equal(r["K1"], gait.K1)
        np.testing.assert_array_equal(r["K2"], gait.K2)
        # the displacement per cycle: one simulated cycle from the initial state, world frame
        sim = simulate.simulate(geom, xi0, gait, cycles=1, case=2, route="general")
        np.testing.assert_allclose(r["displacement_per_cycle"], sim.poincare[1, 6:] - xi0[6:], atol=1e-8)
        assert r["speed"] == pytest.approx(np.hypot(*r["displacement_per_cycle"][:2]) * gait.omega / (2 * np.pi))
        rep = run_analyze(sc)
        assert r["margin_min"] == pytest.approx(rep.loop_min_margin, rel=1e-3)
        if r["stable"]:
            h = np.array(r["hinge_fixed_point"])
            # the reported fixed point is reproduced by one simulated cycle
            start = np.concatenate([xi0[:3], h, xi0[6:]])
            one = simulate.simulate(geom, start, gait, cycles=1, case=2, route="general").poincare[1]
            np.testing.assert_allclose(np.angle(np.exp(1j * (one[3:6] - h))), 0, atol=1e-7)
            mu = max(r["multipliers_abs"])
            assert r["converge_cycles"] == int(np.ceil(np.log(1e-6) / np.log(mu)))
            assert r["folded"] == [bool(abs(abs(x) - np.pi) < 1e-6) for x in h]
            assert r["unfolded_stable"] == (not any(r["folded"]))
            # trident analyze's Newton orbit, when it is the attracting one, is this orbit
            orb = rep.exact_cycle
            if orb is not None and orb.spectral_radius < 1:
                n_orbits += 1
                np.testing.assert_allclose(np.angle(np.exp(1j * (orb.hinge - h))), 0, atol=1e-7)
                np.testing.assert_allclose(sorted(np.abs(orb.multipliers)), sorted(r["multipliers_abs"]), atol=1e-7)
        else:
            assert r["hinge_fixed_point"] is None and r["converge_cycles"] is None
    assert n_orbits >= 2  # the paper's gait at least, at both amplitudes
    paper = [r for r in rows if r["gait.kappa.k12"] == 0.3381 and r["robot.link_length"] == 2.0]
    assert len(paper) == 2 and all(r["unfolded_stable"] for r in paper)


def test_real_table_first_order_matches_analyze_on_the_paper_gait(real_table):
    from trident_cli.app.analyze_run import run_analyze

    spec, t, _ = real_table
    for r in t.to_pylist():
        if not (r["gait.kappa.k12"] == 0.3381 and r["robot.link_length"] == 2.0):
            continue
        rep = run_analyze(_point_scenario(spec, r))
        stable = [e for e in rep.equilibria if e.stable]
        assert len(stable) == 1  # the paper's gait has exactly one stable first-order equilibrium
        np.testing.assert_allclose(r["first_order_hinge"], stable[0].hinge, atol=1e-8)
        assert r["first_order_rho"] == pytest.approx(stable[0].spectral_radius, rel=1e-8)


def test_real_atlas_recording(real_table):
    import rerun as rr

    _, _, res = real_table
    assert res.recording is not None and Path(res.recording).suffix == ".rrd"
    reader = rr.chunk.RrdReader(Path(res.recording))
    entities = {ch.entity_path for ch in reader.stream()}
    assert "/atlas/summary" in entities
    assert any(e.endswith("/stability/paper") for e in entities)
    assert any(e.endswith(("/speed/points", "/speed/unfolded_stable")) for e in entities)


def dying_evaluator(marker: Path):
    """fake_evaluator that kills its worker process the first time it meets chunk 2 (point 14)."""

    def ev(points: sweep.Points) -> pa.Table:
        if int(points.index[0]) == 14 and not marker.exists():
            marker.write_text("died")
            os._exit(1)
        return fake_evaluator(points)

    return ev


def test_a_worker_killed_mid_chunk_loses_no_point(tmp_path, cluster, reference):
    p, ref, _ = reference
    marker = tmp_path / "died"
    r = sweep.run_sweep(
        p, out=tmp_path / "w.parquet", scheduler=cluster, record=False, evaluator=dying_evaluator(marker)
    )
    assert marker.exists()  # the worker did die
    assert r.status == "ok" and r.computed == 48 and sorted(r.chunks_computed) == list(range(7))
    assert read(tmp_path / "w.parquet").equals(ref, check_metadata=True)


def test_task_size_is_guided_self_scheduling():
    """Tasks take a 1/(2n) share of the chunks left, at most TASK_SECONDS of work, one chunk while untimed."""
    assert sweep.task_size(1000, 2, None) == 1 and sweep.task_size(1, 2, 1e-6) == 1
    cap = int(sweep_cluster.TASK_SECONDS / 0.004)
    assert sweep.task_size(10**6, 2, 0.004) == cap  # the cap, not a quarter of the sweep
    assert sweep.task_size(10, 2, 1e-6) == 3 and sweep.task_size(10, 1, 1e-6) == 5
    assert sweep.task_size(1000, 2, 10.0) == 1  # a chunk longer than TASK_SECONDS runs alone
    # handing out 80 chunks of 40 ms to 2 workers: every chunk once, far fewer tasks, single chunks at the end
    left, sizes = 80, []
    while left:
        k = sweep.task_size(left, 2, 0.04)
        sizes.append(k)
        left -= k
    assert sum(sizes) == 80 and len(sizes) < 25 and sizes[-3:] == [1, 1, 1]
    assert max(sizes) * 0.04 <= sweep_cluster.TASK_SECONDS and sizes == sorted(sizes, reverse=True)


def slow_evaluator(log: Path):
    """counting_evaluator that takes 20 ms a chunk (so that the chunks are timed and grouped)."""
    ev = counting_evaluator(log)

    def slow(points: sweep.Points) -> pa.Table:
        time.sleep(0.02)
        return ev(points)

    return slow


def test_tasks_group_chunks_and_each_chunk_runs_once(tmp_path, cluster, reference, monkeypatch):
    _, ref, _ = reference
    p = write(tmp_path, SMALL.replace("chunk = 7", "chunk = 1"))  # 48 chunks
    log = tmp_path / "ran.txt"
    # no cap on a task's seconds (the caller's task_size reads it): the grouping then follows the count of
    # chunks left alone (a 1/(2n) share), not how long a chunk took on this machine (the cap:
    # test_task_size_is_guided_self_scheduling)
    monkeypatch.setattr(sweep_cluster, "TASK_SECONDS", 1e9)
    r = sweep.run_sweep(
        p, out=tmp_path / "g.parquet", scheduler=cluster, record=False, evaluator=counting_evaluator(log)
    )
    assert r.status == "ok" and sorted(r.chunks_computed) == list(range(48))
    assert sorted(int(x) for x in log.read_text().split()) == list(range(48))  # each chunk once
    assert r.tasks < 30  # grouped: 48 single-chunk tasks without it
    assert read(tmp_path / "g.parquet").equals(ref)  # the rows of the 7-chunk run
    assert pq.ParquetFile(tmp_path / "g.parquet").num_row_groups == 48  # still one row group per chunk


def test_a_task_of_an_earlier_run_does_not_write_into_a_later_runs_parts(tmp_path):
    spec = sweep.load_sweep(write(tmp_path, SMALL))
    folder = tmp_path / "parts"
    folder.mkdir()
    (folder / sweep_store._TOKEN_FILE).write_text("the later run")
    stale = sweep_compute._compute_chunks(spec, (0, 1), fake_evaluator, (str(folder), "an earlier run"))
    assert [(i, type(t)) for i, t, _ in stale] == [(0, pa.Table), (1, pa.Table)]  # returned, not written
    assert not list(folder.glob("chunk-*"))
    mine = sweep_compute._compute_chunks(spec, (0, 1), fake_evaluator, (str(folder), "the later run"))
    assert [(i, t) for i, t, _ in mine] == [(0, 7), (1, 7)] and len(list(folder.glob("chunk-*.parquet"))) == 2
    written, returned = pq.read_table(sweep_store._part_path(folder, 1)), stale[1][1]
    assert written.cast(returned.schema).equals(returned)
    # the sweep's metadata, and which chunk it is (points 7 to 13)
    assert written.schema.metadata == {**spec.metadata(), b"trident.chunk": b"1", b"trident.points": b"7:14"}


def _worker_settings() -> dict:
    import dask

    return {k: dask.config.get(k) for k in sweep.LOCAL_DASK_CONFIG}


def test_the_local_cluster_runs_without_dask_diagnostics_and_leaves_the_settings_alone():
    import dask
    import distributed  # noqa: F401 - registers distributed's defaults, read below before any cluster starts

    before = _worker_settings()
    with sweep_cluster._Cluster(None, 1, "s.toml") as cl:
        on_workers = cl.client.run(_worker_settings)
        scheduler = cl.client.run_on_scheduler(_worker_settings)  # the scheduler lives in this process
    assert len(on_workers) == 1 and all(v == sweep.LOCAL_DASK_CONFIG for v in on_workers.values())
    assert scheduler == before  # read at start-up only: this process's settings are back to what they were
    assert _worker_settings() == before and dask.config.get("distributed.worker.profile.enabled") is True


def test_an_interrupted_local_run_says_how_many_points_are_kept(tmp_path):
    import re

    p = write(tmp_path, SMALL.replace("chunk = 7", "chunk = 2"))  # 24 chunks
    out, seen = tmp_path / "i.parquet", []
    r = sweep.run_sweep(
        p,
        out=out,
        workers=1,
        record=False,
        evaluator=slow_evaluator(tmp_path / "ran.txt"),
        progress=lambda d, t: seen.append(d),
        cancel=lambda: len(seen) >= 3,
    )
    assert r.status == "interrupted"
    kept = int(
        re.search(r"; ([\d,]+) points, with the chunks finished while it stopped, are kept in", r.message)
        .group(1)
        .replace(",", "")
    )
    on_disk = disk_chunks(out)  # the local cluster is closed: nothing more is written
    assert kept == 2 * len(on_disk) and kept >= r.computed and set(r.chunks_computed) <= on_disk
    r2 = sweep.run_sweep(p, out=out, workers=1, resume=True, record=False, evaluator=fake_evaluator)
    assert r2.reused == kept and r2.computed == 48 - kept


def test_reshape_mode_columns(tmp_path):
    spec = sweep.load_sweep(write(tmp_path, SMALL.replace("[sweep]", '[sweep]\nmode = "reshape"')))
    assert spec.mode == "reshape" and spec.case == 1
    pts = spec.points(0, 48)
    assert pts.case == 1
    valid = np.array([m is None for m in pts.invalid])
    n = int(valid.sum())
    an = SimpleNamespace(
        status=np.zeros(n, int),
        shape_change_per_cycle=np.tile(np.arange(6.0), (n, 1)),
        root_class=np.tile([2, 2, 0], (n, 1)),
        root_rotation_number=np.tile([0.1, 0.2, 0.0], (n, 1)),
    )
    t = sweep.table_from_analysis(pts, an, valid)
    assert t.schema.equals(spec.schema(), check_metadata=False)
    assert t.column_names[6:] == [
        "status",
        "message",
        "K1",
        "K2",
        "shape_change_per_cycle",
        "root_class",
        "root_rotation_number",
    ]
    row = t.to_pylist()[1]
    assert row["status"] == "ok" and row["root_class"] == ["elliptic", "elliptic", "hyperbolic"]
    assert row["shape_change_per_cycle"] == list(np.arange(6.0))
    assert t.to_pylist()[0]["root_class"] is None  # an invalid point


def _entities(path: Path) -> set[str]:
    import rerun as rr

    return {ch.entity_path for ch in rr.chunk.RrdReader(path).stream()}


def test_atlas_recording_of_a_kappa_sweep_and_of_a_2d_grid(tmp_path):
    """write_atlas_recording on fake tables: kappa directions per epsilon, and heat maps for a 2-D grid."""
    from trident_cli.viz.atlas import write_atlas_recording

    spec = sweep.load_sweep(write(tmp_path, SMALL))
    table = fake_evaluator(spec.points(0, spec.n_points))
    info = sweep.spec_info(spec)
    info["summary"] = sweep.atlas_summary(table, info)
    g = info["summary"]["groups"]
    # two groups (epsilon x link_length) with their counts
    assert len(g) == 4 and sum(x["points"] for x in g) == 48
    assert all("nearest_paper" in x for x in g if x["ok"])
    p = write_atlas_recording(tmp_path / "a.rrd", table, info)
    ents = _entities(p)
    assert "/atlas/summary" in ents
    assert {e.split("/")[-1] for e in ents if "/stability/" in e} >= {"paper", "axes", "invalid"}
    assert [q.name for q in tmp_path.iterdir() if q.suffix == ".tmp"] == []

    grid = sweep.load_sweep(
        write(tmp_path, SMALL.replace('"gait.kappa" = { sphere = 12, norm = 0.478 }\n', ""), "g.toml")
    )
    t2 = fake_evaluator(grid.points(0, grid.n_points))
    info2 = sweep.spec_info(grid)
    info2["summary"] = sweep.atlas_summary(t2, info2)
    ents2 = _entities(write_atlas_recording(tmp_path / "g.rrd", t2, info2))
    assert {"/atlas/grid/stability/image", "/atlas/grid/speed/image", "/atlas/grid/speed/axis_labels"} <= ents2


def test_atlas_recording_of_a_reshape_sweep(tmp_path):
    from trident_cli.viz.atlas import write_atlas_recording

    spec = sweep.load_sweep(write(tmp_path, SMALL.replace("[sweep]", '[sweep]\nmode = "reshape"')))
    pts = spec.points(0, 48)
    valid = np.array([m is None for m in pts.invalid])
    n = int(valid.sum())
    an = SimpleNamespace(
        status=np.zeros(n, int),
        shape_change_per_cycle=np.tile(np.arange(6.0), (n, 1)),
        root_class=np.tile([2, 2, 0], (n, 1)),
        root_rotation_number=np.tile([0.1, 0.2, 0.0], (n, 1)),
    )
    t = sweep.table_from_analysis(pts, an, valid)
    info = sweep.spec_info(spec)
    info["summary"] = sweep.atlas_summary(t, info)
    assert "/atlas/summary" in _entities(write_atlas_recording(tmp_path / "r.rrd", t, info))


# ---------------------------------------------------------------------------------------------
# the fold (issue 15): robot.link_width as an axis, and the fold columns of the real evaluator

FOLD = """
name = "fold"
[initial]
shape = ["pi/2", 0, "-pi/2", 0, 0, 0]
[gait]
epsilon = 0.1
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
chunk = 50
[sweep.axes]
"gait.kappa" = { sphere = 40, norm = 0.478 }
"robot.link_width" = [0.0, 0.2, 2.5]
"""


def test_link_width_axis_sets_the_fold_margin_and_nothing_else(tmp_path):
    """A sweep over robot.link_width: the margin column is geometry.collision_angle of each width (0, asin 0.2);
    the maps' numbers (fixed points, fold distances) do not depend on it; folded <=> fold_distance_min <= margin;
    a width beyond the link length is an invalid row that names the key."""
    from trident_cli.model.geometry import collision_angle
    from trident_cli.viz.atlas import write_atlas_recording

    spec = sweep.load_sweep(write(tmp_path, FOLD))
    table = sweep.evaluate_chunk(spec.points(0, spec.n_points))
    t = table.to_pydict()
    info = sweep.spec_info(spec)
    info["summary"] = sweep.atlas_summary(table, info)
    assert [g["fold_margin"] for g in info["summary"]["groups"] if g["ok"]] == [[0.0, 0.0], [np.arcsin(0.2)] * 2]
    ents = _entities(write_atlas_recording(tmp_path / "fold.rrd", table, info))
    assert {"/atlas/robot.link_width_0.2/fold/folded", "/atlas/robot.link_width_0.2/fold/points"} <= ents
    w = np.array(t["robot.link_width"])
    st = np.array(t["status"])
    assert set(st[w == 2.5]) == {"invalid"} and all("link_width" in m for m in np.array(t["message"])[w == 2.5])
    ok = st == "ok"
    np.testing.assert_allclose(
        np.array(t["fold_margin"], dtype=float)[ok], collision_angle(w[ok], 2.0, 1.0), rtol=1e-15
    )
    fdm = {v: [r for r, wi, o in zip(t["fold_distance_min"], w, ok) if wi == v and o] for v in (0.0, 0.2)}
    assert fdm[0.0] == fdm[0.2]  # the width moves the verdict, not the orbit
    for i in np.flatnonzero(ok & np.array([r is not None for r in t["fold_distance_min"]])):
        d = np.array([np.nan if v is None else v for v in t["fold_distance_min"][i]])
        with np.errstate(invalid="ignore"):
            assert t["folded"][i] == list(d <= t["fold_margin"][i])
        fd = np.array([np.nan if v is None else v for v in t["fold_distance"][i]])
        assert np.all(np.isnan(d) | (d <= fd))
    us = {v: sum(bool(u) for u, wi, o in zip(t["unfolded_stable"], w, ok) if wi == v and o) for v in (0.0, 0.2)}
    assert us[0.2] <= us[0.0]  # a wider link folds sooner
