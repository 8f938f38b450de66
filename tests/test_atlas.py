"""The shipped atlas (scenarios/atlas_paper_kappa.toml) and the README's answers from it: which fraction of the
gait directions has a stable exact cycle with every hinge unfolded, and where the fastest such gait points.

The points are evaluated here by the sweep's own evaluator in process (no cluster: the answers do not depend on
where they are computed; tests/test_sweep.py checks that Dask gives the same table), and the paper's gait, the
sweep's base point, is checked against the single-gait route."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trident_cli import maps, sweep
from trident_cli.gait import Gait, Kappa
from trident_cli.geometry import PAPER_GEOMETRY

ATLAS = Path(__file__).resolve().parents[1] / "scenarios" / "atlas_paper_kappa.toml"


@pytest.fixture(scope="module")
def atlas():
    spec = sweep.load_sweep(ATLAS)
    table = sweep.evaluate_chunk(spec.points(0, spec.n_points))
    cols = {c: table.column(c).to_pylist() for c in table.column_names}
    return spec, cols


def _arr(col, fill=np.nan):
    return np.array([fill if v is None else v for v in col], dtype=float)


def test_atlas_size(atlas):
    spec, c = atlas
    assert spec.n_points == 8000 and len(c["point"]) == 8000
    assert set(c["gait.epsilon"]) == {0.1, 0.2}
    k = np.stack([_arr(c[f"gait.kappa.{s}"]) for s in ("k12", "k23", "k31")], axis=1)
    np.testing.assert_allclose(np.linalg.norm(k, axis=1), 0.478, rtol=1e-12)  # on the sphere |kappa| = 0.478
    assert set(c["status"]) == {"ok"}


@pytest.mark.parametrize("eps, count", [(0.1, 188), (0.2, 194)])
def test_fraction_with_an_unfolded_stable_cycle(atlas, eps, count):
    """README: 4.7 % of the directions at eps = 0.1 (188 of 4000), 4.85 % at eps = 0.2 (194): almost every
    direction sends some hinge to the folded posture +-pi, where the robot loses controllability."""
    _, c = atlas
    sel = np.array(c["gait.epsilon"]) == eps
    us = np.array(c["unfolded_stable"], dtype=bool)[sel]
    assert int(us.sum()) == count
    stable = np.array(c["stable"], dtype=bool)[sel]
    assert int(stable.sum()) >= 3990  # nearly all have an attractor: it is folded, not missing


@pytest.mark.parametrize("eps, kappa, speed, ratio, angle, mu", [
    (0.1, (0.3198, -0.3321, 0.1263), 0.005355, 1.33, 15.4, 0.9991),
    (0.2, (0.3059, -0.3303, 0.1607), 0.021713, 1.33, 19.8, 0.9957),
])
def test_fastest_unfolded_stable_gait(atlas, eps, kappa, speed, ratio, angle, mu):
    """README: the fastest unfolded-stable direction, its speed (length per unit time) and the ratio to the paper
    gait's speed at the same amplitude, and its angle from the paper's kappa."""
    _, c = atlas
    eps_col = np.array(c["gait.epsilon"])
    us = np.array(c["unfolded_stable"], dtype=bool)
    sp = _arr(c["speed"])
    idx = np.flatnonzero((eps_col == eps) & us)
    j = idx[np.nanargmax(sp[idx])]
    k = np.array([c[f"gait.kappa.{s}"][j] for s in ("k12", "k23", "k31")])
    np.testing.assert_allclose(k, kappa, atol=5e-5)
    assert sp[j] == pytest.approx(speed, abs=5e-7)
    assert max(c["multipliers_abs"][j]) == pytest.approx(mu, abs=5e-5)  # it attracts slowly
    g = Gait.from_kappa(Kappa(0.338, -0.338, 0.0), eps, 1.0)
    xi0 = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0])
    paper = maps.analyze_gait(PAPER_GEOMETRY, xi0, g)
    paper_speed = float(np.hypot(*paper.displacement_per_cycle[:2])) / g.period
    assert sp[j] / paper_speed == pytest.approx(ratio, abs=5e-3)
    paper_k = np.array([0.338, -0.338, 0.0])
    cosang = k @ paper_k / np.linalg.norm(k) / np.linalg.norm(paper_k)
    assert np.degrees(np.arccos(cosang)) == pytest.approx(angle, abs=0.05)


def test_paper_gait_is_unfolded_stable():
    g = Gait.from_kappa(Kappa(0.338, -0.338, 0.0), 0.2, 1.0)
    xi0 = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0])
    a = maps.analyze_gait(PAPER_GEOMETRY, xi0, g)
    assert a.attracting_cycle is not None and np.all(np.abs(np.abs(a.attracting_cycle.hinge) - np.pi) > 0.5)
