"""Classes BD / BGJ (section 2.2, Definition 3.2 of the Gunawardana thesis) and witnesses."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robocert.certifier.classes import Classification, classify, decide_zero_vector
from robocert.dynamics import load_robot
from robocert.dynamics.description import Link, SerialDescription
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError

# (file, BD, BGJ): Fig. 1.2 / 3.2 break both, Fig. 2.2 / 3.3 have parallel axes (3.2a),
# Fig. 3.4 has a vertical revolute axis (3.2b), RR, PUMA and the pendulum are all revolute.
EXPECTED = [("rr", True, True), ("puma560", True, True), ("pendulum", True, True),
            ("rp_fig1_2", False, False), ("rp_fig2_2", True, True), ("rp_fig3_2", False, False),
            ("rp_fig3_3", True, True), ("rp_fig3_4", False, True)]


@pytest.mark.parametrize(("name", "bd", "bgj"), EXPECTED)
def test_classes_of_examples(robots_dir, name, bd, bgj):
    cl = classify(load_robot(robots_dir / f"{name}.toml"))
    assert (cl.bd, cl.bgj) == (bd, bgj)
    d = cl.to_dict()
    assert d["BD"] is bd and d["BGJ"] is bgj
    assert (d["BD_witness"] is None) == bd and (d["BGJ_witness"] is None) == bgj


def test_decision_methods(robots_dir):
    # Parallel slide: the CasADi cross product is a structural zero.
    cl = classify(load_robot(robots_dir / "rp_fig3_3.toml"))
    assert cl.pairs[0].parallel.method == "structural zero of the symbolic cross product"
    assert "structural zero of the symbolic cross product" in cl.method
    # Slide along the arm: decided on the interpolation grid, witness where not parallel.
    cl = classify(load_robot(robots_dir / "rp_fig1_2.toml"))
    pair = cl.pairs[0]
    # the cross product of two axes has degree <= 2 per joint: 5 nodes per joint
    assert pair.parallel.method == ("trigonometric polynomial of degree <= 2 per joint, exactly "
                                    "determined by a 5-point-per-joint grid, floating-point "
                                    "threshold 1e-09")
    assert pair.parallel.method in cl.method
    assert not pair.parallel.zero and pair.parallel.magnitude == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["rp_fig1_2", "rp_fig3_2", "rp_fig3_4"])
def test_bd_witness_exceeds_threshold(robots_dir, name):
    robot = load_robot(robots_dir / f"{name}.toml")
    for thr in (10.0, 1e4):
        w = classify(robot, c_threshold=thr).bd_witness
        q, qd = np.array(w["q"]), np.array(w["qdot"])
        ratio = np.linalg.norm(robot.C(q, qd), 2) / np.linalg.norm(qd)
        assert ratio == pytest.approx(w["value"]) and ratio > thr
        assert w["joints"] == [1, 2]


@pytest.mark.parametrize("name", ["rp_fig1_2", "rp_fig3_2"])
def test_bgj_witness_exceeds_threshold(robots_dir, name):
    robot = load_robot(robots_dir / f"{name}.toml")
    w = classify(robot, c_threshold=5e3).bgj_witness
    norm = np.abs(np.linalg.eigvalsh(robot.dg(np.array(w["q"])))).max()
    assert norm == pytest.approx(w["value"]) and norm > 5e3


def test_interpolation_decides_non_structural_zero(robots_dir):
    robot = load_robot(robots_dir / "rr.toml")
    q = robot.symbols.q
    # cos(q1 + q2) - cos q1 cos q2 + sin q1 sin q2 is zero for every q, not structurally.
    ident = ca.vertcat(ca.cos(q[0] + q[1]) - ca.cos(q[0]) * ca.cos(q[1])
                       + ca.sin(q[0]) * ca.sin(q[1]), 0, 0)
    dec = decide_zero_vector(robot, ident, degree=2)
    assert dec.zero and "5-point-per-joint grid" in dec.method and dec.grid_points == 25
    # sin(q1) cos(q2) vanishes on many points but not identically: a witness is returned.
    expr = ca.vertcat(ca.sin(q[0]) * ca.cos(q[1]), 0, 0)
    dec = decide_zero_vector(robot, expr, degree=2)
    assert not dec.zero
    assert abs(np.sin(dec.witness[0]) * np.cos(dec.witness[1])) == pytest.approx(dec.magnitude)


def test_oblique_twist_is_outside_bd():
    links = (Link("a", "R", 0.0, 0.0, 0.0, 0.0, 1.0, np.array([0.3, 0, 0]), 0.01 * np.eye(3)),
             Link("b", "P", 0.37, 0.2, 0.0, 0.0, 1.0, np.array([0, 0, 0.1]), 0.01 * np.eye(3),
                  limits=(-1.0, 1.0)))
    robot = SerialRobot(SerialDescription("oblique", links, np.array([0.0, 0.0, -9.81])))
    cl = classify(robot)
    # z_1 is vertical, so the robot is BGJ by condition 3.2b although it is not BD.
    assert not cl.bd and cl.bgj


def test_prismatic_axis_expression_rejected(robots_dir):
    robot = load_robot(robots_dir / "rp_fig1_2.toml")
    q = robot.symbols.q
    with pytest.raises(CertificateError, match="depends on prismatic joint 2"):
        decide_zero_vector(robot, ca.vertcat(q[1], 0, 0), degree=1)


@pytest.mark.parametrize("name", ["rp_fig3_2", "rp_fig3_4", "rr"])
def test_classification_round_trip(robots_dir, name):
    d = classify(load_robot(robots_dir / f"{name}.toml")).to_dict()
    back = Classification.from_dict(d)
    assert back.to_dict() == d
    assert [p.parallel.zero for p in back.pairs] == [p["axes_always_parallel"]
                                                     for p in d["pairs"]]


def test_classification_from_dict_names_the_field(robots_dir):
    d = classify(load_robot(robots_dir / "rp_fig3_2.toml")).to_dict()
    with pytest.raises(CertificateError, match=r"classes: missing field 'pairs'"):
        Classification.from_dict({k: v for k, v in d.items() if k != "pairs"})
    bad = {**d, "pairs": [{**d["pairs"][0], "prismatic_joint": "2"}]}
    with pytest.raises(CertificateError,
                       match=r"classes\.pairs: field 'prismatic_joint' must be int, got str"):
        Classification.from_dict(bad)
