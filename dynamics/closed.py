"""Closed-chain (parallel) robots: a free system of serial chains plus loop closures.

The model follows section 4.1.1 of the Gunawardana thesis (seed 000). The
robot is cut open into serial chains, the *free system* (eq. 1.7) with
coordinates q' (n' of them), and the cuts are closed again by holonomic
constraints phi(q') = 0 (eq. 4.1). The actuated coordinates q = alpha(q')
(eq. 4.16) are the first n entries of q', so alpha = [I 0]. With
psi = [phi; alpha] (eq. 4.5) and its Jacobian psi_q' (eq. 4.6),

    rho    = psi_q'^{-1} [0; I]                    (eq. 4.9)
    rhodot = -psi_q'^{-1} psi_q'dot rho             (eq. 4.19)
    D = rho^T D' rho,  C = rho^T C' rho + rho^T D' rhodot,  g = rho^T g'   (eqs. 4.12-4.14)

and the reduced model D(q') qdd + C(q', qd') qd + g(q') = u (eq. 4.10/4.11)
holds along q' = sigma(q), qd' = rho(q') qd (eq. 1.9).

Ordering of q': the actuated joints first, in the order the file names them,
then the remaining (passive) joints chain by chain, each chain base to tip.

Because psi_q' = [[phi_a, phi_p], [I, 0]] (phi_a, phi_p the constraint
Jacobian columns of the actuated and passive coordinates), its inverse is
[[0, I], [phi_p^{-1}, -phi_p^{-1} phi_a]] and det psi_q' = +-det phi_p. The
symbolic rho and rhodot use that block form (same values as eqs. 4.9, 4.19,
smaller expressions): rho = [I; -phi_p^{-1} phi_a] and
rhodot = [0; -phi_p^{-1} phi_q'dot rho].

Robot file format (``kind = "closed_chain"``; angles in degrees)::

    name = "Rice Planar Delta Robot"
    kind = "closed_chain"
    gravity = [0.0, -9.81, 0.0]          # m/s^2, world frame, shared by all chains
    actuated = ["left.link1", "right.link2"]   # "<chain>.<link name>"

    [assembly]
    mode = "elbows out"                  # label of the assembly mode (branch of sigma)
    reference = [0.0, 180.0, 120.0, -120.0]   # a configuration q' of that mode, q' order
    analytic = "rpdr"                    # optional closed-form sigma (eqs. 4.23-4.24)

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
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dynamics.backend import FastEvaluators
from dynamics.description import FieldReader, SerialDescription, parse_serial
from dynamics.serial import SerialRobot, _Namespace, chain_kinematics
from robocert.errors import RobotFileError, SigmaError

__all__ = [
    "Closure",
    "ClosedChainDescription",
    "ClosedChainRobot",
    "SigmaResult",
    "parse_closed_chain",
]

_TOP_KEYS = ("name", "kind", "description", "gravity", "actuated", "assembly", "chain",
             "closure")
_CLOSURE_KEYS = ("name", "chain_a", "point_a", "chain_b", "point_b", "type")
_ASSEMBLY_KEYS = ("mode", "reference", "analytic")
_ANALYTIC = ("rpdr",)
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


@dataclass(frozen=True)
class SigmaResult:
    """Outcome of a solve of psi(q') = [0; q] for q' (eq. 5.1).

    Attributes:
        q_full: q' (rad / m), shape (n',).
        residual: ||psi(q') - [0; q]||, i.e. the constraint violation plus the
            mismatch of the actuated coordinates, at the returned q'.
        iterations: iterations spent (0 for the closed form).
        converged: residual below the solver's tolerance.
    """

    q_full: np.ndarray
    residual: float
    iterations: int
    converged: bool


# ---------------------------------------------------------------------------- parsing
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
    gravity = top.vector("gravity", 3) if top.has("gravity") else np.array([0.0, 0.0, -9.81])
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
    return Closure(name=r.string("name", f"closure{index + 1}"), chain_a=idx[0],
                   point_a=r.vector("point_a", 3), chain_b=idx[1],
                   point_b=r.vector("point_b", 3), planar=kind == "planar", basis=basis)


# ------------------------------------------------------------------------------ model
class ClosedChainRobot(FastEvaluators):
    """A closed-chain robot: symbolic reduced dynamics and numeric evaluation.

    ``robot.sym`` holds named ``casadi.Function`` objects of the full
    coordinates q' (``qf``): ``phi(qf)``, ``psi(qf)``, ``psi_jac(qf)``,
    ``rho(qf)``, ``rhodot(qf, dqf)``, the free system ``D_full(qf)``,
    ``C_full(qf, dqf)``, ``g_full(qf)``, ``V(qf)``, ``kinetic_energy_full(qf,
    dqf)``, the reduced ``D(qf)``, ``C(qf, dqf)``, ``g(qf)``,
    ``inverse_dynamics(qf, dqf, ddq)`` (tau = D ddq + C dq + g with dq =
    dqf[:n]), ``forward_dynamics(qf, dqf, u)``, ``det_psi_jac(qf)`` and
    ``end_effector(qf)`` (the point of the first closure, chain a side; in the
    plane coordinates for a planar closure).

    Numeric methods named like the reduced quantities take the actuated
    coordinates q, solve q' = sigma(q) in the file's assembly mode and set
    dq' = rho dq; the ``*_full`` methods and ``phi``/``psi_jac``/``rho`` take q'.

    Args:
        desc: validated description (:func:`parse_closed_chain`).
        compiled: compile numeric functions to C when a compiler exists.

    Raises:
        RobotFileError: the reference configuration cannot be brought onto the
            constraint manifold, or the closed form named does not fit the robot.
    """

    def __init__(self, desc: ClosedChainDescription, compiled: bool = True) -> None:
        self.desc = desc
        self.name = desc.name
        self.n = desc.n
        self.n_full = desc.n_full
        self.chains = [SerialRobot(c, compiled=compiled) for c in desc.chains]
        self.assembly_mode = desc.assembly_mode
        self.actuated_names = desc.full_names[:desc.n]
        self.full_names = desc.full_names
        self._compiled = compiled
        self._build()
        self._analytic: Any = None
        self.reference = self._project_reference()
        if desc.analytic == "rpdr":
            from dynamics.rpdr import RPDRSigma

            try:
                self._analytic = RPDRSigma.from_robot(self, self.reference)
            except ValueError as exc:
                raise RobotFileError(desc.source, "assembly", "analytic", str(exc)) from None

    # --------------------------------------------------------------------- symbolic
    def _build(self) -> None:
        d = self.desc
        n, nf = self.n, self.n_full
        qf = ca.SX.sym("qf", nf)
        dqf = ca.SX.sym("dqf", nf)
        ddq = ca.SX.sym("ddq", n)
        u = ca.SX.sym("u", n)
        # positions of each chain's joints inside q'
        pos: list[list[int]] = [[0] * c.n for c in d.chains]
        for k, (c, j) in enumerate(d.full_index):
            pos[c][j] = k
        self.chain_slices = [tuple(p) for p in pos]
        dfull = ca.SX.zeros(nf, nf)
        cfull = ca.SX.zeros(nf, nf)
        gfull = ca.SX.zeros(nf, 1)
        pot = ca.SX(0)
        tips: list[tuple[ca.SX, ca.SX]] = []
        for c, chain in enumerate(self.chains):
            idx = list(pos[c])
            qc, dqc = qf[idx], dqf[idx]
            dfull[idx, idx] = chain.sym.D(qc)
            cfull[idx, idx] = chain.sym.C(qc, dqc)
            gfull[idx] = chain.sym.g(qc)
            pot += chain.sym.V(qc)
            rots, origins, _ = chain_kinematics(d.chains[c], qc)
            tips.append((rots[-1], origins[-1]))
        eqs = []
        for cl in d.closures:
            ra, oa = tips[cl.chain_a]
            rb, ob = tips[cl.chain_b]
            pa = oa + ra @ ca.SX(cl.point_a)
            pb = ob + rb @ ca.SX(cl.point_b)
            eqs.append(ca.SX(cl.basis) @ (pa - pb))  # eq. 4.15 for the RPDR
        first = d.closures[0]
        ra, oa = tips[first.chain_a]
        tip = ca.SX(first.basis) @ (oa + ra @ ca.SX(first.point_a))
        phi = ca.vertcat(*eqs)
        psi = ca.vertcat(phi, qf[:n])                                   # eq. 4.5
        psi_jac = ca.jacobian(psi, qf)                                  # eq. 4.6
        phi_q = ca.jacobian(phi, qf)
        phi_a, phi_p = phi_q[:, :n], phi_q[:, n:]
        y = -ca.solve(phi_p, phi_a)
        rho = ca.vertcat(ca.SX.eye(n), y)                               # eq. 4.9
        phi_q_dot = ca.jacobian(ca.jtimes(phi, qf, dqf), qf)
        rhodot = ca.vertcat(ca.SX.zeros(n, n), -ca.solve(phi_p, phi_q_dot @ rho))  # eq. 4.19
        dred = rho.T @ dfull @ rho                                      # eq. 4.12
        cred = rho.T @ cfull @ rho + rho.T @ dfull @ rhodot             # eq. 4.13
        gred = rho.T @ gfull                                            # eq. 4.14
        dq = dqf[:n]
        tau = dred @ ddq + cred @ dq + gred
        qdd = ca.solve(dred, u - cred @ dq - gred)
        kin = 0.5 * ca.dot(dqf, dfull @ dqf)
        self._expr = {"qf": qf, "dqf": dqf, "phi": phi, "phi_q": phi_q, "rho": rho,
                      "D_full": dfull, "g_full": gfull, "V": pot}
        opts = {"cse": True}
        F = ca.Function
        self.sym = _Namespace(
            phi=F("phi", [qf], [phi], ["qf"], ["phi"], opts),
            psi=F("psi", [qf], [psi], ["qf"], ["psi"], opts),
            psi_jac=F("psi_jac", [qf], [psi_jac], ["qf"], ["psi_jac"], opts),
            det_psi_jac=F("det_psi_jac", [qf], [ca.det(psi_jac)], ["qf"], ["det"], opts),
            rho=F("rho", [qf], [rho], ["qf"], ["rho"], opts),
            rhodot=F("rhodot", [qf, dqf], [rhodot], ["qf", "dqf"], ["rhodot"], opts),
            D_full=F("D_full", [qf], [dfull], ["qf"], ["D"], opts),
            C_full=F("C_full", [qf, dqf], [cfull], ["qf", "dqf"], ["C"], opts),
            g_full=F("g_full", [qf], [gfull], ["qf"], ["g"], opts),
            V=F("V", [qf], [pot], ["qf"], ["V"], opts),
            kinetic_energy_full=F("kinetic_energy_full", [qf, dqf], [kin], ["qf", "dqf"],
                                  ["T"], opts),
            D=F("D", [qf], [dred], ["qf"], ["D"], opts),
            C=F("C", [qf, dqf], [cred], ["qf", "dqf"], ["C"], opts),
            g=F("g", [qf], [gred], ["qf"], ["g"], opts),
            inverse_dynamics=F("inverse_dynamics", [qf, dqf, ddq], [tau],
                               ["qf", "dqf", "ddq"], ["tau"], opts),
            forward_dynamics=F("forward_dynamics", [qf, dqf, u], [qdd], ["qf", "dqf", "u"],
                               ["ddq"], opts),
            end_effector=F("end_effector", [qf], [tip], ["qf"], ["p"], opts),
        )

    def _project_reference(self) -> np.ndarray:
        """The file's reference q' with its passive part corrected onto phi = 0."""
        from dynamics.sigma import newton

        ref = self.desc.reference
        try:
            res = newton(self, ref[:self.n], ref, tol=1e-14)
        except SigmaError as exc:
            raise RobotFileError(self.desc.source, "assembly", "reference",
                                 f"cannot be brought onto the constraints phi(q') = 0 with "
                                 f"the actuated joints held ({exc})") from None
        return res.q_full

    # ---------------------------------------------------------------------- numeric
    @property
    def has_analytic_sigma(self) -> bool:
        """True when a closed-form sigma is available (``analytic`` in the file)."""
        return self._analytic is not None

    def sigma(self, q: Any, q_start: Any = None, method: str | None = None, m: int = 8,
              tol: float = 1e-10) -> SigmaResult:
        """Solve psi(q') = [0; q] for q' (eq. 5.1) in the file's assembly mode.

        Args:
            q: actuated coordinates (n,), rad / m.
            q_start: previous solution q' (n',). ``"newton"`` starts there;
                ``"iteration"`` fixes the matrix psi_q'(q_start)^{-1} and runs m
                steps of eq. 5.3 (q_start must satisfy the constraints, as the
                seed's q'_*); ``"analytic"`` picks the branch and the 2 pi shift
                of the passive angles nearest to it. Without it, the reference
                configuration of the file is used: Newton continues along the
                segment from it to q, the iteration starts from it, the closed
                form uses the file's assembly mode.
            method: ``"newton"``, ``"iteration"`` or ``"analytic"``; default
                ``"analytic"`` when the file names a closed form, else ``"newton"``.
            m: number of iterations of eq. 5.3 for ``"iteration"``.
            tol: residual below which the result counts as converged.

        Raises:
            SigmaError: no solution found (no assembly at q, singular psi_q',
                Newton not converged, iteration diverged).
        """
        from dynamics import sigma as sg

        q = np.atleast_1d(np.asarray(q, dtype=float))
        if q.shape != (self.n,):
            raise SigmaError(f"q must have {self.n} entries, got shape {q.shape}", q=q)
        method = method or ("analytic" if self.has_analytic_sigma else "newton")
        start = None if q_start is None else np.asarray(q_start, dtype=float)
        if method == "analytic":
            if self._analytic is None:
                raise SigmaError(f"{self.name}: no closed-form sigma (set assembly.analytic "
                                 "in the robot file)", q=q)
            return self._analytic.solve(self, q, start, tol)
        if method == "newton":
            if start is None:
                return sg.newton_continuation(self, q, self.reference, tol=tol)
            return sg.newton(self, q, start, tol=tol)
        if method == "iteration":
            return sg.fixed_matrix_iteration(self, q, self.reference if start is None else start,
                                             m, tol=tol)
        raise SigmaError(f"unknown sigma method {method!r} (newton, iteration, analytic)", q=q)

    def _state(self, q: Any, dq: Any | None = None,
               q_start: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
        qf = self.sigma(q, q_start).q_full
        if dq is None:
            return qf, None
        return qf, self.fast("rho")(qf) @ np.atleast_1d(np.asarray(dq, dtype=float))

    def D(self, q: Any, q_start: Any = None) -> np.ndarray:
        """Reduced inertia matrix D (eq. 4.12) at q' = sigma(q), n x n."""
        qf, _ = self._state(q, None, q_start)
        return np.atleast_2d(self.fast("D")(qf))

    def C(self, q: Any, dq: Any, q_start: Any = None) -> np.ndarray:
        """Reduced Coriolis matrix C (eq. 4.13) at q' = sigma(q), dq' = rho dq, n x n."""
        qf, dqf = self._state(q, dq, q_start)
        return np.atleast_2d(self.fast("C")(qf, dqf))

    def g(self, q: Any, q_start: Any = None) -> np.ndarray:
        """Reduced gravity vector g = rho^T g' (eq. 4.14) at q' = sigma(q), n."""
        qf, _ = self._state(q, None, q_start)
        return np.atleast_1d(self.fast("g")(qf))

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any, q_start: Any = None) -> np.ndarray:
        """u = D ddq + C dq + g of the reduced model (eq. 4.10), no friction."""
        qf, dqf = self._state(q, dq, q_start)
        return np.atleast_1d(self.fast("inverse_dynamics")(qf, dqf, ddq))

    def forward_dynamics(self, q: Any, dq: Any, u: Any, q_start: Any = None) -> np.ndarray:
        """ddq = D^{-1} (u - C dq - g) of the reduced model (eq. 4.10), no friction."""
        qf, dqf = self._state(q, dq, q_start)
        return np.atleast_1d(self.fast("forward_dynamics")(qf, dqf, u))

    def D_full(self, qf: Any) -> np.ndarray:
        """Free-system inertia matrix D'(q') (eq. 1.7), n' x n'."""
        return np.atleast_2d(self.fast("D_full")(qf))

    def C_full(self, qf: Any, dqf: Any) -> np.ndarray:
        """Free-system Coriolis matrix C'(q', dq') (eq. 1.7), n' x n'."""
        return np.atleast_2d(self.fast("C_full")(qf, dqf))

    def g_full(self, qf: Any) -> np.ndarray:
        """Free-system gravity vector g'(q') (eq. 1.7), n'."""
        return np.atleast_1d(self.fast("g_full")(qf))

    def V(self, qf: Any) -> float:
        """Potential energy of the free system at q' (J)."""
        return float(np.asarray(self.fast("V")(qf)).item())

    def phi(self, qf: Any) -> np.ndarray:
        """Constraint residual phi(q') (eq. 4.1), n' - n (m)."""
        return np.atleast_1d(self.fast("phi")(qf))

    def psi_jac(self, qf: Any) -> np.ndarray:
        """psi_q'(q') (eq. 4.6), n' x n'."""
        return np.atleast_2d(self.fast("psi_jac")(qf))

    def det_psi_jac(self, qf: Any) -> float:
        """det psi_q'(q'); zero at singular configurations (section 4.3)."""
        return float(np.asarray(self.fast("det_psi_jac")(qf)).item())

    def rho(self, qf: Any) -> np.ndarray:
        """rho(q') = psi_q'^{-1} [0; I] (eq. 4.9), n' x n."""
        return np.atleast_2d(self.fast("rho")(qf)).reshape(self.n_full, self.n)

    def rhodot(self, qf: Any, dqf: Any) -> np.ndarray:
        """d rho / dt (eq. 4.19), n' x n."""
        return np.atleast_2d(self.fast("rhodot")(qf, dqf)).reshape(self.n_full, self.n)

    def end_effector(self, qf: Any) -> np.ndarray:
        """Point of the first closure at q' (plane coordinates for a planar closure, m)."""
        return np.atleast_1d(self.fast("end_effector")(qf))

    @property
    def lower_full(self) -> np.ndarray:
        """Lower limits of q' (-inf where none)."""
        return np.array([self._limit(c, j, 0, -np.inf) for c, j in self.desc.full_index])

    @property
    def upper_full(self) -> np.ndarray:
        """Upper limits of q' (+inf where none)."""
        return np.array([self._limit(c, j, 1, np.inf) for c, j in self.desc.full_index])

    def _limit(self, c: int, j: int, side: int, default: float) -> float:
        lim = self.desc.chains[c].links[j].limits
        return default if lim is None else lim[side]

    def __repr__(self) -> str:
        chains = ", ".join(f"{nm} ({c.joint_types})"
                           for nm, c in zip(self.desc.chain_names, self.desc.chains, strict=True))
        return (f"ClosedChainRobot({self.name!r}, n={self.n}, n'={self.n_full}, chains: "
                f"{chains}, q' = ({', '.join(self.full_names)}), mode "
                f"{self.assembly_mode!r}, source={self.desc.source!r})")
