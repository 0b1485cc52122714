"""Interval enclosures of the continuous scalar operations: arithmetic and elementary
functions on NumPy arrays of interval ends.

Every operation takes the lower and upper ends of its arguments (arrays of the same shape,
one entry per box) and returns those of an interval containing the exact result at every
point of the argument intervals for which the operation is defined (set-based semantics,
as in IEEE 1788).  Soundness argument, per class of operation (the rounding itself is
:mod:`robocert.certifier.interval.rounding`):

* ``+ - * /`` and ``sqrt``: each computed end moved one ulp outward.  ``0 * inf`` at an
  interval end is taken as 0 (the product of a bounded interval with an unbounded one), as
  in IEEE 1788.
* ``exp, log, ...``: monotone on their domain, so the libm values at the ends, widened by
  the libm margin, enclose the range.
* ``sin/cos/tan``: the end values are widened as above; interior extrema (sin/cos) or poles
  (tan) are located from ``u = x / pi`` with a margin of ``1e-9`` on ``u``, far above the
  float error of ``u`` for ``|x| <= 2**20`` (about ``2e-10``); an ambiguous case includes the
  extremum (or pole), which only widens the result.  For ``|x| > 2**20`` the result is the
  whole range ``[-1, 1]`` (``[-inf, inf]`` for tan).
* ``atan2(y, x)``: the range over a box that neither contains the origin nor touches the
  branch cut ``{x < 0, y = 0}`` is attained at its corners (the angle of a convex set not
  containing the origin is an interval with vertex ends); otherwise ``[-pi, pi]``.
* ``x**p`` for a constant p: an integer-valued p (of any size) is an integer power, defined
  for negative x with the sign of its parity; any other p is a real power, defined for
  ``x >= 0`` only.
* Division by an interval containing 0 returns ``[-inf, inf]`` (sound, not tight).
* An operation applied to an interval wholly outside its domain (``sqrt([-2, -1])``) returns
  ``[nan, nan]`` (empty set); partly outside, the part inside is used.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from robocert.certifier.interval.rounding import _INF, _dn, _lib_dn, _lib_up, _up

_PI_UP = float(np.nextafter(np.pi, np.inf))
_PI_HALF_UP = float(np.nextafter(np.pi / 2, np.inf))
_TRIG_MAX = 2.0**20
_TRIG_MARGIN = 1e-9
#: Integer exponents at least this large go to libm's pow as floats (exactly).
_POWI_INT_MAX = 2**31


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
    """x**n for an integer n of any size (CasADi/C semantics: defined for negative x, odd n
    increasing, even n a function of |x|).

    libm's ``pow`` is given the exponent as a float when ``|n| >= 2**31`` (``n`` came from a
    float, so the conversion is exact; C's ``pow`` treats an integer-valued float exponent as
    an integer, sign included).
    """
    if n == 0:
        return np.ones_like(al), np.ones_like(ah)
    if n < 0:
        lo, hi = _powi(al, ah, -n)
        return _inv(lo, hi)
    e = n if n < _POWI_INT_MAX else float(n)
    with np.errstate(over="ignore", under="ignore"):
        if n % 2:
            return _lib_dn(np.power(al, e)), _lib_up(np.power(ah, e))
        mig, mag = _mig_mag(al, ah)
        return np.maximum(_lib_dn(np.power(mig, e)), 0.0), _lib_up(np.power(mag, e))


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
    """Enclosure of x**p for a constant p: an integer power when p is integer-valued, of any
    magnitude (so sound for negative x), else a real power (x >= 0)."""
    if float(p).is_integer():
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
