"""The sweepable keys: the dotted scenario keys that name a number, and the validator of one value of each."""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from trident_cli.app.scenario import Angle, GaitTable, KappaTable, Robot, ScenarioError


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
        p[key] = Param(key=key, kind=kind, columns=columns)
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
