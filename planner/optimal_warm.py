"""Initial guesses for the collocation problem of :mod:`robocert.planner.optimal`.

Without a given trajectory, every leg between consecutive points (start, via
points, goal) is the straight joint-space line q_a + s(tau) (q_b - q_a) with
the rest-to-rest cubic s = 3 tau^2 - 2 tau^3, so that qdot peaks at
1.5 |dq| / T_leg and qddot at 6 |dq| / T_leg^2. T_leg is the smallest
duration that keeps these peaks within the limits, a rough bound:

    T_leg >= 1.5 ||dq|| / v_max,   1.5 |dq_j| / v_j,   sqrt(6 |dq_j| / a_j),

and for torques, with ddq = dq sddot along the line and the velocity terms
ignored, |D(q) dq|_j sddot <= tau_j - |g_j(q)| at a few points of the leg
(sddot peaks at 6 / T_leg^2); points where gravity alone needs more than the
limit are left out (the solver decides). For closed chains q' = sigma(q)
follows the line by Newton from the previous point (the assembly mode of the
file at the start).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robocert.errors import PlanningError, SigmaError
from robocert.planner.optimal_verify import KeepOutBox, box_distance
from robocert.planner.timing import Limits
from robocert.planner.trajectory import Trajectory

__all__ = ["initial_guess", "leg_duration", "interval_fractions", "segment_ends",
           "phase_intervals", "check_holding", "path_warm_start"]

#: Rounding allowed when the given points are checked against D' (rad / m).
_TOL = 1e-12


def segment_ends(n_intervals: int) -> tuple[list[int], list[int]]:
    """Columns (knots 0..N, then midpoints) of the two ends of the 2N segments in time order."""
    N = n_intervals
    order = [c for k in range(N) for c in (k, N + 1 + k)] + [N]
    return order[:-1], order[1:]


def interval_fractions(m: int, clustering: float) -> np.ndarray:
    """Widths of the m intervals of a leg as fractions of its duration (sum 1).

    A mix of uniform and cosine (Chebyshev) spacing, ``clustering`` in [0, 1]
    the weight of the cosine part: intervals are shorter near the leg's ends,
    where a minimum-time trajectory switches its acceleration (starts and stops
    at rest), and the transcription's piecewise-linear acceleration needs them.
    """
    c = min(max(float(clustering), 0.0), 1.0)
    u = np.linspace(0.0, 1.0, m + 1)
    x = (1.0 - c) * u + c * 0.5 * (1.0 - np.cos(np.pi * u))
    return np.diff(x)


def phase_intervals(points: np.ndarray, n_intervals: int) -> list[int]:
    """Intervals per leg, in proportion to the legs' joint-space lengths (at least 4)."""
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    share = lengths / max(float(lengths.sum()), 1e-12)
    return [max(4, int(round(n_intervals * s))) for s in share]


def check_holding(robot: Any, points: np.ndarray, labels: list[str],
                   torque: np.ndarray) -> None:
    """Refuse a start or goal where the torque limits cannot hold the robot at rest
    against gravity: the robot rests there before and after the move, tau = g(q).

    Raises:
        PlanningError: |g_j(q)| > the torque limit of joint j (``constraint="torque[j]"``).
    """
    torque = np.asarray(torque, dtype=float)
    if not np.isfinite(torque).any():
        return
    for label, q in zip(labels, points, strict=True):
        try:
            g = np.abs(np.atleast_1d(robot.g(q)))
        except (SigmaError, np.linalg.LinAlgError):
            continue                # no assembly: initial_guess names it
        bad = np.flatnonzero(g > torque)
        if bad.size:
            j = int(bad[0])
            raise PlanningError(f"the torque limits cannot hold the {label} against gravity: "
                                f"|g{j + 1}| = {g[j]:.6g} > {torque[j]:.6g} N m (joint "
                                f"{j + 1})", constraint=f"torque[{j + 1}]")


def leg_duration(robot: Any, qa: np.ndarray, qb: np.ndarray, limits: Limits) -> float:
    """The rough duration bound of the module docstring for the line from qa to qb (s)."""
    dq = qb - qa
    cand = [1e-2]
    with np.errstate(divide="ignore", invalid="ignore"):
        if np.isfinite(limits.v_norm):
            cand.append(1.5 * float(np.linalg.norm(dq)) / limits.v_norm)
        for j in range(len(dq)):
            if np.isfinite(limits.velocity[j]):
                cand.append(1.5 * abs(dq[j]) / limits.velocity[j])
            if np.isfinite(limits.acceleration[j]):
                cand.append(float(np.sqrt(6.0 * abs(dq[j]) / limits.acceleration[j])))
        if np.isfinite(limits.torque).any():
            sdd = np.inf
            for s in np.linspace(0.0, 1.0, 5):
                q = qa + s * dq
                try:
                    need = np.abs(np.atleast_2d(robot.D(q)) @ dq)
                    room = limits.torque - np.abs(np.atleast_1d(robot.g(q)))
                except (SigmaError, np.linalg.LinAlgError):
                    continue
                ok = (room > 0) & (need > 0) & np.isfinite(limits.torque)
                if ok.any():
                    sdd = min(sdd, float(np.min(room[ok] / need[ok])))
            if np.isfinite(sdd) and sdd > 0:
                cand.append(float(np.sqrt(6.0 / sdd)))
    return 1.2 * max(cand)


def path_warm_start(robot: Any, path: Any, limits: Limits, duration: float | None = None
                    ) -> tuple[Trajectory, Any]:
    """A guess along a fixed joint path and its path position s(t).

    s(t) = s0 + (s1 - s0)(3 tau^2 - 2 tau^3), tau = t / T, rest to rest, over
    ``duration`` or T = 1.5 L / v_max (L the path's joint-space length; 1 s without a
    speed bound). Returns the :class:`~robocert.planner.trajectory.Trajectory` (q' from
    the path's q' spline when it has one, else q, which :func:`initial_guess` maps by
    continuation) and the function s(t).
    """
    s0, s1 = (float(x) for x in path.path_interval)
    grid = np.linspace(s0, s1, 2001)
    length = float(np.trapezoid(np.linalg.norm(path(grid, 1), axis=1), grid))
    T = duration if duration is not None else (
        1.5 * length / limits.v_norm if np.isfinite(limits.v_norm) else 1.0)
    T = max(float(T), 1e-2)

    def s_of_t(t: np.ndarray) -> np.ndarray:
        tau = np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0)
        return s0 + (s1 - s0) * (3 * tau ** 2 - 2 * tau ** 3)

    t = np.linspace(0.0, T, 401)
    tau = t / T
    s, sd = s_of_t(t), (s1 - s0) * (6 * tau - 6 * tau ** 2) / T
    sdd = (s1 - s0) * (6 - 12 * tau) / T ** 2
    q, qs, qss = path(s), path(s, 1), path(s, 2)
    full = path.full_guess(s)
    qf = q if full is None else full[0]
    traj = Trajectory(t, q, qs * sd[:, None], qs * sdd[:, None] + qss * (sd ** 2)[:, None],
                      qf, q * 0.0 if full is None else np.zeros_like(qf))
    return traj, s_of_t


def _sigma_path(robot: Any, q: np.ndarray, labels: list[str], at: list[int]) -> np.ndarray:
    """q' = sigma(q) along consecutive rows of q (Newton from the previous row)."""
    out = np.empty((len(q), robot.n_full))
    prev = None
    for k, row in enumerate(q):
        try:
            prev = robot.sigma(row, prev, method="newton" if prev is not None else None).q_full
        except SigmaError as exc:
            where = labels[at.index(k)] if k in at else f"the initial line at sample {k}"
            raise PlanningError(f"no assembly of the closed chain at {where}: {exc}",
                                constraint="sigma") from None
        out[k] = prev
    return out


def _from_trajectory(traj: Any, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
    """Knot times and a sampler of (q, dq, ddq, q') from a Trajectory through the points."""
    times = [0.0]
    for p in points[1:-1]:
        k = int(np.argmin(np.linalg.norm(traj.q - p, axis=1)))
        times.append(max(float(traj.t[k]), times[-1] + 1e-3))
    times.append(max(traj.duration, times[-1] + 1e-3))
    tp = np.diff(times)

    def sample(t: np.ndarray) -> tuple[np.ndarray, ...]:
        cols = [np.column_stack([np.interp(t, traj.t, a[:, j]) for j in range(a.shape[1])])
                for a in (traj.q, traj.dq, traj.ddq, traj.q_full)]
        return tuple(cols)

    return tp, np.asarray(times), sample


def initial_guess(robot: Any, points: np.ndarray, phase_w: list[np.ndarray], limits: Limits,
                  warm_start: Any, boxes: list[KeepOutBox], point: ca.Function | None,
                  domain: tuple[np.ndarray, np.ndarray] | None, labels: list[str]
                  ) -> dict[str, np.ndarray]:
    """Initial values of the decision variables (Q, DQ, A, Tp, P, lam<b>).

    Raises:
        PlanningError: a point has no assembly, lies outside D' or inside a keep-out box.
    """
    n = robot.n
    closed = getattr(robot, "n_full", n) != n
    legs = len(phase_w)
    phase_n = [len(w) for w in phase_w]
    if warm_start is not None:
        tp, t0, sample = _from_trajectory(warm_start, points)
    else:
        tp = np.array([leg_duration(robot, points[p], points[p + 1], limits)
                       for p in range(legs)])
        t0 = np.concatenate([[0.0], np.cumsum(tp)])
        sample = None
    h = np.concatenate([tp[p] * w for p, w in enumerate(phase_w)])
    kt = np.concatenate([[0.0], np.cumsum(h)])
    times = np.concatenate([kt, 0.5 * (kt[:-1] + kt[1:])])     # knots, then midpoints
    if sample is not None:
        q, dq, a, qf_traj = sample(times)
    else:
        leg = np.clip(np.searchsorted(t0, times, side="right") - 1, 0, legs - 1)
        tau = np.clip((times - t0[leg]) / tp[leg], 0.0, 1.0)[:, None]
        d = points[leg + 1] - points[leg]
        q = points[leg] + (3 * tau ** 2 - 2 * tau ** 3) * d
        dq = (6 * tau - 6 * tau ** 2) * d / tp[leg][:, None]
        a = (6 - 12 * tau) * d / tp[leg][:, None] ** 2
        qf_traj = None
    N = len(kt) - 1
    knot_of_point = list(np.concatenate([[0], np.cumsum(phase_n)]).astype(int))
    q[knot_of_point] = points                     # exactly, also from a sampled trajectory
    dq[[0, N]] = 0.0
    guess = {"Q": q[:N + 1].T, "DQ": dq[:N + 1].T, "A": a[:N + 1].T, "Tp": tp}
    if closed:
        order = np.argsort(times, kind="stable")
        qf = np.empty((len(times), robot.n_full))
        if qf_traj is not None and qf_traj.shape[1] == robot.n_full:
            qf[order] = _sigma_newton(robot, q[order], qf_traj[order])
        else:
            at = [int(np.flatnonzero(order == k)[0]) for k in knot_of_point]
            qf[order] = _sigma_path(robot, q[order], labels, at)
        guess["P"] = qf[:, n:].T
    else:
        qf = q
    if domain is not None:
        for label, k in zip(labels, knot_of_point, strict=True):
            bad = np.flatnonzero((qf[k] < domain[0] - _TOL) | (qf[k] > domain[1] + _TOL))
            if bad.size:
                j = int(bad[0])
                raise PlanningError(f"{label} is outside D': q'{j + 1} = {qf[k, j]:.6g} not "
                                    f"in [{domain[0][j]:.6g}, {domain[1][j]:.6g}] (rad / m)",
                                    constraint=f"domain[{j + 1}]")
    if boxes and point is not None:
        pts = np.asarray(point.map(len(qf))(qf.T).full()).reshape(-1, len(qf)).T
        for b, box in enumerate(boxes):
            dist = box_distance(box, pts)                  # (M, 2d) face distances
            for label, k in zip(labels, knot_of_point, strict=True):
                if not np.max(dist[k]) >= 0.0:
                    raise PlanningError(f"{label} is inside keep-out box {b + 1}",
                                        constraint=f"keep_out[{b + 1}]")
            ends_a, ends_b = segment_ends(N)
            both = np.minimum(dist[ends_a], dist[ends_b])
            lam = np.zeros_like(both)
            lam[np.arange(len(both)), np.argmax(both, axis=1)] = 1.0
            guess[f"lam{b}"] = lam.T
    return guess


def _sigma_newton(robot: Any, q: np.ndarray, qf_guess: np.ndarray) -> np.ndarray:
    """q' = sigma(q) row by row by Newton from the given q' (falls back to continuation)."""
    out = np.empty_like(qf_guess)
    prev = None
    for k, (row, g) in enumerate(zip(q, qf_guess, strict=True)):
        try:
            prev = robot.sigma(row, g, method="newton").q_full
        except SigmaError:
            prev = robot.sigma(row, prev, method="newton" if prev is not None else None).q_full
        out[k] = prev
    return out
