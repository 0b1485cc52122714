"""URDF robot files: a serial chain from the root link to a tip, as a general description.

``load_robot("robot.urdf")`` (:func:`load_urdf`) reads a URDF file into a
:class:`~robocert.dynamics.description.SerialDescription` in the general form
(each joint's ``<origin xyz rpy>`` in its parent link's frame and its
``<axis>``); the symbolic model, the regressor and the generated C are those
of any serial robot. What URDF does not say (rotor inertias, gear ratios,
motor torque limits, gravity, the tip) comes from a small TOML overlay, see
:mod:`robocert.dynamics.urdf_overlay`.

Safety. The file is parsed with the standard library's ``xml.etree`` after
these checks on the text, each refusing the file with a
:class:`~robocert.errors.RobotFileError`:

* at most :data:`MAX_URDF_BYTES` (16 MiB), UTF-8 text (the encoding
  declaration is not trusted: the checked text is what is parsed);
* no ``<!DOCTYPE`` and no ``<!ENTITY`` anywhere. Entities are declared in a
  document type declaration; refusing it before parsing rules out nested
  entity expansion ("billion laughs": a few hundred bytes that expand to
  gigabytes) and external entities (``SYSTEM "file:///..."`` or a URL, which
  would read local files or the network into the model). URDF never needs
  either.

``<visual>`` and ``<collision>`` elements (and their mesh file names) are never
read, so no mesh file is ever opened; ``<gazebo>``, ``<transmission>`` and other
elements are ignored.

Chain. The links and joints must form a tree: one root link (never a child),
every other link the child of exactly one joint, every link reachable from the
root. The model is the chain of joints from the root to the tip link (``tip``;
by default the tip is the leaf whose root path holds the moving joints of every
leaf's root path, e.g. a tool flange after the last joint; when leaves branch
at a moving joint, e.g. two gripper fingers, an error lists the leaves).

* ``revolute`` (with ``<limit lower upper>``), ``continuous`` (no position
  limit) and ``prismatic`` joints on the chain become the coordinates q, in
  order; ``floating`` and ``planar`` joints are refused, and so is a ``<mimic>``
  joint on the chain.
* ``fixed`` joints are merged: the bodies they attach are lumped into the link
  before them (mass, centre of mass, inertia by the parallel-axis theorem), and
  every merged link stays available as a tool frame
  (:meth:`~robocert.dynamics.serial.SerialRobot.tool_frame`).
* Branches off the chain (e.g. gripper fingers) are attached rigidly at their
  joint positions 0 (the nearest limit when 0 is outside them) and lumped in the
  same way. Bodies before the first moving joint belong to the fixed base and
  carry no dynamics.
* ``<limit effort velocity>`` give the joint-side torque (force) limit and the
  speed limit (0 means none); ``<dynamics damping friction>`` the viscous and
  Coulomb friction coefficients.

Units are those of URDF (SI, radians). Numbers obey the physical ranges of
:mod:`robocert.dynamics.description` (rpy within +-2 pi rad, limits within +-20 pi
rad or +-1e3 m). Every error names the file, the element (``joint 'name'`` or
``link 'name'``) and the attribute (e.g. ``origin.xyz``, ``limit.lower``).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robocert.dynamics.description import (
    MAX_INERTIA,
    MAX_JOINT_ANGLE_DEG,
    MAX_LENGTH,
    MAX_MASS,
    MAX_TORQUE,
    MAX_VELOCITY,
    Link,
    SerialDescription,
    ToolFrame,
    unit_axis,
)
from robocert.dynamics.joints import Body, Placement, lump_bodies, rpy_matrix
from robocert.errors import RobotFileError
from robocert.fields import FieldReader, read_input_text

__all__ = ["MAX_URDF_BYTES", "JOINT_TYPES", "UrdfJoint", "UrdfTree", "load_urdf", "parse_urdf",
           "read_urdf"]

#: Largest URDF file read (bytes).
MAX_URDF_BYTES = 16 * 1024 * 1024

#: The joint types of a chain (``floating`` and ``planar`` are refused).
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")

_MAX_RPY = 2.0 * math.pi
_MAX_JOINT_RAD = math.radians(MAX_JOINT_ANGLE_DEG)
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)",
                     re.IGNORECASE)
_REFUSED = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


@dataclass(frozen=True)
class UrdfJoint:
    """One validated ``<joint>``: type, links, placement, axis, limits, friction, mimic."""

    name: str
    type: str
    parent: str
    child: str
    origin: Placement
    axis: np.ndarray
    limits: tuple[float, float] | None
    effort: float | None
    velocity: float | None
    damping: float
    friction: float
    mimic: bool


@dataclass(frozen=True)
class UrdfTree:
    """A validated URDF tree: bodies per link (in the link frame), joints by child link."""

    name: str
    root: str
    bodies: dict[str, Body]
    parent_joint: dict[str, UrdfJoint]
    children: dict[str, list[UrdfJoint]]
    source: str

    def leaves(self) -> list[str]:
        """Links without a child joint, in file order."""
        return [name for name in self.bodies if not self.children[name]]

    def path(self, tip: str) -> list[UrdfJoint]:
        """The joints from the root to ``tip``, root first."""
        out: list[UrdfJoint] = []
        link = tip
        while link != self.root:
            joint = self.parent_joint[link]
            out.append(joint)
            link = joint.parent
        return out[::-1]


# ----------------------------------------------------------------------------- reading
def read_urdf(path: str | Path) -> ET.Element:
    """Read and parse a URDF file with the checks of the module docstring; the root element.

    Raises:
        RobotFileError: missing, unreadable, too large, not UTF-8, with a DOCTYPE or
            ENTITY declaration, not well-formed XML, or its root is not ``<robot>``.
    """
    path = Path(path)
    text = read_input_text(path, RobotFileError, "a URDF file", MAX_URDF_BYTES, "utf-8-sig")
    found = _REFUSED.search(text)
    if found:
        line = text.count("\n", 0, found.start()) + 1
        raise RobotFileError(path, "", "", f"refusing a <!{found.group(1).upper()} declaration "
                                           f"(line {line}): document types and entities are not "
                                           "allowed in URDF files read here (entity expansion, "
                                           "external entities)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotFileError(path, "", "", f"not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise RobotFileError(path, root.tag, "", "the root element must be <robot>")
    return root


class _Attrs:
    """Typed access to the attributes of one element, named in messages as ``prefix.attr``."""

    def __init__(self, file: str, item: str, elem: ET.Element | None, prefix: str) -> None:
        self.file, self.item, self.elem, self.prefix = file, item, elem, prefix

    def fail(self, attr: str, reason: str) -> RobotFileError:
        fld = f"{self.prefix}.{attr}" if attr else self.prefix
        return RobotFileError(self.file, self.item, fld, reason)

    def has(self, attr: str) -> bool:
        return self.elem is not None and attr in self.elem.attrib

    def numbers(self, attr: str, count: int, default: list[float] | None = None,
                **bounds: Any) -> np.ndarray:
        """``count`` numbers of a space-separated attribute, checked like robot-file numbers."""
        if not self.has(attr):
            if default is None:
                raise self.fail(attr, "missing required attribute")
            return np.asarray(default, dtype=float)
        assert self.elem is not None
        words = self.elem.attrib[attr].split()
        bad = [w for w in words if not _NUMBER.fullmatch(w)]
        if bad:
            raise self.fail(attr, f"expected numbers, got {bad[0]!r}")
        values = [float(w) for w in words]
        fld = f"{self.prefix}.{attr}"
        if count == 1:
            if len(values) != 1:
                raise self.fail(attr, f"expected 1 number, got {len(values)}")
            reader = FieldReader(self.file, self.item, {fld: values[0]})
            return np.array([reader.number(fld, **bounds)])
        return FieldReader(self.file, self.item, {fld: values}).vector(fld, count, **bounds)

    def number(self, attr: str, default: float | None = None, **bounds: Any) -> float:
        return float(self.numbers(attr, 1, None if default is None else [default], **bounds)[0])

    def text(self, attr: str) -> str:
        if not self.has(attr):
            raise self.fail(attr, "missing required attribute")
        assert self.elem is not None
        return self.elem.attrib[attr]


def _origin(file: str, item: str, elem: ET.Element | None) -> Placement:
    """The placement of an optional ``<origin xyz rpy>`` child (identity when absent)."""
    origin = None if elem is None else elem.find("origin")
    a = _Attrs(file, item, origin, "origin")
    xyz = a.numbers("xyz", 3, [0.0, 0.0, 0.0], maximum=MAX_LENGTH, unit="m")
    rpy = a.numbers("rpy", 3, [0.0, 0.0, 0.0], maximum=_MAX_RPY, unit="rad")
    return Placement(xyz, rpy_matrix(*rpy))


def _body(file: str, elem: ET.Element) -> Body:
    """The ``<inertial>`` of a link in the link frame (mass 0 when absent)."""
    item = f"link '{elem.attrib['name']}'"
    inertial = elem.find("inertial")
    if inertial is None:
        return Body(0.0, np.zeros(3), np.zeros((3, 3)))
    placement = _origin(file, item, inertial)
    mass = _Attrs(file, item, inertial.find("mass"), "inertial.mass").number(
        "value", nonnegative=True, maximum=MAX_MASS, unit="kg")
    a = _Attrs(file, item, inertial.find("inertia"), "inertial.inertia")
    if a.elem is None:
        raise RobotFileError(file, item, "inertial.inertia", "missing required element")
    xx, xy, xz, yy, yz, zz = (a.number(k, maximum=MAX_INERTIA, unit="kg m^2")
                              for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    eig = np.linalg.eigvalsh(inertia)
    if eig.min() < -1e-12 * max(1.0, eig.max()):
        raise a.fail("", f"must be positive semidefinite, eigenvalues {eig.tolist()}")
    if not np.all(placement.rotation == np.eye(3)):
        inertia = placement.rotation @ inertia @ placement.rotation.T
        inertia = 0.5 * (inertia + inertia.T)
    return Body(mass, placement.xyz, inertia)


def _joint(file: str, elem: ET.Element, links: Mapping[str, Any]) -> UrdfJoint:
    name = elem.attrib["name"]
    item = f"joint '{name}'"
    kind = elem.attrib.get("type")
    if kind is None:
        raise RobotFileError(file, item, "type", "missing required attribute")
    if kind not in JOINT_TYPES:
        raise RobotFileError(file, item, "type", f"unknown or unsupported joint type {kind!r}; "
                                                 f"allowed: {', '.join(JOINT_TYPES)}")
    ends = []
    for tag in ("parent", "child"):
        sub = elem.find(tag)
        link = _Attrs(file, item, sub, tag).text("link") if sub is not None else None
        if link is None:
            raise RobotFileError(file, item, tag, "missing required element")
        if link not in links:
            raise RobotFileError(file, item, f"{tag}.link", f"no link named {link!r}")
        ends.append(link)
    if ends[0] == ends[1]:
        raise RobotFileError(file, item, "child.link", f"link {ends[1]!r} is its own parent")
    origin = _origin(file, item, elem)
    axis = np.array([1.0, 0.0, 0.0])
    if kind != "fixed" and elem.find("axis") is not None:
        a = _Attrs(file, item, elem.find("axis"), "axis")
        axis = unit_axis(a.numbers("xyz", 3), FieldReader(file, item, {}), "axis.xyz")
    limits, effort, velocity = None, None, None
    lim = _Attrs(file, item, elem.find("limit"), "limit")
    if kind in ("revolute", "prismatic") and lim.elem is None:
        raise RobotFileError(file, item, "limit", f"missing required element for a {kind} joint")
    if kind != "fixed" and lim.elem is not None:
        bound = (dict(maximum=MAX_LENGTH, unit="m") if kind == "prismatic"
                 else dict(maximum=_MAX_JOINT_RAD, unit="rad"))
        if kind != "continuous":
            lo, hi = lim.number("lower", **bound), lim.number("upper", **bound)
            if lo > hi:
                raise lim.fail("lower", f"lower {lo} > upper {hi}")
            limits = (lo, hi)
        effort = lim.number("effort", 0.0, nonnegative=True, maximum=MAX_TORQUE) or None
        velocity = lim.number("velocity", 0.0, nonnegative=True, maximum=MAX_VELOCITY) or None
    dyn = _Attrs(file, item, elem.find("dynamics"), "dynamics")
    damping = dyn.number("damping", 0.0, nonnegative=True, maximum=1e6)
    friction = dyn.number("friction", 0.0, nonnegative=True, maximum=1e6)
    return UrdfJoint(name, kind, ends[0], ends[1], origin, axis, limits, effort, velocity,
                     damping, friction, elem.find("mimic") is not None)


def parse_urdf(root: ET.Element, file: str) -> UrdfTree:
    """Validate the links and joints of a parsed ``<robot>`` and check they form a tree."""
    links: dict[str, ET.Element] = {}
    for elem in root.findall("link"):
        name = elem.attrib.get("name")
        if not name:
            raise RobotFileError(file, f"link {len(links) + 1}", "name",
                                 "missing required attribute")
        if name in links:
            raise RobotFileError(file, f"link '{name}'", "name", "duplicate link name")
        links[name] = elem
    if not links:
        raise RobotFileError(file, "robot", "link", "no <link> element")
    joints: dict[str, UrdfJoint] = {}
    parent_joint: dict[str, UrdfJoint] = {}
    children: dict[str, list[UrdfJoint]] = {name: [] for name in links}
    for k, elem in enumerate(root.findall("joint")):
        name = elem.attrib.get("name")
        if not name:
            raise RobotFileError(file, f"joint {k + 1}", "name", "missing required attribute")
        if name in joints:
            raise RobotFileError(file, f"joint '{name}'", "name", "duplicate joint name")
        joint = _joint(file, elem, links)
        joints[name] = joint
        if joint.child in parent_joint:
            raise RobotFileError(file, f"joint '{name}'", "child.link",
                                 f"link {joint.child!r} already has parent joint "
                                 f"'{parent_joint[joint.child].name}'; a link may have one "
                                 "parent (loops and multiple parents are not a tree)")
        parent_joint[joint.child] = joint
        children[joint.parent].append(joint)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        reason = ("no root link: every link is a child, the joints form a loop" if not roots
                  else f"several root links (never a child): {', '.join(roots)}")
        raise RobotFileError(file, "robot", "joint", reason)
    seen, stack = {roots[0]}, [roots[0]]
    while stack:
        for joint in children[stack.pop()]:
            seen.add(joint.child)
            stack.append(joint.child)
    lost = [name for name in links if name not in seen]
    if lost:
        raise RobotFileError(file, f"link '{lost[0]}'", "",
                             f"not connected to the root link {roots[0]!r} "
                             "(the joints form a loop)")
    bodies = {name: _body(file, elem) for name, elem in links.items()}
    return UrdfTree(root.attrib.get("name", Path(file).stem), roots[0], bodies, parent_joint,
                    children, file)


# ------------------------------------------------------------------------------ chain
def _moving(path: list[UrdfJoint]) -> list[str]:
    return [j.name for j in path if j.type != "fixed"]


def choose_tip(tree: UrdfTree, tip: str | None, where: str = "tip") -> str:
    """``tip`` checked against the links, or the default tip of the module docstring."""
    if tip is not None:
        if tip not in tree.bodies:
            raise RobotFileError(tree.source, "robot", where,
                                 f"no link named {tip!r} (links: {', '.join(tree.bodies)})")
        return tip
    leaves = tree.leaves()
    chains = {leaf: _moving(tree.path(leaf)) for leaf in leaves}
    longest = max(leaves, key=lambda leaf: len(chains[leaf]))
    if all(chains[longest][:len(c)] == c for c in chains.values()):
        return longest
    raise RobotFileError(tree.source, "robot", where,
                         "the tree branches at a moving joint; choose the tip link "
                         f"(tip = \"...\"), leaves: {', '.join(leaves)}")


def _locked_motion(joint: UrdfJoint) -> Placement:
    """The motion of an off-chain joint held at 0 (the nearest limit when 0 is outside)."""
    q = 0.0
    if joint.limits is not None:
        q = min(max(0.0, joint.limits[0]), joint.limits[1])
    if joint.type == "fixed" or q == 0.0:
        return Placement()
    if joint.type == "prismatic":
        return Placement(joint.axis * q, np.eye(3))
    u = joint.axis
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return Placement(np.zeros(3), np.eye(3) + math.sin(q) * k + (1 - math.cos(q)) * (k @ k))


def chain_description(tree: UrdfTree, tip: str, gravity: np.ndarray | None = None,
                      name: str | None = None) -> tuple[SerialDescription, list[UrdfJoint]]:
    """The general description of the chain root -> ``tip`` and its moving URDF joints."""
    path = tree.path(tip)
    on_path = {j.name for j in path}
    owner: dict[str, tuple[int, Placement]] = {tree.root: (-1, Placement())}
    moving: list[UrdfJoint] = []
    origins: list[Placement] = []
    for joint in path:
        k, frame = owner[joint.parent]
        placed = frame.compose(joint.origin)
        if joint.type == "fixed":
            owner[joint.child] = (k, placed)
            continue
        if joint.mimic:
            raise RobotFileError(tree.source, f"joint '{joint.name}'", "mimic",
                                 "mimic joints are not supported on the chain")
        moving.append(joint)
        origins.append(placed)
        owner[joint.child] = (len(moving) - 1, Placement())
    if not moving:
        raise RobotFileError(tree.source, "robot", "tip", f"no moving joint between the root "
                                                          f"{tree.root!r} and the tip {tip!r}")
    stack = list(owner)
    while stack:
        link = stack.pop()
        k, frame = owner[link]
        for joint in tree.children[link]:
            if joint.name in on_path:
                continue
            owner[joint.child] = (k, frame.compose(joint.origin).compose(_locked_motion(joint)))
            stack.append(joint.child)
    per_body: dict[int, list[Body]] = {}
    for link, (k, frame) in owner.items():
        per_body.setdefault(k, []).append(tree.bodies[link] if frame.is_identity()
                                          else tree.bodies[link].moved(frame))
    links = []
    for k, joint in enumerate(moving):
        group = per_body[k]
        body = group[0] if len(group) == 1 else lump_bodies(group)
        links.append(Link(
            name=joint.child, joint="P" if joint.type == "prismatic" else "R",
            alpha=math.nan, a=math.nan, d=math.nan, theta=math.nan,
            mass=body.mass, com=body.com, inertia=body.inertia, limits=joint.limits,
            viscous=joint.damping, coulomb=joint.friction, motor_torque_max=joint.effort,
            velocity_max=joint.velocity, origin=origins[k], joint_axis=joint.axis,
            joint_name=joint.name))
    chain_links = {j.child for j in moving}
    tools = tuple(ToolFrame(link, k, frame) for link, (k, frame) in owner.items()
                  if link not in chain_links)
    desc = SerialDescription(
        name=name or tree.name, links=tuple(links),
        gravity=np.array([0.0, 0.0, -9.81]) if gravity is None else np.asarray(gravity),
        source=tree.source, tool_frames=tools)
    return desc, moving


def load_urdf(path: str | Path, tip: str | None = None) -> SerialDescription:
    """The general description of a URDF file's chain from the root to ``tip``.

    Gravity is [0, 0, -9.81] m/s^2 in the root link's frame; an overlay
    (:mod:`robocert.dynamics.urdf_overlay`) changes it and adds what URDF lacks.

    Raises:
        RobotFileError: the file is unsafe, malformed or not a tree, a number is out
            of range, or ``tip`` names no link / no default tip exists.
    """
    tree = parse_urdf(read_urdf(path), str(path))
    return chain_description(tree, choose_tip(tree, tip))[0]
