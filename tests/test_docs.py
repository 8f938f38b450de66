"""The docs as a reader meets them (issue 17): a front page that fits a screen or two and opens with the two
commands `.ci/run` runs, links that lead somewhere, an API page whose every name imports, and a README whose
library snippet and scenario are what the code does.  The numbers the pages print are pinned by
tests/test_doc_numbers.py."""

from __future__ import annotations

import importlib
import math
import re
import subprocess
import tomllib
import unicodedata
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = REPO / "docs"
PAGES = [README, *sorted(DOCS.glob("*.md"))]

#: the awk line of .ci/run that reads the README's first ```bash block, a newcomer's two commands
CI_AWK = "/^```bash/{f++; next} /^```/{if (f == 1) exit} f == 1 && NF && !/^[[:space:]]*#/"


def _blocks(text: str, lang: str) -> list[str]:
    """The fenced code blocks of one language, in order."""
    return re.findall(r"^```" + lang + r"\n(.*?)^```", text, re.S | re.M)


def test_the_front_page_fits_a_screen_or_two():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 170


def test_the_readme_opens_with_the_two_commands_ci_runs():
    """`.ci/run` takes the command lines of the README's first ```bash block and requires exactly two: its own
    awk line finds them, and they are the install-and-run and the install-and-test of a newcomer."""
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    assert CI_AWK in ci
    cmds = subprocess.run(["awk", CI_AWK, str(README)], capture_output=True, text=True, check=True).stdout
    cmds = cmds.splitlines()
    assert len(cmds) == 2, cmds
    assert cmds[0].endswith("pip install . && trident translate")
    assert cmds[1].endswith('pip install -e ".[test]" && python -m pytest -q')
    # the first code block of the page is that one: nothing else to copy comes before it
    text = README.read_text(encoding="utf-8")
    assert re.search(r"^```(\w*)", text, re.M).group(1) == "bash"


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = "".join(c for c in text if c in " -" or unicodedata.category(c)[0] in "LN")
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}


def _links(path: Path) -> list[str]:
    """The Markdown link and image targets of a page, outside code blocks and code spans."""
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    text = re.sub(r"`[^`\n]*`", "", text)
    return re.findall(r"(?<!\\)\]\(([^)\s]+)\)", text)  # an escaped "\]" is no link


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    """Every relative link (and image) of README.md and docs/*.md names an existing file, and an anchor names a
    heading of that file."""
    links = [t for t in _links(page) if not re.match(r"[a-z]+:", t)]
    for target in links:
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        assert dest.is_file(), (page.name, target)
        assert REPO in dest.parents, (page.name, target)
        if anchor:
            assert dest.suffix == ".md" and anchor in _anchors(dest), (page.name, target)


def test_every_page_of_docs_is_linked_from_the_front_page():
    linked = {(REPO / t.partition("#")[0]).resolve() for t in _links(README)}
    for page in DOCS.glob("*.md"):
        assert page.resolve() in linked, page.name


def test_every_test_the_validation_page_names_exists():
    """docs/validation.md names, for each claim, the test that holds it (``tests/test_x.py::test_name``, or
    ``::test_name`` for another test of the same file): each is a test function of that file."""
    text = (DOCS / "validation.md").read_text(encoding="utf-8")
    refs, current = [], None
    for file, name in re.findall(r"`(tests/\w+\.py)?::(\w+)`", text):
        current = file or current
        refs.append((current, name))
    assert len(refs) >= 40
    for file in set(re.findall(r"`(tests/\w+\.py)", text)):
        assert (REPO / file).is_file(), file
    for file, name in refs:
        assert file is not None, name
        assert re.search(rf"^def {name}\(", (REPO / file).read_text(encoding="utf-8"), re.M), (file, name)


def _dotted_names() -> list[str]:
    names = re.findall(r"\btrident_cli(?:\.[A-Za-z_]\w*)+", (DOCS / "api.md").read_text(encoding="utf-8"))
    return sorted(set(names))


def _resolve(dotted: str):
    """The object a dotted name names: the longest importable module prefix, then attributes."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_api_page_names_the_root_api():
    """docs/api.md documents every entry point of the root package that the README and the docs promise."""
    names = set(_dotted_names())
    expected = (
        "Geometry PAPER_GEOMETRY Gait Kappa area_rule lead_in xi_dot singularity_margin explain_singularity "
        "SingularPostureError larc bracket gait_maps GaitMaps analyze_batch MapsUnavailable simulate "
        "simulate_input one_cycle SimulationResult simulate_closed analyze_gait AnalysisReport "
        "first_order_equilibria nearest_stable exact_periodic_orbit procedure2 exact_reshape run_goal "
        "load_scenario run_translate run_reshape run_analyze run_sweep load_sweep write_recording "
        "write_paper_figures"
    ).split()
    missing = [n for n in expected if f"trident_cli.{n}" not in names]
    assert not missing, missing
    for layer in "cli sweep app viz control analysis dynamics maps model core".split():
        assert f"trident_cli.{layer}" in names, layer


@pytest.mark.parametrize("dotted", _dotted_names())
def test_every_name_in_the_api_page_imports(dotted):
    """Every ``trident_cli...`` dotted name in docs/api.md imports (the root API: ``from trident_cli import
    <name>``)."""
    assert _resolve(dotted) is not None


def _numbers(printed: str) -> tuple[np.ndarray, float]:
    """The numbers of a comment such as "[1.027, 0.282, -1.012]" or "9", and half a unit of their last digit."""
    values = re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", printed)
    decimals = max(len(v.split(".")[1]) if "." in v else 0 for v in values)
    return np.array([float(v) for v in values]), 0.5 * 10.0**-decimals


def test_the_readme_library_snippet_runs_and_prints_what_it_says():
    """The README's Python snippet runs as printed, and every line whose comment is a number or a list of numbers
    evaluates to those numbers (to half a unit of the last printed digit)."""
    (code,) = _blocks(README.read_text(encoding="utf-8"), "python")
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    checked = 0
    for line in code.splitlines():
        m = re.match(r"^(\S.*?)\s+#\s*(\[[-\d., e]+\]|-?\d[\d.e-]*)\s*$", line)
        if m:
            want, tol = _numbers(m.group(2))
            got = np.atleast_1d(np.asarray(eval(m.group(1), ns), dtype=float))
            assert got.shape == want.shape and np.all(np.abs(got - want) <= tol + 1e-15), (line, got)
            checked += 1
    assert checked >= 4
    assert ns["run"].status == "ok" and math.isfinite(ns["maps"].margin_min)


def test_the_readme_scenario_is_the_shipped_file_and_valid():
    """The README's TOML block is a shipped scenario (the same keys and values), and it validates."""
    from trident_cli.app.scenario import parse_scenario

    (block,) = _blocks(README.read_text(encoding="utf-8"), "toml")
    data = tomllib.loads(block)
    name = re.search(r"`scenarios/(\w+\.toml)`", README.read_text(encoding="utf-8")).group(1)
    assert data == tomllib.loads((REPO / "scenarios" / name).read_text(encoding="utf-8"))
    assert parse_scenario(data).translate.goal == [1.0, -0.6, 0.0]
