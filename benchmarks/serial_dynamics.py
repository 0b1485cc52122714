"""Serial-robot dynamics: robocert (generated C called from Python) beside Pinocchio.

Robots: the PUMA 560 (modified DH, ``puma560.toml``), the Franka Panda
(``panda.urdf``, tip ``panda_hand_tcp``, fingers locked) and the UR5
(``ur5.urdf``); Pinocchio's models are built from the same description (the
PUMA's from its DH parameters, the others by Pinocchio's own URDF reader).

Prints, per robot and quantity, the median time per call from Python of

* robocert's public method (``robot.g(q)``: a new array per call),
* robocert's zero-copy call (``robot.fast("g").call(q, out=buffer)``: reads q in
  place, writes into the caller's array),
* robocert's ``casadi.FunctionBuffer`` (``robot.fast("g").evaluate()`` on its bound
  input arrays; the zero-copy path when the extension cannot be built),
* Pinocchio (``computeGeneralizedGravity``, ``crba``, ``rnea``),

and their ratios to Pinocchio's call. The four are timed in interleaved rounds
(each round times each of them once, in a shuffled order, over ``number`` calls) so that
a change of the machine's load hits all of them alike; a time is the median
over the rounds and a ratio is the median of the per-round ratios. Then the
batched cost per configuration over 10 000 configurations (a C loop in the
generated library, one thread and two) and the first build time (code generation
plus compilation of g, D and inverse dynamics) with an empty cache, wall-clock and
CPU (this process and the compiler). Ratios < 1
mean robocert is faster. Before timing, the largest relative difference to
Pinocchio of g, D and the inverse dynamics at the timed configuration is printed.

Run: ``python benchmarks/serial_dynamics.py`` (named so that it does not shadow the
``dynamics`` package for the other scripts in this folder); ``--quick`` times far
fewer calls (a smoke run).
"""

from __future__ import annotations

import os
import random
import resource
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
KINDS = ("method", "zero-copy", "buffer", "Pinocchio")


def interleaved(fns: dict[str, Callable[[], Any]], number: int, rounds: int
                ) -> tuple[dict[str, float], dict[str, float]]:
    """Median time per call (us) of each function, and median per-round ratio to the last one.

    Each round times every function once over ``number`` calls, in an order
    shuffled per round (seeded: same order for the same arguments).
    """
    order = random.Random(0)
    names = list(fns)
    ref = names[-1]
    times: dict[str, list[float]] = {k: [] for k in names}
    for _ in range(rounds):
        for k in order.sample(names, len(names)):
            times[k].append(timeit.timeit(fns[k], number=number) / number * 1e6)
    medians = {k: statistics.median(v) for k, v in times.items()}
    ratios = {k: statistics.median(a / b for a, b in zip(v, times[ref], strict=True))
              for k, v in times.items()}
    return medians, ratios


def _panda_model() -> pin.Model:
    model = pin.buildModelFromUrdf(str(ROBOTS / "panda.urdf"))
    fingers = [model.getJointId(f"panda_finger_joint{k}") for k in (1, 2)]
    return pin.buildReducedModel(model, fingers, pin.neutral(model))


def cpu_seconds() -> float:
    """CPU time of this process and its finished children (the compiler), s."""
    own, children = (resource.getrusage(who) for who in (resource.RUSAGE_SELF,
                                                          resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def bench_robot(label: str, robot: Any, model: pin.Model, build: tuple[float, float],
                quick: bool) -> None:
    """Print the agreement, the per-call and the batched timings of one robot."""
    number, rounds = (500, 9) if quick else (5000, 41)
    repeat = 3 if quick else 7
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
          f"of g, D, ID) {build[0]:.2f} s ({build[1]:.2f} s CPU), largest relative difference "
          f"to Pinocchio {max(diffs):.1e}")

    rows = []
    g_call, d_call, id_call = (robot.fast(k).call for k in ("g", "D", "inverse_dynamics"))
    g_out, d_out, id_out = np.empty(n), np.empty((n, n)), np.empty(n)
    cases = (  # the same call in every column: one Python lambda around one call
        ("g", "g", (q,), {"method": lambda: robot.g(q), "zero-copy": lambda: g_call(q, out=g_out),
                          "Pinocchio": lambda: pin.computeGeneralizedGravity(model, data, q)}),
        ("D", "D", (q,), {"method": lambda: robot.D(q), "zero-copy": lambda: d_call(q, out=d_out),
                          "Pinocchio": lambda: pin.crba(model, data, q)}),
        ("inverse dynamics", "inverse_dynamics", (q, dq, ddq),
         {"method": lambda: robot.inverse_dynamics(q, dq, ddq),
          "zero-copy": lambda: id_call(q, dq, ddq, out=id_out),
          "Pinocchio": lambda: pin.rnea(model, data, q, dq, ddq)}),
    )
    for name, fname, args, fns in cases:
        fast = robot.fast(fname)
        for buf, a in zip(fast.inputs, args, strict=True):
            buf[:] = a
        fns = {k: fns[k] if k != "buffer" else fast.evaluate for k in KINDS}
        medians, ratios = interleaved(fns, number, rounds)
        rows.append((name, medians, ratios))
    print(f"{'per call from Python':<20} " + " ".join(f"{k + ' [us]':>15}" for k in KINDS)
          + " " + " ".join(f"{'ratio ' + k:>16}" for k in KINDS[:-1]))
    for name, medians, ratios in rows:
        print(f"{name:<20} " + " ".join(f"{medians[k]:>15.3f}" for k in KINDS) + " "
              + " ".join(f"{ratios[k]:>16.2f}" for k in KINDS[:-1]))
    fast = robot.fast("D")
    print(f"(zero-copy through the {'CPython extension' if fast.is_extension else 'Python path'}"
          f"; library compiled: {fast.is_compiled})")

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
            t0, c0 = time.perf_counter(), cpu_seconds()
            robot = load()
            for name in ("g", "D", "inverse_dynamics"):
                robot.fast(name)
            build = (time.perf_counter() - t0, cpu_seconds() - c0)
            bench_robot(label, robot, reference(robot), build, quick)


if __name__ == "__main__":
    main()
