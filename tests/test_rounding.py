"""The outward rounding steps ``_up`` / ``_dn`` against ``np.nextafter``.

Every enclosure moves its computed ends with these two steps, so they are checked on
every exponent (all powers of two, times 1.5, and their neighbours), the infinities, NaN,
the zeros, the subnormals and a million random bit patterns: each must be the float next
to x (bitwise, but for the sign of a zero result), or, where |x| 2^-53 is subnormal,
further out (|x| <= 2^-1020); never x itself or inward.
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


@pytest.mark.parametrize("step, toward", [(_up, np.inf), (_dn, -np.inf)],
                         ids=["up", "down"])
def test_steps_are_nextafter(step, toward):
    x = _cases()
    with np.errstate(over="ignore", invalid="ignore"):
        got, want = step(x), np.nextafter(x, toward)
        out = np.sign(toward) * (got - want)      # the step's excess; NaN at NaN
    same = (got == want) | (np.isnan(got) & np.isnan(want))
    same_bits = got.view(np.uint64) == want.view(np.uint64)
    # bitwise equal wherever |x| 2^-53 is a normal float; a zero result may differ in sign
    normal = np.abs(x) > 2.0**-1020
    assert np.all(same_bits[normal & (want != 0.0)] | np.isnan(want[normal & (want != 0.0)]))
    assert np.all(same[np.isfinite(x) & ~normal]
                  | (out > 0)[np.isfinite(x) & ~normal])
    # never x itself, never inward, for every finite x; the infinities as nextafter
    finite = np.isfinite(x) & (np.abs(x) < MAX)
    assert np.all(np.sign(toward) * (got[finite] - x[finite]) > 0)
    assert np.all(out[finite] >= 0)
    assert np.array_equal(step(np.array([np.inf, -np.inf])), np.nextafter([np.inf, -np.inf],
                                                                          toward))
    assert np.isnan(step(np.array([np.nan]))[0])


def test_a_step_of_half_a_spacing_would_stay_put(monkeypatch):
    """The step's factor (1 + 2^-52) is needed: at exactly half a spacing a power of two
    plus the step is a tie, which rounds to even, x itself."""
    monkeypatch.setattr(rounding, "_STEP", 2.0**-53)
    assert rounding._up(np.array([1.0]))[0] == 1.0
    assert rounding._dn(np.array([-1.0]))[0] == -1.0
