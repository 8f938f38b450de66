"""The version, and where numba caches trident's compiled code (set before numba is first imported)."""

import os
import sys

__version__ = "0.1.0"


def cache_dir() -> str:
    """Where numba caches trident's compiled code: ``$NUMBA_CACHE_DIR`` when set, else the user's cache
    directory by the platform's convention (``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux,
    ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows) under ``trident/numba/<stamp>``
    (:func:`kernel_sources_stamp`).

    Never inside the installed package: a cache there breaks read-only installs, and pip's uninstall
    leaves the folder behind, where it shadows a later editable install as a namespace package.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    home = os.path.expanduser("~")
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or os.path.join(home, "AppData", "Local")
    elif sys.platform == "darwin":
        base = os.path.join(home, "Library", "Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache")
    return os.path.join(base, "trident", "numba", kernel_sources_stamp())


#: The sources of the compiled kernels (relative to the package): every module that numba compiles, and the
#: layout whose constants the kernels read as globals (frozen into the compiled code).  numba checks only the file
#: of the function it loads, not those of the functions compiled into it from other modules.
KERNEL_SOURCES = tuple(
    os.path.join(*m.split("/"))
    for m in (
        "dynamics/_kernels.py",
        "model/_twist.py",
        "maps/_batch.py",
        "maps/_case1.py",
        "maps/_case2.py",
        "maps/_classify.py",
        "maps/_first_order.py",
        "maps/_fold.py",
        "maps/_kernels.py",
        "maps/_layout.py",
        "maps/_posture.py",
    )
)


def kernel_sources_stamp() -> str:
    """A short hash of the size and modification time of every kernel source: the default cache folder's last
    part.  A kernel module that changed alone (a ``git pull`` in an editable install) would otherwise leave the
    cached copies of the kernels that inline it in use, silently stale; with it, any change starts a new folder."""
    import hashlib

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    stamps = []
    for rel in KERNEL_SOURCES:
        try:
            st = os.stat(os.path.join(root, rel))
        except OSError:  # pragma: no cover - an installation without sources
            continue
        stamps.append(f"{rel}:{st.st_size}:{st.st_mtime_ns}")
    return "src-" + hashlib.sha1("\n".join(stamps).encode()).hexdigest()[:12]


def use_cache_dir() -> None:
    # numba reads NUMBA_CACHE_DIR when it is first imported; if it already was, set its config too
    path = cache_dir()
    os.environ["NUMBA_CACHE_DIR"] = path
    cfg = sys.modules.get("numba.core.config")
    if cfg is not None:
        cfg.CACHE_DIR = path
