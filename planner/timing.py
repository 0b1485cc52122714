"""Time parameterisation of joint paths with toppra (TOPP-RA).

A path q(s) is timed by s(t); with x = sdot^2 and u = sddot (toppra's
variables),

    qdot = q_s sdot,   qddot = q_s u + q_ss x,
    tau  = a(s) u + b(s) x + c(s)   with a = D q_s, b = D q_ss + C(q', q'_s) q_s, c = g,

where D, C, g are the reduced dynamics of eqs. 4.10-4.14 of the Gunawardana
thesis (serial robots: eq. 1.1), evaluated through ``inverse_dynamics`` at
q' and its path derivative q'_s (the velocity term is quadratic in q'_s).

Constraints handed to toppra:

* the 2-norm velocity bound ||qdot||_2 <= v (eq. 5.23 with v = r / T_i) is
  exactly x <= v^2 / ||q_s(s)||^2. toppra imposes it at grid points; between
  grid points x(s) is linear, so the bound used at grid point i is
  v^2 / max ||q_s||^2 over the two adjacent grid intervals (the maximum is
  bounded from q_s at the ends and ||q_ss||, which is linear on each spline
  piece). With it, x(s) <= v^2 / ||q_s(s)||^2 holds on the whole path, not
  only at the grid points;
* with a certified speed map (:class:`~robocert.planner.speed_limit.SpeedLimit`,
  ``Limits.speed_limit``) the bound v is path-dependent: interval i gets
  v_i = L(B_i) f_i (1 - margin), B_i a proven box of q on it grown by the crossing
  rule of the map, and grid point i the smaller of v_k^2 / max ||q_s||^2 over its
  adjacent intervals k, so ||qdot|| <= v_i on the whole interval;
* per-joint velocity boxes the same way, x <= min_j v_j^2 / max q_s,j^2;
* per-joint accelerations and actuator torques (joint side: gear ratio times
  motor torque) as one linear second-order constraint, imposed at both ends of
  every grid interval (toppra's interpolation discretisation).

The trajectory follows toppra's piecewise-constant u between grid points; u
is recomputed from the returned x (toppra may lower x slightly for numerical
safety), so x(s) is exactly linear on every interval.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import toppra.algorithm as ta
from toppra.constraint import DiscretizationType, LinearConstraint
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from robocert.dynamics.path import path_dynamics
from robocert.errors import InfeasibleDurationError, PlanningError
from robocert.planner.paths import JointPath
from robocert.planner.speed_limit import SpeedLimit, interval_boxes

__all__ = ["Limits", "PathData", "Timing", "limits_from_robot", "path_grid", "path_data",
           "parameterize", "actuated_links", "check_duration", "uniform_timing",
           "velocity_xbound", "interval_speed_bounds", "interval_speed_caps",
           "second_order_terms", "quiet_toppra"]



@contextmanager
def quiet_toppra() -> Iterator[None]:
    """Silence toppra's warnings (logger ``toppra`` at ERROR) inside the block only.

    toppra logs a warning for every grid point where its LP is tight; the
    failures that matter are reported through its return code. The logger's
    previous level is restored on exit, so the caller's logging set-up is kept.
    """
    logger = logging.getLogger("toppra")
    previous = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(previous)


@dataclass(frozen=True)
class Limits:
    """Limits on the actuated coordinates (inf where there is none).

    Attributes:
        v_norm: bound on ||qdot||_2 (rad/s), e.g. r / T_i of eq. 5.23.
        velocity: per-joint |qdot_j| bounds (rad/s or m/s), shape (n,).
        acceleration: per-joint |qddot_j| bounds (rad/s^2 or m/s^2), shape (n,).
        torque: per-joint |tau_j| bounds, joint side (N m or N), shape (n,).
        speed_limit: a path-dependent bound on ||qdot||_2 from a certified speed map,
            kept together with ``v_norm`` (None: none).
    """

    v_norm: float
    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    speed_limit: SpeedLimit | None = None

    def scaled(self, **factors: float) -> Limits:
        """A copy with the named limits multiplied by the given factors."""
        return replace(self, **{k: getattr(self, k) * f for k, f in factors.items()})


def actuated_links(robot: Any) -> list[Any]:
    """The :class:`~robocert.dynamics.description.Link` of each actuated joint (q order)."""
    if hasattr(robot, "desc") and hasattr(robot.desc, "full_index"):
        return [robot.desc.chains[c].links[j] for c, j in robot.desc.full_index[:robot.n]]
    return list(robot.desc.links)


def limits_from_robot(robot: Any, v_norm: float = np.inf, velocity: Any = None,
                      acceleration: Any = None, torque: Any = None) -> Limits:
    """Limits from the robot file's links, each overridable by an array (inf = none).

    The torque limit of a link is ``gear_ratio * motor_torque_max`` (joint side).
    """
    links = actuated_links(robot)

    def pick(given: Any, attr: str) -> np.ndarray:
        if given is not None:
            return np.asarray(given, dtype=float).reshape(len(links))
        vals = [getattr(link, attr) for link in links]
        return np.array([np.inf if v is None else float(v) for v in vals])

    return Limits(float(v_norm), pick(velocity, "velocity_max"),
                  pick(acceleration, "acceleration_max"), pick(torque, "torque_max"))


def path_grid(path: JointPath, n_grid: int) -> np.ndarray:
    """n_grid equally spaced path parameters merged with the spline knots."""
    s0, s1 = path.path_interval
    return np.union1d(np.linspace(s0, s1, n_grid), path.knots)


@dataclass(frozen=True)
class PathData:
    """Path quantities at grid points s (shape (N+1,)): q, q_s, q_ss (N+1, n) and q', q'_s."""

    s: np.ndarray
    q: np.ndarray
    qs: np.ndarray
    qss: np.ndarray
    qf: np.ndarray
    qfs: np.ndarray


def path_data(path: JointPath, s: np.ndarray) -> PathData:
    """Evaluate the path (and the q' spline of closed chains) at s."""
    q, qs, qss = path(s), path(s, 1), path(s, 2)
    full = path.full_guess(s)
    qf, qfs = (q, qs) if full is None else full
    return PathData(s, q, qs, qss, qf, qfs)


def _interval_max_norm(qs: np.ndarray, qss: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Upper bounds of |q_s| (per joint, rows = grid intervals) on each interval.

    On one spline piece q_ss is linear, so |q_ss| is at most its larger end
    value; |q_s(s)| <= min(|q_s(a)| + (s - a) M, |q_s(b)| + (b - s) M) gives
    (|q_s(a)| + |q_s(b)| + h M) / 2 (M: the q_ss bound).
    """
    h = np.diff(s)[:, None]
    m2 = np.maximum(np.abs(qss[:-1]), np.abs(qss[1:]))
    return 0.5 * (np.abs(qs[:-1]) + np.abs(qs[1:]) + h * m2)


def _interval_max_2norm(qs: np.ndarray, qss: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Upper bounds of ||q_s||_2 on each grid interval (as :func:`_interval_max_norm`)."""
    h = np.diff(s)
    m2 = np.maximum(np.linalg.norm(qss[:-1], axis=1), np.linalg.norm(qss[1:], axis=1))
    return 0.5 * (np.linalg.norm(qs[:-1], axis=1) + np.linalg.norm(qs[1:], axis=1) + h * m2)


def _adjacent_max(per_interval: np.ndarray) -> np.ndarray:
    """Per grid point: the larger value of its (one or two) adjacent intervals."""
    out = np.empty((len(per_interval) + 1, *per_interval.shape[1:]), dtype=per_interval.dtype)
    out[0], out[-1] = per_interval[0], per_interval[-1]
    out[1:-1] = np.maximum(per_interval[:-1], per_interval[1:])
    return out


def _adjacent_min(per_interval: np.ndarray) -> np.ndarray:
    """Per grid point: the smaller value of its (one or two) adjacent intervals."""
    return -_adjacent_max(-per_interval)


def interval_speed_bounds(data: PathData, speed_limit: SpeedLimit
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(v_i, cell_i): the speed map's bound on every grid interval, from a proven box
    of q there (:func:`robocert.planner.speed_limit.interval_boxes`) grown by the
    crossing rule, and the cell it comes from."""
    low, up = interval_boxes(data.s, data.q, data.qs, data.qss)
    return speed_limit.box_bounds(low, up)


def interval_speed_caps(data: PathData, speed_limit: SpeedLimit
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_i, v_i, cell_i): the largest x = sdot^2 that keeps ||qdot|| <= v_i on grid
    interval i (v_i^2 over a bound of ||q_s||^2 there; 0 where v_i = 0), with v_i and
    its cell from :func:`interval_speed_bounds`."""
    v_int, cell = interval_speed_bounds(data, speed_limit)
    n_int = _interval_max_2norm(data.qs, data.qss, data.s)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_int = np.where(v_int > 0.0, v_int ** 2 / n_int ** 2, 0.0)
    return x_int, v_int, cell


def velocity_xbound(data: PathData, limits: Limits) -> np.ndarray:
    """Upper bounds of x = sdot^2 at grid points that keep both velocity limits (and the
    speed map's bound, when there is one) between them."""
    with np.errstate(divide="ignore", invalid="ignore"):
        xmax = np.full(len(data.s), np.inf)
        if np.isfinite(limits.v_norm):
            nmax = _adjacent_max(_interval_max_2norm(data.qs, data.qss, data.s))
            xmax = np.minimum(xmax, limits.v_norm ** 2 / nmax ** 2)
        if limits.speed_limit is not None:
            x_int, _, _ = interval_speed_caps(data, limits.speed_limit)
            xmax = np.minimum(xmax, _adjacent_min(x_int))
        fin = np.isfinite(limits.velocity)
        if fin.any():
            jmax = _adjacent_max(_interval_max_norm(data.qs, data.qss, data.s)[:, fin])
            xmax = np.minimum(xmax, np.min(limits.velocity[fin] ** 2 / jmax ** 2, axis=1))
    return xmax


def second_order_terms(robot: Any, data: PathData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, c) of tau = a u + b x + c at the grid points, each (N+1, n)."""
    return path_dynamics(robot, data.qf, data.qfs, data.qs, data.qss)


class _ArrayConstraint(LinearConstraint):
    """A toppra linear constraint whose coefficients were computed beforehand."""

    def __init__(self, dof: int, xbound: np.ndarray | None = None,
                 abc: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                 bound: np.ndarray | None = None) -> None:
        super().__init__()
        self.dof = dof
        self.xbound = xbound
        self.abc = abc
        self.bound = bound
        if abc is not None:
            self.identical = True
            self.set_discretization_type(DiscretizationType.Interpolation)

    def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args: Any,
                                  **kwargs: Any) -> tuple[Any, ...]:
        if self.abc is None or self.bound is None:
            xb = np.column_stack([np.zeros(len(gridpoints)), np.asarray(self.xbound)])
            return None, None, None, None, None, None, xb
        a, b, c = self.abc
        m = a.shape[1]
        f_single = np.vstack([np.eye(m), -np.eye(m)])
        g_single = np.concatenate([self.bound, self.bound])
        return canlinear_colloc_to_interpolate(a, b, c, f_single, g_single, None, None,
                                               gridpoints, identical=True)


@dataclass
class Timing:
    """A timing s(t) of a path: x = sdot^2 at grid points, constant u on each interval.

    Attributes:
        s: grid points (N+1,).
        x: sdot^2 at the grid points (N+1,).
        u: sddot on each interval (N,), equal to (x[i+1] - x[i]) / (2 (s[i+1] - s[i])).
        t: times of the grid points (N+1,), t[0] = 0 (s).
        status: toppra's return code as text.
    """

    s: np.ndarray
    x: np.ndarray
    u: np.ndarray = field(init=False)
    t: np.ndarray = field(init=False)
    status: str = "Ok"

    def __post_init__(self) -> None:
        self.x = np.maximum(self.x, 0.0)
        h = np.diff(self.s)
        self.u = np.diff(self.x) / (2.0 * h)
        sd = np.sqrt(self.x)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = 2.0 * h / (sd[:-1] + sd[1:])
        self.t = np.concatenate([[0.0], np.cumsum(dt)])

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def scaled(self, factor: float) -> Timing:
        """The same path traversed ``factor`` times slower (x / factor^2)."""
        return Timing(self.s, self.x / factor ** 2, status=self.status)

    def at(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, sdot, sddot) at times t (clipped to [0, duration])."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.u) - 1)
        tau = t - self.t[i]
        sd0 = np.sqrt(self.x[i])
        s = self.s[i] + sd0 * tau + 0.5 * self.u[i] * tau ** 2
        sd = np.maximum(sd0 + self.u[i] * tau, 0.0)
        return np.minimum(s, self.s[-1]), sd, self.u[i]


def parameterize(robot: Any, path: JointPath, data: PathData, limits: Limits,
                 sd_start: float = 0.0, sd_end: float = 0.0,
                 x_max: np.ndarray | None = None) -> Timing:
    """Minimum-time timing of ``path`` on the grid ``data.s`` under ``limits`` (toppra),
    with x = sdot^2 also at most ``x_max`` at the grid points when given (a bound that
    holds at the grid points only, for estimates such as
    :mod:`robocert.planner.speed_map_refine`'s).

    Raises:
        PlanningError: toppra finds no parameterisation (e.g. a torque limit
            below what holding the path against gravity needs).
    """
    cons: list[LinearConstraint] = []
    xb = velocity_xbound(data, limits)
    if x_max is not None:
        xb = np.minimum(xb, x_max)
    if np.isfinite(xb).any():
        cons.append(_ArrayConstraint(path.dof, xbound=np.where(np.isfinite(xb), xb, 1e12)))
    rows_a, rows_b, rows_c, bound = [], [], [], []
    acc = np.isfinite(limits.acceleration)
    if acc.any():
        rows_a.append(data.qs[:, acc])
        rows_b.append(data.qss[:, acc])
        rows_c.append(np.zeros((len(data.s), int(acc.sum()))))
        bound.append(limits.acceleration[acc])
    trq = np.isfinite(limits.torque)
    if trq.any():
        a, b, c = second_order_terms(robot, data)
        rows_a.append(a[:, trq])
        rows_b.append(b[:, trq])
        rows_c.append(c[:, trq])
        bound.append(limits.torque[trq])
    if rows_a:
        cons.append(_ArrayConstraint(path.dof, abc=(np.hstack(rows_a), np.hstack(rows_b),
                                                    np.hstack(rows_c)),
                                     bound=np.concatenate(bound)))
    if not cons:
        raise PlanningError("no finite velocity, acceleration or torque limit: the minimum "
                            "time is zero", constraint="limits")
    with quiet_toppra():
        inst = ta.TOPPRA(cons, path, gridpoints=data.s, solver_wrapper="seidel")
        _, sd, _ = inst.compute_parameterization(sd_start, sd_end)
    code = inst.problem_data.return_code
    if code != ta.ParameterizationReturnCode.Ok or sd is None or not np.all(np.isfinite(sd)):
        raise PlanningError(f"toppra found no time parameterisation of the {path.label} "
                            f"under the limits ({code.value})", constraint="toppra")
    return Timing(data.s, np.asarray(sd) ** 2, status=code.name)


def check_duration(timing: Timing, duration: float) -> float:
    """The slow-down factor duration / T_min, refusing durations below the minimum time.

    Slowing a feasible timing down uniformly keeps every limit: velocities
    scale by 1/k, accelerations by 1/k^2, and tau = g + (tau_min - g)/k^2 is a
    convex combination of two admissible torques.

    Raises:
        InfeasibleDurationError: duration < T_min (excess = T_min - duration, s).
    """
    t_min = timing.duration
    if duration < t_min:
        raise InfeasibleDurationError(
            f"requested duration {duration:.6g} s is shorter than the minimum time "
            f"{t_min:.6g} s the limits allow", constraint="duration", where=0.0,
            excess=t_min - duration)
    return duration / t_min


def uniform_timing(s: np.ndarray, duration: float) -> Timing:
    """Constant path speed sdot = (s_end - s_start) / duration (periodic tracking)."""
    sd = (s[-1] - s[0]) / duration
    return Timing(s, np.full(len(s), sd ** 2), status="uniform")

