"""`trident figures` and `--figure`: the command line around trident_cli.viz.figures (the drawing itself is tested
in tests/test_figures.py)."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib", reason='matplotlib is not installed: pip install ".[figures]"')

from cli_helpers import assert_failure, invoke, json_of  # noqa: E402


def test_figures_writes_the_asked_ones(tmp_path):
    d = json_of(invoke(["figures", "--only", "fig5", "--format", "svg", "--out-dir", tmp_path, "--json"]))
    assert d["status"] == "ok" and d["figures"] == [str(tmp_path / "fig5.svg")]
    assert (tmp_path / "fig5.svg").read_text().lstrip().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig5.svg"]


@pytest.mark.parametrize(
    "args, word", [(["--format", "bmp"], "--format"), (["--only", "fig9"], "--only"), (["--only", ","], "--only")]
)
def test_figures_bad_options(tmp_path, args, word):
    d = assert_failure(invoke(["figures", "--out-dir", tmp_path, "--json"] + args), 2, "invalid_input")
    assert word in d["message"]
    assert list(tmp_path.iterdir()) == []


def test_translate_figure_option(tmp_path):
    out = tmp_path / "run.png"
    d = json_of(invoke(["translate", "--cycles", "3", "--no-record", "--figure", out, "--json"]))
    assert d["status"] == "ok" and out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figure_option_needs_a_known_format(tmp_path):
    d = assert_failure(
        invoke(["reshape", "--cycles", "2", "--no-record", "--figure", tmp_path / "x.gif", "--json"]),
        2,
        "invalid_input",
    )
    assert "--figure" in d["message"] and d.get("cycles") is None  # refused before anything ran
