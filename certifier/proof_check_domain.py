"""Check the proofs of a domain certificate of a closed chain without searching.

:func:`check_domain_proofs` takes a certificate (:class:`DomainCertificate`), its robot
and the proofs read from beside it (:func:`robocert.certifier.proof_record.read_proofs`,
written by :mod:`robocert.certifier.proof_record_domain`) and returns one
:class:`~robocert.certifier.proof_check.BoundCheck` per proven number, as the serial
checker does (:mod:`robocert.certifier.proof_check`, whose tiling test and
re-evaluation it reuses):

* ``c1`` (``cover``): the proof is of the certificate's value, over D'; the leaves tile
  D' in all n' coordinates (:func:`~robocert.certifier.proof_check.tiling_defect`);
  on every leaf valued -inf the exclusion test holds again (the centred interval
  enclosure of some component of phi excludes 0: the leaf holds no point of the
  manifold), and on every other leaf the enclosure
  :data:`~robocert.certifier.proof_record_domain.C1_FORM` of psi_q' re-evaluated gives
  bitwise the recorded value, at most the claimed c1;
* ``c2`` and ``c2_domain`` (``entry_covers``): one cover per entry of psi_q' that is not
  constant (derived again from the robot, with the coordinates it depends on), tiling
  the box of the b_ij (D' grown by r'_0 + e for c2, D' for c2_domain), each leaf's
  ``scalar_centred`` enclosure of ||d[psi_q']_ij / dq'||^2 re-evaluated bitwise, and
  the square root of their maximum, rounded upward, at most the certificate's b_ij;
  then ||B|| of Lemma 2.4 (norm2_upper_nonneg) of the certificate's B at most the
  claim;
* ``radii`` (derived numbers): r', zeta2, r (eqs. 5.16, 5.22, 5.19), qdot_max or Ti_max
  (eq. 5.23), f_i_min, m and its bound (eq. 5.24), the box of c2 (D' grown by
  r'_0 + e, r'_0 = zeta1 / (c1 c2_domain attained), holding the balls of Lemma 5.2:
  r' + e <= r'_0 + e) and the ``restart`` block are computed again from c1, c2,
  zeta1, e and the given speed or period and must equal the recorded ones;
* a ``speed_map`` block: its per-cell bounds do not record their proofs (``no proof``).

The proofs of an actuated cover (the Delta; kind
:data:`~robocert.certifier.proof_record_domain.BRANCH_KIND`, over D' with the growth of
c2 as an input) are checked by :class:`robocert.certifier.proof_check_actuated.ActuatedChecker`:
its Krawczyk cells and the exclusion of other branches once, then the cells of each
bound. A proof file whose ``unrecorded`` block names a proven bound (written before these
proofs were kept) has that bound reported ``no proof``, with the reason.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from robocert.certifier.domain_certificate import DomainCertificate
from robocert.certifier.exact_compare import sum_at_most
from robocert.certifier.globalopt import _excluded
from robocert.certifier.interval import IntervalFunction, norm2_upper_nonneg
from robocert.certifier.proof_check import (
    BoundCheck,
    _box_text,
    _cover_structure,
    _cover_values,
    _evaluate,
    _Failed,
)
from robocert.certifier.proof_check_actuated import ActuatedChecker
from robocert.certifier.proof_record import BoundProof
from robocert.certifier.proof_record_domain import (
    ACTUATED_CANDIDATE,
    B_FORM,
    BRANCH_KIND,
    C1_FORM,
    CANDIDATE,
    DOMAIN_BOUNDS,
    PHI_EXCLUSION,
    entry_key,
)
from robocert.certifier.proven.closed_chain import b_entry_squares
from robocert.certifier.realtime_radii import (
    frequency_min,
    iterations,
    period_and_speed,
    radii,
    restart_radii,
)

__all__ = ["check_domain_proofs", "check_domain_bound", "check_radii"]


def _boxes(cert: DomainCertificate, name: str,
           kind: str) -> tuple[tuple[np.ndarray, np.ndarray], str]:
    """The box a bound is taken over and its name for messages (D' for every bound of an
    actuated cover: its c2 grows the cells instead)."""
    if name == "c2" and kind != BRANCH_KIND:
        return (cert.c2_box.lower, cert.c2_box.upper), "the box of c2"
    return (cert.domain.lower, cert.domain.upper), "D'"


def _growth(cert: DomainCertificate) -> float:
    """r'_0 + e, the growth of the box (or the cells) of c2: r'_0 = zeta1 / (c1 c2_domain
    attained), 0 when that is 0."""
    att = cert.c2_domain.attained
    return (cert.zeta1 / (cert.c1.value * att) if att > 0.0 else 0.0) + cert.e


def _check_actuated(proof: BoundProof, cert: DomainCertificate, name: str, claim: float,
                    checker: ActuatedChecker) -> str:
    try:
        if name == "c1":
            return checker.check_c1(proof, claim)
        b = cert.B if name == "c2" else cert.B_domain
        return checker.check_b(proof, np.asarray(b, dtype=float), claim,
                               _growth(cert) if name == "c2" else 0.0)
    except _Failed as exc:
        raise _Failed(f"{name}: {exc}") from None


def _check_c1(proof: BoundProof, robot: Any, box: tuple[np.ndarray, np.ndarray],
              claim: float, processes: int) -> str:
    if set(proof.covers) != {"search"}:
        raise _Failed("c1: a branch-and-bound proof holds one cover, 'search'")
    rec = proof.covers["search"]
    if rec.exclusion != PHI_EXCLUSION:
        raise _Failed(f"c1: the cover discards boxes by {rec.exclusion!r}, not by "
                      f"{PHI_EXCLUSION!r}")
    nf = robot.n_full
    variables = list(range(nf))
    _cover_structure(rec, C1_FORM.name, variables, box, "||psi_q'^-1||_2", "c1", "D'")
    c = rec.cover
    excluded = c.bound == -np.inf
    again = np.full(c.bound.shape, -np.inf)
    if excluded.any():
        gl, gh = IntervalFunction(robot.sym.phi).enclose_centered(c.lo[excluded],
                                                                  c.hi[excluded])
        held = _excluded(gl, gh)
        if not held.all():
            i = int(np.flatnonzero(excluded)[np.argmin(held)])
            raise _Failed(f"c1: leaf {i} ({_box_text(c.lo[i], c.hi[i], tuple(variables))}) "
                          "is recorded as holding no point of the manifold, but the "
                          "enclosure of phi contains 0 there")
    kept = ~excluded
    if kept.any():
        again[kept] = _evaluate([(robot.sym.psi_jac, C1_FORM.name, c.lo[kept], c.hi[kept])],
                                processes)[0]
    extreme = _cover_values(rec, again, claim, +1, "c1")
    return (f"{c.lo.shape[0]} leaves tile D'; {int(excluded.sum())} hold no point of the "
            f"manifold (phi excludes 0 again), {C1_FORM.name} re-evaluated on the "
            f"{int(kept.sum())} others: max {extreme!r} <= claimed {claim!r}")


def _check_b(proof: BoundProof, robot: Any, box: tuple[np.ndarray, np.ndarray],
             b: np.ndarray, claim: float, label: str, region: str, processes: int) -> str:
    nf = robot.n_full
    if b.shape != (nf, nf) or not np.isfinite(b).all() or not (b >= 0.0).all():
        raise _Failed(f"{label}: the certificate's B must be a non-negative finite "
                      f"{nf} x {nf} matrix")
    entries = b_entry_squares(robot)
    keys = [entry_key(i, j) for i, j, _, _ in entries]
    missing = sorted(set(keys) - set(proof.covers))
    extra = sorted(set(proof.covers) - set(keys))
    if missing or extra:
        raise _Failed(f"{label}: no cover of the entry {missing[0]}" if missing else
                      f"{label}: a cover {extra[0]!r} of no non-constant entry of psi_q'")
    jobs = []
    for (i, j, var, f), key in zip(entries, keys, strict=True):
        rec = proof.covers[key]
        _cover_structure(rec, B_FORM, var, box, f"||d[psi_q']_{i + 1}{j + 1} / dq'||^2",
                         f"{label}: {key}", region)
        jobs.append((f, B_FORM, rec.cover.lo, rec.cover.hi))
    for (i, j, _, _), key, again in zip(entries, keys, _evaluate(jobs, processes),
                                        strict=True):
        rec = proof.covers[key]
        top = _cover_values(rec, again, np.inf, +1, f"{label}: {key}")
        need = float(np.nextafter(np.sqrt(max(top, 0.0)), np.inf))
        if not b[i, j] >= need:
            k = int(np.argmax(again))
            raise _Failed(f"{label}: {key}: leaf {k} "
                          f"({_box_text(rec.cover.lo[k], rec.cover.hi[k], rec.variables)}): "
                          f"enclosure {top!r} of the squared norm gives b_ij >= {need!r}, "
                          f"above the certificate's {float(b[i, j])!r}")
    norm = float(norm2_upper_nonneg(b[None])[0])
    if not norm <= claim:
        raise _Failed(f"{label}: ||B|| (Lemma 2.4) of the certificate's B is {norm!r}, above "
                      f"the claimed {claim!r}")
    leaves = sum(job[2].shape[0] for job in jobs)
    return (f"{len(jobs)} entries b_ij, {leaves} leaves tiling {region}, every b_ij at least "
            f"the re-evaluated enclosures; Lemma 2.4 gives {norm!r} <= claimed {claim!r}")


def check_domain_bound(robot: Any, cert: DomainCertificate, name: str, proof: BoundProof,
                       claimed: float, processes: int = 1,
                       checker: ActuatedChecker | None = None) -> BoundCheck:
    """Check the proof of the bound ``name`` (one of :data:`DOMAIN_BOUNDS`) of ``cert``
    (see the module docstring), the enclosures re-evaluated in ``processes`` worker
    processes (1: in this one); the proofs of an actuated cover by ``checker`` (built
    when not given)."""
    t0 = time.perf_counter()
    bound = getattr(cert, name)
    box, region = _boxes(cert, name, proof.kind)
    try:
        if claimed != bound.value:
            raise _Failed(f"{name}: the proof is for the value {claimed!r}, the certificate "
                          f"states {bound.value!r}")
        kind = "cover" if name == "c1" else "entry_covers"
        candidate = CANDIDATE
        if proof.kind == BRANCH_KIND:
            kind, candidate = BRANCH_KIND, ACTUATED_CANDIDATE
        if (proof.quantity, proof.kind, proof.sense, proof.candidate) != (name, kind, 1,
                                                                         candidate):
            raise _Failed(f"{name}: the proof is a {proof.kind} proof of {proof.quantity} by "
                          f"{proof.candidate}, not a {kind} proof of {name} by {candidate}")
        if not (np.array_equal(proof.box[0], box[0]) and np.array_equal(proof.box[1], box[1])):
            joints = tuple(range(robot.n_full))
            raise _Failed(f"{name}: the proof's box ({_box_text(*proof.box, joints)}) is not "
                          f"{region} ({_box_text(*box, joints)})")
        if not proof.value <= claimed:
            raise _Failed(f"{name}: the proof records {proof.value!r}, above the claimed "
                          f"{claimed!r}")
        if kind == BRANCH_KIND:
            message = _check_actuated(proof, cert, name, claimed,
                                      checker or ActuatedChecker(robot, box, processes))
        elif name == "c1":
            message = _check_c1(proof, robot, box, claimed, processes)
        else:
            b = cert.B if name == "c2" else cert.B_domain
            message = _check_b(proof, robot, box, np.asarray(b, dtype=float), claimed, name,
                               region, processes)
    except _Failed as exc:
        return BoundCheck(name, "failed", str(exc), time.perf_counter() - t0)
    return BoundCheck(name, "confirmed", message, time.perf_counter() - t0)


def _same(a: Any, b: Any) -> bool:
    """Equal numbers (NaN never), or equal dicts of them."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return bool(a == b)


def check_radii(cert: DomainCertificate) -> BoundCheck:
    """The derived numbers of ``cert`` computed again from c1, c2, zeta1, e and the
    given speed or period (see the module docstring)."""
    t0 = time.perf_counter()
    c1, c2, zeta1, e = cert.c1.value, cert.c2.value, cert.zeta1, cert.e
    if not cert.proven:
        return BoundCheck("radii", "not proven", "nothing to check: c1 and/or c2 are not "
                          "proven, so r, Ti_max and m are not certified")
    qdot_in = cert.qdot_max if cert.given == "qdot_max" else None
    ti_in = cert.Ti_max if cert.given == "Ti" else None
    r_prime, zeta2, r = radii(c1, c2, zeta1)
    qdot_max, ti_max, given = period_and_speed(r, qdot_in, ti_in)
    m, m_bound = iterations(c1, r, zeta1, e)
    growth = _growth(cert)
    grown = cert.domain.grown(growth)
    again = {"r_prime": r_prime, "zeta2": zeta2, "r": r, "qdot_max": qdot_max,
             "Ti_max": ti_max, "given": given, "f_i_min": frequency_min(ti_max), "m": m,
             "m_bound": m_bound,
             "restart": restart_radii(c1, c2, zeta1, e, growth, qdot_in, ti_in)}
    try:
        for key, value in again.items():
            recorded = getattr(cert, key)
            if not _same(value, recorded):
                raise _Failed(f"radii: {key} computed again from c1 = {c1!r}, c2 = {c2!r} is "
                              f"{value!r}, the certificate states {recorded!r}")
        if not (np.array_equal(grown.lower, cert.c2_box.lower)
                and np.array_equal(grown.upper, cert.c2_box.upper)):
            raise _Failed(f"radii: the box of c2 is not D' grown by r'_0 + e = {growth!r}")
        if not sum_at_most(r_prime, e, growth):
            raise _Failed(f"radii: r' + e = {r_prime + e!r} exceeds the growth {growth!r} of "
                          "the box of c2 (the balls of Lemma 5.2 leave it)")
    except _Failed as exc:
        return BoundCheck("radii", "failed", str(exc), time.perf_counter() - t0)
    return BoundCheck("radii", "confirmed",
                      f"r' = {r_prime!r}, r = {r!r}, Ti_max = {ti_max!r}, m = {m}, the restart "
                      f"block and the box of c2 (growth {growth!r} >= r' + e) computed again: "
                      "equal", time.perf_counter() - t0)


def check_domain_proofs(robot: Any, cert: DomainCertificate,
                        proofs: dict[str, tuple[BoundProof, float]] | None,
                        missing: str = "no proof recorded", processes: int = 1,
                        unrecorded: dict[str, str] | None = None) -> list[BoundCheck]:
    """Check every proven number of ``cert`` against ``proofs`` (None: no proof file,
    ``missing`` says why): :data:`DOMAIN_BOUNDS`, then ``radii`` and, when the
    certificate has one, ``speed_map``; ``processes`` as :func:`check_domain_bound`;
    ``unrecorded``: the reason of each bound whose proof the file says is not kept."""
    unrecorded = unrecorded or {}
    out = []
    checker = None   # the checker of an actuated cover's proofs, shared by its bounds
    for name in DOMAIN_BOUNDS:
        bound = getattr(cert, name)
        if not bound.proven:
            out.append(BoundCheck(name, "not proven", "nothing to check: the value is not "
                                                      "proven (proven = false)"))
        elif proofs is None or name not in proofs:
            out.append(BoundCheck(name, "no proof", missing if proofs is None else
                                  unrecorded.get(name, "no proof recorded for this bound")))
        else:
            if proofs[name][0].kind == BRANCH_KIND and checker is None:
                checker = ActuatedChecker(robot, (cert.domain.lower, cert.domain.upper),
                                          processes)
            out.append(check_domain_bound(robot, cert, name, *proofs[name],
                                          processes=processes, checker=checker))
    out.append(check_radii(cert))
    if cert.speed_map is not None:
        out.append(BoundCheck("speed_map", "no proof", "the per-cell c1(K), c2(K) of the "
                                                       "speed map do not record their proofs"))
    return out
