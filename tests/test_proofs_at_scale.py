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
from robocert.certifier.proven import (
    prove_hessian_norm,
    prove_inertia_eigs,
    serial_box,
)
from robocert.dynamics import load_robot
from scipy.optimize import minimize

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
    res = prove_hessian_norm(ur5, rel_gap=0.01, max_time_s=60.0)
    lo, hi = serial_box(ur5)
    ref = multistart_max(lambda q: np.linalg.norm(pin_gravity_jacobian(model, q), 2), lo, hi)
    assert res.status == "converged"
    assert res.upper >= ref * (1 - 1e-9)
    assert res.upper <= ref * (1 + res.gap) * (1 + 1e-6) and res.gap <= 0.01


def test_inertia_eigs_proven_against_pinocchio(ur5, model):
    """sigma2 = max lambda_max(D) proven above the Pinocchio maximum, within its gap;
    sigma1's proven lower end below the Pinocchio minimum."""
    res = prove_inertia_eigs(ur5, rel_gap=0.01, max_boxes=20_000, max_time_s=40.0)
    lo, hi = serial_box(ur5)
    top = multistart_max(lambda q: np.linalg.eigvalsh(pin_inertia(model, q))[-1], lo, hi)
    low = -multistart_max(lambda q: -np.linalg.eigvalsh(pin_inertia(model, q))[0], lo, hi)
    s1, s2 = res.sigma1, res.sigma2
    assert s2.upper >= top * (1 - 1e-9)
    assert s2.upper <= top * (1 + s2.gap) * (1 + 1e-6)
    assert s1.lower <= low * (1 + 1e-9)
    assert s1.attained >= low * (1 - 1e-6)
