"""Proof that a box D' holds no solution of phi(q') = 0 off a covered assembly branch.

Definition 5.1 of the Gunawardana thesis takes c1 over every point of the manifold
phi(q') = 0 inside the box D', and the b_ij of eq. 5.18 over balls about such points.  A
cover of the actuated coordinates (:func:`robocert.certifier.actuated_cover.cover_branch`)
proves, on every cell X of the actuated part D'_q of D', a passive box P_X and a box
U_X ⊇ P_X such that for every q in X, phi(q, .) has exactly one zero p_X(q) in U_X, and
it lies in P_X (:class:`robocert.certifier.krawczyk.PassiveEnclosure`).  Bounds over the
cells X x (P_X ∩ D'_p) hold on that branch.  This module proves that there is nothing
else: with D'_p the passive part of D',

    (E)  for every cell X, every q in X and every p in D'_p with phi(q, p) = 0: p = p_X(q).

The cells cover D'_q, so (E) puts every point of the manifold in D' into a cell
X x (P_X ∩ D'_p): the bounds of the cells are bounds over the manifold in D', and the
manifold in D' is the graph of one function of q (where two cells meet, both zeros lie
in D'_p and are equal by (E)), so neighbouring cells continue one branch.

Proof of (E), cell by cell.  The sub-boxes are X' x S with X' ⊆ X a sub-box of the cell
and S ⊆ D'_p.  X' keeps the cell's U_X (p_X(q) is the only zero in U_X for q in X') and
gets a P' ⊆ P_X by Krawczyk contraction from P_X (which keeps p_X(q) for q in X'); at the
start X' = X, P' = P_X and S = D'_p.  A sub-box is cleared (S holds no zero of
phi(q, .) other than p_X(q), for every q in X') by the first rule that applies:

1. **inside**: S ⊆ U_X.  Any zero in S lies in U_X, where p_X(q) is the only one.
2. **excluded**: 0 is not in the interval enclosure of phi over X' x S (centred form
   intersected with the natural one, outward rounding): no zero at all.
3. **Krawczyk**: K = K(X', S) (the operator of :mod:`robocert.certifier.krawczyk`, with
   the actuated box as parameter).  Every zero in X' x S lies in K, so ``K ∩ S = ∅``
   clears S and otherwise S is replaced by ``S ∩ K`` (nothing is lost).  If K lies in the
   interior of S, phi(q, .) has exactly one zero in S for each q in X': when ``P' ⊆ S``
   it is p_X(q) (S is cleared); when ``S ∩ P' = ∅`` it is not p_X(q) (which lies in P'),
   so **D' holds a second solution for every q in X'** and the proof ends, refused.
4. **regular**: the passive Jacobian phi_p is regular on X' x H, H the hull of S ∪ P'.
   Then phi(q, .) is injective on the convex H for each q in X': for a, b in H,
   ``phi(q, a) - phi(q, b) = J (a - b)`` with row i of J the gradient of phi_i at a point
   of the segment (mean value theorem per row), so J lies in the interval enclosure of
   phi_p on X' x H and is nonsingular.  p_X(q) is a zero in H, hence the only one, and S
   (⊆ H) holds no other.  Regularity: with C the float inverse of the midpoint of the
   enclosure (any real matrix will do) and M ≥ |I - C J| entrywise for every J of the
   enclosure (outward rounding), a float vector u > 0 with ``M u < u`` (checked with the
   product rounded up, Higham's gamma_k) gives rho(M) < 1 (Collatz-Wielandt), so
   ``C J v = 0`` implies ``|v| <= M |v|``, hence ``v = 0``: every J is nonsingular.
   (Rule 3's interior test implies regularity on X' x S; rule 4 is needed where S is not
   a neighbourhood of its zero.)

A sub-box no rule clears is bisected at the midpoint of the coordinate, actuated or
passive, of the largest smear (``max_i |d phi_i / dq'_j| width_j``) of the centred
enclosure.  Every round of bisection, Newton's method runs from the centres of the
smallest sub-boxes left (probes); a zero it finds in D'_p outside U_X is enclosed by the
Krawczyk operator at the point q (the centre of X'); an enclosure inside D'_p and
disjoint from P' proves a second solution there.  The centre of X' is an interior point
of X, which no other cell holds, so such a solution is a point of the manifold in D' that
no cell covers.  The proof ends

* proven when every sub-box of every cell is cleared;
* refused with a proven second solution (rule 3 or a probe) and its witness;
* refused when a sub-box narrower than ``min_width`` (rad / m) stays uncleared (a zero
  where phi_p is singular, or a solution on the boundary of D'), naming where;
* refused when the budget of sub-boxes (:data:`EXCLUSION_MAX_BOXES` times
  ``ROBOCERT_BUDGET_SCALE``) is spent, saying how many were left: never a silent pass.

It also refuses when the cover has failed cells (a part of D'_q without a proven P) or
is not a partition of the actuated box (cells outside it, or volumes not summing to it).
A proven result keeps every sub-box it processed, cleared (with its rule) or bisected
(with the coordinate), as :class:`ExclusionNodes`: the proof that
:mod:`robocert.certifier.proof_check_actuated` verifies again without searching.

Units: radians for revolute coordinates, metres for prismatic ones; phi in metres.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.budget import budget_scale
from robocert.certifier.interval.matrix import _matmul_up_nonneg
from robocert.certifier.krawczyk import (
    PassiveEnclosure,
    _identity_minus_product,
    _inverse_or_nan,
)
from robocert.certifier.manifold import revolute_mask
from robocert.dynamics.sigma import newton_batch

__all__ = ["ExclusionResult", "ExclusionNodes", "prove_single_branch", "phi_p_regular",
           "EXCLUSION_MAX_BOXES", "PROVEN", "SECOND_BRANCH", "UNRESOLVED", "BUDGET",
           "BAD_COVER", "RULES"]

#: Most sub-boxes of D'_p (all cells together) before ROBOCERT_BUDGET_SCALE.
EXCLUSION_MAX_BOXES = 2_000_000
#: Outcomes (``ExclusionResult.status``).
PROVEN = "proven"
SECOND_BRANCH = "second branch"
UNRESOLVED = "unresolved"
BUDGET = "budget"
BAD_COVER = "incomplete cover"
#: The rules that clear a sub-box, in the order they are tried.
RULES = ("inside", "excluded", "krawczyk", "regular")


@dataclass(frozen=True)
class ExclusionNodes:
    """Every sub-box a proof processed (rows), the nodes of its bisection trees (one per
    cell, rooted at X x D'_p), with what is needed to verify them again
    (:mod:`robocert.certifier.proof_check_actuated`).

    Attributes:
        cell: (L,) the row of the cover's cell each sub-box lies in (its U).
        x_lower, x_upper: (L, n) the sub-cell X'; p_lower, p_upper: (L, n' - n) its P'.
        s_lower, s_upper: (L, n' - n) the sub-box S of D'_p as it entered its round
            (before its Krawczyk contraction).
        rule: (L,) the index in :data:`RULES` of the rule that cleared it; -1 for a
            sub-box bisected.
        split: (L,) for a sub-box bisected, the coordinate of q' halved (0..n-1
            actuated, then passive) of X' x S' with S' = S ∩ K(X', S) where the Krawczyk
            operator is finite (else S); its halves are rows too.  -1 for one cleared.
    """

    cell: np.ndarray
    x_lower: np.ndarray
    x_upper: np.ndarray
    p_lower: np.ndarray
    p_upper: np.ndarray
    s_lower: np.ndarray
    s_upper: np.ndarray
    rule: np.ndarray
    split: np.ndarray


@dataclass(frozen=True)
class ExclusionResult:
    """Outcome of :func:`prove_single_branch`.

    Attributes:
        proven: statement (E) of the module docstring holds for the cover and D'_p.
        status: :data:`PROVEN`, :data:`SECOND_BRANCH`, :data:`UNRESOLVED`,
            :data:`BUDGET` or :data:`BAD_COVER`.
        reason: why it is not proven ("" when proven).
        cells: cells of the cover; boxes: sub-boxes processed (all cells).
        cleared: sub-boxes cleared per rule (:data:`RULES`).
        witness: for :data:`SECOND_BRANCH`, q' (n',) of the second solution in D' (the
            Newton point, within its tolerance of the zero that Krawczyk proved), or the
            centre of the sub-box where rule 3 proved one when Newton missed it; else None.
        witness_proven: a second solution in D' is proven (:data:`SECOND_BRANCH`).
        time_s: wall time (s).
        nodes: when proven, the sub-boxes processed (the proof); None otherwise.
    """

    proven: bool
    status: str
    reason: str
    cells: int
    boxes: int
    cleared: dict[str, int] = field(default_factory=dict)
    witness: np.ndarray | None = None
    witness_proven: bool = False
    time_s: float = 0.0
    nodes: ExclusionNodes | None = None

    def summary(self) -> str:
        """One line: the outcome, the sub-boxes and the rules that cleared them."""
        rules = ", ".join(f"{k} {self.cleared.get(k, 0)}" for k in RULES)
        head = ("no other solution branch in D' (proven)" if self.proven
                else f"other branches not excluded: {self.reason}")
        return f"{head}; {self.boxes} sub-boxes of D'_p over {self.cells} cells ({rules})"


def phi_p_regular(encloser: PassiveEnclosure, x_lo: np.ndarray, x_hi: np.ndarray,
                  p_lo: np.ndarray, p_hi: np.ndarray, iterations: int = 16) -> np.ndarray:
    """True where every matrix of the interval enclosure of phi_p on X x P is nonsingular.

    The test of rule 4 of the module docstring: C the float inverse of the midpoint,
    M = |I - C phi_p(X, P)| (outward rounding), u > 0 a float Perron vector of M by power
    iteration, and the check ``M u < u`` with M u rounded up.

    Args:
        encloser: the interval functions of the robot.
        x_lo, x_hi: actuated boxes (nb, n); p_lo, p_hi: passive boxes (nb, n' - n).
        iterations: power iterations for u.

    Returns:
        (nb,) bool.
    """
    jl, jh = encloser.phi_p.enclose_dense(np.hstack([x_lo, p_lo]), np.hstack([x_hi, p_hi]))
    c = _inverse_or_nan(0.5 * jl + 0.5 * jh)
    with np.errstate(invalid="ignore", over="ignore"):
        el, eh = _identity_minus_product(c, jl, jh)
    mag = np.maximum(np.abs(el), np.abs(eh))
    ok = np.isfinite(mag).all(axis=(1, 2))
    mag = np.where(ok[:, None, None], mag, 0.0)
    u = np.ones(mag.shape[:2])
    floor = 1e-6 / mag.shape[1]
    for _ in range(iterations):
        u = np.matmul(mag, u[:, :, None])[:, :, 0]
        u = u / np.maximum(u.max(axis=1, keepdims=True), 1e-300) + floor
    mu = _matmul_up_nonneg(mag, u[:, :, None])[:, :, 0]
    return ok & (mu < u).all(axis=1)


def _cover_defect(cover: Any, lower: np.ndarray, upper: np.ndarray) -> str:
    """Why ``cover`` is not a partition of the actuated box into proven cells ("" if it is)."""
    if cover.n_failed:
        return (f"{cover.n_failed} cell(s) of the actuated box have no proven passive "
                "enclosure (Krawczyk failed at the smallest width)")
    if getattr(cover, "n_outside", 0) or getattr(cover, "box_lower", None) is not None:
        return "the cover was cut to the passive box: every cell of the actuated box is needed"
    inside = np.all((cover.x_lower >= lower) & (cover.x_upper <= upper))
    vol = float(np.sum(np.prod(cover.x_upper - cover.x_lower, axis=1)))
    total = float(np.prod(upper - lower))
    if not inside or abs(vol - total) > 1e-10 * total:
        return (f"the cells do not partition the actuated box (volume {vol:.6g} of "
                f"{total:.6g})")
    return ""


def _deg_text(robot: Any, q: np.ndarray) -> str:
    vals = np.where(revolute_mask(robot), np.degrees(q), q)
    return "[" + ", ".join(f"{v:.4f}" for v in vals) + "] (deg / m)"


def _probe(robot: Any, enc: PassiveEnclosure, x: np.ndarray, start: np.ndarray,
           p_lo: np.ndarray, p_hi: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray,
           d_lo: np.ndarray, d_hi: np.ndarray) -> np.ndarray | None:
    """A proven solution of phi(x, .) = 0 in D'_p off the branch, or None.

    Newton from (x, start) for each row; a zero in D'_p outside the cell's U is enclosed
    by the Krawczyk operator at the point x (``enc.prove``): an enclosure inside D'_p and
    disjoint from the cell's P holds a zero that is not p_X(x).  Returns that q' (the
    Newton point, within its tolerance of the proven zero) for the first such row."""
    n = robot.n
    res = newton_batch(robot, x, np.hstack([x, start]), tol=1e-12, max_iter=30)
    p = res.q_full[:, n:]
    with np.errstate(invalid="ignore"):
        cand = (res.converged & np.all((p >= d_lo) & (p <= d_hi), axis=1)
                & ~np.all((p >= u_lo) & (p <= u_hi), axis=1))
    rows = np.flatnonzero(cand)
    if not rows.size:
        return None
    kr = enc.prove(x[rows], x[rows], p[rows], p[rows])
    with np.errstate(invalid="ignore"):
        ok = (kr.proven & np.all((kr.lower >= d_lo) & (kr.upper <= d_hi), axis=1)
              & np.any((kr.upper < p_lo[rows]) | (kr.lower > p_hi[rows]), axis=1))
    hit = np.flatnonzero(ok)
    return res.q_full[rows[hit[0]]] if hit.size else None


def prove_single_branch(robot: Any, cover: Any, lower: Any, upper: Any,
                        passive_lower: Any, passive_upper: Any,
                        encloser: PassiveEnclosure | None = None,
                        max_boxes: int | None = None, batch: int = 4096,
                        min_width: float = 1e-9, probes: int = 32) -> ExclusionResult:
    """Prove statement (E) of the module docstring: D' holds no zero off the cover's branch.

    The rules, the bisection and the probes are those of the module docstring.

    Args:
        robot: a closed-chain robot.
        cover: the cells of the whole actuated box with their P and U, not cut to the
            passive box (:func:`robocert.certifier.actuated_cover.cover_branch` without
            ``passive_lower`` / ``passive_upper``).
        lower, upper: the actuated box D'_q (n,), rad / m.
        passive_lower, passive_upper: the passive box D'_p (n' - n,), rad / m.
        encloser: the robot's :class:`PassiveEnclosure` (built when not given).
        max_boxes: budget of sub-boxes, all cells together (default
            :data:`EXCLUSION_MAX_BOXES` times ``ROBOCERT_BUDGET_SCALE``).
        batch: sub-boxes processed per vectorised step.
        min_width: a sub-box narrower than this (largest side, rad / m) that no rule
            clears ends the proof (refused).
        probes: Newton probes per round.

    Returns:
        :class:`ExclusionResult`.
    """
    t0 = time.perf_counter()
    n = robot.n
    lower, upper = (np.asarray(a, dtype=float) for a in (lower, upper))
    d_lo, d_hi = (np.asarray(a, dtype=float) for a in (passive_lower, passive_upper))
    limit = int(EXCLUSION_MAX_BOXES * budget_scale()) if max_boxes is None else max_boxes
    cleared = {k: 0 for k in RULES}
    kept: list[list[np.ndarray]] = []     # the sub-boxes processed, by round and outcome
    n_cells = len(cover.x_lower)

    def result(status: str, reason: str = "", boxes: int = 0, witness=None,
               witness_proven: bool = False) -> ExclusionResult:
        nodes = (ExclusionNodes(*(np.concatenate(part) for part in zip(*kept, strict=True)))
                 if status == PROVEN else None)
        return ExclusionResult(status == PROVEN, status, reason, n_cells, boxes, cleared,
                               witness, witness_proven, time.perf_counter() - t0, nodes)

    def second(wit: np.ndarray, boxes: int) -> ExclusionResult:
        return result(SECOND_BRANCH, "D' holds a second solution of phi(q') = 0 off the "
                      "covered branch (proven by the Krawczyk operator), e.g. q' = "
                      f"{_deg_text(robot, wit)}", boxes, wit, True)

    defect = _cover_defect(cover, lower, upper)
    if defect:
        return result(BAD_COVER, defect)
    enc = encloser or PassiveEnclosure(robot)
    ul, uh = cover.unique_lower, cover.unique_upper
    # the work list (LIFO): cell, sub-cell X', its P, and the sub-box S of D'_p
    work = [np.arange(n_cells), cover.x_lower, cover.x_upper, cover.p_lower, cover.p_upper,
            np.tile(d_lo, (n_cells, 1)), np.tile(d_hi, (n_cells, 1))]
    boxes = 0
    while len(work[0]):
        left = len(work[0])
        if boxes >= limit:
            return result(BUDGET, f"the budget of {limit} sub-boxes of D'_p is "
                          f"spent with {left} left (set the environment variable "
                          "ROBOCERT_BUDGET_SCALE to raise it, or shrink D')", boxes)
        take = min(batch, left, limit - boxes)
        k, xl, xh, pl, ph, a, b = (w[left - take:].copy() for w in work)
        work = [w[:left - take] for w in work]
        boxes += take
        open_ = np.ones(take, dtype=bool)
        clear = _Clearing(open_, cleared, (k, xl, xh, pl, ph, a.copy(), b.copy()), kept)
        # 1. inside the uniqueness box
        clear(np.flatnonzero(np.all((a >= ul[k]) & (b <= uh[k]), axis=1)), "inside")
        # 2. 0 not in phi(X' x S)
        r = np.flatnonzero(open_)
        fl, fh, smear = enc.phi.enclose_centered_smear(np.hstack([xl[r], a[r]]),
                                                       np.hstack([xh[r], b[r]]))
        clear(r[np.any((fl > 0.0) | (fh < 0.0), axis=1)], "excluded")
        score = np.zeros((take, n + a.shape[1]))
        score[r] = smear
        # 3. Krawczyk: empty, contraction, uniqueness in S
        r = np.flatnonzero(open_)
        kl, kh = enc.operator(xl[r], xh[r], a[r], b[r])
        fin = np.isfinite(kl).all(axis=1) & np.isfinite(kh).all(axis=1)
        r, kl, kh = r[fin], kl[fin], kh[fin]
        unique = np.all((kl > a[r]) & (kh < b[r]), axis=1)
        nl, nh = np.maximum(a[r], kl), np.minimum(b[r], kh)
        empty = np.any(nl > nh, axis=1)
        misses_p = np.any((b[r] < pl[r]) | (a[r] > ph[r]), axis=1)
        hit = np.flatnonzero(unique & misses_p & ~empty)
        if hit.size:
            i = r[hit[0]]
            x = 0.5 * (xl[i] + xh[i])
            wit = _probe(robot, enc, x[None], 0.5 * (nl[hit[0]] + nh[hit[0]])[None],
                         pl[i][None], ph[i][None], ul[k[i]][None], uh[k[i]][None], d_lo, d_hi)
            return second(np.concatenate([x, 0.5 * (nl[hit[0]] + nh[hit[0]])])
                          if wit is None else wit, boxes)
        clear(r[empty], "krawczyk")
        holds_p = np.all((a[r] <= pl[r]) & (b[r] >= ph[r]), axis=1)
        clear(r[unique & holds_p & ~empty], "krawczyk")
        live = ~empty
        with np.errstate(invalid="ignore", divide="ignore"):
            shrink = np.where(b[r] > a[r], (nh - nl) / (b[r] - a[r]), 0.0)
        a[r[live]], b[r[live]] = nl[live], nh[live]
        score[r[live], n:] *= shrink[live]
        r = np.flatnonzero(open_)
        clear(r[np.all((a[r] >= ul[k[r]]) & (b[r] <= uh[k[r]]), axis=1)], "inside")
        # 4. phi_p regular on X' x hull(S u P)
        r = np.flatnonzero(open_)
        if r.size:
            hl, hh = np.minimum(a[r], pl[r]), np.maximum(b[r], ph[r])
            clear(r[phi_p_regular(enc, xl[r], xh[r], hl, hh)], "regular")
        r = np.flatnonzero(open_)
        if not r.size:
            continue
        # probes: Newton from the centres of the smallest sub-boxes left
        width = np.hstack([xh[r] - xl[r], b[r] - a[r]])
        size = np.max(width, axis=1)
        pick = r[np.argsort(size, kind="stable")[:probes]]
        wit = _probe(robot, enc, 0.5 * (xl[pick] + xh[pick]), 0.5 * (a[pick] + b[pick]),
                     pl[pick], ph[pick], ul[k[pick]], uh[k[pick]], d_lo, d_hi)
        if wit is not None:
            return second(wit, boxes)
        if size.min() < min_width:
            i = r[int(np.argmin(size))]
            where = np.concatenate([0.5 * (xl[i] + xh[i]), 0.5 * (a[i] + b[i])])
            return result(UNRESOLVED, f"a sub-box narrower than {min_width:g} is not cleared "
                          f"near q' = {_deg_text(robot, where)} (phi_p singular there, or a "
                          "solution on the boundary of D')", boxes)
        # 5. bisect the others along the coordinate of largest smear
        s = np.where(np.isfinite(score[r]) & (score[r] > 0.0), score[r], 0.0)
        s = np.where(s.max(axis=1, keepdims=True) > 0.0, s, width)
        axis = np.argmax(s, axis=1)
        clear.bisected(r, axis)
        work = [np.concatenate([w, c]) for w, c in zip(
            work, _halves(enc, axis, n, k[r], xl[r], xh[r], pl[r], ph[r], a[r], b[r]),
            strict=True)]
    return result(PROVEN, "", boxes)


class _Clearing:
    """Marks sub-boxes of a round as cleared, counts them per rule and keeps them, and
    those bisected (the round's ``boxes`` (k, xl, xh, pl, ph, sl, sh) as they entered
    it, with the rule and the coordinate split of :class:`ExclusionNodes`) in ``kept``."""

    def __init__(self, open_: np.ndarray, counts: dict[str, int],
                 boxes: tuple[np.ndarray, ...], kept: list[list[np.ndarray]]) -> None:
        self.open_, self.counts, self.boxes, self.kept = open_, counts, boxes, kept

    def __call__(self, rows: np.ndarray, rule: str) -> None:
        self.counts[rule] += int(rows.size)
        self.open_[rows] = False
        if rows.size:
            self.kept.append([w[rows] for w in self.boxes]
                             + [np.full(rows.size, RULES.index(rule), dtype=np.int64),
                                np.full(rows.size, -1, dtype=np.int64)])

    def bisected(self, rows: np.ndarray, axis: np.ndarray) -> None:
        """The sub-boxes ``rows`` are bisected along ``axis``."""
        self.kept.append([w[rows] for w in self.boxes]
                         + [np.full(rows.size, -1, dtype=np.int64), axis.astype(np.int64)])


def _halves(enc: PassiveEnclosure, axis: np.ndarray, n: int, *boxes: np.ndarray
            ) -> list[np.ndarray]:
    """The two halves of each sub-box (k, xl, xh, pl, ph, sl, sh) along ``axis`` (0..n-1:
    actuated, then passive); a half of X' gets its P contracted (Krawczyk, 2 steps)."""
    k, xl, xh, pl, ph, sl, sh = boxes
    lo, hi = np.hstack([xl, sl]), np.hstack([xh, sh])
    rows = np.arange(len(k))
    mid = 0.5 * (lo[rows, axis] + hi[rows, axis])
    lo1, hi1, lo2, hi2 = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    hi1[rows, axis] = mid
    lo2[rows, axis] = mid
    lo, hi = np.vstack([lo1, lo2]), np.vstack([hi1, hi2])
    pl, ph = np.vstack([pl, pl]), np.vstack([ph, ph])
    split_x = np.concatenate([axis, axis]) < n
    if split_x.any():
        cl, ch, empty, _ = enc.contract(lo[split_x, :n], hi[split_x, :n], pl[split_x],
                                        ph[split_x], max_iter=2)
        # p_X(q) lies in P for q in X', so the contraction is never empty; kept as a guard
        cl[empty], ch[empty] = pl[split_x][empty], ph[split_x][empty]
        pl[split_x], ph[split_x] = cl, ch
    return [np.concatenate([k, k]), lo[:, :n], hi[:, :n], pl, ph, lo[:, n:], hi[:, n:]]
