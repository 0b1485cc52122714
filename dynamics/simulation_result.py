"""The time series of one closed-loop run, with its dict and .npz forms.

:meth:`SimulationResult.to_dict` gives plain JSON values (arrays as nested
lists, nan and inf as None); :meth:`SimulationResult.from_dict` rebuilds the
result. :meth:`SimulationResult.save` writes the arrays to an .npz file with
the run's settings as a JSON string ``info``; :meth:`SimulationResult.load`
reads it back.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robocert.errors import CertificateError
from robocert.io import to_jsonable

__all__ = ["SimulationResult", "ARRAY_FIELDS"]

#: the array fields, in the order they are written
ARRAY_FIELDS = ("t", "q", "dq", "q_full", "q_d", "dq_d", "ddq_d", "z", "t_u", "u", "q_meas",
                "dq_meas", "qf_hat", "sigma_initiated", "sigma_error_before",
                "sigma_error_after", "sigma_residual")
_ONE_D = ("t", "t_u", "sigma_initiated", "sigma_residual")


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
        """The last recorded time (s)."""
        return float(self.t[-1])

    def info(self) -> dict[str, Any]:
        """The non-array part: how the run ended and its settings (plain JSON values)."""
        return to_jsonable({"diverged": self.diverged, "diverged_at": self.diverged_at,
                            "message": self.message, "meta": self.meta})

    def to_dict(self) -> dict[str, Any]:
        """Every array (nested lists) and :meth:`info`, as plain JSON values."""
        out = {k: to_jsonable(np.asarray(getattr(self, k))) for k in ARRAY_FIELDS}
        out.update(self.info())
        return out

    @classmethod
    def from_dict(cls, data: Any) -> SimulationResult:
        """Rebuild a result from :meth:`to_dict` (None in an array reads as nan).

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field).
        """
        if not isinstance(data, dict):
            raise CertificateError(f"simulation result: expected a table, got "
                                   f"{type(data).__name__}")
        arrays = {k: _array(data, k) for k in ARRAY_FIELDS}
        for key in ("diverged", "diverged_at", "message", "meta"):
            if key not in data:
                raise CertificateError(f"simulation result: missing field '{key}'")
        if not isinstance(data["diverged"], bool):
            raise CertificateError("simulation result: field 'diverged' must be true or false")
        at = data["diverged_at"]
        if at is not None and (isinstance(at, bool) or not isinstance(at, int | float)):
            raise CertificateError("simulation result: field 'diverged_at' must be a number "
                                   "or null")
        if not isinstance(data["message"], str):
            raise CertificateError("simulation result: field 'message' must be a string")
        if not isinstance(data["meta"], dict):
            raise CertificateError("simulation result: field 'meta' must be a table")
        return cls(**arrays, diverged=data["diverged"],
                   diverged_at=None if at is None else float(at), message=data["message"],
                   meta=dict(data["meta"]))

    def save(self, path: str | Path) -> Path:
        """Write every array and the metadata (as JSON) to an .npz file."""
        path = Path(path)
        arrays = {k: np.asarray(getattr(self, k)) for k in ARRAY_FIELDS}
        np.savez_compressed(path, **arrays, info=np.array(json.dumps(self.info())))
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a file written by :meth:`save`."""
        with np.load(path) as data:
            arrays = {k: data[k] for k in ARRAY_FIELDS}
            info = json.loads(str(data["info"]))
        return cls(**arrays, diverged=info["diverged"], diverged_at=info["diverged_at"],
                   message=info["message"], meta=info["meta"])


def _array(data: dict[str, Any], key: str) -> np.ndarray:
    """Field ``key`` of a result dict as an array (bool for ``sigma_initiated``)."""
    if key not in data:
        raise CertificateError(f"simulation result: missing field '{key}'")
    val = data[key]
    if not isinstance(val, list):
        raise CertificateError(f"simulation result: field '{key}' must be a list, got "
                               f"{type(val).__name__}")
    try:
        if key == "sigma_initiated":
            arr = np.asarray(val, dtype=bool)
        else:
            arr = np.asarray(val, dtype=float)
    except (TypeError, ValueError):
        raise CertificateError(f"simulation result: field '{key}' must hold numbers") from None
    ndim = 1 if key in _ONE_D else 2
    if arr.size == 0:
        return arr.reshape((0,) * ndim) if arr.ndim != ndim else arr
    if arr.ndim != ndim:
        raise CertificateError(f"simulation result: field '{key}' must be a "
                               f"{ndim}-dimensional array, got {arr.ndim} dimensions")
    return arr
