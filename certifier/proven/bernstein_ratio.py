"""The rational vector Bernstein bound of max ||p(x, u)|| / (1 + ||u||^2): the per-box
bound of the Coriolis torque over the faces of the cube of velocities
(:mod:`~robocert.certifier.proven.faces`), on the coefficients of the vector form of
:mod:`~robocert.certifier.proven.bernstein` (its contraction, coefficient norms and tail).
"""

from __future__ import annotations

import numpy as np

from robocert.certifier.interval.rounding import _U, _dn, _up
from robocert.certifier.proven.bernstein import (
    PASS_VECTOR_FLOATS,
    Transforms,
    _by_chunks,
    _coefficient_norms,
    _contract,
    _sizes,
    _tail_vec_norm,
)
from robocert.certifier.proven.trig_poly import _TINY, TrigPoly
from robocert.errors import IntervalError

__all__ = ["bernstein_vec_ratio_bound"]


def bernstein_vec_ratio_bound(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray,
                              quadratic: tuple[int, ...]) -> np.ndarray:
    """Upper bound (N,) of ||v(q)||_2 / d(q) over every q of each box, d = 1 + sum of
    q_j^2 over the polynomial variables ``quadratic`` (degree at most 2 in v); +inf where
    the form does not apply.

    In the Bernstein basis of degree 2 in each variable j of ``quadratic`` (v's
    coefficients raised to that degree where v has a lower one: (b0, b1) -> (b0, (b0 +
    b1) / 2, b1), b0 -> (b0, b0, b0)), W d = sum_alpha B_alpha w_alpha d_alpha with d_alpha
    = 1 + sum_j c_j (c = (a^2, a b, b^2) on the side [a, b]): W is a function of the other
    variables, d of these, so the coefficients of their product are the products.  With
    W v = sum_alpha B_alpha p_alpha and every w_alpha d_alpha > 0,

        v / d = sum_alpha [B_alpha w_alpha d_alpha / (W d)] p_alpha / (w_alpha d_alpha),

    a convex combination, so ||v|| / d <= max_alpha ||p_alpha|| / (w_alpha d_alpha): the
    rational Bernstein form, exact at the vertices (of the box as the angle transforms
    widen it) and quadratic in the width.  Where a
    side straddles 0 some d_alpha may be 0 or negative; the bound is then the vector
    bound of ||v|| over the least d on the box, 1 + sum_j mig(q_j)^2 (also taken where it
    is lower).  The modes above the kept degree add the norm of their magnitude bounds
    (d >= 1)."""
    if any(poly.angle[k] or poly.d[k] > 2 for k in quadratic):
        raise IntervalError("the variables of d must be polynomial of degree at most 2")
    return _by_chunks(poly, lo, hi, np.inf,
                      lambda p, a, b, t: _ratio_chunk(p, a, b, quadratic, t),
                      PASS_VECTOR_FLOATS // poly._cmid.shape[0])


def _raised(poly: TrigPoly, mid: np.ndarray, err: np.ndarray, wl: np.ndarray,
            quadratic: tuple[int, ...]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """The coefficients (N, E, J...) of :func:`_contract` with every variable of
    ``quadratic`` raised to degree 2, the error bound (each new coefficient is a mean of
    two, rounded once: at most u of the largest magnitude more), the lower ends of the
    weights (N, J...) and the sizes J."""
    n_box, n_entry = mid.shape[:2]
    sizes = _sizes(poly)
    mid = mid.reshape(n_box, n_entry, *sizes)
    wl = wl.reshape(n_box, *sizes)
    for pos, k in enumerate(poly._order):
        if k not in quadratic or sizes[pos] == 3:
            continue
        ax = pos + 2
        first = np.take(mid, [0], axis=ax)
        last = np.take(mid, [sizes[pos] - 1], axis=ax)
        mid = np.concatenate([first, 0.5 * first + 0.5 * last, last], axis=ax)
        err = _up(err + _up(np.abs(mid).reshape(n_box, -1).max(axis=1) * _U)) + _TINY
        wl = np.concatenate([np.take(wl, [0], axis=pos + 1)] * 3, axis=pos + 1)
        sizes[pos] = 3
    return mid, err, wl, sizes


def _ratio_chunk(poly: TrigPoly, lo: np.ndarray, hi: np.ndarray,
                 quadratic: tuple[int, ...], pre: Transforms | None = None) -> np.ndarray:
    """:func:`bernstein_vec_ratio_bound` on boxes that fit.  Every quotient of a
    coefficient norm (>= 0) over a lower bound of its weight is rounded to nearest and
    the largest is moved one ulp up: the exact quotient is within half an ulp of its
    float, so at most the float above it, which is at most the float above the largest."""
    n_box = lo.shape[0]
    mid, err, wl, _, ok, _ = _contract(poly, lo, hi, pre=pre)
    mid, err, wl, sizes = _raised(poly, mid, err, wl, quadratic)
    dl = np.ones((n_box,) + (1,) * len(sizes))      # lower ends of d_alpha, broadcast
    least = np.ones(n_box)
    for pos, k in enumerate(poly._order):
        if k not in quadratic:
            continue
        a, b = lo[:, k], hi[:, k]
        shape = [n_box] + [1] * len(sizes)
        shape[pos + 1] = 3
        dl = _dn(dl + np.stack([_dn(a * a), _dn(a * b), _dn(b * b)], 1).reshape(shape))
        mig = np.where((a <= 0) & (b >= 0), 0.0, np.minimum(np.abs(a), np.abs(b)))
        least = _dn(least + _dn(mig * mig))
    norm = _coefficient_norms(poly, mid.reshape(n_box, mid.shape[1], -1), err)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        crude = _up(_up((norm / wl.reshape(n_box, -1)).max(axis=1)) / least)
        weight = _dn(wl * dl).reshape(n_box, -1)
        rational = np.where((weight > 0.0).all(axis=1), _up((norm / weight).max(axis=1)),
                            np.inf)
    return np.where(ok, _up(np.minimum(crude, rational) + _tail_vec_norm(poly, lo, hi)),
                    np.inf)
