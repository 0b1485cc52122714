r"""A path-dependent speed limit from a certified speed map: v_max(q) = L(q) f_i.

A domain certificate with a speed map (:mod:`robocert.certifier.speed_map`) bounds
||qdot|| state by state: Theorem 5.2K there certifies every initiation when

    ||qdot(t)|| <= L(q(t)) / T_i,   L(q) = min { R(K) : dist(q, K) <= R(K) },

R(K) the radius of the cell K (the larger of its own r*(K) and the global r*, with
restarts from the previous iterate). The planner keeps ``||qdot|| <= L(q) f_i (1 -
margin)`` (f_i = 1 / T_i, the margin left for tracking errors) on the whole path:

* **A box of states.** When all that is known of q(t) on a stretch of time is a box B
  (an enclosure of the actuated coordinates), the bound valid at every point of B is

      L(B) = min { R(K) : dist(B, K) <= R(K) } <= inf over q in B of L(q),

  dist(B, K) the Euclidean distance between the two boxes (0 when they meet): a cell
  within R(K) of some point of B is within R(K) of B, so the minimum is over a superset
  of the cells of every L(q), q in B, and can only be smaller
  (:meth:`SpeedLimit.box_bounds`; the cell of the minimum is recorded). This is the
  growth of the crossing rule: the box is grown by each cell's own radius, not only the
  cell that holds a sample.
* **toppra.** On a grid interval the actuated path q(s) lies in the box
  mid +- Q h / 2 (Q >= |q_s,j| on the interval, from both ends), intersected with the
  chord +- M h^2 / 8 (M >= |q_ss,j|, linear on a spline piece): both are proven for the
  spline (:func:`interval_boxes`). With v_i = L(B_i) f_i (1 - margin) the bound of
  interval i, x = sdot^2 <= v_i^2 / max ||q_s||^2 there; a grid point takes the smaller
  value of its adjacent intervals, and x is linear in s between grid points, so
  ||qdot(s)|| <= v_i on every interval (:func:`robocert.planner.timing.velocity_xbound`).
* **Verification.** Each piece between dense samples has a proven box of q (the
  actuated part of :func:`robocert.planner.domain_margin.domain_margin`) and a proven
  bound of ||qdot|| over it; the piece passes when that bound is at most L of its box
  times f_i (1 - margin) (:func:`robocert.planner.guarantee.verify`).

A re-plan after a failed check lowers every bound by the same factor
(:attr:`SpeedLimit.scale`); the bounds checked are always the unscaled ones.

The number of iterations a real-time loop needs with the map is the largest m over its
cells (:attr:`SpeedLimit.m`, :meth:`SpeedMap.m_max`). Units: rad (m for prismatic
coordinates), rad/s, Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from robocert.certifier.speed_map_result import TOUCH_ATOL, TOUCH_RTOL, SpeedMap
from robocert.errors import CertificateError

__all__ = ["SpeedLimit", "interval_boxes", "V_MAX_FROM_SPEED_MAP", "TOUCH_ATOL"]

#: ``v_max_from`` of a plan whose speed bound comes from a speed map.
V_MAX_FROM_SPEED_MAP = "speed map"


@dataclass(frozen=True, eq=False)
class SpeedLimit:
    """v_max(q) = L(q) f_i (1 - speed_margin) of a certified speed map.

    Attributes:
        speed_map: the map (cells of the actuated box of D' with their radii).
        f_i: the real-time loop's initiation frequency 1 / T_i (Hz).
        speed_margin: fraction of L(q) f_i kept for tracking errors, in [0, 1).
        restarts: use the radii of starts from the previous iterate (r*(K)).
        scale: a factor <= 1 applied to the bounds handed to toppra after a failed
            check (1 for the bounds that are checked).
    """

    speed_map: SpeedMap
    f_i: float
    speed_margin: float = 0.0
    restarts: bool = True
    scale: float = 1.0

    @classmethod
    def from_certificate(cls, cert: dict[str, Any], f_i: float, speed_margin: float = 0.0,
                         restarts: bool = True) -> SpeedLimit | None:
        """The limit of the ``speed_map`` block of a certificate.json dict (None without one).

        Raises:
            CertificateError: the block is malformed (the field is named).
        """
        block = cert.get("speed_map") if cert else None
        if block is None:
            return None
        if not isinstance(block, dict):
            raise CertificateError(f"domain certificate: field 'speed_map': expected an "
                                   f"object, got {type(block).__name__}")
        return cls(SpeedMap.from_dict(block), float(f_i), float(speed_margin), restarts)

    @property
    def factor(self) -> float:
        """Radius to speed: f_i (1 - speed_margin) scale (Hz)."""
        return self.f_i * (1.0 - self.speed_margin) * self.scale

    @property
    def m(self) -> int | None:
        """The largest m over the cells (a fixed iteration count valid in every cell)."""
        return self.speed_map.m_max(self.restarts)

    @property
    def n(self) -> int:
        """Number of actuated coordinates."""
        return self.speed_map.n

    def scaled(self, ratio: float) -> SpeedLimit:
        """A copy whose bounds are ``ratio`` times lower (a re-plan target)."""
        return replace(self, scale=self.scale * float(ratio))

    def unscaled(self) -> SpeedLimit:
        """The bounds to check (scale 1)."""
        return replace(self, scale=1.0)

    def radii(self) -> np.ndarray:
        """R(K_k) of every cell (rad)."""
        return np.array([self.speed_map.radius(k, self.restarts)
                         for k in range(len(self.speed_map.cells))])

    def box_bounds(self, lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
        """The bound valid on every point of each box: L(B) f_i (1 - margin) scale.

        Args:
            lower, upper: boxes of the actuated coordinates (or of q': the first n
                columns are used), shape (N, n) or (N, n').

        Returns:
            (bound, cell): the speed bound of each box (rad/s; 0 when the box leaves the
            actuated box of D') and the index of the cell whose radius gives it (-1 when
            none does).
        """
        lo = np.atleast_2d(np.asarray(lower, dtype=float))[:, :self.n]
        hi = np.atleast_2d(np.asarray(upper, dtype=float))[:, :self.n]
        cells = self.speed_map.cells
        clo = np.array([c.lower for c in cells])
        chi = np.array([c.upper for c in cells])
        radius = self.radii()
        gap = np.maximum(np.maximum(clo[None] - hi[:, None], lo[:, None] - chi[None]), 0.0)
        dist = np.linalg.norm(gap, axis=2)
        touch = dist <= radius[None] * (1.0 + TOUCH_RTOL) + TOUCH_ATOL
        cand = np.where(touch, radius[None], np.inf)
        cell = np.argmin(cand, axis=1)
        rad = cand[np.arange(len(lo)), cell]
        dlo = self.speed_map.domain.lower[:self.n]
        dhi = self.speed_map.domain.upper[:self.n]
        inside = np.all((lo >= dlo) & (hi <= dhi), axis=1)   # exact: no speed outside D'
        ok = inside & np.isfinite(rad)
        rad = np.where(ok, rad, 0.0)
        cell = np.where(ok, cell, -1)
        return rad * self.factor, cell.astype(int)

    def point_bounds(self, points: Any) -> np.ndarray:
        """L(q) f_i (1 - margin) scale at each row of ``points`` (rad/s), by
        :meth:`SpeedMap.local_bounds`."""
        return self.speed_map.local_bounds(points, restarts=self.restarts) * self.factor


def interval_boxes(s: np.ndarray, q: np.ndarray, qs: np.ndarray, qss: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Proven boxes of a spline path q(s) on each grid interval (module docstring).

    Args:
        s: grid points (N+1,), every spline knot among them.
        q, qs, qss: q and its first two path derivatives there, (N+1, n) each.

    Returns:
        (lower, upper), (N, n) each.
    """
    h = np.diff(s)[:, None]
    qa, qb = q[:-1], q[1:]
    m2 = np.maximum(np.abs(qss[:-1]), np.abs(qss[1:]))
    lip = 0.5 * (np.abs(qs[:-1]) + np.abs(qs[1:]) + h * m2)
    curv = m2 * h ** 2 / 8.0
    up = np.minimum(0.5 * (qa + qb + lip * h), np.maximum(qa, qb) + curv)
    low = np.maximum(0.5 * (qa + qb - lip * h), np.minimum(qa, qb) - curv)
    return low, up
