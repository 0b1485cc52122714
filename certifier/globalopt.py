"""Branch-and-bound global maximisation with proven upper bounds.

:func:`global_max` bounds ``max f(x)`` over a box, optionally on the manifold ``g(x) = 0``.
It returns two different numbers that must not be confused:

* ``attained``: a value of ``f`` evaluated at a witness point (a lower bound of the max);
* ``upper``: a proven upper bound of the max, from interval enclosures
  (:mod:`robocert.certifier.interval`) over the boxes that are not excluded.

This is how a constant such as ``c_1`` of Definition 5.1 of the Gunawardana thesis (an
upper bound of ``||psi_q'^{-1}||`` over the part of ``D'`` where ``phi(q') = 0``) or the
``b_ij`` of eq. 5.18 are proven.  For a constrained problem the bound covers every box on
which the enclosure of ``g`` contains 0, a superset of the manifold, so it is sound.

Algorithm: best-first branch and bound.  The live boxes sit in a heap keyed by their upper
bound; each step takes the ``batch_size`` highest, bisects each at the middle of its widest
coordinate (widths scaled by the initial box), encloses the children in one vectorised call
and drops children whose bound is at most the incumbent, or whose constraint enclosure
excludes 0.  Incumbents come from seeded multi-start IPOPT solves at the start and from
IPOPT solves started at the centre of the best live box during the search (and, without
constraints, from evaluating ``f`` at the children's centres).  With ``processes`` > 1 the
boxes of a large batch are bounded in forked workers as well
(:mod:`robocert.certifier.box_pool`): nothing is sent to them but boxes, and the result is
the same.

Proof of the bound: with ``record=True`` the result also holds the final :class:`Cover`,
the leaves of the bisection tree (every box discarded, and every box still live at the
end) with the bound computed on each.  They tile the search box, and each bound is at most
``upper``, so re-evaluating the same enclosure on them (:func:`box_upper_bounds`) checks
the result without searching (:mod:`robocert.certifier.proof_check`).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import casadi
import numpy as np
from threadpoolctl import threadpool_limits

from robocert.certifier.box_pool import BoxBounds
from robocert.certifier.interval import IntervalFunction
from robocert.errors import IntervalError

__all__ = ["GlobalMaxResult", "Cover", "global_max", "global_min", "box_upper_bounds"]

_TINY = 1e-300


# ----------------------------------------------------------------------------- the rules
# The four rules the proven bound rests on, as small functions (each one is tested on its
# own against dense sampling).
def _excluded(gl: np.ndarray, gh: np.ndarray) -> np.ndarray:
    """Boxes (rows) on which some constraint's enclosure [gl, gh] excludes 0: no point of
    the box satisfies g(x) = 0, so the box holds no feasible point."""
    return ((gl > 0) | (gh < 0)).any(axis=1)


def _kept(ub: np.ndarray, incumbent: float) -> np.ndarray:
    """Indices of the boxes to keep: a box whose proven bound is at most the incumbent (a
    value attained at a feasible point) cannot hold a larger value."""
    return np.flatnonzero(ub > incumbent)


def _improves(value: float, feasible: bool, incumbent: float) -> bool:
    """Whether a candidate becomes the incumbent: a feasible point with a finite value
    above the current one."""
    return bool(feasible and np.isfinite(value) and value > incumbent)


def _proven_upper(top: float, attained: float) -> float:
    """The proven bound of the max: every box still live has its bound at most ``top`` (the
    best one), and every box discarded had a bound at most the incumbent of that moment,
    which is at most ``attained``."""
    return max(top, attained)


@dataclass(frozen=True)
class Cover:
    """The final cover of a branch and bound: the leaves of its bisection tree.

    Every box the search discarded and every box still live at its end, so that the boxes
    tile the search box ``root_lo <= x <= root_hi`` (each split is at the float midpoint
    ``0.5 lo + 0.5 hi`` of one coordinate).

    Attributes:
        root_lo, root_hi: the search box, shape (n,).
        lo, hi: the leaves, shape (n_leaves, n), in the order the search left them.
        bound: the proven bound computed on each leaf, shape (n_leaves,): an upper bound
            of f on the box for a maximisation (``sense`` +1), a lower bound for a
            minimisation (``sense`` -1); +-inf where the enclosure had no finite value,
            -inf (+inf) where the constraints excluded the box.
        sense: +1 for :func:`global_max`, -1 for :func:`global_min`.
    """

    root_lo: np.ndarray
    root_hi: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    bound: np.ndarray
    sense: int = 1


@dataclass(frozen=True)
class GlobalMaxResult:
    """Outcome of :func:`global_max` (or :func:`global_min`, with signs restored).

    Attributes:
        attained: best value of f evaluated at a feasible witness (-inf if none was found;
            +inf for :func:`global_min`).
        upper: proven bound: every feasible x in the box has f(x) <= upper (for
            :func:`global_min`: f(x) >= upper, i.e. a proven lower bound).
        witness: the point where ``attained`` was evaluated (None if none).
        gap: (upper - attained) / max(|attained|, 1e-300), non-negative.
        boxes_processed: number of boxes whose enclosure was computed.
        time_s: wall time (s).
        status: "converged" (gap reached), "budget" (box or time budget exhausted) or
            "infeasible" (every box excluded by the constraints: no feasible point).
        method: description of the bounds used.
        cover: the final :class:`Cover` when the search was asked to record it, else None.
    """

    attained: float
    upper: float
    witness: np.ndarray | None
    gap: float
    boxes_processed: int
    time_s: float
    status: str
    method: str
    cover: Cover | None = None


class _BoxStore:
    """Live boxes (ends and the coordinate to bisect next): rows of growing arrays, reused
    after a box is popped."""

    def __init__(self, n: int) -> None:
        self.lo = np.empty((1024, n))
        self.hi = np.empty((1024, n))
        self.axis = np.empty(1024, dtype=int)
        self.free: list[int] = list(range(1023, -1, -1))

    def put(self, lo: np.ndarray, hi: np.ndarray, axis: np.ndarray) -> list[int]:
        k = lo.shape[0]
        while len(self.free) < k:
            cap = self.lo.shape[0]
            self.lo = np.concatenate([self.lo, np.empty_like(self.lo)])
            self.hi = np.concatenate([self.hi, np.empty_like(self.hi)])
            self.axis = np.concatenate([self.axis, np.empty_like(self.axis)])
            self.free.extend(range(2 * cap - 1, cap - 1, -1))
        slots = [self.free.pop() for _ in range(k)]
        self.lo[slots] = lo
        self.hi[slots] = hi
        self.axis[slots] = axis
        return slots


def _enclose_boxes(lo: np.ndarray, hi: np.ndarray, f_itv: IntervalFunction | None,
                   upper_bound: Callable[[np.ndarray, np.ndarray], np.ndarray] | None,
                   g_itv: IntervalFunction | None, centered: bool,
                   scale: np.ndarray,
                   split_score: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The proven upper bound of f on each box (rows of lo, hi) and the coordinate scores
    to bisect by (``split_score`` where given and finite, else the smear of the centred
    form where it is usable, else the widths scaled by ``scale``); -inf where the
    constraints exclude the box."""
    ub = np.full(lo.shape[0], np.inf)
    split = (hi - lo) / scale
    if split_score is not None:
        score = np.asarray(split_score(lo, hi), dtype=float).reshape(lo.shape)
        usable = np.isfinite(score).all(axis=1) & (score.max(axis=1) > 0)
        split = np.where(usable[:, None], score, split)
    if f_itv is not None:
        if centered:
            _, h, smear = f_itv.enclose_centered_smear(lo, hi)
            usable = (smear.max(axis=1) > 0) & np.isfinite(smear).all(axis=1)
            if g_itv is None:
                split = np.where(usable[:, None], smear, split)
        else:
            _, h = f_itv.enclose(lo, hi)
        ub = np.where(np.isnan(h[:, 0]), np.inf, h[:, 0])
    if upper_bound is not None:
        ub = np.fmin(ub, np.asarray(upper_bound(lo, hi), dtype=float).reshape(-1))
    if g_itv is not None:
        gl, gh = g_itv.enclose_centered(lo, hi)
        ub = np.where(_excluded(gl, gh), -np.inf, ub)
    return ub, split


def box_upper_bounds(lo: np.ndarray, hi: np.ndarray, f: IntervalFunction | None = None,
                     upper_bound: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                     centered: bool = True) -> np.ndarray:
    """The bound :func:`global_max` computes on each box of an unconstrained search.

    Bitwise the same numbers as the search (same code), whatever the batch: the bound
    of f (its centred enclosure intersected with the natural one when ``centered``, NaN
    read as +inf) and/or ``upper_bound(lo, hi)``, the smaller of the two.

    Args:
        lo, hi: boxes, shape (n_boxes, n).
        f: the interval function of f (None when only ``upper_bound`` was used).
        upper_bound: the search's ``upper_bound`` callable, if any.
        centered: the search's ``centered``.

    Returns:
        array (n_boxes,).
    """
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    if f is None and upper_bound is None:
        raise IntervalError("box_upper_bounds needs f or upper_bound")
    return _enclose_boxes(lo, hi, f, upper_bound, None, centered, np.ones(lo.shape[1]))[0]


def _as_scalar_function(f: casadi.Function, what: str) -> None:
    if not isinstance(f, casadi.Function) or f.n_in() != 1 or not f.sparsity_in(0).is_dense() \
            or f.size2_in(0) != 1:
        raise IntervalError(f"{what} must be a casadi.Function of one dense column vector x")


def global_max(
    f: casadi.Function | None,
    box: tuple[np.ndarray, np.ndarray],
    constraints: casadi.Function | None = None,
    rel_gap: float = 0.01,
    abs_gap: float = 0.0,
    max_boxes: int = 200_000,
    max_time_s: float | None = None,
    seed: int = 0,
    n_starts: int = 8,
    batch_size: int = 256,
    upper_bound: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    evaluate: Callable[[np.ndarray], float] | None = None,
    centered: bool = True,
    feas_tol: float = 1e-9,
    local_every: int = 10,
    record: bool = False,
    split_score: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    incumbents: Sequence[np.ndarray] = (),
    processes: int = 1,
) -> GlobalMaxResult:
    """Proven upper bound and attained value of ``max f(x)`` over a box (and ``g(x) = 0``).

    Args:
        f: scalar-output SX ``casadi.Function`` of one dense column vector x (n,), or None
            when ``upper_bound`` and ``evaluate`` are given.
        box: (lower, upper) arrays of shape (n,), the search box (units of x).
        constraints: SX ``casadi.Function`` g of the same x; feasible points have g(x) = 0.
        rel_gap: stop when ``upper - attained <= max(rel_gap |attained|, abs_gap)``.
        abs_gap: absolute tolerance of the same test (useful when the max is near 0).
        max_boxes: budget of boxes enclosed.
        max_time_s: budget of wall time (s); None for no time limit (deterministic run).
        seed: seed of the multi-start points (same input and seed, same result).
        n_starts: number of IPOPT starts (the box centre plus seeded uniform points).
        batch_size: number of boxes split per vectorised step.
        upper_bound: optional ``upper_bound(lo, hi) -> (n_boxes,)`` proven upper bounds of f
            on boxes (lo, hi of shape (n_boxes, n)); combined (minimum) with the enclosure of
            f when f is given.
        evaluate: optional ``evaluate(x) -> float``, the value of the maximised quantity at
            a point; required when f is None, and then used for every incumbent.
        centered: use the mean-value enclosure of f (intersected with the natural one).
        feas_tol: a witness is feasible when ``max |g(x)| <= feas_tol``.
        local_every: run an IPOPT solve from the best live box every this many batches.
        record: keep the final :class:`Cover` (every leaf box and its bound) in the
            result's ``cover``, the proof of ``upper``.
        split_score: optional ``split_score(lo, hi) -> (n_boxes, n)``: each box is bisected
            next along its coordinate of largest score (default: the smear of the centred
            form of f, else the widths scaled by the box).  It steers the search only; the
            bound and its proof do not depend on it.
        incumbents: points (n,) offered as incumbents before the search (clipped to the
            box; infeasible ones are ignored), such as a witness of a local solve of the
            same problem: a high incumbent from the start prunes boxes early.  They steer
            the search only.
        processes: processes to bound the boxes of a batch in, this one included
            (:class:`~robocert.certifier.box_pool.BoxBounds`); the result does not depend
            on it.

    Returns:
        :class:`GlobalMaxResult`.

    Raises:
        IntervalError: bad arguments (shapes, function signatures).
    """
    t0 = time.perf_counter()
    lower = np.asarray(box[0], dtype=float).ravel()
    upper_box = np.asarray(box[1], dtype=float).ravel()
    n = lower.size
    if upper_box.size != n or not (lower <= upper_box).all() or not np.isfinite(lower).all() \
            or not np.isfinite(upper_box).all():
        raise IntervalError("box must be two finite arrays of equal size with lower <= upper")
    if f is None and (upper_bound is None or evaluate is None):
        raise IntervalError("without f, both upper_bound and evaluate are required")
    f_itv = None
    if f is not None:
        _as_scalar_function(f, "f")
        if f.nnz_in(0) != n or f.nnz_out(0) != 1 or f.n_out() != 1:
            raise IntervalError(f"f must map R^{n} to a scalar")
        f_itv = IntervalFunction(f)
    g_itv = None
    if constraints is not None:
        _as_scalar_function(constraints, "constraints")
        if constraints.nnz_in(0) != n:
            raise IntervalError(f"constraints must take x of size {n}")
        g_itv = IntervalFunction(constraints)

    def value(x: np.ndarray) -> float:
        if evaluate is not None:
            return float(evaluate(x))
        return float(f(x))

    def feasible(x: np.ndarray) -> bool:
        if (x < lower).any() or (x > upper_box).any() or not np.isfinite(x).all():
            return False
        if constraints is None:
            return True
        return bool(np.max(np.abs(np.asarray(constraints(x)).ravel()), initial=0.0) <= feas_tol)

    best = {"value": -np.inf, "x": None}

    def offer(x: np.ndarray) -> None:
        x = np.clip(np.asarray(x, dtype=float).ravel(), lower, upper_box)
        ok = feasible(x)
        v = value(x) if ok else np.nan
        if _improves(v, ok, best["value"]):
            best["value"], best["x"] = v, x

    local = _LocalSolver(f, constraints, lower, upper_box)
    rng = np.random.default_rng(seed)
    starts = [0.5 * (lower + upper_box)] + [
        rng.uniform(lower, upper_box) for _ in range(max(n_starts - 1, 0))]
    for x0 in starts:
        x_loc = local.solve(x0)
        if x_loc is not None:
            offer(x_loc)
    if f is None and constraints is None:
        for x0 in starts:
            offer(x0)
    for x0 in incumbents:
        if np.size(x0) != n:
            raise IntervalError(f"an incumbent must have {n} coordinates, got {np.size(x0)}")
        offer(x0)

    scale = np.where(upper_box > lower, upper_box - lower, 1.0)

    def enclose(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _enclose_boxes(lo, hi, f_itv, upper_bound, g_itv, centered, scale,
                              split_score)

    with threadpool_limits(limits=1, user_api="blas"), BoxBounds(enclose, processes) as bound:
        leaves: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # discarded boxes
        store = _BoxStore(n)
        heap: list[tuple[float, int, int]] = []
        counter = 0
        ub0, split0 = bound(lower[None, :], upper_box[None, :])
        processed = 1
        if ub0[0] > -np.inf:
            slot = store.put(lower[None, :], upper_box[None, :], np.argmax(split0, axis=1))[0]
            heap.append((-float(ub0[0]), counter, slot))
            counter += 1
        elif record:
            leaves.append((lower[None, :], upper_box[None, :], ub0))
        batches = 0
        status = "budget"
        while True:
            top = -heap[0][0] if heap else -np.inf
            att = best["value"]
            if not heap:
                status = "converged" if best["x"] is not None else "infeasible"
                break
            if att > -np.inf and top - att <= max(rel_gap * abs(att), abs_gap):
                status = "converged"
                break
            if processed + 2 > max_boxes or (max_time_s is not None
                                          and time.perf_counter() - t0 >= max_time_s):
                break
            k = min(batch_size, len(heap), max(1, (max_boxes - processed) // 2))
            items = [heapq.heappop(heap) for _ in range(k)]
            slots = [it[2] for it in items]
            lo = store.lo[slots].copy()
            hi = store.hi[slots].copy()
            axis = store.axis[slots].copy()
            store.free.extend(slots)
            if batches % local_every == 0 and (f is not None or constraints is not None):
                x_loc = local.solve(0.5 * (lo[0] + hi[0]))
                if x_loc is not None:
                    offer(x_loc)
            batches += 1
            rows = np.arange(k)
            mid = 0.5 * lo[rows, axis] + 0.5 * hi[rows, axis]
            lo_a, hi_a = lo.copy(), hi.copy()
            hi_a[rows, axis] = mid
            lo_b, hi_b = lo.copy(), hi.copy()
            lo_b[rows, axis] = mid
            clo = np.concatenate([lo_a, lo_b])
            chi = np.concatenate([hi_a, hi_b])
            ub, split = bound(clo, chi)
            processed += 2 * k
            if constraints is None:
                centres = 0.5 * (clo + chi)
                vals = _values(f, evaluate, centres)
                i = int(np.argmax(np.where(np.isnan(vals), -np.inf, vals)))
                if vals[i] > best["value"]:
                    offer(centres[i])
            keep = _kept(ub, best["value"])
            if record:
                gone = np.ones(ub.shape[0], dtype=bool)
                gone[keep] = False
                leaves.append((clo[gone], chi[gone], ub[gone]))
            if keep.size:
                new_slots = store.put(clo[keep], chi[keep], np.argmax(split[keep], axis=1))
                for j, s in zip(keep, new_slots, strict=True):
                    heapq.heappush(heap, (-float(ub[j]), counter, s))
                    counter += 1
    att = best["value"]
    top = -heap[0][0] if heap else -np.inf
    proven = _proven_upper(top, att)
    if best["x"] is None and heap:
        gap = np.inf
    elif best["x"] is None:
        gap = 0.0
    else:
        gap = (proven - att) / max(abs(att), _TINY)
    parts = []
    if f_itv is not None:
        parts.append("centred interval enclosure" if centered else "natural interval enclosure")
    if upper_bound is not None:
        parts.append("user upper_bound")
    method = "branch and bound (" + " + ".join(parts) + ")" + (
        ", constraint pruning by interval g" if constraints is not None else "") + (
        ", IPOPT multi-start incumbents")
    cover = _final_cover(lower, upper_box, leaves, store, heap) if record else None
    return GlobalMaxResult(
        attained=float(att), upper=float(proven), witness=best["x"], gap=float(gap),
        boxes_processed=int(processed), time_s=time.perf_counter() - t0, status=status,
        method=method, cover=cover)


def _final_cover(lower: np.ndarray, upper: np.ndarray,
                 leaves: list[tuple[np.ndarray, np.ndarray, np.ndarray]], store: _BoxStore,
                 heap: list[tuple[float, int, int]]) -> Cover:
    """The discarded boxes, then the live ones in the order they were made."""
    live = sorted(heap, key=lambda item: item[1])
    slots = [item[2] for item in live]
    n = lower.size
    lo = [b[0] for b in leaves] + [store.lo[slots]]
    hi = [b[1] for b in leaves] + [store.hi[slots]]
    bound = [b[2] for b in leaves] + [np.array([-item[0] for item in live], dtype=float)]
    return Cover(root_lo=lower.copy(), root_hi=upper.copy(),
                 lo=np.concatenate(lo).reshape(-1, n), hi=np.concatenate(hi).reshape(-1, n),
                 bound=np.concatenate(bound), sense=1)


def _values(f: casadi.Function | None, evaluate: Callable | None, xs: np.ndarray) -> np.ndarray:
    if evaluate is not None:
        return np.array([float(evaluate(x)) for x in xs])
    return np.asarray(f.map(xs.shape[0])(xs.T), dtype=float).ravel()


class _LocalSolver:
    """IPOPT local maximiser of f (or, without f, a projection onto g = 0) inside the box."""

    def __init__(self, f: casadi.Function | None, g: casadi.Function | None,
                 lower: np.ndarray, upper: np.ndarray) -> None:
        self.lower = lower
        self.upper = upper
        self.solver = None
        if f is None and g is None:
            return
        x = casadi.SX.sym("x", lower.size)
        self.x0 = casadi.SX.sym("x0", lower.size)
        obj = -f(x) if f is not None else casadi.sumsqr(x - self.x0)
        nlp = {"x": x, "f": obj, "p": self.x0}
        self.ng = 0
        if g is not None:
            gx = g(x)
            nlp["g"] = gx
            self.ng = gx.numel()
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": 200}
        self.solver = casadi.nlpsol("global_max_local", "ipopt", nlp, opts)

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        """Local solution from x0, or None when IPOPT fails (the failure is not used)."""
        if self.solver is None:
            return None
        sol = self.solver(x0=x0, p=x0, lbx=self.lower, ubx=self.upper, lbg=0.0, ubg=0.0)
        if not self.solver.stats()["success"]:
            return None
        return np.asarray(sol["x"], dtype=float).ravel()


def global_min(f: casadi.Function | None, box: tuple[np.ndarray, np.ndarray],
               constraints: casadi.Function | None = None, **kwargs) -> GlobalMaxResult:
    """``min f`` as ``-max(-f)``: ``attained`` is the best (smallest) value at the witness
    and ``upper`` the proven LOWER bound (every feasible x has f(x) >= upper).  Same
    arguments as :func:`global_max`; ``upper_bound`` must then be a proven lower bounder
    and ``evaluate`` the value of f.  A recorded cover holds the lower bounds of f
    (``sense`` -1)."""
    neg = None
    if f is not None:
        _as_scalar_function(f, "f")
        x = casadi.SX.sym("x", f.nnz_in(0))
        neg = casadi.Function(f.name() + "_neg", [x], [-f(x)], {"cse": True})
    lb = kwargs.pop("upper_bound", None)
    ev = kwargs.pop("evaluate", None)
    res = global_max(
        neg, box, constraints,
        upper_bound=None if lb is None else (lambda lo, hi: -np.asarray(lb(lo, hi))),
        evaluate=None if ev is None else (lambda x: -float(ev(x))), **kwargs)
    cover = None if res.cover is None else replace(res.cover, bound=-res.cover.bound, sense=-1)
    return GlobalMaxResult(
        attained=-res.attained, upper=-res.upper, witness=res.witness, gap=res.gap,
        boxes_processed=res.boxes_processed, time_s=res.time_s, status=res.status,
        method=res.method, cover=cover)
