"""Minimum-time trajectories with a free path: direct collocation solved by IPOPT.

Where :func:`robocert.planner.guarantee.plan_path` times a *given* path,
:func:`optimal_trajectory` chooses the path as well: a nonlinear program over
the joint trajectory (``casadi.Opti``, IPOPT) with the same limits (joint
positions, ||qdot||_2 <= v_max with v_max = r / T_i of eq. 5.23 of the
Gunawardana thesis, per-joint velocity and acceleration, actuator torques on the
joint side, gear ratio times motor torque as
:func:`robocert.planner.timing.limits_from_robot` defines them).

Transcription. Knots 0 = t_0 < ... < t_N = T carry q_k, qdot_k and the
acceleration qddot_k; between knots the acceleration is linear in t, so each
interval is integrated exactly (trapezoidal rule on qdot, its exact cubic
counterpart on q):

    qdot_{k+1} = qdot_k + h/2 (a_k + a_{k+1}),
    q_{k+1}    = q_k + h qdot_k + h^2/6 (2 a_k + a_{k+1}).

This is Hermite-Simpson collocation of the double integrator with the
control interpolated linearly, and it is chosen because the trajectory it
describes is exactly a C2 cubic spline of t: the clamped spline through the
knot positions (:func:`robocert.planner.optimal_result.knot_path`). That
spline is the kind of object the continuous-time verification of
:func:`robocert.planner.guarantee.verify` proves bounds for (q_sss constant
between knots, timing s = t), so the returned trajectory is verified by the
same code as a toppra plan, not trusted. Path constraints are imposed at the
knots and at the interval midpoints, evaluated exactly on the cubic
(q_m = q_k + h/2 qdot_k + h^2/48 (5 a_k + a_{k+1}), qdot_m = qdot_k +
h/8 (3 a_k + a_{k+1})); the acceleration is linear, so its knot values bound it,
and qdot is a quadratic Bezier curve on each interval with control points
qdot_k, qdot_k + h/2 a_k, qdot_{k+1}: the velocity limits (the ball
||qdot||_2 <= v_max and the per-joint boxes, both convex) are imposed on these
control points, which keeps the whole curve inside (convex hull property).

Closed chains. The decision variables are the actuated q plus the passive part
of q' at every collocation point, tied by phi(q') = 0 (eq. 4.1); qdot' =
rho(q') qdot (eq. 1.9) and the torque is the reduced model's
``robot.sym.inverse_dynamics(q', qdot', qddot)`` (eq. 4.10). q' is kept in the
box D' = ``domain`` shrunk by ``domain_margin``, which also keeps the solution
on the branch of the warm start when D' holds no singularity.

Objective: the duration T (sum of the legs' durations between via points, each a
decision variable, so via points are passed at free times), or with
``duration`` given, the torque effort (Simpson's rule of sum_j (tau_j /
tau_max,j)^2 over t) at that fixed duration.

Keep-out boxes of the end effector (serial: a point of the last link frame of
``robot.sym.frames``; closed chains: ``robot.sym.end_effector``): for every
segment between consecutive collocation points (knot, midpoint, knot, ...),
weights lambda >= 0 over the 2d faces with sum 1 and sum_f lambda_f d_f >= 0
at both of its ends, d_f the signed distance beyond face f (affine in the
point). Then sum_f lambda_f d_f >= 0 on the whole chord between them, so
max_f d_f >= 0 there: the chord is outside the open box (weights per point
alone would let a chord cut a corner), and what is left between the samples
is the curve's deviation from its chords, which the verification measures. A
model without a position Function gets a note and no keep-out constraint.

A fixed path (``path``, a :class:`~robocert.planner.paths.JointPath` from start
to goal) adds a path position s_k per knot with q_k = path(s_k) (a cubic B-spline
through samples of the path, :func:`robocert.planner.optimal_result.path_function`)
and s nondecreasing: only the timing is left free, as for toppra, and the cubic
between knots leaves the path by O(h^4). (Imposed at the midpoints too, the
constraints would leave an interval's cubic no freedom.)

With ``verify=True`` the result is checked on dense samples and with the proven
bounds of :func:`robocert.planner.guarantee.verify`
(:func:`robocert.planner.optimal_verify.verify_optimal`); a violated limit is
tightened by the measured ratio (a position limit or box by the measured excess)
and the problem re-solved from the last solution, at most ``max_resolves`` times,
else :class:`~robocert.errors.LimitViolationError` names the failing check.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from robocert.budget import (
    Limit,
    dense_bytes_per_sample,
    number_text,
    responsible_field,
    trajectory_bytes_per_sample,
)
from robocert.errors import LimitViolationError, PlanningError
from robocert.planner.domain_margin import ManifoldBounds
from robocert.planner.optimal_result import (
    OptimalPlanResult,
    OptimalRequest,
    OptimalResult,
    knot_path,
    optimal_plan_result,
    path_function,
    position_function,
    sample_knot_path,
)
from robocert.planner.optimal_verify import (
    KeepOutBox,
    OptimalVerification,
    joint_bounds,
    keep_out_boxes,
    verify_optimal,
)
from robocert.planner.optimal_warm import (
    check_holding,
    initial_guess,
    interval_fractions,
    path_warm_start,
    phase_intervals,
    segment_ends,
)
from robocert.planner.timing import Limits

__all__ = ["optimal_trajectory", "plan_optimal", "OptimalRequest", "OptimalResult",
           "KeepOutBox", "verify_optimal", "OptimalVerification", "IPOPT_OPTIONS"]

#: IPOPT options used unless ``options`` overrides them.
IPOPT_OPTIONS: dict[str, Any] = {"print_level": 0, "sb": "yes", "max_iter": 3000,
                                 "tol": 1e-9, "constr_viol_tol": 1e-10,
                                 "acceptable_tol": 1e-7, "mu_strategy": "adaptive"}
#: Relative reduction of every rate limit handed to IPOPT on the first solve (its
#: constraint tolerance would otherwise show as violations of order 1e-10).
_SOLVER_MARGIN = 1e-6
#: Extra relative tightening on top of the measured ratio after a failed check.
_TIGHTEN = 1e-3
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class _Targets:
    """The limits handed to IPOPT (tightened after failed checks)."""

    v_norm: float
    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    joint_margin: np.ndarray
    domain_margin: np.ndarray
    inflation: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class _Solution:
    values: dict[str, np.ndarray]
    status: str
    iterations: int
    time: float
    objective: float
    initial: Any


class _Problem:
    """The collocation NLP in ``casadi.Opti`` with the limits as parameters."""

    def __init__(self, robot: Any, start: np.ndarray, goal: np.ndarray, via: np.ndarray,
                 phase_w: list[np.ndarray], targets: _Targets,
                 bounds: tuple[np.ndarray, np.ndarray],
                 domain: tuple[np.ndarray, np.ndarray] | None, boxes: list[KeepOutBox],
                 point: ca.Function | None, duration: float | None,
                 options: dict[str, Any],
                 fixed: tuple[ca.Function, float, float] | None = None) -> None:
        self.robot = robot
        n = self.n = robot.n
        nf = self.nf = getattr(robot, "n_full", n)
        closed = nf != n
        phase_n = self.phase_n = [len(w) for w in phase_w]
        self.phase_w = phase_w
        N = self.N = sum(phase_n)
        M = 2 * N + 1
        opti = self.opti = ca.Opti()
        Q, DQ, A = opti.variable(n, N + 1), opti.variable(n, N + 1), opti.variable(n, N + 1)
        Tp = opti.variable(len(phase_n))
        self.vars: dict[str, Any] = {"Q": Q, "DQ": DQ, "A": A, "Tp": Tp}
        h = ca.horzcat(*[Tp[p] * float(w) for p in range(len(phase_n))
                         for w in phase_w[p]])
        H = ca.repmat(h, n, 1)
        q0, q1, dq0, a0, a1 = Q[:, :-1], Q[:, 1:], DQ[:, :-1], A[:, :-1], A[:, 1:]
        opti.subject_to(DQ[:, 1:] == dq0 + H / 2 * (a0 + a1))
        opti.subject_to(q1 == q0 + H * dq0 + H ** 2 / 6 * (2 * a0 + a1))
        Qc = ca.horzcat(Q, q0 + H / 2 * dq0 + H ** 2 / 48 * (5 * a0 + a1))
        DQc = ca.horzcat(DQ, dq0 + H / 8 * (3 * a0 + a1))
        Ac = ca.horzcat(A, (a0 + a1) / 2)
        if closed:
            P = opti.variable(nf - n, M)
            self.vars["P"] = P
            QFc = ca.vertcat(Qc, P)
            opti.subject_to(ca.vec(robot.sym.phi.map(M)(QFc)) == 0)
            rho = robot.sym.rho.map(M)(QFc)               # n' x (n M), block per point
            DQFc = ca.horzcat(*[rho[:, k * n:(k + 1) * n] @ DQc[:, k] for k in range(M)])
        else:
            QFc, DQFc = Qc, DQc
        tau = robot.sym.inverse_dynamics.map(M)(QFc, DQFc, Ac)
        self.par: dict[str, Any] = {}

        def par(name: str, size: int) -> Any:
            self.par[name] = opti.parameter(size)
            return self.par[name]

        # joint positions and D' (not at the fixed end knots: they are checked beforehand,
        # and an active bound next to the equality would make the constraints degenerate)
        inner = [*range(1, N), *range(N + 1, M)]
        lo, hi = bounds
        jm = par("joint_margin", n)
        for j in range(n):
            if np.isfinite(lo[j]):
                opti.subject_to(Qc[j, inner] >= lo[j] + jm[j])
            if np.isfinite(hi[j]):
                opti.subject_to(Qc[j, inner] <= hi[j] - jm[j])
        if domain is not None:
            dm = par("domain_margin", nf)
            for j in range(nf):
                cols = inner if j < n else list(range(M))
                if np.isfinite(domain[0][j]):
                    opti.subject_to(QFc[j, cols] >= domain[0][j] + dm[j])
                if np.isfinite(domain[1][j]):
                    opti.subject_to(QFc[j, cols] <= domain[1][j] - dm[j])
        # rates
        # qdot is quadratic on an interval: a Bezier curve with control points qdot_k,
        # qdot_k + h/2 a_k, qdot_{k+1}; the curve lies in their convex hull, so keeping
        # them in the ball (box) keeps the whole interval in it
        DQb = ca.horzcat(DQ, dq0 + H / 2 * a0)
        if np.isfinite(targets.v_norm):
            opti.subject_to(ca.sum1(DQb ** 2) <= par("v2", 1))
        for name, expr in (("velocity", DQb), ("acceleration", A), ("torque", tau)):
            lim = getattr(targets, name)
            if np.isfinite(lim).any():
                p = par(name, n)
                for j in np.flatnonzero(np.isfinite(lim)):
                    opti.subject_to(opti.bounded(-p[j], expr[j, :], p[j]))
        # keep-out boxes
        self.lam: list[Any] = []
        if boxes and point is not None:
            infl = par("inflation", len(boxes))
            pts = point.map(M)(QFc)
            ends_a, ends_b = segment_ends(N)
            for b, box in enumerate(boxes):
                d = len(box.lower)
                lam = opti.variable(2 * d, 2 * N)          # one set of weights per segment
                self.lam.append(lam)
                opti.subject_to(opti.bounded(0, ca.vec(lam), 1))
                opti.subject_to(ca.sum1(lam) == 1)
                dist = ca.vertcat(*[box.lower[i] - infl[b] - pts[i, :] for i in range(d)],
                                  *[pts[i, :] - box.upper[i] - infl[b] for i in range(d)])
                opti.subject_to(ca.sum1(lam * dist[:, ends_a]) >= 0)
                opti.subject_to(ca.sum1(lam * dist[:, ends_b]) >= 0)
        # a fixed path: q = path(s) at the inner knots, s nondecreasing in t (at the
        # midpoints too it would leave no freedom: a cubic per interval has no more)
        if fixed is not None:
            fun, s_lo, s_hi = fixed
            S = opti.variable(1, N + 1)
            self.vars["S"] = S
            opti.subject_to(Q[:, 1:N] == fun.map(N - 1)(S[:, 1:N]))
            opti.subject_to(S[:, 1:] >= S[:, :-1])
            opti.subject_to(S[0] == s_lo)
            opti.subject_to(S[N] == s_hi)
        # ends at rest, via points at the legs' joints, durations
        opti.subject_to(Q[:, 0] == start)
        opti.subject_to(Q[:, N] == goal)
        opti.subject_to(DQ[:, 0] == 0)
        opti.subject_to(DQ[:, N] == 0)
        k = 0
        for p, nv in enumerate(via):
            k += phase_n[p]
            opti.subject_to(Q[:, k] == nv)
        opti.subject_to(Tp >= 1e-4)
        if duration is None:
            opti.minimize(ca.sum1(Tp))
        else:
            opti.subject_to(ca.sum1(Tp) == duration)
            scale = np.where(np.isfinite(targets.torque), targets.torque, 1.0)
            f = ca.sum1((tau / ca.DM(scale)) ** 2)           # knots 0..N, then midpoints
            opti.minimize(ca.sum2(h / 6 * (f[:, :N] + 4 * f[:, N + 1:] + f[:, 1:N + 1])))
        opti.solver("ipopt", {"print_time": False, "error_on_fail": False},
                    {**IPOPT_OPTIONS, **options})

    def set_targets(self, t: _Targets) -> None:
        values = {"joint_margin": t.joint_margin, "domain_margin": t.domain_margin,
                  "v2": t.v_norm ** 2, "inflation": t.inflation,
                  **{k: np.where(np.isfinite(getattr(t, k)), getattr(t, k), 0.0)
                     for k in ("velocity", "acceleration", "torque")}}
        for name, p in self.par.items():
            self.opti.set_value(p, values[name])

    def set_guess(self, guess: dict[str, np.ndarray]) -> None:
        for name, var in self.vars.items():
            self.opti.set_initial(var, guess[name])
        for b, lam in enumerate(self.lam):
            self.opti.set_initial(lam, guess[f"lam{b}"])

    def solve(self) -> _Solution:
        t0 = time.perf_counter()
        try:
            sol = self.opti.solve()
        except RuntimeError:
            stats = self.opti.stats()
            raise PlanningError(f"IPOPT found no trajectory: {stats.get('return_status')} "
                                f"after {stats.get('iter_count')} iterations",
                                constraint="ipopt") from None
        wall = time.perf_counter() - t0
        stats = sol.stats()
        vals = {name: np.atleast_2d(np.asarray(sol.value(v))) for name, v in self.vars.items()}
        vals["Tp"] = np.atleast_1d(np.asarray(sol.value(self.vars["Tp"]))).ravel()
        for name in ("Q", "DQ", "A"):
            vals[name] = vals[name].reshape(self.n, self.N + 1)
        if "P" in vals:
            vals["P"] = vals["P"].reshape(self.nf - self.n, 2 * self.N + 1)
        for b, lam in enumerate(self.lam):
            vals[f"lam{b}"] = np.asarray(sol.value(lam))
        return _Solution(vals, str(stats["return_status"]), int(stats["iter_count"]), wall,
                         float(sol.value(self.opti.f)), sol.value_variables())


def _tighten(targets: _Targets, verification: OptimalVerification) -> _Targets:
    """Targets with every failed check tightened by its measured ratio or excess."""
    t = replace(targets, velocity=targets.velocity.copy(),
                acceleration=targets.acceleration.copy(), torque=targets.torque.copy(),
                joint_margin=targets.joint_margin.copy(),
                domain_margin=targets.domain_margin.copy(), inflation=targets.inflation.copy())
    for f in verification.failures:
        name, _, idx = f.name.rstrip("]").partition("[")
        j = int(idx) - 1 if idx.isdigit() else 0
        ratio = f.limit / f.value * (1.0 - _TIGHTEN) if f.value > 0 else 1.0
        grow = 1.1 * f.excess + 1e-9
        if name == "qdot_norm":
            t.v_norm *= ratio
        elif name in ("velocity", "acceleration", "torque"):
            getattr(t, name)[j] *= ratio
        elif name in ("joint_lower", "joint_upper", "joint"):
            t.joint_margin[j] += grow
        elif name in ("domain_lower", "domain_upper", "domain") and t.domain_margin.size:
            t.domain_margin[j] += grow
        elif name == "keep_out" and t.inflation.size:
            t.inflation[j] += 2.0 * grow      # the path hugs the corner it cut: more room
        else:
            raise LimitViolationError(f"{f.name} fails ({f.value:.6g} against {f.limit:.6g} "
                                      f"at t = {f.t:.6g} s); tightening cannot help",
                                      constraint=f.name, where=f.t, excess=f.excess)
    return t


def optimal_trajectory(robot: Any, start: Any, goal: Any, *, limits: Limits,
                       v_max: float | None = None, duration: float | None = None,
                       n_intervals: int = 40, clustering: float = 0.5, via: Sequence[Any] = (),
                       keep_out: Sequence[Any] = (), warm_start: Any = None,
                       options: dict[str, Any] | None = None, verify: bool = True,
                       max_resolves: int = 3, joint_limits: tuple[Any, Any] | None = None,
                       domain: tuple[Any, Any] | None = None, domain_margin: float = 0.0,
                       tool: Any = None, samples_per_interval: int = 8, tol: float = 1e-6,
                       proven: bool = True, manifold: Any = None,
                       path: Any = None) -> OptimalResult:
    """A minimum-time (or, with ``duration``, minimum-effort) trajectory, rest to rest.

    Args:
        robot: serial or closed-chain robot (``robot.sym`` casadi Functions).
        start, goal: actuated coordinates (rad / m), shape (n,).
        limits: velocity, acceleration and torque limits (joint side, N m / N; inf = none).
        v_max: bound on ||qdot||_2 (rad/s); default ``limits.v_norm``.
        duration: fixed duration (s): minimise the torque effort instead of the time.
        n_intervals: collocation intervals in total (shared among the legs by length).
        clustering: 0 for equal intervals, up to 1 for cosine spacing, denser near the
            ends of every leg (:func:`robocert.planner.optimal_warm.interval_fractions`).
        via: joint configurations to pass through, in order, at free times.
        keep_out: end-effector boxes to avoid, each (lower, upper) in the coordinates of
            the position Function (m) or a :class:`KeepOutBox`.
        warm_start: a :class:`~robocert.planner.trajectory.Trajectory` to start from;
            default a straight joint-space line through the via points timed by a
            rough bound (:func:`robocert.planner.optimal_warm.initial_guess`).
        options: IPOPT options overriding :data:`IPOPT_OPTIONS`.
        verify: check the result (:func:`verify_optimal`) and re-solve with tightened
            limits when a check fails (default); False returns the solver's trajectory
            unchecked (``verification`` None).
        max_resolves: re-solves allowed with ``verify``.
        joint_limits: (lower, upper) of q (rad / m); default the robot file's limits.
        domain: the box D' on q' (closed chains) or q, (lower, upper); None: none.
        domain_margin: distance kept from the faces of D' (rad / m).
        tool: for serial robots, the end-effector point in the last link frame (m).
        samples_per_interval, tol, proven, manifold: passed to :func:`verify_optimal`.
        path: a fixed :class:`~robocert.planner.paths.JointPath` from ``start`` to
            ``goal`` (no via points): q = path(s) at every knot with s nondecreasing
            in t (between knots the cubic leaves the path by O(h^4)), so only the
            timing is optimised; the guess follows it
            (:func:`robocert.planner.optimal_warm.path_warm_start`, over the duration
            of ``warm_start`` when given).

    Returns:
        The trajectory, the solver's report and (with ``verify``) its verification.

    Raises:
        PlanningError: bad arguments, a start, goal or via point outside the joint
            limits, D' or inside a keep-out box, or IPOPT finds no solution
            (``constraint="ipopt"``, its status in the message).
        LimitViolationError: a check still fails after ``max_resolves`` re-solves.
    """
    n = robot.n
    nf = getattr(robot, "n_full", n)
    start = np.asarray(start, dtype=float).reshape(n)
    goal = np.asarray(goal, dtype=float).reshape(n)
    vias = np.asarray(via, dtype=float).reshape(-1, n)
    if duration is not None and not duration > 0.0:
        raise PlanningError(f"duration must be > 0, got {duration!r}", constraint="duration")
    bounds = joint_bounds(robot, joint_limits)
    dom = None if domain is None else (np.asarray(domain[0], float).reshape(nf),
                                       np.asarray(domain[1], float).reshape(nf))
    point = position_function(robot, tool)
    boxes = keep_out_boxes(keep_out)
    notes: list[str] = []
    if boxes and point is None:
        notes.append("keep-out boxes skipped: the model has no end-effector position Function")
        warnings.warn(notes[-1], stacklevel=2)
        boxes = []
    points = np.vstack([start, vias, goal])
    labels = ["start", *[f"via point {k + 1}" for k in range(len(vias))], "goal"]
    for label, q in zip(labels, points, strict=True):
        bad = np.flatnonzero((q < bounds[0]) | (q > bounds[1]))
        if bad.size:
            j = int(bad[0])
            raise PlanningError(f"{label} is outside the joint limits: q{j + 1} = {q[j]:.6g} "
                                f"not in [{bounds[0][j]:.6g}, {bounds[1][j]:.6g}] (rad / m)",
                                constraint=f"joint[{j + 1}]")
    check_holding(robot, points[[0, -1]], ["start", "goal"], limits.torque)
    vm = limits.v_norm if v_max is None else float(v_max)
    if not (vm > 0.0):
        raise PlanningError(f"v_max must be > 0, got {vm}", constraint="v_max")
    lim = replace(limits, v_norm=vm)
    if duration is None and not (np.isfinite(vm) or np.isfinite(lim.velocity).any()
                                 or np.isfinite(lim.acceleration).any()
                                 or np.isfinite(lim.torque).any()):
        raise PlanningError("no finite velocity, acceleration or torque limit: the minimum "
                            "time is zero", constraint="limits")
    fixed, s_of_t = None, None
    if path is not None:
        ends = path(path.path_interval)
        if len(vias) or np.max(np.abs(ends - np.vstack([start, goal]))) > 1e-9:
            raise PlanningError("a fixed path runs from start to goal, without via points",
                                constraint="path")
        fixed = (path_function(path), *(float(x) for x in path.path_interval))
        warm_start, s_of_t = path_warm_start(robot, path, lim, None if warm_start is None
                                             else warm_start.duration)
        phase_w = [interval_fractions(max(4, n_intervals), clustering)]
    else:
        phase_w = [interval_fractions(m, clustering)
                   for m in phase_intervals(points, n_intervals)]
    guess = initial_guess(robot, points, phase_w, lim, warm_start, boxes, point, dom, labels)
    if s_of_t is not None:
        kt = np.concatenate([[0.0], np.cumsum(guess["Tp"][0] * phase_w[0])])
        guess["S"] = s_of_t(kt)[None, :]
    keep = 1.0 - _SOLVER_MARGIN
    targets = _Targets(vm * keep, lim.velocity * keep, lim.acceleration * keep,
                       lim.torque * keep, np.zeros(n), np.full(nf, float(domain_margin)),
                       np.zeros(len(boxes)))
    prob = _Problem(robot, start, goal, vias, phase_w, targets, bounds, dom, boxes, point,
                    duration, dict(options or {}), fixed)
    prob.set_guess(guess)
    iterations, wall, resolves = 0, 0.0, 0
    while True:
        prob.set_targets(targets)
        sol = prob.solve()
        iterations += sol.iterations
        wall += sol.time
        if sol.status not in _SUCCESS:
            raise PlanningError(f"IPOPT found no trajectory: {sol.status} after "
                                f"{sol.iterations} iterations", constraint="ipopt")
        result = _result(robot, prob, sol, iterations, wall, duration, vm, point, notes,
                         resolves)
        if not verify:
            return result
        ver = verify_optimal(robot, result, lim, vm, joint_limits=bounds, domain=dom,
                             keep_out=boxes, tool=tool, start=start, goal=goal, via=vias,
                             samples_per_interval=samples_per_interval, tol=tol,
                             proven=proven, manifold=manifold)
        result.verification = ver.to_dict()
        if ver.ok:
            return result
        if resolves >= max_resolves:
            worst = max(ver.failures, key=lambda f: f.excess / max(abs(f.limit), 1e-12))
            raise LimitViolationError(
                f"{worst.name} exceeds its limit {worst.limit:.6g} by {worst.excess:.3g} "
                f"at t = {worst.t:.6g} s after {max_resolves} re-solves",
                constraint=worst.name, where=worst.t, excess=worst.excess)
        targets = _tighten(targets, ver)
        resolves += 1
        prob.opti.set_initial(sol.initial)


def _result(robot: Any, prob: _Problem, sol: _Solution, iterations: int, wall: float,
            duration: float | None, v_max: float, point: ca.Function | None,
            notes: list[str], resolves: int, per_interval: int = 20) -> OptimalResult:
    """The result object: knots, the spline through them and its dense samples."""
    v = sol.values
    tp = v["Tp"]
    h = np.concatenate([tp[p] * w for p, w in enumerate(prob.phase_w)])
    kt = np.concatenate([[0.0], np.cumsum(h)])
    q, dq, a = v["Q"].T, v["DQ"].T, v["A"].T
    N = prob.N
    if "P" in v:
        tm = 0.5 * (kt[:-1] + kt[1:])
        qm = q[:-1] + (h / 2)[:, None] * dq[:-1] + (h ** 2 / 48)[:, None] * (5 * a[:-1] + a[1:])
        qf_all = np.vstack([np.hstack([q, v["P"][:, :N + 1].T]),
                            np.hstack([qm, v["P"][:, N + 1:].T])])
        t_all = np.concatenate([kt, tm])
        order = np.argsort(t_all)
        path = knot_path(kt, q, qf_all[order], t_all[order])
        kqf = qf_all[:N + 1]
    else:
        path = knot_path(kt, q)
        kqf = np.zeros((0, 0))
    frac = np.arange(per_interval) / per_interval
    times = np.append((kt[:-1, None] + h[:, None] * frac).ravel(), kt[-1])
    s = sample_knot_path(robot, path, times, point)
    return OptimalResult(times, s["q"], s["dq"], s["ddq"], s["q_full"], s["dq_full"], s["ee"],
                         float(kt[-1]), sol.status, iterations, wall,
                         "min_time" if duration is None else "min_effort", kt, q, dq, a, kqf,
                         [float(x) for x in tp], sol.objective, resolves, v_max, None,
                         list(notes), path)


def plan_optimal(robot: Any, request: OptimalRequest, *, limits: Limits, speed: Any,
                 cert: dict[str, Any], domain: tuple[Any, Any] | None, max_samples: Limit,
                 max_dense_samples: Limit, mode: str = "min_time",
                 duration: float | None = None, subdivisions: int = 4, replans: int = 4,
                 sample_period: float = 1e-3, path_kind: str = "optimal",
                 f_i: float | None = None, speed_margin: float = 0.0) -> OptimalPlanResult:
    """The plan of :func:`robocert.planner.plan` for an :class:`OptimalRequest`.

    The minimum-time trajectory under ``limits`` (``limits.v_norm`` the speed bound
    ``speed.v_max``, eq. 5.23), inside ``domain`` with the certificate's manifold
    constants (which make the D' margin and the torque bound between samples proven),
    checked on ``2 subdivisions`` dense samples per collocation interval and re-solved
    at most ``replans`` times; with ``mode="duration"`` then the minimum-effort
    trajectory of that ``duration`` from it. Both budgets are checked before the
    solves (the duration's samples for ``"duration"``) and after (the minimum time's).

    Raises:
        PlanningError: see :func:`optimal_trajectory`; a duration below the minimum time.
        LimitViolationError: a check fails after the re-solves.
        InputError: the dense or the trajectory samples exceed their limit.
    """
    if mode not in ("min_time", "duration"):
        raise PlanningError(f"unknown mode {mode!r} (min_time, duration)", constraint="mode")
    if mode == "duration" and (duration is None or not duration > 0.0):
        raise PlanningError(f"mode 'duration' needs a duration > 0, got {duration!r}",
                            constraint="duration")
    points = np.vstack([np.reshape(request.start, (1, -1)),
                        np.asarray(request.via, dtype=float).reshape(-1, robot.n),
                        np.reshape(request.goal, (1, -1))])
    per = 2 * subdivisions
    dense = sum(phase_intervals(points, request.n_intervals)) * per + 1
    nf = getattr(robot, "n_full", robot.n)
    max_dense_samples.check(dense, responsible_field(max_dense_samples.origins,
                                                     ("intervals", "subdivisions")),
                            f"intervals = {request.n_intervals} with subdivisions = "
                            f"{subdivisions}", "dense verification samples",
                            dense_bytes_per_sample(robot.n, nf))

    def check_samples(T: float, blame: tuple[str, ...]) -> None:
        count = float(np.floor(T / sample_period) + 2)
        max_samples.check(count, responsible_field(max_samples.origins, blame),
                          f"sample_period = {number_text(sample_period)} s over the "
                          f"{number_text(float(f'{T:.4g}'))} s trajectory", "samples",
                          trajectory_bytes_per_sample(robot.n, nf))

    if mode == "duration":
        check_samples(float(duration), ("sample_period", "duration"))  # type: ignore[arg-type]
    kw: dict[str, Any] = {
        "limits": limits, "v_max": speed.v_max, "n_intervals": request.n_intervals,
        "clustering": request.clustering, "via": points[1:-1], "keep_out": request.keep_out,
        "max_resolves": replans, "domain": domain, "domain_margin": request.domain_margin,
        "tool": request.tool, "samples_per_interval": per,
        "manifold": ManifoldBounds.from_certificate(cert)}
    res = optimal_trajectory(robot, points[0], points[-1], **kw)
    t_min = res.T
    if mode == "duration":
        if float(duration) < t_min:  # type: ignore[arg-type]
            raise PlanningError(f"duration = {duration:g} s is below the minimum time "
                                f"{t_min:.6g} s of this move", constraint="duration")
        res = optimal_trajectory(robot, points[0], points[-1], duration=duration,
                                 warm_start=res.trajectory(), **kw)
    else:
        check_samples(t_min, ("sample_period",))
    return optimal_plan_result(robot, res, limits=limits, speed=speed, cert=cert,
                               domain=domain, mode=mode, t_min=t_min,
                               sample_period=sample_period, path_kind=path_kind, f_i=f_i,
                               speed_margin=speed_margin)
