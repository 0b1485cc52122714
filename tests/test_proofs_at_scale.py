"""Proven serial-robot bounds of a 6-joint arm against an independent model.

The UR5 of ``examples/robots/ur5.urdf`` is bounded by :mod:`robocert.certifier.proven`
and the same quantities are searched with Pinocchio (``crba`` for D,
``computeCoriolisMatrix`` for C, ``computeGeneralizedGravityDerivatives`` for dg/dq) by a
seeded multi-start: a dense random sample refined by Nelder-Mead from its best points.
A proven upper bound must not be below the Pinocchio maximum, a proven lower bound not
above the Pinocchio minimum, and each must lie within the gap it reports.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from robocert.certifier.bounds.gamma import frobenius_gamma
from robocert.certifier.proven import (
    prove_hessian_norm,
    prove_inertia_eigs,
    serial_box,
)
from robocert.certifier.proven.inertia_gravity import rotor_floor
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS

URDF = ROBOTS / "ur5.urdf"


@pytest.fixture(scope="module")
def ur5():
    return load_robot(URDF, compiled=False)


@pytest.fixture(scope="module")
def model():
    return pin.buildModelFromUrdf(str(URDF))


def multistart_max(fun: Callable[[np.ndarray], float], lo: np.ndarray, hi: np.ndarray,
                   samples: int = 3000, starts: int = 6, seed: int = 0) -> float:
    """max fun over the box [lo, hi]: seeded sample, then Nelder-Mead from the best points
    (clipped to the box)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(lo, hi, size=(samples, lo.size))
    vals = np.array([fun(p) for p in pts])
    best = float(vals.max())
    for i in np.argsort(-vals)[:starts]:
        res = minimize(lambda x: -fun(np.clip(x, lo, hi)), pts[i], method="Nelder-Mead",
                       options={"maxiter": 3000, "xatol": 1e-9, "fatol": 1e-12})
        best = max(best, -float(res.fun))
    return best


def pin_inertia(model: pin.Model, q: np.ndarray) -> np.ndarray:
    data = model.createData()
    d = pin.crba(model, data, q)
    return np.triu(d) + np.triu(d, 1).T


def pin_gravity_jacobian(model: pin.Model, q: np.ndarray) -> np.ndarray:
    data = model.createData()
    return np.asarray(pin.computeGeneralizedGravityDerivatives(model, data, q))


def pin_coriolis(model: pin.Model, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    data = model.createData()
    return np.asarray(pin.computeCoriolisMatrix(model, data, q, qdot))


def test_models_agree(ur5, model):
    """The model bounded is Pinocchio's (D, C and dg/dq at random states)."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.standard_normal(6)
        np.testing.assert_allclose(ur5.D(q), pin_inertia(model, q), atol=1e-10)
        np.testing.assert_allclose(ur5.C(q, qd), pin_coriolis(model, q, qd), atol=1e-10)
        np.testing.assert_allclose(np.asarray(ur5.sym.dg(q)), pin_gravity_jacobian(model, q),
                                   atol=1e-9)


def test_beta_proven_against_pinocchio(ur5, model):
    """beta = max ||dg/dq||_2 of the UR5, proven to 1 %, against Pinocchio."""
    res = prove_hessian_norm(ur5, rel_gap=0.01, max_time_s=30.0)
    lo, hi = serial_box(ur5)
    ref = multistart_max(lambda q: np.linalg.norm(pin_gravity_jacobian(model, q), 2), lo, hi)
    assert res.upper >= ref * (1 - 1e-9)
    assert res.attained <= ref * (1 + 1e-6)
    assert res.upper <= ref * (1 + res.gap) * (1 + 1e-6)


def test_inertia_eigs_proven_against_pinocchio(ur5, model):
    """sigma2 = max lambda_max(D) proven above the Pinocchio maximum, within its gap;
    sigma1's proven lower end below the Pinocchio minimum (10 s a search: stopped by its
    budget, a search's bounds hold all the same and its gap says how far they are)."""
    res = prove_inertia_eigs(ur5, rel_gap=0.01, max_boxes=10_000, max_time_s=10.0)
    lo, hi = serial_box(ur5)
    top = multistart_max(lambda q: np.linalg.eigvalsh(pin_inertia(model, q))[-1], lo, hi)
    low = -multistart_max(lambda q: -np.linalg.eigvalsh(pin_inertia(model, q))[0], lo, hi)
    s1, s2 = res.sigma1, res.sigma2
    assert s2.upper >= top * (1 - 1e-9)
    assert s2.upper <= top * (1 + s2.gap) * (1 + 1e-6)
    assert s1.lower <= low * (1 + 1e-9)
    assert s1.attained >= low * (1 - 1e-6)


def test_frobenius_gamma_against_pinocchio(ur5, model):
    """gamma <= sqrt(||G_bar||) (Frobenius bound of the exact expansion) is above the
    Pinocchio max of ||C(q, qdot)||_2 over unit qdot and within 30 % of it (Theorem 2.1
    with exact Christoffel maxima cannot go below 4.02, 57 % above)."""
    value, info = frobenius_gamma(ur5)
    assert info["frobenius_grid_points"] == 9 ** 5  # D, hence C, does not depend on q1
    lo, hi = serial_box(ur5)

    def norm_c(x: np.ndarray) -> float:
        qd = x[6:]
        return float(np.linalg.norm(pin_coriolis(model, x[:6], qd), 2) / np.linalg.norm(qd))

    ref = multistart_max(norm_c, np.concatenate([lo, -np.ones(6)]),
                         np.concatenate([hi, np.ones(6)]), samples=4000, starts=8)
    assert 2.5 < ref <= value * (1 + 1e-9)
    assert value <= 1.30 * ref


def test_frobenius_gamma_closed_form_rr():
    """RR arm of section 2.4: C = h [[-qd2, -(qd1 + qd2)], [qd1, 0]], h = m2 a1 lc2 sin q2,
    so ||C||_F^2 = h^2 qd^T [[2, 1], [1, 2]] qd and the bound is sqrt(3) m2 a1 lc2, below
    the sqrt(2 + sqrt(2)) m2 a1 lc2 of Theorem 2.1."""
    value, _ = frobenius_gamma(load_robot(ROBOTS / "rr.toml", compiled=False))
    assert value == pytest.approx(np.sqrt(3.0) * 0.25 * 0.7 * 3.0, rel=1e-8)
    assert value >= np.sqrt(3.0) * 0.25 * 0.7 * 3.0


def test_frobenius_gamma_skips_prismatic():
    value, info = frobenius_gamma(load_robot(ROBOTS / "rp_fig1_2.toml", compiled=False))
    assert value is None and "prismatic" in info["frobenius_skipped"]


def test_inertia_searches_in_two_processes_give_the_same_result():
    """The sigma1 and sigma2 searches are independent: two worker processes give the same
    numbers as one process."""
    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    one = prove_inertia_eigs(robot, max_boxes=2000, processes=1)
    two = prove_inertia_eigs(robot, max_boxes=2000, processes=2)
    for a, b in ((one.sigma1, two.sigma1), (one.sigma2, two.sigma2)):
        assert getattr(a, "lower", None) == getattr(b, "lower", None)
        assert getattr(a, "upper", None) == getattr(b, "upper", None)
        assert (a.attained, a.boxes_processed, a.status) == (b.attained, b.boxes_processed,
                                                             b.status)
        np.testing.assert_array_equal(a.witness, b.witness)
    assert one.sigma1.lower <= one.sigma1.attained and one.sigma2.upper >= one.sigma2.attained


def test_offered_witnesses_start_the_inertia_searches():
    """Witnesses of the PUMA's D (the argmin of lambda_min and the argmax of lambda_max
    over 4 000 samples, and a point outside the joint box) are the searches' first
    incumbents: the proven ends stay on the safe side of every sample, the attained
    values are eigenvalues at points inside the box, at least as good as the sampled
    ones, and the searches need no more boxes than without them."""
    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    lo, hi = serial_box(robot)
    pts = np.random.default_rng(11).uniform(lo, hi, (4000, robot.n))
    lam = np.array([np.linalg.eigvalsh(robot.D(q))[[0, -1]] for q in pts])
    plain = prove_inertia_eigs(robot, max_boxes=2000)
    outside = hi + 1.0
    for witnesses in ((pts[lam[:, 0].argmin()], pts[lam[:, 1].argmax()]), (outside, outside)):
        res = prove_inertia_eigs(robot, max_boxes=2000, witnesses=witnesses)
        s1, s2 = res.sigma1, res.sigma2
        assert s1.lower <= lam[:, 0].min() and s2.upper >= lam[:, 1].max()
        for r, k in ((s1, 0), (s2, -1)):
            assert ((lo <= r.witness) & (r.witness <= hi)).all()
            assert r.attained == pytest.approx(np.linalg.eigvalsh(robot.D(r.witness))[k],
                                               rel=1e-12)
        assert s1.attained <= lam[:, 0].min() + 1e-12 or witnesses[0] is outside
        assert s2.attained >= lam[:, 1].max() - 1e-12 or witnesses[1] is outside
        assert s1.boxes_processed <= plain.sigma1.boxes_processed
        assert s2.boxes_processed <= plain.sigma2.boxes_processed


def test_offered_witness_starts_the_beta_search():
    """A witness of the PUMA's ||dg/dq|| (the argmax over 4 000 samples, and a point
    outside the joint box) is the search's first incumbent: the bound stays above every
    sample, the attained value is ||dg/dq|| at a point inside the box, at least the sampled
    one for the sampled witness, and the search needs no more boxes than without it."""
    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    lo, hi = serial_box(robot)
    pts = np.random.default_rng(11).uniform(lo, hi, (4000, robot.n))
    norms = np.array([np.abs(np.linalg.eigvalsh(robot.dg(q))).max() for q in pts])
    plain = prove_hessian_norm(robot, max_boxes=2000)
    for witness in (pts[norms.argmax()], hi + 1.0):
        res = prove_hessian_norm(robot, max_boxes=2000, witness=witness)
        assert res.upper >= norms.max()
        assert ((lo <= res.witness) & (res.witness <= hi)).all()
        assert res.attained == pytest.approx(
            np.abs(np.linalg.eigvalsh(robot.dg(res.witness))).max(), rel=1e-12)
        assert res.attained >= norms.max() - 1e-12 or witness[0] > hi[0]
        assert res.boxes_processed <= plain.boxes_processed


def test_sigma1_of_the_ur5_with_rotors_is_proven(model):
    """D = positive semidefinite link terms + diag(rotor inertias): sigma1 >= 0.08 (the
    smallest rotor inertia of the UR5 overlay) is proven, below the Pinocchio minimum
    (0.0958, with the rotors as armature) and within 17 % of it."""
    robot = load_robot(ROBOTS / "ur5_overlay.toml", compiled=False)
    arm = model.copy()
    arm.armature = np.array([link.rotor_inertia for link in robot.desc.links])
    lo, hi = serial_box(robot)
    low = -multistart_max(lambda q: -np.linalg.eigvalsh(pin_inertia(arm, q))[0], lo, hi,
                          samples=2000, starts=4)
    assert rotor_floor(robot) == 0.08
    res = prove_inertia_eigs(robot, max_boxes=2000)
    assert 0.08 <= res.sigma1.lower <= low * (1 + 1e-12)
    assert res.sigma1.lower <= res.sigma1.attained and low <= res.sigma1.attained * (1 + 1e-9)
    assert res.sigma1.gap <= 0.17 and "rotor inertia" in res.sigma1.method


def test_rotor_floor_needs_physical_links():
    """A link whose inertia about its centre of mass is not positive semidefinite, or with
    no rotors, gives no floor."""
    robot = load_robot(ROBOTS / "ur5_overlay.toml", compiled=False)
    assert rotor_floor(robot) == 0.08
    bad = robot.parameters.copy()
    bad[4] = -1.0  # Ixx about the origin of link 1
    robot.parameters = bad
    assert rotor_floor(robot) is None
    assert rotor_floor(load_robot(ROBOTS / "rr.toml", compiled=False)) is None
