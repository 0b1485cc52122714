"""What a verification run needs, and the controller's certified condition before it.

:class:`Setup` holds the robot, the controller, the reference, the simulator
settings and the guarantee checked before the run. :func:`condition_inputs`
gathers the numbers a controller's condition compares from a certificate dict
(beta, sigma1, sigma2, gamma of a serial certificate; r, m, Ti_max of a domain
certificate, :func:`robocert.certifier.domain.realtime_constants`) and the
reference, and :func:`unmodelled_terms` what the simulated loop has beyond the
laws' model D, C, g (friction, a torque limit, sensor effects), which a law that
assumes the exact model must not ignore; :func:`check_condition` evaluates the
condition and refuses gains that violate it unless overridden.

Numbers read back from a certificate are not trusted as written where they can be
recomputed: :func:`recheck_domain_certificate` recomputes r', r, m, Ti_max and the
``restart`` block of a domain certificate from c1, c2, zeta1 and e (eqs. 5.16, 5.19,
5.23, 5.24, :mod:`robocert.certifier.realtime_radii`) and refuses a file stating other
values; :func:`reference_checks` checks the reference a closed chain actually flies
(in D', slow enough) against the certificate (Theorems 5.1-5.2). A certificate with a
``speed_map`` block has every cell's radii recomputed from its c1(K), c2(K) as well, and
the reference is checked against the local bound L(q) / T_i of Theorem 5.2K
(:mod:`robocert.certifier.speed_map_checks`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier import controllers as ctl
from robocert.certifier.domain import realtime_constants
from robocert.certifier.exact_compare import (
    box_distance_lower,
    margin_upper,
    product_at_most,
    quotient_down,
)
from robocert.certifier.gains import certified_value
from robocert.certifier.realtime_radii import (
    frequency_min,
    iterations,
    period_and_speed,
    radii,
    restart_radii,
)
from robocert.certifier.speed_map_checks import (
    RECHECK_RTOL,
    REFERENCE_IN_DOMAIN,
    REFERENCE_SPEED,
    SPEED_MAP_ITERATIONS,
    certificate_speed_map,
    map_reference_checks,
    recheck_speed_map,
)
from robocert.certifier.speed_map_checks import same_number as _same
from robocert.certifier.speed_map_result import SpeedMap
from robocert.certifier.verification_map import map_speed_along
from robocert.certifier.verification_result import Check, Specification
from robocert.dynamics.plant_ode import _link_friction
from robocert.dynamics.references import Reference, SampledReference, SetPointSchedule
from robocert.dynamics.sigma import newton
from robocert.dynamics.sigma_schedule import SigmaSchedule
from robocert.errors import CertificateError, SimulationError, StageFileError
from robocert.io import to_jsonable
from robocert.provenance import StageDoc

__all__ = ["Setup", "ConditionInputs", "sampled_beta", "unmodelled_terms", "condition_inputs",
           "check_condition",
           "recheck_domain_certificate", "reference_checks", "certificate_speed_map",
           "REFERENCE_IN_DOMAIN", "REFERENCE_SPEED", "SPEED_MAP_ITERATIONS",
           "PLANNED_SPEED_SOURCE", "NO_CERTIFICATE"]

#: how the planner's proven speed bound is named in the condition of eq. 5.23
PLANNED_SPEED_SOURCE = "the planner's proven bound qdot_norm_max (plan.json)"
#: the note of a bound when no certificate is given
NO_CERTIFICATE = "no certificate given (run robocert certify)"


@dataclass
class Setup:
    """Everything a verification run needs, parsed from a task (or built in Python).

    ``qdot_limit`` (rad/s): r / T_i of the domain certificate when the guarantee rests on
    Theorem 5.2, rounded down to a float (so a float speed is at most it exactly when it
    is at most the exact r / T_i); the simulated ||qdot|| is checked against it after the
    run (eq. 5.23), with no slack.
    ``reference_checks``: checks of the reference against the certificate made before
    the run (:func:`reference_checks`, kind ``guarantee``); one that fails puts the run
    outside the guarantee.
    ``speed_map``: the certificate's speed map, when it has one; the simulated ||qdot|| is
    then checked against L(q) / T_i at the flown state instead (``speed_map_restarts``:
    with the radii of restarts from the previous iterate).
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
    reference_checks: dict[str, Check] = field(default_factory=dict)
    speed_map: SpeedMap | None = None
    speed_map_restarts: bool = False


@dataclass
class ConditionInputs:
    """The numbers a controller's condition compares (keyword arguments of
    :meth:`robocert.certifier.controllers.Controller.guarantee`), a note on where they
    come from, and r / T_i for the check after the run (None when not applicable); with
    a speed map, the map and whether its restart radii apply (the check after the run
    then uses L(q) / T_i)."""

    bounds: dict[str, Any]
    note: str = ""
    qdot_limit: float | None = None
    speed_map: SpeedMap | None = None
    speed_map_restarts: bool = False


def _bound(cert: dict[str, Any] | None, name: str, missing: str = NO_CERTIFICATE,
           path: str | Path = "certificate.json") -> tuple[float | None, str]:
    """(value, note) of a proven, global bound of ``cert``; (None, why) otherwise.

    Raises:
        StageFileError: the bound contradicts itself
            (:func:`robocert.certifier.gains.check_bound_consistent`).
    """
    if cert is None:
        return None, missing
    try:
        return (certified_value(cert, name, path=path),
                f"{name} from certificate.json (proven, global)")
    except CertificateError as exc:
        return None, str(exc)


#: Angles of the grid on which a serial certificate's beta is compared with ||dg/dq||.
BETA_CHECK_ANGLES = (0.0, 0.5 * np.pi, np.pi, -0.5 * np.pi)
#: At most this many grid points are evaluated (a seeded subset of larger grids).
BETA_CHECK_POINTS = 256


def _beta_attained_here(robot: Any, cert: dict[str, Any], beta: float,
                        path: str | Path) -> None:
    """Refuse a beta below ||dg/dq||_2 of this robot at a point of the grid
    :data:`BETA_CHECK_ANGLES` ^ n (at most :data:`BETA_CHECK_POINTS` of them) or at the
    certificate's witness: whatever the file says, a global beta bounds that norm
    everywhere, so these evaluations are lower bounds it must reach."""
    n = int(robot.n)
    grid = np.array(np.meshgrid(*[BETA_CHECK_ANGLES] * n, indexing="ij")).reshape(n, -1).T
    if len(grid) > BETA_CHECK_POINTS:
        pick = np.random.default_rng(0).choice(len(grid), BETA_CHECK_POINTS, replace=False)
        grid = grid[np.sort(pick)]
    points = list(grid)
    witness = (cert.get("bounds", {}).get("beta") or {}).get("witness")
    if isinstance(witness, list) and len(witness) == n and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in witness):
        points.append(np.asarray(witness, dtype=float))
    norms = [float(np.linalg.norm(np.asarray(robot.dg(q), dtype=float).reshape(n, n), 2))
             for q in points]
    k = int(np.argmax(norms))
    here, q = norms[k], points[k]
    if beta < here * (1.0 - 1e-9):
        raise StageFileError(
            path, "", "bounds.beta.value",
            f"{beta!r} is below ||dg/dq|| = {here:.6g} of "
            f"{getattr(robot, 'name', 'the robot')} at q = {np.round(q, 6).tolist()}, "
            "so it is not a bound on it; certify again")


def sampled_beta(robot: Any, points: np.ndarray, grid: int = 15) -> float:
    """max ||dg/dq||_2 of a closed chain's reduced gravity on a grid of the box spanned by
    ``points`` (rad): an attained value (a lower estimate of the bound), not a proof."""
    qf = ca.SX.sym("qf", robot.n_full)
    dg = ca.Function("dg_red", [qf], [ca.jacobian(robot.sym.g(qf), qf) @ robot.sym.rho(qf)])
    lo, hi = points.min(axis=0), points.max(axis=0)
    axes = [np.linspace(a, b, grid if b > a else 1) for a, b in zip(lo, hi, strict=True)]
    best, prev = 0.0, None
    for q in np.array(np.meshgrid(*axes, indexing="ij")).reshape(robot.n, -1).T:
        prev = robot.sigma(q).q_full if prev is None else newton(robot, q, prev).q_full
        best = max(best, float(np.linalg.norm(np.asarray(dg(prev)), 2)))
    return best


def _joint_labels(robot: Any, count: int) -> list[str]:
    """How the free-system joints are named in messages: joint i (link) of a serial robot,
    q'_i (link) of a closed chain (q' order), joint i of a plant without a file."""
    desc = getattr(robot, "desc", None)
    if hasattr(robot, "n_full"):
        return [f"q'_{i + 1} ({desc.chains[c].links[j].name})"
                for i, (c, j) in enumerate(desc.full_index)]
    if desc is not None:
        return [f"joint {i + 1} ({lk.name})" for i, lk in enumerate(desc.links)]
    return [f"joint {i + 1}" for i in range(count)]


def _per_joint(vals: np.ndarray, labels: list[str], unit: str) -> str:
    return ", ".join(f"{float(vals[i]):g} {unit} at {labels[i]}" for i in np.flatnonzero(vals))


def unmodelled_terms(robot: Any, options: Mapping[str, Any]) -> ctl.Unmodelled:
    """What the loop simulated with ``options`` (keywords of
    :func:`robocert.dynamics.simulate.simulate`) has beyond the laws' model D, C, g:

    * friction of the plant, F_v qdot' + F_c tanh(qdot' / v_s) over every free-system
      joint: the robot file's coefficients, those of the actuated joints replaced by
      ``viscous`` / ``coulomb`` when given (as :func:`robocert.dynamics.plant_ode.plant_model`
      builds the plant);
    * ``torque_limit`` (|u_i| clipped: the torque applied is not the law's when it binds);
    * the ``measurement``: encoder quantisation, velocity from filtered differentiation.

    Raises:
        SimulationError: a friction coefficient is negative.
    """
    n = int(robot.n)
    fv, fc = _link_friction(robot)
    for arr, key in ((fv, "viscous"), (fc, "coulomb")):
        if options.get(key) is not None:
            arr[:n] = np.broadcast_to(np.asarray(options[key], dtype=float), (n,))
            if np.any(arr < 0.0):
                raise SimulationError(f"{key} friction must be >= 0, got {arr[:n].tolist()}")
    labels = _joint_labels(robot, fv.size)
    terms: list[str] = []
    values: dict[str, Any] = {}
    for arr, key, what, unit in ((fv, "viscous", "viscous friction F_v", "N m s/rad"),
                                 (fc, "coulomb", "Coulomb friction F_c", "N m")):
        if np.any(arr != 0.0):
            terms.append(f"{what} = {_per_joint(arr, labels, unit)}")
            values[key] = arr.copy()
    limit = options.get("torque_limit")
    if limit is not None:
        values["torque_limit"] = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
        terms.append("a torque limit |u_i| <= " + ", ".join(
            f"{v:g}" for v in values["torque_limit"]) + " (N m, or V for a motor)")
    meas = options.get("measurement")
    if meas is not None and meas.encoder_cpr is not None:
        values["encoder_cpr"] = int(meas.encoder_cpr)
        terms.append(f"encoder quantisation ({meas.encoder_cpr} counts/rev)")
    if meas is not None and meas.velocity == "filtered":
        values["cutoff"] = float(meas.cutoff)
        terms.append(f"velocity from filtered differentiation (cutoff {meas.cutoff:g} Hz)")
    return ctl.Unmodelled(tuple(terms), values)


def condition_inputs(robot: Any, controller: ctl.Controller, reference: Reference,
                     q0: np.ndarray, t_end: float, certificate: dict[str, Any] | None = None,
                     sigma: SigmaSchedule | None = None, *,
                     planned_qdot_peak: float | None = None,
                     certificate_path: str | Path = "certificate.json",
                     no_certificate: str = NO_CERTIFICATE,
                     planned_speed_map: dict[str, Any] | None = None,
                     unmodelled: ctl.Unmodelled | None = None) -> ConditionInputs:
    """The inputs of ``controller``'s certified condition for a run of ``reference``.

    * PD with gravity compensation, PD plus computed feedforward, Tomei: beta (and
      sigma1, sigma2, gamma for Tomei) of ``certificate`` when proven and global; for a
      closed chain without a serial certificate, beta attained on a grid of the box
      spanned by q0 and the reference (:func:`sampled_beta`, marked not proven).
    * Inverse dynamics on a closed chain: T_i and m of ``sigma``, the domain certificate
      (``certificate`` when its ``kind`` is ``parallel``), the reference's peak speed
      (``planned_qdot_peak``, the planner's proven bound, when given; else the reference
      sampled at 2001 instants), and r / T_i for the check after the run. With a speed
      map in the certificate, the condition takes the map itself (Theorem 5.2K): the
      reference's pieces against their radii R(K) and the m(K) of the cells holding it
      (:func:`~robocert.certifier.verification_map.map_speed_along`), from the plan's
      per-stretch bounds (``planned_speed_map``) or the sampled reference; ``qdot_peak``
      is then the largest speed of those pieces.

    Args:
        certificate_path: where ``certificate`` was read from (messages).
        no_certificate: the note of a bound when ``certificate`` is None.
        planned_speed_map: the ``speed_map`` block of plan.json, when the reference is
            the trajectory planned with the certificate's map.
        unmodelled: what the simulated loop has beyond the law's model
            (:func:`unmodelled_terms`), for the conditions that assume the exact model.

    Raises:
        CertificateError: the domain certificate's r, m or Ti_max are unusable.
    """
    name = controller.name
    closed = hasattr(robot, "n_full")
    cert = certificate
    bounds: dict[str, Any] = {} if unmodelled is None else {"unmodelled": unmodelled}
    note = ""
    if name in ("pd_gravity", "pd_feedforward", "tomei"):
        if closed and (cert is None or "bounds" not in cert):
            pts = reference.at(np.linspace(0.0, t_end, 50))[0] if not isinstance(
                reference, SetPointSchedule) else reference.points
            beta = sampled_beta(robot, np.vstack([pts, q0]))
            bounds.update(beta=beta, beta_proven=False)
            note = ("beta attained on a grid of the box spanned by q0 and the set points "
                    "(a lower estimate, not proven)")
        else:
            bounds["beta"], note = _bound(cert, "beta", no_certificate, certificate_path)
            if bounds["beta"] is not None and hasattr(robot, "dg") and not closed:
                _beta_attained_here(robot, cert, float(bounds["beta"]), certificate_path)
        if name == "tomei":
            for b in ("sigma1", "sigma2", "gamma"):
                bounds[b] = _bound(cert, b, no_certificate, certificate_path)[0]
    qdot_limit = None
    smap, restarts = None, False
    if name == "inverse_dynamics" and closed:
        dom = cert if cert is not None and cert.get("kind") == "parallel" else None
        smap = certificate_speed_map(dom, certificate_path)
        peak = planned_qdot_peak
        if smap is not None:
            restarts = realtime_constants(dom, certificate_path)[3]
            along = map_speed_along(smap, restarts, reference, t_end,
                                    planned_speed_map if planned_qdot_peak is not None
                                    else None)
            bounds["speed_along"] = along
            peak, source = along.peak, along.source
        elif peak is not None:
            source = PLANNED_SPEED_SOURCE
        else:
            dqd = reference.at(np.linspace(0.0, t_end, 2001))[1]
            peak = float(np.max(np.linalg.norm(dqd, axis=1)))
            source = "the reference sampled at 2001 instants (attained)"
        bounds.update(T_i=sigma.T_i if sigma else None, m=sigma.m if sigma else None,
                      domain=dom, qdot_peak=peak, qdot_source=source)
        if dom is not None and sigma is not None:
            qdot_limit = quotient_down(realtime_constants(dom, certificate_path)[2],
                                       float(sigma.T_i))
    return ConditionInputs(bounds, note, qdot_limit, smap, restarts)


def check_condition(controller: ctl.Controller, inputs: ConditionInputs,
                    override: bool = False) -> ctl.Guarantee:
    """Evaluate ``controller``'s condition on ``inputs``; refuse violated gains.

    Raises:
        ControllerGainError: the condition fails and ``override`` is False.
    """
    guarantee = controller.guarantee(**inputs.bounds, beta_note=inputs.note)
    if inputs.note and not guarantee.note:
        guarantee.note = inputs.note
    return ctl.enforce(guarantee, override)


# ------------------------------------------------------------ numbers read back from a file
def _doc(cert: Mapping[str, Any], path: str | Path) -> StageDoc:
    return cert if isinstance(cert, StageDoc) else StageDoc(dict(cert), path)


def _bound_consistent(doc: StageDoc, name: str) -> tuple[float, bool]:
    """(value, proven) of the bound ``name`` (c1 or c2) after checking it is one."""
    sec = doc.section(name)
    value = sec.number("value", nonnegative=True)
    attained = sec.number("attained", nonnegative=True)
    proven = sec.boolean("proven")
    if value < attained * (1.0 - RECHECK_RTOL):
        raise sec.fail("value", f"{value!r} is below the attained {attained!r}, so it is not "
                                "an upper bound; certify again")
    if proven:
        upper = sec.optional_number("upper")
        if upper is None or not _same(upper, value):
            raise sec.fail("upper", f"a proven {name} has upper = value, got {upper!r} and "
                                    f"{value!r}; certify again")
    return value, proven


def recheck_domain_certificate(cert: Mapping[str, Any], path: str | Path = "certificate.json",
                               spec: Any = None) -> dict[str, Any]:
    """A domain certificate read from JSON, its derived numbers recomputed and compared.

    What a consumer can recompute it does not read: from c1, c2, zeta1, e and the given
    ||qdot||max or T_i, r' and zeta2 (eq. 5.16, 5.22), r (eq. 5.19), Ti_max or qdot_max
    (eq. 5.23), f_i_min, m (eq. 5.24) and the ``restart`` block (:func:`restart_radii`,
    with the growth r'_0 + e of the box of c2, r'_0 = zeta1 / (c1 c2 over D')) are
    computed again; a file that states other values is refused. Also refused: c1 or c2
    below its attained value, a proven bound whose ``upper`` is not its value, a
    top-level ``proven`` that is not ``c1.proven and c2.proven``, and (with ``spec``, the
    task's [domain] section) a box, zeta1, e, qdot_max or Ti other than the task's. A
    ``speed_map`` block is rechecked cell by cell the same way
    (:func:`~robocert.certifier.speed_map_checks.recheck_speed_map`: r'(K), r(K), m(K)
    and the restart block from c1(K), c2(K); c1(K) capped by the global c1; the map's
    copy of the global numbers equal to the certificate's).

    What cannot be recomputed without certifying again are c1 and c2 themselves (and
    their ``attained`` values and ``proven`` flags): the digest of the file guards them.

    Args:
        cert: the parsed certificate.json (a :class:`~robocert.provenance.StageDoc` or a dict).
        path: where it was read from (messages).
        spec: the :class:`~robocert.certifier.domain.DomainSpec` of the consumer's task.

    Returns:
        The certificate as a dict, the recomputed numbers in place (JSON form: inf as None).

    Raises:
        robocert.errors.StageFileError: a field is missing, has the wrong type or
            contradicts the recomputation (names the file and the field).
    """
    doc = _doc(cert, path)
    kind = doc.string("kind")
    if kind != "parallel":
        raise doc.fail("kind", f"expected 'parallel' (a domain certificate), got {kind!r}")
    c1, c1_proven = _bound_consistent(doc, "c1")
    c2, c2_proven = _bound_consistent(doc, "c2")
    if not c1 > 0.0:
        raise doc.fail("c1.value", f"must be > 0, got {c1!r}")
    zeta1, e = doc.number("zeta1"), doc.number("e", positive=True)
    if not 0.0 < zeta1 < 1.0:
        raise doc.fail("zeta1", f"must be in (0, 1), got {zeta1!r}")
    if doc.boolean("proven") is not (c1_proven and c2_proven):
        raise doc.fail("proven", "must be c1.proven and c2.proven; certify again")
    lower = doc.vector("domain.lower")
    upper = doc.vector("domain.upper", lower.size)
    if not np.all(lower < upper):
        raise doc.fail("domain", "expected lower < upper in every coordinate")
    given = doc.string("given")
    if given not in ("qdot_max", "Ti"):
        raise doc.fail("given", f"expected 'qdot_max' or 'Ti', got {given!r}")
    qdot_in = doc.number("qdot_max", positive=True) if given == "qdot_max" else None
    ti_in = doc.number("Ti_max", positive=True) if given == "Ti" else None
    if spec is not None:
        _match_spec(doc, spec, lower, upper, zeta1, e, qdot_in, ti_in)
    c2_dom = doc.number("c2.on_domain.attained", nonnegative=True)
    r_prime, zeta2, r = radii(c1, c2, zeta1)
    qdot_max, ti_max, _ = period_and_speed(r, qdot_in, ti_in)
    m, m_bound = iterations(c1, r, zeta1, e)
    r0 = zeta1 / (c1 * c2_dom) if c2_dom > 0.0 else 0.0
    restart = restart_radii(c1, c2, zeta1, e, r0 + e, qdot_in, ti_in)
    derived: dict[str, Any] = {
        "r_prime": (r_prime, "eq. 5.16"), "zeta2": (zeta2, "eq. 5.22"), "r": (r, "eq. 5.19"),
        "qdot_max": (qdot_max, "eq. 5.23"), "Ti_max": (ti_max, "eq. 5.23"),
        "f_i_min": (frequency_min(ti_max), "1 / Ti_max rounded up"), "m": (m, "eq. 5.24"),
        "m_bound": (m_bound, "eq. 5.24")}
    for key, (want, eq) in derived.items():
        if not _same(doc.lookup(key), want):
            raise doc.fail(key, f"states {doc.lookup(key)!r}, but c1, c2, zeta1 and e give "
                                f"{want!r} ({eq}); the file was edited; certify again")
    stated = doc.section("restart")
    for key, want in restart.items():
        if key == "reason":
            continue
        if not stated.has(key) or not _same(stated.lookup(key), want):
            got = stated.lookup(key, "missing")
            raise stated.fail(key, f"states {got!r}, but restarts from the previous iterate "
                                   f"(c1, c2, zeta1, e) give {want!r}; the file was edited; "
                                   "certify again")
    if doc.get("speed_map") is not None:
        glob = {"r": r, "m": m, "restart": restart, "c1": c1, "c2": c2,
                "proven": c1_proven and c2_proven, "Ti": ti_max}
        recheck_speed_map(doc, glob, zeta1, e, lower, upper,
                           doc.vector("c2.box.lower", lower.size),
                           doc.vector("c2.box.upper", lower.size))
    out = dict(doc)
    out.update(to_jsonable({k: v for k, (v, _) in derived.items()}))
    out["Ti"] = out["Ti_max"]
    out["restart"] = to_jsonable(restart)
    return out


def _match_spec(doc: StageDoc, spec: Any, lower: np.ndarray, upper: np.ndarray, zeta1: float,
                e: float, qdot_in: float | None, ti_in: float | None) -> None:
    """Refuse a certificate whose inputs are not those of the task's [domain] section."""
    if lower.size != spec.lower.size or not (np.allclose(lower, spec.lower, rtol=0, atol=1e-12)
                                             and np.allclose(upper, spec.upper, rtol=0,
                                                             atol=1e-12)):
        raise doc.fail("domain", "is not the box D' of the task's [domain] section; certify "
                                 "again")
    for key, got, want in (("zeta1", zeta1, spec.zeta1), ("e", e, spec.e),
                           ("qdot_max", qdot_in, spec.qdot_max), ("Ti_max", ti_in, spec.Ti)):
        if (got is None) != (want is None) or (got is not None
                                              and not _same(got, float(want))):
            raise doc.fail(key, f"is {got!r}, the task's [domain] section gives {want!r}; "
                                "certify again")


# ------------------------------------------------------------------ the reference flown
def reference_checks(robot: Any, reference: Reference, t_end: float, f_s: float,
                     cert: Mapping[str, Any], T_i: float,
                     m: int | None = None) -> dict[str, Check]:
    """Theorem 5.1-5.2 on the reference a closed chain flies, at the simulator's samples.

    The simulator reads the reference at t_k = k / f_s (k < ceil(t_end f_s)), q'_d(t_k)
    by Newton from the reference's own q' (what :meth:`Reference.q_full_at` returns), so
    these are the points checked:

    * speed: ||qdot_d(t_k)|| <= r / T_i (eq. 5.23, r = r* of the ``restart`` block when it
      is valid: the loop restarts every initiation from its previous iterate), and for a
      sampled reference also the chord speeds ||q_d(t_{k+1}) - q_d(t_k)|| f_s, since its
      ``dq`` column and its positions are separate data (the loop tracks the positions);
    * D': every q'_d(t_k) lies in D' shrunk by the margin

          delta = c1 d / (1 - zeta1) + e,   d = v_ref / f_s,

      with v_ref the largest speed of the reference between samples (for a sampled
      reference the largest slope of its linear interpolation, which is what is flown,
      so d bounds how far q_d moves between two checked samples; else the largest
      ||qdot_d(t_k)||). The first term is Lemma 5.1 around sigma(q_d(t_k)) (as in
      :func:`robocert.certifier.realtime_radii.restart_radii`): for ||q - q_d(t_k)|| <= d
      <= r, ||sigma(q) - sigma(q_d(t_k))||_2 <= c1 d / (1 - zeta1), so the continuous
      path between samples stays in D' (Theorem 5.1 needs all of it there, and c1 holds
      only on D'); d >= ||q - q_d(t_k)|| and c1 >= 1 make it at least the distance
      ||qdot||max / f_s itself. The second, e, is the distance of the loop's iterate from
      sigma(q) that Theorem 5.2 allows: keeping it inside D' too keeps every q' the
      controller evaluates in the box the certificate speaks about. r'* needs no margin
      here: the balls of radius r'* around the iterates lie in the box of c2 (D' grown
      by r'_0 + e), which the certificate was computed over.

    With a speed map in the certificate (Theorem 5.2K of
    :mod:`robocert.certifier.speed_map`) the bound is local: ||qdot_d(t_k)|| <=
    L(q'_d(t_k)) / T_i (:meth:`SpeedMap.local_bound`, the restart radii exactly when r*
    would be used above; a chord against the smaller L of its two ends), each sample's
    own d_k (the reference's largest move in the next period) is compared with
    L(q'_d(t_k)) and its own margin c1 d_k / (1 - zeta1) + e with its distance to the
    boundary (c1(K) <= c1 and R(K) >= d_k keep Lemma 5.1 valid), and with ``m`` given,
    :data:`SPEED_MAP_ITERATIONS` checks m >= the map's m_max.

    Args:
        cert: the domain certificate (its numbers rechecked,
            :func:`recheck_domain_certificate`).
        T_i: the initiation period of the loop (s).
        m: the loop's iterations per initiation (used with a speed map).

    Returns:
        The two checks by name, kind ``guarantee``; a failed one names its worst sample in
        ``condition``. :data:`REFERENCE_SPEED`: value the peak speed, limit r / T_i;
        :data:`REFERENCE_IN_DOMAIN`: value the margin delta, limit the smallest distance
        of the checked q'_d(t_k) to the boundary of D' (negative outside), so both hold
        when value <= limit.
    """
    ts = 1.0 / float(f_s)
    nsteps = max(1, int(math.ceil(t_end / ts - 1e-9)))
    tk = ts * np.arange(nsteps)
    qd, dqd, _ = reference.at(tk)
    _, _, r, restarts = realtime_constants(dict(cert), "certificate.json")
    smap = certificate_speed_map(cert)
    if smap is not None:
        return map_reference_checks(robot, reference, tk, ts, t_end, cert, smap, restarts,
                                     float(T_i), m)
    limit = quotient_down(r, float(T_i))     # a float speed <= limit iff <= r / T_i exactly
    speeds = np.linalg.norm(dqd, axis=1)
    peak = float(np.max(speeds))
    where = f"||qdot_d|| at t = {float(tk[int(np.argmax(speeds))]):.6g} s"
    if isinstance(reference, SampledReference):
        qk = reference.at(np.append(tk, tk[-1] + ts))[0]
        chords = np.linalg.norm(np.diff(qk, axis=0), axis=1) / ts
        if chords.size and float(np.max(chords)) > peak:
            peak = float(np.max(chords))
            where = (f"||q_d(t + T_s) - q_d(t)|| / T_s at t = "
                     f"{float(tk[int(np.argmax(chords))]):.6g} s")
        seg = np.linalg.norm(np.diff(reference.q, axis=0), axis=1) / np.diff(reference.t)
        inside = (reference.t[1:] > 0.0) & (reference.t[:-1] < t_end)
        v_ref = max(float(np.max(seg[inside])) if np.any(inside) else 0.0, peak)
    else:
        v_ref = peak
    ok_speed = bool(peak <= limit)
    checks = {REFERENCE_SPEED: Check(
        peak, ok_speed, limit=limit, kind="guarantee",
        condition=("max ||qdot_d|| of the reference flown, at the simulator's samples "
                   f"(1 / f_s = {ts:g} s), <= r / T_i (eq. 5.23)"
                   + ("" if ok_speed else f"; exceeded by {where}")))}
    c1, zeta1, e = float(cert["c1"]["value"]), float(cert["zeta1"]), float(cert["e"])
    lower = np.asarray(cert["domain"]["lower"], float)
    upper = np.asarray(cert["domain"]["upper"], float)
    d = v_ref * ts
    margin = float(margin_upper(c1, v_ref, ts, zeta1, e))   # rounded outward: sound
    qf = reference.q_full_at(robot, tk)
    worst = box_distance_lower(qf, lower, upper)      # distance to the box, rounded down
    k = int(np.argmin(worst))
    d_within = bool(product_at_most(v_ref, ts, r))                       # d <= r exactly
    ok_box = d_within and bool(worst[k] >= margin)
    text = (f"the margin c1 d / (1 - zeta1) + e (rad; d = {d:.4g} rad, the reference's "
            "largest move between the simulator's samples; Lemma 5.1) <= the smallest "
            "distance of q'_d(t_k) to the boundary of D' over those samples (Theorem 5.1)")
    if not ok_box:
        text += (f"; at t = {float(tk[k]):.6g} s q'_d = {np.round(qf[k], 6).tolist()} is "
                 f"{float(worst[k]):.4g} from the box's boundary"
                 + ("" if d_within else f", and d exceeds r = {r:.4g}"))
    checks[REFERENCE_IN_DOMAIN] = Check(float(margin), ok_box, limit=float(worst[k]),
                                        kind="guarantee", condition=text)
    return checks

