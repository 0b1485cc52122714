"""The variants of a design sweep: ``--vary KEY=SPEC`` items, their values and files.

A ``--vary`` item is ``KEY=SPEC``:

* KEY addresses one field of the task file (``domain.zeta1``, ``plan.f_i``,
  ``simulate.Kp``, ``domain.lower.1``) or of its robot file (``robot.`` and a
  path: ``robot.chain.left.link.link3.a``, ``robot.link.2.mass``,
  ``robot.closure.1.point_a.1``, ``robot.chain.right.base.position.1``). Each
  part of the path names a key of a table; in a list of tables (``[[link]]``,
  ``[[chain]]``, ``[[chain.link]]``) a part is a 1-based index or an entry's
  ``name``; in a list of numbers a 1-based index. The field must exist and hold
  a number, a boolean or a string (one element of a list, not the list).
* SPEC is a list (``0.3,0.5,0.7``: TOML values, a bare word is a string), a range
  ``START:STOP:N`` (N values from START to STOP inclusive) or a seeded random
  sample ``uniform(LOW,HIGH)*N`` / ``loguniform(LOW,HIGH)*N`` (seed from
  ``--seed``; each item draws from its own stream, so adding an item does not
  change another's values).

Several items make a grid (every combination, the first item varying slowest)
or, zipped, one variant per position (all items the same length).

:func:`plan_sweep` parses and checks everything before any variant runs: a bad
item raises :class:`robocert.errors.TaskFileError` naming ``--vary``, the item
and what is wrong. Each variant's inputs are an edited copy of the task file
(``robot = "robot.toml"``, the ``--set`` overrides and the task fields of the
variant applied) and of the robot file (its fields applied), as TOML text; the
variant id is the SHA-256 of those bytes (:func:`variant_digest`), so the same
sweep gives the same ids.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from robocert.errors import TaskFileError
from robocert.fields import load_toml
from robocert.pipeline.run import stages_of
from robocert.tasks import SECTIONS, load_task, parse_override

__all__ = ["VaryItem", "Variant", "SweepPlan", "parse_vary", "plan_sweep", "dump_toml",
           "variant_digest", "ID_LENGTH", "TASK_FILE", "ROBOT_FILE"]

#: Hex digits of the SHA-256 that name a variant's folder.
ID_LENGTH = 16
#: File names of a variant's inputs inside its folder.
TASK_FILE = "task.toml"
ROBOT_FILE = "robot.toml"

_RANDOM = re.compile(r"^(uniform|loguniform)\(\s*([^,()]+)\s*,\s*([^,()]+)\s*\)\s*\*\s*(\d+)$")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


@dataclass(frozen=True)
class VaryItem:
    """One parsed ``--vary`` item.

    Attributes:
        text: the item as given (for messages).
        key: the KEY part, e.g. ``"robot.link.1.mass"``.
        target: ``"robot"`` or ``"task"``.
        path: the parts of the path inside that file (task: section first).
        values: the values it takes, in order.
    """

    text: str
    key: str
    target: str
    path: tuple[str, ...]
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Variant:
    """One variant: its id, the values of the varied keys, its files' bytes."""

    id: str
    digest: str
    values: dict[str, Any]
    task_bytes: bytes
    robot_bytes: bytes
    robot_name: str = ROBOT_FILE


@dataclass
class SweepPlan:
    """Everything a sweep will run, checked.

    Attributes:
        task_path: the task file.
        items: the parsed ``--vary`` items.
        zipped: items zipped instead of a grid.
        seed: seed of the random samples.
        variants: the variants, in sweep order.
        stages: the stages the task has, in order.
        robot_kind: ``"serial"`` or ``"closed_chain"`` (from the robot file).
        overrides: the ``--set`` texts applied to every variant.
    """

    task_path: Path
    items: list[VaryItem]
    zipped: bool
    seed: int
    variants: list[Variant]
    stages: tuple[str, ...]
    robot_kind: str
    overrides: list[str] = field(default_factory=list)

    @property
    def keys(self) -> list[str]:
        """The varied keys, in the order given."""
        return [item.key for item in self.items]

    def describe(self) -> dict[str, Any]:
        """The sweep's definition as JSON-ready data."""
        return {"task": str(self.task_path), "vary": [i.text for i in self.items],
                "zip": self.zipped, "seed": self.seed, "set": list(self.overrides),
                "stages": list(self.stages), "robot_kind": self.robot_kind,
                "variants": [v.id for v in self.variants]}


# ------------------------------------------------------------------------------ specs


def _bad(item: str, key: str, reason: str) -> TaskFileError:
    return TaskFileError("--vary", item, key, reason)


def _number(text: str, item: str, key: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _bad(item, key, f"{what} {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise _bad(item, key, f"{what} {text.strip()!r} is not finite")
    return value


def _tidy(x: float) -> float:
    """A float with 12 significant digits (0.30000000000000004 -> 0.3)."""
    return float(f"{x:.12g}")


def _toml_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def _parse_spec(spec: str, item: str, key: str, seed: int, index: int) -> tuple[Any, ...]:
    """The values of SPEC (list, START:STOP:N or uniform(LOW,HIGH)*N)."""
    spec = spec.strip()
    if not spec:
        raise _bad(item, key, "no values after '='; give e.g. 0.3,0.5 or 0.25:0.35:11")
    found = _RANDOM.match(spec)
    if found:
        kind, lo_t, hi_t, n_t = found.groups()
        lo, hi = (_number(t, item, key, w) for t, w in ((lo_t, "LOW"), (hi_t, "HIGH")))
        n = int(n_t)
        if n < 1:
            raise _bad(item, key, f"{kind}(LOW,HIGH)*N needs N >= 1, got {n}")
        if not lo < hi:
            raise _bad(item, key, f"{kind}(LOW,HIGH) needs LOW < HIGH, got {lo_t}, {hi_t}")
        if kind == "loguniform" and lo <= 0:
            raise _bad(item, key, f"loguniform(LOW,HIGH) needs LOW > 0, got {lo_t}")
        rng = np.random.default_rng([seed, index])
        if kind == "uniform":
            draws = rng.uniform(lo, hi, n)
        else:
            draws = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
        return tuple(_tidy(float(x)) for x in draws)
    if "(" in spec or ")" in spec:
        raise _bad(item, key, f"{spec!r}: a random sample is uniform(LOW,HIGH)*N or "
                              "loguniform(LOW,HIGH)*N")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise _bad(item, key, f"range {spec!r}: expected START:STOP:N (inclusive, N values)")
        start = _number(parts[0], item, key, "START")
        stop = _number(parts[1], item, key, "STOP")
        try:
            n = int(parts[2])
        except ValueError:
            raise _bad(item, key, f"range {spec!r}: N {parts[2].strip()!r} is not a "
                                  "whole number") from None
        if n < 1 or (n == 1 and start != stop):
            raise _bad(item, key, f"range {spec!r}: N must be >= 2 (or 1 with START = STOP)")
        return tuple(_tidy(float(x)) for x in np.linspace(start, stop, n))
    values = []
    for part in spec.split(","):
        if not part.strip():
            raise _bad(item, key, f"list {spec!r} has an empty entry")
        values.append(_toml_value(part))
    return tuple(values)


# ------------------------------------------------------------------------------ keys


def _describe_list(node: list[Any]) -> str:
    names = [str(x["name"]) for x in node if isinstance(x, dict) and "name" in x]
    known = f"1..{len(node)}" + (f" or a name ({', '.join(names)})" if names else "")
    return known


def _walk(data: Any, path: tuple[str, ...], item: str, key: str,
          where: str) -> tuple[Any, Any]:
    """The container and the index/key of the field at ``path`` inside ``data``."""
    node = data
    done: list[str] = []
    for i, part in enumerate(path):
        last = i == len(path) - 1
        here = f"{'.'.join(done)} of {where}" if done else where
        if isinstance(node, dict):
            if part not in node:
                known = ", ".join(str(k) for k in node) or "none"
                raise _bad(item, key, f"{here} has no field {part!r} (it has: {known})")
            index: Any = part
        elif isinstance(node, list):
            index = None
            if re.fullmatch(r"\d+", part):
                pos = int(part)
                if not 1 <= pos <= len(node):
                    raise _bad(item, key, f"{here} has {len(node)} entries; {part} is not "
                                          f"one of {_describe_list(node)} (1-based)")
                index = pos - 1
            else:
                hits = [j for j, x in enumerate(node)
                        if isinstance(x, dict) and str(x.get("name")) == part]
                if len(hits) != 1:
                    what = "no" if not hits else "more than one"
                    raise _bad(item, key, f"{here} has {what} entry named {part!r} "
                                          f"(give {_describe_list(node)})")
                index = hits[0]
        else:
            raise _bad(item, key, f"{here} is a value, not a table or list; "
                                  f"drop {'.'.join(path[i:])!r}")
        if last:
            return node, index
        node = node[index]
        done.append(part)
    raise _bad(item, key, "no field given")  # pragma: no cover - path is never empty


def _check_type(old: Any, values: tuple[Any, ...], item: str, key: str) -> tuple[Any, ...]:
    """The values, checked against the type of the field they replace."""
    if isinstance(old, dict | list):
        what = "a table" if isinstance(old, dict) else f"a list of {len(old)}"
        hint = f"; address one entry, e.g. {key}.1" if isinstance(old, list) else ""
        raise _bad(item, key, f"the field is {what}, not a single value{hint}")
    out = []
    for v in values:
        if isinstance(old, bool) or isinstance(v, bool):
            ok = isinstance(old, bool) and isinstance(v, bool)
        elif isinstance(old, int | float):
            ok = isinstance(v, int | float)
        elif isinstance(old, str):
            ok = isinstance(v, str)
        else:
            ok = False
        if not ok:
            raise _bad(item, key, f"value {v!r} does not fit the field, which holds "
                                  f"{type(old).__name__} {old!r}")
        if isinstance(old, float) and not isinstance(v, bool):
            v = float(v)
        elif isinstance(old, int) and isinstance(v, float) and v.is_integer():
            v = int(v)
        out.append(v)
    return tuple(out)


def parse_vary(text: str, *, seed: int = 0, index: int = 0) -> tuple[str, str, tuple[Any, ...]]:
    """Split ``KEY=SPEC`` into (target, key, values); the key is checked against no file.

    Raises:
        TaskFileError: no ``=``, an empty key, an unknown first part or a bad SPEC.
    """
    if "=" not in text:
        raise _bad(text, "", "expected KEY=SPEC, e.g. domain.zeta1=0.3,0.5,0.7")
    key, spec = (s.strip() for s in text.split("=", 1))
    parts = key.split(".")
    if not key or any(not p.strip() for p in parts):
        raise _bad(text, key, "the key has an empty part; expected e.g. simulate.Kp or "
                              "robot.link.1.mass")
    if parts[0] == "robot":
        if len(parts) < 2:
            raise _bad(text, key, "robot. needs a field path, e.g. robot.link.1.mass")
        target = "robot"
    elif parts[0] in SECTIONS:
        if len(parts) < 2:
            raise _bad(text, key, f"[{parts[0]}] needs a field, e.g. {parts[0]}.KEY")
        target = "task"
    else:
        raise _bad(text, key, f"unknown first part {parts[0]!r} (known: robot, "
                              f"{', '.join(SECTIONS)})")
    return target, key, _parse_spec(spec, text, key, seed, index)


# ----------------------------------------------------------------------------- TOML out


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _toml_scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_scalar(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _dump_table(table: dict[str, Any], prefix: tuple[str, ...], lines: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, dict) and not _is_table_list(v):
            lines.append(f"{_toml_key(k)} = {_toml_scalar(v)}")
    for k, v in table.items():
        name = ".".join(_toml_key(p) for p in (*prefix, k))
        if isinstance(v, dict):
            lines.extend(["", f"[{name}]"])
            _dump_table(v, (*prefix, k), lines)
        elif _is_table_list(v):
            for entry in v:
                lines.extend(["", f"[[{name}]]"])
                _dump_table(entry, (*prefix, k), lines)


def dump_toml(data: dict[str, Any]) -> str:
    """``data`` as TOML text (deterministic; reads back equal with :mod:`tomllib`)."""
    lines: list[str] = []
    _dump_table(data, (), lines)
    text = "\n".join(lines).lstrip("\n") + "\n"
    if tomllib.loads(text) != data:  # pragma: no cover - a writer bug, not an input error
        raise ValueError("TOML writer did not reproduce its input")
    return text


def variant_digest(task_bytes: bytes, robot_bytes: bytes) -> str:
    """SHA-256 (hex) of a variant's inputs: the task file's bytes, then the robot file's."""
    h = hashlib.sha256()
    for part in (task_bytes, robot_bytes):
        h.update(len(part).to_bytes(8, "big"))
        h.update(part)
    return h.hexdigest()


# ------------------------------------------------------------------------------ plan


def _robot_kind(data: dict[str, Any]) -> str:
    return "closed_chain" if "chain" in data or data.get("kind") == "closed_chain" else "serial"


def _absolute_paths(task_data: dict[str, Any], robot_data: dict[str, Any] | None,
                    task_dir: Path, robot_dir: Path) -> None:
    """Paths inside the files made absolute, since the copies live elsewhere."""
    sim = task_data.get("simulate")
    if isinstance(sim, dict) and isinstance(sim.get("trajectory"), str):
        sim["trajectory"] = str((task_dir / sim["trajectory"]).resolve())
    if robot_data is not None and isinstance(robot_data.get("urdf"), str):
        robot_data["urdf"] = str((robot_dir / robot_data["urdf"]).resolve())


def _values_text(items: list[VaryItem], combo: tuple[Any, ...]) -> str:
    return ", ".join(f"{i.key}={v!r}" for i, v in zip(items, combo, strict=True))


def _combinations(items: list[VaryItem], zipped: bool) -> list[tuple[Any, ...]]:
    if not zipped:
        return list(itertools.product(*(item.values for item in items)))
    lengths = {item.text: len(item.values) for item in items}
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{t} has {n}" for t, n in lengths.items())
        raise _bad(items[0].text, items[0].key, f"--zip needs the same number of values in "
                                                f"every --vary item ({detail})")
    return list(zip(*(item.values for item in items), strict=True))


def plan_sweep(task_path: str | Path, vary: list[str], *, zipped: bool = False, seed: int = 0,
               overrides: list[str] | tuple[str, ...] = ()) -> SweepPlan:
    """Parse and check the sweep; build every variant's files (in memory).

    Raises:
        TaskFileError: a bad ``--vary`` item (naming it and what is wrong), a key that
            addresses no field of the task or robot file, a key given twice, values
            that repeat a variant, or a bad task file.
    """
    task_path = Path(task_path)
    if not vary:
        raise TaskFileError("--vary", "", "", "give at least one --vary KEY=SPEC")
    task = load_task(task_path, list(overrides))
    if task.path is None:
        raise TaskFileError(task_path, "", "", "a sweep needs a task file (robot = ... and "
                                               "stage sections), not a robot file")
    stages = stages_of(task)
    task_data = load_toml(task_path, TaskFileError)
    for text in overrides:
        section, key, value = parse_override(text)
        task_data.setdefault(section, {})[key] = value
    robot_path = Path(task.robot_path)
    robot_is_toml = robot_path.suffix.lower() == ".toml"
    robot_data = load_toml(robot_path, TaskFileError) if robot_is_toml else None
    _absolute_paths(task_data, robot_data, task_path.parent, robot_path.parent)
    items: list[VaryItem] = []
    seen: dict[str, str] = {}
    for index, text in enumerate(vary):
        target, key, values = parse_vary(text, seed=seed, index=index)
        parts = tuple(key.split("."))
        path = parts[1:] if target == "robot" else parts
        if target == "robot" and robot_data is None:
            raise _bad(text, key, f"the robot file {robot_path} is not TOML; only a TOML "
                                  "robot file's fields can be varied")
        if target == "task" and parts[0] not in task_data:
            raise _bad(text, key, f"the task {task_path} has no [{parts[0]}] section")
        data = robot_data if target == "robot" else task_data
        where = "the robot file" if target == "robot" else "the task"
        node, index_ = _walk(data, path, text, key, where)
        values = _check_type(node[index_], values, text, key)
        canonical = (target, id(node), index_)
        if str(canonical) in seen:
            raise _bad(text, key, f"addresses the same field as --vary {seen[str(canonical)]}")
        seen[str(canonical)] = text
        if not zipped and len(set(map(repr, values))) != len(values):
            raise _bad(text, key, "a value repeats; every value gives one variant")
        items.append(VaryItem(text, key, target, path, values))
    variants: list[Variant] = []
    ids: set[str] = set()
    robot_raw = robot_path.read_bytes()
    robot_name = ROBOT_FILE if robot_is_toml else f"robot{robot_path.suffix.lower()}"
    for combo in _combinations(items, zipped):
        tdata = copy.deepcopy(task_data)
        tdata["robot"] = robot_name
        rdata = copy.deepcopy(robot_data)
        for item, value in zip(items, combo, strict=True):
            data = rdata if item.target == "robot" else tdata
            node, index_ = _walk(data, item.path, item.text, item.key, "")
            node[index_] = value
        task_bytes = dump_toml(tdata).encode()
        robot_bytes = dump_toml(rdata).encode() if rdata is not None else robot_raw
        digest = variant_digest(task_bytes, robot_bytes)
        vid = digest[:ID_LENGTH]
        if vid in ids:
            raise _bad(" ".join(vary), "", f"two variants have the same values "
                                           f"({_values_text(items, combo)}); with --zip every "
                                           "position must differ in some item")
        ids.add(vid)
        variants.append(Variant(vid, digest, {i.key: v for i, v in zip(items, combo,
                                                                      strict=True)},
                                task_bytes, robot_bytes, robot_name))
    kind = _robot_kind(robot_data) if robot_data is not None else "serial"
    return SweepPlan(task_path, items, zipped, seed, variants, stages, kind, list(overrides))
