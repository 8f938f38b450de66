"""Compiled kernels of the maps: many Case-2 analyses at once, in parallel chunks (numba ``prange``), each
point's row of :data:`trident_cli.maps._layout.BATCH` written by name.  Nothing here is public API.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from trident_cli.maps._case2 import case2_point_work, point_buffers
from trident_cli.maps._classify import wrap
from trident_cli.maps._first_order import first_order_pick
from trident_cli.maps._fold import fold_min_along, fold_propagators
from trident_cli.maps._layout import (
    B_BRANCH_CLASS,
    B_CONVERGE_CYCLES,
    B_DISPLACEMENT_PER_CYCLE,
    B_ERROR_ESTIMATE,
    B_FIRST_ORDER_HINGE,
    B_FIRST_ORDER_RHO,
    B_FOLD_DISTANCE,
    B_FOLD_DISTANCE_MIN,
    B_FOLDED,
    B_HINGE_FIXED_POINT,
    B_MARGIN_MIN,
    B_MULTIPLIERS_ABS,
    B_STABLE,
    B_STATUS,
    B_STEPS_PER_CYCLE,
    B_UNFOLDED_STABLE,
    CLASS_HYPERBOLIC,
    CLASS_NONE,
    CLASS_PARABOLIC,
    N_OUT,
    O_ABC,
    O_CLS,
    O_FP,
    O_MULT,
    O_POSE,
    O_SCAL,
    P_EPS,
    P_H0,
    P_K1,
    P_K2,
    P_TH0,
    SCAL_ERR,
    SCAL_MARGIN,
    SCAL_STATUS,
    SCAL_STEPS,
    ST_INVALID,
    ST_OK,
)


@njit(cache=True, error_model="numpy")
def _status_row(par, out, row):
    """Status (ok turns invalid when the pose step is not finite), margin, steps, error estimate and the
    world displacement R(theta0) g of one point; returns the status."""
    st = int(out[O_SCAL + SCAL_STATUS])
    pose = out[O_POSE : O_POSE + 3]
    if st == ST_OK and not (np.isfinite(pose[0]) and np.isfinite(pose[1]) and np.isfinite(pose[2])):
        st = ST_INVALID
    row[B_STATUS] = st
    row[B_MARGIN_MIN] = out[O_SCAL + SCAL_MARGIN]
    row[B_STEPS_PER_CYCLE] = out[O_SCAL + SCAL_STEPS] if st == ST_OK else 0
    row[B_ERROR_ESTIMATE] = out[O_SCAL + SCAL_ERR]
    c0 = np.cos(par[P_TH0])
    s0 = np.sin(par[P_TH0])
    row[B_DISPLACEMENT_PER_CYCLE] = c0 * pose[0] - s0 * pose[1]
    row[B_DISPLACEMENT_PER_CYCLE + 1] = s0 * pose[0] + c0 * pose[1]
    row[B_DISPLACEMENT_PER_CYCLE + 2] = pose[2]
    return st


@njit(cache=True, error_model="numpy")
def _branch_rows(st, out, Yf, fold_margin, row):
    """Per branch: class, fold distances (at t = kT and least along the attracting orbit), folded, |mu| at
    the attractor.  Returns (every branch hyperbolic, any attractor folded, the largest |mu|)."""
    all_h = st == ST_OK
    any_f = False
    mmax = 0.0
    for i in range(3):
        cls = out[O_CLS + i]
        row[B_BRANCH_CLASS + i] = cls if st == ST_OK else CLASS_NONE
        hyp = st == ST_OK and cls == CLASS_HYPERBOLIC
        all_h = all_h and hyp
        row[B_FOLD_DISTANCE + i] = np.nan
        row[B_FOLD_DISTANCE_MIN + i] = np.nan
        att = out[O_FP + 2 * i]
        mu = out[O_MULT + 2 * i]
        if hyp:
            row[B_FOLD_DISTANCE + i] = np.pi - abs(wrap(att))
            row[B_FOLD_DISTANCE_MIN + i] = fold_min_along(Yf, i, att)
        f = hyp and row[B_FOLD_DISTANCE_MIN + i] <= fold_margin
        row[B_FOLDED + i] = f
        any_f = any_f or f
        if hyp:
            row[B_MULTIPLIERS_ABS + i] = abs(mu)
            mmax = max(mmax, abs(mu))
        elif st == ST_OK and cls == CLASS_PARABOLIC:
            row[B_MULTIPLIERS_ABS + i] = 1.0
        else:
            row[B_MULTIPLIERS_ABS + i] = np.nan
    return all_h, any_f, mmax


@njit(cache=True, error_model="numpy")
def _orbit_rows(st, par, out, all_h, any_f, mmax, conv_factor, row):
    """Stability, the attracting orbit, the cycles to converge by ``conv_factor`` and the first-order
    equilibrium nearest the attractor (nearest the start's hinges when there is none)."""
    row[B_STABLE] = all_h
    row[B_UNFOLDED_STABLE] = all_h and not any_f
    near = np.empty(3)
    for i in range(3):
        row[B_HINGE_FIXED_POINT + i] = out[O_FP + 2 * i] if all_h else np.nan
        near[i] = out[O_FP + 2 * i] if all_h else par[P_H0 + i]
    if all_h and mmax < 1.0 and mmax > 0.0:
        row[B_CONVERGE_CYCLES] = int(np.ceil(np.log(conv_factor) / np.log(mmax)))
    else:
        row[B_CONVERGE_CYCLES] = -1
    fo_hinge = row[B_FIRST_ORDER_HINGE : B_FIRST_ORDER_HINGE + 3]
    if st == ST_OK:
        abc = out[O_ABC : O_ABC + 9].reshape((3, 3))
        K1 = par[P_K1 : P_K1 + 3]
        K2 = par[P_K2 : P_K2 + 3]
        row[B_FIRST_ORDER_RHO] = first_order_pick(abc, par[P_EPS], K1, K2, near, fo_hinge)
    else:
        row[B_FIRST_ORDER_RHO] = np.nan
        for i in range(3):
            fo_hinge[i] = np.nan


@njit(cache=True, error_model="numpy", parallel=True)
def case2_batch(par, fold_margin, conv_factor, res, chunks):
    """Many Case-2 analyses: gait ``par[p]`` (:data:`RUN_PAR`) into ``res[p]`` (:data:`BATCH`), in ``chunks``
    parallel chunks with their own scratch.  A hinge is folded when its attracting orbit comes within
    ``fold_margin[p]`` of +-pi along the cycle."""
    P = par.shape[0]
    for ch in prange(chunks):
        lo = (P * ch) // chunks
        hi = (P * (ch + 1)) // chunks
        work, nodes, pwork = point_buffers()
        out = np.empty(N_OUT)
        for p in range(lo, hi):
            case2_point_work(par[p], out, work, nodes, pwork)
            st = _status_row(par[p], out, res[p])
            any_h = False
            for i in range(3):
                any_h = any_h or (st == ST_OK and out[O_CLS + i] == CLASS_HYPERBOLIC)
            Yf = work[0][:1]
            if any_h:
                Yf = fold_propagators(par[p], int(out[O_SCAL + SCAL_STEPS]), work, nodes, pwork)
            all_h, any_f, mmax = _branch_rows(st, out, Yf, fold_margin[p], res[p])
            _orbit_rows(st, par[p], out, all_h, any_f, mmax, conv_factor, res[p])
