"""Geometric paths: joint-space splines and end-effector curves.

A :class:`JointPath` is a C2 cubic spline q(s) of the actuated coordinates
(radians / metres) over a path parameter s, usable directly as a toppra
geometric path (``path(s, order)``). For closed-chain robots it also carries a
spline of the full coordinates q' through the inverse-kinematics samples
(used as the starting guess of q' = sigma(q), eq. 1.9 of the Gunawardana
thesis, and for planning-time dynamics).

Inside one spline piece q_ss is linear and q_sss constant; the continuous-time
checks of :mod:`robocert.planner.guarantee` rely on that, so :meth:`JointPath.knots`
are always part of the planning and verification grids.

End-effector curves (:class:`CartesianPath`) are parameterised by arc length
(m): :func:`circle` (centre, radius, plane) and :func:`segment` (a straight
line for pick and place, section 4.3 of the Gunawardana thesis). They are
mapped to joint space by :mod:`robocert.planner.ik`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from toppra.interpolator import AbstractGeometricPath

from robocert.errors import PlanningError

__all__ = ["JointPath", "CartesianPath", "via_points", "circle", "segment"]


class JointPath(AbstractGeometricPath):
    """Cubic spline q(s) of the actuated coordinates, a toppra geometric path.

    Args:
        s: strictly increasing path parameters of the samples, shape (K,).
        q: actuated coordinates at the samples (rad / m), shape (K, n).
        bc_type: scipy ``CubicSpline`` end conditions (``"natural"``, or
            ``((1, q_s0), (1, q_sK))`` to clamp the end tangents).
        full: optional spline of the full coordinates q' over the same s.
        label: description used in messages.
    """

    def __init__(self, s: np.ndarray, q: np.ndarray, bc_type: Any = "natural",
                 full: CubicSpline | None = None, label: str = "joint path") -> None:
        s = np.asarray(s, dtype=float)
        q = np.asarray(q, dtype=float).reshape(len(s), -1)
        self.spline = CubicSpline(s, q, axis=0, bc_type=bc_type)
        self.spline_bc = bc_type
        self._der = [self.spline, self.spline.derivative(1), self.spline.derivative(2),
                     self.spline.derivative(3)]
        self.full = full
        self.label = label

    def __call__(self, path_positions: Any, order: int = 0) -> np.ndarray:
        """q (order 0), q_s (1), q_ss (2) or q_sss (3) at s; shape (N, n) for arrays."""
        return self._der[order](path_positions)

    @property
    def dof(self) -> int:
        return int(self.spline.c.shape[2])

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.spline.x[0], self.spline.x[-1]])

    @property
    def waypoints(self) -> tuple[np.ndarray, np.ndarray]:
        return self.spline.x, self.spline(self.spline.x)

    @property
    def knots(self) -> np.ndarray:
        """Break points of the spline (s values where q_sss may jump)."""
        return self.spline.x

    def full_guess(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(q', q'_s) of the full-coordinate spline at s, or None for serial robots."""
        if self.full is None:
            return None
        return self.full(s), self.full(s, 1)


def via_points(points: Any, degrees: bool = False) -> JointPath:
    """A natural cubic spline through joint-space via-points, chord-length parameterised.

    s is the cumulative Euclidean distance between consecutive via-points
    (rad for revolute joints), so ||q_s|| is close to 1 along the path and
    exactly 1 on a two-point (straight) path.

    Args:
        points: via-points, shape (K, n), K >= 2.
        degrees: the points are in degrees (converted to radians).

    Raises:
        PlanningError: fewer than two points, or two consecutive points equal.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[0] < 2:
        raise PlanningError(f"a joint path needs at least 2 via-points of equal length, got "
                            f"shape {pts.shape}", constraint="path")
    if degrees:
        pts = np.radians(pts)
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if np.any(step <= 0.0):
        k = int(np.argmin(step))
        raise PlanningError(f"via-points {k + 1} and {k + 2} coincide", constraint="path",
                            where=k + 1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    return JointPath(s, pts, "natural", label=f"{len(pts)} via-points")


@dataclass(frozen=True)
class CartesianPath:
    """An end-effector curve p(s) parameterised by arc length s in [0, length] (m).

    Attributes:
        kind: ``"circle"`` or ``"segment"``.
        length: arc length (m).
        origin, e1, e2: the curve lies in origin + span(e1, e2) (world frame, m).
        center, radius, start_angle, direction: circle data (angles in rad,
            direction +1 counter-clockwise about e1 x e2, -1 clockwise).
        start, end: segment end points (m).
    """

    kind: str
    length: float
    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    radius: float = 0.0
    start_angle: float = 0.0
    direction: int = 1
    start: np.ndarray = field(default_factory=lambda: np.zeros(3))
    end: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def evaluate(self, s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, p_s, p_ss) at arc lengths s, each shaped (N, 3) (m, 1, 1/m)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if self.kind == "circle":
            th = self.start_angle + self.direction * s / self.radius
            c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
            p = self.origin + self.radius * (c * self.e1 + sn * self.e2)
            ps = self.direction * (-sn * self.e1 + c * self.e2)
            pss = -(c * self.e1 + sn * self.e2) / self.radius
            return p, ps, pss
        u = (self.end - self.start) / self.length
        p = self.start + s[:, None] * u
        return p, np.tile(u, (len(s), 1)), np.zeros((len(s), 3))

    def in_plane(self, p: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """Coordinates of world points p (N, 3) along the rows of ``basis`` (2 or 3, 3)."""
        return p @ basis.T


def _plane(normal: Any) -> tuple[np.ndarray, np.ndarray]:
    nrm = np.asarray(normal, dtype=float)
    if nrm.shape != (3,) or np.linalg.norm(nrm) == 0.0:
        raise PlanningError(f"plane normal must be a nonzero 3-vector, got {normal!r}",
                            constraint="path")
    nrm = nrm / np.linalg.norm(nrm)
    if abs(abs(nrm[2]) - 1.0) < 1e-12:
        e1 = np.array([1.0, 0.0, 0.0])
        return e1, np.cross(nrm, e1)
    e1 = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = e1 - np.dot(e1, nrm) * nrm
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(nrm, e1)


def _point3(p: Any) -> np.ndarray:
    arr = np.asarray(p, dtype=float).ravel()
    if arr.size == 2:
        arr = np.array([arr[0], arr[1], 0.0])
    if arr.shape != (3,):
        raise PlanningError(f"a point needs 2 or 3 coordinates, got {p!r}", constraint="path")
    return arr


def circle(center: Any, radius: float, normal: Any = (0.0, 0.0, 1.0), start_angle: float = 0.0,
           turns: float = 1.0, clockwise: bool = False) -> CartesianPath:
    """A circle (or an arc of ``turns`` revolutions) of the end effector.

    The point at angle th is center + radius (cos th e1 + sin th e2) with
    (e1, e2, normal) right-handed; for the default normal +z, e1 = x and e2 = y,
    so start_angle = -pi/2 starts at the bottom of the circle.

    Args:
        center: centre (m), 2 (in the x-y plane) or 3 coordinates.
        radius: radius (m), > 0.
        normal: plane normal (world frame).
        start_angle: angle of the start point (rad).
        turns: revolutions, > 0.
        clockwise: sense of travel about the normal.
    """
    if not radius > 0.0 or not turns > 0.0:
        raise PlanningError(f"circle radius and turns must be > 0, got {radius}, {turns}",
                            constraint="path")
    e1, e2 = _plane(normal)
    return CartesianPath("circle", 2.0 * math.pi * radius * turns, _point3(center), e1, e2,
                         radius=float(radius), start_angle=float(start_angle),
                         direction=-1 if clockwise else 1)


def segment(start: Any, end: Any) -> CartesianPath:
    """A straight end-effector segment from ``start`` to ``end`` (m)."""
    a, b = _point3(start), _point3(end)
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        raise PlanningError("segment start and end coincide", constraint="path")
    e1 = (b - a) / length
    return CartesianPath("segment", length, a, e1, np.zeros(3), start=a, end=b)
