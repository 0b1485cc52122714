"""Proven b_ij (eq. 5.18) and c2 = ||B|| (eq. 5.17) over a cover of an assembly branch.

The Lipschitz argument of Lemma 5.2 of the Gunawardana thesis runs along segments from a
point q'_* of the manifold to points of the ball B_r'(q'_*).  With the branch covered by
cells X x P (:class:`robocert.certifier.actuated_cover.BranchCover`: every q' = sigma(q)
with q in X lies in X x P), every such ball lies in the cell of its centre grown by r' in
every coordinate.  So

    b_ij = max over the cells, grown by ``grow`` >= r', of ||d[psi_q']_ij / dq'||_2

bounds ||d[psi_q']_ij / dq'|| on every segment the proof uses, and ``c2 = ||B||`` follows
(Lemma 2.4).  ``grow = 0`` gives the b_ij over the branch itself (the c2 of D' that the
seed defines).  Each cell's gradient is enclosed in interval arithmetic (centred form,
outward rounding) and its 2-norm bounded by
:func:`robocert.certifier.interval.norm2_upper_nonneg`.  The cells that set an entry of
B are bisected (their passive enclosure by Krawczyk contraction) until ||B|| is within
``rel_gap`` of the value attained at points of the branch, or the budget ends.

Units: the b_ij are in 1/m for revolute coordinates and a constraint in metres (1/rad
per rad of q' otherwise), c2 likewise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.certifier.actuated_cover import BranchCover, refine
from robocert.certifier.branch_inverse import PsiEnclosure
from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.krawczyk import PassiveEnclosure

__all__ = ["BBound", "prove_b_actuated", "cell_b_upper", "gradient_norms"]


@dataclass(frozen=True)
class BBound:
    """Proven B (entries b_ij) and c2 = ||B|| over a branch cover.

    Attributes:
        upper: proven b_ij, (n', n'); attained: max of ||grad [psi_q']_ij|| at the points
            of the branch evaluated, (n', n') (attained <= upper entrywise).
        c2_upper: proven bound of ||B||_2 (norm2_upper_nonneg of ``upper``);
            c2_attained: ||attained||_2.
        gap: (c2_upper - c2_attained) / c2_attained.
        grow: growth of the cells (rad / m).
        cells: cells of the final cover; boxes_processed: cells bounded in all.
        proven: the cover had no failed cell and every bound is finite.
        status: ``"converged"`` (gap reached) or ``"budget"`` (budget spent, or three
            rounds of bisection without 0.1 % of progress).
        time_s: wall time (s).
    """

    upper: np.ndarray
    attained: np.ndarray
    c2_upper: float
    c2_attained: float
    gap: float
    grow: float
    cells: int
    boxes_processed: int
    proven: bool
    status: str
    time_s: float

    method = ("b_ij: interval enclosure (centred form) of d psi_q' / dq' on the cells X x P "
              "of the branch cover grown by `grow`; c2 = ||B|| by norm2_upper_nonneg")


def cell_b_upper(psi: PsiEnclosure, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Proven ``max ||d[psi_q']_ij / dq'||_2`` on each box of q', shape (n_boxes, n', n')."""
    gl, gh = psi.derivative(lo, hi, centered=True)        # (nb, k, i, j)
    mag = np.maximum(np.abs(gl), np.abs(gh))
    nb, nf = mag.shape[0], mag.shape[1]
    vec = mag.transpose(0, 2, 3, 1).reshape(nb * nf * nf, nf, 1)
    out = norm2_upper_nonneg(vec).reshape(nb, nf, nf)
    return np.where(np.isfinite(mag).all(axis=1), out, np.inf)


def gradient_norms(psi: PsiEnclosure, points: np.ndarray) -> np.ndarray:
    """``||d[psi_q']_ij / dq'||_2`` at points (N, n'), shape (N, n', n') (floats)."""
    d = psi.derivative_points(points)                     # (N, k, i, j)
    return np.sqrt(np.sum(d * d, axis=1))


def prove_b_actuated(robot: Any, cover: BranchCover, points: np.ndarray, grow: float = 0.0,
                     rel_gap: float = 0.01, max_boxes: int = 100_000,
                     max_time_s: float | None = None, psi: PsiEnclosure | None = None,
                     encloser: PassiveEnclosure | None = None, batch: int = 512) -> BBound:
    """Proven b_ij and c2 over the branch covered by ``cover``, cells grown by ``grow``.

    Args:
        robot: a closed-chain robot.
        cover: the cells of the branch (e.g. ``prove_c1_actuated(...).cover``).
        points: configurations q' on the branch (N, n') where the attained values are
            evaluated (e.g. the grid of :func:`~robocert.certifier.actuated_cover.sample_branch`).
        grow: growth of every cell in every coordinate (rad / m), >= r' for Lemma 5.2.
        rel_gap: relative gap of c2 at which the refinement stops.
        max_boxes, max_time_s: budget (cells bounded, wall time in s).
        psi, encloser: interval functions of the robot (built when not given).
        batch: most cells bisected per round.

    Returns:
        :class:`BBound`.
    """
    t0 = time.perf_counter()
    psi = psi or PsiEnclosure(robot)
    encloser = encloser or PassiveEnclosure(robot)
    att = gradient_norms(psi, points).max(axis=0)
    cells = cover
    b = cell_b_upper(psi, cells.lower - grow, cells.upper + grow)
    processed = len(cells)
    status = "converged"
    history: list[float] = []
    while True:
        b_up = b.max(axis=0)
        c2_up = float(norm2_upper_nonneg(np.maximum(b_up, att)[None])[0])
        c2_att = float(np.linalg.norm(att, 2))
        if c2_up <= c2_att * (1.0 + rel_gap):
            break
        # stalled: three rounds without 0.1 % of progress (the growth of the cells, not
        # their overestimation, then sets the gap)
        history.append(c2_up)
        stalled = len(history) > 3 and history[-1] > history[-4] * (1.0 - 1e-3)
        if stalled or processed >= max_boxes or (
                max_time_s is not None and time.perf_counter() - t0 > max_time_s):
            status = "budget"
            break
        # the cells within rel_gap / 2 of an entry's maximum, for entries with a gap
        loose = b_up > att * (1.0 + 0.5 * rel_gap)
        near = (b >= (b_up / (1.0 + 0.5 * rel_gap))[None]) & loose[None]
        score = np.where(near, b / np.maximum(b_up, 1e-300)[None], 0.0).max(axis=(1, 2))
        rows = np.flatnonzero(score > 0)
        if not rows.size:
            break
        rows = rows[np.argsort(-score[rows], kind="stable")[:batch]]
        half, centres = refine(robot, cells, rows, encloser)
        processed += len(half)
        good = np.isfinite(centres).all(axis=1)
        if good.any():
            att = np.maximum(att, gradient_norms(psi, centres[good]).max(axis=0))
        keep = np.setdiff1d(np.arange(len(cells)), rows)
        cells = cells.rows(keep).joined(half)
        b = np.concatenate([b[keep], cell_b_upper(psi, half.lower - grow,
                                                  half.upper + grow)])
    b_up = np.maximum(b.max(axis=0), att)
    b_up = np.where(np.isfinite(b_up), b_up, np.inf)
    c2_up = float(norm2_upper_nonneg(b_up[None])[0])
    c2_att = float(np.linalg.norm(att, 2))
    c2_up = max(c2_up, c2_att)
    proven = bool(np.isfinite(c2_up) and cover.n_failed == 0)
    gap = (c2_up - c2_att) / c2_att if c2_att > 0 else (0.0 if c2_up == 0 else np.inf)
    if gap > rel_gap and status == "converged":
        status = "budget"
    return BBound(upper=b_up, attained=att, c2_upper=c2_up, c2_attained=c2_att,
                  gap=float(gap), grow=float(grow), cells=len(cells),
                  boxes_processed=processed, proven=proven, status=status,
                  time_s=time.perf_counter() - t0)
