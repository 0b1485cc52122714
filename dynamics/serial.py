"""Symbolic dynamics of serial robots (CasADi SX), modified-DH or general joint placements.

The model is the Euler-Lagrange form (eq. 1.1 of the Gunawardana thesis; the
same model and properties are chapter 2-3 of the Rueda Meza thesis)::

    D(q) qdd + C(q, qd) qd + g(q) = u

with

* frames T_0^i from the modified DH transforms (section 2.1, Table 2.1), or, for
  a link in the general form, from its joint placement and axis
  (T_{i-1}^i = origin_i Rot(axis_i, q_i) or origin_i Trans(axis_i q_i)),
* centre-of-mass positions h_i (eq. 2.1),
* inertia matrix D(q) (eq. 2.3) plus rotor inertias on the diagonal,
* Christoffel symbols c_{ijk} = 1/2 (d d_kj/dq_i + d d_ki/dq_j - d d_ij/dq_k)
  (eq. 2.23) and C with C[k, j] = sum_i c_{ijk} qd_i (eq. 2.2),
* potential energy V(q) (eq. 3.1), gravity vector g = dV/dq and its Jacobian
  dg/dq (the Hessian of V, eq. 3.9),
* inverse dynamics tau(q, qd, qdd) by the recursive Newton-Euler algorithm
  (an independent O(n) route; the tests check it equals D qdd + C qd + g),
* the regressor Y(q, qd, qdd) with tau = Y theta (property 1.4), obtained by
  differentiating tau with respect to symbolic dynamic parameters.

D is assembled from the parameters of each link about its frame origin
(m, m c, I_O) so that the same code yields both the numeric model and the
regressor; this is algebraically identical to eq. 2.3 (parallel-axis theorem),
and the tests check it against Pinocchio.

Index convention of :meth:`SerialRobot.christoffel`: ``X[i, j, k]`` is the
seed's c_{i+1, j+1, k+1} (0-based arrays, 1-based equations).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.backend import FastEvaluators
from robocert.dynamics.crba import composite_inertia_matrix, seen_from_first_link
from robocert.dynamics.description import Link, SerialDescription
from robocert.dynamics.joints import Placement, rot_x_snapped, rpy_from_matrix
from robocert.dynamics.model import FunctionNamespace

__all__ = ["SerialRobot", "SerialSymbols", "link_parameters", "PARAMS_PER_LINK"]

#: Dynamic parameters per link in the regressor's theta:
#: m, m*cx, m*cy, m*cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz (about the frame origin), rotor inertia.
PARAMS_PER_LINK = 11


def link_parameters(link: Link) -> np.ndarray:
    """The 11 standard parameters of a link (see :data:`PARAMS_PER_LINK`).

    The inertia about the frame origin follows from the parallel-axis theorem
    I_O = I_C + m (c^T c 1 - c c^T).
    """
    m, c = link.mass, link.com
    i_o = link.inertia + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2],
                     i_o[2, 2], link.rotor_inertia])


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def _rot_x(alpha: float) -> np.ndarray:
    # Exact zeros so that symbolic axes of e.g. alpha = 90 deg are exactly orthogonal.
    return rot_x_snapped(alpha)


def _rot_axis(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by ``angle`` about the unit ``axis``: u u^T + cos (1 - u u^T) + sin [u]x.

    The constant matrices keep their exact zeros, so that e.g. axis z gives Rot_z
    with structurally zero entries.
    """
    u = np.asarray(axis, dtype=float)
    uu = np.outer(u, u)
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return ca.SX(uu) + ca.cos(angle) * ca.SX(np.eye(3) - uu) + ca.sin(angle) * ca.SX(k)


def _rot_z(theta: ca.SX) -> ca.SX:
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


@dataclass
class SerialSymbols:
    """Symbols and expressions of a serial chain (all CasADi SX).

    Attributes:
        q, dq, ddq: joint positions, velocities, accelerations (n x 1).
        rotations: R_0^i for i = 1..n (world orientation of frame i).
        origins: origin of frame i in the world.
        axes: z_i, the joint axis of joint i in the world.
        com: h_i, centre of mass of link i in the world (eq. 2.1).
    """

    q: ca.SX
    dq: ca.SX
    ddq: ca.SX
    rotations: list[ca.SX]
    origins: list[ca.SX]
    axes: list[ca.SX]
    com: list[ca.SX]


def chain_kinematics(desc: SerialDescription, q: ca.SX) -> tuple[list, list, list]:
    """World rotations R_0^i, origins and joint axes z_i of frames 1..n.

    The origin of frame i lies on joint axis i; z_i is that axis in the world frame
    (the third column of R_0^i for a DH link).
    """
    rot: Any = ca.SX(desc.base_rotation)
    pos: Any = ca.SX(desc.base_position)
    rotations, origins, axes = [], [], []
    for i, link in enumerate(desc.links):
        if not link.is_mdh:
            placement, axis = link.placement, link.axis
            pos = pos + rot @ ca.SX(placement.xyz)
            rot = rot @ ca.SX(placement.rotation)
            z = rot @ ca.SX(axis)
            if link.revolute:
                rot = rot @ _rot_axis(axis, q[i])
            else:
                pos = pos + z * q[i]
            rotations.append(rot)
            origins.append(pos)
            axes.append(z)
            continue
        rx = _rot_x(link.alpha)
        theta = link.theta + q[i] if link.revolute else ca.SX(link.theta)
        d = link.d + q[i] if not link.revolute else ca.SX(link.d)
        # T_{i-1}^i = Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d): translation a x + d Rx z.
        pos = pos + rot @ (ca.SX(rx[:, 0]) * link.a + ca.SX(rx[:, 2]) * d)
        rot = rot @ ca.SX(rx) @ _rot_z(theta)
        rotations.append(rot)
        origins.append(pos)
        axes.append(rot[:, 2])
    return rotations, origins, axes


def _mass_matrix_and_potential(desc: SerialDescription, sym: SerialSymbols,
                               params: Any) -> tuple[ca.SX, ca.SX]:
    """D(q) and V(q) from per-link parameters (numbers or SX symbols), origin form."""
    n = desc.n
    q = sym.q
    dmat = ca.SX.zeros(n, n)
    pot = ca.SX(0)
    grav = ca.SX(desc.gravity)
    for l_idx in range(n):
        p = params[l_idx * PARAMS_PER_LINK:(l_idx + 1) * PARAMS_PER_LINK]
        m, mc = p[0], ca.vertcat(p[1], p[2], p[3])
        i_o = ca.vertcat(ca.horzcat(p[4], p[5], p[6]), ca.horzcat(p[5], p[7], p[8]),
                         ca.horzcat(p[6], p[8], p[9]))
        rot = sym.rotations[l_idx]
        j_o = ca.jacobian(sym.origins[l_idx], q)
        cols = [sym.axes[j] if desc.links[j].revolute and j <= l_idx else ca.SX.zeros(3, 1)
                for j in range(n)]
        j_w = ca.horzcat(*cols)  # eq. 2.6
        s_mc = _skew(rot @ mc)
        cross = -j_o.T @ s_mc @ j_w
        dmat += m * (j_o.T @ j_o) + cross + cross.T + j_w.T @ rot @ i_o @ rot.T @ j_w
        dmat[l_idx, l_idx] += p[10]
        pot -= ca.dot(grav, m * sym.origins[l_idx] + rot @ mc)  # eq. 3.1
    return dmat, pot


def recursive_newton_euler(desc: SerialDescription, sym: SerialSymbols, qd: Any, qdd: Any,
                           gravity: bool = True) -> ca.SX:
    """Joint torques by the recursive Newton-Euler algorithm, in world coordinates.

    Independent of the Lagrangian assembly of D and C (eq. 2.2-2.3), and much
    cheaper (O(n) operations). With ``gravity=False`` the base does not
    accelerate upwards, so the result is D qdd + C qd. Rotor inertias add
    ``rotor_inertia * qdd_i``.
    """
    n = desc.n
    omega = ca.SX.zeros(3, 1)
    domega = ca.SX.zeros(3, 1)
    acc = -ca.SX(desc.gravity) if gravity else ca.SX.zeros(3, 1)
    prev_origin: Any = ca.SX(desc.base_position)
    accs_c, omegas, domegas = [], [], []
    for l_idx, link in enumerate(desc.links):
        z = sym.axes[l_idx]
        r = sym.origins[l_idx] - prev_origin
        acc = acc + ca.cross(domega, r) + ca.cross(omega, ca.cross(omega, r))
        if link.revolute:
            domega = domega + z * qdd[l_idx] + ca.cross(omega, z * qd[l_idx])
            omega = omega + z * qd[l_idx]
        else:
            acc = acc + 2 * ca.cross(omega, z * qd[l_idx]) + z * qdd[l_idx]
        rc = sym.rotations[l_idx] @ ca.SX(link.com)
        acc_c = acc + ca.cross(domega, rc) + ca.cross(omega, ca.cross(omega, rc))
        omegas.append(omega)
        domegas.append(domega)
        accs_c.append((acc_c, rc))
        prev_origin = sym.origins[l_idx]
    tau = ca.SX.zeros(n, 1)
    f_next = ca.SX.zeros(3, 1)
    n_next = ca.SX.zeros(3, 1)
    for l_idx in reversed(range(n)):
        link = desc.links[l_idx]
        rot = sym.rotations[l_idx]
        acc_c, rc = accs_c[l_idx]
        i_w = rot @ ca.SX(link.inertia) @ rot.T
        w, dw = omegas[l_idx], domegas[l_idx]
        f_lin = link.mass * acc_c
        r_next = (sym.origins[l_idx + 1] - sym.origins[l_idx]) if l_idx + 1 < n else None
        f = f_lin + f_next
        mom = i_w @ dw + ca.cross(w, i_w @ w) + ca.cross(rc, f_lin) + n_next
        if r_next is not None:
            mom = mom + ca.cross(r_next, f_next)
        z = sym.axes[l_idx]
        tau[l_idx] = (ca.dot(z, mom) if link.revolute else ca.dot(z, f)) \
            + link.rotor_inertia * qdd[l_idx]
        f_next, n_next = f, mom
    return tau


class SerialRobot(FastEvaluators):
    """A serial robot with symbolic CasADi dynamics and fast numeric evaluation.

    Build it with :func:`robocert.dynamics.load_robot` or from a
    :class:`~robocert.dynamics.description.SerialDescription`. Numeric methods take and
    return numpy arrays (radians, metres, SI units). ``robot.sym`` holds the
    named ``casadi.Function`` objects for composing your own problems:
    ``D(q)``, ``C(q, dq)``, ``g(q)``, ``dg(q)``, ``V(q)``, ``christoffel(q)``
    (n*n*n vector, index ``i + n*j + n*n*k`` is c_{ijk}), ``inverse_dynamics(q,
    dq, ddq)``, ``forward_dynamics(q, dq, u)``,
    ``com(q)`` (3 x n, column i = h_i), ``frames(q)`` (4 x 4n, world
    transforms), ``axes(q)`` (3 x n, column i = world joint axis z_i),
    ``kinetic_energy(q, dq)``, ``friction(dq)``. The regressor
    is :attr:`regressor_function` (built on first use: it is the costliest).

    Args:
        desc: validated description.
        compiled: compile the numeric functions to C when a compiler exists.
    """

    def __init__(self, desc: SerialDescription, compiled: bool = True) -> None:
        self.desc = desc
        self.name = desc.name
        self.n = desc.n
        self._compiled = compiled
        q = ca.SX.sym("q", self.n)
        dq = ca.SX.sym("dq", self.n)
        ddq = ca.SX.sym("ddq", self.n)
        rotations, origins, axes = chain_kinematics(desc, q)
        com = [origins[i] + rotations[i] @ ca.SX(desc.links[i].com) for i in range(self.n)]
        self.symbols = SerialSymbols(q, dq, ddq, rotations, origins, axes, com)
        self.parameters = np.concatenate([link_parameters(l) for l in desc.links])
        dmat, pot = _mass_matrix_and_potential(desc, self.symbols, self.parameters)
        self._build(dmat, pot)

    # ------------------------------------------------------------------ symbolic
    def _build(self, dmat: ca.SX, pot: ca.SX) -> None:
        s = self.symbols
        q, dq, ddq = s.q, s.dq, s.ddq
        n = self.n
        opts = {"cse": True}
        grav = ca.gradient(pot, q)
        dgrav = ca.jacobian(grav, q)
        dgrav = 0.5 * (dgrav + dgrav.T)
        # dD[k] = dD/dq_k
        d_d = [ca.jacobian(dmat[:, j], q) for j in range(n)]  # d_d[j][i, k] = d d_ij / dq_k

        def dd(i: int, j: int, k: int) -> ca.SX:
            return d_d[j][i, k]

        chris = ca.SX.zeros(n * n * n, 1)
        for i in range(n):
            for j in range(n):
                for k in range(n):
                    chris[i + n * j + n * n * k] = 0.5 * (dd(k, j, i) + dd(k, i, j) - dd(i, j, k))
        cmat = ca.SX.zeros(n, n)
        for k in range(n):
            for j in range(n):
                cmat[k, j] = sum(chris[i + n * j + n * n * k] * dq[i] for i in range(n))
        tau = recursive_newton_euler(self.desc, s, dq, ddq)
        bias = recursive_newton_euler(self.desc, s, dq, ca.SX.zeros(n, 1))  # C qd + g
        u = ca.SX.sym("u", n)
        qdd = ca.solve(dmat, u - bias)
        kin = 0.5 * ca.dot(dq, dmat @ dq)
        visc = np.array([l.viscous for l in self.desc.links])
        coul = np.array([l.coulomb for l in self.desc.links])
        fric = ca.SX(visc) * dq + ca.SX(coul) * ca.sign(dq)
        frames = ca.horzcat(*[ca.vertcat(ca.horzcat(r, o), ca.SX([[0, 0, 0, 1]]))
                              for r, o in zip(s.rotations, s.origins, strict=True)])
        F = ca.Function
        self.sym = FunctionNamespace(
            D=F("D", [q], [dmat], ["q"], ["D"], opts),
            V=F("V", [q], [pot], ["q"], ["V"], opts),
            g=F("g", [q], [grav], ["q"], ["g"], opts),
            dg=F("dg", [q], [dgrav], ["q"], ["dg"], opts),
            christoffel=F("christoffel", [q], [chris], ["q"], ["c"], opts),
            C=F("C", [q, dq], [cmat], ["q", "dq"], ["C"], opts),
            inverse_dynamics=F("inverse_dynamics", [q, dq, ddq], [tau], ["q", "dq", "ddq"],
                               ["tau"], opts),
            forward_dynamics=F("forward_dynamics", [q, dq, u], [qdd], ["q", "dq", "u"],
                               ["ddq"], opts),
            kinetic_energy=F("kinetic_energy", [q, dq], [kin], ["q", "dq"], ["T"], opts),
            com=F("com", [q], [ca.horzcat(*s.com)], ["q"], ["h"], opts),
            frames=F("frames", [q], [frames], ["q"], ["T"], opts),
            axes=F("axes", [q], [ca.horzcat(*s.axes)], ["q"], ["z"], opts),
            friction=F("friction", [dq], [fric], ["dq"], ["tau_f"], opts),
        )

    @cached_property
    def regressor_function(self) -> ca.Function:
        """The regressor Y(q, dq, ddq) as a casadi.Function (built on first use)."""
        theta = ca.SX.sym("theta", self.parameters.size)
        dmat, pot = _mass_matrix_and_potential(self.desc, self.symbols, theta)
        s = self.symbols
        # tau(theta) = d/dt dL/dqd - dL/dq, written with AD (Lagrange's equations).
        kin = 0.5 * ca.dot(s.dq, dmat @ s.dq)
        p = ca.gradient(kin, s.dq)
        tau = (ca.jacobian(p, s.q) @ s.dq + ca.jacobian(p, s.dq) @ s.ddq
               - ca.gradient(kin, s.q) + ca.gradient(pot, s.q))
        y = ca.jacobian(tau, theta)
        return ca.Function("regressor", [s.q, s.dq, s.ddq], [y], ["q", "dq", "ddq"], ["Y"],
                           {"cse": True})

    # ------------------------------------------------------------------- numeric
    def numeric_function(self, name: str) -> ca.Function:
        """The Function compiled for :meth:`fast`: ``sym.<name>``, except for ``"D"``.

        D is evaluated from its composite-rigid-body form
        (:func:`robocert.dynamics.crba.composite_inertia_matrix`) with the chain seen
        from link 1 (:func:`robocert.dynamics.crba.seen_from_first_link`), which equals
        ``sym.D`` (the Lagrangian form of eq. 2.3, kept for the symbolic consumers)
        to rounding, does not depend on q_1 at all, and costs less than half of its
        operations.
        """
        if name != "D":
            return getattr(self.sym, name)
        q = self.symbols.q
        # Seen from link 1 at q_1 = 0: D is the same and exactly independent of q_1.
        rotations, origins, axes = chain_kinematics(seen_from_first_link(self.desc),
                                                    ca.vertcat(ca.SX(0), q[1:]))
        dmat = composite_inertia_matrix([l.revolute for l in self.desc.links], rotations,
                                        origins, axes, self.parameters, PARAMS_PER_LINK)
        return ca.Function("D", [q], [dmat], ["q"], ["D"], {"cse": True})

    # The methods below call the evaluators' ``call`` directly (no Python frame of
    # FastFunction.__call__): robot.g(q) then costs little more than the C call itself.
    def D(self, q: Any) -> np.ndarray:
        """Inertia matrix D(q), n x n (eq. 2.3)."""
        d = self.fast("D").call(q)
        return d if self.n > 1 else d.reshape(1, 1)

    def C(self, q: Any, dq: Any) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, qd), n x n (eq. 2.2)."""
        c = self.fast("C").call(q, dq)
        return c if self.n > 1 else c.reshape(1, 1)

    def g(self, q: Any) -> np.ndarray:
        """Gravity vector g(q) = dV/dq, n."""
        return self.fast("g").call(q)  # type: ignore[no-any-return]

    def dg(self, q: Any) -> np.ndarray:
        """Hessian dg/dq of the potential energy, n x n symmetric (eq. 3.9)."""
        h = self.fast("dg").call(q)
        return h if self.n > 1 else h.reshape(1, 1)

    def V(self, q: Any) -> float:
        """Potential energy V(q) (eq. 3.1)."""
        return float(self.fast("V").call(q)[0])

    def christoffel(self, q: Any) -> np.ndarray:
        """Christoffel symbols as an n x n x n array, ``X[i, j, k]`` = c_{ijk} (eq. 2.23)."""
        n = self.n
        return self.fast("christoffel").call(q).reshape((n, n, n), order="F")

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any) -> np.ndarray:
        """tau = D qdd + C qd + g (eq. 1.1), without friction."""
        return self.fast("inverse_dynamics").call(q, dq, ddq)  # type: ignore[no-any-return]

    def forward_dynamics(self, q: Any, dq: Any, u: Any) -> np.ndarray:
        """qdd = D^{-1} (u - C qd - g), without friction."""
        return self.fast("forward_dynamics").call(q, dq, u)  # type: ignore[no-any-return]

    def regressor(self, q: Any, dq: Any, ddq: Any) -> np.ndarray:
        """Y(q, qd, qdd) with tau = Y theta (property 1.4); theta is :attr:`parameters`."""
        return np.asarray(self.regressor_function(q, dq, ddq))

    def com(self, q: Any) -> np.ndarray:
        """Centre-of-mass positions h_i (eq. 2.1), shape (n, 3)."""
        return np.asarray(self.fast("com")(q)).T.reshape(self.n, 3)

    def frames(self, q: Any) -> np.ndarray:
        """World transforms of frames 1..n, shape (n, 4, 4)."""
        t = np.asarray(self.fast("frames")(q))
        return np.stack([t[:, 4 * i:4 * i + 4] for i in range(self.n)])

    def joint_axes(self, q: Any) -> np.ndarray:
        """World joint axes z_i (unit vectors), shape (n, 3); row i is joint i + 1."""
        return np.asarray(self.fast("axes")(q)).T.reshape(self.n, 3)

    def joint_origins(self, q: Any) -> np.ndarray:
        """World origins of the link frames (each on its joint axis), shape (n, 3)."""
        return self.frames(q)[:, :3, 3]

    def tool_frame(self, name: str, q: Any) -> np.ndarray:
        """World transform (4 x 4) of a tool frame of the description, or of a link frame.

        Raises:
            KeyError: no tool frame or link of that name (the message lists them).
        """
        for frame in self.desc.tool_frames:
            if frame.name == name:
                if frame.link < 0:
                    parent = Placement(np.asarray(self.desc.base_position, dtype=float),
                                       np.asarray(self.desc.base_rotation, dtype=float))
                    return parent.compose(frame.placement).matrix()
                return self.frames(q)[frame.link] @ frame.placement.matrix()
        for i, link in enumerate(self.desc.links):
            if link.name == name:
                return self.frames(q)[i]
        known = [f.name for f in self.desc.tool_frames] + [l.name for l in self.desc.links]
        raise KeyError(f"no frame named {name!r} (frames: {', '.join(known)})")

    def friction(self, dq: Any) -> np.ndarray:
        """Viscous plus Coulomb friction torque F_v qd + F_c sign(qd)."""
        return self.fast("friction").call(dq)  # type: ignore[no-any-return]

    # -------------------------------------------------------------------- limits
    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits (-inf where none)."""
        return np.array([l.limits[0] if l.limits else -np.inf for l in self.desc.links])

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits (+inf where none)."""
        return np.array([l.limits[1] if l.limits else np.inf for l in self.desc.links])

    @property
    def joint_types(self) -> str:
        return self.desc.joint_types

    def dh_table(self) -> str:
        """The modified DH table as text (angles in degrees).

        When a link is in the general form, the table lists every link's joint
        placement instead (origin xyz, rpy and axis).
        """
        if any(not l.is_mdh for l in self.desc.links):
            return self.placement_table()
        head = (f"{'i':>2} {'joint':>5} {'alpha[deg]':>10} {'a[m]':>8} {'d[m]':>8} "
                f"{'theta[deg]':>10} {'mass[kg]':>9}")
        rows = [head]
        for i, l in enumerate(self.desc.links, start=1):
            rows.append(f"{i:>2} {l.joint:>5} {np.degrees(l.alpha):>10.3f} {l.a:>8.4f} "
                        f"{l.d:>8.4f} {np.degrees(l.theta):>10.3f} {l.mass:>9.4f}")
        return "\n".join(rows)

    def placement_table(self) -> str:
        """Joint placements as text: origin xyz (m), rpy (deg), axis, mass."""
        rows = [f"{'i':>2} {'joint':>5} {'xyz[m]':>26} {'rpy[deg]':>26} {'axis':>23} "
                f"{'mass[kg]':>9}"]
        for i, l in enumerate(self.desc.links, start=1):
            p = l.placement
            xyz = " ".join(f"{v:8.4f}" for v in p.xyz)
            rpy = " ".join(f"{v + 0.0:8.3f}" for v in np.degrees(rpy_from_matrix(p.rotation)))
            axis = " ".join(f"{v:7.4f}" for v in l.axis)
            rows.append(f"{i:>2} {l.joint:>5} {xyz:>26} {rpy:>26} {axis:>23} {l.mass:>9.4f}")
        return "\n".join(rows)

    def __repr__(self) -> str:
        return f"SerialRobot({self.name!r}, {self.joint_types}, source={self.desc.source!r})\n" \
               + self.dh_table()


#: Former name of :class:`~robocert.dynamics.model.FunctionNamespace` (kept for importers).
_Namespace = FunctionNamespace
