"""The ``[simulate]`` section of a task, read into a verification :class:`Setup`.

:func:`setup_from_task` reads the section, builds the controller of
:mod:`robocert.certifier.controllers`, checks its certified condition against
the certificate written by ``robocert certify`` in the output folder (refused
unless it was computed for this robot and settings, :mod:`robocert.provenance`;
gains that violate the condition are refused unless ``override = true``; a
condition evaluated with unproven bounds is reported as not certified). A
reference ``"trajectory"`` is the ``trajectory.npz`` of ``robocert plan`` with
its ``plan.json`` (whose proven ``qdot_norm_max`` the condition of eq. 5.23 then
uses).

Files of the output folder are read with :func:`robocert.io.read_stage_json`
(digest and manifest: an edited, truncated or replaced file is refused, naming
it and the stage to run again); plan.json's digest names the SHA-256 of
trajectory.npz, so the trajectory flown is the one planned. A domain
certificate's derived numbers are recomputed, not read
(:func:`~robocert.certifier.verification_setup.recheck_domain_certificate`).
Whatever file the reference comes from, a closed chain's guarantee under
Theorem 5.2 also needs the reference itself in D' and slow enough at the
simulator's samples (:func:`~robocert.certifier.verification_setup.reference_checks`);
a trajectory named by ``trajectory = "..."`` has no plan.json to vouch for it
and rests on that check alone. With a speed map in the certificate these checks
use the local bound L(q) / T_i (Theorem 5.2K), the loop's m is checked against
the map's m_max, and the condition reads the plan's per-stretch bounds
(plan.json ``speed_map.pieces``). The inverse dynamics law assumes the exact model:
with friction in the plant (the robot file's, or ``viscous`` / ``coulomb``), a
``torque_limit``, ``encoder_cpr`` or ``velocity = "filtered"``, its condition is
not certified, naming those terms
(:func:`~robocert.certifier.verification_setup.unmodelled_terms`).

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
* budget: ``max_steps`` (most integration and recording steps; default from
  :mod:`robocert.budget`, which refuses a larger run before it starts);
* specification: ``settle_tol`` (angle units; default 2 % of the initial
  error, at least 0.002 rad), ``settling_time_max`` (s),
  ``steady_state_error_max``, ``tracking_error_max`` (angle units),
  ``sigma_error_max`` (rad), ``torque_max``; without any of them a run passes
  when it does not diverge and settles;
* ``override`` (run gains that violate their condition, marked as outside the
  guarantee), ``title``, ``seed_note`` (the seed's observation, quoted in the
  report);
* ``require_checked`` (true: the simulate stage refuses to run unless
  ``robocert check`` confirms every proof of the folder's certificate, as
  ``robocert simulate --require-checked``; read by :mod:`robocert.pipeline.simulate`).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from robocert.budget import check_simulation
from robocert.certifier import controllers as ctl
from robocert.certifier.domain_spec import DomainSpec
from robocert.certifier.verification_result import Specification
from robocert.certifier.verification_setup import (
    Setup,
    check_condition,
    condition_inputs,
    recheck_domain_certificate,
    reference_checks,
    unmodelled_terms,
)
from robocert.dynamics.references import (
    Reference,
    SampledReference,
    SetPoint,
    SetPointSchedule,
    Sinusoid,
)
from robocert.dynamics.sigma_schedule import SigmaSchedule
from robocert.dynamics.signals import Measurement
from robocert.errors import CertificateError, SimulationError, StageFileError
from robocert.io import read_stage_json
from robocert.provenance import StageDoc, check_source

__all__ = ["SIMULATE_KEYS", "setup_from_task", "read_stage", "read_certificate",
           "check_plan_source", "load_trajectory"]


#: the keys of [simulate]
SIMULATE_KEYS = (
    "controller", "Kp", "Kv", "Kd", "delta", "adaptation", "p0_scale", "gamma", "lambda",
    "theta0", "theta_error0", "K_min", "tau_max", "u_offset", "f_s", "T_i", "m",
    "sigma_mode", "t_end", "q0", "dq0", "q_d", "hold", "amplitude", "omega", "phase",
    "offset", "trajectory", "angle_unit", "encoder_cpr", "velocity", "cutoff", "viscous",
    "coulomb", "coulomb_smoothing", "torque_limit", "integrator", "substeps", "tol",
    "record_dt", "divergence_limit", "settle_tol", "settling_time_max",
    "steady_state_error_max", "tracking_error_max", "sigma_error_max", "torque_max",
    "override", "title", "seed_note", "max_steps", "require_checked",
)

#: the note of a bound when the output folder holds no certificate
NO_CERTIFICATE_IN_FOLDER = "no certificate.json in the output folder (run robocert certify)"


# ------------------------------------------------------------------------------ parsing
def _angles(r: Any, key: str, n: int, scale: float) -> np.ndarray:
    if isinstance(r.table.get(key), list):
        vals = r.vector(key, (1, n))
    else:
        vals = np.array([r.number(key)])
    return np.broadcast_to(vals * scale, (n,)).copy()


def _reference(r: Any, task: Any, n: int, scale: float,
               dest: Path) -> tuple[Reference, StageDoc | None]:
    """The reference of [simulate] and, for the folder's trajectory.npz, its plan.json."""
    val = r.table.get("q_d", "trajectory")
    if isinstance(val, list) and val and all(isinstance(v, list) for v in val):
        pts = []
        for i, row in enumerate(val):
            if len(row) != n or not all(isinstance(x, int | float) and not isinstance(x, bool)
                                        for x in row):
                raise r.fail("q_d", f"set point {i + 1} must be {n} numbers, got {row!r}")
            pts.append(np.asarray(row, dtype=float) * scale)
        return SetPointSchedule(np.array(pts), r.number("hold", positive=True)), None
    if isinstance(val, list | int | float) and not isinstance(val, bool):
        return SetPoint(_angles(r, "q_d", n, scale)), None
    if val == "sin":
        return Sinusoid(_angles(r, "amplitude", n, scale) if r.has("amplitude") else 1.0,
                        r.number("omega", 1.0), r.number("phase", 0.0),
                        _angles(r, "offset", n, scale) if r.has("offset") else 0.0,
                        n=n), None
    if val == "trajectory":
        return _trajectory(r, task, n, dest)
    raise r.fail("q_d", f"expected a set point list, a list of set points, \"sin\" or "
                        f"\"trajectory\", got {val!r}")


def _trajectory(r: Any, task: Any, n: int, dest: Path) -> tuple[Reference, StageDoc | None]:
    """The reference of ``q_d = "trajectory"`` and, for the output folder's trajectory.npz,
    its plan.json (digest checked: it names the npz's SHA-256, so the file flown is the
    one planned; source checked against the task)."""
    plan = None
    if r.has("trajectory"):
        base = task.path.parent if getattr(task, "path", None) else Path(".")
        path = (base / r.string("trajectory")).resolve()
        if not path.is_file():
            raise r.fail("trajectory", f"trajectory file {path} not found (run `robocert "
                                       "plan` first or give q_d)")
    else:
        path = dest / "trajectory.npz"
        plan_path = dest / "plan.json"
        if not path.is_file():
            raise r.fail("q_d", f"trajectory file {path} not found (run `robocert plan` first "
                                "or give q_d)")
        # The folder's trajectory must have been planned for this task's robot.
        if not plan_path.is_file():
            raise CertificateError(f"{path}: no plan.json beside it, so it cannot be "
                                   f"matched to {task.robot_path}; run robocert plan "
                                   "into this folder again")
        plan = read_stage(plan_path, "plan")
        files = plan.section("digest").lookup("files", {})
        if not isinstance(files, dict) or path.name not in files:
            raise plan.fail("digest.files", f"does not name {path.name}, so the trajectory "
                                            "flown cannot be matched to the plan; run "
                                            "robocert plan again")
        check_plan_source(plan, task, plan_path)
    ref = load_trajectory(path, n, stage_file=plan is not None, reader=r)
    return ref, plan


def load_trajectory(path: Path, n: int, *, stage_file: bool = False,
                    reader: Any = None) -> SampledReference:
    """``path`` (t, q, dq, ddq and optionally q_full) as a reference, or an error naming it.

    A file that is not a readable npz (truncated, not a zip), misses an array, has
    arrays of the wrong shape or non-finite entries, or has another number of joints
    than the robot is refused: :class:`StageFileError` for a stage's own file
    (``stage_file``), else the task's field ``trajectory`` (``reader``).
    """
    def fail(reason: str) -> Exception:
        if stage_file or reader is None:
            return StageFileError(path, "", "", f"{reason}; run robocert plan again")
        return reader.fail("trajectory", f"{path}: {reason}")

    try:
        ref = SampledReference.from_npz(path)
    except SimulationError as exc:
        raise fail(str(exc).replace(f"{path}: ", "")) from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise fail(f"not a readable trajectory file ({type(exc).__name__}: {exc})") from None
    arrays = [ref.t, ref.q, ref.dq, ref.ddq] + ([] if ref.q_full is None else [ref.q_full])
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise fail("holds non-finite numbers")
    if ref.n != n:
        raise fail(f"has {ref.n} joints, the robot {n}")
    return ref


def read_stage(path: Path, stage: str) -> StageDoc:
    """:func:`robocert.io.read_stage_json` of ``path``, its hint naming ``robocert stage``."""
    try:
        return read_stage_json(path)
    except StageFileError as exc:
        reason = exc.reason
        for hint in ("run the stage that writes it again", "run that stage again",
                     "run the stage again"):
            reason = reason.replace(hint, f"run robocert {stage} again")
        raise StageFileError(exc.file, exc.item, exc.field, reason) from None


def _source_types(doc: StageDoc) -> None:
    """Refuse a ``source`` block whose fields have the wrong type (naming the field)."""
    if "source" not in doc:
        return
    src = doc.section("source")
    for key in ("robot_sha256", "settings_sha256"):
        src.string(key)
    sections = src.lookup("sections", None)
    if sections is not None and not (isinstance(sections, list)
                                     and all(isinstance(x, str) for x in sections)):
        raise src.fail("sections", f"expected a list of section names, got {sections!r}")


def check_plan_source(plan: StageDoc, task: Any, path: Path) -> None:
    """Raise unless plan.json was planned for this task's robot file and settings.

    Raises:
        CertificateError: no ``source`` block, another robot file or other settings; the
            message says to run ``robocert plan`` again.
    """
    _source_types(plan)
    try:
        check_source(plan, task, path)
    except CertificateError as exc:
        text = str(exc).replace("was computed with", "was planned with").replace(
            "use another --out folder or certify again",
            "run robocert plan into this folder again (or use another --out folder)").replace(
            "run robocert certify into this folder again", "run robocert plan into this "
                                                           "folder again")
        raise CertificateError(text) from None


def read_certificate(dest: Path, task: Any, robot: Any) -> dict[str, Any] | None:
    """certificate.json of the output folder (digest and manifest checked), refused
    unless it was computed for the robot and [certify]/[domain] settings of ``task``
    (:mod:`robocert.provenance`); a domain certificate's derived numbers are recomputed
    (:func:`~robocert.certifier.verification_setup.recheck_domain_certificate`)."""
    path = dest / "certificate.json"
    if not path.is_file():
        return None
    doc = read_stage(path, "certify")
    _source_types(doc)
    check_source(doc, task, path)
    if doc.get("kind") == "parallel":
        spec = DomainSpec.from_task(task, robot) if task.has("domain") else None
        return recheck_domain_certificate(doc, path, spec)
    return dict(doc)


def _plan_speed(plan: StageDoc | None, ref: Reference) -> float | None:
    """The planner's proven bound of max ||qdot_d|| (plan.json), when the reference is the
    trajectory.npz that ``robocert plan`` wrote next to it (digest and source checked).

    Not a bound, and refused, when it is below what the trajectory itself reaches at its
    samples (its ``dq`` or the slopes between its positions); not used when the plan
    was not verified."""
    if plan is None or not plan.boolean("verified", False):
        return None
    bound = plan.optional_number("qdot_norm_max", nonnegative=True)
    if bound is None or not isinstance(ref, SampledReference):
        return bound
    slopes = np.linalg.norm(np.diff(ref.q, axis=0), axis=1) / np.diff(ref.t)
    reached = float(max(np.max(np.linalg.norm(ref.dq, axis=1)), np.max(slopes)))
    if bound < reached * (1.0 - 1e-6):
        raise plan.fail("qdot_norm_max", f"{bound!r} rad/s is below {reached:.6g} rad/s, "
                                         "which trajectory.npz reaches at its samples, so it "
                                         "is not a bound; run robocert plan again")
    return bound


def _plan_speed_map(plan: StageDoc | None, planned: float | None) -> dict[str, Any] | None:
    """What the condition reads of plan.json's ``speed_map`` block (f_i, speed_margin and
    every piece's cell, v_bound, qdot_norm_max, t_start and t_end; types checked, fields
    named), when
    the plan's proven bound is used (:func:`_plan_speed`) and it was planned with a map."""
    if plan is None or planned is None or plan.get("speed_map") is None:
        return None
    block = plan.section("speed_map")
    pieces = block.lookup("pieces")
    if not isinstance(pieces, list) or not pieces:
        raise block.fail("pieces", "expected a non-empty list; run robocert plan again")
    out = []
    for i, raw in enumerate(pieces):
        if not isinstance(raw, dict):
            raise block.fail(f"pieces[{i}]", "expected an object; run robocert plan again")
        piece = StageDoc(raw, plan.path, f"speed_map.pieces[{i}]")
        bound = piece.optional_number("v_bound", nonnegative=True)     # null: no bound
        out.append({"cell": piece.integer("cell", minimum=-1),
                    "v_bound": math.inf if bound is None else bound,
                    "qdot_norm_max": piece.number("qdot_norm_max", nonnegative=True),
                    "t_start": piece.number("t_start"), "t_end": piece.number("t_end")})
    return {"f_i": block.number("f_i", positive=True),
            "speed_margin": block.number("speed_margin", nonnegative=True), "pieces": out}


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


def _controller(r: Any, robot: Any, name: str, n: int) -> ctl.Controller:
    """The controller ``name`` with the gains of [simulate] (validated, naming the field)."""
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
    return controller


def _sampling(r: Any, closed: bool) -> tuple[float | None, SigmaSchedule | None]:
    """f_s (None: analog) and, for closed chains, the real-time sigma schedule."""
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
    return f_s, sigma


def setup_from_task(robot: Any, task: Any, dest_dir: Path) -> Setup:
    """Parse ``[simulate]`` of ``task`` for ``robot`` and check the controller's condition.

    Gains are validated here (finite; positive definite where the law needs it), so a bad
    value names the task file (or ``--set``), ``[simulate]`` and the field. The condition
    uses bounds of ``dest_dir/certificate.json`` only when that certificate was computed
    for this robot and settings; a bound that is not proven (the sampled beta of a closed
    chain, a domain certificate with c1 or c2 unproven) leaves the run not certified.
    For inverse dynamics on a closed chain with a domain certificate, the reference is
    checked against it at the simulator's samples (``Setup.reference_checks``).

    Raises:
        TaskFileError: a key is unknown, missing or invalid.
        StageFileError: a file of ``dest_dir`` (certificate.json, plan.json,
            trajectory.npz) is edited, damaged, not the committed one, or contradicts
            its own numbers; the message names the file, the field and the stage to run.
        CertificateError: certificate.json or plan.json of ``dest_dir`` belongs to another
            robot or other settings.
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
    ref, plan = _reference(r, task, n, scale, dest)
    t0_ref = ref.at(np.zeros(1))
    q0 = _angles(r, "q0", n, scale) if r.has("q0") else t0_ref[0][0]
    dq0 = _angles(r, "dq0", n, scale) if r.has("dq0") else t0_ref[1][0]
    t_default = float(ref.t[-1]) + 0.1 if isinstance(ref, SampledReference) else None
    t_end = r.number("t_end", t_default, positive=True)
    cert = read_certificate(dest, task, robot)
    controller = _controller(r, robot, name, n)
    f_s, sigma = _sampling(r, closed)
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
    # the run's size, estimated and refused above [simulate] max_steps before it starts
    opts["max_steps"] = check_simulation(
        r, t_end, f_s, opts["record_dt"], robot.n + getattr(robot, "n_full", robot.n),
        opts["integrator"], opts["substeps"])
    planned = _plan_speed(plan, ref) if name == "inverse_dynamics" and closed else None
    inputs = condition_inputs(robot, controller, ref, q0, t_end, cert, sigma,
                              planned_qdot_peak=planned,
                              certificate_path=dest / "certificate.json",
                              no_certificate=NO_CERTIFICATE_IN_FOLDER,
                              planned_speed_map=_plan_speed_map(plan, planned),
                              unmodelled=unmodelled_terms(robot, opts))
    override = r.boolean("override", False)
    guarantee = check_condition(controller, inputs, override)
    checks = {} if inputs.qdot_limit is None or sigma is None or f_s is None else \
        reference_checks(robot, ref, t_end, f_s, cert or {}, sigma.T_i, m=sigma.m)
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
                 qdot_limit=inputs.qdot_limit, reference_checks=checks,
                 speed_map=inputs.speed_map, speed_map_restarts=inputs.speed_map_restarts)


def _scaled(r: Any, key: str, scale: float) -> float | None:
    val = r.optional_number(key, positive=True)
    return None if val is None else val * scale
