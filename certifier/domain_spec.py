"""What a domain certificate is asked for: the box D' and the settings of section 5.5.

:class:`DomainSpec` is built from Python (keyword arguments, radians / metres) or from
the ``[domain]`` section of a task file (:meth:`DomainSpec.from_reader`,
:meth:`DomainSpec.from_task`; degrees for revolute coordinates, metres for prismatic
ones). :class:`Box` is the box itself.

Keys of ``[domain]`` (:data:`DOMAIN_KEYS`)::

    lower, upper   the box D' on q' (deg for revolute, m for prismatic), required
    e              tolerance of the iteration (eq. 5.24), rad, required
    zeta1          contraction factor, 0 < zeta1 < 1 (default 0.5)
    qdot_max | Ti  bound on ||qdot|| (rad/s) or the initiation period (s): exactly one
    prove          run the interval branch and bound for c1 and the b_ij (default true)
    starts         IPOPT starts per maximum (default 8)
    seed           seed of the random starts (default 0)
    grid           grid points per actuated coordinate of the covering (default 41)
    gap            relative gap at which the proof of c1 stops, < 1 (default 0.002)
    cells          a certified speed map over cells of D' (optional):
                   [n_1, ..., n_n] cells per actuated coordinate, or "adaptive"
                   (:mod:`robocert.certifier.speed_map`); absent: no map
    workers        worker processes certifying the cells of the map, an integer >= 1
                   (default 1: one cell after the other in this process; e.g.
                   ``workers = 2`` on two cores); the map does not depend on it
    cover          "full" (default: a grid over q', proofs over boxes of q') or
                   "actuated" (a grid over the actuated coordinates with Krawczyk
                   enclosures of the passive ones, for robots such as the Delta whose
                   q' has too many coordinates for a grid; the bounds are proven when
                   :mod:`robocert.certifier.branch_exclusion` proves that D' holds no
                   other branch of the manifold, else they hold on the followed branch
                   and are reported unproven)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.certifier.manifold import revolute_mask
from robocert.dynamics import load_robot
from robocert.errors import InputError, TaskFileError

__all__ = ["Box", "DomainSpec", "DOMAIN_KEYS", "file_units"]

#: Keys of the [domain] section of a task file.
DOMAIN_KEYS = ("lower", "upper", "zeta1", "e", "qdot_max", "Ti", "prove", "starts", "seed",
               "grid", "gap", "cells", "cover", "workers")
#: Most cells of a speed map grid (each cell runs its own branch and bound).
MAX_CELLS = 400


def file_units(q: np.ndarray, revolute: np.ndarray) -> np.ndarray:
    """``q`` in the units of the task file: degrees where ``revolute``, else metres."""
    return np.where(revolute, np.degrees(q), q)


@dataclass(frozen=True)
class Box:
    """A box of the full coordinates: ``lower <= q' <= upper`` (rad / m), shape (n',)."""

    lower: np.ndarray
    upper: np.ndarray

    def grown(self, delta: float) -> Box:
        """The box enlarged by ``delta`` (rad / m) on every side."""
        return Box(self.lower - delta, self.upper + delta)

    def to_dict(self, revolute: np.ndarray | None = None) -> dict[str, Any]:
        """``lower``, ``upper`` (rad / m) and, given ``revolute``, the same in file units."""
        out: dict[str, Any] = {"lower": self.lower, "upper": self.upper}
        if revolute is not None:
            out["lower_file_units"] = file_units(self.lower, revolute)
            out["upper_file_units"] = file_units(self.upper, revolute)
        return out


def _validate(lower: np.ndarray, upper: np.ndarray, zeta1: float, e: float,
              qdot_max: float | None, Ti: float | None,
              fail: Callable[[str, str], InputError],
              labels: tuple[str, str] = ("qdot_max", "Ti")) -> None:
    """Shared checks of :class:`DomainSpec`; ``fail(field, reason)`` builds the error."""
    if lower.shape != upper.shape:
        raise fail("upper", f"has {upper.size} entries, lower has {lower.size}")
    bad = np.flatnonzero(lower >= upper)
    if bad.size:
        k = int(bad[0])
        raise fail("upper", f"entry {k + 1}: lower {lower[k]:g} >= upper {upper[k]:g} "
                            "(the box D' needs lower < upper in every coordinate)")
    if not 0.0 < zeta1 < 1.0:
        raise fail("zeta1", f"must satisfy 0 < zeta1 < 1 (Lemma 5.2), got {zeta1}")
    if not e > 0.0:
        raise fail("e", f"must be > 0, got {e}")
    if qdot_max is not None and Ti is not None:
        raise fail(labels[1], f"give either {labels[0]} or {labels[1]}, not both "
                              "(the other follows from eq. 5.23)")
    if qdot_max is None and Ti is None:
        raise fail(labels[0], f"missing: give {labels[0]} (rad/s) or {labels[1]} (s)")
    for name, val in zip(labels, (qdot_max, Ti), strict=True):
        if val is not None and not val > 0.0:
            raise fail(name, f"must be > 0, got {val}")


@dataclass(frozen=True)
class DomainSpec:
    """What to certify: the box D' and the settings of section 5.5.

    Attributes:
        lower, upper: the box D' on q' (rad / m), shape (n',), lower < upper.
        e: tolerance of the iteration (eq. 5.24), rad.
        zeta1: contraction factor, 0 < zeta1 < 1 (Lemma 5.2); 0.5 as in the seed.
        qdot_max: bound on ||qdot|| (rad/s); exactly one of qdot_max and Ti is given.
        Ti: initiation period (s).
        prove: run the interval branch and bound that proves c1 and the b_ij.
        n_starts: IPOPT starts per maximum (seeded).
        seed: seed of the random starts (same spec, same certificate).
        n_grid: grid points per actuated coordinate in the covering of the manifold.
        rel_gap: relative gap at which the branch and bound stops.
        cells: the speed map asked for: a tuple of cells per actuated coordinate, or
            ``"adaptive"``; None (default) for no map.
        workers: worker processes certifying the cells of the map (1, the default: in
            this process); the map is the same for any value.
        cover: ``"full"`` (default: the manifold covered by a grid over q', c1 and c2
            proven by branch and bound over boxes of q') or ``"actuated"`` (covered by a
            grid over the actuated coordinates only, with Krawczyk enclosures of the
            passive ones: the high-dimensional case such as the Delta robot; its bounds
            are proven when :mod:`robocert.certifier.branch_exclusion` proves that D'
            holds no other branch, else they hold on the branch followed from the
            reference and are reported unproven,
            :data:`robocert.certifier.domain.BRANCH_ONLY`).
        source: where the spec came from (messages).

    Raises:
        TaskFileError: (on construction) naming ``DomainSpec`` and the field.
    """

    lower: np.ndarray
    upper: np.ndarray
    e: float
    zeta1: float = 0.5
    qdot_max: float | None = None
    Ti: float | None = None
    prove: bool = True
    n_starts: int = 8
    seed: int = 0
    n_grid: int = 41
    rel_gap: float = 0.002
    source: str = "<DomainSpec>"
    cells: tuple[int, ...] | str | None = None
    cover: str = "full"
    workers: int = 1

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower, dtype=float).ravel()
        upper = np.asarray(self.upper, dtype=float).ravel()
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

        def fail(fld: str, reason: str) -> TaskFileError:
            return TaskFileError(self.source, "DomainSpec", fld, reason)

        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise fail("lower", "the box must be finite")
        _validate(lower, upper, self.zeta1, self.e, self.qdot_max, self.Ti, fail)
        if self.n_starts < 1 or self.n_grid < 2 or not 0.0 < self.rel_gap < 1.0:
            raise fail("n_starts", "need n_starts >= 1, n_grid >= 2 and 0 < rel_gap < 1")
        if self.cells is not None:
            object.__setattr__(self, "cells", _check_cells(self.cells, None, fail))
        if (isinstance(self.workers, bool) or not isinstance(self.workers, int | np.integer)
                or self.workers < 1):
            raise fail("workers", "expected a positive integer (worker processes), got "
                                  f"{self.workers!r}")
        object.__setattr__(self, "workers", int(self.workers))

    @property
    def box(self) -> Box:
        """The box D'."""
        return Box(self.lower, self.upper)

    @classmethod
    def from_reader(cls, reader: Any, robot: Any, source: str = "<DomainSpec>") -> DomainSpec:
        """Read and validate a ``[domain]`` table (box in degrees / metres).

        Args:
            reader: a :class:`robocert.fields.FieldReader` on the table.
            robot: the closed-chain robot; it fixes n' and which coordinates are angles.
            source: where the table comes from (kept in :attr:`source`).

        Raises:
            TaskFileError: (the reader's error class) naming the file, the table and the
                field.
        """
        reader.check_keys(DOMAIN_KEYS, ("lower", "upper", "e"))
        revolute = revolute_mask(robot)
        lower = reader.vector("lower", robot.n_full)
        upper = reader.vector("upper", robot.n_full)
        zeta1 = reader.number("zeta1", 0.5)
        e = reader.number("e")
        qdot_max = reader.optional_number("qdot_max")
        Ti = reader.optional_number("Ti")
        _validate(lower, upper, zeta1, e, qdot_max, Ti, reader.fail)
        scale = np.where(revolute, math.pi / 180.0, 1.0)
        return cls(lower=lower * scale, upper=upper * scale, e=e, zeta1=zeta1,
                   qdot_max=qdot_max, Ti=Ti, prove=reader.boolean("prove", True),
                   n_starts=reader.integer("starts", 8, minimum=1),
                   seed=reader.integer("seed", 0, minimum=0),
                   n_grid=reader.integer("grid", 41, minimum=2),
                   rel_gap=_read_gap(reader), source=source,
                   cover=reader.string("cover", "full", choices=("full", "actuated")),
                   cells=_read_cells(reader, robot.n),
                   workers=reader.integer("workers", 1, minimum=1))

    @classmethod
    def from_task(cls, task: Any, robot: Any = None) -> DomainSpec:
        """Read and validate the [domain] section of a task (box in degrees / metres).

        Args:
            task: a :class:`robocert.tasks.Task`.
            robot: the closed-chain robot (loaded from the task when None); it fixes n'
                and which coordinates are angles.

        Raises:
            TaskFileError: naming the task file (or ``--set``), ``[domain]`` and the field.
        """
        reader = task.reader("domain")
        if not task.has("domain"):
            raise reader.fail("lower", "missing [domain] section: a closed-chain robot is "
                                       "certified from a task file giving the box D' "
                                       "(see examples/tasks/rpdr_circle.toml)")
        robot = load_robot(task.robot_path) if robot is None else robot
        return cls.from_reader(reader, robot, source=task.source)


def _check_cells(cells: Any, n: int | None,
                 fail: Callable[[str, str], InputError]) -> tuple[int, ...] | str:
    """``cells`` as a tuple of positive integers (``n`` of them when given, at most
    :data:`MAX_CELLS` in all) or the string ``"adaptive"``."""
    if isinstance(cells, str):
        if cells != "adaptive":
            raise fail("cells", f"expected a list of integers or 'adaptive', got {cells!r}")
        return cells
    if not isinstance(cells, list | tuple) or not cells:
        raise fail("cells", "expected a list of cells per actuated coordinate or 'adaptive', "
                            f"got {type(cells).__name__}")
    for c in cells:
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or c < 1:
            raise fail("cells", f"expected positive integers, got {c!r}")
    if n is not None and len(cells) != n:
        raise fail("cells", f"expected {n} entries (one per actuated coordinate), "
                            f"got {len(cells)}")
    total = math.prod(int(c) for c in cells)
    if total > MAX_CELLS:
        raise fail("cells", f"{total} cells asked for, at most {MAX_CELLS}")
    return tuple(int(c) for c in cells)


def _read_cells(reader: Any, n: int) -> tuple[int, ...] | str | None:
    if not reader.has("cells"):
        return None
    return _check_cells(reader.table["cells"], n, reader.fail)


def _read_gap(reader: Any) -> float:
    gap = reader.number("gap", 0.002, positive=True)
    if gap >= 1.0:
        raise reader.fail("gap", f"must be < 1 (relative gap of the proof), got {gap}")
    return gap
