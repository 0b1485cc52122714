"""Compute a closed-form or expansion candidate of a serial bound again, by the code that
computed it for the certificate (the check of a ``recompute`` proof,
:mod:`robocert.certifier.proof_check`).

The candidates and the functions behind them:

* sigma1, sigma2: ``fourier_weyl``, ``lemma_2_4_entrywise`` (sigma2), ``lipschitz_grid`` of
  :func:`.inertia.inertia_proven` (the exact expansion of D over W and a cell-centred grid);
* beta, c4: ``lemma_3_5`` (:func:`.beta.lemma35_b`), ``theorem_3_3``
  (:func:`.c4.theorem33_c4`), ``lemma_2_4_entrywise``, ``fourier_weyl``, ``lipschitz_grid``
  of :func:`.gravity_jacobian.dg_proven`;
* gamma: ``expansion_christoffel`` (:func:`.gamma.expansion_gamma`, Theorem 2.1 on the
  expansion) and ``frobenius_expansion`` (:func:`.gamma.frobenius_gamma`).
"""

from __future__ import annotations

from robocert.certifier.bounds.base import BoundContext
from robocert.certifier.bounds.beta import lemma35_b
from robocert.certifier.bounds.c4 import theorem33_c4
from robocert.certifier.bounds.gamma import expansion_gamma, frobenius_gamma
from robocert.certifier.bounds.gravity_jacobian import dg_proven
from robocert.certifier.bounds.inertia import inertia_proven
from robocert.certifier.bounds.workspace import Workspace

__all__ = ["recompute", "workspace_of"]


def workspace_of(ctx: BoundContext, quantity: str) -> Workspace:
    """The box W a bound is taken over: that of D and C (sigma1, sigma2, gamma) or that
    of dg/dq (beta, c4)."""
    return ctx.ws_bgj if quantity in ("beta", "c4") else ctx.ws_bd


def recompute(ctx: BoundContext, quantity: str, candidate: str) -> float | None:
    """The value of ``candidate`` for the bound ``quantity`` over its W, computed again.

    Args:
        ctx: the robot, its classes and the settings the candidate depends on.
        quantity: ``"sigma1"``, ``"sigma2"``, ``"gamma"``, ``"beta"`` or ``"c4"``.
        candidate: a closed-form or expansion candidate (not ``branch_and_bound``).

    Returns:
        the value, or None when ``candidate`` is not a candidate of ``quantity``
        (or, for ``frobenius_expansion``, was not computable for this robot).
    """
    robot = ctx.robot
    if quantity in ("sigma1", "sigma2"):
        side = "lower" if quantity == "sigma1" else "upper"
        return inertia_proven(ctx)[side].get(candidate)
    if quantity in ("beta", "c4"):
        if candidate == "lemma_3_5" and quantity == "beta":
            return lemma35_b(robot)[0]
        if candidate == "theorem_3_3" and quantity == "c4":
            return theorem33_c4(robot, ctx.ws_bgj)[0]
        if candidate in ("lemma_2_4_entrywise", "fourier_weyl", "lipschitz_grid"):
            return dg_proven(ctx, ctx.ws_bgj)[candidate]
        return None
    if quantity == "gamma":
        if candidate == "expansion_christoffel":
            return expansion_gamma(ctx)[0]
        if candidate == "frobenius_expansion":
            return frobenius_gamma(robot, seed=ctx.options.seed)[0]
    return None
