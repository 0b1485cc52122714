"""Speed of the closed-loop simulator on the RPDR circle of section 5.8 of the
Gunawardana thesis: 0.5 s of motion, inverse dynamics at f_s = 1 kHz, q' from the
fixed-matrix iteration eq. 5.3 (m = 8) started every T_i = 1 ms.

Prints the wall time of the first ``simulate`` call (which builds the sample
step Function) and the median over repeated calls
(the step function is cached), with the ratio simulated time / wall time.

    python benchmarks/simulate.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

from robocert.certifier.controllers import InverseDynamics
from robocert.dynamics import load_robot
from robocert.dynamics.simulate import SampledReference, SigmaSchedule, simulate
from robocert.planner.paths import circle
from robocert.planner.trajectory import timed_path

ROBOT = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"


def circle_reference(robot) -> SampledReference:  # type: ignore[no-untyped-def]
    """Diameter 6 in, centre 10 in above the midpoint of the joint axes, rest to rest in 0.5 s."""
    path = circle((0.1524, 0.254), 0.0762, start_angle=-math.pi / 2)
    return SampledReference.from_trajectory(timed_path(robot, path, 0.5, dt=2e-4))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    robot = load_robot(ROBOT)
    ref = circle_reference(robot)
    ctrl = InverseDynamics(robot, 900.0, 60.0)
    t_end = 0.5
    for integ in ("rk", "cvodes"):
        times = []
        for _ in range(args.repeats + 1):
            t0 = time.perf_counter()
            res = simulate(robot, ctrl, ref, t_end, ref.q[0], f_s=1000.0,
                           sigma=SigmaSchedule(1e-3, 8), integrator=integ)
            times.append(time.perf_counter() - t0)
        first, med = times[0], statistics.median(times[1:])
        print(f"{integ:>6}: first call {1e3 * first:7.1f} ms (builds the step function), "
              f"median of {args.repeats} repeats {1e3 * med:6.1f} ms for {t_end} s simulated "
              f"({len(res.t) - 1} samples) -> {t_end / med:5.1f} x real time "
              f"(max sigma error after {np.nanmax(np.abs(res.sigma_error_after)):.1e} rad)")


if __name__ == "__main__":
    main()
