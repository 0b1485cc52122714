"""The arithmetic of Theorem 5.2: radii, initiation period, iterations, restarts.

* :func:`radii`: r' = zeta1 / (c1 c2) (eq. 5.16), zeta2 = (1 - zeta1) r' (eq. 5.22),
  r = zeta2 / c1 (eq. 5.19).
* :func:`period_and_speed`: T_i <= r / ||qdot||_max (eq. 5.23) with equality, from the
  one of the two that is given.
* :func:`iterations`: the smallest integer m >= ln(e (1 - zeta1) / (c1 r)) / ln(zeta1)
  (eq. 5.24; at least 1).
* :func:`restart_radii`: the same when every initiation starts from the previous iterate
  instead of the exact solution (see :mod:`robocert.certifier.domain` for the argument).

and the readers of a certificate read from JSON that the planner, the controller check
and the simulator use: :func:`certificate_proven`, :func:`certified_rate`,
:func:`realtime_constants`. Units: rad, rad/s, s.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from robocert.errors import CertificateError

__all__ = ["radii", "iterations", "restart_radii", "period_and_speed", "certificate_proven",
           "certified_rate", "realtime_constants"]


def radii(c1: float, c2: float, zeta1: float) -> tuple[float, float, float]:
    """(r', zeta2, r) of eqs. 5.16, 5.22 and 5.19 (rad); all infinite when c2 = 0
    (psi_q' constant: eq. 5.3 is then exact after one step, from anywhere)."""
    if c2 == 0.0:
        return math.inf, math.inf, math.inf
    r_prime = zeta1 / (c1 * c2)
    zeta2 = (1.0 - zeta1) * r_prime
    return r_prime, zeta2, zeta2 / c1


def iterations(c1: float, r: float, zeta1: float, e: float) -> tuple[int, float]:
    """(m, bound): the smallest integer m >= 1 with m >= ln(e (1 - zeta1) / (c1 r)) / ln zeta1
    (eq. 5.24), and that right-hand side (-inf when r is infinite)."""
    if math.isinf(r):
        return 1, -math.inf
    bound = math.log(e * (1.0 - zeta1) / (c1 * r)) / math.log(zeta1)
    return max(1, math.ceil(bound)), bound


def period_and_speed(r: float, qdot_max: float | None,
                     Ti: float | None) -> tuple[float, float, str]:
    """(qdot_max, Ti_max, given) from eq. 5.23 with equality: Ti_max = r / qdot_max when
    ``qdot_max`` is given, else qdot_max = r / Ti; ``given`` names the one given."""
    if qdot_max is not None:
        return qdot_max, r / qdot_max, "qdot_max"
    if Ti is None:
        raise ValueError("give qdot_max or Ti")
    return r / Ti, Ti, "Ti"


def restart_radii(c1: float, c2: float, zeta1: float, e: float, r0: float,
                  qdot_max: float | None = None, Ti: float | None = None) -> dict[str, Any]:
    """Theorem 5.2 when every initiation starts from the previous iterate.

    With q'_f = sigma(q_prev) and a start q'_* within e of it: c1* = c1 / (1 - c1 c2 e),
    r'* = zeta1 / (c1* c2), r* = ((1 - zeta1) r'* - (1 + zeta1) e) / c1*, and
    m* >= ln(e / r'*) / ln(zeta1) (the argument is in :mod:`robocert.certifier.domain`).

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
        k = c1 * c2 * e
        if not k < 1.0:
            return {"valid": False, "reason": f"c1 c2 e = {k:.3g} >= 1"}
        c1s = c1 / (1.0 - k)
        rps = zeta1 / (c1s * c2)
        rs = ((1.0 - zeta1) * rps - (1.0 + zeta1) * e) / c1s
        if not rs > 0.0:
            return {"valid": False, "reason": f"(1 + zeta1) e = {(1 + zeta1) * e:.3g} rad is "
                                              f"not below (1 - zeta1) r'* = "
                                              f"{(1 - zeta1) * rps:.3g} rad"}
        if rps + e > r0:
            return {"valid": False, "reason": f"r'* + e = {rps + e:.4g} rad exceeds "
                                              f"{r0:.4g} rad, the growth of the box of c2"}
        m_bound = math.log(e / rps) / math.log(zeta1)
        out = {"valid": True, "c1": c1s, "r_prime": rps, "r": rs,
               "m": max(1, math.ceil(m_bound)), "m_bound": m_bound}
    qd, ti, _ = period_and_speed(out["r"], qdot_max, Ti)
    out.update(qdot_max=qd, Ti_max=ti, f_i_min=1.0 / ti if ti > 0.0 else math.inf)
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
