"""Budgets: the size of a run, estimated before it starts, and the limits it must keep.

A stage that would allocate or compute in proportion to a setting (a sample
period, a grid, a simulated time span) first estimates how many items the run
makes and how many bytes they take, and refuses a run above its limit with an
:class:`~robocert.errors.InputError` (a :class:`~robocert.errors.TaskFileError`
for a task file) that names the file, the section and the field, the estimate
and the limit, instead of growing until the machine runs out of memory or
running silently for hours.

Limits, their defaults and the keys that change them:

* ``[plan] max_samples`` (default 2e6, :data:`PLAN_MAX_SAMPLES`): samples of the
  written trajectory, at most floor(duration / sample_period) + 2 per leg;
* ``[plan] max_dense_samples`` (default 1e6, :data:`PLAN_MAX_DENSE_SAMPLES`): dense
  verification samples, (gridpoints + spline knots) x subdivisions + 1 per leg, all
  legs together; also the inverse-kinematics samples of an end-effector path
  (ik_samples, or one per 2 mm of arc), each of which becomes a spline knot;
* ``[simulate] max_steps`` (default 2e6, :data:`SIMULATE_MAX_STEPS`): controller
  samples ceil(t_end f_s) of a sampled controller, or outputs ceil(t_end / record_dt)
  of an analog one;
* the covering of a closed chain's manifold (default 2e6 Newton solves,
  :data:`DOMAIN_MAX_SOLVES`): grid^n points x 3^(n' - n) starts for ``[domain] grid``;
  only the environment variable raises it;
* the symbolic model of a serial robot file (default 120 s,
  :data:`SERIAL_BUILD_SECONDS`): its estimated build time 15 s (n / 12)^4 for n
  links; above 10 s (:data:`SERIAL_WARN_SECONDS`) a warning; only the environment
  variable raises it.

A limit given in its section is used as given. The environment variable
``ROBOCERT_BUDGET_SCALE`` (a number > 0, default 1) multiplies every default
limit: ``ROBOCERT_BUDGET_SCALE=10`` allows ten times larger runs everywhere,
``0.1`` a tenth. Byte counts are estimates of the arrays held at once while
the run's results are built (float64 entries), so the actual peak may differ
by a small factor; the counts of items are exact or close upper bounds.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robocert.errors import InputError, RobotFileError
from robocert.fields import load_toml

__all__ = [
    "ENV_SCALE",
    "PLAN_MAX_SAMPLES",
    "PLAN_MAX_DENSE_SAMPLES",
    "SIMULATE_MAX_STEPS",
    "DOMAIN_MAX_SOLVES",
    "SERIAL_BUILD_SECONDS",
    "SERIAL_WARN_SECONDS",
    "Limit",
    "budget_scale",
    "byte_text",
    "read_limit",
    "number_text",
    "count_text",
    "responsible_field",
    "default_limit",
    "trajectory_bytes_per_sample",
    "dense_bytes_per_sample",
    "simulation_steps",
    "simulation_bytes_per_step",
    "simulation_limit",
    "SimulationEstimate",
    "simulation_estimate",
    "check_simulation",
    "serial_build_seconds",
    "check_serial_model",
    "check_robot_file",
]

#: Environment variable whose value (a number > 0) multiplies every default limit.
ENV_SCALE = "ROBOCERT_BUDGET_SCALE"
#: Most samples of a planned trajectory (all legs), before ROBOCERT_BUDGET_SCALE.
PLAN_MAX_SAMPLES = 2_000_000
#: Most dense verification samples of a plan (all legs), before ROBOCERT_BUDGET_SCALE.
PLAN_MAX_DENSE_SAMPLES = 1_000_000
#: Most controller samples (or analog outputs) of a simulation, before ROBOCERT_BUDGET_SCALE.
SIMULATE_MAX_STEPS = 2_000_000
#: Most Newton solves of the covering of a closed chain's manifold in D' ([domain] grid:
#: grid^n points x 3^(n' - n) starts), before ROBOCERT_BUDGET_SCALE.
DOMAIN_MAX_SOLVES = 2_000_000
#: Longest estimated build of a serial robot's symbolic model (s), before the scale.
SERIAL_BUILD_SECONDS = 120.0
#: Estimated build time (s) above which a serial robot's model gets a warning.
SERIAL_WARN_SECONDS = 10.0
#: Build time of a 12-link serial model (s) and the power of n it grows with: measured
#: 0.56 s, 2.4 s, 7.1 s, 15 s for 6, 8, 10, 12 links (symbolic model, no C compilation).
_SERIAL_SECONDS_12, _SERIAL_POWER = 15.0, 4.0


def budget_scale() -> float:
    """The factor ``ROBOCERT_BUDGET_SCALE`` applies to the default limits (1 when unset).

    Raises:
        InputError: the variable is set but is not a finite number > 0.
    """
    raw = os.environ.get(ENV_SCALE, "").strip()
    if not raw:
        return 1.0
    try:
        val = float(raw)
    except ValueError:
        val = math.nan
    if not (math.isfinite(val) and val > 0.0):
        raise InputError(f"environment variable {ENV_SCALE}", "", "",
                         f"expected a number > 0 (a factor on the default limits), got {raw!r}")
    return val


def byte_text(n_bytes: float) -> str:
    """``2.4e10`` -> ``"24 GB"``, ``3e5`` -> ``"300 kB"``, ``2.5e9`` -> ``"2.5 GB"``
    (decimal units; TB for anything larger)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= size:
            val = n_bytes / size
            return f"{val:.0f} {unit}" if val >= 10.0 else f"{val:.1f} {unit}"
    return f"{n_bytes:.0f} B"


def count_text(x: float) -> str:
    """``5e8`` -> ``"5.0e8"``, ``2000`` -> ``"2.0e3"``."""
    return f"{x:.1e}".replace("e+0", "e").replace("e+", "e")


def number_text(x: float) -> str:
    """``2e6`` -> ``"2e6"``, ``2500000`` -> ``"2.5e6"``, ``1e-09`` -> ``"1e-9"``,
    ``400`` -> ``"400"``."""
    return f"{x:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


@dataclass(frozen=True)
class Limit:
    """The most items a run may make, and where it is set (for the refusal's message).

    Attributes:
        value: the limit (items).
        key: the key that sets it, e.g. ``"max_samples"``.
        file: the file the fields come from (the task file), or the function's name.
        item: the table, e.g. ``"[plan]"`` (``""`` for a function's arguments).
        origins: per-field file names (``"--set"`` for overridden fields).
        error: the :class:`~robocert.errors.InputError` subclass raised.
        hint: how to raise the limit, in words.
    """

    value: float
    key: str
    file: str = "<arguments>"
    item: str = ""
    origins: Mapping[str, str] = field(default_factory=dict)
    error: type[InputError] = InputError
    hint: str = ""

    def exceeded(self, count: float) -> bool:
        """True when ``count`` items are more than the limit."""
        return count > self.value

    def check(self, count: float, fld: str, setting: str, what: str,
              bytes_each: float = 0.0, extra: str = "") -> None:
        """Refuse ``count`` items above the limit, naming ``fld`` and the estimate.

        Args:
            count: the number of items the run would make.
            fld: the field held responsible (named in the error).
            setting: the values that give ``count``, e.g. ``"1e-09 s"``.
            what: the items, plural (``"samples"``).
            bytes_each: estimated bytes per item (0: no memory estimate).
            extra: more of the estimate, e.g. ``", 2.0e9 model evaluations"``.

        Raises:
            InputError (the limit's ``error`` class): ``count`` > the limit.
        """
        if not self.exceeded(count):
            return
        size = f" (about {byte_text(count * bytes_each)}{extra})" if bytes_each else (
            f" ({extra.lstrip(', ')})" if extra else "")
        raise self.error(self.origins.get(fld, self.file), self.item, fld,
                         f"{setting} gives {count_text(count)} {what}{size}; the limit is "
                         f"{number_text(self.value)} {what} ({self.hint})")


def _hint(item: str, key: str) -> str:
    where = f"set {item} {key}" if item else f"pass {key}="
    return f"{where} to raise it, or the environment variable {ENV_SCALE}"


def default_limit(key: str, default: float, file: str = "<arguments>") -> Limit:
    """The default limit ``default`` x :func:`budget_scale` for a function's arguments."""
    return Limit(default * budget_scale(), key, file, "", {}, InputError, _hint("", key))


def read_limit(reader: Any, key: str, default: float) -> Limit:
    """The limit ``key`` of a section (a number > 0), else ``default`` x :func:`budget_scale`.

    Args:
        reader: a :class:`robocert.fields.FieldReader` on the section.
        key: the key, e.g. ``"max_samples"``.
        default: the default limit before the scale.

    Raises:
        TaskFileError (the reader's error class): the key is not a number > 0, or the
            environment variable is not a number > 0.
    """
    value = (reader.number(key, positive=True) if reader.has(key)
             else default * budget_scale())
    return Limit(value, key, reader.file, reader.item, dict(reader.origins), reader.error,
                 _hint(reader.item, key))


def responsible_field(origins: Mapping[str, str], fields: tuple[str, ...]) -> str:
    """The field to blame among ``fields``: the first one set by ``--set``, else the first."""
    return next((f for f in fields if origins.get(f) == "--set"), fields[0])


# ------------------------------------------------------------------------------ plan
def trajectory_bytes_per_sample(n: int, n_full: int) -> int:
    """Bytes per sample of a planned trajectory while it is made: t, s, sdot, sddot, q and
    its two path derivatives, qdot, qddot and the path's torque terms (8 n), q', its two
    derivatives and qdot' (4 n'), det psi, ||phi||, the end effector (3) (float64)."""
    return 8 * (10 + 8 * n + 4 * n_full)


def dense_bytes_per_sample(n: int, n_full: int) -> int:
    """Bytes per dense verification sample: the samples (as a trajectory) plus the
    per-piece bounds of the checks (about 12 n more entries)."""
    return trajectory_bytes_per_sample(n, n_full) + 8 * 12 * n


# ------------------------------------------------------------------------ simulation
def simulation_steps(t_end: float, f_s: float | None, record_dt: float) -> float:
    """Controller samples ceil(t_end f_s), or for an analog controller (``f_s`` None)
    outputs ceil(t_end / record_dt) (a float: it may be far beyond any integer type)."""
    per = t_end * f_s if f_s is not None else t_end / record_dt
    return float(math.ceil(per - 1e-9)) if per < 1e15 else per


def simulation_bytes_per_step(n_states: int) -> int:
    """Bytes per recorded step of a simulation with a plant state of ``n_states``
    entries: the loop's state, inputs and records and the result's arrays (float64)."""
    return 8 * (12 * n_states + 4)


def _evaluations(steps: float, integrator: str, substeps: int) -> str:
    if integrator == "rk":
        return f", {count_text(4.0 * substeps * steps)} model evaluations"
    return f", at least {count_text(steps)} model evaluations"


def simulation_limit(max_steps: float | None = None) -> float:
    """``max_steps``, or :data:`SIMULATE_MAX_STEPS` x :func:`budget_scale` when None."""
    return float(max_steps) if max_steps is not None else SIMULATE_MAX_STEPS * budget_scale()


@dataclass(frozen=True)
class SimulationEstimate:
    """The size of a simulation: steps, what they are, and the text of the estimate.

    Attributes:
        steps: controller samples (sampled controller) or outputs (analog).
        what: ``"controller samples"`` or ``"outputs"``.
        rate: the field that sets the step, ``"f_s"`` or ``"record_dt"``.
        setting: the values, e.g. ``"t_end = 100 s at f_s = 1e9 Hz"``.
        bytes_each: estimated bytes per step.
        evaluations: the count of model evaluations, e.g. ``", 4.0e8 model evaluations"``.
    """

    steps: float
    what: str
    rate: str
    setting: str
    bytes_each: int
    evaluations: str

    def text(self) -> str:
        """``"t_end = 100 s at f_s = 1e9 Hz gives 1.0e11 controller samples (about
        ...)"``."""
        return (f"{self.setting} gives {count_text(self.steps)} {self.what} (about "
                f"{byte_text(self.steps * self.bytes_each)}{self.evaluations})")


def simulation_estimate(t_end: float, f_s: float | None, record_dt: float, n_states: int,
                        integrator: str = "cvodes", substeps: int = 4) -> SimulationEstimate:
    """The steps of a simulation and their cost (see :class:`SimulationEstimate`).

    Args:
        t_end: simulated time (s); f_s: sampling frequency (Hz), None for an analog
            controller; record_dt: output interval of an analog controller (s).
        n_states: entries of the loop's state (plant and controller).
        integrator, substeps: ``"rk"`` makes 4 model evaluations per substep, one
            substep being 1 / substeps of a step; ``"cvodes"`` at least one per step.
    """
    steps = simulation_steps(t_end, f_s, record_dt)
    if f_s is not None:
        rate, what = "f_s", "controller samples"
        setting = f"t_end = {number_text(t_end)} s at f_s = {number_text(f_s)} Hz"
    else:
        rate, what = "record_dt", "outputs"
        setting = (f"t_end = {number_text(t_end)} s every record_dt = "
                   f"{number_text(record_dt)} s")
    return SimulationEstimate(steps, what, rate, setting, simulation_bytes_per_step(n_states),
                              _evaluations(steps, integrator, substeps))


def check_simulation(reader: Any, t_end: float, f_s: float | None, record_dt: float,
                     n_states: int, integrator: str = "cvodes", substeps: int = 4) -> float:
    """Refuse a simulation of the [simulate] section above its budget; return the limit.

    Args:
        reader: a :class:`robocert.fields.FieldReader` on ``[simulate]`` (its
            ``max_steps`` key, a number > 0, sets the limit).
        t_end, f_s, record_dt, n_states, integrator, substeps: as for
            :func:`simulation_estimate`.

    Returns:
        The limit (steps), to be passed on as ``simulate(..., max_steps=...)``.

    Raises:
        TaskFileError (the reader's error class): t_end f_s (or t_end / record_dt)
            exceeds the limit; the field named is the one set by ``--set`` among the
            rate (f_s or record_dt) and t_end, else the rate.
    """
    limit = read_limit(reader, "max_steps", SIMULATE_MAX_STEPS)
    est = simulation_estimate(t_end, f_s, record_dt, n_states, integrator, substeps)
    fld = responsible_field(limit.origins, (est.rate, "t_end"))
    limit.check(est.steps, fld, est.setting, est.what, est.bytes_each, est.evaluations)
    return limit.value


# ----------------------------------------------------------------------- robot models
def serial_build_seconds(n_links: int) -> float:
    """Estimated time to build the symbolic model of an ``n_links`` serial robot (s):
    15 s (n / 12)^4 (the Christoffel symbols and the mass matrix derivatives grow
    about as n^4; measured 0.56 s, 2.4 s, 7.1 s and 15 s for 6, 8, 10 and 12 links)."""
    return _SERIAL_SECONDS_12 * (n_links / 12.0) ** _SERIAL_POWER


def check_serial_model(n_links: int, source: str | Path) -> str | None:
    """Refuse a serial robot whose symbolic model would take too long to build.

    Returns:
        A warning (one line, naming the file) when the estimated build time is over
        :data:`SERIAL_WARN_SECONDS`, else None.

    Raises:
        RobotFileError: the estimate is over :data:`SERIAL_BUILD_SECONDS` x
            :func:`budget_scale`.
    """
    est = serial_build_seconds(n_links)
    limit = SERIAL_BUILD_SECONDS * budget_scale()
    if est > limit:
        raise RobotFileError(source, "", "link",
                             f"{n_links} links: building the symbolic model would take about "
                             f"{est:.0f} s (estimated 15 s x (n / 12)^4); the limit is "
                             f"{limit:.0f} s (set the environment variable {ENV_SCALE} to "
                             "raise it)")
    if est > SERIAL_WARN_SECONDS:
        return (f"{source}: {n_links} links: building the symbolic model takes about "
                f"{est:.0f} s")
    return None


def check_robot_file(path: str | Path) -> str | None:
    """:func:`check_serial_model` for a robot file's ``[[link]]`` tables (TOML serial
    robots; other files, and files that cannot be read, pass: loading reports those).

    Returns:
        The warning of :func:`check_serial_model`, or None.

    Raises:
        RobotFileError: the model is over its budget.
    """
    path = Path(path)
    if path.suffix.lower() != ".toml":
        return None
    try:
        data = load_toml(path, RobotFileError)
    except RobotFileError:
        return None
    links = data.get("link")
    if data.get("kind", "serial") != "serial" or "urdf" in data or not isinstance(links, list):
        return None
    return check_serial_model(len(links), path)

