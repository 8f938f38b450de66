"""The version, and where numba caches trident's compiled code (set before numba is first imported)."""

import os
import sys

__version__ = "0.1.0"


def cache_dir() -> str:
    """Where numba caches trident's compiled code: ``$NUMBA_CACHE_DIR`` when set, else the user's cache
    directory by the platform's convention (``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux,
    ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows) under ``trident/numba``.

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
    return os.path.join(base, "trident", "numba")


def use_cache_dir() -> None:
    # numba reads NUMBA_CACHE_DIR when it is first imported; if it already was, set its config too
    path = cache_dir()
    os.environ["NUMBA_CACHE_DIR"] = path
    cfg = sys.modules.get("numba.core.config")
    if cfg is not None:
        cfg.CACHE_DIR = path
