"""Free-path minimum time (collocation + IPOPT) against toppra on the straight joint line.

Three cases, each solved in the same run by both methods (medians of ``repeats``
interleaved runs; robot loading and compilation done once and not timed):

* the RR arm (examples/robots/rr.toml) from (0, 0) to (1.2, -0.5) rad under
  ||qdot||_2 <= 2 rad/s and torques of 25 and 12 N m;
* the RPDR pick and place of examples/tasks/rpdr_pick_place.toml between
  (-150, -160) and (-90, -100) deg inside its D' under ||qdot||_2 <= 1.38 rad/s
  (r* f_i of its certificate) and the motors' torque limits;
* the RPDR circle of section 5.7 (examples/tasks/rpdr_circle.toml's path) inside
  the seed's D' under ||qdot||_2 <= 3.0741 rad/s and the motors' torque limits,
  where "optimal" keeps the path fixed (``path=``) and only times it.

"toppra" is :func:`robocert.planner.guarantee.plan_path` on the straight line
(timing, continuous-time verification, re-plans); "optimal" is
:func:`robocert.planner.optimal.optimal_trajectory` with ``verify=True``
(solve, dense and proven checks, re-solves). Printed: median wall time (s) and
the trajectory's duration (s).

    python benchmarks/optimal.py
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from statistics import median
from typing import Any

import numpy as np

from robocert.dynamics import load_robot
from robocert.planner.guarantee import plan_path
from robocert.planner.ik import ClosedChainIK, attach_full
from robocert.planner.optimal import optimal_trajectory
from robocert.planner.paths import circle, via_points
from robocert.planner.timing import limits_from_robot

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"


def cases() -> dict[str, dict[str, Callable[[], Any]]]:
    """Per case: the two planners as functions returning something with a duration."""
    rr = load_robot(ROBOTS / "rr.toml")
    rr_lim = limits_from_robot(rr, v_norm=2.0, torque=[25.0, 12.0])     # rad/s, N m
    a, b = np.array([0.0, 0.0]), np.array([1.2, -0.5])                  # rad
    rpdr = load_robot(ROBOTS / "rpdr.toml")
    rp_lim = limits_from_robot(rpdr, v_norm=1.38)                        # rad/s, motors
    dom = (np.radians([-150.0, -160.0, 21.0, -18.0]), np.radians([-90.0, -100.0, 101.0, 55.0]))
    c, d = np.radians([-150.0, -160.0]), np.radians([-90.0, -100.0])
    rp_line = attach_full(rpdr, via_points([c, d]))
    seed_dom = (np.radians([-30.0, 150.0, 95.0, -151.0]),
                np.radians([30.0, 210.0, 151.0, -95.0]))
    circ, _ = ClosedChainIK(rpdr).joint_path(circle((0.1524, 0.254), 0.0762,
                                                    start_angle=-np.pi / 2))
    circ_lim = limits_from_robot(rpdr, v_norm=3.0741)
    e0, e1 = circ(circ.path_interval)
    return {
        "RR": {"toppra line": lambda: plan_path(rr, via_points([a, b]), rr_lim),
               "optimal": lambda: optimal_trajectory(rr, a, b, limits=rr_lim, verify=True)},
        "RPDR pick and place": {
            "toppra line": lambda: plan_path(rpdr, rp_line, rp_lim, domain=dom),
            "optimal": lambda: optimal_trajectory(rpdr, c, d, limits=rp_lim, domain=dom,
                                                  verify=True)},
        "RPDR circle (fixed path)": {
            "toppra": lambda: plan_path(rpdr, circ, circ_lim, domain=seed_dom),
            "optimal": lambda: optimal_trajectory(rpdr, e0, e1, limits=circ_lim,
                                                  domain=seed_dom, path=circ, n_intervals=60,
                                                  verify=True)},
    }


def main(repeats: int = 5) -> None:
    for case, funcs in cases().items():
        durations = {name: f().duration for name, f in funcs.items()}     # warm-up
        times: dict[str, list[float]] = {k: [] for k in funcs}
        for _ in range(repeats):          # interleaved, so load changes hit both alike
            for name, f in funcs.items():
                t0 = time.perf_counter()
                f()
                times[name].append(time.perf_counter() - t0)
        print(case)
        for name in funcs:
            print(f"  {name:12s} median {median(times[name]):8.4f} s   "
                  f"duration {durations[name]:.4f} s")


if __name__ == "__main__":
    main()
