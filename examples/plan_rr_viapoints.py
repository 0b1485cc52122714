"""Minimum-time trajectory of the RR arm through joint-space via-points.

Plans with :func:`robocert.planner.plan` (toppra timing under ||qdot|| <= 2 rad/s, joint
accelerations and torques, verified in continuous time), writes the samples and the
figures to OUT_DIR (default: ``plan_rr`` in $ROBOCERT_EXAMPLE_OUT, else ``build/plan_rr``).

    PYTHONPATH=. python examples/plan_rr_viapoints.py [OUT_DIR]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from robocert.dynamics import load_robot
from robocert.planner import plan
from robocert.planner.paths import via_points
from robocert.planner.timing import limits_from_robot
from robocert.report.plan_figures import trajectory_figures


def main(out: Path) -> None:
    robot = load_robot(Path(__file__).parent / "robots" / "rr.toml")
    path = via_points([[0.0, -90.0], [45.0, -30.0], [90.0, 20.0], [60.0, 80.0]], degrees=True)
    limits = limits_from_robot(robot, v_norm=2.0, acceleration=[8.0, 8.0], torque=[40.0, 25.0])
    res = plan(robot, path, limits=limits)
    print(f"duration {res.duration:.4f} s, ||qdot|| <= {res.qdot_norm_max:.4f} rad/s "
          f"(limit 2.0), torque max {res.torque_max.round(3).tolist()} N m, "
          f"re-plans {res.replans[0]}")
    out.mkdir(parents=True, exist_ok=True)
    res.trajectory.save_npz(out / "rr_trajectory.npz")
    print("plots:", [p.name for p in trajectory_figures(res.trajectory, out, "rr")])


if __name__ == "__main__":
    default = (Path(os.environ["ROBOCERT_EXAMPLE_OUT"]) / "plan_rr"
               if "ROBOCERT_EXAMPLE_OUT" in os.environ else Path("build/plan_rr"))
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else default)
