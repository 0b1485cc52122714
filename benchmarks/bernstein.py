"""The matrix Bernstein bound of lambda_min(D) against the Taylor-vertex bound and a dense
sample, on the random arms whose sigma1 only the Bernstein form proves; the vector
Bernstein bound of the Coriolis torque against its centred form and a dense sample; the
matrix Bernstein bound of ||dg/dq|| (the beta search's form) against the centred one.

Run from the repository root: ``python benchmarks/bernstein.py [--seeds 2 3 8]
[--limit 60] [--torque 4 5 9] [--beta examples/robots/panda_overlay.toml]`` (an empty
``--seeds`` or ``--torque`` skips its part).  For each arm
``tests.random_serial.robot_from_seed(seed)``:

1. boxes of 0.8, 0.4, 0.1 and 0.05 rad (16 each, random centres within half a width of
   the sampled minimiser of lambda_min(D)): the median of each form's lower bound and of
   the least of 300 samples per box (the reference: a value reached, so every sound bound
   is below it), and the median time per box of each form;
2. the sigma1 search with each form (``rel_gap`` 1 %, ``--limit`` seconds): its proven
   bound, status, boxes and time;
3. for each arm of ``--torque`` (default 4, 5, 9), the Coriolis torque at unit speed
   h = C(q, x) x of :mod:`robocert.certifier.proven.torque` on boxes of 0.4 and 0.1 rad
   (16 each, random centres in its search box): the median of the vector Bernstein
   bound, of the centred form's and of the largest of 300 sampled norms per box, and the
   median time per box of each (the samples through the compiled CasADi map; the
   reference: the cost of looking at 300 points);
4. for each robot file of ``--beta``, dg/dq on boxes of 1.0, 0.4 and 0.1 rad (16 each,
   random centres in the joint box): the median ratio of the Bernstein norm bound
   (``HESSIAN_FORM``) and of the centred one to the largest of 300 sampled ||dg/dq||
   per box, and the median time per box of each; then the beta search with each form
   (``rel_gap`` 1 %, ``--limit`` seconds, the same split and no incumbent).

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

from robocert.certifier.globalopt import global_max, global_min  # noqa: E402
from robocert.certifier.interval import IntervalFunction  # noqa: E402
from robocert.certifier.proven.enclosures import FORMS  # noqa: E402
from robocert.certifier.proven.inertia_gravity import (  # noqa: E402
    HESSIAN_FORM,
    bernstein_first,
    jacobian_smear,
)
from robocert.certifier.proven.reduction import _matrix_problem, serial_box  # noqa: E402
from robocert.certifier.proven.torque import coriolis_torque, torque_root  # noqa: E402
from robocert.certifier.proven.trig_poly import trig_structure, trig_terms  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402
from tests.random_serial import robot_from_seed, write_robot  # noqa: E402

_FORMS = ("sym_eig_lower_bernstein", "sym_eig_lower_taylor2_trig")


def _matrices(f, pts: np.ndarray) -> np.ndarray:
    """The matrix values (len(pts), rows, columns) of f at the points (rows of ``pts``)."""
    return np.asarray(f.map(len(pts))(pts.T)).T.reshape(len(pts), *f.size_out(0))


def _lam_min(f, pts: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh(_matrices(f, pts))[:, 0]


def _samples(bl: np.ndarray, bh: np.ndarray, rng: np.random.Generator, per_box: int = 300
             ) -> np.ndarray:
    """``per_box`` uniform points in each box (rows of ``bl``, ``bh``), box after box."""
    s = rng.uniform(0, 1, (bl.shape[0], per_box, bl.shape[1]))
    return (bl[:, None] + s * (bh - bl)[:, None]).reshape(-1, bl.shape[1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[2, 3, 8])
    ap.add_argument("--limit", type=float, default=60.0, help="s per search")
    ap.add_argument("--torque", type=int, nargs="*", default=[4, 5, 9])
    ap.add_argument("--beta", nargs="*", default=["examples/robots/panda_overlay.toml"])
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
                ref = _lam_min(f, _samples(bl, bh, rng))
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
        for seed in args.torque:
            _torque_rows(write_robot(robot_from_seed(seed), Path(tmp), f"arm{seed}"), seed, rng)
    for path in args.beta:
        _beta_rows(Path(path), args.limit, rng)
    return 0


def _beta_rows(path: Path, limit: float, rng: np.random.Generator) -> None:
    """Part 4 of the module docstring for one robot file."""
    robot = load_robot(path, compiled=False)
    f, variables = _matrix_problem(robot, "dg")
    lo, hi = serial_box(robot)
    box = (lo[variables], hi[variables])
    itv = IntervalFunction(f)
    forms = {name: FORMS[name].bounder(itv) for name in (HESSIAN_FORM, "sym_norm_upper_centred")}
    m = len(variables)
    print(f"{path.name}: dg/dq over {m} joints, {trig_terms(trig_structure(f))} terms")
    for width in (1.0, 0.4, 0.1):
        c = rng.uniform(box[0] + width / 2, box[1] - width / 2, (16, m))
        bl, bh = c - width / 2, c + width / 2
        mats = _matrices(f, _samples(bl, bh, rng))
        sampled = np.abs(np.linalg.eigvalsh(mats)).max(axis=1).reshape(16, -1).max(axis=1)
        row = [f"  {width:4.2f} rad"]
        for name, bound in forms.items():
            t = time.perf_counter()
            ratio = bound(bl, bh) / sampled
            ms = 1e3 * (time.perf_counter() - t) / 16
            row.append(f"{name.removeprefix('sym_norm_upper_')} / samples "
                       f"{np.median(ratio):.4f} ({ms:.2f} ms/box)")
        print("; ".join(row))
    split = bernstein_first(itv, jacobian_smear(itv))
    for name, bound in forms.items():
        res = global_max(None, box, upper_bound=bound, split_score=split,
                         evaluate=lambda x: float(np.abs(np.linalg.eigvalsh(
                             np.asarray(f(x)))).max()),
                         rel_gap=0.01, max_boxes=1_000_000, max_time_s=limit)
        print(f"  search {name.removeprefix('sym_norm_upper_'):10s} proven {res.upper:.6g} "
              f"attained {res.attained:.6g} gap {100 * res.gap:.2f} % {res.status} "
              f"{res.boxes_processed} boxes {res.time_s:.1f} s")


def _torque_rows(path: Path, seed: int, rng: np.random.Generator) -> None:
    """Part 3 of the module docstring for one arm."""
    robot = load_robot(path, compiled=False)
    f, variables = coriolis_torque(robot)
    root = torque_root(*serial_box(robot), variables, robot.n)
    itv = IntervalFunction(f)
    forms = {name: FORMS[name].bounder(itv)
             for name in ("vec_norm_upper_bernstein", "vec_norm_upper_centred")}
    m = root[0].size
    print(f"arm seed {seed} ({robot.joint_types}), Coriolis torque over {m} coordinates, "
          f"{trig_terms(trig_structure(f))} terms")
    for width in (0.4, 0.1):
        c = rng.uniform(root[0], root[1], (16, m))
        bl, bh = np.maximum(c - width / 2, root[0]), np.minimum(c + width / 2, root[1])
        times, values = {}, {}
        for name, bound in forms.items():
            t = time.perf_counter()
            values[name] = bound(bl, bh)
            times[name] = 1e3 * (time.perf_counter() - t) / 16
        t = time.perf_counter()
        pts = _samples(bl, bh, rng)
        norms = np.linalg.norm(np.asarray(f.map(pts.shape[0])(pts.T)).T, axis=1)
        sampled = norms.reshape(16, -1).max(axis=1)
        times["samples"] = 1e3 * (time.perf_counter() - t) / 16
        print(f"  {width:4.2f} rad: samples {np.median(sampled):.5f} "
              f"({times['samples']:.2f} ms/box); " + "; ".join(
                  f"{name.removeprefix('vec_norm_upper_')} {np.median(values[name]):.5f} "
                  f"({times[name]:.2f} ms/box, {times[name] / times['samples']:.2f} x the "
                  "samples)" for name in forms))


if __name__ == "__main__":
    raise SystemExit(main())
