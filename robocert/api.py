"""The Python API: certify, plan and simulate a robot without task files or folders.

Four thin entry functions over the library, each taking and returning typed
objects (the same objects the pipeline stages write as JSON):

* :func:`certify` -- a serial robot's classes and proven bounds
  (:class:`~robocert.certifier.serial_certificate.SerialCertificate`), or a
  closed chain's domain certificate on a box D'
  (:class:`~robocert.certifier.domain_certificate.DomainCertificate`);
* :func:`plan` -- a trajectory timed under the certified speed bound and
  verified in continuous time (:class:`~robocert.planner.plan_result.PlanResult`),
  along a given path or, from a start to a goal configuration, along a free path
  the planner chooses;
* :func:`simulate` -- a controller run in closed loop against a plan or any
  reference, judged against its certified condition
  (:class:`~robocert.certifier.verification_result.Verification`);
* :func:`save` -- a result written as the stage file users know
  (``certificate.json``, ``plan.json`` + ``trajectory.npz``, ``simulation.json``),
  with its digest, committed all at once.

Example (the RPDR circle of section 5.7 of the Gunawardana thesis)::

    import numpy as np
    import robocert
    from robocert.planner.paths import circle

    robot = robocert.load_robot("examples/robots/rpdr.toml")
    deg = np.radians
    cert = robocert.certify(robot, domain=robocert.DomainSpec(
        lower=deg([-30, 150, 95, -151]), upper=deg([30, 210, 151, -95]),
        e=5e-4, qdot_max=6.0))
    ...
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from robocert.certifier.bounds import BoundOptions
from robocert.certifier.controllers import Controller
from robocert.certifier.domain import certify_domain
from robocert.certifier.domain_certificate import DomainCertificate
from robocert.certifier.domain_spec import DomainSpec
from robocert.certifier.serial_certificate import SerialCertificate, certify_serial
from robocert.certifier.verification import verify
from robocert.certifier.verification_result import Verification
from robocert.dynamics import load_robot
from robocert.dynamics.closed import ClosedChainRobot
from robocert.dynamics.references import Reference, SampledReference
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError, ModelError, PlanningError
from robocert.io import output_dir, write_stage_json
from robocert.planner import PlanResult
from robocert.planner import plan as _plan
from robocert.planner.optimal_result import OptimalRequest

__all__ = ["certify", "plan", "simulate", "save", "load_robot", "DomainSpec", "BoundOptions"]

Certificate = SerialCertificate | DomainCertificate


def certify(robot: Any, *, domain: DomainSpec | None = None,
            options: BoundOptions | None = None, c_threshold: float = 1000.0,
            progress: Any = None) -> Certificate:
    """Certify ``robot``: proven bounds of a serial robot, or the domain D' of a closed chain.

    Args:
        robot: from :func:`robocert.load_robot`.
        domain: for a closed chain, the box D' and the iteration's settings (required).
        options: for a serial robot, the bound settings (default :class:`BoundOptions`).
        c_threshold: for a serial robot, the size a class witness must exceed.
        progress: for a serial robot, a callback ``(done, total, note)``.

    Raises:
        CertificateError: a closed chain without ``domain``, or options of the wrong kind.
        ModelError: a robot that is neither serial nor a closed chain.
    """
    if isinstance(robot, ClosedChainRobot):
        if domain is None:
            raise CertificateError(
                f"{robot.name}: a closed-chain robot is certified on a box D': pass "
                "domain=DomainSpec(lower=..., upper=..., e=..., qdot_max=... or Ti=...)")
        if options is not None:
            raise CertificateError(f"{robot.name}: BoundOptions are for serial robots; "
                                   "a closed chain's settings are in its DomainSpec")
        return certify_domain(robot, domain)
    if isinstance(robot, SerialRobot):
        if domain is not None:
            raise CertificateError(f"{robot.name}: a serial robot has no domain D' to "
                                   "certify; its bounds hold on the whole joint space "
                                   "(or its joint limits)")
        return certify_serial(robot, options, c_threshold=c_threshold, progress=progress)
    raise ModelError(f"{getattr(robot, 'name', robot)!s}: certify handles serial and "
                     f"closed-chain robots, not a {type(robot).__name__}")


#: Keywords of :func:`plan` that shape a free path (the others go to the planner).
_FREE_PATH_OPTIONS = ("via", "keep_out", "intervals", "clustering", "tool", "domain_margin")


def plan(robot: Any, path_or_start: Any, goal: Any = None, *, certificate: Any = None,
         **options: Any) -> PlanResult:
    """A trajectory under the certified bounds, verified in continuous time
    (:func:`robocert.planner.plan`): ``path_or_start`` timed along a given path, or with
    ``goal`` a free path from a start to a goal configuration chosen by the planner
    (direct collocation, :func:`robocert.planner.optimal.optimal_trajectory`).

    Args:
        robot: the robot.
        path_or_start: a joint path (:mod:`robocert.planner.paths`; a Cartesian path is
            mapped to one by :class:`robocert.planner.ik.ClosedChainIK`) or legs in
            order; or, with ``goal``, the start configuration (actuated joints, rad / m).
        goal: the goal configuration (rad / m) of a free path; None to time a path.
        certificate: the closed chain's :class:`DomainCertificate` (or its dict).
        options: further keywords of :func:`robocert.planner.plan` (``f_i``,
            ``v_max``, ``mode``, ``duration``, ``limits``, ...); for a free path also
            ``via`` (configurations passed at free times, rad / m), ``keep_out``
            (end-effector boxes (lower, upper), m), ``intervals`` (collocation
            intervals, default 40), ``clustering``, ``tool``, ``domain_margin``
            (:class:`~robocert.planner.optimal_result.OptimalRequest`).

    Returns:
        The plan; for a free path an
        :class:`~robocert.planner.optimal_result.OptimalPlanResult` (plan.json gets
        ``method`` "optimal" and the solver's report).

    Raises:
        PlanningError: see :func:`robocert.planner.plan`; free-path options without
            ``goal``.
    """
    free = {k: options.pop(k) for k in _FREE_PATH_OPTIONS if k in options}
    if goal is None:
        if free:
            raise PlanningError(f"{', '.join(free)}: only for a free path (pass a start "
                                "and a goal configuration)", constraint=next(iter(free)))
        return _plan(robot, path_or_start, certificate=certificate, **options)
    n = robot.n
    start = np.asarray(path_or_start, dtype=float).reshape(-1)
    end = np.asarray(goal, dtype=float).reshape(-1)
    for name, q in (("start", start), ("goal", end)):
        if q.shape != (n,) or not np.all(np.isfinite(q)):
            raise PlanningError(f"{name} must be {n} finite numbers (rad / m), got "
                                f"{q.tolist()}", constraint=name)
    via = np.asarray(free.pop("via", np.zeros((0, n))), dtype=float).reshape(-1, n)
    request = OptimalRequest(start, end, via, tuple(free.pop("keep_out", ())),
                             int(free.pop("intervals", 40)), **free)
    return _plan(robot, request, certificate=certificate, **options)


def simulate(robot: Any, controller: Controller, reference: PlanResult | Reference, *,
             certificate: Any = None, **options: Any) -> Verification:
    """Run ``controller`` in closed loop along ``reference`` and judge it.

    Args:
        robot: the robot.
        controller: a law of :mod:`robocert.certifier.controllers`.
        reference: a :class:`PlanResult` (its trajectory is flown, and the proven
            bound of ||qdot|| of a verified plan is used by eq. 5.23) or any
            :class:`~robocert.dynamics.references.Reference`.
        certificate: the certificate whose bounds the controller's condition uses
            (an object with ``to_dict()`` or its dict).
        options: further keywords of :func:`robocert.certifier.verification.verify`.

    Raises:
        CertificateError: a plan read back from a file, without its trajectory.
    """
    if isinstance(reference, PlanResult):
        if reference.trajectory is None:
            raise CertificateError("the plan has no trajectory (read back from plan.json "
                                   "alone): load trajectory.npz or plan again")
        if reference.verified and math.isfinite(reference.qdot_norm_max):
            options.setdefault("planned_qdot_peak", reference.qdot_norm_max)
        reference = SampledReference.from_trajectory(reference.trajectory)
    cert = certificate.to_dict() if hasattr(certificate, "to_dict") else certificate
    return verify(robot, controller, reference, certificate=cert, **options)


def save(result: Certificate | PlanResult | Verification, folder: str | Path) -> Path:
    """Write ``result`` into ``folder`` as its stage file, with its digest; returns the file.

    A certificate becomes ``certificate.json``; a plan ``plan.json`` with
    ``trajectory.npz`` (and ``trajectory.csv``); a verification ``simulation.json``.
    The files appear together or not at all (:func:`robocert.io.output_dir`).
    """
    folder = Path(folder)
    if isinstance(result, SerialCertificate | DomainCertificate):
        with output_dir(folder, stage="certify") as stage:
            write_stage_json(stage / "certificate.json", result.to_dict())
        return folder / "certificate.json"
    if isinstance(result, PlanResult):
        with output_dir(folder, stage="plan") as stage:
            files: list[str] = []
            if result.trajectory is not None:
                result.trajectory.save_npz(stage / "trajectory.npz")
                result.trajectory.save_csv(stage / "trajectory.csv")
                files = ["trajectory.npz", "trajectory.csv"]
            write_stage_json(stage / "plan.json", result.to_dict(), files=files)
        return folder / "plan.json"
    if isinstance(result, Verification):
        with output_dir(folder, stage="simulate") as stage:
            write_stage_json(stage / "simulation.json", result.to_dict())
        return folder / "simulation.json"
    raise TypeError(f"save() takes a certificate, a plan or a verification, "
                    f"not a {type(result).__name__}")
