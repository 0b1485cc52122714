"""The result of a minimum-time (or minimum-effort) trajectory optimisation.

The optimisation of :mod:`robocert.planner.optimal` finds, on knots
0 = t_0 < ... < t_N = T, the positions q_k, velocities qdot_k and accelerations
qddot_k of a trajectory whose acceleration is linear in t between knots. Such a
trajectory is a C2 cubic spline of t, and it is the one cubic spline through the
knot positions with qdot = 0 at both ends (a clamped spline is unique), so it
is stored as a :class:`~robocert.planner.paths.JointPath` over s = t: the same
object the toppra planner verifies, with the timing s(t) = t.

:class:`OptimalResult` holds that spline, its dense samples (the
:class:`~robocert.planner.trajectory.Trajectory` arrays), the solver's report and
the verification of the sampled trajectory. :class:`OptimalRequest` is what
:func:`robocert.planner.plan` takes in place of paths for such a trajectory, and
:class:`OptimalPlanResult` (:func:`optimal_plan_result`) the plan it returns: a
:class:`~robocert.planner.plan_result.PlanResult` whose plan.json has the
solver's report as extra keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from robocert.errors import CertificateError
from robocert.planner.dense import closed_chain_state
from robocert.planner.paths import JointPath
from robocert.planner.plan_result import PlanResult
from robocert.planner.trajectory import Trajectory

__all__ = ["OptimalResult", "OptimalRequest", "OptimalPlanResult", "OPTIMAL_PLAN_KEYS",
           "optimal_plan_result", "knot_path", "sample_knot_path", "position_function",
           "path_function"]


def knot_path(t: np.ndarray, q: np.ndarray, q_full: np.ndarray | None = None,
              t_full: np.ndarray | None = None) -> JointPath:
    """The clamped cubic spline q(t) through the knots, at rest at both ends.

    Args:
        t: knot times (s), increasing, shape (N+1,).
        q: actuated coordinates at the knots (rad / m), shape (N+1, n).
        q_full: for closed chains, q' at the times ``t_full`` (a guess for sigma).
        t_full: times of ``q_full`` (default: ``t``).
    """
    q = np.asarray(q, dtype=float).reshape(len(t), -1)
    zero = np.zeros(q.shape[1])
    full = None
    if q_full is not None:
        tf = np.asarray(t if t_full is None else t_full, dtype=float)
        full = CubicSpline(tf, np.asarray(q_full, dtype=float).reshape(len(tf), -1), axis=0)
    return JointPath(np.asarray(t, dtype=float), q, ((1, zero), (1, zero)), full=full,
                     label="optimal trajectory")


def position_function(robot: Any, tool: Any = None) -> ca.Function | None:
    """The end-effector position as a casadi Function of the model's coordinates, or None.

    Closed chains: ``robot.sym.end_effector(q')`` (plane coordinates for a planar
    closure). Serial robots: the point ``tool`` (m, default the origin) of the
    last link frame from ``robot.sym.frames(q)``, the same point
    :func:`robocert.planner.trajectory.sample_plan` records (3 coordinates).
    Models without either Function give None.
    """
    names = dict(iter(robot.sym)) if hasattr(robot, "sym") else {}
    if "end_effector" in names:
        return names["end_effector"]
    if "frames" not in names:
        return None
    n = robot.n
    q = ca.SX.sym("q", n)
    frames = names["frames"](q)
    rot, org = frames[:3, 4 * (n - 1):4 * (n - 1) + 3], frames[:3, 4 * n - 1]
    offset = ca.DM(np.zeros(3) if tool is None else np.asarray(tool, dtype=float).reshape(3))
    return ca.Function("end_effector", [q], [org + rot @ offset], ["q"], ["p"])


def path_function(path: JointPath, per_piece: int = 4) -> ca.Function:
    """q(s) of a joint path as a casadi Function: the cubic B-spline interpolant through
    ``per_piece`` samples per piece of the path's spline (its knots included), for the
    equality constraints of a fixed path in :func:`robocert.planner.optimal.optimal_trajectory`."""
    x = np.asarray(path.spline.x, dtype=float)
    grid = np.unique(np.concatenate([np.linspace(a, b, per_piece + 1)
                                     for a, b in zip(x[:-1], x[1:], strict=True)]))
    vals = np.ascontiguousarray(path(grid), dtype=float)
    return ca.interpolant("path", "bspline", [grid], vals.ravel(order="C"))


def _batch(fun: ca.Function, x: np.ndarray) -> np.ndarray:
    """A one-input casadi Function at the rows of x, rows of the result."""
    out = np.asarray(fun.map(len(x))(np.ascontiguousarray(x.T)).full())
    return out.reshape(-1, len(x)).T


def sample_knot_path(robot: Any, path: JointPath, times: np.ndarray,
                     point: ca.Function | None = None) -> dict[str, np.ndarray]:
    """q, qdot, qddot, q', qdot' and the end-effector point at the given times.

    For closed chains q' = sigma(q) is solved by Newton from the q' spline of the
    path on its branch (:func:`robocert.planner.dense.closed_chain_state`), and
    qdot' = rho(q') qdot (eq. 1.9 of the Gunawardana thesis).
    """
    q, dq, ddq = path(times), path(times, 1), path(times, 2)
    guess = path.full_guess(times)
    if guess is None:
        qf, dqf = q, dq
    else:
        st = closed_chain_state(robot, q, dq, ddq, guess[0])
        qf, dqf = st.q_full, st.q_full_s
    ee = np.zeros((0, 0)) if point is None else _batch(point, qf)
    return {"q": q, "dq": dq, "ddq": ddq, "q_full": qf, "dq_full": dqf, "ee": ee}


@dataclass
class OptimalResult:
    """A trajectory from :func:`robocert.planner.optimal.optimal_trajectory`.

    Attributes:
        t, q, dq, ddq: dense samples (s; rad, rad/s, rad/s^2 or m, m/s, m/s^2), shapes
            (M,) and (M, n), as :class:`~robocert.planner.trajectory.Trajectory`.
        q_full, dq_full: q' and qdot' at the samples (equal to q, dq for serial robots).
        ee: end-effector points at the samples (m), or empty (0, 0).
        T: duration (s).
        status: IPOPT's return status of the last solve (e.g. ``"Solve_Succeeded"``).
        iterations: IPOPT iterations, summed over the solves.
        solve_time: wall time of the solves (s), summed.
        mode: ``"min_time"`` or ``"min_effort"`` (fixed duration).
        knot_t, knot_q, knot_dq, knot_ddq: the optimisation's knots (times, q, qdot, qddot).
        knot_q_full: q' at the knots (closed chains), else empty.
        phase_durations: time of each leg between via points (s).
        objective: the objective value (s for min_time).
        resolves: how many times violated limits were tightened and the problem re-solved.
        v_max: the bound on ||qdot||_2 (rad/s), inf when none.
        verification: the checks of the returned trajectory (a dict, see
            :meth:`robocert.planner.optimal_verify.OptimalVerification.to_dict`), or None.
        notes: remarks (constraints that could not be imposed, ...).
        path: the spline q(t) (:func:`knot_path`), not part of :meth:`to_dict`.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_full: np.ndarray
    dq_full: np.ndarray
    ee: np.ndarray
    T: float
    status: str
    iterations: int
    solve_time: float
    mode: str
    knot_t: np.ndarray
    knot_q: np.ndarray
    knot_dq: np.ndarray
    knot_ddq: np.ndarray
    knot_q_full: np.ndarray
    phase_durations: list[float]
    objective: float
    resolves: int = 0
    v_max: float = float("inf")
    verification: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)
    path: JointPath | None = field(default=None, repr=False, compare=False)

    @property
    def duration(self) -> float:
        return float(self.T)

    @property
    def success(self) -> bool:
        """IPOPT solved the last problem (``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``)."""
        return self.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")

    def trajectory(self, lower: Any = None, upper: Any = None,
                   names: tuple[str, ...] = ()) -> Trajectory:
        """The dense samples as a :class:`~robocert.planner.trajectory.Trajectory`
        (``lower``, ``upper``: the box D' to record with them)."""
        lo = np.zeros(0) if lower is None else np.asarray(lower, dtype=float)
        hi = np.zeros(0) if upper is None else np.asarray(upper, dtype=float)
        return Trajectory(self.t, self.q, self.dq, self.ddq, self.q_full, self.dq_full,
                          self.ee, self.v_max, lo, hi, tuple(names))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (lists of floats; arrays row by row)."""
        def arr(x: np.ndarray) -> list[Any]:
            return np.asarray(x, dtype=float).tolist()

        return {"T": float(self.T), "status": self.status, "success": self.success,
                "iterations": int(self.iterations), "solve_time": float(self.solve_time),
                "mode": self.mode, "objective": float(self.objective),
                "resolves": int(self.resolves),
                "v_max": None if not np.isfinite(self.v_max) else float(self.v_max),
                "phase_durations": [float(x) for x in self.phase_durations],
                "knots": {"t": arr(self.knot_t), "q": arr(self.knot_q),
                          "dq": arr(self.knot_dq), "ddq": arr(self.knot_ddq),
                          "q_full": arr(self.knot_q_full)},
                "t": arr(self.t), "q": arr(self.q), "dq": arr(self.dq), "ddq": arr(self.ddq),
                "q_full": arr(self.q_full), "dq_full": arr(self.dq_full), "ee": arr(self.ee),
                "verification": self.verification, "notes": list(self.notes)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> OptimalResult:
        """Rebuild a result written by :meth:`to_dict` (the spline from its knots).

        Raises:
            CertificateError: a key is missing or has the wrong type (named).
        """
        def need(src: dict[str, Any], key: str, prefix: str = "") -> Any:
            if not isinstance(src, dict) or key not in src:
                raise CertificateError(f"optimal trajectory: field '{prefix}{key}' is missing")
            return src[key]

        def array(src: dict[str, Any], key: str, prefix: str = "") -> np.ndarray:
            val = need(src, key, prefix)
            try:
                return np.asarray(val, dtype=float)
            except (TypeError, ValueError):
                raise CertificateError(f"optimal trajectory: field '{prefix}{key}' is not an "
                                       "array of numbers") from None

        knots = need(d, "knots")
        kt, kq = array(knots, "t", "knots."), array(knots, "q", "knots.")
        kqf = array(knots, "q_full", "knots.")
        for key, typ in (("status", str), ("mode", str), ("iterations", int)):
            if not isinstance(need(d, key), typ):
                raise CertificateError(f"optimal trajectory: field '{key}' must be "
                                       f"{typ.__name__}")
        v_max = need(d, "v_max")
        ee = array(d, "ee")
        path = knot_path(kt, kq, kqf if kqf.size else None)
        return cls(t=array(d, "t"), q=array(d, "q"), dq=array(d, "dq"), ddq=array(d, "ddq"),
                   q_full=array(d, "q_full"), dq_full=array(d, "dq_full"),
                   ee=ee if ee.size else np.zeros((0, 0)),
                   T=float(need(d, "T")), status=d["status"], iterations=d["iterations"],
                   solve_time=float(need(d, "solve_time")), mode=d["mode"], knot_t=kt,
                   knot_q=kq, knot_dq=array(knots, "dq", "knots."),
                   knot_ddq=array(knots, "ddq", "knots."), knot_q_full=kqf,
                   phase_durations=[float(x) for x in need(d, "phase_durations")],
                   objective=float(need(d, "objective")), resolves=int(need(d, "resolves")),
                   v_max=float("inf") if v_max is None else float(v_max),
                   verification=d.get("verification"), notes=list(d.get("notes", [])),
                   path=path)


@dataclass(frozen=True)
class OptimalRequest:
    """A free-path request for :func:`robocert.planner.plan`: rest to rest from ``start``
    to ``goal``, the path chosen by :func:`robocert.planner.optimal.optimal_trajectory`.

    Attributes:
        start, goal: actuated coordinates (rad / m), shape (n,).
        via: configurations to pass at free times (rad / m), shape (K, n).
        keep_out: end-effector boxes to stay out of, (lower, upper) pairs (m).
        n_intervals: collocation intervals in total.
        clustering: interval spacing, 0 uniform to 1 cosine (denser at the ends).
        tool: for serial robots, the end-effector point in the last link frame (m).
        domain_margin: distance kept from the faces of D' inside the solver (rad / m).
    """

    start: np.ndarray
    goal: np.ndarray
    via: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    keep_out: tuple[Any, ...] = ()
    n_intervals: int = 40
    clustering: float = 0.5
    tool: Any = None
    domain_margin: float = 0.0


#: Keys plan.json has for an optimal plan only, after those of every plan.
OPTIMAL_PLAN_KEYS = ("method", "ipopt_status", "iterations", "solve_time", "resolves",
                     "phase_durations")


@dataclass(eq=False)
class OptimalPlanResult(PlanResult):
    """A :class:`~robocert.planner.plan_result.PlanResult` whose trajectory was optimised
    with a free path; plan.json gets the keys of :data:`OPTIMAL_PLAN_KEYS` after the
    others (``method`` = ``"optimal"``, IPOPT's status, iterations summed over the
    solves, their wall time in s, the re-solves after failed checks, the time of each
    leg between via points in s).

    ``optimal`` is the :class:`OptimalResult` (knots and the verification's checks),
    not written to plan.json.
    """

    method: str = "optimal"
    ipopt_status: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    resolves: int = 0
    phase_durations: list[float] = field(default_factory=list)
    optimal: OptimalResult | None = field(default=None, repr=False, compare=False)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PlanResult):
            return NotImplemented
        mine, theirs = self.to_dict(), other.to_dict()
        if set(mine) != set(theirs):
            return False
        return all(np.array_equal(np.asarray(mine[k], dtype=object),
                                  np.asarray(theirs[k], dtype=object)) for k in mine)

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """plan.json's content: every plan's keys, then :data:`OPTIMAL_PLAN_KEYS`."""
        d = super().to_dict()
        d.update({"method": self.method, "ipopt_status": self.ipopt_status,
                  "iterations": int(self.iterations), "solve_time": float(self.solve_time),
                  "resolves": int(self.resolves),
                  "phase_durations": [float(x) for x in self.phase_durations]})
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any],
                  trajectory: Trajectory | None = None) -> OptimalPlanResult:
        """Rebuild a result from :meth:`to_dict` (a plan.json with ``method`` "optimal").

        Raises:
            CertificateError: a field is missing or has the wrong type (named).
        """
        base = PlanResult.from_dict(d, trajectory)
        for key, typ in (("method", str), ("ipopt_status", str), ("iterations", int),
                         ("solve_time", float), ("resolves", int), ("phase_durations", list)):
            val = d.get(key) if isinstance(d, dict) else None
            ok = (isinstance(val, int | float) and not isinstance(val, bool) if typ is float
                  else isinstance(val, typ) and not isinstance(val, bool))
            if not ok:
                raise CertificateError(f"plan summary: field '{key}' is missing or not "
                                       f"{'a list' if typ is list else 'a ' + typ.__name__}")
        vals = {f: getattr(base, f) for f in base.__dataclass_fields__}
        return cls(**vals, method=d["method"], ipopt_status=d["ipopt_status"],
                   iterations=d["iterations"], solve_time=float(d["solve_time"]),
                   resolves=d["resolves"],
                   phase_durations=[float(x) for x in d["phase_durations"]])


def optimal_plan_result(robot: Any, result: OptimalResult, *, limits: Any, speed: Any,
                        cert: dict[str, Any], domain: tuple[Any, Any] | None, mode: str,
                        t_min: float, sample_period: float, path_kind: str = "optimal",
                        f_i: float | None = None, speed_margin: float = 0.0
                        ) -> OptimalPlanResult:
    """The plan summary of a verified optimal trajectory, sampled every ``sample_period``.

    Args:
        robot: the robot.
        result: the trajectory with its verification (``verify=True``).
        limits: the limits it was verified against (``v_norm`` the speed bound).
        speed: the speed bound (:class:`robocert.planner.planning.SpeedBound`).
        cert: the domain certificate's dict ({} when none).
        domain: D' (lower, upper) or None.
        mode: ``"min_time"`` or ``"duration"``; t_min: the minimum time (s).
        sample_period: spacing of the trajectory's samples (s).
        path_kind: recorded as ``path``; f_i: the initiation frequency (Hz) or None;
            speed_margin: the fraction of v_max kept for tracking errors.
    """
    ver = result.verification or {}
    checks = {c["name"]: c for c in ver.get("checks", [])}
    n = robot.n
    T = float(result.T)
    t = np.arange(0.0, T, sample_period)
    t = np.append(t, T) if T - t[-1] > 1e-12 else t
    point = position_function(robot)
    s = sample_knot_path(robot, result.path, t, point)
    if hasattr(robot, "n_full"):
        names = tuple(robot.full_names)
    else:
        names = tuple(link.name for link in robot.desc.links)
    lower, upper = (np.zeros(0), np.zeros(0)) if domain is None else domain
    traj = Trajectory(t, s["q"], s["dq"], s["ddq"], s["q_full"], s["dq_full"], s["ee"],
                      float(speed.v_max), np.asarray(lower, dtype=float),
                      np.asarray(upper, dtype=float), names)
    # torques at the dense samples of the result and the verification's bounds
    tau = np.abs(np.asarray(robot.fast("inverse_dynamics").batch(
        result.q_full, result.dq_full, result.ddq)).reshape(len(result.t), n))
    tau_max = tau.max(axis=0)
    tau_up = np.array([max(float(tau_max[j]), checks.get(f"torque[{j + 1}]", {})
                           .get("value", 0.0)) for j in range(n)])
    torque_proven = all(checks.get(f"torque[{j + 1}]", {}).get("proven", False)
                        for j in range(n))
    qn = checks.get("qdot_norm")
    # the acceleration is linear between knots: its knot values bound it exactly
    acc = np.abs(np.asarray(result.path(result.knot_t, 2))).max(axis=0)
    det_min = None
    if hasattr(robot, "n_full"):
        det_min = float(np.min(np.abs(np.asarray(
            robot.fast("det_psi_jac").batch(result.q_full)).ravel())))
    margin = ver.get("domain_margin_min")
    restart = cert.get("restart") or {}
    return OptimalPlanResult(
        source=None, task=None, robot=robot.name, path=path_kind,
        legs=1, mode=mode, profile=None, duration=T, t_min=float(t_min),
        v_max=float(speed.v_max), v_max_from=speed.v_from, speed_margin=float(speed_margin),
        v_max_proven=speed.v_max_proven, r=cert.get("r"), r_restart=restart.get("r"),
        r_proven=speed.r_proven, f_i=f_i,
        qdot_norm_max=float(qn["value"]) if qn else float(np.max(
            np.linalg.norm(result.dq, axis=1))),
        qdot_norm_attained=float(np.max(np.linalg.norm(result.dq, axis=1))),
        domain_margin_min=float("inf") if margin is None else float(margin),
        domain_margin_proven=bool(ver.get("domain_margin_proven", False)),
        torque_max=tau_max, torque_upper=tau_up, torque_upper_proven=torque_proven,
        torque_limit=np.asarray(limits.torque, dtype=float), acceleration_max=acc,
        det_psi_min=det_min, replans=[int(result.resolves)],
        verified=bool(ver.get("ok", False)), n_dense_samples=int(ver.get("n_samples", 0)),
        trajectory=traj, plans=[], method="optimal", ipopt_status=result.status,
        iterations=int(result.iterations), solve_time=float(result.solve_time),
        resolves=int(result.resolves), phase_durations=list(result.phase_durations),
        optimal=result)
