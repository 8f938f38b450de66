"""The exact one-cycle maps in closed form (two links per branch): each joint's Mobius map of
tan(phi/2), the pose's SE(2) step, their classification, every exact periodic orbit of the hinges.

**Every joint is a Riccati equation.**  Write the no-side-slip condition of wheel (i, 2) (see
:mod:`trident_cli.model.kinematics`): with psi_1 = beta_i + phi_i1, psi_2 = psi_1 + phi_i2 (body-frame link
headings), e_k = (cos psi_k, sin psi_k), n_k = (-sin psi_k, cos psi_k), vertex p_i = rb (cos beta_i,
sin beta_i) and body twist (v, w),

    n_2 . v + w (e_2 . (p_i + L e_1) + d) + d psidot_2 + L psidot_1 cos(phi_i2) = 0.

Since e_2 = e_1 cos phi + n_1 sin phi and n_2 = n_1 cos phi - e_1 sin phi (phi = phi_i2), and wheel
(i, 1) gives n_1 . v + w e_1 . p_i = -d (psidot_1 + w) (its own constraint), the hinge obeys

    phidot_i2 = a + b cos phi_i2 + c sin phi_i2,   s = psidot_1 + w,
    a = -s,   b = -(L - d) s / d,   c = (e_1 . v + w rb sin phi_i1) / d.                      (M1)

(e_1 . p_i = rb cos phi_i1 and n_1 . p_i = -rb sin phi_i1.)  The same algebra on wheel (i, 1) alone
gives the Case-1 root: phidot_i1 = a + b cos phi_i1 + c sin phi_i1 with a = -w,
b = -(n_beta . v + w rb) / d, c = (e_beta . v) / d, e_beta = (cos beta_i, sin beta_i), n_beta its normal
(M2).  What the coefficients depend on:

* Case 2 (eq. (6)-(8), u = phidot_.1): the roots follow phi_.1(t) = phi_.1(0) + eps (K1 (cos wt - 1) +
  K2 sin wt) exactly (:meth:`Gait.integral`), psidot_1 = u_i, and (v, w) solves the proximal 3x3 block
  A_prox(phi_.1) [v, w] = -d u: a, b, c of (M1) are known functions of t, the same every cycle.
* Case 1 (eq. (3)-(4), u = wdot): v = R(theta0(t))^T u_xy, w = u_theta with theta0(t) = theta0(0) +
  eps (K1_3 (cos wt - 1) + K2_3 sin wt): (M2) is known in t.  The hinge's (M1) needs psidot_1 =
  phidot_i1 and phi_i1(t): the root's trajectory, integrated alongside.

**Linearisation.**  With z = tan(phi/2), zdot = (1 + z^2) phidot / 2 = ((a + b) + 2 c z + (a - b) z^2) / 2,
a Riccati equation.  Put z = y1 / y2 with Ydot = X(t) Y,

    X = [[c/2, (a+b)/2], [-(a-b)/2, -c/2]]   (traceless: det Y = 1).

Then zdot = X01 + (X00 - X11) z - X10 z^2, which is the Riccati equation.  So one cycle maps
z -> (alpha z + beta) / (gamma z + delta) with M = Y(T) = [[alpha, beta], [gamma, delta]], whatever z(0):
the one-cycle joint map is a Mobius map, one 2x2 matrix per joint and gait.  phi = 2 atan2(y1, y2)
maps vectors to angles, so the folded hinge phi = +-pi (z = infinity, y2 = 0) is an ordinary point.
With the wheel at mid-link (L = 2d), a - b = 0 in (M1): X10 = 0, the map is affine in z and z = infinity
is an exact fixed point of every hinge map, for every gait.

**Fixed points and multipliers.**  A fixed point is an eigenvector (y1, y2) of M, M y = lam y; the map's
derivative there is 1 / (gamma z + delta)^2 = 1 / lam^2 (det M = 1), in z and equally in phi.  With
tr = alpha + delta: |tr| > 2 *hyperbolic* (two fixed points, multipliers mu = 1/lam^2 and 1/mu; the
attracting one attracts every start but the other), |tr| = 2 *parabolic* (a double fixed point,
multiplier 1: marginal; |tr| - 2 within :data:`PARABOLIC_TOL`), |tr| < 2 *elliptic* (no fixed point,
the joint keeps turning; M is conjugate by S = Q^{1/2}, Q = +-J (M - M^-1) its invariant form, to a
rotation, which with the continuous lift of the angle along the cycle gives the true rotation number).

**Case 2 hinges** evolve from phi_.1(t) and themselves alone, so their Poincare map is a product of
three Mobius maps: the exact periodic orbits of the hinges are all combinations of the branches' fixed
points (up to 2^3), with multipliers 1/lam_i^2, found without Newton steps or a guess.  The body twist
depends on phi_.1 only, so the body-frame one-cycle motion is one SE(2) element g (the same for every
orbit and every hinge start); the world displacement from pose (x, y, theta0) is R(theta0) g.
**Case 1**: the roots' maps are state-independent Mobius maps (for a given theta0, which returns every
cycle), generically elliptic; the hinges' maps exist given their roots' start (they are not periodic:
the roots drift).  **N != 2**: a branch has more than one unknown joint coupled nonlinearly; no maps
(:class:`MapsUnavailable`).

Numerics: Case 2 integrates the three 2x2 systems and the pose together with 6-stage Gauss-Legendre
collocation (order 12; det Y = 1 exactly, since sl(2) = sp(2) and the method is symplectic), the step
count from a ladder, refined until the estimated error per cycle is below :data:`CYCLE_TOL`; everything
runs in one compiled call (:mod:`trident_cli.maps._kernels`) for the batches, and in numpy for single analyses
(:mod:`trident_cli.maps._numpy`, ``route="numpy"``, the default: nothing to compile; the tests hold the two
routes to each other to ~1e-12).

Public API (results are dataclasses with ``as_dict()``):

* :func:`gait_maps` (geom, xi0, gait, case=2, *, threshold=1e-3) -> :class:`GaitMaps`
* :func:`branch_maps` (geom, xi0, gait, case=2, *, threshold=1e-3) -> list[:class:`MobiusMap`]
* :func:`exact_cycles` (geom, xi0, gait, *, threshold=1e-3) -> list[:class:`ExactCycle`]
* :func:`pose_step` (geom, phi1, gait, *, threshold=1e-3) -> (3, 3) body-frame SE(2) element
* :func:`analyze_batch` (body_radius, link_length, wheel_offset, xi0, K1, K2, epsilon, omega, *, case=2,
  threshold=1e-3, chunks=None) -> :class:`BatchAnalysis` (numba ``prange`` over chunks of points)
* :class:`MapsUnavailable` for N != 2.
* the fold, pure functions of arrays (any route can call them): :func:`fold_distance` (phi) = pi - |phi|,
  :func:`fold_distance_along` (Ys, phi) its least value along a cycle from the step-end matrices,
  :func:`fold_min_periodic` (s) the least |s| of periodic samples; "folded" compares that least value
  with the robot's fold margin (:func:`trident_cli.model.geometry.collision_angle`, from ``robot.link_width``).

Beyond the three classes, a map equal to +-I within :data:`PARABOLIC_TOL` is "identity" (every point
fixed), and a status "unresolved" (code 3) marks a loop so close to a singular posture that the maps
are not resolved (see :class:`BatchAnalysis`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from itertools import product

import numpy as np

from trident_cli.maps import _numpy
from trident_cli.maps._layout import (
    BATCH,
    CLASS_ELLIPTIC,
    CLASS_HYPERBOLIC,
    CLASS_IDENTITY,
    CLASS_NONE,
    CLASS_PARABOLIC,
    N_OUT,
    OUT,
    PAR,
    RUN_PAR,
    SCAL,
)
from trident_cli.maps._numpy import (  # noqa: F401 - the fold functions are public here (see above)
    FOLD_STEPS,
    fold_distance,
    fold_distance_along,
    fold_min_periodic,
)
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import Geometry, wrap

#: Estimated error per cycle of the one-cycle matrices (relative) and pose the step ladder aims at.
CYCLE_TOL = 1e-13
#: A map is parabolic when |tr^2 - 4| / 4 (about | |tr| - 2 |) is at most this: the multiplier is then 1
#: within ~2 sqrt(tol) = 2e-5 (the matrix itself is computed to ~1e-13).
PARABOLIC_TOL = 1e-10
#: Hinge convergence target for ``converge_cycles``: cycles until a deviation shrinks by this factor.
CONVERGE_FACTOR = 1e-6

CLASS_NAMES = {
    CLASS_HYPERBOLIC: "hyperbolic",
    CLASS_PARABOLIC: "parabolic",
    CLASS_ELLIPTIC: "elliptic",
    CLASS_IDENTITY: "identity",
    CLASS_NONE: "none",
}
STATUS_NAMES = {0: "ok", 1: "singular", 2: "invalid", 3: "unresolved"}


class MapsUnavailable(ValueError):
    """The closed-form maps do not exist for this robot (links per branch != 2) or case."""


_CACHE: dict = {}


def _k():
    """The compiled kernels (imported on first use: numba is heavy to import)."""
    k = _CACHE.get("k")
    if k is None:
        from trident_cli.core import compile_notice

        compile_notice.before_loading("maps._kernels")
        tic = time.perf_counter()
        from trident_cli.maps import _kernels as k

        compile_notice.loaded("maps._kernels", time.perf_counter() - tic)

        _CACHE["k"] = k
    return k


# ---------------------------------------------------------------------------------------------
# results


@dataclass(eq=False, slots=True)
class MobiusMap:
    """One joint's one-cycle map z -> (alpha z + beta) / (gamma z + delta), z = tan(phi/2).

    ``fixed_points``: angles in [-pi, pi) ([attractor, repeller] when hyperbolic, [double point] when
    parabolic, [] when elliptic); ``multipliers``: the map's derivative there, 1/lam^2 (mu, 1/mu);
    ``rotation_number``: turns of phi per cycle, from the continuous lift of the angle (an integer
    when there is a fixed point: the joint's full turns on its way back; irrational-looking otherwise).
    """

    matrix: np.ndarray  #: (2, 2), det 1
    cls: str  #: "hyperbolic", "parabolic", "elliptic" (or "identity": every point fixed)
    fixed_points: np.ndarray
    multipliers: np.ndarray
    rotation_number: float
    eigenvalues: np.ndarray  #: lam of each fixed point's eigenvector

    @property
    def trace(self) -> float:
        return float(self.matrix[0, 0] + self.matrix[1, 1])

    @property
    def attractor(self) -> float | None:
        """The fixed point that attracts every start but the other (hyperbolic maps only)."""
        return float(self.fixed_points[0]) if self.cls == "hyperbolic" else None

    @property
    def attractor_multiplier(self) -> float | None:
        return float(self.multipliers[0]) if self.cls == "hyperbolic" else None

    def converge_cycles(self, factor: float = CONVERGE_FACTOR) -> int | None:
        """Cycles until a deviation from the attractor shrinks by ``factor`` (asymptotically), or None."""
        mu = self.attractor_multiplier
        if mu is None or not 0.0 < abs(mu) < 1.0:
            return None
        return int(np.ceil(np.log(factor) / np.log(abs(mu))))

    def basin(self) -> str:
        """Which starts converge, and how fast, in words."""
        if self.cls == "hyperbolic":
            return (
                f"every start except {self.fixed_points[1]:.6g} converges to {self.fixed_points[0]:.6g}, "
                f"deviations shrinking by {abs(self.multipliers[0]):.6g} per cycle "
                f"({self.converge_cycles()} cycles per factor 1e-6)"
            )
        if self.cls == "parabolic":
            return (
                f"marginal: every start creeps towards the double fixed point {self.fixed_points[0]:.6g} "
                "from one side and away from it on the other, slower than any geometric rate"
            )
        if self.cls == "identity":
            return "every start is a fixed point"
        return f"no start converges: the joint keeps turning, rotation number {self.rotation_number:.9g}"

    def apply(self, phi, cycles: int = 1) -> np.ndarray:
        """The angle after ``cycles`` cycles from ``phi`` (wrapped to [-pi, pi)); vectorised."""
        phi = np.asarray(phi, dtype=float)
        Mk = np.linalg.matrix_power(self.matrix, int(cycles))
        y = Mk @ np.stack([np.sin(phi / 2.0), np.cos(phi / 2.0)])
        return wrap(2.0 * np.arctan2(y[0], y[1]))

    def as_dict(self) -> dict:
        return {
            "class": self.cls,
            "fixed_points": self.fixed_points.tolist(),
            "multipliers": self.multipliers.tolist(),
            "rotation_number": self.rotation_number,
            "trace": self.trace,
            "matrix": self.matrix.tolist(),
        }


@dataclass(eq=False, slots=True)
class ExactCycle:
    """An exact periodic orbit of the Case-2 hinges (a fixed point of their Poincare map)."""

    hinge: np.ndarray  #: (3,) phi_.2 at the section t = kT, wrapped
    multipliers: np.ndarray  #: (3,) real Floquet multipliers (the hinges decouple per branch)
    #: (3,) least fold distance of each hinge along the cycle (NaN when not computed)
    fold_distance_min: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))

    @property
    def multipliers_abs(self) -> np.ndarray:
        return np.abs(self.multipliers)

    @property
    def fold_distance(self) -> np.ndarray:
        """(3,) pi - |phi_i2| at the section t = kT (:func:`fold_distance`)."""
        return fold_distance(self.hinge)

    @property
    def stable(self) -> bool:
        return bool(np.all(np.abs(self.multipliers) < 1.0))

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.multipliers)))

    def as_dict(self) -> dict:
        return {
            "hinge": self.hinge.tolist(),
            "multipliers": self.multipliers.tolist(),
            "multipliers_abs": self.multipliers_abs.tolist(),
            "stable": self.stable,
            "fold_distance": _floats(self.fold_distance),
            "fold_distance_min": _floats(self.fold_distance_min),
        }


@dataclass(eq=False, slots=True)
class FirstOrderSummary:
    """First-order hinge equilibria (eq. (19)-(22), (25)) from the closed form Delta phi_i2 =
    pi eps^2 (A_i + B_i cos phi_i2 + C_i sin phi_i2) (the sl(2) bracket of the hinge generators)."""

    coefficients: np.ndarray  #: (3, 3) rows (A, B, C) per branch, including pi eps^2
    roots: list  #: per branch, the roots (0, 1 = double, or 2 angles)
    slopes: list  #: per branch, dDelta/dphi at each root (0 for a double root)
    nearest_stable: np.ndarray | None  #: stable equilibrium nearest the exact attractor (or the start)
    spectral_radius: float  #: of A = I + dDelta/dphi_.2 there (NaN when none)

    def as_dict(self) -> dict:
        return {
            "coefficients": self.coefficients.tolist(),
            "roots": [list(map(float, r)) for r in self.roots],
            "nearest_stable": None if self.nearest_stable is None else self.nearest_stable.tolist(),
            "spectral_radius": self.spectral_radius,
        }


_NO_ORBITS = np.zeros((0, 3))


def _floats(a) -> list:
    """A float array as a JSON list, NaN as None."""
    return [None if not np.isfinite(v) else float(v) for v in np.asarray(a, dtype=float).reshape(-1)]


@dataclass(eq=False, slots=True)
class GaitMaps:
    """The complete exact analysis of one gait from one state (Case 2; see ``case`` for Case 1).

    Case 2: ``branch_maps`` are the hinges' Poincare maps; ``exact_cycles`` every periodic orbit (rows
    of ``cycle_hinges`` / ``cycle_multipliers``, all computed by the compiled call, wrapped in
    :class:`ExactCycle` objects on access); ``attracting_cycle`` the one every start off the repellers
    converges to (None when some branch has no attractor); ``displacement_per_cycle`` the exact world
    [dx, dy, dtheta0] of every cycle from the initial pose (the same on every orbit); ``margin_min`` the
    smallest singularity margin over the root loop (0 when the loop crosses a singular posture).
    Case 1: ``root_maps`` (state-independent, for the start's theta0), ``branch_maps`` the hinges' maps
    given their roots' start, ``shape_change_per_cycle`` the exact first-cycle change (continuous
    lift), no orbits (the roots drift), displacement 0 (the pose returns every cycle), no margin.

    The fold, per branch: ``fold_distance`` = pi - |attractor| at t = kT, ``fold_distance_min`` its least
    value along the cycle (Case 2; NaN in Case 1, which has no orbit), ``folded`` when that (Case 1: the
    attractor's) is at most ``fold_margin`` (the robot's collision angle,
    :func:`trident_cli.model.geometry.collision_angle`); NaN / False for a branch without an attractor.
    """

    case: int
    status: str  #: "ok", "singular", "invalid" or "unresolved"
    message: str
    branch_maps: list
    cycle_hinges: np.ndarray  #: (n_orbits, 3); row 0 is the attracting orbit when ``attracting``
    cycle_multipliers: np.ndarray  #: (n_orbits, 3)
    attracting: bool
    displacement_per_cycle: np.ndarray
    pose_step: np.ndarray  #: (3, 3) homogeneous body-frame SE(2) element of one cycle
    margin_min: float
    margin_time: float
    _raw: np.ndarray | None  #: the compiled call's output (Case 2), from which ``first_order`` is read
    steps_per_cycle: int
    error_estimate: float
    root_maps: list = field(default_factory=list)
    shape_change_per_cycle: np.ndarray | None = None
    fold_margin: float = float("nan")  #: the collision angle (rad) ``folded`` is judged by
    #: (3, 2) least fold distance along the cycle of each branch's fixed points' orbits (Case 2; NaN: none)
    fold_min_fixed_points: np.ndarray = field(default_factory=lambda: np.full((3, 2), np.nan))
    cycle_fold_min: np.ndarray = field(
        default_factory=lambda: _NO_ORBITS
    )  #: (n_orbits, 3) the same for the rows of ``cycle_hinges``

    @property
    def fold_distance(self) -> np.ndarray:
        """(3,) pi - |attractor| of each branch's hinge map at t = kT (NaN without an attractor)."""
        return np.array(
            [np.nan if m.attractor is None else float(fold_distance(m.attractor)) for m in self.branch_maps]
            or [np.nan] * 3
        )

    @property
    def fold_distance_min(self) -> np.ndarray:
        """(3,) the least fold distance along the cycle of each branch's attracting orbit (Case 2)."""
        hyp = [m.attractor is not None for m in self.branch_maps] or [False] * 3
        return np.where(hyp, self.fold_min_fixed_points[:, 0], np.nan)

    @property
    def folded(self) -> np.ndarray:
        """(3,) bool: the branch's attracting orbit comes within ``fold_margin`` of +-pi (Case 2: along the
        cycle; Case 1: the map's attractor)."""
        d = self.fold_distance if self.case == 1 else self.fold_distance_min
        with np.errstate(invalid="ignore"):
            return np.asarray(d <= self.fold_margin, dtype=bool)

    @property
    def unfolded_stable(self) -> bool:
        """Every hinge has an attractor (Case 2: the attracting orbit exists) and none is folded."""
        return bool(self.attracting and not self.folded.any())

    @property
    def first_order(self) -> FirstOrderSummary | None:
        """The first-order equilibria (Case 2), wrapped on access."""
        return None if self._raw is None else _first_order_summary(self._raw)

    @property
    def exact_cycles(self) -> list[ExactCycle]:
        rows = zip(self.cycle_hinges, self.cycle_multipliers, self._cycle_fold())
        return [ExactCycle(hinge=h, multipliers=m, fold_distance_min=f) for h, m, f in rows]

    def _cycle_fold(self) -> np.ndarray:
        n = self.cycle_hinges.shape[0]
        return self.cycle_fold_min if self.cycle_fold_min.shape[0] == n else np.full((n, 3), np.nan)

    @property
    def attracting_cycle(self) -> ExactCycle | None:
        return (
            ExactCycle(
                hinge=self.cycle_hinges[0],
                multipliers=self.cycle_multipliers[0],
                fold_distance_min=self._cycle_fold()[0],
            )
            if self.attracting
            else None
        )

    @property
    def converge_cycles(self) -> int | None:
        """Cycles until every hinge's deviation from the attracting orbit shrinks by 1e-6, or None."""
        c = [m.converge_cycles() for m in self.branch_maps]
        return None if not self.attracting or None in c else max(c)

    def as_dict(self) -> dict:
        att = self.attracting_cycle
        return {
            "case": self.case,
            "status": self.status,
            "message": self.message,
            "branch_maps": [m.as_dict() for m in self.branch_maps],
            "root_maps": [m.as_dict() for m in self.root_maps],
            "exact_cycles": [c.as_dict() for c in self.exact_cycles],
            "exact_cycle": None if att is None else att.as_dict(),
            "displacement_per_cycle": self.displacement_per_cycle.tolist(),
            "margin_min": self.margin_min,
            "margin_time": self.margin_time,
            "first_order": None if self.first_order is None else self.first_order.as_dict(),
            "converge_cycles": self.converge_cycles,
            "steps_per_cycle": self.steps_per_cycle,
            "error_estimate": self.error_estimate,
            "shape_change_per_cycle": None
            if self.shape_change_per_cycle is None
            else self.shape_change_per_cycle.tolist(),
            "fold_margin": self.fold_margin,
            "fold_distance": _floats(self.fold_distance),
            "fold_distance_min": _floats(self.fold_distance_min),
            "folded": self.folded.tolist(),
            "unfolded_stable": self.unfolded_stable,
        }


# ---------------------------------------------------------------------------------------------
# the compiled call and its unpacking


def _require_two_links(geom: Geometry) -> None:
    if geom.N != 2:
        raise MapsUnavailable(
            f"the closed-form joint maps need two links per branch (got {geom.N}): with N = 1 there is no "
            "hinge, with N >= 3 each branch's joints are coupled nonlinearly (no Mobius map); use "
            "trident_cli.analysis.stability (Newton shooting) and trident_cli.dynamics.simulate instead"
        )


def _state(geom: Geometry, xi0) -> np.ndarray:
    xi0 = np.asarray(xi0, dtype=float).reshape(-1)
    if xi0.size != geom.n_state:
        raise ValueError(f"xi0 must have {geom.n_state} entries, got {xi0.size}")
    return xi0


#: The routes of one gait's analysis: "numpy" (no compilation: single runs) or "compiled" (the numba kernel
#: that the batches use; the tests hold the two to each other).
ROUTES = ("numpy", "compiled")


def case2_par(geom: Geometry, xi0: np.ndarray, gait: Gait, threshold: float, layout=PAR) -> np.ndarray:
    """One gait's parameter vector (:data:`trident_cli.maps._layout.PAR`, or ``RUN_PAR`` with the start pose)."""
    fields = dict(
        PHI1=xi0[0:3],
        K1=gait.K1,
        K2=gait.K2,
        EPS=gait.epsilon,
        OM=gait.omega,
        RB=geom.body_radius,
        L=geom.link_length,
        D=geom.wheel_offset,
        THR=threshold,
        TOL=CYCLE_TOL,
        PTOL=PARABOLIC_TOL,
        H0=xi0[3:6],
        TH0=xi0[8],
    )
    if layout is RUN_PAR:
        fields["POSE0"] = xi0[6:9]
    return layout.pack(**fields)


def _case2_flat(geom: Geometry, xi0: np.ndarray, gait: Gait, threshold: float, route: str = "numpy") -> np.ndarray:
    """One gait's analysis as one flat vector (the layout :data:`trident_cli.maps._layout.OUT`): by numpy
    (single runs: nothing to compile) or by the compiled kernel."""
    if route not in ROUTES:
        raise ValueError(f"route must be one of {ROUTES}, got {route!r}")
    par = case2_par(geom, xi0, gait, threshold)
    if route == "numpy":
        return _numpy.case2_flat(par)
    out = np.empty(N_OUT)
    _k().case2_flat(par, out)
    return out


_NFP = {"hyperbolic": 2, "parabolic": 1}


def _mobius(M: np.ndarray, cls: int, fp: np.ndarray, mult: np.ndarray, lam: np.ndarray, rot: float) -> MobiusMap:
    name = CLASS_NAMES[int(cls)]
    m = _NFP.get(name, 0)
    return MobiusMap(
        matrix=M,
        cls=name,
        fixed_points=fp[:m],
        multipliers=mult[:m],
        rotation_number=float(rot),
        eigenvalues=lam[:m],
    )


def _scalar(out: np.ndarray, name: str) -> float:
    """One of the per-point scalars (:data:`trident_cli.maps._layout.SCAL`) of a flat output."""
    return float(out[OUT.offset["SCAL"] + SCAL.offset[name]])


def _not_ok(case: int, status: str, message: str, margin: float, margin_time: float) -> GaitMaps:
    """The analysis of a gait whose maps were not computed (status other than ok)."""
    return GaitMaps(
        case=case,
        status=status,
        message=message,
        branch_maps=[],
        cycle_hinges=_NO_ORBITS,
        cycle_multipliers=_NO_ORBITS,
        attracting=False,
        displacement_per_cycle=np.full(3, np.nan),
        pose_step=np.full((3, 3), np.nan),
        margin_min=margin,
        margin_time=margin_time,
        _raw=None,
        steps_per_cycle=0,
        error_estimate=float("nan"),
    )


def _unpack_case2(out: np.ndarray) -> GaitMaps:
    M, fp = OUT.read(out, "M", (3, 2, 2)), OUT.read(out, "FP", (3, 2))
    mu, lam = OUT.read(out, "MULT", (3, 2)), OUT.read(out, "LAM", (3, 2))
    cls, rot = OUT.read(out, "CLS"), OUT.read(out, "ROT")
    bm = [_mobius(M[i], cls[i], fp[i], mu[i], lam[i], rot[i]) for i in range(3)]
    nc = int(out[OUT.offset["NCYC"]])
    H = OUT.read(out, "CYC_H")[: 3 * nc].reshape(nc, 3)
    MU = OUT.read(out, "CYC_MU")[: 3 * nc].reshape(nc, 3)
    fmin = OUT.read(out, "FDMIN", (3, 2)).copy()
    # the orbits' rows in the kernel's order (branch 1's fixed point slowest), with their fold minima
    nfp = [_NFP.get(m.cls, 0) for m in bm]
    cfold = np.array([[fmin[b, r] for b, r in enumerate(idx)] for idx in product(*map(range, nfp))]).reshape(-1, 3)
    return GaitMaps(
        case=2,
        status="ok",
        message=f"{nc} exact periodic orbit(s)",
        branch_maps=bm,
        cycle_hinges=H,
        cycle_multipliers=MU,
        # row 0 combines every branch's first fixed point: the attractors, when all three maps are hyperbolic
        attracting=nc == 8,
        displacement_per_cycle=OUT.read(out, "DISP"),
        pose_step=OUT.read(out, "SE2", (3, 3)),
        margin_min=_scalar(out, "MARGIN"),
        margin_time=_scalar(out, "T_MARGIN"),
        _raw=out,
        steps_per_cycle=int(_scalar(out, "STEPS")),
        error_estimate=_scalar(out, "ERR"),
        fold_min_fixed_points=fmin,
        cycle_fold_min=cfold,
    )


def _first_order_summary(out: np.ndarray) -> FirstOrderSummary:
    fo_r, fo_s = OUT.read(out, "FOR", (3, 2)), OUT.read(out, "FOS", (3, 2))
    pick = OUT.read(out, "FOP")
    nr = OUT.read(out, "NFO").astype(int)
    eps = out[OUT.offset["EPS"]]
    return FirstOrderSummary(
        coefficients=np.pi * eps**2 * OUT.read(out, "ABC", (3, 3)),
        roots=[fo_r[i, : nr[i]] for i in range(3)],
        slopes=[fo_s[i, : nr[i]] for i in range(3)],
        nearest_stable=None if pick[0] != pick[0] else pick,
        spectral_radius=float(out[OUT.offset["RHO"]]),
    )


# ---------------------------------------------------------------------------------------------
# public API


def branch_maps(geom: Geometry, xi0, gait: Gait, case: int = 2, *, threshold: float = 1e-3) -> list[MobiusMap]:
    """The one-cycle Mobius maps of the three branches' hinges (Case 2: their Poincare maps, which
    depend on phi_.1(0) and the gait only; Case 1: given the roots' start and theta0)."""
    return gait_maps(geom, xi0, gait, case, threshold=threshold).branch_maps


def pose_step(geom: Geometry, phi1, gait: Gait, *, threshold: float = 1e-3) -> np.ndarray:
    """The body-frame one-cycle SE(2) element (3, 3) of Case 2 (it depends on phi_.1(0) and the gait only):
    the pose after k cycles from (x, y, theta0) is that pose's homogeneous matrix times this one k times."""
    _require_two_links(geom)
    xi0 = np.zeros(9)
    xi0[:3] = phi1
    out = _case2_flat(geom, xi0, gait, threshold)
    status = int(_scalar(out, "STATUS"))
    if status != 0:
        margin = _scalar(out, "MARGIN")
        raise ValueError(f"no pose step: the gait's root loop is {STATUS_NAMES[status]} (margin {margin:.3e})")
    return OUT.read(out, "SE2", (3, 3)).copy()


def exact_cycles(geom: Geometry, xi0, gait: Gait, *, threshold: float = 1e-3) -> list[ExactCycle]:
    """Every exact periodic orbit of the Case-2 hinges (up to 2^3), from the maps' eigenvectors."""
    return gait_maps(geom, xi0, gait, 2, threshold=threshold).exact_cycles


def first_order_branches(geom: Geometry, phi1, gait: Gait) -> tuple[np.ndarray, list[list[tuple[float, int, float]]]]:
    """The first order of the Case-2 hinges (eq. (19)-(22), (25)) at roots ``phi1``, in closed form: per branch
    Delta phi_i2 = A_i + B_i cos phi_i2 + C_i sin phi_i2.  Returns the coefficients (3, 3) (rows (A, B, C),
    pi eps^2 included) and per branch its roots on the circle as (angle, multiplicity, dDelta/dphi there)
    (a double root, |A| = R within 1e-9 R, has slope 0).  The one implementation of the maps' first order,
    numpy twin of the kernels' (:mod:`trident_cli.maps._first_order`)."""
    _require_two_links(geom)
    rb, L, d = float(geom.body_radius), float(geom.link_length), float(geom.wheel_offset)
    K1, K2 = np.asarray(gait.K1, dtype=float), np.asarray(gait.K2, dtype=float)
    abc = _numpy.first_order_abc(np.asarray(phi1, dtype=float)[:3], K1, K2, rb, L, d)
    scale = np.pi * gait.epsilon**2
    coef = scale * abc
    out = []
    for A, B, C in coef:
        nr, roots, slopes = _numpy.first_order_roots(A, B, C, 1.0, 1e-9)
        out.append(sorted((float(roots[q]), 2 if nr == 1 else 1, float(slopes[q])) for q in range(nr)))
    return coef, out


def loop_min_margin(geom: Geometry, xi: np.ndarray, gait: Gait) -> tuple[float, float]:
    """Smallest Case-2 singularity margin on the root joints' loop over one cycle from ``xi``, and when:
    ``(margin, t)``, margin 0 at the first node past a crossing of a singular posture.

    In Case 2 the roots follow phi_.1(t) = phi_.1(0) + int_0^t u exactly (eq. (14)) and the margin depends on the
    roots alone, so this needs no simulation and holds for any number of links.  It is the loop margin of
    :func:`gait_maps` (``margin_min``, ``margin_time``), bit for bit: the nodes of the first rung, refined by
    successive parabolic interpolation."""
    xi = np.asarray(xi, dtype=float)
    m, t = _numpy.root_loop_margin(
        xi[:3], gait.K1, gait.K2, gait.epsilon, gait.omega, geom.body_radius, geom.wheel_offset
    )
    return float(m), float(t)


def gait_maps(
    geom: Geometry,
    xi0,
    gait: Gait,
    case: int = 2,
    *,
    threshold: float = 1e-3,
    fold_margin: float | None = None,
    route: str = "numpy",
) -> GaitMaps:
    """The complete exact analysis of ``gait`` from ``xi0`` (see :class:`GaitMaps`).

    Raises :class:`MapsUnavailable` for N != 2.  A Case-2 root loop whose singularity margin falls to
    ``threshold`` gives status "singular" (with the margin and when), and no maps.  ``fold_margin``
    (rad): the collision angle "folded" is judged by (default ``geom.fold_margin``, from the link width).
    ``route``: "numpy" (the default: nothing to compile) or "compiled" (the batches' kernel; the same numbers).
    """
    _require_two_links(geom)
    xi0 = _state(geom, xi0)
    margin = geom.fold_margin if fold_margin is None else float(fold_margin)
    return replace(_analyze(geom, xi0, gait, case, threshold, route), fold_margin=margin)


def _analyze(geom: Geometry, xi0: np.ndarray, gait: Gait, case: int, threshold: float, route: str) -> GaitMaps:
    if case == 1:
        return _analyze_case1(geom, xi0, gait, route)
    if case != 2:
        raise ValueError(f"case must be 1 or 2, got {case!r}")
    out = _case2_flat(geom, xi0, gait, threshold, route)
    status = STATUS_NAMES[int(_scalar(out, "STATUS"))]
    margin, t_margin = _scalar(out, "MARGIN"), _scalar(out, "T_MARGIN")
    if status != "ok":
        if status == "singular":
            msg = (
                f"the root loop reaches a singular posture: margin {margin:.3e} at t = {t_margin:.6g} "
                f"(threshold {threshold:.1e})"
            )
        elif status == "unresolved":
            msg = (
                f"the root loop passes near a singular posture (margin {margin:.3e}): the one-cycle maps are "
                "not resolved to 1e-9 within 256 steps (or have lost their unit determinant to rounding)"
            )
        else:
            msg = "invalid input (non-finite or non-positive dimensions, frequency or amplitude)"
        return _not_ok(2, status, msg, margin, t_margin)
    return _unpack_case2(out)


def _dop853() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The DOP853 weights (a, b, c) for the numpy route of Case 1."""
    if "dop" not in _CACHE:
        from trident_cli.core import dop853 as dc

        _CACHE["dop"] = tuple(np.ascontiguousarray(x, dtype=float) for x in (dc.A, dc.B, dc.C))
    return _CACHE["dop"]


def _case1_maps(geom: Geometry, xi0: np.ndarray, gait: Gait, route: str) -> tuple:
    """(M (6, 2, 2), cls (6,), fp, mult, lam (6, 2), rot (6,), dphi (6,), scal) of Case 1 by either route."""
    if route == "numpy":
        dims = (float(geom.body_radius), float(geom.link_length), float(geom.wheel_offset))
        return _numpy.case1_point(
            xi0, gait.K1, gait.K2, gait.epsilon, gait.omega, *dims, _dop853(), CYCLE_TOL, PARABOLIC_TOL
        )
    k = _k()
    M, cls, fp = np.empty((6, 2, 2)), np.empty(6, dtype=np.int64), np.empty((6, 2))
    mult, lam, rot, dphi, sc = np.empty((6, 2)), np.empty((6, 2)), np.empty(6), np.empty(6), np.empty(SCAL.size)
    k.case1_point(case2_par(geom, xi0, gait, 0.0, RUN_PAR), M, cls, fp, mult, lam, rot, dphi, sc)
    return M, cls, fp, mult, lam, rot, dphi, sc


def _analyze_case1(geom: Geometry, xi0: np.ndarray, gait: Gait, route: str = "numpy") -> GaitMaps:
    """Case 1: the roots' maps (state-independent; they depend on theta0, which returns every cycle)
    and the hinges' maps given the roots' start; the exact first-cycle shape change."""
    if route not in ROUTES:
        raise ValueError(f"route must be one of {ROUTES}, got {route!r}")
    M, cls, fp, mult, lam, rot, dphi, sc = _case1_maps(geom, xi0, gait, route)
    status = STATUS_NAMES[int(sc[SCAL.offset["STATUS"]])]
    if status != "ok":
        return _not_ok(1, status, f"{status} (see BatchAnalysis for the codes)", float("nan"), float("nan"))
    maps = [_mobius(M[i], cls[i], fp[i], mult[i], lam[i], rot[i]) for i in range(6)]
    return GaitMaps(
        case=1,
        status="ok",
        message="Case 1: root maps (state-independent) and hinge maps given the roots' start; "
        "no periodic orbit (the roots drift)",
        branch_maps=maps[3:],
        cycle_hinges=_NO_ORBITS,
        cycle_multipliers=_NO_ORBITS,
        attracting=False,
        displacement_per_cycle=np.zeros(3),
        pose_step=np.eye(3),
        margin_min=float("nan"),
        margin_time=float("nan"),
        _raw=None,
        steps_per_cycle=int(sc[SCAL.offset["STEPS"]]),
        error_estimate=float(sc[SCAL.offset["ERR"]]),
        root_maps=maps[:3],
        shape_change_per_cycle=dphi.copy(),
    )


# ---------------------------------------------------------------------------------------------
# batch


#: Integer codes of ``BatchAnalysis.status``.
STATUS_OK, STATUS_SINGULAR, STATUS_INVALID, STATUS_UNRESOLVED = 0, 1, 2, 3


@dataclass(frozen=True, eq=False)
class BatchAnalysis:
    """Exact analyses of P gaits/states (row p of every array is point p).

    ``status`` (P,) int: 0 ok, 1 singular (Case 2: the root loop's margin <= threshold; nothing else
    is computed), 2 invalid (non-finite input, non-positive dimension/frequency, negative amplitude),
    3 unresolved (the loop passes so near a singular posture that the top of the step ladder, 256
    steps, leaves an estimated error per cycle above 1e-9, or a matrix's computed determinant is off 1
    by more than 1e-6 (entries so large that rounding erased its small singular value): no maps).
    ``margin_min`` (P,): smallest Case-2 singularity margin over the root loop (0: the loop crosses a
    singular posture; NaN in Case 1, which is never singular).
    ``displacement_per_cycle`` (P, 3): exact world [dx, dy, dtheta0] of one cycle from the initial pose
    (Case 2: the same every cycle in the body frame; Case 1: 0, the pose returns).
    ``branch_class`` (P, 3) int: the hinge maps' classes, 0 hyperbolic, 1 parabolic, 2 elliptic,
    3 identity (every point fixed), -1 none (status != 0).
    ``folded`` (P, 3) bool: the hinge's attracting orbit comes within ``fold_margin`` of +-pi somewhere
    along the cycle (Case 1: its map's attractor is within it).
    ``fold_distance`` (P, 3): pi - |attractor| at t = kT; ``fold_distance_min`` (P, 3): its least value
    along the cycle (Case 2; NaN in Case 1); NaN for a branch without an attractor.
    ``fold_margin`` (P,): the collision angle each point was judged by (rad).
    ``stable`` (P,): every hinge has an attractor (all three maps hyperbolic); ``unfolded_stable``:
    stable and no attractor folded.
    ``hinge_fixed_point`` (P, 3): the attracting orbit (NaN when not stable).
    ``multipliers_abs`` (P, 3): |mu| at each hinge's attractor (1 for parabolic, NaN for elliptic).
    ``converge_cycles`` (P,) int: ceil(ln 1e-6 / ln max|mu|) when stable, else -1.
    ``first_order_hinge`` (P, 3), ``first_order_rho`` (P,): the stable first-order equilibrium
    (eq. (19)-(22)) nearest the exact attractor (nearest the start's hinges when there is none) and
    its spectral radius; NaN when no stable one exists.
    ``steps_per_cycle`` (P,) int and ``error_estimate`` (P,): the integration's step count and its
    estimated error per cycle.
    Case 1 only: ``shape_change_per_cycle`` (P, 6), ``root_class`` (P, 3), ``root_rotation_number`` (P, 3).
    """

    case: int
    status: np.ndarray
    margin_min: np.ndarray
    displacement_per_cycle: np.ndarray
    branch_class: np.ndarray
    folded: np.ndarray
    stable: np.ndarray
    unfolded_stable: np.ndarray
    hinge_fixed_point: np.ndarray
    multipliers_abs: np.ndarray
    converge_cycles: np.ndarray
    first_order_hinge: np.ndarray
    first_order_rho: np.ndarray
    steps_per_cycle: np.ndarray
    error_estimate: np.ndarray
    shape_change_per_cycle: np.ndarray | None = None
    root_class: np.ndarray | None = None
    root_rotation_number: np.ndarray | None = None
    fold_distance: np.ndarray | None = None
    fold_distance_min: np.ndarray | None = None
    fold_margin: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.status.shape[0])


#: Bytes per point of :func:`analyze_batch`'s kernel call: the parameter row (RUN_PAR, 24 floats), the result
#: row (BATCH, 44 floats) and the fold margin; the typed columns copied out of the result rows take about as
#: much again.  Scratch is per parallel chunk, not per point: about 100 kB (two 257-step stacks of 2x2
#: matrices, the node tables, the pose stacks).
BATCH_BYTES_PER_POINT = 8 * RUN_PAR.size + 8 * BATCH.size + 8
BATCH_SCRATCH_BYTES_PER_CHUNK = 8 * (2 * 257 * 12 + 3 * 256 * 6 + 2 * 257 * 3)


def _batch_inputs(P_arrays: dict) -> dict:
    out = {}
    P = None
    for name, (arr, shape) in P_arrays.items():
        a = np.ascontiguousarray(np.asarray(arr, dtype=float))
        if a.ndim == 0 or (P is not None and a.shape[0] != P) or a.shape[1:] != shape:
            raise ValueError(f"{name} must have shape (P,{','.join(map(str, shape))}), got {a.shape}")
        P = a.shape[0]
        out[name] = a
    return out


def _fold_margins(P: int, link_length: np.ndarray, wheel_offset: np.ndarray, link_width, fold_margin) -> np.ndarray:
    """(P,) collision angles: ``fold_margin`` when given, else from ``link_width`` (None: a tenth of the link)."""
    from trident_cli.model.geometry import DEFAULT_WIDTH_FRACTION, collision_angle

    if fold_margin is not None:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(fold_margin, dtype=float), (P,)))
    w = (
        DEFAULT_WIDTH_FRACTION * link_length
        if link_width is None
        else np.broadcast_to(np.asarray(link_width, dtype=float), (P,))
    )
    return np.ascontiguousarray(collision_angle(w, link_length, wheel_offset), dtype=float)


def analyze_batch(
    body_radius,
    link_length,
    wheel_offset,
    xi0,
    K1,
    K2,
    epsilon,
    omega,
    *,
    case: int = 2,
    threshold: float = 1e-3,
    chunks: int | None = None,
    link_width=None,
    fold_margin=None,
) -> BatchAnalysis:
    """Exact analyses of P points at once (see :class:`BatchAnalysis`), parallel over numba's threads.

    Arrays with leading dimension P: ``body_radius``, ``link_length``, ``wheel_offset`` (P,),
    ``xi0`` (P, 9), ``K1``, ``K2`` (P, 3), ``epsilon``, ``omega`` (P,).  Two links per branch.
    ``chunks``: parallel work units (default 8 per thread, so that uneven points balance).
    ``link_width`` (P,) or scalar (default a tenth of each link length) sets each point's fold margin,
    :func:`trident_cli.model.geometry.collision_angle`; ``fold_margin`` (P,) or scalar (rad) overrides it.
    """
    import numba

    a = _batch_inputs(
        {
            "body_radius": (body_radius, ()),
            "link_length": (link_length, ()),
            "wheel_offset": (wheel_offset, ()),
            "xi0": (xi0, (9,)),
            "K1": (K1, (3,)),
            "K2": (K2, (3,)),
            "epsilon": (epsilon, ()),
            "omega": (omega, ()),
        }
    )
    P = a["xi0"].shape[0]
    if chunks is None:
        chunks = max(1, min(P, 8 * numba.get_num_threads()))
    k = _k()
    fm = _fold_margins(P, a["link_length"], a["wheel_offset"], link_width, fold_margin)
    if case not in (1, 2):
        raise ValueError(f"case must be 1 or 2, got {case!r}")
    res = np.empty((P, BATCH.size))
    if P and case == 1:
        k.case1_batch(_batch_par(a, threshold), fm, res, int(chunks))
    elif P:
        k.case2_batch(_batch_par(a, threshold), fm, CONVERGE_FACTOR, res, int(chunks))
    if case == 1:
        return _batch_case1(res, P, fm)
    return BatchAnalysis(case=2, fold_margin=fm, **_columns(res, _CASE2_FIELDS))


def _batch_par(a: dict, threshold: float) -> np.ndarray:
    """The points' parameter rows (P, :data:`trident_cli.maps._layout.RUN_PAR`), by name."""
    xi0 = a["xi0"]
    fields = {
        "PHI1": xi0[:, 0:3],
        "K1": a["K1"],
        "K2": a["K2"],
        "EPS": a["epsilon"],
        "OM": a["omega"],
        "RB": a["body_radius"],
        "L": a["link_length"],
        "D": a["wheel_offset"],
        "THR": float(threshold),
        "TOL": CYCLE_TOL,
        "PTOL": PARABOLIC_TOL,
        "H0": xi0[:, 3:6],
        "TH0": xi0[:, 8],
        "POSE0": xi0[:, 6:9],
    }
    par = np.empty((xi0.shape[0], RUN_PAR.size))
    for name, value in fields.items():
        sl = RUN_PAR.slice(name)
        par[:, sl] = np.reshape(value, (-1, sl.stop - sl.start)) if np.ndim(value) else value
    return par


#: The batch's fields (:data:`trident_cli.maps._layout.BATCH`, names lower case) and their types, per case.
_INT, _BOOL, _FLOAT = np.int64, np.bool_, np.float64
_CASE2_FIELDS = {
    "status": _INT,
    "margin_min": _FLOAT,
    "displacement_per_cycle": _FLOAT,
    "branch_class": _INT,
    "folded": _BOOL,
    "fold_distance": _FLOAT,
    "fold_distance_min": _FLOAT,
    "stable": _BOOL,
    "unfolded_stable": _BOOL,
    "hinge_fixed_point": _FLOAT,
    "multipliers_abs": _FLOAT,
    "converge_cycles": _INT,
    "first_order_hinge": _FLOAT,
    "first_order_rho": _FLOAT,
    "steps_per_cycle": _INT,
    "error_estimate": _FLOAT,
}
_CASE1_FIELDS = {
    "status": _INT,
    "branch_class": _INT,
    "folded": _BOOL,
    "fold_distance": _FLOAT,
    "multipliers_abs": _FLOAT,
    "shape_change_per_cycle": _FLOAT,
    "root_class": _INT,
    "root_rotation_number": _FLOAT,
    "steps_per_cycle": _INT,
    "error_estimate": _FLOAT,
}


def _columns(res: np.ndarray, fields: dict) -> dict:
    """The named columns of the batch's rows ``res`` (P, BATCH.size), each as its own array of its type."""
    out = {}
    for name, dtype in fields.items():
        sl = BATCH.slice(name.upper())
        col = res[:, sl.start] if sl.stop - sl.start == 1 else res[:, sl]
        out[name] = np.ascontiguousarray(col.astype(dtype))
    return out


def _batch_case1(res: np.ndarray, P: int, fm: np.ndarray) -> BatchAnalysis:
    """Case 1: hinge maps given the roots' start (class, folded, |mu|), root maps, shape change; the
    Case-2 quantities (margin, orbits, first order) are NaN / -1 / False."""
    nan3 = np.full((P, 3), np.nan)
    return BatchAnalysis(
        case=1,
        margin_min=np.full(P, np.nan),
        displacement_per_cycle=np.zeros((P, 3)),
        fold_distance_min=nan3.copy(),
        fold_margin=fm,
        stable=np.zeros(P, dtype=np.bool_),
        unfolded_stable=np.zeros(P, dtype=np.bool_),
        hinge_fixed_point=nan3,
        converge_cycles=np.full(P, -1, dtype=np.int64),
        first_order_hinge=nan3.copy(),
        first_order_rho=np.full(P, np.nan),
        **_columns(res, _CASE1_FIELDS),
    )
