"""gamma of eq. 1.3 by Theorem 2.1 (eq. 2.25-2.28), with the Christoffel bounds c_bar, and
by the Frobenius bound of :func:`frobenius_gamma`.

Outside class BD the same computation gives the local c3 of eq. 1.4.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.bounds.base import (
    CANDIDATE_METHODS,
    Bound,
    BoundContext,
    BoundResult,
    bnb_details,
    bnb_processes,
    candidate_details,
    pick_tightest,
    relative_gap,
)
from robocert.certifier.bounds.expansion import TrigExpansion
from robocert.certifier.bounds.proofs import (
    block_proof,
    christoffel_proof,
    gram_proof,
    recompute_proof,
    spectral_proof,
)
from robocert.certifier.bounds.rounding import REL
from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.multistart import MultiStartNLP, sample_box
from robocert.certifier.proven import prove_gamma
from robocert.certifier.proven.blocks import prove_coriolis_blocks
from robocert.certifier.proven.coriolis import (
    GRAM_FORM,
    coriolis_unfolding,
    prove_coriolis_gram,
)
from robocert.certifier.proven.pencil import prove_coriolis_pencil
from robocert.certifier.proven.spectral import prove_coriolis_spectral
from robocert.certifier.proven.torque import prove_coriolis_faces, prove_coriolis_torque
from robocert.dynamics.serial import SerialRobot
from robocert.errors import ModelError

__all__ = ["GammaBound", "christoffel_sound_bounds", "p_bar", "c_matrix_norm",
           "frobenius_gamma", "expansion_gamma"]


def christoffel_sound_bounds(exp: TrigExpansion, n: int) -> np.ndarray:
    """c_bar[i, j, k] >= sup |c_{ijk}(q)| over the box (eq. 2.25), 0-based indices."""
    return exp.sup_bound().reshape(-1)[:n ** 3].reshape((n, n, n), order="F")


def p_bar(cbar: np.ndarray) -> np.ndarray:
    """P_bar of eq. 2.26: P_bar[a, b] = sqrt(sum_i c_bar_{i,b,a}^2) (C[a,b] = sum_i c_iba qd_i)."""
    return np.sqrt(np.einsum("iba->ab", cbar ** 2))


def c_matrix_norm(robot: SerialRobot, q: np.ndarray, qdot: np.ndarray) -> float:
    """||C(q, qdot)||_2 / ||qdot|| (the left side of eq. 1.3 divided by ||qdot||)."""
    return float(np.linalg.norm(robot.C(q, qdot), 2) / np.linalg.norm(qdot))


def _coriolis_gram(robot: SerialRobot) -> tuple[ca.SX, list[int]]:
    """G(q) = M(q)^T M(q) with M[(a, b), i] = c_{iba}(q) (so C(q, qdot) = M(q) qdot
    reshaped, eq. 2.2; :func:`~robocert.certifier.proven.coriolis.coriolis_unfolding`); its
    upper triangle as a column and the joints it depends on."""
    n = robot.n
    m, q = coriolis_unfolding(robot)
    g = ca.mtimes(m.T, m)
    upper = ca.vertcat(*[g[i, j] for i in range(n) for j in range(i, n)])
    return upper, [k for k in range(n) if ca.depends_on(upper, q[k])]


def frobenius_gamma(robot: SerialRobot, checks: int = 8, seed: int = 0,
                    max_values: int = 20_000_000) -> tuple[float | None, dict[str, Any]]:
    """Proven gamma >= max ||C(q, qdot)||_2 / ||qdot|| over all q, from the Frobenius norm.

    ``||C||_2 <= ||C||_F = ||M(q) qdot|| <= sqrt(||G(q)||_2) ||qdot||`` with G of
    :func:`_coriolis_gram`, and ``||G(q)||_2 <= ||G_bar||_2`` when ``|G_ij(q)| <= G_bar_ij``
    (Lemma 2.4 of the Gunawardana thesis).  The Christoffel symbols have degree <= 2 in
    every revolute variable, so G has degree <= 4 and is recovered exactly from a tensor
    grid of 9 angles per joint it depends on (checked at ``checks`` random points); the sum
    of its absolute Fourier coefficients bounds |G_ij| (section 2.4).  Unlike Theorem 2.1,
    the maximum over q is taken after the symbols are combined.

    Returns:
        (gamma or None, details): None when G depends on a prismatic joint or the grid
        would exceed ``max_values`` values (the bound is then not computed).
    """
    n = robot.n
    upper, dep = _coriolis_gram(robot)
    links = robot.desc.links
    n_grid = 9 ** len(dep)
    if any(not links[k].revolute for k in dep) or n_grid * upper.numel() > max_values:
        return None, {"frobenius_skipped": "prismatic joint or grid too large"}
    q = robot.symbols.q
    x = ca.vertcat(*[q[k] for k in dep]) if dep else ca.SX.sym("unused", 1)
    f = ca.Function("coriolis_gram", [x], [upper], {"cse": True})
    nodes = 2 * np.pi * np.arange(9) / 9
    grid = np.array(list(itertools.product(*[nodes] * len(dep)))) if dep else np.zeros((1, 1))
    vals = np.asarray(f.map(grid.shape[0])(grid.T), dtype=float).T
    coeffs = vals.reshape(*([9] * len(dep)), vals.shape[1]).astype(complex)
    for axis in range(len(dep)):
        coeffs = np.fft.fft(coeffs, axis=axis) / 9
    flat = coeffs.reshape(-1, vals.shape[1])
    modes = np.rint(np.fft.fftfreq(9) * 9)
    rng = np.random.default_rng(seed)
    err = 0.0
    for _ in range(checks):
        pt = rng.uniform(-np.pi, np.pi, max(len(dep), 1))
        c = coeffs
        for axis in range(len(dep)):
            c = np.tensordot(np.exp(1j * modes * pt[axis]), c, axes=([0], [0]))
        exact = np.asarray(f(pt), dtype=float).ravel()
        err = max(err, float(np.abs(np.real(c) - exact).max(initial=0.0)))
    scale = max(1.0, float(np.abs(vals).max(initial=0.0)))
    if err > 1e-7 * scale:
        raise ModelError(f"expansion of the Coriolis Gram matrix does not reproduce the model "
                         f"(error {err:.3g}): a Christoffel symbol has degree > 2")
    sums = np.abs(flat).sum(axis=0)
    sums = sums * (1 + REL) + REL * float(sums.max(initial=0.0)) + err
    gbar = np.zeros((n, n))
    r = 0
    for i in range(n):
        for j in range(i, n):
            gbar[i, j] = gbar[j, i] = sums[r]
            r += 1
    norm = float(norm2_upper_nonneg(gbar[None])[0])
    value = math.sqrt(norm) * (1 + REL)
    return value, {"frobenius_grid_points": int(grid.shape[0]),
                   "frobenius_check_error": err}


def expansion_gamma(ctx: BoundContext) -> tuple[float, TrigExpansion, np.ndarray]:
    """Theorem 2.1's gamma = ||P_bar|| (eq. 2.26-2.28) with c_bar the sums of the absolute
    coefficients of the exact expansion of each Christoffel symbol over W; returns it,
    the expansion and c_bar."""
    exp = ctx.expansion("christoffel", 2, ctx.ws_bd)
    cbar = christoffel_sound_bounds(exp, ctx.robot.n)
    return float(np.linalg.norm(p_bar(cbar), 2)) * (1 + REL), exp, cbar


#: Box budget of the Coriolis Gram search, in Christoffel-symbol budgets
#: (``bnb_christoffel_boxes``).
GRAM_BOX_FACTOR = 5
#: Box budget of the Coriolis spectral, torque, pencil and faces searches, in the same
#: units: a 4-dimensional spectral search (joints and angles) reaches 1 % in 10 000-17 000
#: boxes (5-12 s); an 8-dimensional torque search of a 5-joint arm in 850-4 000, a pencil
#: search in 2 000-3 200; the faces search of random arm 8 (R-R-P-R-R, 8 dimensions, 30 375
#: terms a face) in 22 149.
SPECTRAL_BOX_FACTOR = 3


class GammaBound(Bound):
    """gamma of eq. 1.3 (local c3 of eq. 1.4 outside class BD): the smallest of Theorem
    2.1's ||P_bar|| (kept as ``formula``), the Frobenius bound of :func:`frobenius_gamma`
    and, when enabled, the branch-and-bound ones: a block of joints and its coupling,
    :func:`~robocert.certifier.proven.blocks.prove_coriolis_blocks`, when a block is
    chosen; Theorem 2.1 with proven Christoffel maxima;
    :func:`~robocert.certifier.proven.coriolis.prove_coriolis_gram`; and the
    spectral norm itself, as
    :func:`~robocert.certifier.proven.spectral.prove_coriolis_spectral`, as the Coriolis
    torque at unit speed, :func:`~robocert.certifier.proven.torque.prove_coriolis_torque`,
    as the norm of the Christoffel pencil,
    :func:`~robocert.certifier.proven.pencil.prove_coriolis_pencil`, and as the torque over
    the faces of the cube of velocities,
    :func:`~robocert.certifier.proven.torque.prove_coriolis_faces`.  After the block,
    each runs when its search is small enough and the bounds before it are not within
    the gap."""

    name = "gamma"

    def compute(self, ctx: BoundContext) -> BoundResult:
        robot, ws = ctx.robot, ctx.ws_bd
        formula, exp, cbar = expansion_gamma(ctx)
        maxima = self._christoffel_maxima(ctx, exp, cbar)
        att = self._attained(ctx)
        cands = {"expansion_christoffel": formula}
        details: dict[str, Any] = {"witness_qdot": att["qdot"]}
        opt = ctx.options
        frob, frob_info = frobenius_gamma(robot, seed=opt.seed)
        if frob is not None:
            cands["frobenius_expansion"] = frob
        details.update(frob_info)
        res = gram = blocks = None
        norms: dict[str, Any] = {}
        if opt.branch_and_bound:
            witness = (np.array(att["witness"]), np.array(att["qdot"]))
            blocks = prove_coriolis_blocks(
                robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
                max_boxes=SPECTRAL_BOX_FACTOR * opt.bnb_christoffel_boxes, seed=opt.seed,
                record=True, witness=witness, processes=bnb_processes(opt), c_bar=cbar,
                attained=att["attained"])
            if blocks is not None and blocks.cover is not None:
                ctx.progress("gamma block branch and bound")
                cands["coriolis_blocks"] = float(blocks.upper)
                details["coriolis_blocks"] = {
                    **bnb_details(blocks, blocks.upper),
                    "block": [j + 1 for j in blocks.block], "coupling": blocks.coupling,
                    "rest": blocks.rest,
                    "attained_is": "||C(q, x) x||_2 at the search's witness, unit x at rest "
                                   "outside the block (at most ||C(q, x)||_2 there)"}
            # every search below runs only when it can gain: no bound goes below the
            # attained max ||C||, and the others may already be within the gap of it
            if min(cands.values()) > (1 + opt.bnb_rel_gap) * att["attained"]:
                res = prove_gamma(robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
                                  refine=0, max_boxes=opt.bnb_christoffel_boxes,
                                  seed=opt.seed, processes=bnb_processes(opt), record=True)
                ctx.progress("gamma branch and bound")
                cands["branch_and_bound"] = float(res.upper)
                bnb = bnb_details(res, res.upper)
                bnb["attained_is"] = ("||P_bar|| of the attained Christoffel maxima (the "
                                      "least Theorem 2.1 can give), not a value of ||C||")
                bnb["christoffel_symbols"] = {
                    st: sum(v == st for v in res.maxima.symbol_status.values())
                    for st in sorted(set(res.maxima.symbol_status.values()))}
                details["branch_and_bound"] = bnb
                maxima = np.maximum(maxima, res.maxima.attained)
            if min(cands.values()) > (1 + opt.bnb_rel_gap) * att["attained"]:
                gram = prove_coriolis_gram(robot, (ws.lower, ws.upper),
                                           rel_gap=opt.bnb_rel_gap,
                                           max_boxes=GRAM_BOX_FACTOR * opt.bnb_christoffel_boxes,
                                           seed=opt.seed, record=True,
                                           processes=bnb_processes(opt))
                ctx.progress("gamma Gram branch and bound")
            if gram is not None and gram.cover is not None:
                cands["coriolis_gram"] = float(gram.upper)
                details["coriolis_gram"] = {
                    **bnb_details(gram, gram.upper),
                    "attained_is": "sqrt(lambda_max(M^T M)) at the witness (the Frobenius "
                                   "bound there), not a value of ||C||"}
            for name, search, extra, attained_is in (
                    ("coriolis_spectral", prove_coriolis_spectral, {},
                     "||C(q, w)||_2 at the search's witness, unit w"),
                    ("coriolis_torque", prove_coriolis_torque, {"witness": witness},
                     "||C(q, x) x||_2 at the search's witness, unit x (at most "
                     "||C(q, x)||_2 there)"),
                    ("coriolis_pencil", prove_coriolis_pencil, {"witness": witness},
                     "||sum_a y_a Gamma_a(q)||_2 at the search's witness, unit y (at most "
                     "max ||C(q, w)||_2 over unit w there)"),
                    ("coriolis_faces", prove_coriolis_faces, {"witness": witness},
                     "||C(q, x) x||_2 / ||x||^2 at the search's witness (at most "
                     "||C(q, x / ||x||)||_2 there)")):
                if min(cands.values()) <= (1 + opt.bnb_rel_gap) * att["attained"]:
                    break
                found = search(robot, (ws.lower, ws.upper), rel_gap=opt.bnb_rel_gap,
                               max_boxes=SPECTRAL_BOX_FACTOR * opt.bnb_christoffel_boxes,
                               seed=opt.seed, record=True, processes=bnb_processes(opt),
                               **extra)
                ctx.progress(f"gamma {name.split('_')[1]} branch and bound")
                if found is not None and found.cover is not None:
                    norms[name] = found
                    cands[name] = float(found.upper)
                    details[name] = {**bnb_details(found, found.upper),
                                     "attained_is": attained_is}
        best_name, best = pick_tightest(cands, +1, att["attained"], "gamma")
        details.update(candidate_details(cands, best_name))
        if best_name == "coriolis_blocks" and blocks is not None:
            proof = block_proof("gamma", blocks, robot.n, best, ws, opt.seed)
        elif best_name in norms:
            proof = spectral_proof("gamma", norms[best_name], robot.n, best, ws, best_name)
        elif best_name == "coriolis_gram":
            proof = gram_proof("gamma", gram, GRAM_FORM, best, ws)
        elif best_name == "branch_and_bound" and res is not None:
            proof = christoffel_proof("gamma", res, ws)
        else:
            proof = recompute_proof("gamma", best_name, +1, cands[best_name], ws, opt)
        details.update({"gamma_from_christoffel_maxima": float(np.linalg.norm(p_bar(maxima),
                                                                              2)),
                        "christoffel_maxima_status": ctx.cache.get("chris_status", ""),
                        "christoffel_bounds_max": float(cbar.max(initial=0.0)),
                        "expansion_check_error": exp.check_error})
        return BoundResult(
            "gamma", best, att["attained"], att["witness"],
            f"the smallest of the proven candidates {', '.join(k.replace('_', ' ') for k in cands)}"
            f" (Theorem 2.1's gamma = ||P_bar||, eq. 2.26-2.28, is recorded as formula; here "
            f"{best_name.replace('_', ' ')}: {CANDIDATE_METHODS[best_name]}); attained = "
            "max ||C(q, qdot)|| over unit qdot by multi-start IPOPT", True,
            formula=formula, upper=best, gap=relative_gap(best, att["attained"]),
            status=att["status"], details=details, proof=proof)

    def _christoffel_maxima(self, ctx: BoundContext, exp: TrigExpansion,
                            cbar: np.ndarray) -> np.ndarray:
        """max |c_ijk(q)| per symbol by multi-start IPOPT from the best grid nodes."""
        robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
        n = robot.n
        vals = exp.values[:, :n ** 3].reshape(-1, n, n, n, order="F")
        maxima = np.abs(vals).max(axis=0)
        q_s = ca.SX.sym("q", n)
        w = ca.SX.sym("w", n ** 3)
        nlp = MultiStartNLP("christoffel_max", q_s, -ca.dot(w, robot.sym.christoffel(q_s)),
                            p=w)
        lo, hi = ws.opt_box()
        tol = 1e-12 * max(1.0, float(cbar.max(initial=0.0)))
        solved = converged = 0
        for i, j, k in itertools.product(range(n), repeat=3):
            if i > j or cbar[i, j, k] <= tol:
                continue
            col = np.abs(vals[:, i, j, k])
            top = np.argsort(-col)[:opt.christoffel_starts]
            sign = 1.0 if vals[top[0], i, j, k] >= 0 else -1.0
            weights = np.zeros(n ** 3)
            weights[i + n * j + n * n * k] = sign
            res = nlp.solve([exp.grid[t] for t in top], lo, hi, p=weights)
            solved += 1
            converged += int(res.converged)
            if res.converged:
                maxima[i, j, k] = max(maxima[i, j, k], -res.f)
            maxima[j, i, k] = maxima[i, j, k]
        ctx.progress("christoffel maxima")
        ctx.cache["chris_status"] = f"{converged}/{solved} symbols converged"
        return maxima

    def _attained(self, ctx: BoundContext) -> dict[str, Any]:
        robot, ws, opt = ctx.robot, ctx.ws_bd, ctx.options
        n = robot.n
        rng = ctx.rng("gamma")
        pts = sample_box(rng, ws.lower, ws.upper, opt.samples)
        qd = rng.standard_normal((opt.samples, n))
        qd /= np.linalg.norm(qd, axis=1, keepdims=True)
        cm = np.asarray(robot.fast("C").batch(pts, qd)).reshape(-1, n, n)
        _, sv, vt = np.linalg.svd(cm)
        order = np.argsort(-sv[:, 0])[:opt.starts]
        q_s, qd_s, v_s = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("v", n)
        cv = robot.sym.C(q_s, qd_s) @ v_s
        nlp = MultiStartNLP("gamma_attained", ca.vertcat(q_s, qd_s, v_s), -ca.dot(cv, cv),
                            ca.vertcat(ca.dot(qd_s, qd_s) - 1, ca.dot(v_s, v_s) - 1))
        lo, hi = ws.opt_box()
        ones = 2 * np.ones(2 * n)
        starts = [np.concatenate([pts[r], qd[r], vt[r, 0]]) for r in order]
        res = nlp.solve(starts, np.concatenate([lo, -ones]), np.concatenate([hi, ones]),
                        on_start=lambda: ctx.progress("gamma"))
        cands = [(pts[order[0]], qd[order[0]])]
        if res.x is not None:
            cands.append((ws.wrap(res.x[:n]), res.x[n:2 * n]))
        evals = [c_matrix_norm(robot, c[0], c[1]) for c in cands]
        pick = int(np.argmax(evals))
        return {"attained": float(evals[pick]), "witness": ws.wrap(cands[pick][0]).tolist(),
                "qdot": (cands[pick][1] / np.linalg.norm(cands[pick][1])).tolist(),
                "status": res.status_summary(), "converged": res.converged}

