"""Helpers shared by the command-line tests: run the app in process and check what it prints."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
from pathlib import Path

from env_helpers import wait_for
from typer.testing import CliRunner

from trident_cli.cli import app
from trident_cli.cli.progress import TEST_HOLD_ENV


def _no_nan(token: str):
    raise AssertionError(f"non-standard JSON constant {token} on stdout")


def invoke(args: list):
    """Run the app in process; a Python exception escaping the command is a failure in itself."""
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_clean(result) -> None:
    """No traceback and no exception escaping the command (CliRunner catches them, so look)."""
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"uncaught {type(result.exception).__name__}: {result.exception}"
    )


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


class Hold:
    """The test's side of trident's test-only hold (``TRIDENT_TEST_HOLD``, trident_cli/cli.py ``_TestHold``).

    A command started with :meth:`env` stops at each of its progress reports (a safe point: between two
    chunks, cycles or planning iterations) until the test releases it, so that the test acts while the run
    is provably under way, whatever the machine's speed or load:

        hold = Hold(tmp_path / "hold")
        proc = subprocess.Popen([...], env=hold.env())
        done, total, stage = hold.wait(proc)   # held at its first progress report
        proc.send_signal(signal.SIGINT)       # ... or look at a viewer, close it, ...
        hold.release()                         # it runs on, without holding again
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.n = 0  #: the progress report the command is held at (or, after release, was held at last)

    def env(self, base: dict | None = None) -> dict:
        return dict(os.environ if base is None else base, **{TEST_HOLD_ENV: str(self.folder)})

    def wait(self, proc: subprocess.Popen) -> tuple[int, int, str | None]:
        """Wait until the command is held at its next progress report: (done, total, stage) of that report.
        Fails if the command ends first."""
        self.n += 1
        held = self.folder / f"held-{self.n}"
        wait_for(f"progress report {self.n} of {proc.args}", lambda: held.exists() or proc.poll() is not None)
        assert held.exists(), f"the command ended (exit {proc.poll()}) before its progress report {self.n}"
        done, total, *stage = held.read_text().split(maxsplit=2)
        return int(done), int(total), (stage[0].strip() if stage else None)

    def until(self, proc: subprocess.Popen, wanted) -> tuple[int, int, str | None]:
        """Hold at one report after the other until ``wanted(done, total, stage)``; that report's values (the
        command stays held there)."""
        report = self.wait(proc)
        while not wanted(*report):
            self.release(again=True)
            report = self.wait(proc)
        return report

    def release(self, again: bool = False) -> None:
        """Let the command go on from the report it is held at (or will be: a release may come first);
        ``again``: hold it at the next report too."""
        n = max(self.n, 1)
        tmp = self.folder / f".go-{n}.tmp"
        tmp.write_text("hold\n" if again else "go\n")
        os.replace(tmp, self.folder / f"go-{n}")
