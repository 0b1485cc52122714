"""Proven bounds of ||psi_q'^{-1}||_2 (Definition 5.1 of the Gunawardana thesis) over
cells of an assembly branch, and the interval functions of psi_q' (eq. 4.6) they use.

A cell is a box X of the actuated coordinates with a proven enclosure P of the passive
ones (:class:`robocert.certifier.actuated_cover.BranchCover`): for q in X the branch point
is (q, p(q)) with p(q) the unique zero of phi(q, .) in P.  :func:`inverse_norm_upper`
bounds ``max ||psi_q'(q, p(q))^{-1}||_2`` over q in X; :class:`PsiEnclosure` holds the
interval functions of psi_q' and of d psi_q' / dq' (also used for the b_ij of eq. 5.18).

Units: radians for revolute coordinates, metres for prismatic ones.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.interval import (
    IntervalFunction,
    inv_norm2_upper,
    norm2_upper,
    norm2_upper_nonneg,
)
from robocert.certifier.interval.matrix import interval_matmul
from robocert.certifier.interval.rounding import _dn, _up
from robocert.certifier.interval.scalar import _add, _mul, _sub
from robocert.certifier.krawczyk import (
    PassiveEnclosure,
    _identity_minus_product,
    _interval_matvec,
    _inverse_or_nan,
    _point_times_interval_matrix,
)

__all__ = ["PsiEnclosure", "inverse_norm_upper"]


# ------------------------------------------------------------------- psi enclosures
class PsiEnclosure:
    """Interval functions of psi_q' (eq. 4.6) and of its derivatives d psi_q' / dq'."""

    def __init__(self, robot: Any) -> None:
        nf = robot.n_full
        self.n_full = nf
        qf = ca.SX.sym("qf", nf)
        a = ca.densify(robot.sym.psi_jac(qf))
        # rows i + j n', columns k; kept sparse (most entries of psi_q' are constant), so
        # that the centred form differentiates the structural nonzeros only
        da = ca.jacobian(ca.vec(a), qf)
        self.psi = IntervalFunction(ca.Function("psi_jac_interval", [qf], [a], {"cse": True}))
        self.dpsi_f = ca.Function("dpsi_jac", [qf], [da], {"cse": True})
        self.dpsi = IntervalFunction(self.dpsi_f)
        # Hessians of the entries of psi_q' that are not affine in q'
        self.curved = [(i, j) for j in range(nf) for i in range(nf)
                       if ca.depends_on(ca.gradient(a[i, j], qf), qf)]
        hess = [ca.densify(ca.hessian(a[i, j], qf)[0]) for i, j in self.curved]
        self.d2psi = (IntervalFunction(ca.Function("d2psi_jac", [qf], [ca.vertcat(*hess)],
                                                   {"cse": True})) if hess else None)

    def hessian_norm_upper(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Proven ``max ||d^2 [psi_q']_ij / dq'^2||_2`` on each box of q' (natural
        enclosure; the norm of its entrywise magnitude, Lemma 2.4, by
        :func:`robocert.certifier.interval.norm2_upper_nonneg`), (n_boxes, n', n'); 0 for
        the entries affine in q'."""
        nf = self.n_full
        lo = np.atleast_2d(lo)
        out = np.zeros((lo.shape[0], nf, nf))
        if self.d2psi is None:
            return out
        hl, hh = self.d2psi.enclose_dense(lo, np.atleast_2d(hi))     # (nb, E n', n')
        e = len(self.curved)
        mag = np.maximum(np.abs(hl), np.abs(hh)).reshape(-1, nf, nf)
        bound = norm2_upper_nonneg(mag).reshape(-1, e)
        rows, cols = zip(*self.curved, strict=True)
        out[:, list(rows), list(cols)] = np.where(np.isfinite(bound), bound, np.inf)
        return out

    def derivative(self, lo: np.ndarray, hi: np.ndarray, centered: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure of d[psi_q']_ij / dq'_k on boxes of q', shape (n_boxes, k, i, j)."""
        nf = self.n_full
        dl, dh = self.dpsi.enclose_dense(lo, hi, centered=centered)
        nb = dl.shape[0]
        # row r = i + j n' -> [b, j, i, k] in C order
        return (dl.reshape(nb, nf, nf, nf).transpose(0, 3, 2, 1),
                dh.reshape(nb, nf, nf, nf).transpose(0, 3, 2, 1))

    def derivative_points(self, points: np.ndarray) -> np.ndarray:
        """d[psi_q']_ij / dq'_k at points (N, n'), shape (N, k, i, j) (floats)."""
        nf = self.n_full
        pts = np.atleast_2d(points)
        vals = np.asarray(self.dpsi_f.map(len(pts))(pts.T)).T  # dense (N * k, n'^2) blocks
        vals = vals.reshape(len(pts), nf, nf * nf)          # [b, k, r]
        return vals.reshape(len(pts), nf, nf, nf).transpose(0, 1, 3, 2)


def _rho_enclosure(encloser: PassiveEnclosure, lo: np.ndarray, hi: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of rho_p = dp/dq = -phi_p^{-1} phi_a (eq. 4.9) on boxes of q', (nb, m, n).

    Residual form: with Y the float inverse of mid(phi_p) and the float guess
    ``R0 = -Y mid(phi_a)``, the correction ``D = rho_p - R0`` solves
    ``phi_p D = -(phi_a + phi_p R0)``, so ``D = z + C D`` with ``z = -Y (phi_a + phi_p R0)``
    and ``C = I - Y phi_p`` (intervals).  When ``||C||_inf < 1``,
    ``||D e_l||_inf <= ||z e_l||_inf / (1 - ||C||_inf) = r_l`` and ``D e_l`` lies in
    ``z e_l + C [-r_l, r_l]``.  NaN where ``||C||_inf >= 1``.
    """
    jl, jh = encloser.phi_p.enclose_dense(lo, hi)
    al, ah = encloser.phi_q.enclose_dense(lo, hi)
    y = _inverse_or_nan(0.5 * jl + 0.5 * jh)
    with np.errstate(invalid="ignore", over="ignore"):
        r0 = -np.matmul(y, 0.5 * al + 0.5 * ah)
        pl, ph = interval_matmul(jl, jh, r0, r0)
        resl, resh = _add(al, ah, pl, ph)
        zl, zh = _point_times_interval_matrix(y, resl, resh)
        zl, zh = -zh, -zl
        cl, ch = _identity_minus_product(y, jl, jh)
        cmag = np.maximum(np.abs(cl), np.abs(ch))
        c_inf = np.max(_up(np.sum(cmag, axis=2) * (1.0 + 2.0 * 2.0**-52 * cmag.shape[2])),
                       axis=1)
        zmag = np.max(np.maximum(np.abs(zl), np.abs(zh)), axis=1)       # (nb, n)
        r = _up(zmag / _dn(1.0 - c_inf)[:, None])
        rl, rh = np.empty_like(zl), np.empty_like(zh)
        for col in range(zl.shape[2]):
            rr = np.repeat(r[:, col][:, None], zl.shape[1], axis=1)
            tl, th = _interval_matvec(cl, ch, -rr, rr)
            dl, dh = _add(zl[:, :, col], zh[:, :, col], tl, th)
            rl[:, :, col], rh[:, :, col] = _add(r0[:, :, col], r0[:, :, col], dl, dh)
    bad = ~(c_inf < 1.0) | ~np.isfinite(rl).all(axis=(1, 2)) | ~np.isfinite(rh).all(axis=(1, 2))
    rl[bad] = np.nan
    rh[bad] = np.nan
    return rl, rh


def _branch_terms(psi: PsiEnclosure, encloser: PassiveEnclosure, cover: Any):
    """Pieces of the mean-value forms along the branch (see :func:`inverse_norm_upper`):
    ``(c, A_c, T, empty)`` with A_c = (acl, ach) the enclosure of A(c), T a list of
    (tl, th) per actuated coordinate, ``empty`` where p(c) was
    not found in P."""
    x_lo, x_hi, p_lo, p_hi = cover.x_lower, cover.x_upper, cover.p_lower, cover.p_upper
    n = x_lo.shape[1]
    lo = np.hstack([x_lo, p_lo])
    hi = np.hstack([x_hi, p_hi])
    c = np.clip(0.5 * x_lo + 0.5 * x_hi, x_lo, x_hi)
    pcl, pch, empty, _ = encloser.contract(c, c, p_lo, p_hi, max_iter=4)
    pcl[empty] = p_lo[empty]
    pch[empty] = p_hi[empty]
    a_c = psi.psi.enclose_dense(np.hstack([c, pcl]), np.hstack([c, pch]))
    gl, gh = psi.derivative(lo, hi, centered=False)              # (nb, k, i, j)
    rl, rh = _rho_enclosure(encloser, lo, hi)                    # (nb, m, n)
    terms = []
    with np.errstate(invalid="ignore", over="ignore"):
        for col in range(n):
            tl, th = gl[:, col], gh[:, col]
            for j in range(lo.shape[1] - n):
                sl = np.broadcast_to(rl[:, j, col][:, None, None], tl.shape)
                sh = np.broadcast_to(rh[:, j, col][:, None, None], th.shape)
                ul, uh = _mul(gl[:, n + j], gh[:, n + j], sl, sh)
                tl, th = _add(tl, th, ul, uh)
            terms.append((tl, th))
    return c, a_c, terms, empty


def _neumann_bound(cover: Any, c: np.ndarray, a_c: tuple, terms: list) -> np.ndarray:
    """||A(q)^{-1}|| <= min(||M|| / (1 - ||E||), ||M|| + ||E M|| / (1 - ||E||))."""
    acl, ach = a_c
    m = _inverse_or_nan(0.5 * acl + 0.5 * ach)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        el, eh = _identity_minus_product(m, acl, ach)
        for col, (tl, th) in enumerate(terms):
            mtl, mth = _point_times_interval_matrix(m, tl, th)
            dl = np.broadcast_to(_dn(cover.x_lower[:, col] - c[:, col])[:, None, None],
                                 mtl.shape)
            dh = np.broadcast_to(_up(cover.x_upper[:, col] - c[:, col])[:, None, None],
                                 mtl.shape)
            vl, vh = _mul(mtl, mth, dl, dh)
            el, eh = _sub(el, eh, vl, vh)
        r = norm2_upper(el, eh)
        mt = np.swapaxes(m, -1, -2)
        eml, emh = _point_times_interval_matrix(mt, np.swapaxes(el, -1, -2),
                                                np.swapaxes(eh, -1, -2))
        em = norm2_upper(eml, emh)
        m_norm = norm2_upper(m, m)
        den = _dn(1.0 - r)
        bound = np.fmin(_up(m_norm / den), _up(m_norm + _up(em / den)))
    return np.where((r < 1.0) & np.isfinite(bound) & (bound > 0), bound, np.inf)


def inverse_norm_upper(psi: PsiEnclosure, encloser: PassiveEnclosure,
                       cover: Any) -> np.ndarray:
    """Proven upper bounds of ``max ||psi_q'(sigma(q))^{-1}||_2`` over the branch points
    of each cell of ``cover`` (q in X, p(q) in P ∩ box).

    The smaller of two sound bounds (+inf where neither holds):

    * :func:`robocert.certifier.interval.inv_norm2_upper` of the centred enclosure of
      psi_q' on X x (P ∩ box);
    * a mean-value form along the branch (over all of X, so with the uncut P):
      A(q) = psi_q'(q, p(q)) is smooth on X with
      ``dA/dq_l = dA/dq'_l + sum_j dA/dp_j (rho_p)_jl`` enclosed by T_l (enclosures of the
      derivatives of psi_q' on X x P and of rho_p by :func:`_rho_enclosure`); c is the
      centre of X, p(c) is enclosed by Krawczyk contraction on the point c, A_c encloses
      A(c).  With M the float inverse of mid(A_c), ``E = I - M A(q)`` lies in
      ``(I - M A_c) - sum_l (M T_l) (q_l - c_l)`` (mean value theorem per entry, products
      rounded outward); for ||E|| < 1, ``A^{-1} = (I - E)^{-1} M = M + (I - E)^{-1} E M``
      gives ``||A(q)^{-1}|| <= ||M|| + ||E M|| / (1 - ||E||)`` and
      ``<= ||M|| / (1 - ||E||)`` (:func:`_neumann_bound`).

    Args:
        psi, encloser: the interval functions of the robot.
        cover: the cells.
    """
    if not len(cover):
        return np.zeros(0)
    al, ah = psi.psi.enclose_dense(cover.lower, cover.upper, centered=True)
    first = inv_norm2_upper(al, ah)
    c, a_c, terms, empty = _branch_terms(psi, encloser, cover)
    second = _neumann_bound(cover, c, a_c, terms)
    return np.fmin(first, np.where(empty, np.inf, second))
