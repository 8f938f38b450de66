"""The kinematic model: constraints A(phi), B(phi) of eq. (1), the Case-1 fields g (eq. (3)-(4)),
the Case-2 fields h (eq. (6)-(8)), and the Case-2 singular postures.

Derivation (body frame, the no-side-slip condition of every wheel).  Let ``v`` (2,) and ``omega``
be the body twist, ``v = R(theta0)^T [xdot, ydot]``, ``omega = theta0dot``.  Wheel (i, j) sits at
``W_ij`` with heading ``psi_ij`` (see :mod:`trident_cli.model.geometry`), ``e = (cos psi, sin psi)``,
``n = (-sin psi, cos psi)``.  Its sideways velocity vanishes:

    n_ij . (v + omega J W_ij) + d psidot_ij + L sum_{m<j} psidot_im cos(psi_ij - psi_im) = 0.

Stacking the 3N wheels in the order of the joints gives ``A(phi) R^T wdot = B(phi) phidot`` with
row (i, j) of A equal to ``[n_ij, e_ij . W_ij]`` and ``B`` lower-triangular within each branch,
diagonal ``-d`` (eq. (1)).  Case 1 (u = wdot) solves the rows branch by branch from the root
outwards; it is never singular.  Case 2 (u = phidot_.1): the three proximal rows alone,
``A_prox [v, omega] = -d u``, fix the body twist, which therefore depends on phi_.1 only; they are
singular exactly where the three proximal wheels' axles (the lines through W_i1 along n_i1) meet
in one point or are parallel.

The field functions here are written on lists of scalar components so that they run on floats,
on numpy arrays (a batch of states, one array per component) and on :class:`~trident_cli.model.autodiff.Dual`
numbers (exact derivatives for the Lie brackets).  The simulator uses a compiled twin of
:func:`xi_dot` (:mod:`trident_cli.dynamics._kernels`), tested against this one and against the matrix route.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from trident_cli.model import autodiff as ad
from trident_cli.model.geometry import VERTEX_ANGLES, Geometry, body_points

CASE_BASE = 1  #: Case 1: u = wdot, the world-frame base velocity (eq. (3)-(4)).
CASE_ROOT = 2  #: Case 2: u = phidot_.1, the root joint rates (eq. (6)-(8)).


def _check_case(case: int) -> int:
    if case not in (CASE_BASE, CASE_ROOT):
        raise ValueError(f"case must be 1 (u = wdot) or 2 (u = root joint rates), got {case!r}")
    return case


class SingularPostureError(ValueError):
    """The Case-2 proximal wheel block is singular at this posture (see :func:`explain_singularity`)."""


def _solve3(a: list[list[Any]], b: list[Any]) -> list[Any]:
    """Cramer's rule for a 3x3 system, on any scalar type (floats, arrays, Duals)."""
    c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1]
    c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2]
    c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0]
    det = a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02
    c10 = a[0][2] * a[2][1] - a[0][1] * a[2][2]
    c11 = a[0][0] * a[2][2] - a[0][2] * a[2][0]
    c12 = a[0][1] * a[2][0] - a[0][0] * a[2][1]
    c20 = a[0][1] * a[1][2] - a[0][2] * a[1][1]
    c21 = a[0][2] * a[1][0] - a[0][0] * a[1][2]
    c22 = a[0][0] * a[1][1] - a[0][1] * a[1][0]
    # x = adj(a) b / det, adj = cofactor matrix transposed
    x0 = (c00 * b[0] + c10 * b[1] + c20 * b[2]) / det
    x1 = (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det
    x2 = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det
    return [x0, x1, x2]


def xi_dot(geom: Geometry, xi: list[Any], u: list[Any], case: int) -> list[Any]:
    """State velocity xi_dot = F(xi) u for Case 1 (eq. (4)) or Case 2 (eq. (8)).

    ``xi``: list of 3N+3 components (floats, arrays of one shape, or Duals); ``u``: 3 components
    (floats or matching).  Returns the 3N+3 components of xi_dot, ordered as xi.
    In Case 2 the caller is responsible for staying away from singular postures (the body twist is
    computed by Cramer's rule and divides by the proximal block's determinant).
    """
    N, n = geom.N, geom.n_shape
    L, d, rb = geom.link_length, geom.wheel_offset, geom.body_radius
    th = xi[n + 2]
    c = [[None] * N for _ in range(3)]
    s = [[None] * N for _ in range(3)]
    ew = [[None] * N for _ in range(3)]  # e_ij . W_ij
    for i in range(3):
        psi: Any = float(VERTEX_ANGLES[i])
        px: Any = rb * np.cos(VERTEX_ANGLES[i])
        py: Any = rb * np.sin(VERTEX_ANGLES[i])
        for j in range(N):
            psi = psi + xi[3 * j + i]
            cc, ss = ad.cos(psi), ad.sin(psi)
            wx, wy = px + d * cc, py + d * ss
            c[i][j], s[i][j] = cc, ss
            ew[i][j] = cc * wx + ss * wy
            px, py = px + L * cc, py + L * ss
    ct, st = ad.cos(th), ad.sin(th)
    if _check_case(case) == CASE_BASE:
        vx = ct * u[0] + st * u[1]
        vy = -st * u[0] + ct * u[1]
        om = u[2]
    else:
        rows = [[-s[i][0], c[i][0], ew[i][0]] for i in range(3)]
        vx, vy, om = _solve3(rows, [-d * u[0], -d * u[1], -d * u[2]])
    out: list[Any] = [None] * (n + 3)
    for i in range(3):
        rates: list[Any] = []
        for j in range(N):
            if case == CASE_ROOT and j == 0:
                r = u[i]
            else:
                acc = -s[i][j] * vx + c[i][j] * vy + om * ew[i][j]
                for m in range(j):
                    acc = acc + L * rates[m] * (c[i][j] * c[i][m] + s[i][j] * s[i][m])
                r = -acc / d
            rates.append(r)
            out[3 * j + i] = r if j == 0 else r - rates[j - 1]
    if case == CASE_BASE:
        out[n], out[n + 1], out[n + 2] = u[0], u[1], u[2]
    else:
        out[n] = ct * vx - st * vy
        out[n + 1] = st * vx + ct * vy
        out[n + 2] = om
    return out


def field_function(geom: Geometry, u: Any, case: int):
    """The vector field xi -> F(xi) u as a function on component lists (for :mod:`trident_cli.model.lie`)."""
    u = [float(x) for x in np.asarray(u, dtype=float).ravel()]
    if len(u) != 3:
        raise ValueError(f"an input has 3 components, got {len(u)}")

    def f(xi: list[Any]) -> list[Any]:
        return xi_dot(geom, xi, u, case)

    return f


def input_fields(geom: Geometry, xi: np.ndarray, case: int) -> np.ndarray:
    """The three input fields at ``xi`` as columns: (3N+3, 3); g1..g3 (Case 1) or h1..h3 (Case 2)."""
    xi = np.asarray(xi, dtype=float)
    _check_case(case)
    if case == CASE_ROOT:
        check_regular(geom, xi[: geom.n_shape])
    cols = [np.array(xi_dot(geom, list(xi), list(np.eye(3)[a]), case), dtype=float) for a in range(3)]
    return np.stack(cols, axis=-1)


def g_fields(geom: Geometry, xi: np.ndarray) -> np.ndarray:
    """g1, g2, g3 of eq. (4) at ``xi`` as columns (3N+3, 3)."""
    return input_fields(geom, xi, CASE_BASE)


def h_fields(geom: Geometry, xi: np.ndarray) -> np.ndarray:
    """h1, h2, h3 of eq. (8) at ``xi`` as columns (3N+3, 3)."""
    return input_fields(geom, xi, CASE_ROOT)


# ---------------------------------------------------------------------------------------------
# The matrices of eq. (1), (5), (6): the "obvious" route, used by the baseline and as a second
# derivation in the tests.


def constraint_matrices(geom: Geometry, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A(phi) (3N, 3) and B(phi) (3N, 3N) of eq. (1): ``A R(theta0)^T wdot = B phidot``.

    Rows are the wheels, ordered as the joints (row 3j+i is the wheel of link (i, j)); columns of B
    are the joints in the same order.
    """
    N, n = geom.N, geom.n_shape
    L, d = geom.link_length, geom.wheel_offset
    pts = body_points(geom, phi)
    psi, W = pts["headings"], pts["wheels"]
    A = np.zeros((n, 3))
    B = np.zeros((n, n))
    for i in range(3):
        for j in range(N):
            row = 3 * j + i
            e = np.array([np.cos(psi[i, j]), np.sin(psi[i, j])])
            nrm = np.array([-e[1], e[0]])
            A[row] = [nrm[0], nrm[1], e @ W[i, j]]
            # psidot_im = sum_{l<=m} phidot_il, so joint l enters rows j >= l
            for l in range(j + 1):
                coeff = d + L * sum(np.cos(psi[i, j] - psi[i, m]) for m in range(l, j))
                B[row, 3 * l + i] = -coeff
    return A, B


def rotation3(theta: float) -> np.ndarray:
    """R_theta0 of eq. (1), the 3x3 homogeneous rotation."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def xi_dot_matrix(geom: Geometry, xi: np.ndarray, u: np.ndarray, case: int) -> np.ndarray:
    """xi_dot by the matrix route of eq. (3) or (7): builds A and B and solves with ``np.linalg.solve``.

    Slow but transparent; the compiled and the component-list routes are tested against it.
    """
    xi = np.asarray(xi, dtype=float)
    u = np.asarray(u, dtype=float)
    n = geom.n_shape
    A, B = constraint_matrices(geom, xi[:n])
    Rt = rotation3(xi[n + 2]).T
    if _check_case(case) == CASE_BASE:
        phidot = np.linalg.solve(B, A @ Rt @ u)
        return np.concatenate([phidot, u])
    B1, B2 = B[:, :3], B[:, 3:]
    M = np.hstack([-B2, A @ Rt])
    z = np.linalg.solve(M, B1 @ u)
    return np.concatenate([u, z[: n - 3], z[n - 3 :]])


# ---------------------------------------------------------------------------------------------
# Case-2 singular postures


def proximal_block(geom: Geometry, phi: np.ndarray) -> np.ndarray:
    """The 3x3 block of the proximal wheels that fixes the Case-2 body twist: rows [n_k, n_k . J W_k]."""
    A, _ = constraint_matrices(geom, phi)
    return A[:3]


def singularity_margin(geom: Geometry, phi: np.ndarray) -> float:
    """Smallest singular value of :func:`proximal_block`: 0 exactly at a Case-2 singular posture.

    ``det[-B2, A R^T] = +-det(proximal block) * (-d)^(3N-3)``, so Case 2 is regular iff this is > 0.
    """
    return float(np.linalg.svd(proximal_block(geom, phi), compute_uv=False)[-1])


@dataclass(frozen=True)
class SingularityReport:
    """Why a posture is (nearly) singular in Case 2."""

    margin: float
    kind: str  #: "parallel" (the three proximal axles are parallel) or "concurrent" (they meet in a point)
    point: tuple[float, float] | None  #: body-frame meeting point for "concurrent"
    message: str


def explain_singularity(geom: Geometry, phi: np.ndarray) -> SingularityReport:
    """Describe how the three proximal wheel axles sit at ``phi``: the geometry behind the margin.

    Each proximal wheel's axle is the line through the wheel along its normal n_i1.  A body twist
    that every proximal wheel allows is a rotation about a point on all three axles (or a
    translation along their common normal), so the block is singular exactly when the axles meet
    in one point or are all parallel.
    """
    phi = np.asarray(phi, dtype=float)
    block = proximal_block(geom, phi)
    _, sv, vt = np.linalg.svd(block)
    margin = float(sv[-1])
    shape = ", ".join(f"{a:.4f}" for a in phi)
    # The twist the proximal wheels resist least is the block's last right singular vector (v, omega):
    # a rotation about the point q = J v / omega, or, when omega vanishes against |v| / size, a
    # translation (the centre at infinity: parallel axles).
    vx, vy, om = vt[-1]
    size = geom.body_radius + geom.N * geom.link_length
    if abs(om) * 1e3 * size <= np.hypot(vx, vy):
        kind, point = "parallel", None
        why = (
            "the three proximal wheel axles are (nearly) parallel, so a translation of the body along the "
            "wheels' common rolling direction is not resisted"
        )
    else:
        q = np.array([-vy, vx]) / om
        kind, point = "concurrent", (float(q[0]), float(q[1]))
        why = (
            f"the three proximal wheel axles (nearly) meet in one point, body frame ({q[0]:.4f}, {q[1]:.4f}), "
            "so a rotation of the body about that point is not resisted"
        )
    message = (
        f"posture phi = [{shape}] is singular for root-joint control (Case 2): {why}; the smallest "
        f"singular value of the proximal-wheel block is {margin:.3e}. Choose root angles that spread "
        "the proximal axles apart."
    )
    return SingularityReport(margin=margin, kind=kind, point=point, message=message)


#: Margins at or below this are singular to rounding (the exact zero computes as ~1e-16).
SINGULAR_EPS = 1e-12


def check_regular(geom: Geometry, phi: np.ndarray, threshold: float = SINGULAR_EPS) -> float:
    """Return the singularity margin, raising :class:`SingularPostureError` when it is <= ``threshold``."""
    margin = singularity_margin(geom, phi)
    if not margin > threshold:
        raise SingularPostureError(explain_singularity(geom, phi).message)
    return margin
