"""The house's rules that a reader relies on (issue 17): functions short enough to read at once, and the
presentation kept at the edges: only the viz layer talks to Rerun, only the cli layer to the terminal.

(The layers themselves are checked by import-linter's contracts in pyproject.toml, which `.ci/run` runs; the test
below runs the same contracts when import-linter is installed, as it is with the ``lint`` extra.)
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "trident_cli"
MAX_FUNCTION_LINES = 80


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(encoding="utf-8"))


def _imported(tree: ast.AST):
    for node in ast.walk(tree):  # lazy imports inside functions count as much as top-level ones
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_every_function_fits_a_screen():
    long = [
        f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for path, tree in _modules()
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, "functions over 80 lines:\n" + "\n".join(long)


@pytest.mark.parametrize(
    "library, layer",
    [("rerun", "viz"), ("typer", "cli"), ("rich", "cli"), ("click", "cli")],
)
def test_only_one_layer_talks_to(library, layer):
    talkers = sorted(
        str(path.relative_to(PACKAGE))
        for path, tree in _modules()
        if any(m == library or m.startswith(library + ".") for m in _imported(tree))
        and path.relative_to(PACKAGE).parts[0] != layer
    )
    assert not talkers, f"{library} is imported outside trident_cli/{layer}/: {talkers}"


def test_the_layers_contract_holds():
    lint = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if lint is None:
        pytest.skip("import-linter is not installed (it comes with the lint extra; .ci/run installs and runs it)")
    r = subprocess.run([lint], capture_output=True, text=True, cwd=PACKAGE.parent)
    assert r.returncode == 0, r.stdout + r.stderr
