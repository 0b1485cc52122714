"""The proof of each serial bound, built from the argument its value came from.

Each bound computation (:mod:`.inertia`, :mod:`.beta`, :mod:`.c4`, :mod:`.gamma`) picks the
tightest proven candidate and keeps its proof (:class:`robocert.certifier.proof_record.BoundProof`)
in ``BoundResult.proof``: the final cover of a branch and bound, or the method and inputs
from which :mod:`.recompute` computes a closed form or expansion bound again.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.certifier.bounds.workspace import Workspace
from robocert.certifier.proof_record import BoundProof, CoverRecord, symbol_key
from robocert.certifier.proven import GammaResult
from robocert.certifier.proven.blocks import BLOCK_FORM
from robocert.certifier.proven.faces import FACE_FORM
from robocert.certifier.proven.pencil import PENCIL_FORM
from robocert.certifier.proven.spectral import SPECTRAL_FORM, cover_coordinates
from robocert.certifier.proven.torque import TORQUE_FORM

#: The enclosure form of each search of gamma as a norm over (joints, hyperspherical
#: angles), by candidate: the one its proof records and its check requires.
NORM_FORMS = {"coriolis_spectral": SPECTRAL_FORM, "coriolis_pencil": PENCIL_FORM,
              "coriolis_torque": TORQUE_FORM, "coriolis_faces": FACE_FORM}

__all__ = ["recompute_proof", "search_proof", "christoffel_proof", "gram_proof",
           "spectral_proof", "block_proof", "RECOMPUTE_INPUTS"]

#: The settings each recomputed candidate depends on (besides the robot and W): the seed
#: of the expansions' off-grid check points, and the budget of the Lipschitz grid.
RECOMPUTE_INPUTS = {
    "lemma_3_5": (), "theorem_3_3": (),
    "lemma_2_4_entrywise": ("seed",), "fourier_weyl": ("seed",),
    "lipschitz_grid": ("seed", "grid_points"), "expansion_christoffel": ("seed",),
    "frobenius_expansion": ("seed",),
}


def _box(ws: Workspace) -> tuple[np.ndarray, np.ndarray]:
    return np.array(ws.lower, dtype=float), np.array(ws.upper, dtype=float)


def recompute_proof(quantity: str, candidate: str, sense: int, value: float, ws: Workspace,
                    options: Any) -> BoundProof:
    """The proof of a closed form or expansion candidate: its method and inputs."""
    inputs = {key: getattr(options, key) for key in RECOMPUTE_INPUTS[candidate]}
    return BoundProof(quantity, candidate, "recompute", sense, float(value), _box(ws),
                      inputs=inputs)


def search_proof(quantity: str, res: Any, form: str, sense: int, value: float,
                 ws: Workspace) -> BoundProof:
    """The proof of a branch-and-bound candidate (``res`` a recorded
    :class:`~robocert.certifier.proven.ProvenResult` or
    :class:`~robocert.certifier.proven.ProvenMin`): its cover, or the rotor floor that
    raised sigma1 above it, or the structural zero of dg/dq."""
    if getattr(res, "rotor_floor", False):
        return BoundProof(quantity, "branch_and_bound", "rotor_floor", sense, float(value),
                          _box(ws))
    if res.cover is None:
        if res.variables or res.upper != 0.0:
            raise ValueError("a branch-and-bound result without its cover (record=True)")
        return BoundProof(quantity, "branch_and_bound", "structural_zero", sense,
                          float(value), _box(ws))
    return BoundProof(quantity, "branch_and_bound", "cover", sense, float(value), _box(ws),
                      covers={"search": CoverRecord(form, tuple(res.variables), res.cover)})


def gram_proof(quantity: str, res: Any, form: str, value: float, ws: Workspace) -> BoundProof:
    """The proof of gamma from the Coriolis Gram matrix (``res`` a recorded
    :func:`~robocert.certifier.proven.coriolis.prove_coriolis_gram` result): the cover of
    lambda_max(G), whose largest bound b has sqrt(b) (rounded up) at most ``value``."""
    if res.cover is None:
        raise ValueError("a Coriolis Gram result without its cover (record=True)")
    return BoundProof(quantity, "coriolis_gram", "cover", +1, float(value), _box(ws),
                      covers={"search": CoverRecord(form, tuple(res.variables), res.cover)})


def spectral_proof(quantity: str, res: Any, n: int, value: float, ws: Workspace,
                   candidate: str = "coriolis_spectral") -> BoundProof:
    """The proof of gamma as the spectral norm (``res`` a recorded
    :func:`~robocert.certifier.proven.spectral.prove_coriolis_spectral` result of an
    n-joint robot, or with ``candidate`` ``"coriolis_pencil"`` one of
    :func:`~robocert.certifier.proven.pencil.prove_coriolis_pencil`, with
    ``"coriolis_torque"`` one of
    :func:`~robocert.certifier.proven.torque.prove_coriolis_torque`, with
    ``"coriolis_faces"`` one of
    :func:`~robocert.certifier.proven.torque.prove_coriolis_faces`, its coordinates after
    the joints v, u2, ...): the cover over
    (joints, hyperspherical angles), its coordinates named by
    :func:`~robocert.certifier.proven.spectral.cover_coordinates`, whose largest bound b
    (of lambda_max(C^T C), or of ||Gamma|| or ||C(q, x) x||) has sqrt(b) rounded up (or b)
    at most ``value``."""
    if res.cover is None:
        raise ValueError("a Coriolis spectral result without its cover (record=True)")
    form = NORM_FORMS[candidate]
    return BoundProof(quantity, candidate, "cover", +1, float(value), _box(ws),
                      covers={"search": CoverRecord(form, cover_coordinates(res.variables, n),
                                                    res.cover)})


def block_proof(quantity: str, res: Any, n: int, value: float, ws: Workspace,
                seed: int) -> BoundProof:
    """The proof of gamma from a block of joints (``res`` a recorded
    :class:`~robocert.certifier.proven.blocks.BlockResult` of an n-joint robot): the cover
    of the block's torque over (joints, angles of the block's unit velocity,
    :func:`~robocert.certifier.proven.spectral.cover_coordinates`), the block and the
    seed of the expansion whose Christoffel bounds give the coupling (``inputs``);
    lambda_max([[A, B/2], [B/2, R]]) of the largest leaf bound A is at most ``value``."""
    if res.cover is None:
        raise ValueError("a Coriolis block result without its cover (record=True)")
    coords = cover_coordinates(res.variables, n, len(res.block))
    return BoundProof(quantity, "coriolis_blocks", "block_cover", +1, float(value), _box(ws),
                      inputs={"seed": int(seed), "block": [int(j) for j in res.block]},
                      covers={"search": CoverRecord(BLOCK_FORM, coords, res.cover)})


def christoffel_proof(quantity: str, res: GammaResult, ws: Workspace) -> BoundProof:
    """The proof of gamma by Theorem 2.1 with branch-and-bound Christoffel maxima."""
    maxima = res.maxima
    if maxima is None or maxima.covers is None:
        raise ValueError("a gamma result without its covers (record=True)")
    covers = {symbol_key(*key): CoverRecord("scalar_centred", maxima.variables[key], cover)
              for key, cover in sorted(maxima.covers.items())}
    return BoundProof(quantity, "branch_and_bound", "christoffel_covers", +1,
                      float(res.upper), _box(ws), covers=covers,
                      c_bar=np.array(maxima.upper, dtype=float))
