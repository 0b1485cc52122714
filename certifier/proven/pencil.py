"""Proven gamma of eq. 1.3 as the largest norm of the symmetric Christoffel pencil.

With the Christoffel symbols c_{ijk} of eq. 2.23 (c_{ijk} = c_{jik}) and C(q, qdot)[a, b] =
sum_i c_{iba} qdot_i (eq. 2.2), let Gamma_a(q) be the symmetric n x n matrix
Gamma_a[i, b] = c_{iba}(q) and, for y in R^n, Gamma(q, y) = sum_a y_a Gamma_a(q).  Then for
unit w, x and y,

    y^T C(q, w) x = sum_{a, i, b} y_a c_{iba} w_i x_b = w^T Gamma(q, y) x,

so gamma = max ||C(q, w)||_2 over q and unit w is the maximum over q and unit w, x, y of
w^T Gamma(q, y) x.  For a symmetric matrix A the maximum of w^T A x over unit w and x is
||A||_2 (the largest singular value), and it is reached with w = x (a unit eigenvector of
the eigenvalue of largest magnitude).  Hence

    gamma = max over q and unit y of ||Gamma(q, y)||_2 = max(lambda_max, -lambda_min),

the velocity sphere of eq. 1.3 traded for the sphere of y, with a matrix that is linear in
y and, unlike C^T C of :mod:`~robocert.certifier.proven.spectral`, of the degree of the
Christoffel symbols in q (at most 2 in each angle).  ||Gamma(q, -y)|| = ||Gamma(q, y)||, so
the half sphere of :func:`~robocert.certifier.proven.spectral.angle_box` (hyperspherical
angles in [0, pi]^(n-1), its covering argued in that module) reaches the maximum.

Per box the matrix Bernstein form bounds the norm (``sym_norm_upper_bernstein`` of
:mod:`~robocert.certifier.proven.enclosures`: Gamma is a trigonometric polynomial in the
joint angles and the hyperspherical angles, a polynomial in the prismatic offsets); the
search (:func:`~robocert.certifier.globalopt.global_max`) splits the angle sides wider than
the form allows first and never a polynomial variable of degree at most 1: along it the
Bernstein coefficients of the two children are the parent's and their averages, whose norm
is no larger (the norm is convex), so the larger of the children's bounds is the parent's
(up to rounding): such a split never lowers the bound of the part of the box that holds
the maximum.  Its incumbent is offered
from a witness (q, qdot) of the maximum found by local solves: y is the left singular
vector of C(q, qdot).  The search runs when the form's terms per entry are at most
:data:`~robocert.certifier.proven.bernstein.MAX_TERMS` (else None): measured on the random
5-joint R-P-P-P-P arms of ``tests.random_serial`` (seeds 4 and 7, 8 dimensions, 1 296
terms), where the Gram bound of ||C||_F stops 26-27 % above max ||C||_2, the search with
the witness reaches 1 % in 2 000-3 200 boxes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import global_max
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.bernstein import MAX_TERMS, wide_first
from robocert.certifier.proven.coriolis import (
    coriolis_unfolding,
    search_result,
    structural_zero,
    zero_result,
)
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.inertia_gravity import jacobian_smear
from robocert.certifier.proven.reduction import _check_box, _fill_point, _variables
from robocert.certifier.proven.results import ProvenResult
from robocert.certifier.proven.spectral import spectral_root, sphere_point
from robocert.certifier.proven.trig_poly import TrigStructure, trig_structure, trig_terms

__all__ = ["PENCIL_FORM", "christoffel_pencil", "sphere_angles", "pencil_split",
           "pencil_incumbent", "prove_coriolis_pencil", "prove_sphere_norm"]

#: The enclosure form of the search (an upper bound of ||Gamma(q, y)||_2 per box).
PENCIL_FORM = "sym_norm_upper_bernstein"


def christoffel_pencil(robot: Any) -> tuple[ca.Function, list[int]]:
    """(Gamma, joints): Gamma(x) = sum_a y_a Gamma_a(q) of the module docstring as a
    Function of x = (the joints it depends on, the hyperspherical angles of y) (kg m^2),
    and those joints (0-based)."""
    n = robot.n
    m, q = coriolis_unfolding(robot)           # m[a n + b, i] = c_{iba}
    theta = ca.SX.sym("theta", max(n - 1, 0))
    y = sphere_point(theta, n)
    g = ca.SX.zeros(n, n)
    for i in range(n):
        for b in range(i, n):
            g[i, b] = sum(y[a] * m[a * n + b, i] for a in range(n))
            g[b, i] = g[i, b]  # one node per pair: c_{iba} = c_{bia}
    variables = _variables(g, q)
    x = ca.vertcat(*[q[k] for k in variables], theta)
    return ca.Function("christoffel_pencil", [x], [g], {"cse": True}), variables


def sphere_angles(y: np.ndarray) -> np.ndarray:
    """Angles theta in [0, pi]^(n-1) with sphere_point(theta) = +-y / ||y|| (the sign that
    puts the point on the half sphere y_n >= 0)."""
    y = np.asarray(y, dtype=float)
    y = y / np.linalg.norm(y)
    if y[-1] < 0:
        y = -y
    theta = np.zeros(max(y.size - 1, 0))
    for k in range(y.size - 1):
        rest = float(np.linalg.norm(y[k:]))
        theta[k] = np.arccos(np.clip(y[k] / rest, -1.0, 1.0)) if rest > 0 else 0.0
    return theta


def smear_split(itv: IntervalFunction, structure: TrigStructure | None
                ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """A split score: polynomial variables of degree <= 1 never (score 0), the others by
    :func:`jacobian_smear`, ``structure`` being ``trig_structure(itv.f)``.  It steers the
    search only."""
    smear = jacobian_smear(itv)
    if structure is None:
        return smear
    linear = ~np.array(structure.angle, dtype=bool) & (structure.degree.max(axis=0) <= 1)
    return lambda lo, hi: np.where(linear[None, :], 0.0, smear(lo, hi))


def pencil_split(itv: IntervalFunction, structure: TrigStructure | None
                 ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The split score of the search (module docstring): angle sides wider than the
    Bernstein form allows first, widest first
    (:func:`~robocert.certifier.proven.bernstein.wide_first`), then :func:`smear_split`.
    It steers the search only."""
    split = smear_split(itv, structure)
    return split if structure is None else wide_first(structure.angle, split)


def pencil_incumbent(robot: Any, variables: list[int], q: np.ndarray, qdot: np.ndarray
                     ) -> np.ndarray:
    """The search point of a witness (q, qdot): the joints ``variables`` of q and the angles
    of y, the left singular vector of C(q, qdot) (then ||Gamma(q, y)|| >= y^T C(q, w) x =
    ||C(q, w)|| for w = qdot / ||qdot|| and x its right singular vector)."""
    q = np.asarray(q, dtype=float)
    c = np.asarray(robot.sym.C(q, np.asarray(qdot, dtype=float)), dtype=float)
    y = np.linalg.svd(c)[0][:, 0]
    return np.concatenate([q[variables], sphere_angles(y)])


def _norm(f: ca.Function) -> Callable[[np.ndarray], float]:
    return lambda x: float(np.abs(np.linalg.eigvalsh(np.asarray(f(x), dtype=float))).max())


def prove_coriolis_pencil(robot: Any, box: Any = None, rel_gap: float = 0.01,
                          max_boxes: int = 30_000, max_time_s: float | None = None,
                          seed: int = 0, record: bool = False,
                          witness: tuple[np.ndarray, np.ndarray] | None = None,
                          processes: int = 1) -> ProvenResult | None:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over a box (module docstring), or
    None when the Bernstein form would not apply (Gamma's trigonometric structure not
    proven, or more than :data:`~robocert.certifier.proven.bernstein.MAX_TERMS` terms).

    ``upper`` (kg m^2) is the proven gamma, also when ``status`` is ``"budget"``;
    ``attained`` is ||Gamma(q, y)||_2 at the search's witness, at most max over unit w of
    ||C(q, w)||_2 there (so at most gamma); ``witness`` holds its q in full coordinates; the cover
    (``record``) holds the bounds over (joints, angles), named as
    :func:`~robocert.certifier.proven.spectral.cover_coordinates` names them.

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`~robocert.certifier.proven.reduction.serial_box`).
        rel_gap: relative gap of gamma.
        max_boxes, max_time_s, seed, record, processes: passed to :func:`global_max`.
        witness: (q, qdot), a point near the maximum (steers the search only).

    Returns:
        :class:`ProvenResult`, or None.
    """
    method = ("||C(q, w)||_2 = max over unit y of ||sum_a y_a Gamma_a(q)||_2, Gamma_a[i, b] = "
              "c_iba symmetric; branch and bound over the joints and the hyperspherical "
              "angles of y in [0, pi]^(n-1) (matrix Bernstein form)")
    return prove_sphere_norm(
        robot, box, christoffel_pencil, PENCIL_FORM, MAX_TERMS, _norm, method,
        "max ||Gamma(q, y)||_2 over unit y",
        lambda variables: [] if witness is None else [
            pencil_incumbent(robot, variables, *witness)],
        rel_gap=rel_gap, max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
        record=record, processes=processes)


def prove_sphere_norm(robot: Any, box: Any, build: Callable[[Any], tuple[ca.Function,
                                                                       list[int]]],
                      form: str, max_terms: int,
                      norm: Callable[[ca.Function], Callable[[np.ndarray], float]],
                      method: str, quantity: str,
                      incumbents: Callable[[list[int]], list[np.ndarray]], rel_gap: float,
                      max_boxes: int, max_time_s: float | None, seed: int, record: bool,
                      root: Callable[[np.ndarray, np.ndarray, list[int], int],
                                     tuple[np.ndarray, np.ndarray]] = spectral_root,
                      processes: int = 1,
                      split: Callable[[IntervalFunction, Any], Callable[
                          [np.ndarray, np.ndarray], np.ndarray]] | None = None
                      ) -> ProvenResult | None:
    """The search shared by the pencil and the torque
    (:mod:`~robocert.certifier.proven.torque`): the largest norm of ``build(robot)``'s
    function over (its joints of the box, the hyperspherical angles), bounded per box by
    the enclosure ``form`` and at points by ``norm(f)``, split by :func:`pencil_split`;
    None when its trigonometric structure is not proven or has more than ``max_terms``
    terms; ``incumbents(joints)`` are offered before the search; ``root(lo, hi, joints,
    n)`` is the search box (the joints, then the angles); ``split(itv, structure)`` the
    split score (:func:`pencil_split` by default)."""
    n = robot.n
    lo, hi = _check_box(box, n, robot)
    f, variables = build(robot)
    fill = _fill_point(lo, hi)
    if structural_zero(f):
        return zero_result(fill, method, quantity)
    structure = trig_structure(f)
    if structure is None or trig_terms(structure) > max_terms:
        return None
    itv = IntervalFunction(f)
    res = global_max(None, root(lo, hi, variables, n), rel_gap=rel_gap,
                     max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
                     upper_bound=FORMS[form].bounder(itv), evaluate=norm(f),
                     record=record, split_score=(split or pencil_split)(itv, structure),
                     incumbents=incumbents(variables), processes=processes)
    return search_result(res, variables, fill, method, quantity, square_root=False)
