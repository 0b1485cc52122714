"""Free-path plans from task files and the Python API ([plan] path = "optimal")."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import robocert
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.errors import PlanningError
from robocert.planner.guarantee import plan_path
from robocert.planner.ik import attach_full
from robocert.planner.optimal_result import OptimalPlanResult
from robocert.planner.paths import via_points
from robocert.planner.plan_result import PlanResult
from robocert.planner.timing import limits_from_robot

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "examples" / "tasks"
ROBOTS = ROOT / "examples" / "robots"
V_MAX, TORQUE = 2.0, np.array([25.0, 12.0])        # rad/s, N m of examples/tasks/rr_optimal.toml
START, GOAL = np.array([0.0, 0.0]), np.array([1.2, -0.5])    # rad


@pytest.fixture(scope="module")
def rr():
    return load_robot(ROBOTS / "rr.toml")


@pytest.fixture(scope="module")
def rr_cli(tmp_path_factory):
    out = tmp_path_factory.mktemp("rr_optimal")
    code = main(["plan", str(TASKS / "rr_optimal.toml"), "--out", str(out)])
    return code, out


def test_cli_rr_optimal_is_verified_and_within_the_limits(rr, rr_cli):
    code, out = rr_cli
    assert code == 0
    summary = json.loads((out / "plan.json").read_text())
    assert summary["method"] == "optimal" and summary["path"] == "optimal"
    assert summary["verified"] and summary["ipopt_status"] == "Solve_Succeeded"
    assert summary["iterations"] > 0 and summary["resolves"] == summary["replans"][0]
    assert summary["v_max"] == V_MAX and summary["torque_upper_proven"]
    # independent checks on the written samples: the robot's own inverse dynamics
    data = np.load(out / "trajectory.npz")
    tau = np.array([rr.inverse_dynamics(*x) for x in zip(data["q"], data["dq"], data["ddq"],
                                                          strict=True)])
    assert np.all(np.abs(tau) <= TORQUE * (1.0 + 1e-6))
    assert np.linalg.norm(data["dq"], axis=1).max() <= V_MAX * (1.0 + 1e-6)
    np.testing.assert_allclose([data["q"][0], data["q"][-1]], [START, GOAL], atol=1e-9)
    np.testing.assert_allclose([data["dq"][0], data["dq"][-1]], 0.0, atol=1e-9)
    # not slower than toppra on the straight line under the same limits
    line = plan_path(rr, via_points([START, GOAL]), limits_from_robot(rr, v_norm=V_MAX,
                                                                      torque=TORQUE))
    assert summary["duration"] <= line.duration
    assert summary["duration"] == pytest.approx(1.182, abs=0.005)
    assert "## Plan: optimal" in (out / "report.md").read_text()


def test_plan_json_keys_of_a_toppra_plan_are_unchanged(rr, rr_cli):
    """The solver's keys come after the others and only for optimal plans."""
    _, out = rr_cli
    summary = json.loads((out / "plan.json").read_text())
    summary.pop("digest", None)
    toppra = robocert.plan(rr, via_points([START, GOAL]),
                           limits=limits_from_robot(rr, torque=TORQUE), v_max=V_MAX)
    base = list(toppra.to_dict())
    assert "method" not in base and list(summary)[:len(base)] == base
    back = OptimalPlanResult.from_dict(summary)
    assert back.to_dict().keys() == summary.keys() and back.iterations == summary["iterations"]
    assert isinstance(PlanResult.from_dict(summary), PlanResult)


def test_api_start_and_goal_give_an_optimal_plan(rr):
    res = robocert.plan(rr, START, GOAL, v_max=V_MAX, limits=limits_from_robot(rr, torque=TORQUE),
                        intervals=30)
    assert isinstance(res, OptimalPlanResult) and res.verified and res.method == "optimal"
    assert res.trajectory is not None and res.trajectory.duration == pytest.approx(res.duration)
    with pytest.raises(PlanningError, match=r"^intervals: only for a free path"):
        robocert.plan(rr, via_points([START, GOAL]), v_max=V_MAX, intervals=30)


def test_cli_rpdr_pick_and_place_optimal_beside_the_joint_line(tmp_path, capsys):
    """Under ||qdot|| <= r* f_i the straight joint line (1.081 s) is the shortest path:
    the free path matches it, inside the certificate's D', proven."""
    assert main(["plan", str(TASKS / "rpdr_pick_place_optimal.toml"), "--out",
                 str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "plan.json").read_text())
    cert = json.loads((tmp_path / "certificate.json").read_text())
    assert summary["method"] == "optimal" and summary["verified"]
    assert summary["v_max"] == pytest.approx(cert["restart"]["r"] * 1000.0, rel=1e-12)
    robot = load_robot(ROBOTS / "rpdr.toml")
    lower, upper = np.asarray(cert["domain"]["lower"]), np.asarray(cert["domain"]["upper"])
    start, goal = np.radians([-150.0, -160.0]), np.radians([-90.0, -100.0])
    line = plan_path(robot, attach_full(robot, via_points([start, goal])),
                     limits_from_robot(robot, v_norm=summary["v_max"]), domain=(lower, upper))
    print(f"RPDR pick and place: optimal {summary['duration']:.4f} s, "
          f"joint line {line.duration:.4f} s")
    assert line.duration == pytest.approx(1.081, abs=0.005)
    assert summary["duration"] == pytest.approx(line.duration, rel=3e-3)
    data = np.load(tmp_path / "trajectory.npz")
    assert np.all(data["q_full"] >= lower - 1e-9) and np.all(data["q_full"] <= upper + 1e-9)
    assert summary["domain_margin_min"] >= -1e-12 and summary["qdot_norm_max"] <= summary["v_max"]
    # the proven certificate makes the D' margin and the torque bound proven
    assert summary["domain_margin_proven"] and summary["torque_upper_proven"]
    # a goal outside D' (q1 = -80 deg > -90 deg) is refused, the certificate reused
    capsys.readouterr()
    code = main(["plan", str(TASKS / "rpdr_pick_place_optimal.toml"), "--out",
                 str(tmp_path), "--set", "plan.goal=[-80.0, -100.0]"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert re.search(r"goal is outside D': q'1 = -1\.39626 not in \[-2\.61799, -1\.5708\]",
                     err), err
    assert json.loads((tmp_path / "plan.json").read_text()) == summary     # left as it was


def test_circle_with_the_path_fixed_matches_toppra():
    """The RPDR circle of section 5.7 as a fixed path (q = path(s) at every knot): the
    collocation then only times it, and its minimum time is toppra's within 1 %."""
    import math

    from robocert.planner.ik import ClosedChainIK
    from robocert.planner.optimal import optimal_trajectory
    from robocert.planner.paths import circle

    robot = load_robot(ROBOTS / "rpdr.toml")
    domain = (np.radians([-30.0, 150.0, 95.0, -151.0]), np.radians([30.0, 210.0, 151.0, -95.0]))
    center, radius = np.array([0.1524, 0.254]), 0.0762                  # m
    path, _ = ClosedChainIK(robot).joint_path(circle(center, radius, start_angle=-math.pi / 2))
    lim = limits_from_robot(robot, v_norm=3.0741)         # rad/s, and the motors' torques
    toppra = plan_path(robot, path, lim, domain=domain)
    ends = path(path.path_interval)
    res = optimal_trajectory(robot, ends[0], ends[1], limits=lim, domain=domain, path=path,
                             n_intervals=60)
    assert res.verification["ok"]
    assert res.T == pytest.approx(toppra.duration, rel=0.01)
    # the end effector stays on the circle (between the knots within 0.1 mm)
    ee = np.asarray(robot.fast("end_effector").batch(res.q_full)).reshape(len(res.t), 2)
    assert np.abs(np.linalg.norm(ee - center, axis=1) - radius).max() < 1e-4


def _task(tmp_path: Path, plan: str, robot: str = "rr.toml") -> Path:
    path = tmp_path / "task.toml"
    path.write_text(f'robot = "{(ROBOTS / robot).as_posix()}"\n\n[plan]\npath = "optimal"\n'
                    + plan)
    return path


def _refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], task: Path) -> str:
    code = main(["plan", str(task), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out" / "plan.json").exists()
    return err


RR_LIMITS = "v_max = 2.0\nmotor_torque_max = [25.0, 12.0]\ngear_ratio = [1.0, 1.0]\n"


def test_goal_outside_the_joint_limits_exits_2(tmp_path, capsys):
    text = (ROBOTS / "rr.toml").read_text().replace(
        'joint = "R"', 'joint = "R"\nlimits = [-90.0, 90.0]')
    (tmp_path / "rr_limited.toml").write_text(text)
    task = tmp_path / "task.toml"
    task.write_text(f'robot = "{(tmp_path / "rr_limited.toml").as_posix()}"\n\n[plan]\n'
                    'path = "optimal"\nstart = [0.0, 0.0]\ngoal = [30.0, -120.0]\n' + RR_LIMITS)
    err = _refused(tmp_path, capsys, task)
    assert re.search(r"goal is outside the joint limits: q2 = -2\.0944 not in "
                     r"\[-1\.5708, 1\.5708\]", err)


def test_torque_too_weak_to_hold_the_start_exits_2(tmp_path, capsys, rr):
    weak = "v_max = 2.0\nmotor_torque_max = [1.0, 1.0]\ngear_ratio = [1.0, 1.0]\n"
    err = _refused(tmp_path, capsys, _task(tmp_path, "start = [0.0, 0.0]\ngoal = [60.0, 0.0]\n"
                                           + weak))
    g1 = abs(float(rr.g(START)[0]))                  # the model's gravity torque at the start
    assert g1 > 1.0
    assert re.search(rf"the torque limits cannot hold the start against gravity: \|g1\| = "
                     rf"{g1:.6g} > 1 N m", err)
    with pytest.raises(PlanningError, match=r"cannot hold the start against gravity"):
        robocert.plan(rr, START, GOAL, v_max=V_MAX, limits=limits_from_robot(rr,
                                                                             torque=[1.0, 1.0]))


def test_keep_out_box_around_the_start_exits_2(tmp_path, capsys, rr):
    frames = np.asarray(rr.fast("frames").batch(START[None, :])).reshape(4, -1)
    ee = frames[:3, -1]                                 # the last link frame's origin (m)
    box = f"keep_out = [[[{ee[0] - 0.05}, {ee[1] - 0.05}], [{ee[0] + 0.05}, {ee[1] + 0.05}]]]\n"
    err = _refused(tmp_path, capsys, _task(tmp_path, "start = [0.0, 0.0]\ngoal = [60.0, -30.0]\n"
                                           + box + RR_LIMITS))
    assert re.search(r"start is inside keep-out box 1$", err)


@pytest.mark.parametrize(("plan", "message"), [
    ("start = [0.0, 0.0]\n", r"\[plan\].*goal.*missing required field"),
    ("start = [0.0, 0.0]\ngoal = [0.0, 0.0]\n", r"goal.*equals the one before it"),
    ("start = [0.0, 0.0]\ngoal = [10.0, 0.0]\nkeep_out = [[[0.0, 0.0], [1.0]]]\n",
     r"keep_out.*box 1: expected \[\[xmin"),
    ("start = [0.0, 0.0]\ngoal = [10.0, 0.0]\nkeep_out = [[[1.0, 0.0], [0.0, 1.0]]]\n",
     r"keep_out.*lower corner"),
    ("start = [0.0, 0.0]\ngoal = [10.0, 0.0]\nintervals = 2\n", r"intervals.*must be >= 4"),
    ("start = [0.0, 0.0, 1.0]\ngoal = [10.0, 0.0]\n", r"start.*expected 2 numbers, got 3"),
])
def test_bad_fields_are_named(tmp_path, capsys, plan, message):
    err = _refused(tmp_path, capsys, _task(tmp_path, plan + RR_LIMITS))
    assert re.search(message, err), err


def test_optimal_keys_need_path_optimal(tmp_path, capsys):
    task = _task(tmp_path, "via = [[0.0, 0.0], [10.0, 0.0]]\nstart = [0.0, 0.0]\n" + RR_LIMITS)
    task.write_text(task.read_text().replace('path = "optimal"', 'path = "joint"'))
    err = _refused(tmp_path, capsys, task)
    assert re.search(r"start.*only for path = \"optimal\"", err)


def test_check_failing_after_the_re_solves_exits_2(tmp_path, capsys):
    """Without re-solves the first solution's proven torque bound between the knots
    exceeds the limit: the plan is refused naming that check."""
    code = main(["plan", str(TASKS / "rr_optimal.toml"), "--out", str(tmp_path),
                 "--set", "plan.replans=0"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert re.search(r"torque\[\d\] exceeds its limit 1?\d\.?\d* by .* after 0 re-solves", err), err
