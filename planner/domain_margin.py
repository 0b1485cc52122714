"""q' between dense samples and its margin to the box D', proven or estimated.

q'(t) must stay in D' (eq. 5.14's interval D' of the Gunawardana thesis). At
the dense samples (:mod:`robocert.planner.dense`) q' = sigma(q) is exact;
between two samples a, b at distance h in s, each coordinate is bounded by the
smaller of the Lipschitz bound with |q'_s,j| <= (|q'_s,j(a)| + |q'_s,j(b)| +
h M')/2 and the chord bound max(q'_a, q'_b) + M' h^2 / 8, M' the larger end
value of |q'_ss,j| (:func:`q_full_boxes`). For serial robots q' = q is the
cubic spline, q_ss is linear on a piece and the margin is a proven bound. For
closed chains q'_s = rho q_s (eq. 1.9) and q'_ss = rho q_ss + rhodot(q', q'_s)
q_s (eq. 4.19 with s for t) are exact at the samples, but sigma(q(s)) has no
linear q'_ss, so its end values only estimate M' on the piece: without more,
that margin is approximate, accurate to O(h^3) q'_sss (pieces are short:
``subdivisions`` per toppra interval).

With :class:`ManifoldBounds` (c1 >= ||psi_q'^{-1}|| on the manifold in D',
Definition 5.1, and r' and zeta1 of Lemma 5.2, all from a proven domain
certificate) the passive joints get a proven bound instead
(:func:`passive_boxes`). While q' is in D', q'_s = rho q_s with rho =
psi_q'^{-1} [0; I], so ||q'_s|| <= c1 ||q_s|| <= c1 Q =: L (Q >= ||q_s|| on the
piece). Piece by piece from the start: if the continuation of q'_a has its
smallest distance m_a to a passive face of D' above L h, it cannot reach a
face within the piece (it would need a time m_a / L > h), so it stays in D'
and ends within L h of q'_a. With L h <= r' and ||q'_b - q'_a|| + 2 pad <= r'
(checked; pad = c1 res / (1 - zeta1), res the samples' residual, the
first-order distance of a sample to its exact root, not separately proven),
the continuation and the root near q'_b both solve psi(q') = [0; q(b)] in the
ball B_r' around the exact point at a (on the manifold), where the chord map
of eq. 5.3 contracts (Lemma 5.2): they are the same point, and the induction
goes on from q'_b. On a piece proven in D', q'_j lies within
(q'_a,j + q'_b,j)/2 +- L h / 2 (Lipschitz from both ends), which gives the
margin. The margin loses about L h / 2 against the estimate (first order
instead of third); where a piece cannot be proven this way, the estimate is
kept and the margin is reported as not proven.

A joint without limits has -inf / +inf as its faces: it is unbounded and
never decides the margin; the other coordinates keep theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.errors import DomainExitError
from robocert.planner.dense import Dense

__all__ = ["ManifoldBounds", "q_full_boxes", "passive_boxes", "domain_margin"]


@dataclass(frozen=True)
class ManifoldBounds:
    """Proven constants of the manifold phi(q') = 0 in D' (from a domain certificate).

    Attributes:
        c1: upper bound of ||psi_q'^{-1}||_2 on the manifold in D' (Definition 5.1).
        r_prime: a radius around every point of it within which the chord map of
            eq. 5.3 contracts (r' of eq. 5.16, or smaller).
        zeta1: the contraction factor on that ball (Lemma 5.2).
    """

    c1: float
    r_prime: float
    zeta1: float

    @classmethod
    def from_certificate(cls, cert: Any) -> ManifoldBounds | None:
        """From a domain certificate (its certificate.json dict, or an object with
        ``to_dict()``): None unless c1 and c2 are proven (r' needs both)."""
        from robocert.certifier.domain import certificate_proven

        if cert is not None and hasattr(cert, "to_dict"):
            cert = cert.to_dict()
        if not cert or not certificate_proven(cert) or cert.get("r_prime") is None:
            return None
        return cls(float(cert["c1"]["value"]), float(cert["r_prime"]), float(cert["zeta1"]))


def q_full_boxes(d: Dense, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ends of q' on every piece between dense samples, (M-1, n') each:
    the smaller of the Lipschitz bound and the chord plus M' h^2 / 8 (proven for the
    spline coordinates, estimated for sigma's; module docstring)."""
    qa, qb = d.q_full[:-1], d.q_full[1:]
    m2 = np.maximum(np.abs(d.q_full_ss[:-1]), np.abs(d.q_full_ss[1:]))
    lj = 0.5 * (np.abs(d.q_full_s[:-1]) + np.abs(d.q_full_s[1:]) + h[:, None] * m2)
    curv = m2 * h[:, None] ** 2 / 8.0
    up = np.minimum(0.5 * (qa + qb + lj * h[:, None]), np.maximum(qa, qb) + curv)
    low = np.maximum(0.5 * (qa + qb - lj * h[:, None]), np.minimum(qa, qb) - curv)
    return low, up


def passive_boxes(d: Dense, h: np.ndarray, qn: np.ndarray, n: int, lo: np.ndarray,
                  hi: np.ndarray, manifold: ManifoldBounds
                  ) -> tuple[np.ndarray, np.ndarray] | None:
    """Proven (low, up) of the passive coordinates on every piece, or None when the
    induction of the module docstring does not go through on some piece."""
    res = 0.0 if d.residual is None else float(np.max(d.residual))
    pad = manifold.c1 * res / (1.0 - manifold.zeta1)
    reach = manifold.c1 * qn * h                       # L h per piece
    qf = d.q_full[:, n:]
    m = np.min(np.minimum(hi[n:] - qf, qf - lo[n:]), axis=1) - pad
    step = np.linalg.norm(d.q_full[1:] - d.q_full[:-1], axis=1)
    ok = ((m[:-1] > reach) & (reach <= manifold.r_prime)
          & (step + 2.0 * pad <= manifold.r_prime)
          & (step <= reach + 2.0 * pad))      # what the identification implies: a check
    if not ok.all():
        return None
    mid = 0.5 * (qf[:-1] + qf[1:])
    half = (0.5 * reach + pad)[:, None]
    return np.maximum(mid - half, lo[n:]), np.minimum(mid + half, hi[n:])


def domain_margin(robot: Any, d: Dense, h: np.ndarray, qn: np.ndarray, n: int,
                  domain: tuple[np.ndarray, np.ndarray] | None,
                  manifold: ManifoldBounds | None
                  ) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Boxes of q' on every piece and their smallest distance to the faces of D'.

    Args:
        robot: the robot (``full_names`` of closed chains name the coordinates).
        d: the dense samples; h: the pieces' widths in s (M-1,).
        qn: upper bounds of ||q_s|| on the pieces (M-1,).
        n: number of actuated coordinates (the first n of q').
        domain: (lower, upper) of q' (rad / m; -inf / inf where a coordinate has no
            limit), or None.
        manifold: proven constants of the manifold in D' (closed chains), or None.

    Returns:
        (low, up, margin, box_proven): the lower and upper ends of q' on every
        piece, (M-1, n') each; the smallest distance to a face of D' (inf without a
        domain); whether the boxes are proven (serial robots, or closed chains whose
        passive boxes :func:`passive_boxes` proves).

    Raises:
        DomainExitError: a sample, or the bound between samples, is outside D'.
    """
    low, up = q_full_boxes(d, h)
    box_proven = d.det_psi is None
    margin = np.inf
    if domain is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in domain)
        gap = np.minimum(hi - up, low - lo)
        k, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
        margin = float(gap[k, j])
        if margin < 0.0:
            names = getattr(robot, "full_names", None) or [f"q{i + 1}" for i in range(len(lo))]
            raise DomainExitError(
                f"the path leaves D' at t = {d.t[k]:.6g} s (s = {d.s[k]:.6g}): "
                f"{names[j]} = {np.degrees(d.q_full[k, j]):.4f} deg, bounds "
                f"[{np.degrees(lo[j]):.4f}, {np.degrees(hi[j]):.4f}] deg, outside by "
                f"{np.degrees(-margin):.4f} deg", constraint=f"domain[{names[j]}]",
                where=float(d.t[k]), excess=-margin)
        if d.det_psi is not None and manifold is not None:
            proven = passive_boxes(d, h, qn, n, lo, hi, manifold)
            if proven is not None:
                low[:, n:], up[:, n:] = proven
                margin = float(np.min(np.minimum(hi - up, low - lo)))
                box_proven = True
    return low, up, margin, box_proven
