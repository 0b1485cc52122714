"""Mutation tests of the trigonometric-polynomial form
(:mod:`robocert.certifier.proven.trig_poly`), against exact coefficients and dense sampling.

Each test replaces one rule (``monkeypatch``, or a copy of the module whose source has one
rule rewritten) and asserts that a check finds it wrong:

* coefficient rounding: the products and sums of the transform rounded one ulp inward
  instead of outward; the reference is the exact (rational) coefficients of the transform
  of exact values (the enclosures of a function at the grid points are several ulps wide,
  wider than such a mutation), and of functions with float coefficients;
* range of cos / sin over an interval: the interior extremum dropped, or the end at the
  extremum one ulp inward; the reference is the exact cos 0 = 1 and sin(fl(pi / 2)) = 1 on
  a box holding those points;
* the degree check: the degree of a product (the sum of the degrees), of a square, of
  sin(a x), the rejection of a variable used both as an angle and polynomially, and of sin
  of a product, each rule weakened; the wrong structure's reconstruction misses the
  function at random points.

Not tried as mutants: dropping the outward rounding of n x and of n^t times a basis range
(exact in floats for n = 1, 2, and for n = 3 below what a float reference resolves), the
limits MAX_DEGREE / MAX_POLY_DEGREE (cost limits: a larger angle grid is exact too).
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

import robocert.certifier.proven.trig_poly as tp
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.interval.rounding import _dn, _up
from tests.mutation import mutant_namespace

_x = ca.SX.sym("x", 3)


def _inward(rule):
    """The interval rule with its ends moved one ulp inward of round to nearest (two
    steps in from the outward ends)."""
    def op(*args):
        lo, hi = rule(*args)
        return _up(_up(lo)), _dn(_dn(hi))
    return op


def _exact_coefficients_contained() -> bool:
    """Whether the coefficient enclosures of cos x0 + 0.25 sin 2 x0 and of
    0.5 + cos x0 sin x1 contain their exact coefficients (every other one 0), and whether
    the transform of the polynomial axis applied to the exact values 0.1, 0.2, 0.3 at its
    nodes contains the exact (rational) coefficients of their interpolant."""
    f = ca.Function("f", [_x], [ca.vertcat(ca.cos(_x[0]) + 0.25 * ca.sin(2 * _x[0]),
                                           0.5 + ca.cos(_x[0]) * ca.sin(_x[1]))])
    poly = tp.trig_poly(IntervalFunction(f))
    exact = np.zeros(poly.cl.shape)
    exact[0, 1, 0] = 1.0               # cos x0
    exact[0, 4, 0] = 0.25              # sin 2 x0
    exact[1, 0, 0] = 0.5
    exact[1, 1, 2] = 1.0               # cos x0 sin x1
    ok = bool(((poly.cl <= exact) & (exact <= poly.ch)).all())
    v = np.array([[0.1, 0.2, 0.3]])
    _, _, wl, wh = tp._axis_nodes(False, 2)
    cl, ch = tp._contract_axis(v, v, wl, wh, 1)
    vals = [Fraction(x) for x in v[0]]
    rows = [[Fraction(w) for w in row] for row in wl]
    ref = [sum(w * x for w, x in zip(row, vals, strict=True)) for row in rows]
    return ok and all(Fraction(lo) <= r <= Fraction(hi)
                      for lo, hi, r in zip(cl[0], ch[0], ref, strict=True))


def test_exact_coefficients_contained() -> None:
    assert _exact_coefficients_contained()


@pytest.mark.parametrize("name", ["_mul", "_add"])
def test_coefficient_rounding_inward(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Products or sums of the transform rounded one ulp inward: an exact coefficient
    falls outside its enclosure."""
    monkeypatch.setattr(tp, name, _inward(getattr(tp, name)))
    assert not _exact_coefficients_contained()


def _ranges_contain_extrema() -> bool:
    """Whether the basis ranges (degree 1: 1, cos x, sin x) over [-0.3, 0.2] and over
    [fl(pi / 2) - 0.2, fl(pi / 2) + 0.1] reach cos 0 = 1 and sin(fl(pi / 2)) = 1 (both
    exact in floats), and those of the value enclosure of cos x0, sin x1 over that box."""
    lo, hi = np.array([-0.3, np.pi / 2 - 0.2]), np.array([0.2, np.pi / 2 + 0.1])
    _, rh = tp._basis_ranges(True, 1, lo, hi, 0)
    f = ca.Function("f", [_x], [ca.vertcat(ca.cos(_x[0]), ca.sin(_x[1]))])
    poly = tp.trig_poly(IntervalFunction(f))
    _, vh = poly.derivative(np.array([[lo[0], lo[1], 0.0]]), np.array([[hi[0], hi[1], 0.0]]),
                            (0, 0, 0))
    assert np.sin(np.pi / 2) == 1.0
    return bool(rh[0, 1] >= 1.0 and rh[1, 2] >= 1.0 and (vh[0] >= 1.0).all())


def test_ranges_contain_extrema() -> None:
    assert _ranges_contain_extrema()


def _no_extremum(rule):
    """cos / sin over [lo, hi] as the hull of its end values (interior extremum dropped)."""
    def op(al, ah):
        lo, hi = rule(al, al)
        lo2, hi2 = rule(ah, ah)
        return np.minimum(lo, lo2), np.maximum(hi, hi2)
    return op


@pytest.mark.parametrize("name", ["_COS", "_SIN"])
@pytest.mark.parametrize("mutant", [_no_extremum, _inward], ids=["no-extremum", "inward"])
def test_trig_range_mutants(monkeypatch: pytest.MonkeyPatch, name: str, mutant) -> None:
    """The basis range of cos or sin without its interior extremum, or one ulp inward:
    the exact extreme value 1 falls outside."""
    poly_before = _ranges_contain_extrema()
    monkeypatch.setattr(tp, name, mutant(getattr(tp, name)))
    assert poly_before and not _ranges_contain_extrema()


def _mutant_module(old: str, new: str) -> dict:
    """A copy of :mod:`trig_poly` with the source text ``old`` replaced."""
    return mutant_namespace(tp, (old, new))


def _reconstructs(ns: dict, expr: ca.SX) -> bool:
    """Whether the module ``ns`` rejects ``expr`` (with cos x1 beside it) or reconstructs it
    at random points within its enclosure."""
    f = ca.Function("f", [_x], [ca.vertcat(expr, ca.cos(_x[1]))])
    structure = ns["trig_structure"](f)
    if structure is None:
        return True
    poly = ns["TrigPoly"](IntervalFunction(f), structure)
    pts = np.random.default_rng(0).uniform(-3, 3, (30, 3))
    lo, hi = poly.derivative(pts, pts, (0, 0, 0))
    exact = np.asarray(f.map(30)(pts.T)).T
    return bool(((lo <= exact) & (exact <= hi)).all())


_DEGREE_MUTANTS = {
    "product-max": ("deg[o] = ds[0] + ds[1]", "deg[o] = np.maximum(ds[0], ds[1])",
                    ca.cos(_x[0]) * ca.sin(_x[0]) * _x[2] * _x[2]),
    "square-same": ("deg[o] = 2 * ds[0]", "deg[o] = ds[0]", ca.cos(_x[0]) ** 2),
    "frequency-one": ("out[k] = abs(coef)", "out[k] = 1", ca.sin(2 * _x[0])),
    "mixed-use": ("(used_angle & used_poly).any() or", "", _x[0] * ca.cos(_x[0])),
    "product-affine": ("op in (ca.OP_MUL, ca.OP_SQ)", "op == ca.OP_SQ",
                       ca.sin(3 * _x[0])),
}


def test_degree_rules_hold() -> None:
    """The unmutated module handles every probe function soundly."""
    ns = _mutant_module("MAX_DEGREE = 3", "MAX_DEGREE = 3")
    for _, _, expr in _DEGREE_MUTANTS.values():
        assert _reconstructs(ns, expr)


@pytest.mark.parametrize("key", list(_DEGREE_MUTANTS))
def test_degree_rule_mutants(key: str) -> None:
    """A weakened degree rule accepts a structure the function does not have: its
    reconstruction misses the function."""
    old, new, expr = _DEGREE_MUTANTS[key]
    assert not _reconstructs(_mutant_module(old, new), expr)
