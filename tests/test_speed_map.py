"""Certified speed maps (Lemma 5.2K, Theorem 5.2K of robocert/certifier/speed_map.py).

Independent references: the closed forms of section 4.2 in dynamics/rpdr.py (sigma of
eqs. 4.23-4.24, psi_q' of eq. 4.17) on dense grids of each cell, random pairs of points
for the Lipschitz constant c2, eqs. 5.16, 5.19, 5.24 recomputed by hand, the circle of
section 5.6 through the planner's inverse kinematics, and a one-dimensional motion that
integrates ||qdot|| = rule(q) / T_i across a face between two cells.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from robocert.certifier import speed_map as sm_mod
from robocert.certifier.domain import DomainCertificate, DomainSpec, certify_domain
from robocert.certifier.speed_map import SpeedCell, SpeedMap, certify_speed_map, grid_cells
from robocert.certifier.speed_map_result import box_distance
from robocert.dynamics import load_robot
from robocert.dynamics.rpdr import TABLE_4_1, rpdr_psi_jac, rpdr_sigma_analytic
from robocert.errors import CertificateError, TaskFileError
from robocert.fields import FieldReader
from robocert.pipeline import certify_domain as stage
from robocert.report.domain import report, speed_map_section
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
RPDR = ROOT / "examples" / "robots" / "rpdr.toml"
TASK = ROOT / "examples" / "tasks" / "rpdr_circle.toml"
MAP_TASK = ROOT / "examples" / "tasks" / "rpdr_circle_map.toml"
GRID = (3, 3)


@pytest.fixture(scope="module")
def robot():
    return load_robot(RPDR)


@pytest.fixture(scope="module")
def spec(robot) -> DomainSpec:
    return DomainSpec.from_task(load_task(TASK), robot)


@pytest.fixture(scope="module")
def cert(robot, spec) -> DomainCertificate:
    return certify_domain(robot, spec)


@pytest.fixture(scope="module")
def smap(robot, spec, cert) -> SpeedMap:
    return certify_speed_map(robot, spec, cells=list(GRID), cert=cert)


@pytest.fixture(scope="module")
def circle_path(robot):
    """The circle of section 5.6 (centre 10 in above the joint axes, as in
    rpdr_circle.toml) as a joint path, through the planner's inverse kinematics."""
    from robocert.planner.ik import ClosedChainIK
    from robocert.planner.paths import circle

    jp, _ = ClosedChainIK(robot).joint_path(circle((0.1524, 0.254), 0.0762,
                                                   start_angle=-math.pi / 2))
    return jp


def _manifold_in(lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """Closed-form points of phi = 0 with (q1, q2) on an n x n grid of [lo, hi] (both
    branches of eq. 4.23), passive angles moved by 2 pi into [lo, hi] where possible."""
    g1, g2 = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    q = np.stack([g1.ravel(), g2.ravel()], axis=1)
    out = []
    for mode in (1, -1):
        qf, ok = rpdr_sigma_analytic(q, mode, TABLE_4_1)
        for k in (2, 3):
            qf[:, k] += np.ceil((lo[k] - qf[:, k]) / (2 * np.pi)) * 2 * np.pi
        out.append(qf[ok & np.all((qf >= lo - 1e-12) & (qf <= hi + 1e-12), axis=1)])
    return np.concatenate(out)


def _inv_norm(qf: np.ndarray) -> np.ndarray:
    jac = np.stack([rpdr_psi_jac(x, TABLE_4_1) for x in qf])
    return 1.0 / np.linalg.svd(jac, compute_uv=False)[:, -1]


def _cell_box(spec: DomainSpec, cell: SpeedCell) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate([cell.lower, spec.lower[2:]]),
            np.concatenate([cell.upper, spec.upper[2:]]))


# ------------------------------------------------------------------ the constants
def test_cells_partition_the_actuated_box(smap, spec):
    assert len(smap.cells) == math.prod(GRID) and smap.proven
    lo, hi = spec.lower[:2], spec.upper[:2]
    assert np.allclose(np.min([c.lower for c in smap.cells], axis=0), lo)
    assert np.allclose(np.max([c.upper for c in smap.cells], axis=0), hi)
    area = sum(np.prod(c.upper - c.lower) for c in smap.cells)
    assert area == pytest.approx(np.prod(hi - lo), rel=1e-12)
    rng = np.random.default_rng(3)
    for q in rng.uniform(lo, hi, size=(200, 2)):
        assert sum(box_distance(q, c.lower, c.upper) == 0.0 for c in smap.cells) >= 1


def test_cell_c1_sound_against_dense_closed_form_sampling(smap, spec, cert):
    worst = 0.0
    for cell in smap.cells:
        lo, hi = _cell_box(spec, cell)
        pts = _manifold_in(lo, hi, 61)
        assert len(pts) > 100
        inv = _inv_norm(pts)
        assert inv.max() <= cell.c1, (cell.lower, inv.max(), cell.c1)
        assert cell.c1_attained <= cell.c1
        # the bound is tight to the gap of the proof (5 %) plus the grid spacing
        assert cell.c1 <= 1.08 * inv.max()
        worst = max(worst, inv.max())
    # the global c1 bounds every cell's sampled maximum and every cell's c1
    assert cert.c1.value >= max(c.c1 for c in smap.cells) >= worst
    assert max(c.c1 for c in smap.cells) == pytest.approx(cert.c1.value, rel=1e-12)
    # and the cells away from the corner of the global witness are much better
    assert min(c.c1 for c in smap.cells) < 0.75 * cert.c1.value


def test_cell_c2_is_a_lipschitz_constant_of_psi_over_the_grown_cell(smap, spec):
    rng = np.random.default_rng(11)
    for cell in smap.cells:
        box = cell.c2_box
        assert np.allclose(box.lower, _cell_box(spec, cell)[0] - cell.growth)
        # the ball of Lemma 5.2K (a) fits: r' <= r'_0 = growth - e
        assert cell.r_prime <= cell.growth - spec.e
        x = rng.uniform(box.lower, box.upper, size=(300, 4))
        y = x + rng.normal(scale=0.05, size=x.shape)
        y = np.clip(y, box.lower, box.upper)
        for a, b in zip(x, y, strict=True):
            d = np.linalg.norm(rpdr_psi_jac(a, TABLE_4_1) - rpdr_psi_jac(b, TABLE_4_1), 2)
            assert d <= cell.c2 * np.linalg.norm(a - b) + 1e-12
        assert cell.c2_attained <= cell.c2


def test_cell_radii_follow_eqs_516_519_524_and_restarts(smap, spec):
    z, e = spec.zeta1, spec.e
    for cell in smap.cells:
        c1, c2 = cell.c1, cell.c2
        assert cell.r_prime == pytest.approx(z / (c1 * c2), rel=1e-14)
        assert cell.r == pytest.approx(z * (1 - z) / (c1 ** 2 * c2), rel=1e-14)
        assert cell.m == max(1, math.ceil(math.log(e * (1 - z) / (c1 * cell.r)) / math.log(z)))
        c1s = c1 / (1 - c1 * c2 * e)
        rps = z / (c1s * c2)
        assert cell.restart["valid"]
        assert cell.restart["r"] == pytest.approx(((1 - z) * rps - (1 + z) * e) / c1s,
                                                  rel=1e-14)
        assert cell.restart["m"] == max(1, math.ceil(math.log(e / rps) / math.log(z)))


# ------------------------------------------------------------------- the rule
def test_local_bound_along_the_circle_beats_the_global_bound(smap, cert, circle_path):
    s = np.linspace(*circle_path.path_interval, 600)
    q = circle_path(s)
    for restarts, r_glob in ((False, cert.r), (True, cert.restart["r"])):
        lb = np.array([smap.local_bound(x, restarts) for x in q])
        assert np.array_equal(smap.local_bounds(q, restarts), lb)
        assert lb.min() > r_glob          # everywhere on the circle
        # the time to run the circle at the bound, against the global bound
        ratio = np.trapezoid(1.0 / lb, s) / np.trapezoid(np.full_like(s, 1.0 / r_glob), s)
        assert ratio < 0.75
    # q' accepted as well as q (its actuated part is read)
    assert smap.local_bound(np.concatenate([q[0], [2.0, -2.0]])) == smap.local_bound(q[0])
    # no speed outside D'
    assert smap.local_bound(cert.domain.upper[:2] + 0.01) == 0.0


def test_iteration_converges_along_the_circle_at_the_map_speed(robot, smap, spec,
                                                             circle_path):
    """Run the circle at ||qdot|| = L(q) / T_i with initiations every T_i: each period
    stays within R of every cell holding its start (Theorem 5.2K (i)) and m(K) steps of
    eq. 5.3 from the exact start reach Newton's sigma to within e (ii)."""
    from robocert.dynamics.sigma import fixed_matrix_iteration, newton

    s = np.linspace(*circle_path.path_interval, 20001)
    q = circle_path(s)
    lb = smap.local_bounds(q)
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    # time in units of T_i along the polyline, each piece at the smaller L of its ends
    tau = np.concatenate([[0.0], np.cumsum(seg / np.minimum(lb[:-1], lb[1:]))])
    times = np.arange(0.0, tau[-1], 1.0)
    assert len(times) > 100
    qj = np.column_stack([np.interp(times, tau, q[:, i]) for i in range(q.shape[1])])
    qf = newton(robot, qj[0], circle_path.full_guess(s[:1])[0][0]).q_full
    worst, used = 0.0, 0.0
    for a, b in zip(qj[:-1], qj[1:], strict=True):
        holding = [k for k, c in enumerate(smap.cells)
                   if box_distance(a, c.lower, c.upper) == 0.0]
        k = min(holding, key=smap.radius)
        assert np.linalg.norm(b - a) <= smap.radius(k) * (1 + 1e-12)
        used = max(used, float(np.linalg.norm(b - a) / smap.radius(k)))
        it = fixed_matrix_iteration(robot, b, qf, m=smap.iterations(k))
        exact = newton(robot, b, it.q_full).q_full
        worst = max(worst, float(np.linalg.norm(it.q_full - exact)))
        qf = exact
    assert worst <= spec.e
    assert used > 0.99                    # some periods use their cell's whole radius


def _face_pair(smap: SpeedMap) -> tuple[int, int, int]:
    """Two cells sharing a face along q1 with the largest ratio of radii: (small, big, axis)."""
    best = None
    for i, a in enumerate(smap.cells):
        for j, b in enumerate(smap.cells):
            if np.allclose(a.upper[0], b.lower[0]) and np.allclose(a.lower[1], b.lower[1]):
                ri, rj = smap.radius(i), smap.radius(j)
                small, big = (i, j) if ri < rj else (j, i)
                ratio = max(ri, rj) / min(ri, rj)
                if best is None or ratio > best[0]:
                    best = (ratio, small, big)
    assert best is not None and best[0] > 1.2
    return best[1], best[2], 0


def test_wrong_rule_across_a_face_is_caught(smap):
    small, big, axis = _face_pair(smap)
    cs, cb = smap.cells[small], smap.cells[big]
    r_s, r_b = smap.radius(small), smap.radius(big)
    sign = 1.0 if cb.lower[axis] >= cs.upper[axis] - 1e-12 else -1.0
    face = cs.upper[axis] if sign > 0 else cs.lower[axis]
    mid = 0.5 * (cs.lower + cs.upper)

    def point(offset: float) -> np.ndarray:
        x = mid.copy()
        x[axis] = face + sign * offset
        return x

    def wrong(x: np.ndarray) -> float:   # R of the (first) cell that contains x
        return smap.radius(next(k for k, c in enumerate(smap.cells)
                                if np.all(x >= c.lower) and np.all(x <= c.upper)))

    x = point(0.5 * r_s)                 # inside the big cell, r_s / 2 from the face
    assert wrong(x) == r_b > r_s
    assert smap.local_bound(x) == r_s and smap.bounding_cell(x) == small
    assert smap.local_bound(point(1.01 * r_s)) > r_s    # far enough: the big cell's own

    # one initiation period started just inside the small cell, moving across the face
    # at the largest speed each rule allows (T_i = 1, Euler steps)
    def travel(rule, steps: int = 4000) -> float:
        x = point(-1e-6 * r_s)
        start = x.copy()
        for _ in range(steps):
            x[axis] += sign * rule(x) / steps
        return float(np.linalg.norm(x - start))

    assert travel(wrong) > 1.2 * r_s     # leaves B_r(q_start) of the start cell
    assert travel(smap.local_bound) <= r_s * (1 + 1e-9)


# ------------------------------------------------------------- data and files
def test_round_trip_and_json(smap, cert):
    d = smap.to_dict()
    assert SpeedMap.from_dict(json.loads(json.dumps(d))) == smap
    full = dataclasses.replace(cert, speed_map=smap)
    data = json.loads(json.dumps(full.to_dict()))
    assert data["speed_map"] == d
    back = DomainCertificate.from_dict(data)
    assert back == full and back.speed_map == smap
    assert back.speed_map.local_bound([0.0, math.pi]) == smap.local_bound([0.0, math.pi])
    bad = json.loads(json.dumps(d))
    del bad["cells"][1]["c1"]
    with pytest.raises(CertificateError, match=r"speed_map\.cells\[1\]\.c1.*missing"):
        SpeedMap.from_dict(bad)
    bad = json.loads(json.dumps(d))
    bad["global"]["m"] = "7"
    with pytest.raises(CertificateError, match=r"speed_map\.global\.m.*expected int"):
        SpeedMap.from_dict(bad)


def test_certificate_without_cells_is_unchanged(robot, spec, cert):
    assert spec.cells is None and "speed_map" not in cert.to_dict()
    with_cells = dataclasses.replace(spec, cells=GRID)
    other = certify_domain(robot, with_cells).to_dict()
    mine = cert.to_dict()
    for d in (other, mine):
        d.pop("time_s"), d.pop("timings")
    assert json.dumps(other, sort_keys=True) == json.dumps(mine, sort_keys=True)
    assert DomainCertificate.from_dict(cert.to_dict()).speed_map is None


def test_stage_writes_the_map_only_when_asked(robot, smap, tmp_path, monkeypatch):
    calls = []

    def fake(robot_, spec_, cert=None, **kw):
        calls.append((spec_.cells, kw.get("workers")))
        return smap

    monkeypatch.setattr(stage, "certify_speed_map", fake)
    task = load_task(MAP_TASK)
    data = stage.run(robot, task, tmp_path)
    assert calls == [((4, 4), 1)] and data["speed_map"] == smap.to_dict()
    (tmp_path / "w2").mkdir()
    stage.run(robot, load_task(MAP_TASK, ["domain.workers=2"]), tmp_path / "w2")
    assert calls[-1] == ((4, 4), 2)
    written = json.loads((tmp_path / "certificate.json").read_text())
    assert DomainCertificate.from_dict(written).speed_map == smap
    text = (tmp_path / "report.md").read_text()
    assert "Certified speed map" in text and text.count("\n| ") >= len(smap.cells) + 1
    assert (tmp_path / "domain_manifold.png").stat().st_size > 10_000


def test_report_section_lists_every_cell(cert, smap):
    full = dataclasses.replace(cert, speed_map=smap)
    text = speed_map_section(full)
    assert speed_map_section(cert) == "" and "Certified speed map" not in report(cert, "t")
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(rows) == len(smap.cells)
    assert f"{smap.cells[0].c1:.5g}" in rows[0]
    assert "Certified speed map" in report(full, "t")


def test_cells_key_validation(robot):
    base = {"lower": [-30.0, 150.0, 95.0, -151.0], "upper": [30.0, 210.0, 151.0, -95.0],
            "e": 5e-4, "qdot_max": 6.0}

    def read(cells):
        table = dict(base, cells=cells)
        return DomainSpec.from_reader(FieldReader("t.toml", "[domain]", table, TaskFileError),
                                      robot)

    assert read([2, 3]).cells == (2, 3) and read("adaptive").cells == "adaptive"
    assert DomainSpec.from_reader(FieldReader("t.toml", "[domain]", base, TaskFileError),
                                  robot).cells is None
    with pytest.raises(TaskFileError, match="cells.*expected 2 entries"):
        read([4])
    with pytest.raises(TaskFileError, match="cells.*positive integers"):
        read([0, 2])
    with pytest.raises(TaskFileError, match="cells.*list of integers or 'adaptive'"):
        read("fine")
    with pytest.raises(TaskFileError, match="cells.*at most 400"):
        read([30, 30])
    with pytest.raises(TaskFileError, match="cells.*positive integers"):
        DomainSpec(np.zeros(4), np.ones(4), e=1e-3, Ti=1e-3, cells=(2, True))


def test_adaptive_splits_where_c1_is_largest(robot, spec, cert, monkeypatch):
    corner = np.array([spec.lower[0], spec.upper[1]])

    def fake(robot_, spec_, cert_, lo, hi, gap, grad=None):
        c1 = 10.0 - box_distance(corner, lo, hi)
        return SpeedCell(lo, hi, c1, c1, 1.0, 1.0, cert_.c2_box, 0.1, 0.1, 1e-3, 8,
                         {"valid": False}, True, "fake")

    monkeypatch.setattr(sm_mod, "certify_cell", fake)
    amap = certify_speed_map(robot, spec, cells="adaptive", cert=cert, budget=7)
    assert len(amap.cells) == 7 and amap.cells_spec == "adaptive"
    area = sum(np.prod(c.upper - c.lower) for c in amap.cells)
    assert area == pytest.approx(np.prod(spec.upper[:2] - spec.lower[:2]), rel=1e-12)
    at_corner = [c for c in amap.cells if box_distance(corner, c.lower, c.upper) == 0.0]
    assert len(at_corner) == 1
    # three splits of the corner cell: an eighth of each side... of its quadrant
    width = (spec.upper[:2] - spec.lower[:2])
    assert np.prod(at_corner[0].upper - at_corner[0].lower) == pytest.approx(
        np.prod(width) / 4 / 8, rel=1e-12)
    assert len(grid_cells(spec.lower[:2], spec.upper[:2], (2, 5))) == 10


def _without_time(m: SpeedMap) -> str:
    d = m.to_dict()
    d.pop("time_s")
    return json.dumps(d, sort_keys=True)


def test_workers_give_the_same_map(robot, spec, cert, smap):
    """Cells certified in two worker processes: the same map as in process, value for
    value (to_dict; floats compared exactly through their JSON text), cells in grid
    order; only the wall time differs."""
    t0 = time.perf_counter()
    par = certify_speed_map(robot, spec, cells=list(GRID), cert=cert, workers=2)
    wall = time.perf_counter() - t0
    print(f"\n{GRID[0]}x{GRID[1]} speed map: workers=1 {smap.time_s:.2f} s, "
          f"workers=2 {wall:.2f} s")
    assert par.to_dict() == {**smap.to_dict(), "time_s": par.time_s}
    assert _without_time(par) == _without_time(smap)
    assert [tuple(c.lower) for c in par.cells] == [
        tuple(lo) for lo, _ in grid_cells(spec.lower[:2], spec.upper[:2], GRID)]


def test_workers_key_validation(robot, spec, cert):
    base = {"lower": [-30.0, 150.0, 95.0, -151.0], "upper": [30.0, 210.0, 151.0, -95.0],
            "e": 5e-4, "qdot_max": 6.0, "cells": [2, 2]}

    def read(**kw):
        table = dict(base, **kw)
        return DomainSpec.from_reader(FieldReader("t.toml", "[domain]", table, TaskFileError),
                                      robot)

    assert read().workers == 1 and read(workers=2).workers == 2
    with pytest.raises(TaskFileError, match="workers.*must be >= 1"):
        read(workers=0)
    with pytest.raises(TaskFileError, match="workers.*expected an integer"):
        read(workers=True)
    with pytest.raises(TaskFileError, match="workers.*positive integer"):
        DomainSpec(np.zeros(4), np.ones(4), e=1e-3, Ti=1e-3, workers=0)
    with pytest.raises(TaskFileError, match="workers.*positive integer"):
        certify_speed_map(robot, spec, cells=[1, 1], cert=cert, workers=1.5)
