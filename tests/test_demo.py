"""`robocert demo --out DIR`: the whole pipeline on the bundled examples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robocert.cli import main


def test_demo_runs_the_pipeline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    circle = tmp_path / "rpdr_circle"
    for name in ("certificate.json", "plan.json", "trajectory.npz", "simulation.json",
                 "report.md"):
        assert (circle / name).is_file(), name
    cert = json.loads((circle / "certificate.json").read_text())
    plan = json.loads((circle / "plan.json").read_text())
    sim = json.loads((circle / "simulation.json").read_text())
    # what the demo prints is what the files hold
    assert f"c1 = {cert['c1']['value']:.4f}" in text and f"m = {cert['m']}" in text
    assert f"r* = {cert['restart']['r']:.5f} rad, m* = {cert['restart']['m']}" in text
    assert f"{plan['duration']:.4f} s" in text and plan["verified"]
    assert sim["verdict"] == "pass" and sim["within_guarantee"] is True
    assert "within the guarantee" in text
    report = (circle / "report.md").read_text()
    assert report.index("## Domain") < report.index("## Plan") < report.index("## Simulation")
    rr = json.loads((tmp_path / "rr" / "certificate.json").read_text())
    assert rr["classes"]["BD"] and rr["classes"]["BGJ"]
    assert f"gamma = {rr['bounds']['gamma']['value']:.4g}" in text
