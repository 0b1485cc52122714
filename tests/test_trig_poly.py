"""The trigonometric-polynomial form of D (:mod:`robocert.certifier.proven.trig_poly`).

* the structural degree check on small SX functions: the degrees it proves (sin(2x + 1) is
  of degree 2, x^2 cos y of degree 2 in x (polynomial) and 1 in y (angle)) and the
  functions it rejects (an angle also used polynomially, sin of a product, sqrt, degree
  above the grids it has);
* the coefficients of a random 4-joint robot's D (three angles, one offset): the form
  evaluated on point boxes contains D at random points, and on random boxes of 0.05-0.6 rad
  its value and Hessian enclosures contain dense samples of D and of its Hessian (the
  CasADi Hessian at the samples);
* the form ``sym_eig_lower_taylor2_trig``: below the least sampled lambda_min(D) on every
  box, and on boxes of 0.126 rad above the form without the trigonometric Hessian.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.reduction import _matrix_problem, serial_box
from robocert.certifier.proven.trig_poly import (
    MAX_DEGREE,
    MAX_TERMS,
    trig_poly,
    trig_structure,
    trig_terms,
)
from robocert.dynamics import load_robot
from tests.random_serial import robot_from_seed, write_robot

_x = ca.SX.sym("x", 3)


def _fun(*entries: ca.SX) -> ca.Function:
    return ca.Function("f", [_x], [ca.vertcat(*entries)])


def test_structure_degrees() -> None:
    """sin(2 x0 + 1) cos x1: degree (2, 1, 0); x2^2 cos x1 + x2: (0, 1, 2), x2 polynomial."""
    s = trig_structure(_fun(ca.sin(2 * _x[0] + 1) * ca.cos(_x[1]),
                            _x[2] ** 2 * ca.cos(_x[1]) + _x[2]))
    assert s is not None
    assert s.angle == (True, True, False)
    assert s.degree.tolist() == [[2, 1, 0], [0, 1, 2]]


def test_terms_count_the_kept_modes() -> None:
    """sin(2 x0 + 1) cos x1 and x2^2 cos x1 + x2: 5 x 3 x 3 terms; a structural zero of
    two variables has one (and no outputs)."""
    s = trig_structure(_fun(ca.sin(2 * _x[0] + 1) * ca.cos(_x[1]),
                            _x[2] ** 2 * ca.cos(_x[1]) + _x[2]))
    assert trig_terms(s) == 5 * 3 * 3
    x = ca.SX.sym("x", 2)
    zero = trig_structure(ca.Function("zero", [x], [ca.SX(2, 1)]))
    assert zero is not None and zero.degree.size == 0 and trig_terms(zero) == 1


@pytest.mark.parametrize("expr", [
    _x[0] * ca.cos(_x[0]),                       # x0 both an angle and polynomial
    ca.sin(_x[0] * _x[1]),                       # sin of a product
    ca.sqrt(1 + ca.cos(_x[0]) ** 2),             # an operation outside + - * sin cos
    ca.sin(0.5 * _x[0]),                         # a non-integer frequency
    ca.cos(_x[0]) ** (MAX_DEGREE + 1),           # beyond the largest grid
    _x[2] ** 3 * ca.cos(_x[1]),                  # a polynomial of degree 3
], ids=["mixed", "sin-product", "sqrt", "half-angle", "degree-4", "cubic"])
def test_structure_rejects(expr: ca.SX) -> None:
    """A function outside the form: no structure (the old forms are used)."""
    assert trig_structure(_fun(expr, ca.cos(_x[1]))) is None


def test_structure_degree_three_uses_seven_angles() -> None:
    """cos^3 x0 sin x1 (degree 3 in x0) is recovered from the 7-angle grid: its enclosure
    at points contains it, and is as wide as the bound of its frequency-3 part, which is
    not contracted: cos^3 x = (3 cos x + cos 3x) / 4, so |cos 3x sin x1| / 4 <= 1/4 (the
    coefficients of cos 3x sin x1 and of the other entry's terms are exact otherwise)."""
    f = _fun(ca.cos(_x[0]) ** 3 * ca.sin(_x[1]) + _x[2] * ca.cos(_x[0]))
    poly = trig_poly(IntervalFunction(f))
    assert poly is not None and poly.d == (3, 1, 1)
    pts = np.random.default_rng(3).uniform(-4, 4, (50, 3))
    lo, hi = poly.derivative(pts, pts, (0, 0, 0))
    exact = np.cos(pts[:, 0]) ** 3 * np.sin(pts[:, 1]) + pts[:, 2] * np.cos(pts[:, 0])
    assert ((lo[:, 0] <= exact) & (exact <= hi[:, 0])).all()
    assert np.allclose(hi - lo, 0.5, atol=1e-9)    # 2 x 1/4, plus the rounding


def test_untruncated_tail_with_polynomial_factor() -> None:
    """cos^3 x0 x2^2 over boxes with x2 in [2, 3]: the bound of the frequency-3 part uses
    the range of x2^2 over the box (up to 9), and the value and second-derivative
    enclosures contain dense samples (d^2/dx0^2: -(3 cos x0 + 9 cos 3x0) / 4 x2^2)."""
    f = _fun(ca.cos(_x[0]) ** 3 * _x[2] ** 2)
    poly = trig_poly(IntervalFunction(f))
    lo, hi = np.array([[0.1, 0.0, 2.0], [-1.0, 0.0, 2.5]]), np.array([[0.5, 0.0, 3.0],
                                                                      [0.2, 0.0, 3.0]])
    vl, vh = poly.derivative(lo, hi, (0, 0, 0))
    dl, dh = poly.derivative(lo, hi, (2, 0, 0))
    rng = np.random.default_rng(7)
    for b in range(2):
        x0 = rng.uniform(lo[b, 0], hi[b, 0], 400)
        x2 = rng.uniform(lo[b, 2], hi[b, 2], 400)
        val = np.cos(x0) ** 3 * x2 ** 2
        d2 = -(3 * np.cos(x0) + 9 * np.cos(3 * x0)) / 4 * x2 ** 2
        assert (vl[b] <= val).all() and (val <= vh[b]).all()
        assert (dl[b] <= d2).all() and (d2 <= dh[b]).all()


@pytest.fixture(scope="module")
def arm_d(tmp_path_factory: pytest.TempPathFactory):
    """(D function, interval function, its TrigPoly, search box) of random arm 2."""
    path = write_robot(robot_from_seed(2), tmp_path_factory.mktemp("arm"))
    robot = load_robot(path, compiled=False)
    f, variables = _matrix_problem(robot, "D")
    itv = IntervalFunction(f)
    lo, hi = serial_box(robot)
    return f, itv, trig_poly(itv), (lo[variables], hi[variables])


def test_arm_structure(arm_d) -> None:
    """Three angles and the prismatic offset; degrees at most 3 (the SX graph's products)."""
    _, _, poly, _ = arm_d
    assert poly is not None
    assert poly.angle == (True, True, True, False)
    assert max(poly.d) <= MAX_DEGREE


def test_arm_reconstruction(arm_d) -> None:
    """The coefficient enclosure evaluated at random points contains D there."""
    f, _, poly, (lo, hi) = arm_d
    pts = np.random.default_rng(0).uniform(lo, hi, (40, lo.size))
    el, eh = poly.derivative(pts, pts, (0,) * lo.size)
    exact = np.array([np.asarray(f(p)).ravel(order="F") for p in pts])
    assert ((el <= exact) & (exact <= eh)).all()
    assert (eh - el).max() < 1e-7 * np.abs(exact).max()


@pytest.mark.parametrize("width", [0.05, 0.3, 0.6])
def test_arm_box_enclosures(arm_d, width: float) -> None:
    """Value and Hessian enclosures over random boxes contain dense samples (with the
    box's vertices), and the Hessian one is tighter than the natural one in sum."""
    f, itv, poly, (lo0, hi0) = arm_d
    m, e = lo0.size, f.nnz_out(0)
    rng = np.random.default_rng(int(width * 1000))
    c = rng.uniform(lo0, hi0, (6, m))
    lo, hi = c - width / 2, c + width / 2
    vl, vh = poly.derivative(lo, hi, (0,) * m)
    hl, hh = poly.hessian(lo, hi)
    hf = itv.jacobian.jacobian.f
    bits = ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1).astype(bool)
    for b in range(lo.shape[0]):
        pts = np.vstack([np.where(bits, hi[b], lo[b]), rng.uniform(lo[b], hi[b], (300, m))])
        vals = np.asarray(f.map(pts.shape[0])(pts.T)).reshape(f.size1_out(0), -1, f.size2_out(0))
        vals = vals.transpose(1, 2, 0).reshape(pts.shape[0], e)   # column-major entries
        assert (vals >= vl[b]).all() and (vals <= vh[b]).all()
        hs = np.asarray(hf.map(pts.shape[0])(pts.T)).T.reshape(-1, m, m, e).transpose(0, 3, 2, 1)
        assert (hs >= hl[b]).all() and (hs <= hh[b]).all()
    nl, nh = itv.jacobian.jacobian.enclose(lo, hi)
    assert (hh - hl).sum() < (nh - nl).sum()


def test_taylor2_trig_form(arm_d) -> None:
    """The trig Taylor form lies below the sampled minimum of lambda_min(D) on random boxes
    and, on boxes of 0.126 rad, above the Taylor form with the natural Hessian alone."""
    f, itv, _, (lo0, hi0) = arm_d
    m = lo0.size
    rng = np.random.default_rng(5)
    c = rng.uniform(lo0, hi0, (12, m))
    lo, hi = c - 0.063, c + 0.063
    new = FORMS["sym_eig_lower_taylor2_trig"].bounder(itv)(lo, hi)
    old = FORMS["sym_eig_lower_taylor2"].bounder(itv)(lo, hi)
    for b in range(lo.shape[0]):
        pts = rng.uniform(lo[b], hi[b], (200, m))
        mats = np.asarray(f.map(200)(pts.T)).T.reshape(200, *f.size_out(0))
        assert new[b] <= np.linalg.eigvalsh(mats)[:, 0].min()
    assert np.median(new) > np.median(old) + 0.1


def test_form_independent_of_batch(arm_d) -> None:
    """The form's bound on a box is bitwise the same whatever the other boxes of the batch
    (the proof checker re-evaluates a cover in batches of its own)."""
    _, itv, _, (lo0, hi0) = arm_d
    rng = np.random.default_rng(11)
    c = rng.uniform(lo0, hi0, (40, lo0.size))
    w = rng.uniform(0.02, 0.5, (40, 1))
    lo, hi = c - w, c + w
    form = FORMS["sym_eig_lower_taylor2_trig"]
    whole = form.evaluate(itv, lo, hi)
    parts = np.concatenate([form.evaluate(itv, lo[:7], hi[:7]),
                            form.evaluate(itv, lo[7:], hi[7:])])
    assert np.array_equal(whole, parts)


def test_too_many_terms_falls_back() -> None:
    """Five angles of degree 2 (5^5 terms > MAX_TERMS): no TrigPoly, and the trig form is
    bitwise the Taylor form without it."""
    y = ca.SX.sym("y", 5)
    prod = ca.cos(y[0]) ** 2 * ca.sin(y[1]) ** 2 * ca.cos(y[2]) ** 2 * ca.sin(y[3]) ** 2
    expr = ca.vertcat(ca.horzcat(3 + prod * ca.cos(y[4]) ** 2, ca.sin(y[0])),
                      ca.horzcat(ca.sin(y[0]), 2 + ca.cos(y[4])))
    itv = IntervalFunction(ca.Function("f", [y], [expr]))
    assert 5 ** 5 > MAX_TERMS and trig_structure(itv.f) is not None
    assert trig_poly(itv) is None
    lo = np.random.default_rng(2).uniform(-3, 3, (8, 5))
    hi = lo + 0.2
    new = FORMS["sym_eig_lower_taylor2_trig"].evaluate(itv, lo, hi)
    assert np.array_equal(new, FORMS["sym_eig_lower_taylor2"].evaluate(itv, lo, hi))
