"""Gaits: the periodic input of eq. (11), (14), the exterior product equation (18) kappa <-> (K1, K2),
and the area-rule prediction (15)-(17).

A gait runs ``u(t) = K1 ubar1(t) + K2 ubar2(t)``, ``ubar = eps omega [-sin omega t, cos omega t]``,
t measured from the start of the cycle, period ``T = 2 pi / omega`` (eq. (20) with its misprint
corrected).  Over one cycle ``int u dt = 0``, and the first-order net motion is
``pi eps^2 [g_bar1, g_bar2] = pi eps^2 (k12 g12 + k23 g23 + k31 g31)`` (eq. (15)-(17)) with
``kappa = [k23, k31, k12] = K1 x K2`` (eq. (18)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trident_cli.model import lie
from trident_cli.model.geometry import Geometry

#: The largest loop a design may use, eps |K| (rad of the root joints in Case 2, the input's units in
#: Case 1): beyond it a small-amplitude design has no meaning.
MAX_LOOP = np.pi


def _vec3(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {x!r}")
    return a


@dataclass(frozen=True)
class Kappa:
    """The coefficients of the first-order brackets in eq. (17): [g_bar1, g_bar2] = k12 g12 + k23 g23 + k31 g31."""

    k12: float
    k23: float
    k31: float

    @classmethod
    def from_cross(cls, v: np.ndarray) -> Kappa:
        """From the vector of eq. (18), ordered [k23, k31, k12]."""
        v = _vec3(v, "kappa")
        return cls(k12=float(v[2]), k23=float(v[0]), k31=float(v[1]))

    @classmethod
    def from_pairs(cls, v: np.ndarray) -> Kappa:
        """From [k12, k23, k31] (the order of eq. (24) and (28))."""
        v = _vec3(v, "kappa")
        return cls(k12=float(v[0]), k23=float(v[1]), k31=float(v[2]))

    @property
    def cross(self) -> np.ndarray:
        """[k23, k31, k12] = K1 x K2 (eq. (18))."""
        return np.array([self.k23, self.k31, self.k12])

    @property
    def pairs(self) -> np.ndarray:
        """[k12, k23, k31], the coefficients of g12, g23, g31."""
        return np.array([self.k12, self.k23, self.k31])

    def as_dict(self) -> dict[str, float]:
        return {"k12": self.k12, "k23": self.k23, "k31": self.k31}


def kappa_of(K1: np.ndarray, K2: np.ndarray) -> Kappa:
    """kappa = K1 x K2 (eq. (17)-(18))."""
    return Kappa.from_cross(np.cross(_vec3(K1, "K1"), _vec3(K2, "K2")))


def _canonical_components(k: list) -> list:
    """The canonical (K1, K2) of kappa = [k23, k31, k12] as 6 components, on any scalar type (floats or
    Duals, for the exact derivative dK/dkappa) or on arrays of many kappa.  kappa must be nonzero."""
    from trident_cli.model import autodiff as ad

    nk = ad.sqrt(k[0] * k[0] + k[1] * k[1] + k[2] * k[2])
    kh = [c / nk for c in k]
    r, nr = _reference_direction(kh)
    s = ad.sqrt(nk)
    K1 = [-(s * ri) / nr for ri in r]
    K11 = K1[0] * K1[0] + K1[1] * K1[1] + K1[2] * K1[2]
    cr = [k[1] * K1[2] - k[2] * K1[1], k[2] * K1[0] - k[0] * K1[2], k[0] * K1[1] - k[1] * K1[0]]
    return K1 + [c / K11 for c in cr]


def _projected(kh: list, ref: list) -> tuple[list, object]:
    """r = P ref, the reference projected onto the plane orthogonal to the unit kappa ``kh``, and |r|."""
    from trident_cli.model import autodiff as ad

    dot = kh[0] * ref[0] + kh[1] * ref[1] + kh[2] * ref[2]
    r = [ref[i] - dot * kh[i] for i in range(3)]
    return r, ad.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])


def _reference_direction(kh: list) -> tuple[list, object]:
    """P e_y and its norm, or P e_x where P e_y vanishes (kappa parallel to e_y); per entry on arrays."""
    r, nr = _projected(kh, [0.0, 1.0, 0.0])
    if isinstance(nr, np.ndarray):
        use_y = nr >= 1e-12
        if not use_y.all():
            rx, nx = _projected(kh, [1.0, 0.0, 0.0])
            r = [np.where(use_y, a, b) for a, b in zip(r, rx)]
            nr = np.where(use_y, nr, nx)
        return r, nr
    if not _real(nr) >= 1e-12:  # NaN (an underflowed kappa) too, as on arrays
        r, nr = _projected(kh, [1.0, 0.0, 0.0])
    return r, nr


def _real(x) -> float:
    while hasattr(x, "re"):
        x = x.re
    return float(x)


def canonical_K_jacobian(kappa: Kappa) -> np.ndarray:
    """d[K1; K2] / d[k12, k23, k31] (6, 3) of the canonical map, exact (forward-mode AD)."""
    from trident_cli.model import autodiff as ad

    def f(pairs: list) -> list:
        return _canonical_components([pairs[1], pairs[2], pairs[0]])

    return ad.jacobian(f, kappa.pairs)


def canonical_K(kappa: Kappa | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A reproducible solution (K1, K2) of K1 x K2 = kappa (eq. (18)).

    ``K1 = -sqrt|kappa| unit(P e_y)`` with P the projection onto the plane orthogonal to kappa
    (``e_x`` instead of ``e_y`` when kappa is parallel to e_y), ``K2 = (kappa x K1) / |K1|^2``;
    |K1| = |K2| = sqrt|kappa|.  kappa = (0.338, -0.338, 0) gives the paper's K1 = [0, -0.69, 0],
    K2 = [0.49, 0, 0.49].  kappa = 0 gives K1 = K2 = 0 (no motion).

    ``kappa`` is a :class:`Kappa` (K1, K2 of shape (3,)) or an array (..., 3) of [k12, k23, k31] (K1, K2 of
    that shape): the same operations on every entry, so each row is bit for bit its own Kappa's pair.
    """
    if not isinstance(kappa, Kappa):
        return _canonical_K_rows(np.asarray(kappa, dtype=float))
    k = kappa.cross
    if not np.any(k):
        return np.zeros(3), np.zeros(3)
    c = np.array(_canonical_components([float(v) for v in k]), dtype=float)
    return c[:3], c[3:]


def _canonical_K_rows(pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`canonical_K` of every row [k12, k23, k31] of ``pairs`` (..., 3); a zero row gives zeros."""
    flat = pairs.reshape(-1, 3)
    K1, K2 = np.zeros_like(flat), np.zeros_like(flat)
    nz = np.any(flat != 0, axis=1)
    k = flat[nz]
    with np.errstate(invalid="ignore", divide="ignore"):  # a kappa so small that |kappa| underflows: non-finite
        c = _canonical_components([k[:, 1], k[:, 2], k[:, 0]])  # the cross order [k23, k31, k12]
    K1[nz] = np.stack(c[:3], axis=1)
    K2[nz] = np.stack(c[3:], axis=1)
    return K1.reshape(pairs.shape), K2.reshape(pairs.shape)


@dataclass(frozen=True, eq=False)
class Gait:
    """One cycle's input (eq. (11), (14)): K1, K2 (3,), amplitude epsilon, angular frequency omega."""

    K1: np.ndarray
    K2: np.ndarray
    epsilon: float
    omega: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "K1", _vec3(self.K1, "K1"))
        object.__setattr__(self, "K2", _vec3(self.K2, "K2"))
        if not (np.isfinite(self.epsilon) and self.epsilon >= 0):
            raise ValueError(f"epsilon must be a finite number >= 0, got {self.epsilon!r}")
        if not (np.isfinite(self.omega) and self.omega > 0):
            raise ValueError(f"omega must be a finite number > 0, got {self.omega!r}")
        object.__setattr__(self, "epsilon", float(self.epsilon))
        object.__setattr__(self, "omega", float(self.omega))

    @classmethod
    def from_kappa(cls, kappa: Kappa, epsilon: float, omega: float = 1.0) -> Gait:
        """The gait with the canonical (K1, K2) of :func:`canonical_K`."""
        K1, K2 = canonical_K(kappa)
        return cls(K1, K2, epsilon, omega)

    @property
    def period(self) -> float:
        """T = 2 pi / omega."""
        return 2.0 * np.pi / self.omega

    @property
    def kappa(self) -> Kappa:
        return kappa_of(self.K1, self.K2)

    def ubar(self, t: np.ndarray) -> np.ndarray:
        """ubar(t) of eq. (14), cycle-local t (...,) -> (..., 2)."""
        t = np.asarray(t, dtype=float)
        a = self.epsilon * self.omega
        return np.stack([-a * np.sin(self.omega * t), a * np.cos(self.omega * t)], axis=-1)

    def input(self, t: np.ndarray) -> np.ndarray:
        """u(t) of eq. (11), cycle-local t (...,) -> (..., 3)."""
        ub = self.ubar(t)
        return ub[..., :1] * self.K1 + ub[..., 1:] * self.K2

    def integral(self, t: np.ndarray) -> np.ndarray:
        """int_0^t u dt = eps (K1 (cos omega t - 1) + K2 sin omega t): (...,) -> (..., 3).

        In Case 2 this is phi_.1(t) - phi_.1(0): the root joints trace an ellipse centred at
        phi_.1(0) - eps K1.  In Case 1 it is the pose change w(t) - w(0).
        """
        t = np.asarray(t, dtype=float)[..., None]
        w = self.omega
        return self.epsilon * (self.K1 * (np.cos(w * t) - 1.0) + self.K2 * np.sin(w * t))

    def as_dict(self) -> dict:
        return {"K1": self.K1.tolist(), "K2": self.K2.tolist(), "epsilon": self.epsilon, "omega": self.omega}


def area_rule(geom: Geometry, xi: np.ndarray, gait: Gait, case: int) -> np.ndarray:
    """First-order change of xi over one cycle, pi eps^2 [g_bar1, g_bar2](xi) (eq. (15)-(16)).

    ``xi`` (n,) or a batch (n, M).  Exact brackets (no finite differences); the true change differs
    by O(eps^3).
    """
    br = lie.evaluate(lie.area_bracket(geom, gait.K1, gait.K2, case), xi)
    return np.pi * gait.epsilon**2 * br


def lead_in(gait: Gait) -> tuple[Gait, float]:
    """The lead-in of a centred gait: (its input, its duration).

    A gait's root-joint loop (Case 2) is centred at phi_.1(0) - eps K1 (see :meth:`Gait.integral`).
    To centre it on the initial posture instead, the roots first move from phi_.1(0) to the loop's
    start phi_.1(0) + eps K1 along a straight line with a smooth (1 - cos) profile over half a period:
    ``u = eps omega (K1 / 2) sin(omega t)`` for t in [0, pi / omega), which is the input (14) of the
    gait (K1' = -K1 / 2, K2' = 0) run for half a cycle.  The cycles then run the gait unchanged.
    """
    return Gait(-0.5 * gait.K1, np.zeros(3), gait.epsilon, gait.omega), np.pi / gait.omega
