"""The circle of sections 5.6-5.7 of the Gunawardana thesis, timed three ways.

1. constant speed over 0.5 s (the seed's choice; it read ||qdot|| < 6 rad/s off a plot),
2. minimum time with ||qdot|| <= r / T_i at f_i = 1 kHz (r from the domain certificate,
   every initiation started from the exact solution as Theorem 5.2 assumes), and with
   r* / T_i (started from the previous iterate, as a real-time loop does),
3. the same with the motors' continuous torque (100 oz-in through 38/9 sprockets,
   from the robot file).

Prints the numbers side by side, for the circle centre at the printed 9 in and at
10 in (which reproduces the printed joint ranges and fits the seed's D').

    python examples/plan_rpdr_circle.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from robocert.certifier.domain import DomainSpec, certify_domain
from robocert.dynamics import load_robot
from robocert.errors import PlanningError
from robocert.planner.guarantee import ManifoldBounds, plan_path
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle
from robocert.planner.timing import limits_from_robot
from robocert.tasks import load_task


def main() -> None:
    task = load_task(Path(__file__).resolve().parent / "tasks" / "rpdr_circle.toml")
    robot = load_robot(task.robot_path)
    cert = certify_domain(robot, DomainSpec.from_task(task, robot))
    dom = (cert.domain.lower, cert.domain.upper)
    # c1 >= ||psi_q'^-1|| on D' bounds the passive joints' speed: a proven D' margin
    manifold = ManifoldBounds.from_certificate(cert.to_dict())
    v_max = cert.r * 1000.0                 # rad/s, exact starts (Theorem 5.2 as printed)
    v_rt = cert.restart["r"] * 1000.0        # rad/s, starts from the previous iterate
    print(f"certificate: r = {cert.r:.5f} rad (seed 0.0066), v_max = r f_i = {v_max:.4f} rad/s; "
          f"restarting from the previous iterate r* = {cert.restart['r']:.5f} rad, "
          f"r* f_i = {v_rt:.4f} rad/s")
    ik = ClosedChainIK(robot)
    for label, yc in (("9 in", 0.2286), ("10 in", 0.254)):
        path, smp = ik.joint_path(circle((0.1524, yc), 0.0762, start_angle=-math.pi / 2))
        d = np.degrees(smp.q_full)
        ranges = zip(d.min(0), d.max(0), strict=True)
        print(f"\ncentre {label}: joint ranges (deg) "
              + ", ".join(f"[{lo:.1f}, {hi:.1f}]" for lo, hi in ranges))
        free = [math.inf, math.inf]  # no torque limit
        rows = [("0.5 s constant speed", dict(mode="duration", duration=0.5, profile="uniform"),
                 limits_from_robot(robot, v_norm=math.inf, torque=free)),
                ("min time, r/T_i", {}, limits_from_robot(robot, v_norm=v_max, torque=free)),
                ("min time, r/T_i + torque", {}, limits_from_robot(robot, v_norm=v_max)),
                ("min time, r*/T_i", {}, limits_from_robot(robot, v_norm=v_rt, torque=free)),
                ("min time, r*/T_i + torque", {}, limits_from_robot(robot, v_norm=v_rt))]
        for name, opts, lim in rows:
            try:
                p = plan_path(robot, path, lim, domain=dom, manifold=manifold, **opts)
                v = p.verification
                print(f"  {name:26s} T = {p.duration:.4f} s  max||qdot|| = "
                      f"{v.qdot_norm_attained:.3f} rad/s  torque max = "
                      f"{v.torque_attained.round(3).tolist()} N m  D' margin = "
                      f"{math.degrees(v.domain_margin_min):.2f} deg"
                      f"{' (proven)' if v.domain_margin_proven else ''}")
            except PlanningError as exc:
                print(f"  {name:26s} refused: {exc}")


if __name__ == "__main__":
    main()
