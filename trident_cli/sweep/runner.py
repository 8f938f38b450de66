"""Sweeps: a stability atlas of the gait space, computed in chunks on Dask.

A sweep file is a scenario file (every scenario key keeps its meaning: the robot, the initial state
and the gait are the *base point*) plus a ``[sweep]`` table that says which keys vary::

    [sweep]
    mode = "translate"        # Case 2 (u = root rates); "reshape": Case 1
    chunk = 2000              # points per chunk (a part file; a task runs one or more chunks)
    [sweep.axes]              # the cartesian product of the axes, in file order (the last varies fastest)
    "gait.epsilon" = [0.1, 0.2]
    "gait.kappa" = { sphere = 500, norm = 0.478 }       # Fibonacci directions on |kappa| = norm
    "initial.shape.0" = { linspace = [-1.0, 1.0, 21] }  # or logspace = [a, b, n] (a to b, geometric)
    "robot.link_length" = [1.5, 2.0, 3.0]

or ``[sweep.random]`` with ``samples``, ``seed`` and ``"key" = [low, high]`` (uniform), ``"gait.kappa" =
{ sphere = "random", norm = r }`` (uniform directions).  Point ``i`` of a random sweep depends only on
(seed, key, i), never on the chunk size or the workers.

Each point's gait is the canonical (K1, K2) of its kappa (:func:`trident_cli.model.gait.canonical_K`, here
evaluated on arrays by :func:`canonical_K_batch`, bit for bit the same) unless K1 and K2 are given
explicitly.  The points of a chunk are generated on the worker (:meth:`SweepSpec.points`) and analysed by
one evaluator (:func:`evaluate_chunk`, on :func:`trident_cli.maps.joint_maps.analyze_batch`), which returns a
:class:`pyarrow.Table` with the columns of :meth:`SweepSpec.schema`.

:func:`run_sweep` submits the chunks as Dask futures, one or more chunks per task (:func:`task_size`:
guided self-scheduling, so that Dask's cost per task stays small and the workers finish together), at
most a few tasks per worker in flight; it consumes them with ``as_completed``, and each finished chunk is
written at once to ``<out>.parts/`` (temporary file + rename) by the worker or, when the worker does not
share this file system, here.  The parts carry the SHA-256 of the sweep file's text, their chunk's point range
and page checksums; ``resume=True`` refuses a changed file and reuses only the parts that prove to be their
chunk (:func:`_check_part`: read whole, metadata, columns, point indices and swept values), computing the others
again.  Only regular files are opened there (never a FIFO or a device), only the sweep's own names are removed,
and the folder is locked (:class:`PartsLock`) while a sweep writes into it.  When every chunk is done the final
Parquet file is assembled from the parts in chunk order (one row group per chunk) under a temporary name and
renamed; the parts are then removed.  The table is therefore the same, row for row, however many workers ran
it and in whatever order.

This module installs no signal handlers: ``cancel`` is a callable the caller sets (e.g. on Ctrl-C), and
``stage`` tells the caller when an exception raised into the main thread is safe; a ``KeyboardInterrupt``
keeps the finished parts and propagates.
"""

from __future__ import annotations

import contextlib
import copy
import difflib
import errno
import hashlib
import json
import logging
import math
import os
import re
import shutil
import stat
import threading
import time
import tomllib
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Self

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    WithJsonSchema,
)

from trident_cli.app.scenario import (
    Angle,
    GaitTable,
    KappaTable,
    Robot,
    Scenario,
    ScenarioError,
    parse_scenario,
)
from trident_cli.core import compile_notice
from trident_cli.model.geometry import DEFAULT_WIDTH_FRACTION

#: A sweep with more points than this needs ``force=True``.
MAX_POINTS = 10**9
#: The most values one axis may hold.  An axis' values are built in memory when the file is read (and sent to
#: every worker): 10^7 is 80 MB for a scalar axis, 240 MB for a sphere of kappa directions.  The sizes are
#: counted from the file, before any axis is built.
MAX_AXIS_VALUES = 10**7
#: The most chunks a sweep may have, even with ``force=True``: the caller keeps one entry per chunk in memory.
MAX_CHUNKS = 10**7
#: The most points of any sweep (the point index is an int64).
MAX_ANY_POINTS = 2**62
#: Points of a random sweep are drawn in blocks of this size, each from its own seeded generator.
RANDOM_BLOCK = 4096
#: Default points per task.
DEFAULT_CHUNK = 2000

STATUS_NAMES = ("ok", "singular", "invalid")
#: The branch-map classes of trident_cli.maps.joint_maps, by integer code (read from maps when it names them).
DEFAULT_BRANCH_CLASSES = ("hyperbolic", "parabolic", "elliptic", "identity")


def _version() -> str:
    from trident_cli.core.meta import __version__

    return __version__


# ---------------------------------------------------------------------------------------------
# the [sweep] table (pydantic: strict, unknown keys are errors); the axes are parsed by key below


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True, strict=True)


_AXIS_SCHEMA = {
    "description": "an axis: a list of values, {linspace = [a, b, n]} (n values from a to b), {logspace = [a, b, n]} "
    "(n values from a to b evenly spaced on a log scale, a, b > 0), or for gait.kappa "
    "{sphere = n, norm = r} (n Fibonacci directions on the sphere |kappa| = r) or a list of "
    "{k12, k23, k31} tables; gait.K1 / gait.K2 take a list of [3 numbers]",
    "anyOf": [
        {"type": "array", "minItems": 1},
        {
            "type": "object",
            "properties": {"linspace": {"type": "array", "minItems": 3, "maxItems": 3}},
            "required": ["linspace"],
            "additionalProperties": False,
        },
        {
            "type": "object",
            "properties": {"logspace": {"type": "array", "minItems": 3, "maxItems": 3}},
            "required": ["logspace"],
            "additionalProperties": False,
        },
        {
            "type": "object",
            "properties": {
                "sphere": {"type": "integer", "minimum": 1},
                "norm": {"type": "number", "exclusiveMinimum": 0},
            },
            "required": ["sphere", "norm"],
            "additionalProperties": False,
        },
    ],
}
_RANGE_SCHEMA = {
    "description": 'a range [low, high] sampled uniformly, or for gait.kappa {sphere = "random", norm = r} '
    "(directions uniform on the sphere |kappa| = r)",
    "anyOf": [
        {"type": "array", "minItems": 2, "maxItems": 2},
        {
            "type": "object",
            "properties": {"sphere": {"const": "random"}, "norm": {"type": "number", "exclusiveMinimum": 0}},
            "required": ["sphere", "norm"],
            "additionalProperties": False,
        },
    ],
}


class RandomTable(BaseModel):
    """``[sweep.random]``: ``samples`` points, each key drawn uniformly from its range."""

    model_config = ConfigDict(
        extra="allow", allow_inf_nan=False, strict=True, json_schema_extra={"additionalProperties": _RANGE_SCHEMA}
    )

    samples: int = Field(..., ge=1, description="number of random points")
    seed: int = Field(0, ge=0, description="seed of the generator: the same seed gives the same points")


class SweepTable(_Strict):
    """The ``[sweep]`` table of a sweep file: what varies, how the work is split."""

    mode: Literal["translate", "reshape"] | None = Field(
        None,
        description='"translate": Case-2 atlas (u = root rates: hinge cycles, displacement per cycle); '
        '"reshape": Case 1 (u = base velocity: per-cycle shape change). Default: the scenario\'s mode',
    )
    chunk: int = Field(
        DEFAULT_CHUNK,
        ge=1,
        le=10_000_000,
        description="points per chunk: one part file each, the unit of resume and of progress (a Dask "
        "task runs one or more chunks, about half a second of work)",
    )
    axes: Annotated[
        dict[str, Any] | None,
        WithJsonSchema(
            {
                "type": "object",
                "additionalProperties": _AXIS_SCHEMA,
                "description": "dotted scenario key -> axis; the sweep is the cartesian product of the axes",
            }
        ),
    ] = None
    random: RandomTable | None = Field(None, description="instead of axes: random points")


class SweepFile(Scenario):
    """A trident sweep file: a scenario (the base point) plus a ``[sweep]`` table (for the JSON Schema)."""

    sweep: SweepTable


def sweep_schema() -> dict:
    """The JSON Schema of the sweep-file format (for editors; ``trident schema --sweep``)."""
    return SweepFile.model_json_schema()


# ---------------------------------------------------------------------------------------------
# sweepable keys


@dataclass(frozen=True)
class Param:
    """A sweepable dotted key: ``kind`` "scalar" (one float), "kappa" (k12, k23, k31) or "vector" (3 floats)."""

    key: str
    kind: str
    columns: tuple[str, ...]

    @property
    def width(self) -> int:
        return len(self.columns)

    @property
    def adapter(self) -> TypeAdapter:
        """The validator of one value (the scenario field's own type and bounds)."""
        return _ADAPTERS[self.key]


_FLOAT_CFG = ConfigDict(strict=True, allow_inf_nan=False)


def _field_adapter(model: type[BaseModel], name: str) -> TypeAdapter:
    fi = model.model_fields[name]
    return TypeAdapter(Annotated[fi.annotation, fi], config=_FLOAT_CFG)


_ANGLE = TypeAdapter(Angle, config=_FLOAT_CFG)
_FLOAT = TypeAdapter(float, config=_FLOAT_CFG)
_KAPPA = TypeAdapter(KappaTable)
_VEC3 = TypeAdapter(Annotated[list[float], Field(min_length=3, max_length=3)], config=_FLOAT_CFG)

#: Keys that exist in a scenario but are not swept, and why.
_NOT_SWEPT = {
    "robot.links_per_branch": "the sweep analyses the double-linked robot (two links per branch); it is not swept",
    "gait.cycles": "the analysis is per cycle, so gait.cycles is accepted and ignored; it is not swept",
    "gait.centered": "sweeps analyse each gait from the initial posture (no lead-in); gait.centered is not swept",
    "name": "the name is not a number",
    "description": "the description is not a number",
    "mode": "the mode is [sweep] mode, not an axis",
}


def _params(n_shape: int = 6) -> tuple[dict[str, Param], dict[str, TypeAdapter]]:
    p: dict[str, Param] = {}
    ad: dict[str, TypeAdapter] = {}

    def add(key: str, kind: str, columns: tuple[str, ...], adapter: TypeAdapter) -> None:
        p[key] = Param(key, kind, columns)
        ad[key] = adapter

    for name in ("body_radius", "link_length", "wheel_offset", "singularity_threshold", "link_width"):
        add(f"robot.{name}", "scalar", (f"robot.{name}",), _field_adapter(Robot, name))
    for i in range(n_shape):
        add(f"initial.shape.{i}", "scalar", (f"initial.shape.{i}",), _ANGLE)
    for i in range(3):
        add(f"initial.pose.{i}", "scalar", (f"initial.pose.{i}",), _ANGLE)
    for name in ("epsilon", "omega"):
        add(f"gait.{name}", "scalar", (f"gait.{name}",), _field_adapter(GaitTable, name))
    add("gait.kappa", "kappa", ("gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"), _KAPPA)
    for c in ("k12", "k23", "k31"):
        add(f"gait.kappa.{c}", "scalar", (f"gait.kappa.{c}",), _field_adapter(KappaTable, c))
    for K in ("K1", "K2"):
        k = f"gait.{K}"
        add(k, "vector", tuple(f"{k}.{i}" for i in range(3)), _VEC3)
        for i in range(3):
            add(f"{k}.{i}", "scalar", (f"{k}.{i}",), _FLOAT)
    return p, ad


#: The sweepable keys, and the validator of one value of each.
PARAMS, _ADAPTERS = _params()


def _q(key: str) -> str:
    return f'"{key}"'


def _resolve_key(src: str, table: str, key: str) -> Param:
    where = f"`sweep.{table}.{_q(key)}`"
    if key in PARAMS:
        return PARAMS[key]
    if key in _NOT_SWEPT:
        raise ScenarioError(f"{src}: invalid sweep: {where}: {_NOT_SWEPT[key]}. Remove it from [sweep.{table}].")
    parts = key.split(".")
    # an index out of range on a list key (ASCII digits only: str.isdigit also takes other scripts' digits)
    if len(parts) == 3 and re.fullmatch(r"-?[0-9]+", parts[-1]):
        base = ".".join(parts[:2])
        sizes = {"initial.shape": 6, "initial.pose": 3, "gait.K1": 3, "gait.K2": 3}
        if base in sizes and re.fullmatch(r"-?0[0-9]+", parts[-1]):
            raise ScenarioError(
                f"{src}: invalid sweep: {where}: `{parts[-1]}` is not an index: an index is written "
                f"without leading zeros ({base}.{int(parts[-1])})."
            )
        if base in sizes:
            raise ScenarioError(
                f"{src}: invalid sweep: {where}: index {parts[-1]} is out of range: {base} has "
                f"{sizes[base]} entries, indexed 0 to {sizes[base] - 1}."
            )
    if parts[0] in ("translate", "reshape"):
        raise ScenarioError(
            f"{src}: invalid sweep: {where}: a sweep analyses the gaits it is given; "
            f"[{parts[0]}] requests are not swept. Sweep gait.kappa (or gait.K1 / gait.K2) instead."
        )
    close = difflib.get_close_matches(key, list(PARAMS), n=1, cutoff=0.6)
    hint = f" Did you mean `{close[0]}`?" if close else ""
    raise ScenarioError(
        f"{src}: invalid sweep: unknown key {where}.{hint} A key is a dotted scenario key naming a number: "
        "robot.body_radius, robot.link_length, robot.wheel_offset, robot.singularity_threshold, robot.link_width, "
        "initial.shape.0 .. initial.shape.5, initial.pose.0 .. initial.pose.2, gait.epsilon, gait.omega, "
        "gait.kappa (or gait.kappa.k12 / .k23 / .k31), gait.K1 / gait.K2 (or gait.K1.0 ...)."
    )


# ---------------------------------------------------------------------------------------------
# axes


@dataclass(frozen=True)
class Axis:
    """One axis of a product sweep: its key and its values, (n, width)."""

    param: Param
    values: np.ndarray
    spec: str  #: how it was given, for summaries ("list", "linspace", "logspace", "sphere")

    @property
    def size(self) -> int:
        return int(self.values.shape[0])


@dataclass(frozen=True)
class RandomKey:
    """One key of a random sweep: uniform in [low, high] (width 1) or uniform directions (kappa)."""

    param: Param
    low: float = 0.0
    high: float = 0.0
    norm: float | None = None  #: kappa: sphere = "random" on |kappa| = norm


def _verr(src: str, where: str, err: ValidationError, got: Any) -> ScenarioError:
    e = err.errors()[0]
    loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e["loc"])
    msg = e["msg"].removeprefix("Value error, ")
    g = "" if isinstance(got, dict) else f" (got {got!r})"
    return ScenarioError(f"{src}: invalid sweep: `{where}{loc}`: {msg}{g}.")


def _value(src: str, where: str, p: Param, v: Any) -> np.ndarray:
    """One validated axis value as (width,) floats."""
    try:
        if p.kind == "kappa":
            if not isinstance(v, dict):
                raise ScenarioError(
                    f"{src}: invalid sweep: `{where}`: a gait.kappa value is a table "
                    f"{{k12 = ..., k23 = ..., k31 = ...}} (got {v!r})."
                )
            k = _KAPPA.validate_python(v)
            return np.array([k.k12, k.k23, k.k31], dtype=float)
        if p.kind == "vector":
            return np.asarray(p.adapter.validate_python(v), dtype=float)
        return np.array([float(p.adapter.validate_python(v))])
    except ValidationError as err:
        raise _verr(src, where, err, v) from None


_AXIS_FORMS = ("linspace", "logspace", "sphere", "norm")


def _count(src: str, where: str, n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, int):
        raise ScenarioError(f"{src}: invalid sweep: `{where}`: the number of values must be an integer (got {n!r}).")
    if n < 1:
        raise ScenarioError(
            f"{src}: invalid sweep: `{where}`: empty axis: the number of values must be at least 1 (got {n})."
        )
    _check_axis_size(src, where, n)
    return n


def _check_axis_size(src: str, where: str, n: int, total: int | None = None) -> None:
    if n > MAX_AXIS_VALUES:
        of = f" (of the sweep's {total:,} points)" if total is not None else ""
        raise ScenarioError(
            f"{src}: invalid sweep: `{where}`: {n:,} values on one axis{of} is more than the "
            f"{MAX_AXIS_VALUES:,} an axis may hold (its values are kept in memory); use fewer values."
        )


def _axis_size(raw: Any) -> int | None:
    """How many values an axis will have, read from the file without building it (None: malformed, for
    :func:`_parse_axis` to explain)."""
    if isinstance(raw, list):
        return len(raw)
    if not isinstance(raw, dict):
        return None
    if "sphere" in raw:
        n = raw["sphere"]
    elif len(raw) == 1 and next(iter(raw)) in ("linspace", "logspace"):
        spec = next(iter(raw.values()))
        n = spec[2] if isinstance(spec, list) and len(spec) == 3 else None
    else:
        return None
    return n if isinstance(n, int) and not isinstance(n, bool) and n >= 1 else None


def _check_sizes(src: str, axes: dict[str, Any]) -> None:
    """Refuse an axis or a product too large to build, counting the points from the axes' sizes (Python ints)
    before any axis is built: a sweep of 10^27 points is refused at once, not after filling the memory."""
    sizes = {k: _axis_size(v) for k, v in axes.items()}
    total = math.prod(n for n in sizes.values() if n is not None)
    for k, n in sizes.items():
        if n is not None:
            _check_axis_size(src, f"sweep.axes.{_q(k)}", n, total)
    if total > MAX_ANY_POINTS:
        raise ScenarioError(
            f"{src}: invalid sweep: the axes make {total:,} points ("
            + " x ".join(f"{n:,}" for n in sizes.values() if n is not None)
            + f"), more than 2^62 = {MAX_ANY_POINTS:,} (the most any sweep may have); use fewer values."
        )


def fibonacci_sphere(n: int) -> np.ndarray:
    """n unit vectors spread evenly over the sphere (the Fibonacci lattice), (n, 3).

    Point i sits at height z = 1 - (2i + 1)/n and longitude i times the golden angle pi (3 - sqrt 5):
    equal-area bands, each holding one point.
    """
    i = np.arange(n, dtype=float)
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * (np.pi * (3.0 - np.sqrt(5.0)))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _parse_axis(src: str, key: str, raw: Any) -> Axis:
    p = _resolve_key(src, "axes", key)
    where = f"sweep.axes.{_q(key)}"
    if isinstance(raw, list):
        if not raw:
            raise ScenarioError(f"{src}: invalid sweep: `{where}`: empty axis: give at least one value.")
        vals = np.stack([_value(src, f"{where}[{i}]", p, v) for i, v in enumerate(raw)])
        return Axis(p, vals, "list")
    if not isinstance(raw, dict):
        raise ScenarioError(
            f"{src}: invalid sweep: `{where}`: an axis is a list of values, {{linspace = [a, b, n]}}, "
            f"{{logspace = [a, b, n]}}, or for gait.kappa {{sphere = n, norm = r}} (got {raw!r})."
        )
    for k in raw:
        if k not in _AXIS_FORMS:
            close = difflib.get_close_matches(k, _AXIS_FORMS, n=1)
            hint = f" Did you mean `{close[0]}`?" if close else ""
            raise ScenarioError(
                f"{src}: invalid sweep: unknown key `{where}.{k}`.{hint} An axis table is "
                "{linspace = [a, b, n]}, {logspace = [a, b, n]} or {sphere = n, norm = r}."
            )
    if "sphere" in raw or "norm" in raw:
        if p.kind != "kappa":
            raise ScenarioError(
                f"{src}: invalid sweep: `{where}`: sphere = n gives kappa directions; it is for "
                "gait.kappa only. Use a list, linspace or logspace."
            )
        if set(raw) != {"sphere", "norm"}:
            raise ScenarioError(
                f"{src}: invalid sweep: `{where}`: give sphere = n (directions) and norm = r (|kappa|), "
                "and nothing else."
            )
        if raw["sphere"] == "random":
            raise ScenarioError(
                f'{src}: invalid sweep: `{where}.sphere`: sphere = "random" belongs in '
                "[sweep.random]; an axis takes sphere = n (the number of Fibonacci directions)."
            )
        n = _count(src, f"{where}.sphere", raw["sphere"])
        norm = _norm(src, f"{where}.norm", raw["norm"])
        return Axis(p, fibonacci_sphere(n) * norm, "sphere")
    if p.kind != "scalar":
        raise ScenarioError(
            f"{src}: invalid sweep: `{where}`: {key} takes a list of values"
            + (" or {sphere = n, norm = r}" if p.kind == "kappa" else "")
            + ", not linspace/logspace."
        )
    if len(raw) != 1:
        raise ScenarioError(f"{src}: invalid sweep: `{where}`: give one of linspace or logspace.")
    form, spec = next(iter(raw.items()))
    if not isinstance(spec, list) or len(spec) != 3:
        raise ScenarioError(f"{src}: invalid sweep: `{where}.{form}`: give [first, last, count] (got {spec!r}).")
    a = float(_value(src, f"{where}.{form}[0]", p, spec[0])[0])
    b = float(_value(src, f"{where}.{form}[1]", p, spec[1])[0])
    n = _count(src, f"{where}.{form}[2]", spec[2])
    if form == "logspace":
        if not (a > 0 and b > 0):
            raise ScenarioError(
                f"{src}: invalid sweep: `{where}.logspace`: the first and last values must be > 0 "
                f"(got {a!r}, {b!r}); logspace = [a, b, n] spaces n values from a to b on a log scale."
            )
        vals = np.geomspace(a, b, n)
    else:
        vals = np.linspace(a, b, n)
    return Axis(p, vals[:, None], form)


def _norm(src: str, where: str, v: Any) -> float:
    from trident_cli.app.scenario import MAX_KAPPA

    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not v > 0:
        raise ScenarioError(f"{src}: invalid sweep: `{where}`: |kappa| must be a number > 0 (got {v!r}).")
    if v > MAX_KAPPA:  # a direction along an axis puts all of the norm in one kappa entry
        raise ScenarioError(
            f"{src}: invalid sweep: `{where}`: the norm {v!r} is out of bounds: |kappa| must be at most "
            f"{MAX_KAPPA:g}, the bound on a kappa entry (a sphere's directions reach every axis)."
        )
    return float(v)


def _parse_random_key(src: str, key: str, raw: Any) -> RandomKey:
    p = _resolve_key(src, "random", key)
    where = f"sweep.random.{_q(key)}"
    if p.kind == "kappa":
        if not (isinstance(raw, dict) and set(raw) == {"sphere", "norm"} and raw["sphere"] == "random"):
            raise ScenarioError(
                f"{src}: invalid sweep: `{where}`: in [sweep.random], gait.kappa takes "
                f'{{sphere = "random", norm = r}} (got {raw!r}).'
            )
        return RandomKey(p, norm=_norm(src, f"{where}.norm", raw["norm"]))
    if p.kind == "vector":
        raise ScenarioError(
            f"{src}: invalid sweep: `{where}`: sample the components of {key} instead "
            f"({key}.0, {key}.1, {key}.2 = [low, high])."
        )
    if not isinstance(raw, list) or len(raw) != 2:
        raise ScenarioError(f"{src}: invalid sweep: `{where}`: give a range [low, high] (got {raw!r}).")
    lo = float(_value(src, f"{where}[0]", p, raw[0])[0])
    hi = float(_value(src, f"{where}[1]", p, raw[1])[0])
    if not lo <= hi:
        raise ScenarioError(f"{src}: invalid sweep: `{where}`: low ({lo!r}) must not exceed high ({hi!r}).")
    return RandomKey(p, lo, hi)


# ---------------------------------------------------------------------------------------------
# the sweep specification


@dataclass
class Points:
    """The points of one chunk, resolved to the analysis' inputs (arrays with leading dimension P)."""

    case: int
    index: np.ndarray  #: (P,) int64 point indices
    columns: dict[str, np.ndarray]  #: the swept columns, (P,) each, in the table's order
    body_radius: np.ndarray
    link_length: np.ndarray
    wheel_offset: np.ndarray
    threshold: np.ndarray
    xi0: np.ndarray  #: (P, 9)
    K1: np.ndarray  #: (P, 3)
    K2: np.ndarray  #: (P, 3)
    epsilon: np.ndarray
    omega: np.ndarray
    invalid: list  #: (P,) None, or why the point cannot be analysed
    link_width: np.ndarray | None = None  #: (P,) width of a link and its wheel (None: a tenth of each link)

    def __len__(self) -> int:
        return int(self.index.size)


@dataclass
class SweepSpec:
    """A validated sweep file."""

    source: str  #: where it came from (for messages)
    text: str  #: the file's text (its hash guards the parts; it goes into the table's metadata)
    base: Scenario  #: the scenario with the first value of every axis (unswept keys: the base point)
    table: SweepTable
    mode: str  #: "translate" or "reshape"
    axes: list[Axis] = field(default_factory=list)
    random: list[RandomKey] = field(default_factory=list)
    samples: int = 0
    seed: int = 0

    @property
    def name(self) -> str:
        return self.base.name

    @property
    def case(self) -> int:
        return 1 if self.mode == "reshape" else 2

    @property
    def chunk(self) -> int:
        return self.table.chunk

    @property
    def shape(self) -> tuple[int, ...]:
        """Axis sizes (a product sweep), or (samples,) for a random one."""
        return tuple(a.size for a in self.axes) if self.axes else (self.samples,)

    @property
    def n_points(self) -> int:
        return math.prod(self.shape)

    @property
    def n_chunks(self) -> int:
        return -(-self.n_points // self.chunk)

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    @property
    def params(self) -> list[Param]:
        return [a.param for a in self.axes] if self.axes else [r.param for r in self.random]

    @property
    def swept_columns(self) -> list[str]:
        return [c for p in self.params for c in p.columns]

    def chunk_range(self, i: int) -> tuple[int, int]:
        return i * self.chunk, min(self.n_points, (i + 1) * self.chunk)

    # -- points ---------------------------------------------------------------------------------

    def swept_values(self, start: int, stop: int) -> list[np.ndarray]:
        """The swept values of points start..stop-1, one (P, width) array per key."""
        idx = np.arange(start, stop, dtype=np.int64)
        if self.axes:
            multi = np.unravel_index(idx, self.shape) if idx.size else [idx] * len(self.axes)
            return [a.values[m] for a, m in zip(self.axes, multi)]
        out = []
        for j, rk in enumerate(self.random):
            out.append(_random_values(self.seed, j, rk, start, stop))
        return out

    def points(self, start: int, stop: int) -> Points:
        """Points start..stop-1 resolved to the analysis' inputs (vectorised; run on the workers)."""
        sc = self.base
        P = stop - start
        vals: dict[str, np.ndarray] = {}
        for p, v in zip(self.params, self.swept_values(start, stop)):
            vals[p.key] = v

        def scalar(key: str, default: float) -> np.ndarray:
            return vals[key][:, 0].astype(float) if key in vals else np.full(P, float(default))

        def vec(key: str, default) -> np.ndarray:
            out = np.tile(np.asarray(default, dtype=float), (P, 1))
            if key in vals:
                out[:] = vals[key]
            for i in range(out.shape[1]):
                if f"{key}.{i}" in vals:
                    out[:, i] = vals[f"{key}.{i}"][:, 0]
            return out

        r = sc.robot
        body = scalar("robot.body_radius", r.body_radius)
        L = scalar("robot.link_length", r.link_length)
        d = scalar("robot.wheel_offset", r.wheel_offset)
        thr = scalar("robot.singularity_threshold", r.singularity_threshold)
        # an omitted width is a tenth of each point's link (geometry.DEFAULT_WIDTH_FRACTION)
        width = (
            scalar("robot.link_width", r.link_width)
            if r.link_width is not None or "robot.link_width" in vals
            else DEFAULT_WIDTH_FRACTION * L
        )
        shape = vec("initial.shape", sc.initial.shape)
        pose = vec("initial.pose", sc.initial.pose)
        g = sc.gait
        eps = scalar("gait.epsilon", g.epsilon)
        om = scalar("gait.omega", g.omega)
        explicit = g.K1 is not None or any(k.startswith("gait.K") for k in vals)
        if explicit:
            K1 = vec("gait.K1", g.K1)
            K2 = vec("gait.K2", g.K2)
        else:
            base_k = g.kappa or KappaTable()
            kap = vec("gait.kappa", [base_k.k12, base_k.k23, base_k.k31])
            for i, c in enumerate(("k12", "k23", "k31")):
                if f"gait.kappa.{c}" in vals:
                    kap[:, i] = vals[f"gait.kappa.{c}"][:, 0]
            K1, K2 = canonical_K_batch(kap)
        invalid: list = [None] * P
        if any(k.startswith("robot.") for k in vals):
            # the robot's own rules (wheel_offset <= link_length, the lengths' ratio, ...), once per robot
            combos, inv = np.unique(np.stack([body, L, d, thr, width], axis=1), axis=0, return_inverse=True)
            inv = np.asarray(inv).reshape(-1)
            for c, row in enumerate(combos):
                why = _robot_problem(r, row)
                if why is not None:
                    for i in np.flatnonzero(inv == c):
                        invalid[i] = why
        # the gait's loop eps |K| (|K1| = |K2| = sqrt|kappa| for a kappa gait) within the designs' bound
        bound = _loop_bound()
        loop = eps * np.maximum(np.linalg.norm(K1, axis=1), np.linalg.norm(K2, axis=1))
        for i in np.flatnonzero(~(loop <= bound * (1 + 1e-12))):
            if invalid[i] is None:
                invalid[i] = (
                    f"the gait's loop epsilon * |K| = {float(loop[i]):.4g} exceeds {bound:.4g} (pi, the bound "
                    "every design uses): beyond it the small-amplitude analysis does not hold"
                )
        columns: dict[str, np.ndarray] = {}
        for p in self.params:
            v = vals[p.key]
            for j, c in enumerate(p.columns):
                columns[c] = np.ascontiguousarray(v[:, j], dtype=float)
        return Points(
            self.case,
            np.arange(start, stop, dtype=np.int64),
            columns,
            body,
            L,
            d,
            thr,
            np.concatenate([shape, pose], axis=1),
            K1,
            K2,
            eps,
            om,
            invalid,
            width,
        )

    # -- the table --------------------------------------------------------------------------------

    def schema(self):
        """The output table's schema (columns in order, with the sweep text and version as metadata)."""
        return table_schema(self.swept_columns, self.mode, self.metadata())

    def metadata(self) -> dict[bytes, bytes]:
        return {
            b"trident.sweep": self.text.encode("utf-8"),
            b"trident.sweep_sha256": self.hash.encode(),
            b"trident.version": _version().encode(),
            b"trident.mode": self.mode.encode(),
        }

    def describe(self) -> str:
        if self.axes:
            parts = [f"{a.param.key} ({a.size}, {a.spec})" for a in self.axes]
            return " x ".join(parts)
        return f"{self.samples} random samples (seed {self.seed}) of " + ", ".join(r.param.key for r in self.random)


def _loop_bound() -> float:
    """The designs' bound on a gait's loop eps |K| (trident_cli.model.gait.MAX_LOOP; pi)."""
    try:
        from trident_cli.model.gait import MAX_LOOP
    except ImportError:  # pragma: no cover - a gait module without the constant
        return math.pi
    return float(MAX_LOOP)


def _robot_problem(base: Robot, row: np.ndarray) -> str | None:
    """Why a robot (body_radius, link_length, wheel_offset, singularity_threshold[, link_width]) is not valid,
    or None."""
    data = base.model_dump()
    data.update(
        body_radius=float(row[0]),
        link_length=float(row[1]),
        wheel_offset=float(row[2]),
        singularity_threshold=float(row[3]),
    )
    if len(row) > 4:
        data.update(link_width=float(row[4]))
    try:
        Robot.model_validate(data)
    except ValidationError as err:
        e = err.errors()[0]
        return "robot: " + (f"{e['loc'][0]}: " if e["loc"] else "") + e["msg"].removeprefix("Value error, ")
    return None


def _random_values(seed: int, j: int, rk: RandomKey, start: int, stop: int) -> np.ndarray:
    """Values of random key j for points start..stop-1: block b of RANDOM_BLOCK points comes from the
    generator seeded with (seed, j, b), so a point's value does not depend on how the points are chunked."""
    if stop <= start:
        return np.zeros((0, rk.param.width))
    b0, b1 = start // RANDOM_BLOCK, (stop - 1) // RANDOM_BLOCK
    blocks = []
    for b in range(b0, b1 + 1):
        rng = np.random.default_rng([seed, j, b])
        if rk.norm is not None:
            v = rng.standard_normal((RANDOM_BLOCK, 3))
            v *= rk.norm / np.linalg.norm(v, axis=1, keepdims=True)
        else:
            v = (rk.low + (rk.high - rk.low) * rng.random(RANDOM_BLOCK))[:, None]
            v = np.minimum(v, rk.high)
        blocks.append(v)
    allv = np.concatenate(blocks)
    off = start - b0 * RANDOM_BLOCK
    return allv[off : off + (stop - start)]


def canonical_K_batch(kappa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The canonical (K1, K2) of :func:`trident_cli.model.gait.canonical_K` for many kappa = [k12, k23, k31] (P, 3).

    The same operations in the same order on arrays, so the result is bit for bit that of
    ``canonical_K`` (a test checks it); kappa = 0 gives K1 = K2 = 0.
    """
    kappa = np.asarray(kappa, dtype=float).reshape(-1, 3)
    k = [kappa[:, 1], kappa[:, 2], kappa[:, 0]]  # the cross order [k23, k31, k12]
    zero = ~np.any(kappa != 0, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        nk = np.sqrt(k[0] * k[0] + k[1] * k[1] + k[2] * k[2])
        kh = [c / nk for c in k]

        def proj(ref):
            dot = kh[0] * ref[0] + kh[1] * ref[1] + kh[2] * ref[2]
            r = [ref[i] - dot * kh[i] for i in range(3)]
            return r, np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])

        ry, ny = proj([0.0, 1.0, 0.0])
        rx, nx = proj([1.0, 0.0, 0.0])
        use_y = ny >= 1e-12
        r = [np.where(use_y, a, b) for a, b in zip(ry, rx)]
        nr = np.where(use_y, ny, nx)
        s = np.sqrt(nk)
        K1 = [-(s * ri) / nr for ri in r]
        K11 = K1[0] * K1[0] + K1[1] * K1[1] + K1[2] * K1[2]
        cr = [k[1] * K1[2] - k[2] * K1[1], k[2] * K1[0] - k[0] * K1[2], k[0] * K1[1] - k[1] * K1[0]]
        K2 = [c / K11 for c in cr]
    K1a = np.stack(K1, axis=1)
    K2a = np.stack(K2, axis=1)
    K1a[zero] = 0.0
    K2a[zero] = 0.0
    return K1a, K2a


# ---------------------------------------------------------------------------------------------
# loading


def _set_dotted(data: dict, key: str, value: Any) -> None:
    """Put a value at a dotted key of a scenario dict (lists by index, tables created as needed)."""
    parts = key.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if part not in node or not isinstance(node[part], (dict, list)):
            node[part] = [] if nxt.isdigit() else {}
        node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def _default_list(key: str) -> list:
    from trident_cli.app.scenario import Initial

    if key == "initial.shape":
        return list(Initial().shape)
    if key == "initial.pose":
        return list(Initial().pose)
    return [0.0, 0.0, 0.0]


def parse_sweep(data: dict, source: str = "<sweep>", text: str | None = None) -> SweepSpec:
    """Validate a sweep given as a dict (a TOML document); raises :class:`ScenarioError`."""
    src = source
    data = copy.deepcopy(data)
    if text is None:
        text = json.dumps(data, sort_keys=True, default=str)
    raw = data.pop("sweep", None)
    if raw is None:
        raise ScenarioError(
            f"{src}: not a sweep file: no [sweep] table. A sweep file is a scenario plus a [sweep] "
            "table with [sweep.axes] or [sweep.random] (see scenarios/atlas_paper_kappa.toml)."
        )
    if not isinstance(raw, dict):
        raise ScenarioError(f"{src}: invalid sweep: `sweep` must be a table (got {raw!r}).")
    try:
        table = SweepTable.model_validate(raw)
    except ValidationError as err:
        parts = []
        for e in err.errors():
            loc = ".".join(str(x) for x in e["loc"])
            if e["type"] == "extra_forbidden":
                allowed = list(SweepTable.model_fields) if len(e["loc"]) == 1 else ["samples", "seed"]
                close = difflib.get_close_matches(str(e["loc"][-1]), allowed, n=1)
                hint = f" Did you mean `{close[0]}`?" if close else ""
                parts.append(f"unknown key `sweep.{loc}`.{hint} Allowed here: {', '.join(allowed)}.")
            else:
                got = e.get("input")
                g = "" if isinstance(got, dict) or got is None else f" (got {got!r})"
                parts.append(f"`sweep.{loc}`: {e['msg'].removeprefix('Value error, ')}{g}.")
        raise ScenarioError(f"{src}: invalid sweep: " + " ".join(parts)) from None
    if (table.axes is None) == (table.random is None):
        raise ScenarioError(
            f"{src}: invalid sweep: give exactly one of [sweep.axes] (a cartesian product) or "
            "[sweep.random] (random points)" + (", not both." if table.axes is not None else ".")
        )
    for req in ("translate", "reshape"):
        if req in data:
            raise ScenarioError(
                f"{src}: invalid sweep: a sweep analyses the gaits it is given: remove the [{req}] "
                "table (a request) and give the base gait as gait.kappa or gait.K1 / gait.K2; "
                "[sweep] mode chooses the case."
            )
    top_mode = data.get("mode")
    mode = table.mode or (top_mode if top_mode in ("translate", "reshape") else None) or "translate"
    if top_mode is not None and table.mode is not None and top_mode != table.mode:
        raise ScenarioError(
            f"{src}: invalid sweep: `mode` = {top_mode!r} and `sweep.mode` = {table.mode!r} disagree; give one."
        )
    gait = data.get("gait") if isinstance(data.get("gait"), dict) else {}
    if gait.get("centered") is True:
        raise ScenarioError(
            f"{src}: invalid sweep: `gait.centered` = true is not supported by sweeps: each point "
            "is analysed from the initial posture (no lead-in). Remove it or set it to false."
        )

    axes: list[Axis] = []
    rkeys: list[RandomKey] = []
    if table.axes is not None:
        if not table.axes:
            raise ScenarioError(f"{src}: invalid sweep: `sweep.axes` is empty: give at least one axis.")
        _check_sizes(src, table.axes)  # before any axis is built
        axes = [_parse_axis(src, k, v) for k, v in table.axes.items()]
        keys = [a.param.key for a in axes]
    else:
        extra = dict(table.random.model_extra or {})
        if not extra:
            raise ScenarioError(
                f'{src}: invalid sweep: `sweep.random` has no keys to sample: add e.g. "gait.epsilon" = [0.05, 0.3].'
            )
        rkeys = [_parse_random_key(src, k, v) for k, v in extra.items()]
        keys = [r.param.key for r in rkeys]
    _check_conflicts(src, keys)
    for a in axes:
        where = f"sweep.axes.{_q(a.param.key)}"
        if a.spec == "list":
            checks = list(enumerate(a.values))
        elif a.spec == "sphere":
            norm = float(np.linalg.norm(a.values[0]))
            checks = [("norm", np.full(3, norm)), ("norm", -np.full(3, norm))]
        else:
            checks = [(0, a.values.min(axis=0)), (a.size - 1, a.values.max(axis=0))]
        for i, v in checks:
            _section_check(src, f"{where}[{i}]" if isinstance(i, int) and a.spec == "list" else where, a.param, v, data)
    for r in rkeys:
        where = f"sweep.random.{_q(r.param.key)}"
        vs = (
            [np.full(3, r.norm), -np.full(3, r.norm)] if r.norm is not None else [np.array([r.low]), np.array([r.high])]
        )
        for v in vs:
            _section_check(src, where, r.param, v, data)

    # the base point: the file's scenario with each swept key at its first value
    base = copy.deepcopy(data)
    base["mode"] = mode
    for key in keys:
        if key.count(".") == 2 and key.split(".")[-1].isdigit():
            lk = key.rsplit(".", 1)[0]
            sect, name = lk.split(".")
            node = base.setdefault(sect, {})
            if isinstance(node, dict) and not isinstance(node.get(name), list):
                node[name] = _default_list(lk)
    # only the gait's K / kappa keys are substituted (a base needs a gait); every other swept value was
    # validated alone above, and combinations (wheel_offset <= link_length) are checked per point
    if axes:
        for a in axes:
            if a.param.key.startswith(("gait.kappa", "gait.K")):
                _put(base, a.param, a.values[0])
    else:
        for rk in rkeys:
            if rk.param.key.startswith(("gait.kappa", "gait.K")):
                _put(base, rk.param, np.array([1.0, 0.0, 0.0]) * rk.norm if rk.norm is not None else np.array([rk.low]))
    sc = parse_scenario(base, src)
    _check_some_robot_valid(src, sc, axes, rkeys)
    if sc.robot.links_per_branch != 2:
        raise ScenarioError(
            f"{src}: invalid sweep: `robot.links_per_branch` = {sc.robot.links_per_branch}: sweeps "
            "analyse the double-linked robot (links_per_branch = 2)."
        )
    spec = SweepSpec(
        src,
        text,
        sc,
        table,
        mode,
        axes,
        rkeys,
        table.random.samples if table.random is not None else 0,
        table.random.seed if table.random is not None else 0,
    )
    if math.prod(spec.shape) > MAX_ANY_POINTS:
        raise ScenarioError(
            f"{src}: invalid sweep: {spec.describe()} has {math.prod(spec.shape):,} points, more than "
            f"2^62 = {MAX_ANY_POINTS:,} (the most any sweep may have)."
        )
    return spec


def _section_check(src: str, where: str, p: Param, v: np.ndarray, data: dict) -> None:
    """Validate one swept value inside its scenario table (robot, initial or gait) with the file's other
    entries, so that the table's own field rules apply (ranges, angle limits); a rule that involves another
    entry of the table (wheel_offset <= link_length, the gait's loop) is checked per point instead."""
    from trident_cli.app.scenario import Initial

    sect, rest = p.key.split(".", 1)
    model = {"robot": Robot, "initial": Initial, "gait": GaitTable}[sect]
    sub = copy.deepcopy(data.get(sect)) if isinstance(data.get(sect), dict) else {}
    if sect == "initial":
        for name in ("shape", "pose"):
            if not isinstance(sub.get(name), list):
                sub[name] = _default_list(f"initial.{name}")
    if sect == "gait":
        for k in ("K1", "K2", "kappa"):  # the gait's other form is not this value's business
            if not rest.startswith(k):
                sub.pop(k, None)
        if rest.startswith("K") and rest[:2] not in sub:
            sub["K1" if rest.startswith("K2") else "K2"] = [0.0, 0.0, 0.0]
        if rest.startswith("K"):
            sub.setdefault(rest[:2], [0.0, 0.0, 0.0])
    holder = {sect: sub}
    _put(holder, p, v)
    try:
        model.model_validate(holder[sect])
    except ValidationError as err:
        field_name = rest.split(".")[0]
        errs = [e for e in err.errors() if e["loc"] and e["loc"][0] == field_name]
        if errs:
            e = errs[0]
            msg = e["msg"].removeprefix("Value error, ")
            got = ", ".join(f"{x:.6g}" for x in np.ravel(v))
            raise ScenarioError(f"{src}: invalid sweep: `{where}`: {p.key} = {got}: {msg}.") from None


def _put(base: dict, p: Param, v: np.ndarray) -> None:
    if p.kind == "kappa":
        _set_dotted(base, p.key, {"k12": float(v[0]), "k23": float(v[1]), "k31": float(v[2])})
    elif p.kind == "vector":
        _set_dotted(base, p.key, [float(x) for x in v])
    else:
        _set_dotted(base, p.key, float(v[0]))


def _check_some_robot_valid(src: str, sc: Scenario, axes: list[Axis], rkeys: list[RandomKey]) -> None:
    """Refuse a sweep in which no point has wheel_offset <= link_length (every point would be invalid)."""
    rng = {"robot.link_length": (sc.robot.link_length,) * 2, "robot.wheel_offset": (sc.robot.wheel_offset,) * 2}
    for a in axes:
        if a.param.key in rng:
            rng[a.param.key] = (float(a.values.min()), float(a.values.max()))
    for r in rkeys:
        if r.param.key in rng:
            rng[r.param.key] = (r.low, r.high)
    if rng["robot.wheel_offset"][0] > rng["robot.link_length"][1]:
        raise ScenarioError(
            f"{src}: invalid sweep: no point is a valid robot: robot.wheel_offset (at least "
            f"{rng['robot.wheel_offset'][0]!r}) must not exceed robot.link_length (at most "
            f"{rng['robot.link_length'][1]!r})."
        )


def _check_conflicts(src: str, keys: list[str]) -> None:
    ks = set(keys)
    for k in keys:
        for other in keys:
            if other != k and other.startswith(k + "."):
                raise ScenarioError(
                    f"{src}: invalid sweep: `{k}` and `{other}` are both swept; sweep the whole or its parts, not both."
                )
    if any(k.startswith("gait.kappa") for k in ks) and any(k.startswith("gait.K") for k in ks):
        raise ScenarioError(
            f"{src}: invalid sweep: gait.kappa and gait.K1 / gait.K2 are both swept; a gait is given "
            "by kappa (the canonical K1, K2) or by K1 and K2, not both."
        )


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; raises :class:`ScenarioError` naming the file and the key.

    The file is read as scenario files are (:func:`trident_cli.app.scenario.load_toml`: the same size,
    encoding and syntax rules and messages)."""
    from trident_cli.app import scenario

    p = Path(path)
    loader = getattr(scenario, "load_toml", None)
    if loader is not None:
        data = loader(p)
        raw = p.read_bytes()
        text = raw.decode("utf-8-sig", errors="replace")
        return parse_sweep(data, str(p), text)
    try:  # pragma: no cover - a scenario module without load_toml
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(
            f"{p}: no such sweep file. Give the path of a .toml sweep file (see scenarios/atlas_paper_kappa.toml)."
        ) from None
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a directory, not a sweep file. Give the path of a .toml file.") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(
            f"{p}: not UTF-8 text ({e.reason} at byte {e.start}). Save the sweep as UTF-8 TOML."
        ) from None
    except OSError as e:
        raise ScenarioError(f"{p}: cannot be read ({e.strerror}).") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{p}: TOML syntax error: {e}. Fix the line it names (see https://toml.io).") from None
    return parse_sweep(data, str(p), text)


# ---------------------------------------------------------------------------------------------
# the evaluator: a chunk of points -> a table


def table_schema(swept: list[str], mode: str, metadata: dict | None = None):
    import pyarrow as pa

    f64, i64, s = pa.float64(), pa.int64(), pa.string()
    fields = [pa.field("point", i64, nullable=False)]
    fields += [pa.field(c, f64) for c in swept]
    fields += [
        pa.field("status", s, nullable=False),
        pa.field("message", s, nullable=False),
        pa.field("K1", pa.list_(f64, 3)),
        pa.field("K2", pa.list_(f64, 3)),
    ]
    if mode == "reshape":
        fields += [
            pa.field("shape_change_per_cycle", pa.list_(f64, 6)),
            pa.field("root_class", pa.list_(s, 3)),
            pa.field("root_rotation_number", pa.list_(f64, 3)),
        ]
    else:
        fields += [
            pa.field("margin_min", f64),
            pa.field("displacement_per_cycle", pa.list_(f64, 3)),
            pa.field("speed", f64),
            pa.field("branch_class", pa.list_(s, 3)),
            pa.field("folded", pa.list_(pa.bool_(), 3)),
            pa.field("stable", pa.bool_()),
            pa.field("unfolded_stable", pa.bool_()),
            pa.field("hinge_fixed_point", pa.list_(f64, 3)),
            pa.field("multipliers_abs", pa.list_(f64, 3)),
            pa.field("converge_cycles", i64),
            pa.field("first_order_hinge", pa.list_(f64, 3)),
            pa.field("first_order_rho", f64),
            pa.field("fold_distance", pa.list_(f64, 3)),
            pa.field("fold_distance_min", pa.list_(f64, 3)),
            pa.field("fold_margin", f64),
        ]
    return pa.schema(fields, metadata=metadata)


def _fixed(values: np.ndarray, width: int, null: np.ndarray, typ):
    import pyarrow as pa

    values = np.asarray(values)
    n = values.shape[0]
    flat = pa.array(values.reshape(n * width), type=typ)
    return pa.FixedSizeListArray.from_arrays(flat, width, mask=pa.array(null, type=pa.bool_()))


def _fixed_finite(values: np.ndarray, width: int, null: np.ndarray):
    """As :func:`_fixed` for floats, with every non-finite entry a null of its own (a branch without an
    attractor next to two with one)."""
    import pyarrow as pa

    flat = np.asarray(values, dtype=float).reshape(-1)
    fin = np.isfinite(flat)
    vals = pa.array(np.where(fin, flat, 0.0), pa.float64(), mask=~fin)
    return pa.FixedSizeListArray.from_arrays(vals, width, mask=pa.array(null, type=pa.bool_()))


def _branch_names() -> dict[int, str]:
    """Integer class code -> name, as :mod:`trident_cli.maps.joint_maps` names them."""
    try:
        from trident_cli.maps import joint_maps as maps

        names = getattr(maps, "CLASS_NAMES", None)
        if names:
            return dict(names)
    except ImportError:  # pragma: no cover
        pass
    return dict(enumerate(DEFAULT_BRANCH_CLASSES))


def _names(codes: np.ndarray, names: dict[int, str]) -> np.ndarray:
    codes = np.asarray(codes, dtype=np.int64)
    out = np.empty(codes.shape, dtype=object)
    out[...] = "unknown"
    for c, n in names.items():
        out[codes == c] = n
    return out


def table_from_analysis(points: Points, an: Any, valid: np.ndarray | None = None, class_names=None):
    """The output rows of a chunk from a :class:`trident_cli.maps.joint_maps.BatchAnalysis` of its valid points.

    ``an``'s arrays have one row per valid point (``valid``: the mask of points analysed, default the
    points with no ``invalid`` message).  Non-finite values and values that are undefined for a point
    (e.g. the hinge fixed point when it is not stable) become nulls.
    """
    import pyarrow as pa

    P = len(points)
    if valid is None:
        valid = np.array([m is None for m in points.invalid], dtype=bool)
    names = dict(class_names) if class_names is not None else _branch_names()
    vi = np.flatnonzero(valid)

    def full(attr: str, shape: tuple, fill, dtype=float) -> np.ndarray:
        out = np.full((P,) + shape, fill, dtype=dtype)
        # an analysis without the attribute (one made before the fold distances existed) leaves it null
        if vi.size and getattr(an, attr, None) is not None:
            out[vi] = np.asarray(getattr(an, attr)).reshape((vi.size,) + shape)
        return out

    status = np.full(P, 2, dtype=np.int64)
    if vi.size:
        status[vi] = np.asarray(an.status, dtype=np.int64)
    ok = status == 0
    cols: dict[str, Any] = {"point": pa.array(points.index, pa.int64())}
    for c, v in points.columns.items():
        cols[c] = pa.array(v, pa.float64())
    # maps' "unresolved" (3): the loop passes so near a singular posture that its maps cannot be resolved; a
    # point of the singular kind, with its own message
    unresolved = status == 3
    status = np.where(unresolved, 1, np.where((status >= 0) & (status < 3), status, 2))
    cols["status"] = pa.array(np.array(STATUS_NAMES, dtype=object)[status], pa.string())
    K_null = ~np.all(np.isfinite(points.K1), axis=1) | ~np.all(np.isfinite(points.K2), axis=1)
    cols["K1"] = _fixed(points.K1, 3, K_null, pa.float64())
    cols["K2"] = _fixed(points.K2, 3, K_null, pa.float64())
    messages = [""] * P
    if points.case == 1:
        sc = full("shape_change_per_cycle", (6,), np.nan)
        rc = full("root_class", (3,), -1, np.int64)
        rn = full("root_rotation_number", (3,), np.nan)
        for i in np.flatnonzero(status != 0):
            messages[i] = _message(points, i, int(status[i]), None)
        cols["message"] = pa.array(messages, pa.string())
        cols["shape_change_per_cycle"] = _fixed(sc, 6, ~ok | ~np.all(np.isfinite(sc), axis=1), pa.float64())
        cols["root_class"] = _fixed(_names(rc, names), 3, ~ok, pa.string())
        cols["root_rotation_number"] = _fixed(rn, 3, ~ok | ~np.all(np.isfinite(rn), axis=1), pa.float64())
    else:
        margin = full("margin_min", (), np.nan)
        disp = full("displacement_per_cycle", (3,), np.nan)
        bc = full("branch_class", (3,), -1, np.int64)
        folded = full("folded", (3,), False, bool)
        stable = full("stable", (), False, bool) & ok
        ustable = full("unfolded_stable", (), False, bool) & stable
        hfp = full("hinge_fixed_point", (3,), np.nan)
        mult = full("multipliers_abs", (3,), np.nan)
        conv = full("converge_cycles", (), np.nan)
        foh = full("first_order_hinge", (3,), np.nan)
        forho = full("first_order_rho", (), np.nan)
        for i in np.flatnonzero(status != 0):
            messages[i] = _message(points, i, int(status[i]), margin[i])
        for i in np.flatnonzero(unresolved):
            messages[i] = (
                f"the root-joint loop passes so near a singular posture (margin {margin[i]:.3e}) that its "
                "one-cycle maps cannot be resolved to 1e-9 within 256 steps: counted as singular"
            )
        cols["message"] = pa.array(messages, pa.string())
        margin_null = ~np.isfinite(margin) | (status == 2)
        cols["margin_min"] = pa.array(np.where(margin_null, 0.0, margin), pa.float64(), mask=margin_null)
        disp_null = ~ok | ~np.all(np.isfinite(disp), axis=1)
        cols["displacement_per_cycle"] = _fixed(disp, 3, disp_null, pa.float64())
        T = 2.0 * np.pi / points.omega
        speed = np.hypot(disp[:, 0], disp[:, 1]) / T
        cols["speed"] = pa.array(np.where(disp_null, 0.0, speed), pa.float64(), mask=disp_null)
        cols["branch_class"] = _fixed(_names(bc, names), 3, ~ok, pa.string())
        cols["folded"] = _fixed(folded, 3, ~ok, pa.bool_())
        cols["stable"] = pa.array(stable, pa.bool_(), mask=~ok)
        cols["unfolded_stable"] = pa.array(ustable, pa.bool_(), mask=~ok)
        orbit_null = ~stable | ~np.all(np.isfinite(hfp), axis=1)
        cols["hinge_fixed_point"] = _fixed(hfp, 3, orbit_null, pa.float64())
        cols["multipliers_abs"] = _fixed(mult, 3, orbit_null | ~np.all(np.isfinite(mult), axis=1), pa.float64())
        conv_null = ~stable | ~np.isfinite(conv) | (conv < 0)
        cols["converge_cycles"] = pa.array(
            np.where(conv_null, 0, np.nan_to_num(conv)).astype(np.int64), pa.int64(), mask=conv_null
        )
        fo_null = ~ok | ~np.all(np.isfinite(foh), axis=1) | ~np.isfinite(forho)
        cols["first_order_hinge"] = _fixed(foh, 3, fo_null, pa.float64())
        cols["first_order_rho"] = pa.array(np.where(fo_null, 0.0, forho), pa.float64(), mask=fo_null)
        # the fold (per branch, null for a branch without an attractor) and the margin it was judged by
        cols["fold_distance"] = _fixed_finite(full("fold_distance", (3,), np.nan), 3, ~ok)
        cols["fold_distance_min"] = _fixed_finite(full("fold_distance_min", (3,), np.nan), 3, ~ok)
        fm = full("fold_margin", (), np.nan)
        cols["fold_margin"] = pa.array(np.where(np.isfinite(fm), fm, 0.0), pa.float64(), mask=~np.isfinite(fm))
    schema = table_schema(list(points.columns), "reshape" if points.case == 1 else "translate")
    return pa.table([cols[f.name] for f in schema], schema=schema)


def _message(points: Points, i: int, status: int, margin: float | None) -> str:
    if points.invalid[i] is not None:
        return str(points.invalid[i])
    if status == 0:
        return ""
    if status == 1:
        m = "" if margin is None or not np.isfinite(margin) else f" (margin {margin:.3e}"
        m += f" <= threshold {points.threshold[i]:g})" if m else ""
        return "the root-joint loop reaches a singular posture" + m
    return (
        "invalid input for the analysis (non-finite or non-positive dimensions, frequency or amplitude, or a "
        "non-finite result)"
    )


def evaluate_chunk(points: Points):
    """The table of one chunk of points: :func:`trident_cli.maps.joint_maps.analyze_batch` on the valid points."""
    from trident_cli.maps import joint_maps as maps

    valid = np.array([m is None for m in points.invalid], dtype=bool)
    an = None
    if valid.any():
        v = valid
        # one threshold per call: the points of a chunk almost always share it
        thresholds = np.unique(points.threshold[v])
        if thresholds.size == 1:
            an = maps.analyze_batch(
                points.body_radius[v],
                points.link_length[v],
                points.wheel_offset[v],
                points.xi0[v],
                points.K1[v],
                points.K2[v],
                points.epsilon[v],
                points.omega[v],
                case=points.case,
                threshold=float(thresholds[0]),
                link_width=None if points.link_width is None else points.link_width[v],
            )
        else:
            an = _analyze_by_threshold(maps, points, v, thresholds)
    return table_from_analysis(points, an, valid)


def _analyze_by_threshold(maps, points: Points, v: np.ndarray, thresholds: np.ndarray):
    """analyze_batch per distinct singularity threshold, reassembled in point order."""
    from types import SimpleNamespace

    vi = np.flatnonzero(v)
    parts = {}
    for t in thresholds:
        sel = vi[points.threshold[vi] == t]
        parts[float(t)] = (
            sel,
            maps.analyze_batch(
                points.body_radius[sel],
                points.link_length[sel],
                points.wheel_offset[sel],
                points.xi0[sel],
                points.K1[sel],
                points.K2[sel],
                points.epsilon[sel],
                points.omega[sel],
                case=points.case,
                threshold=float(t),
                link_width=None if points.link_width is None else points.link_width[sel],
            ),
        )
    pos = {int(p): k for k, p in enumerate(vi)}
    first = next(iter(parts.values()))[1]
    attrs = (
        [a for a in vars(first) if isinstance(getattr(first, a), np.ndarray)]
        if hasattr(first, "__dict__")
        else [a for a in first.__dataclass_fields__]
    )
    out = {}
    for a in attrs:
        ref = np.asarray(getattr(first, a))
        arr = np.empty((vi.size,) + ref.shape[1:], dtype=ref.dtype)
        for sel, an in parts.values():
            arr[[pos[int(p)] for p in sel]] = np.asarray(getattr(an, a))
        out[a] = arr
    return SimpleNamespace(**out)


def warm_worker(spec: SweepSpec | None = None) -> None:
    """Load what the chunks need on a worker: the compiled analysis kernels (from numba's disk cache,
    compiling them if it is stale), pyarrow and the scenario models, by evaluating one point of ``spec``
    (default: the paper's gait).  Run on every worker at once before the chunks, so that ``compute_s``
    measures the analysis, not the workers' start."""
    if spec is not None and spec.n_points:
        evaluate_chunk(spec.points(0, 1))
        return
    from trident_cli.maps import joint_maps as maps

    K1, K2 = canonical_K_batch(np.array([[0.3381, -0.3381, 0.0]]))
    xi0 = np.array([[np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    maps.analyze_batch(np.ones(1), np.full(1, 2.0), np.ones(1), xi0, K1, K2, np.full(1, 0.1), np.ones(1))


def _compute_chunks(
    spec: SweepSpec, chunks: tuple[int, ...], evaluator: Callable, parts: tuple[str, str] | None = None
) -> list[tuple[int, Any, float]]:
    """The task run on a worker: the given chunks evaluated one by one, as (i, table or rows, seconds).

    ``parts`` = (folder, token): while this worker sees that folder with the caller's token file in it (it
    shares the caller's file system, as the workers of a local cluster or of a cluster on one machine or
    a shared disk do), it writes each part itself (atomically) as soon as it is done, and returns only its
    row count; otherwise it returns the table for the caller to write.  The token is read again before
    every part: a task left running by a stopped run never writes into the folder of a later one.  A part
    that cannot be written (a full disk) comes back as a :class:`PartWriteError`, not as a failed task (whose
    traceback Dask would print)."""
    done = []
    for i in chunks:
        t = time.perf_counter()
        start, stop = spec.chunk_range(i)
        table = evaluator(spec.points(start, stop))
        if parts is not None and _shares_parts(*parts):
            try:
                _atomic_write_table(
                    table.replace_schema_metadata(_part_metadata(spec, i)), _part_path(Path(parts[0]), i)
                )
                table = table.num_rows
            except OSError as e:
                table = PartWriteError(str(_part_path(Path(parts[0]), i)), e.strerror or str(e))
        done.append((i, table, time.perf_counter() - t))
        if isinstance(table, PartWriteError):
            break
    return done


@dataclass(frozen=True)
class PartWriteError:
    """A part a worker could not write: where, and the system's reason."""

    path: str
    reason: str


def _shares_parts(folder: str, token: str) -> bool:
    try:
        with _open_regular(Path(folder) / _TOKEN_FILE) as f:  # never a FIFO's read, which would wait
            return f.read(64).decode() == token
    except (OSError, UnicodeDecodeError):
        return False


#: A task runs its chunks for about this long at most (by the chunk time measured so far): Dask costs
#: 4-9 ms of the caller's CPU per task on a 2-core machine (bench/bench_dask_task_cost.py), which at half a
#: second is ~1%, while progress, the live atlas and Ctrl-C still answer within a second.
TASK_SECONDS = 0.5


def task_size(remaining: int, n_workers: int, chunk_s: float | None) -> int:
    """How many chunks the next task takes: guided self-scheduling (Polychronopoulos & Kuck, 1987), a
    1/(2n) share of the chunks not yet handed out, so that tasks shrink to single chunks at the end and
    the workers finish together; at most :data:`TASK_SECONDS` of work; one chunk until one is timed."""
    if chunk_s is None or remaining <= 1:
        return 1
    cap = max(1, int(TASK_SECONDS / max(chunk_s, 1e-6)))
    return max(1, min(cap, -(-remaining // (2 * max(1, n_workers)))))


#: The file in the parts folder by which a worker recognises the caller's file system.
_TOKEN_FILE = ".token"


# ---------------------------------------------------------------------------------------------
# parts, resume, assembly


def parts_dir(out: Path) -> Path:
    return Path(str(out) + ".parts")


def _part_path(parts: Path, i: int) -> Path:
    return parts / f"chunk-{i:07d}.parquet"


#: The names the sweep writes into the parts folder: only these are ever read or removed there (a file put
#: there by hand is left alone).  Temporary names end in a 32-digit hex token.
_OWN_NAMES = re.compile(
    r"(chunk-[0-9]{7,}\.parquet|manifest\.json|\.token|\.lock"
    r"|\.(chunk-[0-9]{7,}\.parquet|manifest|token)\.[0-9a-f]{32}\.tmp)"
)
_CHUNK_NAME = re.compile(r"chunk-([0-9]{7,})\.parquet")
#: The lock file in the parts folder: held (flock) by the one sweep writing there, and holding its PID.
_LOCK_FILE = ".lock"
#: A manifest is a few hundred bytes: a larger one is not the sweep's.
_MAX_MANIFEST_BYTES = 1 << 16


class NotRegular(OSError):
    """A name in the parts folder that is not a regular file (a FIFO, socket, device, folder or symlink)."""


def _kind(st: os.stat_result) -> str:
    m = st.st_mode
    for test, name in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISCHR, "a device"),
        (stat.S_ISBLK, "a device"),
    ):
        if test(m):
            return name
    return "not a regular file"


def _open_regular(path: Path):
    """``path`` opened for reading as a binary file object, only if it is a regular file.

    Opened with O_NONBLOCK and O_NOFOLLOW and checked with fstat, so that a FIFO (whose open or read would
    wait for a writer that never comes), a device or a symlink is refused, never read: :class:`NotRegular`."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as e:
        if e.errno == errno.ELOOP:  # O_NOFOLLOW met a symlink
            raise NotRegular(e.errno, "a symbolic link", str(path)) from None
        raise
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise NotRegular(errno.EINVAL, _kind(st), str(path))
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def _remove_own(path: Path) -> None:
    """Remove one of the sweep's names, whatever is there (a folder put under a part's name too)."""
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    except FileNotFoundError:
        pass


def _write_small(path: Path, text: str) -> None:
    """A small file written under a temporary name and renamed over whatever is there (a FIFO there is
    replaced, never opened)."""
    stem = path.name.lstrip(".").removesuffix(".json")
    tmp = path.with_name(f".{stem}.{uuid.uuid4().hex}.tmp")
    try:
        tmp.write_text(text)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)  # one of the sweep's own names, taken by a folder
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _atomic_write_table(table, path: Path) -> None:
    """A part, written under a temporary name and renamed.  Without dictionaries and column statistics: a
    part is read once, whole, by the assembly, and they cost a third of its writing time.  With page
    checksums: a part damaged on disk is found when it is read (:func:`_check_part`), not assembled."""
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        pq.write_table(table, tmp, use_dictionary=False, write_statistics=False, write_page_checksum=True)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _read_part(path: Path):
    """A whole part file (one file: without the dataset layer of ``pq.read_table``, which costs as much again),
    its page checksums verified; only a regular file is opened."""
    import pyarrow.parquet as pq

    with _open_regular(path) as fh, pq.ParquetFile(fh, page_checksum_verification=True) as f:
        return f.read()


def _part_metadata(spec: SweepSpec, i: int) -> dict[bytes, bytes]:
    """A part's metadata: the sweep's (its text's SHA-256, the version), and which chunk it is (its point range),
    so that a part renamed, swapped or copied under another chunk's name proves itself wrong."""
    start, stop = spec.chunk_range(i)
    return {**spec.metadata(), b"trident.chunk": str(i).encode(), b"trident.points": f"{start}:{stop}".encode()}


def _check_part(spec: SweepSpec, i: int, path: Path) -> str | None:
    """Why the file at ``path`` is not chunk ``i`` of this sweep, or None: its footer's metadata and row count
    are compared with the chunk's first (a foreign file is not read further), then it is read whole (page
    checksums verified) and its columns, point indices and swept values are compared."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    start, stop = spec.chunk_range(i)
    try:
        with _open_regular(path) as fh, pq.ParquetFile(fh, page_checksum_verification=True) as f:
            why = _check_part_footer(spec, start, stop, f.metadata)
            if why is not None:
                return why
            t = f.read()
    except NotRegular as e:
        return f"it is {e.strerror}"
    except (OSError, ValueError, EOFError, pa.ArrowException) as e:
        return f"it cannot be read ({' '.join(str(e).split())[:160]})"
    if not t.schema.equals(spec.schema(), check_metadata=False):
        return "its columns are not the sweep's"
    if t.num_rows != stop - start or not np.array_equal(t.column("point").to_numpy(), np.arange(start, stop)):
        return f"its point column is not {start} to {stop - 1}"
    values = np.concatenate(spec.swept_values(start, stop), axis=1) if spec.params else np.zeros((stop - start, 0))
    for j, c in enumerate(spec.swept_columns):
        if not np.array_equal(t.column(c).to_numpy(zero_copy_only=False), values[:, j]):
            return f"its {c} values are not the chunk's"
    return None


def _check_part_footer(spec: SweepSpec, start: int, stop: int, md) -> str | None:
    """Why a part's footer (:class:`pyarrow.parquet.FileMetaData`) is not that of points start..stop-1 of this sweep."""
    meta = md.metadata or {}
    if meta.get(b"trident.sweep_sha256") != spec.hash.encode():
        return "it belongs to another sweep file (its SHA-256 differs)"
    if meta.get(b"trident.version") != _version().encode():
        return "it was computed by another trident version"
    if meta.get(b"trident.points") != f"{start}:{stop}".encode():
        return f"it holds points {meta.get(b'trident.points', b'?').decode(errors='replace')}, not {start}:{stop}"
    if md.num_rows != stop - start:
        return f"it has {md.num_rows} rows, not {stop - start}"
    return None


def _manifest(spec: SweepSpec) -> dict:
    return {
        "sweep_sha256": spec.hash,
        "trident_version": _version(),
        "points": spec.n_points,
        "chunk": spec.chunk,
        "chunks": spec.n_chunks,
        "source": spec.source,
    }


def _chunk_files(parts: Path) -> dict[int, Path]:
    """The names of parts in the folder (whatever they are), by chunk index."""
    out = {}
    for p in parts.iterdir():
        m = _CHUNK_NAME.fullmatch(p.name)
        if m:
            out[int(m.group(1))] = p
    return out


def _read_manifest(spec: SweepSpec, parts: Path) -> dict | None:
    """The manifest of an earlier run (a JSON object), or None when there is none or it cannot be used."""
    try:
        with _open_regular(parts / "manifest.json") as f:
            man = json.loads(f.read(_MAX_MANIFEST_BYTES + 1)[:_MAX_MANIFEST_BYTES].decode("utf-8"))
    except (OSError, ValueError):
        return None
    return man if isinstance(man, dict) else None


def _prepare_parts(spec: SweepSpec, parts: Path, resume: bool, force: bool) -> tuple[dict[int, Path], list[str]]:
    """Make the (locked) parts folder ready; returns the reusable parts (chunk index -> path) and, for the
    report, why each part that failed a check is computed again.  Only the sweep's own names are touched."""
    found = _chunk_files(parts)
    if not resume:
        if found and not force:  # nothing finished (stopped before its first chunk): nothing to keep
            raise ScenarioError(
                f"{spec.source}: {parts} holds {len(found)} finished chunk(s) of an earlier run; pass "
                "--resume to reuse them and compute only the rest, or --force to discard them and "
                "start again."
            )
        _clear_parts(parts, keep_lock=True)
        found = {}
    if found:
        man = _read_manifest(spec, parts)
        if man is None:
            raise ScenarioError(
                f"{spec.source}: {parts} has no readable manifest.json (a JSON object, as the sweep "
                "writes it), so its parts cannot be checked against the sweep file; remove the folder "
                "(or pass --force) to start again."
            )
        if man.get("sweep_sha256") != spec.hash:
            raise ScenarioError(
                f"{spec.source}: cannot resume: the sweep file changed since the parts in {parts} "
                "were computed (its SHA-256 differs). Restore the file, or pass --force to discard "
                "the parts and start again."
            )
        if man.get("trident_version") != _version():
            raise ScenarioError(
                f"{spec.source}: cannot resume: the parts in {parts} were computed by trident "
                f"{man.get('trident_version')}, this is {_version()}. Pass --force to start again."
            )
    for p in parts.iterdir():  # the temporary files of a run that stopped
        if p.name.endswith(".tmp") and _OWN_NAMES.fullmatch(p.name):
            _remove_own(p)
    reuse: dict[int, Path] = {}
    rejected: list[str] = []
    for i, p in sorted(found.items()):
        why = _check_part(spec, i, p) if 0 <= i < spec.n_chunks else "there is no such chunk"
        if why is None:
            reuse[i] = p
        else:
            rejected.append(f"{p.name} ({why})")
            _remove_own(p)
    _write_small(parts / "manifest.json", json.dumps(_manifest(spec), indent=1))
    return reuse, rejected


def _clear_parts(parts: Path, keep_lock: bool = False) -> None:
    """Remove the sweep's own files from the parts folder (never a file put there by hand)."""
    for p in list(parts.iterdir()):
        if _OWN_NAMES.fullmatch(p.name) and not (keep_lock and p.name == _LOCK_FILE):
            _remove_own(p)


def _remove_parts(parts: Path) -> list[str]:
    """After a finished sweep: the sweep's files, then the folder if nothing else is in it (through a symlinked
    folder: its target, then the link).  Returns the names of the files it holds that the sweep did not write."""
    _clear_parts(parts)
    others = sorted(p.name for p in parts.iterdir())
    if others:
        return others
    target = parts.resolve() if parts.is_symlink() else parts
    try:
        target.rmdir()
        if parts.is_symlink():
            parts.unlink()
    except OSError:
        pass
    return []


class PartsLock:
    """The lock of a parts folder: one sweep at a time writes there.

    An flock on ``<parts>/.lock`` (held for the run, released by the kernel if the process dies), the file
    holding the holder's PID for the message of a second sweep, which is refused at once (exit 2)."""

    def __init__(self, parts: Path, source: str) -> None:
        self.path = parts / _LOCK_FILE
        self.source = source
        self.fd: int | None = None

    def acquire(self) -> None:
        import fcntl

        for _ in range(10):
            if self.path.is_dir() and not self.path.is_symlink():
                shutil.rmtree(self.path)
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
            except FileNotFoundError:  # the sweep that held it finished and removed the folder: make it again
                self.path.parent.mkdir(exist_ok=True)
                continue
            except OSError as e:
                if e.errno != errno.ELOOP:
                    raise
                self.path.unlink()  # a symlink put under the lock's name: never followed
                continue
            if not stat.S_ISREG(os.fstat(fd).st_mode):  # a FIFO or device put under the lock's name
                os.close(fd)
                self.path.unlink()
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
                os.close(fd)
                who = f"PID {holder}" if holder.isdigit() else "another process"
                raise ScenarioError(
                    f"{self.source}: another trident sweep ({who}) is running on "
                    f"{self.path.parent} (it holds {self.path}); two sweeps cannot write one --out at "
                    "once: wait for it to finish or stop it, or choose another --out."
                ) from None
            try:  # the holder may have removed the file between our open and our lock: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            except OSError:  # a full disk: the lock is not kept (an open descriptor would keep holding it)
                os.close(fd)
                raise
            self.fd = fd
            return
        raise ScenarioError(
            f"{self.source}: cannot lock {self.path}: it keeps changing; is another sweep starting on the same --out?"
        )

    def release(self, remove: bool = True) -> None:
        """Release the lock (removing the file first, while it is still held, unless asked not to)."""
        if self.fd is None:
            return
        if remove:
            with contextlib.suppress(OSError):
                if os.fstat(self.fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino:
                    self.path.unlink()
        os.close(self.fd)
        self.fd = None


def _kept_points(spec: SweepSpec, parts: Path) -> int:
    """The points of the finished parts in the folder (what ``--resume`` will reuse)."""
    n = 0
    for i in _chunk_files(parts) if parts.is_dir() else {}:
        a, b = spec.chunk_range(i)
        n += max(0, b - a)
    return n


def _finished(spec: SweepSpec, out: Path) -> bool:
    """Whether ``out`` is the complete table of this sweep file (same text hash and trident version)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        with _open_regular(out) as fh:
            md = pq.read_metadata(fh)
    except (OSError, ValueError, pa.ArrowException):
        return False
    meta = md.metadata or {}
    return (
        meta.get(b"trident.sweep_sha256") == spec.hash.encode()
        and meta.get(b"trident.version") == _version().encode()
        and md.num_rows == spec.n_points
    )


def _counts(table) -> dict[str, int]:
    import pyarrow.compute as pc

    st = table.column("status")
    out = {s: int(pc.sum(pc.equal(st, s)).as_py() or 0) for s in STATUS_NAMES}
    for c in ("stable", "unfolded_stable"):
        out[c] = int(pc.sum(table.column(c)).as_py() or 0) if c in table.column_names else 0
    return out


def _assemble(spec: SweepSpec, parts: Path, out: Path) -> dict[str, int]:
    """The final table from the parts, in chunk order, written atomically; returns the counts."""
    import pyarrow.parquet as pq

    schema = spec.schema()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.tmp")
    counts = {k: 0 for k in (*STATUS_NAMES, "stable", "unfolded_stable")}
    try:
        with pq.ParquetWriter(tmp, schema) as w:
            for i in range(spec.n_chunks):
                t = _read_part(_part_path(parts, i)).replace_schema_metadata(schema.metadata)
                if not t.schema.equals(schema, check_metadata=False):
                    t = t.cast(schema)
                for k, v in _counts(t).items():
                    counts[k] += v
                w.write_table(t, row_group_size=max(1, t.num_rows))
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return counts


# ---------------------------------------------------------------------------------------------
# running


@dataclass
class SweepResult:
    """What a sweep did (``as_json`` gives the keys of ``trident sweep --json``)."""

    status: str  #: "ok" or "interrupted"
    message: str
    points: int
    computed: int
    reused: int
    ok: int
    singular: int
    invalid: int
    stable: int
    unfolded_stable: int
    output: str | None
    recording: str | None
    workers: int
    scheduler: str
    total_s: float
    compute_s: float
    chunks_computed: list[int] = field(default_factory=list)  #: which chunks ran (not in the JSON)
    tasks: int = 0  #: how many Dask tasks ran them (not in the JSON)

    @property
    def points_per_s(self) -> float:
        return self.computed / self.compute_s if self.compute_s > 0 else 0.0

    def as_json(self) -> dict:
        return {
            "status": self.status,
            "message": self.message,
            "points": self.points,
            "computed": self.computed,
            "reused": self.reused,
            "ok": self.ok,
            "singular": self.singular,
            "invalid": self.invalid,
            "stable": self.stable,
            "unfolded_stable": self.unfolded_stable,
            "output": self.output,
            "recording": self.recording,
            "workers": self.workers,
            "scheduler": self.scheduler,
            "timing": {"total_s": self.total_s, "compute_s": self.compute_s, "points_per_s": self.points_per_s},
        }


def default_output(spec: SweepSpec) -> Path:
    return Path("recordings") / f"{spec.name}.parquet"


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


#: Seconds to wait for a named scheduler to answer, and for its workers to appear.
CONNECT_TIMEOUT = 10
WORKERS_TIMEOUT = 60

#: Environment of local worker processes: one thread each for the numeric libraries (Dask's
#: parallelism is the processes).
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

#: Dask settings of the local cluster (its scheduler, nannies and workers).  Every Dask server measures its event
#: loop's latency every 20 ms, the nannies poll their workers' memory every 100 ms, the scheduler reads the
#: system's load every 0.5 s and each worker profiles its task thread every 10 ms: diagnostics for a dashboard
#: that nobody sees on a cluster that lives for one sweep, which at rest cost 14% of a core (6% in the calling
#: process, 4% in each worker), 2% with these (bench/bench_dask_task_cost.py), all of it taken from the workers
#: when they hold every core.  A cluster named by ``--scheduler`` keeps its own settings.
LOCAL_DASK_CONFIG = {
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.profile.enabled": False,
}


class _Cluster:
    """A Dask client: on a local cluster started here (closed on exit) or on a running scheduler."""

    def __init__(self, scheduler: str | None, workers: int | None, source: str) -> None:
        self.scheduler, self.workers, self.source = scheduler, workers, source
        self.cluster = None
        self.client = None

    def __enter__(self) -> Self:
        import dask
        from distributed import Client, LocalCluster

        try:
            if self.scheduler is None:
                n = self.workers or _cpu_count()
                # the local workers share this process's numba cache: when it is cold they compile the batch
                # kernels before the first chunk, and that is said once, here (a remote cluster has its own cache)
                compile_notice.before_loading("maps._kernels")
                with dask.config.set(LOCAL_DASK_CONFIG):  # read when the servers start; passed on to the workers
                    # the scheduler's HTTP server (health checks, no dashboard) on a free local port: on its
                    # default, 8787, taken by any other Dask on the machine, it warns on stderr
                    self.cluster = LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.ERROR,
                        env=dict(WORKER_ENV),
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    )
                    self.client = Client(self.cluster)
                self.n_workers = n
                self.address = "local"
            else:
                try:
                    self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT)
                except (OSError, TimeoutError, ValueError) as e:
                    raise ScenarioError(
                        f"{self.source}: cannot connect to the Dask scheduler at {self.scheduler} ({e}). "
                        "Check the address (e.g. tcp://host:8786) and that `dask scheduler` runs "
                        "there."
                    ) from None
                want = self.workers or 1
                try:
                    self.client.wait_for_workers(want, timeout=WORKERS_TIMEOUT)
                except TimeoutError:
                    raise ScenarioError(
                        f"{self.source}: the Dask scheduler at {self.scheduler} has fewer than {want} "
                        "worker(s) after 60 s; start `dask worker "
                        f"{self.scheduler}` processes."
                    ) from None
                try:
                    info = self.client.scheduler_info(n_workers=-1)  # all of them (newer distributed)
                except TypeError:  # pragma: no cover - older distributed lists every worker
                    info = self.client.scheduler_info()
                self.n_workers = len(info["workers"])
                self.address = self.scheduler
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def run_sweep(
    spec_path_or_model: str | Path | SweepSpec,
    *,
    out: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    record: bool = True,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    evaluator: Callable[[Points], Any] | None = None,
    on_chunk: Callable[[Any], None] | None = None,
    stage: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run a sweep to a Parquet table (and an atlas recording); see the module docstring.

    ``progress(done, total)`` is called with the points done (first with the reused ones, then after
    every chunk).  ``cancel()`` is polled while chunks run: when it returns True the chunks in flight are
    cancelled and a result with status ``"interrupted"`` is returned (finished chunks are kept in the
    parts folder for ``resume``).  ``evaluator`` (default :func:`evaluate_chunk`) maps a
    :class:`Points` to its table; it is for tests.  ``on_chunk(table)`` is called here, in the caller's process,
    with every finished chunk's :class:`pyarrow.Table` (rows of the final table, without its metadata) as it
    arrives: first the chunks reused by ``resume`` (or, when the table is complete already, its chunks), then each
    chunk computed, in the order they finish (e.g. to stream the atlas while the sweep goes).  ``stage(name)`` says
    when an exception raised into this thread by a signal handler is safe: from "assemble" (every chunk is done:
    the table is next) to "close" (the cluster's close is awaited), this thread runs no Dask call and joins no
    thread; at any other time such an exception could interrupt Dask mid-call, or Python's ``Thread.join`` (which
    then takes a running thread for finished), and the caller may prefer to leave the process at once.  Raises
    :class:`ScenarioError` for bad input (exit 2), including a second sweep on the same ``out`` (the parts
    folder is locked while a sweep writes there), a part that cannot be written (a full disk; the parts
    finished are kept) and a table that cannot be written.
    """
    t0 = time.perf_counter()
    spec = spec_path_or_model if isinstance(spec_path_or_model, SweepSpec) else load_sweep(spec_path_or_model)
    evaluator = evaluator or evaluate_chunk
    if workers is not None and workers < 1:
        raise ScenarioError(f"{spec.source}: --workers must be at least 1 (got {workers}).")
    if spec.n_points > MAX_POINTS and not force:
        raise ScenarioError(
            f"{spec.source}: the sweep has {spec.n_points:,} points ({spec.describe()}), more than "
            f"{MAX_POINTS:,}: shrink the axes (or samples), or pass --force to run it anyway."
        )
    if spec.n_chunks > MAX_CHUNKS:
        raise ScenarioError(
            f"{spec.source}: the sweep has {spec.n_chunks:,} chunks of {spec.chunk:,} points, more "
            f"than {MAX_CHUNKS:,} (each is a part file): raise [sweep] chunk."
        )
    out = Path(out) if out is not None else default_output(spec)
    from trident_cli.app.outputs import sweep_outputs
    from trident_cli.core.errors import InvalidInput

    try:  # the one check of every output (trident_cli.app.outputs), before anything is computed
        out = sweep_outputs(out, spec.source, record)[0]
    except InvalidInput as e:
        raise ScenarioError(str(e)) from None
    parts = parts_dir(out)
    if resume and not parts.exists() and _finished(spec, out):
        # the table of this very file is already there (e.g. the run stopped while recording): nothing to compute
        import pyarrow.parquet as pq

        counts = _counts(
            pq.read_table(out, columns=[c for c in ("status", "stable", "unfolded_stable") if c in spec.schema().names])
        )
        if on_chunk is not None:
            f = pq.ParquetFile(out)
            for g in range(f.num_row_groups):  # one row group per chunk
                on_chunk(f.read_row_group(g).replace_schema_metadata(None))
        if progress is not None:
            progress(spec.n_points, spec.n_points)
        recording = _atlas_after_table(spec, out) if record else None
        return SweepResult(
            "ok",
            f"{spec.n_points:,} points: the table {out} of this sweep file is complete; nothing to compute",
            spec.n_points,
            0,
            spec.n_points,
            counts["ok"],
            counts["singular"],
            counts["invalid"],
            counts["stable"],
            counts["unfolded_stable"],
            str(out),
            recording,
            0,
            scheduler or "local",
            time.perf_counter() - t0,
            0.0,
            [],
        )
    lock, reuse, rejected = _open_parts(spec, out, parts, resume, force)
    finished = False
    try:
        res = _run_locked(
            spec,
            out,
            parts,
            reuse,
            rejected,
            t0,
            scheduler=scheduler,
            workers=workers,
            record=record,
            progress=progress,
            cancel=cancel,
            evaluator=evaluator,
            on_chunk=on_chunk,
            stage=stage,
        )
        finished = res.status == "ok"
        return res
    finally:
        _close_parts(parts, lock, finished)


def _open_parts(spec: SweepSpec, out: Path, parts: Path, resume: bool, force: bool):
    """The parts folder, made and locked (a second sweep on the same --out is refused here, at once), and
    prepared: (the lock, the reusable parts, why the others are computed again)."""
    if parts.is_symlink() and not parts.exists():
        raise ScenarioError(f"{spec.source}: {parts} is a symbolic link to nothing; remove it or choose another --out.")
    if parts.exists() and not parts.is_dir():
        raise ScenarioError(
            f"{spec.source}: {parts} exists and is {_kind(parts.lstat())}, not the folder of the "
            "sweep's parts; remove it or choose another --out."
        )
    lock = PartsLock(parts, spec.source)
    made = not parts.exists()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        parts.mkdir(exist_ok=True)
        lock.acquire()
        reuse, rejected = _prepare_parts(spec, parts, resume, force)
    except BaseException as e:
        if lock.fd is not None:
            _close_parts(parts, lock, False)
        elif made:  # refused before it was ours (another sweep holds it): only the empty folder made here
            with contextlib.suppress(OSError):
                parts.rmdir()
        if isinstance(e, OSError):
            raise ScenarioError(
                f"{spec.source}: cannot write the output {out} ({e.strerror or e}). Choose another --out."
            ) from None
        raise
    return lock, reuse, rejected


def _close_parts(parts: Path, lock: PartsLock, finished: bool) -> None:
    """At the end of a run: the parts folder removed when the sweep finished or kept nothing (only what the
    sweep wrote; a folder holding other files stays), and the lock released."""
    with contextlib.suppress(OSError):
        if finished or not _chunk_files(parts):
            _remove_parts(parts)
    lock.release()


def _parts_failure(spec: SweepSpec, parts: Path, what: str, reason: str) -> ScenarioError:
    kept = _kept_points(spec, parts)
    return ScenarioError(
        f"{spec.source}: cannot write {what} ({reason}); the {kept:,} points finished are kept in "
        f"{parts}: make room (free some space, or choose another --out) and run again with --resume."
    )


def _run_locked(
    spec: SweepSpec,
    out: Path,
    parts: Path,
    reuse: dict[int, Path],
    rejected: list[str],
    t0: float,
    *,
    scheduler,
    workers,
    record,
    progress,
    cancel,
    evaluator,
    on_chunk,
    stage,
) -> SweepResult:
    """The chunks not reused, computed on Dask; then the table assembled (the parts folder is locked)."""
    todo = [i for i in range(spec.n_chunks) if i not in reuse]
    reused = sum(spec.chunk_range(i)[1] - spec.chunk_range(i)[0] for i in reuse)
    total = spec.n_points
    if on_chunk is not None and reuse:
        for i in sorted(reuse):
            on_chunk(_read_part(reuse[i]).replace_schema_metadata(None))
    if progress is not None:
        progress(reused, total)
    run = _Run(reused)
    closer: threading.Thread | None = None
    if todo and not (cancel is not None and cancel()):
        closer = _compute(
            spec,
            parts,
            todo,
            run,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
            cancel=cancel,
            evaluator=evaluator,
            on_chunk=on_chunk,
            stage=stage,
        )
    elif todo:
        run.status = "interrupted"
    computed = run.done - reused
    redo = (
        (
            f"; {len(rejected)} part file(s) failed a check, so they were discarded and their chunks computed "
            "again: " + ", ".join(rejected[:5]) + (f" and {len(rejected) - 5} more" if len(rejected) > 5 else "")
        )
        if rejected
        else ""
    )
    try:
        if run.status == "interrupted":
            if closer is not None:
                closer.join()  # a local cluster's workers finish the chunk they are on, or are stopped, first
            kept = _kept_points(spec, parts)
            return SweepResult(
                "interrupted",
                f"interrupted: {run.done:,} of {total:,} points done ({computed:,} "
                f"computed now); {kept:,} points, with the chunks finished while it stopped, are kept in "
                f"{parts} (run again with --resume to compute only the rest){redo}",
                total,
                computed,
                reused,
                0,
                0,
                0,
                0,
                0,
                None,
                None,
                run.n_workers,
                run.address or scheduler or "local",
                time.perf_counter() - t0,
                run.compute_s,
                sorted(run.chunks),
                run.n_tasks,
            )
        if stage is not None:
            stage("assemble")  # no Dask call in this thread (nor a join of `closer`) until stage "close"
        try:
            counts = _assemble(spec, parts, out)
        except OSError as e:
            raise _parts_failure(spec, parts, f"the output {out}", e.strerror or str(e)) from None
        recording = _atlas_after_table(spec, out) if record else None
        if stage is not None:
            stage("close")
    finally:
        if closer is not None:
            closer.join()
    msg = (
        f"{total:,} points ({computed:,} computed, {reused:,} reused): {counts['ok']:,} ok, "
        f"{counts['singular']:,} singular, {counts['invalid']:,} invalid; {counts['stable']:,} stable, "
        f"{counts['unfolded_stable']:,} unfolded stable; table {out}{redo}"
    )
    return SweepResult(
        "ok",
        msg,
        total,
        computed,
        reused,
        counts["ok"],
        counts["singular"],
        counts["invalid"],
        counts["stable"],
        counts["unfolded_stable"],
        str(out),
        recording,
        run.n_workers,
        run.address or scheduler or "local",
        time.perf_counter() - t0,
        run.compute_s,
        sorted(run.chunks),
        run.n_tasks,
    )


@dataclass
class _Run:
    """What the compute loop did."""

    done: int  #: points done (reused ones included)
    status: str = "ok"
    chunks: list[int] = field(default_factory=list)
    n_tasks: int = 0
    n_workers: int = 0
    address: str | None = None
    compute_s: float = 0.0


def _compute(
    spec: SweepSpec,
    parts: Path,
    todo: list[int],
    run: _Run,
    *,
    scheduler,
    workers,
    progress,
    cancel,
    evaluator,
    on_chunk,
    stage=None,
) -> threading.Thread:
    """The chunks ``todo`` computed on Dask and written as parts; returns the thread closing the cluster.

    ``stage("cluster")`` while the cluster starts (a local one launches its worker processes then: leaving the
    process at that moment breaks a launch half-way), ``stage("compute")`` once it runs."""
    from distributed import as_completed

    if stage is not None:
        stage("cluster")
    try:
        cl = _Cluster(scheduler, workers, spec.source).__enter__()
    finally:
        if stage is not None:
            stage("compute")
    try:
        run.n_workers, run.address = cl.n_workers, cl.address
        client = cl.client
        window = max(4, 3 * run.n_workers)
        key = uuid.uuid4().hex[:8]
        # the spec holds every axis' values (a 20,000-direction sphere pickles to ~0.5 MB): sent to every
        # worker once, not with each task
        spec_f = client.scatter(spec, broadcast=True, hash=False)
        if evaluator is evaluate_chunk:
            client.run(warm_worker, spec)  # every worker at once: part of starting them, not of the compute
        # workers that share this file system (a local cluster, one machine, a shared disk) write their
        # parts themselves; the others send their tables here
        token = uuid.uuid4().hex
        try:
            _write_small(parts / _TOKEN_FILE, token)
        except OSError as e:
            raise _parts_failure(spec, parts, f"the parts in {parts}", e.strerror or str(e)) from None
        worker_parts = (str(parts.resolve()), token)
        queue = list(reversed(todo))
        ac = as_completed()
        live: dict[Any, tuple[int, ...]] = {}
        timed: list[float] = []  # seconds per chunk, as the workers measured them

        def submit() -> None:
            while queue and len(live) < window:
                k = task_size(len(queue), run.n_workers, float(np.median(timed)) if timed else None)
                chunks = tuple(queue.pop() for _ in range(min(k, len(queue))))
                f = client.submit(
                    _compute_chunks,
                    spec_f,
                    chunks,
                    evaluator,
                    worker_parts,
                    key=f"trident-sweep-{key}-{chunks[0]}-{len(chunks)}",
                    pure=False,
                )
                live[f] = chunks
                ac.add(f)
                run.n_tasks += 1

        def finish(i: int, table: Any) -> None:
            path = _part_path(parts, i)
            if isinstance(table, PartWriteError):
                raise _parts_failure(spec, parts, f"the part {table.path}", table.reason)
            if not isinstance(table, int):  # the worker could not write the part itself
                try:
                    _atomic_write_table(table.replace_schema_metadata(_part_metadata(spec, i)), path)
                except OSError as e:
                    raise _parts_failure(spec, parts, f"the part {path}", e.strerror or str(e)) from None
            if on_chunk is not None:
                if isinstance(table, int):  # the worker wrote it: read it back (one chunk, small)
                    table = _read_part(path)
                on_chunk(table.replace_schema_metadata(None))
            run.chunks.append(i)

        tc = time.perf_counter()
        try:
            submit()
            while live:
                if cancel is not None and cancel():
                    run.status = "interrupted"
                    break
                batch = ac.next_batch(block=False) if ac.has_ready() else []
                if not batch:
                    time.sleep(0.02)  # the workers need the cores more than this loop needs to be quick
                    continue
                for f in batch:
                    chunks = live.pop(f)
                    results = f.result()
                    f.release()
                    assert [r[0] for r in results] == list(chunks[: len(results)])
                    for i, table, seconds in results:
                        finish(i, table)
                        timed.append(seconds)
                        run.done += spec.chunk_range(i)[1] - spec.chunk_range(i)[0]
                        if progress is not None:
                            progress(run.done, spec.n_points)
                submit()
        finally:
            run.compute_s = time.perf_counter() - tc
            for f in list(live):
                f.cancel()
            live.clear()
    except BaseException:
        cl.__exit__(None, None, None)
        raise
    # closing a local cluster takes a second or two (its processes exit): it runs while the table is
    # assembled, and run_sweep waits for it before returning
    closer = threading.Thread(target=cl.__exit__, args=(None, None, None), name="trident-sweep-close")
    closer.start()
    return closer


# ---------------------------------------------------------------------------------------------
# the atlas recording (the Rerun code is in trident_cli.viz.atlas)

#: The paper's translation gait, kappa = K1 x K2 of K1 = [0, -0.69, 0], K2 = [0.49, 0, 0.49].
PAPER_KAPPA = (0.3381, -0.3381, 0.0)


def spec_info(spec: SweepSpec) -> dict:
    """What the atlas recording needs to know about the sweep besides the table."""
    return {
        "name": spec.name,
        "mode": spec.mode,
        "points": spec.n_points,
        "describe": spec.describe(),
        "axes": [
            {"key": a.param.key, "columns": list(a.param.columns), "size": a.size, "spec": a.spec} for a in spec.axes
        ],
        "random": [{"key": r.param.key, "columns": list(r.param.columns)} for r in spec.random],
        "swept_columns": spec.swept_columns,
        "base_kappa": None
        if spec.base.gait.kappa is None
        else [spec.base.gait.kappa.k12, spec.base.gait.kappa.k23, spec.base.gait.kappa.k31],
        "paper_kappa": list(PAPER_KAPPA),
        "source": spec.source,
        "version": _version(),
    }


def _list_col(table, name: str, width: int) -> np.ndarray:
    """A fixed-size list column as a (P, width) float array, NaN for nulls."""
    col = table.column(name).combine_chunks()
    out = np.full((len(col), width), np.nan)
    valid = ~np.asarray(col.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    if valid.any():
        vals = np.asarray(col.flatten().to_numpy(zero_copy_only=False), dtype=float).reshape(-1, width)
        out[valid] = vals
    return out


def _col(table, name: str, fill=np.nan) -> np.ndarray:
    col = table.column(name).combine_chunks()
    if col.null_count:
        col = col.fill_null(fill)
    return np.asarray(col.to_numpy(zero_copy_only=False))


def atlas_summary(table, info: dict) -> dict:
    """The atlas' answers, per group of the non-kappa swept values (e.g. per epsilon): how many points have an
    unfolded stable cycle, the fastest such gait, and the point nearest the paper's kappa direction."""
    names = table.column_names
    kcols = ["gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"]
    has_k = all(c in names for c in kcols)
    others = [c for c in info["swept_columns"] if c not in kcols]
    P = table.num_rows
    status = _col(table, "status", "")
    point = _col(table, "point")
    if P and others:
        keys = np.stack([_col(table, c) for c in others], axis=1)
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        if len(uniq) > 8:
            uniq, inv = np.zeros((1, 0)), np.zeros(P, dtype=int)
    else:
        uniq, inv = np.zeros((1, 0)), np.zeros(P, dtype=int)
    translate = info["mode"] != "reshape"
    if translate:
        stable = _col(table, "stable", False).astype(bool)
        ustable = _col(table, "unfolded_stable", False).astype(bool)
        fmargin = _col(table, "fold_margin") if "fold_margin" in names else np.full(P, np.nan)
        speed = _col(table, "speed")
        mult = _list_col(table, "multipliers_abs", 3)
        disp = _list_col(table, "displacement_per_cycle", 3)
        K1 = _list_col(table, "K1", 3)
        K2 = _list_col(table, "K2", 3)
    kap = np.stack([_col(table, c) for c in kcols], axis=1) if has_k else None
    paper = np.array(info.get("paper_kappa") or PAPER_KAPPA, dtype=float)
    groups = []
    for g, vals in enumerate(uniq):
        sel = np.flatnonzero(inv == g)
        label = ", ".join(f"{c} = {v:g}" for c, v in zip(others, vals)) if len(vals) else "all points"
        G = {
            "label": label,
            "values": dict(zip(others, map(float, vals))) if len(vals) else {},
            "points": int(sel.size),
            "ok": int(np.sum(status[sel] == "ok")),
            "singular": int(np.sum(status[sel] == "singular")),
            "invalid": int(np.sum(status[sel] == "invalid")),
        }
        if translate:
            G["stable"] = int(stable[sel].sum())
            G["unfolded_stable"] = int(ustable[sel].sum())
            # stable, but some hinge's attracting orbit comes within the fold margin of +-pi
            G["folded"] = G["stable"] - G["unfolded_stable"]
            fm = fmargin[sel][np.isfinite(fmargin[sel])]
            G["fold_margin"] = [float(fm.min()), float(fm.max())] if fm.size else None
            G["fraction_unfolded_stable"] = G["unfolded_stable"] / max(1, sel.size)
            us = sel[ustable[sel]]
            if us.size:
                best = int(us[np.argmax(speed[us])])
                G["fastest"] = {
                    "point": int(point[best]),
                    "speed": float(speed[best]),
                    "displacement_per_cycle": disp[best].tolist(),
                    "K1": K1[best].tolist(),
                    "K2": K2[best].tolist(),
                    "max_multiplier": float(np.nanmax(mult[best])),
                    "kappa": None if kap is None else kap[best].tolist(),
                }
            if kap is not None and np.linalg.norm(paper) > 0:
                u = kap[sel] / np.linalg.norm(kap[sel], axis=1, keepdims=True)
                cosang = u @ (paper / np.linalg.norm(paper))
                near = int(sel[np.nanargmax(cosang)])
                G["nearest_paper"] = {
                    "point": int(point[near]),
                    "angle_deg": float(np.degrees(np.arccos(np.clip(np.nanmax(cosang), -1, 1)))),
                    "status": str(status[near]),
                    "stable": bool(stable[near]),
                    "unfolded_stable": bool(ustable[near]),
                    "speed": float(speed[near]),
                    "max_multiplier": float(np.nanmax(mult[near])) if stable[near] else None,
                    "displacement_per_cycle": disp[near].tolist(),
                }
                if "fastest" in G and G["fastest"]["kappa"] is not None:
                    f = np.array(G["fastest"]["kappa"])
                    G["fastest"]["angle_to_paper_deg"] = float(
                        np.degrees(np.arccos(np.clip(f @ paper / (np.linalg.norm(f) * np.linalg.norm(paper)), -1, 1)))
                    )
                    if G["nearest_paper"]["speed"] > 0:
                        G["fastest"]["speed_over_paper"] = G["fastest"]["speed"] / G["nearest_paper"]["speed"]
        groups.append(G)
    return {"groups": groups, "group_columns": others, "kappa": has_k}


def atlas_groups(spec: SweepSpec) -> list[dict]:
    """The groups of the atlas before any point is computed: those :func:`atlas_summary` finds in the finished
    table (labels and values), for a product sweep; "all points" when they cannot be known in advance (a
    random sweep of more than 8 points)."""
    kcols = {"gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"}
    single = [{"label": "all points", "values": {}}]
    if spec.axes:
        cols, blocks = [], []
        for a in spec.axes:
            keep = [j for j, c in enumerate(a.param.columns) if c not in kcols]
            if keep:
                cols += [a.param.columns[j] for j in keep]
                blocks.append(np.unique(np.asarray(a.values, dtype=float)[:, keep], axis=0))
        if not cols:
            return single
        if math.prod(len(b) for b in blocks) > 8:
            return single
        import itertools

        combos = np.array([np.concatenate(rows) for rows in itertools.product(*blocks)])
    else:
        cols = [c for r in spec.random for c in r.param.columns if c not in kcols]
        if not cols or spec.n_points > 8:
            return single
        vals = dict(zip(spec.swept_columns, np.concatenate(spec.swept_values(0, spec.n_points), axis=1).T))
        combos = np.unique(np.stack([vals[c] for c in cols], axis=1), axis=0)
        if len(combos) > 8:
            return single
    return [
        {"label": ", ".join(f"{c} = {v:g}" for c, v in zip(cols, row)), "values": dict(zip(cols, map(float, row)))}
        for row in combos
    ]


def atlas_inputs(spec: SweepSpec, out: Path) -> tuple[Any, dict]:
    """The finished table ``out`` and the atlas' ``info`` (:func:`spec_info` with its :func:`atlas_summary`)."""
    import pyarrow.parquet as pq

    table = pq.read_table(out)
    info = spec_info(spec)
    info["summary"] = atlas_summary(table, info)
    return table, info


def _atlas_after_table(spec: SweepSpec, out: Path) -> str:
    """The atlas recording of a table already in place: one that cannot be written (a full disk, a directory in
    the way) is bad output (exit 2) whose message says that the complete table is kept."""
    try:
        return str(write_atlas(spec, out))
    except (OSError, RuntimeError) as e:
        raise ScenarioError(
            f"the table {out} is complete and kept, but its atlas recording could not be written "
            f"({e}). Free some space or remove what is in the way, then run again with --resume "
            "(it computes nothing and writes the atlas), or pass --no-record."
        ) from None


def write_atlas(spec: SweepSpec, out: Path) -> Path:
    """Write the atlas recording next to the table (``<out>.rrd``) and return its path."""
    from trident_cli.viz.atlas import write_atlas_recording

    table, info = atlas_inputs(spec, out)
    return write_atlas_recording(out.with_suffix(".rrd"), table, info)
