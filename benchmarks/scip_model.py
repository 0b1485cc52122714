"""CasADi SX functions as SCIP (pyscipopt) nonlinear expressions, and the SCIP models of the
quantities of ``benchmarks/global.py``.

:func:`scip_expressions` replays the algorithm of an ``SXFunction`` (its instruction list:
``instruction_id``, ``instruction_input``, ``instruction_output``, ``instruction_constant``)
on pyscipopt expressions: every work slot holds a Python float (a constant, folded at once)
or a pyscipopt expression.  pyscipopt hands SCIP expression trees, so a node the SX graph
shares is written once per use; SCIP's presolve merges the copies again
(``SCIPreplaceCommonSubexpressions``).  :func:`tree_size` counts the nodes of those trees,
and the conversion refuses a function whose trees would exceed ``max_tree_nodes`` (an SX
graph can be exponentially smaller than its trees).

The models (:func:`max_scalar`, :func:`max_abs`, :func:`min_sq_norm_image`,
:func:`rayleigh`) are the natural SCIP forms of the bounded quantities: an epigraph variable
``t`` as the linear objective (SCIP's objective is linear), the nonlinear expression in one
constraint, and unit vectors for matrix norms and eigenvalues.  SCIP's bounds come from
floating-point LP relaxations with a feasibility tolerance (default 1e-6) and are not
outward-rounded: they anchor a comparison and never enter a certificate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pyscipopt as scip

__all__ = ["ScipConversionError", "ScipResult", "scip_expressions", "tree_size", "version",
           "new_model", "box_variables", "max_scalar", "max_abs", "min_sq_norm_image",
           "rayleigh", "solve"]

_OP_NAMES = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}


class ScipConversionError(ValueError):
    """A CasADi function that :func:`scip_expressions` cannot write for SCIP.

    Attributes:
        operation: the CasADi operation name (e.g. ``"OP_FMIN"``), or None.
    """

    def __init__(self, message: str, operation: str | None = None) -> None:
        self.operation = operation
        super().__init__(message)


#: Unary operations: (pyscipopt form, float form for constant folding).
_UNARY = {
    ca.OP_NEG: (lambda a: -a, lambda a: -a),
    ca.OP_TWICE: (lambda a: 2.0 * a, lambda a: 2.0 * a),
    ca.OP_SQ: (lambda a: a ** 2, lambda a: a * a),
    ca.OP_SQRT: (scip.sqrt, math.sqrt),
    ca.OP_INV: (lambda a: 1.0 / a, lambda a: 1.0 / a),
    ca.OP_SIN: (scip.sin, math.sin),
    ca.OP_COS: (scip.cos, math.cos),
    ca.OP_EXP: (scip.exp, math.exp),
    ca.OP_LOG: (scip.log, math.log),
    ca.OP_FABS: (abs, abs),
}
#: Binary operations (the same form serves expressions and floats).
_BINARY = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
}
_POWERS = (ca.OP_POW, ca.OP_CONSTPOW)
_TREE_BINARY = (*_BINARY, *_POWERS)


def _check(f: ca.Function) -> None:
    if not isinstance(f, ca.Function) or not f.is_a("SXFunction"):
        raise TypeError(f"an SX casadi.Function is required, got {type(f).__name__}")


def tree_size(f: ca.Function) -> int:
    """Nodes of the expression trees of all outputs of ``f`` once every shared SX node is
    written out at each of its uses (what pyscipopt hands SCIP)."""
    _check(f)
    size: dict[int, int] = {}
    total = 0
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            total += size[ins[0]]
        elif op in (ca.OP_INPUT, ca.OP_CONST):
            size[outs[0]] = 1
        elif op == ca.OP_ASSIGN:
            size[outs[0]] = size[ins[0]]
        elif op in _TREE_BINARY:
            size[outs[0]] = 1 + size[ins[0]] + size[ins[1]]
        else:
            size[outs[0]] = 1 + size[ins[0]]
    return total


def scip_expressions(f: ca.Function, inputs: Sequence[Any],
                     max_tree_nodes: int = 2_000_000) -> list[np.ndarray]:
    """The outputs of the SX function ``f`` as pyscipopt expressions of ``inputs``.

    Args:
        f: a CasADi ``SXFunction``.
        inputs: one entry per input nonzero of ``f`` (input 0 column-major, then input 1,
            ...): a pyscipopt variable or expression, or a float.
        max_tree_nodes: refuse functions whose expression trees (:func:`tree_size`) exceed
            this many nodes.

    Returns:
        One dense object array per output, of the output's shape; structural zeros are the
        float 0.0, constant entries floats, the others pyscipopt expressions.

    Raises:
        ScipConversionError: ``f`` holds an operation with no SCIP form here (its CasADi
            name in the message and in ``operation``), a power whose exponent is not a
            constant, or trees larger than ``max_tree_nodes``.
        ValueError: wrong number of inputs.
    """
    _check(f)
    in_off = np.cumsum([0] + [f.nnz_in(i) for i in range(f.n_in())])
    if len(inputs) != in_off[-1]:
        raise ValueError(f"{f.name()} has {in_off[-1]} input nonzeros, got {len(inputs)}")
    nodes = tree_size(f)
    if nodes > max_tree_nodes:
        raise ScipConversionError(f"{f.name()}: expression trees of {nodes} nodes exceed "
                                  f"max_tree_nodes = {max_tree_nodes}")
    outs_flat = [[0.0] * f.nnz_out(i) for i in range(f.n_out())]
    work: dict[int, Any] = {}
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            outs_flat[outs[0]][outs[1]] = work[ins[0]]
            continue
        if op == ca.OP_INPUT:
            val = inputs[int(in_off[ins[0]] + ins[1])]
            if isinstance(val, int | float | np.number):
                val = float(val)  # a fixed input: the operations on it fold into floats
        elif op == ca.OP_CONST:
            val = float(f.instruction_constant(k))
        elif op == ca.OP_ASSIGN:
            val = work[ins[0]]
        elif op in _UNARY:
            a = work[ins[0]]
            form, folded = _UNARY[op]
            val = folded(a) if isinstance(a, float) else form(a)
        elif op in _BINARY:
            a, b = work[ins[0]], work[ins[1]]
            val = _BINARY[op](a, b)
        elif op in _POWERS:
            a, b = work[ins[0]], work[ins[1]]
            if not isinstance(b, float):
                raise ScipConversionError(
                    f"{f.name()}: {_OP_NAMES[op]} with a non-constant exponent has no SCIP "
                    "form here", _OP_NAMES[op])
            val = math.pow(a, b) if isinstance(a, float) else _power(a, b)
        else:
            name = _OP_NAMES.get(op, f"OP_{op}")
            raise ScipConversionError(f"{f.name()}: CasADi operation {name} has no SCIP form "
                                      "here", name)
        work[outs[0]] = val
    result = []
    for i, flat in enumerate(outs_flat):
        sp = f.sparsity_out(i)
        dense = np.full((sp.size1(), sp.size2()), 0.0, dtype=object)
        rows, cols = sp.get_triplet()
        for v, r, c in zip(flat, rows, cols, strict=True):
            dense[r, c] = v
        result.append(dense)
    return result


def _power(a: Any, b: float) -> Any:
    """a ** b for an expression a: integer exponents stay integers (SCIP's pow handler
    then accepts a negative base, as CasADi does)."""
    return a ** int(b) if b.is_integer() else a ** b


# ------------------------------------------------------------------------------ models
@dataclass(frozen=True)
class ScipResult:
    """One SCIP solve: ``primal`` is the objective of its best feasible point (within
    SCIP's feasibility tolerance), ``dual`` its bound; neither is outward-rounded."""

    primal: float
    dual: float
    gap: float  # SCIP's: |primal - dual| / min(|primal|, |dual|)
    status: str  # "gaplimit", "optimal", "timelimit", ...
    nodes: int
    time_s: float  # wall time, s (see solve)
    point: dict[str, float]  # the best point, variable name -> value


def version() -> str:
    """The SCIP and pyscipopt versions."""
    return f"SCIP {scip.Model().version()} (pyscipopt {scip.__version__})"


def new_model(time_limit_s: float, rel_gap: float, abs_gap: float = 0.0,
              seed: int = 0) -> scip.Model:
    """A quiet SCIP model with a time limit (s), relative and absolute gap limits and a
    fixed random seed shift (SCIP is then deterministic up to the time limit)."""
    m = scip.Model()
    m.hideOutput()
    m.setParam("limits/time", max(float(time_limit_s), 0.01))
    m.setParam("limits/gap", float(rel_gap))
    m.setParam("limits/absgap", float(abs_gap))
    m.setParam("randomization/randomseedshift", int(seed))
    return m


def box_variables(m: scip.Model, lo: Sequence[float], hi: Sequence[float],
                  prefix: str = "x") -> list[Any]:
    """Continuous variables ``prefix0, prefix1, ...`` with the box's bounds."""
    return [m.addVar(f"{prefix}{i}", lb=float(a), ub=float(b))
            for i, (a, b) in enumerate(zip(lo, hi, strict=True))]


def _unit_vector(m: scip.Model, n: int, ball: bool) -> list[Any]:
    """v in [-1, 1]^n with ||v||^2 <= 1 (``ball``) or ||v||^2 = 1, and v_0 >= 0 (every
    objective here is even in v, so the sign of v is free)."""
    v = [m.addVar(f"v{i}", lb=0.0 if i == 0 else -1.0, ub=1.0) for i in range(n)]
    sq = scip.quicksum(x * x for x in v)
    m.addCons(sq <= 1.0 if ball else sq == 1.0, name="unit")
    return v


def _epigraph(m: scip.Model, expr: Any, sense: str, lb: float | None = None) -> None:
    """Objective variable t >= ``lb`` with t <= expr (``"maximize"``) or t >= expr
    (``"minimize"``)."""
    t = m.addVar("t", lb=lb, ub=None)
    m.addCons(t <= expr if sense == "maximize" else t >= expr, name="epigraph")
    m.setObjective(t, sense)


def _is_zero(a: Any) -> bool:
    return isinstance(a, float) and a == 0.0


def max_scalar(m: scip.Model, f: ca.Function, lo: Sequence[float], hi: Sequence[float]
               ) -> None:
    """max f(x) over the box lo <= x <= hi (f: one scalar output)."""
    x = box_variables(m, lo, hi)
    _epigraph(m, scip_expressions(f, x)[0][0, 0], "maximize")


def max_abs(m: scip.Model, f: ca.Function, lo: Sequence[float], hi: Sequence[float]) -> None:
    """max |f(x)| over the box: t <= |f(x)|, t >= 0 (SCIP's abs handler branches at
    f = 0)."""
    x = box_variables(m, lo, hi)
    _epigraph(m, abs(scip_expressions(f, x)[0][0, 0]), "maximize", lb=0.0)


def min_sq_norm_image(m: scip.Model, f: ca.Function, lo: Sequence[float], hi: Sequence[float],
                      constraints: ca.Function | None = None) -> None:
    """min ||A(x) v||^2 over the box, the sphere ||v|| = 1 and (when given) the equations
    constraints(x) = 0, t >= 0: the smallest sigma_min(A(x))^2 (A: the matrix output of f;
    for a square A, ||A^{-1}||_2 = 1 / sigma_min)."""
    x = box_variables(m, lo, hi)
    mat = scip_expressions(f, x)[0]
    if constraints is not None:
        for i, g in enumerate(scip_expressions(constraints, x)[0].ravel()):
            if _is_zero(g):
                continue
            m.addCons(g == 0.0, name=f"eq{i}")
    v = _unit_vector(m, mat.shape[1], ball=False)
    rows = [scip.quicksum(a * b for a, b in zip(row, v, strict=True) if not _is_zero(a))
            for row in mat if not all(_is_zero(a) for a in row)]
    _epigraph(m, scip.quicksum(r ** 2 for r in rows), "minimize", lb=0.0)


#: Senses of :func:`rayleigh`: objective sense, unit ball (else sphere), absolute value.
_RAYLEIGH = {"max": ("maximize", True, False), "min": ("minimize", False, False),
             "absmax": ("maximize", True, True)}


def rayleigh(m: scip.Model, f: ca.Function, lo: Sequence[float], hi: Sequence[float],
             sense: str) -> None:
    """An extreme of v^T S(x) v over the box, S the symmetric matrix output of f, on the
    rows and columns of S that are not structurally zero:

    * ``"max"``: max over ||v|| <= 1, = max(max_x lambda_max(S(x)), 0);
    * ``"min"``: min over ||v|| = 1, = min_x lambda_min(S(x));
    * ``"absmax"``: max |v^T S v| over ||v|| <= 1, = max_x ||S(x)||_2 (t >= 0).
    """
    obj, ball, absolute = _RAYLEIGH[sense]
    x = box_variables(m, lo, hi)
    mat = scip_expressions(f, x)[0]
    keep = [i for i in range(mat.shape[0]) if not all(_is_zero(a) for a in mat[i])]
    if not keep:
        raise ValueError(f"{f.name()}: the matrix is a structural zero")
    v = dict(zip(keep, _unit_vector(m, len(keep), ball=ball), strict=True))
    form = scip.quicksum((1.0 if i == j else 2.0) * mat[i, j] * v[i] * v[j]
                         for i in keep for j in keep if j >= i and not _is_zero(mat[i, j]))
    _epigraph(m, abs(form) if absolute else form, obj, lb=0.0 if absolute else None)


def _value(m: scip.Model, x: float) -> float:
    """SCIP's infinity (1e20) as a float infinity."""
    return float(np.copysign(np.inf, x)) if m.isInfinity(abs(x)) else float(x)


def solve(m: scip.Model, started: float | None = None) -> ScipResult:
    """Optimise and read the result; ``time_s`` counts from ``started`` (a
    ``time.perf_counter()`` value, e.g. taken before the model was built) when given."""
    t0 = time.perf_counter() if started is None else started
    m.optimize()
    elapsed = time.perf_counter() - t0
    point: dict[str, float] = {}
    if m.getNSols() > 0:
        sol = m.getBestSol()
        point = {v.name: float(sol[v]) for v in m.getVars()}
    return ScipResult(primal=_value(m, m.getPrimalbound()), dual=_value(m, m.getDualbound()),
                      gap=_value(m, m.getGap()), status=str(m.getStatus()),
                      nodes=int(m.getNNodes()), time_s=elapsed, point=point)
