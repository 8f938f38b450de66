"""One line, once, before trident's compiled (numba) kernels are compiled for this machine; and how long
loading and compiling them took, so that reported times can leave it out (:func:`kernel_seconds`).

The library talks to no terminal: the command line installs a hook (:func:`set_hook`) that prints the line
on stderr.  The kernels are compiled only where no cached copy is valid: numba keeps one per source file
under :func:`trident_cli.cache_dir`, as ``<package>_<hash>/<module>.<function>-<line>.py<ver>.nbi`` index files, stale
once the source is newer.  Single runs of the shipped scenarios need none (the closed form runs in numpy);
the general integrator (Case 1, N != 2, schedules) and the batch maps of a sweep do.
"""

from __future__ import annotations

import glob
import os
import time
from collections.abc import Callable

#: Roughly how long a first compilation takes on a 2-core machine (measured by hand; bench/bench_startup.py).
ESTIMATE = {"dynamics._kernels": "10-20 s", "maps._kernels": "20-40 s"}

_hook: Callable[[str], None] | None = None
_said = False
_spent = [0.0]  #: seconds spent importing kernel modules and inside numba's compiler lock (loads and compiles)


def _lock_timer():
    """A numba event listener: the time spent inside the (re-entrant) compiler lock, outermost holds only.
    numba takes that lock to load a cached kernel and to compile one."""
    import numba.core.event as ev

    class LockTimer(ev.Listener):
        depth, t0 = 0, 0.0

        def on_start(self, event) -> None:
            if self.depth == 0:
                self.t0 = time.perf_counter()
            self.depth += 1

        def on_end(self, event) -> None:
            self.depth -= 1
            if self.depth == 0:
                _spent[0] += time.perf_counter() - self.t0

    return LockTimer()


def kernel_seconds() -> float:
    """Seconds this process has spent so far loading (from numba's cache) or compiling trident's kernels:
    reported run times subtract the difference over the run."""
    return _spent[0]


def loaded(module: str, import_s: float) -> None:
    """Called once ``trident_cli.<module>`` is imported (in ``import_s`` seconds): count that, and from now on
    the time numba holds its compiler lock."""
    _spent[0] += import_s
    if not _installed:
        import numba.core.event as ev

        ev.register("numba:compiler_lock", _lock_timer())
        _installed.append(True)


_installed: list = []


def set_hook(hook: Callable[[str], None] | None) -> None:
    """Where the notice goes (None: nowhere).  The CLI passes a function printing to stderr."""
    global _hook
    _hook = hook


def is_cold(module: str) -> bool:
    """True when numba has no cached copy of ``trident_cli.<module>`` newer than its source."""
    from trident_cli.core.meta import cache_dir

    package, leaf = module.rsplit(".", 1)
    src = os.path.join(os.path.dirname(os.path.dirname(__file__)), *module.split(".")) + ".py"
    try:
        t_src = os.path.getmtime(src)
    except OSError:  # pragma: no cover - an installation without sources
        return False
    # numba's folder for a source file's cached copies: "<its folder's name>_<sha1 of the folder's path>"
    pattern = os.path.join(glob.escape(cache_dir()), package.rsplit(".", 1)[-1] + "_*", leaf + ".*.nbi")
    return not any(os.path.getmtime(f) >= t_src for f in glob.glob(pattern))


def before_loading(module: str) -> None:
    """Called before ``trident_cli.<module>`` (a numba module) is first used: say once that it compiles."""
    global _said
    if _hook is None or _said or not is_cold(module):
        return
    _said = True
    from trident_cli.core.meta import cache_dir

    _hook(
        f"trident: compiling the numerical kernels for this machine (once, about {ESTIMATE.get(module, '20-40 s')} "
        f"on 2 cores; cached in {cache_dir()})"
    )
