"""Minimum-time trajectory of the RR arm with a free path (collocation solved by IPOPT).

The RR arm of Fig. 2.3 of the Gunawardana thesis (examples/robots/rr.toml)
moves from q = (0, 0) to q = (1.2, -0.5) rad, at rest at both ends, under
||qdot||_2 <= 2 rad/s and joint torques of at most 25 and 12 N m. The path is
chosen by the optimisation (:func:`robocert.planner.optimal.optimal_trajectory`),
then verified on dense samples and with the proven bounds between them; the
same move along the straight joint-space line timed by toppra is printed beside
it. Writes the trajectory (optimal_rr_trajectory.npz / .csv) and the result
(optimal_rr.json) to $ROBOCERT_EXAMPLE_OUT, else out/ in the current folder.

    python examples/plan_optimal_rr.py
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from robocert.dynamics import load_robot
from robocert.planner.guarantee import plan_path
from robocert.planner.optimal import optimal_trajectory
from robocert.planner.paths import via_points
from robocert.planner.timing import limits_from_robot


def main(out: Path) -> None:
    robot = load_robot(Path(__file__).parent / "robots" / "rr.toml")
    start = np.array([0.0, 0.0])           # rad
    goal = np.array([1.2, -0.5])           # rad
    v_max = 2.0                            # rad/s, bound on ||qdot||_2
    limits = limits_from_robot(robot, v_norm=v_max, torque=[25.0, 12.0])   # N m, joint side
    res = optimal_trajectory(robot, start, goal, limits=limits, n_intervals=40, verify=True)
    line = plan_path(robot, via_points([start, goal]), limits)
    ver = res.verification or {}
    worst = {c["name"]: c["value"] for c in ver.get("checks", [])}
    print(f"optimal (free path): T = {res.T:.4f} s, IPOPT {res.status}, {res.iterations} "
          f"iterations, {res.solve_time:.3f} s, re-solves {res.resolves}")
    print(f"  ||qdot|| <= {worst['qdot_norm']:.4f} rad/s (limit {v_max}), |tau| <= "
          f"{worst['torque[1]']:.3f}, {worst['torque[2]']:.3f} N m (limits 25, 12), "
          f"verified: {ver.get('ok')} ({ver.get('n_samples')} samples, proven bounds "
          f"{ver.get('proven')})")
    print(f"straight joint line (toppra): T = {line.duration:.4f} s")
    out.mkdir(parents=True, exist_ok=True)
    traj = res.trajectory()
    traj.save_npz(out / "optimal_rr_trajectory.npz")
    traj.save_csv(out / "optimal_rr_trajectory.csv")
    summary = {k: v for k, v in res.to_dict().items()
               if k not in ("t", "q", "dq", "ddq", "q_full", "dq_full", "ee")}
    summary["toppra_line_duration"] = line.duration     # s
    (out / "optimal_rr.json").write_text(json.dumps(summary, indent=2))
    print("wrote", ", ".join(p.name for p in sorted(out.glob("optimal_rr*"))), "to", out)


if __name__ == "__main__":
    main(Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", "out")))
