"""Robot description files: parsing and validation (no CasADi here).

A serial robot is described in TOML as a list of links in the modified
Denavit-Hartenberg convention of Craig (Table 2.1 and Fig. 2.1 of the
Gunawardana thesis): the transform from frame i-1 to frame i is

    T_{i-1}^i = Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(theta_i) Trans_z(d_i),

with ``theta_i = theta + q_i`` for a revolute joint and ``d_i = d + q_i`` for a
prismatic one. Angles are degrees in files and radians everywhere in the API.

Example (``examples/robots/rr.toml``)::

    name = "RR arm"
    gravity = [0.0, -9.81, 0.0]        # m/s^2, base frame

    [[link]]
    name = "upper arm"
    joint = "R"                        # "R" revolute or "P" prismatic
    alpha = 0.0                        # deg, alpha_{i-1}
    a = 0.0                            # m,   a_{i-1}
    d = 0.0                            # m
    theta = 0.0                        # deg, offset added to q_i
    mass = 1.0                         # kg
    com = [0.35, 0.0, 0.0]             # m, centre of mass in frame i
    inertia = [0.0, 0.0, 0.04]         # kg m^2 about the CoM, frame i:
                                       # 3 (diagonal), 6 (xx, yy, zz, xy, xz, yz) or 3x3
    limits = [-180.0, 180.0]           # optional: deg (R) or m (P)
    rotor_inertia = 0.0                # optional: kg m^2, reflected to the joint
    viscous = 0.0                      # optional: N m s/rad (N s/m)
    coulomb = 0.0                      # optional: N m (N)
    gear_ratio = 1.0                   # optional: joint torque = gear_ratio * motor torque
    motor_torque_max = 2.0             # optional: N m at the motor
    velocity_max = 3.0                 # optional: deg/s (R) or m/s (P)
    acceleration_max = 30.0            # optional: deg/s^2 (R) or m/s^2 (P)

An optional ``[base]`` table places the base frame in the world:
``position = [x, y, z]`` (m) and ``rpy = [roll, pitch, yaw]`` (deg, applied as
Rz(yaw) Ry(pitch) Rx(roll)).

Every violation raises :class:`robocert.errors.RobotFileError` naming the file,
the link and the field. Nothing from a file is ever evaluated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from robocert.errors import InputError, RobotFileError

__all__ = [
    "FieldReader",
    "Link",
    "SerialDescription",
    "load_toml",
    "parse_serial",
    "parse_link",
    "parse_base",
    "rpy_matrix",
]

_LINK_REQUIRED = ("joint", "alpha", "a", "d", "theta", "mass", "com", "inertia")
_LINK_OPTIONAL = (
    "name", "limits", "rotor_inertia", "viscous", "coulomb", "gear_ratio",
    "motor_torque_max", "velocity_max", "acceleration_max",
)
_SERIAL_KEYS = ("name", "kind", "gravity", "base", "link", "description")


@dataclass(frozen=True)
class Link:
    """One link of a serial chain, SI units and radians.

    Attributes:
        name: link name used in messages.
        joint: ``"R"`` (revolute) or ``"P"`` (prismatic).
        alpha: twist alpha_{i-1} (rad).
        a: length a_{i-1} (m).
        d: offset d_i (m); for a prismatic joint d_i = d + q_i.
        theta: angle offset (rad); for a revolute joint theta_i = theta + q_i.
        mass: m_i (kg), >= 0 (0 for a link whose mass is lumped elsewhere).
        com: c_i, centre of mass in frame i (m), shape (3,).
        inertia: I_i about the centre of mass in frame i (kg m^2), shape (3, 3).
        limits: (lower, upper) of q_i (rad or m), or None.
        rotor_inertia: inertia reflected to the joint, added to D_ii (kg m^2 or kg).
        viscous: viscous friction coefficient.
        coulomb: Coulomb friction level.
        gear_ratio: joint torque per unit motor torque.
        motor_torque_max: motor torque limit (N m), or None.
        velocity_max: joint speed limit (rad/s or m/s), or None.
        acceleration_max: joint acceleration limit (rad/s^2 or m/s^2), or None.
    """

    name: str
    joint: str
    alpha: float
    a: float
    d: float
    theta: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    limits: tuple[float, float] | None = None
    rotor_inertia: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    gear_ratio: float = 1.0
    motor_torque_max: float | None = None
    velocity_max: float | None = None
    acceleration_max: float | None = None

    @property
    def revolute(self) -> bool:
        """True for a revolute joint."""
        return self.joint == "R"

    @property
    def torque_max(self) -> float | None:
        """Joint-side torque (force) limit gear_ratio * motor_torque_max, or None."""
        if self.motor_torque_max is None:
            return None
        return self.gear_ratio * self.motor_torque_max


@dataclass(frozen=True)
class SerialDescription:
    """A validated serial robot: links, gravity, base placement and its source file."""

    name: str
    links: tuple[Link, ...]
    gravity: np.ndarray
    base_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    source: str = "<memory>"

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def joint_types(self) -> str:
        """Joint types as a string, e.g. ``"RRP"``."""
        return "".join(link.joint for link in self.links)


def load_toml(path: str | Path, error: type[RobotFileError] = RobotFileError) -> dict[str, Any]:
    """Read a TOML file with the standard library, turning failures into ``error``."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(path, "", "", "file not found") from None
    except IsADirectoryError:
        raise error(path, "", "", "is a directory, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(path, "", "", f"not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise error(path, "", "", f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                                  f"offset {exc.start}); TOML files must be UTF-8") from None
    except OSError as exc:
        raise error(path, "", "", f"cannot be read ({exc.strerror or exc})") from None


def _count_words(lengths: tuple[int, ...]) -> str:
    """``(3,)`` -> "3 numbers", ``(1, 1)`` -> "1 number", ``(3, 6, 9)`` -> "3, 6 or 9 numbers"."""
    uniq = list(dict.fromkeys(lengths))
    words = [str(k) for k in uniq]
    text = words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]
    return text + (" number" if uniq == [1] else " numbers")


class FieldReader:
    """Typed field access to one TOML table that names the file, item and field on any error.

    Args:
        file: the file the table came from (used in messages).
        item: the item inside the file, e.g. ``"link 2 (forearm)"`` or ``"[domain]"``.
        table: the parsed table.
        error: the :class:`~robocert.errors.InputError` subclass to raise.
        origins: optional per-field file names (e.g. ``"--set"`` for CLI overrides).
    """

    def __init__(self, file: str, item: str, table: Mapping[str, Any],
                 error: type[InputError] = RobotFileError,
                 origins: Mapping[str, str] | None = None) -> None:
        self.file, self.item, self.table, self.error = file, item, table, error
        self.origins = origins or {}

    def fail(self, fld: str, reason: str) -> InputError:
        return self.error(self.origins.get(fld, self.file), self.item, fld, reason)

    def check_keys(self, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> None:
        for key in self.table:
            if key not in allowed:
                raise self.fail(key, f"unknown key (allowed: {', '.join(allowed)})")
        for key in required:
            if key not in self.table:
                raise self.fail(key, "missing required field")

    def has(self, fld: str) -> bool:
        return fld in self.table

    def number(self, fld: str, default: float | None = None, *, positive: bool = False,
               nonnegative: bool = False) -> float:
        if fld not in self.table:
            if default is None:
                raise self.fail(fld, "missing required field")
            return default
        val = self.table[fld]
        if isinstance(val, bool) or not isinstance(val, int | float):
            raise self.fail(fld, f"expected a number, got {type(val).__name__} {val!r}")
        val = float(val)
        if not math.isfinite(val):
            raise self.fail(fld, f"must be finite, got {val}")
        if positive and val <= 0.0:
            raise self.fail(fld, f"must be > 0, got {val}")
        if nonnegative and val < 0.0:
            raise self.fail(fld, f"must be >= 0, got {val}")
        return val

    def optional_number(self, fld: str, *, positive: bool = False) -> float | None:
        if fld not in self.table:
            return None
        return self.number(fld, positive=positive)

    def vector(self, fld: str, length: int | tuple[int, ...]) -> np.ndarray:
        if fld not in self.table:
            raise self.fail(fld, "missing required field")
        val = self.table[fld]
        lengths = (length,) if isinstance(length, int) else length
        if not isinstance(val, list):
            raise self.fail(fld, f"expected a list of {_count_words(lengths)}, "
                                 f"got {type(val).__name__}")
        flat: list[Any] = []
        for entry in val:
            flat.extend(entry if isinstance(entry, list) else [entry])
        if len(flat) not in lengths:
            raise self.fail(fld, f"expected {_count_words(lengths)}, got {len(flat)}")
        for entry in flat:
            if isinstance(entry, bool) or not isinstance(entry, int | float):
                raise self.fail(fld, f"expected numbers, got {entry!r}")
        arr = np.asarray(flat, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.fail(fld, "must contain finite numbers only (no nan/inf)")
        return arr

    def boolean(self, fld: str, default: bool) -> bool:
        if fld not in self.table:
            return default
        val = self.table[fld]
        if not isinstance(val, bool):
            raise self.fail(fld, f"expected true or false, got {val!r}")
        return val

    def integer(self, fld: str, default: int | None = None, *, minimum: int | None = None) -> int:
        if fld not in self.table:
            if default is None:
                raise self.fail(fld, "missing required field")
            return default
        val = self.table[fld]
        if isinstance(val, bool) or not isinstance(val, int):
            raise self.fail(fld, f"expected an integer, got {val!r}")
        if minimum is not None and val < minimum:
            raise self.fail(fld, f"must be >= {minimum}, got {val}")
        return val

    def string(self, fld: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        if fld not in self.table:
            if default is None:
                raise self.fail(fld, "missing required field")
            return default
        val = self.table[fld]
        if not isinstance(val, str):
            raise self.fail(fld, f"expected a string, got {type(val).__name__} {val!r}")
        if choices and val not in choices:
            raise self.fail(fld, f"must be one of {', '.join(map(repr, choices))}, got {val!r}")
        return val


def _inertia_matrix(reader: FieldReader) -> np.ndarray:
    raw = reader.table.get("inertia")
    is_matrix = isinstance(raw, list) and len(raw) == 3 and all(isinstance(r, list) for r in raw)
    vals = reader.vector("inertia", (3, 6, 9))
    if vals.size == 9 and not is_matrix:
        raise reader.fail("inertia", "9 numbers must be given as a 3x3 nested list")
    if vals.size == 3:
        inertia = np.diag(vals)
    elif vals.size == 6:
        xx, yy, zz, xy, xz, yz = vals
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    else:
        inertia = vals.reshape(3, 3)
        tol = 1e-12 * max(1.0, float(np.abs(inertia).max()))
        if not np.allclose(inertia, inertia.T, rtol=0.0, atol=tol):
            raise reader.fail("inertia", f"must be symmetric, got {inertia.tolist()}")
        inertia = 0.5 * (inertia + inertia.T)
    eig = np.linalg.eigvalsh(inertia)
    if eig.min() < -1e-12 * max(1.0, eig.max()):
        raise reader.fail("inertia", f"must be positive semidefinite, eigenvalues {eig.tolist()}")
    return inertia


def parse_link(table: Any, file: str, index: int,
               error: type[RobotFileError] = RobotFileError) -> Link:
    """Validate one ``[[link]]`` table (1-based ``index`` for messages)."""
    if not isinstance(table, Mapping):
        raise error(file, f"link {index}", "", "expected a table")
    label = f"link {index}"
    if isinstance(table.get("name"), str):
        label += f" ({table['name']})"
    r = FieldReader(file, label, table, error)
    r.check_keys(_LINK_REQUIRED + _LINK_OPTIONAL, _LINK_REQUIRED)
    joint = r.string("joint", choices=("R", "P"))
    limits = None
    if r.has("limits"):
        lim = r.vector("limits", 2)
        if lim[0] > lim[1]:
            raise r.fail("limits", f"lower {lim[0]} > upper {lim[1]}")
        if joint == "R":
            lim = np.deg2rad(lim)
        limits = (float(lim[0]), float(lim[1]))
    scale = math.pi / 180.0 if joint == "R" else 1.0
    vmax = r.optional_number("velocity_max", positive=True)
    amax = r.optional_number("acceleration_max", positive=True)
    return Link(
        name=r.string("name", f"link{index}"),
        joint=joint,
        alpha=math.radians(r.number("alpha")),
        a=r.number("a"),
        d=r.number("d"),
        theta=math.radians(r.number("theta")),
        mass=r.number("mass", nonnegative=True),
        com=r.vector("com", 3),
        inertia=_inertia_matrix(r),
        limits=limits,
        rotor_inertia=r.number("rotor_inertia", 0.0, nonnegative=True),
        viscous=r.number("viscous", 0.0, nonnegative=True),
        coulomb=r.number("coulomb", 0.0, nonnegative=True),
        gear_ratio=r.number("gear_ratio", 1.0, positive=True),
        motor_torque_max=r.optional_number("motor_torque_max", positive=True),
        velocity_max=None if vmax is None else vmax * scale,
        acceleration_max=None if amax is None else amax * scale,
    )


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation Rz(yaw) Ry(pitch) Rx(roll), angles in radians."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def parse_base(table: Any, file: str, item: str = "base",
               error: type[RobotFileError] = RobotFileError) -> tuple[np.ndarray, np.ndarray]:
    """Validate a ``[base]`` table: returns (position (3,), rotation (3, 3))."""
    if not isinstance(table, Mapping):
        raise error(file, item, "", "expected a table with 'position' and/or 'rpy'")
    r = FieldReader(file, item, table, error)
    r.check_keys(("position", "rpy"))
    pos = r.vector("position", 3) if r.has("position") else np.zeros(3)
    rot = rpy_matrix(*np.deg2rad(r.vector("rpy", 3))) if r.has("rpy") else np.eye(3)
    return pos, rot


def parse_serial(data: Mapping[str, Any], file: str,
                 error: type[RobotFileError] = RobotFileError,
                 item: str = "robot") -> SerialDescription:
    """Validate the tables of a serial robot (top level of a robot file, or a chain)."""
    r = FieldReader(file, item, data, error)
    r.check_keys(_SERIAL_KEYS, ("link",))
    if r.has("kind") and data["kind"] != "serial":
        raise r.fail("kind", f"expected 'serial' here, got {data['kind']!r}")
    r.string("description", "")
    links_raw = data["link"]
    if not isinstance(links_raw, list) or not links_raw:
        raise r.fail("link", "expected at least one [[link]] table")
    links = tuple(parse_link(t, file, i + 1, error) for i, t in enumerate(links_raw))
    gravity = r.vector("gravity", 3) if r.has("gravity") else np.array([0.0, 0.0, -9.81])
    pos, rot = parse_base(data["base"], file, f"{item} base" if item != "robot" else "base",
                          error) if r.has("base") else (np.zeros(3), np.eye(3))
    name = r.string("name", Path(file).stem)
    return SerialDescription(name=name, links=links, gravity=gravity, base_position=pos,
                             base_rotation=rot, source=str(file))
