"""Mutation tests of the matrix and branch-and-bound rules, against dense sampling.

Each test replaces one rule at run time (``monkeypatch``) and asserts that a check finds a
box where the mutated rule is wrong:

* :mod:`robocert.certifier.interval.matrix`: the radius of the interval matrix dropped,
  the norm of non-negative matrices estimated instead of bounded, the isolation test of
  the scaled Gershgorin discs dropped; the reference is the largest norm, inverse norm or
  eigenvalue over the vertices and random members of each interval matrix;
* :mod:`robocert.certifier.globalopt`: the constraint exclusion, the box discarding, the
  incumbent update and the final upper bound, on small problems against a dense grid
  (the end-to-end checks run the branch and bound with a budget of at most 4 000 boxes and
  no local solver).

Not tried as mutants: dropping the rounding terms of the matrix checks (``_sum_factor``,
``_eta``) or shrinking the final bounds by one ulp.  The bounds carry the ``gamma_k``
rounding factors of every dot product, so these changes move them by about ``k * 2**-53``
relative, below what a float reference can resolve (a mutant no float check could catch);
``tests/test_interval.py`` checks the eigenvalue bounds in exact rational arithmetic.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import robocert.certifier.globalopt as gopt
import robocert.certifier.interval.matrix as itv_matrix
from robocert.certifier.interval import (
    IntervalFunction,
    inv_norm2_upper,
    norm2_upper,
    sym_eig_bounds,
)

_x = ca.SX.sym("x")
_y = ca.SX.sym("y")


# ----------------------------------------------------------------------------- matrices
def _members(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator, k: int,
             symmetric: bool = False) -> np.ndarray:
    """Vertices (all of them for 2 x 2, random ones otherwise) and random members of the
    interval matrices (nb, n, n): shape (k + vertices, nb, n, n)."""
    nb, n, _ = lo.shape
    if n == 2:
        bits = np.array(np.meshgrid(*[[0, 1]] * 4)).reshape(4, -1).T.reshape(-1, 1, 2, 2)
    else:
        bits = rng.integers(0, 2, (64, 1, n, n))
    vert = np.where(bits == 1, hi[None], lo[None])
    rand = lo[None] + rng.random((k, nb, n, n)) * (hi - lo)[None]
    m = np.concatenate([vert, rand])
    if symmetric:
        m = np.triu(m) + np.swapaxes(np.triu(m, 1), -1, -2)
    return m


def _boxes(rng: np.random.Generator, nb: int, n: int, width: float, symmetric: bool = False):
    c = rng.normal(size=(nb, n, n)) + 3.0 * np.eye(n)
    r = width * rng.random((nb, n, n))
    if symmetric:
        c = 0.5 * (c + np.swapaxes(c, -1, -2))
        r = 0.5 * (r + np.swapaxes(r, -1, -2))
    return c - r, c + r


_TOL = 1e-12  # float error of the sampled reference, relative


def _norm_misses(lo, hi, rng) -> int:
    ub = norm2_upper(lo, hi)
    s = np.linalg.norm(_members(lo, hi, rng, 200), ord=2, axis=(-2, -1)).max(axis=0)
    return int(np.sum(s > ub * (1 + _TOL)))


def _inv_norm_misses(lo, hi, rng) -> int:
    ub = inv_norm2_upper(lo, hi)
    m = _members(lo, hi, rng, 200)
    s = np.linalg.norm(np.linalg.inv(m), ord=2, axis=(-2, -1)).max(axis=0)
    return int(np.sum(s > ub * (1 + _TOL)))


def _eig_misses(lo, hi, rng) -> int:
    lam_lo, lam_hi = sym_eig_bounds(lo, hi)
    w = np.linalg.eigvalsh(_members(lo, hi, rng, 200, symmetric=True))
    scale = np.abs(w).max() * _TOL
    return int(np.sum((w < lam_lo[None] - scale) | (w > lam_hi[None] + scale)))


_MATRIX_CHECKS = {"norm2_upper": (_norm_misses, False), "inv_norm2_upper": (_inv_norm_misses,
                                                                           False),
                  "sym_eig_bounds": (_eig_misses, True)}


def _zero_radius(lo, hi):
    c, _ = _ORIG_MID_RAD(lo, hi)
    return c, np.zeros_like(c)


_ORIG_MID_RAD = itv_matrix._mid_rad
_ORIG_NONNEG = itv_matrix.norm2_upper_nonneg


def _collatz_without_max(m, iterations=12):
    """Power-iteration estimate instead of the Collatz-Wielandt bound (and no Frobenius)."""
    v = np.ones(m.shape[:-2] + (m.shape[-1], 1))
    for _ in range(iterations):
        v = np.swapaxes(m, -1, -2) @ (m @ v)
        v = v / np.maximum(np.linalg.norm(v, axis=-2, keepdims=True), 1e-300)
    return np.linalg.norm(m @ v, axis=(-2, -1)) * (1 - 1e-6)


_MATRIX_MUTANTS = {
    "interval radius dropped": (["norm2_upper", "inv_norm2_upper", "sym_eig_bounds"],
                                lambda mp: mp.setattr(itv_matrix, "_mid_rad", _zero_radius)),
    "norm of non-negative matrices estimated, not bounded": (
        ["norm2_upper"],
        lambda mp: mp.setattr(itv_matrix, "norm2_upper_nonneg", _collatz_without_max)),
    "scaled Gershgorin isolation not checked": (["sym_eig_bounds"], lambda mp: mp.setattr(
        itv_matrix, "_scaled_gershgorin", _gershgorin_unchecked)),
}


def _gershgorin_unchecked(bc, rad):
    """Centre diagonal as exact eigenvalues: no disc radius, no isolation test."""
    d = np.sort(np.diagonal(bc, axis1=-2, axis2=-1), axis=-1)
    return d, d, np.ones(d.shape, dtype=bool)


def test_matrix_bounds_contain_sampled_values():
    rng = np.random.default_rng(3)
    for check, sym in _MATRIX_CHECKS.values():
        for n, width in ((2, 0.3), (3, 0.1), (3, 1e-6)):
            lo, hi = _boxes(rng, 40, n, width, sym)
            assert check(lo, hi, rng) == 0


@pytest.mark.parametrize("mutant", sorted(_MATRIX_MUTANTS))
def test_matrix_mutant_is_detected(monkeypatch, mutant):
    names, install = _MATRIX_MUTANTS[mutant]
    install(monkeypatch)
    rng = np.random.default_rng(4)
    for name in names:
        check, sym = _MATRIX_CHECKS[name]
        found = 0
        for n, width in ((2, 0.3), (3, 0.1), (3, 1e-3)):
            lo, hi = _boxes(rng, 40, n, width, sym)
            found += check(lo, hi, rng)
        assert found, f"{mutant} not detected by {name}"


# ----------------------------------------------------------------------------- globalopt
_F2 = ca.Function("bumps", [ca.vertcat(_x, _y)],
                  [ca.sin(3 * _x) * ca.cos(2 * _y) + 0.3 * _x * _y])
_G2 = ca.Function("circle", [ca.vertcat(_x, _y)], [_x**2 + _y**2 - 1.0])
#: max 0.5 on a plateau: every box ends with a bound at most the incumbent, none stays live
_PLATEAU = ca.Function("plateau", [ca.vertcat(_x, _y)], [ca.fmin(_x + _y, 0.5)])


def _grid(lo: np.ndarray, hi: np.ndarray, k: int = 15) -> np.ndarray:
    """Points (n_boxes, k * k, 2) of a k x k grid of each box, ends included."""
    t = np.linspace(0.0, 1.0, k)
    u, v = np.meshgrid(t, t)
    uv = np.stack([u.ravel(), v.ravel()], -1)
    return lo[:, None, :] + uv[None] * (hi - lo)[:, None, :]


def _values(fun: ca.Function, pts: np.ndarray) -> np.ndarray:
    flat = pts.reshape(-1, 2)
    return np.asarray(fun.map(flat.shape[0])(flat.T), dtype=float).reshape(pts.shape[:2])


def _random_boxes(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    c = rng.uniform(-1.5, 1.5, (k, 2))
    w = rng.uniform(0.01, 0.6, (k, 2))
    return c - w, c + w


def _exclusion_misses(rng) -> int:
    """Boxes excluded although g changes sign on them (so g = 0 somewhere inside)."""
    lo, hi = _random_boxes(rng, 300)
    gl, gh = IntervalFunction(_G2).enclose_centered(lo, hi)
    g = _values(_G2, _grid(lo, hi))
    crosses = (g.min(axis=1) <= 0) & (g.max(axis=1) >= 0)
    return int(np.sum(gopt._excluded(gl, gh) & crosses))


def _discard_misses(rng) -> int:
    """Boxes discarded although f exceeds the incumbent inside them."""
    lo, hi = _random_boxes(rng, 300)
    _, ub = IntervalFunction(_F2).enclose_centered(lo, hi)
    fmax = _values(_F2, _grid(lo, hi)).max(axis=1)
    misses = 0
    for incumbent in np.quantile(fmax, [0.3, 0.6, 0.9]):
        dropped = np.setdiff1d(np.arange(lo.shape[0]), gopt._kept(ub[:, 0], incumbent))
        misses += int(np.sum(fmax[dropped] > incumbent))
    return misses


def _incumbent_misses(rng) -> int:
    """Offers in random order: the incumbent must end as the largest finite feasible
    value."""
    misses = 0
    for _ in range(50):
        vals = np.concatenate([rng.normal(size=8), [np.inf, np.nan, 5.0]])
        feas = np.concatenate([rng.random(8) < 0.6, [True, True, False]])
        order = rng.permutation(vals.size)
        best = -np.inf
        for i in order:
            if gopt._improves(vals[i], bool(feas[i]), best):
                best = vals[i]
        ok = feas & np.isfinite(vals)
        misses += int(best != (vals[ok].max() if ok.any() else -np.inf))
    return misses


def _final_bound_misses(rng) -> int:
    """Small branch and bound runs (no local solver): the proven bound must be at least
    the sampled max of f over the box, the attained value at most it."""
    box = (np.array([-1.5, -1.5]), np.array([1.5, 1.5]))
    misses = 0
    # (the plateau with one start: the incumbent rises to the max after the root is split)
    for fun, budgets, starts in ((_F2, (40, 400, 4000), 4), (_PLATEAU, (400,), 1)):
        itv = IntervalFunction(fun)
        true_max = float(_values(fun, _grid(box[0][None], box[1][None], 301)).max())
        for budget in budgets:
            res = gopt.global_max(
                None, box, upper_bound=lambda lo, hi, g=itv: g.enclose(lo, hi)[1][:, 0],
                evaluate=lambda x, f=fun: float(f(x)), max_boxes=budget, rel_gap=1e-3,
                seed=1, n_starts=starts, batch_size=8)
            misses += int(res.upper < true_max - 1e-12)
            misses += int(res.attained > true_max + 1e-3)
    return misses


_GLOBALOPT_CHECKS = {"exclusion": _exclusion_misses, "discard": _discard_misses,
                     "incumbent": _incumbent_misses, "final": _final_bound_misses}


def _exclude_by_centre(gl, gh):
    mid = 0.5 * (gl + gh)
    return (np.abs(mid) > 0.05).any(axis=1)


_GLOBALOPT_MUTANTS = {
    "constraint exclusion from the centre value": (
        "exclusion", lambda mp: mp.setattr(gopt, "_excluded", _exclude_by_centre)),
    "discard within 5% of the incumbent": (
        "discard", lambda mp: mp.setattr(
            gopt, "_kept", lambda ub, inc: np.flatnonzero(ub > inc + 0.05 * abs(inc)))),
    "discard all but the best half": (
        "discard", lambda mp: mp.setattr(
            gopt, "_kept", lambda ub, inc: np.flatnonzero(
                (ub > inc) & (ub >= np.median(ub))))),
    "discard in the final run within 5%": (
        "final", lambda mp: mp.setattr(
            gopt, "_kept", lambda ub, inc: np.flatnonzero(ub > inc + 0.05 * abs(inc)))),
    "incumbent without the feasibility test": (
        "incumbent", lambda mp: mp.setattr(
            gopt, "_improves", lambda v, ok, inc: bool(np.isfinite(v) and v > inc))),
    "incumbent accepts infinite values": (
        "incumbent", lambda mp: mp.setattr(
            gopt, "_improves", lambda v, ok, inc: bool(ok and v > inc))),
    "final bound from the live boxes only": (
        "final", lambda mp: mp.setattr(gopt, "_proven_upper", lambda top, att: top)),
    "final bound from the incumbent only": (
        "final", lambda mp: mp.setattr(gopt, "_proven_upper", lambda top, att: att)),
}


@pytest.mark.parametrize("check", sorted(_GLOBALOPT_CHECKS))
def test_branch_and_bound_rules_pass_their_checks(check):
    assert _GLOBALOPT_CHECKS[check](np.random.default_rng(5)) == 0


@pytest.mark.parametrize("mutant", sorted(_GLOBALOPT_MUTANTS))
def test_branch_and_bound_mutant_is_detected(monkeypatch, mutant):
    check, install = _GLOBALOPT_MUTANTS[mutant]
    install(monkeypatch)
    assert _GLOBALOPT_CHECKS[check](np.random.default_rng(5)) > 0, mutant
