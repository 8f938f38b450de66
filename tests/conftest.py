"""Shared fixtures of the foundation test suite.

Every test in this suite checks the library against a truth reached by another route: a closed form,
a second derivation (the matrix route, finite differences of the plain geometry, flows), a physical
invariant (no side slip, SE(2) symmetry), the paper's numbers, or a convergence rate.  The helpers here
only build inputs (states, geometries, gaits); they never compute an expected answer.
"""

from __future__ import annotations

import numpy as np
import pytest

from trident_cli.model import kinematics
from trident_cli.model.gait import Gait
from trident_cli.model.geometry import PAPER_GEOMETRY, Geometry

#: The paper's translation start, Sec. IV-B: phi0 = [pi/2, 0, -pi/2, 0, 0, 0], w0 = 0.
PAPER_XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
#: The paper's gait (26) with the factor eps of (14) restored (CONVENTIONS.md, misprints).
PAPER_K1 = np.array([0.0, -0.69, 0.0])
PAPER_K2 = np.array([0.49, 0.0, 0.49])
PAPER_EPS = 0.2

#: Geometries every model-level test runs on: the paper's robot, the single-linked trident of [3],
#: a three-link branch, and two non-default shapes (one with the wheel at the distal end, d = L).
GEOMETRIES = {
    "paper": PAPER_GEOMETRY,
    "N1": Geometry(links_per_branch=1),
    "N3": Geometry(links_per_branch=3),
    "odd": Geometry(body_radius=0.8, link_length=1.5, wheel_offset=0.6),
    "d_eq_L_N3": Geometry(body_radius=1.3, link_length=1.1, wheel_offset=1.1, links_per_branch=3),
}


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded generator per test (tests stay reproducible and independent of order)."""
    return np.random.default_rng(20240611)


@pytest.fixture
def paper_geom() -> Geometry:
    return PAPER_GEOMETRY


@pytest.fixture
def paper_xi0() -> np.ndarray:
    return PAPER_XI0.copy()


@pytest.fixture
def paper_gait() -> Gait:
    return Gait(PAPER_K1, PAPER_K2, PAPER_EPS)


@pytest.fixture
def geometries() -> dict[str, Geometry]:
    """The named geometries of :data:`GEOMETRIES`."""
    return dict(GEOMETRIES)


@pytest.fixture(params=list(GEOMETRIES), ids=list(GEOMETRIES))
def any_geom(request) -> Geometry:
    """Each geometry of :data:`GEOMETRIES` in turn."""
    return GEOMETRIES[request.param]


def draw_state(
    geom: Geometry, rng: np.random.Generator, case: int = 1, min_margin: float = 0.25, spread: float = np.pi
) -> np.ndarray:
    """A random state; in Case 2 one whose proximal block is well away from singular (margin >= min_margin),
    so that tolerances stated relative to O(1) quantities are meaningful."""
    for _ in range(1000):
        xi = rng.uniform(-spread, spread, geom.n_state)
        xi[geom.ix : geom.ix + 2] = rng.uniform(-3.0, 3.0, 2)
        if case == 1 or kinematics.singularity_margin(geom, xi[: geom.n_shape]) >= min_margin:
            return xi
    raise RuntimeError("no regular state found")  # pragma: no cover


@pytest.fixture
def random_state():
    """``random_state(geom, rng, case=1, min_margin=0.25)`` -> a random state (see :func:`draw_state`)."""
    return draw_state


def loglog_slope(x, y) -> float:
    """Least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


@pytest.fixture
def slope():
    """``slope(x, y)``: fitted log-log slope (convergence rates)."""
    return loglog_slope
