"""The ``--json`` output: JSON-ready values, and one line of JSON written row by row (a million-cycle
run's schedule and arrays never sit in memory as text)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from trident_cli.model.gait import Gait


class ScheduleJSON(Sequence):
    """Every completed cycle's world-frame K1, K2, epsilon and omega (replaying them reproduces the run), as
    JSON-ready dicts made on demand: a million-cycle run does not hold a million dicts."""

    def __init__(self, schedule: list[Gait]) -> None:
        self._schedule = schedule

    def __len__(self) -> int:
        return len(self._schedule)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        g = self._schedule[k]
        return {
            "cycle": k % len(self),
            "K1": g.K1.tolist(),
            "K2": g.K2.tolist(),
            "epsilon": g.epsilon,
            "omega": g.omega,
        }


def schedule_json(schedule: list[Gait]) -> ScheduleJSON:
    """The ``schedule`` of the JSON (see :class:`ScheduleJSON`)."""
    return ScheduleJSON(schedule)


def write_json(obj: dict, out) -> None:
    """Write ``obj`` as one line of JSON to the text stream ``out``; large arrays and the schedule are
    written row by row, so that memory stays small whatever the number of cycles."""
    out.write("{")
    for i, (k, v) in enumerate(obj.items()):
        out.write((", " if i else "") + json.dumps(str(k)) + ": ")
        if isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[0] > 1000:
            _write_rows(out, (jsonable(row) for row in v))
        elif isinstance(v, ScheduleJSON):
            _write_rows(out, (v[j] for j in range(len(v))))
        else:
            out.write(json.dumps(jsonable(v)))
    out.write("}\n")


def _write_rows(out, rows) -> None:
    out.write("[")
    for j, row in enumerate(rows):
        out.write((", " if j else "") + json.dumps(row))
    out.write("]")


def jsonable(x: Any) -> Any:
    """``x`` with arrays, numpy scalars and paths made JSON types; non-finite floats become None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple | ScheduleJSON):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x
