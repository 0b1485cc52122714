"""Exact trigonometric-polynomial form of a serial chain's inertia matrix, and rigorous
enclosures of it and of its derivatives over boxes.

Every entry of D(q) of a serial chain is built from the rotations (cos q_k, sin q_k) of the
revolute joints and the offsets of the prismatic ones by sums and products (J^T S J), so it
is a trigonometric polynomial of degree <= 2 in each angle and a polynomial of degree <= 2
in each offset.  :func:`trig_structure` proves this per function, structurally, by
propagating a degree per variable through the SX graph:

* an input variable: degree 1 in itself (its polynomial degree); ``sin``/``cos`` of
  ``a x_k + const`` (a an integer, built by ``+ - neg twice`` from the input): degree
  |a| in x_k, and x_k is then an *angle*; of a constant: degree 0;
* ``+ -``: the larger degree; ``*``: the sum; ``sq``: twice; ``neg``, ``twice``: the same;
  constants: 0; any other operation on a node that is not constant: unknown.

A variable used both as an angle and polynomially, or an output of unknown degree or of
degree above :data:`MAX_DEGREE` in some variable, makes the form inapplicable (None).  In
an angle x_k of degree d_k the function is exactly ``sum_n a_n cos(n x) + b_n sin(n x)``,
n <= d_k, recovered by the discrete Fourier transform on the 2 d_k + 1 angles 2 pi j /
(2 d_k + 1); in a polynomial variable of degree d_k <= 2 by interpolation on the nodes
{0, 1} (d_k = 1) or {-1, 0, 1} (d_k = 2).  :class:`TrigPoly` computes these coefficients in
the product basis as intervals: the function enclosed by its interval function on boxes
holding each exact grid point, the cosines and sines of the grid angles enclosed, every
sum and product rounded outward.  On a box, each basis term and its derivatives are
products of one-variable functions whose ranges over the box's sides are enclosed exactly
up to rounding; the interval sum of the coefficients times these ranges encloses the
function or any of its partial derivatives over the box (:meth:`TrigPoly.derivative`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from robocert.certifier.interval import IntervalFunction
from robocert.certifier.interval.matrix import _mid_rad
from robocert.certifier.interval.opcodes import _UNARY
from robocert.certifier.interval.rounding import _U, PI_UP, _dn, _up
from robocert.certifier.interval.scalar import _add, _div, _mul, _sq

__all__ = ["MAX_DEGREE", "MAX_POLY_DEGREE", "MAX_TERMS", "TrigStructure", "trig_structure",
           "trig_terms", "TrigPoly", "trig_poly"]

#: Largest structural degree the form accepts in an angle (grids of 2 d + 1 angles) and in a
#: polynomial variable.  D of a serial chain has degree <= 2 in each variable, but its SX
#: graph may reach it through products of degree 3 that cancel (cos^2 + sin^2 = 1):
#: structurally it is then of degree 3, and the grid of 7 angles is exact for it.
MAX_DEGREE = 3
MAX_POLY_DEGREE = 2

_SIN = _UNARY[ca.OP_SIN]
_COS = _UNARY[ca.OP_COS]
_PI_LO, _PI_HI = float(np.pi), PI_UP
#: Frequencies above this are bounded by the magnitudes of their coefficients, not
#: contracted with the basis ranges over the box.
_KEPT_DEGREE = 2
_LINEAR = frozenset({ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE})


@dataclass(frozen=True)
class TrigStructure:
    """The proven structure of a function of m variables with E outputs.

    Attributes:
        angle: per variable, whether it enters only through sin/cos (a trigonometric
            polynomial in it) rather than polynomially.
        degree: (E, m) integers, the degree of each output in each variable.
    """

    angle: tuple[bool, ...]
    degree: np.ndarray


def trig_structure(f: ca.Function) -> TrigStructure | None:
    """The degree structure of the SX function ``f`` (one vector input) by the rules of the
    module docstring, or None when the form does not apply."""
    m = f.nnz_in(0)
    if f.n_in() != 1 or f.n_out() != 1:
        return None
    zero = np.zeros(m, dtype=int)
    nope = np.zeros(m, dtype=bool)
    deg: dict[int, np.ndarray | None] = {}   # work slot -> degree per variable
    raw: dict[int, np.ndarray] = {}   # slot -> variables entering it other than by sin/cos
    aff: dict[int, tuple[int, int] | None] = {}   # slot -> (k, a): a x_k + const, k=-1 const
    used_angle, used_poly = np.zeros(m, bool), np.zeros(m, bool)
    out = np.full((f.nnz_out(0), m), -1, dtype=int)
    for i in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(i), f.instruction_input(i), f.instruction_output(i)
        if op == ca.OP_OUTPUT:
            if deg[ins[0]] is None:
                return None
            used_poly |= raw[ins[0]]
            out[outs[1]] = deg[ins[0]]
            continue
        o = outs[0]
        if op == ca.OP_INPUT:
            deg[o], aff[o], raw[o] = zero.copy(), (ins[1], 1), nope.copy()
            deg[o][ins[1]] = 1
            raw[o][ins[1]] = True
            continue
        if op == ca.OP_CONST:
            deg[o], aff[o], raw[o] = zero, (-1, 0), nope
            continue
        if op == ca.OP_ASSIGN:
            deg[o], aff[o], raw[o] = deg[ins[0]], aff[ins[0]], raw[ins[0]]
            continue
        args = [ins[0]] if op in _UNARY else [ins[0], ins[1]]
        ds = [deg[a] for a in args]
        if op in (ca.OP_SIN, ca.OP_COS):
            deg[o], aff[o], raw[o] = _trig_degree(aff[ins[0]], ds[0], m, used_angle), None, nope
            continue
        raw[o] = np.logical_or.reduce([raw[a] for a in args])
        if any(d is None for d in ds) or op not in _LINEAR:
            const = all(d is not None and not d.any() for d in ds)
            deg[o], aff[o] = (zero, (-1, 0)) if const else (None, None)
            continue
        if op == ca.OP_MUL:
            deg[o] = ds[0] + ds[1]
        elif op == ca.OP_SQ:
            deg[o] = 2 * ds[0]
        else:
            deg[o] = np.maximum(ds[0], ds[-1])
        aff[o] = _affine(op, [aff[a] for a in args])
    if (out < 0).any() or (used_angle & used_poly).any() or (out > MAX_DEGREE).any() \
            or (out[:, used_poly] > MAX_POLY_DEGREE).any():
        return None
    return TrigStructure(angle=tuple(bool(a) for a in used_angle), degree=out)


def _trig_degree(a: tuple[int, int] | None, d: np.ndarray | None, m: int,
                 used_angle: np.ndarray) -> np.ndarray | None:
    """Degree of sin/cos of a node: (k, a) affine -> |a| in x_k; a constant -> 0."""
    if a is None:
        return np.zeros(m, dtype=int) if d is not None and not d.any() else None
    k, coef = a
    out = np.zeros(m, dtype=int)
    if k >= 0 and coef != 0:
        out[k] = abs(coef)
        used_angle[k] = True
    return out


def _affine(op: int, args: list[tuple[int, int] | None]) -> tuple[int, int] | None:
    """The (k, a) of a x_k + const after ``+ - neg twice`` (None otherwise)."""
    if any(a is None for a in args) or op in (ca.OP_MUL, ca.OP_SQ):
        return None
    if op == ca.OP_NEG:
        return (args[0][0], -args[0][1])
    if op == ca.OP_TWICE:
        return (args[0][0], 2 * args[0][1])
    (k1, a1), (k2, a2) = args
    if k1 >= 0 and k2 >= 0 and k1 != k2:
        return None
    return (max(k1, k2), a1 + a2 if op == ca.OP_ADD else a1 - a2)


def _angle(num: int, den: int) -> tuple[float, float]:
    """An enclosure [lo, hi] of 2 pi num / den (floats, rounded outward)."""
    tl, th = _mul(np.array(_PI_LO), np.array(_PI_HI), np.array(2.0 * num), np.array(2.0 * num))
    lo, hi = _div(tl, th, np.array(float(den)), np.array(float(den)))
    return float(lo), float(hi)


def _axis_nodes(angle: bool, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(node_lo, node_hi, w_lo, w_hi) of one variable: enclosures of the grid nodes, and the
    interval matrix W (modes x nodes) with coefficient_n = sum_j W[n, j] f(node_j)."""
    if d == 0:
        one = np.ones((1, 1))
        return np.zeros(1), np.zeros(1), one, one
    if not angle:
        nodes = np.array([0.0, 1.0]) if d == 1 else np.array([-1.0, 0.0, 1.0])
        w = (np.array([[1.0, 0.0], [-1.0, 1.0]]) if d == 1 else
             np.array([[0.0, 1.0, 0.0], [-0.5, 0.0, 0.5], [0.5, -1.0, 0.5]]))
        return nodes, nodes, w, w    # exact (halves of floats)
    n = 2 * d + 1
    ang = np.array([_angle(j, n) for j in range(n)])
    wl, wh = np.empty((n, n)), np.empty((n, n))
    wl[0], wh[0] = _dn(np.full(n, 1.0 / n)), _up(np.full(n, 1.0 / n))
    two_l, two_h = _dn(np.array(2.0 / n)), _up(np.array(2.0 / n))
    for t in range(1, d + 1):
        a = np.array([_angle((t * j) % n, n) for j in range(n)])
        for row, fun in ((2 * t - 1, _COS), (2 * t, _SIN)):
            vl, vh = fun(a[:, 0], a[:, 1])
            wl[row], wh[row] = _mul(vl, vh, two_l, two_h)
    return ang[:, 0], ang[:, 1], wl, wh


def _basis_ranges(angle: bool, d: int, lo: np.ndarray, hi: np.ndarray, t: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Enclosures (N, modes) of the t-th derivative of each basis function of one variable
    over [lo, hi] (arrays of N interval ends): angles 1, cos x, sin x, cos 2x, sin 2x, ...;
    polynomial variables 1, x, x^2."""
    n_box = lo.shape[0]
    modes = 2 * d + 1 if angle else d + 1
    rl, rh = np.zeros((n_box, modes)), np.zeros((n_box, modes))
    if t == 0:
        rl[:, 0] = rh[:, 0] = 1.0
    if not angle:
        if d >= 1:
            rl[:, 1], rh[:, 1] = (lo, hi) if t == 0 else (1.0, 1.0) if t == 1 else (0.0, 0.0)
        if d >= 2:
            if t == 0:
                rl[:, 2], rh[:, 2] = _sq(lo, hi)
            elif t == 1:
                rl[:, 2], rh[:, 2] = 2.0 * lo, 2.0 * hi    # exact
            elif t == 2:
                rl[:, 2] = rh[:, 2] = 2.0
        return rl, rh
    for n in range(1, d + 1):
        xl, xh = _dn(n * lo), _up(n * hi)
        cl, ch = _COS(xl, xh)
        sl, sh = _SIN(xl, xh)
        # d^t/dx^t of cos(n x): n^t times cos, -sin, -cos, sin (t mod 4); sin(n x) starts
        # three steps on
        cyc = [(cl, ch), (-sh, -sl), (-ch, -cl), (sl, sh)]
        scale = float(n ** t)
        for row, shift in ((2 * n - 1, 0), (2 * n, 3)):
            a, b = cyc[(t + shift) % 4]
            rl[:, row], rh[:, row] = _dn(scale * a), _up(scale * b)
    return rl, rh


class TrigPoly:
    """Interval coefficients of a function of proven :class:`TrigStructure` in the product
    basis (module docstring), and enclosures of its partial derivatives over boxes.

    Args:
        itv: the interval function of the function (one vector input, E outputs).
        structure: its :func:`trig_structure`.
    """

    def __init__(self, itv: IntervalFunction, structure: TrigStructure) -> None:
        self.structure = structure
        #: contracted terms per output (the product of the kept modes)
        self.terms = trig_terms(structure)
        self.sparsity = itv.f.sparsity_out(0)
        degree = structure.degree
        self.angle = structure.angle
        self.d = tuple(int(v) for v in degree.max(axis=0)) if degree.size else ()
        axes = [_axis_nodes(a, d) for a, d in zip(self.angle, self.d, strict=True)]
        glo = np.stack(np.meshgrid(*[a[0] for a in axes], indexing="ij"), -1).reshape(
            -1, len(axes))
        ghi = np.stack(np.meshgrid(*[a[1] for a in axes], indexing="ij"), -1).reshape(
            -1, len(axes))
        vl, vh = itv.enclose(glo, ghi)                     # (G, E)
        shape = tuple(a[2].shape[1] for a in axes)
        cl = vl.T.reshape(-1, *shape)
        ch = vh.T.reshape(-1, *shape)
        for k, (_, _, wl, wh) in enumerate(axes):
            cl, ch = _contract_axis(cl, ch, wl, wh, k + 1)
        # modes above an output's own degree in a variable are exactly zero
        for k, a in enumerate(self.angle):
            for e in range(cl.shape[0]):
                top = 2 * degree[e, k] + 1 if a else degree[e, k] + 1
                idx = [e] + [slice(None)] * len(axes)
                idx[k + 1] = slice(top, None)
                cl[tuple(idx)] = 0.0
                ch[tuple(idx)] = 0.0
        self._finish(cl, ch)

    def part(self, rows: range) -> TrigPoly:
        """The :class:`TrigPoly` of the output rows ``rows`` of a column-vector function
        (its structural non-zeros there, as a column of ``len(rows)``), from the
        coefficient enclosures already computed (those of every output are enclosures of
        its own coefficients, so those of a part are too), with the modes of the part's
        own degrees."""
        sp = self.sparsity
        if sp.size2() != 1 or rows.step != 1:
            raise ValueError("TrigPoly.part takes consecutive rows of a column vector")
        nz = np.flatnonzero((np.asarray(sp.row()) >= rows.start)
                            & (np.asarray(sp.row()) < rows.stop))
        out = object.__new__(TrigPoly)
        degree = self.structure.degree[nz]
        out.structure = TrigStructure(self.angle, degree)
        out.terms = trig_terms(out.structure)
        out.sparsity = ca.Sparsity(len(rows), 1, [0, nz.size],
                                   [int(r) - rows.start for r in np.asarray(sp.row())[nz]])
        out.angle = self.angle
        out.d = tuple(int(v) for v in degree.max(axis=0)) if degree.size else ()
        modes = (nz,) + tuple(slice(0, 2 * d + 1 if a else d + 1)
                              for a, d in zip(out.angle, out.d, strict=True))
        out._finish(self.cl[modes], self.ch[modes])
        return out

    def _finish(self, cl: np.ndarray, ch: np.ndarray) -> None:
        """The coefficients ``cl``, ``ch`` (E, modes...) laid out for the forms."""
        self.cl, self.ch = cl, ch
        # the modes of frequency above _KEPT_DEGREE (zero when the structural degree 3 of
        # the graph is a true degree 2) are bounded in magnitude, not contracted
        self._kept = tuple(min(d, _KEPT_DEGREE) if a else d
                           for a, d in zip(self.angle, self.d, strict=True))
        flat = np.concatenate([cl.reshape(cl.shape[0], -1), ch.reshape(cl.shape[0], -1)], 1)
        _, first, self._entry = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        cl, ch = cl[first], ch[first]
        kept = (slice(None),) + tuple(slice(0, 2 * d + 1 if a else d + 1)
                                      for a, d in zip(self.angle, self._kept, strict=True))
        self._tail_mag = np.maximum(np.abs(cl), np.abs(ch))
        self._tail_mag[kept] = 0.0
        self._tail_memo: dict[tuple[int, ...], np.ndarray] = {}
        # contraction order: the variable of most modes first (the largest reduction); the
        # coefficient tensor of the distinct outputs (D is symmetric) holds it last
        self._order = tuple(sorted(range(len(self.d)), key=lambda k: -cl[kept].shape[k + 1]))
        perm = (0,) + tuple(1 + k for k in reversed(self._order))
        self._cmid, self._crad = _mid_rad(cl[kept].transpose(perm), ch[kept].transpose(perm))

    @cached_property
    def _cmid_front(self) -> np.ndarray:
        """The float coefficients laid out for the Bernstein contraction
        (:func:`~robocert.certifier.proven.bernstein._contract`), contiguous: the modes of
        the second to the last variable of the contraction order, the distinct outputs,
        then the modes of the first variable."""
        k = len(self._order)
        perm = tuple(range(k - 1, 0, -1)) + (0, k)
        return np.ascontiguousarray(self._cmid.transpose(perm))

    def _tail(self, orders: tuple[int, ...], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Upper bound (N, E distinct) of |d^orders| of the modes not contracted over each
        box: sum |c| prod_k w_k, with w_k = n^(t_k) for an angle's frequency n
        (|d^t cos(n x)| <= n^t; 0 for the constant mode when t > 0) and, for a polynomial
        variable, the largest |d^t x^i| over the box's side; each float sum of G
        non-negative terms scaled by 1 + 3 (G + 2) u for its rounding."""
        if orders not in self._tail_memo:
            w = np.ones((1,) + self._tail_mag.shape[1:])
            for k, (a, d) in enumerate(zip(self.angle, self.d, strict=True)):
                if not a:
                    continue
                freq = (np.arange(2 * d + 1) + 1) // 2
                wk = np.where(freq == 0, 1.0 if orders[k] == 0 else 0.0,
                              np.power(np.maximum(freq, 1), orders[k]).astype(float))
                shape = [1] * w.ndim
                shape[k + 1] = 2 * d + 1
                w = w * wk.reshape(shape)
            angles = tuple(k + 1 for k, a in enumerate(self.angle) if a)
            t = (self._tail_mag * w).sum(axis=angles)       # (E, modes of the polynomials)
            self._tail_memo[orders] = _up(t * (1.0 + 3.0 * (w.size + 2) * _U))
        t = np.broadcast_to(self._tail_memo[orders][None],
                            (lo.shape[0],) + self._tail_memo[orders].shape)
        for k in reversed([k for k, a in enumerate(self.angle) if not a]):
            rl, rh = _basis_ranges(False, self.d[k], lo[:, k], hi[:, k], orders[k])
            mag = np.maximum(np.abs(rl), np.abs(rh))
            mag = mag.reshape((mag.shape[0],) + (1,) * (t.ndim - 2) + (mag.shape[1],))
            acc = sum(t[..., i] * mag[..., i] for i in range(mag.shape[-1]))
            t = _up(acc * (1.0 + 3.0 * (mag.shape[-1] + 2) * _U))
        return t

    def derivative(self, lo: np.ndarray, hi: np.ndarray, orders: tuple[int, ...]
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure (N, E) of d^orders f (orders[k]-th derivative in variable k) over
        each box (rows of ``lo``, ``hi``, shape (N, m))."""
        return self._contract(lo, hi, orders, {})

    def hessian(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure (N, E, m, m) of the Hessian of every output over each box."""
        m = lo.shape[1]
        memo: dict = {}
        hl = np.empty((lo.shape[0], self.cl.shape[0], m, m))
        hh = np.empty_like(hl)
        for k in range(m):
            for j in range(k, m):
                t = [0] * m
                t[k] += 1
                t[j] += 1
                a, b = self._contract(lo, hi, tuple(t), memo)
                hl[:, :, k, j] = hl[:, :, j, k] = a
                hh[:, :, k, j] = hh[:, :, j, k] = b
        return hl, hh

    def _contract(self, lo: np.ndarray, hi: np.ndarray, orders: tuple[int, ...],
                  memo: dict) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of shape (N, E) of the derivative of order ``orders`` over each box:
        the coefficients contracted with the basis ranges one variable after the other,
        in midpoint-radius form (:func:`_mr_dot`); the partial sums of common prefixes
        (in the contraction order) are shared through ``memo``."""
        mid, rad = self._partial(lo, hi, tuple(orders[k] for k in self._order), memo)
        rad = _up(rad + self._tail(tuple(orders), lo, hi))
        lo_out, hi_out = _dn(mid - rad), _up(mid + rad)
        return lo_out[:, self._entry], hi_out[:, self._entry]

    def _partial(self, lo: np.ndarray, hi: np.ndarray, prefix: tuple[int, ...], memo: dict
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(mid, rad) of the coefficients contracted over the first len(prefix) variables
        of the contraction order (derivative orders ``prefix``), shape (N, E distinct,
        modes of the others); the empty prefix is the coefficients, shape (1, ...)."""
        if prefix in memo:
            return memo[prefix]
        if not prefix:
            res = self._cmid[None], self._crad[None]
        else:
            k = self._order[len(prefix) - 1]
            pm, pr = self._partial(lo, hi, prefix[:-1], memo)
            t = prefix[-1]
            bl, bh = _basis_ranges(self.angle[k], self._kept[k], lo[:, k], hi[:, k], t)
            # the basis functions whose t-th derivative is identically 0 drop out
            idx = np.arange(1 if self.angle[k] and t > 0 else 0 if self.angle[k] else t,
                            bl.shape[1])
            res = _mr_dot(pm[..., idx], pr[..., idx], *_mid_rad(bl[:, idx], bh[:, idx]))
        memo[prefix] = res
        return res


_TINY = 2.0 ** -1020


def _mr_dot(pm: np.ndarray, pr: np.ndarray, bm: np.ndarray, br: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Sum over the last axis of the interval products <pm, pr> <bm, br>, ``p`` of shape
    (N or 1, ..., n), ``b`` of shape (N, n): (mid, rad) of shape (N, ...).

    mid = fl(sum pm bm); rad bounds |pm| br + pr (|bm| + br) + the error of mid, which
    for a float dot product of n terms in any order is at most gamma_n sum |pm| |bm|,
    gamma_n = n u / (1 - n u) (u = 2^-53); each non-negative dot product computed in
    floats is within gamma_n of its exact value, so the sum of the three is scaled by
    1 + 4 gamma_(n+2) and rounded up, plus an absolute 2^-1020 for underflow (rump 1999,
    midpoint-radius interval arithmetic)."""
    n = bm.shape[1]
    out = (bm.shape[0],) + pm.shape[1:-1]
    if n == 0:
        return np.zeros(out), np.zeros(out)
    a = pm.reshape(pm.shape[0], -1, n)
    aa, rr = np.abs(a), pr.reshape(pr.shape[0], -1, n)
    bb, bs = np.abs(bm), _up(np.abs(bm) + br)
    # one term after the other, in a fixed order: each box's result does not depend on
    # the other boxes of the batch (the proof checker re-evaluates in other batches)
    mid, r1, r2, r3 = (sum(x[:, :, i] * y[:, i, None] for i in range(n))
                       for x, y in ((a, bm), (aa, br), (rr, bs), (aa, bb)))
    g = n * _U / (1.0 - n * _U)
    g2 = (n + 2) * _U / (1.0 - (n + 2) * _U)
    rad = _up((r1 + r2 + g * r3) * (1.0 + 4.0 * g2)) + _TINY
    return mid.reshape(out), rad.reshape(out)


def _contract_axis(cl: np.ndarray, ch: np.ndarray, wl: np.ndarray, wh: np.ndarray, ax: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """new[..., n, ...] = sum_j W[n, j] c[..., j, ...] along axis ``ax``, rounded outward."""
    cl, ch = np.moveaxis(cl, ax, 0), np.moveaxis(ch, ax, 0)
    outl, outh = np.empty((wl.shape[0],) + cl.shape[1:]), np.empty((wl.shape[0],) + cl.shape[1:])
    for n in range(wl.shape[0]):
        sl, sh = _mul(cl[0], ch[0], wl[n, 0], wh[n, 0])
        for j in range(1, wl.shape[1]):
            ql, qh = _mul(cl[j], ch[j], wl[n, j], wh[n, j])
            sl, sh = _add(sl, sh, ql, qh)
        outl[n], outh[n] = sl, sh
    return np.moveaxis(outl, 0, ax), np.moveaxis(outh, 0, ax)


#: At most this many contracted terms per output (the product over the variables of the
#: kept modes, 5 per angle): the box evaluation costs about that many interval products
#: per box and output.  Measured per batch of 256 boxes against the natural Hessian: 1.3
#: times its time at 375 terms (a random 4-joint arm), 1.7 at 625 (the PUMA's 4 angles),
#: 11 at 3125 (the UR5's 5 angles), where the form is not used.
MAX_TERMS = 1024


def trig_poly(itv: IntervalFunction, max_terms: int = MAX_TERMS) -> TrigPoly | None:
    """The :class:`TrigPoly` of ``itv`` when its structure is proven and it has at most
    ``max_terms`` contracted terms per output (else None)."""
    structure = trig_structure(itv.f)
    if structure is None or trig_terms(structure) > max_terms:
        return None
    return TrigPoly(itv, structure)


def trig_terms(structure: TrigStructure) -> int:
    """The contracted terms per output: the product over the variables of the kept modes
    (1 for a function without outputs, such as a structural zero)."""
    d = structure.degree.max(axis=0) if structure.degree.size else \
        np.zeros(len(structure.angle), dtype=int)
    return int(np.prod([2 * min(int(k), _KEPT_DEGREE) + 1 if a else int(k) + 1
                        for a, k in zip(structure.angle, d, strict=True)]))
