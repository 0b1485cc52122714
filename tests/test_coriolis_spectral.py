"""gamma as the spectral norm of C (:mod:`robocert.certifier.proven.spectral`).

* the RR arm against its closed form: C = h sin q2 [[-w2, -(w1 + w2)], [w1, 0]], h = m2 a1
  lc2, whose largest singular value over unit w is maximised in one angle (about 1.6445 h,
  below the Frobenius sqrt(3) h); the bound lies between it and 1 % above it;
* the RP arm of Fig. 1.2 and a random 3-joint robot against dense sampling of the model's
  C (``robot.C``, SVD): every sample below the bound, the bound within the gap of the
  search's witness, and the matrix C(q, w) the search builds equal to ``robot.C``; a
  random 3-joint robot whose Frobenius bound is 23 % above against Pinocchio (slow);
* the certificate: gamma of the RR arm comes from ``coriolis_spectral``, ``robocert
  check`` confirms it, and a one-ulp edit of a recorded leaf, enclosure value or angle
  root makes the check fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from robocert.certifier.proven.coriolis import prove_coriolis_gram
from robocert.certifier.proven.reduction import serial_box
from robocert.certifier.proven.spectral import (
    MAX_SPECTRAL_VARIABLES,
    coriolis_spectral,
    prove_coriolis_spectral,
)
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS
from tests.pinocchio_ref import pinocchio_model
from tests.random_serial import robot_from_seed, write_robot
from tests.test_proof_check import _certify, _check, _copy, _edit, _failed, _forge, _proofs
from tests.test_proofs_at_scale import multistart_max, pin_coriolis


def _rr_closed_form() -> float:
    """max over unit w of sigma_max([[-w2, -(w1 + w2)], [w1, 0]]): with w = (cos t, sin t)
    the squared Frobenius norm is F = 2 + sin 2t and the determinant w1 (w1 + w2), so
    sigma_max^2 = (F + sqrt(F^2 - 4 det^2)) / 2; maximised on a grid of t, then refined."""
    def smax(t: np.ndarray) -> np.ndarray:
        f = 2 + np.sin(2 * t)
        det = np.cos(t) * (np.cos(t) + np.sin(t))
        return np.sqrt((f + np.sqrt(np.maximum(f * f - 4 * det * det, 0))) / 2)
    t = np.linspace(0, np.pi, 200_001)
    k = int(np.argmax(smax(t)))
    fine = np.linspace(t[max(k - 1, 0)], t[min(k + 1, t.size - 1)], 200_001)
    return float(smax(fine).max())


def _sampled_max(robot, rng: np.random.Generator, k: int) -> float:
    """max ||C(q, w)||_2 over random q in W and random unit w (the model's own C)."""
    lo, hi = serial_box(robot)
    worst = 0.0
    for _ in range(k):
        q = rng.uniform(lo, hi)
        w = rng.standard_normal(robot.n)
        worst = max(worst, float(np.linalg.norm(robot.C(q, w / np.linalg.norm(w)), 2)))
    return worst


def _same_c(robot, rng: np.random.Generator) -> None:
    """The C(q, w) of the search is the model's C(q, w) at random points."""
    _, c, variables = coriolis_spectral(robot)
    lo, hi = serial_box(robot)
    for _ in range(5):
        q = rng.uniform(lo, hi)
        theta = rng.uniform(0, np.pi, robot.n - 1)
        x = np.concatenate([q[variables], theta])
        w = np.array([np.prod(np.sin(theta[:k])) * (np.cos(theta[k]) if k < robot.n - 1
                                                    else 1.0) for k in range(robot.n)])
        assert np.linalg.norm(w) == pytest.approx(1.0)
        np.testing.assert_allclose(np.asarray(c(x)), np.asarray(robot.C(q, w)),
                                   rtol=1e-9, atol=1e-12)


def test_rr_arm_against_its_closed_form() -> None:
    robot = load_robot(ROBOTS / "rr.toml")
    h = 0.25 * 0.7 * 3.0  # m2 a1 lc2 of examples/robots/rr.toml (kg m^2)
    exact = _rr_closed_form() * h
    assert exact / h == pytest.approx(1.6445, abs=1e-4)
    q = np.array([0.3, np.pi / 2])
    w = np.array([0.6, 0.8])
    np.testing.assert_allclose(robot.C(q, w), h * np.array([[-0.8, -1.4], [0.6, 0.0]]),
                               rtol=1e-12, atol=1e-12)
    res = prove_coriolis_spectral(robot, rel_gap=0.005, record=True)
    assert res.status == "converged" and res.variables == (1,)
    assert exact <= res.upper <= 1.01 * exact
    assert res.attained <= exact * (1 + 1e-12)
    gram = prove_coriolis_gram(robot, rel_gap=0.005)
    assert gram.upper >= np.sqrt(3) * h > 1.05 * res.upper  # Frobenius: sqrt(3) h
    _same_c(robot, np.random.default_rng(0))


@pytest.mark.parametrize(("robot_file", "seed"), [("rp_fig1_2.toml", None), (None, 14)])
def test_bound_against_dense_sampling(tmp_path, robot_file: str | None,
                                      seed: int | None) -> None:
    path = ROBOTS / robot_file if robot_file else write_robot(robot_from_seed(seed), tmp_path)
    robot = load_robot(path)
    rng = np.random.default_rng(1)
    _same_c(robot, rng)
    res = prove_coriolis_spectral(robot, rel_gap=0.005)
    assert res.status == "converged" and res.gap <= 0.01
    assert _sampled_max(robot, rng, 4000) <= res.upper
    lo, hi = serial_box(robot)
    assert ((lo <= res.witness) & (res.witness <= hi)).all()


@pytest.mark.slow
def test_random_arm_against_pinocchio(tmp_path) -> None:
    """Seed 11 (3 joints, C depends on two): the C of the search is Pinocchio's, the bound
    lies between Pinocchio's multi-start max of ||C||_2 / ||qdot|| and 2 % above it, and
    the Frobenius (Gram) bound is more than 10 % above it."""
    robot = load_robot(write_robot(robot_from_seed(11), tmp_path))
    model = pinocchio_model(robot.desc)
    _, c, variables = coriolis_spectral(robot)
    rng = np.random.default_rng(2)
    lo, hi = serial_box(robot)
    for _ in range(3):
        q, theta = rng.uniform(lo, hi), rng.uniform(0, np.pi, 2)
        w = np.array([np.cos(theta[0]), np.sin(theta[0]) * np.cos(theta[1]),
                      np.sin(theta[0]) * np.sin(theta[1])])
        np.testing.assert_allclose(np.asarray(c(np.r_[q[variables], theta])),
                                   pin_coriolis(model, q, w), atol=1e-10)
    res = prove_coriolis_spectral(robot)
    ref = multistart_max(lambda x: float(np.linalg.norm(pin_coriolis(model, x[:3], x[3:]), 2)
                                         / max(np.linalg.norm(x[3:]), 1e-12)),
                         np.r_[lo, -np.ones(3)], np.r_[hi, np.ones(3)], samples=2000, starts=4)
    assert res.status == "converged" and ref <= res.upper <= 1.02 * ref
    assert prove_coriolis_gram(robot).upper > 1.1 * ref


def test_skipped_above_the_dimension_limit() -> None:
    robot = load_robot(ROBOTS / "puma560.toml", compiled=False)
    _, _, variables = coriolis_spectral(robot)
    assert len(variables) + robot.n - 1 > MAX_SPECTRAL_VARIABLES
    assert prove_coriolis_spectral(robot) is None


def test_structural_zero_is_not_searched() -> None:
    """The RP arm of Fig. 2.2 has C = 0 structurally: bound 0 without a search."""
    res = prove_coriolis_spectral(load_robot(ROBOTS / "rp_fig2_2.toml"))
    assert res.upper == 0.0 and res.boxes_processed == 0 and res.status == "converged"


# ------------------------------------------------------------------------ the certificate
@pytest.fixture(scope="module")
def rr_cert(tmp_path_factory: pytest.TempPathFactory):
    return _certify(tmp_path_factory.mktemp("rr_spectral"), "rr.toml")


def leaf_and_value_forgeries(cert, tmp_path, capsys, candidate: str, unit: str,
                             kind: str = "cover", n: int = 2) -> dict:
    """The certificate ``cert`` of the RR arm (or of an n-joint arm whose gamma search is
    over the same q2 and one angle) checks, its gamma comes from ``candidate`` (a proof of
    ``kind``) over (q2, t1), and a one-ulp edit of its last leaf (the angle side) or of a
    recorded enclosure value makes ``robocert check`` fail with the message of the angles
    of the unit ``unit``; returns the gamma proof entry."""
    code, text = _check(cert, capsys)
    assert code == 0, text
    entry = _proofs(cert)["gamma"]
    assert entry["candidate"] == candidate and entry["kind"] == kind
    cov = entry["covers"]["search"]
    assert cov["variables"] == [1, n]   # q2, then the angle t1 (coordinate n + 0)
    last = cov["leaves"] - 1
    edits = {
        "leaf": (_edit("gamma", "search", "hi", last,
                       lambda row: np.r_[row[0], np.nextafter(row[1], -np.inf)]),
                 "the leaves do not tile W times the angle box (t1: the angles of the unit "
                 f"{unit}): leaf {last} (q2 in ["),
        "value": (_edit("gamma", "search", "bound", 0,
                        lambda v: np.nextafter(v, -np.inf)), "recorded enclosure value"),
    }
    for what, (edit, message) in edits.items():
        out = _copy(cert, tmp_path / what)
        _forge(out, arrays=edit)
        code, text = _check(out, capsys)
        assert code == 1 and _failed("gamma", text) and message in text, (what, text)
    return entry


def test_certificate_proof_round_trip_and_forgeries(rr_cert, tmp_path, capsys) -> None:
    entry = leaf_and_value_forgeries(rr_cert, tmp_path, capsys, "coriolis_spectral", "qdot")
    assert entry["covers"]["search"]["root"]["upper"][1] == np.nextafter(np.pi, np.inf)
    # the angle root ending at the float np.pi (below pi, so not the half sphere)
    out = _copy(rr_cert, tmp_path / "root")
    _forge(out, proofs=lambda d: d["gamma"]["covers"]["search"]["root"]["upper"].__setitem__(
        1, np.pi))
    code, text = _check(out, capsys)
    assert code == 1 and _failed("gamma", text) and "is not W times the angle box" in text, text
