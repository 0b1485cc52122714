"""Task files: a robot plus the settings of each stage, with ``--set`` overrides.

A task file is TOML::

    robot = "../robots/rpdr.toml"   # path relative to the task file

    [domain]                        # read by the domain certificate
    lower = [-30, 150, 95, -151]    # deg
    ...

    [plan]                          # read by the planner
    [simulate]                      # read by the simulator

Every ``robocert`` subcommand accepts either a robot file or a task file. A
robot file is recognised by its ``[[link]]`` / ``[[chain]]`` tables; it is
treated as a task with no sections. Overrides ``--set section.key=value`` take
a TOML value (``--set domain.qdot_max=3``, ``--set simulate.Kv=[0.65,0.6]``,
``--set simulate.controller=pd_gravity``); a bare word is read as a string.
Errors name the task file, or ``--set`` for an overridden field.

A stage reads only some sections (:data:`STAGE_READS`); an override of a section
the running stage does not read changes nothing, and
:meth:`Task.override_warnings` gives one line for each such override
(``--set simulate.Kp=3: the plan stage does not read [simulate]``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from robocert.errors import TaskFileError
from robocert.fields import FieldReader, load_toml

__all__ = ["Task", "load_task", "parse_override", "SECTIONS", "STAGE_READS"]

#: Stage sections a task file may hold.
SECTIONS = ("certify", "domain", "plan", "simulate")

#: The sections each stage reads: its own, and those of the earlier stages whose files
#: it computes when they are missing or checks against the task (their ``source`` block).
STAGE_READS: dict[str, tuple[str, ...]] = {
    "certify": ("certify", "domain"),
    "plan": ("certify", "domain", "plan"),
    "simulate": ("certify", "domain", "plan", "simulate"),
}


@dataclass
class Task:
    """A robot file and the (overridden) sections of a task.

    Attributes:
        robot_path: the robot description file.
        path: the task file, or None when the input was a robot file.
        sections: section name -> table, overrides applied.
        origins: section name -> {key: "--set"} for overridden keys.
        overrides: (section, text) of every ``--set section.key=value``, in order.
    """

    robot_path: Path
    path: Path | None = None
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)
    origins: dict[str, dict[str, str]] = field(default_factory=dict)
    overrides: list[tuple[str, str]] = field(default_factory=list)

    @property
    def source(self) -> str:
        """The file that sections come from, for messages."""
        return str(self.path if self.path is not None else self.robot_path)

    @property
    def name(self) -> str:
        return (self.path or self.robot_path).stem

    def has(self, section: str) -> bool:
        return section in self.sections

    def unused_overrides(self, sections_read: Iterable[str]) -> list[str]:
        """The ``--set`` texts (``"simulate.Kp=3"``) whose section is not in ``sections_read``."""
        read = set(sections_read)
        return [text for section, text in self.overrides if section not in read]

    def override_warnings(self, stage: str,
                          sections_read: Iterable[str] | None = None) -> list[str]:
        """One line per override the stage ignores: ``"--set simulate.Kp=3: the plan stage
        does not read [simulate]"`` (``sections_read``: default :data:`STAGE_READS`)."""
        read = set(STAGE_READS.get(stage, ()) if sections_read is None else sections_read)
        return [f"--set {text}: the {stage} stage does not read [{section}]"
                for section, text in self.overrides if section not in read]

    def reader(self, section: str) -> FieldReader:
        """A :class:`FieldReader` on ``[section]`` that names the right file in errors."""
        return FieldReader(self.source, f"[{section}]", self.sections.get(section, {}),
                           TaskFileError, self.origins.get(section, {}))


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``section.key=value`` into (section, key, value); value is TOML or a word."""
    if "=" not in text:
        raise TaskFileError("--set", text, "", "expected section.key=value")
    lhs, rhs = text.split("=", 1)
    lhs = lhs.strip()
    if lhs.count(".") != 1:
        raise TaskFileError("--set", text, lhs, "expected section.key=value (one dot)")
    section, key = (part.strip() for part in lhs.split("."))
    if section not in SECTIONS:
        raise TaskFileError("--set", text, section,
                            f"unknown section (known: {', '.join(SECTIONS)})")
    if not key:
        raise TaskFileError("--set", text, lhs, "empty key")
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()
    return section, key, value


def _is_robot_file(data: dict[str, Any]) -> bool:
    return "link" in data or "chain" in data or "kind" in data or "urdf" in data


def load_task(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Task:
    """Read a robot or task file and apply ``--set`` overrides.

    Raises:
        TaskFileError: unknown section or key type, missing robot, bad override.
        RobotFileError: the file is neither a readable robot nor a task file.
    """
    path = Path(path)
    data = {"urdf": str(path)} if path.suffix.lower() == ".urdf" else load_toml(path, TaskFileError)
    if _is_robot_file(data):
        task = Task(robot_path=path)
    else:
        if "robot" not in data:
            raise TaskFileError(path, "", "robot",
                                "missing: a task file names its robot file "
                                "(robot = \"../robots/x.toml\"); a robot file has [[link]] tables")
        if not isinstance(data["robot"], str):
            raise TaskFileError(path, "", "robot", f"expected a path string, got {data['robot']!r}")
        robot_path = (path.parent / data["robot"]).resolve()
        if not robot_path.is_file():
            raise TaskFileError(path, "", "robot", f"robot file {robot_path} not found")
        sections: dict[str, dict[str, Any]] = {}
        for key, val in data.items():
            if key in ("robot", "name", "description"):
                continue
            if key not in SECTIONS:
                raise TaskFileError(path, "", key,
                                    f"unknown section (known: {', '.join(SECTIONS)})")
            if not isinstance(val, dict):
                raise TaskFileError(path, "", key, "expected a [table]")
            sections[key] = dict(val)
        task = Task(robot_path=robot_path, path=path, sections=sections)
    for text in overrides:
        section, key, value = parse_override(text)
        task.sections.setdefault(section, {})[key] = value
        task.origins.setdefault(section, {})[key] = "--set"
        task.overrides.append((section, text.strip()))
    return task
