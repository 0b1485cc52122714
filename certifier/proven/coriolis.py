"""Proven gamma of eq. 1.3 from the Gram matrix of the Coriolis unfolding.

With ``M[(a, b), i] = c_{iba}(q)`` (the Christoffel symbols of eq. 2.23, so that
``C(q, qdot) = M(q) qdot`` reshaped, eq. 2.2),

    ||C(q, qdot)||_2 <= ||C(q, qdot)||_F = ||M(q) qdot|| <= sqrt(lambda_max(G(q))) ||qdot||,

``G = M^T M`` (n x n, symmetric positive semidefinite).  So gamma = sqrt(max_q
lambda_max(G(q))) bounds ||C|| / ||qdot|| over the box.  The maximum over q is proven by
branch and bound with the Taylor-vertex form ``sym_eig_upper_taylor2`` of
:mod:`~robocert.certifier.proven.enclosures` over the joints G depends on.  Unlike Theorem
2.1 (the maxima of the symbols taken one by one) or the sums of absolute Fourier
coefficients of :func:`robocert.certifier.bounds.gamma.frobenius_gamma`, the maximum is
taken after the symbols are combined, and prismatic joints are searched within their
limits like the revolute ones.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import GlobalMaxResult, global_max
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.reduction import (
    _check_box,
    _embed,
    _fill_point,
    _variables,
    reduced_christoffel,
)
from robocert.certifier.proven.results import ProvenResult
from robocert.certifier.proven.taylor import MAX_VARIABLES

__all__ = ["coriolis_unfolding", "coriolis_gram", "prove_coriolis_gram", "GRAM_FORM",
           "MAX_GRAM_VARIABLES", "structural_zero", "sqrt_upper", "zero_result",
           "prove_sqrt_lambda_max", "search_result"]

#: The enclosure form of the search (an upper bound of lambda_max(G) per box).
GRAM_FORM = "sym_eig_upper_taylor2"
#: G of more joints is not searched, unless they are all prismatic: on the trigonometric
#: entries of revolute joints the 2^m vertices and the m^2 Hessian blocks of the form make
#: a box cost too much and the boxes many (5-joint arms whose G depends on 4 joints, 2 to 4
#: of them revolute: 13 000-50 000 boxes in 45-60 s, gaps of 57 % to 12 times), and gamma
#: comes from the other candidates; a G polynomial in 4 prismatic joints converges to 1 %
#: in 700-900 boxes (0.4-0.5 s), its Taylor remainder being exact up to the quartic terms.
MAX_GRAM_VARIABLES = 3


def coriolis_unfolding(robot) -> tuple[ca.SX, ca.SX]:
    """(M, q): M[(a, b), i] = c_{iba}(q), the Christoffel symbols of
    :func:`reduced_christoffel` arranged so that C(q, qdot) = M(q) qdot reshaped (eq. 2.2),
    shape (n^2, n), and the joint symbols q."""
    n = robot.n
    chris, q = reduced_christoffel(robot)
    m = ca.SX.zeros(n * n, n)
    for a in range(n):
        for b in range(n):
            for i in range(n):
                m[a * n + b, i] = chris[i + n * b + n * n * a]
    return m, q


def coriolis_gram(robot) -> tuple[ca.Function, list[int]]:
    """G(q) = M(q)^T M(q) of the module docstring (:func:`coriolis_unfolding`), as a
    Function of the joints it depends on (kg^2 m^4), and those joints (0-based)."""
    n = robot.n
    m, q = coriolis_unfolding(robot)
    g = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            g[i, j] = ca.dot(m[:, i], m[:, j])
            g[j, i] = g[i, j]  # one node per pair: G is symmetric
    variables = _variables(g, q)
    x = ca.vertcat(*[q[k] for k in variables])
    return ca.Function("coriolis_gram", [x], [g], {"cse": True}), variables


def structural_zero(f: ca.Function) -> bool:
    """Whether the output of the SX Function ``f`` is a structural zero (its expression in
    terms of the input; ``f.sx_out`` would be a fresh symbol, never zero)."""
    return bool(ca.SX(f(f.sx_in(0))).is_zero())


def _sqrt_up(x: float) -> float:
    """An upper bound of sqrt(x) for x >= 0 (the float square root is correctly rounded,
    one step up makes it an upper bound)."""
    return float(np.nextafter(np.sqrt(max(x, 0.0)), np.inf))


def sqrt_upper(res: GlobalMaxResult) -> float:
    """Proven square root of the maximum of a lambda_max search: ``res.upper`` is the
    largest bound of a box left live (the search stopped on its budget or its gap) or the
    incumbent, so it holds whether or not the search converged; ``attained`` (a float
    eigenvalue at a point) is taken too, so that the value is never below the witness's;
    the square root is rounded up."""
    return _sqrt_up(max(res.upper, res.attained))


def zero_result(fill: np.ndarray, method: str, quantity: str) -> ProvenResult:
    """The result of a search whose matrix is a structural zero: 0, with no search."""
    return ProvenResult(attained=0.0, upper=0.0, witness=fill, gap=0.0, boxes_processed=0,
                        time_s=0.0, status="converged", method=method, variables=(),
                        quantity=quantity)


def prove_sqrt_lambda_max(f: ca.Function, root: tuple[np.ndarray, np.ndarray],
                          variables: list[int], fill: np.ndarray, method: str, quantity: str,
                          evaluate, rel_gap: float, max_boxes: int,
                          max_time_s: float | None, seed: int, record: bool,
                          processes: int = 1) -> ProvenResult:
    """Proven sqrt(max lambda_max(f)) over the box ``root`` by :func:`global_max` with the
    form :data:`GRAM_FORM` (to the relative gap ``2 rel_gap`` of lambda_max, so about
    ``rel_gap`` of its square root): ``upper`` by :func:`sqrt_upper`, ``attained`` the
    square root of ``evaluate`` (a float lambda_max) at the witness, whose first
    ``len(variables)`` coordinates are the joints ``variables`` (embedded in ``fill``)."""
    res = global_max(None, root, rel_gap=2 * rel_gap, max_boxes=max_boxes,
                     max_time_s=max_time_s, seed=seed,
                     upper_bound=FORMS[GRAM_FORM].bounder(IntervalFunction(f)),
                     evaluate=evaluate, record=record, processes=processes)
    return search_result(res, variables, fill, method, quantity, square_root=True)


def search_result(res: GlobalMaxResult, variables: list[int], fill: np.ndarray, method: str,
                  quantity: str, square_root: bool) -> ProvenResult:
    """The :class:`ProvenResult` of a matrix search ``res`` over (the joints
    ``variables``, then any further coordinates): with ``square_root`` the search was of
    a square (``upper`` by :func:`sqrt_upper`, ``attained`` the square root), else
    ``upper`` is max(res.upper, res.attained); the witness's joints embedded in ``fill``."""
    if square_root:
        upper, attained = sqrt_upper(res), float(np.sqrt(max(res.attained, 0.0)))
    else:
        upper, attained = max(res.upper, res.attained), float(res.attained)
    witness = None if res.witness is None else res.witness[:len(variables)]
    return ProvenResult(attained=attained, upper=upper,
                        witness=_embed(witness, variables, fill),
                        gap=float((upper - attained) / max(attained, 1e-300)),
                        boxes_processed=res.boxes_processed, time_s=res.time_s,
                        status=res.status, method=method, cover=res.cover,
                        variables=tuple(variables), quantity=quantity)


def prove_coriolis_gram(robot, box=None, rel_gap: float = 0.01, max_boxes: int = 100_000,
                        max_time_s: float | None = None, seed: int = 0,
                        record: bool = False, processes: int = 1) -> ProvenResult | None:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over a box (module docstring), or
    None when G depends on more than :data:`MAX_GRAM_VARIABLES` joints and one of them is
    revolute (or more than the Taylor form's ``MAX_VARIABLES``).

    The search maximises lambda_max(G) to the relative gap ``2 rel_gap`` (gamma is its
    square root, so its gap is about half of that).  ``upper`` and ``attained`` are square
    roots (kg m^2): ``upper`` the proven gamma, ``attained`` sqrt(lambda_max(G)) at the
    witness, a value of the Frobenius bound, not of ||C||; the cover (``record``) holds
    the bounds of lambda_max(G) itself.

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`~robocert.certifier.proven.reduction.serial_box`).
        rel_gap: relative gap of gamma.
        max_boxes, max_time_s, seed, record, processes: passed to :func:`global_max`.

    Returns:
        :class:`ProvenResult` (witness in full coordinates), or None.
    """
    lo, hi = _check_box(box, robot.n, robot)
    f, variables = coriolis_gram(robot)
    fill = _fill_point(lo, hi)
    method = ("||C||_2 <= ||C||_F <= sqrt(lambda_max(M^T M)) ||qdot||, branch and bound of "
              "lambda_max(M^T M) over the joints it depends on (Taylor-vertex form)")
    quantity = "max sqrt(lambda_max(G))"
    if structural_zero(f):
        return zero_result(fill, method, quantity)
    revolute = [k for k in variables if robot.desc.links[k].revolute]
    if len(variables) > MAX_GRAM_VARIABLES and (revolute or len(variables) > MAX_VARIABLES):
        return None
    return prove_sqrt_lambda_max(
        f, (lo[variables], hi[variables]), variables, fill, method, quantity,
        lambda x: float(np.linalg.eigvalsh(np.asarray(f(x)))[-1]), rel_gap, max_boxes,
        max_time_s, seed, record, processes)
