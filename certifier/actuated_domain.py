"""The c1 and b_ij of the domain certificate (section 5.5 of the Gunawardana thesis) from a
cover of the actuated coordinates, for robots whose covering of the whole of q' is too
large (the spatial Delta robot: n' = 9, n = 3).

:func:`actuated_c1` gives the :class:`~robocert.certifier.domain_certificate.DomainBound`
of c1 for a box D' (Definition 5.1) from
:func:`robocert.certifier.actuated_cover.prove_c1_actuated` on the actuated part of D', the
branch of the robot's reference restricted to the passive part of D'.
:func:`actuated_b_matrix` gives the b_ij (eq. 5.18) over the same cells, grown by a
margin, in the form ``(B used, B attained, proven, status)``.
:func:`other_branches` looks (by multi-start Newton on a coarse grid of q, not a proof) for
points of the manifold inside D' that are not on the covered branch: Definition 5.1 asks
for c1 over all of phi = 0 in D', so a certificate with such points is not proven.

Units: radians for revolute coordinates, metres for prismatic ones.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from robocert.certifier.actuated_b import prove_b_actuated
from robocert.certifier.actuated_cover import (
    C1Bound,
    cover_branch,
    prove_c1_actuated,
    sample_branch,
)
from robocert.certifier.domain_certificate import DomainBound
from robocert.certifier.manifold import ManifoldSample
from robocert.dynamics.sigma import newton_batch

__all__ = ["actuated_c1", "actuated_b_matrix", "other_branches", "branch_manifold_sample",
           "C1_CELL_DEG"]

#: Initial side of the cells of the actuated box (deg for revolute coordinates).
C1_CELL_DEG = 2.0


def branch_manifold_sample(robot: Any, lower: np.ndarray, upper: np.ndarray,
                           n_grid: int = 41) -> ManifoldSample:
    """The covering of the manifold part of D' by the actuated coordinates: sigma on the
    branch of the reference at an ``n_grid^n`` grid of the actuated part of D', the points
    whose passive part lies in D' kept (a :class:`ManifoldSample`, as the tensor-grid
    covering gives, with ``n_solves`` the grid points solved)."""
    n = robot.n
    s = sample_branch(robot, lower[:n], upper[:n], n_grid=n_grid)
    keep = np.all((s.q_full[:, n:] >= lower[n:]) & (s.q_full[:, n:] <= upper[n:]), axis=1)
    return ManifoldSample(points=s.q_full[keep], inv_norm=s.inv_norm[keep], n_grid=n_grid,
                          n_solves=len(s.q_full) + s.n_failed)


def other_branches(robot: Any, lower: np.ndarray, upper: np.ndarray, c1: C1Bound,
                   n_grid: int = 5, passive_starts: int = 3, tol: float = 1e-10
                   ) -> np.ndarray:
    """Points of phi(q') = 0 inside the box D' that are not on the covered branch.

    Newton from ``passive_starts^(n' - n)`` passive starts at each point of an
    ``n_grid^n`` grid of the actuated box; a solution inside D' counts as on the branch
    when its passive part lies in the uniqueness box of a cell holding its q.

    Args:
        robot: a closed-chain robot.
        lower, upper: the box D' (n',), rad / m.
        c1: the result of :func:`prove_c1_actuated` on that box (its cover).
        n_grid, passive_starts: grid points per actuated coordinate, starts per passive one.
        tol: residual below which a solve counts as converged.

    Returns:
        (K, n') points of D' on the manifold off the branch (K = 0 when none was found).
    """
    n, nf = robot.n, robot.n_full
    axes = [np.linspace(lower[k], upper[k], n_grid) for k in range(n)]
    grid = np.array(list(itertools.product(*axes))).reshape(-1, n)
    cells = [lower[k] + (np.arange(passive_starts) + 0.5) / passive_starts
             * (upper[k] - lower[k]) for k in range(n, nf)]
    starts = np.array(list(itertools.product(*cells))).reshape(-1, nf - n)
    q = np.repeat(grid, len(starts), axis=0)
    res = newton_batch(robot, q, np.hstack([q, np.tile(starts, (len(grid), 1))]), tol=tol,
                       max_iter=30)
    pts = res.q_full[res.converged]
    pts = pts[np.all((pts >= lower - 1e-12) & (pts <= upper + 1e-12), axis=1)]
    cover = c1.cover
    off = []
    for p in pts:
        holds = np.all((p[:n] >= cover.x_lower) & (p[:n] <= cover.x_upper), axis=1)
        inside = np.all((p[n:] >= cover.unique_lower[holds])
                        & (p[n:] <= cover.unique_upper[holds]), axis=1)
        if not inside.any():
            off.append(p)
    return np.array(off).reshape(-1, nf)


def actuated_c1(robot: Any, lower: np.ndarray, upper: np.ndarray, rel_gap: float,
                prove: bool = True, max_time_s: float | None = None
                ) -> tuple[DomainBound, C1Bound]:
    """c1 over D' from the cover of its actuated part (Definition 5.1).

    Args:
        robot: a closed-chain robot.
        lower, upper: the box D' (n',), rad / m.
        rel_gap: relative gap of the branch and bound.
        prove: False reports the attained value only (``proven`` False).
        max_time_s: time budget of the branch and bound (s).

    Returns:
        (bound, result): the :class:`DomainBound` and the :class:`C1Bound` (its cover
        serves :func:`actuated_b_matrix`).
    """
    n = robot.n
    res = prove_c1_actuated(robot, lower[:n], upper[:n], rel_gap=rel_gap,
                            cell_width=_cell_width(robot),
                            passive_lower=lower[n:], passive_upper=upper[n:],
                            max_time_s=max_time_s)
    off = other_branches(robot, lower, upper, res)
    status = (f"branch and bound over cells of the actuated coordinates {res.status} after "
              f"{res.boxes_processed} cells (gap {100 * res.gap:.2f}%)")
    proven = bool(prove and res.proven and not len(off))
    if len(off):
        status += (f"; {len(off)} point(s) of phi = 0 in D' off the covered branch "
                   "(c1 not proven for them)")
    method = ("attained: ||psi_q'^{-1}||_2 at sigma(q) on a grid of the actuated box and at "
              "cell centres (Newton on the branch of the reference); upper: "
              "robocert.certifier.actuated_cover.prove_c1_actuated (" + C1Bound.method + ")")
    value = res.upper if proven else res.attained
    gap = (value - res.attained) / res.attained if res.attained > 0 else 0.0
    return DomainBound(float(value), float(res.attained), res.witness, proven,
                       float(res.upper) if proven else None, status, float(gap),
                       method), res


def _cell_width(robot: Any) -> float:
    n = robot.n
    revolute = np.array([robot.desc.chains[c].links[j].revolute
                         for c, j in robot.desc.full_index[:n]])
    return float(np.min(np.where(revolute, np.radians(C1_CELL_DEG), 0.02)))


def actuated_b_matrix(robot: Any, c1: C1Bound, lower: np.ndarray, upper: np.ndarray,
                      grow: float, rel_gap: float, n_grid: int = 11,
                      max_time_s: float | None = None, fresh_cover: bool = True
                      ) -> tuple[np.ndarray, np.ndarray, bool, str]:
    """b_ij (eq. 5.18) over cells of the branch in D' grown by ``grow``.

    With ``fresh_cover`` the cells are a new :func:`cover_branch` of the actuated part of
    D' (cells of :data:`C1_CELL_DEG`, refined where B needs it); otherwise the final cells
    of ``c1`` (finer where c1 needed it, so more of them).

    Returns the same tuple as the b_ij of the tensor-grid path: ``(B used, B attained,
    proven, status)``; the attained values at sigma on an ``n_grid^n`` grid of the
    actuated box (inside the passive part of D').
    """
    n = robot.n
    s = sample_branch(robot, lower[:n], upper[:n], n_grid=n_grid)
    pts = s.q_full[np.all((s.q_full[:, n:] >= lower[n:]) & (s.q_full[:, n:] <= upper[n:]),
                          axis=1)]
    if not len(pts):
        pts = c1.witness[None, :]
    cover = c1.cover
    if fresh_cover:
        cover, _ = cover_branch(robot, lower[:n], upper[:n], _cell_width(robot),
                                passive_lower=lower[n:], passive_upper=upper[n:])
    b = prove_b_actuated(robot, cover, pts, grow=grow, rel_gap=rel_gap,
                         max_time_s=max_time_s)
    status = (f"b_ij over {b.cells} cells of the actuated cover grown by {grow:.4g}: "
              f"{b.status} (c2 gap {100 * b.gap:.2f}%)")
    return b.upper.copy(), b.attained.copy(), b.proven, status
