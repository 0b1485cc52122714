"""The c1 and b_ij of the domain certificate (section 5.5 of the Gunawardana thesis) from a
cover of the actuated coordinates, for robots whose covering of the whole of q' is too
large (the spatial Delta robot: n' = 9, n = 3).

:func:`actuated_c1` covers the actuated part D'_q of a box D' by cells with proven passive
enclosures (:func:`robocert.certifier.actuated_cover.cover_branch`, the branch of the
robot's reference), proves that D' holds no other solution of phi(q') = 0
(:func:`robocert.certifier.branch_exclusion.prove_single_branch`: every point of the
manifold in D' lies in a cell) and bounds c1 (Definition 5.1) over the cells cut to the
passive part D'_p by :func:`robocert.certifier.actuated_cover.prove_c1_actuated`.
:func:`actuated_b_matrix` gives the b_ij (eq. 5.18) over the same cells, grown by a
margin, in the form ``(B used, B attained, proven, status)``.

Both bounds are proven over the manifold in D' when the branch and bound is finite and
the exclusion succeeds; when the exclusion fails (D' holds a second branch, or its budget
ends) they are upper bounds on the followed branch only, reported not proven with the
reason (:data:`BRANCH_ONLY`).

Units: radians for revolute coordinates, metres for prismatic ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robocert.certifier.actuated_b import BBound, prove_b_actuated
from robocert.certifier.actuated_cover import (
    BranchCover,
    C1Bound,
    cover_branch,
    grid_counts,
    prove_c1_actuated,
    restrict_cover,
    sample_branch,
)
from robocert.certifier.branch_exclusion import ExclusionResult, prove_single_branch
from robocert.certifier.domain_certificate import DomainBound
from robocert.certifier.krawczyk import PassiveEnclosure
from robocert.certifier.manifold import ManifoldSample

__all__ = ["actuated_c1", "actuated_b_matrix", "branch_manifold_sample", "BranchProof",
           "BRANCH_ONLY", "C1_CELL_DEG"]

#: Initial side of the cells of the actuated box (deg for revolute coordinates).
C1_CELL_DEG = 2.0
#: Why bounds from the cover of the actuated coordinates are not proven when the exclusion
#: of other branches fails.
BRANCH_ONLY = ("upper bounds on the branch of sigma followed from the reference only "
               "(Krawczyk: a unique solution in each cell's box), not proven over D'")


@dataclass(frozen=True)
class BranchProof:
    """What :func:`actuated_c1` proved, for :func:`actuated_b_matrix`.

    Attributes:
        c1: the branch and bound of c1 (its final cells in ``c1.cover``).
        exclusion: the proof that D' holds no other branch (None when not run,
            ``prove = false``).
        cover: the initial cells (of :data:`C1_CELL_DEG`) cut to the passive part of D'.
        full: the initial cells over the whole actuated part of D', with their boxes U
            (the cells of the exclusion; ``cover`` and all later cells lie in them).
        grid: cells per actuated coordinate of the regular partition they start from
            (:func:`robocert.certifier.actuated_cover.grid_counts`).
    """

    c1: C1Bound
    exclusion: ExclusionResult | None
    cover: BranchCover
    full: BranchCover
    grid: np.ndarray

    @property
    def single_branch(self) -> bool:
        """The exclusion ran and proved that every point of the manifold in D' is in a
        cell."""
        return self.exclusion is not None and self.exclusion.proven

    def caveat(self) -> str:
        """"" when the exclusion is proven, else why the bounds hold on the branch only."""
        if self.single_branch:
            return ""
        why = ("no proof run (prove = false)" if self.exclusion is None
               else self.exclusion.summary())
        return f"; {BRANCH_ONLY}: {why}"


def branch_manifold_sample(robot: Any, lower: np.ndarray, upper: np.ndarray,
                           n_grid: int = 41) -> ManifoldSample:
    """The covering of the manifold part of D' by the actuated coordinates: sigma on the
    branch of the reference at an ``n_grid^n`` grid of the actuated part of D', the points
    whose passive part lies in D' kept (a :class:`ManifoldSample`, as the tensor-grid
    covering gives, with ``n_solves`` the grid points solved)."""
    n = robot.n
    s = sample_branch(robot, lower[:n], upper[:n], n_grid=n_grid)
    keep = np.all((s.q_full[:, n:] >= lower[n:]) & (s.q_full[:, n:] <= upper[n:]), axis=1)
    return ManifoldSample(points=s.q_full[keep], inv_norm=s.inv_norm[keep], n_grid=n_grid,
                          n_solves=len(s.q_full) + s.n_failed)


def actuated_c1(robot: Any, lower: np.ndarray, upper: np.ndarray, rel_gap: float,
                prove: bool = True, max_time_s: float | None = None
                ) -> tuple[DomainBound, BranchProof]:
    """c1 over D' from the cover of its actuated part (Definition 5.1).

    The cells of :data:`C1_CELL_DEG` cover the whole actuated part of D'; the exclusion of
    other branches runs on all of them (a cell whose branch leaves D'_p must still hold no
    other zero in D'_p), the branch and bound of c1 on those that meet D'_p.

    Args:
        robot: a closed-chain robot.
        lower, upper: the box D' (n',), rad / m.
        rel_gap: relative gap of the branch and bound.
        prove: False reports the attained value only (``proven`` False; no exclusion).
        max_time_s: time budget of the branch and bound (s).

    Returns:
        (bound, proof): the :class:`DomainBound` and the :class:`BranchProof` (its cells
        serve :func:`actuated_b_matrix`).
    """
    n = robot.n
    encloser = PassiveEnclosure(robot)
    full, sample = cover_branch(robot, lower[:n], upper[:n], _cell_width(robot),
                                encloser=encloser)
    exclusion = (prove_single_branch(robot, full, lower[:n], upper[:n], lower[n:], upper[n:],
                                     encloser=encloser) if prove else None)
    cover = restrict_cover(full, lower[n:], upper[n:], encloser)
    res = prove_c1_actuated(robot, lower[:n], upper[:n], rel_gap=rel_gap,
                            cell_width=_cell_width(robot), passive_lower=lower[n:],
                            passive_upper=upper[n:], max_time_s=max_time_s,
                            initial=(cover, sample), encloser=encloser)
    proof = BranchProof(res, exclusion, cover, full,
                        grid_counts(lower[:n], upper[:n], _cell_width(robot)))
    status = (f"branch and bound over cells of the actuated coordinates {res.status} after "
              f"{res.boxes_processed} cells (gap {100 * res.gap:.2f}%)")
    if proof.single_branch:
        status += f"; {exclusion.summary()}"
    else:
        status += proof.caveat()
    proven = bool(prove and res.proven and proof.single_branch)
    method = ("attained: ||psi_q'^{-1}||_2 at sigma(q) on a grid of the actuated box and at "
              "cell centres (Newton on the branch of the reference); upper: "
              "robocert.certifier.actuated_cover.prove_c1_actuated (" + C1Bound.method
              + "), over all of the manifold in D' by "
              "robocert.certifier.branch_exclusion.prove_single_branch")
    # not proven: the bound on the branch (when finite) is kept as the value, labelled so
    value = res.upper if res.proven else res.attained
    gap = (value - res.attained) / res.attained if res.attained > 0 else 0.0
    return DomainBound(float(value), float(res.attained), res.witness, proven,
                       float(res.upper) if proven else None, status, float(gap),
                       method), proof


def _cell_width(robot: Any) -> float:
    n = robot.n
    revolute = np.array([robot.desc.chains[c].links[j].revolute
                         for c, j in robot.desc.full_index[:n]])
    return float(np.min(np.where(revolute, np.radians(C1_CELL_DEG), 0.02)))


def actuated_b_matrix(robot: Any, proof: BranchProof, lower: np.ndarray, upper: np.ndarray,
                      grow: float, rel_gap: float, n_grid: int = 11,
                      max_time_s: float | None = None, cells: BranchCover | None = None,
                      max_boxes: int = 100_000
                      ) -> tuple[np.ndarray, np.ndarray, bool, str, BBound]:
    """b_ij (eq. 5.18) over cells of the branch in D' within distance ``grow`` of them.

    The cells are ``cells`` when given (e.g. those a previous call refined), else the
    initial cover of :func:`actuated_c1` (cells of :data:`C1_CELL_DEG`); they are refined
    where B needs it.  Proven when the branch and bound is finite and the exclusion of
    other branches succeeded (then every ball of Lemma 5.2 about a point of the manifold in
    D' lies within ``grow`` of a cell).

    Returns ``(B used, B attained, proven, status, bound)``: the first four as the b_ij of
    the tensor-grid path, the attained values at sigma on an ``n_grid^n`` grid of the
    actuated box (inside the passive part of D') and at the centres of bisected cells
    (:func:`robocert.certifier.actuated_b.attained_near`); ``bound`` the
    :class:`~robocert.certifier.actuated_b.BBound` (its final cells and their b_ij).
    """
    n = robot.n
    s = sample_branch(robot, lower[:n], upper[:n], n_grid=n_grid)
    pts = s.q_full[np.all((s.q_full[:, n:] >= lower[n:]) & (s.q_full[:, n:] <= upper[n:]),
                          axis=1)]
    if not len(pts):
        pts = proof.c1.witness[None, :]
    start = proof.cover if cells is None else cells
    b = prove_b_actuated(robot, start, pts, grow=grow, rel_gap=rel_gap,
                         max_time_s=max_time_s, max_boxes=max_boxes)
    status = (f"b_ij over {b.cells} cells of the actuated cover, within {grow:.4g} of them: "
              f"{b.status} (c2 gap {100 * b.gap:.2f}%)") + proof.caveat()
    return (b.upper.copy(), b.attained.copy(), b.proven and proof.single_branch, status, b)
