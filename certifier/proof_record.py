"""The proof of every proven bound of a serial certificate, kept beside it.

A proof is the argument that gave the bound's value (``details.value_from`` of the
certificate), in a form a checker can verify without searching
(:mod:`robocert.certifier.proof_check`):

* ``cover`` (branch and bound): the final cover of the search, the leaves of its bisection
  tree over the joints the quantity depends on (:class:`robocert.certifier.globalopt.Cover`),
  with the name of the enclosure form that bounded each box
  (:mod:`robocert.certifier.proven.enclosures`) and the value it gave there;
* ``christoffel_covers`` (gamma by branch and bound): one cover per Christoffel symbol
  c_ijk (i <= j) that is not a structural zero, the proven maxima c_bar they give, and
  gamma = ||P_bar|| of Theorem 2.1 computed from c_bar;
* ``block_cover`` (gamma from a block of joints,
  :mod:`robocert.certifier.proven.blocks`): the cover of the block's largest torque A, the
  block and the expansion's seed (``inputs``), from which the checker recomputes the
  coupling bounds B and R and lambda_max([[A, B/2], [B/2, R]]);
* ``rotor_floor``: sigma1 from the smallest rotor inertia (exact rational test of the
  link inertias, :func:`robocert.certifier.proven.rotor_floor`);
* ``structural_zero``: dg/dq is a structural zero, so beta (or c4) is 0;
* ``recompute``: a closed form (Lemma 3.5, Theorem 3.3) or a bound of the exact
  trigonometric expansion (entry-wise Lemma 2.4, Weyl-type, Lipschitz grid, Theorem 2.1
  on the expansion, Frobenius): the method and its inputs, from which the checker
  computes the value again;
* ``entry_covers`` (c2 of a domain certificate, eqs. 5.17-5.18): one cover per entry
  b_ij of psi_q' that is not constant, and ||B|| of Lemma 2.4 computed from the B the
  certificate states (:mod:`robocert.certifier.proof_record_domain`);
* ``branch_cells`` (c1, c2 of a domain certificate of an actuated cover): the Krawczyk
  cells of the actuated coordinates, the sub-boxes of the proof that D' holds no other
  branch, and the cells bounded, with their passive enclosures as per-leaf ``data``
  arrays (:mod:`robocert.certifier.proof_record_domain`).

A cover of a constrained search (c1 of a domain certificate: max ||psi_q'^{-1}|| on
phi(q') = 0) also names its ``exclusion`` test: the leaves whose value is -inf were
discarded because that test shows they hold no point of the manifold.

Files (written by :func:`write_proofs` into the stage folder, committed with the
certificate by the folder's manifest, :mod:`robocert.io`):

* ``proofs.npz``: the arrays (leaf ends ``<bound>.<cover>.lo`` / ``.hi`` of shape
  (n_leaves, n_variables), rad or m, and the enclosure values ``.bound`` in the bound's
  unit; ``gamma.c_bar`` (n, n, n); an array shared by several covers once, under its
  first name), written deterministically (fixed zip time stamps);
* ``proofs.json``: the metadata of each bound (claimed value, method, enclosure form,
  variables, the box W, the recomputation inputs, the array names), with a ``digest``
  block (:mod:`robocert.provenance`) naming the SHA-256 of ``proofs.npz`` and of
  ``certificate.json``, so an edited proof, its arrays replaced, or a proof of another
  certificate is refused before any mathematics.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from robocert.certifier.globalopt import Cover
from robocert.errors import StageFileError
from robocert.io import read_stage_json, write_stage_json
from robocert.provenance import StageDoc

__all__ = ["PROOFS_JSON", "PROOFS_NPZ", "PROOF_FORMAT", "KINDS", "CoverRecord", "BoundProof",
           "write_proofs", "read_proofs", "read_unrecorded", "symbol_key"]

#: The metadata file of the proofs.
PROOFS_JSON = "proofs.json"
#: The arrays of the proofs.
PROOFS_NPZ = "proofs.npz"
#: Format tag of ``proofs.json``.
PROOF_FORMAT = "robocert-proofs/1"
#: The kinds of proof (see the module docstring).
KINDS = ("cover", "christoffel_covers", "rotor_floor", "structural_zero", "recompute",
         "entry_covers", "branch_cells", "block_cover")
_SENSES = {"upper": 1, "lower": -1}
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def symbol_key(i: int, j: int, k: int) -> str:
    """The cover key of the Christoffel symbol c_ijk (0-based in, 1-based out): c_1_2_3."""
    return f"c_{i + 1}_{j + 1}_{k + 1}"


@dataclass
class CoverRecord:
    """One branch-and-bound cover of a proof.

    Attributes:
        form: the enclosure form that bounded each box (a key of
            :data:`robocert.certifier.proven.enclosures.FORMS`).
        variables: the joints (0-based) the search box spans; the quantity does not
            depend on the others.
        cover: the leaves, their bounds and the root box (over ``variables``).
        exclusion: for a search on a manifold, the name of the test that discarded the
            leaves whose bound is -inf (they hold no feasible point); None otherwise.
        data: further arrays by name, one row per leaf (float64 or int64), e.g. the
            passive enclosure of each cell of an actuated cover.
    """

    form: str
    variables: tuple[int, ...]
    cover: Cover
    exclusion: str | None = None
    data: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class BoundProof:
    """The proof of one bound.

    Attributes:
        quantity: the bound computed, ``"sigma1"``, ``"sigma2"``, ``"gamma"``, ``"beta"``
            or ``"c4"`` (the local c1, c2, c3 are sigma1, sigma2, gamma over the limits);
            for a domain certificate ``"c1"``, ``"c2"`` or ``"c2_domain"``.
        candidate: the proven candidate the value comes from (a key of
            :data:`robocert.certifier.bounds.CANDIDATE_METHODS`; for a domain
            certificate, the search, ``"branch_and_bound"``).
        kind: one of :data:`KINDS`.
        sense: +1 for an upper bound, -1 for a lower bound (sigma1).
        value: what the argument proves (the candidate's value; the claimed value may be
            looser, never tighter).
        box: the box W, (lower, upper) in full joint coordinates (rad / m); for a domain
            certificate, D' or the box of c2 in q'.
        inputs: what a recomputation needs besides the robot and W (``seed``,
            ``grid_points``; for ``block_cover`` also ``block``, its joints 0-based).
        covers: the covers by key (``"search"``, or :func:`symbol_key` per symbol).
        c_bar: for ``christoffel_covers``, the proven Christoffel maxima (n, n, n).
    """

    quantity: str
    candidate: str
    kind: str
    sense: int
    value: float
    box: tuple[np.ndarray, np.ndarray]
    inputs: dict[str, Any] = field(default_factory=dict)
    covers: dict[str, CoverRecord] = field(default_factory=dict)
    c_bar: np.ndarray | None = None


# ----------------------------------------------------------------------------- writing
def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """An .npz (read by ``numpy.load``) whose bytes depend only on the arrays."""
    with zipfile.ZipFile(path, "w", allowZip64=True) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(arrays[name]),
                                          allow_pickle=False)


def _put(arrays: dict[str, np.ndarray], name: str, arr: np.ndarray) -> str:
    """Store ``arr`` under ``name``; an array already stored (the same object, shared by
    several covers) is written once, under its first name, which is returned."""
    for key, have in arrays.items():
        if have is arr:
            return key
    arrays[name] = arr
    return name


def _box_json(lo: np.ndarray, hi: np.ndarray) -> dict[str, list[float]]:
    return {"lower": [float(v) for v in lo], "upper": [float(v) for v in hi]}


def _proof_json(name: str, proof: BoundProof, claimed: float,
                arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "claimed": float(claimed), "quantity": proof.quantity, "candidate": proof.candidate,
        "kind": proof.kind, "sense": "upper" if proof.sense > 0 else "lower",
        "value": float(proof.value), "box": _box_json(*proof.box),
        "inputs": dict(proof.inputs)}
    covers = {}
    for key, rec in proof.covers.items():
        c = rec.cover
        parts = {"lo": np.asarray(c.lo, dtype=float), "hi": np.asarray(c.hi, dtype=float),
                 "bound": np.asarray(c.bound, dtype=float), **rec.data}
        names = {part: _put(arrays, f"{name}.{key}.{part}", arr) for part, arr in parts.items()}
        covers[key] = {"form": rec.form, "variables": [int(v) for v in rec.variables],
                       "root": _box_json(c.root_lo, c.root_hi),
                       "leaves": int(c.lo.shape[0]), "arrays": names}
        if rec.exclusion is not None:
            covers[key]["exclusion"] = rec.exclusion
    if covers:
        out["covers"] = covers
    if proof.c_bar is not None:
        arrays[f"{name}.c_bar"] = np.asarray(proof.c_bar, dtype=float)
        out["c_bar"] = f"{name}.c_bar"
    return out


def write_proofs(folder: str | Path, proofs: dict[str, BoundProof], claims: dict[str, float],
                 certificate: str = "certificate.json",
                 unrecorded: dict[str, str] | None = None) -> list[str]:
    """Write :data:`PROOFS_NPZ` and :data:`PROOFS_JSON` into ``folder``, beside
    ``certificate`` (already written there; its SHA-256 enters the digest).

    Args:
        folder: the stage folder.
        proofs: the proof of each bound, by the bound's name in the certificate.
        claims: the value the certificate states for each of them.
        certificate: the certificate's file name.
        unrecorded: proven bounds whose proof is not recorded, with the reason (written
            as the ``unrecorded`` block, read by :func:`read_unrecorded`).

    Returns:
        the names of the two files.
    """
    folder = Path(folder)
    arrays: dict[str, np.ndarray] = {}
    bounds = {name: _proof_json(name, proof, claims[name], arrays)
              for name, proof in proofs.items()}
    _write_npz(folder / PROOFS_NPZ, arrays)
    doc: dict[str, Any] = {"format": PROOF_FORMAT, "certificate": certificate, "bounds": bounds}
    if unrecorded:
        doc["unrecorded"] = dict(unrecorded)
    write_stage_json(folder / PROOFS_JSON, doc, files=(PROOFS_NPZ, certificate))
    return [PROOFS_NPZ, PROOFS_JSON]


# ----------------------------------------------------------------------------- reading
def _array(arrays: Any, doc: StageDoc, fld: str, ndim: int, npz: Path) -> np.ndarray:
    name = doc.string(fld)
    if name not in arrays.files:
        raise doc.fail(fld, f"names the array {name!r}, which {npz.name} does not hold")
    arr = arrays[name]
    if arr.dtype != np.float64 or arr.ndim != ndim:
        raise doc.fail(fld, f"the array {name!r} must be float64 with {ndim} axes, got "
                            f"{arr.dtype} with {arr.ndim}")
    return arr


def _box(doc: StageDoc, fld: str, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    lo = doc.vector(f"{fld}.lower", n)
    hi = doc.vector(f"{fld}.upper", lo.size)
    return lo, hi


def _cover(doc: StageDoc, arrays: Any, npz: Path) -> CoverRecord:
    variables = doc.lookup("variables")
    if not isinstance(variables, list) or not variables or any(
            isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in variables):
        raise doc.fail("variables", "expected a non-empty list of joint indices")
    root = _box(doc, "root", len(variables))
    lo = _array(arrays, doc, "arrays.lo", 2, npz)
    hi = _array(arrays, doc, "arrays.hi", 2, npz)
    bound = _array(arrays, doc, "arrays.bound", 1, npz)
    leaves = doc.integer("leaves", minimum=1)
    if lo.shape != (leaves, len(variables)) or hi.shape != lo.shape \
            or bound.shape != (leaves,):
        raise doc.fail("leaves", f"{leaves} leaves over {len(variables)} joints, but the "
                                 f"arrays have shapes {lo.shape}, {hi.shape}, {bound.shape}")
    exclusion = doc.string("exclusion") if doc.has("exclusion") else None
    data = {}
    for part in doc.section("arrays"):
        if part not in ("lo", "hi", "bound"):
            name = doc.string(f"arrays.{part}")
            if name not in arrays.files:
                raise doc.fail(f"arrays.{part}", f"names the array {name!r}, which "
                                                 f"{npz.name} does not hold")
            arr = arrays[name]
            if arr.dtype not in (np.float64, np.int64) or arr.ndim < 1 \
                    or arr.shape[0] != leaves:
                raise doc.fail(f"arrays.{part}", f"the array {name!r} must be float64 or "
                                                 f"int64 with one row per leaf ({leaves}), "
                                                 f"got {arr.dtype} of shape {arr.shape}")
            data[part] = arr
    return CoverRecord(doc.string("form"), tuple(variables),
                       Cover(root[0], root[1], lo, hi, bound), exclusion, data)


def _bound_proof(doc: StageDoc, arrays: Any, npz: Path) -> tuple[BoundProof, float]:
    kind = doc.string("kind")
    if kind not in KINDS:
        raise doc.fail("kind", f"unknown kind {kind!r} (known: {', '.join(KINDS)})")
    sense_word = doc.string("sense")
    if sense_word not in _SENSES:
        raise doc.fail("sense", f"expected 'upper' or 'lower', got {sense_word!r}")
    sense = _SENSES[sense_word]
    covers = {}
    if doc.has("covers"):
        sec = doc.section("covers")
        for key in sec:
            rec = _cover(sec.section(key), arrays, npz)
            covers[key] = replace(rec, cover=replace(rec.cover, sense=sense))
    c_bar = _array(arrays, doc, "c_bar", 3, npz) if doc.has("c_bar") else None
    inputs = doc.section("inputs") if doc.has("inputs") else {}
    proof = BoundProof(quantity=doc.string("quantity"), candidate=doc.string("candidate"),
                       kind=kind, sense=sense, value=doc.number("value"), box=_box(doc, "box"),
                       inputs=dict(inputs), covers=covers, c_bar=c_bar)
    return proof, doc.number("claimed")


def read_proofs(folder: str | Path) -> dict[str, tuple[BoundProof, float]]:
    """The proofs of the certificate in ``folder`` and the value each claims.

    ``proofs.json`` is read with its digest (which names the SHA-256 of ``proofs.npz``
    and of the certificate) and the folder's manifest checked.

    Returns:
        {bound name: (proof, claimed value)}.

    Raises:
        FileNotFoundError: there is no ``proofs.json`` in ``folder``.
        StageFileError: a proof file is edited, replaced, not committed or malformed
            (names the file and the field).
    """
    folder = Path(folder)
    path = folder / PROOFS_JSON
    if not path.is_file():
        raise FileNotFoundError(path)
    doc = read_stage_json(path)
    if doc.lookup("format", None) != PROOF_FORMAT:
        raise doc.fail("format", f"expected {PROOF_FORMAT!r}")
    npz = folder / PROOFS_NPZ  # its SHA-256 checked with the digest and the manifest
    out = {}
    try:
        with np.load(npz, allow_pickle=False) as arrays:
            bounds = doc.section("bounds")
            for name in bounds:
                out[name] = _bound_proof(bounds.section(name), arrays, npz)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise StageFileError(npz, "", "", f"cannot be read as arrays ({exc})") from None
    return out


def read_unrecorded(folder: str | Path) -> dict[str, str]:
    """The proven bounds whose proof is not recorded, with the reason (the ``unrecorded``
    block of ``proofs.json``; {} without one).

    Raises:
        FileNotFoundError, StageFileError: as :func:`read_proofs`.
    """
    path = Path(folder) / PROOFS_JSON
    if not path.is_file():
        raise FileNotFoundError(path)
    doc = read_stage_json(path)
    if not doc.has("unrecorded"):
        return {}
    sec = doc.section("unrecorded")
    return {name: sec.string(name) for name in sec}
