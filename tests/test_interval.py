"""Soundness of the interval enclosures, checked against an 800-digit decimal reference.

The reference :func:`reference_value` replays a CasADi function's instructions in Python's
``decimal`` arithmetic (exact conversion of the float inputs, series for sin/cos/atan with
argument reduction by a high-precision pi), so it is independent of libm and of NumPy.
:func:`soundness_violations` is the reusable checker; the mutation tests show that it
detects an enclosure shrunk by one ulp.
"""

from __future__ import annotations

import decimal
from decimal import Decimal
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robocert.certifier.interval.matrix as itv_matrix
import robocert.certifier.interval.opcodes as itv_opcodes
import robocert.certifier.interval.scalar as itv_scalar
from robocert.certifier.interval import (
    IntervalFunction,
    enclose_matrix,
    inv_norm2_upper,
    norm2_upper,
    sym_eig_bounds,
    vec_norm2_upper,
)
from robocert.errors import IntervalError, UnsupportedOperationError

OPS = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}

# ----------------------------------------------------------------------------- reference
_PI_CACHE: dict[int, Decimal] = {}


def _pi(prec: int) -> Decimal:
    """pi to `prec` digits (Machin's formula with exact rational arctan series)."""
    if prec not in _PI_CACHE:
        with decimal.localcontext() as ctx:
            ctx.prec = prec + 10

            def arctan_inv(k: int) -> Decimal:
                x = Decimal(1) / k
                x2 = x * x
                term, total, n = x, x, 1
                eps = Decimal(10) ** (-(prec + 8))
                while abs(term) > eps:
                    term *= -x2
                    n += 2
                    total += term / n
                return total

            _PI_CACHE[prec] = 4 * (4 * arctan_inv(5) - arctan_inv(239))
    return _PI_CACHE[prec]


def _sin_cos(x: Decimal) -> tuple[Decimal, Decimal]:
    prec = decimal.getcontext().prec
    two_pi = 2 * _pi(prec)
    r = x - two_pi * (x / two_pi).to_integral_value(rounding=decimal.ROUND_FLOOR)
    # halve until small, then double-angle back
    halvings = 0
    while abs(r) > Decimal("0.01"):
        r /= 2
        halvings += 1
    s, c, term, n = Decimal(0), Decimal(0), Decimal(1), 0
    eps = Decimal(10) ** (-(prec + 5))
    while abs(term) > eps or n < 2:
        if n % 2 == 0:
            c += term if n % 4 == 0 else -term
        else:
            s += term if n % 4 == 1 else -term
        n += 1
        term = term * r / n
    for _ in range(halvings):
        s, c = 2 * s * c, c * c - s * s
    return s, c


def _atan(x: Decimal) -> Decimal:
    if x < 0:
        return -_atan(-x)
    prec = decimal.getcontext().prec
    if x > 1:
        return _pi(prec) / 2 - _atan(1 / x)
    doublings = 0
    while x > Decimal("0.05"):
        x = x / (1 + (1 + x * x).sqrt())
        doublings += 1
    total, term, n = Decimal(0), x, 1
    eps = Decimal(10) ** (-(prec + 5)) * x
    while abs(term) > eps:
        total += term / n
        term *= -x * x
        n += 2
    return total * (2**doublings)


def _atan2(y: Decimal, x: Decimal) -> Decimal:
    pi = _pi(decimal.getcontext().prec)
    if x > 0:
        return _atan(y / x)
    if x < 0:
        return _atan(y / x) + (pi if y >= 0 else -pi)
    return pi / 2 if y > 0 else (-pi / 2 if y < 0 else Decimal(0))


def _pow(x: Decimal, y: Decimal) -> Decimal:
    if y == y.to_integral_value():
        return x ** int(y)
    return (y * x.ln()).exp()


def _b(v: bool) -> Decimal:
    return Decimal(1) if v else Decimal(0)


_REF_UNARY = {
    ca.OP_NEG: lambda a: -a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_SQ: lambda a: a * a,
    ca.OP_SQRT: lambda a: a.sqrt(),
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_FABS: abs,
    ca.OP_SIN: lambda a: _sin_cos(a)[0],
    ca.OP_COS: lambda a: _sin_cos(a)[1],
    ca.OP_TAN: lambda a: _sin_cos(a)[0] / _sin_cos(a)[1],
    ca.OP_EXP: lambda a: a.exp(),
    ca.OP_LOG: lambda a: a.ln(),
    ca.OP_ATAN: _atan,
    ca.OP_NOT: lambda a: _b(a == 0),
}
_REF_BINARY = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_FMIN: min,
    ca.OP_FMAX: max,
    ca.OP_ATAN2: _atan2,
    ca.OP_POW: _pow,
    ca.OP_CONSTPOW: _pow,
    ca.OP_LT: lambda a, b: _b(a < b),
    ca.OP_LE: lambda a, b: _b(a <= b),
    ca.OP_IF_ELSE_ZERO: lambda c, x: x if c != 0 else Decimal(0),
    ca.OP_COPYSIGN: lambda a, b: abs(a) if b >= 0 else -abs(a),
}


def reference_value(f: ca.Function, x: np.ndarray) -> list[Decimal]:
    """Outputs of f at the float point x (all inputs' nonzeros concatenated), computed in
    decimal arithmetic with 800+ significant digits (every float input is exact)."""
    mags = [abs(float(v)) for v in x if v != 0]
    digits = max([0] + [int(np.log10(m)) for m in mags if m > 1])
    in_off = np.cumsum([0] + [f.nnz_in(i) for i in range(f.n_in())])
    out_off = np.cumsum([0] + [f.nnz_out(i) for i in range(f.n_out())])
    out = [Decimal(0)] * int(out_off[-1])
    w: dict[int, Decimal] = {}
    with decimal.localcontext() as ctx:
        ctx.prec = 800 + digits  # every float is exact in ~770 digits
        ctx.Emin, ctx.Emax = decimal.MIN_EMIN, decimal.MAX_EMAX
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins = f.instruction_input(k)
            outs = f.instruction_output(k)
            if op == ca.OP_INPUT:
                w[outs[0]] = Decimal(float(x[in_off[ins[0]] + ins[1]]))
            elif op == ca.OP_OUTPUT:
                out[out_off[outs[0]] + outs[1]] = w[ins[0]]
            elif op == ca.OP_CONST:
                w[outs[0]] = Decimal(float(f.instruction_constant(k)))
            elif op in _REF_UNARY:
                w[outs[0]] = _REF_UNARY[op](w[ins[0]])
            else:
                w[outs[0]] = _REF_BINARY[op](w[ins[0]], w[ins[1]])
    return out


def soundness_violations(f: ca.Function, lo: np.ndarray, hi: np.ndarray, points: np.ndarray,
                         centered: bool = False) -> list[str]:
    """Points where the exact value of f is outside the computed enclosure of its box.

    Args:
        f: SX function; lo, hi, points: arrays (n_boxes, n_in) with lo <= points <= hi.
        centered: check :meth:`IntervalFunction.enclose_centered` instead of ``enclose``.

    Returns:
        one line per violation (empty when the enclosures are sound at these points);
        points outside the domain of f (exact division by zero, log of 0) are skipped.
    """
    g = IntervalFunction(f)
    el, eh = (g.enclose_centered if centered else g.enclose)(lo, hi)
    bad = []
    for b in range(lo.shape[0]):
        try:
            ref = reference_value(f, points[b])
        except (decimal.DivisionByZero, decimal.InvalidOperation):
            continue  # f undefined at this point: nothing to enclose
        for j, r in enumerate(ref):
            if not (Decimal(float(el[b, j])) <= r <= Decimal(float(eh[b, j]))):
                bad.append(f"box {b} [{lo[b]}, {hi[b]}] at {points[b]}: output {j} = {r:.20e}"
                           f" not in [{el[b, j]!r}, {eh[b, j]!r}]")
    return bad


def ops_of(f: ca.Function) -> set[str]:
    return {OPS[f.instruction_id(k)] for k in range(f.n_instructions())}


# ----------------------------------------------------------------------------- strategies
_centres = st.one_of(
    st.floats(-10, 10),
    st.builds(lambda k, e: k * np.pi / 2 + e, st.integers(-40, 40),
              st.floats(-1e-9, 1e-9)),
    st.sampled_from([1e300, -1e300, 1e15, -1e15, 1e-300, -1e-300, 0.0, 2.0**20, 3e5]),
    st.floats(-1e6, 1e6),
)
_widths = st.one_of(st.just(0.0), st.floats(0, 1e-12), st.floats(0, 0.1), st.floats(0, 8))


@st.composite
def boxes(draw, n_in: int, positive: bool = False, n_boxes: int = 6):
    """(lo, hi, points) arrays (n_boxes, n_in); points include the box ends."""
    lo = np.empty((n_boxes, n_in))
    hi = np.empty((n_boxes, n_in))
    pts = np.empty((n_boxes, n_in))
    for b in range(n_boxes):
        for j in range(n_in):
            c = draw(_centres)
            if positive:
                c = abs(c) + 1e-3
            wid = draw(_widths) * max(1.0, abs(c) * 1e-3)
            lo[b, j] = c
            hi[b, j] = c + wid
            where = draw(st.sampled_from([0.0, 1.0, draw(st.floats(0, 1))]))
            pts[b, j] = min(max(c + where * wid, lo[b, j]), hi[b, j])
    return lo, hi, pts


x_s = ca.SX.sym("x")
y_s = ca.SX.sym("y")

UNARY_CASES = {
    "neg": (-x_s, "OP_NEG", False),
    "twice": (2 * x_s, "OP_TWICE", False),
    "sq": (x_s**2, "OP_SQ", False),
    "sqrt": (ca.sqrt(x_s), "OP_SQRT", True),
    "inv": (1 / x_s, "OP_INV", False),
    "fabs": (ca.fabs(x_s), "OP_FABS", False),
    "sin": (ca.sin(x_s), "OP_SIN", False),
    "cos": (ca.cos(x_s), "OP_COS", False),
    "tan": (ca.tan(x_s), "OP_TAN", False),
    "exp": (ca.exp(ca.fmin(x_s, 700.0)), "OP_EXP", False),
    "log": (ca.log(x_s), "OP_LOG", True),
    "atan": (ca.atan(x_s), "OP_ATAN", False),
    "constpow_int": (ca.constpow(x_s, 3), "OP_MUL", False),  # CasADi expands x**3
    "constpow_negint": (ca.constpow(x_s, -2), "OP_INV", False),
    "constpow_real": (x_s**2.5, "OP_CONSTPOW", True),
    "constpow_negreal": (x_s**-0.7, "OP_CONSTPOW", True),
}
BINARY_CASES = {
    "add": (x_s + y_s, "OP_ADD", False),
    "sub": (x_s - y_s, "OP_SUB", False),
    "mul": (x_s * y_s, "OP_MUL", False),
    "div": (x_s / y_s, "OP_DIV", False),
    "fmin": (ca.fmin(x_s, y_s), "OP_FMIN", False),
    "fmax": (ca.fmax(x_s, y_s), "OP_FMAX", False),
    "atan2": (ca.atan2(y_s, x_s), "OP_ATAN2", False),
    "pow": (x_s**(y_s / 1e300), "OP_POW", True),
    "if_else": (ca.if_else(x_s < y_s, x_s, 2 * y_s), "OP_IF_ELSE_ZERO", False),
    "copysign": (ca.copysign(x_s, y_s), "OP_COPYSIGN", False),
}

_settings = settings(max_examples=25, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("name", sorted(UNARY_CASES))
@_settings
@given(data=st.data())
def test_unary_enclosure_is_sound(name, data):
    expr, op, positive = UNARY_CASES[name]
    f = ca.Function(name, [x_s], [expr])
    assert op in ops_of(f)
    lo, hi, pts = data.draw(boxes(1, positive=positive))
    assert soundness_violations(f, lo, hi, pts) == []


@pytest.mark.parametrize("name", sorted(BINARY_CASES))
@_settings
@given(data=st.data())
def test_binary_enclosure_is_sound(name, data):
    expr, op, positive = BINARY_CASES[name]
    f = ca.Function(name, [x_s, y_s], [expr])
    assert op in ops_of(f)
    lo, hi, pts = data.draw(boxes(2, positive=positive))
    assert soundness_violations(f, lo, hi, pts) == []


@settings(max_examples=60, deadline=None)
@given(c=_centres, w=_widths, n=st.sampled_from([-5, -4, -1, 0, 1, 2, 3, 6, 7]))
def test_integer_power_enclosure_is_sound(c, w, n):
    # CasADi expands integer powers into sq/mul, so the integer CONSTPOW path is checked here
    lo, hi = c, c + w
    el, eh = itv_scalar._constpow(float(n))(np.array([lo]), np.array([hi]))
    for x in (lo, hi, 0.5 * lo + 0.5 * hi):
        if x == 0 and n < 0:
            continue
        with decimal.localcontext() as ctx:
            ctx.prec, ctx.Emin, ctx.Emax = 60, decimal.MIN_EMIN, decimal.MAX_EMAX
            r = Decimal(1) if n == 0 else Decimal(float(x)) ** n  # C: pow(0, 0) = 1
            assert Decimal(float(el[0])) <= r <= Decimal(float(eh[0]))


@pytest.mark.parametrize("p", [2.0**31 + 1, 2.0**31 + 2, -(2.0**31 + 1), 2.0**31, 2.0**53 + 2,
                               1e300, -1e300])
def test_integer_power_of_any_size_is_sound_for_negative_x(p):
    # an integer-valued exponent >= 2**31 is still an integer power: (-1)**p = +-1 by parity
    n = int(p)
    f = ca.Function("big_pow", [x_s], [ca.constpow(x_s, p)])
    assert "OP_CONSTPOW" in ops_of(f)
    assert float(f(-1.0)) == (-1.0) ** (n % 2)  # CasADi's own value at x = -1
    lo, hi = IntervalFunction(f).enclose(np.array([[-2.0], [-1.0], [-1.0]]),
                                         np.array([[0.5], [-1.0], [-0.5]]))
    sign = -1 if n % 2 else 1
    assert lo[0, 0] <= sign <= hi[0, 0] and lo[1, 0] <= sign <= hi[1, 0]
    # on [-1, -0.5] the exact values (-1)^n ... (-0.5)^n keep the sign of the parity
    with decimal.localcontext() as ctx:
        ctx.prec, ctx.Emin, ctx.Emax = 60, decimal.MIN_EMIN, decimal.MAX_EMAX
        if abs(n) < 2**32:
            for x in (Decimal(-1), Decimal("-0.75"), Decimal("-0.5")):
                r = x ** n
                assert Decimal(float(lo[2, 0])) <= r <= Decimal(float(hi[2, 0]))
    if n > 0:  # (the libm margin adds 2**-1060 to an upper end of -0)
        assert (hi[2, 0] <= 2.0**-1000) if sign < 0 else (lo[2, 0] >= 0.0)


def _robot_like():
    q = ca.SX.sym("q", 3)
    c1, s1, c12 = ca.cos(q[0]), ca.sin(q[0]), ca.cos(q[0] + q[1])
    m11 = 2.1 + 0.8 * ca.cos(q[1]) + 0.3 * c12 * ca.cos(q[2]) + 0.05 * s1**2
    e = ca.vertcat(m11, 0.7 * c1 + 0.4 * c12 - 0.2 * ca.sin(q[2]) * s1,
                   ca.sqrt(1.5 + ca.sin(q[2]) * ca.cos(q[1])) / (2 + c12))
    return ca.Function("robot_like", [q], [e], {"cse": True})


@settings(max_examples=30, deadline=None)
@given(c=st.lists(st.floats(-7, 7), min_size=3, max_size=3),
       w=st.floats(0, 0.5), frac=st.lists(st.floats(0, 1), min_size=3, max_size=3))
def test_composed_function_natural_and_centred_are_sound(c, w, frac):
    f = _robot_like()
    lo = np.array([c])
    hi = lo + w
    pts = lo + np.array([frac]) * w
    assert soundness_violations(f, lo, hi, pts) == []
    assert soundness_violations(f, lo, hi, pts, centered=True) == []


def test_level_and_instruction_executors_agree_bitwise():
    """The level-by-level executor (small batches) and CasADi's instruction order (large
    ones) give the same bits, including empty results, infinities and atan2 cuts."""
    q = ca.SX.sym("q", 3)
    odd = ca.vertcat(ca.atan2(q[0], q[1]), ca.sqrt(q[2]) / q[0], ca.log(q[1]) * q[2] ** 3,
                     ca.fmax(q[0], ca.sin(q[1] * q[2])), ca.tan(q[2]) - ca.exp(q[0]) ** 2.5)
    rng = np.random.default_rng(3)
    lo = rng.uniform(-3, 3, (300, 3))
    hi = lo + rng.choice([0.0, 1e-3, 0.5, 4.0], (300, 3))
    hi[::7, 0] = np.inf                                    # unbounded ends
    for f in (_robot_like(), ca.Function("odd", [q], [odd], {"cse": True})):
        g = IntervalFunction(f)
        levels, program = g._run_levels(lo, hi), g._run_program(lo, hi)
        for a, b in zip(levels, program, strict=True):
            assert np.array_equal(a, b, equal_nan=True)
        # enclose picks the executor by batch size: same bits either way
        np.testing.assert_array_equal(g.enclose(lo[:5], hi[:5])[1], program[1][:5])
    # the last function ("odd") has empty results, infinite ends and atan2 cuts
    assert np.isnan(levels[0]).any() and np.isinf(levels[1]).any()
    assert levels[2].any() and not levels[2].all()


def test_centred_form_is_tighter_on_small_boxes():
    # f = 1 + 0.3 q2 exactly, written with dependencies that the natural form cannot see
    q = ca.SX.sym("q", 3)
    e = ca.sin(q[0])**2 + ca.cos(q[0])**2 + (q[1] - q[2]) * (q[1] + q[2]) - q[1]**2 \
        + q[2]**2 + 0.3 * q[2]
    f = ca.Function("dep", [q], [e], {"cse": True})
    g = IntervalFunction(f)
    rng = np.random.default_rng(3)
    lo = rng.uniform(-3, 3, (200, 3))
    hi = lo + 1e-3
    nl, nh = g.enclose(lo, hi)
    cl, ch = g.enclose_centered(lo, hi)
    assert (cl >= nl).all() and (ch <= nh).all()
    # natural width O(w) from the dependencies; centred 0.3 w + O(w^2)
    assert np.mean(ch - cl) < 0.5 * np.mean(nh - nl)
    assert np.all(ch - cl <= 0.3e-3 * (1 + 1e-3) + 1e-4)
    exact_lo, exact_hi = 1 + 0.3 * lo[:, 2], 1 + 0.3 * hi[:, 2]
    assert (cl[:, 0] <= exact_lo).all() and (exact_hi <= ch[:, 0]).all()
    assert soundness_violations(f, lo[:20], hi[:20], lo[:20] + 0.5e-3, centered=True) == []


def test_centred_form_in_blocks_is_bitwise_the_same(monkeypatch):
    """Large batches of the centred form run block by block with the same result."""
    f = _robot_like()
    g = IntervalFunction(f)
    rng = np.random.default_rng(5)
    lo = rng.uniform(-2, 2, (601, 3))
    hi = lo + rng.uniform(0, 0.2, (601, 3))
    whole = g.enclose_centered_smear(lo, hi)
    monkeypatch.setattr(IntervalFunction, "_CENTRED_BLOCK", 7 * g.n_out * g.n_in)
    blocks = g.enclose_centered_smear(lo, hi)        # 86 blocks of 7 boxes
    for a, b in zip(whole, blocks, strict=True):
        np.testing.assert_array_equal(a, b)


def test_enclosure_tight_at_points():
    f = _robot_like()
    x = np.array([[0.3, -1.2, 2.0]])
    lo, hi = IntervalFunction(f).enclose(x, x)
    v = np.asarray(f(x[0])).ravel()
    assert np.all(hi[0] - lo[0] <= 1e-12 * np.maximum(1.0, np.abs(v)))


def test_sin_cos_extrema_and_wide_boxes():
    f = ca.Function("sc", [x_s], [ca.vertcat(ca.sin(x_s), ca.cos(x_s))])
    g = IntervalFunction(f)
    lo, hi = g.enclose(np.array([[1.5], [3.0], [0.0], [-100.0]]),
                       np.array([[1.7], [3.2], [0.1], [100.0]]))
    assert hi[0, 0] == 1.0 and lo[1, 1] == -1.0  # pi/2 and pi inside
    assert lo[2, 0] <= 0.0 <= hi[2, 0] and hi[2, 0] < 0.1
    np.testing.assert_array_equal(lo[3], [-1.0, -1.0])
    np.testing.assert_array_equal(hi[3], [1.0, 1.0])


def test_division_by_interval_containing_zero_is_whole_line():
    f = ca.Function("d", [x_s, y_s], [x_s / y_s])
    lo, hi = IntervalFunction(f).enclose(np.array([[1.0, -1.0]]), np.array([[2.0, 1.0]]))
    assert lo[0, 0] == -np.inf and hi[0, 0] == np.inf


def test_domain_outside_gives_empty():
    f = ca.Function("s", [x_s], [ca.sqrt(x_s)])
    lo, hi = IntervalFunction(f).enclose(np.array([[-2.0], [-1.0]]), np.array([[-1.0], [4.0]]))
    assert np.isnan(lo[0, 0]) and np.isnan(hi[0, 0])
    assert lo[1, 0] == 0.0 and 2.0 <= hi[1, 0] < 2.0 + 1e-12


def test_unsupported_operation_raises():
    f = ca.Function("e", [x_s], [ca.erf(x_s)])
    with pytest.raises(UnsupportedOperationError, match="OP_ERF"):
        IntervalFunction(f)


def test_non_sx_function_and_bad_boxes_raise():
    xm = ca.MX.sym("x")
    with pytest.raises(IntervalError, match="SX casadi.Function is required"):
        IntervalFunction(ca.Function("m", [xm], [ca.sin(xm)]))
    g = IntervalFunction(ca.Function("s", [x_s], [ca.sin(x_s)]))
    with pytest.raises(IntervalError, match=r"boxes of shape \(n_boxes, 1\)"):
        g.enclose(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(IntervalError, match="lo <= hi"):
        g.enclose(np.ones((1, 1)), np.zeros((1, 1)))


# ----------------------------------------------------------------------------- mutation
def _shrunk(op):
    def mutated(*args):
        lo, hi = op(*args)
        return np.nextafter(lo, np.inf), np.nextafter(hi, -np.inf)

    return mutated


def test_mutation_one_ulp_inward_is_detected(monkeypatch):
    f = ca.Function("m", [x_s, y_s], [x_s * y_s])
    pts = np.array([[0.1, 0.3], [1.0 / 3.0, 7.1]])  # products not representable
    assert soundness_violations(f, pts, pts, pts) == []
    monkeypatch.setitem(itv_opcodes._BINARY, ca.OP_MUL, _shrunk(itv_opcodes._BINARY[ca.OP_MUL]))
    assert len(soundness_violations(f, pts, pts, pts)) == 2


def test_mutation_of_libm_margin_is_detected(monkeypatch):
    f = ca.Function("s", [x_s], [ca.sin(x_s)])
    pts = np.array([[0.7], [2.5], [1e4 + 0.1]])
    assert soundness_violations(f, pts, pts, pts) == []

    def tight_sin(al, ah):  # no libm margin: 1 ulp around the rounded value, shrunk 1 ulp
        v = np.sin(al)
        return np.nextafter(v, np.inf), np.nextafter(v, -np.inf)

    monkeypatch.setitem(itv_opcodes._UNARY, ca.OP_SIN, tight_sin)
    assert len(soundness_violations(f, pts, pts, pts)) == 3


# ----------------------------------------------------------------------------- matrices
def _sample_matrices(lo, hi, rng, k):
    return lo + rng.uniform(size=(k,) + lo.shape) * (hi - lo)


def test_norm2_upper_bounds_sampled_and_is_tight_on_points():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(20, 3, 4))
    lo, hi = c - 0.05, c + 0.05
    ub = norm2_upper(lo, hi)
    samples = _sample_matrices(lo, hi, rng, 300)
    sampled = np.linalg.norm(samples, 2, axis=(-2, -1)).max(axis=0)
    assert (sampled <= ub).all()
    assert (ub <= sampled + 2 * np.sqrt(12) * 0.05).all()  # ||A_c|| + ||Delta||_F
    pt = norm2_upper(c, c)
    exact = np.linalg.norm(c, 2, axis=(-2, -1))
    assert (pt >= exact).all() and (pt <= exact * (1 + 1e-12)).all()


_FLOATS = st.one_of(
    st.floats(-1e150, 1e150, allow_nan=False, allow_infinity=False),
    st.floats(-1e-300, 1e-300, allow_nan=False, allow_infinity=False),
    st.sampled_from([1.0 + 1.41 * 2.0**-27, 3.0 - 2.0**-51, 5e-324, 0.0]))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.lists(_FLOATS, min_size=6, max_size=6), min_size=1, max_size=40))
def test_vec_norm2_upper_is_above_the_exact_norm(rows):
    """The bound squared is at least the exact sum of squares (rationals), along either
    axis bitwise alike, and within a few ulps of the float norm: vectors with subnormal
    entries, entries whose squares round down by nearly half an ulp, and large ones."""
    v = np.array(rows)
    ub = vec_norm2_upper(v)
    assert np.array_equal(ub, vec_norm2_upper(v.T.copy(), axis=0))
    for row, bound in zip(v, ub, strict=True):
        assert Fraction(float(bound)) ** 2 >= sum(Fraction(float(x)) ** 2 for x in row)
        assert bound <= np.linalg.norm(row) * (1 + 1e-14) + 1e-160


def test_inv_norm2_upper_2x2_closed_form():
    # A = [[a, b], [b', d]]: ||A^-1||_2 = 1 / sigma_min, sigma_min^2 = (s - sqrt(s^2 - 4 det^2))/2
    rng = np.random.default_rng(1)
    c = rng.normal(size=(30, 2, 2)) + 2 * np.eye(2)
    lo, hi = c - 1e-3, c + 1e-3
    ub = inv_norm2_upper(lo, hi)
    s = np.sum(c**2, axis=(1, 2))
    det = np.linalg.det(c)
    closed = 1 / np.sqrt((s - np.sqrt(s**2 - 4 * det**2)) / 2)
    assert (closed <= ub).all()
    samples = _sample_matrices(lo, hi, rng, 200)
    sampled = (1 / np.linalg.svd(samples, compute_uv=False)[..., -1]).max(axis=0)
    assert (sampled <= ub).all()
    finite = np.isfinite(ub)
    assert finite.sum() >= 25
    assert (ub[finite] <= closed[finite] * 1.2).all()
    sing = np.array([[[1.0, 2.0], [1.0, 2.0]]])
    assert inv_norm2_upper(sing - 0.1, sing + 0.1)[0] == np.inf


def test_sym_eig_bounds_contain_sampled_eigenvalues():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(15, 4, 4))
    c = a + np.swapaxes(a, 1, 2)
    lo, hi = c - 0.02, c + 0.02
    el, eh = sym_eig_bounds(lo, hi)
    samples = _sample_matrices(lo, hi, rng, 200)
    samples = 0.5 * (samples + np.swapaxes(samples, -1, -2))
    ev = np.linalg.eigvalsh(samples)
    assert (ev >= el).all() and (ev <= eh).all()
    assert (eh - el <= 2 * 4 * 0.02 + 1e-9).all()  # Weyl with ||Delta||_2 <= 4 * 0.02
    pl, ph = sym_eig_bounds(c, c)
    exact = np.linalg.eigvalsh(c)
    assert (pl <= exact).all() and (exact <= ph).all() and (ph - pl < 1e-12).all()


# exact eigenvalue counts: the characteristic polynomial of a float matrix in rationals
# (Faddeev-LeVerrier), then Descartes' rule of signs, which is exact for a polynomial whose
# roots are all real (a symmetric matrix); independent of LAPACK and of rounding.
def _charpoly(a: np.ndarray) -> list[Fraction]:
    """Coefficients of det(t I - A), highest degree first, in exact rationals."""
    n = a.shape[0]
    m = [[Fraction(float(x)) for x in row] for row in a]
    coeffs = [Fraction(1)]
    mk = [[Fraction(0)] * n for _ in range(n)]
    for k in range(1, n + 1):
        for i in range(n):
            mk[i][i] += coeffs[-1]
        am = [[sum(m[i][p] * mk[p][j] for p in range(n)) for j in range(n)] for i in range(n)]
        coeffs.append(-sum(am[i][i] for i in range(n)) / k)
        mk = am
    return coeffs


def _roots_above(coeffs: list[Fraction], x: float) -> tuple[int, int]:
    """(number of roots > x, number of roots == x) of a real-rooted polynomial."""
    q = list(reversed(coeffs))  # q[k] is the coefficient of t^k
    xf = Fraction(float(x))
    n = len(q) - 1
    for i in range(n):  # Taylor shift: q(t) -> q(t + x)
        for k in range(n - 1, i - 1, -1):
            q[k] += xf * q[k + 1]
    zeros = next(k for k, c in enumerate(q) if c != 0)
    signs = [c > 0 for c in q[zeros:] if c != 0]
    return sum(s != t for s, t in zip(signs[:-1], signs[1:], strict=True)), zeros


def _exact_violations(lam_lo: np.ndarray, lam_hi: np.ndarray, a: np.ndarray) -> int:
    """Number of i with lambda_i(a) outside [lam_lo[i], lam_hi[i]] (ascending order)."""
    n = a.shape[0]
    p = _charpoly(a)
    bad = 0
    for i in range(n):
        above, equal = _roots_above(p, lam_lo[i])
        bad += n - above - equal > i  # more than i eigenvalues below lam_lo[i]
        above, _ = _roots_above(p, lam_hi[i])
        bad += above > n - 1 - i  # more than n-1-i eigenvalues above lam_hi[i]
    return bad


def _box_members(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator, k: int
                 ) -> list[np.ndarray]:
    """Symmetric members of a box: the corners lo and hi (symmetrised) and k random ones."""
    ls, hs = itv_matrix._symmetrised(lo[None], hi[None])
    ls, hs = ls[0], hs[0]
    out = [ls, hs]
    for _ in range(k):
        u = rng.uniform(size=lo.shape)
        u = np.where(rng.uniform(size=lo.shape) < 0.3, np.round(u), u)
        u = np.triu(u) + np.triu(u, 1).T
        out.append(np.clip(ls + u * (hs - ls), ls, hs))
    return out


def _old_bounds(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ls, hs = itv_matrix._symmetrised(lo, hi)
    return itv_matrix._weyl_eig_bounds(ls, hs, itv_matrix._rotated(ls, hs))


@st.composite
def _interval_sym_boxes(draw):
    """Random interval boxes around Q diag(w) Q^T with clustered (near-degenerate) w."""
    n = draw(st.integers(2, 6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = 10.0 ** draw(st.floats(-3, 3))
    cluster = 10.0 ** draw(st.floats(-14, 0))
    base = rng.normal(size=n) * scale
    w = np.where(rng.uniform(size=n) < 0.5, base[0] + cluster * rng.normal(size=n), base)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    c = (q * w) @ q.T
    c = 0.5 * (c + c.T)
    width = scale * 10.0 ** draw(st.floats(-15, 0))
    lo = c - width * rng.uniform(size=(n, n))
    hi = c + width * rng.uniform(size=(n, n))
    return lo, hi, rng


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_interval_sym_boxes())
def test_sym_eig_bounds_contain_exact_eigenvalues_and_beat_weyl(box):
    lo, hi, rng = box
    el, eh = sym_eig_bounds(lo[None], hi[None])
    ol, oh = _old_bounds(lo[None], hi[None])
    assert (el >= ol).all() and (eh <= oh).all()
    assert (el <= eh).all()
    for a in _box_members(lo, hi, rng, 4):
        assert _exact_violations(el[0], eh[0], a) == 0


def test_sym_eig_bounds_diagonal_box_closed_form_and_mutation():
    # diag(d) +- diag(w): the eigenvalue sets are exactly [d_i - w_i, d_i + w_i] (separated);
    # the Weyl bound has half-width max(w) (clipped by the global Gershgorin range at the
    # ends of the spectrum), the rotated one w_i
    d = np.array([0.18, 1.3, 4.0, 8.0])
    w = np.array([1e-4, 3e-3, 0.05, 0.2])
    lo, hi = np.diag(d - w)[None], np.diag(d + w)[None]
    el, eh = sym_eig_bounds(lo, hi)
    ol, oh = _old_bounds(lo, hi)
    assert np.allclose((oh[0] - ol[0])[1:3], 2 * w.max(), rtol=1e-12)
    assert (el[0] <= d - w).all() and (eh[0] >= d + w).all()
    assert np.allclose(el[0], d - w, rtol=1e-13) and np.allclose(eh[0], d + w, rtol=1e-13)
    corners = [lo[0], hi[0]]
    assert sum(_exact_violations(el[0], eh[0], a) for a in corners) == 0
    # shrinking either end by a relative 1e-12 puts a corner's eigenvalue outside
    assert sum(_exact_violations(el[0] * (1 + 1e-12), eh[0], a) for a in corners) == 4
    assert sum(_exact_violations(el[0], eh[0] * (1 - 1e-12), a) for a in corners) == 4


def test_sym_eig_bounds_rotated_point_matrix_mutation():
    # a point matrix with a near-degenerate pair: bounds are a few ulp wide, and moving
    # the lower ends up by 1e-12 relative is caught by the exact count
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    c = (q * np.array([0.17965, 0.17965 + 1e-9, 1.0, 3.0, 7.7])) @ q.T
    c = 0.5 * (c + c.T)
    el, eh = sym_eig_bounds(c[None], c[None])
    assert _exact_violations(el[0], eh[0], c) == 0
    assert (eh - el < 1e-12).all()
    assert _exact_violations(el[0] + 1e-12 * np.abs(el[0]), eh[0], c) >= 1
    assert _exact_violations(el[0], eh[0] - 1e-12 * np.abs(eh[0]), c) >= 1


def test_enclose_matrix_dense_layout():
    q = ca.SX.sym("q", 2)
    m = ca.SX(2, 2)
    m[0, 0] = ca.cos(q[0])
    m[1, 0] = q[1]
    m[1, 1] = ca.sin(q[1])
    f = ca.Function("m", [q], [m])
    x = np.array([[0.4, 1.1]])
    lo, hi = enclose_matrix(f, x, x)
    dense = np.asarray(ca.DM(f(x[0])).full())
    assert lo.shape == (1, 2, 2)
    assert (lo[0] <= dense).all() and (dense <= hi[0]).all()
    assert lo[0, 0, 1] == 0.0 == hi[0, 0, 1]
