"""The matrix Bernstein form of the half-angle substitution
(:mod:`robocert.certifier.proven.bernstein`) and its eigenvalue bound
(:func:`robocert.certifier.interval.matrix.cholesky_eig_lower`).

* the exact pieces: the Bernstein matrix against the Bernstein-Vandermonde system solved in
  rationals, the half-angle polynomials against cos(n theta), sin(n theta) at random angles,
  and each angle's transform, which reproduces every basis function on its box as the
  quotient of two Bernstein sums;
* the shifted-Cholesky bound: A - L I positive semidefinite in exact rational arithmetic
  (so L <= lambda_min(A) exactly), within 1e-9 of lambda_min, below every sampled member
  of an interval matrix, and -inf where no bound is found;
* the bound on the D of a random 5-joint arm (three angles and an offset in D): below
  (above) the least (largest) sampled eigenvalue on boxes of 0.05-2 rad, within 3 % of
  the sampled value on 0.4 rad boxes about the minimiser (the Taylor-vertex bound is
  negative there), and no bound on boxes wider than its limit;
* a function with a true frequency 3 (bounded in magnitude, not contracted): the bound
  stays below the samples;
* each box's bound is bitwise the same alone, in a batch and in chunks;
* the sigma2 split puts wide angle sides first only where the form applies.
"""

from __future__ import annotations

from fractions import Fraction
from math import comb

import casadi as ca
import numpy as np
import pytest

import robocert.certifier.proven.bernstein as bern
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.interval.matrix import cholesky_eig_lower, cholesky_lower_placed
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.inertia_gravity import HESSIAN_FORM, _psd_exact
from robocert.certifier.proven.reduction import _matrix_problem, serial_box
from robocert.certifier.proven.trig_poly import trig_poly
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS
from tests.random_serial import robot_from_seed, write_robot


def _bernstein_basis(deg: int, s: np.ndarray) -> np.ndarray:
    """B_i(s) = C(deg, i) s^i (1 - s)^(deg - i), shape (len(s), deg + 1)."""
    i = np.arange(deg + 1)
    return np.array([comb(deg, k) for k in i]) * s[:, None] ** i * (1 - s[:, None]) ** (deg - i)


@pytest.mark.parametrize("deg", [1, 2, 4, 6])
def test_bernstein_matrix_is_exact(deg: int) -> None:
    """K maps the monomials u^j on [-1, 1] to their Bernstein coefficients: each entry's
    float enclosure holds the rational solution of the Bernstein-Vandermonde system at the
    nodes s = k / deg, and is at most one float wide."""
    lo, hi = bern._bernstein_matrix(deg)
    nodes = [Fraction(k, deg) for k in range(deg + 1)]
    vand = [[comb(deg, i) * s ** i * (1 - s) ** (deg - i) for i in range(deg + 1)]
            for s in nodes]
    for j in range(deg + 1):
        rhs = [(2 * s - 1) ** j for s in nodes]
        sol = _solve(vand, rhs)
        for i in range(deg + 1):
            assert Fraction(lo[i, j]) <= sol[i] <= Fraction(hi[i, j])
            assert hi[i, j] <= np.nextafter(lo[i, j], np.inf)


def _solve(a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Gaussian elimination in rationals."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = next(r for r in range(c, n) if m[r][c] != 0)
        m[c], m[p] = m[p], m[c]
        for r in range(n):
            if r != c and m[r][c] != 0:
                f = m[r][c] / m[c][c]
                m[r] = [x - f * y for x, y in zip(m[r], m[c], strict=True)]
    return [m[i][n] / m[i][i] for i in range(n)]


@pytest.mark.parametrize("d", [1, 2, 3])
def test_half_angle_polynomials(d: int) -> None:
    """(1 + t^2)^d cos(n theta) and (1 + t^2)^d sin(n theta) at t = tan(theta / 2)."""
    theta = np.random.default_rng(d).uniform(-2.5, 2.5, 50)
    t = np.tan(theta / 2)
    poly = bern._half_angle_polys(d)
    val = np.stack([t ** j for j in range(2 * d + 1)], 1) @ poly
    w = (1 + t * t) ** d
    assert np.allclose(val[:, 0], w, rtol=1e-13)
    for n in range(1, d + 1):
        assert np.allclose(val[:, 2 * n - 1], w * np.cos(n * theta), rtol=1e-12, atol=1e-12)
        assert np.allclose(val[:, 2 * n], w * np.sin(n * theta), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("d", [1, 2])
def test_angle_transform_reproduces_the_basis(d: int) -> None:
    """On random boxes, sum_i M_ij B_i(s) / sum_i M_i0 B_i(s) is basis function j (1,
    cos x, sin x, cos 2x, ...) at the angle of s; every weight M_i0 is positive."""
    rng = np.random.default_rng(10 + d)
    lo = rng.uniform(-3, 3, 20)
    hi = lo + rng.uniform(0.01, 2.0, 20)
    ml, mh, ok = bern._angle_transform(d, lo, hi)
    assert ok.all() and (ml[:, :, 0] > 0).all()
    mid = 0.5 * (ml + mh)
    c = 0.5 * (lo + hi)
    h = np.maximum(hi - c, c - lo)
    x = rng.uniform(lo, hi)
    u = np.tan((x - c) / 2) / np.tan(h / 2)
    b = _bernstein_basis(2 * d, (u + 1) / 2)                # (N, 2d + 1)
    val = np.einsum("ni,nij->nj", b, mid)
    ref = [np.ones_like(x)]
    for n in range(1, d + 1):
        ref += [np.cos(n * x), np.sin(n * x)]
    assert np.allclose(val / val[:, :1], np.stack(ref, 1), atol=1e-12)


def _exact(a: np.ndarray) -> list[list[Fraction]]:
    return [[Fraction(v) for v in row] for row in a]


def _shifted(a: np.ndarray, s: float) -> list[list[Fraction]]:
    m = _exact(a)
    for i in range(len(m)):
        m[i][i] -= Fraction(s)
    return m


def test_cholesky_bound_is_exact_and_tight() -> None:
    """Random symmetric matrices, some with lambda_min 1e-6 of lambda_max and some
    indefinite: A - L I is positive semidefinite in rationals (L the lower bound), within
    1e-9 of the float lambda_min times the size of A; the same with the shift placed
    (``cholesky_lower_placed``) at lambda_min, above it (the factorisation breaks down and
    is placed again) and below it (then L is within 1e-9 of the guess), and for -A (an
    upper bound U of lambda_max with U I - A positive semidefinite)."""
    rng = np.random.default_rng(3)
    mats = []
    for k in range(12):
        q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
        lam = np.sort(rng.uniform(-1, 30, 5))
        if k % 3 == 0:
            lam[0] = 1e-6 * lam[-1]
        mats.append((q * lam) @ q.T)
    a = np.array([0.5 * (m + m.T) for m in mats])
    zero = np.zeros_like(a)
    lam = np.linalg.eigvalsh(a)
    size = np.abs(a).sum(axis=2).max(axis=1)
    low = cholesky_eig_lower(a, a)
    placed = [cholesky_lower_placed(a, zero, lam[:, 0] + off) for off in (0.0, 1.0, 30.0)]
    below = cholesky_lower_placed(a, zero, lam[:, 0] - 0.5)
    high = -cholesky_lower_placed(-a, zero, -lam[:, -1])
    for bound in (low, *placed, below):
        for m, b in zip(a, bound, strict=True):
            assert _psd_exact(_shifted(m, b))
        if bound is not below:
            assert (np.abs(bound - lam[:, 0]) <= 1e-9 * size).all()
    assert (np.abs(below - (lam[:, 0] - 0.5)) <= 1e-9 * size).all()
    for m, bound in zip(a, high, strict=True):
        assert _psd_exact(_shifted(-m, -bound))
    assert (np.abs(high - lam[:, -1]) <= 1e-9 * size).all()


def test_cholesky_bound_of_interval_matrices() -> None:
    """Members of [A_c - R, A_c + R] (corners, symmetric): lambda_min >= the bound, also
    with the shift placed 1 below, at and 1 above the float lambda_min of A_c (and
    lambda_max <= the bound for -A); a matrix with a NaN or an infinite end gives -inf."""
    rng = np.random.default_rng(4)
    ac = rng.normal(size=(30, 4, 4))
    ac = ac @ np.swapaxes(ac, 1, 2) + 0.1 * np.eye(4)
    rad = np.abs(rng.normal(size=(30, 4, 4))) * 0.05
    rad = rad + np.swapaxes(rad, 1, 2)
    low = cholesky_eig_lower(ac - rad, ac + rad)
    mid = np.linalg.eigvalsh(ac)
    for off in (-1.0, 0.0, 1.0):
        low = np.maximum(low, cholesky_lower_placed(ac, rad, mid[:, 0] + off))
    high = -cholesky_lower_placed(-ac, rad, -mid[:, -1])
    for _ in range(40):
        sign = rng.choice([-1.0, 1.0], size=(30, 4, 4))
        sign = np.triu(sign) + np.triu(sign, 1).transpose(0, 2, 1)
        lam = np.linalg.eigvalsh(ac + sign * rad)
        assert (lam[:, 0] >= low).all() and (lam[:, -1] <= high).all()
    bad = ac[:2].copy()
    bad[0, 1, 2] = bad[0, 2, 1] = np.nan
    bad[1, 0, 0] = np.inf
    assert (cholesky_eig_lower(bad, bad) == -np.inf).all()


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory):
    """(D function, its TrigPoly, search box, a sampled minimiser) of random arm 2."""
    robot = load_robot(write_robot(robot_from_seed(2), tmp_path_factory.mktemp("arm")),
                       compiled=False)
    f, variables = _matrix_problem(robot, "D")
    lo, hi = serial_box(robot)
    box = (lo[variables], hi[variables])
    pts = np.random.default_rng(0).uniform(box[0], box[1], (100_000, len(variables)))
    lam = _eigs(f, pts)[:, 0]
    return f, trig_poly(IntervalFunction(f)), box, pts[lam.argmin()]


def _eigs(f: ca.Function, pts: np.ndarray) -> np.ndarray:
    mats = np.asarray(f.map(len(pts))(pts.T)).T.reshape(len(pts), *f.size_out(0))
    return np.linalg.eigvalsh(mats)


def _boxes(centre: np.ndarray, box: tuple[np.ndarray, np.ndarray], width: float, n: int,
           seed: int) -> tuple[np.ndarray, np.ndarray]:
    c = centre + np.random.default_rng(seed).uniform(-width / 2, width / 2, (n, centre.size))
    return np.maximum(c - width / 2, box[0]), np.minimum(c + width / 2, box[1])


def _sampled(f: ca.Function, lo: np.ndarray, hi: np.ndarray, k: int = 400
             ) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    s = rng.uniform(0, 1, (lo.shape[0], k, lo.shape[1]))
    s[:, :2 ** lo.shape[1]] = ((np.arange(2 ** lo.shape[1])[:, None]
                                >> np.arange(lo.shape[1])) & 1)[None]   # the vertices
    pts = (lo[:, None] + s * (hi - lo)[:, None]).reshape(-1, lo.shape[1])
    e = _eigs(f, pts).reshape(lo.shape[0], k, -1)
    return e[..., 0].min(1), e[..., -1].max(1)


@pytest.mark.parametrize("width", [0.05, 0.4, 1.0, 2.0])
def test_bound_contains_samples(arm, width: float) -> None:
    f, poly, box, centre = arm
    lo, hi = _boxes(centre, box, width, 24, int(width * 100))
    smin, smax = _sampled(f, lo, hi)
    low = bern.bernstein_eig_bound(poly, lo, hi, -1)
    high = bern.bernstein_eig_bound(poly, lo, hi, +1)
    assert np.isfinite(low).all() and np.isfinite(high).all()
    assert (low <= smin).all() and (high >= smax).all()


def test_bound_is_tight_where_taylor_is_not(arm) -> None:
    """0.4 rad boxes about the minimiser: within 3 % of the sampled minimum, where the
    Taylor-vertex form with the trigonometric Hessian is below zero."""
    f, poly, box, centre = arm
    lo, hi = _boxes(centre, box, 0.4, 16, 1)
    smin, _ = _sampled(f, lo, hi)
    low = bern.bernstein_eig_bound(poly, lo, hi, -1)
    assert (low >= smin * (1 - 0.03)).all()
    taylor = FORMS["sym_eig_lower_taylor2_trig"].bounder(IntervalFunction(f))(lo, hi)
    assert (taylor < 0).all()


def test_no_bound_beyond_the_width_limit(arm) -> None:
    """An angle side of 2 pi / 3 + 0.01 rad: -inf / +inf, and the form falls back to the
    Taylor-vertex bound there (finite, below the samples)."""
    f, poly, box, centre = arm
    lo, hi = _boxes(centre, box, 0.3, 4, 2)
    lo[:, 0], hi[:, 0] = -1.0, 1.0 + 2 * bern.MAX_HALF_WIDTH
    lo[:, 3], hi[:, 3] = box[0][3], box[1][3]
    assert (bern.bernstein_eig_bound(poly, lo, hi, -1) == -np.inf).all()
    assert (bern.bernstein_eig_bound(poly, lo, hi, +1) == np.inf).all()
    low = FORMS["sym_eig_lower_bernstein"].bounder(IntervalFunction(f))(lo, hi)
    assert np.isfinite(low).all() and (low <= _sampled(f, lo, hi)[0]).all()


def cubic_matrix() -> ca.Function:
    """[[2 + 2 cos^3 x + 0.5 cos y, 0.3 sin x], [0.3 sin x, 2 + sin^3 x cos y]]."""
    x = ca.SX.sym("x", 2)
    c, s = ca.cos(x[0]), ca.sin(x[0])
    m = ca.vertcat(ca.horzcat(2 + 2 * c * c * c + 0.5 * ca.cos(x[1]), 0.3 * s),
                   ca.horzcat(0.3 * s, 2 + s * s * s * ca.cos(x[1])))
    return ca.Function("m", [x], [m])


def test_frequency_three_is_bounded() -> None:
    """[[2 + 2 cos^3 x + 0.5 cos y, 0.3 sin x], [0.3 sin x, 2 + sin^3 x cos y]]: degree 3
    in x (cos^3 x = (3 cos x + cos 3x) / 4: a tail of frequency 3, bounded in magnitude):
    below the samples on every box."""
    f = cubic_matrix()
    poly = trig_poly(IntervalFunction(f))
    assert poly is not None and poly.d[0] == 3
    lo, hi = _boxes(np.zeros(2), (np.full(2, -3.0), np.full(2, 3.0)), 1.0, 40, 3)
    smin, smax = _sampled(f, lo, hi)
    assert (bern.bernstein_eig_bound(poly, lo, hi, -1) <= smin).all()
    assert (bern.bernstein_eig_bound(poly, lo, hi, +1) >= smax).all()


def test_bound_does_not_depend_on_the_batch(arm) -> None:
    """Each box's bound is bitwise the same alone, in a batch, and in chunks of any size
    (the proof checker re-evaluates recorded boxes in other batches)."""
    _, poly, box, centre = arm
    lo, hi = _boxes(centre, box, 0.3, 20, 4)
    together = bern.bernstein_eig_bound(poly, lo, hi, -1)
    alone = np.concatenate([bern.bernstein_eig_bound(poly, lo[i:i + 1], hi[i:i + 1], -1)
                            for i in range(len(lo))])
    old = bern.PASS_MATRICES
    try:
        bern.PASS_MATRICES = 3 * 625
        chunked = bern.bernstein_eig_bound(poly, lo, hi, -1)
    finally:
        bern.PASS_MATRICES = old
    assert np.array_equal(together, alone) and np.array_equal(together, chunked)


def test_wide_sides_split_first_only_where_the_form_applies() -> None:
    """The sigma2 split score puts angle sides wider than 2 pi / 3 first (widest first) on
    a matrix the form applies to, and is left as it is above its term limit (cos^2 of six
    angles: 5^6 terms)."""
    from robocert.certifier.proven.inertia_gravity import bernstein_first

    def score(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        return np.ones_like(lo)

    wrapped = bernstein_first(IntervalFunction(cubic_matrix()), score)
    lo, hi = np.array([[-3.0, -0.5]]), np.array([[3.0, 0.5]])
    assert wrapped(lo, hi)[0, 0] == 1e100 * 6.0 and wrapped(lo, hi)[0, 1] == 1.0
    x = ca.SX.sym("x", 6)
    prod = ca.cos(x[0]) ** 2
    for k in range(1, 6):
        prod = prod * ca.cos(x[k]) ** 2
    big = IntervalFunction(ca.Function("m", [x], [ca.vertcat(
        ca.horzcat(2 + prod, 0), ca.horzcat(0, 2 - prod))]))
    assert bernstein_first(big, score) is score


def test_width_test_is_the_forms() -> None:
    """``too_wide`` (the split rules' test) holds exactly where the angle transform
    refuses the side, for sides a few ulps either way of 2 pi / 3 and far from it."""
    limit = 2.0 * bern.MAX_HALF_WIDTH
    widths = [limit * (1 + k * 2.0 ** -52) for k in range(-4, 5)] + [0.1, 2.0, 2.2, 6.3]
    lo = np.repeat([-1.0, 0.0, 2.5], len(widths))
    hi = lo + np.tile(widths, 3)
    _, _, ok = bern._angle_transform(2, lo, hi)
    np.testing.assert_array_equal(bern.too_wide(lo, hi), ~ok)
    assert ok.any() and (~ok).any()


@pytest.fixture(scope="module")
def panda_dg() -> tuple[ca.Function, tuple[np.ndarray, np.ndarray]]:
    """The Panda's dg/dq over the six joints it depends on (729 terms per entry)."""
    robot = load_robot(ROBOTS / "panda_overlay.toml", compiled=False)
    f, variables = _matrix_problem(robot, "dg")
    lo, hi = serial_box(robot)
    return f, (lo[variables], hi[variables])


@pytest.mark.parametrize(("width", "rel"), [(1.0, 0.20), (0.4, 0.03)])
def test_beta_form_on_the_panda(panda_dg, width: float, rel: float) -> None:
    """The form of the beta search (HESSIAN_FORM, the spectral norm of the matrix Bernstein
    form) on boxes of the Panda's dg/dq: above the largest |eigenvalue| at the vertices and
    400 samples of each box, within ``rel`` of it (measured on these boxes: 0.3-18 % at 1
    rad, 0-1.6 % at 0.4 rad), and below the centred form the search used before (48-100 %
    and 17-69 % above)."""
    f, box = panda_dg
    itv = IntervalFunction(f)
    centre = np.random.default_rng(3).uniform(box[0] + width / 2, box[1] - width / 2, (8, 6))
    lo, hi = centre - width / 2, centre + width / 2
    smin, smax = _sampled(f, lo, hi)
    sampled = np.maximum(-smin, smax)
    form = FORMS[HESSIAN_FORM].bounder(itv)(lo, hi)
    centred = FORMS["sym_norm_upper_centred"].bounder(itv)(lo, hi)
    assert (form >= sampled).all() and (form <= sampled * (1 + rel)).all()
    assert (form < centred).all()
