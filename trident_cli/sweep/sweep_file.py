"""The ``[sweep]`` table of a sweep file, as pydantic models (strict: an unknown key is an error), and the
JSON Schema of the sweep-file format; the axes and random keys are parsed by key in :mod:`trident_cli.sweep.points`."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema

from trident_cli.app.scenario import Scenario

#: Default points per task.
DEFAULT_CHUNK = 2000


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
