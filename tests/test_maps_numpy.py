"""The numpy route of the closed-form maps (single runs, nothing compiled) against the compiled kernels
(batches, sweeps) and against the general integrator: one production route per answer, held together."""

from __future__ import annotations

import numpy as np
import pytest

from trident_cli.analysis.stability import (
    exact_periodic_orbit,
    first_order_equilibria,
    maps_periodic_orbit,
    nearest_stable,
)
from trident_cli.dynamics.closed_form import simulate_closed, simulate_span
from trident_cli.dynamics.general import simulate_input
from trident_cli.dynamics.simulate import simulate
from trident_cli.maps import _layout as mk
from trident_cli.maps import _numpy as mn
from trident_cli.maps import joint_maps as maps
from trident_cli.maps.joint_maps import loop_min_margin
from trident_cli.model.gait import Gait, lead_in
from trident_cli.model.geometry import Geometry, wrap

PAPER = Geometry()
FIG3 = Gait([0, -0.69, 0], [0.49, 0, 0.49], 0.2, 1.0)
XI_FIG3 = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0.0])
# angle-valued entries of the flat output (compared modulo 2 pi: a root at +-pi may come out on either side)
_ANGLES = (
    [mn.O_FP + i for i in range(6)]
    + [mn.O_FOR + i for i in range(6)]
    + [mn.O_FOP + i for i in range(3)]
    + [mn.O_CYC_H + i for i in range(24)]
)


def _random_case(rng, geom_lengths=True):
    xi = np.zeros(9)
    xi[:3] = np.array([np.pi / 2, 0, -np.pi / 2]) + 0.3 * rng.standard_normal(3)
    xi[3:6] = rng.uniform(-3, 3, 3)
    xi[6:] = rng.uniform(-2, 2, 3)
    L = rng.uniform(1.5, 3.0) if geom_lengths else 2.0
    geom = Geometry(body_radius=rng.uniform(0.7, 1.3), link_length=L, wheel_offset=rng.uniform(0.4, 0.9) * L)
    gait = Gait(
        0.7 * rng.standard_normal(3), 0.7 * rng.standard_normal(3), rng.uniform(0.05, 0.3), rng.uniform(0.5, 2.0)
    )
    return geom, xi, gait


def test_the_layout_and_the_method_constants_are_the_kernels():
    for name in [n for n in dir(mn) if n.startswith(("O_", "P_", "ST_", "CLS_", "SCAL_"))] + [
        "N_OUT",
        "N_PAR",
        "N_SCAL",
        "MAX_STEPS",
        "UNRESOLVED_ERR",
        "UNRESOLVED_DET",
        "GL_STAGES",
    ]:
        assert getattr(mn, name) == getattr(mk, name), name
    assert tuple(mk.STEP_LADDER) == mn.STEP_LADDER
    for name in ("GL_C", "GL_A", "GL_B", "BETA"):
        np.testing.assert_array_equal(getattr(mn, name), getattr(mk, name))


def _compare_flat(a: np.ndarray, b: np.ndarray) -> None:
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    rel = np.zeros_like(a)
    rel[ok] = np.abs(a[ok] - b[ok]) / np.maximum(1.0, np.abs(b[ok]))
    for i in _ANGLES:
        if ok[i]:
            rel[i] = abs(wrap(a[i] - b[i]))
    rel[mn.O_SCAL + mn.SCAL_ERR] = 0.0  # an error estimate: compared below to its own size
    rel[mn.O_SCAL + mn.SCAL_T_MARGIN] = 0.0  # the minimum's place: compared below (ill-conditioned by nature)
    assert np.max(rel) < 1e-11, (int(np.argmax(rel)), float(np.max(rel)))
    if ok[mn.O_SCAL + mn.SCAL_ERR]:
        # below ~1e-14 the estimate is rounding itself (a change of a few ulps over (ratio^12 - 1))
        assert abs(a[mn.SCAL_ERR] - b[mn.SCAL_ERR]) <= 1e-3 * abs(b[mn.SCAL_ERR]) + 1e-14
    # sigma_min is flat at its minimum over the loop: its time is determined to ~sqrt(rounding)
    assert abs(a[mn.SCAL_T_MARGIN] - b[mn.SCAL_T_MARGIN]) < 1e-6


@pytest.mark.parametrize("seed", range(6))
def test_every_output_of_one_analysis_equals_the_compiled_route(seed):
    rng = np.random.default_rng(100 + seed)
    for _ in range(5):
        geom, xi, gait = _random_case(rng)
        a = maps._case2_flat(geom, xi, gait, 1e-3, "numpy")
        b = maps._case2_flat(geom, xi, gait, 1e-3, "compiled")
        assert a[0] == b[0] and np.array_equal(a[mn.SCAL_STEPS], b[mn.SCAL_STEPS], equal_nan=True)
        _compare_flat(a, b)


def test_the_folded_fixed_point_at_mid_link_and_the_paper_gait_equal_the_compiled_route():
    # L = 2d: +-pi is an exact fixed point of every hinge map (X10 = 0), a root of the first order at the boundary
    for xi, gait in ((XI_FIG3, FIG3), (XI_FIG3, Gait([0.1, 0.2, -0.3], [0.3, -0.1, 0.2], 0.1, 1.0))):
        a = maps._case2_flat(PAPER, xi, gait, 1e-3, "numpy")
        b = maps._case2_flat(PAPER, xi, gait, 1e-3, "compiled")
        _compare_flat(a, b)
    m = maps.gait_maps(PAPER, XI_FIG3, Gait([0.1, 0.2, -0.3], [0.3, -0.1, 0.2], 0.1, 1.0))
    assert any(abs(abs(fp) - np.pi) < 1e-12 for bm in m.branch_maps for fp in bm.fixed_points)


def test_singular_and_invalid_points_have_the_compiled_status():
    gait = Gait([0.2, -0.1, 0.3], [0.1, 0.4, -0.2], 0.3, 1.0)
    xi = np.zeros(9)
    xi[:3] = _singular_roots() - gait.epsilon * (gait.K2 - gait.K1)
    for g in (gait, Gait(gait.K1, gait.K2, 0.3, 1.0)):
        a = maps._case2_flat(PAPER, xi, g, 1e-3, "numpy")
        b = maps._case2_flat(PAPER, xi, g, 1e-3, "compiled")
        assert a[0] == b[0] == mn.ST_SINGULAR
        assert a[mn.SCAL_MARGIN] == pytest.approx(b[mn.SCAL_MARGIN], abs=1e-12)
    bad = Geometry(link_length=2.0)
    a = maps._case2_flat(bad, np.full(9, np.nan), FIG3, 1e-3, "numpy")
    assert a[0] == mn.ST_INVALID == maps._case2_flat(bad, np.full(9, np.nan), FIG3, 1e-3, "compiled")[0]


def _singular_roots() -> np.ndarray:
    """Roots where the proximal block is singular (its determinant changes sign along a line of phi_11)."""
    base = np.array([0.0, 0.0, 0.0])
    ts = np.linspace(-np.pi, np.pi, 721)
    dets = [float(mn.prox_margin(base + [t, 0, 0], 1.0, 1.0)[0]) for t in ts]
    i = next(i for i in range(720) if dets[i] * dets[i + 1] <= 0)
    a, b = ts[i], ts[i + 1]
    for _ in range(80):
        m = 0.5 * (a + b)
        a, b = (a, m) if dets[i] * float(mn.prox_margin(base + [m, 0, 0], 1.0, 1.0)[0]) <= 0 else (m, b)
    return base + [0.5 * (a + b), 0, 0]


def test_the_margin_equals_the_svd_of_the_proximal_block(rng):
    from trident_cli.model.kinematics import singularity_margin

    for _ in range(50):
        phi = rng.uniform(-np.pi, np.pi, 3)
        assert mn.prox_margin(phi, 1.0, 1.0)[1] == pytest.approx(
            singularity_margin(PAPER, np.r_[phi, 0, 0, 0]), rel=1e-10, abs=1e-14
        )


@pytest.mark.parametrize("seed", range(3))
def test_closed_form_runs_equal_the_compiled_route_and_the_general_integrator_per_cycle(seed):
    rng = np.random.default_rng(200 + seed)
    geom, xi, gait = _random_case(rng)
    while maps.gait_maps(geom, xi, gait).status != "ok":  # a draw whose loop reaches a singular posture
        geom, xi, gait = _random_case(rng)
    for S in (1, 7, 32):
        r = simulate_closed(geom, xi, gait, 40, samples_per_cycle=S)
        c = simulate_closed(geom, xi, gait, 40, samples_per_cycle=S, route="compiled")
        assert r.status == c.status == "ok" and r.steps_per_cycle == c.steps_per_cycle
        for f in ("t", "u"):
            np.testing.assert_allclose(getattr(r, f), getattr(c, f), rtol=0, atol=1e-13)
        np.testing.assert_allclose(r.xi, c.xi, rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.poincare, c.poincare, rtol=0, atol=1e-11)
    g = simulate(geom, xi, gait, 40, 2, route="general")
    np.testing.assert_allclose(r.poincare, g.poincare, rtol=0, atol=1e-9)


def test_a_closed_form_run_whose_hinge_keeps_turning_is_lifted_like_the_compiled_route():
    # elliptic hinge maps: the hinge turns on and on, and the lifted angles of both routes must agree
    rng = np.random.default_rng(7)
    n_turning = 0
    for _ in range(30):
        geom, xi, gait = _random_case(rng)
        gait = Gait(gait.K1 * 1.5, gait.K2 * 1.5, 0.3, gait.omega)
        a = maps.gait_maps(geom, xi, gait)
        if a.status != "ok" or "elliptic" not in [m.cls for m in a.branch_maps]:
            continue
        r = simulate_closed(geom, xi, gait, 30, samples_per_cycle=8)
        c = simulate_closed(geom, xi, gait, 30, samples_per_cycle=8, route="compiled")
        np.testing.assert_allclose(r.xi, c.xi, rtol=0, atol=1e-10)
        n_turning += int(np.max(np.abs(r.xi[-1, 3:6] - r.xi[0, 3:6])) > 2 * np.pi)
    assert n_turning >= 3


def test_the_lead_in_from_the_maps_equals_adaptive_dop853_and_the_compiled_fundamental_solution():
    g, dur = lead_in(FIG3)
    a = simulate_span(PAPER, XI_FIG3, g, dur, t0=0.0)
    b = simulate_input(PAPER, XI_FIG3, g.input, (0.0, dur), 2, rtol=1e-12, atol=1e-13)
    assert a.status == b.status == "ok" and a.t_end == pytest.approx(b.t_end, abs=1e-14)
    np.testing.assert_allclose(a.xi_end, b.xi_end, rtol=0, atol=1e-10)
    # every sample on the way lies on the adaptive solution's dense output
    b2 = simulate_input(PAPER, XI_FIG3, g.input, (0.0, dur), 2, rtol=1e-12, atol=1e-13, t_eval=a.t)
    np.testing.assert_allclose(a.xi, b2.xi, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.u, np.array([g.input(t) for t in a.t]), atol=1e-15)


def test_a_lead_in_through_a_singular_posture_stops_where_the_adaptive_integrator_does():
    gait = Gait([0.2, -0.1, 0.3], [0.1, 0.4, -0.2], 0.3, 1.0)
    xi = np.zeros(9)
    xi[:3] = _singular_roots() - gait.epsilon * (gait.K2 - gait.K1)
    xi[3:6] = [0.2, -0.3, 0.1]
    a = simulate_span(PAPER, xi, gait, gait.period)
    b = simulate_input(PAPER, xi, gait.input, (0.0, gait.period), 2)
    assert a.status == b.status == "singular"
    assert a.t_end == pytest.approx(b.t_end, abs=1e-6)


def test_the_maps_orbit_is_newtons_orbit_to_1e9():
    for xi, gait in ((XI_FIG3, FIG3), (XI_FIG3, Gait([0.3, -0.5, 0.2], [0.4, 0.1, 0.5], 0.15, 1.3))):
        eqs = first_order_equilibria(PAPER, xi[:3], gait, 2)
        near = nearest_stable(eqs, xi[3:6])
        assert near is not None
        m = maps_periodic_orbit(PAPER, xi[:3], gait, near.hinge)
        n = exact_periodic_orbit(PAPER, xi[:3], gait, near.hinge)
        assert m.converged and n.converged
        np.testing.assert_allclose(wrap(m.hinge - n.hinge), 0, atol=1e-9)
        np.testing.assert_allclose(np.sort(m.multipliers.real), np.sort(n.multipliers.real), atol=1e-9)
        np.testing.assert_allclose(m.displacement_per_cycle, n.displacement_per_cycle, atol=1e-9)
        assert m.residual < 1e-12


def test_the_loop_margin_is_a_refined_dense_scan_of_the_svd(rng):
    """The loop margin (nodes refined by parabolas) is at most a 721-sample scan of numpy's SVD, within the scan's
    resolution of it, and found within one sample of the scan's minimiser; a crossing is margin 0."""
    from trident_cli.model.kinematics import proximal_block, singularity_margin

    for _ in range(5):
        geom, xi, gait = _random_case(rng)
        m, t = loop_min_margin(geom, xi, gait)
        ts = np.linspace(0, gait.period, 721)
        phis = [np.r_[xi[:3] + gait.integral(s), xi[3:6]] for s in ts]
        ref = [singularity_margin(geom, p) for p in phis]
        dets = np.array([np.linalg.det(proximal_block(geom, p)) for p in phis])
        if np.any(dets[:-1] * dets[1:] <= 0):  # the loop crosses a singular posture between two samples
            assert m == 0.0
        else:
            lo = min(ref)
            assert lo - 1e-4 * max(1.0, lo) <= m <= lo + 1e-12
            gap = abs(t - ts[int(np.argmin(ref))]) % gait.period
            assert min(gap, gait.period - gap) <= 1.01 * gait.period / 720


@pytest.mark.parametrize("seed", range(3))
def test_case1_maps_equal_the_compiled_route_and_the_general_integrators_first_cycle(seed):
    rng = np.random.default_rng(300 + seed)
    for _ in range(3):
        geom, xi, gait = _random_case(rng)
        gait = Gait(0.7 * gait.K1, 0.7 * gait.K2, gait.epsilon, gait.omega)
        a = maps.gait_maps(geom, xi, gait, 1)
        b = maps.gait_maps(geom, xi, gait, 1, route="compiled")
        assert a.status == b.status == "ok" and a.steps_per_cycle == b.steps_per_cycle
        for x, y in zip(a.root_maps + a.branch_maps, b.root_maps + b.branch_maps, strict=True):
            assert x.cls == y.cls
            np.testing.assert_allclose(x.matrix, y.matrix, rtol=0, atol=1e-12 * max(1.0, np.abs(y.matrix).max()))
            np.testing.assert_allclose(wrap(x.fixed_points - y.fixed_points), 0, atol=1e-10)
            np.testing.assert_allclose(x.multipliers, y.multipliers, rtol=1e-10)
            assert x.rotation_number == pytest.approx(y.rotation_number, abs=1e-12)
        np.testing.assert_allclose(a.shape_change_per_cycle, b.shape_change_per_cycle, rtol=0, atol=1e-12)
        # and the exact first cycle of the general integrator (the shape change is continuous: no wrapping)
        g = simulate(geom, xi, gait, 1, 1, route="general")
        np.testing.assert_allclose(a.shape_change_per_cycle, g.poincare[1, :6] - xi[:6], rtol=0, atol=1e-9)
