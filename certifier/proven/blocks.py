"""Proven gamma of eq. 1.3 from a block of joints whose velocities carry the Coriolis
torque, and a bound of their coupling to the others.

With the torque h(q, x) = C(q, x) x at unit speed, gamma = max over q and unit x of
||h(q, x)|| (:mod:`~robocert.certifier.proven.torque`).  Split the joints into a block a
and the rest b, x = (x_a, x_b), s = ||x_a||, t = ||x_b||, s^2 + t^2 = 1.  h is quadratic
in x (h_k = sum_ij c_ijk x_i x_j, eq. 2.2, c_ijk = c_jik by eq. 2.23), so

    h = h_aa(x_a) + h_ab(x_a, x_b) + h_bb(x_b),
    ||h_aa|| <= A s^2,   A = max over q and unit x_a of ||h(q, (x_a, 0))||,
    ||h_ab|| <= B s t,   (h_ab)_k = x_a^T N_k x_b,  N_k[i, j] = 2 c_ijk (i in a, j in b),
    ||h_bb|| <= R t^2,   (h_bb)_k = x_b^T M_k x_b,  M_k[i, j] = c_ijk (i, j in b),

and ||h|| <= A s^2 + B s t + R t^2 <= lambda_max([[A, B/2], [B/2, R]]) for every unit x.

* A is proven by the torque search over the joints h(q, (x_a, 0)) depends on and the p - 1
  hyperspherical angles of x_a (:func:`~robocert.certifier.proven.torque.coriolis_torque`
  with ``block``), p = len(a): 3 x 5^(p-2) Bernstein coefficients in the angles where all
  n joints need 3 x 5^(n-2), and often fewer joints.  Its form is the torque's with the
  modes of every angle too wide for the half-angle form kept and their norms summed
  (:data:`BLOCK_FORM`), and its split score has no rule for wide sides
  (:func:`~robocert.certifier.proven.pencil.smear_split`): a joint the torque hardly
  depends on is left whole where its modes weigh little, instead of being cut into four
  first.
* B and R come from the proven Christoffel bounds c_bar >= |c_ijk| over W (the exact
  trigonometric expansion, eq. 2.25, :func:`~robocert.certifier.bounds.gamma.expansion_gamma`):
  |x_a^T N_k x_b| <= ||N_bar_k||_2 s t with N_bar_k = 2 c_bar[a, b, k] entrywise, so
  B = sqrt(sum_k ||N_bar_k||_2^2), and R likewise from c_bar[b, b, k]
  (:func:`block_couplings`; the spectral norms of non-negative matrices by
  :func:`~robocert.certifier.interval.norm2_upper_nonneg`).

The largest eigenvalue exceeds A by at most (B/2)^2 / (A - R) (for A > R): the bound is tight
when the block carries the torque and the coupling is small, as on the PUMA 560, whose wrist
enters C with coefficients near 1e-3 of the arm's (joints 1-3 the block: B = 0.0224 and R =
0.0099 from c_bar; the sixth joint does not enter C at all).  Its gamma is 1.80476, 0.57 %
above the attained 1.79459, in 5 167 boxes (9.9 s, two processes); with the plain torque
form, whose wide sides are split first (the wrist joints q4, q5 into four each), 23 551
boxes (22.1 s) reached 0.99 %.  Joints that do not enter C give B = R = 0 (up to the
expansion's margin) and the bound is A.  The block is chosen from c_bar and the attained
gamma (:func:`choose_block`); the choice steers the search only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.proven.bernstein import MAX_VEC_TERMS
from robocert.certifier.proven.coriolis import structural_zero
from robocert.certifier.proven.enclosures import STACKED_FORM
from robocert.certifier.proven.pencil import prove_sphere_norm, smear_split
from robocert.certifier.proven.reduction import _check_box
from robocert.certifier.proven.results import ProvenResult
from robocert.certifier.proven.torque import (
    _norm,
    coriolis_torque,
    torque_incumbents,
    torque_root,
)

__all__ = ["BLOCK_FORM", "BlockResult", "block_couplings", "block_gamma", "choose_block",
           "check_block", "prove_coriolis_blocks"]

#: The enclosure form of the block's search (an upper bound of ||h(q, (x_a, 0))||_2 per
#: box): the torque's, with the modes of the angles too wide for it summed
#: (:func:`~robocert.certifier.proven.bernstein.bernstein_vec_norm_bound` with ``stack``).
BLOCK_FORM = STACKED_FORM


@dataclass(frozen=True)
class BlockResult(ProvenResult):
    """The proven gamma from a block of joints: ``upper`` is lambda_max([[A, B/2], [B/2,
    R]]) with A the block search's bound; the other fields of :class:`ProvenResult` are
    those of that search.

    Attributes:
        block: the block's joints (0-based, increasing).
        coupling: B, the bound of the cross torque over s t (kg m^2).
        rest: R, the bound of the other joints' own torque over t^2 (kg m^2).
    """

    block: tuple[int, ...] = ()
    coupling: float = 0.0
    rest: float = 0.0


def next_up(x: float) -> float:
    """The float above x (a result of +, x or sqrt, correctly rounded, moved up one ulp
    bounds the exact one)."""
    return math.nextafter(x, math.inf)


def check_block(block: Any, n: int) -> list[int]:
    """``block`` as a list of joints of an n-joint robot: integers (not booleans), at least
    one, increasing, each in 0..n - 1; ValueError otherwise."""
    if not isinstance(block, (list, tuple)) or not block or any(
            isinstance(j, bool) or not isinstance(j, (int, np.integer)) for j in block):
        raise ValueError(f"a block is a non-empty increasing list of joints in 0..{n - 1}, "
                         f"got {block!r}")
    out = [int(j) for j in block]
    if out != sorted(set(out)) or out[0] < 0 or out[-1] >= n:
        raise ValueError(f"a block is a non-empty increasing list of joints in 0..{n - 1}, "
                         f"got {list(block)}")
    return out


def block_couplings(c_bar: np.ndarray, block: list[int]) -> tuple[float, float]:
    """(B, R) of the module docstring from the Christoffel bounds ``c_bar`` (n, n, n),
    c_bar[i, j, k] >= |c_ijk| over W, and the block's joints (0-based, increasing):
    proven upper bounds, rounded up, of the coupling max ||h_ab|| / (s t) and of the rest's
    max ||h_bb|| / t^2 (kg m^2).  Both are 0 when the block holds every joint."""
    c_bar = np.asarray(c_bar, dtype=float)
    n = c_bar.shape[0]
    a = check_block(block, n)
    b = [j for j in range(n) if j not in a]
    if not b:
        return 0.0, 0.0
    if not (np.all(np.isfinite(c_bar)) and np.all(c_bar >= 0.0)):
        raise ValueError("c_bar must be finite and non-negative")
    cross = 2.0 * np.moveaxis(c_bar[np.ix_(a, b, range(n))], 2, 0)   # exact doubling
    rest = np.moveaxis(c_bar[np.ix_(b, b, range(n))], 2, 0)
    return _root_sum_squares(norm2_upper_nonneg(cross)), \
        _root_sum_squares(norm2_upper_nonneg(rest))


def _root_sum_squares(norms: np.ndarray) -> float:
    """sqrt(sum of squares) of non-negative floats, rounded up."""
    total = 0.0
    for v in np.asarray(norms, dtype=float):
        total = next_up(total + next_up(float(v) * float(v)))
    return next_up(math.sqrt(total))


def block_gamma(a: float, b: float, r: float) -> float:
    """lambda_max([[a, b/2], [b/2, r]]) of non-negative a, b, r, rounded up: (a + r)/2 +
    sqrt(((a - r)/2)^2 + (b/2)^2), every operation rounded upward (halving is exact)."""
    if not (a >= 0.0 and b >= 0.0 and r >= 0.0) or not math.isfinite(a + b + r):
        raise ValueError(f"block_gamma needs finite non-negative a, b, r, got {a}, {b}, {r}")
    if b == 0.0:
        return max(a, r)
    half_sum = next_up(a + r) / 2.0
    half_diff = next_up(abs(a - r)) / 2.0
    radicand = next_up(next_up(half_diff * half_diff) + next_up((b / 2.0) * (b / 2.0)))
    return next_up(half_sum + next_up(math.sqrt(radicand)))


def choose_block(c_bar: np.ndarray, attained: float, rel_gap: float) -> list[int] | None:
    """The smallest block, joints taken by decreasing weight sum_{j, k} c_bar[i, j, k], whose
    bound would be within ``rel_gap / 2`` of ``attained`` were A the attained gamma; None
    when only all the joints would (the torque search itself) or ``attained`` is not
    positive.  It steers the search only: the bound holds for any block."""
    c_bar = np.asarray(c_bar, dtype=float)
    n = c_bar.shape[0]
    if not attained > 0.0 or n < 2:
        return None
    weight = c_bar.sum(axis=(1, 2))
    order = sorted(range(n), key=lambda j: (-weight[j], j))
    for p in range(1, n):
        block = sorted(order[:p])
        b, r = block_couplings(c_bar, block)
        if block_gamma(attained, b, r) <= (1.0 + rel_gap / 2.0) * attained:
            return block
    return None


def prove_coriolis_blocks(robot: Any, box: Any = None, rel_gap: float = 0.01,
                          max_boxes: int = 30_000, max_time_s: float | None = None,
                          seed: int = 0, record: bool = False,
                          witness: tuple[np.ndarray, np.ndarray] | None = None,
                          processes: int = 1, c_bar: np.ndarray | None = None,
                          attained: float = 0.0, block: list[int] | None = None
                          ) -> BlockResult | None:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over a box from a block of joints
    (module docstring), or None when no block is chosen (:func:`choose_block` of ``c_bar``
    and ``attained``, unless ``block`` is given), the block's torque is a structural zero,
    or its Bernstein form would not apply (more than
    :data:`~robocert.certifier.proven.bernstein.MAX_VEC_TERMS` terms).

    ``upper`` (kg m^2) is the proven gamma lambda_max([[A, B/2], [B/2, R]]) with A the
    block search's proven bound, also when its ``status`` is ``"budget"``; ``attained``
    is ||C(q, x) x|| at the search's witness for a unit x at rest outside the block (at
    most gamma); the cover (``record``) holds the bounds of ||h(q, (x_a, 0))|| over
    (joints, angles of x_a), the coordinates of
    :func:`~robocert.certifier.proven.spectral.cover_coordinates` with p.  The search runs
    to the gap ``rel_gap`` less the coupling's share of it.  The other arguments are
    those of :func:`~robocert.certifier.proven.pencil.prove_coriolis_pencil`; ``c_bar``
    (n, n, n) is required.
    """
    if c_bar is None:
        raise ValueError("prove_coriolis_blocks needs the Christoffel bounds c_bar")
    n = robot.n
    lo, hi = _check_box(box, n, robot)
    chosen = choose_block(c_bar, attained, rel_gap) if block is None \
        else check_block(block, n)
    if chosen is None or len(chosen) == n:
        return None
    b, r = block_couplings(c_bar, chosen)
    p = len(chosen)
    f, variables = coriolis_torque(robot, chosen)
    if structural_zero(f):
        return None
    share = (block_gamma(attained, b, r) / attained - 1.0) if attained > 0.0 else 0.0
    method = (f"||C(q, x) x||_2 <= lambda_max([[A, B/2], [B/2, R]]) over unit x, A the "
              f"largest torque of a unit velocity of joints "
              f"{', '.join(str(j + 1) for j in chosen)} (branch and bound over the joints "
              "and its hyperspherical angles, vector Bernstein form), B and R the coupling "
              "and the rest from the Christoffel bounds c_bar of the expansion")
    found = prove_sphere_norm(
        robot, (lo, hi), lambda rb: (f, variables), BLOCK_FORM, MAX_VEC_TERMS, _norm, method,
        f"max ||C(q, x) x||_2 over unit x of joints {[j + 1 for j in chosen]}",
        lambda v: [] if witness is None else torque_incumbents(robot, v, *witness, chosen),
        rel_gap=max(rel_gap / 4.0, rel_gap - 1.25 * share), max_boxes=max_boxes,
        max_time_s=max_time_s, seed=seed, record=record,
        root=lambda rlo, rhi, v, _n: torque_root(rlo, rhi, v, p), processes=processes,
        split=smear_split)
    if found is None:
        return None
    upper = block_gamma(found.upper, b, r)
    return BlockResult(attained=found.attained, upper=upper, witness=found.witness,
                       gap=float((upper - found.attained) / max(found.attained, 1e-300)),
                       boxes_processed=found.boxes_processed, time_s=found.time_s,
                       status=found.status, method=method, cover=found.cover,
                       variables=found.variables, quantity=found.quantity,
                       block=tuple(chosen), coupling=b, rest=r)
