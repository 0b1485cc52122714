"""The simulate stage uses a certificate.json of its output folder only when that
certificate was computed for the task's robot file and [certify]/[domain] settings."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from certifier.gains import certified_value
from robocert.cli import main
from robocert.errors import CertificateError
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "examples" / "tasks" / "pendulum_pd_ff.toml"
PENDULUM = ROOT / "examples" / "robots" / "pendulum.toml"
PD_GRAVITY = ["--set", "simulate.controller=pd_gravity", "--set", "simulate.t_end=5.0"]


def _simulate(out: Path, kp: float) -> int:
    return main(["simulate", str(TASK), "--out", str(out), *PD_GRAVITY,
                 "--set", f"simulate.Kp={kp}"])


def test_certificate_of_another_robot_is_refused(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    # A 0.1 kg pendulum has beta = m g l = 1 N m / rad, so Kp = 2 would pass eq. 1.5 with
    # its certificate; the task's 1 kg pendulum (beta = 10) must not use it.
    light = tmp_path / "light.toml"
    light.write_text(PENDULUM.read_text().replace("mass = 1.0 ", "mass = 0.1 "))
    out = tmp_path / "out"
    assert main(["certify", str(light), "--out", str(out)]) == 0
    cert = json.loads((out / "certificate.json").read_text())
    assert certified_value(cert, "beta") == pytest.approx(1.0, rel=1e-6)
    capsys.readouterr()
    assert _simulate(out, 2.0) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"certificate.json: certifies the robot file {light.resolve()}, not " \
           f"{PENDULUM.resolve()}" in err
    assert not (out / "simulation.json").exists()
    task = load_task(TASK, PD_GRAVITY[1::2])
    with pytest.raises(CertificateError, match=r"certifies the robot file .*light\.toml, not "
                                               r".*pendulum\.toml"):
        certified_value(cert, "beta", task=task, path=out / "certificate.json")


def test_certificate_of_the_same_robot_is_used(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    # The task's own robot: beta = m g l = 10 (cos q = 1 at q = 0), so Kp = 2 is refused by
    # eq. 1.5 and Kp = 12 runs within the guarantee.
    out = tmp_path / "out"
    assert main(["certify", str(TASK), "--out", str(out)]) == 0
    cert = json.loads((out / "certificate.json").read_text())
    assert certified_value(cert, "beta", task=load_task(TASK)) == pytest.approx(10.0,
                                                                                rel=1e-6)
    capsys.readouterr()
    assert _simulate(out, 2.0) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and r"k_pi > beta" in err and "beta=10" in err
    assert _simulate(out, 12.0) == 0
    data = json.loads((out / "simulation.json").read_text())
    assert data["within_guarantee"] is True and data["guarantee"]["values"]["beta"] == \
        pytest.approx(10.0, rel=1e-6)
    assert data["certificate"] == str(out / "certificate.json")
