"""The axes and random keys of a sweep (counted before they are built), and the points of a chunk resolved
to the analysis' inputs."""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from trident_cli.app.scenario import KappaTable, Robot, Scenario, ScenarioError
from trident_cli.model.gait import canonical_K
from trident_cli.model.geometry import DEFAULT_WIDTH_FRACTION
from trident_cli.sweep.keys import Param, _q, _resolve_key, _value

#: The most values one axis may hold.  An axis' values are built in memory when the file is read (and sent to
#: every worker): 10^7 is 80 MB for a scalar axis, 240 MB for a sphere of kappa directions.  The sizes are
#: counted from the file, before any axis is built.
MAX_AXIS_VALUES = 10**7
#: The most points of any sweep (the point index is an int64).
MAX_ANY_POINTS = 2**62
#: Points of a random sweep are drawn in blocks of this size, each from its own seeded generator.
RANDOM_BLOCK = 4096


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
        return Axis(param=p, values=vals, spec="list")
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
        return Axis(param=p, values=fibonacci_sphere(n) * norm, spec="sphere")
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
    return Axis(param=p, values=vals[:, None], spec=form)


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
        return RandomKey(param=p, norm=_norm(src, f"{where}.norm", raw["norm"]))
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
    return RandomKey(param=p, low=lo, high=hi)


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


class _Swept:
    """The swept values of a chunk of P points by key ((P, width) each): a key's column, or the base point's
    value on every point when the key is not swept."""

    def __init__(self, values: dict[str, np.ndarray], P: int) -> None:
        self.values, self.P = values, P

    def __contains__(self, key: str) -> bool:
        return key in self.values

    def scalar(self, key: str, default: float) -> np.ndarray:
        return self.values[key][:, 0].astype(float) if key in self.values else np.full(self.P, float(default))

    def vec(self, key: str, default) -> np.ndarray:
        """A vector key, swept whole (``key``) or by component (``key.i``), else the default on every point."""
        out = np.tile(np.asarray(default, dtype=float), (self.P, 1))
        if key in self.values:
            out[:] = self.values[key]
        for i in range(out.shape[1]):
            if f"{key}.{i}" in self.values:
                out[:, i] = self.values[f"{key}.{i}"][:, 0]
        return out


def chunk_points(
    base: Scenario, case: int, params: list[Param], values: list[np.ndarray], start: int, stop: int
) -> Points:
    """Points start..stop-1 resolved to the analysis' inputs, from the swept ``values`` of ``params`` (one
    (P, width) array per key) and the ``base`` point for every key not swept."""
    sw = _Swept({p.key: v for p, v in zip(params, values)}, stop - start)
    r = base.robot
    body = sw.scalar("robot.body_radius", r.body_radius)
    L = sw.scalar("robot.link_length", r.link_length)
    d = sw.scalar("robot.wheel_offset", r.wheel_offset)
    thr = sw.scalar("robot.singularity_threshold", r.singularity_threshold)
    # an omitted width is a tenth of each point's link (geometry.DEFAULT_WIDTH_FRACTION)
    width = (
        sw.scalar("robot.link_width", r.link_width)
        if r.link_width is not None or "robot.link_width" in sw
        else DEFAULT_WIDTH_FRACTION * L
    )
    eps = sw.scalar("gait.epsilon", base.gait.epsilon)
    K1, K2 = _gait_K(sw, base.gait)
    invalid = _robot_problems(sw, r, np.stack([body, L, d, thr, width], axis=1))
    _check_loops(invalid, eps, K1, K2)
    shape, pose = sw.vec("initial.shape", base.initial.shape), sw.vec("initial.pose", base.initial.pose)
    xi0 = np.concatenate([shape, pose], axis=1)
    columns: dict[str, np.ndarray] = {}
    for p in params:
        for j, c in enumerate(p.columns):
            columns[c] = np.ascontiguousarray(sw.values[p.key][:, j], dtype=float)
    return Points(
        case=case,
        index=np.arange(start, stop, dtype=np.int64),
        columns=columns,
        body_radius=body,
        link_length=L,
        wheel_offset=d,
        threshold=thr,
        xi0=xi0,
        K1=K1,
        K2=K2,
        epsilon=eps,
        omega=sw.scalar("gait.omega", base.gait.omega),
        invalid=invalid,
        link_width=width,
    )


def _gait_K(sw: _Swept, g) -> tuple[np.ndarray, np.ndarray]:
    """Each point's (K1, K2): given explicitly, or the canonical pair of its kappa (eq. (18))."""
    if g.K1 is not None or any(k.startswith("gait.K") for k in sw.values):
        return sw.vec("gait.K1", g.K1), sw.vec("gait.K2", g.K2)
    base_k = g.kappa or KappaTable()
    kap = sw.vec("gait.kappa", [base_k.k12, base_k.k23, base_k.k31])
    for i, c in enumerate(("k12", "k23", "k31")):
        if f"gait.kappa.{c}" in sw:
            kap[:, i] = sw.values[f"gait.kappa.{c}"][:, 0]
    return canonical_K(kap)


def _robot_problems(sw: _Swept, r: Robot, robots: np.ndarray) -> list:
    """Per point, why its robot (body_radius, link_length, wheel_offset, singularity_threshold, link_width) breaks
    the robot's own rules (wheel_offset <= link_length, the lengths' ratio, ...), or None; checked once per
    distinct robot."""
    invalid: list = [None] * sw.P
    if any(k.startswith("robot.") for k in sw.values):
        combos, inv = np.unique(robots, axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        for c, row in enumerate(combos):
            why = _robot_problem(r, row)
            if why is not None:
                for i in np.flatnonzero(inv == c):
                    invalid[i] = why
    return invalid


def _check_loops(invalid: list, eps: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> None:
    """Mark the points whose loop eps |K| (|K1| = |K2| = sqrt|kappa| for a kappa gait) exceeds the designs' bound."""
    bound = _loop_bound()
    loop = eps * np.maximum(np.linalg.norm(K1, axis=1), np.linalg.norm(K2, axis=1))
    for i in np.flatnonzero(~(loop <= bound * (1 + 1e-12))):
        if invalid[i] is None:
            invalid[i] = (
                f"the gait's loop epsilon * |K| = {float(loop[i]):.4g} exceeds {bound:.4g} (pi, the bound "
                "every design uses): beyond it the small-amplitude analysis does not hold"
            )
