"""The whole `trident sweep` command on Dask (issue 10): throughput, scaling, a real scheduler, resume.

Run by hand, not by pytest, from the repository root::

    python bench/bench_sweep.py            # full run: 40,000 points, 5 rounds, about 5 minutes
    python bench/bench_sweep.py --quick    # 40,000 points, 2 rounds, about 2 minutes

The sweep: ``scenarios/atlas_paper_kappa.toml`` with ``sphere = --sphere`` (default 20,000) kappa directions
x eps in {0.1, 0.2} = 40,000 points, written to a temporary folder (its chunk size kept: 500).  Each run is
a fresh subprocess of the ``trident`` console script next to the running ``python`` (``--json
--no-record``, the atlas recording is not part of the goal), timed by its wall time: interpreter start,
imports, the Dask cluster's start and stop, the workers' numba cache load, the compute and the Parquet
assembly are all in it.  One untimed warm-up run first (it fills each worker's numba cache after a fresh
install).  Rows are taken in turn, one of each per round, rotated.

a. ``trident sweep`` on a local cluster, 2 workers (the default on 2 cores): points/min of the whole command.
   Goal >= 10^6 points/min, least accepted 2x10^5.
b. ``--workers 1`` against ``--workers 2``: ``timing.compute_s`` of the JSON.  Goal >= 1.8x, least 1.6x.
   Each round also times the same chunks without Dask (one process, then two at once taking chunks from a
   shared counter: the machine's own ceiling in that round), because this 2-core VM's speed drifts: either
   core can run 1.5x slower for seconds at a time (other guests on the host).
c. ``--scheduler tcp://127.0.0.1:PORT`` on a ``dask scheduler`` and two ``dask worker --nthreads 1`` processes
   started here (random free ports, NUMBA_NUM_THREADS=1, stopped in ``finally``): the same table (Parquet
   files compared, data and metadata) and the time against the local cluster's.  Goal within 20%, least 30%.
d. Resume: a run is sent SIGINT once some chunks are in ``<out>.parts/``; it must exit 130; ``--resume``
   then computes only the missing chunks (``computed`` / ``reused`` of its JSON against the parts left)
   and ends with the identical table.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _report import table  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ATLAS = ROOT / "scenarios" / "atlas_paper_kappa.toml"


def trident_exe() -> list[str]:
    exe = Path(sys.executable).with_name("trident")
    return [str(exe)] if exe.exists() else [shutil.which("trident") or "trident"]


def dask_exe() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "distributed.cli.dask_scheduler"]


def machine() -> str:
    import datetime
    import platform

    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name")), "?")
    except Exception:
        model = "?"
    la = os.getloadavg()
    return (
        f"{model}, {os.cpu_count()} CPUs, load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}; Python "
        f"{platform.python_version()}; {datetime.datetime.now():%Y-%m-%d %H:%M}"
    )


def versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    v = []
    for p in ("trident", "dask", "distributed", "pyarrow", "numba", "numpy"):
        try:
            v.append(f"{p} {version(p)}")
        except PackageNotFoundError:
            v.append(f"{p} -")
    return ", ".join(v)


def write_sweep(folder: Path, sphere: int) -> Path:
    text = ATLAS.read_text()
    text, n = re.subn(r'"gait\.kappa"\s*=\s*\{\s*sphere\s*=\s*\d+', f'"gait.kappa" = {{ sphere = {sphere}', text)
    assert n == 1, "could not set the sphere size in the atlas file"
    assert '"gait.epsilon" = [0.1, 0.2]' in text
    text = text.replace('name = "atlas-paper-kappa"', 'name = "bench-sweep"')
    p = folder / "bench_sweep.toml"
    p.write_text(text)
    return p


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_cmd(sweep: Path, out: Path, *extra: str, keep: bool = False) -> tuple[float, dict, int]:
    """(wall seconds, the --json object, exit code) of one whole command; ``out`` is removed first unless
    ``keep`` (a resumed run needs the table and parts it left)."""
    if out.exists() and not keep:
        out.unlink()
    t = time.perf_counter()
    p = subprocess.run(
        trident_exe() + ["sweep", str(sweep), "--out", str(out), "--json", "--no-record", *extra],
        capture_output=True,
        text=True,
        cwd=out.parent,
    )
    wall = time.perf_counter() - t
    try:
        js = json.loads(p.stdout)
    except json.JSONDecodeError:
        js = {}
    if p.returncode != 0:
        print(f"  {' '.join(extra) or 'command'} failed (exit {p.returncode}): {p.stderr[-2000:]}")
    return wall, js, p.returncode


def same_table(a: Path, b: Path) -> tuple[bool, str]:
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.schema.metadata != tb.schema.metadata:
        return False, "metadata differ"
    if not ta.equals(tb):
        return False, f"data differ ({ta.num_rows} vs {tb.num_rows} rows)"
    return True, f"{ta.num_rows:,} rows x {ta.num_columns} columns identical, metadata too"


class DaskCluster:
    """A `dask scheduler` and n `dask worker --nthreads 1` processes on 127.0.0.1."""

    def __init__(self, n: int, folder: Path):
        self.n, self.folder, self.procs = n, folder, []
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"

    def __enter__(self):
        from trident_cli.sweep import WORKER_ENV

        env = dict(os.environ, **WORKER_ENV)  # as the local cluster's workers get it
        log = open(self.folder / "dask.log", "a")
        try:
            self.procs.append(
                subprocess.Popen(
                    dask_exe()
                    + [
                        "scheduler",
                        "--host",
                        "127.0.0.1",
                        "--port",
                        str(self.port),
                        "--dashboard-address",
                        "127.0.0.1:0",
                        "--no-show",
                    ],
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                    cwd=self.folder,
                    start_new_session=True,
                )
            )
            for _ in range(self.n):
                self.procs.append(
                    subprocess.Popen(
                        dask_exe()
                        + [
                            "worker",
                            self.address,
                            "--nthreads",
                            "1",
                            "--nworkers",
                            "1",
                            "--no-dashboard",
                            "--host",
                            "127.0.0.1",
                            "--local-directory",
                            str(self.folder / "dask-worker-space"),
                        ],
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        env=env,
                        cwd=self.folder,
                        start_new_session=True,
                    )
                )
            from distributed import Client

            with Client(self.address, timeout=30) as c:
                c.wait_for_workers(self.n, timeout=60)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc):
        for p in reversed(self.procs):  # only the processes started here, by their own id
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.procs.clear()


def interrupt_and_resume(sweep: Path, out: Path, min_parts: int, ref: Path) -> dict:
    parts = Path(str(out) + ".parts")
    for q in (out,):
        if q.exists():
            q.unlink()
    if parts.exists():
        shutil.rmtree(parts)
    t = time.perf_counter()
    p = subprocess.Popen(
        trident_exe() + ["sweep", str(sweep), "--out", str(out), "--json", "--no-record"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=out.parent,
    )
    n_seen = 0
    try:
        while p.poll() is None:
            n_seen = len(list(parts.glob("chunk-*.parquet"))) if parts.exists() else 0
            if n_seen >= min_parts:
                p.send_signal(signal.SIGINT)
                break
            time.sleep(0.005)
        so, se = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    t_int = time.perf_counter() - t
    rc1 = p.returncode
    try:
        js1 = json.loads(so)
    except json.JSONDecodeError:
        js1 = {}
    left = sorted(parts.glob("chunk-*.parquet")) if parts.exists() else []
    wall, js2, rc2 = run_cmd(sweep, out, "--resume", keep=True)
    ok, how = same_table(out, ref) if rc2 == 0 else (False, "resume failed")
    return dict(
        seen=n_seen,
        rc1=rc1,
        js1=js1,
        stderr1=se[-500:],
        left=len(left),
        t_int=t_int,
        rc2=rc2,
        js2=js2,
        wall2=wall,
        same=ok,
        how=how,
    )


def med(x):
    return statistics.median(x)


def _evaluate(sweep: str, n_chunks: int, counter, barrier, out) -> None:
    """In a fresh process: chunks taken one at a time from a shared counter and evaluated as a Dask task
    would, timed after a warm-up (the processes start together at the barrier)."""
    from trident_cli import sweep as S  # imports no numba: the environment below is in time for it

    os.environ.update(S.WORKER_ENV)

    spec = S.load_sweep(sweep)
    S.warm_worker(spec)
    barrier.wait()
    t = time.perf_counter()
    while True:
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        if i >= n_chunks:
            break
        a, b = spec.chunk_range(i)
        S.evaluate_chunk(spec.points(a, b))
    out.put(time.perf_counter() - t)


def ceiling(sweep: Path, n_chunks: int) -> tuple[float, float]:
    """The machine's own 2-against-1, without Dask: the chunks in one process, then in two processes at once
    taking chunks from a shared counter (dynamic, as Dask balances them); seconds until the last finished."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    times = []
    for n in (1, 2):
        counter, barrier, out = ctx.Value("i", 0), ctx.Barrier(n), ctx.Queue()
        procs = [ctx.Process(target=_evaluate, args=(str(sweep), n_chunks, counter, barrier, out)) for _ in range(n)]
        for q in procs:
            q.start()
        times.append(max(out.get(timeout=600) for _ in procs))
        for q in procs:
            q.join()
    return times[0], times[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 rounds, one resume trial")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sphere", type=int, default=20_000, help="kappa directions (x 2 epsilons = the points)")
    ap.add_argument("--resume-trials", type=int, default=2)
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder")
    args = ap.parse_args()
    if args.quick:
        args.repeats, args.resume_trials = 2, 1
    print("bench_sweep:", machine())
    print("versions:", versions())
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        sweep = write_sweep(tmp, args.sphere)
        n_pts = 2 * args.sphere
        print(
            f"sweep file {sweep}: atlas_paper_kappa.toml with sphere = {args.sphere:,} x eps in {{0.1, 0.2}} = "
            f"{n_pts:,} points; command: {' '.join(trident_exe())} sweep ... --json --no-record"
        )
        outs = {k: tmp / f"{k}.parquet" for k in ("w2", "w1", "sched", "resume")}
        t = time.perf_counter()
        _, js, rc = run_cmd(sweep, outs["w2"])
        print(f"warm-up run (excluded): {time.perf_counter() - t:.2f} s, exit {rc}, {js.get('message', '')}")
        res = {"local, 2 workers": [], "local, --workers 1": [], "--scheduler, 2 dask workers": []}
        with DaskCluster(2, tmp) as dc:
            print(f"dask scheduler at {dc.address} with 2 workers (--nthreads 1, NUMBA_NUM_THREADS=1)")
            t = time.perf_counter()
            _, js, rc = run_cmd(sweep, outs["sched"], "--scheduler", dc.address, "--workers", "2")
            print(f"warm-up run on the scheduler (excluded): {time.perf_counter() - t:.2f} s, exit {rc}")
            runs = {
                "local, 2 workers": lambda: run_cmd(sweep, outs["w2"], "--workers", "2"),
                "local, --workers 1": lambda: run_cmd(sweep, outs["w1"], "--workers", "1"),
                "--scheduler, 2 dask workers": lambda: run_cmd(
                    sweep, outs["sched"], "--scheduler", dc.address, "--workers", "2"
                ),
            }
            names = list(runs)
            n_chunks = -(-n_pts // 500)
            ceil, pair = [], []
            for r in range(args.repeats):
                got = {}
                for k in names[r % 3 :] + names[: r % 3]:
                    wall, js, rc = runs[k]()
                    if rc == 0:
                        res[k].append(
                            (wall, js["timing"]["compute_s"], js["timing"]["total_s"], js["workers"], js["computed"])
                        )
                        got[k] = js["timing"]["compute_s"]
                c1, c2 = ceiling(sweep, n_chunks)
                ceil.append((c1, c2))
                if "local, 2 workers" in got and "local, --workers 1" in got:
                    pair.append(got["local, --workers 1"] / got["local, 2 workers"])
                print(
                    f"  round {r + 1}/{args.repeats} done, load {os.getloadavg()[0]:.2f}; 2 workers vs 1 this round "
                    f"{pair[-1] if pair else float('nan'):.2f}x; without Dask (the machine) {c1 / c2:.2f}x "
                    f"({c1:.2f} s / {c2:.2f} s)"
                )
        la = os.getloadavg()
        rows = []
        base = med([x[0] for x in res["local, 2 workers"]])
        base_c = med([x[1] for x in res["local, 2 workers"]])
        for k, xs in res.items():
            if not xs:
                rows.append([k, "FAILED"] + [""] * 11)
                continue
            w = [x[0] for x in xs]
            c = [x[1] for x in xs]
            tot = [x[2] for x in xs]
            rows.append(
                [
                    k,
                    f"{med(w):.2f}",
                    f"{min(w):.2f}-{max(w):.2f}",
                    f"{med(tot):.2f}",
                    f"{med([a - b for a, b in zip(w, c)]):.2f}",
                    f"{n_pts / med(w) * 60:,.0f}",
                    f"{n_pts / max(w) * 60:,.0f}-{n_pts / min(w) * 60:,.0f}",
                    f"{med(c):.2f}",
                    f"{min(c):.2f}-{max(c):.2f}",
                    f"{n_pts / med(c):,.0f}",
                    f"{med(w) / base:.2f} / {med(c) / base_c:.2f}",
                    str(xs[0][3]),
                    str(len(xs)),
                ]
            )
        table(
            f"a-c. `trident sweep`, {n_pts:,} points, whole command (subprocess wall time); compute_s from --json "
            f"(load at the end {la[0]:.2f} {la[1]:.2f} {la[2]:.2f})",
            [
                "run",
                "wall s",
                "range",
                "total_s (json)",
                "wall - compute_s",
                "points/min (wall)",
                "range",
                "compute_s",
                "range",
                "points/s (compute)",
                "x local 2 (wall/compute)",
                "workers",
                "runs",
            ],
            rows,
        )
        w1 = [x[1] for x in res["local, --workers 1"]]
        w2 = [x[1] for x in res["local, 2 workers"]]
        ws = [x[0] for x in res["--scheduler, 2 dask workers"]]
        wl = [x[0] for x in res["local, 2 workers"]]
        pairs = pair
        same_s, how_s = same_table(outs["sched"], outs["w2"])
        same_1, how_1 = same_table(outs["w1"], outs["w2"])
        print(f"  tables: --scheduler vs local 2 workers: {how_s}; --workers 1 vs 2: {how_1}")

        print("\nd. resume after SIGINT")
        rrows = []
        rs = []
        for trial in range(args.resume_trials):
            min_parts = 5 + 10 * trial
            r = interrupt_and_resume(sweep, outs["resume"], min_parts, outs["w2"])
            rs.append(r)
            n_chunk = 500
            js2 = r["js2"]
            only_missing = (
                js2.get("reused") == r["left"] * n_chunk and js2.get("computed") == n_pts - r["left"] * n_chunk
            )
            rrows.append(
                [
                    f"trial {trial + 1}: SIGINT at >= {min_parts} parts",
                    f"{r['seen']}",
                    f"{r['rc1']}",
                    f"{r['js1'].get('status', '?')}",
                    f"{r['left']}",
                    f"{js2.get('reused', '?'):,}" if isinstance(js2.get("reused"), int) else "?",
                    f"{js2.get('computed', '?'):,}" if isinstance(js2.get("computed"), int) else "?",
                    "yes" if only_missing else "NO",
                    f"{r['rc2']}",
                    "yes" if r["same"] else f"NO ({r['how']})",
                    f"{r['wall2']:.2f}",
                ]
            )
        table(
            "d. interrupted (SIGINT) then --resume",
            [
                "trial",
                "parts seen",
                "exit",
                "status",
                "parts left",
                "reused",
                "computed",
                "only missing",
                "resume exit",
                "identical table",
                "resume wall s",
            ],
            rrows,
        )
        print("\nIssue 10 goals:")
        pm = n_pts / med(wl) * 60
        print(
            f"  a. whole command, local cluster, 2 workers, {n_pts:,} points: {pm:,.0f} points/min (range "
            f"{n_pts / max(wl) * 60:,.0f}-{n_pts / min(wl) * 60:,.0f}); goal >= 1,000,000: "
            f"{'met' if pm >= 1e6 else 'MISSED'}; least 200,000: {'met' if pm >= 2e5 else 'MISSED'}"
        )
        sp = med(w1) / med(w2)
        cr = [a / b for a, b in ceil]
        print(
            f"  b. 2 workers vs 1 on compute_s: {sp:.2f}x (ratio of the medians; per round {min(pairs):.2f}-"
            f"{max(pairs):.2f}, median {med(pairs):.2f}x); goal >= 1.8x: {'met' if sp >= 1.8 else 'MISSED'}; least "
            f"1.6x: {'met' if sp >= 1.6 else 'MISSED'}.  The same chunks without Dask, 2 processes vs 1 (what the "
            f"machine gave in those rounds): median {med(cr):.2f}x, {min(cr):.2f}-{max(cr):.2f}; best-of-rounds "
            f"times: trident {min(w1) / min(w2):.2f}x, without Dask {min(a for a, _ in ceil) / min(b for _, b in ceil):.2f}x"
        )
        rel = med(ws) / med(wl)
        relc = med([x[1] for x in res["--scheduler, 2 dask workers"]]) / med(w2)
        print(
            f"  c. --scheduler: same table: {same_s}; wall {rel:.2f}x the local cluster's (compute_s {relc:.2f}x); "
            f"goal within 20% (at most 1.2x): {'met' if rel <= 1.2 else 'MISSED'}; least 30%: "
            f"{'met' if rel <= 1.3 else 'MISSED'} (faster counts as within)"
        )
        ok = all(r["rc1"] == 130 and r["same"] for r in rs)
        print(f"  d. resume: exit 130 on SIGINT and identical table in every trial: {ok}")
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
