"""Nestable forward-mode automatic differentiation, exact to rounding, for the model's vector fields.

A :class:`Dual` is ``re + eps * e`` with ``e**2 = 0``; ``re`` and ``eps`` may be floats, numpy
arrays (a batch of points) or Duals of an outer differentiation, so derivatives of any order are
obtained by nesting :func:`jvp`.  Each differentiation gets a fresh *tag*; an operation between
Duals of different tags treats the one with the smaller (outer) tag as a constant of the inner
one, which rules out perturbation confusion when jvp's are nested (as in Lie brackets of brackets).

Only what the kinematics needs is supported: + - * /, negation, :func:`sin`, :func:`cos`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

_tags = itertools.count(1)


class Dual:
    """A first-order dual number with a differentiation tag."""

    __slots__ = ("tag", "re", "eps")
    # Keeps numpy from turning ``array op Dual`` into an object array: it defers to our reflected ops.
    __array_ufunc__ = None

    def __init__(self, tag: int, re: Any, eps: Any) -> None:
        self.tag = tag
        self.re = re
        self.eps = eps

    def __repr__(self) -> str:
        return f"Dual(tag={self.tag}, re={self.re!r}, eps={self.eps!r})"

    # An operand whose tag is larger belongs to an inner differentiation: it is the top level.
    def __add__(self, o: Any) -> Any:
        if isinstance(o, Dual):
            if o.tag == self.tag:
                return Dual(self.tag, self.re + o.re, self.eps + o.eps)
            if o.tag > self.tag:
                return Dual(o.tag, self + o.re, o.eps)
        return Dual(self.tag, self.re + o, self.eps)

    __radd__ = __add__

    def __neg__(self) -> Dual:
        return Dual(self.tag, -self.re, -self.eps)

    def __pos__(self) -> Dual:
        return self

    def __sub__(self, o: Any) -> Any:
        if isinstance(o, Dual):
            if o.tag == self.tag:
                return Dual(self.tag, self.re - o.re, self.eps - o.eps)
            if o.tag > self.tag:
                return Dual(o.tag, self - o.re, -o.eps)
        return Dual(self.tag, self.re - o, self.eps)

    def __rsub__(self, o: Any) -> Dual:
        return Dual(self.tag, o - self.re, -self.eps)

    def __mul__(self, o: Any) -> Any:
        if isinstance(o, Dual):
            if o.tag == self.tag:
                return Dual(self.tag, self.re * o.re, self.re * o.eps + self.eps * o.re)
            if o.tag > self.tag:
                return Dual(o.tag, self * o.re, self * o.eps)
        return Dual(self.tag, self.re * o, self.eps * o)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> Any:
        if isinstance(o, Dual):
            if o.tag == self.tag:
                q = self.re / o.re
                return Dual(self.tag, q, (self.eps - q * o.eps) / o.re)
            if o.tag > self.tag:
                q = self / o.re
                return Dual(o.tag, q, -(q * o.eps) / o.re)
        return Dual(self.tag, self.re / o, self.eps / o)

    def __rtruediv__(self, o: Any) -> Dual:
        q = o / self.re
        return Dual(self.tag, q, -(q * self.eps) / self.re)


def sin(x: Any) -> Any:
    """sin for floats, arrays and Duals."""
    if isinstance(x, Dual):
        return Dual(x.tag, sin(x.re), cos(x.re) * x.eps)
    return np.sin(x)


def cos(x: Any) -> Any:
    """cos for floats, arrays and Duals."""
    if isinstance(x, Dual):
        return Dual(x.tag, cos(x.re), -(sin(x.re) * x.eps))
    return np.cos(x)


def sqrt(x: Any) -> Any:
    """sqrt for floats, arrays and Duals (x > 0 where differentiated)."""
    if isinstance(x, Dual):
        r = sqrt(x.re)
        return Dual(x.tag, r, x.eps / (2.0 * r))
    return np.sqrt(x)


def _tangent(y: Any, tag: int) -> Any:
    if isinstance(y, Dual) and y.tag == tag:
        return y.eps
    if isinstance(y, Dual) and y.tag > tag:  # pragma: no cover - would be a bug in a field function
        raise RuntimeError("an inner Dual escaped its differentiation")
    return y * 0.0


Vector = Sequence[Any]


def jvp(f: Callable[[list], list], x: Vector, v: Vector) -> list:
    """Directional derivative Df(x) v of ``f`` (a function of a list of components returning a list)."""
    tag = next(_tags)
    y = f([Dual(tag, xi, vi) for xi, vi in zip(x, v, strict=True)])
    return [_tangent(yi, tag) for yi in y]


def jacobian(f: Callable[[list], list], x: Vector) -> np.ndarray:
    """Dense Jacobian (m, n) of ``f`` at a float point ``x`` (n,), one jvp per column."""
    x = [float(xi) for xi in x]
    n = len(x)
    cols = []
    for k in range(n):
        e = [0.0] * n
        e[k] = 1.0
        cols.append(np.array(jvp(f, x, e), dtype=float))
    return np.stack(cols, axis=-1)
