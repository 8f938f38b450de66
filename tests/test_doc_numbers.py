"""The numbers the docs print, each computed here by the route the docs describe and pinned at the tolerance its
printed digits allow (issue 8, section 5: "every number in the README is either pinned by a test at a stated
tolerance or marked 'measured in bench/, by hand'"; since issue 17 the numbers live in docs/, the front page
keeps none of its own that is not pinned here or elsewhere).

Rules kept here (docs/validation.md states them for readers):

* every value is computed (library calls or the shipped scenarios), never read back from a file or a report;
* a number printed with k decimals is pinned to half a unit of its last digit (0.9129 -> 5e-5, 0.91294 -> 5e-6,
  2.997 -> 5e-4); a number printed as one significant digit (3e-5, 3e-10) to half a unit of that digit;
* "~1e-11", "to 1e-11" (an accuracy claim, an order of magnitude) is pinned as an upper bound half a decade
  above the printed power of ten (10**-10.5); a printed "0" as exact to rounding;
* each test also checks (:func:`assert_doc_says`) that the page it cites still prints the number, so a number that
  moves or changes in the docs fails here until this file follows it.

Numbers already pinned this tightly elsewhere are not repeated here; the docstring of each test names
the page and the sentence.  The paper's translation numbers are those of the *literal* (uncentred) gait from
phi0 = [pi/2, 0, -pi/2, 0, 0, 0] (``scenarios/paper_fig3_literal.toml``, or the library called from phi0), not of
the centred default ``paper_fig3_translation.toml``.
"""

from __future__ import annotations

import functools
import math
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from conftest import GEOMETRIES, PAPER_XI0, draw_state, loglog_slope
from scipy.integrate import solve_ivp

from trident_cli.analysis import stability as sb
from trident_cli.app import analyze_run, reshape_run, translate_run
from trident_cli.app.scenario import load_scenario, parse_scenario
from trident_cli.control import reshape
from trident_cli.control import translate as tr
from trident_cli.dynamics import general
from trident_cli.dynamics import result as R
from trident_cli.dynamics import simulate as S
from trident_cli.model import gait as gm
from trident_cli.model import geometry as G
from trident_cli.model import kinematics as K
from trident_cli.model import lie
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import PAPER_GEOMETRY, Geometry, wrap
from trident_cli.sweep import points as sweep_points
from trident_cli.sweep import run as sweep_run

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
DOCS = REPO / "docs"
PAPER = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0)
PHI1 = PAPER_XI0[:3]
SEED = 20240611  # the suite's per-test seed (conftest.rng), so the random states are those of the other tests

#: the paper's reshape problem (Sec. V-C)
RESHAPE_XI0 = np.array([-0.7, -1.0, -0.8, 2.2, 2.3, 2.2, 0.0, 0.0, 0.0])
#: the start moved by a few ulps (1e-14 relative): the ``numerics`` companions' perturbation, what another
#: machine's rounding does
RESHAPE_XI0_ULPS = RESHAPE_XI0 * (1 + 1e-14 * np.array([1, -2, 3, -1, 2, -3, 0, 0, 0]))
numerics = pytest.mark.numerics


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit: "0.9129" -> 5e-5, "1.410" -> 5e-4, "0.29" -> 5e-3."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0**-decimals


def assert_printed(value: float, printed: str) -> None:
    """value rounds to the docs' printed decimal."""
    assert abs(value - float(printed)) <= half_unit(printed) + 1e-15, (value, printed)


def assert_one_digit(value: float, printed: float) -> None:
    """value rounds to the docs' one-significant-digit number (3e-5: [2.5e-5, 3.5e-5])."""
    unit = 10.0 ** math.floor(math.log10(abs(printed)))
    assert abs(value - printed) <= 0.5 * unit, (value, printed)


def assert_order(value: float, power: float) -> None:
    """An accuracy claim "~1e-11" / "to 1e-11": at most half a decade above the printed power of ten."""
    assert abs(value) <= 10.0 ** (math.log10(power) + 0.5), (value, power)


@functools.cache
def _page(name: str) -> str:
    """A page of docs/ (or the README, "README.md"), its whitespace collapsed to single spaces."""
    path = REPO / name if name == "README.md" else DOCS / name
    return " ".join(path.read_text(encoding="utf-8").split())


def assert_doc_says(name: str, *phrases: str) -> None:
    """The page ``name`` of docs/ prints each phrase (whitespace-insensitive): the number a test pins is the one
    the docs show."""
    text = _page(name)
    for phrase in phrases:
        assert " ".join(phrase.split()) in text, (name, phrase)


# ---------------------------------------------------------------------------------------------
# "Scenario files" and "Conventions": the documented defaults


def test_documented_defaults():
    """docs/scenarios.md, scenario format: "body_radius = 1.0, link_length = 2.0, wheel_offset = 1.0, links_per_branch =
    2, singularity_threshold = 1e-3", "tolerance = 1e-3; heading_tolerance = 1e-3; max_step = 0.05 ...; max_turn =
    0.05", reshape "tolerance = 1e-3", "hinge_vicinity = -2.7" (the paper's), "approach_cycles ... default gait.cycles
    // 6", "default false" (centered); docs/theory.md, Model: "a run stops when it falls to singularity_threshold
    (default 1e-3)"; README: "a 9-state, 3-input nonholonomic system"."""
    assert_doc_says(
        "scenarios.md",
        "body_radius = 1.0, link_length = 2.0, wheel_offset = 1.0, links_per_branch = 2, singularity_threshold = 1e-3",
        "tolerance = 1e-3; heading_tolerance = 1e-3; max_step = 0.05 (length per cycle); max_turn = 0.05",
        "hinge_vicinity = -2.7",
        "tolerance = 1e-3          # rad",
        "(default gait.cycles // 6)",
        "default false",
    )
    assert_doc_says("theory.md", "a run stops when it falls to `singularity_threshold` (default 1e-3)")
    assert_doc_says("README.md", "a 9-state, 3-input nonholonomic system")
    g = Geometry()
    assert (g.body_radius, g.link_length, g.wheel_offset, g.links_per_branch) == (1.0, 2.0, 1.0, 2)
    assert (g.n_state, g.n_shape) == (9, 6)  # "a 9-state, 3-input nonholonomic system"
    assert R.DEFAULT_THRESHOLD == 1e-3
    tsc = parse_scenario({"translate": {"goal": [1.0, 0.0]}})
    assert tsc.robot.singularity_threshold == 1e-3
    assert tsc.gait.centered is False
    t = tsc.translate
    assert (t.tolerance, t.heading_tolerance, t.max_step, t.max_turn) == (1e-3, 1e-3, 0.05, 0.05)
    r = parse_scenario({"reshape": {"target_shape": [0, 0, 0, 0, 0, 0]}}).reshape
    assert (r.tolerance, r.hinge_vicinity, r.method, r.approach_cycles) == (1e-3, -2.7, "paper", None)
    assert [reshape.approach_cycles(None, c) for c in (120, 60, 600)] == [20, 10, 100]


def test_rerun_pinned_to_0_41_0():
    """docs/install.md, Dependencies: "rerun-sdk — pinned to 0.41.0"."""
    assert_doc_says("install.md", "pinned to **0.41.0**")
    assert metadata.version("rerun-sdk") == "0.41.0"
    requires = metadata.requires("trident-snake") or []
    assert any(req.replace(" ", "").startswith("rerun-sdk==0.41.0") for req in requires), requires


# ---------------------------------------------------------------------------------------------
# "Model": no side slip


def _wheel_slip(geom, t, X):
    """(max sideways speed, max wheel speed) of the world wheel positions, 6th-order central differences."""
    h = float(t[1] - t[0])
    wp = [G.world_points(geom, x) for x in X]
    P = np.array([w["wheels"] for w in wp])
    head = np.array([w["headings"] for w in wp])[3:-3]
    c = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0
    M = P.shape[0]
    V = sum(ck * P[k : M - 6 + k] for k, ck in enumerate(c) if ck) / h
    n = np.stack([-np.sin(head), np.cos(head)], axis=-1)
    return float(np.max(np.abs(np.einsum("mijk,mijk->mij", n, V)))), float(np.max(np.linalg.norm(V, axis=-1)))


@pytest.mark.parametrize("case", [1, 2])
def test_sideways_wheel_speed_below_1e_8(case):
    """docs/theory.md, Model: "along simulated trajectories of both cases the sideways speed of every wheel, by finite
    differences of world wheel positions, stays below 1e-8 of the wheel speed (the test bound is 1e-6)".  The same
    trajectories as tests/test_simulate.py (every geometry, the paper's run in Case 2), at the docs' 1e-8."""
    assert_doc_says("theory.md", "stays below 1e-8 of the wheel speed (the test bound is 1e-6)")
    for name, geom in GEOMETRIES.items():
        rng = np.random.default_rng(SEED)
        if case == 2 and geom == PAPER_GEOMETRY:
            xi0 = PAPER_XI0.copy()
        else:
            xi0 = draw_state(geom, rng, case, min_margin=0.4)
        gait = PAPER if case == 2 else Gait(*rng.normal(size=(2, 3)), 0.3)
        r = S.simulate(geom, xi0, gait, cycles=2, case=case, steps_per_cycle=256, samples_per_cycle=256)
        assert r.status == "ok"
        side, speed = _wheel_slip(geom, r.t, r.xi)
        assert speed > 0.05
        assert side < 1e-8 * speed, (name, side / speed)


# ---------------------------------------------------------------------------------------------
# "Brackets"


def _matrix_fields(geom, case):
    return [lambda x, a=a: K.xi_dot_matrix(geom, x, np.eye(3)[a], case) for a in range(3)]


def _fd_word(fields, word, h):
    def br(f, g):
        def fg(x):
            fx, gx = f(x), g(x)
            return (g(x + h * fx) - g(x - h * fx)) / (2 * h) - (f(x + h * gx) - f(x - h * gx)) / (2 * h)

        return fg

    f = fields[int(word[0]) - 1]
    for ch in word[1:]:
        f = br(f, fields[int(ch) - 1])
    return f


@pytest.mark.parametrize("case", [1, 2])
def test_brackets_agree_with_finite_differences_to_1e_11_and_1e_9(case):
    """docs/theory.md, Brackets: "they agree with finite differences of the matrix route to ~1e-11 (first order) and
    ~1e-9 (second order) relative", on the paper's robot (the random states of tests/test_lie.py).  Worst relative
    difference, Richardson-extrapolated nested central differences of the np.linalg.solve fields."""
    assert_doc_says("theory.md", "to ~1e-11 (first order) and ~1e-9 (second order)")
    geom = PAPER_GEOMETRY
    rng = np.random.default_rng(SEED)
    mf = _matrix_fields(geom, case)
    words = ("12", "23", "31", "121", "122", "311")
    h = 3e-3 if case == 1 else 1e-3
    worst = {2: 0.0, 3: 0.0}
    for _ in range(2):
        xi = draw_state(geom, rng, case, min_margin=0.4)
        exact = lie.bracket_values(geom, xi, case, list(words))
        for k, w in enumerate(words):
            fd = (4 * _fd_word(mf, w, h / 2)(xi) - _fd_word(mf, w, h)(xi)) / 3
            rel = np.max(np.abs(fd - exact[:, k])) / max(np.max(np.abs(exact[:, k])), 1.0)
            worst[len(w)] = max(worst[len(w)], rel)
    assert_order(worst[2], 1e-11)
    assert_order(worst[3], 1e-9)


def _flow(F, u, x, s):
    return solve_ivp(lambda t, y: F(y, u), (0.0, s), x, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]


@pytest.mark.parametrize("case", [1, 2])
def test_commutator_of_flows_slope_3_0(case):
    """docs/theory.md, Brackets: "the commutator of flows along f, g, -f, -g moves xi by s^2 [f, g] + O(s^3) (fitted
    slope 3.0)": every pair, both cases, the slope rounds to 3.0."""
    assert_doc_says("theory.md", "(fitted slope 3.0)")
    geom = PAPER_GEOMETRY
    F = general.rhs_function(geom, case)
    xi = draw_state(geom, np.random.default_rng(SEED), case, min_margin=0.4)
    ss = np.array([0.08, 0.04, 0.02, 0.01])
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ua, ub = np.eye(3)[a], np.eye(3)[b]
        br = lie.bracket_values(geom, xi, case, [f"{a + 1}{b + 1}"])[:, 0]
        res = [
            np.linalg.norm(_flow(F, -ub, _flow(F, -ua, _flow(F, ub, _flow(F, ua, xi, s), s), s), s) - xi - s * s * br)
            for s in ss
        ]
        assert_printed(loglog_slope(ss, res), "3.0")


# ---------------------------------------------------------------------------------------------
# "Area rule"


def _area_rule_slope(geom, xi0, K1, K2, case):
    eps = np.geomspace(0.01, 0.1, 5)
    errs = []
    for e in eps:
        g = Gait(K1, K2, e)
        r = S.simulate(geom, xi0, g, cycles=1, case=case, steps_per_cycle=64)
        errs.append(np.max(np.abs((r.poincare[1] - xi0) - gm.area_rule(geom, xi0, g, case))))
    return loglog_slope(eps, errs)


def test_area_rule_slopes_2_997_and_2_79_to_3_12():
    """docs/theory.md, Area rule: "error over all of xi, shrinks like eps^3: fitted slope 2.997 on the paper's gait,
    2.79-3.12 on random gaits and states of both cases" (the random gaits and states of tests/test_gait.py, paper
    robot)."""
    assert_doc_says("theory.md", "fitted slope 2.997 on the paper's gait, 2.79–3.12 on random gaits")
    assert_printed(_area_rule_slope(PAPER_GEOMETRY, PAPER_XI0, PAPER.K1, PAPER.K2, 2), "2.997")
    slopes = []
    for case in (1, 2):
        for seed in (0, 1, 2):
            rng = np.random.default_rng(1000 + seed)
            xi0 = draw_state(PAPER_GEOMETRY, rng, case, min_margin=0.3)
            K1, K2 = 0.7 * rng.normal(size=(2, 3))
            slopes.append(_area_rule_slope(PAPER_GEOMETRY, xi0, K1, K2, case))
    assert_printed(min(slopes), "2.79")
    assert_printed(max(slopes), "3.12")


def test_paper_gait_predicted_and_exact_first_cycle():
    """docs/theory.md, Area rule: "The paper's translation gait: predicted Delta w = [-0.1005, 0, 0], exact first cycle
    [-0.0964, +0.0344, -0.0159]" (the literal gait from phi0; tests/test_gait.py pins 1e-4 and 1e-3), by the
    library and by the shipped literal scenario ``paper_fig3_literal.toml``."""
    assert_doc_says("theory.md", "predicted Δw = [−0.1005, 0, 0], exact first cycle [−0.0964, +0.0344, −0.0159]")
    assert_doc_says("README.md", "maps.displacement_per_cycle  # [-0.0964, 0.0344, -0.0159]")
    pred = gm.area_rule(PAPER_GEOMETRY, PAPER_XI0, PAPER, 2)[6:]
    for v, p in zip(pred, ("-0.1005", "0.0000", "0.0000")):
        assert_printed(v, p)
    exact = S.simulate(PAPER_GEOMETRY, PAPER_XI0, PAPER, cycles=1, case=2).poincare[1, 6:] - PAPER_XI0[6:]
    run = translate_run.run_translate(load_scenario(SCEN / "paper_fig3_literal.toml"), cycles=1)
    assert run.status == "ok" and run.lead_in is None
    scen = run.result.poincare[1, 6:] - run.result.poincare[0, 6:]
    for d in (exact, scen):
        for v, p in zip(d, ("-0.0964", "0.0344", "-0.0159")):
            assert_printed(v, p)
    for v, p in zip(run.predicted, ("-0.1005", "0.0000", "0.0000")):
        assert_printed(v, p)


# ---------------------------------------------------------------------------------------------
# "Limit cycles"

#: the table of docs/theory.md, Limit cycles: eps -> (first-order phi22*, exact phi22, max difference,
#: difference / eps, rho first order, max multiplier), as printed
EPS_TABLE = {
    0.2: ("0.0000", "0.2820", "0.2820", "1.410", "0.91294", "0.94066"),
    0.1: ("0.0000", "0.1388", "0.1388", "1.388", "0.97824", "0.98167"),
    0.05: ("0.0000", "0.0691", "0.0691", "1.382", "0.99456", "0.99498"),
    0.025: ("0.0000", "0.0345", "0.0345", "1.380", "0.99864", "0.99869"),
}


def _ulps(x: np.ndarray) -> np.ndarray:
    """x moved by a few ulps (1e-14 relative, 1e-14 where an entry is 0; alternating signs): what another
    machine's rounding does."""
    x = np.asarray(x, dtype=float)
    return x + 1e-14 * np.maximum(np.abs(x), 1.0) * np.resize([1, -2, 3, -1, 2, -3], x.shape)


#: the numerics companions: each pinned number of an iterative solver from the printed start and from a start
#: moved by a few ulps, against the same printed digits
STARTS = ["as printed", "ulps"]


@pytest.fixture(scope="module", params=STARTS)
def eps_rows(request):
    rows = {}
    phi1 = PHI1 if request.param == "as printed" else _ulps(PHI1)
    for eps in EPS_TABLE:
        g = Gait(PAPER.K1, PAPER.K2, eps, 1.0)
        eqs = sb.first_order_equilibria(PAPER_GEOMETRY, phi1, g, 2)
        st = sb.nearest_stable(eqs, np.zeros(3))
        orb = sb.exact_periodic_orbit(PAPER_GEOMETRY, phi1, g, st.hinge)
        assert orb.converged
        diff = float(np.max(np.abs(wrap(orb.hinge - st.hinge))))
        rows[eps] = (
            st,
            orb,
            (st.hinge[1], orb.hinge[1], diff, diff / eps, st.spectral_radius, float(np.max(np.abs(orb.multipliers)))),
        )
    return rows


@numerics
def test_rho_0_9129(eps_rows):
    """docs/theory.md, Limit cycles: "[pi/3, 0, -pi/3] is the only stable one (rho = 0.9129)" (tests/test_stability.py
    asserts only rho < 1)."""
    assert_doc_says("theory.md", "[π/3, 0, −π/3] is the only stable one (ρ = 0.9129)")
    st = eps_rows[0.2][0]
    np.testing.assert_allclose(st.hinge, [np.pi / 3, 0.0, -np.pi / 3], atol=1e-12)
    assert_printed(st.spectral_radius, "0.9129")


@numerics
@pytest.mark.parametrize("eps", list(EPS_TABLE))
def test_eps_table_row(eps, eps_rows):
    """docs/theory.md, Limit cycles, the table "eps | first-order phi22* | exact phi22 | max difference | difference /
    eps | rho first order | max multiplier" (tests/test_stability.py checks only the slopes): every entry to its digits.
    """
    assert_doc_says("theory.md", f"| {eps} | " + " | ".join(EPS_TABLE[eps]) + " |")
    values = eps_rows[eps][2]
    for name, v, p in zip(
        ("phi22*", "exact phi22", "max difference", "difference/eps", "rho", "max multiplier"), values, EPS_TABLE[eps]
    ):
        assert abs(v - float(p)) <= half_unit(p) + 1e-15, (eps, name, v, p)


@numerics
def test_exact_multipliers_0_8948_0_9070_0_9407(eps_rows):
    """The exact orbit's Floquet multipliers of the literal paper gait at eps = 0.2, 0.8948 / 0.9070 / 0.9407 (the paper
    numbers of issue 8's brief; docs/theory.md's table prints the largest, 0.94066; the README's snippet prints all
    three), by the docs' route (Newton shooting, stability.exact_periodic_orbit); tests/test_maps.py pins them by the
    Moebius route at 1e-4."""
    assert_doc_says("theory.md", "(multipliers 0.8948, 0.9070, 0.9407)")
    assert_doc_says("README.md", "np.abs(cycle.multipliers)  # [0.8948, 0.9070, 0.9407]")
    orb = eps_rows[0.2][1]
    assert np.max(np.abs(np.imag(orb.multipliers))) < 1e-12
    for v, p in zip(np.abs(orb.multipliers), ("0.8948", "0.9070", "0.9407")):
        assert_printed(v, p)


def _scenario_from(name: str, start: str):
    """A shipped scenario, its initial shape moved by a few ulps for the "ulps" start."""
    sc = load_scenario(SCEN / name)
    if start == "ulps":
        sc = sc.model_copy(deep=True)
        sc.initial.shape = [float(v) for v in _ulps(sc.xi0()[:6])]
    return sc


@numerics
@pytest.mark.parametrize("start", STARTS)
def test_exact_orbits_of_the_literal_and_the_centred_default(start):
    """docs/theory.md, Translation: "its exact orbit (the default trident analyze: hinges [0.990, -0.056, -1.052],
    |multipliers| 0.906-0.917) lies much closer to the first-order [pi/3, 0, -pi/3] than the literal run's [1.027,
    0.282, -1.012]", by ``run_analyze`` of the two shipped Fig. 3 scenarios."""
    assert_doc_says(
        "theory.md",
        "hinges [0.990, −0.056, −1.052], |multipliers| 0.906–0.917)",
        "literal run's [1.027, 0.282, −1.012]",
    )
    assert_doc_says("README.md", "cycle.hinge  # [1.027, 0.282, -1.012]")
    cen = analyze_run.run_analyze(_scenario_from("paper_fig3_translation.toml", start)).exact_cycle
    lit = analyze_run.run_analyze(_scenario_from("paper_fig3_literal.toml", start)).exact_cycle
    assert cen is not None and lit is not None and cen.converged and lit.converged
    for v, p in zip(cen.hinge, ("0.990", "-0.056", "-1.052")):
        assert_printed(v, p)
    mult = np.abs(cen.multipliers)
    assert_printed(mult.min(), "0.906")
    assert_printed(mult.max(), "0.917")
    for v, p in zip(lit.hinge, ("1.027", "0.282", "-1.012")):
        assert_printed(v, p)


# ---------------------------------------------------------------------------------------------
# "Translation"


def _angle_deg(a, b):
    return float(np.degrees(abs(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))))


def test_first_order_kappa_about_9_degrees_off():
    """docs/theory.md, Translation: "Procedure 1's first-order kappa of eq. (24) is off by O(eps^3) (about 9 degrees for
    0.02 per cycle at eps = 0.1)" (tests/test_translate.py asserts only > 3 degrees)."""
    assert_doc_says("theory.md", "(about 9° for 0.02 per cycle at ε = 0.1)")
    d0 = tr.design(PAPER_GEOMETRY, PAPER_XI0, [0.02, 0.0], 0.1, exact=False)
    meas = S.simulate(PAPER_GEOMETRY, PAPER_XI0, d0.gait, 1, 2, route="general").poincare[1, 6:]
    assert_printed(_angle_deg(meas[:2], [1.0, 0.0]), "9")


@numerics
@pytest.mark.parametrize("start", STARTS)
def test_designed_displacement_equals_request_to_1e_11(start):
    """docs/theory.md, Translation: "the measured displacement per cycle equals the request to ~1e-11" (the requests of
    tests/test_translate.py, which asserts 1 degree / 2 % / 1e-4), measured by the simulator at its own step count."""
    assert_doc_says("theory.md", "equals the request to ~1e-11")
    xi0 = PAPER_XI0 if start == "as printed" else _ulps(PAPER_XI0)
    worst = 0.0
    for request in ([0.02, 0.0], [0.0, 0.02], [-0.01, 0.015], [0.01, 0.01, 0.003]):
        req = np.zeros(3)
        req[: len(request)] = request
        d = tr.design(PAPER_GEOMETRY, xi0, req, 0.1)
        assert d.converged
        meas = S.simulate(PAPER_GEOMETRY, xi0, d.gait, 1, 2, route="general").poincare[1, 6:] - xi0[6:]
        worst = max(worst, float(np.max(np.abs(meas - req))))
    assert_order(worst, 1e-11)


@numerics
@pytest.mark.parametrize("start", STARTS)
def test_goal_mode_reaches_to_1e_12_in_ceil_cycles(start):
    """docs/theory.md, Translation: "The goal mode ... reaches the goal to ~1e-12 in ceil(distance / max_step) cycles"
    (tests/test_translate.py asserts 1e-3 and a cycle range), on the shipped ``translate_goal.toml``."""
    assert_doc_says("theory.md", "reaches the goal to ~1e-12 in ⌈distance / max_step⌉ cycles")
    assert_doc_says("README.md", "reaches the goal to ~1e-12 in ⌈distance / max_step⌉ = 24 cycles")
    sc = _scenario_from("translate_goal.toml", start)
    run = translate_run.run_translate(sc)
    assert run.status == "ok" and run.reached
    goal = np.array(sc.translate.goal, dtype=float)
    end = run.result.poincare[-1, 6:]
    assert run.result.cycles == math.ceil(np.linalg.norm(goal[:2]) / sc.translate.max_step) == 24  # the README's 24
    assert_order(np.linalg.norm(end[:2] - goal[:2]), 1e-12)
    assert_order(end[2] - goal[2], 1e-12)


def test_uncentred_loop_is_centred_at_phi0_minus_eps_K1():
    """docs/theory.md, Translation: "a gait's root loop is centred at phi_.1(0) - eps K1, not at phi_.1(0)" (exact)."""
    assert_doc_says("theory.md", "a gait's root loop is centred at φ.1(0) − εK1, not at φ.1(0)")
    ts = np.linspace(0.0, PAPER.period, 4001)[:-1]
    loop = PHI1 + PAPER.integral(ts)
    np.testing.assert_allclose(loop.mean(axis=0), PHI1 - PAPER.epsilon * PAPER.K1, atol=1e-12)


def test_centring_drift_0_034_to_3e_5_and_turn_0_016_to_0():
    """docs/theory.md, Translation: "Centred, the paper's gait ... the sideways drift per cycle falls from 0.034 to 3e-5
    and the turn from 0.016 rad to 0" (tests/test_translate.py asserts > 0.03, > 0.015, < 1e-2 x, < 1e-6), and "Why the
    default Fig. 3 run is centred": "the literal run (paper_fig3_literal.toml) turns 0.016 rad and drifts 0.034 sideways
    per cycle", the centred default "moves -0.098 per cycle along -x with |dy| = 3e-5 and dtheta0 = 0 per cycle".  World
    frame: the literal run's first cycle (from theta0 = 0; later cycles turn with the heading), every cycle of the
    centred run (it does not turn, so each repeats the first)."""
    assert_doc_says(
        "theory.md", "the first cycle's sideways drift falls from 0.034 to 3e-5 and the turn from 0.016 rad to 0"
    )
    assert_doc_says(
        "scenarios.md",
        "turns 0.016 rad and drifts 0.034 sideways in its first cycle",
        "It then moves −0.098 per cycle along −x with |Δy| = 3e-5 and Δθ0 = 0 per cycle",
    )
    lit = translate_run.run_translate(load_scenario(SCEN / "paper_fig3_literal.toml"), cycles=2)
    cen = translate_run.run_translate(load_scenario(SCEN / "paper_fig3_translation.toml"), cycles=2)
    assert lit.lead_in is None and cen.lead_in is not None
    d_lit = np.diff(lit.result.poincare[:, 6:], axis=0)
    d_cen = np.diff(cen.result.poincare[:, 6:], axis=0)
    assert_printed(abs(d_lit[0, 1]), "0.034")
    assert_printed(abs(d_lit[0, 2]), "0.016")
    for k in range(2):
        assert_printed(d_cen[k, 0], "-0.098")
        assert_one_digit(abs(d_cen[k, 1]), 3e-5)
        assert abs(d_cen[k, 2]) < 1e-12


def test_centred_lead_in_and_prediction():
    """docs/scenarios.md, "Why the default Fig. 3 run is centred": "The lead-in itself moves the robot by (0.015,
    -0.188) and turns it by 0.163 rad before cycle 0 (in the JSON's lead_in.displacement ...)" and "For a centred gait
    the first-order prediction and equilibria are made at the loop's centre, the initial posture" (so the report's
    prediction is [-0.1005, 0, 0] and the stable equilibrium [pi/3, 0, -pi/3], rho = 0.9129)."""
    assert_doc_says("scenarios.md", "moves the robot by (0.015, −0.188) and turns it by 0.163 rad before cycle 0")
    cen = translate_run.run_translate(load_scenario(SCEN / "paper_fig3_translation.toml"), cycles=1)
    lead = cen.lead_in.xi_end[6:] - cen.lead_in.xi[0, 6:]
    for v, p in zip(lead, ("0.015", "-0.188", "0.163")):
        assert_printed(v, p)
    j = cen.as_json()
    np.testing.assert_allclose(j["lead_in"]["displacement"], lead, atol=1e-12)
    np.testing.assert_allclose(
        j["predicted_displacement_per_cycle"], gm.area_rule(PAPER_GEOMETRY, PAPER_XI0, PAPER, 2)[6:], atol=1e-12
    )
    stable = [e for e in cen.equilibria if e.stable]
    assert len(stable) == 1
    np.testing.assert_allclose(stable[0].hinge, [np.pi / 3, 0.0, -np.pi / 3], atol=1e-12)
    assert_printed(stable[0].spectral_radius, "0.9129")


def test_literal_run_ends_at_the_wide_arc():
    """docs/scenarios.md, "Why the default Fig. 3 run is centred": the literal run "ends, after 60 cycles, at pose
    (-4.07, 4.29, -0.95): a wide arc"."""
    assert_doc_says("scenarios.md", "ends, after 60 cycles, at pose (−4.07, 4.29, −0.95): a wide arc")
    assert_doc_says("README.md", "run.poincare[-1, 6:]  # [-4.07, 4.29, -0.95]")
    run = translate_run.run_translate(load_scenario(SCEN / "paper_fig3_literal.toml"))
    assert run.status == "ok" and run.result.cycles == 60
    for v, p in zip(run.result.poincare[-1, 6:], ("-4.07", "4.29", "-0.95")):
        assert_printed(v, p)


# ---------------------------------------------------------------------------------------------
# "Reshaping": the exact method


def _assert_exact_reshape_3e_10(run) -> None:
    assert run.status == "ok" and run.method == "exact"
    assert len(run.schedule) == 16
    assert_one_digit(run.final_shape_error, 3e-10)
    P = run.result.poincare
    for k in range(0, 16, 4):  # each block of 4 moves every joint by at most 0.6 rad
        assert np.max(np.abs(wrap(P[k + 4, :6] - P[k, :6]))) <= 0.6 + 1e-9
    assert_order(run.pose_drift, 1e-13)


@numerics
def test_exact_reshape_3e_10_in_16_cycles():
    """docs/theory.md, Reshaping, exact method: "blocks of 4 cycles ... an intermediate target at most 0.6 rad away per
    joint ... The paper's problem (phi0 = [-0.7, -1, -0.8, 2.2, 2.3, 2.2] -> 0) reaches 3e-10 rad in 16 cycles"
    (tests/test_reshape.py asserts <= 1e-3 in <= 300 cycles), by the shipped ``reshape_exact.toml``, the final
    error as the simulator measures it."""
    assert_doc_says("theory.md", "most 0.6 rad away per joint", "reaches 3e-10 rad in 16 cycles")
    sc = load_scenario(SCEN / "reshape_exact.toml")
    np.testing.assert_array_equal(sc.xi0(), RESHAPE_XI0)
    _assert_exact_reshape_3e_10(reshape_run.run_reshape(sc))


@numerics
def test_exact_reshape_3e_10_in_16_cycles_survives_ulps():
    """The same docs number from a start moved by a few ulps."""
    sc = load_scenario(SCEN / "reshape_exact.toml").model_copy(deep=True)
    sc.initial.shape = [float(v) for v in RESHAPE_XI0_ULPS[:6]]
    assert 0 < np.max(np.abs(sc.xi0() - RESHAPE_XI0)) < 1e-13
    _assert_exact_reshape_3e_10(reshape_run.run_reshape(sc))


# ---------------------------------------------------------------------------------------------
# "Reshaping": Procedure 2 on the paper's problem (the default 20 + 100 split; one run, ~15 s)


def _p2_scenario(xi0: np.ndarray):
    sc = load_scenario(SCEN / "paper_fig6_8_reshape.toml").model_copy(deep=True)
    sc.initial.shape = [float(v) for v in xi0[:6]]
    assert (sc.gait.epsilon, sc.gait.cycles, sc.reshape.hinge_vicinity) == (0.1, 120, -2.7)
    return sc


@pytest.fixture(scope="module")
def p2_default():
    np.testing.assert_array_equal(load_scenario(SCEN / "paper_fig6_8_reshape.toml").xi0(), RESHAPE_XI0)
    return reshape_run.run_reshape(_p2_scenario(RESHAPE_XI0))


@pytest.fixture(scope="module")
def p2_default_ulps():
    return reshape_run.run_reshape(_p2_scenario(RESHAPE_XI0_ULPS))


def _assert_p2_default(run) -> None:
    assert run.method == "paper" and run.phases == {"M1 approach": 0, "M2 transfer": 20}
    # docs/cli.md, Exit codes: "the default paper problem ends on the target (1e-12 rad) against the tolerance
    # 1e-3, so trident reshape with no file exits 0"
    assert run.status == "ok" and run.sc.reshape.tolerance == 1e-3 and run.plan["plan_converged"] is True
    P = run.result.poincare
    assert_order(run.final_shape_error, 1e-12)
    for v, p in zip(P[20, 3:6], ("-2.61", "-2.46", "-2.83")):
        assert_printed(v, p)
    assert_order(np.max(np.abs(wrap(P[-1, 3:6] - run.target[3:6]))), 1e-12)
    assert_printed(run.plan["switch_residual_first_order_plan"], "0.29")


@numerics
def test_procedure2_final_error_1e_12(p2_default):
    """docs/results.md, Procedure 2 on the paper's problem: "on the paper's problem (120 cycles, eps = 0.1, phi_.2^# =
    -2.7): final error ~1e-12 rad with the default 20 + 100 split (the plan converged; the hinges at the switch -2.61,
    -2.46, -2.83 ...; the hinges end on phi_.2^ref to 1e-12 ...)" and the table's 20 + 100 column: 0.29 with the paper's
    first-order phi_.1^M (tests/test_reshape.py asserts the simulated run ends within 1e-8)."""
    assert_doc_says(
        "results.md",
        "**final error ~1e-12 rad** with the default 20 + 100 split",
        "the hinges at the switch −2.61, −2.46, −2.83",
        "the hinges end on φ.2^ref to 1e-12",
        "| final error (rad) | 0.006 (stalled) | 0.12 (stalled) | 0.14 (stalled) | **~1e-12** |",
    )
    assert_doc_says("cli.md", "on the default paper problem its planner ends ~1e-12 rad")
    _assert_p2_default(p2_default)


@numerics
def test_procedure2_final_error_1e_12_survives_ulps(p2_default_ulps):
    _assert_p2_default(p2_default_ulps)


def test_procedure2_pose_drift_1e_13(p2_default):
    """docs/theory.md, Reshaping: "In Case 1 the pose returns exactly after every cycle (pose drift ~1e-13 over 120
    cycles)" and "pose drift 5e-14" (tests/test_reshape.py asserts < 1e-9).  A rounding-level number: pinned as its
    order."""
    assert_doc_says("theory.md", "(pose drift ~1e-13 over 120 cycles)")
    assert_order(p2_default.pose_drift, 1e-13)


FIRST_ORDER_ROWS = [(60, 60, "0.31"), (40, 80, "0.24"), (30, 90, "0.24"), (30, 120, "0.27"), (40, 160, "0.28")]


def _assert_first_order_row(xi0, k_a, k_b, printed) -> None:
    r = reshape.procedure2(
        PAPER_GEOMETRY, xi0, np.zeros(6), -2.7, 0.1, 1.0, cycles=k_a + k_b, k_a=k_a, k_b=k_b, max_iter=0
    )
    res = S.simulate(PAPER_GEOMETRY, xi0, r.schedule, case=1)
    err = float(np.max(np.abs(wrap(res.xi_end[:6]))))
    assert err == pytest.approx(r.plan["switch_residual_first_order_plan"], abs=1e-8)
    assert_printed(err, printed)


@numerics
@pytest.mark.parametrize("k_a,k_b,printed", FIRST_ORDER_ROWS)
def test_procedure2_first_order_plan_row(k_a, k_b, printed):
    """docs/results.md, the table's row "same plan with the paper's first-order phi_.1^M" (20 + 100 is in
    test_procedure2_final_error_1e_12): the first-order plan alone is cheap (procedure2 with no iteration of
    the switch, ~1 s), its final error as the simulator measures it."""
    assert_doc_says(
        "results.md", "| same plan with the paper's first-order φ.1^M | 0.31 | 0.24 | 0.24 | 0.29 | 0.27 | 0.28 |"
    )
    _assert_first_order_row(RESHAPE_XI0, k_a, k_b, printed)


@numerics
@pytest.mark.parametrize("k_a,k_b,printed", FIRST_ORDER_ROWS)
def test_procedure2_first_order_plan_row_survives_ulps(k_a, k_b, printed):
    _assert_first_order_row(RESHAPE_XI0_ULPS, k_a, k_b, printed)


def _assert_first_order_at_minus_2_9(xi0) -> None:
    r = reshape.procedure2(PAPER_GEOMETRY, xi0, np.zeros(6), -2.9, 0.1, 1.0, cycles=120, max_iter=0)
    assert_printed(r.plan["switch_residual_first_order_plan"], "3.2")


@numerics
def test_procedure2_first_order_plan_at_minus_2_9_is_3_rad_off():
    """docs/results.md: "phi_.2^# closer to -pi makes the transfer's first cycles need enormous loops (at -2.9,
    with the default split, some of them cannot be solved and the first-order plan ends 3.2 rad off)": the
    paper's problem, 120 cycles, the default split, the first-order plan alone (procedure2 with no iteration of
    the switch); "off" is the unwrapped root error at the end (the plan's own residual)."""
    assert_doc_says("results.md", "the first-order plan ends 3.2 rad off")
    _assert_first_order_at_minus_2_9(RESHAPE_XI0)


@numerics
def test_procedure2_first_order_plan_at_minus_2_9_survives_ulps():
    _assert_first_order_at_minus_2_9(RESHAPE_XI0_ULPS)


# ---------------------------------------------------------------------------------------------
# "Sweeps": the bounds


def test_sweep_bounds_are_the_codes():
    """docs/scenarios.md, The table: "Axis sizes are counted before any axis is built (at most 10^7 values per axis,
    2^62 points, 10^7 chunks)" (tests/test_hostile_sweep.py sends inputs beyond each)."""
    assert_doc_says("scenarios.md", "at most 10⁷ values per axis, 2⁶² points, 10⁷ chunks")
    assert (
        sweep_points.MAX_AXIS_VALUES == 10**7 and sweep_points.MAX_ANY_POINTS == 2**62 and sweep_run.MAX_CHUNKS == 10**7
    )
