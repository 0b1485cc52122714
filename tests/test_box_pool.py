"""Box bounds in worker processes: the same numbers as one process, in the same order."""

from __future__ import annotations

import multiprocessing
import os
import signal
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from robocert.certifier.box_pool import MIN_BOXES, BoxBounds, usable_processes
from robocert.certifier.globalopt import box_upper_bounds, global_max
from robocert.certifier.interval import IntervalFunction
from robocert.errors import IntervalError


def _natural(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A bound that depends on each box alone and tells which box it was (lo[:, 0])."""
    return hi.sum(axis=1) - lo[:, 0], lo.copy()


def test_a_large_batch_is_bounded_elsewhere_and_joined_in_order(tmp_path: Path) -> None:
    """Three parts of a batch of 101 boxes: the first in this process, the other two in
    the workers, joined in the order of the boxes; a batch below 3 MIN_BOXES is bounded
    here alone."""
    def bound(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        (tmp_path / str(os.getpid())).touch()
        return _natural(lo, hi)

    n = 101
    rng = np.random.default_rng(1)
    lo = rng.uniform(-1, 0, (n, 3))
    hi = lo + rng.uniform(0, 1, (n, 3))
    with BoxBounds(bound, processes=3) as pooled:
        ub, split = pooled(lo, hi)
        assert pooled.chunks_elsewhere == 2
        small = pooled(lo[:3 * MIN_BOXES - 1], hi[:3 * MIN_BOXES - 1])
        assert pooled.chunks_elsewhere == 2
    want = _natural(lo, hi)
    np.testing.assert_array_equal(ub, want[0])
    np.testing.assert_array_equal(split, want[1])
    np.testing.assert_array_equal(small[0], want[0][:3 * MIN_BOXES - 1])
    pids = {int(p.name) for p in tmp_path.iterdir()}
    assert os.getpid() in pids and len(pids) >= 2


def _daemon_processes(out: multiprocessing.Queue) -> None:
    out.put(usable_processes(2))


def test_a_daemonic_worker_bounds_in_its_own_process() -> None:
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    p = ctx.Process(target=_daemon_processes, args=(out,), daemon=True)
    p.start()
    p.join(30)
    assert out.get(timeout=5) == 1
    assert usable_processes(2) == 2 and usable_processes(1) == 1 and usable_processes(0) == 1


def _dies_elsewhere(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if multiprocessing.current_process().name != "MainProcess":
        os._exit(3)
    return _natural(lo, hi)


def test_a_worker_that_dies_ends_the_batch_with_an_error() -> None:
    """A worker killed while it bounds its part (here it exits): the batch raises,
    naming the exit code, instead of waiting for a part that never comes (an alarm ends
    the test if it waits)."""
    signal.alarm(60)
    with BoxBounds(_dies_elsewhere, processes=2) as pooled, \
            pytest.raises(IntervalError, match=r"a process bounding boxes of the search "
                                              r"ended \(exit code 3\) before its part"):
        pooled(np.zeros((64, 2)), np.ones((64, 2)))
    signal.alarm(0)


def test_the_search_in_two_processes_is_the_search_in_one(tmp_path: Path) -> None:
    """f = sin(5 x0) cos(4 x1) + 0.1 x2 over [-2, 2]^3 to a gap of 1e-5, bounded by the
    natural enclosure: the result, the number
    of boxes and the recorded cover are bitwise those of one process; the bound holds
    against the maximum 1.2 (f <= 1 + 0.1 * 2, reached at x0 = pi/10, x1 = 0, x2 = 2); a
    process other than this one bounded boxes of the second search."""
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [ca.sin(5 * x[0]) * ca.cos(4 * x[1]) + 0.1 * x[2]])
    itv = IntervalFunction(f)

    def natural(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        (tmp_path / str(os.getpid())).touch()
        return itv.enclose(lo, hi)[1][:, 0]

    box = (-2.0 * np.ones(3), 2.0 * np.ones(3))
    kw = dict(upper_bound=natural, evaluate=lambda z: float(f(z)), rel_gap=1e-5,
              n_starts=1, local_every=10**9, record=True, max_boxes=40_000)
    one = global_max(None, box, processes=1, **kw)
    assert {p.name for p in tmp_path.iterdir()} == {str(os.getpid())}
    two = global_max(None, box, processes=2, **kw)
    assert len(list(tmp_path.iterdir())) == 2
    assert (one.upper, one.attained, one.boxes_processed, one.status) == (
        two.upper, two.attained, two.boxes_processed, two.status)
    np.testing.assert_array_equal(one.witness, two.witness)
    for a, b in ((one.cover.lo, two.cover.lo), (one.cover.hi, two.cover.hi),
                 (one.cover.bound, two.cover.bound)):
        np.testing.assert_array_equal(a, b)
    assert 1.2 <= two.upper <= 1.2 * (1 + 1e-5) + 1e-12
    np.testing.assert_array_equal(box_upper_bounds(two.cover.lo, two.cover.hi,
                                                   upper_bound=natural), two.cover.bound)
