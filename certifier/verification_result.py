"""What a verification run found: the measured run, its checks and where it stands.

* :class:`Specification` - what a run must achieve (rad, s);
* :class:`Check` - one comparison of a measured value with a limit;
* :class:`RunMetrics` - the measurements of one run and the verdict on the
  specification (:func:`robocert.certifier.verification.metrics`);
* :class:`Verification` - the metrics with the controller, its certified
  condition and the settings of the run: ``to_dict()`` is simulation.json.

Every class has ``to_dict()`` (plain JSON values: arrays as lists, nan and inf
as None) and ``from_dict()``, which raises :class:`robocert.errors.CertificateError`
naming the field when a key is missing or has the wrong type.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from robocert.certifier.controllers import Guarantee
from robocert.dynamics.simulation_result import SimulationResult
from robocert.errors import CertificateError
from robocert.io import to_jsonable

__all__ = ["POST_RUN_SPEED", "Specification", "Check", "RunMetrics", "Verification"]

#: name of the check of eq. 5.23 on the simulated speed (kind ``guarantee``)
POST_RUN_SPEED = "eq. 5.23 after the run"


# ------------------------------------------------------------------ field readers
def _field(data: Any, key: str, where: str) -> Any:
    if not isinstance(data, dict):
        raise CertificateError(f"{where}: expected a table, got {type(data).__name__}")
    if key not in data:
        raise CertificateError(f"{where}: missing field '{key}'")
    return data[key]


def _number(data: Any, key: str, where: str, optional: bool = False) -> float | None:
    """A number; null reads as None when ``optional``, else as nan (JSON has no inf/nan)."""
    val = _field(data, key, where)
    if val is None:
        return None if optional else float("nan")
    if isinstance(val, bool) or not isinstance(val, int | float):
        raise CertificateError(f"{where}: field '{key}' must be a number"
                               f"{' or null' if optional else ''}, got {val!r}")
    return float(val)


def _integer(data: Any, key: str, where: str) -> int | None:
    val = _field(data, key, where)
    if val is not None and (isinstance(val, bool) or not isinstance(val, int)):
        raise CertificateError(f"{where}: field '{key}' must be an integer or null, got "
                               f"{val!r}")
    return val


def _vector(data: Any, key: str, where: str, optional: bool = False) -> np.ndarray | None:
    val = _field(data, key, where)
    if val is None and optional:
        return None
    if not isinstance(val, list) or not all(
            v is None or (isinstance(v, int | float) and not isinstance(v, bool)) for v in val):
        raise CertificateError(f"{where}: field '{key}' must be a list of numbers, got "
                               f"{val!r}")
    return np.asarray(val, dtype=float)


def _typed(data: Any, key: str, where: str, types: Any, what: str) -> Any:
    val = _field(data, key, where)
    if not isinstance(val, types):
        raise CertificateError(f"{where}: field '{key}' must be {what}, got {val!r}")
    return val


_OPT_BOOL = (bool, type(None))
_OPT_STR = (str, type(None))


# ------------------------------------------------------------------ specification
@dataclass
class Specification:
    """What a run must achieve (rad, s; None = not required).

    A run passes when it did not diverge, settled (``settling_time`` not None)
    and meets every stated bound.
    """

    settle_tol: float | None = None
    settling_time_max: float | None = None
    steady_state_error_max: float | None = None
    tracking_error_max: float | None = None
    sigma_error_max: float | None = None
    torque_max: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Every bound, None where not required."""
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: Any, where: str = "spec") -> Specification:
        """Rebuild from :meth:`to_dict` (every field must be present)."""
        return cls(**{f.name: _number(data, f.name, where, optional=True)
                      for f in fields(cls)})


# -------------------------------------------------------------------------- checks
@dataclass
class Check:
    """One check of a run: ``value`` compared with ``limit``.

    Attributes:
        value: the measured value (a number, a flag, or None when not measured).
        holds: whether the check passed.
        limit: the limit it was compared with (None: a yes/no check).
        kind: ``"guarantee"`` for a check of the certified condition on the run,
            which does not enter the verdict on the specification; None otherwise.
        condition: what a ``guarantee`` check compares, in words.
    """

    value: Any
    holds: bool
    limit: float | None = None
    kind: str | None = None
    condition: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """``value``, ``limit`` (when set), ``holds``, ``kind`` and ``condition`` (when set)."""
        out: dict[str, Any] = {"value": self.value}
        if self.limit is not None:
            out["limit"] = self.limit
        out["holds"] = self.holds
        if self.kind is not None:
            out["kind"] = self.kind
        if self.condition is not None:
            out["condition"] = self.condition
        return to_jsonable(out)

    @classmethod
    def from_dict(cls, data: Any, where: str = "check") -> Check:
        """Rebuild from :meth:`to_dict`."""
        value = _field(data, "value", where)
        holds = _typed(data, "holds", where, bool, "true or false")
        limit = _number(data, "limit", where, optional=True) if "limit" in data else None
        kind = _typed(data, "kind", where, str, "a string") if "kind" in data else None
        cond = (_typed(data, "condition", where, str, "a string") if "condition" in data
                else None)
        return cls(value, holds, limit, kind, cond)


# ------------------------------------------------------------------------- metrics
@dataclass
class RunMetrics:
    """The measurements of one run (rad, s) and the verdict on its specification.

    Attributes:
        t_end: the last recorded time.
        final_q, final_dq: q and qdot at ``t_end``; final_error: q_d - q there.
        max_tracking_error, rms_tracking_error: of ||q_d - q||_inf over the run.
        settle_band: the band of the settling time; settling_time: first time after
            which the error stays in it (None: it does not settle).
        steady_state_error: max ||q_d - q||_inf over the last 10 % of the run.
        torque_peak: max |u_i| per joint (None without inputs).
        max_sigma_error_before, max_sigma_error_after: max |.| of the passive sigma
            errors before / after the iterations (None for open chains).
        diverged, diverged_at, stop_reason: whether, when and why the run stopped early.
        checks: the checks by name, in the order they were made.
        verdict: ``"pass"`` when every check of the specification holds, else ``"fail"``.
    """

    t_end: float
    final_q: np.ndarray
    final_dq: np.ndarray
    final_error: np.ndarray
    max_tracking_error: float
    rms_tracking_error: float
    settle_band: float
    settling_time: float | None
    steady_state_error: float
    torque_peak: np.ndarray | None
    max_sigma_error_before: float | None
    max_sigma_error_after: float | None
    diverged: bool
    diverged_at: float | None
    stop_reason: str
    checks: dict[str, Check] = field(default_factory=dict)
    verdict: str = "fail"

    def to_dict(self) -> dict[str, Any]:
        """The measurement keys of simulation.json, then ``checks`` and ``verdict``."""
        return to_jsonable({
            "t_end": self.t_end,
            "final": {"q": self.final_q, "dq": self.final_dq},
            "final_error": self.final_error,
            "max_tracking_error": self.max_tracking_error,
            "rms_tracking_error": self.rms_tracking_error,
            "settle_band": self.settle_band,
            "settling_time": self.settling_time,
            "steady_state_error": self.steady_state_error,
            "torque_peak": self.torque_peak,
            "max_sigma_error_before": self.max_sigma_error_before,
            "max_sigma_error_after": self.max_sigma_error_after,
            "diverged": self.diverged,
            "diverged_at": self.diverged_at,
            "stop_reason": self.stop_reason,
            "checks": {k: c.to_dict() for k, c in self.checks.items()},
            "verdict": self.verdict,
        })

    @classmethod
    def from_dict(cls, data: Any, where: str = "simulation") -> RunMetrics:
        """Rebuild from :meth:`to_dict` (extra keys are ignored)."""
        final = _typed(data, "final", where, dict, "a table")
        checks = _typed(data, "checks", where, dict, "a table")
        return cls(
            t_end=_number(data, "t_end", where),
            final_q=_vector(final, "q", f"{where}: final"),
            final_dq=_vector(final, "dq", f"{where}: final"),
            final_error=_vector(data, "final_error", where),
            max_tracking_error=_number(data, "max_tracking_error", where),
            rms_tracking_error=_number(data, "rms_tracking_error", where),
            settle_band=_number(data, "settle_band", where),
            settling_time=_number(data, "settling_time", where, optional=True),
            steady_state_error=_number(data, "steady_state_error", where),
            torque_peak=_vector(data, "torque_peak", where, optional=True),
            max_sigma_error_before=_number(data, "max_sigma_error_before", where,
                                           optional=True),
            max_sigma_error_after=_number(data, "max_sigma_error_after", where,
                                          optional=True),
            diverged=_typed(data, "diverged", where, bool, "true or false"),
            diverged_at=_number(data, "diverged_at", where, optional=True),
            stop_reason=_typed(data, "stop_reason", where, str, "a string"),
            checks={str(k): Check.from_dict(c, f"{where}: checks.{k}")
                    for k, c in checks.items()},
            verdict=_typed(data, "verdict", where, str, "a string"),
        )


# -------------------------------------------------------------------- verification
@dataclass
class Verification:
    """One controller verified by simulation: the run measured, judged and placed with
    respect to the controller's certified condition.

    Attributes:
        metrics: the measurements, checks and verdict.
        controller: the law's name; title: the run's title; gains: the law's settings.
        guarantee: the certified condition checked before the run.
        within_guarantee: True when the condition holds (and every check of kind
            ``guarantee`` passed: the checks of the reference flown against the domain
            certificate before the run and the post-run check of eq. 5.23, if any),
            False when it fails (override) or such a check failed (its ``condition``
            says why), None when nothing certified was checked.
        override: the run was allowed although its condition fails.
        f_s: sampling frequency (Hz; None: analog); T_i, m: the real-time sigma
            schedule (closed chains; else None); integrator: the plant integrator.
        spec: the specification judged.
        seed_note: the seed's observation quoted in the report ("" for none).
        certificate: where the certificate used came from (None: none).
        plots: figure files written beside the result, when known.
        task: the task file the run was read from, when known.
        simulation: the time series (not part of :meth:`to_dict`).
    """

    metrics: RunMetrics
    controller: str
    title: str
    gains: dict[str, Any]
    guarantee: Guarantee
    within_guarantee: bool | None
    override: bool
    f_s: float | None
    T_i: float | None
    m: int | None
    integrator: str | None
    spec: Specification
    seed_note: str = ""
    certificate: str | None = None
    plots: list[str] | None = None
    task: str | None = None
    simulation: SimulationResult | None = field(default=None, repr=False, compare=False)

    @property
    def verdict(self) -> str:
        """``"pass"`` or ``"fail"`` on the specification."""
        return self.metrics.verdict

    @property
    def checks(self) -> dict[str, Check]:
        """The checks by name."""
        return self.metrics.checks

    def to_dict(self) -> dict[str, Any]:
        """The content of simulation.json (``plots`` and ``task`` only when known)."""
        out = self.metrics.to_dict()
        out.update(to_jsonable({
            "controller": self.controller, "title": self.title, "gains": self.gains,
            "guarantee": self.guarantee.to_dict(), "within_guarantee": self.within_guarantee,
            "override": self.override, "f_s": self.f_s, "T_i": self.T_i, "m": self.m,
            "integrator": self.integrator, "spec": self.spec.to_dict(),
            "seed_note": self.seed_note, "certificate": self.certificate,
        }))
        if self.plots is not None:
            out["plots"] = list(self.plots)
        if self.task is not None:
            out["task"] = self.task
        return out

    @classmethod
    def from_dict(cls, data: Any, where: str = "simulation") -> Verification:
        """Rebuild from :meth:`to_dict` (e.g. a parsed simulation.json); ``simulation``
        stays None (the time series are in simulation.npz).

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field).
        """
        metrics = RunMetrics.from_dict(data, where)
        plots = data.get("plots")
        if plots is not None and not (isinstance(plots, list)
                                      and all(isinstance(p, str) for p in plots)):
            raise CertificateError(f"{where}: field 'plots' must be a list of file names, "
                                   f"got {plots!r}")
        task = data.get("task")
        if task is not None and not isinstance(task, str):
            raise CertificateError(f"{where}: field 'task' must be a string, got {task!r}")
        return cls(
            metrics=metrics,
            controller=_typed(data, "controller", where, str, "a string"),
            title=_typed(data, "title", where, str, "a string"),
            gains=dict(_typed(data, "gains", where, dict, "a table")),
            guarantee=Guarantee.from_dict(_field(data, "guarantee", where),
                                          f"{where}: guarantee"),
            within_guarantee=_typed(data, "within_guarantee", where, _OPT_BOOL,
                                    "true, false or null"),
            override=_typed(data, "override", where, bool, "true or false"),
            f_s=_number(data, "f_s", where, optional=True),
            T_i=_number(data, "T_i", where, optional=True),
            m=_integer(data, "m", where),
            integrator=_typed(data, "integrator", where, _OPT_STR, "a string or null"),
            spec=Specification.from_dict(_field(data, "spec", where), f"{where}: spec"),
            seed_note=_typed(data, "seed_note", where, str, "a string"),
            certificate=_typed(data, "certificate", where, _OPT_STR, "a string or null"),
            plots=None if plots is None else list(plots),
            task=task,
        )
