"""The outward rounding steps ``_up`` / ``_dn`` against ``np.nextafter``.

Every enclosure moves its computed ends with these two steps, so they are checked on
every exponent (all powers of two, times 1.5, and their neighbours), the infinities, NaN,
the zeros, the subnormals and a million random bit patterns, as one large array and in
small ones: each must be ``np.nextafter``'s result bitwise.  The arithmetic step alone
(without the band near zero that takes ``np.nextafter``) is never x itself or inward, and
its factor 1 + 2^-52 is needed.
"""

from __future__ import annotations

import numpy as np
import pytest

from robocert.certifier.interval import rounding
from robocert.certifier.interval.rounding import _dn, _up

MAX = float(np.finfo(float).max)


def _cases() -> np.ndarray:
    powers = 2.0 ** np.arange(-1074, 1024, dtype=float)
    base = np.concatenate([[0.0, -0.0, np.inf, -np.inf, np.nan, MAX, -MAX, np.pi],
                           powers, -powers, 1.5 * powers, -1.5 * powers])
    with np.errstate(over="ignore"):
        near = [np.nextafter(base, t) for t in (0.0, np.inf, -np.inf)]
    bits = np.random.default_rng(7).integers(0, 2**64, 1_000_000, dtype=np.uint64)
    return np.concatenate([base, *near, bits.view(np.float64)])


def _same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a.view(np.uint64) == b.view(np.uint64)) | (np.isnan(a) & np.isnan(b))


@pytest.mark.parametrize("step, toward", [(_up, np.inf), (_dn, -np.inf)],
                         ids=["up", "down"])
def test_steps_are_nextafter(step, toward):
    x = _cases()
    with np.errstate(over="ignore", invalid="ignore"):    # NaN payloads, MAX -> inf
        want = np.nextafter(x, toward)
        assert _same_bits(step(x), want).all()
        small = np.concatenate([step(x[i:i + 5]) for i in range(0, 20_000, 5)])
    assert _same_bits(small, want[:20_000]).all()
    assert step(1.0) == np.nextafter(1.0, toward)


@pytest.mark.parametrize("name, toward", [("_up", np.inf), ("_dn", -np.inf)])
def test_arithmetic_step_never_stays_or_moves_inward(monkeypatch, name, toward):
    """With the band switched off, the arithmetic step on every finite x: the float next
    to x, or (|x| <= 2^-1019 only) further out."""
    monkeypatch.setattr(rounding, "_BAND", -1.0)
    x = _cases()
    x = x[np.isfinite(x) & (np.abs(x) < MAX)]
    with np.errstate(over="ignore"):
        got, want = getattr(rounding, name)(x), np.nextafter(x, toward)
    sign = np.sign(toward)
    assert np.all(sign * (got - x) > 0) and np.all(sign * (got - want) >= 0)
    outside = np.abs(x) > 2.0**-1019
    assert (got[outside] == want[outside]).all()


def test_a_step_of_half_a_spacing_would_stay_put(monkeypatch):
    """The step's factor (1 + 2^-52) is needed: at exactly half a spacing a power of two
    plus the step is a tie, which rounds to even, x itself."""
    monkeypatch.setattr(rounding, "_STEP", 2.0**-53)
    ones = np.ones(rounding._ARITHMETIC)
    assert (rounding._up(ones) == 1.0).all()
    assert (rounding._dn(-ones) == -1.0).all()
