"""The RPDR file against the printed closed forms of section 4.2 of the
Gunawardana thesis, the closed-form sigma (4.23)-(4.24) in both assembly
modes, and the singularities of section 4.3 (Fig. 4.4).

Differences from the printed formulas found while checking (the model built
from Table 4.1 is kept, not the print):
* det psi_q' = a3 a4 sin(q1 + q3 - q2 - q4); section 4.3 drops the a3 a4.
* (4.23)-(4.24) hold with the two-argument arctangent only.
* (4.20) omits the rotor inertia 3.3263e-3 kg m^2 of joints 1, 2 (section 4.3.1
  adds it separately); the reference below adds it to D'_11 and D'_22.
(4.17), (4.21) and (4.22) agree with the model as printed (up to the unbalanced
parentheses of (4.22)).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robocert.dynamics import load_robot
from robocert.dynamics.closed import ClosedChainRobot
from robocert.dynamics.rpdr import (
    REGION_D_DEG,
    TABLE_4_1,
    rpdr_C_full,
    rpdr_D_full,
    rpdr_det_psi_jac,
    rpdr_g_full,
    rpdr_params_from_robot,
    rpdr_phi,
    rpdr_psi_jac,
    rpdr_sigma_analytic,
    rpdr_singularity_map,
    rpdr_singularity_type,
    rpdr_type2_points,
)
from robocert.report.rpdr_figures import plot_singularity_map

RPDR = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"
P = TABLE_4_1
angles = st.floats(-np.pi, np.pi, allow_nan=False)
rates = st.floats(-3.0, 3.0, allow_nan=False)


@pytest.fixture(scope="module")
def robot() -> ClosedChainRobot:
    return load_robot(RPDR, compiled=False)


def test_file_is_table_4_1(robot: ClosedChainRobot) -> None:
    read = rpdr_params_from_robot(robot)
    for field in ("a1", "a2", "a3", "a4", "c", "m1", "m2", "m3", "m4", "lc1", "lc2", "lc3",
                  "lc4", "I1", "I2", "I3", "I4", "rotor", "g"):
        assert getattr(read, field) == pytest.approx(getattr(P, field), rel=1e-12), field
    assert read.rotor_joint2 == pytest.approx(3.3263e-3)


@settings(max_examples=40, deadline=None)
@given(q=st.tuples(angles, angles, angles, angles), dq=st.tuples(rates, rates, rates, rates))
def test_full_model_matches_printed_closed_forms(q: tuple, dq: tuple) -> None:
    """D' (4.20 + rotors), C' (4.21), g' (4.22), phi (4.15), psi_q' (4.17) at any q'."""
    robot = _ROBOT
    qf, dqf = np.array(q), np.array(dq)
    np.testing.assert_allclose(robot.D_full(qf), rpdr_D_full(qf, P), atol=1e-15)
    np.testing.assert_allclose(robot.C_full(qf, dqf), rpdr_C_full(qf, dqf, P), atol=1e-15)
    np.testing.assert_allclose(robot.g_full(qf), rpdr_g_full(qf, P), atol=1e-13)
    np.testing.assert_allclose(robot.phi(qf), rpdr_phi(qf, P), atol=1e-15)
    np.testing.assert_allclose(robot.psi_jac(qf), rpdr_psi_jac(qf, P), atol=1e-15)
    det = robot.det_psi_jac(qf)
    assert det == pytest.approx(float(rpdr_det_psi_jac(qf, P)), abs=1e-15)
    assert det == pytest.approx(P.a3 * P.a4 * np.sin(q[0] + q[2] - q[1] - q[3]), abs=1e-15)


_ROBOT = load_robot(RPDR, compiled=False)


def test_printed_numbers_at_one_point() -> None:
    """Hand-evaluated entries of (4.20)-(4.22) at q' = (-120, -130, 60, 20) deg."""
    qf = np.radians([-120.0, -130.0, 60.0, 20.0])
    d11 = (0.2451 * 0.1466 ** 2 + 0.2611 * (0.2794 ** 2 + 0.1581 ** 2 + 2 * 0.2794 * 0.1581 * 0.5)
           + 2.779e-3 + 3.476e-3 + 3.3263e-3)
    assert _ROBOT.D_full(qf)[0, 0] == pytest.approx(d11, rel=1e-14)
    g3 = 0.2611 * 0.1581 * np.cos(np.radians(-60.0)) * 9.81
    assert _ROBOT.g_full(qf)[2] == pytest.approx(g3, rel=1e-14)


@pytest.mark.parametrize("mode", [1, -1])
def test_analytic_sigma_both_modes(robot: ClosedChainRobot, mode: int) -> None:
    """(4.23)-(4.24) satisfy phi = 0, agree with Newton from a nearby start and
    the two modes are the two assemblies of Fig. 5.1 (mirror images about the
    line of the elbows)."""
    rng = np.random.default_rng(4)
    q = np.radians(np.column_stack([rng.uniform(-150, -90, 25), rng.uniform(-160, -100, 25)]))
    qf, ok = rpdr_sigma_analytic(q, mode, P)
    assert ok.all()
    for x in qf:
        assert np.max(np.abs(robot.phi(x))) < 1e-14
        assert np.sign(robot.det_psi_jac(x)) == -mode   # the mode is the sign of -det
        newton = robot.sigma(x[:2], x + 0.05, method="newton")
        np.testing.assert_allclose(newton.q_full, x, atol=1e-10)
    other, _ = rpdr_sigma_analytic(q, -mode, P)
    tip, tip_other = (np.array([robot.end_effector(x) for x in s]) for s in (qf, other))
    elbow_a = P.a1 * np.column_stack([np.cos(q[:, 0]), np.sin(q[:, 0])])
    elbow_b = np.column_stack([P.c + P.a2 * np.cos(q[:, 1]), P.a2 * np.sin(q[:, 1])])
    mid = 0.5 * (elbow_a + elbow_b)
    # both tips are at distance a3 from elbow A and mirror through the elbow line
    np.testing.assert_allclose(np.linalg.norm(tip - elbow_a, axis=1), P.a3, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(tip_other - elbow_a, axis=1), P.a3, atol=1e-14)
    np.testing.assert_allclose(0.5 * (tip + tip_other), mid, atol=1e-14)


def test_sigma_methods_agree_in_file_mode(robot: ClosedChainRobot) -> None:
    q = np.radians([-100.0, -140.0])
    a = robot.sigma(q)
    n = robot.sigma(q, method="newton")          # continuation from the file's reference
    assert a.iterations == 0 and a.converged and n.converged
    np.testing.assert_allclose(n.q_full, a.q_full, atol=1e-9)
    start = robot.sigma(q - 0.01).q_full
    it = robot.sigma(q, start, method="iteration", m=8)
    assert it.converged and it.residual < 1e-10
    np.testing.assert_allclose(it.q_full, a.q_full, atol=1e-10)
    # q_start picks the branch and the 2 pi shift nearest to it
    mirror = rpdr_sigma_analytic(q, 1, P)[0] + np.array([0, 0, 2 * np.pi, 0])
    near = robot.sigma(q, mirror, method="analytic")
    np.testing.assert_allclose(near.q_full, mirror, atol=1e-12)


def test_reference_configuration_section_5_6(robot: ClosedChainRobot) -> None:
    """The file's reference (q1, q2) = (0, 180) deg: q3 = -q4 = 114.62 deg by
    symmetry, inside the D' of section 5.7 (95..151, -151..-95 deg); the tip is
    above the midpoint of the joints."""
    ref = np.degrees(robot.reference)
    np.testing.assert_allclose(ref[:2], [0.0, 180.0])
    assert ref[2] == pytest.approx(-ref[3], abs=1e-9)
    assert ref[2] == pytest.approx(114.6243, abs=1e-4)
    tip = robot.end_effector(robot.reference)
    # tip height from Pythagoras: elbows 0.0254 m and 0.2794 m along x, links 0.3048 m
    assert tip[0] == pytest.approx(P.c / 2, abs=1e-14)
    assert tip[1] == pytest.approx(np.sqrt(0.3048 ** 2 - (0.2794 - 0.1524) ** 2), abs=1e-14)


def test_singularity_types() -> None:
    # type 2: elbows coincide at q1 = +-56.94, q2 = +-123.06 deg (c/2 = a1 cos q1)
    pts = np.degrees(rpdr_type2_points(P))
    q1 = np.degrees(np.arccos(P.c / (2 * P.a1)))
    np.testing.assert_allclose(pts, [[q1, 180 - q1], [-q1, -(180 - q1)]], atol=1e-12)
    assert q1 == pytest.approx(56.94, abs=5e-3)
    for q in np.radians(pts):
        elbow_a = P.a1 * np.array([np.cos(q[0]), np.sin(q[0])])
        elbow_b = np.array([P.c + P.a2 * np.cos(q[1]), P.a2 * np.sin(q[1])])
        np.testing.assert_allclose(elbow_a, elbow_b, atol=1e-15)
        # links 3 and 4 on top of each other: n = 0 (even)
        qf = np.array([q[0], q[1], 0.3 - q[0], 0.3 - q[1]])
        assert np.max(np.abs(rpdr_phi(qf, P))) < 1e-15
        assert rpdr_singularity_type(qf, P) == 2
    # type 1: stretched links 3, 4 at the edge of the workspace; the two modes merge
    q = np.radians([180.0, 0.0])
    lam = P.a2 * np.cos(q[1]) - P.a1 * np.cos(q[0]) + P.c
    mu = P.a2 * np.sin(q[1]) - P.a1 * np.sin(q[0])
    s = (P.a3 + P.a4) / np.hypot(lam, mu)
    assert s < 1.0   # outside the reach: no assembly, in either mode
    assert not rpdr_sigma_analytic(q, 1, P)[1] and not rpdr_sigma_analytic(q, -1, P)[1]
    # on the boundary curve both modes give the same configuration, with n odd
    data = rpdr_singularity_map(P, 181)
    i, j = np.unravel_index(np.nanargmin(np.abs(data["reach"])), data["reach"].shape)
    qb = np.radians([data["q1_deg"][j], data["q2_deg"][i]])
    a, _ = rpdr_sigma_analytic(qb, 1, P)
    b, _ = rpdr_sigma_analytic(qb, -1, P)
    assert abs(data["reach"][i, j]) < 5e-3
    assert np.max(np.abs(a - b)) < 0.3 and abs(np.sin(a[0] + a[2] - a[1] - a[3])) < 0.2
    assert rpdr_singularity_type(np.array([0.0, 0.0, np.pi, 0.0]), P) == 1
    assert rpdr_singularity_type(np.radians([-120.0, -130.0, 60.0, 20.0]), P) == 0


def test_region_D_is_singularity_free() -> None:
    """Dense sampling of the PD region D of section 4.3 in both modes: an assembly
    exists everywhere and |det psi_q'| stays well away from 0."""
    (l1, h1), (l2, h2) = REGION_D_DEG
    g1, g2 = np.meshgrid(np.linspace(l1, h1, 121), np.linspace(l2, h2, 121))
    q = np.radians(np.stack([g1, g2], axis=-1))
    for mode in (1, -1):
        qf, ok = rpdr_sigma_analytic(q, mode, P)
        assert ok.all()
        det = np.abs(rpdr_det_psi_jac(qf, P)) / (P.a3 * P.a4)
        assert det.min() > 0.3, mode
    data = rpdr_singularity_map(P, 361)
    inside = np.isfinite(data["det_plus"])
    np.testing.assert_array_equal(inside, data["reach"] <= 0.0)
    np.testing.assert_array_equal(inside, np.isfinite(data["det_minus"]))
    # the det changes sign only through the type-1 curve / type-2 points: each mode keeps a sign
    assert np.all(data["det_plus"][inside] <= 1e-12) and np.all(data["det_minus"][inside] >= -1e-12)


def test_singularity_map_png(tmp_path: Path) -> None:
    out = plot_singularity_map(P, tmp_path / "map.png", n_grid=91)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
