"""The CasADi -> SCIP converter of ``benchmarks/scip_model.py`` (the anchor of
``benchmarks/global.py``): its expressions equal CasADi's values at random points, both as
pyscipopt evaluates them and as SCIP checks a constraint on them, and SCIP solves small
maxima to their closed forms."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

scip = pytest.importorskip("pyscipopt", reason="pyscipopt (SCIP) is an optional benchmark "
                           "dependency: pip install -e '.[bench]'")

from benchmarks import scip_model as sm  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402


def _all_ops() -> ca.Function:
    """A function of two variables holding every operation the converter supports."""
    x = ca.SX.sym("x", 2)
    a, b = x[0], x[1]
    c = ca.SX(0.3)
    e = ca.vertcat(
        ca.exp(-a) + (b + b) * a - b / (a + 3.0),  # neg, twice, mul, div
        ca.sqrt(a * a + 1.0) + 1.0 / (b - 4.0),  # sq, sqrt, inv
        ca.sin(a) * ca.cos(b) + ca.exp(b / 4.0) - ca.log(2.0 + a * a),
        ca.fabs(a - b) ** 1.5 + a ** 3 + ca.power(b, -2),  # fabs, constpow
        ca.sin(c) * a + ca.cos(c) ** 2,  # constants, folded
    )
    return ca.Function("all_ops", [x], [e, ca.SX.zeros(1, 1), ca.SX(2.5)])


def _rr_functions() -> list[ca.Function]:
    """g, dg/dq and the entry d(g_1)/dq_2 of the RR arm (examples/robots/rr.toml)."""
    robot = load_robot("examples/robots/rr.toml", compiled=False)
    q = ca.SX.sym("q", 2)
    entry = ca.Function("dg12", [q], [robot.sym.dg(q)[0, 1]])
    return [robot.sym.g, robot.sym.dg, entry]


def test_all_operations_present() -> None:
    f = _all_ops()
    ops = {f.instruction_id(k) for k in range(f.n_instructions())}
    wanted = {ca.OP_NEG, ca.OP_TWICE, ca.OP_MUL, ca.OP_DIV, ca.OP_ADD, ca.OP_SUB, ca.OP_SQ,
              ca.OP_SQRT, ca.OP_INV, ca.OP_SIN, ca.OP_COS, ca.OP_EXP, ca.OP_LOG, ca.OP_FABS,
              ca.OP_CONSTPOW, ca.OP_CONST}
    assert wanted <= ops, {sm._OP_NAMES[o] for o in wanted - ops}


def _scip_accepts(f: ca.Function, out: int, k: int, pt: np.ndarray, value: float) -> bool:
    """Whether SCIP's own check (feasibility tolerance 1e-12) accepts the point ``pt`` for
    the constraint: nonzero ``k`` of output ``out`` of ``f`` == ``value``."""
    m = scip.Model()
    m.hideOutput()
    m.setParam("numerics/feastol", 1e-12)
    x = sm.box_variables(m, [-2.0, -2.0], [2.0, 2.0])
    m.addCons(sm.scip_expressions(f, x)[out].ravel()[k] == value)
    sol = m.createSol()
    for var, val in zip(x, pt, strict=True):
        m.setSolVal(sol, var, float(val))
    return bool(m.checkSol(sol))


def _casadi_values(f: ca.Function, pt: np.ndarray) -> list[np.ndarray]:
    ref = f(pt)
    return [np.asarray(ca.densify(r), dtype=float)
            for r in (ref if isinstance(ref, tuple | list) else [ref])]


@pytest.mark.parametrize("f", [_all_ops(), *_rr_functions()], ids=lambda f: f.name())
def test_converter_equals_casadi(f: ca.Function) -> None:
    """At 4 random points the expressions equal CasADi to 1e-12 as pyscipopt evaluates
    them, and SCIP's check of ``expr == CasADi value`` passes at feasibility tolerance
    1e-12 and fails for the value moved by 1e-9 (so the check can tell)."""
    m = scip.Model()
    m.hideOutput()
    x = sm.box_variables(m, [-2.0, -2.0], [2.0, 2.0])
    outs = sm.scip_expressions(f, x)
    rng = np.random.default_rng(7)
    for _ in range(4):
        pt = rng.uniform(-1.9, 1.9, 2)
        sol = m.createSol()
        for var, val in zip(x, pt, strict=True):
            m.setSolVal(sol, var, float(val))
        for out, (expr, want) in enumerate(zip(outs, _casadi_values(f, pt), strict=True)):
            assert expr.shape == want.shape
            for k, (e, w) in enumerate(zip(expr.ravel(), want.ravel(), strict=True)):
                got = e if isinstance(e, float) else sol[e]
                assert got == pytest.approx(w, rel=1e-12, abs=1e-12)
                if isinstance(e, float):
                    continue
                tol = 1e-9 * max(1.0, abs(w))
                for shift, accepted in ((0.0, True), (tol, False), (-tol, False)):
                    assert _scip_accepts(f, out, k, pt, float(w) + shift) is accepted, \
                        (out, k, shift)


def test_float_inputs_fold_to_casadi_values() -> None:
    """Float inputs fold every operation into a float equal to CasADi's value."""
    f = _all_ops()
    pt = np.array([0.6, -1.1])
    for expr, want in zip(sm.scip_expressions(f, [float(v) for v in pt]),
                          _casadi_values(f, pt), strict=True):
        assert all(isinstance(e, float) for e in expr.ravel())
        np.testing.assert_allclose(expr.astype(float), want, rtol=1e-14, atol=0.0)


def test_unsupported_operations_named() -> None:
    x = ca.SX.sym("x", 2)
    with pytest.raises(sm.ScipConversionError, match="OP_FMIN"):
        sm.scip_expressions(ca.Function("f", [x], [ca.fmin(x[0], x[1])]), [0.0, 1.0])
    with pytest.raises(sm.ScipConversionError, match="OP_POW with a non-constant exponent"):
        m = scip.Model()
        sm.scip_expressions(ca.Function("p", [x], [x[0] ** x[1]]), sm.box_variables(
            m, [1.0, 1.0], [2.0, 2.0]))
    e = x[0]
    for _ in range(24):  # 2^24 tree nodes from 48 SX nodes
        e = ca.sin(e) * ca.cos(e) + e * e
    with pytest.raises(sm.ScipConversionError, match="exceed max_tree_nodes"):
        sm.scip_expressions(ca.Function("big", [x], [e]), [0.0, 0.0])


def _solved(build) -> sm.ScipResult:
    m = sm.new_model(5.0, rel_gap=1e-7)
    build(m)
    res = sm.solve(m)
    assert res.status in ("optimal", "gaplimit"), res.status
    return res


def test_tiny_max_closed_form() -> None:
    """max sin(x) + cos(2 y) over [0, 2] x [0.5, 2] = 1 + cos(1) at (pi/2, 0.5)."""
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(x[0]) + ca.cos(2 * x[1])])
    res = _solved(lambda m: sm.max_scalar(m, f, [0.0, 0.5], [2.0, 2.0]))
    best = 1.0 + math.cos(1.0)
    assert res.primal == pytest.approx(best, rel=1e-7)
    assert best * (1 - 1e-9) <= res.dual <= best * (1 + 1e-6)
    assert res.point["x0"] == pytest.approx(math.pi / 2, abs=1e-3)
    assert res.point["x1"] == pytest.approx(0.5, abs=1e-6)


def test_matrix_models_closed_form() -> None:
    """S(x) = (1 + x) [[cos x, sin x], [sin x, -cos x]] has eigenvalues +-(1 + x): over
    x in [0, 1], max lambda_max = max ||S|| = 2 and min lambda_min = -2; A(x) =
    diag(1 + x, 3) has min sigma_min^2 = 1 at x = 0, and 2.25 on x = 0.5 (an equation)."""
    x = ca.SX.sym("x")
    s = ca.Function("S", [x], [(1 + x) * ca.blockcat([[ca.cos(x), ca.sin(x)],
                                                      [ca.sin(x), -ca.cos(x)]])])
    for sense, want in (("max", 2.0), ("absmax", 2.0), ("min", -2.0)):
        res = _solved(lambda m, sense=sense: sm.rayleigh(m, s, [0.0], [1.0], sense))
        assert res.primal == pytest.approx(want, rel=1e-6), sense
    a = ca.Function("A", [x], [ca.diag(ca.vertcat(1 + x, 3.0))])
    res = _solved(lambda m: sm.min_sq_norm_image(m, a, [0.0], [1.0]))
    assert res.primal == pytest.approx(1.0, rel=1e-6)
    eq = ca.Function("eq", [x], [x - 0.5])
    res = _solved(lambda m: sm.min_sq_norm_image(m, a, [0.0], [1.0], constraints=eq))
    assert res.primal == pytest.approx(2.25, rel=1e-6)
