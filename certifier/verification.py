"""Controllers verified by simulation: the ``robocert simulate`` stage.

:func:`run` reads the task's ``[simulate]`` section, builds the controller of
:mod:`certifier.controllers`, checks its certified condition against the
certificate written by ``robocert certify`` in the output folder (refused
unless it was computed for this robot and settings, :mod:`robocert.provenance`;
gains that violate the condition are refused unless ``override = true``; a
condition evaluated with unproven bounds is reported as not certified),
simulates the closed loop (:func:`dynamics.simulate.simulate`), measures the
run (:func:`metrics`), checks eq. 5.23 again on the simulated speed for
Theorem 5.2, judges the run against the stated specification and writes
``simulation.npz``, ``simulation.json``, plots and a section of ``report.md``.

``[simulate]`` keys (angles in ``angle_unit``, degrees by default; gains SI):

* ``controller``: ``pd_gravity``, ``feedforward``, ``pd_feedforward``,
  ``inverse_dynamics``, ``tomei``, ``pd_adaptive_ff``;
* gains ``Kp``, ``Kv`` (``Kd`` for inverse dynamics / Tomei): a number or a
  list (diagonal); ``delta``, ``adaptation`` (Tomei's omega), ``p0_scale``;
  ``gamma``, ``lambda``, ``theta0`` or ``theta_error0``, ``K_min``,
  ``tau_max`` (DC motor); ``u_offset`` (N m, added by ``pd_gravity``);
* ``f_s`` (Hz, or ``"continuous"`` for an analog controller), ``T_i`` (s),
  ``m``, ``sigma_mode`` (``every_sample`` / ``hold``), ``t_end`` (s),
  ``q0``, ``dq0`` (angle units, per s);
* the reference ``q_d``: a list (set point), a list of lists with ``hold``
  (s) (set points visited in turn), ``"sin"`` with ``amplitude`` (default
  1 rad), ``omega`` (rad/s, default 1), ``phase`` (rad), ``offset``, or
  ``"trajectory"`` (``trajectory = "file.npz"`` relative to the task, default
  ``trajectory.npz`` of the output folder, written by ``robocert plan``);
* sensors and plant: ``encoder_cpr``, ``velocity`` (``exact``/``filtered``),
  ``cutoff`` (Hz), ``viscous``, ``coulomb``, ``coulomb_smoothing``,
  ``torque_limit``, ``integrator`` (``cvodes``/``rk``), ``substeps``, ``tol``,
  ``record_dt`` (s, analog runs), ``divergence_limit`` (angle units);
* specification: ``settle_tol`` (angle units; default 2 % of the initial
  error, at least 0.002 rad), ``settling_time_max`` (s),
  ``steady_state_error_max``, ``tracking_error_max`` (angle units),
  ``sigma_error_max`` (rad), ``torque_max``; without any of them a run passes
  when it does not diverge and settles;
* ``override`` (run gains that violate their condition, marked as outside the
  guarantee), ``title``, ``seed_note`` (the seed's observation, quoted in the
  report).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from certifier import controllers as ctl
from certifier.domain import realtime_constants
from dynamics.simulate import (
    Measurement,
    Reference,
    SampledReference,
    SetPoint,
    SetPointSchedule,
    SigmaSchedule,
    SimulationResult,
    Sinusoid,
    simulate,
)
from robocert.errors import CertificateError, SimulationError, TaskFileError
from robocert.io import append_report_section, read_json, write_json
from robocert.provenance import check_source

__all__ = ["SIMULATE_KEYS", "Specification", "Setup", "setup_from_task", "metrics",
           "verify", "report_section", "plot_figures", "run"]

SIMULATE_KEYS = (
    "controller", "Kp", "Kv", "Kd", "delta", "adaptation", "p0_scale", "gamma", "lambda",
    "theta0", "theta_error0", "K_min", "tau_max", "u_offset", "f_s", "T_i", "m",
    "sigma_mode", "t_end", "q0", "dq0", "q_d", "hold", "amplitude", "omega", "phase",
    "offset", "trajectory", "angle_unit", "encoder_cpr", "velocity", "cutoff", "viscous",
    "coulomb", "coulomb_smoothing", "torque_limit", "integrator", "substeps", "tol",
    "record_dt", "divergence_limit", "settle_tol", "settling_time_max",
    "steady_state_error_max", "tracking_error_max", "sigma_error_max", "torque_max",
    "override", "title", "seed_note",
)


@dataclass
class Specification:
    """What a run must achieve (rad, s; None = not required).

    A run passes when it did not diverge, settled (``settling_time`` not None)
    and meets every stated bound.
    """

    settle_tol: float | None = None
    settling_time_max: float | None = None
    steady_state_error_max: float | None = None
    tracking_error_max: float | None = None
    sigma_error_max: float | None = None
    torque_max: float | None = None


@dataclass
class Setup:
    """Everything a verification run needs, parsed from a task (or built in Python).

    ``qdot_limit`` (rad/s): r / T_i of the domain certificate when the guarantee rests on
    Theorem 5.2; the simulated ||qdot|| is checked against it after the run (eq. 5.23).
    """

    robot: Any
    controller: ctl.Controller
    reference: Reference
    t_end: float
    q0: np.ndarray
    dq0: np.ndarray
    sim_options: dict[str, Any]
    spec: Specification
    guarantee: ctl.Guarantee
    override: bool = False
    title: str = ""
    seed_note: str = ""
    degrees: bool = True
    certificate: str | None = None
    qdot_limit: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------------------ parsing
def _angles(r: Any, key: str, n: int, scale: float) -> np.ndarray:
    if isinstance(r.table.get(key), list):
        vals = r.vector(key, (1, n))
    else:
        vals = np.array([r.number(key)])
    return np.broadcast_to(vals * scale, (n,)).copy()


def _reference(r: Any, task: Any, n: int, scale: float, dest: Path) -> Reference:
    val = r.table.get("q_d", "trajectory")
    if isinstance(val, list) and val and all(isinstance(v, list) for v in val):
        pts = []
        for i, row in enumerate(val):
            if len(row) != n or not all(isinstance(x, int | float) and not isinstance(x, bool)
                                        for x in row):
                raise r.fail("q_d", f"set point {i + 1} must be {n} numbers, got {row!r}")
            pts.append(np.asarray(row, dtype=float) * scale)
        return SetPointSchedule(np.array(pts), r.number("hold", positive=True))
    if isinstance(val, list | int | float) and not isinstance(val, bool):
        return SetPoint(_angles(r, "q_d", n, scale))
    if val == "sin":
        return Sinusoid(_angles(r, "amplitude", n, scale) if r.has("amplitude") else 1.0,
                        r.number("omega", 1.0), r.number("phase", 0.0),
                        _angles(r, "offset", n, scale) if r.has("offset") else 0.0, n=n)
    if val == "trajectory":
        if r.has("trajectory"):
            base = task.path.parent if getattr(task, "path", None) else Path(".")
            path = (base / r.string("trajectory")).resolve()
        else:
            path = dest / "trajectory.npz"
            plan_path = dest / "plan.json"
            if path.is_file():
                # The folder's trajectory must have been planned for this task's robot.
                if not plan_path.is_file():
                    raise CertificateError(f"{path}: no plan.json beside it, so it cannot be "
                                           f"matched to {task.robot_path}; run robocert plan "
                                           "into this folder again")
                check_source(read_json(plan_path), task, plan_path)
        if not path.is_file():
            raise r.fail("q_d" if not r.has("trajectory") else "trajectory",
                         f"trajectory file {path} not found (run `robocert plan` first or "
                         "give q_d)")
        try:
            ref = SampledReference.from_npz(path)
        except SimulationError as exc:
            raise r.fail("trajectory", str(exc)) from None
        if ref.n != n:
            raise r.fail("trajectory", f"{path} has {ref.n} joints, the robot {n}")
        return ref
    raise r.fail("q_d", f"expected a set point list, a list of set points, \"sin\" or "
                        f"\"trajectory\", got {val!r}")


def _certificate(dest: Path, task: Any) -> dict[str, Any] | None:
    """certificate.json of the output folder, refused unless it was computed for the
    robot and [certify]/[domain] settings of ``task`` (:mod:`robocert.provenance`)."""
    path = dest / "certificate.json"
    if not path.is_file():
        return None
    cert = read_json(path)
    check_source(cert, task, path)
    return cert


def _bound(cert: dict[str, Any] | None, name: str) -> tuple[float | None, str]:
    """(value, note) of a proven, global bound of ``cert``; (None, why) otherwise."""
    if cert is None:
        return None, "no certificate.json in the output folder (run robocert certify)"
    from certifier.gains import certified_value

    try:
        return certified_value(cert, name), f"{name} from certificate.json (proven, global)"
    except CertificateError as exc:
        return None, str(exc)


def _plan_speed(r: Any, dest: Path) -> float | None:
    """The planner's proven bound of max ||qdot_d|| (plan.json), when the reference is the
    trajectory.npz that ``robocert plan`` wrote next to it (whose plan.json the reference
    reader has already matched to this task with :func:`check_source`)."""
    path = dest / "plan.json"
    if r.has("trajectory") or r.table.get("q_d", "trajectory") != "trajectory" \
            or not path.is_file():
        return None
    bound = read_json(path).get("qdot_norm_max")
    return None if bound is None else float(bound)


def _gain(r: Any, key: str, n: int, default: Any = None, *, pd: bool = False,
          law: str = "", positive: bool = False, nonnegative: bool = False) -> Any:
    """A gain of [simulate]: a number or a list of 1 or n numbers (diagonal), checked
    finite (positive definite when ``pd``; every entry > 0 or >= 0 when ``positive`` /
    ``nonnegative``) with errors naming the task file."""
    if not r.has(key):
        if default is None:
            raise r.fail(key, "missing required field")
        return default
    if isinstance(r.table[key], list):
        vec = r.vector(key, (1, n))
        val: Any = float(vec[0]) if vec.size == 1 else vec
    else:
        val = r.number(key)
    low = float(np.min(val))
    if positive and not low > 0.0:
        raise r.fail(key, f"every entry must be > 0, got {low:g}")
    if nonnegative and not low >= 0.0:
        raise r.fail(key, f"every entry must be >= 0, got {low:g}")
    if pd:
        lam = low
        if not lam > 0.0:
            raise r.fail(key, f"must be positive definite (lambda_min = {lam:g}) for the "
                              f"{law} law")
    return val


def sampled_beta(robot: Any, points: np.ndarray, grid: int = 15) -> float:
    """max ||dg/dq||_2 of a closed chain's reduced gravity on a grid of the box spanned by
    ``points`` (rad): an attained value (a lower estimate of the bound), not a proof."""
    import casadi as ca

    from dynamics.sigma import newton

    qf = ca.SX.sym("qf", robot.n_full)
    dg = ca.Function("dg_red", [qf], [ca.jacobian(robot.sym.g(qf), qf) @ robot.sym.rho(qf)])
    lo, hi = points.min(axis=0), points.max(axis=0)
    axes = [np.linspace(a, b, grid if b > a else 1) for a, b in zip(lo, hi, strict=True)]
    best, prev = 0.0, None
    for q in np.array(np.meshgrid(*axes, indexing="ij")).reshape(robot.n, -1).T:
        prev = robot.sigma(q).q_full if prev is None else newton(robot, q, prev).q_full
        best = max(best, float(np.linalg.norm(np.asarray(dg(prev)), 2)))
    return best


def setup_from_task(robot: Any, task: Any, dest_dir: Path) -> Setup:
    """Parse ``[simulate]`` of ``task`` for ``robot`` and check the controller's condition.

    Gains are validated here (finite; positive definite where the law needs it), so a bad
    value names the task file (or ``--set``), ``[simulate]`` and the field. The condition
    uses bounds of ``dest_dir/certificate.json`` only when that certificate was computed
    for this robot and settings; a bound that is not proven (the sampled beta of a closed
    chain, a domain certificate with c1 or c2 unproven) leaves the run not certified.

    Raises:
        TaskFileError: a key is unknown, missing or invalid.
        CertificateError: certificate.json of ``dest_dir`` belongs to another robot or
            other [certify]/[domain] settings.
        ControllerGainError: the gains violate the certified condition (no override).
    """
    r = task.reader("simulate")
    r.check_keys(SIMULATE_KEYS, ("controller",))
    n = int(robot.n)
    unit = r.string("angle_unit", "deg", choices=("deg", "rad"))
    scale = math.pi / 180.0 if unit == "deg" else 1.0
    name = r.string("controller", choices=tuple(ctl.CONTROLLERS))
    closed = hasattr(robot, "n_full")
    dest = Path(dest_dir)
    ref = _reference(r, task, n, scale, dest)
    t0_ref = ref.at(np.zeros(1))
    q0 = _angles(r, "q0", n, scale) if r.has("q0") else t0_ref[0][0]
    dq0 = _angles(r, "dq0", n, scale) if r.has("dq0") else t0_ref[1][0]
    t_default = float(ref.t[-1]) + 0.1 if isinstance(ref, SampledReference) else None
    t_end = r.number("t_end", t_default, positive=True)
    cert = _certificate(dest, task)
    # ---- controller and its condition
    bounds: dict[str, Any] = {}
    note = ""
    if name in ("pd_gravity", "pd_feedforward", "tomei"):
        if closed and (cert is None or "bounds" not in cert):
            pts = ref.at(np.linspace(0.0, t_end, 50))[0] if not isinstance(
                ref, SetPointSchedule) else ref.points
            beta = sampled_beta(robot, np.vstack([pts, q0]))
            bounds.update(beta=beta, beta_proven=False)
            note = ("beta attained on a grid of the box spanned by q0 and the set points "
                    "(a lower estimate, not proven)")
        else:
            bounds["beta"], note = _bound(cert, "beta")
        if name == "tomei":
            for b in ("sigma1", "sigma2", "gamma"):
                bounds[b] = _bound(cert, b)[0]
    if name == "pd_gravity":
        controller: ctl.Controller = ctl.PDGravity(
            robot, _gain(r, "Kp", n), _gain(r, "Kv", n, pd=True, law=name),
            u_offset=_gain(r, "u_offset", n, 0.0))
    elif name == "feedforward":
        controller = ctl.ComputedFeedforward(robot)
    elif name == "pd_feedforward":
        controller = ctl.PDComputedFeedforward(robot, _gain(r, "Kp", n, pd=True, law=name),
                                               _gain(r, "Kv", n, pd=True, law=name))
    elif name == "inverse_dynamics":
        controller = ctl.InverseDynamics(robot, _gain(r, "Kp", n, pd=True, law=name),
                                         _gain(r, "Kd", n, pd=True, law=name))
    elif name == "tomei":
        controller = ctl.TomeiAdaptivePD(robot, _gain(r, "Kp", n, pd=True, law=name),
                                         _gain(r, "Kd", n, pd=True, law=name),
                                         r.number("delta", positive=True),
                                         r.number("adaptation", positive=True),
                                         p0_scale=r.number("p0_scale", 1.0))
    else:
        theta_true = getattr(robot, "theta", None)
        if r.has("theta0"):
            theta0 = r.vector("theta0", 2)
        elif theta_true is not None:
            err = r.vector("theta_error0", 2) if r.has("theta_error0") else np.zeros(2)
            theta0 = theta_true + err
        else:
            raise r.fail("theta0", "missing (the plant does not expose its parameters)")
        controller = ctl.PDAdaptiveFeedforward(
            robot, r.number("Kp", positive=True), r.number("Kv", positive=True),
            r.number("gamma", positive=True), r.number("lambda"),
            theta0, K_min=r.optional_number("K_min", positive=True),
            tau_max=r.optional_number("tau_max", positive=True))
    # ---- sampling and real-time sigma
    fs_raw = r.table.get("f_s", 1000.0)
    f_s: float | None
    if fs_raw == "continuous":
        f_s = None
    else:
        f_s = r.number("f_s", positive=True)
    sigma = None
    if closed:
        if f_s is None:
            raise r.fail("f_s", "closed chains need a sampled controller (the real-time sigma "
                                "runs at the samples)")
        sigma = SigmaSchedule(r.number("T_i", 1.0 / f_s, positive=True),
                              r.integer("m", 8, minimum=1),
                              r.string("sigma_mode", "every_sample",
                                       choices=("every_sample", "hold")))
        ratio = sigma.T_i * f_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise r.fail("T_i", f"must be a whole multiple of 1/f_s = {1.0 / f_s} s, got "
                                f"{sigma.T_i}")
    qdot_limit = None
    if name == "inverse_dynamics" and closed:
        dom = cert if cert is not None and cert.get("kind") == "parallel" else None
        peak = _plan_speed(r, dest)
        if peak is not None:
            source = "the planner's proven bound qdot_norm_max (plan.json)"
        else:
            dqd = ref.at(np.linspace(0.0, t_end, 2001))[1]
            peak = float(np.max(np.linalg.norm(dqd, axis=1)))
            source = "the reference sampled at 2001 instants (attained)"
        bounds.update(T_i=sigma.T_i if sigma else None, m=sigma.m if sigma else None,
                      domain=dom, qdot_peak=peak, qdot_source=source)
        if dom is not None and sigma is not None:
            qdot_limit = realtime_constants(dom, dest / "certificate.json")[2] / sigma.T_i
    override = r.boolean("override", False)
    guarantee = controller.guarantee(**bounds, beta_note=note)
    if note and not guarantee.note:
        guarantee.note = note
    ctl.enforce(guarantee, override)
    meas = Measurement(r.integer("encoder_cpr", minimum=1) if r.has("encoder_cpr") else None,
                       r.string("velocity", "exact", choices=("exact", "filtered")),
                       r.number("cutoff", 200.0, positive=True))
    opts: dict[str, Any] = {
        "f_s": f_s, "sigma": sigma, "measurement": meas,
        "integrator": r.string("integrator", "cvodes", choices=("cvodes", "rk")),
        "substeps": r.integer("substeps", 4, minimum=1), "tol": r.number("tol", 1e-10,
                                                                        positive=True),
        "viscous": _gain(r, "viscous", n, nonnegative=True) if r.has("viscous") else None,
        "coulomb": _gain(r, "coulomb", n, nonnegative=True) if r.has("coulomb") else None,
        "coulomb_smoothing": r.number("coulomb_smoothing", 1e-2, positive=True),
        "torque_limit": (_gain(r, "torque_limit", n, positive=True) if r.has("torque_limit")
                         else None),
        "divergence_limit": r.number("divergence_limit", 1e3 / scale, positive=True) * scale,
        "record_dt": r.number("record_dt", 1e-2, positive=True),
    }
    spec = Specification(
        settle_tol=None if not r.has("settle_tol") else r.number("settle_tol",
                                                                 positive=True) * scale,
        settling_time_max=r.optional_number("settling_time_max", positive=True),
        steady_state_error_max=_scaled(r, "steady_state_error_max", scale),
        tracking_error_max=_scaled(r, "tracking_error_max", scale),
        sigma_error_max=r.optional_number("sigma_error_max", positive=True),
        torque_max=r.optional_number("torque_max", positive=True))
    return Setup(robot, controller, ref, t_end, q0, dq0, opts, spec, guarantee, override,
                 r.string("title", task.name), r.string("seed_note", ""), unit == "deg",
                 None if cert is None else str(dest / "certificate.json"),
                 qdot_limit=qdot_limit)


def _scaled(r: Any, key: str, scale: float) -> float | None:
    val = r.optional_number(key, positive=True)
    return None if val is None else val * scale


# ------------------------------------------------------------------------------ metrics
def metrics(res: SimulationResult, spec: Specification | None = None) -> dict[str, Any]:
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
    out: dict[str, Any] = {
        "t_end": float(res.t[-1]),
        "final": {"q": res.q[-1], "dq": res.dq[-1]},
        "final_error": res.error[-1],
        "max_tracking_error": float(err.max()),
        "rms_tracking_error": float(np.sqrt(np.mean(err ** 2))),
        "settle_band": band,
        "settling_time": settling,
        "steady_state_error": float(err[tail].max()),
        "torque_peak": np.max(np.abs(res.u), axis=0) if res.u.size else None,
        "max_sigma_error_before": _nanmax(res.sigma_error_before),
        "max_sigma_error_after": _nanmax(res.sigma_error_after),
        "diverged": bool(res.diverged),
        "diverged_at": res.diverged_at,
        "stop_reason": res.message,
    }
    checks: dict[str, dict[str, Any]] = {
        "no divergence": {"value": res.diverged, "holds": not res.diverged},
        "settles": {"value": settling, "limit": band, "holds": settling is not None},
    }
    for key, val in (("settling_time_max", settling),
                     ("steady_state_error_max", out["steady_state_error"]),
                     ("tracking_error_max", out["max_tracking_error"]),
                     ("sigma_error_max", out["max_sigma_error_after"]),
                     ("torque_max", None if out["torque_peak"] is None
                      else float(np.max(out["torque_peak"])))):
        limit = getattr(spec, key)
        if limit is not None:
            checks[key] = {"value": val, "limit": limit,
                           "holds": val is not None and val <= limit}
    out["checks"] = checks
    out["verdict"] = "pass" if all(c["holds"] for c in checks.values()) else "fail"
    return out


def _nanmax(a: np.ndarray) -> float | None:
    a = np.abs(np.asarray(a, dtype=float))
    if a.size == 0 or np.all(np.isnan(a)):
        return None
    return float(np.nanmax(a))


POST_RUN_SPEED = "eq. 5.23 after the run"


def verify(setup: Setup) -> tuple[SimulationResult, dict[str, Any]]:
    """Simulate a :class:`Setup` and measure it; returns (result, summary dict).

    With ``setup.qdot_limit`` set, the check ``POST_RUN_SPEED`` (max ||qdot|| over the
    recorded samples of the run <= r* / T_i, eq. 5.23; sampled, so it can refute the
    guarantee, not prove it) is added to ``checks`` with
    ``"kind": "guarantee"``: it does not change the verdict on the specification, but
    when it fails the run is outside the guarantee (``within_guarantee`` False), whatever
    the check before the run said.
    """
    info = {"title": setup.title, "gains": setup.controller.gains(),
            "guarantee": setup.guarantee.to_dict(), "override": setup.override}
    res = simulate(setup.robot, setup.controller, setup.reference, setup.t_end, setup.q0,
                   setup.dq0, meta=info, **setup.sim_options)
    summary = metrics(res, setup.spec)
    holds = setup.guarantee.holds
    if setup.qdot_limit is not None:
        peak = float(np.max(np.linalg.norm(res.dq, axis=1)))
        ok = bool(peak <= setup.qdot_limit * (1 + 1e-12))
        summary["checks"][POST_RUN_SPEED] = {
            "value": peak, "limit": setup.qdot_limit, "holds": ok, "kind": "guarantee",
            "condition": "max ||qdot|| of the simulated run over its recorded samples (every "
                         "record_dt) <= r* / T_i: a sampled check of eq. 5.23 on the actual "
                         "motion, which can refute the guarantee but not prove it"}
        if not ok:
            holds = False
    summary.update({
        "controller": setup.controller.name, "title": setup.title,
        "gains": setup.controller.gains(), "guarantee": setup.guarantee.to_dict(),
        "within_guarantee": holds, "override": setup.override,
        "f_s": setup.sim_options.get("f_s"),
        "T_i": None if setup.sim_options.get("sigma") is None else setup.sim_options[
            "sigma"].T_i,
        "m": None if setup.sim_options.get("sigma") is None else setup.sim_options[
            "sigma"].m,
        "integrator": setup.sim_options.get("integrator"),
        "spec": setup.spec.__dict__, "seed_note": setup.seed_note,
        "certificate": setup.certificate,
    })
    return res, summary


# ---------------------------------------------------------------------------- reporting
def _fmt(x: Any, scale: float = 1.0, digits: int = 4) -> str:
    if x is None:
        return "-"
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 2 and np.allclose(arr, np.diag(np.diag(arr))):
        arr = np.diag(arr)
    arr = np.atleast_1d(arr).ravel() * scale
    txt = ", ".join(f"{v:.{digits}g}" for v in arr)
    return txt if arr.size == 1 else f"({txt})"


def _status(summary: dict[str, Any]) -> str:
    """Where the run stands with respect to the controller's certified condition."""
    g = summary["guarantee"]
    post = summary["checks"].get(POST_RUN_SPEED)
    if post is not None and not post["holds"]:
        return ("OUTSIDE the guarantee: the simulated ||qdot|| exceeded r / T_i (eq. 5.23, "
                "post-run check)")
    within = summary["within_guarantee"]
    if within:
        return "within the guarantee"
    if within is False:
        return "OUTSIDE the guarantee (override)"
    if not g.get("proven", True):
        return "not certified: the bound the condition uses is not proven"
    return "no certified condition checked"


def report_section(summary: dict[str, Any], pngs: list[str], degrees: bool = True) -> str:
    """The ``## Simulation`` section of report.md."""
    sc, unit = (180.0 / math.pi, "deg") if degrees else (1.0, "rad")
    g = summary["guarantee"]
    status = _status(summary)
    lines = [f"## Simulation: {summary['title']}", "",
             f"Controller `{summary['controller']}`, gains "
             + ", ".join(f"{k} = {_fmt(v)}" for k, v in summary["gains"].items()) + ".",
             f"Sampling: {'analog' if summary['f_s'] is None else str(summary['f_s']) + ' Hz'}"
             + (f", T_i = {summary['T_i']} s, m = {summary['m']}" if summary["T_i"] else "")
             + f", integrator {summary['integrator']}.", "",
             f"Condition: {g['condition']} -> holds = {g['holds']} "
             f"({', '.join(f'{k} = {_fmt(v)}' for k, v in g['values'].items() if k != 'domain')})"
             f". {g['note']}", "", f"Status: **{status}**.", "",
             "| quantity | value |", "|---|---|",
             f"| t_end | {summary['t_end']:.4g} s |",
             f"| final q | {_fmt(summary['final']['q'], sc)} {unit} |",
             f"| max tracking error | {_fmt(summary['max_tracking_error'], sc)} {unit} |",
             f"| settling time (band {_fmt(summary['settle_band'], sc)} {unit}) | "
             f"{_fmt(summary['settling_time'])} s |",
             f"| steady-state error | {_fmt(summary['steady_state_error'], sc)} {unit} |",
             f"| torque peak | {_fmt(summary['torque_peak'])} |",
             f"| max sigma error before / after | {_fmt(summary['max_sigma_error_before'])} / "
             f"{_fmt(summary['max_sigma_error_after'])} rad |",
             f"| diverged | {summary['diverged']} {summary['stop_reason']} |", "",
             "Checks: " + "; ".join(f"{k}: {'ok' if c['holds'] else 'FAILED'}"
                                    for k, c in summary["checks"].items()
                                    if c.get("kind") != "guarantee")
             + f". Verdict: **{summary['verdict']}**."]
    for k, c in summary["checks"].items():
        if c.get("kind") == "guarantee":
            lines += ["", f"Post-run check ({k}): {c['condition']}: {c['value']:.4g} <= "
                          f"{c['limit']:.4g} rad/s -> {'ok' if c['holds'] else 'FAILED'}."]
    if summary.get("seed_note"):
        lines += ["", f"Seed: {summary['seed_note']}"]
    lines += [""] + [f"![{p}]({p})" for p in pngs] + [""]
    return "\n".join(lines)


def plot_figures(res: SimulationResult, out_dir: Path, degrees: bool = True,
                 theta_true: Any = None) -> list[str]:
    """simulation.png (q vs q_d, error, u); for closed chains simulation_sigma.png in the
    layout of Figs. 5.5-5.7 of seed 000; for adaptive laws simulation_parameters.png
    (parameter errors and the error state trajectory, Figs. 5-6 of section 5.6 of seed 001).
    """
    from robocert.plotting import figure, save

    out_dir = Path(out_dir)
    names = [res.plot(out_dir / "simulation.png", degrees).name]
    sc = 180.0 / math.pi if degrees else 1.0
    unit = "deg" if degrees else "rad"
    if res.sigma_error_before.shape[1] == 2 and res.q.shape[1] == 2:
        fig, ax = figure(3, 2, figsize=(10, 9))
        for j in range(2):
            ax[0, j].plot(res.t, sc * res.q_d[:, j], "k-", label="desired")
            ax[0, j].plot(res.t, sc * res.q[:, j], "r--", label="actual")
            ax[0, j].set_ylabel(f"q{j + 1} [{unit}]")
            ax[0, j].legend(fontsize=8)
            for row, arr, lab in ((1, res.sigma_error_before, "before"),
                                  (2, res.sigma_error_after, "after")):
                ok = ~np.isnan(arr[:, j])
                ax[row, j].plot(res.t_u[ok], arr[ok, j], "b.", ms=2)
                ax[row, j].set_ylabel(f"q{j + 3}' error {lab} [rad]")
        for a, letter in zip(ax.ravel(), "abcdef", strict=True):
            a.set_title(f"({letter})", fontsize=9)
            a.grid(True, alpha=0.3)
            a.set_xlabel("t [s]")
        save(fig, out_dir / "simulation_sigma.png", dpi=110)
        names.append("simulation_sigma.png")
    if res.z.shape[1] and theta_true is not None and res.z.shape[1] == len(theta_true):
        fig, ax = figure(1, 2, figsize=(10, 4))
        for j in range(res.z.shape[1]):
            ax[0].plot(res.t, res.z[:, j] - theta_true[j], label=f"theta~{j + 1}")
        ax[0].set_xlabel("t [s]")
        ax[0].set_ylabel("parameter error")
        ax[0].legend()
        de = res.dq_d[:, 0] - res.dq[:, 0]
        ax[1].plot(sc * res.error[:, 0], sc * de, "b-", lw=0.8)
        ax[1].set_xlabel(f"q~ [{unit}]")
        ax[1].set_ylabel(f"q~' [{unit}/s]")
        for a in ax:
            a.grid(True, alpha=0.3)
        save(fig, out_dir / "simulation_parameters.png", dpi=110)
        names.append("simulation_parameters.png")
    return names


def run(robot: Any, task: Any, stage_dir: Path, dest_dir: Path) -> dict[str, Any]:
    """``robocert simulate``: simulation.npz/.json, plots and report.md in ``stage_dir``.

    Reads certificate.json and trajectory.npz from ``dest_dir`` when present;
    report.md of ``dest_dir`` is kept and its simulation section replaced.

    Raises:
        TaskFileError: bad ``[simulate]`` section.
        ControllerGainError: gains violate the certified condition (no override).
    """
    if not task.has("simulate"):
        raise TaskFileError(task.source, "[simulate]", "", "the task has no [simulate] section")
    stage_dir, dest_dir = Path(stage_dir), Path(dest_dir)
    setup = setup_from_task(robot, task, dest_dir)
    res, summary = verify(setup)
    res.save(stage_dir / "simulation.npz")
    pngs = plot_figures(res, stage_dir, setup.degrees, getattr(robot, "theta", None)
                        if setup.controller.n_state == 2 else None)
    summary["plots"] = pngs
    summary["task"] = task.source
    write_json(stage_dir / "simulation.json", summary)
    append_report_section(dest_dir, stage_dir, "## Simulation",
                          report_section(summary, pngs, setup.degrees), task.name)
    return summary
