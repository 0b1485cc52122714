"""Robot description files: every validation message, and the CLI's exit code 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robocert.cli import main
from robocert.dynamics import ROBOT_KINDS, ClosedChainRobot, DCMotor, Robot, SerialRobot, load_robot
from robocert.errors import RobotFileError, TaskFileError
from robocert.fields import MAX_TOML_BYTES, FieldReader, load_toml
from robocert.tasks import load_task

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"

GOOD_LINK = """
[[link]]
name = "arm"
joint = "R"
alpha = 0.0
a = 0.0
d = 0.0
theta = 0.0
mass = 1.0
com = [0.5, 0.0, 0.0]
inertia = [0.01, 0.02, 0.03]
"""


def write(tmp_path: Path, text: str, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_good_file_units_and_inertia_forms(tmp_path: Path) -> None:
    text = GOOD_LINK.replace('alpha = 0.0', 'alpha = 90.0').replace(
        "inertia = [0.01, 0.02, 0.03]", "inertia = [0.02, 0.03, 0.04, 0.001, 0.002, 0.003]")
    text += "limits = [-90.0, 45.0]\nvelocity_max = 180.0\n"
    robot = load_robot(write(tmp_path, 'gravity = [0.0, 0.0, -9.81]\n' + text))
    link = robot.desc.links[0]
    assert link.alpha == pytest.approx(np.pi / 2)
    assert link.limits == pytest.approx((-np.pi / 2, np.pi / 4))
    assert link.velocity_max == pytest.approx(np.pi)
    assert link.inertia[0, 1] == 0.001 and link.inertia[1, 2] == 0.003
    assert robot.name == "robot"


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("mass = 1.0\n", ""),
         r"robot\.toml: link 1 \(arm\): field 'mass': missing required field"),
        (("mass = 1.0", 'mass = "heavy"'), r"field 'mass': expected a number, got str"),
        (("mass = 1.0", "mass = -1.0"), r"field 'mass': must be >= 0, got -1\.0"),
        (("mass = 1.0", "mass = nan"), r"field 'mass': must be finite, got nan"),
        (("joint = \"R\"", "joint = \"S\""), r"field 'joint': must be one of 'R', 'P', got 'S'"),
        (("theta = 0.0", "theta = 0.0\ncolour = 1"), r"field 'colour': unknown key"),
        (("com = [0.5, 0.0, 0.0]", "com = [0.5, 0.0]"), r"field 'com': expected 3 numbers, got 2"),
        (("inertia = [0.01, 0.02, 0.03]", "inertia = [[1, 2, 0], [0, 1, 0], [0, 0, 1]]"),
         r"field 'inertia': must be symmetric"),
        (("inertia = [0.01, 0.02, 0.03]", "inertia = [0.01, -0.02, 0.03]"),
         r"field 'inertia': must be positive semidefinite"),
        (("inertia = [0.01, 0.02, 0.03]", "inertia = [1, 0, 0, 0, 1, 0, 0, 0, 1]"),
         r"field 'inertia': 9 numbers must be given as a 3x3 nested list"),
        (("theta = 0.0", "theta = 0.0\nlimits = [10.0, -10.0]"),
         r"field 'limits': lower 10\.0 > upper -10\.0"),
        (("theta = 0.0", "theta = 0.0\nrotor_inertia = -0.1"),
         r"field 'rotor_inertia': must be >= 0"),
    ],
)
def test_link_errors_name_file_link_and_field(tmp_path: Path, edit: tuple[str, str],
                                              match: str) -> None:
    path = write(tmp_path, GOOD_LINK.replace(*edit))
    with pytest.raises(RobotFileError, match=match) as info:
        load_robot(path)
    assert info.value.file == str(path)


PRISMATIC_LINK = GOOD_LINK.replace('joint = "R"', 'joint = "P"')


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (GOOD_LINK.replace("mass = 1.0", "mass = 1e308"),
         r"robot\.toml: link 1 \(arm\): field 'mass': must be within \[0, 1e6\] kg, "
         r"got 1e\+308$"),
        (GOOD_LINK.replace("\na = 0.0", "\na = 1e308"),
         r"link 1 \(arm\): field 'a': must be within \[-1000, 1000\] m, got 1e\+308$"),
        (GOOD_LINK.replace("d = 0.0", "d = -1001.0"),
         r"field 'd': must be within \[-1000, 1000\] m, got -1001$"),
        (GOOD_LINK.replace("com = [0.5, 0.0, 0.0]", "com = [0.5, 2e3, 0.0]"),
         r"field 'com': entries must be within \[-1000, 1000\] m, got 2000$"),
        (GOOD_LINK.replace("inertia = [0.01, 0.02, 0.03]", "inertia = [0.01, 1e308, 0.03]"),
         r"field 'inertia': entries must be within \[-1e6, 1e6\] kg m\^2, got 1e\+308$"),
        (GOOD_LINK.replace("theta = 0.0", "theta = 0.0\nrotor_inertia = 1e7"),
         r"field 'rotor_inertia': must be within \[0, 1e6\] kg m\^2, got 1e\+07$"),
        (PRISMATIC_LINK + "limits = [-1e300, 1e300]\n",
         r"field 'limits': entries must be within \[-1000, 1000\] m, got -1e\+300$"),
        (GOOD_LINK + "limits = [-1e300, 1e300]\n",
         r"field 'limits': entries must be within \[-3600, 3600\] deg, got -1e\+300$"),
        (GOOD_LINK.replace("alpha = 0.0", "alpha = 1e308"),
         r"field 'alpha': must be within \[-360, 360\] deg, got 1e\+308$"),
        (GOOD_LINK + "velocity_max = 1e300\n",
         r"field 'velocity_max': must be within \(0, 1e6\] deg/s, got 1e\+300$"),
        (PRISMATIC_LINK + "acceleration_max = 1e300\n",
         r"field 'acceleration_max': must be within \(0, 1e8\] m/s\^2, got 1e\+300$"),
        (GOOD_LINK + "motor_torque_max = 1e300\n",
         r"field 'motor_torque_max': must be within \(0, 1e6\] N m, got 1e\+300$"),
        (GOOD_LINK + "viscous = 1e300\n", r"field 'viscous': must be within \[0, 1e6\]"),
        ("gravity = [0.0, 0.0, -1e308]\n" + GOOD_LINK,
         r"robot\.toml: robot: field 'gravity': entries must be within \[-1000, 1000\] m/s\^2, "
         r"got -1e\+308$"),
        ("gravity = [700.0, 700.0, 700.0]\n" + GOOD_LINK,
         r"robot: field 'gravity': norm must be <= 1000 m/s\^2, got 1212\.44$"),
        (GOOD_LINK + "[base]\nposition = [0.0, 1e308, 0.0]\n",
         r"base: field 'position': entries must be within \[-1000, 1000\] m, got 1e\+308$"),
    ],
)
def test_physical_ranges(tmp_path: Path, text: str, match: str) -> None:
    """Huge finite numbers are refused with the range allowed (description.py's docstring)."""
    path = write(tmp_path, text)
    with pytest.raises(RobotFileError, match=match) as info:
        load_robot(path, compiled=False)
    assert info.value.file == str(path)


def test_values_at_the_range_limits_are_accepted(tmp_path: Path) -> None:
    text = (PRISMATIC_LINK.replace("mass = 1.0", "mass = 1e6").replace("\na = 0.0", "\na = 1e3")
            + "limits = [-1e3, 1e3]\n")
    robot = load_robot(write(tmp_path, "gravity = [0.0, 0.0, -1e3]\n" + text), compiled=False)
    link = robot.desc.links[0]
    assert link.mass == 1e6 and link.a == 1e3 and link.limits == (-1e3, 1e3)
    assert np.all(np.isfinite(robot.D(np.zeros(1))))


def test_unknown_kind_lists_the_kinds(tmp_path: Path) -> None:
    path = write(tmp_path, 'kind = "warp_drive"\n' + GOOD_LINK)
    with pytest.raises(RobotFileError, match=r"robot\.toml: robot: field 'kind': unknown robot "
                                             r"kind 'warp_drive'; allowed kinds: 'serial', "
                                             r"'closed_chain', 'dc_motor'$") as info:
        load_robot(path)
    assert info.value.field == "kind"
    with pytest.raises(RobotFileError, match=r"field 'kind': unknown robot kind 3"):
        load_robot(write(tmp_path, "kind = 3\n" + GOOD_LINK))
    assert ROBOT_KINDS == ("serial", "closed_chain", "dc_motor")


@pytest.mark.parametrize("opening", ["[", "{a = "])
def test_deeply_nested_toml_is_one_line_error(tmp_path: Path, opening: str) -> None:
    closing = {"[": "]", "{a = ": "}"}[opening]
    path = tmp_path / "deep.toml"
    path.write_text("x = " + opening * 100_000 + closing * 100_000 + "\n")
    with pytest.raises(RobotFileError, match=r"deep\.toml: not valid TOML \(arrays or inline "
                                             r"tables nested too deeply to parse\)$") as info:
        load_robot(path)
    assert "\n" not in str(info.value)
    with pytest.raises(TaskFileError, match=r"deep\.toml: not valid TOML \(arrays or inline"):
        load_task(path)


def test_oversized_toml_is_refused_before_parsing(tmp_path: Path) -> None:
    path = tmp_path / "huge.toml"
    with path.open("wb") as fh:           # a valid TOML file: one long comment
        fh.write(b"#" + b" " * MAX_TOML_BYTES + b"\n")
    assert MAX_TOML_BYTES == 16 * 1024 * 1024
    with pytest.raises(RobotFileError, match=r"huge\.toml: larger than 16 MiB; refusing to "
                                             r"parse it as a TOML file$"):
        load_toml(path)
    with pytest.raises(TaskFileError, match=r"huge\.toml: larger than 16 MiB"):
        load_toml(path, TaskFileError)
    small = write(tmp_path, "# " + " " * 1000 + "\nx = 1\n", "small.toml")
    assert load_toml(small) == {"x": 1}


def test_invalid_toml_message_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match=r"bad\.toml: not valid TOML \(.*line 2.*\)$") as info:
        load_robot(write(tmp_path, 'name = "x"\nmass = = 1\n', "bad.toml"))
    assert "\n" not in str(info.value)


_MODEL_TYPE = {"dc_motor": DCMotor, "rpdr": ClosedChainRobot, "delta": ClosedChainRobot}


@pytest.mark.parametrize("path", [
    pytest.param(p, id=p.stem) for p in sorted(ROBOTS.glob("*.toml"))])
def test_bundled_robots_satisfy_the_robot_protocol(path: Path) -> None:
    robot = load_robot(path, compiled=False)
    assert type(robot) is _MODEL_TYPE.get(path.stem, SerialRobot)
    q = np.full(robot.n, -2.0)      # inside the RPDR's region D (rad)
    dq, ddq = np.linspace(-0.5, 0.5, robot.n), np.linspace(0.3, -0.3, robot.n)
    u = robot.inverse_dynamics(q, dq, ddq)
    # the Euler-Lagrange form through the protocol's methods (eq. 1.1)
    np.testing.assert_allclose(u, robot.D(q) @ ddq + robot.C(q, dq) @ dq + robot.g(q),
                               rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(robot.forward_dynamics(q, dq, u), ddq, rtol=1e-8, atol=1e-8)
    assert isinstance(robot.name, str) and robot.name
    assert robot.sym.D is not None and robot.sym.inverse_dynamics is not None
    assert isinstance(robot, Robot)


def test_file_level_errors(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match=r"missing\.toml: file not found"):
        load_robot(tmp_path / "missing.toml")
    with pytest.raises(RobotFileError, match=r"bad\.toml: not valid TOML"):
        load_robot(write(tmp_path, "mass = = 1", "bad.toml"))
    with pytest.raises(RobotFileError, match=r"robot: field 'link': missing required field"):
        load_robot(write(tmp_path, 'name = "x"\nkind = "serial"\n'))
    with pytest.raises(RobotFileError, match=r"robot: field 'gravity': expected 3 numbers"):
        load_robot(write(tmp_path, "gravity = [0, 1]\n" + GOOD_LINK))
    with pytest.raises(RobotFileError, match=r"robot: field 'wheels': unknown key"):
        load_robot(write(tmp_path, "wheels = 4\n" + GOOD_LINK))
    with pytest.raises(RobotFileError, match=r"base: field 'rpy': expected 3 numbers"):
        load_robot(write(tmp_path, GOOD_LINK + "[base]\nrpy = [0, 0]\n"))


def test_unreadable_files(tmp_path: Path) -> None:
    # Latin-1 bytes (0xe9 = e acute) are not UTF-8: a clear error, no UnicodeDecodeError.
    latin = tmp_path / "latin.toml"
    latin.write_bytes('name = "bras articul\u00e9"\n'.encode("latin-1") + GOOD_LINK.encode())
    with pytest.raises(RobotFileError, match=r"latin\.toml: not UTF-8 text \(byte 0xe9 at "
                                             r"offset 20\); TOML files must be UTF-8"):
        load_robot(latin)
    with pytest.raises(TaskFileError, match=r"latin\.toml: not UTF-8 text"):
        load_task(latin)
    # a path below a regular file: an OSError other than "not found"
    with pytest.raises(RobotFileError, match=r"latin\.toml/x\.toml: cannot be read \(Not a "
                                             r"directory\)"):
        load_robot(latin / "x.toml")
    with pytest.raises(RobotFileError, match=r"is a directory, expected a TOML file"):
        load_robot(tmp_path)


@pytest.mark.parametrize(("lengths", "value", "match"), [
    ((1, 1), [1.0, 2.0], r"field 'k': expected 1 number, got 2$"),
    (1, "x", r"field 'k': expected a list of 1 number, got str$"),
    ((3, 6), [1.0], r"field 'k': expected 3 or 6 numbers, got 1$"),
    ((3, 6, 9, 6), [1.0], r"field 'k': expected 3, 6 or 9 numbers, got 1$"),
    (2, [1.0], r"field 'k': expected 2 numbers, got 1$"),
])
def test_vector_length_messages(lengths: int | tuple[int, ...], value: object,
                                match: str) -> None:
    reader = FieldReader("f.toml", "item", {"k": value})
    with pytest.raises(RobotFileError, match=r"^f\.toml: item: " + match):
        reader.vector("k", lengths)


def test_overrides_are_validated() -> None:
    task = load_task("examples/robots/rr.toml", ["plan.v_max=3", "simulate.controller=pd"])
    assert task.sections["plan"]["v_max"] == 3
    assert task.sections["simulate"]["controller"] == "pd"
    assert task.reader("plan").fail("v_max", "x").file == "--set"
    with pytest.raises(TaskFileError, match=r"--set: plan: expected section\.key=value"):
        load_task("examples/robots/rr.toml", ["plan"])
    with pytest.raises(TaskFileError, match=r"--set: wrong\.key=1: field 'wrong': unknown section"):
        load_task("examples/robots/rr.toml", ["wrong.key=1"])


def test_task_file_errors(tmp_path: Path) -> None:
    with pytest.raises(TaskFileError, match=r"task\.toml: field 'robot': missing"):
        load_task(write(tmp_path, "[domain]\ne = 1\n", "task.toml"))
    with pytest.raises(TaskFileError, match=r"task\.toml: field 'robot': robot file .* not found"):
        load_task(write(tmp_path, 'robot = "nope.toml"\n', "task.toml"))
    robot = write(tmp_path, GOOD_LINK)
    with pytest.raises(TaskFileError, match=r"task\.toml: field 'dommain': unknown section"):
        load_task(write(tmp_path, f'robot = "{robot.name}"\n[dommain]\ne = 1\n', "task.toml"))


def test_cli_bad_input_exits_2_without_traceback(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, GOOD_LINK.replace("mass = 1.0", "mass = -2.0"))
    out = tmp_path / "out"
    assert main(["certify", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robocert: error: ") and "field 'mass': must be >= 0" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert not out.exists()


def test_cli_demo_prints_models(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--models-only"]) == 0
    text = capsys.readouterr().out
    assert "PUMA 560" in text and "RR arm" in text and "Christoffel" in text


@pytest.mark.parametrize(("body", "match"), [
    ("tau = 1e-308\nK = 1.0", r"field 'tau': must be within \[1e-06, 1e\+06\] s, got 1e-308"),
    ("tau = 0.1\nK = 1e308", r"field 'K': must be within .*rad/\(V s\), got 1e\+308"),
    ("tau = 0.1\nK = 1e-9", r"field 'K': must be within \[1e-06, 1e\+06\] rad/\(V s\)"),
])
def test_dc_motor_parameters_in_range(tmp_path: Path, body: str, match: str) -> None:
    with pytest.raises(RobotFileError, match=match):
        load_robot(write(tmp_path, f'kind = "dc_motor"\n{body}\n', "motor.toml"))


def test_dc_motor_gravity_derivative_is_zero() -> None:
    motor = load_robot(ROBOTS / "dc_motor.toml", compiled=False)
    assert motor.dg(np.zeros(1)).tolist() == [[0.0]]
    assert float(motor.sym.dg(0.3)) == 0.0
