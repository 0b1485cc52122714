"""The constants a certificate asserts (Theorem 5.2) hold for the exact real numbers.

:mod:`robocert.certifier.realtime_radii` computes r', zeta2, r (eqs. 5.16, 5.22, 5.19),
Ti_max or ||qdot||max (eq. 5.23), f_i_min, m (eq. 5.24) and the restart block from the
float constants c1, c2, zeta1, e. Each case here checks the result against exact
rational arithmetic (:class:`fractions.Fraction`) and the logarithms against 300-bit
ball arithmetic (python-flint ``arb``):

* every radius is at most its exact value, and the printed radii satisfy eqs. 5.22 and
  5.19 as inequalities in the safe direction (zeta2 <= (1 - zeta1) r', r <= zeta2 / c1),
  and they are within a few ulps of exact (a radius of 0 would be sound and useless);
* Ti_max, ||qdot||max are the largest floats at most the exact quotients, f_i_min the
  smallest at least 1 / Ti_max;
* m is the exact ceiling of ln(e (1 - zeta1) / (c1 r)) / ln(zeta1) (at least 1) and its
  reported bound is at least that ratio.

The adversarial inputs are found by a seeded search for inputs on which the formulas
rounded to nearest (the computation these functions replace, :func:`_nearest`) break the
rule, which is asserted; the same checks with the module's outward rounding switched to
nearest must then fail (:func:`test_rounding_to_nearest_is_caught`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from fractions import Fraction as F
from typing import Any

import flint
import numpy as np
import pytest

import robocert.certifier.realtime_radii as rr

# --------------------------------------------------------------------------- references
ULP_SLACK = 2.0**-48     # the radii may be this much (relative) below exact: a few ulps


@contextmanager
def _precision(bits: int) -> Iterator[None]:
    old = flint.ctx.prec
    flint.ctx.prec = bits
    try:
        yield
    finally:
        flint.ctx.prec = old


def _arb(x: F) -> flint.arb:
    return flint.arb(flint.fmpq(x.numerator, x.denominator))


def _ratio(x: F, zeta1: float) -> flint.arb:
    """ln(x) / ln(zeta1) as a 300-bit ball."""
    with _precision(300):
        return _arb(x).log() / _arb(F(zeta1)).log()


def _exact_m(x: F, zeta1: float) -> int:
    """The smallest integer m >= 1 with m >= ln(x) / ln(zeta1): from the ball when it
    holds no integer, else (x a power of zeta1) from zeta1^m <= x in rationals."""
    ratio = _ratio(x, zeta1)
    with _precision(300):
        ceil = ratio.ceil().unique_fmpz()
    if ceil is None:
        n = int(ratio.mid().floor().unique_fmpz()) - 1
        while F(zeta1) ** max(n, 0) > x:
            n += 1
        return max(1, n)
    return max(1, int(ceil))


def _quotient_limit(a: float, b: float) -> float:
    """The largest float <= a / b (a >= 0, b > 0 finite)."""
    q = float(F(a) / F(b))
    return q if F(q) <= F(a) / F(b) else math.nextafter(q, -math.inf)


def _nearest(c1: float, c2: float, zeta1: float, e: float) -> dict[str, float]:
    """The same formulas rounded to nearest: what the module computed before."""
    rp = zeta1 / (c1 * c2)
    z2 = (1.0 - zeta1) * rp
    r = z2 / c1
    c1s = c1 / (1.0 - c1 * c2 * e)
    rps = zeta1 / (c1s * c2)
    rs = ((1.0 - zeta1) * rps - (1.0 + zeta1) * e) / c1s
    return {"r_prime": rp, "zeta2": z2, "r": r, "c1s": c1s, "rps": rps, "rs": rs}


def _nearest_m(c1: float, r: float, zeta1: float, e: float) -> int:
    """m of eq. 5.24 rounded to nearest (the former computation)."""
    return max(1, math.ceil(math.log(e * (1.0 - zeta1) / (c1 * r)) / math.log(zeta1)))


# --------------------------------------------------------------------------- the checks
def _iteration_faults(c1: float, r: float, zeta1: float, e: float, x: F,
                      got: tuple[int, float], name: str) -> list[str]:
    m, bound = got
    out = []
    want = _exact_m(x, zeta1)
    if m != want:
        out.append(f"{name} = {m}, exact ceiling {want}")
    with _precision(300):
        if not flint.arb(bound) >= _ratio(x, zeta1):
            out.append(f"{name} bound {bound!r} below the exact ratio")
    return out


def _radius_faults(c1: float, c2: float, zeta1: float) -> list[str]:
    """Every way r', zeta2, r of (c1, c2, zeta1) break the rules above."""
    out = []
    rp, z2, r = rr.radii(c1, c2, zeta1)
    Fc1, Fc2, Fz = F(c1), F(c2), F(zeta1)
    exact_rp = Fz / (Fc1 * Fc2)
    exact_r = Fz * (1 - Fz) / (Fc1 * Fc1 * Fc2)
    if not F(rp) <= exact_rp:
        out.append("r' above zeta1 / (c1 c2)")
    if not F(z2) <= (1 - Fz) * F(rp):
        out.append("zeta2 above (1 - zeta1) r'")
    if not F(r) <= F(z2) / Fc1:
        out.append("r above zeta2 / c1")
    if F(r) < exact_r * (1 - F(ULP_SLACK)) or F(rp) < exact_rp * (1 - F(ULP_SLACK)):
        out.append("radius more than a few ulps below exact")
    return out


def _radii_faults(c1: float, c2: float, zeta1: float, e: float) -> list[str]:
    """:func:`_radius_faults` and those of m computed from the printed r."""
    r = rr.radii(c1, c2, zeta1)[2]
    x = F(e) * (1 - F(zeta1)) / (F(c1) * F(r))
    return _radius_faults(c1, c2, zeta1) + _iteration_faults(
        c1, r, zeta1, e, x, rr.iterations(c1, r, zeta1, e), "m")


def _speed_faults(r: float, qdot: float, ti: float) -> list[str]:
    out = []
    q_given, ti_max, _ = rr.period_and_speed(r, qdot, None)
    if q_given != qdot or ti_max != _quotient_limit(r, qdot):
        out.append(f"Ti_max {ti_max!r} is not the largest float <= r / qdot_max")
    speed, ti_given, _ = rr.period_and_speed(r, None, ti)
    if ti_given != ti or speed != _quotient_limit(r, ti):
        out.append(f"qdot_max {speed!r} is not the largest float <= r / T_i")
    f = rr.frequency_min(ti_max)
    if not (F(f) * F(ti_max) >= 1 > F(math.nextafter(f, 0.0)) * F(ti_max)):
        out.append(f"f_i_min {f!r} is not the smallest float >= 1 / Ti_max")
    return out


def _restart_faults(c1: float, c2: float, zeta1: float, e: float) -> list[str]:
    Fc1, Fc2, Fz, Fe = F(c1), F(c2), F(zeta1), F(e)
    rs = rr.restart_radii(c1, c2, zeta1, e, math.inf, None, 1e-3)
    assert rs["valid"], rs
    c1s, rps, r = F(rs["c1"]), F(rs["r_prime"]), F(rs["r"])
    out = []
    if not c1s >= Fc1 / (1 - Fc1 * Fc2 * Fe):
        out.append("c1* below c1 / (1 - c1 c2 e)")
    if not rps <= Fz / (c1s * Fc2):
        out.append("r'* above zeta1 / (c1* c2)")
    if not r <= ((1 - Fz) * rps - (1 + Fz) * Fe) / c1s:
        out.append("r* above ((1 - zeta1) r'* - (1 + zeta1) e) / c1*")
    exact_rps = Fz * (1 - Fc1 * Fc2 * Fe) / (Fc1 * Fc2)
    terms = ((1 - Fz) * exact_rps + (1 + Fz) * Fe) * (1 - Fc1 * Fc2 * Fe) / Fc1
    exact_r = ((1 - Fz) * exact_rps - (1 + Fz) * Fe) * (1 - Fc1 * Fc2 * Fe) / Fc1
    # r* loses a few ulps of its terms, not of itself (they cancel when e is near its limit)
    if r < exact_r - terms * F(ULP_SLACK) or rps < exact_rps * (1 - F(ULP_SLACK)):
        out.append("restart radius far below exact")
    out += _iteration_faults(c1, rs["r"], zeta1, e, Fe / rps, (rs["m"], rs["m_bound"]), "m*")
    if (rs["Ti_max"], rs["f_i_min"]) != (1e-3, rr.frequency_min(1e-3)) or (
            rs["qdot_max"] != _quotient_limit(rs["r"], 1e-3)):
        out.append("restart qdot_max is not the largest float <= r* / T_i")
    return out


# --------------------------------------------------------------------------- inputs
def _draw(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """(c1, c2, zeta1, e) of the sizes of the seeds' robots and beyond, with e at most
    5% of (1 - zeta1) r' (restarts valid, c1 c2 e << 1)."""
    c1 = float(np.exp(rng.uniform(0.0, 5.0)))
    c2 = float(np.exp(rng.uniform(-3.0, 5.0)))
    zeta1 = float(rng.uniform(0.05, 0.95))
    rp = zeta1 / (c1 * c2)
    e = float((1.0 - zeta1) * rp * np.exp(rng.uniform(-20.0, -3.0)))
    return c1, c2, zeta1, e


def _near_limit(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """Inputs with (1 + zeta1) e just below (1 - zeta1) r'*: r* is a difference of nearly
    equal terms (e solves (1 + zeta1) e = (1 - zeta1) zeta1 (1 - c1 c2 e) / (c1 c2))."""
    c1, c2, zeta1, _ = _draw(rng)
    a = (1.0 - zeta1) * zeta1 / (c1 * c2)
    e = a / (1.0 + zeta1 + (1.0 - zeta1) * zeta1) * (1.0 - float(np.exp(rng.uniform(-25, -4))))
    return c1, c2, zeta1, e


def _near_power(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """Inputs whose ratio of eq. 5.24 lies just above an integer n: r a few ulps above
    the float of e (1 - zeta1) / (c1 zeta1^n), so x = e (1 - zeta1) / (c1 r) < zeta1^n."""
    c1, c2, zeta1, _ = _draw(rng)
    n = int(rng.integers(2, 40))
    e = float(rng.uniform(1e-7, 1e-3))
    r = float(F(e) * (1 - F(zeta1)) / (F(c1) * F(zeta1) ** n))
    for _ in range(int(rng.integers(1, 4))):
        r = math.nextafter(r, math.inf)
    return c1, r, zeta1, e


def _adversarial(kind: str, count: int) -> list[tuple[float, ...]]:
    """``count`` inputs on which the nearest formulas break the rule (seeded search)."""
    rng = np.random.default_rng({"radii": 11, "restart": 12, "m": 13}[kind])
    found: list[tuple[float, ...]] = []
    for _ in range(20000):
        if kind == "m":
            c1, r, zeta1, e = _near_power(rng)
            if _nearest_m(c1, r, zeta1, e) < _exact_m(F(e) * (1 - F(zeta1))
                                                      / (F(c1) * F(r)), zeta1):
                found.append((c1, r, zeta1, e))
        else:
            c1, c2, zeta1, e = _draw(rng)
            near = _nearest(c1, c2, zeta1, e)
            Fc1, Fc2, Fz, Fe = F(c1), F(c2), F(zeta1), F(e)
            if kind == "radii":
                bad = F(near["r"]) > Fz * (1 - Fz) / (Fc1 * Fc1 * Fc2)
            else:
                k = Fc1 * Fc2 * Fe
                rps = Fz * (1 - k) / (Fc1 * Fc2)
                bad = F(near["rs"]) > ((1 - Fz) * rps - (1 + Fz) * Fe) * (1 - k) / Fc1
            if bad:
                found.append((c1, c2, zeta1, e))
        if len(found) == count:
            return found
    raise AssertionError(f"only {len(found)} {kind} inputs where nearest breaks the rule")


def _m_case(c1: float, r: float, zeta1: float, e: float) -> list[str]:
    x = F(e) * (1 - F(zeta1)) / (F(c1) * F(r))
    return _iteration_faults(c1, r, zeta1, e, x, rr.iterations(c1, r, zeta1, e), "m")


ADVERSARIAL: dict[str, tuple[Callable[..., list[str]], list[tuple[float, ...]]]] = {
    "radii": (_radii_faults, _adversarial("radii", 25)),
    "restart": (_restart_faults, _adversarial("restart", 25)),
    "m": (_m_case, _adversarial("m", 25)),
}
# r (rad) and the speed and period whose quotients round above the exact ones
SPEED_CASES = [(0.0066, 6.0, 1.1e-3), (0.1, 3.0, 7e-3), (1.0 / 3.0, 0.7, 3e-3)]


# --------------------------------------------------------------------------- tests
def test_nearest_breaks_the_rules_on_the_adversarial_inputs() -> None:
    """The search found what it claims (asserted again, independently of _adversarial)."""
    for c1, c2, zeta1, e in ADVERSARIAL["radii"][1]:
        assert F(_nearest(c1, c2, zeta1, e)["r"]) > F(zeta1) * (1 - F(zeta1)) / (
            F(c1) ** 2 * F(c2))
    for r, qdot, ti in SPEED_CASES:
        assert F(r / qdot) > F(r) / F(qdot) or F(r / ti) > F(r) / F(ti)
    for c1, r, zeta1, e in ADVERSARIAL["m"][1]:
        # x < zeta1^n exactly, so the exact ceiling is above n = the nearest m
        n = _nearest_m(c1, r, zeta1, e)
        assert F(e) * (1 - F(zeta1)) / (F(c1) * F(r)) < F(zeta1) ** n


@pytest.mark.parametrize("kind", sorted(ADVERSARIAL))
def test_adversarial_inputs_are_sound(kind: str) -> None:
    check, cases = ADVERSARIAL[kind]
    faults = {case: check(*case) for case in cases}
    assert {k: v for k, v in faults.items() if v} == {}


def test_random_inputs_are_sound() -> None:
    rng = np.random.default_rng(5)
    for _ in range(150):
        case = _draw(rng)
        assert _radii_faults(*case) == [], case
        assert _restart_faults(*case) == [], case
    for _ in range(50):
        case = _near_limit(rng)
        assert _restart_faults(*case) == [], case


def test_speed_limits_are_the_sound_floats() -> None:
    rng = np.random.default_rng(6)
    cases = SPEED_CASES + [tuple(float(v) for v in np.exp(rng.uniform(-8.0, 3.0, 3)))
                           for _ in range(100)]
    assert [c for c in cases if _speed_faults(*c)] == []


def test_exact_powers_give_the_exact_count() -> None:
    """x a power of zeta1: the ratio is an integer n and m is n, not n + 1 (the bound may
    exceed n by its margin)."""
    for zeta1, n in ((0.5, 1), (0.5, 7), (0.25, 3), (0.75, 5)):
        x = F(zeta1) ** n
        c1, e, r = 1.0, float(x), 1.0 - zeta1               # e (1 - zeta1) / (c1 r) = e
        assert F(e) * (1 - F(zeta1)) / (F(c1) * F(r)) == x  # exactly
        m, bound = rr.iterations(c1, r, zeta1, e)
        assert m == max(1, n) and n <= bound < n + 1e-9


def test_degenerate_cases() -> None:
    assert rr.radii(2.0, 0.0, 0.5) == (math.inf, math.inf, math.inf)
    assert rr.iterations(2.0, math.inf, 0.5, 1e-3) == (1, -math.inf)
    assert rr.iterations(2.0, 0.0, 0.5, 1e-3) == (1, -math.inf)
    assert rr.frequency_min(math.inf) == 0.0 and rr.frequency_min(0.0) == math.inf
    assert rr.radii(1e200, 1e200, 0.5)[2] == 0.0         # c1 c2 overflows: r = 0, not -0
    with pytest.raises(ValueError, match="e > 0 and 0 < zeta1 < 1"):
        rr.iterations(1.0, 1.0, 0.5, 0.0)


def _identity(x: Any) -> Any:
    return x


@pytest.mark.parametrize("kind", sorted(ADVERSARIAL))
def test_rounding_to_nearest_is_caught(monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    """With the module's outward steps switched to nearest (the one-ulp moves and the
    libm margin made identities, the exact decisions replaced by their float forms),
    the checks above find a fault on the adversarial inputs."""
    for name in ("_dn", "_up", "_lib_dn", "_lib_up"):
        monkeypatch.setattr(rr, name, _identity)
    monkeypatch.setattr(rr, "quotient_down", lambda a, b: a / b)
    monkeypatch.setattr(rr, "EXACT_M_MAX", -1)      # m = ceil(bound), the float ratio
    check, cases = ADVERSARIAL[kind]
    assert all(check(*case) for case in cases)
    assert sum(bool(_speed_faults(*c)) for c in SPEED_CASES) == len(SPEED_CASES)


@pytest.mark.parametrize("step", range(5))
def test_each_rounding_step_of_the_radii_is_needed(monkeypatch: pytest.MonkeyPatch,
                                                   step: int) -> None:
    """:func:`radii` rounds five operations (c1 c2 up, zeta1 / . down, 1 - zeta1 down,
    its product with r' down, zeta2 / c1 down): with any one of them rounded to nearest
    instead, some input of the adversarial and random pool breaks a rule."""
    calls = {"n": 0}

    def skip(real: Callable[[Any], Any]) -> Callable[[Any], Any]:
        def op(x: Any) -> Any:
            calls["n"] += 1
            return x if calls["n"] - 1 == step else real(x)
        return op

    monkeypatch.setattr(rr, "_dn", skip(rr._dn))
    monkeypatch.setattr(rr, "_up", skip(rr._up))
    rng = np.random.default_rng(1)
    pool = [c[:3] for c in ADVERSARIAL["radii"][1]] + [_draw(rng)[:3] for _ in range(3000)]
    for case in pool:
        calls["n"] = 0
        if _radius_faults(*case):
            return
    pytest.fail(f"rounding step {step} of radii() to nearest is not caught")
