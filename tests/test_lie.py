"""Lie brackets and the LARC test against independent truth.

Second routes used here:
  * finite differences of the *matrix route* fields (kinematics.xi_dot_matrix, np.linalg.solve), nested for
    higher brackets and Richardson-extrapolated; the library differentiates the component route by autodiff;
  * the commutator of flows: f for s, g for s, -f for s, -g for s gives xi + s^2 [f, g] + O(s^3);
  * closed forms of the phi_.1 and w rows in Case 1, derived by hand from the root wheels' no-slip condition;
  * SE(2) symmetry (rotating the world), the Jacobi identity, and invariant manifolds.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from trident_cli.dynamics import general
from trident_cli.model import kinematics as K
from trident_cli.model import lie
from trident_cli.model.geometry import VERTEX_ANGLES, Geometry

CASES = [1, 2]
FIRST = ("12", "23", "31")
SECOND = ("121", "122", "311")
PHI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0])


def bv(geom, xi, case, words):
    return lie.bracket_values(geom, xi, case, list(words))


# ---------------------------------------------------------------------------------------------
# second route: finite differences of the matrix-route fields


def matrix_fields(geom, case):
    return [lambda x, a=a: K.xi_dot_matrix(geom, x, np.eye(3)[a], case) for a in range(3)]


def fd_bracket(f, g, h):
    """[f, g] = Dg f - Df g by central differences along f and g."""

    def fg(x):
        fx, gx = f(x), g(x)
        return (g(x + h * fx) - g(x - h * fx)) / (2 * h) - (f(x + h * gx) - f(x - h * gx)) / (2 * h)

    return fg


def fd_word(fields, word, h):
    f = fields[int(word[0]) - 1]
    for ch in word[1:]:
        f = fd_bracket(f, fields[int(ch) - 1], h)
    return f


def fd_richardson(fields, word, x, h):
    """Nested central differences are even in h: (4 D(h/2) - D(h)) / 3 is O(h^4)."""
    return (4 * fd_word(fields, word, h / 2)(x) - fd_word(fields, word, h)(x)) / 3


# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES)
def test_antisymmetry(paper_geom, case, rng, random_state):
    fields = lie.base_fields(paper_geom, case)
    g12 = lie.word_field(fields, "12")
    pairs = [(fields[0], fields[1]), (fields[1], fields[2]), (g12, fields[2]), (g12, fields[0])]
    for _ in range(3):
        xi = random_state(paper_geom, rng, case)
        for f, g in pairs:
            fg = lie.evaluate(lie.bracket(f, g), xi)
            gf = lie.evaluate(lie.bracket(g, f), xi)
            np.testing.assert_allclose(fg, -gf, atol=1e-13 * np.max(np.abs(fg)))
            ff = lie.evaluate(lie.bracket(f, f), xi)
            assert np.max(np.abs(ff)) <= 1e-13 * np.max(np.abs(fg))


#: Triples whose three Jacobi terms are all O(1) (in Case 1 many brackets vanish, e.g. [g12, g23] = 0, so
#: a careless triple would make the identity 0 + 0 + 0 = 0).
JACOBI = {1: [("1", "2", "3"), ("3", "12", "311")], 2: [("1", "2", "3"), ("1", "12", "31")]}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("which", [0, 1], ids=["base", "deep"])
def test_jacobi_identity(any_geom, case, which, rng, random_state):
    """[[f,g],h] + [[g,h],f] + [[h,f],g] = 0 (catches perturbation confusion in nested autodiff)."""
    fields = lie.base_fields(any_geom, case)
    f, g, h = (lie.word_field(fields, w) for w in JACOBI[case][which])
    B = lie.bracket
    for _ in range(2):
        xi = random_state(any_geom, rng, case)
        terms = [lie.evaluate(B(B(f, g), h), xi), lie.evaluate(B(B(g, h), f), xi), lie.evaluate(B(B(h, f), g), xi)]
        sizes = [np.max(np.abs(t)) for t in terms]
        assert min(sizes) > 1e-2 * max(sizes)
        assert np.max(np.abs(sum(terms))) < 1e-12 * max(sizes)


@pytest.mark.parametrize("case", CASES)
def test_brackets_against_finite_differences_of_the_matrix_route(any_geom, case, rng, random_state):
    """Exact (autodiff, component route) vs nested central differences of np.linalg.solve fields."""
    g = any_geom
    mf = matrix_fields(g, case)
    words = ("1", "2", "3") + FIRST + SECOND
    for _ in range(2):
        xi = random_state(g, rng, case, min_margin=0.4)
        exact = bv(g, xi, case, words)
        for k, w in enumerate(words):
            fd = fd_richardson(mf, w, xi, 3e-3 if case == 1 else 1e-3)
            scale = np.max(np.abs(exact[:, k]))
            tol = {1: 1e-14, 2: 1e-9, 3: 1e-7}[len(w)]
            assert np.max(np.abs(fd - exact[:, k])) < tol * max(scale, 1.0), w


def _flow(F, u, x, s):
    sol = solve_ivp(lambda t, y: F(y, u), (0.0, s), x, method="DOP853", rtol=1e-13, atol=1e-15)
    return sol.y[:, -1]


@pytest.mark.parametrize("case", CASES)
def test_brackets_against_the_commutator_of_flows(paper_geom, case, rng, random_state, slope):
    """phi_{-g,s} phi_{-f,s} phi_{g,s} phi_{f,s}(xi) = xi + s^2 [f, g] + O(s^3): the residual has slope 3."""
    F = general.rhs_function(paper_geom, case)
    xi = random_state(paper_geom, rng, case, min_margin=0.4)
    ss = np.array([0.08, 0.04, 0.02, 0.01])
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ua, ub = np.eye(3)[a], np.eye(3)[b]
        br = bv(paper_geom, xi, case, [f"{a + 1}{b + 1}"])[:, 0]
        res, res_wrong = [], []
        for s in ss:
            x = _flow(F, -ub, _flow(F, -ua, _flow(F, ub, _flow(F, ua, xi, s), s), s), s)
            res.append(np.linalg.norm(x - xi - s * s * br))
            res_wrong.append(np.linalg.norm(x - xi + s * s * br))  # the opposite sign convention
        p = slope(ss, res)
        assert 2.8 < p < 3.3, (a, b, p, res)
        assert slope(ss, res_wrong) < 2.2  # a sign error in the bracket would show up as O(s^2)


def _case1_closed_forms(geom, xi):
    """phi_.1 rows of the Case-1 fields and brackets, by hand.

    Root wheel i (heading psi_i = beta_i + phi_i1 in the body, W_i = V_i + d e_i) rolls without side slip:
    phidot_i1 = [sin(psi_i+th) u1 - cos(psi_i+th) u2 - (rb cos phi_i1 + d) u3] / d, which depends on phi_i1
    and theta0 only; g^w = e_a.  Bracketing these by hand (the w rows of every bracket vanish):
      g12 = 1/d^2,  g23 = rb/d^2 sin(beta_i+th),  g31 = -rb/d^2 cos(beta_i+th),
      g121 = cos(psi_i+th)/d^3,  g122 = sin(psi_i+th)/d^3,  g311 = -rb/d^3 cos(psi_i+th) cos(beta_i+th).
    """
    rb, d = geom.body_radius, geom.wheel_offset
    th = xi[geom.ix + 2]
    beta, phi1 = VERTEX_ANGLES, xi[:3]
    a = beta + phi1 + th
    return {
        "1": np.sin(a) / d,
        "2": -np.cos(a) / d,
        "3": -(rb * np.cos(phi1) + d) / d,
        "12": np.full(3, 1 / d**2),
        "23": rb / d**2 * np.sin(beta + th),
        "31": -rb / d**2 * np.cos(beta + th),
        "121": np.cos(a) / d**3,
        "122": np.sin(a) / d**3,
        "311": -rb / d**3 * np.cos(a) * np.cos(beta + th),
    }


def test_case1_root_rows_closed_form(any_geom, rng):
    g = any_geom
    for _ in range(3):
        xi = rng.uniform(-np.pi, np.pi, g.n_state)
        cf = _case1_closed_forms(g, xi)
        words = list(cf)
        vals = bv(g, xi, 1, words)
        for k, w in enumerate(words):
            np.testing.assert_allclose(vals[:3, k], cf[w], atol=1e-12, err_msg=w)
            expected_w = np.eye(3)[int(w) - 1] if len(w) == 1 else np.zeros(3)
            np.testing.assert_allclose(vals[g.ix :, k], expected_w, atol=1e-12, err_msg=w)


def test_case1_first_order_root_rows_constant_at_theta0_zero(any_geom, rng):
    """Eq. (28): at theta0 = 0 the phi_.1 rows of g12, g23, g31 are constant (and independent), those of
    g121, g122, g311 are not."""
    g = any_geom
    X = [np.r_[rng.uniform(-np.pi, np.pi, g.n_shape), rng.uniform(-3, 3, 2), 0.0] for _ in range(4)]
    V = [bv(g, x, 1, FIRST + SECOND)[:3] for x in X]
    for v in V[1:]:
        np.testing.assert_allclose(v[:, :3], V[0][:, :3], atol=1e-13)
        assert np.max(np.abs(v[:, 3:] - V[0][:, 3:])) > 1e-2
    assert abs(np.linalg.det(V[0][:, :3])) > 1e-2 / g.wheel_offset**6


def test_case2_root_rows_of_brackets_vanish(any_geom, rng, random_state):
    """h^{phi_.1} = e_a is constant, so every bracket of the h's has zero phi_.1 rows."""
    g = any_geom
    xi = random_state(g, rng, 2)
    vals = bv(g, xi, 2, ("1", "2", "3") + FIRST + SECOND)
    np.testing.assert_allclose(vals[:3, :3], np.eye(3), atol=1e-15)
    assert np.max(np.abs(vals[:3, 3:])) < 1e-12 * np.max(np.abs(vals))


def _rotate_world(geom, xi, alpha):
    out = xi.copy()
    c, s = np.cos(alpha), np.sin(alpha)
    x, y = xi[geom.ix : geom.ix + 2]
    out[geom.ix : geom.ix + 2] = [c * x - s * y, s * x + c * y]
    out[geom.ix + 2] += alpha
    return out


def _dphi(geom, alpha):
    D = np.eye(geom.n_state)
    c, s = np.cos(alpha), np.sin(alpha)
    D[geom.ix : geom.ix + 2, geom.ix : geom.ix + 2] = [[c, -s], [s, c]]
    return D


def test_case1_se2_symmetry(any_geom, rng):
    """Rotating the world by alpha (Phi) maps solutions to solutions with the input rotated, so
    g_j(Phi xi) = DPhi (sum_k (R^T)_kj g_k)(xi); pushing forward brackets gives g12 invariant,
    g23 -> c g23 - s g31, g31 -> c g31 + s g23, g121 -> c g121 - s g122, g122 -> s g121 + c g122,
    g311 -> c^2 g311 - cs g312 + sc g231 - s^2 g232.  Also nothing depends on x, y."""
    g = any_geom
    words = ["1", "2", "3", "12", "23", "31", "121", "122", "311", "312", "231", "232"]
    for _ in range(2):
        xi = rng.uniform(-np.pi, np.pi, g.n_state)
        alpha = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(alpha), np.sin(alpha)
        V = dict(zip(words, bv(g, xi, 1, words).T))
        xr = _rotate_world(g, xi, alpha)
        W = dict(zip(words[:9], bv(g, xr, 1, words[:9]).T))
        D = _dphi(g, alpha)
        expected = {
            "1": c * V["1"] - s * V["2"],
            "2": s * V["1"] + c * V["2"],
            "3": V["3"],
            "12": V["12"],
            "23": c * V["23"] - s * V["31"],
            "31": c * V["31"] + s * V["23"],
            "121": c * V["121"] - s * V["122"],
            "122": s * V["121"] + c * V["122"],
            "311": c * c * V["311"] - c * s * V["312"] + s * c * V["231"] - s * s * V["232"],
        }
        for w, e in expected.items():
            np.testing.assert_allclose(W[w], D @ e, atol=1e-11 * max(1.0, np.max(np.abs(e))), err_msg=w)
        xt = xi.copy()
        xt[g.ix : g.ix + 2] += [5.0, -2.0]
        np.testing.assert_allclose(bv(g, xt, 1, words[:9]), bv(g, xi, 1, words[:9]), atol=1e-12)


def test_case2_se2_symmetry(any_geom, rng, random_state):
    """Root-rate inputs do not care where the world's axes are: every h-bracket is SE(2)-equivariant."""
    g = any_geom
    words = ("1", "2", "3") + FIRST + SECOND
    xi = random_state(g, rng, 2)
    alpha = rng.uniform(-np.pi, np.pi)
    V = bv(g, xi, 2, words)
    W = bv(g, _rotate_world(g, xi, alpha), 2, words)
    np.testing.assert_allclose(W, _dphi(g, alpha) @ V, atol=1e-11 * np.max(np.abs(V)))


def test_area_bracket_and_combination(paper_geom, rng, random_state):
    """[K1.g, K2.g] = k12 g12 + k23 g23 + k31 g31 with kappa = K1 x K2 (eq. (17)-(18)), by bilinearity."""
    for case in CASES:
        xi = random_state(paper_geom, rng, case)
        K1, K2 = rng.normal(size=(2, 3))
        k23, k31, k12 = np.cross(K1, K2)
        V = bv(paper_geom, xi, case, FIRST)
        area = lie.evaluate(lie.area_bracket(paper_geom, K1, K2, case), xi)
        np.testing.assert_allclose(area, V @ [k12, k23, k31], atol=1e-12 * np.max(np.abs(V)))
        comb = lie.evaluate(lie.combination(lie.base_fields(paper_geom, case), K1), xi)
        np.testing.assert_allclose(comb, K.input_fields(paper_geom, xi, case) @ K1, atol=1e-13)


def test_word_validation(paper_geom):
    fields = lie.base_fields(paper_geom, 1)
    for bad in ("", "4", "1a", "0"):
        with pytest.raises(ValueError):
            lie.word_field(fields, bad)


@pytest.mark.parametrize("case", CASES)
def test_evaluate_on_a_batch(paper_geom, case, rng, random_state):
    X = np.stack([random_state(paper_geom, rng, case) for _ in range(4)], axis=-1)
    f = lie.word_field(lie.base_fields(paper_geom, case), "12")
    batch = lie.evaluate(f, X)
    np.testing.assert_allclose(batch, np.stack([lie.evaluate(f, X[:, m]) for m in range(4)], axis=-1), atol=1e-13)


# ---------------------------------------------------------------------------------------------
# LARC (eq. (10))

EXTRA = ("232", "312", "233", "313")  # further brackets, none of which vanishes identically


def _words_up_to(length):
    """Left-normed words over 1, 2, 3 up to ``length`` (first pair increasing: [gi, gj], i < j)."""
    out = ["1", "2", "3"]
    for n in range(2, length + 1):
        out += ["".join(w) for w in itertools.product("123", repeat=n) if w[0] < w[1]]
    return tuple(out)


@pytest.mark.parametrize("case", CASES)
def test_larc_full_rank_at_generic_states(any_geom, case, rng, random_state):
    """Rank 9 for the nine fields of eq. (10) (N = 2); N = 1 (6 states) needs first-order brackets only;
    N = 3 (12 states) needs brackets up to length 4."""
    g = any_geom
    words = {1: ("1", "2", "3") + FIRST, 2: lie.LARC_WORDS, 3: _words_up_to(4)}[g.N]
    for _ in range(1 if g.N == 3 else 3):
        xi = random_state(g, rng, case)
        use = words
        if g.N == 3:
            # drop the brackets that vanish identically (Case 1 has several, e.g. [g121, g2]): lie.larc would
            # blow their rounding noise up to unit length (see test_larc_is_not_fooled_by_a_vanishing_bracket)
            F = bv(g, xi, case, words)
            nrm = np.linalg.norm(F, axis=0)
            use = tuple(w for w, v in zip(words, nrm) if v > 1e-9 * nrm.max())
        r = lie.larc(g, xi, case, words=use)
        assert r.rank == g.n_state
        assert r.singular_values[g.n_state - 1] > 1e-5 * r.singular_values[0]
        np.testing.assert_allclose(np.linalg.norm(r.unit_fields, axis=0), 1.0)


def _det_unit(geom, xi, case, words=lie.LARC_WORDS):
    F = bv(geom, xi, case, words)
    return np.linalg.det(F / np.linalg.norm(F, axis=0))


def test_larc_rank_drop_case1_paper_start_rotated(paper_geom):
    """A rank drop of the nine fields of eq. (10) in Case 1: the paper's start shape phi0 = [pi/2, 0, -pi/2,
    0, 0, 0] with theta0 = pi/3 (also -pi/3, +-2pi/3; any x, y).  It is an artefact of the particular nine:
    by the SE(2) symmetry g311 mixes with g312, g231, g232 under rotation, so the span of the nine depends on
    theta0; adding [g23, g2] restores rank 9.  Confirmed by the finite-difference route."""
    xi = np.r_[PHI0, 0.3, -0.2, np.pi / 3]
    # the determinant of the nine unit fields changes sign across theta0 = pi/3 (a genuine zero)
    at = lambda th: _det_unit(paper_geom, np.r_[PHI0, 0.3, -0.2, th], 1)  # noqa: E731
    assert at(np.pi / 3 - 0.05) * at(np.pi / 3 + 0.05) < 0
    assert abs(brentq(at, np.pi / 3 - 0.05, np.pi / 3 + 0.05, xtol=1e-14) - np.pi / 3) < 1e-9
    r = lie.larc(paper_geom, xi, 1)
    assert r.rank == 8
    assert r.singular_values[-1] < 1e-14 * r.singular_values[0]
    assert r.singular_values[-2] > 1e-2 * r.singular_values[0]
    for th in (-np.pi / 3, 2 * np.pi / 3, -2 * np.pi / 3):
        assert lie.larc(paper_geom, np.r_[PHI0, 0.0, 0.0, th], 1).rank == 8
    r0 = lie.larc(paper_geom, np.r_[PHI0, 0.0, 0.0, 0.0], 1)
    assert r0.rank == 9 and r0.singular_values[-1] > 1e-2 * r0.singular_values[0]
    # second route: the nine fields by finite differences of the matrix route
    mf = matrix_fields(paper_geom, 1)
    for state, small in ((xi, True), (np.r_[PHI0, 0.0, 0.0, 0.0], False)):
        F = np.column_stack([fd_richardson(mf, w, state, 3e-3) for w in lie.LARC_WORDS])
        sv = np.linalg.svd(F / np.linalg.norm(F, axis=0), compute_uv=False)
        assert (sv[-1] < 1e-7 * sv[0]) if small else (sv[-1] > 1e-2 * sv[0])
    # the Lie algebra itself is still full: one more bracket restores rank 9
    r = lie.larc(paper_geom, xi, 1, words=lie.LARC_WORDS + ("232",))
    assert r.rank == 9 and r.singular_values[-1] > 1e-2 * r.singular_values[0]


def test_larc_rank_drop_case2_regular_posture(paper_geom):
    """In Case 2 (rank independent of the pose by symmetry) the nine h-fields of eq. (10) lose rank on a
    hypersurface of shapes far from the singular postures, e.g. phi = [pi/2, 0, -pi/2, b, 0, -b] at
    b ~ 1.717988 (margin 0.36); more brackets restore rank 9."""
    fam = lambda b: np.r_[np.pi / 2, 0.0, -np.pi / 2, b, 0.0, -b, 0.0, 0.0, 0.0]  # noqa: E731
    b = brentq(lambda b: _det_unit(paper_geom, fam(b), 2), 1.6, 1.8, xtol=1e-15)
    xi = fam(b)
    assert K.singularity_margin(paper_geom, xi[:6]) > 0.3
    r = lie.larc(paper_geom, xi, 2)
    assert r.rank == 8 and r.singular_values[-1] < 1e-13 * r.singular_values[0]
    assert lie.larc(paper_geom, fam(1.5), 2).rank == 9
    r = lie.larc(paper_geom, xi, 2, words=lie.LARC_WORDS + EXTRA)
    assert r.rank == 9 and r.singular_values[-1] > 1e-3 * r.singular_values[0]


@pytest.mark.parametrize("case", CASES)
def test_larc_folded_hinge_is_a_true_rank_drop(paper_geom, case, rng, random_state):
    """With wheels at mid-link (L = 2d) a folded hinge phi_i2 = pi is frozen for every input (see the
    kinematics test of the closed form), so every field and every bracket is tangent to {phi_i2 = pi}:
    the whole Lie algebra has rank <= 8 there (all three folded: <= 6).  A genuine loss of controllability,
    not an artefact of the nine fields."""
    for folded in ([0], [1], [0, 1, 2]):
        xi = random_state(paper_geom, rng, case)
        for i in folded:
            xi[3 + i] = np.pi
        if case == 2 and K.singularity_margin(paper_geom, xi[:6]) < 0.2:
            continue
        for words in (lie.LARC_WORDS, lie.LARC_WORDS + EXTRA):
            r = lie.larc(paper_geom, xi, case, words=words)
            assert np.max(np.abs(r.fields[[3 + i for i in folded]])) < 1e-12
            assert r.rank == 9 - len(folded)
    # with the wheel off the middle the fold is not invariant and the rank stays 9
    g = Geometry(wheel_offset=0.7)
    xi = random_state(g, rng, case)
    xi[3] = np.pi
    assert lie.larc(g, xi, case).rank == 9


def test_larc_is_not_fooled_by_a_vanishing_bracket(paper_geom, rng):
    xi = rng.uniform(-np.pi, np.pi, 9)
    xi[3] = np.pi  # folded hinge: rank <= 8 for ANY set of brackets (previous test)
    words = lie.LARC_WORDS + ("1212",)
    r = lie.larc(paper_geom, xi, 1, words=words)
    assert np.max(np.abs(r.fields[3])) < 1e-12  # every field is tangent to the fold ...
    assert r.rank <= 8  # ... so the rank cannot be 9


def test_larc_refuses_a_singular_case2_posture(paper_geom):
    xi = np.r_[2 * np.pi / 3, 0.0, -2 * np.pi / 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # parallel proximal axles
    with pytest.raises(K.SingularPostureError):
        lie.larc(paper_geom, xi, 2)
