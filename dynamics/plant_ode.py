"""The plant of the closed loop: the ODE dx/dt = f(x, u) of a robot under input u.

* serial robots (:class:`robocert.dynamics.serial.SerialRobot`): state (q, qd),
  D qdd + C qd + g = u - F_v qd - F_c sgn(qd) (eq. 1.1 of the Gunawardana
  thesis plus friction; rotor inertias are already in D);
* closed-chain robots (:class:`robocert.dynamics.closed.ClosedChainRobot`): the reduced
  model (eqs. 4.10-4.14) integrated in the state (q', qd) with
  dq'/dt = rho(q') qd (eq. 1.9) plus a constraint stabilisation
  -kappa [0; phi_p^{-1} phi(q')] that is zero on the manifold phi = 0; friction
  of every free-system joint enters as rho^T f'(rho qd);
* 1-dof plants with the same interface (:class:`robocert.dynamics.plants.DCMotor`).

Coulomb friction F_c sgn(qd) is smoothed as F_c tanh(qd / v_s) with the
velocity scale ``coulomb_smoothing`` v_s (rad/s), so that the integrator sees
a smooth right-hand side. :func:`plant_integrator` wraps CasADi's integrators
(``"cvodes"``, adaptive BDF, or ``"rk"``, fixed-step Runge-Kutta).

When an integrator fails, CasADi writes the solver's message and a dump of every
input of every Function on the way to stderr. :class:`SolverMessages` keeps that
text out of stderr while an integrator runs: a failure is reported by its first
line (``At t = 2.5e-06, mxstep steps taken before reaching tout.``) and the time
in it, and the warnings of a run that goes on ("the solver will continue
anyway") by one line at the end of the run (:meth:`SolverMessages.report`).
"""

from __future__ import annotations

import contextlib
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from robocert.errors import SimulationError
from robocert.progress import Progress

__all__ = ["PlantModel", "plant_model", "plant_integrator", "SolverMessages", "loop_progress"]

_AT_TIME = re.compile(r"\bAt t\s*=\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)")


@dataclass
class SolverMessages:
    """Text CasADi and its solvers write while a block runs, kept out of stderr.

    ``with messages.capture(): F(...)`` collects it; :attr:`first` is the first line
    written in the last captured block, :meth:`failure_time` the integrator time in
    it, :attr:`count` the lines of every block together.
    """

    first: str = ""
    count: int = 0
    warning: str = ""
    _block: list[str] = field(default_factory=list)

    def write(self, text: str) -> int:
        """Keep the first line of the block, count the others (file-like)."""
        for line in text.splitlines():
            if line.strip():
                self.count += 1
                if not self._block:
                    self._block.append(line.strip())
        return len(text)

    def flush(self) -> None:
        """Nothing to flush (file-like)."""

    @contextlib.contextmanager
    def capture(self) -> Iterator[SolverMessages]:
        """Collect what is written to stderr and stdout inside the block."""
        self._block = []
        try:
            with contextlib.redirect_stderr(self), contextlib.redirect_stdout(self):
                yield self
        finally:
            self.first = self._block[0] if self._block else ""
            if self.first and not self.warning:
                self.warning = self.first

    def failure_time(self) -> float | None:
        """The time ``At t = ...`` of the last block's first line (s, from the start of
        the integration), or None when it gives none."""
        match = _AT_TIME.search(self.first)
        return float(match.group(1)) if match else None

    def failure(self, start: float, at: float) -> str:
        """The stop message of an integration from ``start`` that failed at ``at`` (s),
        e.g. ``"the integrator failed at t = 0.15 s (the solver, timing from the start of
        the step at t = 0.15 s: At t = 2.5e-06, mxstep steps taken before reaching
        tout.)"``; without a message from the solver, ``"the integrator failed"``."""
        if not self.first:
            return "the integrator failed"
        return (f"the integrator failed at t = {at:.6g} s (the solver, timing from the start "
                f"of the step at t = {start:.6g} s: {self.first})")

    def report(self, stream: Any = None) -> None:
        """One line on ``stream`` (stderr) about the solver's text of a run that went on:
        its first line and how many lines were not shown."""
        if not self.count:
            return
        more = f" ({self.count - 1} more lines not shown)" if self.count > 1 else ""
        (stream or sys.stderr).write(f"robocert: warning: the integrator reported: "
                                     f"{self.warning}{more}\n")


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
        """Free-system coordinates q' (closed chains) or q."""
        return x[:self.n_full]

    def dq(self, x: Any) -> Any:
        """Actuated velocities."""
        return x[self.n_full:self.n_full + self.n]

    def initial_state(self, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """x(0) from actuated q0, dq0 (closed chains: q'(0) = sigma(q0), file's assembly mode)."""
        if not self.closed:
            return np.concatenate([q0, dq0])
        return np.concatenate([self.robot.sigma(q0).q_full, dq0])


def _link_friction(robot: Any) -> tuple[np.ndarray, np.ndarray]:
    """Viscous and Coulomb coefficients of every free-system joint of the robot file."""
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
        robot: a SerialRobot, ClosedChainRobot or a 1-dof plant of
            :mod:`robocert.dynamics.plants`.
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


def plant_integrator(name: str, plugin: str, x: Any, p: Any, ode: Any, t: Any, grid: Any,
                     tol: float, substeps: int) -> ca.Function:
    """A CasADi integrator of dx/dt = ode(x, p[, t]) from 0 to ``grid`` (a time or a list).

    Args:
        name: the Function's name.
        plugin: ``"cvodes"`` (absolute and relative tolerance ``tol``) or ``"rk"``
            (``substeps`` Runge-Kutta steps per output interval).
        x, p, ode, t: the state, parameter, right-hand side and time (None: autonomous)
            as CasADi expressions.

    Raises:
        SimulationError: an unknown plugin.
    """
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


class _NoBar:
    """The bar of a run too short to show one."""

    def update(self, steps: int = 1, note: str = "") -> None:
        """Nothing to show."""


def loop_progress(total: int, chunk: int) -> Any:
    """A :class:`robocert.progress.Progress` over ``total`` steps (shown on a terminal)
    for runs of more than 8 chunks, else a context whose bar does nothing."""
    return (Progress(total, "simulate") if total > 8 * chunk
            else contextlib.nullcontext(_NoBar()))
