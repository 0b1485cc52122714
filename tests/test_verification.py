"""The simulate stage: metrics on closed forms, the CLI and its refusals, and the seeds'
experiments reproduced (numbers compared in the comments)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from robocert.certifier import verification
from robocert.certifier.controllers import InverseDynamics
from robocert.certifier.verification import Verification
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.dynamics.plant_ode import plant_model
from robocert.dynamics.plants import DCMotor
from robocert.dynamics.signals import Measurement
from robocert.dynamics.simulate import SampledReference, SigmaSchedule, SimulationResult, simulate
from robocert.errors import CertificateError, ControllerGainError, SimulationError, TaskFileError
from robocert.io import output_dir, read_stage_json, write_stage_json
from robocert.pipeline import simulate as simulate_stage
from robocert.planner.plan_section import PLAN_SECTIONS
from robocert.provenance import source_block
from robocert.report.simulation import simulation_section
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "examples" / "tasks"
ROBOTS = ROOT / "examples" / "robots"


def _result(t: np.ndarray, e: np.ndarray) -> SimulationResult:
    z = np.zeros((t.size, 1))
    return SimulationResult(t=t, q=-e[:, None], dq=z, q_full=-e[:, None], q_d=z, dq_d=z,
                            ddq_d=z, z=np.zeros((t.size, 0)), t_u=t[:-1],
                            u=np.ones((t.size - 1, 1)), q_meas=z[:-1], dq_meas=z[:-1],
                            qf_hat=np.zeros((t.size - 1, 0)), sigma_initiated=np.zeros(0, bool),
                            sigma_error_before=np.zeros((t.size - 1, 0)),
                            sigma_error_after=np.zeros((t.size - 1, 0)),
                            sigma_residual=np.zeros(0))


def test_metrics_closed_form() -> None:
    # e = exp(-t): leaves the 2 % band at t = ln 50.
    t = np.linspace(0.0, 10.0, 100001)
    m = verification.metrics(_result(t, np.exp(-t)))
    assert m.settling_time == pytest.approx(np.log(50.0), abs=2e-4)
    assert m.max_tracking_error == pytest.approx(1.0)
    assert m.steady_state_error == pytest.approx(np.exp(-9.0), rel=1e-6)
    assert m.verdict == "pass"
    spec = verification.Specification(settling_time_max=3.0)
    assert verification.metrics(_result(t, np.exp(-t)), spec).verdict == "fail"
    # a constant error never settles
    never = verification.metrics(_result(t, np.ones_like(t)),
                                 verification.Specification(settle_tol=0.5))
    assert never.settling_time is None and never.verdict == "fail"


def test_cli_pendulum_seed_figures(tmp_path: Path) -> None:
    # Figs. 3 and 4 of section 4.6 of seed 001 through `robocert simulate`.
    out = tmp_path / "kp01"
    assert main(["simulate", str(TASKS / "pendulum_pd_ff.toml"), "--out", str(out)]) == 0
    data = json.loads((out / "simulation.json").read_text())
    for key in ("t_end", "final", "max_tracking_error", "settling_time",
                "max_sigma_error_before", "max_sigma_error_after", "diverged", "verdict"):
        assert key in data
    assert data["final"]["q"][0] == pytest.approx(69.44, abs=0.01)    # seed: 69.44
    assert data["final_error"][0] == pytest.approx(-67.87, abs=0.01)  # seed: -67.87
    assert data["settling_time"] is None and data["verdict"] == "fail"
    assert {"simulation.npz", "simulation.png", "report.md"} <= {p.name for p in out.iterdir()}
    out10 = tmp_path / "kp10"
    assert main(["simulate", str(TASKS / "pendulum_pd_ff.toml"), "--out", str(out10),
                 "--set", "simulate.Kp=10"]) == 0
    data = json.loads((out10 / "simulation.json").read_text())
    assert data["final"]["q"][0] == pytest.approx(np.pi / 2, abs=1e-6)
    assert data["verdict"] == "pass"


def test_pendulum_sin_and_feedforward(tmp_path: Path) -> None:
    # Fig. 5 (Kp = 0.1): the error regulates around 2 pi (seed: "around 6.3");
    # Fig. 6 (Kp = 5): the error vanishes.
    for sets, check in ((["simulate.Kp=0.1"], lambda m: abs(np.mean(m["tail"]) - 2 * np.pi)
                         < 0.1),
                        (["simulate.Kp=5"], lambda m: m["steady_state_error"] < 1e-6)):
        task = load_task(TASKS / "pendulum_pd_ff_sin.toml", sets)
        robot = load_robot(task.robot_path)
        setup = verification.setup_from_task(robot, task, tmp_path)
        result = verification.verify_setup(setup)
        res, summary = result.simulation, result.to_dict()
        summary["tail"] = -res.error[res.t > 80.0, 0]
        assert check(summary), sets
    # open-loop feedforward, q_d = 0: the free pendulum keeps swinging with amplitude 1 rad
    task = load_task(TASKS / "pendulum_ff.toml")
    robot = load_robot(task.robot_path)
    result = verification.verify_setup(verification.setup_from_task(robot, task, tmp_path))
    res, summary = result.simulation, result.to_dict()
    assert np.max(np.abs(res.q[res.t > 15.0, 0])) == pytest.approx(1.0, abs=1e-4)
    assert summary["verdict"] == "fail" and summary["within_guarantee"] is None


def test_refusal_and_override(tmp_path: Path) -> None:
    task_file = tmp_path / "pd.toml"
    task_file.write_text(f'robot = "{ROBOTS / "pendulum.toml"}"\n[simulate]\n'
                         'controller = "pd_gravity"\nKp = 5.0\nKv = 1.0\nq_d = [30.0]\n'
                         'q0 = [0.0]\nt_end = 2.0\nf_s = 200.0\n')
    out = tmp_path / "out"
    task = load_task(task_file)
    cert = {"robot": "pendulum", "bounds": {"beta": {"value": 10.0, "proven": True,
                                                     "scope": "global"}}}
    with output_dir(out, stage="certify") as stage:
        write_stage_json(stage / "certificate.json", cert)
    with pytest.raises(CertificateError, match=r"certificate\.json: has no 'source' block"):
        simulate_stage.run(load_robot(task.robot_path), task, out, out)
    cert["source"] = source_block(task)
    with output_dir(out, stage="certify") as stage:
        write_stage_json(stage / "certificate.json", cert)
    with pytest.raises(ControllerGainError, match=r"k_pi > beta.*lambda_min\(Kp\)=5.0, "
                                                  r"beta=10.0"):
        simulate_stage.run(load_robot(task.robot_path), task, out, out)
    assert main(["simulate", str(task_file), "--out", str(out)]) == 2
    assert main(["simulate", str(task_file), "--out", str(out), "--set",
                 "simulate.override=true"]) == 0
    data = json.loads((out / "simulation.json").read_text())
    assert data["within_guarantee"] is False and data["override"] is True
    assert "OUTSIDE the guarantee" in (out / "report.md").read_text()
    bad = load_task(task_file, ["simulate.Kq=3"])
    with pytest.raises(TaskFileError, match="field 'Kq': unknown key"):
        simulate_stage.run(load_robot(bad.robot_path), bad, out, out)
    bad = load_task(task_file, ["simulate.q_d=\"cosine\""])
    with pytest.raises(TaskFileError, match="field 'q_d': expected a set point list"):
        simulate_stage.run(load_robot(bad.robot_path), bad, out, out)
    bad = load_task(task_file, ["simulate.q_d=\"trajectory\""])
    with pytest.raises(TaskFileError, match="trajectory file .* not found"):
        simulate_stage.run(load_robot(bad.robot_path), bad, out, out)


def test_dc_motor_seed_section_5_6(tmp_path: Path) -> None:
    # Seed: q has converged to q_d by t = 100 and the parameter errors go to zero.
    # through the CLI, so that the robot file is loaded by load_robot(task.robot_path) -> load_robot
    # (kind = "dc_motor")
    assert main(["simulate", str(TASKS / "dc_motor_adaptive.toml"), "--out",
                 str(tmp_path)]) == 0
    motor = load_robot(load_task(TASKS / "dc_motor_adaptive.toml").robot_path)
    assert isinstance(motor, DCMotor)
    summary = json.loads((tmp_path / "simulation.json").read_text())
    res = SimulationResult.load(tmp_path / "simulation.npz")
    k100 = np.searchsorted(res.t, 100.0)
    assert abs(res.error[k100, 0]) < 0.05                      # 2.4 % of the initial 2
    assert np.max(np.abs(res.z[-1] - motor.theta)) < 0.02       # from (2, 2)
    assert summary["within_guarantee"] is True and summary["verdict"] == "pass"
    assert (tmp_path / "simulation_parameters.png").read_bytes()[:4] == b"\x89PNG"


def test_rpdr_point_to_point(tmp_path: Path) -> None:
    # Section 4.3.2 of seed 000: settles in about 0.3 s. Here (no friction, 40000-count
    # encoders, filtered velocity) the 2 % band is entered at 0.29 s.
    task = load_task(TASKS / "rpdr_point_to_point.toml")
    summary = simulate_stage.run(load_robot(task.robot_path), task, tmp_path, tmp_path)
    assert 0.25 < summary["settling_time"] < 0.32
    np.testing.assert_allclose(summary["final"]["q"], np.radians([-90.0, -100.0]),
                               atol=np.radians(0.02))
    assert summary["verdict"] == "pass"
    # No certificate: beta is attained on a grid (a lower estimate), so Kp = 11 > beta
    # certifies nothing: holds and within_guarantee are None, and the report says why.
    g = summary["guarantee"]
    assert g["holds"] is None and g["proven"] is False and "not certified" in g["note"]
    assert summary["within_guarantee"] is None
    assert "not certified: the bound the condition uses is not proven" in (
        tmp_path / "report.md").read_text()
    # Below the lower estimate every proven bound fails too: refused.
    low = load_task(TASKS / "rpdr_point_to_point.toml",
                    [f"simulate.Kp={0.9 * g['values']['beta']}"])
    with pytest.raises(ControllerGainError, match=r"k_pi > beta"):
        verification.setup_from_task(load_robot(low.robot_path), low, tmp_path / "none")
    assert (tmp_path / "simulation_sigma.png").read_bytes()[:4] == b"\x89PNG"


def test_rpdr_pick_and_place(tmp_path: Path) -> None:
    # Section 4.3.3 of seed 000: "completed the motion in under 0.3 s". The move to
    # (-90, -100) enters the 1.2 deg band after 0.29 s; the return move to (-150, -160)
    # takes 0.49 s here: with the same Kp, Kv and no friction model, gravity helps the
    # first move and opposes the second (the seed does not separate the two legs).
    task = load_task(TASKS / "rpdr_pick_place.toml", ["simulate.t_end=2.0",
                                                       "simulate.f_s=2000.0"])
    res = verification.verify_setup(verification.setup_from_task(
        load_robot(task.robot_path), task, tmp_path)).simulation
    err = np.max(np.abs(res.error), axis=1)
    legs = []
    for start, target in ((0.0, [-90.0, -100.0]), (1.0, [-150.0, -160.0])):
        k = np.searchsorted(res.t, start + 1.0) - 1
        np.testing.assert_allclose(res.q[k], np.radians(target), atol=np.radians(0.1))
        out = (res.t >= start) & (res.t < start + 1.0) & (err > np.radians(1.2))
        legs.append(res.t[out].max() - start)
    assert legs[0] < 0.3
    assert 0.4 < legs[1] < 0.6


def _circle(robot, duration: float = 0.5, dt: float = 2e-4):  # type: ignore[no-untyped-def]
    """The circle of section 5.6 (diameter 6 in, centre 10 in above the axes midpoint;
    see rpdr_circle.toml) with a rest-to-rest quintic timing, by Newton on
    [phi; end_effector - p] = 0 (independent of the planner)."""
    qf = ca.SX.sym("qf", robot.n_full)
    big = ca.vertcat(robot.sym.phi(qf), robot.sym.end_effector(qf))
    fj = ca.Function("fj", [qf], [big, ca.jacobian(big, qf)])
    t = np.arange(0.0, duration + dt / 2, dt)
    s = t / duration
    th = -np.pi / 2 + 2 * np.pi * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    x = np.array(robot.reference, dtype=float)
    rows = []
    for p in np.column_stack([0.1524 + 0.0762 * np.cos(th), 0.254 + 0.0762 * np.sin(th)]):
        for _ in range(20):
            f, jac = (np.asarray(a) for a in fj(x))
            f = f.ravel() - np.concatenate([np.zeros(robot.n_full - robot.n), p])
            if np.linalg.norm(f) < 1e-13:
                break
            x = x - np.linalg.solve(jac, f)
        rows.append(x.copy())
    qfs = np.array(rows)
    dq = np.gradient(qfs[:, :2], t, axis=0, edge_order=2)
    return SampledReference(t, qfs[:, :2], dq, np.gradient(dq, t, axis=0, edge_order=2), qfs)


def test_rpdr_circle_initiation_periods() -> None:
    # Section 5.8 of seed 000, Kp = 900, Kd = 60, f_s = 1 kHz, m = 8.
    # Seed: final errors ~1e-6 rad at T_i = 1 ms, still < e = 5e-4 at 10 ms.
    # Here (double precision, exact model): ~1e-15 and ~1e-11; the error before the
    # iterations grows with T_i roughly like ||dq'|| T_i.
    robot = load_robot(ROBOTS / "rpdr.toml")
    ref = _circle(robot)
    ctrl = InverseDynamics(robot, 900.0, 60.0)
    before, after = {}, {}
    for ti in (1e-3, 1e-2):
        res = simulate(robot, ctrl, ref, 0.55, ref.q[0], f_s=1000.0,
                       sigma=SigmaSchedule(ti, 8), integrator="rk")
        assert not res.diverged
        before[ti] = np.nanmax(np.abs(res.sigma_error_before))
        after[ti] = np.nanmax(np.abs(res.sigma_error_after))
        assert np.max(np.abs(res.error)) < np.radians(0.1)
        dqf = np.max(np.abs(np.gradient(ref.q_full[:, 2:], ref.t, axis=0)))
        assert before[ti] <= dqf * ti * 1.05
    assert after[1e-3] < 1e-12 and after[1e-2] < 1e-9 < 5e-4
    assert before[1e-2] > 5 * before[1e-3]


@pytest.mark.parametrize(("sets", "match"), [
    (["simulate.Kp=-1"], r"^--set: \[simulate\]: field 'Kp': must be positive definite "
                         r"\(lambda_min = -1\) for the pd_feedforward law"),
    (["simulate.Kv=[0.0]"], r"^--set: \[simulate\]: field 'Kv': must be positive definite"),
    (["simulate.Kp=[1.0, 2.0]"], r"^--set: \[simulate\]: field 'Kp': expected 1 number, got 2"),
    (["simulate.controller=inverse_dynamics", "simulate.Kd=0"],
     r"^--set: \[simulate\]: field 'Kd': must be positive definite"),
    (["simulate.controller=pd_gravity", "simulate.Kp=nan"],
     r"^--set: \[simulate\]: field 'Kp': must be finite"),
    (["simulate.viscous=-0.1"], r"^--set: \[simulate\]: field 'viscous': every entry must "
                                r"be >= 0, got -0\.1"),
    (["simulate.coulomb=[-0.2]"], r"^--set: \[simulate\]: field 'coulomb': every entry must "
                                  r"be >= 0, got -0\.2"),
    (["simulate.torque_limit=0"], r"^--set: \[simulate\]: field 'torque_limit': every entry "
                                  r"must be > 0, got 0"),
])
def test_bad_gains_name_the_field(tmp_path: Path, sets: list[str], match: str,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    task = load_task(TASKS / "pendulum_pd_ff.toml", sets)
    with pytest.raises(TaskFileError, match=match):
        verification.setup_from_task(load_robot(task.robot_path), task, tmp_path)
    out = tmp_path / "out"
    assert main(["simulate", str(TASKS / "pendulum_pd_ff.toml"), "--out", str(out),
                 *[a for s in sets for a in ("--set", s)]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[simulate]" in err and not out.exists()


def test_bad_gain_in_the_task_file_names_it(tmp_path: Path) -> None:
    task_file = tmp_path / "pd.toml"
    task_file.write_text(f'robot = "{ROBOTS / "rr.toml"}"\n[simulate]\n'
                         'controller = "pd_gravity"\nKp = 50.0\nKv = [1.0, -2.0]\n'
                         'q_d = [10.0, 10.0]\nt_end = 1.0\n')
    task = load_task(task_file)
    with pytest.raises(TaskFileError, match=r"pd\.toml: \[simulate\]: field 'Kv': must be "
                                            r"positive definite \(lambda_min = -2\)"):
        verification.setup_from_task(load_robot(task.robot_path), task, tmp_path)


# --------------------------------------------- Theorem 5.2 before and after the run
_RPDR_DOMAIN = ("[domain]\nlower = [-30.0, 150.0, 95.0, -151.0]\n"
                "upper = [30.0, 210.0, 151.0, -95.0]\nzeta1 = 0.5\ne = 0.0005\n"
                "qdot_max = 6.0\n")
_RPDR_SIM = ('[simulate]\ncontroller = "inverse_dynamics"\nKp = 900.0\nKd = 60.0\n'
             'f_s = 1000.0\nT_i = 0.001\nm = 8\nq_d = [0.0, 180.0]\nq0 = [1.0, 179.0]\n'
             't_end = 0.3\nintegrator = "rk"\n')


@pytest.fixture(scope="module")
def rpdr_certified(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding the proven domain certificate of the RPDR box of section 5.7
    (r = 0.003075 rad, m = 7) and the task that made it."""
    out = tmp_path_factory.mktemp("rpdr_cert")
    (out / "task.toml").write_text(f'robot = "{ROBOTS / "rpdr.toml"}"\n{_RPDR_DOMAIN}'
                                   f'{_RPDR_SIM}')
    assert main(["certify", str(out / "task.toml"), "--out", str(out)]) == 0
    return out


def test_post_run_speed_check(rpdr_certified: Path) -> None:
    # q_d is a set point, so the check before the run sees ||qdot_d|| = 0 <= r / T_i.
    # From 1 deg away (Kp = 900, Kd = 60: critically damped at 30 rad/s) the peak speed
    # is about e0 * 30 / e * sqrt(2) = 0.27 rad/s < r* / T_i = 2.95 rad/s: within the
    # guarantee. From 20 deg away it is about 5.5 rad/s: the run leaves the guarantee
    # and says so, although the check before the run passed.
    cert = json.loads((rpdr_certified / "certificate.json").read_text())
    assert cert["proven"] is True and cert["restart"]["valid"]
    limit = cert["restart"]["r"] / 1e-3      # r* / T_i: the loop restarts from its iterate
    task = load_task(rpdr_certified / "task.toml")
    setup = verification.setup_from_task(load_robot(task.robot_path), task, rpdr_certified)
    assert setup.guarantee.holds is True and setup.qdot_limit == pytest.approx(limit)
    assert "reference sampled" in setup.guarantee.condition
    result = verification.verify_setup(setup)
    res, summary = result.simulation, result.to_dict()
    check = summary["checks"][verification.POST_RUN_SPEED]
    assert check["value"] == pytest.approx(np.max(np.linalg.norm(res.dq, axis=1)))
    assert 0.2 < check["value"] < 0.35 and check["holds"] is True
    assert summary["within_guarantee"] is True
    far = load_task(rpdr_certified / "task.toml", ["simulate.q0=[20.0, 160.0]"])
    setup = verification.setup_from_task(load_robot(far.robot_path), far, rpdr_certified)
    assert setup.guarantee.holds is True
    result = verification.verify_setup(setup)
    res, summary = result.simulation, result.to_dict()
    check = summary["checks"][verification.POST_RUN_SPEED]
    assert check["value"] > limit and check["holds"] is False
    assert summary["within_guarantee"] is False and summary["verdict"] == "pass"
    text = simulation_section(result, [])
    assert "OUTSIDE the guarantee: the simulated ||qdot|| exceeded r / T_i" in text
    assert "Guarantee check (eq. 5.23 after the run)" in text and "FAILED" in text


def test_plan_speed_preferred_and_foreign_certificate_refused(rpdr_certified: Path,
                                                              tmp_path: Path) -> None:
    # With trajectory.npz and plan.json of `robocert plan` in the folder, eq. 5.23 is
    # checked before the run on the planner's proven qdot_norm_max, not on samples.
    robot = load_robot(ROBOTS / "rpdr.toml")
    dest = tmp_path / "out"
    with output_dir(dest, stage="certify") as stage:
        shutil.copyfile(rpdr_certified / "certificate.json", stage / "certificate.json")
    ref = _circle(robot, duration=2.5)
    sampled = float(np.max(np.linalg.norm(ref.dq, axis=1)))
    task = load_task(rpdr_certified / "task.toml", ["simulate.q_d=\"trajectory\""])
    plan = {"source": source_block(task, PLAN_SECTIONS), "robot": robot.name,
            "qdot_norm_max": 1.01 * sampled, "verified": True}
    with output_dir(dest, stage="plan") as stage:
        np.savez(stage / "trajectory.npz", t=ref.t, q=ref.q, dq=ref.dq, ddq=ref.ddq,
                 q_full=ref.q_full)
        write_stage_json(stage / "plan.json", plan, files=("trajectory.npz",))
    task.sections["simulate"].pop("q0")      # start on the trajectory
    setup = verification.setup_from_task(robot, task, dest)
    g = setup.guarantee
    assert "plan.json" in g.condition and g.values["qdot_peak"] == 1.01 * sampled
    # the circle in 2.5 s peaks at about 1.6 rad/s < r / T_i = 3.07 rad/s
    assert g.holds is True
    # a certificate of other [domain] settings is refused, naming the file
    other = load_task(rpdr_certified / "task.toml", ["domain.zeta1=0.4"])
    with pytest.raises(CertificateError, match=r"certificate\.json: was computed with "
                                               r"other \[certify\], \[domain\] settings .*"
                                               r"certify again"):
        verification.setup_from_task(robot, other, dest)
    # ... and a plan of other settings says to plan again
    other = load_task(rpdr_certified / "task.toml", ["domain.zeta1=0.4",
                                                     "simulate.q_d=\"trajectory\""])
    with pytest.raises(CertificateError, match=r"plan\.json: was planned with other "
                                               r"\[certify\], \[domain\], \[plan\] settings "
                                               r".*run robocert plan into this folder again"):
        verification.setup_from_task(robot, other, dest)
    # a trajectory without the plan.json that says what it was planned for is refused
    (dest / "plan.json").unlink()
    with pytest.raises(CertificateError, match=r"trajectory\.npz: no plan\.json beside it"):
        verification.setup_from_task(robot, task, dest)


# --------------------------------------------------- the result object and the library entry
def test_verification_round_trip(tmp_path: Path) -> None:
    # simulation.json read back into a Verification gives the same dict, and the object
    # rebuilt keeps the numbers (DC motor of section 5.6 of seed 001).
    assert main(["simulate", str(TASKS / "dc_motor_adaptive.toml"), "--out",
                 str(tmp_path)]) == 0
    data = dict(read_stage_json(tmp_path / "simulation.json"))   # digest and manifest checked
    assert list(data.pop("digest")["files"]) == ["simulation.npz"]
    back = Verification.from_dict(data)
    assert back.to_dict() == data
    assert json.loads(json.dumps(Verification.from_dict(back.to_dict()).to_dict())) == data
    assert back.verdict == "pass" and back.within_guarantee is True
    assert back.plots == ["simulation.png", "simulation_parameters.png"]
    assert back.guarantee.values["lambda_max"] == pytest.approx(20.0)   # (1 + 1 * 1) / 0.1
    assert back.metrics.settle_band == 0.02
    res = SimulationResult.load(tmp_path / "simulation.npz")
    assert back.metrics.final_q[0] == res.q[-1, 0]
    assert back.metrics.max_tracking_error == pytest.approx(np.max(np.abs(res.error)))
    # the report section of the rebuilt object is the one in report.md
    assert simulation_section(back, back.plots, degrees=False) in (
        tmp_path / "report.md").read_text()


@pytest.mark.parametrize(("edit", "match"), [
    (lambda d: d.pop("verdict"), r"^simulation: missing field 'verdict'$"),
    (lambda d: d["final"].pop("dq"), r"^simulation: final: missing field 'dq'$"),
    (lambda d: d.update(settling_time="soon"), r"field 'settling_time' must be a number"),
    (lambda d: d.update(override="yes"), r"field 'override' must be true or false"),
    (lambda d: d["guarantee"].pop("holds"), r"^simulation: guarantee: missing field 'holds'"),
    (lambda d: d["checks"]["settles"].update(holds=1),
     r"checks\.settles: field 'holds' must be true or false"),
    (lambda d: d["spec"].pop("torque_max"), r"spec: missing field 'torque_max'"),
])
def test_verification_from_dict_names_the_field(tmp_path: Path, edit, match) -> None:  # type: ignore[no-untyped-def]
    task = load_task(TASKS / "pendulum_pd_ff.toml", ["simulate.t_end=1.0"])
    data = verification.verify_setup(verification.setup_from_task(
        load_robot(task.robot_path), task, tmp_path)).to_dict()
    edit(data)
    with pytest.raises(CertificateError, match=match):
        Verification.from_dict(data)


def test_library_verify_without_task_files() -> None:
    # PD + gravity on the pendulum (g(q) = 10 sin q, so beta = max |dg/dq| = 10): a
    # certificate dict with beta = 10 refuses Kp = 5 and certifies Kp = 20; the same run
    # through a task file gives the same numbers.
    from robocert.certifier.controllers import PDGravity
    from robocert.dynamics.simulate import SetPoint

    robot = load_robot(ROBOTS / "pendulum.toml")
    cert = {"robot": "pendulum", "bounds": {"beta": {"value": 10.0, "proven": True,
                                                     "scope": "global"}}}
    ref = SetPoint([np.pi / 6])
    with pytest.raises(ControllerGainError, match=r"k_pi > beta"):
        verification.verify(robot, PDGravity(robot, 5.0, 1.0), ref, t_end=2.0, q0=[0.0],
                            certificate=cert, f_s=200.0)
    v = verification.verify(robot, PDGravity(robot, 20.0, 4.0), ref, t_end=6.0, q0=[0.0],
                            certificate=cert, f_s=200.0, title="library")
    assert v.guarantee.holds is True and v.within_guarantee is True
    assert v.certificate == "certificate.json" and v.verdict == "pass"
    # the equilibrium of Kp (q_d - q) + 10 sin q_d - 10 sin q = 0 is q = q_d
    assert v.metrics.final_q[0] == pytest.approx(np.pi / 6, abs=1e-6)
    assert v.simulation is not None and v.simulation.meta["title"] == "library"
    # without a certificate nothing is certified, and the run is the same
    free = verification.verify(robot, PDGravity(robot, 20.0, 4.0), ref, t_end=6.0,
                               q0=[0.0], f_s=200.0)
    assert free.guarantee.holds is None and free.within_guarantee is None
    np.testing.assert_array_equal(free.simulation.q, v.simulation.q)
    assert Verification.from_dict(v.to_dict()).to_dict() == v.to_dict()


# ------------------------------------------------- terms the law's model leaves out
def test_unmodelled_terms_are_the_simulated_plant() -> None:
    # The friction the condition names is the friction the simulator's plant has: the
    # robot file's (UR5 overlay: 0.5 N m s/rad on joint 6), the actuated joints' replaced
    # by the task's, over every free-system joint of a closed chain.
    ur5 = load_robot(ROBOTS / "ur5_overlay.toml", compiled=False)
    terms = verification.unmodelled_terms(ur5, {})
    assert terms.terms == ("viscous friction F_v = 0.5 N m s/rad at joint 6 (wrist_3_link)",)
    np.testing.assert_array_equal(terms.values["viscous"], plant_model(ur5).viscous)
    rpdr = load_robot(ROBOTS / "rpdr.toml", compiled=False)
    opts = {"coulomb": [0.1, 0.2], "torque_limit": 5.0,
            "measurement": Measurement(40000, "filtered", 150.0)}
    terms = verification.unmodelled_terms(rpdr, opts)
    np.testing.assert_array_equal(terms.values["coulomb"],
                                  plant_model(rpdr, coulomb=[0.1, 0.2]).coulomb)
    assert terms.values["coulomb"].size == rpdr.n_full == 4
    assert terms.terms == ("Coulomb friction F_c = 0.1 N m at q'_1 (link1), 0.2 N m at q'_2 "
                           "(link2)", "a torque limit |u_i| <= 5, 5 (N m, or V for a motor)",
                           "encoder quantisation (40000 counts/rev)",
                           "velocity from filtered differentiation (cutoff 150 Hz)")
    assert terms.values["torque_limit"].tolist() == [5.0, 5.0]
    assert (terms.values["encoder_cpr"], terms.values["cutoff"]) == (40000, 150.0)
    assert verification.unmodelled_terms(rpdr, {"measurement": Measurement()}).terms == ()
    with pytest.raises(SimulationError, match=r"viscous friction must be >= 0"):
        verification.unmodelled_terms(rpdr, {"viscous": -1.0})


def test_ur5_computed_torque_with_friction_is_not_certified(tmp_path: Path) -> None:
    # examples/tasks/ur5_computed_torque.toml: the overlay gives joint 6 viscous friction
    # that the computed-torque law does not compensate. simulation.json and the report
    # say the exact-model condition does not apply, and the run is not called within the
    # guarantee. (A sinusoid instead of the planned trajectory keeps the test short.)
    sets = ["simulate.q_d=\"sin\"", "simulate.amplitude=10.0", "simulate.omega=3.0",
            "simulate.offset=[0.0, -90.0, 0.0, -90.0, 0.0, 0.0]", "simulate.t_end=0.1"]
    task = load_task(TASKS / "ur5_computed_torque.toml", sets)
    robot = load_robot(task.robot_path)
    result = verification.verify_setup(verification.setup_from_task(robot, task, tmp_path))
    summary = result.to_dict()
    g = summary["guarantee"]
    assert g["holds"] is None and summary["within_guarantee"] is None
    assert g["values"]["viscous"] == [0.0] * 5 + [0.5]
    assert result.simulation is not None
    assert result.simulation.meta["viscous"].tolist() == g["values"]["viscous"]
    assert g["note"].startswith("not certified: the exact-model condition does not apply: "
                                "the simulated loop has viscous friction F_v = 0.5 N m s/rad "
                                "at joint 6 (wrist_3_link)")
    assert g["note"] in simulation_section(result, [])
    assert ("Status: **not certified: the exact-model condition does not apply"
            in simulation_section(result, []))
    # without the friction (a task override), the exact model is certified
    free = load_task(TASKS / "ur5_computed_torque.toml", [*sets, "simulate.viscous=0.0"])
    setup = verification.setup_from_task(robot, free, tmp_path)
    assert setup.guarantee.holds is True and "viscous" not in setup.guarantee.values
