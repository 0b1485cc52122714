"""Benchmark: the domain certificate against dense grids (RPDR and Delta).

RPDR: c1 of the domain certificate by optimisation against a dense grid.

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

Delta (examples/robots/delta.toml, the D' of examples/tasks/delta_pick.toml, n' = 9): the
proven certificate with ``cover = "actuated"`` (c1 and c2 by branch and bound over cells
of the three shoulders, other branches excluded by
:mod:`robocert.certifier.branch_exclusion`), its wall time, and beside it a dense grid of
the shoulders (sigma by Newton continuation slice by slice, the points with their passive
part in D' kept) of the same wall time: its largest ``||psi_q'^{-1}||`` and ``||B||`` of
the largest gradient norms are sampled values only (lower bounds, no proof).

Measured on this machine (2 cores, other work running): the certificate in 174 s
(covering 1.5 s, c1 50 s, c2 122 s), all proven: c1 4.06647 (attained 3.98979, gap
1.92 %), c2 within r'_0 + e of the manifold 3.70818 (3.64529, 1.73 %), c2 over D' 3.61928
(3.54967, 1.96 %), no other branch in D' (65 175 sub-boxes over 5 021 cells); the dense
grid 172^3 (2.44e6 points in D') in 184 s: c1 3.99207 and c2 over D' 3.55835, below the
proven bounds and above the certificate's attained values (its true gaps are smaller).

Run from the repository root: ``python benchmarks/domain.py [repeats] [--no-rpdr]
[--no-delta]``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

if __name__ == "__main__":  # run as a script: import the packages of the repository root
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from robocert.certifier.actuated_b import gradient_norms  # noqa: E402
from robocert.certifier.branch_inverse import PsiEnclosure  # noqa: E402
from robocert.certifier.domain import Box, DomainSpec, c1_attained, certify_domain  # noqa: E402
from robocert.certifier.manifold import inverse_norms, sample_manifold  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402
from robocert.dynamics.sigma import newton_batch  # noqa: E402
from robocert.tasks import load_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "examples" / "robots" / "rpdr.toml"
DELTA_TASK = ROOT / "examples" / "tasks" / "delta_pick.toml"
#: Points per shoulder of the pilot grid that times the dense grid of the Delta.
PILOT = 61
#: Points per evaluation of the norms on the dense grid.
CHUNK = 2048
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


def rpdr(repeats: int) -> None:
    """The RPDR table: covering + IPOPT against dense grids, medians of ``repeats``."""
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


def _dense_shoulders(robot, spec: DomainSpec, n_grid: int, psi: PsiEnclosure
                     ) -> tuple[float, float, int]:
    """Largest ||psi_q'^{-1}|| and ||B|| (entrywise largest gradient norms) on an
    ``n_grid^3`` grid of the shoulders, sigma by Newton continued slice by slice along
    q_1 from the closed form on the first slice; points with the passive part in D'."""
    lo, hi = spec.lower, spec.upper
    axes = [np.linspace(lo[k], hi[k], n_grid) for k in range(3)]
    q23 = np.array(np.meshgrid(axes[1], axes[2], indexing="ij")).reshape(2, -1).T
    prev = np.array([robot.sigma(np.concatenate([[axes[0][0]], q]), method="analytic").q_full
                     for q in q23])
    c1, b, kept = 0.0, np.zeros((robot.n_full, robot.n_full)), 0
    for q1 in axes[0]:
        q = np.hstack([np.full((len(q23), 1), q1), q23])
        start = prev.copy()
        start[:, :3] = q
        res = newton_batch(robot, q, start, tol=1e-12, max_iter=30)
        prev = np.where(res.converged[:, None], res.q_full, prev)
        pts = res.q_full[res.converged]
        pts = pts[np.all((pts[:, 3:] >= lo[3:]) & (pts[:, 3:] <= hi[3:]), axis=1)]
        kept += len(pts)
        for i in range(0, len(pts), CHUNK):   # chunks: the time per point stays constant
            c1 = max(c1, float(inverse_norms(robot, pts[i:i + CHUNK]).max()))
            b = np.maximum(b, gradient_norms(psi, pts[i:i + CHUNK]).max(axis=0))
    return c1, float(np.linalg.norm(b, 2)), kept


def delta() -> None:
    """The Delta certificate of delta_pick.toml beside a dense grid of equal wall time."""
    task = load_task(DELTA_TASK)
    robot = load_robot(task.robot_path)
    spec = DomainSpec.from_task(task, robot)
    t0 = time.perf_counter()
    cert = certify_domain(robot, spec)
    t_cert = time.perf_counter() - t0
    psi = PsiEnclosure(robot)
    # the grid of equal wall time, from the time per point of a pilot grid
    t1 = time.perf_counter()
    _dense_shoulders(robot, spec, PILOT, psi)
    per_point = (time.perf_counter() - t1) / PILOT ** 3
    n_grid = max(PILOT, int((t_cert / per_point) ** (1.0 / 3.0)))
    t1 = time.perf_counter()
    c1_grid, c2_grid, kept = _dense_shoulders(robot, spec, n_grid, psi)
    t_grid = time.perf_counter() - t1
    parts = ", ".join(f"{k} {v:.1f} s" for k, v in cert.timings.items())
    c1, c2, c2d = cert.c1, cert.c2, cert.c2_domain
    grid_label = f"dense grid {n_grid}^3 ({kept} points in D')"
    print(f"\nDelta, D' of {DELTA_TASK.name} (cover = 'actuated', gap {spec.rel_gap:g})")
    print(f"{'method':<34} {'quantity':<30} {'upper':>9} {'attained':>9} {'gap':>7} "
          f"{'wall s':>8}")
    for name, b in (("c1", c1), ("c2 (within r'_0 + e)", c2), ("c2 over D'", c2d)):
        up = f"{b.upper:9.5f}" if b.upper is not None else f"{'-':>9}"
        print(f"{'certificate (proven ' + str(b.proven) + ')':<34} {name:<30} {up} "
              f"{b.attained:9.5f} {100 * b.gap:6.2f}% {t_cert:8.1f}")
    print(f"{grid_label:<34} {'c1 (sampled)':<30} {'':>9} {c1_grid:9.5f} {'':>7} "
          f"{t_grid:8.1f}")
    print(f"{grid_label:<34} {'c2 over D' + chr(39) + ' (sampled)':<30} {'':>9} "
          f"{c2_grid:9.5f} {'':>7} {t_grid:8.1f}")
    print(f"stages: {parts}")
    for name, b in (("c1", c1), ("c2", c2), ("c2 over D'", c2d)):
        print(f"{name}: {b.status}")


def main(argv: list[str]) -> None:
    args = [a for a in argv if not a.startswith("--")]
    if "--no-rpdr" not in argv:
        rpdr(int(args[0]) if args else 5)
    if "--no-delta" not in argv:
        delta()


if __name__ == "__main__":
    main(sys.argv[1:])
