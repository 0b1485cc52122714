"""Configuration-independent quantities of eq. 3.17-3.21 and 3.31 (closed forms of beta, c4)."""

from __future__ import annotations

import numpy as np

from robocert.certifier.classes import axes_parallel, axis_fixed, up_vector
from robocert.dynamics.serial import SerialRobot

__all__ = ["Geometry"]


class Geometry:
    """Configuration-independent quantities of eq. 3.17-3.21, 3.31 (0-based joints)."""

    def __init__(self, robot: SerialRobot) -> None:
        self.robot = robot
        n = robot.n
        links = robot.desc.links
        self.rev = [l.revolute for l in links]
        self.g = float(np.linalg.norm(robot.desc.gravity))
        vc = up_vector(robot)
        self.vc = np.zeros(3) if vc is None else vc
        self.m = np.array([l.mass for l in links])
        self.mbar = np.array([self.m[i:].sum() for i in range(n)])  # eq. 3.4
        frames = robot.frames(np.zeros(n))
        self.rot = [frames[i, :3, :3] for i in range(n)]
        self.base = np.asarray(robot.desc.base_rotation, dtype=float)
        # joint axes in the base frame at q = 0 (the frames' z for modified DH rows)
        self.z = list(robot.joint_axes(np.zeros(n)))
        self.dprime = []  # eq. 2.9 in frame i-1 (constant offset of a prismatic joint included)
        for l in links:
            if l.is_mdh:
                ca_, sa = np.cos(l.alpha), np.sin(l.alpha)
                self.dprime.append(np.array([l.a, -l.d * sa, l.d * ca_]))
            else:  # a general joint: the origin of frame i in frame i-1
                self.dprime.append(np.asarray(l.placement.xyz, dtype=float))
        self.com = [np.asarray(l.com, dtype=float) for l in links]
        self._par: dict[tuple[int, int], bool] = {}
        self.fixed = [axis_fixed(robot, j) if self.rev[j] else False for j in range(n)]

    def parallel(self, a: int, b: int) -> bool:
        """z_a and z_b are parallel for every configuration (decided once per pair)."""
        key = (min(a, b), max(a, b))
        if key not in self._par:
            self._par[key] = a == b or axes_parallel(self.robot, key[0], key[1]).zero
        return self._par[key]

    def chain_parallel(self, k: int, i: int) -> bool:
        """All revolute l with k < l <= i have z_l always parallel to z_k (eq. 3.20, 3.21)."""
        return all(self.parallel(l, k) for l in range(k + 1, i + 1) if self.rev[l])

    def rot_before(self, i: int) -> np.ndarray:
        """Rotation of frame i - 1 at q = 0 (the base rotation for the first joint)."""
        return self.base if i == 0 else self.rot[i - 1]

    def mu(self, j: int) -> float:
        """mu_j of eq. 3.18 (bound of ||v_c x z_j||)."""
        if not self.rev[j]:
            return 0.0
        if self.fixed[j]:
            return float(np.linalg.norm(np.cross(self.z[j], self.vc)))
        return 1.0

    def mu_pair(self, k: int, i: int) -> float:
        """mu_{k,i} of eq. 3.31 (bound of ||z_k x z_i||), constant case evaluated exactly."""
        if self.chain_parallel(k, i):
            return float(np.linalg.norm(np.cross(self.z[k], self.z[i])))
        return 1.0

    def dbar(self, k: int, i: int) -> float:
        """d_bar_{k,i} of eq. 3.20 (bound of ||z_k x d'_i||)."""
        if self.chain_parallel(k, i):
            return float(np.linalg.norm(np.cross(self.z[k], self.rot_before(i) @ self.dprime[i])))
        return float(np.linalg.norm(self.dprime[i]))

    def cbar(self, k: int, i: int) -> float:
        """c_bar_{k,i} of eq. 3.21 (bound of ||z_k x c_i||)."""
        if self.chain_parallel(k, i):
            return float(np.linalg.norm(np.cross(self.z[k], self.rot[i] @ self.com[i])))
        return float(np.linalg.norm(self.com[i]))

    def bbar(self, k: int) -> float:
        """b_bar_k of eq. 3.19."""
        n = self.robot.n
        if not self.rev[k]:
            return 0.0
        return (sum(self.mbar[i] * self.g * self.dbar(k, i) for i in range(k + 1, n))
                + sum(self.m[i] * self.g * self.cbar(k, i) for i in range(k, n)))

