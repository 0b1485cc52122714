"""What every serial bound shares: its result, its settings, the context of one
certificate, the :class:`Bound` interface and the choice among proven candidates.

A new bound computation plugs in by subclassing :class:`Bound` (one ``compute`` method
returning a :class:`BoundResult`); see :mod:`robocert.certifier.bounds` for the meaning
of ``value``, ``attained``, ``proven`` and the proven ends ``upper`` / ``lower``.
"""

from __future__ import annotations

import os
import zlib
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.certifier.bounds.expansion import TrigExpansion, expand
from robocert.certifier.bounds.workspace import Workspace
from robocert.certifier.classes import Classification
from robocert.certifier.json_fields import typed
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError, ModelError

__all__ = [
    "BoundResult",
    "BoundOptions",
    "BoundContext",
    "Bound",
    "CANDIDATE_METHODS",
    "relative_gap",
    "pick_tightest",
    "bnb_details",
    "bnb_processes",
    "candidate_details",
    "merge_attained",
    "typed",
    "optional_number",
    "optional_numbers",
]


@dataclass
class BoundResult:
    """One bound of the certificate (see the module docstring for the meaning of fields).

    Attributes:
        name: e.g. ``"gamma"``.
        value: asserted bound (None when no bound exists or none could be issued).
        attained: extreme reached at ``witness`` (largest; smallest for sigma1).
        witness: the configuration q (rad / m) where ``attained`` is reached.
        method: how ``value`` was obtained.
        proven: ``value`` follows from a sound argument.
        formula: the seed's closed form, where one exists.
        upper: proven upper bound of a maximised quantity (sigma2, gamma, beta, c4;
            equals ``value`` when proven); None for sigma1.
        lower: proven lower bound of a minimised quantity (sigma1: lambda_min(D(q))
            over W; equals ``value`` when proven); None for the maximisation bounds.
        gap: relative distance |value - attained| / |attained|.
        status: optimisation status, e.g. ``"12/12 starts converged"``.
        scope: ``"global"`` (uniform on R^n), ``"local"`` (inside the prismatic limits)
            or ``"none"`` (no uniform bound exists).
        limits: prismatic limits the value depends on, {"q2": [lo, hi]} (m).
        details: further numbers (candidate bounds, Christoffel maxima, velocities).
        proof: the proof of a proven ``value``
            (:class:`robocert.certifier.proof_record.BoundProof`: the argument of
            ``details["value_from"]``), kept beside the certificate and not part of its
            JSON form; None when not proven or rebuilt from JSON.
    """

    name: str
    value: float | None
    attained: float | None
    witness: list[float] | None
    method: str
    proven: bool
    formula: float | None = None
    upper: float | None = None
    lower: float | None = None
    gap: float | None = None
    status: str = ""
    scope: str = "global"
    limits: dict[str, list[float]] | None = None
    details: dict[str, Any] = field(default_factory=dict)
    proof: Any = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (the bound's entry of ``certificate.json``; no ``name``)."""
        out: dict[str, Any] = {
            "value": self.value, "attained": self.attained, "witness": self.witness,
            "method": self.method, "proven": self.proven, "status": self.status,
            "scope": self.scope,
        }
        if self.formula is not None:
            out["formula"] = self.formula
        if self.upper is not None:
            out["upper"] = self.upper
        if self.lower is not None:
            out["lower"] = self.lower
        if self.gap is not None:
            out["gap"] = self.gap
        if self.limits:
            out["limits"] = self.limits
        if self.details:
            out["details"] = self.details
        return out

    @classmethod
    def from_dict(cls, name: str, data: Any) -> BoundResult:
        """Rebuild the bound ``name`` from its :meth:`to_dict` form.

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field).
        """
        where = f"bounds.{name}"
        if not isinstance(data, dict):
            raise CertificateError(f"{where}: expected a table, got {type(data).__name__}")
        for key in ("value", "attained", "witness", "method", "proven", "status", "scope"):
            if key not in data:
                raise CertificateError(f"{where}: missing field '{key}'")
        return cls(
            name, optional_number(data, "value", where), optional_number(data, "attained", where),
            optional_numbers(data, "witness", where), typed(data, "method", str, where),
            typed(data, "proven", bool, where),
            formula=optional_number(data, "formula", where),
            upper=optional_number(data, "upper", where),
            lower=optional_number(data, "lower", where),
            gap=optional_number(data, "gap", where),
            status=typed(data, "status", str, where), scope=typed(data, "scope", str, where),
            limits=typed(data, "limits", dict, where) if "limits" in data else None,
            details=typed(data, "details", dict, where) if "details" in data else {})





def optional_number(data: dict[str, Any], key: str, where: str) -> float | None:
    """``data[key]`` as a number or None (None also when the key is absent)."""
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CertificateError(f"{where}: field '{key}' must be a number or null, got "
                               f"{type(value).__name__}")
    return value


def optional_numbers(data: dict[str, Any], key: str, where: str) -> list[float] | None:
    """``data[key]`` as a list of numbers or None."""
    value = data.get(key)
    if value is None:
        return None
    if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, int | float)
                                          for v in value):
        raise CertificateError(f"{where}: field '{key}' must be a list of numbers or null")
    return value


@dataclass(frozen=True)
class BoundOptions:
    """Settings of the bound computations ([certify] section of a task).

    Attributes:
        starts: IPOPT starts per optimisation problem.
        seed: seed of every random sample (same seed, same certificate).
        samples: random configurations scanned to pick the starts.
        verify_samples: dense sample that checks a not-proven value.
        sigma_margin: relative margin of a not-proven sigma1 below its attained value.
        grid_points: budget of the Lipschitz grid per quantity.
        christoffel_starts: IPOPT starts per Christoffel symbol maximum.
        branch_and_bound: add the branch-and-bound candidates (:mod:`robocert.certifier.proven`).
        bnb_rel_gap: relative gap at which each branch and bound stops.
        bnb_max_boxes: box budget of each of the searches for beta (or c4), sigma1 and
            sigma2 (a search stopped by it still gives a proven, looser bound).
        bnb_christoffel_boxes: box budget per Christoffel symbol (gamma; one pass, no
            refinement rounds).
        bnb_processes: processes of the branch-and-bound searches: the Christoffel
            symbols and the two inertia searches run side by side, the boxes of the other
            searches' large batches are bounded in as many processes (results do not
            depend on it).
    """

    starts: int = 12
    seed: int = 0
    samples: int = 4000
    verify_samples: int = 20000
    sigma_margin: float = 0.02
    grid_points: int = 100_000
    christoffel_starts: int = 2
    branch_and_bound: bool = True
    bnb_rel_gap: float = 0.01
    bnb_max_boxes: int = 150_000
    bnb_christoffel_boxes: int = 10_000
    bnb_processes: int = 2



class BoundContext:
    """Shared state of one certificate: robot, workspace, classes, options, caches.

    Args:
        robot: the robot.
        classes: its classification (:func:`robocert.certifier.classes.classify`).
        options: the settings.
        progress: called with a short note after each unit of work (progress bar).
    """

    def __init__(self, robot: SerialRobot, classes: Classification,
                 options: BoundOptions | None = None,
                 progress: Callable[[str], None] | None = None) -> None:
        self.robot = robot
        self.classes = classes
        self.options = options or BoundOptions()
        self.progress = progress or (lambda note: None)
        self.ws_bd = Workspace.from_robot(robot, need_limits=not classes.bd)
        self.ws_bgj = Workspace.from_robot(robot, need_limits=not classes.bgj)
        self.cache: dict[str, Any] = {}

    def rng(self, name: str) -> np.random.Generator:
        """A generator seeded by (seed, name): results do not depend on the order of bounds."""
        return np.random.default_rng([self.options.seed, zlib.crc32(name.encode())])

    def expansion(self, name: str, degree: int, ws: Workspace) -> TrigExpansion:
        """The exact expansion of ``robot.sym.<name>`` over ``ws`` (computed once)."""
        key = f"exp:{name}:{degree}:{ws.lower.tobytes().hex()}:{ws.upper.tobytes().hex()}"
        if key not in self.cache:
            self.cache[key] = expand(self.robot, name, degree, ws.lower, ws.upper,
                                     seed=self.options.seed)
        return self.cache[key]


class Bound(ABC):
    """A bound computation: subclasses implement :meth:`compute`."""

    name = ""

    @abstractmethod
    def compute(self, ctx: BoundContext) -> BoundResult:
        """Compute the bound for ``ctx.robot`` over its workspace."""


def relative_gap(value: float | None, attained: float | None) -> float | None:
    """|value - attained| / |attained| (None when either is None)."""
    if value is None or attained is None:
        return None
    return abs(value - attained) / max(abs(attained), 1e-300)


#: What each proven candidate is (keys of ``details["proven_candidates"]``).
CANDIDATE_METHODS = {
    "lemma_3_5": "closed form b of Lemma 3.5 / Theorem 3.2 (eq. 3.17-3.21)",
    "theorem_3_3": "closed form c4 of Theorem 3.3 (eq. 3.42-3.44)",
    "lemma_2_4_entrywise": "Lemma 2.4 on the entry-wise bounds of the exact trigonometric "
                           "expansion",
    "fourier_weyl": "Weyl-type bound ||M(q) - A_0|| <= sum_{m != 0} ||A_m|| of the expansion",
    "lipschitz_grid": "cell-centred grid plus the Lipschitz margin of the expansion",
    "expansion_christoffel": "Theorem 2.1 (eq. 2.26-2.28) with c_bar the sum of the absolute "
                             "expansion coefficients of each Christoffel symbol",
    "branch_and_bound": "interval branch and bound (robocert.certifier.proven)",
    "coriolis_gram": "||C||_2 <= ||C||_F <= sqrt(lambda_max(M^T M)) ||qdot|| with C = M qdot, "
                     "max of lambda_max(M^T M) by interval branch and bound (Taylor-vertex "
                     "form; robocert.certifier.proven.coriolis)",
    "frobenius_expansion": "||C||_2 <= ||C||_F <= sqrt(||G_bar||) ||qdot||, G = M^T M with "
                           "C = M qdot, G_bar the sums of the absolute coefficients of the "
                           "exact expansion of G (Lemma 2.4)",
    "coriolis_spectral": "||C(q, qdot)||_2 = sqrt(lambda_max(C^T C)) ||qdot|| itself, max "
                         "over q and unit qdot (hyperspherical angles in [0, pi]^(n-1)) by "
                         "interval branch and bound (Taylor-vertex form; "
                         "robocert.certifier.proven.spectral)",
    "coriolis_pencil": "||C(q, qdot)||_2 = max over unit y of ||sum_a y_a Gamma_a(q)||_2 "
                       "||qdot|| with Gamma_a[i, b] = c_iba (symmetric), max over q and unit "
                       "y (hyperspherical angles in [0, pi]^(n-1)) by interval branch and "
                       "bound (matrix Bernstein form; robocert.certifier.proven.pencil)",
    "coriolis_torque": "||C(q, qdot)||_2 = max over unit x of ||C(q, x) x||_2 ||qdot|| (the "
                       "pencil Gamma_a[i, b] = c_iba is symmetric), max over q and unit x "
                       "(hyperspherical angles, phi = 2 theta_1 in [0, 2 pi] and the others "
                       "in [0, pi]) by interval branch and bound (vector Bernstein form; "
                       "robocert.certifier.proven.torque)",
    "coriolis_faces": "||C(q, qdot)||_2 = max over x != 0 of ||C(q, x) x||_2 / ||x||^2 "
                      "||qdot||, max over q and x on the faces x_k = 1 of the cube [-1, 1]^n "
                      "by interval branch and bound (rational vector Bernstein form; "
                      "robocert.certifier.proven.faces)",
    "coriolis_blocks": "||C(q, x) x||_2 <= lambda_max([[A, B/2], [B/2, R]]) over unit x, A "
                       "the largest torque of a unit velocity of a block of joints (interval "
                       "branch and bound, vector Bernstein form), B and R its coupling to the "
                       "other joints and theirs from the Christoffel bounds of the expansion "
                       "(robocert.certifier.proven.blocks)",
}


def pick_tightest(cands: dict[str, float], sense: int, attained: float,
          name: str) -> tuple[str, float]:
    """The tightest proven candidate (sense +1: smallest upper bound, -1: largest lower
    bound), first in ``cands`` on ties, and never tighter than ``attained``.

    Raises:
        ModelError: a candidate lies beyond ``attained`` by more than rounding (a proven
            bound contradicted by a reached value: an unsound computation).
    """
    best_name = min(cands, key=lambda k: sense * cands[k])
    best = cands[best_name]
    if sense * (attained - best) > 1e-9 * max(1.0, abs(attained)):
        raise ModelError(f"{name}: proven bound {best} ({best_name}) is beyond the attained "
                         f"value {attained} (unsound computation)")
    return best_name, (max(best, attained) if sense > 0 else min(best, attained))


def bnb_details(res: Any, bound: float) -> dict[str, Any]:
    """JSON-ready summary of one branch-and-bound result (no wall time: the certificate is
    a function of its inputs)."""
    return {"bound": float(bound), "attained": float(res.attained), "gap": float(res.gap),
            "status": res.status, "boxes_processed": int(res.boxes_processed),
            "method": res.method}


def bnb_processes(opt: BoundOptions) -> int:
    """Processes of the branch-and-bound searches: the setting, at most the cores."""
    return max(1, min(opt.bnb_processes, os.cpu_count() or 1))


def candidate_details(cands: dict[str, float], winner: str) -> dict[str, Any]:
    """The ``details`` entries naming every proven candidate, its method and the winner."""
    return {"proven_candidates": {k: float(v) for k, v in cands.items()},
            "candidate_methods": {k: CANDIDATE_METHODS[k] for k in cands},
            "value_from": winner}



def merge_attained(att: dict[str, Any], res: Any, sense: int, ws: Workspace) -> dict[str, Any]:
    """The IPOPT extreme, or the branch-and-bound one when it is further (sense +1: larger)."""
    if res is None or res.witness is None or not sense * (res.attained - att["attained"]) > 0:
        return att
    return {**att, "attained": float(res.attained), "witness": ws.wrap(res.witness).tolist(),
            "status": att["status"] + "; extreme from the branch-and-bound witness"}

