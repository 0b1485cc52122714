"""Proven constants of a closed chain on its constraint manifold: c1 (Definition 5.1),
the b_ij of eq. 5.18 and c2 = ||B|| (eq. 5.17) of the Gunawardana thesis.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import Cover, global_max
from robocert.certifier.interval import IntervalFunction, inv_norm2_upper, norm2_upper_nonneg
from robocert.certifier.proven.enclosures import Bounder, EnclosureForm
from robocert.certifier.proven.reduction import _embed, _fill_point, _variables
from robocert.certifier.proven.results import _TINY, BMatrix, ProvenResult, _rebrand
from robocert.errors import IntervalError

__all__ = ["prove_c1", "prove_b", "b_entry_squares", "C1_FORM"]


def _inv_norm_upper(itv: IntervalFunction) -> Bounder:
    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        jl, jh = itv.enclose_dense(bl, bh)
        return inv_norm2_upper(jl, jh)

    return bound


#: The per-box bound of the c1 search, on the interval function of psi_q'.
C1_FORM = EnclosureForm("inv_norm2_upper_natural", +1,
                        "inv_norm2_upper of the natural interval enclosure of psi_q' (+inf "
                        "where the box may hold a singular psi_q')", _inv_norm_upper)


def _inverse_norm(robot: Any) -> Callable[[np.ndarray], float]:
    def evaluate(qf: np.ndarray) -> float:
        sv = np.linalg.svd(np.asarray(robot.sym.psi_jac(qf), dtype=float), compute_uv=False)
        return float(1.0 / sv[-1]) if sv[-1] > 0 else float("inf")

    return evaluate


def prove_c1(robot: Any, box_full: tuple[Any, Any], rel_gap: float = 0.01,
             max_boxes: int = 400_000, max_time_s: float | None = None, seed: int = 0,
             n_starts: int = 2, feas_tol: float = 1e-8, record: bool = False) -> ProvenResult:
    """Proven c1 >= max ||psi_q'(q')^{-1}||_2 over {q' in D' : phi(q') = 0} (Definition 5.1
    of the Gunawardana thesis; psi_q' of eq. 4.6).

    Boxes whose enclosure of phi excludes 0 are discarded, so the bound covers a superset
    of the manifold part of D'.  Per box, :func:`inv_norm2_upper` of the natural enclosure
    of psi_q' (+inf if the box may hold a singular psi_q').  ``attained`` is evaluated at a
    witness with ||phi|| <= ``feas_tol`` (m).

    Args:
        robot: a :class:`robocert.dynamics.closed.ClosedChainRobot`.
        box_full: (lower, upper) of D', shape (n',), rad / m.
        rel_gap, max_boxes, max_time_s, seed, n_starts, feas_tol, record: see
            :func:`global_max` (with ``record`` the result keeps its final cover).

    Returns:
        :class:`ProvenResult` (dimensionless for a revolute D'); status ``"infeasible"``
        when D' misses the manifold.
    """
    nf = robot.n_full
    lo = np.asarray(box_full[0], dtype=float).ravel()
    hi = np.asarray(box_full[1], dtype=float).ravel()
    if lo.size != nf or hi.size != nf:
        raise IntervalError(f"box_full must have {nf} entries per end, got {lo.size}, {hi.size}")
    res = global_max(None, (lo, hi), constraints=robot.sym.phi,
                     upper_bound=C1_FORM.bounder(IntervalFunction(robot.sym.psi_jac)),
                     evaluate=_inverse_norm(robot), rel_gap=rel_gap, max_boxes=max_boxes,
                     max_time_s=max_time_s, seed=seed, n_starts=n_starts, feas_tol=feas_tol,
                     record=record)
    return _rebrand(res, res.witness, list(range(nf)), "max ||psi_q'^{-1}||_2 on phi = 0",
                    res.method + "; inv_norm2_upper of the enclosure of psi_q' per box")


def b_entry_squares(robot: Any, on_manifold: bool = False
                    ) -> list[tuple[int, int, list[int], ca.Function]]:
    """``(i, j, variables, f)`` for every entry of psi_q' with a non-zero gradient:
    f = ||d[psi_q']_ij / dq'||^2 as a function of q'[variables] (all of q' with
    ``on_manifold``, else only the coordinates the entry depends on), the squared b_ij of
    eq. 5.18 before its maximum is taken."""
    nf = robot.n_full
    qf = ca.SX.sym("qf", nf)
    jac = robot.sym.psi_jac(qf)
    out = []
    for i in range(nf):
        for j in range(nf):
            grad = ca.gradient(jac[i, j], qf)
            if grad.is_zero():
                continue
            sq = ca.sumsqr(grad)
            var = list(range(nf)) if on_manifold else _variables(sq, qf)
            x = qf if on_manifold else ca.vertcat(*[qf[v] for v in var])
            out.append((i, j, var, ca.Function(f"b_{i + 1}_{j + 1}_sq", [x], [sq],
                                               {"cse": True})))
    return out


def prove_b(robot: Any, box_full: tuple[Any, Any], rel_gap: float = 1e-3,
            on_manifold: bool = False, max_boxes: int = 100_000, seed: int = 0,
            n_starts: int = 4, record: bool = False) -> BMatrix:
    """Proven b_ij >= max ||d[psi_q']_ij / dq'||_2 (eq. 5.18) and c2 >= ||B|| (eq. 5.17).

    Each non-constant entry is searched as max ||grad||^2 (smooth) over the coordinates it
    depends on; b_ij is the square root rounded upward.  An affine entry (constant, non-zero
    gradient) is searched like the others: its b_ij is the norm of that gradient.  With
    ``on_manifold`` the search is restricted to {phi = 0} (all coordinates then kept);
    otherwise it covers the whole box, a sound superset and the set a ball of D' around a
    manifold point needs.  A search that ends without a feasible witness keeps its proven
    bound (``attained`` is then 0 and the entry has no witness); b_ij is 0 without a witness
    only when the enclosure of phi excludes 0 on the whole box (status ``"infeasible"``).

    Args:
        robot: a :class:`robocert.dynamics.closed.ClosedChainRobot`.
        box_full: (lower, upper) of the box, shape (n',), rad / m.
        rel_gap: relative gap of each squared entry (b_ij itself then has about half).
        on_manifold: restrict to phi(q') = 0.
        max_boxes, seed, n_starts: per entry, see :func:`global_max`.
        record: keep the final cover of each entry's search (``BMatrix.covers``).

    Returns:
        :class:`BMatrix`.
    """
    t0 = time.perf_counter()
    nf = robot.n_full
    lo = np.asarray(box_full[0], dtype=float).ravel()
    hi = np.asarray(box_full[1], dtype=float).ravel()
    if lo.size != nf or hi.size != nf:
        raise IntervalError(f"box_full must have {nf} entries per end, got {lo.size}, {hi.size}")
    fill = _fill_point(lo, hi)
    b_up = np.zeros((nf, nf))
    b_att = np.zeros((nf, nf))
    witness: dict[tuple[int, int], np.ndarray] = {}
    status: dict[tuple[int, int], str] = {}
    covers: dict[tuple[int, int], tuple[tuple[int, ...], Cover]] = {}
    boxes = 0
    for i, j, var, f in b_entry_squares(robot, on_manifold):
        res = global_max(f, (lo[var], hi[var]),
                         constraints=robot.sym.phi if on_manifold else None,
                         rel_gap=rel_gap, max_boxes=max_boxes, seed=seed,
                         n_starts=n_starts, feas_tol=1e-8, record=record)
        if res.cover is not None:
            covers[(i, j)] = (tuple(var), res.cover)
        boxes += res.boxes_processed
        status[(i, j)] = res.status
        if res.witness is not None:
            b_att[i, j] = np.sqrt(max(res.attained, 0.0))
            witness[(i, j)] = _embed(res.witness, var, fill)
        elif res.status == "infeasible":
            continue  # the enclosure of phi excludes 0 on every box: nothing to bound
        # without a witness the bound of the boxes left is still proven (b_att stays 0)
        up = np.sqrt(max(res.upper, res.attained, 0.0))
        b_up[i, j] = max(float(np.nextafter(up, np.inf)), b_att[i, j])
    c2_up = float(norm2_upper_nonneg(b_up[None])[0])
    c2_att = float(np.linalg.norm(b_att, 2))
    c2_up = max(c2_up, c2_att)
    gap = (c2_up - c2_att) / max(c2_att, _TINY)
    entries_ok = all(s == "converged" for s in status.values())
    where = "on phi = 0 inside the box" if on_manifold else "over the whole box"
    c2 = ProvenResult(
        attained=c2_att, upper=c2_up, witness=None, gap=float(gap), boxes_processed=boxes,
        time_s=time.perf_counter() - t0,
        status="converged" if entries_ok and gap <= rel_gap else "budget",
        method=f"||B|| (Lemma 2.4, norm2_upper_nonneg) of proven b_ij {where}",
        variables=tuple(range(nf)), quantity="c2 = ||B||")
    return BMatrix(upper=b_up, attained=b_att, witness=witness, entry_status=status, c2=c2,
                   on_manifold=on_manifold, status=c2.status, covers=covers if record else None)
