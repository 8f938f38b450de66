"""The compile notice (one line, once, only on a cold cache) and the kernel time that reported times leave out."""

from __future__ import annotations

import os
import time

from trident_cli.core import compile_notice


def _fake_cache(tmp_path, module: str, mtime: float) -> None:
    package, leaf = module.rsplit(".", 1)
    d = tmp_path / f"{package}_0123"
    d.mkdir(exist_ok=True)
    f = d / f"{leaf}.some_kernel-12.py311.nbi"
    f.write_bytes(b"")
    os.utime(f, (mtime, mtime))


def test_a_cache_is_cold_until_it_holds_an_index_newer_than_the_source(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    src = os.path.join(os.path.dirname(os.path.dirname(compile_notice.__file__)), "dynamics", "_kernels.py")
    assert compile_notice.is_cold("dynamics._kernels")
    _fake_cache(tmp_path, "dynamics._kernels", os.path.getmtime(src) - 10.0)  # stale: the source changed since
    assert compile_notice.is_cold("dynamics._kernels")
    _fake_cache(tmp_path, "dynamics._kernels", time.time() + 10.0)
    assert not compile_notice.is_cold("dynamics._kernels")
    assert compile_notice.is_cold("maps._kernels")  # another module's index does not count


def test_the_notice_is_one_line_once_and_only_with_a_hook(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compile_notice, "_said", False)
    lines: list[str] = []
    compile_notice.set_hook(None)
    compile_notice.before_loading("dynamics._kernels")  # no hook: nothing, and nothing used up
    try:
        compile_notice.set_hook(lines.append)
        compile_notice.before_loading("dynamics._kernels")
        compile_notice.before_loading("maps._kernels")
    finally:
        compile_notice.set_hook(None)
    assert len(lines) == 1 and "\n" not in lines[0] and "compiling" in lines[0] and str(tmp_path) in lines[0]


def test_loading_a_kernel_is_counted_as_kernel_time_and_a_loaded_kernel_is_not():
    import subprocess
    import sys

    code = """
import numpy as np
from trident_cli.core import compile_notice
from trident_cli.maps import joint_maps as maps
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry
xi = np.array([np.pi / 2, 0, -np.pi / 2, 0, 0, 0, 0, 0, 0.0])
gait = Gait([0.3, -0.2, 0.1], [0.1, 0.25, -0.3], 0.17, 1.1)
k0 = compile_notice.kernel_seconds()
maps.gait_maps(Geometry(), xi, gait)  # the numpy route: no kernel
k1 = compile_notice.kernel_seconds()
maps.gait_maps(Geometry(), xi, gait, route="compiled")  # imports numba, loads (or compiles) the kernel
k2 = compile_notice.kernel_seconds()
maps.gait_maps(Geometry(), xi, gait, route="compiled")  # loaded: nothing more
k3 = compile_notice.kernel_seconds()
print(k0, k1, k2, k3)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    k0, k1, k2, k3 = map(float, out.split())
    assert k0 == k1 == 0.0 and k2 > 0.0 and k3 == k2


def test_a_local_sweep_cluster_says_once_that_its_workers_compile_on_a_cold_cache(tmp_path, monkeypatch):
    """The local workers share this process's cache: a cold one means they compile before the first chunk, which
    the caller says before the cluster starts (a cluster named by --scheduler has its own cache: nothing said)."""
    from trident_cli.sweep import cluster as sweep_cluster

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compile_notice, "_said", False)
    lines: list[str] = []
    compile_notice.set_hook(lines.append)
    try:
        with sweep_cluster._Cluster(None, 1, "the sweep file"):
            pass
        with sweep_cluster._Cluster(None, 1, "the sweep file"):
            pass
    finally:
        compile_notice.set_hook(None)
    assert len(lines) == 1 and "compiling" in lines[0] and str(tmp_path) in lines[0]


def test_the_default_cache_folder_follows_every_kernel_source(tmp_path, monkeypatch):
    """numba checks only the source file of the kernel it loads, not of the kernels compiled into it from other
    modules: a change to one of those (an editable install after `git pull`) must not reuse the stale copy."""
    from trident_cli.core import meta

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    before = meta.cache_dir()
    assert before.startswith(str(tmp_path / "trident" / "numba" / "src-"))
    root = os.path.dirname(os.path.dirname(meta.__file__))
    callee = os.path.join(root, "maps", "_case2.py")  # inlined into maps/_kernels.py's and maps/_batch.py's kernels
    st = os.stat(callee)
    try:
        os.utime(callee, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
        assert meta.cache_dir() != before
    finally:
        os.utime(callee, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert meta.cache_dir() == before


def test_the_stamp_covers_every_module_numba_compiles():
    """Every module that imports numba (and the layout its kernels read as constants) is in KERNEL_SOURCES, so
    that a change to any of them starts a new cache folder; and nothing else is, so that other edits keep it."""
    import ast
    from pathlib import Path

    from trident_cli.core import meta

    root = Path(meta.__file__).resolve().parents[1]
    compiled = set()
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            if any(n == "numba" or n.startswith("numba.") for n in names) and node.col_offset == 0:
                compiled.add(str(path.relative_to(root)))
    assert compiled | {os.path.join("maps", "_layout.py")} == set(meta.KERNEL_SOURCES)
