"""max ||dg/dq|| over a workspace: what beta and c4 share.

The attained maximum (multi-start IPOPT on s u^T dg/dq u over unit u, s = +-1), the
proven candidates of the expansion (entry-wise Lemma 2.4, Weyl-type, Lipschitz grid) and
the branch and bound of :func:`robocert.certifier.proven.prove_hessian_norm`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.bounds.base import (
    BoundContext,
    bnb_details,
    bnb_processes,
    merge_attained,
)
from robocert.certifier.bounds.lipschitz import batched_eigvalsh, lipschitz_grid, matrix_lipschitz
from robocert.certifier.bounds.proofs import recompute_proof, search_proof
from robocert.certifier.bounds.rounding import REL
from robocert.certifier.bounds.workspace import Workspace
from robocert.certifier.multistart import MultiStartNLP, sample_box
from robocert.certifier.proof_record import BoundProof
from robocert.certifier.proven import prove_hessian_norm
from robocert.certifier.proven.inertia_gravity import HESSIAN_FORM
from robocert.dynamics.serial import SerialRobot

__all__ = ["gravity_jacobian_norm", "dg_attained", "dg_proven", "dg_candidates", "dg_proof"]


def gravity_jacobian_norm(robot: SerialRobot, q: np.ndarray) -> float:
    """||dg/dq(q)||_2 = the largest |eigenvalue| (dg/dq is symmetric, Lemma 3.4)."""
    return float(np.max(np.abs(np.linalg.eigvalsh(robot.dg(q)))))



def dg_attained(ctx: BoundContext, ws: Workspace, label: str) -> dict[str, Any]:
    """max over W of ||dg/dq|| = max_{u, s = +-1} s u^T dg u, multi-start IPOPT."""
    robot, opt = ctx.robot, ctx.options
    n = robot.n
    rng = ctx.rng(label)
    pts = sample_box(rng, ws.lower, ws.upper, opt.samples)
    mats = np.asarray(robot.fast("dg").batch(pts)).reshape(-1, n, n)
    lam, vec = np.linalg.eigh(mats)
    absmax = np.abs(lam).argmax(axis=1)
    score = np.abs(lam[np.arange(len(pts)), absmax])
    order = np.argsort(-score)[:opt.starts]
    q_s, u_s, s_s = ca.SX.sym("q", n), ca.SX.sym("u", n), ca.SX.sym("s")
    nlp = MultiStartNLP(f"dg_{label}", ca.vertcat(q_s, u_s),
                        -s_s * ca.dot(u_s, robot.sym.dg(q_s) @ u_s), ca.dot(u_s, u_s) - 1,
                        p=s_s)
    lo, hi = ws.opt_box()
    lbx, ubx = np.concatenate([lo, -2 * np.ones(n)]), np.concatenate([hi, 2 * np.ones(n)])
    best_x, results = None, []
    for r in order:
        s = float(np.sign(lam[r, absmax[r]]) or 1.0)
        res = nlp.solve([np.concatenate([pts[r], vec[r, :, absmax[r]]])], lbx, ubx,
                        p=np.array([s]), on_start=lambda: ctx.progress(label))
        results.append(res)
        if res.converged and (best_x is None
                              or gravity_jacobian_norm(robot, ws.wrap(res.x[:n]))
                              > gravity_jacobian_norm(robot, best_x)):
            best_x = ws.wrap(res.x[:n])
    cands = [pts[order[0]]] + ([best_x] if best_x is not None else [])
    evals = [gravity_jacobian_norm(robot, c) for c in cands]
    pick = int(np.argmax(evals))
    conv = sum(r.converged for r in results)
    return {"attained": float(evals[pick]), "witness": ws.wrap(cands[pick]).tolist(),
            "status": f"{conv}/{len(results)} starts converged", "converged": conv > 0}


def dg_proven(ctx: BoundContext, ws: Workspace) -> dict[str, float]:
    """Proven candidates for max ||dg/dq|| over W (expansion and Lipschitz grid)."""
    exp = ctx.expansion("dg", 1, ws)
    a0, rho, norms = exp.matrix_split()
    lip = matrix_lipschitz(exp, norms)
    grid, margin = lipschitz_grid(exp, ws, ctx.options.grid_points, lip)
    lam = batched_eigvalsh(ctx.robot.fast("dg"), grid)
    return {"lemma_2_4_entrywise": float(np.linalg.norm(exp.sup_bound(), 2)) * (1 + REL),
            "fourier_weyl": float(np.abs(np.linalg.eigvalsh(a0)).max() * (1 + REL) + rho),
            "lipschitz_grid": float(np.abs(lam).max() * (1 + REL) + margin)}


def dg_candidates(ctx: BoundContext, ws: Workspace, att: dict[str, Any],
                  cands: dict[str, float]) -> tuple[dict[str, Any], dict[str, Any], Any]:
    """Add the branch-and-bound candidate for max ||dg/dq|| over ``ws`` (when switched on)
    to ``cands``; returns (attained, possibly from its witness, details, and the
    branch-and-bound result with its cover or None)."""
    opt = ctx.options
    if not opt.branch_and_bound:
        return att, {}, None
    res = prove_hessian_norm(ctx.robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
                             max_boxes=opt.bnb_max_boxes, seed=opt.seed, record=True,
                             witness=att["witness"], processes=bnb_processes(opt))
    ctx.progress("dg/dq branch and bound")
    cands["branch_and_bound"] = float(res.upper)
    return merge_attained(att, res, +1, ws), {"branch_and_bound": bnb_details(res,
                                                                                 res.upper)}, res


def dg_proof(ctx: BoundContext, quantity: str, ws: Workspace, cands: dict[str, float],
             best_name: str, bnb: Any) -> BoundProof:
    """The proof of the winning candidate ``best_name`` of beta or c4 (``quantity``)."""
    if best_name == "branch_and_bound":
        return search_proof(quantity, bnb, HESSIAN_FORM, +1, cands[best_name], ws)
    return recompute_proof(quantity, best_name, +1, cands[best_name], ws, ctx.options)

