"""The workspace W of eq. 1.4 over which the serial bounds are taken."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robocert.certifier.proven.reduction import joint_range
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError

__all__ = ["Workspace"]


@dataclass(frozen=True)
class Workspace:
    """The box W of eq. 1.4: revolute joints in [-pi, pi], prismatic joints in their limits.

    Attributes:
        lower, upper: the box (rad / m).
        revolute: joint types.
        limited: prismatic joints whose limits came from the robot file.
    """

    lower: np.ndarray
    upper: np.ndarray
    revolute: np.ndarray
    limited: tuple[int, ...]

    @classmethod
    def from_robot(cls, robot: SerialRobot, need_limits: bool) -> Workspace:
        """Build W; a prismatic joint without limits is an error when ``need_limits``.

        Without ``need_limits`` (the quantity does not depend on prismatic variables, e.g.
        D of a class BD robot) an unlimited prismatic joint gets the box [-1, 1] m.
        """
        lo, hi, limited = [], [], []
        for k, link in enumerate(robot.desc.links):
            span = joint_range(link)
            if span is not None:
                lo.append(span[0])
                hi.append(span[1])
                if not link.revolute:
                    limited.append(k)
            elif need_limits:
                raise CertificateError(
                    f"{robot.desc.source}: prismatic joint {k + 1} ({link.name}) has no "
                    "'limits'; the robot is outside class BD/BGJ, so its bounds exist only "
                    "inside given prismatic limits (eq. 1.4)")
            else:
                lo.append(-1.0)
                hi.append(1.0)
        return cls(np.array(lo), np.array(hi),
                   np.array([l.revolute for l in robot.desc.links]), tuple(limited))

    def limits_dict(self) -> dict[str, list[float]]:
        """The prismatic limits from the robot file, {"q2": [lo, hi]} (m)."""
        return {f"q{k + 1}": [float(self.lower[k]), float(self.upper[k])]
                for k in self.limited}

    def qbar(self, k: int) -> float:
        """q_bar_k of eq. 1.4: the largest |q_k| on the stroke (m)."""
        return float(max(abs(self.lower[k]), abs(self.upper[k])))

    def opt_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The box given to IPOPT: revolute joints get [-2 pi, 2 pi] (no artificial edge)."""
        lo = np.where(self.revolute, -2 * np.pi, self.lower)
        hi = np.where(self.revolute, 2 * np.pi, self.upper)
        return lo, hi

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Revolute angles wrapped to [-pi, pi); prismatic ones clipped to their stroke."""
        q = np.array(q, dtype=float)
        q[self.revolute] = (q[self.revolute] + np.pi) % (2 * np.pi) - np.pi
        pris = ~self.revolute
        q[pris] = np.clip(q[pris], self.lower[pris], self.upper[pris])
        return q

