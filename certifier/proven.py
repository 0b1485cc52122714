"""Proven (interval branch-and-bound) values of every optimisation-based certificate quantity.

Each function returns the two numbers the certificates must keep apart: ``attained`` (a
value reached at a witness, a lower bound of the sup) and ``upper`` (a proven bound of the
sup, from interval enclosures, :mod:`certifier.interval`, over every box the search did not
discard, :mod:`certifier.globalopt`).  ``upper >= attained`` always holds; ``status`` is
``"converged"`` when the relative gap is reached and ``"budget"`` otherwise (the bound is
then still proven, only looser).

Quantities, all over a box of joint coordinates (rad for revolute joints, m for prismatic):

* :func:`prove_christoffel_maxima`: c_bar_{ijk} >= max |c_{ijk}(q)| (eq. 2.23 and 2.25 of the
  Gunawardana thesis), and :func:`prove_gamma`: gamma = ||P_bar|| (Theorem 2.1, eq. 2.26 and
  2.28) from them;
* :func:`prove_hessian_norm`: beta >= max ||dg/dq(q)||_2 (eq. 1.2 and 3.9);
* :func:`prove_inertia_eigs`: sigma1 <= min lambda_min(D(q)) (a :class:`ProvenMin`, field
  ``lower``), sigma2 >= max lambda_max(D(q)) (eq. 1.2);
* :func:`prove_c1`: c1 >= max ||psi_q'(q')^{-1}||_2 over the part of a box D' where
  phi(q') = 0 (Definition 5.1), and :func:`prove_b`: b_ij >= max ||d[psi_q']_ij / dq'|| and
  c2 >= ||B|| (eq. 5.17-5.18).

Dimension reduction (all structural, never from samples):

* an entry that is a structural zero of its CasADi SX expression (``is_zero``) is skipped
  and its bound is exactly 0;
* the entry d_ij of the inertia matrix of a serial chain does not depend on
  q_1..q_min(i,j), nor on q_n when the last link is axially symmetric about its joint
  (:func:`reduced_inertia`; rigid motions of a sub-chain leave its kinetic energy
  unchanged).  The CasADi expressions hold those variables in terms that only cancel
  mathematically, so they are substituted by 0 before the structural tests; the
  Christoffel symbols are then differentiated from that D (:func:`reduced_christoffel`),
  which turns many symbols into structural zeros and lowers the dimension of the others
  (the tests check both against the model);
* a variable the remaining SX expression does not depend on (``casadi.depends_on``) is
  dropped from the search box.

With these reductions 57 of the 216 Christoffel symbols of the PUMA 560 are structural
zeros (none without them) and the others span at most 4 joints (5 before).  Ten further
symbols vanish identically but not structurally; like the small ones they can only be
bounded by subdividing, stop at an absolute tolerance relative to the largest symbol, and
make most of the remaining gap of gamma, which :func:`prove_gamma` refines by giving more
boxes to the symbols that move gamma most.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import casadi as ca
import numpy as np

from certifier.globalopt import GlobalMaxResult, global_max, global_min
from certifier.interval import (
    IntervalFunction,
    inv_norm2_upper,
    norm2_upper,
    norm2_upper_nonneg,
    sym_eig_bounds,
)
from robocert.errors import CertificateError, IntervalError

__all__ = [
    "ProvenResult",
    "ProvenMin",
    "ChristoffelMaxima",
    "GammaResult",
    "InertiaEigs",
    "BMatrix",
    "serial_box",
    "reduced_inertia",
    "reduced_christoffel",
    "prove_christoffel_maxima",
    "prove_gamma",
    "prove_hessian_norm",
    "prove_inertia_eigs",
    "prove_c1",
    "prove_b",
]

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
        upper: proven b_ij, shape (n', n') (0 for entries of psi_q' that are constant).
        attained: b_ij reached at ``witness[(i, j)]``.
        witness: configuration q' per non-constant entry.
        entry_status: per non-constant entry, the branch-and-bound status.
        c2: ``c2.upper`` the proven ||B_upper||_2, ``c2.attained`` = ||B_attained||_2.
        on_manifold: True when each b_ij was maximised over {phi = 0} inside the box,
            False when over the whole box (a superset: larger, and what a ball around a
            manifold point needs).
        status: ``"converged"`` when every entry converged and the c2 gap is reached.
    """

    upper: np.ndarray
    attained: np.ndarray
    witness: dict[tuple[int, int], np.ndarray]
    entry_status: dict[tuple[int, int], str]
    c2: ProvenResult
    on_manifold: bool
    status: str


# ------------------------------------------------------------------------------- helpers
def serial_box(robot: Any) -> tuple[np.ndarray, np.ndarray]:
    """The box W of eq. 1.4: revolute joints [-pi, pi] (every model function is 2 pi
    periodic in them, so this covers R), prismatic joints within their limits (m).

    Raises:
        CertificateError: a prismatic joint has no limits.
    """
    lo, hi = [], []
    for k, link in enumerate(robot.desc.links):
        if link.revolute:
            lo.append(-np.pi)
            hi.append(np.pi)
        elif link.limits is None:
            raise CertificateError(
                f"prismatic joint {k + 1} ({link.name}) has no limits: a box over it must be "
                "given explicitly")
        else:
            lo.append(float(link.limits[0]))
            hi.append(float(link.limits[1]))
    return np.array(lo), np.array(hi)


def _check_box(box: tuple[Any, Any] | None, n: int, robot: Any) -> tuple[np.ndarray, np.ndarray]:
    if box is None:
        return serial_box(robot)
    lo = np.asarray(box[0], dtype=float).ravel()
    hi = np.asarray(box[1], dtype=float).ravel()
    if lo.size != n or hi.size != n or not np.isfinite(lo).all() or not np.isfinite(hi).all() \
            or (lo > hi).any():
        raise IntervalError(f"box must be two finite arrays of size {n} with lower <= upper")
    return lo, hi


def _variables(expr: ca.SX, q: ca.SX) -> list[int]:
    """Joints the SX expression structurally depends on (at least one, to keep a box)."""
    dep = [k for k in range(q.numel()) if ca.depends_on(expr, q[k])]
    return dep or [0]


def _embed(x: np.ndarray | None, variables: list[int], fill: np.ndarray) -> np.ndarray | None:
    if x is None:
        return None
    out = fill.copy()
    out[variables] = np.asarray(x, dtype=float).ravel()
    return out


def _fill_point(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Value of dropped coordinates in witnesses: 0 when in the box (where 0 was
    substituted the witness then evaluates exactly as in the search), else the centre."""
    return np.where((lo <= 0) & (hi >= 0), 0.0, 0.5 * (lo + hi))


def _rebrand(res: GlobalMaxResult, witness: np.ndarray | None, variables: list[int],
             quantity: str, method: str | None = None) -> ProvenResult:
    return ProvenResult(
        attained=res.attained, upper=max(res.upper, res.attained), witness=witness,
        gap=res.gap, boxes_processed=res.boxes_processed, time_s=res.time_s,
        status=res.status, method=method or res.method, variables=tuple(variables),
        quantity=quantity)


def _axisymmetric_last(robot: Any) -> bool:
    """Whether the last link is a revolute one whose centre of mass lies on its joint axis
    and whose inertia about it is invariant under rotations about that axis (exact test of
    the description's numbers): D then does not depend on the last joint."""
    link = robot.desc.links[-1]
    c, i = np.asarray(link.com, dtype=float), np.asarray(link.inertia, dtype=float)
    return bool(link.revolute and c[0] == 0.0 and c[1] == 0.0 and i[0, 0] == i[1, 1]
                and i[0, 1] == 0.0 and i[0, 2] == 0.0 and i[1, 2] == 0.0)


def reduced_inertia(robot: Any) -> tuple[ca.SX, ca.SX]:
    """D(q) of eq. 2.3 with every variable it cannot depend on set to 0, and q.

    Changing q_1, ..., q_m moves links m..n rigidly (the sub-chain from joint m on is
    carried as a whole), and a rigid motion leaves the kinetic energy of that sub-chain
    unchanged; the block of D with rows and columns >= m is that sub-chain's inertia
    matrix, so d_ij does not depend on q_1..q_min(i,j) (1-based).  When the last link is
    axially symmetric about its revolute joint (:func:`_axisymmetric_last`), D does not
    depend on q_n either.  The CasADi model keeps these variables in terms that only cancel
    mathematically; substituting 0 removes them structurally (tests check the result
    equals the model's D).
    """
    q = robot.symbols.q
    n = robot.n
    d = robot.sym.D(q)
    if _axisymmetric_last(robot):
        d = ca.substitute(d, q[n - 1], ca.SX(0.0))
    out = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            out[i, j] = ca.substitute(d[i, j], q[:i + 1], ca.SX.zeros(i + 1))
            out[j, i] = out[i, j]  # one node per pair: D is symmetric (eq. 2.3)
    return out, q


def reduced_christoffel(robot: Any) -> tuple[ca.SX, ca.SX]:
    """The Christoffel symbols of eq. 2.23 (n^3 vector, index i + n j + n^2 k is c_{ijk},
    as ``robot.sym.christoffel``) from :func:`reduced_inertia`, and q."""
    d, q = reduced_inertia(robot)
    n = robot.n
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    row = {}
    for r, (i, j) in enumerate(pairs):
        row[(i, j)] = row[(j, i)] = r
    # one Jacobian of the upper triangle: d_ij and d_ji share their derivative nodes, so
    # differences such as d d_ij/dq_k - d d_ji/dq_k are structural zeros
    jac = ca.jacobian(ca.vertcat(*[d[i, j] for i, j in pairs]), q)

    def dd(i: int, j: int, k: int) -> ca.SX:
        return jac[row[(i, j)], k]

    chris = ca.SX.zeros(n ** 3, 1)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                chris[i + n * j + n * n * k] = 0.5 * (dd(k, j, i) + dd(k, i, j) - dd(i, j, k))
    return chris, q


def _matrix_problem(robot: Any, name: str) -> tuple[ca.Function, list[int]]:
    """robot.sym.<name>(q) ("D": :func:`reduced_inertia`) as a Function of the joints it
    depends on."""
    if name == "D":
        m, q = reduced_inertia(robot)
    else:
        q = robot.symbols.q
        m = getattr(robot.sym, name)(q)
    variables = _variables(m, q)
    x = ca.vertcat(*[q[k] for k in variables])
    return ca.Function(f"{name}_reduced", [x], [m], {"cse": True}), variables


# ------------------------------------------------------------------- Christoffel symbols
def _max_abs_task(task: tuple[str, np.ndarray, np.ndarray, dict[str, Any]]) -> GlobalMaxResult:
    """One symbol: max |c(x)| over a box (runs in a worker process when asked)."""
    text, lo, hi, kwargs = task
    f = ca.Function.deserialize(text)
    return global_max(f, (lo, hi), **kwargs)


def prove_christoffel_maxima(robot: Any, box: tuple[Any, Any] | None = None,
                             rel_gap: float = 0.01, abs_gap: float | None = None,
                             max_boxes: int = 100_000, seed: int = 0, n_starts: int = 4,
                             processes: int = 1,
                             symbols: Collection[tuple[int, int, int]] | None = None
                             ) -> ChristoffelMaxima:
    """Proven c_bar_{ijk} >= max |c_{ijk}(q)| over a box (eq. 2.25 of the Gunawardana thesis).

    The symbols with i <= j are bounded (c_{ijk} = c_{jik}, eq. 2.23), structural zeros of
    :func:`reduced_christoffel` are skipped and every symbol is searched only over the
    joints it depends on.

    Args:
        robot: a :class:`dynamics.serial.SerialRobot`.
        box: (lower, upper) joint coordinates (n,), rad / m; default :func:`serial_box`.
        rel_gap: relative gap per symbol.
        abs_gap: absolute gap per symbol (kg m^2); default ``rel_gap * s / n`` with s the
            largest |c| over a seeded sample of 4096 points (only a stopping tolerance).
        max_boxes: box budget per symbol.
        seed: seed of the sample and of the multi-start incumbents.
        n_starts: IPOPT starts per symbol.
        processes: worker processes (symbols are independent; results do not depend on it).
        symbols: search only these (i, j, k) (i <= j); the other non-zero symbols get
            status ``"not searched"`` and upper = +inf.

    Returns:
        :class:`ChristoffelMaxima`.
    """
    t0 = time.perf_counter()
    n = robot.n
    lo, hi = _check_box(box, n, robot)
    chris, q = reduced_christoffel(robot)
    if abs_gap is None:
        pts = np.random.default_rng(seed).uniform(lo, hi, size=(4096, n))
        vals = np.asarray(robot.sym.christoffel.map(len(pts))(pts.T))
        abs_gap = rel_gap * float(np.abs(vals).max(initial=0.0)) / n
    fill = _fill_point(lo, hi)
    upper = np.zeros((n, n, n))
    attained = np.zeros((n, n, n))
    witness: dict[tuple[int, int, int], np.ndarray] = {}
    sym_status: dict[tuple[int, int, int], str] = {}
    variables: dict[tuple[int, int, int], tuple[int, ...]] = {}
    keys, tasks = [], []
    kwargs = {"rel_gap": rel_gap, "abs_gap": abs_gap, "max_boxes": max_boxes, "seed": seed,
              "n_starts": n_starts}
    for k in range(n):
        for i in range(n):
            for j in range(i, n):
                e = chris[i + n * j + n * n * k]
                if e.is_zero():
                    sym_status[(i, j, k)] = "structural zero"
                    continue
                if symbols is not None and (i, j, k) not in symbols:
                    sym_status[(i, j, k)] = "not searched"
                    upper[i, j, k] = upper[j, i, k] = np.inf
                    continue
                var = _variables(e, q)
                x = ca.vertcat(*[q[v] for v in var])
                f = ca.Function(f"abs_c_{i + 1}{j + 1}{k + 1}", [x], [ca.fabs(e)],
                                {"cse": True})
                keys.append(((i, j, k), var))
                tasks.append((f.serialize(), lo[var], hi[var], kwargs))
    if processes > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(processes, mp_context=get_context("fork")) as pool:
            results = list(pool.map(_max_abs_task, tasks))
    else:
        results = [_max_abs_task(t) for t in tasks]
    boxes = 0
    for ((i, j, k), var), res in zip(keys, results, strict=True):
        up = max(res.upper, res.attained)
        for a, b in ((i, j), (j, i)):
            upper[a, b, k] = up
            attained[a, b, k] = res.attained
        witness[(i, j, k)] = _embed(res.witness, var, fill)
        sym_status[(i, j, k)] = res.status
        variables[(i, j, k)] = tuple(var)
        boxes += res.boxes_processed
    scale = max(float(attained.max(initial=0.0)), _TINY)
    gap = float((upper - attained).max(initial=0.0)) / scale
    ok = all(st in ("converged", "structural zero") for st in sym_status.values())
    n_zero = sum(st == "structural zero" for st in sym_status.values())
    method = (f"branch and bound per symbol (centred interval enclosure of |c_ijk|) over the "
              f"joints each depends on; {len(tasks)} symbols with i <= j searched, {n_zero} "
              f"structural zeros (Christoffel symbols of the reduced D)")
    return ChristoffelMaxima(upper=upper, attained=attained, witness=witness,
                             symbol_status=sym_status, variables=variables,
                             abs_gap=float(abs_gap), gap=gap,
                             status="converged" if ok else "budget", boxes_processed=boxes,
                             time_s=time.perf_counter() - t0, method=method, box=(lo, hi))


def _p_bar_upper(cbar: np.ndarray) -> np.ndarray:
    """Proven upper bound of P_bar[a, b] = sqrt(sum_i cbar[i, b, a]^2) (eq. 2.26; the
    entry (a, b) of C is sum_i c_{iba} qdot_i, eq. 2.2)."""
    n = cbar.shape[0]
    cols = np.transpose(cbar, (2, 1, 0)).reshape(n * n, n, 1)  # [a, b] -> vector over i
    return norm2_upper_nonneg(cols).reshape(n, n)


def _merge(a: ChristoffelMaxima, b: ChristoffelMaxima) -> ChristoffelMaxima:
    """Both proven: keep the smaller upper and the larger attained value per symbol."""
    upper = np.fmin(a.upper, b.upper)
    attained = np.fmax(a.attained, b.attained)
    witness, status, variables = dict(a.witness), dict(a.symbol_status), dict(a.variables)
    for key, st in b.symbol_status.items():
        if st in ("converged", "budget"):
            i, j, k = key
            if b.attained[i, j, k] >= a.attained[i, j, k]:
                witness[key] = b.witness[key]
            status[key] = "converged" if "converged" in (st, status[key]) else "budget"
            variables[key] = b.variables[key]
    scale = max(float(attained.max(initial=0.0)), _TINY)
    ok = all(st in ("converged", "structural zero") for st in status.values())
    return ChristoffelMaxima(
        upper=upper, attained=attained, witness=witness, symbol_status=status,
        variables=variables, abs_gap=a.abs_gap,
        gap=float((upper - attained).max(initial=0.0)) / scale,
        status="converged" if ok else "budget",
        boxes_processed=a.boxes_processed + b.boxes_processed, time_s=a.time_s + b.time_s,
        method=a.method, box=a.box)


def _gamma_pair(maxima: ChristoffelMaxima) -> tuple[float, float]:
    """(proven gamma, gamma of the attained maxima)."""
    up = float(norm2_upper_nonneg(_p_bar_upper(maxima.upper)[None])[0])
    att = float(np.linalg.norm(np.sqrt(np.einsum("iba->ab", maxima.attained ** 2)), 2))
    return max(up, att), att


def prove_gamma(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                maxima: ChristoffelMaxima | None = None, refine: int = 2, growth: int = 4,
                **kwargs: Any) -> GammaResult:
    """Proven gamma = ||P_bar|| of Theorem 2.1 (eq. 2.26, 2.28 of the Gunawardana thesis).

    P_bar is monotone in every c_bar, so the proven c_bar give a proven P_bar (every float
    operation rounded upward) and Lemma 2.4 a proven norm (:func:`norm2_upper_nonneg`).
    While the gap exceeds ``rel_gap``, up to ``refine`` rounds search again, with ``growth``
    times the box budget, the symbols stopped by the budget whose gap moves gamma most.

    Args:
        robot: a :class:`dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap of the Christoffel maxima, and the gap ``status`` tests.
        maxima: already computed maxima (else :func:`prove_christoffel_maxima` is run with
            ``kwargs``); refinement rounds search ``maxima.box`` with the same ``kwargs``.
        refine: refinement rounds at most.
        growth: budget factor per round.

    ``time_s`` is the wall time of this call (including the maxima when computed here).

    Returns:
        :class:`GammaResult` (kg m^2).
    """
    t0 = time.perf_counter()
    if maxima is None:
        maxima = prove_christoffel_maxima(robot, box, rel_gap=rel_gap, **kwargs)
    budget = int(kwargs.pop("max_boxes", 100_000))
    kwargs.setdefault("abs_gap", maxima.abs_gap)
    for r in range(refine):
        gamma_up, gamma_att = _gamma_pair(maxima)
        excess = gamma_up - (1.0 + 0.5 * rel_gap) * gamma_att
        if gamma_up <= (1.0 + rel_gap) * gamma_att:
            break
        gains = []
        for key, st in maxima.symbol_status.items():
            if st != "budget":
                continue
            i, j, k = key
            trial = maxima.upper.copy()
            trial[i, j, k] = trial[j, i, k] = maxima.attained[i, j, k]
            gains.append((gamma_up - float(norm2_upper_nonneg(_p_bar_upper(trial)[None])[0]),
                          key))
        gains.sort(reverse=True)
        chosen, total = [], 0.0
        for gain, key in gains:
            if gain <= 0 or total >= excess:
                break
            chosen.append(key)
            total += gain
        if not chosen:
            break
        more = prove_christoffel_maxima(robot, maxima.box, rel_gap=rel_gap, symbols=chosen,
                                        max_boxes=budget * growth ** (r + 1), **kwargs)
        maxima = _merge(maxima, more)
    gamma_up, gamma_att = _gamma_pair(maxima)
    gap = (gamma_up - gamma_att) / max(gamma_att, _TINY) if gamma_att > 0 else (
        0.0 if gamma_up == 0 else np.inf)
    return GammaResult(
        attained=gamma_att, upper=gamma_up, witness=None, gap=float(gap),
        boxes_processed=maxima.boxes_processed,
        time_s=time.perf_counter() - t0,
        status="converged" if gap <= rel_gap else "budget",
        method="Theorem 2.1 (eq. 2.26, 2.28) with proven Christoffel maxima: "
               + maxima.method, p_bar=_p_bar_upper(maxima.upper), maxima=maxima)


# ---------------------------------------------------------------------------- dg/dq norm
def prove_hessian_norm(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                       max_boxes: int = 400_000, max_time_s: float | None = None,
                       seed: int = 0, batch_size: int = 256) -> ProvenResult:
    """Proven beta >= max ||dg/dq(q)||_2 over a box (eq. 1.2, 3.9 of the Gunawardana thesis).

    dg/dq is symmetric, so ||dg/dq||_2 = max |lambda|.  Per box the centred enclosure of
    dg/dq is bounded by the smaller of :func:`norm2_upper` and max(|lambda_lo|,
    |lambda_hi|) of :func:`sym_eig_bounds`; at a point the exact eigenvalues are used.

    Args:
        robot: a :class:`dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap.
        max_boxes, max_time_s, seed, batch_size: passed to :func:`global_max`.

    Returns:
        :class:`ProvenResult` (N m / rad; witness q in full coordinates).
    """
    lo, hi = _check_box(box, robot.n, robot)
    f, variables = _matrix_problem(robot, "dg")
    if f.nnz_out(0) == 0 or f.sx_out(0).is_zero():
        return ProvenResult(attained=0.0, upper=0.0, witness=_fill_point(lo, hi), gap=0.0,
                            boxes_processed=0, time_s=0.0, status="converged",
                            method="dg/dq is a structural zero (gravity does no work)",
                            variables=(), quantity="max ||dg/dq||_2")
    itv = IntervalFunction(f)

    def upper_bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        ml, mh = itv.enclose_dense(bl, bh, centered=True)
        lam_lo, lam_hi = sym_eig_bounds(ml, mh)
        eig = np.maximum(np.abs(lam_lo[:, 0]), np.abs(lam_hi[:, -1]))
        return np.fmin(norm2_upper(ml, mh), eig)

    def evaluate(x: np.ndarray) -> float:
        return float(np.abs(np.linalg.eigvalsh(np.asarray(f(x)))).max())

    res = global_max(None, (lo[variables], hi[variables]), rel_gap=rel_gap,
                     max_boxes=max_boxes, max_time_s=max_time_s, seed=seed,
                     upper_bound=upper_bound, evaluate=evaluate, batch_size=batch_size)
    return _rebrand(res, _embed(res.witness, variables, _fill_point(lo, hi)), variables,
                    "max ||dg/dq||_2",
                    "branch and bound over the joints dg/dq depends on (centred enclosure of "
                    "dg/dq; min of norm2_upper and sym_eig_bounds per box)")


# ------------------------------------------------------------------------- inertia eigs
def prove_inertia_eigs(robot: Any, box: tuple[Any, Any] | None = None, rel_gap: float = 0.01,
                       max_boxes: int = 200_000, max_time_s: float | None = None,
                       seed: int = 0) -> InertiaEigs:
    """Proven sigma1 <= min lambda_min(D) and sigma2 >= max lambda_max(D) (eq. 1.2).

    Per box, :func:`sym_eig_bounds` of the centred enclosure of D; at a point the exact
    eigenvalues.  D is :func:`reduced_inertia`, searched over the joints it depends on.

    Args:
        robot: a :class:`dynamics.serial.SerialRobot`.
        box: joint box (default :func:`serial_box`).
        rel_gap: relative gap of each of the two searches.
        max_boxes, max_time_s, seed: passed to :func:`global_max` / :func:`global_min`.

    Returns:
        :class:`InertiaEigs`.
    """
    lo, hi = _check_box(box, robot.n, robot)
    f, variables = _matrix_problem(robot, "D")
    itv = IntervalFunction(f)
    cache: dict[str, Any] = {}

    def eig_bounds(bl: np.ndarray, bh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = (bl.tobytes(), bh.tobytes())
        if cache.get("key") != key:
            ml, mh = itv.enclose_dense(bl, bh, centered=True)
            cache["key"], cache["val"] = key, sym_eig_bounds(ml, mh)
        return cache["val"]

    def eigs(x: np.ndarray) -> np.ndarray:
        return np.linalg.eigvalsh(np.asarray(f(x)))

    sub = (lo[variables], hi[variables])
    opts = {"rel_gap": rel_gap, "max_boxes": max_boxes, "max_time_s": max_time_s, "seed": seed}
    r1 = global_min(None, sub, upper_bound=lambda a, b: eig_bounds(a, b)[0][:, 0],
                    evaluate=lambda x: float(eigs(x)[0]), **opts)
    r2 = global_max(None, sub, upper_bound=lambda a, b: eig_bounds(a, b)[1][:, -1],
                    evaluate=lambda x: float(eigs(x)[-1]), **opts)
    fill = _fill_point(lo, hi)
    method = ("branch and bound over the joints the reduced D depends on; sym_eig_bounds of "
              "the centred enclosure of D per box")
    # global_min returns its proven lower bound in the field ``upper``
    s1 = ProvenMin(lower=min(r1.upper, r1.attained), attained=r1.attained,
                   witness=_embed(r1.witness, variables, fill), gap=r1.gap,
                   boxes_processed=r1.boxes_processed, time_s=r1.time_s, status=r1.status,
                   method=method, variables=tuple(variables), quantity="min lambda_min(D)")
    s2 = _rebrand(r2, _embed(r2.witness, variables, fill), variables, "max lambda_max(D)",
                  method)
    return InertiaEigs(sigma1=s1, sigma2=s2)


# ----------------------------------------------------------------------- closed chains
def _inverse_norm(robot: Any) -> Callable[[np.ndarray], float]:
    def evaluate(qf: np.ndarray) -> float:
        sv = np.linalg.svd(np.asarray(robot.sym.psi_jac(qf), dtype=float), compute_uv=False)
        return float(1.0 / sv[-1]) if sv[-1] > 0 else float("inf")

    return evaluate


def prove_c1(robot: Any, box_full: tuple[Any, Any], rel_gap: float = 0.01,
             max_boxes: int = 400_000, max_time_s: float | None = None, seed: int = 0,
             n_starts: int = 2, feas_tol: float = 1e-8) -> ProvenResult:
    """Proven c1 >= max ||psi_q'(q')^{-1}||_2 over {q' in D' : phi(q') = 0} (Definition 5.1
    of the Gunawardana thesis; psi_q' of eq. 4.6).

    Boxes whose enclosure of phi excludes 0 are discarded, so the bound covers a superset
    of the manifold part of D'.  Per box, :func:`inv_norm2_upper` of the natural enclosure
    of psi_q' (+inf if the box may hold a singular psi_q').  ``attained`` is evaluated at a
    witness with ||phi|| <= ``feas_tol`` (m).

    Args:
        robot: a :class:`dynamics.closed.ClosedChainRobot`.
        box_full: (lower, upper) of D', shape (n',), rad / m.
        rel_gap, max_boxes, max_time_s, seed, n_starts, feas_tol: see :func:`global_max`.

    Returns:
        :class:`ProvenResult` (dimensionless for a revolute D'); status ``"infeasible"``
        when D' misses the manifold.
    """
    nf = robot.n_full
    lo = np.asarray(box_full[0], dtype=float).ravel()
    hi = np.asarray(box_full[1], dtype=float).ravel()
    if lo.size != nf or hi.size != nf:
        raise IntervalError(f"box_full must have {nf} entries per end, got {lo.size}, {hi.size}")
    itv = IntervalFunction(robot.sym.psi_jac)

    def upper_bound(bl: np.ndarray, bh: np.ndarray) -> np.ndarray:
        jl, jh = itv.enclose_dense(bl, bh)
        return inv_norm2_upper(jl, jh)

    res = global_max(None, (lo, hi), constraints=robot.sym.phi, upper_bound=upper_bound,
                     evaluate=_inverse_norm(robot), rel_gap=rel_gap, max_boxes=max_boxes,
                     max_time_s=max_time_s, seed=seed, n_starts=n_starts, feas_tol=feas_tol)
    return _rebrand(res, res.witness, list(range(nf)), "max ||psi_q'^{-1}||_2 on phi = 0",
                    res.method + "; inv_norm2_upper of the enclosure of psi_q' per box")


def prove_b(robot: Any, box_full: tuple[Any, Any], rel_gap: float = 1e-3,
            on_manifold: bool = False, max_boxes: int = 100_000, seed: int = 0,
            n_starts: int = 4) -> BMatrix:
    """Proven b_ij >= max ||d[psi_q']_ij / dq'||_2 (eq. 5.18) and c2 >= ||B|| (eq. 5.17).

    Each non-constant entry is searched as max ||grad||^2 (smooth) over the coordinates it
    depends on; b_ij is the square root rounded upward.  With ``on_manifold`` the search is
    restricted to {phi = 0} (all coordinates then kept); otherwise it covers the whole box,
    a sound superset and the set a ball of D' around a manifold point needs.

    Args:
        robot: a :class:`dynamics.closed.ClosedChainRobot`.
        box_full: (lower, upper) of the box, shape (n',), rad / m.
        rel_gap: relative gap of each squared entry (b_ij itself then has about half).
        on_manifold: restrict to phi(q') = 0.
        max_boxes, seed, n_starts: per entry, see :func:`global_max`.

    Returns:
        :class:`BMatrix`.
    """
    t0 = time.perf_counter()
    nf = robot.n_full
    lo = np.asarray(box_full[0], dtype=float).ravel()
    hi = np.asarray(box_full[1], dtype=float).ravel()
    if lo.size != nf or hi.size != nf:
        raise IntervalError(f"box_full must have {nf} entries per end, got {lo.size}, {hi.size}")
    qf = ca.SX.sym("qf", nf)
    jac = robot.sym.psi_jac(qf)
    fill = _fill_point(lo, hi)
    b_up = np.zeros((nf, nf))
    b_att = np.zeros((nf, nf))
    witness: dict[tuple[int, int], np.ndarray] = {}
    status: dict[tuple[int, int], str] = {}
    boxes = 0
    for i in range(nf):
        for j in range(nf):
            grad = ca.gradient(jac[i, j], qf)
            if grad.is_zero() or not ca.depends_on(grad, qf):
                continue
            sq = ca.sumsqr(grad)
            var = list(range(nf)) if on_manifold else _variables(sq, qf)
            x = qf if on_manifold else ca.vertcat(*[qf[v] for v in var])
            f = ca.Function(f"b_{i + 1}_{j + 1}_sq", [x], [sq], {"cse": True})
            res = global_max(f, (lo[var], hi[var]),
                             constraints=robot.sym.phi if on_manifold else None,
                             rel_gap=rel_gap, max_boxes=max_boxes, seed=seed,
                             n_starts=n_starts, feas_tol=1e-8)
            boxes += res.boxes_processed
            status[(i, j)] = res.status
            if res.witness is None:
                continue
            b_att[i, j] = np.sqrt(max(res.attained, 0.0))
            up = np.sqrt(max(res.upper, res.attained, 0.0))
            b_up[i, j] = max(float(np.nextafter(up, np.inf)), b_att[i, j])
            witness[(i, j)] = _embed(res.witness, var, fill)
    c2_up = float(norm2_upper_nonneg(b_up[None])[0])
    c2_att = float(np.linalg.norm(b_att, 2))
    c2_up = max(c2_up, c2_att)
    gap = (c2_up - c2_att) / max(c2_att, _TINY)
    entries_ok = all(s == "converged" for s in status.values())
    where = "on phi = 0 inside the box" if on_manifold else "over the whole box"
    c2 = ProvenResult(
        attained=c2_att, upper=c2_up, witness=None, gap=float(gap), boxes_processed=boxes,
        time_s=time.perf_counter() - t0,
        status="converged" if entries_ok and gap <= rel_gap else "budget",
        method=f"||B|| (Lemma 2.4, norm2_upper_nonneg) of proven b_ij {where}",
        variables=tuple(range(nf)), quantity="c2 = ||B||")
    return BMatrix(upper=b_up, attained=b_att, witness=witness, entry_status=status, c2=c2,
                   on_manifold=on_manifold, status=c2.status)
