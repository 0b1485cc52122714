"""Proven gamma of eq. 1.3 as the largest Coriolis torque at unit speed.

With the symmetric Christoffel pencil Gamma(q, y) = sum_a y_a Gamma_a(q), Gamma_a[i, b] =
c_{iba} (:mod:`~robocert.certifier.proven.pencil`), gamma = max over q and unit y of
||Gamma(q, y)||_2.  For a symmetric matrix the spectral norm is the largest |x^T A x| over
unit x, and

    x^T Gamma(q, y) x = sum_{a, i, b} y_a c_{iba} x_i x_b = y^T h(q, x),
    h(q, x) = C(q, x) x   (h_a = sum_{i, b} c_{iba} x_i x_b, eq. 2.2),

the Coriolis and centripetal torque at the velocity x.  The largest y^T h over unit y is
||h||, so

    gamma = max over q and unit x of ||C(q, x) x||_2,

a vector function, quadratic in x, instead of a matrix whose norm must be bounded: per box
the bound is the largest Euclidean norm of the Bernstein coefficient vectors over their
weights (``vec_norm_upper_bernstein`` of :mod:`~robocert.certifier.proven.enclosures`), no
eigenvalue and no factorisation.  h(q, -x) = h(q, x), so the half sphere of
:func:`~robocert.certifier.proven.spectral.angle_box` (hyperspherical angles theta in [0,
pi]^(n-1)) reaches the maximum.  h has degree 2 in each angle of x where the pencil has
degree 1, so its form has more terms; where both apply this one costs less per box.

The first angle enters only through the products x_i x_b, with x_1 = cos theta_1 and
every other x_b = sin theta_1 u_b (u the unit vector of theta_2, ...): cos^2, cos sin and
sin^2 of theta_1, which are (1 + cos phi) / 2, sin phi / 2 and (1 - cos phi) / 2 of phi =
2 theta_1.  So h is written in phi over [0, 2 pi] (:func:`torque_root`), of degree 1: 3
Bernstein coefficients in that variable where theta_1 has 5.  Measured on random arm 5
(the certificate's witness as incumbent, one process after the other): 4 051 boxes in 25.1
s over phi, 3 959 boxes in 44.3 s over theta_1; arm 4 (6 000 terms over theta_1, 3 600 over
phi) 1 189 boxes in 0.8 s against 847 in 1.0 s, where the pencil takes 1 995 boxes.

The search (:func:`~robocert.certifier.globalopt.global_max`) splits as the pencil's
(:func:`~robocert.certifier.proven.pencil.pencil_split`: the argument that a polynomial
variable of degree at most 1 is never worth splitting holds for any convex norm of the
coefficients).  Its incumbents are offered from a witness (q, qdot) of the maximum found
by local solves: x = qdot / ||qdot|| and the right singular vector of C(q, qdot)
(:func:`torque_angles`).  The
search runs when the form has at most
:data:`~robocert.certifier.proven.bernstein.MAX_VEC_TERMS` terms per entry (else None).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import global_max
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.interval.rounding import PI_UP
from robocert.certifier.proven.bernstein import MAX_VEC_TERMS, wide_first
from robocert.certifier.proven.coriolis import (
    coriolis_unfolding,
    search_result,
    structural_zero,
    zero_result,
)
from robocert.certifier.proven.faces import FaceBound, face_point, face_root
from robocert.certifier.proven.inertia_gravity import jacobian_smear
from robocert.certifier.proven.pencil import prove_sphere_norm, sphere_angles
from robocert.certifier.proven.reduction import _check_box, _fill_point, _variables
from robocert.certifier.proven.results import ProvenResult
from robocert.certifier.proven.spectral import spectral_root, sphere_point

__all__ = ["TORQUE_FORM", "PHI_HI", "coriolis_torque", "torque_root", "torque_angles",
           "torque_incumbents", "witness_directions", "prove_coriolis_torque",
           "coriolis_faces",
           "prove_coriolis_faces"]

#: The enclosure form of the search (an upper bound of ||h(q, x)||_2 per box).
TORQUE_FORM = "vec_norm_upper_bernstein"
#: Upper end of phi = 2 theta_1: twice the float above pi (exact), so [0, PHI_HI] holds
#: [0, 2 pi].
PHI_HI = 2.0 * PI_UP


def coriolis_torque(robot: Any, block: list[int] | None = None
                    ) -> tuple[ca.Function, list[int]]:
    """(h, joints): h(x) = C(q, w) w with w the unit vector of the hyperspherical angles,
    the first written as phi = 2 theta_1 (module docstring), a Function of x = (the joints
    it depends on, phi, theta_2, ...) with a column output (N m per (rad/s)^2), and those
    joints (0-based).

    With ``block`` (joint indices, 0-based, increasing) w is a unit velocity of those joints
    only, the others at rest: p = len(block) components and p - 1 angles
    (:mod:`~robocert.certifier.proven.blocks`); h keeps all n rows."""
    n = robot.n
    block = list(range(n)) if block is None else [int(j) for j in block]
    p = len(block)
    m, q = coriolis_unfolding(robot)           # m[a n + b, i] = c_{iba}
    angles = ca.SX.sym("theta", max(p - 1, 0))
    if p == 1:
        ww = [[ca.SX(1.0)]]                     # w w^T of the unit w = (1)
    else:
        phi, u = angles[0], sphere_point(angles[1:], p - 1)
        cos2, sin2 = 0.5 + 0.5 * ca.cos(phi), 0.5 - 0.5 * ca.cos(phi)   # cos^2, sin^2 theta_1
        cs = 0.5 * ca.sin(phi)                                        # cos sin theta_1
        ww = [[cos2] + [cs * u[b] for b in range(p - 1)]]
        ww += [[cs * u[i]] + [sin2 * u[i] * u[b] for b in range(p - 1)] for i in range(p - 1)]
    h = ca.vertcat(*[sum(m[a * n + block[b], block[i]] * ww[i][b]
                         for i in range(p) for b in range(p)) for a in range(n)])
    variables = _variables(h, q)
    x = ca.vertcat(*[q[k] for k in variables], angles)
    return ca.Function("coriolis_torque", [x], [h], {"cse": True}), variables


def torque_root(lo: np.ndarray, hi: np.ndarray, variables: list[int], n: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """The search box of :func:`coriolis_torque`: the joint box over ``variables``, phi in
    [0, :data:`PHI_HI`], the other angles in [0, ANGLE_HI] (those of
    :func:`~robocert.certifier.proven.spectral.spectral_root`)."""
    rlo, rhi = spectral_root(lo, hi, variables, n)
    if n > 1:
        rhi[len(variables)] = PHI_HI
    return rlo, rhi


def torque_angles(x: np.ndarray) -> np.ndarray:
    """The angles (phi, theta_2, ...) of :func:`coriolis_torque` of the unit vector +-x /
    ||x||: those of :func:`~robocert.certifier.proven.pencil.sphere_angles`, the first
    doubled."""
    theta = sphere_angles(x)
    theta[:1] *= 2.0
    return theta


def torque_incumbents(robot: Any, variables: list[int], q: np.ndarray, qdot: np.ndarray,
                      block: list[int] | None = None) -> list[np.ndarray]:
    """Search points of a witness (q, qdot): the joints ``variables`` of q with the angles
    (:func:`torque_angles`) of qdot and of the right singular vector of C(q, qdot), or,
    for a search over a ``block`` of joints (:func:`coriolis_torque`), of their parts in
    the block where those are not zero."""
    q = np.asarray(q, dtype=float)
    out = []
    for x in witness_directions(robot, q, qdot):
        part = x if block is None else np.asarray(x, dtype=float)[block]
        if np.linalg.norm(part) > 1e-12:
            out.append(np.concatenate([q[variables], torque_angles(part)]))
    return out


def witness_directions(robot: Any, q: np.ndarray, qdot: np.ndarray) -> list[np.ndarray]:
    """The velocities a search of the torque starts from at a witness (q, qdot): qdot and
    the right singular vector of C(q, qdot)."""
    qdot = np.asarray(qdot, dtype=float)
    c = np.asarray(robot.sym.C(np.asarray(q, dtype=float), qdot), dtype=float)
    return [qdot, np.linalg.svd(c)[2][0]]


def _norm(f: ca.Function) -> Callable[[np.ndarray], float]:
    return lambda x: float(np.linalg.norm(np.asarray(f(x), dtype=float)))


def prove_coriolis_torque(robot: Any, box: Any = None, rel_gap: float = 0.01,
                          max_boxes: int = 30_000, max_time_s: float | None = None,
                          seed: int = 0, record: bool = False,
                          witness: tuple[np.ndarray, np.ndarray] | None = None,
                          processes: int = 1) -> ProvenResult | None:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over a box (module docstring), or
    None when the Bernstein form would not apply (the structure of h not proven, or more
    than :data:`~robocert.certifier.proven.bernstein.MAX_VEC_TERMS` terms).

    ``upper`` (kg m^2) is the proven gamma, also when ``status`` is ``"budget"``;
    ``attained`` is ||C(q, x) x|| at the search's witness for a unit x, at most ||C(q, x)||_2
    there (so at most gamma); ``witness`` holds its q in full coordinates; the cover
    (``record``) holds the bounds over (joints, angles), named as
    :func:`~robocert.certifier.proven.spectral.cover_coordinates` names them.  The
    arguments are those of :func:`~robocert.certifier.proven.pencil.prove_coriolis_pencil`.
    """
    method = ("||C(q, w)||_2 over unit w = max over unit x of ||C(q, x) x||_2 (the pencil "
              "Gamma_a[i, b] = c_iba is symmetric); branch and bound over the joints and the "
              "hyperspherical angles of x, phi = 2 theta_1 in [0, 2 pi] and theta_2, ... in "
              "[0, pi] (vector Bernstein form)")
    return prove_sphere_norm(
        robot, box, coriolis_torque, TORQUE_FORM, MAX_VEC_TERMS, _norm, method,
        "max ||C(q, x) x||_2 over unit x",
        lambda variables: [] if witness is None else torque_incumbents(robot, variables,
                                                                       *witness),
        rel_gap=rel_gap, max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
        record=record, root=torque_root, processes=processes)


def _torque(m: ca.SX, x: list[Any], n: int) -> ca.SX:
    """h = C(q, x) x from the unfolding ``m`` (m[a n + b, i] = c_iba) and the entries of x."""
    return ca.vertcat(*[sum(m[a * n + b, i] * x[i] * x[b] for i in range(n) for b in range(n))
                        for a in range(n)])


def coriolis_faces(robot: Any) -> tuple[ca.Function, list[int]]:
    """(F, joints): the torques h_k(q, u) = C(q, x) x at x = (u_1, ..., 1 at k, ...,
    u_(n-1)) of the n faces stacked, rows k n to k n + n - 1 (N m per (rad/s)^2), a
    Function of (the joints they depend on, u_1, ..., u_(n-1))
    (:mod:`~robocert.certifier.proven.faces`), and those joints (0-based)."""
    n = robot.n
    m, q = coriolis_unfolding(robot)
    u = ca.SX.sym("u", max(n - 1, 0))
    blocks = [_torque(m, [u[j] for j in range(k)] + [ca.SX(1.0)]
                      + [u[j] for j in range(k, n - 1)], n) for k in range(n)]
    h = ca.vertcat(*blocks)
    variables = _variables(h, q)
    x = ca.vertcat(*[q[k] for k in variables], u)
    return ca.Function("coriolis_faces", [x], [h], {"cse": True}), variables


def _face_split(bound: FaceBound, f: ca.Function) -> Callable[[np.ndarray, np.ndarray],
                                                              np.ndarray]:
    """The split score: v first while a box spans two slots, then the angle sides too
    wide for the form, then the interval smear of ||h_k|| / (1 + ||u||^2) of the box's
    face (:func:`jacobian_smear` of its square); it steers the search only."""
    n, dq = bound.n, bound.dq
    z = ca.SX.sym("z", f.nnz_in(0))
    out, u = f(z), z[dq:]
    smears = []
    for k in range(n):
        hk = out[k * n:(k + 1) * n]
        ratio = ca.dot(hk, hk) / (1 + ca.dot(u, u)) ** 2
        smears.append(jacobian_smear(IntervalFunction(
            ca.Function(f"ratio_{k}", [z], [ratio], {"cse": True}))))
    angle = bound.polys[0].angle

    def smear(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        k, flo, fhi = bound.local(lo, hi)
        score = hi - lo
        for face in range(n):
            rows = np.flatnonzero(k == face)
            if rows.size:
                score[rows] = smears[face](flo[rows], fhi[rows])
        score[k < 0, dq] = 1e200 * (hi[k < 0, dq] - lo[k < 0, dq])
        return score
    return wide_first(angle, smear)


def prove_coriolis_faces(robot: Any, box: Any = None, rel_gap: float = 0.01,
                         max_boxes: int = 30_000, max_time_s: float | None = None,
                         seed: int = 0, record: bool = False,
                         witness: tuple[np.ndarray, np.ndarray] | None = None,
                         processes: int = 1) -> ProvenResult | None:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over a box as the largest Coriolis
    torque over the faces of the cube of velocities
    (:mod:`~robocert.certifier.proven.faces`), or None when the form does not apply
    (:class:`~robocert.certifier.proven.faces.FaceBound`: a single joint, the stacked
    torques of unproven structure or of more than
    :data:`~robocert.certifier.proven.bernstein.MAX_VEC_TERMS` terms per entry).

    ``upper`` (kg m^2) is the proven gamma, also when ``status`` is ``"budget"``;
    ``attained`` is ||h(q, x)|| / ||x||^2 at the search's witness (a unit velocity's
    torque, at most ||C(q, x / ||x||)||_2, so at most gamma); ``witness`` holds its q in
    full coordinates; the cover (``record``) holds the bounds over (joints, v, u_2, ...).
    Splits: :func:`_face_split`.  The arguments are those of
    :func:`~robocert.certifier.proven.pencil.prove_coriolis_pencil`.
    """
    n = robot.n
    lo, hi = _check_box(box, n, robot)
    method = ("||C(q, w)||_2 over unit w = max over unit x of ||C(q, x) x||_2; x on the faces "
              "x_k = 1 of the cube [-1, 1]^n, ||h|| / ||x||^2; branch and bound over the joints "
              "and the faces (rational vector Bernstein form)")
    quantity = "max ||C(q, x) x||_2 / ||x||^2 over the faces of the cube"
    f, variables = coriolis_faces(robot)
    fill = _fill_point(lo, hi)
    if structural_zero(f):
        return zero_result(fill, method, quantity)
    bound = FaceBound(IntervalFunction(f))
    if not bound.applies:
        return None
    dq = len(variables)

    def evaluate(z: np.ndarray) -> float:
        k, flo, _ = bound.local(z[None, :], z[None, :])
        if not 0 <= k[0] < n:
            return -np.inf
        u = flo[0, dq:]
        h = np.asarray(f(flo[0]), dtype=float).ravel()[k[0] * n:(k[0] + 1) * n]
        return float(np.linalg.norm(h) / (1.0 + u @ u))

    offered = []
    if witness is not None:
        q = np.asarray(witness[0], dtype=float)
        offered = [face_point(x, q[variables])
                   for x in witness_directions(robot, q, witness[1])]
    res = global_max(None, face_root(lo, hi, variables, n), rel_gap=rel_gap,
                     max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
                     upper_bound=bound, evaluate=evaluate, record=record,
                     split_score=_face_split(bound, f), incumbents=offered,
                     processes=processes)
    return search_result(res, variables, fill, method, quantity, square_root=False)
