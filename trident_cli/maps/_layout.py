"""The named layouts and constants shared by both routes of the maps (:mod:`trident_cli.maps._numpy` and the
compiled kernels ``trident_cli.maps._k*``), importable without numba.

**Flat vectors.**  One gait's parameters (``par``), its complete analysis (``out``), the per-point scalars
(``scal``) and a closed-form run's parameters are flat float vectors, so that a compiled call unboxes one
array instead of twenty scalars.  Each is described by ONE table of (name, size) below; the offsets are
computed from it once at import and bound as module constants ``P_<NAME>`` (parameters), ``O_<NAME>``
(outputs), ``SCAL_<NAME>`` (scalars) and the sizes ``N_PAR``, ``N_OUT``, ``N_SCAL``, ``N_RUN_PAR``: the
kernels read them as compile-time constants, the Python side through the same names or :class:`Layout`.
"""

from __future__ import annotations

import numpy as np

from trident_cli.model.geometry import VERTEX_ANGLES


class Layout:
    """Offsets of named fields in a flat vector, from a table of (name, size)."""

    def __init__(self, prefix: str, table: tuple[tuple[str, int], ...]):
        self.prefix = prefix
        self.offset: dict[str, int] = {}
        self.width: dict[str, int] = {}
        n = 0
        for name, size in table:
            self.offset[name], self.width[name] = n, size
            n += size
        self.size = n

    def constants(self) -> dict[str, int]:
        """``{prefix_NAME: offset}`` for every field."""
        return {f"{self.prefix}_{name}": off for name, off in self.offset.items()}

    def slice(self, name: str) -> slice:
        return slice(self.offset[name], self.offset[name] + self.width[name])

    def read(self, vec: np.ndarray, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        """Field ``name`` of ``vec`` (a view), reshaped to ``shape`` when given."""
        v = vec[self.slice(name)]
        return v if shape is None else v.reshape(shape)

    def pack(self, **fields) -> np.ndarray:
        """A new vector with every field given by name (NaN where none is)."""
        vec = np.full(self.size, np.nan)
        for name, value in fields.items():
            vec[self.slice(name)] = value
        return vec


#: Per-point scalars of the one-gait analysis (the first N_SCAL entries of ``out`` and of a run's ``info``).
SCAL = Layout("SCAL", (("STATUS", 1), ("MARGIN", 1), ("T_MARGIN", 1), ("STEPS", 1), ("ERR", 1)))

#: Parameters of one Case-2 gait (:func:`trident_cli.maps._kernels.case2_flat`): the roots phi_.1(0), the
#: gait (K1, K2, epsilon, omega), the geometry (rb, L, d), the singularity threshold, the ladder's error
#: target, the parabolic tolerance, the start hinges phi_.2(0) and the start heading theta0.
PAR = Layout(
    "P",
    (
        ("PHI1", 3),
        ("K1", 3),
        ("K2", 3),
        ("EPS", 1),
        ("OM", 1),
        ("RB", 1),
        ("L", 1),
        ("D", 1),
        ("THR", 1),
        ("TOL", 1),
        ("PTOL", 1),
        ("H0", 3),
        ("TH0", 1),
    ),
)

#: A closed-form run's parameters (:func:`trident_cli.maps._kernels.closed_run`): :data:`PAR` and the start pose.
RUN_PAR = Layout("P", (*PAR.width.items(), ("POSE0", 3)))

#: The complete analysis of one Case-2 gait: the scalars, the first-order spectral radius, the one-cycle
#: matrices (3, 2, 2), the body-frame pose step, per branch class / fixed points / multipliers /
#: eigenvalues / rotation number, the first-order coefficients (A, B, C) (3, 3) without pi eps^2, roots and
#: slopes (3, 2) and their count, the stable equilibrium picked, every exact orbit (up to 8 rows of 3
#: hinges and multipliers), the world displacement, the SE(2) element (3, 3), epsilon, and the least fold
#: distance along the cycle of every fixed point's orbit (3, 2).
OUT = Layout(
    "O",
    (
        ("SCAL", SCAL.size),
        ("RHO", 1),
        ("M", 12),
        ("POSE", 3),
        ("CLS", 3),
        ("FP", 6),
        ("MULT", 6),
        ("LAM", 6),
        ("ROT", 3),
        ("ABC", 9),
        ("FOR", 6),
        ("FOS", 6),
        ("FOP", 3),
        ("NCYC", 1),
        ("CYC_H", 24),
        ("CYC_MU", 24),
        ("NFO", 3),
        ("DISP", 3),
        ("SE2", 9),
        ("EPS", 1),
        ("FDMIN", 6),
    ),
)

#: One point's row of a batch (:func:`trident_cli.maps._batch.case2_batch`, ``_case1.case1_batch``): the fields
#: of :class:`trident_cli.maps.joint_maps.BatchAnalysis`, integers and booleans as floats (exact); each case
#: writes the fields it has.
BATCH = Layout(
    "B",
    (
        ("STATUS", 1),
        ("MARGIN_MIN", 1),
        ("DISPLACEMENT_PER_CYCLE", 3),
        ("BRANCH_CLASS", 3),
        ("FOLDED", 3),
        ("FOLD_DISTANCE", 3),
        ("FOLD_DISTANCE_MIN", 3),
        ("STABLE", 1),
        ("UNFOLDED_STABLE", 1),
        ("HINGE_FIXED_POINT", 3),
        ("MULTIPLIERS_ABS", 3),
        ("CONVERGE_CYCLES", 1),
        ("FIRST_ORDER_HINGE", 3),
        ("FIRST_ORDER_RHO", 1),
        ("STEPS_PER_CYCLE", 1),
        ("ERROR_ESTIMATE", 1),
        ("SHAPE_CHANGE_PER_CYCLE", 6),
        ("ROOT_CLASS", 3),
        ("ROOT_ROTATION_NUMBER", 3),
    ),
)

globals().update(SCAL.constants())
globals().update(PAR.constants())
globals().update(RUN_PAR.constants())
globals().update(OUT.constants())
globals().update(BATCH.constants())
N_SCAL = SCAL.size
N_PAR = PAR.size
N_RUN_PAR = RUN_PAR.size
N_OUT = OUT.size
N_BATCH = BATCH.size

# -- codes ------------------------------------------------------------------------------------------------
#: Classes of a one-cycle Mobius map (``BatchAnalysis.branch_class``; names in joint_maps.CLASS_NAMES).
CLASS_HYPERBOLIC, CLASS_PARABOLIC, CLASS_ELLIPTIC, CLASS_IDENTITY, CLASS_NONE = 0, 1, 2, 3, -1
#: Statuses of one point's analysis (``BatchAnalysis.status``).
ST_OK, ST_SINGULAR, ST_INVALID, ST_UNRESOLVED = 0, 1, 2, 3

# -- the method's constants -------------------------------------------------------------------------------
#: Above this estimated error per cycle at the ladder's top the maps are not reported (status 3): the
#: loop passes so close to a singular posture that 256 steps do not resolve it.
UNRESOLVED_ERR = 1e-9
#: ... or when a one-cycle matrix's computed determinant is off 1 by more than this: its entries are so
#: large (an extremely strong contraction) that rounding has erased the small singular value, and the
#: trace no longer classifies it.
UNRESOLVED_DET = 1e-6
#: The complex step of the first order's directional derivatives (exact to rounding).
COMPLEX_STEP = 1e-100
#: Parabolic-interpolation steps refining the loop's smallest margin between the best node's neighbours
#: (superlinear on the smooth minimum).
MARGIN_PARABOLA_ITERS = 6
#: Step counts tried in turn; consecutive ones are compared (step doubling / 1.5-fold refinement).
STEP_LADDER = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
MAX_STEPS = 256
#: Least steps per cycle of the fold samples: the parabola's error is O(h^3), about 1e-3 rad at 12 steps
#: (what the ladder often accepts) and below 1e-5 at 96 (measured against a dense DOP853 run).
FOLD_STEPS = 96
FOLD_RUNG = STEP_LADDER.index(FOLD_STEPS)  #: the phase table of that rung is reused
#: Case 1's step ladder (explicit DOP853).
C1_LADDER = (16, 32, 64, 128, 256)


def gauss_legendre(s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes c, collocation matrix a (a_ij = int_0^c_i l_j) and weights b of s-stage Gauss-Legendre."""
    x, w = np.polynomial.legendre.leggauss(s)
    c = (x + 1.0) / 2.0
    V = np.vander(c, s, increasing=True)  # V[j, k] = c_j^k
    rhs = np.array([[ci ** (k + 1) / (k + 1) for k in range(s)] for ci in c])
    return c, np.ascontiguousarray(rhs @ np.linalg.inv(V)), w / 2.0


GL_STAGES = 6
GL_C, GL_A, GL_B = gauss_legendre(GL_STAGES)
#: cos and sin (2, 3) of the vertex angles beta_i = -2 pi/3, 0, 2 pi/3.
BETA = np.ascontiguousarray(np.stack([np.cos(VERTEX_ANGLES), np.sin(VERTEX_ANGLES)]))


def _phase_tables(gl_c: np.ndarray) -> np.ndarray:
    """cos and sin of the node phases omega t of every rung of the ladder (rung, 2, MAX_STEPS s)."""
    s = gl_c.shape[0]
    out = np.zeros((len(STEP_LADDER), 2, MAX_STEPS * s))
    for r, n in enumerate(STEP_LADDER):
        ph = 2.0 * np.pi * (np.arange(n)[:, None] + gl_c[None, :]).ravel() / n
        out[r, 0, : n * s] = np.cos(ph)
        out[r, 1, : n * s] = np.sin(ph)
    return out


PHASES = _phase_tables(GL_C)
