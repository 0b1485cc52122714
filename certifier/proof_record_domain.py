"""The proofs of the proven c1 and c2 of a domain certificate: the searches of a full
cover, with their final covers kept, and the records of an actuated cover.

A domain certificate of a closed chain (:func:`robocert.certifier.domain.certify_domain`,
``cover = "full"``) proves two kinds of bound by branch and bound over boxes of q'
(:func:`robocert.certifier.globalopt.global_max`):

* c1 >= max ||psi_q'(q')^{-1}||_2 on {q' in D' : phi(q') = 0} (Definition 5.1 of the
  Gunawardana thesis): every box is bounded by :data:`C1_FORM`, the upper bound
  :func:`~robocert.certifier.interval.inv_norm2_upper` of the natural interval
  enclosure of psi_q', and discarded, with the value -inf, when the centred interval
  enclosure of some component of phi excludes 0 there (:data:`PHI_EXCLUSION`: the box
  holds no point of the manifold). The final cover tiles D' in all n' coordinates.
* b_ij >= max ||d[psi_q']_ij / dq'||_2 (eq. 5.18) over a box (D' for ``c2_domain``, D'
  grown by r'_0 + e for ``c2``): one unconstrained search of the squared norm per entry
  that is not constant, over the coordinates it depends on
  (:func:`robocert.certifier.proven.b_entry_squares`), each box bounded by the
  ``scalar_centred`` form (:mod:`robocert.certifier.proven.enclosures`); b_ij is the
  square root of the search's bound rounded upward, and c2 = ||B|| by Lemma 2.4
  (:func:`~robocert.certifier.interval.norm2_upper_nonneg`).

:func:`search_c1` and :func:`search_b` run :func:`robocert.certifier.proven.prove_c1` and
:func:`robocert.certifier.proven.prove_b` with ``record=True``: the final covers are kept
(they do not change the searches). :func:`domain_proofs` turns them into
:class:`~robocert.certifier.proof_record.BoundProof` records, which
:func:`~robocert.certifier.proof_record.write_proofs` writes beside the certificate and
:mod:`robocert.certifier.proof_check_domain` checks without searching.

An actuated cover (``cover = "actuated"``, :mod:`robocert.certifier.actuated_domain`)
keeps its proofs as :data:`BRANCH_KIND` records (:func:`actuated_proofs`), each holding
three covers:

* ``cells``: the cells X of the actuated part D'_q of D' (the regular partition of
  ``inputs.grid`` cells per coordinate, :func:`~robocert.certifier.actuated_cover.grid_counts`,
  with the cells where Krawczyk's test failed bisected), each with the box U (data
  ``u_lo``, ``u_hi``) on which K(X, U) lies in the interior of U, valued by that
  margin (:meth:`~robocert.certifier.krawczyk.PassiveEnclosure.interior_margin`): for
  every q in X, phi(q, .) has exactly one zero p_X(q) in U;
* ``exclusion``: every sub-box X' x S of the proof that D' holds no other branch
  (:func:`~robocert.certifier.branch_exclusion.prove_single_branch`), the nodes of one
  bisection tree per cell rooted at X x D'_p (a node's S is contracted by the Krawczyk
  operator before it is halved, so the leaves alone do not tile), valued -inf, with the
  cell, the enclosure P' of p_X over X', the index of the rule in
  :data:`~robocert.certifier.branch_exclusion.RULES` that cleared it (-1 when bisected)
  and the coordinate halved (-1 when cleared) (data ``cell``, ``p_lo``, ``p_hi``,
  ``rule``, ``split``, :class:`~robocert.certifier.branch_exclusion.ExclusionNodes`);
* ``leaves``: the final cells of the bound's branch and bound (tiling D'_q with the
  cells dropped because their branch misses D'_p, valued -inf, test
  :data:`CELL_DROP`), each with its cell and its enclosure P of p_X (data ``cell``,
  ``p_lo``, ``p_hi``), valued by :func:`~robocert.certifier.branch_inverse.inverse_norm_upper`
  for c1; for c2 and c2_domain the b_ij of :func:`~robocert.certifier.actuated_b.cell_b_upper`
  within ``inputs.grow`` of the cell, per entry of ``inputs.entries`` (data ``b``), valued
  by their largest.

The ``cells`` and ``exclusion`` records are the same objects in the three proofs, so
their arrays are written once.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.certifier.globalopt import Cover
from robocert.certifier.krawczyk import PassiveEnclosure
from robocert.certifier.proof_record import BoundProof, CoverRecord
from robocert.certifier.proven.closed_chain import C1_FORM, b_entry_squares, prove_b, prove_c1
from robocert.certifier.proven.results import BMatrix, ProvenResult

__all__ = ["C1_FORM", "DOMAIN_FORMS", "PHI_EXCLUSION", "B_FORM", "CANDIDATE", "DOMAIN_BOUNDS",
           "ACTUATED_CANDIDATE", "BRANCH_KIND", "CELL_FORM", "EXCLUSION_FORM", "C1_CELL_FORM",
           "B_CELL_FORM", "CELL_DROP", "entry_key", "search_c1", "search_b", "domain_proofs",
           "actuated_proofs"]

#: The test that discards a box of the c1 search: the centred interval enclosure of some
#: component of phi(q') excludes 0 on it (robocert.certifier.globalopt._excluded).
PHI_EXCLUSION = "phi_centred_excludes_0"
#: The enclosure form of each box of the b_ij searches.
B_FORM = "scalar_centred"
#: The candidate (search) every proven bound of a domain certificate comes from.
CANDIDATE = "branch_and_bound"
#: The proven bounds of a domain certificate, in the order they are checked.
DOMAIN_BOUNDS = ("c1", "c2", "c2_domain")
#: The candidate every proven bound of an actuated cover comes from.
ACTUATED_CANDIDATE = "actuated_cover"
#: The kind of proof of the bounds of an actuated cover (see the module docstring).
BRANCH_KIND = "branch_cells"
#: The value of each cell of an actuated cover: the margin of K(X, U) inside U.
CELL_FORM = "krawczyk_interior_margin"
#: The sub-boxes of the exclusion of other branches, cleared by the rules of
#: robocert.certifier.branch_exclusion.
EXCLUSION_FORM = "branch_exclusion_rules"
#: The bound of each cell of the c1 search of an actuated cover.
C1_CELL_FORM = "inverse_norm_upper_branch"
#: The bounds of each cell of the b_ij of an actuated cover.
B_CELL_FORM = "cell_b_upper"
#: The test that drops a cell of an actuated cover (robocert.certifier.actuated_cover.
#: restrict_cover): its P misses D'_p, or the Krawczyk contraction of X x (P ∩ D'_p) is
#: empty.
CELL_DROP = "branch_misses_passive_box"


#: The forms of domain certificates by name (beside those of the serial searches).
DOMAIN_FORMS = {C1_FORM.name: C1_FORM}


def entry_key(i: int, j: int) -> str:
    """The cover key of the entry b_ij (0-based in, 1-based out): b_1_2."""
    return f"b_{i + 1}_{j + 1}"


def search_c1(robot: Any, box: tuple[Any, Any], rel_gap: float, seed: int,
              feas_tol: float) -> tuple[ProvenResult, CoverRecord]:
    """:func:`robocert.certifier.proven.prove_c1` over D' = ``box`` (its default budget)
    with its final cover: (the result, the cover over all n' coordinates, its excluded
    leaves valued -inf)."""
    res = prove_c1(robot, box, rel_gap=rel_gap, seed=seed, feas_tol=feas_tol, record=True)
    assert res.cover is not None   # record=True
    return res, CoverRecord(C1_FORM.name, tuple(range(robot.n_full)), res.cover,
                            PHI_EXCLUSION)


def search_b(robot: Any, box: tuple[Any, Any], rel_gap: float,
             seed: int) -> tuple[BMatrix, dict[str, CoverRecord]]:
    """:func:`robocert.certifier.proven.prove_b` over ``box`` (the whole box, its default
    budget) with the final covers of its searches by :func:`entry_key`: (the b_ij and c2,
    the covers)."""
    bm = prove_b(robot, box, rel_gap=rel_gap, seed=seed, record=True)
    assert bm.covers is not None   # record=True
    return bm, {entry_key(i, j): CoverRecord(B_FORM, var, cover)
                for (i, j), (var, cover) in bm.covers.items()}


def domain_proofs(c1: tuple[float, CoverRecord] | None,
                  c2: tuple[float, dict[str, CoverRecord]] | None,
                  c2_domain: tuple[float, dict[str, CoverRecord]] | None,
                  domain: tuple[np.ndarray, np.ndarray],
                  c2_box: tuple[np.ndarray, np.ndarray]) -> dict[str, BoundProof]:
    """The proofs of a domain certificate's proven bounds, by their names in it.

    Args:
        c1: (the proven value, the cover of the c1 search over D'), None when not proven.
        c2: (the proven value, the b_ij covers over ``c2_box``), None when not proven.
        c2_domain: the same over D'.
        domain: D' (lower, upper), rad / m.
        c2_box: the box of the b_ij of c2.
    """
    out = {}
    if c1 is not None:
        out["c1"] = BoundProof("c1", CANDIDATE, "cover", +1, c1[0], domain,
                               covers={"search": c1[1]})
    for name, item, box in (("c2", c2, c2_box), ("c2_domain", c2_domain, domain)):
        if item is not None:
            out[name] = BoundProof(name, CANDIDATE, "entry_covers", +1, item[0], box,
                                   covers=dict(item[1]))
    return out


# ------------------------------------------------------------------ actuated cover
def _branch_records(robot: Any, branch: Any,
                    domain: tuple[np.ndarray, np.ndarray]) -> tuple[CoverRecord, CoverRecord]:
    """The ``cells`` and ``exclusion`` records of ``branch`` (an
    :class:`~robocert.certifier.actuated_domain.BranchProof` whose exclusion is proven)."""
    n, nf = robot.n, robot.n_full
    lo, hi = domain
    full = branch.full
    margin = PassiveEnclosure(robot).interior_margin(full.x_lower, full.x_upper,
                                                     full.unique_lower, full.unique_upper)
    cells = CoverRecord(CELL_FORM, tuple(range(n)),
                        Cover(lo[:n], hi[:n], full.x_lower, full.x_upper, margin),
                        data={"u_lo": full.unique_lower, "u_hi": full.unique_upper})
    ex = branch.exclusion.nodes
    boxes = Cover(lo, hi, np.hstack([ex.x_lower, ex.s_lower]),
                  np.hstack([ex.x_upper, ex.s_upper]), np.full(len(ex.cell), -np.inf))
    exclusion = CoverRecord(EXCLUSION_FORM, tuple(range(nf)), boxes, EXCLUSION_FORM,
                            data={"cell": ex.cell, "p_lo": ex.p_lower, "p_hi": ex.p_upper,
                                  "rule": ex.rule, "split": ex.split})
    return cells, exclusion


def _leaves_record(form: str, cover: Any, values: np.ndarray,
                   domain: tuple[np.ndarray, np.ndarray], n: int) -> CoverRecord:
    """The cells of ``cover`` (a BranchCover) valued by ``values`` ((K,), or (K, E) as the
    data ``b``), then its dropped cells, valued -inf."""
    parts = [cover] + ([cover.dropped] if cover.dropped is not None else [])
    dropped = len(parts[1]) if len(parts) > 1 else 0

    def stack(name: str) -> np.ndarray:
        return np.concatenate([getattr(c, name) for c in parts])

    data = {"cell": stack("cell").astype(np.int64), "p_lo": stack("p_lower"),
            "p_hi": stack("p_upper")}
    if values.ndim == 2:
        data["b"] = np.concatenate([values, np.full((dropped, values.shape[1]), -np.inf)])
        values = values.max(axis=1, initial=-np.inf)
    bound = np.concatenate([values, np.full(dropped, -np.inf)])
    root = (domain[0][:n], domain[1][:n])
    return CoverRecord(form, tuple(range(n)),
                       Cover(*root, stack("x_lower"), stack("x_upper"), bound), CELL_DROP,
                       data)


def actuated_proofs(robot: Any, branch: Any, c1: float | None,
                    c2: tuple[float, Any] | None, c2_domain: tuple[float, Any] | None,
                    domain: tuple[np.ndarray, np.ndarray]) -> dict[str, BoundProof]:
    """The proofs of the proven bounds of a domain certificate of an actuated cover.

    Args:
        robot: the closed-chain robot.
        branch: the :class:`~robocert.certifier.actuated_domain.BranchProof` of
            :func:`~robocert.certifier.actuated_domain.actuated_c1` (its exclusion proven
            when any bound is).
        c1: the proven c1 (its cells are ``branch.c1``), None when not proven.
        c2: (the proven c2, the :class:`~robocert.certifier.actuated_b.BBound` of its
            b_ij, within r'_0 + e of the cells), None when not proven.
        c2_domain: (the proven c2 over D', the BBound of its b_ij), None when not proven.
        domain: D' (lower, upper), rad / m.
    """
    if c1 is None and c2 is None and c2_domain is None:
        return {}
    n = robot.n
    cells, exclusion = _branch_records(robot, branch, domain)
    grid = [int(v) for v in branch.grid]
    shared = {"cells": cells, "exclusion": exclusion}
    out = {}
    if c1 is not None:
        leaves = _leaves_record(C1_CELL_FORM, branch.c1.cover, branch.c1.bounds, domain, n)
        out["c1"] = BoundProof("c1", ACTUATED_CANDIDATE, BRANCH_KIND, +1, c1, domain,
                               inputs={"grid": grid}, covers={**shared, "leaves": leaves})
    entries = [(i, j) for i, j, _, _ in b_entry_squares(robot)]
    rows, cols = (list(v) for v in zip(*entries, strict=True)) if entries else ([], [])
    for name, item in (("c2", c2), ("c2_domain", c2_domain)):
        if item is None:
            continue
        value, bound = item
        leaves = _leaves_record(B_CELL_FORM, bound.cover, bound.bounds[:, rows, cols],
                                domain, n)
        out[name] = BoundProof(name, ACTUATED_CANDIDATE, BRANCH_KIND, +1, value, domain,
                               inputs={"grid": grid, "grow": float(bound.grow),
                                       "entries": [[i, j] for i, j in entries]},
                               covers={**shared, "leaves": leaves})
    return out
