"""What a simulation returns: :class:`SimulationResult` (the named result of every route) and :func:`concatenate`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from trident_cli.core import errors

#: Default stop threshold on the Case-2 singularity margin.
DEFAULT_THRESHOLD = 1e-3


@dataclass
class SimulationResult:
    """What a simulation returns (arrays are copies the caller owns).

    Attributes:
      t: (M,) sample times; xi: (M, n) states; u: (M, 3) inputs at those times.
      poincare: (K+1, n) xi(kT) for k = 0..K, K = ``cycles`` completed cycles.
      status: "ok", "singular", "interrupted" or "failed"; message: a sentence saying what happened.
      xi_end: (n,) the last state reached; t_end: its time.
      steps_per_cycle: the fixed steps used per cycle (0 for :func:`simulate_input`).
      margin_end: the singularity margin at ``xi_end``.
      integrate_s: seconds spent integrating (the compiled kernel's calls, after its code is loaded).
      warnings: what the caller should know, e.g. that the step cap kept the accuracy target from being met.
      cycle_error: the estimated error of one cycle (max-norm change under step doubling; NaN if not estimated).
    """

    t: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    poincare: np.ndarray
    cycles: int
    status: str
    message: str
    xi_end: np.ndarray
    t_end: float
    case: int
    steps_per_cycle: int
    margin_end: float
    integrate_s: float = 0.0  #: wall time spent in the integrator itself (no start-up, no step choice)
    warnings: list[str] = field(default_factory=list)
    cycle_error: float = float("nan")

    @property
    def success(self) -> bool:
        return self.status == errors.OK


def concatenate(parts: Sequence[SimulationResult]) -> SimulationResult:
    """Join consecutive runs (each starting where the previous ended) into one result.

    The first sample and Poincare sample of every later part repeat the previous part's end and are
    dropped; status, message and end state are the last part's.
    """
    if not parts:
        raise ValueError("nothing to concatenate")
    first, last = parts[0], parts[-1]
    t = np.concatenate([first.t] + [p.t[1:] for p in parts[1:]])
    xi = np.concatenate([first.xi] + [p.xi[1:] for p in parts[1:]])
    u = np.concatenate([first.u] + [p.u[1:] for p in parts[1:]])
    P = np.concatenate([first.poincare] + [p.poincare[1:] for p in parts[1:]])
    warns = list(dict.fromkeys(w for p in parts for w in p.warnings))
    errs = [p.cycle_error for p in parts if np.isfinite(p.cycle_error)]
    return SimulationResult(
        t=t,
        xi=xi,
        u=u,
        poincare=P,
        cycles=sum(p.cycles for p in parts),
        status=last.status,
        message=last.message,
        xi_end=last.xi_end.copy(),
        t_end=last.t_end,
        case=last.case,
        steps_per_cycle=max(p.steps_per_cycle for p in parts),
        margin_end=last.margin_end,
        integrate_s=sum(p.integrate_s for p in parts),
        warnings=warns,
        cycle_error=max(errs) if errs else float("nan"),
    )
