"""`robocert demo --out DIR`: the whole pipeline on the bundled examples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robocert.cli import main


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
