"""Planning plus continuous-time verification vs a plain toppra call (medians).

The path is the RPDR circle of examples/tasks/rpdr_circle.toml on a 1000-point
grid. Set-up (robot, domain certificate, inverse kinematics, compiled functions)
is done once and not timed. "plain" is toppra with a box velocity constraint on
the same path and grid; "planner" is :func:`robocert.planner.guarantee.plan_path` (exact
2-norm bound, optionally torques, verification on the dense grid with the
certificate's c1, r' and zeta1 for the proven D' margin and torque bound, re-plans if needed).

    python benchmarks/plan.py
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import toppra.algorithm as ta
import toppra.constraint as tc

from robocert.certifier.domain import DomainSpec, certify_domain
from robocert.dynamics import load_robot
from robocert.planner.guarantee import ManifoldBounds, plan_path
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle
from robocert.planner.timing import limits_from_robot, path_grid
from robocert.tasks import load_task


def main(repeats: int = 21) -> None:
    task = load_task(Path(__file__).resolve().parents[1] / "examples" / "tasks"
                     / "rpdr_circle.toml")
    robot = load_robot(task.robot_path)
    cert = certify_domain(robot, DomainSpec.from_task(task, robot))
    domain = (cert.domain.lower, cert.domain.upper)
    manifold = ManifoldBounds.from_certificate(cert.to_dict())   # None unless proven
    path, _ = ClosedChainIK(robot).joint_path(circle((0.1524, 0.254), 0.0762,
                                                     start_angle=-math.pi / 2))
    grid = path_grid(path, 1000)
    v = cert.r * 1000.0                                   # r / T_i at f_i = 1 kHz (rad/s)
    cases = {"2-norm": limits_from_robot(robot, v_norm=v, torque=[math.inf, math.inf]),
             "2-norm + torque": limits_from_robot(robot, v_norm=v)}   # motors of the file

    def plain() -> None:
        inst = ta.TOPPRA([tc.JointVelocityConstraint(np.full(2, v / math.sqrt(2)))], path,
                         gridpoints=grid, solver_wrapper="seidel")
        inst.compute_parameterization(0.0, 0.0)

    funcs = {"plain toppra (box)": plain}
    for name, lim in cases.items():
        funcs[f"planner ({name})"] = lambda lim=lim: plan_path(robot, path, lim, domain=domain,
                                                               manifold=manifold)
    for f in funcs.values():
        f()
    times: dict[str, list[float]] = {k: [] for k in funcs}
    for _ in range(repeats):          # interleaved, so load changes hit all alike
        for name, f in funcs.items():
            t0 = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - t0)
    base = float(np.median(times["plain toppra (box)"]))
    print(f"grid points: {len(grid)}, repeats: {repeats}")
    for name, ts in times.items():
        med = float(np.median(ts))
        print(f"{name:28s} median {1e3 * med:7.2f} ms   ratio {med / base:5.2f}")


if __name__ == "__main__":
    main()
