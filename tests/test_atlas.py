"""The shipped atlas (scenarios/atlas_paper_kappa.toml) and the README's answers from it: which fraction of the
gait directions has a stable exact cycle with every hinge unfolded, and where the fastest such gait points.

The points are evaluated here by the sweep's own evaluator in process (no cluster: the answers do not depend on
where they are computed; tests/test_sweep.py checks that Dask gives the same table), and the paper's gait, the
sweep's base point, is checked against the single-gait route."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trident_cli import sweep
from trident_cli.maps import joint_maps as maps
from trident_cli.model.gait import Gait, Kappa
from trident_cli.model.geometry import PAPER_GEOMETRY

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


@pytest.mark.parametrize("eps, count", [(0.1, 171), (0.2, 169)])
def test_fraction_with_an_unfolded_stable_cycle(atlas, eps, count):
    """README: 4.3 % of the directions at eps = 0.1 (171 of 4000), 4.2 % at eps = 0.2 (169) have a stable cycle
    whose hinges all stay more than the fold margin asin(0.2) = 0.2014 rad (links a tenth of their length wide)
    from +-pi; almost every direction sends some hinge into the fold."""
    _, c = atlas
    sel = np.array(c["gait.epsilon"]) == eps
    us = np.array(c["unfolded_stable"], dtype=bool)[sel]
    assert int(us.sum()) == count
    stable = np.array(c["stable"], dtype=bool)[sel]
    assert int(stable.sum()) >= 3990  # nearly all have an attractor: it is folded, not missing
    # the criterion, from the table's own columns: folded <=> least fold distance along the cycle <= margin
    margin = np.array(c["fold_margin"])[sel]
    np.testing.assert_allclose(margin, np.arcsin(0.2), rtol=1e-15)
    fdm = np.array(
        [[np.nan if v is None else v for v in r] for r in np.array(c["fold_distance_min"], dtype=object)[sel]]
    )
    with np.errstate(invalid="ignore"):
        assert np.all(us == (stable & ~np.any(fdm <= margin[:, None], axis=1)))
    # the verdicts are well-conditioned: no point's least fold distance (over its hinges) is within 5e-5 rad of
    # the margin (measured: 1.1e-4 at the nearest), and the samples are good to ~1e-5
    with np.errstate(invalid="ignore"):
        closest = np.nanmin(np.where(np.isnan(fdm), np.inf, fdm), axis=1)
    assert np.min(np.abs(closest[stable] - margin[stable])) > 5e-5


def _atlas_with(tmp_path, eps: float, robot_line: str = "", link_length: float = 2.0):
    """The shipped atlas at one epsilon, with one more [robot] key or another link length, through the sweep's
    own evaluator."""
    text = ATLAS.read_text().replace("links_per_branch = 2\n", f"links_per_branch = 2\n{robot_line}\n")
    text = text.replace("link_length = 2.0", f"link_length = {link_length}")
    text = text.replace('"gait.epsilon" = [0.1, 0.2]', f'"gait.epsilon" = [{eps}]')
    p = tmp_path / "atlas.toml"
    p.write_text(text)
    spec = sweep.load_sweep(p)
    t = sweep.evaluate_chunk(spec.points(0, spec.n_points))
    return {k: np.array(t.column(k).to_pylist()) for k in ("stable", "unfolded_stable", "fold_margin")}


@pytest.mark.parametrize("eps, old_count", [(0.1, 188), (0.2, 194)])
def test_zero_width_gives_back_the_exact_fold_count(tmp_path, eps, old_count):
    """With link_width = 0 (margin 0) a hinge is folded only when its orbit reaches +-pi exactly, which on the
    paper's robot (L = 2d) is the exact fixed point: the old FOLDED_TOL answer (188 and 194 of 4000) comes back."""
    c = _atlas_with(tmp_path, eps, "link_width = 0.0")
    assert set(c["fold_margin"]) == {0.0}
    assert int(c["unfolded_stable"].sum()) == old_count


def test_a_longer_link_changes_the_answer_a_little(tmp_path):
    """issue 15: at L = 2.05 the old tolerance found no folded attractor at all (3,718 unfolded stable of 3,718
    stable); with the fold margin the share of stable cycles that fold stays within a percent of L = 2's."""
    share = []
    for L in (2.0, 2.05):
        c = _atlas_with(tmp_path, 0.1, link_length=L)
        share.append(1 - c["unfolded_stable"].sum() / c["stable"].sum())
    assert share[0] > 0.9 and abs(share[1] - share[0]) < 0.01


@pytest.mark.parametrize(
    "eps, kappa, speed, ratio, angle, mu",
    [
        (0.1, (0.2999, -0.3451, 0.1395), 0.005116, 1.27, 17.4, 0.9970),
        (0.2, (0.2855, -0.3417, 0.1739), 0.020933, 1.28, 21.9, 0.9888),
    ],
)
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
    paper = maps.gait_maps(PAPER_GEOMETRY, xi0, g)
    paper_speed = float(np.hypot(*paper.displacement_per_cycle[:2])) / g.period
    assert sp[j] / paper_speed == pytest.approx(ratio, abs=5e-3)
    paper_k = np.array([0.338, -0.338, 0.0])
    cosang = k @ paper_k / np.linalg.norm(k) / np.linalg.norm(paper_k)
    assert np.degrees(np.arccos(cosang)) == pytest.approx(angle, abs=0.05)


def test_paper_gait_is_unfolded_stable():
    g = Gait.from_kappa(Kappa(0.338, -0.338, 0.0), 0.2, 1.0)
    xi0 = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0])
    a = maps.gait_maps(PAPER_GEOMETRY, xi0, g)
    assert a.attracting_cycle is not None and np.all(np.abs(np.abs(a.attracting_cycle.hinge) - np.pi) > 0.5)
    assert a.unfolded_stable and np.all(a.fold_distance_min > 5 * a.fold_margin)
