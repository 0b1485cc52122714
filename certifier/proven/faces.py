"""The sphere of unit velocities as the faces of a cube, and the rational Bernstein bound
of the Coriolis torque on them.

gamma = max over q and unit x of ||h(q, x)||_2, h(q, x) = C(q, x) x, the Coriolis and
centripetal torque (:mod:`~robocert.certifier.proven.torque`).  h is quadratic in x, so
||h(q, x)|| / ||x||^2 is that of the unit x / ||x||, and h(q, -x) = h(q, x).  Every x != 0 is,
up to its sign and length, a point of one face of the cube [-1, 1]^n, x_k = 1 with k the
index of its largest magnitude: so with u the other n - 1 coordinates in [-1, 1],

    gamma = max over k, q and u in [-1, 1]^(n-1) of ||h_k(q, u)|| / (1 + ||u||^2),

h_k(q, u) = h(q, x) at x_k = 1.  In u, h_k is a polynomial of degree at most 2 in each
coordinate, with 3^(n-1) Bernstein coefficients where the hyperspherical angles of the
torque form need 3 5^(n-2) (81 against 375 at n = 5): the form applies to arms whose torque
form has too many terms.  Per box the bound is the rational Bernstein form of
:func:`~robocert.certifier.proven.bernstein_ratio.bernstein_vec_ratio_bound`.

The n faces make one search box: the first coordinate u_1 of face k is written v = u_1 +
2 k, so v runs over [-1, 2 S - 1] with S = 2^ceil(log2 n) slots of width 2, face k the slot
[2 k - 1, 2 k + 1] (subtracting 2 k from v in that slot is exact, Sterbenz).  Bisecting v
at its midpoints cuts the root at every odd integer within log2 S levels, so every box
below lies in one slot; a box over two slots has no bound (+inf) and is split along v
first; the slots k >= n hold no face (-inf: no velocity is there).  Neighbouring slots
share an end, v = 2 k + 1, which is u_1 = 1 of face k and u_1 = -1 of face k + 1; a box
is read in the slot that holds it (a point box there in the upper one), so the bound of
the whole face rests on the leaves of the search tiling its root with sides of positive
width: every point of face k lies in a leaf of slot k, or in one over two slots.
"""

from __future__ import annotations

from math import isqrt

import numpy as np

from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.bernstein import MAX_VEC_TERMS
from robocert.certifier.proven.bernstein_ratio import bernstein_vec_ratio_bound
from robocert.certifier.proven.trig_poly import TrigPoly, trig_poly

__all__ = ["FACE_FORM", "face_slots", "face_root", "face_of", "face_point", "FaceBound"]

#: The enclosure form of the search (an upper bound of ||h_k|| / (1 + ||u||^2) per box).
FACE_FORM = "vec_ratio_faces_bernstein"


def face_slots(n: int) -> int:
    """S: the slots of v, the least power of two at least n."""
    return 1 << max(n - 1, 0).bit_length()


def face_root(lo: np.ndarray, hi: np.ndarray, variables: list[int], n: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """The search box: the joint box over ``variables``, v in [-1, 2 S - 1], the other
    n - 2 coordinates of u in [-1, 1]."""
    rlo = np.concatenate([np.asarray(lo, dtype=float)[variables], -np.ones(n - 1)])
    rhi = np.concatenate([np.asarray(hi, dtype=float)[variables], np.ones(n - 1)])
    if n > 1:
        rhi[len(variables)] = 2.0 * face_slots(n) - 1.0
    return rlo, rhi


def face_of(v_lo: np.ndarray, v_hi: np.ndarray) -> np.ndarray:
    """The slot k (N,) of each v side [v_lo, v_hi]: the one whose [2 k - 1, 2 k + 1] holds
    it, -1 where the side lies in no single slot."""
    k = np.floor(0.25 * (v_lo + v_hi) + 0.5)
    inside = (v_lo >= 2.0 * k - 1.0) & (v_hi <= 2.0 * k + 1.0)
    return np.where(inside, k, -1).astype(int)


def face_point(x: np.ndarray, variables_q: np.ndarray) -> np.ndarray:
    """The search point of the direction +-x (n,) at the joints ``variables_q``: k the
    index of the largest |x_k|, u = x / x_k without x_k, v = u_1 + 2 k."""
    x = np.asarray(x, dtype=float)
    k = int(np.argmax(np.abs(x)))
    u = np.delete(x / x[k], k)
    if u.size:
        u[0] += 2.0 * k
    return np.concatenate([np.asarray(variables_q, dtype=float), u])


class FaceBound:
    """The per-box bound of the search over the faces (module docstring), built from the
    interval function of the stacked torques: an (n^2,) column, rows k n to k n + n - 1
    the torque h_k of face k, of x = (joints, u_1, ..., u_(n-1)).

    The coefficients are those of the stacked torques (one interval evaluation on their
    grid), each face taking its rows (:meth:`~.trig_poly.TrigPoly.part`).  ``applies`` is
    False for a single joint, and when the stacked torques have no proven structure, more
    than :data:`~robocert.certifier.proven.bernstein.MAX_VEC_TERMS` terms per entry (their
    degrees are the largest over the faces), or a coordinate of u that is not a polynomial
    of degree at most 2; the bound is then +inf everywhere.
    """

    def __init__(self, itv: IntervalFunction) -> None:
        f = itv.f
        self.n = n = isqrt(f.size1_out(0))
        self.dq = f.nnz_in(0) - (n - 1)
        quadratic = tuple(range(self.dq, f.nnz_in(0)))
        whole = trig_poly(itv, max_terms=MAX_VEC_TERMS)
        self.polys: list[TrigPoly] = []
        if whole is not None and not any(whole.angle[j] or whole.d[j] > 2 for j in quadratic):
            self.polys = [whole.part(range(k * n, (k + 1) * n)) for k in range(n)]
        self.applies = bool(self.polys) and n > 1
        self.quadratic = quadratic

    def local(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                              np.ndarray]:
        """(slot (N,), lo, hi): each box's slot (-1 over two) and the box in the
        coordinates of its face (u_1 = v - 2 k)."""
        v = self.dq
        k = face_of(lo[:, v], hi[:, v])
        shift = 2.0 * np.maximum(k, 0)
        flo, fhi = lo.copy(), hi.copy()
        flo[:, v] -= shift
        fhi[:, v] -= shift
        return k, flo, fhi

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        out = np.full(lo.shape[0], np.inf)
        if not self.applies:
            return out
        k, flo, fhi = self.local(lo, hi)
        out[k >= self.n] = -np.inf
        for face, poly in enumerate(self.polys):
            rows = np.flatnonzero(k == face)
            if rows.size:
                out[rows] = bernstein_vec_ratio_bound(poly, flo[rows], fhi[rows],
                                                      self.quadratic)
        return out
