"""Serial-robot dynamics: robocert (generated C through FunctionBuffer) beside Pinocchio.

Robots: the PUMA 560 (modified DH, ``puma560.toml``), the Franka Panda
(``panda.urdf``, tip ``panda_hand_tcp``, fingers locked) and the UR5
(``ur5.urdf``); Pinocchio's models are built from the same description (the
PUMA's from its DH parameters, the others by Pinocchio's own URDF reader).

Prints, per robot and quantity, the median time per call from Python of

* robocert's public method (``robot.g(q)``: copy in, evaluate, copy out),
* robocert's zero-copy buffer (write into the bound input array, evaluate),
* Pinocchio (``computeGeneralizedGravity``, ``crba``, ``rnea``),

the batched cost per configuration over 10 000 configurations
(a C loop in the generated library, one thread and two), and the first build time (code generation
plus compilation) with an empty cache. Ratios < 1 mean robocert is faster. Before
timing, the largest relative difference to Pinocchio of g, D and the inverse
dynamics at the timed configuration is printed.

Run: ``python benchmarks/serial_dynamics.py`` (named so that it does not shadow the
``dynamics`` package for the other scripts in this folder); ``--quick`` times far
fewer calls (a smoke run).
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "examples" / "robots"


def median_us(fn: Callable[[], Any], number: int = 20000, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _panda_model() -> pin.Model:
    model = pin.buildModelFromUrdf(str(ROBOTS / "panda.urdf"))
    fingers = [model.getJointId(f"panda_finger_joint{k}") for k in (1, 2)]
    return pin.buildReducedModel(model, fingers, pin.neutral(model))


def bench_robot(label: str, robot: Any, model: pin.Model, build: float, quick: bool) -> None:
    """Print the agreement, the per-call and the batched timings of one robot."""
    number, repeat = (200, 3) if quick else (20000, 7)
    npts = 500 if quick else 10_000
    data = model.createData()
    n = robot.n
    rng = np.random.default_rng(0)
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    q, dq, ddq = rng.uniform(lower, upper), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    dmat = pin.crba(model, data, q)
    dmat = np.triu(dmat) + np.triu(dmat, 1).T
    diffs = [np.linalg.norm(a - b) / np.linalg.norm(b) for a, b in (
        (robot.g(q), pin.computeGeneralizedGravity(model, data, q).copy()),
        (robot.D(q), dmat),
        (robot.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, q, dq, ddq).copy()))]
    print(f"\n=== {label}: n = {n}, first build (symbolic model + C generation + compilation "
          f"of g, D, ID) {build:.2f} s, largest relative difference to Pinocchio "
          f"{max(diffs):.1e}")

    rows = []
    pairs = (
        ("g", lambda: robot.g(q), robot.fast("g"), (q,),
         lambda: pin.computeGeneralizedGravity(model, data, q)),
        ("D", lambda: robot.D(q), robot.fast("D"), (q,), lambda: pin.crba(model, data, q)),
        ("inverse dynamics", lambda: robot.inverse_dynamics(q, dq, ddq),
         robot.fast("inverse_dynamics"), (q, dq, ddq),
         lambda: pin.rnea(model, data, q, dq, ddq)),
    )
    for name, method, fast, args, ref in pairs:
        for buf, a in zip(fast._in, args, strict=True):
            buf[:] = a
        ours = median_us(method, number, repeat)
        zero_copy = median_us(fast._eval, number, repeat)
        theirs = median_us(ref, number, repeat)
        rows.append((name, ours, zero_copy, theirs))
    print(f"{'per call from Python':<20} {'robocert [us]':>14} {'zero-copy [us]':>15} "
          f"{'Pinocchio [us]':>15} {'ratio':>7} {'ratio0':>7}")
    for name, ours, zero_copy, theirs in rows:
        print(f"{name:<20} {ours:>14.3f} {zero_copy:>15.3f} {theirs:>15.3f} "
              f"{ours / theirs:>7.2f} {zero_copy / theirs:>7.2f}")

    qs = rng.uniform(lower, upper, (npts, n))
    dqs, ddqs = rng.uniform(-1, 1, (npts, n)), rng.uniform(-1, 1, (npts, n))
    print(f"{'batched, per config':<20} {'1 thread [us]':>14} {'2 threads [us]':>15} "
          f"{'Pinocchio loop [us]':>20} {'ratio':>7}")
    for name, fname, args, ref in (
        ("g", "g", (qs,), lambda: [pin.computeGeneralizedGravity(model, data, x) for x in qs]),
        ("D", "D", (qs,), lambda: [pin.crba(model, data, x) for x in qs]),
        ("inverse dynamics", "inverse_dynamics", (qs, dqs, ddqs),
         lambda: [pin.rnea(model, data, a, b, c) for a, b, c in zip(qs, dqs, ddqs,
                                                                    strict=True)]),
    ):
        fast = robot.fast(fname)
        fast.batch(*args)  # build the map once
        one, two = (statistics.median(timeit.repeat(
            lambda f=fast, a=args, t=t: f.batch(*a, threads=t), number=5, repeat=repeat))
            / 5 / npts * 1e6 for t in (1, 2))
        theirs = statistics.median(timeit.repeat(ref, number=1, repeat=min(repeat, 5))) \
            / npts * 1e6
        print(f"{name:<20} {one:>14.3f} {two:>15.3f} {theirs:>20.3f} "
              f"{min(one, two) / theirs:>7.2f}")


def main() -> None:
    quick = "--quick" in sys.argv[1:]
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))
    from pinocchio_ref import pinocchio_model

    from robocert.dynamics import load_robot

    cases: tuple[tuple[str, Callable[[], Any], Callable[[Any], pin.Model]], ...] = (
        ("PUMA 560 (modified DH)", lambda: load_robot(ROBOTS / "puma560.toml"),
         lambda robot: pinocchio_model(robot.desc)),
        ("Panda (URDF)", lambda: load_robot(ROBOTS / "panda.urdf", tip="panda_hand_tcp"),
         lambda robot: _panda_model()),
        ("UR5 (URDF)", lambda: load_robot(ROBOTS / "ur5.urdf"),
         lambda robot: pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf"))),
    )
    with tempfile.TemporaryDirectory() as cache:
        os.environ["ROBOCERT_CACHE"] = cache
        for label, load, reference in cases:
            t0 = time.perf_counter()
            robot = load()
            for name in ("g", "D", "inverse_dynamics"):
                robot.fast(name)
            build = time.perf_counter() - t0
            bench_robot(label, robot, reference(robot), build, quick)


if __name__ == "__main__":
    main()
