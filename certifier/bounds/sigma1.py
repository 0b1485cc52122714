"""sigma1 of eq. 1.2: a lower bound of lambda_min(D(q)) over W."""

from __future__ import annotations

from robocert.certifier.bounds.base import (
    CANDIDATE_METHODS,
    Bound,
    BoundContext,
    BoundResult,
    relative_gap,
)
from robocert.certifier.bounds.inertia import inertia_bound
from robocert.certifier.bounds.lipschitz import batched_eigvalsh
from robocert.certifier.multistart import sample_box

__all__ = ["Sigma1Bound"]


class Sigma1Bound(Bound):
    """sigma1 of eq. 1.2: a lower bound of lambda_min(D(q)) over W."""

    name = "sigma1"

    def compute(self, ctx: BoundContext) -> BoundResult:
        att, best_name, best, details, proof = inertia_bound(ctx, "sigma1")
        if best > 0:
            return BoundResult("sigma1", best, att["attained"], att["witness"],
                               f"proven lower bound: the largest of the proven candidates "
                               f"(here {best_name.replace('_', ' ')}: "
                               f"{CANDIDATE_METHODS[best_name]}); attained by multi-start "
                               "IPOPT", True, lower=best,
                               gap=relative_gap(best, att["attained"]), status=att["status"],
                               details=details, proof=proof)
        if not att["converged"]:
            return BoundResult("sigma1", None, att["attained"], att["witness"],
                               "no proven bound and the optimisation did not converge", False,
                               status=att["status"], details=details)
        margin = ctx.options.sigma_margin
        value = att["attained"] * (1 - margin)
        rng = ctx.rng("sigma1-verify")
        pts = sample_box(rng, ctx.ws_bd.lower, ctx.ws_bd.upper, ctx.options.verify_samples)
        sampled = float(batched_eigvalsh(ctx.robot.fast("D"), pts)[:, 0].min())
        details.update({"margin": margin, "verify_samples": int(pts.shape[0]),
                        "verify_min": sampled})
        if sampled < value:
            value = sampled * (1 - margin)
            details["note"] = "the dense sample went below the IPOPT minimum; value lowered"
        return BoundResult("sigma1", value, att["attained"], att["witness"],
                           f"NOT PROVEN: attained minimum (multi-start IPOPT) reduced by "
                           f"{100 * margin:g} %, checked on {pts.shape[0]} random "
                           "configurations", False, gap=relative_gap(value, att["attained"]),
                           status=att["status"], details=details)

