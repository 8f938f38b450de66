"""The command line under inputs a user can type that used to reach exit 70 or break a promise of the README
(issue: hardening): each class of problem gets exit 0-3, one paragraph, no traceback, and with --json exactly
one JSON object.  Random documents and options are thrown at it in tests/test_hostile.py."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest
from cli_helpers import assert_clean, assert_failure, invoke, json_of, scenario_file

from trident_cli.app import json_out
from trident_cli.dynamics.general import MAX_STEPS
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import PAPER_GEOMETRY

SINGULAR_DESIGN = """\
name = "too-far"
[gait]
epsilon = 0.1
cycles = 3
[translate]
direction = [3, 0]
"""


def test_designed_gait_singular_in_the_first_cycle(tmp_path):
    """Exit 3 (not 70) and a recording that reads back, although no cycle completed."""
    from rerun.chunk import RrdReader

    out = tmp_path / "s.rrd"
    d = assert_failure(
        invoke(["translate", scenario_file(tmp_path, SINGULAR_DESIGN), "--out", out, "--json"]), 3, "singular"
    )
    assert d["cycles"] == 0 and d["schedule"] == [] and d["K1"] is None
    assert d["recording"] == str(out) and list(RrdReader(out).recordings())
    # the human report formats the same run (it used to crash on the empty schedule)
    r = invoke(["translate", scenario_file(tmp_path, SINGULAR_DESIGN), "--no-record"])
    assert_clean(r)
    assert r.exit_code == 3 and "cycles completed" in r.stdout


@pytest.mark.parametrize("value", ["0", "-1", "1000001", str(10**9), "abc", "1.5", ""])
@pytest.mark.parametrize("cmd", ["translate", "reshape"])
def test_cycles_option_bounded_with_json(cmd, value):
    """--cycles has gait.cycles' bounds (1..10^6); parser errors, too, give exit 2 and one JSON object."""
    d = assert_failure(invoke([cmd, "--cycles", value, "--no-record", "--json"]), 2, "invalid_input")
    assert "--cycles" in d["message"]


@pytest.mark.parametrize(
    "args",
    [
        ["translate", "--bogus", "--json"],
        ["bogus", "--json"],
        ["translate", "a.toml", "b.toml", "--json"],
        ["analyze", "--out", "--json"],
    ],
)
def test_parser_errors_give_one_json_object(args):
    d = assert_failure(invoke(args), 2, "invalid_input")
    assert "--help" in d["message"]


def test_parser_error_without_json_prints_nothing_on_stdout():
    r = invoke(["translate", "--cycles", "abc"])
    assert_failure(r, 2, "invalid_input", json_mode=False)
    assert r.stdout == ""


@pytest.mark.parametrize("length", [230, 300])
def test_long_out_names_refused_before_simulating(tmp_path, length):
    """A name the file system cannot hold, or whose temporary name it cannot hold, is refused at once (the
    run would otherwise fail only after the whole simulation)."""
    out = tmp_path / ("r" * (length - 4) + ".rrd")
    d = assert_failure(invoke(["translate", "--out", out, "--json"]), 2, "invalid_input")
    assert "bytes" in d["message"] and d["message"].count("r" * 101) == 0  # the path is shortened in the message
    assert d.get("cycles") is None  # nothing ran
    assert list(tmp_path.iterdir()) == []


def test_out_just_short_enough_works(tmp_path):
    out = tmp_path / ("r" * (255 - 38 - 4) + ".rrd")
    r = invoke(["translate", "--out", out, "--cycles", "1", "--json"])
    assert r.exit_code == 0, r.output
    assert out.is_file() and not list(tmp_path.glob(".*.tmp"))


def test_out_onto_a_fifo_is_refused(tmp_path):
    fifo = tmp_path / "pipe.rrd"
    os.mkfifo(fifo)
    d = assert_failure(invoke(["translate", "--out", fifo, "--cycles", "1", "--json"]), 2, "invalid_input")
    assert "not a regular file" in d["message"]
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # left as it was


@pytest.mark.skipif(os.geteuid() != 0, reason="mknod of a character device needs root")
def test_out_onto_a_device_is_refused(tmp_path):
    """Run as root, --out onto a copy of /dev/null made with mknod must not replace the device."""
    dev = tmp_path / "null.rrd"
    os.mknod(dev, stat.S_IFCHR | 0o666, os.stat("/dev/null").st_rdev)
    d = assert_failure(invoke(["reshape", "--out", dev, "--cycles", "2", "--json"]), 2, "invalid_input")
    assert "not a regular file" in d["message"]
    assert stat.S_ISCHR(os.stat(dev).st_mode)


def test_step_cap_is_never_a_plain_ok():
    """A gait whose loop needs more steps than the cap: the run says its accuracy target was not met (the
    numbers are off: a second run at twice the steps disagrees)."""
    geom = PAPER_GEOMETRY
    xi0 = np.array([0.3, -0.5, 0.8, 1.0, -1.2, 0.4, 0.0, 0.0, 0.0])
    g = Gait([1000.0, 0.0, 0.0], [0.0, 1000.0, 500.0], epsilon=1.0, omega=1.0)  # Case 1: a base loop of radius 1000
    res = simulate(geom, xi0, g, 2, case=1)
    assert res.steps_per_cycle == MAX_STEPS
    assert any(w.startswith("accuracy target not met") for w in res.warnings)
    assert "accuracy target not met" in res.message
    assert res.cycle_error > 1e-11
    fine = simulate(geom, xi0, g, 2, case=1, steps_per_cycle=2 * MAX_STEPS)
    assert np.max(np.abs(fine.xi_end - res.xi_end)) > 1e-9  # indeed not converged


def test_step_cap_reaches_the_run_message(tmp_path):
    doc = (
        'name = "fast"\nmode = "reshape"\n[gait]\ncycles = 1\nepsilon = 1.0\nomega = 1.0\n'
        "[initial]\nshape = [0.3, -0.5, 0.8, 1.0, -1.2, 0.4]\n[gait]\nK1 = [1000, 0, 0]\nK2 = [0, 1000, 500]\n"
    )
    r = invoke(["reshape", scenario_file(tmp_path, doc), "--no-record", "--json"])
    assert_clean(r)
    if r.exit_code == 2:  # the scenario's bounds may refuse such gains: then that is the honest answer
        assert json_of(r)["status"] == "invalid_input"
        return
    d = json_of(r)
    assert d["status"] == "ok" and "accuracy target not met" in d["message"]
    assert any("accuracy target not met" in w for w in d["warnings"])


def test_long_run_json_is_streamed_and_complete(tmp_path):
    """Above 1000 cycles the JSON's big arrays are written row by row: still one object, with every row."""
    r = invoke(["translate", "--cycles", "1500", "--no-record", "--json"])
    d = json_of(r)
    assert len(d["poincare"]) == 1501 and len(d["schedule"]) == 1500
    assert d["schedule"][1499]["cycle"] == 1499
    np.testing.assert_allclose(d["final_state"], d["poincare"][-1], rtol=0, atol=1e-13)


def test_write_json_equals_json_dumps():
    """The streamed writer gives what json.dumps of the plain values gives."""
    import io

    obj = {
        "a": np.arange(3003.0).reshape(1001, 3),
        "b": json_out.schedule_json([Gait([1, 2, 3], [4, 5, 6], 0.1)] * 2),
        "c": [1.5, float("nan")],
        "d": {"e": np.float64(2.0)},
    }
    buf = io.StringIO()
    json_out.write_json(obj, buf)
    assert json.loads(buf.getvalue()) == json.loads(json.dumps(json_out.jsonable(obj)))


def test_message_is_capped():
    from trident_cli.cli.report import MAX_MESSAGE, short

    m = short("x" * 50_000)
    assert len(m) <= MAX_MESSAGE + 40 and "more characters" in m
