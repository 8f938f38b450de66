"""The kinematic model against independent truth.

The main second route is the plain geometry: the world positions of the wheels
(:func:`trident_cli.model.geometry.world_points`, which knows nothing of constraints), differentiated by
Richardson-extrapolated central differences.  A state velocity is right iff every wheel's sideways
velocity vanishes and the input part is the input (3N constraints + 3 inputs fix the 3N+3 rates).
"""

from __future__ import annotations

import numpy as np
import pytest

from trident_cli.dynamics import general
from trident_cli.model import autodiff as ad
from trident_cli.model import geometry as G
from trident_cli.model import kinematics as K
from trident_cli.model.geometry import PAPER_GEOMETRY, Geometry

CASES = [1, 2]


def wheel_sideways_fd(geom: Geometry, xi: np.ndarray, xidot: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Sideways velocity n . dW/dt of every wheel in the WORLD when the state moves with ``xidot``,
    from central differences of world positions along xi + t xidot, Richardson-extrapolated (O(h^4)).
    Returned in the joint order of the rows of A (row 3j+i = wheel of link (i, j))."""

    def vel(step):
        wp = G.world_points(geom, xi + step * xidot)["wheels"]
        wm = G.world_points(geom, xi - step * xidot)["wheels"]
        return (wp - wm) / (2 * step)

    v = (4 * vel(h / 2) - vel(h)) / 3  # (3, N, 2)
    head = G.world_points(geom, xi)["headings"]
    n = np.stack([-np.sin(head), np.cos(head)], axis=-1)
    s = np.einsum("ijk,ijk->ij", n, v)  # (3, N)
    return s.T.reshape(-1)  # joint by joint: row 3j + i


def branch_permutation(geom: Geometry) -> list[int]:
    """Indices putting joint-by-joint order into branch order (branch 1's joints, then branch 2's, ...)."""
    return [geom.joint_index(i, j) for i in range(3) for j in range(geom.N)]


def _input_part(geom, xidot, case):
    return xidot[geom.ix :] if case == 1 else xidot[:3]


@pytest.mark.parametrize("case", CASES)
def test_xi_dot_is_the_no_slip_motion(any_geom, case, rng, random_state):
    """The component route's xi_dot moves every wheel along its heading only (finite differences of the
    world wheel positions) and reproduces the input; a slightly wrong velocity is caught by the same check."""
    g = any_geom
    for _ in range(4):
        xi = random_state(g, rng, case)
        u = rng.normal(size=3)
        xd = np.array(K.xi_dot(g, list(xi), list(u), case))
        scale = np.max(np.abs(xd))
        side = wheel_sideways_fd(g, xi, xd)
        assert np.max(np.abs(side)) < 1e-9 * scale
        np.testing.assert_allclose(_input_part(g, xd, case), u, rtol=0, atol=1e-15)
        # the check has teeth: perturb one non-input rate by 1e-3 of the scale
        k = g.ix - 1 if case == 2 else 0
        bad = xd.copy()
        bad[k] += 1e-3 * scale
        assert np.max(np.abs(wheel_sideways_fd(g, xi, bad))) > 1e-4 * scale


def test_constraint_matrices_against_finite_differences(any_geom, rng):
    """Sideways wheel velocities (world, by finite differences) = A R^T wdot - B phidot for every direction:
    column k of that linear map is -B[:, k] for a shape rate and A R^T for a pose rate (eq. (1))."""
    g = any_geom
    n = g.n_shape
    for _ in range(3):
        xi = rng.uniform(-np.pi, np.pi, g.n_state)
        A, B = K.constraint_matrices(g, xi[:n])
        M = np.column_stack([wheel_sideways_fd(g, xi, e) for e in np.eye(g.n_state)])
        expected = np.hstack([-B, A @ K.rotation3(xi[n + 2]).T])
        np.testing.assert_allclose(M, expected, atol=1e-9)


def test_B_is_lower_triangular_per_branch_with_diagonal_minus_d(any_geom, rng):
    g = any_geom
    p = branch_permutation(g)
    for _ in range(5):
        phi = rng.uniform(-np.pi, np.pi, g.n_shape)
        _, B = K.constraint_matrices(g, phi)
        Bb = B[np.ix_(p, p)]
        for a in range(3):
            for b in range(3):
                blk = Bb[a * g.N : (a + 1) * g.N, b * g.N : (b + 1) * g.N]
                if a != b:
                    assert np.all(blk == 0.0), "B couples different branches"
                else:
                    assert np.all(np.triu(blk, 1) == 0.0), "B is not lower-triangular within a branch"
                    np.testing.assert_array_equal(np.diag(blk), -g.wheel_offset)
        # hence Case 1 is never singular: det B = (-d)^(3N) whatever the shape
        np.testing.assert_allclose(np.linalg.det(B), (-g.wheel_offset) ** g.n_shape, rtol=1e-10)


def test_case1_regular_even_at_case2_singular_postures(paper_geom, rng):
    """Case 1 works where Case 2 is singular (axles concurrent at P: phi_.1 = pi, wheels on the centre)."""
    xi = np.r_[np.pi, np.pi, np.pi, rng.uniform(-3, 3, 3), 0.2, -0.1, 0.7]
    assert K.singularity_margin(paper_geom, xi[:6]) < 1e-12
    u = rng.normal(size=3)
    xd = K.xi_dot_matrix(paper_geom, xi, u, 1)
    assert np.all(np.isfinite(xd))
    assert np.max(np.abs(wheel_sideways_fd(paper_geom, xi, xd))) < 1e-9 * np.max(np.abs(xd))


@pytest.mark.parametrize("case", CASES)
def test_three_routes_agree(any_geom, case, rng, random_state):
    """Matrix route (A, B, np.linalg.solve) = component route (forward substitution, Cramer) = compiled route."""
    g = any_geom
    f = general.rhs_function(g, case)
    for _ in range(6):
        xi = random_state(g, rng, case)
        u = rng.normal(size=3)
        ref = K.xi_dot_matrix(g, xi, u, case)
        comp = np.array(K.xi_dot(g, list(xi), list(u), case))
        fast = f(xi, u)
        scale = np.max(np.abs(ref))
        np.testing.assert_allclose(comp, ref, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("case", CASES)
def test_component_route_on_batches(any_geom, case, rng, random_state):
    """xi_dot runs on arrays of states (one array per component) with the same result as point by point."""
    g = any_geom
    X = np.stack([random_state(g, rng, case) for _ in range(7)], axis=-1)  # (n, M)
    u = rng.normal(size=3)
    # the input rows come back as the scalars u_a (documented: "components"), so broadcast them
    batch = np.array([np.broadcast_to(c, X.shape[1:]) for c in K.xi_dot(g, list(X), list(u), case)])
    single = np.stack([K.xi_dot_matrix(g, X[:, m], u, case) for m in range(X.shape[1])], axis=-1)
    np.testing.assert_allclose(batch, single, atol=1e-12 * np.max(np.abs(single)))


@pytest.mark.parametrize("case", CASES)
def test_linear_in_the_input(any_geom, case, rng, random_state):
    """Drift-free, input-affine (eq. (4), (8)): xi_dot(u) = F(xi) u with F the input fields."""
    g = any_geom
    xi = random_state(g, rng, case)
    F = K.input_fields(g, xi, case)
    assert F.shape == (g.n_state, 3)
    u = rng.normal(size=3)
    np.testing.assert_allclose(F @ u, K.xi_dot_matrix(g, xi, u, case), atol=1e-12 * np.max(np.abs(F)))
    np.testing.assert_allclose(K.g_fields(g, xi) if case == 1 else K.h_fields(g, xi), F)


def test_cases_are_the_same_system(any_geom, rng, random_state):
    """Both cases describe one robot under an input transformation: feeding Case 2 the root rates of a
    Case-1 motion gives the same state velocity, and vice versa."""
    g = any_geom
    for _ in range(4):
        xi = random_state(g, rng, 2)
        u1 = rng.normal(size=3)
        xd1 = K.xi_dot_matrix(g, xi, u1, 1)
        xd2 = K.xi_dot_matrix(g, xi, xd1[:3], 2)
        np.testing.assert_allclose(xd2, xd1, atol=1e-11 * np.max(np.abs(xd1)))
        u2 = rng.normal(size=3)
        xd2 = K.xi_dot_matrix(g, xi, u2, 2)
        np.testing.assert_allclose(K.xi_dot_matrix(g, xi, xd2[g.ix :], 1), xd2, atol=1e-11 * np.max(np.abs(xd2)))


def test_case2_body_twist_depends_on_root_angles_only(any_geom, rng, random_state):
    """R(theta0)^T h^w is independent of the hinge angles, theta0 and x, y (the proximal wheels alone fix the
    body twist), while h^w itself turns with theta0."""
    g = any_geom
    n = g.n_shape
    for _ in range(3):
        xi = random_state(g, rng, 2)
        H = K.h_fields(g, xi)
        body = K.rotation3(xi[n + 2]).T @ H[n:]
        xi2 = xi.copy()
        xi2[3:n] = rng.uniform(-np.pi, np.pi, n - 3)
        xi2[n:] = rng.uniform(-3, 3, 3)
        H2 = K.h_fields(g, xi2)
        np.testing.assert_allclose(K.rotation3(xi2[n + 2]).T @ H2[n:], body, atol=1e-12 * np.max(np.abs(body)))
        # and the world-frame h^w is not invariant (the test above is not vacuous)
        assert np.max(np.abs(H2[n:] - H[n:])) > 1e-3 * np.max(np.abs(H[n:]))


@pytest.mark.parametrize("route", ["autodiff", "finite-differences"])
def test_case2_branches_decouple(any_geom, route, rng, random_state):
    """In Case 2 the non-root joints of branch i move from phi_.1 and branch i's own angles alone:
    d(phidot_ij)/d(phi_kl) = 0 for k != i, l >= 2 (the hinge block is diagonal), and no shape rate depends
    on the pose."""
    g = any_geom
    n = g.n_shape
    xi = random_state(g, rng, 2)
    u = rng.normal(size=3)
    if route == "autodiff":
        Jac = ad.jacobian(K.field_function(g, u, 2), xi)
        tol = 1e-12
    else:
        f = lambda x: K.xi_dot_matrix(g, x, u, 2)  # noqa: E731
        h = 1e-4
        Jac = np.column_stack([(f(xi + h * e) - f(xi - h * e)) / (2 * h) for e in np.eye(g.n_state)])
        tol = 1e-6
    scale = np.max(np.abs(Jac))
    for i in range(3):
        for j in range(1, g.N):
            row = g.joint_index(i, j)
            for k in range(3):
                for l in range(1, g.N):
                    if k != i:
                        assert abs(Jac[row, g.joint_index(k, l)]) < tol * scale
            assert np.all(np.abs(Jac[row, n:]) < tol * scale)
    if g.N > 1:  # the test can fail: the same branch does depend on its own hinge and on other roots
        assert abs(Jac[g.joint_index(0, 1), g.joint_index(0, 1)]) > 1e-3 * scale
        assert np.max(np.abs(Jac[g.joint_index(0, 1), 1:3])) > 1e-3 * scale


def test_full_case2_determinant_is_the_proximal_one(any_geom, rng):
    """det[-B2, A R^T] = +-det(proximal block) d^(3N-3): Case 2 is singular exactly where the proximal block is."""
    g = any_geom
    n = g.n_shape
    for _ in range(5):
        xi = rng.uniform(-np.pi, np.pi, g.n_state)
        A, B = K.constraint_matrices(g, xi[:n])
        M = np.hstack([-B[:, 3:], A @ K.rotation3(xi[n + 2]).T])
        P = K.proximal_block(g, xi[:n])
        np.testing.assert_allclose(abs(np.linalg.det(M)), abs(np.linalg.det(P)) * g.wheel_offset ** (n - 3), rtol=1e-9)
        np.testing.assert_allclose(K.singularity_margin(g, xi[:n]), np.linalg.svd(P, compute_uv=False)[-1])
        np.testing.assert_allclose(general.margin(g, xi), K.singularity_margin(g, xi[:n]), rtol=1e-12, atol=1e-15)


def concurrent_posture(geom: Geometry, q: np.ndarray, sign: int = 1) -> np.ndarray:
    """Root angles that make every proximal axle (the line through W_i1 along n_i1) pass through the body
    point q: e_i . (q - W_i) = 0, i.e. |q - V_i| cos(psi_i - angle(q - V_i)) = d (closed form)."""
    V = geom.body_radius * np.stack([np.cos(G.VERTEX_ANGLES), np.sin(G.VERTEX_ANGLES)], axis=-1)
    r = q - V
    dist = np.linalg.norm(r, axis=-1)
    assert np.all(dist > geom.wheel_offset)
    psi = np.arctan2(r[:, 1], r[:, 0]) + sign * np.arccos(geom.wheel_offset / dist)
    phi = np.zeros(geom.n_shape)
    phi[:3] = psi - G.VERTEX_ANGLES
    return phi


@pytest.mark.parametrize("q", [(3.0, 0.5), (-2.5, 2.0), (0.3, -4.0)])
def test_concurrent_axles_are_singular(any_geom, q, rng):
    g = any_geom
    q = np.asarray(q)
    phi = concurrent_posture(g, q)
    phi[3:] = rng.uniform(-np.pi, np.pi, g.n_shape - 3)  # hinges play no part
    assert K.singularity_margin(g, phi) < 1e-12
    rep = K.explain_singularity(g, phi)
    assert rep.kind == "concurrent"
    np.testing.assert_allclose(rep.point, q, atol=1e-9)
    # nudging one root off the construction makes the block regular again
    phi[0] += 0.1
    assert K.singularity_margin(g, phi) > 1e-3


def test_parallel_axles_are_singular_and_raise(paper_geom):
    """All three proximal links parallel (psi_i = alpha): a sideways translation is not resisted."""
    for alpha in (0.0, 0.7):
        phi = np.r_[alpha - G.VERTEX_ANGLES, 0.1, -0.2, 0.3]
        assert K.singularity_margin(paper_geom, phi) < 1e-12
        rep = K.explain_singularity(paper_geom, phi)
        assert rep.kind == "parallel" and rep.point is None
    phi = np.r_[2 * np.pi / 3, 0.0, -2 * np.pi / 3, 0.0, 0.0, 0.0]  # all links along +x
    with pytest.raises(K.SingularPostureError, match=r"phi = \[2\.0944, 0\.0000, -2\.0944"):
        K.h_fields(paper_geom, np.r_[phi, 0.0, 0.0, 0.0])


def test_check_regular(paper_geom):
    phi = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0])
    m = K.check_regular(paper_geom, phi)
    assert m == K.singularity_margin(paper_geom, phi) > 0.3
    with pytest.raises(K.SingularPostureError, match="singular"):
        K.check_regular(paper_geom, phi, threshold=m + 1e-9)


def test_h_fields_refuse_an_exactly_singular_posture(paper_geom):
    # phi_.1 = pi with d = body_radius puts all three proximal wheels on the centre P: the axles meet at P,
    # the Case-2 body twist is undetermined (mathematically exact singularity).
    xi = np.r_[np.pi, np.pi, np.pi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(K.SingularPostureError):
        K.h_fields(paper_geom, xi)


def test_h_fields_blow_up_like_one_over_the_margin(paper_geom):
    """Approaching the singular surface along a line in root angles, |h| * margin tends to a constant."""
    from scipy.optimize import brentq

    phi0, d = np.array([np.pi / 2, 0.0, -np.pi / 2]), np.ones(3)
    det = lambda s: np.linalg.det(K.proximal_block(paper_geom, np.r_[phi0 + s * d, 0, 0, 0]))  # noqa: E731
    s_star = brentq(det, 1.0, 1.6, xtol=1e-15)
    sizes, margins = [], []
    for ds in (1e-2, 1e-3, 1e-4, 1e-5):
        xi = np.r_[phi0 + (s_star - ds) * d, 0.3, 0.1, 0.2, 0.0, 0.0, 0.0]
        sizes.append(np.max(np.abs(K.h_fields(paper_geom, xi))))
        margins.append(K.singularity_margin(paper_geom, xi[:6]))
    slope = np.polyfit(np.log(margins), np.log(sizes), 1)[0]
    assert -1.02 < slope < -0.98
    assert sizes[-1] > 1e4


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize(
    "geom",
    [
        PAPER_GEOMETRY,
        Geometry(wheel_offset=0.7),
        Geometry(body_radius=0.6, link_length=1.0, wheel_offset=0.9),
        Geometry(links_per_branch=3, link_length=1.2, wheel_offset=0.5),
    ],
    ids=["paper", "d0.7", "odd", "N3"],
)
def test_folded_hinge_rate_closed_form(geom, case, rng, random_state):
    """At a folded joint (phi_ij = pi, j >= 2) wheel (i,j) sits on link (i,j-1)'s line; the two no-slip
    conditions give psidot_ij = (L - d)/d psidot_i,j-1, i.e. phidot_ij = (L - 2d)/d * psidot_i,j-1
    with psidot_i,j-1 = theta0dot + sum_{l<j} phidot_il.  For wheels at mid-link (the paper) the folded hinge
    is frozen: phi_ij = pi is invariant under every input."""
    g = geom
    L, d = g.link_length, g.wheel_offset
    for _ in range(3):
        xi = random_state(g, rng, case)
        i, j = rng.integers(3), rng.integers(1, g.N)
        xi[g.joint_index(i, j)] = np.pi
        if case == 2 and K.singularity_margin(g, xi[: g.n_shape]) < 0.1:
            continue
        u = rng.normal(size=3)
        xd = K.xi_dot_matrix(g, xi, u, case)
        psidot_prev = xd[g.ix + 2] + sum(xd[g.joint_index(i, m)] for m in range(j))
        np.testing.assert_allclose(
            xd[g.joint_index(i, j)], (L - 2 * d) / d * psidot_prev, atol=1e-12 * np.max(np.abs(xd))
        )


def test_invalid_case_and_input():
    with pytest.raises(ValueError, match="case"):
        K.xi_dot_matrix(PAPER_GEOMETRY, np.zeros(9), np.zeros(3), 3)
    with pytest.raises(ValueError, match="3 components"):
        K.field_function(PAPER_GEOMETRY, [1.0, 2.0], 1)
