"""Closed-loop simulation of robots under a digital (or analog) controller.

The plant is integrated with a CasADi integrator (``"cvodes"``, adaptive BDF,
by default; ``"rk"`` is CasADi's fixed-step Runge-Kutta with ``substeps``
steps per sampling period). The controller runs at the sampling frequency
f_s = 1 / T_s: at t_k = k T_s it reads the (optionally quantised) encoder
positions, forms a velocity (exact, or backward differences through a
first-order low-pass filter), computes the input u_k, which is then held
constant on [t_k, t_k+1) (zero-order hold). Controller states (adaptive
parameter estimates) are updated by forward Euler at T_s, as a digital
implementation would. With ``f_s=None`` the controller is analog: it is part
of the ODE and integrated with the plant.

Plants:

* serial robots (:class:`dynamics.serial.SerialRobot`): state (q, qd),
  D qdd + C qd + g = u - F_v qd - F_c sgn(qd) (eq. 1.1 of the Gunawardana
  thesis plus friction; rotor inertias are already in D);
* closed-chain robots (:class:`dynamics.closed.ClosedChainRobot`): the reduced
  model (eqs. 4.10-4.14) integrated in the state (q', qd) with
  dq'/dt = rho(q') qd (eq. 1.9) plus a constraint stabilisation
  -kappa [0; phi_p^{-1} phi(q')] that is zero on the manifold phi = 0; friction
  of every free-system joint enters as rho^T f'(rho qd);
* 1-dof plants with the same interface (:class:`dynamics.plants.DCMotor`).

Coulomb friction F_c sgn(qd) is smoothed as F_c tanh(qd / v_s) with the
velocity scale ``coulomb_smoothing`` v_s (rad/s), so that the integrator sees
a smooth right-hand side.

For closed chains the controller gets q' the way the real-time hardware of
section 5.8 of the Gunawardana thesis does: every initiation period T_i (a
multiple of T_s) the last solution becomes the start point q'_* of the
fixed-matrix iteration eq. 5.3, and m steps of it are run on the measured q
(:mod:`dynamics.realtime`; see :class:`SigmaSchedule` for what happens
between initiations). The passive part of the start point and of the result
is compared with the exact sigma(q_measured) (Newton from the plant's own q'):
the errors before and after the m steps of Figs. 5.5-5.7 c-f.
"""

from __future__ import annotations

import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import casadi as ca
import numpy as np

from robocert.errors import SimulationError

__all__ = [
    "Signals",
    "ControlLaw",
    "Measurement",
    "SigmaSchedule",
    "Reference",
    "SetPoint",
    "SetPointSchedule",
    "Sinusoid",
    "SampledReference",
    "PlantModel",
    "plant_model",
    "SimulationResult",
    "simulate",
]


# ----------------------------------------------------------------------------- signals
@dataclass
class Signals:
    """What a controller sees at one sample (CasADi SX expressions).

    Attributes:
        t: time (s).
        q, dq: measured actuated positions and velocities (rad, rad/s).
        qf, dqf: the free-system coordinates the controller uses for model
            terms: q' from the real-time sigma for closed chains (dq' = rho dq),
            q and dq themselves for serial robots and 1-dof plants.
        z: the controller's own state (e.g. parameter estimates).
        qd, dqd, ddqd: desired positions, velocities, accelerations.
        qfd, dqfd: sigma(q_d) computed off line and rho(q'_d) dq_d (closed
            chains), q_d and dq_d otherwise.
    """

    t: Any
    q: Any
    dq: Any
    qf: Any
    dqf: Any
    z: Any
    qd: Any
    dqd: Any
    ddqd: Any
    qfd: Any
    dqfd: Any


class ControlLaw(Protocol):
    """What :func:`simulate` needs from a controller (see :mod:`certifier.controllers`)."""

    name: str
    n_state: int

    def initial_state(self) -> np.ndarray:
        """z(0), shape (n_state,)."""
        ...

    def law(self, s: Signals) -> tuple[Any, Any]:
        """(u, dz/dt) as CasADi expressions of the signals."""
        ...


@dataclass(frozen=True)
class Measurement:
    """Sensor model of the digital controller.

    Attributes:
        encoder_cpr: encoder counts per revolution after decoding (e.g. 40000
            for 10000 pulses/rev with quadrature), None for exact positions.
            Positions are rounded to multiples of 2 pi / encoder_cpr.
        velocity: ``"exact"`` (the plant's velocity) or ``"filtered"``
            (backward difference of the measured positions through a
            first-order low-pass filter).
        cutoff: corner frequency of that filter (Hz).
    """

    encoder_cpr: int | None = None
    velocity: str = "exact"
    cutoff: float = 200.0

    def __post_init__(self) -> None:
        if self.velocity not in ("exact", "filtered"):
            raise SimulationError(f"velocity must be 'exact' or 'filtered', got "
                                  f"{self.velocity!r}")
        if self.encoder_cpr is not None and self.encoder_cpr < 1:
            raise SimulationError(f"encoder_cpr must be >= 1, got {self.encoder_cpr}")
        if not self.cutoff > 0.0:
            raise SimulationError(f"cutoff must be > 0 Hz, got {self.cutoff}")


@dataclass(frozen=True)
class SigmaSchedule:
    """Real-time sigma(q) by eq. 5.3 with ``m`` iterations, initiated every ``T_i`` seconds.

    An initiation takes the last solution as the new start point q'_* and
    evaluates psi_q'(q'_*)^{-1} there. With ``mode = "every_sample"`` (the
    reading of Theorem 5.2, whose proof keeps q inside B_r(q_*) for a whole
    initiation period) every sample runs m iterations from q'_* with that
    matrix on the current measured q; with ``mode = "hold"`` the m iterations
    run only at the initiation instants and their result is held until the
    next one. The two coincide when T_i = T_s.
    """

    T_i: float
    m: int = 8
    mode: str = "every_sample"

    def __post_init__(self) -> None:
        if self.mode not in ("every_sample", "hold"):
            raise SimulationError(f"sigma mode must be 'every_sample' or 'hold', got "
                                  f"{self.mode!r}")


# -------------------------------------------------------------------------- references
class Reference(ABC):
    """A desired motion q_d(t) with its first two derivatives (rad, rad/s, rad/s^2)."""

    n: int

    @abstractmethod
    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, dq_d, ddq_d at the times t (N,), each of shape (N, n)."""

    def symbolic(self, t: Any) -> tuple[Any, Any, Any] | None:
        """The same as CasADi expressions of t, or None when only samples exist."""
        return None

    def q_full_at(self, robot: Any, t: np.ndarray) -> np.ndarray:
        """sigma(q_d(t)) of a closed-chain robot, computed off line (N, n')."""
        qd, _, _ = self.at(t)
        return _sigma_along(robot, qd)


class SetPoint(Reference):
    """Constant q_d (a regulation task)."""

    def __init__(self, q_d: Any) -> None:
        self.q_d = np.atleast_1d(np.asarray(q_d, dtype=float))
        self.n = self.q_d.size

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)
        qd = np.tile(self.q_d, (t.size, 1))
        return qd, np.zeros_like(qd), np.zeros_like(qd)

    def symbolic(self, t: Any) -> tuple[Any, Any, Any]:
        z = ca.SX.zeros(self.n, 1)
        return ca.SX(self.q_d), z, z


class SetPointSchedule(Reference):
    """Set points visited in turn, each held ``hold`` seconds, repeated (pick and place).

    q_d(t) = points[floor(t / hold) mod P]; the routine of section 4.3.3 of the
    Gunawardana thesis with a fixed dwell instead of "steady state plus 2.5 s".
    """

    def __init__(self, points: Any, hold: float) -> None:
        self.points = np.atleast_2d(np.asarray(points, dtype=float))
        if not hold > 0.0:
            raise SimulationError(f"hold must be > 0 s, got {hold}")
        self.hold = float(hold)
        self.n = self.points.shape[1]

    def index(self, t: np.ndarray) -> np.ndarray:
        """Which point is active at each time."""
        return (np.floor(np.atleast_1d(t) / self.hold).astype(int)) % len(self.points)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        qd = self.points[self.index(t)]
        return qd, np.zeros_like(qd), np.zeros_like(qd)

    def symbolic(self, t: Any) -> tuple[Any, Any, Any]:
        p = len(self.points)
        k = ca.floor(t / self.hold)
        i = k - p * ca.floor(k / p)
        qd = ca.SX.zeros(self.n, 1)
        for j in range(p):
            qd += ca.if_else(i == j, 1.0, 0.0) * ca.SX(self.points[j])
        z = ca.SX.zeros(self.n, 1)
        return qd, z, z


class Sinusoid(Reference):
    """q_d(t) = offset + amplitude sin(omega t + phase), per joint."""

    def __init__(self, amplitude: Any, omega: Any = 1.0, phase: Any = 0.0,
                 offset: Any = 0.0, n: int | None = None) -> None:
        arrs = [np.atleast_1d(np.asarray(a, dtype=float)) for a in (amplitude, omega, phase,
                                                                    offset)]
        self.n = n or max(a.size for a in arrs)
        self.amplitude, self.omega, self.phase, self.offset = (
            np.broadcast_to(a, (self.n,)).copy() for a in arrs)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)[:, None]
        arg = self.omega * t + self.phase
        return (self.offset + self.amplitude * np.sin(arg),
                self.amplitude * self.omega * np.cos(arg),
                -self.amplitude * self.omega ** 2 * np.sin(arg))

    def symbolic(self, t: Any) -> tuple[Any, Any, Any]:
        arg = ca.SX(self.omega) * t + ca.SX(self.phase)
        a, w = ca.SX(self.amplitude), ca.SX(self.omega)
        return (ca.SX(self.offset) + a * ca.sin(arg), a * w * ca.cos(arg),
                -a * w ** 2 * ca.sin(arg))


class SampledReference(Reference):
    """A tabulated trajectory (e.g. ``trajectory.npz`` of the planner), linearly interpolated.

    Before the first sample the first position is held, after the last one the
    last position, both at rest.
    """

    def __init__(self, t: Any, q: Any, dq: Any, ddq: Any, q_full: Any | None = None) -> None:
        self.t = np.asarray(t, dtype=float).ravel()
        self.q, self.dq, self.ddq = (np.asarray(a, dtype=float).reshape(self.t.size, -1)
                                     for a in (q, dq, ddq))
        self.q_full = None if q_full is None else np.asarray(q_full, float).reshape(
            self.t.size, -1)
        if self.t.size < 2 or np.any(np.diff(self.t) <= 0.0):
            raise SimulationError("a sampled reference needs >= 2 strictly increasing times")
        self.n = self.q.shape[1]

    @classmethod
    def from_npz(cls, path: str | Path) -> SampledReference:
        """Read ``t, q, dq, ddq`` (and ``q_full`` when present) from an .npz file."""
        with np.load(path) as data:
            missing = [k for k in ("t", "q", "dq", "ddq") if k not in data]
            if missing:
                raise SimulationError(f"{path}: missing arrays {missing}")
            return cls(data["t"], data["q"], data["dq"], data["ddq"],
                       data["q_full"] if "q_full" in data else None)

    @classmethod
    def from_trajectory(cls, traj: Any) -> SampledReference:
        """From a :class:`planner.trajectory.Trajectory` (t, q, dq, ddq, q_full)."""
        return cls(traj.t, traj.q, traj.dq, traj.ddq, traj.q_full)

    def _interp(self, arr: np.ndarray, t: np.ndarray, hold_rest: bool) -> np.ndarray:
        out = np.column_stack([np.interp(t, self.t, arr[:, j]) for j in range(arr.shape[1])])
        if hold_rest:
            out[(t < self.t[0]) | (t > self.t[-1])] = 0.0
        return out

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return (self._interp(self.q, t, False), self._interp(self.dq, t, True),
                self._interp(self.ddq, t, True))

    def q_full_at(self, robot: Any, t: np.ndarray) -> np.ndarray:
        if self.q_full is None:
            return super().q_full_at(robot, t)
        # Interpolated q' is only close to the manifold: Newton puts it on it.
        from dynamics.sigma import newton_batch

        qd, _, _ = self.at(t)
        approx = self._interp(self.q_full, np.atleast_1d(t), False)
        sol = newton_batch(robot, qd, approx)
        if not np.all(sol.converged):
            raise SimulationError("the trajectory's q_full is not near sigma(q) at "
                                  f"{int(np.sum(~sol.converged))} sample times")
        return sol.q_full


def _sigma_along(robot: Any, qd: np.ndarray) -> np.ndarray:
    """sigma at each row of qd, continuing from the previous solution (assembly mode kept)."""
    from dynamics.sigma import newton

    uniq, inverse = np.unique(qd, axis=0, return_inverse=True)
    order = [int(i) for i in dict.fromkeys(np.ravel(inverse))]  # first-use order
    sols: dict[int, np.ndarray] = {}
    prev = None
    for i in order:
        prev = robot.sigma(uniq[i]).q_full if prev is None else newton(robot, uniq[i],
                                                                       prev).q_full
        sols[i] = prev
    return np.stack([sols[int(i)] for i in np.ravel(inverse)])


# ------------------------------------------------------------------------------- plant
@dataclass
class PlantModel:
    """The ODE dx/dt = f(x, u) of a plant and how to read it.

    Attributes:
        robot: the model it was built from.
        n: actuated degrees of freedom.
        n_full: n' for closed chains, else n.
        closed: True for a closed-chain robot.
        nx: state size (2 n, or n' + n for closed chains).
        ode: Function (x, u) -> dx/dt.
        viscous, coulomb: friction coefficients per free-system joint.
        smoothing: the Coulomb velocity scale v_s (rad/s).
        stabilization: kappa of the constraint stabilisation (1/s).
    """

    robot: Any
    n: int
    n_full: int
    closed: bool
    nx: int
    ode: ca.Function
    viscous: np.ndarray
    coulomb: np.ndarray
    smoothing: float = 1e-2
    stabilization: float = 50.0

    def q(self, x: Any) -> Any:
        """Actuated positions (the first n entries in both layouts)."""
        return x[:self.n]

    def qf(self, x: Any) -> Any:
        return x[:self.n_full]

    def dq(self, x: Any) -> Any:
        return x[self.n_full:self.n_full + self.n]

    def initial_state(self, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """x(0) from actuated q0, dq0 (closed chains: q'(0) = sigma(q0), file's assembly mode)."""
        if not self.closed:
            return np.concatenate([q0, dq0])
        return np.concatenate([self.robot.sigma(q0).q_full, dq0])


def _link_friction(robot: Any) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(robot, "n_full"):
        links = [robot.desc.chains[c].links[j] for c, j in robot.desc.full_index]
    elif hasattr(robot, "desc"):
        links = list(robot.desc.links)
    else:
        return np.zeros(robot.n), np.zeros(robot.n)
    return (np.array([lk.viscous for lk in links]), np.array([lk.coulomb for lk in links]))


def plant_model(robot: Any, viscous: Any = None, coulomb: Any = None,
                coulomb_smoothing: float = 1e-2, stabilization: float = 50.0) -> PlantModel:
    """Build the ODE of ``robot`` under input u.

    Args:
        robot: a SerialRobot, ClosedChainRobot or a 1-dof plant of :mod:`dynamics.plants`.
        viscous, coulomb: friction of the actuated joints (n values) replacing the
            robot file's (N m s/rad, N m); None keeps the file's values.
        coulomb_smoothing: v_s in F_c tanh(qd / v_s) (rad/s).
        stabilization: kappa of the constraint stabilisation of closed chains (1/s).
    """
    n = robot.n
    closed = hasattr(robot, "n_full")
    nf = robot.n_full if closed else n
    fv, fc = _link_friction(robot)
    for arr, given, label in ((fv, viscous, "viscous"), (fc, coulomb, "coulomb")):
        if given is not None:
            vals = np.broadcast_to(np.asarray(given, dtype=float), (n,))
            if np.any(vals < 0.0):
                raise SimulationError(f"{label} friction must be >= 0, got {vals.tolist()}")
            arr[:n] = vals
    if not coulomb_smoothing > 0.0:
        raise SimulationError(f"coulomb_smoothing must be > 0, got {coulomb_smoothing}")
    u = ca.SX.sym("u", n)
    if closed:
        qf = ca.SX.sym("qf", nf)
        dq = ca.SX.sym("dq", n)
        rho = robot.sym.rho(qf)
        dqf = rho @ dq
        fric = rho.T @ (ca.SX(fv) * dqf + ca.SX(fc) * ca.tanh(dqf / coulomb_smoothing))
        ddq = robot.sym.forward_dynamics(qf, dqf, u - fric)
        phi = robot.sym.phi(qf)
        phi_p = ca.jacobian(phi, qf)[:, n:]
        corr = ca.vertcat(ca.SX.zeros(n, 1), ca.solve(phi_p, phi))
        x = ca.vertcat(qf, dq)
        dx = ca.vertcat(dqf - stabilization * corr, ddq)
    else:
        q = ca.SX.sym("q", n)
        dq = ca.SX.sym("dq", n)
        fric = ca.SX(fv) * dq + ca.SX(fc) * ca.tanh(dq / coulomb_smoothing)
        x = ca.vertcat(q, dq)
        dx = ca.vertcat(dq, robot.sym.forward_dynamics(q, dq, u - fric))
    ode = ca.Function("plant_ode", [x, u], [dx], ["x", "u"], ["dx"], {"cse": True})
    return PlantModel(robot, n, nf, closed, x.numel(), ode, fv, fc, coulomb_smoothing,
                      stabilization)


# ------------------------------------------------------------------------------ result
_ARRAYS = ("t", "q", "dq", "q_full", "q_d", "dq_d", "ddq_d", "z", "t_u", "u", "q_meas",
           "dq_meas", "qf_hat", "sigma_initiated", "sigma_error_before",
           "sigma_error_after", "sigma_residual")


@dataclass
class SimulationResult:
    """Time series of one closed-loop run (SI units, radians).

    Attributes:
        t: sample / output times (N+1,), s.
        q, dq: true actuated positions and velocities at t (N+1, n).
        q_full: true free-system coordinates q' at t (N+1, n'); q for serial robots.
        q_d, dq_d, ddq_d: the reference at t (N+1, n).
        z: controller state at t (N+1, n_state).
        t_u: times at which the inputs were computed (N,) digital, (N+1,) analog.
        u: inputs; u[k] is held on [t_u[k], t_u[k] + T_s) (digital).
        q_meas, dq_meas: what the controller measured at t_u.
        qf_hat: q' used by the controller at t_u (closed chains), else empty.
        sigma_initiated: True at the samples where eq. 5.3 was started.
        sigma_error_before, sigma_error_after: passive part of (start point -
            sigma(q_meas)) and (result after m iterations - sigma(q_meas)), at
            every sample (``mode = "every_sample"``) or at the initiations with
            nan elsewhere (``mode = "hold"``), (N, n' - n).
        sigma_residual: ||phi|| of the controller's q' after the iterations (N,).
        diverged: the run was stopped early (non-finite state, failed
            integration, constraint violation or error beyond the limit).
        diverged_at: time of that stop (s) or None.
        message: why it stopped, or "".
        meta: settings of the run (controller, gains, f_s, T_i, ...).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_full: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    z: np.ndarray
    t_u: np.ndarray
    u: np.ndarray
    q_meas: np.ndarray
    dq_meas: np.ndarray
    qf_hat: np.ndarray
    sigma_initiated: np.ndarray
    sigma_error_before: np.ndarray
    sigma_error_after: np.ndarray
    sigma_residual: np.ndarray
    diverged: bool = False
    diverged_at: float | None = None
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        """Tracking error q_d - q at t (N+1, n)."""
        return self.q_d - self.q

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def save(self, path: str | Path) -> Path:
        """Write every array and the metadata (as JSON) to an .npz file."""
        path = Path(path)
        arrays = {k: np.asarray(getattr(self, k)) for k in _ARRAYS}
        info = {"diverged": self.diverged, "diverged_at": self.diverged_at,
                "message": self.message, "meta": self.meta}
        from robocert.io import to_jsonable

        np.savez_compressed(path, **arrays, info=np.array(json.dumps(to_jsonable(info))))
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        with np.load(path) as data:
            arrays = {k: data[k] for k in _ARRAYS}
            info = json.loads(str(data["info"]))
        return cls(**arrays, diverged=info["diverged"], diverged_at=info["diverged_at"],
                   message=info["message"], meta=info["meta"])

    def plot(self, path: str | Path, degrees: bool = True) -> Path:
        """q (dashed) against q_d (solid), the error and the inputs, one column per joint."""
        from robocert.plotting import figure, save

        scale = 180.0 / math.pi if degrees else 1.0
        unit = "deg" if degrees else "rad"
        n = self.q.shape[1]
        fig, axes = figure(3, n, figsize=(4.5 * n, 7.5), squeeze=False, sharex=True)
        for j in range(n):
            ax = axes[0, j]
            ax.plot(self.t, scale * self.q_d[:, j], "k-", lw=1.2, label=f"$q_{j + 1}^d$")
            ax.plot(self.t, scale * self.q[:, j], "r--", lw=1.2, label=f"$q_{j + 1}$")
            ax.set_ylabel(f"q{j + 1} [{unit}]")
            ax.legend(loc="best", fontsize=8)
            axes[1, j].plot(self.t, scale * self.error[:, j], "b-", lw=1.0)
            axes[1, j].set_ylabel(f"error {j + 1} [{unit}]")
            axes[2, j].step(self.t_u, self.u[:, j], "g-", where="post", lw=1.0)
            axes[2, j].set_ylabel(f"u{j + 1}")
            axes[2, j].set_xlabel("t [s]")
        for ax in axes.ravel():
            ax.grid(True, alpha=0.3)
        fig.suptitle(str(self.meta.get("title", self.meta.get("controller", ""))))
        return save(fig, path, dpi=110)


# ---------------------------------------------------------------------------- simulate
def _check_vec(name: str, val: Any, n: int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(val, dtype=float))
    if arr.size == 1 and n > 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise SimulationError(f"{name} must be {n} finite numbers, got {arr.tolist()}")
    return arr


def _integrator(name: str, plugin: str, x: Any, p: Any, ode: Any, t: Any, grid: Any,
                tol: float, substeps: int) -> ca.Function:
    dae = {"x": x, "p": p, "ode": ode}
    if t is not None:
        dae["t"] = t
    if plugin == "cvodes":
        opts = {"abstol": tol, "reltol": tol, "max_num_steps": 100000}
    elif plugin == "rk":
        opts = {"number_of_finite_elements": substeps}
    else:
        raise SimulationError(f"integrator must be 'cvodes' or 'rk', got {plugin!r}")
    return ca.integrator(name, plugin, dae, 0.0, grid, opts)


def simulate(robot: Any, controller: ControlLaw, reference: Reference, t_end: float,
             q0: Any, dq0: Any = None, f_s: float | None = 1000.0,
             sigma: SigmaSchedule | None = None, measurement: Measurement | None = None,
             integrator: str = "cvodes", substeps: int = 4, tol: float = 1e-10,
             viscous: Any = None, coulomb: Any = None, coulomb_smoothing: float = 1e-2,
             torque_limit: Any = None, divergence_limit: float = 1e3,
             record_dt: float = 1e-2, chunk: int = 250,
             meta: dict[str, Any] | None = None) -> SimulationResult:
    """Simulate ``controller`` on ``robot`` following ``reference`` from (q0, dq0).

    Args:
        robot: serial robot, closed-chain robot or 1-dof plant.
        controller: a :class:`ControlLaw` (see :mod:`certifier.controllers`).
        reference: the desired motion.
        t_end: final time (s).
        q0, dq0: initial actuated positions (rad) and velocities (rad/s; default 0).
        f_s: sampling frequency (Hz) of the digital controller; None: analog
            controller integrated with the plant, outputs every ``record_dt``.
        sigma: real-time sigma schedule (closed chains; default T_i = T_s, m = 8).
        measurement: sensor model (default exact positions and velocities).
        integrator: ``"cvodes"`` (tolerance ``tol``) or ``"rk"`` (``substeps``
            RK4 steps per sampling period, or per ``record_dt`` when analog).
        viscous, coulomb, coulomb_smoothing: friction (see :func:`plant_model`).
        torque_limit: |u_i| is clipped to this (N m, or V for a motor), None for no limit.
        divergence_limit: stop when ||q_d - q||_inf exceeds it (rad).
        chunk: samples integrated per call of the accumulated step Function.
        meta: extra entries for :attr:`SimulationResult.meta`.

    The sample step Function is cached per (controller, robot, settings), so
    repeated runs of one setting skip building it.

    Raises:
        SimulationError: inconsistent settings (the run itself stopping early
            is reported in the result, not raised).
    """
    plant = plant_model(robot, viscous, coulomb, coulomb_smoothing)
    n = plant.n
    if reference.n != n:
        raise SimulationError(f"the reference has {reference.n} joints, the robot {n}")
    if not t_end > 0.0:
        raise SimulationError(f"t_end must be > 0 s, got {t_end}")
    q0 = _check_vec("q0", q0, n)
    dq0 = np.zeros(n) if dq0 is None else _check_vec("dq0", dq0, n)
    measurement = measurement or Measurement()
    lim = None if torque_limit is None else _check_vec("torque_limit", torque_limit, n)
    if lim is not None and np.any(lim <= 0.0):
        raise SimulationError(f"torque_limit must be > 0, got {lim.tolist()}")
    z0 = np.atleast_1d(np.asarray(controller.initial_state(), dtype=float))
    if z0.size != controller.n_state:
        raise SimulationError(f"{controller.name}: initial state has {z0.size} entries, "
                              f"expected {controller.n_state}")
    try:
        x0 = plant.initial_state(q0, dq0)
    except Exception as exc:  # SigmaError from the closed-chain model
        raise SimulationError(f"no initial configuration q'(0) = sigma(q0) for q0 = "
                              f"{q0.tolist()}: {exc}") from None
    info = {"controller": controller.name, "t_end": float(t_end),
            "f_s": None if f_s is None else float(f_s), "integrator": integrator,
            "encoder_cpr": measurement.encoder_cpr, "velocity": measurement.velocity,
            "viscous": plant.viscous[:n], "coulomb": plant.coulomb[:n],
            "torque_limit": lim, **(meta or {})}
    if f_s is None:
        if plant.closed:
            raise SimulationError("an analog (f_s = None) controller is not available for "
                                  "closed chains: q' comes from the real-time sigma")
        if measurement.encoder_cpr is not None or measurement.velocity != "exact":
            raise SimulationError("encoder quantisation and filtered velocity need a "
                                  "sampled controller (give f_s)")
        return _simulate_analog(plant, controller, reference, float(t_end), x0, z0, lim,
                                integrator, substeps, tol, divergence_limit, record_dt,
                                chunk, info)
    if not f_s > 0.0:
        raise SimulationError(f"f_s must be > 0 Hz, got {f_s}")
    ts = 1.0 / float(f_s)
    if plant.closed:
        sigma = sigma or SigmaSchedule(ts, 8)
        ratio = sigma.T_i / ts
        if sigma.T_i < ts * (1 - 1e-9) or abs(ratio - round(ratio)) > 1e-6:
            raise SimulationError(f"T_i = {sigma.T_i} s must be a whole multiple of the "
                                  f"sampling period T_s = {ts} s")
        if sigma.m < 1:
            raise SimulationError(f"m must be >= 1, got {sigma.m}")
        info.update(T_i=sigma.T_i, m=sigma.m)
    return _simulate_digital(plant, controller, reference, float(t_end), ts, x0, z0, lim,
                             measurement, sigma, integrator, substeps, tol, divergence_limit,
                             chunk, info)


def _signals_common(plant: PlantModel, t: Any, q: Any, dq: Any, qf: Any, z: Any,
                    ref: tuple[Any, Any, Any], qfd: Any) -> Signals:
    qd, dqd, ddqd = ref
    if plant.closed:
        rho = plant.robot.sym.rho
        return Signals(t, q, dq, qf, rho(qf) @ dq, z, qd, dqd, ddqd, qfd, rho(qfd) @ dqd)
    return Signals(t, q, dq, q, dq, z, qd, dqd, ddqd, qd, dqd)


def _clip(u: Any, lim: np.ndarray | None) -> Any:
    return u if lim is None else ca.fmin(ca.fmax(u, -ca.SX(lim)), ca.SX(lim))


_STEP_CACHE: dict[tuple[Any, ...], tuple[Any, Any, ca.Function]] = {}
_STEP_CACHE_SIZE = 8


def _step_function(plant: PlantModel, controller: ControlLaw, ts: float,
                   lim: np.ndarray | None, meas: Measurement, sigma: SigmaSchedule | None,
                   integrator: str, substeps: int, tol: float) -> ca.Function:
    """``(S, P) -> (S_next, record)`` of one sample, built once per setting and cached."""
    key = (id(controller), id(plant.robot), tuple(plant.viscous), tuple(plant.coulomb),
           plant.smoothing, plant.stabilization, ts, None if lim is None else tuple(lim),
           meas, sigma, integrator, substeps, tol)
    hit = _STEP_CACHE.get(key)
    if hit is not None:
        return hit[2]
    n, nf, nx, nz = plant.n, plant.n_full, plant.nx, controller.n_state
    npas = nf - n if plant.closed else 0
    nqh = nf if plant.closed else 0
    ns = nx + 2 * n + nz + 2 * nqh
    # ---- the controller side of one sample, in SX
    S = ca.SX.sym("S", ns)
    t = ca.SX.sym("t")
    qd, dqd, ddqd = ca.SX.sym("qd", n), ca.SX.sym("dqd", n), ca.SX.sym("ddqd", n)
    qfd = ca.SX.sym("qfd", nqh)
    flag = ca.SX.sym("flag")
    P = ca.vertcat(t, qd, dqd, ddqd, qfd, flag)
    x = S[:nx]
    q_prev, v_prev = S[nx:nx + n], S[nx + n:nx + 2 * n]
    z = S[nx + 2 * n:nx + 2 * n + nz]
    q_true, dq_true = plant.q(x), plant.dq(x)
    if meas.encoder_cpr is None:
        q_m = q_true
    else:
        step = 2.0 * math.pi / meas.encoder_cpr
        q_m = step * ca.floor(q_true / step + 0.5)
    if meas.velocity == "exact":
        dq_m = dq_true
    else:
        a = math.exp(-2.0 * math.pi * meas.cutoff * ts)
        dq_m = a * v_prev + (1.0 - a) * (q_m - q_prev) / ts
    rec_extra: list[Any] = []
    if plant.closed:
        from dynamics.realtime import sigma_iteration_function, sigma_newton_function

        m_iter = sigma.m if sigma is not None else 8
        hold = sigma is not None and sigma.mode == "hold"
        qs = S[nx + 2 * n + nz:nx + 2 * n + nz + nf]      # q'_*: start point and matrix
        qh = S[nx + 2 * n + nz + nf:]                     # last solution
        exact, _ = sigma_newton_function(plant.robot, 3, "sigma_exact")(q_m, plant.qf(x))
        iterate = sigma_iteration_function(plant.robot, m_iter)
        init = flag > 0.5
        nan = ca.SX(np.full(npas, np.nan))
        if hold:
            it_qf, _ = iterate(q_m, qh)
            qs_next = ca.if_else(init, qh, qs)
            qh_next = ca.if_else(init, it_qf, qh)
            err_b = ca.if_else(init, (qh - exact)[n:], nan)
            err_a = ca.if_else(init, (it_qf - exact)[n:], nan)
        else:
            qs_next = ca.if_else(init, qh, qs)
            qh_next, _ = iterate(q_m, qs_next)
            err_b = (qs_next - exact)[n:]
            err_a = (qh_next - exact)[n:]
        resid = ca.norm_2(plant.robot.sym.phi(qh_next))
        rec_extra = [qh_next, err_b, err_a, resid]
        qf_ctrl = qh_next
        qfd_sig = qfd
    else:
        qs_next = qh_next = ca.SX.zeros(0, 1)
        qf_ctrl = q_m
        qfd_sig = qd
    sig = _signals_common(plant, t, q_m, dq_m, qf_ctrl, z, (qd, dqd, ddqd), qfd_sig)
    u, dz = controller.law(sig)
    u = _clip(ca.reshape(u, n, 1), lim)
    dz = ca.reshape(dz, nz, 1) if nz else ca.SX.zeros(0, 1)
    rest_next = ca.vertcat(q_m, dq_m, z + ts * dz, qs_next, qh_next)
    rec = ca.vertcat(u, q_m, dq_m, *rec_extra)
    ctrl = ca.Function("sample_controller", [S, P], [u, rest_next, rec], {"cse": True})
    # ---- the plant over one sampling period
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", n)
    F = _integrator("plant_step", integrator, xs, us, plant.ode(xs, us), None, ts, tol,
                    substeps)
    Sm, Pm = ca.MX.sym("S", ns), ca.MX.sym("P", P.numel())
    um, rest, recm = ctrl(Sm, Pm)
    xn = F(x0=Sm[:nx], p=um)["xf"]
    step_fn = ca.Function("sample_step", [Sm, Pm], [ca.vertcat(xn, rest), recm])
    if len(_STEP_CACHE) >= _STEP_CACHE_SIZE:
        _STEP_CACHE.pop(next(iter(_STEP_CACHE)))
    # the objects are kept alive with their function, so their ids stay unique
    _STEP_CACHE[key] = (controller, plant.robot, step_fn)
    return step_fn


def _simulate_digital(plant: PlantModel, controller: ControlLaw, reference: Reference,
                      t_end: float, ts: float, x0: np.ndarray, z0: np.ndarray,
                      lim: np.ndarray | None, meas: Measurement, sigma: SigmaSchedule | None,
                      integrator: str, substeps: int, tol: float, div_limit: float,
                      chunk: int, info: dict[str, Any]) -> SimulationResult:
    n, nf, nx, nz = plant.n, plant.n_full, plant.nx, controller.n_state
    npas = nf - n if plant.closed else 0
    nqh = nf if plant.closed else 0
    nsteps = int(math.ceil(t_end / ts - 1e-9))
    step_fn = _step_function(plant, controller, ts, lim, meas, sigma, integrator, substeps,
                             tol)
    # ---- per-sample inputs
    tk = ts * np.arange(nsteps)
    rq, rdq, rddq = reference.at(tk)
    cols = [tk[:, None], rq, rdq, rddq]
    ratio = 1
    if plant.closed:
        cols.append(reference.q_full_at(plant.robot, tk))
        ratio = int(round(sigma.T_i / ts)) if sigma is not None else 1
    cols.append((np.arange(nsteps) % ratio == 0).astype(float)[:, None])
    Pall = np.hstack(cols).T
    s0 = np.concatenate([x0, x0[:n], x0[nf:nf + n], z0,
                         np.tile(x0[:nf], 2) if plant.closed else []])
    if meas.encoder_cpr is not None:
        stp = 2.0 * math.pi / meas.encoder_cpr
        s0[nx:nx + n] = stp * np.floor(x0[:n] / stp + 0.5)
    states, recs, stop = _run_chunks(step_fn, s0, Pall, ts, chunk, plant, div_limit, n, nx,
                                     Pall[1:1 + n])
    k_done = states.shape[1] - 1
    tt = ts * np.arange(k_done + 1)
    rq, rdq, rddq = reference.at(tt)
    xs_all = states[:nx].T
    nrec = recs.shape[0]
    r = recs.T
    off = 3 * n
    res = SimulationResult(
        t=tt, q=xs_all[:, :n], dq=xs_all[:, nf:nf + n], q_full=xs_all[:, :nf],
        q_d=rq, dq_d=rdq, ddq_d=rddq, z=states[nx + 2 * n:nx + 2 * n + nz].T,
        t_u=tt[:-1], u=r[:, :n], q_meas=r[:, n:2 * n], dq_meas=r[:, 2 * n:3 * n],
        qf_hat=r[:, off:off + nqh],
        sigma_initiated=Pall[-1, :k_done] > 0.5 if plant.closed else np.zeros(0, bool),
        sigma_error_before=r[:, off + nqh:off + nqh + npas],
        sigma_error_after=r[:, off + nqh + npas:off + nqh + 2 * npas],
        sigma_residual=r[:, nrec - 1] if plant.closed else np.zeros(0),
        diverged=stop is not None, diverged_at=None if stop is None else stop[0],
        message="" if stop is None else stop[1], meta=info)
    return res


def _run_chunks(step_fn: ca.Function, s0: np.ndarray, Pall: np.ndarray, ts: float,
                chunk: int,
                plant: PlantModel, div_limit: float, n: int, nx: int,
                qd_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                              tuple[float, str] | None]:
    """Integrate sample by sample in accumulated chunks; stop at the first bad sample."""
    nsteps = Pall.shape[1]
    maps: dict[int, ca.Function] = {}
    states = [s0[:, None]]
    recs: list[np.ndarray] = []
    s = s0
    k = 0
    while k < nsteps:
        m = min(chunk, nsteps - k)
        fmap = maps.get(m)
        if fmap is None:
            fmap = maps[m] = step_fn.mapaccum("chunk", m)
        try:
            S_out, R_out = fmap(s, Pall[:, k:k + m])
            S_out, R_out = np.asarray(S_out), np.asarray(R_out)
        except RuntimeError:
            S_out, R_out = _single_steps(step_fn, s, Pall[:, k:k + m])
        bad = _first_bad(S_out, R_out, plant, div_limit, n, nx, qd_rows[:, k:k + m])
        good = m if bad is None else bad[0]
        if good:
            states.append(S_out[:, :good])
            recs.append(R_out[:, :good])
            s = S_out[:, good - 1]
        if bad is not None or S_out.shape[1] < m:
            idx = k + good
            why = bad[1] if bad is not None else "the integrator failed"
            rec_all = np.hstack(recs) if recs else np.zeros((R_out.shape[0], 0))
            return np.hstack(states), rec_all, ((idx + 1) * ts, why)
        k += m
    return np.hstack(states), np.hstack(recs), None


def _single_steps(step_fn: ca.Function, s: np.ndarray,
                  P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    outs_s, outs_r = [], []
    for j in range(P.shape[1]):
        try:
            s_new, r_new = step_fn(s, P[:, j])
        except RuntimeError:
            break
        s = np.asarray(s_new).ravel()
        outs_s.append(s)
        outs_r.append(np.asarray(r_new).ravel())
    nS = s.size
    nR = step_fn.size1_out(1)
    return (np.array(outs_s).T if outs_s else np.zeros((nS, 0)),
            np.array(outs_r).T if outs_r else np.zeros((nR, 0)))


def _first_bad(S: np.ndarray, R: np.ndarray, plant: PlantModel, div_limit: float, n: int,
               nx: int, qd: np.ndarray) -> tuple[int, str] | None:
    """Index (in the chunk) of the first sample whose result cannot be kept, and why."""
    m = S.shape[1]
    if m == 0:
        return None
    finite = np.all(np.isfinite(S[:nx]), axis=0) & np.all(np.isfinite(R[:n]), axis=0)
    err = np.full(m, 0.0)
    if qd.shape[1] >= m:
        # error after the step is compared with the reference of the same sample
        err = np.max(np.abs(S[:n, :m] - qd[:, :m]), axis=0)
    checks = [(~finite, "non-finite state or input"),
              (err > div_limit, f"tracking error beyond divergence_limit = {div_limit} rad")]
    if plant.closed:
        resid = np.full(m, np.inf)
        if finite.any():
            phi = np.asarray(plant.robot.fast("phi").batch(S[:plant.n_full, finite].T))
            resid[finite] = np.linalg.norm(phi.reshape(int(finite.sum()), -1), axis=1)
        checks.append((resid > 1e-6, "the plant left the constraint manifold "
                                     "(||phi(q')|| > 1e-6: singular configuration reached)"))
    first = None
    for mask, why in checks:
        idx = np.flatnonzero(mask)
        if idx.size and (first is None or idx[0] < first[0]):
            first = (int(idx[0]), why)
    return first


def _simulate_analog(plant: PlantModel, controller: ControlLaw, reference: Reference,
                     t_end: float, x0: np.ndarray, z0: np.ndarray, lim: np.ndarray | None,
                     integrator: str, substeps: int, tol: float, div_limit: float,
                     record_dt: float, chunk: int, info: dict[str, Any]) -> SimulationResult:
    n, nx, nz = plant.n, plant.nx, controller.n_state
    if reference.symbolic(ca.SX.sym("t")) is None:
        raise SimulationError("an analog controller needs an analytic reference (set point, "
                              "schedule or sinusoid), not a sampled trajectory")
    if not record_dt > 0.0:
        raise SimulationError(f"record_dt must be > 0 s, got {record_dt}")
    nout = int(math.ceil(t_end / record_dt - 1e-9))
    dt = t_end / nout
    tau = ca.SX.sym("tau")           # time inside the chunk
    t0 = ca.SX.sym("t0")
    xa = ca.SX.sym("xa", nx + nz)
    x, z = xa[:nx], xa[nx:]
    t = t0 + tau
    ref = reference.symbolic(t)
    sig = _signals_common(plant, t, plant.q(x), plant.dq(x), None, z, ref, None)
    u, dz = controller.law(sig)
    u = _clip(ca.reshape(u, n, 1), lim)
    dz = ca.reshape(dz, nz, 1) if nz else ca.SX.zeros(0, 1)
    rhs = ca.vertcat(plant.ode(x, u), dz)
    u_fn = ca.Function("u_of_state", [xa, t0, tau], [u], {"cse": True})
    maps: dict[int, ca.Function] = {}
    rows = [np.concatenate([x0, z0])]
    xcur = rows[0]
    k = 0
    stop: tuple[float, str] | None = None
    while k < nout:
        m = min(chunk, nout - k)
        F = maps.get(m)
        if F is None:
            F = maps[m] = _integrator("analog", integrator, xa, t0, rhs, tau,
                                      list(dt * np.arange(1, m + 1)), tol, substeps)
        try:
            out = np.asarray(F(x0=xcur, p=k * dt)["xf"])
        except RuntimeError:
            stop = (k * dt, "the integrator failed")
            break
        tk = dt * np.arange(k + 1, k + m + 1)
        qd, _, _ = reference.at(tk)
        bad = ~np.all(np.isfinite(out), axis=0)
        bad |= np.max(np.abs(out[:n] - qd.T), axis=0) > div_limit
        if bad.any():
            good = int(np.flatnonzero(bad)[0])
            rows.extend(out[:, :good].T)
            stop = ((k + good + 1) * dt, "non-finite state" if not np.isfinite(
                out[:, good]).all() else f"tracking error beyond divergence_limit = "
                                         f"{div_limit} rad")
            break
        rows.extend(out.T)
        xcur = out[:, -1]
        k += m
    xa_all = np.array(rows)
    tt = dt * np.arange(len(xa_all))
    rq, rdq, rddq = reference.at(tt)
    umap = u_fn.map(len(tt))
    uu = np.asarray(umap(xa_all.T, np.zeros((1, len(tt))), tt[None, :])).T.reshape(len(tt), n)
    xs = xa_all[:, :nx]
    return SimulationResult(
        t=tt, q=xs[:, :n], dq=xs[:, n:2 * n], q_full=xs[:, :n], q_d=rq, dq_d=rdq,
        ddq_d=rddq, z=xa_all[:, nx:], t_u=tt, u=uu, q_meas=xs[:, :n], dq_meas=xs[:, n:2 * n],
        qf_hat=np.zeros((len(tt), 0)), sigma_initiated=np.zeros(0, bool),
        sigma_error_before=np.zeros((len(tt), 0)), sigma_error_after=np.zeros((len(tt), 0)),
        sigma_residual=np.zeros(0), diverged=stop is not None,
        diverged_at=None if stop is None else stop[0],
        message="" if stop is None else stop[1], meta=info)
