"""Matrix Bernstein bounds of the eigenvalues of a trigonometric-polynomial matrix on boxes.

A symmetric matrix function D of proven :class:`~.trig_poly.TrigStructure` is, on a box, a
rational function of the tangent half-angles: for an angle x_k on [c_k - h_k, c_k + h_k]
write x_k = c_k + theta_k and t_k = tan(theta_k / 2) in [-tau_k, tau_k], tau_k >= tan(h_k /
2) (h_k < pi).  With d_k the degree kept in x_k,

    (1 + t^2)^d cos(n theta) + i (1 + t^2)^d sin(n theta) = (1 + i t)^(2 n) (1 + t^2)^(d - n),

so (1 + t_k^2)^(d_k) times every basis function of x_k is a polynomial of degree 2 d_k in
t_k (the rotation by c_k, cos(n x) = cos(n c) cos(n theta) - sin(n c) sin(n theta), mixes
the two of frequency n).  In u_k = t_k / tau_k in [-1, 1] each polynomial is written in the
Bernstein basis of degree 2 d_k on [-1, 1]; a polynomial variable x_k in [lo_k, hi_k] (a
prismatic offset, degree d_k <= 2) directly in that of degree d_k on [lo_k, hi_k].  Then,
for every q of the box,

    W(t) D(q) = P(t) = sum_alpha B_alpha(u) P_alpha,   W(t) = prod_k (1 + t_k^2)^(d_k)
              = sum_alpha B_alpha(u) w_alpha,

with B_alpha >= 0 the tensor-product Bernstein polynomials (they sum to 1), P_alpha the
matrix Bernstein coefficients and w_alpha those of W.  If every w_alpha > 0 and s w_alpha
<= lambda_min(P_alpha) for every alpha, then P(t) - s W(t) I = sum_alpha B_alpha (P_alpha -
s w_alpha I) is positive semidefinite, so lambda_min(D(q)) >= s, and in the same way
lambda_max(D(q)) <= max_alpha lambda_max(P_alpha) / w_alpha (the Bernstein bound of a
matrix polynomial, here of the half-angle form).  Unlike a Taylor form it needs no
remainder: its corner coefficients are W D at the box's vertices, and the others approach
the values of W D as the box shrinks, quadratically in its width.

The coefficients of D in the product basis are the interval coefficients of
:class:`~.trig_poly.TrigPoly` (modes up to frequency 2; the modes of frequency 3, zero when
the structural degree 3 is a true degree 2, are bounded in magnitude as there and their sum
moves every eigenvalue by at most its row-sum norm).  Each one-variable transform (the
rotation, the integer polynomials, the powers of tau and the exact rational Bernstein
matrix) is enclosed in interval arithmetic; the float coefficients are contracted with the
float transforms one variable after the other, and one bound of the error of every
coefficient of a box is carried along (:func:`_contract`).  Each P_alpha is then a float
matrix within that bound of the exact one, and its extreme eigenvalue is bounded by a
shifted Cholesky factorisation with a rigorous residual
(:func:`~robocert.certifier.interval.matrix.cholesky_lower_placed`), which holds at any
shift.  Only the least lambda_min(P_alpha) / w_alpha matters, so the shift of P_alpha is
placed at w_alpha times the least float lambda_min / w over every
:data:`SHIFT_STRIDE`-th coefficient of the box: below lambda_min(P_alpha) for most
coefficients, which then need no ``eigvalsh``; the few where the factorisation breaks
down (those that may be lower) are placed at their own float lambda_min.  Boxes with a side of
2 pi / 3 or more in an angle give no bound (-inf / +inf): there the weights approach 0
(at a side of pi one of them is 0).
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction
from functools import cache
from math import comb

import casadi as ca
import numpy as np

from robocert.certifier.interval.matrix import (
    _eta,
    _gamma,
    _mid_rad,
    _row_sum_up,
    _sum_factor,
    cholesky_lower_placed,
    interval_matmul,
    vec_norm2_upper,
)
from robocert.certifier.interval.opcodes import _UNARY
from robocert.certifier.interval.rounding import _U, _dn, _up
from robocert.certifier.interval.scalar import _mul, _sq
from robocert.certifier.proven.trig_poly import _TINY, TrigPoly

__all__ = ["MAX_HALF_WIDTH", "MAX_TERMS", "MAX_VEC_TERMS", "bernstein_eig_bound",
           "bernstein_vec_norm_bound", "too_wide", "wide_first"]

_SIN = _UNARY[ca.OP_SIN]
_COS = _UNARY[ca.OP_COS]
_TAN = _UNARY[ca.OP_TAN]

#: Largest half-width h of an angle's side for which the form is used (tau = tan(h / 2)
#: <= tan(pi / 6) = 0.577): wider sides make the weights w_alpha small or negative.
MAX_HALF_WIDTH = float(np.pi) / 3.0


def _float_enclosure(x: Fraction) -> tuple[float, float]:
    """[lo, hi]: the floats next to the rational x (equal when x is a float)."""
    f = float(x)
    if Fraction(f) == x:
        return f, f
    return (f, float(np.nextafter(f, np.inf))) if Fraction(f) < x else \
        (float(np.nextafter(f, -np.inf)), f)


@cache
def _bernstein_matrix(deg: int) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of the exact matrix K with b = K a: the Bernstein coefficients b_i of
    p(u) = sum_j a_j u^j on u in [-1, 1], p = sum_i b_i C(deg, i) s^i (1 - s)^(deg - i),
    u = 2 s - 1."""
    k = [[Fraction(0)] * (deg + 1) for _ in range(deg + 1)]
    for j in range(deg + 1):
        # u^j = sum_m C(j, m) 2^m s^m (-1)^(j - m); s^m = sum_(i >= m) C(i, m) / C(deg, m) B_i
        for m in range(j + 1):
            a = Fraction(comb(j, m) * 2 ** m * (-1) ** (j - m))
            for i in range(m, deg + 1):
                k[i][j] += a * Fraction(comb(i, m), comb(deg, m))
    enc = np.array([[_float_enclosure(v) for v in row] for row in k])
    return enc[..., 0], enc[..., 1]


@cache
def _half_angle_polys(d: int) -> np.ndarray:
    """Integer matrix (2 d + 1, 2 d + 1): column 0 the t-coefficients of (1 + t^2)^d,
    columns 2 n - 1 and 2 n those of (1 + t^2)^d cos(n theta) and (1 + t^2)^d sin(n theta)
    (real and imaginary parts of (1 + i t)^(2 n) (1 + t^2)^(d - n))."""
    out = np.zeros((2 * d + 1, 2 * d + 1))
    one_t2 = np.polynomial.Polynomial([1, 0, 1])
    for n in range(d + 1):
        re = np.polynomial.Polynomial([1])
        im = np.polynomial.Polynomial([0])
        for _ in range(2 * n):     # (re + i im) (1 + i t)
            re, im = re - im * np.polynomial.Polynomial([0, 1]), \
                im + re * np.polynomial.Polynomial([0, 1])
        re, im = re * one_t2 ** (d - n), im * one_t2 ** (d - n)
        cols = [(0, re)] if n == 0 else [(2 * n - 1, re), (2 * n, im)]
        for col, p in cols:
            c = p.coef
            out[: c.size, col] = c
    return out


def _half_width(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(c, h): the float centre of each side and an upper bound h of its half-width."""
    c = 0.5 * (lo + hi)
    return c, _up(np.maximum(_up(hi - c), _up(c - lo)))


def too_wide(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether each side (elementwise) is too wide for the form: its half-width, bounded
    as :func:`bernstein_eig_bound` bounds it, above :data:`MAX_HALF_WIDTH`."""
    return _half_width(lo, hi)[1] > MAX_HALF_WIDTH


def wide_first(angle: tuple[bool, ...], score: Callable[[np.ndarray, np.ndarray], np.ndarray]
               ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """A split score: the angle sides (``angle[k]``) too wide for the form
    (:func:`too_wide`) first, widest first, then ``score``; it steers a search only."""
    mask = np.array(angle, dtype=bool)

    def wrapped(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        wide = mask[None, :] & too_wide(lo, hi)
        return np.where(wide, 1e100 * (hi - lo), score(lo, hi))
    return wrapped


def _angle_transform(d: int, lo: np.ndarray, hi: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ml, mh, ok): the interval matrix (N, 2 d + 1, 2 d + 1) from the coefficients of one
    angle's basis 1, cos x, sin x, ... to the Bernstein coefficients of (1 + t^2)^d times
    the function in u (module docstring), and whether the box's side allows the form."""
    n_box = lo.shape[0]
    c, h = _half_width(lo, hi)
    ok = h <= MAX_HALF_WIDTH
    h = np.where(ok, h, 0.0)
    tau = _TAN(_dn(0.5 * h), _up(0.5 * h))[1]        # tau >= tan(h / 2)
    # powers tau^j, j = 0 .. 2d (exact values of the float tau, enclosed)
    deg = 2 * d
    pl, ph = np.ones((n_box, deg + 1)), np.ones((n_box, deg + 1))
    for j in range(1, deg + 1):
        pl[:, j], ph[:, j] = _mul(pl[:, j - 1], ph[:, j - 1], tau, tau)
    poly = _half_angle_polys(d)                           # t-monomial j x theta-mode
    kl, kh = _bernstein_matrix(deg)
    # G = K diag(tau^j) poly: (N, deg+1, 2d+1)
    sl, sh = _mul(pl[:, :, None], ph[:, :, None], poly[None], poly[None])
    gl, gh = interval_matmul(kl[None], kh[None], sl, sh)
    # R(c): x-mode coefficients -> theta-mode coefficients
    rl = np.zeros((n_box, deg + 1, deg + 1))
    rh = np.zeros_like(rl)
    rl[:, 0, 0] = rh[:, 0, 0] = 1.0
    for n in range(1, d + 1):
        xl, xh = _dn(n * c), _up(n * c)
        cl, ch = _COS(xl, xh)
        snl, snh = _SIN(xl, xh)
        i, j = 2 * n - 1, 2 * n
        # theta-cos coefficient: a_c cos(nc) + a_s sin(nc); theta-sin: -a_c sin(nc) + a_s cos(nc)
        rl[:, i, i], rh[:, i, i] = cl, ch
        rl[:, i, j], rh[:, i, j] = snl, snh
        rl[:, j, i], rh[:, j, i] = -snh, -snl
        rl[:, j, j], rh[:, j, j] = cl, ch
    ml, mh = interval_matmul(gl, gh, rl, rh)
    return ml, mh, ok


def _poly_transform(d: int, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The interval matrix (N, d + 1, d + 1) from the coefficients of 1, x, x^2 to the
    Bernstein coefficients of degree d on [lo, hi]."""
    n_box = lo.shape[0]
    ml, mh = np.zeros((n_box, d + 1, d + 1)), np.zeros((n_box, d + 1, d + 1))
    ml[:, :, 0] = mh[:, :, 0] = 1.0
    if d == 1:
        ml[:, 0, 1] = mh[:, 0, 1] = lo
        ml[:, 1, 1] = mh[:, 1, 1] = hi
    elif d == 2:
        ml[:, 0, 1] = mh[:, 0, 1] = lo
        ml[:, 1, 1], mh[:, 1, 1] = _dn(0.5 * (lo + hi)), _up(0.5 * (lo + hi))
        ml[:, 2, 1] = mh[:, 2, 1] = hi
        ml[:, 0, 2], mh[:, 0, 2] = _sq(lo, lo)
        ml[:, 1, 2], mh[:, 1, 2] = _mul(lo, lo, hi, hi)
        ml[:, 2, 2], mh[:, 2, 2] = _sq(hi, hi)
    return ml, mh


#: The form is used on matrices of at most this many trigonometric terms per entry (5
#: angles of degree 2, the UR5): the Bernstein coefficient matrices per box are as many.
#: Measured on the Panda (6 angles, 15 625 terms): 0.3 s per box, and 4 096 boxes before
#: every side is below 2 pi / 3; after 1 560 s its sigma searches stood at -47.7 and 53.3
#: (5 119 boxes each), looser than the Taylor-vertex form, so it is not used there.
MAX_TERMS = 5 ** 5

#: The vector form (:func:`bernstein_vec_norm_bound`) is used on functions of at most this
#: many terms per entry: without eigenvalues a coefficient costs a few flops per entry.
#: Measured on the Coriolis torque of the random 5-joint arms of ``tests.random_serial``
#: written in theta_1 (medians of 5 runs of 32 boxes): 6 000 terms (seed 4) 0.9 ms per
#: box; 93 750 (seed 5) 10.5 ms; 234 375 (seed 8) 34 ms, where 14 847 boxes (400 s) left
#: 13.6 %.  In phi = 2 theta_1 (:mod:`~.torque`) the terms are 3 600, 56 250 and 140 625.
MAX_VEC_TERMS = 100_000

#: At most this many coefficient matrices (boxes times Bernstein coefficients) per pass:
#: the boxes are bounded in chunks (each box's bound does not depend on the others).
PASS_MATRICES = 1 << 15

#: At most this many floats of coefficient vectors (boxes times Bernstein coefficients
#: times distinct entries) per pass of the vector form: its one-variable transforms are
#: built once per pass, so a pass holds several boxes where the matrices would hold one,
#: but few enough to stay in cache (seed 5 above: 2 boxes per pass 16-18 ms per box, 8
#: boxes 26-28 ms, single runs).
PASS_VECTOR_FLOATS = 1 << 20

#: The shifts of the coefficients' factorisations are placed from the float eigenvalues
#: of every this many-th coefficient of a box (:func:`_eig_chunk`); the others need one
#: factorisation each, and an ``eigvalsh`` only when it breaks down.
SHIFT_STRIDE = 16


def bernstein_eig_bound(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray, sense: int
                        ) -> np.ndarray:
    """For ``sense`` -1 a lower bound (N,) of lambda_min(D(q)), for +1 an upper bound of
    lambda_max(D(q)), for 0 an upper bound of the spectral norm ||D(q)||_2 = max(
    lambda_max, -lambda_min), over every q of each box (rows of ``lo``, ``hi``), by the
    module docstring; -inf / +inf where the form does not apply (+inf for sense 0)."""
    return _by_chunks(poly, lo, hi, -np.inf if sense < 0 else np.inf,
                      lambda p, a, b, t: _eig_chunk(p, a, b, sense, t), PASS_MATRICES)


def bernstein_vec_norm_bound(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray,
                             stack: bool = False) -> np.ndarray:
    """Upper bound (N,) of the Euclidean norm ||v(q)||_2 of a column-vector function v of
    proven structure over every q of each box; +inf where the form does not apply.

    As for a matrix, W(t) v(q) = sum_alpha B_alpha(u) p_alpha with vector coefficients
    p_alpha (module docstring), so by the triangle inequality ||v(q)|| W(t) <= sum_alpha
    B_alpha(u) ||p_alpha||, which is at most U W(t) when ||p_alpha|| <= U w_alpha for every
    alpha (all w_alpha > 0): U = max_alpha ||p_alpha|| / w_alpha.  With the float
    coefficients within err of the exact ones in every entry, ||p_alpha|| <= ||p^_alpha|| +
    sqrt(m) err for m entries; the modes above the kept degree add the norm of their
    magnitude bounds.

    With ``stack`` an angle whose side is too wide for the half-angle form is not
    transformed: its modes m (1, cos x, sin x, ...) stay, v = sum_m b_m(x) v_m with
    |b_m| <= 1 on any side, so ||v|| W' <= sum_alpha' B_alpha' sum_m ||p_alpha' m|| (W'
    and alpha' over the other variables) and U = max_alpha' sum_m ||p_alpha' m|| /
    w_alpha', the sums rounded up: a bound on every box, first order in the modes of the
    wide angles (:func:`_vec_chunk`)."""
    return _by_chunks(poly, lo, hi, np.inf, lambda p, a, b, t: _vec_chunk(p, a, b, stack, t),
                      PASS_VECTOR_FLOATS // poly._cmid.shape[0], every=stack)


#: The one-variable transforms of a set of boxes, in contraction order: per variable the
#: interval matrix (lower, upper) and, for an angle, whether each side allows the form.
Transforms = list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]


def _transforms(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray) -> Transforms:
    """The transforms of :func:`_angle_transform` and :func:`_poly_transform` of every box
    (each box's own, so that computing them for many boxes at once changes nothing)."""
    return [_angle_transform(poly._kept[k], lo[:, k], hi[:, k]) if poly.angle[k]
            else (*_poly_transform(poly._kept[k], lo[:, k], hi[:, k]), None)
            for k in poly._order]


def _by_chunks(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray, empty: float,
               chunk: Callable[[TrigPoly, np.ndarray, np.ndarray, Transforms], np.ndarray],
               per_pass: int, every: bool = False) -> np.ndarray:
    """``chunk`` on the boxes whose angle sides allow the form (``every``: on all), a pass
    of at most ``per_pass`` Bernstein coefficients (boxes times coefficients) at a time,
    with their transforms (computed once for all of them); ``empty`` on the others (where
    the form gives no bound, so they are not contracted)."""
    sizes = _sizes(poly)
    angle = np.array(poly.angle, dtype=bool)
    fits = np.ones(lo.shape[0], dtype=bool) if every else \
        ~(angle[None, :] & too_wide(lo, hi)).any(axis=1)
    out = np.full(lo.shape[0], empty)
    rows = np.flatnonzero(fits)
    if not rows.size:
        return out
    step = max(1, per_pass // int(np.prod(sizes)))
    every_t = _transforms(poly, lo[rows], hi[rows])
    for i in range(0, rows.size, step):
        part = rows[i:i + step]
        t = [(tl[i:i + step], th[i:i + step], None if good is None else good[i:i + step])
             for tl, th, good in every_t]
        out[part] = chunk(poly, lo[part], hi[part], t)
    return out


def _sizes(poly: TrigPoly) -> list[int]:
    """Bernstein coefficients per variable, in contraction order."""
    return [2 * poly._kept[k] + 1 if poly.angle[k] else poly._kept[k] + 1
            for k in poly._order]


def _eig_chunk(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray, sense: int,
               pre: Transforms | None = None) -> np.ndarray:
    """:func:`bernstein_eig_bound` on boxes that fit (module docstring)."""
    n_box = lo.shape[0]
    mid, err, wl, wh, ok, _ = _contract(poly, lo, hi, pre=pre)
    n_coef = wl.shape[1]
    dm = _gather(poly, np.swapaxes(mid, 1, 2).reshape(n_box * n_coef, -1))
    dr = np.broadcast_to(np.repeat(err, n_coef)[:, None, None], dm.shape)
    # only symmetric members: entries (i, j) and (j, i) enclose the same number; each box
    # whose float coefficients are not symmetric is made so (each on its own, so that a
    # box's bound does not depend on the others of its batch)
    asym = (dm != np.swapaxes(dm, -1, -2)).reshape(n_box, -1).any(axis=1)
    if asym.any():
        sl, sh = _dn(dm - dr), _up(dm + dr)
        sm, sr = _mid_rad(np.maximum(sl, np.swapaxes(sl, -1, -2)),
                          np.minimum(sh, np.swapaxes(sh, -1, -2)))
        pick = np.repeat(asym, n_coef)[:, None, None]
        dm, dr = np.where(pick, sm, dm), np.where(pick, sr, dr)
    tail = _tail_norm(poly, lo, hi)
    lam = _sampled_eigs(dm.reshape(n_box, n_coef, *dm.shape[1:]), wl)
    # lambda_max(D) = -lambda_min(-D)
    low = _placed_lower(dm, dr, lam[:, :, 0].min(axis=1), wl) if sense <= 0 else None
    high = -_placed_lower(-dm, dr, -lam[:, :, -1].max(axis=1), wl) if sense >= 0 else None
    if high is None:
        return np.where(ok, _dn(_lowest(low, wl, wh) - tail), -np.inf)
    if low is None:
        return np.where(ok, _up(_highest(high, wl, wh) + tail), np.inf)
    norm = np.maximum(_highest(high, wl, wh), -_lowest(low, wl, wh))
    return np.where(ok, _up(norm + tail), np.inf)


def _placed_lower(dm: np.ndarray, dr: np.ndarray, least: np.ndarray, wl: np.ndarray
                  ) -> np.ndarray:
    """Lower bounds (N, C) of lambda_min of the coefficient matrices (``dm``, ``dr`` (N C,
    n, n)), each factorisation shifted at w_alpha times its box's ``least`` (N,) sampled
    lambda_min / w (:func:`~robocert.certifier.interval.matrix.cholesky_lower_placed`)."""
    guess = least[:, None] * wl
    return cholesky_lower_placed(dm, dr, guess.ravel()).reshape(wl.shape)


def _sampled_eigs(mats: np.ndarray, wl: np.ndarray) -> np.ndarray:
    """The float eigenvalues over the weight (N, S, n) of every :data:`SHIFT_STRIDE`-th
    coefficient matrix of each box (``mats`` (N, C, n, n), ``wl`` (N, C)); they only place
    the shifts of the factorisations (non-finite entries give NaN)."""
    sample = mats[:, ::SHIFT_STRIDE]
    good = np.isfinite(sample).all(axis=(-2, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.linalg.eigvalsh(np.where(good[..., None, None], sample, 0.0))
        return np.where(good[..., None], lam / wl[:, ::SHIFT_STRIDE, None], np.nan)


def _vec_chunk(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray, stack: bool = False,
               pre: Transforms | None = None) -> np.ndarray:
    """:func:`bernstein_vec_norm_bound` on boxes that fit: per coefficient the norm over
    every non-zero entry (a repeated entry counts each time) of the float vector plus
    sqrt(m) err, over the lower end of its weight; with ``stack`` those quotients summed
    over the modes of each angle too wide for the form (a float sum of k non-negative
    terms rounded up by its factor); the largest, plus the norm of the tail bounds."""
    mid, err, wl, wh, ok, stacked = _contract(poly, lo, hi, stack, pre)
    norm = _coefficient_norms(poly, mid, err)
    tail = _tail_vec_norm(poly, lo, hi)
    if not stacked.any():
        return np.where(ok, _up(_highest(norm, wl, wh) + tail), np.inf)
    sizes = _sizes(poly)
    n_box = lo.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = _up(norm / wl).reshape(n_box, *sizes)       # norm >= 0, wl > 0 where ok
    for pos, size in enumerate(sizes):
        rows = stacked[:, pos]
        if rows.any():
            total = _up(r.sum(axis=pos + 1, keepdims=True) * _sum_factor(size) + _eta(size))
            r = np.where(rows.reshape((-1,) + (1,) * len(sizes)),
                         np.broadcast_to(total, r.shape), r)
    return np.where(ok, _up(r.reshape(n_box, -1).max(axis=1) + tail), np.inf)


def _coefficient_norms(poly: TrigPoly, mid: np.ndarray, err: np.ndarray) -> np.ndarray:
    """Upper bounds (N, coefficients) of the norms of the exact vector coefficients: the
    norm over every non-zero entry (a repeated entry counts each time) of the float
    coefficients ``mid`` (N, E distinct, coefficients) plus sqrt(m) ``err``."""
    entries = np.asarray(poly._entry).ravel()                # the non-zero entries
    m = entries.size
    norm = vec_norm2_upper(mid[:, entries], axis=1)
    return _up(norm + _up(float(_up(np.sqrt(m))) * err)[:, None])


def _tail_vec_norm(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper bound (N,) of the norm of the modes above the kept degree over each box."""
    entries = np.asarray(poly._entry).ravel()
    return vec_norm2_upper(poly._tail((0,) * lo.shape[1], lo, hi)[:, entries])


def _lowest(low: np.ndarray, wl: np.ndarray, wh: np.ndarray) -> np.ndarray:
    """min over the coefficients of low_alpha / w_alpha, rounded down (N,), for positive
    weights w_alpha in [wl, wh] (the smallest quotient is low / wh for low >= 0, low / wl
    for low < 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _dn(np.where(low >= 0.0, low / wh, low / wl)).min(axis=1)


def _highest(high: np.ndarray, wl: np.ndarray, wh: np.ndarray) -> np.ndarray:
    """max over the coefficients of high_alpha / w_alpha, rounded up (N,), for positive
    weights w_alpha in [wl, wh]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _up(np.where(high >= 0.0, high / wl, high / wh)).max(axis=1)


def _contract(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray, stack: bool = False,
              pre: Transforms | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                         np.ndarray]:
    """(Y, err, wl, wh, ok, stacked): the float Bernstein coefficients Y (N, E distinct,
    J_first, ..., J_last) of every box (variables in the contraction order), a bound err
    (N,) of |Y - P| over all of them (P the exact coefficients), the enclosures (N,
    J_first ... J_last) of the weights, whether every angle's side allows the form and
    every weight is positive, and (N, variables in the contraction order) which angles
    kept their modes: with ``stack``, an angle whose side is too wide is contracted with
    the identity (exact) and its weight factor is 1 for every mode, and its side does not
    make ok False.  ``pre`` holds the boxes' transforms (:func:`_transforms`) when they
    are computed already.

    Each variable's step is Y_k = fl(Y_(k-1) x_k T^_k), one gemm per box: the first on
    the contiguous :attr:`~.trig_poly.TrigPoly._cmid_front` (its last axis), each later
    one on the leading axis of the previous result through a transposed operand, with the
    new axis appended, so that no step copies.  With the float transform T^_k within
    rho_k of the exact T_k, ||.|| the largest magnitude, a^_k and a_k the largest row sums
    of |T^_k| and |T^_k| + rho_k, p_k that of rho_k and gamma_k that of the dot products
    of n_k terms (any order), the error E_k = Y_k - Z_k (Z_k the exact contraction of the
    exact coefficients) satisfies ||E_k|| <= gamma_k b_(k-1) a^_k + b_(k-1) p_k +
    ||E_(k-1)|| a_k, with b_k = (1 + gamma_k) b_(k-1) a^_k >= ||Y_k||, b_0 = ||c^|| and
    ||E_0|| the coefficients' radius; every step is rounded up, plus 2^-1020 for
    underflow.  The weights are products of one interval per variable (the images of the
    constant mode), taken as the products of the lower and of the upper ends: the ends of
    the product where every factor is positive.  Where one factor's lower end is not
    positive, its product with the first coefficients of the others ((1 + tau^2)^d and 1,
    positive) has a lower end that is not positive, so ok is False."""
    n_box = lo.shape[0]
    beta = np.full(n_box, float(np.abs(poly._cmid).max()))
    err = np.full(n_box, float(np.max(poly._crad)))
    wl, wh = np.ones((n_box, 1)), np.ones((n_box, 1))
    ok = np.ones(n_box, dtype=bool)
    mid = None
    stacked = np.zeros((n_box, len(poly._order)), dtype=bool)
    if pre is None:
        pre = _transforms(poly, lo, hi)
    for pos, (tl, th, good) in enumerate(pre):
        if good is not None:
            if stack:
                stacked[:, pos] = wide = ~good
                eye = np.eye(tl.shape[-1])[None]
                tl, th = np.where(wide[:, None, None], eye, tl), np.where(wide[:, None, None],
                                                                          eye, th)
            else:
                ok &= good
        # weights: the images of the constant mode, multiplied over the variables (1 for
        # every mode of a stacked angle)
        fl = np.where(stacked[:, pos, None], 1.0, tl[:, :, 0])
        fh = np.where(stacked[:, pos, None], 1.0, th[:, :, 0])
        with np.errstate(invalid="ignore", over="ignore"):
            wl = _dn(wl[:, :, None] * fl[:, None, :]).reshape(n_box, -1)
            wh = _up(wh[:, :, None] * fh[:, None, :]).reshape(n_box, -1)
        tm, tr = _mid_rad(tl, th)
        n = tm.shape[-1]
        g = _gamma(n)
        a_hat = _row_sum_up(np.abs(tm))
        a = _row_sum_up(_up(np.abs(tm) + tr))
        p = _row_sum_up(tr)
        if mid is None:
            front = poly._cmid_front
            left = np.broadcast_to(front.reshape(-1, n), (n_box, front.size // n, n))
        else:
            left = np.swapaxes(mid.reshape(n_box, n, -1), 1, 2)
        mid = np.matmul(left, np.swapaxes(tm, 1, 2))
        err = _up(_up(_up(g * _up(beta * a_hat)) + _up(beta * p)) + _up(err * a)) + _TINY
        beta = _up(_up(beta * a_hat) * (1.0 + g))
    ok &= (wl > 0.0).all(axis=1)
    return mid.reshape(n_box, poly._cmid.shape[0], -1), err, wl, wh, ok, stacked


def _gather(poly: TrigPoly, v: np.ndarray) -> np.ndarray:
    """The dense matrices (B, n, n) of values (B, E distinct) of the distinct entries."""
    sp = poly.sparsity
    n = sp.size1()
    index = np.full(n * n, v.shape[1])              # structural zeros: an appended column
    rows, cols = np.asarray(sp.row(), dtype=int), np.asarray(sp.get_col(), dtype=int)
    index[rows * n + cols] = np.asarray(poly._entry).ravel()
    return np.concatenate([v, np.zeros((v.shape[0], 1))], 1)[:, index].reshape(-1, n, n)


def _tail_norm(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper bound (N,) of ||T(q)||_2 over each box, T the modes of frequency above the
    kept degree: the largest row sum of the entries' magnitude bounds."""
    m = lo.shape[1]
    t = poly._tail((0,) * m, lo, hi)                           # (N, E distinct)
    if not t.any():
        return np.zeros(lo.shape[0])
    dense = _gather(poly, t)
    rows = np.abs(dense).sum(axis=2)
    return _up(rows.max(axis=1) * (1.0 + 4.0 * dense.shape[2] * _U))
