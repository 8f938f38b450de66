"""Translation: Procedure 1 (eq. (24), (25), (18)), its exact correction, the goal mode and centred gaits.

Truth here is the ordinary simulator: a designed gait is run and its measured motion compared with
the request; structural facts (the body motion depends on phi_.1 and the gait alone) are checked
by varying what must not matter.
"""

from __future__ import annotations

import numpy as np
import pytest

from trident_cli.control import translate as tr
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait, lead_in
from trident_cli.model.geometry import Geometry

GEOM = Geometry()
XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
PAPER = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0)


def angle_deg(a, b):
    return np.degrees(abs(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])))


@pytest.mark.parametrize("eps", [0.05, 0.1, 0.15])
@pytest.mark.parametrize("request_", [[0.02, 0.0], [0.0, 0.02], [-0.01, 0.015], [0.01, 0.01, 0.003]])
def test_designed_gait_moves_as_asked(eps, request_):
    req = np.zeros(3)
    req[: len(request_)] = request_
    d = tr.design(GEOM, XI0, req, eps)
    assert d.converged
    r = simulate(GEOM, XI0, d.gait, 3, 2, route="general")
    for k in range(3):
        meas = r.poincare[k + 1, 6:] - r.poincare[k, 6:]
        if k == 0:
            assert angle_deg(meas[:2], req[:2]) < 1.0
            assert abs(np.linalg.norm(meas[:2]) / np.linalg.norm(req[:2]) - 1) < 0.02
            assert abs(meas[2] - req[2]) < 1e-4
        # every cycle repeats the body-frame motion: rotated by the heading reached
        np.testing.assert_allclose(meas[2], req[2], atol=1e-9)


def test_first_order_design_alone_is_off():
    """Procedure 1 without the correction misses a 0.02-per-cycle request by several degrees."""
    d0 = tr.design(GEOM, XI0, [0.02, 0.0], 0.1, exact=False)
    meas = simulate(GEOM, XI0, d0.gait, 1, 2, route="general").poincare[1, 6:]
    assert angle_deg(meas[:2], [1.0, 0.0]) > 3.0
    # and its first-order prediction is the request itself
    np.testing.assert_allclose(d0.predicted[:2], [0.02, 0.0], atol=1e-12)


def test_paper_kappa_from_eq24():
    """(24) for alpha = (1, 0, 0) at eps = 0.2 gives kappa = (-3.36, 3.36, 0) (CONVENTIONS.md)."""
    k = tr.first_order_kappa(GEOM, XI0, [1.0, 0.0], 0.2)
    np.testing.assert_allclose([k.k12, k.k23, k.k31], [-3.363, 3.363, 0.0], atol=2e-3)


def test_eq24_depends_on_the_roots_only():
    M = tr.eq24_matrix(GEOM, XI0[:3], 0.2)
    xi = XI0.copy()
    xi[3:6] = [0.7, -1.2, 2.0]
    xi[6:] = [3.0, -1.0, 0.9]
    np.testing.assert_allclose(tr.eq24_matrix(GEOM, xi[:3], 0.2), M, atol=1e-14)


def test_body_motion_ignores_hinges_and_rotates_with_the_heading():
    d_ref = tr.exact_displacement(GEOM, XI0, PAPER)
    xi = XI0.copy()
    xi[3:6] = [0.9, -0.4, 1.7]
    np.testing.assert_allclose(tr.exact_displacement(GEOM, xi, PAPER), d_ref, atol=1e-10)
    th = 0.8
    xi[6:] = [2.0, -3.0, th]
    d = tr.exact_displacement(GEOM, xi, PAPER)
    c, s = np.cos(th), np.sin(th)
    np.testing.assert_allclose(d[:2], [c * d_ref[0] - s * d_ref[1], s * d_ref[0] + c * d_ref[1]], atol=1e-10)
    np.testing.assert_allclose(d[2], d_ref[2], atol=1e-10)


def test_design_respects_the_heading():
    xi = XI0.copy()
    xi[8] = 1.1
    d = tr.design(GEOM, xi, [0.0, -0.02], 0.1)
    meas = simulate(GEOM, xi, d.gait, 1, 2, route="general").poincare[1, 6:] - xi[6:]
    np.testing.assert_allclose(meas, [0.0, -0.02, 0.0], atol=1e-9)


def test_goal_mode_reaches_position_and_heading():
    goal = np.array([0.6, 0.4, 0.3])
    run = tr.run_goal(
        GEOM, XI0, goal, 0.1, 1.0, 100, tolerance=1e-3, heading_tolerance=1e-3, max_step=0.05, max_turn=0.05
    )
    assert run.reached
    end = run.result.xi_end
    assert np.linalg.norm(end[6:8] - goal[:2]) <= 1e-3
    assert abs(end[8] - goal[2]) <= 1e-3
    # bounded steps: no cycle moved more than max_step
    steps = np.linalg.norm(np.diff(run.result.poincare[:, 6:8], axis=0), axis=1)
    assert steps.max() <= 0.05 + 1e-9
    # the distance needs at least ceil(d / max_step) cycles, and the exact design needs no more than that + 1
    need = int(np.ceil(np.linalg.norm(goal[:2]) / 0.05))
    assert need <= run.result.cycles <= max(need, int(np.ceil(0.3 / 0.05))) + 1
    # the schedule re-simulates to the same end
    replay = simulate(GEOM, XI0, run.schedule, len(run.schedule), 2, route="general")
    np.testing.assert_allclose(replay.xi_end, end, atol=1e-9)


def test_goal_mode_not_reached_within_the_cycles():
    run = tr.run_goal(GEOM, XI0, np.array([5.0, 0.0]), 0.1, 1.0, 3, max_step=0.05)
    assert not run.reached
    assert run.result.cycles == 3
    np.testing.assert_allclose(run.errors[-1], 5.0 - 0.15, atol=1e-6)


def test_lead_in_moves_the_roots_to_the_loop_start():
    g, dur = lead_in(PAPER)
    assert dur == pytest.approx(np.pi)
    np.testing.assert_allclose(g.integral(dur), PAPER.epsilon * PAPER.K1, atol=1e-15)
    start = tr.start_of_cycles(GEOM, XI0, PAPER, True, 1e-3)
    np.testing.assert_allclose(start.xi[:3], XI0[:3] + PAPER.epsilon * PAPER.K1, atol=1e-9)
    # the loop is then centred on the initial posture: its mean over a cycle is phi_.1(0)
    ts = np.linspace(0, PAPER.period, 2001)[:-1]
    loop = start.xi[:3] + PAPER.integral(ts)
    np.testing.assert_allclose(loop.mean(axis=0), XI0[:3], atol=1e-12)


def test_centring_removes_the_drift():
    """Uncentred, the paper gait's first cycle drifts sideways (dy) and turns (dtheta0) by O(eps^3) against the
    first-order prediction [-0.1005, 0, 0] made at xi(0); with the loop centred on xi(0) (after the lead-in)
    the cycle realises that prediction's direction: the drift all but vanishes."""
    pred = np.array([-0.10052508, 0.0, 0.0])
    plain = tr.exact_displacement(GEOM, XI0, PAPER)
    start = tr.start_of_cycles(GEOM, XI0, PAPER, True, 1e-3)
    centred = tr.exact_displacement(GEOM, start.xi, PAPER)
    assert abs(plain[1]) > 0.03 and abs(plain[2]) > 0.015
    assert abs(centred[1]) < 1e-2 * abs(plain[1])
    assert abs(centred[2]) < 1e-6
    assert np.max(np.abs(centred - pred)) < 0.1 * np.max(np.abs(plain - pred))


def test_centred_design_is_exact_too():
    d = tr.design(GEOM, XI0, [0.02, 0.0], 0.1, centered=True)
    assert d.converged
    r = simulate(GEOM, d.cycle_start, d.gait, 2, 2, route="general")
    np.testing.assert_allclose(r.poincare[1, 6:] - r.poincare[0, 6:], [0.02, 0.0, 0.0], atol=1e-9)
