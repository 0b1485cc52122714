"""Figures of a planned trajectory: q' against D', velocities and ||qdot|| against v_max.

v_max is the bound r / T_i of eq. 5.23 of the Gunawardana thesis that the
planner keeps ||qdot|| under; the end-effector path is drawn when known. A plan
made with a certified speed map has a path-dependent bound v_max(q) = L(q) f_i
(:mod:`robocert.planner.speed_limit`), drawn as the step function of time it was
checked against (:meth:`robocert.planner.plan_result.PlanResult.speed_limit_steps`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robocert.planner.trajectory import Trajectory
from robocert.report.figures import figure, save

__all__ = ["trajectory_figures"]


def trajectory_figures(traj: Trajectory, out_dir: str | Path, prefix: str = "trajectory",
                       speed_limit: tuple[np.ndarray, np.ndarray] | None = None
                       ) -> list[Path]:
    """Write PNGs: joint positions (q' against D'), velocities with the v_max line,
    ||qdot|| against v_max, and the end-effector path (when known). Returns the paths.

    ``speed_limit`` is (t, v), the bound of a speed map as a step function (v[k] from
    t[k] on, rad/s), drawn in the velocity and ||qdot|| plots instead of one line.

    Files ``<prefix>_positions.png``, ``_velocities.png``, ``_qdot_norm.png`` and
    ``_workspace.png`` in ``out_dir``; a face of D' at -inf / inf (a joint without
    limits) is not drawn.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = traj.full_names()
    files: list[Path] = []
    deg = np.degrees

    fig, ax = figure(figsize=(7, 4))
    for j, nm in enumerate(names):
        line, = ax.plot(traj.t, deg(traj.q_full[:, j]), label=nm)
        if traj.lower.size:
            for face in (traj.lower[j], traj.upper[j]):
                if np.isfinite(face):
                    ax.axhline(deg(face), color=line.get_color(), ls=":", lw=0.8)
    ax.set(xlabel="t [s]", ylabel="q' [deg]", title="joint positions (dotted: D')")
    ax.legend(fontsize=7)
    files.append(save(fig, out / f"{prefix}_positions.png", dpi=110))

    fig, ax = figure(figsize=(7, 4))
    for j in range(traj.n):
        ax.plot(traj.t, traj.dq[:, j], label=f"qdot{j + 1}")
    if speed_limit is not None:
        for sign in (1, -1):
            ax.step(speed_limit[0], sign * speed_limit[1], where="post", color="k", ls="--",
                    lw=0.8)
    elif np.isfinite(traj.v_max):
        for sign in (1, -1):
            ax.axhline(sign * traj.v_max, color="k", ls="--", lw=0.8)
    ax.set(xlabel="t [s]", ylabel="rad/s", title="actuated joint velocities (dashed: v_max)")
    ax.legend(fontsize=7)
    files.append(save(fig, out / f"{prefix}_velocities.png", dpi=110))

    fig, ax = figure(figsize=(7, 4))
    ax.plot(traj.t, traj.qdot_norm, label="||qdot||")
    if speed_limit is not None:
        ax.step(speed_limit[0], speed_limit[1], where="post", color="r", ls="--",
                label="v_max(q) = L(q) f_i (1 - margin), speed map")
        title = "||qdot|| against L(q) / T_i (Theorem 5.2K)"
    else:
        title = "||qdot|| against r / T_i (eq. 5.23)"
        if np.isfinite(traj.v_max):
            ax.axhline(traj.v_max, color="r", ls="--", label="v_max = r / T_i")
    ax.set(xlabel="t [s]", ylabel="rad/s", title=title)
    ax.legend(fontsize=7)
    files.append(save(fig, out / f"{prefix}_qdot_norm.png", dpi=110))

    if traj.ee.size:
        fig, ax = figure(figsize=(5, 5))
        ax.plot(traj.ee[:, 0], traj.ee[:, 1], label="end effector")
        ax.plot(traj.ee[0, 0], traj.ee[0, 1], "go", label="start")
        ax.plot(0.0, 0.0, "k^", label="joint axes")
        ax.set(xlabel="x [m]", ylabel="y [m]", title="end-effector path")
        ax.set_aspect("equal")
        ax.legend(fontsize=7)
        files.append(save(fig, out / f"{prefix}_workspace.png", dpi=110))
    return files
