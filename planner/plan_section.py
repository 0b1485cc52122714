"""The [plan] section of a task file: its fields read into the planner's arguments.

The [plan] section (angles in degrees, lengths in metres, times in seconds)::

    [plan]
    path = "circle"            # "circle", "segments" (end effector), "joint" (via-points)
                               #   or "optimal" (free path, see below)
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
    max_samples = 2e6          # most trajectory samples (all legs), and most dense
    max_dense_samples = 1e6    #   verification samples (and inverse-kinematics samples):
                               #   a plan above either is refused before the work starts
                               #   (robocert.budget; the defaults scale with the
                               #   environment variable ROBOCERT_BUDGET_SCALE)
    speed_margin = 0.0         # plan at (1 - margin) v_max, leaving room for tracking
                               #   errors: eq. 5.23 bounds the actual ||qdot||
    require_checked = false    # true: refuse to plan unless robocert check confirms
                               #   every proof of the folder's certificate (as
                               #   robocert plan --require-checked)

A free path (``path = "optimal"``) is chosen by the planner as well as timed:
direct collocation solved by IPOPT (:func:`robocert.planner.optimal.optimal_trajectory`),
rest to rest, then verified by the same continuous-time checks::

    [plan]
    path = "optimal"
    start = [-150.0, -160.0]   # actuated configuration (deg for revolute joints, m for
    goal = [-90.0, -100.0]     #   prismatic ones), like via
    # via = [[...], ...]       # optional configurations passed at free times
    # keep_out = [[[xmin, ymin], [xmax, ymax]], ...]   # end-effector boxes (m; 2 or 3
                               #   coordinates; serial robots: the last link frame's origin)
    intervals = 40             # collocation intervals (at least 4 per leg)
    mode = "min_time"          # or "duration" with duration = ...: minimum torque effort
    f_i = 1000.0               # the speed bound as for the other paths (or v_max)

Its constraints: ||qdot|| <= v_max (the same bound as a toppra plan), q' inside
D' (closed chains: the certificate's box; its proven constants make the margin
proven), the joint limits and the torque limits (gear ratio times motor torque)
of the robot file with the overrides below; ``subdivisions`` gives 2 x
subdivisions dense checks per interval, and ``replans`` the re-solves allowed
after a failed check. A start or goal outside the joint limits or D', inside a
keep-out box, or where the torque limits cannot hold the robot against gravity
is refused.

Segments are planned leg by leg, at rest at every corner (pick and place,
section 4.3 of the Gunawardana thesis). :func:`build_paths` gives the joint
paths (or the free-path request), :func:`read_limits` the per-joint limits and
:func:`plan_options` the other arguments of :func:`robocert.planner.plan`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robocert.budget import (
    PLAN_MAX_DENSE_SAMPLES,
    PLAN_MAX_SAMPLES,
    number_text,
    read_limit,
    responsible_field,
)
from robocert.errors import BranchSwitchError
from robocert.planner.optimal_result import OptimalRequest
from robocert.planner.paths import JointPath, circle, segment, via_points
from robocert.planner.timing import Limits, actuated_links, limits_from_robot

__all__ = ["PLAN_KEYS", "OPTIMAL_KEYS", "PLAN_SECTIONS", "build_paths", "optimal_request",
           "read_limits", "plan_options", "ik_sample_count"]

PLAN_KEYS = ("path", "center", "radius", "normal", "start_angle", "turns", "clockwise",
             "points", "points_q", "via", "mode", "duration", "profile", "f_i", "v_max",
             "velocity_max", "acceleration_max", "motor_torque_max", "gear_ratio",
             "gridpoints", "subdivisions", "replans", "sample_period", "ik_samples",
             "speed_margin", "max_samples", "max_dense_samples", "start", "goal", "keep_out",
             "intervals", "require_checked")

#: Keys only a free path (``path = "optimal"``) reads.
OPTIMAL_KEYS = ("start", "goal", "keep_out", "intervals")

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


def ik_sample_count(curves: list[Any], samples: int) -> int:
    """Inverse-kinematics samples of end-effector curves: ``samples`` per curve, or
    when 0 one per 2 mm of arc and at least 64 (:meth:`ClosedChainIK.joint_path`)."""
    return sum(samples if samples > 0 else max(64, math.ceil(c.length / 2e-3) + 1)
               for c in curves)


def _check_ik(reader: Any, robot: Any, curves: list[Any], samples: int,
              blame: tuple[str, ...]) -> None:
    """Refuse more IK samples than [plan] max_dense_samples (each becomes a spline knot,
    hence at least ``subdivisions`` dense verification samples)."""
    limit = read_limit(reader, "max_dense_samples", PLAN_MAX_DENSE_SAMPLES)
    count = ik_sample_count(curves, samples)
    length = number_text(float(f"{sum(c.length for c in curves):.4g}"))
    setting = (f"ik_samples = {samples}" if samples > 0 else
               f"an end-effector path of {length} m at one sample per 2 mm")
    limit.check(count, responsible_field(limit.origins, blame), setting,
                "inverse-kinematics samples", 8 * (4 * robot.n_full + 8))


def _configurations(robot: Any, reader: Any, fld: str, matrix: bool) -> np.ndarray:
    """Actuated configurations of a field in file units (deg for revolute joints, m for
    prismatic ones) in rad / m: one (``matrix`` False) or a list of them."""
    n = robot.n
    scale = np.array([math.pi / 180.0 if link.revolute else 1.0
                      for link in actuated_links(robot)])
    if not matrix:
        return reader.vector(fld, n) * scale
    raw = reader.table.get(fld)
    if not isinstance(raw, list) or not raw or not all(isinstance(r, list) for r in raw):
        raise reader.fail(fld, f"expected a list of configurations of {n} numbers")
    return reader.vector(fld, (n * len(raw),)).reshape(len(raw), n) * scale


def _keep_out(reader: Any) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The keep-out boxes: [[lower...], [upper...]] each, 2 or 3 coordinates (m)."""
    raw = reader.table.get("keep_out")
    if not isinstance(raw, list):
        raise reader.fail("keep_out", "expected a list of boxes [[xmin, ymin(, zmin)], "
                                      "[xmax, ymax(, zmax)]] (m)")
    boxes = []
    for k, box in enumerate(raw):
        ok = (isinstance(box, list) and len(box) == 2
              and all(isinstance(c, list) and len(c) in (2, 3) for c in box)
              and len(box[0]) == len(box[1])
              and all(isinstance(x, int | float) and not isinstance(x, bool)
                      and math.isfinite(x) for c in box for x in c))
        if not ok:
            raise reader.fail("keep_out", f"box {k + 1}: expected [[xmin, ymin(, zmin)], "
                                          f"[xmax, ymax(, zmax)]] of finite numbers (m), "
                                          f"got {box!r}")
        lo, hi = np.array(box[0], dtype=float), np.array(box[1], dtype=float)
        if np.any(lo >= hi):
            raise reader.fail("keep_out", f"box {k + 1}: every lower corner coordinate must "
                                          f"be below the upper one, got {box!r}")
        boxes.append((lo, hi))
    return tuple(boxes)


def optimal_request(robot: Any, reader: Any) -> OptimalRequest:
    """The free-path request of a ``path = "optimal"`` section (see the module docstring).

    Raises:
        TaskFileError: a missing or bad start, goal, via, keep_out or intervals, or a goal
            equal to the start.
    """
    start = _configurations(robot, reader, "start", False)
    goal = _configurations(robot, reader, "goal", False)
    via = (_configurations(robot, reader, "via", True) if reader.has("via")
           else np.zeros((0, robot.n)))
    points = np.vstack([start, via, goal])
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if np.any(step <= 0.0):
        k = int(np.argmin(step))
        fld = "goal" if k == len(step) - 1 else "via"
        raise reader.fail(fld, f"configuration {k + 2} of start, via and goal equals the one "
                               "before it: nothing to move")
    boxes = _keep_out(reader) if reader.has("keep_out") else ()
    intervals = reader.integer("intervals", 40, minimum=4 * (len(via) + 1))
    return OptimalRequest(start, goal, via, boxes, intervals)


def build_paths(robot: Any, reader: Any, ik: Any = None) -> list[JointPath] | OptimalRequest:
    """The joint path(s) of the [plan] section: one per leg, or for ``path = "optimal"``
    the :class:`~robocert.planner.optimal_result.OptimalRequest` that
    :func:`robocert.planner.plan` takes in their place.

    Raises:
        TaskFileError: bad or missing fields, or more inverse-kinematics samples than
            [plan] max_dense_samples (:mod:`robocert.budget`).
        UnreachablePathError, BranchSwitchError: see :mod:`robocert.planner.ik`.
    """
    kind = reader.string("path", choices=("circle", "segments", "joint", "optimal"))
    if kind == "optimal":
        return optimal_request(robot, reader)
    for fld in OPTIMAL_KEYS:
        if reader.has(fld):
            raise reader.fail(fld, f"only for path = \"optimal\" (this path is {kind!r})")
    n = robot.n
    if kind == "joint":
        jp = via_points(_matrix(reader, "via", n), degrees=True)
        if _is_closed(robot):
            from robocert.planner.ik import attach_full

            jp = attach_full(robot, jp)
        return [jp]
    if not _is_closed(robot):
        raise reader.fail("path", "end-effector paths need a closed-chain robot; use "
                                  "path = \"joint\" with via-points")
    from robocert.planner.ik import ClosedChainIK

    ik = ik or ClosedChainIK(robot)
    samples = reader.integer("ik_samples", 0, minimum=0)
    if kind == "circle":
        center = reader.vector("center", (2, 3))
        normal = reader.vector("normal", 3) if reader.has("normal") else (0.0, 0.0, 1.0)
        cart = circle(center, reader.number("radius", positive=True), normal,
                      math.radians(reader.number("start_angle", -90.0)),
                      reader.number("turns", 1.0, positive=True),
                      reader.boolean("clockwise", False))
        blame = ("ik_samples", "turns", "radius") if samples else ("turns", "radius")
        _check_ik(reader, robot, [cart], samples, blame)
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
    curves = [segment(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    blame = ("ik_samples", "points", "points_q") if samples else ("points", "points_q")
    _check_ik(reader, robot, curves, samples, blame if reader.has("points") else
              tuple(b for b in blame if b != "points"))
    legs = [ik.joint_path(c, samples, st)[0] for c, st in zip(curves, starts, strict=True)]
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


def read_limits(robot: Any, reader: Any, v_max: float = math.inf) -> Limits:
    """Per-joint limits from the robot file with the [plan] overrides (file units -> SI);
    ``v_max`` is their bound on ||qdot|| (rad/s)."""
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


def plan_options(reader: Any, has_certificate: bool) -> dict[str, Any]:
    """The keyword arguments of :func:`robocert.planner.plan` that [plan] sets, other
    than the paths and the limits (``path_kind``, the speed bound, mode, grid, samples,
    and the budgets ``max_samples`` / ``max_dense_samples`` as
    :class:`robocert.budget.Limit` objects that name the task file in a refusal).

    Raises:
        TaskFileError: both v_max and f_i, f_i without a domain certificate
            (``has_certificate`` False), a speed margin of 1 or more, a bad mode or
            profile, a missing duration for mode "duration", or a budget key that is
            not a number > 0.
    """
    if reader.has("v_max") and reader.has("f_i"):
        raise reader.fail("v_max", "give either v_max or f_i, not both")
    v_max = reader.number("v_max", positive=True) if reader.has("v_max") else None
    f_i = None
    if reader.has("f_i"):
        if not has_certificate:
            raise reader.fail("f_i", "needs a domain certificate (closed-chain robot) for r")
        f_i = reader.number("f_i", positive=True)
    margin = reader.number("speed_margin", 0.0, nonnegative=True)
    if margin >= 1.0:
        raise reader.fail("speed_margin", f"must be < 1, got {margin}")
    mode = reader.string("mode", "min_time", ("min_time", "duration"))
    profile = reader.string("profile", "scaled", ("scaled", "uniform"))
    duration = reader.number("duration", positive=True) if mode == "duration" else None
    return {"path_kind": reader.string("path"), "v_max": v_max, "f_i": f_i,
            "speed_margin": margin, "mode": mode, "profile": profile, "duration": duration,
            "gridpoints": reader.integer("gridpoints", 1000, minimum=10),
            "subdivisions": reader.integer("subdivisions", 4, minimum=1),
            "replans": reader.integer("replans", 4, minimum=0),
            "sample_period": reader.number("sample_period", 1e-3, positive=True),
            "max_samples": read_limit(reader, "max_samples", PLAN_MAX_SAMPLES),
            "max_dense_samples": read_limit(reader, "max_dense_samples",
                                            PLAN_MAX_DENSE_SAMPLES)}
