"""Robot models: description files, symbolic CasADi dynamics, numeric backend.

Entry point: :func:`load_robot` reads a TOML robot file and returns a
:class:`SerialRobot` (``kind = "serial"``, the default) or a closed-chain robot
(``kind = "closed_chain"``), or the
armature-controlled DC motor of the Rueda Meza thesis (``kind = "dc_motor"``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dynamics.description import Link, SerialDescription, load_toml, parse_serial
from dynamics.serial import SerialRobot

__all__ = ["load_robot", "SerialRobot", "SerialDescription", "Link"]


def load_robot(path: str | Path, compiled: bool = True) -> Any:
    """Load a robot description file (TOML) and build its model.

    Args:
        path: the robot file.
        compiled: compile numeric functions to C when a compiler is present.

    Raises:
        robocert.errors.RobotFileError: the file is missing or invalid; the
            message names the file, the item and the field.
    """
    data = load_toml(path)
    kind = data.get("kind", "serial")
    if kind == "closed_chain":
        from dynamics.closed import ClosedChainRobot, parse_closed_chain

        return ClosedChainRobot(parse_closed_chain(data, str(path)), compiled=compiled)
    if kind == "dc_motor":
        from dynamics.plants import parse_dc_motor

        return parse_dc_motor(data, str(path), compiled=compiled)
    return SerialRobot(parse_serial(data, str(path)), compiled=compiled)
