"""``robocert demo``: the models of the bundled example robots at one configuration."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dynamics import load_robot

__all__ = ["run_demo", "DEFAULT_ROBOTS"]

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "robots"
DEFAULT_ROBOTS = (_EXAMPLES / "puma560.toml", _EXAMPLES / "rr.toml")


def _fmt(a: np.ndarray) -> str:
    return np.array2string(np.asarray(a), precision=4, suppress_small=True, max_line_width=110)


def run_demo(paths: Sequence[Path] | None = None, q_deg: float = 30.0) -> None:
    """Print D, g, dg/dq and the nonzero Christoffel symbols of each robot.

    The configuration is q_i = ``q_deg`` degrees for revolute joints (0.1 m for
    prismatic ones) and qd_i = 1.
    """
    for path in paths or DEFAULT_ROBOTS:
        robot = load_robot(path)
        if not hasattr(robot, "christoffel"):
            print(f"{robot.name}: closed chain, {robot.n} actuated of {robot.n_full} joints\n")
            continue
        q = np.array([np.radians(q_deg) if l.revolute else 0.1 for l in robot.desc.links])
        dq = np.ones(robot.n)
        print(f"=== {robot.name} ({robot.joint_types}), from {path}")
        print(robot.dh_table())
        print(f"q = {_fmt(q)} (rad), qdot = {_fmt(dq)} (rad/s)")
        print("D(q) [eq. 2.3] =\n" + _fmt(robot.D(q)))
        print("g(q) [N m] =\n" + _fmt(robot.g(q)))
        print("dg/dq(q) [eq. 3.9] =\n" + _fmt(robot.dg(q)))
        print("C(q, qdot) [eq. 2.2] =\n" + _fmt(robot.C(q, dq)))
        chris = robot.christoffel(q)
        nz = [(i, j, k) for i, j, k in zip(*np.nonzero(np.abs(chris) > 1e-12), strict=True)]
        print(f"Christoffel symbols c_ijk [eq. 2.23]: {len(nz)} nonzero of {chris.size}")
        for i, j, k in nz[:12]:
            print(f"  c_{i + 1}{j + 1}{k + 1} = {chris[i, j, k]: .6f}")
        if len(nz) > 12:
            print(f"  ... ({len(nz) - 12} more)")
        print()
