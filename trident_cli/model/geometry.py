"""Robot dimensions and the placement of joints, links and wheels (pure functions on arrays).

Conventions (see docs/theory.md):

* The body is an equilateral triangle with centre P and circumradius ``body_radius``.
  Vertex ``i`` (i = 0, 1, 2 for the paper's branches 1, 2, 3) sits at body-frame angle
  ``beta_i`` = -120 deg, 0 deg, +120 deg; vertex 2 (index 1) is the front, on the body x-axis.
* Branch ``i`` has ``N = links_per_branch`` links of length ``link_length``; link (i, j)
  carries one passive wheel at ``wheel_offset`` from its proximal joint.  ``link_width`` (links and
  wheels alike) sets the fold margin, the hinge angle at which a branch folds shut
  (:func:`collision_angle`).
* Angles are counter-clockwise positive.  ``phi_i1 = 0`` points link (i, 1) radially
  outward; ``phi_ij`` (j >= 2) is link (i, j)'s angle relative to link (i, j-1).
* The shape vector is ordered joint by joint, as the paper orders it:
  ``phi = [phi_11, phi_21, phi_31, phi_12, phi_22, phi_32, ...]``, i.e. ``phi[3*j + i]``
  is joint j of branch i (0-based).  The state is ``xi = [phi (3N), x, y, theta0]``.

The body-frame absolute heading of link (i, j) is
``psi_ij = beta_i + phi_i1 + ... + phi_ij``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Width of a link and of its wheel when none is given, as a fraction of the link length: 0.2 on the
#: paper's robot (L = 2), whose fold margin is then asin(0.2 / 1) = 0.2014 rad (11.5 deg).
DEFAULT_WIDTH_FRACTION = 0.1

#: Body-frame angles of the three vertices (branch 1, 2, 3), radians.
VERTEX_ANGLES = np.array([-2.0 * np.pi / 3.0, 0.0, 2.0 * np.pi / 3.0])


@dataclass(frozen=True)
class Geometry:
    """Dimensions of a trident snake robot (lengths in the paper's unit, the body radius).

    The defaults are the paper's double-linked robot: body radius 1, links of length 2,
    wheels at the middle of each link, two links per branch.
    """

    body_radius: float = 1.0
    link_length: float = 2.0
    wheel_offset: float = 1.0
    links_per_branch: int = 2
    link_width: float | None = None  #: width of a link and its wheel; None: DEFAULT_WIDTH_FRACTION * link_length

    def __post_init__(self) -> None:
        for name in ("body_radius", "link_length", "wheel_offset"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if self.wheel_offset > self.link_length:
            raise ValueError(f"wheel_offset ({self.wheel_offset}) must not exceed link_length ({self.link_length})")
        if int(self.links_per_branch) != self.links_per_branch or self.links_per_branch < 1:
            raise ValueError(f"links_per_branch must be a whole number >= 1, got {self.links_per_branch!r}")
        w = self.link_width
        if w is not None and not (np.isfinite(w) and 0.0 <= w <= self.link_length):
            raise ValueError(f"link_width must be within [0, link_length = {self.link_length}], got {w!r}")

    @property
    def width(self) -> float:
        """The link (and wheel) width in effect: ``link_width``, or a tenth of the link length."""
        return float(DEFAULT_WIDTH_FRACTION * self.link_length if self.link_width is None else self.link_width)

    @property
    def fold_margin(self) -> float:
        """The hinge's collision angle alpha (rad) for this robot's link width: see :func:`collision_angle`."""
        return float(collision_angle(self.width, self.link_length, self.wheel_offset))

    @property
    def N(self) -> int:
        """Links per branch."""
        return int(self.links_per_branch)

    @property
    def n_shape(self) -> int:
        """Number of joint angles, 3N."""
        return 3 * self.N

    @property
    def n_state(self) -> int:
        """Dimension of the state xi = [phi, x, y, theta0], 3N + 3."""
        return 3 * self.N + 3

    @property
    def ix(self) -> int:
        """Index of x in the state vector."""
        return 3 * self.N

    def joint_index(self, branch: int, joint: int) -> int:
        """Index in phi of joint ``joint`` (0-based) of branch ``branch`` (0-based)."""
        return 3 * joint + branch

    def state_labels(self) -> list[str]:
        """Names of the state entries, in the paper's notation (phi_11 ... x, y, theta0)."""
        labels = [f"phi_{i + 1}{j + 1}" for j in range(self.N) for i in range(3)]
        return labels + ["x", "y", "theta0"]


PAPER_GEOMETRY = Geometry()


def collision_angle(width, link_length, wheel_offset):
    """The fold margin alpha(w, L, d) (rad): a branch is folded shut when the angle between its distal
    link and its proximal link's backward direction, pi - |phi_i2| (the fold distance), is below it.

    Model: the links are bars of width w joined at the hinge in two layers (a bar passes over the
    other), each carrying its wheel, as wide as the bar, on the link's axis at d from its proximal
    joint.  A wheel cannot pass the other layer's bar.  Folded by delta = pi - |phi_i2| (< pi/2), the
    distal wheel, at d from the hinge, is d sin(delta) from the proximal bar's axis, and the proximal
    wheel, at L - d from the hinge, is (L - d) sin(delta) from the distal bar's axis; either touches
    the other bar when that distance is w (half a wheel plus half a bar).  So the first contact is at

        alpha = asin(min(1, w / min(d, L - d))),

    pi/2 when w >= min(d, L - d) (a wheel on the hinge touches the other bar at any fold).  With the
    wheel at mid-link (L = 2d) both wheels touch together, at asin(w / d).  Vectorised.
    """
    w = np.asarray(width, dtype=float)
    r = np.minimum(np.asarray(wheel_offset, dtype=float), np.asarray(link_length, dtype=float) - wheel_offset)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(r > 0.0, w / np.where(r > 0.0, r, 1.0), np.where(w > 0.0, np.inf, 0.0))
    return np.arcsin(np.minimum(1.0, ratio))


def branch_angles(geom: Geometry, phi: np.ndarray) -> np.ndarray:
    """Joint angles arranged by branch: ``phi`` (..., 3N) -> (..., 3, N), entry [i, j] = phi_{i+1, j+1}."""
    phi = np.asarray(phi, dtype=float)
    return np.swapaxes(phi.reshape(phi.shape[:-1] + (geom.N, 3)), -1, -2)


def link_headings(geom: Geometry, phi: np.ndarray) -> np.ndarray:
    """Body-frame absolute headings psi_ij of the links: (..., 3N) -> (..., 3, N)."""
    return VERTEX_ANGLES[:, None] + np.cumsum(branch_angles(geom, phi), axis=-1)


def body_points(geom: Geometry, phi: np.ndarray) -> dict[str, np.ndarray]:
    """Body-frame positions of the robot's parts at shape ``phi`` (3N,).

    Returns a dict with
      ``vertices`` (3, 2): the triangle's vertices (root joints);
      ``joints`` (3, N+1, 2): joint j of branch i (index N is the tip of the last link);
      ``wheels`` (3, N, 2): wheel of link (i, j);
      ``headings`` (3, N): psi_ij, the heading of link (i, j) (the wheel rolls along it).
    """
    psi = link_headings(geom, phi)
    e = np.stack([np.cos(psi), np.sin(psi)], axis=-1)  # (3, N, 2)
    vertices = geom.body_radius * np.stack([np.cos(VERTEX_ANGLES), np.sin(VERTEX_ANGLES)], axis=-1)
    joints = np.concatenate(
        [vertices[:, None, :], vertices[:, None, :] + geom.link_length * np.cumsum(e, axis=1)], axis=1
    )
    wheels = joints[:, :-1, :] + geom.wheel_offset * e
    return {"vertices": vertices, "joints": joints, "wheels": wheels, "headings": psi}


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi) (the one wrap of the package)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def rotation(theta: float) -> np.ndarray:
    """The planar rotation R(theta) (2, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def world_points(geom: Geometry, xi: np.ndarray) -> dict[str, np.ndarray]:
    """World-frame positions of the robot's parts at state ``xi`` (3N+3,): as :func:`body_points`,
    plus ``centre`` (2,); headings are world headings (theta0 + psi_ij)."""
    xi = np.asarray(xi, dtype=float)
    n = geom.n_shape
    body = body_points(geom, xi[:n])
    R = rotation(xi[n + 2])
    p = xi[n : n + 2]
    out = {key: body[key] @ R.T + p for key in ("vertices", "joints", "wheels")}
    out["headings"] = body["headings"] + xi[n + 2]
    out["centre"] = p.copy()
    return out
