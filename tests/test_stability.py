"""Limit-cycle analysis: first-order equilibria (eq. (19)-(22), (25), (29)) and the exact periodic orbit.

Each result is checked by a second route: roots by direct evaluation of the bracket and by counting
sign changes on a dense grid, the linearisation by finite differences, Newton's fixed point by the
ordinary simulator, the Floquet multipliers by the contraction of a simulated sequence.
"""

from __future__ import annotations

import numpy as np
import pytest

from trident_cli.analysis import stability as sb
from trident_cli.dynamics.simulate import simulate
from trident_cli.model import lie
from trident_cli.model.gait import Gait, Kappa
from trident_cli.model.geometry import Geometry, wrap

GEOM = Geometry()
PHI1 = np.array([np.pi / 2, 0.0, -np.pi / 2])
PAPER = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0)
FIG5 = Gait.from_kappa(Kappa(0.5, 0.0, 0.0), 0.1, 1.0)


def delta_direct(geom, phi1, gait, case, hinge, theta0=0.0):
    """pi eps^2 [g_bar1, g_bar2]^{phi_.2} by lie.evaluate: a route that does not go through stability."""
    hinge = np.asarray(hinge, dtype=float)
    if hinge.ndim == 2:  # a batch (3, M)
        m = hinge.shape[1]
        xi = np.vstack([np.repeat(phi1[:, None], m, 1), hinge, np.zeros((2, m)), np.full((1, m), theta0)])
    else:
        xi = np.concatenate([phi1, hinge, [0.0, 0.0, theta0]])
    br = lie.evaluate(lie.area_bracket(geom, gait.K1, gait.K2, case), xi)
    return np.pi * gait.epsilon**2 * br[3 : geom.n_shape]


@pytest.fixture(scope="module")
def paper_eqs():
    return sb.first_order_equilibria(GEOM, PHI1, PAPER, 2)


def test_paper_equilibrium_is_pi_over_3_and_stable(paper_eqs):
    stable = [e for e in paper_eqs if e.stable]
    assert len(stable) == 1
    np.testing.assert_allclose(stable[0].hinge, [np.pi / 3, 0.0, -np.pi / 3], atol=1e-12)
    assert stable[0].spectral_radius < 1
    # the paper prints [1.05, 0, -1.05]
    np.testing.assert_allclose(stable[0].hinge, [1.05, 0.0, -1.05], atol=3e-3)


def test_every_equilibrium_is_a_root(paper_eqs):
    for e in paper_eqs:
        assert np.max(np.abs(delta_direct(GEOM, PHI1, PAPER, 2, e.hinge))) < 1e-10
        assert e.residual < 1e-12


@pytest.mark.parametrize(
    "case,gait,phi1",
    [
        (2, PAPER, PHI1),
        (1, FIG5, np.zeros(3)),
        (2, Gait([0.3, -0.2, 0.5], [0.1, 0.4, -0.3], 0.15, 1.0), PHI1),
        (1, Gait([0.2, 0.5, -0.1], [-0.3, 0.1, 0.6], 0.1, 1.3), np.array([0.4, -0.3, 0.9])),
    ],
)
def test_roots_are_complete(case, gait, phi1):
    """Each branch's simple roots equal the sign changes of Delta on a dense grid (an independent count)."""
    eqs = sb.first_order_equilibria(GEOM, phi1, gait, case)
    # a periodic grid offset by an irrational fraction of a step, so that no root sits on a node
    m = 4000
    grid = -np.pi + (np.arange(m) + 1 / np.sqrt(2)) * 2 * np.pi / m
    vals = delta_direct(GEOM, phi1, gait, case, np.vstack([grid, grid, grid]))
    for i in range(3):
        found = {round(float(e.hinge[i]), 6): e.multiplicity[i] for e in eqs}
        simple = [t for t, mult in found.items() if mult == 1]
        s = np.sign(vals[i])
        changes = int(np.sum(s * np.roll(s, -1) < 0))  # sign changes around the circle
        assert changes == len(simple), (i, found, changes)


def test_linearisation_against_finite_differences(paper_eqs):
    for e in paper_eqs:
        h = 1e-6
        J = np.stack(
            [
                (
                    delta_direct(GEOM, PHI1, PAPER, 2, e.hinge + h * v)
                    - delta_direct(GEOM, PHI1, PAPER, 2, e.hinge - h * v)
                )
                / (2 * h)
                for v in np.eye(3)
            ],
            axis=1,
        )
        rho_fd = np.max(np.abs(np.linalg.eigvals(np.eye(3) + J)))
        assert abs(rho_fd - e.spectral_radius) < 1e-7
        # the hinges decouple (Case 2): A is diagonal
        assert np.max(np.abs(J - np.diag(np.diag(J)))) < 1e-7


def test_fig5_double_root_is_marginal():
    eqs = sb.first_order_equilibria(GEOM, np.zeros(3), FIG5, 1)
    folded = [e for e in eqs if np.all(np.abs(np.abs(e.hinge) - np.pi) < 1e-9)]
    assert folded, [e.hinge for e in eqs]
    e = folded[0]
    assert e.multiplicity == (2, 2, 2)
    assert e.verdict == "marginal" and not e.stable
    assert abs(e.spectral_radius - 1.0) <= 1e-9
    # a double root: Delta keeps its sign on both sides and vanishes quadratically
    for d in (1e-2, 1e-3):
        lo = delta_direct(GEOM, np.zeros(3), FIG5, 1, np.full(3, -np.pi + d))
        hi = delta_direct(GEOM, np.zeros(3), FIG5, 1, np.full(3, np.pi - d))
        assert np.all(np.sign(lo) == np.sign(hi))
    r1 = np.abs(delta_direct(GEOM, np.zeros(3), FIG5, 1, np.full(3, -np.pi + 1e-2)))
    r2 = np.abs(delta_direct(GEOM, np.zeros(3), FIG5, 1, np.full(3, -np.pi + 1e-3)))
    np.testing.assert_allclose(r1 / r2, 100.0, rtol=0.05)


def test_verdict_thresholds():
    assert sb.verdict(1.0) == "marginal"
    assert sb.verdict(1.0 + 5e-10) == "marginal"
    assert sb.verdict(1.0 - 2e-9) == "stable"
    assert sb.verdict(1.0 + 2e-9) == "unstable"


@pytest.fixture(scope="module")
def paper_orbit(paper_eqs):
    return sb.exact_periodic_orbit(GEOM, PHI1, PAPER, sb.nearest_stable(paper_eqs, np.zeros(3)).hinge)


def test_newton_fixed_point_is_a_fixed_point_of_the_simulator(paper_orbit):
    assert paper_orbit.converged
    xi0 = np.concatenate([PHI1, paper_orbit.hinge, np.zeros(3)])
    r = simulate(GEOM, xi0, PAPER, 1, 2, cycle_tol=1e-13)
    assert np.max(np.abs(wrap(r.poincare[1, 3:6] - paper_orbit.hinge))) < 1e-9
    # CONVENTIONS.md: about 0.28 rad off the first-order phi_22* = 0 at eps = 0.2
    assert 0.25 < paper_orbit.hinge[1] < 0.31


def test_multipliers_real_and_match_the_contraction_of_a_simulated_sequence(paper_orbit):
    m = paper_orbit.multipliers
    assert np.max(np.abs(np.imag(m))) < 1e-12  # the hinge block is diagonal: real multipliers
    assert np.max(np.abs(paper_orbit.monodromy - np.diag(np.diag(paper_orbit.monodromy)))) < 1e-12
    xi0 = np.concatenate([PHI1, paper_orbit.hinge + np.array([0.05, -0.04, 0.03]), np.zeros(3)])
    r = simulate(GEOM, xi0, PAPER, 160, 2)
    d = np.linalg.norm(wrap(r.poincare[:, 3:6] - paper_orbit.hinge), axis=1)
    rate = (d[150] / d[100]) ** (1 / 50)
    np.testing.assert_allclose(rate, np.max(np.abs(m)), atol=2e-4)
    # each branch contracts at its own multiplier (decoupled hinges)
    for i in range(3):
        di = np.abs(wrap(r.poincare[:, 3 + i] - paper_orbit.hinge[i]))
        np.testing.assert_allclose((di[60] / di[40]) ** (1 / 20), abs(m[i]), atol=2e-4)


def test_monodromy_against_finite_differences_of_the_map(paper_orbit):
    h0 = paper_orbit.hinge
    _, J, _ = sb.hinge_poincare_map(GEOM, PHI1, h0, PAPER, steps=32)
    h = 1e-6
    Jfd = np.stack(
        [
            (
                sb.hinge_poincare_map(GEOM, PHI1, h0 + h * e, PAPER, steps=32)[0]
                - sb.hinge_poincare_map(GEOM, PHI1, h0 - h * e, PAPER, steps=32)[0]
            )
            / (2 * h)
            for e in np.eye(3)
        ],
        axis=1,
    )
    np.testing.assert_allclose(J, Jfd, atol=1e-8)


def test_first_order_and_exact_approach_each_other_as_eps_shrinks():
    """The fixed points' difference shrinks about linearly in eps; the multipliers' like eps^3."""
    diffs, mdiffs = [], []
    epss = [0.2, 0.1, 0.05, 0.025]
    for eps in epss:
        gait = Gait(PAPER.K1, PAPER.K2, eps, 1.0)
        st = sb.nearest_stable(sb.first_order_equilibria(GEOM, PHI1, gait, 2), np.zeros(3))
        orb = sb.exact_periodic_orbit(GEOM, PHI1, gait, st.hinge)
        assert orb.converged
        diffs.append(np.max(np.abs(wrap(orb.hinge - st.hinge))))
        mdiffs.append(np.max(np.abs(np.sort(np.abs(orb.multipliers)) - np.sort(np.abs(st.eigenvalues)))))
    slope = np.polyfit(np.log(epss), np.log(diffs), 1)[0]
    mslope = np.polyfit(np.log(epss), np.log(mdiffs), 1)[0]
    assert 0.9 < slope < 1.1, diffs
    assert 2.7 < mslope < 3.3, mdiffs


def test_exact_orbit_needs_case_2():
    assert sb.exact_unavailable_reason(1) is not None
    assert sb.exact_unavailable_reason(2) is None
