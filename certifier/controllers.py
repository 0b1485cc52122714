"""The controller family: one interface, gains validated, certified conditions checked.

Every controller derives from :class:`Controller` and implements
:meth:`Controller.law`, which maps the CasADi signals of one sample
(:class:`robocert.dynamics.signals.Signals`) to the input u and the rate of the
controller's own state z (parameter estimates of the adaptive laws). The
model terms D, C, g are those of ``robot.sym``; for a closed chain they are
evaluated at the q' the simulator hands over (the real-time sigma), and the
desired-motion terms at sigma(q_d) computed off line.

Members (seed 000 = Gunawardana thesis, seed 001 = Rueda Meza thesis):

* :class:`PDGravity` - PD plus simple gravity compensation, eq. 1.10 of seed
  000; Theorem 4.1 (eq. 1.5) needs k_pi > beta.
* :class:`ComputedFeedforward` - the open-loop computed feedforward of section
  4.4 of seed 001; no stability condition exists (multiple equilibria).
* :class:`PDComputedFeedforward` - eq. 4.7 of seed 001. The seed proves
  stability only for "K_p large enough" with no bound, so no certified
  condition is checked; for a constant q_d, lambda_min(K_p) > beta makes the
  equilibrium of eq. 4.12 unique, which is reported as information.
* :class:`InverseDynamics` - computed torque (section 5.8 of seed 000); with an
  exact model the error obeys e'' + K_d e' + K_p e = 0, stable for positive
  definite gains; a simulated loop with terms the law does not model (friction,
  a torque limit, encoder quantisation, filtered velocity: :class:`Unmodelled`)
  is not certified by it (no robustness bound is claimed). For closed chains
  Theorem 5.2 (eqs. 5.23-5.24) also needs ||qdot|| <= r / T_i (T_i <= Ti_max)
  and m >= m of the domain certificate (with a speed map, Theorem 5.2K: R(K) /
  T_i and m(K) along the reference); the simulated loop restarts every
  initiation from the previous iterate, so the certificate's ``restart`` values
  r*, m* are used when it has them (:func:`robocert.certifier.domain.restart_radii`).
* :class:`TomeiAdaptivePD` - Tomei's adaptive PD (section 1.1 of seed 000) with
  the regressor E(q) of g; eqs. 1.5-1.6 via :mod:`robocert.certifier.gains`.
* :class:`PDAdaptiveFeedforward` - PD plus adaptive feedforward for the DC
  motor of eq. 5.1 of seed 001, eqs. 5.3-5.5 with condition 5.6 on lambda.

:meth:`Controller.guarantee` evaluates the controller's condition and returns
a :class:`Guarantee`; :func:`enforce` raises
:class:`robocert.errors.ControllerGainError` when it fails, unless the caller
overrides (and then the run is marked as outside the guarantee).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.domain import certificate_proven, realtime_constants
from robocert.certifier.exact_compare import product_at_most, quotient_down
from robocert.certifier.gains import (
    PD_CONDITION,
    check_pd_gravity,
    check_tomei,
    gain_matrix,
)
from robocert.certifier.guarantee import (
    NOT_EXACT_MODEL,
    Guarantee,
    Unmodelled,
    enforce,
    map_condition,
    without_exact_model,
)
from robocert.certifier.realtime_radii import certified_rate
from robocert.certifier.verification_map import MapSpeedAlong
from robocert.dynamics.signals import Signals
from robocert.errors import ControllerGainError, ModelError

__all__ = [
    "Guarantee",
    "Unmodelled",
    "NOT_EXACT_MODEL",
    "enforce",
    "Controller",
    "PDGravity",
    "ComputedFeedforward",
    "PDComputedFeedforward",
    "InverseDynamics",
    "TomeiAdaptivePD",
    "PDAdaptiveFeedforward",
    "CONTROLLERS",
]


def _positive_definite(k: Any, n: int, name: str) -> np.ndarray:
    mat = gain_matrix(k, n, name)
    lam = float(np.linalg.eigvalsh(mat)[0])
    if not lam > 0.0:
        raise ControllerGainError(f"{name} positive definite", {f"lambda_min({name})": lam})
    return mat


def _positive(val: Any, name: str) -> float:
    val = float(val)
    if not (np.isfinite(val) and val > 0.0):
        raise ControllerGainError(f"{name} > 0", {name: val})
    return val


class Controller(ABC):
    """Base class: a control law u = k(signals, z), dz/dt = h(signals, z).

    Args:
        robot: the model whose ``sym`` functions the law uses.
    """

    name = "controller"
    n_state = 0

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        self.n = int(robot.n)

    def initial_state(self) -> np.ndarray:
        """z(0) (empty for static laws)."""
        return np.zeros(0)

    @abstractmethod
    def law(self, s: Signals) -> tuple[Any, Any]:
        """(u, dz/dt) for the signals of one sample (CasADi expressions)."""

    def guarantee(self, **bounds: Any) -> Guarantee:
        """Evaluate the certified condition with the given bounds (see each class)."""
        return Guarantee("none", None, note="this law has no certified condition")

    def gains(self) -> dict[str, Any]:
        """The settings of the law, for reports."""
        return {}

    # model terms, usable for serial robots, closed chains and 1-dof plants alike
    def _D(self, qf: Any) -> Any:
        return ca.reshape(self.robot.sym.D(qf), self.n, self.n)

    def _C(self, qf: Any, dqf: Any) -> Any:
        return ca.reshape(self.robot.sym.C(qf, dqf), self.n, self.n)

    def _g(self, qf: Any) -> Any:
        return ca.reshape(self.robot.sym.g(qf), self.n, 1)

    def _feedforward(self, s: Signals) -> Any:
        return (self._D(s.qfd) @ s.ddqd + self._C(s.qfd, s.dqfd) @ s.dqd + self._g(s.qfd))


class PDGravity(Controller):
    """u = K_P (q_d - q) - K_V qd + g(q_d) (eq. 1.10 of seed 000).

    For a closed chain g(q_d) = rho^T g'(sigma(q_d)) with sigma(q_d) computed
    off line, so no real-time sigma is needed (section 4.1.2 of seed 000).

    Args:
        robot: the model.
        Kp, Kv: scalar, n-vector (diagonal) or n x n symmetric; Kv positive definite.
        u_offset: constant added to u (e.g. Coulomb friction compensation at q_d), N m.
    """

    name = "pd_gravity"

    def __init__(self, robot: Any, Kp: Any, Kv: Any, u_offset: Any = 0.0) -> None:
        super().__init__(robot)
        self.Kp = gain_matrix(Kp, self.n, "Kp")
        self.Kv = _positive_definite(Kv, self.n, "Kv")
        self.u_offset = np.broadcast_to(np.asarray(u_offset, float), (self.n,)).copy()

    def law(self, s: Signals) -> tuple[Any, Any]:
        u = (ca.DM(self.Kp) @ (s.qd - s.q) - ca.DM(self.Kv) @ s.dq + self._g(s.qfd)
             + ca.DM(self.u_offset))
        return u, ca.SX.zeros(0, 1)

    def guarantee(self, beta: float | None = None, beta_note: str = "",
                  beta_proven: bool = True, **_: Any) -> Guarantee:
        """k_pi > beta (eq. 1.5, Theorem 4.1), beta = bound of ||dg/dq||.

        Args:
            beta: the bound of ||dg/dq||_2 (N m / rad).
            beta_note: where beta comes from (for the report).
            beta_proven: False when beta is only an attained value (a lower estimate of
                the maximum). Then the condition is not certified (``holds`` None) when
                lambda_min(K_P) exceeds it, and fails (``holds`` False) when it does not,
                since every proven bound is at least as large as an attained value.
        """
        if beta is None:
            return Guarantee(PD_CONDITION, None, {}, "no beta available (certify first)")
        try:
            check_pd_gravity(self.Kp, float(beta), self.n)
        except ControllerGainError as exc:
            note = beta_note if beta_proven else (
                f"{beta_note}; beta is a lower estimate, so every proven bound is at least as "
                "large and fails the condition too")
            return Guarantee(exc.condition, False, exc.values, note, beta_proven)
        lam = float(np.linalg.eigvalsh(self.Kp)[0])
        values = {"lambda_min(Kp)": lam, "beta": float(beta)}
        if not beta_proven:
            return Guarantee(PD_CONDITION, None, values,
                             f"not certified: beta is not a proven bound ({beta_note}); "
                             "the comparison is for information only", False)
        return Guarantee(PD_CONDITION, True, values, beta_note)

    def gains(self) -> dict[str, Any]:
        return {"Kp": self.Kp, "Kv": self.Kv, "u_offset": self.u_offset}


class ComputedFeedforward(Controller):
    """u = D(q_d) qdd_d + C(q_d, qd_d) qd_d + g(q_d), open loop (section 4.4 of seed 001).

    With q_d = const the closed loop of a pendulum is eq. 4.5 of seed 001, whose
    equilibria are q~ = 2 k pi (stable, not asymptotically) and, for q_d = 0, the
    odd multiples of pi as well: no position objective is guaranteed.
    """

    name = "feedforward"

    def law(self, s: Signals) -> tuple[Any, Any]:
        return self._feedforward(s), ca.SX.zeros(0, 1)

    def guarantee(self, **_: Any) -> Guarantee:
        return Guarantee("none (open loop)", None, {},
                         "computed feedforward has no stability guarantee: the error "
                         "equation has multiple equilibria (section 4.4 of seed 001)")


class PDComputedFeedforward(Controller):
    """u = D(q_d) qdd_d + C(q_d, qd_d) qd_d + g(q_d) + K_p q~ + K_v q~' (eq. 4.7 of seed 001).

    Args:
        robot: the model.
        Kp, Kv: gains, positive definite (seed 001 requires K_p, K_v > 0).
    """

    name = "pd_feedforward"

    def __init__(self, robot: Any, Kp: Any, Kv: Any) -> None:
        super().__init__(robot)
        self.Kp = _positive_definite(Kp, self.n, "Kp")
        self.Kv = _positive_definite(Kv, self.n, "Kv")

    def law(self, s: Signals) -> tuple[Any, Any]:
        u = (self._feedforward(s) + ca.DM(self.Kp) @ (s.qd - s.q)
             + ca.DM(self.Kv) @ (s.dqd - s.dq))
        return u, ca.SX.zeros(0, 1)

    def guarantee(self, beta: float | None = None, **_: Any) -> Guarantee:
        """No certified condition; reports whether lambda_min(Kp) > beta (unique set-point
        equilibrium of eq. 4.12: K_p s = g(q_d - s) - g(q_d) has only s = 0)."""
        values: dict[str, Any] = {"lambda_min(Kp)": float(np.linalg.eigvalsh(self.Kp)[0])}
        note = ("seed 001 (section 4.5) proves stability for 'K_p large enough' without a "
                "bound; nothing is certified")
        if beta is not None:
            values["beta"] = float(beta)
            unique = values["lambda_min(Kp)"] > beta
            note += (f"; lambda_min(Kp) {'>' if unique else '<='} beta, so a constant q_d "
                     f"{'has a unique equilibrium' if unique else 'may have several equilibria'}"
                     " (eq. 4.12)")
        return Guarantee("none (K_p 'large enough', seed 001 eq. 4.10)", None, values, note)

    def gains(self) -> dict[str, Any]:
        return {"Kp": self.Kp, "Kv": self.Kv}


class InverseDynamics(Controller):
    """u = D(q) v + C(q, qd) qd + g(q), v = qdd_d + K_d (qd_d - qd) + K_p (q_d - q).

    The inverse dynamics (computed torque) law of section 5.8 of seed 000; D, C,
    g are evaluated at the controller's q' (the real-time sigma for closed chains).

    Args:
        robot: the model.
        Kp, Kd: positive definite gains (1/s^2, 1/s).
    """

    name = "inverse_dynamics"

    def __init__(self, robot: Any, Kp: Any, Kd: Any) -> None:
        super().__init__(robot)
        self.Kp = _positive_definite(Kp, self.n, "Kp")
        self.Kd = _positive_definite(Kd, self.n, "Kd")

    def law(self, s: Signals) -> tuple[Any, Any]:
        v = s.ddqd + ca.DM(self.Kd) @ (s.dqd - s.dq) + ca.DM(self.Kp) @ (s.qd - s.q)
        u = self._D(s.qf) @ v + self._C(s.qf, s.dqf) @ s.dq + self._g(s.qf)
        return u, ca.SX.zeros(0, 1)

    def guarantee(self, T_i: float | None = None, m: int | None = None,
                  domain: dict[str, Any] | None = None, qdot_peak: float | None = None,
                  qdot_source: str = "the reference's peak speed",
                  speed_along: MapSpeedAlong | None = None,
                  unmodelled: Unmodelled | None = None, **_: Any) -> Guarantee:
        """The exact-model condition, and for closed chains Theorem 5.2: ||qdot|| <= r / T_i
        (eq. 5.23) and m >= m_cert (eq. 5.24), with r and m of a proven domain certificate.

        Args:
            T_i: initiation period of the real-time sigma (s); m: its iterations.
            domain: the domain certificate (dict of :mod:`robocert.certifier.domain`): ``Ti_max``,
                ``m``, ``r`` and whether c1 and c2 are proven (top-level ``proven``, else
                ``c1.proven`` and ``c2.proven``; missing flags count as not proven).
            qdot_peak: max ||qdot_d|| of the reference (rad/s); eq. 5.23 is checked on it,
                otherwise on the certificate's assumed ||qdot||max, i.e. T_i <= Ti_max.
            qdot_source: which speed ``qdot_peak`` is (named in the condition text).
            speed_along: the reference against the certificate's speed map
                (:func:`robocert.certifier.verification_map.map_speed_along`); then eq. 5.23
                is the local bound of Theorem 5.2K, speed <= R(K) / T_i on every piece, and
                eq. 5.24 reads m >= the largest m(K) of the cells holding the reference.
            unmodelled: what the simulated loop has beyond the law's model (friction, a
                torque limit, sensor effects; :class:`Unmodelled`). With any such term the
                error equation e'' + Kd e' + Kp e = 0 does not hold, so nothing is
                certified (``holds`` None, or False when a comparison fails). None: the
                caller states nothing about the plant and the condition assumes it is D,
                C, g.

        The condition is checked before the run; the simulated speed is checked against
        r / T_i (L(q) / T_i with a speed map) again after it
        (:func:`robocert.certifier.verification.verify`). With c1 or c2 not proven,
        ``holds`` is None (r, Ti_max and m are then estimates).
        """
        if not hasattr(self.robot, "n_full"):
            guarantee = Guarantee(
                "exact model (the plant is the law's D, C, g) and Kp, Kd positive definite",
                True, {"lambda_min(Kp)": float(np.linalg.eigvalsh(self.Kp)[0]),
                       "lambda_min(Kd)": float(np.linalg.eigvalsh(self.Kd)[0])},
                "linear error dynamics e'' + Kd e' + Kp e = 0, exponentially stable")
            return without_exact_model(guarantee, unmodelled, "Kp, Kd positive definite")
        guarantee = self._theorem_5_2(T_i, m, domain, qdot_peak, qdot_source, speed_along)
        compared = "The comparison of Theorem 5.2" + (
            f" ({guarantee.note})" if guarantee.note else "")
        return without_exact_model(guarantee, unmodelled, compared)

    def _theorem_5_2(self, T_i: float | None, m: int | None, domain: dict[str, Any] | None,
                     qdot_peak: float | None, qdot_source: str,
                     along: MapSpeedAlong | None) -> Guarantee:
        """Theorem 5.2 (5.2K with a speed map) for a closed chain (see :meth:`guarantee`)."""
        cond = "m >= m_cert (eq. 5.24) and "
        if domain is None or T_i is None or m is None:
            return Guarantee(cond + "||qdot|| <= r / T_i (eq. 5.23)", None, {},
                             "no domain certificate (run robocert certify)")
        # the real-time iteration starts from the previous iterate: Theorem 5.2 with
        # restarts (robocert.certifier.domain.restart_radii) when the certificate has it
        ti_max, m_cert, r, restarts = realtime_constants(domain)
        values: dict[str, Any] = {"T_i": float(T_i), "m": int(m)}
        if along is not None:
            holds = map_condition(along, float(T_i), int(m), values)
            radii = "r*(K), m*(K)" if restarts else "r(K), m(K)"
            cond = (f"with the certificate's speed map ({radii}; Theorem 5.2K): m >= the "
                    "largest m(K) of the cells holding the reference (eq. 5.24) and "
                    "||qdot_d|| <= R(K) / T_i on every piece of the reference, R(K) the "
                    f"radius of the map that bounds it (eq. 5.23), ||qdot_d|| from "
                    f"{along.source}; tightest piece: {along.where}")
            values.update(r=r, r_over_T_i=quotient_down(r, float(T_i)),
                          restarts_covered=restarts)
        else:
            values.update(m_cert=m_cert, r=r, r_over_T_i=quotient_down(r, float(T_i)),
                          restarts_covered=restarts)
            holds = m >= m_cert
            if qdot_peak is not None:
                values["qdot_peak"] = float(qdot_peak)
                holds = holds and product_at_most(qdot_peak, T_i, r)
                cond += (f"max ||qdot_d|| <= r / T_i, ||qdot_d|| from {qdot_source} "
                         "(Theorem 5.2, eq. 5.23)")
            else:
                values["Ti_max"] = ti_max
                holds = holds and _period_within(domain, float(T_i), ti_max, r, restarts)
                cond += ("T_i <= Ti_max = r / ||qdot||max, ||qdot||max assumed by the "
                         "certificate (Theorem 5.2, eq. 5.23)")
        if restarts and along is None:
            cond = "with restarts from the previous iterate (r*, m* of the certificate): " + cond
        if not certificate_proven(domain):
            return Guarantee(cond, None, values,
                             "not certified: c1 and/or c2 of the domain certificate are not "
                             "proven, so r, Ti_max and m are estimates; the comparison is for "
                             "information only", False)
        if not restarts:
            reason = (domain.get("restart") or {}).get("reason", "the certificate has no "
                                                                 "restart block")
            return Guarantee(cond, None, values,
                             "not certified: the loop starts every initiation from its previous "
                             "iterate, which Theorem 5.2 as printed (exact starts) does not "
                             f"cover ({reason}); certify again", False)
        return Guarantee(cond, bool(holds), values,
                         "the iteration (5.3) then reaches the tolerance e of the certificate")

    def gains(self) -> dict[str, Any]:
        return {"Kp": self.Kp, "Kd": self.Kd}


def _period_within(domain: dict[str, Any], T_i: float, ti_max: float, r: float,
                   restarts: bool) -> bool:
    """Eq. 5.23 with the certificate's assumed ||qdot||max, decided exactly: T_i
    ||qdot||max <= r when the certificate was given ||qdot||max (decided from r itself,
    so it holds for any stated Ti_max; the certificate's is the largest float at most
    r / ||qdot||max, :func:`~robocert.certifier.realtime_radii.period_and_speed`, and the
    two tests agree), else T_i <= Ti_max, the T_i it was given (its assumed speed
    ||qdot||max is the largest float at most r / Ti_max)."""
    if domain.get("given") == "qdot_max":
        qdot_max = certified_rate(domain, "qdot_max", "certificate.json", restarts)
        return bool(product_at_most(T_i, qdot_max, r))
    return T_i <= ti_max


class TomeiAdaptivePD(Controller):
    """Tomei's adaptive PD (section 1.1 of seed 000) for serial robots.

    u = -K_P (q - q_d) - K_D qd + E(q) p,
    dp/dt = -omega E(q)^T [delta qd + 2 (q - q_d) / (1 + |q - q_d|^2)],

    with E(q) = Y(q, 0, 0) the gravity columns of the regressor (property 1.4),
    so that E(q) theta = g(q) for the true parameters theta.

    Args:
        robot: a SerialRobot.
        Kp, Kd: gains; delta, omega: adaptation weights (> 0).
        p0: initial parameter estimate (default: the true parameters times
            ``p0_scale``).
        p0_scale: factor applied to the true parameters when ``p0`` is None.
    """

    name = "tomei"

    def __init__(self, robot: Any, Kp: Any, Kd: Any, delta: float, omega: float,
                 p0: Any = None, p0_scale: float = 1.0) -> None:
        super().__init__(robot)
        if not hasattr(robot, "regressor_function"):
            raise ModelError(f"Tomei's adaptive PD needs a serial robot with a regressor, "
                             f"got {type(robot).__name__}")
        self.Kp = _positive_definite(Kp, self.n, "Kp")
        self.Kd = _positive_definite(Kd, self.n, "Kd")
        self.delta = _positive(delta, "delta")
        self.omega = _positive(omega, "omega")
        theta = np.asarray(robot.parameters, dtype=float)
        self.p0 = theta * float(p0_scale) if p0 is None else np.asarray(p0, float).ravel()
        if self.p0.shape != theta.shape:
            raise ControllerGainError(f"p0 has {theta.size} entries", {"p0_size": self.p0.size})
        self.n_state = theta.size

    def initial_state(self) -> np.ndarray:
        return self.p0.copy()

    def law(self, s: Signals) -> tuple[Any, Any]:
        zero = ca.SX.zeros(self.n, 1)
        E = self.robot.regressor_function(s.q, zero, zero)
        e = s.q - s.qd
        u = -ca.DM(self.Kp) @ e - ca.DM(self.Kd) @ s.dq + E @ s.z
        dp = -self.omega * E.T @ (self.delta * s.dq + 2.0 * e / (1.0 + ca.dot(e, e)))
        return u, dp

    def guarantee(self, sigma1: float | None = None, sigma2: float | None = None,
                  gamma: float | None = None, beta: float | None = None,
                  **_: Any) -> Guarantee:
        """eq. 1.5 and eq. 1.6 with the certified uniform bounds."""
        from robocert.certifier.gains import TOMEI_CONDITION

        if None in (sigma1, sigma2, gamma, beta):
            return Guarantee(TOMEI_CONDITION, None, {},
                             "needs sigma1, sigma2, gamma, beta (certify first)")
        try:
            dmin = check_tomei(self.delta, float(sigma1), float(sigma2), float(gamma),
                               float(beta), self.Kp, self.Kd, self.n)
        except ControllerGainError as exc:
            return Guarantee(exc.condition, False, exc.values)
        return Guarantee(TOMEI_CONDITION, True,
                         {"delta": self.delta, "delta_min": dmin, "beta": float(beta),
                          "lambda_min(Kp)": float(np.linalg.eigvalsh(self.Kp)[0])})

    def gains(self) -> dict[str, Any]:
        return {"Kp": self.Kp, "Kd": self.Kd, "delta": self.delta, "omega": self.omega}


class PDAdaptiveFeedforward(Controller):
    """PD plus adaptive feedforward for the DC motor tau qdd + qd = K v (seed 001).

    v = K_p q~ + K_v q~' + theta_1 qd_d + theta_2 qdd_d                 (eq. 5.3)
    dtheta_1/dt = gamma qd_d (q~' + lambda q~)                           (eq. 5.4)
    dtheta_2/dt = gamma qdd_d (q~' + lambda q~)                          (eq. 5.5)

    with q~ = q_d - q. The ideal parameters are theta* = (1/K, tau/K)
    (eq. 5.9). The seed prints the velocity term of eq. 5.3 without the
    tilde; the closed loop eq. 5.10 and the remark that for constant q_d it
    reduces to K_p q~ - K_v qd fix it as K_v q~'. The Lyapunov function
    eq. 5.11 needs the weight K / gamma on |theta~|^2 for the cross terms to
    cancel (the seed's "K / tau" there is read as K / gamma).

    Args:
        plant: a 1-dof plant (e.g. :class:`robocert.dynamics.plants.DCMotor`).
        Kp, Kv, gamma, lam: positive design constants.
        theta0: initial estimate (theta_1, theta_2).
        K_min, tau_max: the designer's bounds on K and tau for eq. 5.6
            (default: the plant's own values, i.e. eq. 5.7).
    """

    name = "pd_adaptive_ff"
    n_state = 2

    def __init__(self, plant: Any, Kp: float, Kv: float, gamma: float, lam: float,
                 theta0: Any, K_min: float | None = None,
                 tau_max: float | None = None) -> None:
        super().__init__(plant)
        if self.n != 1:
            raise ModelError(f"PD plus adaptive feedforward is for 1-dof plants, got n = "
                             f"{self.n}")
        self.Kp = _positive(Kp, "Kp")
        self.Kv = _positive(Kv, "Kv")
        self.gamma = _positive(gamma, "gamma")
        self.lam = float(lam)
        self.theta0 = np.asarray(theta0, dtype=float).ravel()
        if self.theta0.shape != (2,):
            raise ControllerGainError("theta0 has 2 entries", {"theta0": self.theta0.tolist()})
        k_min = K_min if K_min is not None else getattr(plant, "K", None)
        t_max = tau_max if tau_max is not None else getattr(plant, "tau", None)
        if k_min is None or t_max is None:
            raise ControllerGainError("K_min and tau_max given for eq. 5.6",
                                      {"K_min": K_min, "tau_max": tau_max})
        self.K_min = _positive(k_min, "K_min")
        self.tau_max = _positive(t_max, "tau_max")

    def initial_state(self) -> np.ndarray:
        return self.theta0.copy()

    def law(self, s: Signals) -> tuple[Any, Any]:
        e, de = s.qd - s.q, s.dqd - s.dq
        u = self.Kp * e + self.Kv * de + s.z[0] * s.dqd + s.z[1] * s.ddqd
        sliding = de + self.lam * e
        return u, self.gamma * ca.vertcat(s.dqd * sliding, s.ddqd * sliding)

    @property
    def lambda_max(self) -> float:
        """(1 + K_min K_v) / tau_max, the upper end of eq. 5.6."""
        return (1.0 + self.K_min * self.Kv) / self.tau_max

    def guarantee(self, **_: Any) -> Guarantee:
        """0 < lambda < (1 + K_min K_v) / tau_max (eq. 5.6)."""
        cond = "0 < lambda < (1 + K_min Kv) / tau_max (eq. 5.6)"
        values = {"lambda": self.lam, "lambda_max": self.lambda_max, "K_min": self.K_min,
                  "tau_max": self.tau_max, "Kv": self.Kv}
        return Guarantee(cond, bool(0.0 < self.lam < self.lambda_max), values,
                         "q~ -> 0 with all signals bounded (eqs. 5.11-5.14)")

    def gains(self) -> dict[str, Any]:
        return {"Kp": self.Kp, "Kv": self.Kv, "gamma": self.gamma, "lambda": self.lam,
                "theta0": self.theta0, "K_min": self.K_min, "tau_max": self.tau_max}


#: Controller names used in task files.
CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (PDGravity, ComputedFeedforward, PDComputedFeedforward,
                        InverseDynamics, TomeiAdaptivePD, PDAdaptiveFeedforward)
}
