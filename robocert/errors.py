"""The one exception tree of robocert.

Every error raised on purpose by the toolkit derives from :class:`RobocertError`
and carries the offending data as attributes, so that callers (and the CLI,
which turns any :class:`RobocertError` into one line on stderr and exit code 2)
never need to parse messages.

    RobocertError
    ├── InputError                 a file or an override is wrong (file, item, field)
    │   ├── RobotFileError         robot description (TOML)
    │   ├── TaskFileError          task file or --set override
    │   └── StageFileError         a stage's output file is altered, incomplete or unreadable
    ├── ModelError                 a model cannot be built or evaluated as asked
    │   └── SigmaError             q' = sigma(q) not found (no assembly, singular)
    ├── OptimizationError          a solver did not converge where a value was needed
    ├── CertificateError           a certificate cannot be issued (witness attached)
    │   └── DomainRefusedError     D' holds a singularity or misses the manifold
    ├── IntervalError              interval enclosure of an expression failed
    │   └── UnsupportedOperationError  operation with no sound enclosure
    ├── PlanningError              a trajectory cannot be made to satisfy its limits
    │   ├── UnreachablePathError   a path point is outside the workspace
    │   ├── BranchSwitchError      the path needs a change of working / assembly mode
    │   ├── DomainExitError        the path leaves the certified box D'
    │   ├── InfeasibleDurationError  the requested duration is below the minimum time
    │   └── LimitViolationError    a limit fails on the continuous trajectory
    ├── ControllerGainError        gains violate the certified stability condition
    ├── SimulationError            the closed loop could not be integrated
    └── OutputError                an output folder cannot be written
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "RobocertError",
    "InputError",
    "RobotFileError",
    "TaskFileError",
    "StageFileError",
    "ModelError",
    "SigmaError",
    "OptimizationError",
    "CertificateError",
    "DomainRefusedError",
    "IntervalError",
    "UnsupportedOperationError",
    "PlanningError",
    "ControllerGainError",
    "SimulationError",
    "UnreachablePathError",
    "BranchSwitchError",
    "DomainExitError",
    "InfeasibleDurationError",
    "LimitViolationError",
    "OutputError",
]


class RobocertError(Exception):
    """Base class of every error robocert raises on purpose."""


class InputError(RobocertError):
    """Bad input: names the file, the item inside it and the field.

    Attributes:
        file: path of the offending file (or ``"--set"`` for a CLI override).
        item: the item inside the file, e.g. ``"link 2 (forearm)"``.
        field: the field of that item, e.g. ``"inertia"``.
        reason: what is wrong, in words.
    """

    def __init__(self, file: str | Path, item: str, field: str, reason: str) -> None:
        self.file = str(file)
        self.item = item
        self.field = field
        self.reason = reason
        parts = [self.file]
        if item:
            parts.append(item)
        if field:
            parts.append(f"field '{field}'")
        super().__init__(": ".join(parts) + f": {reason}")


class RobotFileError(InputError):
    """A robot description file is invalid."""


class TaskFileError(InputError):
    """A task file, or a ``--set section.key=value`` override, is invalid."""


class StageFileError(InputError):
    """A file an earlier stage wrote (certificate.json, plan.json, ...) cannot be used.

    It is missing its digest, does not match it or the folder's manifest (changed,
    replaced or left half-moved by an interrupted stage), is not a UTF-8 JSON
    object, or a field has the wrong type. ``file`` names the file, ``field``
    the dotted field when one is wrong.
    """


class ModelError(RobocertError):
    """A model cannot be built or evaluated as requested."""


class SigmaError(ModelError):
    """The parameterisation q' = sigma(q) could not be computed.

    Attributes:
        q: the actuated coordinates asked for (radians / metres).
        residual: norm of phi(q') at the last iterate.
    """

    def __init__(self, message: str, q: Any = None, residual: float | None = None) -> None:
        self.q = q
        self.residual = residual
        super().__init__(message)


class OptimizationError(RobocertError):
    """A nonlinear program did not converge where a value was required.

    Attributes:
        quantity: what was being computed (e.g. ``"c1"``).
        status: the solver's return status.
    """

    def __init__(self, quantity: str, status: str, message: str = "") -> None:
        self.quantity = quantity
        self.status = status
        super().__init__(message or f"optimisation for {quantity} failed: {status}")


class CertificateError(RobocertError):
    """A certificate cannot be issued.

    Attributes:
        witness: the point that shows why (radians / metres), when there is one.
    """

    def __init__(self, message: str, witness: Any = None) -> None:
        self.witness = witness
        super().__init__(message)


class DomainRefusedError(CertificateError):
    """D' contains a singular configuration of the manifold, or none of it."""


class IntervalError(RobocertError):
    """An interval enclosure could not be computed."""


class UnsupportedOperationError(IntervalError):
    """A CasADi operation has no sound interval enclosure implemented.

    Attributes:
        operation: the CasADi operation name (e.g. ``"OP_ERF"``).
    """

    def __init__(self, operation: str) -> None:
        self.operation = operation
        super().__init__(
            f"no sound interval enclosure for CasADi operation {operation}; "
            "the expression cannot be bounded"
        )


class PlanningError(RobocertError):
    """A trajectory could not be made to satisfy a constraint.

    Attributes:
        constraint: which constraint fails (e.g. ``"qdot_norm"``).
        where: time (s) or path parameter at which it fails worst.
        excess: by how much it is exceeded, in the constraint's units.
    """

    def __init__(self, message: str, constraint: str = "", where: Any = None,
                 excess: float | None = None) -> None:
        self.constraint = constraint
        self.where = where
        self.excess = excess
        super().__init__(message)


class ControllerGainError(RobocertError):
    """Controller gains violate the condition that guarantees stability.

    Attributes:
        condition: the condition in words/maths, e.g. ``"Kp > beta (Theorem 4.1)"``.
        values: the numbers that were compared.
    """

    def __init__(self, condition: str, values: dict[str, Any], message: str = "") -> None:
        self.condition = condition
        self.values = values
        nums = ", ".join(f"{k}={v}" for k, v in values.items())
        super().__init__(message or f"gains violate {condition}: {nums}")


class SimulationError(RobocertError):
    """The closed-loop simulation failed."""


class OutputError(RobocertError):
    """An output folder cannot be created or written.

    Attributes:
        path: the folder asked for.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        super().__init__(f"{path}: cannot write the outputs here: {reason}")


class UnreachablePathError(PlanningError):
    """A path point has no configuration of the robot (outside the workspace)."""


class BranchSwitchError(PlanningError):
    """Following the path would need a change of working or assembly mode (a singularity)."""


class DomainExitError(PlanningError):
    """The path leaves the certified domain D' (``where``: time, ``excess``: rad or m)."""


class InfeasibleDurationError(PlanningError):
    """The requested duration is shorter than the minimum time the limits allow."""


class LimitViolationError(PlanningError):
    """A velocity, acceleration or torque limit fails on the continuous trajectory."""
