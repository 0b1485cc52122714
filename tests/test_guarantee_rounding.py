"""The rules that put a run within the guarantee are decided exactly, with no slack.

Every rule compares a float with the exact result of one operation on floats
(speed <= r / T_i, d_k <= L, c2 box >= cell grown by the growth, ...). Each case below
takes the value at the sound limit, computed here with exact rational arithmetic
(:class:`fractions.Fraction`): the largest float that satisfies the rule as a real
inequality (the smallest for a lower bound). The rule must accept it and refuse the
next float beyond it, so a slack of one ulp or a limit rounded to nearest (chosen here to
round above the exact quotient) fails the test.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from robocert.certifier.controllers import InverseDynamics
from robocert.certifier.exact_compare import (
    at_most_sum,
    box_distance_lower,
    margin_upper,
    product_at_most,
    quotient_down,
    sum_at_most,
)
from robocert.certifier.guarantee import map_condition
from robocert.certifier.speed_map_checks import c2_box_holds, cell_in_box
from robocert.certifier.verification import _post_run_map, _post_run_peak
from robocert.certifier.verification_map import MAP_SPEED_SAMPLED, MapSpeedAlong
from robocert.certifier.verification_setup import (
    REFERENCE_IN_DOMAIN,
    REFERENCE_SPEED,
    reference_checks,
)
from robocert.dynamics import load_robot
from robocert.dynamics.references import Reference
from tests.test_controllers import _two_cell_map

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"

# r (rad), T_i (s), ||qdot||max (rad/s) whose float quotients r / T_i and r / qdot_max
# round above the exact ones (asserted in test_quotients_round_up)
R, T_I, V = 0.0066, 1.1e-3, 6.0
# the speed map's radius R(K) of the cell holding q = (0.5, 0) (rad)
R_MAP, Q_MAP = 0.0123, (0.5, 0.0)
F_S = 1000.0


def _largest_at_most(x: Fraction) -> float:
    """The largest float <= the rational x (float() rounds to nearest)."""
    f = float(x)
    return f if Fraction(f) <= x else math.nextafter(f, -math.inf)


def _smallest_at_least(x: Fraction) -> float:
    f = float(x)
    return f if Fraction(f) >= x else math.nextafter(f, math.inf)


def _ratio(a: float, b: float) -> float:
    """The largest float at most a / b."""
    return _largest_at_most(Fraction(a) / Fraction(b))


class _Ramp(Reference):
    """q_d(t) = (0.5 + v t, 0) on a robot whose q' is q (||qdot_d|| = v exactly: in
    binary floating point sqrt(fl(v^2)) = v)."""

    def __init__(self, v: float) -> None:
        self.v, self.n = v, 2

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)
        q = np.column_stack([Q_MAP[0] + self.v * t, np.zeros_like(t)])
        dq = np.tile([self.v, 0.0], (t.size, 1))
        return q, dq, np.zeros_like(q)

    def q_full_at(self, robot: Any, t: np.ndarray) -> np.ndarray:
        return self.at(t)[0]


def _cert(speed_map: bool) -> dict[str, Any]:
    """A domain certificate read from JSON, D' = [-1, 1]^2, r* = R; tiny c1 and e so the
    margin of Theorem 5.1 never binds."""
    restart = {"valid": True, "r": R, "m": 8, "Ti_max": T_I, "qdot_max": R / T_I}
    cert: dict[str, Any] = {"c1": {"value": 1e-6}, "zeta1": 0.5, "e": 1e-9, "m": 8, "r": R,
                            "Ti_max": T_I, "restart": restart,
                            "domain": {"lower": [-1.0, -1.0], "upper": [1.0, 1.0]}}
    if speed_map:
        cert["speed_map"] = _two_cell_map(R_MAP).to_dict()
    return cert


@pytest.fixture(scope="module")
def ctrl() -> InverseDynamics:
    return InverseDynamics(load_robot(ROBOTS / "rpdr.toml"), 900.0, 60.0)


def _domain(given: str) -> dict[str, Any]:
    """A proven certificate dict with restarts (r* = R, m* = 8), given ||qdot||max = V
    (Ti_max = r / V rounded to nearest) or T_i."""
    ti = R / V if given == "qdot_max" else T_I
    block = {"valid": True, "r": R, "m": 8, "Ti_max": ti,
             "qdot_max": V if given == "qdot_max" else R / T_I}
    return {**block, "given": given, "proven": True, "restart": block}


def _along(speed: float) -> MapSpeedAlong:
    return MapSpeedAlong(speed, speed, R, 0, "t = 0 s", 8, True, MAP_SPEED_SAMPLED)


def _post_setup(**kw: Any) -> SimpleNamespace:
    return SimpleNamespace(sim_options={"sigma": SimpleNamespace(T_i=T_I)}, **kw)


_SMAP = _two_cell_map(R_MAP)
_CELL_LO, _CELL_HI, _GROW = np.array([0.3, -0.3]), np.array([0.7, 0.35]), 0.11

#: (rule, decide(value) -> holds, value at the sound limit, direction that breaks it)
CASES: list[tuple[str, Callable[..., bool], Callable[[], float], float]] = [
    ("map_condition: speed <= R / T_i",
     lambda s, c: map_condition(_along(s), T_I, 8, {}), lambda: _ratio(R, T_I), math.inf),
    ("Theorem 5.2: qdot_peak <= r / T_i",
     lambda p, c: c.guarantee(T_i=T_I, m=8, domain=_domain("Ti"), qdot_peak=p).holds,
     lambda: _ratio(R, T_I), math.inf),
    ("Theorem 5.2: T_i qdot_max <= r (qdot_max given)",
     lambda t, c: c.guarantee(T_i=t, m=8, domain=_domain("qdot_max")).holds,
     lambda: _ratio(R, V), math.inf),
    ("Theorem 5.2: T_i <= Ti_max (Ti given)",
     lambda t, c: c.guarantee(T_i=t, m=8, domain=_domain("Ti")).holds,
     lambda: T_I, math.inf),
    ("post-run: max ||qdot|| <= r / T_i",
     lambda p, c: _post_run_peak(SimpleNamespace(dq=np.array([[p, 0.0]])), _post_setup(
         qdot_limit=quotient_down(R, T_I))).holds, lambda: _ratio(R, T_I), math.inf),
    ("post-run: ||qdot|| <= L(q) / T_i",
     lambda p, c: _post_run_map(SimpleNamespace(dq=np.array([[p, 0.0]]), q=np.array([Q_MAP]),
                                                t=np.zeros(1)),
                                _post_setup(speed_map=_SMAP, speed_map_restarts=True)).holds,
     lambda: _ratio(R_MAP, T_I), math.inf),
    ("reference: ||qdot_d|| <= r / T_i",
     lambda v, c: reference_checks(None, _Ramp(v), 0.003, F_S, _cert(False),
                                   T_I)[REFERENCE_SPEED].holds,
     lambda: _ratio(R, T_I), math.inf),
    ("reference: ||qdot_d|| <= L(q'_d) / T_i",
     lambda v, c: reference_checks(None, _Ramp(v), 0.003, F_S, _cert(True),
                                   T_I)[REFERENCE_SPEED].holds,
     lambda: _ratio(R_MAP, T_I), math.inf),
    ("reference: d_k = ||qdot_d|| T_s <= L(q'_d)",
     lambda v, c: reference_checks(None, _Ramp(v), 0.003, F_S, _cert(True),
                                   T_I)[REFERENCE_IN_DOMAIN].holds,
     lambda: _ratio(R_MAP, 1.0 / F_S), math.inf),
    ("reference: d = ||qdot_d|| T_s <= r",
     lambda v, c: reference_checks(None, _Ramp(v), 0.003, F_S, _cert(False),
                                   1e-9)[REFERENCE_IN_DOMAIN].holds,
     lambda: _ratio(R, 1.0 / F_S), math.inf),
    ("speed map cell inside the actuated box of D'",
     lambda u, c: cell_in_box(np.array([0.0, -1.0]), np.array([u, 1.0]), -np.ones(2),
                              np.ones(2)), lambda: 1.0, math.inf),
    ("c2 box: lower <= cell lower - growth",
     lambda x, c: c2_box_holds(np.array([x, -1.0]), np.ones(2), _CELL_LO, _CELL_HI, _GROW),
     lambda: _largest_at_most(Fraction(0.3) - Fraction(_GROW)), math.inf),
    ("c2 box: cell upper + growth <= upper",
     lambda x, c: c2_box_holds(-np.ones(2), np.array([1.0, x]), _CELL_LO, _CELL_HI, _GROW),
     lambda: _smallest_at_least(Fraction(0.35) + Fraction(_GROW)), -math.inf),
]


@pytest.mark.parametrize("rule, decide, limit, beyond", CASES, ids=[c[0] for c in CASES])
def test_rule_is_exact(rule: str, decide: Callable[..., bool], limit: Callable[[], float],
                       beyond: float, ctrl: InverseDynamics) -> None:
    at = limit()
    assert decide(at, ctrl) is True, rule
    assert decide(float(np.nextafter(at, beyond)), ctrl) is False, rule


def test_limits_rounded_to_nearest_break_the_rules() -> None:
    """The cases above are ones where round to nearest gives a limit beyond the exact one
    (so comparing with the rounded quotient or sum, without slack, would still pass a
    value the rule refuses)."""
    for a, b in ((R, T_I), (R, V), (R_MAP, T_I), (R_MAP, 1.0 / F_S)):
        assert Fraction(a / b) > Fraction(a) / Fraction(b), (a, b)
    assert Fraction(0.3 - _GROW) > Fraction(0.3) - Fraction(_GROW)
    assert Fraction(0.35 + _GROW) < Fraction(0.35) + Fraction(_GROW)


def test_exact_primitives_against_fractions() -> None:
    """product_at_most, sum_at_most, at_most_sum and quotient_down against rational
    arithmetic, on random operands and on the ties they resolve exactly."""
    rng = np.random.default_rng(7)
    a, b = rng.uniform(0.0, 10.0, 400), rng.uniform(1e-4, 1e-2, 400)
    q = np.asarray(quotient_down(a, b))
    fa, fb = [Fraction(x) for x in a], [Fraction(x) for x in b]
    assert [float(x) for x in q] == [_largest_at_most(x / y) for x, y in zip(fa, fb,
                                                                               strict=True)]
    assert int(np.sum(q != a / b)) > 100         # many quotients round up
    up = np.nextafter(q, np.inf)
    assert np.all(product_at_most(q, b, a)) and not np.any(product_at_most(up, b, a))
    c = a + b                                    # rounded: a tie for the sum rules
    exact = [x + y for x, y in zip(fa, fb, strict=True)]
    assert list(sum_at_most(a, b, c)) == [e <= Fraction(z) for e, z in zip(exact, c,
                                                                           strict=True)]
    assert list(at_most_sum(c, a, b)) == [Fraction(z) <= e for e, z in zip(exact, c,
                                                                          strict=True)]
    assert product_at_most(math.inf, 1.0, math.inf) is True
    assert product_at_most(1.0, 1.0, math.nan) is False
    assert quotient_down(math.inf, 2.0) == math.inf


def test_domain_margin_is_bounded_outward() -> None:
    """Theorem 5.1's margin c1 d / (1 - zeta1) + e (d = rate T_s) against the distance to
    D': on distances set to the margin rounded to nearest, the outward bounds accept only
    points whose exact distance is at least the exact margin, and the comparison rounded
    to nearest would accept some that are not."""
    rng = np.random.default_rng(11)
    c1, zeta1, e, ts = 8.08495, 0.5, 5e-4, 1e-3
    rate = rng.uniform(0.1, 6.0, 300)
    near = c1 * (rate * ts) / (1.0 - zeta1) + e
    lower = np.array([-0.7, 1.9])
    q = np.column_stack([lower[0] + near, np.full(near.size, 2.5)])
    upper = np.array([0.7, 3.6])
    accepted = box_distance_lower(q, lower, upper) >= margin_upper(c1, rate, ts, zeta1, e)

    def exact_ok(i: int) -> bool:
        margin = (Fraction(c1) * Fraction(rate[i]) * Fraction(ts) / (1 - Fraction(zeta1))
                  + Fraction(e))
        return Fraction(q[i, 0]) - Fraction(lower[0]) >= margin

    exact = np.array([exact_ok(i) for i in range(near.size)])
    assert not np.any(accepted & ~exact)           # sound
    assert np.any(~exact & (q[:, 0] - lower[0] >= near))   # nearest would accept these
    # a point clearly inside is accepted
    assert box_distance_lower(q + [0.01, 0.0], lower, upper)[0] >= \
        margin_upper(c1, rate[:1], ts, zeta1, e)[0]
