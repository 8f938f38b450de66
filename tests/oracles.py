"""Second routes that the tests hold trident's answers against (independent of the code they check)."""

from __future__ import annotations

import numpy as np

from trident_cli.model.kinematics import proximal_block


def sampled_loop_margin(geom, xi, gait, samples: int = 721) -> tuple[float, float]:
    """The Case-2 loop margin by brute force: the proximal block's smallest singular value (numpy's SVD) on
    ``samples`` equally spaced times of one cycle, a sign change of its determinant located by bisection
    (margin 0).  (trident's :func:`~trident_cli.maps.joint_maps.loop_min_margin` refines Gauss-Legendre nodes
    with parabolas, from a closed-form singular value.)"""
    phi10 = np.asarray(xi, dtype=float)[:3]
    n = 3 * geom.N  # the shape: the margin depends on the roots alone

    def block(t):
        x = np.zeros(n)
        x[:3] = phi10 + gait.integral(t)
        return proximal_block(geom, x)

    ts = np.linspace(0.0, gait.period, samples)
    blocks = [block(t) for t in ts]
    det = np.array([np.linalg.det(b) for b in blocks])
    cross = np.flatnonzero(det[:-1] * det[1:] <= 0)
    if cross.size:
        a, b, da = ts[cross[0]], ts[cross[0] + 1], det[cross[0]]
        for _ in range(60):
            mid = 0.5 * (a + b)
            dm = float(np.linalg.det(block(mid)))
            a, b, da = (a, mid, da) if da * dm <= 0 else (mid, b, dm)
        return 0.0, float(0.5 * (a + b))
    m = np.array([np.linalg.svd(b, compute_uv=False)[-1] for b in blocks])
    i = int(np.argmin(m))
    return float(m[i]), float(ts[i])
