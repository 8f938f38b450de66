"""The body twist of Case 2 from the three proximal wheels (eq. (1)), compiled: shared by the general
integrator's kernels and the maps' kernels."""

from numba import njit


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def proximal_twist(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2):
    """(vx, vy, omega, det) from the three proximal wheels of Case 2: rows [n_i, e_i . W_i1] of eq. (1)'s
    block, right-hand side -d u, solved by Cramer's rule (det = 0 is the singular posture).  Real or complex."""
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    vx = (c00 * b0 + (a02 * a21 - a01 * a22) * b1 + (a01 * a12 - a02 * a11) * b2) / det
    vy = (c01 * b0 + (a00 * a22 - a02 * a20) * b1 + (a02 * a10 - a00 * a12) * b2) / det
    om = (c02 * b0 + (a01 * a20 - a00 * a21) * b1 + (a00 * a11 - a01 * a10) * b2) / det
    return vx, vy, om, det
