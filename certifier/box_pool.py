"""The box bounds of a branch-and-bound search, shared with worker processes.

A search (:func:`~robocert.certifier.globalopt.global_max`) spends nearly all its time
bounding batches of boxes, and every box's bound depends on that box alone.
:class:`BoxBounds` splits a batch of at least ``processes`` times :data:`MIN_BOXES` boxes
into ``processes`` equal parts and bounds them at once: the first in the calling process,
the others in ``processes - 1`` forked workers.
Nothing is sent to the workers but the boxes: they are forked from the search when its
first large batch comes, so they inherit the bounding function (CasADi functions,
Bernstein tables) as it is.  The workers stay for the rest of the search and go with it
(or with its process: a worker ends when the pipe it reads boxes from closes).  A worker
that ends before its part is done (killed, out of memory) ends the batch with an error.

The bounds are those of one process, bitwise (the chunks are bounded by the same code, and
a box's bound does not depend on the others of its batch), and they are joined in the
order of the boxes: the search, its cover and its result do not depend on ``processes``.
One process is used where forking is not possible (a daemonic worker cannot have
children) or not worth it (smaller batches).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from typing import Any

import numpy as np

from robocert.errors import IntervalError

__all__ = ["BoxBounds", "MIN_BOXES", "usable_processes"]

#: Fewest boxes per part: below, a part's bound takes about the time of sending it (an
#: interval bound of a 5-joint arm takes 1-2 ms a box, a Bernstein bound 5-10 ms).
MIN_BOXES = 16

Bounder = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

# The bounding function of the search that forks the workers; they inherit it.
_FORKED: Bounder | None = None


def _bound_chunk(boxes: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    if _FORKED is None:  # pragma: no cover - a worker started after its search forked
        raise IntervalError("a box-bound worker was started without its search's bound")
    return _FORKED(*boxes)


def usable_processes(processes: int) -> int:
    """``processes`` where this process may fork workers, else 1."""
    if processes <= 1 or multiprocessing.current_process().daemon:
        return 1
    return int(processes)


class BoxBounds:
    """``bound(lo, hi) -> (ub, split)`` over a batch of boxes, in up to ``processes``
    processes (this one included); a context manager that ends its workers on exit.

    Args:
        bound: the bounds of a batch (rows of ``lo`` and ``hi``): a tuple of arrays whose
            first axis is the box.
        processes: processes to bound a batch in (1: this process only).
    """

    def __init__(self, bound: Bounder, processes: int = 1) -> None:
        self._bound = bound
        self.processes = usable_processes(processes)
        self._pool: Any = None
        self._started: list[Any] = []
        self.chunks_elsewhere = 0

    def __enter__(self) -> BoxBounds:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the workers (if any were started)."""
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def _workers(self) -> Any:
        global _FORKED
        if self._pool is None:
            _FORKED = self._bound
            try:
                self._pool = multiprocessing.get_context("fork").Pool(self.processes - 1)
                self._started = list(self._pool._pool)
            finally:
                _FORKED = None
        return self._pool

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = lo.shape[0]
        if self.processes == 1 or n < self.processes * MIN_BOXES:
            return self._bound(lo, hi)
        cuts = np.linspace(0, n, self.processes + 1).round().astype(int)
        rest = [(lo[a:b], hi[a:b]) for a, b in zip(cuts[1:-1], cuts[2:], strict=True)]
        pool = self._workers()
        pending = pool.map_async(_bound_chunk, rest, chunksize=1)
        first = self._bound(lo[:cuts[1]], hi[:cuts[1]])
        while not pending.ready():
            pending.wait(0.5)
            dead = [p.exitcode for p in self._started if p.exitcode is not None]
            if dead and not pending.ready():
                raise IntervalError(f"a process bounding boxes of the search ended (exit code "
                                    f"{dead[0]}) before its part was done")
        parts = [first, *pending.get()]
        self.chunks_elsewhere += len(rest)
        return tuple(np.concatenate(col) for col in zip(*parts, strict=True))  # type: ignore
