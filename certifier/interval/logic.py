"""Interval enclosures of the discontinuous scalar operations: comparisons, logic,
``if_else``, ``sign``, ``floor``, ``ceil`` and ``copysign``.

A comparison or logical result is 0 or 1: its enclosure is ``[1, 1]`` where the relation
holds for every point of the argument intervals, ``[0, 0]`` where it holds for none, and
``[0, 1]`` otherwise.  These operations have no derivative, so a function holding one of
them is enclosed by the natural form only
(:class:`robocert.certifier.interval.function.IntervalFunction`).
"""

from __future__ import annotations

import numpy as np

from robocert.certifier.interval.scalar import _mig_mag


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
