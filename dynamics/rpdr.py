"""The Rice Planar Delta Robot (RPDR): closed forms of section 4.2 of the Gunawardana thesis.

Two planar RR chains: "left" (joint 1 at the origin, links 1 and 3) and
"right" (joint 2 at (c, 0), links 2 and 4), closed where the tips of links 3
and 4 meet; q' = (q1, q2, q3, q4) with q1, q2 actuated (Figs. 4.1, 4.3).
This module holds

* Table 4.1 and the other printed numbers (:data:`TABLE_4_1`),
* the closed-form sigma of eqs. 4.23-4.24 for both assembly modes (the sign
  in front of the square root in eq. 4.23; Fig. 5.1),
* the printed closed forms of phi (4.15), psi_q' (4.17), D' (4.20), C' (4.21),
  g' (4.22) and det psi_q', which the tests compare with the model built
  from the robot file,
* the singularity classification of section 4.3 and the data of the
  singularity map of Fig. 4.4 (the figure itself is drawn in the report layer).

Notes on the printed formulas (checked against the Lagrangian of the model):

* eqs. 4.23-4.24 need the two-argument arctangent: tan^{-1}(B/A) must be read
  atan2(B, A), tan^{-1}(+-sqrt(.)/C) as atan2(+-sqrt(.), C), and eq. 4.24 as
  atan2(numerator, denominator); with the one-argument arctangent the
  formulas are wrong by pi in half of the quadrants.
* section 4.3 states det psi_q' = sin(q1 + q3 - q2 - q4); from eq. 4.17 it is
  a3 a4 sin(q1 + q3 - q2 - q4) (the factor a3 a4 = 0.0929 m^2 is dropped).
* eq. 4.22 has unbalanced parentheses; read as printed otherwise, it agrees
  with the model. D' of eq. 4.20 omits the rotor/transmission inertia of
  joints 1 and 2 (section 4.3.1), which is added on the diagonal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from robocert.dynamics.closed_description import ClosedChainDescription
from robocert.dynamics.sigma_result import SigmaResult
from robocert.errors import SigmaError

__all__ = [
    "ClosedChainModel",
    "RPDRParams",
    "TABLE_4_1",
    "RPDRSigma",
    "rpdr_sigma_analytic",
    "rpdr_phi",
    "rpdr_psi_jac",
    "rpdr_det_psi_jac",
    "rpdr_D_full",
    "rpdr_C_full",
    "rpdr_g_full",
    "rpdr_singularity_type",
    "rpdr_type2_points",
    "rpdr_singularity_map",
    "REGION_D_DEG",
]


class ClosedChainModel(Protocol):
    """What the closed forms read from a closed-chain robot
    (:class:`~robocert.dynamics.closed.ClosedChainRobot` is one).

    Attributes:
        desc: the validated description of the robot file.
        assembly_mode: the file's assembly mode (``"+"`` or ``"-"`` for the RPDR).
    """

    desc: ClosedChainDescription
    assembly_mode: str

    def phi(self, qf: Any) -> np.ndarray:
        """Constraint residual phi(q') (eq. 4.1)."""
        ...


@dataclass(frozen=True)
class RPDRParams:
    """RPDR parameters (SI): link lengths a_i, masses m_i, CoM distances lc_i,
    inertias I_i about the CoM (kg m^2), joint distance c, rotor inertia of
    joint 1 (and of joint 2 unless ``rotor2`` is given), gravity magnitude (along -y)."""

    a1: float
    a2: float
    a3: float
    a4: float
    c: float
    m1: float = 0.0
    m2: float = 0.0
    m3: float = 0.0
    m4: float = 0.0
    lc1: float = 0.0
    lc2: float = 0.0
    lc3: float = 0.0
    lc4: float = 0.0
    I1: float = 0.0
    I2: float = 0.0
    I3: float = 0.0
    I4: float = 0.0
    rotor: float = 0.0
    g: float = 9.81
    rotor2: float | None = None

    @property
    def rotor_joint2(self) -> float:
        """Rotor inertia of joint 2 (``rotor2``, or ``rotor`` when that is None)."""
        return self.rotor if self.rotor2 is None else self.rotor2


#: Table 4.1 and section 4.3.1 of the Gunawardana thesis.
TABLE_4_1 = RPDRParams(
    a1=0.2794, a2=0.2794, a3=0.3048, a4=0.3048, c=0.3048,
    m1=0.2451, m2=0.2352, m3=0.2611, m4=0.2611,
    lc1=0.1466, lc2=0.141, lc3=0.1581, lc4=0.1467,
    I1=2.779e-3, I2=2.607e-3, I3=3.476e-3, I4=3.476e-3,
    rotor=3.3263e-3, g=9.81,
)

#: The PD region D of section 4.3: (q1 range, q2 range) in degrees.
REGION_D_DEG = ((-150.0, -90.0), (-160.0, -100.0))


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def rpdr_sigma_analytic(q: Any, mode: int, params: RPDRParams) -> tuple[np.ndarray, np.ndarray]:
    """sigma(q) of eqs. 4.23-4.24 for assembly mode ``mode`` (+1 or -1, the sign
    of the square root in eq. 4.23).

    Args:
        q: (q1, q2) in rad, shape (2,) or (N, 2).
        mode: +1 or -1.
        params: geometry (a1..a4, c).

    Returns:
        (q', feasible): q' = (q1, q2, q3, q4) with q3, q4 in (-pi, pi], same
        leading shape as q (nan where there is no assembly), and the mask of
        points where A^2 + B^2 >= C^2 (an assembly exists).
    """
    q = np.asarray(q, dtype=float)
    q1, q2 = q[..., 0], q[..., 1]
    p = params
    lam = p.a2 * np.cos(q2) - p.a1 * np.cos(q1) + p.c
    mu = p.a2 * np.sin(q2) - p.a1 * np.sin(q1)
    a = 2.0 * p.a4 * lam
    b = 2.0 * p.a4 * mu
    cc = p.a3 ** 2 - p.a4 ** 2 - lam ** 2 - mu ** 2
    disc = a ** 2 + b ** 2 - cc ** 2
    feasible = disc >= 0.0
    root = np.sqrt(np.where(feasible, disc, np.nan))
    th24 = np.arctan2(b, a) + np.arctan2(mode * root, cc)            # eq. 4.23: q2 + q4
    q4 = _wrap(th24 - q2)
    q3 = _wrap(np.arctan2(mu + p.a4 * np.sin(th24), lam + p.a4 * np.cos(th24)) - q1)  # 4.24
    return np.stack([q1, q2, q3, q4], axis=-1), feasible


def rpdr_phi(qf: Any, p: RPDRParams) -> np.ndarray:
    """phi(q') of eq. 4.15 (m)."""
    q1, q2, q3, q4 = np.asarray(qf, dtype=float)
    return np.array([
        p.a1 * np.cos(q1) + p.a3 * np.cos(q1 + q3) - p.c - p.a2 * np.cos(q2)
        - p.a4 * np.cos(q2 + q4),
        p.a1 * np.sin(q1) + p.a3 * np.sin(q1 + q3) - p.a2 * np.sin(q2) - p.a4 * np.sin(q2 + q4),
    ])


def rpdr_psi_jac(qf: Any, p: RPDRParams) -> np.ndarray:
    """psi_q'(q') as printed in eq. 4.17."""
    q1, q2, q3, q4 = np.asarray(qf, dtype=float)
    s13, c13, s24, c24 = np.sin(q1 + q3), np.cos(q1 + q3), np.sin(q2 + q4), np.cos(q2 + q4)
    return np.array([
        [-p.a1 * np.sin(q1) - p.a3 * s13, p.a2 * np.sin(q2) + p.a4 * s24, -p.a3 * s13, p.a4 * s24],
        [p.a1 * np.cos(q1) + p.a3 * c13, -p.a2 * np.cos(q2) - p.a4 * c24, p.a3 * c13, -p.a4 * c24],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
    ])


def rpdr_det_psi_jac(qf: Any, p: RPDRParams) -> np.ndarray:
    """det psi_q' = a3 a4 sin(q1 + q3 - q2 - q4) (section 4.3 prints it without a3 a4)."""
    qf = np.asarray(qf, dtype=float)
    return p.a3 * p.a4 * np.sin(qf[..., 0] + qf[..., 2] - qf[..., 1] - qf[..., 3])


def rpdr_D_full(qf: Any, p: RPDRParams) -> np.ndarray:
    """D'(q') of eq. 4.20 plus the rotor inertias of joints 1, 2 on D'_11 and D'_22."""
    _, _, q3, q4 = np.asarray(qf, dtype=float)
    d11 = p.m1 * p.lc1 ** 2 + p.m3 * (p.a1 ** 2 + p.lc3 ** 2 + 2 * p.a1 * p.lc3 * np.cos(q3)) \
        + p.I1 + p.I3
    d13 = p.m3 * (p.lc3 ** 2 + p.a1 * p.lc3 * np.cos(q3)) + p.I3
    d22 = p.m2 * p.lc2 ** 2 + p.m4 * (p.a2 ** 2 + p.lc4 ** 2 + 2 * p.a2 * p.lc4 * np.cos(q4)) \
        + p.I2 + p.I4
    d24 = p.m4 * (p.lc4 ** 2 + p.a2 * p.lc4 * np.cos(q4)) + p.I4
    d33 = p.m3 * p.lc3 ** 2 + p.I3
    d44 = p.m4 * p.lc4 ** 2 + p.I4
    return np.array([[d11 + p.rotor, 0.0, d13, 0.0], [0.0, d22 + p.rotor_joint2, 0.0, d24],
                     [d13, 0.0, d33, 0.0], [0.0, d24, 0.0, d44]])


def rpdr_C_full(qf: Any, dqf: Any, p: RPDRParams) -> np.ndarray:
    """C'(q', dq') of eq. 4.21."""
    _, _, q3, q4 = np.asarray(qf, dtype=float)
    dq1, dq2, dq3, dq4 = np.asarray(dqf, dtype=float)
    h1 = -p.m3 * p.a1 * p.lc3 * np.sin(q3)
    h2 = -p.m4 * p.a2 * p.lc4 * np.sin(q4)
    return np.array([[h1 * dq3, 0.0, h1 * (dq1 + dq3), 0.0],
                     [0.0, h2 * dq4, 0.0, h2 * (dq2 + dq4)],
                     [-h1 * dq1, 0.0, 0.0, 0.0],
                     [0.0, -h2 * dq2, 0.0, 0.0]])


def rpdr_g_full(qf: Any, p: RPDRParams) -> np.ndarray:
    """g'(q') of eq. 4.22 (N m), gravity p.g along -y."""
    q1, q2, q3, q4 = np.asarray(qf, dtype=float)
    return p.g * np.array([
        (p.m1 * p.lc1 + p.m3 * p.a1) * np.cos(q1) + p.m3 * p.lc3 * np.cos(q1 + q3),
        (p.m2 * p.lc2 + p.m4 * p.a2) * np.cos(q2) + p.m4 * p.lc4 * np.cos(q2 + q4),
        p.m3 * p.lc3 * np.cos(q1 + q3),
        p.m4 * p.lc4 * np.cos(q2 + q4),
    ])


def rpdr_singularity_type(qf: Any, p: RPDRParams, tol: float = 1e-9) -> np.ndarray:
    """Section 4.3: 0 regular, 1 when q1 + q3 - q2 - q4 = n pi with n odd (links 3
    and 4 stretched into one line, the boundary of the workspace), 2 when n is
    even (the elbows coincide and links 3, 4 turn freely about them).

    ``tol`` applies to |det psi_q'| / (a3 a4).
    """
    qf = np.asarray(qf, dtype=float)
    ang = qf[..., 0] + qf[..., 2] - qf[..., 1] - qf[..., 3]
    singular = np.abs(np.sin(ang)) <= tol
    return np.where(singular, np.where(np.cos(ang) < 0.0, 1, 2), 0)


def rpdr_type2_points(p: RPDRParams) -> np.ndarray:
    """The (q1, q2) (rad) where the elbows coincide: the type-2 singularities, shape (k, 2)."""
    x = (p.a1 ** 2 - p.a2 ** 2 + p.c ** 2) / (2.0 * p.c)
    if p.a1 ** 2 < x ** 2:
        return np.zeros((0, 2))
    y = math.sqrt(p.a1 ** 2 - x ** 2)
    return np.array([[math.atan2(s * y, x), math.atan2(s * y, x - p.c)] for s in (1.0, -1.0)])


def rpdr_singularity_map(p: RPDRParams, n_grid: int = 361) -> dict[str, np.ndarray]:
    """det psi_q'(sigma(q)) on a grid of q1, q2 in [-180, 180] deg for both modes.

    Returns a dict with ``q1_deg``, ``q2_deg`` (1-D grids), ``det_plus``,
    ``det_minus`` (n_grid x n_grid, rows = q2, nan where no assembly),
    ``reach`` (|elbow-to-elbow distance| - (a3 + a4), <= 0 where an assembly
    exists; its zero level is the type-1 singular curve) and ``type2_deg``.
    """
    grid = np.linspace(-180.0, 180.0, n_grid)
    q1, q2 = np.meshgrid(np.radians(grid), np.radians(grid))
    q = np.stack([q1, q2], axis=-1)
    out: dict[str, np.ndarray] = {"q1_deg": grid, "q2_deg": grid}
    for mode, key in ((1, "det_plus"), (-1, "det_minus")):
        qf, ok = rpdr_sigma_analytic(q, mode, p)
        out[key] = np.where(ok, rpdr_det_psi_jac(qf, p), np.nan)
    lam = p.a2 * np.cos(q2) - p.a1 * np.cos(q1) + p.c
    mu = p.a2 * np.sin(q2) - p.a1 * np.sin(q1)
    out["reach"] = np.hypot(lam, mu) - (p.a3 + p.a4)
    out["type2_deg"] = np.degrees(rpdr_type2_points(p))
    return out


class RPDRSigma:
    """Closed-form sigma bound to a robot built from an RPDR file."""

    def __init__(self, params: RPDRParams, mode: int) -> None:
        self.params = params
        self.mode = mode

    @classmethod
    def from_robot(cls, robot: ClosedChainModel, reference: np.ndarray) -> RPDRSigma:
        """Read a1..a4, c from the robot and the mode from the file.

        Raises:
            ValueError: the robot does not have the RPDR structure, the mode is
                not "+" or "-", or the reference is not in that mode.
        """
        params = rpdr_params_from_robot(robot)
        if robot.assembly_mode not in ("+", "-"):
            raise ValueError(f"the rpdr closed form needs assembly.mode '+' or '-' (sign of "
                             f"the root in eq. 4.23), got {robot.assembly_mode!r}")
        mode = 1 if robot.assembly_mode == "+" else -1
        qf, ok = rpdr_sigma_analytic(reference[:2], mode, params)
        if not ok or np.max(np.abs(_wrap(qf - reference))) > 1e-6:
            raise ValueError(f"the reference configuration is not in assembly mode "
                             f"{robot.assembly_mode!r} of eq. 4.23")
        return cls(params, mode)

    def solve(self, robot: ClosedChainModel, q: np.ndarray, q_start: np.ndarray | None,
              tol: float) -> SigmaResult:
        """Evaluate eqs. 4.23-4.24 (branch and 2 pi shifts nearest to q_start if given)."""
        modes = (self.mode,) if q_start is None else (self.mode, -self.mode)
        best: np.ndarray | None = None
        for mode in modes:
            qf, ok = rpdr_sigma_analytic(q, mode, self.params)
            if not ok:
                continue
            if q_start is not None:
                qf[2:] = q_start[2:] + _wrap(qf[2:] - q_start[2:])
            if best is None or (q_start is not None and
                                np.linalg.norm(qf - q_start) < np.linalg.norm(best - q_start)):
                best = qf
        if best is None:
            raise SigmaError(f"RPDR: no assembly at q = {np.degrees(q).round(4).tolist()} deg "
                             "(elbows farther apart than a3 + a4)", q=q)
        res = float(np.linalg.norm(np.concatenate([robot.phi(best), best[:2] - q])))
        return SigmaResult(best, res, 0, res <= tol)


def rpdr_params_from_robot(robot: ClosedChainModel) -> RPDRParams:
    """RPDRParams (geometry, masses, inertias) read from a closed-chain robot.

    Raises:
        ValueError: the robot is not two planar RR chains closed at their tips
            with the first joints actuated, as in Fig. 4.3.
    """
    d = robot.desc
    if len(d.chains) != 2 or [c.joint_types for c in d.chains] != ["RR", "RR"] \
            or len(d.closures) != 1 or not d.closures[0].planar:
        raise ValueError("the rpdr closed form needs two RR chains and one planar closure")
    if d.full_index[:2] != ((0, 0), (1, 0)):
        raise ValueError("the rpdr closed form needs the first joint of each chain actuated")
    cl = d.closures[0]
    if (cl.chain_a, cl.chain_b) != (0, 1):
        raise ValueError("the rpdr closure must have chain_a = first chain, chain_b = second")
    left, right = d.chains
    for chain in (left, right):
        if not np.allclose(chain.base_rotation, np.eye(3)):
            raise ValueError("the rpdr closed form needs unrotated chain bases")
        if any(abs(l.alpha) > 1e-12 or abs(l.theta) > 1e-12 for l in chain.links) \
                or abs(chain.links[0].a) > 1e-12:
            raise ValueError("the rpdr closed form needs alpha = theta = 0 and a = 0 for "
                             "the first link")
        if any(abs(l.com[1]) > 1e-12 for l in chain.links):
            raise ValueError("the rpdr closed form needs centres of mass on the link x axes")
    if np.linalg.norm(left.base_position[:2]) > 1e-12 or abs(right.base_position[1]) > 1e-12:
        raise ValueError("the rpdr closed form needs joint 1 at the origin and joint 2 on "
                         "the x axis")
    if abs(cl.point_a[1]) > 1e-12 or abs(cl.point_b[1]) > 1e-12:
        raise ValueError("the rpdr closure points must lie on the x axes of the last frames")
    l1, l3 = left.links
    l2, l4 = right.links
    return RPDRParams(
        a1=l3.a, a2=l4.a, a3=float(cl.point_a[0]), a4=float(cl.point_b[0]),
        c=float(right.base_position[0]),
        m1=l1.mass, m2=l2.mass, m3=l3.mass, m4=l4.mass,
        lc1=float(l1.com[0]), lc2=float(l2.com[0]), lc3=float(l3.com[0]), lc4=float(l4.com[0]),
        I1=float(l1.inertia[2, 2]), I2=float(l2.inertia[2, 2]), I3=float(l3.inertia[2, 2]),
        I4=float(l4.inertia[2, 2]), rotor=l1.rotor_inertia, rotor2=l2.rotor_inertia,
        g=float(-d.gravity[1]),
    )
