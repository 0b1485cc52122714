"""The common interface of the robot models: the :class:`Robot` and :class:`ConstrainedSystem`
protocols and the :class:`FunctionNamespace` that holds a model's CasADi Functions.

Every model (:class:`~robocert.dynamics.serial.SerialRobot`,
:class:`~robocert.dynamics.closed.ClosedChainRobot`,
:class:`~robocert.dynamics.plants.DCMotor`) writes its dynamics in the
Euler-Lagrange form ``D(q) qdd + C(q, qd) qd + g(q) = u`` (eq. 1.1 of the
Gunawardana thesis) and satisfies :class:`Robot` structurally; code that only
needs that form (simulation, controllers, bounds) takes a :class:`Robot`.

:class:`ConstrainedSystem` is the part of a closed-chain model that the
solvers of q' = sigma(q) (:mod:`robocert.dynamics.sigma`) use: the
constraints phi(q'), the Jacobian psi_q'(q') and batched evaluators.

Both protocols are ``runtime_checkable``: ``isinstance(robot, Robot)`` checks
that the attributes and methods exist (not their signatures).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from robocert.dynamics.backend import FastFunction

__all__ = ["ConstrainedSystem", "FunctionNamespace", "Robot"]


class FunctionNamespace:
    """Attribute access to a fixed set of named ``casadi.Function`` objects.

    ``FunctionNamespace(D=f, g=h).D`` is ``f``; iterating yields ``(name, Function)`` pairs.
    """

    def __init__(self, **items: ca.Function) -> None:
        self.__dict__.update(items)

    def __getattr__(self, name: str) -> ca.Function:
        # only reached when ``name`` is not one of the Functions
        raise AttributeError(f"no Function named {name!r} (available: "
                             f"{', '.join(self.__dict__)})")

    def __iter__(self) -> Iterator[tuple[str, ca.Function]]:
        return iter(self.__dict__.items())

    def __repr__(self) -> str:
        return f"Functions({', '.join(self.__dict__)})"


@runtime_checkable
class Robot(Protocol):
    """A model ``D(q) qdd + C(q, qd) qd + g(q) = u`` with n actuated coordinates.

    Attributes:
        n: number of actuated coordinates q (degrees of freedom).
        name: the model's name (from the robot file).
        sym: named ``casadi.Function`` objects of the model (at least ``D``, ``C``, ``g``,
            ``inverse_dynamics``, ``forward_dynamics``; each model documents its set and
            their arguments).

    Numeric methods take and return numpy arrays in SI units (rad, m, N m, N).
    """

    n: int
    name: str
    sym: FunctionNamespace

    def D(self, q: Any) -> np.ndarray:
        """Inertia matrix D(q), n x n."""
        ...

    def C(self, q: Any, dq: Any) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, qd), n x n."""
        ...

    def g(self, q: Any) -> np.ndarray:
        """Gravity vector g(q), n."""
        ...

    def dg(self, q: Any) -> np.ndarray:
        """Jacobian dg/dq (the Hessian of the potential energy), n x n."""
        ...

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any) -> np.ndarray:
        """u = D(q) ddq + C(q, dq) dq + g(q), n."""
        ...

    def forward_dynamics(self, q: Any, dq: Any, u: Any) -> np.ndarray:
        """ddq = D(q)^{-1} (u - C(q, dq) dq - g(q)), n."""
        ...


@runtime_checkable
class ConstrainedSystem(Protocol):
    """Free-system coordinates q' (n' of them) with constraints phi(q') = 0, actuated first.

    Attributes:
        n: number of actuated coordinates (the first n entries of q').
        n_full: n', the number of free-system coordinates.
    """

    n: int
    n_full: int

    def phi(self, qf: Any) -> np.ndarray:
        """Constraint residual phi(q') (eq. 4.1), n' - n."""
        ...

    def psi_jac(self, qf: Any) -> np.ndarray:
        """psi_q'(q') (eq. 4.6), n' x n'."""
        ...

    def fast(self, name: str) -> FastFunction:
        """Evaluator of the model's Function ``name`` (``"phi"``, ``"psi_jac"``) with ``batch``."""
        ...
