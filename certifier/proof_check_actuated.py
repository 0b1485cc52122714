"""Check the proofs of a domain certificate of an actuated cover without searching.

The proofs (:data:`~robocert.certifier.proof_record_domain.BRANCH_KIND`, written by
:func:`robocert.certifier.proof_record_domain.actuated_proofs`) are checked in three
steps, each a re-evaluation on the recorded boxes by the code of the search (bitwise the
recorded numbers), with the tiling test of the serial checker
(:func:`robocert.certifier.proof_check.tiling_defect`):

1. **cells** (D'_q, the actuated part of D'): the regular partition of ``inputs.grid``
   cells per coordinate (edges ``np.linspace``), then bisections, tiled by the cells X;
   on each, the Krawczyk operator K(X, U) of its box U
   (:meth:`~robocert.certifier.krawczyk.PassiveEnclosure.interior_margin`) lies in the
   interior of U by the recorded margin: for every q in X, phi(q, .) has exactly one zero
   p_X(q) in U.
2. **exclusion** (statement (E) of :mod:`robocert.certifier.branch_exclusion`: every
   zero of phi in D' over a cell X is p_X): the sub-boxes X' x S are the nodes of one
   bisection tree per cell, rooted at the cell x D'_p: each one bisected has both halves
   of X' x S' recorded, with S' = S ∩ K(X', S) where the Krawczyk operator is finite
   (every zero in X' x S lies in S'), and every node is a root or the half of exactly
   one (a node's S is contracted before it is halved, so its leaves alone do not tile;
   the halves strictly shrink, so the nodes form trees).  The rule recorded for each
   leaf holds again: ``inside`` (S, or S ∩ K(X', S), within U),
   ``excluded`` (the enclosure of phi on X' x S excludes 0), ``krawczyk`` (K(X', S) misses
   S, or lies in its interior with P' ⊆ S), ``regular`` (phi_p regular on X' x hull(S',
   P'), S' = S ∩ K(X', S) where finite); where P' is used, it encloses p_X over X':
   P' ⊆ U and K(X', P') lies in the interior of P' (a zero in P', the only one in U).
3. **leaves** of the bound (D'_q again): they tile every cell; each one's P encloses p_X
   over it as P' above; a leaf valued -inf holds no point of the manifold in D' (P misses
   D'_p, or the Krawczyk contraction of X x (P ∩ D'_p) of
   :data:`~robocert.certifier.actuated_cover.CUT_CONTRACTIONS` steps is empty); on the
   others the bound is re-evaluated bitwise: for c1,
   :func:`~robocert.certifier.branch_inverse.inverse_norm_upper` on X x (P ∩ D'_p), at
   most the claim; for c2 and c2_domain,
   :func:`~robocert.certifier.actuated_b.cell_b_upper` within the recorded growth (r'_0 +
   e as the certificate gives it, 0 over D'), every entry at most the certificate's b_ij
   and ||B|| (Lemma 2.4) at most the claim.

By (E) and step 1 every point of the manifold in D' over a cell is (q, p_X(q)), and step
3 puts it in a leaf with its bound: c1 bounds ||psi_q'^{-1}|| there, and the b_ij bound
||d[psi_q']_ij / dq'|| within the growth of it (the balls of Lemma 5.2).  Steps 1 and 2
are shared by the three bounds and checked once (:class:`ActuatedChecker`).
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import numpy as np

from robocert.certifier.actuated_b import cell_b_upper
from robocert.certifier.actuated_cover import (
    CUT_CONTRACTIONS,
    ROW_CHUNK,
    BranchCover,
    in_row_chunks,
)
from robocert.certifier.branch_exclusion import RULES, phi_p_regular
from robocert.certifier.branch_inverse import PsiEnclosure, inverse_norm_upper
from robocert.certifier.interval import norm2_upper_nonneg
from robocert.certifier.krawczyk import PassiveEnclosure
from robocert.certifier.proof_check import _box_text, _cover_structure, _cover_values, _Failed
from robocert.certifier.proof_record import BoundProof, CoverRecord
from robocert.certifier.proof_record_domain import (
    B_CELL_FORM,
    C1_CELL_FORM,
    CELL_DROP,
    CELL_FORM,
    EXCLUSION_FORM,
)
from robocert.certifier.proven.closed_chain import b_entry_squares

__all__ = ["ActuatedChecker"]

#: Boxes per evaluation (bounds the memory of the interval arrays), as in the search.
_CHUNK = ROW_CHUNK
#: What each rule of the exclusion asks, for messages.
_RULE_TESTS = {"inside": "S (or S ∩ K(X', S)) is not inside the cell's U",
               "excluded": "the enclosure of phi on X' x S contains 0",
               "krawczyk": "K(X', S) neither misses S nor lies in its interior with P' in S",
               "regular": "phi_p is not proven regular on X' x hull(S, P')"}


def _data(rec: CoverRecord, label: str, spec: dict[str, tuple[Any, tuple[int, ...]]]) -> None:
    """The record's data arrays are exactly ``spec`` (name: (dtype, shape after the leaf
    axis))."""
    if set(rec.data) != set(spec):
        raise _Failed(f"{label}: the arrays {sorted(rec.data)} beside the leaves are not "
                      f"{sorted(spec)}")
    for key, (dtype, shape) in spec.items():
        arr = rec.data[key]
        if arr.dtype != dtype or arr.shape[1:] != shape:
            raise _Failed(f"{label}: the array {key!r} must be {np.dtype(dtype)} of shape "
                          f"(leaves, {', '.join(map(str, shape))}), got {arr.dtype} "
                          f"{arr.shape}")


def _index(arr: np.ndarray, size: int, label: str, what: str) -> np.ndarray:
    bad = np.flatnonzero((arr < 0) | (arr >= size))
    if bad.size:
        raise _Failed(f"{label}: leaf {int(bad[0])} names {what} {int(arr[bad[0]])}, not one "
                      f"of the {size}")
    return arr


#: The function the worker processes of :meth:`ActuatedChecker._rows` evaluate (set
#: before they are forked, so that they inherit it).
_TASK: list[Any] = []


def _run_task(chunk: tuple[np.ndarray, ...]) -> Any:
    return _TASK[0](*chunk)


def _first(bad: np.ndarray) -> int | None:
    rows = np.flatnonzero(bad)
    return int(rows[0]) if rows.size else None


class ActuatedChecker:
    """Checks the proofs of the bounds of an actuated cover over D' of one robot; the
    cells and the exclusion, shared by the bounds, are checked once.

    Args:
        robot: the closed-chain robot.
        domain: D' (lower, upper), rad / m.
        processes: worker processes sharing the boxes of each re-evaluation (1: this one;
            the numbers do not depend on it).
    """

    def __init__(self, robot: Any, domain: tuple[np.ndarray, np.ndarray],
                 processes: int = 1) -> None:
        self.robot = robot
        self.processes = processes
        self.n, self.nf = robot.n, robot.n_full
        self.lo, self.hi = (np.asarray(a, dtype=float) for a in domain)
        self.enc = PassiveEnclosure(robot)
        self._psi: PsiEnclosure | None = None
        self._entries: list[list[int]] | None = None
        self._branch: dict[str, tuple[str, Any]] = {}

    def _rows(self, fn: Any, *arrays: np.ndarray) -> Any:
        """``fn(*arrays)`` evaluated on :data:`_CHUNK` rows at a time
        (:func:`~robocert.certifier.actuated_cover.in_row_chunks`), in :attr:`processes`
        forked workers when more than one (each row is bounded on its own, so the numbers
        are those of one call), its outputs (an array or a tuple of them) concatenated."""
        return in_row_chunks(fn, *arrays, rows=_CHUNK,
                             mapper=self._forked if self.processes > 1 else None)

    def _forked(self, fn: Any, chunks: list[tuple[np.ndarray, ...]]) -> list[Any]:
        """``fn`` on each chunk, in :attr:`processes` forked workers, outputs in order."""
        _TASK[:] = [fn]
        try:
            with ProcessPoolExecutor(min(self.processes, len(chunks)),
                                     mp_context=get_context("fork")) as pool:
                return list(pool.map(_run_task, chunks))
        finally:
            _TASK.clear()

    @property
    def psi(self) -> PsiEnclosure:
        """The interval functions of psi_q' (built on first use)."""
        if self._psi is None:
            self._psi = PsiEnclosure(self.robot)
        return self._psi

    # ----------------------------------------------------------------- cells
    def _grid(self, proof: BoundProof
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
        """The cells of the regular partition of ``inputs.grid`` (C order), its counts and
        its edges per coordinate."""
        counts = proof.inputs.get("grid")
        if not isinstance(counts, list) or len(counts) != self.n or any(
                isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in counts):
            raise _Failed(f"cells: the input 'grid' = {counts!r} is not {self.n} positive "
                          "cell counts")
        edges = [np.linspace(self.lo[k], self.hi[k], c + 1) for k, c in enumerate(counts)]
        if not all((np.diff(e) > 0).all() for e in edges):
            raise _Failed(f"cells: the grid {counts} does not split D'_q into boxes")
        idx = np.indices(counts).reshape(self.n, -1).T
        g_lo = np.stack([edges[k][idx[:, k]] for k in range(self.n)], axis=1)
        g_hi = np.stack([edges[k][idx[:, k] + 1] for k in range(self.n)], axis=1)
        return g_lo, g_hi, np.array(counts), edges

    def _cells(self, proof: BoundProof) -> tuple[CoverRecord, str]:
        rec = proof.covers["cells"]
        m = self.nf - self.n
        _data(rec, "cells", {"u_lo": (np.float64, (m,)), "u_hi": (np.float64, (m,))})
        g_lo, g_hi, counts, edges = self._grid(proof)
        c = rec.cover
        # the grid cell of each cell (the one its lower corner is in; tiling_defect refuses
        # a cell that is not inside it)
        which = np.stack([np.clip(np.searchsorted(edges[k], c.lo[:, k], side="right") - 1,
                                  0, counts[k] - 1) for k in range(self.n)], axis=1)
        start = (g_lo, g_hi, np.ravel_multi_index(which.T, counts))
        _cover_structure(rec, CELL_FORM, list(range(self.n)), (self.lo, self.hi),
                         "the Krawczyk margin of the cells", "cells", "D'_q", start)
        again = self._rows(self.enc.interior_margin, c.lo, c.hi, rec.data["u_lo"],
                           rec.data["u_hi"])
        _cover_values(rec, again, np.inf, +1, "cells")
        i = _first(~(again > 0.0))
        if i is not None:
            raise _Failed(f"cells: cell {i} ({_box_text(c.lo[i], c.hi[i], rec.variables)}): "
                          f"K(X, U) is not inside the interior of U (margin {again[i]!r}): "
                          "the branch is not proven unique there")
        return rec, (f"{len(again)} cells ({' x '.join(map(str, counts))} grid) tile D'_q, "
                     "K(X, U) inside U")

    # ------------------------------------------------------------- enclosures
    def _encloses(self, x_lo: np.ndarray, x_hi: np.ndarray, p_lo: np.ndarray,
                  p_hi: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray) -> np.ndarray:
        """Where P is proven to enclose p_X over X: P ⊆ U and K(X, P) inside P."""
        ok = np.all((p_lo >= u_lo) & (p_hi <= u_hi), axis=1)
        if x_lo.shape[0]:
            ok &= self._rows(self.enc.interior_margin, x_lo, x_hi, p_lo, p_hi) > 0.0
        return ok

    # -------------------------------------------------------------- exclusion
    def _tree(self, rec: CoverRecord, cells: CoverRecord, s_lo: np.ndarray,
              s_hi: np.ndarray) -> None:
        """The sub-boxes are the nodes of one bisection tree per cell, rooted at the cell
        x D'_p: every sub-box bisected has its two halves of X' x S' (S' = ``s_lo``,
        ``s_hi``) recorded, and every sub-box is a root or the half of exactly one."""
        n = self.n
        c, k, split = rec.cover, rec.data["cell"], rec.data["split"]
        var = rec.variables
        index: dict[tuple[int, bytes], int] = {}
        for i, key in enumerate(np.hstack([c.lo, c.hi])):
            token = (int(k[i]), key.tobytes())
            if token in index:
                raise _Failed(f"exclusion: sub-boxes {index[token]} and {i} are the same box "
                              f"({_box_text(c.lo[i], c.hi[i], var)}) of cell {int(k[i])}")
            index[token] = i
        claims = np.zeros(len(k), dtype=int)
        x0 = cells.cover
        for cell in range(x0.lo.shape[0]):
            root = np.concatenate([x0.lo[cell], self.lo[n:], x0.hi[cell], self.hi[n:]])
            j = index.get((cell, root.tobytes()))
            if j is None:
                raise _Failed(f"exclusion: no sub-box is cell {cell} x D'_p (the root of its "
                              "tree)")
            claims[j] += 1
        inner = np.flatnonzero(split >= 0)
        lo = np.hstack([c.lo[inner, :n], s_lo[inner]])
        hi = np.hstack([c.hi[inner, :n], s_hi[inner]])
        rows, axis = np.arange(inner.size), split[inner]
        mid = 0.5 * (lo[rows, axis] + hi[rows, axis])
        i = _first(~((lo[rows, axis] < mid) & (mid < hi[rows, axis])))
        if i is not None:
            j = int(inner[i])
            raise _Failed(f"exclusion: sub-box {j} ({_box_text(c.lo[j], c.hi[j], var)}) cannot "
                          f"be halved along q{int(split[j]) + 1}")
        low_hi, up_lo = hi.copy(), lo.copy()
        low_hi[rows, axis] = mid
        up_lo[rows, axis] = mid
        for i, j in enumerate(inner):
            for half in (np.concatenate([lo[i], low_hi[i]]), np.concatenate([up_lo[i], hi[i]])):
                child = index.get((int(k[j]), half.tobytes()))
                if child is None:
                    where = _box_text(half[:self.nf], half[self.nf:], var)
                    raise _Failed(f"exclusion: the half {where} of sub-box {int(j)} is not "
                                  "recorded (a hole in the exclusion)")
                claims[child] += 1
        i = _first(claims != 1)
        if i is not None:
            what = "is neither a root nor a half of a sub-box" if claims[i] == 0 else \
                f"is reached {int(claims[i])} times"
            raise _Failed(f"exclusion: sub-box {i} ({_box_text(c.lo[i], c.hi[i], var)}) {what}")

    def _exclusion(self, proof: BoundProof, cells: CoverRecord) -> str:
        rec = proof.covers["exclusion"]
        n, m, nf = self.n, self.nf - self.n, self.nf
        _data(rec, "exclusion", {"cell": (np.int64, ()), "p_lo": (np.float64, (m,)),
                                 "p_hi": (np.float64, (m,)), "rule": (np.int64, ()),
                                 "split": (np.int64, ())})
        c = rec.cover
        if (rec.form, rec.exclusion, tuple(rec.variables)) != (EXCLUSION_FORM, EXCLUSION_FORM,
                                                                tuple(range(nf))):
            raise _Failed(f"exclusion: a record of {rec.form!r} (cleared by "
                          f"{rec.exclusion!r}) over joints {list(rec.variables)}, not of "
                          f"{EXCLUSION_FORM!r} over all of q'")
        if not (np.array_equal(c.root_lo, self.lo) and np.array_equal(c.root_hi, self.hi)):
            raise _Failed("exclusion: the root box is not D'")
        k = _index(rec.data["cell"], cells.cover.lo.shape[0], "exclusion", "the cell")
        rule, split = rec.data["rule"], rec.data["split"]
        i = _first((rule < -1) | (rule >= len(RULES)) | (split < -1) | (split >= nf)
                   | ((rule >= 0) == (split >= 0)) | (c.bound != -np.inf))
        if i is not None:
            raise _Failed(f"exclusion: sub-box {i} has rule {int(rule[i])}, split "
                          f"{int(split[i])} and value {float(c.bound[i])!r}: not one cleared "
                          f"(a rule of {list(RULES)}) or one bisected, valued -inf")
        xl, xh, sl, sh = c.lo[:, :n], c.hi[:, :n], c.lo[:, n:], c.hi[:, n:]
        pl, ph = rec.data["p_lo"], rec.data["p_hi"]
        ul, uh = cells.data["u_lo"][k], cells.data["u_hi"][k]
        # Krawczyk on X' x S, and S' = S ∩ K where finite and not empty (as the search)
        kl, kh = self._rows(self.enc.operator, xl, xh, sl, sh)
        fin = np.isfinite(kl).all(axis=1) & np.isfinite(kh).all(axis=1)
        with np.errstate(invalid="ignore"):
            nl, nh = np.maximum(sl, kl), np.minimum(sh, kh)
            empty = fin & np.any(nl > nh, axis=1)
            unique = fin & np.all((kl > sl) & (kh < sh), axis=1)
        live = (fin & ~empty)[:, None]
        cl, ch = np.where(live, nl, sl), np.where(live, nh, sh)
        self._tree(rec, cells, cl, ch)
        name = np.array(RULES + ("bisected",))[rule]
        holds = split >= 0
        r = np.flatnonzero(name == "inside")
        holds[r] = (np.all((sl[r] >= ul[r]) & (sh[r] <= uh[r]), axis=1)
                    | (live[r, 0] & np.all((cl[r] >= ul[r]) & (ch[r] <= uh[r]), axis=1)))
        r = np.flatnonzero(name == "excluded")
        if r.size:
            fl, fh, _ = self._rows(self.enc.phi.enclose_centered_smear,
                                   np.hstack([xl[r], sl[r]]), np.hstack([xh[r], sh[r]]))
            holds[r] = np.any((fl > 0.0) | (fh < 0.0), axis=1)
        r = np.flatnonzero(name == "krawczyk")
        holds[r] = empty[r] | (unique[r] & np.all((sl[r] <= pl[r]) & (sh[r] >= ph[r]), axis=1))
        r = np.flatnonzero(name == "regular")
        if r.size:
            holds[r] = self._rows(lambda *a: phi_p_regular(self.enc, *a), xl[r], xh[r],
                                  np.minimum(cl[r], pl[r]), np.maximum(ch[r], ph[r]))
        i = _first(~holds)
        if i is not None:
            where = _box_text(c.lo[i], c.hi[i], rec.variables)
            raise _Failed(f"exclusion: sub-box {i} ({where}) of cell {int(k[i])} is recorded "
                          f"as cleared by {str(name[i])!r}, but {_RULE_TESTS[str(name[i])]}")
        # the rules that use P' (krawczyk with a unique zero, regular): P' encloses p_X
        r = np.flatnonzero(((name == "krawczyk") & ~empty) | (name == "regular"))
        enclosed = self._encloses(xl[r], xh[r], pl[r], ph[r], ul[r], uh[r])
        i = _first(~enclosed)
        if i is not None:
            j = int(r[i])
            raise _Failed(f"exclusion: sub-box {j} ({_box_text(c.lo[j], c.hi[j], rec.variables)}"
                          "): its P' is not proven to enclose the branch (P' not inside U, "
                          "or K(X', P') not inside P')")
        counts = ", ".join(f"{rl} {int((name == rl).sum())}" for rl in RULES)
        return f"{len(rule)} exclusion sub-boxes in trees over the cells x D'_p ({counts})"

    def _branch_records(self, proof: BoundProof) -> tuple[CoverRecord, str]:
        """Steps 1 and 2 for the records of ``proof``, once per distinct record."""
        h = hashlib.sha256(repr(proof.inputs.get("grid")).encode())
        for key in ("cells", "exclusion"):
            rec = proof.covers[key]
            c = rec.cover
            h.update(repr((key, rec.form, rec.variables, rec.exclusion,
                           sorted(rec.data))).encode())
            for arr in (c.root_lo, c.root_hi, c.lo, c.hi, c.bound,
                        *(rec.data[d] for d in sorted(rec.data))):
                h.update(repr((arr.dtype.str, arr.shape)).encode())
                h.update(np.ascontiguousarray(arr).tobytes())
        digest = h.hexdigest()
        if digest not in self._branch:
            try:
                cells, text = self._cells(proof)
                self._branch[digest] = ("ok", (cells, f"{text}; {self._exclusion(proof, cells)}"))
            except _Failed as exc:
                self._branch[digest] = ("failed", str(exc))
        status, value = self._branch[digest]
        if status == "failed":
            raise _Failed(value)
        return value

    # ----------------------------------------------------------------- leaves
    def _leaves(self, proof: BoundProof, cells: CoverRecord, extra: dict[str, Any]
                ) -> tuple[CoverRecord, BranchCover, np.ndarray, str]:
        """Step 3 but the bound: the leaves tile the cells, their P enclose p_X, the
        leaves valued -inf hold no point of the manifold in D'; returns the record, the
        other leaves as a cover cut to D'_p, their rows, and a summary."""
        rec = proof.covers["leaves"]
        n, m = self.n, self.nf - self.n
        _data(rec, "leaves", {"cell": (np.int64, ()), "p_lo": (np.float64, (m,)),
                              "p_hi": (np.float64, (m,)), **extra})
        if rec.exclusion != CELL_DROP:
            raise _Failed(f"leaves: cells are dropped by {rec.exclusion!r}, not by "
                          f"{CELL_DROP!r}")
        x0 = cells.cover
        k = _index(rec.data["cell"], x0.lo.shape[0], "leaves", "the cell")
        form = B_CELL_FORM if extra else C1_CELL_FORM
        _cover_structure(rec, form, list(range(n)), (self.lo, self.hi), "the bound's cells",
                         "leaves", "D'_q", (x0.lo, x0.hi, k))
        c = rec.cover
        pl, ph = rec.data["p_lo"], rec.data["p_hi"]
        ul, uh = cells.data["u_lo"][k], cells.data["u_hi"][k]
        i = _first(~self._encloses(c.lo, c.hi, pl, ph, ul, uh))
        if i is not None:
            raise _Failed(f"leaves: leaf {i} ({_box_text(c.lo[i], c.hi[i], rec.variables)}): "
                          "its P is not proven to enclose the branch (P not inside U, or "
                          "K(X, P) not inside P)")
        dropped = c.bound == -np.inf
        dl, dh = np.maximum(pl, self.lo[n:]), np.minimum(ph, self.hi[n:])
        r = np.flatnonzero(dropped & np.all(dl <= dh, axis=1))
        if r.size:
            *_, empty, _ = self._rows(
                lambda *a: self.enc.contract(*a, max_iter=CUT_CONTRACTIONS),
                c.lo[r], c.hi[r], dl[r], dh[r])
            i = _first(~empty)
            if i is not None:
                j = int(r[i])
                raise _Failed(f"leaves: leaf {j} ({_box_text(c.lo[j], c.hi[j], rec.variables)})"
                              " is recorded as holding no point of the manifold in D', but its"
                              " P meets D'_p and the Krawczyk contraction there is not empty")
        kept = np.flatnonzero(~dropped)
        cover = BranchCover(c.lo[kept], c.hi[kept], pl[kept], ph[kept], ul[kept], uh[kept],
                            k[kept], box_lower=self.lo[n:], box_upper=self.hi[n:])
        return rec, cover, kept, (f"{len(dropped)} leaves tile the cells, their P proven "
                                  f"({int(dropped.sum())} miss D'_p)")

    def _covers(self, proof: BoundProof) -> None:
        if set(proof.covers) != {"cells", "exclusion", "leaves"}:
            raise _Failed(f"the proof holds the covers {sorted(proof.covers)}, not 'cells', "
                          "'exclusion' and 'leaves'")

    def check_c1(self, proof: BoundProof, claim: float) -> str:
        """The proof of c1 (steps 1-3); returns what was confirmed.

        Raises:
            _Failed: naming the record and the box (without the bound's name).
        """
        self._covers(proof)
        cells, branch = self._branch_records(proof)
        rec, cover, kept, text = self._leaves(proof, cells, {})
        again = np.full(rec.cover.bound.shape, -np.inf)
        psi = self.psi     # built before any worker is forked
        again[kept] = self._rows(lambda *rows: inverse_norm_upper(psi, self.enc, BranchCover(
            *rows, box_lower=cover.box_lower, box_upper=cover.box_upper)),
            cover.x_lower, cover.x_upper, cover.p_lower, cover.p_upper, cover.unique_lower,
            cover.unique_upper, cover.cell)
        extreme = _cover_values(rec, again, claim, +1, "leaves")
        return f"{branch}; {text}; {C1_CELL_FORM}: max {extreme!r} <= claimed {claim!r}"

    def check_b(self, proof: BoundProof, b: np.ndarray, claim: float, grow: float) -> str:
        """The proof of c2 (``grow`` = r'_0 + e) or of c2 over D' (``grow`` = 0) with the
        certificate's B ``b`` (steps 1-3); returns what was confirmed.

        Raises:
            _Failed: as :meth:`check_c1`.
        """
        nf = self.nf
        self._covers(proof)
        if b.shape != (nf, nf) or not np.isfinite(b).all() or not (b >= 0.0).all():
            raise _Failed(f"the certificate's B must be a non-negative finite {nf} x {nf} "
                          "matrix")
        if self._entries is None:
            self._entries = [[i, j] for i, j, _, _ in b_entry_squares(self.robot)]
        entries = self._entries
        if proof.inputs.get("entries") != entries:
            raise _Failed(f"the input 'entries' is not the list of the non-constant entries "
                          f"of psi_q' ({entries})")
        if proof.inputs.get("grow") != grow:
            raise _Failed(f"the input 'grow' = {proof.inputs.get('grow')!r} is not the growth "
                          f"{grow!r} the certificate gives")
        cells, branch = self._branch_records(proof)
        rec, cover, kept, text = self._leaves(proof, cells,
                                              {"b": (np.float64, (len(entries),))})
        psi = self.psi     # built before any worker is forked
        full = self._rows(lambda lo, hi: cell_b_upper(psi, lo, hi, grow), cover.lower,
                          cover.upper)                                   # (kept, n', n')
        rows, cols = (list(v) for v in zip(*entries, strict=True)) if entries else ([], [])
        again = full[:, rows, cols]
        recorded = rec.data["b"][kept]
        differ = np.argwhere(again != recorded)
        if differ.size:
            i, e = (int(v) for v in differ[0])
            j = int(kept[i])
            where = _box_text(rec.cover.lo[j], rec.cover.hi[j], rec.variables)
            raise _Failed(f"leaves: leaf {j} ({where}): recorded b_{entries[e][0] + 1}_"
                          f"{entries[e][1] + 1} {float(recorded[i, e])!r}, re-evaluated "
                          f"{float(again[i, e])!r}")
        top = np.full(rec.cover.bound.shape, -np.inf)
        top[kept] = again.max(axis=1, initial=-np.inf)
        _cover_values(rec, top, np.inf, +1, "leaves")
        need = full.max(axis=0, initial=0.0)
        over = np.argwhere(~(b >= need))
        if over.size:
            i, j = (int(v) for v in over[0])
            raise _Failed(f"leaves: the cells give b_{i + 1}_{j + 1} >= {float(need[i, j])!r}, "
                          f"above the certificate's {float(b[i, j])!r}")
        norm = float(norm2_upper_nonneg(b[None])[0])
        if not norm <= claim:
            raise _Failed(f"||B|| (Lemma 2.4) of the certificate's B is {norm!r}, above the "
                          f"claimed {claim!r}")
        return (f"{branch}; {text}; {B_CELL_FORM} within {grow!r} <= B; Lemma 2.4 gives "
                f"{norm!r} <= claimed {claim!r}")
