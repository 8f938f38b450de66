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
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trident_cli.cli import app
from trident_cli.scenario import (
    DEFAULT_TRANSLATE,
    ScenarioError,
    default_scenario_path,
    json_schema,
    load_scenario,
    parse_angle,
    parse_scenario,
)

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted((REPO / "scenarios").glob("*.toml"))

#: A minimal runnable body: the paper's explicit gait (so that "nothing to run" is not the error).
GAIT = '[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n'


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
    ["2pi", "pi**2", "__import__('os')", "2^3", "pi pi", "3 4", "", "   ", "(pi", "pi)", "2*", "1/0", "PI",
     "sin(pi)", "1e", "0x10", "1_000", "os.system('true')", "[pi]", "lambda: 1", "pi;1"],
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
    p = write(tmp_path, """\
        [initial]
        shape = ["pi/2", "-2*pi/3", "(1+pi)/2", "1e-3", 0.25, -1]
        pose = [0, 0, "pi/4"]
        [gait]
        K1 = [0, -0.69, 0]
        K2 = [0.49, 0, 0.49]
        """)
    sc = load_scenario(p)
    np.testing.assert_allclose(sc.initial.shape, [math.pi / 2, -2 * math.pi / 3, (1 + math.pi) / 2, 1e-3, 0.25, -1],
                               rtol=1e-15)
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
    assert (sc.robot.body_radius, sc.robot.link_length, sc.robot.wheel_offset, sc.robot.links_per_branch) == (1, 2, 1, 2)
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
        ('[robot]\nlink_lenght = 2\n' + GAIT, "robot.link_lenght", "link_length"),
        ('[robot]\nwheel_ofset = 1\n' + GAIT, "robot.wheel_ofset", "wheel_offset"),
        ('[initial]\nshpae = [0, 0, 0, 0, 0, 0]\n' + GAIT, "initial.shpae", "shape"),
        ('[initial]\nposes = [0, 0, 0]\n' + GAIT, "initial.poses", "pose"),
        (GAIT + 'epsilom = 0.2\n', "gait.epsilom", "epsilon"),
        (GAIT + 'cycle = 3\n', "gait.cycle", "cycles"),
        ('[gait.kappa]\nk13 = 0.3\n', "gait.kappa.k13", "k31"),
        ('[translate]\ndirection = [0.01, 0]\ntolerence = 1e-3\n', "translate.tolerence", "tolerance"),
        ('[translate]\ndirecton = [0.01, 0]\n', "translate.directon", "direction"),
        ('[reshape]\ntarget_shap = [0, 0, 0, 0, 0, 0]\n', "reshape.target_shap", "target_shape"),
        ('[robto]\nlink_length = 2\n' + GAIT, "robto", "robot"),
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
    msg = error_of(write(tmp_path, '[robot]\nwheel_offset = 5\n' + GAIT + 'epsilom = 3\n'))
    assert "gait.epsilom" in msg and "wheel_offset" in msg


# ---------------------------------------------------------------------------------------------
# shapes, ranges, non-finite numbers


@pytest.mark.parametrize(
    "text, field",
    rows(
        ('[initial]\nshape = [0, 0, 0, 0, 0]\n' + GAIT, "initial.shape"),
        ('[initial]\nshape = [0, 0, 0, 0, 0, 0, 0]\n' + GAIT, "initial.shape"),
        ('[robot]\nlinks_per_branch = 1\n' + GAIT, "initial.shape"),  # the default 6 angles need N = 2
        ('[initial]\npose = [0, 0]\n' + GAIT, "initial.pose"),
        ('[initial]\npose = [0, 0, 0, 0]\n' + GAIT, "initial.pose"),
        ('[gait]\nK1 = [0, -0.69]\nK2 = [0.49, 0, 0.49]\n', "gait.K1"),
        ('[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49, 0]\n', "gait.K2"),
        ('[translate]\ndirection = [0.01, 0, 0, 0]\n', "translate.direction"),
        ('[translate]\ngoal = [1]\n', "translate.goal"),
        ('[reshape]\ntarget_shape = [0, 0, 0, 0, 0]\n', "reshape.target_shape"),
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
    ids=["K1_without_K2", "K2_without_K1", "K_and_kappa", "direction_and_goal", "neither_direction_nor_goal", "zero_direction", "translate_with_explicit_K", "translate_with_kappa", "reshape_with_explicit_K", "translate_and_reshape", "mode_reshape_with_translate", "mode_translate_with_reshape", "nothing_to_run", "empty_file", "gait_without_K"],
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
        ('[gait]\nepsilon = 0.2\n[gait]\n', 3),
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
    assert set(cli_schema["properties"]) == {"name", "description", "mode", "robot", "initial", "gait",
                                              "translate", "reshape"}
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
    jsonschema = pytest.importorskip("jsonschema", reason="jsonschema is not installed (optional check)")
    import tomllib

    jsonschema.validate(tomllib.loads(path.read_text()), cli_schema)
