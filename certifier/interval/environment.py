"""The floating-point environment the enclosures rely on, checked at their first use.

The soundness argument of :mod:`robocert.certifier.interval.rounding` holds only if

* the rounding mode is round to nearest, ties to even (``np.nextafter`` of a correctly
  rounded result then encloses the exact one);
* subnormals are kept (no flush-to-zero of results, no denormals-are-zero of inputs);
* every NumPy elementary function the enclosures call errs by at most
  :data:`LIBM_ULPS` units in the last place.  NumPy may run its own SIMD code instead of the
  platform libm for these functions, chosen at run time from the CPU, so the code that runs
  is measured, not assumed: :func:`measure_libm_errors` evaluates each function on the hard
  cases of :mod:`robocert.certifier.interval.libm_cases` (contiguous, strided and
  one-element arrays, since NumPy may pick a different loop for each) and compares them
  with the stored exact references.

:func:`ensure_environment` runs the checks once per process (the first enclosure computed
calls it) and raises :class:`robocert.errors.IntervalError` when one fails, so that no
bound is reported proven in an environment that breaks the argument; a failure is cached
too and raised again on every later call.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import numpy as np

from robocert.errors import IntervalError

__all__ = ["LIBM_ULPS", "ensure_environment", "check_rounding", "measure_libm_errors"]

#: Largest error (ulp) of an elementary function the margin of
#: :func:`robocert.certifier.interval.rounding._lib_up` is built for (it is 64 times this).
LIBM_ULPS = 4.0

#: The NumPy elementary functions the enclosures call (looked up on ``numpy`` when measured).
FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "expm1", "log1p", "arctan", "arcsin",
             "arccos", "sinh", "cosh", "tanh", "arcsinh", "arccosh", "arctanh", "arctan2",
             "hypot", "power")

_MAX = float(np.finfo(float).max)
_state: dict[str, str | None] = {}


def _sum(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a + b


def _product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a * b


def check_rounding() -> list[str]:
    """Problems of the rounding and subnormal state of the FPU (empty when all is well).

    Every test runs on NumPy arrays at run time (no constant folding), in the same SIMD
    registers the enclosures use.
    """
    problems = []
    one = np.array([1.0, -1.0])
    step = np.array([1.5 * 2.0**-53, -1.5 * 2.0**-53])
    half = np.array([2.0**-53, -(2.0**-53)])
    near = np.array([1.0 + 2.0**-52, -1.0 - 2.0**-52])
    # 1 + 1.5 u rounds to 1 + 2u only to nearest (down/toward zero give 1), -1 - 1.5 u to
    # -1 - 2u only to nearest (up/toward zero give -1); 1 + u is a tie, even gives 1.
    if not (np.array_equal(_sum(one, step), near) and np.array_equal(_sum(one, half), one)):
        problems.append("the rounding mode is not round to nearest, ties to even")
    libm = ctypes.util.find_library("m")
    if libm is not None:
        try:
            mode = ctypes.CDLL(libm).fegetround()
        except (OSError, AttributeError):
            mode = None
        if mode not in (None, 0):  # FE_TONEAREST is 0 on x86-64 and aarch64
            problems.append(f"fegetround() = {mode}, not FE_TONEAREST")
    tiny = np.array([5e-324, 2.0**-1022])
    if not np.array_equal(_product(tiny, np.ones(2)), tiny):
        problems.append("subnormal inputs or results are lost (denormals-are-zero or "
                        "flush-to-zero)")
    if not _product(np.array([0.5]), np.array([2.0**-1022]))[0] == 2.0**-1023:
        problems.append("subnormal results are flushed to zero")
    return problems


def _parse_cases() -> dict[str, list[tuple[tuple[float, ...], float, float]]]:
    from robocert.certifier.interval.libm_cases import CASES

    out: dict[str, list[tuple[tuple[float, ...], float, float]]] = {}
    for line in CASES.splitlines():
        name, args, ref, res = line.split()
        out.setdefault(name, []).append(
            (tuple(float.fromhex(a) for a in args.split(",")), float.fromhex(ref), float(res)))
    return out


def _ulp_of_exact(ref: np.ndarray, res: np.ndarray) -> np.ndarray:
    """ulp of the binade of the exact value ``ref + res ulp`` (half the spacing above
    ``ref`` when ``ref`` is a power of two and the exact value lies below it)."""
    a = np.abs(ref)
    with np.errstate(over="ignore"):
        sp = np.spacing(a)
    mant = np.frexp(a)[0]
    below = (mant == 0.5) & (res * np.sign(ref) < 0) & (a > 2.0**-1022)
    return np.where(below, 0.5 * sp, sp)


def _errors(computed: np.ndarray, ref: np.ndarray, res: np.ndarray) -> np.ndarray:
    """|computed - exact| in ulp of the exact value (inf for a NaN or infinite result)."""
    with np.errstate(invalid="ignore", over="ignore"):
        ulp = _ulp_of_exact(ref, res)
        err = np.abs((computed - ref) / ulp - res)
    return np.where(np.isnan(err), np.inf, err)


def _layouts(fun, args: list[np.ndarray], *scalar) -> list[np.ndarray]:
    """fun on contiguous arrays, on strided views and element by element."""
    with np.errstate(all="ignore"):
        contiguous = fun(*[np.ascontiguousarray(a) for a in args], *scalar)
        strided = []
        for a in args:
            wide = np.zeros(2 * a.size)
            wide[::2] = a
            strided.append(wide[::2])
        single = np.array([fun(*[a[i:i + 1] for a in args], *scalar)[0]
                           for i in range(args[0].size)])
        return [contiguous, fun(*strided, *scalar), single]


def measure_libm_errors() -> dict[str, float]:
    """Largest error (ulp) of each function of :data:`FUNCTIONS` on its stored hard cases,
    over the three array layouts (``power`` with a scalar exponent, as the enclosures call
    it)."""
    worst: dict[str, float] = {}
    for name, cases in _parse_cases().items():
        fun = getattr(np, name)
        args = np.array([c[0] for c in cases])
        ref = np.array([c[1] for c in cases])
        res = np.array([c[2] for c in cases])
        if name == "power":
            err = 0.0
            for p in np.unique(args[:, 1]):
                sel = args[:, 1] == p
                e = float(p)
                scalar = int(e) if e.is_integer() and abs(e) < 2**31 else e
                for out in _layouts(fun, [args[sel, 0]], scalar):
                    err = max(err, float(np.max(_errors(out, ref[sel], res[sel]))))
        else:
            cols = [args[:, j].copy() for j in range(args.shape[1])]
            err = max(float(np.max(_errors(out, ref, res))) for out in _layouts(fun, cols))
        worst[name] = err
    return worst


def _check() -> str | None:
    problems = check_rounding()
    errors = measure_libm_errors()
    missing = sorted(set(FUNCTIONS) - set(errors))
    if missing:
        problems.append(f"no hard cases for {', '.join(missing)}")
    bad = {k: v for k, v in errors.items() if not v <= LIBM_ULPS}
    if bad:
        problems.append(
            "measured error above the assumed " + f"{LIBM_ULPS:g} ulp: "
            + ", ".join(f"np.{k} {v:.3g} ulp" for k, v in sorted(bad.items())))
    if not problems:
        return None
    return ("the floating-point environment breaks the interval enclosures' soundness "
            "argument, so nothing can be proven: " + "; ".join(problems))


def ensure_environment() -> None:
    """Run the environment checks once per process; raise on failure (every time).

    Raises:
        IntervalError: the rounding mode, subnormal handling or the accuracy of a NumPy
            elementary function is not what the enclosures assume.
    """
    if "result" not in _state:
        _state["result"] = _check()
    if _state["result"] is not None:
        raise IntervalError(_state["result"])


def reset() -> None:
    """Forget the cached result (the next enclosure runs the checks again)."""
    _state.clear()
