"""The Arrow schema of a sweep's table: its columns, in order, per mode."""

from __future__ import annotations

STATUS_NAMES = ("ok", "singular", "invalid")


def table_schema(swept: list[str], mode: str, metadata: dict | None = None):
    import pyarrow as pa

    f64, i64, s = pa.float64(), pa.int64(), pa.string()
    fields = [pa.field("point", i64, nullable=False)]
    fields += [pa.field(c, f64) for c in swept]
    fields += [
        pa.field("status", s, nullable=False),
        pa.field("message", s, nullable=False),
        pa.field("K1", pa.list_(f64, 3)),
        pa.field("K2", pa.list_(f64, 3)),
    ]
    if mode == "reshape":
        fields += [
            pa.field("shape_change_per_cycle", pa.list_(f64, 6)),
            pa.field("root_class", pa.list_(s, 3)),
            pa.field("root_rotation_number", pa.list_(f64, 3)),
        ]
    else:
        fields += [
            pa.field("margin_min", f64),
            pa.field("displacement_per_cycle", pa.list_(f64, 3)),
            pa.field("speed", f64),
            pa.field("branch_class", pa.list_(s, 3)),
            pa.field("folded", pa.list_(pa.bool_(), 3)),
            pa.field("stable", pa.bool_()),
            pa.field("unfolded_stable", pa.bool_()),
            pa.field("hinge_fixed_point", pa.list_(f64, 3)),
            pa.field("multipliers_abs", pa.list_(f64, 3)),
            pa.field("converge_cycles", i64),
            pa.field("first_order_hinge", pa.list_(f64, 3)),
            pa.field("first_order_rho", f64),
            pa.field("fold_distance", pa.list_(f64, 3)),
            pa.field("fold_distance_min", pa.list_(f64, 3)),
            pa.field("fold_margin", f64),
        ]
    return pa.schema(fields, metadata=metadata)
