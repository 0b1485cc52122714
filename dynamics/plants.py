"""One-degree-of-freedom plants with the interface of the robot models.

:class:`DCMotor` is the armature-controlled DC motor of eq. 5.1 of the Rueda
Meza thesis (seed 001) with the armature inductance neglected::

    q(t) = K / (p (tau p + 1)) v(t),   i.e.   tau qdd + qd = K v,

with K = K_i / (R f + K_b K_i) (rad/(V s)) and tau = J R / (R f + K_b K_i)
(s). The input ``u`` is the armature voltage v (V) and the output the shaft
angle q (rad). Written like a robot, v = D qdd + C qd + g with D = tau / K,
C = 1 / K and g = 0, so the simulator and the controllers of
:mod:`robocert.certifier.controllers` treat it exactly like a one-joint robot.

Robot file (``kind = "dc_motor"``)::

    name = "DC motor (section 5.6)"
    kind = "dc_motor"
    tau = 0.1        # s, mechanical time constant
    K = 1.0          # rad/(V s), gain
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.backend import FastEvaluators
from robocert.dynamics.model import FunctionNamespace as _Namespace
from robocert.fields import FieldReader, load_toml

__all__ = ["DCMotor", "parse_dc_motor", "load_dc_motor"]

_KEYS = ("name", "kind", "description", "tau", "K")


class DCMotor(FastEvaluators):
    """Armature-controlled DC motor tau qdd + qd = K v (eq. 5.1 of seed 001).

    ``robot.sym`` holds the named Functions ``D(q)``, ``C(q, dq)``, ``g(q)``,
    ``friction(dq)`` (zero: the viscous term is part of the model),
    ``inverse_dynamics(q, dq, ddq)`` (the voltage v that produces ddq) and
    ``forward_dynamics(q, dq, u)`` (ddq for the voltage u).

    Args:
        tau: mechanical time constant (s), > 0.
        K: gain (rad/(V s)), > 0.
        name: label used in reports.
        compiled: compile the numeric evaluators to C when a compiler exists.
    """

    n = 1

    def __init__(self, tau: float, K: float, name: str = "DC motor",
                 compiled: bool = True) -> None:
        self.tau = float(tau)
        self.K = float(K)
        self.name = name
        self._compiled = compiled
        q, dq, ddq, u = (ca.SX.sym(s, 1) for s in ("q", "dq", "ddq", "u"))
        opts = {"cse": True}
        F = ca.Function
        d = ca.SX(self.tau / self.K)
        c = ca.SX(1.0 / self.K)
        self.sym = _Namespace(
            D=F("D", [q], [d], ["q"], ["D"], opts),
            C=F("C", [q, dq], [c], ["q", "dq"], ["C"], opts),
            g=F("g", [q], [ca.SX(0.0)], ["q"], ["g"], opts),
            dg=F("dg", [q], [ca.SX(0.0)], ["q"], ["dg"], opts),
            friction=F("friction", [dq], [ca.SX(0.0)], ["dq"], ["tau_f"], opts),
            inverse_dynamics=F("inverse_dynamics", [q, dq, ddq], [d * ddq + c * dq],
                               ["q", "dq", "ddq"], ["tau"], opts),
            forward_dynamics=F("forward_dynamics", [q, dq, u],
                               [(self.K * u - dq) / self.tau], ["q", "dq", "u"], ["ddq"],
                               opts),
        )

    @property
    def theta(self) -> np.ndarray:
        """The parameters (1/K, tau/K) that the adaptive feedforward of eq. 5.3 estimates."""
        return np.array([1.0 / self.K, self.tau / self.K])

    def D(self, q: Any) -> np.ndarray:
        """tau / K (V s^2/rad), as a 1 x 1 matrix."""
        return np.array([[self.tau / self.K]])

    def C(self, q: Any, dq: Any) -> np.ndarray:
        """1 / K (V s/rad), as a 1 x 1 matrix."""
        return np.array([[1.0 / self.K]])

    def g(self, q: Any) -> np.ndarray:
        """No gravity: zeros(1)."""
        return np.zeros(1)

    def dg(self, q: Any) -> np.ndarray:
        """No gravity, hence dg/dq = zeros((1, 1))."""
        return np.zeros((1, 1))

    def friction(self, dq: Any) -> np.ndarray:
        """No friction beyond the model's own viscous term: zeros(1)."""
        return np.zeros(1)

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any) -> np.ndarray:
        """The voltage v = (tau ddq + dq) / K (V)."""
        return np.atleast_1d((self.tau * np.asarray(ddq, float) + np.asarray(dq, float))
                             / self.K)

    def forward_dynamics(self, q: Any, dq: Any, u: Any) -> np.ndarray:
        """ddq = (K v - dq) / tau (rad/s^2)."""
        return np.atleast_1d((self.K * np.asarray(u, float) - np.asarray(dq, float))
                             / self.tau)

    @property
    def lower(self) -> np.ndarray:
        return np.array([-np.inf])

    @property
    def upper(self) -> np.ndarray:
        return np.array([np.inf])

    def __repr__(self) -> str:
        return f"DCMotor({self.name!r}, tau={self.tau}, K={self.K})"


def parse_dc_motor(data: Mapping[str, Any], file: str, compiled: bool = True) -> DCMotor:
    """Build a :class:`DCMotor` from a ``kind = "dc_motor"`` robot file's tables.

    Raises:
        robocert.errors.RobotFileError: unknown or missing key, tau or K outside
            [1e-6, 1e6] (s and rad/(V s)).
    """
    r = FieldReader(file, "robot", data)
    r.check_keys(_KEYS, ("tau", "K"))
    r.string("kind", choices=("dc_motor",))
    r.string("description", "")
    # tau in [1e-6, 1e6] s and K in [1e-6, 1e6] rad/(V s) keep tau/K and 1/K finite.
    tau = r.number("tau", positive=True, maximum=1e6, unit="s")
    gain = r.number("K", positive=True, maximum=1e6, unit="rad/(V s)")
    for fld, val, unit in (("tau", tau, "s"), ("K", gain, "rad/(V s)")):
        if val < 1e-6:
            raise r.fail(fld, f"must be within [1e-06, 1e+06] {unit}, got {val:g}")
    return DCMotor(tau, gain,
                   name=r.string("name", Path(file).stem), compiled=compiled)


def load_dc_motor(path: str | Path, compiled: bool = True) -> DCMotor:
    """Load a ``kind = "dc_motor"`` robot file."""
    return parse_dc_motor(load_toml(path), str(path), compiled=compiled)
