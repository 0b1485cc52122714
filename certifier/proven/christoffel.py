"""Proven Christoffel-symbol maxima c_bar and gamma = ||P_bar|| of a serial chain (eq. 2.23,
2.25, 2.26 and Theorem 2.1 of the Gunawardana thesis).

With the reductions of :mod:`robocert.certifier.proven.reduction`, 57 of the 216
Christoffel symbols of the PUMA 560 are structural zeros (none without them) and the others
span at most 4 joints (5 before).  Ten further symbols vanish identically but not
structurally; like the small ones they can only be bounded by subdividing, stop at an
absolute tolerance relative to the largest symbol, and make most of the remaining gap of
gamma, which :func:`prove_gamma` refines by giving more boxes to the symbols that move
gamma most.  The symbols are independent searches, run in worker processes on request
(:func:`_max_abs_task`).
"""

from __future__ import annotations

import time
from collections.abc import Collection
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import GlobalMaxResult, global_max
from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.proven.reduction import (
    _check_box,
    _embed,
    _fill_point,
    _variables,
    reduced_christoffel,
)
from robocert.certifier.proven.results import _TINY, ChristoffelMaxima, GammaResult

__all__ = ["prove_christoffel_maxima", "prove_gamma", "symbol_problem", "p_bar_upper",
           "gamma_from_maxima"]


def symbol_problem(chris: ca.SX, q: ca.SX, i: int, j: int, k: int
                   ) -> tuple[ca.Function, list[int]] | None:
    """|c_{ijk}| of :func:`reduced_christoffel` (``chris``, ``q``) as a Function of the
    joints it depends on, and those joints; None for a structural zero."""
    n = q.numel()
    e = chris[i + n * j + n * n * k]
    if e.is_zero():
        return None
    var = _variables(e, q)
    x = ca.vertcat(*[q[v] for v in var])
    return ca.Function(f"abs_c_{i + 1}{j + 1}{k + 1}", [x], [ca.fabs(e)], {"cse": True}), var


def _max_abs_task(task: tuple[str, np.ndarray, np.ndarray, dict[str, Any]]) -> GlobalMaxResult:
    """One symbol: max |c(x)| over a box (runs in a worker process when asked)."""
    text, lo, hi, kwargs = task
    f = ca.Function.deserialize(text)
    return global_max(f, (lo, hi), **kwargs)


def prove_christoffel_maxima(robot: Any, box: tuple[Any, Any] | None = None,
                             rel_gap: float = 0.01, abs_gap: float | None = None,
                             max_boxes: int = 100_000, seed: int = 0, n_starts: int = 4,
                             processes: int = 1,
                             symbols: Collection[tuple[int, int, int]] | None = None,
                             record: bool = False) -> ChristoffelMaxima:
    """Proven c_bar_{ijk} >= max |c_{ijk}(q)| over a box (eq. 2.25 of the Gunawardana thesis).

    The symbols with i <= j are bounded (c_{ijk} = c_{jik}, eq. 2.23), structural zeros of
    :func:`reduced_christoffel` are skipped and every symbol is searched only over the
    joints it depends on.

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: (lower, upper) joint coordinates (n,), rad / m; default :func:`serial_box`.
        rel_gap: relative gap per symbol.
        abs_gap: absolute gap per symbol (kg m^2); default ``rel_gap * s / n`` with s the
            largest |c| over a seeded sample of 4096 points (only a stopping tolerance).
        max_boxes: box budget per symbol.
        seed: seed of the sample and of the multi-start incumbents.
        n_starts: IPOPT starts per symbol.
        processes: worker processes (symbols are independent; results do not depend on it).
        symbols: search only these (i, j, k) (i <= j); the other non-zero symbols get
            status ``"not searched"`` and upper = +inf.
        record: keep each symbol's final cover (``covers``; enclosure form
            ``scalar_centred`` of :mod:`~robocert.certifier.proven.enclosures`).

    Returns:
        :class:`ChristoffelMaxima`.
    """
    t0 = time.perf_counter()
    n = robot.n
    lo, hi = _check_box(box, n, robot)
    chris, q = reduced_christoffel(robot)
    if abs_gap is None:
        pts = np.random.default_rng(seed).uniform(lo, hi, size=(4096, n))
        vals = np.asarray(robot.sym.christoffel.map(len(pts))(pts.T))
        abs_gap = rel_gap * float(np.abs(vals).max(initial=0.0)) / n
    fill = _fill_point(lo, hi)
    upper = np.zeros((n, n, n))
    attained = np.zeros((n, n, n))
    witness: dict[tuple[int, int, int], np.ndarray] = {}
    sym_status: dict[tuple[int, int, int], str] = {}
    variables: dict[tuple[int, int, int], tuple[int, ...]] = {}
    keys, tasks = [], []
    kwargs = {"rel_gap": rel_gap, "abs_gap": abs_gap, "max_boxes": max_boxes, "seed": seed,
              "n_starts": n_starts, "record": record}
    for k in range(n):
        for i in range(n):
            for j in range(i, n):
                problem = symbol_problem(chris, q, i, j, k)
                if problem is None:
                    sym_status[(i, j, k)] = "structural zero"
                    continue
                if symbols is not None and (i, j, k) not in symbols:
                    sym_status[(i, j, k)] = "not searched"
                    upper[i, j, k] = upper[j, i, k] = np.inf
                    continue
                f, var = problem
                keys.append(((i, j, k), var))
                tasks.append((f.serialize(), lo[var], hi[var], kwargs))
    if processes > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(processes, mp_context=get_context("fork")) as pool:
            results = list(pool.map(_max_abs_task, tasks))
    else:
        results = [_max_abs_task(t) for t in tasks]
    boxes = 0
    covers = {} if record else None
    for ((i, j, k), var), res in zip(keys, results, strict=True):
        up = max(res.upper, res.attained)
        for a, b in ((i, j), (j, i)):
            upper[a, b, k] = up
            attained[a, b, k] = res.attained
        witness[(i, j, k)] = _embed(res.witness, var, fill)
        sym_status[(i, j, k)] = res.status
        variables[(i, j, k)] = tuple(var)
        boxes += res.boxes_processed
        if covers is not None:
            covers[(i, j, k)] = res.cover
    scale = max(float(attained.max(initial=0.0)), _TINY)
    gap = float((upper - attained).max(initial=0.0)) / scale
    ok = all(st in ("converged", "structural zero") for st in sym_status.values())
    n_zero = sum(st == "structural zero" for st in sym_status.values())
    method = (f"branch and bound per symbol (centred interval enclosure of |c_ijk|) over the "
              f"joints each depends on; {len(tasks)} symbols with i <= j searched, {n_zero} "
              f"structural zeros (Christoffel symbols of the reduced D)")
    return ChristoffelMaxima(upper=upper, attained=attained, witness=witness,
                             symbol_status=sym_status, variables=variables,
                             abs_gap=float(abs_gap), gap=gap,
                             status="converged" if ok else "budget", boxes_processed=boxes,
                             time_s=time.perf_counter() - t0, method=method, box=(lo, hi),
                             covers=covers)


def p_bar_upper(cbar: np.ndarray) -> np.ndarray:
    """Proven upper bound of P_bar[a, b] = sqrt(sum_i cbar[i, b, a]^2) (eq. 2.26; the
    entry (a, b) of C is sum_i c_{iba} qdot_i, eq. 2.2)."""
    n = cbar.shape[0]
    cols = np.transpose(cbar, (2, 1, 0)).reshape(n * n, n, 1)  # [a, b] -> vector over i
    return norm2_upper_nonneg(cols).reshape(n, n)


def _merge(a: ChristoffelMaxima, b: ChristoffelMaxima) -> ChristoffelMaxima:
    """Both proven: keep the smaller upper (and its cover) and the larger attained value per
    symbol."""
    upper = np.fmin(a.upper, b.upper)
    covers = None if a.covers is None or b.covers is None else dict(a.covers)
    attained = np.fmax(a.attained, b.attained)
    witness, status, variables = dict(a.witness), dict(a.symbol_status), dict(a.variables)
    for key, st in b.symbol_status.items():
        if st in ("converged", "budget"):
            i, j, k = key
            if b.attained[i, j, k] >= a.attained[i, j, k]:
                witness[key] = b.witness[key]
            status[key] = "converged" if "converged" in (st, status[key]) else "budget"
            variables[key] = b.variables[key]
            if covers is not None and b.upper[i, j, k] < a.upper[i, j, k]:
                covers[key] = b.covers[key]
    scale = max(float(attained.max(initial=0.0)), _TINY)
    ok = all(st in ("converged", "structural zero") for st in status.values())
    return ChristoffelMaxima(
        upper=upper, attained=attained, witness=witness, symbol_status=status,
        variables=variables, abs_gap=a.abs_gap,
        gap=float((upper - attained).max(initial=0.0)) / scale,
        status="converged" if ok else "budget",
        boxes_processed=a.boxes_processed + b.boxes_processed, time_s=a.time_s + b.time_s,
        method=a.method, box=a.box, covers=covers)


def gamma_from_maxima(cbar: np.ndarray) -> float:
    """Proven ||P_bar||_2 of Theorem 2.1 from proven Christoffel maxima ``cbar`` (n, n, n)."""
    return float(norm2_upper_nonneg(p_bar_upper(cbar)[None])[0])


def _gamma_pair(maxima: ChristoffelMaxima) -> tuple[float, float]:
    """(proven gamma, gamma of the attained maxima)."""
    up = gamma_from_maxima(maxima.upper)
    att = float(np.linalg.norm(np.sqrt(np.einsum("iba->ab", maxima.attained ** 2)), 2))
    return max(up, att), att


def prove_gamma(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                maxima: ChristoffelMaxima | None = None, refine: int = 2, growth: int = 4,
                **kwargs: Any) -> GammaResult:
    """Proven gamma = ||P_bar|| of Theorem 2.1 (eq. 2.26, 2.28 of the Gunawardana thesis).

    P_bar is monotone in every c_bar, so the proven c_bar give a proven P_bar (every float
    operation rounded upward) and Lemma 2.4 a proven norm (:func:`norm2_upper_nonneg`).
    While the gap exceeds ``rel_gap``, up to ``refine`` rounds search again, with ``growth``
    times the box budget, the symbols stopped by the budget whose gap moves gamma most.

    Args:
        robot: a :class:`robocert.dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap of the Christoffel maxima, and the gap ``status`` tests.
        maxima: already computed maxima (else :func:`prove_christoffel_maxima` is run with
            ``kwargs``); refinement rounds search ``maxima.box`` with the same ``kwargs``.
        refine: refinement rounds at most.
        growth: budget factor per round.

    ``time_s`` is the wall time of this call (including the maxima when computed here).

    Returns:
        :class:`GammaResult` (kg m^2).
    """
    t0 = time.perf_counter()
    if maxima is None:
        maxima = prove_christoffel_maxima(robot, box, rel_gap=rel_gap, **kwargs)
    budget = int(kwargs.pop("max_boxes", 100_000))
    kwargs.setdefault("abs_gap", maxima.abs_gap)
    for r in range(refine):
        gamma_up, gamma_att = _gamma_pair(maxima)
        excess = gamma_up - (1.0 + 0.5 * rel_gap) * gamma_att
        if gamma_up <= (1.0 + rel_gap) * gamma_att:
            break
        gains = []
        for key, st in maxima.symbol_status.items():
            if st != "budget":
                continue
            i, j, k = key
            trial = maxima.upper.copy()
            trial[i, j, k] = trial[j, i, k] = maxima.attained[i, j, k]
            gains.append((gamma_up - gamma_from_maxima(trial), key))
        gains.sort(reverse=True)
        chosen, total = [], 0.0
        for gain, key in gains:
            if gain <= 0 or total >= excess:
                break
            chosen.append(key)
            total += gain
        if not chosen:
            break
        more = prove_christoffel_maxima(robot, maxima.box, rel_gap=rel_gap, symbols=chosen,
                                        max_boxes=budget * growth ** (r + 1), **kwargs)
        maxima = _merge(maxima, more)
    gamma_up, gamma_att = _gamma_pair(maxima)
    gap = (gamma_up - gamma_att) / max(gamma_att, _TINY) if gamma_att > 0 else (
        0.0 if gamma_up == 0 else np.inf)
    return GammaResult(
        attained=gamma_att, upper=gamma_up, witness=None, gap=float(gap),
        boxes_processed=maxima.boxes_processed,
        time_s=time.perf_counter() - t0,
        status="converged" if gap <= rel_gap else "budget",
        method="Theorem 2.1 (eq. 2.26, 2.28) with proven Christoffel maxima: "
               + maxima.method, p_bar=p_bar_upper(maxima.upper), maxima=maxima)
