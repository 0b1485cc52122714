"""What a controller sees and gives back at one sample of the closed loop.

:class:`Signals` are the CasADi expressions a control law reads (measured and
model coordinates, its own state, the reference); :class:`ControlLaw` is what
the simulator needs from a controller; :class:`Measurement` is the sensor
model of a digital controller (encoder quantisation, velocity estimate).
:func:`controller_signals` assembles the signals of one plant and
:func:`clip_input` applies a symmetric input limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np

from robocert.errors import SimulationError

__all__ = ["Signals", "ControlLaw", "Measurement", "controller_signals", "clip_input"]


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
    """What the simulator needs from a controller (see :mod:`robocert.certifier.controllers`)."""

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


def controller_signals(plant: Any, t: Any, q: Any, dq: Any, qf: Any, z: Any,
                       ref: tuple[Any, Any, Any], qfd: Any) -> Signals:
    """The :class:`Signals` of one sample of ``plant`` (a :class:`PlantModel`).

    For a closed chain the model velocities are dq' = rho(q') dq and
    dq'_d = rho(q'_d) dq_d; otherwise q, dq (and q_d, dq_d) stand for the
    free-system coordinates and ``qf``, ``qfd`` are ignored.
    """
    qd, dqd, ddqd = ref
    if plant.closed:
        rho = plant.robot.sym.rho
        return Signals(t, q, dq, qf, rho(qf) @ dq, z, qd, dqd, ddqd, qfd, rho(qfd) @ dqd)
    return Signals(t, q, dq, q, dq, z, qd, dqd, ddqd, qd, dqd)


def clip_input(u: Any, lim: np.ndarray | None) -> Any:
    """u clipped to [-lim, lim] entrywise (unchanged when ``lim`` is None)."""
    return u if lim is None else ca.fmin(ca.fmax(u, -ca.SX(lim)), ca.SX(lim))
