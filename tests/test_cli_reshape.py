"""`trident reshape`: the JSON contract, exit codes, recordings and clear failures.

Exit codes (trident_cli/cli.py): 0 done, 1 target not reached within gait.cycles, 2 bad input, 70 a bug.
Every failure prints one clear line on stderr and no traceback; with --json, stdout holds exactly one JSON
object with the status.

Truths used: a replay of the printed schedule through :func:`trident_cli.dynamics.simulate.simulate` (the run must be
reproducible from its own JSON alone), the payload's own numbers recomputed from its states (shape error,
pose drift), Case 1's returning pose, and a read-back of the recording.
"""

from __future__ import annotations

import re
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

from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import PAPER_GEOMETRY, wrap

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
PAPER = SCEN / "paper_fig6_8_reshape.toml"
EXACT = SCEN / "reshape_exact.toml"
FIG5 = SCEN / "paper_fig5_hinge_convergence.toml"
PLUS_X = SCEN / "translate_plus_x.toml"

XI0 = np.array([-0.7, -1.0, -0.8, 2.2, 2.3, 2.2, 0.0, 0.0, 0.0])
RESHAPE_KEYS = {
    "status",
    "message",
    "final_state",
    "poincare",
    "timing",
    "recording",
    "schedule",
    "final_shape_error",
    "pose_drift",
    "cycles",
    "phases",
}
SCHEDULE_KEYS = {"cycle", "K1", "K2", "epsilon", "omega"}


# ---------------------------------------------------------------------------------------------
# helpers (as in test_cli.py)


def shape_error(xi, target) -> float:
    return float(np.max(np.abs(wrap(np.asarray(target, float) - np.asarray(xi, float)[:6]))))


def replay(d: dict):
    gaits = [Gait(np.array(s["K1"]), np.array(s["K2"]), s["epsilon"], s["omega"]) for s in d["schedule"]]
    return simulate(PAPER_GEOMETRY, np.array(d["poincare"][0]), gaits, case=1)


def hinge_rows(path: Path, entity: str = "/cycles/hinge/phi_12") -> tuple[np.ndarray, np.ndarray]:
    """(cycle index, value) of a per-cycle series, read back from the recording."""
    import rerun as rr  # a hard dependency: imported, never skipped

    ks, vs = [], []
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        ks.append(rb.column("cycle").to_numpy())
        vs += [v[0] if isinstance(v, list) else v for v in rb.column("Scalars:scalars").to_pylist()]
    assert ks, f"no rows for {entity}"
    k = np.concatenate(ks)
    order = np.argsort(k, kind="stable")
    return k[order], np.asarray(vs, dtype=float)[order]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Every test in its own folder, so no recording lands in the repository."""
    monkeypatch.chdir(tmp_path)


# module-level runs shared by several tests


@pytest.fixture(scope="module")
def paper_run() -> tuple[int, dict]:
    r = invoke(["reshape", "--json", "--no-record"])  # the default scenario: the paper (about 15 s)
    return r.exit_code, json_of(r)


@pytest.fixture(scope="module")
def exact_run() -> tuple[int, dict]:
    r = invoke(["reshape", EXACT, "--json", "--no-record"])
    return r.exit_code, json_of(r)


# ---------------------------------------------------------------------------------------------
# help


def test_help_lists_reshape():
    r = invoke(["--help"])
    assert r.exit_code == 0 and "reshape" in r.stdout


def test_reshape_help():
    r = invoke(["reshape", "--help"])
    assert r.exit_code == 0
    assert_clean(r)
    for opt in ("--out", "--cycles", "--no-record", "--json", "--open"):
        assert opt in r.stdout


# ---------------------------------------------------------------------------------------------
# the default scenario: Procedure 2 on the paper's problem


def test_default_json_contract(paper_run):
    code, d = paper_run
    # Procedure 2's plan converges and the run ends on the target, within reshape.tolerance = 1e-3: exit 0
    assert code == 0
    assert RESHAPE_KEYS <= set(d), RESHAPE_KEYS - set(d)
    assert d["status"] == "ok" and d["reached"] is True
    assert d["plan_converged"] is True and d["plan"]["plan_converged"] is True
    assert d["final_shape_error"] <= 1e-3 and f"{d['final_shape_error']:.2e}" in d["message"]
    assert "converged" in d["message"]
    assert isinstance(d["message"], str) and d["message"]
    assert d["recording"] is None
    cycles = 120
    assert d["cycles"] == cycles
    P = np.array(d["poincare"])
    assert P.shape == (cycles + 1, 9)
    np.testing.assert_array_equal(P[0], XI0)  # the paper's start (Sec. V-C)
    assert len(d["final_state"]) == 9
    np.testing.assert_allclose(d["final_state"], P[-1], rtol=0, atol=1e-13)
    assert d["timing"]["simulate_s"] > 0
    sched = d["schedule"]
    assert len(sched) == cycles
    for k, s in enumerate(sched):
        assert set(s) == SCHEDULE_KEYS
        assert s["cycle"] == k
        assert len(s["K1"]) == 3 and len(s["K2"]) == 3
        assert (s["epsilon"], s["omega"]) == (0.1, 1.0)
    assert d["phases"] == {"M1 approach": 0, "M2 transfer": 20}


def test_default_reported_numbers_are_the_states(paper_run):
    _, d = paper_run
    P = np.array(d["poincare"])
    target = np.zeros(6)
    np.testing.assert_allclose(d["target_shape"], target)
    assert d["final_shape_error"] == pytest.approx(shape_error(d["final_state"], target), abs=1e-12)
    assert d["final_shape_error"] <= 1e-8  # the plan converged (the simulated end within the planner's 1e-9)
    assert d["pose_drift"] == pytest.approx(float(np.max(np.abs(P[:, 6:] - P[0, 6:]))), abs=1e-15)
    assert d["pose_drift"] < 1e-9
    # the hinges land on phi_.2^ref; at the switch they were near phi_.2^# = -2.7
    assert np.max(np.abs(wrap(P[-1, 3:6]))) < 1e-6
    assert np.max(np.abs(wrap(P[20, 3:6] + 2.7))) < 0.3


def test_default_replays_from_the_json_alone(paper_run):
    _, d = paper_run
    res = replay(d)
    assert res.status == "ok" and res.cycles == 120
    np.testing.assert_allclose(res.xi_end, d["final_state"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.poincare, d["poincare"], rtol=0, atol=1e-8)


def test_default_is_the_paper_file(paper_run):
    """No argument means the paper's scenario, the one shipped as scenarios/paper_fig6_8_reshape.toml."""
    from trident_cli.app.scenario import DEFAULT_RESHAPE, default_scenario_path

    _, d = paper_run
    assert d["name"] == "paper-fig6-8-reshape" and d["method"] == "paper"
    assert default_scenario_path(DEFAULT_RESHAPE).read_bytes() == PAPER.read_bytes()
    np.testing.assert_array_equal(d["poincare"][0], XI0)


def test_even_split_not_reached_exits_1_and_says_the_plan_did_not_converge(tmp_path):
    """The 60 + 60 split (reshape.approach_cycles = 60): the plan of the switch stalls, the run ends off the target
    beyond reshape.tolerance, exit 1, and the JSON, the message and the recording's design text say the plan did
    not converge."""
    text = PAPER.read_text(encoding="utf-8").replace('method = "paper"', 'method = "paper"\napproach_cycles = 60')
    out = tmp_path / "even.rrd"
    r = invoke(["reshape", scenario_file(tmp_path, text), "--json", "--out", out])
    d = assert_failure(r, 1, "not_reached")
    assert d["phases"] == {"M1 approach": 0, "M2 transfer": 60}
    assert d["plan_converged"] is False and d["plan"]["plan_converged"] is False
    assert "did not converge" in d["message"] and d["final_shape_error"] > 1e-3
    assert any("solved only to" in w for w in d["warnings"])
    assert "not converged" in _design_text(out)


def _design_text(path: Path) -> str:
    """The recording's design text (its markdown document), read back."""
    import rerun as rr  # a hard dependency: imported, not skipped

    texts = []
    for chunk in rr.chunk.RrdReader(path).stream():
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name.endswith(":text"):
                texts += [t[0] if isinstance(t, list) else t for t in rb.column(name).to_pylist()]
    assert texts, "no text in the recording"
    return "\n".join(str(t) for t in texts)


# ---------------------------------------------------------------------------------------------
# the exact method


def test_exact_scenario_reaches_the_target(exact_run):
    code, d = exact_run
    assert code == 0
    assert RESHAPE_KEYS <= set(d)
    assert d["status"] == "ok" and d["reached"] is True and d["method"] == "exact"
    assert d["final_shape_error"] <= 1e-3
    assert d["cycles"] <= 300
    assert len(d["schedule"]) == d["cycles"]
    assert np.array(d["poincare"]).shape == (d["cycles"] + 1, 9)
    res = replay(d)
    np.testing.assert_allclose(res.xi_end, d["final_state"], rtol=0, atol=1e-8)
    assert shape_error(res.xi_end, np.zeros(6)) <= 1e-3
    assert np.max(np.abs(res.poincare[:, 6:])) < 1e-9


def test_exact_unreachable_budget_exits_1_and_records(tmp_path):
    out = tmp_path / "rec" / "exact4.rrd"
    r = invoke(["reshape", EXACT, "--cycles", "4", "--out", out, "--json"])
    d = assert_failure(r, 1, "not_reached")
    assert d["reached"] is False and d["cycles"] == 4 and len(d["schedule"]) == 4
    P = np.array(d["poincare"])
    assert P.shape == (5, 9)
    # the message says the best error reached, and it is the best over the run's cycles
    best = min(shape_error(x, np.zeros(6)) for x in P)
    assert "best" in d["message"] and f"{best:.2e}" in d["message"], d["message"]
    # a valid recording holding the run
    assert out.is_file() and out.stat().st_size > 0
    assert out.read_bytes()[:3] == b"RRF"
    assert d["recording"] == str(out)
    k, v = hinge_rows(out)
    np.testing.assert_array_equal(k, np.arange(5))
    np.testing.assert_allclose(v, P[:, 3], rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Fig. 5: an explicit gait run open loop


def test_fig5_records(tmp_path):
    out = tmp_path / "fig5.rrd"
    r = invoke(["reshape", FIG5, "--out", out, "--json"])
    assert r.exit_code == 0, (r.stdout[-1000:], r.stderr)
    d = json_of(r)
    assert d["status"] == "ok" and d["method"] == "open loop" and d["cycles"] == 300
    assert d["recording"] == str(out)
    assert out.is_file() and out.stat().st_size > 0
    P = np.array(d["poincare"])
    assert P.shape == (301, 9)
    k, v = hinge_rows(out)
    assert len(k) == 301
    np.testing.assert_allclose(v, P[:, 3], rtol=0, atol=1e-12)
    # kappa_12 = 0.5 only; the pose returns; the hinges gather near -pi
    assert (d["kappa"]["k12"], d["kappa"]["k23"], d["kappa"]["k31"]) == pytest.approx((0.5, 0, 0), abs=1e-12)
    assert d["pose_drift"] < 1e-9
    assert np.max(np.abs(wrap(P[-1, 3:6] + np.pi))) < 0.3


def test_fig5_human_report():
    r = invoke(["reshape", FIG5, "--no-record", "--cycles", "3"])
    assert r.exit_code == 0, r.output
    assert_clean(r)
    assert "final shape" in r.stdout and "cycles completed" in r.stdout
    assert not Path("recordings").exists()  # --no-record


def test_default_recording_path(tmp_path):
    """Without --out the recording goes to recordings/<name>.rrd under the working directory."""
    r = invoke(["reshape", FIG5, "--cycles", "2", "--json"])
    assert r.exit_code == 0, r.stderr
    d = json_of(r)
    p = tmp_path / "recordings" / "paper-fig5-hinge-convergence.rrd"
    assert p.is_file() and p.stat().st_size > 0
    assert Path(d["recording"]).resolve() == p.resolve()


# ---------------------------------------------------------------------------------------------
# bad input: exit 2, one line on stderr, a JSON status with --json


_START = "[initial]\nshape = [-0.7, -1.0, -0.8, 2.2, 2.3, 2.2]\n[gait]\nepsilon = 0.1\ncycles = 4\n"

BAD_FILES = {
    "syntax": ('name = "x"\n[reshape]\ntarget_shape = [0, 0, 0, 0, 0, 0\nmethod = "exact"\n', ["syntax", "line 4"]),
    "unknown_key": (_START + '[reshape]\nmetod = "exact"\n', ["reshape.metod", "method"]),
    "bad_method": (_START + '[reshape]\nmethod = "fast"\n', ["reshape.method", "paper", "exact"]),
    "target_5": (
        _START + '[reshape]\ntarget_shape = [0, 0, 0, 0, 0]\nmethod = "exact"\n',
        ["reshape.target_shape", "5", "6"],
    ),
    "tolerance_0": (_START + '[reshape]\nmethod = "exact"\ntolerance = 0\n', ["reshape.tolerance"]),
    "target_nan": (
        _START + '[reshape]\ntarget_shape = [0, 0, nan, 0, 0, 0]\nmethod = "exact"\n',
        ["reshape.target_shape", "finite"],
    ),
    "tolerance_inf": (_START + '[reshape]\nmethod = "exact"\ntolerance = inf\n', ["reshape.tolerance", "finite"]),
    "vicinity_inf": (_START + "[reshape]\nhinge_vicinity = -inf\n", ["reshape.hinge_vicinity", "finite"]),
    "gait_with_request": (_START + 'kappa = { k12 = 0.5 }\n[reshape]\nmethod = "exact"\n', ["gait", "kappa"]),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_scenario_file(tmp_path, case):
    text, words = BAD_FILES[case]
    p = scenario_file(tmp_path, text)
    d = assert_failure(invoke(["reshape", p, "--json", "--no-record"]), 2, "invalid_input")
    assert str(p) in d["message"]  # names the file
    for w in words:
        assert w in d["message"], (w, d["message"])
    assert "poincare" not in d  # nothing ran


@pytest.mark.parametrize("case", ["syntax", "unknown_key", "target_5"])
def test_bad_scenario_file_without_json(tmp_path, case):
    p = scenario_file(tmp_path, BAD_FILES[case][0])
    r = invoke(["reshape", p, "--no-record"])
    assert_failure(r, 2, "invalid_input", json_mode=False)
    assert "{" not in r.stdout


def test_missing_file(tmp_path):
    d = assert_failure(invoke(["reshape", tmp_path / "nope.toml", "--json"]), 2, "invalid_input")
    assert "nope.toml" in d["message"] and "no such" in d["message"]


def test_directory_as_scenario(tmp_path):
    d = assert_failure(invoke(["reshape", tmp_path, "--json"]), 2, "invalid_input")
    assert "directory" in d["message"]


def test_translate_scenario_given_to_reshape():
    d = assert_failure(invoke(["reshape", PLUS_X, "--json", "--no-record"]), 2, "invalid_input")
    assert str(PLUS_X) in d["message"]
    m = re.search(r"`trident (\w+)`", d["message"])
    assert m and m.group(1) == "translate", d["message"]
    assert invoke([m.group(1), "--help"]).exit_code == 0  # the suggested command exists


def test_reshape_runs_a_file_that_names_no_mode(tmp_path):
    """A file with an explicit gait and neither [translate] nor [reshape] nor mode runs in the mode of the
    command typed: Case 1 under `trident reshape` (the pose returns), Case 2 under `trident translate`."""
    p = scenario_file(tmp_path, 'name = "x"\n[gait]\ncycles = 3\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n')
    r = invoke(["reshape", p, "--json", "--no-record"])
    assert r.exit_code == 0, r.output
    d = json_of(r)
    assert d["method"] == "open loop" and d["cycles"] == 3 and d["pose_drift"] < 1e-9
    t = json_of(invoke(["translate", p, "--json", "--no-record"]))
    assert t["status"] == "ok" and abs(t["measured_displacement_per_cycle"][0]) > 0.05  # Case 2 moves the robot


@pytest.mark.parametrize("out", UNWRITABLE_OUT, ids=UNWRITABLE_OUT_IDS)
def test_unwritable_out(tmp_path, out):
    out = unwritable_out(tmp_path, out)
    d = assert_failure(invoke(["reshape", FIG5, "--out", out, "--cycles", "1", "--json"]), 2, "invalid_input")
    assert "--out" in d["message"] and out in d["message"]
    assert "poincare" not in d  # checked before the run


def test_unwritable_out_is_checked_before_the_slow_run(tmp_path):
    """The default scenario takes about 15 s to design: an unusable --out must fail at once."""
    (tmp_path / "FILE").write_text("x")
    r = invoke(["reshape", "--out", tmp_path / "FILE" / "x.rrd", "--json"])
    d = assert_failure(r, 2, "invalid_input")
    assert "poincare" not in d and "schedule" not in d


def test_unwritable_out_without_json(tmp_path):
    (tmp_path / "FILE").write_text("x")
    r = invoke(["reshape", FIG5, "--out", tmp_path / "FILE" / "x.rrd", "--cycles", "1"])
    assert_failure(r, 2, "invalid_input", json_mode=False)


def test_cycles_zero_with_json():
    d = assert_failure(invoke(["reshape", "--no-record", "--cycles", "0", "--json"]), 2, "invalid_input")
    assert "--cycles" in d["message"]


def test_cycles_zero_without_json():
    r = invoke(["reshape", "--no-record", "--cycles", "0"])
    assert_failure(r, 2, "invalid_input", json_mode=False)
    assert "--cycles" in r.stderr


def test_paper_with_one_cycle_is_bad_input():
    """Procedure 2 needs a cycle for each phase: one cycle is refused as bad input, naming the fix."""
    r = invoke(["reshape", "--no-record", "--cycles", "1", "--json"])
    assert_clean(r)
    assert r.exit_code == 2, (r.exit_code, r.stderr)
    assert json_of(r)["status"] == "invalid_input"
    assert "at least 2 cycles" in r.stderr


@pytest.mark.parametrize("cycles", ["2", "3"])
def test_paper_with_few_cycles_is_not_an_internal_error(cycles):
    """A few cycles ask each cycle for a huge change: the run may fail to plan, but must say so cleanly."""
    r = invoke(["reshape", "--no-record", "--cycles", cycles, "--json"])
    assert_clean(r)
    assert r.exit_code in (0, 1), (r.exit_code, r.stderr)
    d = json_of(r)
    assert d["status"] in ("ok", "not_reached")
    if d["status"] == "ok":
        assert d["cycles"] == int(cycles) and len(d["schedule"]) == int(cycles)
        np.testing.assert_allclose(replay(d).xi_end, d["final_state"], rtol=0, atol=1e-8)
