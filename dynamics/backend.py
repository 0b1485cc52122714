"""Numeric backend: fast evaluation of CasADi Functions from Python.

A plain ``casadi.Function`` call with numpy arguments spends tens of
microseconds converting its arguments. :class:`FastFunction` avoids that: it
binds preallocated numpy arrays to a ``casadi.FunctionBuffer`` once and only
copies the numbers in and out on each call. When a C compiler is available the
function is first turned into C (``Function.generate``), compiled into a shared
library cached on disk under a hash of the generated source, and loaded with
``casadi.external``; without a compiler the CasADi virtual machine evaluates
the same Function (same results, slower). The library is also a CPython
extension module (:mod:`robocert.dynamics.fastcall`, when ``Python.h`` and
numpy's headers are present): :attr:`FastFunction.call` then reads float64
arrays in place and allocates its outputs with the numpy C API, without the
copies into and out of the ``FunctionBuffer``.

Cached artefacts are checked before they are used (:func:`cached_artefact`):
each one has a JSON record beside it (``<artefact>.json``) holding the SHA-256
of its bytes, the hash of the source it was built from, the compiler command
and versions. A missing or damaged record, or bytes that do not match it, make
the artefact be rebuilt; it is built in a temporary folder next to it and moved
into place with ``os.replace`` (record last) while holding a lock file, so
concurrent processes never see a partial file. When rebuilding is impossible
(cache folder not writable, the cache path is a file, no working compiler) the
CasADi virtual machine is used and one warning line per reason is logged.

Environment:
    ROBOCERT_CACHE: cache directory for compiled code (default
        ``~/.cache/robocert``).
    ROBOCERT_NO_CC: set to ``1`` to disable compilation (pure CasADi fallback,
        no warning).
    CC: C compiler (default ``cc``).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import json
import logging
import os
import shutil
import subprocess
import sysconfig
import tempfile
import threading
import time
from collections.abc import Callable, Generator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

import robocert.dynamics.fastcall as fastcall

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock between processes
    fcntl = None  # type: ignore[assignment]

__all__ = ["FastFunction", "FastEvaluators", "compile_function", "compile_library",
           "compile_extension",
           "cache_dir", "compiler_available", "cached_artefact", "verify_artefact",
           "record_path", "ArtefactUnavailable", "warn_once"]

_LOCK = threading.Lock()
_LOG = logging.getLogger(__name__)
_WARNED: set[tuple[str, str]] = set()
_RECORD_FORMAT = 1
_VM = "evaluating with the CasADi virtual machine"
_BUFFER = "a casadi.FunctionBuffer (slower)"


def cache_dir() -> Path:
    """Directory holding compiled shared libraries."""
    root = os.environ.get("ROBOCERT_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "robocert"


def compiler_available() -> str | None:
    """Path of the C compiler to use, or None when compilation is off or impossible."""
    if os.environ.get("ROBOCERT_NO_CC", "") == "1":
        return None
    return shutil.which(os.environ.get("CC", "cc"))


def warn_once(reason: str, detail: str, message: str) -> None:
    """Log ``message`` as one warning line, once per process for ``(reason, detail)``."""
    with _LOCK:
        if (reason, detail) in _WARNED:
            return
        _WARNED.add((reason, detail))
    _LOG.warning("robocert: %s", " ".join(message.split()))


class ArtefactUnavailable(RuntimeError):
    """A cached artefact is neither valid nor buildable.

    ``reason`` is ``"cache"`` (the cache folder cannot be written) or
    ``"compile"`` (the build command failed); ``detail`` names the folder or
    the command.
    """

    def __init__(self, reason: str, detail: str, message: str) -> None:
        super().__init__(message)
        self.reason, self.detail = reason, detail


def record_path(artefact: Path) -> Path:
    """The JSON record kept beside ``artefact``."""
    return artefact.with_name(artefact.name + ".json")


def _sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


@functools.lru_cache(maxsize=8)
def _compiler_version(program: str) -> str:
    """First line of ``program --version`` ("" when it cannot be asked)."""
    try:
        proc = subprocess.run([program, "--version"], capture_output=True, text=True,
                              check=False, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    lines = (proc.stdout or proc.stderr).strip().splitlines()
    return lines[0] if lines else ""


def verify_artefact(artefact: Path, source_sha256: str) -> str | None:
    """Why ``artefact`` must not be used, or None when its record vouches for its bytes.

    The record must name the artefact, the expected source hash, and the size
    and SHA-256 of the bytes now on disk. Nothing is loaded or executed.
    """
    try:
        if not artefact.is_file():
            return "missing" if not artefact.exists() else "not a regular file"
        record = json.loads(record_path(artefact).read_text())
    except FileNotFoundError:
        return "no record"
    except (OSError, ValueError) as exc:
        return f"unreadable record ({exc})"
    if not isinstance(record, dict) or record.get("format") != _RECORD_FORMAT:
        return "record of an unknown format"
    if record.get("artefact") != artefact.name:
        return "record of another artefact"
    if record.get("source_sha256") != source_sha256:
        return "built from another source"
    try:
        size = artefact.stat().st_size
        if record.get("size") != size:
            return f"size {size} bytes, record says {record.get('size')}"
        if record.get("sha256") != _sha256_file(artefact):
            return "content digest differs from the record"
    except OSError as exc:
        return f"unreadable ({exc})"
    return None


@contextlib.contextmanager
def _locked(path: Path) -> Generator[None, None, None]:
    """Hold an exclusive lock on ``path`` (created if needed) between processes."""
    with path.open("a") as fh:
        if fcntl is not None:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def cached_artefact(artefact: Path, source_sha256: str,
                    build: Callable[[Path], list[str]]) -> Path:
    """``artefact`` verified against its record, built first when it is missing or invalid.

    Args:
        artefact: where the built file lives in the cache.
        source_sha256: hash of everything the build depends on (source text,
            compiler, flags); recorded and checked.
        build: ``build(folder)`` writes the sources into the (empty, temporary)
            ``folder`` and returns the command that, run inside ``folder``,
            produces ``folder / artefact.name``.

    Returns:
        ``artefact``, whose bytes match its record.

    Raises:
        ArtefactUnavailable: the cache folder cannot hold the build (reason
            ``"cache"``) or the build command failed (reason ``"compile"``).
    """
    why = verify_artefact(artefact, source_sha256)
    if why is None:
        return artefact
    if why != "missing":
        _LOG.info("rebuilding %s: %s", artefact, why)
    folder = artefact.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with _locked(artefact.with_name(artefact.name + ".lock")):
            # Another process may have finished the same build while we waited.
            if verify_artefact(artefact, source_sha256) is None:
                return artefact
            with tempfile.TemporaryDirectory(prefix=".build-", dir=folder) as tmp:
                _build_into(artefact, source_sha256, build, Path(tmp))
    except OSError as exc:
        raise ArtefactUnavailable(
            "cache", str(folder),
            f"compiled-code cache {folder} is not usable ({exc.strerror or exc})") from exc
    why = verify_artefact(artefact, source_sha256)
    if why is not None:
        raise ArtefactUnavailable("cache", str(folder),
                                  f"{artefact} does not match its record after building ({why})")
    return artefact


def _build_into(artefact: Path, source_sha256: str, build: Callable[[Path], list[str]],
                tmp: Path) -> None:
    """Build in ``tmp``, then move the artefact and then its record into place."""
    command = build(tmp)
    out = tmp / artefact.name
    try:
        proc = subprocess.run(command, cwd=tmp, capture_output=True, text=True, check=False)
        failure = ""
        if proc.returncode:
            failure = proc.stderr.strip()[-300:] or f"exit status {proc.returncode}"
    except OSError as exc:
        failure = str(exc)
    if failure or not out.is_file():
        raise ArtefactUnavailable("compile", command[0],
                                  f"building {artefact.name} failed ({failure or 'no output'})")
    record = {
        "format": _RECORD_FORMAT,
        "artefact": artefact.name,
        "source_sha256": source_sha256,
        "sha256": _sha256_file(out),
        "size": out.stat().st_size,
        "command": command,
        "compiler_version": _compiler_version(command[0]),
        "casadi_version": ca.__version__,
        "built": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (tmp / "record.json").write_text(json.dumps(record, indent=1) + "\n")
    os.replace(out, artefact)
    os.replace(tmp / "record.json", record_path(artefact))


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
    over many points used by :meth:`FastFunction.batch`. A cached library is
    loaded only after its bytes matched its record (:func:`cached_artefact`).

    Returns ``(function, library path)``; ``(f, None)`` when no compiler is
    available, the cache cannot hold a valid library or compilation fails
    (one warning line per reason), so callers always get a working Function
    with identical semantics.
    """
    function, lib, _ = compile_extension(f, flags, extension=False)
    return function, lib


def compile_extension(f: ca.Function, flags: tuple[str, ...] = ("-O2",), extension: bool = True
                      ) -> tuple[ca.Function, Path | None, str | None]:
    """Like :func:`compile_library`; the library is also a CPython extension module.

    With ``extension``, :func:`robocert.dynamics.fastcall.extension_source` is
    compiled into the same library (one compilation), and its module name is
    returned third. Without ``Python.h`` and numpy's headers, or when that
    build fails, the library is built without it (one warning line per reason)
    and the name is None.

    Returns ``(function, library path or None, module name or None)``.
    """
    cc = compiler_available()
    if cc is None:
        if os.environ.get("ROBOCERT_NO_CC", "") != "1":
            program = os.environ.get("CC", "cc")
            warn_once("no-compiler", program, f"no C compiler '{program}' found; {_VM}")
        return f, None, None
    with tempfile.TemporaryDirectory() as tmp:
        cname = f"{f.name()}.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        gen.add(f)
        gen.generate(str(Path(tmp)) + os.sep)
        source = (Path(tmp) / cname).read_bytes() + _BATCH_C.replace("NAME", f.name()).encode()
    headers = fastcall.python_headers() if extension else None
    if extension and headers is None:
        include = sysconfig.get_paths()["include"]
        warn_once("no-python-headers", include,
                  f"Python.h or numpy/arrayobject.h not found ({include}, {np.get_include()}); "
                  f"calls from Python copy their arguments through {_BUFFER}")
    ext_failure = None
    if headers is not None:
        module = fastcall.module_name(source + fastcall.abi_tag().encode())
        ext_source = (fastcall.PREAMBLE.encode() + source
                      + fastcall.extension_source(f, module).encode())
        ext_flags = (*flags, *fastcall.extension_flags(headers))
        try:
            lib = _cached_library(f, cname, ext_source, ext_flags, cc, fastcall.abi_tag())
        except ArtefactUnavailable as exc:
            if exc.reason != "compile":  # the cache cannot hold any library
                warn_once(exc.reason, exc.detail, f"{exc}; {_VM}")
                return f, None, None
            ext_failure = exc
        else:
            loaded = _load_checked(f, lib)
            return (loaded, lib, module) if loaded is not None else (f, None, None)
    try:
        lib = _cached_library(f, cname, source, flags, cc, "")
    except ArtefactUnavailable as exc:
        warn_once(exc.reason, exc.detail, f"{exc}; {_VM}")
        return f, None, None
    if ext_failure is not None:  # only the extension part failed: say so once
        warn_once("extension", ext_failure.detail, f"{ext_failure}; calls from Python copy "
                  f"their arguments through {_BUFFER}")
    loaded = _load_checked(f, lib)
    return (loaded, lib, None) if loaded is not None else (f, None, None)


def _cached_library(f: ca.Function, cname: str, source: bytes, flags: tuple[str, ...], cc: str,
                    tag: str) -> Path:
    """The shared library compiled from ``source`` (cached; see :func:`cached_artefact`).

    ``tag`` names what else the build depends on (for an extension: the Python
    and numpy builds); it enters the content hash.
    """
    source_sha256 = hashlib.sha256(source + " ".join(flags).encode() + cc.encode()
                                   + tag.encode()).hexdigest()
    lib_name = f"{f.name()}_{source_sha256[:20]}.so"

    def build(folder: Path) -> list[str]:
        (folder / cname).write_bytes(source)
        return [cc, *flags, "-fPIC", "-shared", cname, "-o", lib_name, "-lm"]

    with _LOCK:
        return cached_artefact(cache_dir() / lib_name, source_sha256, build)


def _load_checked(f: ca.Function, lib: Path) -> ca.Function | None:
    """``lib`` loaded with ``casadi.external``, or None (one warning) when it does not fit."""
    try:
        loaded = ca.external(f.name(), str(lib))
    except RuntimeError as exc:
        warn_once("load", str(lib.parent), f"cannot load {lib} ({str(exc).strip()[:200]}); {_VM}")
        return None
    if not _same_signature(loaded, f):
        warn_once("load", str(lib.parent), f"{lib} does not match {f.name()}; {_VM}")
        return None
    return loaded


def _same_signature(a: ca.Function, b: ca.Function) -> bool:
    """Same inputs and outputs (count and sparsity) in both Functions."""
    if (a.n_in(), a.n_out()) != (b.n_in(), b.n_out()):
        return False
    return all(a.sparsity_in(i) == b.sparsity_in(i) for i in range(a.n_in())) and \
        all(a.sparsity_out(i) == b.sparsity_out(i) for i in range(a.n_out()))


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
    like the Function's outputs (vectors as 1-D arrays, matrices C-ordered), a
    single array when there is one output and a tuple otherwise;
    ``ff(x1, x2, out=y)`` writes the single output into ``y`` instead (the
    zero-copy call). :attr:`call` is the same callable without the Python
    frame of ``__call__``: when the library is also a CPython extension
    (:mod:`robocert.dynamics.fastcall`) it is the extension's built-in
    function, which reads float64 arrays in place; otherwise it copies the
    arguments into buffers bound to a ``casadi.FunctionBuffer``. Both paths
    accept the same arguments and raise the same errors
    (:meth:`robocert.dynamics.fastcall.CallSpec.convert`). ``batch`` evaluates
    many points at once (leading axis = points).

    Args:
        f: the symbolic Function (dense inputs and outputs).
        compiled: try to compile to C first (see :func:`compile_extension`).
        flags: C compiler flags.
        owner: name of the model the Function belongs to, for messages.
    """

    def __init__(self, f: ca.Function, compiled: bool = True,
                 flags: tuple[str, ...] = ("-O2",), owner: str = "") -> None:
        self.symbolic = f
        f = _densified(f)
        self.function, lib, module = compile_extension(f, flags) if compiled else (f, None, None)
        self.is_compiled = lib is not None
        self.spec = fastcall.CallSpec.of(f, owner)
        self._batch_c = None
        if lib is not None:
            try:
                self._batch_c = getattr(ctypes.CDLL(str(lib)), f"{f.name()}_robocert_batch")
                self._batch_c.restype = ctypes.c_int
            except (OSError, AttributeError):
                self._batch_c = None   # batch() then goes through Function.map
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
        self._single = len(self._out) == 1
        self._maps: dict[int, ca.Function] = {}
        #: The evaluator ``call(*args, out=None)`` (see the class docstring).
        self.call: Callable[..., Any] = self._call_buffered
        self.is_extension = False
        if module is not None and lib is not None:
            try:
                self.call = fastcall.load_extension(lib, module)(self.spec.convert)
                self.is_extension = True
            except ImportError as exc:
                warn_once("extension-load", str(lib.parent),
                          f"cannot import {lib} as an extension ({exc}); calls from Python "
                          f"copy their arguments through {_BUFFER}")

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

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.call(*args, **kwargs)

    def _call_buffered(self, *args: Any, **kwargs: Any) -> Any:
        """:attr:`call` without the extension: copy in, evaluate the buffer, copy out."""
        spec, ins = self.spec, self._in
        if len(args) != len(ins):
            spec.convert(-1, len(args))
        for key in kwargs:
            if key != "out":
                spec.convert(-3, key)
        out = kwargs.get("out")
        if out is not None:
            spec.check_out(out)
        for i, src in enumerate(args):
            ins[i][:] = spec.convert(i, src)
        self._eval()
        if out is not None:
            out[...] = self._out_views[0]
            return out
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

    The model sets ``self.sym`` (named Functions) and ``self._compiled``; a model
    whose numeric evaluator of ``name`` should use another (equal) Function than
    ``sym.<name>`` overrides :meth:`numeric_function`.
    """

    sym: Any
    _compiled: bool

    def numeric_function(self, name: str) -> ca.Function:
        """The Function that :meth:`fast` compiles for ``name`` (``sym.<name>`` here)."""
        return getattr(self.sym, name)

    def fast(self, name: str, build: Callable[[], ca.Function] | None = None) -> FastFunction:
        """The compiled low-overhead evaluator of ``self.sym.<name>`` (built on first use).

        With ``build``, the Function is ``build()`` instead (called once; the
        evaluator is cached under ``name`` like the others).
        """
        try:
            return self.__dict__["_fast_cache"][name]  # type: ignore[no-any-return]
        except KeyError:
            pass
        cache: dict[str, FastFunction] = self.__dict__.setdefault("_fast_cache", {})
        f = build() if build is not None else self.numeric_function(name)
        ff = cache[name] = FastFunction(f, compiled=self._compiled,
                                        owner=str(getattr(self, "name", "")))
        return ff
