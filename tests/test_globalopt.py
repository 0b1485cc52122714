"""Branch and bound against maxima known independently (closed forms, dense sampling)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize

from robocert.certifier.globalopt import global_max, global_min
from robocert.certifier.interval import IntervalFunction, inv_norm2_upper
from robocert.errors import IntervalError

x2 = ca.SX.sym("x", 2)


def _trig_function():
    e = ca.sin(x2[0]) * ca.cos(x2[1]) + 0.3 * ca.sin(2 * x2[0] + x2[1]) - 0.1 * x2[1]
    return ca.Function("trig", [x2], [e], {"cse": True})


def _dense_max(fun, lo, hi, n=401, many=None):
    """Max by a dense grid refined with Nelder-Mead from the 5 best grid points; `many`
    evaluates fun on rows of an array at once."""
    g = np.meshgrid(*[np.linspace(a, b, n) for a, b in zip(lo, hi, strict=True)],
                      indexing="ij")
    pts = np.stack([c.ravel() for c in g], axis=1)
    vals = many(pts) if many is not None else np.array([fun(p) for p in pts])
    best = vals.max()
    for i in np.argsort(vals)[-5:]:
        r = minimize(lambda p: -fun(np.clip(p, lo, hi)), pts[i], method="Nelder-Mead",
                     options={"xatol": 1e-12, "fatol": 1e-14})
        best = max(best, -r.fun)
    return best


def _many(f):
    return lambda pts: np.asarray(f.map(pts.shape[0])(pts.T)).ravel()


def test_unconstrained_trig_maximum():
    f = _trig_function()
    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    true = _dense_max(lambda p: float(f(p)), lo, hi, many=_many(f))
    r = global_max(f, (lo, hi), rel_gap=0.01)
    assert r.status == "converged"
    assert r.attained <= true + 1e-9 and true <= r.upper
    assert r.gap <= 0.01
    assert abs(float(f(r.witness)) - r.attained) == 0.0


def test_deterministic_with_seed():
    f = _trig_function()
    box = (np.array([-2.0, -2.0]), np.array([2.0, 2.0]))
    a = global_max(f, box, rel_gap=1e-3, seed=4)
    b = global_max(f, box, rel_gap=1e-3, seed=4)
    assert (a.attained, a.upper, a.boxes_processed) == (b.attained, b.upper, b.boxes_processed)


def test_constrained_unit_circle():
    # max x + 2 y on x^2 + y^2 = 1 is sqrt(5) (Cauchy-Schwarz), at (1, 2) / sqrt(5)
    f = ca.Function("lin", [x2], [x2[0] + 2 * x2[1]])
    g = ca.Function("circle", [x2], [ca.sumsqr(x2) - 1])
    r = global_max(f, (-2 * np.ones(2), 2 * np.ones(2)), constraints=g, rel_gap=1e-3)
    assert r.status == "converged"
    assert r.attained <= np.sqrt(5) + 1e-8 <= r.upper + 1e-8
    assert r.gap <= 1e-3
    np.testing.assert_allclose(r.witness, np.array([1.0, 2.0]) / np.sqrt(5), atol=1e-6)


def test_inverse_norm_2x2_with_callbacks():
    # A(t) = [[2 + cos t0, 0.5 + t1], [0.4, 1 + 0.5 sin t0]];
    # ||A^{-1}||_2 = 1 / sigma_min with the closed form of the 2x2 singular values
    t = ca.SX.sym("t", 2)
    a = ca.vertcat(ca.horzcat(2 + ca.cos(t[0]), 0.5 + t[1]),
                   ca.horzcat(0.4, 1 + 0.5 * ca.sin(t[0])))
    af = IntervalFunction(ca.Function("A", [t], [a], {"cse": True}))
    a_num = ca.Function("A", [t], [a])

    def closed(p):
        m = np.asarray(a_num(p))
        s = np.sum(m**2)
        det = np.linalg.det(m)
        return 1.0 / np.sqrt((s - np.sqrt(s * s - 4 * det * det)) / 2)

    def upper_bound(lo, hi):
        ml, mh = af.enclose_dense(lo, hi)
        return inv_norm2_upper(ml, mh)

    lo, hi = np.array([0.0, -0.5]), np.array([1.5, 0.5])
    true = _dense_max(closed, lo, hi, n=201)
    r = global_max(None, (lo, hi), upper_bound=upper_bound, evaluate=closed, rel_gap=0.01)
    assert r.status == "converged"
    assert r.attained <= true + 1e-9 and true <= r.upper
    assert r.gap <= 0.01
    assert r.attained == pytest.approx(closed(r.witness), rel=0, abs=0)


def test_global_min_is_negated_max():
    f = _trig_function()
    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    true_min = -_dense_max(lambda p: -float(f(p)), lo, hi, many=lambda p: -_many(f)(p))
    r = global_min(f, (lo, hi), rel_gap=0.01)
    assert r.status == "converged"
    assert r.upper <= true_min <= r.attained + 1e-9


def test_infeasible_and_budget_statuses():
    f = _trig_function()
    g = ca.Function("nope", [x2], [ca.sumsqr(x2) + 1])
    r = global_max(f, (-np.ones(2), np.ones(2)), constraints=g)
    assert r.status == "infeasible" and r.witness is None and r.upper == -np.inf
    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    true = _dense_max(lambda p: float(f(p)), lo, hi, many=_many(f))
    b = global_max(f, (lo, hi), rel_gap=1e-9, max_boxes=50)
    assert b.status == "budget" and b.boxes_processed <= 50
    assert b.attained <= true + 1e-9 <= b.upper + 1e-9 and b.gap > 1e-9


def test_bad_arguments_raise():
    f = _trig_function()
    with pytest.raises(IntervalError, match="lower <= upper"):
        global_max(f, (np.ones(2), np.zeros(2)))
    with pytest.raises(IntervalError, match="upper_bound and evaluate are required"):
        global_max(None, (np.zeros(2), np.ones(2)))
    with pytest.raises(IntervalError, match="must map R\\^3 to a scalar"):
        global_max(f, (np.zeros(3), np.ones(3)))


def test_split_score_steers_the_search_and_keeps_the_proof():
    """f = sin(3 x0) + 0.01 cos(x1) over [-2, 2]^2 with a natural-enclosure bounder: a
    score favouring x0 (the coordinate f varies most along) reaches the 1e-4 gap with
    fewer boxes than bisecting the widest coordinate; both bounds hold against a dense
    grid (max 1.01), and the recorded cover tiles the box with each leaf's bound
    re-evaluated bitwise."""
    from robocert.certifier.globalopt import box_upper_bounds
    from robocert.certifier.proof_check import tiling_defect

    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(3 * x[0]) + 0.01 * ca.cos(x[1])])
    itv = IntervalFunction(f)

    def natural(lo, hi):
        return itv.enclose(lo, hi)[1][:, 0]

    def score(lo, hi):
        return (hi - lo) * np.array([3.0, 0.01])

    box = (-2.0 * np.ones(2), 2.0 * np.ones(2))
    kw = dict(upper_bound=natural, evaluate=lambda z: float(f(z)), rel_gap=1e-4,
              n_starts=1, local_every=10**9, record=True)
    plain = global_max(None, box, **kw)
    steered = global_max(None, box, split_score=score, **kw)
    for res in (plain, steered):
        assert res.status == "converged"
        assert 1.01 <= res.upper <= 1.01 * (1 + 1e-4) + 1e-12
    assert steered.boxes_processed < 0.8 * plain.boxes_processed
    cover = steered.cover
    assert tiling_defect(cover.root_lo, cover.root_hi, cover.lo, cover.hi, (0, 1)) is None
    np.testing.assert_array_equal(box_upper_bounds(cover.lo, cover.hi, upper_bound=natural),
                                  cover.bound)


def test_incumbents_prune_early_and_keep_the_bound():
    """f = sin(3 x0) + 0.01 cos(x1) over [-2, 2]^2, maximum 1.01 at x0 = pi / 6 + 2 k pi / 3,
    x1 = 0: the maximiser offered as an incumbent is the witness from the start, so the
    search reaches the gap in fewer boxes, with an upper bound that still holds; an
    incumbent outside the box is clipped into it."""
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(3 * x[0]) + 0.01 * ca.cos(x[1])])
    itv = IntervalFunction(f)
    kw = dict(upper_bound=lambda lo, hi: itv.enclose(lo, hi)[1][:, 0],
              evaluate=lambda z: float(f(z)), rel_gap=1e-4, n_starts=1)
    box = (-2.0 * np.ones(2), 2.0 * np.ones(2))
    best = np.array([np.pi / 6, 0.0])
    plain = global_max(None, box, **kw)
    offered = global_max(None, box, incumbents=[best], **kw)
    assert offered.attained == float(f(best)) and np.array_equal(offered.witness, best)
    assert offered.boxes_processed < plain.boxes_processed
    assert 1.01 <= offered.upper <= 1.01 * (1 + 1e-4) + 1e-12
    # (-9, 0) clipped to (-2, 0): sin(-6) + 0.01 = 0.289, above the centres of the first
    # split (0.151 at x0 = 1) and of the box (0.01)
    outside = global_max(None, box, incumbents=[np.array([-9.0, 0.0])], max_boxes=3, **kw)
    assert np.array_equal(outside.witness, [-2.0, 0.0])
    assert outside.attained == pytest.approx(np.sin(-6.0) + 0.01, rel=1e-15)
    with pytest.raises(IntervalError, match="an incumbent must have 2 coordinates, got 1"):
        global_max(None, box, incumbents=[np.zeros(1)], **kw)
