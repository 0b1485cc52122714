"""Krawczyk enclosures of the passive coordinates p(q) (robocert.certifier.krawczyk).

Checked against the closed forms of sigma (robocert.dynamics.rpdr, robocert.dynamics.delta),
which do not use the interval code: every sampled p(q) must lie in the enclosure, the
enclosure must not be much wider than the sampled range, and its width must shrink
linearly with the box of q.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from robocert.certifier.krawczyk import NO_ZERO, PROVEN, PassiveEnclosure
from robocert.dynamics import load_robot

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"


@pytest.fixture(scope="module")
def rpdr():
    return load_robot(ROBOTS / "rpdr.toml")


@pytest.fixture(scope="module")
def delta():
    return load_robot(ROBOTS / "delta.toml")


def _closed_form(robot, qs: np.ndarray) -> np.ndarray:
    return np.array([robot.sigma(q, method="analytic").q_full[robot.n:] for q in qs])


def _guess(robot, centre: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    corners = [centre + h * np.array(s) for s in itertools.product((-1, 0, 1), repeat=robot.n)]
    p = _closed_form(robot, np.array(corners))
    return p.min(axis=0)[None], p.max(axis=0)[None]


def _prove(robot, enc, centre, h):
    g_lo, g_hi = _guess(robot, centre, h)
    return enc.prove((centre - h)[None], (centre + h)[None], g_lo, g_hi)


@pytest.mark.parametrize("centre_deg", [(0.0, 180.0), (-25.0, 205.0), (20.0, 160.0)])
def test_rpdr_enclosure_holds_every_closed_form_sample(rpdr, centre_deg) -> None:
    enc = PassiveEnclosure(rpdr)
    centre = np.radians(centre_deg)
    rng = np.random.default_rng(1)
    widths = []
    for h in (0.01, 0.005, 0.0025):
        res = _prove(rpdr, enc, centre, h)
        assert res.status[0] == PROVEN
        qs = centre + h * rng.uniform(-1.0, 1.0, (300, 2))
        qs = np.vstack([qs, [centre + h * np.array(s)
                             for s in itertools.product((-1, 1), repeat=2)]])
        ps = _closed_form(rpdr, qs)
        assert np.all(ps >= res.lower[0]) and np.all(ps <= res.upper[0])
        assert np.all(res.lower[0] >= res.unique_lower[0])
        assert np.all(res.upper[0] <= res.unique_upper[0])
        w = res.upper[0] - res.lower[0]
        spread = np.ptp(ps, axis=0)
        # tight: at most 60 % wider than the range the samples span
        assert np.all(w <= 1.6 * spread + 1e-12)
        widths.append(float(w.max()))
    # linear shrinking: width = a h + O(h^2), so halving the box halves the width up to a
    # second-order term that vanishes as h does
    ratios = np.array(widths[:-1]) / np.array(widths[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.6)), ratios
    assert abs(ratios[-1] - 2.0) <= abs(ratios[0] - 2.0) + 0.02, ratios


def test_rpdr_box_without_a_zero_is_detected(rpdr) -> None:
    enc = PassiveEnclosure(rpdr)
    centre = np.radians([0.0, 180.0])
    p_true = _closed_form(rpdr, centre[None])[0]
    x_lo, x_hi = (centre - 0.01)[None], (centre + 0.01)[None]
    # a passive box 0.4 rad away from the branch holds no zero
    lo, hi, empty, _ = enc.contract(x_lo, x_hi, (p_true + 0.3)[None], (p_true + 0.5)[None])
    assert empty[0] and np.isnan(lo).all() and np.isnan(hi).all()
    # the box around the branch keeps its zero
    lo, hi, empty, _ = enc.contract(x_lo, x_hi, (p_true - 0.1)[None], (p_true + 0.1)[None])
    assert not empty[0] and np.all(lo[0] <= p_true) and np.all(p_true <= hi[0])


def test_rpdr_other_assembly_branch_is_not_taken(rpdr) -> None:
    """The enclosure proven from a guess of one branch excludes the mirror solution."""
    enc = PassiveEnclosure(rpdr)
    centre = np.radians([0.0, 180.0])
    res = _prove(rpdr, enc, centre, 0.01)
    assert res.status[0] == PROVEN
    qf = rpdr.sigma(centre, method="analytic").q_full
    # the other solutions of phi(q, .) = 0 at the centre (other working modes)
    other = [s for s in _all_solutions(rpdr, centre) if np.max(np.abs(s - qf[2:])) > 0.1]
    assert other
    for p in other:
        assert not (np.all(p >= res.unique_lower[0]) and np.all(p <= res.unique_upper[0]))


def test_interior_margin_is_positive_exactly_where_a_zero_is_proven(rpdr) -> None:
    """The margin of K(X, P) inside P (what the checker of a proof repeats) is positive on
    the box U of a proof and on the contracted enclosure, and not on a box of the same
    size just beside the closed-form p(centre) (a positive margin would prove a zero in it
    for every q of X, the centre included)."""
    enc = PassiveEnclosure(rpdr)
    centre, h = np.radians([0.0, 180.0]), 0.01
    res = _prove(rpdr, enc, centre, h)
    x_lo, x_hi = (centre - h)[None], (centre + h)[None]
    assert enc.interior_margin(x_lo, x_hi, res.unique_lower, res.unique_upper)[0] > 0.0
    assert enc.interior_margin(x_lo, x_hi, res.lower, res.upper)[0] > 0.0
    p = _closed_form(rpdr, centre[None])[0]
    beside = p + 1e-9
    margin = enc.interior_margin(x_lo, x_hi, beside[None],
                                 (beside + res.upper[0] - res.lower[0])[None])[0]
    assert not margin > 0.0


def _all_solutions(robot, q: np.ndarray) -> list[np.ndarray]:
    from robocert.dynamics.sigma import newton_batch

    starts = np.array([np.concatenate([q, np.radians([a, b])])
                       for a in range(-180, 180, 30) for b in range(-180, 180, 30)])
    res = newton_batch(robot, np.tile(q, (len(starts), 1)), starts, tol=1e-12)
    sols = np.mod(res.q_full[res.converged, robot.n:] + np.pi, 2 * np.pi) - np.pi
    out: list[np.ndarray] = []
    for s in sols:
        if all(np.max(np.abs(s - o)) > 1e-6 for o in out):
            out.append(s)
    return out


def test_rpdr_large_box_is_not_proven(rpdr) -> None:
    """A box of q too large for the test is reported, not claimed."""
    enc = PassiveEnclosure(rpdr)
    res = _prove(rpdr, enc, np.radians([0.0, 180.0]), 0.2)
    assert res.status[0] != PROVEN
    assert np.isnan(res.lower).all()


def test_delta_enclosure_holds_every_closed_form_sample(delta) -> None:
    enc = PassiveEnclosure(delta)
    rng = np.random.default_rng(2)
    widths = []
    for centre_deg in ((30.0, 30.0, 30.0), (22.0, 38.0, 31.0)):
        centre = np.radians(centre_deg)
        for h in (np.radians(0.5), np.radians(0.25)):
            res = _prove(delta, enc, centre, h)
            assert res.status[0] == PROVEN
            qs = centre + h * rng.uniform(-1.0, 1.0, (150, 3))
            ps = _closed_form(delta, qs)
            assert np.all(ps >= res.lower[0]) and np.all(ps <= res.upper[0])
            widths.append(float(np.max(res.upper[0] - res.lower[0])))
    ratios = np.array(widths[0::2]) / np.array(widths[1::2])
    assert np.all((ratios > 1.8) & (ratios < 2.6)), ratios


def test_status_no_zero_after_contraction_never_hides_a_solution(delta) -> None:
    """contract() on sub-boxes of a proven box keeps the closed-form solution."""
    enc = PassiveEnclosure(delta)
    centre = np.radians([30.0, 30.0, 30.0])
    h = np.radians(0.5)
    res = _prove(delta, enc, centre, h)
    assert res.status[0] == PROVEN
    subs = [centre + 0.5 * h * np.array(s) for s in itertools.product((-1, 1), repeat=3)]
    x_lo = np.array([s - 0.5 * h for s in subs])
    x_hi = np.array([s + 0.5 * h for s in subs])
    lo, hi, empty, _ = enc.contract(x_lo, x_hi, np.repeat(res.lower, 8, axis=0),
                                    np.repeat(res.upper, 8, axis=0))
    assert not empty.any() and NO_ZERO not in set(res.status)
    for k, s in enumerate(subs):
        ps = _closed_form(delta, s + 0.5 * h * np.random.default_rng(k).uniform(-1, 1, (40, 3)))
        assert np.all(ps >= lo[k]) and np.all(ps <= hi[k])
    assert np.all(np.max(hi - lo, axis=1) < np.max(res.upper - res.lower))
