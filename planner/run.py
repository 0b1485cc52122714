"""``robocert plan TASK --out DIR``: a certified trajectory for the task's [plan] section.

The [plan] section (angles in degrees, lengths in metres, times in seconds)::

    [plan]
    path = "circle"            # "circle", "segments" (end effector) or "joint" (via-points)
    center = [0.1524, 0.254]   # circle: centre (m), radius (m), plane normal,
    radius = 0.0762            #   start angle (deg; -90 = bottom), turns, clockwise
    start_angle = -90.0
    # points = [[x, y], ...]   # segments: end-effector points (m), or
    # points_q = [[q1, q2], ...]   #   actuated configurations (deg) mapped by sigma
    # via = [[...], ...]       # joint: via-points of the actuated joints (deg)
    mode = "min_time"          # or "duration" with duration = 0.5 and
    profile = "scaled"         #   "scaled" (rest to rest) or "uniform" (constant speed)
    f_i = 1000.0               # Hz: v_max = r* f_i = r* / T_i (eq. 5.23 for a loop that
                               #   restarts from the previous iterate; r f_i when the
                               #   certificate has no valid restart block); or v_max
                               #   (rad/s); default: qdot_max of the domain certificate
    velocity_max = [..]        # optional per-joint overrides of the robot file (deg/s),
    acceleration_max = [..]    #   (deg/s^2), motor_torque_max (N m) and gear_ratio
    gridpoints = 1000          # toppra grid; subdivisions = 4 dense checks per interval
    sample_period = 0.001      # s, spacing of the written samples
    speed_margin = 0.0         # plan at (1 - margin) v_max, leaving room for tracking
                               #   errors: eq. 5.23 bounds the actual ||qdot||

Segments are planned leg by leg, at rest at every corner (pick and place,
section 4.3 of the Gunawardana thesis). Closed-chain robots take D' and r from
DIR/certificate.json, computing the certificate first when it is missing; a
certificate found there must have been computed for this task's robot file and
[certify]/[domain] settings (its ``source`` block, :mod:`robocert.provenance`),
else the plan is refused. Serial robots use their joint limits as the box.
plan.json records whether r, hence v_max, is proven (``r_proven``,
``v_max_proven``), whether the D' margin is (``domain_margin_proven``) and
whether the torque bound between samples is (``torque_upper_proven``).

Writes trajectory.npz (t, q, dq, ddq, q_full, dq_full, ee; SI units and
radians), trajectory.csv, plan.json and trajectory_*.png.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from certifier.domain import certificate_proven, certified_rate
from planner.guarantee import ManifoldBounds, Plan, plan_path
from planner.paths import JointPath, circle, segment, via_points
from planner.timing import Limits, actuated_links, limits_from_robot
from planner.trajectory import Trajectory, sample_plan
from robocert.errors import BranchSwitchError, TaskFileError
from robocert.io import append_report_section, read_json, write_json
from robocert.provenance import check_source, source_block

__all__ = ["PLAN_KEYS", "run", "report_section", "build_paths", "read_limits", "domain_and_rate",
           "concatenate"]

PLAN_KEYS = ("path", "center", "radius", "normal", "start_angle", "turns", "clockwise",
             "points", "points_q", "via", "mode", "duration", "profile", "f_i", "v_max",
             "velocity_max", "acceleration_max", "motor_torque_max", "gear_ratio",
             "gridpoints", "subdivisions", "replans", "sample_period", "ik_samples",
             "speed_margin")

#: Task sections a plan depends on (its ``source`` block, checked by the simulator).
PLAN_SECTIONS = ("certify", "domain", "plan")


def _is_closed(robot: Any) -> bool:
    return hasattr(robot, "n_full")


def _matrix(reader: Any, fld: str, width: int) -> np.ndarray:
    raw = reader.table.get(fld)
    if not isinstance(raw, list) or len(raw) < 2 or not all(isinstance(r, list) for r in raw):
        raise reader.fail(fld, f"expected a list of at least 2 points of {width} numbers")
    arr = reader.vector(fld, (width * len(raw),)).reshape(len(raw), width)
    return arr


def build_paths(robot: Any, reader: Any, ik: Any = None) -> list[JointPath]:
    """The joint path(s) of the [plan] section: one per leg.

    Raises:
        TaskFileError: bad or missing fields.
        UnreachablePathError, BranchSwitchError: see :mod:`planner.ik`.
    """
    kind = reader.string("path", choices=("circle", "segments", "joint"))
    n = robot.n
    if kind == "joint":
        jp = via_points(_matrix(reader, "via", n), degrees=True)
        if _is_closed(robot):
            from planner.ik import attach_full

            jp = attach_full(robot, jp)
        return [jp]
    if not _is_closed(robot):
        raise reader.fail("path", "end-effector paths need a closed-chain robot; use "
                                  "path = \"joint\" with via-points")
    from planner.ik import ClosedChainIK

    ik = ik or ClosedChainIK(robot)
    samples = reader.integer("ik_samples", 0, minimum=0)
    if kind == "circle":
        center = reader.vector("center", (2, 3))
        normal = reader.vector("normal", 3) if reader.has("normal") else (0.0, 0.0, 1.0)
        cart = circle(center, reader.number("radius", positive=True), normal,
                      math.radians(reader.number("start_angle", -90.0)),
                      reader.number("turns", 1.0, positive=True),
                      reader.boolean("clockwise", False))
        return [ik.joint_path(cart, samples)[0]]
    if reader.has("points") == reader.has("points_q"):
        raise reader.fail("points", "give exactly one of 'points' (m) and 'points_q' (deg)")
    if reader.has("points"):
        raw = reader.table["points"]
        width = len(raw[0]) if isinstance(raw, list) and raw and isinstance(raw[0], list) else 2
        pts = _matrix(reader, "points", width)
        starts: list[np.ndarray | None] = [None] * (len(pts) - 1)
    else:
        qfs = [robot.sigma(q).q_full for q in np.radians(_matrix(reader, "points_q", n))]
        pts = np.array([robot.end_effector(qf) for qf in qfs])
        starts = list(qfs[:-1])
    legs = [ik.joint_path(segment(a, b), samples, st)[0]
            for a, b, st in zip(pts[:-1], pts[1:], starts, strict=True)]
    if reader.has("points_q"):
        for k, leg in enumerate(legs):
            end = leg.full(leg.path_interval[1])
            goal = qfs[k + 1]
            if np.max(np.abs(end - goal)) > 1e-6:
                raise BranchSwitchError(
                    f"segment {k + 1} ends at q' = {np.degrees(end).round(3).tolist()} deg, "
                    f"not at the configuration given, {np.degrees(goal).round(3).tolist()} "
                    "deg: the two are in different working modes, and a straight end-effector "
                    "segment cannot change it (plan it in joint space: path = \"joint\")",
                    constraint="branch", where=k + 1, excess=float(np.max(np.abs(end - goal))))
    return legs


def read_limits(robot: Any, reader: Any, v_max: float) -> Limits:
    """Per-joint limits from the robot file with the [plan] overrides (file units -> SI)."""
    links = actuated_links(robot)
    n = len(links)
    scale = np.array([math.pi / 180.0 if link.revolute else 1.0 for link in links])

    def opt(fld: str) -> np.ndarray | None:
        return reader.vector(fld, n) if reader.has(fld) else None

    vel, acc = opt("velocity_max"), opt("acceleration_max")
    motor, gear = opt("motor_torque_max"), opt("gear_ratio")
    for fld, arr in (("velocity_max", vel), ("acceleration_max", acc),
                     ("motor_torque_max", motor), ("gear_ratio", gear)):
        if arr is not None and np.any(arr <= 0.0):
            raise reader.fail(fld, f"must be > 0, got {arr.tolist()}")
    torque = None
    if motor is not None or gear is not None:
        motor = motor if motor is not None else np.array(
            [np.inf if link.motor_torque_max is None else link.motor_torque_max
             for link in links])
        gear = gear if gear is not None else np.array([link.gear_ratio for link in links])
        torque = motor * gear
    return limits_from_robot(robot, v_max, None if vel is None else vel * scale,
                             None if acc is None else acc * scale, torque)


def domain_and_rate(robot: Any, task: Any, stage_dir: Path,
                    dest_dir: Path) -> tuple[tuple[np.ndarray, np.ndarray] | None, dict[str, Any]]:
    """(D' as (lower, upper) or None, certificate dict) for the robot of ``task``.

    Closed chains read ``dest_dir/certificate.json``, or certify the task's
    [domain] first (and write certificate.json, with its ``source`` block, into
    ``stage_dir``).

    Raises:
        CertificateError: the certificate in ``dest_dir`` was computed for another
            robot file or other [certify]/[domain] settings (see
            :func:`robocert.provenance.check_source`).
        TaskFileError: the file is not a domain certificate.
    """
    if not _is_closed(robot):
        lo, hi = robot.lower, robot.upper
        dom = (lo, hi) if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) else None
        return dom, {}
    cert_path = Path(dest_dir) / "certificate.json"
    if cert_path.is_file():
        cert = read_json(cert_path)
        check_source(cert, task, cert_path)
    else:
        from certifier import domain as cd

        cert = cd.run(robot, task, Path(stage_dir))  # certificate.json, report.md, PNG
    if "r" not in cert or "domain" not in cert:
        raise TaskFileError(cert_path, "", "r", "not a domain certificate (no 'r' or 'domain')")
    dom = (np.asarray(cert["domain"]["lower"], dtype=float),
           np.asarray(cert["domain"]["upper"], dtype=float))
    return dom, cert


def concatenate(parts: list[Trajectory]) -> Trajectory:
    """Legs one after the other in time (each starts where the previous one stops)."""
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
                      first.v_max, first.lower, first.upper, first.names)


def run(robot: Any, task: Any, stage_dir: Path, dest_dir: Path) -> dict[str, Any]:
    """Plan, verify and write the trajectory of ``task`` (see the module docstring)."""
    reader = task.reader("plan")
    if not task.has("plan"):
        raise reader.fail("path", "missing [plan] section (see examples/tasks/rpdr_circle.toml)")
    reader.check_keys(PLAN_KEYS, ("path",))
    stage_dir = Path(stage_dir)
    domain, cert = domain_and_rate(robot, task, stage_dir, dest_dir)
    cert_src = Path(dest_dir) / "certificate.json"
    if reader.has("v_max") and reader.has("f_i"):
        raise reader.fail("v_max", "give either v_max or f_i, not both")
    # the real-time loop restarts from the previous iterate: r* when the certificate
    # covers that (certifier.domain.restart_radii), else r of Theorem 5.2 as printed
    restarts = bool((cert.get("restart") or {}).get("valid"))
    if reader.has("v_max"):
        v_max, v_from = reader.number("v_max", positive=True), "plan.v_max"
    elif reader.has("f_i"):
        if not cert:
            raise reader.fail("f_i", "needs a domain certificate (closed-chain robot) for r")
        v_max = (certified_rate(cert, "r", cert_src, restarts=True)
                 * reader.number("f_i", positive=True))
        v_from = "r* * f_i" if restarts else "r * f_i"
    elif cert:
        v_max = certified_rate(cert, "qdot_max", cert_src, restarts=True)
        v_from = "certificate qdot_max"
    else:
        v_max, v_from = math.inf, "none"
    margin = reader.number("speed_margin", 0.0, nonnegative=True)
    if margin >= 1.0:
        raise reader.fail("speed_margin", f"must be < 1, got {margin}")
    v_max *= 1.0 - margin
    # v_max is proven when it comes from a certificate whose c1, c2 (hence r) are proven;
    # a v_max given in [plan] is the user's number (None: nothing to prove)
    # ... and covers the real-time loop only with a valid restart block (r*, m*)
    r_proven = certificate_proven(cert) if cert else None
    v_max_proven = (bool(r_proven and restarts)
                    if v_from in ("r * f_i", "r* * f_i", "certificate qdot_max") else None)
    limits = read_limits(robot, reader, v_max)
    mode = reader.string("mode", "min_time", ("min_time", "duration"))
    profile = reader.string("profile", "scaled", ("scaled", "uniform"))
    duration = reader.number("duration", positive=True) if mode == "duration" else None
    # a proven certificate (c1, r', zeta1) makes the passive joints' D' margin between
    # samples, and with it the torque bound, proven (planner.guarantee.verify)
    opts = {"domain": domain, "manifold": ManifoldBounds.from_certificate(cert),
            "n_grid": reader.integer("gridpoints", 1000, minimum=10),
            "subdivisions": reader.integer("subdivisions", 4, minimum=1),
            "max_replans": reader.integer("replans", 4, minimum=0)}
    dt = reader.number("sample_period", 1e-3, positive=True)
    paths = build_paths(robot, reader)
    plans: list[Plan] = [plan_path(robot, p, limits, **opts) for p in paths]
    t_min = sum(p.duration for p in plans)
    if duration is not None:
        plans = [plan_path(robot, p.path, limits, mode="duration", profile=profile,
                           duration=duration * (p.duration / t_min if profile == "scaled"
                                                else p.path.path_interval[1]
                                                / sum(q.path.path_interval[1] for q in plans)),
                           **opts) for p in plans]
    traj = concatenate([sample_plan(robot, p, dt, domain) for p in plans])
    traj.save_npz(stage_dir / "trajectory.npz")
    traj.save_csv(stage_dir / "trajectory.csv")
    pngs = traj.plot(stage_dir)
    vers = [p.verification for p in plans]
    summary = {
        "source": source_block(task, PLAN_SECTIONS),
        "task": task.source, "robot": robot.name, "path": reader.string("path"),
        "legs": len(plans), "mode": mode, "profile": profile if mode == "duration" else None,
        "duration": sum(p.duration for p in plans), "t_min": t_min,
        "v_max": v_max, "v_max_from": v_from, "speed_margin": margin,
        "v_max_proven": v_max_proven,
        "r": cert.get("r"), "r_restart": (cert.get("restart") or {}).get("r"),
        "r_proven": r_proven, "f_i": reader.optional_number("f_i"),
        "qdot_norm_max": max(v.qdot_norm_upper for v in vers),
        "qdot_norm_attained": max(v.qdot_norm_attained for v in vers),
        "domain_margin_min": min(v.domain_margin_min for v in vers),
        "domain_margin_proven": all(v.domain_margin_proven for v in vers),
        "torque_max": np.max([v.torque_attained for v in vers], axis=0),
        "torque_upper": np.max([v.torque_upper for v in vers], axis=0),
        "torque_upper_proven": all(v.torque_proven for v in vers),
        "torque_limit": limits.torque,
        "acceleration_max": np.max([v.acceleration_upper for v in vers], axis=0),
        "det_psi_min": None if vers[0].det_psi_min is None
        else min(v.det_psi_min for v in vers),
        "replans": [p.replans for p in plans],
        "verified": all(v.ok for v in vers),
        "n_dense_samples": sum(v.n_samples for v in vers),
        "units": "rad, rad/s, s, N m",
        "notes": ["qdot_norm_max is a proven bound over continuous time; qdot_norm_attained "
                  "the largest sampled value; torque_max is sampled; torque_upper bounds "
                  "|tau| between the samples: proven (an interval bound of d^2 tau / ds^2) "
                  "when torque_upper_proven is true (a finite torque limit, and for closed "
                  "chains a proven c1), else the samples plus a curvature estimate",
                  "domain_margin_min is a proven bound when domain_margin_proven is true "
                  "(serial robots; closed chains whose certificate proves c1, which bounds "
                  "the passive joints' speed along the path); otherwise the curvature of "
                  "sigma(q(s)) between dense samples is estimated from its exact values at "
                  "the samples",
                  "v_max_proven: v_max comes from a certificate whose r is a proven bound "
                  "(null: v_max was given in [plan] or there is no certificate)"],
        "plots": [p.name for p in pngs],
    }
    write_json(stage_dir / "plan.json", summary)
    append_report_section(dest_dir, stage_dir, "## Plan", report_section(summary), task.name)
    return summary


def report_section(summary: dict[str, Any]) -> str:
    """The ``## Plan`` section of report.md, from the plan.json summary."""

    def num(x: Any, fmt: str = ".4g") -> str:
        return "n/a" if x is None else format(float(x), fmt)

    torque = ", ".join(num(t) for t in summary["torque_max"])
    limit = ", ".join(num(t) for t in summary["torque_limit"])
    upper = ", ".join(num(t, ".6g") for t in summary["torque_upper"])
    proven = {True: "proven", False: "NOT proven", None: "not from a certificate"}
    margin = (f", with a speed margin of {100 * summary['speed_margin']:g} %"
              if summary["speed_margin"] else "")
    lines = [
        f"## Plan: {summary['path']} ({summary['mode'].replace('_', ' ')})", "",
        "| quantity | value |", "|---|---|",
        f"| duration | {num(summary['duration'])} s (minimum time {num(summary['t_min'])} s) |",
        f"| v_max on ‖qdot‖ (eq. 5.23) | {num(summary['v_max'])} rad/s from "
        f"{summary['v_max_from']}, {proven[summary['v_max_proven']]}{margin} |",
        f"| max ‖qdot‖ over continuous time | <= {num(summary['qdot_norm_max'])} rad/s (bound); "
        f"{num(summary['qdot_norm_attained'])} rad/s sampled |",
        f"| smallest margin to the box D' | {num(summary['domain_margin_min'])} rad "
        f"({'proven' if summary['domain_margin_proven'] else 'estimated between samples'}) |",
        f"| peak joint torques | {torque} N m sampled; <= {upper} N m "
        f"({'proven' if summary['torque_upper_proven'] else 'estimated'} between samples); "
        f"limits {limit} |",
        f"| verified on {summary['n_dense_samples']} dense samples | "
        f"{'yes' if summary['verified'] else 'NO'} |", "",
    ]
    lines += [f"![{name}]({name})" for name in summary["plots"]]
    return "\n".join(lines) + "\n"
