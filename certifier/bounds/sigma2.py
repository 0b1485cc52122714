"""sigma2 of eq. 1.2: an upper bound of lambda_max(D(q)) over W."""

from __future__ import annotations

from robocert.certifier.bounds.base import (
    CANDIDATE_METHODS,
    Bound,
    BoundContext,
    BoundResult,
    relative_gap,
)
from robocert.certifier.bounds.inertia import inertia_bound

__all__ = ["Sigma2Bound"]


class Sigma2Bound(Bound):
    """sigma2 of eq. 1.2: an upper bound of lambda_max(D(q)) over W (always proven)."""

    name = "sigma2"

    def compute(self, ctx: BoundContext) -> BoundResult:
        att, best_name, best, details, proof = inertia_bound(ctx, "sigma2")
        return BoundResult("sigma2", best, att["attained"], att["witness"],
                           f"proven upper bound: the smallest of the proven candidates "
                           f"(here {best_name.replace('_', ' ')}: "
                           f"{CANDIDATE_METHODS[best_name]}); attained by multi-start IPOPT",
                           True, upper=best, gap=relative_gap(best, att["attained"]),
                           status=att["status"], details=details, proof=proof)

