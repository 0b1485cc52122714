"""Proven certificate quantities against closed forms and very dense sampling.

:func:`sample_violations` is the reusable check: a proven ``upper`` must not be exceeded
by any sample, and the best sample (refined by Nelder-Mead) must come close to
``attained``, which shows that the sampling is dense enough to catch a bound that is too
small; the mutation tests feed it shrunk bounds and expect it to object.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize

from robocert.certifier.proven import (
    prove_b,
    prove_c1,
    prove_christoffel_maxima,
    prove_gamma,
    prove_hessian_norm,
    prove_inertia_eigs,
    reduced_christoffel,
    reduced_inertia,
    serial_box,
)
from robocert.dynamics import load_robot
from robocert.dynamics.rpdr import rpdr_params_from_robot, rpdr_sigma_analytic
from robocert.errors import CertificateError, IntervalError

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
SERIAL = ["pendulum", "rr", "rp_fig1_2", "rp_fig2_2", "rp_fig3_2", "rp_fig3_3", "rp_fig3_4"]
#: Section 5.7 box D' of the Gunawardana thesis (deg).
D_PRIME = (np.radians([-30.0, 150.0, 95.0, -151.0]), np.radians([30.0, 210.0, 151.0, -95.0]))
#: Closed form of section 2.4: ||[[1, sqrt 2], [1, 0]]||_2 = sqrt(2 + sqrt 2) = 1.84776.
RR_GAMMA_FACTOR = float(np.sqrt(2.0 + np.sqrt(2.0)))


def _robot(name: str):
    return load_robot(ROBOTS / f"{name}.toml", compiled=False)


# ----------------------------------------------------------------------------- the check
def sample_violations(upper: float, attained: float, samples: np.ndarray, best: float,
                      close: float = 1e-3, sense: int = 1) -> list[str]:
    """Problems of a proven bound against samples of the bounded quantity.

    Args:
        upper: the proven bound (an upper bound for ``sense = 1``, a lower one for -1).
        attained: the value reached at the witness.
        samples: the quantity at many points of the set.
        best: the best sample after local refinement.
        close: relative distance allowed between ``best`` and ``attained``.
        sense: 1 for a maximum, -1 for a minimum.

    Returns:
        empty when ``attained <= sup <= upper`` is consistent with the samples.
    """
    s = sense
    out = []
    tol = 1e-12 * max(1.0, abs(upper))
    if s * attained > s * upper:
        out.append(f"attained {attained} beyond the bound {upper}")
    worst = float(np.max(s * np.asarray(samples)))
    if worst > s * upper + tol:
        out.append(f"a sample reaches {s * worst}, beyond the bound {upper}")
    if s * best > s * upper + tol:
        out.append(f"the refined sample {best} is beyond the bound {upper}")
    if s * best < s * attained - close * abs(attained) - tol:
        out.append(f"the best sample {best} is far from the attained value {attained}")
    return out


def _grid(lo: np.ndarray, hi: np.ndarray, m: int) -> np.ndarray:
    axes = [np.linspace(a, b, m) for a, b in zip(lo, hi, strict=True)]
    return np.array(list(itertools.product(*axes)))


def _dense(fun_many, lo: np.ndarray, hi: np.ndarray, m: int, sense: int = 1
           ) -> tuple[np.ndarray, float]:
    """Values on a grid of m points per axis, and the best one refined by Nelder-Mead from
    the 4 best grid points (points clipped into the box)."""
    pts = _grid(lo, hi, m)
    vals = fun_many(pts)
    best = float(np.max(sense * vals))
    for i in np.argsort(-sense * vals)[:4]:
        r = minimize(lambda p: -sense * fun_many(np.clip(p, lo, hi)[None])[0], pts[i],
                     method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-13})
        best = max(best, -r.fun)
    return vals, sense * best


def _eig_many(fun: ca.Function, n: int):
    def many(pts: np.ndarray) -> np.ndarray:
        mapped = fun if len(pts) == 1 else fun.map(len(pts))
        m = np.asarray(mapped(pts.T)).T.reshape(len(pts), n, n)
        return np.linalg.eigvalsh(0.5 * (m + np.swapaxes(m, 1, 2)))

    return many


def _christoffel_many(robot, idx: int):
    f = robot.sym.christoffel

    def many(pts: np.ndarray) -> np.ndarray:
        mapped = f if len(pts) == 1 else f.map(len(pts))
        return np.abs(np.asarray(mapped(pts.T)).reshape(-1, len(pts))[idx])

    return many


def _grid_size(n: int) -> int:
    return {1: 20001, 2: 401, 3: 81, 4: 31}[n]


# ---------------------------------------------------------------------------- RR closed form
def test_rr_christoffel_maxima_and_gamma_closed_form():
    robot = _robot("rr")
    m2a1lc2 = 0.25 * 0.7 * 3.0  # = 0.525 kg m^2 (section 2.4)
    res = prove_christoffel_maxima(robot, rel_gap=1e-3)
    assert res.status == "converged"
    nonzero = {(0, 1, 0), (1, 0, 0), (1, 1, 0), (0, 0, 1)}  # c_121, c_211, c_221, c_112
    for i, j, k in itertools.product(range(2), repeat=3):
        if (i, j, k) in nonzero:
            assert res.attained[i, j, k] <= m2a1lc2 * (1 + 1e-12)
            assert m2a1lc2 <= res.upper[i, j, k] <= m2a1lc2 * (1 + 1e-3)
        else:
            assert res.upper[i, j, k] == 0.0
    assert {res.symbol_status[s] for s in [(0, 0, 0), (1, 1, 1), (0, 1, 1)]} == {
        "structural zero"}
    assert res.variables[(0, 1, 0)] == (1,)  # q1 removed: the symbols depend on q2 only
    gamma = prove_gamma(robot, maxima=res, rel_gap=0.01)
    exact = RR_GAMMA_FACTOR * m2a1lc2
    assert abs(RR_GAMMA_FACTOR - 1.8478) < 5e-5  # the seed's printed factor
    assert gamma.status == "converged"
    assert exact * (1 - 1e-12) <= gamma.upper <= exact * 1.01
    assert gamma.attained <= gamma.upper
    np.testing.assert_allclose(gamma.p_bar, m2a1lc2 * np.array([[1, np.sqrt(2)], [1, 0]]),
                               rtol=1e-3, atol=1e-15)


@pytest.mark.parametrize("name", ["puma560", "rr", "rp_fig1_2", "rp_fig3_4"])
def test_reduced_inertia_and_christoffel_equal_the_model(name):
    # the substitutions of reduced_inertia rest on rigid-motion invariances of D
    robot = _robot(name)
    d, q = reduced_inertia(robot)
    c, _ = reduced_christoffel(robot)
    f = ca.Function("reduced", [q], [d, c])
    lo, hi = serial_box(robot)
    pts = np.random.default_rng(3).uniform(lo, hi, size=(20, robot.n))
    for p in pts:
        dv, cv = f(p)
        np.testing.assert_allclose(np.asarray(dv), robot.D(p), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(cv).reshape((robot.n,) * 3, order="F"),
                                   robot.christoffel(p), rtol=0, atol=1e-12)
    if name == "puma560":
        # d_66 is a constant and nothing depends on q1, nor on q6 (axially symmetric link 6)
        assert not ca.depends_on(d[5, 5], q) and not ca.depends_on(d, q[[0, 5]])


# ------------------------------------------------------------------ every example robot
@pytest.mark.parametrize("name", SERIAL)
def test_serial_bounds_against_dense_sampling(name):
    robot = _robot(name)
    n = robot.n
    lo, hi = serial_box(robot)
    m = _grid_size(n)
    beta = prove_hessian_norm(robot, rel_gap=1e-3)
    vals, best = _dense(lambda p: np.abs(_eig_many(robot.sym.dg, n)(p)).max(axis=1), lo, hi, m)
    assert sample_violations(beta.upper, beta.attained, vals, best) == []
    np.testing.assert_allclose(
        np.abs(np.linalg.eigvalsh(robot.dg(beta.witness))).max(), beta.attained, rtol=1e-12)
    eig = prove_inertia_eigs(robot, rel_gap=1e-3)
    lam = _eig_many(robot.sym.D, n)
    vals, best = _dense(lambda p: lam(p)[:, 0], lo, hi, m, sense=-1)
    assert sample_violations(eig.sigma1.lower, eig.sigma1.attained, vals, best,
                             sense=-1) == []
    vals, best = _dense(lambda p: lam(p)[:, -1], lo, hi, m)
    assert sample_violations(eig.sigma2.upper, eig.sigma2.attained, vals, best) == []
    chris = prove_christoffel_maxima(robot, rel_gap=1e-3)
    assert chris.status == "converged"
    for (i, j, k), st in chris.symbol_status.items():
        if st == "structural zero":
            continue
        vals, best = _dense(_christoffel_many(robot, i + n * j + n * n * k), lo, hi, m)
        scale = float(chris.attained.max())
        assert sample_violations(chris.upper[i, j, k], chris.attained[i, j, k], vals, best,
                                 close=1e-3 * scale / max(chris.attained[i, j, k], 1e-300)
                                 ) == [], (i, j, k)


def test_puma_beta_on_a_reduced_budget():
    robot = _robot("puma560")
    lo, hi = serial_box(robot)
    res = prove_hessian_norm(robot, rel_gap=0.01, max_boxes=20_000)
    assert res.variables == (1, 2, 3, 4)  # q1 and q6 do not enter g (structurally)
    assert res.status in ("converged", "budget")
    assert res.upper >= res.attained
    sub = list(res.variables)

    def many(p: np.ndarray) -> np.ndarray:
        full = np.zeros((len(p), 6))
        full[:, sub] = p
        return np.abs(_eig_many(robot.sym.dg, 6)(full)).max(axis=1)

    vals, best = _dense(many, lo[sub], hi[sub], 21)
    assert sample_violations(res.upper, res.attained, vals, best, close=1e-2) == []
    # the closed form b of Lemma 3.5 printed for the PUMA (eq. 3.41): 47.92 >= the true max
    assert best <= 47.92


# ----------------------------------------------------------------------------- RPDR
def _manifold_inverse_norms(robot, m: int) -> tuple[np.ndarray, np.ndarray]:
    """||psi_q'^{-1}|| on the manifold inside D' (both assembly modes), from the closed form
    sigma of eq. 4.23-4.24 on an m x m grid of the actuated box."""
    params = rpdr_params_from_robot(robot)
    lo, hi = D_PRIME
    g = _grid(lo[:2], hi[:2], m)
    pts, vals = [], []
    for mode in (1, -1):
        qf, ok = rpdr_sigma_analytic(g, mode, params)
        qf = qf[ok]
        inside = np.all((qf >= lo - 1e-12) & (qf <= hi + 1e-12), axis=1)
        qf = qf[inside]
        if not len(qf):
            continue
        jac = np.asarray(robot.sym.psi_jac.map(len(qf))(qf.T)).T.reshape(len(qf), 4, 4)
        pts.append(qf)
        vals.append(1.0 / np.linalg.svd(jac, compute_uv=False)[:, -1])
    return np.concatenate(pts), np.concatenate(vals)


def test_rpdr_c1_proven_against_the_manifold():
    robot = _robot("rpdr")
    res = prove_c1(robot, D_PRIME, rel_gap=0.01)
    assert res.status == "converged" and res.gap <= 0.01
    assert np.linalg.norm(robot.phi(res.witness)) <= 1e-8
    pts, vals = _manifold_inverse_norms(robot, 801)
    assert len(pts) > 10_000
    assert sample_violations(res.upper, res.attained, vals, float(vals.max()),
                             close=2e-3) == []
    # The seed prints c1 = 5.7 (section 5.7); the manifold inside D' reaches more:
    assert vals.max() > 5.7 * 1.3


def test_rpdr_b_and_c2_against_dense_sampling():
    robot = _robot("rpdr")
    res = prove_b(robot, D_PRIME, rel_gap=1e-3)
    assert res.status == "converged" and not res.on_manifold
    np.testing.assert_array_equal(res.upper[2:], 0.0)  # rows of the actuated coordinates
    qf = ca.SX.sym("qf", 4)
    jac = robot.sym.psi_jac(qf)
    grads = ca.Function("grads", [qf], [ca.vertcat(*[ca.norm_2(ca.gradient(jac[i, j], qf))
                                                     for i in range(2) for j in range(4)])])
    lo, hi = D_PRIME
    pts = _grid(lo, hi, 31)
    vals = np.asarray(grads.map(len(pts))(pts.T)).reshape(2, 4, -1)
    for i, j in itertools.product(range(2), range(4)):
        v = vals[i, j]
        assert sample_violations(res.upper[i, j], res.attained[i, j], v, float(v.max()),
                                 close=5e-3) == [], (i, j)
    b_sampled = vals.max(axis=2)
    assert np.linalg.norm(b_sampled, 2) <= res.c2.upper
    assert res.c2.attained <= res.c2.upper <= res.c2.attained * 1.01
    on = prove_b(robot, D_PRIME, rel_gap=1e-2, on_manifold=True)
    assert on.on_manifold and np.all(on.upper <= res.upper * (1 + 1e-2))



class _ClosedChainLike:
    """The interface :func:`prove_b` reads from a closed chain: ``n_full``, ``sym.psi_jac``
    and ``sym.phi`` (SX functions of q')."""

    def __init__(self, psi: ca.SX, phi: ca.SX, q: ca.SX) -> None:
        self.n_full = q.numel()
        self.sym = type("Sym", (), {})()
        self.sym.psi_jac = ca.Function("psi_jac", [q], [psi])
        self.sym.phi = ca.Function("phi", [q], [phi])


def _affine_and_cosine(phi_of_q) -> _ClosedChainLike:
    """psi = [[3 q1 + q2, 1], [0, cos q2]]: b_11 = ||(3, 1)|| = sqrt(10) (an affine entry),
    b_22 = max |sin q2|, the constant entries 0."""
    q = ca.SX.sym("q", 2)
    psi = ca.vertcat(ca.horzcat(3 * q[0] + q[1], 1), ca.horzcat(0, ca.cos(q[1])))
    return _ClosedChainLike(psi, phi_of_q(q), q)


def _at_least_sqrt10(x: float) -> bool:
    return Fraction(x) ** 2 >= 10  # exact: x >= sqrt(10)


def test_prove_b_affine_entry_is_the_norm_of_its_gradient():
    # B = diag(sqrt 10, sin 1) over q in [-1, 1]^2, so ||B||_2 = sqrt(10) = 3.1623
    robot = _affine_and_cosine(lambda q: q[0])
    res = prove_b(robot, (-np.ones(2), np.ones(2)), rel_gap=1e-3)
    assert _at_least_sqrt10(res.upper[0, 0]) and res.upper[0, 0] <= np.sqrt(10) * (1 + 1e-12)
    assert res.attained[0, 0] == pytest.approx(np.sqrt(10), rel=1e-15)
    assert np.sin(1.0) <= res.upper[1, 1] <= np.sin(1.0) * (1 + 1e-3)
    assert res.upper[0, 1] == res.upper[1, 0] == 0.0
    assert set(res.entry_status) == set(res.witness) == {(0, 0), (1, 1)}
    assert _at_least_sqrt10(res.c2.upper) and res.c2.upper <= np.sqrt(10) * (1 + 1e-3)
    assert res.status == "converged"


def test_prove_b_on_manifold_without_witness_keeps_the_proven_bound():
    # phi = 1e12 (q1^2 - 2) vanishes on q1 = sqrt(2), where no float is: |phi| > 1e-8 at
    # every float q1, so no search finds a witness, yet the manifold {sqrt 2} x [-1, 1]
    # lies in the box and B on it is diag(sqrt 10, sin 1)
    near = np.array([np.nextafter(np.sqrt(2.0), 0.0), np.sqrt(2.0), np.nextafter(np.sqrt(2.0), 2)])
    assert (1e12 * np.abs(near * near - 2.0) > 1e-8).all()
    robot = _affine_and_cosine(lambda q: 1e12 * (q[0] ** 2 - 2))
    box = (np.array([1.0, -1.0]), np.array([2.0, 1.0]))
    res = prove_b(robot, box, rel_gap=1e-3, on_manifold=True, max_boxes=2_000, n_starts=2)
    assert res.witness == {}
    assert res.entry_status == {(0, 0): "budget", (1, 1): "budget"}
    assert _at_least_sqrt10(res.upper[0, 0]) and res.upper[1, 1] >= np.sin(1.0)
    assert _at_least_sqrt10(res.c2.upper) and res.status == "budget"
    # a box the enclosure of phi proves to miss the manifold: B = 0 there
    off = prove_b(robot, (np.array([1.5, -1.0]), np.array([2.0, 1.0])), on_manifold=True)
    assert set(off.entry_status.values()) == {"infeasible"}
    np.testing.assert_array_equal(off.upper, 0.0)

# --------------------------------------------------------------------------- mutations
def test_shrunk_bounds_are_caught_by_the_check():
    robot = _robot("rr")
    lo, hi = serial_box(robot)
    res = prove_christoffel_maxima(robot, rel_gap=1e-3)
    many = _christoffel_many(robot, 0 + 2 * 1 + 4 * 0)  # c_121
    vals, best = _dense(many, lo, hi, 401)
    up, att = res.upper[0, 1, 0], res.attained[0, 1, 0]
    assert sample_violations(up, att, vals, best) == []
    assert sample_violations(att * (1 - 1e-3), att, vals, best) != []
    # the same bound computed on a smaller box (q2 in [-1.2, 1.2]) misses the maximum
    small_box = (np.array([-np.pi, -1.2]), np.array([np.pi, 1.2]))
    small = prove_christoffel_maxima(robot, small_box, rel_gap=1e-3)
    assert sample_violations(small.upper[0, 1, 0], small.attained[0, 1, 0], vals, best) != []
    # and a shrunk c1
    rpdr = _robot("rpdr")
    c1 = prove_c1(rpdr, D_PRIME, rel_gap=0.01)
    _, v = _manifold_inverse_norms(rpdr, 401)
    assert sample_violations(c1.attained * (1 - 1e-2), c1.attained, v, float(v.max()),
                             close=2e-3) != []


def test_gamma_refinement_on_a_tiny_budget_stays_sound():
    robot = _robot("rr")
    lo, hi = serial_box(robot)
    # outward rounding keeps the enclosures at least one ulp wide: a zero gap is never reached
    first = prove_christoffel_maxima(robot, rel_gap=0.0, abs_gap=0.0, max_boxes=8)
    assert first.status == "budget"
    g = prove_gamma(robot, rel_gap=0.0, abs_gap=0.0, max_boxes=8, refine=2, growth=8)
    assert g.status == "budget"
    assert g.boxes_processed > first.boxes_processed
    assert np.all(g.maxima.upper <= first.upper)
    # dense maxima of every symbol give Theorem 2.1's value, which the proof must cover
    n = robot.n
    sampled = np.zeros((n, n, n))
    for i, j, k in itertools.product(range(n), repeat=3):
        vals, best = _dense(_christoffel_many(robot, i + n * j + n * n * k), lo, hi, 201)
        sampled[i, j, k] = best
        assert best <= g.maxima.upper[i, j, k] * (1 + 1e-12) + 1e-15
    exact = np.linalg.norm(np.sqrt(np.einsum("iba->ab", sampled ** 2)), 2)
    assert g.attained <= exact * (1 + 1e-9) <= g.upper * (1 + 1e-9)
    searched = [key for key, st in first.symbol_status.items() if st != "structural zero"]
    a, b = searched[0], searched[1]
    part = prove_christoffel_maxima(robot, rel_gap=1e-3, symbols=[a])
    assert part.symbol_status[b] == "not searched" and part.symbol_status[a] == "converged"
    assert np.isinf(part.upper[b]) and np.isfinite(part.upper[a])


def test_deterministic():
    robot = _robot("rp_fig3_4")
    a = prove_hessian_norm(robot, rel_gap=1e-3)
    b = prove_hessian_norm(robot, rel_gap=1e-3)
    assert (a.upper, a.attained, a.boxes_processed) == (b.upper, b.attained, b.boxes_processed)
    c = prove_christoffel_maxima(robot, rel_gap=1e-3)
    d = prove_christoffel_maxima(robot, rel_gap=1e-3, processes=2)
    np.testing.assert_array_equal(c.upper, d.upper)
    np.testing.assert_array_equal(c.attained, d.attained)


def test_bad_inputs_raise(tmp_path):
    robot = _robot("rr")
    with pytest.raises(IntervalError, match="box must be two finite arrays of size 2"):
        prove_hessian_norm(robot, (np.zeros(3), np.ones(3)))
    with pytest.raises(IntervalError, match="box must be two finite arrays of size 2"):
        prove_inertia_eigs(robot, (np.ones(2), np.zeros(2)))
    with pytest.raises(IntervalError, match="box_full must have 4 entries per end"):
        prove_c1(_robot("rpdr"), (np.zeros(2), np.ones(2)))
    with pytest.raises(IntervalError, match="box_full must have 4 entries per end"):
        prove_b(_robot("rpdr"), (np.zeros(3), np.ones(3)))
    text = (ROBOTS / "rp_fig3_4.toml").read_text()
    path = tmp_path / "unlimited.toml"
    path.write_text("\n".join(l for l in text.splitlines() if not l.startswith("limits")))
    with pytest.raises(CertificateError, match="prismatic joint 2 .* has no limits"):
        serial_box(load_robot(path, compiled=False))


@pytest.mark.parametrize("name", ["rr", "rp_fig3_2"])
def test_revolute_box_holds_the_real_full_turn(name):
    """W of eq. 1.4 is a float box: its revolute ends must hold -pi and pi themselves, not
    the float np.pi, which is below pi (checked with 200-bit balls), for the searches
    (serial_box) and for the certificate's bounds (Workspace) alike."""
    import flint

    from robocert.certifier.bounds.workspace import Workspace

    robot = _robot(name)
    old, flint.ctx.prec = flint.ctx.prec, 200
    try:
        assert flint.arb(np.pi) < flint.arb.pi()          # why np.pi is not enough
        ws = Workspace.from_robot(robot, False)
        for lo, hi in (serial_box(robot), (ws.lower, ws.upper)):
            rev = [k for k, link in enumerate(robot.desc.links) if link.revolute]
            assert rev
            for k in rev:
                assert flint.arb(float(hi[k])) > flint.arb.pi()
                assert flint.arb(float(lo[k])) < -flint.arb.pi()
                # and no wider than needed: the float next to np.pi
                assert np.nextafter(hi[k], -np.inf) == np.pi and lo[k] == -hi[k]
    finally:
        flint.ctx.prec = old
