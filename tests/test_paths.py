"""Geometric paths and inverse kinematics along end-effector paths (RPDR model)."""

from __future__ import annotations

import numpy as np
import pytest

from robocert.dynamics import load_robot
from robocert.errors import BranchSwitchError, PlanningError, UnreachablePathError
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle, segment, via_points

CENTRE = (0.1524, 0.254)   # m, see examples/tasks/rpdr_circle.toml
RADIUS = 0.0762            # m, 3 in


@pytest.fixture(scope="module")
def rpdr():
    return load_robot("examples/robots/rpdr.toml")


@pytest.fixture(scope="module")
def ik(rpdr):
    return ClosedChainIK(rpdr)


def test_via_points_straight_line_is_unit_speed():
    path = via_points([[0.0, 0.0], [30.0, 40.0]], degrees=True)
    s = np.linspace(*path.path_interval, 50)
    assert path.path_interval[1] == pytest.approx(np.radians(50.0), rel=1e-14)
    np.testing.assert_allclose(np.linalg.norm(path(s, 1), axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(path(s, 2), 0.0, atol=1e-12)


def test_via_points_refuses_repeated_point():
    with pytest.raises(PlanningError, match="via-points 1 and 2 coincide"):
        via_points([[1.0, 2.0], [1.0, 2.0], [3.0, 4.0]])


def test_circle_geometry_closed_form():
    c = circle(CENTRE, RADIUS, start_angle=-np.pi / 2)
    s = np.linspace(0.0, c.length, 33)
    p, ps, pss = c.evaluate(s)
    assert c.length == pytest.approx(2 * np.pi * RADIUS)
    np.testing.assert_allclose(np.linalg.norm(p[:, :2] - CENTRE, axis=1), RADIUS, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(ps, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(pss[:, :2], -(p[:, :2] - CENTRE) / RADIUS ** 2, atol=1e-10)
    np.testing.assert_allclose(p[0, :2], [CENTRE[0], CENTRE[1] - RADIUS], atol=1e-15)


def test_circle_ik_matches_geometry_and_sigma(rpdr, ik):
    c = circle(CENTRE, RADIUS, start_angle=-np.pi / 2)
    jp, smp = ik.joint_path(c)
    assert smp.residual.max() < 1e-11
    # the closed-form sigma (eqs. 4.23-4.24) gives the same q' at the samples
    for qf in smp.q_full[::20]:
        np.testing.assert_allclose(rpdr.sigma(qf[:2]).q_full, qf, atol=1e-10)
    # the spline between the samples stays on the circle (end effector of sigma(q(s)))
    mid = 0.5 * (smp.s[1:] + smp.s[:-1])
    ee = np.array([rpdr.end_effector(rpdr.sigma(q).q_full) for q in jp(mid[::7])])
    err = np.linalg.norm(ee - c.evaluate(mid[::7])[0][:, :2], axis=1)
    assert err.max() < 1e-8
    # q'_s from the differentiated constraints agrees with 4th-order central differences
    h = smp.s[1] - smp.s[0]
    f = smp.q_full
    fd = (-f[4:] + 8 * f[3:-1] - 8 * f[1:-3] + f[:-4]) / (12 * h)
    np.testing.assert_allclose(smp.q_full_s[2:-2], fd, atol=1e-5 * np.abs(fd).max())
    # working and assembly modes never change along the circle
    assert np.all(smp.det_ik > 0) and np.all(smp.det_psi > 0)


def test_circle_joint_ranges_against_seed(ik):
    """Section 5.6 prints -24..13, 168..204, 100..137, -138..-102 deg. A centre 10 in
    above the joint axes reproduces them within 1.3 deg; the printed 9 in gives ranges
    about 6 deg lower in q1 (see examples/tasks/rpdr_circle.toml)."""
    _, smp = ik.joint_path(circle(CENTRE, RADIUS))
    d = np.degrees(smp.q_full)
    seed = np.array([[-24, 13], [168, 204], [100, 137], [-138, -102]], dtype=float)
    ours = np.column_stack([d.min(0), d.max(0)])
    assert np.abs(ours - seed).max() < 2.1
    _, smp9 = ik.joint_path(circle((0.1524, 0.2286), RADIUS))
    assert np.degrees(smp9.q_full[:, 0]).min() < -30.0   # outside the seed's D'


def test_unreachable_point_is_refused(ik):
    with pytest.raises(UnreachablePathError, match="unreachable at s = 0.38"):
        ik.joint_path(segment(CENTRE, (0.6, 0.2286)))


def test_assembly_mode_change_is_refused(ik):
    # straight up: links 3 and 4 become collinear (det psi_q' = 0, section 4.3)
    with pytest.raises(BranchSwitchError, match="change of assembly mode") as info:
        ik.joint_path(segment(CENTRE, (0.1524, 0.7)))
    assert 0.25 < info.value.where < 0.35
