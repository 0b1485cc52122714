"""The Lipschitz grid: the extreme over a cell-centred grid plus a margin bounds it over a box.

The coefficient sums of an exact expansion (:mod:`robocert.certifier.bounds.expansion`)
bound every partial derivative, so ||M(q) - M(q')|| <= sum_k |q_k - q'_k| L_k; the extreme
eigenvalue (or norm) over a cell-centred grid, minus (plus) sum_k L_k h_k / 2, bounds it
over the whole box.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from robocert.certifier.bounds.expansion import TrigExpansion
from robocert.certifier.bounds.rounding import REL
from robocert.certifier.bounds.workspace import Workspace

__all__ = ["lipschitz_grid", "matrix_lipschitz", "batched_eigvalsh"]


def lipschitz_grid(exp: TrigExpansion, ws: Workspace, budget: int,
                    lip: list[float]) -> tuple[np.ndarray, float]:
    """Cell-centred grid over the joints the function depends on, and its margin.

    Returns the grid (rows of q) and sum_k L_k h_k / 2, where every q of the box lies within
    h_k / 2 of a grid point in coordinate k.
    """
    dims = [k for k in range(len(lip)) if lip[k] > 0 and exp.depends_on(k)]
    span = {k: ws.upper[k] - ws.lower[k] for k in dims}
    weights = {k: span[k] * lip[k] for k in dims}
    counts = {k: 1 for k in dims}
    if dims:
        prod = float(np.prod([weights[k] for k in dims]))
        scale = (budget / prod) ** (1.0 / len(dims)) if prod > 0 else 1.0
        counts = {k: max(1, int(np.floor(scale * weights[k]))) for k in dims}
        while np.prod(list(counts.values())) > budget:
            finest = max((k for k in dims if counts[k] > 1),
                         key=lambda k: counts[k] / weights[k])
            counts[finest] -= 1
    axes = []
    margin = 0.0
    for k in range(len(lip)):
        if k in counts:
            h = span[k] / counts[k]
            axes.append(ws.lower[k] + h * (np.arange(counts[k]) + 0.5))
            margin += lip[k] * h / 2
        else:
            axes.append(np.array([0.0 if ws.revolute[k] else 0.5 * (ws.lower[k]
                                                                    + ws.upper[k])]))
    grid = np.array(list(itertools.product(*axes)))
    return grid, margin * (1 + REL)


def matrix_lipschitz(exp: TrigExpansion, norms: np.ndarray) -> list[float]:
    """L_k >= sup ||d M / d q_k||_2: the better of Lemma 2.4 (entry-wise) and coefficient norms."""
    out = []
    for k in range(len(exp.modes)):
        entry = np.linalg.norm(exp.deriv_bound(k), 2)
        out.append(float(min(entry, exp.matrix_deriv_norm(k, norms))))
    return out


def batched_eigvalsh(fun: Any, pts: np.ndarray, chunk: int = 20000) -> np.ndarray:
    vals = []
    for s in range(0, pts.shape[0], chunk):
        mats = np.asarray(fun.batch(pts[s:s + chunk]))
        mats = mats.reshape(pts[s:s + chunk].shape[0], *mats.shape[-2:]) if mats.ndim == 3 \
            else mats.reshape(-1, 1, 1)
        vals.append(np.linalg.eigvalsh(0.5 * (mats + np.swapaxes(mats, 1, 2))))
    return np.concatenate(vals)

