"""Hostile input at the command line (issue 8, section 2): nothing a user can type reaches exit 70.

Every invocation here must keep the README's promises, whatever the input:

* the exit code is one of 0, 1, 2, 3 (70 means a bug, 130 an interrupt, which nothing here sends);
* no traceback, and no Python exception escapes the command;
* with ``--json``, the whole of stdout is exactly one JSON object with a ``status`` and a ``message``;
* the message stays readable: no number printed with dozens of digits, no pages of text.

Part (a) runs the inputs that the issue lists, and more of their kind; part (b) is a property test
(hypothesis, derandomized) over random scenario documents, mutations of the shipped scenarios, and
random option values.  Each run is capped in memory, and in time only against a true hang (a guard far above
what any correct run takes, a cold compile on a busy machine included: a slow run is no failure), so that a
hostile input that makes trident run without end or allocate without bound fails its test instead of
stalling the machine.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import resource
import signal
import stat
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import pytest
from env_helpers import HANG_GUARD
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from trident_cli.cli.commands import app

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "scenarios"
SHIPPED = {p.name: p.read_text(encoding="utf-8") for p in sorted(SCEN.glob("*.toml"))}

ALLOWED_EXIT = {0, 1, 2, 3}
STATUSES = {"ok", "not_reached", "singular", "interrupted", "invalid_input"}
#: Seconds and bytes (above what the process holds already) one invocation may take: the seconds only catch a
#: hang (env_helpers.HANG_GUARD), they are no speed requirement.
TIME_CAP = int(HANG_GUARD)
MEMORY_CAP = 3 << 30
#: A message longer than this, or a number with this many digits in a row, is not readable.
MAX_MESSAGE = 5000
DIGITS = re.compile(r"\d{40}")

GAIT = "[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n"


class Overrun(BaseException):
    """An invocation ran past TIME_CAP, a hang (a BaseException: the CLI's last-resort `except Exception` must not
    turn it into an ordinary failure)."""


def _address_space() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0  # pragma: no cover - not Linux


@contextlib.contextmanager
def bounded(seconds: int = TIME_CAP):
    """Run a block with a wall-clock alarm and an address-space limit; both are restored afterwards."""

    def overrun(*_):
        raise Overrun(f"the command ran longer than {seconds} s")

    old_handler = signal.signal(signal.SIGALRM, overrun)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    used = _address_space()
    if used:
        cap = used + MEMORY_CAP
        resource.setrlimit(resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY else min(cap, hard), hard))
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old_handler)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def invoke(args: list) -> object:
    with bounded():
        return CliRunner().invoke(app, [str(a) for a in args])


def check(result, args: list) -> dict | None:
    """The promises of the module docstring; returns the JSON object when --json was given."""
    args = [str(a) for a in args]
    out, err = result.stdout, result.stderr
    where = f"args {args!r}: exit {result.exit_code}; stderr {err[-600:]!r}; stdout {out[:300]!r}"
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"uncaught {type(result.exception).__name__}: {result.exception} ({where})"
    )
    assert "Traceback" not in out and "Traceback" not in err, where
    assert result.exit_code in ALLOWED_EXIT, where
    assert len(err) <= MAX_MESSAGE and not DIGITS.search(err), where
    if "--json" not in args:
        return None
    try:
        obj = json.loads(out)
    except ValueError as e:
        raise AssertionError(f"stdout is not one JSON object ({e}); {where}") from None
    assert isinstance(obj, dict), where
    assert obj.get("status") in STATUSES, where
    assert isinstance(obj.get("message"), str) and obj["message"], where
    assert len(obj["message"]) <= MAX_MESSAGE and not DIGITS.search(obj["message"]), where
    return obj


def run(args: list) -> tuple[object, dict | None]:
    result = invoke(args)
    return result, check(result, args)


def scenario(tmp: Path, text: str | bytes, name: str = "case.toml") -> Path:
    p = tmp / name
    if isinstance(text, str):
        text = text.encode("utf-8")
    p.write_bytes(text)
    return p


# ---------------------------------------------------------------------------------------------
# (a) the listed hostile inputs


#: (id, scenario text, command, options).  Options always keep runs short (--cycles) or off disk.
LISTED = [
    (
        "angle_330_parentheses",
        '[initial]\nshape = ["' + "(" * 330 + "1" + ")" * 330 + '", 0, 0, 0, 0, 0]\n' + GAIT,
        "translate",
        ["--no-record", "--cycles", "1"],
    ),
    ("angle_330_minus_signs", '[initial]\nshape = ["' + "-" * 330 + '1", 0, 0, 0, 0, 0]\n' + GAIT, "analyze", []),
    (
        "angle_33_levels",
        '[initial]\nshape = ["' + "(" * 33 + "1" + ")" * 33 + '", 0, 0, 0, 0, 0]\n' + GAIT,
        "analyze",
        [],
    ),
    ("toml_600_nested_arrays", "x = " + "[" * 600 + "]" * 600 + "\n" + GAIT, "translate", ["--no-record"]),
    ("toml_600_nested_inline_tables", "x = " + "{a = " * 600 + "1" + "}" * 600 + "\n" + GAIT, "analyze", []),
    ("toml_20_nested_arrays", "[initial]\nshape = " + "[" * 20 + "]" * 20 + "\n" + GAIT, "analyze", []),
    (
        "designed_gait_singular_in_the_first_cycle",
        "[gait]\nepsilon = 0.1\ncycles = 3\n[translate]\ndirection = [3, 0]\n",
        "translate",
        ["--no-record"],
    ),
    ("link_length_1000", "[robot]\nlink_length = 1000\n" + GAIT, "translate", ["--no-record", "--cycles", "3"]),
    ("link_length_1000_analyze", "[robot]\nlink_length = 1000\n" + GAIT, "analyze", []),
    ("wheel_offset_1e-9", "[robot]\nwheel_offset = 1e-9\n" + GAIT, "translate", ["--no-record", "--cycles", "3"]),
    ("body_radius_1e-6", "[robot]\nbody_radius = 1e-6\n" + GAIT, "analyze", []),
    ("K_1e300_analyze", "[gait]\nK1 = [0, -6.9e299, 0]\nK2 = [4.9e299, 0, 4.9e299]\n", "analyze", []),
    (
        "K_1e300_translate",
        "[gait]\nK1 = [0, -6.9e299, 0]\nK2 = [4.9e299, 0, 4.9e299]\n",
        "translate",
        ["--no-record", "--cycles", "3"],
    ),
    ("K_loop_too_large", "[gait]\nK1 = [0, -69, 0]\nK2 = [49, 0, 49]\n", "translate", ["--no-record", "--cycles", "1"]),
    ("kappa_1e300", "[gait.kappa]\nk12 = 1e300\n", "analyze", []),
    (
        "shape_1e300",
        "[initial]\nshape = [1e300, 0, 0, 0, 0, 0]\n" + GAIT,
        "translate",
        ["--no-record", "--cycles", "1"],
    ),
    ("goal_1e300", "[translate]\ngoal = [1e300, 0]\n", "translate", ["--no-record", "--cycles", "1"]),
    ("direction_1e3", "[gait]\ncycles = 2\n[translate]\ndirection = [1000, 0]\n", "translate", ["--no-record"]),
    ("integer_of_5000_digits", GAIT + "epsilon = " + "9" * 5000 + "\n", "analyze", []),
    ("integer_of_1000_digits", GAIT + "cycles = " + "9" * 1000 + "\n", "translate", ["--no-record"]),
    ("utf8_bom", b"\xef\xbb\xbf" + ('name = "bom"\n' + GAIT).encode(), "translate", ["--no-record", "--cycles", "1"]),
    ("utf16", ('name = "u16"\n' + GAIT).encode("utf-16"), "translate", ["--no-record", "--cycles", "1"]),
    ("20000_bad_angles", "[initial]\nshape = [" + ", ".join(['"x"'] * 20000) + "]\n" + GAIT, "analyze", []),
    ("name_with_escapes", 'name = "\\u001b[2J\\u001b[31mred"\n' + GAIT, "translate", ["--no-record", "--cycles", "1"]),
    ("name_of_100k", 'name = "' + "n" * 100_000 + '"\n' + GAIT, "translate", ["--no-record", "--cycles", "1"]),
    ("description_of_900k", 'description = "' + "d" * 900_000 + '"\n' + GAIT, "analyze", []),
    ("file_of_2_MiB", GAIT + ("#" * 99 + "\n") * 21_000, "analyze", []),
    ("nan_strings", '[initial]\nshape = ["nan", "inf", 0, 0, 0, 0]\n' + GAIT, "analyze", []),
    ("random_bytes", bytes(range(256)) * 4, "translate", ["--no-record"]),
    ("empty_file", "", "reshape", ["--no-record"]),
    ("omega_tiny", GAIT + "omega = 1e-300\n", "translate", ["--no-record", "--cycles", "1"]),
    ("epsilon_tiny", GAIT + "epsilon = 1e-300\n", "translate", ["--no-record", "--cycles", "1"]),
    (
        "threshold_huge",
        "[robot]\nsingularity_threshold = 1e300\n" + GAIT,
        "translate",
        ["--no-record", "--cycles", "1"],
    ),
    (
        "tolerance_tiny_goal",
        "[gait]\ncycles = 2\n[translate]\ngoal = [0.01, 0]\ntolerance = 1e-300\n",
        "translate",
        ["--no-record"],
    ),
]
# the exact reshape of the paper's problem on a robot with link_length = 1000 (a valid robot)
_EXACT = SHIPPED["reshape_exact.toml"]
LISTED += [
    (
        "link_length_1000_exact_reshape",
        _EXACT.replace("[initial]", "[robot]\nlink_length = 1000\n\n[initial]", 1),
        "reshape",
        ["--no-record", "--cycles", "3"],
    ),
    (
        "wheel_offset_0.02_exact_reshape",
        _EXACT.replace("[initial]", "[robot]\nwheel_offset = 0.02\n\n[initial]", 1),
        "reshape",
        ["--no-record", "--cycles", "3"],
    ),
]


@pytest.mark.parametrize("json_mode", [True, False], ids=["json", "text"])
@pytest.mark.parametrize("text, command, options", [pytest.param(*c[1:], id=c[0]) for c in LISTED])
def test_listed_hostile_scenarios(tmp_path, text, command, options, json_mode):
    p = scenario(tmp_path, text)
    args = [command, p, *options] + (["--json"] if json_mode else [])
    run(args)


#: --cycles values: the parser's errors, the bounds, and the huge counts that asked for gigabytes.
CYCLES = [
    "abc",
    "1.5",
    "",
    "-1",
    "0",
    "1e3",
    "0x10",
    "99999999999999999999999999999",
    "1000001",
    "1000000000",
    "100000000",
]


@pytest.mark.parametrize("json_mode", [True, False], ids=["json", "text"])
@pytest.mark.parametrize("value", CYCLES)
def test_hostile_cycles_option(tmp_path, value, json_mode):
    p = scenario(tmp_path, 'name = "c"\n' + GAIT)
    result, _ = run(["translate", p, "--no-record", "--cycles", value] + (["--json"] if json_mode else []))
    if value in ("1000001", "1000000000", "100000000", "99999999999999999999999999999"):
        # beyond gait.cycles' cap of 10^6: the same bound applies to the option
        assert result.exit_code == 2, (value, result.exit_code, result.stderr[-300:])


ARGUMENT_ERRORS = [
    (command, extra)
    for command in ("translate", "reshape", "analyze")
    for extra in (["--bogus"], ["--cycles"], ["--out"], ["more-arguments"])
] + [("analyze", ["--cycles", "3"]), ("analyze", ["--no-record"])]


@pytest.mark.parametrize(
    "command, extra", ARGUMENT_ERRORS, ids=[f"{c}_{'_'.join(e).strip('-')}" for c, e in ARGUMENT_ERRORS]
)
def test_argument_errors_print_json(tmp_path, command, extra):
    """Errors that the argument parser catches, before the command runs: still one JSON object."""
    p = scenario(tmp_path, 'name = "a"\n' + GAIT)
    result, obj = run([command, p, "--json", *extra])
    assert result.exit_code == 2 and obj["status"] == "invalid_input"


@pytest.mark.parametrize("kind", ["dev_zero", "fifo", "directory", "missing", "symlink_to_dev_zero"])
@pytest.mark.parametrize("command", ["translate", "analyze"])
def test_hostile_scenario_paths(tmp_path, kind, command):
    if kind == "dev_zero":
        p = Path("/dev/zero")
    elif kind == "fifo":
        p = tmp_path / "pipe.toml"
        os.mkfifo(p)
    elif kind == "directory":
        p = tmp_path
    elif kind == "missing":
        p = tmp_path / "missing.toml"
    else:
        p = tmp_path / "zero.toml"
        p.symlink_to("/dev/zero")
    result, obj = run([command, p, "--json"] + (["--no-record"] if command != "analyze" else []))
    assert result.exit_code == 2 and obj["status"] == "invalid_input"


@pytest.mark.parametrize("length", [230, 250, 300, 1000])
def test_long_out_names(tmp_path, length):
    p = scenario(tmp_path, 'name = "o"\n' + GAIT)
    out = tmp_path / ("r" * (length - 4) + ".rrd")
    result, obj = run(["translate", p, "--cycles", "1", "--out", out, "--json"])
    if length > 255:  # no file system takes a name that long: refused, before the run
        assert result.exit_code == 2 and "poincare" not in obj


def test_out_onto_a_device_file_is_refused(tmp_path):
    """A copy of /dev/null made with mknod (never the real one): refused, and still a device afterwards."""
    dev = tmp_path / "null.rrd"
    try:
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("creating a device file needs root")
    p = scenario(tmp_path, 'name = "d"\n' + GAIT)
    result, obj = run(["translate", p, "--cycles", "1", "--out", dev, "--json"])
    assert stat.S_ISCHR(os.lstat(dev).st_mode), "the device was replaced by a regular file"
    assert result.exit_code == 2 and obj["status"] == "invalid_input", obj["message"]


def test_designed_gait_singular_in_the_first_cycle_keeps_a_recording(tmp_path):
    p = scenario(tmp_path, "[gait]\nepsilon = 0.1\ncycles = 3\n[translate]\ndirection = [3, 0]\n")
    out = tmp_path / "singular.rrd"
    result, obj = run(["translate", p, "--out", out, "--json"])
    assert result.exit_code == 3 and obj["status"] == "singular", obj["message"]
    assert out.is_file() and out.stat().st_size > 0, "a singular stop must still write its recording"


def test_reshape_runs_an_explicit_gait_that_names_no_mode(tmp_path):
    """Mode from the command: `trident reshape FILE` on an explicit gait with no mode runs it in Case 1."""
    p = scenario(tmp_path, 'name = "m"\n' + GAIT)
    result, obj = run(["reshape", p, "--no-record", "--cycles", "2", "--json"])
    assert result.exit_code == 0, obj["message"]
    final = obj["final_state"]
    assert max(abs(final[-3]), abs(final[-2])) < 1e-6  # Case 1: the pose returns after every cycle


def test_a_file_that_names_its_mode_is_still_refused_by_the_other_command(tmp_path):
    p = scenario(tmp_path, 'name = "m"\nmode = "translate"\n' + GAIT)
    result, obj = run(["reshape", p, "--no-record", "--cycles", "1", "--json"])
    assert result.exit_code == 2 and "this is a translate scenario" in obj["message"]


#: Inputs whose failure could write below Python (LAPACK prints to file descriptor 1, where CliRunner does
#: not look): run in a real process, stdout must still be exactly one JSON object.
SUBPROCESS = {
    "exact_reshape_link_length_1000": (
        _EXACT.replace("[initial]", "[robot]\nlink_length = 1000\n\n[initial]", 1),
        "reshape",
    ),
    "designed_gait_singular_in_the_first_cycle": (
        "[gait]\nepsilon = 0.1\ncycles = 3\n[translate]\ndirection = [3, 0]\n",
        "translate",
    ),
}


@pytest.mark.parametrize("name", sorted(SUBPROCESS))
def test_stdout_is_one_json_object_in_a_real_process(tmp_path, name):
    text, command = SUBPROCESS[name]
    p = scenario(tmp_path, text)
    code = "import sys; from trident_cli.cli.commands import app; sys.argv[0] = 'trident'; app()"
    proc = subprocess.run(
        [sys.executable, "-c", code, command, str(p), "--json", "--no-record", "--cycles", "3"],
        check=False,
        capture_output=True,
        text=True,
        timeout=HANG_GUARD,
        cwd=tmp_path,
    )
    where = f"exit {proc.returncode}; stdout {proc.stdout[:400]!r}; stderr {proc.stderr[-400:]!r}"
    assert proc.returncode in ALLOWED_EXIT, where
    assert "Traceback" not in proc.stderr, where
    try:
        obj = json.loads(proc.stdout)
    except ValueError as e:
        raise AssertionError(f"stdout is not one JSON object ({e}); {where}") from None
    assert isinstance(obj, dict) and obj.get("status") in STATUSES, where


# ---------------------------------------------------------------------------------------------
# (b) property: random scenario documents and option values


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k, ensure_ascii=False)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))  # pragma: no cover


def to_toml(doc: dict) -> str:
    """A small TOML writer for generated documents: top-level values, then one [table] per dict."""
    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_toml_key(k)}]")
            lines += [f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


BASES = {name: tomllib.loads(text) for name, text in SHIPPED.items()}
TABLE_KEYS = {
    None: ["name", "description", "mode", "robot", "initial", "gait", "translate", "reshape"],
    "robot": ["body_radius", "link_length", "wheel_offset", "links_per_branch", "singularity_threshold"],
    "initial": ["shape", "pose"],
    "gait": ["epsilon", "omega", "cycles", "K1", "K2", "kappa", "centered"],
    "translate": ["direction", "goal", "tolerance", "heading_tolerance", "max_step", "max_turn"],
    "reshape": ["target_shape", "hinge_vicinity", "method", "tolerance", "approach_cycles"],
}

ANGLE_TOKENS = ["pi", "2", "0.5", "1e-3", "1e308", "-", "+", "*", "/", "(", ")", " ", "2pi", "nan", "inf", "e", "."]
angle_strings = st.one_of(
    st.lists(st.sampled_from(ANGLE_TOKENS), max_size=12).map("".join),
    st.integers(0, 400).map(lambda n: "(" * n + "pi" + ")" * n),
    st.integers(0, 400).map(lambda n: "-" * n + "1"),
)
numbers = st.one_of(
    st.integers(-3, 3),
    st.sampled_from([0, 1, 2, 6, 10**6, 10**6 + 1, 10**9, 2**63 - 1, -(2**63), 10**30]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 1e-300, 5e-324, 1e3, 1e-3, 1e-9, 1e6, 0.0, -0.0, math.pi, 3.0]),
)
leaves = st.one_of(
    numbers,
    angle_strings,
    st.booleans(),
    st.text(max_size=30),
    st.sampled_from(["translate", "reshape", "paper", "exact", ""]),
)
values = st.recursive(
    leaves,
    lambda inner: st.one_of(
        st.lists(inner, max_size=7), st.dictionaries(st.sampled_from(["k12", "k23", "k31", "x"]), inner, max_size=3)
    ),
    max_leaves=12,
)


FACTORS = [0.0, -1.0, 0.5, 0.9, 1.1, 2.0, 10.0, 1e3, 1e-3, 1e6, 1e-9]


@st.composite
def plausible(draw, old):
    """A value near the one the shipped file holds (so that many mutated files are valid and really run)."""
    if isinstance(old, bool) or not isinstance(old, int | float | list):
        return draw(values)
    if isinstance(old, list):
        if not old or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in old):
            return draw(values)
        new = list(old)
        i = draw(st.integers(0, len(new) - 1))
        new[i] = draw(plausible(new[i]))
        return new
    new = old * draw(st.sampled_from(FACTORS)) if old else draw(st.sampled_from([1e-3, 0.1, 1.0, -1.0, 3.0]))
    return int(new) if isinstance(old, int) and abs(new) < 2**63 else new


def _mode_of(doc: dict) -> str:
    if "reshape" in doc or doc.get("mode") == "reshape":
        return "reshape"
    return "translate"


@st.composite
def documents(draw) -> tuple[bytes, str]:
    """(a scenario document, the command it is meant for): a shipped scenario mutated structurally, then
    perhaps textually, or random bytes."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=300)), draw(st.sampled_from(["translate", "reshape"]))
    doc = json.loads(json.dumps(BASES[draw(st.sampled_from(sorted(BASES)))]))  # a deep copy
    mode = _mode_of(doc)
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 1, 1, 1, 2, 3, 4]))):
        table = draw(st.sampled_from(list(TABLE_KEYS) + ["gait.kappa", "bogus"]))
        op = draw(st.sampled_from(["plausible"] * 5 + ["hostile", "hostile", "delete", "new_key"]))
        if table is None:
            target = doc
        elif table == "gait.kappa":
            target = doc.setdefault("gait", {})
            if not isinstance(target, dict):
                continue
            target = target.setdefault("kappa", {})
            if not isinstance(target, dict):
                continue
        else:
            target = doc.setdefault(table, {})
            if not isinstance(target, dict):
                continue
        keys = TABLE_KEYS.get(table, ["k12", "k23", "k31"]) if table != "bogus" else ["x"]
        if op == "delete" and target:
            target.pop(draw(st.sampled_from(sorted(target))), None)
        elif op == "new_key":
            target[draw(st.text(min_size=1, max_size=12))] = draw(values)
        else:
            key = draw(st.sampled_from(keys))
            if table is None and key in TABLE_KEYS and draw(st.booleans()):
                target[key] = {}
            elif op == "plausible" and key in target:
                target[key] = draw(plausible(target[key]))
            else:
                target[key] = draw(values)
    data = to_toml(doc).encode("utf-8", "surrogatepass")
    tweak = draw(st.sampled_from(["none"] * 6 + ["bom", "truncate", "insert", "deep"]))
    if tweak == "bom":
        data = b"\xef\xbb\xbf" + data
    elif tweak == "truncate":
        data = data[: draw(st.integers(0, len(data)))]
    elif tweak == "insert":
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(max_size=20)) + data[at:]
    elif tweak == "deep":
        n = draw(st.integers(1, 800))
        data = b"deep = " + b"[" * n + b"]" * n + b"\n" + data
    return data, mode


HOSTILE_CYCLES = ["0", "-1", "1.5", "abc", "", "1e3", "99999999999999999999999", "1000000000", " 2", "three"]
#: mostly a valid, small count, so that most valid files really run (and each run is short); a third hostile
cycles_values = st.one_of(st.sampled_from(["1", "2", "3"] * 6 + HOSTILE_CYCLES), st.text(max_size=6))


@st.composite
def invocations(draw, tmp: Path) -> list:
    data, meant = draw(documents())
    path = tmp / "prop.toml"
    path.write_bytes(data)
    command = draw(st.sampled_from([meant, meant, meant, "translate", "reshape", "analyze"]))
    args: list = [command, path]
    if command != "analyze":
        args += ["--cycles", draw(cycles_values)]
        args += [draw(st.sampled_from(["--no-record", "--no-record", "--no-record", "--out"]))]
        if args[-1] == "--out":
            args.append(tmp / "prop.rrd")
    elif draw(st.integers(0, 9)) == 0:
        args += ["--cycles", "2"]  # not an option of analyze: a usage error
    if draw(st.booleans()):
        args.insert(draw(st.integers(1, len(args))), "--json")
    return args


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=True,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a hostile run may take seconds per try
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
@given(data=st.data())
def test_property_random_documents_and_options(data):
    with tempfile.TemporaryDirectory() as d:
        args = data.draw(invocations(Path(d)), label="args")
        result = invoke(args)
        event(f"{args[0]} exit {result.exit_code}")  # --hypothesis-show-statistics: how many examples really ran
        # for the report: which file was run (the directory is gone when the example fails)
        doc = (Path(d) / "prop.toml").read_bytes()[:400]
        try:
            check(result, args)
        except AssertionError as e:
            raise AssertionError(f"{e}\nscenario (first 400 bytes): {doc!r}") from None
