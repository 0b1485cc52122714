"""The seeds' printed numbers, as data joined to results when a report is rendered.

``seeds.toml`` beside this module lists every number the two theses print that
robocert recomputes: the seed, its section and equation, the quantity, the
printed value, and our explanation of any difference. A ``[[case]]`` says when
a result is the seed's own case (its robot name and the settings that must be
equal, such as the domain box of section 5.7); a ``[[value]]`` belongs to one
case. Library code never asks whether its input is a seed's case: only the
report does, by :func:`matching_cases` on a result's ``to_dict()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.resources import files
from typing import Any

import tomllib

__all__ = ["SeedCase", "SeedValue", "load_seeds", "matching_cases", "values_for", "lookup"]


@dataclass(frozen=True)
class SeedValue:
    """One printed number: ``printed`` as in the seed, ``explanation`` of our difference."""

    key: str
    case: str
    seed: str
    section: str
    quantity: str
    printed: Any
    equation: str = ""
    unit: str = ""
    explanation: str = ""


@dataclass(frozen=True)
class SeedCase:
    """A seed's case: a result matches when ``robot`` and every ``when`` entry agree.

    ``when`` maps a dotted path into the result's ``to_dict()`` to the value it
    must have (numbers and lists of numbers compared with relative tolerance
    ``rtol``).
    """

    id: str
    seed: str
    section: str
    robot: str
    description: str = ""
    when: dict[str, Any] = field(default_factory=dict)
    rtol: float = 1e-9


def _read() -> tuple[tuple[SeedCase, ...], tuple[SeedValue, ...]]:
    data = tomllib.loads(files("robocert.report").joinpath("seeds.toml").read_text("utf-8"))
    cases = tuple(SeedCase(**c) for c in data.get("case", []))
    ids = {c.id for c in cases}
    values = tuple(SeedValue(**v) for v in data.get("value", []))
    for v in values:
        if v.case not in ids:
            raise ValueError(f"seeds.toml: value {v.key!r} names unknown case {v.case!r}")
    keys = [v.key for v in values]
    if len(set(keys)) != len(keys):
        raise ValueError("seeds.toml: value keys must be unique")
    return cases, values


@lru_cache(maxsize=1)
def load_seeds() -> tuple[tuple[SeedCase, ...], tuple[SeedValue, ...]]:
    """All cases and values of ``seeds.toml`` (read once)."""
    return _read()


def _get(doc: Any, path: str) -> Any:
    for part in path.split("."):
        if isinstance(doc, dict) and part in doc:
            doc = doc[part]
        else:
            return None
    return doc


def _equal(have: Any, want: Any, rtol: float) -> bool:
    if isinstance(want, list):
        return (isinstance(have, list | tuple) and len(have) == len(want)
                and all(_equal(h, w, rtol) for h, w in zip(have, want, strict=True)))
    if isinstance(want, bool) or isinstance(want, str):
        return bool(have == want)
    if isinstance(want, int | float) and isinstance(have, int | float):
        return math.isclose(float(have), float(want), rel_tol=rtol, abs_tol=rtol)
    return bool(have == want)


def matching_cases(result: dict[str, Any], robot: str) -> list[SeedCase]:
    """The seed cases whose robot is ``robot`` and whose settings ``result`` has."""
    cases, _ = load_seeds()
    return [c for c in cases if c.robot == robot
            and all(_equal(_get(result, k), v, c.rtol) for k, v in c.when.items())]


def values_for(case: str) -> list[SeedValue]:
    """The printed values of one case, in file order."""
    return [v for v in load_seeds()[1] if v.case == case]


def lookup(key: str) -> SeedValue:
    """One printed value by its key."""
    for v in load_seeds()[1]:
        if v.key == key:
            return v
    raise KeyError(key)
