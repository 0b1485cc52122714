"""Interval enclosure of a CasADi SX function, vectorised over many boxes.

An :class:`IntervalFunction` walks the instruction list of a CasADi ``SXFunction`` once and
replays it in interval arithmetic (:mod:`robocert.certifier.interval.opcodes`) on NumPy
arrays holding the lower and upper ends of many boxes at once (shape ``(n_boxes, n)``).

Evaluation: the instructions are renamed into static single assignment and grouped by
dependency level; a batch of at most ``_LEVELLED_BOXES`` boxes runs one NumPy call per
(level, operation) on a block of rows, larger batches one call per instruction on CasADi's
work slots (bitwise the same result; ``benchmarks/interval_ops.py`` compares them).

Centred (mean-value) form
-------------------------
For ``c`` in the box ``X``, ``f(X) ⊆ f(c) + J(X) (X - c)`` with ``J(X)`` the natural enclosure
of the CasADi Jacobian (mean value theorem; for the Lipschitz operations ``fabs/fmin/fmax``
the Clarke form of it, whose generalised gradients the interval derivative encloses).  It
is intersected with the natural enclosure.  Functions holding discontinuous operations
(comparisons, ``if_else``, ``sign``, ``floor``, ``ceil``, ``copysign``) use the natural
enclosure only, and so do boxes on which an ``atan2`` may cross its branch cut.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi
import numpy as np

from robocert.certifier.interval.environment import ensure_environment
from robocert.certifier.interval.opcodes import _BINARY, _DISCONTINUOUS, _OP_NAMES, _UNARY
from robocert.certifier.interval.rounding import _dn, _up
from robocert.certifier.interval.scalar import _add, _atan2_cut, _constpow, _mul, _pow
from robocert.errors import IntervalError, UnsupportedOperationError

__all__ = ["IntervalFunction", "enclose_matrix"]

_K_INPUT, _K_CONST, _K_UNARY, _K_BINARY, _K_OUTPUT, _K_ATAN2, _K_COPY = range(7)


class IntervalFunction:
    """Interval enclosure of a CasADi ``SXFunction``, vectorised over boxes.

    The inputs of ``f`` are flattened into one vector: the nonzeros of input 0 (column-major),
    then those of input 1, and so on (``n_in`` entries); the outputs likewise (``n_out``).

    Args:
        f: a CasADi ``Function`` of ``SXFunction`` type (any number of inputs and outputs).

    Raises:
        IntervalError: if ``f`` is not an SX function.
        UnsupportedOperationError: if ``f`` holds an operation with no sound enclosure here.
    """

    def __init__(self, f: casadi.Function) -> None:
        if not isinstance(f, casadi.Function) or not f.is_a("SXFunction"):
            raise IntervalError(
                f"an SX casadi.Function is required, got {type(f).__name__}"
                + (f" of class {f.class_name()}" if isinstance(f, casadi.Function) else "")
            )
        self.f = f
        in_off = np.cumsum([0] + [f.nnz_in(i) for i in range(f.n_in())])
        out_off = np.cumsum([0] + [f.nnz_out(i) for i in range(f.n_out())])
        self.n_in = int(in_off[-1])
        self.n_out = int(out_off[-1])
        self._out_off = out_off
        self.discontinuous = False
        # Static single assignment: rows 0..n_in-1 hold the inputs, then one row per
        # constant and per operation; CasADi's reused work slots map to rows as they go.
        row_of: dict[int, int] = {}
        level = [0] * self.n_in
        const_rows: list[int] = []
        const_vals: list[float] = []
        consts: dict[int, float] = {}
        ops: list[tuple[int, int, Callable, int, int, int]] = []  # level, kind, fn, a, b, out
        out_rows: dict[int, int] = {}
        # CasADi's own order and work slots, for large batches (see _run)
        self._n_work = f.sz_w()
        self._program: list[tuple] = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins = f.instruction_input(k)
            outs = f.instruction_output(k)
            if op == casadi.OP_OUTPUT:
                out_rows[int(out_off[outs[0]] + outs[1])] = row_of[ins[0]]
                self._program.append((_K_OUTPUT, None, ins[0], 0, int(out_off[outs[0]]
                                                                      + outs[1])))
                continue
            o = outs[0]
            if op == casadi.OP_INPUT:
                row_of[o] = int(in_off[ins[0]] + ins[1])
                self._program.append((_K_INPUT, None, row_of[o], 0, o))
                consts.pop(o, None)
                continue
            if op == casadi.OP_CONST:
                c = float(f.instruction_constant(k))
                row_of[o] = len(level)
                level.append(0)
                const_rows.append(row_of[o])
                const_vals.append(c)
                self._program.append((_K_CONST, c, 0, 0, o))
                consts[o] = c
                continue
            if op == casadi.OP_ASSIGN:
                row_of[o] = row_of[ins[0]]
                self._program.append((_K_COPY, None, ins[0], 0, o))
                if ins[0] in consts:
                    consts[o] = consts[ins[0]]
                else:
                    consts.pop(o, None)
                continue
            if op == casadi.OP_CONSTPOW and ins[1] in consts:
                kind, fn, args = _K_UNARY, _constpow(consts[ins[1]]), (ins[0],)
            elif op in _UNARY:
                kind, fn, args = _K_UNARY, _UNARY[op], (ins[0],)
            elif op in _BINARY or op == casadi.OP_CONSTPOW:
                fn = _pow if op == casadi.OP_CONSTPOW else _BINARY[op]
                kind = _K_ATAN2 if op == casadi.OP_ATAN2 else _K_BINARY
                args = (ins[0], ins[1])
            else:
                raise UnsupportedOperationError(_OP_NAMES.get(op, f"OP_{op}"))
            if op in _DISCONTINUOUS:
                self.discontinuous = True
            self._program.append((kind, fn, args[0], args[-1], o))
            a = row_of[args[0]]
            b = row_of[args[-1]]
            row = len(level)
            level.append(1 + max(level[a], level[b]))
            ops.append((level[row], kind, fn, a, b, row))
            row_of[o] = row
            consts.pop(o, None)
        self._n_rows = len(level)
        self._const_rows = np.array(const_rows, dtype=int)
        self._const_vals = np.array(const_vals, dtype=float)[:, None]
        self._out_index = np.array(sorted(out_rows), dtype=int)
        self._out_rows = np.array([out_rows[i] for i in self._out_index], dtype=int)
        # One step per (level, operation): every operation is elementwise, so all the
        # instructions of a level that share an operation run as one call on a block of rows.
        groups: dict[tuple[int, int, int], tuple[Callable, list[int], list[int], list[int]]] = {}
        for lev, kind, fn, a, b, row in ops:
            g = groups.setdefault((lev, kind, id(fn)), (fn, [], [], []))
            g[1].append(a)
            g[2].append(b)
            g[3].append(row)
        self._steps = [(kind, fn, np.array(a), np.array(b), np.array(r))
                       for (_, kind, _), (fn, a, b, r) in sorted(groups.items(),
                                                                 key=lambda kv: kv[0][:2])]
        self._jac: IntervalFunction | None = None

    # ------------------------------------------------------------------------- natural
    #: Batches of at most this many boxes run level by level (:meth:`_run_levels`: few
    #: NumPy calls, but every step gathers and scatters its rows); larger ones
    #: instruction by instruction in CasADi's order on its reused work slots
    #: (:meth:`_run_program`: one call per instruction, no copies). Both give bitwise the
    #: same result. ``benchmarks/interval_ops.py`` measured the crossover at about 600
    #: boxes for a function of 2 250 instructions and 2 000 for one of 100.
    _LEVELLED_BOXES = 512
    #: ... and of at most this many array elements (SSA rows x boxes, 32 MB per array).
    _LEVELLED_MAX = 1 << 22

    def _run(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ensure_environment()
        lo, hi = self._check(lo, hi)
        n = lo.shape[0]
        if n <= self._LEVELLED_BOXES and n * self._n_rows <= self._LEVELLED_MAX:
            return self._run_levels(lo, hi)
        return self._run_program(lo, hi)

    def _run_levels(self, lo: np.ndarray, hi: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One NumPy call per (level, operation) on a block of SSA rows."""
        n = lo.shape[0]
        wl = np.empty((self._n_rows, n))
        wh = np.empty((self._n_rows, n))
        wl[:self.n_in] = lo.T
        wh[:self.n_in] = hi.T
        wl[self._const_rows] = self._const_vals
        wh[self._const_rows] = self._const_vals
        cut = np.zeros(n, dtype=bool)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for kind, fn, a, b, o in self._steps:
                if kind == _K_UNARY:
                    wl[o], wh[o] = fn(wl[a], wh[a])
                    continue
                al, ah, bl, bh = wl[a], wh[a], wl[b], wh[b]
                if kind == _K_ATAN2:
                    cut |= _atan2_cut(al, ah, bl, bh).any(axis=0)
                wl[o], wh[o] = fn(al, ah, bl, bh)
        outl = np.zeros((n, self.n_out))
        outh = np.zeros((n, self.n_out))
        outl[:, self._out_index] = wl[self._out_rows].T
        outh[:, self._out_index] = wh[self._out_rows].T
        return outl, outh, cut

    def _run_program(self, lo: np.ndarray, hi: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One NumPy call per instruction, on CasADi's work slots."""
        n = lo.shape[0]
        inl = np.ascontiguousarray(lo.T)
        inh = np.ascontiguousarray(hi.T)
        wl: list = [None] * self._n_work
        wh: list = [None] * self._n_work
        outl = np.zeros((self.n_out, n))
        outh = np.zeros((self.n_out, n))
        cut = np.zeros(n, dtype=bool)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for kind, fn, a, b, o in self._program:
                if kind == _K_BINARY:
                    wl[o], wh[o] = fn(wl[a], wh[a], wl[b], wh[b])
                elif kind == _K_UNARY:
                    wl[o], wh[o] = fn(wl[a], wh[a])
                elif kind == _K_INPUT:
                    wl[o], wh[o] = inl[a], inh[a]
                elif kind == _K_CONST:
                    wl[o] = wh[o] = np.full(n, fn)
                elif kind == _K_OUTPUT:
                    outl[o], outh[o] = wl[a], wh[a]
                elif kind == _K_ATAN2:
                    cut |= _atan2_cut(wl[a], wh[a], wl[b], wh[b])
                    wl[o], wh[o] = fn(wl[a], wh[a], wl[b], wh[b])
                else:
                    wl[o], wh[o] = wl[a], wh[a]
        return outl.T, outh.T, cut

    def _check(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.atleast_2d(np.asarray(lo, dtype=float))
        hi = np.atleast_2d(np.asarray(hi, dtype=float))
        if lo.shape != hi.shape or lo.ndim != 2 or lo.shape[1] != self.n_in:
            raise IntervalError(
                f"boxes of shape (n_boxes, {self.n_in}) expected for {self.f.name()}, "
                f"got {lo.shape} and {hi.shape}"
            )
        if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            raise IntervalError("boxes must satisfy lo <= hi with no NaN")
        return lo, hi

    def enclose(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Natural interval enclosure on each box.

        Args:
            lo, hi: arrays of shape (n_boxes, n_in), lower and upper ends of the boxes
                (units of the inputs of ``f``).

        Returns:
            (lo_out, hi_out) of shape (n_boxes, n_out); ``[nan, nan]`` marks an output that
            has no value on the box (an operation wholly outside its domain).
        """
        outl, outh, _ = self._run(lo, hi)
        return outl, outh

    # ------------------------------------------------------------------------- centred
    @property
    def jacobian(self) -> IntervalFunction:
        """Interval function of the Jacobian d(outputs)/d(inputs), shape (n_out, n_in)."""
        if self._jac is None:
            syms = self.f.sx_in()
            outs = self.f.call(syms)
            x = casadi.vertcat(*[s.nz[:] for s in syms])
            y = casadi.vertcat(*[o.nz[:] for o in outs])
            jac = casadi.densify(casadi.jacobian(y, x))
            jf = casadi.Function(self.f.name() + "_jac", syms, [jac], {"cse": True})
            self._jac = IntervalFunction(jf)
        return self._jac

    def enclose_centered(self, lo: np.ndarray, hi: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Mean-value enclosure ``f(c) + J(X)(X - c)``, c the box centre, intersected with
        the natural enclosure.  Same arguments and result as :meth:`enclose`."""
        lo_out, hi_out, _ = self.enclose_centered_smear(lo, hi)
        return lo_out, hi_out

    #: Most Jacobian entries (boxes x outputs x inputs) in one block of the centred form.
    #: Larger batches run block by block (bitwise the same result: every box is its own
    #: computation), so that the form's temporaries stay a few MB: arrays of hundreds of
    #: MB are mapped afresh by the C library on every call and their pages zeroed by the
    #: kernel (measured: about a third of the Delta's domain certificate).
    _CENTRED_BLOCK = 1 << 20

    def enclose_centered_smear(self, lo: np.ndarray, hi: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`enclose_centered` plus the smear of each input on each box,
        ``max_i max|J_ij(X)| * width_j`` (shape (n_boxes, n_in); the widths when the
        centred form is not used), a good choice of coordinate to bisect."""
        lo, hi = self._check(lo, hi)
        rows = max(1, self._CENTRED_BLOCK // max(1, self.n_out * self.n_in))
        if lo.shape[0] <= rows:
            return self._centered_block(lo, hi)
        parts = [self._centered_block(lo[k:k + rows], hi[k:k + rows])
                 for k in range(0, lo.shape[0], rows)]
        return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
                np.concatenate([p[2] for p in parts]))

    def _centered_block(self, lo: np.ndarray, hi: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`enclose_centered_smear` on one block of boxes."""
        nl, nh, cut = self._run(lo, hi)
        if self.discontinuous:
            lo, hi = self._check(lo, hi)
            return nl, nh, hi - lo
        lo, hi = self._check(lo, hi)
        c = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
        fl, fh, _ = self._run(c, c)
        jl, jh, _ = self.jacobian._run(lo, hi)
        n = lo.shape[0]
        # the dense Jacobian's nonzeros are column-major: (n_in, n_out) per box
        jl = jl.reshape(n, self.n_in, self.n_out).transpose(0, 2, 1)
        jh = jh.reshape(n, self.n_in, self.n_out).transpose(0, 2, 1)
        with np.errstate(invalid="ignore", over="ignore"):
            dl = _dn(lo - c)[:, None, :]
            dh = _up(hi - c)[:, None, :]
            pl, ph = _mul(jl, jh, np.broadcast_to(dl, jl.shape), np.broadcast_to(dh, jh.shape))
            for j in range(self.n_in):
                fl, fh = _add(fl, fh, pl[:, :, j], ph[:, :, j])
        bad = cut | ~np.isfinite(lo).all(axis=1) | ~np.isfinite(hi).all(axis=1)
        lo_out = np.where(bad[:, None] | np.isnan(fl), nl, np.fmax(nl, fl))
        hi_out = np.where(bad[:, None] | np.isnan(fh), nh, np.fmin(nh, fh))
        smear = np.max(np.maximum(np.abs(jl), np.abs(jh)), axis=1) * (hi - lo)
        return lo_out, hi_out, np.where(np.isnan(smear), 0.0, smear)

    # ------------------------------------------------------------------------- matrices
    def enclose_dense(self, lo: np.ndarray, hi: np.ndarray, output: int = 0,
                      centered: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure of output ``output`` as dense matrices, shape (n_boxes, rows, cols).

        Structural zeros are exact zeros.  ``centered`` selects :meth:`enclose_centered`.
        """
        el, eh = (self.enclose_centered if centered else self.enclose)(lo, hi)
        return _densify(self.f.sparsity_out(output), el, eh,
                        int(self._out_off[output]), int(self._out_off[output + 1]))


def _densify(sp: casadi.Sparsity, el: np.ndarray, eh: np.ndarray, a: int, b: int):
    n = el.shape[0]
    rows, cols = sp.size1(), sp.size2()
    r = np.asarray(sp.row(), dtype=int)
    c = np.asarray(sp.get_col(), dtype=int)
    dl = np.zeros((n, rows, cols))
    dh = np.zeros((n, rows, cols))
    dl[:, r, c] = el[:, a:b]
    dh[:, r, c] = eh[:, a:b]
    return dl, dh


def enclose_matrix(f: casadi.Function | IntervalFunction, lo: np.ndarray, hi: np.ndarray,
                   output: int = 0, centered: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Dense interval enclosure (n_boxes, rows, cols) of a matrix output of ``f`` on boxes."""
    itv = f if isinstance(f, IntervalFunction) else IntervalFunction(f)
    return itv.enclose_dense(lo, hi, output=output, centered=centered)
