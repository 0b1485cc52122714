"""Numeric backend: fast evaluation of CasADi Functions from Python.

A plain ``casadi.Function`` call with numpy arguments spends tens of
microseconds converting its arguments. :class:`FastFunction` avoids that: it
binds preallocated numpy arrays to a ``casadi.FunctionBuffer`` once and only
copies the numbers in and out on each call. When a C compiler is available the
function is first turned into C (``Function.generate``), compiled into a shared
library cached on disk under a hash of the generated source, and loaded with
``casadi.external``; without a compiler the CasADi virtual machine evaluates
the same Function (same results, slower).

Environment:
    ROBOCERT_CACHE: cache directory for compiled code (default
        ``~/.cache/robocert``).
    ROBOCERT_NO_CC: set to ``1`` to disable compilation (pure CasADi fallback).
    CC: C compiler (default ``cc``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["FastFunction", "FastEvaluators", "compile_function", "compile_library",
           "cache_dir", "compiler_available"]

_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Directory holding compiled shared libraries."""
    root = os.environ.get("ROBOCERT_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "robocert"


def compiler_available() -> str | None:
    """Path of the C compiler to use, or None when compilation is off or impossible."""
    if os.environ.get("ROBOCERT_NO_CC", "") == "1":
        return None
    return shutil.which(os.environ.get("CC", "cc"))


_BATCH_C = r"""
#include <stdlib.h>
/* Evaluate NAME at n points; point k reads in_base[i] + k * in_nnz[i], writes likewise. */
CASADI_SYMBOL_EXPORT int NAME_robocert_batch(long long n, const casadi_real** in_base,
    const long long* in_nnz, int n_in, casadi_real** out_base, const long long* out_nnz,
    int n_out) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long k;
  int i, flag = 0;
  NAME_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg > 0 ? sz_arg : 1));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res > 0 ? sz_res : 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
  if (!arg || !res || !iw || !w) flag = 2;
  for (k = 0; k < n && !flag; ++k) {
    for (i = 0; i < n_in; ++i) arg[i] = in_base[i] + k * in_nnz[i];
    for (i = n_in; i < sz_arg; ++i) arg[i] = 0;
    for (i = 0; i < n_out; ++i) res[i] = out_base[i] + k * out_nnz[i];
    for (i = n_out; i < sz_res; ++i) res[i] = 0;
    if (NAME(arg, res, iw, w, 0)) flag = 1;
  }
  free(arg); free(res); free(iw); free(w);
  return flag;
}
"""


def compile_function(f: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """Generate C for ``f``, compile it (cached by content hash) and load it.

    Returns ``f`` itself when no compiler is available or compilation fails,
    so callers always get a working Function with identical semantics.
    """
    return compile_library(f, flags)[0]


def compile_library(f: ca.Function, flags: tuple[str, ...] = ("-O2",)
                    ) -> tuple[ca.Function, Path | None]:
    """Like :func:`compile_function`, also returning the shared library's path.

    The shared library also exports ``<name>_robocert_batch``, a plain C loop
    over many points used by :meth:`FastFunction.batch`.

    Returns ``(function, library path)``; ``(f, None)`` when no compiler is
    available or compilation fails, so callers always get a working Function
    with identical semantics.
    """
    cc = compiler_available()
    if cc is None:
        return f, None
    with tempfile.TemporaryDirectory() as tmp:
        cname = f"{f.name()}.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        gen.add(f)
        gen.generate(str(Path(tmp)) + os.sep)
        source = (Path(tmp) / cname).read_bytes() + _BATCH_C.replace("NAME", f.name()).encode()
    digest = hashlib.sha256(source + " ".join(flags).encode() + cc.encode()).hexdigest()[:20]
    out_dir = cache_dir()
    lib = out_dir / f"{f.name()}_{digest}.so"
    with _LOCK:
        if not lib.exists():
            out_dir.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=out_dir) as build:
                src = Path(build) / cname
                src.write_bytes(source)
                tmp_lib = Path(build) / lib.name
                proc = subprocess.run(
                    [cc, *flags, "-fPIC", "-shared", str(src), "-o", str(tmp_lib), "-lm"],
                    capture_output=True, text=True, check=False,
                )
                if proc.returncode != 0:
                    return f, None
                os.replace(tmp_lib, lib)  # atomic: no half-written library is ever loaded
    return ca.external(f.name(), str(lib)), lib


def _densified(f: ca.Function) -> ca.Function:
    """``f`` with dense inputs and outputs (structural zeros written as zeros)."""
    if all(f.sparsity_in(i).is_dense() for i in range(f.n_in())) and \
            all(f.sparsity_out(i).is_dense() for i in range(f.n_out())):
        return f
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i).shape) for i in range(f.n_in())]
    outs = f.call(args)
    return ca.Function(f.name(), args, [ca.densify(o) for o in outs],
                       f.name_in(), f.name_out(), {"cse": True})


class FastFunction:
    """Low-overhead numeric evaluation of a dense CasADi Function.

    Call it like the Function: ``y = ff(x1, x2)`` returns numpy arrays shaped
    like the Function's outputs (vectors as 1-D arrays), a single array when
    there is one output and a tuple otherwise. ``batch`` evaluates many points
    at once through ``Function.map`` (leading axis = points).

    Args:
        f: the symbolic Function (dense inputs and outputs).
        compiled: try to compile to C first (see :func:`compile_function`).
        flags: C compiler flags.
    """

    def __init__(self, f: ca.Function, compiled: bool = True,
                 flags: tuple[str, ...] = ("-O2",)) -> None:
        self.symbolic = f
        f = _densified(f)
        self.function, lib = compile_library(f, flags) if compiled else (f, None)
        self.is_compiled = lib is not None
        self._batch_c = None
        if lib is not None:
            self._batch_c = getattr(ctypes.CDLL(str(lib)), f"{f.name()}_robocert_batch")
            self._batch_c.restype = ctypes.c_int
        self._buf, self._eval = self.function.buffer()
        #: Evaluate on the bound buffers (the zero-copy path for real-time loops):
        #: write into :attr:`inputs`, call ``evaluate()``, read :attr:`outputs`. Keep the
        #: FastFunction alive while calling it: it owns the buffer.
        self.evaluate = self._eval
        self._in_shapes = [self._shape(f.sparsity_in(i).shape) for i in range(f.n_in())]
        self._out_shapes = [self._shape(f.sparsity_out(i).shape) for i in range(f.n_out())]
        # Flat, contiguous buffers (column-major order of each dense matrix).
        self._in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, arr in enumerate(self._in):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self._out):
            self._buf.set_res(i, memoryview(arr))
        self._out_views = [o.reshape(sh, order="F") for o, sh in zip(self._out, self._out_shapes,
                                                                       strict=True)]
        self._in_matrix = [len(sh) == 2 for sh in self._in_shapes]
        self._single = len(self._out) == 1
        self._maps: dict[int, ca.Function] = {}

    @staticmethod
    def _shape(shape: tuple[int, int]) -> tuple[int, ...]:
        rows, cols = shape
        return (rows,) if cols == 1 else (rows, cols)

    @property
    def name(self) -> str:
        return self.symbolic.name()

    @property
    def inputs(self) -> list[np.ndarray]:
        """The bound input buffers (flat, column-major): write into them, then :meth:`evaluate`."""
        return self._in

    @property
    def outputs(self) -> list[np.ndarray]:
        """Views of the bound output buffers, shaped like the outputs (overwritten per call)."""
        return self._out_views

    def __call__(self, *args: Any) -> Any:
        ins = self._in
        if len(args) != len(ins):
            raise TypeError(f"{self.name} takes {len(ins)} arguments, got {len(args)}")
        for i, src in enumerate(args):
            if self._in_matrix[i]:
                ins[i][:] = np.asarray(src, dtype=float).ravel(order="F")
            else:
                ins[i][:] = src
        self._eval()
        if self._single:
            return self._out_views[0].copy()
        return tuple(v.copy() for v in self._out_views)

    def batch(self, *args: Any, threads: int = 1) -> Any:
        """Evaluate at N points: each argument has shape (N, *input_shape).

        Returns arrays of shape (N, *output_shape). Compiled functions run a C
        loop (split over ``threads`` threads; ctypes releases the GIL);
        otherwise ``Function.map`` evaluates the points.
        """
        npts = int(np.shape(args[0])[0])
        if self._batch_c is None:
            return self._batch_map(args, npts)
        # One row of nonzeros per point (column-major within a matrix argument).
        ins = [np.ascontiguousarray(np.reshape(a, (npts, *s)).transpose(0, 2, 1) if len(s) == 2
                                    else np.reshape(a, (npts, -1)), dtype=float).reshape(npts, -1)
               for a, s in zip(args, self._in_shapes, strict=True)]
        outs = [np.empty((npts, o.size)) for o in self._out]
        in_nnz = (ctypes.c_longlong * len(ins))(*[a.shape[1] for a in ins])
        out_nnz = (ctypes.c_longlong * len(outs))(*[o.shape[1] for o in outs])

        def run(lo: int, hi: int) -> int:
            in_ptr = (ctypes.c_void_p * len(ins))(
                *[a.ctypes.data + lo * a.shape[1] * 8 for a in ins])
            out_ptr = (ctypes.c_void_p * len(outs))(
                *[o.ctypes.data + lo * o.shape[1] * 8 for o in outs])
            return self._batch_c(ctypes.c_longlong(hi - lo), in_ptr, in_nnz, len(ins), out_ptr,
                                 out_nnz, len(outs))

        if threads > 1 and npts >= 2048:
            bounds = [int(b) for b in np.linspace(0, npts, threads + 1)]
            with ThreadPoolExecutor(threads) as pool:
                flags = list(pool.map(run, bounds[:-1], bounds[1:]))
        else:
            flags = [run(0, npts)]
        if any(flags):
            raise RuntimeError(f"evaluation of {self.name} failed in batch mode")
        res = [o.reshape(npts, s[1], s[0]).transpose(0, 2, 1) if len(s) == 2 else o
               for o, s in zip(outs, self._out_shapes, strict=True)]
        return res[0] if len(res) == 1 else tuple(res)

    def _batch_map(self, args: Any, npts: int) -> Any:
        fmap = self._maps.get(npts)
        if fmap is None:
            fmap = self.function.map(npts, "serial")
            self._maps = {npts: fmap}
        packed = []
        for a, shape in zip(args, self._in_shapes, strict=True):
            rows, cols = shape[0], (shape[1] if len(shape) == 2 else 1)
            # map stacks the points side by side: [A_1 A_2 ... A_N], shape (rows, N * cols).
            packed.append(np.asarray(a, dtype=float).reshape(npts, rows, cols)
                          .transpose(1, 0, 2).reshape(rows, npts * cols))
        res = fmap(*packed)
        res = [res] if self.function.n_out() == 1 else list(res)
        outs = []
        for r, shape in zip(res, self._out_shapes, strict=True):
            rows, cols = shape[0], (shape[1] if len(shape) == 2 else 1)
            arr = np.asarray(r).reshape(rows, npts, cols).transpose(1, 0, 2)
            outs.append(arr.reshape((npts, *shape)))
        return outs[0] if len(outs) == 1 else tuple(outs)


class FastEvaluators:
    """Mixin for models: ``fast(name)`` is a cached :class:`FastFunction` of ``sym.<name>``.

    The model sets ``self.sym`` (named Functions) and ``self._compiled``.
    """

    sym: Any
    _compiled: bool

    def fast(self, name: str, build: Callable[[], ca.Function] | None = None) -> FastFunction:
        """The compiled low-overhead evaluator of ``self.sym.<name>`` (built on first use).

        With ``build``, the Function is ``build()`` instead (called once; the
        evaluator is cached under ``name`` like the others).
        """
        cache: dict[str, FastFunction] = self.__dict__.setdefault("_fast_cache", {})
        ff = cache.get(name)
        if ff is None:
            f = build() if build is not None else getattr(self.sym, name)
            ff = cache[name] = FastFunction(f, compiled=self._compiled)
        return ff
