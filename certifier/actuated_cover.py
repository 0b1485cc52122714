"""The constraint manifold of a closed chain covered by boxes of the actuated coordinates.

On an assembly branch the manifold phi(q') = 0 is the graph q' = sigma(q) = (q, p(q)) of
the passive coordinates over the actuated ones (eq. 4.7 of the Gunawardana thesis), so it
is n-dimensional whatever n' is.  This module samples and bounds it through q only:

* :func:`sample_branch`: a grid over the box of q, sigma at every grid point by Newton's
  method continued outward from the branch's reference (each ring of the grid starts from
  the solutions of the ring inside it);
* :func:`cover_branch`: the box of q split into cells, and on every cell X a proven
  enclosure P of p over X with uniqueness on a box around it
  (:class:`robocert.certifier.krawczyk.PassiveEnclosure`); cells where the proof fails are
  bisected;
* :func:`prove_c1_actuated`: best-first branch and bound over the cells for
  c1 = max ||psi_q'^{-1}||_2 on the branch (Definition 5.1; psi_q' of eq. 4.6), bounding
  the inverse on X x P (:func:`robocert.certifier.branch_inverse.inverse_norm_upper`),
  bisecting the cells whose bound is
  above the best sampled value and enclosing p on the halves by contraction;
* :func:`in_row_chunks`: the per-cell bounds evaluated :data:`ROW_CHUNK` cells at a time
  (bitwise the same numbers, memory bounded whatever the number of cells), by the search
  and by the proof check alike.

The result covers the branch of the reference over the box of q (optionally only its part
inside a box of the passive coordinates: the cells dropped because their branch misses it
are kept in :attr:`BranchCover.dropped`, so that with the others they tile the box of q
for the recorded proof); that a box D' holds no other solution of
phi = 0 is proven separately, on the uncut cover, by
:func:`robocert.certifier.branch_exclusion.prove_single_branch`.  Its cost grows
with n, not n': a 9-coordinate Delta robot needs 3-D grids only.  The b_ij of eq. 5.18 and
c2 over the same cells are :mod:`robocert.certifier.actuated_b`.

Units: radians for revolute coordinates, metres for prismatic ones.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.certifier.branch_inverse import PsiEnclosure, inverse_norm_upper
from robocert.certifier.krawczyk import PassiveEnclosure
from robocert.certifier.manifold import inverse_norms
from robocert.dynamics.sigma import newton_batch, newton_continuation

__all__ = ["BranchSample", "BranchCover", "C1Bound", "sample_branch", "cover_branch",
           "restrict_cover", "refine", "prove_c1_actuated", "inverse_norm_upper",
           "PsiEnclosure", "grid_counts", "CUT_CONTRACTIONS", "ROW_CHUNK", "in_row_chunks"]

#: Krawczyk steps of the contraction of X x (P ∩ box) by which :func:`restrict_cover`
#: drops a cell (an empty result: its branch has no point in the box).
CUT_CONTRACTIONS = 3
#: Rows (cells, boxes or points) per evaluation of the per-row bounds of an actuated
#: cover (:func:`in_row_chunks`), so that their temporaries do not grow with the cells:
#: about 120 kB per cell for the b_ij of the spatial Delta (n' = 9) within a growth
#: (:func:`robocert.certifier.actuated_b.cell_b_upper`), 250 MB a chunk.
ROW_CHUNK = 2048
#: Cells x grid points per step of the search of each cell's nearest grid point in
#: :func:`cover_branch` (about 100 MB per temporary of 3 actuated coordinates).
_NEAR_PAIRS = 1 << 22


def in_row_chunks(fn: Callable[..., Any], *arrays: np.ndarray, rows: int = ROW_CHUNK,
                  mapper: Callable[[Callable[..., Any], list[tuple[np.ndarray, ...]]],
                                   list[Any]] | None = None) -> Any:
    """``fn(*arrays)`` evaluated on at most ``rows`` rows (leading axis) at a time, its
    outputs (an array or a tuple of arrays) concatenated along the rows.

    When ``fn`` bounds each row on its own (the interval enclosures and point evaluations
    of the cells here), the numbers are bitwise those of one call, and the temporaries
    are those of ``rows`` rows.  ``mapper(fn, chunks)`` evaluates ``fn`` on each chunk
    (a tuple of row blocks of the arrays) and returns the outputs in order (default: one
    after the other in this process)."""
    n = arrays[0].shape[0]
    if n <= rows:
        return fn(*arrays)
    chunks = [tuple(a[s:s + rows] for a in arrays) for s in range(0, n, rows)]
    parts = [fn(*c) for c in chunks] if mapper is None else mapper(fn, chunks)
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(part) for part in zip(*parts, strict=True))
    return np.concatenate(parts)


# ------------------------------------------------------------------------------ samples
@dataclass(frozen=True)
class BranchSample:
    """sigma(q) on a grid of the actuated box, on the branch of the reference.

    Attributes:
        q_full: (N, n') configurations q' = sigma(q) (rows where Newton failed dropped).
        inv_norm: ``||psi_q'^{-1}||_2`` at each, (N,).
        n_grid: grid points per actuated coordinate.
        n_failed: grid points where Newton did not converge.
    """

    q_full: np.ndarray
    inv_norm: np.ndarray
    n_grid: int
    n_failed: int


def _branch_start(robot: Any, q: np.ndarray, reference: np.ndarray | None) -> np.ndarray:
    ref = robot.reference if reference is None else np.asarray(reference, dtype=float)
    return newton_continuation(robot, q, ref).q_full


def sample_branch(robot: Any, lower: Any, upper: Any, n_grid: int = 21,
                  reference: Any = None, tol: float = 1e-12) -> BranchSample:
    """sigma on an ``n_grid^n`` grid of the box ``lower <= q <= upper`` (ends included).

    The centre point is solved by Newton continuation from ``reference`` (default: the
    robot's), then ring k of the grid (Chebyshev index distance k from the centre) by
    vectorised Newton from the neighbouring point of ring k - 1.

    Args:
        robot: a closed-chain robot.
        lower, upper: the actuated box (n,), rad / m.
        n_grid: grid points per coordinate (odd numbers put a point at the centre).
        reference: a configuration q' (n') on the branch.
        tol: residual of psibar below which Newton counts as converged.
    """
    n = robot.n
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    axes = [np.linspace(lower[k], upper[k], n_grid) for k in range(n)]
    idx = np.array(list(itertools.product(range(n_grid), repeat=n)), dtype=int)
    q = np.array([[axes[k][i[k]] for k in range(n)] for i in idx]).reshape(-1, n)
    mid = n_grid // 2
    ring = np.max(np.abs(idx - mid), axis=1)
    qf = np.full((len(q), robot.n_full), np.nan)
    ok = np.zeros(len(q), dtype=bool)
    c = int(np.flatnonzero(ring == 0)[0])
    qf[c] = _branch_start(robot, q[c], reference)
    ok[c] = True
    for d in range(1, int(ring.max()) + 1):
        rows = np.flatnonzero(ring == d)
        parent = np.clip(idx[rows] - mid, -(d - 1), d - 1) + mid
        prow = np.ravel_multi_index(parent.T, (n_grid,) * n)  # product order = C order
        good = ok[prow]
        rows, prow = rows[good], prow[good]
        start = qf[prow].copy()
        start[:, :n] = q[rows]
        res = newton_batch(robot, q[rows], start, tol=tol, max_iter=30)
        qf[rows] = res.q_full
        ok[rows] = res.converged
    pts = qf[ok]
    return BranchSample(q_full=pts, inv_norm=inverse_norms(robot, pts), n_grid=n_grid,
                        n_failed=int((~ok).sum()))


# -------------------------------------------------------------------------------- cover
@dataclass
class BranchCover:
    """Cells X of the actuated box with proven passive enclosures P (rows of arrays).

    For every q of ``[x_lower[k], x_upper[k]]`` the branch's passive coordinates p(q) are the
    unique solution of phi(q, p) = 0 in ``[unique_lower[k], unique_upper[k]]`` and lie in
    ``[p_lower[k], p_upper[k]]``.  With a passive box (``box_lower``, ``box_upper``) only
    the branch points inside it count: cells whose P misses it are dropped, and
    :attr:`lower`, :attr:`upper` give the cells X x (P ∩ box).

    Attributes:
        x_lower, x_upper: (K, n); p_lower, p_upper, unique_lower, unique_upper: (K, n' - n).
        cell: (K,) the row of the cell of :func:`cover_branch` (before any cut or
            bisection) that each cell lies in, whose box U it keeps.
        box_lower, box_upper: the passive box (n' - n,), or None.
        n_failed: cells left where Krawczyk's test failed at the smallest width (their
            part of the branch is not covered: any bound over the cover is then not proven).
        n_outside: cells dropped because their enclosure misses the passive box.
        dropped: the cells :func:`restrict_cover` dropped on the way to this cover (their
            branch has no point in the passive box), kept for the proofs; None if none.
    """

    x_lower: np.ndarray
    x_upper: np.ndarray
    p_lower: np.ndarray
    p_upper: np.ndarray
    unique_lower: np.ndarray
    unique_upper: np.ndarray
    cell: np.ndarray
    box_lower: np.ndarray | None = None
    box_upper: np.ndarray | None = None
    n_failed: int = 0
    n_outside: int = 0
    dropped: BranchCover | None = None

    @property
    def lower(self) -> np.ndarray:
        """Lower ends of the cells X x (P ∩ box) in q' (K, n')."""
        p = self.p_lower if self.box_lower is None else np.maximum(self.p_lower,
                                                                    self.box_lower)
        return np.hstack([self.x_lower, p])

    @property
    def upper(self) -> np.ndarray:
        """Upper ends of the cells X x (P ∩ box) in q' (K, n')."""
        p = self.p_upper if self.box_upper is None else np.minimum(self.p_upper,
                                                                    self.box_upper)
        return np.hstack([self.x_upper, p])

    def rows(self, index: Any) -> BranchCover:
        """The cells ``index`` (integer or boolean array) as a cover (with the same
        dropped cells)."""
        return BranchCover(*(getattr(self, f)[index] for f in _ROW_FIELDS),
                           box_lower=self.box_lower, box_upper=self.box_upper,
                           n_failed=self.n_failed, n_outside=self.n_outside,
                           dropped=self.dropped)

    def joined(self, other: BranchCover) -> BranchCover:
        """This cover's cells followed by those of ``other`` (same passive box), and
        their dropped cells likewise."""
        return BranchCover(*(np.concatenate([getattr(self, f), getattr(other, f)])
                             for f in _ROW_FIELDS),
                           box_lower=self.box_lower, box_upper=self.box_upper,
                           n_failed=self.n_failed, n_outside=self.n_outside,
                           dropped=_join(self.dropped, other.dropped))

    def __len__(self) -> int:
        return len(self.x_lower)


_ROW_FIELDS = ("x_lower", "x_upper", "p_lower", "p_upper", "unique_lower", "unique_upper",
               "cell")


def _join(a: BranchCover | None, b: BranchCover | None) -> BranchCover | None:
    """The cells of both (either may be None)."""
    if a is None or b is None:
        return b if a is None else a
    return a.joined(b)


def grid_counts(lower: np.ndarray, upper: np.ndarray, width: float) -> np.ndarray:
    """Cells per coordinate of the regular partition of :func:`cover_branch`, (n,): edges
    ``np.linspace(lower[k], upper[k], counts[k] + 1)``, sides at most ``width``."""
    return np.maximum(1, np.ceil((upper - lower) / width - 1e-9).astype(int))


def _cells(lower: np.ndarray, upper: np.ndarray, width: float
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A regular partition of the box into cells of side at most ``width``."""
    counts = grid_counts(lower, upper, width)
    edges = [np.linspace(lower[k], upper[k], counts[k] + 1) for k in range(len(lower))]
    idx = np.array(list(itertools.product(*[range(c) for c in counts])), dtype=int)
    lo = np.array([[edges[k][i[k]] for k in range(len(lower))] for i in idx])
    hi = np.array([[edges[k][i[k] + 1] for k in range(len(lower))] for i in idx])
    return lo, hi, counts


def _solve_points(robot: Any, q: np.ndarray, start_p: np.ndarray) -> tuple[np.ndarray, ...]:
    start = np.hstack([q, start_p])
    res = newton_batch(robot, q, start, tol=1e-12, max_iter=30)
    return res.q_full, res.converged


def _guess(robot: Any, lo: np.ndarray, hi: np.ndarray, start_p: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hull of sigma at the corners and centre of each cell (Newton from start_p)."""
    n = lo.shape[1]
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=n)) + [[0.5] * n])
    q = (lo[:, None, :] + corners[None] * (hi - lo)[:, None, :]).reshape(-1, n)
    qf, ok = _solve_points(robot, q, np.repeat(start_p, len(corners), axis=0))
    p = qf[:, n:].reshape(len(lo), len(corners), -1)
    ok = ok.reshape(len(lo), len(corners)).all(axis=1)
    return p.min(axis=1), p.max(axis=1), ok, qf.reshape(len(lo), len(corners), -1)[:, -1]


def cover_branch(robot: Any, lower: Any, upper: Any, cell_width: float,
                 reference: Any = None, passive_lower: Any = None, passive_upper: Any = None,
                 min_width: float | None = None, encloser: PassiveEnclosure | None = None
                 ) -> tuple[BranchCover, BranchSample]:
    """Cover the branch of ``reference`` over the actuated box by proven cells.

    The box is split into cells of side at most ``cell_width``; on each, sigma is solved at
    the corners and the centre (starting from the grid of :func:`sample_branch`) and
    :meth:`PassiveEnclosure.prove` runs from their hull.  Cells where it fails are
    bisected along their widest coordinate down to ``min_width`` (default cell_width / 16).

    Args:
        robot: a closed-chain robot.
        lower, upper: the actuated box (n,), rad / m.
        cell_width: initial side of the cells (rad / m).
        reference: q' on the branch (default the robot's reference).
        passive_lower, passive_upper: optional box of the passive coordinates: cells whose
            enclosure misses it are dropped, the others' enclosures are cut to it.
        min_width: smallest side of a cell before a failure is given up.
        encloser: a :class:`PassiveEnclosure` of the robot (built when not given).

    Returns:
        (cover, sample): the cells and the grid samples of the cell corners.
    """
    n = robot.n
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    encloser = encloser or PassiveEnclosure(robot)
    min_width = cell_width / 16.0 if min_width is None else min_width
    lo, hi, counts = _cells(lower, upper, cell_width)
    sample = sample_branch(robot, lower, upper, n_grid=max(3, int(counts.max()) + 1),
                           reference=reference)
    # start of each cell: the sampled point nearest to its centre
    centre = 0.5 * (lo + hi)
    grid = sample.q_full[None, :, :n]
    near = in_row_chunks(lambda c: np.argmin(np.linalg.norm(c[:, None, :] - grid, axis=2),
                                             axis=1),
                         centre, rows=max(1, _NEAR_PAIRS // max(1, grid.shape[1])))
    start = sample.q_full[near, n:]
    done: list[tuple[np.ndarray, ...]] = []
    failed = 0
    while len(lo):
        g_lo, g_hi, ok, _ = _guess(robot, lo, hi, start)
        res = encloser.prove(lo[ok], hi[ok], g_lo[ok], g_hi[ok])
        good = res.proven
        idx = np.flatnonzero(ok)
        done.append((lo[idx[good]], hi[idx[good]], res.lower[good], res.upper[good],
                     res.unique_lower[good], res.unique_upper[good]))
        bad = np.concatenate([np.flatnonzero(~ok), idx[~good]])
        small = np.max(hi[bad] - lo[bad], axis=1) <= min_width
        failed += int(small.sum())
        bad = bad[~small]
        axis = np.argmax(hi[bad] - lo[bad], axis=1)
        mid = 0.5 * (lo[bad, axis] + hi[bad, axis])
        rows = np.arange(len(bad))
        lo1, hi1 = lo[bad].copy(), hi[bad].copy()
        hi1[rows, axis] = mid
        lo2, hi2 = lo[bad].copy(), hi[bad].copy()
        lo2[rows, axis] = mid
        start = np.vstack([start[bad], start[bad]])
        lo, hi = np.vstack([lo1, lo2]), np.vstack([hi1, hi2])
    parts = [np.vstack([d[k] for d in done]) for k in range(6)]
    cover = BranchCover(*parts, cell=np.arange(len(parts[0])), n_failed=failed)
    return restrict_cover(cover, passive_lower, passive_upper, encloser), sample


def restrict_cover(cover: BranchCover, p_lower: Any, p_upper: Any,
                   encloser: PassiveEnclosure | None = None) -> BranchCover:
    """The cover restricted to a box of the passive coordinates (the cover itself when no
    box is given).

    A cell is dropped when its P misses the box or, given ``encloser``, when the Krawczyk
    contraction of X x (P ∩ box) is empty: every zero of phi in X x (P ∩ box) stays in the
    contraction, so the cell's branch then has no point inside the box.  The dropped
    cells join :attr:`BranchCover.dropped`.
    """
    if p_lower is None or p_upper is None:
        return cover
    bl = np.asarray(p_lower, dtype=float)
    bh = np.asarray(p_upper, dtype=float)
    cut_lo, cut_hi = np.maximum(cover.p_lower, bl), np.minimum(cover.p_upper, bh)
    keep = (cut_lo <= cut_hi).all(axis=1)
    partial = np.flatnonzero(keep & ~((cover.p_lower >= bl) & (cover.p_upper <= bh)).all(axis=1))
    if encloser is not None and partial.size:
        *_, empty, _ = encloser.contract(cover.x_lower[partial], cover.x_upper[partial],
                                         cut_lo[partial], cut_hi[partial],
                                         max_iter=CUT_CONTRACTIONS)
        keep[partial[empty]] = False
    out = cover.rows(keep)
    out.box_lower, out.box_upper = bl, bh
    out.n_outside = cover.n_outside + int((~keep).sum())
    if not keep.all():
        gone = cover.rows(~keep)
        gone.dropped = None
        out.dropped = _join(cover.dropped, gone)
    return out


def _inside(points: np.ndarray, lower: Any, upper: Any) -> np.ndarray:
    if lower is None or upper is None:
        return np.ones(len(points), dtype=bool)
    return np.all((points >= np.asarray(lower)) & (points <= np.asarray(upper)), axis=1)


# ----------------------------------------------------------------------------------- c1
@dataclass(frozen=True)
class C1Bound:
    """c1 over the branch: proven ``upper`` and ``attained`` at a sampled ``witness``.

    Attributes:
        attained: largest ``||psi_q'^{-1}||_2`` at a point of the branch found (grid
            samples and cell centres), dimensionless for revolute coordinates.
        upper: proven bound over every cell left (+inf when a cell has no finite bound or
            the cover has failed cells; ``proven`` is then False).
        witness: the q' of ``attained``.
        gap: (upper - attained) / attained.
        proven: the bound covers the whole branch over the box and is finite.
        cells: cells of the final cover; boxes_processed: cells bounded in all.
        time_s: wall time (s); status: ``"converged"`` (gap reached) or ``"budget"``.
        cover: the final cells (with their P), to reuse for the b_ij; its ``dropped``
            cells and these tile the actuated box.
        bounds: the proven bound of each cell of ``cover`` (:func:`inverse_norm_upper`).
    """

    attained: float
    upper: float
    witness: np.ndarray
    gap: float
    proven: bool
    cells: int
    boxes_processed: int
    time_s: float
    status: str
    cover: BranchCover
    bounds: np.ndarray

    method = ("branch and bound over cells of the actuated coordinates; Krawczyk enclosure "
              "of the passive coordinates per cell; inverse_norm_upper of psi_q' on X x P")


def _split(lo: np.ndarray, hi: np.ndarray, scale: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Halves of each box along its widest (scaled) coordinate: (lo, hi, parent row)."""
    axis = np.argmax((hi - lo) / scale, axis=1)
    rows = np.arange(len(lo))
    mid = 0.5 * (lo[rows, axis] + hi[rows, axis])
    lo1, hi1, lo2, hi2 = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    hi1[rows, axis] = mid
    lo2[rows, axis] = mid
    return np.vstack([lo1, lo2]), np.vstack([hi1, hi2]), np.concatenate([rows, rows])


def refine(robot: Any, cover: BranchCover, rows: np.ndarray, encloser: PassiveEnclosure
           ) -> tuple[BranchCover, np.ndarray]:
    """Bisect the cells ``rows`` of ``cover``; the halves' P by Krawczyk contraction.

    A half inherits the parent's uniqueness box U (p(q) is the only zero in U for q in the
    parent, hence in the half), and ``P <- K(X, P) ∩ P`` from the parent's P keeps it.

    Returns:
        (halves, centres): a :class:`BranchCover` of the 2 len(rows) halves and sigma at
        their centres (NaN rows where Newton failed or left U).
    """
    n = robot.n
    scale = np.maximum(cover.x_upper - cover.x_lower, 1e-300).max(axis=0)
    xl, xh, parent = _split(cover.x_lower[rows], cover.x_upper[rows], scale)
    src = rows[parent]
    pl, ph, empty, _ = encloser.contract(xl, xh, cover.p_lower[src], cover.p_upper[src],
                                         max_iter=4)
    keep = ~empty
    half = BranchCover(xl[keep], xh[keep], pl[keep], ph[keep], cover.unique_lower[src[keep]],
                       cover.unique_upper[src[keep]], cover.cell[src[keep]],
                       n_failed=cover.n_failed, n_outside=cover.n_outside)
    half = restrict_cover(half, cover.box_lower, cover.box_upper, encloser)
    qc = 0.5 * (half.x_lower + half.x_upper)
    qf, ok = _solve_points(robot, qc, 0.5 * (half.p_lower + half.p_upper))
    ok &= np.all((qf[:, n:] >= half.unique_lower) & (qf[:, n:] <= half.unique_upper), axis=1)
    qf[~ok] = np.nan
    return half, qf


def prove_c1_actuated(robot: Any, lower: Any, upper: Any, rel_gap: float = 0.01,
                      cell_width: float | None = None, reference: Any = None,
                      passive_lower: Any = None, passive_upper: Any = None,
                      max_boxes: int = 200_000, max_time_s: float | None = None,
                      batch: int = 256, initial: tuple[BranchCover, BranchSample] | None = None,
                      encloser: PassiveEnclosure | None = None) -> C1Bound:
    """Proven c1 >= max ||psi_q'(sigma(q))^{-1}||_2 over the actuated box (Definition 5.1).

    Best-first branch and bound over the cells of :func:`cover_branch`: the cells with the
    largest bound are bisected (:func:`refine`) until the largest bound is within
    ``rel_gap`` of the best value attained; a cell whose bound is at most the incumbent is
    dropped (it cannot hold a larger value).  The proven bound is the larger of the
    incumbent and the largest bound of the cells left.

    Args:
        robot: a closed-chain robot.
        lower, upper: the actuated box (n,), rad / m.
        rel_gap: relative gap at which the search stops.
        cell_width: initial side of the cells (default: the box's largest side / 8).
        reference: q' on the branch (default the robot's reference).
        passive_lower, passive_upper: optional passive box (only the branch inside it).
        max_boxes, max_time_s: budget (cells bounded, wall time in s).
        batch: cells bisected per step.
        initial: the cover and the samples to start from, as :func:`cover_branch` gives
            them for these arguments (computed when not given).
        encloser: a :class:`PassiveEnclosure` of the robot (built when not given).

    Returns:
        :class:`C1Bound`.
    """
    t0 = time.perf_counter()
    n = robot.n
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    width = float(np.max(upper - lower)) / 8.0 if cell_width is None else cell_width
    encloser = encloser or PassiveEnclosure(robot)
    psi = PsiEnclosure(robot)
    cover, sample = initial or cover_branch(robot, lower, upper, width, reference,
                                            passive_lower, passive_upper, encloser=encloser)
    keep = _inside(sample.q_full[:, n:], passive_lower, passive_upper)
    inv = np.where(keep, sample.inv_norm, -np.inf)
    best = int(np.argmax(inv))
    incumbent, witness = float(inv[best]), sample.q_full[best]
    ub = in_row_chunks(lambda rows: inverse_norm_upper(psi, encloser, cover.rows(rows)),
                       np.arange(len(cover)))
    processed = len(cover)
    store: list[BranchCover] = []
    values: list[np.ndarray] = []             # the bounds of each block of the store
    heap: list[tuple[float, int, int]] = []   # (-bound, block, row): the live cells
    retired: list[tuple[int, int]] = []       # (block, row): leaves no longer searched

    def add(c: BranchCover, b: np.ndarray) -> None:
        store.append(c)
        values.append(b)
        for i, v in enumerate(b):
            heapq.heappush(heap, (-float(v), len(store) - 1, i))

    add(cover, ub)
    status = "converged"
    while heap:
        if -heap[0][0] <= incumbent * (1.0 + rel_gap):
            break
        if processed >= max_boxes or (max_time_s is not None
                                      and time.perf_counter() - t0 > max_time_s):
            status = "budget"
            break
        picked = [heapq.heappop(heap) for _ in range(min(batch, len(heap)))]
        retired += [(k, i) for v, k, i in picked if -v <= incumbent]
        picked = [(v, k, i) for v, k, i in picked if -v > incumbent]
        if not picked:
            continue
        group = _gather([(store[k], i) for _, k, i in picked], cover)
        half, centres = refine(robot, group, np.arange(len(group)), encloser)
        processed += len(half)
        good = np.isfinite(centres).all(axis=1)
        good[good] = _inside(centres[good, n:], passive_lower, passive_upper)
        if good.any():
            vals = inverse_norms(robot, centres[good])
            j = int(np.argmax(vals))
            if vals[j] > incumbent:
                incumbent, witness = float(vals[j]), centres[good][j]
        b = inverse_norm_upper(psi, encloser, half)
        add(half, b)
    top = -heap[0][0] if heap else -np.inf
    upper_c1 = max(top, incumbent)
    proven = bool(np.isfinite(upper_c1) and cover.n_failed == 0)
    if not proven:
        upper_c1 = np.inf
    final = retired + [(k, i) for _, k, i in heap]
    leaves = _gather([(store[k], i) for k, i in final], cover)
    for block in store:
        leaves.dropped = _join(leaves.dropped, block.dropped)
    gap = (upper_c1 - incumbent) / incumbent if incumbent > 0 else np.inf
    if gap > rel_gap and status == "converged":
        status = "budget"
    return C1Bound(attained=incumbent, upper=float(upper_c1), witness=witness, gap=float(gap),
                   proven=proven, cells=len(leaves), boxes_processed=processed,
                   time_s=time.perf_counter() - t0, status=status, cover=leaves,
                   bounds=np.array([values[k][i] for k, i in final], dtype=float))


def _gather(items: list[tuple[BranchCover, int]], like: BranchCover) -> BranchCover:
    """The cells ``(cover, row)`` as one cover with the passive box of ``like`` (no
    dropped cells)."""
    if not items:
        out = like.rows(np.zeros(0, dtype=int))
        out.dropped = None
        return out
    fields = [np.array([getattr(c, f)[i] for c, i in items]) for f in _ROW_FIELDS]
    return BranchCover(*fields, box_lower=like.box_lower, box_upper=like.box_upper,
                       n_failed=like.n_failed, n_outside=like.n_outside)
