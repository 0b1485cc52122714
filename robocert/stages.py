"""The pipeline stages behind the CLI: certify, plan, simulate.

Each stage reads a :class:`robocert.tasks.Task`, writes its files into a
staging folder and moves them into ``out`` only when it succeeds (see
:func:`robocert.io.output_dir`), so a failed stage leaves nothing
half-written. Data flows one way: robot file -> model -> certificate -> plan
-> simulation -> report; each stage reads the JSON of the one before it from
``out`` when present.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dynamics.serial import SerialRobot
from robocert.errors import ModelError
from robocert.io import output_dir
from robocert.tasks import Task

__all__ = ["certify", "plan", "simulate"]


def certify(task: Task, out: Path) -> dict[str, Any]:
    """Serial robots: classes and uniform bounds; closed chains: the domain certificate.

    The certificate carries a ``source`` block (:mod:`robocert.provenance`) so
    that later stages can check it belongs to their robot and settings.
    """
    robot = task.robot()
    with output_dir(out) as stage:
        if isinstance(robot, SerialRobot):
            from certifier import serial_certificate

            return serial_certificate.run(robot, task, stage)
        if hasattr(robot, "n_full"):
            from certifier import domain

            return domain.run(robot, task, stage)
        raise ModelError(f"{task.robot_path}: robocert certify handles serial and closed-chain "
                         f"robots, not a {type(robot).__name__}")


def plan(task: Task, out: Path) -> dict[str, Any]:
    """A certified trajectory for the task's [plan] section."""
    from planner import run

    robot = task.robot()
    with output_dir(out) as stage:
        return run.run(robot, task, stage, Path(out))


def simulate(task: Task, out: Path) -> dict[str, Any]:
    """Closed-loop simulation and verification of the task's [simulate] section."""
    from certifier import verification

    robot = task.robot()
    with output_dir(out) as stage:
        return verification.run(robot, task, stage, Path(out))
