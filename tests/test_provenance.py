"""The simulate stage uses a certificate.json of its output folder only when that
certificate was computed for the task's robot file and [certify]/[domain] settings."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robocert.certifier.gains import certified_value, check_bound_consistent
from robocert.cli import main
from robocert.errors import CertificateError, StageFileError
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


@pytest.mark.parametrize(("bound", "name", "match"), [
    ({"value": 1.0, "attained": 17.7, "proven": True, "upper": 1.0, "method": "proven: x",
      "scope": "global"}, "beta", r"field 'bounds\.beta\.value': 1\.0 is below the attained"),
    ({"value": 2.0, "attained": 1.5, "proven": True, "lower": 2.0, "method": "proven lower",
      "scope": "global"}, "sigma1", r"field 'bounds\.sigma1\.value': 2\.0 is above the attained"),
    ({"value": 12.0, "attained": 10.0, "proven": True, "upper": 17.0, "method": "proven: x",
      "scope": "global"}, "beta", r"field 'bounds\.beta\.upper': a proven bound has upper = "
                                  r"value"),
    ({"value": 12.0, "attained": 10.0, "proven": True, "method": "no uniform bound: outside "
      "class BGJ", "scope": "global"}, "beta", r"field 'bounds\.beta\.proven': true, but"),
    ({"value": 12.0, "attained": 10.0, "proven": True, "upper": 12.0, "method": "proven: x",
      "scope": "global", "details": {"proven_candidates": {"a": 14.0, "b": 13.0}}}, "beta",
     r"not the tightest of its proven candidates \(13\.0\)"),
    ({"value": "fast", "proven": True, "scope": "global"}, "beta",
     r"field 'bounds\.beta\.value': expected a number, got str 'fast'"),
])
def test_bounds_that_contradict_themselves_are_refused(bound: dict, name: str,
                                                       match: str) -> None:
    # whatever the digest: a bound below its attained value, a proven bound without its
    # proven value, or not the tightest of its own proven candidates is not a bound
    cert = {"robot": "x", "bounds": {name: bound}}
    with pytest.raises(StageFileError, match=match):
        certified_value(cert, name, path="out/certificate.json")
    with pytest.raises(StageFileError, match=r"^out/certificate\.json: "):
        check_bound_consistent(bound, name, "out/certificate.json")


def test_consistent_bounds_are_used() -> None:
    # the tightest proven candidate, never below the attained value
    bound = {"value": 13.0, "attained": 10.0, "proven": True, "upper": 13.0,
             "method": "proven: x", "scope": "global",
             "details": {"proven_candidates": {"a": 14.0, "b": 13.0}, "value_from": "b"}}
    assert certified_value({"bounds": {"beta": bound}}, "beta") == 13.0
    # a library dict with only value, proven and scope
    assert certified_value({"bounds": {"beta": {"value": 10.0, "proven": True,
                                                "scope": "global"}}}, "beta") == 10.0
