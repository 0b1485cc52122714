"""What sigma1 and sigma2 share: the extreme eigenvalues of D(q) over W.

The attained extremes (multi-start IPOPT on u^T D(q) u over unit u), the proven candidates
of the expansion (Weyl-type, entry-wise, Lipschitz grid) and the branch and bound of
:func:`robocert.certifier.proven.prove_inertia_eigs`, each computed once per certificate
(cached in the :class:`~robocert.certifier.bounds.base.BoundContext`), and the proof of
the tightest (:mod:`.proofs`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.bounds.base import (
    BoundContext,
    bnb_details,
    bnb_processes,
    candidate_details,
    merge_attained,
    pick_tightest,
)
from robocert.certifier.bounds.lipschitz import batched_eigvalsh, lipschitz_grid, matrix_lipschitz
from robocert.certifier.bounds.proofs import recompute_proof, search_proof
from robocert.certifier.bounds.rounding import REL
from robocert.certifier.multistart import MultiStartNLP, sample_box
from robocert.certifier.proof_record import BoundProof
from robocert.certifier.proven import prove_inertia_eigs
from robocert.certifier.proven.inertia_gravity import EIG_FORMS

__all__ = ["inertia_bound", "inertia_proven"]


def _inertia_attained(ctx: BoundContext, sense: int, label: str) -> dict[str, Any]:
    """min (sense=+1) or max (sense=-1) of u^T D(q) u over W x {||u|| = 1}."""
    key = f"inertia:{sense}"
    if key in ctx.cache:
        return ctx.cache[key]
    robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
    n = robot.n
    rng = ctx.rng(label)
    pts = sample_box(rng, ws.lower, ws.upper, opt.samples)
    mats = np.asarray(robot.fast("D").batch(pts)).reshape(-1, n, n)
    lam, vec = np.linalg.eigh(mats)
    idx = 0 if sense > 0 else n - 1
    order = np.argsort(sense * lam[:, idx])[:opt.starts]
    q_s, u_s = ca.SX.sym("q", n), ca.SX.sym("u", n)
    expr = ca.dot(u_s, robot.sym.D(q_s) @ u_s)
    nlp = ctx.cache.get(f"nlp:{key}")
    if nlp is None:
        nlp = MultiStartNLP(f"inertia_{label}", ca.vertcat(q_s, u_s), sense * expr,
                            ca.dot(u_s, u_s) - 1)
        ctx.cache[f"nlp:{key}"] = nlp
    lo, hi = ws.opt_box()
    starts = [np.concatenate([pts[r], vec[r, :, idx]]) for r in order]
    res = nlp.solve(starts, np.concatenate([lo, -2 * np.ones(n)]),
                    np.concatenate([hi, 2 * np.ones(n)]),
                    on_start=lambda: ctx.progress(label))
    best_sample = pts[order[0]]
    cands = [ws.wrap(c) for c in [best_sample] + ([res.x[:n]] if res.x is not None else [])]
    evals = [np.linalg.eigvalsh(robot.D(c))[idx] for c in cands]
    pick = int(np.argmin(sense * np.array(evals)))
    out = {"attained": float(evals[pick]), "witness": ws.wrap(cands[pick]).tolist(),
           "converged": res.converged, "status": res.status_summary(),
           "from_sample": pick == 0 and res.x is not None and len(evals) > 1
           and sense * evals[0] < sense * evals[1] - 1e-12}
    ctx.cache[key] = out
    return out


def inertia_proven(ctx: BoundContext) -> dict[str, Any]:
    """Proven candidates for min lambda_min(D) and max lambda_max(D) over W."""
    if "inertia_proven" in ctx.cache:
        return ctx.cache["inertia_proven"]
    robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
    exp = ctx.expansion("D", 2, ws)
    a0, rho, norms = exp.matrix_split()
    lam0 = np.linalg.eigvalsh(a0)
    entry = float(np.linalg.norm(exp.sup_bound(), 2)) * (1 + REL)
    lip = matrix_lipschitz(exp, norms)
    grid, margin = lipschitz_grid(exp, ws, opt.grid_points, lip)
    lam = batched_eigvalsh(robot.fast("D"), grid)
    lo_g, hi_g = float(lam[:, 0].min()), float(lam[:, -1].max())
    out = {
        "lower": {"fourier_weyl": float(lam0[0] - rho - REL * abs(lam0[0])),
                  "lipschitz_grid": lo_g - margin - REL * abs(lo_g)},
        "upper": {"fourier_weyl": float(lam0[-1] + rho + REL * abs(lam0[-1])),
                  "lemma_2_4_entrywise": entry,
                  "lipschitz_grid": hi_g + margin + REL * abs(hi_g)},
        "grid_points": int(grid.shape[0]), "grid_margin": float(margin),
    }
    ctx.cache["inertia_proven"] = out
    return out


def _inertia_bnb(ctx: BoundContext) -> Any:
    """:func:`robocert.certifier.proven.prove_inertia_eigs` over W (None when switched off)."""
    opt = ctx.options
    if not opt.branch_and_bound:
        return None
    if "inertia_bnb" not in ctx.cache:
        ws = ctx.ws_bd
        # the multi-start extremes of both senses are the searches' first incumbents
        witnesses = tuple(np.array(_inertia_attained(ctx, sense, label)["witness"])
                          for sense, label in ((+1, "sigma1"), (-1, "sigma2")))
        ctx.cache["inertia_bnb"] = prove_inertia_eigs(
            ctx.robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
            max_boxes=opt.bnb_max_boxes, seed=opt.seed, processes=bnb_processes(opt),
            record=True, witnesses=witnesses)
        ctx.progress("sigma branch and bound")
    return ctx.cache["inertia_bnb"]



def inertia_bound(ctx: BoundContext, name: str
                  ) -> tuple[dict[str, Any], str, float, dict[str, Any], BoundProof]:
    """(attained, best candidate name, its value, details, its proof) of sigma1 (``name``
    "sigma1": min lambda_min(D)) or sigma2 (max lambda_max(D)) over W, from the proven
    candidates of :func:`inertia_proven` and, when switched on, branch and bound."""
    sense = -1 if name == "sigma1" else +1
    att = _inertia_attained(ctx, -sense, name)
    prov = inertia_proven(ctx)
    ctx.progress(f"{name} proof")
    cands = dict(prov["lower" if sense < 0 else "upper"])
    bnb = _inertia_bnb(ctx)
    details: dict[str, Any] = {"grid_points": prov["grid_points"],
                               "grid_margin": prov["grid_margin"]}
    if bnb is not None:
        res = getattr(bnb, name)
        bound = float(res.lower if sense < 0 else res.upper)
        cands["branch_and_bound"] = bound
        details["branch_and_bound"] = bnb_details(res, bound)
        att = merge_attained(att, res, sense, ctx.ws_bd)
    best_name, best = pick_tightest(cands, sense, att["attained"], name)
    details.update(candidate_details(cands, best_name))
    if best_name == "branch_and_bound":
        form = EIG_FORMS["min" if sense < 0 else "max"]
        proof = search_proof(name, getattr(bnb, name), form, sense, cands[best_name],
                             ctx.ws_bd)
    else:
        proof = recompute_proof(name, best_name, sense, cands[best_name], ctx.ws_bd,
                                ctx.options)
    return att, best_name, best, details, proof

