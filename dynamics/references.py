"""Reference motions q_d(t) for the closed loop, with their first two derivatives.

* :class:`SetPoint` - a constant q_d (regulation);
* :class:`SetPointSchedule` - set points visited in turn (pick and place);
* :class:`Sinusoid` - offset + amplitude sin(omega t + phase) per joint;
* :class:`SampledReference` - a tabulated trajectory (``trajectory.npz`` of the
  planner), linearly interpolated.

Analytic references also give CasADi expressions of t (:meth:`Reference.symbolic`),
which an analog controller needs. For a closed chain :meth:`Reference.q_full_at`
gives sigma(q_d(t)), computed off line.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robocert.errors import SimulationError

__all__ = ["Reference", "SetPoint", "SetPointSchedule", "Sinusoid", "SampledReference"]


class Reference(ABC):
    """A desired motion q_d(t) with its first two derivatives (rad, rad/s, rad/s^2)."""

    n: int

    @abstractmethod
    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, dq_d, ddq_d at the times t (N,), each of shape (N, n)."""

    def symbolic(self, t: Any) -> tuple[Any, Any, Any] | None:
        """The same as CasADi expressions of t, or None when only samples exist."""
        return None

    def q_full_at(self, robot: Any, t: np.ndarray) -> np.ndarray:
        """sigma(q_d(t)) of a closed-chain robot, computed off line (N, n')."""
        qd, _, _ = self.at(t)
        return _sigma_along(robot, qd)


class SetPoint(Reference):
    """Constant q_d (a regulation task)."""

    def __init__(self, q_d: Any) -> None:
        self.q_d = np.atleast_1d(np.asarray(q_d, dtype=float))
        self.n = self.q_d.size

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)
        qd = np.tile(self.q_d, (t.size, 1))
        return qd, np.zeros_like(qd), np.zeros_like(qd)

    def symbolic(self, t: Any) -> tuple[Any, Any, Any]:
        z = ca.SX.zeros(self.n, 1)
        return ca.SX(self.q_d), z, z


class SetPointSchedule(Reference):
    """Set points visited in turn, each held ``hold`` seconds, repeated (pick and place).

    q_d(t) = points[floor(t / hold) mod P]; the routine of section 4.3.3 of the
    Gunawardana thesis with a fixed dwell instead of "steady state plus 2.5 s".
    """

    def __init__(self, points: Any, hold: float) -> None:
        self.points = np.atleast_2d(np.asarray(points, dtype=float))
        if not hold > 0.0:
            raise SimulationError(f"hold must be > 0 s, got {hold}")
        self.hold = float(hold)
        self.n = self.points.shape[1]

    def index(self, t: np.ndarray) -> np.ndarray:
        """Which point is active at each time."""
        return (np.floor(np.atleast_1d(t) / self.hold).astype(int)) % len(self.points)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        qd = self.points[self.index(t)]
        return qd, np.zeros_like(qd), np.zeros_like(qd)

    def symbolic(self, t: Any) -> tuple[Any, Any, Any]:
        p = len(self.points)
        k = ca.floor(t / self.hold)
        i = k - p * ca.floor(k / p)
        qd = ca.SX.zeros(self.n, 1)
        for j in range(p):
            qd += ca.if_else(i == j, 1.0, 0.0) * ca.SX(self.points[j])
        z = ca.SX.zeros(self.n, 1)
        return qd, z, z


class Sinusoid(Reference):
    """q_d(t) = offset + amplitude sin(omega t + phase), per joint."""

    def __init__(self, amplitude: Any, omega: Any = 1.0, phase: Any = 0.0,
                 offset: Any = 0.0, n: int | None = None) -> None:
        arrs = [np.atleast_1d(np.asarray(a, dtype=float)) for a in (amplitude, omega, phase,
                                                                    offset)]
        self.n = n or max(a.size for a in arrs)
        self.amplitude, self.omega, self.phase, self.offset = (
            np.broadcast_to(a, (self.n,)).copy() for a in arrs)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)[:, None]
        arg = self.omega * t + self.phase
        return (self.offset + self.amplitude * np.sin(arg),
                self.amplitude * self.omega * np.cos(arg),
                -self.amplitude * self.omega ** 2 * np.sin(arg))

    def symbolic(self, t: Any) -> tuple[Any, Any, Any]:
        arg = ca.SX(self.omega) * t + ca.SX(self.phase)
        a, w = ca.SX(self.amplitude), ca.SX(self.omega)
        return (ca.SX(self.offset) + a * ca.sin(arg), a * w * ca.cos(arg),
                -a * w ** 2 * ca.sin(arg))


class SampledReference(Reference):
    """A tabulated trajectory (e.g. ``trajectory.npz`` of the planner), linearly interpolated.

    Before the first sample the first position is held, after the last one the
    last position, both at rest.
    """

    def __init__(self, t: Any, q: Any, dq: Any, ddq: Any, q_full: Any | None = None) -> None:
        self.t = np.asarray(t, dtype=float).ravel()
        self.q, self.dq, self.ddq = (np.asarray(a, dtype=float).reshape(self.t.size, -1)
                                     for a in (q, dq, ddq))
        self.q_full = None if q_full is None else np.asarray(q_full, float).reshape(
            self.t.size, -1)
        if self.t.size < 2 or np.any(np.diff(self.t) <= 0.0):
            raise SimulationError("a sampled reference needs >= 2 strictly increasing times")
        self.n = self.q.shape[1]

    @classmethod
    def from_npz(cls, path: str | Path) -> SampledReference:
        """Read ``t, q, dq, ddq`` (and ``q_full`` when present) from an .npz file."""
        with np.load(path) as data:
            missing = [k for k in ("t", "q", "dq", "ddq") if k not in data]
            if missing:
                raise SimulationError(f"{path}: missing arrays {missing}")
            return cls(data["t"], data["q"], data["dq"], data["ddq"],
                       data["q_full"] if "q_full" in data else None)

    @classmethod
    def from_trajectory(cls, traj: Any) -> SampledReference:
        """From a :class:`robocert.planner.trajectory.Trajectory` (t, q, dq, ddq, q_full)."""
        return cls(traj.t, traj.q, traj.dq, traj.ddq, traj.q_full)

    def _interp(self, arr: np.ndarray, t: np.ndarray, hold_rest: bool) -> np.ndarray:
        out = np.column_stack([np.interp(t, self.t, arr[:, j]) for j in range(arr.shape[1])])
        if hold_rest:
            out[(t < self.t[0]) | (t > self.t[-1])] = 0.0
        return out

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return (self._interp(self.q, t, False), self._interp(self.dq, t, True),
                self._interp(self.ddq, t, True))

    def q_full_at(self, robot: Any, t: np.ndarray) -> np.ndarray:
        if self.q_full is None:
            return super().q_full_at(robot, t)
        # Interpolated q' is only close to the manifold: Newton puts it on it.
        from robocert.dynamics.sigma import newton_batch

        qd, _, _ = self.at(t)
        approx = self._interp(self.q_full, np.atleast_1d(t), False)
        sol = newton_batch(robot, qd, approx)
        if not np.all(sol.converged):
            raise SimulationError("the trajectory's q_full is not near sigma(q) at "
                                  f"{int(np.sum(~sol.converged))} sample times")
        return sol.q_full


def _sigma_along(robot: Any, qd: np.ndarray) -> np.ndarray:
    """sigma at each row of qd, continuing from the previous solution (assembly mode kept)."""
    from robocert.dynamics.sigma import newton

    uniq, inverse = np.unique(qd, axis=0, return_inverse=True)
    order = [int(i) for i in dict.fromkeys(np.ravel(inverse))]  # first-use order
    sols: dict[int, np.ndarray] = {}
    prev = None
    for i in order:
        prev = robot.sigma(uniq[i]).q_full if prev is None else newton(robot, uniq[i],
                                                                       prev).q_full
        sols[i] = prev
    return np.stack([sols[int(i)] for i in np.ravel(inverse)])
