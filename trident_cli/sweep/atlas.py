"""The atlas of a finished sweep: its summary per group of swept values, and its recording (the Rerun code is
in :mod:`trident_cli.viz.atlas`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from trident_cli.app.scenario import ScenarioError
from trident_cli.sweep.spec import PAPER_KAPPA, SweepSpec, spec_info


def _list_col(table, name: str, width: int) -> np.ndarray:
    """A fixed-size list column as a (P, width) float array, NaN for nulls."""
    col = table.column(name).combine_chunks()
    out = np.full((len(col), width), np.nan)
    valid = ~np.asarray(col.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    if valid.any():
        vals = np.asarray(col.flatten().to_numpy(zero_copy_only=False), dtype=float).reshape(-1, width)
        out[valid] = vals
    return out


def _col(table, name: str, fill=np.nan) -> np.ndarray:
    col = table.column(name).combine_chunks()
    if col.null_count:
        col = col.fill_null(fill)
    return np.asarray(col.to_numpy(zero_copy_only=False))


def atlas_summary(table, info: dict) -> dict:
    """The atlas' answers, per group of the non-kappa swept values (e.g. per epsilon): how many points have an
    unfolded stable cycle, the fastest such gait, and the point nearest the paper's kappa direction."""
    names = table.column_names
    kcols = ["gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"]
    has_k = all(c in names for c in kcols)
    others = [c for c in info["swept_columns"] if c not in kcols]
    status = _col(table, "status", "")
    uniq, inv = _group_keys(table, others)
    cols = _translate_columns(table) if info["mode"] != "reshape" else None
    if cols is not None:
        cols["point"], cols["status"] = _col(table, "point"), status
        cols["kappa"] = np.stack([_col(table, c) for c in kcols], axis=1) if has_k else None
    paper = np.array(info.get("paper_kappa") or PAPER_KAPPA, dtype=float)
    groups = []
    for g, vals in enumerate(uniq):
        sel = np.flatnonzero(inv == g)
        G = {
            "label": ", ".join(f"{c} = {v:g}" for c, v in zip(others, vals)) if len(vals) else "all points",
            "values": dict(zip(others, map(float, vals))) if len(vals) else {},
            "points": int(sel.size),
            "ok": int(np.sum(status[sel] == "ok")),
            "singular": int(np.sum(status[sel] == "singular")),
            "invalid": int(np.sum(status[sel] == "invalid")),
        }
        if cols is not None:
            G.update(_stability_of_group(cols, sel, paper))
        groups.append(G)
    return {"groups": groups, "group_columns": others, "kappa": has_k}


def _group_keys(table, others: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The distinct values of the non-kappa swept columns (one group each) and each point's group; a single
    group of all points when there are none or more than 8."""
    P = table.num_rows
    if P and others:
        keys = np.stack([_col(table, c) for c in others], axis=1)
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        if len(uniq) <= 8:
            return uniq, inv
    return np.zeros((1, 0)), np.zeros(P, dtype=int)


def _translate_columns(table) -> dict[str, np.ndarray]:
    """The Case-2 columns the summary reads, as arrays (NaN or False for nulls)."""
    P = table.num_rows
    return {
        "stable": _col(table, "stable", False).astype(bool),
        "unfolded_stable": _col(table, "unfolded_stable", False).astype(bool),
        "fold_margin": _col(table, "fold_margin") if "fold_margin" in table.column_names else np.full(P, np.nan),
        "speed": _col(table, "speed"),
        "multipliers_abs": _list_col(table, "multipliers_abs", 3),
        "displacement_per_cycle": _list_col(table, "displacement_per_cycle", 3),
        "K1": _list_col(table, "K1", 3),
        "K2": _list_col(table, "K2", 3),
    }


def _stability_of_group(c: dict[str, np.ndarray], sel: np.ndarray, paper: np.ndarray) -> dict:
    """A group's stable and unfolded stable points, its fastest unfolded stable gait, and its point nearest the
    paper's kappa direction (with the fastest gait's angle to it and speed over it)."""
    G: dict[str, Any] = {"stable": int(c["stable"][sel].sum()), "unfolded_stable": int(c["unfolded_stable"][sel].sum())}
    # stable, but some hinge's attracting orbit comes within the fold margin of +-pi
    G["folded"] = G["stable"] - G["unfolded_stable"]
    fm = c["fold_margin"][sel][np.isfinite(c["fold_margin"][sel])]
    G["fold_margin"] = [float(fm.min()), float(fm.max())] if fm.size else None
    G["fraction_unfolded_stable"] = G["unfolded_stable"] / max(1, sel.size)
    us = sel[c["unfolded_stable"][sel]]
    if us.size:
        G["fastest"] = _point_summary(c, int(us[np.argmax(c["speed"][us])]))
    kap = c["kappa"]
    if kap is not None and np.linalg.norm(paper) > 0:
        G["nearest_paper"] = _nearest_paper(c, sel, paper)
        if "fastest" in G and G["fastest"]["kappa"] is not None:
            f = np.array(G["fastest"]["kappa"])
            G["fastest"]["angle_to_paper_deg"] = float(
                np.degrees(np.arccos(np.clip(f @ paper / (np.linalg.norm(f) * np.linalg.norm(paper)), -1, 1)))
            )
            if G["nearest_paper"]["speed"] > 0:
                G["fastest"]["speed_over_paper"] = G["fastest"]["speed"] / G["nearest_paper"]["speed"]
    return G


def _point_summary(c: dict[str, np.ndarray], best: int) -> dict:
    """What the atlas says of its fastest gait."""
    return {
        "point": int(c["point"][best]),
        "speed": float(c["speed"][best]),
        "displacement_per_cycle": c["displacement_per_cycle"][best].tolist(),
        "K1": c["K1"][best].tolist(),
        "K2": c["K2"][best].tolist(),
        "max_multiplier": float(np.nanmax(c["multipliers_abs"][best])),
        "kappa": None if c["kappa"] is None else c["kappa"][best].tolist(),
    }


def _nearest_paper(c: dict[str, np.ndarray], sel: np.ndarray, paper: np.ndarray) -> dict:
    """The point of the group whose kappa direction is nearest the paper's, and what it does."""
    kap = c["kappa"]
    u = kap[sel] / np.linalg.norm(kap[sel], axis=1, keepdims=True)
    cosang = u @ (paper / np.linalg.norm(paper))
    near = int(sel[np.nanargmax(cosang)])
    stable = bool(c["stable"][near])
    return {
        "point": int(c["point"][near]),
        "angle_deg": float(np.degrees(np.arccos(np.clip(np.nanmax(cosang), -1, 1)))),
        "status": str(c["status"][near]),
        "stable": stable,
        "unfolded_stable": bool(c["unfolded_stable"][near]),
        "speed": float(c["speed"][near]),
        "max_multiplier": float(np.nanmax(c["multipliers_abs"][near])) if stable else None,
        "displacement_per_cycle": c["displacement_per_cycle"][near].tolist(),
    }


def atlas_groups(spec: SweepSpec) -> list[dict]:
    """The groups of the atlas before any point is computed: those :func:`atlas_summary` finds in the finished
    table (labels and values), for a product sweep; "all points" when they cannot be known in advance (a
    random sweep of more than 8 points)."""
    kcols = {"gait.kappa.k12", "gait.kappa.k23", "gait.kappa.k31"}
    single = [{"label": "all points", "values": {}}]
    if spec.axes:
        cols, blocks = [], []
        for a in spec.axes:
            keep = [j for j, c in enumerate(a.param.columns) if c not in kcols]
            if keep:
                cols += [a.param.columns[j] for j in keep]
                blocks.append(np.unique(np.asarray(a.values, dtype=float)[:, keep], axis=0))
        if not cols:
            return single
        if math.prod(len(b) for b in blocks) > 8:
            return single
        import itertools

        combos = np.array([np.concatenate(rows) for rows in itertools.product(*blocks)])
    else:
        cols = [c for r in spec.random for c in r.param.columns if c not in kcols]
        if not cols or spec.n_points > 8:
            return single
        vals = dict(zip(spec.swept_columns, np.concatenate(spec.swept_values(0, spec.n_points), axis=1).T))
        combos = np.unique(np.stack([vals[c] for c in cols], axis=1), axis=0)
        if len(combos) > 8:
            return single
    return [
        {"label": ", ".join(f"{c} = {v:g}" for c, v in zip(cols, row)), "values": dict(zip(cols, map(float, row)))}
        for row in combos
    ]


def atlas_inputs(spec: SweepSpec, out: Path) -> tuple[Any, dict]:
    """The finished table ``out`` and the atlas' ``info`` (:func:`spec_info` with its :func:`atlas_summary`)."""
    import pyarrow.parquet as pq

    table = pq.read_table(out)
    info = spec_info(spec)
    info["summary"] = atlas_summary(table, info)
    return table, info


def _atlas_after_table(spec: SweepSpec, out: Path) -> str:
    """The atlas recording of a table already in place: one that cannot be written (a full disk, a directory in
    the way) is bad output (exit 2) whose message says that the complete table is kept."""
    try:
        return str(write_atlas(spec, out))
    except (OSError, RuntimeError) as e:
        raise ScenarioError(
            f"the table {out} is complete and kept, but its atlas recording could not be written "
            f"({e}). Free some space or remove what is in the way, then run again with --resume "
            "(it computes nothing and writes the atlas), or pass --no-record."
        ) from None


def write_atlas(spec: SweepSpec, out: Path) -> Path:
    """Write the atlas recording next to the table (``<out>.rrd``) and return its path."""
    from trident_cli.viz.atlas import write_atlas_recording

    table, info = atlas_inputs(spec, out)
    return write_atlas_recording(out.with_suffix(".rrd"), table, info)
