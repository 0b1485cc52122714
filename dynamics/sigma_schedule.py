"""The real-time sigma(q) of a closed chain inside the sampled loop (section 5.8 of seed 000).

The controller gets q' the way the real-time hardware of section 5.8 of the
Gunawardana thesis does: every initiation period T_i (a multiple of T_s) the
last solution becomes the start point q'_* of the fixed-matrix iteration
eq. 5.3, and m steps of it are run on the measured q
(:mod:`robocert.dynamics.realtime`). :class:`SigmaSchedule` says when and how
often; :func:`realtime_sigma_sample` is the symbolic part of one sample. The
passive part of the start point and of the result is compared with the exact
sigma(q_measured) (Newton from the plant's own q'): the errors before and
after the m steps of Figs. 5.5-5.7 c-f.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from robocert.errors import SimulationError

__all__ = ["SigmaSchedule", "RealtimeSigmaSample", "check_schedule", "initiation_flags",
           "realtime_sigma_sample"]

#: iterations of eq. 5.3 when no schedule is given
DEFAULT_ITERATIONS = 8


@dataclass(frozen=True)
class SigmaSchedule:
    """Real-time sigma(q) by eq. 5.3 with ``m`` iterations, initiated every ``T_i`` seconds.

    An initiation takes the last solution as the new start point q'_* and
    evaluates psi_q'(q'_*)^{-1} there. With ``mode = "every_sample"`` (the
    reading of Theorem 5.2, whose proof keeps q inside B_r(q_*) for a whole
    initiation period) every sample runs m iterations from q'_* with that
    matrix on the current measured q; with ``mode = "hold"`` the m iterations
    run only at the initiation instants and their result is held until the
    next one. The two coincide when T_i = T_s.
    """

    T_i: float
    m: int = DEFAULT_ITERATIONS
    mode: str = "every_sample"

    def __post_init__(self) -> None:
        if self.mode not in ("every_sample", "hold"):
            raise SimulationError(f"sigma mode must be 'every_sample' or 'hold', got "
                                  f"{self.mode!r}")


def check_schedule(sigma: SigmaSchedule, ts: float) -> None:
    """Refuse a schedule whose T_i is not a whole multiple of T_s, or with m < 1.

    Raises:
        SimulationError: naming T_i and T_s, or m.
    """
    ratio = sigma.T_i / ts
    if sigma.T_i < ts * (1 - 1e-9) or abs(ratio - round(ratio)) > 1e-6:
        raise SimulationError(f"T_i = {sigma.T_i} s must be a whole multiple of the "
                              f"sampling period T_s = {ts} s")
    if sigma.m < 1:
        raise SimulationError(f"m must be >= 1, got {sigma.m}")


def initiation_flags(sigma: SigmaSchedule | None, ts: float, nsteps: int) -> np.ndarray:
    """1.0 at the samples where eq. 5.3 is initiated (every T_i / T_s samples), else 0.0."""
    ratio = int(round(sigma.T_i / ts)) if sigma is not None else 1
    return (np.arange(nsteps) % ratio == 0).astype(float)


@dataclass
class RealtimeSigmaSample:
    """The real-time sigma of one sample (CasADi SX expressions).

    Attributes:
        start_next: q'_* after the sample (the start point and matrix point).
        last_next: the solution after the sample (also what the controller uses).
        error_before, error_after: passive part of (start point - sigma(q_m)) and
            (result - sigma(q_m)); nan between initiations in ``hold`` mode.
        residual: ||phi|| of ``last_next``.
    """

    start_next: Any
    last_next: Any
    error_before: Any
    error_after: Any
    residual: Any


def realtime_sigma_sample(robot: Any, sigma: SigmaSchedule | None, q_m: Any, qf_plant: Any,
                          start: Any, last: Any, initiate: Any) -> RealtimeSigmaSample:
    """One sample of the real-time sigma of ``robot`` (a closed chain).

    Args:
        robot: the closed-chain model.
        sigma: the schedule (None: m = 8, every sample).
        q_m: the measured actuated positions.
        qf_plant: the plant's own q' (start of the exact Newton reference).
        start, last: q'_* and the last solution before the sample.
        initiate: > 0.5 at an initiation instant.
    """
    from robocert.dynamics.realtime import sigma_iteration_function, sigma_newton_function

    n, npas = robot.n, robot.n_full - robot.n
    m_iter = sigma.m if sigma is not None else DEFAULT_ITERATIONS
    hold = sigma is not None and sigma.mode == "hold"
    exact, _ = sigma_newton_function(robot, 3, "sigma_exact")(q_m, qf_plant)
    iterate = sigma_iteration_function(robot, m_iter)
    init = initiate > 0.5
    nan = ca.SX(np.full(npas, np.nan))
    if hold:
        it_qf, _ = iterate(q_m, last)
        start_next = ca.if_else(init, last, start)
        last_next = ca.if_else(init, it_qf, last)
        err_b = ca.if_else(init, (last - exact)[n:], nan)
        err_a = ca.if_else(init, (it_qf - exact)[n:], nan)
    else:
        start_next = ca.if_else(init, last, start)
        last_next, _ = iterate(q_m, start_next)
        err_b = (start_next - exact)[n:]
        err_a = (last_next - exact)[n:]
    resid = ca.norm_2(robot.sym.phi(last_next))
    return RealtimeSigmaSample(start_next, last_next, err_b, err_a, resid)
