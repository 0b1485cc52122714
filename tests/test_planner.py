"""Time parameterisation with toppra and the continuous-time guarantee."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dynamics import load_robot
from planner.guarantee import plan_path
from planner.ik import ClosedChainIK
from planner.paths import circle, via_points
from planner.timing import limits_from_robot
from robocert.errors import (
    DomainExitError,
    InfeasibleDurationError,
    LimitViolationError,
    PlanningError,
)

# the seed's D' of section 5.7 (deg) and the certificate's r at f_i = 1 kHz (rad/s)
D_SEED = (np.radians([-30.0, 150.0, 95.0, -151.0]), np.radians([30.0, 210.0, 151.0, -95.0]))
V_MAX = 3.0748
FREE = [np.inf, np.inf]  # no torque limit
TORQUE = 0.706 * 4.222   # N m, 100 oz-in motor through the 38/9 sprockets


@pytest.fixture(scope="module")
def rpdr():
    return load_robot("examples/robots/rpdr.toml")


@pytest.fixture(scope="module")
def rr():
    return load_robot("examples/robots/rr.toml")


@pytest.fixture(scope="module")
def circle_path(rpdr):
    return ClosedChainIK(rpdr).joint_path(circle((0.1524, 0.254), 0.0762,
                                                 start_angle=-math.pi / 2))


def test_straight_line_matches_trapezoid(rr):
    """q = a + s u, |u| = 1: ||qdot|| <= v and |qddot_j| <= A give the trapezoidal profile
    T = L / v + v / alpha with alpha = min_j A / |u_j| (hand computed)."""
    path = via_points([[0.0, 0.0], [1.2, -0.5]])
    v, acc = 1.5, 4.0
    lim = limits_from_robot(rr, v_norm=v, acceleration=[acc, acc])
    plan = plan_path(rr, path, lim, n_grid=2000)
    length = 1.3
    alpha = acc / (1.2 / length)
    assert length > v ** 2 / alpha
    assert plan.duration == pytest.approx(length / v + v / alpha, rel=2e-3)
    assert plan.verification.qdot_norm_upper <= v
    assert plan.verification.qdot_norm_attained == pytest.approx(v, rel=1e-3)


def test_short_line_is_bang_bang(rr):
    path = via_points([[0.0, 0.0], [0.3, 0.4]])
    lim = limits_from_robot(rr, v_norm=10.0, acceleration=[5.0, 5.0])
    plan = plan_path(rr, path, lim, n_grid=2000)
    alpha = 5.0 / 0.8
    assert plan.duration == pytest.approx(2 * math.sqrt(0.5 / alpha), rel=2e-3)


def test_min_time_circle_norm_bound_dense(rpdr, circle_path):
    jp, _ = circle_path
    plan = plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=V_MAX, torque=FREE), domain=D_SEED)
    # independent dense sampling of the continuous trajectory
    t = np.linspace(0.0, plan.duration, 20001)
    s, sd, _ = plan.timing.at(t)
    vn = np.linalg.norm(jp(s, 1), axis=1) * sd
    assert vn.max() <= V_MAX
    assert vn.max() <= plan.verification.qdot_norm_upper <= V_MAX
    # the exact 2-norm constraint is active: at its bound over most of the circle
    assert np.mean(vn > 0.99 * V_MAX) > 0.9
    # minimum time vs the constant-speed bound: sum of ds / (V / ||q_s||)
    ss = np.linspace(*jp.path_interval, 20001)
    t_speed = np.trapezoid(np.linalg.norm(jp(ss, 1), axis=1), ss) / V_MAX
    assert t_speed < plan.duration < 1.05 * t_speed
    assert plan.verification.domain_margin_min > 0.0


def test_requested_duration(rpdr, circle_path):
    jp, _ = circle_path
    lim = limits_from_robot(rpdr, v_norm=V_MAX, torque=FREE)
    with pytest.raises(InfeasibleDurationError, match="shorter than the minimum time") as info:
        plan_path(rpdr, jp, lim, mode="duration", duration=0.5, domain=D_SEED)
    t_min = plan_path(rpdr, jp, lim, domain=D_SEED).duration
    assert info.value.excess == pytest.approx(t_min - 0.5, rel=1e-9)
    plan = plan_path(rpdr, jp, lim, mode="duration", duration=1.5, domain=D_SEED)
    assert plan.duration == pytest.approx(1.5, rel=1e-12)
    assert plan.verification.qdot_norm_upper < V_MAX


def test_seed_half_second_circle(rpdr, circle_path):
    """Constant speed over 0.5 s (section 5.7): ||qdot|| = ||q_s|| L / T, with q_s from the
    differentiated constraints at the IK samples; the seed read 6.0 rad/s off its plot."""
    jp, smp = circle_path
    plan = plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=7.0, torque=FREE),
                     mode="duration", duration=0.5, profile="uniform", domain=D_SEED)
    exact = np.linalg.norm(smp.q_full_s[:, :2], axis=1).max() * smp.s[-1] / 0.5
    assert plan.verification.qdot_norm_attained == pytest.approx(exact, rel=1e-4)
    assert 5.4 < exact < 5.7   # 6.03 with the centre at 9 in (see the report)
    # The robot file's motors (100 oz-in through 38/9 sprockets) cannot do it continuously.
    assert limits_from_robot(rpdr).torque == pytest.approx([TORQUE, TORQUE])
    with pytest.raises(LimitViolationError, match=r"torque\[1\] exceeds its limit 2\.98"):
        plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=7.0), mode="duration", duration=0.5,
                  profile="uniform", domain=D_SEED)


def test_torque_limited_circle(rpdr, circle_path):
    jp, _ = circle_path
    lim = limits_from_robot(rpdr, v_norm=V_MAX, torque=[TORQUE, TORQUE])
    plan = plan_path(rpdr, jp, lim, domain=D_SEED)
    ver = plan.verification
    assert ver.ok and np.all(ver.torque_upper <= TORQUE)
    assert ver.torque_attained.max() > 0.999 * TORQUE      # torque limit active
    # the sampled torques agree with the reduced model evaluated point by point
    d = plan.dense
    for k in range(0, len(d.s), 997):
        tau = rpdr.inverse_dynamics(d.q[k], d.dq[k], d.ddq[k])
        np.testing.assert_allclose(
            np.asarray(rpdr.fast("inverse_dynamics")(d.q_full[k], d.dq_full[k], d.ddq[k])),
            tau, rtol=1e-9, atol=1e-12)


def test_circle_at_nine_inches_leaves_seed_domain(rpdr):
    jp, _ = ClosedChainIK(rpdr).joint_path(circle((0.1524, 0.2286), 0.0762))
    with pytest.raises(DomainExitError, match=r"leaves D' .*left.link1") as info:
        plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=V_MAX), domain=D_SEED)
    assert math.degrees(info.value.excess) == pytest.approx(0.56, abs=0.05)


def test_bad_mode_is_refused(rr):
    lim = limits_from_robot(rr, v_norm=1.0)
    with pytest.raises(PlanningError, match="unknown mode 'fast'"):
        plan_path(rr, via_points([[0, 0], [1, 1]]), lim, mode="fast")


def test_cli_pick_and_place(tmp_path):
    from robocert.cli import main

    assert main(["plan", "examples/tasks/rpdr_pick_place.toml", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "plan.json").read_text())
    for key in ("duration", "qdot_norm_max", "v_max", "domain_margin_min", "torque_max",
                "verified"):
        assert key in summary
    cert = json.loads((tmp_path / "certificate.json").read_text())
    assert summary["v_max"] == pytest.approx(cert["r"] * 1000.0, rel=1e-12)
    assert summary["verified"] and summary["qdot_norm_max"] <= summary["v_max"]
    data = np.load(tmp_path / "trajectory.npz")
    np.testing.assert_allclose(np.degrees(data["q"][0]), [-150.0, -160.0], atol=1e-9)
    np.testing.assert_allclose(np.degrees(data["q"][-1]), [-90.0, -100.0], atol=1e-9)
    assert np.linalg.norm(data["dq"], axis=1).max() <= summary["v_max"]


def test_cli_straight_segment_between_working_modes(tmp_path, capsys):
    from robocert.cli import main

    code = main(["plan", "examples/tasks/rpdr_pick_place.toml", "--out", str(tmp_path),
                 "--set", "plan.path=segments", "--set", "plan.via=[[0,0],[1,1]]",
                 "--set", "plan.points_q=[[-150.0,-160.0],[-90.0,-100.0]]"])
    assert code == 2
    assert "different working modes" in capsys.readouterr().err
