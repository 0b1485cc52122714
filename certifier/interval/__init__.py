"""Sound interval enclosures of CasADi SX functions, vectorised over many boxes.

An :class:`IntervalFunction` replays the instructions of a CasADi ``SXFunction`` in interval
arithmetic on NumPy arrays holding the lower and upper ends of many boxes at once (shape
``(n_boxes, n)``).  The result for every box is an interval vector that contains the value
of the function at every point of the box for which the function is defined (set-based
semantics, as in IEEE 1788).  It is the proof engine behind the bounds of the
certificates, e.g. the constant ``c_1`` of Definition 5.1 and the derivative bounds ``b_ij``
of eq. 5.18 of the Gunawardana thesis.

Modules
-------
* :mod:`~robocert.certifier.interval.rounding`: outward rounding and the libm margin;
* :mod:`~robocert.certifier.interval.environment`: the check, at first use, of the rounding
  mode, the subnormal handling and the accuracy of the NumPy functions the margin assumes
  (hard cases and their exact values in :mod:`~robocert.certifier.interval.libm_cases`);
* :mod:`~robocert.certifier.interval.scalar`: arithmetic and elementary functions, with the
  soundness argument of each class of operation;
* :mod:`~robocert.certifier.interval.logic`: comparisons, logic and the other
  discontinuous operations;
* :mod:`~robocert.certifier.interval.opcodes`: the CasADi operation codes supported;
* :mod:`~robocert.certifier.interval.function`: :class:`IntervalFunction` (natural and
  centred forms) and :func:`enclose_matrix`;
* :mod:`~robocert.certifier.interval.matrix`: :func:`norm2_upper`, :func:`inv_norm2_upper`,
  :func:`sym_eig_bounds` and :func:`norm2_upper_nonneg` over interval matrices, and
  :func:`vec_norm2_upper` of float vectors.

Backend
-------
Plain NumPy float64 with outward rounding.  Measured on this machine (Xeon, 2 cores) with
``benchmarks/interval_ops.py``: interval operations per second, numpy through a whole
``IntervalFunction.enclose`` call, the others as bare library calls::

    boxes    backend               add        mul        sin
    10 000   numpy (this package)  4.7e7      3.7e7      2.1e7
    10 000   crival (libival)      4.3e8      3.3e8      6.6e6
    10 000   python-flint (arb)    1.0e7      --         6.7e6
       256   numpy (this package)  1.7e7      1.1e7      5.3e6
       256   crival (libival)      1.7e7      2.0e7      5.9e6

crival is faster on long vectors of +/*, slower on sin/cos; at the batch sizes the
branch and bound uses the two are comparable, so the pure NumPy version is kept (no extra
dependency), and it reaches the targets (``max sum a_ij sin(x_i + x_j) cos(x_i)`` over
``[-pi, pi]^5`` to a 1% gap in 4.4 s, ``[-pi, pi]^6`` in 112 s).
"""

from __future__ import annotations

from robocert.certifier.interval.function import IntervalFunction, enclose_matrix
from robocert.certifier.interval.matrix import (
    inv_norm2_upper,
    norm2_upper,
    norm2_upper_nonneg,
    sym_eig_bounds,
    vec_norm2_upper,
)

__all__ = [
    "IntervalFunction",
    "enclose_matrix",
    "norm2_upper",
    "norm2_upper_nonneg",
    "vec_norm2_upper",
    "inv_norm2_upper",
    "sym_eig_bounds",
]
