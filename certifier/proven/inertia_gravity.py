"""Proven bounds of the inertia matrix and the gravity Jacobian of a serial chain: sigma1,
sigma2 (eigenvalues of D) and beta (norm of dg/dq), eq. 1.2 and 3.9 of the Gunawardana
thesis.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from fractions import Fraction
from itertools import combinations
from multiprocessing import get_context
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import GlobalMaxResult, global_max, global_min
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.bernstein import MAX_TERMS as BERNSTEIN_MAX_TERMS
from robocert.certifier.proven.bernstein import wide_first
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.reduction import _check_box, _embed, _fill_point, _matrix_problem
from robocert.certifier.proven.results import InertiaEigs, ProvenMin, ProvenResult, _rebrand
from robocert.certifier.proven.trig_poly import trig_structure, trig_terms
from robocert.dynamics.serial import PARAMS_PER_LINK

__all__ = ["prove_hessian_norm", "prove_inertia_eigs", "rotor_floor", "jacobian_smear",
           "bernstein_first", "EIG_FORMS", "HESSIAN_FORM"]

#: The enclosure form of each eigenvalue search of D (:mod:`.enclosures`): the matrix
#: Bernstein bounds of the half-angle form of D (:mod:`.bernstein`) on boxes whose angle
#: sides are below 2 pi / 3, when D's trigonometric structure is proven on the SX graph
#: (:mod:`.trig_poly`), and the second-order Taylor-vertex bounds with the trigonometric
#: Hessian on the other boxes.  Measured on the random 4-variable arms of seeds 2, 3 and 8,
#: whose sigma1 the Taylor-vertex search did not prove (-4.5 on seed 2 after 32 000 boxes):
#: on 0.8 rad boxes about the minimiser of seed 2 the Bernstein bound is 0.275 (sampled
#: 0.295) where the Taylor-vertex one is -18.9, and the three searches converge at a 0.35-
#: 0.64 % gap in 2 500-5 700 boxes.
EIG_FORMS = {"min": "sym_eig_lower_bernstein", "max": "sym_eig_upper_bernstein"}

#: The enclosure form of the search of beta (:func:`prove_hessian_norm`): the matrix
#: Bernstein bound of the spectral norm where it applies (dg/dq has degree 1 in each
#: angle, 3^k terms for k angles), else the centred one.  Measured on the Panda (6 angles,
#: 729 terms; ``benchmarks/bernstein.py --beta``, no incumbent, 180 s each in one run): 1.54 %
#: above the value reached after 43 519 boxes, where the centred form stood at 14.0 % after
#: 491 519 boxes; on 0.4 rad boxes 3.2 % above the largest of 300 samples against 31 %.
HESSIAN_FORM = "sym_norm_upper_bernstein"


def jacobian_smear(itv: IntervalFunction) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The split score of a matrix search: per box and coordinate k, ``w_k sum_ij
    max |d M_ij / d x_k|`` over the box (the interval Jacobian), so the search bisects
    the coordinate the matrix varies most along on the box, not the widest one (the
    proximal joints of an arm move every entry, the distal ones few).  It steers the
    search only (:func:`~robocert.certifier.globalopt.global_max`)."""
    def score(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        jl, jh = itv.jacobian.enclose(lo, hi)
        mag = np.maximum(np.abs(jl), np.abs(jh)).reshape(lo.shape[0], lo.shape[1], -1)
        return mag.sum(axis=2) * (hi - lo)
    return score


def _offered(witness: Any, variables: list[int]) -> list[np.ndarray]:
    """The incumbents a search over ``variables`` is offered from a joint vector (n,) of the
    robot (none for None)."""
    return [] if witness is None else [np.asarray(witness, dtype=float)[variables]]


def prove_hessian_norm(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                       max_boxes: int = 400_000, max_time_s: float | None = None,
                       seed: int = 0, batch_size: int = 256,
                       record: bool = False, witness: Any = None,
                       processes: int = 1) -> ProvenResult:
    """Proven beta >= max ||dg/dq(q)||_2 over a box (eq. 1.2, 3.9 of the Gunawardana thesis).

    dg/dq is symmetric, so ||dg/dq||_2 = max |lambda|.  Per box the bound is the matrix
    Bernstein bound of the spectral norm of dg/dq's half-angle form where it applies, else
    the smaller of :func:`norm2_upper` and max(|lambda_lo|, |lambda_hi|) of
    :func:`sym_eig_bounds` of the centred enclosure (:data:`HESSIAN_FORM`); at a point the
    exact eigenvalues are used.  Boxes are bisected along the coordinate of largest
    :func:`jacobian_smear`, the angle sides too wide for the Bernstein form first
    (:func:`bernstein_first`).

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap.
        max_boxes, max_time_s, seed, batch_size, record, processes: passed to
            :func:`global_max` (``record``: keep the final cover in the result's
            ``cover``).
        witness: a joint vector (n,) of a large ||dg/dq|| (or None), offered to the search
            as its first incumbent (the bound comes from the cover alone).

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
    upper_bound = FORMS[HESSIAN_FORM].bounder(itv)

    def evaluate(x: np.ndarray) -> float:
        return float(np.abs(np.linalg.eigvalsh(np.asarray(f(x)))).max())

    res = global_max(None, (lo[variables], hi[variables]), rel_gap=rel_gap,
                     max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
                     upper_bound=upper_bound, evaluate=evaluate, batch_size=batch_size,
                     record=record, split_score=bernstein_first(itv, jacobian_smear(itv)),
                     incumbents=_offered(witness, variables), processes=processes)
    return _rebrand(res, _embed(res.witness, variables, _fill_point(lo, hi)), variables,
                    "max ||dg/dq||_2",
                    "branch and bound over the joints dg/dq depends on (matrix Bernstein bound "
                    "of the spectral norm where it applies, else min of norm2_upper and "
                    "sym_eig_bounds of the centred enclosure, per box)")


# ------------------------------------------------------------------------- inertia eigs
def _psd_exact(m: list[list[Fraction]]) -> bool:
    """Whether a symmetric matrix of exact rationals is positive semidefinite (every
    principal minor non-negative)."""
    k = len(m)
    for size in range(1, k + 1):
        for rows in combinations(range(k), size):
            sub = [[m[i][j] for j in rows] for i in rows]
            if _det(sub) < 0:
                return False
    return True


def _det(m: list[list[Fraction]]) -> Fraction:
    """Exact determinant (Gaussian elimination over the rationals)."""
    a = [row[:] for row in m]
    k, det = len(a), Fraction(1)
    for c in range(k):
        piv = next((r for r in range(c, k) if a[r][c] != 0), None)
        if piv is None:
            return Fraction(0)
        if piv != c:
            a[c], a[piv] = a[piv], a[c]
            det = -det
        det *= a[c][c]
        for r in range(c + 1, k):
            f = a[r][c] / a[c][c]
            for j in range(c, k):
                a[r][j] -= f * a[c][j]
    return det


def rotor_floor(robot: Any) -> float | None:
    """A lower bound of lambda_min(D(q)) valid for every q: the smallest rotor inertia.

    D(q) = sum_l J_l(q)^T S_l J_l(q) + diag(rotor inertias) (eq. 2.3 with the rotors on the
    diagonal), S_l the 6 x 6 spatial inertia of link l about its frame origin, built from
    the model's parameters (m, m c, I_O).  When every S_l is positive semidefinite
    (checked exactly in rational arithmetic: m = 0 with m c = 0 and I_O >= 0, or m > 0 and
    I_O - (|m c|^2 1 - (m c)(m c)^T) / m >= 0), the sum is positive semidefinite and
    Weyl's inequality gives lambda_min(D(q)) >= min_l rotor_l.  None when a link fails the
    check or the smallest rotor inertia is not positive.
    """
    params = np.asarray(robot.parameters, dtype=float).reshape(robot.n, PARAMS_PER_LINK)
    for p in params:
        m = Fraction(float(p[0]))
        mc = [Fraction(float(v)) for v in p[1:4]]
        i_o = [[Fraction(float(p[4])), Fraction(float(p[5])), Fraction(float(p[6]))],
               [Fraction(float(p[5])), Fraction(float(p[7])), Fraction(float(p[8]))],
               [Fraction(float(p[6])), Fraction(float(p[8])), Fraction(float(p[9]))]]
        if m < 0 or (m == 0 and any(v != 0 for v in mc)):
            return None
        if m > 0:
            sq = sum(v * v for v in mc)
            i_o = [[i_o[i][j] - ((sq if i == j else 0) - mc[i] * mc[j]) / m for j in range(3)]
                   for i in range(3)]
        if not _psd_exact(i_o):
            return None
    low = float(params[:, PARAMS_PER_LINK - 1].min())
    return low if low > 0 else None


def _eig_search(task: tuple[str, str, np.ndarray, np.ndarray, dict[str, Any]]
                ) -> GlobalMaxResult:
    """One of the two searches of :func:`prove_inertia_eigs` (``"min"``: lambda_min,
    ``"max"``: lambda_max of D) over a box; runs in a worker process when asked (the
    CasADi function travels serialised)."""
    sense, text, lo, hi, opts = task
    f = ca.Function.deserialize(text)
    itv = IntervalFunction(f)
    if sense == "min":
        return global_min(None, (lo, hi),
                          upper_bound=FORMS[EIG_FORMS["min"]].bounder(itv),
                          evaluate=lambda x: float(np.linalg.eigvalsh(np.asarray(f(x)))[0]),
                          **opts)
    return global_max(None, (lo, hi), upper_bound=FORMS[EIG_FORMS["max"]].bounder(itv),
                      evaluate=lambda x: float(np.linalg.eigvalsh(np.asarray(f(x)))[-1]),
                      split_score=bernstein_first(itv, jacobian_smear(itv)), **opts)


def bernstein_first(itv: IntervalFunction, score: Callable[[np.ndarray, np.ndarray],
                                                           np.ndarray]
                    ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``score`` with every angle side wider than the Bernstein form allows (2
    :data:`~.bernstein.MAX_HALF_WIDTH`) split first, widest first, when the form applies
    to the matrix (at most :data:`~.bernstein.MAX_TERMS` terms): the search by
    ``score`` alone may leave a side at 2 pi, and the box without the form.  Measured on
    the UR5's sigma2 (5 angles): the smear alone ended at 12.68 against 5.00 attained
    after 10 751 boxes."""
    structure = trig_structure(itv.f)
    if structure is None or trig_terms(structure) > BERNSTEIN_MAX_TERMS:
        return score
    return wide_first(structure.angle, score)


def _sampled_min(f: ca.Function, box: tuple[np.ndarray, np.ndarray], seed: int,
                 samples: int = 512) -> float:
    """min lambda_min(D) over a seeded uniform sample of the box (a value reached)."""
    pts = np.random.default_rng(seed).uniform(box[0], box[1], (samples, box[0].size))
    mats = np.asarray(f.map(samples)(pts.T), dtype=float).T.reshape(samples, *f.size_out(0))
    return float(np.linalg.eigvalsh(mats)[:, 0].min())


def prove_inertia_eigs(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                       max_boxes: int = 200_000, max_time_s: float | None = None,
                       seed: int = 0, processes: int = 1,
                       record: bool = False,
                       witnesses: tuple[Any, Any] = (None, None)) -> InertiaEigs:
    """Proven sigma1 <= min lambda_min(D) and sigma2 >= max lambda_max(D) (eq. 1.2).

    Per box, the matrix Bernstein bounds of
    :func:`~robocert.certifier.proven.bernstein.bernstein_eig_bound` where they apply, else
    the second-order Taylor-vertex bounds of
    :func:`~robocert.certifier.proven.taylor.taylor_eig_bounds` with the trigonometric
    Hessian enclosure (forms ``sym_eig_lower_bernstein`` and ``sym_eig_upper_bernstein``
    of :mod:`~robocert.certifier.proven.enclosures`, :data:`EIG_FORMS`); at a point the
    exact eigenvalues.
    The sigma1 search bisects boxes along their widest coordinate (relative to the search
    box), the sigma2 search along the largest :func:`jacobian_smear`: measured on random
    5-joint arms (``benchmarks/proofs_at_scale.py``), each needs several times fewer
    boxes that way than the other way.
    D is :func:`reduced_inertia`, searched over the joints it depends on.  When the
    :func:`rotor_floor` is within ``rel_gap`` of the least lambda_min(D) of a seeded sample
    (so of the minimum), the sigma1 search is skipped (3 boxes) and the floor is the bound.
    The two searches are independent and run in two worker processes when ``processes`` is
    at least 2 (the results do not depend on it).

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap of each of the two searches.
        max_boxes, max_time_s, seed: passed to :func:`global_max` / :func:`global_min`.
        processes: worker processes (1: both searches in this process).
        record: keep each search's final cover (``sigma1.cover``, ``sigma2.cover``).
        witnesses: joint vectors (n,) of a small lambda_min and of a large lambda_max (or
            None), offered to the two searches as incumbents: a search stops when its
            bound is within ``rel_gap`` of the best value it has reached, so a good one
            from the start saves boxes (the bounds come from the cover alone).

    Returns:
        :class:`InertiaEigs`.
    """
    lo, hi = _check_box(box, robot.n, robot)
    f, variables = _matrix_problem(robot, "D")
    sub = (lo[variables], hi[variables])
    opts = {"rel_gap": rel_gap, "max_boxes": max_boxes, "max_time_s": max_time_s, "seed": seed,
            "record": record}
    text = f.serialize()
    floor = rotor_floor(robot)
    min_opts = opts
    if floor is not None and floor >= (1.0 - rel_gap) * _sampled_min(f, sub, seed):
        # the rotor floor is already within the gap of a value reached: no search needed
        min_opts = {**opts, "max_boxes": 3}
    tasks = [("min", text, sub[0], sub[1], {**min_opts,
                                            "incumbents": _offered(witnesses[0], variables)}),
             ("max", text, sub[0], sub[1], {**opts,
                                            "incumbents": _offered(witnesses[1], variables)})]
    if processes > 1:
        with ProcessPoolExecutor(2, mp_context=get_context("fork")) as pool:
            r1, r2 = pool.map(_eig_search, tasks)
    else:
        r1, r2 = (_eig_search(t) for t in tasks)
    fill = _fill_point(lo, hi)
    method = ("branch and bound over the joints the reduced D depends on; matrix Bernstein "
              "bound of the half-angle form of D per box (second-order Taylor-vertex bound "
              "where it does not apply)")
    # global_min returns its proven lower bound in the field ``upper``
    lower, gap, status, method1 = min(r1.upper, r1.attained), r1.gap, r1.status, method
    raised = floor is not None and floor > lower
    if raised:
        lower = min(floor, r1.attained)
        gap = (r1.attained - lower) / max(abs(r1.attained), 1e-300)
        status = "converged" if gap <= rel_gap else status
        method1 = (method + "; raised to the smallest rotor inertia (D = sum of positive "
                   "semidefinite link terms + diag(rotor inertias), Weyl)")
    s1 = ProvenMin(lower=lower, attained=r1.attained,
                   witness=_embed(r1.witness, variables, fill), gap=gap,
                   boxes_processed=r1.boxes_processed, time_s=r1.time_s, status=status,
                   method=method1, variables=tuple(variables), quantity="min lambda_min(D)",
                   cover=r1.cover, rotor_floor=raised)
    s2 = _rebrand(r2, _embed(r2.witness, variables, fill), variables, "max lambda_max(D)",
                  method)
    return InertiaEigs(sigma1=s1, sigma2=s2)
