"""Proven serial bounds of random 3-5 joint robots: value, attained, gap and time per bound.

Run from the repository root: ``python benchmarks/proofs_at_scale.py [--robots 10]
[--seed 0] [--limit 60]``. Robot k is ``tests.random_serial.robot_from_seed(seed + k)``
(revolute and prismatic joints, skew axes, full inertia tensors). Each bound of the serial
certificate (:mod:`robocert.certifier.serial_certificate`; sigma1, sigma2, gamma or their
local c1, c2, c3 outside class BD, beta or c4 outside class BGJ) is computed with the
default :class:`~robocert.certifier.bounds.BoundOptions` and printed with its value, the
attained extreme, the gap, whether it is proven, the argument it came from, the boxes of its
branch and bound (of the search the value came from, else of the eigenvalue or Theorem 2.1
search) and its wall time (sigma1's time includes the two eigenvalue searches that
sigma2 reuses). A line is flagged FAIL when the bound is not proven, its gap exceeds
``--max-gap`` or the robot took longer than ``--limit`` seconds. Times are wall times on a
shared machine: compare them only as ratios within one run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robocert.certifier.bounds import (  # noqa: E402
    BetaBound,
    BoundContext,
    BoundOptions,
    C4Bound,
    GammaBound,
    Sigma1Bound,
    Sigma2Bound,
)
from robocert.certifier.classes import classify  # noqa: E402
from robocert.certifier.serial_certificate import LOCAL_NAMES  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402
from tests.random_serial import robot_from_seed, write_robot  # noqa: E402


def certify_timed(path: Path, options: BoundOptions) -> tuple[object, list[tuple]]:
    """(robot, rows): one row (name, result, seconds) per bound, in certificate order."""
    robot = load_robot(path, compiled=False)
    t0 = time.perf_counter()
    classes = classify(robot, seed=options.seed)
    ctx = BoundContext(robot, classes, options)
    rows = [("classes", None, time.perf_counter() - t0)]
    kinds = [Sigma1Bound(), Sigma2Bound(), GammaBound(), BetaBound()]
    if not classes.bgj:
        kinds.append(C4Bound())
    for bound in kinds:
        t = time.perf_counter()
        res = bound.compute(ctx)
        name = bound.name if classes.bd or bound.name not in LOCAL_NAMES \
            else LOCAL_NAMES[bound.name]
        rows.append((name, res, time.perf_counter() - t))
    return robot, rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=float, default=60.0, help="s per robot")
    ap.add_argument("--max-gap", type=float, default=0.02)
    args = ap.parse_args()
    options = BoundOptions()
    fails = 0
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.robots):
            seed = args.seed + k
            path = write_robot(robot_from_seed(seed), Path(tmp), f"arm{seed}")
            robot, rows = certify_timed(path, options)
            total = sum(r[2] for r in rows)
            slow = total > args.limit
            print(f"robot seed {seed}: {robot.n} joints {robot.joint_types}, "
                  f"{total:.1f} s{'  FAIL (time)' if slow else ''}")
            fails += slow
            for name, res, secs in rows[1:]:
                if res.value is None:
                    print(f"  {name:7s} no value ({res.method[:60]})  {secs:6.1f} s")
                    continue
                gap = res.gap if res.gap is not None else float("nan")
                bad = not res.proven or not gap <= args.max_gap
                fails += bad
                # the search the value came from, else the Theorem 2.1 / eigenvalue one
                src = res.details.get(res.details.get("value_from", ""))
                bnb = src if isinstance(src, dict) and "boxes_processed" in src else \
                    res.details.get("branch_and_bound", {})
                print(f"  {name:7s} value {res.value:.6g}  attained {res.attained:.6g}  "
                      f"gap {100 * gap:6.2f} %  proven {res.proven!s:5s}  "
                      f"from {res.details.get('value_from', '-'):22s} "
                      f"boxes {bnb.get('boxes_processed', '-')!s:>7s} "
                      f"bnb {bnb.get('status', '-'):9s} {secs:6.1f} s"
                      f"{'  FAIL' if bad else ''}")
    print(f"total {time.perf_counter() - t_all:.1f} s, {fails} failures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
