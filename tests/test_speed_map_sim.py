"""A trajectory planned with a certified speed map, flown and checked against it.

The certificate and the plan of ``examples/tasks/rpdr_circle_map.toml`` with a coarse
3 x 3 map are built once per module (certify, plan, simulate: about 45 s). The numbers
are checked against the certificate's raw JSON with the crossing rule of Theorem 5.2K
written out again here (:func:`_local_radius`), not with the library's reader.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robocert.certifier.controllers import InverseDynamics
from robocert.certifier.verification import (
    POST_RUN_SPEED,
    REFERENCE_IN_DOMAIN,
    REFERENCE_SPEED,
    SPEED_MAP_ITERATIONS,
    recheck_domain_certificate,
    reference_checks,
    verify,
)
from robocert.certifier.verification_task import load_trajectory
from robocert.dynamics.sigma_schedule import SigmaSchedule
from robocert.errors import StageFileError
from robocert.io import read_stage_json, write_stage_json
from robocert.stages import plan, simulate, task_robot
from robocert.tasks import load_task

TASK = Path(__file__).resolve().parents[1] / "examples" / "tasks" / "rpdr_circle_map.toml"
OVERRIDES = ["domain.cells=[3,3]"]
T_I, F_S = 0.001, 1000.0


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Certificate, plan and simulation of the map task, built once."""
    out = tmp_path_factory.mktemp("speed_map_sim")
    task = load_task(TASK, OVERRIDES)
    plan(task, out)                         # certifies first (no certificate.json yet)
    sim = simulate(task, out)
    robot = task_robot(task)
    return {"out": out, "task": task, "robot": robot, "sim": sim,
            "cert": json.loads((out / "certificate.json").read_text()),
            "plan": json.loads((out / "plan.json").read_text()),
            "run": np.load(out / "simulation.npz")}


def _radius(cell: dict[str, Any], glob: float) -> float:
    """R(K) = max(r*(K), r*) from the raw JSON (null: inf; a cell not proven: r* only)."""
    own = 0.0
    if cell["proven"] and cell["restart"].get("valid"):
        own = math.inf if cell["restart"]["r"] is None else float(cell["restart"]["r"])
    return max(own, glob)


def _local_radius(cert: dict[str, Any], q: np.ndarray) -> float:
    """L(q) = min R(K) over the cells within R(K) of q (Theorem 5.2K), written out."""
    sm = cert["speed_map"]
    glob = float(cert["restart"]["r"])
    best = math.inf
    for cell in sm["cells"]:
        lo, hi = np.array(cell["lower"]), np.array(cell["upper"])
        dist = float(np.linalg.norm(q - np.clip(q, lo, hi)))
        rk = _radius(cell, glob)
        if dist <= rk * (1 + 1e-9) + 1e-12:
            best = min(best, rk)
    return best


def _m_max(cert: dict[str, Any]) -> int:
    """The largest m* over the cells: the cell's own when its r*(K) >= r*, else m*."""
    glob_r, glob_m = float(cert["restart"]["r"]), int(cert["restart"]["m"])
    ms = []
    for cell in cert["speed_map"]["cells"]:
        own = _radius(cell, 0.0)
        ms.append(int(cell["restart"]["m"]) if own >= glob_r and own > 0 else glob_m)
    return max(ms)


def test_map_plan_flies_within_the_guarantee(folder: dict[str, Any]) -> None:
    cert, plan_json, sim, run = folder["cert"], folder["plan"], folder["sim"], folder["run"]
    glob_speed = float(cert["restart"]["r"]) / T_I
    # the plan uses the map: faster than the global r* / T_i somewhere
    assert plan_json["qdot_norm_max"] > 1.2 * glob_speed
    assert sim["within_guarantee"] is True and sim["verdict"] == "pass"
    assert sim["guarantee"]["holds"] is True
    for name in (REFERENCE_SPEED, REFERENCE_IN_DOMAIN, SPEED_MAP_ITERATIONS, POST_RUN_SPEED):
        assert sim["checks"][name]["holds"] is True, name
    assert sim["checks"][SPEED_MAP_ITERATIONS]["limit"] == _m_max(cert)
    # the iteration's error stays within the certificate's e
    err = np.abs(run["sigma_error_after"])
    assert float(np.nanmax(err)) <= float(cert["e"])
    # the flown speed against L(q) / T_i at the flown state, recomputed here
    speeds = np.linalg.norm(run["dq"], axis=1)
    bounds = np.array([_local_radius(cert, q) for q in run["q"]]) / T_I
    assert np.all(speeds <= bounds)
    assert float(np.max(speeds)) > 1.2 * glob_speed
    k = int(np.argmax(speeds / bounds))
    assert sim["checks"][POST_RUN_SPEED]["value"] == pytest.approx(speeds[k], rel=1e-12)
    assert sim["checks"][POST_RUN_SPEED]["limit"] == pytest.approx(bounds[k], rel=1e-12)
    # the controller's condition read the map stretch by stretch (recomputed here)
    values = sim["guarantee"]["values"]
    assert values["qdot_peak"] == pytest.approx(plan_json["qdot_norm_max"], rel=1e-12)
    sm, glob = plan_json["speed_map"], float(cert["restart"]["r"])
    factor = sm["f_i"] * (1.0 - sm["speed_margin"])
    radii = [min(p["v_bound"] / factor, _radius(cert["speed_map"]["cells"][p["cell"]], glob))
             for p in sm["pieces"]]
    k = int(np.argmax([p["qdot_norm_max"] / r for p, r in zip(sm["pieces"], radii, strict=True)]))
    assert values["qdot_tightest"] == pytest.approx(sm["pieces"][k]["qdot_norm_max"], rel=1e-12)
    assert values["qdot_limit_tightest"] == pytest.approx(radii[k] / T_I, rel=1e-12)
    assert values["cell_tightest"] == sm["pieces"][k]["cell"]
    assert values["m_required"] <= _m_max(cert)


def test_map_plan_records_its_smallest_bound(folder: dict[str, Any]) -> None:
    out, plan_json = folder["out"], folder["plan"]
    with np.load(out / "trajectory.npz") as data:
        v_max = float(data["v_max"])
    pieces = plan_json["speed_map"]["pieces"]
    assert v_max == pytest.approx(min(p["v_bound"] for p in pieces), rel=1e-12)
    assert v_max == pytest.approx(plan_json["v_max"], rel=1e-12)
    assert all(p["qdot_norm_max"] <= p["v_bound"] for p in pieces)


def test_same_trajectory_without_the_map_is_flagged(folder: dict[str, Any]) -> None:
    cert = copy.deepcopy(folder["cert"])
    del cert["speed_map"]
    robot = folder["robot"]
    ref = load_trajectory(folder["out"] / "trajectory.npz", robot.n)
    res = verify(robot, InverseDynamics(robot, 900.0, 60.0), ref, certificate=cert,
                 sigma=SigmaSchedule(T_I, 8), integrator="rk", substeps=4, f_s=F_S,
                 override=True, planned_qdot_peak=folder["plan"]["qdot_norm_max"])
    out = res.to_dict()
    assert out["within_guarantee"] is False
    assert out["guarantee"]["holds"] is False
    speed = out["checks"][REFERENCE_SPEED]
    assert speed["holds"] is False
    assert speed["limit"] == pytest.approx(float(cert["restart"]["r"]) / T_I, rel=1e-12)
    assert speed["value"] > speed["limit"]
    assert out["checks"][POST_RUN_SPEED]["holds"] is False
    assert SPEED_MAP_ITERATIONS not in out["checks"]


def _proven_cell(cert: dict[str, Any]) -> int:
    cells = cert["speed_map"]["cells"]
    return next(i for i, c in enumerate(cells) if c["proven"] and c["c1"] is not None)


def test_forged_radius_refused(folder: dict[str, Any], tmp_path: Path) -> None:
    cert = copy.deepcopy(folder["cert"])
    cert.pop("digest")
    k = _proven_cell(cert)
    cert["speed_map"]["cells"][k]["r"] *= 2.0
    path = write_stage_json(tmp_path / "certificate.json", cert)    # a fresh, valid digest
    doc = read_stage_json(path, committed=False)
    with pytest.raises(StageFileError, match=rf"field 'speed_map\.cells\[{k}\]\.r'"):
        recheck_domain_certificate(doc, path)
    forged = copy.deepcopy(folder["cert"])
    forged["speed_map"]["cells"][k]["restart"]["r"] *= 2.0
    with pytest.raises(StageFileError, match=rf"'speed_map\.cells\[{k}\]\.restart\.r'"):
        recheck_domain_certificate(forged)


def test_cell_c1_above_the_global_c1_refused(folder: dict[str, Any]) -> None:
    forged = copy.deepcopy(folder["cert"])
    k = _proven_cell(forged)
    forged["speed_map"]["cells"][k]["c1"] = 1.5 * float(forged["c1"]["value"])
    with pytest.raises(StageFileError, match=rf"'speed_map\.cells\[{k}\]\.c1'.*global c1"):
        recheck_domain_certificate(forged)
    recheck_domain_certificate(folder["cert"])      # the file as written passes


def test_m_below_m_max_flagged(folder: dict[str, Any]) -> None:
    cert, robot = recheck_domain_certificate(folder["cert"]), folder["robot"]
    ref = load_trajectory(folder["out"] / "trajectory.npz", robot.n)
    m_max = _m_max(folder["cert"])
    t_end = float(ref.t[-1]) + 0.1
    low = reference_checks(robot, ref, t_end, F_S, cert, T_I, m=m_max - 1)
    check = low[SPEED_MAP_ITERATIONS]
    assert check.holds is False and check.value == m_max - 1 and check.limit == m_max
    assert reference_checks(robot, ref, t_end, F_S, cert, T_I,
                            m=m_max)[SPEED_MAP_ITERATIONS].holds is True


def test_cells_that_miss_part_of_the_box_or_leave_p_refused(folder: dict[str, Any]) -> None:
    """The cells must cover the actuated box of D' (Theorem 5.2K needs a cell holding
    every start), and each P_K must lie in P."""
    forged = copy.deepcopy(folder["cert"])
    del forged["speed_map"]["cells"][4]
    with pytest.raises(StageFileError, match=r"'speed_map\.cells'.*do not cover"):
        recheck_domain_certificate(forged)
    forged = copy.deepcopy(folder["cert"])
    k = _proven_cell(forged)
    forged["speed_map"]["cells"][k]["passive"]["upper"][0] += 1.0
    with pytest.raises(StageFileError, match=rf"'speed_map\.cells\[{k}\]\.passive'.*inside"):
        recheck_domain_certificate(forged)
    # a wider P_K inside P: the box of c2 no longer contains P_K grown by the growth
    forged = copy.deepcopy(folder["cert"])
    p_hi = forged["domain"]["upper"][2:]
    k, j = next((i, j) for i, c in enumerate(forged["speed_map"]["cells"]) if c["proven"]
                for j in range(2) if c["passive"]["upper"][j] + 0.1 < p_hi[j])
    forged["speed_map"]["cells"][k]["passive"]["upper"][j] += 0.1
    with pytest.raises(StageFileError, match=rf"'speed_map\.cells\[{k}\]\.c2_box'.*contain"):
        recheck_domain_certificate(forged)
