"""The evaluator: a chunk of points analysed (:func:`trident_cli.maps.joint_maps.analyze_batch`) into its table."""

from __future__ import annotations

from typing import Any

import numpy as np

from trident_cli.model.gait import canonical_K
from trident_cli.sweep.points import Points
from trident_cli.sweep.schema import STATUS_NAMES, table_schema
from trident_cli.sweep.spec import SweepSpec

#: The branch-map classes of trident_cli.maps.joint_maps, by integer code (read from maps when it names them).
DEFAULT_BRANCH_CLASSES = ("hyperbolic", "parabolic", "elliptic", "identity")


def _fixed(values: np.ndarray, width: int, null: np.ndarray, typ):
    import pyarrow as pa

    values = np.asarray(values)
    n = values.shape[0]
    flat = pa.array(values.reshape(n * width), type=typ)
    return pa.FixedSizeListArray.from_arrays(flat, width, mask=pa.array(null, type=pa.bool_()))


def _fixed_finite(values: np.ndarray, width: int, null: np.ndarray):
    """As :func:`_fixed` for floats, with every non-finite entry a null of its own (a branch without an
    attractor next to two with one)."""
    import pyarrow as pa

    flat = np.asarray(values, dtype=float).reshape(-1)
    fin = np.isfinite(flat)
    vals = pa.array(np.where(fin, flat, 0.0), pa.float64(), mask=~fin)
    return pa.FixedSizeListArray.from_arrays(vals, width, mask=pa.array(null, type=pa.bool_()))


def _branch_names() -> dict[int, str]:
    """Integer class code -> name, as :mod:`trident_cli.maps.joint_maps` names them."""
    try:
        from trident_cli.maps import joint_maps as maps

        names = getattr(maps, "CLASS_NAMES", None)
        if names:
            return dict(names)
    except ImportError:  # pragma: no cover
        pass
    return dict(enumerate(DEFAULT_BRANCH_CLASSES))


def _names(codes: np.ndarray, names: dict[int, str]) -> np.ndarray:
    codes = np.asarray(codes, dtype=np.int64)
    out = np.empty(codes.shape, dtype=object)
    out[...] = "unknown"
    for c, n in names.items():
        out[codes == c] = n
    return out


class _Analysed:
    """A :class:`~trident_cli.maps.joint_maps.BatchAnalysis` of the valid points of a chunk, spread over all of its
    P points (``vi``: the indices of the points analysed)."""

    def __init__(self, an: Any, vi: np.ndarray, P: int) -> None:
        self.an, self.vi, self.P = an, vi, P

    def full(self, attr: str, shape: tuple, fill, dtype=float) -> np.ndarray:
        """Attribute ``attr`` of every point (P,) + shape, ``fill`` where a point was not analysed."""
        out = np.full((self.P,) + shape, fill, dtype=dtype)
        # an analysis without the attribute (one made before the fold distances existed) leaves it null
        if self.vi.size and getattr(self.an, attr, None) is not None:
            out[self.vi] = np.asarray(getattr(self.an, attr)).reshape((self.vi.size,) + shape)
        return out


def table_from_analysis(points: Points, an: Any, valid: np.ndarray | None = None, class_names=None):
    """The output rows of a chunk from a :class:`trident_cli.maps.joint_maps.BatchAnalysis` of its valid points.

    ``an``'s arrays have one row per valid point (``valid``: the mask of points analysed, default the
    points with no ``invalid`` message).  Non-finite values and values that are undefined for a point
    (e.g. the hinge fixed point when it is not stable) become nulls.
    """
    import pyarrow as pa

    if valid is None:
        valid = np.array([m is None for m in points.invalid], dtype=bool)
    names = dict(class_names) if class_names is not None else _branch_names()
    got = _Analysed(an, np.flatnonzero(valid), len(points))
    raw = np.full(len(points), 2, dtype=np.int64)
    if got.vi.size:
        raw[got.vi] = np.asarray(an.status, dtype=np.int64)
    # maps' "unresolved" (3): the loop passes so near a singular posture that its maps cannot be resolved; a
    # point of the singular kind, with its own message
    unresolved = raw == 3
    status = np.where(unresolved, 1, np.where((raw >= 0) & (raw < 3), raw, 2))
    cols: dict[str, Any] = {"point": pa.array(points.index, pa.int64())}
    for c, v in points.columns.items():
        cols[c] = pa.array(v, pa.float64())
    cols["status"] = pa.array(np.array(STATUS_NAMES, dtype=object)[status], pa.string())
    K_null = ~np.all(np.isfinite(points.K1), axis=1) | ~np.all(np.isfinite(points.K2), axis=1)
    cols["K1"] = _fixed(points.K1, 3, K_null, pa.float64())
    cols["K2"] = _fixed(points.K2, 3, K_null, pa.float64())
    if points.case == 1:
        cols.update(_reshape_columns(points, got, raw == 0, status, names))
    else:
        cols.update(_translate_columns(points, got, raw == 0, status, unresolved, names))
    schema = table_schema(list(points.columns), "reshape" if points.case == 1 else "translate")
    return pa.table([cols[f.name] for f in schema], schema=schema)


def _reshape_columns(points: Points, got: _Analysed, ok: np.ndarray, status: np.ndarray, names: dict) -> dict:
    """The Case-1 columns: the shape change per cycle and the roots' classes and rotation numbers."""
    import pyarrow as pa

    sc = got.full("shape_change_per_cycle", (6,), np.nan)
    rc = got.full("root_class", (3,), -1, np.int64)
    rn = got.full("root_rotation_number", (3,), np.nan)
    messages = [""] * len(points)
    for i in np.flatnonzero(status != 0):
        messages[i] = _message(points, i, int(status[i]), None)
    return {
        "message": pa.array(messages, pa.string()),
        "shape_change_per_cycle": _fixed(sc, 6, ~ok | ~np.all(np.isfinite(sc), axis=1), pa.float64()),
        "root_class": _fixed(_names(rc, names), 3, ~ok, pa.string()),
        "root_rotation_number": _fixed(rn, 3, ~ok | ~np.all(np.isfinite(rn), axis=1), pa.float64()),
    }


def _translate_columns(
    points: Points, got: _Analysed, ok: np.ndarray, status: np.ndarray, unresolved: np.ndarray, names: dict
) -> dict:
    """The Case-2 columns: the margin, the displacement and speed, the branches, the hinge cycle and the fold."""
    import pyarrow as pa

    margin = got.full("margin_min", (), np.nan)
    messages = [""] * len(points)
    for i in np.flatnonzero(status != 0):
        messages[i] = _message(points, i, int(status[i]), margin[i])
    for i in np.flatnonzero(unresolved):
        messages[i] = (
            f"the root-joint loop passes so near a singular posture (margin {margin[i]:.3e}) that its "
            "one-cycle maps cannot be resolved to 1e-9 within 256 steps: counted as singular"
        )
    margin_null = ~np.isfinite(margin) | (status == 2)
    disp = got.full("displacement_per_cycle", (3,), np.nan)
    disp_null = ~ok | ~np.all(np.isfinite(disp), axis=1)
    T = 2.0 * np.pi / points.omega
    speed = np.hypot(disp[:, 0], disp[:, 1]) / T
    fm = got.full("fold_margin", (), np.nan)
    return {
        "message": pa.array(messages, pa.string()),
        "margin_min": pa.array(np.where(margin_null, 0.0, margin), pa.float64(), mask=margin_null),
        "displacement_per_cycle": _fixed(disp, 3, disp_null, pa.float64()),
        "speed": pa.array(np.where(disp_null, 0.0, speed), pa.float64(), mask=disp_null),
        "branch_class": _fixed(_names(got.full("branch_class", (3,), -1, np.int64), names), 3, ~ok, pa.string()),
        "folded": _fixed(got.full("folded", (3,), False, bool), 3, ~ok, pa.bool_()),
        **_cycle_columns(got, ok),
        # the fold (per branch, null for a branch without an attractor) and the margin it was judged by
        "fold_distance": _fixed_finite(got.full("fold_distance", (3,), np.nan), 3, ~ok),
        "fold_distance_min": _fixed_finite(got.full("fold_distance_min", (3,), np.nan), 3, ~ok),
        "fold_margin": pa.array(np.where(np.isfinite(fm), fm, 0.0), pa.float64(), mask=~np.isfinite(fm)),
    }


def _cycle_columns(got: _Analysed, ok: np.ndarray) -> dict:
    """Stability, the hinges' attracting cycle (fixed point, multipliers, cycles to converge; null unless stable)
    and its first-order prediction."""
    import pyarrow as pa

    stable = got.full("stable", (), False, bool) & ok
    ustable = got.full("unfolded_stable", (), False, bool) & stable
    hfp = got.full("hinge_fixed_point", (3,), np.nan)
    mult = got.full("multipliers_abs", (3,), np.nan)
    conv = got.full("converge_cycles", (), np.nan)
    foh = got.full("first_order_hinge", (3,), np.nan)
    forho = got.full("first_order_rho", (), np.nan)
    orbit_null = ~stable | ~np.all(np.isfinite(hfp), axis=1)
    conv_null = ~stable | ~np.isfinite(conv) | (conv < 0)
    fo_null = ~ok | ~np.all(np.isfinite(foh), axis=1) | ~np.isfinite(forho)
    return {
        "stable": pa.array(stable, pa.bool_(), mask=~ok),
        "unfolded_stable": pa.array(ustable, pa.bool_(), mask=~ok),
        "hinge_fixed_point": _fixed(hfp, 3, orbit_null, pa.float64()),
        "multipliers_abs": _fixed(mult, 3, orbit_null | ~np.all(np.isfinite(mult), axis=1), pa.float64()),
        "converge_cycles": pa.array(
            np.where(conv_null, 0, np.nan_to_num(conv)).astype(np.int64), pa.int64(), mask=conv_null
        ),
        "first_order_hinge": _fixed(foh, 3, fo_null, pa.float64()),
        "first_order_rho": pa.array(np.where(fo_null, 0.0, forho), pa.float64(), mask=fo_null),
    }


def _message(points: Points, i: int, status: int, margin: float | None) -> str:
    if points.invalid[i] is not None:
        return str(points.invalid[i])
    if status == 0:
        return ""
    if status == 1:
        m = "" if margin is None or not np.isfinite(margin) else f" (margin {margin:.3e}"
        m += f" <= threshold {points.threshold[i]:g})" if m else ""
        return "the root-joint loop reaches a singular posture" + m
    return (
        "invalid input for the analysis (non-finite or non-positive dimensions, frequency or amplitude, or a "
        "non-finite result)"
    )


def evaluate_chunk(points: Points):
    """The table of one chunk of points: :func:`trident_cli.maps.joint_maps.analyze_batch` on the valid points."""
    from trident_cli.maps import joint_maps as maps

    valid = np.array([m is None for m in points.invalid], dtype=bool)
    an = None
    if valid.any():
        v = valid
        # one threshold per call: the points of a chunk almost always share it
        thresholds = np.unique(points.threshold[v])
        if thresholds.size == 1:
            an = maps.analyze_batch(
                points.body_radius[v],
                points.link_length[v],
                points.wheel_offset[v],
                points.xi0[v],
                points.K1[v],
                points.K2[v],
                points.epsilon[v],
                points.omega[v],
                case=points.case,
                threshold=float(thresholds[0]),
                link_width=None if points.link_width is None else points.link_width[v],
            )
        else:
            an = _analyze_by_threshold(maps, points, v, thresholds)
    return table_from_analysis(points, an, valid)


def _analyze_by_threshold(maps, points: Points, v: np.ndarray, thresholds: np.ndarray):
    """analyze_batch per distinct singularity threshold, reassembled in point order."""
    from types import SimpleNamespace

    vi = np.flatnonzero(v)
    parts = {}
    for t in thresholds:
        sel = vi[points.threshold[vi] == t]
        parts[float(t)] = (
            sel,
            maps.analyze_batch(
                points.body_radius[sel],
                points.link_length[sel],
                points.wheel_offset[sel],
                points.xi0[sel],
                points.K1[sel],
                points.K2[sel],
                points.epsilon[sel],
                points.omega[sel],
                case=points.case,
                threshold=float(t),
                link_width=None if points.link_width is None else points.link_width[sel],
            ),
        )
    pos = {int(p): k for k, p in enumerate(vi)}
    first = next(iter(parts.values()))[1]
    attrs = (
        [a for a in vars(first) if isinstance(getattr(first, a), np.ndarray)]
        if hasattr(first, "__dict__")
        else [a for a in first.__dataclass_fields__]
    )
    out = {}
    for a in attrs:
        ref = np.asarray(getattr(first, a))
        arr = np.empty((vi.size,) + ref.shape[1:], dtype=ref.dtype)
        for sel, an in parts.values():
            arr[[pos[int(p)] for p in sel]] = np.asarray(getattr(an, a))
        out[a] = arr
    return SimpleNamespace(**out)


def warm_worker(spec: SweepSpec | None = None) -> None:
    """Load what the chunks need on a worker: the compiled analysis kernels (from numba's disk cache,
    compiling them if it is stale), pyarrow and the scenario models, by evaluating one point of ``spec``
    (default: the paper's gait).  Run on every worker at once before the chunks, so that ``compute_s``
    measures the analysis, not the workers' start."""
    if spec is not None and spec.n_points:
        evaluate_chunk(spec.points(0, 1))
        return
    from trident_cli.maps import joint_maps as maps

    K1, K2 = canonical_K(np.array([[0.3381, -0.3381, 0.0]]))
    xi0 = np.array([[np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    maps.analyze_batch(np.ones(1), np.full(1, 2.0), np.ones(1), xi0, K1, K2, np.full(1, 0.1), np.ones(1))
