"""Proven branch-and-bound values (robocert.certifier.proven) against a dense grid.

The grid runs for equal wall time.

For each quantity the proven search gives ``attained <= sup <= upper``; the grid, run for
the same wall time as the search (median over the repeats), gives only its best value, a
lower bound of the sup: it proves nothing, so its gap is unknown.  Quantities:

* RPDR c1 (Definition 5.1) and c2 = ||B|| (eq. 5.17-5.18) on the box D' of section 5.7 of
  the Gunawardana thesis;
* PUMA 560 beta = max ||dg/dq|| (eq. 1.2);
* with ``--full``: the whole PUMA 560 certificate (sigma1, sigma2, gamma via Theorem 2.1,
  beta), the Christoffel symbols shared between ``--processes`` worker processes.

An anchor in the same run: SCIP (pyscipopt; spatial branch and bound with sin and cos)
solves the same problems, converted from the same CasADi expression graphs
(``benchmarks/scip_model.py``), to the same 1 % gap, with a time limit per quantity
(``--scip-time``, default 300 s; sub-problems share it) and a fixed random seed, each right
after robocert's search of it (the machine load then is similar); a second table prints
its attained value, dual bound, gap and time beside ours, and whether the two agree
(neither solver's attained value beyond the other's bound).  The exact SCIP problems
are listed under that table.  SCIP's bounds come from floating-point LP relaxations with a
feasibility tolerance of 1e-6 and are not outward-rounded: only robocert's proven bounds may
be used in a certificate.

Run: ``PYTHONPATH=. python benchmarks/global.py [--repeats 3] [--full] [--processes 2]
[--scip-time 300] [--quick]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.proven import (
    prove_b,
    prove_c1,
    prove_gamma,
    prove_hessian_norm,
    prove_inertia_eigs,
    serial_box,
)
from robocert.certifier.proven.closed_chain import b_entry_squares
from robocert.certifier.proven.reduction import reduced_christoffel, reduced_inertia
from robocert.dynamics import load_robot
from robocert.dynamics.rpdr import rpdr_params_from_robot, rpdr_sigma_analytic

SCIP = importlib.util.find_spec("pyscipopt") is not None  # optional: the bench extra
if SCIP:
    from benchmarks import scip_model as sm

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
D_PRIME = (np.radians([-30.0, 150.0, 95.0, -151.0]), np.radians([30.0, 210.0, 151.0, -95.0]))


def _grid(lo: np.ndarray, hi: np.ndarray, m: int) -> np.ndarray:
    return np.array(list(itertools.product(*[np.linspace(a, b, m)
                                             for a, b in zip(lo, hi, strict=True)])))


def grid_same_time(values: Callable[[np.ndarray], np.ndarray], lo: np.ndarray,
                   hi: np.ndarray, seconds: float, sense: int = 1) -> tuple[float, int]:
    """Best value over nested grids (2^k + 1 points per axis, k = 1, 2, ...) evaluated
    until ``seconds`` of wall time are used; returns (best, points evaluated)."""
    t0 = time.perf_counter()
    best, count, k = -np.inf, 0, 1
    while time.perf_counter() - t0 < seconds:
        pts = _grid(lo, hi, 2 ** k + 1)
        for chunk in np.array_split(pts, max(1, len(pts) // 50_000)):
            v = values(chunk)
            if v.size:
                best = max(best, float(np.max(sense * v)))
            count += len(chunk)
            if time.perf_counter() - t0 >= seconds:
                break
        k += 1
    return sense * best, count


def _eigs(fun: ca.Function, n: int, lift: Callable[[np.ndarray], np.ndarray] | None = None
          ) -> Callable[[np.ndarray], np.ndarray]:
    def many(pts: np.ndarray) -> np.ndarray:
        full = lift(pts) if lift else pts
        m = np.asarray(fun.map(len(full))(full.T)).T.reshape(len(full), n, n)
        return np.linalg.eigvalsh(0.5 * (m + np.swapaxes(m, 1, 2)))

    return many


def _c1_values(robot) -> Callable[[np.ndarray], np.ndarray]:
    params = rpdr_params_from_robot(robot)
    lo, hi = D_PRIME

    def many(q: np.ndarray) -> np.ndarray:
        out = []
        for mode in (1, -1):
            qf, ok = rpdr_sigma_analytic(q, mode, params)
            qf = qf[ok]
            qf = qf[np.all((qf >= lo) & (qf <= hi), axis=1)]
            if len(qf):
                jac = np.asarray(robot.sym.psi_jac.map(len(qf))(qf.T)).T.reshape(-1, 4, 4)
                out.append(1.0 / np.linalg.svd(jac, compute_uv=False)[:, -1])
        return np.concatenate(out) if out else np.zeros(0)

    return many


def _c2_values(robot) -> Callable[[np.ndarray], np.ndarray]:
    """||B|| of the b_ij maxima over the points seen so far (running, per call)."""
    qf = ca.SX.sym("qf", 4)
    jac = robot.sym.psi_jac(qf)
    grads = ca.Function("grads", [qf], [ca.vertcat(*[ca.norm_2(ca.gradient(jac[i, j], qf))
                                                     for i in range(4) for j in range(4)])])
    seen = np.zeros(16)

    def many(pts: np.ndarray) -> np.ndarray:
        v = np.asarray(grads.map(len(pts))(pts.T)).reshape(16, -1)
        np.maximum(seen, v.max(axis=1), out=seen)
        return np.array([np.linalg.norm(seen.reshape(4, 4), 2)])

    return many


def _row(name: str, upper: float, attained: float, gap: float, status: str, t: float,
         grid_best: float, grid_pts: int, seed_value: str) -> str:
    better = "proof" if np.isfinite(upper) else "neither"
    return (f"{name:<14} {upper:>11.6g} {attained:>11.6g} {100 * gap:>7.3f}% {status:>9} "
            f"{t:>8.2f}s | {grid_best:>11.6g} {grid_pts:>10d}   unknown | {better:<6} "
            f"{seed_value}")


def _timed(fn: Callable[[], object], repeats: int) -> tuple[object, float]:
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn()
        times.append(time.perf_counter() - t0)
    return res, statistics.median(times)


# ------------------------------------------------------------------------- SCIP anchor
REL_GAP = 0.01  # every search, ours and SCIP's, in the quantity's own units
SCIP_SEED = 0  # randomization/randomseedshift


@dataclass(frozen=True)
class Ours:
    """One robocert result: ``bound`` is the proven upper (``sense`` "max") or lower ("min")
    bound, ``attained`` a value reached; ``time_s`` the median wall time (s)."""

    name: str
    sense: str
    bound: float
    attained: float
    gap: float
    time_s: float


@dataclass(frozen=True)
class Anchor:
    """SCIP on the same quantity, in its units: ``attained`` from SCIP's best point (feasible
    within SCIP's tolerance), ``bound`` from its dual bounds (not outward-rounded)."""

    attained: float
    bound: float
    status: str
    time_s: float  # wall time of building and solving every model, s
    formulation: str


def _solve_all(builds: list[Callable[[Any], None]], seconds: float, rel_gap: float,
               abs_gap: float = 0.0) -> tuple[list[Any], str, float]:
    """Build and solve the SCIP models in turn, each with an equal share of the time left
    of ``seconds``; returns the results, a status and the wall time (s)."""
    t0 = time.perf_counter()
    results = []
    for k, build in enumerate(builds):
        started = time.perf_counter()
        share = (seconds - (started - t0)) / (len(builds) - k)
        m = sm.new_model(share, rel_gap, abs_gap, seed=SCIP_SEED)
        build(m)
        results.append(sm.solve(m, started))
    closed = sum(r.status in ("optimal", "gaplimit") for r in results)
    status = results[0].status if len(results) == 1 else f"{closed}/{len(results)} closed"
    return results, status, time.perf_counter() - t0


def _spectral(m: np.ndarray) -> float:
    return float(np.linalg.norm(m, 2)) if np.isfinite(m).all() else float("inf")


def scip_c1(robot: Any, seconds: float) -> Anchor:
    """c1 = 1 / sqrt(s), s = min ||psi_q'(q') v||^2 over D', ||v|| = 1, phi(q') = 0."""
    gap_s = (1.0 + REL_GAP) ** 2 - 1.0  # SCIP's gap of s that gives REL_GAP on c1
    (r,), status, t = _solve_all(
        [lambda m: sm.min_sq_norm_image(m, robot.sym.psi_jac, *D_PRIME,
                                        constraints=robot.sym.phi)], seconds, gap_s)
    att = 1.0 / np.sqrt(r.primal) if 0.0 < r.primal < np.inf else float("nan")
    bound = 1.0 / np.sqrt(r.dual) if r.dual > 0.0 else float("inf")
    return Anchor(att, bound, status, t,
                  f"min t s.t. t >= ||psi_q'(q') v||^2, ||v||^2 = 1, v_0 >= 0, phi(q') = 0, "
                  f"q' in D', t >= 0; c1 = 1/sqrt(t); gap limit {100 * gap_s:.2f} % on t")


def scip_c2(robot: Any, seconds: float) -> Anchor:
    """b_ij^2 = max ||d[psi_q']_ij / dq'||^2 per entry over D' (the coordinates it depends
    on, as :func:`prove_b`), c2 = ||B||."""
    nf = robot.n_full
    entries, builds = [], []
    for i, j, var, f in b_entry_squares(robot):
        entries.append((i, j))
        builds.append(lambda m, f=f, var=var: sm.max_scalar(m, f, D_PRIME[0][var],
                                                             D_PRIME[1][var]))
    results, status, t = _solve_all(builds, seconds, REL_GAP)
    att, up = np.zeros((nf, nf)), np.zeros((nf, nf))
    for (i, j), r in zip(entries, results, strict=True):
        att[i, j] = np.sqrt(max(r.primal, 0.0))
        up[i, j] = np.sqrt(max(r.dual, 0.0))
    return Anchor(_spectral(att), _spectral(up), status, t,
                  f"per entry (i, j) of psi_q' with a non-zero gradient ({len(entries)}): "
                  "max t s.t. t <= ||d[psi_q']_ij/dq'||^2 over D' (coordinates it depends on); "
                  "c2 = ||sqrt(t_ij)||_2; gap limit 1 % per entry")


def scip_beta(robot: Any, variables: list[int], seconds: float) -> Anchor:
    """beta = max |v^T dg/dq(q) v| over ||v|| <= 1 and the joints dg/dq depends on."""
    q = robot.symbols.q
    f = ca.Function("dg", [ca.vertcat(*[q[k] for k in variables])], [robot.sym.dg(q)],
                    {"cse": True})
    lo, hi = serial_box(robot)
    (r,), status, t = _solve_all(
        [lambda m: sm.rayleigh(m, f, lo[variables], hi[variables], "absmax")], seconds,
        REL_GAP)
    return Anchor(r.primal, r.dual, status, t,
                  "max t s.t. t <= |v^T dg/dq(q) v| (non-zero rows), ||v||^2 <= 1, v_0 >= 0, "
                  f"q_{[k + 1 for k in variables]} in W; = max ||dg/dq||_2 (dg/dq symmetric)")


def scip_sigma(robot: Any, variables: tuple[int, ...], sense: str, seconds: float) -> Anchor:
    """sigma1 = min v^T D v over ||v|| = 1 (``sense`` "min"), sigma2 = max v^T D v over
    ||v|| <= 1 ("max"), D the reduced inertia matrix over the joints it depends on."""
    d, q = reduced_inertia(robot)
    f = ca.Function("D", [ca.vertcat(*[q[k] for k in variables])], [d], {"cse": True})
    lo, hi = serial_box(robot)
    var = list(variables)
    # SCIP's gap is relative to the smaller of its two values, ours to the attained one
    gap = REL_GAP / (1.0 - REL_GAP) if sense == "min" else REL_GAP
    (r,), status, t = _solve_all([lambda m: sm.rayleigh(m, f, lo[var], hi[var], sense)],
                                 seconds, gap)
    text = ("min t s.t. t >= v^T D(q) v, ||v||^2 = 1" if sense == "min" else
            "max t s.t. t <= v^T D(q) v, ||v||^2 <= 1")
    return Anchor(r.primal, r.dual, status, t,
                  f"{text}, v_0 >= 0, q_{[k + 1 for k in variables]} in W (reduced D); "
                  f"gap limit {100 * gap:.2f} %")


def scip_gamma(robot: Any, maxima: Any, seconds: float) -> Anchor:
    """c_bar_ijk = max |c_ijk| per symbol searched by :func:`prove_gamma` (same joints, same
    absolute tolerance), gamma = ||P_bar|| (eq. 2.26)."""
    chris, q = reduced_christoffel(robot)
    n = robot.n
    lo, hi = maxima.box
    keys, builds = [], []
    for key, var in sorted(maxima.variables.items()):
        i, j, k = key
        var = list(var)
        f = ca.Function(f"c_{i + 1}{j + 1}{k + 1}", [ca.vertcat(*[q[v] for v in var])],
                        [chris[i + n * j + n * n * k]], {"cse": True})
        keys.append(key)
        builds.append(lambda m, f=f, var=var: sm.max_abs(m, f, lo[var], hi[var]))
    results, status, t = _solve_all(builds, seconds, REL_GAP, abs_gap=maxima.abs_gap)
    att, up = np.zeros((n, n, n)), np.zeros((n, n, n))
    for (i, j, k), r in zip(keys, results, strict=True):
        att[i, j, k] = att[j, i, k] = max(r.primal, 0.0)
        up[i, j, k] = up[j, i, k] = r.dual

    def gamma(c: np.ndarray) -> float:
        return _spectral(np.sqrt(np.einsum("iba->ab", c ** 2)))

    return Anchor(gamma(att), gamma(up), status, t,
                  f"per symbol c_ijk (i <= j) robocert searched ({len(keys)}): max t s.t. "
                  "t <= |c_ijk(q)|, t >= 0, over the joints it depends on; gap limits 1 % and "
                  f"{maxima.abs_gap:.3g} absolute; gamma = ||P_bar|| of the t_ijk")


def _anchor_row(o: Ours, a: Anchor, tol: float = 1e-5) -> str:
    """Both results side by side; they agree when neither attained value lies beyond the
    other's bound (relative ``tol``: SCIP's points satisfy equations to 1e-6)."""
    s = 1.0 if o.sense == "max" else -1.0
    slack = tol * abs(o.attained)
    if not np.isfinite(a.attained):
        agree = "no point"
    else:
        ok = s * a.attained <= s * o.bound + slack and s * o.attained <= s * a.bound + slack
        agree = "yes" if ok else "NO"
    gap = s * (a.bound - a.attained) / abs(a.attained) if a.attained else float("inf")
    diff = (a.attained - o.attained) / abs(o.attained)
    return (f"{o.name:<12} {o.bound:>11.6g} {o.attained:>11.6g} {100 * o.gap:>7.3f}% "
            f"{o.time_s:>8.2f}s | {a.attained:>11.6g} {a.bound:>11.6g} {100 * gap:>8.3f}% "
            f"{a.status:>14} {a.time_s:>8.2f}s | {agree:>8} {diff:>+10.2e}")


Pairs = list[tuple[Ours, Anchor]]


def _anchor(pairs: Pairs, ours: Ours, run: Callable[[], Anchor]) -> None:
    """SCIP on a quantity right after robocert's search (so both meet a similar machine
    load), when pyscipopt is installed."""
    if SCIP:
        pairs.append((ours, run()))


def anchor_table(pairs: Pairs) -> None:
    """Print both solvers' results side by side, and the problems SCIP solved."""
    print(f"\nAnchor: {sm.version()}, random seed shift {SCIP_SEED}; robocert time: median "
          "of the repeats, SCIP: one run (building the models included), right after ours")
    print(f"{'quantity':<12} {'proven':>11} {'attained':>11} {'gap':>8} {'time':>9} | "
          f"{'SCIP att.':>11} {'SCIP bound':>11} {'gap':>9} {'status':>14} {'time':>9} | "
          f"{'agree':>8} {'d attained':>10}")
    for ours, a in pairs:
        print(_anchor_row(ours, a))
    print("SCIP solves (t the epigraph variable of its linear objective; v a unit vector, "
          "its sign fixed by v_0 >= 0; a proven column is a lower bound for sigma1):")
    print("\n".join(f"  {ours.name}: {a.formulation}" for ours, a in pairs))
    print("SCIP's bounds come from floating-point LP relaxations with a feasibility tolerance "
          "of 1e-6 and are not outward-rounded: only robocert's proven bounds may be used in a "
          "certificate.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None, help="robocert runs per quantity "
                    "(median time; default 3, 1 with --quick)")
    ap.add_argument("--full", action="store_true", help="also the full PUMA 560 certificate")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--christoffel-boxes", type=int, default=60_000)
    ap.add_argument("--scip-time", type=float, default=None, help="SCIP time limit per "
                    "quantity, s (default 300, 30 with --quick)")
    ap.add_argument("--quick", action="store_true", help="short runs: one repeat, 30 s SCIP")
    args = ap.parse_args()
    repeats = args.repeats or (1 if args.quick else 3)
    scip_time = args.scip_time or (30.0 if args.quick else 300.0)
    print(f"{'quantity':<14} {'upper':>11} {'attained':>11} {'gap':>8} {'status':>9} "
          f"{'time':>9} | {'grid best':>11} {'grid pts':>10} {'grid gap':>9} | smaller "
          "proven gap, seed")
    pairs: Pairs = []
    rpdr = load_robot(ROBOTS / "rpdr.toml", compiled=False)
    r, t = _timed(lambda: prove_c1(rpdr, D_PRIME, rel_gap=REL_GAP), repeats)
    best, pts = grid_same_time(_c1_values(rpdr), D_PRIME[0][:2], D_PRIME[1][:2], t)
    print(_row("RPDR c1", r.upper, r.attained, r.gap, r.status, t, best, pts, "5.7"))
    _anchor(pairs, Ours("RPDR c1", "max", r.upper, r.attained, r.gap, t),
            lambda: scip_c1(rpdr, scip_time))
    b, t = _timed(lambda: prove_b(rpdr, D_PRIME, rel_gap=REL_GAP), repeats)
    best, pts = grid_same_time(_c2_values(rpdr), *D_PRIME, t)
    c2 = b.c2
    print(_row("RPDR c2", c2.upper, c2.attained, c2.gap, c2.status, t, best, pts, "1.17"))
    _anchor(pairs, Ours("RPDR c2", "max", c2.upper, c2.attained, c2.gap, t),
            lambda: scip_c2(rpdr, scip_time))
    puma = load_robot(ROBOTS / "puma560.toml", compiled=False)
    lo, hi = serial_box(puma)
    r, t = _timed(lambda: prove_hessian_norm(puma, rel_gap=REL_GAP), repeats)
    sub = list(r.variables)

    def lift(p: np.ndarray) -> np.ndarray:
        full = np.zeros((len(p), 6))
        full[:, sub] = p
        return full

    dg = _eigs(puma.sym.dg, 6, lift)
    best, pts = grid_same_time(lambda p: np.abs(dg(p)).max(axis=1), lo[sub], hi[sub], t)
    print(_row("PUMA beta", r.upper, r.attained, r.gap, r.status, t, best, pts,
               "47.92 (Lemma 3.5 formula)"))
    _anchor(pairs, Ours("PUMA beta", "max", r.upper, r.attained, r.gap, t),
            lambda: scip_beta(puma, sub, scip_time))
    if args.full:
        _full_certificate(puma, args.processes, args.christoffel_boxes, t, scip_time, pairs)
    if SCIP:
        anchor_table(pairs)
    else:
        print("\npyscipopt is not installed: no SCIP anchor (pip install -e '.[bench]')")


def _full_certificate(puma: Any, processes: int, christoffel_boxes: int, t_beta: float,
                      scip_time: float, pairs: Pairs) -> None:
    """The rest of the PUMA 560 certificate: sigma1, sigma2 and gamma against the grid, and
    SCIP on each (``scip_time`` s per quantity)."""
    lo, hi = serial_box(puma)
    t0 = time.perf_counter()
    eig = prove_inertia_eigs(puma, rel_gap=REL_GAP)
    t_eig = time.perf_counter() - t0
    d_eigs = _eigs(puma.sym.D, 6)
    s1, s2 = eig.sigma1, eig.sigma2
    half = t_eig / 2
    best, pts = grid_same_time(lambda p: d_eigs(p)[:, 0], lo, hi, half, sense=-1)
    print(_row("PUMA sigma1", s1.lower, s1.attained, s1.gap, s1.status, half, best, pts,
               "(lower bound)"))
    best, pts = grid_same_time(lambda p: d_eigs(p)[:, -1], lo, hi, half)
    print(_row("PUMA sigma2", s2.upper, s2.attained, s2.gap, s2.status, half, best, pts, ""))
    _anchor(pairs, Ours("PUMA sigma1", "min", s1.lower, s1.attained, s1.gap, s1.time_s),
            lambda: scip_sigma(puma, s1.variables, "min", scip_time))
    _anchor(pairs, Ours("PUMA sigma2", "max", s2.upper, s2.attained, s2.gap, s2.time_s),
            lambda: scip_sigma(puma, s2.variables, "max", scip_time))
    t0 = time.perf_counter()
    gamma = prove_gamma(puma, rel_gap=REL_GAP, processes=processes,
                        max_boxes=christoffel_boxes)
    t_gamma = time.perf_counter() - t0
    m = gamma.maxima
    print(f"{'PUMA gamma':<14} {gamma.upper:>11.6g} {gamma.attained:>11.6g} "
          f"{100 * gamma.gap:>7.3f}% {gamma.status:>9} {t_gamma:>8.2f}s | attained = "
          f"||P_bar|| of the attained Christoffel maxima; {len(m.variables)} symbols searched, "
          f"{sum(s == 'structural zero' for s in m.symbol_status.values())} structural zeros,"
          f" {sum(s == 'budget' for s in m.symbol_status.values())} at budget")
    total = t_eig + t_gamma + t_beta
    print(f"full PUMA certificate (sigma1, sigma2, gamma, beta proven): {total:.1f} s")
    _anchor(pairs, Ours("PUMA gamma", "max", gamma.upper, gamma.attained, gamma.gap, t_gamma),
            lambda: scip_gamma(puma, m, scip_time))


if __name__ == "__main__":
    main()
