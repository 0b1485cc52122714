"""c1 and c2 of the domain certificate from a cover of the actuated coordinates.

The spatial Delta robot has n' = 9 coordinates, n = 3 actuated: a tensor grid over q' is
out of reach, a grid over q is cheap.  The proven bounds of robocert.certifier.actuated_cover
and robocert.certifier.actuated_b are checked against dense sampling through the closed-form
sigma of robocert.dynamics.delta (independent of the interval code), and on the RPDR against
the c1 of the existing certificate (tests/test_domain.py: 8.0787 attained, 8.0850 proven).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

import robocert.certifier.manifold as manifold
import robocert.certifier.proven as proven
from robocert.certifier.actuated_b import gradient_norms, prove_b_actuated
from robocert.certifier.actuated_cover import cover_branch, prove_c1_actuated, sample_branch
from robocert.certifier.actuated_domain import (
    BRANCH_ONLY,
    actuated_b_matrix,
    actuated_c1,
    branch_manifold_sample,
)
from robocert.certifier.branch_exclusion import PROVEN, SECOND_BRANCH
from robocert.certifier.branch_inverse import PsiEnclosure
from robocert.certifier.domain import DomainSpec, certify_domain
from robocert.certifier.manifold import inverse_norms
from robocert.dynamics import load_robot

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
#: A box of the shoulders well inside the workspace, away from singularities (deg).
BOX_DEG = (25.0, 35.0)


@pytest.fixture(scope="module")
def delta():
    return load_robot(ROBOTS / "delta.toml")


@pytest.fixture(scope="module")
def delta_c1(delta):
    lo, hi = np.radians([BOX_DEG[0]] * 3), np.radians([BOX_DEG[1]] * 3)
    t0 = time.perf_counter()
    res = prove_c1_actuated(delta, lo, hi, rel_gap=0.02, cell_width=np.radians(2.0),
                            max_time_s=90.0)
    return res, time.perf_counter() - t0


def _dense_closed_form(robot, n_grid: int, n_random: int, seed: int = 0,
                       box_deg: tuple[float, float] = BOX_DEG) -> np.ndarray:
    lo, hi = np.radians([box_deg[0]] * 3), np.radians([box_deg[1]] * 3)
    axes = [np.linspace(lo[k], hi[k], n_grid) for k in range(3)]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    rand = np.random.default_rng(seed).uniform(lo, hi, (n_random, 3))
    qs = np.vstack([grid, rand])
    return np.array([robot.sigma(q, method="analytic").q_full for q in qs])


def test_delta_c1_is_proven_and_bounds_dense_sampling(delta, delta_c1) -> None:
    res, elapsed = delta_c1
    assert res.proven and res.status == "converged"
    assert res.cover.n_failed == 0
    assert res.attained <= res.upper <= res.attained * 1.02
    assert res.gap == pytest.approx((res.upper - res.attained) / res.attained)
    pts = _dense_closed_form(delta, 9, 400)
    vals = inverse_norms(delta, pts)
    assert np.all(np.isfinite(vals))
    assert vals.max() <= res.upper
    # the witness is a point of the manifold on the branch, and the best sample is reached
    assert np.linalg.norm(delta.phi(res.witness)) < 1e-9
    assert res.attained >= vals.max() - 1e-9
    print(f"Delta c1 on shoulders in {BOX_DEG} deg: attained {res.attained:.5f}, proven "
          f"{res.upper:.5f}, gap {100 * res.gap:.2f} %, {res.boxes_processed} cells, "
          f"{elapsed:.1f} s")


def test_delta_branch_samples_match_the_closed_form(delta) -> None:
    lo, hi = np.radians([BOX_DEG[0]] * 3), np.radians([BOX_DEG[1]] * 3)
    s = sample_branch(delta, lo, hi, n_grid=5)
    assert s.n_failed == 0 and len(s.q_full) == 125
    ref = np.array([delta.sigma(q[:3], method="analytic").q_full for q in s.q_full])
    assert np.allclose(s.q_full, ref, atol=1e-9)


def test_delta_c2_is_proven_and_bounds_dense_sampling(delta) -> None:
    lo, hi = np.radians([BOX_DEG[0]] * 3), np.radians([BOX_DEG[1]] * 3)
    s = sample_branch(delta, lo, hi, n_grid=7)
    t0 = time.perf_counter()
    cover, _ = cover_branch(delta, lo, hi, np.radians(2.0))
    b = prove_b_actuated(delta, cover, s.q_full, grow=0.0, rel_gap=0.02, max_time_s=40.0)
    elapsed = time.perf_counter() - t0
    assert b.proven
    assert np.all(b.attained <= b.upper)
    assert b.c2_attained <= b.c2_upper <= b.c2_attained * 1.05
    dense = gradient_norms(PsiEnclosure(delta), _dense_closed_form(delta, 7, 300, seed=1))
    assert np.all(dense <= b.upper[None])
    assert np.linalg.norm(dense.max(axis=0), 2) <= b.c2_upper
    # grown cells (the balls of Lemma 5.2) can only raise the bounds
    g = prove_b_actuated(delta, cover, s.q_full, grow=0.01, rel_gap=0.05, max_time_s=5.0)
    assert g.proven and g.c2_upper >= b.c2_attained and np.all(g.upper >= b.attained)
    # ... and hold at sampled points within 0.01 rad of the manifold (2-norm balls), where
    # the ascent of attained_near reaches higher than the manifold itself
    pts = _dense_closed_form(delta, 5, 200, seed=2)
    rng = np.random.default_rng(4)
    v = rng.normal(size=pts.shape)
    v *= 0.01 * rng.uniform(0.5, 1.0, (len(v), 1)) ** (1 / 9) / np.linalg.norm(v, axis=1)[:, None]
    near = gradient_norms(PsiEnclosure(delta), pts + v)
    assert np.all(near <= g.upper[None])
    assert np.all(g.attained <= g.upper) and g.c2_attained > b.c2_attained
    print(f"Delta c2 on shoulders in {BOX_DEG} deg: attained {b.c2_attained:.5f}, proven "
          f"{b.c2_upper:.5f}, gap {100 * b.gap:.2f} %, {elapsed:.1f} s; grown by 0.01 rad: "
          f"{g.c2_upper:.5f}")


def test_the_full_coordinate_grid_is_not_used(delta, monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("the tensor grid over q' / the q'-box branch and bound was used")

    monkeypatch.setattr(manifold, "sample_manifold", refuse)
    monkeypatch.setattr(proven, "prove_c1", refuse)
    monkeypatch.setattr(proven, "prove_b", refuse)
    lo, hi = np.radians([29.0] * 3), np.radians([31.0] * 3)
    res = prove_c1_actuated(delta, lo, hi, rel_gap=0.05, cell_width=np.radians(2.0))
    assert res.proven
    b = prove_b_actuated(delta, res.cover, sample_branch(delta, lo, hi, 3).q_full,
                         rel_gap=0.05)
    assert b.proven


def test_rpdr_c1_agrees_with_the_existing_certificate() -> None:
    robot = load_robot(ROBOTS / "rpdr.toml")
    # the box D' of examples/tasks/rpdr_circle.toml (deg)
    lo = np.radians([-30.0, 150.0, 95.0, -151.0])
    hi = np.radians([30.0, 210.0, 151.0, -95.0])
    res = prove_c1_actuated(robot, lo[:2], hi[:2], rel_gap=0.002, cell_width=np.radians(3.0),
                            passive_lower=lo[2:], passive_upper=hi[2:])
    assert res.proven and res.status == "converged"
    # the existing certificate (prove_c1 over D'): 8.0787 attained at q = (-30, 210) deg,
    # 8.0850 proven at a gap of 0.2 %
    assert res.attained == pytest.approx(8.0787, abs=1e-4)
    assert np.allclose(np.degrees(res.witness[:2]), [-30.0, 210.0], atol=1e-6)
    assert res.attained <= 8.0850 and res.upper >= 8.0787
    assert res.upper <= res.attained * 1.002
    # every sampled point of the branch inside D' is bounded
    s = sample_branch(robot, lo[:2], hi[:2], n_grid=61)
    inside = np.all((s.q_full[:, 2:] >= lo[2:]) & (s.q_full[:, 2:] <= hi[2:]), axis=1)
    assert s.inv_norm[inside].max() <= res.upper


@pytest.mark.slow
def test_delta_c1_on_a_20_degree_box() -> None:
    robot = load_robot(ROBOTS / "delta.toml")
    lo, hi = np.radians([20.0] * 3), np.radians([40.0] * 3)
    res = prove_c1_actuated(robot, lo, hi, rel_gap=0.02, cell_width=np.radians(2.0),
                            max_time_s=400.0)
    assert res.proven and res.attained <= res.upper
    s = sample_branch(robot, lo, hi, n_grid=21)
    assert s.inv_norm.max() <= res.upper
    assert res.attained >= s.inv_norm.max() - 1e-9
    assert res.gap <= 0.02


def test_domain_bound_of_the_rpdr_box_and_other_branches() -> None:
    robot = load_robot(ROBOTS / "rpdr.toml")
    lo = np.radians([-30.0, 150.0, 95.0, -151.0])
    hi = np.radians([30.0, 210.0, 151.0, -95.0])
    bound, proof = actuated_c1(robot, lo, hi, rel_gap=0.002)
    assert proof.exclusion.status == PROVEN and proof.single_branch
    assert bound.proven and bound.upper == bound.value == proof.c1.upper
    assert bound.attained == pytest.approx(8.0787, abs=1e-4)
    assert "no other solution branch in D' (proven)" in bound.status
    # D' with the whole passive circle holds the other working modes: refused, not proven
    wide_lo = np.concatenate([lo[:2], np.radians([-180.0, -180.0])])
    wide_hi = np.concatenate([hi[:2], np.radians([180.0, 180.0])])
    wide, wproof = actuated_c1(robot, wide_lo, wide_hi, rel_gap=0.01)
    assert wproof.exclusion.status == SECOND_BRANCH
    assert not wide.proven and wide.upper is None and BRANCH_ONLY in wide.status
    wit = wproof.exclusion.witness
    assert np.linalg.norm(robot.phi(wit)) < 1e-10
    on_branch = robot.sigma(wit[:2]).q_full
    assert np.max(np.abs(np.angle(np.exp(1j * (wit[2:] - on_branch[2:]))))) > 0.1
    b_up, b_att, b_proven, status, _ = actuated_b_matrix(robot, proof, lo, hi, grow=0.0,
                                                         rel_gap=0.01)
    assert b_proven and np.all(b_att <= b_up) and "cells of the actuated cover" in status
    *_, w_proven, w_status, _ = actuated_b_matrix(robot, wproof, wide_lo, wide_hi, grow=0.0,
                                                  rel_gap=0.05)
    assert not w_proven and "second solution" in w_status


def test_branch_manifold_sample_of_the_delta_pick_box(delta) -> None:
    """The covering by the actuated coordinates of a 9-coordinate D' (the old tensor grid
    of 41^3 x 3^6 Newton solves needed about 30 GiB)."""
    lo = np.radians([10.0, 18.0, 18.0, 75.0, -5.0, 77.0, -15.0, 77.0, -15.0])
    hi = np.radians([54.0, 47.0, 47.0, 101.0, 5.0, 99.0, 15.0, 99.0, 15.0])
    s = branch_manifold_sample(delta, lo, hi, n_grid=21)
    assert s.n_solves == 21 ** 3 and 0 < len(s.points) <= 21 ** 3
    assert np.all((s.points >= lo) & (s.points <= hi))
    assert np.max(np.abs(np.array([delta.phi(p) for p in s.points[::97]]))) < 1e-9
    assert np.all(np.isfinite(s.inv_norm))


def test_delta_certificate_is_proven_and_refused_with_a_second_branch(delta) -> None:
    """certify_domain with cover = "actuated": c1 and c2 proven on a D' of one branch;
    a D' holding the other assembly mode keeps them unproven, saying why."""
    passive_lo = [75.0, -5.0, 77.0, -15.0, 77.0, -15.0]
    passive_hi = [101.0, 5.0, 99.0, 15.0, 99.0, 15.0]
    lo = np.radians([29.0] * 3 + passive_lo)
    hi = np.radians([31.0] * 3 + passive_hi)
    spec = DomainSpec(lower=lo, upper=hi, e=5e-4, Ti=1e-3, cover="actuated", rel_gap=0.05,
                      n_grid=11)
    cert = certify_domain(delta, spec)
    assert cert.proven and cert.c1.proven and cert.c2.proven and cert.c2_domain.proven
    assert "no other solution branch in D' (proven)" in cert.c1.status
    assert cert.c1.attained <= cert.c1.upper <= 1.05 * cert.c1.attained
    pts = _dense_closed_form(delta, 5, 100, box_deg=(29.0, 31.0))
    assert inverse_norms(delta, pts).max() <= cert.c1.upper
    dense = gradient_norms(PsiEnclosure(delta), pts)
    assert np.linalg.norm(dense.max(axis=0), 2) <= cert.c2_domain.upper <= cert.c2.upper
    assert "prove_b_actuated" in cert.c2.method and not cert.notes
    # the same shoulders with elbows down to -170 deg: the mode "above" is inside D'
    wide_lo = lo.copy()
    wide_lo[[3, 5, 7]] = np.radians(-170.0)
    wide = certify_domain(delta, dataclasses.replace(spec, lower=wide_lo))
    assert not wide.proven and not wide.c1.proven and not wide.c2.proven
    for bound in (wide.c1, wide.c2, wide.c2_domain):
        assert BRANCH_ONLY in bound.status and "second solution" in bound.status
    assert wide.c1.value >= wide.c1.attained and wide.c1.upper is None
    assert any("not proven" in note for note in wide.notes)


def test_hessian_norm_bounds_hold_at_sampled_points(delta) -> None:
    """PsiEnclosure.hessian_norm_upper (the Lipschitz constant of the ball form of the
    b_ij) against central differences of the gradients of psi_q' at points of boxes."""
    psi = PsiEnclosure(delta)
    rng = np.random.default_rng(5)
    centres = delta.reference + rng.uniform(-0.3, 0.3, (20, 9))
    lo, hi = centres - 0.02, centres + 0.02
    bound = psi.hessian_norm_upper(lo, hi)
    assert np.all(np.isfinite(bound)) and bound.max() > 0.1
    h = 1e-5
    for k in range(len(lo)):
        q = rng.uniform(lo[k], hi[k], (5, 9))
        for p in q:
            steps = np.vstack([p + h * np.eye(9), p - h * np.eye(9)])
            d = psi.derivative_points(steps)                  # (18, l, i, j)
            hess = (d[:9] - d[9:]) / (2 * h)                  # (k, l, i, j)
            norms = np.linalg.norm(hess.transpose(2, 3, 0, 1), ord=2, axis=(2, 3))
            assert np.all(norms <= bound[k] * (1 + 1e-6) + 1e-6)
