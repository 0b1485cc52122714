"""Domain-of-validity certificate of a closed-chain robot (chapter 5 of the Gunawardana thesis).

Inside a box D' of the full coordinates q' (Definition 5.1 of seed 000), the
parameterisation q' = sigma(q) exists along any trajectory that stays in D'
(Theorem 5.1, section 5.2), and the fixed-matrix iteration (eq. 5.3), started every
T_i seconds from the previous solution, reaches the tolerance e in m iterations as long
as ||qdot|| <= r / T_i (Theorem 5.2, eqs. 5.23-5.24). The constants, in the order of
the procedure of section 5.5:

* c1 >= ||psi_q'(q')^{-1}||_2 on the part of D' where phi(q') = 0 (step 5.2). The
  2-norm of an inverse is not smooth; it is computed from the equivalent smooth problem
  ``min ||psi_q'(q') x||^2 s.t. ||x||^2 = 1, phi(q') = 0, q' in D'``, whose value is
  sigma_min^2, so c1 = 1 / sigma_min (bounded even close to a singularity, where the
  formulation ``max ||x||^2 s.t. ||psi_q' x|| = 1`` would run off to infinity). Starts
  come from a covering of the manifold in D' (:mod:`robocert.certifier.manifold`): a grid of the
  actuated coordinates, edges and corners included, with every assembly branch reaching
  into D'. The local optimum is only ``attained`` (a lower bound); the proven ``upper``
  comes from branch and bound with interval enclosures of psi_q' over boxes that the
  interval enclosure of phi does not exclude (:func:`robocert.certifier.proven.prove_c1`), which
  covers the whole of D'.
* b_ij >= ||d[psi_q']_ij / dq'|| (eq. 5.18) and c2 = ||B|| (eq. 5.17), step 5.3.
  The mean-value argument of the proof of Lemma 5.2 (eq. 5.20) runs along segments
  from q'_* to points of the ball B_r'(q'_*), which leaves D' when q'_* is near its
  boundary; the b_ij used are therefore maxima over D' grown by r'_0 in every
  coordinate, where r'_0 = zeta1 / (c1 c2(D')) >= r' (so the ball always lies in the
  grown box), plus e for restarted initiations (below). c2 over D' itself, as the
  seed defines it, is reported next to it. The proven b_ij come from
  :func:`robocert.certifier.proven.prove_b` (each ||grad||^2 searched over the coordinates it
  depends on, to relative gap :data:`B_REL_GAP`).
* r' = zeta1 / (c1 c2) (eq. 5.16), zeta2 = (1 - zeta1) r' (eq. 5.22),
  r = zeta2 / c1 = zeta1 (1 - zeta1) / (c1^2 c2) (eq. 5.19), step 5.4.
* T_i <= r / ||qdot||_max (eq. 5.23) or ||qdot||_max = r / T_i, and the smallest
  integer m >= ln(e (1 - zeta1) / (c1 r)) / ln(zeta1) (eq. 5.24; at least 1), step 5.5.

Actuated cover (``cover = "actuated"``: robots such as the Delta, whose q' is too large
for a grid over it). The manifold in D' is covered by cells of the actuated coordinates
with Krawczyk enclosures of the passive ones; c1 and the b_ij are bounded over the cells
(:mod:`robocert.certifier.actuated_domain`), and
:mod:`robocert.certifier.branch_exclusion` proves that D' holds no solution of phi = 0
outside them. Both are proven when that proof succeeds; otherwise they are upper bounds
on the followed branch, not proven, with the reason in their status
(:data:`BRANCH_ONLY`).

Restarts from the previous iterate. Theorem 5.2 starts every initiation from the exact
q'_* = sigma(q_prev); a real-time loop starts from the previous iterate, which is only
within e of it (and off the manifold by as much). :func:`restart_radii` carries the
proof of Lemma 5.2 over to such a start: with q'_f = sigma(q_prev) in D' and
||q'_* - q'_f|| <= e,

* ||psi_q'(q'_*) - psi_q'(q'_f)|| <= c2 e (eq. 5.21), so by the Banach lemma
  ||psi_q'(q'_*)^{-1}|| <= c1* = c1 / (1 - c1 c2 e);
* the chord map h^q(q') = q' - psi_q'(q'_*)^{-1} psibar(q', q) contracts by zeta1 on
  B_r'*(q'_*) with r'* = zeta1 / (c1* c2) (Conclusion 5.1 with c1*), provided the ball
  lies in the box of c2: r'* + e <= r'_0 + e, the growth of that box;
* ||h^q(q'_*) - q'_*|| <= ||q'_* - h^{q_prev}(q'_*)|| + c1* ||q - q_prev|| <=
  (1 + zeta1) e + c1* ||q - q_prev|| (q'_f is the fixed point of h^{q_prev}), so the
  ball is mapped into itself when ||q - q_prev|| <= r* = ((1 - zeta1) r'* - (1 + zeta1)
  e) / c1* (eq. 5.8 with the extra start error);
* the fixed point in B_r'*(q'_*) is sigma(q) itself: by Lemma 5.1 around q'_f,
  ||sigma(q) - q'_f|| <= c1 r* / (1 - zeta1) < r'* - e, so sigma(q) lies in that ball,
  where the fixed point is unique;
* after m steps the error is at most zeta1^m (1 - zeta1)^{-1} (1 - zeta1) r'*, which is
  <= e for m >= ln(e / r'*) / ln(zeta1) (eq. 5.25 with that start error), so the next
  initiation again starts within e: by induction the whole run is covered (the first
  initiation starts from an exact solution, error 0).

The certificate reports these as ``restart`` (r*, ||qdot||max = r* / T_i or
Ti_max = r* / ||qdot||max, m*); the controller check of a real-time loop uses them.

r decreases with c1 and c2, so r, T_i and m are computed from ``value`` (the proven
upper bound when the proof succeeds, else the attained value with ``proven`` false),
every radius and period rounded down and m decided exactly
(:mod:`robocert.certifier.realtime_radii`), so that the printed numbers satisfy the
theorem as real numbers.
The certificate's own ``proven`` is true only when c1 and c2 both are; otherwise it is
issued as an estimate, marked so in certificate.json and report.md.

A box holding a singular configuration of the manifold (psi_q' singular), or no point
of it, is refused with :class:`robocert.errors.DomainRefusedError` and a witness; the
message names where the box was given (the task file's ``[domain]`` fields ``lower``
and ``upper``, :attr:`DomainSpec.source`). A covering of more Newton solves than
:data:`robocert.budget.DOMAIN_MAX_SOLVES` (x ``ROBOCERT_BUDGET_SCALE``) is refused
before it starts, naming the field ``grid``.

Units: radians (metres for prismatic coordinates) and seconds in the API; the task
file gives the box in degrees (metres).

Proofs (full cover): the searches of c1 and of the b_ij run with their final covers kept
(:mod:`robocert.certifier.proof_record_domain`), so that every proven bound keeps its
proof (:attr:`DomainCertificate.proofs`), which ``robocert check`` verifies
(:mod:`robocert.certifier.proof_check_domain`). An actuated cover keeps the proofs of its
bounds as well: its Krawczyk cells, the sub-boxes of the exclusion of other branches and
the final cells of each bound (:func:`robocert.certifier.proof_record_domain.actuated_proofs`).

This module computes the certificate (:func:`certify_domain`). The box and settings are
:class:`DomainSpec` (:mod:`robocert.certifier.domain_spec`), the result is
:class:`DomainCertificate` (:mod:`robocert.certifier.domain_certificate`), and the
arithmetic of eqs. 5.16-5.24 and of restarts is :mod:`robocert.certifier.realtime_radii`;
all are importable from here. The report section and the figure are drawn by
:mod:`robocert.report.domain` and :mod:`robocert.report.domain_figures`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import casadi as ca
import numpy as np

from robocert.budget import (
    DOMAIN_MAX_SOLVES,
    budget_scale,
    byte_text,
    count_text,
    number_text,
)
from robocert.certifier.actuated_domain import (
    BRANCH_ONLY,
    actuated_b_matrix,
    actuated_c1,
    branch_manifold_sample,
)
from robocert.certifier.domain_certificate import DomainBound, DomainCertificate
from robocert.certifier.domain_spec import DOMAIN_KEYS, Box, DomainSpec, file_units
from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.manifold import (
    ManifoldSample,
    closest_point,
    inverse_norms,
    revolute_mask,
    sample_manifold,
)
from robocert.certifier.multistart import MultiStartNLP, sample_box
from robocert.certifier.proof_record import CoverRecord
from robocert.certifier.proof_record_domain import (
    actuated_proofs,
    domain_proofs,
    search_b,
    search_c1,
)
from robocert.certifier.realtime_radii import (
    certificate_proven,
    certified_rate,
    frequency_min,
    iterations,
    period_and_speed,
    radii,
    realtime_constants,
    restart_radii,
)
from robocert.errors import DomainRefusedError, TaskFileError

__all__ = [
    "Box",
    "DomainBound",
    "DomainSpec",
    "DomainCertificate",
    "certify_domain",
    "c1_attained",
    "radii",
    "iterations",
    "restart_radii",
    "certificate_proven",
    "certified_rate",
    "realtime_constants",
    "DOMAIN_KEYS",
    "BRANCH_ONLY",
    "box_fields",
    "covering_solves",
]

#: psi_q' is treated as singular when sigma_min <= this times max(1, sigma_max).
SINGULAR_RTOL = 1e-7
#: A point counts as on the manifold when ||phi(q')|| <= this (m).
FEASIBLE_TOL = 1e-8
#: Relative gap of each squared b_ij in the branch and bound (b_ij then has about half).
B_REL_GAP = 1e-4
#: Actuated cover: most cells bisected for the b_ij within r'_0 + e of the manifold, after
#: those of the b_ij over D' (the growth, not the cells, sets most of that gap).
GROWN_CELLS = 80_000


def _rel_gap(value: float, attained: float) -> float:
    if attained == 0.0:
        return 0.0 if value == 0.0 else math.inf
    return (value - attained) / abs(attained)


# ------------------------------------------------------------------------------- c1
def _diverse(points: np.ndarray, order: np.ndarray, k: int, min_dist: float) -> list[int]:
    chosen: list[int] = []
    for i in order:
        if all(np.max(np.abs(points[i] - points[j])) > min_dist for j in chosen):
            chosen.append(int(i))
        if len(chosen) == k:
            break
    return chosen


def box_fields(spec: DomainSpec) -> str:
    """Where the box D' of ``spec`` was given, for messages: ``"task.toml: [domain]:
    fields 'lower' and 'upper'"`` (``"<DomainSpec>: DomainSpec: ..."`` from Python)."""
    item = "DomainSpec" if spec.source == DomainSpec.source else "[domain]"
    return f"{spec.source}: {item}: fields 'lower' and 'upper'"


def covering_solves(robot: Any, n_grid: int, passive_starts: int = 3) -> float:
    """Newton solves of :func:`robocert.certifier.manifold.sample_manifold`:
    n_grid^n grid points x passive_starts^(n' - n) starts."""
    return float(n_grid) ** robot.n * float(passive_starts) ** (robot.n_full - robot.n)


def _check_covering(robot: Any, spec: DomainSpec) -> None:
    solves = covering_solves(robot, spec.n_grid)
    limit = DOMAIN_MAX_SOLVES * budget_scale()
    if solves > limit:
        item = "DomainSpec" if spec.source == DomainSpec.source else "[domain]"
        nbytes = solves * 8 * (4 * robot.n_full ** 2 + 6 * robot.n_full)
        raise TaskFileError(spec.source, item, "grid",
                            f"grid = {spec.n_grid} gives {count_text(solves)} Newton solves "
                            f"for the covering of the manifold ({spec.n_grid}^{robot.n} points x "
                            f"3^{robot.n_full - robot.n} starts, about "
                            f"{byte_text(nbytes)}); the limit is {number_text(limit)} "
                            "solves (set the environment variable ROBOCERT_BUDGET_SCALE "
                            "to raise it)")


def _singular_check(robot: Any, q: np.ndarray, smin: float, what: str,
                    where: str = "") -> None:
    smax = float(np.linalg.norm(robot.psi_jac(q), 2))
    if smin <= SINGULAR_RTOL * max(1.0, smax):
        raise DomainRefusedError(
            f"{where + ': ' if where else ''}D' contains a singular configuration of the "
            f"constraint manifold ({what}): "
            f"psi_q' has sigma_min = {smin:.3g} (det = {robot.det_psi_jac(q):.3g}) at q' = "
            f"{_fmt(q, revolute_mask(robot))}, ||phi|| = {np.linalg.norm(robot.phi(q)):.2g}; "
            "no finite c1 exists (Definition 5.1): shrink D' or redefine the trajectory "
            "(step 5.1 of section 5.5)", witness=q)


def _fmt(q: np.ndarray, revolute: np.ndarray) -> str:
    vals = file_units(np.asarray(q, dtype=float), revolute)
    return "[" + ", ".join(f"{v:.4f}" for v in vals) + "] (deg / m)"


def c1_attained(robot: Any, box: Box, sample: ManifoldSample, n_starts: int,
              seed: int) -> tuple[float, np.ndarray, str]:
    """Multi-start IPOPT on min ||psi_q' x||^2, ||x|| = 1, phi = 0, q' in D'.

    Returns (attained c1, witness, status). Starts: the best points of the covering
    (kept apart) and seeded random points of it; x0 the right singular vector of
    sigma_min there.
    """
    nf = robot.n_full
    qf = ca.SX.sym("qf", nf)
    x = ca.SX.sym("x", nf)
    jac = robot.sym.psi_jac(qf)
    nlp = MultiStartNLP("c1_sigma_min", ca.vertcat(qf, x), ca.sumsqr(jac @ x),
                        ca.vertcat(robot.sym.phi(qf), ca.sumsqr(x) - 1.0))
    pts, inv = sample.points, sample.inv_norm
    order = np.argsort(-inv, kind="stable")
    width = float(np.max(box.upper - box.lower))
    idx = _diverse(pts, order, max(1, n_starts - n_starts // 2), 0.05 * width)
    rng = np.random.default_rng(seed)
    idx += [int(i) for i in rng.choice(len(pts), size=min(n_starts // 2, len(pts)),
                                       replace=False)]
    starts = []
    for i in idx:
        _, _, vt = np.linalg.svd(robot.psi_jac(pts[i]))
        starts.append(np.concatenate([pts[i], vt[-1]]))
    lbx = np.concatenate([box.lower, -np.ones(nf)])
    ubx = np.concatenate([box.upper, np.ones(nf)])
    res = nlp.solve(starts, lbx, ubx)
    best_i = int(order[0])
    att, wit = float(inv[best_i]), pts[best_i]
    if res.converged:
        q_loc = np.clip(res.x[:nf], box.lower, box.upper)
        if np.linalg.norm(robot.phi(q_loc)) <= FEASIBLE_TOL:
            v = float(inverse_norms(robot, q_loc[None, :])[0])
            if v > att:
                att, wit = v, q_loc
    return att, wit, f"IPOPT {res.status_summary()}"


def _certify_c1(robot: Any, spec: DomainSpec,
                sample: ManifoldSample) -> tuple[DomainBound, CoverRecord | None]:
    """c1 and, when proven, the final cover of its branch and bound (its proof)."""
    box = spec.box
    att, wit, status = c1_attained(robot, box, sample, spec.n_starts, spec.seed)
    _singular_check(robot, wit, 1.0 / att, "minimum of sigma_min over the manifold",
                    box_fields(spec))
    ipopt = ("attained: multi-start IPOPT on min ||psi_q' x||^2, ||x|| = 1, phi = 0 from the "
             "covering of the manifold")
    if not spec.prove:
        return DomainBound(att, att, wit, False, None, status + "; no proof run (prove = false)",
                           0.0, ipopt + "; not proven"), None
    res, cover = search_c1(robot, (box.lower, box.upper), rel_gap=spec.rel_gap, seed=spec.seed,
                           feas_tol=FEASIBLE_TOL)
    proof_status = (f"branch and bound {res.status} after {res.boxes_processed} boxes "
                    f"(gap {100 * res.gap:.2f}%)")
    if res.witness is not None and res.attained > att:
        att, wit = res.attained, res.witness
    upper = res.upper
    proven = bool(np.isfinite(upper) and upper >= att)
    if not proven:
        proof_status += " (no finite bound: c1 not proven)"
    value = float(upper) if proven else att
    return DomainBound(value, att, wit, proven, float(upper) if proven else None,
                       f"{status}; {proof_status}", _rel_gap(value, att),
                       f"{ipopt} (or the branch-and-bound witness when larger); upper: "
                       f"robocert.certifier.proven.prove_c1 ({res.method})"), \
        cover if proven else None


# ------------------------------------------------------------------------------ b_ij
def _entry_functions(robot: Any) -> dict[tuple[int, int], ca.Function]:
    """||grad [psi_q']_ij||^2 as SX Functions of q', for the entries that depend on q'."""
    nf = robot.n_full
    qf = ca.SX.sym("qf", nf)
    jac = robot.sym.psi_jac(qf)
    out = {}
    for i in range(nf):
        for j in range(nf):
            if ca.depends_on(jac[i, j], qf):
                grad = ca.gradient(jac[i, j], qf)
                out[(i, j)] = ca.Function(f"b_{i + 1}_{j + 1}", [qf], [ca.sumsqr(grad)],
                                          {"cse": True})
    return out


def _entry_local(f: ca.Function, box: Box, n_starts: int, seed: int) -> tuple[float, str]:
    x = ca.SX.sym("x", box.lower.size)
    nlp = MultiStartNLP(f.name() + "_max", x, -f(x))
    rng = np.random.default_rng(seed)
    starts = [0.5 * (box.lower + box.upper)] + list(
        sample_box(rng, box.lower, box.upper, n_starts - 1))
    res = nlp.solve(starts, box.lower, box.upper)
    corners = np.array([box.lower, box.upper])
    vals = [float(f(c)) for c in corners] + ([-res.f] if res.converged else [])
    return math.sqrt(max(max(vals), 0.0)), res.status_summary()


def _b_matrix(robot: Any, funcs: dict[tuple[int, int], ca.Function], box: Box,
              spec: DomainSpec) -> tuple[np.ndarray, np.ndarray, bool, str,
                                         dict[str, CoverRecord]]:
    """(B used, B attained, proven, status, the covers of the b_ij searches: their
    proofs, empty without a proof) over ``box`` (eq. 5.18)."""
    nf = robot.n_full
    if spec.prove:
        bm, covers = search_b(robot, (box.lower, box.upper), rel_gap=B_REL_GAP, seed=spec.seed)
        searched = set(bm.entry_status)
        proven = bool(np.isfinite(bm.upper).all() and searched == set(funcs)
                      and searched == set(bm.witness))
        kinds = sorted(set(bm.entry_status.values()))
        status = (f"{len(funcs)} non-constant entries of psi_q'; robocert.certifier.proven.prove_b "
                  "branch and bound: " + ", ".join(kinds))
        return bm.upper.copy(), bm.attained.copy(), proven, status, covers
    b_up = np.zeros((nf, nf))
    b_att = np.zeros((nf, nf))
    statuses = []
    for (i, j), f in funcs.items():
        b_att[i, j], st = _entry_local(f, box, spec.n_starts, spec.seed)
        b_up[i, j] = b_att[i, j]
        statuses.append(st)
    kinds = sorted(set(statuses))
    status = f"{len(funcs)} non-constant entries of psi_q'; IPOPT: " + ", ".join(kinds)
    return b_up, b_att, False, status, {}


#: How the b_ij of the actuated cover are obtained (method of c2).
_ACTUATED_B = ("robocert.certifier.actuated_b.prove_b_actuated over the cells of the "
               "actuated cover (no other branch in D': "
               "robocert.certifier.branch_exclusion.prove_single_branch)")


def _norm_bound(b: np.ndarray, b_att: np.ndarray, proven: bool, status: str,
                actuated: bool = False) -> DomainBound:
    att = float(np.linalg.norm(b_att, 2))
    if proven:
        upper = max(float(norm2_upper_nonneg(b[None, :, :])[0]), att)
        source = _ACTUATED_B if actuated else "robocert.certifier.proven.prove_b"
        return DomainBound(upper, att, None, True, upper, status, _rel_gap(upper, att),
                           "||B|| (Lemma 2.4, norm2_upper_nonneg) of the b_ij proven by "
                           f"{source}; attained: ||B|| of the b_ij reached")
    value = float(np.linalg.norm(b, 2))
    how = (f"||B|| of the b_ij bounded by {_ACTUATED_B} on the followed branch only; "
           "not proven" if actuated else "||B|| of the b_ij reached by multi-start IPOPT; "
           "not proven")
    return DomainBound(value, att, None, False, None, status, _rel_gap(value, att), how)


# ------------------------------------------------------------------------ certificate
def certify_domain(robot: Any, spec: DomainSpec) -> DomainCertificate:
    """Certify the box ``spec.lower <= q' <= spec.upper`` (Theorems 5.1-5.2, section 5.5).

    Args:
        robot: a :class:`robocert.dynamics.closed.ClosedChainRobot`.
        spec: the box and settings.

    Returns:
        :class:`DomainCertificate`.

    Raises:
        TaskFileError: the box does not have n' entries.
        DomainRefusedError: D' misses the manifold phi(q') = 0, or holds a singular
            configuration of it (witness attached).
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    nf = robot.n_full
    revolute = revolute_mask(robot)
    if spec.lower.size != nf:
        raise TaskFileError(spec.source, "DomainSpec", "lower",
                            f"expected {nf} entries (n' of {robot.name}), got {spec.lower.size}")
    box = spec.box
    actuated = spec.cover == "actuated"
    if actuated:   # cover of the actuated coordinates: no grid over all of q'
        sample = branch_manifold_sample(robot, box.lower, box.upper, n_grid=spec.n_grid)
    else:
        _check_covering(robot, spec)
        sample = sample_manifold(robot, box.lower, box.upper, n_grid=spec.n_grid)
    if not len(sample.points):
        q, res = closest_point(robot, box.lower, box.upper, seed=spec.seed)
        if res > FEASIBLE_TOL:
            raise DomainRefusedError(
                f"{box_fields(spec)}: D' contains no point of the constraint manifold "
                f"phi(q') = 0: the point of D' closest to it is q' = {_fmt(q, revolute)} "
                f"with ||phi|| = {res:.3g} m; move or enlarge the box", witness=q)
        sample = ManifoldSample(q[None, :], inverse_norms(robot, q[None, :]), sample.n_grid,
                                sample.n_solves)
    if np.isinf(sample.inv_norm).any():
        k = int(np.flatnonzero(np.isinf(sample.inv_norm))[0])
        _singular_check(robot, sample.points[k], 0.0, "point of the covering",
                        box_fields(spec))
    mid = 0.5 * (box.lower + box.upper)
    n = robot.n
    k_mid = int(np.lexsort((np.max(np.abs(sample.points[:, n:] - mid[n:]), axis=1),
                            np.max(np.abs(sample.points[:, :n] - mid[:n]), axis=1)))[0])
    centre = {"q": sample.points[k_mid], "inv_norm": float(sample.inv_norm[k_mid])}
    timings["covering"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    if actuated:
        c1, branch = actuated_c1(robot, box.lower, box.upper, spec.rel_gap, prove=spec.prove)
        c1_cover = None   # an actuated cover records its cells (actuated_proofs)
    else:
        c1, c1_cover = _certify_c1(robot, spec, sample)
    timings["c1"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    funcs = _entry_functions(robot)
    if actuated:
        b_dom, b_dom_att, dom_proven, dom_status, dom_cells = actuated_b_matrix(
            robot, branch, box.lower, box.upper, grow=0.0, rel_gap=max(spec.rel_gap, 0.01))
        dom_covers: dict[str, CoverRecord] = {}
    else:
        b_dom, b_dom_att, dom_proven, dom_status, dom_covers = _b_matrix(robot, funcs, box,
                                                                         spec)
    c2_dom = _norm_bound(b_dom, b_dom_att, dom_proven, dom_status, actuated)
    # r'_0 >= the final r': c2 over the grown box is >= the attained c2 over D'. The box
    # is grown by r'_0 + e so that the balls of restarted initiations (centres up to e
    # off the manifold, restart_radii) fit as well.
    r0 = spec.zeta1 / (c1.value * c2_dom.attained) if c2_dom.attained > 0.0 else 0.0
    grown = box.grown(r0 + spec.e)
    if actuated:
        b_up, b_att, proven, status, grown_cells = actuated_b_matrix(
            robot, branch, box.lower, box.upper, grow=r0 + spec.e,
            rel_gap=max(spec.rel_gap, 0.01), cells=dom_cells.cover,
            max_boxes=dom_cells.cells + GROWN_CELLS)
        covers: dict[str, CoverRecord] = {}
    else:
        b_up, b_att, proven, status, covers = _b_matrix(robot, funcs, grown, spec)
    b_up, b_att = np.maximum(b_up, b_dom), np.maximum(b_att, b_dom_att)
    region = (f"within r'_0 + e = {r0 + spec.e:.4g} rad of the manifold in D'" if actuated
              else f"over D' grown by r'_0 + e = {r0 + spec.e:.4g} rad")
    c2 = _norm_bound(b_up, b_att, proven and dom_proven, f"{status}; {region}", actuated)
    timings["c2"] = time.perf_counter() - t1

    r_prime, zeta2, r = radii(c1.value, c2.value, spec.zeta1)
    qdot_max, Ti_max, given = period_and_speed(r, spec.qdot_max, spec.Ti)
    m, m_bound = iterations(c1.value, r, spec.zeta1, spec.e)
    ra_prime, _, ra = radii(c1.attained, c2.attained, spec.zeta1)
    qa, Ta, _ = period_and_speed(ra, spec.qdot_max, spec.Ti)
    ma, mba = iterations(c1.attained, ra, spec.zeta1, spec.e)
    attained = {"r_prime": ra_prime, "r": ra, "qdot_max": qa, "Ti_max": Ta,
                "f_i_min": frequency_min(Ta), "m": ma, "m_bound": mba}
    restart = restart_radii(c1.value, c2.value, spec.zeta1, spec.e, r0 + spec.e,
                            spec.qdot_max, spec.Ti)
    notes = []
    if not restart["valid"]:
        notes.append(f"restarts from the previous iterate are not covered: {restart['reason']}")
    if spec.e > 0.1 * r_prime:
        notes.append(f"e = {spec.e:g} rad is more than 10% of r' = {r_prime:.4g} rad "
                     "(Theorem 5.2 asks for e negligible against r')")
    if actuated:
        proofs = actuated_proofs(robot, branch, c1.value if c1.proven else None,
                                 (c2.value, grown_cells) if c2.proven else None,
                                 (c2_dom.value, dom_cells) if c2_dom.proven else None,
                                 (box.lower, box.upper))
    else:
        proofs = domain_proofs(
            (c1.value, c1_cover) if c1_cover is not None else None,
            (c2.value, covers) if c2.proven and covers else None,
            (c2_dom.value, dom_covers) if c2_dom.proven and dom_covers else None,
            (box.lower, box.upper), (grown.lower, grown.upper))
    if not (c1.proven and c2.proven):
        notes.append("c1 and/or c2 are not proven (local optima only): r, Ti_max and m "
                     "rest on attained values")
    return DomainCertificate(
        robot=robot.name, domain=box, zeta1=spec.zeta1, e=spec.e, c1=c1, c2=c2, B=b_up,
        B_attained=b_att, c2_domain=c2_dom, B_domain=b_dom, c2_box=grown, zeta2=zeta2,
        r_prime=r_prime, r=r, qdot_max=qdot_max, Ti_max=Ti_max,
        f_i_min=frequency_min(Ti_max), m=m, m_bound=m_bound, given=given, attained=attained,
        n_samples=len(sample.points),
        time_s=time.perf_counter() - t0, timings=timings, centre=centre, notes=tuple(notes),
        revolute=revolute, restart=restart, proofs=proofs)
