"""Outward rounding: the primitives every interval enclosure of this package is built on.

* ``+ - * /`` and ``sqrt`` are correctly rounded by IEEE 754 (round to nearest), so moving
  each computed end one ulp outward (:func:`_dn`, :func:`_up`, the floats next to x, as
  ``np.nextafter``) encloses the exact result.  On arrays of :data:`_ARITHMETIC` floats or
  more the move is computed as x + d, d = |x| 2^-53 (1 + 2^-52) + 2^-1074, in round to
  nearest (which the environment check requires): for a normal x of exponent e, d lies
  strictly between half and one and a half spacings of the floats next to x, so the sum
  rounds to the float above x.  Where |x| 2^-53 is not a normal float (|x| <= 2^-1019,
  with the zeros and subnormals) ``np.nextafter`` is taken instead, so the result is
  ``np.nextafter``'s bitwise on every input, infinities and NaN included, at a fifth of
  its time on large arrays (``tests/test_rounding.py``, ``benchmarks/interval_ops.py``);
  on small ones, whose time is the calls', ``np.nextafter`` itself.
* ``exp, log, sin, cos, tan, atan2, pow, ...`` come from NumPy, which runs either the
  platform libm or its own SIMD code, chosen at run time from the CPU.  Their results are
  widened by ``2**-44`` relative (256 ulp) plus ``2**-1060`` absolute (subnormals), a margin
  64 times the assumed error of 4 ulp (:func:`_lib_dn`, :func:`_lib_up`).  The assumption is
  measured, not trusted: :mod:`robocert.certifier.interval.environment` checks, at the
  first enclosure of a process, the rounding mode, the subnormal handling and the error of
  every such function on stored hard cases, and refuses to enclose anything when one fails.
  ``tests/test_interval_soundness.py`` checks every enclosure against 200-bit ball
  arithmetic.
"""

from __future__ import annotations

import numpy as np

_INF = np.inf
_REL = 2.0**-44
_TINY = 2.0**-1060
_U = 2.0**-53
#: The relative step of :func:`_up` and :func:`_dn`: just above half a spacing of the floats.
_STEP = 2.0**-53 * (1.0 + 2.0**-52)
#: The smallest subnormal, the step's absolute part.
_SUB = 2.0**-1074
#: Below this magnitude the step is ``np.nextafter``'s (|x| 2^-53 is not normal there).
_BAND = 2.0**-1019
#: Arrays of at least this many floats take the arithmetic step.
_ARITHMETIC = 64
_MAX = float(np.finfo(float).max)
#: The float above pi (``np.pi`` is below it): the float box [-PI_UP, PI_UP] holds the
#: real interval [-pi, pi], a full turn of a revolute joint.
PI_UP = float(np.nextafter(np.pi, _INF))


def _dn(x: np.ndarray) -> np.ndarray:
    """The float below x (``np.nextafter(x, -inf)``, module docstring)."""
    if np.size(x) < _ARITHMETIC:
        return np.nextafter(x, -_INF)
    a = np.abs(x)
    out = np.minimum(x - (np.minimum(a, _MAX) * _STEP + _SUB), _MAX)
    band = a <= _BAND
    if band.any():
        out[band] = np.nextafter(x[band], -_INF)
    return out


def _up(x: np.ndarray) -> np.ndarray:
    """The float above x (``np.nextafter(x, inf)``, module docstring)."""
    if np.size(x) < _ARITHMETIC:
        return np.nextafter(x, _INF)
    a = np.abs(x)
    out = np.maximum(x + (np.minimum(a, _MAX) * _STEP + _SUB), -_MAX)
    band = a <= _BAND
    if band.any():
        out[band] = np.nextafter(x[band], _INF)
    return out


def _lib_dn(v: np.ndarray) -> np.ndarray:
    """Lower end of a libm result: 256 ulp relative plus a subnormal absolute margin; an
    overflow to +inf becomes the largest float (the exact value is finite and above it)."""
    return np.minimum(v * (1.0 - _REL * np.sign(v)) - _TINY, _MAX)


def _lib_up(v: np.ndarray) -> np.ndarray:
    return np.maximum(v * (1.0 + _REL * np.sign(v)) + _TINY, -_MAX)

