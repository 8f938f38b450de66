"""The naive baseline shared by the benchmarks (not a benchmark itself; imported by the bench scripts).

Workload: the paper's translation gait (Sec. IV-B), Case 2 (u = root joint rates),
K1 = [0, -0.69, 0], K2 = [0.49, 0, 0.49], epsilon = 0.2, omega = 1, from
xi0 = [pi/2, 0, -pi/2, 0, 0, 0, 0, 0, 0], u(t) = eps omega (-K1 sin(omega t) + K2 cos(omega t)).

Baseline: ``solve_ivp(DOP853, rtol=1e-9, atol=1e-11)`` on the matrix form of eq. (7), written the
obvious way (build A, B with ``constraint_matrices``, solve the 6x6 system with ``np.linalg.solve``
at every call).  Only the light modules are imported here: numpy and trident_cli's geometry and
kinematics; ``scipy.integrate`` is imported at the first integration.
"""

from __future__ import annotations

import numpy as np

from trident_cli.model.geometry import Geometry
from trident_cli.model.kinematics import constraint_matrices

GEOM = Geometry()
K1 = np.array([0.0, -0.69, 0.0])
K2 = np.array([0.49, 0.0, 0.49])
EPS, OMEGA = 0.2, 1.0
T = 2.0 * np.pi / OMEGA
XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])

BASELINE_TOL = dict(rtol=1e-9, atol=1e-11)
REFERENCE_TOL = dict(rtol=1e-12, atol=1e-14)


# Eq. (7) by the matrix route, A(phi) R(theta0)^T wdot = B(phi) phidot.


def u_of_t(t: float) -> np.ndarray:
    return EPS * OMEGA * (-K1 * np.sin(OMEGA * t) + K2 * np.cos(OMEGA * t))


def rhs_matrix(t: float, xi: np.ndarray) -> np.ndarray:
    """Case 2: u = phidot_.1 known; unknowns z = [phidot_.2, wdot] from [-B2, A R^T] z = B1 u."""
    u = u_of_t(t)
    A, B = constraint_matrices(GEOM, xi[:6])
    c, s = np.cos(xi[8]), np.sin(xi[8])
    Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # R(theta0)^T
    M = np.hstack([-B[:, 3:], A @ Rt])
    z = np.linalg.solve(M, B[:, :3] @ u)
    return np.concatenate([u, z])


def solve_matrix(xi0: np.ndarray, t0: float, cycles: int, tol: dict) -> tuple[np.ndarray, int]:
    """Integrate the matrix form over ``cycles`` cycles from t0; returns (final state, nfev)."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(rhs_matrix, (t0, t0 + cycles * T), xi0, method="DOP853", **tol)
    if sol.status != 0:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return sol.y[:, -1].copy(), int(sol.nfev)
