"""The arithmetic of Theorem 5.2: radii, initiation period, iterations, restarts.

* :func:`radii`: r' = zeta1 / (c1 c2) (eq. 5.16), zeta2 = (1 - zeta1) r' (eq. 5.22),
  r = zeta2 / c1 (eq. 5.19).
* :func:`period_and_speed`: T_i <= r / ||qdot||_max (eq. 5.23), from the one of the
  two that is given; :func:`frequency_min`: f_i >= 1 / Ti_max.
* :func:`iterations`: the smallest integer m >= ln(e (1 - zeta1) / (c1 r)) / ln(zeta1)
  (eq. 5.24; at least 1).
* :func:`restart_radii`: the same when every initiation starts from the previous iterate
  instead of the exact solution (see :mod:`robocert.certifier.domain` for the argument).

Rounding. The inputs c1, c2, zeta1, e are floats (c1 and c2 upper bounds); the numbers
computed from them are asserted by the certificate and compared exactly downstream
(:mod:`robocert.certifier.exact_compare`), so each is rounded in the direction that keeps
the guarantee true for the exact real numbers:

* every radius (r', zeta2, r, r'*, r*) is a lower bound of its exact value: each
  operation is moved one ulp (:func:`~robocert.certifier.interval.rounding._dn`,
  :func:`~robocert.certifier.interval.rounding._up`) in the direction that makes the
  result smaller (a numerator down, a denominator up), and a result below 0 is 0.
  Theorem 5.2 holds with any smaller radius: the chord map contracts by zeta1 on a ball
  of radius rho <= zeta1 / (c1 c2) (eq. 5.16), and r = zeta2 / c1 with
  zeta2 = (1 - zeta1) rho is the radius of eq. 5.19 for that ball, so the printed
  triple (r', zeta2, r) is itself a valid instance of the lemma;
* c1* = c1 / (1 - c1 c2 e) is an upper bound (every bound of ||psi_q'^{-1}|| may be
  replaced by a larger one), with c1 c2 e rounded up;
* Ti_max = r / ||qdot||max and ||qdot||max = r / T_i are the largest floats at most
  the exact quotient (:func:`~robocert.certifier.exact_compare.quotient_down`): eq. 5.23
  asks T_i ||qdot|| <= r; f_i_min is the smallest float at least 1 / Ti_max;
* m (and m*) is the exact smallest integer m >= 1 with zeta1^m <= x, x = e (1 - zeta1) /
  (c1 r) (x = e / r'* for restarts), decided in rational arithmetic
  (:class:`fractions.Fraction`; every float is a rational): that is
  m >= ln(x) / ln(zeta1) (ln zeta1 < 0) with no rounding at all. The ratio itself
  (``m_bound``, reported) is an upper bound: ln of x rounded down and ln zeta1 rounded up
  by the libm margin of :mod:`robocert.certifier.interval.rounding` (256 ulp relative,
  checked by :func:`~robocert.certifier.interval.environment.ensure_environment`), the
  quotient rounded up; it only picks where the exact search starts (its lower
  counterpart) and, beyond :data:`EXACT_M_MAX`, where exact powers would be too long,
  m is the ceiling of that upper bound.

And the readers of a certificate read from JSON that the planner, the controller check
and the simulator use: :func:`certificate_proven`, :func:`certified_rate`,
:func:`realtime_constants`. Units: rad, rad/s, s, Hz.
"""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from robocert.certifier.exact_compare import quotient_down, sum_at_most
from robocert.certifier.interval.environment import ensure_environment
from robocert.certifier.interval.rounding import _dn, _lib_dn, _lib_up, _up
from robocert.errors import CertificateError

__all__ = ["radii", "iterations", "restart_radii", "period_and_speed", "frequency_min",
           "certificate_proven", "certified_rate", "realtime_constants", "EXACT_M_MAX"]

#: Largest iteration count decided exactly (zeta1^m as a Fraction has about 53 m bits);
#: above it m is the ceiling of the outward-rounded ratio of logarithms.
EXACT_M_MAX = 4096


def _low(x: Any) -> float:
    """A computed lower bound of a non-negative radius as a float, 0 when it fell below."""
    return max(0.0, float(x))


def radii(c1: float, c2: float, zeta1: float) -> tuple[float, float, float]:
    """(r', zeta2, r) of eqs. 5.16, 5.22 and 5.19 (rad), each a lower bound of its exact
    value: r' = zeta1 / (c1 c2) with c1 c2 rounded up and the quotient down, zeta2 =
    (1 - zeta1) r' and r = zeta2 / c1 rounded down (from the printed r', zeta2, so the
    three satisfy eqs. 5.22 and 5.19 as inequalities in the safe direction). All are
    infinite when c2 = 0 (psi_q' constant: eq. 5.3 is then exact after one step, from
    anywhere)."""
    if c2 == 0.0:
        return math.inf, math.inf, math.inf
    with np.errstate(over="ignore", under="ignore"):
        r_prime = _low(_dn(zeta1 / _up(c1 * c2)))
        zeta2 = _low(_dn(_dn(1.0 - zeta1) * r_prime))
        r = _low(_dn(zeta2 / c1))
    return r_prime, zeta2, r


def _log_ratio(x_lo: float, x_hi: float, zeta1: float) -> tuple[float, float]:
    """(lower, upper) bounds of ln(x) / ln(zeta1) for x in [x_lo, x_hi] (0 < x_lo, 0 <
    zeta1 < 1): libm logarithms widened by the margin of
    :mod:`robocert.certifier.interval.rounding`, the quotients rounded outward."""
    ensure_environment()
    with np.errstate(divide="ignore", over="ignore"):
        lx = np.log(np.array([x_lo, x_hi]))
        lz = np.log(np.array([zeta1, zeta1]))
        # N = -ln x in [n_lo, n_hi], D = -ln zeta1 in [d_lo, d_hi], D > 0
        n_lo, n_hi = -float(_lib_up(lx[1:])[0]), -float(_lib_dn(lx[:1])[0])
        d_lo, d_hi = -float(_lib_up(lz[:1])[0]), -float(_lib_dn(lz[1:])[0])
        upper = float(_up(n_hi / (d_lo if n_hi >= 0.0 else d_hi)))
        lower = float(_dn(n_lo / (d_hi if n_lo >= 0.0 else d_lo)))
    return lower, upper


def _count(x: Fraction, zeta1: float, x_lo: float, x_hi: float) -> tuple[int, float]:
    """(m, bound): the smallest integer m >= 1 with zeta1^m <= x (x > 0 exact, 0 < zeta1
    < 1, [x_lo, x_hi] floats around x), i.e. m >= ln(x) / ln(zeta1), and an upper bound
    of that ratio (see the module docstring).

    Raises:
        ValueError: x <= 0 (e <= 0) or zeta1 outside (0, 1).
    """
    if not (x > 0 and 0.0 < zeta1 < 1.0):
        raise ValueError(f"eq. 5.24 needs e > 0 and 0 < zeta1 < 1, got x = {float(x)!r}, "
                         f"zeta1 = {zeta1!r}")
    lower, bound = _log_ratio(x_lo, x_hi, zeta1)
    if bound > EXACT_M_MAX:
        return max(1, math.ceil(bound)), bound
    # ceil(lower) <= the exact ceiling; the search only moves up, so m is exact even if not
    m = max(1, math.ceil(lower)) if math.isfinite(lower) else 1
    z = Fraction(zeta1)
    power = z ** m
    while power > x:               # zeta1^m decreases with m: the first m that fits
        m += 1
        power *= z
    return m, bound


def iterations(c1: float, r: float, zeta1: float, e: float) -> tuple[int, float]:
    """(m, bound): the smallest integer m >= 1 with m >= ln(e (1 - zeta1) / (c1 r)) / ln zeta1
    (eq. 5.24), decided exactly (zeta1^m <= e (1 - zeta1) / (c1 r) in rational
    arithmetic), and an upper bound of that right-hand side (-inf when r is infinite or 0:
    a start at the solution is exact after one step). ``r`` is the printed radius: m is
    sound for the starts the certificate covers, ||q - q_*|| <= r."""
    if math.isinf(r) or r == 0.0:
        return 1, -math.inf
    x = Fraction(e) * (1 - Fraction(zeta1)) / (Fraction(c1) * Fraction(r))
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        x_lo = float(_dn(_dn(e * _dn(1.0 - zeta1)) / _up(c1 * r)))
        x_hi = float(_up(_up(e * _up(1.0 - zeta1)) / _dn(c1 * r)))
    if not x_lo > 0.0:
        x_lo = float(np.nextafter(0.0, 1.0))
    return _count(x, zeta1, x_lo, x_hi)


def period_and_speed(r: float, qdot_max: float | None,
                     Ti: float | None) -> tuple[float, float, str]:
    """(qdot_max, Ti_max, given) from eq. 5.23: Ti_max the largest float <= r / qdot_max
    when ``qdot_max`` is given, else qdot_max the largest float <= r / Ti, so that
    Ti_max qdot_max <= r holds exactly; ``given`` names the one given."""
    if qdot_max is not None:
        return qdot_max, float(quotient_down(r, qdot_max)), "qdot_max"
    if Ti is None:
        raise ValueError("give qdot_max or Ti")
    return float(quotient_down(r, Ti)), Ti, "Ti"


def frequency_min(ti_max: float) -> float:
    """f_i_min, the smallest float >= 1 / ``ti_max`` (Hz; inf for ti_max <= 0, 0 for inf):
    an initiation frequency f_i >= f_i_min has period 1 / f_i <= Ti_max."""
    if not ti_max > 0.0:
        return math.inf
    if math.isinf(ti_max):
        return 0.0
    f = 1.0 / ti_max
    if math.isfinite(f) and Fraction(f) * Fraction(ti_max) < 1:
        f = math.nextafter(f, math.inf)
    return f


def restart_radii(c1: float, c2: float, zeta1: float, e: float, r0: float,
                  qdot_max: float | None = None, Ti: float | None = None) -> dict[str, Any]:
    """Theorem 5.2 when every initiation starts from the previous iterate.

    With q'_f = sigma(q_prev) and a start q'_* within e of it: c1* = c1 / (1 - c1 c2 e),
    r'* = zeta1 / (c1* c2), r* = ((1 - zeta1) r'* - (1 + zeta1) e) / c1*, and
    m* >= ln(e / r'*) / ln(zeta1) (the argument is in :mod:`robocert.certifier.domain`).
    c1* is rounded up (c1 c2 e up, 1 - c1 c2 e down), r'* and r* down (every numerator
    down, every denominator up; the argument holds for any r'* at most zeta1 / (c1* c2)
    with r* computed from it), m* decided exactly for the printed r'* as
    :func:`iterations`, and r'* + e <= r0 decided exactly.

    Args:
        c1, c2, zeta1, e: the certificate's constants.
        r0: the growth of D' to the box over which the b_ij of c2 hold (rad).
        qdot_max, Ti: the one given in the spec (as for eq. 5.23).

    Returns:
        ``valid`` (False with a ``reason`` when e is too large for the argument), ``c1``
        (c1*), ``r_prime`` (r'*), ``r`` (r*), ``m``, ``m_bound``, ``qdot_max``, ``Ti_max``,
        ``f_i_min``.
    """
    if c2 == 0.0:
        out: dict[str, Any] = {"valid": True, "c1": c1, "r_prime": math.inf, "r": math.inf,
                               "m": 1, "m_bound": -math.inf}
    else:
        with np.errstate(over="ignore", under="ignore"):
            k = float(_up(_up(c1 * c2) * e))
            if not k < 1.0:
                return {"valid": False, "reason": f"c1 c2 e = {k:.3g} >= 1"}
            c1s = float(_up(c1 / _dn(1.0 - k)))
            rps = _low(_dn(zeta1 / _up(c1s * c2)))
            zeta2s = float(_dn(_dn(1.0 - zeta1) * rps))
            start = float(_up(_up(1.0 + zeta1) * e))
            rs = float(_dn(_dn(zeta2s - start) / c1s))
        if not rs > 0.0:
            return {"valid": False, "reason": f"(1 + zeta1) e = {start:.3g} rad is "
                                              f"not below (1 - zeta1) r'* = "
                                              f"{zeta2s:.3g} rad"}
        if not sum_at_most(rps, e, r0):
            return {"valid": False, "reason": f"r'* + e = {rps + e:.4g} rad exceeds "
                                              f"{r0:.4g} rad, the growth of the box of c2"}
        x_lo, x_hi = float(_dn(e / rps)), float(_up(e / rps))
        m, m_bound = _count(Fraction(e) / Fraction(rps), zeta1, x_lo, x_hi)
        out = {"valid": True, "c1": c1s, "r_prime": rps, "r": rs, "m": m, "m_bound": m_bound}
    qd, ti, _ = period_and_speed(out["r"], qdot_max, Ti)
    out.update(qdot_max=qd, Ti_max=ti, f_i_min=frequency_min(ti))
    return out


# ------------------------------------------------------------ certificates read from JSON
def certificate_proven(data: dict[str, Any]) -> bool:
    """Whether a domain certificate read from JSON rests on proven c1 and c2.

    Its top-level ``proven`` (see :attr:`robocert.certifier.domain.DomainCertificate.proven`),
    else ``c1.proven`` and ``c2.proven``; a missing flag counts as not proven.
    """
    if "proven" in data:
        return bool(data["proven"])
    return all(bool((data.get(c) or {}).get("proven", False)) for c in ("c1", "c2"))


def certified_rate(cert: dict[str, Any], key: str, path: str | Path,
                   restarts: bool = False) -> float:
    """``cert[key]`` of a certificate read from JSON (``"r"`` in rad, ``"qdot_max"`` in
    rad/s, ``"Ti_max"`` in s) as a float; with ``restarts``, from its ``restart`` block
    (:func:`restart_radii`) when that is valid.

    JSON has no infinity: the certificate writes r = inf (and then qdot_max =
    r / T_i = inf) as null. r is infinite exactly when c2 = 0 (psi_q' constant,
    eq. 5.3 exact after one step; :func:`radii`), so null with c2 = 0 is read as
    unbounded; null with c2 != 0 is refused.

    Raises:
        CertificateError: the value is missing or null while c2 is not 0.
    """
    rs = cert.get("restart") or {}
    src = rs if restarts and rs.get("valid") else cert
    val = src.get(key)
    if val is not None:
        return float(val)
    c2 = (cert.get("c2") or {}).get("value")
    if c2 is not None and float(c2) == 0.0:
        return math.inf
    raise CertificateError(f"{path}: '{key}' is null but c2 = {c2!r} is not 0, so it is not "
                           "an unbounded radius; the certificate is unusable, certify again")


def realtime_constants(cert: dict[str, Any], path: str | Path = "certificate.json"
                       ) -> tuple[float, int, float, bool]:
    """(Ti_max, m, r, restarts) of a domain certificate read from JSON, for a real-time
    loop that starts every initiation from the previous iterate: the ``restart`` block
    when it is valid (``restarts`` True), else Theorem 5.2 as printed, for exact starts.

    Raises:
        CertificateError: as :func:`certified_rate`.
    """
    rs = cert.get("restart") or {}
    restarts = bool(rs.get("valid"))
    m = (rs if restarts else cert).get("m")
    if isinstance(m, bool) or not isinstance(m, int):
        raise CertificateError(f"{path}: 'm' must be an integer, got {m!r}; certify again")
    return (certified_rate(cert, "Ti_max", path, restarts), m,
            certified_rate(cert, "r", path, restarts), restarts)
