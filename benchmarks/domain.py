"""Benchmark: c1 of the domain certificate by optimisation against a dense grid.

For each box, the optimisation (a covering of the manifold on a 41-point grid of the
actuated coordinates followed by seeded multi-start IPOPT on the smooth problem of
:func:`robocert.certifier.domain.c1_attained`) is timed against dense grids of the manifold
(:func:`robocert.certifier.manifold.sample_manifold`), refined by doubling until the grid's best
``||psi_q'^{-1}||`` reaches the optimisation's attained c1 (relative 1e-6) or the grid
gets too large. Medians over repeats, in the same run. Boxes (degrees):

* ``seed 5.7``: the box of section 5.7 of the Gunawardana thesis; the maximum sits at a
  corner of the actuated range, which every grid contains.
* ``face q3``: the same box with q3 <= 120 deg, so that the maximum lies where the edge
  q1 = -30 deg meets the face q3 = 120 deg (q2 = 191.29 deg), a point no grid of the
  actuated coordinates hits: grid points next to it have q3 > 120 and drop out, so the
  grid's best value stalls (measured: 6.33910 at 81^2, 161^2 and 321^2 points, 5e-4
  below the attained 6.34225; 321^2 takes 13 s).

Run from the repository root: ``python benchmarks/domain.py [repeats]``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

if __name__ == "__main__":  # run as a script: import the packages of the repository root
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from robocert.certifier.domain import Box, c1_attained  # noqa: E402
from robocert.certifier.manifold import sample_manifold  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402

ROBOT = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"
BOXES = {
    "seed 5.7": ([-30.0, 150.0, 95.0, -151.0], [30.0, 210.0, 151.0, -95.0]),
    "face q3": ([-30.0, 150.0, 95.0, -151.0], [30.0, 210.0, 120.0, -95.0]),
}


def _optimise(robot, box: Box) -> tuple[float, float]:
    t0 = time.perf_counter()
    sample = sample_manifold(robot, box.lower, box.upper, n_grid=41)
    att, _, _ = c1_attained(robot, box, sample, n_starts=8, seed=0)
    return att, time.perf_counter() - t0


def _grid(robot, box: Box, target: float, max_grid: int = 161) -> tuple[int, float, float]:
    t0 = time.perf_counter()
    n = 5
    best = -np.inf
    while n <= max_grid:
        sample = sample_manifold(robot, box.lower, box.upper, n_grid=n)
        best = float(sample.inv_norm.max())
        if best >= target * (1.0 - 1e-6):
            break
        if 2 * n - 1 > max_grid:
            break
        n = 2 * n - 1
    return n, best, time.perf_counter() - t0


def main(repeats: int = 5) -> None:
    robot = load_robot(ROBOT)
    print(f"{'box':<10} {'method':<34} {'c1 attained':>12} {'rel. gap':>9} {'median s':>9}")
    for name, (lo, hi) in BOXES.items():
        box = Box(np.radians(lo), np.radians(hi))
        opt = [_optimise(robot, box) for _ in range(repeats)]
        att = opt[0][0]
        grid = [_grid(robot, box, att) for _ in range(repeats)]
        n, best, _ = grid[0]
        reached = "reached" if best >= att * (1.0 - 1e-6) else "NOT reached"
        print(f"{name:<10} {'covering 41^2 + IPOPT (8 starts)':<34} {att:12.6f} {0.0:9.1e} "
              f"{statistics.median(t for _, t in opt):9.3f}")
        print(f"{name:<10} {f'dense grid {n}^2 ({reached})':<34} {best:12.6f} "
              f"{(att - best) / att:9.1e} {statistics.median(t for _, _, t in grid):9.3f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
