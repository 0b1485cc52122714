"""Points of the constraint manifold phi(q') = 0 inside a box D' of the full coordinates.

The domain certificate of section 5.5 of the Gunawardana thesis (seed 000) maximises
``||psi_q'(q')^{-1}||`` over the part of a box D' where phi(q') = 0 (Definition 5.1).
This module finds that part numerically:

* :func:`sample_manifold` covers it with points: the actuated coordinates q run over a
  grid of their box (edges and corners included) and, for each q, Newton's method on
  psibar(q', q) = [phi(q'); q'_a - q] = 0 (eq. 4.7) is started from a grid of passive
  starts, so that every assembly branch reaching into D' is found. Solutions of a
  revolute passive joint are moved by multiples of 2 pi into the box when possible;
  the rest outside D' are dropped, duplicates removed.
* :func:`inverse_norms` evaluates ``||psi_q'^{-1}||_2 = 1 / sigma_min(psi_q')`` at many
  points (eq. 4.6; +inf where psi_q' is singular).
* :func:`closest_point` minimises ||phi||^2 over D' (the witness when D' misses the
  manifold).

Units: radians for revolute coordinates, metres for prismatic ones.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.multistart import MultiStartNLP
from robocert.dynamics.sigma import newton_batch

__all__ = ["ManifoldSample", "sample_manifold", "inverse_norms", "closest_point",
           "revolute_mask"]


@dataclass(frozen=True)
class ManifoldSample:
    """Points q' of D' with phi(q') = 0 (to ``tol``) found by :func:`sample_manifold`.

    Attributes:
        points: shape (N, n'), each row a configuration on the manifold inside D'.
        inv_norm: ``||psi_q'^{-1}||_2`` at each point, shape (N,).
        n_grid: grid points per actuated coordinate.
        n_solves: Newton solves run (grid points x passive starts).
    """

    points: np.ndarray
    inv_norm: np.ndarray
    n_grid: int
    n_solves: int


def revolute_mask(robot: Any) -> np.ndarray:
    """True for each revolute entry of q' (those whose file units are degrees)."""
    return np.array([robot.desc.chains[c].links[j].revolute for c, j in robot.desc.full_index])


def inverse_norms(robot: Any, points: np.ndarray) -> np.ndarray:
    """``||psi_q'(q')^{-1}||_2`` (induced 2-norm, eq. 4.6) at each row of ``points``.

    Returns +inf where psi_q' is numerically singular (sigma_min <= 1e-14 sigma_max).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    nf = robot.n_full
    jac = np.asarray(robot.fast("psi_jac").batch(pts)).reshape(len(pts), nf, nf)
    sv = np.linalg.svd(jac, compute_uv=False)
    smin, smax = sv[:, -1], sv[:, 0]
    with np.errstate(divide="ignore"):
        out = 1.0 / smin
    return np.where(smin <= 1e-14 * np.maximum(smax, 1.0), np.inf, out)


def _into_box(points: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              revolute: np.ndarray) -> np.ndarray:
    """Shift revolute coordinates by multiples of 2 pi so that they fall in [lower, upper]."""
    out = points.copy()
    two_pi = 2.0 * np.pi
    for k in np.flatnonzero(revolute):
        shift = np.ceil((lower[k] - out[:, k]) / two_pi) * two_pi
        cand = out[:, k] + shift
        out[:, k] = np.where(cand <= upper[k], cand, out[:, k])
    return out


def sample_manifold(robot: Any, lower: np.ndarray, upper: np.ndarray, n_grid: int = 41,
                    passive_starts: int = 3, tol: float = 1e-10,
                    box_tol: float = 1e-12) -> ManifoldSample:
    """Cover the manifold phi(q') = 0 inside the box [lower, upper] with points.

    Args:
        robot: a closed-chain robot (``n``, ``n_full``, ``fast``, ``desc``).
        lower, upper: the box D' (n',), rad / m.
        n_grid: grid points per actuated coordinate, box ends included.
        passive_starts: Newton starts per passive coordinate (cell centres of the
            passive box), so ``passive_starts**(n' - n)`` starts per grid point.
        tol: residual ||psibar|| below which a Newton solve counts as converged.
        box_tol: slack when testing membership of D' (points are then clipped into it).

    Returns:
        :class:`ManifoldSample` (possibly with no points).
    """
    n, nf = robot.n, robot.n_full
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    axes = [np.linspace(lower[k], upper[k], n_grid) for k in range(n)]
    grid = np.array(list(itertools.product(*axes))).reshape(-1, n)
    cells = [lower[k] + (np.arange(passive_starts) + 0.5) / passive_starts
             * (upper[k] - lower[k]) for k in range(n, nf)]
    starts = np.array(list(itertools.product(*cells))).reshape(-1, nf - n)
    q = np.repeat(grid, len(starts), axis=0)
    q_start = np.hstack([q, np.tile(starts, (len(grid), 1))])
    res = newton_batch(robot, q, q_start, tol=tol, max_iter=30)
    pts = _into_box(res.q_full[res.converged], lower, upper, revolute_mask(robot))
    inside = np.all((pts >= lower - box_tol) & (pts <= upper + box_tol), axis=1)
    pts = np.clip(pts[inside], lower, upper)
    if len(pts):
        _, keep = np.unique(np.round(pts, 7), axis=0, return_index=True)
        pts = pts[np.sort(keep)]
    inv = inverse_norms(robot, pts) if len(pts) else np.zeros(0)
    return ManifoldSample(points=pts, inv_norm=inv, n_grid=n_grid, n_solves=len(q))


def closest_point(robot: Any, lower: np.ndarray, upper: np.ndarray, n_starts: int = 16,
                  seed: int = 0) -> tuple[np.ndarray, float]:
    """The point of the box minimising ||phi(q')||_2 (seeded multi-start IPOPT).

    Returns:
        (q', ||phi(q')||) at the best converged start; the box centre and its residual
        when no start converges.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    x = ca.SX.sym("qf", robot.n_full)
    nlp = MultiStartNLP("closest_manifold_point", x, ca.sumsqr(robot.sym.phi(x)))
    rng = np.random.default_rng(seed)
    starts = [0.5 * (lower + upper)] + [rng.uniform(lower, upper) for _ in range(n_starts - 1)]
    res = nlp.solve(starts, lower, upper)
    best = res.x if res.converged else 0.5 * (lower + upper)
    return best, float(np.linalg.norm(robot.phi(best)))
