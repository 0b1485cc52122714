"""`robocert demo --out DIR`: the whole pipeline on the bundled examples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robocert import demo
from robocert.cli import main
from robocert.tasks import load_task

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow
def test_demo_runs_the_rpdr_circle(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`robocert demo --out DIR` is `robocert run examples/tasks/rpdr_circle.toml --out DIR`."""
    assert main(["demo", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name in ("certificate.json", "plan.json", "trajectory.npz", "simulation.json",
                 "report.md", "report.html"):
        assert (tmp_path / name).is_file(), name
    cert = json.loads((tmp_path / "certificate.json").read_text())
    plan = json.loads((tmp_path / "plan.json").read_text())
    sim = json.loads((tmp_path / "simulation.json").read_text())
    # the five lines say what the files hold
    assert len(lines) == 5
    assert lines[0].startswith("robot: Rice Planar Delta Robot (")
    assert lines[1] == (f"certificate: proven: c1 = {cert['c1']['value']:.6g} proven, "
                        f"c2 = {cert['c2']['value']:.6g} proven; r = {cert['r']:.4g} rad, "
                        f"m = {cert['m']}")
    assert plan["verified"] and lines[2].startswith(
        f"plan: verified: duration {plan['duration']:.4g} s, max ||qdot|| <= "
        f"{plan['qdot_norm_max']:.4g} rad/s")
    assert sim["verdict"] == "pass" and sim["within_guarantee"] is True
    assert lines[3] == "simulation: verdict pass, within the guarantee"
    assert lines[4] == f"report: {tmp_path / 'report.html'}"
    report = (tmp_path / "report.md").read_text()
    assert report.index("## Domain") < report.index("## Plan") < report.index("## Simulation")


def test_models_only_prints_every_kind_of_robot(capsys: pytest.CaptureFixture[str]) -> None:
    robots = Path(__file__).resolve().parents[1] / "examples" / "robots"
    argv = ["demo", "--models-only", "--robots", str(robots / "dc_motor.toml"),
            str(robots / "rpdr.toml"), str(robots / "rr.toml")]
    assert main(argv) == 0
    text = capsys.readouterr().out
    # the DC motor of eq. 5.1 of Rueda Meza: tau qdd + qd = K v with tau = 0.1 s
    assert "a 1-dof plant" in text and "D = [[0.1]]" in text
    assert "closed chain, 2 actuated of 4 joints" in text
    assert "=== RR arm (Fig. 2.3) (RR)" in text and "C(q, qdot) [eq. 2.2]" in text


def test_show_prints_the_models_of_robot_and_task_files(
        capsys: pytest.CaptureFixture[str]) -> None:
    examples = Path(__file__).resolve().parents[1] / "examples"
    argv = ["show", str(examples / "robots" / "rr.toml"),
            str(examples / "tasks" / "pendulum_pd_ff.toml")]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "=== RR arm (Fig. 2.3) (RR)" in text
    # the pendulum of the task: g(q) = m g l sin(q) = 10 sin(30 deg) = 5 N m
    assert "=== pendulum (m = l = 1, g = 10) (R)" in text and "g(q) [N m] =\n[5.]" in text


def test_demo_files_ship_with_the_package() -> None:
    """The demo reads copies of the examples inside the package (package data of the
    wheel), byte for byte the files of examples/, the task naming the copied robot."""
    package = Path(demo.__file__).resolve().parent
    assert demo.DATA == package / "data"
    shipped = sorted(p.relative_to(demo.DATA).as_posix() for p in demo.DATA.rglob("*.toml"))
    assert shipped == ["robots/puma560.toml", "robots/rpdr.toml", "robots/rr.toml",
                       "tasks/rpdr_circle.toml"]
    for rel in shipped:
        assert (demo.DATA / rel).read_bytes() == (EXAMPLES / rel).read_bytes(), rel
    assert load_task(demo.DEMO_TASK).robot_path == demo.DEMO_ROBOT
    assert all(p.parent == demo.DATA / "robots" for p in demo.DEFAULT_ROBOTS)


def test_demo_without_its_files_says_what_to_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """An installation without the package data: exit 2, the missing file named and the
    command that takes a path instead; no traceback, nothing written."""
    missing = tmp_path / "data" / "tasks" / "rpdr_circle.toml"
    monkeypatch.setattr(demo, "DEMO_TASK", missing)
    assert main(["demo", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == (f"robocert: error: {missing}: this installation of robocert lacks the "
                   "example file of the demo; run a task file instead: robocert run "
                   "TASK.toml --out DIR\n")
    assert not (tmp_path / "out" / "certificate.json").exists()
    robot = tmp_path / "data" / "robots" / "rr.toml"
    monkeypatch.setattr(demo, "DEFAULT_ROBOTS", (robot,))
    assert main(["demo", "--models-only"]) == 2
    assert capsys.readouterr().err.endswith(
        f"{robot}: this installation of robocert lacks the example file of the demo; name "
        "robot files instead: robocert show ROBOT.toml\n")
