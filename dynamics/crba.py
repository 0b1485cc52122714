"""The inertia matrix D(q) of a serial chain by composite rigid bodies (CRBA), CasADi SX.

Used for the numeric evaluator of D (:meth:`robocert.dynamics.serial.SerialRobot.D`):
the same matrix as the Lagrangian assembly of eq. 2.3 (which the symbolic
``robot.sym.D`` keeps, for the interval bounds and the Christoffel symbols),
with less than half of its operations, because no Jacobian is formed.

Walking from the tip to the base, the links j..n form a composite body whose
mass M_j, first moment H_j about the origin o_j of frame j and inertia J_j
about o_j (world axes) are

    M_j = m_j + M_{j+1},   H_j = h_j + H_{j+1} + M_{j+1} r_j,
    J_j = R_j I_j R_j^T + J_{j+1} + (H_{j+1} . r_j + G . r_j) 1 - r_j G^T - H_{j+1} r_j^T,
    G = H_{j+1} + M_{j+1} r_j,

with r_j = o_{j+1} - o_j, h_j = R_j m_j c_j and I_j the link's inertia about
o_j in its own frame (parallel-axis theorem; :func:`robocert.dynamics.serial.link_parameters`).
Moving joint j alone at unit rate (axis z_j through o_j) gives the composite
the momentum P = z_j x H_j, L = J_j z_j about o_j (revolute), or P = M_j z_j,
L = H_j x z_j (prismatic); D_ij for i <= j is the power of that momentum
under the motion of joint i, z_i . L_i (revolute i) or z_i . P (prismatic i),
where L_i = L + (o_j - o_i) x P is the angular momentum about o_i, carried
from o_j one joint at a time. Rotor inertias add to the diagonal.

D does not change when the whole chain is moved rigidly, so it does not depend
on the base placement nor on q_1. :func:`seen_from_first_link` gives the chain
with its base in the frame of link 1 at q_1 = 0; its kinematics, evaluated at
q_1 = 0, give the same D with fewer operations (no trigonometry of q_1) and
make the computed D exactly independent of q_1.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.description import SerialDescription
from robocert.dynamics.joints import Placement

__all__ = ["composite_inertia_matrix", "seen_from_first_link"]

_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _symmetric(entries: dict[tuple[int, int], Any]) -> ca.SX:
    """The 3 x 3 symmetric SX matrix of the upper-triangle ``entries``."""
    def e(a: int, b: int) -> Any:
        return entries[(a, b) if a <= b else (b, a)]

    return ca.vertcat(*[ca.horzcat(*[e(a, b) for b in range(3)]) for a in range(3)])


def _rotated(rot: ca.SX, inertia: np.ndarray) -> ca.SX:
    """rot @ inertia @ rot.T, forming only the six distinct entries."""
    ri = rot @ ca.SX(inertia)
    return _symmetric({(a, b): ca.dot(ri[a, :].T, rot[b, :].T) for a, b in _PAIRS})


def _shifted(inertia: ca.SX, first: ca.SX, moved: ca.SX, r: ca.SX) -> ca.SX:
    """Inertia about o of a body with ``inertia`` and ``first`` moment H about o + r.

    ``moved`` is G = H + M r, its first moment about o. The entries are
    J_ab - r_a G_b - H_a r_b off the diagonal and J_aa + sum_{b != a} r_b (H_b + G_b)
    on it (the parallel-axis shift written without cancelling terms).
    """
    entries = {}
    for a, b in _PAIRS:
        if a == b:
            k, l = (c for c in range(3) if c != a)
            entries[(a, a)] = inertia[a, a] + (r[k] * (first[k] + moved[k])
                                               + r[l] * (first[l] + moved[l]))
        else:
            entries[(a, b)] = inertia[a, b] - r[a] * moved[b] - first[a] * r[b]
    return _symmetric(entries)


def seen_from_first_link(desc: SerialDescription) -> SerialDescription:
    """``desc`` with the base placed in the frame of link 1 at q_1 = 0 (same D(q)).

    The first joint keeps its type and axis; its placement becomes the identity
    and the base placement is dropped. Evaluate the kinematics of the result
    at q_1 = 0: the frames are those of ``desc`` seen from link 1.
    """
    first = desc.links[0]
    nan = float("nan")
    first = dataclasses.replace(first, alpha=nan, a=nan, d=nan, theta=nan,
                                origin=Placement(np.zeros(3), np.eye(3)),
                                joint_axis=np.array(first.axis, dtype=float))
    return dataclasses.replace(desc, links=(first, *desc.links[1:]),
                               base_position=np.zeros(3), base_rotation=np.eye(3))


def composite_inertia_matrix(revolute: list[bool], rotations: list[ca.SX],
                             origins: list[ca.SX], axes: list[ca.SX],
                             params: np.ndarray, per_link: int) -> ca.SX:
    """D(q) (n x n SX) by composite rigid bodies, in world coordinates.

    Args:
        revolute: per joint, revolute (True) or prismatic (False).
        rotations, origins, axes: R_0^i, o_i and z_i of frames 1..n (SX, world).
        params: numeric parameters, ``per_link`` per link in the order m, m c
            (3, frame i), I about o_i (xx, xy, xz, yy, yz, zz, frame i), rotor inertia.
        per_link: parameters per link (the rotor inertia is the last one used).
    """
    n = len(revolute)
    dmat = ca.SX.zeros(n, n)
    mass: Any = None
    first = inertia = ca.SX.zeros(3, 1)
    for j in reversed(range(n)):
        p = np.asarray(params[j * per_link:(j + 1) * per_link], dtype=float)
        i_o = np.array([[p[4], p[5], p[6]], [p[5], p[7], p[8]], [p[6], p[8], p[9]]])
        rot = rotations[j]
        h = rot @ ca.SX(p[1:4])
        own = _rotated(rot, i_o)
        if mass is None:
            mass, first, inertia = ca.SX(p[0]), h, own
        else:
            r = origins[j + 1] - origins[j]
            moved = first + mass * r
            inertia = own + _shifted(inertia, first, moved, r)
            first = h + moved
            mass = mass + p[0]
        z = axes[j]
        if revolute[j]:
            ang, lin = inertia @ z, ca.cross(z, first)
        else:
            ang, lin = ca.cross(first, z), mass * z
        for i in reversed(range(j + 1)):
            if i < j:
                ang = ang + ca.cross(origins[i + 1] - origins[i], lin)
            value = ca.dot(axes[i], ang) if revolute[i] else ca.dot(axes[i], lin)
            dmat[i, j] = value
            if i != j:
                dmat[j, i] = value
        dmat[j, j] += p[per_link - 1]
    return dmat
