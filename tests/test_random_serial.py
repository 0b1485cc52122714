"""Proven serial bounds of random robots, and the Taylor-vertex eigenvalue bound they rest on.

The rules of :mod:`robocert.certifier.proven.taylor` are checked on matrix functions whose
extreme eigenvalues are known in closed form and are reached at a box's corner, so that a
bound weakened by one ulp, a dropped remainder term or a missing vertex fails; then on the
inertia matrix of a random arm against dense sampling; last, whole certificates of random
robots (:mod:`tests.random_serial`) against Pinocchio models built from the same parameters.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from robocert.certifier.bounds import BoundOptions
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven import prove_inertia_eigs
from robocert.certifier.proven.coriolis import prove_coriolis_gram
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.reduction import _matrix_problem, serial_box
from robocert.certifier.proven.taylor import is_entire, taylor_eig_bounds
from robocert.certifier.serial_certificate import certify_serial
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS
from tests.pinocchio_ref import pinocchio_model
from tests.random_serial import robot_from_seed, serial_robots, write_robot
from tests.test_proofs_at_scale import (
    multistart_max,
    pin_coriolis,
    pin_gravity_jacobian,
    pin_inertia,
)


def _matrix_function(build) -> IntervalFunction:
    """IntervalFunction of x -> build(x) (an SX matrix) for x of size 2."""
    x = ca.SX.sym("x", 2)
    return IntervalFunction(ca.Function("m", [x], [build(x)]))


def _bounds(itv: IntervalFunction, lo, hi) -> tuple[float, float]:
    low, up = taylor_eig_bounds(itv, np.array([lo], dtype=float), np.array([hi], dtype=float))
    return float(low[0]), float(up[0])


def test_remainder_reaches_the_corner_of_a_square():
    """x0^2 on [1, 2]: the linear part at the centre 1.5 gives 3.75 at x0 = 2 and the
    Hessian remainder 1/2 * 2 * 0.5^2 = 0.25 makes it exactly the maximum 4 (every step is
    exact in floats), so a remainder smaller by one ulp or dropped is below the max."""
    itv = _matrix_function(lambda x: ca.diag(ca.vertcat(x[0] ** 2, -(x[0] ** 2))))
    low, up = _bounds(itv, [1.0, 0.0], [2.0, 0.0])
    assert up >= 4.0 and low <= -4.0
    assert up <= np.nextafter(4.0, 5.0, dtype=float) * (1 + 1e-15)
    assert low >= -4.0 * (1 + 1e-14)


def test_cross_terms_of_the_remainder():
    """x0 x1 on [-1, 1]^2: value and gradient vanish at the centre, so the whole range
    [-1, 1] comes from the mixed remainder d0 d1 H_01 (both orders of the pair): half of
    it would give 0.5."""
    itv = _matrix_function(lambda x: ca.reshape(x[0] * x[1], 1, 1))
    low, up = _bounds(itv, [-1.0, -1.0], [1.0, 1.0])
    assert up >= 1.0 and low <= -1.0
    assert up <= 1.0 + 1e-14 and low >= -1.0 - 1e-14


def test_extremes_of_the_linear_part_at_the_vertices():
    """[[x0, x1], [x1, -x0]] (affine, eigenvalues +-sqrt(x0^2 + x1^2)) on [0.5, 2] x [-1, 3]:
    the extremes +-sqrt(13) sit at the vertex (2, 3) and nowhere else, so a bound that
    skips a vertex or evaluates the centre misses them; the bounds are tight to rounding."""
    itv = _matrix_function(lambda x: ca.vertcat(ca.horzcat(x[0], x[1]),
                                                ca.horzcat(x[1], -x[0])))
    low, up = _bounds(itv, [0.5, -1.0], [2.0, 3.0])
    top = np.sqrt(13.0)
    assert up >= top and low <= -top
    assert up <= top * (1 + 1e-12) and low >= -top * (1 + 1e-12)


def test_non_entire_functions_get_no_taylor_bound():
    """|x0| has no Lagrange remainder at its kink: the bound is not used (infinite)."""
    itv = _matrix_function(lambda x: ca.reshape(ca.fabs(x[0]) + x[1], 1, 1))
    assert not is_entire(itv.f)
    assert _bounds(itv, [-1.0, 0.0], [1.0, 1.0]) == (-np.inf, np.inf)


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """A random 5-joint arm (joints PPRRR, skew axes, full inertia tensors)."""
    path = write_robot(robot_from_seed(0), tmp_path_factory.mktemp("arm"))
    return load_robot(path, compiled=False)


def test_taylor_forms_enclose_the_inertia_eigenvalues(arm):
    """On boxes of widths 0.4 to 0.05 rad the Taylor-vertex bounds of D contain the extreme
    eigenvalues of 100 points per box, and at width 0.1 the lower one is within 2e-3 of
    the sampled minimum (the centred form is 50 times looser there)."""
    f, var = _matrix_problem(arm, "D")
    itv = IntervalFunction(f)
    rng = np.random.default_rng(5)
    m = len(var)
    for w in (0.4, 0.1, 0.05):
        c = rng.uniform(-np.pi, np.pi, (20, m))
        lo, hi = c - w / 2, c + w / 2
        low = FORMS["sym_eig_lower_taylor2"].evaluate(itv, lo, hi)
        up = FORMS["sym_eig_upper_taylor2"].evaluate(itv, lo, hi)
        pts = lo[:, None, :] + rng.uniform(0, 1, (20, 100, m)) * (hi - lo)[:, None, :]
        mats = np.asarray(f.map(2000)(pts.reshape(-1, m).T)).T.reshape(20, 100, arm.n, arm.n)
        lam = np.linalg.eigvalsh(mats)
        assert (low <= lam[..., 0].min(axis=1)).all()
        assert (up >= lam[..., -1].max(axis=1)).all()
        if w == 0.1:
            assert np.median(lam[..., 0].min(axis=1) - low) < 2e-3


def test_coriolis_gram_gamma_of_the_rr_arm():
    """RR arm: G = M^T M = k^2 sin^2 q2 [[2, 1], [1, 2]] (k = m2 a1 lc2, see
    test_serial_bounds.test_rr_gamma_closed_form), so the Gram bound is sqrt(3) k, reached
    at q2 = pi / 2; the proven value lies above it within the search's gap, and above
    ||C(q, qdot)|| / ||qdot|| at random states."""
    robot = load_robot(ROBOTS / "rr.toml", compiled=False)
    res = prove_coriolis_gram(robot, rel_gap=0.001)
    k = 0.25 * 0.7 * 3.0
    assert res.variables == (1,)
    assert np.sqrt(3.0) * k <= res.upper <= np.sqrt(3.0) * k * 1.002
    rng = np.random.default_rng(2)
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.standard_normal(2)
        assert np.linalg.norm(robot.C(q, qd), 2) <= res.upper * np.linalg.norm(qd)


def test_coriolis_gram_of_four_prismatic_joints(tmp_path):
    """A 5-joint R-P-P-P-P arm (seed 4) whose G = M^T M depends on its four prismatic
    joints only (a polynomial): searched although above MAX_GRAM_VARIABLES, it converges,
    and its bound lies above Pinocchio's max ||C(q, qdot)||_F / ||qdot|| (the Frobenius
    norm it bounds) within the gap, far below Theorem 2.1's."""
    robot = load_robot(write_robot(robot_from_seed(4), tmp_path), compiled=False)
    lo, hi = serial_box(robot)
    res = prove_coriolis_gram(robot, (lo, hi), rel_gap=0.01)
    assert res is not None and res.status == "converged"
    assert res.variables == (1, 2, 3, 4) and not any(
        robot.desc.links[k].revolute for k in res.variables)
    model, n = pinocchio_model(robot.desc), robot.n

    def frobenius(x: np.ndarray) -> float:
        return float(np.linalg.norm(pin_coriolis(model, x[:n], x[n:]), "fro")
                     / max(np.linalg.norm(x[n:]), 1e-12))
    ref = multistart_max(frobenius, np.concatenate([lo, -np.ones(n)]),
                         np.concatenate([hi, np.ones(n)]), samples=2000, starts=4)
    assert ref <= res.upper <= 1.02 * ref


def test_rotor_floor_within_the_gap_skips_the_sigma1_search():
    """PUMA 560: the smallest rotor inertia 0.179 kg m^2 is within 1 % of min lambda_min(D)
    (0.1796), so the sigma1 search stops after 3 boxes and the floor is the bound."""
    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    res = prove_inertia_eigs(robot, max_boxes=2000)
    assert res.sigma1.rotor_floor and res.sigma1.lower == 0.179
    assert res.sigma1.boxes_processed <= 3


# --------------------------------------------------------------------- whole certificates
#: The quantity (Pinocchio reference) behind each bound name, and its sense.
_REFERENCE = {"sigma1": ("eig_min", -1), "c1": ("eig_min", -1), "sigma2": ("eig_max", 1),
              "c2": ("eig_max", 1), "gamma": ("coriolis", 1), "c3": ("coriolis", 1),
              "beta": ("dg", 1), "c4": ("dg", 1)}


def _reference(model, kind: str, lo: np.ndarray, hi: np.ndarray) -> float:
    """The Pinocchio extreme of ``kind`` over the box (seeded multistart)."""
    n = lo.size
    if kind == "eig_min":
        return -multistart_max(lambda q: -np.linalg.eigvalsh(pin_inertia(model, q))[0], lo, hi,
                               samples=1500, starts=4)
    if kind == "eig_max":
        return multistart_max(lambda q: np.linalg.eigvalsh(pin_inertia(model, q))[-1], lo, hi,
                              samples=1500, starts=4)
    if kind == "dg":
        return multistart_max(lambda q: np.linalg.norm(pin_gravity_jacobian(model, q), 2),
                              lo, hi, samples=1500, starts=4)

    def norm_c(x: np.ndarray) -> float:
        return float(np.linalg.norm(pin_coriolis(model, x[:n], x[n:]), 2)
                     / max(np.linalg.norm(x[n:]), 1e-12))
    return multistart_max(norm_c, np.concatenate([lo, -np.ones(n)]),
                          np.concatenate([hi, np.ones(n)]), samples=2000, starts=4)


@pytest.mark.slow
@settings(max_examples=2, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=serial_robots())
def test_random_robots_are_bounded_against_pinocchio(text, tmp_path):
    """Every proven bound of a random robot's certificate holds against the Pinocchio
    extreme over the same box (upper >= max found, lower <= min found), and sigma1 (c1),
    sigma2 (c2) and beta (c4) are proven within 2 % of it (gamma by Theorem 2.1 and the
    Frobenius bound is not: its gap is only checked to be finite)."""
    robot = load_robot(write_robot(text, tmp_path), compiled=False)
    model = pinocchio_model(robot.desc)
    cert = certify_serial(robot, BoundOptions(bnb_processes=1))
    lo, hi = serial_box(robot)
    for name, res in cert.bounds.items():
        if res.value is None:
            continue
        kind, sense = _REFERENCE[name]
        assert res.proven, f"{name} not proven: {res.method}"
        ref = _reference(model, kind, lo, hi)
        assert sense * (res.value - ref) >= -1e-9 * max(1.0, abs(ref)), (name, res.value, ref)
        gap = abs(res.value - ref) / max(abs(ref), 1e-12)
        if kind != "coriolis":
            assert gap <= 0.02, (name, res.value, ref)
        else:
            assert np.isfinite(gap)
