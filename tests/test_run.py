"""`robocert run TASK --out DIR`: every stage of a task, reuse of unchanged stages, failures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from robocert.cli import main
from robocert.errors import TaskFileError
from robocert.io import read_json, verified_file
from robocert.pipeline.run import RUN_RECORD, run_task, stages_of
from robocert.tasks import load_task

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PENDULUM = EXAMPLES / "robots" / "pendulum.toml"

#: The pendulum of section 4.6 of Rueda Meza (m = l = 1, g = 10), certified cheaply, a
#: joint path from 0 to 60 deg and PD plus gravity compensation along it (Kp > beta = 10).
CHAIN = f"""robot = "{PENDULUM}"

[certify]
branch_and_bound = false
plots = false
starts = 2
samples = 200
verify_samples = 200
grid_points = 1000

[plan]
path = "joint"
via = [[0.0], [60.0]]
v_max = 2.0
mode = "min_time"

[simulate]
controller = "pd_gravity"
Kp = 50.0
Kv = 14.0
q_d = "trajectory"
t_end = 2.0
f_s = 500.0
"""

FILES = ("certificate.json", "plan.json", "simulation.json")


def _task_file(tmp_path: Path, text: str, name: str = "task.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _mtimes(out: Path) -> dict[str, int]:
    return {name: (out / name).stat().st_mtime_ns for name in FILES if (out / name).is_file()}


def test_stages_follow_the_sections(tmp_path: Path) -> None:
    assert stages_of(load_task(PENDULUM)) == ("certify",)
    assert stages_of(load_task(EXAMPLES / "tasks" / "pendulum_pd_ff.toml")) == ("simulate",)
    assert stages_of(load_task(EXAMPLES / "tasks" / "rpdr_circle.toml")) == (
        "certify", "plan", "simulate")
    empty = _task_file(tmp_path, f'robot = "{PENDULUM}"\n')
    with pytest.raises(TaskFileError, match="nothing to run"):
        stages_of(load_task(empty))


def test_run_end_to_end_prints_five_lines(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["run", str(EXAMPLES / "tasks" / "pendulum_pd_ff.toml"), "--out",
                 str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""  # no progress display when stderr is not a terminal
    lines = captured.out.splitlines()
    assert len(lines) == 5
    for name in ("simulation.json", "simulation.npz", "report.html", "report.md", RUN_RECORD,
                 "robocert.manifest.json"):
        assert (out / name).is_file(), name
    sim = read_json(out / "simulation.json")
    # Fig. 3 of section 4.6 of Rueda Meza: with Kp = 0.1 q ends at 69.44 rad, not q_d
    assert math.isclose(sim["final"]["q"][0], 69.44, abs_tol=0.01)
    assert sim["verdict"] == "fail"
    assert lines[0] == f"robot: pendulum (m = l = 1, g = 10) ({PENDULUM})"
    assert lines[1].startswith("certificate: not run")
    assert lines[2].startswith("plan: not run")
    assert lines[3].startswith("simulation: verdict fail, ")
    assert lines[4] == f"report: {out / 'report.html'}"
    verified_file(out / "report.html")  # committed with the manifest


def test_unchanged_stages_are_reused(tmp_path: Path) -> None:
    task = _task_file(tmp_path, CHAIN)
    out = tmp_path / "out"
    first = run_task(load_task(task), out)
    assert first.actions == {"certify": "ran", "plan": "ran", "simulate": "ran"}
    cert = read_json(out / "certificate.json")
    assert cert["bounds"]["beta"]["proven"]
    # beta = m g l = 10 N m/rad for the pendulum: |dg/dq| = m g l |cos q|
    assert math.isclose(cert["bounds"]["beta"]["value"], 10.0, rel_tol=1e-6)
    assert first.summary[3] == "simulation: verdict pass, within the guarantee"
    before = _mtimes(out)
    assert len(before) == 3

    again = run_task(load_task(task), out)
    assert again.actions == {"certify": "reused", "plan": "reused", "simulate": "reused"}
    assert _mtimes(out) == before
    assert again.summary == first.summary

    sim_only = run_task(load_task(task, ["simulate.Kv=6"]), out)
    assert sim_only.actions == {"certify": "reused", "plan": "reused", "simulate": "ran"}
    now = _mtimes(out)
    assert now["certificate.json"] == before["certificate.json"]
    assert now["plan.json"] == before["plan.json"]
    assert now["simulation.json"] != before["simulation.json"]
    assert read_json(out / "simulation.json")["gains"]["Kv"] == [[6.0]]

    plan_on = run_task(load_task(task, ["simulate.Kv=6", "plan.v_max=1.5"]), out)
    assert plan_on.actions == {"certify": "reused", "plan": "ran", "simulate": "ran"}
    assert read_json(out / "plan.json")["v_max"] == 1.5

    every = run_task(load_task(task, ["simulate.Kv=6", "plan.v_max=1.5",
                                      "domain.note='other settings'"]), out)
    assert every.actions == {"certify": "ran", "plan": "ran", "simulate": "ran"}
    assert (out / "certificate.json").stat().st_mtime_ns != now["certificate.json"]


def test_a_failing_stage_keeps_the_finished_ones(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    task = _task_file(tmp_path, CHAIN.split("[certify]")[0]
                      + "[plan]" + CHAIN.split("[plan]")[1])
    out = tmp_path / "out"
    assert main(["run", str(task), "--out", str(out), "--set", "simulate.Kv=-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("robocert: error: ")
    assert "Kv" in err
    for name in ("plan.json", "trajectory.npz"):
        verified_file(out / name)  # committed and intact
    assert not (out / "simulation.json").exists()
    assert not (out / "report.html").exists()
    record = json.loads((out / RUN_RECORD).read_text())
    assert set(record["stages"]) == {"plan"}
    plan_mtime = (out / "plan.json").stat().st_mtime_ns

    fixed = run_task(load_task(task), out)
    assert fixed.actions == {"plan": "reused", "simulate": "ran"}
    assert (out / "plan.json").stat().st_mtime_ns == plan_mtime

    # a stage file changed behind the manifest's back is computed again; the plan is
    # deterministic, so plan.json and trajectory.npz come back with the same SHA-256 and the
    # simulation, whose inputs are those digests, is still reused
    npz = (out / "trajectory.npz").read_bytes()
    (out / "trajectory.csv").write_text("edited\n")
    redo = run_task(load_task(task), out)
    assert redo.actions == {"plan": "ran", "simulate": "reused"}
    assert (out / "trajectory.npz").read_bytes() == npz
    verified_file(out / "trajectory.csv")


def test_report_renders_again_from_the_files(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["run", str(EXAMPLES / "tasks" / "pendulum_pd_ff.toml"), "--out",
                 str(out)]) == 0
    page = (out / "report.html").read_bytes()
    (out / "report.html").unlink()
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"report: {out / 'report.html'}"
    assert (out / "report.html").read_bytes() == page
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no certificate.json, plan.json or simulation.json" in capsys.readouterr().err


@pytest.mark.slow
def test_puma560_regulation_takes_kp_above_the_certified_beta(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    task_file = EXAMPLES / "tasks" / "puma560_regulation.toml"
    out = tmp_path / "puma"
    outcome = run_task(load_task(task_file), out)
    beta = read_json(out / "certificate.json")["bounds"]["beta"]
    assert beta["proven"] and beta["scope"] == "global"
    # between the largest ||dg/dq|| found (47.094 N m/rad) and the seed's closed form
    # b of eq. 3.17-3.21 (47.92)
    assert 47.09 <= beta["attained"] <= beta["value"] <= 47.92
    kp = load_task(task_file).sections["simulate"]["Kp"]
    assert kp > beta["value"]  # eq. 1.5, Theorem 4.1
    sim = read_json(out / "simulation.json")
    assert sim["verdict"] == "pass" and sim["within_guarantee"] is True
    assert sim["guarantee"]["values"]["beta"] == beta["value"]
    assert outcome.summary[3] == "simulation: verdict pass, within the guarantee"
    # a Kp below beta is refused, and the certificate is reused for that run
    capsys.readouterr()
    assert main(["run", str(task_file), "--out", str(out), "--set", "simulate.Kp=40"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "beta" in err
