"""URDF overlay files: a TOML file that names a URDF file and adds what URDF lacks.

Example (``examples/robots/ur5_overlay.toml``)::

    urdf = "ur5.urdf"                  # relative to this file
    name = "UR5"                       # optional (default: the URDF robot name)
    tip = "tool0"                      # optional: the chain's tip link
    gravity = [0.0, 0.0, -9.81]        # optional: m/s^2, root link frame

    [base]                             # optional: as in serial robot files
    position = [0.0, 0.0, 0.0]

    [joint.shoulder_pan_joint]         # optional, one table per chain joint
    rotor_inertia = 0.5                # kg m^2 (kg), reflected to the joint
    gear_ratio = 100.0                 # joint torque = gear_ratio * motor torque
    motor_torque_max = 1.5             # N m at the motor
    viscous = 0.0                      # N m s/rad (N s/m), replaces <dynamics damping>
    coulomb = 0.0                      # N m (N), replaces <dynamics friction>
    acceleration_max = 300.0           # deg/s^2 (m/s^2)

``load_robot`` recognises an overlay by its ``urdf`` key (``kind``, if given,
must be ``"serial"``). Without ``motor_torque_max`` the URDF ``<limit effort>``
is the joint-side limit, so the motor limit is ``effort / gear_ratio``. Every
number obeys the ranges of :mod:`robocert.dynamics.description`, and every
error names the overlay file, the table (``joint 'name'``) and the field.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from robocert.dynamics.description import (
    MAX_ACCELERATION,
    MAX_FRICTION,
    MAX_GEAR_RATIO,
    MAX_INERTIA,
    MAX_TORQUE,
    SerialDescription,
    parse_base,
    parse_gravity,
)
from robocert.dynamics.urdf import chain_description, choose_tip, parse_urdf, read_urdf
from robocert.errors import RobotFileError
from robocert.fields import FieldReader, overlay_urdf_path

__all__ = ["parse_urdf_overlay"]

_TOP_KEYS = ("urdf", "kind", "name", "description", "tip", "gravity", "base", "joint")
_JOINT_KEYS = ("rotor_inertia", "gear_ratio", "motor_torque_max", "viscous", "coulomb",
               "acceleration_max")


def parse_urdf_overlay(data: Mapping[str, Any], file: str) -> SerialDescription:
    """Validate an overlay, read its URDF file and apply the per-joint additions."""
    r = FieldReader(file, "robot", data)
    r.check_keys(_TOP_KEYS, ("urdf",))
    if r.has("kind") and data["kind"] != "serial":
        raise r.fail("kind", f"expected 'serial' (or no kind) in a URDF overlay, got "
                             f"{data['kind']!r}")
    r.string("description", "")
    urdf_path = overlay_urdf_path(data, file)
    tree = parse_urdf(read_urdf(urdf_path), str(urdf_path))
    tip = r.string("tip") if r.has("tip") else None
    if tip is not None and tip not in tree.bodies:
        raise r.fail("tip", f"no link named {tip!r} in {urdf_path.name} "
                            f"(links: {', '.join(tree.bodies)})")
    tip = choose_tip(tree, tip)
    desc, moving = chain_description(tree, tip, gravity=parse_gravity(r),
                                     name=r.string("name", tree.name))
    if r.has("base"):
        pos, rot = parse_base(data["base"], file)
        desc = dataclasses.replace(desc, base_position=pos, base_rotation=rot)
    tables = data.get("joint", {})
    if not isinstance(tables, Mapping):
        raise r.fail("joint", "expected tables [joint.<name>]")
    names = [j.name for j in moving]
    for key in tables:
        if key not in names:
            raise RobotFileError(file, f"joint '{key}'", "",
                                 f"not a moving joint of the chain {tree.root!r} -> {tip!r} "
                                 f"(joints: {', '.join(names)})")
    links = []
    for link, joint in zip(desc.links, moving, strict=True):
        table = tables.get(joint.name)
        links.append(link if table is None else _apply(link, table, file, joint.name,
                                                       joint.effort))
    return dataclasses.replace(desc, links=tuple(links), source=str(file))


def _apply(link: Any, table: Any, file: str, joint: str, effort: float | None) -> Any:
    """``link`` with the fields of one ``[joint.<name>]`` table."""
    item = f"joint '{joint}'"
    if not isinstance(table, Mapping):
        raise RobotFileError(file, item, "", "expected a table")
    r = FieldReader(file, item, table)
    r.check_keys(_JOINT_KEYS)
    rev = link.revolute
    gear = r.number("gear_ratio", link.gear_ratio, positive=True, maximum=MAX_GEAR_RATIO)
    motor = r.optional_number("motor_torque_max", positive=True, maximum=MAX_TORQUE,
                              unit="N m")
    if motor is None and effort is not None:
        motor = effort / gear
    amax = r.optional_number("acceleration_max", positive=True, maximum=MAX_ACCELERATION,
                             unit="deg/s^2" if rev else "m/s^2")
    return dataclasses.replace(
        link,
        rotor_inertia=r.number("rotor_inertia", link.rotor_inertia, nonnegative=True,
                               maximum=MAX_INERTIA, unit="kg m^2" if rev else "kg"),
        gear_ratio=gear,
        motor_torque_max=motor,
        viscous=r.number("viscous", link.viscous, nonnegative=True, maximum=MAX_FRICTION),
        coulomb=r.number("coulomb", link.coulomb, nonnegative=True, maximum=MAX_FRICTION),
        acceleration_max=link.acceleration_max if amax is None
        else amax * (math.pi / 180.0 if rev else 1.0),
    )
