"""The proof that D' holds no solution branch of phi(q') = 0 off the cover
(robocert.certifier.branch_exclusion).

Checked against the closed form of the Delta (robocert.dynamics.delta, no interval code):
all 16 solutions of phi(q, .) = 0 (two assembly modes times two universal-joint solutions
per arm, shifted by 2 pi into D'_p) at sampled shoulder angles.  A proven exclusion must
leave none of them in D' outside the cells X x P_X; a D' holding the other assembly mode
or an elbow flip must be refused with a witness on the manifold; and the sampling check
catches a deliberately weakened rule.  The recorded nodes of a proven exclusion (its proof)
hold every closed-form solution in D' in a cleared sub-box.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import robocert.certifier.branch_exclusion as bx
from robocert.certifier.actuated_cover import cover_branch, restrict_cover
from robocert.certifier.krawczyk import PassiveEnclosure
from robocert.dynamics import load_robot
from robocert.dynamics.delta import delta_params_from_robot, delta_sigma_analytic

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
#: Shoulders (deg): eight cells of 2 deg.
X_DEG = (28.0, 32.0)
#: The passive part of the D' of examples/tasks/delta_pick.toml (deg).
P_LO = np.radians([75.0, -5.0, 77.0, -15.0, 77.0, -15.0])
P_HI = np.radians([101.0, 5.0, 99.0, 15.0, 99.0, 15.0])
#: D'_p holding the assembly mode "above" too (elbows about -150.8 deg).
ABOVE = (np.radians([-170.0, -5.0, -170.0, -15.0, -170.0, -15.0]), P_HI)
#: D'_p holding the other universal-joint solution of arm 1 (270.8, 180) deg.
FLIP = (P_LO, np.radians([280.0, 185.0, 99.0, 15.0, 99.0, 15.0]))


@pytest.fixture(scope="module")
def delta():
    return load_robot(ROBOTS / "delta.toml")


@pytest.fixture(scope="module")
def cells(delta):
    lo, hi = np.radians([X_DEG[0]] * 3), np.radians([X_DEG[1]] * 3)
    cover, _ = cover_branch(delta, lo, hi, np.radians(2.0))
    assert len(cover) == 8 and cover.n_failed == 0
    return cover, lo, hi


def _all_solutions(robot, q: np.ndarray, p_lo: np.ndarray, p_hi: np.ndarray) -> np.ndarray:
    """Every solution q' of phi(q, .) = 0 with its passive part in [p_lo, p_hi] (closed
    form: both modes, both universal-joint solutions per arm, 2 pi shifts)."""
    params = delta_params_from_robot(robot)
    out = []
    for mode, branches in itertools.product((-1, 1), itertools.product((1, -1), repeat=3)):
        qf = delta_sigma_analytic(q, mode, params, branches)
        if qf is None:
            continue
        shifts = [[a + 2 * np.pi * k for k in (-1, 0, 1) if lo <= a + 2 * np.pi * k <= hi]
                  for a, lo, hi in zip(qf[3:], p_lo, p_hi, strict=True)]
        out += [np.concatenate([q, p]) for p in itertools.product(*shifts)]
    return np.array(out).reshape(-1, robot.n_full)


def _off_cover(robot, cover, lo, hi, p_lo, p_hi, n_samples: int = 60, tol: float = 1e-9
               ) -> np.ndarray:
    """Sampled solutions in D' that lie in no cell X x P_X of the cover."""
    rng = np.random.default_rng(0)
    qs = np.vstack([rng.uniform(lo, hi, (n_samples, 3)), [lo, hi, 0.5 * (lo + hi)]])
    off = []
    for q in qs:
        for qf in _all_solutions(robot, q, p_lo, p_hi):
            cell = np.all((q >= cover.x_lower - tol) & (q <= cover.x_upper + tol), axis=1)
            inside = np.all((qf[3:] >= cover.p_lower[cell] - tol)
                            & (qf[3:] <= cover.p_upper[cell] + tol), axis=1)
            if not inside.any():
                off.append(qf)
    return np.array(off).reshape(-1, robot.n_full)


def test_the_pick_box_holds_one_branch(delta, cells) -> None:
    cover, lo, hi = cells
    res = bx.prove_single_branch(delta, cover, lo, hi, P_LO, P_HI)
    assert res.proven and res.status == bx.PROVEN and res.reason == ""
    assert res.cells == 8 and res.boxes >= 8 and sum(res.cleared.values()) > 0
    assert "proven" in res.summary()
    # independent: every closed-form solution in D' is a branch point of a cell
    assert not len(_off_cover(delta, cover, lo, hi, P_LO, P_HI))
    assert len(_all_solutions(delta, np.radians([30.0] * 3), P_LO, P_HI)) == 1
    # the recorded nodes (the proof): one per sub-box processed, the cleared ones as
    # counted; each closed-form solution in D' lies in a cleared one, never in one that
    # the enclosure of phi excluded
    nodes = res.nodes
    assert len(nodes.cell) == res.boxes and ((nodes.split >= 0) == (nodes.rule < 0)).all()
    assert {r: int((nodes.rule == i).sum()) for i, r in enumerate(bx.RULES)} == res.cleared
    box_lo = np.hstack([nodes.x_lower, nodes.s_lower])
    box_hi = np.hstack([nodes.x_upper, nodes.s_upper])
    for q in np.random.default_rng(1).uniform(lo, hi, (30, 3)):
        for qf in _all_solutions(delta, q, P_LO, P_HI):
            held = (nodes.rule >= 0) & np.all((qf >= box_lo) & (qf <= box_hi), axis=1)
            assert held.any() and not (held & (nodes.rule == bx.RULES.index("excluded"))).any()


@pytest.mark.parametrize("box, branches", [(ABOVE, "above"), (FLIP, (-1, 1, 1))],
                         ids=["assembly mode", "elbow flip"])
def test_a_second_branch_in_d_prime_is_refused(delta, cells, box, branches) -> None:
    cover, lo, hi = cells
    p_lo, p_hi = box
    res = bx.prove_single_branch(delta, cover, lo, hi, p_lo, p_hi)
    assert not res.proven and res.status == bx.SECOND_BRANCH and res.witness_proven
    assert "second solution" in res.reason and "q' = [" in res.reason
    wit = res.witness
    assert np.linalg.norm(delta.phi(wit)) < 1e-10
    assert np.all((wit[:3] >= lo) & (wit[:3] <= hi))
    assert np.all((wit[3:] >= p_lo) & (wit[3:] <= p_hi))
    # it is the closed form's other solution at its shoulders, not the followed branch
    mode, arms = (1, (1, 1, 1)) if branches == "above" else (-1, branches)
    other = delta_sigma_analytic(wit[:3], mode, delta_params_from_robot(delta), arms)
    assert np.allclose(np.angle(np.exp(1j * (wit - other))), 0.0, atol=1e-8)
    assert len(_off_cover(delta, cover, lo, hi, p_lo, p_hi)) > 0


def test_a_weakened_rule_is_caught_by_sampling(delta, cells, monkeypatch) -> None:
    """Clearing every sub-box by 'regularity' without the check passes the second-branch
    D'; the sampled closed-form solutions off the cover show that it is wrong."""
    cover, lo, hi = cells
    p_lo, p_hi = ABOVE
    monkeypatch.setattr(bx, "phi_p_regular", lambda enc, xl, xh, pl, ph: np.ones(len(xl), bool))
    weak = bx.prove_single_branch(delta, cover, lo, hi, p_lo, p_hi)
    assert weak.proven                                   # the unsound rule passes ...
    assert len(_off_cover(delta, cover, lo, hi, p_lo, p_hi)) > 0   # ... and is caught
    monkeypatch.undo()
    assert not bx.prove_single_branch(delta, cover, lo, hi, p_lo, p_hi).proven


def test_the_budget_and_a_cut_cover_are_refused(delta, cells) -> None:
    cover, lo, hi = cells
    res = bx.prove_single_branch(delta, cover, lo, hi, P_LO, P_HI, max_boxes=5)
    assert not res.proven and res.status == bx.BUDGET and res.boxes == 5
    assert "budget of 5 sub-boxes" in res.reason and "left" in res.reason
    cut = restrict_cover(cover, P_LO, P_HI)
    res = bx.prove_single_branch(delta, cut, lo, hi, P_LO, P_HI)
    assert res.status == bx.BAD_COVER and res.boxes == 0 and "cut" in res.reason
    part = cover.rows(np.arange(7))
    res = bx.prove_single_branch(delta, part, lo, hi, P_LO, P_HI)
    assert res.status == bx.BAD_COVER and "partition" in res.reason


def test_phi_p_regular_agrees_with_sampled_determinants(delta) -> None:
    """Where the test says regular, det phi_p keeps one sign over sampled points of the box
    (the nonsingular matrices of a connected box cannot change sign); boxes across the
    universal-joint singularity (forearm at 90 deg) are never called regular."""
    enc = PassiveEnclosure(delta)
    rng = np.random.default_rng(3)
    base = np.radians([30.0, 30.0, 30.0, 90.8, 0.0, 90.8, 0.0, 90.8, 0.0])
    centres = base + rng.uniform(-1.0, 1.0, (300, 9)) * np.radians(25.0)
    centres[:100, 4] = np.radians(90.0)                  # straddles the singularity
    half = rng.uniform(0.2, 8.0, (300, 1)) * np.radians(1.0)
    lo, hi = centres - half, centres + half
    reg = bx.phi_p_regular(enc, lo[:, :3], hi[:, :3], lo[:, 3:], hi[:, 3:])
    assert 20 < reg.sum() < 280 and not reg[:100].any()
    for i in np.flatnonzero(reg):
        pts = rng.uniform(lo[i], hi[i], (40, 9))
        dets = np.array([np.linalg.det(delta.psi_jac(p)[:6, 3:]) for p in pts])
        assert np.all(np.sign(dets) == np.sign(dets[0])) and np.all(dets != 0.0)
