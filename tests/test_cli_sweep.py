"""`trident sweep` and `trident schema --sweep` at the command line (the sweep itself: tests/test_sweep.py)."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
from cli_helpers import assert_failure, invoke, json_of, scenario_file

SMALL = """\
name = "small"
[gait]
epsilon = 0.2
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
mode = "translate"
chunk = 5
[sweep.axes]
"gait.kappa" = { sphere = 12, norm = 0.478 }
"""

JSON_KEYS = {
    "status",
    "message",
    "points",
    "computed",
    "reused",
    "ok",
    "singular",
    "invalid",
    "stable",
    "unfolded_stable",
    "output",
    "recording",
    "workers",
    "scheduler",
    "timing",
}


def test_sweep_command_writes_the_table(tmp_path):
    out = tmp_path / "t.parquet"
    d = json_of(
        invoke(["sweep", scenario_file(tmp_path, SMALL), "--out", out, "--workers", "1", "--no-record", "--json"])
    )
    assert JSON_KEYS <= set(d) and d["status"] == "ok" and d["points"] == 12 == d["computed"]
    assert d["workers"] == 1 and d["scheduler"] == "local" and d["recording"] is None
    assert set(d["timing"]) == {"total_s", "compute_s", "points_per_s"}
    t = pq.read_table(out)
    assert t.num_rows == 12 and t.column("point").to_pylist() == list(range(12))
    assert d["ok"] + d["singular"] + d["invalid"] == 12
    assert not (tmp_path / "t.parquet.parts").exists()


def test_sweep_bad_key_is_bad_input(tmp_path):
    doc = SMALL.replace('"gait.kappa" = { sphere = 12, norm = 0.478 }', '"gait.epsilonn" = [0.1]')
    d = assert_failure(invoke(["sweep", scenario_file(tmp_path, doc), "--json"]), 2, "invalid_input")
    assert "gait.epsilonn" in d["message"] and "Did you mean" in d["message"]


def test_schema_sweep():
    r = invoke(["schema", "--sweep"])
    assert r.exit_code == 0
    s = json.loads(r.stdout)
    assert "sweep" in json.dumps(s)


def test_sweep_after_a_run_that_finished_no_chunk(tmp_path):
    """An interrupted run that finished no chunk leaves an empty parts folder: the next run starts afresh
    instead of asking for --resume or --force."""
    out = tmp_path / "t.parquet"
    (tmp_path / "t.parquet.parts").mkdir()
    d = json_of(
        invoke(["sweep", scenario_file(tmp_path, SMALL), "--out", out, "--workers", "1", "--no-record", "--json"])
    )
    assert d["status"] == "ok" and d["computed"] == 12


def test_a_table_that_is_not_parquet_is_refused_before_a_live_viewer_is_opened(tmp_path, monkeypatch):
    """The .parquet rule is part of the one output check, so `--spawn` with `--out x.csv` starts no viewer (before,
    the viewer was spawned, or a --connect handshake failed, and only then was the table's name refused)."""
    from trident_cli.cli import viewer

    opened: list = []
    monkeypatch.setattr(viewer, "open_live", lambda *a, **k: opened.append(a))
    r = invoke(
        ["sweep", scenario_file(tmp_path, SMALL), "--out", tmp_path / "t.csv", "--workers", "1", "--spawn", "--json"]
    )
    d = assert_failure(r, 2, "invalid_input")
    assert ".parquet" in d["message"] and opened == []
    assert not (tmp_path / "t.csv.parts").exists() and not (tmp_path / "t.csv").exists()
