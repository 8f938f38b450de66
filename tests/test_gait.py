"""Gaits, eq. (17)-(18), the area rule (15)-(16) and the paper's numbers.

Truths used: the formulas of eq. (11), (14), (17) written out component by component; quadrature; the
cycle map of the simulator (the area rule must be its O(eps^2) part, with an O(eps^3) error: a fitted
rate); the numbers the paper and CONVENTIONS.md report.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from trident_cli.dynamics import simulate as S
from trident_cli.model import gait as gm
from trident_cli.model import kinematics as K
from trident_cli.model import lie
from trident_cli.model.gait import Gait, Kappa


def test_input_is_eq_11_and_14(rng):
    K1, K2 = rng.normal(size=(2, 3))
    eps, om = 0.3, 1.7
    g = Gait(K1, K2, eps, om)
    assert g.period == pytest.approx(2 * np.pi / om)  # (20) with the misprint corrected
    t = rng.uniform(0, 10, 7)
    ub = g.ubar(t)
    np.testing.assert_allclose(ub[:, 0], -eps * om * np.sin(om * t))
    np.testing.assert_allclose(ub[:, 1], eps * om * np.cos(om * t))
    u = g.input(t)
    # u = [K1 K2] ubar, entry by entry as in (11): u_i = K_1i ubar_1 + K_2i ubar_2
    for i in range(3):
        np.testing.assert_allclose(u[:, i], K1[i] * ub[:, 0] + K2[i] * ub[:, 1])
    assert g.input(0.3).shape == (3,)


def test_integral_by_quadrature(rng):
    K1, K2 = rng.normal(size=(2, 3))
    g = Gait(K1, K2, 0.25, 0.8)
    for t in (0.4, 2.0, g.period / 2, g.period):
        q = [quad(lambda s, i=i: g.input(s)[i], 0.0, t, epsabs=1e-13)[0] for i in range(3)]
        np.testing.assert_allclose(g.integral(t), q, atol=1e-12)
    np.testing.assert_allclose(g.integral(g.period), 0.0, atol=1e-15)  # int u dt = 0 over a cycle


@pytest.mark.parametrize(
    "kwargs",
    [
        {"epsilon": -0.1},
        {"epsilon": float("nan")},
        {"omega": 0.0},
        {"omega": -1.0},
        {"K1": [1.0, 2.0]},
        {"K2": [0.0, float("inf"), 0.0]},
    ],
)
def test_gait_validation(kwargs):
    args = {"K1": [1.0, 0.0, 0.0], "K2": [0.0, 1.0, 0.0], "epsilon": 0.1, "omega": 1.0} | kwargs
    with pytest.raises(ValueError):
        Gait(**args)


def test_kappa_is_eq_17(rng):
    """kappa_12 = K11 K22 - K12 K21, kappa_23 = K12 K23 - K13 K22, kappa_31 = K13 K21 - K11 K23."""
    for _ in range(5):
        K1, K2 = rng.normal(size=(2, 3))
        k = gm.kappa_of(K1, K2)
        assert k.k12 == pytest.approx(K1[0] * K2[1] - K1[1] * K2[0], abs=1e-15)
        assert k.k23 == pytest.approx(K1[1] * K2[2] - K1[2] * K2[1], abs=1e-15)
        assert k.k31 == pytest.approx(K1[2] * K2[0] - K1[0] * K2[2], abs=1e-15)
        np.testing.assert_allclose(k.cross, [k.k23, k.k31, k.k12])  # kappa := [k23, k31, k12] (18)
        np.testing.assert_allclose(k.pairs, [k.k12, k.k23, k.k31])
        assert Kappa.from_cross(k.cross) == k == Kappa.from_pairs(k.pairs)
        assert k.as_dict() == {"k12": k.k12, "k23": k.k23, "k31": k.k31}


def test_canonical_K_reproduces_the_papers_pair():
    K1, K2 = gm.canonical_K(Kappa(k12=0.338, k23=-0.338, k31=0.0))
    np.testing.assert_allclose(K1, [0.0, -0.69, 0.0], atol=5e-3)
    np.testing.assert_allclose(K2, [0.49, 0.0, 0.49], atol=5e-3)


def test_canonical_K_round_trip(rng):
    for _ in range(20):
        k = Kappa.from_cross(rng.normal(size=3) * rng.uniform(0.01, 3))
        K1, K2 = gm.canonical_K(k)
        np.testing.assert_allclose(gm.kappa_of(K1, K2).cross, k.cross, atol=1e-13)
        nk = np.linalg.norm(k.cross)
        np.testing.assert_allclose([np.linalg.norm(K1), np.linalg.norm(K2)], np.sqrt(nk), rtol=1e-12)
        assert abs(K1 @ k.cross) < 1e-12 * nk and abs(K2 @ k.cross) < 1e-12 * nk
        g = Gait.from_kappa(k, 0.1)
        np.testing.assert_allclose(g.kappa.cross, k.cross, atol=1e-13)
        # reproducible: K1 = -sqrt|k| unit(P e_y) has no component along +e_y
        assert K1[1] <= 1e-15
    # kappa parallel to e_y (k31 only): the construction switches to e_x, still a solution
    k = Kappa(k12=0.0, k23=0.0, k31=0.4)
    K1, K2 = gm.canonical_K(k)
    np.testing.assert_allclose(gm.kappa_of(K1, K2).cross, k.cross, atol=1e-14)
    assert np.all(np.isfinite(K1))
    z1, z2 = gm.canonical_K(Kappa(0.0, 0.0, 0.0))
    assert not z1.any() and not z2.any()


def test_canonical_K_jacobian_by_finite_differences(rng):
    for _ in range(4):
        k = Kappa.from_pairs(rng.normal(size=3))
        J = gm.canonical_K_jacobian(k)
        assert J.shape == (6, 3)
        h = 1e-6
        for j in range(3):
            e = np.eye(3)[j]
            p = np.concatenate(gm.canonical_K(Kappa.from_pairs(k.pairs + h * e)))
            m = np.concatenate(gm.canonical_K(Kappa.from_pairs(k.pairs - h * e)))
            np.testing.assert_allclose(J[:, j], (p - m) / (2 * h), atol=1e-7 * max(1.0, np.max(np.abs(J))))


# ---------------------------------------------------------------------------------------------
# the area rule (15)-(16) against the simulated cycle


def _area_rule_error_slope(geom, xi0, K1, K2, case, slope):
    eps = np.geomspace(0.01, 0.1, 5)
    errs = []
    for e in eps:
        g = Gait(K1, K2, e)
        # 64 RK8 steps per cycle: integration error ~1e-14, far below the O(eps^3) ~ 1e-6 at eps = 0.01
        r = S.simulate(geom, xi0, g, cycles=1, case=case, steps_per_cycle=64)
        assert r.status == "ok"
        errs.append(np.max(np.abs((r.poincare[1] - xi0) - gm.area_rule(geom, xi0, g, case))))
    return slope(eps, errs), errs


def test_area_rule_paper_gait(paper_geom, paper_xi0, paper_gait, slope):
    p, errs = _area_rule_error_slope(paper_geom, paper_xi0, paper_gait.K1, paper_gait.K2, 2, slope)
    assert 2.7 < p < 3.3, (p, errs)
    # and the rule is not empty: at eps = 0.1 the predicted change is much larger than its error
    pred = gm.area_rule(paper_geom, paper_xi0, Gait(paper_gait.K1, paper_gait.K2, 0.1), 2)
    assert np.max(np.abs(pred)) > 5 * errs[-1]


@pytest.mark.parametrize("case", [1, 2])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_area_rule_random_gaits(paper_geom, case, seed, random_state, slope):
    rng = np.random.default_rng(1000 + seed)
    xi0 = random_state(paper_geom, rng, case, min_margin=0.3)
    K1, K2 = 0.7 * rng.normal(size=(2, 3))  # measured slopes 2.79 ... 3.12
    p, errs = _area_rule_error_slope(paper_geom, xi0, K1, K2, case, slope)
    assert 2.7 < p < 3.3, (p, errs)


@pytest.mark.parametrize("name", ["N1", "N3", "odd"])
def test_area_rule_other_geometries(name, geometries, rng, random_state, slope):
    g = geometries[name]
    for case in (1, 2):
        xi0 = random_state(g, rng, case, min_margin=0.3)
        K1, K2 = 0.5 * rng.normal(size=(2, 3))  # keep eps |K| in the asymptotic range up to eps = 0.1
        p, errs = _area_rule_error_slope(g, xi0, K1, K2, case, slope)
        assert 2.7 < p < 3.3, (case, p, errs)


def test_area_rule_on_a_batch(paper_geom, paper_xi0, paper_gait):
    X = np.stack([paper_xi0, paper_xi0 + 0.1], axis=-1)
    out = gm.area_rule(paper_geom, X, paper_gait, 2)
    np.testing.assert_allclose(out[:, 1], gm.area_rule(paper_geom, X[:, 1], paper_gait, 2))


# ---------------------------------------------------------------------------------------------
# the paper's numbers (Sec. IV-B, V-A) and CONVENTIONS.md


def test_paper_translation_first_order(paper_geom, paper_xi0, paper_gait):
    """First-order prediction of the first cycle: Delta w = [-0.1005, 0, 0], roots back, and the hinges
    open symmetrically."""
    d = gm.area_rule(paper_geom, paper_xi0, paper_gait, 2)
    np.testing.assert_allclose(d[6:], [-0.1005, 0.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(d[:3], 0.0, atol=1e-15)
    assert d[3] == pytest.approx(-d[5], abs=1e-12) and abs(d[4]) < 1e-12


def test_paper_translation_exact_first_cycle(paper_geom, paper_xi0, paper_gait):
    """The exact first cycle moves about [-0.096, +0.034, -0.016] (O(eps^3) off the first-order line)."""
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=1, case=2)
    dw = r.poincare[1, 6:] - paper_xi0[6:]
    np.testing.assert_allclose(dw, [-0.096, 0.034, -0.016], atol=1e-3)
    np.testing.assert_allclose(r.poincare[1, :3], paper_xi0[:3], atol=1e-12)  # roots are the input: back


def test_paper_eq24_kappa(paper_geom, paper_xi0):
    """(24) at phi0, eps = 0.2 for alpha = (1, 0, 0) gives kappa = (-3.36, 3.36, 0) (CONVENTIONS.md): the
    paper's (0.34, -0.34, 0) moves the robot towards -x, by about 0.1 per cycle."""
    Hw = lie.bracket_values(paper_geom, paper_xi0, 2, ["12", "23", "31"])[6:]
    kap = np.linalg.solve(np.pi * 0.2**2 * Hw, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(kap, [-3.36, 3.36, 0.0], atol=5e-3)
    step = np.pi * 0.2**2 * Hw @ [0.338, -0.338, 0.0]
    np.testing.assert_allclose(step, [-0.1005, 0.0, 0.0], atol=1e-4)


def test_paper_first_order_hinge_equilibrium(paper_geom, paper_gait):
    """phi_.2* = [pi/3, 0, -pi/3] (the paper prints [1.05, 0, -1.05]) zeroes the first-order hinge change."""
    star = np.array([np.pi / 2, 0.0, -np.pi / 2, np.pi / 3, 0.0, -np.pi / 3, 0.0, 0.0, 0.0])
    d = gm.area_rule(paper_geom, star, paper_gait, 2)
    np.testing.assert_allclose(d[3:6], 0.0, atol=1e-13)
    np.testing.assert_allclose(star[3:6], [1.05, 0.0, -1.05], atol=5e-3)
    off = star.copy()
    off[3:6] += [0.1, -0.1, 0.05]
    assert np.max(np.abs(gm.area_rule(paper_geom, off, paper_gait, 2)[3:6])) > 1e-3


def test_h_w_bracket_matrix_full_rank(paper_geom, rng, random_state):
    """Sec. IV-A: [h12^w h23^w h31^w] has rank 3 (so (24) has a unique kappa) and depends on phi_.1 only
    (in the body frame)."""
    for _ in range(5):
        xi = random_state(paper_geom, rng, 2)
        Hw = lie.bracket_values(paper_geom, xi, 2, ["12", "23", "31"])[6:]
        sv = np.linalg.svd(Hw, compute_uv=False)
        assert sv[-1] > 1e-3 * sv[0]
        xi2 = xi.copy()
        xi2[3:6] = rng.uniform(-np.pi, np.pi, 3)
        xi2[6:8] = rng.uniform(-3, 3, 2)
        Hw2 = lie.bracket_values(paper_geom, xi2, 2, ["12", "23", "31"])[6:]
        np.testing.assert_allclose(Hw2, Hw, atol=1e-11 * sv[0])


def test_fig5_gait_double_root_at_minus_pi(paper_geom):
    """Paper's Fig. 5 gait (Case 1, kappa_12 = 0.5): near phi_i2 = -pi the first-order change of phi_i2
    vanishes quadratically (same sign on both sides: a double root, a marginal equilibrium)."""
    g = Gait.from_kappa(Kappa(k12=0.5, k23=0.0, k31=0.0), 0.1)
    base = np.array([-0.7, -1.0, -0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    deltas = np.array([0.08, 0.04, 0.02, 0.01])
    for sign in (1.0, -1.0):
        vals = []
        for dl in deltas:
            xi = base.copy()
            xi[3:6] = -np.pi + sign * dl
            vals.append(gm.area_rule(paper_geom, xi, g, 1)[3:6])
        vals = np.array(vals)
        assert np.all(vals < 0)  # same sign on both sides of -pi
        for i in range(3):
            p = np.polyfit(np.log(deltas), np.log(-vals[:, i]), 1)[0]
            assert 1.95 < p < 2.05
    at = base.copy()
    at[3:6] = -np.pi
    np.testing.assert_allclose(gm.area_rule(paper_geom, at, g, 1)[3:6], 0.0, atol=1e-14)


def test_case2_gait_returns_the_roots(paper_geom, rng, random_state):
    """In Case 2 the roots are the input: phi_.1(t) - phi_.1(0) = Gait.integral(t), and they return each cycle."""
    xi0 = random_state(paper_geom, rng, 2, min_margin=0.4)
    g = Gait(rng.normal(size=3) * 0.5, rng.normal(size=3) * 0.5, 0.1)
    r = S.simulate(paper_geom, xi0, g, cycles=3, case=2, samples_per_cycle=16)
    local = np.mod(r.t + 1e-12, g.period)
    np.testing.assert_allclose(r.xi[:, :3] - xi0[:3], g.integral(local), atol=1e-12)
    np.testing.assert_allclose(r.poincare[:, :3], np.tile(xi0[:3], (4, 1)), atol=1e-12)
    assert K.singularity_margin(paper_geom, r.xi_end[:6]) > 0
