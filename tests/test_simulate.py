"""The simulator against independent truth: no wheel slips in the world (finite differences of the plain
geometry along the simulated trajectory), scipy's adaptive DOP853 on the matrix route, the method's order,
predictable singular stops, exact invariants of the two cases, and bounded memory."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from trident_cli.dynamics import general
from trident_cli.dynamics import result as R
from trident_cli.dynamics import simulate as S
from trident_cli.model import geometry as G
from trident_cli.model import kinematics as K
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry

# 6th-order central difference of the first derivative
_C6 = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0


def d_dt(Y: np.ndarray, h: float) -> np.ndarray:
    """dY/dt at the interior samples 3..M-4 of uniformly sampled Y (M, ...): error h^6/140 Y^(7)."""
    M = Y.shape[0]
    return sum(c * Y[k : M - 6 + k] for k, c in enumerate(_C6) if c != 0.0) / h


def uniform_step(t: np.ndarray) -> float:
    h = np.diff(t)
    assert np.all(h > 0)
    np.testing.assert_allclose(h, h[0], rtol=1e-9)
    return float(h[0])


def wheel_slip(geom: Geometry, t: np.ndarray, X: np.ndarray) -> tuple[float, float]:
    """(max sideways speed, max wheel speed) over all wheels along a sampled trajectory, from the WORLD
    positions of the wheels (geometry.world_points) by 6th-order central differences in time."""
    h = uniform_step(t)
    wp = [G.world_points(geom, x) for x in X]
    P = np.array([w["wheels"] for w in wp])  # (M, 3, N, 2)
    head = np.array([w["headings"] for w in wp])[3:-3]  # (M-6, 3, N)
    V = d_dt(P, h)
    n = np.stack([-np.sin(head), np.cos(head)], axis=-1)
    side = np.einsum("mijk,mijk->mij", n, V)
    return float(np.max(np.abs(side))), float(np.max(np.linalg.norm(V, axis=-1)))


# Why 1e-6 is a meaningful bound.  With 256 samples per cycle (h = 2 pi / 256 ~ 0.025) the difference
# formula's own error is h^6/140 |W^(7)| ~ 1e-10 relative for these gaits (measured: ~2e-10 for the paper
# gait, ~5e-9 for an eps = 0.3 Case-1 gait; it drops ~64x per halving of h, see the companion test), four
# orders below the bound, while a model wrong by a sign is off by O(1) and one with the wheel offset wrong
# by 0.1 % by ~1e-3 relative: both fail the bound by orders of magnitude (test_slip_check_has_teeth).
SAMPLES = 256
SLIP_BOUND = 1e-6


def _gait_for(case, rng):
    if case == 2:
        return Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2)
    K1, K2 = rng.normal(size=(2, 3))
    return Gait(K1, K2, 0.3)


@pytest.mark.parametrize("case", [1, 2])
def test_no_wheel_slips_along_simulated_trajectories(any_geom, case, rng, random_state):
    """Both cases, all geometries (N = 1, 2, 3, non-default dimensions): every wheel's sideways velocity,
    measured in the world, stays below 1e-6 of the wheel speeds; and the input is what the case says
    (Case 1: u = world-frame wdot; Case 2: u = root rates), measured on the same samples."""
    g = any_geom
    if case == 2 and g == G.PAPER_GEOMETRY:
        xi0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the paper's run
    else:
        xi0 = random_state(g, rng, case, min_margin=0.4)
    gait = _gait_for(case, rng)
    r = S.simulate(g, xi0, gait, cycles=2, case=case, steps_per_cycle=SAMPLES, samples_per_cycle=SAMPLES)
    assert r.status == "ok" and r.xi.shape == (2 * SAMPLES + 1, g.n_state)
    side, speed = wheel_slip(g, r.t, r.xi)
    assert speed > 0.05  # the robot does move
    assert side < SLIP_BOUND * speed, (side, speed)
    h = uniform_step(r.t)
    rates = d_dt(r.xi, h)
    part = rates[:, g.ix :] if case == 1 else rates[:, :3]
    np.testing.assert_allclose(part, r.u[3:-3], atol=1e-7 * np.max(np.abs(r.u)))


def test_slip_check_has_teeth(paper_geom, paper_xi0, paper_gait):
    """The same check on deliberately wrong models: theta0dot with the wrong sign (O(1) slip) and the wheel
    offset 0.1 % off (~1e-3 slip); and the residual of the right model is finite-difference truncation,
    shrinking ~h^6."""
    F = general.rhs_function(paper_geom, 2)

    def wrong(t, y):
        out = F(y, paper_gait.input(t))
        out[8] = -out[8]
        return out

    te = np.linspace(0.0, paper_gait.period, SAMPLES + 1)
    sol = solve_ivp(wrong, (0.0, paper_gait.period), paper_xi0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=te)
    side, speed = wheel_slip(paper_geom, sol.t, sol.y.T)
    assert side > 0.1 * speed
    r = S.simulate(
        Geometry(wheel_offset=1.001),
        paper_xi0,
        paper_gait,
        cycles=1,
        case=2,
        steps_per_cycle=SAMPLES,
        samples_per_cycle=SAMPLES,
    )
    side, speed = wheel_slip(paper_geom, r.t, r.xi)
    assert side > 1e-4 * speed
    res = []
    for n in (128, 256):
        r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=1, case=2, steps_per_cycle=n, samples_per_cycle=n)
        side, speed = wheel_slip(paper_geom, r.t, r.xi)
        res.append(side / speed)
    assert res[0] / res[1] > 30  # ~2^6: truncation of the difference formula, not a model error
    assert res[1] < 1e-9


@pytest.mark.parametrize("case", [1, 2])
def test_no_wheel_slips_under_any_input(paper_geom, case, rng, random_state):
    """simulate_input (adaptive DOP853, dense t_eval) under a smooth non-gait input keeps every wheel rolling."""
    xi0 = random_state(paper_geom, rng, case, min_margin=0.5)
    a, b, c = 0.3 * rng.normal(size=(3, 3))

    def u(t):
        return a * np.sin(t) + b * np.cos(2.0 * t) + c * np.sin(0.5 * t) ** 2

    te = np.linspace(0.0, 4.0, 257)
    r = general.simulate_input(paper_geom, xi0, u, (0.0, 4.0), case=case, t_eval=te, rtol=1e-12, atol=1e-13)
    if case == 2 and r.status == "singular":  # pragma: no cover - the seed keeps it away; say so if not
        pytest.skip("random input reached a singular posture")
    assert r.status == "ok"
    side, speed = wheel_slip(paper_geom, r.t, r.xi)
    assert side < SLIP_BOUND * speed


def _ivp_poincare(geom, xi0, gait, case, cycles, rtol=1e-12):
    T = gait.period
    sol = solve_ivp(
        lambda t, y: K.xi_dot_matrix(geom, y, gait.input(t % T), case),
        (0.0, cycles * T),
        xi0,
        method="DOP853",
        rtol=rtol,
        atol=1e-14,
        dense_output=True,
    )
    assert sol.status == 0
    return np.array([sol.sol(k * T) for k in range(cycles + 1)])


def test_agrees_with_scipy_on_the_matrix_route(paper_geom, paper_xi0, paper_gait, rng, random_state):
    """Fast fixed-step RK8 (compiled component route) vs scipy DOP853 rtol 1e-12 on np.linalg.solve fields."""
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=6, case=2)
    ref = _ivp_poincare(paper_geom, paper_xi0, paper_gait, 2, 6)
    assert np.max(np.abs(r.poincare - ref)) < 1e-6
    xi0 = random_state(paper_geom, rng, 1)
    g1 = Gait(rng.normal(size=3), rng.normal(size=3), 0.3)
    r = S.simulate(paper_geom, xi0, g1, cycles=5, case=1)
    ref = _ivp_poincare(paper_geom, xi0, g1, 1, 5)
    assert np.max(np.abs(r.poincare - ref)) < 1e-6


def test_simulate_input_agrees_with_simulate(paper_geom, paper_xi0, paper_gait):
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=3, case=2)
    q = general.simulate_input(
        paper_geom,
        paper_xi0,
        paper_gait.input,
        (0.0, 3 * paper_gait.period),
        case=2,
        period=paper_gait.period,
        rtol=1e-12,
        atol=1e-13,
    )
    assert q.status == "ok" and q.poincare.shape == (4, 9) and q.cycles == 3
    np.testing.assert_allclose(q.poincare, r.poincare, atol=1e-9)


def test_integrator_is_eighth_order(paper_geom, paper_xi0, paper_gait, slope):
    ref = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=2, case=2, steps_per_cycle=1024).poincare[-1]
    ns = np.array([8, 12, 16, 24])
    errs = [
        np.max(
            np.abs(
                S.simulate(paper_geom, paper_xi0, paper_gait, cycles=2, case=2, steps_per_cycle=int(n)).poincare[-1]
                - ref
            )
        )
        for n in ns
    ]
    p = -slope(ns, errs)
    assert p > 6, (p, errs)


def test_automatic_step_count_meets_its_tolerance(paper_geom, paper_xi0, paper_gait):
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=2, case=2)
    ref = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=2, case=2, steps_per_cycle=1024)
    assert r.steps_per_cycle < 1024
    assert np.max(np.abs(r.poincare - ref.poincare)) < 1e-9


def test_memory_is_bounded(paper_geom, paper_xi0, paper_gait):
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=10000, case=2)
    assert r.status == "ok" and r.cycles == 10000
    assert r.poincare.shape == (10001, 9)
    assert r.t.shape[0] == r.xi.shape[0] == r.u.shape[0] <= 200_000
    assert np.all(np.diff(r.t) > 0)
    np.testing.assert_allclose(r.xi_end, r.poincare[-1])
    np.testing.assert_allclose(r.t_end, 10000 * paper_gait.period, rtol=1e-12)


@pytest.mark.parametrize("cycles,max_samples", [(10, 50), (3, 20), (40, 1000)])
def test_max_samples_is_respected(paper_geom, paper_xi0, paper_gait, cycles, max_samples):
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=cycles, case=2, max_samples=max_samples)
    assert r.poincare.shape == (cycles + 1, 9)
    assert 0 < r.t.shape[0] <= max_samples
    np.testing.assert_array_equal(r.xi[-1], r.poincare[-1])


@pytest.mark.parametrize("cycles,max_samples", [(2000, 500), (100, 100), (500, 2000)])
def test_max_samples_is_respected_exactly(paper_geom, paper_xi0, paper_gait, cycles, max_samples):
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=cycles, case=2, max_samples=max_samples)
    assert r.poincare.shape == (cycles + 1, 9)
    assert r.t.shape[0] <= max_samples


def test_embedded_tableau_is_scipys_dop853():
    """trident_cli.core.dop853 copies scipy's DOP853 weights (so that start-up need not import scipy.integrate)."""
    from scipy.integrate._ivp import dop853_coefficients as dc

    from trident_cli.core import dop853 as _dop853

    s = dc.N_STAGES
    np.testing.assert_array_equal(_dop853.A, dc.A[:s, :s])
    np.testing.assert_array_equal(_dop853.B, dc.B)
    np.testing.assert_array_equal(_dop853.C, dc.C[:s])
    # an explicit method of order >= 1: c = A 1, sum b = 1
    np.testing.assert_allclose(_dop853.A.sum(axis=1), _dop853.C, atol=1e-14)
    assert _dop853.B.sum() == pytest.approx(1.0, abs=1e-14)


def test_trajectory_bookkeeping(paper_geom, paper_xi0, paper_gait):
    """Uniform sample times, the recorded input is the gait's, Poincare rows are the states at t = kT, and
    chunking does not change anything."""
    T = paper_gait.period
    r = S.simulate(
        paper_geom, paper_xi0, paper_gait, cycles=7, case=2, samples_per_cycle=8, chunk_cycles=3, route="general"
    )
    s = S.simulate(
        paper_geom, paper_xi0, paper_gait, cycles=7, case=2, samples_per_cycle=8, steps_per_cycle=r.steps_per_cycle
    )
    uniform_step(r.t)
    np.testing.assert_allclose(r.t[0], 0.0)
    np.testing.assert_allclose(r.t[-1], 7 * T, rtol=1e-12)
    np.testing.assert_allclose(r.u, paper_gait.input(np.mod(r.t + 1e-9, T) - 1e-9), atol=1e-12)
    at_kT = [np.argmin(np.abs(r.t - k * T)) for k in range(8)]
    np.testing.assert_allclose(r.xi[at_kT], r.poincare, atol=0)
    np.testing.assert_array_equal(r.t, s.t)
    np.testing.assert_array_equal(r.xi, s.xi)
    calls = []
    S.simulate(
        paper_geom,
        paper_xi0,
        paper_gait,
        cycles=7,
        case=2,
        chunk_cycles=3,
        route="general",
        progress=lambda d, n: calls.append((d, n)),
    )
    assert calls == [(3, 7), (6, 7), (7, 7)]


def test_concatenate_joins_consecutive_runs(paper_geom, paper_xi0, paper_gait):
    whole = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=5, case=2, steps_per_cycle=48, samples_per_cycle=8)
    a = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=2, case=2, steps_per_cycle=48, samples_per_cycle=8)
    b = S.simulate(
        paper_geom, a.xi_end, paper_gait, cycles=3, case=2, steps_per_cycle=48, samples_per_cycle=8, t0=a.t_end
    )
    c = R.concatenate([a, b])
    assert c.cycles == 5 and c.status == "ok"
    np.testing.assert_allclose(c.t, whole.t, rtol=1e-13)
    np.testing.assert_allclose(c.xi, whole.xi, atol=1e-13)
    np.testing.assert_allclose(c.poincare, whole.poincare, atol=1e-13)
    with pytest.raises(ValueError):
        R.concatenate([])


def test_schedule_equals_chained_runs(paper_geom, paper_xi0, rng):
    gaits = [Gait(0.5 * rng.normal(size=3), 0.5 * rng.normal(size=3), 0.15) for _ in range(3)]
    r = S.simulate(paper_geom, paper_xi0, gaits, case=2, steps_per_cycle=64)
    assert r.cycles == 3
    x = paper_xi0
    for k, g in enumerate(gaits):
        x = S.simulate(paper_geom, x, g, cycles=1, case=2, steps_per_cycle=64).poincare[-1]
        np.testing.assert_allclose(r.poincare[k + 1], x, atol=1e-13)
    with pytest.raises(ValueError, match="schedule"):
        S.simulate(paper_geom, paper_xi0, gaits, cycles=4, case=2)


def test_input_validation_and_zero_cycles(paper_geom, paper_xi0, paper_gait):
    with pytest.raises(ValueError):
        S.simulate(paper_geom, paper_xi0[:8], paper_gait, cycles=1)
    with pytest.raises(ValueError):
        S.simulate(paper_geom, np.r_[paper_xi0[:8], np.nan], paper_gait, cycles=1)
    with pytest.raises(ValueError, match="case"):
        S.simulate(paper_geom, paper_xi0, paper_gait, cycles=1, case=0)
    r = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=0)
    assert r.status == "ok" and r.poincare.shape == (1, 9) and r.cycles == 0
    np.testing.assert_array_equal(r.xi_end, paper_xi0)


def test_case1_pose_returns_every_cycle(paper_geom, rng, random_state):
    """Case 1: int u dt = 0 over a cycle, so w(kT) = w(0) exactly; the shape does drift."""
    xi0 = random_state(paper_geom, rng, 1)
    g = Gait(rng.normal(size=3), rng.normal(size=3), 0.3)
    r = S.simulate(paper_geom, xi0, g, cycles=20, case=1)
    assert np.max(np.abs(r.poincare[:, 6:] - xi0[6:])) < 1e-12
    assert np.max(np.abs(r.poincare[-1, :6] - xi0[:6])) > 1e-2


def test_case2_pose_ignores_the_hinges_and_hinges_decouple(paper_geom, paper_xi0, paper_gait):
    """Case 2: the body twist depends on phi_.1(t) alone, which is the input, so w(t) does not depend on
    phi_.2(0); and each hinge's cycle map depends on its own hinge only (diagonal hinge block)."""
    kw = dict(cycles=2, case=2, steps_per_cycle=64, samples_per_cycle=16)
    r0 = S.simulate(paper_geom, paper_xi0, paper_gait, **kw)
    x1 = paper_xi0.copy()
    x1[3:6] = [0.7, -0.4, 1.1]
    r1 = S.simulate(paper_geom, x1, paper_gait, **kw)
    np.testing.assert_allclose(r1.xi[:, 6:], r0.xi[:, 6:], atol=1e-12)
    assert np.max(np.abs(r1.xi[:, 3:6] - r0.xi[:, 3:6])) > 0.1
    h = 1e-6
    M = np.empty((3, 3))
    for j in range(3):
        xp, xm = paper_xi0.copy(), paper_xi0.copy()
        xp[3 + j] += h
        xm[3 + j] -= h
        M[:, j] = (
            S.simulate(paper_geom, xp, paper_gait, **kw).poincare[-1, 3:6]
            - S.simulate(paper_geom, xm, paper_gait, **kw).poincare[-1, 3:6]
        ) / (2 * h)
    off = M - np.diag(np.diag(M))
    assert np.max(np.abs(off)) < 1e-8
    assert np.min(np.abs(np.diag(M))) > 0.1


# ---------------------------------------------------------------------------------------------
# singular postures in Case 2

PHI1 = np.array([np.pi / 2, 0.0, -np.pi / 2])
DIRECTION = np.ones(3)
REACH = 1.6  # the roots reach PHI1 + REACH * DIRECTION at t = pi/2, beyond the singular surface


def _singular_gait(eps=0.2):
    """K1 = 0, K2 = direction * s / eps: phi_.1(t) = phi0 + s sin(t) direction."""
    return Gait(np.zeros(3), DIRECTION * REACH / eps, eps)


def _crossing_times(geom, threshold):
    """Independent prediction: in Case 2 the roots follow the input exactly, so the first time the margin of
    the proximal block falls to the threshold is a root-finding problem on the plain matrices."""

    def shape(t):
        return np.r_[PHI1 + REACH * np.sin(t) * DIRECTION, 0.0, 0.0, 0.0]

    t_sing = brentq(lambda t: np.linalg.det(K.proximal_block(geom, shape(t))), 0.0, np.pi / 2, xtol=1e-14)
    t_thr = brentq(lambda t: K.singularity_margin(geom, shape(t)) - threshold, 0.0, t_sing, xtol=1e-14)
    return t_thr, t_sing


def test_simulate_stops_at_a_singular_posture(paper_geom, paper_gait):
    """Two harmless cycles (the paper gait brings the roots back), then a gait driving the roots through the
    singular surface.  The threshold 0.05 makes the margin window wider than a step, so the stop time is
    predictable to within one step (with the default 1e-3 the window is thinner than a step: see the next test)."""
    thr = 0.05
    xi0 = np.r_[PHI1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert K.singularity_margin(paper_geom, xi0[:6]) > 0.3
    t_thr, t_sing = _crossing_times(paper_geom, thr)
    sched = [paper_gait, paper_gait, _singular_gait(), paper_gait]
    r = S.simulate(paper_geom, xi0, sched, case=2, steps_per_cycle=256, threshold=thr)
    assert r.status == "singular" and not r.success
    assert r.cycles == 2 and r.poincare.shape == (3, 9)  # only completed cycles
    assert np.all(np.isfinite(r.xi)) and np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.poincare))
    T, h = paper_gait.period, paper_gait.period / 256
    assert 2 * T + t_thr <= r.t_end <= 2 * T + t_thr + h + 1e-12
    assert r.t_end < 2 * T + t_sing
    assert r.margin_end <= thr
    np.testing.assert_allclose(r.margin_end, K.singularity_margin(paper_geom, r.xi_end[:6]), rtol=1e-10)
    np.testing.assert_array_equal(r.xi[-1], r.xi_end)
    assert np.all([K.singularity_margin(paper_geom, x[:6]) > thr for x in r.xi[:-1]])
    assert "singular" in r.message and "during cycle 3 of 4" in r.message  # 1-based: 2 cycles completed
    clean = S.simulate(paper_geom, xi0, [paper_gait, paper_gait], case=2, steps_per_cycle=256)
    np.testing.assert_allclose(r.poincare, clean.poincare, atol=0)


@pytest.mark.parametrize("steps", [256, 512, 1024])
def test_simulate_never_steps_over_a_singular_surface(paper_geom, steps):
    """With the default threshold 1e-3 the margin dips to 0 and back within ~2.5e-3 in time, less than a step
    (2 pi/256 = 0.025): a check of the margin at step ends alone steps straight through the singular surface
    (the determinant of the proximal block changes sign between step ends; an earlier version of the
    simulator did exactly that and reported "ok").  The run must stop, on the near side, within one step."""
    xi0 = np.r_[PHI1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    _, t_sing = _crossing_times(paper_geom, R.DEFAULT_THRESHOLD)
    r = S.simulate(paper_geom, xi0, _singular_gait(), cycles=1, case=2, steps_per_cycle=steps, samples_per_cycle=steps)
    assert r.status == "singular"
    assert r.cycles == 0 and r.poincare.shape == (1, 9)
    assert np.all(np.isfinite(r.xi)) and np.all(np.isfinite(r.xi_end))
    dets = np.array([np.linalg.det(K.proximal_block(paper_geom, x[:6])) for x in r.xi])
    assert np.all(np.sign(dets) == np.sign(dets[0])), "the trajectory crossed the singular surface"
    h = 2 * np.pi / steps
    assert t_sing - h - 1e-12 <= r.t_end <= t_sing + 1e-12
    assert "singular" in r.message


def test_simulate_input_stops_at_a_singular_posture(paper_geom):
    xi0 = np.r_[PHI1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    g = _singular_gait()
    t_thr, _ = _crossing_times(paper_geom, R.DEFAULT_THRESHOLD)
    r = general.simulate_input(paper_geom, xi0, g.input, (0.0, 3 * g.period), case=2, period=g.period)
    assert r.status == "singular"
    assert abs(r.t_end - t_thr) < 1e-6
    assert r.poincare.shape == (1, 9) and r.cycles == 0
    assert np.all(np.isfinite(r.xi)) and np.all(np.isfinite(r.xi_end))
    np.testing.assert_allclose(r.margin_end, R.DEFAULT_THRESHOLD, rtol=1e-6)


@pytest.mark.parametrize(
    "phi1,kind", [((np.pi, np.pi, np.pi), "meet in one point"), ((2 * np.pi / 3, 0.0, -2 * np.pi / 3), "parallel")]
)
def test_singular_start_raises(paper_geom, paper_gait, phi1, kind):
    xi0 = np.r_[phi1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0]
    posture = ", ".join(f"{a:.4f}" for a in xi0[:6])
    for run in (
        lambda: S.simulate(paper_geom, xi0, paper_gait, cycles=1, case=2),
        lambda: general.simulate_input(paper_geom, xi0, paper_gait.input, (0.0, 1.0), case=2),
    ):
        with pytest.raises(K.SingularPostureError) as info:
            run()
        assert f"phi = [{posture}]" in str(info.value)
        assert kind in str(info.value)
    # Case 1 is never singular: the same start runs
    r = S.simulate(paper_geom, xi0, paper_gait, cycles=1, case=1)
    assert r.status == "ok" and np.all(np.isfinite(r.xi))


def test_routes_agree(paper_geom, paper_xi0, paper_gait):
    """The default route (the closed-form maps, for Case 2 with two links per branch and one gait) and the
    general integrator give the same Poincare samples and trajectory, to the general integrator's accuracy."""
    a = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=40, case=2, samples_per_cycle=8)
    g = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=40, case=2, samples_per_cycle=8, route="general")
    assert a.status == g.status == "ok" and a.cycles == g.cycles == 40
    assert "closed form" in a.message and "closed form" not in g.message
    np.testing.assert_allclose(a.poincare, g.poincare, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.interp(g.t, a.t, a.xi[:, 4]), g.xi[:, 4], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="route"):
        S.simulate(paper_geom, paper_xi0, paper_gait, cycles=1, case=2, route="fast")


def test_accuracy_keyword_sets_the_step_count(paper_geom, paper_xi0, paper_gait):
    """A looser per-cycle accuracy takes fewer steps, and the result is as accurate as asked (against a tight run)."""
    tight = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=20, case=2, route="general")
    loose = S.simulate(paper_geom, paper_xi0, paper_gait, cycles=20, case=2, route="general", accuracy=1e-7)
    assert loose.steps_per_cycle < tight.steps_per_cycle
    assert loose.cycle_error <= 1e-7 * max(1.0, float(np.max(np.abs(loose.xi_end))))
    assert np.max(np.abs(loose.poincare[1] - tight.poincare[1])) <= 1e-7 * 10
