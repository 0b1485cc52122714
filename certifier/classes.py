"""Classes BD and BGJ of a serial robot, decided for all configurations, with witnesses.

Class BD (section 2.2 of the Gunawardana thesis, conditions 2.1-2.4): every prismatic
joint p has its axis of translation parallel to the axis of every revolute joint i < p,
for all configurations. By Theorem 2.2 this is exactly the class whose C(q, qdot) is
uniformly bounded, and (Lemma 2.2) whose inertia matrix does not depend on the prismatic
variables.

Class BGJ (Definition 3.2): for every revolute joint j preceding a prismatic joint i,
either z_j x z_i = 0 for all q (condition 3.2a) or z_j x v_c = 0 for all q (condition
3.2b, v_c the unit vector against gravity). By Theorem 3.1 this is exactly the class whose
Hessian dg/dq is uniformly bounded.

"Always parallel" is decided for every configuration, not at samples:

* symbolically, when the CasADi expression of the cross product is structurally zero;
* otherwise by exact trigonometric interpolation: each component of a joint axis z_k
  (world frame) is a product of the rotations R_z(theta_l + q_l), l < k, each entering
  once, so it is a trigonometric polynomial of degree <= 1 in every revolute variable and
  does not depend on prismatic variables. The cross product of two axes therefore has
  degree <= 2 in every variable (degree 1 for z_k x v_c) and is identically zero if and
  only if it vanishes on the tensor grid of 2 d + 1 equispaced angles per variable it
  depends on (the grid determines all Fourier coefficients uniquely). The grid values are
  evaluated in floating point; "zero" means below ``tol`` (default 1e-9, for unit vectors).
  When the cross product is not identically zero the grid point with the largest value is
  a configuration where the axes are not parallel.

When a robot is outside a class, a witness is built from the proofs of Theorems 2.2 and
3.1: the entry C[i, i] (qdot = e_p) and the entry dg/dq[j, j] are affine in the prismatic
variable with a non-zero slope, so a finite q_p makes ||C(q, qdot)|| / ||qdot|| (resp.
||dg/dq||) exceed any given threshold; the witness gives that configuration and the value
evaluated there with the model.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.json_fields import typed
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError

__all__ = [
    "ParallelDecision",
    "PairCheck",
    "Classification",
    "decide_zero_vector",
    "axes_parallel",
    "axis_vertical",
    "axis_fixed",
    "up_vector",
    "classify",
    "interpolation_method",
    "SYMBOLIC",
    "PARALLEL_TOL",
]

#: Tolerance on |cross product| of unit vectors below which a grid value counts as zero.
PARALLEL_TOL = 1e-9

#: ``method`` of a decision read off the expression graph (exact, no arithmetic).
SYMBOLIC = "structural zero of the symbolic cross product"


def interpolation_method(degree: int, tol: float = PARALLEL_TOL) -> str:
    """``method`` of a decision on the interpolation grid (degree <= ``degree`` per joint)."""
    return (f"trigonometric polynomial of degree <= {degree} per joint, exactly determined by "
            f"a {2 * degree + 1}-point-per-joint grid, floating-point threshold {tol:g}")


@dataclass(frozen=True)
class ParallelDecision:
    """Whether a vector expression of q (a cross product of unit vectors) is identically zero.

    Attributes:
        zero: True when the expression vanishes for every configuration.
        method: how it was decided, in words: :data:`SYMBOLIC` (structural zero of the
            CasADi expression), or the interpolation text of :func:`interpolation_method`
            (grid size per joint and the floating-point threshold).
        witness: a configuration (rad) where the expression is not zero, else None.
        magnitude: the norm of the expression at the witness (0 when ``zero``).
        grid_points: number of interpolation nodes evaluated (0 for symbolic).
    """

    zero: bool
    method: str
    witness: tuple[float, ...] | None
    magnitude: float
    grid_points: int


def up_vector(robot: SerialRobot) -> np.ndarray | None:
    """v_c of section 3.1: the unit vector opposite to gravity (world frame), None if g = 0."""
    grav = np.asarray(robot.desc.gravity, dtype=float)
    norm = float(np.linalg.norm(grav))
    if norm == 0.0:
        return None
    return -grav / norm


def decide_zero_vector(robot: SerialRobot, expr: ca.SX, degree: int,
                       tol: float = PARALLEL_TOL) -> ParallelDecision:
    """Decide whether ``expr(q)`` (3 x 1 SX in ``robot.symbols.q``) is identically zero.

    Args:
        robot: the robot whose joint variables appear in ``expr``.
        expr: the expression; it must be a trigonometric polynomial of degree at most
            ``degree`` in every revolute variable and independent of prismatic variables.
        degree: the per-variable degree bound (1 or 2 for axes and their cross products).
        tol: threshold on the grid values (norm of a cross product of unit vectors).
    """
    q = robot.symbols.q
    if all(expr[i].is_zero() for i in range(expr.numel())):
        return ParallelDecision(True, SYMBOLIC, None, 0.0, 0)
    deps = [k for k in range(robot.n) if ca.depends_on(expr, q[k])]
    for k in deps:
        if not robot.desc.links[k].revolute:
            raise CertificateError(f"axis expression depends on prismatic joint {k + 1}; "
                                   "joint axes never do (internal model inconsistency)")
    nodes = 2 * degree + 1
    angles = 2.0 * np.pi * np.arange(nodes) / nodes
    grid = np.zeros((nodes ** len(deps), robot.n))
    for row, combo in enumerate(itertools.product(angles, repeat=len(deps))):
        grid[row, deps] = combo
    fun = ca.Function("axis_expr", [q], [ca.densify(expr)])
    values = np.asarray(fun.map(grid.shape[0])(grid.T)).T
    norms = np.linalg.norm(values, axis=1)
    worst = int(np.argmax(norms))
    method = interpolation_method(degree, tol)
    if norms[worst] <= tol:
        return ParallelDecision(True, method, None, 0.0, grid.shape[0])
    return ParallelDecision(False, method,
                            tuple(float(v) for v in grid[worst]), float(norms[worst]),
                            grid.shape[0])


def axes_parallel(robot: SerialRobot, i: int, p: int) -> ParallelDecision:
    """Decide z_i x z_p = 0 for all q (0-based joint indices)."""
    ax = robot.symbols.axes
    return decide_zero_vector(robot, ca.cross(ax[i], ax[p]), degree=2)


def axis_vertical(robot: SerialRobot, j: int) -> ParallelDecision:
    """Decide z_j x v_c = 0 for all q (0-based); gravity must be non-zero."""
    vc = up_vector(robot)
    if vc is None:
        raise CertificateError("no gravity: v_c is undefined")
    return decide_zero_vector(robot, ca.cross(robot.symbols.axes[j], ca.SX(vc)), degree=1)


def axis_fixed(robot: SerialRobot, j: int) -> bool:
    """True when z_j is constant in the base frame (used by mu_j of eq. 3.18).

    By Lemma 2.1, d z_j / d q_l = z_l x z_j for a revolute l < j, so z_j is constant if and
    only if it is always parallel to every preceding revolute axis.
    """
    return all(axes_parallel(robot, l, j).zero for l in range(j)
               if robot.desc.links[l].revolute)


@dataclass
class PairCheck:
    """A revolute joint j preceding a prismatic joint i (1-based in :meth:`to_dict`)."""

    revolute: int
    prismatic: int
    parallel: ParallelDecision
    vertical: ParallelDecision | None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "revolute_joint": self.revolute + 1, "prismatic_joint": self.prismatic + 1,
            "axes_always_parallel": self.parallel.zero, "parallel_method": self.parallel.method,
        }
        if self.parallel.witness is not None:
            out["not_parallel_at"] = list(self.parallel.witness)
        if self.vertical is not None:
            out["revolute_axis_always_vertical"] = self.vertical.zero
            out["vertical_method"] = self.vertical.method
        return out

    @classmethod
    def from_dict(cls, data: Any) -> PairCheck:
        """Rebuild a pair from its :meth:`to_dict` form.

        The certificate does not record a decision's ``magnitude`` and ``grid_points``:
        they come back as nan (0 for an identically zero vector) and 0.

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field).
        """
        where = "classes.pairs"
        if not isinstance(data, dict):
            raise CertificateError(f"{where}: expected a table, got {type(data).__name__}")
        rev = typed(data, "revolute_joint", int, where)
        pris = typed(data, "prismatic_joint", int, where)
        zero = typed(data, "axes_always_parallel", bool, where)
        at = data.get("not_parallel_at")
        if at is not None and not isinstance(at, list):
            raise CertificateError(f"{where}: field 'not_parallel_at' must be a list")
        parallel = ParallelDecision(zero, typed(data, "parallel_method", str, where),
                                    None if at is None else tuple(at),
                                    0.0 if zero else float("nan"), 0)
        vertical = None
        if "revolute_axis_always_vertical" in data:
            vzero = typed(data, "revolute_axis_always_vertical", bool, where)
            vertical = ParallelDecision(vzero, typed(data, "vertical_method", str, where), None,
                                        0.0 if vzero else float("nan"), 0)
        return cls(rev - 1, pris - 1, parallel, vertical)


@dataclass
class Classification:
    """Result of :func:`classify`.

    Attributes:
        bd: class BD (Theorem 2.2: C uniformly bounded, D uniformly bounded).
        bgj: class BGJ (Theorem 3.1: dg/dq uniformly bounded).
        pairs: every (revolute j, prismatic i > j) pair with its decisions.
        bd_witness / bgj_witness: the unboundedness witness when outside the class.
        method: how "always parallel" was decided.
    """

    bd: bool
    bgj: bool
    pairs: list[PairCheck] = field(default_factory=list)
    bd_witness: dict[str, Any] | None = None
    bgj_witness: dict[str, Any] | None = None
    method: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The ``classes`` block of ``certificate.json``."""
        return {"BD": self.bd, "BGJ": self.bgj, "method": self.method,
                "pairs": [p.to_dict() for p in self.pairs],
                "BD_witness": self.bd_witness, "BGJ_witness": self.bgj_witness}

    @classmethod
    def from_dict(cls, data: Any) -> Classification:
        """Rebuild a classification from its :meth:`to_dict` form.

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field).
        """
        where = "classes"
        if not isinstance(data, dict):
            raise CertificateError(f"{where}: expected a table, got {type(data).__name__}")
        witnesses = []
        for key in ("BD_witness", "BGJ_witness"):
            if key not in data:
                raise CertificateError(f"{where}: missing field '{key}'")
            if data[key] is not None and not isinstance(data[key], dict):
                raise CertificateError(f"{where}: field '{key}' must be a table or null")
            witnesses.append(data[key])
        return cls(typed(data, "BD", bool, where), typed(data, "BGJ", bool, where),
                   [PairCheck.from_dict(p) for p in typed(data, "pairs", list, where)],
                   witnesses[0], witnesses[1], typed(data, "method", str, where))





def _affine_root(value0: float, slope: float, threshold: float) -> float:
    """A t with |value0 + slope t| > threshold (slope != 0), of the sign of slope."""
    return float(np.sign(slope) * 1.5 * (threshold + abs(value0)) / abs(slope))


def _bd_witness(robot: SerialRobot, pair: PairCheck, threshold: float) -> dict[str, Any]:
    """Proof of Theorem 2.2: c_{p,i,i} = a + b q_p with b = ||z_i x z_p||^2 sum_{l>=p} m_l."""
    i, p = pair.revolute, pair.prismatic
    q = np.array(pair.parallel.witness, dtype=float)
    qdot = np.zeros(robot.n)
    qdot[p] = 1.0
    q[p] = 0.0
    c0 = robot.C(q, qdot)[i, i]
    q[p] = 1.0
    slope = robot.C(q, qdot)[i, i] - c0
    if abs(slope) <= 1e-12:
        raise CertificateError(f"no growth of C[{i + 1},{i + 1}] along q_{p + 1} at the "
                               "non-parallel configuration (model inconsistent with Thm 2.2)",
                               witness=q.tolist())
    q[p] = _affine_root(c0, slope, threshold)
    ratio = float(np.linalg.norm(robot.C(q, qdot), 2))
    return {"joints": [i + 1, p + 1], "q": q.tolist(), "qdot": qdot.tolist(),
            "quantity": "||C(q, qdot)|| / ||qdot||", "value": ratio, "threshold": threshold,
            "slope_per_m": float(slope),
            "explanation": f"C[{i + 1},{i + 1}] = c_{{{p + 1},{i + 1},{i + 1}}} qdot_{p + 1} "
                           f"grows linearly in q_{p + 1} (Theorem 2.2); at q_{p + 1} = "
                           f"{q[p]:.4g} m the ratio is {ratio:.4g} > {threshold:.4g}"}


def _bgj_witness(robot: SerialRobot, pair: PairCheck, threshold: float,
                 rng: np.random.Generator) -> dict[str, Any]:
    """Proof of Theorem 3.1: dg/dq[j, j] = alpha_j + beta_j q_i with beta_j != 0 somewhere."""
    j, i = pair.revolute, pair.prismatic
    vc = up_vector(robot)
    if vc is None:
        raise CertificateError("no gravity: every robot is in class BGJ, no witness exists")
    axes = robot.fast("axes")
    cands = [np.array(pair.parallel.witness, dtype=float)]
    if pair.vertical is not None and pair.vertical.witness is not None:
        cands.append(np.array(pair.vertical.witness, dtype=float))
    cands += list(rng.uniform(-np.pi, np.pi, size=(64, robot.n)))

    def score(qq: np.ndarray) -> float:
        z = np.asarray(axes(qq))  # joint axes in the base frame, one column per joint
        zj, zi = z[:3, j], z[:3, i]
        return float(np.linalg.norm(np.cross(zj, zi)) * np.linalg.norm(np.cross(zj, vc)))

    q = max(cands, key=score).copy()
    best = (0.0, 0.0, q[j])
    for ang in np.linspace(-np.pi, np.pi, 73):
        q[j] = ang
        q[i] = 0.0
        h0 = robot.dg(q)[j, j]
        q[i] = 1.0
        slope = robot.dg(q)[j, j] - h0
        if abs(slope) > abs(best[1]):
            best = (h0, slope, ang)
    h0, slope, q[j] = best
    if abs(slope) <= 1e-12:
        raise CertificateError(f"no growth of dg/dq[{j + 1},{j + 1}] along q_{i + 1} "
                               "(model inconsistent with Theorem 3.1)", witness=q.tolist())
    q[i] = _affine_root(h0, slope, threshold)
    norm = float(np.max(np.abs(np.linalg.eigvalsh(robot.dg(q)))))
    return {"joints": [j + 1, i + 1], "q": q.tolist(), "quantity": "||dg/dq||",
            "value": norm, "threshold": threshold, "slope_per_m": float(slope),
            "explanation": f"dg/dq[{j + 1},{j + 1}] grows linearly in q_{i + 1} (Theorem 3.1); "
                           f"at q_{i + 1} = {q[i]:.4g} m, ||dg/dq|| = {norm:.4g} > "
                           f"{threshold:.4g}"}


def classify(robot: SerialRobot, c_threshold: float = 1e3, seed: int = 0) -> Classification:
    """Decide classes BD and BGJ; attach witnesses of unboundedness when outside.

    Args:
        robot: the serial robot.
        c_threshold: the number the witnesses' ||C|| / ||qdot|| and ||dg/dq|| must exceed.
        seed: seed of the random candidates used to locate the BGJ witness.
    """
    links = robot.desc.links
    vc = up_vector(robot)
    pairs: list[PairCheck] = []
    for p in range(robot.n):
        if links[p].revolute:
            continue
        for i in range(p):
            if not links[i].revolute:
                continue
            par = axes_parallel(robot, i, p)
            vert = None if (par.zero or vc is None) else axis_vertical(robot, i)
            pairs.append(PairCheck(i, p, par, vert))
    bd = all(pc.parallel.zero for pc in pairs)
    bgj = vc is None or all(pc.parallel.zero or (pc.vertical is not None and pc.vertical.zero)
                            for pc in pairs)
    methods = sorted({pc.parallel.method for pc in pairs}
                     | {pc.vertical.method for pc in pairs if pc.vertical is not None})
    if not pairs:
        method = "joint types only: no revolute joint precedes a prismatic joint"
    else:
        method = "axes decided for all q by " + " and ".join(methods)
        if vc is None:
            method += "; no gravity, so dg/dq = 0 and the robot is BGJ"
    out = Classification(bd, bgj, pairs, method=method)
    rng = np.random.default_rng(seed)
    if not bd:
        bad = next(pc for pc in pairs if not pc.parallel.zero)
        out.bd_witness = _bd_witness(robot, bad, c_threshold)
    if not bgj:
        bad = next(pc for pc in pairs if not pc.parallel.zero
                   and pc.vertical is not None and not pc.vertical.zero)
        out.bgj_witness = _bgj_witness(robot, bad, c_threshold, rng)
    return out
