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

Run: ``PYTHONPATH=. python benchmarks/global.py [--repeats 3] [--full] [--processes 2]``.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Callable
from pathlib import Path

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
from robocert.dynamics import load_robot
from robocert.dynamics.rpdr import rpdr_params_from_robot, rpdr_sigma_analytic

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--full", action="store_true", help="also the full PUMA 560 certificate")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--christoffel-boxes", type=int, default=60_000)
    args = ap.parse_args()
    print(f"{'quantity':<14} {'upper':>11} {'attained':>11} {'gap':>8} {'status':>9} "
          f"{'time':>9} | {'grid best':>11} {'grid pts':>10} {'grid gap':>9} | smaller "
          "proven gap, seed")
    rpdr = load_robot(ROBOTS / "rpdr.toml", compiled=False)
    r, t = _timed(lambda: prove_c1(rpdr, D_PRIME, rel_gap=0.01), args.repeats)
    best, pts = grid_same_time(_c1_values(rpdr), D_PRIME[0][:2], D_PRIME[1][:2], t)
    print(_row("RPDR c1", r.upper, r.attained, r.gap, r.status, t, best, pts, "5.7"))
    b, t = _timed(lambda: prove_b(rpdr, D_PRIME, rel_gap=0.01), args.repeats)
    best, pts = grid_same_time(_c2_values(rpdr), *D_PRIME, t)
    c2 = b.c2
    print(_row("RPDR c2", c2.upper, c2.attained, c2.gap, c2.status, t, best, pts, "1.17"))
    puma = load_robot(ROBOTS / "puma560.toml", compiled=False)
    lo, hi = serial_box(puma)
    r, t = _timed(lambda: prove_hessian_norm(puma, rel_gap=0.01), args.repeats)
    sub = list(r.variables)

    def lift(p: np.ndarray) -> np.ndarray:
        full = np.zeros((len(p), 6))
        full[:, sub] = p
        return full

    dg = _eigs(puma.sym.dg, 6, lift)
    best, pts = grid_same_time(lambda p: np.abs(dg(p)).max(axis=1), lo[sub], hi[sub], t)
    print(_row("PUMA beta", r.upper, r.attained, r.gap, r.status, t, best, pts,
               "47.92 (Lemma 3.5 formula)"))
    if not args.full:
        return
    t0 = time.perf_counter()
    eig = prove_inertia_eigs(puma, rel_gap=0.01)
    t_eig = time.perf_counter() - t0
    t0 = time.perf_counter()
    gamma = prove_gamma(puma, rel_gap=0.01, processes=args.processes,
                        max_boxes=args.christoffel_boxes)
    t_gamma = time.perf_counter() - t0
    d_eigs = _eigs(puma.sym.D, 6)
    s1, s2 = eig.sigma1, eig.sigma2
    half = t_eig / 2
    best, pts = grid_same_time(lambda p: d_eigs(p)[:, 0], lo, hi, half, sense=-1)
    print(_row("PUMA sigma1", s1.lower, s1.attained, s1.gap, s1.status, half, best, pts,
               "(lower bound)"))
    best, pts = grid_same_time(lambda p: d_eigs(p)[:, -1], lo, hi, half)
    print(_row("PUMA sigma2", s2.upper, s2.attained, s2.gap, s2.status, half, best, pts, ""))
    m = gamma.maxima
    print(f"{'PUMA gamma':<14} {gamma.upper:>11.6g} {gamma.attained:>11.6g} "
          f"{100 * gamma.gap:>7.3f}% {gamma.status:>9} {t_gamma:>8.2f}s | attained = "
          f"||P_bar|| of the attained Christoffel maxima; {len(m.variables)} symbols searched, "
          f"{sum(s == 'structural zero' for s in m.symbol_status.values())} structural zeros,"
          f" {sum(s == 'budget' for s in m.symbol_status.values())} at budget")
    total = t_eig + t_gamma + t
    print(f"full PUMA certificate (sigma1, sigma2, gamma, beta proven): {total:.1f} s")


if __name__ == "__main__":
    main()
