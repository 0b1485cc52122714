"""A timed path at dense samples: q, its path derivatives, q' = sigma(q) and the torque terms.

The continuous-time checks of :mod:`robocert.planner.guarantee` look at the
trajectory s(t) that the controller follows (x = sdot^2 linear and u = sddot
constant on every toppra interval) at ``subdivisions`` samples per toppra
interval, spline knots included. For closed chains q' = sigma(q) is solved at
every sample by Newton from the q' spline of the path (same branch): sigma,
its path derivatives q'_s = rho q_s (eq. 1.9 of the Gunawardana thesis) and
q'_ss = rho q_ss + rhodot(q', q'_s) q_s (eq. 4.19 with s for t), det psi_q'
and the torque terms (a, b, c) of tau = a u + b x + c
(:mod:`robocert.dynamics.path`) come from one compiled call per dense grid
(two Newton steps from the spline; stragglers are re-solved).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.dynamics.path import PathState, path_dynamics, path_state
from robocert.errors import BranchSwitchError
from robocert.planner.paths import JointPath
from robocert.planner.timing import Timing

__all__ = ["Dense", "sigma_along", "closed_chain_state", "dense_samples"]


@dataclass
class Dense:
    """The trajectory at dense samples (shape (M,) or (M, n) / (M, n')).

    Attributes:
        s, t: path parameters and times of the samples.
        x, u: sdot^2 and sddot.
        q, qs, qss: actuated position and its first two path derivatives.
        dq, ddq: actuated velocity and acceleration.
        q_full, q_full_s, q_full_ss: q' = sigma(q) and its path derivatives (q, q_s,
            q_ss for serial robots).
        dq_full: qdot' = rho qdot (dq for serial robots).
        det_psi: det psi_q' at the samples (closed chains), else None.
        residual: ||phi(q')|| at the samples (closed chains), else None.
        tau_terms: (a, b, c) of tau = a u + b x + c (:mod:`robocert.dynamics.path`), each (M, n).
        interval: index of the toppra interval of each piece between samples (M-1,).
    """

    s: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    q: np.ndarray
    qs: np.ndarray
    qss: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_full: np.ndarray
    q_full_s: np.ndarray
    q_full_ss: np.ndarray
    dq_full: np.ndarray
    det_psi: np.ndarray | None
    residual: np.ndarray | None
    tau_terms: tuple[np.ndarray, np.ndarray, np.ndarray]
    interval: np.ndarray


def _branch_check(qf: np.ndarray, res: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """Rows where sigma did not converge (residual > 1e-10) or left the guess's branch."""
    return ~(res <= 1e-10) | ~(np.linalg.norm(qf - guess, axis=1) <= 1e-3)


def sigma_along(robot: Any, q: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """q' = sigma(q) at many points of a path, on the branch of ``guess`` (rad / m).

    Batched Newton on psibar (eq. 4.7; :func:`robocert.dynamics.sigma.newton_batch`) from
    ``guess`` (the q' spline through the inverse-kinematics samples, within
    ~1e-8 rad, so a few quadratically convergent steps reach rounding level).

    Args:
        robot: closed-chain robot.
        q: actuated coordinates, shape (M, n).
        guess: q' near sigma(q) on the wanted branch, shape (M, n').

    Returns:
        q', shape (M, n').

    Raises:
        BranchSwitchError: a point does not converge (residual > 1e-10), or its
            solution is more than 1e-3 (rad / m) from its guess (another branch).
    """
    from robocert.dynamics.sigma import newton_batch

    q = np.asarray(q, dtype=float).reshape(-1, robot.n)
    guess = np.asarray(guess, dtype=float).reshape(len(q), robot.n_full)
    sol = newton_batch(robot, q, guess, tol=1e-11, max_iter=6)  # accepted below at 1e-10
    res, qf = sol.residual, sol.q_full
    bad = _branch_check(qf, res, guess)
    if bad.any():
        k = int(np.argmax(bad))
        raise BranchSwitchError(
            f"q' = sigma(q) leaves the path's branch at sample {k} (q = "
            f"{np.degrees(q[k]).round(4).tolist()} deg): Newton from the path's q' "
            f"{'did not converge' if not res[k] <= 1e-10 else 'jumped'}",
            constraint="sigma", where=k, excess=float(res[k]))
    return qf


def closed_chain_state(robot: Any, q: np.ndarray, qs: np.ndarray, qss: np.ndarray,
                        guess: np.ndarray) -> PathState:
    """q', its path derivatives, det psi_q' and (a, b, c) on the branch of ``guess``.

    Two Newton steps from the q' spline in one compiled call
    (:func:`robocert.dynamics.path.path_state`); points where they do not reach the
    acceptance test of :func:`sigma_along` are solved again by it (which raises
    when they still fail) and evaluated from that solution.
    """
    st = path_state(robot, q, qs, qss, guess)
    bad = _branch_check(st.q_full, st.residual, guess)
    if bad.any():
        exact = sigma_along(robot, q[bad], guess[bad])
        st.take(bad, path_state(robot, q[bad], qs[bad], qss[bad], exact))
    return st


def dense_samples(robot: Any, path: JointPath, timing: Timing, subdivisions: int = 4) -> Dense:
    """The trajectory at ``subdivisions`` samples per toppra interval (plus the end point)."""
    s_grid = timing.s
    frac = np.arange(subdivisions) / subdivisions
    h = np.diff(s_grid)
    s = np.concatenate([(s_grid[:-1, None] + h[:, None] * frac).ravel(), s_grid[-1:]])
    idx = np.minimum(np.arange(len(s)) // subdivisions, len(h) - 1)
    ds = s - s_grid[idx]
    u = timing.u[idx]
    x = np.maximum(timing.x[idx] + 2.0 * u * ds, 0.0)
    x[-1] = timing.x[-1]
    sd0 = np.sqrt(timing.x[idx])
    sd = np.sqrt(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(ds > 0.0, 2.0 * ds / (sd0 + sd), 0.0)
    t = timing.t[idx] + tau
    t[-1] = timing.t[-1]
    q, qs, qss = path(s), path(s, 1), path(s, 2)
    dq = qs * sd[:, None]
    ddq = qs * u[:, None] + qss * x[:, None]
    full = path.full_guess(s)
    if full is None:
        qf, qfs, qfss, det, res = q, qs, qss, None, None
        abc = path_dynamics(robot, q, qs, qs, qss)
    else:
        st = closed_chain_state(robot, q, qs, qss, full[0])
        qf, qfs, qfss, det, res = st.q_full, st.q_full_s, st.q_full_ss, st.det_psi, st.residual
        abc = (st.a, st.b, st.c)
    return Dense(s, t, x, u, q, qs, qss, dq, ddq, qf, qfs, qfss, qfs * sd[:, None], det, res,
                 abc, idx[:-1])
