"""The pipeline stages as the CLI runs them: what they blame when the input is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest

from robocert.cli import main


def test_robot_field_naming_a_non_robot_file(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "notes.txt"
    other.write_text("root:x:0:0:root:/root:/bin/bash\n")
    task = tmp_path / "tasks" / "task.toml"
    task.parent.mkdir()
    task.write_text('robot = "../notes.txt"\n[plan]\npath = "joint"\n')
    out = tmp_path / "out"
    assert main(["plan", str(task), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{task}: field 'robot': names {other}, which is not a usable robot file" in err
    assert "not valid TOML" in err
    assert not out.exists()


def test_robot_file_errors_inside_the_robot_file_name_the_robot_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    robot = tmp_path / "arm.toml"
    src = (Path(__file__).resolve().parents[1] / "examples" / "robots" / "rr.toml").read_text()
    robot.write_text(src.replace("mass = 1.0", "mass = -1.0", 1))
    task = tmp_path / "task.toml"
    task.write_text('robot = "arm.toml"\n[plan]\npath = "joint"\n')
    assert main(["plan", str(task), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"robocert: error: {robot}: link 1") and "field 'mass'" in err


def test_override_of_a_section_the_stage_does_not_read_is_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rr = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rr.toml"
    assert main(["certify", str(rr), "--out", str(tmp_path / "o"),
                 "--set", "simulate.Kp=3", "--set", "certify.starts=2"]) == 0
    err = capsys.readouterr().err
    assert "robocert: warning: --set simulate.Kp=3: the certify stage does not read " \
           "[simulate]" in err
    assert "certify.starts" not in err


def test_closed_stdout_ends_quietly(tmp_path: Path) -> None:
    """``robocert show ROBOT | head -0``: no traceback when the reader has gone away."""
    import os
    import subprocess
    import sys

    robot = Path(__file__).resolve().parents[1] / "examples" / "robots" / "puma560.toml"
    read_end, write_end = os.pipe()
    os.close(read_end)                        # the reader is gone before anything is written
    try:
        proc = subprocess.run([sys.executable, "-m", "robocert.cli", "show", str(robot)],
                              stdout=write_end, stderr=subprocess.PIPE, cwd=tmp_path,
                              timeout=300, check=False)
    finally:
        os.close(write_end)
    assert proc.returncode == 141
    assert proc.stderr.decode() == ""
