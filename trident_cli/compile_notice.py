"""One line, once, before trident's compiled (numba) kernels are compiled for this machine.

The library talks to no terminal: the command line installs a hook (:func:`set_hook`) that prints the line
on stderr.  The kernels are compiled only where no cached copy is valid: numba keeps one per source file
under :func:`trident_cli.cache_dir`, as ``<module>.<function>-<line>.py<ver>.nbi`` index files, stale
once the source is newer.  Single runs of the shipped scenarios need none (the closed form runs in numpy);
the general integrator (Case 1, N != 2, schedules) and the batch maps of a sweep do.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Callable

#: Roughly how long a first compilation takes on a 2-core machine (measured by hand; bench/bench_startup.py).
ESTIMATE = {"_kernels": "10-20 s", "_maps_kernels": "20-40 s"}

_hook: Callable[[str], None] | None = None
_said = False


def set_hook(hook: Callable[[str], None] | None) -> None:
    """Where the notice goes (None: nowhere).  The CLI passes a function printing to stderr."""
    global _hook
    _hook = hook


def is_cold(module: str) -> bool:
    """True when numba has no cached copy of ``trident_cli.<module>`` newer than its source."""
    from . import cache_dir

    src = os.path.join(os.path.dirname(__file__), module + ".py")
    try:
        t_src = os.path.getmtime(src)
    except OSError:  # pragma: no cover - an installation without sources
        return False
    pattern = os.path.join(glob.escape(cache_dir()), "trident_cli*", module + ".*.nbi")
    return not any(os.path.getmtime(f) >= t_src for f in glob.glob(pattern))


def before_loading(module: str) -> None:
    """Called before ``trident_cli.<module>`` (a numba module) is first used: say once that it compiles."""
    global _said
    if _hook is None or _said or not is_cold(module):
        return
    _said = True
    from . import cache_dir

    _hook(f"trident: compiling the numerical kernels for this machine (once, about {ESTIMATE.get(module, '20-40 s')} "
          f"on 2 cores; cached in {cache_dir()})")
