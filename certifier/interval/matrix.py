"""Proven bounds of spectral quantities over interval matrices.

:func:`norm2_upper_nonneg`, :func:`norm2_upper` and :func:`inv_norm2_upper` bound spectral
norms, :func:`sym_eig_bounds` the eigenvalues of symmetric interval matrices (Weyl,
rotated and scaled Gershgorin, Ostrowski); their docstrings give the theorem each one uses.
Every float operation of the checks is rounded outward, with Higham's ``gamma_k`` bounds
for sums and dot products (:func:`_gamma`), so the results are proven bounds.
"""

from __future__ import annotations

import numpy as np

from robocert.certifier.interval.environment import ensure_environment
from robocert.certifier.interval.rounding import _INF, _U, _dn, _up
from robocert.certifier.interval.scalar import _add, _mul

__all__ = ["norm2_upper", "norm2_upper_nonneg", "inv_norm2_upper", "sym_eig_bounds",
           "cholesky_eig_lower", "cholesky_lower_placed", "interval_matmul",
           "vec_norm2_upper"]


def _gamma(k: int) -> float:
    """Upper bound of gamma_k = k u / (1 - k u) (Higham, Accuracy and Stability, 3.1)."""
    return float(_up(_up(k * _U) / _dn(1.0 - k * _U)))


def _sum_factor(k: int) -> float:
    """Factor F with exact <= F * computed, for a float sum/dot product of k non-negative
    terms (the computed value is >= (1 - gamma_k) times the exact one)."""
    return float(_up(1.0 / _dn(1.0 - _gamma(k))))


def _eta(k: int) -> float:
    """Absolute bound of underflow in k products (half a subnormal ulp each, doubled)."""
    return k * 2.0**-1073


def interval_matmul(al: np.ndarray, ah: np.ndarray, bl: np.ndarray, bh: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``A B`` for interval matrices (nb, m, k) and (nb, k, c) (a leading
    size 1 broadcasts), each product and sum rounded outward."""
    sl, sh = _mul(al[:, :, 0, None], ah[:, :, 0, None], bl[:, None, 0, :], bh[:, None, 0, :])
    for k in range(1, al.shape[-1]):
        pl, ph = _mul(al[:, :, k, None], ah[:, :, k, None], bl[:, None, k, :],
                      bh[:, None, k, :])
        sl, sh = _add(sl, sh, pl, ph)
    return sl, sh


def _matmul_up_nonneg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Entrywise upper bound of the exact product of non-negative matrices."""
    k = a.shape[-1]
    return _up(np.matmul(a, b) * _sum_factor(k) + _eta(k))


def _matmul_point(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Computed product C of point matrices and a radius R with |A B - C| <= R."""
    k = a.shape[-1]
    c = np.matmul(a, b)
    g = _gamma(k)
    r = _up(_matmul_up_nonneg(np.abs(a), np.abs(b)) * g + _eta(k))
    return c, r


def norm2_upper_nonneg(m: np.ndarray, iterations: int = 12) -> np.ndarray:
    """Upper bound of the spectral norm of non-negative matrices m (n_boxes, r, c).

    Two sound bounds, the smaller is returned:

    * Collatz-Wielandt: for a non-negative square B and any entrywise positive v,
      ``rho(B) <= max_i (B v)_i / v_i``; with ``B = m^T m`` and v from a few power
      iterations, ``||m||_2 = sqrt(rho(B))`` is bounded tightly.
    * Frobenius: ``||m||_2 <= ||m||_F``.

    Every float operation is rounded upward (Higham's gamma_k bounds for sums of
    non-negative terms), so the result is a proven bound.
    """
    ensure_environment()
    m = np.asarray(m, dtype=float)
    r, c = m.shape[-2], m.shape[-1]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        fro = _up(np.sqrt(_up(np.sum(m * m, axis=(-2, -1)) * _sum_factor(r * c + 1)
                              + _eta(r * c))))
        mt = np.swapaxes(m, -1, -2)
        v = np.ones(m.shape[:-2] + (c, 1))
        for _ in range(iterations):
            v = mt @ (m @ v)
            v = v / np.maximum(v.max(axis=-2, keepdims=True), 1e-300)
        v = np.maximum(v, 1e-6)
        w = _matmul_up_nonneg(m, v)
        z = _matmul_up_nonneg(mt, w)
        rho = _up(np.max(z / v, axis=(-2, -1)))
        cw = _up(np.sqrt(rho))
    out = np.fmin(fro, cw)
    return np.where(np.isfinite(m).all(axis=(-2, -1)), out, _INF)


def norm2_upper(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper bound of ``max ||A||_2`` over interval matrices ``lo <= A <= hi``.

    The smaller of two sound bounds:

    * ``|A| <= M = max(|lo|, |hi|)`` entrywise, so ``||A|| <= ||M||`` (Lemma 2.4 of the
      Gunawardana thesis), bounded by :func:`norm2_upper_nonneg`;
    * ``A = A_c + E`` with ``|E| <= Delta``: ``||A|| <= ||A_c|| + ||Delta||``, where
      ``||A_c||^2 = lambda_max(A_c^T A_c)`` is bounded by :func:`sym_eig_bounds` applied to a
      rigorous enclosure of ``A_c^T A_c`` (tight for narrow boxes and signed entries).

    Args:
        lo, hi: arrays (n_boxes, r, c).

    Returns:
        array (n_boxes,) of upper bounds.
    """
    ensure_environment()
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    magnitude = norm2_upper_nonneg(np.maximum(np.abs(lo), np.abs(hi)))
    with np.errstate(invalid="ignore", over="ignore"):
        ac, delta = _mid_rad(lo, hi)
        gram, rad = _matmul_point(np.swapaxes(ac, -1, -2), ac)
        _, lam_hi = sym_eig_bounds(_dn(gram - rad), _up(gram + rad))
        centre = _up(np.sqrt(np.maximum(lam_hi[:, -1], 0.0)))
        split = _up(centre + norm2_upper_nonneg(delta))
    return np.fmin(magnitude, np.where(np.isnan(split), _INF, split))


def vec_norm2_upper(v: np.ndarray, axis: int = -1) -> np.ndarray:
    """Upper bound of the Euclidean norm of the float vectors along ``axis`` of v: the
    float sum S of the k float squares, S / (1 - gamma_k) + k 2^-1073, its root rounded
    up.  Each square is v_i^2 (1 + d_i) + e_i with |d_i| <= u and |e_i| <= 2^-1075
    (underflow), and a float sum of k non-negative terms in any order is at least (1 -
    gamma_(k-1)) times the exact one, so S >= (1 - u)(1 - gamma_(k-1)) sum v_i^2 - k
    2^-1075 >= (1 - gamma_k) sum v_i^2 - k 2^-1075."""
    v = np.asarray(v, dtype=float)
    k = v.shape[axis]
    sq = (v * v).sum(axis=axis) * _sum_factor(k) + _eta(k)
    return _up(np.sqrt(_up(sq)))


def _mid_rad(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint c (float) and radius d with [lo, hi] inside [c - d, c + d]."""
    c = 0.5 * np.asarray(lo, dtype=float) + 0.5 * np.asarray(hi, dtype=float)
    d = np.maximum(_up(hi - c), _up(c - lo))
    return c, np.maximum(d, 0.0)


def _inv_batched(a: np.ndarray) -> np.ndarray:
    """Float inverse per matrix; NaN for singular or non-finite ones."""
    out = np.full_like(a, np.nan)
    ok = np.isfinite(a).all(axis=(-2, -1))
    try:
        out[ok] = np.linalg.inv(a[ok])
    except np.linalg.LinAlgError:
        for i in np.flatnonzero(ok):
            try:
                out[i] = np.linalg.inv(a[i])
            except np.linalg.LinAlgError:
                continue
    return out


def inv_norm2_upper(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper bound of ``max ||A^{-1}||_2`` over square interval matrices ``lo <= A <= hi``.

    With ``A = A_c + E``, ``|E| <= Delta`` (midpoint/radius form):

    1. ``X ~ A_c^{-1}`` in floats; the residual ``R = I - X A_c`` is enclosed rigorously and
       ``r >= ||R||``.  If ``r < 1``, ``A_c^{-1} = (I - R)^{-1} X`` (Neumann series) gives
       ``beta = ||X|| / (1 - r) >= ||A_c^{-1}||``.
    2. ``A^{-1} = (I + A_c^{-1} E)^{-1} A_c^{-1}`` gives
       ``||A^{-1}|| <= beta / (1 - beta ||Delta||)`` when ``beta ||Delta|| < 1``
       (``||E|| <= ||Delta||`` by Lemma 2.4 of the Gunawardana thesis).

    Returns +inf for a box where either denominator is not positive (the box may hold a
    singular matrix, or the centre is too ill-conditioned to certify).

    Args:
        lo, hi: arrays (n_boxes, n, n).

    Returns:
        array (n_boxes,) of upper bounds.
    """
    ensure_environment()
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    n = lo.shape[-1]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        ac, delta = _mid_rad(lo, hi)
        x = _inv_batched(ac)
        p, rp = _matmul_point(x, ac)
        eye = np.eye(n)
        rmag = _up(_up(np.abs(eye - p)) + rp)
        r = norm2_upper_nonneg(rmag)
        beta = _up(norm2_upper(x, x) / _dn(1.0 - r))
        t = _up(beta * norm2_upper_nonneg(delta))
        bound = _up(beta / _dn(1.0 - t))
    ok = (r < 1.0) & (t < 1.0) & np.isfinite(bound)
    return np.where(ok, bound, _INF)


def _rotated(lo: np.ndarray, hi: np.ndarray):
    """Centre basis of symmetric interval matrices (helper of :func:`sym_eig_bounds`).

    Returns ``(ok, b, rb, rd, eta, dd)``: ``V`` are float eigenvectors of the centre ``A_c``,
    ``V^T A_c V`` lies in ``[b - rb, b + rb]`` and ``V^T A V`` in ``[b - rd, b + rd]`` for
    every ``A`` of the box, ``eta >= ||I - V^T V||_2``, ``dd >= ||Delta||_2``, and ``ok``
    flags the boxes with a finite, non-empty centre.
    """
    nb, n = lo.shape[0], lo.shape[-1]
    eye = np.eye(n)
    ac, delta = _mid_rad(lo, hi)
    ok = np.isfinite(ac).all(axis=(-2, -1)) & (lo <= hi).all(axis=(-2, -1))
    v = np.tile(eye, (nb, 1, 1))
    if ok.any():
        _, v[ok] = np.linalg.eigh(ac[ok])
    vt = np.swapaxes(v, -1, -2)
    p, rp = _matmul_point(ac, v)
    b, rb = _matmul_point(vt, p)
    rb = _up(rb + _matmul_up_nonneg(np.abs(vt), rp))
    rd = _up(rb + _matmul_up_nonneg(np.abs(vt), _matmul_up_nonneg(delta, np.abs(v))))
    g, rg = _matmul_point(vt, v)
    eta = norm2_upper_nonneg(_up(_up(np.abs(eye - g)) + rg))
    return ok, b, rb, rd, eta, norm2_upper_nonneg(delta)


def _unrotate(bl: np.ndarray, bh: np.ndarray, eta: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """``[bl, bh] / theta`` over ``theta`` in ``[1 - eta, 1 + eta]`` (Ostrowski's factor)."""
    t_lo = _dn(1.0 - eta)[:, None]
    t_hi = _up(1.0 + eta)[:, None]
    return (np.minimum(_dn(bl / t_hi), _dn(bl / t_lo)),
            np.maximum(_up(bh / t_lo), _up(bh / t_hi)))


def _scaled_gershgorin(bc: np.ndarray, rad: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Isolated scaled Gershgorin discs of the symmetric members of ``[bc - rad, bc + rad]``.

    For eigenvalue index ``i`` the matrix is scaled as ``S^{-1} M S`` with ``S = diag(s)``,
    ``s_i = 1`` and ``s_j = t`` otherwise; a few values of ``t`` are tried (the smallest one
    separating disc ``i`` from the others, estimated in floats, times 1.0001, 1.5 and 4, and
    ``t = 1``) and every one is checked with outward rounding.  Returns ``(lo, hi, valid)``
    of shape (n_boxes, n): where ``valid``, ``lo <= lambda_i(M) <= hi`` for every symmetric
    member M, eigenvalues in ascending order (the intersection over the valid ``t``).
    """
    nb, n = bc.shape[0], bc.shape[-1]
    eye = np.eye(n, dtype=bool)
    idx = np.arange(n)
    c = np.diagonal(bc, axis1=-2, axis2=-1)
    r = np.diagonal(rad, axis1=-2, axis2=-1)
    dlo = _dn(c - r)
    dhi = _up(c + r)
    mag = np.where(eye, 0.0, _up(np.abs(bc) + rad))
    rows = _up(np.sum(mag, axis=-1) * _sum_factor(n) + _eta(n))
    mag_ki = np.swapaxes(mag, -1, -2)  # [b, i, k] = |M_ki|
    rest = np.where(eye, 0.0, _up(rows[:, None, :] - mag_ki))  # [b, i, k], k != i
    # float estimate of the smallest t with r_i t^2 - h_ik t + |M_ki| < 0 for all k != i
    h = np.abs(c[:, None, :] - c[:, :, None]) - r[:, None, :] - r[:, :, None] - rest
    disc = np.maximum(h * h - 4.0 * rows[:, :, None] * mag_ki, 0.0)
    root = np.where(eye, 0.0, 2.0 * mag_ki / (h + np.sqrt(disc)))
    t_est = np.max(root, axis=-1)
    t_est = np.where(np.isfinite(t_est) & (t_est > 0.0), t_est, 1.0)
    g_lo = np.full((nb, n), -_INF)
    g_hi = np.full((nb, n), _INF)
    valid = np.zeros((nb, n), dtype=bool)
    for t in (t_est * 1.0001, t_est * 1.5, t_est * 4.0, np.ones((nb, n))):
        t = np.clip(t, 2.0**-900, 1.0)[:, :, None]
        # radius of row k after scaling for eigenvalue i: [b, i, k]
        others = _up(_up(mag_ki / t) + rest)
        own = _up(t[:, :, 0] * rows)
        radius = np.where(eye, own[:, :, None], others)
        low = _dn(dlo[:, None, :] - radius)
        high = _up(dhi[:, None, :] + radius)
        own_lo = low[:, idx, idx][:, :, None]
        own_hi = high[:, idx, idx][:, :, None]
        below = (high < own_lo) & ~eye
        above = (low > own_hi) & ~eye
        iso = np.all(below | above | eye, axis=-1) & (np.sum(below, axis=-1) == idx)
        iso &= np.isfinite(own_lo[:, :, 0]) & np.isfinite(own_hi[:, :, 0])
        g_lo = np.where(iso, np.maximum(g_lo, own_lo[:, :, 0]), g_lo)
        g_hi = np.where(iso, np.minimum(g_hi, own_hi[:, :, 0]), g_hi)
        valid |= iso
    return g_lo, g_hi, valid


def _weyl_eig_bounds(lo: np.ndarray, hi: np.ndarray, rot: tuple
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Centre-eigenvalue +- ``||Delta||_2`` enclosure, intersected with plain Gershgorin
    (parts 1 and 3 of :func:`sym_eig_bounds`; ``lo``, ``hi`` already symmetrised, ``rot``
    from :func:`_rotated`)."""
    n = lo.shape[-1]
    eye = np.eye(n)
    ok, b, rb, _, eta, dd = rot
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        off = np.where(eye.astype(bool), rb, _up(np.abs(b) + rb))
        e_b = norm2_upper_nonneg(off)
        d = np.sort(np.diagonal(b, axis1=-2, axis2=-1), axis=-1)
        cl, ch = _unrotate(_dn(d - e_b[:, None]), _up(d + e_b[:, None]), eta)
        lam_lo = _dn(cl - dd[:, None])
        lam_hi = _up(ch + dd[:, None])
        mag = np.maximum(np.abs(lo), np.abs(hi))
        radius = _up(np.sum(mag * (1.0 - eye), axis=-1) * _sum_factor(n) + _eta(n))
        g_lo = np.min(_dn(np.diagonal(lo, axis1=-2, axis2=-1) - radius), axis=-1)[:, None]
        g_hi = np.max(_up(np.diagonal(hi, axis1=-2, axis2=-1) + radius), axis=-1)[:, None]
    good = (ok & (eta < 1.0))[:, None] & np.isfinite(lam_lo) & np.isfinite(lam_hi)
    lam_lo = np.where(good, np.maximum(lam_lo, g_lo), g_lo)
    lam_hi = np.where(good, np.minimum(lam_hi, g_hi), g_hi)
    return lam_lo, lam_hi


def _symmetrised(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    return np.maximum(lo, np.swapaxes(lo, -1, -2)), np.minimum(hi, np.swapaxes(hi, -1, -2))


def sym_eig_bounds(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Enclosures of the eigenvalues of the symmetric matrices ``A`` with ``lo <= A <= hi``.

    Only symmetric members are considered, so ``lo`` and ``hi`` are first intersected with
    their transposes.  With ``A = A_c + E``, ``|E| <= Delta`` and ``A_c ~ V diag(w) V^T`` in
    floats (``V`` only nearly orthogonal), ``G = V^T V`` is enclosed rigorously and
    ``eta >= ||I - G||_2``; if ``eta < 1``, Ostrowski's theorem gives
    ``lambda_i(V^T A V) = theta_i lambda_i(A)`` with ``theta_i`` in ``[1 - eta, 1 + eta]``
    for every symmetric A (same ascending index i), so bounds on the eigenvalues of
    ``B(A) = V^T A V`` are divided by ``theta``.  Three sound enclosures are intersected:

    1. Weyl: ``V^T A_c V`` is enclosed, ``|lambda_i(V^T A_c V) - d_(i)|`` is at most the norm
       of its off-diagonal part (``d_(i)`` the sorted diagonal), and
       ``|lambda_i(A) - lambda_i(A_c)| <= ||E|| <= ||Delta||`` (Lemma 2.4 of the Gunawardana
       thesis).
    2. Rotated, scaled Gershgorin: ``B(A)`` lies in the interval matrix
       ``V^T A_c V +- (rounding + |V|^T Delta |V|)`` (so its diagonal spread is
       ``|v_i|^T Delta |v_i|`` instead of ``||Delta||``).  For a diagonal ``S > 0`` the
       eigenvalues of ``S^{-1} B S`` are those of B; they lie in the union of its Gershgorin
       intervals ``B_kk +- sum_{j != k} |B_kj| s_j / s_k``, and a union of m intervals
       disjoint from the others holds exactly m eigenvalues (Gershgorin's counting theorem,
       by continuity from the diagonal).  Scaling ``s_i = 1``, ``s_j = t < 1`` shrinks
       interval i to radius ``O(t)`` while the others grow by ``|B_ki| / t``, so an isolated
       eigenvalue is enclosed to first order by ``|v_i|^T Delta |v_i|`` plus a second-order
       term ``~ |B_ki|^2 / gap``.  If interval i (widened over the whole interval matrix)
       is disjoint from all the others and exactly i of them lie below it, it holds
       ``lambda_i(B)``.
    3. Gershgorin on ``[lo, hi]``: every eigenvalue lies in
       ``[min_i (lo_ii - r_i), max_i (hi_ii + r_i)]``, ``r_i = sum_{j != i} max(|lo_ij|,
       |hi_ij|)``.

    Every float operation of the checks is rounded outward (Higham's gamma_k bounds for dot
    products), so the enclosures are proven.

    Args:
        lo, hi: arrays (n_boxes, n, n).

    Returns:
        (lam_lo, lam_hi), arrays (n_boxes, n): ``lam_lo[:, i] <= lambda_i(A) <= lam_hi[:, i]``
        for every symmetric A in the box, eigenvalues in ascending order.
    """
    ensure_environment()
    lo, hi = _symmetrised(lo, hi)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        rot = _rotated(lo, hi)
    lam_lo, lam_hi = _weyl_eig_bounds(lo, hi, rot)
    ok, b, _, rd, eta, _ = rot
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        gl, gh, valid = _scaled_gershgorin(b, rd)
        gl, gh = _unrotate(gl, gh, eta)
    valid &= (ok & (eta < 1.0))[:, None] & np.isfinite(gl) & np.isfinite(gh)
    return (np.where(valid, np.maximum(lam_lo, gl), lam_lo),
            np.where(valid, np.minimum(lam_hi, gh), lam_hi))


def _cholesky(a: np.ndarray) -> np.ndarray:
    """Upper triangular R with R^T R ~ a for a batch (B, n, n) of symmetric matrices, in
    floats (rows where a pivot is not positive hold NaN)."""
    n = a.shape[-1]
    r = np.zeros_like(a)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(n):
            s = a[:, j, j] - np.einsum("bk,bk->b", r[:, :j, j], r[:, :j, j])
            r[:, j, j] = np.sqrt(np.where(s > 0.0, s, np.nan))
            if j + 1 < n:
                t = a[:, j, j + 1:] - np.einsum("bk,bki->bi", r[:, :j, j], r[:, :j, j + 1:])
                r[:, j, j + 1:] = t / r[:, j, j, None]
    return r


def _gram(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fl(R^T R) for a batch (B, n, n) (one matmul: the dot products in any order, with or
    without fused multiply-adds), and a bound (B,) of the 2-norm of its error: |fl -
    exact|_ij <= gamma_n sum_k |r_ki| |r_kj| + eta_n <= gamma_n v_i v_j + eta_n with v_i^2
    = sum_k r_ki^2 (Cauchy-Schwarz), and a matrix with
    0 <= |E| <= gamma_n v v^T + eta_n 1 1^T has ||E||_2 <= gamma_n ||v||^2 + n eta_n, with
    ||v||^2 = ||R||_F^2 bounded above from the computed diagonal (a sum of n^2 rounded
    squares in some order, plus their underflow)."""
    n = r.shape[-1]
    prod = np.matmul(np.swapaxes(r, -1, -2), r)
    idx = np.arange(n)
    frob2 = _up(_up(prod[:, idx, idx].sum(axis=1) * _sum_factor(n * n + 1)) + _eta(n * n))
    return prod, _up(_up(_gamma(n) * frob2) + n * _eta(n))


def _general_norm_up(m: np.ndarray) -> np.ndarray:
    """Upper bound of ||E||_2 for every matrix with |E| <= m (m >= 0, shape (B, n, n)),
    symmetric or not: ||E||_2 <= sqrt(||E||_1 ||E||_inf), at most the largest row sum of
    max(m, m^T).  fl(R^T R) of :func:`_gram` need not be exactly symmetric: the dot
    products of (i, j) and (j, i) may be summed in different orders."""
    return _row_sum_up(np.maximum(m, np.swapaxes(m, -1, -2)))


def _row_sum_up(m: np.ndarray) -> np.ndarray:
    """Upper bound of max_i sum_j m_ij (m >= 0, shape (B, n, n)): ||M||_2 for symmetric M
    with |M| <= m (the spectral radius is at most the largest row sum)."""
    n = m.shape[-1]
    return _up(m.sum(axis=-1).max(axis=-1) * _sum_factor(n) + _eta(n))


#: The Cholesky factor of :func:`cholesky_eig_lower` is taken at the float lambda_min less
#: this times the largest row sum of |A_c|: room for the rounding of the factorisation.
#: Soundness does not rest on it (the residual is bounded whatever R is).
CHOLESKY_SHIFT = 2.0 ** -32


def cholesky_eig_lower(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Lower bound of lambda_min(A) over the symmetric matrices ``lo <= A <= hi`` (B, n, n).

    For any real matrix R, R^T R is positive semidefinite, so for A_c - s I = R^T R + E
    (A_c the float midpoint, s a float) Weyl's inequality gives lambda_min(A_c) >= s -
    ||E||_2, and lambda_min(A) >= lambda_min(A_c) - ||A - A_c||_2.  R is the float Cholesky
    factor of fl(A_c - s I) with s = lambda_min(A_c) in floats (``eigvalsh``) less
    :data:`CHOLESKY_SHIFT` times the largest row sum of |A_c|, so
    ||E|| is of the order of the rounding; it is bounded rigorously, whatever R is:
    E = (fl(A_c - s I) - fl(R^T R)) + (fl(R^T R) - R^T R) + (A_c - s I - fl(A_c - s I)),
    the first term's 2-norm by the largest row sum of the larger of its computed magnitude
    and that one's transpose, times (1 + 2u), the second's by gamma_n ||R||_F^2 (Higham
    3.5 and Cauchy-Schwarz,
    :func:`_gram`) and the third's by 2u times the largest |diagonal|.  Matrices whose
    factorisation breaks down give -inf.  One ``eigvalsh`` and one factorisation per
    matrix: several times cheaper than :func:`sym_eig_bounds` and as tight at its lower
    end for an isolated lambda_min.
    """
    ensure_environment()
    lo, hi = _symmetrised(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
    with np.errstate(invalid="ignore", over="ignore"):
        ac, rad = _mid_rad(lo, hi)
    return cholesky_lower_mid_rad(ac, rad)


def cholesky_lower_mid_rad(ac: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """:func:`cholesky_eig_lower` of the symmetric matrices within ``rad`` of the
    symmetric float matrices ``ac`` (both (B, n, n), rad >= 0)."""
    ensure_environment()
    with np.errstate(invalid="ignore", over="ignore"):
        finite = _finite(ac, rad)
        lam = np.linalg.eigvalsh(np.where(finite[:, None, None], ac, 0.0))[:, 0]
        size, radius = _row_sum_up(np.abs(ac)), _row_sum_up(rad)
    return _cholesky_lower_at(ac, lam, size, radius, finite)


def cholesky_lower_placed(ac: np.ndarray, rad: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """:func:`cholesky_lower_mid_rad` with each factorisation's shift placed at ``guess``
    (B,) instead of the float lambda_min of ``ac``: no ``eigvalsh`` where it succeeds.

    The bound s - ||E|| - ||rad|| of :func:`cholesky_eig_lower` holds whatever s is; at s
    below lambda_min(ac) it is about s, at s near lambda_min about lambda_min.  Where the
    factorisation at ``guess`` breaks down (guess above lambda_min, up to the rounding) or
    ``guess`` is not finite, the shift is placed at the float lambda_min as in
    :func:`cholesky_lower_mid_rad`.  A caller that needs only the least of several bounds
    gets it as tight as there with guesses near that least lambda_min and below the others.
    """
    ensure_environment()
    with np.errstate(invalid="ignore", over="ignore"):
        finite = _finite(ac, rad)
        size, radius = _row_sum_up(np.abs(ac)), _row_sum_up(rad)
    low = _cholesky_lower_at(ac, guess, size, radius, finite)
    redo = np.flatnonzero(finite & (low == -_INF))
    if redo.size:
        lam = np.linalg.eigvalsh(ac[redo])[:, 0]
        low[redo] = _cholesky_lower_at(ac[redo], lam, size[redo], radius[redo], finite[redo])
    return low


def _finite(ac: np.ndarray, rad: np.ndarray) -> np.ndarray:
    return np.isfinite(ac).all(axis=(-2, -1)) & np.isfinite(rad).all(axis=(-2, -1))


def _cholesky_lower_at(ac: np.ndarray, lam: np.ndarray, size: np.ndarray,
                       radius: np.ndarray, finite: np.ndarray) -> np.ndarray:
    """The bound of :func:`cholesky_eig_lower` with ``lam`` (B,) the float lambda_min of
    ``ac`` (any float: it only places the shift), ``size`` the largest row sum of |ac|,
    ``radius`` an upper bound of ||rad||_2 (its largest row sum) and ``finite`` where ac
    and rad are (the same for ac and -ac, so both ends share them)."""
    with np.errstate(invalid="ignore", over="ignore"):
        s = _dn(lam - _up(size * CHOLESKY_SHIFT))
        n = ac.shape[-1]
        shifted = ac.copy()
        idx = np.arange(n)
        shifted[:, idx, idx] = ac[:, idx, idx] - s[:, None]
        r = _cholesky(shifted)
        prod, prod_err = _gram(r)
        computed = _up(_general_norm_up(np.abs(shifted - prod)) * (1.0 + 2.0 * _U))
        diagonal = _up(np.abs(shifted[:, idx, idx]).max(axis=1) * (2.0 * _U))
        e = _up(_up(computed + prod_err) + diagonal)
        bound = _dn(s - _up(e + radius))
    return np.where(finite & np.isfinite(bound), bound, -_INF)
