"""The result of a certified speed map: :class:`SpeedCell` and :class:`SpeedMap`.

The mathematics and the computation are in :mod:`robocert.certifier.speed_map`; this
module holds the data and the rule that reads it (:meth:`SpeedMap.local_bound`, the
crossing rule of Theorem 5.2K there). :meth:`SpeedMap.to_dict` is the ``speed_map``
block of certificate.json; :meth:`SpeedMap.from_dict` rebuilds the object from it.
Units: rad (m for prismatic coordinates), s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.certifier.domain_spec import Box, file_units
from robocert.certifier.json_fields import domain_fail as _fail
from robocert.certifier.json_fields import get as _get
from robocert.certifier.json_fields import number as _num
from robocert.certifier.json_fields import of_type as _typed
from robocert.io import to_jsonable

__all__ = ["SpeedCell", "SpeedMap", "box_distance", "TOUCH_RTOL", "TOUCH_ATOL"]

#: A cell counts as touched by a point when its distance is at most R (1 + TOUCH_RTOL)
#: plus TOUCH_ATOL (rad). Counting more cells only lowers the bound L(q) (a minimum over
#: them), so the slack is in the conservative direction, and it is needed: the distance
#: is computed with rounding and may come out above the exact one, which without slack
#: would drop a cell at exactly R(K) and give a larger L(q) than the rule.
TOUCH_RTOL = 1e-9
TOUCH_ATOL = 1e-12
#: Radius keys of a ``restart`` block that JSON writes as null when infinite.
_RESTART_INF = ("r_prime", "r", "qdot_max", "Ti_max", "f_i_min")


def box_distance(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Euclidean distance from the point ``x`` to the box [lower, upper] (0 inside)."""
    x = np.asarray(x, dtype=float)
    return float(np.linalg.norm(x - np.clip(x, lower, upper)))


# ------------------------------------------------------------------------ from JSON
def _vec(d: Any, key: str, where: str) -> np.ndarray:
    v = _get(d, key, where)
    if not isinstance(v, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        raise _fail(f"{where}.{key}", "expected a list of numbers")
    return np.asarray(v, dtype=float)


def _restart(d: dict[str, Any]) -> dict[str, Any]:
    out = {k: (math.inf if v is None and k in _RESTART_INF else v) for k, v in d.items()}
    if out.get("m_bound", 0.0) is None:
        out["m_bound"] = -math.inf
    return out


# ------------------------------------------------------------------------------ data
@dataclass(frozen=True, eq=False)
class SpeedCell:
    """One cell K of the map: a box of the actuated coordinates with its constants.

    Attributes:
        lower, upper: the box K of the actuated coordinates q (rad / m), shape (n,).
        c1: proven bound of ||psi_q'^{-1}|| on the manifold in K x P_K (``passive``),
            which is the manifold in K x P (P: the passive range of D'), None when not
            proven.
        c1_attained: the largest ||psi_q'^{-1}|| reached there (a lower bound).
        c2: proven ||B|| with the b_ij over ``c2_box``, None when not proven.
        c2_attained: ||B|| of the b_ij reached.
        c2_box: K x P_K grown by ``growth`` in every coordinate (rad / m), or a box
            containing it (``inherited``).
        growth: r'_0(K) + e, with r'_0(K) >= r'(K) (rad / m).
        r_prime, r: r'(K), r(K) of eqs. 5.16 and 5.19 with c1(K), c2(K); r = 0 when the
            cell is not proven (R(K) is then the global radius).
        m: iterations of eq. 5.24 with c1(K), r(K) (None when not proven).
        restart: :func:`robocert.certifier.realtime_radii.restart_radii` with c1(K), c2(K)
            (``valid`` false when not proven or the argument fails).
        proven: c1(K) and c2(K) both proven.
        status: how the proofs ended.
        passive: P_K, a box of the passive coordinates inside P proven to hold the
            passive part of every manifold point over K (None: P itself).
        inherited: the constants are those of a larger cell holding K (an adaptive map's
            half not yet certified at its size); ``c2_box`` is then that cell's, which
            contains K x P_K grown by ``growth``, and ``c1_attained`` is K's own.
    """

    lower: np.ndarray
    upper: np.ndarray
    c1: float | None
    c1_attained: float
    c2: float | None
    c2_attained: float
    c2_box: Box
    growth: float
    r_prime: float
    r: float
    m: int | None
    restart: dict[str, Any]
    proven: bool
    status: str
    passive: Box | None = None
    inherited: bool = False

    def radius(self, restarts: bool = False) -> float:
        """r(K), or r*(K) with ``restarts`` (0 when not proven or the restart argument
        fails): the most the actuated state may move in one initiation period."""
        if not self.proven:
            return 0.0
        if restarts:
            return float(self.restart["r"]) if self.restart.get("valid") else 0.0
        return self.r

    def iterations(self, restarts: bool = False) -> int | None:
        """m(K), or m*(K) with ``restarts`` (None when :meth:`radius` is 0)."""
        if self.radius(restarts) <= 0.0:
            return None
        return int(self.restart["m"]) if restarts else self.m

    def to_dict(self, revolute: np.ndarray | None = None) -> dict[str, Any]:
        """JSON-ready dict (non-finite numbers as None); file units when ``revolute``."""
        out: dict[str, Any] = {"lower": self.lower, "upper": self.upper}
        if revolute is not None:
            out["lower_file_units"] = file_units(self.lower, revolute)
            out["upper_file_units"] = file_units(self.upper, revolute)
        out.update({"c1": self.c1, "c1_attained": self.c1_attained, "c2": self.c2,
                    "c2_attained": self.c2_attained,
                    "c2_box": {"lower": self.c2_box.lower, "upper": self.c2_box.upper},
                    "growth": self.growth, "r_prime": self.r_prime, "r": self.r, "m": self.m,
                    "restart": self.restart, "proven": self.proven, "status": self.status})
        if self.passive is not None:
            out["passive"] = {"lower": self.passive.lower, "upper": self.passive.upper}
        if self.inherited:
            out["inherited"] = True
        return to_jsonable(out)

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "speed_map.cells[0]") -> SpeedCell:
        """Rebuild from :meth:`to_dict`.

        Raises:
            CertificateError: a key is missing or has the wrong type (naming the field).
        """
        box = _typed(d, "c2_box", dict, where)
        m = _get(d, "m", where)
        if m is not None and (isinstance(m, bool) or not isinstance(m, int)):
            raise _fail(f"{where}.m", f"expected an integer or null, got {type(m).__name__}")
        proven = _typed(d, "proven", bool, where)
        c1, c2 = _num(d, "c1", where, null=None), _num(d, "c2", where, null=None)
        passive = None
        if "passive" in d:
            pb = _typed(d, "passive", dict, where)
            passive = Box(_vec(pb, "lower", f"{where}.passive"),
                          _vec(pb, "upper", f"{where}.passive"))
        return cls(lower=_vec(d, "lower", where), upper=_vec(d, "upper", where), c1=c1,
                   c1_attained=_num(d, "c1_attained", where), c2=c2,
                   c2_attained=_num(d, "c2_attained", where),
                   c2_box=Box(_vec(box, "lower", f"{where}.c2_box"),
                              _vec(box, "upper", f"{where}.c2_box")),
                   growth=_num(d, "growth", where), r_prime=_num(d, "r_prime", where),
                   r=_num(d, "r", where), m=m,
                   restart=_restart(_typed(d, "restart", dict, where)), proven=proven,
                   status=_typed(d, "status", str, where), passive=passive,
                   inherited=_typed(d, "inherited", bool, where) if "inherited" in d
                   else False)


@dataclass(frozen=True, eq=False)
class SpeedMap:
    """A certified speed map of D': cells of the actuated box with r(K), beside the
    global certificate's r (Theorem 5.2K of :mod:`robocert.certifier.speed_map`).

    Attributes:
        robot: robot name.
        cells_spec: the grid asked for (cells per actuated coordinate) or ``"adaptive"``.
        domain: the box D' on q' (rad / m).
        n: number of actuated coordinates (the first n of q').
        zeta1, e: the constants of the certificate.
        Ti: the certificate's initiation period (s); speeds are radii / Ti.
        global_r, global_m: r and m of the global certificate (exact starts).
        global_restart: its ``restart`` block.
        global_c1, global_c2: its c1 and c2.
        global_proven: the global certificate is proven.
        cells: the cells, a partition of the actuated box of D'.
        rel_gap: relative gap at which each cell's proof of c1 stopped.
        revolute: which coordinates of q' are angles (file units degrees), or None.
        time_s: wall time of the map (s).
        notes: remarks on cells not proven.
        refinement: for an adaptive map, how it was refined (JSON-ready: the refiner's
            ``rule``, the ``start`` grid, the ``budget`` and number of cell ``proofs``,
            the ``rounds`` with what the refiner measured, and why it ``stopped``);
            None for a grid. A record, not a proof: every cell is proven on its own.

    Two maps are equal when their :meth:`to_dict` are.
    """

    robot: str
    cells_spec: tuple[int, ...] | str
    domain: Box
    n: int
    zeta1: float
    e: float
    Ti: float
    global_r: float
    global_m: int
    global_restart: dict[str, Any]
    global_c1: float
    global_c2: float
    global_proven: bool
    cells: tuple[SpeedCell, ...]
    rel_gap: float
    revolute: np.ndarray | None = None
    time_s: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)
    refinement: dict[str, Any] | None = None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SpeedMap):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    @property
    def proven(self) -> bool:
        """Every cell and the global certificate proven."""
        return bool(self.global_proven and all(c.proven for c in self.cells))

    @property
    def realtime_restarts(self) -> bool:
        """Whether a real-time loop reading this certificate starts every initiation from
        the previous iterate (the global ``restart`` block is valid, as
        :func:`robocert.certifier.realtime_radii.realtime_constants` decides)."""
        return bool(self.global_restart.get("valid"))

    def global_radius(self, restarts: bool = False) -> float:
        """The global certificate's r (r* with ``restarts``), 0 when it is not proven or
        the restart argument fails."""
        if not self.global_proven:
            return 0.0
        if restarts:
            rs = self.global_restart
            return float(rs["r"]) if rs.get("valid") else 0.0
        return self.global_r

    def radius(self, k: int, restarts: bool = False) -> float:
        """R(K_k): the larger of the cell's own r(K) and the global r (both valid for a
        start in K_k; Lemma 5.2K (c) of :mod:`robocert.certifier.speed_map`)."""
        return max(self.cells[k].radius(restarts), self.global_radius(restarts))

    def iterations(self, k: int, restarts: bool = False) -> int | None:
        """The m that goes with :meth:`radius` (the cell's or the global one)."""
        cell = self.cells[k]
        if cell.radius(restarts) >= self.global_radius(restarts) and cell.radius(restarts) > 0:
            return cell.iterations(restarts)
        if self.global_radius(restarts) <= 0.0:
            return None
        return int(self.global_restart["m"]) if restarts else self.global_m

    def m_max(self, restarts: bool = False) -> int | None:
        """The largest m over the cells: a fixed iteration count valid in every cell."""
        ms = [self.iterations(k, restarts) for k in range(len(self.cells))]
        ms = [m for m in ms if m is not None]
        return max(ms) if ms else None

    def _actuated(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float).ravel()
        if x.size not in (self.n, self.domain.lower.size):
            raise ValueError(f"expected q ({self.n}) or q' ({self.domain.lower.size} entries), "
                             f"got {x.size}")
        return x[:self.n]

    def bounding_cell(self, x: Any, restarts: bool = False) -> int | None:
        """The cell whose radius fixes :meth:`local_bound` at ``x`` (None outside D')."""
        q = self._actuated(x)
        lo, hi = self.domain.lower[:self.n], self.domain.upper[:self.n]
        if np.any(q < lo) or np.any(q > hi):         # outside D' (exact): no speed
            return None
        best, best_r = None, math.inf
        for k, cell in enumerate(self.cells):
            rk = self.radius(k, restarts)
            if box_distance(q, cell.lower, cell.upper) <= rk * (1 + TOUCH_RTOL) + TOUCH_ATOL:
                if best is None or rk < best_r:
                    best, best_r = k, rk
        return best

    def local_bound(self, x: Any, restarts: bool = False) -> float:
        """L(q) = min { R(K) : dist(q, K) <= R(K) } (rad), the crossing rule of Theorem
        5.2K: ||qdot(t)|| <= L(q(t)) / T_i at every instant keeps every initiation within
        the radius of the cell it starts in. ``x`` is q (n,) or q' (n',); 0 outside D'.
        With ``restarts``, the radii r*(K) of starts from the previous iterate."""
        k = self.bounding_cell(x, restarts)
        return 0.0 if k is None else self.radius(k, restarts)

    def local_bounds(self, points: Any, restarts: bool = False) -> np.ndarray:
        """:meth:`local_bound` at every row of ``points`` (N x n or N x n'), vectorised."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.shape[1] not in (self.n, self.domain.lower.size):
            raise ValueError(f"expected rows of q ({self.n}) or q' "
                             f"({self.domain.lower.size} entries), got {pts.shape[1]}")
        q = pts[:, :self.n]
        lo = np.array([c.lower for c in self.cells])
        hi = np.array([c.upper for c in self.cells])
        radius = np.array([self.radius(k, restarts) for k in range(len(self.cells))])
        gap = q[:, None, :] - np.clip(q[:, None, :], lo[None], hi[None])
        dist = np.linalg.norm(gap, axis=2)
        touch = dist <= radius[None] * (1 + TOUCH_RTOL) + TOUCH_ATOL
        out = np.min(np.where(touch, radius[None], np.inf), axis=1)
        dlo, dhi = self.domain.lower[:self.n], self.domain.upper[:self.n]
        inside = np.all((q >= dlo) & (q <= dhi), axis=1)
        return np.where(inside, out, 0.0)

    def to_dict(self) -> dict[str, Any]:
        """The ``speed_map`` block of certificate.json (JSON-ready; ``refinement`` only
        for an adaptive map)."""
        rev = None if self.revolute is None else self.revolute[:self.n]
        extra = {} if self.refinement is None else {"refinement": self.refinement}
        return to_jsonable({
            "robot": self.robot,
            "cells_spec": list(self.cells_spec) if isinstance(self.cells_spec, tuple)
            else self.cells_spec,
            "rule": "||qdot(t)|| <= L(q(t)) / Ti with L(q) = min R(K) over the cells K with "
                    "dist(q, K) <= R(K), R(K) = max(r(K), r of the global certificate)",
            "n": self.n, "domain": self.domain.to_dict(self.revolute),
            "zeta1": self.zeta1, "e": self.e, "Ti": self.Ti, "rel_gap": self.rel_gap,
            "proven": self.proven,
            "global": {"r": self.global_r, "m": self.global_m, "restart": self.global_restart,
                       "c1": self.global_c1, "c2": self.global_c2,
                       "proven": self.global_proven},
            "cells": [c.to_dict(rev) for c in self.cells],
            "time_s": self.time_s, "notes": list(self.notes), **extra,
        })

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "speed_map") -> SpeedMap:
        """Rebuild from :meth:`to_dict` (``proven`` and ``rule`` are derived and ignored).

        Raises:
            CertificateError: a key is missing or has the wrong type (naming the field).
        """
        spec = _get(d, "cells_spec", where)
        if isinstance(spec, list) and all(isinstance(v, int) and not isinstance(v, bool)
                                          for v in spec):
            cells_spec: tuple[int, ...] | str = tuple(spec)
        elif spec == "adaptive":
            cells_spec = spec
        else:
            raise _fail(f"{where}.cells_spec", "expected a list of integers or 'adaptive'")
        dom = _typed(d, "domain", dict, where)
        lower, upper = _vec(dom, "lower", f"{where}.domain"), _vec(dom, "upper", f"{where}.domain")
        revolute = None
        if "lower_file_units" in dom:
            revolute = ~((_vec(dom, "lower_file_units", f"{where}.domain") == lower)
                         & (_vec(dom, "upper_file_units", f"{where}.domain") == upper))
        glob = _typed(d, "global", dict, where)
        gw = f"{where}.global"
        cells = _typed(d, "cells", list, where)
        notes = _typed(d, "notes", list, where)
        if not all(isinstance(s, str) for s in notes):
            raise _fail(f"{where}.notes", "expected a list of strings")
        return cls(
            robot=_typed(d, "robot", str, where), cells_spec=cells_spec,
            domain=Box(lower, upper), n=_typed(d, "n", int, where),
            zeta1=_num(d, "zeta1", where), e=_num(d, "e", where), Ti=_num(d, "Ti", where),
            global_r=_num(glob, "r", gw), global_m=_typed(glob, "m", int, gw),
            global_restart=_restart(_typed(glob, "restart", dict, gw)),
            global_c1=_num(glob, "c1", gw), global_c2=_num(glob, "c2", gw),
            global_proven=_typed(glob, "proven", bool, gw),
            cells=tuple(SpeedCell.from_dict(c, f"{where}.cells[{i}]")
                        for i, c in enumerate(cells)),
            rel_gap=_num(d, "rel_gap", where), revolute=revolute,
            time_s=_num(d, "time_s", where), notes=tuple(notes),
            refinement=_typed(d, "refinement", dict, where) if "refinement" in d else None)
