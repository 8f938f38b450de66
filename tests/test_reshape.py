"""Reshaping (Case 1, u = base velocity): Procedure 2, the exact per-cycle solver and the exact method.

Truths used, none of them the module's own bookkeeping:

* the simulator (:func:`trident_cli.dynamics.simulate.simulate`, its own step count) re-running every designed
  gait or schedule from the same state;
* invariants of Case 1: the input integrates to zero over a cycle, so the pose returns exactly; SE(2)
  symmetry (a rotated input at a rotated heading changes the shape identically);
* the structure of the first-order matrices (eq. (28), (29)): the hinge rows are the root rows scaled
  per branch, and the scale has the closed form c_i = -(L/d)(1 + cos phi_i2) (exact to rounding for every
  geometry tried); integrated, it gives the first-order invariant tan(phi_i2 / 2) + (L/d) phi_i1 of
  each branch, which predicts Fig. 5's creep towards -pi (a double root: c ~ -(L/2d) (phi_i2 + pi)^2);
* for the planner's derivatives: central differences of the plan's own residual; for its damped steps: the
  normal equations of damped least squares.

Tests marked ``numerics`` pin numbers of iterative solvers; each has a companion that moves the start by a few
ulps (1e-14 relative, :data:`ULPS`) and requires the number to stay within its tolerance: rounding differences
between machines are such moves.  ``.ci/run`` runs them under numba's generic CPU target.
"""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

from trident_cli.app import reshape_run
from trident_cli.app.scenario import load_scenario
from trident_cli.control import reshape
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait, Kappa, kappa_of
from trident_cli.model.geometry import PAPER_GEOMETRY, Geometry, wrap
from trident_cli.model.kinematics import rotation3

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
PAPER_RESHAPE = SCEN / "paper_fig6_8_reshape.toml"
FIG5 = SCEN / "paper_fig5_hinge_convergence.toml"

#: the paper's reshape problem (Sec. V-C)
PHI0 = np.array([-0.7, -1.0, -0.8, 2.2, 2.3, 2.2])
XI0 = np.concatenate([PHI0, np.zeros(3)])
EPS, OMEGA = 0.1, 1.0
SHARP = -2.7
CASE1 = 1
#: the relative move of the start by which the ``numerics`` companions perturb it: a few ulps
ULPS = 1e-14
numerics = pytest.mark.numerics


def shape_error(xi: np.ndarray, target: np.ndarray) -> float:
    return float(np.max(np.abs(wrap(np.asarray(target) - np.asarray(xi)[:6]))))


def body_frame(g: Gait, theta0: float) -> np.ndarray:
    """[K1; K2] of a world-frame Case-1 gait expressed in the body frame at heading theta0."""
    R = rotation3(theta0)
    return np.concatenate([R.T @ g.K1, R.T @ g.K2])


# ---------------------------------------------------------------------------------------------
# the structural fact behind Procedure 2's limit


GEOMS = {
    "paper": PAPER_GEOMETRY,
    "long_links": Geometry(link_length=3.0, wheel_offset=1.0),
    "odd": Geometry(body_radius=0.8, link_length=1.5, wheel_offset=0.6),
    "d_eq_L": Geometry(body_radius=1.3, link_length=1.1, wheel_offset=1.1),
}


@pytest.mark.parametrize("name", list(GEOMS))
def test_hinge_rows_are_root_rows_scaled_per_branch(name, rng):
    geom = GEOMS[name]
    G1_ref = None
    c_all = []
    for _ in range(12):
        xi = rng.uniform(-np.pi, np.pi, geom.n_state)  # theta0 too: the matrices are taken at theta0 = 0
        G1, G2 = reshape.first_order_matrices(geom, xi, EPS)
        assert G1.shape == (3, 3) and G2.shape == (3, 3)
        # eq. (28): linearly independent root rows (any root change is reachable)
        assert abs(np.linalg.det(G1)) > 1e-3 * np.max(np.abs(G1)) ** 3
        # G1 is constant: the same at every state
        if G1_ref is None:
            G1_ref = G1
        np.testing.assert_allclose(G1, G1_ref, rtol=0, atol=1e-14)
        # c from one column with nonzero entries; then every column must obey G2 = diag(c) G1
        j = int(np.argmax(np.abs(G1).min(axis=0)))
        assert np.all(np.abs(G1[:, j]) > 1e-3 * np.max(np.abs(G1)))
        c = G2[:, j] / G1[:, j]
        np.testing.assert_allclose(G2, c[:, None] * G1, rtol=0, atol=1e-12 * np.max(np.abs(G2)))
        # the scale in closed form: c_i = -(L/d)(1 + cos phi_i2) (it depends on the branch's hinge alone)
        np.testing.assert_allclose(
            c, -(geom.link_length / geom.wheel_offset) * (1 + np.cos(xi[3:6])), rtol=0, atol=1e-12
        )
        c_all.append(c)
    # not a degenerate check: the hinge matrix really varies with phi
    assert np.ptp(np.array(c_all)) > 0.5


def test_first_order_matrices_predict_the_simulated_cycle(rng):
    """pi eps^2 [g12 g23 g31] is the one-cycle shape change to first order: the simulated change of a
    kappa = e_j gait (rotated into the world at the state's heading) approaches it with error O(eps)."""
    xi = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3), [0.4, -0.3, 1.1]])
    rel = {}
    for eps in (0.04, 0.01):
        G1, G2 = reshape.first_order_matrices(PAPER_GEOMETRY, xi, eps)
        errs = []
        for j in range(3):
            k = np.zeros(3)
            k[j] = 1.0
            g = reshape.world_gait(Gait.from_kappa(Kappa.from_pairs(k), eps), xi[8])
            d = simulate(PAPER_GEOMETRY, xi, g, 1, case=CASE1).xi_end - xi
            errs.append(np.max(np.abs(d[:6] - np.concatenate([G1 @ k, G2 @ k]))) / np.max(np.abs(G1 @ k)))
        rel[eps] = max(errs)
    assert rel[0.01] < 0.1
    assert rel[0.01] < 0.35 * rel[0.04]  # O(eps) relative error: 4x smaller eps, about 4x smaller error


# ---------------------------------------------------------------------------------------------
# the per-cycle exact solve


def _solver_states(rng) -> list[np.ndarray]:
    out = [XI0.copy()]
    for _ in range(2):
        # hinges away from -pi (there c_i -> 0 and the hinge rows lose rank)
        out.append(
            np.concatenate(
                [
                    rng.uniform(-np.pi, np.pi, 3),
                    rng.uniform(-2.0, 2.0, 3),
                    rng.uniform(-2, 2, 2),
                    rng.uniform(-np.pi, np.pi, 1),
                ]
            )
        )
    return out


@pytest.mark.parametrize("rows", ["roots", "hinges"])
def test_solver_cycle_does_the_wanted_change(rows, rng):
    solver = reshape._Solver(PAPER_GEOMETRY, EPS, OMEGA, 48)
    sl = slice(0, 3) if rows == "roots" else slice(3, 6)
    for xi in _solver_states(rng):
        want = rng.uniform(-0.03, 0.03, 3)
        d = solver.solve(xi, want, rows)
        res = simulate(PAPER_GEOMETRY, xi, d.gait, 1, case=CASE1)  # its own step count
        assert res.status == "ok"
        np.testing.assert_allclose(res.xi_end[sl] - xi[sl], want, rtol=0, atol=1e-9)
        # the pose returns (int u dt = 0 over a cycle)
        assert np.max(np.abs(res.xi_end[6:] - xi[6:])) < 1e-12
        # the design's own prediction of the end state is the simulated one
        np.testing.assert_allclose(d.xi_next, res.xi_end, rtol=0, atol=1e-9)
        # the returned kappa is the body-frame kappa of the world gait it runs
        np.testing.assert_allclose(
            kappa_of(*np.split(body_frame(d.gait, xi[8]), 2)).pairs, d.kappa.pairs, rtol=1e-9, atol=1e-12
        )


def test_world_gait_is_rotation_covariant(rng):
    body = Gait(rng.normal(size=3), rng.normal(size=3), 0.15, 1.3)
    shape = np.concatenate([rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.5, 2.5, 3)])
    th = 1.1
    xa = np.concatenate([shape, [0.5, -0.7, th]])
    xb = np.concatenate([shape, [0.5, -0.7, 0.0]])
    ga = reshape.world_gait(body, th)
    ra = simulate(PAPER_GEOMETRY, xa, ga, 1, case=CASE1, steps_per_cycle=64)
    rb = simulate(PAPER_GEOMETRY, xb, body, 1, case=CASE1, steps_per_cycle=64)
    np.testing.assert_allclose(ra.xi_end[:6] - xa[:6], rb.xi_end[:6] - xb[:6], rtol=0, atol=1e-10)
    # the whole trajectory: the same shape, and the pose excursion rotated by theta0
    np.testing.assert_allclose(ra.xi[:, :6], rb.xi[:, :6], rtol=0, atol=1e-10)
    R2 = rotation3(th)[:2, :2]
    np.testing.assert_allclose(ra.xi[:, 6:8] - xa[6:8], (rb.xi[:, 6:8] - xb[6:8]) @ R2.T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ra.xi[:, 8] - th, rb.xi[:, 8], rtol=0, atol=1e-10)
    # a world gait is a rotation of the body one (same epsilon, omega, kappa up to the frame)
    assert (ga.epsilon, ga.omega) == (body.epsilon, body.omega)
    np.testing.assert_allclose(body_frame(ga, th), np.concatenate([body.K1, body.K2]), atol=1e-14)
    # and the rotation matters: the unrotated body gait at heading th does something else
    rc = simulate(PAPER_GEOMETRY, xa, body, 1, case=CASE1, steps_per_cycle=64)
    assert np.max(np.abs((rc.xi_end[:6] - xa[:6]) - (rb.xi_end[:6] - xb[:6]))) > 1e-4


# ---------------------------------------------------------------------------------------------
# the exact method


@pytest.fixture(scope="module")
def exact_paper():
    r = reshape.exact_reshape(PAPER_GEOMETRY, XI0, np.zeros(6), EPS, OMEGA, 300)
    sched, dist, reached, warns = r.schedule, r.distances, r.reached, r.warnings
    res = simulate(PAPER_GEOMETRY, XI0, sched, case=CASE1)
    return types.SimpleNamespace(schedule=sched, dist=dist, reached=reached, warnings=warns, res=res)


def test_exact_reshape_reaches_the_paper_target(exact_paper):
    e = exact_paper
    assert e.reached is True
    assert 1 <= len(e.schedule) <= 300
    assert e.res.status == "ok" and e.res.cycles == len(e.schedule)
    # the simulator, not the design, says where the shape ends
    assert shape_error(e.res.xi_end, np.zeros(6)) <= 1e-3
    assert e.dist["ref"][-1] <= 1e-3
    assert len(e.dist["ref"]) == len(e.schedule) + 1
    assert e.dist["ref"][0] == pytest.approx(shape_error(XI0, np.zeros(6)))
    # the pose never moves
    assert np.max(np.abs(e.res.poincare[:, 6:])) < 1e-9
    # the design's per-cycle distances are those of the simulated run
    sim = [shape_error(x, np.zeros(6)) for x in e.res.poincare]
    np.testing.assert_allclose(e.dist["ref"], sim, rtol=0, atol=1e-8)


def test_exact_reshape_gains_bounded(exact_paper):
    K = np.array([body_frame(g, 0.0) for g in exact_paper.schedule])
    assert np.max(np.abs(K)) <= 7.0 + 1e-12  # max_gain default
    for g in exact_paper.schedule:
        assert (g.epsilon, g.omega) == (EPS, OMEGA)


def test_exact_reshape_respects_a_tighter_gain_bound(exact_paper):
    """max_gain = 4 binds here (the unconstrained run goes above 4) and the target is still reached."""
    assert np.max(np.abs([body_frame(g, 0.0) for g in exact_paper.schedule])) > 4.0
    r = reshape.exact_reshape(PAPER_GEOMETRY, XI0, np.zeros(6), EPS, OMEGA, 300, max_gain=4.0)
    sched, reached = r.schedule, r.reached
    assert np.max(np.abs([body_frame(g, 0.0) for g in sched])) <= 4.0 + 1e-12
    res = simulate(PAPER_GEOMETRY, XI0, sched, case=CASE1)
    assert reached is True and shape_error(res.xi_end, np.zeros(6)) <= 1e-3


def test_exact_reshape_second_target_at_a_heading():
    """Another reachable target, from phi = 0 at a non-zero pose and heading (the gains are solved in the body
    frame and rotated into the world)."""
    target = np.array([0.3, -0.2, 0.5, -0.4, 0.6, 0.1])
    xi0 = np.concatenate([np.zeros(6), [0.3, -0.2, 0.7]])
    r = reshape.exact_reshape(PAPER_GEOMETRY, xi0, target, EPS, OMEGA, 300, max_gain=5.0)
    sched, reached = r.schedule, r.reached
    assert reached is True and len(sched) <= 300
    res = simulate(PAPER_GEOMETRY, xi0, sched, case=CASE1)
    assert shape_error(res.xi_end, target) <= 1e-3
    assert np.max(np.abs(res.poincare[:, 6:] - xi0[6:])) < 1e-9
    assert np.max(np.abs([body_frame(g, 0.7) for g in sched])) <= 5.0 + 1e-12


def test_exact_reshape_unreachable_budget():
    r = reshape.exact_reshape(PAPER_GEOMETRY, XI0, np.zeros(6), EPS, OMEGA, 4)
    sched, dist, reached = r.schedule, r.distances, r.reached
    assert reached is False
    assert len(sched) == 4
    res = simulate(PAPER_GEOMETRY, XI0, sched, case=CASE1)
    assert shape_error(res.xi_end, np.zeros(6)) > 1e-3
    assert dist["ref"][-1] == pytest.approx(shape_error(res.xi_end, np.zeros(6)), abs=1e-8)


# ---------------------------------------------------------------------------------------------
# Procedure 2 on the paper's scenario (one run, shared)


def _run_p2(xi0: np.ndarray):
    sc = load_scenario(PAPER_RESHAPE)
    geom = sc.geometry()
    target = np.array(sc.reshape.target_shape, dtype=float)
    assert (sc.gait.epsilon, sc.gait.omega, sc.gait.cycles, sc.reshape.hinge_vicinity) == (EPS, OMEGA, 120, SHARP)
    k_a = reshape.approach_cycles(sc.reshape.approach_cycles, sc.gait.cycles)
    assert k_a == 20  # the default split: a short M1 approach, a long M2 transfer
    p2 = reshape.procedure2(geom, xi0, target, sc.reshape.hinge_vicinity, EPS, OMEGA, cycles=sc.gait.cycles)
    sched, phases, dist, warns, plan = p2.schedule, p2.phases, p2.distances, p2.warnings, p2.plan
    res = simulate(geom, xi0, sched, case=CASE1)
    return types.SimpleNamespace(
        geom=geom,
        xi0=xi0,
        target=target,
        schedule=sched,
        phases=phases,
        dist=dist,
        warnings=warns,
        plan=plan,
        res=res,
        k_a=k_a,
    )


@pytest.fixture(scope="module")
def paper_p2():
    xi0 = load_scenario(PAPER_RESHAPE).xi0()
    np.testing.assert_array_equal(xi0, XI0)  # the scenario is the paper's problem
    return _run_p2(xi0)


@pytest.fixture(scope="module")
def paper_p2_ulps():
    """The same problem from a start moved by a few ulps (what another machine's rounding does)."""
    return _run_p2(XI0 * (1 + ULPS * np.array([1, -2, 3, -1, 2, -3, 0, 0, 0])))


def _assert_p2_reaches(p):
    assert len(p.schedule) == 120 and p.res.status == "ok" and p.res.cycles == 120
    P = p.res.poincare
    # the plan converged: the switch lies on M2 to the planner's tolerance (1e-9), so the simulated run ends on
    # the target to that and the integration's accuracy (the simulator takes its own step count)
    assert p.plan["plan_converged"] is True and p.plan["plan_stop"] == "converged"
    assert p.plan["switch_residual"] < 1e-9
    assert shape_error(P[-1], p.target) <= 1e-8
    # the hinges land on phi_.2^ref
    assert np.max(np.abs(wrap(P[-1, 3:6] - p.target[3:6]))) < 1e-8
    # the pose never moves
    assert np.max(np.abs(P[:, 6:] - P[0, 6:])) < 1e-9


@numerics
def test_procedure2_final_shape(paper_p2):
    """With the exact Jacobian and damped steps the switch onto M2 is solved: the long transfer's O(eps^3)
    drift, steered by phi_.1^M and the waypoint, carries the roots onto phi_.1^ref."""
    _assert_p2_reaches(paper_p2)


@numerics
def test_procedure2_final_shape_survives_ulps(paper_p2, paper_p2_ulps):
    """A few ulps on the start change neither the verdict nor the plan beyond rounding's reach."""
    _assert_p2_reaches(paper_p2_ulps)
    for key in ("phi1_M", "waypoint", "switch_hinges"):
        np.testing.assert_allclose(paper_p2_ulps.plan[key], paper_p2.plan[key], rtol=0, atol=1e-6)


def test_procedure2_phases_and_switch(paper_p2):
    p = paper_p2
    assert p.phases == {"M1 approach": 0, "M2 transfer": 20}
    P = p.res.poincare
    # at the switch the hinges are near phi_.2^# (M1 reached)
    assert np.max(np.abs(wrap(P[p.k_a, 3:6] - SHARP))) < 0.3
    # they started far from it: phase A did move them
    assert np.max(np.abs(wrap(P[0, 3:6] - SHARP))) > 1.0
    # phase A is exact: the roots pass through the waypoint at half-way and end on phi_.1^M
    np.testing.assert_allclose(P[p.k_a // 2, :3], p.plan["waypoint"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(P[p.k_a, :3], p.plan["phi1_M"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(P[p.k_a, 3:6], p.plan["switch_hinges"], rtol=0, atol=1e-9)


def test_procedure2_exact_plan_beats_the_first_order_plan(paper_p2):
    p = paper_p2
    plan = p.plan
    assert plan["switch_residual"] < 1e-6 * plan["switch_residual_first_order_plan"]
    # the residual is the final root error (the hinges land exactly), as the simulator measures it
    root_err = float(np.max(np.abs(wrap(p.res.xi_end[:3] - p.target[:3]))))
    assert plan["switch_residual"] == pytest.approx(root_err, abs=1e-9)
    assert shape_error(p.res.xi_end, p.target) == pytest.approx(root_err, abs=1e-9)
    # solved to tolerance in a few trial plans: no warning about the switch
    assert 1 <= plan["plan_iterations"] <= 40
    assert not any("switch onto M2" in w for w in p.warnings)


def test_procedure2_switch_jacobian_is_exact():
    """dr/dp of the plan's residual (forward sensitivities and the implicit function theorem through every
    cycle) against central differences of the plan itself (h = 1e-5: truncation ~1e-10, the inner solves' noise
    1e-11 / h ~ 1e-6 of the entries), at the first-order plan of the default problem."""
    planner, p0 = reshape._first_plan(PAPER_GEOMETRY, XI0, np.zeros(6), np.full(3, SHARP), EPS, OMEGA, 20, 100)
    r, plan, J = planner.residual(p0, np.zeros(3), sens=True)
    assert planner.exact(plan) and J.shape == (3, 6)
    h = 1e-5
    Jc = np.stack(
        [
            (planner.residual(p0 + h * e, np.zeros(3))[0] - planner.residual(p0 - h * e, np.zeros(3))[0]) / (2 * h)
            for e in np.eye(6)
        ],
        axis=1,
    )
    np.testing.assert_allclose(J, Jc, rtol=0, atol=1e-6 * np.max(np.abs(J)))
    # not a vacuous check: r does depend on p, on three independent directions
    assert np.linalg.svd(J, compute_uv=False)[-1] > 0.01


def test_lm_step_solves_the_damped_normal_equations(rng):
    """The truncated-SVD step is the damped least-squares step (J^T J + mu I) s = -J^T r on full rank, and drops
    the directions whose singular values fall below the fixed cut RANK_CUT (there it must not grow)."""
    J, r = rng.normal(size=(3, 6)), rng.normal(size=3)
    for mu in (1e-6, 0.1, 10.0):
        s = reshape._lm_step(J, r, mu)
        np.testing.assert_allclose((J.T @ J + mu * np.eye(6)) @ s, -J.T @ r, rtol=0, atol=1e-12)
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    sv[-1] = 0.1 * reshape.RANK_CUT * sv[0]  # one direction below the cut
    Jc = U @ np.diag(sv) @ Vt
    s = reshape._lm_step(Jc, r, 1e-30)
    assert abs(Vt[-1] @ s) < 1e-12 * np.linalg.norm(s)
    np.testing.assert_allclose(Vt[:2] @ s, -(U[:, :2].T @ r) / sv[:2], rtol=1e-9)


def test_procedure2_replay(paper_p2):
    """The schedule alone reproduces the designed run: the design's per-cycle distances are those of an
    independent simulation, which is converged in its step count."""
    p = paper_p2
    P = p.res.poincare
    fine = simulate(p.geom, p.xi0, p.schedule, case=CASE1, steps_per_cycle=2 * p.res.steps_per_cycle)
    np.testing.assert_allclose(fine.xi_end, p.res.xi_end, rtol=0, atol=1e-9)
    ref = [shape_error(x, p.target) for x in P]
    m1 = [float(np.max(np.abs(wrap(x[3:6] - SHARP)))) for x in P]
    np.testing.assert_allclose(p.dist["ref"], ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p.dist["M1"], m1, rtol=0, atol=1e-9)
    assert p.dist["M2"][-1] == pytest.approx(float(np.max(np.abs(P[-1, :3] - p.target[:3]))), abs=1e-9)


def test_run_scenario_paper_matches_procedure2(paper_p2, monkeypatch):
    """run_scenario hands the scenario to procedure2 (k_a = cycles // 6 by default) and simulates its schedule."""
    p = paper_p2
    calls = {}

    def fake(geom, xi0, target, sharp, eps, om, **kw):
        calls.update(k_a=kw["k_a"], k_b=kw["k_b"], sharp=sharp, eps=eps, om=om)
        return reshape.Procedure2Result(p.schedule, p.phases, p.dist, list(p.warnings), p.plan)

    monkeypatch.setattr(reshape, "procedure2", fake)
    run = reshape_run.run_reshape(load_scenario(PAPER_RESHAPE))
    assert calls == {"k_a": 20, "k_b": 100, "sharp": SHARP, "eps": EPS, "om": OMEGA}
    np.testing.assert_allclose(run.result.xi_end, p.res.xi_end, rtol=0, atol=1e-12)
    assert run.final_shape_error == pytest.approx(shape_error(p.res.xi_end, p.target), abs=1e-12)
    # the plan converged, so the run ends on the target within reshape.tolerance (1e-3): "ok", and said so
    assert run.pose_drift < 1e-9 and run.status == "ok" and run.method == "paper"
    assert "converged" in run.message and f"{run.final_shape_error:.2e}" in run.message
    assert run.as_json()["plan_converged"] is True
    assert run.phases == {"M1 approach": 0, "M2 transfer": 20}


# ---------------------------------------------------------------------------------------------
# Fig. 5: the open-loop gait kappa_12 = 0.5


FIG5_STARTS = [[2.0, 0.5, -1.5], [-1.0, 1.5, 0.0], [0.5, -2.0, 1.0]]


@pytest.fixture(scope="module")
def fig5_runs():
    g = Gait.from_kappa(Kappa(k12=0.5, k23=0.0, k31=0.0), EPS, OMEGA)
    out = []
    for h0 in FIG5_STARTS:
        xi = np.concatenate([np.zeros(3), h0, np.zeros(3)])
        out.append(simulate(PAPER_GEOMETRY, xi, g, 300, case=CASE1))
    return out


def test_fig5_scenario_is_this_gait(fig5_runs):
    run = reshape_run.run_reshape(load_scenario(FIG5))
    assert run.method == "open loop" and run.phases == {"open loop": 0}
    k = run.schedule[0].kappa
    assert (k.k12, k.k23, k.k31) == pytest.approx((0.5, 0.0, 0.0), abs=1e-12)
    assert len(run.schedule) == 300
    np.testing.assert_allclose(run.result.poincare, fig5_runs[0].poincare, rtol=0, atol=1e-12)


def test_fig5_hinges_gather_near_minus_pi(fig5_runs):
    finals = []
    for r in fig5_runs:
        assert r.status == "ok" and r.cycles == 300
        d = wrap(r.poincare[:, 3:6] + np.pi)  # distance to -pi, signed
        spread = np.ptp(d, axis=1)
        assert spread[0] > 3.0
        assert spread[-1] < 0.05 * spread[0]  # the spread shrinks
        assert spread[-1] < spread[150] < spread[50]
        assert np.max(np.abs(d[-1])) < 0.3  # all near -pi after 300 cycles
        finals.append(r.poincare[-1, 3:6])
        # the pose returns after every cycle
        assert np.max(np.abs(r.poincare[:, 6:])) < 1e-9
    # a common value, whatever the start
    assert np.max(np.abs(wrap(np.array(finals) + np.pi))) < 0.3


def test_fig5_approach_is_monotone_and_creeping(fig5_runs):
    """-pi is a double root (c_i = -2(1 + cos phi_i2) ~ -(phi_i2 + pi)^2): the hinges fall monotonically,
    reach -pi's neighbourhood from above and creep (step ~ distance squared, not ~ distance)."""
    for r in fig5_runs:
        h = np.unwrap(r.poincare[:, 3:6], axis=0)
        assert np.all(np.diff(h, axis=0) < 0)  # every hinge falls, every cycle
        d = wrap(r.poincare[:, 3:6] + np.pi)
        late = d[150:]
        assert np.all(late > 0)  # from one side, never crossing -pi
        step = np.diff(late, axis=0)
        assert np.all(step < 0)
        q = step / late[:-1] ** 2
        assert np.all((q > -0.05) & (q < -0.003)), (q.min(), q.max())
        # a simple root would contract by a fixed factor per cycle; here the relative step is tiny
        assert np.max(np.abs(step[-1] / late[-2])) < 0.01


def test_fig5_follows_the_first_order_invariant(fig5_runs):
    """Integrating dphi_i2 = -(L/d)(1 + cos phi_i2) dphi_i1: tan(phi_i2 / 2) + 2 phi_i1 stays (to first order)
    constant. With the simulated roots it predicts the simulated hinges to O(eps) over all 300 cycles."""
    for r in fig5_runs:
        P = r.poincare
        c0 = np.tan(P[0, 3:6] / 2) + 2 * P[0, :3]
        pred = 2 * np.arctan(c0 - 2 * P[:, :3])
        e = np.abs(wrap(pred - P[:, 3:6]))
        assert np.max(e) < 0.15
        assert np.max(e[-1]) < 0.03


def _even_split(xi0: np.ndarray):
    return reshape.procedure2(Geometry(), xi0, np.zeros(6), SHARP, EPS, OMEGA, k_a=60, k_b=60)


def _assert_even_split_limit(r):
    """The properties of the 60 + 60 plan that do not depend on rounding: its switch solve stalls (it is not
    converged, and says so), yet ends below the first-order plan's residual, and the run ends short of
    reshape.tolerance = 1e-3 (the README's table).  Its digits are where the planner stalled: not pinned."""
    dist, warns, plan = r.distances, r.warnings, r.plan
    assert plan["plan_converged"] is False and plan["plan_stop"] in ("stalled", "no improving step", "max_iter")
    assert any("solved only to" in w for w in warns)
    assert 1e-3 < dist["ref"][-1] < plan["switch_residual_first_order_plan"]
    assert plan["switch_residual"] == pytest.approx(dist["ref"][-1], abs=1e-9)


@numerics
def test_an_even_split_shows_the_first_order_limit():
    """With the phases split evenly (60 + 60) the transfer has too few cycles near phi_.2^# for its O(eps^3)
    drift to carry the roots onto phi_ref: the switch solve stalls where an inner solve changes branch, and the
    run ends off the target (the README's table), against a converged plan for the default 20 + 100."""
    _assert_even_split_limit(_even_split(XI0))


@numerics
def test_an_even_split_shows_the_first_order_limit_survives_ulps():
    _assert_even_split_limit(_even_split(XI0 * (1 + ULPS * np.array([1, -2, 3, -1, 2, -3, 0, 0, 0]))))
