"""Randomly generated Delta geometries through the whole pipeline: certified or refused.

Each example draws a Delta (effective base radius, upper arm, forearm long enough for
every symmetric pose to have an assembly, shoulders of the reference, assembly mode;
:func:`tests.test_delta.delta_text`) and writes a task for it: a box D' of +-4 deg about
the reference shoulders, with the passive coordinates' range over that box (sampled by
the closed form, widened by 3 deg), the actuated cover, a move of the platform by 5 mm
(inside D') or 200 mm (out of it: the plan is refused) and back, and computed torque
with the real-time iteration (5.3). ``robocert run`` must then either exit 0 with every
stage written and its verdict consistent with the certificate (within the guarantee only
when c1 and c2 are proven), or exit 2 with one line naming what it refused, no
traceback, and no stage file of the refused stage or after it.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.errors import SigmaError
from tests.test_delta import delta_text

SHOULDER_BOX = 4.0  # deg, half width of the shoulders' box
PASSIVE_PAD = 3.0   # deg added to the sampled range of each passive coordinate


def _task(robot_file: Path, reference: list[float], move: float) -> str | None:
    """The task text for the robot, or None when the box has shoulders without assembly."""
    robot = load_robot(robot_file, compiled=False)
    theta = np.radians(reference[:3])
    pas = []
    for offs in itertools.product((-1.0, 0.0, 1.0), repeat=3):
        try:
            pas.append(robot.sigma(theta + np.radians(SHOULDER_BOX) * np.array(offs),
                                   method="analytic").q_full[3:])
        except SigmaError:
            return None
    pas_deg = np.degrees(np.array(pas))
    lower = [x - SHOULDER_BOX for x in reference[:3]] + list(pas_deg.min(axis=0) - PASSIVE_PAD)
    upper = [x + SHOULDER_BOX for x in reference[:3]] + list(pas_deg.max(axis=0) + PASSIVE_PAD)
    p0 = np.ravel(robot.end_effector(robot.sigma(theta, method="analytic").q_full))
    p1 = p0 + np.array([move, 0.0, 0.0])
    points = [list(map(float, p)) for p in (p0, p1, p0)]
    return f"""robot = "{robot_file.name}"

[domain]
lower = {[float(x) for x in lower]!r}
upper = {[float(x) for x in upper]!r}
zeta1 = 0.5
e = 0.0005
Ti = 0.001
cover = "actuated"
gap = 0.05

[plan]
path = "segments"
points = {points!r}
mode = "min_time"
f_i = 1000.0
speed_margin = 0.15
gridpoints = 100

[simulate]
controller = "inverse_dynamics"
Kp = 900.0
Kd = 60.0
f_s = 1000.0
T_i = 0.001
m = 8
q_d = "trajectory"
integrator = "rk"
substeps = 2
sigma_error_max = 0.0005
"""


@pytest.mark.slow
@settings(max_examples=3, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(base=st.floats(0.1, 0.4), platform=st.floats(0.0, 0.7), l_up=st.floats(0.15, 0.5),
       reach=st.floats(1.3, 2.5), theta=st.floats(0.1, 0.9),
       mode=st.sampled_from(["below", "above"]), move=st.sampled_from([0.005, 0.2]))
def test_random_delta_is_certified_or_refused_clearly(
        tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str],
        base: float, platform: float, l_up: float, reach: float, theta: float,
        mode: str, move: float) -> None:
    r_eff = base * (1.0 - platform)
    l_fore = reach * (r_eff + l_up)
    folder = tmp_path_factory.mktemp("delta_run")
    robot_file = folder / "delta.toml"
    robot_file.write_text(delta_text(r_eff, l_up, l_fore, mode, theta))
    reference = [math.degrees(theta)] * 3
    text = _task(robot_file, reference + [0.0] * 6, move)
    if text is None:
        return
    task = folder / "task.toml"
    task.write_text(text)
    out = folder / "out"
    capsys.readouterr()
    rc = main(["run", str(task), "--out", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 2:
        lines = [x for x in err.splitlines() if x.startswith("robocert: error:")]
        assert len(lines) == 1, err
        written = {p.name for p in out.iterdir()} if out.exists() else set()
        # the stage that refused wrote nothing, nor did any after it
        stages = ["certificate.json", "plan.json", "simulation.json"]
        present = [s in written for s in stages]
        assert present == sorted(present, reverse=True) and not all(present)
        return
    assert rc == 0, err
    cert = json.loads((out / "certificate.json").read_text())
    sim = json.loads((out / "simulation.json").read_text())
    plan = json.loads((out / "plan.json").read_text())
    assert plan["verified"]
    proven = bool(cert["c1"]["proven"] and cert["c2"]["proven"])
    assert cert["proven"] == proven
    assert sim["verdict"] in ("pass", "fail")
    # within the guarantee only on a proven certificate whose condition holds
    if sim["within_guarantee"]:
        assert proven and sim["guarantee"]["holds"] is True
