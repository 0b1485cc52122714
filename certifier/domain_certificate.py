"""The result of the domain certificate: :class:`DomainCertificate` and its bounds.

:meth:`DomainCertificate.to_dict` is the content of certificate.json (without its
``task`` and ``source`` entries); :meth:`DomainCertificate.from_dict` rebuilds the
object from it. The computation is :func:`robocert.certifier.domain.certify_domain`.
Units: rad, rad/s, s, Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.certifier.domain_spec import Box
from robocert.certifier.json_fields import domain_fail as _fail
from robocert.certifier.json_fields import get as _get
from robocert.certifier.json_fields import number as _number
from robocert.certifier.json_fields import of_type as _typed
from robocert.certifier.proof_record import BoundProof
from robocert.certifier.speed_map_result import SpeedMap
from robocert.io import to_jsonable

__all__ = ["DomainBound", "DomainCertificate"]

#: Keys of a radius block (``restart``, ``attained``) that JSON writes as null when
#: infinite (c2 = 0), and the value null stands for.
_UNBOUNDED = {"r_prime": math.inf, "r": math.inf, "qdot_max": math.inf, "Ti_max": math.inf,
              "f_i_min": math.inf, "m_bound": -math.inf}


# ------------------------------------------------------------------------ from JSON
def _unnull(v: Any) -> Any:
    return math.inf if v is None else [_unnull(x) for x in v] if isinstance(v, list) else v


def _array(d: Any, key: str, where: str = "", optional: bool = False) -> np.ndarray | None:
    """A (nested) list of numbers as a float array; null entries read as +inf."""
    v = _get(d, key, where)
    if v is None and optional:
        return None
    path = f"{where}.{key}" if where else key
    if not isinstance(v, list):
        raise _fail(path, f"expected a list of numbers, got {type(v).__name__}")
    try:
        return np.asarray(_unnull(v), dtype=float)
    except (TypeError, ValueError) as err:
        raise _fail(path, f"expected a list of numbers ({err})") from None


def _radius_block(d: dict[str, Any]) -> dict[str, Any]:
    """A ``restart`` or ``attained`` block with its nulls read back as non-finite."""
    return {k: (_UNBOUNDED[k] if v is None and k in _UNBOUNDED else v) for k, v in d.items()}


# ------------------------------------------------------------------------------ data
@dataclass(frozen=True, eq=False)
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

    Two bounds are equal when their :meth:`to_dict` are.
    """

    value: float
    attained: float
    witness: np.ndarray | None
    proven: bool
    upper: float | None
    status: str
    gap: float = 0.0
    method: str = ""

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DomainBound):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite numbers as None)."""
        return to_jsonable({"value": self.value, "attained": self.attained,
                            "witness": self.witness, "proven": self.proven, "upper": self.upper,
                            "status": self.status, "gap": self.gap, "method": self.method})

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "") -> DomainBound:
        """Rebuild from :meth:`to_dict`; ``where`` names ``d`` in messages.

        Raises:
            CertificateError: a key is missing or has the wrong type (naming the field).
        """
        return cls(value=_number(d, "value", where), attained=_number(d, "attained", where),
                   witness=_array(d, "witness", where, optional=True),
                   proven=_typed(d, "proven", bool, where),
                   upper=_number(d, "upper", where, null=None),
                   status=_typed(d, "status", str, where), gap=_number(d, "gap", where),
                   method=_typed(d, "method", str, where))


@dataclass(frozen=True, eq=False)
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
        r_prime, r: radii of eqs. 5.16 and 5.19 (rad), rounded down (lower bounds of the
            exact values for the floats c1, c2, zeta1; :mod:`~robocert.certifier.realtime_radii`).
        qdot_max: admissible ||qdot|| (rad/s).
        Ti_max: largest initiation period r / qdot_max (s), the largest float at most the
            exact quotient (or the given T_i, qdot_max then the largest float <= r / T_i).
        f_i_min: smallest initiation frequency 1 / Ti_max (Hz), rounded up.
        m: iterations of eq. 5.3 (smallest integer satisfying eq. 5.24, at least 1, decided
            exactly for the printed r).
        m_bound: an upper bound of the right-hand side of eq. 5.24 (logarithms rounded
            outward).
        given: ``"qdot_max"`` or ``"Ti"``, the one taken from the spec.
        attained: r', r, Ti_max, f_i_min, m recomputed from the attained c1, c2 (what a
            local optimum alone would claim; not certified unless equal to the values).
        n_samples: points of the manifold covering used for starts and the plot.
        time_s: wall time of :func:`certify_domain` (s).
        timings: wall time of each step (s).
        centre: ``q`` (the point of the covering nearest the centre of D') and
            ``inv_norm`` (||psi_q'^{-1}|| there).
        notes: remarks (e.g. e not small against r', proof not run).
        revolute: which coordinates of q' are angles (file units degrees), or None.
        restart: Theorem 5.2 for starts from the previous iterate (:func:`restart_radii`).
        speed_map: the certified speed map over cells of D'
            (:mod:`robocert.certifier.speed_map`), or None when none was asked for (the
            ``speed_map`` key of :meth:`to_dict` is then absent).
        proofs: the proofs of the proven c1, c2 and c2_domain by name
            (:func:`robocert.certifier.proof_record_domain.domain_proofs`, or
            :func:`~robocert.certifier.proof_record_domain.actuated_proofs` for an actuated
            cover), written beside
            certificate.json (:func:`robocert.certifier.proof_record.write_proofs`); not
            part of :meth:`to_dict` (None when read back from JSON).
        proven (property): c1 and c2 both proven, i.e. r, Ti_max and m are certified.

    Two certificates are equal when their :meth:`to_dict` are.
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
    speed_map: SpeedMap | None = None
    proofs: dict[str, BoundProof] | None = None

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

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DomainCertificate):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """The content of certificate.json without its ``task`` and ``source`` entries:
        JSON-ready (lists, non-finite numbers as None; radians, seconds, hertz, with file
        units next to the boxes)."""
        c2 = self.c2.to_dict()
        c2.update({"B": self.B, "B_attained": self.B_attained,
                   "box": self.c2_box.to_dict(self.revolute),
                   "on_domain": {**self.c2_domain.to_dict(), "B": self.B_domain}})
        out = to_jsonable({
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
        })
        if self.speed_map is not None:
            out["speed_map"] = self.speed_map.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DomainCertificate:
        """Rebuild from :meth:`to_dict` or a certificate.json read back (its ``task`` and
        ``source`` entries and the derived ``proven``, ``Ti``, ``e_over_r_prime`` are
        ignored; null numbers read as the non-finite values they were written from). A
        ``speed_map`` block, when present, is read by :meth:`SpeedMap.from_dict`.

        Raises:
            CertificateError: not a domain certificate, or a key is missing or has the
                wrong type (the message names the field).
        """
        kind = _typed(d, "kind", str)
        if kind != cls.kind:
            raise _fail("kind", f"expected {cls.kind!r} (a domain certificate), got {kind!r}")
        dom = _typed(d, "domain", dict)
        c2 = _typed(d, "c2", dict)
        box = _typed(c2, "box", dict, "c2")
        on_domain = _typed(c2, "on_domain", dict, "c2")
        lower, upper = _array(dom, "lower", "domain"), _array(dom, "upper", "domain")
        revolute = None
        if "lower_file_units" in dom:
            # a revolute coordinate differs from its degrees unless 0, and lower < upper
            revolute = ~((_array(dom, "lower_file_units", "domain") == lower)
                         & (_array(dom, "upper_file_units", "domain") == upper))
        centre = dict(_typed(d, "centre", dict))
        if "q" in centre:
            centre = {**centre, "q": _array(centre, "q", "centre"),
                      "inv_norm": _number(centre, "inv_norm", "centre")}
        timings = _typed(d, "timings", dict)
        for k in timings:
            _number(timings, k, "timings")
        notes = _typed(d, "notes", list)
        if not all(isinstance(n, str) for n in notes):
            raise _fail("notes", "expected a list of strings")
        return cls(
            robot=_typed(d, "robot", str), domain=Box(lower, upper),
            zeta1=_number(d, "zeta1"), e=_number(d, "e"),
            c1=DomainBound.from_dict(_typed(d, "c1", dict), "c1"),
            c2=DomainBound.from_dict(c2, "c2"), B=_array(c2, "B", "c2"),
            B_attained=_array(c2, "B_attained", "c2"),
            c2_domain=DomainBound.from_dict(on_domain, "c2.on_domain"),
            B_domain=_array(on_domain, "B", "c2.on_domain"),
            c2_box=Box(_array(box, "lower", "c2.box"), _array(box, "upper", "c2.box")),
            zeta2=_number(d, "zeta2"), r_prime=_number(d, "r_prime"), r=_number(d, "r"),
            qdot_max=_number(d, "qdot_max"), Ti_max=_number(d, "Ti_max"),
            f_i_min=_number(d, "f_i_min"), m=_typed(d, "m", int),
            m_bound=_number(d, "m_bound", null=-math.inf), given=_typed(d, "given", str),
            attained=_radius_block(_typed(d, "attained", dict)),
            n_samples=_typed(d, "n_samples", int), time_s=_number(d, "time_s"),
            timings={k: float(v) for k, v in timings.items()}, centre=centre,
            notes=tuple(notes), revolute=revolute,
            restart=_radius_block(_typed(d, "restart", dict)),
            speed_map=SpeedMap.from_dict(_typed(d, "speed_map", dict))
            if "speed_map" in d else None)
