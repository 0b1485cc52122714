r"""Exact comparisons for the rules that decide whether a run is within the guarantee.

A rule such as ||qdot|| <= r / T_i (eq. 5.23) or "the box of c2 holds the cell grown by
its growth" compares a float with the exact result of one operation on floats. Computing
that result in floating point and comparing with a relative slack accepts values that
break the rule by a rounding margin; comparing with the rounded result accepts values
up to half an ulp above it. The functions here decide the exact comparison instead:

* round to nearest is monotone, so when the rounded result differs from the float it is
  compared with, the exact result lies on the same side (``fl(s) < x`` implies
  ``s < x``: were ``s >= x``, then ``fl(s) >= fl(x) = x``);
* only when the two are equal is the exact rational value needed, computed with
  :class:`fractions.Fraction` (every finite float is a rational number).

Infinities follow the extended reals (``inf <= inf`` holds); NaN compares False.
:func:`quotient_down` is the largest float at most ``a / b``: the sound limit a
producer plans against and a check reports (a float ``x`` satisfies ``x <= a / b``
exactly if and only if ``x <= quotient_down(a, b)``).

The margin of Theorem 5.1, c1 d / (1 - zeta1) + e, takes several operations; it is
bounded above with every step rounded outward (:func:`margin_upper`) and compared with a
lower bound of the distance to the box (:func:`box_distance_lower`): sound, a few ulps
conservative.
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

import numpy as np

from robocert.certifier.interval.rounding import _dn, _up

__all__ = ["product_at_most", "sum_at_most", "at_most_sum", "quotient_down", "worst_speed",
           "margin_upper", "box_distance_lower"]


def _resolve(rounded: np.ndarray, other: np.ndarray, operands: tuple[np.ndarray, ...],
             exact: Callable[..., bool], rounded_first: bool) -> np.ndarray:
    """``rounded <= other`` (``rounded_first``) or ``other <= rounded``, with the ties of
    finite operands decided by ``exact`` on the operands as Fractions."""
    out = rounded <= other if rounded_first else other <= rounded
    tie = (rounded == other) & np.isfinite(rounded)
    for op in operands:
        tie &= np.isfinite(op)
    for idx in zip(*np.nonzero(tie), strict=True):
        out[idx] = exact(*(Fraction(float(op[idx])) for op in operands))
    return out


def _arrays(*values: object) -> tuple[np.ndarray, ...]:
    return tuple(np.atleast_1d(a) for a in np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in values)))


def _shaped(out: np.ndarray, like: tuple[object, ...]) -> np.ndarray | bool:
    return bool(out[0]) if all(np.ndim(v) == 0 for v in like) else out


def product_at_most(a: object, b: object, c: object) -> np.ndarray | bool:
    """Exact ``a * b <= c`` elementwise (a bool for scalar arguments)."""
    x, y, z = _arrays(a, b, c)
    with np.errstate(over="ignore", invalid="ignore"):
        p = x * y
    out = _resolve(p, z, (x, y, z), lambda u, v, w: u * v <= w, True)
    return _shaped(out, (a, b, c))


def sum_at_most(a: object, b: object, c: object) -> np.ndarray | bool:
    """Exact ``a + b <= c`` elementwise (a bool for scalar arguments)."""
    x, y, z = _arrays(a, b, c)
    with np.errstate(over="ignore", invalid="ignore"):
        s = x + y
    out = _resolve(s, z, (x, y, z), lambda u, v, w: u + v <= w, True)
    return _shaped(out, (a, b, c))


def at_most_sum(c: object, a: object, b: object) -> np.ndarray | bool:
    """Exact ``c <= a + b`` elementwise (a bool for scalar arguments)."""
    x, y, z = _arrays(a, b, c)
    with np.errstate(over="ignore", invalid="ignore"):
        s = x + y
    out = _resolve(s, z, (x, y, z), lambda u, v, w: w <= u + v, False)
    return _shaped(out, (a, b, c))


def quotient_down(a: object, b: object) -> np.ndarray | float:
    """The largest float at most the exact ``a / b``, for a >= 0 and b > 0 (inf when a is
    inf; a float for scalar arguments)."""
    x, y = _arrays(a, b)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        q = x / y
    # fl(a / b) is within one ulp: keep it when q * b <= a exactly, else the float below
    fine = ~np.isfinite(q) | np.asarray(product_at_most(q, y, x))
    q = np.where(fine, q, np.nextafter(q, -np.inf))
    overflow = np.isinf(q) & np.isfinite(x) & np.isfinite(y) & (y > 0.0)
    q = np.where(overflow, np.finfo(float).max, q)
    return float(q[0]) if np.ndim(a) == 0 and np.ndim(b) == 0 else q


def worst_speed(speeds: np.ndarray, bounds: np.ndarray, T_i: float) -> tuple[int, bool]:
    """(k, ok) for the rule speeds <= bounds / T_i at every sample (eq. 5.23 with a local
    bound L(q), rad/s against rad and s): ``ok`` whether it holds exactly at all of them
    (speed T_i <= bound), ``k`` the first sample where it fails, else the sample of the
    largest ratio speed T_i / bound (a moving sample with bound 0 counts as infinite)."""
    speeds, bounds = np.asarray(speeds, dtype=float), np.asarray(bounds, dtype=float)
    within = np.asarray(product_at_most(speeds, float(T_i), bounds))
    if not within.all():
        return int(np.argmin(within)), False
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(speeds > 0.0, speeds / bounds, 0.0)
    return int(np.argmax(ratio)), True


def margin_upper(c1: float, rate: np.ndarray, ts: float, zeta1: float, e: float
                 ) -> np.ndarray:
    """An upper bound of c1 d / (1 - zeta1) + e with d = rate ts (rad; c1, rate, ts, e >= 0,
    0 < zeta1 < 1), every operation rounded outward."""
    d = _up(np.asarray(rate, dtype=float) * float(ts))
    return _up(_up(_up(float(c1) * d) / _dn(1.0 - float(zeta1))) + float(e))


def box_distance_lower(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """A lower bound of the distance of each row of ``q`` to the boundary of the box
    [lower, upper], min over j of min(q_j - lower_j, upper_j - q_j) (negative outside)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.min(np.minimum(_dn(q - lower), _dn(upper - q)), axis=1)
