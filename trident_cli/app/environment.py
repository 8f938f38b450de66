"""The one check of the environment variables a command depends on, where the command starts.

A variable the libraries cannot use either stops them half-way (``NUMBA_NUM_THREADS=0`` raises inside
numba's import: exit 70 before this check; a bad Dask setting fails in the workers after the table's
folder is made) or is ignored with a warning nobody asked for.  Each command calls :func:`check` with what
it uses, before it imports those libraries; a bad value is :class:`~trident_cli.core.errors.InvalidInput`
(exit 2, one paragraph naming the variable, its value and the fix).

======================================  ==========================  =========================================
variable                                checked for                 must be
======================================  ==========================  =========================================
``NUMBA_NUM_THREADS``                   numba (every run)           a whole number >= 1
``NUMBA_THREADING_LAYER``               numba                       one of numba's layers (:data:`LAYERS`) that
                                                                    loads here (tbb, omp: their libraries)
``NUMBA_CACHE_DIR``, when set by you    numba                       a folder that exists or can be made, and
                                                                    takes files (else numba silently caches
                                                                    elsewhere, or compiles on every run)
any other ``NUMBA_*`` numba reads       numba                       a value numba can parse (its "could not be
                                                                    parsed" warning becomes the error)
``TMPDIR``                              sweep, figures              empty (unset), or an existing folder that
                                                                    takes files (else Python silently uses
                                                                    another)
``DASK_TEMPORARY_DIRECTORY``            sweep                       a folder that exists or can be made, and
                                                                    takes files
``DASK_*`` of Dask's memory fractions   sweep                       a number from 0 to 1, or False
(``..._MEMORY__TARGET``, ``SPILL``,
``PAUSE``, ``TERMINATE``)
any other ``DASK_*`` of a known key     sweep                       of the kind of Dask's default: a number, a
                                                                    time ("30s"), a section (not one value);
                                                                    None and False pass (Dask's "off")
``DASK_CONFIG`` (and Dask's YAML files)  sweep                       files Dask can read (a malformed one makes
                                                                    Dask's import fail)
the same Dask keys in its YAML files     sweep                       the same rules (the file is named)
(``$DASK_CONFIG``, ``~/.config/dask``)
``MPLBACKEND``                          figures, ``--figure``       a matplotlib backend (matplotlib's import
                                                                    fails otherwise)
``RERUN``                               a recording or a live       not off (``0``, ``false``, ``off``: Rerun
                                        stream                      writes nothing, found only after the run)
======================================  ==========================  =========================================
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from trident_cli.core.errors import InvalidInput

#: What a command may use: "numba" (every command that computes), "dask" (sweep), "figures", "tmp", "rerun" (a
#: recording or a live stream).
USES = ("numba", "dask", "figures", "tmp", "rerun")
#: Values of RERUN that turn Rerun off (re_sdk's own test: lower case, not trimmed).
RERUN_OFF = ("0", "false", "off")
#: numba's threading layers (numba.core.config; "default" lets numba choose).
LAYERS = ("default", "safe", "forksafe", "threadsafe", "tbb", "omp", "workqueue")
#: Dask settings that are fractions of a worker's memory limit (or False: off).
DASK_FRACTIONS = (
    "distributed.worker.memory.target",
    "distributed.worker.memory.spill",
    "distributed.worker.memory.pause",
    "distributed.worker.memory.terminate",
)


def check(*uses: str) -> None:
    """Refuse (:class:`~trident_cli.core.errors.InvalidInput`) a variable that ``uses`` depends on and that cannot be
    used; see the module docstring's table."""
    unknown = set(uses) - set(USES)
    if unknown:  # pragma: no cover - a caller's typo
        raise ValueError(f"unknown uses {sorted(unknown)}")
    if "tmp" in uses:
        _check_tmpdir()
    if "numba" in uses:
        _check_numba()
    if "dask" in uses:
        _check_dask()
    if "figures" in uses:
        _check_mplbackend()
    if "rerun" in uses and os.environ.get("RERUN", "").lower() in RERUN_OFF:
        raise _bad(
            "RERUN",
            "it turns Rerun off, so no recording could be written or streamed",
            "Pass --no-record to run without a recording (and without --spawn, --connect, --serve)",
        )


def _bad(name: str, why: str, fix: str = "", value: str | None = None) -> InvalidInput:
    value = os.environ.get(name, "") if value is None else value
    shown = value if len(value) <= 80 else value[:60] + "…"
    return InvalidInput(
        f"the environment variable {name}={shown!r}: {why}. {fix or 'Fix it'}, or unset it (unset {name})."
    )


def _folder_problem(path: str, make: bool) -> str | None:
    """Why ``path`` cannot hold new files (None when it can); ``make``: a missing folder may be made."""
    p = Path(path)
    if not path:
        return "it is empty"
    try:
        if p.exists() and not p.is_dir():
            return "it is not a folder"
        if not p.exists():
            if not make:
                return "the folder does not exist"
            p.mkdir(parents=True, exist_ok=True)
        probe = p / f".trident-probe-{os.getpid()}"
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        return f"it cannot hold new files ({e.strerror or e})"
    return None


def _check_tmpdir() -> None:
    if os.environ.get("TMPDIR"):  # empty is unset, to Python and POSIX alike
        why = _folder_problem(os.environ["TMPDIR"], make=False)
        if why:
            raise _bad(
                "TMPDIR",
                f"{why}; Python would silently use another folder for temporary files",
                "Point it to an existing writable folder",
            )


def _default_cache_dir() -> str:
    """trident's numba cache folder when NUMBA_CACHE_DIR is not set (:func:`trident_cli.cache_dir`)."""
    from trident_cli.core.meta import cache_dir

    saved = os.environ.pop("NUMBA_CACHE_DIR", None)
    try:
        return cache_dir()
    finally:
        if saved is not None:
            os.environ["NUMBA_CACHE_DIR"] = saved


#: The NUMBA_* variables checked here by value; any other one is checked by numba's own parser (its import).
_NUMBA_CHECKED = {"NUMBA_NUM_THREADS", "NUMBA_THREADING_LAYER", "NUMBA_CACHE_DIR"}


def _check_numba() -> None:
    n = os.environ.get("NUMBA_NUM_THREADS")
    if n is not None:
        try:
            ok = int(n.strip()) >= 1
        except ValueError:
            ok = False
        if not ok:
            raise _bad(
                "NUMBA_NUM_THREADS",
                "numba's thread count must be a whole number of at least 1",
                "Give e.g. NUMBA_NUM_THREADS=1",
            )
    layer = os.environ.get("NUMBA_THREADING_LAYER")
    if layer is not None and layer.strip().lower() not in LAYERS:
        raise _bad("NUMBA_THREADING_LAYER", f"numba knows the threading layers {', '.join(LAYERS)}")
    if layer is not None and layer.strip().lower() in _LAYER_MODULES:
        _check_layer_installed(layer.strip().lower())
    cache = os.environ.get("NUMBA_CACHE_DIR")
    if cache and os.path.abspath(cache) != os.path.abspath(_default_cache_dir()):  # set by the user
        why = _folder_problem(cache, make=True)
        if why:
            raise _bad(
                "NUMBA_CACHE_DIR",
                f"{why}; numba would silently cache trident's code elsewhere (inside the "
                "installed package) or compile it again on every run (20-40 s)",
                "Point it to a writable folder",
            )
    if not set(k for k in os.environ if k.startswith("NUMBA_")) - _NUMBA_CHECKED:
        return  # nothing else for numba to parse: a run that compiles nothing need not import it
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            import numba  # noqa: F401 - numba reads its NUMBA_* variables when it is first imported
        except ValueError as e:  # pragma: no cover - the checks above cover the values known to raise
            raise InvalidInput(f"numba refuses its environment ({e}); check the NUMBA_* variables.") from None
    for w in caught:
        text = str(w.message)
        if text.startswith("Environment variable '"):
            name = text.split("'")[1]
            raise _bad(name, "numba cannot parse this value, and would silently use its default")
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)  # the others, as numba gave them


#: The threading layers that are libraries of their own, and the numba module that loads each (it fails to import
#: where the library is missing: then every parallel kernel, a sweep's among them, fails mid-run).
_LAYER_MODULES = {
    "tbb": "numba.np.ufunc.tbbpool",
    "omp": "numba.np.ufunc.omppool",
    "workqueue": "numba.np.ufunc.workqueue",
}


def _check_layer_installed(layer: str) -> None:
    import importlib

    try:
        importlib.import_module(_LAYER_MODULES[layer])
    except (ImportError, OSError, ValueError) as e:
        raise _bad(
            "NUMBA_THREADING_LAYER",
            f"numba cannot load the {layer} threading layer here ({e})",
            "Install it (e.g. pip install tbb for tbb) or choose another layer",
        ) from None


def _dask_settings() -> list[tuple[str, str, object]]:
    """(variable, Dask key, value) for every DASK_* variable, the key in Dask's own spelling."""
    import dask.config as dc

    out = []
    for name in sorted(k for k in os.environ if k.startswith("DASK_")):
        nested = dc.collect_env({name: os.environ[name]})
        key, value = [], nested
        while isinstance(value, dict) and len(value) == 1:
            k, value = next(iter(value.items()))
            key.append(k)
        out.append((name, ".".join(key), value))
    return out


def _dask_default(key: str, defaults: dict):
    """Dask's default of ``key`` (with "_" and "-" alike, as Dask matches them), or a marker when unknown."""
    node = defaults
    for part in key.split("."):
        if not isinstance(node, dict):
            return _UNKNOWN
        for cand in (part, part.replace("_", "-"), part.replace("-", "_")):
            if cand in node:
                node = node[cand]
                break
        else:
            return _UNKNOWN
    return node


_UNKNOWN = object()


def _check_dask() -> None:
    try:  # Dask reads its YAML files (~/.config/dask, $DASK_CONFIG) when it is first imported
        import dask.config as dc
        import distributed  # noqa: F401 - registers distributed's defaults with dask.config
    except ValueError as e:
        raise _bad(
            "DASK_CONFIG",
            f"Dask cannot read its configuration ({e})",
            "Fix the file it names",
            value=os.environ.get("DASK_CONFIG", "(not set: ~/.config/dask)"),
        ) from None
    from dask.utils import parse_timedelta

    defaults = dc.merge(*dc.defaults)
    for name, key, value in _dask_settings():
        why = _dask_problem(key, value, defaults, parse_timedelta)
        if why:
            raise _bad(name, why, "Point it to a writable folder" if "temporary-directory" in why else "")
    for path, key, value in _dask_file_settings(dc):
        why = _dask_problem(key, value, defaults, parse_timedelta)
        if why:
            raise InvalidInput(
                f"Dask's configuration file {path}: the setting {key}: {value!r}: {why}. Fix it in "
                "that file, or remove the setting."
            )


def _dask_file_settings(dc) -> list[tuple[str, str, object]]:
    """(file, dotted key, value) for every setting of Dask's YAML files ($DASK_CONFIG, ~/.config/dask, ...), which
    Dask merges under the DASK_* variables: the same keys, the same rules."""
    out = []
    for path, cfg in dc.collect_yaml(dc.paths, return_paths=True):
        stack = [((), cfg)]
        while stack:
            keys, node = stack.pop()
            if isinstance(node, dict) and node:
                stack.extend((keys + (str(k),), v) for k, v in node.items())
            elif keys:
                out.append((str(path), ".".join(keys), node))
    return out


def _dask_problem(key: str, value, defaults: dict, parse_timedelta) -> str | None:
    """Why Dask cannot use ``value`` for ``key`` (None when it can): a folder, a memory fraction, or a value of
    the kind of Dask's default (a number, a time, a section)."""
    canon = key.replace("_", "-")
    default = _dask_default(key, defaults)
    if canon == "temporary-directory":
        why = None if value is None else _folder_problem(str(value), make=True)
        return f"Dask's temporary-directory: {why}" if why else None
    if canon in DASK_FRACTIONS:
        num = isinstance(value, int | float) and not isinstance(value, bool)
        if not (value is False or (num and 0 <= value <= 1)):
            return f"Dask's {canon} is a fraction of a worker's memory limit: a number from 0 to 1, or False (off)"
        return None
    if default is _UNKNOWN or default is None or isinstance(default, bool) or value in (None, False):
        return None  # unknown to Dask, or a switch that may also take a value (max-spill: False or "8GB")
    if isinstance(default, dict):
        if not isinstance(value, dict):
            first = next(iter(default), "KEY")
            return f"Dask's {canon} is a section of settings, not one value; set one of its keys (e.g. {canon}.{first})"
        return None
    if isinstance(default, int | float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"Dask's {canon} is a number (its default is {default})"
        return None
    if isinstance(default, str) and _is_timedelta(default, parse_timedelta):
        if not _is_timedelta(value, parse_timedelta):
            return f"Dask's {canon} is a time, e.g. {default!r}"
    return None


def _is_timedelta(value, parse) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    if not isinstance(value, str) or not any(c.isdigit() for c in value):
        return False
    try:
        parse(value)
    except (ValueError, TypeError, KeyError):
        return False
    return True


def _check_mplbackend() -> None:
    name = os.environ.get("MPLBACKEND")
    if not name:
        return
    saved = os.environ.pop("MPLBACKEND")  # matplotlib validates it on import: validate it here instead
    try:
        from matplotlib import rcsetup

        rcsetup.validate_backend(saved)
    except ImportError:
        return  # no matplotlib: the figure command says so itself
    except ValueError:
        raise _bad(
            "MPLBACKEND",
            "it is not a matplotlib backend (trident draws with Agg and needs none)",
            "Give e.g. MPLBACKEND=agg",
            value=saved,
        ) from None
    finally:
        os.environ["MPLBACKEND"] = saved
