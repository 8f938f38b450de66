"""Compiled kernels of the maps: the fold, how close a hinge orbit comes to +-pi along the cycle (the numba
twins of :func:`trident_cli.maps._numpy.fold_distance_along` and ``fold_min_periodic``, public through
:mod:`trident_cli.maps.joint_maps`, where the formulas are documented).  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trident_cli.maps._case2 import case2_integrate_cs
from trident_cli.maps._classify import wrap
from trident_cli.maps._layout import FOLD_RUNG, FOLD_STEPS, P_OM, PHASES


@njit(cache=True, error_model="numpy")
def fold_offset(y0, y1):
    """Signed angle phi - pi (wrapped) of the hinge vector (y0, y1), phi = 2 atan2(y0, y1): formed as
    2 atan2(-y1, y0), accurate near the fold (y1 -> 0) where phi - pi would cancel."""
    return wrap(2.0 * np.arctan2(-y1, y0))


@njit(cache=True, error_model="numpy")
def fold_min_periodic(s):
    """The least |s(t)| over one period from the signed fold offsets ``s`` (n,) at n equally spaced
    times (a periodic sample: s[n] = s[0]).  0 when s changes sign between samples (the orbit passes
    through the fold); otherwise the smallest sample, refined by the vertex of the parabola through a
    sample at a discrete minimum and its two neighbours.  Jumps of at least pi (the wrap at phi = 0,
    the far side from the fold) are neither crossings nor smooth."""
    n = s.shape[0]
    best = np.inf
    for k in range(n):
        a = s[k - 1] if k > 0 else s[n - 1]
        c = s[k]
        e = s[k + 1] if k + 1 < n else s[0]
        if c * e <= 0.0 and abs(c - e) < np.pi:
            return 0.0
        ac = abs(c)
        best = min(best, ac)
        if ac <= abs(a) and ac <= abs(e) and abs(a - c) < np.pi and abs(e - c) < np.pi:
            curv = a - 2.0 * c + e
            if curv * c > 0.0:
                sv = c - (e - a) * (e - a) / (8.0 * curv)
                if sv * c <= 0.0:
                    return 0.0
                best = min(best, abs(sv))
    return best


@njit(cache=True, error_model="numpy")
def fold_propagators(par, nb, work, nodes, pwork):
    """The step-end matrices the fold samples of gait ``par`` are taken from: the accepted run's
    (work[0][:nb+1]) when it has at least FOLD_STEPS steps, else one run of FOLD_STEPS steps into work[1]
    (free once :func:`trident_cli.maps._case2.case2_point_work` has returned)."""
    if nb >= FOLD_STEPS:
        return work[0][: nb + 1]
    h = 2.0 * np.pi / par[P_OM] / FOLD_STEPS
    case2_integrate_cs(par, FOLD_STEPS, h, PHASES[FOLD_RUNG], work[1], pwork[1], nodes, False)
    return work[1][: FOLD_STEPS + 1]


@njit(cache=True, error_model="numpy")
def fold_min_along(Ys, b, phi):
    """The least fold distance along the cycle of branch ``b``'s hinge orbit through ``phi`` at t = 0:
    the step-end matrices ``Ys`` (n+1, 3, 2, 2) (Ys[0] = I) applied to the vector (sin phi/2, cos phi/2)."""
    n = Ys.shape[0] - 1
    v0 = np.sin(0.5 * phi)
    v1 = np.cos(0.5 * phi)
    s = np.empty(n)
    for k in range(n):
        s[k] = fold_offset(Ys[k, b, 0, 0] * v0 + Ys[k, b, 0, 1] * v1, Ys[k, b, 1, 0] * v0 + Ys[k, b, 1, 1] * v1)
    return fold_min_periodic(s)
