"""The Python API in a few lines: certify, plan and simulate the RPDR circle.

The domain certificate of section 5.7 of the Gunawardana thesis (Theorems
5.1-5.2) on the box D', the circle of section 5.6 timed under the certified
speed bound ||qdot|| <= r* f_i (starts from the previous iterate) at
f_i = 1 kHz, and computed torque with the real-time iteration (5.3) at
T_i = 1 ms (section 5.8). No task file and no output folder are needed; the
certificate is saved at the end to show the file a task run would write.

    python examples/api_rpdr_circle.py
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

import robocert
from robocert.certifier.controllers import InverseDynamics
from robocert.dynamics.sigma_schedule import SigmaSchedule
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle

HERE = Path(__file__).resolve().parent


def main() -> None:
    robot = robocert.load_robot(HERE / "robots" / "rpdr.toml")
    deg = np.radians
    cert = robocert.certify(robot, domain=robocert.DomainSpec(
        lower=deg([-30.0, 150.0, 95.0, -151.0]),     # rad, the box D' on q'
        upper=deg([30.0, 210.0, 151.0, -95.0]),
        e=5e-4,                                        # rad, tolerance of (5.3)
        qdot_max=6.0))                                 # rad/s
    print(f"certificate: c1 = {cert.c1.value:.5f} (attained {cert.c1.attained:.5f}), "
          f"c2 = {cert.c2.value:.5f}, proven: {cert.proven}; r = {cert.r:.6f} rad, "
          f"r* = {cert.restart['r']:.6f} rad, m = {cert.m}")
    # circle of diameter 6 in (m) centred 10 in above the joint axes, from its bottom
    path, _ = ClosedChainIK(robot).joint_path(
        circle((0.1524, 0.254), 0.0762, start_angle=-math.pi / 2))
    plan = robocert.plan(robot, path, certificate=cert, f_i=1000.0,  # Hz
                         speed_margin=0.05)
    print(f"plan: {plan.duration:.4f} s, max ||qdot|| <= {plan.qdot_norm_max:.4f} rad/s "
          f"(v_max = {plan.v_max:.4f} rad/s), verified: {plan.verified}")
    sim = robocert.simulate(robot, InverseDynamics(robot, Kp=900.0, Kd=60.0), plan,
                            certificate=cert, f_s=1000.0,               # Hz
                            sigma=SigmaSchedule(T_i=1e-3, m=8),         # s, iterations
                            integrator="rk", substeps=4)
    summary = sim.to_dict()
    print(f"simulation: verdict {summary['verdict']}, within the guarantee: "
          f"{sim.within_guarantee}, max tracking error "
          f"{summary['max_tracking_error']:.2e} rad, sigma error after the iterations "
          f"<= {summary['max_sigma_error_after']:.1e} rad")
    out = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", "out")) / "api_rpdr"
    print(f"saved: {robocert.save(cert, out)}")


if __name__ == "__main__":
    main()
