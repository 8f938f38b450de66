"""Scenario files: the pydantic models of the TOML format, angle expressions, loading and clear errors.

Defaults live here, once, with their units in the field descriptions.  A scenario is read with the
standard library's ``tomllib``; unknown keys are errors so that typos cannot pass silently.
Angles may be numbers (radians) or strings of simple expressions in ``pi`` ("pi/2", "-2*pi/3"),
parsed by a small grammar (numbers, pi, + - * /, parentheses), never by ``eval``.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, WithJsonSchema, model_validator

from .geometry import Geometry

# ---------------------------------------------------------------------------------------------
# angle expressions

_TOKEN = re.compile(r"\s*(?:(\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?)|(pi)|(.))")


def parse_angle(text: str) -> float:
    """Value of an expression of numbers, ``pi``, + - * / and parentheses (no eval)."""
    tokens: list[tuple[str, str]] = []
    for m in _TOKEN.finditer(text.strip()):
        num, pi, op = m.groups()
        if num is not None:
            tokens.append(("num", num))
        elif pi is not None:
            tokens.append(("num", "pi"))
        elif op is not None and op in "+-*/()":
            tokens.append(("op", op))
        elif op is not None and not op.isspace():
            raise ValueError(f"unexpected {op!r} in angle expression {text!r} (use numbers, pi, + - * / and parentheses)")
    pos = 0

    def peek() -> tuple[str, str] | None:
        return tokens[pos] if pos < len(tokens) else None

    def take() -> tuple[str, str]:
        nonlocal pos
        tok = peek()
        if tok is None:
            raise ValueError(f"angle expression {text!r} ends too early")
        pos += 1
        return tok

    def expr() -> float:
        v = term()
        while (t := peek()) is not None and t[1] in "+-" and t[0] == "op":
            take()
            v = v + term() if t[1] == "+" else v - term()
        return v

    def term() -> float:
        v = factor()
        while (t := peek()) is not None and t[1] in "*/" and t[0] == "op":
            take()
            if t[1] == "*":
                v = v * factor()
            else:
                den = factor()
                if den == 0:
                    raise ValueError(f"division by zero in angle expression {text!r}")
                v = v / den
        return v

    def factor() -> float:
        kind, val = take()
        if kind == "num":
            return math.pi if val == "pi" else float(val)
        if val == "-":
            return -factor()
        if val == "+":
            return factor()
        if val == "(":
            v = expr()
            if take() != ("op", ")"):
                raise ValueError(f"missing ')' in angle expression {text!r}")
            return v
        raise ValueError(f"unexpected {val!r} in angle expression {text!r}")

    if not tokens:
        raise ValueError("empty angle expression")
    value = expr()
    if pos != len(tokens):
        raise ValueError(f"unexpected {tokens[pos][1]!r} in angle expression {text!r}")
    return value


def _angle(v: Any) -> Any:
    if isinstance(v, str):
        return parse_angle(v)
    return v


Angle = Annotated[
    float,
    BeforeValidator(_angle),
    WithJsonSchema({"anyOf": [{"type": "number"}, {"type": "string", "description": "expression in pi, e.g. \"-pi/2\""}],
                    "description": "angle in radians: a number or an expression in pi"}),
]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    # strict: true is not 1, "2" is not 2 (angle strings are parsed before validation)
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True, strict=True)


class Robot(_Strict):
    """Robot dimensions (lengths in the paper's unit: the body's circumradius is 1 by default)."""

    body_radius: float = Field(1.0, gt=0, description="distance from the body centre P to a root joint (length)")
    link_length: float = Field(2.0, gt=0, description="length L of every link (length)")
    wheel_offset: float = Field(1.0, gt=0, description="distance d of a link's wheel from its proximal joint (length), 0 < d <= L")
    links_per_branch: int = Field(2, ge=1, le=8, description="links N per branch (2: the paper's robot; 1: single-linked)")
    singularity_threshold: float = Field(1e-3, gt=0, description="stop a Case-2 run when the smallest singular value of the proximal-wheel block (rows [n_k, n_k . J W_k]: the third column is a length, so the threshold scales with the robot) falls to this; > 0 (0 would let a run pass through a singular posture)")

    @model_validator(mode="after")
    def _d_le_L(self) -> Robot:
        if self.wheel_offset > self.link_length:
            raise ValueError(f"wheel_offset ({self.wheel_offset}) must not exceed link_length ({self.link_length})")
        return self

    def geometry(self) -> Geometry:
        return Geometry(self.body_radius, self.link_length, self.wheel_offset, self.links_per_branch)


class Initial(_Strict):
    """Initial state."""

    shape: list[Angle] = Field(
        default_factory=lambda: [math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0, 0.0],
        description="joint angles phi_11 phi_21 phi_31, phi_12 phi_22 phi_32, ... (3N entries, rad)",
    )
    pose: list[Angle] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3,
                              description="pose [x, y, theta0] of the body centre P (length, length, rad)")


class KappaTable(_Strict):
    """kappa of eq. (17): the coefficients of g12, g23, g31 (dimensionless)."""

    k12: float = 0.0
    k23: float = 0.0
    k31: float = 0.0


class GaitTable(_Strict):
    """The periodic input of eq. (11), (14) and how long to run it."""

    epsilon: float = Field(0.2, gt=0, le=10, description="amplitude eps of eq. (14) (rad in Case 2, length in Case 1)")
    omega: float = Field(1.0, gt=0, le=1e3, description="angular frequency omega of eq. (14) (rad/s); period T = 2 pi / omega")
    cycles: int = Field(60, ge=1, le=1_000_000, description="cycles to run; with a goal or a target, the most cycles allowed")
    K1: Vec3 | None = Field(None, description="explicit gait: K1 of eq. (11), run exactly as given (with K2)")
    K2: Vec3 | None = Field(None, description="explicit gait: K2 of eq. (11), run exactly as given (with K1)")
    kappa: KappaTable | None = Field(None, description="gait from kappa, with the canonical K1, K2 of eq. (18)")
    centered: bool = Field(False, description="Case 2: centre the root-joint loop on the initial posture by a lead-in that moves the roots to the loop's start")

    @model_validator(mode="after")
    def _one_gait(self) -> GaitTable:
        if (self.K1 is None) != (self.K2 is None):
            raise ValueError("give both K1 and K2 (an explicit gait), or neither")
        if self.K1 is not None and self.kappa is not None:
            raise ValueError("give either K1 and K2, or kappa, not both")
        return self

    @property
    def explicit(self) -> bool:
        return self.K1 is not None or self.kappa is not None


class TranslateTable(_Strict):
    """A translation request (Procedure 1): a displacement per cycle, or a goal to reach in closed loop."""

    direction: list[Angle] | None = Field(None, min_length=2, max_length=3,
                                          description="wanted displacement per cycle in the world, [dx, dy] or [dx, dy, dtheta0] (length, length, rad)")
    goal: list[Angle] | None = Field(None, min_length=2, max_length=3,
                                     description="closed loop: reach this position [x, y] or pose [x, y, theta0]")
    tolerance: float = Field(1e-3, gt=0, description="goal: position tolerance (length)")
    heading_tolerance: float = Field(1e-3, gt=0, description="goal: heading tolerance when theta0 is given (rad)")
    max_step: float = Field(0.05, gt=0, description="goal: the largest displacement asked of one cycle (length), so that small-amplitude design stays valid")
    max_turn: float = Field(0.05, gt=0, description="goal with a heading: the largest turn asked of one cycle (rad)")

    @model_validator(mode="after")
    def _one_request(self) -> TranslateTable:
        if (self.direction is None) == (self.goal is None):
            raise ValueError("give exactly one of direction (displacement per cycle) or goal (closed loop)")
        if self.direction is not None and np.linalg.norm(self.direction) == 0:
            raise ValueError("direction must not be zero")
        return self


class ReshapeTable(_Strict):
    """A reshaping request (Procedure 2 or the exact method): reach a shape with the pose unchanged."""

    target_shape: list[Angle] = Field(default_factory=lambda: [0.0] * 6, description="phi_ref, 3N joint angles (rad)")
    hinge_vicinity: Angle = Field(-2.7, description="phi_.2^# of eq. (30): the hinge value near the stable equilibrium (rad); not +-pi, where a folded hinge cannot move")
    method: Literal["paper", "exact"] = Field("paper", description="\"paper\": Procedure 2; \"exact\": closed-loop shooting on the exact per-cycle map")
    tolerance: float = Field(1e-3, gt=0, description="\"exact\": max joint error to stop at (rad)")
    approach_cycles: int | None = Field(None, ge=1, description="\"paper\": cycles of the M1 approach (phase A); the rest of gait.cycles is the M2 transfer. Default gait.cycles // 6: a short approach leaves the transfer enough cycles near phi_.2^# for its O(eps^3) drift to reach phi_ref")


class Scenario(_Strict):
    """A trident scenario file."""

    name: str = Field("scenario", min_length=1, description="used for the recording's name and file")
    description: str = Field("", description="free text")
    mode: Literal["translate", "reshape"] | None = Field(
        None, description="which command the scenario is for; inferred from [translate] or [reshape], else translate")
    robot: Robot = Field(default_factory=Robot)
    initial: Initial = Field(default_factory=Initial)
    gait: GaitTable = Field(default_factory=GaitTable)
    translate: TranslateTable | None = None
    reshape: ReshapeTable | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        n = 3 * self.robot.links_per_branch
        if len(self.initial.shape) != n:
            raise ValueError(f"initial.shape has {len(self.initial.shape)} angles; a robot with "
                             f"{self.robot.links_per_branch} links per branch needs 3N = {n}")
        if self.translate is not None and self.reshape is not None:
            raise ValueError("a scenario has a [translate] or a [reshape] table, not both")
        if self.translate is not None and self.gait.explicit:
            raise ValueError("with a [translate] request the gait is designed: remove gait.K1/K2/kappa")
        if self.reshape is not None:
            if self.reshape.method == "paper" and self.robot.links_per_branch != 2:
                raise ValueError("reshape.method = \"paper\" (Procedure 2) is defined for two links per branch "
                                 "(roots and hinges); use method = \"exact\" for this robot")
            if self.reshape.method == "paper" and abs(abs(self.reshape.hinge_vicinity) - math.pi) < 0.05:
                raise ValueError(f"reshape.hinge_vicinity = {self.reshape.hinge_vicinity:.4g} is (nearly) folded: "
                                 "at +-pi a hinge cannot move (the paper uses -2.7); choose a value at least 0.05 from "
                                 "+-pi")
            if self.gait.explicit:
                raise ValueError("with a [reshape] request the gait is designed: remove gait.K1/K2/kappa")
            if self.reshape.approach_cycles is not None and self.reshape.approach_cycles >= self.gait.cycles:
                raise ValueError(f"reshape.approach_cycles ({self.reshape.approach_cycles}) must be smaller than "
                                 f"gait.cycles ({self.gait.cycles}): the M2 transfer needs cycles too")
            if len(self.reshape.target_shape) != n:
                raise ValueError(f"reshape.target_shape has {len(self.reshape.target_shape)} angles; it needs 3N = {n}")
        if self.translate is None and self.reshape is None and not self.gait.explicit:
            raise ValueError("nothing to run: give an explicit gait (gait.K1 and gait.K2, or gait.kappa) or a "
                             "[translate] / [reshape] request")
        if self.mode is None:
            object.__setattr__(self, "mode", "reshape" if self.reshape is not None else "translate")
        if self.mode == "translate" and self.reshape is not None:
            raise ValueError("mode = \"translate\" does not go with a [reshape] table")
        if self.mode == "reshape" and self.translate is not None:
            raise ValueError("mode = \"reshape\" does not go with a [translate] table")
        return self

    def geometry(self) -> Geometry:
        return self.robot.geometry()

    def explicit_gait(self):
        """The explicit gait (K1, K2 as given, or the canonical pair of kappa), or None for a request."""
        from .gait import Gait, Kappa

        g = self.gait
        if g.K1 is not None:
            return Gait(np.array(g.K1), np.array(g.K2), g.epsilon, g.omega)
        if g.kappa is not None:
            return Gait.from_kappa(Kappa(g.kappa.k12, g.kappa.k23, g.kappa.k31), g.epsilon, g.omega)
        return None

    def xi0(self) -> np.ndarray:
        return np.array(list(self.initial.shape) + list(self.initial.pose), dtype=float)

    @property
    def case(self) -> int:
        """1 for reshape (u = base velocity, eq. (4)), 2 for translate (u = root joint rates, eq. (8))."""
        return 1 if self.mode == "reshape" else 2


class ScenarioError(Exception):
    """A scenario that cannot be used; the message is one paragraph naming the file, the field and the fix."""


def _fmt_loc(loc: tuple) -> str:
    return ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in loc).replace(".[", "[")


def _allowed_keys(loc: tuple) -> list[str]:
    model: Any = Scenario
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part)
        if field is None:
            return []
        ann = field.annotation
        args = getattr(ann, "__args__", ()) or (ann,)
        nxt = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
        if not nxt:
            return []
        model = nxt[0]
    return list(model.model_fields)


def format_validation_error(source: str, err: ValidationError) -> str:
    """One paragraph naming the file, each offending field, what is allowed and the fix."""
    parts = []
    for e in err.errors():
        loc = tuple(e["loc"])
        where = _fmt_loc(loc)
        if e["type"] == "extra_forbidden":
            key = str(loc[-1])
            allowed = _allowed_keys(loc)
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" Did you mean `{close[0]}`?" if close else ""
            parts.append(f"unknown key `{where}`.{hint} Allowed here: {', '.join(allowed) or '(none)'}.")
        else:
            msg = e["msg"].removeprefix("Value error, ")
            got = e.get("input")
            got_s = "" if isinstance(got, dict) or got is None else f" (got {got!r})"
            parts.append(f"`{where}`: {msg}{got_s}." if where else f"{msg}.")
    return f"{source}: invalid scenario: " + " ".join(parts)


def parse_scenario(data: dict, source: str = "<scenario>") -> Scenario:
    """Validate a scenario given as a dict; raises :class:`ScenarioError`."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_validation_error(source, err)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raises :class:`ScenarioError` with a clear message."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such scenario file. Give the path of a .toml scenario (see scenarios/).") from None
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a directory, not a scenario file. Give the path of a .toml file.") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{p}: not UTF-8 text ({e.reason} at byte {e.start}). Save the scenario as UTF-8 TOML.") from None
    except OSError as e:
        raise ScenarioError(f"{p}: cannot be read ({e.strerror}).") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        where = str(e)
        if "end of document" in where:
            last = text.rstrip("\n").count("\n") + 1
            where += f" (the file's last line is {last}: something opened there or before is not closed)"
        raise ScenarioError(f"{p}: TOML syntax error: {where}. Fix the line it names (see https://toml.io).") from None
    return parse_scenario(data, str(p))


def default_scenario_path(name: str) -> Path:
    """Path of a scenario shipped inside the package (``trident_cli.scenarios``)."""
    res = resources.files("trident_cli.scenarios").joinpath(name)
    return Path(str(res))


DEFAULT_TRANSLATE = "paper_fig3_translation.toml"
DEFAULT_RESHAPE = "paper_fig6_8_reshape.toml"


def json_schema() -> dict:
    """The JSON Schema of the scenario format (for editors)."""
    return Scenario.model_json_schema()
