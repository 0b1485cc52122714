"""The Python API: certify, plan, simulate and save without task files or folders."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robocert
from robocert import stages
from robocert.certifier.controllers import InverseDynamics
from robocert.certifier.realtime_radii import radii
from robocert.dynamics.sigma_schedule import SigmaSchedule
from robocert.errors import CertificateError
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "examples" / "robots"


def test_import_is_light() -> None:
    code = ("import sys, robocert; heavy = [m for m in ('casadi', 'matplotlib', 'numpy', "
            "'toppra', 'jinja2') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    assert robocert.load_robot is robocert.dynamics.load_robot


def test_serial_certificate_from_python(tmp_path: Path) -> None:
    robot = robocert.load_robot(ROBOTS / "rr.toml")
    cert = robocert.certify(robot)
    # m2 a1 lc2 = 0.25 kg * 0.7 m * 3.0 m = 0.525 kg m^2 for the bundled parameters
    # (examples/robots/rr.toml). Theorem 2.1 for the RR arm of Fig. 2.3 gives
    # ||P_bar|| = sqrt(2 + sqrt 2) m2 a1 lc2 (the formula); the Frobenius bound is tighter:
    # C = h [[-qd2, -(qd1 + qd2)], [qd1, 0]] with h = m2 a1 lc2 sin q2,
    # ||C||_F^2 = h^2 qd^T [[2, 1], [1, 2]] qd <= 3 (m2 a1 lc2)^2 ||qd||^2, and the value,
    # the spectral norm's max 1.6445 m2 a1 lc2 to 1 %, tighter still. The attained
    # max ||C|| / ||qdot|| lies below all three.
    k = 0.25 * 0.7 * 3.0
    theorem_2_1 = math.sqrt(2.0 + math.sqrt(2.0)) * k
    frobenius = math.sqrt(3.0) * k
    assert cert.gamma.proven
    assert cert.gamma.formula == pytest.approx(theorem_2_1, rel=1e-6)
    assert 1.64449 * k <= cert.gamma.value <= 1.01 * 1.64450 * k < frobenius
    assert cert.gamma.attained <= cert.gamma.value
    path = robocert.save(cert, tmp_path / "rr")
    assert json.loads(path.read_text())["bounds"]["gamma"]["value"] == cert.gamma.value
    # the stage run on the robot file writes the same bounds
    stage = stages.certify(load_task(ROBOTS / "rr.toml"), tmp_path / "cli")
    assert stage["bounds"] == cert.to_dict()["bounds"]


@pytest.fixture(scope="module")
def rpdr_run() -> tuple:
    robot = robocert.load_robot(ROBOTS / "rpdr.toml")
    deg = np.radians
    cert = robocert.certify(robot, domain=robocert.DomainSpec(
        lower=deg([-30.0, 150.0, 95.0, -151.0]), upper=deg([30.0, 210.0, 151.0, -95.0]),
        e=5e-4, qdot_max=6.0))
    path, _ = ClosedChainIK(robot).joint_path(
        circle((0.1524, 0.254), 0.0762, start_angle=-math.pi / 2))
    plan = robocert.plan(robot, path, certificate=cert, f_i=1000.0, speed_margin=0.05)
    sim = robocert.simulate(robot, InverseDynamics(robot, Kp=900.0, Kd=60.0), plan,
                            certificate=cert, f_s=1000.0, sigma=SigmaSchedule(T_i=1e-3, m=8),
                            integrator="rk", substeps=4)
    return robot, cert, plan, sim


def test_rpdr_circle_from_python(rpdr_run: tuple) -> None:
    _, cert, plan, sim = rpdr_run
    assert cert.proven
    # eq. 5.19 from the certificate's own c1, c2 and zeta1
    assert cert.r == pytest.approx(radii(cert.c1.value, cert.c2.value, cert.zeta1)[2],
                                   rel=1e-12)
    # the planner flies r* f_i less the 5 % margin (restarts from the previous iterate)
    assert plan.v_max == pytest.approx(0.95 * cert.restart["r"] * 1000.0, rel=1e-12)
    assert plan.verified and plan.qdot_norm_max <= plan.v_max
    summary = sim.to_dict()
    assert summary["verdict"] == "pass" and sim.within_guarantee is True
    assert summary["max_sigma_error_after"] <= 5e-4


def test_rpdr_python_equals_the_task_files(rpdr_run: tuple, tmp_path: Path) -> None:
    _, cert, plan, _ = rpdr_run
    task = load_task(ROOT / "examples" / "tasks" / "rpdr_circle.toml")
    stage_cert = stages.certify(task, tmp_path)
    stage_plan = stages.plan(task, tmp_path)
    for key in ("c1", "c2", "r", "m", "restart", "domain"):
        assert stage_cert[key] == cert.to_dict()[key], key
    assert stage_plan["duration"] == plan.duration
    assert stage_plan["v_max"] == plan.v_max


def test_api_refuses_what_does_not_fit(tmp_path: Path) -> None:
    rpdr = robocert.load_robot(ROBOTS / "rpdr.toml")
    with pytest.raises(CertificateError, match=r"certified on a box D': pass domain="):
        robocert.certify(rpdr)
    with pytest.raises(CertificateError, match=r"BoundOptions are for serial robots"):
        robocert.certify(rpdr, domain=object(), options=robocert.BoundOptions())
    rr = robocert.load_robot(ROBOTS / "rr.toml")
    with pytest.raises(CertificateError, match=r"a serial robot has no domain D'"):
        robocert.certify(rr, domain=object())
    with pytest.raises(TypeError, match=r"not a dict"):
        robocert.save({}, tmp_path)
