"""The matrix Bernstein bound of lambda_min(D) against the Taylor-vertex bound and a dense
sample, on the random arms whose sigma1 only the Bernstein form proves.

Run from the repository root: ``python benchmarks/bernstein.py [--seeds 2 3 8]
[--limit 60]``.  For each arm ``tests.random_serial.robot_from_seed(seed)``:

1. boxes of 0.8, 0.4, 0.1 and 0.05 rad (16 each, random centres within half a width of
   the sampled minimiser of lambda_min(D)): the median of each form's lower bound and of
   the least of 300 samples per box (the reference: a value reached, so every sound bound
   is below it), and the median time per box of each form;
2. the sigma1 search with each form (``rel_gap`` 1 %, ``--limit`` seconds): its proven
   bound, status, boxes and time.

Times are wall times on a shared machine: compare them only as ratios within one run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robocert.certifier.globalopt import global_min  # noqa: E402
from robocert.certifier.interval import IntervalFunction  # noqa: E402
from robocert.certifier.proven.enclosures import FORMS  # noqa: E402
from robocert.certifier.proven.reduction import _matrix_problem, serial_box  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402
from tests.random_serial import robot_from_seed, write_robot  # noqa: E402

_FORMS = ("sym_eig_lower_bernstein", "sym_eig_lower_taylor2_trig")


def _lam_min(f, pts: np.ndarray) -> np.ndarray:
    mats = np.asarray(f.map(len(pts))(pts.T)).T.reshape(len(pts), *f.size_out(0))
    return np.linalg.eigvalsh(mats)[:, 0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[2, 3, 8])
    ap.add_argument("--limit", type=float, default=60.0, help="s per search")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            robot = load_robot(write_robot(robot_from_seed(seed), Path(tmp), f"arm{seed}"),
                               compiled=False)
            f, variables = _matrix_problem(robot, "D")
            lo, hi = serial_box(robot)
            box = (lo[variables], hi[variables])
            pts = rng.uniform(box[0], box[1], (200_000, len(variables)))
            lam = _lam_min(f, pts)
            centre = pts[lam.argmin()]
            itv = IntervalFunction(f)
            bound = {name: FORMS[name].bounder(itv) for name in _FORMS}
            print(f"arm seed {seed} ({robot.joint_types}), D over {len(variables)} joints, "
                  f"sampled min lambda_min {lam.min():.6g}")
            for width in (0.8, 0.4, 0.1, 0.05):
                c = centre + rng.uniform(-width / 2, width / 2, (16, centre.size))
                bl, bh = np.maximum(c - width / 2, box[0]), np.minimum(c + width / 2, box[1])
                s = rng.uniform(0, 1, (16, 300, centre.size))
                ref = _lam_min(f, (bl[:, None] + s * (bh - bl)[:, None]).reshape(-1, centre.size))
                row = [f"  {width:4.2f} rad: samples {np.median(ref.reshape(16, -1).min(1)):.5f}"]
                for name in _FORMS:
                    t = time.perf_counter()
                    val = bound[name](bl, bh)
                    ms = 1e3 * (time.perf_counter() - t) / 16
                    row.append(f"{name.removeprefix('sym_eig_lower_')} {np.median(val):.5f} "
                               f"({ms:.2f} ms/box)")
                print("; ".join(row))
            for name in _FORMS:
                res = global_min(None, box, upper_bound=FORMS[name].bounder(itv),
                                 evaluate=lambda x, f=f: float(np.linalg.eigvalsh(
                                     np.asarray(f(x)))[0]),
                                 rel_gap=0.01, max_boxes=200_000, max_time_s=args.limit)
                print(f"  search {name.removeprefix('sym_eig_lower_'):12s} proven "
                      f"{min(res.upper, res.attained):.6g} attained {res.attained:.6g} "
                      f"gap {100 * res.gap:.2f} % {res.status} {res.boxes_processed} boxes "
                      f"{res.time_s:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
