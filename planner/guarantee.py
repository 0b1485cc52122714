"""Continuous-time checks of a timed path, and planning with automatic re-planning.

toppra imposes its constraints at grid points only. :func:`verify` checks the
trajectory the controller will follow, s(t) with x = sdot^2 linear and
u = sddot constant on every toppra interval, on a dense grid
(:func:`robocert.planner.dense.dense_samples`: every interval cut into
``subdivisions`` pieces, spline knots included) and bounds what happens
between the dense samples:

* ||qdot||^2 = ||q_s||^2 x (eq. 5.23 of the Gunawardana thesis asks
  ||qdot|| <= r / T_i): on a piece [a, b] of width h its derivative in s is
  2 (q_s . q_ss) x + 2 ||q_s||^2 u, bounded by L = 2 Q M X + 2 Q^2 |u| with
  M >= ||q_ss|| (linear on a spline piece, so its larger end value),
  Q = (||q_s(a)|| + ||q_s(b)|| + h M) / 2 >= ||q_s|| and X = max(x_a, x_b);
  an L-Lipschitz function is at most (f_a + f_b + L h) / 2 on [a, b]. The
  result, :attr:`Verification.qdot_norm_upper`, is an upper bound of
  ||qdot(t)|| for every t (s(t) is monotone), not a sampled value. The same
  bound is used per joint.
* with a certified speed map (``limits.speed_limit``,
  :mod:`robocert.planner.speed_limit`) every piece is checked against the bound
  valid on its whole proven box of actuated states, grown by the crossing rule
  (every cell within its own radius of the box counts, not only the cell of a
  sample): ||qdot|| <= L(box) f_i (1 - margin) on the piece gives
  ||qdot(t)|| <= L(q(t)) f_i (1 - margin) at every t of it (Theorem 5.2K of
  :mod:`robocert.certifier.speed_map`). The bound and its cell per piece are
  kept (:attr:`Verification.speed_bound`, :attr:`Verification.speed_cell`).
* qddot_j = q_s,j u + q_ss,j x has d/ds = 3 q_ss,j u + q_sss,j x (q_sss
  constant on a spline piece): same Lipschitz bound.
* q'(t) in D' (eq. 5.14's interval D'): boxes of q' on every piece and their
  margin to the faces of D' (:mod:`robocert.planner.domain_margin`): proven for
  serial robots, estimated for closed chains unless ``manifold``
  (:class:`ManifoldBounds` of a proven domain certificate) proves the passive
  joints' boxes (:attr:`Verification.domain_margin_proven`).
* no singularity: det psi_q' keeps the sign of the robot's assembly mode at
  the samples; with ``manifold``, psi_q' is invertible everywhere on the
  manifold in D' (c1 is finite), so a trajectory proven to stay in D' meets
  no singularity.
* torques tau = a u + b x + c at both ends of every piece and between them
  (:mod:`robocert.planner.torque_bound`): proven when the box of states of the
  piece is proven, a torque limit is finite and the enclosure resolves every
  piece, else an estimate (:attr:`Verification.torque_proven`).

:func:`plan_path` times a path with toppra, verifies it, and when a limit
fails between grid points tightens that limit by the ratio found and times it
again, at most ``max_replans`` times, before raising a
:class:`~robocert.errors.PlanningError` subclass.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.errors import BranchSwitchError, LimitViolationError, PlanningError
from robocert.planner.dense import Dense, closed_chain_state, dense_samples, sigma_along
from robocert.planner.domain_margin import ManifoldBounds, domain_margin
from robocert.planner.paths import JointPath
from robocert.planner.speed_limit import interval_boxes
from robocert.planner.timing import (
    Limits,
    Timing,
    check_duration,
    parameterize,
    path_data,
    path_grid,
    uniform_timing,
)
from robocert.planner.torque_bound import (
    end_torques,
    torque_upper_estimated,
    torque_upper_proven,
)

__all__ = ["Dense", "ManifoldBounds", "Verification", "Failure", "Plan", "sigma_along",
           "closed_chain_state", "dense_samples", "verify", "plan_path", "solver_targets"]

_TIGHTEN = 1e-3
#: Relative reduction of the acceleration and torque limits handed to toppra on the
#: first pass: its LP solutions and its small reductions of x leave violations of
#: order 1e-6 relative at the grid points, which would otherwise cost a re-plan.
_SOLVER_MARGIN = 1e-4


@dataclass(frozen=True)
class Failure:
    """One failed check: constraint name, time (s), path parameter, bound found, limit."""

    constraint: str
    t: float
    s: float
    value: float
    limit: float

    @property
    def excess(self) -> float:
        return self.value - self.limit


@dataclass
class Verification:
    """Outcome of :func:`verify` (radians, seconds, N m).

    Attributes:
        qdot_norm_upper: proven upper bound of ||qdot(t)|| over the whole trajectory.
        qdot_norm_attained: largest ||qdot|| at the dense samples.
        velocity_upper, acceleration_upper: per-joint upper bounds (n,).
        torque_attained: per-joint max |tau| at the samples (n,).
        torque_upper: upper bound of |tau_j| over each piece, maxed (n,): proven when
            ``torque_proven``, else torque_attained plus a between-sample allowance.
        domain_margin_min: smallest distance of q'(t) to the faces of D' (rad/m;
            bound including the gaps), inf without a domain.
        domain_margin_proven: True when domain_margin_min is a proven lower bound
            (serial robots, no domain, or closed chains with ``manifold`` whose every
            piece is proven in D'); False when the curvature of sigma(q(s)) between
            samples is estimated from its end values
            (:mod:`robocert.planner.domain_margin`).
        det_psi_min: smallest |det psi_q'| at the samples (closed chains), else None.
        torque_proven: True when torque_upper rests on an interval enclosure over
            proven boxes of the trajectory's states (a finite torque limit and, for
            closed chains, the D' margin proven) that resolves every piece, False when
            it is an estimate on some piece.
        failures: the failed checks, worst first per constraint.
        n_samples: number of dense samples.
        speed_bound: with a speed map, the bound of ||qdot|| on every piece between
            dense samples (rad/s, (M-1,)), else None.
        speed_cell: with a speed map, the cell whose radius gives it ((M-1,), -1: none).
        qdot_norm_piece: with a speed map, the proven bound of ||qdot|| on every piece
            (rad/s, (M-1,)), else None.
        torque_unresolved: pieces the torque enclosure left unresolved
            (:func:`robocert.planner.torque_bound.torque_upper_proven`); when non-zero the
            whole path's torques between samples are estimated.
    """

    qdot_norm_upper: float
    qdot_norm_attained: float
    velocity_upper: np.ndarray
    acceleration_upper: np.ndarray
    torque_attained: np.ndarray
    torque_upper: np.ndarray
    domain_margin_min: float
    det_psi_min: float | None
    failures: list[Failure] = field(default_factory=list)
    n_samples: int = 0
    domain_margin_proven: bool = True
    torque_proven: bool = False
    speed_bound: np.ndarray | None = None
    speed_cell: np.ndarray | None = None
    qdot_norm_piece: np.ndarray | None = None
    torque_unresolved: int = 0

    @property
    def ok(self) -> bool:
        return not self.failures


def _piece_upper(fa: np.ndarray, fb: np.ndarray, lip: np.ndarray, h: np.ndarray) -> np.ndarray:
    """max of an L-Lipschitz function on [a, b]: at most (f(a) + f(b) + L h) / 2."""
    return 0.5 * (fa + fb + lip * h)


def _worst(name: str, upper: np.ndarray, limit: float, d: Dense) -> Failure | None:
    """A Failure at the worst piece if upper (per piece) exceeds limit."""
    k = int(np.argmax(upper))
    if not upper[k] > limit:
        return None
    return Failure(name, float(d.t[k]), float(d.s[k]), float(upper[k]), float(limit))


def verify(robot: Any, path: JointPath, timing: Timing, limits: Limits,
           domain: tuple[np.ndarray, np.ndarray] | None = None, subdivisions: int = 4,
           dense: Dense | None = None, manifold: ManifoldBounds | None = None,
           prove_torque: bool = True) -> tuple[Verification, Dense]:
    """Check the continuous trajectory against ``limits`` and D' (see the module docstring).

    Args:
        robot: the robot (``robot.fast``; closed chains also sigma pieces).
        path: the joint path.
        timing: its timing (toppra grid, x, u).
        limits: the limits to check (the original ones, not tightened targets).
        domain: (lower, upper) of q' (rad / m; -inf / inf for a coordinate without
            limits), or None.
        subdivisions: dense samples per toppra interval.
        dense: precomputed samples (recomputed when None).
        manifold: for closed chains, proven constants of the manifold in D' (from
            the domain certificate); they make the passive joints' D' margin, and
            with it the torque bound, proven.
        prove_torque: False to estimate the torques between samples even where an
            enclosure could be tried (a path whose enclosure left pieces unresolved).

    Returns:
        (Verification, Dense samples).

    Raises:
        BranchSwitchError: q' = sigma(q) leaves the branch, or det psi_q' changes sign.
        DomainExitError: a sample, or the estimate between samples, is outside D'.
        PlanningError: a spline knot of the path is not a grid point of the timing
            (the bounds need q_ss linear on every piece).
    """
    if not np.all(np.isin(path.knots, timing.s)):
        raise PlanningError("the timing's grid must contain every spline knot of the path "
                            "(robocert.planner.timing.path_grid)", constraint="grid")
    d = dense if dense is not None else dense_samples(robot, path, timing, subdivisions)
    h = np.diff(d.s)
    u = d.u[:-1]
    xa, xb = d.x[:-1], d.x[1:]
    xmax = np.maximum(xa, xb)
    qs_a, qs_b = d.qs[:-1], d.qs[1:]
    mss_j = np.maximum(np.abs(d.qss[:-1]), np.abs(d.qss[1:]))
    mid = 0.5 * (d.s[:-1] + d.s[1:])
    q3 = path(mid, 3)          # constant on a spline piece
    m3_j = np.abs(q3)
    failures: list[Failure] = []

    # ||qdot||_2
    na, nb = np.linalg.norm(qs_a, axis=1), np.linalg.norm(qs_b, axis=1)
    mss = np.maximum(np.linalg.norm(d.qss[:-1], axis=1), np.linalg.norm(d.qss[1:], axis=1))
    qn = 0.5 * (na + nb + h * mss)
    lip = 2.0 * qn * mss * xmax + 2.0 * qn ** 2 * np.abs(u)
    f_up = _piece_upper(na ** 2 * xa, nb ** 2 * xb, lip, h)
    vn_upper = np.sqrt(np.maximum(f_up, 0.0))
    vn_att = float(np.max(np.linalg.norm(d.dq, axis=1)))
    if np.isfinite(limits.v_norm):
        fail = _worst("qdot_norm", vn_upper, limits.v_norm, d)
        if fail:
            failures.append(fail)

    # per-joint velocity and acceleration
    qj = 0.5 * (np.abs(qs_a) + np.abs(qs_b) + h[:, None] * mss_j)
    lip_v = 2.0 * qj * mss_j * xmax[:, None] + 2.0 * qj ** 2 * np.abs(u)[:, None]
    v_up = np.sqrt(np.maximum(_piece_upper(qs_a ** 2 * xa[:, None], qs_b ** 2 * xb[:, None],
                                           lip_v, h[:, None]), 0.0))
    acc_a = np.abs(qs_a * u[:, None] + d.qss[:-1] * xa[:, None])
    acc_b = np.abs(qs_b * u[:, None] + d.qss[1:] * xb[:, None])
    lip_a = 3.0 * mss_j * np.abs(u)[:, None] + m3_j * xmax[:, None]
    a_up = _piece_upper(acc_a, acc_b, lip_a, h[:, None])
    for j in range(path.dof):
        for name, arr, lim in (("velocity", v_up, limits.velocity[j]),
                               ("acceleration", a_up, limits.acceleration[j])):
            if np.isfinite(lim):
                fail = _worst(f"{name}[{j + 1}]", arr[:, j], lim, d)
                if fail:
                    failures.append(fail)

    # the domain D' (a box of q' on every piece) and singularities
    low, up, margin, box_proven = domain_margin(robot, d, h, qn, path.dof, domain, manifold)
    speed_bound = speed_cell = None
    if limits.speed_limit is not None:
        # proven boxes of the actuated spline q(s) on the pieces (every robot)
        speed_bound, speed_cell = limits.speed_limit.box_bounds(
            *interval_boxes(d.s, d.q, d.qs, d.qss))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(vn_upper > speed_bound, vn_upper / speed_bound, 0.0)
        k = int(np.argmax(ratio))
        if ratio[k] > 1.0:
            failures.append(Failure("qdot_norm", float(d.t[k]), float(d.s[k]),
                                    float(vn_upper[k]), float(speed_bound[k])))
    det_min = None
    if d.det_psi is not None:
        ref_sign = np.sign(float(np.ravel(robot.det_psi_jac(robot.reference))[0]))
        bad = np.sign(d.det_psi) != ref_sign
        if bad.any():
            k = int(np.argmax(bad))
            raise BranchSwitchError(
                f"singular configuration on the path at t = {d.t[k]:.6g} s: det psi_q' = "
                f"{d.det_psi[k]:.3g} changes sign", constraint="singularity",
                where=float(d.t[k]), excess=float(abs(d.det_psi[k])))
        det_min = float(np.min(np.abs(d.det_psi)))

    # torques at both ends of every piece with the piece's own u (u jumps between toppra
    # intervals); between them an interval enclosure over the piece's box of states when
    # that box is proven and a torque limit is finite, else a curvature allowance
    tau_a, tau_b = end_torques(d)
    t_att = np.maximum(np.max(np.abs(tau_a), axis=0), np.max(np.abs(tau_b), axis=0))
    torque_proven = prove_torque and box_proven and bool(np.isfinite(limits.torque).any())
    unresolved = 0
    if torque_proven:
        t_up_k, resolved = torque_upper_proven(robot, d, h, low, up, mss_j, q3, tau_a,
                                               tau_b, limits.torque)
        unresolved = int(np.count_nonzero(~resolved))
        torque_proven = unresolved == 0
    if not torque_proven:  # no enclosure, or one too loose on some piece: estimate, say so
        t_up_k = torque_upper_estimated(d, tau_a, tau_b)
    for j in range(path.dof):
        if np.isfinite(limits.torque[j]):
            fail = _worst(f"torque[{j + 1}]", t_up_k[:, j], limits.torque[j], d)
            if fail:
                failures.append(fail)
    ver = Verification(float(np.max(vn_upper)), vn_att, np.max(v_up, axis=0),
                       np.max(a_up, axis=0), t_att, np.max(t_up_k, axis=0), margin, det_min,
                       failures, len(d.s), domain is None or box_proven, torque_proven,
                       speed_bound, speed_cell,
                       None if speed_bound is None else vn_upper, unresolved)
    return ver, d


@dataclass
class Plan:
    """A planned, verified trajectory (before sampling), and how it was obtained.

    Attributes:
        path: the joint path; timing: its timing; limits: the limits checked.
        verification: the checks of the final timing; dense: its dense samples.
        targets: the (possibly tightened) limits given to toppra last.
        replans: how many times the limits were tightened.
        t_min: minimum time under the targets (s); mode: "min_time" or "duration".
    """

    path: JointPath
    timing: Timing
    limits: Limits
    verification: Verification
    dense: Dense
    targets: Limits
    replans: int
    t_min: float
    mode: str

    @property
    def duration(self) -> float:
        return self.timing.duration


def _tighten(targets: Limits, failures: list[Failure]) -> Limits:
    vals = {"v_norm": targets.v_norm, "velocity": targets.velocity.copy(),
            "acceleration": targets.acceleration.copy(), "torque": targets.torque.copy(),
            "speed_limit": targets.speed_limit}
    for f in failures:
        ratio = f.limit / f.value * (1.0 - _TIGHTEN)
        if f.constraint == "qdot_norm":
            vals["v_norm"] *= ratio
            if targets.speed_limit is not None:
                vals["speed_limit"] = targets.speed_limit.scaled(ratio)
        else:
            name, j = f.constraint.rstrip("]").split("[")
            vals[name][int(j) - 1] *= ratio
    return Limits(**vals)


def solver_targets(limits: Limits) -> Limits:
    """The limits toppra is first given for ``limits``: the acceleration and torque
    bounds lowered by the solver's margin (the verification checks ``limits``)."""
    return limits.scaled(acceleration=1.0 - _SOLVER_MARGIN, torque=1.0 - _SOLVER_MARGIN)


def plan_path(robot: Any, path: JointPath, limits: Limits, *, mode: str = "min_time",
              duration: float | None = None, profile: str = "scaled",
              domain: tuple[np.ndarray, np.ndarray] | None = None, n_grid: int = 1000,
              subdivisions: int = 4, max_replans: int = 4,
              manifold: ManifoldBounds | None = None) -> Plan:
    """Time a path under ``limits`` and verify it in continuous time, re-planning if needed.

    Args:
        robot: serial or closed-chain robot.
        path: the joint path.
        limits: the limits the trajectory must satisfy.
        mode: ``"min_time"`` or ``"duration"``.
        duration: the requested duration (s) for ``mode="duration"``.
        profile: for ``"duration"``: ``"scaled"`` (the minimum-time timing slowed
            down uniformly, rest to rest) or ``"uniform"`` (constant path speed,
            as for periodic tracking; not re-timed).
        domain: (lower, upper) of q' (rad / m) that the trajectory must stay in.
        n_grid: toppra grid points (plus the spline knots).
        subdivisions: dense verification samples per toppra interval.
        max_replans: how often limits may be tightened after a failed check.
        manifold: proven constants of the manifold in D' (closed chains; see :func:`verify`).

    Raises:
        InfeasibleDurationError: the duration is below the minimum time.
        DomainExitError, BranchSwitchError: the path itself leaves D' / crosses
            a singularity (no timing can help).
        LimitViolationError: a limit still fails after ``max_replans`` re-plans
            (constraint, time and excess attached).
        PlanningError: bad mode or toppra finds no timing.
    """
    if mode not in ("min_time", "duration"):
        raise PlanningError(f"unknown mode {mode!r} (min_time, duration)", constraint="mode")
    if mode == "duration" and (duration is None or not duration > 0.0):
        raise PlanningError(f"mode 'duration' needs a duration > 0, got {duration!r}",
                            constraint="duration")
    if profile not in ("scaled", "uniform"):
        raise PlanningError(f"unknown profile {profile!r} (scaled, uniform)",
                            constraint="profile")
    s = path_grid(path, n_grid)
    data = path_data(path, s)
    targets = solver_targets(limits)
    failures: list[Failure] = []
    prove_torque = True
    for attempt in range(max_replans + 1):
        if mode == "duration" and profile == "uniform":
            timing = uniform_timing(s, float(duration))  # type: ignore[arg-type]
            t_min = float("nan")
        else:
            timing = parameterize(robot, path, data, targets)
            t_min = timing.duration
            if mode == "duration":
                timing = timing.scaled(check_duration(timing, float(duration)))  # type: ignore
        ver, dense = verify(robot, path, timing, limits, domain, subdivisions,
                            manifold=manifold, prove_torque=prove_torque)
        # an enclosure too loose to act on stays so for slower timings of the same path:
        # estimate from then on rather than tighten towards bounds it cannot resolve
        prove_torque = prove_torque and ver.torque_unresolved == 0
        if ver.ok:
            return Plan(path, timing, limits, ver, dense, targets, attempt, t_min, mode)
        failures = ver.failures
        for f in failures:
            if not np.isfinite(f.value):   # tightening cannot help an unbounded enclosure
                raise LimitViolationError(
                    f"{f.constraint} has no finite bound between the samples near t = "
                    f"{f.t:.6g} s, s = {f.s:.6g} (the interval enclosure diverges there)",
                    constraint=f.constraint, where=f.t, excess=f.excess)
        if profile == "uniform" and mode == "duration":
            break
        targets = _tighten(targets, failures)
    worst = max(failures, key=lambda f: f.excess / f.limit)
    raise LimitViolationError(
        f"{worst.constraint} exceeds its limit {worst.limit:.6g} by {worst.excess:.3g} "
        f"(bound {worst.value:.6g}) at t = {worst.t:.6g} s, s = {worst.s:.6g}"
        + ("" if profile == "uniform" and mode == "duration" else
           f", after {max_replans} re-plans"),
        constraint=worst.constraint, where=worst.t, excess=worst.excess)
