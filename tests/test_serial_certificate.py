"""The serial certificate: files, determinism, the PUMA 560 numbers, bad input, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from certifier.serial_certificate import run
from robocert.cli import main
from robocert.errors import TaskFileError
from robocert.tasks import load_task
from tests.conftest import ROBOTS


def task_file(tmp_path, robot: str, body: str):
    path = tmp_path / "task.toml"
    path.write_text(f'robot = "{ROBOTS / robot}"\n\n[certify]\n{body}\n')
    return load_task(path)


def test_rr_certificate_files_and_determinism(tmp_path):
    task = load_task(ROBOTS / "rr.toml")  # default settings
    first = run(task.robot(), task, tmp_path / "a")
    second = run(task.robot(), task, tmp_path / "b")
    assert first == second
    assert (tmp_path / "a" / "certificate.json").read_text() == \
        (tmp_path / "b" / "certificate.json").read_text()
    cert = json.loads((tmp_path / "a" / "certificate.json").read_text())
    assert cert["kind"] == "serial" and cert["robot"] == "RR arm (Fig. 2.3)"
    assert cert["classes"]["BD"] is True and cert["classes"]["BGJ"] is True
    for name in ("sigma1", "sigma2", "gamma", "beta"):
        b = cert["bounds"][name]
        assert {"value", "attained", "witness", "method", "proven"} <= set(b)
        assert b["proven"] and b["scope"] == "global"
    assert cert["bounds"]["gamma"]["formula"] == pytest.approx(
        np.sqrt(2 + np.sqrt(2)) * 0.25 * 0.7 * 3, rel=1e-8)
    assert "formula" in cert["bounds"]["beta"]
    assert cert["control"]["pd_gravity_compensation"]["global"]
    report = (tmp_path / "a" / "report.md").read_text()
    assert "**BD**" in report and "gamma.png" in report
    s1 = cert["bounds"]["sigma1"]
    assert s1["lower"] == s1["value"] <= s1["attained"] and "upper" not in s1
    assert cert["bounds"]["sigma2"]["upper"] == cert["bounds"]["sigma2"]["value"]
    assert f"| sigma1 | {s1['value']:.6g} | yes | lower {s1['lower']:.6g} |" in report
    for png in cert["plots"].values():
        assert (tmp_path / "a" / png).read_bytes()[:4] == b"\x89PNG"


def test_rp_outside_classes_certificate(tmp_path):
    task = task_file(tmp_path, "rp_fig3_2.toml", "c_threshold = 500.0\nplots = false")
    cert = run(task.robot(), task, tmp_path / "out")
    assert cert == run(task.robot(), task, tmp_path / "again")
    b = cert["bounds"]
    assert b["gamma"]["value"] is None and b["beta"]["value"] is None
    assert b["c4"]["scope"] == "local" and b["c4"]["limits"] == {"q2": [-1.5, 1.5]}
    assert "local" in b["c4"]["method"]
    w = cert["classes"]["BD_witness"]
    assert w["value"] > 500 and w["joints"] == [1, 2]
    assert not cert["control"]["tomei_adaptive_pd"]["global"]
    assert cert["plots"] == {}
    report = (tmp_path / "out" / "report.md").read_text()
    assert "only local" in report and "Witness that the robot is outside BGJ" in report


def test_puma_certificate(tmp_path):
    task = task_file(tmp_path, "puma560.toml",
                     "starts = 4\nsamples = 1500\nchristoffel_starts = 1\nplots = false")
    cert = run(task.robot(), task, tmp_path / "puma")
    b = cert["bounds"]
    assert b["beta"]["formula"] == pytest.approx(48.017, abs=1e-3)
    # The true maximum of ||dg/dq|| lies below the closed form and the asserted value.
    assert 46.5 < b["beta"]["attained"] <= b["beta"]["value"] <= b["beta"]["formula"]
    for name in ("sigma1", "sigma2", "gamma"):
        assert b[name]["scope"] == "global"
    assert b["sigma2"]["proven"] and b["gamma"]["proven"]
    assert b["sigma1"]["value"] <= b["sigma1"]["attained"]
    assert b["gamma"]["attained"] <= b["gamma"]["value"]


def test_bad_certify_settings(tmp_path):
    task = task_file(tmp_path, "rr.toml", "startz = 3")
    with pytest.raises(TaskFileError, match=r"task\.toml: \[certify\]: field 'startz': unknown"):
        run(task.robot(), task, tmp_path / "o")
    task = task_file(tmp_path, "rr.toml", "starts = 0")
    with pytest.raises(TaskFileError, match=r"field 'starts': must be >= 1"):
        run(task.robot(), task, tmp_path / "o")
    task = task_file(tmp_path, "rr.toml", "sigma_margin = 0.7")
    with pytest.raises(TaskFileError, match=r"field 'sigma_margin': must be < 0.5"):
        run(task.robot(), task, tmp_path / "o")


def test_cli_certify(tmp_path, capsys):
    out = tmp_path / "rr"
    assert main(["certify", str(ROBOTS / "rr.toml"), "--out", str(out)]) == 0
    cert = json.loads((out / "certificate.json").read_text())
    assert cert["bounds"]["gamma"]["proven"] and (out / "report.md").exists()
    code = main(["certify", str(ROBOTS / "rr.toml"), "--out", str(tmp_path / "bad"),
                 "--set", "certify.seed=-1"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "field 'seed': must be >= 0" in err[0]
    assert not (tmp_path / "bad").exists()
