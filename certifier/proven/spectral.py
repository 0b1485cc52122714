"""Proven gamma of eq. 1.3 as the spectral norm of C itself, not a Frobenius bound of it.

gamma = max over q in the box and unit qdot of ||C(q, qdot)||_2 (eq. 1.3; C is linear in
qdot, so ||C(q, qdot)||_2 <= gamma ||qdot|| for every qdot).  With the Coriolis unfolding
``M[(a, b), i] = c_{iba}(q)`` of :func:`~robocert.certifier.proven.coriolis.coriolis_unfolding`,
``C(q, w)[a, b] = (M(q) w)[a n + b]``.  The unit vector w is written in hyperspherical
angles theta = (t_1, ..., t_{n-1}):

    w_1 = cos t_1,  w_k = sin t_1 ... sin t_{k-1} cos t_k (1 < k < n),
    w_n = sin t_1 ... sin t_{n-1},

and S(q, theta) = C(q, w)^T C(q, w) (n x n, symmetric positive semidefinite), so that
||C(q, w)||_2^2 = lambda_max(S).  S is a sum of products of sines, cosines and the
polynomials in prismatic joints of the model, an entire function, so the Taylor-vertex
form ``sym_eig_upper_taylor2`` of :mod:`~robocert.certifier.proven.enclosures` bounds
lambda_max(S) on boxes, and :func:`~robocert.certifier.globalopt.global_max` proves its
maximum over (the joints S depends on) x theta.  gamma is the square root of that bound,
rounded up (:func:`~robocert.certifier.proven.coriolis.sqrt_upper`).  Unlike the Gram bound
sqrt(lambda_max(M^T M)) (which bounds ||C||_F), nothing is lost where ||C||_2 < ||C||_F.

Covering of the sphere (why every angle, the last one included, may be taken in
[0, pi]).  Claim: every unit w with w_n >= 0 is w(theta) for some theta in [0, pi]^(n-1).
For n = 1 there is no angle and w = (1) is the only such vector.  For n = 2:
t_1 = arccos(w_1) is in [0, pi] and sin t_1 = sqrt(1 - w_1^2) = |w_2| = w_2.
For n > 2: t_1 = arccos(w_1); if sin t_1 = 0 then w_2 = ... = w_n = 0 and any t_2, ...
gives w; otherwise u = (w_2, ..., w_n) / sin t_1 is a unit vector of R^(n-1) with last
coordinate >= 0, and the claim for n - 1 gives (t_2, ..., t_{n-1}) with u = w'(t_2, ...),
so w = w(theta).  A unit w with w_n < 0 has -w in the half sphere, and C(q, -w) = -C(q, w)
(C is linear in qdot) has the same norm, so the half sphere reaches the maximum.  The
float ``np.pi`` is below pi, so the searched angles run up to :data:`ANGLE_HI`, the float
above it: the box of floats then holds all of [0, pi]^(n-1) (:func:`angle_box`).

The dimension of the search is the number of joints S depends on plus n - 1; above
:data:`MAX_SPECTRAL_VARIABLES` the search is not run (the function returns None) and gamma
comes from the other candidates.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robocert.certifier.interval.rounding import PI_UP
from robocert.certifier.proven.coriolis import (
    GRAM_FORM,
    coriolis_unfolding,
    prove_sqrt_lambda_max,
    structural_zero,
    zero_result,
)
from robocert.certifier.proven.reduction import _check_box, _fill_point, _variables
from robocert.certifier.proven.results import ProvenResult

__all__ = ["ANGLE_HI", "SPECTRAL_FORM", "MAX_SPECTRAL_VARIABLES", "angle_box", "sphere_point",
           "coriolis_spectral", "spectral_root", "cover_coordinates",
           "prove_coriolis_spectral"]

#: The enclosure form of the search (an upper bound of lambda_max(S) per box).
SPECTRAL_FORM = GRAM_FORM
#: Upper end of every angle of the search box: the float after ``np.pi`` (which is below
#: pi), so that [0, ANGLE_HI] holds [0, pi] (module docstring).
ANGLE_HI = PI_UP
#: Largest search dimension (joints of S plus n - 1 angles).  Measured with the default
#: budget: 2 dimensions (the 2-joint arms) converge to 1 % in 0.2 s and 300 boxes, 4 (a
#: 3-joint arm whose C depends on two joints, a 4-joint one whose C depends on one) in
#: 5-12 s and 10 000-17 000 boxes; 5 does not converge in 60 s (16 % gap left), 7 ends at
#: 12 times its attained value after 20 000 boxes.
MAX_SPECTRAL_VARIABLES = 4


def angle_box(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The angle box [0, ANGLE_HI]^(n-1) of the half sphere of unit qdot (rad)."""
    return np.zeros(max(n - 1, 0)), np.full(max(n - 1, 0), ANGLE_HI)


def sphere_point(theta: ca.SX, n: int) -> ca.SX:
    """The unit vector w(theta) of R^n of the module docstring (theta of size n - 1)."""
    w, s = [], ca.SX(1.0)
    for k in range(n - 1):
        w.append(s * ca.cos(theta[k]))
        s = s * ca.sin(theta[k])
    w.append(s)
    return ca.vertcat(*w)


def coriolis_spectral(robot) -> tuple[ca.Function, ca.Function, list[int]]:
    """(S, C, joints): S(x) = C^T C and C(x) of the module docstring as Functions of x =
    (the joints S depends on, theta) (kg^2 m^4 and kg m^2), and those joints (0-based)."""
    n = robot.n
    m, q = coriolis_unfolding(robot)
    theta = ca.SX.sym("theta", max(n - 1, 0))
    c = ca.reshape(ca.mtimes(m, sphere_point(theta, n)), n, n).T  # row a holds C[a, :]
    s = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            s[i, j] = ca.dot(c[:, i], c[:, j])
            s[j, i] = s[i, j]  # one node per pair: S is symmetric
    variables = _variables(s, q)
    x = ca.vertcat(*[q[k] for k in variables], theta)
    return (ca.Function("coriolis_spectral", [x], [s], {"cse": True}),
            ca.Function("coriolis_c", [x], [c]), variables)


def spectral_root(lo: np.ndarray, hi: np.ndarray, variables: list[int], n: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The search box: the joint box over ``variables``, then the angles of
    :func:`angle_box`."""
    alo, ahi = angle_box(n)
    return (np.concatenate([np.asarray(lo, dtype=float)[variables], alo]),
            np.concatenate([np.asarray(hi, dtype=float)[variables], ahi]))


def cover_coordinates(variables: list[int] | tuple[int, ...], n: int, p: int | None = None
                      ) -> tuple[int, ...]:
    """The coordinates of the search box as a proof records them: the joints (0-based),
    then n + k for the angle t_{k+1} (k = 0, ..., p - 2) of a unit vector of R^p (p = n by
    default; a block of p joints in :mod:`~robocert.certifier.proven.blocks`)."""
    return tuple(int(v) for v in variables) + tuple(n + k for k in range((n if p is None
                                                                         else p) - 1))


def prove_coriolis_spectral(robot, box=None, rel_gap: float = 0.01, max_boxes: int = 30_000,
                            max_time_s: float | None = None, seed: int = 0,
                            record: bool = False, processes: int = 1
                            ) -> ProvenResult | None:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over a box (module docstring), or
    None when the search would span more than :data:`MAX_SPECTRAL_VARIABLES` dimensions.

    The search maximises lambda_max(S) to the relative gap ``2 rel_gap`` (gamma is its
    square root).  ``upper`` (kg m^2) is the proven gamma
    (:func:`~robocert.certifier.proven.coriolis.sqrt_upper`), also when ``status`` is
    ``"budget"`` (then the search did not reach the gap); ``attained`` is ||C(q, w)||_2 at
    the search's witness (``witness`` holds its q in full coordinates; its unit w is not
    kept); ``variables`` are the joints of the search box, whose last n - 1 coordinates are
    the angles (:func:`cover_coordinates` names all of them); the cover (``record``) holds
    the bounds of lambda_max(S) over (joints, angles).

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`~robocert.certifier.proven.reduction.serial_box`).
        rel_gap: relative gap of gamma.
        max_boxes, max_time_s, seed, record, processes: passed to :func:`global_max`.

    Returns:
        :class:`ProvenResult`, or None.
    """
    n = robot.n
    lo, hi = _check_box(box, n, robot)
    s, c, variables = coriolis_spectral(robot)
    fill = _fill_point(lo, hi)
    method = ("||C(q, w)||_2^2 = lambda_max(C^T C) over unit w in hyperspherical angles "
              "[0, pi]^(n-1) (C(q, -w) = -C(q, w)), branch and bound over the joints and "
              "angles (Taylor-vertex form)")
    quantity = "max ||C(q, w)||_2 over unit w"
    if structural_zero(s):
        return zero_result(fill, method, quantity)
    root = spectral_root(lo, hi, variables, n)
    if root[0].size > MAX_SPECTRAL_VARIABLES:
        return None
    return prove_sqrt_lambda_max(
        s, root, variables, fill, method, quantity,
        lambda x: float(np.linalg.svd(np.asarray(c(x)), compute_uv=False)[0]) ** 2, rel_gap,
        max_boxes, max_time_s, seed, record, processes)
