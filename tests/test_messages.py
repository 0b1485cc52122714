"""Messages that say what happened: ignored overrides, diverged runs, refused boxes."""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pytest

from robocert.budget import DOMAIN_MAX_SOLVES, ENV_SCALE
from robocert.certifier.controllers import PDComputedFeedforward
from robocert.certifier.domain import box_fields, certify_domain, covering_solves
from robocert.certifier.domain_spec import DomainSpec
from robocert.dynamics import load_robot
from robocert.dynamics.plant_ode import SolverMessages
from robocert.dynamics.simulate import SetPoint, simulate
from robocert.errors import DomainRefusedError, TaskFileError
from robocert.tasks import STAGE_READS, load_task

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "examples" / "robots"
TASKS = ROOT / "examples" / "tasks"


@pytest.fixture(scope="module")
def pendulum():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "pendulum.toml")


@pytest.fixture(scope="module")
def rpdr():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "rpdr.toml")


# ------------------------------------------------------------------- --set overrides
def test_overrides_of_sections_a_stage_does_not_read() -> None:
    task = load_task(TASKS / "rpdr_circle.toml",
                     ["simulate.Kp=3", "plan.gridpoints=200", "domain.e=0.001"])
    assert task.override_warnings("plan") == [
        "--set simulate.Kp=3: the plan stage does not read [simulate]"]
    assert task.unused_overrides(STAGE_READS["certify"]) == ["simulate.Kp=3",
                                                           "plan.gridpoints=200"]
    assert task.override_warnings("certify") == [
        "--set simulate.Kp=3: the certify stage does not read [simulate]",
        "--set plan.gridpoints=200: the certify stage does not read [plan]"]
    assert task.override_warnings("simulate") == []
    assert task.override_warnings("plan", ("plan",)) == [
        "--set simulate.Kp=3: the plan stage does not read [simulate]",
        "--set domain.e=0.001: the plan stage does not read [domain]"]
    assert load_task(TASKS / "rpdr_circle.toml").override_warnings("plan") == []


# ------------------------------------------------------------------ diverged runs
def _at_time(message: str) -> float:
    return float(re.search(r"At t = ([-+0-9.eE]+)", message).group(1))  # type: ignore[union-attr]


def test_analog_integrator_failure_is_one_line_and_consistent(pendulum, capfd) -> None:  # type: ignore[no-untyped-def]
    # Kp = 1e12 (pendulum_pd_ff.toml with --set simulate.Kp=1e12): CVODES gives up in
    # the first output interval [0, 0.01 s]
    res = simulate(pendulum, PDComputedFeedforward(pendulum, 1e12, 1.0),
                   SetPoint([np.pi / 2]), 100.0, [-3.43], f_s=None, record_dt=0.01)
    err = capfd.readouterr().err
    assert err == ""                                       # no solver text, no input dumps
    assert res.diverged and "\n" not in res.message
    assert res.message.startswith("the integrator failed at t = ")
    assert "mxstep steps taken before reaching tout" in res.message
    assert res.t_end == 0.0                                # no output reached
    assert res.diverged_at == pytest.approx(_at_time(res.message), rel=1e-12)
    assert res.t_end <= res.diverged_at <= res.t_end + 0.01


def test_sampled_integrator_failure_time_is_inside_the_failing_sample(pendulum, capfd) -> None:  # type: ignore[no-untyped-def]
    ts = 0.01
    res = simulate(pendulum, PDComputedFeedforward(pendulum, 1e6, 1.0), SetPoint([np.pi / 2]),
                   1.0, [-3.43], f_s=1.0 / ts, divergence_limit=1e300)
    assert capfd.readouterr().err == ""
    assert res.diverged and res.message.startswith("the integrator failed")
    # the solver times from the start of the sample it could not finish, which is t_end
    start = float(re.search(r"start of the step at t = ([0-9.e+-]+) s", res.message).group(1))  # type: ignore[union-attr]
    assert start == pytest.approx(res.t_end, abs=1e-12)
    assert res.diverged_at == pytest.approx(res.t_end + _at_time(res.message), rel=1e-12)
    assert res.t_end < res.diverged_at <= res.t_end + ts
    assert len(res.t) == round(res.t_end / ts) + 1        # every kept sample recorded


def test_rejected_state_is_one_step_after_t_end(pendulum, capfd) -> None:  # type: ignore[no-untyped-def]
    ts = 0.01
    res = simulate(pendulum, PDComputedFeedforward(pendulum, 1e6, 1.0), SetPoint([np.pi / 2]),
                   1.0, [-3.43], f_s=1.0 / ts)
    assert capfd.readouterr().err == ""
    assert res.diverged and res.message.startswith("tracking error beyond divergence_limit")
    assert res.diverged_at == pytest.approx(res.t_end + ts, abs=1e-12)
    assert np.all(np.abs(res.error) <= 1e3)               # every kept state within the limit


def test_solver_messages_keep_the_first_line() -> None:
    import sys

    msgs = SolverMessages()
    with msgs.capture():
        sys.stderr.write("At t = 0.25 and h = 1e-20, the corrector failed.\nFunction f\n")
        print("Input 0 (x0): [1, 2]")
    assert msgs.first == "At t = 0.25 and h = 1e-20, the corrector failed."
    assert msgs.count == 3 and msgs.failure_time() == 0.25
    assert msgs.failure(1.0, 1.25) == ("the integrator failed at t = 1.25 s (the solver, timing "
                                       "from the start of the step at t = 1 s: At t = 0.25 and "
                                       "h = 1e-20, the corrector failed.)")
    with msgs.capture():
        pass
    assert msgs.first == "" and msgs.failure_time() is None
    assert msgs.failure(0.0, 0.0) == "the integrator failed"
    # a run that went on: one line with the first text the solver wrote
    out = io.StringIO()
    msgs.report(out)
    assert out.getvalue() == ("robocert: warning: the integrator reported: At t = 0.25 and "
                              "h = 1e-20, the corrector failed. (2 more lines not shown)\n")
    quiet = io.StringIO()
    SolverMessages().report(quiet)
    assert quiet.getvalue() == ""


# ------------------------------------------------------------------- refused boxes
def test_box_without_the_manifold_names_the_task_file(rpdr) -> None:  # type: ignore[no-untyped-def]
    task = load_task(TASKS / "rpdr_circle.toml", ["domain.lower=[-30, 150, -20, -20]",
                                                  "domain.upper=[30, 210, -10, -10]"])
    spec = DomainSpec.from_task(task, rpdr)
    assert box_fields(spec) == f"{task.source}: [domain]: fields 'lower' and 'upper'"
    with pytest.raises(DomainRefusedError,
                       match=rf"^{re.escape(task.source)}: \[domain\]: fields 'lower' and "
                             r"'upper': D' contains no point of the constraint manifold.*"
                             r"\|\|phi\|\| = 0\.67"):
        certify_domain(rpdr, spec)


def test_box_from_python_names_the_spec(rpdr) -> None:  # type: ignore[no-untyped-def]
    lo, hi = np.radians([-30.0, 150.0, -20.0, -20.0]), np.radians([30.0, 210.0, -10.0, -10.0])
    with pytest.raises(DomainRefusedError, match=r"^<DomainSpec>: DomainSpec: fields 'lower' "
                                                 r"and 'upper': D' contains no point"):
        certify_domain(rpdr, DomainSpec(lo, hi, e=5e-4, qdot_max=6.0))


def test_covering_too_fine_is_refused(rpdr, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.delenv(ENV_SCALE, raising=False)
    # 41 x 41 grid points x 3^2 passive starts (n = 2, n' = 4)
    assert covering_solves(rpdr, 41) == 41 ** 2 * 9
    task = load_task(TASKS / "rpdr_circle.toml", ["domain.grid=1000"])
    spec = DomainSpec.from_task(task, rpdr)
    assert covering_solves(rpdr, 1000) > DOMAIN_MAX_SOLVES
    with pytest.raises(TaskFileError, match=rf"^{re.escape(task.source)}: \[domain\]: field "
                                            r"'grid': grid = 1000 gives 9.0e6 Newton solves"):
        certify_domain(rpdr, spec)
