"""Scenario files: the pydantic models of the TOML format, angle expressions, loading and clear errors.

Defaults live here, once, with their units in the field descriptions.  A scenario is read with the
standard library's ``tomllib``; unknown keys are errors so that typos cannot pass silently.
Angles may be numbers (radians) or strings of simple expressions in ``pi`` ("pi/2", "-2*pi/3"),
parsed by a small grammar (numbers, pi, + - * /, parentheses), never by ``eval``.

Every input a user can type ends in a :class:`ScenarioError` with one readable paragraph, never in an
exception from deeper down: the file's size, kind and encoding are checked before it is parsed, its
nesting and its angle expressions are bounded, and every number is bounded to what the model supports
(the limits below, each with the reason it has).
"""

from __future__ import annotations

import difflib
import math
import os
import re
import reprlib
import stat
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from trident_cli.model.geometry import Geometry

# ---------------------------------------------------------------------------------------------
# limits: what a scenario may hold, and why

#: The largest scenario file read (bytes).  The longest shipped scenario is under 2 KiB; a file of
#: megabytes is the wrong file (or a device), and reading it whole would only cost memory and time.
MAX_FILE_BYTES = 1 << 20
#: Containers (tables, arrays) nested deeper than this are refused before validation: the format needs
#: three (a table, a sub-table such as gait.kappa, a list of numbers).
MAX_NESTING = 8
#: An angle expression longer than this, or nested deeper (parentheses and signs), is refused: the
#: parser is recursive, and no angle needs more than a few symbols.
MAX_ANGLE_CHARS = 200
MAX_ANGLE_DEPTH = 32
#: Lengths (body radius, link length, wheel offset), in a unit near the body radius (the paper's).
LENGTH_RANGE = (1e-3, 1e3)
#: The largest ratio between two of body_radius, link_length, wheel_offset.  Measured: the hinge
#: analysis (each branch's first-order hinge increment as a low-degree trigonometric polynomial) works
#: at every corner of this range and fails beyond it (link_length / wheel_offset = 3e4, 1e6;
#: link_length / body_radius = 1e6; body_radius / wheel_offset = 1e-6).
MAX_LENGTH_RATIO = 1e3
#: Angles (shape, heading, target, hinge vicinity), rad: beyond about 160 turns the float spacing of an
#: angle (2e-13 at 1e3) would no longer be small against the simulator's accuracy (1e-11 per cycle).
MAX_ANGLE = 1e3
#: Positions (pose x, y and goal x, y), lengths: far beyond any run of at most 10^6 cycles.
MAX_POSITION = 1e6
#: A requested displacement per cycle, each entry (length or rad): no loop of at most MAX_LOOP comes
#: near it, so larger requests are typos.
MAX_DIRECTION = 1e3
#: Entries of K1, K2 (dimensionless) and of kappa: the loop bound below is what matters; these only keep
#: K1 x K2 finite (1e300 entries made kappa infinite).
MAX_GAIN = 1e6
MAX_KAPPA = 1e12
#: No posture's singularity margin exceeds sqrt(3/2): the proximal block's first two columns hold three unit
#: normals, so their squared norms add up to 3 and the smaller is at most sqrt(3/2), which bounds the
#: smallest singular value.  A threshold at or above it would call every posture singular.
MAX_MARGIN = math.sqrt(1.5)
#: Other tolerances and step bounds of the requests (lengths or rad).
MAX_REQUEST_BOUND = 1e6
#: Text fields.  The name becomes the recording's file name (`recordings/<name>.rrd`, and a temporary
#: name about 40 characters longer), so it must fit a file name of 255 bytes.
MAX_NAME_CHARS = 128
MAX_DESCRIPTION_CHARS = 10_000
#: Error messages: at most this many errors, each quoting at most this much of the value it got, and
#: the whole message at most this long, so that a hostile file cannot print pages.
MAX_ERRORS_SHOWN = 5
MAX_GOT_CHARS = 60
MAX_KEY_CHARS = 40
MAX_MESSAGE_CHARS = 2000


def _max_loop() -> float:
    """The designs' bound on the loop eps |K| (one constant for the package, in gait.py)."""
    try:
        from trident_cli.model.gait import MAX_LOOP
    except ImportError:  # pragma: no cover - a gait module from before MAX_LOOP moved there
        return math.pi
    return float(MAX_LOOP)


_short_repr = reprlib.Repr()
_short_repr.maxstring = MAX_GOT_CHARS
_short_repr.maxother = MAX_GOT_CHARS
_short_repr.maxlong = 24
_short_repr.maxlevel = 3
_short_repr.maxlist = _short_repr.maxtuple = 6
_short_repr.maxdict = 4


def _short(value: Any) -> str:
    """A repr short enough for one line of an error message (deep and long values are elided)."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**15:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else None
        return f"an integer of {digits} digits" if digits else "an integer of more than 4000 digits"
    try:
        text = _short_repr.repr(value)
    except (RecursionError, ValueError):  # pragma: no cover - reprlib bounds the depth already
        text = f"<{type(value).__name__}>"
    return text if len(text) <= MAX_GOT_CHARS + 10 else text[:MAX_GOT_CHARS] + "..."


# ---------------------------------------------------------------------------------------------
# angle expressions

# ASCII: float() would also take other scripts' digits, which no angle is written in
_TOKEN = re.compile(r"\s*(?:(\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?)|(pi)|(.))", re.ASCII)


def parse_angle(text: str) -> float:
    """Value of an expression of numbers, ``pi``, + - * / and parentheses (no eval).

    At most :data:`MAX_ANGLE_CHARS` characters and :data:`MAX_ANGLE_DEPTH` levels of parentheses and
    signs; longer or deeper expressions raise ``ValueError`` like any other bad expression.
    """
    shown = _short(text)
    if len(text) > MAX_ANGLE_CHARS:
        raise ValueError(
            f"angle expression of {len(text)} characters is too long (at most {MAX_ANGLE_CHARS}): "
            'write the number, or a short expression such as "-2*pi/3"'
        )
    tokens = _angle_tokens(text, shown)
    if not tokens:
        raise ValueError("empty angle expression")
    return _AngleParser(tokens, shown).parse()


def _angle_tokens(text: str, shown: str) -> list[tuple[str, str]]:
    """The tokens of an angle expression: ("num", digits or "pi") and ("op", one of + - * / ( ))."""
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
            raise ValueError(
                f"unexpected {op!r} in angle expression {shown} (use numbers, pi, + - * / and parentheses)"
            )
    return tokens


class _AngleParser:
    """Recursive descent over the tokens: expr = term (+- term)*, term = factor (*/ factor)*,
    factor = number | pi | -factor | +factor | (expr)."""

    def __init__(self, tokens: list[tuple[str, str]], shown: str) -> None:
        self.tokens, self.shown = tokens, shown
        self.pos = 0
        self.depth = 0

    def parse(self) -> float:
        value = self.expr()
        if self.pos != len(self.tokens):
            raise ValueError(f"unexpected {self.tokens[self.pos][1]!r} in angle expression {self.shown}")
        return value

    def peek(self) -> tuple[str, str] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def take(self) -> tuple[str, str]:
        tok = self.peek()
        if tok is None:
            raise ValueError(f"angle expression {self.shown} ends too early")
        self.pos += 1
        return tok

    def deeper(self) -> None:
        # the grammar recurses once per parenthesis or sign: bounding them bounds the stack
        self.depth += 1
        if self.depth > MAX_ANGLE_DEPTH:
            raise ValueError(
                f"angle expression {self.shown} is nested more than {MAX_ANGLE_DEPTH} levels deep "
                "(parentheses or signs): simplify it"
            )

    def expr(self) -> float:
        v = self.term()
        while (t := self.peek()) is not None and t[1] in "+-" and t[0] == "op":
            self.take()
            v = v + self.term() if t[1] == "+" else v - self.term()
        return v

    def term(self) -> float:
        v = self.factor()
        while (t := self.peek()) is not None and t[1] in "*/" and t[0] == "op":
            self.take()
            if t[1] == "*":
                v = v * self.factor()
            else:
                den = self.factor()
                if den == 0:
                    raise ValueError(f"division by zero in angle expression {self.shown}")
                v = v / den
        return v

    def factor(self) -> float:
        kind, val = self.take()
        if kind == "num":
            return math.pi if val == "pi" else float(val)
        if val in "-+(":
            self.deeper()
            if val == "-":
                v = -self.factor()
            elif val == "+":
                v = self.factor()
            else:
                v = self.expr()
                if self.take() != ("op", ")"):
                    raise ValueError(f"missing ')' in angle expression {self.shown}")
            self.depth -= 1
            return v
        raise ValueError(f"unexpected {val!r} in angle expression {self.shown}")


def _angle(v: Any) -> Any:
    if isinstance(v, str):
        return parse_angle(v)
    return v


def _within(limit: float, what: str, why: str):
    """An after-validator: |value| <= limit, else a message saying what the limit is for."""

    def check(v: float) -> float:
        if not abs(v) <= limit:
            raise ValueError(f"{what} must be within +-{limit:g} ({why})")
        return v

    return AfterValidator(check)


_ANGLE_WHY = (
    "beyond that the float spacing of an angle is no longer small against the simulator's accuracy; "
    "write it wrapped into [-pi, pi)"
)
Angle = Annotated[
    float,
    BeforeValidator(_angle),
    _within(MAX_ANGLE, "an angle (rad)", _ANGLE_WHY),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "number", "minimum": -MAX_ANGLE, "maximum": MAX_ANGLE},
                {"type": "string", "maxLength": MAX_ANGLE_CHARS, "description": 'expression in pi, e.g. "-pi/2"'},
            ],
            "description": f"angle in radians: a number or an expression in pi, |angle| <= {MAX_ANGLE:g}",
        }
    ),
]
#: A number that may also be written as an expression (a pose, a goal, a displacement: lengths and angles
#: in one list); each list's model checks the angle entries against MAX_ANGLE.
Coordinate = Annotated[
    float,
    BeforeValidator(_angle),
    _within(MAX_POSITION, "a coordinate", "far beyond any run of at most 10^6 cycles"),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "number", "minimum": -MAX_POSITION, "maximum": MAX_POSITION},
                {"type": "string", "maxLength": MAX_ANGLE_CHARS, "description": 'expression in pi, e.g. "pi/4"'},
            ],
            "description": "a number (length, or rad for a heading) or an expression in pi",
        }
    ),
]
Gain = Annotated[
    float, _within(MAX_GAIN, "a gain entry", "the loop eps |K| is what a gait may use; these only keep K1 x K2 finite")
]
Vec3 = Annotated[list[Gain], Field(min_length=3, max_length=3)]

#: Characters that would rewrite the terminal or the file name when a name is printed: C0/C1 controls
#: (escape sequences, line breaks) and the bidirectional overrides.
_NAME_FORBIDDEN = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u2028\u2029\u202a-\u202e\u2066-\u2069]")
#: A description may hold line breaks and tabs, not the other controls.
_TEXT_FORBIDDEN = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


class _Strict(BaseModel):
    # strict: true is not 1, "2" is not 2 (angle strings are parsed before validation)
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True, strict=True)


def _check_entries(values: list[float] | None, where: str, angle_at: set[int]) -> None:
    """Angle entries of a mixed list (pose, goal, direction) within MAX_ANGLE."""
    if values is None:
        return
    for i in sorted(angle_at):
        if i < len(values) and not abs(values[i]) <= MAX_ANGLE:
            raise ValueError(
                f"{where}[{i}] = {values[i]:.4g} is an angle (rad) and must be within +-{MAX_ANGLE:g} ({_ANGLE_WHY})"
            )


_LENGTH_NOTE = (
    f"; within [{LENGTH_RANGE[0]:g}, {LENGTH_RANGE[1]:g}] and within a factor {MAX_LENGTH_RATIO:g} of the "
    "other two lengths, the range in which the model's hinge analysis is measured to work"
)


class Robot(_Strict):
    """Robot dimensions (lengths in the paper's unit: the body's circumradius is 1 by default)."""

    body_radius: float = Field(
        1.0,
        gt=0,
        description="distance from the body centre P to a root joint (length)" + _LENGTH_NOTE,
        json_schema_extra={"minimum": LENGTH_RANGE[0], "maximum": LENGTH_RANGE[1]},
    )
    link_length: float = Field(
        2.0,
        gt=0,
        description="length L of every link (length)" + _LENGTH_NOTE,
        json_schema_extra={"minimum": LENGTH_RANGE[0], "maximum": LENGTH_RANGE[1]},
    )
    wheel_offset: float = Field(
        1.0,
        gt=0,
        description="distance d of a link's wheel from its proximal joint (length), 0 < d <= L" + _LENGTH_NOTE,
        json_schema_extra={"minimum": LENGTH_RANGE[0], "maximum": LENGTH_RANGE[1]},
    )
    links_per_branch: int = Field(
        2, ge=1, le=8, description="links N per branch (2: the paper's robot; 1: single-linked)"
    )
    link_width: float | None = Field(
        None,
        ge=0,
        description="width w of a link and of its wheel (length), 0 <= w <= "
        "L; default (omitted) a tenth of link_length, 0.2 on the paper's robot.  It sets the "
        "fold margin alpha = asin(min(1, w / min(d, L - d))) (rad, 0.2014 on the paper's robot): "
        "a hinge attractor within alpha of +-pi anywhere along its cycle counts as folded, a "
        "wheel touching the other link's bar",
    )
    singularity_threshold: float = Field(
        1e-3,
        gt=0,
        json_schema_extra={"exclusiveMaximum": MAX_MARGIN},
        description=(
            "stop a Case-2 run when the smallest singular value of the proximal-wheel block (rows [n_k, n_k . J W_k]: "
            "the third column is a length, so the threshold scales with the robot) falls to this; > 0 (0 would let a "
            "run pass through a singular posture) and < sqrt(3/2), the most any posture's margin can be (the block's "
            "first two columns hold three unit normals), so that some posture is not singular"
        ),
    )

    @field_validator("body_radius", "link_length", "wheel_offset")
    @classmethod
    def _length_in_range(cls, v: float) -> float:
        lo, hi = LENGTH_RANGE
        if not lo <= v <= hi:
            raise ValueError(
                f"must be within [{lo:g}, {hi:g}] (lengths in a unit near the body radius, as the "
                "paper's: the singularity threshold and gait.epsilon of Case 1 are lengths in that unit "
                "too); rescale the robot's lengths"
            )
        return v

    @field_validator("singularity_threshold")
    @classmethod
    def _threshold_below_the_largest_margin(cls, v: float) -> float:
        if not v < MAX_MARGIN:
            raise ValueError(
                f"must be below sqrt(3/2) = {MAX_MARGIN:.4f}: no posture's singularity margin reaches that "
                "(the proximal block's first two columns hold three unit normals), so every posture would "
                "count as singular; the default is 1e-3"
            )
        return v

    @model_validator(mode="after")
    def _d_le_L(self) -> Robot:
        if self.wheel_offset > self.link_length:
            raise ValueError(
                f"wheel_offset ({self.wheel_offset:.6g}) must not exceed link_length ({self.link_length:.6g})"
            )
        if self.link_width is not None and not self.link_width <= self.link_length:
            raise ValueError(
                f"link_width ({self.link_width:.6g}) must not exceed link_length ({self.link_length:.6g}): "
                "it is the width of a link and its wheel (omit it for a tenth of the link length)"
            )
        lengths = {"body_radius": self.body_radius, "link_length": self.link_length, "wheel_offset": self.wheel_offset}
        big = max(lengths, key=lengths.get)
        small = min(lengths, key=lengths.get)
        if lengths[big] > MAX_LENGTH_RATIO * lengths[small]:
            raise ValueError(
                f"{big} / {small} = {lengths[big] / lengths[small]:.3g} is beyond {MAX_LENGTH_RATIO:g}: "
                "the model's hinge analysis (each branch's hinge increment as a low-degree trigonometric "
                f"polynomial) is measured to fail at such ratios; keep the three lengths within a factor "
                f"{MAX_LENGTH_RATIO:g} of each other"
            )
        return self

    def geometry(self) -> Geometry:
        return Geometry(
            body_radius=self.body_radius,
            link_length=self.link_length,
            wheel_offset=self.wheel_offset,
            links_per_branch=self.links_per_branch,
            link_width=self.link_width,
        )


class Initial(_Strict):
    """Initial state."""

    shape: list[Angle] = Field(
        default_factory=lambda: [math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0, 0.0],
        description=(
            f"joint angles phi_11 phi_21 phi_31, phi_12 phi_22 phi_32, ... (3N entries, rad, |angle| <= {MAX_ANGLE:g})"
        ),
    )
    pose: list[Coordinate] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        min_length=3,
        max_length=3,
        description=f"pose [x, y, theta0] of the body centre P (length, length, rad; "
        f"|x|, |y| <= {MAX_POSITION:g}, |theta0| <= {MAX_ANGLE:g})",
    )

    @field_validator("pose")
    @classmethod
    def _heading_in_range(cls, v: list[float]) -> list[float]:
        _check_entries(v, "pose", {2})
        return v


KappaEntry = Annotated[
    float,
    _within(
        MAX_KAPPA,
        "a kappa entry",
        "the loop eps sqrt|kappa| is what a gait may use; this only keeps the canonical K1, K2 finite",
    ),
]


class KappaTable(_Strict):
    """kappa of eq. (17): the coefficients of g12, g23, g31 (dimensionless)."""

    k12: KappaEntry = 0.0
    k23: KappaEntry = 0.0
    k31: KappaEntry = 0.0


class GaitTable(_Strict):
    """The periodic input of eq. (11), (14) and how long to run it."""

    epsilon: float = Field(0.2, gt=0, le=10, description="amplitude eps of eq. (14) (rad in Case 2, length in Case 1)")
    omega: float = Field(
        1.0, gt=0, le=1e3, description="angular frequency omega of eq. (14) (rad/s); period T = 2 pi / omega"
    )
    cycles: int = Field(
        60, ge=1, le=1_000_000, description="cycles to run; with a goal or a target, the most cycles allowed"
    )
    K1: Vec3 | None = Field(
        None,
        description="explicit gait: K1 of eq. (11), run exactly as given (with K2); the loop "
        "eps max(|K1|, |K2|) must not exceed pi, the bound the designs use",
    )
    K2: Vec3 | None = Field(None, description="explicit gait: K2 of eq. (11), run exactly as given (with K1)")
    kappa: KappaTable | None = Field(
        None,
        description="gait from kappa, with the canonical K1, K2 of eq. (18) "
        "(|K1| = |K2| = sqrt|kappa|, so the loop is eps sqrt|kappa| <= pi)",
    )
    centered: bool = Field(
        False,
        description=(
            "Case 2: centre the root-joint loop on the initial posture by a lead-in that moves the roots to the "
            "loop's start"
        ),
    )

    @model_validator(mode="after")
    def _one_gait(self) -> GaitTable:
        if (self.K1 is None) != (self.K2 is None):
            raise ValueError("give both K1 and K2 (an explicit gait), or neither")
        if self.K1 is not None and self.kappa is not None:
            raise ValueError("give either K1 and K2, or kappa, not both")
        if self.K1 is not None:
            size, what = max(math.hypot(*self.K1), math.hypot(*self.K2)), "epsilon * max(|K1|, |K2|)"
        elif self.kappa is not None:
            size, what = math.sqrt(math.hypot(self.kappa.k12, self.kappa.k23, self.kappa.k31)), "epsilon * sqrt|kappa|"
        else:
            return self
        loop, bound = self.epsilon * size, _max_loop()
        if not loop <= bound:
            raise ValueError(
                f"the gait's loop {what} = {loop:.4g} exceeds {bound:.4g} (pi, the bound every design "
                "uses): the inputs would swing the joints (Case 2, rad) or the body (Case 1, lengths) "
                "beyond where the small-amplitude analysis and the simulator's step ladder hold; "
                "lower epsilon or the gains"
            )
        return self

    @property
    def explicit(self) -> bool:
        return self.K1 is not None or self.kappa is not None


class TranslateTable(_Strict):
    """A translation request (Procedure 1): a displacement per cycle, or a goal to reach in closed loop."""

    direction: list[Coordinate] | None = Field(
        None,
        min_length=2,
        max_length=3,
        description=f"wanted displacement per cycle in the world, [dx, dy] or [dx, dy, dtheta0] (length, length, rad; "
        f"each |entry| <= {MAX_DIRECTION:g})",
    )
    goal: list[Coordinate] | None = Field(
        None,
        min_length=2,
        max_length=3,
        description=f"closed loop: reach this position [x, y] or pose [x, y, theta0] (|x|, |y| <= {MAX_POSITION:g}, "
        f"|theta0| <= {MAX_ANGLE:g})",
    )
    tolerance: float = Field(1e-3, gt=0, le=MAX_REQUEST_BOUND, description="goal: position tolerance (length)")
    heading_tolerance: float = Field(
        1e-3, gt=0, le=MAX_REQUEST_BOUND, description="goal: heading tolerance when theta0 is given (rad)"
    )
    max_step: float = Field(
        0.05,
        gt=0,
        le=MAX_REQUEST_BOUND,
        description=(
            "goal: the largest displacement asked of one cycle (length), so that small-amplitude design stays valid"
        ),
    )
    max_turn: float = Field(
        0.05, gt=0, le=MAX_REQUEST_BOUND, description="goal with a heading: the largest turn asked of one cycle (rad)"
    )

    @model_validator(mode="after")
    def _one_request(self) -> TranslateTable:
        if (self.direction is None) == (self.goal is None):
            raise ValueError("give exactly one of direction (displacement per cycle) or goal (closed loop)")
        if self.direction is not None and np.linalg.norm(self.direction) == 0:
            raise ValueError("direction must not be zero")
        return self

    @field_validator("direction")
    @classmethod
    def _direction_in_range(cls, v: list[float] | None) -> list[float] | None:
        big = [i for i, x in enumerate(v or []) if not abs(x) <= MAX_DIRECTION]
        if big:
            raise ValueError(
                f"direction[{big[0]}] = {v[big[0]]:.4g} is beyond +-{MAX_DIRECTION:g} per cycle: no gait "
                "loop of at most pi comes near it; ask for a smaller displacement per cycle, or give a goal"
            )
        return v

    @field_validator("goal")
    @classmethod
    def _goal_heading_in_range(cls, v: list[float] | None) -> list[float] | None:
        _check_entries(v, "goal", {2})
        return v


class ReshapeTable(_Strict):
    """A reshaping request (Procedure 2 or the exact method): reach a shape with the pose unchanged."""

    target_shape: list[Angle] = Field(default_factory=lambda: [0.0] * 6, description="phi_ref, 3N joint angles (rad)")
    hinge_vicinity: Angle = Field(
        -2.7,
        description=(
            "phi_.2^# of eq. (30): the hinge value near the stable equilibrium (rad); not +-pi, where a folded hinge "
            "cannot move"
        ),
    )
    method: Literal["paper", "exact"] = Field(
        "paper", description='"paper": Procedure 2; "exact": closed-loop shooting on the exact per-cycle map'
    )
    tolerance: float = Field(1e-3, gt=0, le=MAX_REQUEST_BOUND, description='"exact": max joint error to stop at (rad)')
    approach_cycles: int | None = Field(
        None,
        ge=1,
        le=1_000_000,
        description=(
            '"paper": cycles of the M1 approach (phase A); the rest of gait.cycles is the M2 transfer. Default '
            "gait.cycles // 6: a short approach leaves the transfer enough cycles near phi_.2^# for its O(eps^3) "
            "drift to reach phi_ref"
        ),
    )


def _text_field(v: str, limit: int, forbidden: re.Pattern, what: str) -> str:
    if len(v) > limit:
        raise ValueError(f"has {len(v)} characters; at most {limit} ({what})")
    bad = forbidden.search(v)
    if bad:
        raise ValueError(
            f"contains the control character U+{ord(bad.group()):04X} at position {bad.start()}, "
            f"which would garble the terminal or the file name; remove it"
        )
    return v


class Scenario(_Strict):
    """A trident scenario file."""

    name: str = Field(
        "scenario",
        min_length=1,
        max_length=MAX_NAME_CHARS,
        description=f"used for the recording's name and file; at most {MAX_NAME_CHARS} characters, no "
        "control characters",
    )
    description: str = Field(
        "",
        max_length=MAX_DESCRIPTION_CHARS,
        description=f"free text; at most {MAX_DESCRIPTION_CHARS} characters (line breaks and tabs "
        "allowed, no other control characters)",
    )
    mode: Literal["translate", "reshape"] | None = Field(
        None,
        description="which command the scenario is for; inferred from a [translate] or [reshape] table. A file "
        "with neither (an explicit gait) and no mode runs in the mode of the command that runs it "
        "(`trident reshape FILE`: Case 1; `trident translate FILE` and `trident analyze FILE`: "
        "Case 2); a file that names its mode, or has a table, is refused by the other command",
    )
    robot: Robot = Field(default_factory=Robot)
    initial: Initial = Field(default_factory=Initial)
    gait: GaitTable = Field(default_factory=GaitTable)
    translate: TranslateTable | None = None
    reshape: ReshapeTable | None = None

    @field_validator("name", mode="before")
    @classmethod
    def _name_text(cls, v: Any) -> Any:
        # before the length check, so that a huge name is described by its length, not quoted
        return (
            _text_field(v, MAX_NAME_CHARS, _NAME_FORBIDDEN, "it names the recording file") if isinstance(v, str) else v
        )

    @field_validator("description", mode="before")
    @classmethod
    def _description_text(cls, v: Any) -> Any:
        return (
            _text_field(v, MAX_DESCRIPTION_CHARS, _TEXT_FORBIDDEN, "a description, not a document")
            if isinstance(v, str)
            else v
        )

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        n = 3 * self.robot.links_per_branch
        if len(self.initial.shape) != n:
            raise ValueError(
                f"initial.shape has {len(self.initial.shape)} angles; a robot with "
                f"{self.robot.links_per_branch} links per branch needs 3N = {n}"
            )
        if self.translate is not None and self.reshape is not None:
            raise ValueError("a scenario has a [translate] or a [reshape] table, not both")
        if self.translate is not None and self.gait.explicit:
            raise ValueError("with a [translate] request the gait is designed: remove gait.K1/K2/kappa")
        if self.reshape is not None:
            if self.reshape.method == "paper" and self.robot.links_per_branch != 2:
                raise ValueError(
                    'reshape.method = "paper" (Procedure 2) is defined for two links per branch '
                    '(roots and hinges); use method = "exact" for this robot'
                )
            # folded is +-pi modulo 2 pi: 3 pi is as folded as pi
            wrapped = (self.reshape.hinge_vicinity + math.pi) % (2 * math.pi) - math.pi
            if self.reshape.method == "paper" and abs(abs(wrapped) - math.pi) < 0.05:
                raise ValueError(
                    f"reshape.hinge_vicinity = {self.reshape.hinge_vicinity:.4g} is (nearly) folded: "
                    "at +-pi a hinge cannot move (the paper uses -2.7); choose a value at least 0.05 from "
                    "+-pi"
                )
            if self.gait.explicit:
                raise ValueError("with a [reshape] request the gait is designed: remove gait.K1/K2/kappa")
            if self.reshape.approach_cycles is not None and self.reshape.approach_cycles >= self.gait.cycles:
                raise ValueError(
                    f"reshape.approach_cycles ({self.reshape.approach_cycles}) must be smaller than "
                    f"gait.cycles ({self.gait.cycles}): the M2 transfer needs cycles too"
                )
            if len(self.reshape.target_shape) != n:
                raise ValueError(f"reshape.target_shape has {len(self.reshape.target_shape)} angles; it needs 3N = {n}")
        if self.translate is None and self.reshape is None and not self.gait.explicit:
            raise ValueError(
                "nothing to run: give an explicit gait (gait.K1 and gait.K2, or gait.kappa) or a "
                "[translate] / [reshape] request"
            )
        if self.mode is None:
            object.__setattr__(self, "mode", "reshape" if self.reshape is not None else "translate")
        if self.mode == "translate" and self.reshape is not None:
            raise ValueError('mode = "translate" does not go with a [reshape] table')
        if self.mode == "reshape" and self.translate is not None:
            raise ValueError('mode = "reshape" does not go with a [translate] table')
        return self

    def geometry(self) -> Geometry:
        return self.robot.geometry()

    def explicit_gait(self):
        """The explicit gait (K1, K2 as given, or the canonical pair of kappa), or None for a request."""
        from trident_cli.model.gait import Gait, Kappa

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


# ---------------------------------------------------------------------------------------------
# error messages


def _fmt_loc(loc: tuple) -> str:
    parts = []
    for p in loc:
        if isinstance(p, int):
            parts.append(f"[{p}]")
        else:
            s = str(p)
            # a key is quoted back to the user: a hostile one must neither fill the message nor drive the terminal
            s = s if len(s) <= MAX_KEY_CHARS else s[:MAX_KEY_CHARS] + "..."
            parts.append(s if s.isprintable() else repr(s)[1:-1])
    return ".".join(parts).replace(".[", "[")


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


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _cap(message: str) -> str:
    message = _one_line(message)
    if len(message) <= MAX_MESSAGE_CHARS:
        return message
    return message[: MAX_MESSAGE_CHARS - 40].rstrip() + " ... (message shortened)"


def format_validation_error(source: str, err: ValidationError) -> str:
    """One paragraph naming the file, each offending field (at most :data:`MAX_ERRORS_SHOWN`), what is
    allowed and the fix."""
    parts = []
    errors = err.errors(include_url=False)
    for e in errors[:MAX_ERRORS_SHOWN]:
        loc = tuple(e["loc"])
        where = _fmt_loc(loc)
        if e["type"] == "extra_forbidden":
            key = str(loc[-1])
            allowed = _allowed_keys(loc)
            close = difflib.get_close_matches(key[:200], allowed, n=1)
            hint = f" Did you mean `{close[0]}`?" if close else ""
            parts.append(f"unknown key `{where}`.{hint} Allowed here: {', '.join(allowed) or '(none)'}.")
        else:
            msg = e["msg"].removeprefix("Value error, ")
            got = e.get("input")
            got_s = "" if isinstance(got, dict) or got is None else f" (got {_short(got)})"
            parts.append(f"`{where}`: {msg}{got_s}." if where else f"{msg}.")
    if len(errors) > MAX_ERRORS_SHOWN:
        parts.append(f"(and {len(errors) - MAX_ERRORS_SHOWN} more errors: fix these first.)")
    return _cap(f"{source}: invalid scenario: " + " ".join(parts))


# ---------------------------------------------------------------------------------------------
# loading


_COMMAND_MODES = ("translate", "reshape")


def _nesting(data: Any) -> tuple[int, str]:
    """The deepest container nesting of parsed TOML and the key path to it (iterative: no recursion)."""
    deepest, where = 0, ""
    stack: list[tuple[Any, int, str]] = [(data, 1, "")]
    while stack:
        node, depth, path = stack.pop()
        if depth > deepest:
            deepest, where = depth, path
        if depth > MAX_NESTING:
            break
        if isinstance(node, dict):
            stack.extend(
                (v, depth + 1, f"{path}.{_fmt_loc((k,))}" if path else _fmt_loc((k,)))
                for k, v in node.items()
                if isinstance(v, dict | list)
            )
        elif isinstance(node, list):
            stack.extend((v, depth + 1, f"{path}[{i}]") for i, v in enumerate(node) if isinstance(v, dict | list))
    return deepest, where


def _mode_for(data: dict, command: str | None) -> dict:
    """The data with the command's mode when the file names none (no mode, no request table)."""
    if command in _COMMAND_MODES and isinstance(data, dict) and not {"mode", "translate", "reshape"} & set(data):
        return {**data, "mode": command}
    return data


def parse_scenario(data: dict, source: str = "<scenario>", *, command: str | None = None) -> Scenario:
    """Validate a scenario given as a dict; raises :class:`ScenarioError`.

    ``command`` ("translate", "reshape", "analyze" or None): the command that will run the scenario.  A
    file that names no mode (no ``mode``, no ``[translate]``/``[reshape]`` table) takes the mode of
    "translate" or "reshape"; one that names the other mode is refused.  "analyze" and None infer the
    mode from the file alone, as before.
    """
    depth, where = _nesting(data)
    if depth > MAX_NESTING:
        raise ScenarioError(
            _cap(
                f"{source}: `{where}` is nested more than {MAX_NESTING} levels deep (arrays or "
                "tables inside each other); a scenario needs at most three (a table, a sub-table, a "
                "list of numbers): remove the extra brackets."
            )
        )
    try:
        sc = Scenario.model_validate(_mode_for(data, command))
    except ValidationError as err:
        raise ScenarioError(format_validation_error(source, err)) from None
    except RecursionError:  # pragma: no cover - the nesting bound above comes first
        raise ScenarioError(
            f"{source}: the scenario is nested too deeply to validate; a scenario needs at most "
            "three levels (a table, a sub-table, a list of numbers)."
        ) from None
    if command in _COMMAND_MODES and sc.mode != command:
        why = (
            f'mode = "{sc.mode}"'
            if isinstance(data, dict) and "mode" in data
            else f'its [{sc.mode}] table makes it one: mode = "{sc.mode}"'
        )
        raise ScenarioError(
            f"{source}: this is a {sc.mode} scenario ({why}); run `trident {sc.mode}` on it, or change its mode."
        )
    return sc


_KINDS = (
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _not_regular(p: Path, mode: int) -> ScenarioError:
    if stat.S_ISDIR(mode):
        return ScenarioError(f"{p}: is a directory, not a scenario file. Give the path of a .toml file.")
    kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
    return ScenarioError(
        f"{p}: is {kind}, not a regular file; trident reads scenarios only from regular files (a "
        "pipe or device could make it wait, or read without end). Give the path of a .toml file, or "
        "copy the stream into one first."
    )


def _too_large(p: Path, size: str) -> ScenarioError:
    return ScenarioError(
        f"{p}: is {size}; a scenario file may hold at most {MAX_FILE_BYTES:,} bytes (1 MiB), and the "
        "shipped ones hold about 1 KiB. Check that this is the scenario you meant, or shorten it."
    )


def _read_bytes(p: Path) -> bytes:
    """The file's bytes, at most MAX_FILE_BYTES: regular files only, never reading more than needed."""
    try:
        st = os.stat(p)
        if not stat.S_ISREG(st.st_mode):
            raise _not_regular(p, st.st_mode)
        if st.st_size > MAX_FILE_BYTES:
            raise _too_large(p, f"{st.st_size:,} bytes")
        # O_NONBLOCK: if the path was swapped for a FIFO after the stat, opening it must not wait
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as f:
            st = os.fstat(f.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise _not_regular(p, st.st_mode)
            data = f.read(MAX_FILE_BYTES + 1)  # sizes can lie (/proc, a growing file): read one byte past the limit
    except FileNotFoundError:
        raise ScenarioError(
            f"{p}: no such scenario file. Give the path of a .toml scenario (see scenarios/)."
        ) from None
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a directory, not a scenario file. Give the path of a .toml file.") from None
    except PermissionError:
        raise ScenarioError(
            f"{p}: cannot be read (permission denied). Check the file's permissions, or copy it somewhere readable."
        ) from None
    except OSError as e:
        raise ScenarioError(
            f"{p}: cannot be read ({e.strerror or e}). Give the path of a readable .toml scenario file."
        ) from None
    except ValueError as e:  # e.g. a NUL byte in the path
        raise ScenarioError(f"{p!r}: not a usable path ({e}). Give the path of a .toml scenario file.") from None
    if len(data) > MAX_FILE_BYTES:
        raise _too_large(p, f"more than {MAX_FILE_BYTES:,} bytes")
    return data


_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def _decode(p: Path, raw: bytes) -> str:
    # a UTF-8 byte-order mark (Windows editors write one) carries no meaning for TOML: accept it
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    for bom, enc in _BOMS:
        if raw.startswith(bom):
            raise ScenarioError(
                f"{p}: is {enc} text (it starts with a {enc} byte-order mark); TOML is UTF-8. Save the "
                "scenario as UTF-8."
            )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ScenarioError(
            f"{p}: not UTF-8 text ({e.reason} at byte {e.start}, line {line}). Save the scenario as UTF-8 TOML."
        ) from None


def _parse_toml(p: Path, text: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        where = _short_text(str(e))
        if "end of document" in where:
            last = text.rstrip("\n").count("\n") + 1
            where += f" (the file's last line is {last}: something opened there or before is not closed)"
        raise ScenarioError(f"{p}: TOML syntax error: {where}. Fix the line it names (see https://toml.io).") from None
    except RecursionError:
        raise ScenarioError(
            f"{p}: TOML nested too deeply (arrays or inline tables inside each other, hundreds of "
            "levels); a scenario needs at most three levels: remove the extra brackets."
        ) from None
    except ValueError as e:  # tomllib lets int()'s own errors through: an integer of more than 4300 digits
        what = (
            "an integer of more than 4300 digits"
            if "digits" in str(e)
            else f"a value it cannot convert ({_short_text(str(e), 120)})"
        )
        raise ScenarioError(
            f"{p}: the TOML holds {what}; no scenario value needs more than a few digits: shorten it "
            "(write a large value as a float, such as 1e6)."
        ) from None


def _short_text(text: str, limit: int = 300) -> str:
    text = _one_line(text)
    return text if len(text) <= limit else text[:limit] + "..."


def load_toml(path: str | Path) -> dict:
    """The TOML document of a scenario-like file (a regular file of at most :data:`MAX_FILE_BYTES`,
    UTF-8 with or without a byte-order mark), not yet validated; raises :class:`ScenarioError`.
    Formats built on scenario files (a sweep file) read them with this, to refuse the same inputs."""
    p = Path(path)
    return _parse_toml(p, _decode(p, _read_bytes(p)))


def load_scenario(path: str | Path, *, command: str | None = None) -> Scenario:
    """Read and validate a scenario file; raises :class:`ScenarioError` with a clear message.

    ``command``: see :func:`parse_scenario` (the command decides the mode of a file that names none).
    """
    return parse_scenario(load_toml(path), str(Path(path)), command=command)


def default_scenario_path(name: str) -> Path:
    """Path of a scenario shipped inside the package (``trident_cli.scenarios``)."""
    res = resources.files("trident_cli.scenarios").joinpath(name)
    return Path(str(res))


DEFAULT_TRANSLATE = "paper_fig3_translation.toml"
DEFAULT_RESHAPE = "paper_fig6_8_reshape.toml"


def json_schema() -> dict:
    """The JSON Schema of the scenario format (for editors)."""
    return Scenario.model_json_schema()
