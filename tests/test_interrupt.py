"""Ctrl-C during a run: the command stops between chunks, keeps a valid recording of the run up to
there, says so, and exits 130."""

from __future__ import annotations

import numpy as np
import pytest

from cli_helpers import assert_failure, invoke


@pytest.fixture
def interrupt_second_chunk(monkeypatch):
    """Make the integrator raise KeyboardInterrupt on its second 200-cycle chunk (as a Ctrl-C would)."""
    from trident_cli import _kernels

    real = _kernels.integrate_gait
    calls = {"chunks": 0}

    def fake(xi0, K1s, *args):
        if K1s.shape[0] == 200:
            calls["chunks"] += 1
            if calls["chunks"] == 2:
                raise KeyboardInterrupt
        return real(xi0, K1s, *args)

    monkeypatch.setattr(_kernels, "integrate_gait", fake)
    return calls


def test_ctrl_c_keeps_a_valid_recording(tmp_path, interrupt_second_chunk):
    from rerun.chunk import RrdReader

    out = tmp_path / "cut.rrd"
    r = invoke(["translate", "--cycles", "1000", "--out", out, "--json"])
    d = assert_failure(r, 130, "interrupted")
    assert d["cycles"] == 200  # the first chunk completed, the second was interrupted
    assert np.array(d["poincare"]).shape == (201, 9)
    assert len(d["schedule"]) == 200
    assert d["recording"] == str(out) and out.stat().st_size > 0
    assert "holds the run up to there" in d["message"]
    # the file reads back: it is a complete recording, not a half-written one
    reader = RrdReader(out)
    assert list(reader.recordings())
    assert not list(tmp_path.glob(".*.tmp"))
