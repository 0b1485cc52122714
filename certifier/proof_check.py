"""Check the proofs of a serial certificate without searching.

:func:`check_proofs` takes a certificate (:class:`SerialCertificate`), its robot and the
proofs read from beside it (:func:`robocert.certifier.proof_record.read_proofs`) and
returns one :class:`BoundCheck` per bound: ``confirmed``, ``failed`` (with the reason,
naming the bound and, for a cover, the box), ``no proof`` (a proven bound without a
recorded proof) or ``not proven`` (nothing to check).

What is checked, per kind of proof (:mod:`robocert.certifier.proof_record`):

* every kind: the proof is for the bound's value, quantity, sense and winning candidate
  as the certificate states them, over the box W the bound is taken over (rebuilt from
  the robot: revolute joints [-pi, pi], prismatic ones within their limits);
* ``cover``: the quantity's function is derived again from the robot (the reduced D, or
  dg/dq) with the joints it depends on, which must be the recorded ones; the leaves must
  tile W over those joints exactly (:func:`tiling_defect`); the recorded enclosure form
  must be the one for the quantity, and re-evaluating it on every leaf by the search's own
  code (:meth:`robocert.certifier.proven.enclosures.EnclosureForm.evaluate`) must give
  bitwise the recorded value (a different floating-point library changes the last bits:
  certify again there), every one of them within the claimed bound (at most it for an
  upper bound, at least it for sigma1); for gamma as the spectral norm
  (``coriolis_spectral``) the cover is over the joints of C^T C and the hyperspherical
  angles of unit qdot, its root W times [0, ANGLE_HI]^(n-1)
  (:mod:`robocert.certifier.proven.spectral`), and the square root of its largest bound,
  rounded up, is within the claim; as the norm of the Christoffel pencil
  (``coriolis_pencil``, :mod:`robocert.certifier.proven.pencil`) the cover is over the
  joints of Gamma and the angles of unit y, on the same root, and its largest bound is
  within the claim; as the Coriolis torque at unit speed (``coriolis_torque``,
  :mod:`robocert.certifier.proven.torque`) the same over the joints of C(q, x) x and the
  angles of unit x, the first doubled (phi = 2 t1 on [0, PHI_HI]); over the faces of the
  cube of velocities (``coriolis_faces``, :mod:`robocert.certifier.proven.faces`) the
  same over the joints and (v, u2, ...), recorded as t1, t2, ...;
* ``block_cover`` (gamma from a block of joints, ``coriolis_blocks``,
  :mod:`robocert.certifier.proven.blocks`): the block (``inputs``) is an increasing list
  of fewer than n joints, its torque's cover is checked as the torque's over the joints and
  the p - 1 angles of a unit velocity of the block, the coupling bounds B and R are
  computed again from the expansion's Christoffel bounds (the recorded seed), and
  lambda_max([[A, B/2], [B/2, R]]) of the largest leaf bound A is within the claim;
* ``christoffel_covers``: the same for each Christoffel symbol c_ijk (i <= j) of the
  reduced model that is not a structural zero, every leaf within the recorded c_bar_ijk
  and c_bar_jik (c_jik = c_ijk, eq. 2.23), structural zeros with c_bar >= 0, and
  ||P_bar|| of Theorem 2.1 computed from c_bar within the claim;
* ``rotor_floor``: the smallest rotor inertia, with the exact test of the link inertias,
  at least the claimed sigma1;
* ``structural_zero``: dg/dq is a structural zero and the claim is >= 0;
* ``recompute``: the closed form or expansion bound computed again
  (:func:`robocert.certifier.bounds.recompute.recompute`) equals the recorded value and
  lies within the claim.

That W covers R^n for a uniform bound (2 pi periodicity, classes BD / BGJ) is the
certificate's classification, not part of the proofs checked here. The proofs of a domain
certificate of a closed chain are checked by :mod:`robocert.certifier.proof_check_domain`
with the same tiling test and re-evaluation.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from multiprocessing import get_context
from typing import Any

import casadi as ca
import numpy as np

from robocert.certifier.bounds import BoundContext, BoundOptions
from robocert.certifier.bounds.gamma import expansion_gamma
from robocert.certifier.bounds.proofs import NORM_FORMS
from robocert.certifier.bounds.recompute import recompute, workspace_of
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proof_record import BoundProof, CoverRecord, symbol_key
from robocert.certifier.proof_record_domain import DOMAIN_FORMS
from robocert.certifier.proven import reduced_christoffel, rotor_floor
from robocert.certifier.proven.blocks import BLOCK_FORM, block_couplings, block_gamma, check_block
from robocert.certifier.proven.christoffel import gamma_from_maxima, symbol_problem
from robocert.certifier.proven.coriolis import GRAM_FORM, _sqrt_up, coriolis_gram
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.faces import face_root, face_slots
from robocert.certifier.proven.inertia_gravity import EIG_FORMS, HESSIAN_FORM
from robocert.certifier.proven.pencil import christoffel_pencil
from robocert.certifier.proven.reduction import _matrix_problem
from robocert.certifier.proven.spectral import (
    coriolis_spectral,
    cover_coordinates,
    spectral_root,
)
from robocert.certifier.proven.torque import coriolis_faces, coriolis_torque, torque_root
from robocert.certifier.serial_certificate import LOCAL_NAMES, SerialCertificate

__all__ = ["BoundCheck", "check_proofs", "check_bound", "tiling_defect", "CHECK_STATUSES",
           "QUANTITY_OF"]

#: The outcomes of a bound's check.
CHECK_STATUSES = ("confirmed", "failed", "no proof", "not proven")
#: The computed quantity behind each bound name of a certificate.
QUANTITY_OF = {"sigma1": "sigma1", "sigma2": "sigma2", "gamma": "gamma", "beta": "beta",
               "c4": "c4", **{local: base for base, local in LOCAL_NAMES.items()}}
#: The enclosure form that bounds each quantity's boxes, and the function it encloses.
#: The forms a proof of each quantity may name (the search's present form first, then the
#: earlier ones, so that a certificate recorded before a form changed still checks), and the
#: function they bound.
_COVER_FORMS = {"sigma1": ((EIG_FORMS["min"], "sym_eig_lower_taylor2_trig",
                            "sym_eig_lower_taylor2"), "D"),
                "sigma2": ((EIG_FORMS["max"], "sym_eig_upper_taylor2_trig",
                            "sym_eig_upper_taylor2"), "D"),
                **dict.fromkeys(("beta", "c4"), ((HESSIAN_FORM, "sym_norm_upper_centred"),
                                                 "dg"))}
#: Boxes per call when re-evaluating an enclosure.
_CHUNK = 4096


@dataclass(frozen=True)
class BoundCheck:
    """The outcome of checking one bound.

    Attributes:
        name: the bound's name in the certificate.
        status: one of :data:`CHECK_STATUSES`.
        message: what was confirmed, or why the check failed (naming the bound and box).
        time_s: wall time of the check (s).
    """

    name: str
    status: str
    message: str
    time_s: float = 0.0


class _Failed(Exception):
    """A proof that does not hold (the message names the bound and, where one, the box)."""


def _box_text(lo: np.ndarray, hi: np.ndarray, variables: tuple[int, ...],
              joints: int | None = None) -> str:
    """The box as "q2 in [lo, hi], ..." (coordinate v is joint v + 1; with ``joints`` =
    n, a coordinate n + k is the hyperspherical angle t(k+1) of the spectral search)."""
    def name(v: int) -> str:
        return f"q{v + 1}" if joints is None or v < joints else f"t{v - joints + 1}"
    return ", ".join(f"{name(v)} in [{float(a)!r}, {float(b)!r}]"
                     for v, a, b in zip(variables, lo, hi, strict=True))


# ----------------------------------------------------------------------------- tiling
def tiling_defect(root_lo: np.ndarray, root_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  variables: tuple[int, ...],
                  start: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                  joints: int | None = None) -> str | None:
    """Why the boxes (rows of ``lo``, ``hi``) do not tile the root box exactly, or None.

    Exact (no tolerance): the root is cut at the float midpoint ``0.5 lo + 0.5 hi`` of a
    coordinate that no box straddles, as the branch and bound bisects, the boxes going to
    the half that holds them, and so on, level by level, until every box equals the cell
    it is in.  The boxes tile the root if and only if this ends with every cell holding
    exactly one box equal to it: cells partition the root at each level, so the boxes
    are then disjoint up to faces and cover it.  A cell that holds no box, or a single
    box smaller than it that crosses every midpoint (a hole), a box equal to a cell that
    holds others (an overlap), or boxes crossing every midpoint of their cell (overlapping,
    or not the leaves of a bisection: refused although they may tile) is the defect
    reported, naming the cell.

    Args:
        root_lo, root_hi: the root box (n,).
        lo, hi: the boxes (n_boxes, n).
        variables: joint indices of the coordinates, for the message.
        start: cells to start from instead of the root, ``(cells_lo, cells_hi, cell)``
            with ``cell`` the cell of each box (valid indices): the caller vouches that
            the cells partition the root; each box must lie in its cell, and the boxes of
            every cell must tile it as above.
    """
    def box(a: np.ndarray, b: np.ndarray) -> str:
        return _box_text(a, b, variables, joints)

    root_lo = np.asarray(root_lo, dtype=float)
    root_hi = np.asarray(root_hi, dtype=float)
    n_boxes = lo.shape[0]
    bad = ~(np.isfinite(lo) & np.isfinite(hi)).all(axis=1) | (lo > hi).any(axis=1) \
        | (lo < root_lo).any(axis=1) | (hi > root_hi).any(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (f"leaf {i} ({box(lo[i], hi[i])}) is empty or not inside "
                f"W ({box(root_lo, root_hi)})")
    cell_lo, cell_hi = root_lo[None, :], root_hi[None, :]
    leaf = np.arange(n_boxes)
    cell = np.zeros(n_boxes, dtype=int)
    if start is not None:
        cell_lo, cell_hi, cell = start
        out = (lo < cell_lo[cell]).any(axis=1) | (hi > cell_hi[cell]).any(axis=1)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            c = int(cell[i])
            return (f"leaf {i} ({box(lo[i], hi[i])}) is not inside its cell "
                    f"{box(cell_lo[c], cell_hi[c])}")
    while leaf.size:
        n_cells = cell_lo.shape[0]
        count = np.bincount(cell, minlength=n_cells)
        if (count == 0).any():
            c = int(np.flatnonzero(count == 0)[0])
            return (f"no leaf covers the box {box(cell_lo[c], cell_hi[c])} "
                    "(a hole in the cover)")
        equal = (lo[leaf] == cell_lo[cell]).all(axis=1) & (hi[leaf] == cell_hi[cell]).all(axis=1)
        if (equal & (count[cell] > 1)).any():
            c = int(cell[equal & (count[cell] > 1)][0])
            return (f"the box {box(cell_lo[c], cell_hi[c])} is a leaf and "
                    f"also holds {count[c] - 1} other leaves (overlapping leaves)")
        leaf, cell = leaf[~equal], cell[~equal]
        if not leaf.size:
            break
        # split every cell that still holds leaves at the midpoint of a coordinate that
        # none of its leaves straddles
        split_cells, cell = np.unique(cell, return_inverse=True)
        rows_n = split_cells.size
        c_lo, c_hi = cell_lo[split_cells], cell_hi[split_cells]
        mid = 0.5 * c_lo + 0.5 * c_hi
        inner = (c_lo < mid) & (mid < c_hi)
        straddle = (lo[leaf] < mid[cell]) & (hi[leaf] > mid[cell])
        crossed = np.stack([np.bincount(cell, weights=straddle[:, a], minlength=rows_n) > 0
                            for a in range(root_lo.size)], axis=1)
        ok = inner & ~crossed
        none = ~ok.any(axis=1)
        if none.any():
            c = int(np.flatnonzero(none)[0])
            mine = leaf[cell == c]
            if mine.size == 1:
                i = int(mine[0])
                return (f"leaf {i} ({box(lo[i], hi[i])}) covers only part "
                        f"of the box {box(c_lo[c], c_hi[c])} (a hole in the "
                        "cover)")
            return (f"the leaves in the box {box(c_lo[c], c_hi[c])} overlap "
                    "or are not a bisection of it (a leaf crosses each midpoint)")
        axis = np.argmax(ok, axis=1)
        rows = np.arange(rows_n)
        m = mid[rows, axis]
        low_lo, low_hi = c_lo.copy(), c_hi.copy()
        low_hi[rows, axis] = m
        up_lo, up_hi = c_lo.copy(), c_hi.copy()
        up_lo[rows, axis] = m
        upper_half = lo[leaf, axis[cell]] >= m[cell]
        cell = 2 * cell + upper_half
        cell_lo = np.stack([low_lo, up_lo], axis=1).reshape(-1, root_lo.size)
        cell_hi = np.stack([low_hi, up_hi], axis=1).reshape(-1, root_lo.size)
    return None


# ----------------------------------------------------------------------------- covers
def _evaluate_task(task: tuple[str, str, np.ndarray, np.ndarray]) -> np.ndarray:
    """The enclosure form on boxes (runs in a worker process when asked: the CasADi
    function travels serialised, as in the searches)."""
    text, form_name, lo, hi = task
    itv = IntervalFunction(ca.Function.deserialize(text))
    form = FORMS[form_name] if form_name in FORMS else DOMAIN_FORMS[form_name]
    bound = form.evaluator(itv)
    return np.concatenate([bound(lo[s:s + _CHUNK], hi[s:s + _CHUNK])
                           for s in range(0, lo.shape[0], _CHUNK)])


def _evaluate(jobs: list[tuple[ca.Function, str, np.ndarray, np.ndarray]],
              processes: int) -> list[np.ndarray]:
    """Re-evaluate each job's enclosure form on its boxes; with ``processes`` > 1 the
    boxes are shared among worker processes (bitwise the same numbers: each box is
    bounded on its own)."""
    total = sum(job[2].shape[0] for job in jobs)
    per = max(_CHUNK, -(-total // max(processes, 1)))
    tasks, owner = [], []
    for j, (f, form_name, lo, hi) in enumerate(jobs):
        text = f.serialize()
        for s in range(0, lo.shape[0], per):
            tasks.append((text, form_name, lo[s:s + per], hi[s:s + per]))
            owner.append(j)
    if processes > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(min(processes, len(tasks)),
                                 mp_context=get_context("fork")) as pool:
            parts = list(pool.map(_evaluate_task, tasks))
    else:
        parts = [_evaluate_task(t) for t in tasks]
    return [np.concatenate([p for p, o in zip(parts, owner, strict=True) if o == j])
            for j in range(len(jobs))]


def _cover_structure(rec: CoverRecord, form_name: str, variables: list[int],
                     box: tuple[np.ndarray, np.ndarray], what: str, label: str,
                     region: str = "W",
                     start: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
    """The cover is of the right form and joints, over the searched box ``region`` (W,
    or D' of a domain certificate), and tiles it (from the cells ``start``, as
    :func:`tiling_defect`).

    Raises:
        _Failed: naming ``label`` and the box.
    """
    if rec.form != form_name:
        raise _Failed(f"{label}: the enclosure form {rec.form!r} does not bound {what} "
                      f"(expected {form_name!r})")
    if tuple(rec.variables) != tuple(variables):
        raise _Failed(f"{label}: the cover spans joints {[v + 1 for v in rec.variables]}, "
                      f"but {what} depends on joints {[v + 1 for v in variables]}")
    c = rec.cover
    var = tuple(variables)
    root = (box[0][variables], box[1][variables])
    if not (np.array_equal(c.root_lo, root[0]) and np.array_equal(c.root_hi, root[1])):
        raise _Failed(f"{label}: the cover's root box ({_box_text(c.root_lo, c.root_hi, var)})"
                      f" is not {region} ({_box_text(root[0], root[1], var)})")
    defect = tiling_defect(root[0], root[1], c.lo, c.hi, var, start)
    if defect is not None:
        raise _Failed(f"{label}: the leaves do not tile {region}: {defect}")


def _cover_values(rec: CoverRecord, again: np.ndarray, limit: float, sense: int,
                  label: str, joints: int | None = None) -> float:
    """The re-evaluated enclosures ``again`` are the recorded ones and within ``limit``;
    returns the cover's proven bound (their extreme).

    Raises:
        _Failed: naming ``label`` and the box.
    """
    c = rec.cover
    var = tuple(rec.variables)
    differ = np.flatnonzero(again != c.bound)
    if differ.size:
        i = int(differ[0])
        raise _Failed(f"{label}: leaf {i} ({_box_text(c.lo[i], c.hi[i], var, joints)}): recorded "
                      f"enclosure value {float(c.bound[i])!r}, re-evaluated "
                      f"{float(again[i])!r}")
    beyond = np.flatnonzero(~(sense * (limit - again) >= 0))
    if beyond.size:
        i = int(beyond[np.argmax(sense * again[beyond])])
        word = "exceeds" if sense > 0 else "is below"
        raise _Failed(f"{label}: leaf {i} ({_box_text(c.lo[i], c.hi[i], var, joints)}): enclosure "
                      f"{float(again[i])!r} {word} the claimed bound {float(limit)!r}")
    return float(again.max() if sense > 0 else again.min())


def _check_search(proof: BoundProof, robot: Any, box: tuple[np.ndarray, np.ndarray],
                  claim: float, label: str, processes: int) -> str:
    accepted, fun = _COVER_FORMS[proof.quantity]
    if set(proof.covers) != {"search"}:
        raise _Failed(f"{label}: a branch-and-bound proof holds one cover, 'search'")
    f, variables = _matrix_problem(robot, fun)
    what = {"D": "the reduced D", "dg": "dg/dq"}[fun]
    rec = proof.covers["search"]
    # a form not accepted is reported by _cover_structure against the present one
    form_name = rec.form if rec.form in accepted else accepted[0]
    _cover_structure(rec, form_name, variables, box, what, label)
    again = _evaluate([(f, form_name, rec.cover.lo, rec.cover.hi)], processes)[0]
    extreme = _cover_values(rec, again, claim, proof.sense, label)
    word = "max" if proof.sense > 0 else "min"
    rel = "<=" if proof.sense > 0 else ">="
    return (f"{rec.cover.lo.shape[0]} leaves tile W over joints "
            f"{', '.join(f'q{v + 1}' for v in variables)}; {form_name} re-evaluated on each: "
            f"{word} {extreme!r} {rel} claimed {claim!r}")


def _check_christoffel(proof: BoundProof, robot: Any, box: tuple[np.ndarray, np.ndarray],
                       claim: float, label: str, processes: int) -> str:
    n = robot.n
    c_bar = proof.c_bar
    if c_bar is None or c_bar.shape != (n, n, n) or not np.isfinite(c_bar).all():
        raise _Failed(f"{label}: c_bar must be a finite array of shape ({n}, {n}, {n})")
    chris, q = reduced_christoffel(robot)
    searched, jobs = [], []
    for k in range(n):
        for i in range(n):
            for j in range(i, n):
                key = symbol_key(i, j, k)
                problem = symbol_problem(chris, q, i, j, k)
                limit = float(min(c_bar[i, j, k], c_bar[j, i, k]))
                if problem is None:
                    if not limit >= 0.0:
                        raise _Failed(f"{label}: c_bar of the structural zero {key} is "
                                      "negative")
                    continue
                if key not in proof.covers:
                    raise _Failed(f"{label}: no cover of the Christoffel symbol {key}")
                f, variables = problem
                rec = proof.covers[key]
                _cover_structure(rec, "scalar_centred", variables, box, f"|{key}|",
                                 f"{label}: {key}")
                searched.append((key, limit))
                jobs.append((f, "scalar_centred", rec.cover.lo, rec.cover.hi))
    extra = sorted(set(proof.covers) - {key for key, _ in searched})
    if extra:
        raise _Failed(f"{label}: a cover {extra[0]!r} of no non-zero Christoffel symbol")
    for (key, limit), again in zip(searched, _evaluate(jobs, processes), strict=True):
        _cover_values(proof.covers[key], again, limit, +1, f"{label}: {key}")
    gamma = gamma_from_maxima(c_bar)
    if not gamma <= claim:
        raise _Failed(f"{label}: ||P_bar|| of the recorded c_bar is {gamma!r}, above the "
                      f"claimed bound {claim!r}")
    leaves = sum(job[2].shape[0] for job in jobs)
    return (f"{len(searched)} Christoffel symbols, {leaves} leaves tiling W, every enclosure "
            f"within c_bar; Theorem 2.1 gives {gamma!r} <= claimed {claim!r}")


def _check_gram(proof: BoundProof, robot: Any, box: tuple[np.ndarray, np.ndarray],
                claim: float, label: str, processes: int) -> str:
    """gamma by the Coriolis Gram matrix G = M^T M: its cover re-evaluated, and the square
    root of its largest leaf bound, rounded up, within the claim."""
    if set(proof.covers) != {"search"}:
        raise _Failed(f"{label}: a Coriolis Gram proof holds one cover, 'search'")
    f, variables = coriolis_gram(robot)
    rec = proof.covers["search"]
    _cover_structure(rec, GRAM_FORM, variables, box, "the Coriolis Gram matrix M^T M", label)
    again = _evaluate([(f, GRAM_FORM, rec.cover.lo, rec.cover.hi)], processes)[0]
    extreme = _cover_values(rec, again, np.inf, +1, label)
    root = float(np.nextafter(np.sqrt(max(extreme, 0.0)), np.inf))
    if not root <= claim:
        raise _Failed(f"{label}: sqrt of the largest leaf bound ({root!r}) is above the "
                      f"claimed bound {claim!r}")
    return (f"{rec.cover.lo.shape[0]} leaves tile W over joints "
            f"{', '.join(f'q{v + 1}' for v in variables)}; {GRAM_FORM} of M^T M re-evaluated "
            f"on each: sqrt(max) {root!r} <= claimed {claim!r}")


def _check_spectral(proof: BoundProof, robot: Any, box: tuple[np.ndarray, np.ndarray],
                    claim: float, label: str, processes: int) -> str:
    """gamma as the spectral norm: S = C^T C (``coriolis_spectral``), the Christoffel
    pencil Gamma (``coriolis_pencil``) or the torque h = C(q, x) x (``coriolis_torque``)
    over (joints, hyperspherical angles) rebuilt from the
    robot, the cover's root the joint part of W times the angle box [0, ANGLE_HI]^(n-1)
    that holds the half sphere (for the torque, phi = 2 t1 on [0, PHI_HI]), its leaves
    tiling it and re-evaluated, and the largest leaf bound (for S its square root, rounded
    up) within the claim."""
    if set(proof.covers) != {"search"}:
        raise _Failed(f"{label}: a Coriolis spectral proof holds one cover, 'search'")
    n = robot.n
    root_of, angle_text = spectral_root, f"the angles [0, pi]^{n - 1}"
    if proof.candidate == "coriolis_pencil":
        f, variables = christoffel_pencil(robot)
        what, unit, value, word = "||Gamma(q, y)||_2", "y", float, "max"
    elif proof.candidate == "coriolis_faces":
        f, variables = coriolis_faces(robot)
        what, unit, value, word = "||C(q, x) x||_2 / ||x||^2", "x", float, "max"
        root_of = face_root
        angle_text = (f"the faces x_k = 1 of the cube (t1 = u1 + 2 k in [-1, "
                      f"{2 * face_slots(n) - 1}], the others in [-1, 1])")
    elif proof.candidate == "coriolis_torque":
        f, variables = coriolis_torque(robot)
        what, unit, value, word = "||C(q, x) x||_2", "x", float, "max"
        root_of = torque_root
        angle_text = "phi = 2 t1 in [0, 2 pi]" + (
            f" and the angles [0, pi]^{n - 2}" if n > 2 else "")
    else:
        f, _, variables = coriolis_spectral(robot)
        what, unit, value, word = "lambda_max(C^T C)", "qdot", _sqrt_up, "sqrt(max)"
    form = NORM_FORMS[proof.candidate]
    root = root_of(box[0], box[1], variables, n)
    extreme, leaves = _sphere_cover(proof.covers["search"], f, variables, form, root,
                                    cover_coordinates(variables, n), n, what, unit, label,
                                    processes)
    root_value = value(extreme)
    if not root_value <= claim:
        raise _Failed(f"{label}: {word} of the leaf bounds ({root_value!r}) is above the "
                      f"claimed bound {claim!r}")
    return (f"{leaves} leaves tile W over joints "
            f"{', '.join(f'q{v + 1}' for v in variables)} times {angle_text}; "
            f"{form} of {what} re-evaluated on each: {word} {root_value!r} <= "
            f"claimed {claim!r}")


def _sphere_cover(rec: CoverRecord, f: ca.Function, variables: list[int], form: str,
                  root: tuple[np.ndarray, np.ndarray], coords: tuple[int, ...], n: int,
                  what: str, unit: str, label: str, processes: int) -> tuple[float, int]:
    """The cover of a norm search over (joints, angles of a unit ``unit``) is of ``form``
    over ``coords`` and ``root``, tiles it, and re-evaluates bitwise: its largest leaf
    bound and its number of leaves."""
    if rec.form != form:
        raise _Failed(f"{label}: the enclosure form {rec.form!r} does not bound "
                      f"{what} (expected {form!r})")
    if tuple(rec.variables) != coords:
        raise _Failed(f"{label}: the cover spans coordinates {list(rec.variables)}, but "
                      f"{what} is a function of {list(coords)} (joints 0-based, then n + k for "
                      "the angle t_{k+1})")
    c = rec.cover
    if not (np.array_equal(c.root_lo, root[0]) and np.array_equal(c.root_hi, root[1])):
        raise _Failed(f"{label}: the cover's root box "
                      f"({_box_text(c.root_lo, c.root_hi, coords, n)}) is not W times the "
                      f"angle box ({_box_text(root[0], root[1], coords, n)})")
    defect = tiling_defect(root[0], root[1], c.lo, c.hi, coords, joints=n)
    if defect is not None:
        angles = len(coords) - len(variables)
        names = "t1" if angles == 1 else f"t1 to t{angles}"
        raise _Failed(f"{label}: the leaves do not tile W times the angle box ({names}: the "
                      f"angles of the unit {unit}): {defect}")
    again = _evaluate([(f, form, c.lo, c.hi)], processes)[0]
    return _cover_values(rec, again, np.inf, +1, label, joints=n), int(c.lo.shape[0])


def _check_blocks(proof: BoundProof, robot: Any, ctx: BoundContext,
                  box: tuple[np.ndarray, np.ndarray], claim: float, label: str,
                  processes: int) -> str:
    """gamma from a block of joints (:mod:`robocert.certifier.proven.blocks`): the block's
    torque rebuilt from the robot and its cover checked as the torque's, the coupling
    bounds B and R recomputed from the Christoffel bounds of the expansion (the recorded
    seed), and lambda_max([[A, B/2], [B/2, R]]) of the largest leaf bound A within the
    claim."""
    if set(proof.covers) != {"search"}:
        raise _Failed(f"{label}: a Coriolis block proof holds one cover, 'search'")
    n = robot.n
    raw = proof.inputs.get("block")
    try:
        if not isinstance(raw, list) or len(check_block(raw, n)) >= n:
            raise ValueError
    except ValueError:
        raise _Failed(f"{label}: the proof's block {raw!r} is not an increasing list of "
                      f"fewer than {n} joints in 0..{n - 1}") from None
    f, variables = coriolis_torque(robot, raw)
    p = len(raw)
    extreme, leaves = _sphere_cover(
        proof.covers["search"], f, variables, BLOCK_FORM,
        torque_root(box[0], box[1], variables, p), cover_coordinates(variables, n, p), n,
        f"||C(q, x) x||_2 over x at rest outside joints {[j + 1 for j in raw]}", "x",
        label, processes)
    b, r = block_couplings(expansion_gamma(ctx)[2], raw)
    value = block_gamma(max(extreme, 0.0), b, r)
    if not value <= claim:
        raise _Failed(f"{label}: lambda_max([[A, B/2], [B/2, R]]) of the largest leaf bound "
                      f"A = {extreme!r} and the recomputed B = {b!r}, R = {r!r} is {value!r}, "
                      f"above the claimed bound {claim!r}")
    return (f"{leaves} leaves tile W over joints "
            f"{', '.join(f'q{v + 1}' for v in variables)} times the angles of a unit velocity "
            f"of joints {', '.join(str(j + 1) for j in raw)}; {BLOCK_FORM} re-evaluated on "
            f"each: A = {extreme!r}; B = {b!r}, R = {r!r} from the expansion; "
            f"lambda_max {value!r} <= claimed {claim!r}")


def _check_recompute(proof: BoundProof, ctx: BoundContext, claim: float, label: str) -> str:
    value = recompute(ctx, proof.quantity, proof.candidate)
    if value is None:
        raise _Failed(f"{label}: {proof.candidate} is not a candidate of {proof.quantity}")
    if value != proof.value:
        raise _Failed(f"{label}: {proof.candidate} computed again gives {value!r}, the proof "
                      f"records {proof.value!r}")
    if not proof.sense * (claim - value) >= 0:
        raise _Failed(f"{label}: {proof.candidate} = {value!r} does not bound the claimed "
                      f"{claim!r}")
    return f"{proof.candidate} computed again: {value!r} {'<=' if proof.sense > 0 else '>='} " \
           f"claimed {claim!r}"


def _check_kind(proof: BoundProof, robot: Any, ctx: BoundContext,
                box: tuple[np.ndarray, np.ndarray], claim: float, label: str,
                processes: int) -> str:
    if proof.kind == "recompute":
        return _check_recompute(proof, ctx, claim, label)
    if proof.kind == "rotor_floor":
        floor = rotor_floor(robot) if proof.quantity == "sigma1" else None
        if floor is None or not floor >= claim:
            raise _Failed(f"{label}: the rotor floor ({floor}) does not bound the claimed "
                          f"{claim!r} from below")
        return f"smallest rotor inertia {floor!r} >= claimed {claim!r}"
    if proof.kind == "structural_zero":
        f, _ = _matrix_problem(robot, "dg")
        zero = f.nnz_out(0) == 0 or f.sx_out(0).is_zero()
        if proof.quantity not in ("beta", "c4") or not zero or not claim >= 0.0:
            raise _Failed(f"{label}: dg/dq is not a structural zero, or the claim is negative")
        return f"dg/dq is a structural zero; 0 <= claimed {claim!r}"
    if proof.kind == "cover" and proof.quantity == "gamma" and \
            proof.candidate == "coriolis_gram":
        return _check_gram(proof, robot, box, claim, label, processes)
    if proof.kind == "cover" and proof.quantity == "gamma" and \
            proof.candidate in NORM_FORMS:
        return _check_spectral(proof, robot, box, claim, label, processes)
    if proof.kind == "block_cover" and proof.quantity == "gamma" and \
            proof.candidate == "coriolis_blocks":
        return _check_blocks(proof, robot, ctx, box, claim, label, processes)
    if proof.kind == "christoffel_covers" and proof.quantity == "gamma":
        return _check_christoffel(proof, robot, box, claim, label, processes)
    if proof.kind == "cover" and proof.quantity in _COVER_FORMS:
        return _check_search(proof, robot, box, claim, label, processes)
    raise _Failed(f"{label}: a proof of kind {proof.kind!r} does not prove {proof.quantity}")


def _inputs(proof: BoundProof, name: str) -> dict[str, int]:
    """The recorded recomputation inputs (non-negative integers ``seed``, ``grid_points``)."""
    out = {}
    for key, val in proof.inputs.items():
        if key == "block" and proof.kind == "block_cover":
            continue                            # checked by _check_blocks
        if key not in ("seed", "grid_points") or isinstance(val, bool) \
                or not isinstance(val, int) or val < (0 if key == "seed" else 1):
            raise _Failed(f"{name}: the proof's input {key!r} = {val!r} is not a setting of "
                          "the recomputation")
        out[key] = val
    return out


def check_bound(robot: Any, cert: SerialCertificate, name: str, proof: BoundProof,
                claimed: float, processes: int = 1) -> BoundCheck:
    """Check the proof of the bound ``name`` of ``cert`` (see the module docstring), the
    enclosures re-evaluated in ``processes`` worker processes (1: in this one)."""
    t0 = time.perf_counter()
    bound = cert.bounds[name]
    try:
        if claimed != bound.value:
            raise _Failed(f"{name}: the proof is for the value {claimed!r}, the certificate "
                          f"states {bound.value!r}")
        quantity = QUANTITY_OF.get(name)
        sense = -1 if quantity == "sigma1" else 1
        if proof.quantity != quantity or proof.sense != sense:
            raise _Failed(f"{name}: the proof is of {proof.quantity} "
                          f"({'upper' if proof.sense > 0 else 'lower'} bound), not of "
                          f"{quantity}")
        source = bound.details.get("value_from")
        if proof.candidate != source:
            raise _Failed(f"{name}: the proof is of the candidate {proof.candidate}, the "
                          f"value comes from {source}")
        options = replace(BoundOptions(), **_inputs(proof, name))
        ctx = BoundContext(robot, cert.classes, options)
        ws = workspace_of(ctx, quantity)
        box = (np.asarray(ws.lower, dtype=float), np.asarray(ws.upper, dtype=float))
        if not (np.array_equal(proof.box[0], box[0]) and np.array_equal(proof.box[1], box[1])):
            joints = tuple(range(robot.n))
            raise _Failed(f"{name}: the proof's box ({_box_text(*proof.box, joints)}) is not "
                          f"W ({_box_text(*box, joints)})")
        if not sense * (claimed - proof.value) >= 0:
            raise _Failed(f"{name}: the proof records {proof.value!r}, which does not bound "
                          f"the claimed {claimed!r}")
        message = _check_kind(proof, robot, ctx, box, claimed, name, processes)
    except _Failed as exc:
        return BoundCheck(name, "failed", str(exc), time.perf_counter() - t0)
    return BoundCheck(name, "confirmed", message, time.perf_counter() - t0)


def check_proofs(robot: Any, cert: SerialCertificate,
                 proofs: dict[str, tuple[BoundProof, float]] | None,
                 missing: str = "no proof recorded", processes: int = 1) -> list[BoundCheck]:
    """Check every bound of ``cert`` against ``proofs`` (None: no proof file, ``missing``
    says why), in the certificate's order; ``processes`` as :func:`check_bound`."""
    out = []
    for name, bound in cert.bounds.items():
        if bound.value is None:
            why = " (no uniform bound)" if bound.scope == "none" else ""
            out.append(BoundCheck(name, "not proven", f"nothing to check: no value{why}"))
        elif not bound.proven:
            out.append(BoundCheck(name, "not proven", "nothing to check: the value is not "
                                                      "proven (NOT PROVEN in the certificate)"))
        elif proofs is None or name not in proofs:
            out.append(BoundCheck(name, "no proof", missing if proofs is None else
                                  "no proof recorded for this bound"))
        else:
            out.append(check_bound(robot, cert, name, *proofs[name], processes=processes))
    return out
