"""Mutation tests of the scalar enclosures: the soundness checks must catch each mutant.

Each test replaces one rule of :mod:`robocert.certifier.interval.scalar`,
:mod:`~robocert.certifier.interval.logic`, :mod:`~robocert.certifier.interval.opcodes` or
:mod:`~robocert.certifier.interval.function` at run time (``monkeypatch``) and asserts that
:func:`tests.test_interval_soundness.op_violations` (200-bit arb reference) finds an input
where the mutated enclosure misses the exact value:

* every scalar operation: its lower end moved up by one ulp, its upper end moved down by
  one ulp (``np.nextafter``);
* each guard removed or made strict: ``0 * inf = 0``, the ``atan2`` branch cut (in the
  operation and in the centred form), the ``if_else`` ambiguity, the discontinuity check of
  the centred form, division by an interval holding 0 and its ``inf / inf`` corners, the
  negative part of ``sqrt``, the trigonometric extremum and pole search and its
  large-argument fallback, the domain clip of the monotone functions, the libm margin,
  integer powers of negative numbers, the ``0 in X`` test of ``|x|``, ``x**2``, ``cosh``
  and ``hypot``, ``copysign`` and the logic rules.

Mutants that survive, and why they are sound:

* One-ulp shrinks of an end that carries the libm margin (``2**-44`` relative plus
  ``2**-1060``, 256 ulp, of every ``exp, log, sin, ...`` value): on a finite interval inside
  the domain the end is about 256 ulp outside the exact image, so a one-ulp shrink is still
  sound and no input can show otherwise.  Every operation's shrink is nevertheless caught,
  at an end the enclosure makes exact: a range end (``asin(1) <= pi/2``, ``tanh -> 1``,
  ``cosh(0) = 1``, ``expm1 -> -1``, ``exp, pow >= 0``), an overflow to inf
  (``exp(710) > MAX``), a limit at a pole or at an infinite end of the interval
  (``log -> -inf`` at 0, ``sinh -> inf``), or an exact operation (``sign, floor, ceil``, the
  comparisons, ``+ - * /``).  Removing the margin altogether is caught for every libm
  operation (:func:`test_libm_margin_removed_is_detected`).
* ``x**-2``, lower end: it is ``1 / h`` with ``h`` the upper end of ``x**2``, which comes
  from ``np.power`` and carries the libm margin, so it is about 256 ulp below the exact
  value; where the division meets 0 or inf (``1 / inf = 0``, ``1 / [0, b]`` is the whole
  line) the end lies below a positive image, so the one-ulp step is slack there too.
* ``atan2``: the cut test made strict in ``x`` (``xl < 0``) or in ``yl`` (``yl < 0``).  A box
  with ``x >= 0`` touching the origin has every angle between those of its corners, and a
  box with ``y >= 0`` attains ``pi`` at its corner ``(xl, 0)``, so the corner hull is
  still an enclosure; the non-strict test is only conservative.
* ``sin``/``cos``: the margin ``1e-9`` on ``x / pi`` set to 0.  An extremum missed by the
  float error of ``x / pi`` (at most about ``2e-10`` for ``|x| <= 2**20``) lies within
  ``1e-9`` of an end, where the function differs from its extreme value by about
  ``1e-18``, far inside the libm margin of the end value.
* ``sin``/``cos``: the whole range for intervals of width 6 or more removed.  The
  extremum search tests the integers ``n0 = ceil(u_lo)`` and ``n0 + 1``: an interval
  ``[u_lo, u_hi]`` shorter than 2 holds no other integer, and a longer one holds both,
  so both parities, and the search alone already gives ``[-1, 1]``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from flint import arb

import robocert.certifier.interval.function as itv_function
import robocert.certifier.interval.logic as itv_logic
import robocert.certifier.interval.opcodes as itv_opcodes
import robocert.certifier.interval.scalar as itv_scalar
from robocert.certifier.interval import (
    IntervalFunction,
)
from tests.test_interval_soundness import OPS, op_violations

# ----------------------------------------------------------------------------- scalar ops
#: (operation, side) one-ulp shrinks that are sound (module docstring)
SOUND_SHRINKS = {("CONSTPOW(-2.0)", "lo")}


def _code(name: str) -> int:
    return getattr(ca, "OP_" + name)


def _replace(monkeypatch, name: str, mutant) -> None:
    """Install ``mutant(original)`` as the enclosure of operation ``name``."""
    if name.startswith("CONSTPOW"):
        orig = itv_scalar._constpow
        monkeypatch.setattr(itv_scalar, "_constpow", lambda p: mutant(orig(p)))
        return
    code = _code(name)
    table = itv_opcodes._UNARY if code in itv_opcodes._UNARY else itv_opcodes._BINARY
    monkeypatch.setitem(table, code, mutant(table[code]))


def _shrink(side: str):
    def wrap(fn):
        def mutated(*args):
            lo, hi = (np.asarray(v, dtype=float) for v in fn(*args))
            if side == "lo":
                return np.nextafter(lo, np.inf), hi
            return lo, np.nextafter(hi, -np.inf)

        return mutated

    return wrap


@pytest.mark.parametrize("side", ["lo", "hi"])
@pytest.mark.parametrize("name", sorted(OPS))
def test_one_ulp_shrink_is_detected(monkeypatch, name, side):
    _replace(monkeypatch, name, _shrink(side))
    found = op_violations(name, stop_after=1)
    if (name, side) in SOUND_SHRINKS:
        assert found == []
    else:
        assert found, f"one-ulp shrink of the {side} end of {name} not detected"


_LIBM_OPS = ["SIN", "COS", "TAN", "EXP", "LOG", "EXPM1", "LOG1P", "ATAN", "ASIN", "ACOS",
             "SINH", "COSH", "TANH", "ASINH", "ACOSH", "ATANH", "ATAN2", "HYPOT", "POW",
             "CONSTPOW(0.5)", "CONSTPOW(3.0)", "CONSTPOW(-0.7)", "CONSTPOW(2147483649.0)"]


@pytest.mark.parametrize("name", _LIBM_OPS)
def test_libm_margin_removed_is_detected(monkeypatch, name):
    monkeypatch.setattr(itv_scalar, "_lib_dn", lambda v: v)
    monkeypatch.setattr(itv_scalar, "_lib_up", lambda v: v)
    assert op_violations(name, stop_after=1)


def _mul_without_zero_times_inf(al, ah, bl, bh):
    lo, hi = itv_scalar._hull4(al * bl, al * bh, ah * bl, ah * bh)
    return itv_scalar._dn(lo), itv_scalar._up(hi)


def _div_strict_zero(al, ah, bl, bh):
    with np.errstate(all="ignore"):
        lo, hi = itv_scalar._hull4(al / bl, al / bh, ah / bl, ah / bh)
    zero = (bl < 0) & (bh > 0)
    return (np.where(zero, -np.inf, itv_scalar._dn(lo)),
            np.where(zero, np.inf, itv_scalar._up(hi)))


def _div_nan_corners_kept(al, ah, bl, bh):
    with np.errstate(all="ignore"):
        lo, hi = itv_scalar._hull4(al / bl, al / bh, ah / bl, ah / bh)
    zero = (bl <= 0) & (bh >= 0)
    return (np.where(zero, -np.inf, itv_scalar._dn(lo)),
            np.where(zero, np.inf, itv_scalar._up(hi)))


def _sqrt_unclipped(al, ah):
    with np.errstate(invalid="ignore"):
        return np.maximum(itv_scalar._dn(np.sqrt(al)), 0.0), itv_scalar._up(np.sqrt(ah))


def _trig_without_width_guard(fun, shift):
    def op(al, ah):
        v1, v2 = fun(al), fun(ah)
        lo = np.minimum(itv_scalar._lib_dn(v1), itv_scalar._lib_dn(v2))
        hi = np.maximum(itv_scalar._lib_up(v1), itv_scalar._lib_up(v2))
        even, odd = itv_scalar._parity_hits(al / np.pi - shift, ah / np.pi - shift)
        big = (np.abs(al) > itv_scalar._TRIG_MAX) | (np.abs(ah) > itv_scalar._TRIG_MAX)
        return (np.where(odd | big, -1.0, np.maximum(lo, -1.0)),
                np.where(even | big, 1.0, np.minimum(hi, 1.0)))

    return op


def _if_else_one_branch(cl, ch, xl, xh):
    nz, z = itv_logic._nonzero(cl, ch)
    return np.where(z, 0.0, xl), np.where(z, 0.0, xh)


def _copysign_no_ambiguity(xl, xh, yl, yh):
    mig, mag = itv_scalar._mig_mag(xl, xh)
    return np.where(yh < 0, -mag, mig), np.where(yh < 0, -mig, mag)


def _mig_mag_no_zero(al, ah):
    aal, aah = np.abs(al), np.abs(ah)
    return np.minimum(aal, aah), np.maximum(aal, aah)


def _nonzero_weak(al, ah):
    return (al >= 0) | (ah <= 0), (al == 0) & (ah == 0)


def _unclipped(fun):
    def op(al, ah):
        return itv_scalar._lib_dn(fun(al)), itv_scalar._lib_up(fun(ah))

    return op


def _tan_without_poles(al, ah):
    return itv_scalar._lib_dn(np.tan(al)), itv_scalar._lib_up(np.tan(ah))


def _hypot_mag_lower(al, ah, bl, bh):
    _, am = itv_scalar._mig_mag(al, ah)
    _, bm = itv_scalar._mig_mag(bl, bh)
    return itv_scalar._lib_dn(np.hypot(am, bm)), itv_scalar._lib_up(np.hypot(am, bm))


def _pow_without_negative_guard(al, ah, bl, bh):
    ll, lh = itv_scalar._LOG(al, ah)
    ml, mh = itv_scalar._mul(bl, bh, ll, lh)
    return itv_scalar._EXP(ml, mh)


def _constpow_all_real(p):
    return lambda al, ah: itv_scalar._powr(al, ah, p)


def _powi_wrong_parity(al, ah, n):
    """Even powers treated as increasing (the odd rule)."""
    if n <= 0:
        return itv_scalar._powi(al, ah, n)
    return (itv_scalar._lib_dn(np.power(al, n)), itv_scalar._lib_up(np.power(ah, n)))


# (name of the mutant, operation it is checked on, how to install it)
_GUARD_MUTANTS = {
    "mul: 0 * inf rule removed": ("MUL", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_MUL, _mul_without_zero_times_inf)),
    "div: zero test strict": ("DIV", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_DIV, _div_strict_zero)),
    "div: inf / inf corners kept as NaN": ("DIV", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_DIV, _div_nan_corners_kept)),
    "sqrt: negative part not clipped": ("SQRT", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_SQRT, _sqrt_unclipped)),
    "atan2: branch cut ignored": ("ATAN2", lambda mp: mp.setattr(
        itv_scalar, "_atan2_cut", lambda yl, yh, xl, xh: np.zeros(np.shape(yl), bool))),
    "atan2: cut test strict in yh": ("ATAN2", lambda mp: mp.setattr(
        itv_scalar, "_atan2_cut", lambda yl, yh, xl, xh: (xl <= 0) & (yl <= 0) & (yh > 0))),
    "if_else: ambiguous condition returns one branch": ("IF_ELSE_ZERO", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_IF_ELSE_ZERO, _if_else_one_branch)),
    "copysign: ambiguous sign ignored": ("COPYSIGN", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_COPYSIGN, _copysign_no_ambiguity)),
    "sq: 0 in X ignored": ("SQ", lambda mp: mp.setattr(
        itv_scalar, "_mig_mag", _mig_mag_no_zero)),
    "fabs: 0 in X ignored": ("FABS", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_FABS, _mig_mag_no_zero)),
    "cosh: 0 in X ignored": ("COSH", lambda mp: mp.setattr(
        itv_scalar, "_mig_mag", _mig_mag_no_zero)),
    "hypot: lower end from the largest |x|": ("HYPOT", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_HYPOT, _hypot_mag_lower)),
    "sin: extrema search removed": ("SIN", lambda mp: mp.setattr(
        itv_scalar, "_parity_hits", lambda ul, uh: (np.zeros(np.shape(ul), bool),) * 2)),
    "cos: extrema search removed": ("COS", lambda mp: mp.setattr(
        itv_scalar, "_parity_hits", lambda ul, uh: (np.zeros(np.shape(ul), bool),) * 2)),
    "sin: large-argument fallback removed": ("SIN", lambda mp: mp.setattr(
        itv_scalar, "_TRIG_MAX", math.inf)),
    "tan: pole search removed": ("TAN", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_TAN, _tan_without_poles)),
    "asin: domain clip removed": ("ASIN", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_ASIN, _unclipped(np.arcsin))),
    "acosh: domain clip removed": ("ACOSH", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_ACOSH, _unclipped(np.arccosh))),
    "log: domain clip removed": ("LOG", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_LOG, _unclipped(np.log))),
    "pow: negative base guard removed": ("POW", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_POW, _pow_without_negative_guard)),
    "constpow: integer exponent as real power": ("CONSTPOW(3.0)", lambda mp: mp.setattr(
        itv_scalar, "_constpow", _constpow_all_real)),
    "constpow: large integer exponent as real power": ("CONSTPOW(2147483649.0)",
                                                        lambda mp: mp.setattr(
        itv_scalar, "_constpow", _constpow_all_real)),
    "constpow: even power as increasing": ("CONSTPOW(4.0)", lambda mp: mp.setattr(
        itv_scalar, "_powi", _powi_wrong_parity)),
    "and: nonzero test weak": ("AND", lambda mp: mp.setattr(
        itv_logic, "_nonzero", _nonzero_weak)),
    "not: nonzero test weak": ("NOT", lambda mp: mp.setattr(
        itv_logic, "_nonzero", _nonzero_weak)),
    "lt: strict test made weak": ("LT", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_LT,
        lambda al, ah, bl, bh: itv_logic._bool(ah <= bl, al > bh))),
    "eq: equality of ends only": ("EQ", lambda mp: mp.setitem(
        itv_opcodes._BINARY, ca.OP_EQ,
        lambda al, ah, bl, bh: itv_logic._bool(al == bl, (ah < bl) | (bh < al)))),
}
#: guard mutants that are sound (module docstring)
_SOUND_GUARD_MUTANTS = {
    "atan2: cut test strict in x": ("ATAN2", lambda mp: mp.setattr(
        itv_scalar, "_atan2_cut", lambda yl, yh, xl, xh: (xl < 0) & (yl <= 0) & (yh >= 0))),
    "atan2: cut test strict in yl": ("ATAN2", lambda mp: mp.setattr(
        itv_scalar, "_atan2_cut", lambda yl, yh, xl, xh: (xl <= 0) & (yl < 0) & (yh >= 0))),
    "sin: whole range for wide intervals removed": ("SIN", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_SIN, _trig_without_width_guard(np.sin, 0.5))),
    "cos: whole range for wide intervals removed": ("COS", lambda mp: mp.setitem(
        itv_opcodes._UNARY, ca.OP_COS, _trig_without_width_guard(np.cos, 0.0))),
    "sin: no margin on x / pi": ("SIN", lambda mp: mp.setattr(itv_scalar, "_TRIG_MARGIN", 0.0)),
    "cos: no margin on x / pi": ("COS", lambda mp: mp.setattr(itv_scalar, "_TRIG_MARGIN", 0.0)),
}


@pytest.mark.parametrize("mutant", sorted(_GUARD_MUTANTS))
def test_guard_mutant_is_detected(monkeypatch, mutant):
    name, install = _GUARD_MUTANTS[mutant]
    assert op_violations(name) == []
    install(monkeypatch)
    assert op_violations(name, stop_after=1), mutant


@pytest.mark.parametrize("mutant", sorted(_SOUND_GUARD_MUTANTS))
def test_sound_guard_mutant_survives(monkeypatch, mutant):
    name, install = _SOUND_GUARD_MUTANTS[mutant]
    install(monkeypatch)
    assert op_violations(name) == []


# ----------------------------------------------------------------------------- centred form
_x = ca.SX.sym("x")
_y = ca.SX.sym("y")


def _centred_misses(f: ca.Function, lo: np.ndarray, hi: np.ndarray, exact) -> list[str]:
    """Points of a 21-point grid of each box where the centred enclosure misses the exact
    value ``exact(point) -> arb``."""
    el, eh = IntervalFunction(f).enclose_centered(lo, hi)
    bad = []
    for b in range(lo.shape[0]):
        axes = [np.linspace(lo[b, j], hi[b, j], 21) for j in range(lo.shape[1])]
        for p in np.stack(np.meshgrid(*axes), -1).reshape(-1, lo.shape[1]):
            r = exact(p)
            if r is None:
                continue
            if not (bool(arb(float(el[b, 0])) <= r) and bool(r <= arb(float(eh[b, 0])))):
                bad.append(f"{f.name()} at {p}: {r} not in [{el[b, 0]}, {eh[b, 0]}]")
    return bad


_DISCONTINUOUS_CASES = {
    "floor": (ca.floor(_x), lambda p: arb(math.floor(p[0]))),
    "sign": (ca.sign(_x), lambda p: arb(float(np.sign(p[0])))),
    "if_else": (ca.if_else(_x < 0.25, _x, 2 + _x), lambda p: arb(p[0] if p[0] < 0.25
                                                                 else 2 + p[0])),
    "copysign": (ca.copysign(1.0, _x), lambda p: arb(1.0 if p[0] >= 0 else -1.0)),
}


@pytest.mark.parametrize("case", sorted(_DISCONTINUOUS_CASES))
def test_centred_form_discontinuity_check_mutant_is_detected(monkeypatch, case):
    expr, exact = _DISCONTINUOUS_CASES[case]
    f = ca.Function(case, [_x], [expr])
    lo, hi = np.array([[-0.5]]), np.array([[1.0]])
    assert _centred_misses(f, lo, hi, exact) == []
    monkeypatch.setattr(itv_function, "_DISCONTINUOUS", set())
    assert _centred_misses(f, lo, hi, exact)


def test_centred_form_branch_cut_check_mutant_is_detected(monkeypatch):
    f = ca.Function("angle", [ca.vertcat(_y, _x)], [ca.atan2(_y, _x)])
    lo, hi = np.array([[-1.0, -2.0]]), np.array([[0.5, -1.0]])  # centre off the cut

    def exact(p):
        return math.pi if p[0] == 0 else arb.atan2(arb(p[0]), arb(p[1]))

    assert _centred_misses(f, lo, hi, exact) == []
    monkeypatch.setattr(itv_function, "_atan2_cut",
                        lambda yl, yh, xl, xh: np.zeros(np.shape(yl), bool))
    assert _centred_misses(f, lo, hi, exact)


