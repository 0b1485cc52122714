"""Certified trajectories for joint paths: :func:`plan`, the planner's entry point.

:func:`plan` takes the robot, one or more joint paths (legs, planned one after
the other, at rest at every corner as for pick and place, section 4.3 of the
Gunawardana thesis) and optionally a domain certificate, and returns a
:class:`~robocert.planner.plan_result.PlanResult`:

* the speed bound v_max on ||qdot|| (eq. 5.23: ||qdot|| <= r / T_i = r f_i;
  :func:`speed_bound`) is v_max when given, else r f_i, else the certificate's
  qdot_max, else ``limits.v_norm``. A real-time loop restarts from the previous
  iterate, so r is the certificate's r* when it has a valid restart block
  (:func:`robocert.certifier.domain.certified_rate`), else r of Theorem 5.2 as
  printed; v_max is proven when the certificate's c1 and c2 are proven and it
  covers restarts. A speed margin plans at (1 - margin) v_max, leaving room for
  tracking errors. With f_i and a certificate that carries a speed map
  (``speed_map``, :mod:`robocert.certifier.speed_map`) the bound is path-dependent,
  v_max(q) = L(q) f_i (1 - margin) (:mod:`robocert.planner.speed_limit`): toppra
  and the verification use it piece by piece, and ``v_max`` records the smallest
  bound the path used;
* D' is the certificate's box for closed chains and the joint limits for serial
  robots, each joint on its own (:func:`joint_limit_box`; a joint without
  limits is unbounded, the others keep theirs);
* a proven certificate (c1, r', zeta1) makes the passive joints' D' margin
  between samples, and with it the torque bound, proven
  (:class:`~robocert.planner.domain_margin.ManifoldBounds`);
* every leg is timed by toppra and verified in continuous time
  (:func:`robocert.planner.guarantee.plan_path`), then sampled
  (:func:`robocert.planner.trajectory.sample_plan`) and the legs joined;
* for comparison, the minimum time of the same legs by plain toppra under the same
  joint limits without the speed bound and without the continuous-time checks
  (:func:`plain_toppra_time`; ``t_plain_toppra``, min-time plans only): what the
  certificate's ||qdot|| <= r / T_i costs;
* the size of the run is bounded (:mod:`robocert.budget`): the dense
  verification samples, (gridpoints + spline knots) x subdivisions + 1 per leg,
  are counted before any leg is timed, and the trajectory samples,
  duration / sample_period + 1 per leg, once the legs are timed and before any
  is sampled; either above its limit (``max_dense_samples``, ``max_samples``)
  is refused with an :class:`~robocert.errors.InputError` giving the estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from robocert.budget import (
    PLAN_MAX_DENSE_SAMPLES,
    PLAN_MAX_SAMPLES,
    Limit,
    default_limit,
    dense_bytes_per_sample,
    number_text,
    responsible_field,
    trajectory_bytes_per_sample,
)
from robocert.certifier.domain import certificate_proven, certified_rate
from robocert.errors import CertificateError, InputError, PlanningError
from robocert.planner.guarantee import ManifoldBounds, Plan, plan_path
from robocert.planner.optimal import OptimalRequest, plan_optimal
from robocert.planner.paths import JointPath
from robocert.planner.plan_result import PlanResult, speed_map_summary
from robocert.planner.speed_limit import V_MAX_FROM_SPEED_MAP, SpeedLimit
from robocert.planner.timing import (
    Limits,
    limits_from_robot,
    parameterize,
    path_data,
    path_grid,
)
from robocert.planner.trajectory import concatenate, sample_plan
from robocert.progress import Progress

__all__ = ["plan", "SpeedBound", "speed_bound", "joint_limit_box", "certificate_dict",
           "V_MAX_FROM_CERTIFICATE", "dense_sample_count", "trajectory_sample_count"]

#: Values of ``v_max_from`` for a speed bound read from a domain certificate.
V_MAX_FROM_CERTIFICATE = ("r * f_i", "r* * f_i", "certificate qdot_max", V_MAX_FROM_SPEED_MAP)


@dataclass(frozen=True)
class _Timed:
    """A stand-in for a plan of known duration (s), for counting its samples."""

    duration: float


@dataclass(frozen=True)
class SpeedBound:
    """The bound on ||qdot|| a plan is made for, and what it rests on.

    Attributes:
        v_max: the bound after the speed margin (rad/s; inf when none); with a speed
            map the smallest bound of its cells, min R(K) f_i (1 - margin), which holds
            everywhere in D'.
        v_from: where it comes from (see :class:`~robocert.planner.plan_result.PlanResult`).
        v_max_proven: it rests on a proven r that covers the loop's restarts (None:
            not from a certificate).
        r_proven: the certificate's c1 and c2 are proven (None: no certificate).
        restarts: the certificate has a valid restart block (r*, m*).
        speed_limit: the path-dependent bound L(q) f_i (1 - margin) of the
            certificate's speed map (None without one).
    """

    v_max: float
    v_from: str
    v_max_proven: bool | None
    r_proven: bool | None
    restarts: bool
    speed_limit: SpeedLimit | None = None


def certificate_dict(certificate: Any) -> dict[str, Any]:
    """A domain certificate as its certificate.json dict ({} for None).

    Raises:
        CertificateError: neither a dict nor an object with ``to_dict()``.
    """
    if certificate is None:
        return {}
    if hasattr(certificate, "to_dict"):
        certificate = certificate.to_dict()
    if not isinstance(certificate, dict):
        raise CertificateError(f"a domain certificate must be a dict or have to_dict(), got "
                               f"{type(certificate).__name__}")
    return certificate


def speed_bound(cert: dict[str, Any], *, v_max: float | None = None, f_i: float | None = None,
                speed_margin: float = 0.0, v_norm: float = math.inf,
                certificate_source: str = "certificate") -> SpeedBound:
    """v_max on ||qdot|| (eq. 5.23): ``v_max``, else r f_i, else the certificate's
    qdot_max, else ``v_norm``; times 1 - ``speed_margin``. With ``f_i`` and a
    certificate with a ``speed_map`` block: the map's L(q) f_i (1 - speed_margin)
    (``speed_limit``; ``v_max`` its smallest value over D', ``v_from`` "speed map").

    Args:
        cert: the domain certificate as a dict ({} when there is none).
        v_max: a bound given directly (rad/s).
        f_i: the real-time loop's initiation frequency (Hz): v_max = r f_i.
        speed_margin: fraction of v_max kept for tracking errors, in [0, 1).
        v_norm: the bound used when nothing else gives one (rad/s).
        certificate_source: where the certificate was read from (for messages).

    Raises:
        PlanningError: both v_max and f_i given, f_i without a certificate, v_max or
            f_i not > 0, or the margin outside [0, 1).
        CertificateError: the certificate's r or qdot_max is missing or null while
            c2 is not 0 (:func:`robocert.certifier.domain.certified_rate`).
    """
    if v_max is not None and f_i is not None:
        raise PlanningError("give either v_max or f_i, not both", constraint="v_max")
    for name, val in (("v_max", v_max), ("f_i", f_i)):
        if val is not None and not val > 0.0:
            raise PlanningError(f"{name} must be > 0, got {val}", constraint=name)
    if not 0.0 <= speed_margin < 1.0:
        raise PlanningError(f"speed_margin must be in [0, 1), got {speed_margin}",
                            constraint="speed_margin")
    # the real-time loop restarts from the previous iterate: r* when the certificate
    # covers that (robocert.certifier.domain.restart_radii), else r of Theorem 5.2 as printed
    restarts = bool((cert.get("restart") or {}).get("valid"))
    limit = None
    if v_max is not None:
        bound, v_from = float(v_max), "plan.v_max"
    elif f_i is not None:
        if not cert:
            raise PlanningError("f_i needs a domain certificate (closed-chain robot) for r",
                                constraint="f_i")
        bound = certified_rate(cert, "r", certificate_source, restarts=True) * float(f_i)
        v_from = "r* * f_i" if restarts else "r * f_i"
        limit = SpeedLimit.from_certificate(cert, float(f_i), speed_margin, restarts)
        if limit is not None:
            bound, v_from = float(limit.radii().min()) * float(f_i), V_MAX_FROM_SPEED_MAP
    elif cert:
        bound = certified_rate(cert, "qdot_max", certificate_source, restarts=True)
        v_from = "certificate qdot_max"
    elif math.isfinite(v_norm):
        bound, v_from = float(v_norm), "limits.v_norm"
    else:
        bound, v_from = math.inf, "none"
    bound *= 1.0 - speed_margin
    # v_max is proven when it comes from a certificate whose c1, c2 (hence r) are proven;
    # a v_max given directly is the user's number (None: nothing to prove)
    # ... and covers the real-time loop only with a valid restart block (r*, m*)
    r_proven = certificate_proven(cert) if cert else None
    v_max_proven = bool(r_proven and restarts) if v_from in V_MAX_FROM_CERTIFICATE else None
    return SpeedBound(bound, v_from, v_max_proven, r_proven, restarts, limit)


def joint_limit_box(robot: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """D' of a serial robot: its joint limits, joint by joint (-inf / inf for a joint
    without limits), or None when no joint has any."""
    lo = np.asarray(robot.lower, dtype=float)
    hi = np.asarray(robot.upper, dtype=float)
    if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        return None
    return lo, hi


def _certificate_domain(cert: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    dom = cert.get("domain")
    if "r" not in cert or not isinstance(dom, dict) or "lower" not in dom or "upper" not in dom:
        field = "r" if "r" not in cert else "domain"
        raise CertificateError(f"not a domain certificate: field '{field}' is missing or has "
                               "no 'lower' and 'upper'")
    return np.asarray(dom["lower"], dtype=float), np.asarray(dom["upper"], dtype=float)


def _limit(value: float | Limit | None, key: str, default: float) -> Limit:
    if isinstance(value, Limit):
        return value
    if value is None:
        return default_limit(key, default, "robocert.planner.plan")
    return Limit(float(value), key, "robocert.planner.plan", "", {}, InputError,
                 f"pass a larger {key}=")


def dense_sample_count(legs: list[JointPath], gridpoints: int, subdivisions: int) -> int:
    """Dense verification samples of a plan: (gridpoints + knots) x subdivisions + 1 per
    leg (an upper bound: knots on the uniform grid are counted once)."""
    return sum((gridpoints + len(p.knots)) * subdivisions + 1 for p in legs)


def trajectory_sample_count(durations: list[float], sample_period: float) -> float:
    """Samples of the trajectory: floor(T / sample_period) + 2 per leg of duration T
    (the end point included; a float, it may be beyond any integer type)."""
    return float(sum(math.floor(d / sample_period) + 2 for d in durations))


def _check_dense(limit: Limit, robot: Any, legs: list[JointPath], gridpoints: int,
                 subdivisions: int) -> None:
    count = dense_sample_count(legs, gridpoints, subdivisions)
    fld = responsible_field(limit.origins, ("gridpoints", "subdivisions"))
    leg_text = f"{len(legs)} leg" + ("s" if len(legs) != 1 else "")
    limit.check(count, fld, f"gridpoints = {gridpoints} with subdivisions = {subdivisions} "
                            f"on {leg_text}", "dense verification samples",
                dense_bytes_per_sample(robot.n, getattr(robot, "n_full", robot.n)))


def _check_samples(limit: Limit, robot: Any, plans: list[Any], sample_period: float,
                   mode: str) -> None:
    """Refuse trajectory samples above ``limit`` (``plans``: objects with a duration)."""
    durations = [p.duration for p in plans]
    count = trajectory_sample_count(durations, sample_period)
    blame = ("sample_period", "duration") if mode == "duration" else ("sample_period",)
    fld = responsible_field(limit.origins, blame)
    limit.check(count, fld, f"sample_period = {number_text(sample_period)} s over the "
                            f"{number_text(float(f'{sum(durations):.4g}'))} s trajectory",
                "samples",
                trajectory_bytes_per_sample(robot.n, getattr(robot, "n_full", robot.n)))


def plain_toppra_time(robot: Any, legs: list[JointPath], limits: Limits,
                      gridpoints: int) -> float | None:
    """Total minimum time of ``legs`` (s), each from rest to rest, by toppra alone under
    ``limits`` without a bound on ||qdot|| (``v_norm`` and a speed map dropped, the
    per-joint velocity, acceleration and torque limits kept), on the planner's grid,
    without verification between grid points or re-plans; None when toppra finds no
    timing or nothing limits the speed."""
    free = replace(limits, v_norm=math.inf, speed_limit=None)
    total = 0.0
    for leg in legs:
        try:
            total += parameterize(robot, leg, path_data(leg, path_grid(leg, gridpoints)),
                                  free).duration
        except PlanningError:
            return None
    return total


def plan(robot: Any, paths: JointPath | list[JointPath], *, certificate: Any = None,
         limits: Limits | None = None, v_max: float | None = None, f_i: float | None = None,
         speed_margin: float = 0.0, mode: str = "min_time", duration: float | None = None,
         profile: str = "scaled", domain: tuple[np.ndarray, np.ndarray] | None = None,
         gridpoints: int = 1000, subdivisions: int = 4, replans: int = 4,
         sample_period: float = 1e-3, path_kind: str = "joint",
         certificate_source: str = "certificate", max_samples: float | Limit | None = None,
         max_dense_samples: float | Limit | None = None) -> PlanResult:
    """Plan, verify and sample a trajectory along ``paths`` (see the module docstring).

    Args:
        robot: serial or closed-chain robot.
        paths: the joint path, or the legs in order (each starts where the previous
            one ends).
        certificate: the domain certificate of a closed chain (its certificate.json
            dict, or an object with ``to_dict()``), or None.
        limits: per-joint velocity, acceleration and torque limits (default: the
            robot file's, :func:`robocert.planner.timing.limits_from_robot`); its
            ``v_norm`` is the speed bound only when nothing else gives one.
        v_max, f_i, speed_margin: the speed bound (:func:`speed_bound`).
        mode: ``"min_time"`` or ``"duration"`` (total ``duration`` in s).
        profile: for ``"duration"``: ``"scaled"`` (the minimum-time timing slowed
            down, rest to rest; legs in proportion to their minimum times) or
            ``"uniform"`` (constant path speed; legs in proportion to their lengths).
        domain: (lower, upper) of q' (rad / m); default: the certificate's D', or
            the joint limits of a serial robot (:func:`joint_limit_box`).
        gridpoints: toppra grid points; subdivisions: dense checks per interval;
            replans: how often limits may be tightened after a failed check.
        sample_period: spacing of the samples of the trajectory (s).
        path_kind: the kind of path, recorded in the summary (``"joint"``,
            ``"circle"``, ``"segments"``).
        certificate_source: where the certificate was read from (for messages).
        max_samples, max_dense_samples: the most trajectory samples and dense
            verification samples (all legs), as numbers or
            :class:`robocert.budget.Limit` objects that name the task file (default:
            :data:`robocert.budget.PLAN_MAX_SAMPLES`,
            :data:`robocert.budget.PLAN_MAX_DENSE_SAMPLES`, scaled by
            ``ROBOCERT_BUDGET_SCALE``).

    Returns:
        The trajectory and its summary (``source``, ``task`` and ``plots`` empty:
        they belong to the task and the figures).

    Raises:
        PlanningError: bad arguments, or a subclass from
            :func:`robocert.planner.guarantee.plan_path` (the path leaves D',
            crosses a singularity, or a limit fails after the re-plans).
        CertificateError: the certificate lacks r, D' or a readable r / qdot_max.
        InputError: the dense samples or the trajectory samples exceed their limit
            (a :class:`~robocert.errors.TaskFileError` naming the task file for limits
            read from a [plan] section).
    """
    if isinstance(paths, OptimalRequest):
        # a free path (start, goal): collocation, under the same speed bound, D' and limits
        cert = certificate_dict(certificate)
        base = limits if limits is not None else limits_from_robot(robot)
        speed = speed_bound(cert, v_max=v_max, f_i=f_i, speed_margin=speed_margin,
                            v_norm=base.v_norm, certificate_source=certificate_source)
        if domain is None and cert:
            domain = _certificate_domain(cert)
        elif domain is None and not hasattr(robot, "n_full"):
            domain = joint_limit_box(robot)
        return plan_optimal(
            robot, paths, limits=replace(base, v_norm=speed.v_max), speed=speed, cert=cert,
            domain=domain, mode=mode, duration=duration, subdivisions=subdivisions,
            replans=replans, sample_period=sample_period, path_kind="optimal",
            f_i=None if f_i is None else float(f_i), speed_margin=float(speed_margin),
            max_samples=_limit(max_samples, "max_samples", PLAN_MAX_SAMPLES),
            max_dense_samples=_limit(max_dense_samples, "max_dense_samples",
                                     PLAN_MAX_DENSE_SAMPLES))
    legs = [paths] if isinstance(paths, JointPath) else list(paths)
    if not legs:
        raise PlanningError("no path to plan", constraint="path")
    if mode not in ("min_time", "duration"):
        raise PlanningError(f"unknown mode {mode!r} (min_time, duration)", constraint="mode")
    if profile not in ("scaled", "uniform"):
        raise PlanningError(f"unknown profile {profile!r} (scaled, uniform)",
                            constraint="profile")
    if mode == "duration" and (duration is None or not duration > 0.0):
        raise PlanningError(f"mode 'duration' needs a duration > 0, got {duration!r}",
                            constraint="duration")
    sample_limit = _limit(max_samples, "max_samples", PLAN_MAX_SAMPLES)
    _check_dense(_limit(max_dense_samples, "max_dense_samples", PLAN_MAX_DENSE_SAMPLES),
                 robot, legs, gridpoints, subdivisions)
    if mode == "duration":
        _check_samples(sample_limit, robot, [_Timed(float(duration))],
                       sample_period, mode)
    cert = certificate_dict(certificate)
    if cert and domain is None:
        domain = _certificate_domain(cert)
    elif domain is None and not hasattr(robot, "n_full"):
        domain = joint_limit_box(robot)
    base = limits if limits is not None else limits_from_robot(robot)
    speed = speed_bound(cert, v_max=v_max, f_i=f_i, speed_margin=speed_margin,
                        v_norm=base.v_norm, certificate_source=certificate_source)
    # a speed map bounds ||qdot|| piece by piece (Limits.speed_limit), not by one number
    limits = (replace(base, v_norm=speed.v_max) if speed.speed_limit is None
              else replace(base, v_norm=math.inf, speed_limit=speed.speed_limit))
    opts = {"domain": domain, "manifold": ManifoldBounds.from_certificate(cert),
            "n_grid": gridpoints, "subdivisions": subdivisions, "max_replans": replans}
    steps = len(legs) * (3 if mode == "duration" else 2)
    with Progress(steps, "plan") as bar:
        plans: list[Plan] = []
        for k, p in enumerate(legs):
            plans.append(plan_path(robot, p, limits, **opts))
            bar.update(note=f"leg {k + 1}: timed, verified")
        t_min = sum(p.duration for p in plans)
        if mode == "duration":
            total = float(duration)  # type: ignore[arg-type]
            length = sum(q.path.path_interval[1] for q in plans)
            timed = []
            for k, p in enumerate(plans):
                timed.append(plan_path(robot, p.path, limits, mode="duration",
                                       profile=profile,
                                       duration=total * (p.duration / t_min
                                                         if profile == "scaled"
                                                         else p.path.path_interval[1] / length),
                                       **opts))
                bar.update(note=f"leg {k + 1}: re-timed")
            plans = timed
        _check_samples(sample_limit, robot, plans, sample_period, mode)
        parts = []
        for k, p in enumerate(plans):
            parts.append(sample_plan(robot, p, sample_period, domain))
            bar.update(note=f"leg {k + 1}: sampled")
    traj = concatenate(parts)
    vers = [p.verification for p in plans]
    dets = [v.det_psi_min for v in vers]
    restart = cert.get("restart") or {}
    smap = None if speed.speed_limit is None else speed_map_summary(plans, speed.speed_limit)
    return PlanResult(
        source=None, task=None, robot=robot.name, path=path_kind, legs=len(plans), mode=mode,
        profile=profile if mode == "duration" else None,
        duration=sum(p.duration for p in plans), t_min=t_min,
        v_max=speed.v_max if smap is None else smap["v_max_min"], v_max_from=speed.v_from,
        speed_margin=float(speed_margin),
        v_max_proven=speed.v_max_proven, r=cert.get("r"), r_restart=restart.get("r"),
        r_proven=speed.r_proven, f_i=None if f_i is None else float(f_i),
        qdot_norm_max=max(v.qdot_norm_upper for v in vers),
        qdot_norm_attained=max(v.qdot_norm_attained for v in vers),
        domain_margin_min=min(v.domain_margin_min for v in vers),
        domain_margin_proven=all(v.domain_margin_proven for v in vers),
        torque_max=np.max([v.torque_attained for v in vers], axis=0),
        torque_upper=np.max([v.torque_upper for v in vers], axis=0),
        torque_upper_proven=all(v.torque_proven for v in vers),
        torque_limit=limits.torque,
        acceleration_max=np.max([v.acceleration_upper for v in vers], axis=0),
        det_psi_min=None if dets[0] is None else min(dets),
        replans=[p.replans for p in plans], verified=all(v.ok for v in vers),
        n_dense_samples=sum(v.n_samples for v in vers), trajectory=traj, plans=plans,
        speed_map=smap,
        t_plain_toppra=plain_toppra_time(robot, legs, base, gridpoints)
        if mode == "min_time" else None)
