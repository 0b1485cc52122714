r"""Refining a certified speed map where a path needs it: :class:`PathRefinement`.

An adaptive speed map (:func:`robocert.certifier.speed_map.certify_speed_map` with
``cells = "adaptive"``) is refined in rounds, and a refiner names the cells to refine in
each round (certified at their size if they are not yet, else cut in two; it never sets
a constant: every constant is proven). This one decides from the legs of a path, timed
at f_i = 1 / T_i with the task's speed margin:

* **The time with the map**, T_map: every leg timed by toppra under the map's bound
  ||qdot|| <= L(q) f_i (1 - margin) (:class:`~robocert.planner.speed_limit.SpeedLimit`,
  the bound of each grid interval from its proven box of states) and the joint and torque
  limits, as :func:`robocert.planner.plan` times it before its verification
  (:func:`~robocert.planner.guarantee.solver_targets`).
* **What no refinement can beat**, T_lim. Let q be a point of the path and q' the point
  of the path on the manifold over it. Every cell K that holds q has c1(K) >=
  ||psi_q'(q')^{-1}|| (q' is in M_K) and c2(K) >= ||B(q')||, B(q') the matrix of the
  ||d[psi_q']_ij / dq'|| at q' (the box of c2 of K contains q', and ||.|| is monotone on
  non-negative matrices). r*(K) (and r(K) of eq. 5.19) decreases in c1 and c2, so
  R(K) = max(r*(K), r*) <= rho(q) = max(r*(||psi_q'(q')^{-1}||, ||B(q')||), r*), and the
  rule gives L(q) <= R(K) <= rho(q) for every map of such cells, however fine.
  T_lim is the time of the legs under ||qdot|| <= rho(q) f_i (1 - margin) at the grid
  points and the same limits. It is an estimate (attained values at the grid points,
  toppra's grid), not a proof, and it is at least the time under the limits alone,
  T_torque.
* **Stop** when T_map <= (1 + tol) T_lim: refinement cannot gain more than the fraction
  tol of the time.
* **Else refine the cells that limit the time.** On a grid interval where the timing runs
  at the map's bound v_i (x = sdot^2 within :data:`BIND_RTOL` of the interval's cap at
  one of its ends), the cell whose radius gives v_i
  (:meth:`~robocert.planner.speed_limit.SpeedLimit.box_bounds`: the smallest R(K) over
  the cells within R(K) of the interval's box, i.e. the cells the path touches grown as
  Theorem 5.2K requires) is charged dt_i (1 - (1 + tol) v_i / w_i), w_i the bound rho f_i
  (1 - margin) of the interval's ends (nothing when that is negative: the cell is within
  tol of the limit there). The charged cells are named in decreasing order of their
  charge, as many as hold the share :data:`REFINE_SHARE` of the total charge (at least
  one).

The refiner is deterministic (the same map, the same cells), so an adaptive map is
reproducible. Units: rad (m for prismatic coordinates), s, rad/s, Hz.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from robocert.certifier.realtime_radii import radii, restart_radii
from robocert.certifier.speed_map import RefineStep, entry_gradient_norms
from robocert.certifier.speed_map_result import SpeedMap
from robocert.errors import PlanningError
from robocert.planner.guarantee import solver_targets
from robocert.planner.paths import JointPath
from robocert.planner.plan_section import build_paths, plan_options, read_limits
from robocert.planner.speed_limit import SpeedLimit
from robocert.planner.timing import (
    Limits,
    interval_speed_caps,
    limits_from_robot,
    parameterize,
    path_data,
    path_grid,
)

__all__ = ["PathRefinement", "task_refinement", "limit_radii", "REFINE_TOL", "REFINE_SHARE",
           "BIND_RTOL"]

#: Stop when the time with the map is within this fraction of T_lim.
REFINE_TOL = 0.05
#: Share of the total charge the cells named in one round hold.
REFINE_SHARE = 0.6
#: An interval runs at the map's bound when x reaches (1 - BIND_RTOL) of its cap.
BIND_RTOL = 1e-3


def limit_radii(robot: Any, smap: SpeedMap, qf: np.ndarray, restarts: bool) -> np.ndarray:
    """rho(q) at the rows of ``qf`` (points of the manifold, (N, n')): the largest radius
    R(K) any cell holding their actuated part can have (module docstring; from values at
    the points, rad)."""
    grad = entry_gradient_norms(robot)
    glob = smap.global_radius(restarts)
    out = np.empty(len(qf))
    for k, x in enumerate(np.asarray(qf, dtype=float)):
        c1 = 1.0 / float(np.linalg.svd(np.asarray(robot.psi_jac(x), dtype=float),
                                       compute_uv=False)[-1])
        c2 = float(np.linalg.norm(np.asarray(grad(x), dtype=float), 2))
        if restarts:
            rs = restart_radii(c1, c2, smap.zeta1, smap.e, math.inf, None, smap.Ti)
            own = float(rs["r"]) if rs["valid"] else 0.0
        else:
            own = radii(c1, c2, smap.zeta1)[2]
        out[k] = max(own, glob)
    return out


class PathRefinement:
    """The refiner of an adaptive speed map for the legs of a path (module docstring).

    Args:
        robot: the closed-chain robot.
        legs: the joint path, or the legs in order.
        f_i: the initiation frequency 1 / T_i the path is planned for (Hz).
        speed_margin: the plan's speed margin, in [0, 1).
        limits: joint and torque limits (default: the robot file's); their ``v_norm``
            and ``speed_limit`` are not used (the map gives the speed bound).
        gridpoints: toppra grid points per leg.
        tol: the stopping tolerance (fraction of T_lim).
    """

    def __init__(self, robot: Any, legs: JointPath | list[JointPath], f_i: float,
                 speed_margin: float = 0.0, limits: Limits | None = None,
                 gridpoints: int = 1000, tol: float = REFINE_TOL) -> None:
        if not f_i > 0.0 or not 0.0 <= speed_margin < 1.0 or not tol >= 0.0:
            raise PlanningError(f"refinement needs f_i > 0, a speed margin in [0, 1) and "
                                f"tol >= 0, got {f_i}, {speed_margin}, {tol}",
                                constraint="f_i")
        self.robot = robot
        self.legs = [legs] if isinstance(legs, JointPath) else list(legs)
        self.f_i, self.speed_margin, self.tol = float(f_i), float(speed_margin), float(tol)
        base = limits if limits is not None else limits_from_robot(robot)
        self.limits = solver_targets(replace(base, v_norm=math.inf, speed_limit=None))
        self.data = [path_data(p, path_grid(p, gridpoints)) for p in self.legs]
        self._lim: tuple[float, float, list[np.ndarray]] | None = None
        self.rule = (f"refine the cells whose radius limits the minimum time of the path at "
                     f"f_i = {self.f_i:g} Hz (margin {self.speed_margin:g}) until it is "
                     f"within {self.tol:g} of T_lim (planner/speed_map_refine.py)")

    def _limit_times(self, smap: SpeedMap, restarts: bool
                     ) -> tuple[float, float, list[np.ndarray]]:
        """(T_lim, T_torque, w per leg): w the bound rho f_i (1 - margin) at the grid
        points (rad/s); computed once (it does not depend on the cells)."""
        if self._lim is None:
            factor = self.f_i * (1.0 - self.speed_margin)
            t_lim = t_torque = 0.0
            bounds = []
            for leg, d in zip(self.legs, self.data, strict=True):
                w = limit_radii(self.robot, smap, d.qf, restarts) * factor
                qs = np.linalg.norm(d.qs, axis=1)
                with np.errstate(divide="ignore"):
                    x_max = np.where(qs > 0.0, w ** 2 / qs ** 2, np.inf)
                t_lim += parameterize(self.robot, leg, d, self.limits, x_max=x_max).duration
                t_torque += parameterize(self.robot, leg, d, self.limits).duration
                bounds.append(w)
            self._lim = (t_lim, t_torque, bounds)
        return self._lim

    def __call__(self, smap: SpeedMap) -> RefineStep:
        """The cells of ``smap`` to refine next (none: stop), with T_map, T_lim and
        T_torque."""
        restarts = smap.realtime_restarts
        t_lim, t_torque, bounds = self._limit_times(smap, restarts)
        speed = SpeedLimit(smap, self.f_i, self.speed_margin, restarts)
        limits = replace(self.limits, speed_limit=speed)
        t_map, charge = 0.0, np.zeros(len(smap.cells))
        for leg, d, w in zip(self.legs, self.data, bounds, strict=True):
            try:
                timing = parameterize(self.robot, leg, d, limits)
            except PlanningError as exc:
                return RefineStep((), f"the path cannot be timed with the map: {exc}")
            t_map += timing.duration
            cap, v, cell = interval_speed_caps(d, speed)
            binds = ((timing.x[:-1] >= (1.0 - BIND_RTOL) * cap)
                     | (timing.x[1:] >= (1.0 - BIND_RTOL) * cap)) & (cell >= 0)
            w_int = np.minimum(w[:-1], w[1:])
            with np.errstate(divide="ignore", invalid="ignore"):
                lost = np.diff(timing.t) * (1.0 - (1.0 + self.tol) * v / w_int)
            lost = np.where(binds & np.isfinite(lost), np.maximum(lost, 0.0), 0.0)
            np.add.at(charge, cell[binds], lost[binds])
        numbers = {"t_map_s": t_map, "t_limit_s": t_lim, "t_torque_s": t_torque,
                   "estimates": "toppra timings on the grid before verification; t_limit_s "
                                "from attained values"}
        if t_map <= (1.0 + self.tol) * t_lim:
            return RefineStep((), f"the time with the map, {t_map:.4g} s, is within "
                                  f"{self.tol:g} of T_lim = {t_lim:.4g} s", numbers)
        total = float(charge.sum())
        if not total > 0.0:
            return RefineStep((), f"no cell limits the time ({t_map:.4g} s, T_lim = "
                                  f"{t_lim:.4g} s) by more than {self.tol:g}", numbers)
        order = sorted(np.flatnonzero(charge > 0.0), key=lambda k: (-charge[k], k))
        held = np.cumsum([charge[k] for k in order])
        count = int(np.searchsorted(held, REFINE_SHARE * total)) + 1
        picks = tuple(int(k) for k in order[:count])
        return RefineStep(picks, f"{len(picks)} cells hold {held[count - 1] / total:.0%} of "
                                 f"the time lost to the map ({t_map:.4g} s, T_lim = "
                                 f"{t_lim:.4g} s)", numbers)


def task_refinement(robot: Any, task: Any) -> PathRefinement | None:
    """The refiner for a task's [plan] path at its f_i and speed margin, or None when the
    task has no [plan] section, no f_i, or a free path (``path = "optimal"``).

    Raises:
        TaskFileError: a bad field of [plan] (as ``robocert plan`` would refuse it).
    """
    if not task.has("plan"):
        return None
    reader = task.reader("plan")
    if reader.string("path") == "optimal" or not reader.has("f_i"):
        return None
    options = plan_options(reader, has_certificate=True)
    return PathRefinement(robot, build_paths(robot, reader), options["f_i"],
                          options["speed_margin"], read_limits(robot, reader),
                          options["gridpoints"])
