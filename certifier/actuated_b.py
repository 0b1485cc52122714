"""Proven b_ij (eq. 5.18) and c2 = ||B|| (eq. 5.17) over a cover of an assembly branch.

The Lipschitz argument of Lemma 5.2 of the Gunawardana thesis runs along segments from a
point q'_* of the manifold to points of the ball B_r'(q'_*).  With the branch covered by
cells X x P (:class:`robocert.certifier.actuated_cover.BranchCover`: every q' = sigma(q)
with q in X lies in X x P) and every point of the manifold in D' in some cell
(:mod:`robocert.certifier.branch_exclusion`), every such ball lies within 2-norm distance
``grow`` >= r' of a cell.  So

    b_ij = max over the cells of max ||d[psi_q']_ij / dq'||_2 within distance ``grow``

bounds ||d[psi_q']_ij / dq'|| on every segment the proof uses, and ``c2 = ||B||`` follows
(Lemma 2.4).  ``grow = 0`` gives the b_ij over the branch itself (the c2 of D' that the
seed defines).  Per cell (:func:`cell_b_upper`) the gradient is enclosed in interval
arithmetic (centred form, outward rounding) and its 2-norm bounded by
:func:`robocert.certifier.interval.norm2_upper_nonneg`; for ``grow > 0`` the smaller of

* the same bound on the cell grown by ``grow`` in every coordinate (the 2-norm ball lies
  in it), and
* the bound on the cell plus ``grow`` times a bound of ||d^2 [psi_q']_ij / dq'^2||_2 on the
  grown cell: f = ||grad [psi_q']_ij|| is Lipschitz there with that constant
  (``| ||a|| - ||b|| | <= ||a - b||`` and the mean value theorem for the gradient along the
  segment, which stays in the grown cell), so ``f(z + v) <= f(z) + ||v|| L``.

The cells that set an entry of B (within ``rel_gap / 2`` of its maximum, for the entries
with a gap) are bisected, all of them each round (their passive enclosure by Krawczyk
contraction), until ||B|| is within ``rel_gap`` of the value attained at points of the
branch, or the budget ends, or three rounds gain less than 0.1 % (the growth, not the
overestimation, then sets the gap).

Units: the b_ij are in 1/m for revolute coordinates and a constraint in metres (1/rad
per rad of q' otherwise), c2 likewise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.certifier.actuated_cover import ROW_CHUNK, BranchCover, in_row_chunks, refine
from robocert.certifier.branch_inverse import PsiEnclosure
from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.interval.rounding import _dn, _up
from robocert.certifier.krawczyk import PassiveEnclosure

__all__ = ["BBound", "prove_b_actuated", "cell_b_upper", "gradient_norms", "attained_near"]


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
        cover: the final cells (to start another growth from); its ``dropped`` cells and
            these tile the actuated box.
        bounds: the proven b_ij of each cell of ``cover`` within ``grow`` of it
            (:func:`cell_b_upper`), (cells, n', n').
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
    cover: BranchCover
    bounds: np.ndarray

    method = ("b_ij: interval enclosure (centred form) of d psi_q' / dq' on the cells X x P "
              "of the branch cover, within `grow` of them by the grown cells or the "
              "Hessian bound; c2 = ||B|| by norm2_upper_nonneg")


def _box_b_upper(psi: PsiEnclosure, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    gl, gh = psi.derivative(lo, hi, centered=True)        # (nb, k, i, j)
    mag = np.maximum(np.abs(gl), np.abs(gh))
    nb, nf = mag.shape[0], mag.shape[1]
    vec = mag.transpose(0, 2, 3, 1).reshape(nb * nf * nf, nf, 1)
    out = norm2_upper_nonneg(vec).reshape(nb, nf, nf)
    return np.where(np.isfinite(mag).all(axis=1), out, np.inf)


def cell_b_upper(psi: PsiEnclosure, lo: np.ndarray, hi: np.ndarray, grow: float = 0.0,
                 rows: int = ROW_CHUNK) -> np.ndarray:
    """Proven ``max ||d[psi_q']_ij / dq'||_2`` on each box of q' and within 2-norm distance
    ``grow`` (rad / m) of it (the two forms of the module docstring), (n_boxes, n', n').

    The boxes are bounded ``rows`` at a time (each on its own: bitwise the numbers of one
    evaluation of all), so that the interval temporaries do not grow with the cells."""
    return in_row_chunks(lambda a, b: _cell_b_block(psi, a, b, grow), lo, hi, rows=rows)


def _cell_b_block(psi: PsiEnclosure, lo: np.ndarray, hi: np.ndarray, grow: float
                  ) -> np.ndarray:
    """:func:`cell_b_upper` on one block of boxes."""
    b0 = _box_b_upper(psi, lo, hi)
    if grow <= 0.0:
        return b0
    glo, ghi = _dn(lo - grow), _up(hi + grow)
    with np.errstate(invalid="ignore", over="ignore"):
        ball = _up(b0 + _up(grow * psi.hessian_norm_upper(glo, ghi)))
    return np.fmin(_box_b_upper(psi, glo, ghi), np.where(np.isnan(ball), np.inf, ball))


def gradient_norms(psi: PsiEnclosure, points: np.ndarray, rows: int = ROW_CHUNK
                   ) -> np.ndarray:
    """``||d[psi_q']_ij / dq'||_2`` at points (N, n'), shape (N, n', n') (floats), ``rows``
    points at a time (bitwise the numbers of one evaluation of all)."""
    return in_row_chunks(lambda p: _norms_block(psi, p), np.atleast_2d(points), rows=rows)


def _norms_block(psi: PsiEnclosure, points: np.ndarray) -> np.ndarray:
    d = psi.derivative_points(points)                     # (N, k, i, j)
    return np.sqrt(np.sum(d * d, axis=1))


def attained_near(psi: PsiEnclosure, points: np.ndarray, grow: float = 0.0,
                  top: int = 8) -> np.ndarray:
    """Entrywise max of ``||d[psi_q']_ij / dq'||_2`` at points of the region the b_ij
    cover, (n', n'): the points (N, n') of the manifold and, for ``grow > 0``, for every
    entry and its ``top`` largest values z among them, the point ``z + grow u`` with u the
    unit gradient of that norm at z (its steepest ascent to the edge of the ball of
    radius ``grow`` about z)."""
    f = gradient_norms(psi, points)                        # (N, i, j)
    att = f.max(axis=0)
    if grow <= 0.0 or psi.d2psi is None or not len(points):
        return att
    nf = psi.n_full
    for e, (i, j) in enumerate(psi.curved):
        z = points[np.argsort(-f[:, i, j], kind="stable")[:top]]
        g = psi.derivative_points(z)[:, :, i, j]           # (top, n')
        h = np.asarray(psi.d2psi.f.map(len(z))(z.T)).T      # (top n', E n') blocks
        h = h.reshape(len(z), nf, -1, nf)[:, :, e, :]       # (top, n', n'), symmetric
        u = np.einsum("nkl,nl->nk", h, g)                   # ||g|| times the gradient
        norm = np.linalg.norm(u, axis=1, keepdims=True)
        ok = norm[:, 0] > 0.0
        if ok.any():
            shifted = z[ok] + grow * u[ok] / norm[ok]
            att[i, j] = max(att[i, j], float(gradient_norms(psi, shifted)[:, i, j].max()))
    return att


def prove_b_actuated(robot: Any, cover: BranchCover, points: np.ndarray, grow: float = 0.0,
                     rel_gap: float = 0.01, max_boxes: int = 100_000,
                     max_time_s: float | None = None, psi: PsiEnclosure | None = None,
                     encloser: PassiveEnclosure | None = None, batch: int | None = None
                     ) -> BBound:
    """Proven b_ij and c2 over the branch covered by ``cover``, cells grown by ``grow``.

    Args:
        robot: a closed-chain robot.
        cover: the cells of the branch (e.g. ``prove_c1_actuated(...).cover``).
        points: configurations q' on the branch in D' (N, n') where the attained values
            are evaluated (:func:`attained_near`; e.g. the grid of
            :func:`~robocert.certifier.actuated_cover.sample_branch`), with the centres of
            the bisected cells whose passive part lies in the cover's passive box.
        grow: growth of every cell in every coordinate (rad / m), >= r' for Lemma 5.2.
        rel_gap: relative gap of c2 at which the refinement stops.
        max_boxes, max_time_s: budget (cells bounded, wall time in s).
        psi, encloser: interval functions of the robot (built when not given).
        batch: most cells bisected per round (default: all that set an entry).

    Returns:
        :class:`BBound`.
    """
    t0 = time.perf_counter()
    psi = psi or PsiEnclosure(robot)
    encloser = encloser or PassiveEnclosure(robot)
    att = attained_near(psi, points, grow)
    cells = cover
    b = cell_b_upper(psi, cells.lower, cells.upper, grow)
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
        if half.box_lower is not None:
            good[good] = np.all((centres[good, robot.n:] >= half.box_lower)
                                & (centres[good, robot.n:] <= half.box_upper), axis=1)
        if good.any():
            att = np.maximum(att, attained_near(psi, centres[good], grow))
        keep = np.setdiff1d(np.arange(len(cells)), rows)
        cells = cells.rows(keep).joined(half)
        b = np.concatenate([b[keep], cell_b_upper(psi, half.lower, half.upper, grow)])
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
                  time_s=time.perf_counter() - t0, cover=cells, bounds=b)
