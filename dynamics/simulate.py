"""Closed-loop simulation of robots under a digital (or analog) controller.

The plant (:mod:`robocert.dynamics.plant_ode`) is integrated with a CasADi
integrator (``"cvodes"``, adaptive BDF, by default; ``"rk"`` is CasADi's
fixed-step Runge-Kutta with ``substeps`` steps per sampling period). The
controller runs at the sampling frequency f_s = 1 / T_s
(:mod:`robocert.dynamics.sampled_loop`: sensor model, zero-order hold,
forward-Euler update of the controller state); with ``f_s=None`` it is analog,
part of the ODE and integrated with the plant
(:mod:`robocert.dynamics.analog_loop`). Closed chains get q' from the
real-time sigma of eq. 5.3 (:mod:`robocert.dynamics.sigma_schedule`). The
desired motions are in :mod:`robocert.dynamics.references`, what a controller
sees in :mod:`robocert.dynamics.signals`, the recorded run in
:mod:`robocert.dynamics.simulation_result`; all of them are importable from
here.

Before it starts, a run is sized (:mod:`robocert.budget`): t_end f_s controller
samples, or t_end / record_dt outputs of an analog controller, each holding
about 8 (12 n_x + 4) bytes (n_x: entries of the plant's and the controller's
state); more than ``max_steps`` (default :data:`robocert.budget.SIMULATE_MAX_STEPS`
x ``ROBOCERT_BUDGET_SCALE``) is refused. A run that stops early records
``t_end`` = the last time whose state was kept and ``diverged_at`` = the time
it was found to fail: the time of the first rejected state (non-finite, beyond
the divergence limit, off the manifold), or the time the integrator reached
before giving up; always t_end <= diverged_at <= t_end + one step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.budget import number_text, simulation_estimate, simulation_limit
from robocert.dynamics.analog_loop import simulate_analog
from robocert.dynamics.plant_ode import PlantModel, plant_model
from robocert.dynamics.references import (
    Reference,
    SampledReference,
    SetPoint,
    SetPointSchedule,
    Sinusoid,
)
from robocert.dynamics.sampled_loop import simulate_sampled
from robocert.dynamics.sigma_schedule import DEFAULT_ITERATIONS, SigmaSchedule, check_schedule
from robocert.dynamics.signals import ControlLaw, Measurement, Signals
from robocert.dynamics.simulation_result import SimulationResult
from robocert.errors import SimulationError

__all__ = [
    "Signals",
    "ControlLaw",
    "Measurement",
    "SigmaSchedule",
    "Reference",
    "SetPoint",
    "SetPointSchedule",
    "Sinusoid",
    "SampledReference",
    "PlantModel",
    "plant_model",
    "SimulationResult",
    "simulate",
]


def _check_vec(name: str, val: Any, n: int) -> np.ndarray:
    """``val`` as n finite numbers (one number is repeated n times)."""
    arr = np.atleast_1d(np.asarray(val, dtype=float))
    if arr.size == 1 and n > 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise SimulationError(f"{name} must be {n} finite numbers, got {arr.tolist()}")
    return arr


def _check_size(t_end: float, f_s: float | None, record_dt: float, n_states: int,
                integrator: str, substeps: int, max_steps: float | None) -> None:
    """Refuse a run of more steps than ``max_steps`` (see the module docstring)."""
    est = simulation_estimate(t_end, f_s, record_dt, n_states, integrator, substeps)
    limit = simulation_limit(max_steps)
    if est.steps > limit:
        raise SimulationError(f"{est.text()}; the limit is {number_text(limit)} {est.what} "
                              "(raise it with max_steps, [simulate] max_steps in a task file, "
                              "or the environment variable ROBOCERT_BUDGET_SCALE)")


def simulate(robot: Any, controller: ControlLaw, reference: Reference, t_end: float,
             q0: Any, dq0: Any = None, f_s: float | None = 1000.0,
             sigma: SigmaSchedule | None = None, measurement: Measurement | None = None,
             integrator: str = "cvodes", substeps: int = 4, tol: float = 1e-10,
             viscous: Any = None, coulomb: Any = None, coulomb_smoothing: float = 1e-2,
             torque_limit: Any = None, divergence_limit: float = 1e3,
             record_dt: float = 1e-2, chunk: int = 250,
             meta: dict[str, Any] | None = None,
             max_steps: float | None = None) -> SimulationResult:
    """Simulate ``controller`` on ``robot`` following ``reference`` from (q0, dq0).

    Args:
        robot: serial robot, closed-chain robot or 1-dof plant.
        controller: a :class:`ControlLaw` (see :mod:`robocert.certifier.controllers`).
        reference: the desired motion.
        t_end: final time (s).
        q0, dq0: initial actuated positions (rad) and velocities (rad/s; default 0).
        f_s: sampling frequency (Hz) of the digital controller; None: analog
            controller integrated with the plant, outputs every ``record_dt``.
        sigma: real-time sigma schedule (closed chains; default T_i = T_s, m = 8).
        measurement: sensor model (default exact positions and velocities).
        integrator: ``"cvodes"`` (tolerance ``tol``) or ``"rk"`` (``substeps``
            RK4 steps per sampling period, or per ``record_dt`` when analog).
        viscous, coulomb, coulomb_smoothing: friction (see :func:`plant_model`).
        torque_limit: |u_i| is clipped to this (N m, or V for a motor), None for no limit.
        divergence_limit: stop when ||q_d - q||_inf exceeds it (rad).
        chunk: samples integrated per call of the accumulated step Function.
        meta: extra entries for :attr:`SimulationResult.meta`.
        max_steps: the most controller samples (or analog outputs) of the run
            (default :data:`robocert.budget.SIMULATE_MAX_STEPS` x
            ``ROBOCERT_BUDGET_SCALE``).

    The sample step Function is cached per (controller, robot, settings), so
    repeated runs of one setting skip building it.

    Raises:
        SimulationError: inconsistent settings, or a run of more than ``max_steps``
            steps (the run itself stopping early is reported in the result, not raised).
    """
    plant = plant_model(robot, viscous, coulomb, coulomb_smoothing)
    n = plant.n
    if reference.n != n:
        raise SimulationError(f"the reference has {reference.n} joints, the robot {n}")
    if not t_end > 0.0:
        raise SimulationError(f"t_end must be > 0 s, got {t_end}")
    q0 = _check_vec("q0", q0, n)
    dq0 = np.zeros(n) if dq0 is None else _check_vec("dq0", dq0, n)
    measurement = measurement or Measurement()
    lim = None if torque_limit is None else _check_vec("torque_limit", torque_limit, n)
    if lim is not None and np.any(lim <= 0.0):
        raise SimulationError(f"torque_limit must be > 0, got {lim.tolist()}")
    z0 = np.atleast_1d(np.asarray(controller.initial_state(), dtype=float))
    if z0.size != controller.n_state:
        raise SimulationError(f"{controller.name}: initial state has {z0.size} entries, "
                              f"expected {controller.n_state}")
    try:
        x0 = plant.initial_state(q0, dq0)
    except Exception as exc:  # SigmaError from the closed-chain model
        raise SimulationError(f"no initial configuration q'(0) = sigma(q0) for q0 = "
                              f"{q0.tolist()}: {exc}") from None
    if f_s is not None and not f_s > 0.0:
        raise SimulationError(f"f_s must be > 0 Hz, got {f_s}")
    if f_s is None and not record_dt > 0.0:
        raise SimulationError(f"record_dt must be > 0 s, got {record_dt}")
    _check_size(float(t_end), f_s, record_dt, plant.nx + controller.n_state, integrator,
                substeps, max_steps)
    info = {"controller": controller.name, "t_end": float(t_end),
            "f_s": None if f_s is None else float(f_s), "integrator": integrator,
            "encoder_cpr": measurement.encoder_cpr, "velocity": measurement.velocity,
            "viscous": plant.viscous[:n], "coulomb": plant.coulomb[:n],
            "torque_limit": lim, **(meta or {})}
    if f_s is None:
        if plant.closed:
            raise SimulationError("an analog (f_s = None) controller is not available for "
                                  "closed chains: q' comes from the real-time sigma")
        if measurement.encoder_cpr is not None or measurement.velocity != "exact":
            raise SimulationError("encoder quantisation and filtered velocity need a "
                                  "sampled controller (give f_s)")
        return simulate_analog(plant, controller, reference, float(t_end), x0, z0, lim,
                               integrator, substeps, tol, divergence_limit, record_dt,
                               chunk, info)
    ts = 1.0 / float(f_s)
    if plant.closed:
        sigma = sigma or SigmaSchedule(ts, DEFAULT_ITERATIONS)
        check_schedule(sigma, ts)
        info.update(T_i=sigma.T_i, m=sigma.m)
    return simulate_sampled(plant, controller, reference, float(t_end), ts, x0, z0, lim,
                            measurement, sigma, integrator, substeps, tol, divergence_limit,
                            chunk, info)
