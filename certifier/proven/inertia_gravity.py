"""Proven bounds of the inertia matrix and the gravity Jacobian of a serial chain: sigma1,
sigma2 (eigenvalues of D) and beta (norm of dg/dq), eq. 1.2 and 3.9 of the Gunawardana
thesis.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from robocert.certifier.globalopt import global_max, global_min
from robocert.certifier.interval import IntervalFunction, norm2_upper, sym_eig_bounds
from robocert.certifier.proven.reduction import _check_box, _embed, _fill_point, _matrix_problem
from robocert.certifier.proven.results import InertiaEigs, ProvenMin, ProvenResult, _rebrand

__all__ = ["prove_hessian_norm", "prove_inertia_eigs"]


def prove_hessian_norm(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                       max_boxes: int = 400_000, max_time_s: float | None = None,
                       seed: int = 0, batch_size: int = 256) -> ProvenResult:
    """Proven beta >= max ||dg/dq(q)||_2 over a box (eq. 1.2, 3.9 of the Gunawardana thesis).

    dg/dq is symmetric, so ||dg/dq||_2 = max |lambda|.  Per box the centred enclosure of
    dg/dq is bounded by the smaller of :func:`norm2_upper` and max(|lambda_lo|,
    |lambda_hi|) of :func:`sym_eig_bounds`; at a point the exact eigenvalues are used.

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap.
        max_boxes, max_time_s, seed, batch_size: passed to :func:`global_max`.

    Returns:
        :class:`ProvenResult` (N m / rad; witness q in full coordinates).
    """
    lo, hi = _check_box(box, robot.n, robot)
    f, variables = _matrix_problem(robot, "dg")
    if f.nnz_out(0) == 0 or f.sx_out(0).is_zero():
        return ProvenResult(attained=0.0, upper=0.0, witness=_fill_point(lo, hi), gap=0.0,
                            boxes_processed=0, time_s=0.0, status="converged",
                            method="dg/dq is a structural zero (gravity does no work)",
                            variables=(), quantity="max ||dg/dq||_2")
    itv = IntervalFunction(f)

    def upper_bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        ml, mh = itv.enclose_dense(bl, bh, centered=True)
        lam_lo, lam_hi = sym_eig_bounds(ml, mh)
        eig = np.maximum(np.abs(lam_lo[:, 0]), np.abs(lam_hi[:, -1]))
        return np.fmin(norm2_upper(ml, mh), eig)

    def evaluate(x: np.ndarray) -> float:
        return float(np.abs(np.linalg.eigvalsh(np.asarray(f(x)))).max())

    res = global_max(None, (lo[variables], hi[variables]), rel_gap=rel_gap,
                     max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
                     upper_bound=upper_bound, evaluate=evaluate, batch_size=batch_size)
    return _rebrand(res, _embed(res.witness, variables, _fill_point(lo, hi)), variables,
                    "max ||dg/dq||_2",
                    "branch and bound over the joints dg/dq depends on (centred enclosure of "
                    "dg/dq; min of norm2_upper and sym_eig_bounds per box)")


# ------------------------------------------------------------------------- inertia eigs
def prove_inertia_eigs(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                       max_boxes: int = 200_000, max_time_s: float | None = None,
                       seed: int = 0) -> InertiaEigs:
    """Proven sigma1 <= min lambda_min(D) and sigma2 >= max lambda_max(D) (eq. 1.2).

    Per box, :func:`sym_eig_bounds` of the centred enclosure of D; at a point the exact
    eigenvalues.  D is :func:`reduced_inertia`, searched over the joints it depends on.

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap of each of the two searches.
        max_boxes, max_time_s, seed: passed to :func:`global_max` / :func:`global_min`.

    Returns:
        :class:`InertiaEigs`.
    """
    lo, hi = _check_box(box, robot.n, robot)
    f, variables = _matrix_problem(robot, "D")
    itv = IntervalFunction(f)
    cache: dict[str, Any] = {}

    def eig_bounds(bl: np.ndarray, bh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = (bl.tobytes(), bh.tobytes())
        if cache.get("key") != key:
            ml, mh = itv.enclose_dense(bl, bh, centered=True)
            cache["key"], cache["val"] = key, sym_eig_bounds(ml, mh)
        return cache["val"]

    def eigs(x: np.ndarray) -> np.ndarray:
        return np.linalg.eigvalsh(np.asarray(f(x)))

    sub = (lo[variables], hi[variables])
    opts = {"rel_gap": rel_gap, "max_boxes": max_boxes, "max_time_s": max_time_s, "seed": seed}
    r1 = global_min(None, sub, upper_bound=lambda a, b: eig_bounds(a, b)[0][:, 0],
                    evaluate=lambda x: float(eigs(x)[0]), **opts)
    r2 = global_max(None, sub, upper_bound=lambda a, b: eig_bounds(a, b)[1][:, -1],
                    evaluate=lambda x: float(eigs(x)[-1]), **opts)
    fill = _fill_point(lo, hi)
    method = ("branch and bound over the joints the reduced D depends on; sym_eig_bounds of "
              "the centred enclosure of D per box")
    # global_min returns its proven lower bound in the field ``upper``
    s1 = ProvenMin(lower=min(r1.upper, r1.attained), attained=r1.attained,
                   witness=_embed(r1.witness, variables, fill), gap=r1.gap,
                   boxes_processed=r1.boxes_processed, time_s=r1.time_s, status=r1.status,
                   method=method, variables=tuple(variables), quantity="min lambda_min(D)")
    s2 = _rebrand(r2, _embed(r2.witness, variables, fill), variables, "max lambda_max(D)",
                  method)
    return InertiaEigs(sigma1=s1, sigma2=s2)
