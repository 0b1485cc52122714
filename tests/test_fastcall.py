"""The CPython extension path of FastFunction (robocert.dynamics.fastcall) and the CRBA form
of D: the same numbers as the FunctionBuffer path (bitwise: the same compiled code), as the
CasADi virtual machine and as Pinocchio; the same messages on bad input on both paths; the
fallback with one warning when Python.h or the extension build is unavailable; reuse of the
cached library; calls re-entered from a converter and from threads."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import flint
import numpy as np
import pytest

from robocert.dynamics import backend, fastcall, load_robot
from robocert.dynamics.backend import FastFunction, compiler_available
from robocert.dynamics.serial import SerialRobot
from robocert.errors import ModelError

pytestmark = pytest.mark.skipif(compiler_available() is None or fastcall.python_headers() is None,
                                reason="needs a C compiler and Python.h")

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"


def probe() -> ca.Function:
    """A vector and a non-square matrix input, a vector and a non-symmetric matrix output."""
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2, 3)
    return ca.Function("fc_probe", [x, y], [ca.vertcat(ca.sin(x[0]) * y[1, 2], x[1] * x[2]),
                                            y @ ca.diag(x) + ca.cos(y[0, 1])],
                       ["x", "y"], ["v", "m"])


def single() -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("fc_single", [x], [ca.vertcat(ca.horzcat(x[0], 2 * x[1], 3.0),
                                                     ca.horzcat(x[1] ** 2, -x[0], 1.0))],
                       ["x"], ["a"])


X = np.array([0.3, -1.2, 0.7])
Y = np.array([[1.5, -0.25, 0.5], [0.5, 2.0, -3.0]])


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh compile cache and a fresh set of already-issued warnings."""
    monkeypatch.setenv("ROBOCERT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(backend, "_WARNED", set())
    return tmp_path / "cache"


@pytest.fixture(scope="module")
def evaluators(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FastFunction]:
    """Compiled evaluators of :func:`probe` and :func:`single`, built once in their own cache."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROBOCERT_CACHE", str(tmp_path_factory.mktemp("fastcall") / "cache"))
        return {"probe": FastFunction(probe()), "single": FastFunction(single())}


@pytest.fixture(scope="module")
def ur5() -> SerialRobot:
    robot = load_robot(ROBOTS / "ur5.urdf")
    assert isinstance(robot, SerialRobot)
    return robot


def paths(ff: FastFunction) -> list[Callable[..., Any]]:
    """The extension call and the FunctionBuffer call of one evaluator."""
    assert ff.is_extension
    return [ff.call, ff._call_buffered]


def test_probe_matches_the_virtual_machine(evaluators: dict[str, FastFunction]) -> None:
    f, ff = probe(), evaluators["probe"]
    v_ref, m_ref = (np.array(r) for r in f(X, Y))
    for call in paths(ff):
        v, m = call(X, Y)
        assert v.shape == (2,) and m.shape == (2, 3) and m.flags.c_contiguous
        assert np.array_equal(v, v_ref.ravel()) and np.array_equal(m, m_ref)
        # Other layouts and types of the same numbers give the same bits.
        for x, y in ((list(X), Y.tolist()), (X.reshape(1, 3), np.asfortranarray(Y)),
                     (X.reshape(3, 1), Y.ravel(order="F")), (np.repeat(X, 2)[::2], Y)):
            v2, m2 = call(x, y)
            assert np.array_equal(v2, v) and np.array_equal(m2, m)


def test_out_argument_writes_in_place(evaluators: dict[str, FastFunction]) -> None:
    f, ff = single(), evaluators["single"]
    ref = np.array(f([0.5, -2.0]))
    for call in paths(ff):
        for order in "CF":
            out = np.full((2, 3), np.nan, order=order)
            assert call([0.5, -2.0], out=out) is out
            assert np.array_equal(out, ref)


@pytest.mark.parametrize("args, kwargs, error, match", [
    (([1.0, 2.0], Y), {}, ModelError,
     r"^fc_probe: argument 'x' has shape \(2,\), expected \(3,\)$"),
    ((X, np.zeros((3, 2))), {}, ModelError, r"^fc_probe: argument 'y' has shape \(3, 2\), "
     r"expected \(2, 3\) or 6 numbers in column-major order$"),
    ((np.zeros((2, 3)), Y), {}, ModelError, r"argument 'x' has shape \(2, 3\), expected \(3,\)"),
    (("abc", Y), {}, ModelError, r"^fc_probe: argument 'x' is not an array of numbers \(could "
     r"not convert string to float: 'abc'\)$"),
    ((None, Y), {}, ModelError, r"argument 'x' has shape \(\), expected \(3,\)"),
    ((X,), {}, TypeError, r"^fc_probe takes 2 arguments, got 1$"),
    ((X, Y), {"scale": 2}, TypeError, r"^fc_probe got an unexpected keyword argument 'scale'$"),
    ((X, Y), {"out": np.zeros(2)}, TypeError, r"out= needs a Function with one output"),
])
def test_bad_input_same_message_on_both_paths(evaluators: dict[str, FastFunction], args: tuple,
                                              kwargs: dict, error: type, match: str) -> None:
    for call in paths(evaluators["probe"]):
        with pytest.raises(error, match=match):
            call(*args, **kwargs)


def _read_only() -> np.ndarray:
    out = np.zeros((2, 3))
    out.setflags(write=False)
    return out


@pytest.mark.parametrize("make_out, got", [
    (lambda: np.zeros(6), r"shape \(6,\)"),
    (lambda: np.zeros((2, 3), dtype=np.float32), "dtype float32"),
    (lambda: np.zeros((2, 6))[:, ::2], "not contiguous"),
    (_read_only, "read-only"),
    (lambda: [[0.0] * 3] * 2, "list"),
])
def test_bad_out_same_message_on_both_paths(evaluators: dict[str, FastFunction],
                                            make_out: Callable[[], Any], got: str) -> None:
    for call in paths(evaluators["single"]):
        with pytest.raises(ModelError, match=r"^fc_single: out must be a writeable contiguous "
                           r"float64 array of shape \(2, 3\) \(got .*" + got):
            call([1.0, 2.0], out=make_out())


def test_robot_methods_name_the_robot_and_match_pinocchio(ur5: SerialRobot) -> None:
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf"))
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, dq, ddq = rng.uniform(-np.pi, np.pi, (3, 6))
        for mine, ref in ((ur5.g(q), pin.computeGeneralizedGravity(model, data, q)),
                          (ur5.D(q), pin.crba(model, data, q)),
                          (ur5.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, q, dq, ddq))):
            ref = np.triu(ref) + np.triu(ref, 1).T if ref.ndim == 2 else ref
            assert np.abs(mine - ref).max() <= 1e-12 * np.abs(ref).max()
    with pytest.raises(ModelError, match=r"^ur5: g: argument 'q' has shape \(5,\), expected \(6,"):
        ur5.g(np.zeros(5))
    with pytest.raises(ModelError, match=r"^ur5: inverse_dynamics: argument 'dq' has shape"):
        ur5.inverse_dynamics(np.zeros(6), np.zeros(7), np.zeros(6))


def test_every_method_bitwise_equal_on_both_paths(ur5: SerialRobot) -> None:
    rng = np.random.default_rng(8)
    q, dq, ddq = rng.uniform(-2, 2, (3, 6))
    for name, args in (("D", (q,)), ("C", (q, dq)), ("g", (q,)), ("V", (q,)),
                       ("inverse_dynamics", (q, dq, ddq)), ("friction", (dq,))):
        ext, buffered = (np.asarray(call(*args)) for call in paths(ur5.fast(name)))
        assert np.array_equal(ext, buffered), name


def _arb_eval(f: ca.Function, x: np.ndarray) -> np.ndarray:
    """``f(x)`` (one input, one output) in 200-bit ball arithmetic, rounded to doubles."""
    ops = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b,
           ca.OP_MUL: lambda a, b: a * b, ca.OP_NEG: lambda a, b: -a,
           ca.OP_SIN: lambda a, b: a.sin(), ca.OP_COS: lambda a, b: a.cos(),
           ca.OP_SQ: lambda a, b: a * a, ca.OP_TWICE: lambda a, b: 2 * a}
    old, flint.ctx.prec = flint.ctx.prec, 200
    try:
        work: dict[int, Any] = {}
        out = [flint.arb(0)] * f.nnz_out(0)
        for k in range(f.n_instructions()):
            op, o, i = f.instruction_id(k), f.instruction_output(k), f.instruction_input(k)
            if op == ca.OP_INPUT:
                work[o[0]] = flint.arb(float(x[i[1]]))
            elif op == ca.OP_OUTPUT:
                out[o[1]] = work[i[0]]
            elif op == ca.OP_CONST:
                work[o[0]] = flint.arb(f.instruction_constant(k))
            else:
                work[o[0]] = ops[op](work[i[0]], work[i[1]] if len(i) > 1 else None)
        return np.array([float(v.mid()) for v in out])
    finally:
        flint.ctx.prec = old


def test_crba_inertia_matrix_equals_the_lagrangian_form(ur5: SerialRobot) -> None:
    """The numeric D (CRBA) and sym.D (eq. 2.3) agree to 1e-15 max|D|; both within 1e-15 of
    D evaluated exactly (ball arithmetic on the Lagrangian form's operations)."""
    lagrangian, crba = ur5.sym.D, ur5.numeric_function("D")
    assert crba.n_instructions() < 0.8 * lagrangian.n_instructions()
    rng = np.random.default_rng(9)
    for q in rng.uniform(-np.pi, np.pi, (4, 6)):
        exact = _arb_eval(lagrangian, q).reshape(6, 6, order="F")
        scale = np.abs(exact).max()
        for d in (ur5.D(q), np.array(lagrangian(q))):
            assert np.abs(d - exact).max() <= 1e-15 * scale
        assert np.array_equal(ur5.D(q), ur5.D(q).T)
        # Seen from link 1, D does not depend on q_1 at all (not even in its rounding).
        assert np.array_equal(ur5.D(q), ur5.D(np.concatenate([[q[0] + 1.0], q[1:]])))


def test_prismatic_and_single_joint_robots() -> None:
    """RP arm (a prismatic joint) and the pendulum (n = 1: a number is a valid q)."""
    rp = load_robot(ROBOTS / "rp_fig1_2.toml")
    assert isinstance(rp, SerialRobot) and "P" in rp.joint_types
    for q in np.random.default_rng(10).uniform(-1, 1, (5, rp.n)):
        ref = np.array(rp.sym.D(q))
        assert np.abs(rp.D(q) - ref).max() <= 1e-15 * np.abs(ref).max()
    pend = load_robot(ROBOTS / "pendulum.toml")
    assert pend.D(0.3).shape == (1, 1) and pend.g(0.3).shape == (1,)
    assert np.array_equal(pend.g(0.3), pend.g([0.3]))
    with pytest.raises(ModelError, match=r"argument 'q' has shape \(2,\), expected a number or"):
        pend.g([0.3, 0.4])


def test_without_python_headers_one_warning_and_same_numbers(
        cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr(fastcall, "python_headers", lambda: None)
    with caplog.at_level(logging.WARNING, logger="robocert.dynamics.backend"):
        ffs = [FastFunction(probe()), FastFunction(single())]
    assert all(ff.is_compiled and not ff.is_extension for ff in ffs)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "Python.h or numpy/arrayobject.h not found" in lines[0], lines
    v_ref, m_ref = (np.array(r) for r in probe()(X, Y))
    v, m = ffs[0](X, Y)
    assert np.array_equal(v, v_ref.ravel()) and np.array_equal(m, m_ref)


def test_failed_extension_build_falls_back_to_the_plain_library(
        cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr(fastcall, "extension_source", lambda f, module: "#error no extension\n")
    with caplog.at_level(logging.WARNING, logger="robocert.dynamics.backend"):
        ff = FastFunction(single())
    assert ff.is_compiled and not ff.is_extension
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "failed" in lines[0] and "FunctionBuffer" in lines[0], lines
    assert np.array_equal(ff([0.5, -2.0]), np.array(single()([0.5, -2.0])))


def test_cached_extension_is_reused(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = FastFunction(single(), owner="A")
    libs = sorted(cache.glob("*.so"))
    assert first.is_extension and len(libs) == 1

    def no_build(*args: Any) -> None:
        raise AssertionError("rebuilt a cached library")

    monkeypatch.setattr(backend, "_build_into", no_build)
    second = FastFunction(single(), owner="B")
    assert second.is_extension and sorted(cache.glob("*.so")) == libs
    # One module, two evaluators: each names its own owner.
    for ff, owner in ((first, "A"), (second, "B")):
        with pytest.raises(ModelError, match=f"^{owner}: fc_single: argument 'x'"):
            ff.call([1.0])


def test_reentrant_converter_and_threads(evaluators: dict[str, FastFunction]) -> None:
    """A converter that calls the same function, and two threads, leave every result right."""
    f, ff = probe(), evaluators["probe"]
    x_inner, y_inner = -2 * X, Y[::-1].copy()

    class Nested:
        """Converts to Y, after evaluating ``ff`` at other points (while ``x`` is held)."""

        def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
            for got, ref in zip(ff.call(x_inner, y_inner), f(x_inner, y_inner), strict=True):
                assert np.array_equal(got, np.array(ref).reshape(got.shape))
            return Y

    for got, ref in zip(ff.call(X, Nested()), f(X, Y), strict=True):
        assert np.array_equal(got, np.array(ref).reshape(got.shape))
    xs = np.random.default_rng(11).normal(size=(2, 1000, 3))
    refs = [np.array([np.array(f(x, Y)[1]) for x in pts]) for pts in xs]
    results: list[np.ndarray] = [np.empty(0), np.empty(0)]

    def work(k: int) -> None:
        results[k] = np.array([ff.call(x, Y)[1] for x in xs[k]])

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(r, ref) for r, ref in zip(results, refs, strict=True))
