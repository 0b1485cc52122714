"""Time per sigma(q) solve for the RPDR: eq. 5.3 (m fixed steps) and Newton (m steps).

Tiers, side by side (median over repeated runs of the time per solve):
  numpy        - dynamics.sigma with phi/psi_q' evaluated by compiled FastFunctions
  numpy (cf)   - pure numpy with the printed closed forms (4.15), (4.17)
  CasADi call  - the unrolled solver Function called with numpy arguments
  C via Python - the generated C through a FunctionBuffer (RealtimeSolver.step)
  C loop       - the generated C in a tight C loop (dynamics.realtime.c_loop_benchmark)
Every solve is warm-started from the previous one along a path in the region D,
as in a controller (section 5.5 of the Gunawardana thesis).

Run: python -m benchmarks.sigma [--m 8] [--solves 2000] [--repeats 7]
(or python benchmarks/sigma.py) from the repository root.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    # run as a file: the repository root, not benchmarks/, must come first on the path
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np

from dynamics import load_robot, realtime
from dynamics.backend import compiler_available
from dynamics.rpdr import TABLE_4_1, rpdr_phi, rpdr_psi_jac
from dynamics.sigma import fixed_matrix_iteration, psi_jac_inverse, psibar

RPDR = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"


def _median_per_solve(run, qs: np.ndarray, start: np.ndarray, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(qs, start)
        times.append((time.perf_counter() - t0) / len(qs))
    return float(np.median(times))


def _block_inv(jac: np.ndarray) -> np.ndarray:
    p_inv = np.linalg.inv(jac[:2, 2:])
    inv = np.zeros((4, 4))
    inv[:2, 2:] = np.eye(2)
    inv[2:, :2] = p_inv
    inv[2:, 2:] = -p_inv @ jac[:2, :2]
    return inv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--m", type=int, default=8)
    parser.add_argument("--solves", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--c-calls", type=int, default=500_000)
    args = parser.parse_args()
    m = args.m
    robot = load_robot(RPDR)
    step = 1e-3                                           # rad between solves
    s = np.arange(args.solves) * step
    qs = np.radians([-120.0, -130.0]) + 0.4 * np.column_stack([np.sin(s), np.sin(1.3 * s)])
    start = robot.sigma(qs[0]).q_full
    p = TABLE_4_1
    funcs = {"iteration": realtime.sigma_iteration_function(robot, m),
             "newton": realtime.sigma_newton_function(robot, m)}

    def np_iteration(path, qf):
        for q in path:
            qf = fixed_matrix_iteration(robot, q, qf, m).q_full

    def np_newton(path, qf):
        for q in path:
            for _ in range(m):
                qf = qf - psi_jac_inverse(robot, qf) @ psibar(robot, qf, q)

    def cf_iteration(path, qf):
        for q in path:
            inv = _block_inv(rpdr_psi_jac(qf, p))
            qf = qf.copy()
            for _ in range(m):
                qf -= inv @ np.concatenate([rpdr_phi(qf, p), qf[:2] - q])

    def cf_newton(path, qf):
        for q in path:
            for _ in range(m):
                qf = qf - _block_inv(rpdr_psi_jac(qf, p)) @ np.concatenate([rpdr_phi(qf, p),
                                                                            qf[:2] - q])

    rows = []
    for name, np_run, cf_run in (("iteration", np_iteration, cf_iteration),
                                 ("newton", np_newton, cf_newton)):
        f = funcs[name]

        def ca_run(path, qf, f=f):
            for q in path:
                qf = np.asarray(f(q, qf)[0]).ravel()

        solver = realtime.RealtimeSolver(f)

        def c_run(path, qf, solver=solver):
            solver.reset(qf)
            for q in path:
                solver.step(q)

        short = qs[: max(50, len(qs) // 10)]
        res = {"numpy": _median_per_solve(np_run, short, start, args.repeats),
               "numpy (cf)": _median_per_solve(cf_run, short, start, args.repeats),
               "CasADi call": _median_per_solve(ca_run, short, start, args.repeats),
               "C via Python": _median_per_solve(c_run, qs, start, args.repeats)}
        if compiler_available() is not None:
            q_mid = np.radians([-120.0, -130.0])
            dq = np.array([2e-4, 1.5e-4])
            first = robot.sigma(q_mid - 512 * dq).q_full
            loop = realtime.c_loop_benchmark(f, q_mid, first, dq, calls=args.c_calls,
                                             repeats=args.repeats)
            res["C loop"] = float(np.median(loop))
        else:
            res["C loop"] = float("nan")
        rows.append((name, res, solver.is_compiled))
    cols = ["numpy", "numpy (cf)", "CasADi call", "C via Python", "C loop"]
    print(f"RPDR sigma solve, m = {m} steps, warm-started, median of {args.repeats} runs "
          "(microseconds per solve)")
    print(f"{'method':<12}" + "".join(f"{c:>15}" for c in cols))
    for name, res, compiled in rows:
        print(f"{name:<12}" + "".join(f"{res[c] * 1e6:>15.3f}" for c in cols)
              + ("" if compiled else "   (no C compiler: CasADi VM)"))


if __name__ == "__main__":
    main()
