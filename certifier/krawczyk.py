"""Proven enclosure of the passive coordinates p(q) of a closed chain over a box of q.

The constraints phi(q, p) = 0 (eq. 4.1 of the Gunawardana thesis, q the actuated and p the
passive coordinates of q' = (q, p)) define p = p(q) on an assembly branch wherever
phi_p is invertible.  For a box X of actuated coordinates and a box P of passive ones the
parametric Krawczyk operator is

    K(X, P) = p_c - Y phi(X, p_c) + (I - Y phi_p(X, P)) (P - p_c),

with ``p_c`` a float point of P, ``Y`` any real matrix (here the float inverse of the
midpoint of the enclosure of phi_p), ``phi(X, p_c)`` an interval enclosure of
``{phi(q, p_c) : q in X}`` and ``phi_p(X, P)`` one of the Jacobian over X x P.

* Every zero (q, p) of phi with q in X and p in P has p in K(X, P): by the mean value
  theorem per row, ``phi(q, p) - phi(q, p_c) = J (p - p_c)`` with the rows of J in
  phi_p(q, P), so ``p = p_c - Y phi(q, p_c) + (I - Y J)(p - p_c)``.  Hence
  ``P <- K(X, P) ∩ P`` keeps all of them (an empty intersection proves that X x P
  holds no zero).
* If ``K(X, P)`` lies in the interior of P, then for every q in X there is exactly one p
  in P with phi(q, p) = 0, and Y and every matrix of phi_p(X, P) are nonsingular
  (Krawczyk 1969; Moore 1977; uniqueness and the parametric form: Neumaier, *Interval
  methods for systems of equations*, 1990, chapter 5).  ``Y`` enters only as a real matrix,
  so computing it in floating point does not affect soundness.

Every interval operation is rounded outward (:mod:`robocert.certifier.interval`), and
``phi(X, p_c)`` uses the centred (mean-value) form, so the enclosure of p over X has a
width proportional to that of X: ``w(P) ~ ||rho|| w(X)`` with rho = dp/dq (eq. 4.9).

:class:`PassiveEnclosure` holds the interval functions of phi and phi_p of a robot;
:meth:`PassiveEnclosure.prove` runs epsilon inflation from a guess of p (e.g. points of
sigma) until the interior test succeeds, then contracts; :meth:`PassiveEnclosure.contract`
tightens an enclosure already proven on a larger box of q (boxes of a bisection);
:meth:`PassiveEnclosure.interior_margin` repeats the interior test on given boxes (what
the checker of a recorded proof runs, :mod:`robocert.certifier.proof_check_actuated`).
All are vectorised over many boxes.

Units: radians for revolute coordinates, metres for prismatic ones; phi in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.interval import IntervalFunction
from robocert.certifier.interval.rounding import _dn, _up
from robocert.certifier.interval.scalar import _add, _mul, _sub

__all__ = ["PassiveEnclosure", "KrawczykResult", "PROVEN", "NOT_CONTAINED", "NO_ZERO",
           "SINGULAR"]

#: Status of a box: K(X, P) inside the interior of P (existence and uniqueness proven).
PROVEN = "proven"
#: K(X, P) not inside the interior of P after every inflation: nothing proven.
NOT_CONTAINED = "not contained"
#: K(X, P) ∩ P is empty: X x P holds no zero of phi.
NO_ZERO = "no zero"
#: The midpoint of phi_p(X, P) is singular or the enclosures are not finite.
SINGULAR = "singular"


@dataclass(frozen=True)
class KrawczykResult:
    """Passive enclosures of a batch of actuated boxes.

    Attributes:
        status: per box, :data:`PROVEN`, :data:`NOT_CONTAINED`, :data:`NO_ZERO` or
            :data:`SINGULAR`, shape (n_boxes,).
        lower, upper: where ``status`` is :data:`PROVEN`, for every q of the box the unique
            p with phi(q, p) = 0 in the box ``unique_lower <= p <= unique_upper`` lies in
            ``lower <= p <= upper``; shape (n_boxes, n' - n), rad / m (NaN elsewhere).
        unique_lower, unique_upper: the box P on which uniqueness was proven (contains
            ``[lower, upper]``).
        iterations: Krawczyk steps run per box (inflations plus contractions).
    """

    status: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    unique_lower: np.ndarray
    unique_upper: np.ndarray
    iterations: np.ndarray

    @property
    def proven(self) -> np.ndarray:
        """True where existence and uniqueness were proven, shape (n_boxes,)."""
        return self.status == PROVEN

    @property
    def width(self) -> np.ndarray:
        """Largest width of the enclosure per box (NaN where not proven)."""
        return np.max(self.upper - self.lower, axis=1)


# --------------------------------------------------------------- interval linear algebra
def _point_mul(y: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``y x`` for floats y and x in [lo, hi] (broadcast), rounded outward;
    ``0 * inf`` is 0 (an interval end at infinity times an exact zero)."""
    with np.errstate(invalid="ignore"):
        a = y * lo
        b = y * hi
    zero = y == 0
    a = np.where(zero, 0.0, a)
    b = np.where(zero, 0.0, b)
    return _dn(np.minimum(a, b)), _up(np.maximum(a, b))


def _point_times_interval(y: np.ndarray, lo: np.ndarray, hi: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``Y v`` for float Y (nb, m, k) and v in [lo, hi] (nb, k)."""
    pl, ph = _point_mul(y, lo[:, None, :], hi[:, None, :])
    sl, sh = pl[:, :, 0], ph[:, :, 0]
    for j in range(1, y.shape[-1]):
        sl, sh = _add(sl, sh, pl[:, :, j], ph[:, :, j])
    return sl, sh


def _interval_matvec(al: np.ndarray, ah: np.ndarray, vl: np.ndarray, vh: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``A v`` for A in [al, ah] (nb, m, k) and v in [vl, vh] (nb, k)."""
    pl, ph = _mul(al, ah, np.broadcast_to(vl[:, None, :], al.shape),
                  np.broadcast_to(vh[:, None, :], ah.shape))
    sl, sh = pl[:, :, 0], ph[:, :, 0]
    for j in range(1, al.shape[-1]):
        sl, sh = _add(sl, sh, pl[:, :, j], ph[:, :, j])
    return sl, sh


def _point_times_interval_matrix(y: np.ndarray, jl: np.ndarray, jh: np.ndarray
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``Y J`` for float Y (nb, m, k) and J in [jl, jh] (nb, k, c)."""
    sl = sh = None
    for k in range(y.shape[-1]):
        pl, ph = _point_mul(y[:, :, k, None], jl[:, None, k, :], jh[:, None, k, :])
        if sl is None:
            sl, sh = pl, ph
        else:
            sl, sh = _add(sl, sh, pl, ph)
    return sl, sh


def _identity_minus_product(y: np.ndarray, jl: np.ndarray, jh: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``I - Y J`` for float Y (nb, m, k) and J in [jl, jh] (nb, k, m)."""
    sl, sh = _point_times_interval_matrix(y, jl, jh)
    eye = np.broadcast_to(np.eye(sl.shape[1]), sl.shape)
    return _sub(eye, eye, sl, sh)


def _inverse_or_nan(a: np.ndarray) -> np.ndarray:
    """Float inverse per matrix (any real matrix serves as a preconditioner); NaN for a
    singular or non-finite one."""
    out = np.full_like(a, np.nan)
    ok = np.isfinite(a).all(axis=(-2, -1))
    try:
        out[ok] = np.linalg.inv(a[ok])
        return out
    except np.linalg.LinAlgError:
        pass
    for i in np.flatnonzero(ok):
        try:
            out[i] = np.linalg.inv(a[i])
        except np.linalg.LinAlgError:
            continue
    return out


# ------------------------------------------------------------------------------ operator
class PassiveEnclosure:
    """Krawczyk enclosures of the passive solution p(q) of phi(q, p) = 0 of a robot.

    Args:
        robot: a closed-chain robot (``n``, ``n_full``, ``sym.phi``); q' = (q, p) with the
            n actuated coordinates first.
    """

    def __init__(self, robot: Any) -> None:
        self.n = int(robot.n)
        self.n_full = int(robot.n_full)
        qf = ca.SX.sym("qf", self.n_full)
        phi = robot.sym.phi(qf)
        phi_p = ca.densify(ca.jacobian(phi, qf[self.n:]))
        self.phi = IntervalFunction(ca.Function("phi_interval", [qf], [phi], {"cse": True}))
        self.phi_p = IntervalFunction(ca.Function("phi_p_interval", [qf], [phi_p],
                                                  {"cse": True}))
        phi_q = ca.densify(ca.jacobian(phi, qf[:self.n]))
        self.phi_q = IntervalFunction(ca.Function("phi_q_interval", [qf], [phi_q],
                                                  {"cse": True}))
        self.m = self.n_full - self.n
        if phi.numel() != self.m:
            raise ValueError(f"phi has {phi.numel()} equations for {self.m} passive "
                             "coordinates; the Krawczyk enclosure needs a square phi_p")

    # ---------------------------------------------------------------------- one step
    def operator(self, x_lo: Any, x_hi: Any, p_lo: Any, p_hi: Any
                 ) -> tuple[np.ndarray, np.ndarray]:
        """K(X, P) for a batch of boxes.

        Args:
            x_lo, x_hi: actuated boxes (n_boxes, n).
            p_lo, p_hi: passive boxes (n_boxes, n' - n).

        Returns:
            (k_lo, k_hi), shape (n_boxes, n' - n); NaN rows where the float midpoint of
            phi_p(X, P) is singular or an enclosure is not finite.
        """
        x_lo, x_hi, p_lo, p_hi = (np.atleast_2d(np.asarray(a, dtype=float))
                                  for a in (x_lo, x_hi, p_lo, p_hi))
        nb = x_lo.shape[0]
        pc = np.clip(0.5 * p_lo + 0.5 * p_hi, p_lo, p_hi)
        qc = np.clip(0.5 * x_lo + 0.5 * x_hi, x_lo, x_hi)
        jl, jh = self.phi_p.enclose_dense(np.hstack([x_lo, p_lo]), np.hstack([x_hi, p_hi]))
        y = _inverse_or_nan(0.5 * jl + 0.5 * jh)
        # Y phi(X, p_c) in the preconditioned centred form
        # Y phi(q_c, p_c) + (Y phi_q(X, p_c)) (X - q_c), intersected with Y phi(X, p_c)
        fcl, fch = self.phi.enclose(np.hstack([qc, pc]), np.hstack([qc, pc]))
        fl, fh = self.phi.enclose_centered(np.hstack([x_lo, pc]), np.hstack([x_hi, pc]))
        al, ah = self.phi_q.enclose_dense(np.hstack([x_lo, pc]), np.hstack([x_hi, pc]))
        with np.errstate(invalid="ignore", over="ignore"):
            yfl, yfh = _point_times_interval(y, fl, fh)
            ycl, ych = _point_times_interval(y, fcl, fch)
            yal, yah = _point_times_interval_matrix(y, al, ah)
            ql, qh = _interval_matvec(yal, yah, _dn(x_lo - qc), _up(x_hi - qc))
            ycl, ych = _add(ycl, ych, ql, qh)
            yfl, yfh = np.fmax(yfl, ycl), np.fmin(yfh, ych)
            cl, ch = _identity_minus_product(y, jl, jh)
            dl, dh = _dn(p_lo - pc), _up(p_hi - pc)
            tl, th = _interval_matvec(cl, ch, dl, dh)
            kl, kh = _sub(pc, pc, yfl, yfh)
            kl, kh = _add(kl, kh, tl, th)
        bad = ~(np.isfinite(kl).all(axis=1) & np.isfinite(kh).all(axis=1))
        kl[bad] = np.nan
        kh[bad] = np.nan
        return kl.reshape(nb, self.m), kh.reshape(nb, self.m)

    def interior_margin(self, x_lo: Any, x_hi: Any, p_lo: Any, p_hi: Any) -> np.ndarray:
        """The distance of K(X, P) from the faces of P per box, its smallest over the
        coordinates and both ends, (n_boxes,) (rad / m; NaN where K is not finite).

        Positive exactly where K(X, P) lies in the interior of P (a float difference
        ``a - b`` is positive iff ``a > b``): then for every q in X, phi(q, .) has exactly
        one zero in P.  Deterministic per box (the test a proof records and a checker
        repeats)."""
        kl, kh = self.operator(x_lo, x_hi, p_lo, p_hi)
        with np.errstate(invalid="ignore"):
            return np.minimum(np.min(kl - np.atleast_2d(p_lo), axis=1),
                              np.min(np.atleast_2d(p_hi) - kh, axis=1))

    # ------------------------------------------------------------------ contraction
    def contract(self, x_lo: Any, x_hi: Any, p_lo: Any, p_hi: Any, max_iter: int = 12,
                 rtol: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Iterate ``P <- K(X, P) ∩ P``.

        Sound for any boxes: every zero of phi in X x P stays inside.  Use it on a box of q
        inside one where uniqueness in P was proven to get the enclosure of that unique
        solution over the smaller box.

        Returns:
            (lo, hi, empty, steps): the contracted boxes (n_boxes, n' - n); ``empty`` True
            where the intersection became empty (no zero in X x P); ``steps`` per box.
        """
        x_lo, x_hi = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x_lo, x_hi))
        lo = np.array(np.atleast_2d(p_lo), dtype=float)
        hi = np.array(np.atleast_2d(p_hi), dtype=float)
        nb = lo.shape[0]
        empty = np.zeros(nb, dtype=bool)
        steps = np.zeros(nb, dtype=int)
        active = np.ones(nb, dtype=bool)
        for _ in range(max_iter):
            idx = np.flatnonzero(active)
            if not idx.size:
                break
            kl, kh = self.operator(x_lo[idx], x_hi[idx], lo[idx], hi[idx])
            steps[idx] += 1
            ok = np.isfinite(kl).all(axis=1)
            nl = np.where(ok[:, None], np.maximum(lo[idx], kl), lo[idx])
            nh = np.where(ok[:, None], np.minimum(hi[idx], kh), hi[idx])
            gone = ok & (nl > nh).any(axis=1)
            old_w = np.max(hi[idx] - lo[idx], axis=1)
            lo[idx], hi[idx] = nl, nh
            empty[idx[gone]] = True
            new_w = np.max(nh - nl, axis=1)
            active[idx] = ok & ~gone & (new_w < (1.0 - rtol) * old_w)
        lo[empty] = np.nan
        hi[empty] = np.nan
        return lo, hi, empty, steps

    # ------------------------------------------------------------------------ proof
    def prove(self, x_lo: Any, x_hi: Any, guess_lo: Any, guess_hi: Any,
              inflations: int = 10, inflate: float = 0.1, floor: float = 1e-9,
              max_contractions: int = 12) -> KrawczykResult:
        """Prove existence and uniqueness of p(q) over each box X and enclose it.

        Epsilon inflation: starting from the guess box ``[guess_lo, guess_hi]`` (e.g. the
        hull of sigma at points of X), ``P <- hull(P, K(X, P)) +- (inflate * width + floor)``
        until K(X, P) lies in the interior of P; then ``P <- K(X, P) ∩ P`` tightens it.

        Args:
            x_lo, x_hi: actuated boxes (n_boxes, n), rad / m.
            guess_lo, guess_hi: passive guess boxes (n_boxes, n' - n).
            inflations: most inflation steps per box.
            inflate, floor: relative and absolute inflation per step (rad / m).
            max_contractions: most contraction steps after the proof.

        Returns:
            :class:`KrawczykResult`.
        """
        x_lo, x_hi = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x_lo, x_hi))
        g_lo = np.atleast_2d(np.asarray(guess_lo, dtype=float))
        g_hi = np.atleast_2d(np.asarray(guess_hi, dtype=float))
        nb = x_lo.shape[0]
        w = np.maximum(g_hi - g_lo, 0.0)
        p_lo = g_lo - inflate * w - floor
        p_hi = g_hi + inflate * w + floor
        status = np.full(nb, NOT_CONTAINED, dtype=object)
        steps = np.zeros(nb, dtype=int)
        active = np.ones(nb, dtype=bool)
        for _ in range(inflations):
            idx = np.flatnonzero(active)
            if not idx.size:
                break
            kl, kh = self.operator(x_lo[idx], x_hi[idx], p_lo[idx], p_hi[idx])
            steps[idx] += 1
            finite = np.isfinite(kl).all(axis=1)
            inside = finite & (kl > p_lo[idx]).all(axis=1) & (kh < p_hi[idx]).all(axis=1)
            status[idx[~finite]] = SINGULAR
            status[idx[inside]] = PROVEN
            active[idx[inside | ~finite]] = False
            grow = np.flatnonzero(finite & ~inside)
            if grow.size:
                g = idx[grow]
                hl = np.minimum(p_lo[g], kl[grow])
                hh = np.maximum(p_hi[g], kh[grow])
                ww = hh - hl
                p_lo[g] = hl - inflate * ww - floor
                p_hi[g] = hh + inflate * ww + floor
        ok = status == PROVEN
        lo = np.full((nb, self.m), np.nan)
        hi = np.full((nb, self.m), np.nan)
        u_lo = np.full((nb, self.m), np.nan)
        u_hi = np.full((nb, self.m), np.nan)
        if ok.any():
            u_lo[ok], u_hi[ok] = p_lo[ok], p_hi[ok]
            cl, ch, empty, more = self.contract(x_lo[ok], x_hi[ok], p_lo[ok], p_hi[ok],
                                                max_iter=max_contractions)
            # a proven box always holds its zero; an empty contraction cannot happen
            # (kept as a guard: such a box is reported as holding no zero)
            lo[ok], hi[ok] = cl, ch
            steps[ok] += more
            status[np.flatnonzero(ok)[empty]] = NO_ZERO
        return KrawczykResult(status=status, lower=lo, upper=hi, unique_lower=u_lo,
                              unique_upper=u_hi, iterations=steps)
