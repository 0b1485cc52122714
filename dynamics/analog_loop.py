"""The analog closed loop: the controller is part of the ODE, integrated with the plant.

Only for analytic references (set points, schedules, sinusoids: the law needs
q_d(t) as an expression) and for plants without a real-time sigma (serial
robots and 1-dof plants). Outputs are recorded every ``record_dt``; the inputs
are evaluated at the recorded states afterwards.

The ODE is integrated over chunks of outputs; when the integrator fails inside a
chunk, the chunk is repeated output by output, so the run keeps every output
reached and stops at the time the integrator reached in the interval it could
not finish (from its message; the end of that interval when the message gives
none). The solver's output is kept off stderr and summed up in the stop
message (:class:`robocert.dynamics.plant_ode.SolverMessages`).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.plant_ode import (
    PlantModel,
    SolverMessages,
    loop_progress,
    plant_integrator,
)
from robocert.dynamics.references import Reference
from robocert.dynamics.signals import ControlLaw, clip_input, controller_signals
from robocert.dynamics.simulation_result import SimulationResult
from robocert.errors import SimulationError

__all__ = ["simulate_analog"]


def simulate_analog(plant: PlantModel, controller: ControlLaw, reference: Reference,
                     t_end: float, x0: np.ndarray, z0: np.ndarray, lim: np.ndarray | None,
                     integrator: str, substeps: int, tol: float, div_limit: float,
                     record_dt: float, chunk: int, info: dict[str, Any]) -> SimulationResult:
    """Integrate plant and controller together from x0, z0 for t_end seconds.

    Args:
        plant, controller, reference: the loop (an analytic reference).
        lim: input limit (None: none).
        integrator, substeps, tol: the integrator (``substeps`` RK steps per ``record_dt``).
        div_limit: stop when ||q_d - q||_inf exceeds it (rad).
        record_dt: output interval (s); chunk: outputs per integrator call.
        info: the result's ``meta``.

    Raises:
        SimulationError: a sampled reference, or record_dt <= 0.
    """
    n, nx, nz = plant.n, plant.nx, controller.n_state
    if reference.symbolic(ca.SX.sym("t")) is None:
        raise SimulationError("an analog controller needs an analytic reference (set point, "
                              "schedule or sinusoid), not a sampled trajectory")
    if not record_dt > 0.0:
        raise SimulationError(f"record_dt must be > 0 s, got {record_dt}")
    nout = int(math.ceil(t_end / record_dt - 1e-9))
    dt = t_end / nout
    tau = ca.SX.sym("tau")           # time inside the chunk
    t0 = ca.SX.sym("t0")
    xa = ca.SX.sym("xa", nx + nz)
    x, z = xa[:nx], xa[nx:]
    t = t0 + tau
    ref = reference.symbolic(t)
    sig = controller_signals(plant, t, plant.q(x), plant.dq(x), None, z, ref, None)
    u, dz = controller.law(sig)
    u = clip_input(ca.reshape(u, n, 1), lim)
    dz = ca.reshape(dz, nz, 1) if nz else ca.SX.zeros(0, 1)
    rhs = ca.vertcat(plant.ode(x, u), dz)
    u_fn = ca.Function("u_of_state", [xa, t0, tau], [u], {"cse": True})
    maps: dict[int, ca.Function] = {}

    def integrator_for(m: int) -> ca.Function:
        F = maps.get(m)
        if F is None:
            F = maps[m] = plant_integrator("analog", integrator, xa, t0, rhs, tau,
                                           list(dt * np.arange(1, m + 1)), tol, substeps)
        return F

    rows = [np.concatenate([x0, z0])]
    xcur = rows[0]
    k = 0
    stop: tuple[float, str] | None = None
    messages = SolverMessages()
    with loop_progress(nout, chunk) as bar:
        while k < nout:
            m = min(chunk, nout - k)
            try:
                with messages.capture():
                    out = np.asarray(integrator_for(m)(x0=xcur, p=k * dt)["xf"])
                failed_at = None
            except RuntimeError:
                out, failed_at = _one_by_one(integrator_for(1), xcur, k, m, dt, messages)
            got = out.shape[1]
            bad = ~np.all(np.isfinite(out), axis=0)
            if got:
                qd, _, _ = reference.at(dt * np.arange(k + 1, k + got + 1))
                bad |= np.max(np.abs(out[:n] - qd.T), axis=0) > div_limit
            if bad.any():
                good = int(np.flatnonzero(bad)[0])
                rows.extend(out[:, :good].T)
                stop = ((k + good + 1) * dt, "non-finite state" if not np.isfinite(
                    out[:, good]).all() else f"tracking error beyond divergence_limit = "
                                             f"{div_limit} rad")
                break
            rows.extend(out.T)
            if got < m:
                # the last kept output is at (k + got) dt; the integrator gave up after it
                rel = dt if failed_at is None else min(max(failed_at, 0.0), dt)
                stop = ((k + got) * dt + rel, messages.failure((k + got) * dt,
                                                               (k + got) * dt + rel))
                break
            xcur = out[:, -1]
            k += m
            bar.update(m)
    if stop is None:
        messages.report()
    xa_all = np.array(rows)
    tt = dt * np.arange(len(xa_all))
    rq, rdq, rddq = reference.at(tt)
    umap = u_fn.map(len(tt))
    uu = np.asarray(umap(xa_all.T, np.zeros((1, len(tt))), tt[None, :])).T.reshape(len(tt), n)
    xs = xa_all[:, :nx]
    return SimulationResult(
        t=tt, q=xs[:, :n], dq=xs[:, n:2 * n], q_full=xs[:, :n], q_d=rq, dq_d=rdq,
        ddq_d=rddq, z=xa_all[:, nx:], t_u=tt, u=uu, q_meas=xs[:, :n], dq_meas=xs[:, n:2 * n],
        qf_hat=np.zeros((len(tt), 0)), sigma_initiated=np.zeros(0, bool),
        sigma_error_before=np.zeros((len(tt), 0)), sigma_error_after=np.zeros((len(tt), 0)),
        sigma_residual=np.zeros(0), diverged=stop is not None,
        diverged_at=None if stop is None else stop[0],
        message="" if stop is None else stop[1], meta=info)


def _one_by_one(F1: ca.Function, x: np.ndarray, k: int, m: int, dt: float,
                messages: SolverMessages) -> tuple[np.ndarray, float | None]:
    """Outputs k + 1, ..., k + m one at a time from ``x`` (output k), up to the first the
    integrator ``F1`` (one output interval) fails; also the time it reached in that
    interval (s from its start), when its message gives one."""
    outs = []
    for j in range(m):
        try:
            with messages.capture():
                x = np.asarray(F1(x0=x, p=(k + j) * dt)["xf"]).ravel()
        except RuntimeError:
            return _columns(outs, x.size), messages.failure_time()
        outs.append(x)
    return _columns(outs, x.size), None


def _columns(outs: list[np.ndarray], size: int) -> np.ndarray:
    return np.array(outs).T if outs else np.zeros((size, 0))
