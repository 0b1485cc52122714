"""Planning with a certified speed map: v_max(q) = L(q) f_i (1 - margin) along the path.

Independent references: SpeedMap.local_bound (the crossing rule of Theorem 5.2K) at
dense instants of the continuous trajectory, evaluated point by point from the timing
(not the planner's boxes); a brute-force minimum of L over points of a box; the plan
with the global bound r* f_i; and the numbers of the circle plan made before the map
existed (duration, v_max, qdot_norm_max of examples/tasks/rpdr_circle.toml).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from robocert.certifier.domain import DomainSpec, certify_domain
from robocert.certifier.speed_map import certify_speed_map
from robocert.dynamics import load_robot
from robocert.errors import CertificateError
from robocert.io import to_jsonable
from robocert.planner import plan
from robocert.planner.guarantee import ManifoldBounds, verify
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle
from robocert.planner.plan_result import PlanResult
from robocert.planner.speed_limit import SpeedLimit, interval_boxes
from robocert.planner.timing import limits_from_robot, parameterize, path_data, path_grid
from robocert.report.plan import plan_section
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
RPDR = ROOT / "examples" / "robots" / "rpdr.toml"
TASK = ROOT / "examples" / "tasks" / "rpdr_circle.toml"
GRID = (3, 3)
F_I = 1000.0        # Hz, T_i = 1 ms
MARGIN = 0.05       # speed_margin of the circle tasks
FREE = [np.inf, np.inf]
#: plan.json keys of a plan without a speed map, in their order (unchanged by the map)
KEYS = ("source", "task", "robot", "path", "legs", "mode", "profile", "duration", "t_min",
        "t_plain_toppra", "v_max", "v_max_from", "speed_margin", "v_max_proven", "r", "r_restart",
        "r_proven", "f_i", "qdot_norm_max", "qdot_norm_attained", "domain_margin_min",
        "domain_margin_proven", "torque_max", "torque_upper", "torque_upper_proven", "torque_limit",
        "acceleration_max", "det_psi_min", "replans", "verified", "n_dense_samples", "units",
        "notes", "plots")


@pytest.fixture(scope="module")
def robot():
    return load_robot(RPDR)


@pytest.fixture(scope="module")
def cert(robot):
    return certify_domain(robot, DomainSpec.from_task(load_task(TASK), robot))


@pytest.fixture(scope="module")
def smap(robot, cert):
    spec = DomainSpec.from_task(load_task(TASK), robot)
    return certify_speed_map(robot, spec, cells=list(GRID), cert=cert)


@pytest.fixture(scope="module")
def map_cert(cert, smap):
    return dataclasses.replace(cert, speed_map=smap)


@pytest.fixture(scope="module")
def jp(robot):
    path, _ = ClosedChainIK(robot).joint_path(circle((0.1524, 0.254), 0.0762,
                                                     start_angle=-math.pi / 2))
    return path


@pytest.fixture(scope="module")
def map_plan(robot, jp, map_cert):
    return plan(robot, jp, certificate=map_cert, f_i=F_I, speed_margin=MARGIN,
                path_kind="circle")


@pytest.fixture(scope="module")
def global_plan(robot, jp, cert):
    return plan(robot, jp, certificate=cert, f_i=F_I, speed_margin=MARGIN, path_kind="circle")


def _speeds(p, n):
    """(q, ||qdot||) at n instants of the continuous trajectory of plan ``p``."""
    s, sd, _ = p.timing.at(np.linspace(0.0, p.duration, n))
    return p.path(s), np.linalg.norm(p.path(s, 1), axis=1) * sd


def test_map_plan_keeps_the_local_bound(map_plan, smap):
    """||qdot(t)|| <= L(q(t)) f_i (1 - margin) at 20 001 instants, L from
    SpeedMap.local_bound one point at a time; the samples of the written trajectory too."""
    res = map_plan
    assert res.verified and res.v_max_from == "speed map" and res.v_max_proven is True
    assert res.speed_map["m"] == smap.m_max(restarts=True)
    assert res.speed_map["f_i"] == F_I and res.speed_map["restarts"] is True
    q, vn = _speeds(res.plans[0], 20001)
    bound = np.array([smap.local_bound(x, restarts=True) for x in q]) * F_I * (1 - MARGIN)
    assert np.all(vn <= bound)
    assert np.max(vn / bound) > 0.99          # the bound is active somewhere
    traj = res.trajectory
    tb = smap.local_bounds(traj.q, restarts=True) * F_I * (1 - MARGIN)
    assert np.all(np.linalg.norm(traj.dq, axis=1) <= tb)
    # v_max: the smallest bound used, at least the smallest R(K) of the map
    pieces = res.speed_map["pieces"]
    assert res.v_max == min(r["v_bound"] for r in pieces) == res.speed_map["v_max_min"]
    radii = [smap.radius(k, True) for k in range(len(smap.cells))]
    assert res.v_max >= min(radii) * F_I * (1 - MARGIN) * (1 - 1e-12)
    for r in pieces:
        assert r["v_bound"] == pytest.approx(smap.radius(r["cell"], True) * F_I * (1 - MARGIN),
                                             rel=1e-12)
        assert r["qdot_norm_max"] <= r["v_bound"]
    assert pieces[0]["t_start"] == 0.0 and pieces[-1]["t_end"] == pytest.approx(res.duration)
    assert sum(1 for _ in pieces) < res.speed_map["n_pieces"]


def test_map_plan_is_faster_than_the_global_bound(robot, jp, cert, map_plan, global_plan):
    """The map's bound is at least the global r* f_i everywhere, larger where the cells are
    well conditioned: a shorter certified time, but not below the torque limits alone."""
    assert global_plan.v_max_from == "r* * f_i" and "speed_map" not in global_plan.to_dict()
    assert global_plan.v_max == pytest.approx(cert.restart["r"] * F_I * (1 - MARGIN),
                                              rel=1e-12)
    assert map_plan.v_max > global_plan.v_max
    assert map_plan.duration < 0.85 * global_plan.duration
    torque_only = plan(robot, jp, domain=(cert.domain.lower, cert.domain.upper))
    assert torque_only.v_max_from == "none"
    assert torque_only.duration < map_plan.duration


def test_box_bound_is_the_smallest_local_bound_on_the_box(smap):
    """The bound of a box is at most L at every point of it (brute force over a grid of
    points), and equals L at a point (a box of zero width)."""
    lim = SpeedLimit(smap, F_I, MARGIN)
    rng = np.random.default_rng(3)
    lo_a, hi_a = smap.domain.lower[:2], smap.domain.upper[:2]
    for _ in range(40):
        c = rng.uniform(lo_a + 0.02, hi_a - 0.02)
        w = rng.uniform(0.0, 0.02, 2)
        (b,), (k,) = lim.box_bounds((c - w)[None], (c + w)[None])
        g = np.stack(np.meshgrid(*[np.linspace(c[i] - w[i], c[i] + w[i], 15)
                                   for i in range(2)]), axis=-1).reshape(-1, 2)
        assert b <= np.min(lim.point_bounds(g))
        assert b == pytest.approx(smap.radius(k, True) * F_I * (1 - MARGIN), rel=1e-12)
        (p,), _ = lim.box_bounds(c[None], c[None])
        assert p == pytest.approx(smap.local_bound(c, restarts=True) * F_I * (1 - MARGIN),
                                  rel=1e-12)
    # a box leaving the actuated box of D' gets no speed
    (b,), (k,) = lim.box_bounds((lo_a - 0.01)[None], (lo_a + 0.01)[None])
    assert b == 0.0 and k == -1


def test_interval_boxes_hold_the_path(jp):
    s = path_grid(jp, 300)
    d = path_data(jp, s)
    low, up = interval_boxes(s, d.q, d.qs, d.qss)
    frac = np.linspace(0.0, 1.0, 41)
    ss = (s[:-1, None] + np.diff(s)[:, None] * frac).ravel()
    q = jp(ss).reshape(len(s) - 1, len(frac), -1)
    assert np.all(q >= low[:, None] - 1e-15) and np.all(q <= up[:, None] + 1e-15)


class _CellOnly(SpeedLimit):
    """The unsound rule: the bound of the cell that holds the middle of the box, with no
    growth by the neighbours' radii (what a planner reading the cell at the sample does)."""

    def box_bounds(self, lower, upper):
        mid = 0.5 * (np.asarray(lower) + np.asarray(upper))
        out, cells = [], []
        for x in mid:
            k = next(i for i, c in enumerate(self.speed_map.cells)
                     if np.all(x >= c.lower) and np.all(x <= c.upper))
            out.append(self.speed_map.radius(k, self.restarts) * self.factor)
            cells.append(k)
        return np.array(out), np.array(cells)


def test_bound_of_the_cell_at_the_sample_is_refused(robot, jp, cert, smap):
    """Timed at the cell's own bound (no crossing growth), the trajectory moves faster than
    L(q) f_i (1 - margin) where it nears a cell with a smaller radius; the sound check
    refuses it, and it accepts the timing of the crossing rule on the same path."""
    domain = (cert.domain.lower, cert.domain.upper)
    manifold = ManifoldBounds.from_certificate(cert)
    base = limits_from_robot(robot, torque=FREE)
    sound = dataclasses.replace(base, speed_limit=SpeedLimit(smap, F_I, MARGIN))
    wrong = dataclasses.replace(base, speed_limit=_CellOnly(smap, F_I, MARGIN))
    data = path_data(jp, path_grid(jp, 2000))
    bad = parameterize(robot, jp, data, wrong)
    ver, _ = verify(robot, jp, bad, sound, domain, manifold=manifold)
    assert [f.constraint for f in ver.failures] == ["qdot_norm"]
    fail = ver.failures[0]
    assert fail.value > fail.limit
    # the violation is real: an independent dense look at the trajectory finds it
    s, sd, _ = bad.at(np.linspace(0.0, bad.duration, 40001))
    vn = np.linalg.norm(jp(s, 1), axis=1) * sd
    rule = smap.local_bounds(jp(s), restarts=True) * F_I * (1 - MARGIN)
    assert np.max(vn - rule) > 0.0
    good = parameterize(robot, jp, data, sound)
    ok, _ = verify(robot, jp, good, sound, domain, manifold=manifold)
    assert ok.ok and good.duration > bad.duration


def test_plan_json_round_trip_with_the_map(map_plan):
    d = map_plan.to_dict()
    assert tuple(d)[:len(KEYS)] == KEYS and tuple(d)[len(KEYS):] == ("speed_map",)
    text = json.dumps(to_jsonable(d))
    back = PlanResult.from_dict(json.loads(text))
    assert back == map_plan and back.speed_map == json.loads(text)["speed_map"]
    assert json.dumps(to_jsonable(back.to_dict())) == text
    t, v = back.speed_limit_steps()
    assert len(t) == len(v) == len(d["speed_map"]["pieces"]) + 1 and np.all(np.diff(t) > 0)
    broken = json.loads(text)
    del broken["speed_map"]["pieces"][0]["cell"]
    with pytest.raises(CertificateError, match=r"speed_map\.pieces\[0\]\.cell' is missing"):
        PlanResult.from_dict(broken)
    broken = json.loads(text)
    broken["speed_map"]["m"] = "8"
    with pytest.raises(CertificateError, match=r"speed_map\.m' must be an int"):
        PlanResult.from_dict(broken)
    text_md = plan_section(back)
    assert "from the speed map" in text_md and "| cell |" in text_md


def test_plan_without_a_map_is_unchanged(global_plan):
    """No speed map: the keys, their order and the numbers of the circle plan of
    examples/tasks/rpdr_circle.toml as before the map (measured then)."""
    d = global_plan.to_dict()
    assert tuple(d) == KEYS and global_plan.speed_map is None
    assert d["duration"] == pytest.approx(0.7432793581230782, rel=1e-9)
    assert d["v_max"] == pytest.approx(2.8034429834536256, rel=1e-12)
    assert d["qdot_norm_max"] == pytest.approx(2.801928503988901, rel=1e-9)
    assert d["replans"] == [0] and d["verified"]
    back = PlanResult.from_dict(json.loads(json.dumps(to_jsonable(d))))
    assert back.speed_map is None and json.dumps(to_jsonable(back.to_dict())) == \
        json.dumps(to_jsonable(d))
    assert "speed map" not in plan_section(global_plan)
