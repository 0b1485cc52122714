"""Robot description files: every validation message, and the CLI's exit code 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dynamics import load_robot
from dynamics.description import FieldReader
from robocert.cli import main
from robocert.errors import RobotFileError, TaskFileError
from robocert.tasks import load_task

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
