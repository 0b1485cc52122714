"""Runs are sized before they start: estimates, limits and the refusals naming the field."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from robocert.budget import (
    ENV_SCALE,
    PLAN_MAX_SAMPLES,
    SIMULATE_MAX_STEPS,
    budget_scale,
    byte_text,
    check_robot_file,
    check_serial_model,
    check_simulation,
    number_text,
    serial_build_seconds,
    simulation_bytes_per_step,
    simulation_steps,
    trajectory_bytes_per_sample,
)
from robocert.certifier.controllers import PDComputedFeedforward
from robocert.dynamics import load_robot
from robocert.dynamics.simulate import SetPoint, simulate
from robocert.errors import InputError, RobotFileError, SimulationError, TaskFileError
from robocert.fields import FieldReader
from robocert.planner import plan
from robocert.planner.paths import via_points
from robocert.planner.plan_section import build_paths, plan_options, read_limits
from robocert.planner.planning import dense_sample_count, trajectory_sample_count
from robocert.planner.timing import limits_from_robot
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "examples" / "robots"
VIA = [[0.0, 0.0], [1.2, -0.5]]


def _sci(x: float) -> str:
    """4e9 -> "4.0e9", 1.2e-3 -> "1.2e-3" (the counts of the messages)."""
    return f"{x:.1e}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


@pytest.fixture(scope="module")
def rr():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "rr.toml")


@pytest.fixture(scope="module")
def pendulum():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "pendulum.toml")


@pytest.fixture(autouse=True)
def _no_scale(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_SCALE, raising=False)


def _rr_task(tmp_path: Path, plan_lines: str = "") -> Path:
    task = tmp_path / "rr_task.toml"
    task.write_text(f'robot = "{(ROBOTS / "rr.toml").as_posix()}"\n\n[plan]\npath = "joint"\n'
                    f'via = {VIA}\nv_max = 1.5\nacceleration_max = [200.0, 200.0]\n'
                    f'gridpoints = 100\n{plan_lines}')
    return task


def _plan_task(robot, task: Path, overrides: list[str]):  # type: ignore[no-untyped-def]
    t = load_task(task, overrides)
    reader = t.reader("plan")
    return plan(robot, build_paths(robot, reader), limits=read_limits(robot, reader),
                **plan_options(reader, has_certificate=False))


# ---------------------------------------------------------------------------- helpers
def test_text_of_sizes_and_numbers() -> None:
    assert byte_text(2.4e10) == "24 GB"
    assert byte_text(2.5e9) == "2.5 GB"
    assert byte_text(3e5) == "300 kB"
    assert byte_text(2.5e14) == "250 TB"
    assert number_text(2e6) == "2e6" and number_text(1e-9) == "1e-9"
    assert number_text(2.5e6) == "2.5e6" and number_text(400.0) == "400"


def test_budget_scale_reads_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    assert budget_scale() == 1.0
    monkeypatch.setenv(ENV_SCALE, "10")
    assert budget_scale() == 10.0
    for bad in ("abc", "0", "-1", "inf", "nan"):
        monkeypatch.setenv(ENV_SCALE, bad)
        with pytest.raises(InputError, match=rf"environment variable {ENV_SCALE}.*"
                                             r"expected a number > 0"):
            budget_scale()


# -------------------------------------------------------------------------------- plan
def test_sample_counts() -> None:
    # 0.5 s at 1 ms: samples at 0, 1, ..., 499 ms plus the end point -> 501 (+1 spare)
    assert trajectory_sample_count([0.5], 1e-3) == math.floor(0.5 / 1e-3) + 2
    assert trajectory_sample_count([0.5, 0.25], 1e-3) == 502 + 252
    legs = [via_points(VIA), via_points(VIA)]
    assert dense_sample_count(legs, 100, 4) == 2 * ((100 + len(legs[0].knots)) * 4 + 1)


def test_tiny_sample_period_is_refused_before_sampling(rr, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    task = _rr_task(tmp_path)
    duration = _plan_task(rr, task, []).duration
    expected = math.floor(duration / 1e-12) + 2       # ~1e12 samples: cannot be allocated
    start = time.perf_counter()
    with pytest.raises(TaskFileError) as info:
        _plan_task(rr, task, ["plan.sample_period=1e-12"])
    assert time.perf_counter() - start < 60.0
    exc = info.value
    assert exc.file == "--set" and exc.item == "[plan]" and exc.field == "sample_period"
    size = byte_text(expected * trajectory_bytes_per_sample(2, 2))
    assert f"gives {_sci(expected)} samples" in exc.reason
    assert f"(about {size})" in exc.reason
    assert f"the limit is {number_text(PLAN_MAX_SAMPLES)} samples" in exc.reason
    assert "set [plan] max_samples to raise it" in exc.reason


def test_max_samples_sets_the_limit(rr, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    res = _plan_task(rr, _rr_task(tmp_path), [])
    count = math.floor(res.duration / 1e-3) + 2
    with pytest.raises(TaskFileError, match=rf"rr_task.toml: \[plan\]: field 'sample_period'.*"
                                            rf"the limit is {count - 1} samples"):
        _plan_task(rr, _rr_task(tmp_path, f"max_samples = {count - 1}\n"), [])
    ok = _plan_task(rr, _rr_task(tmp_path, f"max_samples = {count}\n"), [])
    assert len(ok.trajectory.t) <= count
    with pytest.raises(TaskFileError, match=r"field 'max_samples': must be > 0"):
        _plan_task(rr, _rr_task(tmp_path, "max_samples = 0\n"), [])


def test_huge_grid_is_refused_before_timing(rr, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    knots = len(via_points(VIA).knots)
    with pytest.raises(TaskFileError) as info:
        _plan_task(rr, _rr_task(tmp_path), ["plan.gridpoints=1000000000"])
    exc = info.value
    assert exc.file == "--set" and exc.field == "gridpoints"
    count = (10 ** 9 + knots) * 4 + 1
    assert f"gives {_sci(count)} dense verification samples" in exc.reason
    assert "set [plan] max_dense_samples to raise it" in exc.reason


def test_environment_scale_applies_to_default_limits(rr, monkeypatch: pytest.MonkeyPatch,
                                                      tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv(ENV_SCALE, "1e-4")               # 200 samples, 100 dense samples
    with pytest.raises(TaskFileError, match=r"the limit is 100 dense verification samples"):
        _plan_task(rr, _rr_task(tmp_path), [])
    monkeypatch.setenv(ENV_SCALE, "1e-2")               # 2e4 samples: enough
    assert _plan_task(rr, _rr_task(tmp_path), []).verified


def test_library_plan_has_a_default_budget(rr) -> None:  # type: ignore[no-untyped-def]
    lim = limits_from_robot(rr, acceleration=[200.0, 200.0])
    with pytest.raises(InputError, match=r"robocert.planner.plan: field 'sample_period'.*"
                                         r"pass max_samples= to raise it"):
        plan(rr, via_points(VIA), limits=lim, v_max=1.5, gridpoints=100, sample_period=1e-12)
    with pytest.raises(InputError, match=r"the limit is 10 samples"):
        plan(rr, via_points(VIA), limits=lim, v_max=1.5, gridpoints=100, max_samples=10)
    # duration mode: refused before any timing, from the duration given
    with pytest.raises(InputError, match=r"sample_period = 0.001 s over the 1e6 s "
                                         r"trajectory gives 1.0e9 samples"):
        plan(rr, via_points(VIA), limits=lim, v_max=1.5, gridpoints=100, mode="duration",
             duration=1e6)


# --------------------------------------------------------------------------- simulate
def _reader(table: dict, origins: dict | None = None) -> FieldReader:  # type: ignore[type-arg]
    return FieldReader("task.toml", "[simulate]", table, TaskFileError, origins or {})


def test_simulation_steps_and_check() -> None:
    assert simulation_steps(100.0, 1e3, 0.01) == 100_000
    assert simulation_steps(100.0, None, 0.01) == 10_000
    assert simulation_steps(1.0, None, 0.3) == 4          # ceil(3.33)
    r = _reader({"f_s": 1e9}, {"f_s": "--set"})
    with pytest.raises(TaskFileError) as info:
        check_simulation(r, 100.0, 1e9, 0.01, 2, "rk", 4)
    exc = info.value
    assert exc.file == "--set" and exc.field == "f_s"
    assert "t_end = 100 s at f_s = 1e9 Hz gives 1.0e11 controller samples" in exc.reason
    assert byte_text(1e11 * simulation_bytes_per_step(2)) in exc.reason
    assert "1.6e12 model evaluations" in exc.reason                # 4 x 4 substeps x 1e11
    assert f"the limit is {number_text(SIMULATE_MAX_STEPS)} controller samples" in exc.reason
    assert "set [simulate] max_steps to raise it" in exc.reason
    # t_end from --set is the one named; analog runs count outputs
    r = _reader({"t_end": 1e9}, {"t_end": "--set"})
    with pytest.raises(TaskFileError, match=r"--set: \[simulate\]: field 't_end': t_end = 1e9 s "
                                            r"every record_dt = 0.01 s gives 1.0e11 outputs"):
        check_simulation(r, 1e9, None, 0.01, 2)
    # max_steps raises the limit, and is what simulate() is then given
    assert check_simulation(_reader({"max_steps": 2e11}), 100.0, 1e9, 0.01, 2) == 2e11


def test_simulate_refuses_a_run_beyond_its_budget(pendulum) -> None:  # type: ignore[no-untyped-def]
    ctl = PDComputedFeedforward(pendulum, 10.0, 1.0)
    start = time.perf_counter()
    for kwargs in ({"f_s": 1e9}, {"f_s": None, "record_dt": 1e-9}):
        with pytest.raises(SimulationError, match=r"gives 1.0e11 .*the limit is 2e6"):
            simulate(pendulum, ctl, SetPoint([1.0]), 100.0, [0.0], **kwargs)
    assert time.perf_counter() - start < 30.0
    with pytest.raises(SimulationError, match=r"gives 1.0e3 controller samples.*the limit is "
                                              r"999 controller samples"):
        simulate(pendulum, ctl, SetPoint([1.0]), 1.0, [0.0], f_s=1e3, max_steps=999)
    res = simulate(pendulum, ctl, SetPoint([1.0]), 1.0, [0.0], f_s=1e3, max_steps=1000)
    assert len(res.t) == 1001


# ------------------------------------------------------------------------ robot models
def test_serial_model_estimate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert serial_build_seconds(12) == pytest.approx(15.0)
    assert serial_build_seconds(24) == pytest.approx(15.0 * 16)
    assert check_serial_model(6, "six.toml") is None           # about 1 s
    warn = check_serial_model(12, "twelve.toml")
    assert warn is not None and warn.startswith("twelve.toml: 12 links") and "15 s" in warn
    with pytest.raises(RobotFileError, match=r"thirty.toml: field 'link': 30 links: building the "
                                             r"symbolic model would take about 586 s.*the "
                                             r"limit is 120 s"):
        check_serial_model(30, "thirty.toml")
    monkeypatch.setenv(ENV_SCALE, "10")
    assert check_serial_model(30, "thirty.toml") is not None    # 586 s < 1200 s: a warning
    monkeypatch.delenv(ENV_SCALE)
    link = ('[[link]]\njoint = "R"\nalpha = 0.0\na = 0.1\nd = 0.0\ntheta = 0.0\nmass = 1.0\n'
            'com = [0.05, 0.0, 0.0]\ninertia = [0.01, 0.01, 0.01]\n')
    robot = tmp_path / "chain30.toml"
    robot.write_text('name = "chain"\n' + link * 30)
    with pytest.raises(RobotFileError, match=r"chain30.toml: field 'link': 30 links"):
        check_robot_file(robot)
    assert check_robot_file(ROBOTS / "rr.toml") is None
    assert check_robot_file(ROBOTS / "rpdr.toml") is None       # closed chain: not counted
    assert check_robot_file(ROBOTS / "ur5.urdf") is None
    assert check_robot_file(tmp_path / "missing.toml") is None  # loading reports it


def test_trajectory_bytes_count_the_arrays() -> None:
    # t, s, sdot, sddot, det, residual, 3 end-effector entries plus one spare: 10;
    # q, q_s, q_ss, qdot, qddot and the torque terms a, b, c: 8 n; q', q'_s, q'_ss, qdot': 4 n'
    assert trajectory_bytes_per_sample(2, 4) == 8 * (10 + 16 + 16)
    assert np.isclose(simulation_bytes_per_step(4), 8 * 52)


def test_ik_samples_are_counted_before_solving() -> None:
    rpdr = load_robot(ROBOTS / "rpdr.toml")
    task = load_task(ROOT / "examples" / "tasks" / "rpdr_circle.toml", ["plan.turns=1e6"])
    start = time.perf_counter()
    with pytest.raises(TaskFileError) as info:
        build_paths(rpdr, task.reader("plan"))
    assert time.perf_counter() - start < 30.0
    exc = info.value
    expected = math.ceil(2.0 * math.pi * 0.0762 * 1e6 / 2e-3) + 1     # one per 2 mm of arc
    assert exc.file == "--set" and exc.item == "[plan]" and exc.field == "turns"
    assert f"gives {_sci(expected)} inverse-kinematics samples" in exc.reason
    assert "set [plan] max_dense_samples to raise it" in exc.reason
    task = load_task(ROOT / "examples" / "tasks" / "rpdr_circle.toml", ["plan.ik_samples=2000000"])
    with pytest.raises(TaskFileError, match=r"field 'ik_samples': ik_samples = 2000000 gives "
                                            r"2.0e6 inverse-kinematics samples"):
        build_paths(rpdr, task.reader("plan"))
