"""Exact Lie brackets of the input fields, of any order, and the LARC rank test of eq. (10).

Brackets follow the paper's definition ``[f, g](xi) = (dg/dxi) f(xi) - (df/dxi) g(xi)`` and are
computed by nested forward-mode automatic differentiation (:mod:`trident_cli.model.autodiff`), so they
are exact to rounding: no step size, no truncation error.

A bracket is named by a *word* over the input indices, read as a left-normed bracket:
``"12"`` is g12 = [g1, g2], ``"121"`` is g121 = [[g1, g2], g1], ``"311"`` is [[g3, g1], g1].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from trident_cli.model import autodiff as ad
from trident_cli.model.geometry import Geometry
from trident_cli.model.kinematics import CASE_BASE, CASE_ROOT, check_regular, field_function

Field = Callable[[list], list]

#: The nine fields of eq. (10), as words.
LARC_WORDS: tuple[str, ...] = ("1", "2", "3", "12", "23", "31", "121", "122", "311")


def bracket(f: Field, g: Field) -> Field:
    """The field [f, g] = Dg f - Df g (the paper's definition), itself a field on component lists."""

    def fg(x: list) -> list:
        a = ad.jvp(g, x, f(x))
        b = ad.jvp(f, x, g(x))
        return [ai - bi for ai, bi in zip(a, b, strict=True)]

    return fg


def combination(fields: Sequence[Field], coeffs: Sequence[float]) -> Field:
    """The field sum_a coeffs[a] * fields[a] (e.g. g_bar_1 = sum K1_i g_i of eq. (13))."""
    coeffs = [float(c) for c in coeffs]

    def f(x: list) -> list:
        out: list[Any] | None = None
        for c, fa in zip(coeffs, fields, strict=True):
            if c == 0.0:
                continue
            y = fa(x)
            out = [c * yi for yi in y] if out is None else [o + c * yi for o, yi in zip(out, y)]
        return out if out is not None else [xi * 0.0 for xi in x]

    return f


def base_fields(geom: Geometry, case: int) -> list[Field]:
    """The input fields [g1, g2, g3] (case 1) or [h1, h2, h3] (case 2) as component-list functions."""
    return [field_function(geom, np.eye(3)[a], case) for a in range(3)]


def word_field(fields: Sequence[Field], word: str) -> Field:
    """The left-normed bracket named by ``word`` over 1-based indices into ``fields``."""
    if not word or any(ch not in "123456789"[: len(fields)] for ch in word):
        raise ValueError(f"a bracket word is a string of input indices 1..{len(fields)}, got {word!r}")
    f = fields[int(word[0]) - 1]
    for ch in word[1:]:
        f = bracket(f, fields[int(ch) - 1])
    return f


def evaluate(f: Field, xi: np.ndarray) -> np.ndarray:
    """Evaluate a field at ``xi`` (n,) or at a batch ``xi`` (n, M) -> (n,) or (n, M)."""
    xi = np.asarray(xi, dtype=float)
    comps = f(list(xi))
    # constant components (an input row, a zero tangent) come back as scalars: broadcast them
    return np.array(np.broadcast_arrays(*[np.asarray(c, dtype=float) for c in comps]), dtype=float)


def bracket_values(geom: Geometry, xi: np.ndarray, case: int, words: Sequence[str]) -> np.ndarray:
    """The brackets named by ``words`` at ``xi``, as columns (n, len(words)); exact to rounding."""
    if case == CASE_ROOT:
        check_regular(geom, np.asarray(xi, dtype=float)[: geom.n_shape])
    fields = base_fields(geom, case)
    return np.stack([evaluate(word_field(fields, w), xi) for w in words], axis=-1)


def area_bracket(geom: Geometry, K1: np.ndarray, K2: np.ndarray, case: int) -> Field:
    """The field [g_bar_1, g_bar_2] of eq. (15), with g_bar = K g of eq. (13) (h in case 2)."""
    fields = base_fields(geom, case)
    return bracket(combination(fields, K1), combination(fields, K2))


@dataclass(frozen=True)
class LarcResult:
    """The rank test of eq. (10) at one state."""

    words: tuple[str, ...]
    fields: np.ndarray  #: (n, 9) the fields, unscaled, as columns
    unit_fields: np.ndarray  #: (n, 9) each scaled to unit length
    singular_values: np.ndarray  #: (min(n, 9),) of ``unit_fields``, descending
    rank: int  #: singular values above ``tol`` times the largest
    tol: float


def larc(
    geom: Geometry,
    xi: np.ndarray,
    case: int = CASE_BASE,
    words: Sequence[str] = LARC_WORDS,
    tol: float = 1e-8,
    zero_tol: float = 1e-10,
) -> LarcResult:
    """LARC test (eq. (10)): rank of the span of g1, g2, g3, g12, g23, g31, g121, g122, g311 at ``xi``.

    Each field is scaled to unit length before the singular values are taken, so the rank does not
    depend on how long the brackets happen to be; the rank counts singular values above ``tol``
    times the largest.  A field shorter than ``zero_tol`` times the longest is taken to vanish (a zero
    column): brackets that are zero in exact arithmetic come out as rounding noise.
    """
    F = bracket_values(geom, xi, case, words)
    norms = np.linalg.norm(F, axis=0)
    # a bracket that vanishes identically comes out as rounding noise: scaled to unit length it
    # would be a random direction and inflate the rank, so it counts as zero
    keep = norms > zero_tol * max(float(norms.max()), 1e-300)
    U = np.divide(F, norms, out=np.zeros_like(F), where=keep)
    sv = np.linalg.svd(U, compute_uv=False)
    rank = int(np.sum(sv > tol * sv[0])) if sv[0] > 0 else 0
    return LarcResult(tuple(words), F, U, sv, rank, tol)
