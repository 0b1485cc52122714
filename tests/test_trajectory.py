"""Trajectory sampling, .npz / CSV round trips, joining legs and plots."""

from __future__ import annotations

import numpy as np
import pytest

from robocert.dynamics import load_robot
from robocert.errors import InputError
from robocert.planner.guarantee import plan_path
from robocert.planner.ik import attach_full
from robocert.planner.paths import via_points
from robocert.planner.timing import limits_from_robot
from robocert.planner.trajectory import Trajectory, concatenate, sample_plan


@pytest.fixture(scope="module")
def traj():
    robot = load_robot("examples/robots/rpdr.toml")
    path = attach_full(robot, via_points([[-150.0, -160.0], [-120.0, -110.0]], degrees=True))
    lim = limits_from_robot(robot, v_norm=1.5, acceleration=[20.0, 20.0])
    plan = plan_path(robot, path, lim, n_grid=400)
    return robot, sample_plan(robot, plan, dt=1e-3)


def test_samples_are_consistent(traj):
    robot, tr = traj
    # qdot against central differences of q (dt = 1 ms)
    dt = np.diff(tr.t)
    fd = (tr.q[2:] - tr.q[:-2]) / (dt[1:] + dt[:-1])[:, None]
    np.testing.assert_allclose(tr.dq[1:-1], fd, atol=0.02 * np.abs(tr.dq).max())
    assert tr.qdot_norm.max() <= 1.5
    # q' solves the constraints and qdot' is tangent to them
    for k in range(0, len(tr.t), 97):
        assert np.linalg.norm(robot.phi(tr.q_full[k])) < 1e-10
        np.testing.assert_allclose(robot.rho(tr.q_full[k]) @ tr.dq[k], tr.dq_full[k],
                                   rtol=1e-12, atol=1e-12)


def test_npz_and_csv_round_trip(traj, tmp_path):
    _, tr = traj
    for back in (Trajectory.load_npz(tr.save_npz(tmp_path / "t.npz")),
                 Trajectory.load_csv(tr.save_csv(tmp_path / "t.csv"))):
        for name in ("t", "q", "dq", "ddq", "q_full", "dq_full", "ee", "lower", "upper"):
            np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
        assert back.v_max == tr.v_max and back.names == tr.names


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        Trajectory.load_csv(tmp_path / "none.csv")


def test_plots(traj, tmp_path):
    from robocert.report.plan_figures import trajectory_figures

    _, tr = traj
    files = trajectory_figures(tr, tmp_path)
    assert [f.name for f in files] == ["trajectory_positions.png", "trajectory_velocities.png",
                                       "trajectory_qdot_norm.png", "trajectory_workspace.png"]
    assert all(f.stat().st_size > 5000 for f in files)


def test_concatenate_joins_legs_in_time(traj):
    """Two copies of a leg: the second starts where the first stops, its first sample
    (the first leg's last one) dropped."""
    _, tr = traj
    both = concatenate([tr, tr])
    n = len(tr.t)
    assert len(both.t) == 2 * n - 1
    assert both.duration == pytest.approx(2 * tr.duration, rel=1e-15)
    np.testing.assert_array_equal(both.t[n:], tr.t[1:] + tr.duration)
    np.testing.assert_array_equal(both.q[n:], tr.q[1:])
    np.testing.assert_array_equal(both.ee[:n], tr.ee)
    assert concatenate([tr]) is tr
