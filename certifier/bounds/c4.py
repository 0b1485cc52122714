"""c4 of eq. 1.4 by Theorem 3.3 (eq. 3.42-3.44): robots outside class BGJ, local to the
prismatic limits."""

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
from robocert.certifier.bounds.beta import lemma35_b
from robocert.certifier.bounds.geometry import Geometry
from robocert.certifier.bounds.gravity_jacobian import (
    dg_attained,
    dg_candidates,
    dg_proof,
    dg_proven,
)
from robocert.certifier.bounds.rounding import REL
from robocert.certifier.bounds.workspace import Workspace
from robocert.dynamics.serial import SerialRobot

__all__ = ["C4Bound", "theorem33_c4"]


def theorem33_c4(robot: SerialRobot, ws: Workspace) -> tuple[float, dict[str, Any]]:
    """c4 of eq. 3.42-3.44, valid for |q_i| <= q_bar_i (prismatic limits of ``ws``).

    The bound of the (j, i) entry uses mu_{j,i} and that of the (j, k) entry, k < i, uses
    mu_{k,i}, as Lemma 3.6 (cases D and E) proves; eq. 3.44 prints mu_{j,i} in both.
    """
    b, info = lemma35_b(robot)
    geo = Geometry(robot)
    n = robot.n
    us = {}
    for i in range(n):
        if geo.rev[i]:
            continue
        g_m = geo.mbar[i] * geo.g
        ubar = np.zeros((i + 1, i + 1))
        for j in range(i + 1):
            for k in range(j, i + 1):
                if k == i and geo.rev[j]:
                    ubar[j, k] = g_m * geo.mu(j) * geo.mu_pair(j, i)
                elif k < i and geo.rev[j] and geo.rev[k]:
                    ubar[j, k] = g_m * geo.mu(j) * geo.mu_pair(k, i) * ws.qbar(i)
        us[str(i + 1)] = float(np.sqrt(sum(2 * (ubar[j, j + 1:] ** 2).sum() + ubar[j, j] ** 2
                                           for j in range(i + 1))))
    info["u"] = us
    return (b + sum(us.values())) * (1 + REL), info



class C4Bound(Bound):
    """c4 of eq. 1.4 by Theorem 3.3 (robots outside class BGJ; local to the limits)."""

    name = "c4"

    def compute(self, ctx: BoundContext) -> BoundResult:
        ws = ctx.ws_bgj
        formula, info = theorem33_c4(ctx.robot, ws)
        att = dg_attained(ctx, ws, "c4")
        cands = {"theorem_3_3": formula, **dg_proven(ctx, ws)}
        att, extra, bnb = dg_candidates(ctx, ws, att, cands)
        best_name, best = pick_tightest(cands, +1, att["attained"], "c4")
        lim = ", ".join(f"{k} in [{v[0]:g}, {v[1]:g}] m" for k, v in ws.limits_dict().items())
        return BoundResult(
            "c4", best, att["attained"], att["witness"],
            f"local (valid only for {lim}): smallest of c4 of Theorem 3.3 (eq. 3.42-3.44) and "
            f"the expansion and branch-and-bound bounds (here {best_name.replace('_', ' ')}: "
            f"{CANDIDATE_METHODS[best_name]}); attained by multi-start IPOPT", True,
            formula=formula, upper=best, gap=relative_gap(best, att["attained"]),
            status=att["status"], scope="local", limits=ws.limits_dict(),
            details={**candidate_details(cands, best_name), **extra, **info},
            proof=dg_proof(ctx, "c4", ws, cands, best_name, bnb))
