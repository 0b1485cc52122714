"""Sampled trajectories: arrays and their .npz / CSV files.

A :class:`Trajectory` holds t (s), the actuated q, qdot, qddot (rad, rad/s,
rad/s^2; m for prismatic joints) and the full coordinates q' = sigma(q) and
qdot' = rho(q') qdot (eq. 1.9 of the Gunawardana thesis) at the same times,
plus what is needed to show it against its guarantee: v_max (the bound
r / T_i of eq. 5.23), the box D' and the end-effector positions (the figures
are drawn by :mod:`robocert.report.plan_figures`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robocert.errors import InputError
from robocert.planner.dense import closed_chain_state
from robocert.planner.guarantee import Plan, plan_path
from robocert.planner.ik import ClosedChainIK
from robocert.planner.timing import Limits, limits_from_robot

__all__ = ["Trajectory", "concatenate", "sample_plan", "timed_path"]

_ARRAYS = ("t", "q", "dq", "ddq", "q_full", "dq_full", "ee")


@dataclass
class Trajectory:
    """A trajectory sampled at times t.

    Attributes:
        t: times (s), shape (N,), increasing, t[0] = 0.
        q, dq, ddq: actuated coordinates and derivatives, shape (N, n).
        q_full, dq_full: q' and qdot', shape (N, n') (equal to q, dq for serial robots).
        ee: end-effector positions (m), shape (N, 2 or 3), or empty (0, 0).
        v_max: the bound on ||qdot||_2 (rad/s), inf when none.
        lower, upper: the box D' on q' (rad / m), or empty arrays.
        names: names of the entries of q'.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_full: np.ndarray
    dq_full: np.ndarray
    ee: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v_max: float = float("inf")
    lower: np.ndarray = field(default_factory=lambda: np.zeros(0))
    upper: np.ndarray = field(default_factory=lambda: np.zeros(0))
    names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def qdot_norm(self) -> np.ndarray:
        """||qdot(t)||_2 at the samples (rad/s)."""
        return np.linalg.norm(self.dq, axis=1)

    def full_names(self) -> tuple[str, ...]:
        """Names of the entries of q' (``q1``, ``q2``, ... when none were given)."""
        nf = self.q_full.shape[1]
        return self.names if len(self.names) == nf else tuple(f"q{i + 1}" for i in range(nf))

    # ----------------------------------------------------------------- files
    def save_npz(self, path: str | Path) -> Path:
        """Write the arrays (t, q, dq, ddq, q_full, dq_full, ee, v_max, lower, upper, names)."""
        path = Path(path)
        np.savez(path, t=self.t, q=self.q, dq=self.dq, ddq=self.ddq, q_full=self.q_full,
                 dq_full=self.dq_full, ee=self.ee, v_max=np.array(self.v_max),
                 lower=self.lower, upper=self.upper, names=np.array(self.full_names()))
        return path

    @classmethod
    def load_npz(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save_npz`.

        Raises:
            InputError: missing file or arrays.
        """
        path = Path(path)
        try:
            with np.load(path) as data:
                missing = [k for k in _ARRAYS if k not in data]
                if missing:
                    raise InputError(path, "", missing[0], "array missing from the trajectory")
                return cls(**{k: np.asarray(data[k]) for k in _ARRAYS},
                           v_max=float(data["v_max"]), lower=np.asarray(data["lower"]),
                           upper=np.asarray(data["upper"]),
                           names=tuple(str(x) for x in data["names"]))
        except FileNotFoundError:
            raise InputError(path, "", "", "file not found") from None

    def _columns(self) -> list[tuple[str, np.ndarray]]:
        names = self.full_names()
        n = self.n
        cols = [("t", self.t)]
        cols += [(f"q{j + 1}", self.q[:, j]) for j in range(n)]
        cols += [(f"dq{j + 1}", self.dq[:, j]) for j in range(n)]
        cols += [(f"ddq{j + 1}", self.ddq[:, j]) for j in range(n)]
        cols += [(f"qf:{nm}", self.q_full[:, j]) for j, nm in enumerate(names)]
        cols += [(f"dqf:{nm}", self.dq_full[:, j]) for j, nm in enumerate(names)]
        if self.ee.size:
            cols += [(f"ee{k + 1}", self.ee[:, k]) for k in range(self.ee.shape[1])]
        return cols

    def save_csv(self, path: str | Path) -> Path:
        """Write one row per sample (SI units, radians); v_max and D' in '#' header lines."""
        path = Path(path)
        cols = self._columns()
        header = [f"# v_max = {self.v_max!r}",
                  f"# lower = {' '.join(repr(float(x)) for x in self.lower)}",
                  f"# upper = {' '.join(repr(float(x)) for x in self.upper)}",
                  ",".join(name for name, _ in cols)]
        data = np.column_stack([c for _, c in cols])
        with path.open("w") as fh:
            fh.write("\n".join(header) + "\n")
            np.savetxt(fh, data, delimiter=",", fmt="%.17g")
        return path

    @classmethod
    def load_csv(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save_csv`.

        Raises:
            InputError: missing file or columns.
        """
        path = Path(path)
        try:
            lines = path.read_text().splitlines()
        except FileNotFoundError:
            raise InputError(path, "", "", "file not found") from None
        meta = {}
        for line in lines:
            if line.startswith("#") and "=" in line:
                key, val = line[1:].split("=", 1)
                meta[key.strip()] = val.split()
        head = next((ln for ln in lines if not ln.startswith("#")), "")
        names = head.split(",")
        if not names or names[0] != "t":
            raise InputError(path, "", "t", "no header line starting with 't'")
        n_head = lines.index(head) + 1
        data = np.loadtxt(path, delimiter=",", skiprows=n_head, ndmin=2)

        def grab(prefix: str) -> np.ndarray:
            idx = [k for k, nm in enumerate(names) if nm.startswith(prefix)
                   and (prefix.endswith(":") or nm[len(prefix):].isdigit())]
            return data[:, idx]

        full_names = tuple(nm.split(":", 1)[1] for nm in names if nm.startswith("qf:"))
        return cls(t=data[:, 0], q=grab("q"), dq=grab("dq"), ddq=grab("ddq"),
                   q_full=grab("qf:"), dq_full=grab("dqf:"),
                   ee=grab("ee") if any(nm.startswith("ee") for nm in names)
                   else np.zeros((0, 0)),
                   v_max=float(meta.get("v_max", ["inf"])[0]),
                   lower=np.array([float(x) for x in meta.get("lower", [])]),
                   upper=np.array([float(x) for x in meta.get("upper", [])]),
                   names=full_names)


def concatenate(parts: list[Trajectory]) -> Trajectory:
    """Legs one after the other in time (each starts where the previous one stops); v_max
    is the smallest of the legs' (they share it unless planned with a speed map)."""
    if len(parts) == 1:
        return parts[0]
    offset, chunks = 0.0, []
    for k, tr in enumerate(parts):
        sl = slice(0 if k == 0 else 1, None)
        chunks.append((tr.t[sl] + offset, tr, sl))
        offset += tr.duration
    first = parts[0]

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(tr, attr)[sl] for _, tr, sl in chunks])

    return Trajectory(np.concatenate([c[0] for c in chunks]), cat("q"), cat("dq"), cat("ddq"),
                      cat("q_full"), cat("dq_full"), cat("ee") if first.ee.size else first.ee,
                      min(tr.v_max for tr in parts), first.lower, first.upper, first.names)


def sample_plan(robot: Any, plan: Plan, dt: float = 1e-3,
                domain: tuple[np.ndarray, np.ndarray] | None = None) -> Trajectory:
    """Sample a :class:`robocert.planner.guarantee.Plan` every ``dt`` seconds (end point included).

    q' is solved by Newton from the plan's q' spline (same branch) and qdot' = rho qdot
    (:func:`robocert.planner.dense.closed_chain_state`). ``domain`` is D' (lower, upper)
    to record with the samples. The trajectory's v_max is the plan's bound on ||qdot||;
    for a plan made with a certified speed map (a path-dependent bound), the smallest of
    the bounds its pieces were checked against.
    """
    timing, path = plan.timing, plan.path
    t = np.arange(0.0, timing.duration, dt)
    t = np.append(t, timing.duration) if timing.duration - t[-1] > 1e-12 else t
    s, sd, sdd = timing.at(t)
    q, qs, qss = path(s), path(s, 1), path(s, 2)
    dq = qs * sd[:, None]
    ddq = qs * sdd[:, None] + qss * (sd ** 2)[:, None]
    full = path.full_guess(s)
    if full is None:
        qf, dqf, names = q, dq, tuple(link.name for link in robot.desc.links)
        frames = np.asarray(robot.fast("frames").batch(q)).reshape(len(t), 4, -1)
        ee = frames[:, :3, -1]
    else:
        st = closed_chain_state(robot, q, qs, qss, full[0])
        qf, dqf = st.q_full, st.q_full_s * sd[:, None]
        ee = np.asarray(robot.fast("end_effector").batch(qf)).reshape(len(t), -1)
        names = tuple(robot.full_names)
    lower, upper = (np.zeros(0), np.zeros(0)) if domain is None else domain
    v_max = plan.limits.v_norm
    bounds = plan.verification.speed_bound
    if plan.limits.speed_limit is not None and bounds is not None and bounds.size:
        v_max = float(np.min(bounds))       # a speed map: the smallest bound checked
    return Trajectory(t, q, dq, ddq, qf, dqf, ee,
                      v_max, np.asarray(lower), np.asarray(upper), names)


def timed_path(robot: Any, cartesian: Any, duration: float, dt: float = 1e-3,
               limits: Limits | None = None, profile: str = "scaled") -> Trajectory:
    """An end-effector path of a closed chain timed to ``duration`` seconds and sampled.

    Inverse kinematics with branch continuity (:class:`robocert.planner.ik.ClosedChainIK`),
    the minimum-time parameterisation slowed to ``duration`` (rest to rest) or a
    constant speed (``profile="uniform"``), then samples every ``dt`` seconds.
    """
    path, _ = ClosedChainIK(robot).joint_path(cartesian)
    plan = plan_path(robot, path, limits if limits is not None else limits_from_robot(robot),
                     mode="duration", duration=duration, profile=profile)
    return sample_plan(robot, plan, dt=dt)
