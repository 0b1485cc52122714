r"""Certified speed maps: a state-dependent bound r(K) / T_i on cells K of D'.

The domain certificate (:mod:`robocert.certifier.domain`) bounds ||qdot|| by one number
r / T_i over the whole box D', with c1 the worst ||psi_q'^{-1}|| anywhere on the
manifold in D'. Lemma 5.1 of seed 000 only needs its constants at the start point of an
initiation and on a ball around it, so the same proof, run cell by cell, gives a larger
bound wherever the manifold is well conditioned. This module states that version and
computes it.

Notation
--------
q' = (q, p): the first n coordinates of q' are the actuated ones (q'_a = q), the others
passive. D' = A x P, A the box of the actuated coordinates, P that of the passive ones.
The cells K_1, ..., K_N are boxes of A that cover it (a grid, or a bisection tree; cells
share faces). For a cell K:

* P_K, a box of the passive coordinates inside P such that every manifold point over K
  lies in K x P_K. It is guessed (the hull of the manifold points sampled over K x P,
  :func:`robocert.certifier.manifold.sample_manifold`, padded by :data:`PASSIVE_PAD` of
  the widths of P and clipped to P) and then proven: K x P minus K x P_K is the union
  of at most 2 (n' - n) slabs S_{k,-}, S_{k,+} = K x {p : p_j in P_K,j for j < k, p_k
  below (above) P_K,k, p_j in P_j for j > k}, and the branch and bound of
  :func:`~robocert.certifier.proven.prove_c1` on each slab ends "infeasible" only when
  the interval enclosure of phi excludes 0 on every box of a cover of the slab, so the
  slab holds no zero of phi. When a slab is not proven empty that way (within
  :data:`SLAB_BOXES` boxes), or no manifold point is sampled, P_K = P.
* D'_K = K x P_K (a box of q') and M_K = {q' in K x P : phi(q') = 0}, which lies in
  D'_K, so M_K = {q' in D'_K : phi(q') = 0}. Shrinking P to P_K changes no set the proof
  quantifies over; it only lets the boxes of c1 and c2 hug the manifold (c2 is a bound
  over a box of q', manifold or not, and P is as wide as the whole of D').
* c1(K) >= sup over M_K of ||psi_q'(q')^{-1}||_2, proven by
  :func:`robocert.certifier.proven.prove_c1` on D'_K. M_K lies in the manifold part of
  D', so the global proven c1 bounds it too and c1(K) is the smaller of the two.
* c2a(K) = ||B_a||, B_a the largest ||d[psi_q']_ij / dq'|| evaluated at the corners and
  the centre of D'_K (values reached, so B_a is entrywise at most the maxima over any
  box containing D'_K); r'_0(K) = zeta1 / (c1(K) c2a(K)) and the growth
  g(K) = r'_0(K) + e.
* G(K) = D'_K grown by g(K) in every coordinate; c2(K) = ||B|| with proven b_ij >=
  max over G(K) of ||d[psi_q']_ij / dq'|| (eq. 5.18, prove_b on G(K)). When G(K) lies
  inside the box of the global c2, the global c2 bounds it too and the smaller is used.
  Any box containing D'_K has entrywise b_ij >= those attained on D'_K, and ||.|| is
  monotone on non-negative matrices, so c2(K) >= c2a(K) and hence
  r'(K) <= r'_0(K) = g(K) - e. The inequality r'(K) <= g(K) - e, the only property of
  the growth the proof uses, is also checked, exactly (else the cell is not proven); g(K)
  is the float sum r'_0(K) + e rounded up and G(K) is rounded outward, so the rounding
  never makes them smaller than the real numbers the proof needs.
* r'(K) = zeta1 / (c1(K) c2(K)) (eq. 5.16), r(K) = zeta1 (1 - zeta1) / (c1(K)^2 c2(K))
  (eq. 5.19), m(K) the smallest integer >= ln(e (1 - zeta1) / (c1(K) r(K))) / ln zeta1
  (eq. 5.24, at least 1), and r*(K), m*(K) of
  :func:`robocert.certifier.realtime_radii.restart_radii` with c1(K), c2(K) and the
  growth g(K) (starts from the previous iterate).
* A cell whose c1 or c2 is not proven gets r(K) = r*(K) = 0, never a sampled number
  (R(K) below is then the global radius); so does a cell of an adaptive map that was
  never certified. A cell on which the enclosure of phi excludes 0 everywhere holds no point of
  the manifold: no trajectory in D' has its actuated part in it, and it gets r = inf.

Lemma 5.2K (one cell)
---------------------
(a) Let q'_* be in M_K and q_* its actuated part. The conditions of Lemma 5.1 hold on
B_{r'(K)}(q'_*) and B_{r(K)}(q_*) with c1 = c1(K), zeta1 and zeta2 = (1 - zeta1) r'(K).

Proof. ||psi_q'(q'_*)^{-1}|| <= c1(K) because q'_* is in M_K (condition 5.1). The ball
B_{r'(K)}(q'_*) lies in G(K): q'_* is in D'_K, r'(K) <= g(K), and a box grown by g in
every coordinate contains the 2-norm ball of radius g about each of its points. The ball
is convex, so the segment from q'_* to any q' of it lies in G(K), where the b_ij of
c2(K) hold; the mean-value estimate (5.20)-(5.21) then gives ||psi_q'(q') -
psi_q'(q'_*)|| <= c2(K) ||q' - q'_*||, and the rest is the proof of Lemma 5.2 verbatim
(condition 5.2 with r'(K) of eq. 5.16, condition 5.3 with r(K) = zeta2 / c1(K)). []

(b) Let q'_f be in M_K and the start q'_s satisfy ||q'_s - q'_f|| <= e. When the restart
block of K is valid, the argument of :mod:`robocert.certifier.domain` (restarts) holds
with c1(K), c2(K): it uses ||psi_q'(q'_f)^{-1}|| <= c1(K) (q'_f in M_K) and the b_ij on
B_{r'*(K) + e}(q'_f), inside G(K) because r'*(K) + e <= g(K) (checked by
:func:`~robocert.certifier.realtime_radii.restart_radii`). []

(c) A point of M_K is also a point of the manifold in D', where Lemma 5.2 of the global
certificate holds. So at a start in M_K, Lemma 5.1 holds with the cell's constants and
with the global ones; the step is certified for ||q - q_*|| <= R(K) = max(r(K), r)
with the m that belongs to the radius chosen (the cell's m(K) or the global m); the
same with r*(K), r* and m*(K), m* for restarts. Hence the map never certifies less
than the global certificate.

Theorem 5.2K (crossing from cell to cell)
-----------------------------------------
Let R_k = R(K_k) (or its restart version), dist(q, K) the Euclidean distance from q to
the box K (0 inside), and

    L(q) = min { R_k : dist(q, K_k) <= R_k }.

Let q'(t) be a C^1 trajectory on the manifold inside D', q(t) its actuated part, and
let the iteration (5.3) be initiated at t_j = t_0 + j T_i, each from the exact solution
q'(t_j) (or from the previous iterate, within e of it, with the restart radii). If

    ||qdot(t)|| <= L(q(t)) / T_i   for every t,

then for every j and every cell K containing q(t_j) with R(K) > 0 (its own constants
proven, or the global ones):

(i)  ||q(t) - q(t_j)|| <= (t - t_j) R(K) / T_i <= R(K) for t_j <= t <= t_j + T_i;
(ii) the iteration started from q'(t_j) towards q(t_{j+1}) reaches the tolerance e in
     the m that belongs to R(K) (Theorem 5.2 with the constants of Lemma 5.2K (c)), and
     the argument repeats from q'(t_{j+1}), which again lies in some M_{K'}.

Proof of (i). The minimum defining L(q(t)) is over a non-empty set: q(t) is in A, so
some cell contains it (dist = 0). Let q_j = q(t_j) and let tau be the supremum of the
s in [t_j, t_j + T_i] with ||q(u) - q_j|| <= R(K) for all u in [t_j, s]; by continuity
the bound holds on [t_j, tau]. For u there, dist(q(u), K) <= ||q(u) - q_j|| <= R(K)
since q_j is in K, so K is among the cells in the minimum defining L(q(u)) and
L(q(u)) <= R(K): ||qdot(u)|| <= R(K) / T_i, and integrating, ||q(u) - q_j|| <=
(u - t_j) R(K) / T_i. If tau < t_j + T_i, then ||q(tau) - q_j|| < R(K), and by
continuity the bound holds a little beyond tau, contradicting the choice of tau. So
tau = t_j + T_i. (ii) follows from (i), Lemma 5.2K at q'_* = q'(t_j) (in M_K: q'(t_j)
is in D' and q_j in K) and the estimate (5.25); the zero reached is q'(t_{j+1}) itself
by the uniqueness of Lemma 5.1 in the ball, as in section 5.2 of the seed. []

Growth by the travel and its fixed point. The distance the state covers in one period,
v T_i, does not enter c1(K) or c2(K): Lemma 5.1 uses c1 only at the start q'_*, and c2
only on the ball about it, both in the cell of the start. The travel enters only the
rule, through the growth of each cell by its own R(K); this is sound with no iteration,
because R(K) does not depend on the rule, and the first-exit argument above shows that a
state inside the R(K)-neighbourhood of K cannot be driven further by the rule. A planner
that knows the initiation instants may instead bound ||qdot|| by R(K(q(t_j))) / T_i on
the whole period [t_j, t_j + T_i]: (i) then holds directly.

Cells of different sizes. Nothing above uses a grid or which cells are neighbours: the
proof of (i) uses only that the cells are boxes covering A (so some cell holds q(t_j)),
the Euclidean distance to each box, and the radius of the cell that holds the start. A
bisection tree has cells of different sizes side by side: a large cell may share a face
with several small ones, and a cell's R(K) may exceed the width of its neighbours, so the
R(K)-neighbourhood of K can reach cells two or more faces away. The rule takes the
minimum over every cell within R(K) of q, adjacent or not, so in the first-exit argument
K is among the cells of the minimum at every state of the period, whatever the sizes
around it. A split replaces a cell by its two halves, which share the cut face exactly
(the same float is the upper end of one and the lower end of the other), so the leaves
cover A as the grid did; :func:`robocert.certifier.speed_map_checks.recheck_speed_map`
checks that cover for a map read from a file.

What is not claimed. Nothing outside D' (as for Theorem 5.2). Nothing for a start whose
cells all have R = 0 (no proven constants, the global ones not proven either): there the
rule keeps the state at rest.
The bound of the cell that merely contains q(t) is not safe: from a start in a cell with
small R near a face, the state may cross into a cell with large R and move faster than
the start cell allows (tests/test_speed_map.py builds such a point). A single m for the
whole map is the largest m over the cells (:meth:`SpeedMap.m_max`); a loop may use the
m of its start cell instead. A larger r'(K) needs more iterations for the same e
(eq. 5.24 reads m >= ln(e / r') / ln zeta1), so m(K) may exceed the global m.

Cells (``cells`` of ``[domain]``): a fixed grid ``[n_1, ..., n_n]`` (cells per actuated
coordinate), or ``"adaptive"``: a grid of :data:`ADAPTIVE_START` cells per coordinate,
none certified yet (own radius 0, so R(K) = r, the global radius), then rounds of
refinement. In each round a *refiner* looks at the map so far and names the cells to
refine. A named cell not yet certified at its size is certified by :func:`certify_cell`,
exactly as the cells of a grid (one cell proof); it keeps the larger-radius set of
constants of the two it then has (its own, or those it inherited). A named cell already
certified at its size is cut in two at the middle of its widest actuated coordinate
(widths relative to A), and each half inherits the cell's constants
(:func:`inherited_cell`) until it is named in turn. Inheriting is sound: for a half
K' of K, M_K' lies in M_K, so c1(K) bounds ||psi_q'^{-1}|| there; P_K holds the
passive part of every manifold point over K', so D'_K' = K' x P_K lies in D'_K and
G(K) contains D'_K' grown by g(K); Lemma 5.2K (a) and (b) for K' then read word for word
with the constants of K and the box G(K), which is all they use of the box (it need only
contain D'_K' grown by g; the recheck tests that containment). The rounds stop when the
refiner names no cell, or the budget of cell proofs (:data:`ADAPTIVE_CELLS`) is spent.
The refiner decides only which cells are refined, never a constant: every constant of
the map is proven (or the cell has radius 0), so the map is sound whatever the refiner
does, and a map refined for one path is a valid map for every other. The refiner of a
task with a ``[plan]`` path, :class:`robocert.planner.speed_map_refine.PathRefinement`,
times the path with the map so far and names the cells whose radius limits that timing
(those the path's proven boxes reach, grown by the crossing rule), until the time is
within a stated tolerance of the time no refinement can beat; without one,
:func:`largest_c1` names the cell with the largest c1(K). Cells the path never reaches
are never certified: they keep the global radius. The map records the refinement
(``refinement``: rounds, proofs, why it stopped). The refiners are deterministic, so
the same input gives the same map. Each cell's proof of c1 stops at the relative gap
:data:`CELL_REL_GAP` (or the spec's gap when larger); the bound is proven either way,
only looser.

Worker processes (``workers`` of ``[domain]``): the cells are independent, so with
``workers`` > 1 they are certified in a pool of that many processes (start method
:data:`START_METHOD`: a fresh interpreter that rebuilds the robot from its description,
since CasADi objects are not inherited safely through fork). Each cell is computed by the
same code from the same inputs and the results are collected in cell order, so the map
equals the in-process one value for value (only ``time_s`` differs). An adaptive map
certifies the new cells of each refinement round in the pool.

Units: rad (m for prismatic coordinates), s.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from multiprocessing import get_context
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.domain import B_REL_GAP, FEASIBLE_TOL, certify_domain
from robocert.certifier.domain_certificate import DomainCertificate
from robocert.certifier.domain_spec import Box, DomainSpec
from robocert.certifier.exact_compare import sum_at_most
from robocert.certifier.interval.rounding import _dn, _up
from robocert.certifier.manifold import revolute_mask, sample_manifold
from robocert.certifier.proven import prove_b, prove_c1
from robocert.certifier.realtime_radii import iterations, radii, restart_radii
from robocert.certifier.speed_map_adaptive import (
    ADAPTIVE_CELLS,
    ADAPTIVE_START,
    CellBox,
    Refiner,
    RefineStep,
    largest_c1,
    refine_map,
    split_cell,
)
from robocert.certifier.speed_map_result import SpeedCell, SpeedMap
from robocert.errors import TaskFileError

__all__ = ["certify_speed_map", "certify_cell", "grid_cells", "entry_gradient_norms",
           "passive_range", "uncertified_cell", "inherited_cell", "largest_c1", "split_cell",
           "RefineStep", "Refiner", "SpeedCell", "SpeedMap", "CELL_REL_GAP",
           "ADAPTIVE_CELLS", "ADAPTIVE_START", "PASSIVE_PAD", "PASSIVE_GRID", "SLAB_BOXES",
           "START_METHOD"]

#: Padding of a cell's sampled passive range on each side, as a fraction of the widths
#: of P (the padded range is then proven to hold the manifold over the cell).
PASSIVE_PAD = 0.05
#: Grid points per actuated coordinate of the sampling that guesses a cell's passive range.
PASSIVE_GRID = 9
#: Most boxes of the branch and bound that proves a slab outside P_K empty.
SLAB_BOXES = 20_000
#: Relative gap at which each cell's branch and bound of c1 stops (at least).
CELL_REL_GAP = 0.05
#: Start method of the worker processes of a map (``workers`` > 1).
START_METHOD = "spawn"

#: The problem of a worker process (robot, spec, global certificate, gap, gradient norms),
#: set once by :func:`_init_worker`.
_WORKER: dict[str, Any] = {}


def grid_cells(lower: np.ndarray, upper: np.ndarray,
               counts: tuple[int, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The boxes of a regular grid of [lower, upper] with ``counts[k]`` cells along k
    (ends computed from the same linspace, so neighbours share their faces exactly)."""
    edges = [np.linspace(lower[k], upper[k], counts[k] + 1) for k in range(len(counts))]
    out = []
    for idx in itertools.product(*[range(c) for c in counts]):
        lo = np.array([edges[k][i] for k, i in enumerate(idx)])
        hi = np.array([edges[k][i + 1] for k, i in enumerate(idx)])
        out.append((lo, hi))
    return out


def entry_gradient_norms(robot: Any) -> ca.Function:
    """q' -> the n' x n' matrix of ||d[psi_q'(q')]_ij / dq'||_2 (the b_ij of eq. 5.18 at
    one point)."""
    nf = robot.n_full
    qf = ca.SX.sym("qf", nf)
    jac = ca.jacobian(ca.vec(robot.sym.psi_jac(qf)), qf)
    norms = ca.sqrt(ca.sum2(jac * jac))
    return ca.Function("b_point", [qf], [ca.reshape(norms, nf, nf)], {"cse": True})


def _b_attained(grad: ca.Function, box: Box) -> float:
    """||B_a||: the entrywise largest gradient norms at the corners and centre of ``box``
    (a lower bound of ||B|| of the b_ij over any box containing it)."""
    pts = [np.where(np.array(bits, bool), box.upper, box.lower)
           for bits in itertools.product((0, 1), repeat=box.lower.size)]
    pts.append(0.5 * (box.lower + box.upper))
    b = np.max([np.asarray(grad(p), dtype=float) for p in pts], axis=0)
    return float(np.linalg.norm(b, 2))


def _b_proven(bm: Any) -> bool:
    return bool(np.isfinite(bm.upper).all() and np.isfinite(bm.c2.upper)
                and set(bm.entry_status) == set(bm.witness))


def _unproven(lo: np.ndarray, hi: np.ndarray, box: Box, c1_att: float, c2_att: float,
              c1: float | None, c2: float | None, status: str, passive: Box) -> SpeedCell:
    return SpeedCell(lower=lo, upper=hi, c1=c1, c1_attained=c1_att, c2=c2,
                     c2_attained=c2_att, c2_box=box, growth=0.0, r_prime=0.0, r=0.0, m=None,
                     restart={"valid": False, "reason": "cell not proven"}, proven=False,
                     status=status, passive=passive)


def uncertified_cell(lo: np.ndarray, hi: np.ndarray, spec: DomainSpec, n: int) -> SpeedCell:
    """The cell [lo, hi] before any proof of its own: own radius 0, so the global
    certificate's radius applies there (R(K) = r)."""
    box = Box(np.concatenate([lo, spec.lower[n:]]), np.concatenate([hi, spec.upper[n:]]))
    return _unproven(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float), box, 0.0,
                     0.0, None, None, "not certified at this size: the global certificate's "
                     "radius applies (R(K) = r)", Box(box.lower[n:], box.upper[n:]))


def inherited_cell(robot: Any, parent: SpeedCell, lo: np.ndarray,
                   hi: np.ndarray) -> SpeedCell:
    """The cell K = [lo, hi] inside ``parent`` with the parent's constants, before a
    proof of its own (module docstring, "Cells"): M_K lies in the parent's M, in K x P_K
    for the parent's P_K, so c1 of the parent bounds it, and the parent's box of c2
    contains K x P_K grown by the parent's growth. Only c1_attained is the cell's own
    (the largest ||psi_q'^{-1}|| at manifold points sampled over it)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    passive = parent.passive
    att = 0.0
    if parent.c1 is not None and passive is not None:
        sample = sample_manifold(robot, np.concatenate([lo, passive.lower]),
                                 np.concatenate([hi, passive.upper]), n_grid=PASSIVE_GRID)
        att = float(np.max(sample.inv_norm, initial=0.0))
    status = parent.status
    if not parent.inherited:
        status = (f"inherited from the cell [{', '.join(f'{x:.6g}' for x in parent.lower)}]"
                  f" - [{', '.join(f'{x:.6g}' for x in parent.upper)}] that holds it (not "
                  f"proven at this size): {parent.status}")
    return dataclasses.replace(parent, lower=lo, upper=hi, c1_attained=att, status=status,
                               inherited=True)


def passive_range(robot: Any, spec: DomainSpec, lo: np.ndarray, hi: np.ndarray,
                  rel_gap: float = CELL_REL_GAP) -> tuple[Box, str]:
    """P_K of the cell K = [lo, hi] (module docstring): a box inside P holding the passive
    part of every manifold point over K, proven by showing the slabs of K x P outside it
    empty, or P itself; and how it was found.

    Args:
        robot: the closed-chain robot.
        spec: the domain spec (P, seed).
        lo, hi: the cell, shape (n,), rad / m.
        rel_gap: relative gap of the branch and bound on the slabs (it stops at
            "infeasible" whatever the gap; the gap only matters when a slab is not empty).
    """
    n = robot.n
    p_lo, p_hi = spec.lower[n:], spec.upper[n:]
    whole = Box(p_lo.copy(), p_hi.copy())
    pts = sample_manifold(robot, np.concatenate([lo, p_lo]), np.concatenate([hi, p_hi]),
                          n_grid=PASSIVE_GRID).points
    if len(pts) == 0:
        return whole, "P_K = P (no manifold point sampled over the cell)"
    pad = PASSIVE_PAD * (p_hi - p_lo)
    a = np.maximum(pts[:, n:].min(axis=0) - pad, p_lo)
    b = np.minimum(pts[:, n:].max(axis=0) + pad, p_hi)
    slabs = 0
    for k in range(p_lo.size):
        for below in (True, False):
            if (a[k] <= p_lo[k]) if below else (b[k] >= p_hi[k]):
                continue
            s_lo = np.concatenate([lo, a[:k], p_lo[k:]])
            s_hi = np.concatenate([hi, b[:k], p_hi[k:]])
            if below:
                s_hi[n + k] = a[k]
            else:
                s_lo[n + k] = b[k]
            res = prove_c1(robot, (s_lo, s_hi), rel_gap=rel_gap, max_boxes=SLAB_BOXES,
                           seed=spec.seed, feas_tol=FEASIBLE_TOL)
            if res.status != "infeasible":
                return whole, (f"P_K = P (the slab {'below' if below else 'above'} the "
                               f"sampled range of passive coordinate {k + 1} is not proven "
                               f"empty: branch and bound {res.status})")
            slabs += 1
    return Box(a, b), (f"P_K: the manifold over the cell lies in it, the {slabs} slabs of "
                       "K x P outside it proven empty (the enclosure of phi excludes 0 on "
                       "every box of the branch and bound)")


def certify_cell(robot: Any, spec: DomainSpec, cert: DomainCertificate, lo: np.ndarray,
                 hi: np.ndarray, rel_gap: float = CELL_REL_GAP,
                 grad: ca.Function | None = None) -> SpeedCell:
    """The constants of one cell K = [lo, hi] of the actuated coordinates (Lemma 5.2K).

    Args:
        robot: the closed-chain robot.
        spec: the domain spec (D', zeta1, e, seed).
        cert: the global certificate of D' (its proven c1 and c2 cap the cell's).
        lo, hi: the cell, shape (n,), rad / m.
        rel_gap: relative gap of the proof of c1.
        grad: :func:`entry_gradient_norms` of ``robot`` (built when None).

    Returns:
        :class:`SpeedCell`; ``proven`` false (r = 0) when a proof fails.
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    passive, p_status = passive_range(robot, spec, lo, hi, rel_gap)
    box = Box(np.concatenate([lo, passive.lower]), np.concatenate([hi, passive.upper]))
    res = prove_c1(robot, (box.lower, box.upper), rel_gap=rel_gap, seed=spec.seed,
                   feas_tol=FEASIBLE_TOL)
    c1_status = (f"{p_status}; c1: branch and bound {res.status} after "
                 f"{res.boxes_processed} boxes")
    if res.status == "infeasible":
        return SpeedCell(lower=lo, upper=hi, c1=None, c1_attained=0.0, c2=None,
                         c2_attained=0.0, c2_box=box, growth=0.0, r_prime=math.inf,
                         r=math.inf, m=1, restart={"valid": True, "r": math.inf, "m": 1},
                         proven=True, status=c1_status + ": the enclosure of phi excludes 0 "
                         "on the whole cell, which holds no point of the manifold",
                         passive=passive)
    c1_att = float(max(res.attained, 0.0))
    if not (np.isfinite(res.upper) and res.upper >= res.attained):
        return _unproven(lo, hi, box, c1_att, 0.0, None, None,
                         c1_status + " (no finite bound: c1 not proven)", passive)
    c1 = float(res.upper)
    if cert.c1.proven:
        c1 = min(c1, float(cert.c1.value))
    c2a = _b_attained(entry_gradient_norms(robot) if grad is None else grad, box)
    if not c2a > 0.0:
        return _unproven(lo, hi, box, c1_att, c2a, c1, None,
                         c1_status + "; c2: no positive attained ||B|| on the cell, so no "
                         "growth r'_0 >= r' (not proven)", passive)
    # rounded up and outward (module docstring): the exact re-checks then pass
    growth = float(_up(spec.zeta1 / (c1 * c2a) + spec.e))
    grown = Box(_dn(box.lower - growth), _up(box.upper + growth))
    bm = prove_b(robot, (grown.lower, grown.upper), rel_gap=B_REL_GAP, seed=spec.seed)
    c2_att = max(float(bm.c2.attained), c2a)
    if not _b_proven(bm):
        return _unproven(lo, hi, grown, c1_att, c2_att, c1, None,
                         c1_status + "; c2: prove_b gave no finite bound (not proven)",
                         passive)
    c2 = max(float(bm.c2.upper), c2_att)
    inside = bool(np.all(grown.lower >= cert.c2_box.lower)
                  and np.all(grown.upper <= cert.c2_box.upper))
    if inside and cert.c2.proven:
        c2 = min(c2, float(cert.c2.value))
    r_prime, _, r = radii(c1, c2, spec.zeta1)
    if not sum_at_most(r_prime, spec.e, growth):
        return _unproven(lo, hi, grown, c1_att, c2_att, c1, c2,
                         c1_status + f"; r' = {r_prime:.4g} exceeds the growth r'_0 = "
                         f"{growth - spec.e:.4g} (not proven)", passive)
    m, _ = iterations(c1, r, spec.zeta1, spec.e)
    restart = restart_radii(c1, c2, spec.zeta1, spec.e, growth, None, cert.Ti)
    status = (f"{c1_status}; c2: prove_b {bm.status} over the cell grown by "
              f"r'_0 + e = {growth:.4g}" + (" (capped by the global c2)" if inside else ""))
    return SpeedCell(lower=lo, upper=hi, c1=c1, c1_attained=c1_att, c2=c2, c2_attained=c2_att,
                     c2_box=grown, growth=growth, r_prime=r_prime, r=r, m=m, restart=restart,
                     proven=True, status=status, passive=passive)


def _check_cells(cells: Any, n: int, source: str) -> tuple[int, ...] | str:
    if cells == "adaptive":
        return "adaptive"
    if isinstance(cells, list | tuple) and len(cells) == n and all(
            isinstance(c, int | np.integer) and not isinstance(c, bool) and c >= 1
            for c in cells):
        return tuple(int(c) for c in cells)
    raise TaskFileError(source, "DomainSpec", "cells",
                        f"expected {n} positive integers (cells per actuated coordinate) or "
                        f"'adaptive', got {cells!r}")


def _check_workers(workers: Any, source: str) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise TaskFileError(source, "DomainSpec", "workers",
                            f"expected a positive integer (worker processes), got {workers!r}")
    return int(workers)


def _robot_recipe(robot: Any, source: str) -> tuple[type, Any, bool]:
    """What a worker process needs to rebuild ``robot``: its class, its description and
    whether its numeric functions are compiled."""
    desc = getattr(robot, "desc", None)
    if desc is None:
        raise TaskFileError(source, "DomainSpec", "workers",
                            f"the robot {getattr(robot, 'name', robot)!r} has no description "
                            "to rebuild it in a worker process: use workers = 1")
    return type(robot), desc, bool(getattr(robot, "_compiled", True))


def _init_worker(recipe: tuple[type, Any, bool], spec: DomainSpec, cert: DomainCertificate,
                 gap: float) -> None:
    """Rebuild the problem of :func:`certify_cell` in a worker process."""
    cls, desc, compiled = recipe
    robot = cls(desc, compiled=compiled)
    _WORKER.update(robot=robot, spec=spec, cert=cert, gap=gap,
                   grad=entry_gradient_norms(robot))


def _cell_task(cell: CellBox) -> SpeedCell:
    """:func:`certify_cell` of one cell in a worker process."""
    w = _WORKER
    return certify_cell(w["robot"], w["spec"], w["cert"], cell[0], cell[1], w["gap"],
                        w["grad"])


@contextmanager
def _cell_runner(robot: Any, spec: DomainSpec, cert: DomainCertificate, gap: float,
                 workers: int) -> Iterator[Callable[[list[CellBox]], list[SpeedCell]]]:
    """A function that certifies a list of cells and returns their :class:`SpeedCell`
    in the same order: in this process (``workers`` = 1, or a single cell) or in a pool
    of ``workers`` processes, kept open for the whole map."""
    grad = entry_gradient_norms(robot)

    def serial(boxes: list[CellBox]) -> list[SpeedCell]:
        return [certify_cell(robot, spec, cert, lo, hi, gap, grad) for lo, hi in boxes]

    if workers == 1:
        yield serial
        return
    recipe = _robot_recipe(robot, spec.source)
    with ProcessPoolExecutor(workers, mp_context=get_context(START_METHOD),
                             initializer=_init_worker,
                             initargs=(recipe, spec, cert, gap)) as pool:

        def parallel(boxes: list[CellBox]) -> list[SpeedCell]:
            if len(boxes) < 2:
                return serial(boxes)
            return list(pool.map(_cell_task, boxes))

        yield parallel


def _map(robot: Any, spec: DomainSpec, cert: DomainCertificate, cells_spec: Any,
         cells: list[SpeedCell], gap: float, t0: float,
         refinement: dict[str, Any] | None = None) -> SpeedMap:
    """The :class:`SpeedMap` of ``cells`` (sorted by their lower corner)."""
    cells = sorted(cells, key=lambda c: tuple(c.lower) + tuple(c.upper))
    notes = []
    bad = sum(not c.proven for c in cells)
    if bad:
        notes.append(f"{bad} of {len(cells)} cells without proven constants of their own "
                     "(r(K) = 0): the global radius applies there")
    if not cert.proven:
        notes.append("the global certificate is not proven: the map does not use its r")
    return SpeedMap(
        robot=robot.name, cells_spec=cells_spec, domain=cert.domain, n=robot.n,
        zeta1=spec.zeta1, e=spec.e, Ti=cert.Ti, global_r=cert.r, global_m=cert.m,
        global_restart=dict(cert.restart), global_c1=cert.c1.value, global_c2=cert.c2.value,
        global_proven=cert.proven, cells=tuple(cells), rel_gap=gap,
        revolute=revolute_mask(robot), time_s=time.perf_counter() - t0, notes=tuple(notes),
        refinement=refinement)


def certify_speed_map(robot: Any, spec: DomainSpec, cells: Any = None,
                      cert: DomainCertificate | None = None, rel_gap: float | None = None,
                      budget: int = ADAPTIVE_CELLS, workers: int = 1,
                      refine: Refiner | None = None, rule: str | None = None) -> SpeedMap:
    """The certified speed map of D' (Lemma 5.2K, Theorem 5.2K).

    Args:
        robot: a :class:`robocert.dynamics.closed.ClosedChainRobot`.
        spec: the box D' and settings; ``spec.cells`` when ``cells`` is None.
        cells: ``[n_1, ..., n_n]`` cells per actuated coordinate, or ``"adaptive"``.
        cert: the global certificate of ``spec`` (computed when None).
        rel_gap: relative gap of each cell's proof of c1 (default: the larger of
            :data:`CELL_REL_GAP` and the spec's gap).
        budget: most cell proofs of an adaptive map.
        workers: worker processes certifying the cells (1: one after the other in this
            process); the map does not depend on it (except ``time_s``). The workers
            start a fresh interpreter (:data:`START_METHOD`), so a script calling this
            with ``workers`` > 1 keeps its top-level code under
            ``if __name__ == "__main__":``.
        refine: the refiner of an adaptive map (:data:`Refiner`; default
            :func:`largest_c1`), e.g. a
            :class:`robocert.planner.speed_map_refine.PathRefinement` of the task's path.
        rule: what ``refine`` does, for the map's ``refinement`` record (default: the
            refiner's ``rule`` attribute, or its docstring's first line).

    Returns:
        :class:`SpeedMap`; an adaptive one has its ``refinement`` record.

    Raises:
        TaskFileError: ``cells`` is missing or malformed, ``workers`` is not a positive
            integer, ``budget`` is not a positive integer, or (``workers`` > 1) the robot
            has no description to rebuild it.
        DomainRefusedError: as :func:`robocert.certifier.domain.certify_domain`.
    """
    t0 = time.perf_counter()
    n = robot.n
    cells = spec.cells if cells is None else cells
    if cells is None:
        raise TaskFileError(spec.source, "DomainSpec", "cells",
                            "missing: give cells per actuated coordinate or 'adaptive'")
    cells_spec = _check_cells(cells, n, spec.source)
    workers = _check_workers(workers, spec.source)
    adaptive = cells_spec == "adaptive"
    if adaptive and (isinstance(budget, bool) or not isinstance(budget, int | np.integer)
                     or budget < 1):
        raise TaskFileError(spec.source, "DomainSpec", "cells",
                            f"an adaptive map needs a budget of at least 1 cell proof, got "
                            f"{budget!r}")
    cert = certify_domain(robot, spec) if cert is None else cert
    gap = max(CELL_REL_GAP, spec.rel_gap) if rel_gap is None else rel_gap
    first = grid_cells(spec.lower[:n], spec.upper[:n],
                       (ADAPTIVE_START,) * n if adaptive else cells_spec)
    with _cell_runner(robot, spec, cert, gap, min(workers, len(first))) as run:
        if not adaptive:
            return _map(robot, spec, cert, cells_spec, run(first), gap, t0)
        refiner = largest_c1 if refine is None else refine
        if rule is None:
            doc = (getattr(refiner, "__doc__", None) or "").strip().splitlines()
            rule = str(getattr(refiner, "rule", doc[0] if doc else type(refiner).__name__))
        return refine_map(
            [uncertified_cell(lo, hi, spec, n) for lo, hi in first],
            spec.upper[:n] - spec.lower[:n], run,
            lambda parent, lo, hi: inherited_cell(robot, parent, lo, hi),
            lambda cells_, record: _map(robot, spec, cert, "adaptive", cells_, gap, t0, record),
            refiner, int(budget), rule)
