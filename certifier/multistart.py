"""Seeded multi-start local optimisation with IPOPT through CasADi.

A :class:`MultiStartNLP` is built once from CasADi SX expressions (objective, equality
constraints, optional parameters) and solved from many starting points. Only starts whose
IPOPT return status is a success count; the best of them is the result. When no start
converges the result says so (``converged`` is False) and callers must not use the value
as a bound. IPOPT is deterministic, so the same starts give the same result.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

__all__ = ["MultiStartNLP", "MultiStartResult", "sample_box", "IPOPT_OPTIONS"]

#: IPOPT settings used for every bound: quiet, tight tolerance, bounded effort.
IPOPT_OPTIONS: dict[str, object] = {
    "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
    "ipopt.max_iter": 300, "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
    "ipopt.acceptable_iter": 5, "ipopt.bound_relax_factor": 0.0,
}

_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class MultiStartResult:
    """Outcome of :meth:`MultiStartNLP.solve`.

    Attributes:
        x: best converged point (None when no start converged).
        f: objective at ``x`` (minimised; +inf when none converged).
        converged: at least one start reached an IPOPT success status.
        n_starts: number of starts tried.
        n_converged: number of starts that converged.
        statuses: IPOPT return status of every start, in order.
    """

    x: np.ndarray | None
    f: float
    converged: bool
    n_starts: int
    n_converged: int
    statuses: list[str] = field(default_factory=list)

    def status_summary(self) -> str:
        """E.g. ``"12/12 starts converged"``."""
        return f"{self.n_converged}/{self.n_starts} starts converged"


class MultiStartNLP:
    """min f(x; p) subject to g(x; p) = 0 and lbx <= x <= ubx, solved from many starts.

    Args:
        name: solver name (messages).
        x: decision variables (SX column).
        f: objective (SX scalar).
        g: equality constraints (SX column, may be empty).
        p: parameters (SX column, may be empty).
    """

    def __init__(self, name: str, x: ca.SX, f: ca.SX, g: ca.SX | None = None,
                 p: ca.SX | None = None) -> None:
        nlp: dict[str, ca.SX] = {"x": x, "f": f}
        self.ng = 0 if g is None else int(g.numel())
        if g is not None:
            nlp["g"] = g
        self.np = 0 if p is None else int(p.numel())
        if p is not None:
            nlp["p"] = p
        self.name = name
        self.solver = ca.nlpsol(name, "ipopt", nlp, IPOPT_OPTIONS)

    def solve(self, starts: Sequence[np.ndarray], lbx: np.ndarray, ubx: np.ndarray,
              p: np.ndarray | None = None,
              on_start: Callable[[], None] | None = None) -> MultiStartResult:
        """Run IPOPT from every start; keep the best converged one."""
        best_x, best_f = None, np.inf
        statuses: list[str] = []
        args: dict[str, object] = {"lbx": lbx, "ubx": ubx}
        if self.ng:
            args["lbg"] = np.zeros(self.ng)
            args["ubg"] = np.zeros(self.ng)
        if self.np:
            args["p"] = p
        for x0 in starts:
            sol = self.solver(x0=np.clip(x0, lbx, ubx), **args)
            status = str(self.solver.stats()["return_status"])
            statuses.append(status)
            if on_start is not None:
                on_start()
            if status not in _SUCCESS:
                continue
            fval = float(sol["f"])
            if fval < best_f:
                best_f, best_x = fval, np.asarray(sol["x"]).ravel()
        n_conv = sum(s in _SUCCESS for s in statuses)
        return MultiStartResult(best_x, best_f, n_conv > 0, len(statuses), n_conv, statuses)


def sample_box(rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray,
               n: int) -> np.ndarray:
    """n points drawn uniformly in the box [lower, upper] (shape (n, dim))."""
    return lower + (upper - lower) * rng.random((n, lower.size))
