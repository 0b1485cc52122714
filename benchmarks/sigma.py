"""Time per sigma(q) solve for the RPDR and the Delta: eq. 5.3 (m fixed steps) and Newton
(m steps).

Tiers, side by side (median over repeated runs of the time per solve):
  numpy        - robocert.dynamics.sigma with phi/psi_q' evaluated by compiled FastFunctions
  numpy (cf)   - pure numpy with the printed closed forms (4.15), (4.17)
  CasADi call  - the unrolled solver Function called with numpy arguments
  C via Python - the generated C through a FunctionBuffer (RealtimeSolver.step)
  C loop       - the generated C in a tight C loop (robocert.dynamics.realtime.c_loop_benchmark)
Every solve is warm-started from the previous one along a path in the region D,
as in a controller (section 5.5 of the Gunawardana thesis).

The spatial Delta (examples/robots/delta.toml, n = 3, n' = 9) gets the same tiers
except "numpy (cf)"; its closed form (the three-sphere intersection,
robocert.dynamics.delta) is timed on its own below the table. Its path moves all
three shoulders around (25, 35, 45) deg; the C loop of its iteration (5.3) is checked
against the target of 1 us per solve.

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

from robocert.dynamics import load_robot, realtime
from robocert.dynamics.backend import compiler_available
from robocert.dynamics.delta import MODES, delta_params_from_robot, delta_sigma_analytic
from robocert.dynamics.rpdr import TABLE_4_1, rpdr_phi, rpdr_psi_jac
from robocert.dynamics.sigma import fixed_matrix_iteration, psi_jac_inverse, psibar

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
RPDR = ROBOTS / "rpdr.toml"
DELTA = ROBOTS / "delta.toml"
COLUMNS = ["numpy", "numpy (cf)", "CasADi call", "C via Python", "C loop"]
#: Target time of one Delta solve by the iteration (5.3) in the C loop (s).
DELTA_TARGET_S = 1e-6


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


def _tiers(robot, qs: np.ndarray, start: np.ndarray, q_mid: np.ndarray, dq: np.ndarray,
           args: argparse.Namespace, cf_runs: dict | None = None) -> list[tuple]:
    """Time per solve of eq. 5.3 and of Newton (m steps each) in every tier."""
    m = args.m
    funcs = {"iteration": realtime.sigma_iteration_function(robot, m),
             "newton": realtime.sigma_newton_function(robot, m)}

    def np_iteration(path, qf):
        for q in path:
            qf = fixed_matrix_iteration(robot, q, qf, m).q_full

    def np_newton(path, qf):
        for q in path:
            for _ in range(m):
                qf = qf - psi_jac_inverse(robot, qf) @ psibar(robot, qf, q)

    rows = []
    for name, np_run in (("iteration", np_iteration), ("newton", np_newton)):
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
               "numpy (cf)": float("nan"),
               "CasADi call": _median_per_solve(ca_run, short, start, args.repeats),
               "C via Python": _median_per_solve(c_run, qs, start, args.repeats)}
        if cf_runs is not None:
            res["numpy (cf)"] = _median_per_solve(cf_runs[name], short, start, args.repeats)
        if compiler_available() is not None:
            first = robot.sigma(q_mid - 512 * dq).q_full
            loop = realtime.c_loop_benchmark(f, q_mid, first, dq, calls=args.c_calls,
                                             repeats=args.repeats)
            res["C loop"] = float(np.median(loop))
        else:
            res["C loop"] = float("nan")
        rows.append((name, res, solver.is_compiled))
    return rows


def _print(title: str, rows: list[tuple], columns: list[str]) -> None:
    print(title)
    print(f"{'method':<12}" + "".join(f"{c:>15}" for c in columns))
    for name, res, compiled in rows:
        print(f"{name:<12}" + "".join(f"{res[c] * 1e6:>15.3f}" for c in columns)
              + ("" if compiled else "   (no C compiler: CasADi VM)"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--m", type=int, default=8)
    parser.add_argument("--solves", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--c-calls", type=int, default=500_000)
    args = parser.parse_args()
    m = args.m
    step = 1e-3                                           # rad between solves
    s = np.arange(args.solves) * step
    p = TABLE_4_1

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

    robot = load_robot(RPDR)
    qs = np.radians([-120.0, -130.0]) + 0.4 * np.column_stack([np.sin(s), np.sin(1.3 * s)])
    rows = _tiers(robot, qs, robot.sigma(qs[0]).q_full, np.radians([-120.0, -130.0]),
                  np.array([2e-4, 1.5e-4]), args,
                  {"iteration": cf_iteration, "newton": cf_newton})
    _print(f"RPDR sigma solve, m = {m} steps, warm-started, median of {args.repeats} runs "
           "(microseconds per solve)", rows, COLUMNS)

    delta = load_robot(DELTA)
    centre = np.radians([25.0, 35.0, 45.0])
    qs = centre + 0.3 * np.column_stack([np.sin(s), np.sin(1.3 * s), np.sin(0.7 * s + 1.0)])
    rows = _tiers(delta, qs, delta.sigma(qs[0]).q_full, centre,
                  np.array([2e-4, 1.5e-4, -1e-4]), args)
    print()
    _print(f"Delta sigma solve, m = {m} steps, warm-started, median of {args.repeats} runs "
           "(microseconds per solve)", rows, [c for c in COLUMNS if c != "numpy (cf)"])
    loop = rows[0][1]["C loop"]
    if np.isfinite(loop):
        verdict = "met" if loop <= DELTA_TARGET_S else "NOT met"
        print(f"Delta iteration (5.3) in the C loop: {loop * 1e6:.3f} us per solve "
              f"({args.c_calls} calls per run; target <= {DELTA_TARGET_S * 1e6:g} us: "
              f"{verdict})")
    params, mode = delta_params_from_robot(delta), MODES[delta.assembly_mode]

    def closed_form(path, _qf):
        for q in path:
            delta_sigma_analytic(q, mode, params)

    short = qs[: max(50, len(qs) // 10)]
    t_cf = _median_per_solve(closed_form, short, qs[0], args.repeats)
    print(f"{'closed form':<12}{t_cf * 1e6:>15.3f}   (numpy, three-sphere intersection, "
          f"mode {delta.assembly_mode!r})")


if __name__ == "__main__":
    main()
