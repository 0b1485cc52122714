"""Controllers verified by simulation.

:func:`verify` is the library entry: a robot, a controller of
:mod:`robocert.certifier.controllers`, a reference and optionally a certificate
dict. It checks the controller's certified condition against the certificate
(gains that violate it are refused unless ``override``; a condition evaluated
with unproven bounds is reported as not certified), simulates the closed loop
(:func:`robocert.dynamics.simulate.simulate`), measures the run
(:func:`metrics`), checks eq. 5.23 again on the simulated speed for Theorem
5.2 (against L(q) / T_i at the flown state when the certificate has a speed map,
Theorem 5.2K) and judges the run against the stated specification. It returns a
:class:`Verification` whose ``to_dict()`` is simulation.json.

For a task file, :func:`setup_from_task` reads ``[simulate]`` and the
certificate and plan of the output folder into a :class:`Setup`, and
:func:`verify_setup` runs it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.certifier import controllers as ctl
from robocert.certifier.exact_compare import quotient_down, worst_speed
from robocert.certifier.verification_result import (
    POST_RUN_SPEED,
    Check,
    RunMetrics,
    Specification,
    Verification,
)
from robocert.certifier.verification_setup import (
    PLANNED_SPEED_SOURCE,
    REFERENCE_IN_DOMAIN,
    REFERENCE_SPEED,
    SPEED_MAP_ITERATIONS,
    ConditionInputs,
    Setup,
    check_condition,
    condition_inputs,
    recheck_domain_certificate,
    reference_checks,
    sampled_beta,
    unmodelled_terms,
)
from robocert.certifier.verification_task import SIMULATE_KEYS, setup_from_task
from robocert.dynamics.references import Reference, SampledReference
from robocert.dynamics.sigma_schedule import DEFAULT_ITERATIONS, SigmaSchedule
from robocert.dynamics.simulate import simulate
from robocert.dynamics.simulation_result import SimulationResult
from robocert.errors import SimulationError

__all__ = ["SIMULATE_KEYS", "POST_RUN_SPEED", "PLANNED_SPEED_SOURCE", "REFERENCE_IN_DOMAIN",
           "REFERENCE_SPEED", "SPEED_MAP_ITERATIONS", "recheck_domain_certificate", "Specification",
           "Check", "RunMetrics", "Verification", "Setup", "ConditionInputs",
           "setup_from_task", "sampled_beta", "unmodelled_terms", "condition_inputs",
           "check_condition",
           "metrics", "verify", "verify_setup"]

_POST_RUN_CONDITION = ("max ||qdot|| of the simulated run over its recorded samples (every "
                       "record_dt) <= r* / T_i: a sampled check of eq. 5.23 on the actual "
                       "motion, which can refute the guarantee but not prove it")
_POST_RUN_MAP_CONDITION = ("||qdot|| of the simulated run at its recorded samples (every "
                           "record_dt) <= L(q) / T_i of the certificate's speed map at the "
                           "flown state (Theorem 5.2K): a sampled check of eq. 5.23 on the "
                           "actual motion, which can refute the guarantee but not prove it; "
                           "value and limit at the sample of the largest ratio")


def _nanmax(a: np.ndarray) -> float | None:
    a = np.abs(np.asarray(a, dtype=float))
    if a.size == 0 or np.all(np.isnan(a)):
        return None
    return float(np.nanmax(a))


def metrics(res: SimulationResult, spec: Specification | None = None) -> RunMetrics:
    """Settling time, steady-state and tracking errors, torque peaks, sigma errors, verdict.

    * tracking error e = q_d - q, measured by ||e||_inf (rad);
    * settling time: first time after which ||e||_inf stays within the band
      (``settle_tol``, default 2 % of ||e(0)||_inf and at least 0.002 rad); None
      when the last sample is outside the band;
    * steady-state error: max ||e||_inf over the last 10 % of the run;
    * sigma errors: max |.| of the passive components before / after the iterations.
    """
    spec = spec or Specification()
    err = np.max(np.abs(res.error), axis=1) if res.error.size else np.zeros(1)
    band = spec.settle_tol if spec.settle_tol is not None else max(0.02 * float(err[0]),
                                                                   0.002)
    outside = np.flatnonzero(err > band)
    if res.diverged or (outside.size and outside[-1] == err.size - 1):
        settling = None
    else:
        settling = float(res.t[outside[-1] + 1]) if outside.size else 0.0
    tail = res.t >= res.t[-1] - 0.1 * (res.t[-1] - res.t[0])
    torque_peak = np.max(np.abs(res.u), axis=0) if res.u.size else None
    out = RunMetrics(
        t_end=float(res.t[-1]), final_q=res.q[-1], final_dq=res.dq[-1],
        final_error=res.error[-1], max_tracking_error=float(err.max()),
        rms_tracking_error=float(np.sqrt(np.mean(err ** 2))), settle_band=band,
        settling_time=settling, steady_state_error=float(err[tail].max()),
        torque_peak=torque_peak,
        max_sigma_error_before=_nanmax(res.sigma_error_before),
        max_sigma_error_after=_nanmax(res.sigma_error_after),
        diverged=bool(res.diverged), diverged_at=res.diverged_at, stop_reason=res.message)
    checks: dict[str, Check] = {
        "no divergence": Check(res.diverged, not res.diverged),
        "settles": Check(settling, settling is not None, limit=band),
    }
    for key, val in (("settling_time_max", settling),
                     ("steady_state_error_max", out.steady_state_error),
                     ("tracking_error_max", out.max_tracking_error),
                     ("sigma_error_max", out.max_sigma_error_after),
                     ("torque_max", None if torque_peak is None
                      else float(np.max(torque_peak)))):
        limit = getattr(spec, key)
        if limit is not None:
            checks[key] = Check(val, val is not None and val <= limit, limit=limit)
    out.checks = checks
    out.verdict = "pass" if all(c.holds for c in checks.values()) else "fail"
    return out


def _sigma_ti(setup: Setup) -> float | None:
    """T_i of the setup's real-time sigma schedule (s), None without one."""
    sigma = setup.sim_options.get("sigma")
    return None if sigma is None else float(sigma.T_i)


def _post_run_map(res: SimulationResult, setup: Setup) -> Check:
    """eq. 5.23 after the run against a speed map: ||qdot|| <= L(q) / T_i at every
    recorded sample, L at the flown state (Theorem 5.2K), decided exactly (no slack);
    value and limit (L / T_i rounded down) at the first sample that breaks it, else at
    the sample of the largest ratio."""
    assert setup.speed_map is not None
    ti = _sigma_ti(setup)
    assert ti is not None
    speeds = np.linalg.norm(res.dq, axis=1)
    bounds = setup.speed_map.local_bounds(res.q, setup.speed_map_restarts)
    k, ok = worst_speed(speeds, bounds, ti)
    return Check(float(speeds[k]), ok, limit=float(quotient_down(bounds[k], ti)),
                 kind="guarantee",
                 condition=_POST_RUN_MAP_CONDITION + f"; at t = {float(res.t[k]):.6g} s")


def _post_run_peak(res: SimulationResult, setup: Setup) -> Check:
    """eq. 5.23 after the run: max ||qdot|| over the recorded samples <= ``qdot_limit``,
    with no slack (``qdot_limit`` is r / T_i rounded down, so this is the exact rule)."""
    assert setup.qdot_limit is not None
    peak = float(np.max(np.linalg.norm(res.dq, axis=1)))
    return Check(peak, bool(peak <= setup.qdot_limit), limit=setup.qdot_limit,
                 kind="guarantee", condition=_POST_RUN_CONDITION)


def verify_setup(setup: Setup) -> Verification:
    """Simulate a :class:`Setup`, measure and judge it.

    The checks of the reference made before the run (``setup.reference_checks``, kind
    ``guarantee``) are added to the checks; one that fails puts the run outside the
    guarantee (``within_guarantee`` False). With ``setup.qdot_limit`` set, the check
    ``POST_RUN_SPEED`` (max ||qdot|| over the
    recorded samples of the run <= r* / T_i, eq. 5.23; sampled, so it can refute the
    guarantee, not prove it) is added to the checks with ``kind = "guarantee"``: it does
    not change the verdict on the specification, but when it fails the run is outside
    the guarantee (``within_guarantee`` False), whatever the check before the run said.
    With ``setup.speed_map`` the bound is L(q) / T_i at the flown state instead.
    """
    info = {"title": setup.title, "gains": setup.controller.gains(),
            "guarantee": setup.guarantee.to_dict(), "override": setup.override}
    res = simulate(setup.robot, setup.controller, setup.reference, setup.t_end, setup.q0,
                   setup.dq0, meta=info, **setup.sim_options)
    measured = metrics(res, setup.spec)
    holds = setup.guarantee.holds
    for name, check in setup.reference_checks.items():
        measured.checks[name] = check
        if not check.holds:
            holds = False
    if setup.qdot_limit is not None and setup.speed_map is not None and _sigma_ti(setup):
        check = _post_run_map(res, setup)
        measured.checks[POST_RUN_SPEED] = check
        if not check.holds:
            holds = False
    elif setup.qdot_limit is not None:
        check = _post_run_peak(res, setup)
        measured.checks[POST_RUN_SPEED] = check
        if not check.holds:
            holds = False
    sigma = setup.sim_options.get("sigma")
    return Verification(
        metrics=measured, controller=setup.controller.name, title=setup.title,
        gains=setup.controller.gains(), guarantee=setup.guarantee, within_guarantee=holds,
        override=setup.override, f_s=setup.sim_options.get("f_s"),
        T_i=None if sigma is None else sigma.T_i, m=None if sigma is None else sigma.m,
        integrator=setup.sim_options.get("integrator"), spec=setup.spec,
        seed_note=setup.seed_note, certificate=setup.certificate, simulation=res)


def verify(robot: Any, controller: ctl.Controller, reference: Reference, *,
           t_end: float | None = None, q0: Any = None, dq0: Any = None,
           certificate: dict[str, Any] | None = None, certificate_source: str | None = None,
           planned_qdot_peak: float | None = None, spec: Specification | None = None,
           override: bool = False, title: str = "", seed_note: str = "",
           f_s: float | None = 1000.0, sigma: SigmaSchedule | None = None,
           integrator: str = "cvodes", **sim_options: Any) -> Verification:
    """Verify ``controller`` on ``robot`` following ``reference`` by simulation.

    Args:
        robot: serial robot, closed-chain robot or 1-dof plant.
        controller: a law of :mod:`robocert.certifier.controllers`.
        reference: the desired motion.
        t_end: final time (s); default: 0.1 s after the end of a sampled reference.
        q0, dq0: initial state (rad, rad/s); default: the reference at t = 0.
        certificate: a certificate dict (serial bounds or a domain certificate, as
            written to certificate.json) whose bounds the controller's condition uses;
            None: the condition is evaluated without it. A domain certificate's derived
            numbers are recomputed (:func:`recheck_domain_certificate`), and the
            reference is checked against it (in D', slow enough: :func:`reference_checks`).
        certificate_source: where the certificate came from (recorded in the result;
            default ``"certificate.json"`` when one is given).
        planned_qdot_peak: the planner's proven bound of max ||qdot_d|| of the reference
            (rad/s), used by eq. 5.23 instead of the sampled reference.
        spec: what the run must achieve (default: not diverge and settle).
        override: run gains that violate their condition (marked outside the guarantee).
        title, seed_note: recorded in the result.
        f_s: sampling frequency (Hz; None: analog controller).
        sigma: real-time sigma schedule of a closed chain (default T_i = 1 / f_s, m = 8).
        integrator, sim_options: further settings of :func:`robocert.dynamics.simulate.simulate`.
            The plant's friction (``viscous``, ``coulomb`` and the robot file's), a
            ``torque_limit`` and the ``measurement`` enter the condition of a law that
            assumes the exact model (:func:`unmodelled_terms`).

    Raises:
        ControllerGainError: the gains violate the certified condition (no override).
        CertificateError: the certificate's numbers are unusable.
        StageFileError: a domain certificate contradicts its own numbers.
        SimulationError: inconsistent settings.
    """
    if t_end is None:
        if not isinstance(reference, SampledReference):
            raise SimulationError("t_end is needed for a reference without an end time")
        t_end = float(reference.t[-1]) + 0.1
    start = reference.at(np.zeros(1))
    q0 = start[0][0] if q0 is None else np.broadcast_to(
        np.asarray(q0, dtype=float), (robot.n,)).copy()
    dq0 = start[1][0] if dq0 is None else np.broadcast_to(
        np.asarray(dq0, dtype=float), (robot.n,)).copy()
    if hasattr(robot, "n_full") and f_s is not None and sigma is None:
        sigma = SigmaSchedule(1.0 / f_s, DEFAULT_ITERATIONS)
    source = certificate_source or ("certificate.json" if certificate is not None else None)
    if certificate is not None and certificate.get("kind") == "parallel":
        # r, m, Ti_max and the restart block recomputed from c1, c2, zeta1 and e
        certificate = recheck_domain_certificate(certificate, source or "certificate.json")
    inputs = condition_inputs(robot, controller, reference, q0, float(t_end), certificate,
                              sigma, planned_qdot_peak=planned_qdot_peak,
                              certificate_path=source or "certificate.json",
                              unmodelled=unmodelled_terms(robot, sim_options))
    guarantee = check_condition(controller, inputs, override)
    checks = {} if inputs.qdot_limit is None or sigma is None or f_s is None else \
        reference_checks(robot, reference, float(t_end), f_s, certificate or {}, sigma.T_i,
                         m=sigma.m)
    options = {"f_s": f_s, "sigma": sigma, "integrator": integrator, **sim_options}
    setup = Setup(robot, controller, reference, float(t_end), q0, dq0, options,
                  spec or Specification(), guarantee, override, title, seed_note,
                  certificate=source, qdot_limit=inputs.qdot_limit, reference_checks=checks,
                  speed_map=inputs.speed_map, speed_map_restarts=inputs.speed_map_restarts)
    return verify_setup(setup)
