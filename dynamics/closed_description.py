"""Closed-chain robot files: parsing and validation into a :class:`ClosedChainDescription`.

The robot is cut open into serial chains (the free system, coordinates q') and
closed again by loop closures (section 4.1.1 of the Gunawardana thesis); the
model built from the description is
:class:`robocert.dynamics.closed.ClosedChainRobot`.

Robot file format (``kind = "closed_chain"``; angles in degrees)::

    name = "Rice Planar Delta Robot"
    kind = "closed_chain"
    gravity = [0.0, -9.81, 0.0]          # m/s^2, world frame, shared by all chains
    actuated = ["left.link1", "right.link2"]   # "<chain>.<link name>"

    [assembly]
    mode = "elbows out"                  # label of the assembly mode (branch of sigma)
    reference = [0.0, 180.0, 120.0, -120.0]   # a configuration q' of that mode, q' order
    analytic = "rpdr"                    # optional closed-form sigma: "rpdr" (eqs.
                                         # 4.23-4.24) or "delta" (three-sphere
                                         # intersection, robocert.dynamics.delta)

    [[chain]]
    name = "left"
    [chain.base]                         # optional placement, as for serial robots
    position = [0.0, 0.0, 0.0]
    [[chain.link]]                       # links exactly as in serial files
    ...

    [[closure]]
    name = "end effector"                # optional
    chain_a = "left"
    point_a = [0.3048, 0.0, 0.0]         # m, fixed in the last frame of chain_a
    chain_b = "right"
    point_b = [0.3048, 0.0, 0.0]         # m, fixed in the last frame of chain_b
    type = "planar"                      # "planar": 2 equations, "spatial": 3

A planar closure writes the coincidence of the two points in the plane of
motion, i.e. the components of p_a - p_b along two unit vectors spanning the
plane normal to the (common) revolute joint axes; for motion in the world x-y
plane these are the world x and y components, as in eq. 4.15. The reference
configuration need not satisfy the constraints exactly: at build time its
passive coordinates are corrected by Newton's method with the actuated ones
held fixed.

Numbers follow the physical ranges of :mod:`robocert.dynamics.description`
(closure points |x| <= 1e3 m; reference angles |x| <= 3600 deg, prismatic
reference coordinates |x| <= 1e3 m; gravity |g| <= 1e3 m/s^2). Every violation
raises :class:`robocert.errors.RobotFileError` naming the file, the item and the
field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.description import (
    MAX_LENGTH,
    SerialDescription,
    joint_range,
    parse_gravity,
    parse_serial,
)
from robocert.dynamics.serial import chain_kinematics
from robocert.errors import RobotFileError
from robocert.fields import FieldReader, range_text

__all__ = ["Closure", "ClosedChainDescription", "parse_closed_chain"]

_TOP_KEYS = ("name", "kind", "description", "gravity", "actuated", "assembly", "chain",
             "closure")
_CLOSURE_KEYS = ("name", "chain_a", "point_a", "chain_b", "point_b", "type")
_ASSEMBLY_KEYS = ("mode", "reference", "analytic")
_ANALYTIC = ("rpdr", "delta")
_PLANAR_TOL = 1e-9


@dataclass(frozen=True)
class Closure:
    """One loop closure: point_a (last frame of chain a) coincides with point_b.

    Attributes:
        name: label used in messages.
        chain_a, chain_b: chain indices (0-based).
        point_a, point_b: the points in the last frames of the chains (m), shape (3,).
        planar: True for a planar closure (2 equations), False for spatial (3).
        basis: rows are the world directions the equations are written along,
            shape (2, 3) for planar closures and the identity (3, 3) for spatial ones.
    """

    name: str
    chain_a: int
    point_a: np.ndarray
    chain_b: int
    point_b: np.ndarray
    planar: bool
    basis: np.ndarray

    @property
    def n_equations(self) -> int:
        """Number of scalar constraint equations (2 planar, 3 spatial)."""
        return self.basis.shape[0]


@dataclass(frozen=True)
class ClosedChainDescription:
    """A validated closed-chain robot.

    Attributes:
        name: robot name.
        chains: the serial chains of the free system (each with its base placement).
        chain_names: their names, as used in ``actuated`` and closures.
        closures: the loop closures.
        full_index: (chain, joint) of each entry of q', actuated first.
        n: number of actuated joints (degrees of freedom).
        gravity: world gravity (m/s^2), shape (3,).
        assembly_mode: label of the assembly mode given in the file.
        reference: a configuration q' of that mode as given in the file (rad / m).
        analytic: name of a closed-form sigma, or None.
        source: file the description came from.
    """

    name: str
    chains: tuple[SerialDescription, ...]
    chain_names: tuple[str, ...]
    closures: tuple[Closure, ...]
    full_index: tuple[tuple[int, int], ...]
    n: int
    gravity: np.ndarray
    assembly_mode: str
    reference: np.ndarray
    analytic: str | None = None
    source: str = "<memory>"

    @property
    def n_full(self) -> int:
        """n', the number of free-system coordinates."""
        return len(self.full_index)

    @property
    def full_names(self) -> tuple[str, ...]:
        """``"<chain>.<link>"`` of each entry of q'."""
        return tuple(f"{self.chain_names[c]}.{self.chains[c].links[j].name}"
                     for c, j in self.full_index)


def _world_axes(desc: SerialDescription, q: np.ndarray) -> list[np.ndarray]:
    qs = ca.SX.sym("q", desc.n)
    _, _, axes = chain_kinematics(desc, qs)
    f = ca.Function("axes", [qs], [ca.horzcat(*axes)])
    return list(np.asarray(f(q)).T)


def _plane_normal(desc: SerialDescription) -> tuple[np.ndarray | None, str]:
    """The common normal of a planar chain, or (None, reason) when it is not planar."""
    rng = np.random.default_rng(0)
    normal: np.ndarray | None = None
    for trial in range(3):
        q = rng.uniform(-math.pi, math.pi, desc.n) if trial else np.zeros(desc.n)
        axes = _world_axes(desc, q)
        for j, (link, axis) in enumerate(zip(desc.links, axes, strict=True)):
            if link.revolute:
                if normal is None:
                    normal = axis / np.linalg.norm(axis)
                elif np.linalg.norm(np.cross(normal, axis)) > _PLANAR_TOL:
                    return None, (f"joint {j + 1} ({link.name}) has axis "
                                  f"{np.round(axis, 6).tolist()}, not parallel to "
                                  f"{np.round(normal, 6).tolist()}")
    if normal is None:
        return None, "no revolute joint fixes the plane of motion"
    for trial in range(3):
        q = rng.uniform(-math.pi, math.pi, desc.n) if trial else np.zeros(desc.n)
        for j, (link, axis) in enumerate(zip(desc.links, _world_axes(desc, q), strict=True)):
            if not link.revolute and abs(float(np.dot(normal, axis))) > _PLANAR_TOL:
                return None, (f"prismatic joint {j + 1} ({link.name}) has axis "
                              f"{np.round(axis, 6).tolist()}, not in the plane normal to "
                              f"{np.round(normal, 6).tolist()}")
    return normal, ""


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    """Two unit vectors spanning the plane normal to ``normal`` (world x, y for +-z)."""
    if abs(abs(normal[2]) - 1.0) < _PLANAR_TOL:
        return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    e1 = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = e1 - np.dot(e1, normal) * normal
    e1 /= np.linalg.norm(e1)
    return np.vstack([e1, np.cross(normal, e1)])


def parse_closed_chain(data: Mapping[str, Any], file: str) -> ClosedChainDescription:
    """Validate a ``kind = "closed_chain"`` robot file (see the module docstring).

    Raises:
        RobotFileError: naming the file, the item (``robot``, ``chain 2 (right)``,
            ``closure 1 (end effector)``, ``assembly``) and the field.
    """
    top = FieldReader(file, "robot", data)
    top.check_keys(_TOP_KEYS, ("actuated", "assembly", "chain", "closure"))
    if data.get("kind", "closed_chain") != "closed_chain":
        raise top.fail("kind", f"expected 'closed_chain', got {data['kind']!r}")
    top.string("description", "")
    gravity = parse_gravity(top)
    chains_raw = data["chain"]
    if not isinstance(chains_raw, list) or len(chains_raw) < 1:
        raise top.fail("chain", "expected at least one [[chain]] table")
    chains: list[SerialDescription] = []
    names: list[str] = []
    for i, table in enumerate(chains_raw):
        label = f"chain {i + 1}"
        if not isinstance(table, Mapping):
            raise RobotFileError(file, label, "", "expected a table")
        if isinstance(table.get("name"), str):
            label += f" ({table['name']})"
        reader = FieldReader(file, label, table)
        if reader.has("gravity"):
            raise reader.fail("gravity", "gravity is set once, at the top level of the file")
        name = reader.string("name", f"chain{i + 1}")
        if name in names:
            raise reader.fail("name", f"duplicate chain name {name!r}")
        desc = parse_serial({**table, "gravity": list(gravity)}, file, item=label)
        link_names = [link.name for link in desc.links]
        for link_name in link_names:
            if link_names.count(link_name) > 1:
                raise reader.fail("link", f"duplicate link name {link_name!r} in the chain")
        chains.append(desc)
        names.append(name)

    closures_raw = data["closure"]
    if not isinstance(closures_raw, list) or not closures_raw:
        raise top.fail("closure", "expected at least one [[closure]] table")
    closures = [_parse_closure(t, file, i, chains, names) for i, t in enumerate(closures_raw)]

    actuated_raw = data["actuated"]
    if not isinstance(actuated_raw, list) or not all(isinstance(a, str) for a in actuated_raw):
        raise top.fail("actuated", "expected a list of \"<chain>.<link>\" strings")
    lookup = {f"{names[c]}.{link.name}": (c, j)
              for c, desc in enumerate(chains) for j, link in enumerate(desc.links)}
    actuated: list[tuple[int, int]] = []
    for entry in actuated_raw:
        if entry not in lookup:
            raise top.fail("actuated", f"no joint named {entry!r} (known: "
                                       f"{', '.join(lookup)})")
        if lookup[entry] in actuated:
            raise top.fail("actuated", f"joint {entry!r} listed twice")
        actuated.append(lookup[entry])
    n_full = sum(desc.n for desc in chains)
    n_eq = sum(c.n_equations for c in closures)
    mobility = n_full - n_eq
    if mobility < 1:
        raise top.fail("closure", f"{n_eq} closure equations leave no motion for "
                                  f"{n_full} free-system joints")
    if len(actuated) != mobility:
        raise top.fail("actuated", f"expected {mobility} actuated joints for the mobility "
                                   f"n' - equations = {n_full} - {n_eq} = {mobility}, got "
                                   f"{len(actuated)}")
    passive = [(c, j) for c, desc in enumerate(chains) for j in range(desc.n)
               if (c, j) not in actuated]
    full_index = tuple(actuated + passive)

    asm_raw = data["assembly"]
    if not isinstance(asm_raw, Mapping):
        raise RobotFileError(file, "assembly", "", "expected a table with 'mode' and "
                                                   "'reference'")
    asm = FieldReader(file, "assembly", asm_raw)
    asm.check_keys(_ASSEMBLY_KEYS, ("mode", "reference"))
    mode = asm.string("mode")
    ref = asm.vector("reference", n_full)
    full_names = [f"{names[c]}.{chains[c].links[j].name}" for c, j in full_index]
    for k, (c, j) in enumerate(full_index):
        bound = joint_range(chains[c].links[j].joint)
        if abs(ref[k]) > bound["maximum"]:
            raise asm.fail("reference", f"entry {k + 1} ({full_names[k]}) must be within "
                                        f"{range_text(bound['maximum'], bound['unit'])}, got "
                                        f"{ref[k]:g}")
    scale = np.array([math.pi / 180.0 if chains[c].links[j].revolute else 1.0
                      for c, j in full_index])
    analytic = asm.string("analytic", choices=_ANALYTIC) if asm.has("analytic") else None
    return ClosedChainDescription(
        name=top.string("name", Path(file).stem), chains=tuple(chains),
        chain_names=tuple(names), closures=tuple(closures), full_index=full_index,
        n=mobility, gravity=gravity, assembly_mode=mode, reference=ref * scale,
        analytic=analytic, source=str(file))


def _parse_closure(table: Any, file: str, index: int, chains: list[SerialDescription],
                   names: list[str]) -> Closure:
    label = f"closure {index + 1}"
    if not isinstance(table, Mapping):
        raise RobotFileError(file, label, "", "expected a table")
    if isinstance(table.get("name"), str):
        label += f" ({table['name']})"
    r = FieldReader(file, label, table)
    r.check_keys(_CLOSURE_KEYS, ("chain_a", "point_a", "chain_b", "point_b", "type"))
    idx = []
    for fld in ("chain_a", "chain_b"):
        name = r.string(fld)
        if name not in names:
            raise r.fail(fld, f"no chain named {name!r} (chains: {', '.join(names)})")
        idx.append(names.index(name))
    if idx[0] == idx[1]:
        raise r.fail("chain_b", "a closure must join two different chains")
    kind = r.string("type", choices=("planar", "spatial"))
    if kind == "planar":
        normals = []
        for c in idx:
            normal, why = _plane_normal(chains[c])
            if normal is None:
                raise r.fail("type", f"planar closure on a non-planar chain {names[c]!r}: {why}")
            normals.append(normal)
        if np.linalg.norm(np.cross(normals[0], normals[1])) > _PLANAR_TOL:
            raise r.fail("type", f"planar closure on chains moving in different planes "
                                 f"(normals {np.round(normals[0], 6).tolist()} and "
                                 f"{np.round(normals[1], 6).tolist()})")
        basis = _plane_basis(normals[0])
    else:
        basis = np.eye(3)
    name = r.string("name", f"closure{index + 1}")
    point_a = r.vector("point_a", 3, maximum=MAX_LENGTH, unit="m")
    point_b = r.vector("point_b", 3, maximum=MAX_LENGTH, unit="m")
    return Closure(name=name, chain_a=idx[0], point_a=point_a, chain_b=idx[1], point_b=point_b,
                   planar=kind == "planar", basis=basis)
