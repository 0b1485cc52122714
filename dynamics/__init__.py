"""Robot models: description files, symbolic CasADi dynamics, numeric backend.

Entry point: :func:`load_robot` reads a TOML robot file and returns a
:class:`SerialRobot` (``kind = "serial"``, the default), a
:class:`~robocert.dynamics.closed.ClosedChainRobot` (``kind = "closed_chain"``)
or the armature-controlled DC motor of the Rueda Meza thesis,
:class:`~robocert.dynamics.plants.DCMotor` (``kind = "dc_motor"``). All of them
satisfy the :class:`~robocert.dynamics.model.Robot` protocol.

A serial robot may also come as a URDF file (``robot.urdf``, see
:mod:`robocert.dynamics.urdf`) or as a TOML overlay that names one and adds
what URDF lacks (a top-level ``urdf`` key, see
:mod:`robocert.dynamics.urdf_overlay`).
"""

from __future__ import annotations

from pathlib import Path

from robocert.dynamics.closed import ClosedChainRobot, parse_closed_chain
from robocert.dynamics.description import Link, SerialDescription, parse_serial
from robocert.dynamics.model import Robot
from robocert.dynamics.plants import DCMotor, parse_dc_motor
from robocert.dynamics.serial import SerialRobot
from robocert.dynamics.urdf import load_urdf
from robocert.dynamics.urdf_overlay import parse_urdf_overlay
from robocert.errors import RobotFileError
from robocert.fields import is_urdf_overlay, load_toml, robot_files

__all__ = [
    "ROBOT_KINDS",
    "ClosedChainRobot",
    "DCMotor",
    "Link",
    "Robot",
    "SerialDescription",
    "SerialRobot",
    "load_robot",
    "robot_files",
]

#: The values of a robot file's ``kind`` (``"serial"`` when it is absent).
ROBOT_KINDS = ("serial", "closed_chain", "dc_motor")


def load_robot(path: str | Path, compiled: bool = True, tip: str | None = None
               ) -> SerialRobot | ClosedChainRobot | DCMotor:
    """Load a robot description file (TOML, or URDF by the ``.urdf`` suffix) and build its model.

    A ``.urdf`` file gives a :class:`SerialRobot` of the chain from its root link
    to ``tip`` (default: see :mod:`robocert.dynamics.urdf`); a TOML file with a
    ``urdf`` key is an overlay (:mod:`robocert.dynamics.urdf_overlay`).

    The file's ``kind`` selects the model: ``"serial"`` (the default, see
    :mod:`robocert.dynamics.description`) gives a :class:`SerialRobot`,
    ``"closed_chain"`` (see :mod:`robocert.dynamics.closed_description`) a
    :class:`ClosedChainRobot`, ``"dc_motor"`` (see :mod:`robocert.dynamics.plants`)
    a :class:`DCMotor`. Each satisfies :class:`Robot`.

    Args:
        path: the robot file.
        compiled: compile numeric functions to C when a compiler is present.
        tip: the tip link of a URDF file's chain (``.urdf`` files only; an overlay
            names it with its own ``tip`` key).

    Returns:
        the model of the file's kind.

    Raises:
        robocert.errors.RobotFileError: the file is missing, unreadable or invalid
            (unknown ``kind`` included); the message names the file, the item and
            the field.
    """
    if Path(path).suffix.lower() == ".urdf":
        return SerialRobot(load_urdf(path, tip=tip), compiled=compiled)
    if tip is not None:
        raise RobotFileError(path, "", "", "tip= applies to .urdf files; an overlay file "
                                           "names its tip with tip = \"link\"")
    data = load_toml(path)
    if is_urdf_overlay(data):
        return SerialRobot(parse_urdf_overlay(data, str(path)), compiled=compiled)
    kind = data.get("kind", "serial")
    if not isinstance(kind, str) or kind not in ROBOT_KINDS:
        allowed = ", ".join(repr(k) for k in ROBOT_KINDS)
        raise RobotFileError(path, "robot", "kind",
                             f"unknown robot kind {kind!r}; allowed kinds: {allowed}")
    if kind == "closed_chain":
        return ClosedChainRobot(parse_closed_chain(data, str(path)), compiled=compiled)
    if kind == "dc_motor":
        return parse_dc_motor(data, str(path), compiled=compiled)
    return SerialRobot(parse_serial(data, str(path)), compiled=compiled)
