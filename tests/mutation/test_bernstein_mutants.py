"""Mutation tests of the matrix Bernstein bound (:mod:`robocert.certifier.proven.bernstein`)
and of the shifted-Cholesky eigenvalue bound
(:func:`robocert.certifier.interval.matrix.cholesky_eig_lower`), against dense sampling.

Each test runs a copy of the module whose source has one rule rewritten and asserts that a
check finds the result wrong:

* Bernstein: the bound of the modes of frequency 3 dropped (a matrix with cos^3 x); the
  norm bound (sense 0) without its lambda_min end (a negated matrix, whose norm is
  -lambda_min); the sign of the rotation by the box centre flipped; the half-angle
  tangent replaced by the half-angle itself (the form then covers a smaller box); the
  width limit raised to 3.5 rad together with the check that every weight is positive
  (with the check alone the bound stays sound: shown too);
* the vector norm bound (the Coriolis torque's form): the bound of the modes of frequency
  3 dropped, the Euclidean norm of a coefficient replaced by its largest entry, and the
  norm taken over the distinct entries only (a repeated entry counts twice), on a vector
  with cos^3 x and a repeated entry and on the Coriolis torque of random arm 9, against
  the sampled norms;
* the vector norm bound with the modes of the too wide angles summed (gamma from a block of
  joints): the sum over a wide angle's modes replaced by their largest, and the tail
  dropped, on the cubic vector with x over [-pi, pi] or 2.5 rad and the PUMA 560's torque
  of joints 1-3 with q4, q5 over their full turn;
* the rational vector bound over d = 1 + sum u_j^2 (the faces of the cube of velocities):
  the check that every weight w_alpha d_alpha is positive removed (a quadratic vector on
  [-1, 1]^3), the middle Bernstein coefficient a b of u_j^2 replaced by max(a^2, b^2),
  the least d on a box taken with the magnitudes instead of the mignitudes, the raised
  degree's middle coefficient taken as the first instead of the mean (a vector of degree
  1 in u), the tail dropped;
* Cholesky: the radius of the interval matrix dropped (Weyl); a breakdown of the
  factorisation accepted (sqrt of |pivot|) together with the residual dropped (with the
  residual kept the bound stays sound: the residual is bounded whatever R is, shown too);
  a placed shift that breaks down kept as the bound; the residual's 2-norm taken as the
  row sums of |E| alone (an error in one column of an asymmetric fl(R^T R) escapes it).

Not killed, and why: the rounding terms of the Cholesky residual (the product's gamma_n
||R||_F^2, the factor 1 + 2u of the computed residual, the diagonal's rounding of A - s I,
the outward rounding of the row sums and of the final s - ||E||) and of the Bernstein
transforms (the outward ends of tau, of the rotation's cos / sin, of the weights'
quotient, and in the rational bound the ulp above the largest quotient and the rounding
of d_alpha and of the raised coefficients, and in the stacked bound the factor of the sum
over a wide angle's modes).  Each is of the order of u times the size of
the matrix; with the shift taken 2^-50 above the float lambda_min, 1 400 random
factorisations gave no bound above the exact lambda_min (A - L I checked positive
semidefinite in rationals) with any one of the residual terms removed: the residual
computed in floats already exceeds the deficit.
They are kept because the theorem in the docstring needs them.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import robocert.certifier.interval.matrix as mx
import robocert.certifier.proven.bernstein as bern
import robocert.certifier.proven.bernstein_ratio as bern_ratio
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.reduction import _matrix_problem, serial_box
from robocert.certifier.proven.trig_poly import trig_poly
from robocert.dynamics import load_robot
from tests.mutation import mutant_namespace
from tests.random_serial import robot_from_seed, write_robot
from tests.test_bernstein import _boxes, _sampled, cubic_matrix


@pytest.fixture(scope="module")
def probes(tmp_path_factory: pytest.TempPathFactory) -> list:
    """(D, TrigPoly, boxes) of random arm 2 (boxes of 0.3-2 rad about random centres, and
    boxes of 3.4 rad) and of the cubic matrix."""
    robot = load_robot(write_robot(robot_from_seed(2), tmp_path_factory.mktemp("arm")),
                       compiled=False)
    f, variables = _matrix_problem(robot, "D")
    lo, hi = serial_box(robot)
    box = (lo[variables], hi[variables])
    out = []
    cubic = cubic_matrix()
    x = ca.SX.sym("x", 2)
    negated = ca.Function("neg", [x], [-cubic(x)])     # its norm is -lambda_min
    square = (np.full(2, -3.0), np.full(2, 3.0))
    for fun, b in ((f, box), (cubic, square), (negated, square)):
        centre = np.random.default_rng(7).uniform(b[0], b[1])
        rows = [_boxes(centre, b, w, 8, k) for k, w in enumerate((0.3, 1.0, 2.0))]
        wide_lo, wide_hi = _boxes(centre, b, 0.5, 8, 9)
        wide_lo[:, 0] = centre[0] - 1.7
        wide_hi[:, 0] = centre[0] + 1.7
        rows.append((wide_lo, wide_hi))
        lo_all = np.concatenate([r[0] for r in rows])
        hi_all = np.concatenate([r[1] for r in rows])
        out.append((fun, trig_poly(IntervalFunction(fun)), lo_all, hi_all,
                    _sampled(fun, lo_all, hi_all, 300)))
    return out


def _sound(ns: dict, probes: list) -> bool:
    """Whether ``bernstein_eig_bound`` of ``ns`` is below (above) the sampled least
    (largest) eigenvalue, and its norm bound above the sampled largest |eigenvalue|, on
    every probe box."""
    for _, poly, lo, hi, (smin, smax) in probes:
        low = ns["bernstein_eig_bound"](poly, lo, hi, -1)
        high = ns["bernstein_eig_bound"](poly, lo, hi, +1)
        norm = ns["bernstein_eig_bound"](poly, lo, hi, 0)
        if (low > smin).any() or (high < smax).any() or \
                (norm < np.maximum(smax, -smin)).any():
            return False
    return True


_BERNSTEIN_MUTANTS = {
    "tail-dropped": ("tail = _tail_norm(poly, lo, hi)", "tail = 0.0"),
    "norm-one-end": ("-_lowest(low, wl, wh))",
                     "-np.inf)"),
    "rotation-sign": ("rl[:, j, i], rh[:, j, i] = -snh, -snl",
                      "rl[:, j, i], rh[:, j, i] = snl, snh"),
    "no-tangent": ("tau = _TAN(_dn(0.5 * h), _up(0.5 * h))[1]", "tau = _dn(0.5 * h)"),
    "limit-and-weights": ("ok &= (wl > 0.0).all(axis=1)", "ok &= True"),
}


def cubic_vector() -> ca.Function:
    """(g, 0.3 sin x, sin^3 x cos y, g), g = 2 cos^3 x + 0.5 cos y: degree 3 in x, its
    first entry repeated (the norm counts both)."""
    x = ca.SX.sym("x", 2)
    c, s = ca.cos(x[0]), ca.sin(x[0])
    g = 2 * c * c * c + 0.5 * ca.cos(x[1])
    return ca.Function("v", [x], [ca.vertcat(g, 0.3 * s, s * s * s * ca.cos(x[1]), g)])


@pytest.fixture(scope="module")
def vector_probes(tmp_path_factory: pytest.TempPathFactory) -> list:
    """(TrigPoly, boxes, sampled largest norm per box) of the cubic vector and of the
    Coriolis torque of random arm 9 (boxes of 0.2-1 rad about random centres)."""
    from robocert.certifier.proven.spectral import spectral_root
    from robocert.certifier.proven.torque import coriolis_torque

    robot = load_robot(write_robot(robot_from_seed(9), tmp_path_factory.mktemp("arm9")),
                       compiled=False)
    torque, variables = coriolis_torque(robot)
    lo, hi = serial_box(robot)
    out = []
    for fun, b in ((cubic_vector(), (np.full(2, -3.0), np.full(2, 3.0))),
                   (torque, spectral_root(lo, hi, variables, robot.n))):
        centre = np.random.default_rng(3).uniform(b[0], b[1])
        rows = [_boxes(centre, b, w, 8, k) for k, w in enumerate((0.2, 0.5, 1.0))]
        blo = np.concatenate([r[0] for r in rows])
        bhi = np.concatenate([r[1] for r in rows])
        out.append(_vector_probe(fun, blo, bhi, 300, np.random.default_rng(5)))
    return out


def _vector_probe(fun: ca.Function, blo: np.ndarray, bhi: np.ndarray, count: int,
                  rng: np.random.Generator) -> tuple:
    """(TrigPoly of ``fun``, boxes, the largest norm of ``fun`` over each box's vertices
    and ``count`` random points in it)."""
    m = blo.shape[1]
    s = rng.uniform(0, 1, (blo.shape[0], count, m))
    s[:, :2 ** m] = ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1)[None]
    pts = (blo[:, None] + s * (bhi - blo)[:, None]).reshape(-1, m)
    values = np.asarray(fun.map(pts.shape[0])(pts.T)).T
    sampled = np.linalg.norm(values, axis=1).reshape(blo.shape[0], -1).max(axis=1)
    return (trig_poly(IntervalFunction(fun), max_terms=bern.MAX_VEC_TERMS), blo, bhi,
            sampled)


def _vector_sound(ns: dict, probes: list) -> bool:
    """Whether ``bernstein_vec_norm_bound`` of ``ns`` is above the sampled norms."""
    return all((ns["bernstein_vec_norm_bound"](poly, lo, hi) >= sampled).all()
               for poly, lo, hi, sampled in probes)


_VECTOR_MUTANTS = {
    "tail-dropped": ("return np.where(ok, _up(_highest(norm, wl, wh) + tail), np.inf)",
                     "return np.where(ok, _highest(norm, wl, wh), np.inf)"),
    "largest-entry": ("norm = vec_norm2_upper(mid[:, entries], axis=1)",
                      "norm = np.abs(mid[:, entries]).max(axis=1)"),
    "distinct-entries": ("entries = np.asarray(poly._entry).ravel()                # the",
                         "entries = np.unique(np.asarray(poly._entry).ravel())  # the"),
}


@pytest.fixture(scope="module")
def stacked_probes(tmp_path_factory: pytest.TempPathFactory) -> list:
    """(TrigPoly, boxes, sampled largest norm per box) of the cubic vector and of the
    PUMA 560's torque of a unit velocity of joints 1-3 on boxes with wide angle sides: the
    cubic's x over [-pi, pi] or 2.5 rad, y over 0.3 rad; the PUMA's wrist joints q4, q5
    over their full turn, q2, q3 and the angles of the velocity over 0.2-0.6 rad."""
    from robocert.certifier.proven.torque import coriolis_torque, torque_root
    from tests.conftest import ROBOTS

    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    torque, variables = coriolis_torque(robot, [0, 1, 2])
    lo, hi = serial_box(robot)
    out = []
    rng = np.random.default_rng(13)
    for fun, b, wide in ((cubic_vector(), (np.full(2, -3.0), np.full(2, 3.0)), [0]),
                         (torque, torque_root(lo, hi, variables, 3), [2, 3])):
        centre = rng.uniform(b[0], b[1])
        rows = [_boxes(centre, b, w, 8, k) for k, w in enumerate((0.2, 0.3, 0.6))]
        blo = np.concatenate([r[0] for r in rows])
        bhi = np.concatenate([r[1] for r in rows])
        blo[:, wide], bhi[:, wide] = b[0][wide], b[1][wide]
        blo[:8, wide[0]], bhi[:8, wide[0]] = centre[wide[0]] - 1.25, centre[wide[0]] + 1.25
        out.append(_vector_probe(fun, blo, bhi, 600, rng))
    return out


def _stacked_sound(ns: dict, probes: list) -> bool:
    """Whether ``bernstein_vec_norm_bound`` of ``ns`` with ``stack`` is finite on every
    probe box (all have a side too wide for the plain form) and above the sampled norms."""
    for poly, lo, hi, sampled in probes:
        got = ns["bernstein_vec_norm_bound"](poly, lo, hi, True)
        if not (np.isfinite(got).all() and (got >= sampled).all()):
            return False
    return True


_STACKED_MUTANTS = {
    "modes-maximum": ("total = _up(r.sum(axis=pos + 1, keepdims=True) * _sum_factor(size) "
                      "+ _eta(size))", "total = r.max(axis=pos + 1, keepdims=True)"),
    "tail-dropped": ("return np.where(ok, _up(r.reshape(n_box, -1).max(axis=1) + tail), "
                     "np.inf)", "return np.where(ok, r.reshape(n_box, -1).max(axis=1), "
                                "np.inf)"),
}


def test_stacked_unmutated_is_sound(stacked_probes: list) -> None:
    assert _stacked_sound(vars(bern), stacked_probes)
    # without stacking the same boxes get no bound
    for poly, lo, hi, _ in stacked_probes:
        assert np.isinf(bern.bernstein_vec_norm_bound(poly, lo, hi)).all()


@pytest.mark.parametrize("key", list(_STACKED_MUTANTS))
def test_stacked_mutants(stacked_probes: list, key: str) -> None:
    assert not _stacked_sound(mutant_namespace(bern, _STACKED_MUTANTS[key]), stacked_probes)


def test_vector_unmutated_is_sound(vector_probes: list) -> None:
    assert _vector_sound(vars(bern), vector_probes)


@pytest.mark.parametrize("key", list(_VECTOR_MUTANTS))
def test_vector_mutants(vector_probes: list, key: str) -> None:
    assert not _vector_sound(mutant_namespace(bern, _VECTOR_MUTANTS[key]), vector_probes)


def test_bernstein_unmutated_is_sound(probes: list) -> None:
    """The module as it is, and with the width limit raised (its positive-weight check
    then rejects the wide boxes): sound on every probe."""
    assert _sound(vars(bern), probes)
    raised = mutant_namespace(bern, ("MAX_HALF_WIDTH = float(np.pi) / 3.0",
                                     "MAX_HALF_WIDTH = 3.5"))
    assert _sound(raised, probes)


@pytest.mark.parametrize("key", list(_BERNSTEIN_MUTANTS))
def test_bernstein_mutants(probes: list, key: str) -> None:
    ns = mutant_namespace(bern, _BERNSTEIN_MUTANTS[key])
    if key == "limit-and-weights":
        ns["MAX_HALF_WIDTH"] = 3.5
    assert not _sound(ns, probes)


def _interval_probe(ns: dict) -> bool:
    """Whether ``cholesky_eig_lower`` of ``ns`` is below lambda_min of every sampled
    symmetric member of random interval matrices, and of indefinite point matrices, also
    when the factorisation is taken a quarter of the matrix's size above the float
    lambda_min (where it breaks down); and ``cholesky_lower_placed`` with its shifts 1
    below and 1 above the float lambda_min of the interval matrices' midpoints."""
    rng = np.random.default_rng(4)
    ac = rng.normal(size=(30, 4, 4))
    ac = ac @ np.swapaxes(ac, 1, 2) + 0.1 * np.eye(4)
    rad = np.abs(rng.normal(size=(30, 4, 4))) * 0.05
    rad = rad + np.swapaxes(rad, 1, 2)
    q, _ = np.linalg.qr(rng.normal(size=(30, 4, 4)))
    indefinite = (q * rng.uniform(-5, 5, (30, 1, 4))) @ np.swapaxes(q, 1, 2)
    indefinite = 0.5 * (indefinite + np.swapaxes(indefinite, 1, 2))
    for shift in (ns["CHOLESKY_SHIFT"], -0.25):
        ns["CHOLESKY_SHIFT"] = shift
        for m in (indefinite, ac):
            if (ns["cholesky_eig_lower"](m, m) > np.linalg.eigvalsh(m)[:, 0] + 1e-12).any():
                return False
    ns["CHOLESKY_SHIFT"] = mx.CHOLESKY_SHIFT
    low = ns["cholesky_eig_lower"](ac - rad, ac + rad)
    mid = np.linalg.eigvalsh(ac)[:, 0]
    for off in (-1.0, 1.0):          # below lambda_min, and above it (a breakdown)
        low = np.maximum(low, ns["cholesky_lower_placed"](ac, rad, mid + off))
    for _ in range(40):
        sign = rng.choice([-1.0, 1.0], size=(30, 4, 4))
        sign = np.triu(sign) + np.triu(sign, 1).transpose(0, 2, 1)
        if (np.linalg.eigvalsh(ac + sign * rad)[:, 0] < low).any():
            return False
    return True


_BREAKDOWN = ("np.sqrt(np.where(s > 0.0, s, np.nan))", "np.sqrt(np.abs(s))")
_RESIDUAL = ("e = _up(_up(computed + prod_err) + diagonal)", "e = prod_err")


def test_cholesky_unmutated_and_breakdown_alone_are_sound() -> None:
    """As it is, and with a breakdown accepted (the residual of the wrong factor then
    lowers the bound): sound."""
    assert _interval_probe(mutant_namespace(mx))
    assert _interval_probe(mutant_namespace(mx, _BREAKDOWN))


def _general_norm_sound(ns: dict) -> bool:
    """Whether ``_general_norm_up`` of ``ns`` bounds ||E||_2 of random symmetric matrices
    and of ones whose error sits in one column (as an asymmetric fl(R^T R) could leave
    it): for such E the largest row sum of |E| is sqrt(n) times too small."""
    rng = np.random.default_rng(8)
    sym = rng.normal(size=(50, 5, 5))
    sym = sym + np.swapaxes(sym, 1, 2)
    column = np.zeros((50, 5, 5))
    column[:, :, 2] = rng.uniform(0.5, 1.0, (50, 5))
    return all((ns["_general_norm_up"](np.abs(e)) >= np.linalg.norm(e, 2, axis=(1, 2))).all()
               for e in (sym, column))


def test_residual_norm_of_an_asymmetric_product() -> None:
    """The residual of a factorisation is bounded as a general matrix: the row sums of
    |E| alone (the mutant) miss an error in one column."""
    assert _general_norm_sound(mutant_namespace(mx))
    rows_only = mutant_namespace(mx, ("return _row_sum_up(np.maximum(m, np.swapaxes(m, -1, -2)))",
                                      "return _row_sum_up(m)"))
    assert not _general_norm_sound(rows_only)


def test_cholesky_mutants() -> None:
    """The interval radius dropped, a breakdown accepted with the residual dropped, or a
    placed shift that breaks down kept as the bound."""
    no_rad = mutant_namespace(mx, ("_up(e + radius)", "e"))
    assert not _interval_probe(no_rad)
    both = mutant_namespace(mx, _BREAKDOWN, _RESIDUAL)
    assert not _interval_probe(both)
    kept = mutant_namespace(mx, (
        "low[redo] = _cholesky_lower_at(ac[redo], lam, size[redo], radius[redo], finite[redo])",
        "low[redo] = guess[redo]"))
    assert not _interval_probe(kept)


def ratio_vector() -> ca.Function:
    """v(x, u1, u2) = (2 cos^2 x + 0.4 cos^3 x + u1^2 - 0.5 u1 u2, 0.3 sin x u2 + u1,
    sin x cos x u1 u2 + 0.2, cos x u2): degree 3 in x (its cos 3x mode, 0.1, is the
    tail), 2 in u1, 1 in u2 (raised to 2 by the form)."""
    z = ca.SX.sym("z", 3)
    c, s, u1, u2 = ca.cos(z[0]), ca.sin(z[0]), z[1], z[2]
    return ca.Function("v", [z], [ca.vertcat(2 * c * c + 0.4 * c * c * c + u1 * u1 - 0.5 * u1 * u2,
                                             0.3 * s * u2 + u1, s * c * u1 * u2 + 0.2,
                                             c * u2)])


def _ratio_probe(fun: ca.Function, lo: np.ndarray, hi: np.ndarray, seed: int) -> tuple:
    """(TrigPoly, boxes, quadratic variables, sampled largest ||v|| / (1 + sum of u^2)
    per box; vertices included) of a function of (x, u...)."""
    m = lo.shape[1]
    s = np.random.default_rng(seed).uniform(0, 1, (lo.shape[0], 3000, m))
    s[:, :2 ** m] = ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1)[None]
    pts = (lo[:, None] + s * (hi - lo)[:, None]).reshape(-1, m)
    values = np.asarray(fun.map(pts.shape[0])(pts.T)).T
    ratio = np.linalg.norm(values, axis=1) / (1 + (pts[:, 1:] ** 2).sum(axis=1))
    poly = trig_poly(IntervalFunction(fun), max_terms=bern.MAX_VEC_TERMS)
    return poly, lo, hi, tuple(range(1, m)), ratio.reshape(lo.shape[0], -1).max(axis=1)


@pytest.fixture(scope="module")
def ratio_probes() -> list:
    """:func:`ratio_vector` on boxes with x sides of 0.3-1 rad and u sides of 0.2-2 inside
    [-1, 1] (the widest straddle u = 0); a quadratic vector of (u1, u2, u3) on [-1, 1]^3,
    where some d_alpha are negative; (0.5 + u + 0.01 cos x) on u in [0, 1], of degree 1
    in u (raised: its middle coefficient is the mean, 1, and the ratio's maximum 0.809 is
    at u = 0.618)."""
    rng = np.random.default_rng(11)
    rows = []
    for wx, wu in ((0.3, 0.2), (0.6, 0.8), (1.0, 1.4), (1.0, 2.0)):
        c = np.column_stack([rng.uniform(-3, 3, 16), rng.uniform(-1 + wu / 2, 1 - wu / 2,
                                                                 (16, 2))])
        half = np.array([wx, wu, wu]) / 2
        rows.append((c - half, c + half))
    out = [_ratio_probe(ratio_vector(), np.concatenate([r[0] for r in rows]),
                        np.concatenate([r[1] for r in rows]), 5)]
    z = ca.SX.sym("z", 4)
    c, u1, u2, u3 = ca.cos(z[0]), z[1], z[2], z[3]
    cube = ca.Function("w", [z], [ca.vertcat(
        -1.7 + 0.01 * c - 1.3 * u3 + 0.9 * u1 * u1 + u3 * u3,
        -1.7 - 0.6 * u1 + 0.4 * u2 + 0.4 * u3 + 1.3 * u1 * u1 + 1.8 * u2 * u2
        + 2.2 * u3 * u3)])
    out.append(_ratio_probe(cube, np.array([[0.0, -1, -1, -1]]), np.array([[0.1, 1, 1, 1]]),
                            6))
    y = ca.SX.sym("y", 2)
    line = ca.Function("l", [y], [0.5 + y[1] + 0.01 * ca.cos(y[0])])
    out.append(_ratio_probe(line, np.array([[0.0, 0.0]]), np.array([[0.1, 1.0]]), 7))
    return out


def _ratio_sound(ns: dict, probes: list) -> bool:
    return all((ns["bernstein_vec_ratio_bound"](poly, lo, hi, quad) >= sampled).all()
               for poly, lo, hi, quad, sampled in probes)


_RATIO_MUTANTS = {
    "weights-unchecked": ("rational = np.where((weight > 0.0).all(axis=1), _up((norm / weight)"
                          ".max(axis=1)),", "rational = np.where(True, _up((norm / weight)"
                          ".max(axis=1)),"),
    "middle-coefficient": ("np.stack([_dn(a * a), _dn(a * b), _dn(b * b)], 1)",
                           "np.stack([_dn(a * a), _dn(np.maximum(a * a, b * b)), "
                           "_dn(b * b)], 1)"),
    "mig-as-mag": ("0.0, np.minimum(np.abs(a), np.abs(b)))",
                   "0.0, np.maximum(np.abs(a), np.abs(b)))"),
    "raised-without-mean": ("[first, 0.5 * first + 0.5 * last, last]", "[first, first, last]"),
    "ratio-tail-dropped": ("_up(np.minimum(crude, rational) + _tail_vec_norm(poly, lo, hi))",
                           "np.minimum(crude, rational)"),
}


def test_ratio_unmutated_is_sound(ratio_probes: list) -> None:
    poly, lo, hi, quad, sampled = ratio_probes[0]
    assert _ratio_sound(vars(bern_ratio), ratio_probes)
    bound = bern_ratio.bernstein_vec_ratio_bound(poly, lo, hi, quad)
    assert (bound[:16] <= 1.35 * sampled[:16]).all()   # the tail (0.1) and the widths


@pytest.mark.parametrize("key", list(_RATIO_MUTANTS))
def test_ratio_mutants(ratio_probes: list, key: str) -> None:
    assert not _ratio_sound(mutant_namespace(bern_ratio, _RATIO_MUTANTS[key]), ratio_probes)
