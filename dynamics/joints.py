"""Rigid placements and rigid-body inertia of a general kinematic description (numpy only).

A joint of a serial chain in the general form is placed by its origin in the
parent link's frame (a :class:`Placement`: translation ``xyz`` and rotation,
the URDF ``<origin xyz rpy>``) and moves about (revolute) or along (prismatic)
a unit axis given in the joint frame. The child link's frame is the joint frame
moved by q. The modified Denavit-Hartenberg transform of Craig is one such
placement (:func:`mdh_placement`).

Fixed joints carry no coordinate: the bodies they attach are lumped into the
parent body (:func:`lump_bodies`, the parallel-axis theorem), and their frames
are kept as tool frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Body",
    "Placement",
    "lump_bodies",
    "mdh_placement",
    "rot_x_snapped",
    "rpy_from_matrix",
    "rpy_matrix",
]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation Rz(yaw) Ry(pitch) Rx(roll), angles in radians (the URDF ``rpy`` convention)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def rot_x_snapped(alpha: float) -> np.ndarray:
    """Rot_x(alpha) with cosines and sines below 1e-15 snapped to exact zeros.

    The snap makes the axes of e.g. alpha = 90 deg exactly orthogonal, so that
    symbolic cross products of such axes are structural zeros.
    """
    c, s = np.cos(alpha), np.sin(alpha)
    c, s = (0.0 if abs(c) < 1e-15 else c), (0.0 if abs(s) < 1e-15 else s)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True)
class Placement:
    """A rigid transform: ``p_parent = rotation @ p_child + xyz``.

    Attributes:
        xyz: translation (m), shape (3,).
        rotation: rotation matrix, shape (3, 3).
    """

    xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    @classmethod
    def from_xyz_rpy(cls, xyz: np.ndarray, rpy: np.ndarray) -> Placement:
        """Placement of a URDF ``<origin xyz rpy>`` (rpy in radians)."""
        return cls(np.asarray(xyz, dtype=float).copy(), rpy_matrix(*map(float, rpy)))

    def compose(self, other: Placement) -> Placement:
        """``self * other``: ``other`` is given in the frame that ``self`` places."""
        return Placement(self.xyz + self.rotation @ other.xyz, self.rotation @ other.rotation)

    def matrix(self) -> np.ndarray:
        """The 4 x 4 homogeneous transform."""
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.xyz
        return t

    def is_identity(self) -> bool:
        """True when translation and rotation are exactly zero and the identity."""
        return bool(np.all(self.xyz == 0.0) and np.all(self.rotation == np.eye(3)))


def mdh_placement(alpha: float, a: float, d: float, theta: float) -> Placement:
    """Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d) (Craig's modified DH, radians, m).

    The rotation is Rot_x(alpha) Rot_z(theta) with Rot_x snapped as in
    :func:`rot_x_snapped`; the translation is ``a x + d Rot_x(alpha) z``.
    """
    rx = rot_x_snapped(alpha)
    c, s = math.cos(theta), math.sin(theta)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Placement(rx[:, 0] * a + rx[:, 2] * d, rx @ rz)


@dataclass(frozen=True)
class Body:
    """Mass, centre of mass and inertia about the centre of mass, in one frame (SI units)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def moved(self, placement: Placement) -> Body:
        """The same body expressed in the frame that ``placement`` places this frame in."""
        rot = placement.rotation
        return Body(self.mass, placement.xyz + rot @ self.com, rot @ self.inertia @ rot.T)


def lump_bodies(bodies: list[Body]) -> Body:
    """One rigid body equal to several rigidly joined bodies given in a common frame.

    The mass adds; the centre of mass is the mass-weighted mean (the origin when
    the total mass is 0); each inertia moves to the common centre of mass by the
    parallel-axis theorem I + m (r^T r 1 - r r^T).
    """
    mass = float(sum(b.mass for b in bodies))
    if mass > 0.0:
        com = sum(b.mass * b.com for b in bodies) / mass
    else:
        com = np.zeros(3)
    inertia = np.zeros((3, 3))
    for b in bodies:
        r = b.com - com
        inertia = inertia + b.inertia + b.mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return Body(mass, np.asarray(com, dtype=float), 0.5 * (inertia + inertia.T))


def rpy_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (radians) with ``rpy_matrix(*rpy) == rotation`` (pitch in [-pi/2, pi/2])."""
    r = np.asarray(rotation, dtype=float)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: put the whole turn in roll
        return np.array([math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0])
    return np.array([math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])])
