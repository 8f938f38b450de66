"""Ctrl-C and SIGTERM: a run stops at its next safe point, keeps a valid recording of the run up to there,
says so, and exits 130 (SIGINT) or 143 (SIGTERM); with --json stdout is one JSON object; no temporary file
is left behind.  The in-process test drives the cancel flag the signal handler sets; the subprocess tests
send real signals to the installed command, at events (trident's handler is installed; the run is held at a
progress report by the test-only ``TRIDENT_TEST_HOLD``), never after a guessed delay."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import Hold, assert_failure, invoke
from env_helpers import HANG_GUARD, wait_for


@pytest.fixture
def signal_during_second_chunk(monkeypatch):
    """As if SIGINT arrived while the integrator ran its second 200-cycle chunk."""
    from trident_cli.cli import signals as cli_signals
    from trident_cli.dynamics import _kernels

    real = _kernels.integrate_gait
    calls = {"chunks": 0}

    def fake(xi0, K1s, *args):
        if K1s.shape[0] == 200:
            calls["chunks"] += 1
            if calls["chunks"] == 2:
                cli_signals.state._handle(signal.SIGINT, None)  # what the installed handler does
        return real(xi0, K1s, *args)

    monkeypatch.setattr(_kernels, "integrate_gait", fake)
    monkeypatch.setattr(cli_signals.state, "received", None)
    return calls


def test_ctrl_c_keeps_a_valid_recording(tmp_path, signal_during_second_chunk):
    from rerun.chunk import RrdReader

    out = tmp_path / "cut.rrd"
    # a Case-1 run: the general integrator, chunk by chunk (a Case-2 gait of the paper's robot takes the closed
    # form, which runs all its cycles at once)
    fig5 = Path(__file__).resolve().parents[1] / "scenarios" / "paper_fig5_hinge_convergence.toml"
    r = invoke(["reshape", fig5, "--cycles", "1000", "--out", out, "--json"])
    d = assert_failure(r, 130, "interrupted")
    assert d["cycles"] == 400  # the chunk under way completes; the run stops before the next one
    assert np.array(d["poincare"]).shape == (401, 9)
    assert len(d["schedule"]) == 400
    assert d["recording"] == str(out) and out.stat().st_size > 0
    assert "holds the run up to there" in d["message"] and "Ctrl-C" in d["message"]
    reader = RrdReader(out)  # it reads back: a complete recording, not a half-written one
    assert list(reader.recordings())
    assert not list(tmp_path.glob(".*.tmp"))


def _trident() -> list[str]:
    exe = os.path.join(os.path.dirname(sys.executable), "trident")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "trident_cli"]


def _handles_sigterm(pid: int) -> bool:
    """Whether the process catches SIGTERM yet (Linux: the SigCgt mask of /proc/PID/status)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except OSError:
        pass
    return False


def _start(args: list, hold: Hold, cwd) -> subprocess.Popen:
    return subprocess.Popen(
        _trident() + args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=hold.env()
    )


def _finish(p: subprocess.Popen) -> tuple[int, str, str]:
    out, err = p.communicate(timeout=HANG_GUARD)
    return p.returncode, out, err


def _kill(p: subprocess.Popen) -> None:
    """(after a failed check: a held command would wait for ever)"""
    if p.poll() is None:
        p.kill()
        p.communicate()


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "Ctrl-C"), (signal.SIGTERM, 143, "SIGTERM")])
def test_real_signal_mid_run(tmp_path, sig, code, word):
    """The signal comes while the run is held at its first progress report (one chunk done, the next not
    begun): the run stops at the next safe point, right there, with that chunk's cycles, whatever the
    machine's speed (a cold compile included)."""
    out = tmp_path / "sig.rrd"
    hold = Hold(tmp_path / "hold")
    p = _start(["translate", "--cycles", "1000000", "--out", str(out), "--json"], hold, tmp_path)
    try:
        done, total, stage = hold.wait(p)
        assert 0 < done < total == 1_000_000 and stage is None
        p.send_signal(sig)
        hold.release()
        rc, so, se = _finish(p)
    finally:
        _kill(p)
    assert rc == code, (rc, so[-500:], se[-500:])
    assert "Traceback" not in se
    d = json.loads(so)  # exactly one JSON object
    assert d["status"] == "interrupted" and word in d["message"]
    assert d["cycles"] == done and len(d["poincare"]) == d["cycles"] + 1
    assert d["recording"] == str(out) and out.stat().st_size > 0
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc to see the handler")
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_start_up(tmp_path, sig, code):
    """A signal as soon as trident's code runs, while it still imports its command line: no traceback, one
    JSON object.  (Before that Python itself is starting, and nothing of trident's can answer.)  The run is
    held at its first progress report, so however late the signal comes (a busy machine) it comes before the
    command could end: at worst it interrupts the run, with the same exit code and status."""
    hold = Hold(tmp_path / "hold")
    p = _start(["translate", "--cycles", "1000000", "--no-record", "--json"], hold, tmp_path)
    try:
        wait_for("trident's SIGTERM handler", lambda: _handles_sigterm(p.pid) or p.poll() is not None, poll=0.001)
        p.send_signal(sig)
        hold.release()  # if the signal came so late that the run got to its first report
        rc, so, se = _finish(p)
    finally:
        _kill(p)
    assert rc == code, (rc, so, se)
    assert "Traceback" not in se
    d = json.loads(so)
    assert d["status"] == "interrupted"
