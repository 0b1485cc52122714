"""Adaptive speed maps: rounds of refinement chosen by a refiner.

The mathematics is in :mod:`robocert.certifier.speed_map` (section "Cells"). An adaptive
map starts from a grid of :data:`ADAPTIVE_START` cells per actuated coordinate, none of
them certified yet (the global radius applies there). In each round a refiner
(:data:`Refiner`) reads the map so far and names the cells to refine: a named cell not
yet certified at its size is certified (:func:`robocert.certifier.speed_map.certify_cell`,
one cell proof; it keeps the better of its own constants and those it had), a named
cell that already was is cut in two (:func:`split_cell`), both halves keeping its
constants until they are named in turn (no proof). The rounds stop when the refiner
names no cell or the budget of cell proofs (:data:`ADAPTIVE_CELLS`) is spent. The
refiner only chooses cells, so the map is sound whatever it chooses. :func:`largest_c1`
is the refiner without a path; :class:`robocert.planner.speed_map_refine.PathRefinement`
the one of a task's path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from robocert.certifier.speed_map_result import SpeedCell, SpeedMap

__all__ = ["split_cell", "RefineStep", "Refiner", "largest_c1", "refine_map", "CellBox",
           "ADAPTIVE_CELLS", "ADAPTIVE_START"]

#: Most cell proofs of an adaptive map: its first grid and both halves of every split.
ADAPTIVE_CELLS = 40
#: Cells per actuated coordinate of the first grid of an adaptive map.
ADAPTIVE_START = 2

#: A cell of the actuated coordinates: (lower, upper), rad / m.
CellBox = tuple[np.ndarray, np.ndarray]


def split_cell(lo: np.ndarray, hi: np.ndarray, width: np.ndarray
               ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The two halves of the cell [lo, hi], cut at the middle of its widest coordinate
    relative to ``width`` (the first such coordinate on a tie); both halves hold the same
    float as the cut, so they share that face exactly."""
    k = int(np.argmax((hi - lo) / width))
    mid = 0.5 * (lo[k] + hi[k])
    hi1, lo2 = hi.copy(), lo.copy()
    hi1[k] = lo2[k] = mid
    return (lo, hi1), (lo2, hi)


@dataclass(frozen=True)
class RefineStep:
    """What a refiner decides about a map: the cells to refine next (none: stop).

    Attributes:
        cells: indices into the map's ``cells`` of the cells to refine, most useful first
            (a round certifies as many as the budget allows, in this order, and cuts the
            named cells already certified at their size).
        reason: why (for the record; when ``cells`` is empty, why the refinement stops).
        numbers: JSON-ready numbers the refiner measured (estimates, labelled so by the
            refiner), kept in the map's ``refinement`` record.
    """

    cells: tuple[int, ...]
    reason: str
    numbers: dict[str, Any] = field(default_factory=dict)


#: A refiner: the map so far -> the next :class:`RefineStep`. It must be deterministic
#: (the same map, the same step) for the map to be reproducible.
Refiner = Callable[[SpeedMap], RefineStep]


def largest_c1(smap: SpeedMap) -> RefineStep:
    """The refiner without a path: refine the cell with the largest c1(K) (a cell not
    proven first; the first in cell order on a tie), where the map is loosest."""
    worst = max(range(len(smap.cells)), key=lambda k: (not smap.cells[k].proven,
                                                       smap.cells[k].c1 or 0.0, -k))
    return RefineStep((worst,), "the cell with the largest c1(K)")


def _key(cell: SpeedCell) -> tuple[float, ...]:
    return tuple(cell.lower) + tuple(cell.upper)


def refine_map(cells: list[SpeedCell], width: np.ndarray,
               run: Callable[[list[CellBox]], list[SpeedCell]],
               inherit: Callable[[SpeedCell, np.ndarray, np.ndarray], SpeedCell],
               assemble: Callable[[list[SpeedCell], dict[str, Any] | None], SpeedMap],
               refine: Refiner, budget: int, rule: str) -> SpeedMap:
    """The rounds of an adaptive map (module docstring) from its first grid ``cells``.

    A round asks the refiner for the cells to refine; while it names cells already
    certified at their size, those are cut (their halves inherit their constants) and
    the refiner is asked again; then the cells it names, none certified yet, are
    certified together (as many as the budget allows). The asking ends: each pass cuts
    at least one certified cell and none adds one.

    Args:
        cells: the first grid, not certified (own radius 0).
        width: the widths of the actuated box A (cuts are chosen relative to them).
        run: certifies a list of cells, returning them in the same order.
        inherit: the cell [lo, hi] inside a given cell, with that cell's constants.
        assemble: the map of a list of cells, with its ``refinement`` record (or None).
        refine: the refiner.
        budget: most cell proofs.
        rule: what the refiner does, for the record.

    Returns:
        The map of the last round, its ``refinement`` record: ``rule``, ``start``,
        ``budget``, ``proofs``, ``rounds`` (per round: the cells and proofs before its
        proofs, the refiner's last reason and numbers, how many cells it ``cut`` and
        ``certified``) and ``stopped``.
    """
    certified: set[tuple[float, ...]] = set()   # cells certified at their own size
    proofs, rounds = 0, []
    while True:
        cuts = 0
        while True:
            current = assemble(cells, None)
            step = refine(current)
            picks = list(dict.fromkeys(int(k) for k in step.cells
                                       if 0 <= int(k) < len(current.cells)))
            cut = [k for k in picks if _key(current.cells[k]) in certified]
            if not cut or proofs >= budget:
                break
            cells, cuts = _cut(current.cells, cut, inherit, width), cuts + len(cut)
        record = {"cells": len(current.cells), "proofs": proofs, "reason": step.reason,
                  **step.numbers, "cut": cuts}
        if not picks or proofs >= budget:
            stopped = step.reason if not picks else (
                f"the budget of {budget} cell proofs is spent (the refiner named "
                f"{len(picks)} more cells)")
            rounds.append(dict(record, certified=0))
            break
        prove = picks[:budget - proofs]
        rounds.append(dict(record, certified=len(prove)))
        restarts = current.realtime_restarts
        own = run([(current.cells[k].lower, current.cells[k].upper) for k in prove])
        mine = []
        for k, new in zip(prove, own, strict=True):
            had = current.cells[k]
            if had.proven and had.radius(restarts) > new.radius(restarts):
                new = replace(had, status=f"{had.status}; its own proof at this size gave "
                                          f"the smaller radius {new.radius(restarts):.4g}")
            mine.append(new)
            certified.add(_key(had))
        proofs += len(prove)
        cells = [c for k, c in enumerate(current.cells) if k not in set(prove)] + mine
    return assemble(cells, {"rule": rule, "start": [ADAPTIVE_START] * width.size,
                            "budget": budget, "proofs": proofs, "rounds": rounds,
                            "stopped": stopped})


def _cut(cells: list[SpeedCell], ks: list[int],
         inherit: Callable[[SpeedCell, np.ndarray, np.ndarray], SpeedCell],
         width: np.ndarray) -> list[SpeedCell]:
    """``cells`` with the cells ``ks`` replaced by their halves (each with the constants
    of the cell it halves)."""
    gone = set(ks)
    halves = [inherit(cells[k], lo, hi) for k in ks
              for lo, hi in split_cell(cells[k].lower, cells[k].upper, width)]
    return [c for k, c in enumerate(cells) if k not in gone] + halves
