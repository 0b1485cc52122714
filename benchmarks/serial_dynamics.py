"""PUMA 560 dynamics: robocert (generated C through FunctionBuffer) beside Pinocchio.

Prints, per quantity, the median time per call from Python of

* robocert's public method (``robot.g(q)``: copy in, evaluate, copy out),
* robocert's zero-copy buffer (write into the bound input array, evaluate),
* Pinocchio (``computeGeneralizedGravity``, ``crba``, ``rnea``),

the batched cost per configuration over 10 000 configurations
(a C loop in the generated library, one thread and two), and the first build time (code generation
plus compilation) with an empty cache. Ratios < 1 mean robocert is faster.

Run: ``python benchmarks/serial_dynamics.py`` (named so that it does not shadow the
``dynamics`` package for the other scripts in this folder).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]


def median_us(fn, number: int = 20000, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    import sys

    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))
    from pinocchio_ref import pinocchio_model

    from dynamics import load_robot

    with tempfile.TemporaryDirectory() as cache:
        os.environ["ROBOCERT_CACHE"] = cache
        t0 = time.perf_counter()
        robot = load_robot(ROOT / "examples" / "robots" / "puma560.toml")
        for name in ("g", "D", "inverse_dynamics"):
            robot.fast(name)
        build = time.perf_counter() - t0
        print(f"first build (symbolic model + C generation + compilation of g, D, ID): "
              f"{build:.2f} s")

        model = pinocchio_model(robot.desc)
        data = model.createData()
        rng = np.random.default_rng(0)
        q, dq, ddq = (rng.uniform(-np.pi, np.pi, 6) for _ in range(3))

        rows = []
        pairs = (
            ("g", lambda: robot.g(q), robot.fast("g"), (q,),
             lambda: pin.computeGeneralizedGravity(model, data, q)),
            ("D", lambda: robot.D(q), robot.fast("D"), (q,), lambda: pin.crba(model, data, q)),
            ("inverse dynamics", lambda: robot.inverse_dynamics(q, dq, ddq),
             robot.fast("inverse_dynamics"), (q, dq, ddq),
             lambda: pin.rnea(model, data, q, dq, ddq)),
        )
        for label, method, fast, args, ref in pairs:
            for buf, a in zip(fast._in, args, strict=True):
                buf[:] = a
            ours = median_us(method)
            zero_copy = median_us(fast._eval)
            theirs = median_us(ref)
            rows.append((label, ours, zero_copy, theirs))
        print(f"\n{'per call from Python':<20} {'robocert [us]':>14} {'zero-copy [us]':>15} "
              f"{'Pinocchio [us]':>15} {'ratio':>7} {'ratio0':>7}")
        for label, ours, zero_copy, theirs in rows:
            print(f"{label:<20} {ours:>14.3f} {zero_copy:>15.3f} {theirs:>15.3f} "
                  f"{ours / theirs:>7.2f} {zero_copy / theirs:>7.2f}")

        npts = 10_000
        qs = rng.uniform(-np.pi, np.pi, (npts, 6))
        dqs, ddqs = rng.uniform(-1, 1, (npts, 6)), rng.uniform(-1, 1, (npts, 6))
        print(f"\n{'batched, per config':<20} {'1 thread [us]':>14} {'2 threads [us]':>15} "
              f"{'Pinocchio loop [us]':>20} {'ratio':>7}")
        for label, name, args, ref in (
            ("g", "g", (qs,), lambda: [pin.computeGeneralizedGravity(model, data, x) for x in qs]),
            ("D", "D", (qs,), lambda: [pin.crba(model, data, x) for x in qs]),
            ("inverse dynamics", "inverse_dynamics", (qs, dqs, ddqs),
             lambda: [pin.rnea(model, data, a, b, c) for a, b, c in zip(qs, dqs, ddqs,
                                                                        strict=True)]),
        ):
            fast = robot.fast(name)
            fast.batch(*args)  # build the map once
            one, two = (statistics.median(timeit.repeat(
                lambda f=fast, a=args, t=t: f.batch(*a, threads=t), number=5, repeat=7))
                / 5 / npts * 1e6 for t in (1, 2))
            theirs = statistics.median(timeit.repeat(ref, number=1, repeat=5)) / npts * 1e6
            print(f"{label:<20} {one:>14.3f} {two:>15.3f} {theirs:>20.3f} "
                  f"{min(one, two) / theirs:>7.2f}")


if __name__ == "__main__":
    main()
