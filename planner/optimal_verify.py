"""Checks of an optimised trajectory on dense samples and with proven bounds.

:func:`verify_optimal` does not trust the solver. It samples the returned
spline q(t) (:class:`~robocert.planner.optimal_result.OptimalResult.path`)
``samples_per_interval`` times per collocation interval, knots included, and
checks at every sample: start and goal at rest, the via points passed, the
joint limits, ||qdot||_2 <= v_max (eq. 5.23 of the Gunawardana thesis),
per-joint velocity and acceleration, the torques of the model's inverse
dynamics (closed chains: reduced model at q' = sigma(q), qdot' = rho qdot,
eq. 4.10), q' inside D' and no singularity (det psi_q' keeps its sign). The
end effector is checked against every keep-out box on a grid 8 times finer,
each sample's distance to the box reduced by half the chord to its
neighbours (an estimate of the motion between samples, not a proof).

With ``proven=True`` it also hands the spline to
:func:`robocert.planner.guarantee.verify` as a path over s = t with the
uniform timing sdot = 1 (:func:`robocert.planner.timing.uniform_timing` on the
knots, which are the spline's knots): that gives upper bounds of ||qdot||,
|qdot_j|, |qddot_j| and |tau_j| valid *between* the samples too (the torque
bound proven when the box of states is, see that module) and the D' margin of
the passive coordinates. The spline's own coefficients give tighter proven
bounds of the rates (:func:`spline_rate_bounds`: convex hull of the Bezier
control points of qdot, the exact extremes of qdot_j and of the linear qddot)
and the exact range of the actuated coordinates (:func:`spline_range`); the
smaller of two upper bounds is used. The check of each quantity uses the
larger of the sampled value and its bound.

A check passes when value <= limit + tol max(1, |limit|) (``tol`` relative
for rates and torques, absolute in rad / m for positions; default 1e-6).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from robocert.errors import DomainExitError, PlanningError
from robocert.planner.guarantee import verify
from robocert.planner.optimal_result import position_function, sample_knot_path
from robocert.planner.timing import Limits, uniform_timing

__all__ = ["KeepOutBox", "OptimalCheck", "OptimalVerification", "verify_optimal",
           "keep_out_boxes", "box_distance", "joint_bounds", "spline_range",
           "spline_rate_bounds"]


#: Most pieces per collocation interval handed to the proof of the D' margin.
_MAX_SUBDIVISIONS = 64


@dataclass(frozen=True)
class KeepOutBox:
    """An axis-aligned box the end effector must stay out of (m, position coordinates)."""

    lower: np.ndarray
    upper: np.ndarray


def keep_out_boxes(boxes: Sequence[Any]) -> list[KeepOutBox]:
    """:class:`KeepOutBox` objects from boxes or (lower, upper) pairs.

    Raises:
        PlanningError: lower and upper differ in length or lower > upper.
    """
    out = []
    for k, b in enumerate(boxes):
        lo, hi = (b.lower, b.upper) if isinstance(b, KeepOutBox) else b
        lo, hi = np.asarray(lo, dtype=float).ravel(), np.asarray(hi, dtype=float).ravel()
        if lo.shape != hi.shape or np.any(lo > hi):
            raise PlanningError(f"keep-out box {k + 1} needs lower <= upper of equal length",
                                constraint=f"keep_out[{k + 1}]")
        out.append(KeepOutBox(lo, hi))
    return out


def box_distance(box: KeepOutBox, p: np.ndarray) -> np.ndarray:
    """Signed distances beyond the 2d faces of the box (M, 2d): lower faces, then upper.

    A point is outside the open box when the largest of them is >= 0.
    """
    d = len(box.lower)
    p = np.asarray(p, dtype=float)[:, :d]
    return np.hstack([box.lower - p, p - box.upper])


def joint_bounds(robot: Any, given: tuple[Any, Any] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Joint position limits of q (rad / m; -inf / inf where none): ``given`` or the file's."""
    n = robot.n
    if given is not None:
        return (np.asarray(given[0], dtype=float).reshape(n),
                np.asarray(given[1], dtype=float).reshape(n))
    if hasattr(robot, "lower_full"):
        return np.asarray(robot.lower_full)[:n], np.asarray(robot.upper_full)[:n]
    lo = getattr(robot, "lower", None)
    hi = getattr(robot, "upper", None)
    if lo is None or hi is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


@dataclass(frozen=True)
class OptimalCheck:
    """One check: its name, the worst value found, the limit, the time of the worst value.

    ``proven`` is True when the value is an upper bound valid between the samples.
    """

    name: str
    value: float
    limit: float
    t: float
    ok: bool
    proven: bool = False

    @property
    def excess(self) -> float:
        return self.value - self.limit

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "value": float(self.value), "limit": float(self.limit),
                "t": float(self.t), "ok": bool(self.ok), "proven": bool(self.proven)}


@dataclass
class OptimalVerification:
    """All checks of one trajectory (:func:`verify_optimal`).

    ``domain_margin_min`` is the smallest distance of q'(t) to the faces of D' (rad / m;
    inf without D'), a lower bound over continuous time when ``domain_margin_proven``
    (exact for the actuated coordinates, :func:`spline_range`; for the passive ones the
    bound of :func:`robocert.planner.guarantee.verify`).
    """

    checks: list[OptimalCheck]
    tolerance: float
    n_samples: int
    proven: bool
    notes: list[str] = field(default_factory=list)
    domain_margin_min: float = float("inf")
    domain_margin_proven: bool = False

    @property
    def failures(self) -> list[OptimalCheck]:
        return [c for c in self.checks if not c.ok]

    @property
    def ok(self) -> bool:
        return not self.failures

    def check(self, name: str) -> OptimalCheck:
        """The check called ``name`` (KeyError when there is none)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "tolerance": self.tolerance, "n_samples": self.n_samples,
                "proven": self.proven, "checks": [c.to_dict() for c in self.checks],
                "notes": list(self.notes),
                "domain_margin_min": (float(self.domain_margin_min)
                                      if np.isfinite(self.domain_margin_min) else None),
                "domain_margin_proven": bool(self.domain_margin_proven)}


class _Collector:
    """The checks made so far."""

    def __init__(self, tol: float, t: np.ndarray, estimated: set[str] | None = None) -> None:
        self.tol, self.t = tol, t
        self.checks: list[OptimalCheck] = []
        self.estimated = estimated or set()

    def add(self, name: str, values: np.ndarray, limit: float, upper: float | None = None,
            at: float | None = None) -> None:
        """Check max(values) and an upper bound between the samples (when given) against
        limit; ``at`` overrides the time reported (default: the sample of the maximum).
        The check counts as proven when the bound is given and not in ``estimated``."""
        k = int(np.argmax(values))
        value = float(values[k])
        proven = upper is not None and name not in self.estimated
        if upper is not None and upper > value:
            value = float(upper)
        ok = value <= limit + self.tol * max(1.0, abs(limit))
        when = float(self.t[k]) if at is None else float(at)
        self.checks.append(OptimalCheck(name, value, float(limit), when, ok, proven))


def verify_optimal(robot: Any, result: Any, limits: Limits, v_max: float | None = None, *,
                   joint_limits: tuple[Any, Any] | None = None,
                   domain: tuple[Any, Any] | None = None, keep_out: Sequence[Any] = (),
                   tool: Any = None, start: Any = None, goal: Any = None,
                   via: Sequence[Any] = (), samples_per_interval: int = 8, tol: float = 1e-6,
                   proven: bool = True, manifold: Any = None) -> OptimalVerification:
    """Check every constraint of an optimised trajectory (see the module docstring).

    Args:
        robot: the robot the trajectory was planned for.
        result: an :class:`~robocert.planner.optimal_result.OptimalResult` (its ``path``).
        limits: the limits to check (the original ones, not tightened targets).
        v_max: bound on ||qdot||_2 (rad/s); default ``limits.v_norm``.
        joint_limits: (lower, upper) of q; default the robot file's limits.
        domain: D' as (lower, upper) of q' (rad / m), or None.
        keep_out: end-effector boxes ((lower, upper) or :class:`KeepOutBox`).
        tool: the end-effector point in the last link frame (serial robots, m).
        start, goal: the requested end points (rad / m); default the result's own.
        via: via points the trajectory must pass (at some sample, within ``tol``).
        samples_per_interval: dense samples per collocation interval.
        tol: tolerance (see the module docstring).
        proven: add the proven bounds of :func:`robocert.planner.guarantee.verify`.
        manifold: :class:`~robocert.planner.domain_margin.ManifoldBounds` of a proven
            domain certificate (closed chains), passed on to that function.

    Raises:
        BranchSwitchError: q' = sigma(q) leaves the trajectory's branch, or
            det psi_q' changes sign (closed chains).
    """
    path = result.path
    n = robot.n
    vm = limits.v_norm if v_max is None else float(v_max)
    kt = np.asarray(result.knot_t, dtype=float)
    h = np.diff(kt)
    frac = np.arange(samples_per_interval) / samples_per_interval
    t = np.append((kt[:-1, None] + h[:, None] * frac).ravel(), kt[-1])
    boxes = keep_out_boxes(keep_out)
    point = position_function(robot, tool) if boxes else None
    s = sample_knot_path(robot, path, t, point)
    q, dq, ddq, qf, dqf = s["q"], s["dq"], s["ddq"], s["q_full"], s["dq_full"]
    col = _Collector(tol, t)
    notes: list[str] = []
    ends = (("start", 0, path(kt[0]) if start is None else start),
            ("goal", -1, path(kt[-1]) if goal is None else goal))
    for name, k, target in ends:
        err = np.linalg.norm(q[k] - np.asarray(target, dtype=float))
        col.add(name, np.array([max(err, float(np.linalg.norm(dq[k])))]), 0.0, at=float(t[k]))
    for k, p in enumerate(np.asarray(via, dtype=float).reshape(-1, n)):
        dist = np.linalg.norm(q - p, axis=1)
        i = int(np.argmin(dist))
        col.add(f"via[{k + 1}]", dist[i:i + 1], 0.0, at=float(t[i]))
    lo, hi = joint_bounds(robot, joint_limits)
    dom = None if domain is None else (np.asarray(domain[0], float), np.asarray(domain[1], float))
    bound: dict[str, float] = {}
    estimated: set[str] = set()
    if proven:
        bound, estimated, proven_notes = _proven_bounds(
            robot, result, replace(limits, v_norm=vm), dom, manifold, samples_per_interval)
        notes += proven_notes
        col.estimated = estimated
        q_min, q_max = spline_range(path)
        for j in range(n):
            bound[f"joint_lower[{j + 1}]"] = lo[j] - q_min[j]
            bound[f"joint_upper[{j + 1}]"] = q_max[j] - hi[j]
            if dom is not None:
                bound[f"domain_lower[{j + 1}]"] = dom[0][j] - q_min[j]
                bound[f"domain_upper[{j + 1}]"] = q_max[j] - dom[1][j]
    for j in range(n):
        if np.isfinite(lo[j]):
            col.add(f"joint_lower[{j + 1}]", lo[j] - q[:, j], 0.0,
                    bound.get(f"joint_lower[{j + 1}]"))
        if np.isfinite(hi[j]):
            col.add(f"joint_upper[{j + 1}]", q[:, j] - hi[j], 0.0,
                    bound.get(f"joint_upper[{j + 1}]"))
    if dom is not None:
        for j in range(qf.shape[1]):
            if np.isfinite(dom[0][j]):
                col.add(f"domain_lower[{j + 1}]", dom[0][j] - qf[:, j], 0.0,
                        bound.get(f"domain_lower[{j + 1}]"))
            if np.isfinite(dom[1][j]):
                col.add(f"domain_upper[{j + 1}]", qf[:, j] - dom[1][j], 0.0,
                        bound.get(f"domain_upper[{j + 1}]"))
    for name in [k for k in bound if k.startswith("domain[")]:
        col.add(name, np.array([0.0]), 0.0, bound[name])
    if np.isfinite(vm):
        col.add("qdot_norm", np.linalg.norm(dq, axis=1), vm, bound.get("qdot_norm"))
    tau = np.asarray(robot.fast("inverse_dynamics").batch(qf, dqf, ddq)).reshape(len(t), n)
    for j in range(n):
        for name, arr, lim in (("velocity", dq, limits.velocity[j]),
                               ("acceleration", ddq, limits.acceleration[j]),
                               ("torque", tau, limits.torque[j])):
            if np.isfinite(lim):
                col.add(f"{name}[{j + 1}]", np.abs(arr[:, j]), float(lim),
                        bound.get(f"{name}[{j + 1}]"))
    if hasattr(robot, "n_full"):
        det = np.asarray(robot.fast("det_psi_jac").batch(qf)).ravel()
        ref = np.sign(float(np.ravel(robot.det_psi_jac(robot.reference))[0]))
        col.add("singularity", (np.sign(det) != ref).astype(float), 0.0)
    if boxes:
        # the end effector on a grid 8 times finer, each sample widened by half the chord
        # to its neighbours (an estimate of the motion between samples)
        fine = np.append((kt[:-1, None] + h[:, None] * np.arange(8 * samples_per_interval)
                          / (8 * samples_per_interval)).ravel(), kt[-1])
        ee = sample_knot_path(robot, path, fine, point)["ee"]
        chord = np.linalg.norm(np.diff(ee, axis=0), axis=1)
        half = 0.5 * np.maximum(np.append(chord, 0.0), np.append(0.0, chord))
        fine_col = _Collector(tol, fine)
        for b, box in enumerate(boxes):
            fine_col.add(f"keep_out[{b + 1}]", half - np.max(box_distance(box, ee), axis=1),
                         0.0)
        col.checks += fine_col.checks
    margin, margin_proven = _domain_margin(col.checks, bound, dom, robot.n, qf)
    return OptimalVerification(col.checks, tol, len(t), proven and bool(bound), notes,
                               margin, margin_proven)


def _domain_margin(checks: list[OptimalCheck], bound: dict[str, float],
                   dom: tuple[np.ndarray, np.ndarray] | None, n: int, qf: np.ndarray
                   ) -> tuple[float, bool]:
    """The smallest distance of q' to the faces of D' and whether it is proven: the
    domain checks' values are excesses (the larger of sampled and bound), so their
    negatives are margins; the passive coordinates take the smaller of the sampled
    margin and the proven one of :func:`robocert.planner.guarantee.verify`."""
    if dom is None:
        return float("inf"), True
    margins = [-c.value for c in checks if c.name.startswith("domain")]
    proven = all(c.proven for c in checks
                 if c.name.startswith("domain") and int(c.name.split("[")[1][:-1]) <= n)
    if qf.shape[1] > n:
        passive = bound.get("passive_margin")
        if passive is not None:
            margins.append(passive)
        proven = proven and bool(bound.get("passive_margin_proven", 0.0))
    return (min(margins) if margins else float("inf")), proven


def spline_range(path: Any) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimum and maximum of every coordinate of a cubic spline over its whole range.

    On each piece q = c0 r^3 + c1 r^2 + c2 r + c3 (r in [0, h]); the extremes are at
    the ends or at the real roots of 3 c0 r^2 + 2 c1 r + c2 inside the piece.
    """
    c = np.asarray(path.spline.c)                       # (4, pieces, n)
    h = np.diff(path.spline.x)[:, None]
    a, b, cc = 3.0 * c[0], 2.0 * c[1], c[2]
    disc = b ** 2 - 4.0 * a * cc
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(a != 0.0, (-b + root) / (2.0 * a), np.where(b != 0.0, -cc / b, 0.0))
        r2 = np.where(a != 0.0, (-b - root) / (2.0 * a), 0.0)
    cands = [np.zeros_like(h) + 0.0 * cc, np.broadcast_to(h, cc.shape)]
    for r in (r1, r2):
        cands.append(np.where((disc >= 0.0) & (r > 0.0) & (r < h), r, 0.0))
    vals = np.stack([((c[0] * r + c[1]) * r + c[2]) * r + c[3] for r in cands])
    return vals.min(axis=(0, 1)), vals.max(axis=(0, 1))


def spline_rate_bounds(path: Any) -> tuple[float, np.ndarray, np.ndarray]:
    """Proven bounds of ||qdot||_2, |qdot_j| and |qddot_j| of a cubic spline q(t).

    On a piece qdot(r) = 3 c0 r^2 + 2 c1 r + c2 (r in [0, h]) is a quadratic Bezier
    curve with control points c2, c2 + h c1, qdot(h): the norm is at most the largest
    norm of the three (convex hull). Per joint the quadratic's exact maximum (ends and
    the vertex); qddot is linear, so its ends.

    Returns:
        (bound of ||qdot||, per-joint bound of |qdot_j|, per-joint bound of |qddot_j|).
    """
    c = np.asarray(path.spline.c)                       # (4, pieces, n)
    h = np.diff(path.spline.x)[:, None]
    b0, b1 = c[2], c[2] + h * c[1]
    b2 = 3.0 * c[0] * h ** 2 + 2.0 * c[1] * h + c[2]
    vnorm = max(float(np.max(np.linalg.norm(b, axis=1))) for b in (b0, b1, b2))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(c[0] != 0.0, -c[1] / (3.0 * c[0]), 0.0)
    r = np.clip(np.nan_to_num(r), 0.0, h)
    vertex = 3.0 * c[0] * r ** 2 + 2.0 * c[1] * r + c[2]
    vel = np.max(np.abs(np.stack([b0, b2, vertex])), axis=(0, 1))
    acc = np.max(np.abs(np.stack([2.0 * c[1], 6.0 * c[0] * h + 2.0 * c[1]])), axis=(0, 1))
    return vnorm, vel, acc


def _proven_bounds(robot: Any, result: Any, limits: Limits,
                   domain: tuple[np.ndarray, np.ndarray] | None, manifold: Any,
                   subdivisions: int) -> tuple[dict[str, float], set[str], list[str]]:
    """Upper bounds between samples from :func:`robocert.planner.guarantee.verify`.

    The spline is a path over s = t and the timing sdot = 1 on its knots (with a
    domain certificate's manifold constants, enough pieces per interval for the D'
    margin's proof, at most :data:`_MAX_SUBDIVISIONS`). The
    actuated coordinates are left unbounded there: their exact range is
    :func:`spline_range` (a box bound of a piece that starts at rest on a face
    would poke out of it). A D' exit that function finds (passive coordinates)
    is returned as the bound of that coordinate.
    """
    kt = np.asarray(result.knot_t, dtype=float)
    timing = uniform_timing(kt, float(kt[-1]))
    box = None
    if domain is not None and hasattr(robot, "n_full"):
        lo, hi = domain[0].copy(), domain[1].copy()
        lo[:robot.n], hi[:robot.n] = -np.inf, np.inf
        box = (lo, hi)
    notes: list[str] = []
    if manifold is not None and box is not None:
        # the proof of the passive margin steps c1 ||qdot|| h <= r' along the pieces
        # (robocert.planner.domain_margin): pieces short enough that it can
        vnorm = spline_rate_bounds(result.path)[0]
        need = 2.0 * manifold.c1 * vnorm * float(np.max(np.diff(kt))) / manifold.r_prime
        subdivisions = int(min(max(subdivisions, np.ceil(need)), _MAX_SUBDIVISIONS))
    try:
        ver, _ = verify(robot, result.path, timing, limits, box, subdivisions=subdivisions,
                        manifold=manifold)
    except DomainExitError as exc:
        # constraint "domain[<name of q'_j>]": report it per coordinate index
        label = str(exc.constraint).partition("[")[2].rstrip("]")
        names = list(getattr(robot, "full_names", None)
                     or [link.name for link in getattr(robot.desc, "links", [])])
        j = names.index(label) + 1 if label in names else 1
        notes.append(f"check between samples: {exc}")
        key = f"domain[{j}]"
        return {key: float(exc.excess or 0.0)}, set() if manifold is not None else {key}, notes
    # both are upper bounds; the spline's own (exact or convex-hull) bounds are tighter
    vnorm, vel, acc = spline_rate_bounds(result.path)
    out = {"qdot_norm": min(ver.qdot_norm_upper, vnorm),
           "passive_margin": float(ver.domain_margin_min),
           "passive_margin_proven": float(ver.domain_margin_proven)}
    for j in range(robot.n):
        out[f"velocity[{j + 1}]"] = min(float(ver.velocity_upper[j]), float(vel[j]))
        out[f"acceleration[{j + 1}]"] = min(float(ver.acceleration_upper[j]), float(acc[j]))
        out[f"torque[{j + 1}]"] = float(ver.torque_upper[j])
    estimated = set()
    if not ver.torque_proven:
        estimated |= {f"torque[{j + 1}]" for j in range(robot.n)}
        notes.append("torque bound between samples estimated, not proven")
    if box is not None and not ver.domain_margin_proven:
        notes.append("D' margin between samples estimated, not proven")
    return out, estimated, notes
