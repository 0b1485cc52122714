"""The serial certificate: files, determinism, the PUMA 560 numbers, bad input, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robocert.certifier.bounds import BoundOptions
from robocert.certifier.serial_certificate import SerialCertificate, certify_serial
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.errors import CertificateError, TaskFileError
from robocert.pipeline.certify_serial import run
from robocert.tasks import load_task
from tests.conftest import ROBOTS
from tests.test_coriolis_pencil import sampled_gamma


def task_file(tmp_path, robot: str, body: str):
    path = tmp_path / "task.toml"
    path.write_text(f'robot = "{ROBOTS / robot}"\n\n[certify]\n{body}\n')
    return load_task(path)


def test_rr_certificate_files_and_determinism(tmp_path):
    task = load_task(ROBOTS / "rr.toml")  # default settings
    first = run(load_robot(task.robot_path), task, tmp_path / "a")
    second = run(load_robot(task.robot_path), task, tmp_path / "b")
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
    cert = run(load_robot(task.robot_path), task, tmp_path / "out")
    assert cert == run(load_robot(task.robot_path), task, tmp_path / "again")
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
    # Theorem 3.3 as proven: b + m2 g sqrt(q2bar^2 + 2) = 9.81 (2.05 + 4 sqrt(4.25)) = 101.006,
    # beside the seed's 78.97 (eq. 3.48, which drops the (1, 2) entry)
    assert b["c4"]["formula"] == pytest.approx(9.81 * (2.05 + 4 * np.sqrt(4.25)), rel=1e-8)
    assert "| 78.97 | 101.006 | N m / rad |" in report


def test_puma_certificate(tmp_path):
    """Default branch and bound: every bound takes the tightest proven candidate.

    Numbers for the PUMA 560 file: the entry-wise expansion proves beta = 47.138, the
    branch and bound 47.55 (gap 1%), the closed form of Lemma 3.5 48.017; the branch and
    bound (budget 150000 boxes) lifts the proven sigma1 from 0.053 (Lipschitz grid) to
    0.1794 (the attained minimum is 0.1796); gamma: Theorem 2.1 gives 2.601 by the
    expansion, the Frobenius bound 2.1386, the block of joints 1-3 and its coupling to the
    wrist 1.8048, within 1 % of the attained 1.7946 and above a dense sample of
    ||C(q, w)||_2.
    """
    task = task_file(tmp_path, "puma560.toml",
                     "starts = 4\nsamples = 1500\nchristoffel_starts = 1\nplots = false")
    cert = run(load_robot(task.robot_path), task, tmp_path / "puma")
    b = cert["bounds"]
    assert b["beta"]["formula"] == pytest.approx(48.017, abs=1e-3)
    # The true maximum of ||dg/dq|| lies below the closed form and the asserted value.
    assert 47.09 < b["beta"]["attained"] <= b["beta"]["value"] <= 47.139 < b["beta"]["formula"]
    for name in ("sigma1", "sigma2", "gamma", "beta"):
        bound = b[name]
        assert bound["scope"] == "global" and bound["proven"]
        det = bound["details"]
        cands = det["proven_candidates"]
        assert set(det["candidate_methods"]) == set(cands)
        # gamma's block is within the gap: the Christoffel search is not run
        assert ("branch_and_bound" in cands) == (name != "gamma")
        if name != "gamma":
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
    assert g["details"]["value_from"] == "coriolis_blocks"
    assert g["details"]["coriolis_blocks"]["block"] == [1, 2, 3]
    assert g["details"]["proven_candidates"]["frobenius_expansion"] == pytest.approx(
        2.1386, abs=1e-4)
    assert g["attained"] <= g["value"] <= 1.01 * g["attained"]
    assert g["attained"] == pytest.approx(1.7946, abs=1e-4)
    assert g["value"] <= g["formula"] == pytest.approx(2.6013, abs=1e-4)
    box = (-np.pi * np.ones(6), np.pi * np.ones(6))
    assert sampled_gamma(load_robot(task.robot_path), box) <= g["value"]
    assert cert["settings"]["branch_and_bound"] is True
    report = (tmp_path / "puma" / "report.md").read_text()
    assert "Value from **branch_and_bound**" in report
    assert "Value from **lemma_2_4_entrywise**" in report


def test_puma_certificate_without_branch_and_bound(tmp_path):
    task = task_file(tmp_path, "puma560.toml",
                     "starts = 4\nsamples = 1500\nchristoffel_starts = 1\nplots = false\n"
                     "branch_and_bound = false")
    b = run(load_robot(task.robot_path), task, tmp_path / "puma")["bounds"]
    for name in ("sigma1", "sigma2", "gamma", "beta"):
        assert "branch_and_bound" not in b[name]["details"]["proven_candidates"]
        assert "branch_and_bound" not in b[name]["details"]
    # without it the proven sigma1 is the Lipschitz grid's 0.053
    assert b["sigma1"]["details"]["value_from"] == "lipschitz_grid"
    assert b["sigma1"]["value"] == pytest.approx(0.05304, abs=1e-5)
    assert b["gamma"]["value"] <= b["gamma"]["formula"]
    assert b["gamma"]["details"]["value_from"] == "frobenius_expansion"


def test_bad_certify_settings(tmp_path):
    task = task_file(tmp_path, "rr.toml", "startz = 3")
    with pytest.raises(TaskFileError, match=r"task\.toml: \[certify\]: field 'startz': unknown"):
        run(load_robot(task.robot_path), task, tmp_path / "o")
    task = task_file(tmp_path, "rr.toml", "starts = 0")
    with pytest.raises(TaskFileError, match=r"field 'starts': must be >= 1"):
        run(load_robot(task.robot_path), task, tmp_path / "o")
    task = task_file(tmp_path, "rr.toml", "sigma_margin = 0.7")
    with pytest.raises(TaskFileError, match=r"field 'sigma_margin': must be < 0.5"):
        run(load_robot(task.robot_path), task, tmp_path / "o")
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
            run(load_robot(task.robot_path), task, tmp_path / "o")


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


# The RR certificate of examples/robots/rr.toml with default settings, as the code before
# the certificate became a typed result wrote it (numbers from that version's file), but
# gamma: the spectral search's bound of max ||C||_2 = 1.6445 m2 a1 lc2 (0.16 % above it),
# which replaced the Coriolis Gram bound sqrt(3) m2 a1 lc2 = 0.909326673973661; sigma1 and
# sigma2: the matrix Bernstein bounds (2.3e-8 and 2.5e-10 from the attained values), which
# replaced the Taylor-vertex bounds 0.07981732716825841 and 7.255142877403222.
RR_REFERENCE = {
    "sigma1": {"value": 0.07985714386882586, "attained": 0.07985714570137281,
               "lower": 0.07985714386882586, "gap": 2.2947814267931128e-08,
               "witness": [-0.06074141910079778, 0.0]},
    "sigma2": {"value": 7.25514285613112, "attained": 7.255142854298626,
               "upper": 7.25514285613112, "gap": 2.525786456887828e-10,
               "witness": [-0.6857248396093998, 0.0]},
    "gamma": {"value": 0.8647170506364654, "attained": 0.8633575277170785,
              "formula": 0.9700735122479807, "upper": 0.8647170506364654,
              "gap": 0.0015746928424679426, "witness": [2.143583270462859, -1.570796326794379]},
    "beta": {"value": 17.72775655420975, "attained": 17.727756494440936,
             "formula": 17.85615382578747, "upper": 17.72775655420975,
             "gap": 3.3714822117074027e-09, "witness": [-1.5707963267946714, 0.0]},
}
RR_KEYS = {
    "sigma1": ({"attained", "details", "gap", "lower", "method", "proven", "scope", "status",
                "value", "witness"},
               {"branch_and_bound", "candidate_methods", "grid_margin", "grid_points",
                "proven_candidates", "value_from"}),
    "sigma2": ({"attained", "details", "gap", "method", "proven", "scope", "status", "upper",
                "value", "witness"},
               {"branch_and_bound", "candidate_methods", "grid_margin", "grid_points",
                "proven_candidates", "value_from"}),
    "gamma": ({"attained", "details", "formula", "gap", "method", "proven", "scope", "status",
               "upper", "value", "witness"},
              {"branch_and_bound", "candidate_methods", "christoffel_bounds_max", "coriolis_gram",
               "coriolis_spectral", "christoffel_maxima_status", "expansion_check_error",
               "frobenius_check_error", "frobenius_grid_points",
               "gamma_from_christoffel_maxima", "proven_candidates", "value_from",
               "witness_qdot"}),
    "beta": ({"attained", "details", "formula", "gap", "method", "proven", "scope", "status",
              "upper", "value", "witness"},
             {"b_bar", "branch_and_bound", "candidate_methods", "m_bar", "mu",
              "proven_candidates", "value_from"}),
}


def test_rr_stage_matches_reference(tmp_path):
    """The stage writes the keys and numbers of the reference file; gamma is the Gram
    bound sqrt(3) m2 a1 lc2 (m2 a1 lc2 = 0.525; derivation in test_serial_bounds.py) and its
    formula Theorem 2.1's sqrt(2 + sqrt(2)) m2 a1 lc2 of section 2.4."""
    task = load_task(ROBOTS / "rr.toml")
    run(load_robot(task.robot_path), task, tmp_path)
    cert = json.loads((tmp_path / "certificate.json").read_text())
    assert list(cert) == ["robot", "robot_file", "kind", "n", "joint_types", "classes",
                          "bounds", "workspace", "control", "settings", "plots", "source",
                          "digest"]
    assert set(cert["digest"]) == {"algorithm", "value", "files"}
    assert list(cert["bounds"]) == ["sigma1", "sigma2", "gamma", "beta"]
    for name, want in RR_REFERENCE.items():
        b = cert["bounds"][name]
        keys, details = RR_KEYS[name]
        assert set(b) == keys and set(b["details"]) == details
        for key, value in want.items():
            got = b[key]
            if key == "witness":
                # tied maxima: D and C do not depend on q1 (a witness's q1 is any angle) and
                # the planar arm is symmetric under q -> -q; which tied sample wins moves
                # with the last bits of the box, so a witness is pinned up to those
                first = 0 if name == "beta" else 1
                got, value = np.abs(got[first:]), np.abs(value[first:])
            assert got == pytest.approx(value, rel=1e-9, abs=1e-12), (name, key)
    assert 1.64449 * 0.525 <= cert["bounds"]["gamma"]["value"] <= 1.01 * 1.64450 * 0.525
    assert cert["bounds"]["gamma"]["formula"] == pytest.approx(
        np.sqrt(2 + np.sqrt(2)) * 0.525, rel=1e-8)
    assert cert["control"]["pd_gravity_compensation"]["kp_min"] == \
        cert["bounds"]["beta"]["value"]
    assert cert["workspace"]["prismatic_limits"] == {}
    assert cert["plots"] == {"gamma": "gamma.png", "beta": "beta.png", "sigma1": "sigma1.png",
                             "sigma2": "sigma2.png"}
    assert set(cert["source"]) == {"robot_file", "robot_sha256", "sections", "settings_sha256"}
    assert cert["settings"] == {
        "starts": 12, "seed": 0, "samples": 4000, "verify_samples": 20000,
        "sigma_margin": 0.02, "grid_points": 100000, "christoffel_starts": 2,
        "c_threshold": 1000.0, "branch_and_bound": True, "bnb_rel_gap": 0.01,
        "bnb_max_boxes": 150000, "bnb_christoffel_boxes": 10000}
    # the report sets the seed's printed numbers beside ours
    report = (tmp_path / "report.md").read_text()
    assert "## The seed's printed numbers" in report
    assert "| 1.8478 m2 a1 lc2 | 0.970074 |" in report


def test_serial_certificate_round_trip():
    robot = load_robot(ROBOTS / "rr.toml")
    cert = certify_serial(robot, BoundOptions(starts=3, samples=300, grid_points=2000,
                                              christoffel_starts=1))
    d = cert.to_dict()
    assert SerialCertificate.from_dict(d).to_dict() == d
    again = SerialCertificate.from_dict(json.loads(json.dumps(d)))
    assert again.to_dict() == d
    assert again.beta.value == cert.bounds["beta"].value == d["bounds"]["beta"]["value"]
    assert again.gamma.details["witness_qdot"] == d["bounds"]["gamma"]["details"][
        "witness_qdot"]
    assert again.c4 is None and again.classes.bd and again.options.starts == 3
    assert "plots" not in d and "source" not in d  # the library writes no file


def test_serial_certificate_round_trip_outside_classes():
    robot = load_robot(ROBOTS / "rp_fig3_2.toml")
    cert = certify_serial(robot, BoundOptions(starts=2, samples=200, grid_points=2000,
                                              christoffel_starts=1, bnb_max_boxes=500,
                                              bnb_christoffel_boxes=100), c_threshold=500.0)
    d = cert.to_dict()
    assert list(d["bounds"]) == ["sigma1", "c1", "sigma2", "c2", "gamma", "c3", "beta", "c4"]
    assert d["bounds"]["sigma1"] == {
        "value": None, "attained": None, "witness": None, "proven": False, "scope": "none",
        "method": "no uniform bound: outside class BD (Theorem 2.2; D and C grow with "
                  "prismatic variables); see c1", "status": "not applicable"}
    back = SerialCertificate.from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    assert back.c4.limits == {"q2": [-1.5, 1.5]} and back.sigma1.value is None
    assert back.classes.bd_witness == d["classes"]["BD_witness"]


def test_serial_certificate_from_dict_errors():
    robot = load_robot(ROBOTS / "pendulum.toml")
    d = certify_serial(robot, BoundOptions(starts=2, samples=100, grid_points=500,
                                           christoffel_starts=1)).to_dict()
    bad = json.loads(json.dumps(d))
    del bad["bounds"]["beta"]["method"]
    with pytest.raises(CertificateError, match=r"bounds\.beta: missing field 'method'"):
        SerialCertificate.from_dict(bad)
    bad = json.loads(json.dumps(d))
    bad["bounds"]["gamma"]["value"] = "big"
    with pytest.raises(CertificateError, match=r"bounds\.gamma: field 'value' must be a number"):
        SerialCertificate.from_dict(bad)
    bad = json.loads(json.dumps(d))
    bad["classes"]["BD"] = "yes"
    with pytest.raises(CertificateError, match=r"classes: field 'BD' must be bool"):
        SerialCertificate.from_dict(bad)
    bad = json.loads(json.dumps(d))
    del bad["settings"]["seed"]
    with pytest.raises(CertificateError, match=r"settings: missing field 'seed'"):
        SerialCertificate.from_dict(bad)
    with pytest.raises(CertificateError, match=r"field 'kind' is 'domain', not 'serial'"):
        SerialCertificate.from_dict({**d, "kind": "domain"})
