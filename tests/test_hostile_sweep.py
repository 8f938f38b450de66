"""A hostile user against `trident sweep`'s part store, bounds and signals (issue 16): each class of failure
with several members, on real file systems and real processes.

- names in ``<out>.parts/`` that are not regular files (FIFO, socket, device, folder, symlink) are never
  opened: a part is computed again, a manifest is refused (exit 2), nothing blocks;
- parts that look valid but are not the chunk they are named for (swapped, copied, from another sweep,
  damaged in the middle with the footer intact, truncated) are computed again: the resumed table is the
  fresh one, row for row, and the report names them;
- two sweeps on one ``--out``: the second is refused at once (exit 2) naming the first's PID;
- memory before bounds: axis sizes are counted before any axis is built (under an address-space cap);
- a full disk (a small tmpfs) and a manifest that is JSON but not an object are exit 2, no traceback;
- a double signal leaves with 130/143 and one JSON object, no traceback; a signal during the assembly is
  said to have come too late;
- files put by hand in the parts folder survive, a symlinked parts folder is removed with its target, a bad
  ``--scheduler`` leaves no folder, and two misleading messages.

The in-process runs use :func:`test_sweep.fake_evaluator` (a deterministic function of each point) on one
shared local cluster; the truth they are checked against is a fresh, uninterrupted run of the same file.
The command-line runs in subprocesses use the real analysis, on a few hundred points.  Signals are sent on
events (a lock file with the PID, the first part on disk), never after a delay.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from cli_helpers import assert_failure, invoke, json_of
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_sweep import SMALL, fake_evaluator, write

from trident_cli import sweep
from trident_cli.app.scenario import ScenarioError
from trident_cli.cli import signals as cli_signals
from trident_cli.sweep import cluster as sweep_cluster
from trident_cli.sweep import compute as sweep_compute
from trident_cli.sweep import lock as sweep_lock
from trident_cli.sweep import points as sweep_points
from trident_cli.sweep import run as sweep_run
from trident_cli.sweep import store as sweep_store

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
N_CHUNKS = 7  # SMALL: 48 points in chunks of 7

#: A sweep for the real analysis in subprocesses: 120 points in 30 chunks.
REAL = """\
name = "hostile-real"
[gait]
epsilon = 0.2
kappa = { k12 = 0.338, k23 = -0.338, k31 = 0.0 }
[sweep]
mode = "translate"
chunk = 4
[sweep.axes]
"gait.epsilon" = [0.1, 0.2]
"gait.kappa" = { sphere = 60, norm = 0.478 }
"""


@pytest.fixture(scope="module")
def cluster():
    """One local 2-worker cluster for the in-process runs (started once)."""
    import logging

    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR
    ) as c:
        yield c.scheduler_address


@pytest.fixture(scope="module")
def reference(tmp_path_factory, cluster):
    """SMALL run fresh and uninterrupted: the table every resumed run must reproduce."""
    d = tmp_path_factory.mktemp("ref")
    res = sweep.run_sweep(
        write(d, SMALL), out=d / "ref.parquet", scheduler=cluster, record=False, evaluator=fake_evaluator
    )
    assert res.status == "ok" and res.computed == 48
    return pq.read_table(d / "ref.parquet")


def all_parts(tmp_path: Path, text: str = SMALL) -> tuple[Path, Path]:
    """Every part of a sweep written into ``<out>.parts`` as the workers write them, with its manifest, as an
    interrupted run leaves them: (sweep file, out)."""
    p = write(tmp_path, text)
    spec = sweep.load_sweep(p)
    out = tmp_path / "t.parquet"
    parts = sweep.parts_dir(out)
    parts.mkdir()
    (parts / sweep_store._TOKEN_FILE).write_text("token")
    res = sweep_compute._compute_chunks(spec, tuple(range(spec.n_chunks)), fake_evaluator, (str(parts), "token"))
    assert [r[1] for r in res] == [7] * 6 + [6]  # all written by "the worker"
    (parts / "manifest.json").write_text(json.dumps(sweep_store._manifest(spec)))
    return p, out


def resume(p: Path, out: Path, cluster: str, **kw) -> sweep.SweepResult:
    return sweep.run_sweep(p, out=out, scheduler=cluster, resume=True, record=False, evaluator=fake_evaluator, **kw)


def chunk(out: Path, i: int) -> Path:
    return sweep_store._part_path(sweep.parts_dir(out), i)


def make_special(path: Path, kind: str) -> None:
    """Put a name that is not a regular file at ``path``."""
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        try:
            s.bind(str(path))
        except OSError as e:  # a path too long for a socket address
            pytest.skip(f"cannot bind a socket at {path}: {e}")
        finally:
            s.close()
    elif kind == "folder":
        path.mkdir()
        (path / "inside").write_text("x")
    elif kind == "symlink_to_fifo":
        os.mkfifo(path.with_name("elsewhere.fifo"))
        path.symlink_to(path.with_name("elsewhere.fifo"))
    elif kind == "symlink_to_zero":
        path.symlink_to("/dev/zero")
    elif kind == "device":
        try:
            os.mknod(path, 0o600 | 0o020000, os.makedev(1, 5))  # a character device: /dev/zero's numbers
        except PermissionError:
            pytest.skip("mknod needs root")
    else:  # pragma: no cover
        raise ValueError(kind)


SPECIAL = ["fifo", "socket", "folder", "symlink_to_fifo", "symlink_to_zero", "device"]


# ---------------------------------------------------------------------------------------------
# 1. names that are not regular files are never opened


@pytest.mark.parametrize("kind", SPECIAL)
def test_a_part_that_is_not_a_regular_file_is_computed_again(tmp_path, cluster, reference, kind):
    p, out = all_parts(tmp_path)
    make_special(chunk(out, 3), kind)
    r = resume(p, out, cluster)
    assert r.status == "ok" and r.chunks_computed == [3] and r.reused == 48 - 7
    assert "chunk-0000003.parquet" in r.message and "discarded" in r.message
    assert pq.read_table(out).equals(reference, check_metadata=True)


@pytest.mark.parametrize("kind", SPECIAL)
def test_a_manifest_that_is_not_a_regular_file_is_refused_not_read(tmp_path, cluster, kind):
    p, out = all_parts(tmp_path)
    make_special(sweep.parts_dir(out) / "manifest.json", kind)
    with pytest.raises(ScenarioError, match="no readable manifest.json") as e:
        resume(p, out, cluster)
    assert str(sweep.parts_dir(out)) in str(e.value)
    assert len(list(sweep.parts_dir(out).glob("chunk-*.parquet"))) == N_CHUNKS  # nothing thrown away


@pytest.mark.parametrize("name", ["manifest.json", ".token", ".lock"])
@pytest.mark.parametrize("kind", ["fifo", "folder", "symlink_to_fifo"])
def test_the_sweeps_own_small_files_as_fifos_or_folders_are_replaced(tmp_path, cluster, reference, name, kind):
    """With no part to check, a FIFO or folder under the name of the manifest, the token or the lock is one
    of the sweep's own names: replaced by the file, never opened (a FIFO's open or read would wait)."""
    p = write(tmp_path, SMALL)
    out = tmp_path / "t.parquet"
    sweep.parts_dir(out).mkdir()
    make_special(sweep.parts_dir(out) / name, kind)
    r = sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator)
    assert r.status == "ok" and pq.read_table(out).equals(reference, check_metadata=True)
    left = {q.name for q in sweep.parts_dir(out).iterdir()} if sweep.parts_dir(out).exists() else set()
    assert left == ({"elsewhere.fifo"} if kind == "symlink_to_fifo" else set())  # the link's target is not ours


def test_an_output_that_is_a_fifo_is_not_read_by_resume(tmp_path, cluster):
    """--resume with no parts folder first asks whether the table is complete: a FIFO there is not read."""
    p = write(tmp_path, SMALL)
    out = tmp_path / "t.parquet"
    os.mkfifo(out)
    assert sweep_store._finished(sweep.load_sweep(p), out) is False


# ---------------------------------------------------------------------------------------------
# 2. parts that look valid but are not their chunk


def _swap(out: Path, a: int, b: int) -> None:
    tmp = chunk(out, a).with_name("swap")
    os.replace(chunk(out, a), tmp)
    os.replace(chunk(out, b), chunk(out, a))
    os.replace(tmp, chunk(out, b))


def _flip_middle(path: Path, at: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    footer = int.from_bytes(data[-8:-4], "little") + 8  # the footer and its length and magic stay intact
    i = 4 + int(at * (len(data) - footer - 4))
    data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _other_sweeps_part(tmp_path: Path, out: Path, i: int) -> None:
    other = tmp_path / "other"
    other.mkdir()
    _, oout = all_parts(other, SMALL.replace("[0.1, 0.2]", "[0.1, 0.3]"))
    shutil.copyfile(chunk(oout, i), chunk(out, i))


MUTATIONS = {
    "swapped": (lambda t, o: _swap(o, 1, 4), {1, 4}),
    "copied_over_another": (lambda t, o: shutil.copyfile(chunk(o, 2), chunk(o, 5)), {5}),
    "last_copied_over_first": (lambda t, o: shutil.copyfile(chunk(o, 6), chunk(o, 0)), {0}),
    "damaged_in_the_middle": (lambda t, o: _flip_middle(chunk(o, 3)), {3}),
    "damaged_early": (lambda t, o: _flip_middle(chunk(o, 2), 0.05), {2}),
    "truncated": (lambda t, o: chunk(o, 1).write_bytes(chunk(o, 1).read_bytes()[:-100]), {1}),
    "another_sweeps": (lambda t, o: _other_sweeps_part(t, o, 2), {2}),
    "without_metadata": (
        lambda t, o: pq.write_table(pq.read_table(chunk(o, 4)).replace_schema_metadata(None), chunk(o, 4)),
        {4},
    ),
    "empty": (lambda t, o: chunk(o, 6).write_bytes(b""), {6}),
    "beyond_the_last_chunk": (lambda t, o: shutil.copyfile(chunk(o, 0), chunk(o, 9)), set()),
}


@pytest.mark.parametrize("name", list(MUTATIONS))
def test_a_wrong_part_is_computed_again_and_the_table_is_the_fresh_one(tmp_path, cluster, reference, name):
    p, out = all_parts(tmp_path)
    mutate, bad = MUTATIONS[name]
    mutate(tmp_path, out)
    r = resume(p, out, cluster)
    assert r.status == "ok" and set(r.chunks_computed) == bad
    assert r.reused == 48 - sum(7 if i < 6 else 6 for i in bad)
    assert pq.read_table(out).equals(reference, check_metadata=True)
    named = {"beyond_the_last_chunk": {9}}.get(name, bad)  # the report names every part it discarded
    assert "discarded" in r.message and all(f"chunk-{i:07d}.parquet" in r.message for i in named), r.message
    assert not sweep.parts_dir(out).exists()


def test_no_single_byte_damage_before_the_footer_goes_unnoticed(tmp_path):
    """Every single-byte change between the leading magic and the footer of a part either fails a check or
    leaves what the part holds unchanged (page checksums: a damaged page is never taken for data)."""
    p, out = all_parts(tmp_path)
    spec = sweep.load_sweep(p)
    path = chunk(out, 3)
    original = path.read_bytes()
    truth = sweep_store._read_part(path)
    footer = int.from_bytes(original[-8:-4], "little") + 8
    accepted_changed = []
    for i in range(4, len(original) - footer, 3):
        data = bytearray(original)
        data[i] ^= 0x5A
        path.write_bytes(bytes(data))
        if sweep_store._check_part(spec, 3, path) is None and not sweep_store._read_part(path).equals(
            truth, check_metadata=True
        ):
            accepted_changed.append(i)
    assert accepted_changed == []


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    plan=st.dictionaries(
        st.integers(0, N_CHUNKS - 1),
        st.sampled_from(["copy", "flip", "truncate", "delete", "fifo", "folder"]),
        max_size=4,
    ),
    source=st.integers(0, N_CHUNKS - 1),
    at=st.floats(0.0, 1.0),
)
def test_property_any_damage_to_the_parts_resumes_to_the_fresh_table(
    tmp_path_factory, cluster, reference, plan, source, at
):
    tmp_path = tmp_path_factory.mktemp("prop")
    p, out = all_parts(tmp_path)
    changed = set()
    originals = {i: chunk(out, i).read_bytes() for i in range(N_CHUNKS)}
    for i, how in plan.items():
        if how == "copy":
            chunk(out, i).write_bytes(originals[source])
        elif how == "flip":
            _flip_middle(chunk(out, i), at)
        elif how == "truncate":
            chunk(out, i).write_bytes(originals[i][: int(at * len(originals[i]))])
        elif how == "delete":
            chunk(out, i).unlink()
        else:
            make_special(chunk(out, i), how)
        if not (chunk(out, i).is_file() and chunk(out, i).read_bytes() == originals[i]):
            changed.add(i)
    # a flipped byte that neither a page checksum covers nor the decoding reads (a page header's unused field)
    # leaves the part's table as it was: reusing it is right, so such a part may or may not be computed again
    damaged = {i for i in changed if not _reads_as(chunk(out, i), originals[i])}
    r = resume(p, out, cluster)
    assert r.status == "ok" and damaged <= set(r.chunks_computed) <= changed
    assert pq.read_table(out).equals(reference, check_metadata=True)


def _reads_as(path: Path, original: bytes) -> bool:
    """Whether the file at ``path`` is a regular file whose table (page checksums verified) is ``original``'s."""
    if not path.is_file() or path.is_symlink():
        return False
    try:
        with pq.ParquetFile(pa.BufferReader(path.read_bytes()), page_checksum_verification=True) as f:
            got = f.read()
        with pq.ParquetFile(pa.BufferReader(original)) as f:
            return got.equals(f.read(), check_metadata=True) and f.schema_arrow.metadata == got.schema.metadata
    except Exception:  # noqa: BLE001 - any failure to read is damage
        return False


# ---------------------------------------------------------------------------------------------
# 3. two sweeps on one --out


#: A process that holds the lock of a parts folder as a sweep does, until its stdin closes.
HOLDER = """\
import sys
from pathlib import Path
from trident_cli.sweep.lock import PartsLock
lock = PartsLock(Path(sys.argv[1]), "holder")
lock.acquire()
print("locked", flush=True)
sys.stdin.read()
"""

#: A real run_sweep whose workers wait for a file before they compute: a sweep that is certainly running.
GATED = """\
import sys, time
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_sweep import fake_evaluator
from trident_cli import sweep

GO = Path(sys.argv[3])

def gated(points):
    while not GO.exists():
        time.sleep(0.01)
    return fake_evaluator(points)

r = sweep.run_sweep(sys.argv[1], out=sys.argv[2], workers=1, record=False, evaluator=gated)
print(r.status, r.computed, flush=True)
"""


def _wait_for_lock(parts: Path, proc: subprocess.Popen) -> None:
    """Wait until ``proc`` holds the lock of ``parts`` (its PID in the lock file)."""
    lock = parts / sweep_lock._LOCK_FILE
    while not (lock.is_file() and lock.read_text().strip() == str(proc.pid)):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)


@pytest.mark.parametrize("options", [[], ["--force"], ["--resume"], ["--force", "--resume"]])
def test_a_second_sweep_on_a_locked_out_is_refused_at_once_naming_the_holder(tmp_path, options):
    p, out = all_parts(tmp_path)
    parts = sweep.parts_dir(out)
    (parts / "notes.txt").write_text("mine")
    before = {q.name: q.read_bytes() for q in parts.iterdir() if q.name != sweep_lock._LOCK_FILE}
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(parts)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        d = assert_failure(invoke(["sweep", p, "--out", out, "--json", "--no-record", *options]), 2, "invalid_input")
        assert f"PID {holder.pid}" in d["message"] and str(out) in d["message"]
        # nothing of the holder's folder was touched (not even with --force)
        assert {q.name: q.read_bytes() for q in parts.iterdir() if q.name != sweep_lock._LOCK_FILE} == before
    finally:
        holder.stdin.close()
        holder.wait()


def test_a_lock_dies_with_its_holder(tmp_path, cluster, reference):
    """SIGKILL: the kernel releases the lock; the stale lock file, with the dead PID, does not stop the next
    sweep."""
    p, out = all_parts(tmp_path)
    parts = sweep.parts_dir(out)
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(parts)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout.readline().strip() == "locked"
    holder.kill()
    holder.wait()
    assert (parts / sweep_lock._LOCK_FILE).read_text().strip() == str(holder.pid)
    r = resume(p, out, cluster)
    assert r.status == "ok" and r.computed == 0 and pq.read_table(out).equals(reference, check_metadata=True)


def test_a_second_force_start_while_a_real_sweep_runs_is_refused_and_the_first_finishes(tmp_path, reference):
    p = write(tmp_path, SMALL)
    out = tmp_path / "t.parquet"
    go = tmp_path / "go"
    first = subprocess.Popen(
        [sys.executable, "-c", GATED.format(tests=str(TESTS)), str(p), str(out), str(go)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        _wait_for_lock(sweep.parts_dir(out), first)
        for options in (["--force"], []):
            d = assert_failure(
                invoke(["sweep", p, "--out", out, "--json", "--no-record", *options]), 2, "invalid_input"
            )
            assert f"PID {first.pid}" in d["message"]
    finally:
        go.write_text("go")
        stdout, stderr = first.communicate()
    assert first.returncode == 0 and stdout.split() == ["ok", "48"], stderr
    assert pq.read_table(out).equals(reference, check_metadata=True)
    assert not sweep.parts_dir(out).exists()


# ---------------------------------------------------------------------------------------------
# 4. memory before bounds

#: Address space allowed to a subprocess beyond what it uses after its imports: one axis of 10^7 values
#: (80 MB) can be built under it, four cannot, nor one of 10^9 (8 GB, 24 GB for a sphere).
MEMORY_CAP = 256 << 20

#: name -> (the axes, their sizes)
HUGE_AXES = {
    "sphere_1e9": ('"gait.epsilon" = [0.1, 0.2]\n"gait.kappa" = { sphere = 1000000000, norm = 0.4 }', [2, 10**9]),
    "three_linspace_1e9": (
        '"gait.epsilon" = { linspace = [0.1, 0.2, 1000000000] }\n'
        '"gait.omega" = { linspace = [0.5, 2.0, 1000000000] }\n'
        '"initial.shape.3" = { linspace = [-1.0, 1.0, 1000000000] }',
        [10**9] * 3,
    ),
    "logspace_just_over": ('"gait.omega" = { logspace = [0.1, 10.0, 10000001] }', [10**7 + 1]),
    # each axis in bounds, but all four (320 MB) are more than the cap: refused from the count alone
    "product_over_2_62": (
        '"gait.epsilon" = { linspace = [0.1, 0.2, 10000000] }\n'
        '"gait.omega" = { linspace = [0.5, 2.0, 10000000] }\n'
        '"initial.shape.3" = { linspace = [-1.0, 1.0, 10000000] }\n'
        '"initial.shape.4" = { linspace = [-1.0, 1.0, 10000000] }',
        [10**7] * 4,
    ),
}

#: Loads a sweep under an address-space cap; prints the message of the ScenarioError, or "loaded N".
CAPPED_LOAD = """\
import resource, sys
from trident_cli import sweep
from trident_cli.app.scenario import ScenarioError
with open("/proc/self/status") as f:
    used = next(int(l.split()[1]) * 1024 for l in f if l.startswith("VmSize:"))
resource.setrlimit(resource.RLIMIT_AS, (used + int(sys.argv[2]), resource.getrlimit(resource.RLIMIT_AS)[1]))
try:
    spec = sweep.load_sweep(sys.argv[1])
    print("loaded", spec.n_points)
except ScenarioError as e:
    print("refused", e)
"""


def _capped_load(path: Path) -> str:
    r = subprocess.run([sys.executable, "-c", CAPPED_LOAD, str(path), str(MEMORY_CAP)], capture_output=True, text=True)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    return r.stdout.strip()


def _axes_file(tmp_path: Path, axes: str) -> Path:
    return write(tmp_path, SMALL.split("[sweep.axes]")[0] + "[sweep.axes]\n" + axes + "\n")


@pytest.mark.parametrize("name", list(HUGE_AXES))
def test_huge_axes_are_refused_from_their_sizes_before_any_is_built(tmp_path, name):
    axes, sizes = HUGE_AXES[name]
    out = _capped_load(_axes_file(tmp_path, axes))
    assert out.startswith("refused"), out
    total = int(np.prod(sizes, dtype=object))  # the count of points, as Python ints
    assert f"{total:,} points" in out
    if max(sizes) > sweep_points.MAX_AXIS_VALUES:  # the axis' size and its bound
        assert f"{max(sizes):,} values on one axis" in out and f"{sweep_points.MAX_AXIS_VALUES:,}" in out
    else:  # the sweep's bound
        assert f"{sweep_points.MAX_ANY_POINTS:,}" in out


def test_an_axis_at_the_bound_is_built_under_the_same_cap(tmp_path):
    """The control: the cap is not what refuses the huge ones (an axis of 10^7 values loads under it)."""
    out = _capped_load(
        _axes_file(tmp_path, f'"gait.omega" = {{ linspace = [0.5, 2.0, {sweep_points.MAX_AXIS_VALUES}] }}')
    )
    assert out == f"loaded {sweep_points.MAX_AXIS_VALUES}"


def test_random_samples_beyond_2_62_are_refused(tmp_path):
    text = (
        SMALL.split("[sweep.axes]")[0] + '[sweep.random]\nsamples = 10000000000000000000\n"gait.epsilon" = [0.1, 0.2]\n'
    )
    with pytest.raises(ScenarioError, match="2\\^62"):
        sweep.load_sweep(write(tmp_path, text))


def test_too_many_chunks_are_refused_even_with_force(tmp_path):
    text = SMALL.replace("chunk = 7", "chunk = 1").split("[sweep.axes]")[0] + (
        '[sweep.axes]\n"gait.epsilon" = { linspace = [0.1, 0.2, 10000] }\n"gait.omega" = { linspace = [0.5, 2.0, 1001] }\n'
    )
    spec = sweep.load_sweep(write(tmp_path, text))
    assert spec.n_chunks == 10000 * 1001 > sweep_run.MAX_CHUNKS
    with pytest.raises(ScenarioError, match="chunks"):
        sweep.run_sweep(spec, out=tmp_path / "x.parquet", force=True)
    assert not sweep.parts_dir(tmp_path / "x.parquet").exists()


@contextlib.contextmanager
def _address_cap(extra: int):
    with open("/proc/self/status") as f:
        used = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (used + extra, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


_SIZE = st.one_of(
    st.integers(1, 40),
    st.integers(sweep_points.MAX_AXIS_VALUES - 2, sweep_points.MAX_AXIS_VALUES + 2),
    st.integers(10**7, 10**13),
)
_FORM = st.sampled_from(["linspace", "logspace", "sphere"])


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(axes=st.lists(st.tuples(_FORM, _SIZE), min_size=1, max_size=4))
def test_property_axis_sizes_are_counted_before_building(tmp_path_factory, axes):
    """Any axes: loaded iff every axis holds at most MAX_AXIS_VALUES values, at most one of them large (the
    product of two large ones is over 2^62 only beyond 2.1e9 each, so at most one is built here), else
    refused naming the bound; never a MemoryError under a cap of 1 GB more than in use."""
    keys = iter(["gait.epsilon", "gait.omega", "initial.shape.3", "initial.shape.4"])
    lines, sizes = [], []
    for form, n in axes:
        if form == "sphere" and "gait.kappa" not in "".join(lines):
            lines.append(f'"gait.kappa" = {{ sphere = {n}, norm = 0.4 }}')
        else:
            form = "logspace" if form == "sphere" else form
            lines.append(f'"{next(keys)}" = {{ {form} = [0.1, 0.2, {n}] }}')
        sizes.append(n)
    large = [n for n in sizes if n > 40]
    assume_built = len(large) <= 1 or max(sizes) > sweep_points.MAX_AXIS_VALUES
    if not assume_built:  # two or more large axes that are all in bounds: too big to build in a test
        return
    path = _axes_file(tmp_path_factory.mktemp("ax"), "\n".join(lines))
    with _address_cap(1 << 30):  # a sphere of 10^7 directions takes ~700 MB while it is built
        try:
            spec = sweep.load_sweep(path)
            outcome = None
        except ScenarioError as e:
            outcome = str(e)
    ok = max(sizes) <= sweep_points.MAX_AXIS_VALUES and int(np.prod(sizes, dtype=object)) <= sweep_points.MAX_ANY_POINTS
    if ok:
        assert outcome is None and spec.n_points == int(np.prod(sizes, dtype=object))
    else:
        assert outcome is not None and (f"{sweep_points.MAX_AXIS_VALUES:,}" in outcome or "2^62" in outcome), outcome


# ---------------------------------------------------------------------------------------------
# 5. exit 2, not 70 or a traceback: a full disk, a manifest that is JSON but not an object


@pytest.mark.parametrize("content", ["[1, 2]", '"a string"', "3", "null", "true", "{", "\xff\xfe", "{}"])
def test_a_manifest_that_is_not_a_json_object_is_bad_input(tmp_path, content):
    p, out = all_parts(tmp_path)
    (sweep.parts_dir(out) / "manifest.json").write_bytes(content.encode("latin-1"))
    d = assert_failure(invoke(["sweep", p, "--out", out, "--resume", "--json", "--no-record"]), 2, "invalid_input")
    assert ("changed" if content == "{}" else "no readable manifest.json") in d["message"]
    assert len(list(sweep.parts_dir(out).glob("chunk-*.parquet"))) == N_CHUNKS


@contextlib.contextmanager
def small_tmpfs(path: Path, size: str):
    """A tmpfs of ``size`` mounted at ``path`` (root only: skipped otherwise, saying so)."""
    path.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True, text=True
    )
    if r.returncode != 0:
        pytest.skip(
            f"cannot mount a small tmpfs here ({r.stderr.strip() or 'mount failed'}): the full-disk cases need one"
        )
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _fill(disk: Path, leave: int) -> None:
    """Fill the file system of ``disk`` but ``leave`` bytes."""
    st_ = os.statvfs(disk)
    free = st_.f_bavail * st_.f_frsize
    with open(disk / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


@pytest.mark.parametrize("leave", [0, 3000, 12_000, 40_000, 70_000])
def test_a_full_disk_is_bad_input_and_keeps_what_was_finished(tmp_path, cluster, reference, leave):
    p = write(tmp_path, SMALL)
    with small_tmpfs(tmp_path / "disk", "256k") as disk:
        _fill(disk, leave)
        out = disk / "t.parquet"
        try:
            r = sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator)
            message = None
        except ScenarioError as e:
            message = str(e)
        if message is None:  # it fitted: then it is the whole table
            assert r.status == "ok" and pq.read_table(out).equals(reference, check_metadata=True)
            return
        assert "No space left on device" in message and str(p) in message
        assert not out.exists() and not list(disk.glob(".*.tmp"))
        parts = sweep.parts_dir(out)
        kept = sorted(parts.glob("chunk-*.parquet")) if parts.exists() else []
        assert not (parts.exists() and list(parts.glob(".*.tmp")))
        # make room: --resume finishes from what was kept, to the fresh table
        (disk / "filler").unlink()
        r = sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator, resume=bool(kept))
        assert r.status == "ok" and r.reused == sum(
            7 if i < 6 else 6 for i in (int(k.stem.split("-")[1]) for k in kept)
        )
        assert pq.read_table(out).equals(reference, check_metadata=True)


def _trident() -> list[str]:
    exe = Path(sys.executable).with_name("trident")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "trident_cli"]


def _one_json(stdout: str) -> dict:
    lines = stdout.strip().splitlines()
    assert len(lines) == 1, stdout
    d = json.loads(lines[0])
    assert isinstance(d, dict)
    return d


def test_a_full_disk_at_the_command_line_is_exit_2_without_a_traceback(tmp_path):
    """The real command and the real analysis: the workers' failed writes give no Dask traceback."""
    p = write(tmp_path, REAL)
    with small_tmpfs(tmp_path / "disk", "64k") as disk:
        _fill(disk, 20_000)
        r = subprocess.run(
            _trident() + ["sweep", str(p), "--out", str(disk / "t.parquet"), "--json", "--no-record", "--workers", "2"],
            capture_output=True,
            text=True,
            cwd=tmp_path,
        )
    assert r.returncode == 2, (r.stdout, r.stderr)
    d = _one_json(r.stdout)
    assert d["status"] == "invalid_input" and "No space left on device" in d["message"]
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    assert f"trident: {d['message']}" in r.stderr


# ---------------------------------------------------------------------------------------------
# 6. signals


def _signalled_run(tmp_path: Path, sig: int, wait_for: str) -> subprocess.CompletedProcess:
    """`trident sweep` on REAL, signalled once ``wait_for`` (a glob under tmp_path) exists, and again and again
    until it exits (two signals sent at once would merge into one: the kernel does not queue them)."""
    p = write(tmp_path, REAL)
    proc = subprocess.Popen(
        _trident() + ["sweep", str(p), "--out", "t.parquet", "--json", "--no-record", "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    while not list(tmp_path.glob(wait_for)) and proc.poll() is None:
        time.sleep(0.01)
    while True:
        proc.send_signal(sig)
        try:
            stdout, stderr = proc.communicate(timeout=0.02)  # all of it, once it has exited
            break
        except subprocess.TimeoutExpired:
            continue
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.fixture(scope="module")
def real_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("real")
    r = subprocess.run(
        _trident() + ["sweep", str(write(d, REAL)), "--out", "t.parquet", "--json", "--no-record", "--workers", "2"],
        capture_output=True,
        text=True,
        cwd=d,
    )
    assert r.returncode == 0, r.stderr
    return pq.read_table(d / "t.parquet")


@pytest.mark.parametrize("attempt", range(2))
@pytest.mark.parametrize(
    "sig, code, wait_for",
    [
        (signal.SIGINT, 130, "t.parquet.parts/chunk-*.parquet"),  # while the chunks run
        (signal.SIGTERM, 143, "t.parquet.parts/chunk-*.parquet"),
        # while the cluster starts (before: the hard stop's os._exit could land while multiprocessing launched a
        # worker, whose spawn then failed on stderr with EOFError, or the exit code was lost; about 1 run in 4)
        (signal.SIGINT, 130, "t.parquet.parts/.lock"),
    ],
    ids=["int_computing", "term_computing", "int_starting"],
)
def test_a_double_signal_leaves_at_once_with_one_json_object_and_no_traceback(tmp_path, sig, code, wait_for, attempt):
    """(Before: a Dask UnboundLocalError traceback on stderr in 4 of 10 tries.)"""
    r = _signalled_run(tmp_path, sig, wait_for)
    assert r.returncode == code, (r.stdout, r.stderr)
    d = _one_json(r.stdout)
    # stopped at once by the second signal (or, if the first had already stopped it, by the first)
    assert d["status"] == "interrupted" and (
        "twice: stopped at once" in d["message"] or d["message"].startswith("interrupted: ")
    )
    assert "Traceback" not in r.stderr and "Error" not in r.stderr, r.stderr
    said = [x for x in r.stderr.strip().splitlines() if not x.startswith("trident: compiling the numerical kernels")]
    assert said == [f"trident: {d['message']}"]  # one paragraph (and the line before a first compilation, if any)


def test_what_a_double_signal_kept_resumes_to_the_uninterrupted_table(tmp_path, real_reference):
    r = _signalled_run(tmp_path, signal.SIGINT, "t.parquet.parts/chunk-*.parquet")
    assert r.returncode == 130, r.stderr
    again = subprocess.run(
        _trident() + ["sweep", "s.toml", "--out", "t.parquet", "--json", "--no-record", "--workers", "2", "--resume"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert again.returncode == 0, again.stderr
    assert pq.read_table(tmp_path / "t.parquet").equals(real_reference, check_metadata=True)


def _run_cli_with_signal_at(monkeypatch, cluster, stage_name: str, times: int):
    """The sweep command in process, with SIGINT delivered ``times`` times (through the command's own handler)
    when the sweep reaches ``stage_name``."""
    real = sweep.run_sweep

    def run(*a, stage=None, **kw):
        def hooked(name):
            stage(name)
            if name == stage_name:
                for _ in range(times):
                    cli_signals.state._handle(signal.SIGINT, None)

        kw.update(scheduler=cluster, evaluator=fake_evaluator)
        return real(*a, stage=hooked, **kw)

    monkeypatch.setattr(sweep, "run_sweep", run)
    monkeypatch.setattr(cli_signals.state, "received", None)
    monkeypatch.setattr(cli_signals.state, "count", 0)


def test_a_signal_during_the_assembly_is_said_to_have_come_too_late(tmp_path, monkeypatch, cluster, reference):
    _run_cli_with_signal_at(monkeypatch, cluster, "assemble", 1)
    out = tmp_path / "t.parquet"
    d = json_of(invoke(["sweep", write(tmp_path, SMALL), "--out", out, "--json", "--no-record"]))
    assert (
        d["status"] == "ok" and "too late to stop the sweep" in d["message"] and "interrupted (Ctrl-C)" in d["message"]
    )
    assert pq.read_table(out).equals(reference, check_metadata=True)


def test_a_double_signal_during_the_assembly_keeps_the_parts_and_no_temporary_table(
    tmp_path, monkeypatch, cluster, reference
):
    _run_cli_with_signal_at(monkeypatch, cluster, "assemble", 1)
    counts, calls = sweep_store._counts, []

    def counts_then_signal(table):  # the second signal while the temporary table is being written
        calls.append(1)
        if len(calls) == 3:
            cli_signals.state._handle(signal.SIGINT, None)
        return counts(table)

    monkeypatch.setattr(sweep_store, "_counts", counts_then_signal)
    out = tmp_path / "t.parquet"
    p = write(tmp_path, SMALL)
    d = assert_failure(invoke(["sweep", p, "--out", out, "--json", "--no-record"]), 130, "interrupted")
    assert "--resume" in d["message"]
    assert not out.exists() and not list(tmp_path.glob(".*.tmp"))
    assert len(list(sweep.parts_dir(out).glob("chunk-*.parquet"))) == N_CHUNKS
    monkeypatch.undo()
    r = resume(p, out, cluster)
    assert r.computed == 0 and pq.read_table(out).equals(reference, check_metadata=True)


# ---------------------------------------------------------------------------------------------
# 7. smaller: files put by hand, a symlinked parts folder, a bad --scheduler, two messages


@pytest.mark.parametrize("resumed", [False, True])
def test_files_put_by_hand_in_the_parts_folder_are_kept(tmp_path, cluster, reference, resumed):
    if resumed:
        p, out = all_parts(tmp_path)
    else:
        p, out = write(tmp_path, SMALL), tmp_path / "t.parquet"
        sweep.parts_dir(out).mkdir()
    parts = sweep.parts_dir(out)
    mine = {
        "notes.txt": b"mine",
        "chunk-12.parquet": b"not a part name",
        ".hidden": b"h",
        "chunk-0000001.parquet.bak": b"a copy",
        "manifest.json.old": b"{}",
    }
    for name, data in mine.items():
        (parts / name).write_bytes(data)
    (parts / "sub").mkdir()
    r = sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator, resume=resumed)
    assert r.status == "ok" and pq.read_table(out).equals(reference, check_metadata=True)
    assert {q.name for q in parts.iterdir()} == set(mine) | {"sub"}  # only the sweep's own files are gone
    assert all((parts / n).read_bytes() == b for n, b in mine.items())


@pytest.mark.parametrize("resumed", [False, True])
def test_a_symlinked_parts_folder_is_removed_with_its_target(tmp_path, cluster, reference, resumed):
    if resumed:
        p, out = all_parts(tmp_path)
        os.replace(sweep.parts_dir(out), tmp_path / "elsewhere")
    else:
        p, out = write(tmp_path, SMALL), tmp_path / "t.parquet"
        (tmp_path / "elsewhere").mkdir()
    sweep.parts_dir(out).symlink_to(tmp_path / "elsewhere")
    r = sweep.run_sweep(p, out=out, scheduler=cluster, record=False, evaluator=fake_evaluator, resume=resumed)
    assert r.status == "ok" and r.reused == (48 if resumed else 0)
    assert pq.read_table(out).equals(reference, check_metadata=True)
    assert not os.path.lexists(sweep.parts_dir(out)) and not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:{port}", "banana://x", "tcp://"])
def test_a_bad_scheduler_leaves_no_parts_folder(tmp_path, monkeypatch, address):
    from env_helpers import free_port

    monkeypatch.setattr(sweep_cluster, "CONNECT_TIMEOUT", 1)
    out = tmp_path / "t.parquet"
    d = assert_failure(
        invoke(
            [
                "sweep",
                write(tmp_path, SMALL),
                "--out",
                out,
                "--json",
                "--no-record",
                "--scheduler",
                address.format(port=free_port()),
            ]
        ),
        2,
        "invalid_input",
    )
    assert "scheduler" in d["message"]
    assert not os.path.lexists(sweep.parts_dir(out)) and not out.exists()


def test_a_bad_scheduler_keeps_the_parts_of_an_earlier_run(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_cluster, "CONNECT_TIMEOUT", 1)
    p, out = all_parts(tmp_path)
    chunk(out, 2).unlink()  # something to compute, so the scheduler is asked for
    before = sorted(q.name for q in sweep.parts_dir(out).glob("chunk-*"))
    assert_failure(
        invoke(["sweep", p, "--out", out, "--resume", "--json", "--no-record", "--scheduler", "banana://x"]),
        2,
        "invalid_input",
    )
    assert sorted(q.name for q in sweep.parts_dir(out).glob("chunk-*")) == before


@pytest.mark.parametrize("norm", ["1e300", "1.7e308", "1e13", "1000000000001.0"])
def test_a_norm_out_of_bounds_says_so(tmp_path, norm):
    text = SMALL.replace("{ sphere = 12, norm = 0.478 }", f"{{ sphere = 12, norm = {norm} }}")
    with pytest.raises(ScenarioError) as e:
        sweep.load_sweep(write(tmp_path, text))
    msg = str(e.value)
    assert "out of bounds" in msg and 'sweep.axes."gait.kappa".norm' in msg and "inf" not in msg


@pytest.mark.parametrize(
    "key, index",
    [
        ("initial.shape.00", "0"),
        ("initial.shape.01", "1"),
        ("initial.pose.007", "7"),
        ("gait.K1.00", "0"),
        ("initial.shape.-01", "-1"),
    ],
)
def test_a_leading_zero_is_not_an_index(tmp_path, key, index):
    text = SMALL.replace('"robot.link_length" = [0.9, 2.0]', f'"{key}" = [0.1]')
    with pytest.raises(ScenarioError) as e:
        sweep.load_sweep(write(tmp_path, text))
    msg = str(e.value)
    base = key.rsplit(".", 1)[0]
    assert "is not an index" in msg and "leading zeros" in msg and f"{base}.{index}" in msg
    assert "out of range" not in msg


def test_other_scripts_digits_are_not_indices(tmp_path):
    text = SMALL.replace('"robot.link_length" = [0.9, 2.0]', '"initial.shape.\u0661" = [0.1]')  # ARABIC-INDIC ONE
    with pytest.raises(ScenarioError, match="unknown key") as e:
        sweep.load_sweep(write(tmp_path, text))
    assert "index" not in str(e.value).split("unknown key")[0]


def test_an_index_out_of_range_still_says_so(tmp_path):
    text = SMALL.replace('"robot.link_length" = [0.9, 2.0]', '"initial.shape.6" = [0.1]')
    with pytest.raises(ScenarioError, match="index 6 is out of range"):
        sweep.load_sweep(write(tmp_path, text))


@pytest.mark.parametrize("kind", ["file", "fifo", "dangling_symlink"])
def test_a_parts_folder_that_is_not_a_folder_is_bad_input_and_left_alone(tmp_path, kind):
    p, out = write(tmp_path, SMALL), tmp_path / "t.parquet"
    parts = sweep.parts_dir(out)
    if kind == "file":
        parts.write_text("mine")
    elif kind == "fifo":
        os.mkfifo(parts)
    else:
        parts.symlink_to(tmp_path / "nowhere")
    for options in ([], ["--force"], ["--resume"]):
        d = assert_failure(invoke(["sweep", p, "--out", out, "--json", "--no-record", *options]), 2, "invalid_input")
        assert str(parts) in d["message"]
    assert os.path.lexists(parts) and (kind != "file" or parts.read_text() == "mine")


def test_the_docs_bounds_are_the_codes():
    text = " ".join((REPO / "docs" / "scenarios.md").read_text(encoding="utf-8").split())
    assert (
        sweep_points.MAX_AXIS_VALUES == 10**7 and sweep_points.MAX_ANY_POINTS == 2**62 and sweep_run.MAX_CHUNKS == 10**7
    )
    assert "at most 10⁷ values per axis, 2⁶² points, 10⁷ chunks" in text
