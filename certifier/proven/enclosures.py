"""The enclosure forms that bound a box in the serial branch and bound searches, by name.

A search (:mod:`robocert.certifier.proven.inertia_gravity`,
:mod:`robocert.certifier.proven.christoffel`) takes its per-box bound from a form here, and
a proof (:mod:`robocert.certifier.proof_record`) records the form's name; the checker
(:mod:`robocert.certifier.proof_check`) looks the same form up and re-evaluates it on the
recorded boxes through :func:`robocert.certifier.globalopt.box_upper_bounds`, the code the
search used, so it gets bitwise the numbers the search got.

Forms (``sense`` +1: an upper bound of the quantity on the box, -1: a lower bound):

* ``sym_eig_lower_centred`` (-1): lambda_min of a symmetric matrix function, the lower end
  of :func:`~robocert.certifier.interval.sym_eig_bounds` of its centred enclosure;
* ``sym_eig_upper_centred`` (+1): lambda_max, the upper end of the same;
* ``sym_norm_upper_centred`` (+1): ||M||_2 of a symmetric matrix function, the smaller of
  :func:`~robocert.certifier.interval.norm2_upper` and max(|lambda_lo|, |lambda_hi|) of
  :func:`~robocert.certifier.interval.sym_eig_bounds`, on its centred enclosure;
* ``sym_eig_lower_taylor2`` (-1): lambda_min, the larger of ``sym_eig_lower_centred`` and
  the second-order Taylor-vertex bound of
  :func:`~robocert.certifier.proven.taylor.taylor_eig_bounds` (the search of sigma1);
* ``sym_eig_upper_taylor2`` (+1): lambda_max, the smaller of ``sym_eig_upper_centred`` and
  the Taylor-vertex bound's upper end (sigma2, and gamma from the Coriolis Gram matrix);
* ``sym_eig_lower_taylor2_trig`` / ``sym_eig_upper_taylor2_trig`` (-1 / +1): the
  ``taylor2`` forms with the Hessian enclosure of the remainder intersected with that of
  the exact trigonometric-polynomial form of the matrix
  (:meth:`~robocert.certifier.proven.trig_poly.TrigPoly.hessian`), when
  :func:`~robocert.certifier.proven.trig_poly.trig_structure` proves the form on the
  function's SX graph (otherwise exactly the ``taylor2`` forms).  The coefficients are
  recomputed from the function each time the form is built, never read from a proof;
* ``sym_eig_lower_bernstein`` / ``sym_eig_upper_bernstein`` (-1 / +1): lambda_min /
  lambda_max from the matrix Bernstein coefficients of the half-angle form of the
  trigonometric-polynomial matrix
  (:func:`~robocert.certifier.proven.bernstein.bernstein_eig_bound`; the sigma searches),
  on boxes where it applies, else the ``taylor2_trig`` forms;
* ``sym_norm_upper_bernstein`` (+1): ||M||_2 of a symmetric matrix function, the larger
  of the Bernstein bounds of lambda_max and -lambda_min (two factorisations per
  coefficient) where the form applies, else ``sym_norm_upper_centred``
  (gamma as the norm of the Christoffel pencil,
  :mod:`~robocert.certifier.proven.pencil`);
* ``vec_norm_upper_centred`` (+1): ||v||_2 of a column-vector function, the norm of the
  magnitudes of its centred enclosure (:func:`~robocert.certifier.interval.vec_norm2_upper`);
* ``vec_norm_upper_bernstein`` (+1): ||v||_2 of a column-vector function, the largest
  coefficient norm of its Bernstein form over its weight
  (:func:`~robocert.certifier.proven.bernstein.bernstein_vec_norm_bound`; gamma as the
  Coriolis torque at unit speed, :mod:`~robocert.certifier.proven.torque`) where it
  applies, else ``vec_norm_upper_centred``;
* ``vec_norm_upper_bernstein_stacked`` (+1): the same, with the modes of every angle too
  wide for the half-angle form kept and their norms summed, so that it bounds every box
  (gamma from a block of joints, :mod:`~robocert.certifier.proven.blocks`);
* ``vec_ratio_faces_bernstein`` (+1): the Coriolis torque at unit speed over the faces of
  the cube of velocities (:mod:`~robocert.certifier.proven.faces`), the rational Bernstein
  bound of each face;
* ``scalar_centred`` (+1): a scalar function, its centred (mean-value) enclosure
  intersected with the natural one (:func:`~robocert.certifier.globalopt.global_max`
  with ``f`` and ``centered=True``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robocert.certifier.globalopt import box_upper_bounds
from robocert.certifier.interval import (
    IntervalFunction,
    norm2_upper,
    sym_eig_bounds,
    vec_norm2_upper,
)
from robocert.certifier.proven.bernstein import MAX_TERMS as BERNSTEIN_MAX_TERMS
from robocert.certifier.proven.bernstein import (
    MAX_VEC_TERMS,
    bernstein_eig_bound,
    bernstein_vec_norm_bound,
)
from robocert.certifier.proven.faces import FACE_FORM, FaceBound
from robocert.certifier.proven.taylor import taylor_eig_bounds
from robocert.certifier.proven.trig_poly import MAX_TERMS, TrigPoly, trig_poly

__all__ = ["EnclosureForm", "FORMS", "STACKED_FORM", "form"]

#: The vector Bernstein form with the modes of the too wide angles summed.
STACKED_FORM = "vec_norm_upper_bernstein_stacked"

#: A per-box bound: (lo, hi) of shape (n_boxes, n) -> (n_boxes,).
Bounder = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _eig_lower(itv: IntervalFunction) -> Bounder:
    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        ml, mh = itv.enclose_dense(bl, bh, centered=True)
        return sym_eig_bounds(ml, mh)[0][:, 0]
    return bound


def _eig_upper(itv: IntervalFunction) -> Bounder:
    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        ml, mh = itv.enclose_dense(bl, bh, centered=True)
        return sym_eig_bounds(ml, mh)[1][:, -1]
    return bound


def _taylor_bounder(itv: IntervalFunction, sense: int, poly: TrigPoly | None) -> Bounder:
    """On each box the tighter of the centred bound and
    :func:`~robocert.certifier.proven.taylor.taylor_eig_bounds` (lambda_min for ``sense``
    -1, lambda_max for +1), with the Hessian of ``poly`` when given."""
    centred = (_eig_lower if sense < 0 else _eig_upper)(itv)
    hess = None if poly is None else poly.hessian
    pick, end = (np.fmax, 0) if sense < 0 else (np.fmin, 1)

    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        return pick(centred(bl, bh), taylor_eig_bounds(itv, bl, bh, hess)[end])
    return bound


def _taylor(sense: int, trig: bool) -> Callable[[IntervalFunction], Bounder]:
    """The Taylor-vertex forms (:func:`_taylor_bounder`), with the Hessian of the
    trigonometric form (:func:`~robocert.certifier.proven.trig_poly.trig_poly`) when
    ``trig`` and it applies."""
    return lambda itv: _taylor_bounder(itv, sense, trig_poly(itv) if trig else None)


def _bernstein(sense: int) -> Callable[[IntervalFunction], Bounder]:
    """The matrix Bernstein forms: on each box the bound of
    :func:`~robocert.certifier.proven.bernstein.bernstein_eig_bound` where it applies (the
    trigonometric structure proven with at most
    :data:`~robocert.certifier.proven.bernstein.MAX_TERMS` terms, and the box's angle sides
    below 2 pi / 3), on the other boxes the ``taylor2_trig`` form (its Hessian from the
    same coefficients when they have at most
    :data:`~robocert.certifier.proven.trig_poly.MAX_TERMS` terms) for an eigenvalue
    (``sense`` -1 or +1), ``sym_norm_upper_centred`` for the spectral norm (``sense``
    0)."""
    def make(itv: IntervalFunction) -> Bounder:
        poly = trig_poly(itv, max_terms=BERNSTEIN_MAX_TERMS)
        if sense == 0:
            fallback = _sym_norm_upper(itv)
        else:
            hess = poly if poly is not None and poly.terms <= MAX_TERMS else None
            fallback = _taylor_bounder(itv, sense, hess)

        return _or_fallback(None if poly is None else
                            lambda bl, bh: bernstein_eig_bound(poly, bl, bh, sense),
                            fallback, -np.inf if sense < 0 else np.inf)
    return make


def _or_fallback(primary: Bounder | None, fallback: Bounder, empty: float) -> Bounder:
    """``primary`` on each box, ``fallback`` on the boxes where it gave no finite bound
    (all of them when ``primary`` is None, filled with ``empty`` first)."""
    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        out = np.full(bl.shape[0], empty) if primary is None else primary(bl, bh)
        rest = ~np.isfinite(out)
        if rest.any():
            out[rest] = fallback(bl[rest], bh[rest])
        return out
    return bound


def _sym_norm_upper(itv: IntervalFunction) -> Bounder:
    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        ml, mh = itv.enclose_dense(bl, bh, centered=True)
        lam_lo, lam_hi = sym_eig_bounds(ml, mh)
        eig = np.maximum(np.abs(lam_lo[:, 0]), np.abs(lam_hi[:, -1]))
        return np.fmin(norm2_upper(ml, mh), eig)
    return bound


def _vec_norm_upper(itv: IntervalFunction) -> Bounder:
    def bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        ml, mh = itv.enclose_dense(bl, bh, centered=True)
        mag = np.maximum(np.abs(ml), np.abs(mh)).reshape(bl.shape[0], -1)
        return vec_norm2_upper(mag)
    return bound


def _vec_norm_bernstein(itv: IntervalFunction, stack: bool = False) -> Bounder:
    """``vec_norm_upper_bernstein``: the Bernstein bound where the structure is proven
    with at most :data:`~robocert.certifier.proven.bernstein.MAX_VEC_TERMS` terms and the box
    allows it, else the centred one; with ``stack`` (``vec_norm_upper_bernstein_stacked``)
    the Bernstein bound with the modes of the too wide angles summed on every box."""
    if itv.f.size2_out(0) != 1:
        raise ValueError("vec_norm_upper_bernstein bounds a column vector")
    poly = trig_poly(itv, max_terms=MAX_VEC_TERMS)
    return _or_fallback(None if poly is None else
                        lambda bl, bh: bernstein_vec_norm_bound(poly, bl, bh, stack),
                        _vec_norm_upper(itv), np.inf)


@dataclass(frozen=True)
class EnclosureForm:
    """One way of bounding a quantity on a box.

    Attributes:
        name: the key of :data:`FORMS` a proof records.
        sense: +1 (upper bound of a maximised quantity) or -1 (lower bound of a
            minimised one).
        description: what the bound is, in words.
        make: builds the per-box bound from the interval function of the quantity's
            expression; None when the bound is the enclosure of that (scalar) function
            itself.
    """

    name: str
    sense: int
    description: str
    make: Callable[[IntervalFunction], Bounder] | None

    def bounder(self, itv: IntervalFunction) -> Bounder:
        """The per-box bound the search passes as ``upper_bound`` (a lower bound for
        sense -1, as :func:`~robocert.certifier.globalopt.global_min` takes it)."""
        if self.make is None:
            raise ValueError(f"form {self.name} bounds f itself; pass f to global_max")
        return self.make(itv)

    def evaluator(self, itv: IntervalFunction) -> Bounder:
        """The bound on each box (rows of ``lo``, ``hi``), computed as the search did:
        through :func:`~robocert.certifier.globalopt.box_upper_bounds`, negated twice
        for a minimisation as :func:`~robocert.certifier.globalopt.global_min` does.  The
        per-box bound is built once (for the trigonometric forms that computes the
        coefficients), so the returned function may be called on many chunks of boxes."""
        if self.make is None:
            return lambda lo, hi: box_upper_bounds(lo, hi, f=itv, centered=True)
        bound = self.make(itv)
        if self.sense > 0:
            return lambda lo, hi: box_upper_bounds(lo, hi, upper_bound=bound)
        return lambda lo, hi: -box_upper_bounds(
            lo, hi, upper_bound=lambda a, b: -np.asarray(bound(a, b)))

    def evaluate(self, itv: IntervalFunction, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:meth:`evaluator` of ``itv`` on the boxes (rows of ``lo``, ``hi``)."""
        return self.evaluator(itv)(lo, hi)


#: Every form by name.
FORMS: dict[str, EnclosureForm] = {f.name: f for f in (
    EnclosureForm("sym_eig_lower_centred", -1,
                  "lower end of sym_eig_bounds (Weyl, rotated and scaled Gershgorin, "
                  "Ostrowski) of the centred interval enclosure of the matrix", _eig_lower),
    EnclosureForm("sym_eig_upper_centred", +1,
                  "upper end of sym_eig_bounds of the centred interval enclosure of the "
                  "matrix", _eig_upper),
    EnclosureForm("sym_norm_upper_centred", +1,
                  "min of norm2_upper and max |sym_eig_bounds| of the centred interval "
                  "enclosure of the symmetric matrix", _sym_norm_upper),
    EnclosureForm("sym_eig_lower_taylor2", -1,
                  "larger of sym_eig_lower_centred and the second-order Taylor-vertex bound "
                  "(lambda_min is concave: the least over the box's vertices of "
                  "sym_eig_bounds of the linear part plus the interval Hessian remainder)",
                  _taylor(-1, False)),
    EnclosureForm("sym_eig_upper_taylor2", +1,
                  "smaller of sym_eig_upper_centred and the second-order Taylor-vertex bound "
                  "(lambda_max is convex: the largest over the box's vertices of "
                  "sym_eig_bounds of the linear part plus the interval Hessian remainder)",
                  _taylor(+1, False)),
    EnclosureForm("sym_eig_lower_taylor2_trig", -1,
                  "sym_eig_lower_taylor2 with the Hessian enclosure intersected with that of "
                  "the exact trigonometric-polynomial form of the matrix (recomputed from the "
                  "function: its structure proven on its SX graph, its coefficients enclosed "
                  "on the grid), when the structure applies", _taylor(-1, True)),
    EnclosureForm("sym_eig_upper_taylor2_trig", +1,
                  "sym_eig_upper_taylor2 with the Hessian enclosure of the "
                  "trigonometric-polynomial form intersected in, when it applies",
                  _taylor(+1, True)),
    EnclosureForm("sym_eig_lower_bernstein", -1,
                  "lower end of the matrix Bernstein bound of the half-angle form of the "
                  "trigonometric-polynomial matrix (min over the coefficients of "
                  "lambda_min(P_alpha) / w_alpha, recomputed from the function) where it "
                  "applies, else sym_eig_lower_taylor2_trig", _bernstein(-1)),
    EnclosureForm("sym_eig_upper_bernstein", +1,
                  "upper end of the same matrix Bernstein bound (max of lambda_max(P_alpha) "
                  "/ w_alpha) where it applies, else sym_eig_upper_taylor2_trig",
                  _bernstein(+1)),
    EnclosureForm("sym_norm_upper_bernstein", +1,
                  "max(lambda_max, -lambda_min) bounds of the same matrix Bernstein form (the "
                  "spectral norm of a symmetric matrix) where it applies, else "
                  "sym_norm_upper_centred", _bernstein(0)),
    EnclosureForm("vec_norm_upper_centred", +1,
                  "Euclidean norm (rounded up) of the magnitudes of the centred interval "
                  "enclosure of the column vector", _vec_norm_upper),
    EnclosureForm("vec_norm_upper_bernstein", +1,
                  "largest Euclidean norm of the vector Bernstein coefficients of the "
                  "half-angle form over their weights (bernstein_vec_norm_bound, recomputed "
                  "from the function) where it applies, else vec_norm_upper_centred",
                  _vec_norm_bernstein),
    EnclosureForm(STACKED_FORM, +1,
                  "vec_norm_upper_bernstein, where an angle's side is too wide for the "
                  "half-angle form with its modes m kept and the norms ||p_alpha' m|| / "
                  "w_alpha' summed over them (|cos m x|, |sin m x| <= 1), else "
                  "vec_norm_upper_centred", lambda itv: _vec_norm_bernstein(itv, True)),
    EnclosureForm(FACE_FORM, +1,
                  "on each face x_k = 1 of the cube of velocities (the slot of v = u_1 + 2 k), "
                  "the rational Bernstein bound max ||p_alpha|| / (w_alpha d_alpha) of "
                  "||h_k(q, u)|| / (1 + ||u||^2) (bernstein_vec_ratio_bound, recomputed from "
                  "the function); +inf over two slots, -inf in a slot without a face",
                  FaceBound),
    EnclosureForm("scalar_centred", +1,
                  "centred (mean-value) interval enclosure intersected with the natural one",
                  None),
)}


def form(name: str) -> EnclosureForm:
    """The form ``name`` of :data:`FORMS` (KeyError names the known ones)."""
    try:
        return FORMS[name]
    except KeyError:
        raise KeyError(f"unknown enclosure form {name!r} (known: {', '.join(FORMS)})") from None
