"""Geometry: placement of joints, links and wheels, checked against closed forms and rigid-body facts
(lengths, relative angles measured back from the points with atan2, rigid motions), not against the
formulas of the module itself."""

from __future__ import annotations

import numpy as np
import pytest

from trident_cli.model import geometry as G
from trident_cli.model.geometry import Geometry


def _angle(v):
    return np.arctan2(v[..., 1], v[..., 0])


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def test_paper_defaults():
    g = G.PAPER_GEOMETRY
    assert (g.body_radius, g.link_length, g.wheel_offset, g.N) == (1.0, 2.0, 1.0, 2)
    assert (g.n_shape, g.n_state, g.ix) == (6, 9, 6)
    assert g.state_labels() == ["phi_11", "phi_21", "phi_31", "phi_12", "phi_22", "phi_32", "x", "y", "theta0"]


@pytest.mark.parametrize("N", [1, 2, 3])
def test_joint_ordering_is_joint_by_joint(N):
    """phi = [phi_11, phi_21, phi_31, phi_12, ...]: entry 3j+i is joint j of branch i (paper's order)."""
    g = Geometry(links_per_branch=N)
    phi = np.arange(3 * N, dtype=float)
    ba = G.branch_angles(g, phi)
    labels = g.state_labels()
    for i in range(3):
        for j in range(N):
            k = g.joint_index(i, j)
            assert ba[i, j] == phi[k]
            assert labels[k] == f"phi_{i + 1}{j + 1}"


def test_straight_posture_closed_form(any_geom):
    """phi = 0: every branch points radially outward from its vertex at -120, 0, +120 degrees."""
    g = any_geom
    pts = G.body_points(g, np.zeros(g.n_shape))
    beta = np.radians([-120.0, 0.0, 120.0])
    radial = np.stack([np.cos(beta), np.sin(beta)], axis=-1)
    np.testing.assert_allclose(pts["vertices"], g.body_radius * radial, atol=1e-15)
    # vertex 2 (index 1) is the front, on the body x-axis
    np.testing.assert_allclose(pts["vertices"][1], [g.body_radius, 0.0], atol=1e-15)
    for j in range(g.N + 1):
        np.testing.assert_allclose(pts["joints"][:, j], (g.body_radius + j * g.link_length) * radial, atol=1e-14)
    for j in range(g.N):
        r = g.body_radius + j * g.link_length + g.wheel_offset
        np.testing.assert_allclose(pts["wheels"][:, j], r * radial, atol=1e-14)
    np.testing.assert_allclose(_wrap(pts["headings"] - beta[:, None]), 0.0, atol=1e-15)


def test_triangle_is_equilateral(any_geom):
    v = G.body_points(any_geom, np.zeros(any_geom.n_shape))["vertices"]
    sides = [np.linalg.norm(v[a] - v[b]) for a, b in ((0, 1), (1, 2), (2, 0))]
    np.testing.assert_allclose(sides, np.sqrt(3.0) * any_geom.body_radius, rtol=1e-14)
    np.testing.assert_allclose(v.mean(axis=0), 0.0, atol=1e-15)  # centre P at the origin


def test_links_wheels_and_angles_at_random_postures(any_geom, rng):
    """Rigid links of length L, wheel at distance d from the proximal joint on the link, link (i,1)'s angle
    to the radial line is phi_i1, link (i,j)'s angle to link (i,j-1) is phi_ij; all measured from the points."""
    g = any_geom
    for _ in range(5):
        phi = rng.uniform(-np.pi, np.pi, g.n_shape)
        pts = G.body_points(g, phi)
        J, W, V = pts["joints"], pts["wheels"], pts["vertices"]
        np.testing.assert_allclose(J[:, 0], V, atol=1e-15)
        seg = np.diff(J, axis=1)  # (3, N, 2)
        np.testing.assert_allclose(np.linalg.norm(seg, axis=-1), g.link_length, rtol=1e-13)
        np.testing.assert_allclose(np.linalg.norm(W - J[:, :-1], axis=-1), g.wheel_offset, rtol=1e-13)
        np.testing.assert_allclose(np.linalg.norm(J[:, 1:] - W, axis=-1), g.link_length - g.wheel_offset, atol=1e-13)
        ang = _angle(seg)
        np.testing.assert_allclose(_wrap(ang - pts["headings"]), 0.0, atol=1e-13)
        ba = G.branch_angles(g, phi)
        np.testing.assert_allclose(_wrap(ang[:, 0] - _angle(V) - ba[:, 0]), 0.0, atol=1e-13)
        if g.N > 1:
            np.testing.assert_allclose(_wrap(np.diff(ang, axis=1) - ba[:, 1:]), 0.0, atol=1e-13)


def test_world_points_is_a_rigid_motion(any_geom, rng):
    """World = R(theta0) body + p: pairwise distances kept, orientation kept, centre at p, headings + theta0."""
    g = any_geom
    xi = rng.uniform(-np.pi, np.pi, g.n_state)
    xi[g.ix : g.ix + 2] = [1.7, -0.4]
    body = G.body_points(g, xi[: g.n_shape])
    world = G.world_points(g, xi)
    np.testing.assert_allclose(world["centre"], [1.7, -0.4])
    b = np.concatenate([body["vertices"], body["joints"].reshape(-1, 2), body["wheels"].reshape(-1, 2)])
    w = np.concatenate([world["vertices"], world["joints"].reshape(-1, 2), world["wheels"].reshape(-1, 2)])
    db = np.linalg.norm(b[:, None] - b[None], axis=-1)
    dw = np.linalg.norm(w[:, None] - w[None], axis=-1)
    np.testing.assert_allclose(dw, db, atol=1e-12)

    # a proper rotation (no mirror): the signed area of the triangle is kept
    def area(v):
        a, b = v[1] - v[0], v[2] - v[0]
        return a[0] * b[1] - a[1] * b[0]

    np.testing.assert_allclose(area(world["vertices"]), area(body["vertices"]), rtol=1e-12)
    # vertex 2 lies at heading theta0 from the centre, at distance body_radius
    d = world["vertices"][1] - world["centre"]
    np.testing.assert_allclose(np.linalg.norm(d), g.body_radius, rtol=1e-13)
    np.testing.assert_allclose(_wrap(_angle(d) - xi[g.ix + 2]), 0.0, atol=1e-13)
    np.testing.assert_allclose(_wrap(world["headings"] - body["headings"] - xi[g.ix + 2]), 0.0, atol=1e-13)


def test_rotation_matrix():
    R = G.rotation(0.3)
    np.testing.assert_allclose(R @ R.T, np.eye(2), atol=1e-15)
    assert np.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R @ [1.0, 0.0], [np.cos(0.3), np.sin(0.3)])  # counter-clockwise


@pytest.mark.parametrize(
    "kwargs",
    [
        {"body_radius": 0.0},
        {"body_radius": -1.0},
        {"link_length": float("nan")},
        {"wheel_offset": float("inf")},
        {"wheel_offset": 2.5},  # d > L
        {"links_per_branch": 0},
        {"links_per_branch": 1.5},
    ],
)
def test_invalid_geometry_is_rejected(kwargs):
    with pytest.raises(ValueError):
        Geometry(**kwargs)


def test_wheel_at_distal_end_allowed():
    g = Geometry(link_length=1.0, wheel_offset=1.0)
    pts = G.body_points(g, np.full(6, 0.4))
    np.testing.assert_allclose(pts["wheels"], pts["joints"][:, 1:], atol=1e-15)
