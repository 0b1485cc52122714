"""Search boxes and dimension reduction of the serial-chain expressions.

Every reduction is structural, never from samples:

* an entry that is a structural zero of its CasADi SX expression (``is_zero``) is skipped
  and its bound is exactly 0;
* the entry d_ij of the inertia matrix of a serial chain does not depend on
  q_1..q_min(i,j), nor on q_n when the last link is axially symmetric about its joint
  (:func:`reduced_inertia`; rigid motions of a sub-chain leave its kinetic energy
  unchanged).  The CasADi expressions hold those variables in terms that only cancel
  mathematically, so they are substituted by 0 before the structural tests; the
  Christoffel symbols are then differentiated from that D (:func:`reduced_christoffel`),
  which turns many symbols into structural zeros and lowers the dimension of the others
  (the tests check both against the model);
* a variable the remaining SX expression does not depend on (``casadi.depends_on``) is
  dropped from the search box (:func:`_variables`), and set to a point of the box in the
  witnesses (:func:`_fill_point`, :func:`_embed`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.interval.rounding import PI_UP
from robocert.errors import CertificateError, IntervalError

__all__ = ["serial_box", "joint_range", "reduced_inertia", "reduced_christoffel"]


def serial_box(robot: Any) -> tuple[np.ndarray, np.ndarray]:
    """The box W of eq. 1.4: revolute joints [-pi, pi] (every model function is 2 pi
    periodic in them, so this covers R), prismatic joints within their limits (m).

    Raises:
        CertificateError: a prismatic joint has no limits.
    """
    lo, hi = [], []
    for k, link in enumerate(robot.desc.links):
        span = joint_range(link)
        if span is None:
            raise CertificateError(
                f"prismatic joint {k + 1} ({link.name}) has no limits: a box over it must be "
                "given explicitly")
        lo.append(span[0])
        hi.append(span[1])
    return np.array(lo), np.array(hi)


def joint_range(link: Any) -> tuple[float, float] | None:
    """The range of one joint in the box W of eq. 1.4: [-pi, pi] for a revolute joint
    (as the floats -PI_UP, PI_UP: np.pi is below pi), the limits of a prismatic one
    (m), None for a prismatic joint without limits."""
    if link.revolute:
        return -PI_UP, PI_UP
    if link.limits is None:
        return None
    return float(link.limits[0]), float(link.limits[1])


def _check_box(box: tuple[Any, Any] | None, n: int, robot: Any) -> tuple[np.ndarray, np.ndarray]:
    if box is None:
        return serial_box(robot)
    lo = np.asarray(box[0], dtype=float).ravel()
    hi = np.asarray(box[1], dtype=float).ravel()
    if lo.size != n or hi.size != n or not np.isfinite(lo).all() or not np.isfinite(hi).all() \
            or (lo > hi).any():
        raise IntervalError(f"box must be two finite arrays of size {n} with lower <= upper")
    return lo, hi


def _variables(expr: ca.SX, q: ca.SX) -> list[int]:
    """Joints the SX expression structurally depends on (at least one, to keep a box)."""
    dep = [k for k in range(q.numel()) if ca.depends_on(expr, q[k])]
    return dep or [0]


def _embed(x: np.ndarray | None, variables: list[int], fill: np.ndarray) -> np.ndarray | None:
    if x is None:
        return None
    out = fill.copy()
    out[variables] = np.asarray(x, dtype=float).ravel()
    return out


def _fill_point(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Value of dropped coordinates in witnesses: 0 when in the box (where 0 was
    substituted the witness then evaluates exactly as in the search), else the centre."""
    return np.where((lo <= 0) & (hi >= 0), 0.0, 0.5 * (lo + hi))


def _axisymmetric_last(robot: Any) -> bool:
    """Whether the last link is a revolute one whose centre of mass lies on its joint axis
    and whose inertia about it is invariant under rotations about that axis (exact test of
    the description's numbers): D then does not depend on the last joint."""
    link = robot.desc.links[-1]
    if not np.array_equal(np.asarray(link.axis, dtype=float), [0.0, 0.0, 1.0]):
        return False  # the test below is about the frame's z axis
    c, i = np.asarray(link.com, dtype=float), np.asarray(link.inertia, dtype=float)
    return bool(link.revolute and c[0] == 0.0 and c[1] == 0.0 and i[0, 0] == i[1, 1]
                and i[0, 1] == 0.0 and i[0, 2] == 0.0 and i[1, 2] == 0.0)


def reduced_inertia(robot: Any) -> tuple[ca.SX, ca.SX]:
    """D(q) of eq. 2.3 with every variable it cannot depend on set to 0, and q.

    Changing q_1, ..., q_m moves links m..n rigidly (the sub-chain from joint m on is
    carried as a whole), and a rigid motion leaves the kinetic energy of that sub-chain
    unchanged; the block of D with rows and columns >= m is that sub-chain's inertia
    matrix, so d_ij does not depend on q_1..q_min(i,j) (1-based).  When the last link is
    axially symmetric about its revolute joint (:func:`_axisymmetric_last`), D does not
    depend on q_n either.  The CasADi model keeps these variables in terms that only cancel
    mathematically; substituting 0 removes them structurally (tests check the result
    equals the model's D).
    """
    q = robot.symbols.q
    n = robot.n
    d = robot.sym.D(q)
    if _axisymmetric_last(robot):
        d = ca.substitute(d, q[n - 1], ca.SX(0.0))
    out = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            out[i, j] = ca.substitute(d[i, j], q[:i + 1], ca.SX.zeros(i + 1))
            out[j, i] = out[i, j]  # one node per pair: D is symmetric (eq. 2.3)
    return out, q


def reduced_christoffel(robot: Any) -> tuple[ca.SX, ca.SX]:
    """The Christoffel symbols of eq. 2.23 (n^3 vector, index i + n j + n^2 k is c_{ijk},
    as ``robot.sym.christoffel``) from :func:`reduced_inertia`, and q."""
    d, q = reduced_inertia(robot)
    n = robot.n
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    row = {}
    for r, (i, j) in enumerate(pairs):
        row[(i, j)] = row[(j, i)] = r
    # one Jacobian of the upper triangle: d_ij and d_ji share their derivative nodes, so
    # differences such as d d_ij/dq_k - d d_ji/dq_k are structural zeros
    jac = ca.jacobian(ca.vertcat(*[d[i, j] for i, j in pairs]), q)

    def dd(i: int, j: int, k: int) -> ca.SX:
        return jac[row[(i, j)], k]

    chris = ca.SX.zeros(n ** 3, 1)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                chris[i + n * j + n * n * k] = 0.5 * (dd(k, j, i) + dd(k, i, j) - dd(i, j, k))
    return chris, q


def _matrix_problem(robot: Any, name: str) -> tuple[ca.Function, list[int]]:
    """robot.sym.<name>(q) ("D": :func:`reduced_inertia`) as a Function of the joints it
    depends on."""
    if name == "D":
        m, q = reduced_inertia(robot)
    else:
        q = robot.symbols.q
        m = getattr(robot.sym, name)(q)
    variables = _variables(m, q)
    x = ca.vertcat(*[q[k] for k in variables])
    return ca.Function(f"{name}_reduced", [x], [m], {"cse": True}), variables
