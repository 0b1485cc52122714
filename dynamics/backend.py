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

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["FastFunction", "compile_function", "cache_dir", "compiler_available"]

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


def compile_function(f: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """Generate C for ``f``, compile it (cached by content hash) and load it.

    Returns ``f`` itself when no compiler is available or compilation fails, so
    callers always get a working Function with identical semantics.
    """
    cc = compiler_available()
    if cc is None:
        return f
    with tempfile.TemporaryDirectory() as tmp:
        cname = f"{f.name()}.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        gen.add(f)
        src_path = Path(tmp) / cname
        gen.generate(str(Path(tmp)) + os.sep)
        source = src_path.read_bytes()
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
                    return f
                os.replace(tmp_lib, lib)  # atomic: no half-written library is ever loaded
    return ca.external(f.name(), str(lib))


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
    """

    def __init__(self, f: ca.Function, compiled: bool = True) -> None:
        self.symbolic = f
        f = _densified(f)
        self.function = compile_function(f) if compiled else f
        self.is_compiled = self.function is not f
        self._buf, self._eval = self.function.buffer()
        self._in_shapes = [self._shape(f.sparsity_in(i).shape) for i in range(f.n_in())]
        self._out_shapes = [self._shape(f.sparsity_out(i).shape) for i in range(f.n_out())]
        # Flat, contiguous buffers (column-major order of each dense matrix).
        self._in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, arr in enumerate(self._in):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self._out):
            self._buf.set_res(i, memoryview(arr))
        self._maps: dict[int, ca.Function] = {}

    @staticmethod
    def _shape(shape: tuple[int, int]) -> tuple[int, ...]:
        rows, cols = shape
        return (rows,) if cols == 1 else (rows, cols)

    @property
    def name(self) -> str:
        return self.symbolic.name()

    def __call__(self, *args: Any) -> Any:
        for dst, src, shape in zip(self._in, args, self._in_shapes, strict=True):
            dst[:] = np.reshape(src, shape).ravel(order="F") if len(shape) == 2 else src
        self._eval()
        outs = [o.reshape(s, order="F").copy() if len(s) == 2 else o.copy()
                for o, s in zip(self._out, self._out_shapes, strict=True)]
        return outs[0] if len(outs) == 1 else tuple(outs)

    def batch(self, *args: Any, parallel: bool = True) -> Any:
        """Evaluate at N points: each argument has shape (N, *input_shape).

        Returns arrays of shape (N, *output_shape). Uses ``Function.map`` with
        two threads when ``parallel`` (the machine's two cores).
        """
        arrays = [np.asarray(a, dtype=float) for a in args]
        npts = arrays[0].shape[0]
        fmap = self._maps.get(npts)
        if fmap is None:
            fmap = (self.function.map(npts, "thread", 2) if parallel
                    else self.function.map(npts, "serial"))
            self._maps = {npts: fmap}
        packed = []
        for a, shape in zip(arrays, self._in_shapes, strict=True):
            rows, cols = shape[0], (shape[1] if len(shape) == 2 else 1)
            # map stacks the points side by side: [A_1 A_2 ... A_N], shape (rows, N * cols).
            packed.append(a.reshape(npts, rows, cols).transpose(1, 0, 2).reshape(rows, npts * cols))
        res = fmap(*packed)
        res = [res] if self.function.n_out() == 1 else list(res)
        outs = []
        for r, shape in zip(res, self._out_shapes, strict=True):
            rows, cols = shape[0], (shape[1] if len(shape) == 2 else 1)
            arr = np.asarray(r).reshape(rows, npts, cols).transpose(1, 0, 2)
            outs.append(arr.reshape((npts, *shape)))
        return outs[0] if len(outs) == 1 else tuple(outs)
