"""trident: model, Lie brackets, gait design and limit-cycle analysis of the double-linked trident snake robot.

The public API lives in the submodules (import them directly; nothing heavy is imported here so
that the command line starts fast):

* :mod:`trident_cli.geometry`   robot dimensions and body-frame placement of links and wheels
* :mod:`trident_cli.kinematics` A(phi), B(phi), the fields g (Case 1) and h (Case 2), singular postures
* :mod:`trident_cli.lie`        exact Lie brackets and the LARC rank test (eq. (10))
* :mod:`trident_cli.gait`       gaits (eq. (11), (14)), kappa <-> (K1, K2) (eq. (18)), the area rule
* :mod:`trident_cli.simulate`   the simulator (closed-form or general route) and its named result
* :mod:`trident_cli.maps`       the exact one-cycle joint maps in closed form, every exact orbit, the batch engine
* :mod:`trident_cli.stability`  first-order equilibria, Newton shooting, Floquet multipliers
* :mod:`trident_cli.control`    Procedure 1 (translate) and Procedure 2 / the exact reshape (arrays in, dataclasses out)
* :mod:`trident_cli.runs`       the application layer: a scenario in, a named run result out
* :mod:`trident_cli.sweep`      sweeps of the gait space on Dask, to Parquet
* :mod:`trident_cli.record`, :mod:`trident_cli.figures`  Rerun recordings and live streams; publication figures
"""

import os as _os
import sys as _sys

__version__ = "0.1.0"


def cache_dir() -> str:
    """Where numba caches trident's compiled code: ``$NUMBA_CACHE_DIR`` when set, else the user's cache
    directory by the platform's convention (``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux,
    ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows) under ``trident/numba``.

    Never inside the installed package: a cache there breaks read-only installs, and pip's uninstall
    leaves the folder behind, where it shadows a later editable install as a namespace package.
    """
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return _os.environ["NUMBA_CACHE_DIR"]
    home = _os.path.expanduser("~")
    if _sys.platform == "win32":
        base = _os.environ.get("LOCALAPPDATA") or _os.path.join(home, "AppData", "Local")
    elif _sys.platform == "darwin":
        base = _os.path.join(home, "Library", "Caches")
    else:
        base = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(home, ".cache")
    return _os.path.join(base, "trident", "numba")


def _use_cache_dir() -> None:
    # numba reads NUMBA_CACHE_DIR when it is first imported; if it already was, set its config too
    path = cache_dir()
    _os.environ["NUMBA_CACHE_DIR"] = path
    cfg = _sys.modules.get("numba.core.config")
    if cfg is not None:
        cfg.CACHE_DIR = path


_use_cache_dir()
