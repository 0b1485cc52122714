"""``robocert demo``: the bundled examples, from the model to the verified controller.

Prints the models of the PUMA 560 and the RR arm at one configuration, then
runs the whole pipeline on the RPDR circle task (domain certificate, certified
trajectory, closed-loop simulation) and on the RR arm (serial certificate),
writing every stage's files under ``--out`` (default ``out/demo``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dynamics import load_robot

__all__ = ["run_demo", "print_models", "DEFAULT_ROBOTS"]

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DEFAULT_ROBOTS = (_EXAMPLES / "robots" / "puma560.toml", _EXAMPLES / "robots" / "rr.toml")


def _fmt(a: np.ndarray) -> str:
    return np.array2string(np.asarray(a), precision=4, suppress_small=True, max_line_width=110)


def run_demo(paths: Sequence[Path] | None = None, out: Path | None = None) -> None:
    """Print the models; with ``out``, also run the pipeline on the bundled tasks."""
    print_models(paths)
    if out is None:
        return
    from robocert import stages
    from robocert.io import read_json
    from robocert.tasks import load_task

    rr = Path(out) / "rr"
    cert = stages.certify(load_task(_EXAMPLES / "robots" / "rr.toml"), rr)
    bounds = ", ".join(f"{k} = {v['value']:.4g}" for k, v in cert["bounds"].items())
    cls = cert["classes"]
    print(f"RR arm certificate ({rr}): BD = {cls['BD']}, BGJ = {cls['BGJ']}, {bounds}")
    circle = Path(out) / "rpdr_circle"
    task = load_task(_EXAMPLES / "tasks" / "rpdr_circle.toml")
    dom = stages.certify(task, circle)
    rs = dom["restart"]
    restarts = (f"; restarting from the previous iterate r* = {rs['r']:.5f} rad, "
                f"m* = {rs['m']}" if rs.get("valid") else "; restarts not covered")
    print(f"RPDR domain certificate ({circle}): c1 = {dom['c1']['value']:.4f}, "
          f"c2 = {dom['c2']['value']:.4f}, r = {dom['r']:.5f} rad, m = {dom['m']}{restarts}")
    stages.plan(task, circle)
    plan = read_json(circle / "plan.json")
    print(f"RPDR circle plan: {plan['duration']:.4f} s, max ||qdot|| <= "
          f"{plan['qdot_norm_max']:.4f} rad/s (v_max = {plan['v_max']:.4f}), "
          f"verified: {plan['verified']}")
    stages.simulate(task, circle)
    sim = read_json(circle / "simulation.json")
    within = {True: "within the guarantee", False: "OUTSIDE the guarantee",
              None: "not certified"}[sim.get("within_guarantee")]
    print(f"RPDR circle simulation: max tracking error {sim['max_tracking_error']:.2e} rad, "
          f"sigma error after the iterations <= {sim['max_sigma_error_after']:.1e} rad, "
          f"verdict: {sim['verdict']}, {within}")
    print(f"reports: {rr / 'report.md'}, {circle / 'report.md'}")


def print_models(paths: Sequence[Path] | None = None, q_deg: float = 30.0) -> None:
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
