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

from robocert.errors import CertificateError, ControllerGainError, StageFileError

__all__ = [
    "certified_value",
    "check_bound_consistent",
    "LOWER_BOUNDS",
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


#: Bounds that are lower bounds of a minimised quantity (the others bound a maximum).
LOWER_BOUNDS = ("sigma1",)


def _number_field(bound: dict[str, Any], key: str, path: str | Path, where: str) -> float | None:
    """``bound[key]`` as a float (None when absent or null); StageFileError naming it."""
    val = bound.get(key)
    if val is None:
        return None
    if isinstance(val, bool) or not isinstance(val, int | float) or not np.isfinite(val):
        raise StageFileError(path, "", f"{where}.{key}", f"expected a number, got "
                                                         f"{type(val).__name__} {val!r}")
    return float(val)


def check_bound_consistent(bound: Any, name: str,
                           path: str | Path = "certificate.json") -> float | None:
    """The ``value`` of a serial certificate's bound after the checks that need no proof.

    A maximum's bound (beta, sigma2, gamma, c4) must be at least its ``attained`` value
    and a minimum's (sigma1) at most; a ``proven`` bound must have its proven ``upper``
    (``lower`` for sigma1) equal to its value (a bound as robocert writes it, with a
    ``method``, always states it, and its method is not one that found no bound) and,
    when the file lists the proven candidates, be the tightest of them (never tighter
    than ``attained``). These
    hold for every certificate as written, whatever its digest, so an edit of ``value``
    or ``proven`` alone is refused.

    Raises:
        StageFileError: naming the file and the field ``bounds.<name>.<key>``.
    """
    where = f"bounds.{name}"
    if not isinstance(bound, dict):
        raise StageFileError(path, "", where, f"expected an object, got {type(bound).__name__}")
    value = _number_field(bound, "value", path, where)
    attained = _number_field(bound, "attained", path, where)
    proven = bound.get("proven", False)
    if not isinstance(proven, bool):
        raise StageFileError(path, "", f"{where}.proven", f"expected true or false, got "
                                                          f"{proven!r}")
    if value is None:
        return None
    lower = name in LOWER_BOUNDS
    tol = 1e-9 * max(1.0, abs(value))
    if attained is not None and (attained - value > tol if not lower
                                 else value - attained > tol):
        raise StageFileError(path, "", f"{where}.value",
                             f"{value!r} is {'above' if lower else 'below'} the attained "
                             f"{attained!r}, so it is not a bound; certify again")
    if not proven:
        return value
    side = "lower" if lower else "upper"
    stated = _number_field(bound, side, path, where)
    method = bound.get("method")
    if isinstance(method, str) and (side not in bound or method.startswith("no ")):
        # a bound as robocert writes it: proven ones carry their proven side, and a
        # method that found no bound cannot be proven
        raise StageFileError(path, "", f"{where}.proven",
                             f"true, but the bound has no proven {side} value (method: "
                             f"{method[:60]!r}); certify again")
    if side in bound and (stated is None or abs(stated - value) > tol):
        raise StageFileError(path, "", f"{where}.{side}",
                             f"a proven bound has {side} = value, got {stated!r} and "
                             f"{value!r}; certify again")
    details = bound.get("details")
    cands = details.get("proven_candidates") if isinstance(details, dict) else None
    if isinstance(cands, dict) and cands:
        nums = [v for v in cands.values() if isinstance(v, int | float)
                and not isinstance(v, bool)]
        if len(nums) != len(cands):
            raise StageFileError(path, "", f"{where}.details.proven_candidates",
                                 "expected numbers")
        best = max(nums) if lower else min(nums)
        if attained is not None:
            best = min(best, attained) if lower else max(best, attained)
        frm = details.get("value_from")
        if abs(best - value) > tol or (frm is not None and frm not in cands):
            raise StageFileError(path, "", f"{where}.value",
                                 f"proven, but {value!r} is not the tightest of its proven "
                                 f"candidates ({best!r}); certify again")
    return value


def certified_value(cert: dict[str, Any], name: str, require_proven: bool = True,
                    require_global: bool = True, task: Any = None,
                    path: str | Path = "certificate.json") -> float:
    """The ``value`` of bound ``name`` of a certificate dict, refusing unusable ones.

    The bound is first checked for what needs no proof
    (:func:`check_bound_consistent`: value beyond attained, a proven value equal to its
    proven bound and its tightest candidate); a contradiction is a
    :class:`~robocert.errors.StageFileError`, not a bound that is merely unusable.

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
        StageFileError: the bound contradicts itself (:func:`check_bound_consistent`).
    """
    if task is not None:
        from robocert.provenance import check_source

        check_source(cert, task, path)
    bounds = cert.get("bounds", {})
    if not isinstance(bounds, dict):
        raise StageFileError(path, "", "bounds", f"expected an object, got "
                                                 f"{type(bounds).__name__}")
    bound = bounds.get(name)
    robot = cert.get("robot", "?")
    value = None if bound is None else check_bound_consistent(bound, name, path)
    if bound is None or value is None:
        raise CertificateError(f"certificate of {robot}: no value for {name} "
                               f"({(bound or {}).get('method', 'not computed')})")
    if require_proven and not bound.get("proven", False):
        raise CertificateError(f"certificate of {robot}: {name} = {value:.6g} is not "
                               "proven (pass require_proven=False to use it anyway)")
    if require_global and bound.get("scope") != "global":
        raise CertificateError(f"certificate of {robot}: {name} is {bound.get('scope')} "
                               f"(limits {bound.get('limits')}); global stability needs a "
                               "uniform bound")
    return value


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
