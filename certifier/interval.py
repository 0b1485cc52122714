"""Sound interval enclosures of CasADi SX functions, vectorised over many boxes.

An :class:`IntervalFunction` walks the instruction list of a CasADi ``SXFunction`` once and
replays it in interval arithmetic on NumPy arrays holding the lower and upper ends of many
boxes at once (shape ``(n_boxes, n)``).  The result for every box is an interval vector that
contains the value of the function at every point of the box for which the function is
defined (set-based semantics, as in IEEE 1788).  It is the proof engine behind the bounds of
the certificates, e.g. the constant ``c_1`` of Definition 5.1 and the derivative bounds
``b_ij`` of eq. 5.18 of the Gunawardana thesis.

Backend and rounding
--------------------
Plain NumPy float64 with outward rounding.  Measured on this machine (Xeon, 2 cores) with
``benchmarks/interval_ops.py``: interval operations per second, numpy through a whole
``IntervalFunction.enclose`` call, the others as bare library calls::

    boxes    backend               add        mul        sin
    10 000   numpy (this module)   4.7e7      3.7e7      2.1e7
    10 000   crival (libival)      4.3e8      3.3e8      6.6e6
    10 000   python-flint (arb)    1.0e7      --         6.7e6
       256   numpy (this module)   1.7e7      1.1e7      5.3e6
       256   crival (libival)      1.7e7      2.0e7      5.9e6

crival is faster on long vectors of +/*, slower on sin/cos; at the batch sizes the
branch and bound uses the two are comparable, so the pure NumPy version is kept (no extra
dependency), and it reaches the targets (``max sum a_ij sin(x_i + x_j) cos(x_i)`` over
``[-pi, pi]^5`` to a 1% gap in 4.4 s, ``[-pi, pi]^6`` in 112 s).

Evaluation: the instructions are renamed into static single assignment and grouped by
dependency level; a batch of at most ``_LEVELLED_BOXES`` boxes runs one NumPy call per
(level, operation) on a block of rows, larger batches one call per instruction on CasADi's
work slots (bitwise the same result; ``benchmarks/interval_ops.py`` compares them).

Soundness argument, per class of operation:

* ``+ - * /`` and ``sqrt`` are correctly rounded by IEEE 754 (round to nearest), so moving
  each computed end one ulp outward with ``np.nextafter`` encloses the exact result.
  ``0 * inf`` at an interval end is taken as 0 (the product of a bounded interval with an
  unbounded one), as in IEEE 1788.
* ``exp, log, sin, cos, tan, atan2, pow, ...`` come from the platform libm, whose documented
  error is at most a few ulp (glibc: <= 4 ulp for every function used here).  Their results
  are widened by ``2**-44`` relative (256 ulp) plus ``2**-1060`` absolute (subnormals), a
  margin 64 times the documented error.  ``tests/test_interval.py`` checks this against a
  60-digit ``decimal`` reference.
* ``sin/cos/tan``: the end values are widened as above; interior extrema (sin/cos) or poles
  (tan) are located from ``u = x / pi`` with a margin of ``1e-9`` on ``u``, far above the
  float error of ``u`` for ``|x| <= 2**20`` (about ``2e-10``); an ambiguous case includes the
  extremum (or pole), which only widens the result.  For ``|x| > 2**20`` the result is the
  whole range ``[-1, 1]`` (``[-inf, inf]`` for tan).
* ``atan2(y, x)``: the range over a box that neither contains the origin nor touches the
  branch cut ``{x < 0, y = 0}`` is attained at its corners (the angle of a convex set not
  containing the origin is an interval with vertex ends); otherwise ``[-pi, pi]``.
* Division by an interval containing 0 returns ``[-inf, inf]`` (sound, not tight).
* An operation applied to an interval wholly outside its domain (``sqrt([-2, -1])``) returns
  ``[nan, nan]`` (empty set); partly outside, the part inside is used.

Every operation without an implementation raises
:class:`robocert.errors.UnsupportedOperationError`.

Centred (mean-value) form
-------------------------
For ``c`` in the box ``X``, ``f(X) ⊆ f(c) + J(X) (X - c)`` with ``J(X)`` the natural enclosure
of the CasADi Jacobian (mean value theorem; for the Lipschitz operations ``fabs/fmin/fmax``
the Clarke form of it, whose generalised gradients the interval derivative encloses).  It
is intersected with the natural enclosure.  Functions holding discontinuous operations
(comparisons, ``if_else``, ``sign``, ``floor``, ``ceil``, ``copysign``) use the natural
enclosure only, and so do boxes on which an ``atan2`` may cross its branch cut.

Matrix bounds
-------------
:func:`norm2_upper`, :func:`inv_norm2_upper` and :func:`sym_eig_bounds` bound spectral
quantities over interval matrices; their docstrings give the theorem each one uses.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi
import numpy as np

from robocert.errors import IntervalError, UnsupportedOperationError

__all__ = [
    "IntervalFunction",
    "enclose_matrix",
    "norm2_upper",
    "norm2_upper_nonneg",
    "inv_norm2_upper",
    "sym_eig_bounds",
]

_INF = np.inf
_REL = 2.0**-44
_TINY = 2.0**-1060
_U = 2.0**-53
_MAX = float(np.finfo(float).max)
_PI_UP = float(np.nextafter(np.pi, np.inf))
_PI_HALF_UP = float(np.nextafter(np.pi / 2, np.inf))
_TRIG_MAX = 2.0**20
_TRIG_MARGIN = 1e-9

_OP_NAMES = {getattr(casadi, k): k for k in dir(casadi) if k.startswith("OP_")}


def _dn(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -_INF)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, _INF)


def _lib_dn(v: np.ndarray) -> np.ndarray:
    """Lower end of a libm result: 256 ulp relative plus a subnormal absolute margin; an
    overflow to +inf becomes the largest float (the exact value is finite and above it)."""
    return np.minimum(v * (1.0 - _REL * np.sign(v)) - _TINY, _MAX)


def _lib_up(v: np.ndarray) -> np.ndarray:
    return np.maximum(v * (1.0 + _REL * np.sign(v)) + _TINY, -_MAX)


def _mig_mag(al: np.ndarray, ah: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest |x| over [al, ah]."""
    aal = np.abs(al)
    aah = np.abs(ah)
    mig = np.where((al <= 0) & (ah >= 0), 0.0, np.minimum(aal, aah))
    return mig, np.maximum(aal, aah)


def _empty_like(al: np.ndarray, bl: np.ndarray) -> np.ndarray:
    return np.isnan(al) | np.isnan(bl)


# ----------------------------------------------------------------------------- arithmetic
def _add(al, ah, bl, bh):
    return _dn(al + bl), _up(ah + bh)


def _sub(al, ah, bl, bh):
    return _dn(al - bh), _up(ah - bl)


def _neg(al, ah):
    return -ah, -al


def _twice(al, ah):
    return _dn(2.0 * al), _up(2.0 * ah)


def _hull4(p1, p2, p3, p4):
    lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
    hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
    return lo, hi


def _mul(al, ah, bl, bh):
    p = (al * bl, al * bh, ah * bl, ah * bh)
    lo, hi = _hull4(*p)
    if np.isnan(lo).any() or np.isnan(hi).any():
        # 0 * inf at an interval end: the product is 0 (IEEE 1788); keep NaN (empty) inputs.
        pairs = ((al, bl), (al, bh), (ah, bl), (ah, bh))
        fixed = [np.where(np.isnan(q) & ((x == 0) | (y == 0)), 0.0, q) for q, (x, y) in
                 zip(p, pairs, strict=True)]
        lo, hi = _hull4(*fixed)
        empty = _empty_like(al, bl)
        lo = np.where(empty, np.nan, lo)
        hi = np.where(empty, np.nan, hi)
    return _dn(lo), _up(hi)


def _div(al, ah, bl, bh):
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        p = (al / bl, al / bh, ah / bl, ah / bh)
    lo, hi = _hull4(*p)
    if np.isnan(lo).any() or np.isnan(hi).any():
        # inf / inf at ends: the other corners already give 0 and inf; drop the NaN corners.
        lo = np.fmin(np.fmin(p[0], p[1]), np.fmin(p[2], p[3]))
        hi = np.fmax(np.fmax(p[0], p[1]), np.fmax(p[2], p[3]))
    zero = (bl <= 0) & (bh >= 0)
    empty = _empty_like(al, bl)
    lo = np.where(zero, -_INF, _dn(lo))
    hi = np.where(zero, _INF, _up(hi))
    return np.where(empty, np.nan, lo), np.where(empty, np.nan, hi)


def _inv(al, ah):
    one = np.ones_like(al)
    return _div(one, one, al, ah)


def _sq(al, ah):
    mig, mag = _mig_mag(al, ah)
    return np.maximum(_dn(mig * mig), 0.0), _up(mag * mag)


def _sqrt(al, ah):
    with np.errstate(invalid="ignore"):
        lo = np.maximum(_dn(np.sqrt(np.maximum(al, 0.0))), 0.0)
        hi = _up(np.sqrt(ah))
    return np.where(ah < 0, np.nan, lo), hi


def _fabs(al, ah):
    return _mig_mag(al, ah)


def _fmin(al, ah, bl, bh):
    return np.minimum(al, bl), np.minimum(ah, bh)


def _fmax(al, ah, bl, bh):
    return np.maximum(al, bl), np.maximum(ah, bh)


# ----------------------------------------------------------------------------- elementary
def _monotone(fun: Callable[[np.ndarray], np.ndarray], dom_lo: float = -_INF,
              dom_hi: float = _INF, increasing: bool = True, rng_lo: float = -_INF,
              rng_hi: float = _INF):
    """Enclosure of a monotone libm function on [dom_lo, dom_hi], range clipped to [rng_lo,
    rng_hi] (the exact range of the function)."""

    def op(al, ah):
        xl = np.maximum(al, dom_lo)
        xh = np.minimum(ah, dom_hi)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            if increasing:
                lo, hi = _lib_dn(fun(xl)), _lib_up(fun(xh))
            else:
                lo, hi = _lib_dn(fun(xh)), _lib_up(fun(xl))
        empty = (ah < dom_lo) | (al > dom_hi)
        lo = np.maximum(lo, rng_lo)
        hi = np.minimum(hi, rng_hi)
        return np.where(empty, np.nan, lo), np.where(empty, np.nan, hi)

    return op


def _cosh(al, ah):
    mig, mag = _mig_mag(al, ah)
    with np.errstate(over="ignore"):
        return np.maximum(_lib_dn(np.cosh(mig)), 1.0), _lib_up(np.cosh(mag))


def _parity_hits(ul, uh):
    """Whether [ul, uh] (widened by the trig margin) holds an even / an odd integer."""
    ul = ul - _TRIG_MARGIN
    uh = uh + _TRIG_MARGIN
    n0 = np.ceil(ul)
    hit0 = n0 <= uh
    hit1 = n0 + 1.0 <= uh
    n0_even = np.fmod(n0, 2.0) == 0
    even = (hit0 & n0_even) | (hit1 & ~n0_even)
    odd = (hit0 & ~n0_even) | (hit1 & n0_even)
    return even, odd


def _trig(fun, shift: float):
    """sin (shift 0.5) or cos (shift 0): maxima at u - shift even, minima at u - shift odd,
    with u = x / pi."""

    def op(al, ah):
        with np.errstate(invalid="ignore"):
            v1 = fun(al)
            v2 = fun(ah)
        lo = np.minimum(_lib_dn(v1), _lib_dn(v2))
        hi = np.maximum(_lib_up(v1), _lib_up(v2))
        even, odd = _parity_hits(al / np.pi - shift, ah / np.pi - shift)
        big = (np.abs(al) > _TRIG_MAX) | (np.abs(ah) > _TRIG_MAX) | (ah - al >= 6.0)
        lo = np.where(odd | big, -1.0, np.maximum(lo, -1.0))
        hi = np.where(even | big, 1.0, np.minimum(hi, 1.0))
        return lo, hi

    return op


def _tan(al, ah):
    with np.errstate(invalid="ignore"):
        lo = _lib_dn(np.tan(al))
        hi = _lib_up(np.tan(ah))
    even, odd = _parity_hits(al / np.pi - 0.5, ah / np.pi - 0.5)
    pole = even | odd | (np.abs(al) > _TRIG_MAX) | (np.abs(ah) > _TRIG_MAX) | (ah - al >= 3.0)
    return np.where(pole, -_INF, lo), np.where(pole, _INF, hi)


def _atan2_cut(yl, yh, xl, xh):
    """Boxes containing the origin or touching the branch cut {x < 0, y = 0} of atan2."""
    return (xl <= 0) & (yl <= 0) & (yh >= 0)


def _atan2(yl, yh, xl, xh):
    c = (np.arctan2(yl, xl), np.arctan2(yl, xh), np.arctan2(yh, xl), np.arctan2(yh, xh))
    lo, hi = _hull4(*c)
    full = _atan2_cut(yl, yh, xl, xh)
    lo = np.where(full, -_PI_UP, np.maximum(_lib_dn(lo), -_PI_UP))
    hi = np.where(full, _PI_UP, np.minimum(_lib_up(hi), _PI_UP))
    return lo, hi


def _hypot(al, ah, bl, bh):
    am, aM = _mig_mag(al, ah)
    bm, bM = _mig_mag(bl, bh)
    with np.errstate(over="ignore"):
        return np.maximum(_lib_dn(np.hypot(am, bm)), 0.0), _lib_up(np.hypot(aM, bM))


def _powi(al, ah, n: int):
    """x**n for an integer n (CasADi/C semantics: defined for negative x)."""
    if n == 0:
        return np.ones_like(al), np.ones_like(ah)
    if n < 0:
        lo, hi = _powi(al, ah, -n)
        return _inv(lo, hi)
    with np.errstate(over="ignore"):
        if n % 2:
            return _lib_dn(np.power(al, n)), _lib_up(np.power(ah, n))
        mig, mag = _mig_mag(al, ah)
        return np.maximum(_lib_dn(np.power(mig, n)), 0.0), _lib_up(np.power(mag, n))


def _powr(al, ah, p: float):
    """x**p for a non-integer real p: defined for x >= 0 only."""
    xl = np.maximum(al, 0.0)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        if p > 0:
            lo, hi = np.power(xl, p), np.power(ah, p)
        else:
            lo, hi = np.power(ah, p), np.power(xl, p)
    lo = np.maximum(_lib_dn(lo), 0.0)
    hi = _lib_up(hi)
    empty = ah < 0
    return np.where(empty, np.nan, lo), np.where(empty, np.nan, hi)


def _constpow(p: float):
    if float(p).is_integer() and abs(p) < 2**31:
        n = int(p)
        return lambda al, ah: _powi(al, ah, n)
    return lambda al, ah: _powr(al, ah, p)


_LOG = _monotone(np.log, 0.0)
_EXP = _monotone(np.exp, rng_lo=0.0)


def _pow(al, ah, bl, bh):
    """x**y for interval y: exp(y log x) for x >= 0; [-inf, inf] where x may be negative."""
    ll, lh = _LOG(al, ah)
    ml, mh = _mul(bl, bh, ll, lh)
    lo, hi = _EXP(ml, mh)
    neg = al < 0
    return np.where(neg, -_INF, lo), np.where(neg, _INF, hi)


# ----------------------------------------------------------------------------- logic
def _bool(true, false):
    return np.where(true, 1.0, 0.0), np.where(false, 0.0, 1.0)


def _lt(al, ah, bl, bh):
    return _bool(ah < bl, al >= bh)


def _le(al, ah, bl, bh):
    return _bool(ah <= bl, al > bh)


def _eq(al, ah, bl, bh):
    return _bool((al == ah) & (bl == bh) & (al == bl), (ah < bl) | (bh < al))


def _ne(al, ah, bl, bh):
    return _bool((ah < bl) | (bh < al), (al == ah) & (bl == bh) & (al == bl))


def _nonzero(al, ah):
    """(surely nonzero, surely zero)."""
    return (al > 0) | (ah < 0), (al == 0) & (ah == 0)


def _not(al, ah):
    nz, z = _nonzero(al, ah)
    return _bool(z, nz)


def _and(al, ah, bl, bh):
    anz, az = _nonzero(al, ah)
    bnz, bz = _nonzero(bl, bh)
    return _bool(anz & bnz, az | bz)


def _or(al, ah, bl, bh):
    anz, az = _nonzero(al, ah)
    bnz, bz = _nonzero(bl, bh)
    return _bool(anz | bnz, az & bz)


def _if_else_zero(cl, ch, xl, xh):
    nz, z = _nonzero(cl, ch)
    lo = np.where(nz, xl, np.where(z, 0.0, np.minimum(xl, 0.0)))
    hi = np.where(nz, xh, np.where(z, 0.0, np.maximum(xh, 0.0)))
    return lo, hi


def _sign(al, ah):
    return np.sign(al), np.sign(ah)


def _floor(al, ah):
    return np.floor(al), np.floor(ah)


def _ceil(al, ah):
    return np.ceil(al), np.ceil(ah)


def _copysign(xl, xh, yl, yh):
    mig, mag = _mig_mag(xl, xh)
    lo = np.where(yl > 0, mig, np.where(yh < 0, -mag, -mag))
    hi = np.where(yl > 0, mag, np.where(yh < 0, -mig, mag))
    return lo, hi


_UNARY: dict[int, Callable] = {
    casadi.OP_NEG: _neg,
    casadi.OP_TWICE: _twice,
    casadi.OP_SQ: _sq,
    casadi.OP_SQRT: _sqrt,
    casadi.OP_INV: _inv,
    casadi.OP_FABS: _fabs,
    casadi.OP_SIN: _trig(np.sin, 0.5),
    casadi.OP_COS: _trig(np.cos, 0.0),
    casadi.OP_TAN: _tan,
    casadi.OP_EXP: _EXP,
    casadi.OP_LOG: _LOG,
    casadi.OP_EXPM1: _monotone(np.expm1, rng_lo=-1.0),
    casadi.OP_LOG1P: _monotone(np.log1p, -1.0),
    casadi.OP_ATAN: _monotone(np.arctan, rng_lo=-_PI_HALF_UP, rng_hi=_PI_HALF_UP),
    casadi.OP_ASIN: _monotone(np.arcsin, -1.0, 1.0, rng_lo=-_PI_HALF_UP, rng_hi=_PI_HALF_UP),
    casadi.OP_ACOS: _monotone(np.arccos, -1.0, 1.0, increasing=False, rng_lo=0.0,
                              rng_hi=_PI_UP),
    casadi.OP_SINH: _monotone(np.sinh),
    casadi.OP_COSH: _cosh,
    casadi.OP_TANH: _monotone(np.tanh, rng_lo=-1.0, rng_hi=1.0),
    casadi.OP_ASINH: _monotone(np.arcsinh),
    casadi.OP_ACOSH: _monotone(np.arccosh, 1.0, rng_lo=0.0),
    casadi.OP_ATANH: _monotone(np.arctanh, -1.0, 1.0),
    casadi.OP_NOT: _not,
    casadi.OP_SIGN: _sign,
    casadi.OP_FLOOR: _floor,
    casadi.OP_CEIL: _ceil,
}

_BINARY: dict[int, Callable] = {
    casadi.OP_ADD: _add,
    casadi.OP_SUB: _sub,
    casadi.OP_MUL: _mul,
    casadi.OP_DIV: _div,
    casadi.OP_FMIN: _fmin,
    casadi.OP_FMAX: _fmax,
    casadi.OP_ATAN2: _atan2,
    casadi.OP_HYPOT: _hypot,
    casadi.OP_POW: _pow,
    casadi.OP_LT: _lt,
    casadi.OP_LE: _le,
    casadi.OP_EQ: _eq,
    casadi.OP_NE: _ne,
    casadi.OP_AND: _and,
    casadi.OP_OR: _or,
    casadi.OP_IF_ELSE_ZERO: _if_else_zero,
    casadi.OP_COPYSIGN: _copysign,
}

_DISCONTINUOUS = {
    casadi.OP_LT, casadi.OP_LE, casadi.OP_EQ, casadi.OP_NE, casadi.OP_AND, casadi.OP_OR,
    casadi.OP_NOT, casadi.OP_IF_ELSE_ZERO, casadi.OP_SIGN, casadi.OP_FLOOR, casadi.OP_CEIL,
    casadi.OP_COPYSIGN,
}

_K_INPUT, _K_CONST, _K_UNARY, _K_BINARY, _K_OUTPUT, _K_ATAN2, _K_COPY = range(7)


class IntervalFunction:
    """Interval enclosure of a CasADi ``SXFunction``, vectorised over boxes.

    The inputs of ``f`` are flattened into one vector: the nonzeros of input 0 (column-major),
    then those of input 1, and so on (``n_in`` entries); the outputs likewise (``n_out``).

    Args:
        f: a CasADi ``Function`` of ``SXFunction`` type (any number of inputs and outputs).

    Raises:
        IntervalError: if ``f`` is not an SX function.
        UnsupportedOperationError: if ``f`` holds an operation with no sound enclosure here.
    """

    def __init__(self, f: casadi.Function) -> None:
        if not isinstance(f, casadi.Function) or not f.is_a("SXFunction"):
            raise IntervalError(
                f"an SX casadi.Function is required, got {type(f).__name__}"
                + (f" of class {f.class_name()}" if isinstance(f, casadi.Function) else "")
            )
        self.f = f
        in_off = np.cumsum([0] + [f.nnz_in(i) for i in range(f.n_in())])
        out_off = np.cumsum([0] + [f.nnz_out(i) for i in range(f.n_out())])
        self.n_in = int(in_off[-1])
        self.n_out = int(out_off[-1])
        self._out_off = out_off
        self.discontinuous = False
        # Static single assignment: rows 0..n_in-1 hold the inputs, then one row per
        # constant and per operation; CasADi's reused work slots map to rows as they go.
        row_of: dict[int, int] = {}
        level = [0] * self.n_in
        const_rows: list[int] = []
        const_vals: list[float] = []
        consts: dict[int, float] = {}
        ops: list[tuple[int, int, Callable, int, int, int]] = []  # level, kind, fn, a, b, out
        out_rows: dict[int, int] = {}
        # CasADi's own order and work slots, for large batches (see _run)
        self._n_work = f.sz_w()
        self._program: list[tuple] = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins = f.instruction_input(k)
            outs = f.instruction_output(k)
            if op == casadi.OP_OUTPUT:
                out_rows[int(out_off[outs[0]] + outs[1])] = row_of[ins[0]]
                self._program.append((_K_OUTPUT, None, ins[0], 0, int(out_off[outs[0]]
                                                                      + outs[1])))
                continue
            o = outs[0]
            if op == casadi.OP_INPUT:
                row_of[o] = int(in_off[ins[0]] + ins[1])
                self._program.append((_K_INPUT, None, row_of[o], 0, o))
                consts.pop(o, None)
                continue
            if op == casadi.OP_CONST:
                c = float(f.instruction_constant(k))
                row_of[o] = len(level)
                level.append(0)
                const_rows.append(row_of[o])
                const_vals.append(c)
                self._program.append((_K_CONST, c, 0, 0, o))
                consts[o] = c
                continue
            if op == casadi.OP_ASSIGN:
                row_of[o] = row_of[ins[0]]
                self._program.append((_K_COPY, None, ins[0], 0, o))
                if ins[0] in consts:
                    consts[o] = consts[ins[0]]
                else:
                    consts.pop(o, None)
                continue
            if op == casadi.OP_CONSTPOW and ins[1] in consts:
                kind, fn, args = _K_UNARY, _constpow(consts[ins[1]]), (ins[0],)
            elif op in _UNARY:
                kind, fn, args = _K_UNARY, _UNARY[op], (ins[0],)
            elif op in _BINARY or op == casadi.OP_CONSTPOW:
                fn = _pow if op == casadi.OP_CONSTPOW else _BINARY[op]
                kind = _K_ATAN2 if op == casadi.OP_ATAN2 else _K_BINARY
                args = (ins[0], ins[1])
            else:
                raise UnsupportedOperationError(_OP_NAMES.get(op, f"OP_{op}"))
            if op in _DISCONTINUOUS:
                self.discontinuous = True
            self._program.append((kind, fn, args[0], args[-1], o))
            a = row_of[args[0]]
            b = row_of[args[-1]]
            row = len(level)
            level.append(1 + max(level[a], level[b]))
            ops.append((level[row], kind, fn, a, b, row))
            row_of[o] = row
            consts.pop(o, None)
        self._n_rows = len(level)
        self._const_rows = np.array(const_rows, dtype=int)
        self._const_vals = np.array(const_vals, dtype=float)[:, None]
        self._out_index = np.array(sorted(out_rows), dtype=int)
        self._out_rows = np.array([out_rows[i] for i in self._out_index], dtype=int)
        # One step per (level, operation): every operation is elementwise, so all the
        # instructions of a level that share an operation run as one call on a block of rows.
        groups: dict[tuple[int, int, int], tuple[Callable, list[int], list[int], list[int]]] = {}
        for lev, kind, fn, a, b, row in ops:
            g = groups.setdefault((lev, kind, id(fn)), (fn, [], [], []))
            g[1].append(a)
            g[2].append(b)
            g[3].append(row)
        self._steps = [(kind, fn, np.array(a), np.array(b), np.array(r))
                       for (_, kind, _), (fn, a, b, r) in sorted(groups.items(),
                                                                 key=lambda kv: kv[0][:2])]
        self._jac: IntervalFunction | None = None

    # ------------------------------------------------------------------------- natural
    #: Batches of at most this many boxes run level by level (:meth:`_run_levels`: few
    #: NumPy calls, but every step gathers and scatters its rows); larger ones
    #: instruction by instruction in CasADi's order on its reused work slots
    #: (:meth:`_run_program`: one call per instruction, no copies). Both give bitwise the
    #: same result. ``benchmarks/interval_ops.py`` measured the crossover at about 600
    #: boxes for a function of 2 250 instructions and 2 000 for one of 100.
    _LEVELLED_BOXES = 512
    #: ... and of at most this many array elements (SSA rows x boxes, 32 MB per array).
    _LEVELLED_MAX = 1 << 22

    def _run(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lo, hi = self._check(lo, hi)
        n = lo.shape[0]
        if n <= self._LEVELLED_BOXES and n * self._n_rows <= self._LEVELLED_MAX:
            return self._run_levels(lo, hi)
        return self._run_program(lo, hi)

    def _run_levels(self, lo: np.ndarray, hi: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One NumPy call per (level, operation) on a block of SSA rows."""
        n = lo.shape[0]
        wl = np.empty((self._n_rows, n))
        wh = np.empty((self._n_rows, n))
        wl[:self.n_in] = lo.T
        wh[:self.n_in] = hi.T
        wl[self._const_rows] = self._const_vals
        wh[self._const_rows] = self._const_vals
        cut = np.zeros(n, dtype=bool)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for kind, fn, a, b, o in self._steps:
                if kind == _K_UNARY:
                    wl[o], wh[o] = fn(wl[a], wh[a])
                    continue
                al, ah, bl, bh = wl[a], wh[a], wl[b], wh[b]
                if kind == _K_ATAN2:
                    cut |= _atan2_cut(al, ah, bl, bh).any(axis=0)
                wl[o], wh[o] = fn(al, ah, bl, bh)
        outl = np.zeros((n, self.n_out))
        outh = np.zeros((n, self.n_out))
        outl[:, self._out_index] = wl[self._out_rows].T
        outh[:, self._out_index] = wh[self._out_rows].T
        return outl, outh, cut

    def _run_program(self, lo: np.ndarray, hi: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One NumPy call per instruction, on CasADi's work slots."""
        n = lo.shape[0]
        inl = np.ascontiguousarray(lo.T)
        inh = np.ascontiguousarray(hi.T)
        wl: list = [None] * self._n_work
        wh: list = [None] * self._n_work
        outl = np.zeros((self.n_out, n))
        outh = np.zeros((self.n_out, n))
        cut = np.zeros(n, dtype=bool)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for kind, fn, a, b, o in self._program:
                if kind == _K_BINARY:
                    wl[o], wh[o] = fn(wl[a], wh[a], wl[b], wh[b])
                elif kind == _K_UNARY:
                    wl[o], wh[o] = fn(wl[a], wh[a])
                elif kind == _K_INPUT:
                    wl[o], wh[o] = inl[a], inh[a]
                elif kind == _K_CONST:
                    wl[o] = wh[o] = np.full(n, fn)
                elif kind == _K_OUTPUT:
                    outl[o], outh[o] = wl[a], wh[a]
                elif kind == _K_ATAN2:
                    cut |= _atan2_cut(wl[a], wh[a], wl[b], wh[b])
                    wl[o], wh[o] = fn(wl[a], wh[a], wl[b], wh[b])
                else:
                    wl[o], wh[o] = wl[a], wh[a]
        return outl.T, outh.T, cut

    def _check(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.atleast_2d(np.asarray(lo, dtype=float))
        hi = np.atleast_2d(np.asarray(hi, dtype=float))
        if lo.shape != hi.shape or lo.ndim != 2 or lo.shape[1] != self.n_in:
            raise IntervalError(
                f"boxes of shape (n_boxes, {self.n_in}) expected for {self.f.name()}, "
                f"got {lo.shape} and {hi.shape}"
            )
        if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            raise IntervalError("boxes must satisfy lo <= hi with no NaN")
        return lo, hi

    def enclose(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Natural interval enclosure on each box.

        Args:
            lo, hi: arrays of shape (n_boxes, n_in), lower and upper ends of the boxes
                (units of the inputs of ``f``).

        Returns:
            (lo_out, hi_out) of shape (n_boxes, n_out); ``[nan, nan]`` marks an output that
            has no value on the box (an operation wholly outside its domain).
        """
        outl, outh, _ = self._run(lo, hi)
        return outl, outh

    # ------------------------------------------------------------------------- centred
    @property
    def jacobian(self) -> IntervalFunction:
        """Interval function of the Jacobian d(outputs)/d(inputs), shape (n_out, n_in)."""
        if self._jac is None:
            syms = self.f.sx_in()
            outs = self.f.call(syms)
            x = casadi.vertcat(*[s.nz[:] for s in syms])
            y = casadi.vertcat(*[o.nz[:] for o in outs])
            jac = casadi.densify(casadi.jacobian(y, x))
            jf = casadi.Function(self.f.name() + "_jac", syms, [jac], {"cse": True})
            self._jac = IntervalFunction(jf)
        return self._jac

    def enclose_centered(self, lo: np.ndarray, hi: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Mean-value enclosure ``f(c) + J(X)(X - c)``, c the box centre, intersected with
        the natural enclosure.  Same arguments and result as :meth:`enclose`."""
        lo_out, hi_out, _ = self.enclose_centered_smear(lo, hi)
        return lo_out, hi_out

    def enclose_centered_smear(self, lo: np.ndarray, hi: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`enclose_centered` plus the smear of each input on each box,
        ``max_i max|J_ij(X)| * width_j`` (shape (n_boxes, n_in); the widths when the
        centred form is not used), a good choice of coordinate to bisect."""
        nl, nh, cut = self._run(lo, hi)
        if self.discontinuous:
            lo, hi = self._check(lo, hi)
            return nl, nh, hi - lo
        lo, hi = self._check(lo, hi)
        c = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
        fl, fh, _ = self._run(c, c)
        jl, jh, _ = self.jacobian._run(lo, hi)
        n = lo.shape[0]
        # the dense Jacobian's nonzeros are column-major: (n_in, n_out) per box
        jl = jl.reshape(n, self.n_in, self.n_out).transpose(0, 2, 1)
        jh = jh.reshape(n, self.n_in, self.n_out).transpose(0, 2, 1)
        with np.errstate(invalid="ignore", over="ignore"):
            dl = _dn(lo - c)[:, None, :]
            dh = _up(hi - c)[:, None, :]
            pl, ph = _mul(jl, jh, np.broadcast_to(dl, jl.shape), np.broadcast_to(dh, jh.shape))
            for j in range(self.n_in):
                fl, fh = _add(fl, fh, pl[:, :, j], ph[:, :, j])
        bad = cut | ~np.isfinite(lo).all(axis=1) | ~np.isfinite(hi).all(axis=1)
        lo_out = np.where(bad[:, None] | np.isnan(fl), nl, np.fmax(nl, fl))
        hi_out = np.where(bad[:, None] | np.isnan(fh), nh, np.fmin(nh, fh))
        smear = np.max(np.maximum(np.abs(jl), np.abs(jh)), axis=1) * (hi - lo)
        return lo_out, hi_out, np.where(np.isnan(smear), 0.0, smear)

    # ------------------------------------------------------------------------- matrices
    def enclose_dense(self, lo: np.ndarray, hi: np.ndarray, output: int = 0,
                      centered: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure of output ``output`` as dense matrices, shape (n_boxes, rows, cols).

        Structural zeros are exact zeros.  ``centered`` selects :meth:`enclose_centered`.
        """
        el, eh = (self.enclose_centered if centered else self.enclose)(lo, hi)
        return _densify(self.f.sparsity_out(output), el, eh,
                        int(self._out_off[output]), int(self._out_off[output + 1]))


def _densify(sp: casadi.Sparsity, el: np.ndarray, eh: np.ndarray, a: int, b: int):
    n = el.shape[0]
    rows, cols = sp.size1(), sp.size2()
    r = np.asarray(sp.row(), dtype=int)
    c = np.asarray(sp.get_col(), dtype=int)
    dl = np.zeros((n, rows, cols))
    dh = np.zeros((n, rows, cols))
    dl[:, r, c] = el[:, a:b]
    dh[:, r, c] = eh[:, a:b]
    return dl, dh


def enclose_matrix(f: casadi.Function | IntervalFunction, lo: np.ndarray, hi: np.ndarray,
                   output: int = 0, centered: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Dense interval enclosure (n_boxes, rows, cols) of a matrix output of ``f`` on boxes."""
    itv = f if isinstance(f, IntervalFunction) else IntervalFunction(f)
    return itv.enclose_dense(lo, hi, output=output, centered=centered)


# ============================================================================ matrix bounds
def _gamma(k: int) -> float:
    """Upper bound of gamma_k = k u / (1 - k u) (Higham, Accuracy and Stability, 3.1)."""
    return float(_up(_up(k * _U) / _dn(1.0 - k * _U)))


def _sum_factor(k: int) -> float:
    """Factor F with exact <= F * computed, for a float sum/dot product of k non-negative
    terms (the computed value is >= (1 - gamma_k) times the exact one)."""
    return float(_up(1.0 / _dn(1.0 - _gamma(k))))


def _eta(k: int) -> float:
    """Absolute bound of underflow in k products (half a subnormal ulp each, doubled)."""
    return k * 2.0**-1073


def _matmul_up_nonneg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Entrywise upper bound of the exact product of non-negative matrices."""
    k = a.shape[-1]
    return _up(np.matmul(a, b) * _sum_factor(k) + _eta(k))


def _matmul_point(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Computed product C of point matrices and a radius R with |A B - C| <= R."""
    k = a.shape[-1]
    c = np.matmul(a, b)
    g = _gamma(k)
    r = _up(_matmul_up_nonneg(np.abs(a), np.abs(b)) * g + _eta(k))
    return c, r


def norm2_upper_nonneg(m: np.ndarray, iterations: int = 12) -> np.ndarray:
    """Upper bound of the spectral norm of non-negative matrices m (n_boxes, r, c).

    Two sound bounds, the smaller is returned:

    * Collatz-Wielandt: for a non-negative square B and any entrywise positive v,
      ``rho(B) <= max_i (B v)_i / v_i``; with ``B = m^T m`` and v from a few power
      iterations, ``||m||_2 = sqrt(rho(B))`` is bounded tightly.
    * Frobenius: ``||m||_2 <= ||m||_F``.

    Every float operation is rounded upward (Higham's gamma_k bounds for sums of
    non-negative terms), so the result is a proven bound.
    """
    m = np.asarray(m, dtype=float)
    r, c = m.shape[-2], m.shape[-1]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        fro = _up(np.sqrt(_up(np.sum(m * m, axis=(-2, -1)) * _sum_factor(r * c + 1)
                              + _eta(r * c))))
        mt = np.swapaxes(m, -1, -2)
        v = np.ones(m.shape[:-2] + (c, 1))
        for _ in range(iterations):
            v = mt @ (m @ v)
            v = v / np.maximum(v.max(axis=-2, keepdims=True), 1e-300)
        v = np.maximum(v, 1e-6)
        w = _matmul_up_nonneg(m, v)
        z = _matmul_up_nonneg(mt, w)
        rho = _up(np.max(z / v, axis=(-2, -1)))
        cw = _up(np.sqrt(rho))
    out = np.fmin(fro, cw)
    return np.where(np.isfinite(m).all(axis=(-2, -1)), out, _INF)


def norm2_upper(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper bound of ``max ||A||_2`` over interval matrices ``lo <= A <= hi``.

    The smaller of two sound bounds:

    * ``|A| <= M = max(|lo|, |hi|)`` entrywise, so ``||A|| <= ||M||`` (Lemma 2.4 of the
      Gunawardana thesis), bounded by :func:`norm2_upper_nonneg`;
    * ``A = A_c + E`` with ``|E| <= Delta``: ``||A|| <= ||A_c|| + ||Delta||``, where
      ``||A_c||^2 = lambda_max(A_c^T A_c)`` is bounded by :func:`sym_eig_bounds` applied to a
      rigorous enclosure of ``A_c^T A_c`` (tight for narrow boxes and signed entries).

    Args:
        lo, hi: arrays (n_boxes, r, c).

    Returns:
        array (n_boxes,) of upper bounds.
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    magnitude = norm2_upper_nonneg(np.maximum(np.abs(lo), np.abs(hi)))
    with np.errstate(invalid="ignore", over="ignore"):
        ac, delta = _mid_rad(lo, hi)
        gram, rad = _matmul_point(np.swapaxes(ac, -1, -2), ac)
        _, lam_hi = sym_eig_bounds(_dn(gram - rad), _up(gram + rad))
        centre = _up(np.sqrt(np.maximum(lam_hi[:, -1], 0.0)))
        split = _up(centre + norm2_upper_nonneg(delta))
    return np.fmin(magnitude, np.where(np.isnan(split), _INF, split))


def _mid_rad(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint c (float) and radius d with [lo, hi] inside [c - d, c + d]."""
    c = 0.5 * np.asarray(lo, dtype=float) + 0.5 * np.asarray(hi, dtype=float)
    d = np.maximum(_up(hi - c), _up(c - lo))
    return c, np.maximum(d, 0.0)


def _inv_batched(a: np.ndarray) -> np.ndarray:
    """Float inverse per matrix; NaN for singular or non-finite ones."""
    out = np.full_like(a, np.nan)
    ok = np.isfinite(a).all(axis=(-2, -1))
    try:
        out[ok] = np.linalg.inv(a[ok])
    except np.linalg.LinAlgError:
        for i in np.flatnonzero(ok):
            try:
                out[i] = np.linalg.inv(a[i])
            except np.linalg.LinAlgError:
                continue
    return out


def inv_norm2_upper(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper bound of ``max ||A^{-1}||_2`` over square interval matrices ``lo <= A <= hi``.

    With ``A = A_c + E``, ``|E| <= Delta`` (midpoint/radius form):

    1. ``X ~ A_c^{-1}`` in floats; the residual ``R = I - X A_c`` is enclosed rigorously and
       ``r >= ||R||``.  If ``r < 1``, ``A_c^{-1} = (I - R)^{-1} X`` (Neumann series) gives
       ``beta = ||X|| / (1 - r) >= ||A_c^{-1}||``.
    2. ``A^{-1} = (I + A_c^{-1} E)^{-1} A_c^{-1}`` gives
       ``||A^{-1}|| <= beta / (1 - beta ||Delta||)`` when ``beta ||Delta|| < 1``
       (``||E|| <= ||Delta||`` by Lemma 2.4 of the Gunawardana thesis).

    Returns +inf for a box where either denominator is not positive (the box may hold a
    singular matrix, or the centre is too ill-conditioned to certify).

    Args:
        lo, hi: arrays (n_boxes, n, n).

    Returns:
        array (n_boxes,) of upper bounds.
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    n = lo.shape[-1]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        ac, delta = _mid_rad(lo, hi)
        x = _inv_batched(ac)
        p, rp = _matmul_point(x, ac)
        eye = np.eye(n)
        rmag = _up(_up(np.abs(eye - p)) + rp)
        r = norm2_upper_nonneg(rmag)
        beta = _up(norm2_upper(x, x) / _dn(1.0 - r))
        t = _up(beta * norm2_upper_nonneg(delta))
        bound = _up(beta / _dn(1.0 - t))
    ok = (r < 1.0) & (t < 1.0) & np.isfinite(bound)
    return np.where(ok, bound, _INF)


def _rotated(lo: np.ndarray, hi: np.ndarray):
    """Centre basis of symmetric interval matrices (helper of :func:`sym_eig_bounds`).

    Returns ``(ok, b, rb, rd, eta, dd)``: ``V`` are float eigenvectors of the centre ``A_c``,
    ``V^T A_c V`` lies in ``[b - rb, b + rb]`` and ``V^T A V`` in ``[b - rd, b + rd]`` for
    every ``A`` of the box, ``eta >= ||I - V^T V||_2``, ``dd >= ||Delta||_2``, and ``ok``
    flags the boxes with a finite, non-empty centre.
    """
    nb, n = lo.shape[0], lo.shape[-1]
    eye = np.eye(n)
    ac, delta = _mid_rad(lo, hi)
    ok = np.isfinite(ac).all(axis=(-2, -1)) & (lo <= hi).all(axis=(-2, -1))
    v = np.tile(eye, (nb, 1, 1))
    if ok.any():
        _, v[ok] = np.linalg.eigh(ac[ok])
    vt = np.swapaxes(v, -1, -2)
    p, rp = _matmul_point(ac, v)
    b, rb = _matmul_point(vt, p)
    rb = _up(rb + _matmul_up_nonneg(np.abs(vt), rp))
    rd = _up(rb + _matmul_up_nonneg(np.abs(vt), _matmul_up_nonneg(delta, np.abs(v))))
    g, rg = _matmul_point(vt, v)
    eta = norm2_upper_nonneg(_up(_up(np.abs(eye - g)) + rg))
    return ok, b, rb, rd, eta, norm2_upper_nonneg(delta)


def _unrotate(bl: np.ndarray, bh: np.ndarray, eta: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """``[bl, bh] / theta`` over ``theta`` in ``[1 - eta, 1 + eta]`` (Ostrowski's factor)."""
    t_lo = _dn(1.0 - eta)[:, None]
    t_hi = _up(1.0 + eta)[:, None]
    return (np.minimum(_dn(bl / t_hi), _dn(bl / t_lo)),
            np.maximum(_up(bh / t_lo), _up(bh / t_hi)))


def _scaled_gershgorin(bc: np.ndarray, rad: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Isolated scaled Gershgorin discs of the symmetric members of ``[bc - rad, bc + rad]``.

    For eigenvalue index ``i`` the matrix is scaled as ``S^{-1} M S`` with ``S = diag(s)``,
    ``s_i = 1`` and ``s_j = t`` otherwise; a few values of ``t`` are tried (the smallest one
    separating disc ``i`` from the others, estimated in floats, times 1.0001, 1.5 and 4, and
    ``t = 1``) and every one is checked with outward rounding.  Returns ``(lo, hi, valid)``
    of shape (n_boxes, n): where ``valid``, ``lo <= lambda_i(M) <= hi`` for every symmetric
    member M, eigenvalues in ascending order (the intersection over the valid ``t``).
    """
    nb, n = bc.shape[0], bc.shape[-1]
    eye = np.eye(n, dtype=bool)
    idx = np.arange(n)
    c = np.diagonal(bc, axis1=-2, axis2=-1)
    r = np.diagonal(rad, axis1=-2, axis2=-1)
    dlo = _dn(c - r)
    dhi = _up(c + r)
    mag = np.where(eye, 0.0, _up(np.abs(bc) + rad))
    rows = _up(np.sum(mag, axis=-1) * _sum_factor(n) + _eta(n))
    mag_ki = np.swapaxes(mag, -1, -2)  # [b, i, k] = |M_ki|
    rest = np.where(eye, 0.0, _up(rows[:, None, :] - mag_ki))  # [b, i, k], k != i
    # float estimate of the smallest t with r_i t^2 - h_ik t + |M_ki| < 0 for all k != i
    h = np.abs(c[:, None, :] - c[:, :, None]) - r[:, None, :] - r[:, :, None] - rest
    disc = np.maximum(h * h - 4.0 * rows[:, :, None] * mag_ki, 0.0)
    root = np.where(eye, 0.0, 2.0 * mag_ki / (h + np.sqrt(disc)))
    t_est = np.max(root, axis=-1)
    t_est = np.where(np.isfinite(t_est) & (t_est > 0.0), t_est, 1.0)
    g_lo = np.full((nb, n), -_INF)
    g_hi = np.full((nb, n), _INF)
    valid = np.zeros((nb, n), dtype=bool)
    for t in (t_est * 1.0001, t_est * 1.5, t_est * 4.0, np.ones((nb, n))):
        t = np.clip(t, 2.0**-900, 1.0)[:, :, None]
        # radius of row k after scaling for eigenvalue i: [b, i, k]
        others = _up(_up(mag_ki / t) + rest)
        own = _up(t[:, :, 0] * rows)
        radius = np.where(eye, own[:, :, None], others)
        low = _dn(dlo[:, None, :] - radius)
        high = _up(dhi[:, None, :] + radius)
        own_lo = low[:, idx, idx][:, :, None]
        own_hi = high[:, idx, idx][:, :, None]
        below = (high < own_lo) & ~eye
        above = (low > own_hi) & ~eye
        iso = np.all(below | above | eye, axis=-1) & (np.sum(below, axis=-1) == idx)
        iso &= np.isfinite(own_lo[:, :, 0]) & np.isfinite(own_hi[:, :, 0])
        g_lo = np.where(iso, np.maximum(g_lo, own_lo[:, :, 0]), g_lo)
        g_hi = np.where(iso, np.minimum(g_hi, own_hi[:, :, 0]), g_hi)
        valid |= iso
    return g_lo, g_hi, valid


def _weyl_eig_bounds(lo: np.ndarray, hi: np.ndarray, rot: tuple
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Centre-eigenvalue +- ``||Delta||_2`` enclosure, intersected with plain Gershgorin
    (parts 1 and 3 of :func:`sym_eig_bounds`; ``lo``, ``hi`` already symmetrised, ``rot``
    from :func:`_rotated`)."""
    n = lo.shape[-1]
    eye = np.eye(n)
    ok, b, rb, _, eta, dd = rot
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        off = np.where(eye.astype(bool), rb, _up(np.abs(b) + rb))
        e_b = norm2_upper_nonneg(off)
        d = np.sort(np.diagonal(b, axis1=-2, axis2=-1), axis=-1)
        cl, ch = _unrotate(_dn(d - e_b[:, None]), _up(d + e_b[:, None]), eta)
        lam_lo = _dn(cl - dd[:, None])
        lam_hi = _up(ch + dd[:, None])
        mag = np.maximum(np.abs(lo), np.abs(hi))
        radius = _up(np.sum(mag * (1.0 - eye), axis=-1) * _sum_factor(n) + _eta(n))
        g_lo = np.min(_dn(np.diagonal(lo, axis1=-2, axis2=-1) - radius), axis=-1)[:, None]
        g_hi = np.max(_up(np.diagonal(hi, axis1=-2, axis2=-1) + radius), axis=-1)[:, None]
    good = (ok & (eta < 1.0))[:, None] & np.isfinite(lam_lo) & np.isfinite(lam_hi)
    lam_lo = np.where(good, np.maximum(lam_lo, g_lo), g_lo)
    lam_hi = np.where(good, np.minimum(lam_hi, g_hi), g_hi)
    return lam_lo, lam_hi


def _symmetrised(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    return np.maximum(lo, np.swapaxes(lo, -1, -2)), np.minimum(hi, np.swapaxes(hi, -1, -2))


def sym_eig_bounds(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Enclosures of the eigenvalues of the symmetric matrices ``A`` with ``lo <= A <= hi``.

    Only symmetric members are considered, so ``lo`` and ``hi`` are first intersected with
    their transposes.  With ``A = A_c + E``, ``|E| <= Delta`` and ``A_c ~ V diag(w) V^T`` in
    floats (``V`` only nearly orthogonal), ``G = V^T V`` is enclosed rigorously and
    ``eta >= ||I - G||_2``; if ``eta < 1``, Ostrowski's theorem gives
    ``lambda_i(V^T A V) = theta_i lambda_i(A)`` with ``theta_i`` in ``[1 - eta, 1 + eta]``
    for every symmetric A (same ascending index i), so bounds on the eigenvalues of
    ``B(A) = V^T A V`` are divided by ``theta``.  Three sound enclosures are intersected:

    1. Weyl: ``V^T A_c V`` is enclosed, ``|lambda_i(V^T A_c V) - d_(i)|`` is at most the norm
       of its off-diagonal part (``d_(i)`` the sorted diagonal), and
       ``|lambda_i(A) - lambda_i(A_c)| <= ||E|| <= ||Delta||`` (Lemma 2.4 of the Gunawardana
       thesis).
    2. Rotated, scaled Gershgorin: ``B(A)`` lies in the interval matrix
       ``V^T A_c V +- (rounding + |V|^T Delta |V|)`` (so its diagonal spread is
       ``|v_i|^T Delta |v_i|`` instead of ``||Delta||``).  For a diagonal ``S > 0`` the
       eigenvalues of ``S^{-1} B S`` are those of B; they lie in the union of its Gershgorin
       intervals ``B_kk +- sum_{j != k} |B_kj| s_j / s_k``, and a union of m intervals
       disjoint from the others holds exactly m eigenvalues (Gershgorin's counting theorem,
       by continuity from the diagonal).  Scaling ``s_i = 1``, ``s_j = t < 1`` shrinks
       interval i to radius ``O(t)`` while the others grow by ``|B_ki| / t``, so an isolated
       eigenvalue is enclosed to first order by ``|v_i|^T Delta |v_i|`` plus a second-order
       term ``~ |B_ki|^2 / gap``.  If interval i (widened over the whole interval matrix)
       is disjoint from all the others and exactly i of them lie below it, it holds
       ``lambda_i(B)``.
    3. Gershgorin on ``[lo, hi]``: every eigenvalue lies in
       ``[min_i (lo_ii - r_i), max_i (hi_ii + r_i)]``, ``r_i = sum_{j != i} max(|lo_ij|,
       |hi_ij|)``.

    Every float operation of the checks is rounded outward (Higham's gamma_k bounds for dot
    products), so the enclosures are proven.

    Args:
        lo, hi: arrays (n_boxes, n, n).

    Returns:
        (lam_lo, lam_hi), arrays (n_boxes, n): ``lam_lo[:, i] <= lambda_i(A) <= lam_hi[:, i]``
        for every symmetric A in the box, eigenvalues in ascending order.
    """
    lo, hi = _symmetrised(lo, hi)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        rot = _rotated(lo, hi)
    lam_lo, lam_hi = _weyl_eig_bounds(lo, hi, rot)
    ok, b, _, rd, eta, _ = rot
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        gl, gh, valid = _scaled_gershgorin(b, rd)
        gl, gh = _unrotate(gl, gh, eta)
    valid &= (ok & (eta < 1.0))[:, None] & np.isfinite(gl) & np.isfinite(gh)
    return (np.where(valid, np.maximum(lam_lo, gl), lam_lo),
            np.where(valid, np.minimum(lam_hi, gh), lam_hi))
