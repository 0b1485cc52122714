"""Minimum-time trajectories by direct collocation (robocert.planner.optimal)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from robocert.dynamics import load_robot
from robocert.errors import LimitViolationError, PlanningError
from robocert.planner.guarantee import plan_path
from robocert.planner.ik import attach_full
from robocert.planner.optimal import optimal_trajectory, verify_optimal
from robocert.planner.optimal_result import OptimalResult
from robocert.planner.paths import via_points
from robocert.planner.timing import limits_from_robot, parameterize, path_data, path_grid
from robocert.planner.trajectory import sample_plan

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
START, GOAL = np.array([0.0, 0.0]), np.array([1.2, -0.5])    # rad
V_MAX = 2.0                                                  # rad/s
TORQUE = [25.0, 12.0]                                        # N m, joint side
# D' of examples/tasks/rpdr_pick_place.toml (deg) and v_max = r* f_i of its certificate
# (1.38 rad/s, README: the joint-space line takes 1.081 s under it and the motors' limit)
RPDR_D = (np.radians([-150.0, -160.0, 21.0, -18.0]), np.radians([-90.0, -100.0, 101.0, 55.0]))
RPDR_V = 1.38

ONE_DOF = """name = "one joint"
gravity = [0.0, 0.0, -9.81]     # along the joint axis: no gravity torque
[[link]]
name = "joint"
joint = "R"
alpha = 0.0
a = 0.0
d = 0.0
theta = 0.0
mass = 1.0
com = [0.2, 0.0, 0.0]
inertia = [0.0, 0.01, 0.01]
"""


@pytest.fixture(scope="module")
def rr():
    return load_robot(ROBOTS / "rr.toml")


@pytest.fixture(scope="module")
def rr_limits(rr):
    return limits_from_robot(rr, torque=TORQUE)


@pytest.fixture(scope="module")
def rr_result(rr, rr_limits):
    return optimal_trajectory(rr, START, GOAL, limits=rr_limits, v_max=V_MAX, n_intervals=40,
                              verify=True)


def test_rr_satisfies_every_limit_on_dense_samples(rr, rr_result):
    res = rr_result
    assert res.success and res.mode == "min_time" and res.verification["ok"]
    # independent check: torques from the robot's own inverse dynamics at fine samples
    t = np.linspace(0.0, res.T, 5001)
    q, dq, ddq = res.path(t), res.path(t, 1), res.path(t, 2)
    tau = np.array([rr.inverse_dynamics(*x) for x in zip(q, dq, ddq, strict=True)])
    assert np.all(np.abs(tau) <= np.array(TORQUE) * (1.0 + 1e-6))
    assert np.linalg.norm(dq, axis=1).max() <= V_MAX * (1.0 + 1e-6)
    np.testing.assert_allclose(q[0], START, atol=1e-9)
    np.testing.assert_allclose(q[-1], GOAL, atol=1e-9)
    np.testing.assert_allclose([dq[0], dq[-1]], 0.0, atol=1e-9)
    # a limit is reached: the trajectory is time-optimal, not merely feasible
    assert max(np.abs(tau).max(axis=0) / TORQUE) > 0.99 or \
        np.linalg.norm(dq, axis=1).max() > 0.99 * V_MAX
    # the arrays are those of a Trajectory, the checks are named
    tr = res.trajectory()
    assert tr.duration == pytest.approx(res.T) and tr.q.shape == (len(tr.t), 2)
    checks = {c["name"]: c for c in res.verification["checks"]}
    assert {"start", "goal", "qdot_norm", "torque[1]", "torque[2]"} <= set(checks)
    # serial robot: the bounds between samples are proven (interval enclosure of the torque)
    assert checks["qdot_norm"]["proven"] and checks["torque[2]"]["proven"]


def test_rr_not_slower_than_toppra_line(rr, rr_result):
    path = via_points([START, GOAL])
    lim = limits_from_robot(rr, v_norm=V_MAX, torque=TORQUE)
    t_line = parameterize(rr, path, path_data(path, path_grid(path, 1000)), lim).duration
    assert rr_result.T <= t_line
    assert rr_result.T == pytest.approx(1.182, abs=0.005)   # 1.210 s along the line


def test_collocation_polynomial_is_the_clamped_spline(rr_result):
    """The knots' velocities and accelerations of the solution are those of the spline."""
    res = rr_result
    np.testing.assert_allclose(res.path(res.knot_t, 1), res.knot_dq, atol=1e-6)
    np.testing.assert_allclose(res.path(res.knot_t, 2), res.knot_ddq, atol=1e-5)


def test_one_joint_is_bang_bang(tmp_path):
    """|qdot| <= v, |qddot| <= a over d >= v^2 / a: T = d / v + v / a (closed form)."""
    (tmp_path / "one.toml").write_text(ONE_DOF)
    robot = load_robot(tmp_path / "one.toml")
    v, a, d = 2.0, 5.0, 1.5                         # rad/s, rad/s^2, rad
    res = optimal_trajectory(robot, [0.0], [d], limits=limits_from_robot(robot, acceleration=[a]),
                             v_max=v, n_intervals=40, verify=True)
    assert res.T == pytest.approx(d / v + v / a, rel=0.01)
    assert res.T >= d / v + v / a * (1.0 - 1e-6)    # never below the true minimum


def test_goal_outside_joint_limits_is_refused(rr, rr_limits):
    box = (np.radians([-90.0, -90.0]), np.radians([90.0, 90.0]))
    with pytest.raises(PlanningError, match=r"goal is outside the joint limits: q2 = -2"):
        optimal_trajectory(rr, START, [0.5, -2.0], limits=rr_limits, v_max=V_MAX,
                           joint_limits=box)


def test_check_failing_without_re_solves_is_named(rr, rr_limits):
    """The first solve meets the torque limits at the collocation points only; the proven
    bound between them exceeds a limit, and without re-solves that check is reported."""
    with pytest.raises(LimitViolationError, match=r"^torque\[\d\] exceeds its limit .* after "
                                                  r"0 re-solves") as info:
        optimal_trajectory(rr, START, GOAL, limits=rr_limits, v_max=V_MAX, verify=True,
                           max_resolves=0)
    assert info.value.constraint.startswith("torque[") and info.value.excess > 0


def test_torque_below_gravity_is_infeasible(rr):
    weak = limits_from_robot(rr, torque=[1.0, 1.0])     # holding the arm needs ~12 N m
    g = np.abs(rr.g(START))
    with pytest.raises(PlanningError, match=rf"cannot hold the start against gravity: "
                                            rf"\|g1\| = {g[0]:.6g} > 1 N m") as info:
        optimal_trajectory(rr, START, GOAL, limits=weak, v_max=V_MAX, n_intervals=10)
    assert info.value.constraint == "torque[1]"



def _tool_points(rr, q, tool):
    """The tool point (m) from the robot's world frames, batched."""
    frames = np.asarray(rr.fast("frames").batch(q)).reshape(len(q), 4, -1)[:, :, -4:]
    return frames[:, :3, :3] @ np.array(tool) + frames[:, :3, 3]


def test_via_point_and_keep_out_box(rr, rr_limits):
    tool = [1.0, 0.0, 0.0]            # m, a point on link 2 beyond the elbow
    via = [0.8, 0.3]                  # rad
    box = ([1.45, 0.25, -1.0], [1.6, 0.45, 1.0])   # m, the tool must stay out of it
    kw = {"limits": rr_limits, "v_max": V_MAX, "n_intervals": 40, "via": [via], "tool": tool}

    def inside(res):
        p = _tool_points(rr, res.path(np.linspace(0.0, res.T, 4001)), tool)
        return np.all((p > np.array(box[0])) & (p < np.array(box[1])), axis=1).any()

    free = optimal_trajectory(rr, START, GOAL, **kw)
    assert inside(free)                                   # the box is in the way
    res = optimal_trajectory(rr, START, GOAL, keep_out=[box], verify=True, max_resolves=6, **kw)
    ver = {c["name"]: c for c in res.verification["checks"]}
    assert ver["via[1]"]["ok"] and ver["keep_out[1]"]["ok"] and len(res.phase_durations) == 2
    assert np.min(np.linalg.norm(res.path(res.knot_t) - via, axis=1)) < 1e-8   # at a knot
    assert not inside(res) and res.T > free.T


def test_fixed_duration_minimum_effort_and_round_trip(rr, rr_limits, rr_result):
    res = optimal_trajectory(rr, START, GOAL, limits=rr_limits, v_max=V_MAX, n_intervals=30,
                             duration=1.5, warm_start=rr_result.trajectory(), verify=True)
    assert res.mode == "min_effort" and res.T == pytest.approx(1.5, abs=1e-9)
    ver = verify_optimal(rr, res, rr_limits, V_MAX)
    assert ver.ok and ver.check("qdot_norm").proven
    back = OptimalResult.from_dict(res.to_dict())
    assert back.T == res.T and back.status == res.status
    np.testing.assert_allclose(back.path(res.t), res.q, atol=1e-12)


def test_rpdr_pick_and_place_beside_the_joint_line():
    robot = load_robot(ROBOTS / "rpdr.toml")
    start, goal = np.radians([-150.0, -160.0]), np.radians([-90.0, -100.0])
    lim = limits_from_robot(robot, v_norm=RPDR_V)         # the motors' torque limits
    line = plan_path(robot, attach_full(robot, via_points([start, goal])), lim, domain=RPDR_D)
    res = optimal_trajectory(robot, start, goal, limits=lim, n_intervals=80, domain=RPDR_D,
                             warm_start=sample_plan(robot, line), verify=True)
    assert res.verification["ok"]
    checks = {c["name"]: c for c in res.verification["checks"]}
    # without the certificate's manifold constants the torque between samples is an estimate
    assert checks["qdot_norm"]["proven"] and not checks["torque[1]"]["proven"]
    print(f"RPDR pick and place: optimal {res.T:.4f} s, joint line {line.duration:.4f} s")
    assert line.duration == pytest.approx(1.081, abs=0.005)
    # under ||qdot|| <= v the straight line is the shortest path and the acceleration
    # phases are short: the free path only matches it (the collocation's piecewise-linear
    # acceleration costs a little)
    assert res.T == pytest.approx(line.duration, rel=2e-3)
    assert res.T >= math.hypot(*(goal - start)) / RPDR_V     # no faster than L / v_max
    # q' stays in D' at the samples, on the file's branch, closing the loop
    lo, hi = RPDR_D
    assert np.all(res.q_full >= lo - 1e-9) and np.all(res.q_full <= hi + 1e-9)
    assert np.abs(robot.fast("phi").batch(res.q_full)).max() < 1e-9
    np.testing.assert_allclose(res.q_full[:, :2], res.q, atol=1e-12)


def test_rpdr_via_point_and_keep_out_box():
    """Closed chain: a via point and an end-effector box in the plane (m) on the line's way."""
    robot = load_robot(ROBOTS / "rpdr.toml")
    start, goal = np.radians([-150.0, -160.0]), np.radians([-90.0, -100.0])
    lim = limits_from_robot(robot, v_norm=RPDR_V)
    line = optimal_trajectory(robot, start, goal, limits=lim, n_intervals=40, domain=RPDR_D)
    mid = line.ee[len(line.ee) // 2]                  # where the free move passes
    box = (mid - 0.01, mid + 0.01)
    via = np.radians([-135.0, -150.0])
    res = optimal_trajectory(robot, start, goal, limits=lim, n_intervals=40, domain=RPDR_D,
                             via=[via], keep_out=[box], verify=True, max_resolves=6)
    assert res.verification["ok"] and res.T > line.T
    ee = np.asarray(robot.fast("end_effector").batch(res.q_full)).reshape(len(res.t), 2)
    assert not np.all((ee > box[0]) & (ee < box[1]), axis=1).any()
    assert np.min(np.linalg.norm(res.path(res.knot_t) - via, axis=1)) < 1e-8
