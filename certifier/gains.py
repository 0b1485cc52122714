"""Controller gains from certified bounds, and the conditions that guarantee stability.

* PD with (simple) gravity compensation, u = K_P (q_d - q) - K_V qdot + g(q_d)
  (eq. 1.10, Theorem 4.1 of the Gunawardana thesis, Takegaki-Arimoto/Tomei): each
  diagonal gain k_pi must exceed beta, the bound of ||dg/dq|| (eq. 1.5); then
  dg/dq + K_P is positive definite. For a non-diagonal symmetric K_P the sufficient
  condition used is lambda_min(K_P) > beta.
* Tomei's adaptive PD (section 1.1): besides eq. 1.5 the adaptation weight delta must
  satisfy eq. 1.6,

      delta > max{ 2 sigma2 / sqrt(sigma1 lambda_m(K_P)),
                   [lambda_M(K_D)^2 / (2 lambda_m(K_P)) + 4 sigma2 + gamma / sqrt(2)]
                   / lambda_m(K_D) }.

The conclusions are global only with uniform bounds (robot in classes BD and BGJ, values
proven); :func:`certified_value` refuses other values unless asked to accept them.
Every violated condition raises :class:`robocert.errors.ControllerGainError` with the
condition and the numbers compared.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from robocert.errors import CertificateError, ControllerGainError

__all__ = [
    "certified_value",
    "gain_matrix",
    "check_pd_gravity",
    "pd_gravity_gains",
    "tomei_delta_min",
    "check_tomei",
    "tomei_delta",
]

PD_CONDITION = "k_pi > beta (eq. 1.5, Theorem 4.1)"
TOMEI_CONDITION = "delta > max{2 sigma2/sqrt(sigma1 lm(Kp)), [lM(Kd)^2/(2 lm(Kp)) " \
                  "+ 4 sigma2 + gamma/sqrt(2)]/lm(Kd)} (eq. 1.6)"


def certified_value(cert: dict[str, Any], name: str, require_proven: bool = True,
                    require_global: bool = True, task: Any = None,
                    path: str | Path = "certificate.json") -> float:
    """The ``value`` of bound ``name`` of a certificate dict, refusing unusable ones.

    Args:
        cert: the certificate (the parsed certificate.json).
        name: the bound, e.g. ``"beta"``.
        require_proven, require_global: refuse unproven / local bounds.
        task: when given, the certificate must have been computed for this task's robot
            and settings (:func:`robocert.provenance.check_source`).
        path: where ``cert`` was read from (messages).

    Raises:
        CertificateError: the certificate belongs to another robot or other settings
            (with ``task``), or the bound is missing, has no value, is not proven (when
            ``require_proven``) or is only local (when ``require_global``).
    """
    if task is not None:
        from robocert.provenance import check_source

        check_source(cert, task, path)
    bound = cert.get("bounds", {}).get(name)
    robot = cert.get("robot", "?")
    if bound is None or bound.get("value") is None:
        raise CertificateError(f"certificate of {robot}: no value for {name} "
                               f"({(bound or {}).get('method', 'not computed')})")
    if require_proven and not bound.get("proven", False):
        raise CertificateError(f"certificate of {robot}: {name} = {bound['value']:.6g} is not "
                               "proven (pass require_proven=False to use it anyway)")
    if require_global and bound.get("scope") != "global":
        raise CertificateError(f"certificate of {robot}: {name} is {bound.get('scope')} "
                               f"(limits {bound.get('limits')}); global stability needs a "
                               "uniform bound")
    return float(bound["value"])


def gain_matrix(k: Any, n: int, name: str) -> np.ndarray:
    """A scalar, an n-vector (diagonal) or an n x n symmetric matrix as an n x n array."""
    arr = np.asarray(k, dtype=float)
    if arr.ndim == 0:
        arr = arr * np.eye(n)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        raise ControllerGainError(f"{name} is a scalar, {n} numbers or {n}x{n}",
                                  {f"{name}_shape": list(arr.shape)})
    if not np.all(np.isfinite(arr)) or not np.allclose(arr, arr.T, rtol=0, atol=1e-12):
        raise ControllerGainError(f"{name} finite and symmetric", {name: arr.tolist()})
    return arr


def check_pd_gravity(kp: Any, beta: float, n: int) -> np.ndarray:
    """Check eq. 1.5 for K_P; returns K_P as a matrix.

    Raises:
        ControllerGainError: lambda_min(K_P) <= beta (for a diagonal K_P: some k_pi <= beta).
    """
    kp_m = gain_matrix(kp, n, "Kp")
    lam = float(np.linalg.eigvalsh(kp_m)[0])
    if not lam > beta:
        raise ControllerGainError(PD_CONDITION, {"lambda_min(Kp)": lam, "beta": beta})
    return kp_m


def pd_gravity_gains(beta: float, n: int, margin: float = 0.2) -> np.ndarray:
    """Diagonal K_P = (1 + margin) beta I (N m / rad), which satisfies eq. 1.5."""
    if not margin > 0:
        raise ControllerGainError("margin > 0", {"margin": margin})
    return check_pd_gravity((1 + margin) * max(beta, 0.0) + (0.0 if beta > 0 else margin),
                            beta, n)


def tomei_delta_min(sigma1: float, sigma2: float, gamma: float, kp: Any, kd: Any,
                    n: int) -> float:
    """The right-hand side of eq. 1.6 (K_P, K_D positive definite)."""
    kp_m, kd_m = gain_matrix(kp, n, "Kp"), gain_matrix(kd, n, "Kd")
    lkp = np.linalg.eigvalsh(kp_m)
    lkd = np.linalg.eigvalsh(kd_m)
    if not lkp[0] > 0 or not lkd[0] > 0:
        raise ControllerGainError("Kp and Kd positive definite (eq. 1.6)",
                                  {"lambda_min(Kp)": float(lkp[0]),
                                   "lambda_min(Kd)": float(lkd[0])})
    if not sigma1 > 0:
        raise ControllerGainError("sigma1 > 0 (eq. 1.2)", {"sigma1": sigma1})
    first = 2 * sigma2 / np.sqrt(sigma1 * lkp[0])
    second = (lkd[-1] ** 2 / (2 * lkp[0]) + 4 * sigma2 + gamma / np.sqrt(2)) / lkd[0]
    return float(max(first, second))


def check_tomei(delta: float, sigma1: float, sigma2: float, gamma: float, beta: float,
                kp: Any, kd: Any, n: int) -> float:
    """Check eq. 1.5 and eq. 1.6 for Tomei's adaptive PD; returns the eq. 1.6 threshold.

    Raises:
        ControllerGainError: K_P fails eq. 1.5 or delta fails eq. 1.6.
    """
    check_pd_gravity(kp, beta, n)
    dmin = tomei_delta_min(sigma1, sigma2, gamma, kp, kd, n)
    if not delta > dmin:
        raise ControllerGainError(TOMEI_CONDITION, {"delta": delta, "delta_min": dmin,
                                                    "sigma1": sigma1, "sigma2": sigma2,
                                                    "gamma": gamma})
    return dmin


def tomei_delta(cert: dict[str, Any], kp: Any, kd: Any, margin: float = 0.1,
                task: Any = None) -> float:
    """delta = (1 + margin) x the eq. 1.6 threshold, from a certificate's proven uniform bounds.

    Raises:
        CertificateError: the certificate is not for ``task`` (when given), or a needed
            bound is missing, not proven or not global.
        ControllerGainError: K_P fails eq. 1.5.
    """
    n = int(cert["n"])
    s1, s2 = certified_value(cert, "sigma1", task=task), certified_value(cert, "sigma2")
    gam, beta = certified_value(cert, "gamma"), certified_value(cert, "beta")
    check_pd_gravity(kp, beta, n)
    return (1 + margin) * tomei_delta_min(s1, s2, gam, kp, kd, n)
