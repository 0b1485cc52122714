"""Circle tracking with the Rice Planar Delta Robot, section 5.8 of the Gunawardana thesis.

Inverse dynamics, Kp = 900, Kd = 60, f_s = 1 kHz, q' from eq. 5.3 with m = 8
initiated every T_i = 1, 10 and 100 ms. The reference is the circle of the
task file examples/tasks/rpdr_circle.toml (diameter 6 in, centre 10 in above
the midpoint of the joint axes) timed rest to rest in 0.5 s by the planner, or
``trajectory.npz`` from ``robocert plan examples/tasks/rpdr_circle.toml --out
DIR`` when DIR is given. Prints the sigma errors before and after the
iterations and the tracking error; writes the plots in the layout of Figs.
5.5-5.7 to ``rpdr_circle/`` in $ROBOCERT_EXAMPLE_OUT (default ``out/`` under the
current folder).

    python examples/simulate_rpdr_circle.py [DIR]
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from robocert.certifier.controllers import InverseDynamics
from robocert.dynamics import load_robot
from robocert.dynamics.simulate import SampledReference, SigmaSchedule, simulate
from robocert.planner.paths import circle
from robocert.planner.trajectory import timed_path
from robocert.report.simulation_figures import plot_figures

HERE = Path(__file__).resolve().parent


def circle_reference(robot) -> SampledReference:  # type: ignore[no-untyped-def]
    """The task's circle (m), rest to rest in 0.5 s, sampled every 0.2 ms."""
    path = circle((0.1524, 0.254), 0.0762, start_angle=-math.pi / 2)
    return SampledReference.from_trajectory(timed_path(robot, path, 0.5, dt=2e-4))


def main() -> None:
    robot = load_robot(HERE / "robots" / "rpdr.toml")
    if len(sys.argv) > 1:
        ref = SampledReference.from_npz(Path(sys.argv[1]) / "trajectory.npz")
    else:
        ref = circle_reference(robot)
    t_end = float(ref.t[-1]) + 0.05  # s
    print(f"trajectory: {ref.t[-1]:.3f} s, peak ||qdot|| = "
          f"{np.max(np.linalg.norm(ref.dq, axis=1)):.2f} rad/s")
    ctrl = InverseDynamics(robot, 900.0, 60.0)
    for ti in (1e-3, 1e-2, 1e-1):  # s, initiation period T_i
        res = simulate(robot, ctrl, ref, t_end, ref.q[0], ref.dq[0], f_s=1000.0,
                       sigma=SigmaSchedule(ti, 8), integrator="rk",
                       meta={"title": f"RPDR circle, T_i = {1e3 * ti:g} ms"})
        out = (Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", "out")) / "rpdr_circle"
               / f"Ti_{1e3 * ti:g}ms")
        out.mkdir(parents=True, exist_ok=True)
        plot_figures(res, out)
        print(f"T_i = {1e3 * ti:5g} ms: sigma error before <= "
              f"{np.nanmax(np.abs(res.sigma_error_before)):.2e} rad, after <= "
              f"{np.nanmax(np.abs(res.sigma_error_after)):.2e} rad, max tracking error "
              f"{np.degrees(np.max(np.abs(res.error))):.4f} deg, diverged: {res.diverged}")


if __name__ == "__main__":
    main()
