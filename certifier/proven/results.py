"""Result types of the proven certificate quantities.

Each keeps apart ``attained`` (a value reached at a witness, a lower bound of the sup) and
the proven bound (``upper``, or ``lower`` for :class:`ProvenMin`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robocert.certifier.globalopt import Cover, GlobalMaxResult

__all__ = ["ProvenResult", "ProvenMin", "ChristoffelMaxima", "GammaResult", "InertiaEigs",
           "BMatrix"]

_TINY = 1e-300


@dataclass(frozen=True)
class ProvenResult(GlobalMaxResult):
    """A :class:`GlobalMaxResult` whose witness is in the robot's full coordinates.

    Attributes:
        variables: indices (0-based) of the coordinates the search box spanned; the others
            were dropped (the quantity does not depend on them) and are set to a point of
            the box in the witness.
        quantity: what was bounded, e.g. ``"max ||dg/dq||_2"``.
    """

    variables: tuple[int, ...] = ()
    quantity: str = ""


@dataclass(frozen=True)
class ChristoffelMaxima:
    """Proven maxima of |c_{ijk}(q)| over a box (eq. 2.25), 0-based ``[i, j, k]``.

    Attributes:
        upper: c_bar, shape (n, n, n): every q of the box has |c_{ijk}(q)| <= upper[i, j, k].
        attained: |c_{ijk}| reached at ``witness[(i, j, k)]``, shape (n, n, n).
        witness: configuration (n,) per non-zero symbol with i <= j (c_{jik} = c_{ijk}).
        symbol_status: per symbol with i <= j: ``"structural zero"``, ``"converged"`` or
            ``"budget"``.
        variables: per non-zero symbol with i <= j, the joints its search box spans.
        abs_gap: absolute tolerance used for every symbol (units of c: kg m^2 per rad).
        gap: max over symbols of (upper - attained) / max(attained), relative to the
            largest symbol.
        status: ``"converged"`` when every symbol converged, else ``"budget"``.
        boxes_processed, time_s: totals (time is wall time, s).
        method: description.
        box: the (lower, upper) joint box the maxima hold over.
        covers: per searched symbol (i <= j), the final cover of the search whose bound
            ``upper`` holds (when the searches recorded them), else None.
    """

    upper: np.ndarray
    attained: np.ndarray
    witness: dict[tuple[int, int, int], np.ndarray]
    symbol_status: dict[tuple[int, int, int], str]
    variables: dict[tuple[int, int, int], tuple[int, ...]]
    abs_gap: float
    gap: float
    status: str
    boxes_processed: int
    time_s: float
    method: str
    box: tuple[np.ndarray, np.ndarray]
    covers: dict[tuple[int, int, int], Cover] | None = None


@dataclass(frozen=True)
class GammaResult(GlobalMaxResult):
    """gamma = ||P_bar|| of Theorem 2.1 with proven c_bar.

    ``upper`` is the proven gamma; ``attained`` is ||P_bar|| built from the attained
    Christoffel maxima, i.e. the smallest value Theorem 2.1 can give with exact maxima (it
    is not a value of ||C(q, qdot)|| / ||qdot||).  ``witness`` is None.

    Attributes:
        p_bar: proven P_bar of eq. 2.26, shape (n, n).
        maxima: the :class:`ChristoffelMaxima` used.
    """

    p_bar: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    maxima: ChristoffelMaxima | None = None


@dataclass(frozen=True)
class ProvenMin:
    """A proven minimum: ``lower <= min f <= attained``.

    Attributes:
        lower: proven lower bound: every point of the box has f >= lower.
        attained: the smallest value of f evaluated, at ``witness`` (full coordinates).
        witness: where ``attained`` was evaluated.
        gap: (attained - lower) / max(|attained|, 1e-300), non-negative.
        boxes_processed, time_s, status, method: as :class:`GlobalMaxResult`.
        variables: indices (0-based) of the coordinates the search spanned.
        quantity: what was bounded, e.g. ``"min lambda_min(D)"``.
        cover: the search's final cover (lower bounds per leaf) when recorded, else None.
        rotor_floor: ``lower`` comes from :func:`~robocert.certifier.proven.rotor_floor`
            (above what the cover proves), not from the cover.
    """

    lower: float
    attained: float
    witness: np.ndarray | None
    gap: float
    boxes_processed: int
    time_s: float
    status: str
    method: str
    variables: tuple[int, ...] = ()
    quantity: str = ""
    cover: Cover | None = None
    rotor_floor: bool = False


@dataclass(frozen=True)
class InertiaEigs:
    """sigma1 and sigma2 of eq. 1.2 over a box.

    Attributes:
        sigma1: ``sigma1.lower`` is the proven lower bound of min lambda_min(D(q)) and
            ``sigma1.attained`` the smallest lambda_min reached (``lower <= attained``),
            kg m^2 (kg for prismatic rows).
        sigma2: ``sigma2.upper`` is the proven upper bound of max lambda_max(D(q)) and
            ``sigma2.attained`` the largest lambda_max reached.
    """

    sigma1: ProvenMin
    sigma2: ProvenResult


@dataclass(frozen=True)
class BMatrix:
    """The b_ij of eq. 5.18 and c2 = ||B|| of eq. 5.17.

    Attributes:
        upper: proven b_ij, shape (n', n') (0 for entries of psi_q' that are constant, and
            for entries whose search proved that the box misses phi = 0).
        attained: b_ij reached at ``witness[(i, j)]`` (0 for an entry without a witness).
        witness: configuration q' per non-constant entry whose search found a feasible
            point.
        entry_status: per non-constant entry (affine ones included), the branch-and-bound
            status.
        c2: ``c2.upper`` the proven ||B_upper||_2, ``c2.attained`` = ||B_attained||_2.
        on_manifold: True when each b_ij was maximised over {phi = 0} inside the box,
            False when over the whole box (a superset: larger, and what a ball around a
            manifold point needs).
        status: ``"converged"`` when every entry converged and the c2 gap is reached.
        covers: with ``record``, per entry the coordinates its search ran over and its
            final cover, else None.
    """

    upper: np.ndarray
    attained: np.ndarray
    witness: dict[tuple[int, int], np.ndarray]
    entry_status: dict[tuple[int, int], str]
    c2: ProvenResult
    on_manifold: bool
    status: str
    covers: dict[tuple[int, int], tuple[tuple[int, ...], Cover]] | None = None


def _rebrand(res: GlobalMaxResult, witness: np.ndarray | None, variables: list[int],
             quantity: str, method: str | None = None) -> ProvenResult:
    return ProvenResult(
        attained=res.attained, upper=max(res.upper, res.attained), witness=witness,
        gap=res.gap, boxes_processed=res.boxes_processed, time_s=res.time_s,
        status=res.status, method=method or res.method, variables=tuple(variables),
        quantity=quantity, cover=res.cover)
