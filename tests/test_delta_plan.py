"""The Delta's pick-and-place cycle (examples/tasks/delta_pick.toml) planned and checked.

The six legs (25 mm up, 305 mm across, 25 mm down, and back) are planned minimum-time
under ||qdot|| <= v and the motors' torque limits, with the D' margin proven from the
manifold constants of the task's certificate (c1 = 4.0665, r' = 0.0332, zeta1 = 0.5, as
``robocert run`` proves them). Checked independently: the platform point of every dense
sample lies on the commanded straight legs (forward kinematics of q'), every
q' sample lies inside the task's box D' and the closure constraints hold there.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from robocert.dynamics import load_robot
from robocert.errors import PlanningError
from robocert.planner import plan
from robocert.planner.guarantee import ManifoldBounds, plan_path
from robocert.planner.plan_section import build_paths, read_limits
from robocert.tasks import load_task

TASK = Path(__file__).resolve().parents[1] / "examples" / "tasks" / "delta_pick.toml"
MANIFOLD = ManifoldBounds(c1=4.066474964065652, r_prime=0.03315818181735632, zeta1=0.5)
V = 3.0  # rad/s, the speed bound ||qdot|| <= v of the plan (85 % of r*/T_i is 3.47)


@pytest.fixture(scope="module")
def task_and_robot():
    task = load_task(TASK)
    return task, load_robot(task.robot_path)


@pytest.fixture(scope="module")
def legs(task_and_robot):
    task, robot = task_and_robot
    reader = task.reader("plan")
    return build_paths(robot, reader), read_limits(robot, reader)


def _box(task) -> tuple[np.ndarray, np.ndarray]:
    dom = task.sections["domain"]
    return (np.radians(dom["lower"]), np.radians(dom["upper"]))


def test_the_cycle_is_planned_inside_D_prime(task_and_robot, legs) -> None:
    task, robot = task_and_robot
    paths, limits = legs
    lo, hi = _box(task)
    res = plan(robot, paths, v_max=V, domain=(lo, hi), gridpoints=200)
    traj = res.trajectory
    assert traj is not None and len(paths) == 6
    assert res.duration > 0.0 and math.isfinite(res.duration)
    qf = traj.q_full
    assert np.all(qf >= lo) and np.all(qf <= hi)
    np.testing.assert_array_less(np.linalg.norm(traj.dq, axis=1), V * (1.0 + 1e-9))
    # the closure constraints at the samples, and the platform on the commanded legs
    residual = np.array([np.linalg.norm(np.ravel(robot.phi(q))) for q in qf[::25]])
    assert residual.max() < 1e-9
    points = np.array(task.sections["plan"]["points"])
    tips = np.array([np.ravel(robot.end_effector(q)) for q in qf[::25]])
    dist = [min(_segment_distance(p, points[k], points[k + 1]) for k in range(6)) for p in tips]
    assert max(dist) < 1e-6


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))


def test_proven_domain_margin_and_torque_check_on_the_long_leg(task_and_robot, legs) -> None:
    """With the certificate's constants the D' margin of the 305 mm leg is proven; the
    interval enclosure of d^2 tau / ds^2 (symbolic solve of psi_p) does not resolve the
    pieces at cruise speed, so its torques between samples are estimated, not tightened
    towards a bound that cannot close, and the plan stays within the torque limits."""
    task, robot = task_and_robot
    paths, limits = legs
    leg = paths[1]
    assert leg.path_interval[1] == pytest.approx(0.305)
    from dataclasses import replace

    p = plan_path(robot, leg, replace(limits, v_norm=V), domain=_box(task), n_grid=200,
                  manifold=MANIFOLD)
    ver = p.verification
    assert ver.ok and ver.domain_margin_proven and ver.domain_margin_min > 0.0
    assert not ver.torque_proven
    assert np.all(ver.torque_upper <= limits.torque)
    assert ver.torque_attained.max() > 0.99 * limits.torque.max()   # torque-limited


def test_plain_toppra_time_against_toppras_own_torque_constraint(task_and_robot, legs) -> None:
    """The uncertified reference time of a leg is toppra's with its own
    JointTorqueConstraint on the reduced inverse dynamics (same grid), and the certified
    plan of the cycle is slower than the reference of its legs.

    toppra's seidel LPs fail near the end of some legs on some grids and CPUs
    (FailUncontrollable; measured on one CPU: leg 2 at 200 grid points, the certified
    0.025 m leg at 250 and 400), so the comparison runs on several grids: on each, both
    instances fail or both agree, and at least one grid gives every number."""
    import toppra.algorithm as ta
    import toppra.constraint as tc

    from robocert.planner.planning import plain_toppra_time
    from robocert.planner.timing import path_grid

    task, robot = task_and_robot
    paths, limits = legs
    leg = paths[1]
    lim = np.column_stack([-limits.torque, limits.torque])
    compared = planned = 0
    for grid in (200, 250, 300, 400):
        ours = plain_toppra_time(robot, [leg], limits, grid)
        cons = tc.JointTorqueConstraint(
            lambda q, qd, qdd: np.ravel(robot.inverse_dynamics(q, qd, qdd)), lim,
            np.zeros(3), discretization_scheme=tc.DiscretizationType.Interpolation)
        inst = ta.TOPPRA([cons], leg, gridpoints=path_grid(leg, grid),
                         solver_wrapper="seidel")
        traj = inst.compute_trajectory(0.0, 0.0)
        assert (ours is None) == (traj is None), grid
        if ours is not None:
            assert ours == pytest.approx(traj.duration, rel=1e-6)
            compared += 1
        try:
            res = plan(robot, paths, v_max=V, domain=_box(task), gridpoints=grid)
        except PlanningError:
            continue
        plain = [plain_toppra_time(robot, [p], limits, grid) for p in paths]
        if None in plain:
            assert res.t_plain_toppra is None
            continue
        assert res.t_plain_toppra == pytest.approx(sum(plain), rel=1e-12)
        assert res.duration > res.t_plain_toppra
        assert res.to_dict()["t_plain_toppra"] == res.t_plain_toppra
        planned += 1
    assert compared and planned
