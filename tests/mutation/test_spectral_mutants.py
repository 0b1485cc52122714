"""Mutation tests of the soundness rules of gamma as the spectral norm
(:mod:`robocert.certifier.proven.spectral`).

Each test replaces one rule at run time (``monkeypatch``) and asserts that a check finds
where the mutated rule is wrong:

* the covering of the half sphere of unit qdot by the angle box (:func:`angle_box`, used by
  the search and by the proof check through :func:`spectral_root`): every angle's upper
  end at least pi in ball arithmetic (python-flint arb), and the angles of random unit w
  with w_n >= 0, computed by the inverse of the parametrisation, inside the box (the
  mutants: the float ``np.pi`` as the upper end, and the last angle on [0, pi / 2]);
* the same for the torque's search box (:func:`~robocert.certifier.proven.torque.torque_root`,
  phi = 2 t1 on [0, PHI_HI], then the angle box): PHI_HI at least 2 pi in ball arithmetic
  and the angles of random unit x inside it (the mutants: phi on [0, pi], and twice the
  float ``np.pi`` as its upper end);
* the proven bound of a search stopped by its budget
  (:func:`~robocert.certifier.proven.coriolis.sqrt_upper`, shared with the Gram search): at least
  the square root of the largest bound of the recorded cover (the boxes left live
  included) and the RR arm's closed form (the mutant: the attained value instead);
* the rounding up of the square root (``_sqrt_up`` as the search and the checker import
  it): sqrt(b)^2 >= b in exact rational arithmetic for random b (the mutant: the float
  square root, rounded to nearest).
"""

from __future__ import annotations

from fractions import Fraction

import flint
import numpy as np
import pytest

import robocert.certifier.proof_check as proof_check
import robocert.certifier.proven.coriolis as coriolis
import robocert.certifier.proven.spectral as spectral
import robocert.certifier.proven.torque as torque
from robocert.certifier.globalopt import GlobalMaxResult
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS
from tests.test_coriolis_spectral import _rr_closed_form


# ----------------------------------------------------------------------------- checks
def _inverse_angles(w: np.ndarray) -> np.ndarray:
    """theta with w(theta) = w for a unit w with w_n >= 0 (module docstring of spectral):
    t_k = arccos(w_k / ||w_k..w_n||), the last one atan2(w_n, w_{n-1}) in [0, pi]."""
    n = w.size
    theta = np.zeros(n - 1)
    for k in range(n - 2):
        tail = np.linalg.norm(w[k:])
        theta[k] = np.arccos(np.clip(w[k] / tail, -1.0, 1.0)) if tail > 0 else 0.0
    theta[n - 2] = np.arctan2(w[n - 1], w[n - 2])
    return theta


def _covering_misses(rng: np.random.Generator) -> int:
    """Points of the half sphere (and ends of [0, pi]) the angle box of spectral_root
    misses, for n = 2..5."""
    flint.ctx.prec = 200
    misses = 0
    for n in range(2, 6):
        lo, hi = spectral.spectral_root(np.zeros(1), np.zeros(1), [0], n)
        alo, ahi = lo[1:], hi[1:]
        misses += int(sum(not (flint.arb(float(h)) >= flint.arb.pi()) for h in ahi))
        misses += int(np.sum(alo > 0))
        w = rng.standard_normal((500, n))
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        w[:, -1] = np.abs(w[:, -1])
        for row in w:
            theta = _inverse_angles(row)
            misses += int(((theta < alo) | (theta > ahi)).any())
    return misses


def _torque_covering_misses(rng: np.random.Generator) -> int:
    """Points of the half sphere the torque's search box (:func:`torque_root`: phi = 2 t1,
    then t2, ...) misses, for n = 2..5: phi's upper end at least 2 pi in ball arithmetic,
    and the angles (``torque_angles``) of random unit x inside the box."""
    flint.ctx.prec = 200
    misses = 0
    for n in range(2, 6):
        lo, hi = torque.torque_root(np.zeros(1), np.zeros(1), [0], n)
        misses += int(not (flint.arb(float(hi[1])) >= 2 * flint.arb.pi()))
        for row in rng.standard_normal((500, n)):
            angles = torque.torque_angles(row)
            misses += int(((angles < lo[1:]) | (angles > hi[1:])).any())
    return misses


def _budget_misses() -> int:
    """A search of the RR arm stopped after 40 boxes: its gamma below sqrt of the largest
    leaf bound of its cover, or below the closed form, or the status not 'budget'."""
    robot = load_robot(ROBOTS / "rr.toml")
    res = spectral.prove_coriolis_spectral(robot, rel_gap=1e-6, max_boxes=40, record=True)
    exact = _rr_closed_form() * 0.25 * 0.7 * 3.0
    cover_max = float(np.sqrt(res.cover.bound.max()))
    return int(res.status != "budget") + int(res.upper < cover_max) + int(res.upper < exact)


def _sqrt_misses(rng: np.random.Generator) -> int:
    """b whose square root, as the search (through sqrt_upper) or the checker rounds
    it, is below sqrt(b) exactly."""
    misses = 0
    for b in rng.uniform(0.1, 10.0, 400):
        res = GlobalMaxResult(attained=0.0, upper=float(b), witness=None, gap=0.0,
                              boxes_processed=0, time_s=0.0, status="converged", method="")
        for root in (coriolis.sqrt_upper(res), proof_check._sqrt_up(float(b))):
            misses += int(Fraction(root) ** 2 < Fraction(float(b)))
    return misses


_CHECKS = {"covering": _covering_misses, "torque covering": _torque_covering_misses,
           "budget": lambda rng: _budget_misses(), "sqrt": _sqrt_misses}


# ----------------------------------------------------------------------------- mutants
def _below_pi(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(max(n - 1, 0)), np.full(max(n - 1, 0), np.pi)


def _quarter(n: int) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = _ORIG_ANGLE_BOX(n)
    hi[-1:] = np.pi / 2
    return lo, hi


def _attained_only(res: GlobalMaxResult) -> float:
    return coriolis._sqrt_up(res.attained)


def _sqrt_nearest(x: float) -> float:
    return float(np.sqrt(max(x, 0.0)))


_ORIG_ANGLE_BOX = spectral.angle_box

_MUTANTS = {
    "angle box ends at the float np.pi (below pi)": (
        "covering", lambda mp: mp.setattr(spectral, "angle_box", _below_pi)),
    "last angle on [0, pi / 2] (a quarter of the sphere)": (
        "covering", lambda mp: mp.setattr(spectral, "angle_box", _quarter)),
    "torque: phi on the angle box [0, pi] (half its circle)": (
        "torque covering", lambda mp: mp.setattr(torque, "torque_root", spectral.spectral_root)),
    "torque: phi up to twice the float np.pi (below 2 pi)": (
        "torque covering", lambda mp: mp.setattr(torque, "PHI_HI", 2 * np.pi)),
    "budget-limited search: the attained value instead of the live boxes' bound": (
        "budget", lambda mp: mp.setattr(coriolis, "sqrt_upper", _attained_only)),
    "square root rounded to nearest, not up": (
        "sqrt", lambda mp: (mp.setattr(coriolis, "_sqrt_up", _sqrt_nearest),
                            mp.setattr(proof_check, "_sqrt_up", _sqrt_nearest))),
}


def test_rules_pass_their_checks() -> None:
    for check in _CHECKS.values():
        assert check(np.random.default_rng(5)) == 0


@pytest.mark.parametrize("mutant", sorted(_MUTANTS))
def test_spectral_mutant_is_detected(monkeypatch: pytest.MonkeyPatch, mutant: str) -> None:
    check, install = _MUTANTS[mutant]
    install(monkeypatch)
    assert _CHECKS[check](np.random.default_rng(6)) > 0, f"{mutant} not detected"
