"""The sampled (digital) closed loop: zero-order hold, sensor model, real-time sigma.

The controller runs at the sampling frequency f_s = 1 / T_s: at t_k = k T_s
it reads the (optionally quantised) encoder positions, forms a velocity
(exact, or backward differences through a first-order low-pass filter),
computes the input u_k, which is then held constant on [t_k, t_k+1)
(zero-order hold). Controller states (adaptive parameter estimates) are
updated by forward Euler at T_s, as a digital implementation would. For
closed chains the controller's q' comes from the real-time sigma
(:mod:`robocert.dynamics.sigma_schedule`).

One sample is a CasADi Function ``(S, P) -> (S_next, record)`` (built once per
setting and cached); the run integrates it in accumulated chunks
(``mapaccum``) and stops at the first sample whose result cannot be kept.
When the integrator fails inside a chunk, the chunk is repeated sample by
sample; the stop is then at the time the integrator reached in the failing
sample (from its message; the end of that sample when the message gives none),
and the message keeps the solver's first line. The solver's output is kept
off stderr (:class:`robocert.dynamics.plant_ode.SolverMessages`), and a run
longer than a few chunks shows its progress on a terminal
(:class:`robocert.progress.Progress`).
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
from robocert.dynamics.sigma_schedule import (
    SigmaSchedule,
    initiation_flags,
    realtime_sigma_sample,
)
from robocert.dynamics.signals import ControlLaw, Measurement, clip_input, controller_signals
from robocert.dynamics.simulation_result import SimulationResult

__all__ = ["simulate_sampled"]


_STEP_CACHE: dict[tuple[Any, ...], tuple[Any, Any, ca.Function]] = {}
_STEP_CACHE_SIZE = 8


def _step_function(plant: PlantModel, controller: ControlLaw, ts: float,
                   lim: np.ndarray | None, meas: Measurement, sigma: SigmaSchedule | None,
                   integrator: str, substeps: int, tol: float) -> ca.Function:
    """``(S, P) -> (S_next, record)`` of one sample, built once per setting and cached."""
    key = (id(controller), id(plant.robot), tuple(plant.viscous), tuple(plant.coulomb),
           plant.smoothing, plant.stabilization, ts, None if lim is None else tuple(lim),
           meas, sigma, integrator, substeps, tol)
    hit = _STEP_CACHE.get(key)
    if hit is not None:
        return hit[2]
    n, nf, nx, nz = plant.n, plant.n_full, plant.nx, controller.n_state
    nqh = nf if plant.closed else 0
    ns = nx + 2 * n + nz + 2 * nqh
    # ---- the controller side of one sample, in SX
    S = ca.SX.sym("S", ns)
    t = ca.SX.sym("t")
    qd, dqd, ddqd = ca.SX.sym("qd", n), ca.SX.sym("dqd", n), ca.SX.sym("ddqd", n)
    qfd = ca.SX.sym("qfd", nqh)
    flag = ca.SX.sym("flag")
    P = ca.vertcat(t, qd, dqd, ddqd, qfd, flag)
    x = S[:nx]
    q_prev, v_prev = S[nx:nx + n], S[nx + n:nx + 2 * n]
    z = S[nx + 2 * n:nx + 2 * n + nz]
    q_true, dq_true = plant.q(x), plant.dq(x)
    if meas.encoder_cpr is None:
        q_m = q_true
    else:
        step = 2.0 * math.pi / meas.encoder_cpr
        q_m = step * ca.floor(q_true / step + 0.5)
    if meas.velocity == "exact":
        dq_m = dq_true
    else:
        a = math.exp(-2.0 * math.pi * meas.cutoff * ts)
        dq_m = a * v_prev + (1.0 - a) * (q_m - q_prev) / ts
    rec_extra: list[Any] = []
    if plant.closed:
        qs = S[nx + 2 * n + nz:nx + 2 * n + nz + nf]      # q'_*: start point and matrix
        qh = S[nx + 2 * n + nz + nf:]                     # last solution
        rt = realtime_sigma_sample(plant.robot, sigma, q_m, plant.qf(x), qs, qh, flag)
        qs_next, qh_next = rt.start_next, rt.last_next
        rec_extra = [qh_next, rt.error_before, rt.error_after, rt.residual]
        qf_ctrl = qh_next
        qfd_sig = qfd
    else:
        qs_next = qh_next = ca.SX.zeros(0, 1)
        qf_ctrl = q_m
        qfd_sig = qd
    sig = controller_signals(plant, t, q_m, dq_m, qf_ctrl, z, (qd, dqd, ddqd), qfd_sig)
    u, dz = controller.law(sig)
    u = clip_input(ca.reshape(u, n, 1), lim)
    dz = ca.reshape(dz, nz, 1) if nz else ca.SX.zeros(0, 1)
    rest_next = ca.vertcat(q_m, dq_m, z + ts * dz, qs_next, qh_next)
    rec = ca.vertcat(u, q_m, dq_m, *rec_extra)
    ctrl = ca.Function("sample_controller", [S, P], [u, rest_next, rec], {"cse": True})
    # ---- the plant over one sampling period
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", n)
    F = plant_integrator("plant_step", integrator, xs, us, plant.ode(xs, us), None, ts, tol,
                         substeps)
    Sm, Pm = ca.MX.sym("S", ns), ca.MX.sym("P", P.numel())
    um, rest, recm = ctrl(Sm, Pm)
    xn = F(x0=Sm[:nx], p=um)["xf"]
    step_fn = ca.Function("sample_step", [Sm, Pm], [ca.vertcat(xn, rest), recm])
    if len(_STEP_CACHE) >= _STEP_CACHE_SIZE:
        _STEP_CACHE.pop(next(iter(_STEP_CACHE)))
    # the objects are kept alive with their function, so their ids stay unique
    _STEP_CACHE[key] = (controller, plant.robot, step_fn)
    return step_fn


def simulate_sampled(plant: PlantModel, controller: ControlLaw, reference: Reference,
                     t_end: float, ts: float, x0: np.ndarray, z0: np.ndarray,
                     lim: np.ndarray | None, meas: Measurement, sigma: SigmaSchedule | None,
                     integrator: str, substeps: int, tol: float, div_limit: float,
                     chunk: int, info: dict[str, Any]) -> SimulationResult:
    """Run the sampled loop from x0, z0 for t_end seconds at T_s = ``ts`` (checked inputs).

    Args:
        plant, controller, reference: the loop.
        x0, z0: the plant's and the controller's initial states.
        lim: input limit (None: none); meas: the sensor model; sigma: the real-time
            sigma schedule (closed chains).
        integrator, substeps, tol: the plant integrator over one period.
        div_limit: stop when ||q_d - q||_inf exceeds it (rad).
        chunk: samples per call of the accumulated step Function.
        info: the result's ``meta``.
    """
    n, nf, nx, nz = plant.n, plant.n_full, plant.nx, controller.n_state
    npas = nf - n if plant.closed else 0
    nqh = nf if plant.closed else 0
    nsteps = int(math.ceil(t_end / ts - 1e-9))
    step_fn = _step_function(plant, controller, ts, lim, meas, sigma, integrator, substeps,
                             tol)
    # ---- per-sample inputs
    tk = ts * np.arange(nsteps)
    rq, rdq, rddq = reference.at(tk)
    cols = [tk[:, None], rq, rdq, rddq]
    if plant.closed:
        cols.append(reference.q_full_at(plant.robot, tk))
    flags = initiation_flags(sigma if plant.closed else None, ts, nsteps)
    cols.append(flags[:, None])
    Pall = np.hstack(cols).T
    s0 = np.concatenate([x0, x0[:n], x0[nf:nf + n], z0,
                         np.tile(x0[:nf], 2) if plant.closed else []])
    if meas.encoder_cpr is not None:
        stp = 2.0 * math.pi / meas.encoder_cpr
        s0[nx:nx + n] = stp * np.floor(x0[:n] / stp + 0.5)
    messages = SolverMessages()
    states, recs, stop = _run_chunks(step_fn, s0, Pall, ts, chunk, plant, div_limit, n, nx,
                                     Pall[1:1 + n], messages)
    if stop is None:
        messages.report()
    k_done = states.shape[1] - 1
    tt = ts * np.arange(k_done + 1)
    rq, rdq, rddq = reference.at(tt)
    xs_all = states[:nx].T
    nrec = recs.shape[0]
    r = recs.T
    off = 3 * n
    res = SimulationResult(
        t=tt, q=xs_all[:, :n], dq=xs_all[:, nf:nf + n], q_full=xs_all[:, :nf],
        q_d=rq, dq_d=rdq, ddq_d=rddq, z=states[nx + 2 * n:nx + 2 * n + nz].T,
        t_u=tt[:-1], u=r[:, :n], q_meas=r[:, n:2 * n], dq_meas=r[:, 2 * n:3 * n],
        qf_hat=r[:, off:off + nqh],
        sigma_initiated=Pall[-1, :k_done] > 0.5 if plant.closed else np.zeros(0, bool),
        sigma_error_before=r[:, off + nqh:off + nqh + npas],
        sigma_error_after=r[:, off + nqh + npas:off + nqh + 2 * npas],
        sigma_residual=r[:, nrec - 1] if plant.closed else np.zeros(0),
        diverged=stop is not None, diverged_at=None if stop is None else stop[0],
        message="" if stop is None else stop[1], meta=info)
    return res


def _run_chunks(step_fn: ca.Function, s0: np.ndarray, Pall: np.ndarray, ts: float,
                chunk: int,
                plant: PlantModel, div_limit: float, n: int, nx: int,
                qd_rows: np.ndarray, messages: SolverMessages
                ) -> tuple[np.ndarray, np.ndarray, tuple[float, str] | None]:
    """Integrate sample by sample in accumulated chunks; stop at the first bad sample.

    Returns the kept states (first column: ``s0``), their records and, for a run that
    stops early, (time of the failure, why): the time of the first rejected state, or
    the time the integrator reached in the sample it could not finish.
    """
    nsteps = Pall.shape[1]
    maps: dict[int, ca.Function] = {}
    states = [s0[:, None]]
    recs: list[np.ndarray] = []
    s = s0
    k = 0
    with loop_progress(nsteps, chunk) as bar:
        while k < nsteps:
            m = min(chunk, nsteps - k)
            fmap = maps.get(m)
            if fmap is None:
                fmap = maps[m] = step_fn.mapaccum("chunk", m)
            failed_at: float | None = None
            try:
                with messages.capture():
                    S_out, R_out = fmap(s, Pall[:, k:k + m])
                S_out, R_out = np.asarray(S_out), np.asarray(R_out)
            except RuntimeError:
                S_out, R_out, failed_at = _single_steps(step_fn, s, Pall[:, k:k + m], messages)
            bad = _first_bad(S_out, R_out, plant, div_limit, n, nx, qd_rows[:, k:k + m])
            good = S_out.shape[1] if bad is None else bad[0]
            if good:
                states.append(S_out[:, :good])
                recs.append(R_out[:, :good])
                s = S_out[:, good - 1]
            if bad is not None or S_out.shape[1] < m:
                idx = k + good            # the last kept state is at idx ts
                if bad is not None:
                    stop = ((idx + 1) * ts, bad[1])
                else:
                    rel = ts if failed_at is None else min(max(failed_at, 0.0), ts)
                    stop = (idx * ts + rel, messages.failure(idx * ts, idx * ts + rel))
                rec_all = np.hstack(recs) if recs else np.zeros((R_out.shape[0], 0))
                return np.hstack(states), rec_all, stop
            k += m
            bar.update(m)
    return np.hstack(states), np.hstack(recs), None


def _single_steps(step_fn: ca.Function, s: np.ndarray, P: np.ndarray,
                  messages: SolverMessages) -> tuple[np.ndarray, np.ndarray, float | None]:
    """The samples of a chunk one by one, up to the first that the integrator fails;
    also the time (s from the start of that sample) it reached there, when known."""
    outs_s, outs_r = [], []
    failed_at = None
    for j in range(P.shape[1]):
        try:
            with messages.capture():
                s_new, r_new = step_fn(s, P[:, j])
        except RuntimeError:
            failed_at = messages.failure_time()
            break
        s = np.asarray(s_new).ravel()
        outs_s.append(s)
        outs_r.append(np.asarray(r_new).ravel())
    nS = s.size
    nR = step_fn.size1_out(1)
    return (np.array(outs_s).T if outs_s else np.zeros((nS, 0)),
            np.array(outs_r).T if outs_r else np.zeros((nR, 0)), failed_at)


def _first_bad(S: np.ndarray, R: np.ndarray, plant: PlantModel, div_limit: float, n: int,
               nx: int, qd: np.ndarray) -> tuple[int, str] | None:
    """Index (in the chunk) of the first sample whose result cannot be kept, and why."""
    m = S.shape[1]
    if m == 0:
        return None
    finite = np.all(np.isfinite(S[:nx]), axis=0) & np.all(np.isfinite(R[:n]), axis=0)
    err = np.full(m, 0.0)
    if qd.shape[1] >= m:
        # error after the step is compared with the reference of the same sample
        err = np.max(np.abs(S[:n, :m] - qd[:, :m]), axis=0)
    checks = [(~finite, "non-finite state or input"),
              (err > div_limit, f"tracking error beyond divergence_limit = {div_limit} rad")]
    if plant.closed:
        resid = np.full(m, np.inf)
        if finite.any():
            phi = np.asarray(plant.robot.fast("phi").batch(S[:plant.n_full, finite].T))
            resid[finite] = np.linalg.norm(phi.reshape(int(finite.sum()), -1), axis=1)
        checks.append((resid > 1e-6, "the plant left the constraint manifold "
                                     "(||phi(q')|| > 1e-6: singular configuration reached)"))
    first = None
    for mask, why in checks:
        idx = np.flatnonzero(mask)
        if idx.size and (first is None or idx[0] < first[0]):
            first = (int(idx[0]), why)
    return first
