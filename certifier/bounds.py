"""Bounds sigma1, sigma2, gamma, beta and c4 of a serial robot (chapters 2-3 of the
Gunawardana thesis), each as a :class:`BoundResult` that keeps apart

* ``value``: the number the certificate asserts and later stages use;
* ``attained``: the extreme actually reached at ``witness`` (found by seeded multi-start
  IPOPT, started from the best of a seeded random sample);
* ``proven``: True only when ``value`` follows from a sound argument;
* ``upper`` / ``lower``: the proven end of the enclosure, ``upper`` for the maximised
  quantities (sigma2, gamma, beta, c4) and ``lower`` for the minimised one (sigma1); the
  other one is None.

Sound arguments used (all evaluated in floating point, with a relative margin of 1e-9):

* **Trigonometric expansion.** Revolute variables enter the model only through
  cos(theta_l + q_l) and sin(theta_l + q_l), each rotation once per product, and prismatic
  variables polynomially. D(q) and the Christoffel symbols (eq. 2.23) are therefore
  trigonometric polynomials of degree <= 2 in every revolute variable and polynomials of
  degree <= 2 in every prismatic variable; V(q) and dg/dq (eq. 3.9) have degree <= 1.
  Sampling on a tensor grid of 2 d + 1 equispaced angles (and d + 1 Chebyshev nodes on a
  prismatic stroke) recovers the Fourier/Chebyshev coefficients exactly, which is checked
  at random off-grid points. Since |e^{i m q}| = 1 and |T_k| <= 1, the sum of the absolute
  coefficients bounds the function over the workspace: this is the argument of section 2.4
  (sines and cosines bounded by 1), applied to the exact expansion. It gives the
  Christoffel bounds c_bar_{kji} of eq. 2.25, hence gamma = ||P_bar|| (Theorem 2.1,
  eq. 2.26-2.28); entry-wise bounds of D and dg/dq (used through Lemma 2.4); and a
  Weyl-type bound ||M(q) - A_0|| <= sum_{m != 0} ||A_m|| on the eigenvalues.
* **Lipschitz grid.** The coefficient sums also bound every partial derivative, so
  ||M(q) - M(q')|| <= sum_k |q_k - q'_k| L_k; the extreme eigenvalue (or norm) over a
  cell-centred grid, minus (plus) sum_k L_k h_k / 2, bounds it over the whole box.
* **Closed forms.** b of Lemma 3.5 / Theorem 3.2 (eq. 3.17-3.21) and c4 of Theorem 3.3
  (eq. 3.42-3.44, 3.31).
* **Branch and bound** (:mod:`certifier.proven`, with ``BoundOptions.branch_and_bound``):
  interval enclosures of dg/dq (beta, c4), of D (sigma1 / sigma2) and of every Christoffel
  symbol (c_bar of eq. 2.25, hence gamma by Theorem 2.1) over boxes of W that the search
  has not discarded. The expansion bounds are global sums and lose where many terms
  cannot peak together (the PUMA sigma1: 0.053 against 0.166 by branch and bound); the
  branch and bound stops at a relative gap or a box budget and is then looser where the
  expansion is exact (the PUMA beta and sigma2).

Every proven argument is a candidate: ``value`` is the tightest of them (the smallest
upper bound; the largest lower bound for sigma1), never beyond ``attained``;
``details["proven_candidates"]`` and ``details["candidate_methods"]`` hold them all and
``details["value_from"]`` names the winner. ``attained`` is the better of the multi-start
IPOPT extreme and the branch-and-bound witness (for gamma only the former: the branch and
bound attains Christoffel maxima, not a value of ||C(q, qdot)|| / ||qdot||).

The workspace W of eq. 1.4 has revolute joints free (the functions are 2 pi periodic, so
the box [-pi, pi] covers R) and prismatic joints within their limits. Bounds over W are
uniform (valid on all of R^n) when the robot is in class BD (sigma1, sigma2, gamma:
Lemma 2.2 makes D independent of the prismatic variables) or BGJ (beta: Lemma 3.7).

When no sound argument yields a value (sigma1 when every proven lower bound is <= 0),
``value`` is the attained minimum reduced by a stated margin (default 2 %), checked
against a dense seeded sample, and ``proven`` is False.

New bound computations plug in by subclassing :class:`Bound` (one ``compute`` method).
"""

from __future__ import annotations

import itertools
import math
import os
import zlib
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from certifier.classes import Classification, axes_parallel, axis_fixed, up_vector
from certifier.multistart import MultiStartNLP, sample_box
from certifier.proven import prove_gamma, prove_hessian_norm, prove_inertia_eigs
from dynamics.serial import SerialRobot
from robocert.errors import CertificateError, ModelError

__all__ = [
    "BoundResult",
    "BoundOptions",
    "BoundContext",
    "Bound",
    "Workspace",
    "TrigExpansion",
    "expand",
    "Sigma1Bound",
    "Sigma2Bound",
    "GammaBound",
    "BetaBound",
    "C4Bound",
    "christoffel_sound_bounds",
    "p_bar",
    "lemma35_b",
    "theorem33_c4",
    "gravity_jacobian_norm",
    "c_matrix_norm",
]

_REL = 1e-9  # relative rounding margin added to every floating-point proven bound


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

    def to_dict(self) -> dict[str, Any]:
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
        branch_and_bound: add the branch-and-bound candidates (:mod:`certifier.proven`).
        bnb_rel_gap: relative gap at which each branch and bound stops.
        bnb_max_boxes: box budget of each of the searches for beta (or c4), sigma1 and
            sigma2 (a search stopped by it still gives a proven, looser bound).
        bnb_christoffel_boxes: box budget per Christoffel symbol (gamma; one pass, no
            refinement rounds).
        bnb_processes: worker processes of the Christoffel searches (results do not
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


@dataclass(frozen=True)
class Workspace:
    """The box W of eq. 1.4: revolute joints in [-pi, pi], prismatic joints in their limits.

    Attributes:
        lower, upper: the box (rad / m).
        revolute: joint types.
        limited: prismatic joints whose limits came from the robot file.
    """

    lower: np.ndarray
    upper: np.ndarray
    revolute: np.ndarray
    limited: tuple[int, ...]

    @classmethod
    def from_robot(cls, robot: SerialRobot, need_limits: bool) -> Workspace:
        """Build W; a prismatic joint without limits is an error when ``need_limits``.

        Without ``need_limits`` (the quantity does not depend on prismatic variables, e.g.
        D of a class BD robot) an unlimited prismatic joint gets the box [-1, 1] m.
        """
        lo, hi, limited = [], [], []
        for k, link in enumerate(robot.desc.links):
            if link.revolute:
                lo.append(-np.pi)
                hi.append(np.pi)
            elif link.limits is not None:
                lo.append(link.limits[0])
                hi.append(link.limits[1])
                limited.append(k)
            elif need_limits:
                raise CertificateError(
                    f"{robot.desc.source}: prismatic joint {k + 1} ({link.name}) has no "
                    "'limits'; the robot is outside class BD/BGJ, so its bounds exist only "
                    "inside given prismatic limits (eq. 1.4)")
            else:
                lo.append(-1.0)
                hi.append(1.0)
        return cls(np.array(lo), np.array(hi),
                   np.array([l.revolute for l in robot.desc.links]), tuple(limited))

    def limits_dict(self) -> dict[str, list[float]]:
        return {f"q{k + 1}": [float(self.lower[k]), float(self.upper[k])]
                for k in self.limited}

    def qbar(self, k: int) -> float:
        """q_bar_k of eq. 1.4: the largest |q_k| on the stroke (m)."""
        return float(max(abs(self.lower[k]), abs(self.upper[k])))

    def opt_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The box given to IPOPT: revolute joints get [-2 pi, 2 pi] (no artificial edge)."""
        lo = np.where(self.revolute, -2 * np.pi, self.lower)
        hi = np.where(self.revolute, 2 * np.pi, self.upper)
        return lo, hi

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Revolute angles wrapped to [-pi, pi); prismatic ones clipped to their stroke."""
        q = np.array(q, dtype=float)
        q[self.revolute] = (q[self.revolute] + np.pi) % (2 * np.pi) - np.pi
        pris = ~self.revolute
        q[pris] = np.clip(q[pris], self.lower[pris], self.upper[pris])
        return q


# --------------------------------------------------------------------------- expansions
@dataclass
class TrigExpansion:
    """Exact Fourier (revolute) x Chebyshev (prismatic) expansion of a function of q.

    Attributes:
        coeffs: complex coefficients, shape (N_1, ..., N_n, m) for m outputs.
        modes: per joint, the frequency (revolute) or Chebyshev degree of each index.
        revolute: joint types.
        lower, upper: the box of the prismatic variables.
        out_shape: shape of one output.
        grid: the interpolation nodes (rows of q), and ``values`` the function there.
        check_error: largest mismatch at the random off-grid check points.
    """

    coeffs: np.ndarray
    modes: list[np.ndarray]
    revolute: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    out_shape: tuple[int, ...]
    grid: np.ndarray
    values: np.ndarray
    check_error: float

    def _flat(self) -> np.ndarray:
        return self.coeffs.reshape(-1, self.coeffs.shape[-1])

    def sup_bound(self) -> np.ndarray:
        """Sound bound of |f_entry(q)| over the box, per output entry."""
        s = np.abs(self._flat()).sum(axis=0)
        return (s * (1 + _REL) + _REL * s.max(initial=0.0)).reshape(self.out_shape)

    def _mode_weights(self, k: int) -> np.ndarray:
        """|d basis / d q_k| bound per index along axis k."""
        m = self.modes[k].astype(float)
        if self.revolute[k]:
            return np.abs(m)
        half = 0.5 * (self.upper[k] - self.lower[k])
        return m ** 2 / half if half > 0 else np.zeros_like(m)

    def deriv_bound(self, k: int) -> np.ndarray:
        """Sound bound of |d f_entry / d q_k| over the box, per output entry."""
        shape = [1] * (self.coeffs.ndim - 1) + [1]
        shape[k] = -1
        w = self._mode_weights(k).reshape(shape)
        s = (np.abs(self.coeffs) * w).reshape(-1, self.coeffs.shape[-1]).sum(axis=0)
        return (s * (1 + _REL) + _REL * s.max(initial=0.0)).reshape(self.out_shape)

    def matrix_split(self) -> tuple[np.ndarray, float, np.ndarray]:
        """For a square-matrix output: (A_0, sum_{m != 0} ||A_m||_2, ||A_m||_2 per index)."""
        n = self.out_shape[0]
        flat = self._flat().reshape(-1, n, n)
        norms = np.linalg.svd(flat, compute_uv=False)[:, 0]
        a0 = np.real(flat[0])
        rho = float(norms[1:].sum())
        return 0.5 * (a0 + a0.T), rho * (1 + _REL) + _REL * float(norms.max()), norms

    def matrix_deriv_norm(self, k: int, norms: np.ndarray) -> float:
        """Bound of ||d M / d q_k||_2 from the per-index coefficient norms."""
        w = np.ones(self.coeffs.shape[:-1])
        shape = [1] * w.ndim
        shape[k] = -1
        w = w * self._mode_weights(k).reshape(shape)
        return float((w.ravel() * norms).sum()) * (1 + _REL)

    def depends_on(self, k: int, tol: float = 1e-12) -> bool:
        """Whether any coefficient with a non-zero mode along joint k is above ``tol``."""
        c = np.moveaxis(np.abs(self.coeffs), k, 0)[1:]
        scale = max(float(np.abs(self.coeffs).max(initial=0.0)), 1e-300)
        return bool(c.size and c.max() > tol * scale)


def _basis(exp_modes: np.ndarray, revolute: bool, x: float, lo: float, hi: float) -> np.ndarray:
    if revolute:
        return np.exp(1j * exp_modes * x)
    t = 0.0 if hi == lo else (2 * x - lo - hi) / (hi - lo)
    return np.cos(exp_modes * np.arccos(np.clip(t, -1.0, 1.0)))


def expand(robot: SerialRobot, name: str, degree: int, box_lower: np.ndarray,
           box_upper: np.ndarray, checks: int = 8, seed: int = 0,
           max_values: int = 50_000_000) -> TrigExpansion:
    """Expand ``robot.sym.<name>(q)`` exactly (see the module docstring).

    The interpolation grid has (2 degree + 1) nodes per revolute joint the
    expression depends on (degree + 1 per prismatic one), so its size grows
    geometrically with the number of joints: 5^7 = 78 125 points for the
    Christoffel symbols of a 7-joint chain (343 entries each, 27 million values).

    Args:
        robot: the robot.
        name: ``"D"``, ``"christoffel"`` or ``"dg"``.
        degree: per-variable degree bound (2 for D and Christoffel symbols, 1 for dg).
        box_lower, box_upper: the prismatic strokes (revolute entries ignored).
        checks: random off-grid points where the expansion is compared with the model.
        seed: seed of those points.
        max_values: refuse grids with more than this many values (points x entries).

    Raises:
        ModelError: the expansion does not reproduce the model (degree bound
            violated), or its grid would exceed ``max_values``.
    """
    fun = getattr(robot.sym, name)
    q = robot.symbols.q
    expr = fun(q)
    revolute = np.array([l.revolute for l in robot.desc.links])
    nodes_per, modes, node_vals = [], [], []
    for k in range(robot.n):
        if not ca.depends_on(expr, q[k]):
            nodes_per.append(1)
            modes.append(np.zeros(1, dtype=int))
            node_vals.append(np.array([0.0 if revolute[k] else 0.5 * (box_lower[k]
                                                                        + box_upper[k])]))
            continue
        if revolute[k]:
            n_k = 2 * degree + 1
            node_vals.append(2 * np.pi * np.arange(n_k) / n_k)
            modes.append(np.rint(np.fft.fftfreq(n_k) * n_k).astype(int))
        else:
            n_k = degree + 1
            t = np.cos(np.pi * (np.arange(n_k) + 0.5) / n_k)
            mid, half = 0.5 * (box_lower[k] + box_upper[k]), 0.5 * (box_upper[k] - box_lower[k])
            node_vals.append(mid + half * t)
            modes.append(np.arange(n_k))
        nodes_per.append(n_k)
    size = math.prod(nodes_per) * int(expr.numel())
    if size > max_values:
        raise ModelError(
            f"{robot.name}: the exact expansion of {name} needs "
            f"{' x '.join(map(str, nodes_per))} grid points x {expr.numel()} entries = "
            f"{size:.3g} values (limit {max_values:.3g}); a chain of 7 revolute joints fits")
    grid = np.array(list(itertools.product(*node_vals)))
    out = np.asarray(robot.fast(name).batch(grid))
    out_shape = out.shape[1:]
    vals = out.reshape(grid.shape[0], -1)
    coeffs = vals.reshape(*nodes_per, vals.shape[1]).astype(complex)
    for k in range(robot.n):
        if nodes_per[k] == 1:
            continue
        if revolute[k]:
            coeffs = np.fft.fft(coeffs, axis=k) / nodes_per[k]
        else:
            n_k = nodes_per[k]
            j = np.arange(n_k)[:, None]
            i = np.arange(n_k)[None, :]
            mat = (2.0 / n_k) * np.cos(j * np.pi * (i + 0.5) / n_k)
            mat[0] *= 0.5
            coeffs = np.moveaxis(np.tensordot(mat, np.moveaxis(coeffs, k, 0), axes=1), 0, k)
    exp = TrigExpansion(coeffs, modes, revolute, np.asarray(box_lower, float),
                        np.asarray(box_upper, float), out_shape, grid, vals, 0.0)
    rng = np.random.default_rng(seed)
    lo = np.where(revolute, -np.pi, box_lower)
    hi = np.where(revolute, np.pi, box_upper)
    pts = sample_box(rng, lo, hi, checks)
    exact = np.asarray(robot.fast(name).batch(pts)).reshape(checks, -1)
    err = 0.0
    for row, qq in enumerate(pts):
        c = coeffs
        for k in range(robot.n):
            b = _basis(modes[k], bool(revolute[k]), qq[k], box_lower[k], box_upper[k])
            c = np.tensordot(b, c, axes=([0], [0]))
        err = max(err, float(np.abs(np.real(c) - exact[row]).max(initial=0.0)))
    scale = max(1.0, float(np.abs(vals).max(initial=0.0)))
    exp.check_error = err
    if err > 1e-7 * scale:
        raise ModelError(f"expansion of {name} does not reproduce the model (error {err:.3g});"
                         f" its degree exceeds {degree} in some joint variable")
    return exp


# ----------------------------------------------------------------------------- context
class BoundContext:
    """Shared state of one certificate: robot, workspace, classes, options, caches.

    Args:
        robot: the robot.
        classes: its classification (:func:`certifier.classes.classify`).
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


def _gap(value: float | None, attained: float | None) -> float | None:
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
    "branch_and_bound": "interval branch and bound (certifier.proven)",
}


def _pick(cands: dict[str, float], sense: int, attained: float,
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


def _bnb_details(res: Any, bound: float) -> dict[str, Any]:
    """JSON-ready summary of one branch-and-bound result (no wall time: the certificate is
    a function of its inputs)."""
    return {"bound": float(bound), "attained": float(res.attained), "gap": float(res.gap),
            "status": res.status, "boxes_processed": int(res.boxes_processed),
            "method": res.method}


def _bnb_processes(opt: BoundOptions) -> int:
    return max(1, min(opt.bnb_processes, os.cpu_count() or 1))


def _candidate_details(cands: dict[str, float], winner: str) -> dict[str, Any]:
    return {"proven_candidates": {k: float(v) for k, v in cands.items()},
            "candidate_methods": {k: CANDIDATE_METHODS[k] for k in cands},
            "value_from": winner}


def _lipschitz_grid(exp: TrigExpansion, ws: Workspace, budget: int,
                    lip: list[float]) -> tuple[np.ndarray, float]:
    """Cell-centred grid over the joints the function depends on, and its margin.

    Returns the grid (rows of q) and sum_k L_k h_k / 2, where every q of the box lies within
    h_k / 2 of a grid point in coordinate k.
    """
    dims = [k for k in range(len(lip)) if lip[k] > 0 and exp.depends_on(k)]
    span = {k: ws.upper[k] - ws.lower[k] for k in dims}
    weights = {k: span[k] * lip[k] for k in dims}
    counts = {k: 1 for k in dims}
    if dims:
        prod = float(np.prod([weights[k] for k in dims]))
        scale = (budget / prod) ** (1.0 / len(dims)) if prod > 0 else 1.0
        counts = {k: max(1, int(np.floor(scale * weights[k]))) for k in dims}
        while np.prod(list(counts.values())) > budget:
            finest = max((k for k in dims if counts[k] > 1),
                         key=lambda k: counts[k] / weights[k])
            counts[finest] -= 1
    axes = []
    margin = 0.0
    for k in range(len(lip)):
        if k in counts:
            h = span[k] / counts[k]
            axes.append(ws.lower[k] + h * (np.arange(counts[k]) + 0.5))
            margin += lip[k] * h / 2
        else:
            axes.append(np.array([0.0 if ws.revolute[k] else 0.5 * (ws.lower[k]
                                                                    + ws.upper[k])]))
    grid = np.array(list(itertools.product(*axes)))
    return grid, margin * (1 + _REL)


def _matrix_lipschitz(exp: TrigExpansion, norms: np.ndarray) -> list[float]:
    """L_k >= sup ||d M / d q_k||_2: the better of Lemma 2.4 (entry-wise) and coefficient norms."""
    out = []
    for k in range(len(exp.modes)):
        entry = np.linalg.norm(exp.deriv_bound(k), 2)
        out.append(float(min(entry, exp.matrix_deriv_norm(k, norms))))
    return out


def _batched_eigvalsh(fun: Any, pts: np.ndarray, chunk: int = 20000) -> np.ndarray:
    vals = []
    for s in range(0, pts.shape[0], chunk):
        mats = np.asarray(fun.batch(pts[s:s + chunk]))
        mats = mats.reshape(pts[s:s + chunk].shape[0], *mats.shape[-2:]) if mats.ndim == 3 \
            else mats.reshape(-1, 1, 1)
        vals.append(np.linalg.eigvalsh(0.5 * (mats + np.swapaxes(mats, 1, 2))))
    return np.concatenate(vals)


# ------------------------------------------------------------------------ sigma1, sigma2
def _inertia_attained(ctx: BoundContext, sense: int, label: str) -> dict[str, Any]:
    """min (sense=+1) or max (sense=-1) of u^T D(q) u over W x {||u|| = 1}."""
    key = f"inertia:{sense}"
    if key in ctx.cache:
        return ctx.cache[key]
    robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
    n = robot.n
    rng = ctx.rng(label)
    pts = sample_box(rng, ws.lower, ws.upper, opt.samples)
    mats = np.asarray(robot.fast("D").batch(pts)).reshape(-1, n, n)
    lam, vec = np.linalg.eigh(mats)
    idx = 0 if sense > 0 else n - 1
    order = np.argsort(sense * lam[:, idx])[:opt.starts]
    q_s, u_s = ca.SX.sym("q", n), ca.SX.sym("u", n)
    expr = ca.dot(u_s, robot.sym.D(q_s) @ u_s)
    nlp = ctx.cache.get(f"nlp:{key}")
    if nlp is None:
        nlp = MultiStartNLP(f"inertia_{label}", ca.vertcat(q_s, u_s), sense * expr,
                            ca.dot(u_s, u_s) - 1)
        ctx.cache[f"nlp:{key}"] = nlp
    lo, hi = ws.opt_box()
    starts = [np.concatenate([pts[r], vec[r, :, idx]]) for r in order]
    res = nlp.solve(starts, np.concatenate([lo, -2 * np.ones(n)]),
                    np.concatenate([hi, 2 * np.ones(n)]),
                    on_start=lambda: ctx.progress(label))
    best_sample = pts[order[0]]
    cands = [ws.wrap(c) for c in [best_sample] + ([res.x[:n]] if res.x is not None else [])]
    evals = [np.linalg.eigvalsh(robot.D(c))[idx] for c in cands]
    pick = int(np.argmin(sense * np.array(evals)))
    out = {"attained": float(evals[pick]), "witness": ws.wrap(cands[pick]).tolist(),
           "converged": res.converged, "status": res.status_summary(),
           "from_sample": pick == 0 and res.x is not None and len(evals) > 1
           and sense * evals[0] < sense * evals[1] - 1e-12}
    ctx.cache[key] = out
    return out


def _inertia_proven(ctx: BoundContext) -> dict[str, Any]:
    """Proven candidates for min lambda_min(D) and max lambda_max(D) over W."""
    if "inertia_proven" in ctx.cache:
        return ctx.cache["inertia_proven"]
    robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
    exp = ctx.expansion("D", 2, ws)
    a0, rho, norms = exp.matrix_split()
    lam0 = np.linalg.eigvalsh(a0)
    entry = float(np.linalg.norm(exp.sup_bound(), 2)) * (1 + _REL)
    lip = _matrix_lipschitz(exp, norms)
    grid, margin = _lipschitz_grid(exp, ws, opt.grid_points, lip)
    lam = _batched_eigvalsh(robot.fast("D"), grid)
    lo_g, hi_g = float(lam[:, 0].min()), float(lam[:, -1].max())
    out = {
        "lower": {"fourier_weyl": float(lam0[0] - rho - _REL * abs(lam0[0])),
                  "lipschitz_grid": lo_g - margin - _REL * abs(lo_g)},
        "upper": {"fourier_weyl": float(lam0[-1] + rho + _REL * abs(lam0[-1])),
                  "lemma_2_4_entrywise": entry,
                  "lipschitz_grid": hi_g + margin + _REL * abs(hi_g)},
        "grid_points": int(grid.shape[0]), "grid_margin": float(margin),
    }
    ctx.cache["inertia_proven"] = out
    return out


def _inertia_bnb(ctx: BoundContext) -> Any:
    """:func:`certifier.proven.prove_inertia_eigs` over W (None when switched off)."""
    opt = ctx.options
    if not opt.branch_and_bound:
        return None
    if "inertia_bnb" not in ctx.cache:
        ws = ctx.ws_bd
        ctx.cache["inertia_bnb"] = prove_inertia_eigs(
            ctx.robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
            max_boxes=opt.bnb_max_boxes, seed=opt.seed)
        ctx.progress("sigma branch and bound")
    return ctx.cache["inertia_bnb"]


def _merge_attained(att: dict[str, Any], res: Any, sense: int, ws: Workspace) -> dict[str, Any]:
    """The IPOPT extreme, or the branch-and-bound one when it is further (sense +1: larger)."""
    if res is None or res.witness is None or not sense * (res.attained - att["attained"]) > 0:
        return att
    return {**att, "attained": float(res.attained), "witness": ws.wrap(res.witness).tolist(),
            "status": att["status"] + "; extreme from the branch-and-bound witness"}


def _inertia_bound(ctx: BoundContext, name: str
                   ) -> tuple[dict[str, Any], str, float, dict[str, Any]]:
    """(attained, best candidate name, its value, details) of sigma1 (``name`` "sigma1":
    min lambda_min(D)) or sigma2 (max lambda_max(D)) over W, from the proven
    candidates of :func:`_inertia_proven` and, when switched on, branch and bound."""
    sense = -1 if name == "sigma1" else +1
    att = _inertia_attained(ctx, -sense, name)
    prov = _inertia_proven(ctx)
    ctx.progress(f"{name} proof")
    cands = dict(prov["lower" if sense < 0 else "upper"])
    bnb = _inertia_bnb(ctx)
    details: dict[str, Any] = {"grid_points": prov["grid_points"],
                               "grid_margin": prov["grid_margin"]}
    if bnb is not None:
        res = getattr(bnb, name)
        bound = float(res.lower if sense < 0 else res.upper)
        cands["branch_and_bound"] = bound
        details["branch_and_bound"] = _bnb_details(res, bound)
        att = _merge_attained(att, res, sense, ctx.ws_bd)
    best_name, best = _pick(cands, sense, att["attained"], name)
    details.update(_candidate_details(cands, best_name))
    return att, best_name, best, details


class Sigma1Bound(Bound):
    """sigma1 of eq. 1.2: a lower bound of lambda_min(D(q)) over W."""

    name = "sigma1"

    def compute(self, ctx: BoundContext) -> BoundResult:
        att, best_name, best, details = _inertia_bound(ctx, "sigma1")
        if best > 0:
            return BoundResult("sigma1", best, att["attained"], att["witness"],
                               f"proven lower bound: the largest of the proven candidates "
                               f"(here {best_name.replace('_', ' ')}: "
                               f"{CANDIDATE_METHODS[best_name]}); attained by multi-start "
                               "IPOPT", True, lower=best,
                               gap=_gap(best, att["attained"]), status=att["status"],
                               details=details)
        if not att["converged"]:
            return BoundResult("sigma1", None, att["attained"], att["witness"],
                               "no proven bound and the optimisation did not converge", False,
                               status=att["status"], details=details)
        margin = ctx.options.sigma_margin
        value = att["attained"] * (1 - margin)
        rng = ctx.rng("sigma1-verify")
        pts = sample_box(rng, ctx.ws_bd.lower, ctx.ws_bd.upper, ctx.options.verify_samples)
        sampled = float(_batched_eigvalsh(ctx.robot.fast("D"), pts)[:, 0].min())
        details.update({"margin": margin, "verify_samples": int(pts.shape[0]),
                        "verify_min": sampled})
        if sampled < value:
            value = sampled * (1 - margin)
            details["note"] = "the dense sample went below the IPOPT minimum; value lowered"
        return BoundResult("sigma1", value, att["attained"], att["witness"],
                           f"NOT PROVEN: attained minimum (multi-start IPOPT) reduced by "
                           f"{100 * margin:g} %, checked on {pts.shape[0]} random "
                           "configurations", False, gap=_gap(value, att["attained"]),
                           status=att["status"], details=details)


class Sigma2Bound(Bound):
    """sigma2 of eq. 1.2: an upper bound of lambda_max(D(q)) over W (always proven)."""

    name = "sigma2"

    def compute(self, ctx: BoundContext) -> BoundResult:
        att, best_name, best, details = _inertia_bound(ctx, "sigma2")
        return BoundResult("sigma2", best, att["attained"], att["witness"],
                           f"proven upper bound: the smallest of the proven candidates "
                           f"(here {best_name.replace('_', ' ')}: "
                           f"{CANDIDATE_METHODS[best_name]}); attained by multi-start IPOPT",
                           True, upper=best, gap=_gap(best, att["attained"]),
                           status=att["status"], details=details)


# ------------------------------------------------------------------------------- gamma
def christoffel_sound_bounds(exp: TrigExpansion, n: int) -> np.ndarray:
    """c_bar[i, j, k] >= sup |c_{ijk}(q)| over the box (eq. 2.25), 0-based indices."""
    return exp.sup_bound().reshape(-1)[:n ** 3].reshape((n, n, n), order="F")


def p_bar(cbar: np.ndarray) -> np.ndarray:
    """P_bar of eq. 2.26: P_bar[a, b] = sqrt(sum_i c_bar_{i,b,a}^2) (C[a,b] = sum_i c_iba qd_i)."""
    return np.sqrt(np.einsum("iba->ab", cbar ** 2))


def c_matrix_norm(robot: SerialRobot, q: np.ndarray, qdot: np.ndarray) -> float:
    """||C(q, qdot)||_2 / ||qdot|| (the left side of eq. 1.3 divided by ||qdot||)."""
    return float(np.linalg.norm(robot.C(q, qdot), 2) / np.linalg.norm(qdot))


class GammaBound(Bound):
    """gamma of eq. 1.3 by Theorem 2.1 (local c3 of eq. 1.4 outside class BD)."""

    name = "gamma"

    def compute(self, ctx: BoundContext) -> BoundResult:
        robot, ws = ctx.robot, ctx.ws_bd
        n = robot.n
        exp = ctx.expansion("christoffel", 2, ws)
        cbar = christoffel_sound_bounds(exp, n)
        formula = float(np.linalg.norm(p_bar(cbar), 2)) * (1 + _REL)
        maxima = self._christoffel_maxima(ctx, exp, cbar)
        att = self._attained(ctx)
        cands = {"expansion_christoffel": formula}
        details: dict[str, Any] = {"witness_qdot": att["qdot"]}
        opt = ctx.options
        if opt.branch_and_bound:
            res = prove_gamma(robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap, refine=0,
                              max_boxes=opt.bnb_christoffel_boxes, seed=opt.seed,
                              processes=_bnb_processes(opt))
            ctx.progress("gamma branch and bound")
            cands["branch_and_bound"] = float(res.upper)
            bnb = _bnb_details(res, res.upper)
            bnb["attained_is"] = ("||P_bar|| of the attained Christoffel maxima (the least "
                                  "Theorem 2.1 can give), not a value of ||C||")
            bnb["christoffel_symbols"] = {st: sum(v == st for v in
                                                  res.maxima.symbol_status.values())
                                          for st in sorted(set(res.maxima.symbol_status
                                                               .values()))}
            details["branch_and_bound"] = bnb
            maxima = np.maximum(maxima, res.maxima.attained)
        best_name, best = _pick(cands, +1, att["attained"], "gamma")
        details.update(_candidate_details(cands, best_name))
        details.update({"gamma_from_christoffel_maxima": float(np.linalg.norm(p_bar(maxima),
                                                                              2)),
                        "christoffel_maxima_status": ctx.cache.get("chris_status", ""),
                        "christoffel_bounds_max": float(cbar.max(initial=0.0)),
                        "expansion_check_error": exp.check_error})
        return BoundResult(
            "gamma", best, att["attained"], att["witness"],
            f"Theorem 2.1 (gamma = ||P_bar||, eq. 2.26-2.28) with proven c_bar: the smallest "
            f"of the proven candidates (here {best_name.replace('_', ' ')}: "
            f"{CANDIDATE_METHODS[best_name]}); attained = max ||C(q, qdot)|| over unit qdot "
            "by multi-start IPOPT", True,
            formula=formula, upper=best, gap=_gap(best, att["attained"]),
            status=att["status"], details=details)

    def _christoffel_maxima(self, ctx: BoundContext, exp: TrigExpansion,
                            cbar: np.ndarray) -> np.ndarray:
        """max |c_ijk(q)| per symbol by multi-start IPOPT from the best grid nodes."""
        robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
        n = robot.n
        vals = exp.values[:, :n ** 3].reshape(-1, n, n, n, order="F")
        maxima = np.abs(vals).max(axis=0)
        q_s = ca.SX.sym("q", n)
        w = ca.SX.sym("w", n ** 3)
        nlp = MultiStartNLP("christoffel_max", q_s, -ca.dot(w, robot.sym.christoffel(q_s)),
                            p=w)
        lo, hi = ws.opt_box()
        tol = 1e-12 * max(1.0, float(cbar.max(initial=0.0)))
        solved = converged = 0
        for i, j, k in itertools.product(range(n), repeat=3):
            if i > j or cbar[i, j, k] <= tol:
                continue
            col = np.abs(vals[:, i, j, k])
            top = np.argsort(-col)[:opt.christoffel_starts]
            sign = 1.0 if vals[top[0], i, j, k] >= 0 else -1.0
            weights = np.zeros(n ** 3)
            weights[i + n * j + n * n * k] = sign
            res = nlp.solve([exp.grid[t] for t in top], lo, hi, p=weights)
            solved += 1
            converged += int(res.converged)
            if res.converged:
                maxima[i, j, k] = max(maxima[i, j, k], -res.f)
            maxima[j, i, k] = maxima[i, j, k]
        ctx.progress("christoffel maxima")
        ctx.cache["chris_status"] = f"{converged}/{solved} symbols converged"
        return maxima

    def _attained(self, ctx: BoundContext) -> dict[str, Any]:
        robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
        n = robot.n
        rng = ctx.rng("gamma")
        pts = sample_box(rng, ws.lower, ws.upper, opt.samples)
        qd = rng.standard_normal((opt.samples, n))
        qd /= np.linalg.norm(qd, axis=1, keepdims=True)
        cm = np.asarray(robot.fast("C").batch(pts, qd)).reshape(-1, n, n)
        _, sv, vt = np.linalg.svd(cm)
        order = np.argsort(-sv[:, 0])[:opt.starts]
        q_s, qd_s, v_s = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("v", n)
        cv = robot.sym.C(q_s, qd_s) @ v_s
        nlp = MultiStartNLP("gamma_attained", ca.vertcat(q_s, qd_s, v_s), -ca.dot(cv, cv),
                            ca.vertcat(ca.dot(qd_s, qd_s) - 1, ca.dot(v_s, v_s) - 1))
        lo, hi = ws.opt_box()
        ones = 2 * np.ones(2 * n)
        starts = [np.concatenate([pts[r], qd[r], vt[r, 0]]) for r in order]
        res = nlp.solve(starts, np.concatenate([lo, -ones]), np.concatenate([hi, ones]),
                        on_start=lambda: ctx.progress("gamma"))
        cands = [(pts[order[0]], qd[order[0]])]
        if res.x is not None:
            cands.append((ws.wrap(res.x[:n]), res.x[n:2 * n]))
        evals = [c_matrix_norm(robot, c[0], c[1]) for c in cands]
        pick = int(np.argmax(evals))
        return {"attained": float(evals[pick]), "witness": ws.wrap(cands[pick][0]).tolist(),
                "qdot": (cands[pick][1] / np.linalg.norm(cands[pick][1])).tolist(),
                "status": res.status_summary(), "converged": res.converged}


# -------------------------------------------------------------------------- beta and c4
def gravity_jacobian_norm(robot: SerialRobot, q: np.ndarray) -> float:
    """||dg/dq(q)||_2 = the largest |eigenvalue| (dg/dq is symmetric, Lemma 3.4)."""
    return float(np.max(np.abs(np.linalg.eigvalsh(robot.dg(q)))))


class _Geometry:
    """Configuration-independent quantities of eq. 3.17-3.21, 3.31 (0-based joints)."""

    def __init__(self, robot: SerialRobot) -> None:
        self.robot = robot
        n = robot.n
        links = robot.desc.links
        self.rev = [l.revolute for l in links]
        self.g = float(np.linalg.norm(robot.desc.gravity))
        vc = up_vector(robot)
        self.vc = np.zeros(3) if vc is None else vc
        self.m = np.array([l.mass for l in links])
        self.mbar = np.array([self.m[i:].sum() for i in range(n)])  # eq. 3.4
        frames = robot.frames(np.zeros(n))
        self.rot = [frames[i, :3, :3] for i in range(n)]
        self.base = np.asarray(robot.desc.base_rotation, dtype=float)
        self.z = [r[:, 2] for r in self.rot]
        self.dprime = []  # eq. 2.9 in frame i-1 (constant offset of a prismatic joint included)
        for l in links:
            ca_, sa = np.cos(l.alpha), np.sin(l.alpha)
            self.dprime.append(np.array([l.a, -l.d * sa, l.d * ca_]))
        self.com = [np.asarray(l.com, dtype=float) for l in links]
        self._par: dict[tuple[int, int], bool] = {}
        self.fixed = [axis_fixed(robot, j) if self.rev[j] else False for j in range(n)]

    def parallel(self, a: int, b: int) -> bool:
        key = (min(a, b), max(a, b))
        if key not in self._par:
            self._par[key] = a == b or axes_parallel(self.robot, key[0], key[1]).zero
        return self._par[key]

    def chain_parallel(self, k: int, i: int) -> bool:
        """All revolute l with k < l <= i have z_l always parallel to z_k (eq. 3.20, 3.21)."""
        return all(self.parallel(l, k) for l in range(k + 1, i + 1) if self.rev[l])

    def rot_before(self, i: int) -> np.ndarray:
        return self.base if i == 0 else self.rot[i - 1]

    def mu(self, j: int) -> float:
        """mu_j of eq. 3.18 (bound of ||v_c x z_j||)."""
        if not self.rev[j]:
            return 0.0
        if self.fixed[j]:
            return float(np.linalg.norm(np.cross(self.z[j], self.vc)))
        return 1.0

    def mu_pair(self, k: int, i: int) -> float:
        """mu_{k,i} of eq. 3.31 (bound of ||z_k x z_i||), constant case evaluated exactly."""
        if self.chain_parallel(k, i):
            return float(np.linalg.norm(np.cross(self.z[k], self.z[i])))
        return 1.0

    def dbar(self, k: int, i: int) -> float:
        if self.chain_parallel(k, i):
            return float(np.linalg.norm(np.cross(self.z[k], self.rot_before(i) @ self.dprime[i])))
        return float(np.linalg.norm(self.dprime[i]))

    def cbar(self, k: int, i: int) -> float:
        if self.chain_parallel(k, i):
            return float(np.linalg.norm(np.cross(self.z[k], self.rot[i] @ self.com[i])))
        return float(np.linalg.norm(self.com[i]))

    def bbar(self, k: int) -> float:
        """b_bar_k of eq. 3.19."""
        n = self.robot.n
        if not self.rev[k]:
            return 0.0
        return (sum(self.mbar[i] * self.g * self.dbar(k, i) for i in range(k + 1, n))
                + sum(self.m[i] * self.g * self.cbar(k, i) for i in range(k, n)))


def lemma35_b(robot: SerialRobot) -> tuple[float, dict[str, Any]]:
    """b of eq. 3.17 (Lemma 3.5), with the factor 2 of its proof (eq. 3.23, 3.41).

    Returns b and the intermediate numbers (mu_j, b_bar_k; 1-based keys).
    """
    geo = _Geometry(robot)
    n = robot.n
    mu = [geo.mu(j) for j in range(n)]
    bb = [geo.bbar(k) for k in range(n)]
    total = sum(mu[j] ** 2 * (2 * sum(bb[k] ** 2 for k in range(j + 1, n)) + bb[j] ** 2)
                for j in range(n))
    info = {"mu": {str(j + 1): mu[j] for j in range(n)},
            "b_bar": {str(k + 1): bb[k] for k in range(n)},
            "m_bar": {str(i + 1): float(geo.mbar[i]) for i in range(n)}}
    return float(np.sqrt(total)) * (1 + _REL), info


def theorem33_c4(robot: SerialRobot, ws: Workspace) -> tuple[float, dict[str, Any]]:
    """c4 of eq. 3.42-3.44, valid for |q_i| <= q_bar_i (prismatic limits of ``ws``).

    The bound of the (j, i) entry uses mu_{j,i} and that of the (j, k) entry, k < i, uses
    mu_{k,i}, as Lemma 3.6 (cases D and E) proves; eq. 3.44 prints mu_{j,i} in both.
    """
    b, info = lemma35_b(robot)
    geo = _Geometry(robot)
    n = robot.n
    us = {}
    for i in range(n):
        if geo.rev[i]:
            continue
        g_m = geo.mbar[i] * geo.g
        ubar = np.zeros((i + 1, i + 1))
        for j in range(i + 1):
            for k in range(j, i + 1):
                if k == i and geo.rev[j]:
                    ubar[j, k] = g_m * geo.mu(j) * geo.mu_pair(j, i)
                elif k < i and geo.rev[j] and geo.rev[k]:
                    ubar[j, k] = g_m * geo.mu(j) * geo.mu_pair(k, i) * ws.qbar(i)
        us[str(i + 1)] = float(np.sqrt(sum(2 * (ubar[j, j + 1:] ** 2).sum() + ubar[j, j] ** 2
                                           for j in range(i + 1))))
    info["u"] = us
    return (b + sum(us.values())) * (1 + _REL), info


def _dg_attained(ctx: BoundContext, ws: Workspace, label: str) -> dict[str, Any]:
    """max over W of ||dg/dq|| = max_{u, s = +-1} s u^T dg u, multi-start IPOPT."""
    robot, opt = ctx.robot, ctx.options
    n = robot.n
    rng = ctx.rng(label)
    pts = sample_box(rng, ws.lower, ws.upper, opt.samples)
    mats = np.asarray(robot.fast("dg").batch(pts)).reshape(-1, n, n)
    lam, vec = np.linalg.eigh(mats)
    absmax = np.abs(lam).argmax(axis=1)
    score = np.abs(lam[np.arange(len(pts)), absmax])
    order = np.argsort(-score)[:opt.starts]
    q_s, u_s, s_s = ca.SX.sym("q", n), ca.SX.sym("u", n), ca.SX.sym("s")
    nlp = MultiStartNLP(f"dg_{label}", ca.vertcat(q_s, u_s),
                        -s_s * ca.dot(u_s, robot.sym.dg(q_s) @ u_s), ca.dot(u_s, u_s) - 1,
                        p=s_s)
    lo, hi = ws.opt_box()
    lbx, ubx = np.concatenate([lo, -2 * np.ones(n)]), np.concatenate([hi, 2 * np.ones(n)])
    best_x, results = None, []
    for r in order:
        s = float(np.sign(lam[r, absmax[r]]) or 1.0)
        res = nlp.solve([np.concatenate([pts[r], vec[r, :, absmax[r]]])], lbx, ubx,
                        p=np.array([s]), on_start=lambda: ctx.progress(label))
        results.append(res)
        if res.converged and (best_x is None
                              or gravity_jacobian_norm(robot, ws.wrap(res.x[:n]))
                              > gravity_jacobian_norm(robot, best_x)):
            best_x = ws.wrap(res.x[:n])
    cands = [pts[order[0]]] + ([best_x] if best_x is not None else [])
    evals = [gravity_jacobian_norm(robot, c) for c in cands]
    pick = int(np.argmax(evals))
    conv = sum(r.converged for r in results)
    return {"attained": float(evals[pick]), "witness": ws.wrap(cands[pick]).tolist(),
            "status": f"{conv}/{len(results)} starts converged", "converged": conv > 0}


def _dg_proven(ctx: BoundContext, ws: Workspace) -> dict[str, float]:
    """Proven candidates for max ||dg/dq|| over W (expansion and Lipschitz grid)."""
    exp = ctx.expansion("dg", 1, ws)
    a0, rho, norms = exp.matrix_split()
    lip = _matrix_lipschitz(exp, norms)
    grid, margin = _lipschitz_grid(exp, ws, ctx.options.grid_points, lip)
    lam = _batched_eigvalsh(ctx.robot.fast("dg"), grid)
    return {"lemma_2_4_entrywise": float(np.linalg.norm(exp.sup_bound(), 2)) * (1 + _REL),
            "fourier_weyl": float(np.abs(np.linalg.eigvalsh(a0)).max() * (1 + _REL) + rho),
            "lipschitz_grid": float(np.abs(lam).max() * (1 + _REL) + margin)}


def _dg_candidates(ctx: BoundContext, ws: Workspace, att: dict[str, Any],
                   cands: dict[str, float]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Add the branch-and-bound candidate for max ||dg/dq|| over ``ws`` (when switched on)
    to ``cands``; returns (attained, possibly from its witness, and details)."""
    opt = ctx.options
    if not opt.branch_and_bound:
        return att, {}
    res = prove_hessian_norm(ctx.robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
                             max_boxes=opt.bnb_max_boxes, seed=opt.seed)
    ctx.progress("dg/dq branch and bound")
    cands["branch_and_bound"] = float(res.upper)
    return _merge_attained(att, res, +1, ws), {"branch_and_bound": _bnb_details(res,
                                                                                 res.upper)}


class BetaBound(Bound):
    """beta of eq. 1.2: Theorem 3.2 (b of Lemma 3.5) for class BGJ robots."""

    name = "beta"

    def compute(self, ctx: BoundContext) -> BoundResult:
        robot = ctx.robot
        b, info = lemma35_b(robot)
        if not ctx.classes.bgj:
            att = _dg_attained(ctx, ctx.ws_bgj, "beta")
            return BoundResult(
                "beta", None, att["attained"], att["witness"],
                "no uniform bound: the robot is outside class BGJ (Theorem 3.1); b of Lemma "
                "3.5 bounds only the part B of eq. 3.9; see c4", False, scope="none",
                status=att["status"], limits=ctx.ws_bgj.limits_dict(),
                details={"lemma_3_5_b": b, **info,
                         "attained_over": "W (prismatic joints within limits)"})
        att = _dg_attained(ctx, ctx.ws_bgj, "beta")
        cands = {"lemma_3_5": b, **_dg_proven(ctx, ctx.ws_bgj)}
        att, extra = _dg_candidates(ctx, ctx.ws_bgj, att, cands)
        best_name, best = _pick(cands, +1, att["attained"], "beta")
        return BoundResult(
            "beta", best, att["attained"], att["witness"],
            f"proven: smallest of b of Lemma 3.5 / Theorem 3.2 (eq. 3.17-3.21), the "
            f"expansion bounds and the branch and bound (here {best_name.replace('_', ' ')}: "
            f"{CANDIDATE_METHODS[best_name]}); attained = max ||dg/dq|| by multi-start IPOPT",
            True, formula=b, upper=best, gap=_gap(best, att["attained"]),
            status=att["status"],
            details={**_candidate_details(cands, best_name), **extra, **info})


class C4Bound(Bound):
    """c4 of eq. 1.4 by Theorem 3.3 (robots outside class BGJ; local to the limits)."""

    name = "c4"

    def compute(self, ctx: BoundContext) -> BoundResult:
        ws = ctx.ws_bgj
        formula, info = theorem33_c4(ctx.robot, ws)
        att = _dg_attained(ctx, ws, "c4")
        cands = {"theorem_3_3": formula, **_dg_proven(ctx, ws)}
        att, extra = _dg_candidates(ctx, ws, att, cands)
        best_name, best = _pick(cands, +1, att["attained"], "c4")
        lim = ", ".join(f"{k} in [{v[0]:g}, {v[1]:g}] m" for k, v in ws.limits_dict().items())
        return BoundResult(
            "c4", best, att["attained"], att["witness"],
            f"local (valid only for {lim}): smallest of c4 of Theorem 3.3 (eq. 3.42-3.44) and "
            f"the expansion and branch-and-bound bounds (here {best_name.replace('_', ' ')}: "
            f"{CANDIDATE_METHODS[best_name]}); attained by multi-start IPOPT", True,
            formula=formula, upper=best, gap=_gap(best, att["attained"]),
            status=att["status"], scope="local", limits=ws.limits_dict(),
            details={**_candidate_details(cands, best_name), **extra, **info})
