"""Minimum-time trajectory of the RR arm through joint-space via-points.

    PYTHONPATH=. python examples/plan_rr_viapoints.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

from dynamics import load_robot
from planner.guarantee import plan_path
from planner.paths import via_points
from planner.timing import limits_from_robot
from planner.trajectory import sample_plan


def main(out: Path) -> None:
    robot = load_robot(Path(__file__).parent / "robots" / "rr.toml")
    path = via_points([[0.0, -90.0], [45.0, -30.0], [90.0, 20.0], [60.0, 80.0]], degrees=True)
    limits = limits_from_robot(robot, v_norm=2.0, acceleration=[8.0, 8.0], torque=[40.0, 25.0])
    plan = plan_path(robot, path, limits)
    ver = plan.verification
    print(f"duration {plan.duration:.4f} s, ||qdot|| <= {ver.qdot_norm_upper:.4f} rad/s "
          f"(limit 2.0), torque max {ver.torque_attained.round(3).tolist()} N m, "
          f"re-plans {plan.replans}")
    traj = sample_plan(robot, plan)
    out.mkdir(parents=True, exist_ok=True)
    traj.save_npz(out / "rr_trajectory.npz")
    print("plots:", [p.name for p in traj.plot(out, "rr")])


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build/plan_rr"))
