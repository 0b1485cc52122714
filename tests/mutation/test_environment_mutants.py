"""The floating-point environment check must refuse to prove anything when it is broken.

:mod:`robocert.certifier.interval.environment` runs at the first enclosure of a process.
These tests break the environment on purpose and assert that every entry point of the
proofs (an :class:`IntervalFunction` enclosure, the matrix bounds, the branch and bound)
then raises :class:`robocert.errors.IntervalError` with a message naming the cause:

* a NumPy elementary function less accurate than assumed (replaced by one that errs by
  ``2**-45`` relative, 128 ulp: still inside the enclosures' margin, but beyond the
  4 ulp the margin is built on, so the check must refuse it);
* a rounding mode other than round to nearest, set for real through ``fesetround``;
* flush-to-zero and denormals-are-zero, emulated on the check's products.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

import casadi as ca
import numpy as np
import pytest

import robocert.certifier.interval.environment as env
from robocert.certifier.globalopt import global_max
from robocert.certifier.interval import IntervalFunction, norm2_upper, sym_eig_bounds
from robocert.errors import IntervalError

_x = ca.SX.sym("x", 2)
_F = ca.Function("f", [_x], [ca.sin(_x[0]) * ca.exp(_x[1])])
_BOX = (np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]))


@pytest.fixture(autouse=True)
def _fresh_check():
    """Every test starts and ends with the check not yet run."""
    env.reset()
    yield
    env.reset()


def _refused(match: str) -> None:
    """Every entry point of the proofs raises IntervalError with ``match``."""
    with pytest.raises(IntervalError, match=match):
        IntervalFunction(_F).enclose(*_BOX)
    with pytest.raises(IntervalError, match=match):
        global_max(_F, (np.zeros(2), np.ones(2)), max_boxes=50, n_starts=1)
    with pytest.raises(IntervalError, match=match):
        norm2_upper(np.eye(2)[None], np.eye(2)[None])
    with pytest.raises(IntervalError, match=match):
        sym_eig_bounds(np.eye(2)[None], np.eye(2)[None])


def test_environment_of_this_machine_passes():
    assert env.check_rounding() == []
    errors = env.measure_libm_errors()
    assert set(errors) == set(env.FUNCTIONS)
    assert max(errors.values()) <= env.LIBM_ULPS
    env.ensure_environment()


def test_check_runs_at_first_enclosure_once(monkeypatch):
    calls = []
    real = env._check
    monkeypatch.setattr(env, "_check", lambda: calls.append(1) or real())
    g = IntervalFunction(_F)
    assert calls == []  # building the enclosure does not run it
    for _ in range(3):
        g.enclose(*_BOX)
    norm2_upper(np.eye(2)[None], np.eye(2)[None])
    assert calls == [1]


def _sloppy(fun):
    def f(*args, **kwargs):
        return fun(*args, **kwargs) * (1.0 + 2.0**-45)

    return f


@pytest.mark.parametrize("name", ["sin", "tan", "exp", "expm1", "arctan2", "power", "tanh"])
def test_inaccurate_numpy_function_refuses_proving(monkeypatch, name):
    monkeypatch.setattr(np, name, _sloppy(getattr(np, name)))
    _refused(rf"np\.{name} .* ulp")


def test_measured_error_above_the_assumption_refuses_proving(monkeypatch):
    monkeypatch.setattr(env, "measure_libm_errors",
                        lambda: dict.fromkeys(env.FUNCTIONS, 0.5) | {"log1p": 4.5})
    _refused(r"np\.log1p 4\.5 ulp")


def test_failure_is_cached_and_raised_every_time(monkeypatch):
    monkeypatch.setattr(env, "check_rounding", lambda: ["the rounding mode is odd"])
    for _ in range(2):
        with pytest.raises(IntervalError, match="rounding mode is odd"):
            env.ensure_environment()
    monkeypatch.undo()  # the environment is fine again, but the failure stays cached
    with pytest.raises(IntervalError, match="rounding mode is odd"):
        env.ensure_environment()


_FE = {"upward": 0x800, "downward": 0x400, "toward zero": 0xC00}  # x86-64 <fenv.h>


@pytest.mark.skipif(platform.machine() != "x86_64" or ctypes.util.find_library("m") is None,
                    reason="fesetround constants of x86-64 glibc")
@pytest.mark.parametrize("mode", sorted(_FE))
def test_other_rounding_mode_refuses_proving(mode):
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    assert libm.fesetround(_FE[mode]) == 0
    try:
        problems = env.check_rounding()
        with pytest.raises(IntervalError, match="not round to nearest"):
            env.ensure_environment()
    finally:
        libm.fesetround(0)
    assert any("round to nearest" in p for p in problems)
    assert env.check_rounding() == []


def _flush(a, b):
    p = a * b
    return np.where(np.abs(p) < 2.0**-1022, 0.0 * p, p)


def _daz(a, b):
    return np.where(np.abs(a) < 2.0**-1022, 0.0, a) * b


@pytest.mark.parametrize(("mutant", "message"), [(_flush, "flushed to zero"),
                                                 (_daz, "denormals-are-zero")])
def test_subnormal_flushing_refuses_proving(monkeypatch, mutant, message):
    monkeypatch.setattr(env, "_product", mutant)
    _refused(message)
