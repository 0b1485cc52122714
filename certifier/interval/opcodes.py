"""The CasADi operation codes an :class:`robocert.certifier.interval.function.IntervalFunction`
can enclose, each mapped to its interval operation.

Every operation without an entry here raises
:class:`robocert.errors.UnsupportedOperationError` when a function holding it is wrapped.
``OP_CONSTPOW`` with a constant exponent is handled by
:func:`robocert.certifier.interval.scalar._constpow`, with an interval exponent by
:func:`robocert.certifier.interval.scalar._pow`.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi
import numpy as np

from robocert.certifier.interval.logic import (
    _and,
    _ceil,
    _copysign,
    _eq,
    _floor,
    _if_else_zero,
    _le,
    _lt,
    _ne,
    _not,
    _or,
    _sign,
)
from robocert.certifier.interval.scalar import (
    _EXP,
    _LOG,
    _PI_HALF_UP,
    _PI_UP,
    _add,
    _atan2,
    _cosh,
    _div,
    _fabs,
    _fmax,
    _fmin,
    _hypot,
    _inv,
    _monotone,
    _mul,
    _neg,
    _pow,
    _sq,
    _sqrt,
    _sub,
    _tan,
    _trig,
    _twice,
)

_OP_NAMES = {getattr(casadi, k): k for k in dir(casadi) if k.startswith("OP_")}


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
