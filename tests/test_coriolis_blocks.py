"""gamma from a block of joints and its coupling to the others
(:mod:`robocert.certifier.proven.blocks`).

* the closed form lambda_max([[a, b/2], [b/2, r]]) and the root sum of squares, rounded
  up, against 200-bit ball arithmetic; with any of their upward steps removed some case
  falls below the exact value;
* the coupling bounds B and R against dense sampling of the model's Christoffel symbols:
  on the RR arm with the block {2} they are attained (B = 2 m2 a1 lc2 at q2 = pi / 2, so
  the factor 2 of the cross term is needed), on the PUMA 560 (block {1, 2, 3}) they hold
  and are below 1.3 % and 0.6 % of its gamma;
* on random arm 4 with a block that leaves a strong coupling out, the bound still lies
  above a dense sample of max ||C(q, w)||_2;
* the RR arm with a wheel at its tip (a third joint whose link has no mass and inertia
  about its axis only, so that it does not enter C): the certificate's gamma comes from
  the block {1, 2} with B = R = 0 up to the expansion's margin, within 1 % of the RR closed
  form 1.6445 m2 a1 lc2; ``robocert check`` confirms it, and a forged leaf, enclosure
  value, block or claim one ulp tighter fails it.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from flint import arb, ctx

import robocert.certifier.proven.blocks as blocks
from robocert.certifier.bounds import BoundContext, BoundOptions, GammaBound
from robocert.certifier.bounds.gamma import expansion_gamma
from robocert.certifier.classes import classify
from robocert.certifier.proven.blocks import (
    block_couplings,
    block_gamma,
    choose_block,
    prove_coriolis_blocks,
)
from robocert.certifier.proven.coriolis import coriolis_unfolding
from robocert.cli import main
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS
from tests.random_serial import robot_from_seed, write_robot
from tests.test_coriolis_pencil import sampled_gamma
from tests.test_coriolis_spectral import _rr_closed_form, leaf_and_value_forgeries
from tests.test_proof_check import _check, _copy, _failed, _forge, claim_one_ulp_tighter

#: m2 a1 lc2 of examples/robots/rr.toml (kg m^2).
K_RR = 0.25 * 0.7 * 3.0


def _triples(count: int = 4000) -> np.ndarray:
    rng = np.random.default_rng(11)
    t = np.exp(rng.uniform(-8.0, 3.0, (count, 3)))
    t[::7, 1] = 0.0                                       # no coupling: max(a, r)
    t[::5, 2] = t[::5, 0]                                 # a = r
    return t


def _lam(a: float, b: float, r: float) -> arb:
    half = (arb(a) + arb(r)) / 2
    return half + (((arb(a) - arb(r)) / 2) ** 2 + (arb(b) / 2) ** 2).sqrt()


def test_closed_forms_round_up_against_arb(monkeypatch) -> None:
    old, ctx.prec = ctx.prec, 200
    try:
        triples = _triples()
        for a, b, r in triples:
            got, exact = block_gamma(a, b, r), _lam(a, b, r)
            assert arb(got) >= exact and got <= float(exact) * (1 + 8 * 2.0**-52), (a, b, r)
        norms = np.exp(np.random.default_rng(12).uniform(-30.0, 5.0, (300, 6)))
        for row in norms:
            exact = sum((arb(float(v)) ** 2 for v in row), arb(0)).sqrt()
            assert arb(blocks._root_sum_squares(row)) >= exact
        # with the upward steps removed, some case is below its exact value
        monkeypatch.setattr(blocks, "next_up", lambda x: x)
        assert any(not arb(block_gamma(a, b, r)) >= _lam(a, b, r) for a, b, r in triples)
        assert any(not arb(blocks._root_sum_squares(row))
                   >= sum((arb(float(v)) ** 2 for v in row), arb(0)).sqrt() for row in norms)
    finally:
        ctx.prec = old


@pytest.mark.parametrize("args", [(-1.0, 0.0, 0.0), (1.0, np.nan, 0.0), (1.0, 0.0, np.inf)])
def test_closed_form_refuses_what_it_does_not_bound(args) -> None:
    with pytest.raises(ValueError, match="block_gamma needs finite non-negative a, b, r"):
        block_gamma(*args)


@pytest.mark.parametrize("block", [[], [1, 0], [0, 0], [2], [-1]])
def test_a_block_is_an_increasing_list_of_joints(block) -> None:
    with pytest.raises(ValueError, match=r"a block is a non-empty increasing list of "
                                         r"joints in 0\.\.1"):
        block_couplings(np.zeros((2, 2, 2)), block)


def _symbols(robot, count: int, seed: int) -> np.ndarray:
    """c[s, i, j, k] = c_ijk (0-based) at ``count`` random configurations."""
    m, q = coriolis_unfolding(robot)                    # m[k n + j, i] = c_ijk
    f = ca.Function("m", [q], [m])
    n = robot.n
    qs = np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, n))
    return np.array([np.asarray(f(x)).reshape(n, n, n).transpose(2, 1, 0) for x in qs])


def _sampled_couplings(c: np.ndarray, block: list[int], seed: int) -> tuple[float, float]:
    """The largest ||h_ab|| / (s t) and ||h_bb|| / t^2 over the sampled symbols ``c`` and
    random unit x_a, x_b (module docstring of the blocks)."""
    n = c.shape[1]
    rest = [j for j in range(n) if j not in block]
    rng = np.random.default_rng(seed)
    best_b = best_r = 0.0
    for cs in c:
        for _ in range(40):
            xa = rng.standard_normal(len(block))
            xb = rng.standard_normal(len(rest))
            xa, xb = xa / np.linalg.norm(xa), xb / np.linalg.norm(xb)
            cross = 2.0 * np.einsum("ijk,i,j->k", cs[np.ix_(block, rest, range(n))], xa, xb)
            own = np.einsum("ijk,i,j->k", cs[np.ix_(rest, rest, range(n))], xb, xb)
            best_b, best_r = max(best_b, np.linalg.norm(cross)), max(best_r,
                                                                      np.linalg.norm(own))
    return best_b, best_r


def _context(robot):
    return BoundContext(robot, classify(robot, seed=0), BoundOptions())


def test_rr_couplings_are_attained() -> None:
    """RR arm, block {2}: c_211 = c_121 = -h, c_221 = -h, c_112 = h (h = K sin q2), so the
    cross term 2 c_21k x2 x1 has norm 2 K s t at q2 = pi / 2 and the rest's c_11k x1^2 norm
    K t^2: B = 2 K and R = K, up to the expansion's margin."""
    robot = load_robot(ROBOTS / "rr.toml", compiled=False)
    _, _, c_bar = expansion_gamma(_context(robot))
    b, r = block_couplings(c_bar, [1])
    assert b == pytest.approx(2 * K_RR, rel=1e-8) and r == pytest.approx(K_RR, rel=1e-8)
    sb, sr = _sampled_couplings(_symbols(robot, 200, 1), [1], 2)
    assert sb <= b and sr <= r
    assert sb >= 0.995 * b and sr >= 0.995 * r


def test_puma_block_and_couplings() -> None:
    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    ctx = _context(robot)
    _, _, c_bar = expansion_gamma(ctx)
    att = 1.7945901251267637                 # max ||C||_2 of the certificate's multi-start
    assert choose_block(c_bar, att, 0.01) == [0, 1, 2]
    b, r = block_couplings(c_bar, [0, 1, 2])
    assert b < 0.013 * att and r < 0.006 * att
    sb, sr = _sampled_couplings(_symbols(robot, 150, 3), [0, 1, 2], 4)
    assert sb <= b and sr <= r
    # the bound's excess over A: at most (B/2)^2 / (A - R), 0.004 % here
    assert block_gamma(att, b, r) < att * (1 + 4e-5)


def test_bound_holds_with_a_strong_coupling_left_out(tmp_path) -> None:
    """Random arm 4 (R-P-P-P-P) with the block {1, 2, 3}: the coupling to joints 4 and 5
    is large, so the bound is loose, and above every sampled ||C(q, w)||_2."""
    robot = load_robot(write_robot(robot_from_seed(4), tmp_path), compiled=False)
    ctx = _context(robot)
    _, _, c_bar = expansion_gamma(ctx)
    box = (ctx.ws_bd.lower, ctx.ws_bd.upper)
    res = prove_coriolis_blocks(robot, box, rel_gap=0.05, max_boxes=3000, c_bar=c_bar,
                                block=[0, 1, 2])
    block, b, r = list(res.block), res.coupling, res.rest
    assert block == [0, 1, 2] and b > 0.1 * res.upper
    sampled = sampled_gamma(robot, box)
    assert res.attained <= sampled <= res.upper
    assert res.upper >= block_gamma(res.attained, b, r)


# ------------------------------------------------------------------------ the certificate
WHEEL = '''
[[link]]
name = "wheel"
joint = "R"
alpha = 0.0      # deg
a = 6.0          # m (the tip of link 2)
d = 0.0          # m
theta = 0.0      # deg
mass = 0.0       # kg
com = [0.0, 0.0, 0.0]        # m
inertia = [0.0, 0.0, 0.05]   # kg m^2 about the wheel's axis
'''

SMALL = ("starts = 2\nsamples = 200\nverify_samples = 200\ngrid_points = 2000\n"
         "christoffel_starts = 1\nplots = false\n")


@pytest.fixture(scope="module")
def rr_wheel(tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("rr_wheel")
    text = (ROBOTS / "rr.toml").read_text().replace('name = "RR arm (Fig. 2.3)"',
                                                    'name = "RR arm with a wheel"')
    (folder / "rr_wheel.toml").write_text(text + WHEEL)
    task = folder / "task.toml"
    task.write_text(f'robot = "{folder / "rr_wheel.toml"}"\n\n[certify]\n{SMALL}')
    assert main(["certify", str(task), "--out", str(folder / "out")]) == 0
    return folder / "out"


def test_wheel_gamma_from_the_block(rr_wheel, tmp_path, capsys) -> None:
    cert = json.loads((rr_wheel / "certificate.json").read_text())
    gamma = cert["bounds"]["gamma"]
    details = gamma["details"]
    assert details["value_from"] == "coriolis_blocks"
    assert details["coriolis_blocks"]["block"] == [1, 2]
    assert details["coriolis_blocks"]["coupling"] < 1e-7
    assert details["coriolis_blocks"]["rest"] < 1e-7
    exact = _rr_closed_form() * K_RR
    assert exact <= gamma["value"] <= 1.01 * exact
    # within the gap: the Christoffel and Gram searches are not run
    assert not {"coriolis_gram", "branch_and_bound"} & set(details["proven_candidates"])
    entry = leaf_and_value_forgeries(rr_wheel, tmp_path, capsys, "coriolis_blocks", "x",
                                     kind="block_cover", n=3)
    assert entry["inputs"] == {"seed": 0, "block": [0, 1]}


@pytest.mark.parametrize(("block", "message"), [
    ([0, 0], "the proof's block [0, 0] is not an increasing list of fewer than 3 joints"),
    ([0, 1, 2], "the proof's block [0, 1, 2] is not an increasing list of fewer than 3"),
    ([1], "the cover spans coordinates [1, 3], but ||C(q, x) x||_2 over x at rest outside "
          "joints [2] is a function of [1]"),
])
def test_forged_block_fails(rr_wheel, tmp_path, capsys, block, message) -> None:
    out = _copy(rr_wheel, tmp_path / "block")
    _forge(out, proofs=lambda d: d["gamma"]["inputs"].__setitem__("block", block))
    code, text = _check(out, capsys)
    assert code == 1 and _failed("gamma", text) and message in text, text


def test_wheel_claim_one_ulp_tighter_fails(rr_wheel, tmp_path, capsys) -> None:
    code, text = claim_one_ulp_tighter(rr_wheel, tmp_path, "gamma", capsys)
    assert code == 1 and _failed("gamma", text), text
    assert "lambda_max([[A, B/2], [B/2, R]]) of the largest leaf bound" in text, text
    assert "above the claimed bound" in text, text


def test_the_wheel_does_not_enter_c(rr_wheel) -> None:
    """The wheel's multi-start gamma is the RR arm's closed form, and its C has no third
    row or column: the block {1, 2} loses nothing."""
    robot = load_robot(rr_wheel.parent / "rr_wheel.toml", compiled=False)
    att = GammaBound()._attained(_context(robot))
    assert att["attained"] == pytest.approx(_rr_closed_form() * K_RR, rel=1e-6)
    rng = np.random.default_rng(6)
    for _ in range(5):
        c = robot.C(rng.uniform(-np.pi, np.pi, 3), rng.standard_normal(3))
        assert not c[2].any() and not c[:, 2].any()
