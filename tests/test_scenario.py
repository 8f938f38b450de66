"""The scenario format: angle expressions, validation, clear one-paragraph errors, the JSON schema.

Every error test checks the message the user reads, not only that an error is raised: one paragraph
(no line breaks), naming the file and the offending field, and for unknown keys suggesting the close
match.  The truth here is the documented format (trident_cli/scenario.py's docstrings and field
descriptions, CONVENTIONS.md), never the implementation's own output.
"""

from __future__ import annotations

import builtins
import json
import math
import os
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
from env_helpers import HANG_GUARD
from typer.testing import CliRunner

from trident_cli.app import scenario as scn
from trident_cli.app.scenario import (
    DEFAULT_TRANSLATE,
    ScenarioError,
    default_scenario_path,
    json_schema,
    load_scenario,
    parse_angle,
    parse_scenario,
)
from trident_cli.cli.commands import app

REPO = Path(__file__).resolve().parents[1]


def _is_sweep_file(path: Path) -> bool:
    # a sweep file (`trident sweep`) is a scenario plus a [sweep] table: its own format, tested with the sweep
    import tomllib

    return "sweep" in tomllib.loads(path.read_text(encoding="utf-8"))


SHIPPED = sorted(p for p in (REPO / "scenarios").glob("*.toml") if not _is_sweep_file(p))

#: A minimal runnable body: the paper's explicit gait (so that "nothing to run" is not the error).
GAIT = "[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n"


def rows(*items: tuple, id_col: int = 1) -> list:
    """pytest.param rows with a readable id (the field they are about), made unique."""
    seen: dict[str, int] = {}
    out = []
    for it in items:
        base = str(it[id_col]).replace(" ", "_") or "empty"
        seen[base] = seen.get(base, 0) + 1
        out.append(pytest.param(*it, id=base if seen[base] == 1 else f"{base}-{seen[base]}"))
    return out


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def error_of(path: Path) -> str:
    """The message of the ScenarioError that loading ``path`` raises, checked for the common form."""
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert "\n" not in msg, f"the message must be one paragraph: {msg!r}"
    assert str(path) in msg, f"the message must name the file: {msg!r}"
    assert "Traceback" not in msg
    return msg


# ---------------------------------------------------------------------------------------------
# angle expressions


@pytest.mark.parametrize(
    "text, value",
    [
        ("pi/2", math.pi / 2),
        ("-2*pi/3", -2 * math.pi / 3),
        ("(1+pi)/2", (1 + math.pi) / 2),
        ("1e-3", 1e-3),
        ("1E+2", 100.0),
        (".5", 0.5),
        ("2.", 2.0),
        ("pi", math.pi),
        ("-pi", -math.pi),
        ("+pi", math.pi),
        ("2*-pi", -2 * math.pi),
        ("pi/-2", -math.pi / 2),
        ("  2 * ( pi - 1 ) / 4  ", 2 * (math.pi - 1) / 4),
        ("1 - 2 - 3", -4.0),  # left associative
        ("8 / 4 / 2", 1.0),  # left associative
        ("1 + 2 * 3", 7.0),  # precedence
        ("((pi))", math.pi),
        ("0", 0.0),
    ],
)
def test_angle_expressions(text, value):
    assert parse_angle(text) == pytest.approx(value, rel=1e-15, abs=1e-300)


@pytest.mark.parametrize(
    "text",
    [
        "2pi",
        "pi**2",
        "__import__('os')",
        "2^3",
        "pi pi",
        "3 4",
        "",
        "   ",
        "(pi",
        "pi)",
        "2*",
        "1/0",
        "PI",
        "sin(pi)",
        "1e",
        "0x10",
        "1_000",
        "os.system('true')",
        "[pi]",
        "lambda: 1",
        "pi;1",
    ],
)
def test_bad_angle_expressions_are_errors(text):
    with pytest.raises(ValueError):
        parse_angle(text)


def test_angle_expressions_never_eval(monkeypatch):
    """The parser must not reach eval/exec/compile, whatever the text."""

    def boom(*a, **k):  # pragma: no cover - only runs if the parser evals
        raise AssertionError("parse_angle called eval/exec/compile")

    for name in ("eval", "exec", "compile"):
        monkeypatch.setattr(builtins, name, boom)
    assert parse_angle("-2*pi/3") == pytest.approx(-2 * math.pi / 3)
    for text in ("__import__('os').system('true')", "().__class__", "pi**2"):
        with pytest.raises(ValueError):
            parse_angle(text)


def test_2pi_message_quotes_what_was_written():
    """'2pi' (juxtaposition) is an error; the message should quote the token the user wrote ("pi"),
    not the float it became."""
    with pytest.raises(ValueError) as exc:
        parse_angle("2pi")
    msg = str(exc.value)
    assert "2pi" in msg
    assert "3.14159" not in msg, f"the message shows pi's float instead of the text written: {msg!r}"


def test_angle_strings_in_a_scenario(tmp_path):
    p = write(
        tmp_path,
        """\
        [initial]
        shape = ["pi/2", "-2*pi/3", "(1+pi)/2", "1e-3", 0.25, -1]
        pose = [0, 0, "pi/4"]
        [gait]
        K1 = [0, -0.69, 0]
        K2 = [0.49, 0, 0.49]
        """,
    )
    sc = load_scenario(p)
    np.testing.assert_allclose(
        sc.initial.shape, [math.pi / 2, -2 * math.pi / 3, (1 + math.pi) / 2, 1e-3, 0.25, -1], rtol=1e-15
    )
    assert sc.initial.pose[2] == pytest.approx(math.pi / 4)


@pytest.mark.parametrize("bad", ["2pi", "pi**2", "__import__('os')"])
def test_bad_angle_in_a_scenario_names_the_field(tmp_path, bad):
    p = write(tmp_path, f'[initial]\nshape = ["pi/2", 0, {bad!r}, 0, 0, 0]\n' + GAIT)
    msg = error_of(p)
    assert "initial.shape[2]" in msg
    assert bad in msg


# ---------------------------------------------------------------------------------------------
# the shipped scenarios


def test_there_are_shipped_scenarios():
    assert len(SHIPPED) >= 3, SHIPPED
    assert (REPO / "scenarios" / DEFAULT_TRANSLATE) in SHIPPED


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_scenario_loads(path):
    sc = load_scenario(path)
    geom = sc.geometry()
    assert sc.mode in ("translate", "reshape")
    assert sc.xi0().shape == (geom.n_state,)
    assert np.all(np.isfinite(sc.xi0()))
    assert sc.name and sc.description


def test_default_scenario_is_installed_with_the_package():
    p = default_scenario_path(DEFAULT_TRANSLATE)
    assert p.is_file(), p
    sc = load_scenario(p)
    assert sc.mode == "translate" and sc.case == 2
    np.testing.assert_allclose(sc.gait.K1, [0, -0.69, 0])
    np.testing.assert_allclose(sc.gait.K2, [0.49, 0, 0.49])
    assert sc.gait.epsilon == 0.2 and sc.gait.omega == 1.0
    np.testing.assert_allclose(sc.xi0(), [math.pi / 2, 0, -math.pi / 2, 0, 0, 0, 0, 0, 0])


def test_defaults_and_inferred_mode():
    sc = parse_scenario({"gait": {"K1": [0, -0.69, 0], "K2": [0.49, 0, 0.49]}})
    assert sc.mode == "translate" and sc.case == 2
    assert (sc.robot.body_radius, sc.robot.link_length, sc.robot.wheel_offset, sc.robot.links_per_branch) == (
        1,
        2,
        1,
        2,
    )
    sc = parse_scenario({"reshape": {}})
    assert sc.mode == "reshape" and sc.case == 1
    sc = parse_scenario({"translate": {"direction": [0.01, 0]}})
    assert sc.mode == "translate"


# ---------------------------------------------------------------------------------------------
# unknown keys


@pytest.mark.parametrize(
    "text, where, suggestion",
    rows(
        ('nmae = "x"\n' + GAIT, "nmae", "name"),
        ("[robot]\nlink_lenght = 2\n" + GAIT, "robot.link_lenght", "link_length"),
        ("[robot]\nwheel_ofset = 1\n" + GAIT, "robot.wheel_ofset", "wheel_offset"),
        ("[initial]\nshpae = [0, 0, 0, 0, 0, 0]\n" + GAIT, "initial.shpae", "shape"),
        ("[initial]\nposes = [0, 0, 0]\n" + GAIT, "initial.poses", "pose"),
        (GAIT + "epsilom = 0.2\n", "gait.epsilom", "epsilon"),
        (GAIT + "cycle = 3\n", "gait.cycle", "cycles"),
        ("[gait.kappa]\nk13 = 0.3\n", "gait.kappa.k13", "k31"),
        ("[translate]\ndirection = [0.01, 0]\ntolerence = 1e-3\n", "translate.tolerence", "tolerance"),
        ("[translate]\ndirecton = [0.01, 0]\n", "translate.directon", "direction"),
        ("[reshape]\ntarget_shap = [0, 0, 0, 0, 0, 0]\n", "reshape.target_shap", "target_shape"),
        ("[robto]\nlink_length = 2\n" + GAIT, "robto", "robot"),
    ),
)
def test_unknown_key_is_named_with_its_close_match(tmp_path, text, where, suggestion):
    msg = error_of(write(tmp_path, text))
    assert f"`{where}`" in msg, msg
    assert "unknown key" in msg
    assert f"Did you mean `{suggestion}`?" in msg, msg


def test_unknown_key_without_close_match_lists_the_allowed_keys(tmp_path):
    msg = error_of(write(tmp_path, GAIT + "zzzzzz = 1\n"))
    assert "`gait.zzzzzz`" in msg and "Did you mean" not in msg
    for k in ("epsilon", "omega", "cycles", "K1", "K2", "kappa"):
        assert k in msg


def test_several_errors_in_one_paragraph(tmp_path):
    msg = error_of(write(tmp_path, "[robot]\nwheel_offset = 5\n" + GAIT + "epsilom = 3\n"))
    assert "gait.epsilom" in msg and "wheel_offset" in msg


# ---------------------------------------------------------------------------------------------
# shapes, ranges, non-finite numbers


@pytest.mark.parametrize(
    "text, field",
    rows(
        ("[initial]\nshape = [0, 0, 0, 0, 0]\n" + GAIT, "initial.shape"),
        ("[initial]\nshape = [0, 0, 0, 0, 0, 0, 0]\n" + GAIT, "initial.shape"),
        ("[robot]\nlinks_per_branch = 1\n" + GAIT, "initial.shape"),  # the default 6 angles need N = 2
        ("[initial]\npose = [0, 0]\n" + GAIT, "initial.pose"),
        ("[initial]\npose = [0, 0, 0, 0]\n" + GAIT, "initial.pose"),
        ("[gait]\nK1 = [0, -0.69]\nK2 = [0.49, 0, 0.49]\n", "gait.K1"),
        ("[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49, 0]\n", "gait.K2"),
        ("[translate]\ndirection = [0.01, 0, 0, 0]\n", "translate.direction"),
        ("[translate]\ngoal = [1]\n", "translate.goal"),
        ("[reshape]\ntarget_shape = [0, 0, 0, 0, 0]\n", "reshape.target_shape"),
        ('[initial]\nshape = "pi"\n' + GAIT, "initial.shape"),
    ),
)
def test_wrong_shapes(tmp_path, text, field):
    msg = error_of(write(tmp_path, text))
    assert field in msg, msg


@pytest.mark.parametrize(
    "text, field",
    rows(
        (GAIT + "epsilon = 0\n", "gait.epsilon"),
        (GAIT + "epsilon = -0.1\n", "gait.epsilon"),
        (GAIT + "omega = 0\n", "gait.omega"),
        (GAIT + "omega = -1.0\n", "gait.omega"),
        (GAIT + "cycles = 0\n", "gait.cycles"),
        (GAIT + "cycles = -3\n", "gait.cycles"),
        (GAIT + "cycles = 2.5\n", "gait.cycles"),
        ("[robot]\nwheel_offset = 2.5\n" + GAIT, "wheel_offset"),
        ("[robot]\nlink_length = 0.5\n" + GAIT, "wheel_offset"),  # d = 1 > L = 0.5
        ("[robot]\nwheel_offset = 0\n" + GAIT, "robot.wheel_offset"),
        ("[robot]\nbody_radius = 0\n" + GAIT, "robot.body_radius"),
        ("[robot]\nlinks_per_branch = 0\n" + GAIT, "robot.links_per_branch"),
        ("[robot]\nsingularity_threshold = -1\n" + GAIT, "robot.singularity_threshold"),
        ("[translate]\ngoal = [1, 0]\ntolerance = 0\n", "translate.tolerance"),
        ("[translate]\ngoal = [1, 0]\nmax_step = -1\n", "translate.max_step"),
        ('mode = "reshap"\n' + GAIT, "mode"),
        ('name = ""\n' + GAIT, "name"),
        (GAIT + 'epsilon = "fast"\n', "gait.epsilon"),
    ),
)
def test_wrong_values(tmp_path, text, field):
    msg = error_of(write(tmp_path, text))
    assert field in msg, msg


def test_wheel_offset_equal_to_link_length_is_allowed():
    sc = parse_scenario({"robot": {"wheel_offset": 2.0}, "gait": {"K1": [0, -0.69, 0], "K2": [0.49, 0, 0.49]}})
    assert sc.robot.wheel_offset == sc.robot.link_length


@pytest.mark.parametrize("literal", ["nan", "inf", "-inf", "+nan", "1e999"])
@pytest.mark.parametrize(
    "template, field",
    rows(
        (GAIT + "epsilon = {x}\n", "gait.epsilon"),
        (GAIT + "omega = {x}\n", "gait.omega"),
        ("[gait]\nK1 = [0, {x}, 0]\nK2 = [0.49, 0, 0.49]\n", "gait.K1[1]"),
        ("[initial]\nshape = [{x}, 0, 0, 0, 0, 0]\n" + GAIT, "initial.shape[0]"),
        ("[initial]\npose = [0, {x}, 0]\n" + GAIT, "initial.pose[1]"),
        ("[robot]\nbody_radius = {x}\n" + GAIT, "robot.body_radius"),
        ("[gait.kappa]\nk12 = {x}\n", "gait.kappa.k12"),
        ("[translate]\ndirection = [{x}, 0]\n", "translate.direction[0]"),
        ("[translate]\ngoal = [1, {x}]\n", "translate.goal[1]"),
    ),
)
def test_non_finite_numbers_are_errors(tmp_path, template, field, literal):
    msg = error_of(write(tmp_path, template.format(x=literal)))
    assert field in msg, msg
    assert "finite" in msg, msg


@pytest.mark.parametrize("expr", ["1e400", "1e308*10", "1/1e-400"])
def test_overflowing_angle_expression_is_an_error(tmp_path, expr):
    msg = error_of(write(tmp_path, f'[initial]\nshape = ["{expr}", 0, 0, 0, 0, 0]\n' + GAIT))
    assert "initial.shape[0]" in msg


@pytest.mark.parametrize(
    "text, field",
    rows(
        (GAIT + "epsilon = true\n", "gait.epsilon"),
        (GAIT + "cycles = true\n", "gait.cycles"),
        ("[initial]\nshape = [true, 0, 0, 0, 0, 0]\n" + GAIT, "initial.shape[0]"),
        ("[gait]\nK1 = [0, true, 0]\nK2 = [0.49, 0, 0.49]\n", "gait.K1[1]"),
    ),
)
def test_a_boolean_is_not_a_number(tmp_path, text, field):
    """TOML has real booleans; `epsilon = true` is a typo, not 1.0 (typos must not pass silently)."""
    msg = error_of(write(tmp_path, text))
    assert field in msg, msg


# ---------------------------------------------------------------------------------------------
# combinations


@pytest.mark.parametrize(
    "text, words",
    [
        ("[gait]\nK1 = [0, -0.69, 0]\n", ["K1", "K2"]),
        ("[gait]\nK2 = [0.49, 0, 0.49]\n", ["K1", "K2"]),
        ("[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n[gait.kappa]\nk12 = 0.3\n", ["K1", "kappa"]),
        ("[translate]\ndirection = [0.01, 0]\ngoal = [1, 0]\n", ["translate", "direction", "goal"]),
        ("[translate]\ntolerance = 1e-3\n", ["translate", "direction", "goal"]),
        ("[translate]\ndirection = [0, 0]\n", ["direction"]),
        ("[translate]\ndirection = [0.01, 0]\n" + GAIT, ["gait.K1", "translate"]),
        ("[translate]\ndirection = [0.01, 0]\n[gait.kappa]\nk12 = 0.3\n", ["kappa", "translate"]),
        ("[reshape]\n" + GAIT, ["gait.K1", "reshape"]),
        ("[translate]\ndirection = [0.01, 0]\n[reshape]\n", ["translate", "reshape"]),
        ('mode = "reshape"\n[translate]\ndirection = [0.01, 0]\n', ["mode", "reshape", "translate"]),
        ('mode = "translate"\n[reshape]\n', ["mode", "reshape", "translate"]),
        ('name = "idle"\n', ["nothing to run", "gait.K1", "translate"]),
        ("", ["nothing to run"]),
        ("[robot]\nlink_length = 2\n[gait]\nepsilon = 0.2\n", ["nothing to run"]),
    ],
    ids=[
        "K1_without_K2",
        "K2_without_K1",
        "K_and_kappa",
        "direction_and_goal",
        "neither_direction_nor_goal",
        "zero_direction",
        "translate_with_explicit_K",
        "translate_with_kappa",
        "reshape_with_explicit_K",
        "translate_and_reshape",
        "mode_reshape_with_translate",
        "mode_translate_with_reshape",
        "nothing_to_run",
        "empty_file",
        "gait_without_K",
    ],
)
def test_inconsistent_combinations(tmp_path, text, words):
    msg = error_of(write(tmp_path, text))
    for w in words:
        assert w in msg, (w, msg)


# ---------------------------------------------------------------------------------------------
# files and TOML syntax


@pytest.mark.parametrize(
    "text, line",
    rows(
        ('name = "x"\n[gait]\nepsilon = 0.2.3\n', 3),
        ('name = "x"\nname = "y"\n', 2),
        ('name = "x\n[gait]\n', 1),
        ("[gait]\nepsilon = 0.2\n[gait]\n", 3),
        ('name = "x"\n\n\n[gait\n', 4),
    ),
)
def test_toml_syntax_error_names_the_line(tmp_path, text, line):
    msg = error_of(write(tmp_path, text))
    assert "TOML syntax error" in msg
    assert f"line {line}" in msg, msg


def test_toml_syntax_error_at_the_end_names_a_line(tmp_path):
    """An unclosed array on the last line: tomllib says 'at end of document'; the message promises
    "the line it names", so it should name one."""
    msg = error_of(write(tmp_path, 'name = "x"\n[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49\n'))
    assert "TOML syntax error" in msg
    assert "line" in msg.replace("Fix the line it names", ""), msg


def test_missing_file(tmp_path):
    msg = error_of(tmp_path / "nope.toml")
    assert "no such" in msg


def test_directory_is_not_a_scenario(tmp_path):
    msg = error_of(tmp_path)
    assert "directory" in msg


def test_non_utf8_file(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('name = "caf\u00e9"\n'.encode("latin-1") + GAIT.encode())
    msg = error_of(p)
    assert "UTF-8" in msg


def test_parse_scenario_names_its_source():
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({"nmae": 1}, "my-source")
    assert str(exc.value).startswith("my-source: ")


# ---------------------------------------------------------------------------------------------
# the JSON schema


@pytest.fixture(scope="module")
def cli_schema() -> dict:
    r = CliRunner().invoke(app, ["schema"])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def test_schema_is_json_with_the_top_level_properties(cli_schema):
    assert cli_schema["type"] == "object"
    assert set(cli_schema["properties"]) == {
        "name",
        "description",
        "mode",
        "robot",
        "initial",
        "gait",
        "translate",
        "reshape",
    }
    assert cli_schema["additionalProperties"] is False
    assert cli_schema == json.loads(json.dumps(json_schema()))


def test_schema_forbids_unknown_keys_everywhere(cli_schema):
    defs = cli_schema["$defs"]
    assert {"Robot", "Initial", "GaitTable", "KappaTable", "TranslateTable", "ReshapeTable"} <= set(defs)
    for name, d in defs.items():
        if d.get("type") == "object":
            assert d.get("additionalProperties") is False, name


def test_schema_allows_angle_expressions(cli_schema):
    items = cli_schema["$defs"]["Initial"]["properties"]["shape"]["items"]
    types = {a.get("type") for a in items["anyOf"]}
    assert types == {"number", "string"}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_scenarios_validate_against_the_schema(cli_schema, path):
    import tomllib

    import jsonschema  # the test extra's: a missing one is a broken test install, not a skip

    jsonschema.validate(tomllib.loads(path.read_text()), cli_schema)


# =============================================================================================
# hostile input at the scenario level (issue 8, section 2): every one ends in a ScenarioError with
# one paragraph naming the file and the field, never in an exception from deeper down.  The bounds
# asserted here are the documented ones (trident_cli/scenario.py's limits and field descriptions).

BIG_DIGITS = re.compile(r"\d{40}")


def message_is_readable(msg: str) -> None:
    """What every hostile-input message promises: short, one paragraph, no number of pages of digits."""
    assert len(msg) <= scn.MAX_MESSAGE_CHARS, len(msg)
    assert "\n" not in msg
    assert not BIG_DIGITS.search(msg), msg


def write_bytes(tmp_path: Path, data: bytes, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


@pytest.fixture
def no_hang():
    """Fail (instead of hanging the suite) if loading blocks for good: a device read without end.  Only a hang
    guard (env_helpers.HANG_GUARD), far above what any load takes, so that a slow machine is no failure; the
    FIFO case cannot block at all (a writer releases a blocking open, see its test)."""
    import signal

    def boom(*_):  # pragma: no cover - only when the loader blocks
        raise AssertionError(f"loading the scenario blocked for {HANG_GUARD:.0f} s (a hang)")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(int(HANG_GUARD))
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


# ---------------------------------------------------------------------------------------------
# 1. recursion: angle expressions and TOML nesting


@pytest.mark.parametrize(
    "text",
    ["(" * 330 + "1" + ")" * 330, "-" * 330 + "1", "+-" * 200 + "pi", "(" * 5000 + "pi" + ")" * 5000],
    ids=["330_parentheses", "330_minus_signs", "400_signs", "5000_parentheses"],
)
def test_deep_angle_expressions_are_errors_not_recursion(tmp_path, text):
    with pytest.raises(ValueError) as exc:
        parse_angle(text)
    assert not isinstance(exc.value, RecursionError)
    msg = error_of(write(tmp_path, f'[initial]\nshape = ["{text}", 0, 0, 0, 0, 0]\n' + GAIT))
    assert "initial.shape[0]" in msg
    message_is_readable(msg)


def test_angle_nesting_bound_is_the_documented_depth():
    """Within the length bound, depth is bounded on its own: MAX_ANGLE_DEPTH levels parse, one more does not."""
    d = scn.MAX_ANGLE_DEPTH
    assert parse_angle("(" * d + "pi" + ")" * d) == pytest.approx(math.pi)
    assert parse_angle("-" * d + "1") == (-1) ** d
    assert parse_angle("-(" * (d // 2) + "2" + ")" * (d // 2)) == pytest.approx(2 * (-1) ** (d // 2))
    for deeper in ("(" * (d + 1) + "pi" + ")" * (d + 1), "-" * (d + 1) + "1"):
        assert len(deeper) <= scn.MAX_ANGLE_CHARS
        with pytest.raises(ValueError, match="nested more than"):
            parse_angle(deeper)
    # depth counts nesting, not the number of parentheses: many shallow groups are fine
    flat = "+".join(["(1)"] * 40)
    assert len(flat) <= scn.MAX_ANGLE_CHARS and parse_angle(flat) == 40


def test_long_angle_expression_is_refused_by_its_length():
    ok = "+".join(["1"] * (scn.MAX_ANGLE_CHARS // 2))  # 199 characters
    assert parse_angle(ok) == scn.MAX_ANGLE_CHARS // 2
    with pytest.raises(ValueError, match="too long"):
        parse_angle(ok + "+1")


@pytest.mark.parametrize("opening, closing", [("[", "]"), ("{a = ", "}")], ids=["arrays", "inline_tables"])
@pytest.mark.parametrize("depth", [600, 3000])
def test_deep_toml_nesting_is_an_error_not_recursion(tmp_path, opening, closing, depth):
    msg = error_of(write(tmp_path, "x = " + opening * depth + "1" + closing * depth + "\n" + GAIT))
    assert "nested" in msg and "deep" in msg, msg
    message_is_readable(msg)


def test_moderate_toml_nesting_names_the_key(tmp_path):
    """Nesting that tomllib parses but no scenario needs: refused before validation, naming where."""
    msg = error_of(write(tmp_path, "[initial]\nshape = " + "[" * 12 + "0" + "]" * 12 + "\n" + GAIT))
    assert "initial.shape" in msg and "nested" in msg, msg


def test_parse_scenario_refuses_a_deep_dict_without_recursion():
    data: dict = {}
    node = data
    for _ in range(20_000):  # far deeper than the interpreter's recursion limit
        node["a"] = {}
        node = node["a"]
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data, "deep")
    assert str(exc.value).startswith("deep: ") and "nested" in str(exc.value)
    message_is_readable(str(exc.value))


# ---------------------------------------------------------------------------------------------
# 2. file size and kind


def test_file_above_the_size_limit_is_refused(tmp_path):
    body = ("# " + "x" * 98 + "\n").encode()
    p = write_bytes(tmp_path, GAIT.encode() + body * (scn.MAX_FILE_BYTES // len(body) + 1))
    assert p.stat().st_size > scn.MAX_FILE_BYTES
    msg = error_of(p)
    assert "at most" in msg and "1 MiB" in msg, msg


def test_file_at_the_size_limit_loads(tmp_path):
    head = GAIT.encode()
    pad = scn.MAX_FILE_BYTES - len(head) - 2
    p = write_bytes(tmp_path, head + b"#" + b"x" * pad + b"\n")
    assert p.stat().st_size == scn.MAX_FILE_BYTES
    assert load_scenario(p).gait.K1 == [0, -0.69, 0]


def test_a_file_larger_than_its_stat_says_is_read_only_to_the_limit(tmp_path, monkeypatch):
    """Sizes can lie (/proc files say 0, a file can grow): the reader must stop at limit + 1 bytes."""
    p = write_bytes(tmp_path, GAIT.encode() + b"#" * (3 * scn.MAX_FILE_BYTES) + b"\n")
    real_stat = os.stat

    def lying_stat(path, *a, **k):
        st = real_stat(path, *a, **k)
        if Path(path) == p:
            fields = list(st)
            fields[6] = 10  # st_size
            return os.stat_result(fields)
        return st

    sizes = []
    real_fdopen = os.fdopen

    def spying_fdopen(*a, **k):
        f = real_fdopen(*a, **k)
        real_read = f.read

        class Spy:
            def __enter__(self):
                return self

            def __exit__(self, *exc):
                f.close()

            def fileno(self):
                return f.fileno()

            def read(self, n=-1):
                sizes.append(n)
                return real_read(n)

        return Spy()

    monkeypatch.setattr(scn.os, "stat", lying_stat)
    monkeypatch.setattr(scn.os, "fdopen", spying_fdopen)
    msg = error_of(p)
    assert "at most" in msg
    assert sizes and all(0 <= n <= scn.MAX_FILE_BYTES + 1 for n in sizes), sizes


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_device_files_are_refused_without_reading(no_hang, device):
    if not Path(device).exists():
        pytest.skip(f"{device} does not exist here")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(device)
    msg = str(exc.value)
    assert msg.startswith(f"{device}: ") and "regular file" in msg and "device" in msg, msg


def test_a_symlink_to_a_device_is_refused(tmp_path, no_hang):
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    msg = error_of(link)
    assert "device" in msg


def test_a_fifo_is_refused_without_blocking(tmp_path):
    import threading

    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    # a loader that opened the FIFO to read it would block until a writer comes: this one comes at once and
    # writes nothing, so that such a loader goes on (and the checks below fail) instead of hanging
    writer = threading.Thread(target=lambda: open(fifo, "wb").close(), daemon=True)
    writer.start()
    try:
        msg = error_of(fifo)
    finally:
        fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # lets a writer still waiting for a reader go
        writer.join()
        os.close(fd)
    assert "pipe" in msg or "FIFO" in msg, msg


def test_unreadable_file_names_the_permission(tmp_path, monkeypatch):
    p = write(tmp_path, GAIT)
    real_open = os.open

    def denied(path, *a, **k):
        # chmod 0 does not stop root, who runs CI here: refuse the open the way the kernel would
        if Path(path) == p:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *a, **k)

    monkeypatch.setattr(scn.os, "open", denied)
    msg = error_of(p)
    assert "permission" in msg.lower() and "cannot be read" in msg, msg


def test_path_through_a_file_is_a_clear_error(tmp_path):
    p = write(tmp_path, GAIT)
    msg = error_of(p / "inner.toml")
    assert "cannot be read" in msg or "no such" in msg, msg


# ---------------------------------------------------------------------------------------------
# 3. byte-order marks


def test_utf8_bom_is_accepted(tmp_path):
    text = 'name = "bom"\n[initial]\nshape = ["pi/2", 0, "-pi/2", 0, 0, 0]\n' + GAIT
    plain = load_scenario(write_bytes(tmp_path, text.encode(), "plain.toml"))
    bom = load_scenario(write_bytes(tmp_path, b"\xef\xbb\xbf" + text.encode(), "bom.toml"))
    assert bom == plain and bom.name == "bom"


def test_utf8_bom_keeps_line_numbers(tmp_path):
    msg = error_of(write_bytes(tmp_path, b"\xef\xbb\xbf" + b'name = "x"\n[gait]\nepsilon = 0.2.3\n'))
    assert "line 3" in msg, msg


@pytest.mark.parametrize("encoding, name", [("utf-16", "UTF-16"), ("utf-32", "UTF-32")])
def test_utf16_and_utf32_are_named(tmp_path, encoding, name):
    msg = error_of(write_bytes(tmp_path, ('name = "x"\n' + GAIT).encode(encoding)))
    assert name in msg and "byte-order mark" in msg and "UTF-8" in msg, msg


def test_non_utf8_names_the_line(tmp_path):
    msg = error_of(write_bytes(tmp_path, GAIT.encode() + b'name = "caf\xe9"\n'))
    assert "UTF-8" in msg and "line 4" in msg, msg


# ---------------------------------------------------------------------------------------------
# 4. dimensions: within what the model supports


@pytest.mark.parametrize(
    "robot, field",
    rows(
        ("link_length = 1e4\nwheel_offset = 1\n", "robot.link_length"),
        ("wheel_offset = 1e-9\n", "robot.wheel_offset"),
        ("body_radius = 1e-6\n", "robot.body_radius"),
        ("body_radius = 1e6\n", "robot.body_radius"),
        ("link_length = 2\nwheel_offset = 1e-3\n", "wheel_offset"),  # L / d = 2000
        ("body_radius = 1000\nlink_length = 0.5\nwheel_offset = 0.5\n", "body_radius"),  # R / L = 2000
        ("body_radius = 1e-3\nlink_length = 2\nwheel_offset = 2\n", "body_radius"),  # L / R = 2000
    ),
)
def test_dimensions_outside_the_supported_range(tmp_path, robot, field):
    msg = error_of(write(tmp_path, "[robot]\n" + robot + GAIT))
    assert field in msg, msg
    assert "1000" in msg or "1e+03" in msg, msg  # the bound is stated
    message_is_readable(msg)


def test_dimension_ratio_message_says_why(tmp_path):
    msg = error_of(write(tmp_path, "[robot]\nlink_length = 2\nwheel_offset = 1e-3\n" + GAIT))
    assert "link_length / wheel_offset" in msg and "hinge" in msg, msg


def _corner(scale: float, r_over_d: float, l_over_d: float) -> dict:
    d = scale
    return {"body_radius": r_over_d * d, "link_length": l_over_d * d, "wheel_offset": d}


#: The corners of the allowed region of (R/d, L/d) (d <= L, all ratios within MAX_LENGTH_RATIO), at the
#: two ends of the absolute range that the ratios leave.
_M = scn.MAX_LENGTH_RATIO
CORNERS = [
    (scn.LENGTH_RANGE[0], 1.0, 1.0),
    (1.0, _M, 1.0),
    (scn.LENGTH_RANGE[0], _M, _M),
    (1.0, 1.0, _M),
    (1.0, 1 / _M, 1.0),
    (scn.LENGTH_RANGE[1] / _M, _M, _M),
    (scn.LENGTH_RANGE[1], 1.0, 1.0),
]


@pytest.mark.parametrize("scale, r_over_d, l_over_d", CORNERS)
def test_corners_of_the_supported_range_load(scale, r_over_d, l_over_d):
    robot = _corner(scale, r_over_d, l_over_d)
    if not all(scn.LENGTH_RANGE[0] <= v <= scn.LENGTH_RANGE[1] for v in robot.values()):
        pytest.skip("corner outside the absolute range")
    sc = parse_scenario({"robot": robot, "gait": {"K1": [0, -0.69, 0], "K2": [0.49, 0, 0.49]}})
    assert sc.robot.body_radius == robot["body_radius"]


@pytest.mark.parametrize("r_over_d, l_over_d", [(1 / _M, 1.0), (_M, 1.0), (_M, _M), (1.0, _M)])
def test_the_hinge_analysis_works_at_the_corners_of_the_supported_range(r_over_d, l_over_d):
    """Why the bound is where it is: at every corner the first-order hinge analysis (the step that failed
    with 'not a low-degree trigonometric polynomial' for wider ratios) finds its roots."""
    from trident_cli.analysis.stability import first_order_equilibria
    from trident_cli.model.gait import Gait

    robot = _corner(1.0, r_over_d, l_over_d)
    sc = parse_scenario({"robot": robot, "gait": {"K1": [0, -0.69, 0], "K2": [0.49, 0, 0.49]}})
    gait = Gait(np.array(sc.gait.K1), np.array(sc.gait.K2), sc.gait.epsilon)
    for case in (1, 2):
        eqs = first_order_equilibria(sc.geometry(), np.array(sc.initial.shape[:3]), gait, case)
        assert all(np.all(np.isfinite(e.hinge)) for e in eqs)


# ---------------------------------------------------------------------------------------------
# 5. numbers: gains, loops, angles, positions


@pytest.mark.parametrize(
    "text, field",
    rows(
        ("[gait]\nK1 = [0, -6.9e299, 0]\nK2 = [0.49, 0, 0.49]\n", "gait.K1[1]"),
        ("[gait]\nK1 = [0, -0.69, 0]\nK2 = [1e300, 0, 1e300]\n", "gait.K2[0]"),
        ("[gait]\nepsilon = 1e-300\nK1 = [0, -1e300, 0]\nK2 = [1e300, 0, 0]\n", "gait.K1[1]"),
        ("[gait.kappa]\nk12 = 1e300\n", "gait.kappa.k12"),
        ("[initial]\nshape = [1e300, 0, 0, 0, 0, 0]\n" + GAIT, "initial.shape[0]"),
        ("[initial]\nshape = [0, 0, 0, 0, 0, 1001]\n" + GAIT, "initial.shape[5]"),
        ('[initial]\nshape = [0, 0, 0, 0, 0, "1e5*pi"]\n' + GAIT, "initial.shape[5]"),
        ("[initial]\npose = [1e300, 0, 0]\n" + GAIT, "initial.pose[0]"),
        ("[initial]\npose = [0, 0, 1e5]\n" + GAIT, "initial.pose"),
        ("[translate]\ndirection = [1e300, 0]\n", "translate.direction[0]"),
        ("[translate]\ndirection = [2e3, 0]\n", "translate.direction"),
        ("[translate]\ngoal = [1e300, 0]\n", "translate.goal[0]"),
        ("[translate]\ngoal = [1, 0, 1e9]\n", "translate.goal"),
        ("[translate]\ngoal = [1, 0]\nmax_step = 1e300\n", "translate.max_step"),
        ("[reshape]\ntarget_shape = [0, 0, 0, 0, 0, 1e300]\n", "reshape.target_shape[5]"),
        ("[reshape]\nhinge_vicinity = -1e300\n", "reshape.hinge_vicinity"),
    ),
)
def test_huge_numbers_are_bounded(tmp_path, text, field):
    msg = error_of(write(tmp_path, text))
    assert field in msg, msg
    assert "within" in msg or "less than" in msg or "beyond" in msg, msg
    message_is_readable(msg)


@pytest.mark.parametrize("scale, ok", [(0.99, True), (1.01, False)])
def test_explicit_gait_loop_is_bounded_by_the_design_bound(scale, ok):
    from trident_cli.model.gait import MAX_LOOP

    eps = 0.2
    k = scale * MAX_LOOP / eps  # |K2| = k, |K1| < k: the loop eps max|K| is scale * MAX_LOOP
    data = {"gait": {"epsilon": eps, "K1": [0, -k / 2, 0], "K2": [k, 0, 0]}}
    if ok:
        assert parse_scenario(data).gait.K2[0] == k
    else:
        with pytest.raises(ScenarioError) as exc:
            parse_scenario(data, "loop.toml")
        msg = str(exc.value)
        assert "`gait`" in msg and "loop" in msg and "epsilon" in msg and "pi" in msg, msg


@pytest.mark.parametrize("scale, ok", [(0.99, True), (1.01, False)])
def test_kappa_gait_loop_is_bounded(scale, ok):
    from trident_cli.model.gait import MAX_LOOP

    eps = 0.1
    k = (scale * MAX_LOOP / eps) ** 2  # canonical |K| = sqrt|kappa|
    data = {"gait": {"epsilon": eps, "kappa": {"k12": k}}}
    if ok:
        sc = parse_scenario(data)
        g = sc.explicit_gait()
        assert eps * max(np.linalg.norm(g.K1), np.linalg.norm(g.K2)) <= MAX_LOOP
    else:
        with pytest.raises(ScenarioError, match="loop"):
            parse_scenario(data, "loop.toml")


def test_the_shipped_gaits_are_far_inside_the_bounds():
    for path in SHIPPED:
        sc = load_scenario(path)
        g = sc.explicit_gait()
        if g is not None:
            assert sc.gait.epsilon * max(np.linalg.norm(g.K1), np.linalg.norm(g.K2)) < 1.0


@pytest.mark.parametrize("value", [scn.MAX_ANGLE, -scn.MAX_ANGLE])
def test_angles_up_to_the_bound_are_allowed(value):
    sc = parse_scenario(
        {
            "initial": {"shape": [value, 0, 0, 0, 0, 0], "pose": [scn.MAX_POSITION, 0, value]},
            "gait": {"K1": [0, -0.69, 0], "K2": [0.49, 0, 0.49]},
        }
    )
    assert sc.initial.shape[0] == value and sc.initial.pose[2] == value


# ---------------------------------------------------------------------------------------------
# 6. message length


def test_many_errors_are_capped(tmp_path):
    bad = ", ".join(['"x"'] * 20_000)
    msg = error_of(write(tmp_path, f"[initial]\nshape = [{bad}]\n" + GAIT))
    message_is_readable(msg)
    assert msg.count("initial.shape[") == scn.MAX_ERRORS_SHOWN
    assert f"{20_000 - scn.MAX_ERRORS_SHOWN} more" in msg, msg


@pytest.mark.parametrize(
    "text",
    [
        GAIT + "epsilon = " + "9" * 1000 + "\n",  # an integer of 1000 digits
        GAIT + "epsilon = " + "9" * 5000 + "\n",  # beyond int()'s digit limit
        GAIT + "epsilon = " + "9" * 1000 + ".5\n",  # a float of 1000 digits (inf)
        "[initial]\nshape = [" + ", ".join(["1e300"] * 3000) + "]\n" + GAIT,  # a long list of huge values
        'name = "' + "n" * 200_000 + '"\n' + GAIT,
        "k" * 100_000 + " = 1\n" + GAIT,  # a huge unknown key
        "[gait]\nK1 = [" + ", ".join(["0"] * 50_000) + "]\nK2 = [0.49, 0, 0.49]\n",
        '[initial]\nshape = ["' + "1" * 5000 + '", 0, 0, 0, 0, 0]\n' + GAIT,
        "[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\nepsilon = [" * 1 + "[" * 7 + "]" * 7 + "]\n",
    ],
    ids=[
        "int_1000_digits",
        "int_5000_digits",
        "float_1000_digits",
        "3000_huge_angles",
        "name_200k",
        "key_100k",
        "K1_50000_entries",
        "angle_5000_digits",
        "nested_list_as_number",
    ],
)
def test_messages_stay_readable(tmp_path, text):
    msg = error_of(write(tmp_path, text))
    message_is_readable(msg)


def test_short_repr_elides_long_and_deep_values():
    deep: list = []
    node = deep
    for _ in range(500):
        node.append([])
        node = node[0]
    for value in ("x" * 10_000, list(range(10_000)), deep, 10**999, {"k" * 1000: 1}):
        assert len(scn._short(value)) <= scn.MAX_GOT_CHARS + 10


# ---------------------------------------------------------------------------------------------
# 7. the mode from the command


EXPLICIT = {"gait": {"K1": [0, -0.69, 0], "K2": [0.49, 0, 0.49]}}


@pytest.mark.parametrize(
    "command, mode", [(None, "translate"), ("analyze", "translate"), ("translate", "translate"), ("reshape", "reshape")]
)
def test_a_file_without_a_mode_takes_the_commands(command, mode):
    sc = parse_scenario(EXPLICIT, command=command)
    assert sc.mode == mode and sc.case == (1 if mode == "reshape" else 2)


def test_load_scenario_takes_the_command(tmp_path):
    p = write(tmp_path, 'name = "x"\n' + GAIT)
    assert load_scenario(p).mode == "translate"  # unchanged without the keyword
    assert load_scenario(p, command="reshape").mode == "reshape"
    assert load_scenario(p, command="translate").mode == "translate"


@pytest.mark.parametrize(
    "data, named",
    [
        ({**EXPLICIT, "mode": "translate"}, "translate"),
        ({"translate": {"direction": [0.01, 0]}}, "translate"),
        ({**EXPLICIT, "mode": "reshape"}, "reshape"),
        ({"reshape": {}}, "reshape"),
    ],
    ids=["mode_translate", "translate_table", "mode_reshape", "reshape_table"],
)
def test_a_file_that_names_its_mode_refuses_the_other_command(data, named):
    other = "reshape" if named == "translate" else "translate"
    assert parse_scenario(data, command=named).mode == named
    assert parse_scenario(data, command="analyze").mode == named
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data, "f.toml", command=other)
    msg = str(exc.value)
    assert msg.startswith("f.toml: ") and f"this is a {named} scenario" in msg and f"`trident {named}`" in msg, msg


def test_mode_description_documents_the_command_rule():
    desc = scn.Scenario.model_fields["mode"].description
    assert "command" in desc and "reshape" in desc


# ---------------------------------------------------------------------------------------------
# 8. text fields and other hostile values


@pytest.mark.parametrize(
    "name",
    ["a\u001b[31mred", "two\nlines", "tab\there", "nul\u0000", "bidi\u202eevil", "del\u007f", "c1\u0085"],
    ids=["escape", "newline", "tab", "nul", "bidi_override", "delete", "c1_control"],
)
def test_control_characters_in_the_name_are_errors(name):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({**EXPLICIT, "name": name}, "n.toml")
    msg = str(exc.value)
    assert "`name`" in msg and "control character" in msg, msg
    message_is_readable(msg)


def test_name_length_is_bounded():
    ok = "n" * scn.MAX_NAME_CHARS
    assert parse_scenario({**EXPLICIT, "name": ok}).name == ok
    assert parse_scenario({**EXPLICIT, "name": "Fig. 3 — ε = 0.2 (ünïcode)"}).name.startswith("Fig. 3")
    with pytest.raises(ScenarioError, match="at most"):
        parse_scenario({**EXPLICIT, "name": ok + "n"})


def test_description_may_hold_lines_but_not_controls_or_megabytes():
    text = "first line\n\tsecond line\r\nthird"
    assert parse_scenario({**EXPLICIT, "description": text}).description == text
    for bad in ("a\u001b[2Jb", "x" * (scn.MAX_DESCRIPTION_CHARS + 1), "nul\u0000"):
        with pytest.raises(ScenarioError) as exc:
            parse_scenario({**EXPLICIT, "description": bad}, "d.toml")
        assert "`description`" in str(exc.value)
        message_is_readable(str(exc.value))


@pytest.mark.parametrize("text", ["nan", "NaN", "inf", "-inf", "infinity", "1e999", "-1e999", "1/1e-320"])
def test_non_finite_angle_strings_are_errors(tmp_path, text):
    msg = error_of(write(tmp_path, f'[initial]\nshape = ["{text}", 0, 0, 0, 0, 0]\n' + GAIT))
    assert "initial.shape[0]" in msg


@pytest.mark.parametrize(
    "value",
    ["1979-05-27", "07:32:00", "1979-05-27T07:32:00Z", '"0.2"', "[0.2]", "{ x = 1 }", "true"],
)
def test_other_toml_types_for_a_number_are_errors(tmp_path, value):
    msg = error_of(write(tmp_path, GAIT + f"epsilon = {value}\n"))
    assert "gait.epsilon" in msg, msg


def test_huge_integer_is_not_an_internal_error(tmp_path):
    """tomllib lets int()'s ValueError through for integers beyond 4300 digits."""
    msg = error_of(write(tmp_path, GAIT + "cycles = " + "1" * 5000 + "\n"))
    assert "digits" in msg
    assert "set_int_max_str_digits" not in msg  # Python's advice to programmers is not the user's fix


@pytest.mark.parametrize("threshold", [scn.MAX_MARGIN, 2.0, 1e300])
def test_a_threshold_that_makes_every_posture_singular_is_an_error(threshold):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({**EXPLICIT, "robot": {"singularity_threshold": threshold}}, "t.toml")
    assert "robot.singularity_threshold" in str(exc.value) and "sqrt(3/2)" in str(exc.value)


def test_no_posture_reaches_the_threshold_bound(rng):
    """The reason for the bound, checked on random postures of robots at the corners of the supported range."""
    from trident_cli.model import kinematics
    from trident_cli.model.geometry import Geometry

    for r, l, d in [(1.0, 2.0, 1.0), (1e3, 1e3, 1.0), (1e-3, 1.0, 1.0), (1.0, 1.0, 1e-3)]:
        geom = Geometry(r, l, d)
        margins = [kinematics.singularity_margin(geom, rng.uniform(-np.pi, np.pi, 6)) for _ in range(400)]
        assert max(margins) < scn.MAX_MARGIN
        assert max(margins) > 0.9 * scn.MAX_MARGIN  # and the bound is close to what postures reach


@pytest.mark.parametrize("hinge", [3 * math.pi, -3 * math.pi + 0.01, math.pi + 2 * math.pi * 7])
def test_a_folded_hinge_vicinity_is_folded_modulo_two_pi(hinge):
    with pytest.raises(ScenarioError, match="folded"):
        parse_scenario({"reshape": {"hinge_vicinity": hinge}}, "h.toml")
    parse_scenario({"reshape": {"hinge_vicinity": -2.7 + 2 * math.pi}})  # the paper's value, one turn on


def test_keys_with_control_characters_are_quoted_harmlessly(tmp_path):
    msg = error_of(write(tmp_path, '"evil\\u001b[2J" = 1\n' + GAIT))
    assert "\x1b" not in msg and "unknown key" in msg, msg


def test_approach_cycles_is_bounded_like_cycles(tmp_path):
    msg = error_of(write(tmp_path, "[reshape]\napproach_cycles = " + "9" * 39 + "\n"))
    assert "reshape.approach_cycles" in msg
    message_is_readable(msg)


def test_load_toml_refuses_what_load_scenario_refuses(tmp_path, no_hang):
    """The reader other formats (sweep files) build on: the same size, kind and encoding rules."""
    assert scn.load_toml(write_bytes(tmp_path, b"\xef\xbb\xbf" + GAIT.encode()))["gait"]["K1"] == [0, -0.69, 0]
    assert scn.load_toml(write(tmp_path, "[sweep]\nchunk = 5\n", "sweep.toml")) == {"sweep": {"chunk": 5}}
    for bad in (Path("/dev/zero"), tmp_path):
        with pytest.raises(ScenarioError):
            scn.load_toml(bad)
