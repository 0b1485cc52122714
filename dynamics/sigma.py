"""Numerical solvers of q' = sigma(q) for closed-chain robots (numpy).

sigma(q) is the root q' of psibar(q', q) = psi(q') - [0; q] (eqs. 4.7, 5.1 of
the Gunawardana thesis). Two schemes:

* the fixed-matrix iteration of eq. 5.3,
  q'_k = q'_{k-1} - psi_q'(q'_*)^{-1} psibar(q'_{k-1}, q), with the matrix
  evaluated once at the start point q'_* (the previous solution, so that
  psibar(q'_*, alpha(q'_*)) = 0) and a fixed number m of steps; Lemma 5.1 and
  Theorem 5.2 give the conditions under which it contracts;
* Newton's method, which re-evaluates and factorises psi_q' at every step.

The residual reported is ||psibar(q', q)||_2 at the returned q'. Batched
versions evaluate many q at once (leading axis = points).

The solvers take any :class:`~robocert.dynamics.model.ConstrainedSystem`
(a :class:`~robocert.dynamics.closed.ClosedChainRobot` is one).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.dynamics.model import ConstrainedSystem
from robocert.dynamics.sigma_result import BatchSigmaResult, SigmaResult
from robocert.errors import SigmaError

__all__ = [
    "BatchSigmaResult",
    "SigmaResult",
    "psibar",
    "psi_jac_inverse",
    "fixed_matrix_iteration",
    "fixed_matrix_iteration_batch",
    "newton",
    "newton_batch",
    "newton_continuation",
]


def psibar(robot: ConstrainedSystem, qf: np.ndarray, q: np.ndarray) -> np.ndarray:
    """psibar(q', q) = [phi(q'); q'_a - q] (eq. 4.7)."""
    return np.concatenate([robot.phi(qf), qf[:robot.n] - q])


def psi_jac_inverse(robot: ConstrainedSystem, qf: np.ndarray) -> np.ndarray:
    """psi_q'(q')^{-1}, n' x n', from its block form [[0, I], [phi_p^-1, -phi_p^-1 phi_a]].

    Raises:
        SigmaError: phi_p (hence psi_q') is singular at q'.
    """
    n = robot.n
    jac = robot.psi_jac(qf)
    phi_a, phi_p = jac[:-n, :n], jac[:-n, n:]
    try:
        p_inv = np.linalg.inv(phi_p)
    except np.linalg.LinAlgError:
        raise SigmaError(f"psi_q' is singular at q' = {qf.tolist()}", q=qf[:n]) from None
    if not np.all(np.isfinite(p_inv)) or np.linalg.cond(phi_p) > 1e12:
        raise SigmaError(f"psi_q' is singular at q' = {qf.tolist()} (cond(phi_p) = "
                         f"{np.linalg.cond(phi_p):.3g})", q=qf[:n])
    nf = robot.n_full
    inv = np.zeros((nf, nf))
    inv[:n, nf - n:] = np.eye(n)
    inv[n:, :nf - n] = p_inv
    inv[n:, nf - n:] = -p_inv @ phi_a
    return inv


def fixed_matrix_iteration(robot: ConstrainedSystem, q: Any, q_start: Any, m: int = 8,
                           J0inv: np.ndarray | None = None, tol: float = 1e-10) -> SigmaResult:
    """m steps of eq. 5.3 from q'_* = q_start with the matrix fixed at q'_*.

    Args:
        robot: the closed-chain model.
        q: actuated coordinates (n,).
        q_start: start point q'_* (n'), normally the previous solution.
        m: number of iterations (fixed; no convergence test inside the loop).
        J0inv: psi_q'(q'_*)^{-1} when already known (else computed once here).
        tol: residual threshold for the ``converged`` flag.

    Returns:
        the iterate q'_m with its residual; ``converged`` says whether the
        residual is below ``tol``.

    Raises:
        SigmaError: psi_q'(q'_*) singular, or the iteration diverged
            (non-finite residual, or larger after m steps than after the first).
    """
    q = np.asarray(q, dtype=float)
    qf = np.array(q_start, dtype=float)
    inv = psi_jac_inverse(robot, qf) if J0inv is None else np.asarray(J0inv, dtype=float)
    r1 = np.inf
    for k in range(m):
        qf -= inv @ psibar(robot, qf, q)
        if k == 0:
            r1 = float(np.linalg.norm(psibar(robot, qf, q)))
    res = float(np.linalg.norm(psibar(robot, qf, q)))
    if not np.isfinite(res) or (res > r1 and res > tol):
        raise SigmaError(f"fixed-matrix iteration (eq. 5.3) diverged at q = {q.tolist()}: "
                         f"residual {r1:.3g} after 1 step, {res:.3g} after {m} steps (start "
                         "too far from q; see Theorem 5.2)", q=q, residual=res)
    return SigmaResult(qf, res, m, res <= tol)


def newton(robot: ConstrainedSystem, q: Any, q_start: Any, tol: float = 1e-12,
           max_iter: int = 50) -> SigmaResult:
    """Newton's method on psibar(q', q) = 0 from q_start.

    Raises:
        SigmaError: singular psi_q' on the way or no convergence in ``max_iter``.
    """
    q = np.asarray(q, dtype=float)
    qf = np.array(q_start, dtype=float)
    res = float(np.linalg.norm(psibar(robot, qf, q)))
    for it in range(max_iter + 1):
        if res <= tol:
            return SigmaResult(qf, res, it, True)
        if it == max_iter or not np.isfinite(res):
            break
        qf = qf - psi_jac_inverse(robot, qf) @ psibar(robot, qf, q)
        res = float(np.linalg.norm(psibar(robot, qf, q)))
    raise SigmaError(f"Newton's method for sigma(q) did not converge at q = {q.tolist()} "
                     f"(residual {res:.3g} after {max_iter} steps)", q=q, residual=res)


def newton_continuation(robot: ConstrainedSystem, q: Any, q_ref: Any, max_step: float = 0.1,
                        tol: float = 1e-12) -> SigmaResult:
    """sigma(q) on the branch of q_ref: Newton along the segment alpha(q_ref) -> q.

    The actuated coordinates are moved in steps of at most ``max_step`` (rad /
    m, infinity norm) and each intermediate solution starts the next solve, so
    the result stays on the assembly mode of q_ref unless the segment crosses a
    singularity (then SigmaError).
    """
    q = np.asarray(q, dtype=float)
    qf = np.array(q_ref, dtype=float)
    q0 = qf[:robot.n].copy()
    steps = max(1, int(np.ceil(np.max(np.abs(q - q0)) / max_step)))
    total = 0
    for k in range(1, steps + 1):
        res = newton(robot, q0 + (q - q0) * (k / steps), qf, tol=tol)
        qf, total = res.q_full, total + res.iterations
    return SigmaResult(qf, res.residual, total, res.converged)


def _batch_psibar(robot: ConstrainedSystem, qf: np.ndarray, q: np.ndarray) -> np.ndarray:
    phi = np.asarray(robot.fast("phi").batch(qf)).reshape(len(qf), -1)
    return np.concatenate([phi, qf[:, :robot.n] - q], axis=1)


def _batch_inverse(robot: ConstrainedSystem, qf: np.ndarray) -> np.ndarray:
    n, nf = robot.n, robot.n_full
    jac = np.asarray(robot.fast("psi_jac").batch(qf)).reshape(len(qf), nf, nf)
    phi_a, phi_p = jac[:, :-n, :n], jac[:, :-n, n:]
    with np.errstate(all="ignore"):
        p_inv = np.linalg.inv(phi_p)
        # Frobenius condition number ||A||_F ||A^-1||_F >= cond_2(A): the threshold of
        # psi_jac_inverse, a little stricter and without an SVD per point.
        cond_f = np.linalg.norm(phi_p, axis=(1, 2)) * np.linalg.norm(p_inv, axis=(1, 2))
        bad = ~(cond_f <= 1e12)
    p_inv[bad] = np.nan
    inv = np.zeros((len(qf), nf, nf))
    inv[:, :n, nf - n:] = np.eye(n)
    inv[:, n:, :nf - n] = p_inv
    inv[:, n:, nf - n:] = -p_inv @ phi_a
    return inv


def fixed_matrix_iteration_batch(robot: ConstrainedSystem, Q: Any, Q_start: Any, m: int = 8,
                                 tol: float = 1e-10) -> BatchSigmaResult:
    """eq. 5.3 at N points: Q (N, n), Q_start (N, n'); no exception per point.

    Points whose start matrix is singular (cond(phi_p) > 1e12) come back with
    residual nan and ``converged`` False.
    """
    q = np.asarray(Q, dtype=float).reshape(-1, robot.n)
    qf = np.array(Q_start, dtype=float).reshape(len(q), robot.n_full)
    try:
        inv = _batch_inverse(robot, qf)
    except np.linalg.LinAlgError:
        inv = np.stack([_safe_inverse(robot, x) for x in qf])
    for _ in range(m):
        qf -= np.einsum("kij,kj->ki", inv, _batch_psibar(robot, qf, q))
    res = np.linalg.norm(_batch_psibar(robot, qf, q), axis=1)
    return BatchSigmaResult(qf, res, np.full(len(q), m), np.nan_to_num(res, nan=np.inf) <= tol)


def _safe_inverse(robot: ConstrainedSystem, qf: np.ndarray) -> np.ndarray:
    try:
        return psi_jac_inverse(robot, qf)
    except SigmaError:
        return np.full((robot.n_full, robot.n_full), np.nan)


def newton_batch(robot: ConstrainedSystem, Q: Any, Q_start: Any, tol: float = 1e-12,
                 max_iter: int = 50) -> BatchSigmaResult:
    """Newton's method at N points at once (vectorised; no exception per point)."""
    q = np.asarray(Q, dtype=float).reshape(-1, robot.n)
    qf = np.array(Q_start, dtype=float).reshape(len(q), robot.n_full)
    iters = np.zeros(len(q), dtype=int)
    res = np.linalg.norm(_batch_psibar(robot, qf, q), axis=1)
    for _ in range(max_iter):
        active = np.nan_to_num(res, nan=0.0) > tol
        if not active.any():
            break
        try:
            inv = _batch_inverse(robot, qf[active])
        except np.linalg.LinAlgError:
            inv = np.stack([_safe_inverse(robot, x) for x in qf[active]])
        step = np.einsum("kij,kj->ki", inv, _batch_psibar(robot, qf[active], q[active]))
        qf[active] -= step
        iters[active] += 1
        res[active] = np.linalg.norm(_batch_psibar(robot, qf[active], q[active]), axis=1)
    return BatchSigmaResult(qf, res, iters, np.nan_to_num(res, nan=np.inf) <= tol)
