"""The spatial Delta robot: closed-form sigma (three-sphere intersection).

A Delta (examples/robots/delta.toml) is cut open into three R-U chains: the
actuated shoulder (joint 1), a universal joint at the elbow (joints 2 and 3,
intersecting axes) and the forearm, whose tip is the closure point. Two
spatial closures make the three tips coincide at the platform point P
(point-platform model: the platform only translates, so each chain is
shifted by its platform attachment offset and the tips meet at P). In the
coordinates of section 4.1.1 of the Gunawardana thesis, q' lists the three
shoulders first, then (elbow, forearm) of each chain; n = 3, n' = 9 and phi
has 6 equations.

The closed form of q' = sigma(q):

1. the elbow centres E_i(q_i) follow from the shoulder angles alone;
2. the tip of chain i lies on the sphere of radius L_i = |p_i| about E_i
   (p_i the closure point in the forearm frame), so P is an intersection of
   three spheres: two solutions, mirror images in the plane of the elbows
   (trilateration with the frame e_x along E_2 - E_1, e_z along
   n = (E_2 - E_1) x (E_3 - E_1));
3. the universal joint of chain i is solved for the forearm direction P - E_i
   (a two-axis inverse kinematics): with v = (R_1 Rx(alpha_2))^T (P - E_i) in
   the frame before the elbow joint and phi_j = theta_j + q_j,
   v = Rz(phi_2) Rx(alpha_3) Rz(phi_3) p_i. Its z component gives
   rho sin(phi_3 + delta) = (v_z - cos(alpha_3) p_z) / sin(alpha_3) with
   rho e^{i delta} = p_x + i p_y, the x-y components then phi_2.

Branch choice. The assembly mode is the side of the elbow plane: ``"below"``
takes (P - E_1) . n < 0, ``"above"`` (P - E_1) . n > 0; with the chains
numbered counterclockwise seen from above, "below" is the working mode of a
Delta (platform under the elbows). Each universal joint has two coordinate
solutions for one forearm direction (phi_3 + delta and pi - (phi_3 + delta),
phi_2 following; it shifts by pi when the tip lies on the forearm x axis); the
closed form takes cos(phi_3 + delta) >= 0, for the file's chains
|q_forearm| <= 90 deg. Given a previous solution q_start, the
mode, each joint's branch and the 2 pi shifts of the passive angles nearest to
it are taken instead. The modes meet where P lies in the elbow plane (a
singularity of psi_q').
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from robocert.dynamics.rpdr import ClosedChainModel
from robocert.dynamics.sigma_result import SigmaResult
from robocert.errors import SigmaError

__all__ = [
    "DeltaChain",
    "DeltaParams",
    "DeltaSigma",
    "MODES",
    "delta_params_from_robot",
    "delta_elbows",
    "delta_platform",
    "delta_chain_passive",
    "delta_sigma_analytic",
]

#: The assembly modes: side of the elbow plane, relative to (E2 - E1) x (E3 - E1).
MODES = {"below": -1, "above": 1}
_TOL = 1e-12


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _wrap(x: Any) -> Any:
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(x, dtype=float), 2.0 * np.pi)


@dataclass(frozen=True)
class DeltaChain:
    """One R-U chain in modified DH form (SI units, angles in rad).

    Attributes:
        base_position, base_rotation: placement of the chain's base frame.
        alpha, a, d, theta: the three DH rows (shoulder, elbow, forearm), each (3,);
            a[2] = d[2] = 0 (the universal-joint axes intersect).
        tip: the closure point in the forearm frame, (3,).
    """

    base_position: np.ndarray
    base_rotation: np.ndarray
    alpha: np.ndarray
    a: np.ndarray
    d: np.ndarray
    theta: np.ndarray
    tip: np.ndarray

    @property
    def forearm_length(self) -> float:
        """L = |tip|, distance from the elbow centre to the closure point (m)."""
        return float(np.linalg.norm(self.tip))

    @cached_property
    def _constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """B Rx(alpha_1), o_1, Rx(alpha_2) and the elbow offset a_2 x + d_2 Rx(alpha_2) z."""
        ex = np.array([1.0, 0.0, 0.0])
        rx1, rx2 = _rx(self.alpha[0]), _rx(self.alpha[1])
        o1 = self.base_position + self.base_rotation @ (self.a[0] * ex + self.d[0] * rx1[:, 2])
        return self.base_rotation @ rx1, o1, rx2, self.a[1] * ex + self.d[1] * rx2[:, 2]

    def shoulder_frame(self, q1: float) -> tuple[np.ndarray, np.ndarray]:
        """(R_1, o_1): world rotation and origin of frame 1 at shoulder angle q1."""
        b1, o1, _, _ = self._constants
        return b1 @ _rz(self.theta[0] + q1), o1

    def elbow_frame(self, q1: float) -> tuple[np.ndarray, np.ndarray]:
        """(R_1 Rx(alpha_2), E): the frame before the elbow joint turns, and the elbow
        centre E (origin of frames 2 and 3), in the world."""
        _, _, rx2, offset = self._constants
        r1, o1 = self.shoulder_frame(q1)
        return r1 @ rx2, o1 + r1 @ offset

    def elbow(self, q1: float) -> np.ndarray:
        """World position of the elbow centre E (origin of frames 2 and 3)."""
        return self.elbow_frame(q1)[1]


@dataclass(frozen=True)
class DeltaParams:
    """The three chains of a Delta, in the order of the robot file."""

    chains: tuple[DeltaChain, DeltaChain, DeltaChain]


def delta_elbows(q: Any, params: DeltaParams) -> np.ndarray:
    """Elbow centres E_1, E_2, E_3 (rows, m) at shoulder angles q (3,), rad."""
    q = np.asarray(q, dtype=float)
    return np.array([c.elbow(float(qi)) for c, qi in zip(params.chains, q, strict=True)])


def delta_platform(elbows: np.ndarray, lengths: Any, mode: int) -> np.ndarray | None:
    """The point at distances ``lengths`` from the three ``elbows`` on side ``mode``.

    ``mode`` is -1 ("below") or +1 ("above"): the sign of (P - E_1) . n with
    n = (E_2 - E_1) x (E_3 - E_1). Returns None when the spheres do not meet
    or the elbows are collinear (no assembly).
    """
    e1, e2, e3 = np.asarray(elbows, dtype=float)
    l1, l2, l3 = (float(x) for x in lengths)
    d = float(np.linalg.norm(e2 - e1))
    if d <= _TOL:
        return None
    ex = (e2 - e1) / d
    i = float(ex @ (e3 - e1))
    ey = e3 - e1 - i * ex
    j = float(np.linalg.norm(ey))
    if j <= _TOL * max(1.0, d):
        return None
    ey = ey / j
    ez = np.array([ex[1] * ey[2] - ex[2] * ey[1], ex[2] * ey[0] - ex[0] * ey[2],
                   ex[0] * ey[1] - ex[1] * ey[0]])
    x = (l1 ** 2 - l2 ** 2 + d ** 2) / (2.0 * d)
    y = (l1 ** 2 - l3 ** 2 + i ** 2 + j ** 2 - 2.0 * i * x) / (2.0 * j)
    z2 = l1 ** 2 - x ** 2 - y ** 2
    if z2 < 0.0:
        return None
    return e1 + x * ex + y * ey + mode * math.sqrt(z2) * ez


def delta_chain_passive(chain: DeltaChain, q1: float, point: np.ndarray,
                        branch: int = 1) -> np.ndarray | None:
    """(q_elbow, q_forearm) in (-pi, pi] putting the tip of ``chain`` at ``point``.

    ``branch`` +1 takes cos(phi_3 + delta) >= 0, -1 the other universal-joint
    solution (see the module docstring). Returns None when the forearm cannot
    reach the direction or the universal joint is at its singularity.
    """
    pre, elbow = chain.elbow_frame(q1)
    v = pre.T @ (np.asarray(point, dtype=float) - elbow)
    p = chain.tip
    sa, ca_ = math.sin(chain.alpha[2]), math.cos(chain.alpha[2])
    rho, delta = math.hypot(p[0], p[1]), math.atan2(p[1], p[0])
    s = (float(v[2]) - ca_ * p[2]) / (sa * rho)
    if abs(s) > 1.0 + 1e-9:
        return None
    base = math.asin(max(-1.0, min(1.0, s)))
    phi3 = (base if branch > 0 else math.pi - base) - delta
    w = _rx(chain.alpha[2]) @ _rz(phi3) @ p
    if math.hypot(w[0], w[1]) <= _TOL or math.hypot(v[0], v[1]) <= _TOL:
        return None
    phi2 = math.atan2(v[1], v[0]) - math.atan2(w[1], w[0])
    return _wrap(np.array([phi2 - chain.theta[1], phi3 - chain.theta[2]]))


def delta_sigma_analytic(q: Any, mode: int, params: DeltaParams,
                         branches: tuple[int, int, int] = (1, 1, 1)) -> np.ndarray | None:
    """sigma(q) of the Delta in assembly mode ``mode`` (-1 below, +1 above).

    Args:
        q: shoulder angles (3,), rad.
        mode: side of the elbow plane (see :func:`delta_platform`).
        params: the geometry.
        branches: universal-joint branch of each chain (see :func:`delta_chain_passive`).

    Returns:
        q' = (q_1, q_2, q_3, elbow_1, forearm_1, elbow_2, forearm_2, elbow_3,
        forearm_3) with the passive angles in (-pi, pi], or None where there is
        no assembly.
    """
    q = np.asarray(q, dtype=float)
    lengths = [c.forearm_length for c in params.chains]
    point = delta_platform(delta_elbows(q, params), lengths, mode)
    if point is None:
        return None
    passive = []
    for chain, qi, b in zip(params.chains, q, branches, strict=True):
        ang = delta_chain_passive(chain, float(qi), point, b)
        if ang is None:
            return None
        passive.append(ang)
    return np.concatenate([q, *passive])


def _candidates(q: np.ndarray, params: DeltaParams, mode: int,
                start: np.ndarray) -> np.ndarray | None:
    """The solution of ``mode`` with each chain's branch and 2 pi shifts nearest to start."""
    point = delta_platform(delta_elbows(q, params), [c.forearm_length for c in params.chains],
                           mode)
    if point is None:
        return None
    out = [q]
    for k, chain in enumerate(params.chains):
        ref = start[3 + 2 * k:5 + 2 * k]
        best = None
        for b in (1, -1):
            ang = delta_chain_passive(chain, float(q[k]), point, b)
            if ang is None:
                continue
            ang = ref + _wrap(ang - ref)
            if best is None or np.linalg.norm(ang - ref) < np.linalg.norm(best - ref):
                best = ang
        if best is None:
            return None
        out.append(best)
    return np.concatenate(out)


class DeltaSigma:
    """Closed-form sigma bound to a robot built from a Delta file."""

    def __init__(self, params: DeltaParams, mode: int) -> None:
        self.params = params
        self.mode = mode

    @classmethod
    def from_robot(cls, robot: ClosedChainModel, reference: np.ndarray) -> DeltaSigma:
        """Read the geometry from the robot and the mode from the file.

        Raises:
            ValueError: the robot does not have the Delta structure, the mode is
                not "below" or "above", or the reference is not in that mode
                with |forearm angles| <= 90 deg (the principal branch).
        """
        params = delta_params_from_robot(robot)
        if robot.assembly_mode not in MODES:
            raise ValueError(f"the delta closed form needs assembly.mode 'below' or 'above' "
                             f"(side of the elbow plane), got {robot.assembly_mode!r}")
        mode = MODES[robot.assembly_mode]
        qf = delta_sigma_analytic(reference[:3], mode, params)
        if qf is None or np.max(np.abs(_wrap(qf - reference))) > 1e-6:
            raise ValueError(f"the reference configuration is not in assembly mode "
                             f"{robot.assembly_mode!r} on the principal universal-joint "
                             "branch of the delta closed form")
        return cls(params, mode)

    def solve(self, robot: ClosedChainModel, q: np.ndarray, q_start: np.ndarray | None,
              tol: float) -> SigmaResult:
        """Evaluate the closed form (mode, branches and 2 pi shifts nearest to q_start if given)."""
        best: np.ndarray | None = None
        if q_start is None:
            best = delta_sigma_analytic(q, self.mode, self.params)
        else:
            for mode in (self.mode, -self.mode):
                qf = _candidates(q, self.params, mode, q_start)
                if qf is not None and (best is None or np.linalg.norm(qf - q_start)
                                       < np.linalg.norm(best - q_start)):
                    best = qf
        if best is None:
            raise SigmaError(f"Delta: no assembly at q = {np.degrees(q).round(4).tolist()} deg "
                             "(the forearm spheres about the elbows do not meet)", q=q)
        res = float(np.linalg.norm(np.concatenate([robot.phi(best), best[:3] - q])))
        return SigmaResult(best, res, 0, res <= tol)


def delta_params_from_robot(robot: ClosedChainModel) -> DeltaParams:
    """DeltaParams read from a closed-chain robot.

    Raises:
        ValueError: the robot is not three RRR chains in DH rows with the first
            joints actuated (in chain order), intersecting universal-joint axes
            (a = d = 0 and alpha != 0 for the third row), and two spatial
            closures joining all three chains at one tip point per chain.
    """
    d = robot.desc
    if len(d.chains) != 3 or [c.joint_types for c in d.chains] != ["RRR"] * 3:
        raise ValueError("the delta closed form needs three RRR chains")
    if d.full_index[:3] != ((0, 0), (1, 0), (2, 0)):
        raise ValueError("the delta closed form needs the first joint of each chain "
                         "actuated, in chain order")
    if len(d.closures) != 2 or any(cl.planar for cl in d.closures):
        raise ValueError("the delta closed form needs two spatial closures")
    pairs = {frozenset((cl.chain_a, cl.chain_b)) for cl in d.closures}
    if len(pairs) != 2:
        raise ValueError("the delta closures must join all three chains")
    tips: dict[int, np.ndarray] = {}
    for cl in d.closures:
        for c, pt in ((cl.chain_a, cl.point_a), (cl.chain_b, cl.point_b)):
            if c in tips and not np.allclose(tips[c], pt, rtol=0.0, atol=1e-12):
                raise ValueError(f"the delta closures must use one tip point per chain; "
                                 f"chain {d.chain_names[c]!r} has {tips[c].tolist()} and "
                                 f"{np.asarray(pt).tolist()}")
            tips[c] = np.asarray(pt, dtype=float)
    chains = []
    for c, chain in enumerate(d.chains):
        name = d.chain_names[c]
        if not all(getattr(link, "is_mdh", True) for link in chain.links):
            raise ValueError(f"the delta closed form needs DH rows (chain {name!r})")
        links = chain.links
        if abs(links[2].a) > 1e-12 or abs(links[2].d) > 1e-12:
            raise ValueError(f"the delta closed form needs a = d = 0 for the third joint "
                             f"(intersecting universal-joint axes), chain {name!r}")
        if abs(math.sin(links[2].alpha)) < 1e-9:
            raise ValueError(f"the universal joint of chain {name!r} has parallel axes "
                             "(alpha = 0 in the third row)")
        if math.hypot(tips[c][0], tips[c][1]) <= 1e-12:
            raise ValueError(f"the tip point of chain {name!r} lies on the forearm joint axis")
        chains.append(DeltaChain(
            base_position=np.asarray(chain.base_position, dtype=float),
            base_rotation=np.asarray(chain.base_rotation, dtype=float),
            alpha=np.array([link.alpha for link in links], dtype=float),
            a=np.array([link.a for link in links], dtype=float),
            d=np.array([link.d for link in links], dtype=float),
            theta=np.array([link.theta for link in links], dtype=float),
            tip=tips[c]))
    return DeltaParams(chains=(chains[0], chains[1], chains[2]))
