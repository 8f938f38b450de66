"""Hostile outputs, stdout and environments (issue 16): every output through one check, before the run.

The classes, each with several members:

* an output that is the same file as an input or as another output (a path, ``./`` spelling, a symlink, a
  symlink chain, a hard link), for ``translate --out``/``--figure`` and the sweep's table and atlas;
* a FIFO, a socket, a device or a directory where a regular file is wanted, for every output, including a
  later figure of ``trident figures``;
* a name that is not UTF-8, a name one byte too long for its temporary name (and one that just fits), a
  folder that cannot be made or that takes no file (a read-only tmpfs, ``/proc``);
* a full disk (a 64 KiB tmpfs) under ``figures`` and ``--figure``: exit 2, nothing half-written, old
  files and the recording kept;
* stdout that fails (``/dev/full``), is closed, loses its reader, or is not UTF-8 (real processes);
* environment variables a command uses, refused by name; the same variables ignored by commands that do
  not use them;
* a property test (hypothesis, derandomized) over random outputs and environments.

The promises: exit 0, 1, 2 or 3 (141 only for a closed pipe); with ``--json`` exactly one JSON object on stdout;
no traceback; no input file changed; a refused output left as it was.  The truths they are checked against
are independent of trident: the file system's own NAME_MAX (``os.pathconf``), ``os.stat`` of each node
before and after, the bytes of each input.  The full-disk and read-only tests mount a small tmpfs, which needs
root: without it they are skipped, and say so.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import dask.config  # noqa: F401 - Dask reads DASK_* once, at its first import: here, before a test sets any
import distributed  # noqa: F401
import pytest
from cli_helpers import assert_failure, invoke, json_of
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st

GAIT = "[gait]\nK1 = [0, -0.69, 0]\nK2 = [0.49, 0, 0.49]\n"
SCEN = 'name = "o"\n' + GAIT
SWEEP = textwrap.dedent("""\
    name = "small"
    [gait]
    epsilon = 0.2
    kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
    [sweep]
    mode = "translate"
    chunk = 5
    [sweep.axes]
    "gait.kappa" = { sphere = 12, norm = 0.478 }
    """)
#: Bytes the temporary name adds: "." + name + "." + 32 hex + ".tmp" (trident_cli.app.outputs.TMP_EXTRA, counted
#: here again from the pattern the writers use).
TMP_EXTRA = len(".") + len(".") + 32 + len(".tmp")
ALLOWED_EXIT = {0, 1, 2, 3}


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _snapshot(*paths: Path) -> dict:
    """What each node is, before a run: its kind, inode and (for a file) its bytes."""
    out = {}
    for p in paths:
        st_ = os.lstat(p)
        out[p] = (stat.S_IFMT(st_.st_mode), st_.st_ino, p.read_bytes() if stat.S_ISREG(st_.st_mode) else None)
    return out


def _unchanged(snap: dict) -> None:
    for p, before in snap.items():
        st_ = os.lstat(p)
        now = (stat.S_IFMT(st_.st_mode), st_.st_ino, p.read_bytes() if stat.S_ISREG(st_.st_mode) else None)
        assert now == before, f"{p} changed"


def _refused_before_the_run(r, *words: str) -> dict:
    d = assert_failure(r, 2, "invalid_input")
    assert "poincare" not in d and "computed" not in d, "refused only after the run"
    for w in words:
        assert w in d["message"], d["message"]
    return d


@contextlib.contextmanager
def tmpfs(path: Path, size: str = "64k", ro: bool = False):
    """A real, small file system at ``path`` (a tmpfs: needs root); skip the test, saying so, without it."""
    path.mkdir(exist_ok=True)
    opts = f"size={size}" + (",ro" if ro else "")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode}); mounting needs root")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


# ---------------------------------------------------------------------------------------------
# an output that is an input, or another output


def _alias(tmp_path: Path, target: Path, how: str) -> Path:
    """Another name for ``target``: the path itself, ./-spelt, a symlink, a chain of two, a hard link."""
    if how == "same":
        return target
    if how == "dotted":
        return Path(os.path.relpath(target.parent, Path.cwd())) / "." / target.name
    p = tmp_path / f"alias-{how}{target.suffix or '.x'}"
    if how == "symlink":
        p.symlink_to(target)
    elif how == "chain":
        mid = tmp_path / "mid.lnk"
        mid.symlink_to(target)
        p.symlink_to(mid)
    else:  # hard link
        os.link(target, p)
    return p


ALIASES = ["same", "dotted", "symlink", "chain", "hardlink"]


@pytest.mark.parametrize("how", ALIASES)
def test_out_onto_the_scenario_is_refused(tmp_path, how):
    scen = _write(tmp_path / "scen.toml", SCEN)
    snap = _snapshot(scen)
    r = invoke(["translate", scen, "--out", _alias(tmp_path, scen, how), "--cycles", "1", "--json"])
    _refused_before_the_run(r, "--out", "same file as the scenario file")
    _unchanged(snap)


@pytest.mark.parametrize("how", ["same", "symlink", "hardlink"])
def test_figure_onto_the_scenario_is_refused(tmp_path, how):
    scen = _write(tmp_path / "scen.png", SCEN)  # a scenario may have any name
    snap = _snapshot(scen)
    r = invoke(["translate", scen, "--no-record", "--figure", _alias(tmp_path, scen, how), "--cycles", "1", "--json"])
    _refused_before_the_run(r, "--figure", "same file as the scenario file")
    _unchanged(snap)


@pytest.mark.parametrize("how", ["same", "symlink", "dangling_symlink", "hardlink"])
def test_figure_onto_the_recording_is_refused(tmp_path, how):
    scen = _write(tmp_path / "scen.toml", SCEN)
    out = tmp_path / "x.png"
    if how == "dangling_symlink":  # the recording does not exist yet: the link points to where it will be
        fig = tmp_path / "f.png"
        fig.symlink_to(out)
    else:
        if how == "hardlink":
            out.write_bytes(b"old")
        fig = _alias(tmp_path, out, how) if how != "same" else out
    r = invoke(["translate", scen, "--out", out, "--figure", fig, "--cycles", "1", "--json"])
    _refused_before_the_run(r, "same file as --out")
    assert not out.exists() or out.read_bytes() == b"old"


def test_a_refused_output_leaves_no_folder_made_for_another(tmp_path):
    scen = _write(tmp_path / "scen.png", SCEN)
    r = invoke(
        ["translate", scen, "--out", tmp_path / "new" / "deeper" / "x.rrd", "--figure", scen, "--cycles", "1", "--json"]
    )
    _refused_before_the_run(r, "--figure")
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("which", ["table", "atlas", "atlas_symlink"])
def test_sweep_outputs_onto_the_sweep_file_are_refused(tmp_path, which):
    if which == "table":
        sweep = _write(tmp_path / "t.parquet", SWEEP)
        out = sweep
    elif which == "atlas":  # the atlas is <out>.rrd: here, the sweep file
        sweep = _write(tmp_path / "t.rrd", SWEEP)
        out = tmp_path / "t.parquet"
    else:
        sweep = _write(tmp_path / "sweep.toml", SWEEP)
        (tmp_path / "t.rrd").symlink_to(sweep)
        out = tmp_path / "t.parquet"
    snap = _snapshot(sweep)
    r = invoke(["sweep", sweep, "--out", out, "--workers", "1", "--json"])
    _refused_before_the_run(r, "same file as the sweep file")
    _unchanged(snap)
    assert not Path(str(out) + ".parts").exists(), "nothing may be prepared for a refused sweep"


# ---------------------------------------------------------------------------------------------
# a FIFO, socket, device or directory where a regular file is wanted


def _make_node(p: Path, kind: str) -> None:
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "directory":
        p.mkdir()
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(p))
        s.close()
    else:
        try:
            os.mknod(p, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a copy of /dev/null, never the real one
        except PermissionError:
            pytest.skip("creating a device file needs root")


NODES = ["fifo", "directory", "socket", "device"]
#: (target, command line given the node's path): every output of every command.
TARGETS = {
    "translate_out": lambda d, n: ["translate", d / "scen.toml", "--out", n, "--cycles", "1"],
    "reshape_figure": lambda d, n: ["reshape", d / "scen.toml", "--no-record", "--figure", n, "--cycles", "1"],
    "sweep_table": lambda d, n: ["sweep", d / "sweep.toml", "--out", n, "--workers", "1"],
    "sweep_atlas": lambda d, n: ["sweep", d / "sweep.toml", "--out", n.with_suffix(".parquet"), "--workers", "1"],
    "figures_later_target": lambda d, n: ["figures", "--out-dir", n.parent, "--only", "fig3,fig4"],
}
NODE_NAME = {
    "translate_out": "n.rrd",
    "reshape_figure": "n.png",
    "sweep_table": "n.parquet",
    "sweep_atlas": "n.rrd",
    "figures_later_target": "fig4.png",
}


@pytest.mark.parametrize("kind", NODES)
@pytest.mark.parametrize("target", sorted(TARGETS))
def test_non_regular_outputs_are_refused_and_kept(tmp_path, target, kind):
    _write(tmp_path / "scen.toml", SCEN)
    _write(tmp_path / "sweep.toml", SWEEP)
    d = tmp_path / "figs" if target == "figures_later_target" else tmp_path
    d.mkdir(exist_ok=True)
    node = d / NODE_NAME[target]
    _make_node(node, kind)
    snap = _snapshot(node)
    r = invoke([*TARGETS[target](tmp_path, node), "--json"])
    _refused_before_the_run(r, str(node.name))
    _unchanged(snap)
    if target == "figures_later_target":
        assert not (d / "fig3.png").exists(), "fig3 was written before fig4's path was checked"


@pytest.mark.parametrize("kind", ["fifo", "directory"])
@pytest.mark.parametrize("which", ["table", "atlas"])
def test_the_library_sweep_takes_the_same_route(tmp_path, kind, which):
    """trident_cli.sweep.run_sweep, called as a library, checks its outputs by the same route (ScenarioError)."""
    from trident_cli.app.scenario import ScenarioError
    from trident_cli.sweep import run_sweep

    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    node = tmp_path / ("t.parquet" if which == "table" else "t.rrd")
    _make_node(node, kind)
    snap = _snapshot(node)
    with pytest.raises(ScenarioError, match="t.parquet|t.rrd"):
        run_sweep(sweep, out=tmp_path / "t.parquet", workers=1)
    _unchanged(snap)
    assert not (tmp_path / "t.parquet.parts").exists()


# ---------------------------------------------------------------------------------------------
# names and folders


BAD = os.fsdecode(b"bad\xff\xfe")


@pytest.mark.parametrize("target", ["translate_out", "figure", "sweep_table", "figures_out_dir"])
def test_names_that_are_not_utf8_are_refused(tmp_path, target):
    scen = _write(tmp_path / "scen.toml", SCEN)
    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    args = {
        "translate_out": ["translate", scen, "--out", tmp_path / f"{BAD}.rrd", "--cycles", "1"],
        "figure": ["translate", scen, "--no-record", "--figure", tmp_path / f"{BAD}.png", "--cycles", "1"],
        "sweep_table": ["sweep", sweep, "--out", tmp_path / f"{BAD}.parquet", "--workers", "1"],
        "figures_out_dir": ["figures", "--out-dir", tmp_path / BAD, "--only", "fig5"],
    }[target]
    r = invoke([*args, "--json"])
    d = _refused_before_the_run(r, "UTF-8")
    assert "\\xff" in d["message"], "the bad bytes are shown, escaped"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scen.toml", "sweep.toml"], "nothing was made"


def test_control_characters_in_a_refused_name_are_escaped(tmp_path):
    """A name with a newline and an ESC sequence: the message stays one line and does not drive the terminal."""
    scen = _write(tmp_path / "in.toml", SCEN)
    node = tmp_path / "a\nb\x1b[31m.rrd"
    node.mkdir()
    d = _refused_before_the_run(invoke(["translate", scen, "--out", node, "--cycles", "1", "--json"]), "is a directory")
    assert "\x1b" not in d["message"] and "\\x1b[31m" in d["message"] and "\\x0a" in d["message"]


def _name_max(folder: Path) -> int:
    return os.pathconf(folder, "PC_NAME_MAX")


@pytest.mark.parametrize("command", ["translate", "sweep"])
def test_a_name_one_byte_too_long_for_its_temporary_name_is_refused_before_the_run(tmp_path, command):
    limit = _name_max(tmp_path) - TMP_EXTRA  # the longest name whose temporary name still fits
    suffix = ".rrd" if command == "translate" else ".parquet"
    out = tmp_path / ("n" * (limit + 1 - len(suffix)) + suffix)
    src = _write(tmp_path / "in.toml", SCEN if command == "translate" else SWEEP)
    extra = ["--cycles", "1"] if command == "translate" else ["--workers", "1"]
    r = invoke([command, src, "--out", out, *extra, "--json"])
    _refused_before_the_run(r, "temporary name", str(limit))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.toml"], "a parts folder or a file was made"


def test_a_name_that_just_fits_is_written(tmp_path):
    limit = _name_max(tmp_path) - TMP_EXTRA
    out = tmp_path / ("n" * (limit - 4) + ".rrd")
    scen = _write(tmp_path / "in.toml", SCEN)
    d = json_of(invoke(["translate", scen, "--out", out, "--cycles", "1", "--json"]))
    assert d["status"] == "ok" and out.read_bytes()[:4] == b"RRF2"


@pytest.mark.parametrize("path", ["/proc/self/status", "/proc/x.rrd", "/proc/nonexistent/x.rrd", "/dev/null"])
def test_outputs_the_system_refuses_say_why(tmp_path, path):
    scen = _write(tmp_path / "in.toml", SCEN)
    d = _refused_before_the_run(invoke(["translate", scen, "--out", path, "--cycles", "1", "--json"]), "--out", path)
    if Path(path).parent.exists():  # an existing folder: never "No such file or directory"
        assert "No such file or directory" not in d["message"], d["message"]
        assert "cannot be" in d["message"] or "not a regular file" in d["message"]


def test_a_read_only_folder_is_refused_before_the_run(tmp_path):
    scen = _write(tmp_path / "in.toml", SCEN)
    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    with tmpfs(tmp_path / "ro", ro=True) as ro:
        for args in (
            ["translate", scen, "--out", ro / "x.rrd", "--cycles", "1"],
            ["translate", scen, "--no-record", "--figure", ro / "x.svg", "--cycles", "1"],
            ["sweep", sweep, "--out", ro / "t.parquet", "--workers", "1"],
            ["figures", "--out-dir", ro, "--only", "fig5"],
        ):
            _refused_before_the_run(invoke([*args, "--json"]), "Read-only file system")
        assert os.listdir(ro) == []


def test_figures_out_dir_that_is_a_file(tmp_path):
    f = _write(tmp_path / "figs", "a file")
    snap = _snapshot(f)
    _refused_before_the_run(invoke(["figures", "--out-dir", f, "--only", "fig5", "--json"]), "--out-dir")
    _unchanged(snap)


# ---------------------------------------------------------------------------------------------
# a full disk under the figures


def test_figures_on_a_full_disk_leave_nothing_half_written(tmp_path):
    with tmpfs(tmp_path / "small") as small:
        r = invoke(["figures", "--out-dir", small, "--only", "fig3", "--json"])
        d = assert_failure(r, 2, "invalid_input")
        assert "No space left on device" in d["message"] and d["figures"] == []
        assert os.listdir(small) == [], "a temporary or partial figure was left behind"


def test_figure_on_a_full_disk_keeps_the_recording_and_the_old_figure(tmp_path):
    scen = _write(tmp_path / "in.toml", SCEN)
    rec = tmp_path / "run.rrd"
    with tmpfs(tmp_path / "small") as small:
        old = small / "f.png"
        old.write_bytes(b"the old figure")
        r = invoke(["translate", scen, "--out", rec, "--figure", old, "--cycles", "1", "--json"])
        d = assert_failure(r, 2, "invalid_input")
        assert "No space left on device" in d["message"] and str(rec) in d["message"]
        assert d["recording"] == str(rec) and rec.read_bytes()[:4] == b"RRF2", "the recording was lost"
        assert old.read_bytes() == b"the old figure" and os.listdir(small) == ["f.png"]


# ---------------------------------------------------------------------------------------------
# stdout (real processes: the console script's own streams)

_MAIN = "import sys; from trident_cli.cli.commands import main; sys.argv[0] = 'trident'; main()"


def _trident(args, cwd, env=None, **kw) -> subprocess.CompletedProcess:
    """A real process of the console script; ``env``: variables to set (None: to unset)."""
    e = {k: v for k, v in os.environ.items() if k not in (env or {})}
    e.update({k: v for k, v in (env or {}).items() if v is not None})
    return subprocess.run(
        [sys.executable, "-c", _MAIN, *map(str, args)], cwd=cwd, env=e, check=False, timeout=600, **kw
    )


@pytest.mark.parametrize("json_mode", [False, True], ids=["text", "json"])
def test_stdout_on_a_full_device_is_exit_2_and_keeps_the_recording(tmp_path, json_mode):
    scen = _write(tmp_path / "in.toml", SCEN)
    rec = tmp_path / "run.rrd"
    with open("/dev/full", "w") as full:
        p = _trident(
            ["translate", scen, "--out", rec, "--cycles", "1"] + (["--json"] if json_mode else []),
            tmp_path,
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
        )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trident: ") and "Traceback" not in p.stderr, p.stderr
    assert "No space left on device" in lines[0] and str(rec) in lines[0]
    assert rec.read_bytes()[:4] == b"RRF2", "the recording written before printing was lost"


@pytest.mark.parametrize("json_mode", [False, True], ids=["text", "json"])
@pytest.mark.parametrize("command", ["analyze", "translate"])
def test_a_reader_that_left_ends_quietly_with_141(tmp_path, command, json_mode):
    """The reader closes the pipe before trident prints (the deterministic form of `| head -1`: whatever fits in
    the pipe before the reader leaves was delivered, and then exit 0 is the truth)."""
    scen = _write(tmp_path / "in.toml", SCEN)
    rec = tmp_path / "run.rrd"
    args = [command, scen] + (["--out", rec, "--cycles", "1"] if command == "translate" else [])
    p = subprocess.Popen(
        [sys.executable, "-c", _MAIN, *map(str, args)] + (["--json"] if json_mode else []),
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.close()  # the reader left
    err = p.stderr.read().decode()
    code = p.wait(timeout=600)
    assert code == 141, (code, err)  # 128 + SIGPIPE; never 1 ("not reached") nor 70 ("a bug")
    assert err == "", err
    if command == "translate":
        assert rec.read_bytes()[:4] == b"RRF2", "the recording written before printing was lost"


@pytest.mark.parametrize("command", ["translate", "sweep"])
def test_an_output_that_is_stdout_is_refused(tmp_path, command):
    """`trident translate --out x.rrd > x.rrd`: the recording would replace the report (or the report the
    recording)."""
    src = _write(tmp_path / "in.toml", SCEN if command == "translate" else SWEEP)
    out = tmp_path / ("x.rrd" if command == "translate" else "t.parquet")
    extra = ["--cycles", "1"] if command == "translate" else ["--workers", "1"]
    with open(out, "w") as f:
        p = _trident([command, src, "--out", out, *extra], tmp_path, stdout=f, stderr=subprocess.PIPE, text=True)
    assert p.returncode == 2 and "stdout is sent to" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert out.read_bytes() == b"", "the file was written over"


def test_a_closed_stdout_is_refused_before_the_run(tmp_path):
    scen = _write(tmp_path / "in.toml", SCEN)
    rec = tmp_path / "run.rrd"
    p = subprocess.run(
        [
            "sh",
            "-c",
            'exec "$0" -c "$1" translate "$2" --out "$3" --cycles 1 >&-',
            sys.executable,
            _MAIN,
            str(scen),
            str(rec),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 2 and "stdout is closed" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not rec.exists(), "a run with nowhere to report was started"


ENCODINGS = {
    "ascii": {"PYTHONIOENCODING": "ascii"},
    "latin1": {"PYTHONIOENCODING": "latin-1"},
    "c_locale": {"LANG": "C", "LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0", "PYTHONIOENCODING": None},
}


@pytest.mark.parametrize("enc", sorted(ENCODINGS))
@pytest.mark.parametrize("command", [["analyze"], ["translate", "--no-record", "--cycles", "1"]])
def test_stdout_that_is_not_utf8_just_works(tmp_path, command, enc):
    p = _trident(command, tmp_path, env=ENCODINGS[enc], capture_output=True)
    assert p.returncode == 0, p.stderr.decode(errors="replace")
    assert b"Traceback" not in p.stderr
    text = p.stdout.decode("latin-1" if enc == "latin1" else "ascii")  # raises if the encoding was not kept
    assert "kappa" in text
    if command[0] == "translate":
        assert "predicted Dw per cycle" in text or "predicted Δw per cycle" in text


def test_json_on_an_ascii_stdout_is_one_object(tmp_path):
    p = _trident(["analyze", "--json"], tmp_path, env={"PYTHONIOENCODING": "ascii"}, capture_output=True)
    assert p.returncode == 0 and json.loads(p.stdout)["status"] == "ok"


def test_transliteration_of_what_ascii_cannot_take():
    """The stand-ins: a table for trident's symbols, NFKD for accents and superscripts, escapes otherwise."""
    import trident_cli.cli.streams as s

    assert "Δκ é² φ—😀".encode("ascii", s.ERRORS) == b"Dkappa e2 phi--\\U0001f600"
    assert "ω≤π".encode("latin-1", s.ERRORS) == b"omega<=pi"


# ---------------------------------------------------------------------------------------------
# the environment


#: (variable, value, command): each must be refused by name, exit 2, before anything runs.
BAD_ENV = [
    ("NUMBA_NUM_THREADS", "0", "translate"),
    ("NUMBA_NUM_THREADS", "-3", "analyze"),
    ("NUMBA_NUM_THREADS", "banana", "reshape"),
    ("NUMBA_NUM_THREADS", "", "sweep"),
    ("NUMBA_THREADING_LAYER", "banana", "analyze"),
    ("NUMBA_CACHE_DIR", "FILE", "translate"),
    ("NUMBA_CACHE_DIR", "/proc/nope", "analyze"),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "banana", "sweep"),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__SPILL", "2", "sweep"),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__PAUSE", "True", "sweep"),
    ("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "banana", "sweep"),
    ("DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES", "many", "sweep"),
    ("DASK_DISTRIBUTED__WORKER", "banana", "sweep"),
    ("DASK_TEMPORARY_DIRECTORY", "FILE", "sweep"),
    ("DASK_TEMPORARY_DIRECTORY", "/proc/nope", "sweep"),
    ("TMPDIR", "MISSING", "sweep"),
    ("TMPDIR", "FILE", "figures"),
    ("MPLBACKEND", "banana", "figures"),
    ("MPLBACKEND", "banana", "translate_figure"),
    ("RERUN", "off", "translate_record"),
    ("RERUN", "FALSE", "translate_record"),
    ("RERUN", "0", "sweep_atlas"),
]


def _command(tmp_path: Path, command: str) -> list:
    scen = _write(tmp_path / "in.toml", SCEN)
    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    return {
        "translate": ["translate", scen, "--no-record", "--cycles", "1"],
        "reshape": ["reshape", scen, "--no-record", "--cycles", "1"],
        "analyze": ["analyze", scen],
        "sweep": ["sweep", sweep, "--out", tmp_path / "t.parquet", "--workers", "1", "--no-record"],
        "figures": ["figures", "--out-dir", tmp_path / "figs", "--only", "fig5"],
        "translate_figure": ["translate", scen, "--no-record", "--cycles", "1", "--figure", tmp_path / "f.png"],
        "translate_record": ["translate", scen, "--out", tmp_path / "r.rrd", "--cycles", "1"],
        "sweep_atlas": ["sweep", sweep, "--out", tmp_path / "t.parquet", "--workers", "1"],
        "version": ["version"],
    }[command]


def _env_value(tmp_path: Path, value: str) -> str:
    if value == "FILE":
        return str(_write(tmp_path / "a-file", "x"))
    return str(tmp_path / "missing") if value == "MISSING" else value


@pytest.mark.parametrize("name, value, command", BAD_ENV, ids=[f"{n}={v or 'empty'}-{c}" for n, v, c in BAD_ENV])
def test_bad_environment_variables_are_refused_by_name(tmp_path, monkeypatch, name, value, command):
    monkeypatch.setenv(name, _env_value(tmp_path, value))
    args = _command(tmp_path, command)
    _refused_before_the_run(invoke([*args, "--json"]), name)
    assert not (tmp_path / "t.parquet.parts").exists() and not (tmp_path / "figs").exists()


def test_a_read_only_dask_temporary_directory_is_refused(tmp_path, monkeypatch):
    with tmpfs(tmp_path / "ro", ro=True) as ro:
        monkeypatch.setenv("DASK_TEMPORARY_DIRECTORY", str(ro))
        _refused_before_the_run(
            invoke([*_command(tmp_path, "sweep"), "--json"]), "DASK_TEMPORARY_DIRECTORY", "Read-only file system"
        )


@pytest.mark.parametrize(
    "name, value, command",
    [
        ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "banana", "translate"),
        ("MPLBACKEND", "banana", "analyze"),
        ("TMPDIR", "MISSING", "translate"),
        ("NUMBA_NUM_THREADS", "0", "version"),
        ("RERUN", "off", "translate"),
    ],
)
def test_variables_a_command_does_not_use_are_not_its_business(tmp_path, monkeypatch, name, value, command):
    monkeypatch.setenv(name, _env_value(tmp_path, value))
    r = invoke(_command(tmp_path, command) + (["--json"] if command != "version" else []))
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize(
    "name, value",
    [
        ("DASK_DISTRIBUTED__WORKER__MEMORY__MAX_SPILL", "8GB"),
        ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "False"),
        ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "0.5"),
        ("DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL", "10 minutes"),
        ("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "60"),
        ("DASK_SOMETHING_DASK_DOES_NOT_KNOW", "x"),
        ("NUMBA_NUM_THREADS", "2"),
        ("NUMBA_THREADING_LAYER", "workqueue"),
        ("TMPDIR", "DIR"),
        ("MPLBACKEND", "svg"),
        ("TMPDIR", ""),  # empty is unset, to Python (tempfile) and POSIX alike
    ],
)
def test_good_values_pass_the_environment_check(tmp_path, monkeypatch, name, value):
    """What Dask, numba and matplotlib accept (their own documented values) is accepted here too."""
    from trident_cli.app import environment

    monkeypatch.setenv(name, str(tmp_path) if value == "DIR" else value)
    environment.check(*environment.USES)


def test_a_malformed_dask_config_file_is_refused(tmp_path):
    """Dask reads its YAML files when first imported (a fresh process): a malformed one is exit 2, not 70."""
    cfg = tmp_path / "cfg"
    cfg.mkdir()
    _write(cfg / "x.yaml", "distributed:\n  worker: [unclosed\n")
    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    p = _trident(
        ["sweep", sweep, "--out", tmp_path / "t.parquet", "--workers", "1", "--json"],
        tmp_path,
        env={"DASK_CONFIG": str(cfg)},
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    d = json.loads(p.stdout)
    assert "DASK_CONFIG" in d["message"] and "x.yaml" in d["message"]
    assert not (tmp_path / "t.parquet.parts").exists()


@pytest.mark.parametrize(
    "name, value", [("NUMBA_NUM_THREADS", "0"), ("NUMBA_OPT", "banana"), ("NUMBA_DISABLE_JIT", "banana")]
)
def test_numba_variables_in_a_fresh_process(tmp_path, name, value):
    """Where numba is imported for the first time: its own refusals and its parse warnings become exit 2."""
    p = _trident(["analyze", "--json"], tmp_path, env={name: value}, capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    d = json.loads(p.stdout)
    assert d["status"] == "invalid_input" and name in d["message"]


# ---------------------------------------------------------------------------------------------
# property: random outputs and environments


#: How an output path is made; those in REFUSED must give exit 2.
OUT_KINDS = [
    "new",
    "new_in_new_folder",
    "existing_file",
    "same_as_input",
    "symlink_to_input",
    "hardlink_to_input",
    "symlink_to_new",
    "fifo",
    "directory",
    "socket",
    "symlink_to_directory",
    "too_long",
    "just_fits",
    "bad_bytes",
    "missing_folder",
    "under_a_file",
    "same_as_other_output",
    "read_only",
]
REFUSED = {
    "read_only",
    "full_disk",
    "same_as_input",
    "symlink_to_input",
    "hardlink_to_input",
    "fifo",
    "directory",
    "socket",
    "symlink_to_directory",
    "too_long",
    "bad_bytes",
    "missing_folder",
    "under_a_file",
    "same_as_other_output",
}
#: (variable, value, whether the value is bad); a bad one refuses every command that computes.
ENV_CHOICES = [
    ("NUMBA_NUM_THREADS", "1", False),
    ("NUMBA_NUM_THREADS", "0", True),
    ("NUMBA_NUM_THREADS", "x", True),
    ("NUMBA_THREADING_LAYER", "workqueue", False),
    ("NUMBA_THREADING_LAYER", "banana", True),
    ("NUMBA_CACHE_DIR", "FILE", True),
]
FIG_ENV = [("MPLBACKEND", "agg", False), ("MPLBACKEND", "banana", True)]
SWEEP_ENV = [
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "0.6", False),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "banana", True),
    ("DASK_TEMPORARY_DIRECTORY", "DIR", False),
    ("DASK_TEMPORARY_DIRECTORY", "FILE", True),
    ("TMPDIR", "MISSING", True),
    ("TMPDIR", "DIR", False),
]


def _mount_tmpfs(path: Path, opts: str) -> bool:
    """A small real file system at ``path`` (root only); False when it cannot be mounted."""
    path.mkdir(exist_ok=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True).returncode == 0


def _make_out(tmp: Path, kind: str, suffix: str, scen: Path, other: Path | None, mounts: list | None = None) -> Path:
    name_max = _name_max(tmp)
    p = tmp / f"out-{suffix.lstrip('.')}{suffix}"
    if kind in ("read_only", "full_disk"):  # a real tmpfs: read-only, or 64 KiB (a figure does not fit)
        where = tmp / kind
        if _mount_tmpfs(where, "ro,size=64k" if kind == "read_only" else "size=64k"):
            mounts.append(where)
            return where / p.name
        event("no tmpfs (needs root): a new file instead")
        return p
    if kind == "new_in_new_folder":
        return tmp / "new" / "deeper" / p.name
    if kind == "existing_file":
        p.write_bytes(b"old")
    elif kind == "same_as_input":
        return scen
    elif kind in ("symlink_to_input", "symlink_to_new", "symlink_to_directory"):
        target = {
            "symlink_to_input": scen,
            "symlink_to_new": tmp / f"target{suffix}",
            "symlink_to_directory": tmp / "adir",
        }[kind]
        if kind == "symlink_to_directory":
            target.mkdir(exist_ok=True)
        p.symlink_to(target)
    elif kind == "hardlink_to_input":
        os.link(scen, p)
    elif kind in ("fifo", "directory", "socket"):
        _make_node(p, kind)
    elif kind in ("too_long", "just_fits"):
        n = name_max - TMP_EXTRA - len(suffix) + (1 if kind == "too_long" else 0)
        return tmp / ("n" * n + suffix)
    elif kind == "bad_bytes":
        return tmp / f"{BAD}{suffix}"
    elif kind == "missing_folder":
        return Path("/proc/nonexistent") / p.name
    elif kind == "under_a_file":
        return scen / p.name
    elif kind == "same_as_other_output" and other is not None:
        return other
    return p


@st.composite
def hostile_runs(draw, tmp: Path, mounts: list[Path]):
    """(args, env, expect_exit_2, watched paths, mounted tmpfs): a translate, reshape, analyze or sweep run with
    random outputs and environment variables; every tmpfs mounted is added to ``mounts`` at once (the caller
    unmounts them, whatever happens)."""
    command = draw(st.sampled_from(["translate", "translate", "reshape", "analyze", "sweep"]))
    scen = _write(tmp / "scen.toml", SWEEP if command == "sweep" else SCEN)
    args: list = [command, scen]
    refuse = False
    env = {}
    choices = ENV_CHOICES + (SWEEP_ENV if command == "sweep" else [])
    # about half the runs in a clean environment, so that many really run
    chosen = draw(st.one_of(st.just([]), st.lists(st.sampled_from(choices), max_size=2, unique_by=lambda c: c[0])))
    for name, value, bad in chosen:
        env[name] = {"FILE": str(_write(tmp / "a-file", "x")), "DIR": str(tmp), "MISSING": str(tmp / "missing")}.get(
            value, value
        )
        refuse |= bad
    out = None
    if command == "sweep":
        kind = draw(st.sampled_from(OUT_KINDS + ["new"] * 8))
        out = _make_out(tmp, kind if kind != "same_as_other_output" else "new", ".parquet", scen, None, mounts)
        args += ["--out", out, "--workers", "1"] + (["--no-record"] if draw(st.booleans()) else [])
        refuse |= kind in REFUSED - {"same_as_other_output"}
    elif command != "analyze":
        args += ["--cycles", "1"]
        kind = draw(st.sampled_from(OUT_KINDS + ["none"] * 4 + ["new"] * 4))
        if kind == "none":
            args.append("--no-record")
        else:
            out = _make_out(tmp, kind if kind != "same_as_other_output" else "new", ".rrd", scen, None, mounts)
            args += ["--out", out]
            refuse |= kind in REFUSED - {"same_as_other_output"}
        fkind = draw(
            st.sampled_from(
                [
                    "none",
                    "none",
                    "new",
                    "same_as_other_output",
                    "fifo",
                    "bad_bytes",
                    "directory",
                    "same_as_input",
                    "full_disk",
                ]
            )
        )
        if fkind != "none":
            if fkind == "same_as_other_output" and out is None:
                fkind = "new"
            fig = _make_out(tmp, fkind, ".png", scen, out, mounts)
            if fkind == "full_disk" and not mounts:
                fkind = "new"
            if fkind == "same_as_input":  # a figure needs a figure suffix: the input's hard link under one
                fig = tmp / "scen-link.png"
                os.link(scen, fig)
            args += ["--figure", fig]
            refuse |= fkind in REFUSED
            name, value, bad = draw(st.sampled_from(FIG_ENV))
            env[name] = value
            refuse |= bad
    if draw(st.booleans()):
        args.append("--json")
    watched = [p for p in tmp.iterdir() if p not in mounts]
    return args, env, refuse, watched, mounts


@contextlib.contextmanager
def _environ(env: dict):
    """``env`` set for a block (in process: the run sees it as a real process would see its environment)."""
    saved = {k: os.environ.get(k) for k in env}
    saved_tmp = tempfile.tempdir  # Python caches TMPDIR's folder on first use: not this example's, which goes away
    os.environ.update(env)
    try:
        yield
    finally:
        tempfile.tempdir = saved_tmp
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=True,
    phases=[Phase.explicit, Phase.generate],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
@given(data=st.data())
def test_property_random_outputs_and_environments(data):
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        mounts: list[Path] = []
        try:
            args, env, refuse, watched, _ = data.draw(hostile_runs(tmp, mounts), label="run")
            _property_holds(tmp, args, env, refuse, watched, mounts)
        finally:
            for m in mounts:
                subprocess.run(["umount", "-l", str(m)], capture_output=True)


def _property_holds(tmp: Path, args: list, env: dict, refuse: bool, watched: list[Path], mounts: list[Path]) -> None:
    """The promises of the module docstring for one run."""
    snap = _snapshot(*watched)
    with _environ(env):
        r = invoke(args)
    event(f"{args[0]} exit {r.exit_code}")
    where = f"{args} env {env}: exit {r.exit_code}; stderr {r.stderr[-500:]!r}"
    assert r.exception is None or isinstance(r.exception, SystemExit), where
    assert "Traceback" not in r.output, where
    assert r.exit_code in ALLOWED_EXIT, where
    if refuse:
        assert r.exit_code == 2, where
    if "--json" in args:
        assert len(r.stdout.strip().splitlines()) == 1, where
        obj = json.loads(r.stdout)
        assert isinstance(obj, dict) and obj["status"] and obj["message"], where
    # no input changed, no refused node replaced (an accepted existing output may be replaced)
    outs = {Path(args[i + 1]) for i, a in enumerate(args[:-1]) if a in ("--out", "--figure")}
    _unchanged({p: v for p, v in snap.items() if r.exit_code == 2 or p not in outs})
    if r.exit_code == 0 and "--out" in args:  # an accepted output is written, where the path leads
        written = Path(os.path.realpath(args[args.index("--out") + 1]))
        magic = b"PAR1" if args[0] == "sweep" else b"RRF2"
        assert written.is_file() and written.read_bytes()[:4] == magic, where
    if refuse:
        assert not list(tmp.glob("**/*.parts")), f"a refused sweep prepared its parts; {where}"
    for m in mounts:  # a read-only one took nothing; a full one holds nothing half-written
        assert os.listdir(m) == [], f"{os.listdir(m)} left in {m}; {where}"


def test_a_threading_layer_numba_cannot_load_is_refused_before_the_sweep_not_mid_run(tmp_path):
    """tbb is a library of its own: where numba cannot load it (here, whether it can is asked of numba itself,
    in a fresh process), the parallel kernels would fail mid-sweep (exit 70 before); refused by name before the
    run instead, and run where it loads."""
    probe = subprocess.run([sys.executable, "-c", "import numba.np.ufunc.tbbpool"], capture_output=True)
    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    p = _trident(
        ["sweep", sweep, "--out", tmp_path / "t.parquet", "--workers", "1", "--no-record", "--json"],
        tmp_path,
        env={"NUMBA_THREADING_LAYER": "tbb"},
        capture_output=True,
        text=True,
    )
    d = json.loads(p.stdout)
    if probe.returncode == 0:
        assert p.returncode == 0, d
    else:
        assert p.returncode == 2 and "NUMBA_THREADING_LAYER" in d["message"], d
        assert not (tmp_path / "t.parquet.parts").exists()


@pytest.mark.parametrize("link_to", ["plain", "x.svg"])
def test_figure_through_a_symlink_is_drawn_in_the_format_typed_and_the_link_stays(tmp_path, link_to):
    """--figure fig.png naming a symlink: the file it points to is replaced (the link stays), drawn as the .png the
    user typed, whatever the target's own name says (before: exit 70 for a target without a suffix, after the
    recording was written; an SVG for a target named .svg)."""
    pytest.importorskip("matplotlib", reason='the figures extra: pip install ".[figures]"')
    target = _write(tmp_path / link_to, "old")
    (tmp_path / "fig.png").symlink_to(target.name)
    scen = _write(tmp_path / "in.toml", SCEN)
    r = invoke(
        ["translate", scen, "--cycles", "1", "--out", tmp_path / "r.rrd", "--figure", tmp_path / "fig.png", "--json"]
    )
    assert r.exit_code == 0, r.output
    assert json_of(r)["status"] == "ok"
    assert (tmp_path / "fig.png").is_symlink() and target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "yaml_text, key",
    [
        ("distributed:\n  comm:\n    timeouts:\n      connect: abc\n", "distributed.comm.timeouts.connect"),
        ("distributed:\n  worker:\n    memory:\n      target: 5x\n", "distributed.worker.memory.target"),
        ("distributed:\n  scheduler:\n    allowed-failures: many\n", "distributed.scheduler.allowed-failures"),
    ],
)
def test_a_dask_config_file_setting_dask_cannot_use_is_refused_naming_the_file(tmp_path, yaml_text, key):
    """The DASK_* rules hold for the same keys set in Dask's YAML files ($DASK_CONFIG, ~/.config/dask): before, such
    a file gave exit 70 (an invalid time unit) or worker tracebacks and exit 70 (a memory target of '5x')."""
    cfg = _write(tmp_path / "bad.yaml", yaml_text)
    sweep = _write(tmp_path / "sweep.toml", SWEEP)
    p = _trident(
        ["sweep", sweep, "--out", tmp_path / "t.parquet", "--workers", "1", "--no-record", "--json"],
        tmp_path,
        env={"DASK_CONFIG": str(cfg)},
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    d = json.loads(p.stdout)
    assert str(cfg) in d["message"] and key in d["message"], d
    assert not (tmp_path / "t.parquet.parts").exists()
