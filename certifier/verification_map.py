r"""A reference against a certificate's speed map, for the condition of eq. 5.23.

With a speed map (:mod:`robocert.certifier.speed_map`) the bound on ||qdot_d|| is local:
Theorem 5.2K certifies every initiation when ||qdot_d(t)|| <= L(q_d(t)) / T_i, L(q) the
smallest radius R(K) of the cells K within R(K) of q. :func:`map_speed_along` cuts the
reference into pieces, each with the speed it reaches and the radius that bounds it:

* with the plan's ``speed_map`` block (the trajectory planned with this map), one piece
  per stretch of plan.json: its speed the planner's proven bound ``qdot_norm_max`` there,
  its radius the one it was planned for, v_bound / (f_i (1 - speed_margin)), never above
  the certificate's R(K) of the cell K the plan names (a proven bound against a proven
  radius);
* else one piece per sample of the reference (2001 instants over [0, t_end] and its own
  samples): ||qdot_d|| against L(q_d) there (attained values).

The condition compares each piece's speed with its radius / T_i; the piece of the largest
ratio speed / radius (the same for every T_i) is kept with its numbers
(:class:`MapSpeedAlong`).

The iterations. Theorem 5.2K (ii) certifies an initiation that starts in a cell K with the
m that belongs to R(K): m(K), or the global m when the global radius is the larger
(:meth:`SpeedMap.iterations`). The reference needs the largest of these over the cells
holding its samples (``m_required``). The loop starts from the flown state, which may
lie in a neighbouring cell; the run's check against the map's m_max, the largest m of any
cell (:data:`robocert.certifier.speed_map_checks.SPEED_MAP_ITERATIONS`), covers that.
Units: rad (m for prismatic coordinates), s, rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from robocert.certifier.speed_map_result import SpeedMap
from robocert.dynamics.references import Reference, SampledReference

__all__ = ["MapSpeedAlong", "map_speed_along", "MAP_SPEED_PLANNED", "MAP_SPEED_SAMPLED",
           "SAMPLES"]

#: Instants at which the reference is sampled over [0, t_end] (besides its own samples).
SAMPLES = 2001
#: How the pieces' speeds are obtained, named in the condition.
MAP_SPEED_PLANNED = "the planner's proven bound of every stretch (plan.json speed_map)"
MAP_SPEED_SAMPLED = (f"the reference sampled at {SAMPLES} instants and its own samples "
                     "(attained)")
#: A sample lies in a cell when its distance to the cell's box is at most this (rad).
_CONTAIN_ATOL = 1e-12


@dataclass(frozen=True)
class MapSpeedAlong:
    """The reference's pieces against the speed map, reduced to what the condition reads.

    Attributes:
        peak: the largest speed of the pieces, max ||qdot_d|| (rad/s).
        speed: the speed of the piece of the largest ratio speed / radius (rad/s).
        radius: the radius bounding that piece, R(K) or L(q_d) (rad); the piece is within
            the map when speed <= radius / T_i.
        cell: the cell whose radius it is (index into the certificate's
            ``speed_map.cells``; None when no cell gives a radius).
        where: the piece, in words (a stretch of plan.json or an instant).
        m_required: the largest m of the cells holding the reference's samples (None when
            none of them has a radius).
        restarts: the radii are those of restarts from the previous iterate (r*(K)).
        source: where the speeds come from (:data:`MAP_SPEED_PLANNED` or
            :data:`MAP_SPEED_SAMPLED`).
    """

    peak: float
    speed: float
    radius: float
    cell: int | None
    where: str
    m_required: int | None
    restarts: bool
    source: str


def _sample_times(reference: Reference, t_end: float) -> np.ndarray:
    ts = np.linspace(0.0, t_end, SAMPLES)
    if isinstance(reference, SampledReference):
        ts = np.concatenate([ts, reference.t[reference.t <= t_end]])
    return np.sort(ts)


def _m_required(smap: SpeedMap, restarts: bool, q: np.ndarray) -> int | None:
    """The largest m of the cells holding a row of ``q`` (actuated coordinates)."""
    lo = np.array([c.lower for c in smap.cells])
    hi = np.array([c.upper for c in smap.cells])
    pts = np.atleast_2d(q)[:, :smap.n]
    gap = pts[:, None, :] - np.clip(pts[:, None, :], lo[None], hi[None])
    held = np.any(np.linalg.norm(gap, axis=2) <= _CONTAIN_ATOL, axis=0)
    ms = [smap.iterations(k, restarts) for k in np.flatnonzero(held)]
    ms = [m for m in ms if m is not None]
    return max(ms) if ms else None


def _worst(speed: np.ndarray, radius: np.ndarray) -> int:
    """The piece of the largest speed / radius (a moving piece with radius 0: infinite);
    pieces whose rounded ratios tie are ordered by their exact ratios (rounding is
    monotone, so only ties can hide the larger one)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(speed > 0.0, speed / radius, 0.0)
    top = np.flatnonzero(ratio == ratio.max())
    if top.size > 1 and np.isfinite(ratio.max()) and ratio.max() > 0.0:
        return int(max(top, key=lambda i: Fraction(float(speed[i])) / Fraction(float(radius[i]))))
    return int(top[0])


def map_speed_along(smap: SpeedMap, restarts: bool, reference: Reference, t_end: float,
                    planned: dict[str, Any] | None = None) -> MapSpeedAlong:
    """The pieces of ``reference`` over [0, t_end] against ``smap`` (module docstring).

    Args:
        smap: the certificate's speed map.
        restarts: use the radii of restarts from the previous iterate (r*(K)).
        reference: the reference flown.
        t_end: the end of the run (s).
        planned: what the condition reads of plan.json's ``speed_map`` block (``f_i``,
            ``speed_margin``, and ``pieces`` with ``cell``, ``v_bound``,
            ``qdot_norm_max``, ``t_start``, ``t_end``), when the reference is the
            trajectory planned with this map; None: the sampled reference is compared.
    """
    ts = _sample_times(reference, float(t_end))
    qd, dqd, _ = reference.at(ts)
    m_required = _m_required(smap, restarts, qd)
    if planned is not None:
        factor = float(planned["f_i"]) * (1.0 - float(planned["speed_margin"]))
        pieces = planned["pieces"]
        cells = [int(p["cell"]) for p in pieces]
        own = np.array([smap.radius(c, restarts) if 0 <= c < len(smap.cells) else 0.0
                        for c in cells])
        asked = np.array([float(p["v_bound"]) / factor if factor > 0.0 else 0.0
                          for p in pieces])
        radius = np.minimum(asked, own)
        speed = np.array([float(p["qdot_norm_max"]) for p in pieces])
        k = _worst(speed, radius)
        piece = pieces[k]
        where = (f"stretch {k + 1} of plan.json (t = {float(piece['t_start']):.6g} to "
                 f"{float(piece['t_end']):.6g} s)")
        cell: int | None = cells[k] if own[k] > 0.0 else None
        source = MAP_SPEED_PLANNED
    else:
        speed = np.linalg.norm(dqd, axis=1)
        radius = smap.local_bounds(qd, restarts)
        k = _worst(speed, radius)
        where = f"t = {float(ts[k]):.6g} s"
        cell = smap.bounding_cell(qd[k], restarts)
        source = MAP_SPEED_SAMPLED
    return MapSpeedAlong(peak=float(np.max(speed)), speed=float(speed[k]),
                         radius=float(radius[k]), cell=cell, where=where,
                         m_required=m_required, restarts=restarts, source=source)
