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
  come from a covering of the manifold in D' (:mod:`certifier.manifold`): a grid of the
  actuated coordinates, edges and corners included, with every assembly branch reaching
  into D'. The local optimum is only ``attained`` (a lower bound); the proven ``upper``
  comes from branch and bound with interval enclosures of psi_q' over boxes that the
  interval enclosure of phi does not exclude (:func:`certifier.proven.prove_c1`), which
  covers the whole of D'.
* b_ij >= ||d[psi_q']_ij / dq'|| (eq. 5.18) and c2 = ||B|| (eq. 5.17), step 5.3.
  The mean-value argument of the proof of Lemma 5.2 (eq. 5.20) runs along segments
  from q'_* to points of the ball B_r'(q'_*), which leaves D' when q'_* is near its
  boundary; the b_ij used are therefore maxima over D' grown by r'_0 in every
  coordinate, where r'_0 = zeta1 / (c1 c2(D')) >= r' (so the ball always lies in the
  grown box), plus e for restarted initiations (below). c2 over D' itself, as the
  seed defines it, is reported next to it. The proven b_ij come from
  :func:`certifier.proven.prove_b` (each ||grad||^2 searched over the coordinates it
  depends on, to relative gap :data:`B_REL_GAP`).
* r' = zeta1 / (c1 c2) (eq. 5.16), zeta2 = (1 - zeta1) r' (eq. 5.22),
  r = zeta2 / c1 = zeta1 (1 - zeta1) / (c1^2 c2) (eq. 5.19), step 5.4.
* T_i <= r / ||qdot||_max (eq. 5.23) or ||qdot||_max = r / T_i, and the smallest
  integer m >= ln(e (1 - zeta1) / (c1 r)) / ln(zeta1) (eq. 5.24; at least 1), step 5.5.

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
upper bound when the proof succeeds, else the attained value with ``proven`` false).
The certificate's own ``proven`` is true only when c1 and c2 both are; otherwise it is
issued as an estimate, marked so in certificate.json and report.md.

A box holding a singular configuration of the manifold (psi_q' singular), or no point
of it, is refused with :class:`robocert.errors.DomainRefusedError` and a witness.

Units: radians (metres for prismatic coordinates) and seconds in the API; the task
file gives the box in degrees (metres).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from certifier.interval import norm2_upper_nonneg
from certifier.manifold import (
    ManifoldSample,
    closest_point,
    inverse_norms,
    revolute_mask,
    sample_manifold,
)
from certifier.multistart import MultiStartNLP, sample_box
from certifier.proven import prove_b, prove_c1
from robocert.errors import CertificateError, DomainRefusedError, TaskFileError
from robocert.io import write_json
from robocert.provenance import source_block

__all__ = [
    "Box",
    "DomainBound",
    "DomainSpec",
    "DomainCertificate",
    "certify_domain",
    "c1_attained",
    "report_section",
    "plot_manifold",
    "run",
    "write_outputs",
    "DOMAIN_KEYS",
    "SEED_5_7",
]

#: Keys of the [domain] section of a task file.
DOMAIN_KEYS = ("lower", "upper", "zeta1", "e", "qdot_max", "Ti", "prove", "starts", "seed",
               "grid", "gap")

#: The RPDR case of section 5.7 of the Gunawardana thesis, as printed (reference only).
SEED_5_7: dict[str, Any] = {
    "lower_deg": (-30.0, 150.0, 95.0, -151.0), "upper_deg": (30.0, 210.0, 151.0, -95.0),
    "zeta1": 0.5, "e": 0.0005, "qdot_max": 6.0,
    "c1": 5.7, "c2": 1.17, "B": ((0.39, 0.39, 0.43, 0.43), (0.40, 0.40, 0.43, 0.43),
                                 (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
    "r_prime": 0.0154, "r": 0.0066, "Ti_max": 1.1e-3, "f_i_min": 910.0, "m_bound": 7.23,
    "m": 8, "Ti_experiment": 1e-3,
}

#: psi_q' is treated as singular when sigma_min <= this times max(1, sigma_max).
SINGULAR_RTOL = 1e-7
#: A point counts as on the manifold when ||phi(q')|| <= this (m).
FEASIBLE_TOL = 1e-8
#: Relative gap of each squared b_ij in the branch and bound (b_ij then has about half).
B_REL_GAP = 1e-4


# ------------------------------------------------------------------------------ data
@dataclass(frozen=True)
class Box:
    """A box of the full coordinates: ``lower <= q' <= upper`` (rad / m), shape (n',)."""

    lower: np.ndarray
    upper: np.ndarray

    def grown(self, delta: float) -> Box:
        """The box enlarged by ``delta`` (rad / m) on every side."""
        return Box(self.lower - delta, self.upper + delta)

    def to_dict(self, revolute: np.ndarray | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {"lower": self.lower, "upper": self.upper}
        if revolute is not None:
            out["lower_file_units"] = _file_units(self.lower, revolute)
            out["upper_file_units"] = _file_units(self.upper, revolute)
        return out


@dataclass(frozen=True)
class DomainBound:
    """A maximum over the domain: what was reached and what is asserted.

    Attributes:
        value: the number used downstream: ``upper`` when ``proven``, else ``attained``.
        attained: the quantity evaluated at ``witness`` (a lower bound of the maximum).
        witness: the point q' where ``attained`` was evaluated (rad / m), or None.
        proven: True when ``upper`` is a proven upper bound of the maximum.
        upper: proven upper bound (None when no proof was run or it failed).
        status: how the optimisations ended (solver statuses, branch-and-bound status).
        gap: (value - attained) / attained (0 when both vanish).
        method: the arguments behind ``attained`` and ``value``.
    """

    value: float
    attained: float
    witness: np.ndarray | None
    proven: bool
    upper: float | None
    status: str
    gap: float = 0.0
    method: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "attained": self.attained, "witness": self.witness,
                "proven": self.proven, "upper": self.upper, "status": self.status,
                "gap": self.gap, "method": self.method}


def _rel_gap(value: float, attained: float) -> float:
    if attained == 0.0:
        return 0.0 if value == 0.0 else math.inf
    return (value - attained) / abs(attained)


def _file_units(q: np.ndarray, revolute: np.ndarray) -> np.ndarray:
    return np.where(revolute, np.degrees(q), q)


def _validate(lower: np.ndarray, upper: np.ndarray, zeta1: float, e: float,
              qdot_max: float | None, Ti: float | None, fail: Any,
              labels: tuple[str, str] = ("qdot_max", "Ti")) -> None:
    """Shared checks of :class:`DomainSpec`; ``fail(field, reason)`` builds the error."""
    if lower.shape != upper.shape:
        raise fail("upper", f"has {upper.size} entries, lower has {lower.size}")
    bad = np.flatnonzero(lower >= upper)
    if bad.size:
        k = int(bad[0])
        raise fail("upper", f"entry {k + 1}: lower {lower[k]:g} >= upper {upper[k]:g} "
                            "(the box D' needs lower < upper in every coordinate)")
    if not 0.0 < zeta1 < 1.0:
        raise fail("zeta1", f"must satisfy 0 < zeta1 < 1 (Lemma 5.2), got {zeta1}")
    if not e > 0.0:
        raise fail("e", f"must be > 0, got {e}")
    if qdot_max is not None and Ti is not None:
        raise fail(labels[1], f"give either {labels[0]} or {labels[1]}, not both "
                              "(the other follows from eq. 5.23)")
    if qdot_max is None and Ti is None:
        raise fail(labels[0], f"missing: give {labels[0]} (rad/s) or {labels[1]} (s)")
    for name, val in zip(labels, (qdot_max, Ti), strict=True):
        if val is not None and not val > 0.0:
            raise fail(name, f"must be > 0, got {val}")


@dataclass(frozen=True)
class DomainSpec:
    """What to certify: the box D' and the settings of section 5.5.

    Attributes:
        lower, upper: the box D' on q' (rad / m), shape (n',), lower < upper.
        e: tolerance of the iteration (eq. 5.24), rad.
        zeta1: contraction factor, 0 < zeta1 < 1 (Lemma 5.2); 0.5 as in the seed.
        qdot_max: bound on ||qdot|| (rad/s); exactly one of qdot_max and Ti is given.
        Ti: initiation period (s).
        prove: run the interval branch and bound that proves c1 and the b_ij.
        n_starts: IPOPT starts per maximum (seeded).
        seed: seed of the random starts (same spec, same certificate).
        n_grid: grid points per actuated coordinate in the covering of the manifold.
        rel_gap: relative gap at which the branch and bound stops.
        source: where the spec came from (messages).
    """

    lower: np.ndarray
    upper: np.ndarray
    e: float
    zeta1: float = 0.5
    qdot_max: float | None = None
    Ti: float | None = None
    prove: bool = True
    n_starts: int = 8
    seed: int = 0
    n_grid: int = 41
    rel_gap: float = 0.002
    source: str = "<DomainSpec>"

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower, dtype=float).ravel()
        upper = np.asarray(self.upper, dtype=float).ravel()
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

        def fail(fld: str, reason: str) -> TaskFileError:
            return TaskFileError(self.source, "DomainSpec", fld, reason)

        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise fail("lower", "the box must be finite")
        _validate(lower, upper, self.zeta1, self.e, self.qdot_max, self.Ti, fail)
        if self.n_starts < 1 or self.n_grid < 2 or not 0.0 < self.rel_gap < 1.0:
            raise fail("n_starts", "need n_starts >= 1, n_grid >= 2 and 0 < rel_gap < 1")

    @property
    def box(self) -> Box:
        return Box(self.lower, self.upper)

    @classmethod
    def from_task(cls, task: Any, robot: Any = None) -> DomainSpec:
        """Read and validate the [domain] section of a task (box in degrees / metres).

        Args:
            task: a :class:`robocert.tasks.Task`.
            robot: the closed-chain robot (loaded from the task when None); it fixes n'
                and which coordinates are angles.

        Raises:
            TaskFileError: naming the task file (or ``--set``), ``[domain]`` and the field.
        """
        reader = task.reader("domain")
        if not task.has("domain"):
            raise reader.fail("lower", "missing [domain] section: a closed-chain robot is "
                                       "certified from a task file giving the box D' "
                                       "(see examples/tasks/rpdr_circle.toml)")
        reader.check_keys(DOMAIN_KEYS, ("lower", "upper", "e"))
        robot = task.robot() if robot is None else robot
        revolute = revolute_mask(robot)
        lower = reader.vector("lower", robot.n_full)
        upper = reader.vector("upper", robot.n_full)
        zeta1 = reader.number("zeta1", 0.5)
        e = reader.number("e")
        qdot_max = reader.optional_number("qdot_max")
        Ti = reader.optional_number("Ti")
        _validate(lower, upper, zeta1, e, qdot_max, Ti, reader.fail)
        scale = np.where(revolute, math.pi / 180.0, 1.0)
        return cls(lower=lower * scale, upper=upper * scale, e=e, zeta1=zeta1,
                   qdot_max=qdot_max, Ti=Ti, prove=reader.boolean("prove", True),
                   n_starts=reader.integer("starts", 8, minimum=1),
                   seed=reader.integer("seed", 0, minimum=0),
                   n_grid=reader.integer("grid", 41, minimum=2),
                   rel_gap=_read_gap(reader), source=task.source)


def _read_gap(reader: Any) -> float:
    gap = reader.number("gap", 0.002, positive=True)
    if gap >= 1.0:
        raise reader.fail("gap", f"must be < 1 (relative gap of the proof), got {gap}")
    return gap


def certificate_proven(data: dict[str, Any]) -> bool:
    """Whether a domain certificate read from JSON rests on proven c1 and c2.

    Its top-level ``proven`` (see :attr:`DomainCertificate.proven`), else
    ``c1.proven`` and ``c2.proven``; a missing flag counts as not proven.
    """
    if "proven" in data:
        return bool(data["proven"])
    return all(bool((data.get(c) or {}).get("proven", False)) for c in ("c1", "c2"))


def certified_rate(cert: dict[str, Any], key: str, path: str | Path,
                   restarts: bool = False) -> float:
    """``cert[key]`` of a certificate read from JSON (``"r"`` in rad, ``"qdot_max"`` in
    rad/s, ``"Ti_max"`` in s) as a float; with ``restarts``, from its ``restart`` block
    (:func:`restart_radii`) when that is valid.

    JSON has no infinity: the certificate writes r = inf (and then qdot_max =
    r / T_i = inf) as null. r is infinite exactly when c2 = 0 (psi_q' constant,
    eq. 5.3 exact after one step; :func:`radii`), so null with c2 = 0 is read as
    unbounded; null with c2 != 0 is refused.

    Raises:
        CertificateError: the value is missing or null while c2 is not 0.
    """
    rs = cert.get("restart") or {}
    src = rs if restarts and rs.get("valid") else cert
    val = src.get(key)
    if val is not None:
        return float(val)
    c2 = (cert.get("c2") or {}).get("value")
    if c2 is not None and float(c2) == 0.0:
        return math.inf
    raise CertificateError(f"{path}: '{key}' is null but c2 = {c2!r} is not 0, so it is not "
                           "an unbounded radius; the certificate is unusable, certify again")


def realtime_constants(cert: dict[str, Any], path: str | Path = "certificate.json"
                       ) -> tuple[float, int, float, bool]:
    """(Ti_max, m, r, restarts) of a domain certificate read from JSON, for a real-time
    loop that starts every initiation from the previous iterate: the ``restart`` block
    when it is valid (``restarts`` True), else Theorem 5.2 as printed, for exact starts.

    Raises:
        CertificateError: as :func:`certified_rate`.
    """
    rs = cert.get("restart") or {}
    restarts = bool(rs.get("valid"))
    m = (rs if restarts else cert).get("m")
    if isinstance(m, bool) or not isinstance(m, int):
        raise CertificateError(f"{path}: 'm' must be an integer, got {m!r}; certify again")
    return (certified_rate(cert, "Ti_max", path, restarts), m,
            certified_rate(cert, "r", path, restarts), restarts)


@dataclass(frozen=True)
class DomainCertificate:
    """The certificate of Theorems 5.1-5.2 for one box D' (all SI: rad, rad/s, s, Hz).

    Attributes:
        robot: robot name.
        domain: the box D'.
        zeta1, zeta2: the constants of Lemma 5.2 (eq. 5.22).
        e: tolerance of the iteration (rad).
        c1: bound of ||psi_q'^{-1}|| on the manifold in D' (Definition 5.1).
        c2: ||B|| (eq. 5.17) with the b_ij taken over ``c2_box`` (D' grown by r'_0).
        B, B_attained: the b_ij used (proven when ``c2.proven``) and reached, n' x n'.
        c2_domain: ||B|| with the b_ij over D' itself (eq. 5.18 as printed).
        B_domain: those b_ij.
        c2_box: the box over which the b_ij of ``B`` hold.
        r_prime, r: radii of eqs. 5.16 and 5.19 (rad).
        qdot_max: admissible ||qdot|| (rad/s).
        Ti_max: largest initiation period r / qdot_max (s).
        f_i_min: smallest initiation frequency 1 / Ti_max (Hz).
        m: iterations of eq. 5.3 (smallest integer satisfying eq. 5.24, at least 1).
        m_bound: the right-hand side of eq. 5.24.
        given: ``"qdot_max"`` or ``"Ti"``, the one taken from the spec.
        attained: r', r, Ti_max, f_i_min, m recomputed from the attained c1, c2 (what a
            local optimum alone would claim; not certified unless equal to the values).
        n_samples: points of the manifold covering used for starts and the plot.
        time_s: wall time of :func:`certify_domain` (s).
        timings: wall time of each step (s).
        notes: remarks (e.g. e not small against r', proof not run).
        restart: Theorem 5.2 for starts from the previous iterate (:func:`restart_radii`).
        proven (property): c1 and c2 both proven, i.e. r, Ti_max and m are certified.
    """

    robot: str
    domain: Box
    zeta1: float
    e: float
    c1: DomainBound
    c2: DomainBound
    B: np.ndarray
    B_attained: np.ndarray
    c2_domain: DomainBound
    B_domain: np.ndarray
    c2_box: Box
    zeta2: float
    r_prime: float
    r: float
    qdot_max: float
    Ti_max: float
    f_i_min: float
    m: int
    m_bound: float
    given: str
    attained: dict[str, float]
    n_samples: int
    time_s: float
    timings: dict[str, float] = field(default_factory=dict)
    centre: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    revolute: np.ndarray | None = None
    restart: dict[str, Any] = field(default_factory=dict)

    kind = "parallel"

    @property
    def Ti(self) -> float:
        """The initiation period to use (s): the given T_i, or r / qdot_max."""
        return self.Ti_max

    @property
    def proven(self) -> bool:
        """True when both c1 and c2 are proven upper bounds, so that r, Ti_max and m are
        certified; False when either rests on an attained (local) value only."""
        return bool(self.c1.proven and self.c2.proven)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (radians, seconds, hertz; file units next to the boxes)."""
        c2 = self.c2.to_dict()
        c2.update({"B": self.B, "B_attained": self.B_attained,
                   "box": self.c2_box.to_dict(self.revolute),
                   "on_domain": {**self.c2_domain.to_dict(), "B": self.B_domain}})
        return {
            "kind": self.kind, "robot": self.robot, "proven": self.proven,
            "units": "rad, rad/s, s, Hz (file units: deg for revolute, m for prismatic)",
            "domain": self.domain.to_dict(self.revolute),
            "c1": self.c1.to_dict(), "c2": c2, "zeta1": self.zeta1, "zeta2": self.zeta2,
            "r_prime": self.r_prime, "r": self.r, "qdot_max": self.qdot_max,
            "Ti_max": self.Ti_max, "Ti": self.Ti, "f_i_min": self.f_i_min, "e": self.e, "m": self.m,
            "m_bound": self.m_bound, "e_over_r_prime": self.e / self.r_prime,
            "given": self.given, "restart": self.restart, "attained": self.attained,
            "centre": self.centre,
            "n_samples": self.n_samples, "time_s": self.time_s, "timings": self.timings,
            "notes": list(self.notes),
        }


# ------------------------------------------------------------------------ arithmetic
def radii(c1: float, c2: float, zeta1: float) -> tuple[float, float, float]:
    """(r', zeta2, r) of eqs. 5.16, 5.22 and 5.19 (rad); all infinite when c2 = 0
    (psi_q' constant: eq. 5.3 is then exact after one step, from anywhere)."""
    if c2 == 0.0:
        return math.inf, math.inf, math.inf
    r_prime = zeta1 / (c1 * c2)
    zeta2 = (1.0 - zeta1) * r_prime
    return r_prime, zeta2, zeta2 / c1


def iterations(c1: float, r: float, zeta1: float, e: float) -> tuple[int, float]:
    """(m, bound): the smallest integer m >= 1 with m >= ln(e (1 - zeta1) / (c1 r)) / ln zeta1
    (eq. 5.24), and that right-hand side (-inf when r is infinite)."""
    if math.isinf(r):
        return 1, -math.inf
    bound = math.log(e * (1.0 - zeta1) / (c1 * r)) / math.log(zeta1)
    return max(1, math.ceil(bound)), bound


def restart_radii(c1: float, c2: float, zeta1: float, e: float, r0: float,
                  qdot_max: float | None = None, Ti: float | None = None) -> dict[str, Any]:
    """Theorem 5.2 when every initiation starts from the previous iterate (module docstring).

    Args:
        c1, c2, zeta1, e: the certificate's constants.
        r0: the growth of D' to the box over which the b_ij of c2 hold (rad).
        qdot_max, Ti: the one given in the spec (as for eq. 5.23).

    Returns:
        ``valid`` (False with a ``reason`` when e is too large for the argument), ``c1``
        (c1*), ``r_prime`` (r'*), ``r`` (r*), ``m``, ``m_bound``, ``qdot_max``, ``Ti_max``,
        ``f_i_min``.
    """
    if c2 == 0.0:
        out: dict[str, Any] = {"valid": True, "c1": c1, "r_prime": math.inf, "r": math.inf,
                               "m": 1, "m_bound": -math.inf}
    else:
        k = c1 * c2 * e
        if not k < 1.0:
            return {"valid": False, "reason": f"c1 c2 e = {k:.3g} >= 1"}
        c1s = c1 / (1.0 - k)
        rps = zeta1 / (c1s * c2)
        rs = ((1.0 - zeta1) * rps - (1.0 + zeta1) * e) / c1s
        if not rs > 0.0:
            return {"valid": False, "reason": f"(1 + zeta1) e = {(1 + zeta1) * e:.3g} rad is "
                                              f"not below (1 - zeta1) r'* = "
                                              f"{(1 - zeta1) * rps:.3g} rad"}
        if rps + e > r0:
            return {"valid": False, "reason": f"r'* + e = {rps + e:.4g} rad exceeds "
                                              f"{r0:.4g} rad, the growth of the box of c2"}
        m_bound = math.log(e / rps) / math.log(zeta1)
        out = {"valid": True, "c1": c1s, "r_prime": rps, "r": rs,
               "m": max(1, math.ceil(m_bound)), "m_bound": m_bound}
    qd, ti, _ = _velocity(out["r"], qdot_max, Ti)
    out.update(qdot_max=qd, Ti_max=ti, f_i_min=1.0 / ti if ti > 0.0 else math.inf)
    return out


def _velocity(r: float, qdot_max: float | None, Ti: float | None) -> tuple[float, float, str]:
    """(qdot_max, Ti_max, given) from eq. 5.23 with equality."""
    if qdot_max is not None:
        return qdot_max, r / qdot_max, "qdot_max"
    return r / Ti, Ti, "Ti"


# ------------------------------------------------------------------------------- c1
def _diverse(points: np.ndarray, order: np.ndarray, k: int, min_dist: float) -> list[int]:
    chosen: list[int] = []
    for i in order:
        if all(np.max(np.abs(points[i] - points[j])) > min_dist for j in chosen):
            chosen.append(int(i))
        if len(chosen) == k:
            break
    return chosen


def _singular_check(robot: Any, q: np.ndarray, smin: float, what: str) -> None:
    smax = float(np.linalg.norm(robot.psi_jac(q), 2))
    if smin <= SINGULAR_RTOL * max(1.0, smax):
        raise DomainRefusedError(
            f"D' contains a singular configuration of the constraint manifold ({what}): "
            f"psi_q' has sigma_min = {smin:.3g} (det = {robot.det_psi_jac(q):.3g}) at q' = "
            f"{_fmt(q, revolute_mask(robot))}, ||phi|| = {np.linalg.norm(robot.phi(q)):.2g}; "
            "no finite c1 exists (Definition 5.1): shrink D' or redefine the trajectory "
            "(step 5.1 of section 5.5)", witness=q)


def _fmt(q: np.ndarray, revolute: np.ndarray) -> str:
    vals = _file_units(np.asarray(q, dtype=float), revolute)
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


def _certify_c1(robot: Any, spec: DomainSpec, sample: ManifoldSample) -> DomainBound:
    box = spec.box
    att, wit, status = c1_attained(robot, box, sample, spec.n_starts, spec.seed)
    _singular_check(robot, wit, 1.0 / att, "minimum of sigma_min over the manifold")
    ipopt = ("attained: multi-start IPOPT on min ||psi_q' x||^2, ||x|| = 1, phi = 0 from the "
             "covering of the manifold")
    if not spec.prove:
        return DomainBound(att, att, wit, False, None, status + "; no proof run (prove = false)",
                           0.0, ipopt + "; not proven")
    res = prove_c1(robot, (box.lower, box.upper), rel_gap=spec.rel_gap, seed=spec.seed,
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
                       f"certifier.proven.prove_c1 ({res.method})")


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
              spec: DomainSpec) -> tuple[np.ndarray, np.ndarray, bool, str]:
    """(B used, B attained, proven, status) over ``box`` (eq. 5.18)."""
    nf = robot.n_full
    if spec.prove:
        bm = prove_b(robot, (box.lower, box.upper), rel_gap=B_REL_GAP, seed=spec.seed)
        searched = set(bm.entry_status)
        proven = bool(np.isfinite(bm.upper).all() and searched == set(funcs)
                      and searched == set(bm.witness))
        kinds = sorted(set(bm.entry_status.values()))
        status = (f"{len(funcs)} non-constant entries of psi_q'; certifier.proven.prove_b "
                  "branch and bound: " + ", ".join(kinds))
        return bm.upper.copy(), bm.attained.copy(), proven, status
    b_up = np.zeros((nf, nf))
    b_att = np.zeros((nf, nf))
    statuses = []
    for (i, j), f in funcs.items():
        b_att[i, j], st = _entry_local(f, box, spec.n_starts, spec.seed)
        b_up[i, j] = b_att[i, j]
        statuses.append(st)
    kinds = sorted(set(statuses))
    status = f"{len(funcs)} non-constant entries of psi_q'; IPOPT: " + ", ".join(kinds)
    return b_up, b_att, False, status


def _norm_bound(b: np.ndarray, b_att: np.ndarray, proven: bool, status: str) -> DomainBound:
    att = float(np.linalg.norm(b_att, 2))
    if proven:
        upper = max(float(norm2_upper_nonneg(b[None, :, :])[0]), att)
        return DomainBound(upper, att, None, True, upper, status, _rel_gap(upper, att),
                           "||B|| (Lemma 2.4, norm2_upper_nonneg) of the b_ij proven by "
                           "certifier.proven.prove_b; attained: ||B|| of the b_ij reached")
    value = float(np.linalg.norm(b, 2))
    return DomainBound(value, att, None, False, None, status, _rel_gap(value, att),
                       "||B|| of the b_ij reached by multi-start IPOPT; not proven")


# ------------------------------------------------------------------------ certificate
def certify_domain(robot: Any, spec: DomainSpec) -> DomainCertificate:
    """Certify the box ``spec.lower <= q' <= spec.upper`` (Theorems 5.1-5.2, section 5.5).

    Args:
        robot: a :class:`dynamics.closed.ClosedChainRobot`.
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
    sample = sample_manifold(robot, box.lower, box.upper, n_grid=spec.n_grid)
    if not len(sample.points):
        q, res = closest_point(robot, box.lower, box.upper, seed=spec.seed)
        if res > FEASIBLE_TOL:
            raise DomainRefusedError(
                f"D' contains no point of the constraint manifold phi(q') = 0: the point of "
                f"D' closest to it is q' = {_fmt(q, revolute)} with ||phi|| = {res:.3g} m",
                witness=q)
        sample = ManifoldSample(q[None, :], inverse_norms(robot, q[None, :]), sample.n_grid,
                                sample.n_solves)
    if np.isinf(sample.inv_norm).any():
        k = int(np.flatnonzero(np.isinf(sample.inv_norm))[0])
        _singular_check(robot, sample.points[k], 0.0, "point of the covering")
    mid = 0.5 * (box.lower + box.upper)
    n = robot.n
    k_mid = int(np.lexsort((np.max(np.abs(sample.points[:, n:] - mid[n:]), axis=1),
                            np.max(np.abs(sample.points[:, :n] - mid[:n]), axis=1)))[0])
    centre = {"q": sample.points[k_mid], "inv_norm": float(sample.inv_norm[k_mid])}
    timings["covering"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    c1 = _certify_c1(robot, spec, sample)
    timings["c1"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    funcs = _entry_functions(robot)
    b_dom, b_dom_att, dom_proven, dom_status = _b_matrix(robot, funcs, box, spec)
    c2_dom = _norm_bound(b_dom, b_dom_att, dom_proven, dom_status)
    # r'_0 >= the final r': c2 over the grown box is >= the attained c2 over D'. The box
    # is grown by r'_0 + e so that the balls of restarted initiations (centres up to e
    # off the manifold, restart_radii) fit as well.
    r0 = spec.zeta1 / (c1.value * c2_dom.attained) if c2_dom.attained > 0.0 else 0.0
    grown = box.grown(r0 + spec.e)
    b_up, b_att, proven, status = _b_matrix(robot, funcs, grown, spec)
    b_up, b_att = np.maximum(b_up, b_dom), np.maximum(b_att, b_dom_att)
    c2 = _norm_bound(b_up, b_att, proven and dom_proven,
                     f"{status}; over D' grown by r'_0 + e = {r0 + spec.e:.4g} rad")
    timings["c2"] = time.perf_counter() - t1

    r_prime, zeta2, r = radii(c1.value, c2.value, spec.zeta1)
    qdot_max, Ti_max, given = _velocity(r, spec.qdot_max, spec.Ti)
    m, m_bound = iterations(c1.value, r, spec.zeta1, spec.e)
    ra_prime, _, ra = radii(c1.attained, c2.attained, spec.zeta1)
    qa, Ta, _ = _velocity(ra, spec.qdot_max, spec.Ti)
    ma, mba = iterations(c1.attained, ra, spec.zeta1, spec.e)
    attained = {"r_prime": ra_prime, "r": ra, "qdot_max": qa, "Ti_max": Ta,
                "f_i_min": 1.0 / Ta, "m": ma, "m_bound": mba}
    restart = restart_radii(c1.value, c2.value, spec.zeta1, spec.e, r0 + spec.e,
                            spec.qdot_max, spec.Ti)
    notes = []
    if not restart["valid"]:
        notes.append(f"restarts from the previous iterate are not covered: {restart['reason']}")
    if spec.e > 0.1 * r_prime:
        notes.append(f"e = {spec.e:g} rad is more than 10% of r' = {r_prime:.4g} rad "
                     "(Theorem 5.2 asks for e negligible against r')")
    if not (c1.proven and c2.proven):
        notes.append("c1 and/or c2 are not proven (local optima only): r, Ti_max and m "
                     "rest on attained values")
    return DomainCertificate(
        robot=robot.name, domain=box, zeta1=spec.zeta1, e=spec.e, c1=c1, c2=c2, B=b_up,
        B_attained=b_att, c2_domain=c2_dom, B_domain=b_dom, c2_box=grown, zeta2=zeta2,
        r_prime=r_prime, r=r, qdot_max=qdot_max, Ti_max=Ti_max, f_i_min=1.0 / Ti_max, m=m,
        m_bound=m_bound, given=given, attained=attained, n_samples=len(sample.points),
        time_s=time.perf_counter() - t0, timings=timings, centre=centre, notes=tuple(notes),
        revolute=revolute, restart=restart)


# ---------------------------------------------------------------------------- report
def _is_seed_case(cert: DomainCertificate) -> bool:
    if cert.revolute is None or cert.domain.lower.size != 4 or not cert.revolute.all():
        return False
    return bool(np.allclose(np.degrees(cert.domain.lower), SEED_5_7["lower_deg"], atol=1e-9)
                and np.allclose(np.degrees(cert.domain.upper), SEED_5_7["upper_deg"],
                                atol=1e-9)
                and cert.zeta1 == SEED_5_7["zeta1"] and cert.e == SEED_5_7["e"]
                and cert.given == "qdot_max" and cert.qdot_max == SEED_5_7["qdot_max"])


def seed_consistency() -> dict[str, float]:
    """The seed's own numbers of section 5.7 run through eqs. 5.16, 5.19, 5.23, 5.24."""
    s = SEED_5_7
    r_prime, _, r = radii(s["c1"], s["c2"], s["zeta1"])
    m, m_bound = iterations(s["c1"], s["r"], s["zeta1"], s["e"])
    return {"r_prime_516": r_prime, "r_519": r, "r_prime_if_c1_squared": s["zeta1"] / s["c1"] ** 2,
            "Ti_523": s["r"] / s["qdot_max"], "m_bound_524": m_bound, "m_524": m,
            "B_norm": float(np.linalg.norm(np.array(s["B"]), 2))}


def _g(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def report_section(cert: DomainCertificate, png_name: str | None = None) -> str:
    """Markdown section: the steps of section 5.5 with our numbers (and the seed's for
    the RPDR case of section 5.7)."""
    rev = cert.revolute if cert.revolute is not None else np.ones(cert.domain.lower.size, bool)
    seed = _is_seed_case(cert)
    lo, hi = _file_units(cert.domain.lower, rev), _file_units(cert.domain.upper, rev)
    box = ", ".join(f"{a:g} <= q{k + 1}' <= {b:g}" for k, (a, b) in enumerate(zip(lo, hi,
                                                                                   strict=True)))
    s = SEED_5_7
    a = cert.attained
    rows = [
        ("1", "D' (deg / m)", "same box" if seed else "", box, ""),
        ("2", "c1 = max ||psi_q'^-1|| on phi = 0", _g(s["c1"]) if seed else "",
         f"{_g(cert.c1.value, 5)} ({'proven' if cert.c1.proven else 'NOT proven'})",
         _g(cert.c1.attained, 5)),
        ("3", "c2 = ||B||, b_ij over D' (eqs. 5.17-5.18)", _g(s["c2"]) if seed else "",
         f"{_g(cert.c2_domain.value, 4)} ({'proven' if cert.c2_domain.proven else 'NOT proven'})",
         _g(cert.c2_domain.attained, 4)),
        ("3", "c2 used: b_ij over D' grown by r'_0", "",
         f"{_g(cert.c2.value, 4)} ({'proven' if cert.c2.proven else 'NOT proven'})",
         _g(cert.c2.attained, 4)),
        ("4", "r' (eq. 5.16), rad", _g(s["r_prime"]) if seed else "", _g(cert.r_prime),
         _g(a["r_prime"])),
        ("4", "r (eq. 5.19), rad", _g(s["r"]) if seed else "", _g(cert.r), _g(a["r"])),
    ]
    if cert.given == "qdot_max":
        rows += [("5", "Ti_max = r / ||qdot||max, ms", _g(1e3 * s["Ti_max"]) if seed else "",
                  _g(1e3 * cert.Ti_max), _g(1e3 * a["Ti_max"])),
                 ("5", "f_i >= 1 / Ti_max, Hz", _g(s["f_i_min"]) if seed else "",
                  _g(cert.f_i_min), _g(a["f_i_min"]))]
    else:
        rows += [("5", "||qdot||max = r / Ti, rad/s", "", _g(cert.qdot_max),
                  _g(a["qdot_max"]))]
    rows.append(("5", "m (eq. 5.24)", f"{s['m']} ({s['m_bound']})" if seed else "",
                 f"{cert.m} ({cert.m_bound:.3f})", f"{a['m']} ({a['m_bound']:.3f})"))
    rs = cert.restart
    if rs.get("valid"):
        speed = (("Ti_max, ms", _g(1e3 * rs["Ti_max"])) if cert.given == "qdot_max"
                 else ("||qdot||max, rad/s", _g(rs["qdot_max"])))
        rows += [("restart", "c1* = c1 / (1 - c1 c2 e), r'*, r*, rad", "",
                  f"{_g(rs['c1'], 5)}, {_g(rs['r_prime'])}, {_g(rs['r'])}", ""),
                 ("restart", f"{speed[0]}; m*", "", f"{speed[1]}; {rs['m']} "
                  f"({rs['m_bound']:.3f})", "")]
    elif rs:
        rows.append(("restart", "starts from the previous iterate", "",
                     f"not covered: {rs['reason']}", ""))
    lines = [
        "## Domain of validity of q' = sigma(q) (Theorems 5.1-5.2)", "",
        ("Status: **proven** (c1 and c2 are proven upper bounds; r, Ti_max and m are "
         "certified)." if cert.proven else
         "Status: **NOT proven** (c1 and/or c2 are attained values only; r, Ti_max and m "
         "are estimates, not a certificate)."), "",
        f"Robot: {cert.robot}. zeta1 = {cert.zeta1:g}, e = {cert.e:g} rad, "
        + (f"||qdot|| <= {cert.qdot_max:g} rad/s (given)." if cert.given == "qdot_max"
           else f"Ti = {1e3 * cert.Ti_max:g} ms (given)."),
        "",
        "'used' is what r, Ti and m are computed from: the proven upper bound when the proof "
        "succeeded, else the attained value. 'attained' is reached at a witness on the "
        "manifold (a lower bound of the true maximum). The 'restart' rows extend Theorem "
        "5.2 to initiations that start from the previous iterate (within e of sigma) "
        "instead of the exact solution, as a real-time loop does (see "
        "certifier/domain.py).", "",
        "| step | quantity | seed (section 5.7) | ours, used | ours, attained |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {a_} | {b_} | {c_} | {d_} | {e_} |" for a_, b_, c_, d_, e_ in rows]
    w = cert.c1.witness
    lines += ["", f"c1 witness (deg / m): {_fmt(w, rev) if w is not None else 'none'}; "
                  f"status: {cert.c1.status}.",
              f"b_ij used (row-wise): {np.round(cert.B, 4).tolist()}; over D': "
              f"{np.round(cert.B_domain, 4).tolist()}.",
              f"c2 status: {cert.c2.status}."]
    if seed:
        lines += ["", _seed_discussion(cert)]
    for note in cert.notes:
        lines.append(f"\nNote: {note}.")
    lines += ["", f"Certificate computed in {cert.time_s:.2f} s ("
              + ", ".join(f"{k} {v:.2f} s" for k, v in cert.timings.items())
              + f"); {cert.n_samples} points of the manifold in the covering."]
    if png_name:
        lines += ["", f"![manifold in D' coloured by ||psi_q'^-1||]({png_name})"]
    return "\n".join(lines) + "\n"


def _seed_discussion(cert: DomainCertificate) -> str:
    chk = seed_consistency()
    s = SEED_5_7
    w = np.degrees(cert.c1.witness) if cert.c1.witness is not None else None
    ti_ok = s["Ti_experiment"] <= cert.Ti_max
    parts = [
        "Comparison with the seed:",
        f"* c1: the maximum of ||psi_q'^-1|| on the manifold in D' is {cert.c1.attained:.4f} "
        + (f"at q' = {np.round(w, 3).tolist()} deg" if w is not None else "")
        + ", where the actuated joints q1, q2 sit at a corner of their range (the arms "
        f"spread apart); the seed's 5.7 is below it, so it is not a bound over D'. Near the "
        f"centre of D', at q' = {np.round(np.degrees(cert.centre['q']), 3).tolist()} deg, "
        f"||psi_q'^-1|| = {cert.centre['inv_norm']:.4f}: the seed's value matches the "
        "middle of the circle, not the maximum over D'. Our b_ij agree with the seed's row "
        "1 (0.39, 0.43); in row 2 the first two are 0.46 (on the face q3 = 95 deg of D', "
        "q1 near 24.5 deg), not 0.40.",
        f"* Seed consistency: with c1 = {s['c1']}, c2 = {s['c2']} eq. 5.16 gives "
        f"r' = {chk['r_prime_516']:.4f} rad, not {s['r_prime']}; the printed "
        f"{s['r_prime']} equals zeta1 / c1^2 = {chk['r_prime_if_c1_squared']:.4f}. Eq. 5.19 "
        f"gives r = {chk['r_519']:.5f} (printed {s['r']}), r / 6 = "
        f"{1e3 * chk['Ti_523']:.3f} ms (printed 1.1 ms), eq. 5.24 gives "
        f"{chk['m_bound_524']:.2f} -> m = {chk['m_524']} (printed {s['m_bound']}, {s['m']}); "
        f"||B|| of the printed B is {chk['B_norm']:.3f} (printed {s['c2']}).",
        "* The 1 kHz experiment of section 5.8 (Ti = 1 ms) "
        + ("is" if ti_ok else "is NOT")
        + f" covered by Theorem 5.2 with our numbers: Ti_max = {1e3 * cert.Ti_max:.3f} ms at "
        f"||qdot|| <= {cert.qdot_max:g} rad/s (f_i >= {cert.f_i_min:.0f} Hz); at Ti = 1 ms the "
        f"theorem covers ||qdot|| <= {cert.r / s['Ti_experiment']:.2f} rad/s. The theorem is "
        "sufficient only: the seed measured final errors near 1e-6 rad even at Ti = 10 ms.",
    ]
    return "\n".join(parts)


def plot_manifold(robot: Any, cert: DomainCertificate, sample: ManifoldSample,
                  path: str | Path) -> Path:
    """PNG of the covering of the manifold in D', coloured by ||psi_q'^-1||, witness marked.

    Left: the first two actuated coordinates; right: the first two passive ones (when
    there are two of each), in file units, with the box D' drawn.
    """
    from matplotlib.patches import Rectangle

    from robocert.plotting import figure, save

    rev = revolute_mask(robot)
    pts = _file_units(sample.points.T, rev[:, None]).T
    lo, hi = _file_units(cert.domain.lower, rev), _file_units(cert.domain.upper, rev)
    pairs = [(0, 1)] if robot.n >= 2 else [(0, robot.n)]
    if robot.n_full - robot.n >= 2:
        pairs.append((robot.n, robot.n + 1))
    fig, axes = figure(1, len(pairs), figsize=(6.2 * len(pairs), 5.2), squeeze=False)
    wit = None if cert.c1.witness is None else _file_units(cert.c1.witness, rev)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        sc = ax.scatter(pts[:, i], pts[:, j], c=sample.inv_norm, s=9, cmap="viridis")
        ax.add_patch(Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j], fill=False,
                               ec="k", ls="--", lw=1.2))
        if wit is not None:
            ax.plot(wit[i], wit[j], marker="*", ms=16, mfc="red", mec="k",
                    label=f"witness, ||psi_q'^-1|| = {cert.c1.attained:.3f}")
            ax.legend(loc="best", fontsize=8)
        ax.set_xlabel(f"{robot.full_names[i]} [{'deg' if rev[i] else 'm'}]")
        ax.set_ylabel(f"{robot.full_names[j]} [{'deg' if rev[j] else 'm'}]")
    fig.colorbar(sc, ax=axes[0].tolist(), label="||psi_q'(q')^-1||_2")
    fig.suptitle(f"{robot.name}: constraint manifold phi(q') = 0 inside D' "
                 f"(c1 = {cert.c1.value:.3f}, {'proven' if cert.c1.proven else 'not proven'})")
    return save(fig, path, dpi=100)


# ------------------------------------------------------------------------------- CLI
def write_outputs(robot: Any, task: Any, cert: DomainCertificate, spec: DomainSpec,
                  stage_dir: Path) -> dict[str, Any]:
    """Write certificate.json, report.md and domain_manifold.png for ``cert`` into
    ``stage_dir``; returns the JSON dict."""
    stage_dir = Path(stage_dir)
    sample = sample_manifold(robot, spec.lower, spec.upper, n_grid=max(spec.n_grid, 61))
    png = plot_manifold(robot, cert, sample, stage_dir / "domain_manifold.png")
    data = {"task": task.source, **cert.to_dict(), "source": source_block(task)}
    write_json(stage_dir / "certificate.json", data)
    (stage_dir / "report.md").write_text(
        f"# Certificate: {cert.robot}\n\nTask: {task.source}\n\n"
        + report_section(cert, png.name))
    return data


def run(robot: Any, task: Any, stage_dir: Path) -> dict[str, Any]:
    """``robocert certify`` for a closed-chain robot: certificate.json, report.md and
    domain_manifold.png in ``stage_dir``; returns the certificate as a dict.

    When c1 or c2 is not proven the certificate is still written (with
    ``proven = false``) and one warning line goes to stderr.
    """
    spec = DomainSpec.from_task(task, robot)
    cert = certify_domain(robot, spec)
    data = write_outputs(robot, task, cert, spec, stage_dir)
    if not cert.proven:
        which = " and ".join(k for k, b in (("c1", cert.c1), ("c2", cert.c2)) if not b.proven)
        print(f"robocert: warning: {task.source}: {which} not proven; certificate.json has "
              "proven = false (r, Ti_max and m rest on attained values)", file=sys.stderr)
    return data
