"""URDF robots and the general joint form against Pinocchio's URDF reader; hostile files."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robocert.dynamics import load_robot, robot_files
from robocert.dynamics.description import Link, SerialDescription, parse_serial
from robocert.dynamics.joints import rpy_from_matrix, rpy_matrix
from robocert.dynamics.serial import SerialRobot
from robocert.errors import RobotFileError

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
RNG = np.random.default_rng(20261216)
TOL = 1e-9


def rel_err(a: np.ndarray, b: np.ndarray, floor: float = 1e-300) -> float:
    """||a - b|| / ||b||, with ||b|| taken as at least ``floor``."""
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), floor))


#: Norms below this (SI units; the random robots' masses and lengths are of order 1) are
#: compared absolutely: a reference that vanishes carries the rounding noise of its own
#: cancellations (Pinocchio's dg/dq of an arm whose gravity torques vanish comes out as
#: up to 1e-15 where the model's is exactly 0).
NOISE_FLOOR = 1.0


def pin_quantities(model: pin.Model, q: np.ndarray, dq: np.ndarray):
    """D, C qdot, g, dg/dq of Pinocchio."""
    data = model.createData()
    dmat = pin.crba(model, data, q)
    dmat = np.triu(dmat) + np.triu(dmat, 1).T
    grav = pin.computeGeneralizedGravity(model, data, q).copy()
    cdq = pin.rnea(model, data, q, dq, np.zeros_like(q)) - grav
    dgrav = pin.computeGeneralizedGravityDerivatives(model, data, q)
    return dmat, cdq, grav, dgrav


def assert_matches_pinocchio(robot: SerialRobot, model: pin.Model, configs: int = 8) -> None:
    assert model.nq == robot.n == model.nv
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    for _ in range(configs):
        q, dq = RNG.uniform(lower, upper), RNG.uniform(-2.0, 2.0, robot.n)
        dmat, cdq, grav, dgrav = pin_quantities(model, q, dq)
        assert rel_err(robot.D(q), dmat) < TOL
        assert rel_err(robot.C(q, dq) @ dq, cdq, NOISE_FLOOR) < TOL
        assert rel_err(robot.g(q), grav, NOISE_FLOOR) < TOL
        assert rel_err(robot.dg(q), dgrav, NOISE_FLOOR) < TOL


def panda_pinocchio() -> pin.Model:
    """The Panda of panda.urdf with its finger joints locked at 0."""
    model = pin.buildModelFromUrdf(str(ROBOTS / "panda.urdf"))
    fingers = [model.getJointId(f"panda_finger_joint{k}") for k in (1, 2)]
    return pin.buildReducedModel(model, fingers, pin.neutral(model))


# ------------------------------------------------------------------ example robots
def test_ur5_urdf_matches_pinocchio() -> None:
    robot = load_robot(ROBOTS / "ur5.urdf", compiled=False)
    assert robot.name == "ur5" and robot.n == 6
    assert [l.joint_name for l in robot.desc.links][:2] == ["shoulder_pan_joint",
                                                            "shoulder_lift_joint"]
    assert_matches_pinocchio(robot, pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf")))


def test_panda_urdf_matches_pinocchio() -> None:
    robot = load_robot(ROBOTS / "panda.urdf", compiled=False, tip="panda_hand_tcp")
    assert robot.n == 7
    # the hand (0.73 kg) and both fingers (0.015 kg each) are lumped into link 7
    assert robot.desc.links[-1].mass == pytest.approx(0.735522 + 0.73 + 0.03, abs=1e-12)
    assert robot.lower[3] == -3.0718 and robot.upper[5] == 3.7525
    assert robot.desc.links[0].torque_max == 87.0 and robot.desc.links[0].velocity_max == 2.175
    assert_matches_pinocchio(robot, panda_pinocchio())


def test_generated_c_of_a_urdf_robot() -> None:
    """The compiled evaluators give the same numbers as the CasADi virtual machine."""
    robot = load_robot(ROBOTS / "ur5.urdf")
    model = pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf"))
    q = RNG.uniform(-np.pi, np.pi, 6)
    dmat, _, grav, _ = pin_quantities(model, q, np.zeros(6))
    assert rel_err(robot.D(q), dmat) < TOL and rel_err(robot.g(q), grav) < TOL
    assert rel_err(robot.fast("g").batch(np.stack([q, q]))[1], grav) < TOL


def test_tool_frames_and_axes_match_pinocchio() -> None:
    robot = load_robot(ROBOTS / "ur5.urdf", compiled=False)
    model = pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf"))
    data = model.createData()
    q = RNG.uniform(-np.pi, np.pi, 6)
    pin.framesForwardKinematics(model, data, q)
    for name in ("tool0", "ee_link", "base", "wrist_2_link"):
        ref = data.oMf[model.getFrameId(name)].homogeneous
        np.testing.assert_allclose(robot.tool_frame(name, q), ref, atol=1e-12)
    with pytest.raises(KeyError, match="no frame named 'nose'"):
        robot.tool_frame("nose", q)
    jac = pin.computeJointJacobians(model, data, q)  # world frame: column i = (v, z_i)
    axes = robot.joint_axes(q)
    for i in range(6):
        np.testing.assert_allclose(axes[i], jac[3:, i], atol=1e-12)
        np.testing.assert_allclose(robot.joint_origins(q)[i], data.oMi[i + 1].translation,
                                   atol=1e-12)
    np.testing.assert_allclose(robot.desc.axes_at_zero(), robot.joint_axes(np.zeros(6)),
                               atol=1e-15)
    np.testing.assert_allclose(robot.desc.origins_at_zero(), robot.joint_origins(np.zeros(6)),
                               atol=1e-15)


def test_regressor_of_a_urdf_robot() -> None:
    robot = load_robot(ROBOTS / "panda_overlay.toml", compiled=False)
    q, dq, ddq = (RNG.uniform(-1.0, 1.0, 7) for _ in range(3))
    y = robot.regressor(q, dq, ddq)
    assert rel_err(y @ robot.parameters, robot.inverse_dynamics(q, dq, ddq)) < 1e-10


# -------------------------------------------------------------------------- overlay
def test_overlay_adds_rotor_inertia_gears_and_friction() -> None:
    robot = load_robot(ROBOTS / "ur5_overlay.toml", compiled=False)
    assert robot.name == "UR5"
    links = robot.desc.links
    assert [l.rotor_inertia for l in links] == [0.4, 0.4, 0.4, 0.08, 0.08, 0.08]
    assert links[0].gear_ratio == 101.0 and links[0].torque_max == pytest.approx(150.0)
    assert links[5].viscous == 0.5 and links[5].torque_max == pytest.approx(28.0)
    model = pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf"))
    model.armature = np.array([l.rotor_inertia for l in links])
    assert_matches_pinocchio(robot, model, configs=4)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('urdf = "ur5.urdf"\n[joint.elbow]\nrotor_inertia = 1.0\n',
         r"overlay\.toml: joint 'elbow': not a moving joint of the chain 'world' -> 'ee_link' "
         r"\(joints: shoulder_pan_joint, "),
        ('urdf = "ur5.urdf"\n[joint.elbow_joint]\nrotor_inertia = -1.0\n',
         r"overlay\.toml: joint 'elbow_joint': field 'rotor_inertia': must be >= 0"),
        ('urdf = "ur5.urdf"\n[joint.elbow_joint]\ngear_ratio = 1e9\n',
         r"field 'gear_ratio': must be within \(0, 1e6\], got 1e\+09$"),
        ('urdf = "ur5.urdf"\n[joint.elbow_joint]\ncolour = 1\n',
         r"joint 'elbow_joint': field 'colour': unknown key"),
        ('urdf = "ur5.urdf"\ntip = "nose"\n', r"robot: field 'tip': no link named 'nose'"),
        ('urdf = "ur5.urdf"\nkind = "closed_chain"\n', r"field 'kind': expected 'serial'"),
        ('urdf = "ur5.urdf"\nwheels = 4\n', r"robot: field 'wheels': unknown key"),
        ('urdf = "missing.urdf"\n', r"missing\.urdf: file not found"),
        ('urdf = "ur5.urdf"\ngravity = [0.0, 0.0, -1e308]\n', r"field 'gravity': entries must"),
    ],
)
def test_overlay_errors(tmp_path: Path, text: str, match: str) -> None:
    (tmp_path / "ur5.urdf").write_text((ROBOTS / "ur5.urdf").read_text())
    with pytest.raises(RobotFileError, match=match):
        load_robot(write(tmp_path, "overlay.toml", text), compiled=False)


# ------------------------------------------------------------- random URDF trees
def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _inertial(draw, rng_floats) -> str:
    principal = [draw(st.floats(0.01, 0.5)) for _ in range(3)]
    rpy = [draw(rng_floats) for _ in range(3)]
    rot = rpy_matrix(*[draw(rng_floats) for _ in range(3)])
    inertia = rot @ np.diag(principal) @ rot.T  # off-diagonal entries
    xyz = [draw(st.floats(-0.3, 0.3)) for _ in range(3)]
    mass = draw(st.floats(0.1, 5.0))
    i = [[float(x) for x in row] for row in inertia]
    return (f'<inertial><origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/><mass value="{mass!r}"/>'
            f'<inertia ixx="{i[0][0]!r}" ixy="{i[0][1]!r}" ixz="{i[0][2]!r}" iyy="{i[1][1]!r}" '
            f'iyz="{i[1][2]!r}" izz="{i[2][2]!r}"/></inertial>')


def _joint(name: str, kind: str, parent: str, child: str, draw, angles) -> str:
    xyz = [draw(st.floats(-0.5, 0.5)) for _ in range(3)]
    rpy = [draw(angles) for _ in range(3)]
    text = (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>')
    if kind != "fixed":
        axis = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)]) + [0.0, 0.0, 1e-3]
        axis /= np.linalg.norm(axis)
        lim = "-0.5" if kind == "prismatic" else "-3.0"
        text += (f'<axis xyz="{_fmt(axis)}"/><limit lower="{lim}" upper="{lim[1:]}" '
                 'effort="10" velocity="2"/>')
    return text + "</joint>"


@st.composite
def random_urdf(draw) -> tuple[str, str, list[str]]:
    """A tree: a chain with a fixed joint in the middle and a branch off it."""
    angles = st.floats(-np.pi, np.pi)
    n = draw(st.integers(3, 5))
    kinds = [draw(st.sampled_from(["revolute", "prismatic"])) for _ in range(n)]
    kinds.insert(draw(st.integers(1, n - 1)), "fixed")
    names = [f"l{k}" for k in range(len(kinds) + 1)]
    parts = [f'<link name="{names[0]}"/>']
    for k, kind in enumerate(kinds):
        parts.append(f'<link name="{names[k + 1]}">{_inertial(draw, angles)}</link>')
        parts.append(_joint(f"j{k}", kind, names[k], names[k + 1], draw, angles))
    branch_at = names[draw(st.integers(1, len(kinds)))]
    branch_kind = draw(st.sampled_from(["revolute", "prismatic"]))
    parts.append(f'<link name="finger">{_inertial(draw, angles)}</link>')
    parts.append(_joint("jb", branch_kind, branch_at, "finger", draw, angles))
    parts.append(f'<link name="flange">{_inertial(draw, angles)}</link>')
    parts.append(_joint("jf", "fixed", branch_at, "flange", draw, angles))
    xml = '<?xml version="1.0"?>\n<robot name="random">' + "".join(parts) + "</robot>\n"
    return xml, names[-1], ["jb"]


@settings(max_examples=15, deadline=None)
@given(random_urdf())
def test_random_urdf_tree_matches_pinocchio(case: tuple[str, str, list[str]]) -> None:
    xml, tip, off_chain = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "random.urdf"
        path.write_text(xml)
        robot = load_robot(path, compiled=False, tip=tip)
    full = pin.buildModelFromXML(xml)
    model = pin.buildReducedModel(full, [full.getJointId(j) for j in off_chain],
                                  pin.neutral(full))
    assert_matches_pinocchio(robot, model, configs=3)


# ------------------------------------------------------------------- general form
_SIX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _general_toml(robot: SerialRobot) -> str:
    """The robot's links written in the general form (origin, axis) of a TOML file."""
    lines = [f"name = \"{robot.name} (general)\"",
             f"gravity = {list(map(float, robot.desc.gravity))}"]
    for link in robot.desc.links:
        p = link.placement
        i = link.inertia
        lines += ["[[link]]", f'name = "{link.name}"', f'joint = "{link.joint}"',
                  f"origin = {{xyz = {p.xyz.tolist()}, "
                  f"rpy = {np.degrees(rpy_from_matrix(p.rotation)).tolist()}}}",
                  f"axis = {link.axis.tolist()}", f"mass = {link.mass!r}",
                  f"com = {link.com.tolist()}",
                  f"inertia = {[float(i[a, b]) for a, b in _SIX]}",
                  f"rotor_inertia = {link.rotor_inertia!r}"]
    return "\n".join(lines) + "\n"


def test_mdh_shorthand_equals_general_form_puma(tmp_path: Path) -> None:
    puma = load_robot(ROBOTS / "puma560.toml", compiled=False)
    general = load_robot(write(tmp_path, "puma_general.toml", _general_toml(puma)),
                         compiled=False)
    assert all(l.is_mdh for l in puma.desc.links)
    assert not any(l.is_mdh for l in general.desc.links)
    assert "xyz[m]" in general.dh_table() and "alpha[deg]" in puma.dh_table()
    for _ in range(10):
        q, dq, ddq = (RNG.uniform(-np.pi, np.pi, 6) for _ in range(3))
        for name in ("D", "g", "dg", "christoffel"):
            assert rel_err(getattr(general, name)(q), getattr(puma, name)(q)) < 1e-12, name
        assert rel_err(general.C(q, dq), puma.C(q, dq)) < 1e-12
        assert rel_err(general.inverse_dynamics(q, dq, ddq),
                       puma.inverse_dynamics(q, dq, ddq)) < 1e-12
        assert rel_err(general.regressor(q, dq, ddq), puma.regressor(q, dq, ddq)) < 1e-12
        np.testing.assert_allclose(general.frames(q), puma.frames(q), atol=1e-13)
        np.testing.assert_allclose(general.joint_axes(q), puma.joint_axes(q), atol=1e-13)


def test_general_links_in_memory_equal_mdh() -> None:
    """Link.placement / Link.axis of a DH link give the same model in the general form."""
    puma = load_robot(ROBOTS / "puma560.toml", compiled=False)
    links = tuple(Link.general(l.name, l.joint, l.placement, l.axis, l.mass, l.com, l.inertia,
                               rotor_inertia=l.rotor_inertia) for l in puma.desc.links)
    other = SerialRobot(SerialDescription("g", links, puma.desc.gravity), compiled=False)
    q = RNG.uniform(-np.pi, np.pi, 6)
    assert rel_err(other.D(q), puma.D(q)) < 1e-13 and rel_err(other.g(q), puma.g(q)) < 1e-13


GENERAL_LINK = """
[[link]]
name = "arm"
joint = "P"
origin = {xyz = [0.1, 0.0, 0.2], rpy = [30.0, 0.0, 45.0]}
axis = [1.0, 1.0, 0.0]
mass = 1.0
com = [0.5, 0.0, 0.0]
inertia = [0.01, 0.02, 0.03]
inertia_rpy = [0.0, 0.0, 90.0]
"""


def test_general_form_toml(tmp_path: Path) -> None:
    robot = load_robot(write(tmp_path, "robot.toml", GENERAL_LINK), compiled=False)
    link = robot.desc.links[0]
    np.testing.assert_allclose(link.axis, [2 ** -0.5, 2 ** -0.5, 0.0])
    np.testing.assert_allclose(np.diag(link.inertia), [0.02, 0.01, 0.03], atol=1e-15)
    np.testing.assert_allclose(link.placement.rotation,
                               rpy_matrix(np.pi / 6, 0.0, np.pi / 4), atol=1e-15)
    # prismatic: the frame moves along the world axis R axis
    t0, t1 = robot.frames([0.0])[0], robot.frames([0.3])[0]
    np.testing.assert_allclose(t1[:3, 3] - t0[:3, 3], 0.3 * link.placement.rotation @ link.axis)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("axis = [1.0, 1.0, 0.0]", "axis = [0.0, 0.0, 0.0]"),
         r"link 1 \(arm\): field 'axis': must be a non-zero direction"),
        (("mass = 1.0", "mass = 1.0\nalpha = 0.0"),
         r"field 'alpha': give either alpha, a, d, theta or origin and axis, not both"),
        (("axis = [1.0, 1.0, 0.0]\n", ""), r"field 'axis': missing required field"),
        (("rpy = [30.0, 0.0, 45.0]", "rpy = [30.0, 0.0, 450.0]"),
         r"field 'origin.rpy': entries must be within \[-360, 360\] deg, got 450$"),
        (("xyz = [0.1, 0.0, 0.2], ", "xyz = [0.1, 0.0, 0.2], up = 1, "),
         r"field 'origin.up': unknown key \(allowed: xyz, rpy\)"),
        (("origin = {xyz = [0.1, 0.0, 0.2], rpy = [30.0, 0.0, 45.0]}", "origin = 3"),
         r"field 'origin': expected a table"),
    ],
)
def test_general_form_errors(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    with pytest.raises(RobotFileError, match=match):
        load_robot(write(tmp_path, "robot.toml", GENERAL_LINK.replace(*edit)), compiled=False)


def test_general_form_refused_in_chains_of_closed_chains() -> None:
    import tomllib

    data = tomllib.loads(GENERAL_LINK)
    with pytest.raises(RobotFileError, match=r"field 'origin': the general form"):
        parse_serial({**data, "gravity": [0.0, 0.0, -9.81]}, "x.toml", item="chain 'left'")


# ----------------------------------------------------------------- hostile files
BASE = ('<link name="base"/><link name="a"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>')
JOINT = ('<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>'
         '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


def robot_xml(body: str) -> str:
    return f'<?xml version="1.0"?>\n<robot name="r">{body}</robot>\n'


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
]>
<robot name="&lol3;"><link name="base"/></robot>
"""

EXTERNAL = """<?xml version="1.0"?>
<!doctype robot [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<robot name="&secret;"><link name="base"/></robot>
"""


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (BILLION_LAUGHS, r"r\.urdf: refusing a <!DOCTYPE declaration \(line 2\)"),
        (EXTERNAL, r"refusing a <!DOCTYPE declaration \(line 2\).*external entities"),
        ('<?xml version="1.0"?><!ENTITY x "y"><robot/>', r"refusing a <!ENTITY declaration"),
        (robot_xml(BASE + JOINT.replace(' lower="-1"', "")),
         r"joint 'j1': field 'limit\.lower': missing required attribute"),
        (robot_xml(BASE + JOINT.replace("<parent link=\"base\"/>", "")),
         r"joint 'j1': field 'parent': missing required element"),
        (robot_xml(BASE + JOINT.replace('type="revolute"', 'type="floating"')),
         r"joint 'j1': field 'type': unknown or unsupported joint type 'floating'"),
        (robot_xml(BASE + JOINT.replace('type="revolute"', 'type="hinge"')),
         r"field 'type': unknown or unsupported joint type 'hinge'; allowed: revolute, "),
        (robot_xml(BASE + JOINT.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 x"/>')),
         r"joint 'j1': field 'axis\.xyz': expected numbers, got 'x'"),
        (robot_xml(BASE + JOINT.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>')),
         r"joint 'j1': field 'axis\.xyz': must be a non-zero direction"),
        (robot_xml(BASE.replace('mass value="1"', 'mass value="-1"') + JOINT),
         r"link 'a': field 'inertial\.mass\.value': must be >= 0, got -1\.0"),
        (robot_xml(BASE.replace('ixx="1"', 'ixx="-5"') + JOINT),
         r"link 'a': field 'inertial\.inertia': must be positive semidefinite"),
        (robot_xml(BASE + JOINT.replace("<limit", '<origin xyz="0 0 1e9"/><limit')),
         r"joint 'j1': field 'origin\.xyz': entries must be within \[-1000, 1000\] m"),
        (robot_xml(BASE + JOINT + JOINT.replace('name="j1"', 'name="j2"')),
         r"joint 'j2': field 'child\.link': link 'a' already has parent joint 'j1'"),
        (robot_xml(BASE + '<link name="b"/>' + JOINT
                   + JOINT.replace('name="j1"', 'name="j2"').replace('"base"', '"a"')
                   .replace('child link="a"', 'child link="b"')
                   + JOINT.replace('name="j1"', 'name="j3"').replace('"base"', '"b"')
                   .replace('child link="a"', 'child link="base"')),
         r"robot: field 'joint': no root link: every link is a child, the joints form a loop"),
        (robot_xml(BASE + '<link name="b"/><link name="c"/>' + JOINT
                   + JOINT.replace('name="j1"', 'name="j2"').replace('"base"', '"b"')
                   .replace('child link="a"', 'child link="c"')
                   + JOINT.replace('name="j1"', 'name="j3"').replace('"base"', '"c"')
                   .replace('child link="a"', 'child link="b"')),
         r"link 'b': not connected to the root link 'base' \(the joints form a loop\)"),
        (robot_xml(BASE + JOINT.replace('child link="a"', 'child link="z"')),
         r"joint 'j1': field 'child\.link': no link named 'z'"),
        (robot_xml(BASE + JOINT.replace('type="revolute"', 'type="fixed"')),
         r"robot: field 'tip': no moving joint between the root 'base' and the tip 'a'"),
        (robot_xml(BASE + '<link name="b"/>' + JOINT
                   + JOINT.replace('name="j1"', 'name="j2"').replace('child link="a"',
                                                                     'child link="b"')),
         r"field 'tip': the tree branches at a moving joint; choose the tip link "
         r"\(tip = \"...\"\), leaves: a, b$"),
        ("<robot><link name='a'", r"r\.urdf: not well-formed XML"),
        ("<model/>", r"r\.urdf: model: the root element must be <robot>"),
        (robot_xml(BASE + JOINT.replace("<limit", '<mimic joint="j0"/><limit')),
         r"joint 'j1': field 'mimic': mimic joints are not supported on the chain"),
    ],
)
def test_hostile_and_invalid_urdf(tmp_path: Path, text: str, match: str) -> None:
    path = write(tmp_path, "r.urdf", text)
    with pytest.raises(RobotFileError, match=match) as info:
        load_robot(path, compiled=False)
    assert info.value.file == str(path)


def test_tip_not_a_link(tmp_path: Path) -> None:
    path = write(tmp_path, "r.urdf", robot_xml(BASE + JOINT))
    with pytest.raises(RobotFileError, match=r"field 'tip': no link named 'hand' \(links: base, a"):
        load_robot(path, compiled=False, tip="hand")
    with pytest.raises(RobotFileError, match=r"tip= applies to \.urdf files"):
        load_robot(ROBOTS / "rr.toml", tip="hand")


def test_meshes_are_never_opened(tmp_path: Path) -> None:
    mesh = ('<visual><geometry><mesh filename="/nonexistent/dir/arm.stl"/></geometry></visual>'
            '<collision><geometry><mesh filename="package://nowhere/arm.dae"/></geometry>'
            '</collision>')
    text = robot_xml(BASE.replace('<link name="a">', f'<link name="a">{mesh}') + JOINT)
    robot = load_robot(write(tmp_path, "r.urdf", text), compiled=False)
    assert robot.n == 1 and robot.D([0.3])[0, 0] == pytest.approx(1.0)


def test_continuous_joint_has_no_position_limits(tmp_path: Path) -> None:
    joint = JOINT.replace('type="revolute"', 'type="continuous"').replace(
        'lower="-1" upper="1" ', "")
    robot = load_robot(write(tmp_path, "r.urdf", robot_xml(BASE + joint)), compiled=False)
    assert robot.lower[0] == -np.inf and robot.upper[0] == np.inf
    assert robot.desc.links[0].torque_max == 1.0


FIXED_TOML = """
[[link]]
name = "upper"
joint = "R"
origin = {xyz = [0.0, 0.0, 0.3], rpy = [0.0, 0.0, 0.0]}
axis = [0.0, 0.0, 1.0]
mass = 2.0
com = [0.2, 0.0, 0.0]
inertia = [0.01, 0.02, 0.03, 0.001, 0.0, 0.0]

[[link]]
name = "bracket"
joint = "F"
origin = {xyz = [0.4, 0.0, 0.0], rpy = [90.0, 0.0, 0.0]}
mass = 0.5
com = [0.0, 0.05, 0.0]
inertia = [0.001, 0.002, 0.003]
inertia_rpy = [0.0, 30.0, 0.0]

[[link]]
name = "slider"
joint = "P"
origin = {xyz = [0.0, 0.1, 0.0], rpy = [0.0, 45.0, 0.0]}
axis = [1.0, 0.0, 0.0]
mass = 1.0
com = [0.1, 0.0, 0.0]
inertia = [0.005, 0.005, 0.005]
limits = [-0.2, 0.2]

[[link]]
name = "tool"
joint = "F"
origin = {xyz = [0.0, 0.0, 0.1]}
mass = 0.0
com = [0.0, 0.0, 0.0]
inertia = [0.0, 0.0, 0.0]
"""


def test_fixed_links_in_toml_match_pinocchio(tmp_path: Path) -> None:
    """A fixed link between a revolute and a prismatic joint, against Pinocchio's model."""
    robot = load_robot(write(tmp_path, "robot.toml", FIXED_TOML), compiled=False)
    assert robot.n == 2 and robot.joint_types == "RP"
    assert [f.name for f in robot.desc.tool_frames] == ["bracket", "tool"]
    assert robot.desc.links[0].mass == 2.5
    model = pin.Model()
    body1 = pin.Inertia(2.0, np.array([0.2, 0.0, 0.0]),
                        np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.03]]))
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])),
                        "j1")
    model.appendBodyToJoint(j1, body1, pin.SE3.Identity())
    bracket = pin.SE3(rpy_matrix(np.pi / 2, 0.0, 0.0), np.array([0.4, 0.0, 0.0]))
    rot = rpy_matrix(0.0, np.pi / 6, 0.0)
    model.appendBodyToJoint(j1, pin.Inertia(0.5, np.array([0.0, 0.05, 0.0]),
                                            rot @ np.diag([0.001, 0.002, 0.003]) @ rot.T),
                            bracket)
    slider = bracket * pin.SE3(rpy_matrix(0.0, np.pi / 4, 0.0), np.array([0.0, 0.1, 0.0]))
    j2 = model.addJoint(j1, pin.JointModelPX(), slider, "j2")
    model.appendBodyToJoint(j2, pin.Inertia(1.0, np.array([0.1, 0.0, 0.0]), 0.005 * np.eye(3)),
                            pin.SE3.Identity())
    assert_matches_pinocchio(robot, model)
    data = model.createData()
    q = np.array([0.7, 0.1])
    pin.forwardKinematics(model, data, q)
    tool = data.oMi[j2] * pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))
    np.testing.assert_allclose(robot.tool_frame("tool", q), tool.homogeneous, atol=1e-12)
    np.testing.assert_allclose(robot.tool_frame("bracket", q), (data.oMi[j1] * bracket).homogeneous,
                               atol=1e-12)


def test_fixed_link_keys(tmp_path: Path) -> None:
    text = FIXED_TOML.replace('joint = "F"\norigin = {xyz = [0.4',
                              'joint = "F"\nlimits = [0.0, 1.0]\norigin = {xyz = [0.4')
    with pytest.raises(RobotFileError, match=r"link 2 \(bracket\): field 'limits': unknown key"):
        load_robot(write(tmp_path, "robot.toml", text), compiled=False)
    only_fixed = FIXED_TOML.split("[[link]]")[2]
    with pytest.raises(RobotFileError, match=r"robot: field 'link': expected at least one "
                                             r"moving \(R or P\) link"):
        load_robot(write(tmp_path, "robot.toml", "[[link]]" + only_fixed), compiled=False)


def test_robot_files_lists_the_urdf_of_an_overlay() -> None:
    assert robot_files(ROBOTS / "ur5_overlay.toml") == (ROBOTS / "ur5_overlay.toml",
                                                        ROBOTS / "ur5.urdf")
    assert robot_files(ROBOTS / "ur5.urdf") == (ROBOTS / "ur5.urdf",)
    assert robot_files(ROBOTS / "puma560.toml") == (ROBOTS / "puma560.toml",)


def test_non_utf8_urdf_is_refused_before_parsing(tmp_path: Path) -> None:
    """A DOCTYPE cannot hide in another encoding: only UTF-8 text is scanned and parsed."""
    path = tmp_path / "r.urdf"
    path.write_bytes(BILLION_LAUGHS.replace('version="1.0"', 'version="1.0" encoding="utf-16"')
                     .encode("utf-16"))
    with pytest.raises(RobotFileError, match=r"r\.urdf: not UTF-8 text \(byte 0xff at offset 0\)"):
        load_robot(path, compiled=False)


def test_provenance_covers_the_urdf_behind_an_overlay(tmp_path: Path) -> None:
    from robocert.provenance import robot_sha256

    urdf = tmp_path / "ur5.urdf"
    urdf.write_bytes((ROBOTS / "ur5.urdf").read_bytes())
    overlay = tmp_path / "ur5_overlay.toml"
    overlay.write_text((ROBOTS / "ur5_overlay.toml").read_text())
    before = robot_sha256(overlay)
    urdf.write_bytes(urdf.read_bytes().replace(b'mass value="', b'mass value="1', 1))
    assert robot_sha256(overlay) != before
    # a plain robot file is fingerprinted by its bytes alone, as before overlays existed
    rr = ROBOTS / "rr.toml"
    import hashlib
    assert robot_sha256(rr) == hashlib.sha256(rr.read_bytes()).hexdigest()
