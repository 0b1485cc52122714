"""Calls from Python into generated C without copies: a CPython extension per Function.

:func:`robocert.dynamics.backend.compile_library` appends :func:`extension_source`
to the C that CasADi generates for a Function, so that the one shared library
it compiles is also a CPython extension module. The module has one function,
``make(convert)``, which returns the built-in function ``NAME(*args, out=None)``
(``METH_FASTCALL``; ``convert`` is bound as its ``self``):

* an argument that is already a float64 numpy array, aligned, in native byte
  order, contiguous (column-major for a matrix) and of an accepted shape is read
  in place; anything else goes through ``convert(index, value)`` (the Python
  function :meth:`CallSpec.convert`, which converts with ``numpy.asarray(value,
  dtype=float)`` and checks the shape), so both paths accept the same inputs and
  raise the same :class:`~robocert.errors.ModelError` messages;
* each output is a new numpy array (numpy C API), vectors as 1-D arrays and
  matrices C-ordered, like :meth:`robocert.dynamics.backend.FastFunction.__call__`;
  with ``out=`` (single-output Functions) the result is written into that array
  instead and it is returned: the zero-copy call.

Accepted shapes (:meth:`CallSpec.shape_ok`): an input of ``r x 1`` takes
``(r,)``, ``(r, 1)`` or ``(1, r)`` (and ``()`` when r = 1); an ``r x c`` input
takes ``(r, c)`` or the ``r c`` numbers in column-major order as ``(r c,)``.

Buffers and threads. The pointer arrays and the work vector of the generated
function are static (allocated once when the module is imported), so a call
allocates nothing but its outputs. The GIL is held for the whole call, which
serialises the threads of one interpreter; every step that may run Python code
(converting an argument, allocating an output) is done before the static
buffers are filled, and nothing between filling them and the end of the
evaluation can run Python code, so a call re-entered from a converter or a
finaliser cannot see them half written. The module uses single-phase
initialisation and does not declare itself free of the GIL, so a free-threaded
interpreter re-enables the GIL when it imports it, and sub-interpreters with
their own GIL refuse it. Separate processes (the sweeps) have separate copies.

Without ``Python.h`` or numpy's C headers (:func:`python_headers` is None) the
library is built without this part and calls go through the Python path of
:class:`~robocert.dynamics.backend.FastFunction` (same results and messages,
slower).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import sysconfig
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, NoReturn

import casadi as ca
import numpy as np

from robocert.errors import ModelError

__all__ = ["CallSpec", "extension_source", "extension_flags", "load_extension",
           "python_headers", "PREAMBLE"]

_LOADED: dict[str, ModuleType] = {}
_LOAD_LOCK = threading.Lock()

#: Included before the CasADi-generated code (Python.h must come first).
PREAMBLE = ("#define PY_SSIZE_T_CLEAN\n#include <Python.h>\n"
            "#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION\n"
            "#include <numpy/arrayobject.h>\n")


def python_headers() -> list[str] | None:
    """Include folders holding ``Python.h`` and ``numpy/arrayobject.h``, or None."""
    folders = [sysconfig.get_paths()["include"], np.get_include()]
    for folder, header in zip(folders, ("Python.h", "numpy/arrayobject.h"), strict=True):
        if not (Path(folder) / header).is_file():
            return None
    return folders


def extension_flags(headers: list[str]) -> list[str]:
    """Compiler flags for the extension part (include folders; macOS link mode)."""
    flags = [f"-I{h}" for h in headers]
    if sys.platform == "darwin":
        flags += ["-undefined", "dynamic_lookup"]
    return flags


def abi_tag() -> str:
    """What a compiled extension depends on besides its source: Python and numpy builds."""
    return f"{sys.implementation.cache_tag} {sysconfig.get_config_var('EXT_SUFFIX')} " \
        f"numpy {np.__version__}"


def module_name(source: bytes) -> str:
    """The extension module's name: unique per source, a valid identifier."""
    return "robocert_call_" + hashlib.sha256(source).hexdigest()[:16]


def _shape_of(rows: int, cols: int) -> tuple[int, ...]:
    return (rows,) if cols == 1 else (rows, cols)


@dataclass(frozen=True)
class CallSpec:
    """Names and shapes of a Function's arguments, for conversions and messages.

    Attributes:
        label: what is called, for messages (e.g. ``"PUMA 560: g"``).
        names: input names.
        sizes: (rows, cols) of each input.
        outputs: (rows, cols) of each output.
    """

    label: str
    names: tuple[str, ...]
    sizes: tuple[tuple[int, int], ...]
    outputs: tuple[tuple[int, int], ...]

    @classmethod
    def of(cls, f: ca.Function, owner: str = "") -> CallSpec:
        """The spec of ``f``; ``owner`` (a model's name) prefixes the label."""
        label = f"{owner}: {f.name()}" if owner else f.name()
        return cls(label, tuple(f.name_in()),
                   tuple(f.sparsity_in(i).shape for i in range(f.n_in())),
                   tuple(f.sparsity_out(i).shape for i in range(f.n_out())))

    @staticmethod
    def shape_ok(shape: tuple[int, ...], rows: int, cols: int) -> bool:
        """Whether an array of ``shape`` is accepted for an input of ``rows`` x ``cols``."""
        if cols == 1:
            return shape in ((rows,), (rows, 1), (1, rows)) or (shape == () and rows == 1)
        return shape in ((rows, cols), (rows * cols,))

    def _expected(self, index: int) -> str:
        rows, cols = self.sizes[index]
        if cols == 1:
            return f"({rows},)" if rows > 1 else "a number or shape (1,)"
        return f"({rows}, {cols}) or {rows * cols} numbers in column-major order"

    def convert(self, index: int, value: Any) -> np.ndarray:
        """Argument ``index`` as a flat float64 array (column-major), or the error for it.

        Negative ``index`` reports a wrong call instead: -1 a wrong number of
        arguments (``value`` = the number given), -2 an unusable ``out`` array,
        -3 an unknown keyword (``value`` = the keyword).

        Raises:
            ModelError: the argument is not numbers or has another shape; ``out``
                is not a writeable float64 array of the output's shape.
            TypeError: wrong number of arguments, unknown keyword, ``out`` given
                for a Function with several outputs.
        """
        if index < 0:
            self._bad_call(index, value)
        name = self.names[index]
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{self.label}: argument '{name}' is not an array of numbers "
                             f"({exc})") from None
        rows, cols = self.sizes[index]
        if not self.shape_ok(arr.shape, rows, cols):
            raise ModelError(f"{self.label}: argument '{name}' has shape {arr.shape}, expected "
                             f"{self._expected(index)}")
        return np.ascontiguousarray(arr.ravel(order="F"))

    def check_out(self, out: Any) -> np.ndarray:
        """``out`` if it can receive the single output, else the error for it."""
        if len(self.outputs) != 1:
            self._bad_call(-2, out)
        shape = _shape_of(*self.outputs[0])
        if not (isinstance(out, np.ndarray) and out.dtype == np.float64 and out.shape == shape
                and out.flags.writeable and out.flags.aligned and out.dtype.isnative
                and (out.flags.c_contiguous or out.flags.f_contiguous)):
            self._bad_call(-2, out)
        return out

    def _bad_call(self, index: int, value: Any) -> NoReturn:
        if index == -1:
            raise TypeError(f"{self.label} takes {len(self.names)} arguments, got {value}")
        if index == -3:
            raise TypeError(f"{self.label} got an unexpected keyword argument {value!r}")
        if len(self.outputs) != 1:
            raise TypeError(f"{self.label}: out= needs a Function with one output "
                            f"(it has {len(self.outputs)})")
        shape = _shape_of(*self.outputs[0])
        got = (f"{type(value).__name__} of dtype {value.dtype}, shape {value.shape}"
               + ("" if value.flags.writeable else ", read-only")
               + ("" if value.flags.c_contiguous or value.flags.f_contiguous
                  else ", not contiguous")
               if isinstance(value, np.ndarray) else type(value).__name__)
        raise ModelError(f"{self.label}: out must be a writeable contiguous float64 array of "
                         f"shape {shape} (got {got})")


_WRAPPER = r"""
/* ---- CPython entry point (robocert.dynamics.fastcall) ---- */
static const Py_ssize_t rc_in_rows[RC_N_IN] = {@IN_ROWS@};
static const Py_ssize_t rc_in_cols[RC_N_IN] = {@IN_COLS@};
static const Py_ssize_t rc_out_rows[RC_N_OUT] = {@OUT_ROWS@};
static const Py_ssize_t rc_out_cols[RC_N_OUT] = {@OUT_COLS@};
static const Py_ssize_t rc_out_scratch[RC_N_OUT] = {@OUT_SCRATCH@}; /* offset, -1: direct */
static const casadi_real** rc_arg;
static casadi_real** rc_res;
static casadi_int* rc_iw;
static casadi_real* rc_w;
static casadi_real* rc_scratch;

static int rc_shape_ok(PyArrayObject* a, Py_ssize_t rows, Py_ssize_t cols) {
  int nd = PyArray_NDIM(a);
  const npy_intp* d = PyArray_DIMS(a);
  if (cols == 1)
    return (nd == 1 && d[0] == rows) || (nd == 2 && ((d[0] == rows && d[1] == 1) ||
           (d[0] == 1 && d[1] == rows))) || (nd == 0 && rows == 1);
  return (nd == 2 && d[0] == rows && d[1] == cols) || (nd == 1 && d[0] == rows * cols);
}

/* A float64 array readable in place: aligned, native, contiguous in column-major order. */
static int rc_in_place(PyObject* o, Py_ssize_t rows, Py_ssize_t cols) {
  PyArrayObject* a;
  if (!PyArray_CheckExact(o)) return 0;
  a = (PyArrayObject*)o;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISALIGNED(a) || !PyArray_ISNOTSWAPPED(a))
    return 0;
  if (!rc_shape_ok(a, rows, cols)) return 0;
  return PyArray_NDIM(a) == 2 ? PyArray_IS_F_CONTIGUOUS(a) : PyArray_IS_C_CONTIGUOUS(a);
}

static int rc_out_ok(PyObject* o, Py_ssize_t rows, Py_ssize_t cols) {
  PyArrayObject* a;
  if (!PyArray_Check(o)) return 0;
  a = (PyArrayObject*)o;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISALIGNED(a) || !PyArray_ISNOTSWAPPED(a) ||
      !PyArray_ISWRITEABLE(a)) return 0;
  if (cols == 1) return PyArray_NDIM(a) == 1 && PyArray_DIM(a, 0) == rows &&
                        PyArray_IS_C_CONTIGUOUS(a);
  return PyArray_NDIM(a) == 2 && PyArray_DIM(a, 0) == rows && PyArray_DIM(a, 1) == cols &&
         (PyArray_IS_C_CONTIGUOUS(a) || PyArray_IS_F_CONTIGUOUS(a));
}

static PyObject* rc_report(PyObject* convert, Py_ssize_t index, PyObject* value) {
  PyObject* r = PyObject_CallFunction(convert, "nO", index, value);
  if (r != NULL) {
    Py_DECREF(r);
    PyErr_SetString(PyExc_SystemError, "robocert: the converter accepted a rejected call");
  }
  return NULL;
}

static PyObject* rc_call(PyObject* convert, PyObject* const* args, Py_ssize_t nargsf,
                         PyObject* kwnames) {
  Py_ssize_t nargs = PyVectorcall_NARGS(nargsf), i, r, c;
  PyObject* held[RC_N_IN];      /* converted copies (owned), or NULL */
  PyObject* outs[RC_N_OUT];     /* owned */
  PyObject* out = NULL;         /* borrowed, from out= */
  const casadi_real* in_ptr[RC_N_IN];
  PyObject* result = NULL;
  int flag;
  if (nargs != RC_N_IN) {
    PyObject* k = PyLong_FromSsize_t(nargs);
    if (k != NULL) { rc_report(convert, -1, k); Py_DECREF(k); }
    return NULL;
  }
  if (kwnames != NULL) {
    for (i = 0; i < PyTuple_GET_SIZE(kwnames); ++i) {
      PyObject* key = PyTuple_GET_ITEM(kwnames, i);
      if (PyUnicode_CompareWithASCIIString(key, "out") != 0) return rc_report(convert, -3, key);
      out = args[nargs + i];
    }
    if (out == Py_None) out = NULL;
  }
  if (out != NULL && (RC_N_OUT != 1 || !rc_out_ok(out, rc_out_rows[0], rc_out_cols[0])))
    return rc_report(convert, -2, out);
  for (i = 0; i < RC_N_IN; ++i) held[i] = NULL;
  for (i = 0; i < RC_N_OUT; ++i) outs[i] = NULL;
  /* 1. Everything that may run Python code: conversions, then output allocation. */
  for (i = 0; i < RC_N_IN; ++i) {
    PyObject* a = args[i];
    if (!rc_in_place(a, rc_in_rows[i], rc_in_cols[i])) {
      held[i] = PyObject_CallFunction(convert, "nO", i, a);
      if (held[i] == NULL) goto done;
      if (!PyArray_CheckExact(held[i]) || PyArray_TYPE((PyArrayObject*)held[i]) != NPY_DOUBLE ||
          !PyArray_IS_C_CONTIGUOUS((PyArrayObject*)held[i]) ||
          PyArray_SIZE((PyArrayObject*)held[i]) != rc_in_rows[i] * rc_in_cols[i]) {
        PyErr_SetString(PyExc_SystemError, "robocert: the converter returned a bad array");
        goto done;
      }
      a = held[i];
    }
    in_ptr[i] = (const casadi_real*)PyArray_DATA((PyArrayObject*)a);
  }
  for (i = 0; i < RC_N_OUT; ++i) {
    if (out != NULL) { Py_INCREF(out); outs[i] = out; continue; }
    if (rc_out_cols[i] == 1) {
      npy_intp d[1] = {rc_out_rows[i]};
      outs[i] = PyArray_SimpleNew(1, d, NPY_DOUBLE);
    } else {
      npy_intp d[2] = {rc_out_rows[i], rc_out_cols[i]};
      outs[i] = PyArray_SimpleNew(2, d, NPY_DOUBLE);
    }
    if (outs[i] == NULL) goto done;
  }
  /* 2. No Python code from here to the end of the evaluation: the static buffers. */
  for (i = 0; i < RC_N_IN; ++i) rc_arg[i] = in_ptr[i];
  for (i = RC_N_IN; i < RC_SZ_ARG; ++i) rc_arg[i] = 0;
  for (i = 0; i < RC_N_OUT; ++i) {
    PyArrayObject* o = (PyArrayObject*)outs[i];
    int direct = rc_out_cols[i] == 1 ||
                 (PyArray_IS_F_CONTIGUOUS(o) && !PyArray_IS_C_CONTIGUOUS(o));
    rc_res[i] = direct ? (casadi_real*)PyArray_DATA(o) : rc_scratch + rc_out_scratch[i];
  }
  for (i = RC_N_OUT; i < RC_SZ_RES; ++i) rc_res[i] = 0;
  flag = NAME(rc_arg, rc_res, rc_iw, rc_w, 0);
  for (i = 0; i < RC_N_OUT; ++i) {  /* column-major scratch -> C-ordered output */
    casadi_real* dst = (casadi_real*)PyArray_DATA((PyArrayObject*)outs[i]);
    const casadi_real* src = rc_res[i];
    Py_ssize_t rows = rc_out_rows[i], cols = rc_out_cols[i];
    if (src == dst) continue;
    for (r = 0; r < rows; ++r)
      for (c = 0; c < cols; ++c) dst[r * cols + c] = src[r + c * rows];
  }
  if (flag) {
    PyErr_SetString(PyExc_RuntimeError, "robocert: evaluation of NAME failed");
    goto done;
  }
  if (RC_N_OUT == 1) {
    result = outs[0];
    outs[0] = NULL;
  } else {
    result = PyTuple_New(RC_N_OUT);
    if (result != NULL)
      for (i = 0; i < RC_N_OUT; ++i) { PyTuple_SET_ITEM(result, i, outs[i]); outs[i] = NULL; }
  }
done:
  for (i = 0; i < RC_N_OUT; ++i) Py_XDECREF(outs[i]);
  for (i = 0; i < RC_N_IN; ++i) Py_XDECREF(held[i]);
  return result;
}

static PyMethodDef rc_call_def = {"NAME", (PyCFunction)(void (*)(void))rc_call,
    METH_FASTCALL | METH_KEYWORDS, "NAME(*args, out=None): evaluate the generated C."};

static PyObject* rc_make(PyObject* module, PyObject* convert) {
  (void)module;
  return PyCFunction_NewEx(&rc_call_def, convert, NULL);
}

static PyMethodDef rc_methods[] = {
  {"make", rc_make, METH_O, "make(convert): the evaluator, with convert(index, value)."},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef rc_module = {PyModuleDef_HEAD_INIT, "MODULE", NULL, -1, rc_methods};

PyMODINIT_FUNC PyInit_MODULE(void) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  import_array();
  NAME_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (sz_arg > RC_SZ_ARG || sz_res > RC_SZ_RES) {
    PyErr_SetString(PyExc_ImportError, "robocert: NAME needs more arguments than generated");
    return NULL;
  }
  rc_arg = (const casadi_real**)PyMem_RawCalloc(RC_SZ_ARG, sizeof(casadi_real*));
  rc_res = (casadi_real**)PyMem_RawCalloc(RC_SZ_RES, sizeof(casadi_real*));
  rc_iw = (casadi_int*)PyMem_RawCalloc(sz_iw > 0 ? sz_iw : 1, sizeof(casadi_int));
  rc_w = (casadi_real*)PyMem_RawCalloc(sz_w > 0 ? sz_w : 1, sizeof(casadi_real));
  rc_scratch = (casadi_real*)PyMem_RawCalloc(RC_SCRATCH, sizeof(casadi_real));
  if (!rc_arg || !rc_res || !rc_iw || !rc_w || !rc_scratch) return PyErr_NoMemory();
  return PyModule_Create(&rc_module);
}
"""


def extension_source(f: ca.Function, module: str) -> str:
    """The C of the extension module ``module`` calling the generated ``f``.

    Appended to the CasADi-generated code of ``f`` (and :data:`PREAMBLE` put
    before it). ``f`` must have dense inputs and outputs.
    """
    ins = [f.sparsity_in(i).shape for i in range(f.n_in())]
    outs = [f.sparsity_out(i).shape for i in range(f.n_out())]
    offsets, scratch = [], 0
    for rows, cols in outs:
        offsets.append(scratch if cols > 1 else -1)
        scratch += rows * cols if cols > 1 else 0

    def joined(values: list[int]) -> str:
        return ", ".join(str(v) for v in values)

    head = (f"#define RC_N_IN {f.n_in()}\n#define RC_N_OUT {f.n_out()}\n"
            f"#define RC_SZ_ARG {max(f.sz_arg(), f.n_in(), 1)}\n"
            f"#define RC_SZ_RES {max(f.sz_res(), f.n_out(), 1)}\n"
            f"#define RC_SCRATCH {max(scratch, 1)}\n")
    body = (_WRAPPER.replace("@IN_ROWS@", joined([r for r, _ in ins]))
            .replace("@IN_COLS@", joined([c for _, c in ins]))
            .replace("@OUT_ROWS@", joined([r for r, _ in outs]))
            .replace("@OUT_COLS@", joined([c for _, c in outs]))
            .replace("@OUT_SCRATCH@", joined(offsets))
            .replace("MODULE", module).replace("NAME", f.name()))
    return head + body


def load_extension(path: Path, module: str) -> Callable[[Callable[..., Any]], Any]:
    """The ``make`` function of the extension ``module`` compiled into ``path``.

    Raises:
        ImportError: the file cannot be loaded as that module.
    """
    key = os.fspath(path)
    with _LOAD_LOCK:
        mod = _LOADED.get(key)
        if mod is None:
            loader = importlib.machinery.ExtensionFileLoader(module, key)
            spec = importlib.util.spec_from_file_location(module, key, loader=loader)
            if spec is None:
                raise ImportError(f"cannot load {path} as {module}")
            mod = importlib.util.module_from_spec(spec)
            loader.exec_module(mod)
            _LOADED[key] = mod
    return mod.make
