"""The closed-form one-cycle maps (trident_cli.maps.joint_maps) against independent truths: the compiled right-hand
side of the general model (the Riccati coefficients), the general integrator (simulate.one_cycle,
simulate.simulate: cross ratios, per-cycle agreement, decoupling, long runs), Newton shooting
(stability.exact_periodic_orbit), the first-order equilibria (stability.first_order_equilibria), and
step doubling of the maps' own integration.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles import sampled_loop_margin

from trident_cli.analysis import stability as sb
from trident_cli.dynamics._kernels import rhs
from trident_cli.dynamics.general import choose_steps, one_cycle
from trident_cli.dynamics.simulate import simulate
from trident_cli.maps import joint_maps as maps
from trident_cli.model.gait import Gait, Kappa
from trident_cli.model.geometry import VERTEX_ANGLES, Geometry

PAPER = Geometry()
PAPER_GAIT = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0)
PAPER_XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
FIG5 = Gait.from_kappa(Kappa(0.5, 0.0, 0.0), 0.1, 1.0)
#: the numerics companions: a pinned fixed point from the printed start and from one moved by a few ulps
ULPS = {"as printed": 0.0, "ulps": 1e-14}


def _moved(x: np.ndarray, start: str) -> np.ndarray:
    """x moved by a few ulps (1e-14 relative, 1e-14 where an entry is 0) for the "ulps" start."""
    return x + ULPS[start] * np.maximum(np.abs(x), 1.0) * np.resize([1, -2, 3, -1, 2, -3, 0, 0, 0], x.shape)


ELLIPTIC_GEOM = Geometry(body_radius=1.0, link_length=2.0, wheel_offset=0.5)


def wrap(a):
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def general_cycle(geom, xi0, gait, case):
    """One cycle of the general integrator, its step count chosen for 1e-12 per cycle."""
    steps = choose_steps(geom, xi0, gait, case, tol=1e-12)
    return one_cycle(geom, np.ascontiguousarray(xi0, dtype=float), gait, case, steps)


def cross_ratio(z):
    return (z[0] - z[2]) * (z[1] - z[3]) / ((z[0] - z[3]) * (z[1] - z[2]))


def random_case2(rng, geom, min_margin=0.2):
    """A random gait and state whose root loop stays min_margin away from singular postures
    (checked by the brute-force sampled_loop_margin, a route independent of maps.py)."""
    for _ in range(200):
        gait = Gait(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(0.05, 0.35), rng.uniform(0.5, 2.0))
        xi0 = np.concatenate([rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 1)])
        if sampled_loop_margin(geom, xi0, gait, samples=181)[0] > min_margin:
            return gait, xi0
    raise RuntimeError("no regular loop found")  # pragma: no cover


# ---------------------------------------------------------------------------------------------
# the derivation: phidot = a + b cos phi + c sin phi with the coefficients of maps.py (M1), (M2)


def test_hinge_and_root_coefficients_match_the_general_right_hand_side(rng):
    """(M1) for the Case-2 hinges, (M2) and (M1) for the Case-1 roots and hinges, against _kernels.rhs."""
    from trident_cli.maps import _case1, _posture

    beta = np.stack([np.cos(VERTEX_ANGLES), np.sin(VERTEX_ANGLES)])
    for geom in (PAPER, ELLIPTIC_GEOM, Geometry(0.8, 1.5, 0.6)):
        rb, L, d = geom.body_radius, geom.link_length, geom.wheel_offset
        for _ in range(5):
            xi = rng.uniform(-np.pi, np.pi, 9)
            u = rng.uniform(-1, 1, 3)
            out = np.empty(9)
            rhs(xi, u, 2, 2, rb, L, d, VERTEX_ANGLES, out, np.empty((4, 3, 2)))
            tw, cp, sp, cf, sf = (np.empty(3) for _ in range(5))
            coef = np.empty(9)
            _posture.twist_case2(xi[:3], u, rb, d, beta, tw, cp, sp, cf, sf)
            _posture.hinge_abc(u, tw, cp, sp, sf, rb, L, d, coef)
            a, b, c = coef.reshape(3, 3).T
            np.testing.assert_allclose(a + b * np.cos(xi[3:6]) + c * np.sin(xi[3:6]), out[3:6], atol=1e-12)
            # Case 1: the compiled Case-1 right-hand side of maps (24 states: root and hinge matrices)
            out1 = np.empty(9)
            rhs(xi, u, 1, 2, rb, L, d, VERTEX_ANGLES, out1, np.empty((4, 3, 2)))
            # the base velocity u of _kernels.rhs is world-frame at heading xi[8]; _case1_rhs builds u from
            # the gait: pick the gait and time that give this u and heading (eps = 1, omega = 1, t = 0: u = K2)
            K2 = u
            v0 = np.stack([np.sin(xi[:3] / 2), np.cos(xi[:3] / 2)], axis=1)
            y = np.tile(np.eye(2).ravel(), 6)
            dy = np.empty(24)
            _case1._case1_rhs(0.0, y, np.zeros(3), K2, 1.0, 1.0, xi[8], rb, L, d, beta, v0, dy)
            for i in range(3):
                X_root = dy[8 * i : 8 * i + 4].reshape(2, 2)
                X_hinge = dy[8 * i + 4 : 8 * i + 8].reshape(2, 2)
                for X, phi, rate in ((X_root, xi[i], out1[i]), (X_hinge, xi[3 + i], out1[3 + i])):
                    # the Riccati vector field of X at z = tan(phi/2) is (1 + z^2)/2 phidot
                    z = np.tan(phi / 2)
                    zdot = X[0, 1] + (X[0, 0] - X[1, 1]) * z - X[1, 0] * z * z
                    assert zdot == pytest.approx((1 + z * z) / 2 * rate, rel=1e-11, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Mobius structure on the general integrator


@pytest.mark.parametrize("case,joint", [(2, 3), (2, 5), (1, 0), (1, 4)])
def test_cross_ratio_is_preserved_by_the_general_integrator(case, joint, rng):
    """Four starts of one joint, everything else fixed: tan(phi/2)'s cross ratio survives one cycle."""
    geom = Geometry(0.9, 1.7, 0.6)
    gait = Gait([0.3, -0.5, 0.2], [0.4, 0.1, -0.3], 0.25, 1.0)
    xi = np.array([1.2, 0.1, -1.0, 0.3, -0.2, 0.5, 0.0, 0.0, 0.4])
    starts = np.array([-2.0, -0.4, 0.9, 2.5])
    z0, z1 = [], []
    for s in starts:
        x = xi.copy()
        x[joint] = s
        x1 = general_cycle(geom, x, gait, case)
        z0.append(np.tan(s / 2))
        z1.append(np.tan(x1[joint] / 2))
    assert cross_ratio(np.array(z1)) == pytest.approx(cross_ratio(np.array(z0)), rel=1e-10)


def test_multipliers_are_reciprocal_and_matrices_unimodular(rng):
    for _ in range(6):
        gait, xi0 = random_case2(rng, PAPER)
        an = maps.gait_maps(PAPER, xi0, gait)
        for m in an.branch_maps:
            assert np.linalg.det(m.matrix) == pytest.approx(1.0, abs=1e-13)
            if m.cls == "hyperbolic":
                assert m.multipliers[0] * m.multipliers[1] == pytest.approx(1.0, abs=1e-12)
                assert abs(m.multipliers[0]) < 1 < abs(m.multipliers[1])
                # each fixed point is fixed by the map
                np.testing.assert_allclose(wrap(m.apply(m.fixed_points) - m.fixed_points), 0, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# agreement with the general integrator, per cycle


@pytest.mark.parametrize(
    "geom",
    [PAPER, ELLIPTIC_GEOM, Geometry(0.8, 1.5, 0.6), Geometry(1.3, 1.1, 1.1)],
    ids=["paper", "L2_d05", "odd", "d_eq_L"],
)
def test_case2_maps_agree_with_the_general_integrator_per_cycle(geom, rng):
    for _ in range(3):
        gait, xi0 = random_case2(rng, geom)
        an = maps.gait_maps(geom, xi0, gait)
        assert an.status == "ok"
        x1 = general_cycle(geom, xi0, gait, 2)
        hinge = np.array([m.apply(xi0[3 + i]) for i, m in enumerate(an.branch_maps)])
        np.testing.assert_allclose(wrap(hinge - x1[3:6]), 0, atol=1e-10)
        np.testing.assert_allclose(xi0[6:] + an.displacement_per_cycle, x1[6:], atol=1e-10)
        # the SE(2) element composes with the start pose to the same end pose
        c, s = np.cos(xi0[8]), np.sin(xi0[8])
        W = np.array([[c, -s, xi0[6]], [s, c, xi0[7]], [0, 0, 1]]) @ an.pose_step
        np.testing.assert_allclose(W[:2, 2], x1[6:8], atol=1e-10)


def test_case1_maps_agree_with_the_general_integrator_per_cycle(rng):
    for geom in (PAPER, ELLIPTIC_GEOM, Geometry(0.8, 1.5, 0.6)):
        for _ in range(2):
            gait = Gait(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(0.05, 0.35), rng.uniform(0.5, 2))
            xi0 = np.concatenate([rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 3)])
            an = maps.gait_maps(geom, xi0, gait, case=1)
            x1 = general_cycle(geom, xi0, gait, 1)
            np.testing.assert_allclose(an.shape_change_per_cycle, x1[:6] - xi0[:6], atol=1e-10)
            np.testing.assert_allclose(x1[6:], xi0[6:], atol=1e-12)  # the pose returns (reported as 0)
            roots = np.array([m.apply(xi0[i]) for i, m in enumerate(an.root_maps)])
            hinges = np.array([m.apply(xi0[3 + i]) for i, m in enumerate(an.branch_maps)])
            np.testing.assert_allclose(wrap(np.r_[roots, hinges] - x1[:6]), 0, atol=1e-10)


def test_step_doubling_of_the_maps_own_integration(rng):
    """The matrices and pose at the chosen step count against 256 steps (twice the ladder's top rung / 2)."""
    from trident_cli.maps import _case2

    for geom in (PAPER, ELLIPTIC_GEOM):
        for _ in range(4):
            gait, xi0 = random_case2(rng, geom)
            an = maps.gait_maps(geom, xi0, gait)
            n = 256
            Ys, poses = np.empty((n + 1, 3, 2, 2)), np.empty((n + 1, 3))
            _case2.case2_integrate(maps.case2_par(geom, xi0, gait, 1e-3), n, Ys, poses, np.empty((3, n * 6)))
            for i, m in enumerate(an.branch_maps):
                np.testing.assert_allclose(m.matrix, Ys[n, i], atol=1e-13 * max(1, np.abs(Ys[n, i]).max()))
            np.testing.assert_allclose(an.pose_step[:2, 2], poses[n, :2], atol=1e-13)
            assert an.error_estimate <= maps.CYCLE_TOL


def test_decoupling_other_branches_and_pose_unaffected():
    """Moving one hinge's start moves nothing else after a cycle (general integrator), in Case 2."""
    geom = Geometry(0.9, 1.7, 0.6)
    gait = Gait([0.3, -0.5, 0.2], [0.4, 0.1, -0.3], 0.25, 1.0)
    xi = np.array([1.2, 0.1, -1.0, 0.3, -0.2, 0.5, 0.0, 0.0, 0.4])
    base = general_cycle(geom, xi, gait, 2)
    for j in (3, 4, 5):
        x = xi.copy()
        x[j] += 1.3
        x1 = general_cycle(geom, x, gait, 2)
        others = [q for q in range(9) if q != j]
        np.testing.assert_allclose(x1[others], base[others], atol=1e-11)


# ---------------------------------------------------------------------------------------------
# the paper's gaits


@pytest.mark.numerics
@pytest.mark.parametrize("start", list(ULPS))
def test_fig5_folded_hinge_is_an_exact_fixed_point_with_multipliers_near_one(start):
    xi0 = _moved(np.array([0.1, 0.2, -0.3, 2.0, 0.5, -1.5, 0.0, 0.0, 0.0]), start)
    an = maps.gait_maps(PAPER, xi0, FIG5, case=1)
    mu_at_pi, other = [], []
    for m in an.branch_maps:
        assert m.cls == "hyperbolic"
        k = int(np.argmin(np.abs(np.abs(m.fixed_points) - np.pi)))
        assert abs(abs(m.fixed_points[k]) - np.pi) < 1e-12  # z = infinity, exact (L = 2d)
        assert abs(m.matrix[1, 0]) < 1e-13  # affine in z
        mu_at_pi.append(m.multipliers[k])
        other.append(m.fixed_points[1 - k])
    # independent model's numbers (issue 9): 0.99955, 1.00109, 0.99975; second points 3.116, -3.071, 3.124
    np.testing.assert_allclose(mu_at_pi, [0.99955, 1.00109, 0.99975], atol=2e-5)
    np.testing.assert_allclose(other, [3.116, -3.071, 3.124], atol=2e-3)
    # the roots' maps are state-independent: the same from another root start
    an2 = maps.gait_maps(PAPER, xi0 + np.r_[0.0, 0.0, 0.0, 0.4, -0.3, 0.2, 0, 0, 0], FIG5, case=1)
    for m1, m2 in zip(an.root_maps, an2.root_maps):
        np.testing.assert_allclose(m1.matrix, m2.matrix, atol=1e-15)
        assert m1.cls == "elliptic"


@pytest.mark.numerics
@pytest.mark.parametrize("start", list(ULPS))
def test_paper_gait_attracting_orbit_equals_newton_and_other_points_are_pi(start):
    xi0 = _moved(PAPER_XI0, start)
    an = maps.gait_maps(PAPER, xi0, PAPER_GAIT)
    newton = sb.exact_periodic_orbit(PAPER, xi0[:3], PAPER_GAIT, np.array([np.pi / 3, 0.0, -np.pi / 3]))
    assert newton.converged
    att = an.attracting_cycle
    assert att is not None and att.stable
    np.testing.assert_allclose(att.hinge, newton.hinge, atol=1e-9)
    np.testing.assert_allclose(np.sort(att.multipliers), np.sort(newton.multipliers.real), atol=1e-9)
    np.testing.assert_allclose(att.hinge, [1.0272, 0.2820, -1.0122], atol=1e-4)
    np.testing.assert_allclose(np.abs(att.multipliers), [0.8948, 0.9070, 0.9407], atol=1e-4)
    for m in an.branch_maps:
        assert m.cls == "hyperbolic" and abs(abs(m.fixed_points[1]) - np.pi) < 1e-12
    assert len(an.exact_cycles) == 8 and sum(c.stable for c in an.exact_cycles) == 1
    # every orbit is a fixed point of the general integrator's hinge map
    for c in an.exact_cycles:
        x = np.r_[xi0[:3], c.hinge, 0.0, 0.0, 0.0]
        np.testing.assert_allclose(wrap(general_cycle(PAPER, x, PAPER_GAIT, 2)[3:6] - c.hinge), 0, atol=1e-10)
    np.testing.assert_allclose(an.displacement_per_cycle, newton.displacement_per_cycle, atol=1e-10)
    assert an.margin_min == pytest.approx(sampled_loop_margin(PAPER, xi0, PAPER_GAIT)[0], rel=1e-5)
    d = an.as_dict()
    assert set(d["exact_cycles"][0]) >= {"hinge", "multipliers", "multipliers_abs", "stable"}
    assert set(d["branch_maps"][0]) >= {"class", "fixed_points", "multipliers", "rotation_number"}


def test_long_simulation_converges_to_the_attractor_at_the_reported_rate():
    res = simulate(PAPER, PAPER_XI0, PAPER_GAIT, 80, 2, samples_per_cycle=1, route="general")
    an = maps.gait_maps(PAPER, PAPER_XI0, PAPER_GAIT)
    dev = np.abs(wrap(res.poincare[:, 3:6] - an.attracting_cycle.hinge))
    assert np.all(dev[-1] < 1e-2 * dev[0] + 1e-12)
    rate = dev[-1] / dev[-2]
    np.testing.assert_allclose(rate, an.attracting_cycle.multipliers, rtol=1e-3)
    assert an.converge_cycles == int(np.ceil(np.log(1e-6) / np.log(max(an.attracting_cycle.multipliers))))


# ---------------------------------------------------------------------------------------------
# elliptic maps and rotation numbers


def _first_elliptic(rng, min_rotation=0.0):
    for _ in range(100):
        gait, xi0 = random_case2(rng, ELLIPTIC_GEOM, 0.3)
        an = maps.gait_maps(ELLIPTIC_GEOM, xi0, gait)
        for i, m in enumerate(an.branch_maps):
            if m.cls == "elliptic" and abs(m.rotation_number) > min_rotation:
                return gait, xi0, an, i
    raise RuntimeError("no elliptic map found")  # pragma: no cover


def test_elliptic_hinge_on_L_neq_2d_has_the_rotation_number_of_a_long_run(rng):
    gait, xi0, an, i = _first_elliptic(rng)
    m = an.branch_maps[i]
    assert abs(m.trace) < 2 and m.fixed_points.size == 0 and an.attracting_cycle is None
    assert not any(True for _ in an.exact_cycles)
    K = 150
    res = simulate(ELLIPTIC_GEOM, xi0, gait, K, 2, samples_per_cycle=16, route="general")
    lifted = np.unwrap(res.xi[:, 3 + i])
    rho_sim = (lifted[-1] - lifted[0]) / (2 * np.pi * K)
    # a circle map's lift obeys |F^K(x) - x - K rho| < 1 turn
    assert abs(rho_sim - m.rotation_number) < 1.0 / K
    # and the closed form predicts the run exactly, cycle by cycle, for many cycles
    np.testing.assert_allclose(wrap(m.apply(xi0[3 + i], K) - res.poincare[-1, 3 + i]), 0, atol=1e-8)


# ---------------------------------------------------------------------------------------------
# first order in closed form


def test_first_order_increment_is_a_degree_one_trigonometric_polynomial(rng):
    for geom in (PAPER, ELLIPTIC_GEOM):
        gait, xi0 = random_case2(rng, geom)
        an = maps.gait_maps(geom, xi0, gait)
        delta = sb.hinge_increment_function(geom, xi0[:3], gait, 2)
        grid = np.linspace(-np.pi, np.pi, 13)
        vals = np.array(delta([grid, grid, grid]), dtype=float)
        A, B, C = an.first_order.coefficients.T
        pred = A[:, None] + B[:, None] * np.cos(grid) + C[:, None] * np.sin(grid)
        np.testing.assert_allclose(pred, vals, atol=1e-12 * max(1, np.abs(vals).max()))


def test_first_order_nearest_stable_matches_stability(rng):
    eqs = sb.first_order_equilibria(PAPER, PAPER_XI0[:3], PAPER_GAIT, 2)
    an = maps.gait_maps(PAPER, PAPER_XI0, PAPER_GAIT)
    near = sb.nearest_stable(eqs, an.attracting_cycle.hinge)
    np.testing.assert_allclose(an.first_order.nearest_stable, near.hinge, atol=1e-10)
    assert an.first_order.spectral_radius == pytest.approx(near.spectral_radius, rel=1e-10)


# ---------------------------------------------------------------------------------------------
# batch


def _batch_points(rng, P):
    geoms = [PAPER, ELLIPTIC_GEOM, Geometry(0.8, 1.5, 0.6)]
    pts = []
    for p in range(P):
        g = geoms[p % 3]
        gait, xi0 = random_case2(rng, g, 0.05)
        pts.append((g, gait, xi0))
    pts.append((PAPER, PAPER_GAIT, PAPER_XI0))
    return pts


def _run_batch(pts, case):
    def arr(f):
        return np.array([f(g, gait, x) for g, gait, x in pts])

    return maps.analyze_batch(
        arr(lambda g, *_: g.body_radius),
        arr(lambda g, *_: g.link_length),
        arr(lambda g, *_: g.wheel_offset),
        arr(lambda g, gait, x: x),
        arr(lambda g, gait, x: gait.K1),
        arr(lambda g, gait, x: gait.K2),
        arr(lambda g, gait, x: gait.epsilon),
        arr(lambda g, gait, x: gait.omega),
        case=case,
    )


def test_batch_case2_matches_analyze_gait_and_first_order_equilibria(rng):
    pts = _batch_points(rng, 11)
    b = _run_batch(pts, 2)
    assert len(b) == len(pts) and np.all(b.status == 0)
    for p, (g, gait, x) in enumerate(pts):
        an = maps.gait_maps(g, x, gait)
        assert [maps.CLASS_NAMES[c] for c in b.branch_class[p]] == [m.cls for m in an.branch_maps]
        np.testing.assert_allclose(b.displacement_per_cycle[p], an.displacement_per_cycle, atol=1e-14)
        assert b.margin_min[p] == pytest.approx(an.margin_min, rel=1e-12)
        assert b.stable[p] == (an.attracting_cycle is not None)
        if an.attracting_cycle is not None:
            np.testing.assert_allclose(b.hinge_fixed_point[p], an.attracting_cycle.hinge, atol=1e-14)
            np.testing.assert_allclose(b.multipliers_abs[p], np.abs(an.attracting_cycle.multipliers), atol=1e-14)
            assert b.converge_cycles[p] == an.converge_cycles
            # the fold: the same numbers from the batch kernel and the single-gait call
            np.testing.assert_allclose(b.fold_distance[p], an.fold_distance, atol=1e-14)
            np.testing.assert_allclose(b.fold_distance_min[p], an.fold_distance_min, atol=1e-14)
            np.testing.assert_allclose(an.fold_distance, np.pi - np.abs(an.attracting_cycle.hinge), atol=1e-14)
            assert np.all(b.folded[p] == an.folded) and b.unfolded_stable[p] == an.unfolded_stable
        else:
            assert np.all(np.isnan(b.hinge_fixed_point[p])) and b.converge_cycles[p] == -1
        eqs = sb.first_order_equilibria(g, x[:3], gait, 2)
        near = sb.nearest_stable(eqs, an.attracting_cycle.hinge if an.attracting_cycle is not None else x[3:6])
        if near is None:
            assert np.isnan(b.first_order_rho[p])
        else:
            np.testing.assert_allclose(wrap(b.first_order_hinge[p] - near.hinge), 0, atol=1e-9)
            assert b.first_order_rho[p] == pytest.approx(near.spectral_radius, rel=1e-9)


def test_batch_case1_matches_analyze_gait(rng):
    pts = [(PAPER, FIG5, np.array([0.1, 0.2, -0.3, 2.0, 0.5, -1.5, 0.0, 0.0, 0.0]))]
    for _ in range(4):
        pts.append(
            (ELLIPTIC_GEOM, Gait(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), 0.2, 1.0), rng.uniform(-np.pi, np.pi, 9))
        )
    b = _run_batch(pts, 1)
    for p, (g, gait, x) in enumerate(pts):
        an = maps.gait_maps(g, x, gait, case=1)
        np.testing.assert_allclose(b.shape_change_per_cycle[p], an.shape_change_per_cycle, atol=1e-14)
        assert [maps.CLASS_NAMES[c] for c in b.root_class[p]] == [m.cls for m in an.root_maps]
        np.testing.assert_allclose(b.root_rotation_number[p], [m.rotation_number for m in an.root_maps], atol=1e-14)
        np.testing.assert_allclose(b.fold_distance[p], an.fold_distance, atol=1e-14)
        assert np.all(b.folded[p] == an.folded) and np.all(np.isnan(b.fold_distance_min[p]))
    # Fig. 5: attractors -pi, -3.071, -pi: fold distances 0, 0.07, 0, all inside the paper robot's margin
    # asin(0.2) (links a tenth of their length wide); with a margin of 0.05 rad the middle one is unfolded
    hinge_attr = [m.attractor for m in maps.gait_maps(PAPER, pts[0][2], FIG5, case=1).branch_maps]
    np.testing.assert_allclose(b.fold_distance[0], np.pi - np.abs(hinge_attr), atol=1e-14)
    assert b.fold_distance[0, 1] == pytest.approx(np.pi - 3.071, abs=5e-4) and b.fold_margin[0] == np.arcsin(0.2)
    assert np.all(b.folded[0])
    narrow = maps.analyze_batch(
        *(np.array([v]) for v in (1.0, 2.0, 1.0)),
        pts[0][2][None],
        FIG5.K1[None],
        FIG5.K2[None],
        np.array([FIG5.epsilon]),
        np.array([FIG5.omega]),
        case=1,
        fold_margin=0.05,
    )
    assert np.all(narrow.folded[0] == [True, False, True])


def _singular_roots(geom):
    """Roots phi_.1 with phi_11, phi_21 fixed and phi_31 where the proximal determinant changes sign
    (kinematics.proximal_block, bisection): a singular posture."""
    from trident_cli.model.kinematics import proximal_block

    def det(p3):
        return np.linalg.det(proximal_block(geom, np.array([0.3, -0.4, p3, 0, 0, 0])))

    grid = np.linspace(-np.pi, np.pi, 721)
    vals = np.array([det(p) for p in grid])
    k = int(np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0])
    a, b = grid[k], grid[k + 1]
    for _ in range(60):
        m = 0.5 * (a + b)
        a, b = (a, m) if np.sign(det(m)) != np.sign(det(a)) else (m, b)
    return np.array([0.3, -0.4, 0.5 * (a + b)])


def test_batch_status_codes_singular_and_invalid():
    geom = PAPER
    # a loop through a singular posture: phi_.1(T/4) = phi_.1(0) + eps (K2 - K1) = the singular roots
    gait = Gait([0.2, -0.1, 0.3], [0.1, 0.4, -0.2], 0.3, 1.0)
    xi_sing = np.zeros(9)
    xi_sing[:3] = _singular_roots(geom) - gait.epsilon * (gait.K2 - gait.K1)
    assert sampled_loop_margin(geom, xi_sing, gait)[0] <= 1e-3
    pts = [(geom, gait, xi_sing), (geom, PAPER_GAIT, PAPER_XI0)]
    b = _run_batch(pts, 2)
    assert list(b.status) == [1, 0]
    assert b.margin_min[0] <= 1e-3 and np.all(np.isnan(b.hinge_fixed_point[0]))
    an = maps.gait_maps(geom, xi_sing, gait)
    assert an.status == "singular" and an.exact_cycles == []
    bad = maps.analyze_batch([1.0], [2.0], [1.0], [PAPER_XI0], [[np.nan, 0, 0]], [[0, 0, 0]], [0.1], [1.0])
    assert list(bad.status) == [2]


def test_n_not_two_is_unavailable():
    with pytest.raises(maps.MapsUnavailable, match="two links per branch"):
        maps.gait_maps(Geometry(links_per_branch=3), np.zeros(12), PAPER_GAIT)


# ---------------------------------------------------------------------------------------------
# closed-form simulation


def test_closed_form_run_matches_simulate_per_cycle_and_over_the_run():
    from trident_cli.dynamics.closed_form import simulate_closed

    r = simulate_closed(PAPER, PAPER_XI0, PAPER_GAIT, 200, samples_per_cycle=1)
    assert r.status == "ok" and r.cycles == 200 and r.poincare.shape == (201, 9)
    # per cycle: each Poincare sample is one general-integrator cycle from the previous one
    for kk in (0, 1, 57, 199):
        np.testing.assert_allclose(general_cycle(PAPER, r.poincare[kk], PAPER_GAIT, 2), r.poincare[kk + 1], atol=1e-10)
    s = simulate(PAPER, PAPER_XI0, PAPER_GAIT, 200, 2, samples_per_cycle=1, route="general")
    np.testing.assert_allclose(r.poincare, s.poincare, atol=1e-9)  # the orbit attracts: errors do not grow
    np.testing.assert_allclose(r.xi_end, s.xi_end, atol=1e-9)


def test_closed_form_trajectory_samples_match_simulate_at_common_times():
    from trident_cli.dynamics.closed_form import simulate_closed

    geom = Geometry(0.9, 1.7, 0.6)
    gait = Gait([0.3, -0.5, 0.2], [0.4, 0.1, -0.3], 0.25, 1.3)
    xi = np.array([1.2, 0.1, -1.0, 0.3, -0.2, 0.5, 0.4, -0.2, 0.4])
    r = simulate_closed(geom, xi, gait, 6, samples_per_cycle=8, t0=0.5)
    s = simulate(geom, xi, gait, 6, 2, samples_per_cycle=8, t0=0.5, cycle_tol=1e-12, route="general")
    rt, st = np.round(r.t, 10), np.round(s.t, 10)
    common = np.intersect1d(rt, st)
    assert common.size >= 20
    i, j = np.searchsorted(rt, common), np.searchsorted(st, common)
    np.testing.assert_allclose(r.xi[i], s.xi[j], atol=1e-9)
    np.testing.assert_allclose(r.u[i], s.u[j], atol=1e-14)


def test_closed_form_hinge_angles_are_continuous_through_full_turns(rng):
    """An elliptic hinge keeps turning: the closed form's lifted angle equals the general integrator's."""
    from trident_cli.dynamics.closed_form import simulate_closed

    gait, xi0, an, i = _first_elliptic(rng, 0.02)
    K = int(np.ceil(1.5 / abs(an.branch_maps[i].rotation_number)))
    r = simulate_closed(ELLIPTIC_GEOM, xi0, gait, K, samples_per_cycle=1)
    s = simulate(ELLIPTIC_GEOM, xi0, gait, K, 2, samples_per_cycle=1, cycle_tol=1e-12, route="general")
    assert abs(r.poincare[-1, 3 + i] - r.poincare[0, 3 + i]) > 2 * np.pi  # it did turn
    np.testing.assert_allclose(r.poincare, s.poincare, atol=1e-8)


def test_closed_form_singular_loop_stops_at_the_first_hit_like_simulate():
    from trident_cli.dynamics.closed_form import simulate_closed

    gait = Gait([0.2, -0.1, 0.3], [0.1, 0.4, -0.2], 0.3, 1.0)
    xi0 = np.zeros(9)
    xi0[:3] = _singular_roots(PAPER) - gait.epsilon * (gait.K2 - gait.K1)
    xi0[3:6] = [0.2, -0.3, 0.1]
    r = simulate_closed(PAPER, xi0, gait, 10, samples_per_cycle=16)
    s = simulate(PAPER, xi0, gait, 10, 2, route="general")
    assert r.status == s.status == "singular" and r.cycles == s.cycles == 0
    assert r.t_end == pytest.approx(s.t_end, abs=1e-9)
    np.testing.assert_allclose(r.xi_end, s.xi_end, atol=1e-7)
    assert r.t[-1] == r.t_end and np.all(np.diff(r.t) > 0)


def test_case1_root_maps_rotation_number_against_a_long_run(rng):
    """Case 1 roots: state-independent maps, generically elliptic; their rotation number is the roots'
    mean drift in turns per cycle (|lift_K - K rho| < 1 turn), and their K-th power predicts the run."""
    geom = ELLIPTIC_GEOM
    for _ in range(40):
        gait = Gait(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), 0.3, 1.0)
        xi0 = np.concatenate([rng.uniform(-np.pi, np.pi, 6), [0.0, 0.0, rng.uniform(-np.pi, np.pi)]])
        an = maps.gait_maps(geom, xi0, gait, case=1)
        ell = [i for i, m in enumerate(an.root_maps) if m.cls == "elliptic" and abs(m.rotation_number) > 0.03]
        if ell:
            break
    i = ell[0]
    m = an.root_maps[i]
    K = 120
    res = simulate(geom, xi0, gait, K, 1, samples_per_cycle=1, cycle_tol=1e-12)
    drift = (res.poincare[-1, i] - res.poincare[0, i]) / (2 * np.pi * K)
    assert abs(drift - m.rotation_number) < 1.0 / K
    np.testing.assert_allclose(wrap(m.apply(xi0[i], K) - res.poincare[-1, i]), 0, atol=1e-8)
    for mm in an.root_maps + an.branch_maps:
        if mm.cls in ("hyperbolic", "parabolic"):
            assert mm.rotation_number == pytest.approx(round(mm.rotation_number), abs=1e-12)


def test_loop_margin_against_a_dense_scan(rng):
    """The refined loop minimum is at most a dense scan's smallest sample (both are samples of the same
    function: ours refined) and within the scan's resolution of it."""
    for geom in (PAPER, ELLIPTIC_GEOM):
        for _ in range(4):
            gait, xi0 = random_case2(rng, geom, 0.05)
            an = maps.gait_maps(geom, xi0, gait)
            scan = sampled_loop_margin(geom, xi0, gait, samples=4001)[0]
            assert scan - 1e-6 * max(1.0, scan) <= an.margin_min <= scan + 1e-12


@pytest.mark.parametrize("geom", [ELLIPTIC_GEOM, Geometry(0.8, 1.5, 0.6)], ids=["L2_d05", "odd"])
def test_closed_form_lifted_angles_per_cycle_on_random_gaits(geom, rng):
    """Each Poincare sample, angles not wrapped, is one general-integrator cycle from the previous one:
    the lift (wrapped increment + the arc's integer turns) is right for every start it meets."""
    from trident_cli.dynamics.closed_form import simulate_closed

    for _ in range(3):
        gait, xi0 = random_case2(rng, geom)
        r = simulate_closed(geom, xi0, gait, 40, samples_per_cycle=1)
        for kk in (0, 13, 39):
            np.testing.assert_allclose(general_cycle(geom, r.poincare[kk], gait, 2), r.poincare[kk + 1], atol=1e-10)


# ---------------------------------------------------------------------------------------------
# the fold: fold_distance, its least value along the cycle, and the physical criterion


def test_collision_angle_is_where_a_wheel_touches_the_other_link():
    """geometry.collision_angle against the robot's own placement of links and wheels (body_points): at the
    fold angle alpha the nearer wheel is exactly w from the other link's axis, and further out it is clear."""
    from trident_cli.model.geometry import body_points, collision_angle

    def clearance(geom, delta):
        """Least distance of a wheel of one link from the other link's axis, branch 2 folded by delta."""
        pts = body_points(geom, np.array([0.0, 0.0, 0.0, 0.0, np.pi - delta, 0.0]))
        j0, j1, j2 = pts["joints"][1]
        w1, w2 = pts["wheels"][1]

        def dist(p, a, b):  # point to segment
            t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            return np.linalg.norm(p - (a + t * (b - a)))

        return min(dist(w2, j0, j1), dist(w1, j1, j2))

    for L, d, w in [(2.0, 1.0, 0.2), (2.2, 1.0, 0.1), (1.95, 1.0, 0.3), (3.0, 0.8, 0.25)]:
        geom = Geometry(1.0, L, d, 2, w)
        a = geom.fold_margin
        assert a == collision_angle(w, L, d) and 0 < a < np.pi / 2
        assert clearance(geom, a) == pytest.approx(w, rel=1e-12)
        assert clearance(geom, a * 1.01) > w > clearance(geom, a * 0.99)
    assert Geometry().width == 0.2 and Geometry().fold_margin == pytest.approx(np.arcsin(0.2), abs=1e-15)
    assert collision_angle(0.0, 2.0, 1.0) == 0.0 and collision_angle(0.5, 1.1, 1.1) == np.pi / 2
    with pytest.raises(ValueError, match="link_width"):
        Geometry(link_length=2.0, link_width=2.5)


def _kernel_steps(geom, gait, xi0, n):
    """The step-end fundamental matrices of the three hinges (n+1, 3, 2, 2) from the compiled integrator."""
    from trident_cli.maps import _case2, _layout

    s = _layout.GL_B.shape[0]
    Ys, pose = np.empty((n + 1, 3, 2, 2)), np.empty((n + 1, 3))
    nodes = np.empty((3, n * s))
    _case2.case2_integrate(maps.case2_par(geom, xi0, gait, 1e-3), n, Ys, pose, nodes)
    return Ys


def test_fold_functions_numpy_and_compiled_twins_agree(rng):
    """maps.fold_distance_along / fold_min_periodic (numpy, for routes without compilation) and the kernels'
    fold_min_along / fold_min_periodic give the same numbers: on the propagators of random gaits and on
    synthetic periodic samples with crossings of the fold and wraps at phi = 0."""
    from trident_cli.maps import _fold, _layout

    for _ in range(6):
        gait = Gait(rng.uniform(-0.8, 0.8, 3), rng.uniform(-0.8, 0.8, 3), 0.2, 1.0)
        geom = Geometry(1.0, rng.uniform(1.8, 2.4), 1.0)
        Ys = _kernel_steps(geom, gait, PAPER_XI0, 24)
        for b in range(3):
            for phi in rng.uniform(-np.pi, np.pi, 4):
                assert maps.fold_distance_along(Ys[:, b], phi) == pytest.approx(
                    _fold.fold_min_along(Ys, b, phi), abs=1e-14
                )
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    for c, a in [(0.3, 0.2), (np.pi - 0.1, 0.3), (np.pi, 0.05), (0.1, 3.0), (2.0, 1.5)]:
        s = wrap(c + a * np.sin(t) - np.pi)
        assert maps.fold_min_periodic(s) == pytest.approx(_fold.fold_min_periodic(s), abs=1e-15)
    assert maps.FOLD_STEPS == _layout.FOLD_STEPS == _layout.STEP_LADDER[_layout.FOLD_RUNG]
    np.testing.assert_allclose(
        maps.fold_distance([np.pi, -np.pi, 0.0, 3.0, -7.0]),
        [0.0, 0.0, np.pi, np.pi - 3.0, np.pi - abs(wrap(-7.0))],
        atol=1e-15,
    )


@pytest.mark.parametrize("L", [1.8, 2.05, 2.2])
def test_fold_distance_min_against_a_dense_integration(L):
    """The least fold distance along the attracting cycle, from the accepted integration's step ends (often
    only 12 per cycle; at least FOLD_STEPS = 96 are sampled) refined by a parabola, against 4,000 samples of an adaptive DOP853 run of the general
    model (simulate_input) from the attracting orbit: within 2e-5 rad (measured: 1.8e-3 at worst from 12 steps)."""
    from trident_cli.dynamics.general import simulate_input

    geom = Geometry(1.0, L, 1.0)
    kappas = [(0.338, -0.338, 0.0), (0.2, 0.3, -0.3), (-0.1, 0.4, 0.2), (0.3, 0.1, 0.35)]
    checked = 0
    for kap in kappas:
        gait = Gait.from_kappa(Kappa(*kap), 0.2, 1.0)
        a = maps.gait_maps(geom, PAPER_XI0, gait)
        if a.attracting_cycle is None:
            continue
        x = PAPER_XI0.copy()
        x[3:6] = a.attracting_cycle.hinge
        r = simulate_input(
            geom, x, gait.input, (0.0, gait.period), 2, t_eval=np.linspace(0, gait.period, 4001), rtol=1e-12, atol=1e-13
        )
        dense = np.min(np.pi - np.abs(wrap(r.xi[:, 3:6])), axis=0)
        np.testing.assert_allclose(a.fold_distance_min, dense, atol=2e-5)
        np.testing.assert_allclose(a.attracting_cycle.fold_distance_min, a.fold_distance_min, atol=0)
        assert np.all(a.fold_distance_min <= a.fold_distance)
        checked += 1
    assert checked >= 2


def _kappa_sample(n):
    from trident_cli.model.gait import canonical_K
    from trident_cli.sweep import fibonacci_sphere

    return canonical_K(fibonacci_sphere(n) * 0.478)


def _batch_at(L, K1, K2, eps=0.1, **kw):
    P = K1.shape[0]
    return maps.analyze_batch(
        np.ones(P), np.full(P, L), np.ones(P), np.tile(PAPER_XI0, (P, 1)), K1, K2, np.full(P, eps), np.ones(P), **kw
    )


def test_the_fold_is_exact_at_L_2d_and_continuous_in_L():
    """With the wheel at mid-link (L = 2d), +-pi is an exact fixed point of every hinge map, and a folded
    attractor sits on it: fold distance 0 at the section and all along the cycle (the orbit stays at z =
    infinity).  Off L = 2d the same attractor moves off +-pi continuously, linearly in L - 2d."""
    K1, K2 = _kappa_sample(60)
    an = _batch_at(2.0, K1, K2)
    at_pi = an.stable & np.any(an.fold_distance <= 1e-6, axis=1)
    assert at_pi.sum() >= 30  # most directions fold some hinge on the paper's robot
    p = np.flatnonzero(at_pi)
    b = np.argmin(an.fold_distance[p], axis=1)
    fd = an.fold_distance[p, b]
    assert np.all(fd <= 1e-14) and np.all(an.fold_distance_min[p, b] <= 1e-14) and np.all(an.folded[p, b])
    d4, d3 = (_batch_at(2.0 + dL, K1[p], K2[p]).fold_distance[np.arange(p.size), b] for dL in (1e-4, 1e-3))
    assert np.all((d4 > 0) & (d4 < d3) & (d3 < 0.05))
    # linear in L - 2d, with a slope that grows as the attraction weakens (|mu| -> 1): measured 0.8 to 14
    brisk = an.multipliers_abs[p, b] < 0.99
    assert brisk.sum() >= 20
    np.testing.assert_allclose(d4[brisk] / d3[brisk], 0.1, atol=0.002)


#: The fold criterion before issue 15 (an attractor within this of +-pi), which the test below compares with.
OLD_FOLDED_TOL = 1e-6


def test_folded_changes_smoothly_with_link_length():
    """issue 15: with FOLDED_TOL the share of folded attractors fell from ~95 % at L = 2 to 0 at L = 2.025 (an
    equality tolerance at a fixed point that exists at L = 2d only); with the fold margin it moves by a few
    per cent per 0.025 of L over 1.95..2.2 (d = 1), while the old criterion's jump is reproduced alongside."""
    K1, K2 = _kappa_sample(300)
    Ls = np.linspace(1.95, 2.2, 11)
    share, old_share = [], []
    for L in Ls:
        an = _batch_at(L, K1, K2)
        st = an.stable
        share.append(np.sum(st & an.folded.any(1)) / st.sum())
        old_share.append(np.sum(st & (an.fold_distance <= OLD_FOLDED_TOL).any(1)) / st.sum())
        assert np.all(an.folded == (an.fold_distance_min <= an.fold_margin[:, None]))
        assert np.all(an.unfolded_stable == (st & ~an.folded.any(1)))
    share, old_share = np.array(share), np.array(old_share)
    assert np.max(np.abs(np.diff(share))) < 0.06 and np.all(share > 0.7)
    i2 = int(np.argmin(np.abs(Ls - 2.0)))
    assert old_share[i2] > 0.9 and old_share[i2 + 1] == 0.0 and old_share[i2 - 1] == 0.0


def test_analyze_json_reports_the_fold_per_branch_and_refuses_a_wide_link(tmp_path):
    """`trident analyze --json`: per branch fold_distance / fold_distance_min / folded (added keys), the margin
    from robot.link_width = asin(w / d) at L = 2d; a width beyond the link length is bad input (exit 2, one
    JSON object naming the field)."""
    import json
    import subprocess
    import sys

    text = (
        'name = "w"\n[robot]\nlink_width = {w}\n[gait]\nepsilon = 0.2\n'
        "kappa = {{ k12 = 0.338, k23 = -0.338, k31 = 0.0 }}\n"
    )
    code = "import sys; from trident_cli.cli.commands import main; sys.argv[0] = 'trident'; sys.exit(main())"

    def run(w):
        return subprocess.run(
            [sys.executable, "-c", code, "analyze", str(_write(tmp_path, text.format(w=w))), "--json"],
            capture_output=True,
            text=True,
        )

    r = run(0.3)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    m = d["exact_maps"]
    assert m["fold_margin"] == pytest.approx(np.arcsin(0.3), rel=1e-14) and m["unfolded_stable"] is True
    assert [b["fold_distance_min"] for b in d["branch_maps"]] == m["fold_distance_min"]
    assert all(b["folded"] is False and b["fold_distance_min"] <= b["fold_distance"] for b in d["branch_maps"])
    assert {"fold_distance", "fold_distance_min"} <= set(d["exact_cycles"][0])
    bad = run(2.5)
    assert bad.returncode == 2 and "link_width" in json.loads(bad.stdout)["message"]


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("case", [2, 1])
def test_a_ladder_that_runs_to_its_last_rung_keeps_that_rung(monkeypatch, case):
    """An error target no step count meets: both routes accept the ladder's last rung as it is, and agree with
    each other and with the default target's maps.  (Before: the compiled kernels swapped buffers after the last
    rung and read the coarser run under the finer step count, which in Case 2 failed the unimodularity check.)"""
    xi0 = np.array([np.pi / 2, 0, -np.pi / 2, 0.1, -0.2, 0.3, 0, 0, 0.0])
    gait = Gait([0, -0.69, 0], [0.49, 0, 0.49], 0.2, 1.0)
    default = maps.gait_maps(PAPER, xi0, gait, case)
    monkeypatch.setattr(maps, "CYCLE_TOL", 1e-300)
    runs = [maps.gait_maps(PAPER, xi0, gait, case, route=r) for r in ("numpy", "compiled")]
    for a in runs:
        assert a.status == "ok" and a.steps_per_cycle > default.steps_per_cycle
        assert a.error_estimate < 1e-12
        for m, d in zip(a.branch_maps, default.branch_maps):
            np.testing.assert_allclose(m.matrix, d.matrix, rtol=0, atol=1e-11)
    assert runs[0].steps_per_cycle == runs[1].steps_per_cycle
