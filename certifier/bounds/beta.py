"""beta of eq. 1.2 by Theorem 3.2: b of Lemma 3.5 (eq. 3.17-3.21) for class BGJ robots."""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.certifier.bounds.base import (
    CANDIDATE_METHODS,
    Bound,
    BoundContext,
    BoundResult,
    candidate_details,
    pick_tightest,
    relative_gap,
)
from robocert.certifier.bounds.geometry import Geometry
from robocert.certifier.bounds.gravity_jacobian import (
    dg_attained,
    dg_candidates,
    dg_proof,
    dg_proven,
)
from robocert.certifier.bounds.rounding import REL
from robocert.dynamics.serial import SerialRobot

__all__ = ["BetaBound", "lemma35_b"]


def lemma35_b(robot: SerialRobot) -> tuple[float, dict[str, Any]]:
    """b of eq. 3.17 (Lemma 3.5), with the factor 2 of its proof (eq. 3.23, 3.41).

    Returns b and the intermediate numbers (mu_j, b_bar_k; 1-based keys).
    """
    geo = Geometry(robot)
    n = robot.n
    mu = [geo.mu(j) for j in range(n)]
    bb = [geo.bbar(k) for k in range(n)]
    total = sum(mu[j] ** 2 * (2 * sum(bb[k] ** 2 for k in range(j + 1, n)) + bb[j] ** 2)
                for j in range(n))
    info = {"mu": {str(j + 1): mu[j] for j in range(n)},
            "b_bar": {str(k + 1): bb[k] for k in range(n)},
            "m_bar": {str(i + 1): float(geo.mbar[i]) for i in range(n)}}
    return float(np.sqrt(total)) * (1 + REL), info



class BetaBound(Bound):
    """beta of eq. 1.2: Theorem 3.2 (b of Lemma 3.5) for class BGJ robots."""

    name = "beta"

    def compute(self, ctx: BoundContext) -> BoundResult:
        robot = ctx.robot
        b, info = lemma35_b(robot)
        if not ctx.classes.bgj:
            att = dg_attained(ctx, ctx.ws_bgj, "beta")
            return BoundResult(
                "beta", None, att["attained"], att["witness"],
                "no uniform bound: the robot is outside class BGJ (Theorem 3.1); b of Lemma "
                "3.5 bounds only the part B of eq. 3.9; see c4", False, scope="none",
                status=att["status"], limits=ctx.ws_bgj.limits_dict(),
                details={"lemma_3_5_b": b, **info,
                         "attained_over": "W (prismatic joints within limits)"})
        att = dg_attained(ctx, ctx.ws_bgj, "beta")
        cands = {"lemma_3_5": b, **dg_proven(ctx, ctx.ws_bgj)}
        att, extra, bnb = dg_candidates(ctx, ctx.ws_bgj, att, cands)
        best_name, best = pick_tightest(cands, +1, att["attained"], "beta")
        return BoundResult(
            "beta", best, att["attained"], att["witness"],
            f"proven: smallest of b of Lemma 3.5 / Theorem 3.2 (eq. 3.17-3.21), the "
            f"expansion bounds and the branch and bound (here {best_name.replace('_', ' ')}: "
            f"{CANDIDATE_METHODS[best_name]}); attained = max ||dg/dq|| by multi-start IPOPT",
            True, formula=b, upper=best, gap=relative_gap(best, att["attained"]),
            status=att["status"],
            details={**candidate_details(cands, best_name), **extra, **info},
            proof=dg_proof(ctx, "beta", ctx.ws_bgj, cands, best_name, bnb))

