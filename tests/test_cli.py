"""The command line: every command and option, the JSON contract, exit codes and clear failures.

Exit codes (trident_cli/cli.py): 0 done, 1 goal not reached within gait.cycles, 2 bad input, 3 stopped
at a singular posture during the run, 130 interrupted.  Every failure must print one clear message
on stderr and no traceback; with --json, stdout must hold exactly one JSON object with the status.

Truths used: the paper's numbers and the facts of CONVENTIONS.md, the physical meaning of the
payload (the measured displacement is the first Poincare step of the pose), and a replay of the
printed schedule through :func:`trident_cli.dynamics.simulate.simulate` (the run must be reproducible from
its own JSON alone).  Recording content is tested elsewhere; here only that the file is written.
"""

from __future__ import annotations

import json
import math
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import (  # noqa: E402
    UNWRITABLE_OUT,
    UNWRITABLE_OUT_IDS,
    assert_clean,
    assert_failure,
    invoke,
    json_of,
    scenario_file,
    unwritable_out,
)

from trident_cli.core.meta import __version__
from trident_cli.model import kinematics
from trident_cli.model.geometry import PAPER_GEOMETRY

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
PAPER = SCEN / "paper_fig3_translation.toml"
#: The paper's Fig. 3 taken literally (not centred): the numbers of CONVENTIONS.md
LITERAL = SCEN / "paper_fig3_literal.toml"
PLUS_X = SCEN / "translate_plus_x.toml"
GOAL = SCEN / "translate_goal.toml"

PHI0 = np.array([math.pi / 2, 0.0, -math.pi / 2])  # the paper's root angles
XI0 = np.array([math.pi / 2, 0, -math.pi / 2, 0, 0, 0, 0, 0, 0])
TRANSLATE_KEYS = {
    "status",
    "message",
    "final_state",
    "poincare",
    "kappa",
    "K1",
    "K2",
    "requested_displacement_per_cycle",
    "predicted_displacement_per_cycle",
    "measured_displacement_per_cycle",
    "equilibrium",
    "equilibria",
    "timing",
    "recording",
    "schedule",
}
ANALYZE_KEYS = {
    "status",
    "larc_rank",
    "larc_singular_values",
    "larc_rank_case2",
    "singularity_margin",
    "kappa",
    "K1",
    "K2",
    "predicted_displacement_per_cycle",
    "equilibria",
    "exact_cycle",
}


# ---------------------------------------------------------------------------------------------
# helpers


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Run every test in its own folder, so no recording lands in the repository."""
    monkeypatch.chdir(tmp_path)


# module-level runs shared by several tests (each costs about a second)


@pytest.fixture(scope="module")
def analyze_default() -> dict:
    """The literal Fig. 3 scenario (the numbers of CONVENTIONS.md are made at the initial posture)."""
    r = invoke(["analyze", LITERAL, "--json"])
    assert r.exit_code == 0, r.output
    return json_of(r)


@pytest.fixture(scope="module")
def translate_default() -> dict:
    """The literal Fig. 3 scenario (not centred)."""
    r = invoke(["translate", LITERAL, "--no-record", "--json"])
    assert r.exit_code == 0, r.output
    return json_of(r)


@pytest.fixture(scope="module")
def translate_plus_x() -> dict:
    r = invoke(["translate", PLUS_X, "--no-record", "--json"])
    assert r.exit_code == 0, r.output
    return json_of(r)


@pytest.fixture(scope="module")
def translate_goal() -> dict:
    r = invoke(["translate", GOAL, "--no-record", "--json"])
    assert r.exit_code == 0, r.output
    return json_of(r)


# ---------------------------------------------------------------------------------------------
# help, version, schema


def test_help_lists_the_commands():
    r = invoke(["--help"])
    assert r.exit_code == 0
    assert_clean(r)
    for cmd in ("analyze", "translate", "schema", "version"):
        assert cmd in r.stdout


def test_no_arguments_shows_usage():
    r = invoke([])
    assert_clean(r)
    assert "Usage" in r.output and "translate" in r.output


@pytest.mark.parametrize(
    "cmd, options",
    [
        ("analyze", ["--json"]),
        ("translate", ["--out", "--cycles", "--no-record", "--json", "--open"]),
        ("schema", []),
        ("version", []),
    ],
)
def test_command_help(cmd, options):
    r = invoke([cmd, "--help"])
    assert r.exit_code == 0, r.output
    assert_clean(r)
    for opt in options:
        assert opt in r.stdout, (cmd, opt)


def test_unknown_command_is_a_usage_error():
    r = invoke(["bogus"])
    assert_clean(r)
    assert r.exit_code == 2


def test_version():
    r = invoke(["version"])
    assert r.exit_code == 0
    assert r.stdout.strip() == __version__ == metadata.version("trident-snake")


def test_schema_command():
    r = invoke(["schema"])
    assert r.exit_code == 0
    s = json.loads(r.stdout)
    assert {"robot", "initial", "gait", "translate", "reshape"} <= set(s["properties"])


# ---------------------------------------------------------------------------------------------
# analyze


def test_analyze_json_keys(analyze_default):
    d = analyze_default
    assert ANALYZE_KEYS <= set(d), ANALYZE_KEYS - set(d)
    assert d["status"] == "ok"
    assert set(d["kappa"]) == {"k12", "k23", "k31"}
    assert len(d["K1"]) == 3 and len(d["K2"]) == 3
    assert len(d["predicted_displacement_per_cycle"]) == 3
    for e in d["equilibria"]:
        assert {"hinge", "spectral_radius", "stable", "verdict"} <= set(e)
        assert len(e["hinge"]) == 3
        assert e["verdict"] in ("stable", "unstable", "marginal")
        assert e["stable"] == (e["verdict"] == "stable")
        assert e["stable"] == (e["spectral_radius"] < 1)


def test_analyze_default_is_the_paper(analyze_default):
    d = analyze_default
    n = 9
    assert d["larc_rank"] == n and d["larc_rank_case2"] == n  # controllable, Case 1 and Case 2
    sv = np.array(d["larc_singular_values"])
    assert sv.shape == (n,) and np.all(sv > 0) and np.all(np.diff(sv) <= 0)
    assert 0 < d["singularity_margin"]
    assert d["singularity_margin"] == pytest.approx(kinematics.singularity_margin(PAPER_GEOMETRY, XI0[:6]), rel=1e-12)
    np.testing.assert_allclose(d["K1"], [0, -0.69, 0])
    np.testing.assert_allclose(d["K2"], [0.49, 0, 0.49])
    # kappa = K1 x K2 (eq. (17)-(18)): (k12, k23, k31) = (0.3381, -0.3381, 0), CONVENTIONS.md
    k = d["kappa"]
    assert (k["k12"], k["k23"], k["k31"]) == pytest.approx((0.69 * 0.49, -0.69 * 0.49, 0.0), abs=1e-12)
    # first-order prediction of the first cycle: [-0.1005, 0, 0] (CONVENTIONS.md)
    np.testing.assert_allclose(d["predicted_displacement_per_cycle"], [-0.1005, 0, 0], atol=1e-4)


def test_analyze_paper_equilibrium_is_stable(analyze_default):
    eqs = analyze_default["equilibria"]
    target = np.array([math.pi / 3, 0, -math.pi / 3])
    hits = [e for e in eqs if np.allclose(e["hinge"], target, atol=1e-6)]
    assert len(hits) == 1, [e["hinge"] for e in eqs]
    e = hits[0]
    assert e["stable"] is True and e["verdict"] == "stable" and e["spectral_radius"] < 1


def test_analyze_exact_cycle(analyze_default):
    c = analyze_default["exact_cycle"]
    assert c is not None, analyze_default.get("exact_cycle_reason")
    assert {"hinge", "multipliers", "multipliers_abs"} <= set(c)
    z = np.array(c["multipliers"], dtype=float)
    assert z.shape == (3, 2)  # [[re, im], ...]
    # the hinges decouple per branch in Case 2: real multipliers (CONVENTIONS.md), all inside the unit circle
    np.testing.assert_allclose(z[:, 1], 0.0, atol=1e-12)
    assert np.all(np.abs(z[:, 0]) < 1)
    np.testing.assert_allclose(c["multipliers_abs"], np.hypot(z[:, 0], z[:, 1]), rtol=1e-12)
    # the exact limit sits O(eps) from the first-order equilibrium [pi/3, 0, -pi/3] (about 0.28 in phi22)
    h = np.array(c["hinge"])
    assert np.max(np.abs(h - [math.pi / 3, 0, -math.pi / 3])) < 0.4


def test_analyze_given_scenario_equals_default():
    r = invoke(["analyze", PAPER, "--json"])
    assert r.exit_code == 0
    assert json_of(r) == json_of(invoke(["analyze", "--json"]))


@pytest.mark.parametrize("path", [PLUS_X, GOAL], ids=["plus_x", "goal"])
def test_analyze_translate_requests(path):
    r = invoke(["analyze", path, "--json"])
    assert r.exit_code == 0, r.output
    d = json_of(r)
    assert ANALYZE_KEYS <= set(d)
    assert d["gait_source"].startswith("procedure 1")


def test_analyze_plus_x_predicts_plus_x():
    d = json_of(invoke(["analyze", PLUS_X, "--json"]))
    ex = np.array(d["exact_displacement_per_cycle"])
    assert ex[0] == pytest.approx(0.02, rel=0.02) and abs(ex[1]) < 1e-4 and abs(ex[2]) < 1e-4


def test_analyze_human_report():
    r = invoke(["analyze"])
    assert r.exit_code == 0, r.output
    assert_clean(r)
    assert "LARC" in r.stdout and "stable" in r.stdout


def test_analyze_exact_cycle_null_with_a_reason(tmp_path):
    """One link per branch: no hinges, so no exact hinge orbit; the JSON says null and why."""
    p = scenario_file(
        tmp_path,
        """\
        name = "single"
        [robot]
        links_per_branch = 1
        [initial]
        shape = ["pi/2", 0, "-pi/2"]
        [gait]
        K1 = [0, -0.69, 0]
        K2 = [0.49, 0, 0.49]
        """,
    )
    d = json_of(invoke(["analyze", p, "--json"]))
    assert d["exact_cycle"] is None
    assert isinstance(d["exact_cycle_reason"], str) and d["exact_cycle_reason"]
    assert d["larc_rank"] == 6


def test_analyze_reshape_scenario_does_not_crash(tmp_path):
    """analyze takes a reshape (Case 1) scenario too; it must analyse it or refuse cleanly (exit 2)."""
    p = scenario_file(tmp_path, 'name = "r"\nmode = "reshape"\n[reshape]\ntarget_shape = [0, 0, 0, 0, 0, 0]\n')
    r = invoke(["analyze", p, "--json"])
    assert_clean(r)
    assert r.exit_code in (0, 2), r.output


def test_analyze_case1_explicit_gait(tmp_path):
    p = scenario_file(tmp_path, 'name = "r"\nmode = "reshape"\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n')
    d = json_of(invoke(["analyze", p, "--json"]))
    assert d["case"] == 1
    # Case 1: int u dt = 0 over a cycle, the pose returns exactly
    np.testing.assert_allclose(d["exact_displacement_per_cycle"], 0.0, atol=0)


# ---------------------------------------------------------------------------------------------
# translate


def test_translate_default_json(translate_default):
    d = translate_default
    assert TRANSLATE_KEYS <= set(d), TRANSLATE_KEYS - set(d)
    assert d["status"] == "ok"
    cycles = 60  # gait.cycles of the paper scenario
    P = np.array(d["poincare"])
    assert P.shape == (cycles + 1, 9)
    np.testing.assert_array_equal(P[0], XI0)
    assert len(d["final_state"]) == 9
    np.testing.assert_allclose(d["final_state"], P[-1], rtol=0, atol=1e-13)
    assert set(d["kappa"]) == {"k12", "k23", "k31"}
    np.testing.assert_allclose(d["K1"], [0, -0.69, 0])
    np.testing.assert_allclose(d["K2"], [0.49, 0, 0.49])
    assert d["requested_displacement_per_cycle"] is None  # explicit gait
    assert len(d["predicted_displacement_per_cycle"]) == 3
    np.testing.assert_allclose(d["measured_displacement_per_cycle"], P[1, 6:] - P[0, 6:], rtol=0, atol=1e-15)
    assert d["timing"]["simulate_s"] > 0
    assert d["recording"] is None
    eq = d["equilibrium"]
    assert {"hinge", "spectral_radius", "stable", "verdict"} <= set(eq)
    assert isinstance(d["equilibria"], list) and d["equilibria"]
    sched = d["schedule"]
    assert len(sched) == cycles
    for k, s in enumerate(sched):
        assert set(s) == {"cycle", "K1", "K2", "epsilon", "omega"}
        assert s["cycle"] == k
        assert s["K1"] == d["K1"] and s["K2"] == d["K2"]
        assert (s["epsilon"], s["omega"]) == (0.2, 1.0)


def test_translate_paper_moves_towards_minus_x(translate_default):
    d = translate_default
    m = np.array(d["measured_displacement_per_cycle"])
    # CONVENTIONS.md: the exact first cycle moves about [-0.096, +0.034, -0.016]
    np.testing.assert_allclose(m, [-0.0964, 0.0344, -0.0159], atol=5e-4)
    np.testing.assert_allclose(d["predicted_displacement_per_cycle"], [-0.1005, 0, 0], atol=1e-4)
    assert d["final_state"][6] < -0.5  # after 60 cycles, well on the -x side
    eq = d["equilibrium"]
    np.testing.assert_allclose(eq["hinge"], [math.pi / 3, 0, -math.pi / 3], atol=1e-6)
    assert eq["stable"] is True and eq["verdict"] == "stable"


def test_default_translate_moves_as_the_paper_says():
    """The default (scenarios/paper_fig3_translation.toml, centred): "y and theta0 after one cycle return to
    initial value, but x moves along x-axis to the minus direction" (Sec. IV-B), every cycle."""
    d = json_of(invoke(["translate", "--no-record", "--json"]))
    assert d["status"] == "ok" and d["name"] == "paper-fig3-translation" and "lead_in" in d
    P = np.array(d["poincare"])
    steps = np.diff(P[:, 6:], axis=0)
    np.testing.assert_allclose(steps[:, 0], -0.098, atol=5e-4)  # the README: -0.098 per cycle towards -x
    assert np.max(np.abs(steps[:, 1])) < 5e-5 and np.max(np.abs(steps[:, 2])) < 1e-12  # README: 3e-5 and 0
    # the lead-in itself moves and turns the robot before cycle 0 (in the JSON and the recording's design text)
    np.testing.assert_allclose(P[0, 6:], d["lead_in"]["displacement"], atol=1e-12)
    np.testing.assert_allclose(d["lead_in"]["displacement"], [0.015, -0.188, 0.163], atol=5e-4)
    # the end pose of 60 cycles, and the literal file's (the README's numbers)
    np.testing.assert_allclose(P[-1, 6:], [-5.863, -0.189, 0.163], atol=5e-4)
    lit = json_of(invoke(["translate", LITERAL, "--no-record", "--json"]))
    np.testing.assert_allclose(lit["final_state"][6:], [-4.07, 4.29, -0.95], atol=5e-3)


def test_literal_scenario_drifts_sideways(translate_default):
    """Not centred, the same gait turns and drifts every cycle: the wide arc of CONVENTIONS.md."""
    m = np.array(translate_default["measured_displacement_per_cycle"])
    assert abs(m[1]) > 0.03 and abs(m[2]) > 0.01


def test_translate_root_angles_return_every_cycle(translate_default):
    """Case 2: u = root rates with zero mean, so phi_.1 is periodic: every Poincare row starts at phi_.1(0)."""
    P = np.array(translate_default["poincare"])
    np.testing.assert_allclose(P[:, :3], np.tile(PHI0, (P.shape[0], 1)), atol=1e-9)


@pytest.mark.parametrize("n", [1, 5])
def test_translate_cycles_option(translate_default, n):
    d = json_of(invoke(["translate", LITERAL, "--no-record", "--json", "--cycles", n]))
    P = np.array(d["poincare"])
    assert P.shape == (n + 1, 9)
    assert len(d["schedule"]) == n
    # same gait, same start: the first n cycles of the 60-cycle run
    np.testing.assert_allclose(P, np.array(translate_default["poincare"])[: n + 1], rtol=0, atol=1e-12)


def test_translate_human_report():
    r = invoke(["translate", "--no-record", "--cycles", "2"])
    assert r.exit_code == 0, r.output
    assert_clean(r)
    assert "final pose" in r.stdout and "cycles completed" in r.stdout


def test_translate_plus_x_moves_as_requested(translate_plus_x):
    d = translate_plus_x
    req = np.array(d["requested_displacement_per_cycle"])
    np.testing.assert_allclose(req, [0.02, 0, 0])
    m = np.array(d["measured_displacement_per_cycle"])
    P = np.array(d["poincare"])
    np.testing.assert_allclose(m, P[1, 6:] - P[0, 6:], atol=1e-15)
    ang = math.degrees(math.atan2(m[1], m[0]) - math.atan2(req[1], req[0]))
    assert abs(ang) < 1.0, f"direction off by {ang:.3f} deg"
    assert np.hypot(m[0], m[1]) == pytest.approx(np.hypot(req[0], req[1]), rel=0.02)
    assert abs(m[2] - req[2]) < 1e-4
    assert len(d["schedule"]) == 60 and P.shape == (61, 9)


def test_translate_goal_is_reached(translate_goal):
    d = translate_goal
    g = d["goal"]
    assert g["reached"] is True
    target = np.array([1.0, -0.6, 0.0])
    np.testing.assert_allclose(g["target"], target)
    xe = np.array(d["final_state"])
    assert np.hypot(*(xe[6:8] - target[:2])) <= 1e-3
    assert abs(xe[8] - target[2]) <= 1e-3
    assert g["final_error"] <= g["tolerance"] == 1e-3
    P = np.array(d["poincare"])
    assert P.shape == (g["cycles_used"] + 1, 9)
    assert len(d["schedule"]) == g["cycles_used"] <= 100
    assert d["requested_displacement_per_cycle"] is None


def test_translate_goal_not_reached_exits_1(tmp_path):
    p = scenario_file(
        tmp_path,
        """\
        name = "far"
        [gait]
        epsilon = 0.1
        cycles = 3
        [translate]
        goal = [5.0, 0.0]
        """,
    )
    r = invoke(["translate", p, "--no-record", "--json"])
    d = assert_failure(r, 1, "not_reached")
    assert d["goal"]["reached"] is False
    assert np.array(d["poincare"]).shape == (4, 9)
    assert len(d["schedule"]) == 3
    assert "not reached" in r.stderr


def test_translate_goal_cycles_option_exits_1():
    r = invoke(["translate", GOAL, "--no-record", "--json", "--cycles", "3"])
    d = assert_failure(r, 1, "not_reached")
    assert len(d["schedule"]) == 3


# ---------------------------------------------------------------------------------------------
# replay: the JSON alone reproduces the run


@pytest.mark.parametrize("which", ["translate_default", "translate_plus_x", "translate_goal"])
def test_replay_from_the_json_schedule(request, which):
    from trident_cli.dynamics.simulate import simulate
    from trident_cli.model.gait import Gait

    d = request.getfixturevalue(which)
    gaits = [Gait(np.array(s["K1"]), np.array(s["K2"]), s["epsilon"], s["omega"]) for s in d["schedule"]]
    P = np.array(d["poincare"])
    res = simulate(PAPER_GEOMETRY, P[0], gaits, case=2)
    assert res.status == "ok"
    np.testing.assert_allclose(res.xi_end, d["final_state"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.poincare, P, rtol=0, atol=1e-8)


# ---------------------------------------------------------------------------------------------
# bad input: exit 2, a message on stderr, and a JSON status with --json


SINGULAR_START_EXPLICIT = """\
    name = "singular-start"
    [initial]
    shape = ["2*pi/3", 0, "-2*pi/3", 0, 0, 0]
    [gait]
    K1 = [0, -0.69, 0]
    K2 = [0.49, 0, 0.49]
    """

BAD_FILES = {
    "syntax": ('name = "x"\n[gait]\nepsilon = 0.2.3\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n', ["line 3"]),
    "unknown_key": (
        'name = "x"\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\nepsilom = 0.2\n',
        ["gait.epsilom", "epsilon"],
    ),
    "wrong_field": ('name = "x"\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\ncycles = "many"\n', ["gait.cycles"]),
    "wrong_shape": (
        'name = "x"\n[initial]\npose = [0, 0]\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n',
        ["initial.pose"],
    ),
    "non_finite": (
        'name = "x"\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\nepsilon = nan\n',
        ["gait.epsilon", "finite"],
    ),
    "infinite": ('name = "x"\n[gait]\nK1 = [0, -inf, 0]\nK2 = [0.49, 0, 0.49]\n', ["gait.K1", "finite"]),
    "nothing_to_run": ('name = "x"\n', ["nothing to run"]),
    # phi_.1 = [2pi/3, 0, -2pi/3]: all three links along +x, the proximal axles parallel (margin exactly 0)
    "singular_start": (textwrap.dedent(SINGULAR_START_EXPLICIT), ["singular"]),
    "singular_start_direction": (
        'name = "s"\n[initial]\nshape = ["2*pi/3", 0, "-2*pi/3", 0, 0, 0]\n[translate]\ndirection = [0.01, 0]\n',
        ["singular"],
    ),
    "singular_start_goal": (
        'name = "s"\n[initial]\nshape = ["2*pi/3", 0, "-2*pi/3", 0, 0, 0]\n[translate]\ngoal = [0.5, 0]\n',
        ["singular"],
    ),
}


def test_the_singular_start_is_singular():
    phi = np.array([2 * math.pi / 3, 0, -2 * math.pi / 3, 0, 0, 0])
    assert kinematics.singularity_margin(PAPER_GEOMETRY, phi) < 1e-12
    assert abs(np.linalg.det(kinematics.proximal_block(PAPER_GEOMETRY, phi))) < 1e-12


@pytest.mark.parametrize("cmd", ["analyze", "translate"])
@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_scenario_file(tmp_path, cmd, case):
    text, words = BAD_FILES[case]
    p = scenario_file(tmp_path, text)
    args = [cmd, p, "--json"] + (["--no-record"] if cmd == "translate" else [])
    d = assert_failure(invoke(args), 2, "invalid_input")
    for w in words:
        assert w in d["message"], (w, d["message"])
    if not case.startswith("singular"):
        assert str(p) in d["message"]  # names the file


@pytest.mark.parametrize("cmd", ["analyze", "translate"])
@pytest.mark.parametrize("case", ["syntax", "unknown_key", "singular_start"])
def test_bad_scenario_file_without_json(tmp_path, cmd, case):
    p = scenario_file(tmp_path, BAD_FILES[case][0])
    args = [cmd, p] + (["--no-record"] if cmd == "translate" else [])
    r = invoke(args)
    assert_failure(r, 2, "invalid_input", json_mode=False)
    assert "{" not in r.stdout  # no JSON without --json


@pytest.mark.parametrize("cmd", ["analyze", "translate"])
def test_missing_file(tmp_path, cmd):
    d = assert_failure(invoke([cmd, tmp_path / "nope.toml", "--json"]), 2, "invalid_input")
    assert "nope.toml" in d["message"] and "no such" in d["message"]


@pytest.mark.parametrize("cmd", ["analyze", "translate"])
def test_directory_as_scenario(tmp_path, cmd):
    d = assert_failure(invoke([cmd, tmp_path, "--json"]), 2, "invalid_input")
    assert "directory" in d["message"]


def test_reshape_scenario_given_to_translate(tmp_path):
    p = scenario_file(tmp_path, 'name = "r"\nmode = "reshape"\n[reshape]\ntarget_shape = [0, 0, 0, 0, 0, 0]\n')
    d = assert_failure(invoke(["translate", p, "--no-record", "--json"]), 2, "invalid_input")
    assert "reshape" in d["message"] and str(p) in d["message"]


def test_reshape_mode_with_an_explicit_gait_given_to_translate(tmp_path):
    p = scenario_file(tmp_path, 'name = "r"\nmode = "reshape"\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n')
    assert_failure(invoke(["translate", p, "--no-record", "--json"]), 2, "invalid_input")


def test_wrong_command_message_names_an_existing_command(tmp_path):
    """The message says "run `trident <cmd>` on it": that command must exist."""
    import re

    p = scenario_file(tmp_path, 'name = "r"\nmode = "reshape"\n[reshape]\n')
    d = assert_failure(invoke(["translate", p, "--no-record", "--json"]), 2, "invalid_input")
    m = re.search(r"`trident (\w+)`", d["message"])
    assert m, d["message"]
    r = invoke([m.group(1), "--help"])
    assert r.exit_code == 0, f"the message suggests `trident {m.group(1)}`, which does not exist"


@pytest.mark.parametrize("out", UNWRITABLE_OUT, ids=UNWRITABLE_OUT_IDS)
def test_unwritable_out(tmp_path, out):
    out = unwritable_out(tmp_path, out)
    r = invoke(["translate", "--out", out, "--cycles", "1", "--json"])
    d = assert_failure(r, 2, "invalid_input")
    assert "--out" in d["message"] and out in d["message"]
    # checked before the run: nothing simulated
    assert "poincare" not in d


def test_unwritable_out_without_json(tmp_path):
    (tmp_path / "FILE").write_text("x")
    r = invoke(["translate", "--out", tmp_path / "FILE" / "x.rrd", "--cycles", "1"])
    assert_failure(r, 2, "invalid_input", json_mode=False)


def test_cycles_zero_is_a_usage_error():
    r = invoke(["translate", "--no-record", "--cycles", "0"])
    assert_clean(r)
    assert r.exit_code == 2
    assert "--cycles" in r.stderr


def test_cycles_zero_with_json_still_prints_json():
    """--json promises one JSON object on stdout; a bad option value is bad input like any other."""
    r = invoke(["translate", "--no-record", "--cycles", "0", "--json"])
    assert r.exit_code == 2
    d = json_of(r)
    assert d["status"] == "invalid_input"


# ---------------------------------------------------------------------------------------------
# singular during the run: exit 3


def _root_line_singular_s(direction: np.ndarray, lo: float, hi: float) -> float:
    """s with det(proximal block) = 0 at phi_.1 = PHI0 + s direction (brentq on the sign change)."""
    from scipy.optimize import brentq

    def det(s: float) -> float:
        phi = np.r_[PHI0 + s * direction, 0.0, 0.0, 0.0]
        return float(np.linalg.det(kinematics.proximal_block(PAPER_GEOMETRY, phi)))

    s = brentq(det, lo, hi, xtol=1e-15)
    assert kinematics.singularity_margin(PAPER_GEOMETRY, np.r_[PHI0 + s * direction, 0, 0, 0]) < 1e-12
    return s


def _singular_run_file(tmp_path: Path, direction, amplitude: float, eps: float = 0.2, cycles: int = 3) -> Path:
    """K1 = 0, K2 = direction amplitude / eps: phi_.1(t) = PHI0 + direction amplitude sin t."""
    k2 = [float(v) for v in np.asarray(direction, float) * amplitude / eps]
    return scenario_file(
        tmp_path,
        f"""\
        name = "to-singular"
        [gait]
        epsilon = {eps!r}
        cycles = {cycles}
        K1 = [0, 0, 0]
        K2 = [{k2[0]!r}, {k2[1]!r}, {k2[2]!r}]
        """,
    )


def _check_singular_payload(d: dict, phi_stop: np.ndarray) -> None:
    assert np.array(d["poincare"]).shape == (1, 9)  # stopped within cycle 0
    assert d["schedule"] == []
    xe = np.array(d["final_state"])
    assert np.all(np.isfinite(xe))
    np.testing.assert_allclose(xe[:3], phi_stop, atol=0.02)
    assert kinematics.singularity_margin(PAPER_GEOMETRY, xe[:6]) <= 1e-3 * 1.0001
    assert "singular" in d["message"]


def test_singular_during_run_generic(tmp_path):
    """phi_31 alone moves; the roots touch the singular set at t = pi/2 (brentq root, det not exactly 0)."""
    direction = np.array([0.0, 0.0, 1.0])
    s = _root_line_singular_s(direction, 0.3, 2.0)
    r = invoke(["translate", _singular_run_file(tmp_path, direction, s), "--no-record", "--json"])
    d = assert_failure(r, 3, "singular")
    _check_singular_payload(d, PHI0 + s * direction)


def test_singular_during_run_exactly_singular_point(tmp_path):
    """Roots move along [1, 0, -1] and touch [2pi/3, 0, -2pi/3] (det exactly 0 in floating point) at t = pi/2."""
    direction = np.array([1.0, 0.0, -1.0])
    s = _root_line_singular_s(direction, 0.3, 1.0)
    assert s == pytest.approx(math.pi / 6, abs=1e-12)
    r = invoke(["translate", _singular_run_file(tmp_path, direction, math.pi / 6), "--no-record", "--json"])
    d = assert_failure(r, 3, "singular")
    _check_singular_payload(d, PHI0 + s * direction)


def test_singular_crossing_mid_step_stops_at_the_first_crossing(tmp_path):
    """The roots cross the singular set transversally at t = asin(1/3) ~ 0.34 (between step ends):
    the run must stop there, not step over it and go on with a diverged state."""
    direction = np.array([0.0, 0.0, 1.0])
    s = _root_line_singular_s(direction, 0.3, 2.0)
    r = invoke(["translate", _singular_run_file(tmp_path, direction, 3 * s, cycles=2), "--no-record", "--json"])
    d = assert_failure(r, 3, "singular")
    _check_singular_payload(d, PHI0 + s * direction)


def test_singular_crossing_at_a_step_end(tmp_path):
    """Crossing [2pi/3, 0, -2pi/3] at t = pi/6, a step end for step counts divisible by 12."""
    r = invoke(["translate", _singular_run_file(tmp_path, [1.0, 0.0, -1.0], 2 * math.pi / 6), "--no-record", "--json"])
    d = assert_failure(r, 3, "singular")
    _check_singular_payload(d, PHI0 + math.pi / 6 * np.array([1.0, 0.0, -1.0]))


def test_analyze_warns_when_the_gait_crosses_a_singular_posture(tmp_path):
    """The root loop of this gait crosses the singular set (the run stops there, see above); analyze
    checks only the start's margin and says nothing, so the user learns it only by running."""
    direction = np.array([0.0, 0.0, 1.0])
    s = _root_line_singular_s(direction, 0.3, 2.0)
    d = json_of(invoke(["analyze", _singular_run_file(tmp_path, direction, 3 * s), "--json"]))
    assert any("singular" in w for w in d["warnings"]), d["warnings"]


def test_singular_during_run_without_json(tmp_path):
    direction = np.array([0.0, 0.0, 1.0])
    s = _root_line_singular_s(direction, 0.3, 2.0)
    r = invoke(["translate", _singular_run_file(tmp_path, direction, s), "--no-record"])
    assert_failure(r, 3, "singular", json_mode=False)
    assert "singular" in r.stderr


def test_singular_message_describes_the_geometry(tmp_path):
    """Near [2pi/3, 0, -2pi/3] the three proximal links all point along +x: the axles are (nearly)
    parallel.  A message that says they "meet in one point" must not report a large miss."""
    import re

    r = invoke(
        ["translate", _singular_run_file(tmp_path, [1.0, 0.0, -1.0], 1.5 * math.pi / 6), "--no-record", "--json"]
    )
    d = assert_failure(r, 3, "singular")
    m = re.search(r"largest miss ([0-9.e+-]+)", d["message"])
    if m:
        assert float(m.group(1)) < 0.1, d["message"]
    else:
        assert "parallel" in d["message"], d["message"]


# ---------------------------------------------------------------------------------------------
# recording, --open, interruption


def test_translate_writes_the_recording_at_out(tmp_path):
    out = tmp_path / "sub" / "run.rrd"
    d = json_of(invoke(["translate", "--out", out, "--cycles", "2", "--json"]))
    assert d["status"] == "ok"
    assert out.is_file() and out.stat().st_size > 0
    assert Path(d["recording"]) == out


def test_translate_default_recording_path(tmp_path):
    d = json_of(invoke(["translate", "--cycles", "1", "--json"]))
    p = tmp_path / "recordings" / "paper-fig3-translation.rrd"
    assert p.is_file() and p.stat().st_size > 0
    assert Path(d["recording"]).resolve() == p.resolve()


def test_singular_run_still_writes_its_recording(tmp_path):
    direction = np.array([0.0, 0.0, 1.0])
    s = _root_line_singular_s(direction, 0.3, 2.0)
    out = tmp_path / "sing.rrd"
    r = invoke(["translate", _singular_run_file(tmp_path, direction, s), "--out", out, "--json"])
    d = assert_failure(r, 3, "singular")
    assert out.is_file() and d["recording"] == str(out)


def test_no_record_writes_nothing(tmp_path):
    invoke(["translate", "--no-record", "--cycles", "1", "--json"])
    assert not (tmp_path / "recordings").exists()
    assert list(tmp_path.iterdir()) == []


def test_open_starts_the_viewer_on_the_recording(tmp_path, monkeypatch):
    import subprocess

    calls = []

    class FakePopen:
        def __init__(self, args, **kw):
            calls.append(list(args))

    monkeypatch.setattr(subprocess, "Popen", FakePopen)
    monkeypatch.setattr("trident_cli.cli.viewer.no_display", lambda: None)  # as if there were a display
    out = tmp_path / "v.rrd"
    r = invoke(["translate", "--out", out, "--cycles", "1", "--open", "--json"])
    assert r.exit_code == 0, r.output
    assert len(calls) == 1
    assert calls[0][0] == sys.executable and "rerun" in calls[0] and str(out) in calls[0]


def test_open_with_no_record_starts_nothing(monkeypatch):
    import subprocess

    calls = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: calls.append(a))
    r = invoke(["translate", "--no-record", "--cycles", "1", "--open", "--json"])
    assert r.exit_code == 0
    assert calls == []


@pytest.mark.parametrize(
    "cmd, target",
    [
        ("translate", "trident_cli.app.translate_run.run_translate"),
        ("analyze", "trident_cli.app.analyze_run.run_analyze"),
    ],
)
def test_interrupted_exits_130(monkeypatch, cmd, target):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(target, interrupted)
    args = [cmd, "--json"] + (["--no-record"] if cmd == "translate" else [])
    assert_failure(invoke(args), 130, "interrupted")


def test_default_analyze_is_centred():
    """The default analysis (the centred Fig. 3 file): first order at the loop's centre, [pi/3, 0, -pi/3], and
    the exact orbit close to it (the README: [0.990, -0.056, -1.052], |multipliers| 0.906-0.917)."""
    d = json_of(invoke(["analyze", "--json"]))
    np.testing.assert_allclose(d["equilibrium"]["hinge"], [math.pi / 3, 0, -math.pi / 3], atol=1e-9)
    np.testing.assert_allclose(d["predicted_displacement_per_cycle"], [-0.1005, 0, 0], atol=5e-5)
    c = d["exact_cycle"]
    np.testing.assert_allclose(c["hinge"], [0.990, -0.056, -1.052], atol=5e-4)
    m = sorted(c["multipliers_abs"])
    assert m[0] == pytest.approx(0.906, abs=5e-4) and m[-1] == pytest.approx(0.917, abs=5e-4)


def test_analyze_reports_every_exact_orbit(analyze_default):
    """The closed-form maps give all 2^3 orbits of the literal Fig. 3 gait; the one Newton's route converges to
    (exact_cycle) is among them, to 1e-6 in the hinges and the multipliers, and it is the only stable one."""
    d = analyze_default
    cycles = d["exact_cycles"]
    assert len(cycles) == 8 and sum(c["stable"] for c in cycles) == 1
    stable = next(c for c in cycles if c["stable"])
    np.testing.assert_allclose(stable["hinge"], d["exact_cycle"]["hinge"], atol=1e-6)
    np.testing.assert_allclose(
        sorted(stable["multipliers_abs"]), sorted(d["exact_cycle"]["multipliers_abs"]), atol=1e-6
    )
    # L = 2d: the folded hinge -pi is a fixed point of every branch's map; the maps are hyperbolic
    for b in d["branch_maps"]:
        assert b["class"] == "hyperbolic" and abs(abs(b["fixed_points"][1]) - math.pi) < 1e-9
        assert b["multipliers"][0] * b["multipliers"][1] == pytest.approx(1.0, abs=1e-9)


def test_analyze_case1_reports_root_maps(tmp_path):
    d = json_of(invoke(["analyze", SCEN / "paper_fig5_hinge_convergence.toml", "--json"]))
    assert d["exact_cycles"] == [] and len(d["root_maps"]) == 3 and len(d["branch_maps"]) == 3
    assert "Case 1" in d["exact_maps_reason"]


def test_analyze_n3_says_why_no_maps(tmp_path):
    doc = (
        'name = "n3"\n[robot]\nlinks_per_branch = 3\n[initial]\nshape = ["pi/2", 0, "-pi/2", 0, 0, 0, 0, 0, 0]\n'
        "[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n"
    )
    d = json_of(invoke(["analyze", scenario_file(tmp_path, doc), "--json"]))
    assert d["branch_maps"] == [] and "two links per branch" in d["exact_maps_reason"]


def test_analyze_human_report_says_which_starts_converge():
    r = invoke(["analyze"])
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert "Every exact periodic orbit" in r.stdout and r.stdout.count("converges to") == 3
