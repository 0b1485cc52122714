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

General form. Instead of ``alpha``, ``a``, ``d`` and ``theta`` a link may give
its joint's placement and axis directly (the form a URDF file uses)::

    [[link]]
    name = "forearm"
    joint = "R"
    origin = {xyz = [0.0, -0.1197, 0.425], rpy = [0.0, 90.0, 0.0]}
                                       # m, deg: joint frame in the previous
                                       # link's frame, Rz(yaw) Ry(pitch) Rx(roll)
    axis = [0.0, 1.0, 0.0]             # joint axis in the joint frame (normalised)
    mass = 2.275
    com = [0.0, 0.0, 0.25]             # m, centre of mass in the link frame
    inertia = [0.0494, 0.0494, 0.0041] # kg m^2 about the CoM ...
    inertia_rpy = [0.0, 0.0, 0.0]      # optional, deg: ... in axes rotated by rpy
                                       # from the link frame (also for DH links)

The link frame is the joint frame rotated by q about ``axis`` (revolute) or
translated by q along it (prismatic). A revolute link without ``limits`` is a
continuous joint. ``joint = "F"`` (general form only; keys ``origin``, ``mass``,
``com``, ``inertia``, optional ``name``, ``inertia_rpy``) is a fixed joint: its
body is lumped into the moving link before it, its frame is kept as a tool frame
(:attr:`SerialDescription.tool_frames`) and its origin is composed into the next
link's. A modified-DH row is the shorthand
``origin`` = Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d), ``axis`` = z
(:attr:`Link.placement`, :attr:`Link.axis`); the two forms may be mixed in one
file. Closed chains (:mod:`robocert.dynamics.closed_description`) take DH rows
only. URDF files are read by :mod:`robocert.dynamics.urdf`.

An optional ``[base]`` table places the base frame in the world:
``position = [x, y, z]`` (m) and ``rpy = [roll, pitch, yaw]`` (deg, applied as
Rz(yaw) Ry(pitch) Rx(roll)).

Physical ranges. Every number must be finite and within the range of a real
robot, so that a typo such as ``mass = 1e308`` is reported here instead of
ending in overflowing matrices (file units):

    ===========================================  ==========================
    a, d, com, base position, closure points     |x| <= 1e3 m
    mass                                         0 <= m <= 1e6 kg
    inertia entries                              |I_ij| <= 1e6 kg m^2
    rotor_inertia                                0 <= x <= 1e6 kg m^2 (kg)
    origin xyz                                   |x| <= 1e3 m
    alpha, theta, rpy (base, origin, inertia)    |x| <= 360 deg
    axis                                         finite, norm > 1e-9
    limits (and assembly reference), revolute    |x| <= 3600 deg
    limits (and assembly reference), prismatic   |x| <= 1e3 m
    gravity                                      |g| <= 1e3 m/s^2 (norm)
    viscous, coulomb                             0 <= x <= 1e6 (SI)
    gear_ratio                                   0 < x <= 1e6
    motor_torque_max                             0 < x <= 1e6 N m
    velocity_max                                 0 < x <= 1e6 deg/s (m/s)
    acceleration_max                             0 < x <= 1e8 deg/s^2 (m/s^2)
    ===========================================  ==========================

Every violation raises :class:`robocert.errors.RobotFileError` naming the file,
the link and the field (and, for a range, the range allowed). Nothing from a
file is ever evaluated.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robocert.dynamics.joints import Body, Placement, lump_bodies, mdh_placement, rpy_matrix
from robocert.errors import RobotFileError
from robocert.fields import FieldReader, load_toml

__all__ = [
    "MAX_ACCELERATION",
    "MAX_ANGLE_DEG",
    "MAX_FRICTION",
    "MAX_GEAR_RATIO",
    "MAX_GRAVITY",
    "MAX_INERTIA",
    "MAX_JOINT_ANGLE_DEG",
    "MAX_LENGTH",
    "MAX_MASS",
    "MAX_TORQUE",
    "MAX_VELOCITY",
    "FieldReader",
    "Link",
    "Placement",
    "SerialDescription",
    "ToolFrame",
    "load_toml",
    "parse_serial",
    "parse_link",
    "parse_base",
    "parse_gravity",
    "joint_range",
    "merge_fixed",
    "rpy_matrix",
    "unit_axis",
]

#: Physical ranges of robot-file numbers (file units; see the module docstring).
MAX_LENGTH = 1e3            # m: a, d, com, base position, closure points, prismatic limits
MAX_MASS = 1e6              # kg
MAX_INERTIA = 1e6           # kg m^2: inertia entries, rotor_inertia
MAX_ANGLE_DEG = 360.0       # deg: alpha, theta, base rpy
MAX_JOINT_ANGLE_DEG = 3600.0  # deg: revolute limits and reference angles
MAX_GRAVITY = 1e3           # m/s^2, norm of the gravity vector
MAX_FRICTION = 1e6          # N m s/rad (N s/m), N m (N)
MAX_GEAR_RATIO = 1e6
MAX_TORQUE = 1e6            # N m at the motor
MAX_VELOCITY = 1e6          # deg/s (m/s)
MAX_ACCELERATION = 1e8      # deg/s^2 (m/s^2)

_LINK_REQUIRED = ("joint", "alpha", "a", "d", "theta", "mass", "com", "inertia")
_LINK_OPTIONAL = (
    "name", "limits", "rotor_inertia", "viscous", "coulomb", "gear_ratio",
    "motor_torque_max", "velocity_max", "acceleration_max", "inertia_rpy",
)
_MDH_KEYS = ("alpha", "a", "d", "theta")
_GENERAL_KEYS = ("origin", "axis")
_LINK_REQUIRED_GENERAL = ("joint", *_GENERAL_KEYS, "mass", "com", "inertia")
_Z_AXIS = np.array([0.0, 0.0, 1.0])
_FIXED_REQUIRED = ("joint", "origin", "mass", "com", "inertia")
_FIXED_KEYS = (*_FIXED_REQUIRED, "name", "inertia_rpy")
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
        origin: in the general form, the joint frame in the previous link's frame
            (at q = 0); None for a modified-DH link (then alpha, a, d, theta hold).
        joint_axis: in the general form, the unit joint axis in the joint frame; None
            for a modified-DH link (the axis is z).
        joint_name: the joint's own name (URDF files), or None.

    In the general form ``alpha``, ``a``, ``d`` and ``theta`` are nan; code that
    needs the geometry of any link uses :attr:`placement` and :attr:`axis`.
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
    origin: Placement | None = None
    joint_axis: np.ndarray | None = None
    joint_name: str | None = None

    @classmethod
    def general(cls, name: str, joint: str, origin: Placement, axis: Any, mass: float,
                com: Any, inertia: Any, **optional: Any) -> Link:
        """A link in the general form (``alpha``, ``a``, ``d``, ``theta`` nan).

        ``axis`` is normalised; ``optional`` takes the fields after ``inertia``
        (``limits``, ``rotor_inertia``, ...).
        """
        u = np.asarray(axis, dtype=float)
        nan = float("nan")
        return cls(name, joint, nan, nan, nan, nan, float(mass), np.asarray(com, dtype=float),
                   np.asarray(inertia, dtype=float), origin=origin,
                   joint_axis=u / np.linalg.norm(u), **optional)

    @property
    def is_mdh(self) -> bool:
        """True for a link given by modified-DH parameters (alpha, a, d, theta)."""
        return self.origin is None

    @property
    def placement(self) -> Placement:
        """Joint frame in the previous link's frame at q = 0 (both forms).

        For a DH link Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d), the joint
        offsets theta and d included.
        """
        if self.origin is not None:
            return self.origin
        return mdh_placement(self.alpha, self.a, self.d, self.theta)

    @property
    def axis(self) -> np.ndarray:
        """Unit joint axis in the link frame (z for a DH link)."""
        return _Z_AXIS.copy() if self.joint_axis is None else self.joint_axis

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
class ToolFrame:
    """A frame rigidly attached to a link (a URDF link reached through fixed joints).

    Attributes:
        name: the frame's name.
        link: 0-based index of the link it is attached to, -1 for the base.
        placement: the frame in that link's frame (the base frame for -1).
    """

    name: str
    link: int
    placement: Placement


@dataclass(frozen=True)
class SerialDescription:
    """A validated serial robot: links, gravity, base placement and its source file.

    ``tool_frames`` are frames fixed to a link (e.g. a URDF tool flange); their
    bodies are already lumped into the links.
    """

    name: str
    links: tuple[Link, ...]
    gravity: np.ndarray
    base_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    source: str = "<memory>"
    tool_frames: tuple[ToolFrame, ...] = ()

    def frames_at_zero(self) -> list[Placement]:
        """World placement of every link frame at q = 0 (numpy, no symbolic model)."""
        current = Placement(np.asarray(self.base_position, dtype=float),
                            np.asarray(self.base_rotation, dtype=float))
        out = []
        for link in self.links:
            current = current.compose(link.placement)
            out.append(current)
        return out

    def axes_at_zero(self) -> np.ndarray:
        """World joint axes at q = 0, shape (n, 3) (row i: the axis of joint i + 1)."""
        return np.array([f.rotation @ link.axis
                         for f, link in zip(self.frames_at_zero(), self.links, strict=True)])

    def origins_at_zero(self) -> np.ndarray:
        """World origins of the joint frames at q = 0 (points on the joint axes), (n, 3)."""
        return np.array([f.xyz for f in self.frames_at_zero()])

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def joint_types(self) -> str:
        """Joint types as a string, e.g. ``"RRP"``."""
        return "".join(link.joint for link in self.links)


def _inertia_matrix(reader: FieldReader) -> np.ndarray:
    raw = reader.table.get("inertia")
    is_matrix = isinstance(raw, list) and len(raw) == 3 and all(isinstance(r, list) for r in raw)
    vals = reader.vector("inertia", (3, 6, 9), maximum=MAX_INERTIA, unit="kg m^2")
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
               error: type[RobotFileError] = RobotFileError, general: bool = True) -> Link:
    """Validate one ``[[link]]`` table (1-based ``index`` for messages).

    ``general=False`` refuses the general form (``origin``/``axis``), for chains
    that need DH rows.
    """
    if not isinstance(table, Mapping):
        raise error(file, f"link {index}", "", "expected a table")
    label = f"link {index}"
    if isinstance(table.get("name"), str):
        label += f" ({table['name']})"
    r = FieldReader(file, label, table, error)
    is_general = any(k in table for k in _GENERAL_KEYS)
    if is_general:
        if not general:
            key = next(k for k in _GENERAL_KEYS if k in table)
            raise r.fail(key, "the general form (origin, axis) is not available here; "
                              "give alpha, a, d, theta")
        for key in _MDH_KEYS:
            if key in table:
                raise r.fail(key, "give either alpha, a, d, theta or origin and axis, "
                                  "not both")
        if table.get("joint") == "F":
            r.check_keys(_FIXED_KEYS, _FIXED_REQUIRED)
        else:
            r.check_keys(_LINK_REQUIRED_GENERAL + _LINK_OPTIONAL, _LINK_REQUIRED_GENERAL)
    else:
        r.check_keys(_LINK_REQUIRED + _GENERAL_KEYS + _LINK_OPTIONAL, _LINK_REQUIRED)
    joint = r.string("joint", choices=("R", "P", "F") if is_general else ("R", "P"))
    limits = None
    if r.has("limits"):
        lim = r.vector("limits", 2, **joint_range(joint))
        if lim[0] > lim[1]:
            raise r.fail("limits", f"lower {lim[0]} > upper {lim[1]}")
        if joint == "R":
            lim = np.deg2rad(lim)
        limits = (float(lim[0]), float(lim[1]))
    scale = math.pi / 180.0 if joint == "R" else 1.0
    rate = "deg" if joint == "R" else "m"
    vmax = r.optional_number("velocity_max", positive=True, maximum=MAX_VELOCITY,
                             unit=f"{rate}/s")
    amax = r.optional_number("acceleration_max", positive=True, maximum=MAX_ACCELERATION,
                             unit=f"{rate}/s^2")
    if is_general:
        nan = float("nan")
        alpha = a = d = theta = nan
        origin: Placement | None = _parse_origin(table["origin"], r)
        axis: np.ndarray | None = unit_axis(r.vector("axis", 3), r, "axis") \
            if joint != "F" else _Z_AXIS.copy()
    else:
        alpha = math.radians(r.number("alpha", maximum=MAX_ANGLE_DEG, unit="deg"))
        a = r.number("a", maximum=MAX_LENGTH, unit="m")
        d = r.number("d", maximum=MAX_LENGTH, unit="m")
        theta = math.radians(r.number("theta", maximum=MAX_ANGLE_DEG, unit="deg"))
        origin, axis = None, None
    mass = r.number("mass", nonnegative=True, maximum=MAX_MASS, unit="kg")
    com = r.vector("com", 3, maximum=MAX_LENGTH, unit="m")
    inertia = _inertia_matrix(r)
    if r.has("inertia_rpy"):
        rot = rpy_matrix(*np.deg2rad(r.vector("inertia_rpy", 3, maximum=MAX_ANGLE_DEG,
                                               unit="deg")))
        inertia = rot @ inertia @ rot.T
        inertia = 0.5 * (inertia + inertia.T)
    return Link(
        name=r.string("name", f"link{index}"),
        joint=joint,
        alpha=alpha,
        a=a,
        d=d,
        theta=theta,
        mass=mass,
        com=com,
        inertia=inertia,
        limits=limits,
        rotor_inertia=r.number("rotor_inertia", 0.0, nonnegative=True, maximum=MAX_INERTIA,
                               unit="kg m^2" if joint == "R" else "kg"),
        viscous=r.number("viscous", 0.0, nonnegative=True, maximum=MAX_FRICTION),
        coulomb=r.number("coulomb", 0.0, nonnegative=True, maximum=MAX_FRICTION),
        gear_ratio=r.number("gear_ratio", 1.0, positive=True, maximum=MAX_GEAR_RATIO),
        motor_torque_max=r.optional_number("motor_torque_max", positive=True,
                                           maximum=MAX_TORQUE, unit="N m"),
        velocity_max=None if vmax is None else vmax * scale,
        acceleration_max=None if amax is None else amax * scale,
        origin=origin,
        joint_axis=axis,
    )


def unit_axis(vec: np.ndarray, reader: FieldReader, fld: str) -> np.ndarray:
    """``vec`` normalised; a zero (norm <= 1e-9) axis is refused naming ``fld``."""
    norm = float(np.linalg.norm(vec))
    if not norm > 1e-9:
        raise reader.fail(fld, f"must be a non-zero direction, got {vec.tolist()}")
    return vec / norm


def _parse_origin(table: Any, reader: FieldReader) -> Placement:
    """The ``origin = {xyz = [...], rpy = [...]}`` table of a general-form link (rpy in deg)."""
    if not isinstance(table, Mapping):
        raise reader.fail("origin", "expected a table {xyz = [x, y, z], rpy = [r, p, y]}")
    sub = FieldReader(reader.file, reader.item, table, reader.error)
    for key in table:
        if key not in ("xyz", "rpy"):
            raise reader.fail(f"origin.{key}", "unknown key (allowed: xyz, rpy)")
    try:
        xyz = sub.vector("xyz", 3, maximum=MAX_LENGTH, unit="m") if sub.has("xyz") \
            else np.zeros(3)
        rpy = sub.vector("rpy", 3, maximum=MAX_ANGLE_DEG, unit="deg") if sub.has("rpy") \
            else np.zeros(3)
    except RobotFileError as exc:
        raise reader.fail(f"origin.{exc.field}", exc.reason) from None
    return Placement(xyz, rpy_matrix(*np.deg2rad(rpy)))


def joint_range(joint: str) -> dict[str, Any]:
    """``maximum`` and ``unit`` of a joint coordinate in a file: 3600 deg (R) or 1e3 m (P)."""
    if joint == "R":
        return {"maximum": MAX_JOINT_ANGLE_DEG, "unit": "deg"}
    return {"maximum": MAX_LENGTH, "unit": "m"}


def parse_gravity(reader: FieldReader) -> np.ndarray:
    """The optional ``gravity`` vector of a table (default [0, 0, -9.81] m/s^2), |g| <= 1e3."""
    if not reader.has("gravity"):
        return np.array([0.0, 0.0, -9.81])
    gravity = reader.vector("gravity", 3, maximum=MAX_GRAVITY, unit="m/s^2")
    norm = float(np.linalg.norm(gravity))
    if norm > MAX_GRAVITY:
        raise reader.fail("gravity", f"norm must be <= {MAX_GRAVITY:g} m/s^2, got {norm:g}")
    return gravity


def parse_base(table: Any, file: str, item: str = "base",
               error: type[RobotFileError] = RobotFileError) -> tuple[np.ndarray, np.ndarray]:
    """Validate a ``[base]`` table: returns (position (3,), rotation (3, 3))."""
    if not isinstance(table, Mapping):
        raise error(file, item, "", "expected a table with 'position' and/or 'rpy'")
    r = FieldReader(file, item, table, error)
    r.check_keys(("position", "rpy"))
    pos = r.vector("position", 3, maximum=MAX_LENGTH, unit="m") if r.has("position") \
        else np.zeros(3)
    rot = rpy_matrix(*np.deg2rad(r.vector("rpy", 3, maximum=MAX_ANGLE_DEG, unit="deg"))) \
        if r.has("rpy") else np.eye(3)
    return pos, rot


def parse_serial(data: Mapping[str, Any], file: str,
                 error: type[RobotFileError] = RobotFileError,
                 item: str = "robot") -> SerialDescription:
    """Validate the tables of a serial robot (top level of a robot file, or a chain).

    The general link form (``origin``, ``axis``) is accepted at the top level of a
    file (``item == "robot"``); the chains of a closed chain take DH rows.
    """
    r = FieldReader(file, item, data, error)
    r.check_keys(_SERIAL_KEYS, ("link",))
    if r.has("kind") and data["kind"] != "serial":
        raise r.fail("kind", f"expected 'serial' here, got {data['kind']!r}")
    r.string("description", "")
    links_raw = data["link"]
    if not isinstance(links_raw, list) or not links_raw:
        raise r.fail("link", "expected at least one [[link]] table")
    parsed = [parse_link(t, file, i + 1, error, general=item == "robot")
              for i, t in enumerate(links_raw)]
    links, tools = merge_fixed(parsed)
    if not links:
        raise r.fail("link", "expected at least one moving (R or P) link")
    gravity = parse_gravity(r)
    pos, rot = parse_base(data["base"], file, f"{item} base" if item != "robot" else "base",
                          error) if r.has("base") else (np.zeros(3), np.eye(3))
    name = r.string("name", Path(file).stem)
    return SerialDescription(name=name, links=links, gravity=gravity, base_position=pos,
                             base_rotation=rot, source=str(file), tool_frames=tools)


def merge_fixed(links: list[Link]) -> tuple[tuple[Link, ...], tuple[ToolFrame, ...]]:
    """Merge fixed (``"F"``) links into the moving link before them.

    A fixed link's body is lumped into the previous moving link (dropped before
    the first one: it belongs to the base), its frame becomes a tool frame, and
    its placement is composed into the next moving link's origin (which is then
    in the general form). Without fixed links ``links`` comes back unchanged.
    """
    if all(link.joint != "F" for link in links):
        return tuple(links), ()
    out: list[Link] = []
    extra: dict[int, list[Body]] = {}
    tools: list[ToolFrame] = []
    pending = Placement()
    for link in links:
        if link.joint == "F":
            pending = pending.compose(link.placement)
            owner = len(out) - 1
            tools.append(ToolFrame(link.name, owner, pending))
            if owner >= 0:
                extra.setdefault(owner, []).append(
                    Body(link.mass, link.com, link.inertia).moved(pending))
            continue
        if not pending.is_identity():
            nan = float("nan")
            link = dataclasses.replace(link, alpha=nan, a=nan, d=nan, theta=nan,
                                       origin=pending.compose(link.placement),
                                       joint_axis=link.axis)
        out.append(link)
        pending = Placement()
    for k, bodies in extra.items():
        body = lump_bodies([Body(out[k].mass, out[k].com, out[k].inertia), *bodies])
        out[k] = dataclasses.replace(out[k], mass=body.mass, com=body.com, inertia=body.inertia)
    return tuple(out), tuple(tools)
