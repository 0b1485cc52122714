"""Model quantities along a geometric path q(s), evaluated at many points in one C call.

For a path q(s) timed by s(t), with x = sdot^2 and u = sddot,

    qdot = q_s sdot,   qddot = q_s u + q_ss x,   tau = a u + b x + c,
    a = D q_s,   b = D q_ss + C(q', q'_s) q_s,   c = g,

where D, C, g are the reduced dynamics of eqs. 4.10-4.14 of the Gunawardana
thesis (serial robots: eq. 1.1 with q' = q); C is linear in its velocity
argument, so C(q', q'_s sdot) q_s sdot = C(q', q'_s) q_s x.

For closed chains :func:`path_state_function` also solves q' = sigma(q) at
every point (``newton_steps`` Newton steps on psi(q') = [0; q], eq. 4.5, from a
guess on the wanted branch) and returns its path derivatives

    q'_s = rho q_s (eq. 1.9),   q'_ss = rho q_ss + rhodot(q', q'_s) q_s (eq. 4.19, s for t),

and det psi_q' (eq. 4.6), all from one unrolled SX graph with common
subexpressions shared. The Functions are built on first use and compiled
through :meth:`robocert.dynamics.backend.FastEvaluators.fast` (cached per robot).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["path_dynamics_function", "path_torque_curvature_function", "path_state_function",
           "PathState", "path_dynamics", "path_state"]


def _terms(robot: Any, qf: ca.SX, qfs: ca.SX, qs: ca.SX, qss: ca.SX) -> list[ca.SX]:
    dmat = robot.sym.D(qf)
    grav = robot.sym.g(qf)
    return [dmat @ qs, dmat @ qss + robot.sym.C(qf, qfs) @ qs, grav]


def path_dynamics_function(robot: Any) -> ca.Function:
    """``(qf, qf_s, q_s, q_ss) -> (a, b, c)`` of tau = a u + b x + c (module docstring).

    For serial robots pass q for qf and q_s for qf_s.
    """
    nf, n = getattr(robot, "n_full", robot.n), robot.n
    qf, qfs = ca.SX.sym("qf", nf), ca.SX.sym("qf_s", nf)
    qs, qss = ca.SX.sym("q_s", n), ca.SX.sym("q_ss", n)
    return ca.Function("path_dynamics", [qf, qfs, qs, qss], _terms(robot, qf, qfs, qs, qss),
                       ["qf", "qf_s", "q_s", "q_ss"], ["a", "b", "c"], {"cse": True})


def path_torque_curvature_function(robot: Any) -> ca.Function:
    """``(qf, q_s, q_ss, q_sss, x, u) -> d^2 tau / ds^2`` along a timed path.

    Inside one spline piece and one toppra interval the state z = (q', q_s,
    q_ss, x) moves with dz/ds = (q'_s, q_ss, q_sss, 2 u), q'_s = rho(q') q_s
    (closed chains; q_s with qf = q for serial robots), q_sss and u constant;
    tau(z) = a u + b x + c is differentiated twice along that field (two
    directional derivatives, ``casadi.jtimes``). For interval enclosures over
    boxes of states: the curvature bound behind the planner's torque check.
    """
    nf, n = getattr(robot, "n_full", robot.n), robot.n
    qf, qs, qss = ca.SX.sym("qf", nf), ca.SX.sym("q_s", n), ca.SX.sym("q_ss", n)
    qsss, x, u = ca.SX.sym("q_sss", n), ca.SX.sym("x"), ca.SX.sym("u")
    qfs = robot.sym.rho(qf) @ qs if hasattr(robot, "n_full") else qs
    a, b, c = _terms(robot, qf, qfs, qs, qss)
    tau = a * u + b * x + c
    z = ca.vertcat(qf, qs, qss, x)
    field = ca.vertcat(qfs, qss, qsss, 2.0 * u)
    curvature = ca.jtimes(ca.jtimes(tau, z, field), z, field)
    return ca.Function("torque_curvature", [qf, qs, qss, qsss, x, u], [curvature],
                       ["qf", "q_s", "q_ss", "q_sss", "x", "u"], ["tau_ss"], {"cse": True})


def path_state_function(robot: Any, newton_steps: int = 2) -> ca.Function:
    """``(q, q_s, q_ss, qf_guess) -> (qf, residual, qf_s, qf_ss, det_psi, a, b, c)``.

    Closed chains only. ``residual`` is ||phi(qf)|| after ``newton_steps``
    steps (the actuated block of qf equals q exactly); the caller decides
    whether it is small enough and whether qf stayed near the guess.
    """
    from robocert.dynamics.realtime import sigma_newton_function

    n, nf = robot.n, robot.n_full
    q, qs, qss = ca.SX.sym("q", n), ca.SX.sym("q_s", n), ca.SX.sym("q_ss", n)
    guess = ca.SX.sym("qf_guess", nf)
    qf, res = sigma_newton_function(robot, newton_steps)(q, guess)
    rho = robot.sym.rho(qf)
    qfs = rho @ qs
    qfss = rho @ qss + robot.sym.rhodot(qf, qfs) @ qs
    det = robot.sym.det_psi_jac(qf)
    return ca.Function("path_state", [q, qs, qss, guess],
                       [qf, res, qfs, qfss, det, *_terms(robot, qf, qfs, qs, qss)],
                       ["q", "q_s", "q_ss", "qf_guess"],
                       ["qf", "residual", "qf_s", "qf_ss", "det_psi", "a", "b", "c"],
                       {"cse": True})


@dataclass
class PathState:
    """Closed-chain state at N path points (rows), see :func:`path_state_function`."""

    q_full: np.ndarray
    residual: np.ndarray
    q_full_s: np.ndarray
    q_full_ss: np.ndarray
    det_psi: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def take(self, rows: np.ndarray, other: PathState) -> None:
        """Overwrite ``rows`` (boolean mask) with the rows of ``other`` (same count)."""
        for name in self.__dataclass_fields__:
            getattr(self, name)[rows] = getattr(other, name)


def path_dynamics(robot: Any, qf: np.ndarray, qfs: np.ndarray, qs: np.ndarray,
                  qss: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, c) at N points, each (N, n)."""
    ff = robot.fast("path_dynamics", lambda: path_dynamics_function(robot))
    a, b, c = ff.batch(qf, qfs, qs, qss)
    return a, b, c


def path_state(robot: Any, q: np.ndarray, qs: np.ndarray, qss: np.ndarray,
               guess: np.ndarray) -> PathState:
    """:func:`path_state_function` at N points (rows of q, q_s, q_ss (N, n), guess (N, n'))."""
    ff = robot.fast("path_state", lambda: path_state_function(robot))
    qf, res, qfs, qfss, det, a, b, c = ff.batch(q, qs, qss, guess)
    return PathState(qf, np.ravel(res), qfs, qfss, np.ravel(det), a, b, c)
