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
    assert cert["robot_file"].endswith("rr.toml") and f"`{cert['robot_file']}`" in report
    assert cert["source"]["robot_file"].endswith("examples/robots/rr.toml")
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
    """Default branch and bound: every bound takes the tightest proven candidate.

    Numbers for the PUMA 560 file: the entry-wise expansion proves beta = 47.138, the
    branch and bound 47.55 (gap 1%), the closed form of Lemma 3.5 48.017; the branch and
    bound (budget 150000 boxes) lifts the proven sigma1 from 0.053 (Lipschitz grid) to
    0.1794 (the attained minimum is 0.1796); gamma: 2.601 by the expansion, 2.591 by one
    budget-limited pass over the Christoffel symbols.
    """
    task = task_file(tmp_path, "puma560.toml",
                     "starts = 4\nsamples = 1500\nchristoffel_starts = 1\nplots = false")
    cert = run(task.robot(), task, tmp_path / "puma")
    b = cert["bounds"]
    assert b["beta"]["formula"] == pytest.approx(48.017, abs=1e-3)
    # The true maximum of ||dg/dq|| lies below the closed form and the asserted value.
    assert 47.09 < b["beta"]["attained"] <= b["beta"]["value"] <= 47.139 < b["beta"]["formula"]
    for name in ("sigma1", "sigma2", "gamma", "beta"):
        bound = b[name]
        assert bound["scope"] == "global" and bound["proven"]
        det = bound["details"]
        cands = det["proven_candidates"]
        assert "branch_and_bound" in cands and set(det["candidate_methods"]) == set(cands)
        bnb = det["branch_and_bound"]
        assert bnb["status"] in ("converged", "budget") and bnb["bound"] == \
            cands["branch_and_bound"]
        sense = -1 if name == "sigma1" else 1
        assert bound["value"] == (max if sense < 0 else min)(cands.values())
        assert cands[det["value_from"]] == bound["value"]
        assert sense * (bound["value"] - bound["attained"]) >= 0
        assert bound["gap"] == pytest.approx(
            abs(bound["value"] - bound["attained"]) / abs(bound["attained"]), rel=1e-12)
        assert det["value_from"].replace("_", " ") in bound["method"]
    assert b["beta"]["details"]["value_from"] == "lemma_2_4_entrywise"
    assert 47.138 < b["beta"]["details"]["proven_candidates"]["branch_and_bound"] < 47.7
    s1 = b["sigma1"]
    assert s1["details"]["value_from"] == "branch_and_bound" and s1["lower"] == s1["value"]
    assert 0.1790 <= s1["value"] <= s1["attained"] < 0.1797 and s1["gap"] < 0.01
    assert s1["details"]["proven_candidates"]["lipschitz_grid"] < 0.06
    # sigma2: the rotated-Gershgorin enclosure makes branch and bound beat the grid (7.8392)
    s2 = b["sigma2"]
    assert s2["details"]["value_from"] == "branch_and_bound"
    assert s2["attained"] <= s2["value"] <= 1.01 * s2["attained"]
    assert s2["value"] < s2["details"]["proven_candidates"]["lipschitz_grid"] == \
        pytest.approx(7.8392, abs=1e-4)
    g = b["gamma"]
    assert g["details"]["value_from"] == "branch_and_bound"
    assert g["attained"] <= g["value"] <= g["formula"] == pytest.approx(2.6013, abs=1e-4)
    assert cert["settings"]["branch_and_bound"] is True
    report = (tmp_path / "puma" / "report.md").read_text()
    assert "Value from **branch_and_bound**" in report
    assert "Value from **lemma_2_4_entrywise**" in report


def test_puma_certificate_without_branch_and_bound(tmp_path):
    task = task_file(tmp_path, "puma560.toml",
                     "starts = 4\nsamples = 1500\nchristoffel_starts = 1\nplots = false\n"
                     "branch_and_bound = false")
    b = run(task.robot(), task, tmp_path / "puma")["bounds"]
    for name in ("sigma1", "sigma2", "gamma", "beta"):
        assert "branch_and_bound" not in b[name]["details"]["proven_candidates"]
        assert "branch_and_bound" not in b[name]["details"]
    # without it the proven sigma1 is the Lipschitz grid's 0.053
    assert b["sigma1"]["details"]["value_from"] == "lipschitz_grid"
    assert b["sigma1"]["value"] == pytest.approx(0.05304, abs=1e-5)
    assert b["gamma"]["value"] == b["gamma"]["formula"]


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
    for body, msg in (("branch_and_bound = 1", r"field 'branch_and_bound': expected true or "
                                               r"false"),
                      ("bnb_rel_gap = 0.0", r"field 'bnb_rel_gap': must be > 0"),
                      ("bnb_rel_gap = 1.5", r"field 'bnb_rel_gap': must be < 1 \(a relative"),
                      ("bnb_max_boxes = 0", r"field 'bnb_max_boxes': must be >= 1"),
                      ("bnb_christoffel_boxes = 2.5",
                       r"field 'bnb_christoffel_boxes': expected an integer"),
                      ("bnb_processes = 0", r"field 'bnb_processes': must be >= 1")):
        task = task_file(tmp_path, "rr.toml", body)
        with pytest.raises(TaskFileError, match=r"\[certify\]: " + msg):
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
