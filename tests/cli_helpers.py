"""Helpers shared by the command-line tests: run the app in process and check what it prints."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

from typer.testing import CliRunner

from trident_cli.cli import app


def _no_nan(token: str):
    raise AssertionError(f"non-standard JSON constant {token} on stdout")


def invoke(args: list):
    """Run the app in process; a Python exception escaping the command is a failure in itself."""
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_clean(result) -> None:
    """No traceback and no exception escaping the command (CliRunner catches them, so look)."""
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        f"uncaught {type(result.exception).__name__}: {result.exception}"


def json_of(result) -> dict:
    """stdout as exactly one strict JSON object (no NaN/Infinity)."""
    assert_clean(result)
    out = result.stdout.strip()
    assert out, f"no JSON on stdout; stderr: {result.stderr}"
    assert len(out.splitlines()) == 1, "stdout must hold one JSON object and nothing else"
    obj = json.loads(out, parse_constant=_no_nan)
    assert isinstance(obj, dict)
    return obj


def assert_failure(result, code: int, status: str, json_mode: bool = True) -> dict | None:
    """Exit ``code``, one clear message on stderr (not an internal error), and with --json the status on stdout."""
    assert_clean(result)
    assert result.exit_code == code, (result.exit_code, result.stdout[-2000:], result.stderr)
    err = result.stderr.strip()
    assert err.startswith("trident: "), err
    assert len(err.splitlines()) == 1, f"one paragraph on stderr: {err!r}"
    assert "internal error" not in err
    if not json_mode:
        return None
    d = json_of(result)
    assert d["status"] == status, d["status"]
    assert isinstance(d["message"], str) and d["message"]
    assert d["message"] in err
    return d


def scenario_file(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


#: --out paths that cannot be written, as templates (FILE: an existing file, DIR: an existing directory).
UNWRITABLE_OUT = ["/proc/nonexistent/x.rrd", "/proc/x.rrd", "FILE/x.rrd", "FILE/deeper/x.rrd", "DIR"]
UNWRITABLE_OUT_IDS = ["proc_missing_dir", "proc_root", "parent_is_a_file", "ancestor_is_a_file", "out_is_a_directory"]


def unwritable_out(tmp_path: Path, template: str) -> str:
    """Make the file and directory that a template of :data:`UNWRITABLE_OUT` refers to; return the path."""
    (tmp_path / "FILE").write_text("not a folder")
    (tmp_path / "DIR").mkdir()
    return template.replace("FILE", str(tmp_path / "FILE")).replace("DIR", str(tmp_path / "DIR"))
