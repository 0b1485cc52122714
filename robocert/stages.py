"""The pipeline stages behind the CLI: certify, plan, simulate.

Each stage reads a :class:`robocert.tasks.Task`, writes its files into a
staging folder and moves them into ``out`` only when it succeeds (see
:func:`robocert.io.output_dir`), so a failed stage leaves nothing
half-written. Data flows one way: robot file -> model -> certificate -> plan
-> simulation -> report; each stage reads the JSON of the one before it from
``out`` when present.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from robocert.budget import check_robot_file
from robocert.dynamics import load_robot
from robocert.dynamics.closed import ClosedChainRobot
from robocert.dynamics.serial import SerialRobot
from robocert.errors import ModelError, RobotFileError, TaskFileError
from robocert.io import output_dir
from robocert.pipeline import certify_domain, certify_serial
from robocert.pipeline import plan as plan_stage
from robocert.pipeline import simulate as simulate_stage
from robocert.tasks import Task

__all__ = ["certify", "plan", "simulate"]


def task_robot(task: Task) -> Any:
    """The task's robot model; a robot file that cannot be read at all is blamed on the task.

    A task names its robot in its ``robot`` field: when that file is not a
    robot file at all (not TOML, not found), the message names the task file
    and that field as well as the file it resolved to.
    """
    try:
        warning = check_robot_file(task.robot_path)  # refuses a model above the budget
        if warning:
            print(f"robocert: warning: {warning}", file=sys.stderr)
        return load_robot(task.robot_path)
    except RobotFileError as exc:
        if task.path is None or exc.item or exc.field:
            raise
        raise TaskFileError(task.path, "", "robot",
                            f"names {task.robot_path}, which is not a usable robot file: "
                            f"{exc.reason}") from None


def certify(task: Task, out: Path) -> dict[str, Any]:
    """Serial robots: classes and uniform bounds; closed chains: the domain certificate.

    The certificate carries a ``source`` block (:mod:`robocert.provenance`) so
    that later stages can check it belongs to their robot and settings.
    """
    robot = task_robot(task)
    with output_dir(out, stage="certify") as stage:
        if isinstance(robot, SerialRobot):
            return certify_serial.run(robot, task, stage)
        if isinstance(robot, ClosedChainRobot):
            return certify_domain.run(robot, task, stage)
        raise ModelError(f"{task.robot_path}: robocert certify handles serial and closed-chain "
                         f"robots, not a {type(robot).__name__}")


def plan(task: Task, out: Path) -> dict[str, Any]:
    """A certified trajectory for the task's [plan] section."""
    robot = task_robot(task)
    with output_dir(out, stage="plan") as stage:
        return plan_stage.run(robot, task, stage, Path(out))


def simulate(task: Task, out: Path) -> dict[str, Any]:
    """Closed-loop simulation and verification of the task's [simulate] section."""
    robot = task_robot(task)
    with output_dir(out, stage="simulate") as stage:
        return simulate_stage.run(robot, task, stage, Path(out))
