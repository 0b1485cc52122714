"""The outcome of :func:`robocert.planner.plan`: the sampled trajectory and its summary.

:class:`PlanResult` holds the :class:`~robocert.planner.trajectory.Trajectory`
(and the per-leg :class:`~robocert.planner.guarantee.Plan` objects) next to the
numbers that plan.json records: the speed bound v_max on ||qdot|| (eq. 5.23 of
the Gunawardana thesis) and where it comes from, the proven bound of ||qdot||
over continuous time, the margin to D', the torques, and which of these are
proven. :meth:`PlanResult.to_dict` gives plan.json's content (radians, rad/s,
seconds, N m; arrays as numpy arrays, no bound as inf, which the JSON writer
turns into null); :meth:`PlanResult.from_dict` reads it back.

A plan made with a certified speed map (:mod:`robocert.planner.speed_limit`) has one
more key, ``speed_map`` (absent otherwise, so other plan.json files are unchanged):
the bound v_max(q) = L(q) f_i (1 - speed_margin) each stretch of the path was checked
against and the cell of the map it comes from (:func:`speed_map_summary`). Its
``v_max`` is then the smallest of these bounds (the bound planned for where it is
lowest; elsewhere the path may be faster, up to the bound of its stretch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.errors import CertificateError
from robocert.planner.guarantee import Plan
from robocert.planner.speed_limit import SpeedLimit
from robocert.planner.trajectory import Trajectory

__all__ = ["PlanResult", "PLAN_NOTES", "PLAN_UNITS", "SPEED_MAP_RULE", "speed_map_summary"]

#: What the ``speed_map`` block of plan.json states.
SPEED_MAP_RULE = ("||qdot(t)|| <= L(q(t)) f_i (1 - speed_margin) with L(q) = min R(K) over "
                  "the cells K of the certificate's speed map with dist(q, K) <= R(K); each "
                  "piece between dense samples is checked against min R(K) over the cells "
                  "within R(K) of its proven box of q")

PLAN_UNITS = "rad, rad/s, s, N m"

#: What the numbers of a plan summary mean (written with every summary).
PLAN_NOTES = (
    "qdot_norm_max is a proven bound over continuous time; qdot_norm_attained "
    "the largest sampled value; torque_max is sampled; torque_upper bounds "
    "|tau| between the samples: proven (an interval bound of d^2 tau / ds^2) "
    "when torque_upper_proven is true (a finite torque limit, for closed "
    "chains a proven c1, and an enclosure that resolves every piece), else the "
    "samples plus a curvature estimate",
    "domain_margin_min is a proven bound when domain_margin_proven is true "
    "(serial robots; closed chains whose certificate proves c1, which bounds "
    "the passive joints' speed along the path); otherwise the curvature of "
    "sigma(q(s)) between dense samples is estimated from its exact values at "
    "the samples",
    "v_max_proven: v_max comes from a certificate whose r is a proven bound "
    "(null: v_max was given in [plan] or there is no certificate)",
    "t_plain_toppra: minimum time of the same legs by toppra alone under the same "
    "joint limits, without the bound on ||qdot|| or the checks between grid points "
    "(not certified; null for fixed-duration plans or when toppra finds none)",
)

#: Summary fields holding one value per actuated joint.
_ARRAYS = ("torque_max", "torque_upper", "torque_limit", "acceleration_max")
#: Summary fields that are a number, inf standing for "no bound" (null in JSON).
_NUMBERS = ("duration", "t_min", "v_max", "speed_margin", "qdot_norm_max",
            "qdot_norm_attained", "domain_margin_min")
#: Summary fields that are a number or null.
_OPTIONAL_NUMBERS = ("r", "r_restart", "f_i", "det_psi_min", "t_plain_toppra")
_BOOLS = ("domain_margin_proven", "torque_upper_proven", "verified")
_OPTIONAL_BOOLS = ("v_max_proven", "r_proven")
_STRINGS = ("robot", "path", "mode", "v_max_from", "units")
_OPTIONAL_STRINGS = ("task", "profile")
_INTS = ("legs", "n_dense_samples")


@dataclass(eq=False)
class PlanResult:
    """A planned, verified and sampled trajectory with its plan.json summary.

    Attributes:
        source: the ``source`` block of the task it was planned for
            (:mod:`robocert.provenance`), or None outside a task.
        task: the task file, or None.
        robot: the robot's name.
        path: the kind of path (``"circle"``, ``"segments"`` or ``"joint"``).
        legs: number of legs (paths planned one after the other, at rest between).
        mode: ``"min_time"`` or ``"duration"``; profile: ``"scaled"`` or
            ``"uniform"`` for ``"duration"``, else None.
        duration: total duration (s); t_min: total minimum time (s).
        v_max: the bound on ||qdot|| planned for (rad/s; inf when none), after the
            speed margin; with a speed map the smallest of the bounds the path was
            planned for (``speed_map`` has each stretch's); v_max_from: where it comes
            from (``"plan.v_max"``, ``"r * f_i"``, ``"r* * f_i"``, ``"speed map"``,
            ``"certificate qdot_max"``, ``"limits.v_norm"`` or ``"none"``);
            speed_margin: the fraction taken off.
        v_max_proven: v_max rests on a proven r that covers restarts from the
            previous iterate (None: v_max does not come from a certificate).
        r, r_restart: r and r* of the certificate (rad), or None.
        r_proven: the certificate's c1 and c2 are proven (None: no certificate).
        f_i: the initiation frequency (Hz) when v_max = r f_i, else None.
        qdot_norm_max: proven upper bound of ||qdot(t)|| over continuous time (rad/s).
        qdot_norm_attained: largest sampled ||qdot|| (rad/s).
        domain_margin_min: smallest distance of q'(t) to the faces of D' (rad / m;
            inf without a domain); domain_margin_proven: whether it is proven.
        torque_max: per-joint largest sampled |tau| (N m); torque_upper: per-joint
            bound of |tau| between the samples; torque_upper_proven: whether that
            bound is proven; torque_limit: per-joint limits (inf: none).
        acceleration_max: per-joint upper bound of |qddot| (rad/s^2).
        det_psi_min: smallest |det psi_q'| at the samples (closed chains), else None.
        replans: per leg, how often the limits were tightened.
        verified: every check passed; n_dense_samples: samples checked.
        units: the units of the numbers; notes: what they mean.
        plots: file names of the figures drawn for it (empty until drawn).
        speed_map: with a certified speed map, the bounds used along the path
            (:func:`speed_map_summary`; v_max is then its ``v_max_min``), else None.
        t_plain_toppra: the minimum time of the same legs by plain toppra under the
            same joint limits without the speed bound or the continuous-time checks
            (s; :func:`robocert.planner.planning.plain_toppra_time`), for min-time
            plans; None otherwise or when toppra finds none. Not a certified time.
        trajectory: the sampled trajectory (None when read back from a summary).
        plans: the per-leg plans (empty when read back from a summary).
    """

    source: dict[str, Any] | None
    task: str | None
    robot: str
    path: str
    legs: int
    mode: str
    profile: str | None
    duration: float
    t_min: float
    v_max: float
    v_max_from: str
    speed_margin: float
    v_max_proven: bool | None
    r: float | None
    r_restart: float | None
    r_proven: bool | None
    f_i: float | None
    qdot_norm_max: float
    qdot_norm_attained: float
    domain_margin_min: float
    domain_margin_proven: bool
    torque_max: np.ndarray
    torque_upper: np.ndarray
    torque_upper_proven: bool
    torque_limit: np.ndarray
    acceleration_max: np.ndarray
    det_psi_min: float | None
    replans: list[int]
    verified: bool
    n_dense_samples: int
    units: str = PLAN_UNITS
    notes: list[str] = field(default_factory=lambda: list(PLAN_NOTES))
    plots: list[str] = field(default_factory=list)
    speed_map: dict[str, Any] | None = None
    t_plain_toppra: float | None = None
    trajectory: Trajectory | None = field(default=None, repr=False, compare=False)
    plans: list[Plan] = field(default_factory=list, repr=False, compare=False)

    def __eq__(self, other: object) -> bool:
        """Equal summaries (arrays compared element by element; not the trajectory)."""
        if not isinstance(other, PlanResult):
            return NotImplemented
        mine, theirs = self.to_dict(), other.to_dict()
        return all(np.array_equal(mine[k], theirs[k]) if k in _ARRAYS else mine[k] == theirs[k]
                   for k in mine)

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """plan.json's content, in its order (numpy arrays; inf where there is no bound)."""
        keys = ("source", "task", "robot", "path", "legs", "mode", "profile", "duration", "t_min",
                "t_plain_toppra", "v_max", "v_max_from", "speed_margin", "v_max_proven", "r",
                "r_restart", "r_proven", "f_i", "qdot_norm_max", "qdot_norm_attained",
                "domain_margin_min", "domain_margin_proven", "torque_max", "torque_upper",
                "torque_upper_proven", "torque_limit", "acceleration_max", "det_psi_min", "replans",
                "verified", "n_dense_samples", "units", "notes", "plots")
        out = {key: getattr(self, key) for key in keys}
        if self.speed_map is not None:
            out["speed_map"] = self.speed_map
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], trajectory: Trajectory | None = None) -> PlanResult:
        """Rebuild a result from :meth:`to_dict` or from plan.json (null read as inf where
        a number has no bound).

        Raises:
            CertificateError: a field is missing or has the wrong type (named).
        """
        if not isinstance(d, dict):
            raise CertificateError(f"plan summary: expected a JSON object, got "
                                   f"{type(d).__name__}")
        vals: dict[str, Any] = {}
        for key in _NUMBERS:
            vals[key] = _number(d, key, optional=False)
        for key in _OPTIONAL_NUMBERS:
            vals[key] = _number(d, key, optional=True)
        for key in _BOOLS + _OPTIONAL_BOOLS:
            vals[key] = _typed(d, key, bool, optional=key in _OPTIONAL_BOOLS)
        for key in _STRINGS + _OPTIONAL_STRINGS:
            vals[key] = _typed(d, key, str, optional=key in _OPTIONAL_STRINGS)
        for key in _INTS:
            vals[key] = _typed(d, key, int, optional=False)
        for key in _ARRAYS:
            vals[key] = _array(d, key)
        source = _get(d, "source")
        if source is not None and not isinstance(source, dict):
            raise _wrong("source", "an object or null", source)
        vals["source"] = source
        vals["replans"] = [int(x) for x in _list(d, "replans", int)]
        vals["notes"] = list(_list(d, "notes", str))
        vals["plots"] = list(_list(d, "plots", str))
        if "speed_map" in d:
            vals["speed_map"] = _speed_map_block(d["speed_map"])
        return cls(**vals, trajectory=trajectory)

    def speed_limit_steps(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(t, v): the speed map's bound as a step function of time (rad/s; the bound
        v[k] holds from t[k] to t[k + 1]; v repeats its last value), or None without a
        map."""
        if self.speed_map is None:
            return None
        runs = self.speed_map["pieces"]
        t = [r["t_start"] for r in runs] + [runs[-1]["t_end"]]
        v = [r["v_bound"] for r in runs] + [runs[-1]["v_bound"]]
        return (np.array(t, dtype=float),
                np.array([math.inf if x is None else x for x in v], dtype=float))


def _runs(bound: np.ndarray, cell: np.ndarray, qdot: np.ndarray, t: np.ndarray,
          s: np.ndarray, leg: int, offset: float) -> list[dict[str, Any]]:
    """Consecutive pieces with the same cell merged: one record per stretch."""
    cut = np.flatnonzero(np.diff(cell) != 0) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(cell)]])
    return [{"leg": leg, "t_start": float(t[a] + offset), "t_end": float(t[b] + offset),
             "s_start": float(s[a]), "s_end": float(s[b]), "cell": int(cell[a]),
             "v_bound": float(np.min(bound[a:b])),
             "qdot_norm_max": float(np.max(qdot[a:b]))}
            for a, b in zip(starts, ends, strict=True)]


def speed_map_summary(plans: list[Plan], speed_limit: SpeedLimit) -> dict[str, Any]:
    """The ``speed_map`` block of plan.json for legs verified against ``speed_limit``.

    Keys: ``rule``; ``f_i`` (Hz), ``speed_margin``, ``restarts``; ``m``, the largest
    m over the map's cells (the iterations a real-time loop needs with the map);
    ``v_max_min`` and ``v_max_max``, the smallest and largest bound used (rad/s);
    ``n_pieces``, the pieces between dense samples checked; ``cells``, the cells of
    the map that gave a bound (``index`` into the certificate's ``speed_map.cells``,
    ``lower``, ``upper`` in rad, ``radius`` R(K) in rad); ``pieces``, the path in
    stretches of consecutive pieces with the same cell (``leg`` from 1, ``t_start``,
    ``t_end`` in s on the joined trajectory, ``s_start``, ``s_end``, ``cell``,
    ``v_bound`` the bound checked, ``qdot_norm_max`` the proven bound of ||qdot||
    there, both rad/s).

    Raises:
        ValueError: a plan was not verified against a speed map.
    """
    runs: list[dict[str, Any]] = []
    offset, count = 0.0, 0
    for k, p in enumerate(plans):
        ver = p.verification
        if ver.speed_bound is None or ver.speed_cell is None or ver.qdot_norm_piece is None:
            raise ValueError(f"leg {k + 1} was not verified against a speed map")
        runs += _runs(ver.speed_bound, ver.speed_cell, ver.qdot_norm_piece, p.dense.t,
                      p.dense.s, k + 1, offset)
        offset += p.duration
        count += len(ver.speed_bound)
    smap = speed_limit.speed_map
    used = sorted({r["cell"] for r in runs if r["cell"] >= 0})
    bounds = [r["v_bound"] for r in runs]
    return {"rule": SPEED_MAP_RULE, "f_i": speed_limit.f_i,
            "speed_margin": speed_limit.speed_margin, "restarts": speed_limit.restarts,
            "m": speed_limit.m, "v_max_min": min(bounds), "v_max_max": max(bounds),
            "n_pieces": count,
            "cells": [{"index": k, "lower": [float(x) for x in smap.cells[k].lower],
                       "upper": [float(x) for x in smap.cells[k].upper],
                       "radius": smap.radius(k, speed_limit.restarts)} for k in used],
            "pieces": runs}


#: Keys of the ``speed_map`` block and their kinds (number: null read as inf).
_MAP_KEYS = {"rule": str, "f_i": float, "speed_margin": float, "restarts": bool,
             "m": int, "v_max_min": float, "v_max_max": float, "n_pieces": int,
             "cells": list, "pieces": list}
_CELL_KEYS = {"index": int, "lower": list, "upper": list, "radius": float}
_RUN_KEYS = {"leg": int, "t_start": float, "t_end": float, "s_start": float,
             "s_end": float, "cell": int, "v_bound": float, "qdot_norm_max": float}


def _check_block(d: Any, keys: dict[str, type], where: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise _wrong(where, "an object", d)
    out = {}
    for key, kind in keys.items():
        name = f"{where}.{key}"
        if key not in d:
            raise CertificateError(f"plan summary: field '{name}' is missing")
        val = d[key]
        if kind is float:
            if val is not None and not _is_number(val):
                raise _wrong(name, "a number (null: no bound)", val)
            val = math.inf if val is None else float(val)
        elif kind is int:
            if key == "m" and val is None:
                out[key] = None
                continue
            if isinstance(val, bool) or not isinstance(val, int | np.integer):
                raise _wrong(name, "an int", val)
            val = int(val)
        elif kind is bool:
            if not isinstance(val, bool | np.bool_):
                raise _wrong(name, "a bool", val)
            val = bool(val)
        elif not isinstance(val, kind):
            raise _wrong(name, f"a {kind.__name__}", val)
        out[key] = val
    return out


def _speed_map_block(d: Any) -> dict[str, Any]:
    """The ``speed_map`` block of plan.json, checked (fields named in errors)."""
    out = _check_block(d, _MAP_KEYS, "speed_map")
    out["cells"] = [_check_block(c, _CELL_KEYS, f"speed_map.cells[{i}]")
                    for i, c in enumerate(out["cells"])]
    for i, c in enumerate(out["cells"]):
        for key in ("lower", "upper"):
            if not all(_is_number(x) for x in c[key]):
                raise _wrong(f"speed_map.cells[{i}].{key}", "a list of numbers", c[key])
            c[key] = [float(x) for x in c[key]]
    out["pieces"] = [_check_block(r, _RUN_KEYS, f"speed_map.pieces[{i}]")
                     for i, r in enumerate(out["pieces"])]
    if not out["pieces"]:
        raise _wrong("speed_map.pieces", "a non-empty list", out["pieces"])
    return out


def _get(d: dict[str, Any], key: str) -> Any:
    if key not in d:
        raise CertificateError(f"plan summary: field '{key}' is missing")
    return d[key]


def _wrong(key: str, expected: str, value: Any) -> CertificateError:
    return CertificateError(f"plan summary: field '{key}' must be {expected}, got "
                            f"{value!r}")


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _number(d: dict[str, Any], key: str, optional: bool) -> float | None:
    val = _get(d, key)
    if val is None:
        return None if optional else math.inf
    if not _is_number(val):
        raise _wrong(key, "a number" + (" or null" if optional else ""), val)
    return float(val)


def _typed(d: dict[str, Any], key: str, kind: type, optional: bool) -> Any:
    val = _get(d, key)
    if val is None and optional:
        return None
    ok = (isinstance(val, bool | np.bool_) if kind is bool
          else isinstance(val, int | np.integer) and not isinstance(val, bool) if kind is int
          else isinstance(val, kind))
    if not ok:
        raise _wrong(key, f"{'a' if kind is not int else 'an'} {kind.__name__}"
                     + (" or null" if optional else ""), val)
    return kind(val)


def _list(d: dict[str, Any], key: str, kind: type) -> list[Any]:
    val = _get(d, key)
    if not isinstance(val, list | tuple) or not all(
            isinstance(x, kind) and not isinstance(x, bool) for x in val):
        raise _wrong(key, f"a list of {kind.__name__}", val)
    return list(val)


def _array(d: dict[str, Any], key: str) -> np.ndarray:
    val = _get(d, key)
    if isinstance(val, np.ndarray):
        val = val.tolist()
    if not isinstance(val, list | tuple) or not all(x is None or _is_number(x) for x in val):
        raise _wrong(key, "a list of numbers (null: no bound)", val)
    return np.array([math.inf if x is None else float(x) for x in val])
