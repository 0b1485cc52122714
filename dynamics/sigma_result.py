"""Results of the solves of q' = sigma(q): one point (:class:`SigmaResult`) or many
(:class:`BatchSigmaResult`).

sigma(q) is the root q' of psibar(q', q) = psi(q') - [0; q] (eqs. 4.7, 5.1 of
the Gunawardana thesis); every solver (Newton, the fixed-matrix iteration of
eq. 5.3, the closed form of eqs. 4.23-4.24) returns one of these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BatchSigmaResult", "SigmaResult"]


@dataclass(frozen=True)
class SigmaResult:
    """Outcome of a solve of psi(q') = [0; q] for q' (eq. 5.1).

    Attributes:
        q_full: q' (rad / m), shape (n',).
        residual: ||psi(q') - [0; q]||, i.e. the constraint violation plus the
            mismatch of the actuated coordinates, at the returned q'.
        iterations: iterations spent (0 for the closed form).
        converged: residual below the solver's tolerance.
    """

    q_full: np.ndarray
    residual: float
    iterations: int
    converged: bool


@dataclass(frozen=True)
class BatchSigmaResult:
    """sigma at N points: q_full (N, n'), residual (N,), iterations (N,), converged (N,)."""

    q_full: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
