"""Benchmark: certified speed maps on the RPDR circle at T_i = 1 ms, and the lowest f_i of
the seed's 0.5 s circle.

The task is examples/tasks/rpdr_circle_map.toml (D' of section 5.7, e = 5e-4 rad, the
circle of section 5.6, f_i = 1 kHz, a 5 % speed margin, the motors' torque limits). In
one run, with the same worker processes for every map:

* the certified minimum time of the circle under the global bound r* f_i, under speed
  maps (the adaptive map of the task, and fixed grids, default 4 x 4 and 8 x 8), and
  under the torque limits alone (no certificate), each verified by the planner
  (:func:`robocert.planner.plan`); with the wall time of each certification;
* the lowest f_i at which a circle of the seed's duration (0.5 s, section 5.8; the
  torque-limited minimum time instead if that is longer) is certified, with the
  adaptive map and with the global bound, by bisection on f_i to a relative width of
  1e-3. The certified minimum time T(f_i) is non-increasing in f_i: the radii R(K) and
  r* do not depend on f_i, the speed bound L(q) f_i (1 - margin) grows with f_i, so
  every timing feasible at f_i is feasible at a larger f_i (also for the discretised
  problem toppra solves exactly on its grid). The script checks it on every f_i it
  evaluates (the verification's re-plans could in principle break it). The task's map
  is refined at its f_i = 1 kHz; the script also refines a map at the f_i found and
  bisects again with it.

The maps are certified one after the other, ``--repeat`` times (default 3), and the
median wall time of each is printed with the ratio of the adaptive map's to each grid's
(the machine is shared: only ratios within one run mean much); every repetition must
give the same map.

Run from the repository root: ``python benchmarks/speed_map.py [--grids 4,8]
[--workers N] [--repeat R]`` (``--grids none`` skips the fixed grids).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

if __name__ == "__main__":  # run as a script: import the packages of the repository root
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from robocert.certifier.domain import DomainSpec, certify_domain  # noqa: E402
from robocert.certifier.speed_map import certify_speed_map  # noqa: E402
from robocert.planner import plan  # noqa: E402
from robocert.planner.plan_section import build_paths, plan_options, read_limits  # noqa: E402
from robocert.planner.speed_map_refine import task_refinement  # noqa: E402
from robocert.stages import task_robot  # noqa: E402
from robocert.tasks import load_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "examples" / "tasks" / "rpdr_circle_map.toml"
#: The duration of the seed's circle experiment (section 5.8 of seed 000), s.
SEED_DURATION = 0.5
#: Relative width at which the bisection on f_i stops.
BISECT_RTOL = 1e-3


class Planner:
    """Certified minimum times of the task's circle at any f_i, each evaluation kept."""

    def __init__(self, robot: Any, task: Any) -> None:
        reader = task.reader("plan")
        self.robot = robot
        self.options = plan_options(reader, has_certificate=True)
        self.limits = read_limits(robot, reader)
        self.paths = build_paths(robot, reader)
        self.evaluated: dict[str, list[tuple[float, float]]] = {}
        self.domain: tuple[Any, Any] | None = None

    def time(self, cert: Any, f_i: float | None, label: str) -> float:
        """The verified minimum time (s) under ``cert`` at ``f_i`` (no certificate: the
        torque limits alone, inside D'); inf when the plan is not verified."""
        kw = {k: self.options[k] for k in ("gridpoints", "subdivisions", "replans")}
        if cert is None:
            res = plan(self.robot, self.paths, limits=self.limits, domain=self.domain, **kw)
        else:
            res = plan(self.robot, self.paths, certificate=cert, limits=self.limits,
                       f_i=f_i, speed_margin=self.options["speed_margin"], **kw)
        t = res.duration if res.verified else math.inf
        self.evaluated.setdefault(label, []).append((f_i or math.inf, t))
        return t

    def lowest_f_i(self, cert: Any, target: float, label: str) -> tuple[float, float]:
        """(lowest f_i with a certified time <= target, the largest f_i found too low),
        by doubling to a bracket, then bisection to :data:`BISECT_RTOL`."""
        lo, hi = 0.0, float(self.options["f_i"])
        while self.time(cert, hi, label) > target:
            lo, hi = hi, 2.0 * hi
        if lo == 0.0:
            lo = hi / 2.0
            while self.time(cert, lo, label) <= target:
                lo, hi = lo / 2.0, lo
        while hi - lo > BISECT_RTOL * hi:
            mid = 0.5 * (lo + hi)
            if self.time(cert, mid, label) <= target:
                hi = mid
            else:
                lo = mid
        return hi, lo

    def monotone(self, label: str) -> bool:
        """Whether the times evaluated for ``label`` are non-increasing in f_i."""
        pts = sorted(self.evaluated[label])
        return all(b[1] <= a[1] for a, b in zip(pts, pts[1:], strict=False))


def _same(a: Any, b: Any) -> bool:
    """Whether two maps are equal but for their wall time."""
    da, db = a.to_dict(), b.to_dict()
    da.pop("time_s"), db.pop("time_s")
    return da == db


def main(grids: list[int], workers: int, repeat: int) -> None:
    task = load_task(TASK, [f"domain.workers={workers}"])
    robot = task_robot(task)
    spec = DomainSpec.from_task(task, robot)
    bench = Planner(robot, task)
    f_i = float(bench.options["f_i"])
    t0 = time.perf_counter()
    cert = certify_domain(robot, spec)
    t_global = time.perf_counter() - t0
    bench.domain = (cert.domain.lower, cert.domain.upper)
    builders = {"adaptive map": lambda: certify_speed_map(
        robot, spec, cells="adaptive", cert=cert, workers=workers,
        refine=task_refinement(robot, task))}
    for g in grids:
        builders[f"{g} x {g} map"] = (lambda g=g: certify_speed_map(
            robot, spec, cells=[g] * robot.n, cert=cert, workers=workers))
    maps: dict[str, Any] = {}
    walls: dict[str, list[float]] = {name: [] for name in builders}
    for _ in range(repeat):       # the maps one after the other, `repeat` times
        for name, build in builders.items():
            t0 = time.perf_counter()
            smap = build()
            walls[name].append(time.perf_counter() - t0)
            if name in maps and not _same(maps[name], smap):
                raise SystemExit(f"{name}: a second certification gave another map")
            maps.setdefault(name, smap)
    rows = [("torque limits only, no certificate", bench.time(None, None, "torque"), None,
             ""),
            ("global bound r* f_i", bench.time(cert, f_i, "global"), t_global, "")]
    for name, smap in maps.items():
        ref = smap.refinement
        note = (f"{len(smap.cells)} cells, {ref['proofs']} cell proofs" if ref else
                f"{len(smap.cells)} cell proofs")
        rows.append((name, bench.time(dataclasses.replace(cert, speed_map=smap), f_i, name),
                     statistics.median(walls[name]), note))
    t_torque = rows[0][1]
    print(f"RPDR circle, f_i = {f_i:g} Hz (T_i = {1e3 / f_i:g} ms), speed margin "
          f"{bench.options['speed_margin']:g}, {workers} worker processes; certification "
          f"wall times: medians of {repeat} runs, the maps in turn")
    print(f"{'plan':38s} {'certified min. time':>20s} {'vs torque only':>15s} "
          f"{'certification':>14s}")
    for name, t, wall, note in rows:
        extra = "" if wall is None else f"{wall:11.1f} s"
        rel = "" if name.startswith("torque") else f"{100.0 * (t / t_torque - 1.0):+13.1f} %"
        print(f"{name:38s} {t:18.4f} s {rel:>15s} {extra:>14s}  {note}")
    print(f"(the global certificate alone: {t_global:.1f} s, once; map times exclude it; "
          "every map was the same in each run)")
    for g in grids:
        name = f"{g} x {g} map"
        print(f"adaptive / {name} certification time: "
              f"{statistics.median(walls['adaptive map']) / statistics.median(walls[name]):.2f}"
              f" (runs: adaptive {', '.join(f'{w:.1f}' for w in walls['adaptive map'])} s; "
              f"{name} {', '.join(f'{w:.1f}' for w in walls[name])} s)")
    adaptive = dataclasses.replace(cert, speed_map=maps["adaptive map"])
    print(f"adaptive refinement stopped: {maps['adaptive map'].refinement['stopped']}")

    target = max(SEED_DURATION, t_torque)
    which = ("the seed's 0.5 s circle" if target == SEED_DURATION
             else f"the torque-limited minimum-time circle ({target:.4f} s)")
    print(f"\nlowest f_i certifying {which}, bisection to a relative width {BISECT_RTOL:g}:")
    lowest = {}
    for label, c in (("adaptive map", adaptive), ("global bound", cert)):
        lowest[label] = _bisect(bench, c, target, label)
    # the same question with a map refined at that f_i instead of the task's
    f_map = lowest["adaptive map"]
    t0 = time.perf_counter()
    again = certify_speed_map(robot, spec, cells="adaptive", cert=cert, workers=workers,
                              refine=task_refinement(robot, load_task(
                                  TASK, [f"domain.workers={workers}", f"plan.f_i={f_map}"])))
    print(f"(a map refined at f_i = {f_map:.1f} Hz: {len(again.cells)} cells, "
          f"{(again.refinement or {}).get('proofs')} cell proofs, "
          f"{time.perf_counter() - t0:.1f} s)")
    _bisect(bench, dataclasses.replace(cert, speed_map=again), target,
            f"map refined at {f_map:.0f} Hz")


def _bisect(bench: Planner, cert: Any, target: float, label: str) -> float:
    """Print and return the lowest f_i with a certified time <= ``target`` under ``cert``."""
    key = f"bisect {label}"
    f_lo, f_below = bench.lowest_f_i(cert, target, key)
    print(f"{label:28s} f_i = {f_lo:8.1f} Hz (T_i = {1e3 / f_lo:.4f} ms; "
          f"{f_below:.1f} Hz is too low); certified time there "
          f"{bench.time(cert, f_lo, key):.4f} s; T(f_i) non-increasing over the "
          f"{len(bench.evaluated[key])} f_i evaluated: {bench.monotone(key)}")
    return f_lo


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", default="4,8",
                        help="fixed grids to compare, e.g. 4,8 (cells per coordinate), "
                             "or none")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--repeat", type=int, default=3,
                        help="certify every map this many times (median wall time)")
    args = parser.parse_args()
    main([] if args.grids == "none" else [int(g) for g in args.grids.split(",")],
         args.workers, args.repeat)
