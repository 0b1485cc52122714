"""Second-order (Taylor-vertex) eigenvalue bounds of a symmetric matrix function on boxes.

For a box X with float centre c and a C^2 symmetric matrix function M, Taylor's theorem
with the Lagrange remainder, entry by entry, gives for every q in X

    M(q) = A(q - c) + R(q),   A(delta) = M(c) + sum_k delta_k dM/dq_k(c),
    R_e(q) = 1/2 sum_kl delta_k delta_l d^2 M_e / dq_k dq_l (xi_e),  xi_e in X,

so ``R(q)`` lies in the interval matrix ``[R] = sum_k 1/2 [0, r_k^2] [H_kk] +
sum_{k<l} [-r_k r_l, r_k r_l] [H_kl]`` (r_k >= |q_k - c_k| rounded up, [H] the natural
enclosure of the Hessian over X).  By Weyl's inequality ``lambda_min(M(q)) >=
lambda_min(A(q - c)) + lambda_min(R(q))``.  A is affine in delta and lambda_min is concave
on symmetric matrices, so lambda_min(A(delta)) is concave on the box ``X - c`` and its
minimum is at one of the 2^m vertices ``v - c`` (v_k in {lo_k, hi_k}).  Each vertex matrix
is enclosed rigorously (M(c) and dM/dq(c) by the interval function on the point c, the
vertex offsets rounded outward) and bounded by :func:`sym_eig_bounds`, and so is [R]:

    lambda_min(M(q)) >= min_v lo(lambda_min([A(v - c)])) + lo(lambda_min([R])),

and in the same way (lambda_max convex) ``lambda_max(M(q)) <= max_v hi(lambda_max([A(v -
c)])) + hi(lambda_max([R]))``.  The remainder is O(width^2), so unlike the centred form
(O(width)) the bound converges quadratically as the boxes shrink: it resolves a smallest
eigenvalue far below the size of the matrix (an arm whose lambda_min(D) is 0.2 % of its
lambda_max) with few boxes.  The forms ``sym_eig_lower_taylor2`` and
``sym_eig_upper_taylor2`` of :mod:`~robocert.certifier.proven.enclosures` take the tighter
of this bound and the centred one on each box.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from robocert.certifier.interval import IntervalFunction, sym_eig_bounds
from robocert.certifier.interval.function import _densify
from robocert.certifier.interval.rounding import _dn, _up
from robocert.certifier.interval.scalar import _add, _mul

__all__ = ["taylor_eig_bounds", "vertex_offsets", "remainder_enclosure", "is_entire"]

#: At most this many variables (2^m vertices per box).
MAX_VARIABLES = 8


def vertex_offsets(lo: np.ndarray, hi: np.ndarray, c: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosures [dl, dh] of v - c for every vertex v of every box, shape (N, 2^m, m):
    vertex j takes hi_k where bit k of j is set, else lo_k (rounded outward)."""
    m = lo.shape[1]
    bits = ((np.arange(2 ** m)[:, None] >> np.arange(m)[None, :]) & 1).astype(bool)
    v = np.where(bits[None, :, :], hi[:, None, :], lo[:, None, :])
    d = v - c[:, None, :]
    return _dn(d), _up(d)


def remainder_enclosure(hl: np.ndarray, hh: np.ndarray, r: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """[R] of the module docstring: ``hl, hh`` the Hessian enclosure, shape (N, E, m, m)
    (entry e, variables k, l), ``r`` the radii (N, m); returns (N, E)."""
    n, e, m, _ = hl.shape
    rl, rh = np.zeros((n, e)), np.zeros((n, e))
    for k in range(m):
        sq = _up(r[:, k] * r[:, k])
        half = _up(0.5 * sq)
        pl, ph = _mul(hl[:, :, k, k], hh[:, :, k, k], np.zeros((n, 1)), half[:, None])
        rl, rh = _add(rl, rh, pl, ph)
        for j in range(k + 1, m):
            rr = _up(r[:, k] * r[:, j])[:, None]
            # d_k d_l H_kl + d_l d_k H_lk = 2 d_k d_l H_kl, d_k d_l in [-r_k r_l, r_k r_l]
            pl, ph = _mul(hl[:, :, k, j], hh[:, :, k, j], -rr, rr)
            rl, rh = _add(rl, rh, pl, ph)
    return rl, rh


#: An enclosure of the Hessian of every output over boxes: (lo, hi) of shape (N, m) ->
#: (hl, hh) of shape (N, E, m, m) (entry e, variables k, l).
HessianEnclosure = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def taylor_eig_bounds(itv: IntervalFunction, lo: np.ndarray, hi: np.ndarray,
                      hessian: HessianEnclosure | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(lower bound of min lambda_min, upper bound of max lambda_max) of the symmetric
    matrix output of ``itv`` over each box (rows of ``lo``, ``hi``, shape (N, m)); -inf /
    +inf where an enclosure has no finite value, and on every box when ``itv`` holds an
    operation outside :data:`_ENTIRE` or more than :data:`MAX_VARIABLES` inputs.  See the
    module docstring.  ``hessian``: a second sound enclosure of the Hessian (such as
    :meth:`~robocert.certifier.proven.trig_poly.TrigPoly.hessian`), intersected
    with the natural one."""
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    n_box, m = lo.shape
    sp = itv.f.sparsity_out(0)
    rows, e = sp.size1(), sp.nnz()
    if m > MAX_VARIABLES or not is_entire(itv.f):
        return np.full(n_box, -np.inf), np.full(n_box, np.inf)
    c = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
    r = np.maximum(_up(hi - c), _up(c - lo))
    fl, fh = itv.enclose(c, c)                                    # (N, E)
    jl, jh = itv.jacobian.enclose(c, c)                           # (N, m E), (k, e) order
    jl, jh = jl.reshape(n_box, m, e), jh.reshape(n_box, m, e)
    dl, dh = vertex_offsets(lo, hi, c)                            # (N, V, m)
    al = np.broadcast_to(fl[:, None, :], (n_box, dl.shape[1], e)).copy()
    ah = np.broadcast_to(fh[:, None, :], al.shape).copy()
    for k in range(m):
        pl, ph = _mul(jl[:, None, k, :], jh[:, None, k, :], dl[:, :, k, None], dh[:, :, k, None])
        al, ah = _add(al, ah, pl, ph)
    hl, hh = itv.jacobian.jacobian.enclose(lo, hi)                # (N, m m E), (l, k, e)
    hl = hl.reshape(n_box, m, m, e).transpose(0, 3, 2, 1)
    hh = hh.reshape(n_box, m, m, e).transpose(0, 3, 2, 1)
    if hessian is not None:
        tl, th = hessian(lo, hi)
        hl, hh = np.fmax(hl, tl), np.fmin(hh, th)
    rl, rh = remainder_enclosure(hl, hh, r)
    v = al.shape[1]
    # [A(v - c)] + [R] per vertex: the remainder is weighed by the eigenvectors of each
    # vertex matrix (rotated Gershgorin of sym_eig_bounds), not added as its whole norm
    al, ah = _add(al, ah, rl[:, None, :], rh[:, None, :])
    ml, mh = _densify(sp, al.reshape(n_box * v, e), ah.reshape(n_box * v, e), 0, e)
    lam_lo, lam_hi = sym_eig_bounds(ml.reshape(-1, rows, rows), mh.reshape(-1, rows, rows))
    lower = lam_lo[:, 0].reshape(n_box, v).min(axis=1)
    upper = lam_hi[:, -1].reshape(n_box, v).max(axis=1)
    return (np.where(np.isnan(lower), -np.inf, lower),
            np.where(np.isnan(upper), np.inf, upper))


#: CasADi operations of entire (everywhere C^2) functions: sums and products of sines,
#: cosines and polynomials, the form of every model function of a serial chain.
_ENTIRE = frozenset({ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER, ca.OP_ASSIGN,
                     ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE,
                     ca.OP_SIN, ca.OP_COS})


def is_entire(f: ca.Function) -> bool:
    """Whether every operation of the SX function ``f`` is one of :data:`_ENTIRE`, so that
    f is C^2 on every box and Taylor's theorem applies (the check is structural)."""
    return all(f.instruction_id(k) in _ENTIRE for k in range(f.n_instructions()))
