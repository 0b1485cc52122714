"""Bounds of chapters 2-3 of the Gunawardana thesis against closed forms and dense sampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robocert.certifier.bounds import (
    BetaBound,
    BoundContext,
    BoundOptions,
    C4Bound,
    GammaBound,
    Sigma1Bound,
    Sigma2Bound,
    christoffel_sound_bounds,
    expand,
    lemma35_b,
    theorem33_c4,
)
from robocert.certifier.classes import classify
from robocert.certifier.gains import (
    certified_value,
    check_pd_gravity,
    check_tomei,
    pd_gravity_gains,
    tomei_delta,
    tomei_delta_min,
)
from robocert.dynamics import load_robot
from robocert.errors import CertificateError, ControllerGainError, ModelError
from tests.conftest import ROBOTS

G = 9.81
FAST = BoundOptions(starts=4, samples=800, verify_samples=2000, grid_points=20000,
                    christoffel_starts=1)
NAMES = ["rr", "pendulum", "rp_fig1_2", "rp_fig2_2", "rp_fig3_2", "rp_fig3_3", "rp_fig3_4"]


def bounds_of(name: str, options: BoundOptions = FAST) -> tuple:
    robot = load_robot(ROBOTS / f"{name}.toml")
    cl = classify(robot)
    ctx = BoundContext(robot, cl, options)
    kinds = [Sigma1Bound(), Sigma2Bound(), GammaBound(), BetaBound()]
    if not cl.bgj:
        kinds.append(C4Bound())
    return robot, cl, ctx, {b.name: b.compute(ctx) for b in kinds}


CACHE: dict[str, tuple] = {}


def cached(name: str) -> tuple:
    if name not in CACHE:
        CACHE[name] = bounds_of(name)
    return CACHE[name]


def test_rr_gamma_closed_form():
    """Section 2.4: Theorem 2.1 gives ||P_bar|| = ||[[1, sqrt2], [1, 0]]|| m2 a1 lc2 =
    1.8478 m2 a1 lc2 (kept as ``formula``); the Frobenius bound sqrt(3) m2 a1 lc2 (the
    Coriolis Gram search; the Fourier expansion gives it with a rounding margin) is tighter,
    and the certificate's value, max ||C||_2 = 1.6445 m2 a1 lc2 to 1 % (the spectral
    search), tighter still.

    With k = m2 a1 lc2 and h = k sin q2 the RR arm has c_121 = c_211 = c_221 = -h,
    c_112 = h and the other symbols 0 (C[a, b] = sum_i c_iba qd_i), so
    C(q, qdot) = h [[-qd2, -(qd1 + qd2)], [qd1, 0]]
    and ||C||_F^2 = h^2 (qd2^2 + (qd1 + qd2)^2 + qd1^2) = h^2 qdot^T [[2, 1], [1, 2]] qdot.
    G(q) = k^2 sin^2 q2 [[2, 1], [1, 2]]; sin^2 q2 = 1/2 - (e^{2iq2} + e^{-2iq2}) / 4 has
    absolute coefficients summing to 1, so G_bar = k^2 [[2, 1], [1, 2]] with norm 3 k^2
    and gamma <= sqrt(3) k.
    """
    robot, _, _, res = cached("rr")
    k = 0.25 * 0.7 * 3.0
    assert np.sqrt(2 + np.sqrt(2)) == pytest.approx(1.8478, abs=1e-4)
    # the value is the spectral search's: within 1 % above the true max ||C||_2 =
    # 1.6445 k (closed form in tests/test_coriolis_spectral.py); the Gram search reaches
    # the Frobenius sqrt(3) k, to one ulp, below the Fourier expansion's rounding margin
    cands = res["gamma"].details["proven_candidates"]
    assert res["gamma"].details["value_from"] == "coriolis_spectral"
    assert 1.64449 * k <= res["gamma"].value <= 1.01 * 1.64450 * k
    assert cands["coriolis_gram"] == pytest.approx(np.sqrt(3.0) * k, rel=1e-8)
    assert np.sqrt(3.0) * k <= cands["coriolis_gram"] < cands["frobenius_expansion"]
    assert res["gamma"].proven and res["gamma"].value < res["gamma"].formula
    assert res["gamma"].formula == pytest.approx(np.sqrt(2 + np.sqrt(2)) * k, rel=1e-8)
    # the closed form of C above, evaluated numerically, is the model's C
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.standard_normal(2)
        h = k * np.sin(q[1])
        np.testing.assert_allclose(robot.C(q, qd), h * np.array([[-qd[1], -qd[0] - qd[1]],
                                                                  [qd[0], 0.0]]), atol=1e-12)
    # the branch and bound meets Theorem 2.1's closed form inside the expansion's margin
    assert res["gamma"].details["proven_candidates"]["branch_and_bound"] == pytest.approx(
        np.sqrt(2 + np.sqrt(2)) * k, rel=1e-8)
    # Christoffel bounds: c_bar = m2 a1 lc2 exactly where the symbol is +-k sin q2.
    exp = expand(robot, "christoffel", 2, robot.lower, robot.upper)
    cbar = christoffel_sound_bounds(exp, 2)
    expected = np.zeros((2, 2, 2))
    for i, j, kk in [(0, 0, 1), (0, 1, 0), (1, 0, 0), (1, 1, 0)]:
        expected[i, j, kk] = k
    np.testing.assert_allclose(cbar, expected, atol=1e-9)


def test_rr_gamma_attained_against_dense_search():
    """max over q, unit qdot of ||C|| = k max_phi ||[[-b, -(a+b)], [a, 0]]|| (sin q2 = 1)."""
    _, _, _, res = cached("rr")
    k = 0.25 * 0.7 * 3.0
    phi = np.linspace(0, np.pi, 200001)
    a, b = np.cos(phi), np.sin(phi)
    mats = np.stack([np.stack([-b, -(a + b)], -1), np.stack([a, 0 * a], -1)], -2)
    dense = k * np.linalg.norm(mats, 2, axis=(1, 2)).max()
    assert res["gamma"].attained == pytest.approx(dense, rel=1e-6)
    assert abs(np.sin(res["gamma"].witness[1])) == pytest.approx(1.0, abs=1e-6)


def test_fig2_2_gamma_zero_and_constant_inertia():
    _, cl, _, res = cached("rp_fig2_2")
    assert cl.bd and res["gamma"].value == pytest.approx(0.0, abs=1e-12)
    d11 = 5 * 0.25 ** 2 + 4 * 0.5 ** 2 + 0.03 + 0.01
    assert res["sigma1"].value == pytest.approx(min(d11, 4.0), rel=1e-8)
    assert res["sigma2"].value == pytest.approx(max(d11, 4.0), rel=1e-8)
    assert res["sigma1"].proven and res["sigma2"].proven


def test_puma_beta_formula_by_hand():
    """Section 3.3.3 with the PUMA file (Table 3.3, a3 = -0.0203 m).

    Our b is 48.017; the thesis prints 47.92. Its own intermediate numbers reproduce
    47.92 (b_bar2 = 45.56, b_bar3 = 8.58 in eq. 3.41); recomputing b_bar2 from the listed
    terms gives 45.61, and eq. 3.21 asks c_bar_{2,2} = sqrt(c2x^2 + c2y^2) = 0.06826 where
    the thesis writes 0.068: with both, b_bar2 = 45.659 and b = 48.017.
    """
    robot = load_robot(ROBOTS / "puma560.toml")
    b, info = lemma35_b(robot)
    m = [0.0, 17.4, 4.8, 0.8, 0.3, 0.1]
    mbar = [sum(m[i:]) for i in range(6)]
    d24 = np.hypot(0.0203, 0.433)
    c22 = np.hypot(0.068, 0.006)
    bb2 = G * (mbar[2] * 0.432 + mbar[3] * d24 + m[1] * c22 + m[2] * 0.070 + m[3] * 0.019
               + m[5] * 0.032)
    bb3 = G * (mbar[3] * d24 + m[2] * 0.070 + m[3] * 0.019 + m[5] * 0.032)
    bb4 = bb5 = G * m[5] * 0.032
    assert info["mu"]["1"] == pytest.approx(0.0, abs=1e-12)
    assert info["b_bar"]["2"] == pytest.approx(bb2, rel=1e-9)
    assert info["b_bar"]["3"] == pytest.approx(bb3, rel=1e-9)
    hand = np.sqrt(bb2 ** 2 + 3 * bb3 ** 2 + 5 * bb4 ** 2 + 7 * bb5 ** 2)  # eq. 3.41
    assert b == pytest.approx(hand, rel=1e-8)
    assert b == pytest.approx(48.017, abs=1e-3)
    assert np.sqrt(45.56 ** 2 + 3 * 8.58 ** 2) == pytest.approx(47.92, abs=5e-3)


def test_fig3_2_c4_theorem_3_3():
    """Section 3.4.2. Lemma 3.6 D bounds the (1, 2) entry by m2 g (it is -m2 g sin q1,
    eq. 3.40); the thesis sets it to 0 and gets c4 = 78.97, which happens to equal the true
    maximum at q = (0, 1.5). Theorem 3.3 as proven gives b + m2 g sqrt(q2bar^2 + 2)."""
    robot, cl, ctx, res = cached("rp_fig3_2")
    c4, info = theorem33_c4(robot, ctx.ws_bgj)
    b = G * (5 * 0.25 + 4 * 0.2)
    assert info["u"]["2"] == pytest.approx(4 * G * np.sqrt(1.5 ** 2 + 2), rel=1e-9)
    assert c4 == pytest.approx(b + 4 * G * np.sqrt(1.5 ** 2 + 2), rel=1e-8)
    seed = b + 4 * G * 1.5
    assert seed == pytest.approx(78.97, abs=5e-3)
    assert res["c4"].attained == pytest.approx(seed, rel=1e-8)
    assert res["c4"].scope == "local" and res["c4"].limits == {"q2": [-1.5, 1.5]}
    assert res["c4"].attained <= res["c4"].value <= c4
    assert res["beta"].value is None and res["beta"].scope == "none"


def violations(robot, res: dict, q: np.ndarray, qd: np.ndarray) -> list[str]:
    """Names of bounds that some sampled (q, qdot) breaks."""
    n = robot.n
    dmat = np.asarray(robot.fast("D").batch(q)).reshape(-1, n, n)
    lam = np.linalg.eigvalsh(dmat)
    cm = np.asarray(robot.fast("C").batch(q, qd)).reshape(-1, n, n)
    cnorm = np.linalg.norm(cm, 2, axis=(1, 2)) / np.linalg.norm(qd, axis=1)
    hess = np.asarray(robot.fast("dg").batch(q)).reshape(-1, n, n)
    hnorm = np.abs(np.linalg.eigvalsh(hess)).max(axis=1)
    bad = []
    tol = 1e-9
    for name, r in res.items():
        if r.value is None:
            continue
        if name == "sigma1" and lam[:, 0].min() < r.value - tol:
            bad.append(name)
        if name == "sigma2" and lam[:, -1].max() > r.value + tol:
            bad.append(name)
        if name == "gamma" and cnorm.max() > r.value * (1 + tol) + tol:
            bad.append(name)
        if name in ("beta", "c4") and hnorm.max() > r.value * (1 + tol) + tol:
            bad.append(name)
    return bad


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), scale=st.floats(0.1, 10.0))
def test_sampling_never_beats_certified(name, seed, scale):
    """10 examples x 1000 configurations (and velocities) per robot, inside W."""
    robot, _, ctx, res = cached(name)
    ws = ctx.ws_bgj if not ctx.classes.bgj else ctx.ws_bd
    rng = np.random.default_rng(seed)
    q = ws.lower + (ws.upper - ws.lower) * rng.random((1000, robot.n))
    q[:4] = [r.witness for r in res.values() if r.witness is not None][:4]
    qd = scale * rng.standard_normal((1000, robot.n))
    assert violations(robot, res, q, qd) == []
    for r in res.values():
        if r.value is not None and r.attained is not None:
            if r.name == "sigma1":
                assert r.value <= r.attained
            else:
                assert r.attained <= r.value * (1 + 1e-9) + 1e-12


@pytest.mark.parametrize("name", ["rr", "rp_fig3_2"])
def test_wrong_bound_is_caught(name):
    import copy

    robot, _, ctx, res = cached(name)
    rng = np.random.default_rng(1)
    q = ctx.ws_bgj.lower + (ctx.ws_bgj.upper - ctx.ws_bgj.lower) * rng.random((10000, robot.n))
    q[0] = res["gamma"].witness
    qd = rng.standard_normal((10000, robot.n))
    qd[0] = res["gamma"].details["witness_qdot"]
    q[1] = res["sigma1"].witness
    for key in ("gamma", "sigma1"):
        wrong = copy.deepcopy(res)
        att = wrong[key].attained
        wrong[key].value = att * (0.99 if key == "gamma" else 1.01)
        assert key in violations(robot, wrong, q, qd)


def test_puma_sigma_beta_sound_by_sampling():
    # a small branch-and-bound budget: its sigma1 (a proven 0.12-0.17, above the Lipschitz
    # grid's 0.053) still wins and is checked by the dense sample with the others
    robot, cl, ctx, res = bounds_of("puma560", BoundOptions(
        starts=3, samples=500, bnb_max_boxes=4000, bnb_christoffel_boxes=200))
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (10000, 6))
    qd = rng.standard_normal((10000, 6))
    assert violations(robot, {k: res[k] for k in ("sigma1", "sigma2", "gamma", "beta")},
                      q, qd) == []
    assert res["beta"].formula == pytest.approx(48.017, abs=1e-3)
    assert res["beta"].attained <= res["beta"].value <= res["beta"].formula
    assert res["sigma1"].proven and 0.1 < res["sigma1"].value <= res["sigma1"].attained
    assert res["sigma1"].details["value_from"] == "branch_and_bound"
    assert res["gamma"].attained <= res["gamma"].value <= res["gamma"].formula
    # sigma1 is minimised: its proven end is a lower bound; the maximised ones have upper
    assert res["sigma1"].upper is None and res["sigma1"].lower == res["sigma1"].value
    assert res["sigma1"].lower <= float(np.linalg.eigvalsh(robot.D(q[0]))[0])
    d = res["sigma1"].to_dict()
    assert "upper" not in d and d["lower"] == res["sigma1"].value
    for name in ("sigma2", "beta"):
        assert res[name].lower is None and res[name].upper >= res[name].attained
        assert "lower" not in res[name].to_dict()


def test_not_proven_sigma1_is_labelled_and_checked():
    """A coarse Lipschitz grid proves nothing for the PUMA: the fallback is labelled."""
    robot = load_robot(ROBOTS / "puma560.toml")
    ctx = BoundContext(robot, classify(robot), BoundOptions(
        starts=3, samples=500, grid_points=2000, branch_and_bound=False))
    res = Sigma1Bound().compute(ctx)
    assert not res.proven and res.method.startswith("NOT PROVEN")
    assert res.value == pytest.approx(0.98 * res.attained)
    assert res.value <= res.details["verify_min"]
    assert res.details["proven_candidates"]["lipschitz_grid"] <= 0


def test_degree_too_low_is_detected():
    robot = load_robot(ROBOTS / "rr.toml")
    with pytest.raises(ModelError, match="does not reproduce the model"):
        expand(robot, "D", 0, robot.lower, robot.upper)


def test_expansion_grid_size_is_capped():
    # degree 2: 5 nodes per revolute joint the symbolic D mentions (both), 4 entries each
    robot = load_robot(ROBOTS / "rr.toml")
    with pytest.raises(ModelError, match=r"expansion of D needs 5 x 5 grid points x 4 entries "
                                         r"= 100 values \(limit 99\)"):
        expand(robot, "D", 2, robot.lower, robot.upper, max_values=99)
    assert expand(robot, "D", 2, robot.lower, robot.upper, max_values=100).grid.shape == (25, 2)


def test_gain_conditions():
    with pytest.raises(ControllerGainError, match=r"k_pi > beta .*beta=5"):
        check_pd_gravity([6.0, 4.0], 5.0, 2)
    kp = pd_gravity_gains(5.0, 2, margin=0.1)
    np.testing.assert_allclose(np.diag(kp), [5.5, 5.5])
    dmin = tomei_delta_min(1.0, 2.0, 3.0, 4.0, 1.0, 2)
    # max{2*2/sqrt(1*4), (1/(2*4) + 8 + 3/sqrt2)/1}
    assert dmin == pytest.approx(max(2.0, 1 / 8 + 8 + 3 / np.sqrt(2)))
    with pytest.raises(ControllerGainError, match=r"eq\. 1\.6.*delta=5"):
        check_tomei(5.0, 1.0, 2.0, 3.0, 3.5, 4.0, 1.0, 2)
    assert check_tomei(11.0, 1.0, 2.0, 3.0, 3.5, 4.0, 1.0, 2) == pytest.approx(dmin)
    with pytest.raises(ControllerGainError, match="positive definite"):
        tomei_delta_min(1.0, 2.0, 3.0, 4.0, -1.0, 2)


def test_gains_from_certificate():
    robot, cl, ctx, res = cached("rr")
    cert = {"robot": "rr", "n": 2, "bounds": {k: r.to_dict() for k, r in res.items()}}
    beta = certified_value(cert, "beta")
    assert beta == res["beta"].value
    delta = tomei_delta(cert, 1.5 * beta, 2.0)
    assert delta == pytest.approx(1.1 * tomei_delta_min(res["sigma1"].value,
                                                        res["sigma2"].value,
                                                        res["gamma"].value, 1.5 * beta, 2.0, 2))
    cert["bounds"]["sigma1"]["proven"] = False
    with pytest.raises(CertificateError, match="sigma1 = .* is not proven"):
        tomei_delta(cert, 1.5 * beta, 2.0)
    local = {"robot": "x", "bounds": {"c4": {"value": 3.0, "proven": True, "scope": "local",
                                             "limits": {"q2": [-1, 1]}}}}
    with pytest.raises(CertificateError, match="c4 is local"):
        certified_value(local, "c4")
    with pytest.raises(CertificateError, match="no value for beta"):
        certified_value({"robot": "x", "bounds": {}}, "beta")
