"""Outward rounding: the primitives every interval enclosure of this package is built on.

* ``+ - * /`` and ``sqrt`` are correctly rounded by IEEE 754 (round to nearest), so moving
  each computed end one ulp outward with ``np.nextafter`` (:func:`_dn`, :func:`_up`)
  encloses the exact result.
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
_MAX = float(np.finfo(float).max)
#: The float above pi (``np.pi`` is below it): the float box [-PI_UP, PI_UP] holds the
#: real interval [-pi, pi], a full turn of a revolute joint.
PI_UP = float(np.nextafter(np.pi, _INF))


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

