"""Soundness of every scalar enclosure against 200-bit ball arithmetic (python-flint's arb).

For each operation of :mod:`robocert.certifier.interval.opcodes` (and constant powers of
:func:`robocert.certifier.interval.scalar._constpow`, integer and real, up to ``1e300``),
:func:`op_violations` encloses 2 500 to 10 000 argument intervals in one
vectorised call: every pair of a pool of hard values (tiny, huge, subnormal, infinite, the
operation's branch points, poles, extrema and switch points), degenerate and one-ulp
intervals at each of them, and seeded random intervals (among them narrow ones at 1e5 to
1e16).  At points of each interval (both ends, the ulps next to them, the critical points
of the operation inside, random interior points; binary operations: the corners, 0 and
random points) the exact value is evaluated with arb at 200 bits (more only where the ball
straddles an end of the enclosure) and must lie in the enclosure.  Where an end of the
exact image is attained at no double, the enclosure must contain it too: ``sin`` and
``cos`` at ``pi / 2 + k pi``, the poles of ``tan``, the branch cut of ``atan2``, and the
limits at a pole or at an infinite end of the interval (``log -> -inf`` at 0,
``tanh -> 1``; the interval is a set of reals, not of doubles).  On monotone pieces the
ends are the exact image, so this checks the image there.

The module also checks the case list of the floating-point environment check
(:mod:`robocert.certifier.interval.libm_cases`) against arb, and that every NumPy function
the enclosures call is either IEEE-exact or measured by that check.

:func:`op_violations` is shared with ``tests/mutation/test_scalar_mutants.py``, which
shows that it detects mutants of the enclosures."""

from __future__ import annotations

import ast
import functools
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pytest
from flint import arb, ctx

import robocert.certifier.interval.environment as env
import robocert.certifier.interval.logic as itv_logic
import robocert.certifier.interval.opcodes as itv_opcodes
import robocert.certifier.interval.rounding as itv_rounding
import robocert.certifier.interval.scalar as itv_scalar
from robocert.certifier.interval import IntervalFunction

PREC = 200
MAX = float(np.finfo(float).max)
INF = math.inf
PI = math.pi
ctx.prec = PREC
_PI = arb.pi()


def _nb(v: float) -> list[float]:
    return [float(np.nextafter(v, -INF)), v, float(np.nextafter(v, INF))]


def _sym(values) -> list[float]:
    return sorted({float(v) for v in values} | {-float(v) for v in values})


_BASE = [0.0, 5e-324, 1e-320, 2.0**-1022, 1e-300, 1e-20, 1e-8, 1e-3, 0.1, 0.5, 0.75, 1.0,
         1.5, 2.0, 3.0, PI, PI / 2, 10.0, 22.0, 100.0, 709.78, 710.5, 745.2, 1e5, 2.0**20,
         1e15, 2.0**53, 1e300, MAX, INF]
BASE_POOL = _sym(_BASE)


# ----------------------------------------------------------------------------- references
def _b(v: bool) -> arb:
    return arb(1) if v else arb(0)


def _atan2_ref(y: float, x: float) -> arb | None:
    if x == 0 and y == 0:
        return None
    if y == 0 and x < 0:
        return +_PI  # the real value on the cut; -0.0 is the real 0
    return arb.atan2(arb(y), arb(x))


def _pow_ref(x: float, y: float) -> arb | None:
    if x > 0:
        return arb(x) ** arb(y)
    if x == 0:
        return arb(0) if y > 0 else (arb(1) if y == 0 else None)
    if float(y).is_integer():
        mag = arb(-x) ** arb(y)
        return -mag if int(math.fmod(y, 2.0)) else mag
    return None


def _copysign_ref(x: float, y: float) -> arb:
    return abs(arb(x)) if y >= 0 else -abs(arb(x))


UNARY_REF: dict[str, Callable[[float], arb | None]] = {
    "NEG": lambda x: -arb(x),
    "TWICE": lambda x: 2 * arb(x),
    "SQ": lambda x: arb(x) * arb(x),
    "SQRT": lambda x: arb(x).sqrt() if x >= 0 else None,
    "INV": lambda x: 1 / arb(x) if x != 0 else None,
    "FABS": lambda x: abs(arb(x)),
    "SIN": lambda x: arb(x).sin(),
    "COS": lambda x: arb(x).cos(),
    "TAN": lambda x: arb(x).tan(),
    "EXP": lambda x: arb(x).exp(),
    "LOG": lambda x: arb(x).log() if x > 0 else None,
    "EXPM1": lambda x: arb(x).expm1(),
    "LOG1P": lambda x: arb(x).log1p() if x > -1 else None,
    "ATAN": lambda x: arb(x).atan(),
    "ASIN": lambda x: arb(x).asin() if abs(x) <= 1 else None,
    "ACOS": lambda x: arb(x).acos() if abs(x) <= 1 else None,
    "SINH": lambda x: arb(x).sinh(),
    "COSH": lambda x: arb(x).cosh(),
    "TANH": lambda x: arb(x).tanh(),
    "ASINH": lambda x: arb(x).asinh(),
    "ACOSH": lambda x: arb(x).acosh() if x >= 1 else None,
    "ATANH": lambda x: arb(x).atanh() if abs(x) < 1 else None,
    "NOT": lambda x: _b(x == 0),
    "SIGN": lambda x: arb(float(np.sign(x))),
    "FLOOR": lambda x: arb(math.floor(x)),
    "CEIL": lambda x: arb(math.ceil(x)),
}
BINARY_REF: dict[str, Callable[[float, float], arb | None]] = {
    "ADD": lambda x, y: arb(x) + arb(y),
    "SUB": lambda x, y: arb(x) - arb(y),
    "MUL": lambda x, y: arb(x) * arb(y),
    "DIV": lambda x, y: arb(x) / arb(y) if y != 0 else None,
    "FMIN": lambda x, y: arb(min(x, y)),
    "FMAX": lambda x, y: arb(max(x, y)),
    "ATAN2": _atan2_ref,
    "HYPOT": lambda x, y: (arb(x) * arb(x) + arb(y) * arb(y)).sqrt(),
    "POW": _pow_ref,
    "LT": lambda x, y: _b(x < y),
    "LE": lambda x, y: _b(x <= y),
    "EQ": lambda x, y: _b(x == y),
    "NE": lambda x, y: _b(x != y),
    "AND": lambda x, y: _b(x != 0 and y != 0),
    "OR": lambda x, y: _b(x != 0 or y != 0),
    "IF_ELSE_ZERO": lambda c, x: arb(x) if c != 0 else arb(0),
    "COPYSIGN": _copysign_ref,
}

def _near_k_half_pi(k: int) -> list[float]:
    """The double nearest k pi / 2 (computed at 200 bits) and its neighbours."""
    return _nb(float((arb(k) * _PI / 2).mid()))


#: k pi / 2 beyond 2**20, where the enclosures switch to the whole range (at 1e16 and
#: above, x / pi in floats no longer locates the extrema)
_BIG_K = [v for k in (2**40 + 1, 2**40 + 2, 10**12 + 1, 10**12 + 2, 10**15 + 3, 10**15 + 4,
                      10**16 + 19, 10**16 + 23) for v in _near_k_half_pi(k)]

# hard values of each operation, added to BASE_POOL
_EXTRA: dict[str, list[float]] = {
    "SIN": [v for k in range(-8, 9) for v in _nb(k * PI / 2)] + _nb(321307.9594422229)
    + _BIG_K,
    "COS": [v for k in range(-8, 9) for v in _nb(k * PI / 2)] + _nb(642615.9188844458)
    + _BIG_K,
    "TAN": [v for k in range(-8, 9) for v in _nb(k * PI / 2)] + _nb(871790.3905748408)
    + _nb(1647099.0 * PI / 2) + _nb(2.0**20 - 0.5),
    "EXP": _nb(709.782712893384) + _nb(-745.1332191019411) + [-708.4, -740.0, -1000.0],
    "LOG": _nb(1.0) + [2.0**-1074, 4.9e-324],
    "EXPM1": _nb(709.782712893384) + [-40.0, -800.0],
    "LOG1P": _nb(-1.0) + [-1 + 2.0**-53, -0.5],
    "ASIN": _nb(1.0) + _nb(-1.0),
    "ACOS": _nb(1.0) + _nb(-1.0),
    "SINH": _nb(710.4758600739439) + _nb(-710.4758600739439),
    "COSH": _nb(710.4758600739439) + _nb(-710.4758600739439),
    "TANH": [19.06, 40.0, -40.0],
    "ACOSH": _nb(1.0) + [1 + 2.0**-50],
    "ATANH": _nb(1.0) + _nb(-1.0),
    "FLOOR": [-1.5, -1.0 + 2**-52, 1.0 - 2**-53, 2.5, 2.0**52 + 0.5],
    "CEIL": [-1.5, -1.0 + 2**-52, 1.0 - 2**-53, 2.5, 2.0**52 + 0.5],
}
_BINARY_EXTRA: dict[str, tuple[list[float], list[float]]] = {
    "ATAN2": ([-1e-300, 1e-300], [-1e-300]),
    "POW": ([0.25, 4.0], [-0.5, 2.5, -3.0, 1e-300]),
}
#: constant exponents of OP_CONSTPOW (integer powers of any size, real powers)
CONSTPOWS = [0.0, 1.0, 2.0, 3.0, 4.0, 7.0, -1.0, -2.0, -3.0, 2.0**31 + 1, -(2.0**31 + 1),
             2.0**53 + 2, 1e300, 0.5, 2.5, -0.7, 1 / 3, -2.5, 1e-300, 10.3]


#: Limits of each unary operation where the exact image has an end no double attains:
#: ``(at, side, value)``, f(x) -> value as x -> at from above (side +1) or below (-1);
#: ``at`` may be infinite (an interval with an infinite end holds arbitrarily large reals).
_HALF_PI = _PI / 2
LIMITS: dict[str, list[tuple[float, int, object]]] = {
    "NEG": [(INF, -1, -INF), (-INF, 1, INF)],
    "TWICE": [(INF, -1, INF), (-INF, 1, -INF)],
    "SQ": [(INF, -1, INF), (-INF, 1, INF)],
    "SQRT": [(INF, -1, INF)],
    "INV": [(0.0, 1, INF), (0.0, -1, -INF), (INF, -1, 0.0), (-INF, 1, 0.0)],
    "FABS": [(INF, -1, INF), (-INF, 1, INF)],
    "EXP": [(INF, -1, INF), (-INF, 1, 0.0)],
    "LOG": [(0.0, 1, -INF), (INF, -1, INF)],
    "EXPM1": [(INF, -1, INF), (-INF, 1, -1.0)],
    "LOG1P": [(-1.0, 1, -INF), (INF, -1, INF)],
    "ATAN": [(INF, -1, _HALF_PI), (-INF, 1, -_HALF_PI)],
    "SINH": [(INF, -1, INF), (-INF, 1, -INF)],
    "COSH": [(INF, -1, INF), (-INF, 1, INF)],
    "TANH": [(INF, -1, 1.0), (-INF, 1, -1.0)],
    "ASINH": [(INF, -1, INF), (-INF, 1, -INF)],
    "ACOSH": [(INF, -1, INF)],
    "ATANH": [(1.0, -1, INF), (-1.0, 1, -INF)],
    "FLOOR": [(INF, -1, INF), (-INF, 1, -INF)],
    "CEIL": [(INF, -1, INF), (-INF, 1, -INF)],
}


def _constpow_limits(p: float) -> list[tuple[float, int, object]]:
    if p == 0:
        return []
    out: list[tuple[float, int, object]] = [(INF, -1, INF if p > 0 else 0.0)]
    if p < 0:
        out.append((0.0, 1, INF))
    if float(p).is_integer():
        odd = bool(math.fmod(p, 2.0))
        if p > 0:
            out.append((-INF, 1, -INF if odd else INF))
        else:
            out += [(-INF, 1, 0.0), (0.0, -1, -INF if odd else INF)]
    return out


def _limit_violations(name: str, limits, lo: np.ndarray, hi: np.ndarray, el: np.ndarray,
                      eh: np.ndarray) -> list[str]:
    """The enclosure of an interval reaching ``at`` from ``side`` must hold the limit."""
    bad = []
    for at, side, value in limits:
        if side > 0:
            reach = (lo <= at) & (hi > at)
        else:
            reach = (lo < at) & (hi >= at)
        for k in np.flatnonzero(reach):
            if value == INF:
                ok = eh[k] == INF
            elif value == -INF:
                ok = el[k] == -INF
            else:
                v = arb(value) if isinstance(value, float) else value
                ok = (el[k] == -INF or bool(arb(el[k]) <= v)) and (
                    eh[k] == INF or bool(v <= arb(eh[k])))
            if not ok:
                bad.append(f"{name} on [{lo[k]!r}, {hi[k]!r}] tends to {value} at {at} "
                           f"(side {side:+d}), enclosure [{el[k]!r}, {eh[k]!r}]")
    return bad


@dataclass(frozen=True)
class Op:
    """One scalar operation: its enclosure (looked up at call time, so a test can replace
    it), its exact reference and the hard values of its arguments."""

    name: str
    arity: int
    enclosure: Callable[[], Callable]
    ref: Callable[..., arb | None]
    pools: tuple[list[float], ...]
    crit: tuple[float, ...] = field(default=())
    limits: tuple[tuple[float, int, object], ...] = field(default=())


def _unary_op(name: str) -> Op:
    code = getattr(ca, "OP_" + name)
    extra = _EXTRA.get(name, [])
    return Op(name, 1, lambda: itv_opcodes._UNARY[code], UNARY_REF[name],
              (sorted(set(BASE_POOL + extra)),), tuple([0.0] + extra),
              tuple(LIMITS.get(name, [])))


def _binary_op(name: str) -> Op:
    code = getattr(ca, "OP_" + name)
    ex = _BINARY_EXTRA.get(name, ([], []))
    return Op(name, 2, lambda: itv_opcodes._BINARY[code], BINARY_REF[name],
              (sorted(set(BASE_POOL + ex[0])), sorted(set(BASE_POOL + ex[1]))), (0.0,))


def _constpow_op(p: float) -> Op:
    def ref(x: float) -> arb | None:
        return _pow_ref(x, p)

    return Op(f"CONSTPOW({p!r})", 1, lambda: itv_scalar._constpow(p), ref,
              (sorted(set(BASE_POOL + [0.25, 0.9, 1.1, 4.0])),), (0.0, 1.0, -1.0),
              tuple(_constpow_limits(p)))


OPS: dict[str, Op] = {}
for _n in UNARY_REF:
    OPS[_n] = _unary_op(_n)
for _n in BINARY_REF:
    OPS[_n] = _binary_op(_n)
for _p in CONSTPOWS:
    _o = _constpow_op(_p)
    OPS[_o.name] = _o


# ----------------------------------------------------------------------------- intervals
@np.errstate(over="ignore", invalid="ignore")
def unary_intervals(pool: list[float], rng: np.random.Generator, n_random: int = 300
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Argument intervals: every pair of the pool, degenerate and one-ulp intervals at each
    value, random intervals (log-uniform centre and width) and random intervals of width
    at most 6 at 1e5 to 1e16."""
    p = np.array(pool)
    i, j = np.triu_indices(p.size)
    lo, hi = [p[i]], [p[j]]
    fin = p[np.isfinite(p)]
    lo += [np.nextafter(fin, -INF), fin]
    hi += [fin, np.nextafter(fin, INF)]
    c = np.exp(rng.uniform(np.log(1e-10), np.log(1e8), n_random)) * rng.choice([-1, 1],
                                                                              n_random)
    w = np.exp(rng.uniform(np.log(1e-12), np.log(30.0), n_random)) * rng.random(n_random)
    lo.append(c)
    hi.append(c + w)
    # large arguments, narrower than a period (hard for the trigonometric functions)
    c = 10.0 ** rng.uniform(5, 16, 100) * rng.choice([-1, 1], 100)
    lo.append(c)
    hi.append(c + rng.uniform(0, 6, 100))
    lo = np.concatenate(lo)
    hi = np.concatenate(hi)
    keep = (lo <= hi) & ~((lo == hi) & np.isinf(lo))
    return lo[keep], hi[keep]


def _interior(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator, k: int
              ) -> list[np.ndarray]:
    """k points in each interval: log-uniform signed values where they fall inside, else
    uniform."""
    a = np.clip(lo, -MAX, MAX)
    b = np.clip(hi, -MAX, MAX)
    out = []
    for _ in range(k):
        u = rng.random(lo.size)
        uni = a * (1 - u) + b * u
        lg = np.exp(rng.uniform(np.log(1e-300), np.log(1e300), lo.size)) * rng.choice(
            [-1.0, 1.0], lo.size)
        out.append(np.clip(np.where((lg >= a) & (lg <= b), lg, uni), a, b))
    return out


def _trig_points(lo: float, hi: float) -> list[float]:
    """The doubles next to k pi / 2 inside a short interval."""
    if not (abs(lo) <= 2.0**21 and abs(hi) <= 2.0**21 and hi - lo <= 20):
        return []
    out = []
    for k in range(math.floor(lo / (PI / 2)) - 1, math.ceil(hi / (PI / 2)) + 2):
        out += [v for v in _nb(k * (PI / 2)) if lo <= v <= hi]
    return out


@np.errstate(over="ignore", invalid="ignore")
def unary_points(op: Op, lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(interval index, point) pairs: ends, their inner neighbours, the operation's
    critical values inside, three interior points."""
    a = np.clip(lo, -MAX, MAX)
    b = np.clip(hi, -MAX, MAX)
    cols = [a, b, np.minimum(np.nextafter(a, INF), b), np.maximum(np.nextafter(b, -INF), a),
            np.clip(0.5 * a + 0.5 * b, a, b)] + _interior(lo, hi, rng, 3)
    idx = [np.arange(lo.size)] * len(cols)
    crit = np.array(op.crit)
    if crit.size:
        inside = (crit[None, :] >= lo[:, None]) & (crit[None, :] <= hi[:, None])
        r, c = np.nonzero(inside)
        idx.append(r)
        cols.append(crit[c])
    if op.name in ("SIN", "COS", "TAN"):
        extra = [(k, v) for k in range(lo.size) for v in _trig_points(lo[k], hi[k])]
        if extra:
            idx.append(np.array([e[0] for e in extra]))
            cols.append(np.array([e[1] for e in extra]))
    return np.concatenate(idx), np.concatenate(cols)


# ----------------------------------------------------------------------------- reference
@np.errstate(over="ignore", invalid="ignore")
def _bounds(r: arb | None) -> tuple[float, float]:
    """Doubles (lo, hi) with lo <= r <= hi (nan, nan where r is undefined or unknown)."""
    if r is None or not r.is_finite():
        return math.nan, math.nan
    return (float(np.nextafter(float(r.lower()), -INF)),
            float(np.nextafter(float(r.upper()), INF)))


def _outside(lo: float, hi: float, r: arb) -> bool | None:
    """True when r is certainly outside [lo, hi] (an empty or inverted enclosure holds
    nothing), False when certainly inside, None when the ball cannot tell."""
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        return True
    below = None if lo == -INF else (arb(lo) <= r, r < arb(lo))
    above = None if hi == INF else (r <= arb(hi), arb(hi) < r)
    if (below is not None and below[1]) or (above is not None and above[1]):
        return True
    if (below is None or below[0]) and (above is None or above[0]):
        return False
    return None


def _decide(op: Op, point: tuple[float, ...], lo: float, hi: float, r: arb) -> bool:
    """Whether the exact value at ``point`` is certainly outside [lo, hi]: the 200-bit
    ball first, then (only when it straddles an end) 1 000 and 5 000 bits; a value no
    precision separates from the end is not counted as outside."""
    out = _outside(lo, hi, r)
    for prec in (1000, 5000):
        if out is not None:
            return out
        ctx.prec = prec
        try:
            r = op.ref(*point)
        finally:
            ctx.prec = PREC
        out = _outside(lo, hi, r)
    return bool(out)


@np.errstate(over="ignore", invalid="ignore")
def _image_violations(op: Op, lo: np.ndarray, hi: np.ndarray, el: np.ndarray,
                      eh: np.ndarray) -> list[str]:
    """Extrema of the exact image that no double attains: sin/cos at pi/2 + k pi, the poles
    of tan."""
    bad = []
    if op.name not in ("SIN", "COS", "TAN"):
        return bad
    shift = {"SIN": 0.5, "COS": 0.0, "TAN": 0.5}[op.name]
    for k in np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 20)):
        for m in range(math.floor(lo[k] / PI) - 2, math.ceil(hi[k] / PI) + 2):
            x = _PI * (m + shift)
            if not (arb(lo[k]) <= x and x <= arb(hi[k])):
                continue
            if op.name == "TAN":
                if not (el[k] == -INF and eh[k] == INF):
                    bad.append(f"TAN on [{lo[k]!r}, {hi[k]!r}] holds a pole, enclosure "
                               f"[{el[k]!r}, {eh[k]!r}]")
                continue
            val = -1.0 if m % 2 else 1.0  # sin((m + 1/2) pi) = cos(m pi) = (-1)^m
            if not (el[k] <= val <= eh[k]):
                bad.append(f"{op.name} on [{lo[k]!r}, {hi[k]!r}] reaches {val} at "
                           f"{m + shift} pi, enclosure [{el[k]!r}, {eh[k]!r}]")
    return bad


def _atan2_image(yl, yh, xl, xh, el, eh) -> list[str]:
    """A box touching the negative x axis reaches pi (at y = 0) and, if y < 0 inside,
    values down to -pi."""
    bad = []
    cut = (xl < 0) & (yl <= 0) & (yh >= 0)
    for k in np.flatnonzero(cut):
        if not (eh[k] == INF or arb(eh[k]) >= _PI):
            bad.append(f"ATAN2 y [{yl[k]!r}, {yh[k]!r}] x [{xl[k]!r}, {xh[k]!r}]: pi not in "
                       f"[{el[k]!r}, {eh[k]!r}]")
        if yl[k] < 0 and not (el[k] == -INF or arb(el[k]) <= -_PI):
            bad.append(f"ATAN2 y [{yl[k]!r}, {yh[k]!r}] x [{xl[k]!r}, {xh[k]!r}]: -pi (the "
                       f"limit from y < 0) not in [{el[k]!r}, {eh[k]!r}]")
    return bad


@dataclass
class Sample:
    """Argument intervals of one operation, points inside them and the exact values there
    (computed once per operation and seed, then reused for every enclosure checked)."""

    op: Op
    args_lo: list[np.ndarray]
    args_hi: list[np.ndarray]
    box: np.ndarray  # interval index of each point
    pts: np.ndarray  # (n_points, arity)
    refs: list  # exact value (arb or None) at each distinct point
    inv: np.ndarray  # distinct point of each point
    rl: np.ndarray  # doubles around the exact value of each point
    rh: np.ndarray
    defined: np.ndarray


def _sample(op: Op, args_lo: list[np.ndarray], args_hi: list[np.ndarray], box: np.ndarray,
            args: list[np.ndarray]) -> Sample:
    pts = np.stack(args, axis=1)
    uniq, inv = np.unique(pts, axis=0, return_inverse=True)
    inv = inv.ravel()
    refs = [op.ref(*[float(v) for v in u]) for u in uniq]
    rb = np.array([_bounds(r) for r in refs]).reshape(-1, 2)
    defined = np.array([r is not None and r.is_finite() for r in refs])[inv]
    return Sample(op, args_lo, args_hi, box, pts, refs, inv, rb[inv, 0], rb[inv, 1], defined)


@functools.cache
def sample(name: str, seed: int = 0, n_boxes: int = 1500) -> Sample:
    """The intervals and points on which operation ``name`` is checked (see the module
    docstring)."""
    op = OPS[name]
    rng = np.random.default_rng(seed)
    if op.arity == 1:
        lo, hi = unary_intervals(op.pools[0], rng)
        box, x = unary_points(op, lo, hi, rng)
        return _sample(op, [lo], [hi], box, [x])
    lx, hx = unary_intervals(op.pools[0], rng, 100)
    ly, hy = unary_intervals(op.pools[1], rng, 100)
    i = rng.integers(0, lx.size, n_boxes)
    j = rng.integers(0, ly.size, n_boxes)
    # plus every other degenerate pair of hard values
    gi, gj = np.meshgrid(np.flatnonzero(lx == hx)[::2], np.flatnonzero(ly == hy)[::2])
    i = np.concatenate([i, gi.ravel()])
    j = np.concatenate([j, gj.ravel()])
    al, ah, bl, bh = lx[i], hx[i], ly[j], hy[j]
    a, b, c, d = (np.clip(v, -MAX, MAX) for v in (al, ah, bl, bh))
    xs = [a, a, b, b] + _interior(al, ah, rng, 2) + [np.clip(0.0, a, b), a]
    ys = [c, d, c, d] + _interior(bl, bh, rng, 2) + [c, np.clip(0.0, c, d)]
    if name == "ATAN2":  # y just below and above the cut
        xs += [a, b]
        ys += [np.clip(-5e-324, c, d), np.clip(5e-324, c, d)]
    box = np.tile(np.arange(al.size), len(xs))
    return _sample(op, [al, bl], [ah, bh], box, [np.concatenate(xs), np.concatenate(ys)])


def _point_violations(s: Sample, el: np.ndarray, eh: np.ndarray, stop_after: int
                      ) -> list[str]:
    lo, hi = el[s.box], eh[s.box]
    sure = s.defined & (lo <= s.rl) & (s.rh <= hi)
    bad = []
    for k in np.flatnonzero(s.defined & ~sure):
        r = s.refs[s.inv[k]]
        point = tuple(float(v) for v in s.pts[k])
        if _decide(s.op, point, float(lo[k]), float(hi[k]), r):
            b = s.box[k]
            where = " x ".join(f"[{a[b]!r}, {z[b]!r}]" for a, z in zip(s.args_lo, s.args_hi,
                                                                    strict=True))
            bad.append(f"{s.op.name} on {where} at {point}: exact {r.mid().str(20)} not in "
                       f"[{lo[k]!r}, {hi[k]!r}]")
            if len(bad) >= stop_after:
                break
    return bad


def op_violations(name: str, seed: int = 0, stop_after: int = 10**9) -> list[str]:
    """Points (and non-attained extrema and limits) where the enclosure of operation
    ``name``, as found now (:attr:`Op.enclosure` is looked up on each call), misses the
    exact value; empty when sound on all the intervals tried."""
    s = sample(name, seed)
    fn = s.op.enclosure()
    with np.errstate(all="ignore"):
        el, eh = fn(*[v for pair in zip(s.args_lo, s.args_hi, strict=True)
                      for v in (pair[0].copy(), pair[1].copy())])
    el = np.broadcast_to(np.asarray(el, dtype=float), s.args_lo[0].shape)
    eh = np.broadcast_to(np.asarray(eh, dtype=float), s.args_lo[0].shape)
    bad = _point_violations(s, el, eh, stop_after)
    if s.op.arity == 1:
        lo, hi = s.args_lo[0], s.args_hi[0]
        bad += _image_violations(s.op, lo, hi, el, eh)
        bad += _limit_violations(s.op.name, s.op.limits, lo, hi, el, eh)
    elif name == "ATAN2":
        bad += _atan2_image(s.args_lo[0], s.args_hi[0], s.args_lo[1], s.args_hi[1], el, eh)
    return bad


# ----------------------------------------------------------------------------- tests
def test_every_supported_operation_has_a_reference():
    names = {v: k[3:] for k, v in vars(ca).items() if k.startswith("OP_")}
    supported = {names[c] for c in itv_opcodes._UNARY} | {names[c] for c in itv_opcodes._BINARY}
    assert supported == set(UNARY_REF) | set(BINARY_REF)


@pytest.mark.parametrize("name", sorted(OPS))
def test_enclosure_contains_exact_values(name):
    bad = op_violations(name)
    assert bad == [], f"{len(bad)} violations, e.g.\n" + "\n".join(bad[:8])


@pytest.mark.parametrize("name", sorted(set(UNARY_REF) | set(BINARY_REF)))
@np.errstate(over="ignore", invalid="ignore")
def test_interval_function_uses_the_checked_enclosure(name):
    """The enclosure an IntervalFunction applies for each operation code is the one checked
    above (same ends on a few intervals)."""
    code = getattr(ca, "OP_" + name)
    x = ca.SX.sym("x")
    y = ca.SX.sym("y")
    if name in UNARY_REF:
        f = ca.Function("f", [x], [ca.SX.unary(code, x)])
        lo = np.array([[-2.0], [0.25], [1.0], [-0.5]])
        hi = np.array([[-1.0], [0.75], [3.0], [0.5]])
        el, eh = OPS[name].enclosure()(lo[:, 0], hi[:, 0])
    else:
        f = ca.Function("f", [x, y], [ca.SX.binary(code, x, y)])
        lo = np.array([[-2.0, 0.5], [0.25, -1.0], [1.0, 1.0], [-0.5, -0.5]])
        hi = np.array([[-1.0, 2.0], [0.75, 1.0], [3.0, 3.0], [0.5, 0.0]])
        el, eh = OPS[name].enclosure()(lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1])
    assert {f.instruction_id(k) for k in range(f.n_instructions())} >= {code}
    gl, gh = IntervalFunction(f).enclose(lo, hi)
    np.testing.assert_array_equal(gl[:, 0], np.broadcast_to(el, (4,)))
    np.testing.assert_array_equal(gh[:, 0], np.broadcast_to(eh, (4,)))


# ----------------------------------------------------------------------------- libm cases
_ARB_OF = {"arctan": "atan", "arcsin": "asin", "arccos": "acos", "arcsinh": "asinh",
           "arccosh": "acosh", "arctanh": "atanh"}


def _exact(name: str, args: tuple[float, ...]) -> arb:
    if name == "arctan2":
        return arb.atan2(arb(args[0]), arb(args[1]))
    if name == "hypot":
        return (arb(args[0]) ** 2 + arb(args[1]) ** 2).sqrt()
    if name == "power":
        return _pow_ref(*args)
    return getattr(arb(args[0]), _ARB_OF.get(name, name))()


def test_stored_libm_references_are_exact():
    """Every line of the environment check's case list: the stored double is the nearest
    to the exact value and the residual is right to 1e-3 ulp."""
    cases = env._parse_cases()
    assert set(cases) == set(env.FUNCTIONS)
    for name, rows in cases.items():
        for args, ref, res in rows:
            r = _exact(name, args)
            near = float(r.mid())
            assert ref == near, (name, args)
            ulp = env._ulp_of_exact(np.array([ref]), np.array([res]))[0]
            assert abs(float(((r - arb(ref)) / arb(float(ulp))).mid()) - res) <= 1.5e-3, (
                name, args)


_EXACT_NUMPY = {"abs", "where", "minimum", "maximum", "isnan", "errstate", "fmin", "fmax",
                "ones_like", "sqrt", "sign", "ceil", "floor", "fmod", "pi", "inf", "nan",
                "nextafter", "ndarray", "finfo", "size"}       # size: an array's length


def test_every_numpy_function_of_the_enclosures_is_measured():
    """The NumPy calls of the scalar enclosures are IEEE-exact ones or functions the
    environment check measures."""
    used = set()
    for mod in (itv_scalar, itv_opcodes, itv_logic, itv_rounding):
        tree = ast.parse(inspect.getsource(mod))
        used |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                 and isinstance(n.value, ast.Name) and n.value.id == "np"}
    assert used - _EXACT_NUMPY <= set(env.FUNCTIONS)
    assert set(env.FUNCTIONS) <= used
