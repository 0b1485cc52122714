"""Certified speed maps (Lemma 5.2K, Theorem 5.2K of robocert/certifier/speed_map.py).

Independent references: the closed forms of section 4.2 in dynamics/rpdr.py (sigma of
eqs. 4.23-4.24, psi_q' of eq. 4.17) on dense grids of each cell, random pairs of points
for the Lipschitz constant c2, eqs. 5.16, 5.19, 5.24 recomputed by hand, the circle of
section 5.6 through the planner's inverse kinematics, and a one-dimensional motion that
integrates ||qdot|| = rule(q) / T_i across a face between two cells. The soundness
tests run on a fixed 3 x 3 grid and on an adaptive map refined for the circle (cells of
different sizes side by side; a small budget and a loose gap keep it quick).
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
from robocert.certifier.speed_map import (
    SpeedCell,
    SpeedMap,
    certify_speed_map,
    grid_cells,
    split_cell,
)
from robocert.certifier.speed_map_result import box_distance
from robocert.dynamics import load_robot
from robocert.dynamics.rpdr import TABLE_4_1, rpdr_psi_jac, rpdr_sigma_analytic
from robocert.errors import CertificateError, TaskFileError
from robocert.fields import FieldReader
from robocert.pipeline import certify_domain as stage
from robocert.planner.speed_map_refine import PathRefinement, limit_radii
from robocert.report.domain import report, speed_map_section
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
RPDR = ROOT / "examples" / "robots" / "rpdr.toml"
TASK = ROOT / "examples" / "tasks" / "rpdr_circle.toml"
MAP_TASK = ROOT / "examples" / "tasks" / "rpdr_circle_map.toml"
GRID = (3, 3)
F_I, MARGIN = 1000.0, 0.05     # Hz and the speed margin of the circle tasks
ADAPTIVE_GAP = 0.2             # relative gap of the adaptive test map's proofs of c1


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
def amap(robot, spec, cert, circle_path) -> SpeedMap:
    """An adaptive map refined for the circle: the 2 x 2 grid and one cut (6 proofs)."""
    refine = PathRefinement(robot, circle_path, F_I, MARGIN, gridpoints=300)
    return certify_speed_map(robot, spec, cells="adaptive", cert=cert, refine=refine,
                             budget=6, rel_gap=ADAPTIVE_GAP)


@pytest.fixture(scope="module", params=["grid", "adaptive"])
def any_map(request, smap, amap) -> SpeedMap:
    """The grid map, then the adaptive one."""
    return smap if request.param == "grid" else amap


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
    """K x P, P the passive range of D'."""
    return (np.concatenate([cell.lower, spec.lower[2:]]),
            np.concatenate([cell.upper, spec.upper[2:]]))


# ------------------------------------------------------------------ the constants
def test_cells_partition_the_actuated_box(any_map, spec):
    smap = any_map
    if smap.cells_spec == "adaptive":   # the first 2 x 2 cells and two halves per cut
        cuts = sum(r["cut"] for r in smap.refinement["rounds"])
        assert len(smap.cells) == 4 + cuts and cuts >= 1
        assert all(c.proven or c.status.startswith("not certified") for c in smap.cells)
    else:
        assert len(smap.cells) == math.prod(GRID) and smap.proven
    lo, hi = spec.lower[:2], spec.upper[:2]
    assert np.allclose(np.min([c.lower for c in smap.cells], axis=0), lo)
    assert np.allclose(np.max([c.upper for c in smap.cells], axis=0), hi)
    area = sum(np.prod(c.upper - c.lower) for c in smap.cells)
    assert area == pytest.approx(np.prod(hi - lo), rel=1e-12)
    rng = np.random.default_rng(3)
    for q in rng.uniform(lo, hi, size=(200, 2)):
        assert sum(box_distance(q, c.lower, c.upper) == 0.0 for c in smap.cells) >= 1


def test_adaptive_map_has_cells_of_two_sizes_and_its_record(amap):
    sizes = {round(float(np.prod(c.upper - c.lower)), 12) for c in amap.cells}
    assert len(sizes) >= 2                         # cells of different sizes side by side
    ref = amap.refinement
    assert amap.cells_spec == "adaptive" and ref["proofs"] == ref["budget"] == 6
    assert sum(r["certified"] for r in ref["rounds"]) == 6
    assert "budget of 6 cell proofs is spent" in ref["stopped"]
    first, last = ref["rounds"][0], ref["rounds"][-1]
    assert first["t_torque_s"] <= first["t_limit_s"] <= last["t_map_s"] < first["t_map_s"]
    # before any proof the global bound alone: the circle's 0.7433 s (1000 grid points;
    # the 300 points here give slightly wider boxes of states, so a little slower)
    assert 0.7433 < first["t_map_s"] < 0.76


def test_cell_c1_and_passive_range_sound_against_dense_closed_form_sampling(any_map, spec,
                                                                          cert):
    smap, worst = any_map, 0.0
    cells = [c for c in smap.cells if c.proven]    # own or inherited constants
    narrower = 0
    for cell in cells:
        lo, hi = _cell_box(spec, cell)
        pts = _manifold_in(lo, hi, 61)
        assert len(pts) > 100
        # P_K holds the passive part of every manifold point over K (K x P)
        p_lo, p_hi = cell.passive.lower, cell.passive.upper
        assert np.all(pts[:, 2:] >= p_lo) and np.all(pts[:, 2:] <= p_hi)
        assert np.all(p_lo >= spec.lower[2:]) and np.all(p_hi <= spec.upper[2:])
        narrower += bool(np.prod(p_hi - p_lo) < 0.5 * np.prod(spec.upper[2:] - spec.lower[2:]))
        inv = _inv_norm(pts)
        assert inv.max() <= cell.c1, (cell.lower, inv.max(), cell.c1)
        assert cell.c1_attained <= cell.c1
        # a cell's own bound is tight to the gap of the proof plus the grid spacing
        if not cell.inherited:
            assert cell.c1 <= (1.0 + smap.rel_gap) * 1.03 * inv.max()
        worst = max(worst, inv.max())
    assert narrower == len(cells)    # P_K hugs the manifold: under half of P
    # the global c1 bounds every cell's sampled maximum and every cell's c1
    assert cert.c1.value >= max(c.c1 for c in cells) >= worst
    # and the cells away from the corner of the global witness are much better
    assert min(c.c1 for c in cells) < 0.85 * cert.c1.value
    if smap.cells_spec != "adaptive":
        assert max(c.c1 for c in cells) == pytest.approx(cert.c1.value, rel=1e-12)


def test_cell_c2_is_a_lipschitz_constant_of_psi_over_the_grown_cell(any_map, spec):
    smap = any_map
    rng = np.random.default_rng(11)
    for cell in (c for c in smap.cells if c.proven):
        box = cell.c2_box
        k_lo = np.concatenate([cell.lower, cell.passive.lower]) - cell.growth
        k_hi = np.concatenate([cell.upper, cell.passive.upper]) + cell.growth
        if cell.inherited:      # the box of the cell it came from holds K x P_K grown
            assert np.all(box.lower <= k_lo) and np.all(box.upper >= k_hi)
        else:
            assert np.allclose(box.lower, k_lo, rtol=0, atol=1e-15)
            assert np.allclose(box.upper, k_hi, rtol=0, atol=1e-15)
        # the ball of Lemma 5.2K (a) fits: r' <= r'_0 = growth - e
        assert cell.r_prime <= cell.growth - spec.e
        x = rng.uniform(box.lower, box.upper, size=(300, 4))
        y = x + rng.normal(scale=0.05, size=x.shape)
        y = np.clip(y, box.lower, box.upper)
        for a, b in zip(x, y, strict=True):
            d = np.linalg.norm(rpdr_psi_jac(a, TABLE_4_1) - rpdr_psi_jac(b, TABLE_4_1), 2)
            assert d <= cell.c2 * np.linalg.norm(a - b) + 1e-12
        assert cell.c2_attained <= cell.c2


def test_cell_radii_follow_eqs_516_519_524_and_restarts(any_map, spec):
    z, e = spec.zeta1, spec.e
    for cell in (c for c in any_map.cells if c.proven):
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


def test_iteration_converges_along_the_circle_at_the_map_speed(robot, any_map, spec,
                                                             circle_path):
    """Run the circle at ||qdot|| = L(q) / T_i with initiations every T_i: each period
    stays within R of every cell holding its start (Theorem 5.2K (i)) and m(K) steps of
    eq. 5.3 from the exact start reach Newton's sigma to within e (ii)."""
    from robocert.dynamics.sigma import fixed_matrix_iteration, newton

    smap = any_map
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


def _face_pair(smap: SpeedMap) -> tuple[int, int, int, np.ndarray]:
    """Two cells sharing (part of) a face, of any sizes, with the largest ratio of radii:
    (small, big, axis, the middle of the shared part of the face)."""
    best = None
    for i, a in enumerate(smap.cells):
        for j, b in enumerate(smap.cells):
            for axis in (0, 1):
                other = 1 - axis
                lo = max(a.lower[other], b.lower[other])
                hi = min(a.upper[other], b.upper[other])
                if a.upper[axis] != b.lower[axis] or not hi > lo:
                    continue
                ri, rj = smap.radius(i), smap.radius(j)
                small, big = (i, j) if ri < rj else (j, i)
                mid = np.empty(2)
                mid[axis], mid[other] = a.upper[axis], 0.5 * (lo + hi)
                if best is None or max(ri, rj) / min(ri, rj) > best[0]:
                    best = (max(ri, rj) / min(ri, rj), small, big, axis, mid)
    assert best is not None and best[0] > 1.15
    return best[1], best[2], best[3], best[4]


def test_wrong_rule_across_a_face_is_caught(any_map):
    smap = any_map
    small, big, axis, mid = _face_pair(smap)
    cs, cb = smap.cells[small], smap.cells[big]
    r_s, r_b = smap.radius(small), smap.radius(big)
    sign = 1.0 if cb.lower[axis] >= cs.upper[axis] else -1.0
    face = cs.upper[axis] if sign > 0 else cs.lower[axis]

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

    assert travel(wrong) > 1.1 * r_s     # leaves B_r(q_start) of the start cell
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
        calls.append((spec_.cells, kw.get("workers"), kw.get("refine")))
        return smap

    monkeypatch.setattr(stage, "certify_speed_map", fake)
    task = load_task(MAP_TASK)
    data = stage.run(robot, task, tmp_path)
    assert data["speed_map"] == smap.to_dict()
    (cells, workers, refine), = calls
    assert (cells, workers) == ("adaptive", 2) and isinstance(refine, PathRefinement)
    # refined for the task's circle at its f_i and speed margin
    assert (refine.f_i, refine.speed_margin, len(refine.legs)) == (F_I, MARGIN, 1)
    (tmp_path / "w1").mkdir()
    stage.run(robot, load_task(MAP_TASK, ["domain.workers=1", "domain.cells=[4,4]"]),
              tmp_path / "w1")
    assert calls[-1] == ((4, 4), 1, None)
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
    amap = certify_speed_map(robot, spec, cells="adaptive", cert=cert, budget=10)
    # one proof per round: the 4 cells of the first grid, then the cell with the largest
    # c1 is cut and its halves, which inherit c1 = 10 until certified, are certified in
    # turn; the half at the corner keeps c1 = 10 and is cut again
    ref = amap.refinement
    assert amap.cells_spec == "adaptive" and len(amap.cells) == 8
    assert ref["proofs"] == 10 and "budget of 10" in ref["stopped"]
    assert ref["rule"].startswith("The refiner without a path")
    assert [r["certified"] for r in ref["rounds"]] == [1] * 10 + [0]
    assert sum(r["cut"] for r in ref["rounds"]) == 4
    area = sum(np.prod(c.upper - c.lower) for c in amap.cells)
    assert area == pytest.approx(np.prod(spec.upper[:2] - spec.lower[:2]), rel=1e-12)
    at_corner = [c for c in amap.cells if box_distance(corner, c.lower, c.upper) == 0.0]
    assert len(at_corner) == 1 and not at_corner[0].inherited
    # four cuts of the corner cell: a quarter of each side of its quadrant
    width = (spec.upper[:2] - spec.lower[:2])
    assert np.prod(at_corner[0].upper - at_corner[0].lower) == pytest.approx(
        np.prod(width) / 4 / 16, rel=1e-12)
    # the halves not yet certified carry the c1 of the cell they came from
    assert {c.c1 for c in amap.cells if c.inherited} == {10.0}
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


# ------------------------------------------------------------ adaptive refinement
def _fake_cells(corner: np.ndarray):
    """A stand-in for certify_cell: r*(K) = 3 mrad + 5 mrad per rad of distance from
    ``corner`` to K (small cells away from the corner get more), restarts valid."""
    def fake(robot_, spec_, cert_, lo, hi, gap, grad=None):
        r = 0.003 + 0.005 * box_distance(corner, lo, hi)
        return SpeedCell(lo, hi, 5.0, 5.0, 1.0, 1.0, cert_.c2_box, 0.1, 0.1, r, 8,
                         {"valid": True, "r": r, "m": 8}, True, "fake")
    return fake


def test_refiner_names_only_cells_the_path_reaches(robot, spec, cert, circle_path,
                                                  monkeypatch):
    """Every cell the path refiner names is within R(K) of the circle (checked on 5001
    points of the path, with the slack of a grid interval), and the time with the map
    drops round by round."""
    monkeypatch.setattr(sm_mod, "certify_cell", _fake_cells(
        np.array([spec.lower[0], spec.upper[1]])))
    refine = PathRefinement(robot, circle_path, F_I, MARGIN, gridpoints=300)
    steps = []

    def recording(m):
        steps.append((m, refine(m)))
        return steps[-1][1]

    amap = certify_speed_map(robot, spec, cells="adaptive", cert=cert, refine=recording,
                             budget=20, rule="recorded")
    assert amap.refinement["rule"] == "recorded" and len(steps) >= 4
    q = circle_path(np.linspace(*circle_path.path_interval, 5001))
    slack = float(np.max(np.linalg.norm(np.diff(q, axis=0), axis=1))) * 5001 / 300
    for m, step in steps:
        for k in step.cells:
            cell = m.cells[k]
            dist = min(box_distance(x, cell.lower, cell.upper) for x in q)
            assert dist <= m.radius(k, True) + slack
    assert amap.refinement["proofs"] == 20 and "budget" in amap.refinement["stopped"]
    # some halves were never named, so never certified: they keep their parent's radius
    assert any(c.inherited for c in amap.cells)
    times = [r["t_map_s"] for r in amap.refinement["rounds"]]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(times, times[1:], strict=False))
    assert times[-1] < 0.9 * times[0]


def test_adaptive_map_is_deterministic(robot, spec, cert, circle_path, monkeypatch):
    monkeypatch.setattr(sm_mod, "certify_cell", _fake_cells(
        np.array([spec.lower[0], spec.upper[1]])))

    def build() -> SpeedMap:
        refine = PathRefinement(robot, circle_path, F_I, MARGIN, gridpoints=200)
        return certify_speed_map(robot, spec, cells="adaptive", cert=cert, refine=refine,
                                 budget=12)

    one, two = build(), build()
    assert _without_time(one) == _without_time(two)
    assert len(one.cells) == 10 and one.refinement["proofs"] == 12


def test_refiner_times_and_stops(robot, circle_path, smap, cert):
    """T_torque <= T_lim <= T_map, T_map the planner's verified minimum time with the
    map (no re-plan on the circle), and no cut once within the tolerance."""
    from robocert.planner import plan

    refine = PathRefinement(robot, circle_path, F_I, MARGIN)
    step = refine(smap)
    nums = step.numbers
    assert nums["t_torque_s"] <= nums["t_limit_s"] <= nums["t_map_s"]
    planned = plan(robot, circle_path, certificate=dataclasses.replace(cert, speed_map=smap),
                   f_i=F_I, speed_margin=MARGIN)
    assert planned.replans == [0]
    assert nums["t_map_s"] == pytest.approx(planned.duration, rel=1e-12)
    assert step.cells and all(0 <= k < len(smap.cells) for k in step.cells)
    loose = PathRefinement(robot, circle_path, F_I, MARGIN, tol=1.0)(smap)
    assert loose.cells == () and "within 1 of T_lim" in loose.reason


def test_no_cell_beats_the_limit_radius(robot, any_map, circle_path):
    """rho(q) (what no refinement can beat) is at least R(K) of every cell holding q, on
    300 points of the circle."""
    s = np.linspace(*circle_path.path_interval, 300)
    qf = circle_path.full_guess(s)[0]
    rho = limit_radii(robot, any_map, qf, restarts=True)
    for x, r in zip(qf, rho, strict=True):
        for k, c in enumerate(any_map.cells):
            if box_distance(x[:2], c.lower, c.upper) == 0.0:
                assert any_map.radius(k, True) <= r


def test_split_cell_and_budget(robot, spec, cert):
    lo, hi = np.array([0.1, 0.2]), np.array([0.5, 0.3])
    (a_lo, a_hi), (b_lo, b_hi) = split_cell(lo, hi, np.array([1.0, 0.1]))
    assert a_hi[1] == b_lo[1] == 0.25 and a_hi[0] == hi[0] and b_lo[0] == lo[0]
    with pytest.raises(TaskFileError, match="budget of at least 1 cell proof, got 0"):
        certify_speed_map(robot, spec, cells="adaptive", cert=cert, budget=0)
