"""Wall time of the full PUMA 560 certificate against naive grid searches.

Run: ``python benchmarks/certify.py [--repeats 3]``. Prints the median wall time of
:func:`robocert.certifier.serial_certificate.certify_serial` (sigma1, sigma2, gamma, beta) with the
branch and bound of :mod:`robocert.certifier.proven` (default settings) and without it
(``branch_and_bound = false``), each bound's value, the argument that gave it and its gap,
and, for
max ||dg/dq|| and min / max eigenvalue of D, the time a tensor grid over the joints that
matter (q2..q5 for dg, q2..q6 for D) needs to reach the attained value of the certificate
(to 1e-4 relative), with the best value each grid found. A grid search reaches no proven
value: the comparison is about the attained extremes only. Last, the Frobenius bound of
gamma (:func:`robocert.certifier.bounds.gamma.frobenius_gamma`, the certificate's value)
beside Theorem 2.1's ||P_bar|| (the certificate's ``formula``), with its wall time.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from pathlib import Path

import numpy as np

from robocert.certifier.bounds import BoundOptions
from robocert.certifier.bounds.gamma import frobenius_gamma
from robocert.certifier.serial_certificate import certify_serial
from robocert.dynamics import load_robot

ROBOT = Path(__file__).resolve().parents[1] / "examples" / "robots" / "puma560.toml"


def grid_search(robot, name: str, dims: list[int], per_dim: int, reduce) -> float:
    axes = [np.linspace(-np.pi, np.pi, per_dim, endpoint=False) if k in dims else [0.0]
            for k in range(robot.n)]
    best = None
    pts = np.array(list(itertools.product(*axes)))
    for s in range(0, len(pts), 50000):
        mats = np.asarray(robot.fast(name).batch(pts[s:s + 50000])).reshape(-1, robot.n,
                                                                            robot.n)
        val = reduce(np.linalg.eigvalsh(mats))
        best = val if best is None else reduce(np.array([[best, val]]))
    return float(best)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.repeats < 1:
        raise SystemExit("--repeats must be >= 1")
    robot = load_robot(ROBOT)
    certify_serial(robot, BoundOptions(branch_and_bound=False))  # warm-up: compile once
    cert = None
    for bnb in (True, False):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            cert = certify_serial(robot, BoundOptions(branch_and_bound=bnb))
            times.append(time.perf_counter() - t0)
        print(f"full PUMA 560 certificate, branch_and_bound = {str(bnb).lower()}: median "
              f"{statistics.median(times):.2f} s over {args.repeats} runs")
        for name, bound in cert.bounds.items():
            print(f"  {name:<7} value {bound.value:.6g}  attained {bound.attained:.6g}  "
                  f"gap {100 * bound.gap:.3g} %  from {bound.details['value_from']}")
    assert cert is not None
    t0 = time.perf_counter()
    frob, _ = frobenius_gamma(robot)
    print(f"gamma: Theorem 2.1 {cert.gamma.formula:.6g}, Frobenius bound {frob:.6g} "
          f"({time.perf_counter() - t0:.2f} s), attained {cert.gamma.attained:.6g}")
    cases = [
        ("beta = max ||dg/dq||", "dg", [1, 2, 3, 4], cert.beta.attained,
         lambda lam: np.abs(lam).max(), +1),
        ("sigma2 = max lambda_max(D)", "D", [1, 2, 3, 4, 5], cert.sigma2.attained,
         lambda lam: lam[..., -1].max(), +1),
        ("sigma1 = min lambda_min(D)", "D", [1, 2, 3, 4, 5], cert.sigma1.attained,
         lambda lam: lam[..., 0].min(), -1),
    ]
    print(f"{'quantity':<28}{'certificate':>14}{'grid':>10}{'points':>10}{'best':>14}"
          f"{'time [s]':>10}")
    for label, name, dims, target, reduce, sense in cases:
        for per_dim in (6, 8, 12, 16, 20, 24, 32):
            if per_dim ** len(dims) > 3_000_000:
                break
            runs = []
            for _ in range(3):
                t0 = time.perf_counter()
                best = grid_search(robot, name, dims, per_dim, reduce)
                runs.append(time.perf_counter() - t0)
            elapsed = statistics.median(runs)
            print(f"{label:<28}{target:>14.6f}{per_dim:>8}^{len(dims)}"
                  f"{per_dim ** len(dims):>10}{best:>14.6f}{elapsed:>10.3f}")
            if sense * (best - target) >= -1e-4 * abs(target):
                break


if __name__ == "__main__":
    main()
