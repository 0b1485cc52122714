"""``robocert demo`` and ``robocert show``: the bundled examples.

``robocert show ROBOT...`` (and ``robocert demo --models-only``) print the
models of robots at one configuration: D, g, dg/dq and the nonzero Christoffel
symbols (:func:`print_models`). ``robocert demo [--out DIR]`` runs the RPDR
circle task end to end, as ``robocert run examples/tasks/rpdr_circle.toml
--out DIR`` (default ``out/demo``): domain certificate, certified trajectory,
closed-loop simulation and ``DIR/report.html``, then prints the run's
five-line summary.

The files the demo reads ship with the package (``robocert/data/``: copies of
``examples/tasks/rpdr_circle.toml`` and of the robot files ``rpdr.toml``,
``puma560.toml``, ``rr.toml`` of ``examples/robots/``), so the demo runs from an
installed wheel as from a checkout. An installation without them is refused with
a message naming the missing file and the command that takes a path instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robocert.dynamics import load_robot
from robocert.errors import InputError

__all__ = ["run_demo", "print_models", "show", "DATA", "DEFAULT_ROBOTS", "DEMO_TASK",
           "DEMO_ROBOT"]

#: The example files shipped with the package (``robots/``, ``tasks/``).
DATA = Path(__file__).resolve().parent / "data"
#: The robots ``robocert demo --models-only`` prints without ``--robots``.
DEFAULT_ROBOTS = (DATA / "robots" / "puma560.toml", DATA / "robots" / "rr.toml")
#: The task ``robocert demo`` runs, and the robot file it names.
DEMO_TASK = DATA / "tasks" / "rpdr_circle.toml"
DEMO_ROBOT = DATA / "robots" / "rpdr.toml"


def _bundled(path: Path, instead: str) -> Path:
    """``path`` when this installation holds it, else an error saying what to run instead.

    Raises:
        InputError: the file is missing (an installation without the package data).
    """
    if not path.is_file():
        raise InputError(path, "", "", f"this installation of robocert lacks the example "
                                       f"file of the demo; {instead}")
    return path


def _fmt(a: np.ndarray) -> str:
    return np.array2string(np.asarray(a), precision=4, suppress_small=True, max_line_width=110)


def run_demo(paths: Sequence[Path] | None = None, out: Path | None = None) -> list[str]:
    """Without ``out``: print the models of ``paths`` (default :data:`DEFAULT_ROBOTS`).
    With ``out``: run :data:`DEMO_TASK` into ``out`` and print its five-line summary,
    which is returned."""
    if out is None:
        print_models(paths)
        return []
    instead = "run a task file instead: robocert run TASK.toml --out DIR"
    task = _bundled(DEMO_TASK, instead)
    _bundled(DEMO_ROBOT, instead)
    from robocert.pipeline.run import run_task
    from robocert.tasks import load_task

    outcome = run_task(load_task(task), Path(out))
    print("\n".join(outcome.summary))
    return outcome.summary


def show(paths: Sequence[Path]) -> None:
    """``robocert show``: the models of robot files, or of the robots that task files name."""
    from robocert.tasks import load_task

    print_models([load_task(p).robot_path for p in paths])


def print_models(paths: Sequence[Path] | None = None, q_deg: float = 30.0) -> None:
    """Print D, g, dg/dq and the nonzero Christoffel symbols of each robot.

    The configuration is q_i = ``q_deg`` degrees for revolute joints (0.1 m for
    prismatic ones) and qd_i = 1.
    """
    instead = "name robot files instead: robocert show ROBOT.toml"
    for path in paths or [_bundled(p, instead) for p in DEFAULT_ROBOTS]:
        robot = load_robot(path)
        if hasattr(robot, "n_full"):
            print(f"{robot.name}: closed chain, {robot.n} actuated of {robot.n_full} joints\n")
            continue
        if not hasattr(robot, "christoffel"):
            q, dq = np.zeros(robot.n), np.ones(robot.n)
            print(f"=== {robot.name}, from {path}: a {robot.n}-dof plant")
            print(f"D = {_fmt(robot.D(q))}, C(q, qdot) = {_fmt(robot.C(q, dq))}, "
                  f"g = {_fmt(robot.g(q))} at q = 0, qdot = 1\n")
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
