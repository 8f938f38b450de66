"""A validated sweep file (:class:`SweepSpec`): parsing, loading, and what the atlas needs to know of it."""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from trident_cli.app.scenario import GaitTable, Robot, Scenario, ScenarioError, parse_scenario
from trident_cli.core.meta import __version__
from trident_cli.sweep.keys import Param, _q
from trident_cli.sweep.points import (
    MAX_ANY_POINTS,
    Axis,
    Points,
    RandomKey,
    _check_sizes,
    _parse_axis,
    _parse_random_key,
    _random_values,
    chunk_points,
)
from trident_cli.sweep.schema import table_schema
from trident_cli.sweep.sweep_file import SweepTable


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
        return chunk_points(self.base, self.case, self.params, self.swept_values(start, stop), start, stop)

    # -- the table --------------------------------------------------------------------------------

    def schema(self):
        """The output table's schema (columns in order, with the sweep text and version as metadata)."""
        return table_schema(self.swept_columns, self.mode, self.metadata())

    def metadata(self) -> dict[bytes, bytes]:
        return {
            b"trident.sweep": self.text.encode("utf-8"),
            b"trident.sweep_sha256": self.hash.encode(),
            b"trident.version": __version__.encode(),
            b"trident.mode": self.mode.encode(),
        }

    def describe(self) -> str:
        if self.axes:
            parts = [f"{a.param.key} ({a.size}, {a.spec})" for a in self.axes]
            return " x ".join(parts)
        return f"{self.samples} random samples (seed {self.seed}) of " + ", ".join(r.param.key for r in self.random)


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
    table = _sweep_table(src, data.pop("sweep", None))
    mode = _check_scenario(src, data, table)
    axes, rkeys, keys = _parse_keys(src, table)
    _check_conflicts(src, keys)
    _check_sections(src, data, axes, rkeys)
    sc = parse_scenario(_base_point(data, mode, keys, axes, rkeys), src)
    _check_some_robot_valid(src, sc, axes, rkeys)
    if sc.robot.links_per_branch != 2:
        raise ScenarioError(
            f"{src}: invalid sweep: `robot.links_per_branch` = {sc.robot.links_per_branch}: sweeps "
            "analyse the double-linked robot (links_per_branch = 2)."
        )
    spec = SweepSpec(
        source=src,
        text=text,
        base=sc,
        table=table,
        mode=mode,
        axes=axes,
        random=rkeys,
        samples=table.random.samples if table.random is not None else 0,
        seed=table.random.seed if table.random is not None else 0,
    )
    if math.prod(spec.shape) > MAX_ANY_POINTS:
        raise ScenarioError(
            f"{src}: invalid sweep: {spec.describe()} has {math.prod(spec.shape):,} points, more than "
            f"2^62 = {MAX_ANY_POINTS:,} (the most any sweep may have)."
        )
    return spec


def _sweep_table(src: str, raw: Any) -> SweepTable:
    """The file's ``[sweep]`` table validated, every unknown key and bad value named in one message."""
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
    return table


def _check_scenario(src: str, data: dict, table: SweepTable) -> str:
    """Refuse what a sweep does not analyse (requests, a centred gait, two modes); returns the mode."""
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
    return mode


def _parse_keys(src: str, table: SweepTable) -> tuple[list[Axis], list[RandomKey], list[str]]:
    """The axes (sizes checked before any is built) or the random keys, and the swept keys in file order."""
    if table.axes is not None:
        if not table.axes:
            raise ScenarioError(f"{src}: invalid sweep: `sweep.axes` is empty: give at least one axis.")
        _check_sizes(src, table.axes)  # before any axis is built
        axes = [_parse_axis(src, k, v) for k, v in table.axes.items()]
        return axes, [], [a.param.key for a in axes]
    extra = dict(table.random.model_extra or {})
    if not extra:
        raise ScenarioError(
            f'{src}: invalid sweep: `sweep.random` has no keys to sample: add e.g. "gait.epsilon" = [0.05, 0.3].'
        )
    rkeys = [_parse_random_key(src, k, v) for k, v in extra.items()]
    return [], rkeys, [r.param.key for r in rkeys]


def _check_sections(src: str, data: dict, axes: list[Axis], rkeys: list[RandomKey]) -> None:
    """Each swept key's extreme values (every value of a list) validated in its scenario table
    (:func:`_section_check`); a sphere's by its norm along +-(1, 1, 1)."""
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


def _base_point(data: dict, mode: str, keys: list[str], axes: list[Axis], rkeys: list[RandomKey]) -> dict:
    """The base point: the file's scenario with each swept key at its first value."""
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
    return base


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


def default_output(spec: SweepSpec) -> Path:
    return Path("recordings") / f"{spec.name}.parquet"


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
        "version": __version__,
    }
