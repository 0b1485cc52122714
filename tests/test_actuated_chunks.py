"""Bounds of an actuated cover evaluated in chunks of rows
(robocert.certifier.actuated_cover.in_row_chunks) are bitwise those of one evaluation.

The search and the proof check both rest on it: the b_ij, the gradient norms and the bounds
of ||psi_q'^{-1}|| of the cells of the RPDR (a closed chain, n' = 4) are computed one row,
three rows and all rows at a time and compared byte for byte; the rows differ from each
other, so a chunk that shifted, dropped or mixed a row (or a bound that used other rows
than its own) would change a value.  The b_ij are also checked against the gradient norms
at points of the branch in each cell (they must bound them) and the nearest-sample search
of cover_branch against its one-row-at-a-time form.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import robocert.certifier.actuated_cover as ac
from robocert.certifier.actuated_b import cell_b_upper, gradient_norms
from robocert.certifier.branch_inverse import PsiEnclosure, inverse_norm_upper
from robocert.certifier.krawczyk import PassiveEnclosure
from robocert.dynamics import load_robot

RPDR = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"
#: Actuated box (deg) around the RPDR's reference (0, 180) deg, cells of 4 deg: 9 cells.
X_LO, X_HI, WIDTH = np.radians([-6.0, 174.0]), np.radians([6.0, 186.0]), np.radians(4.0)


@pytest.fixture(scope="module")
def branch():
    robot = load_robot(RPDR)
    enc = PassiveEnclosure(robot)
    cover, sample = ac.cover_branch(robot, X_LO, X_HI, WIDTH, encloser=enc)
    assert len(cover) == 9 and cover.n_failed == 0
    return robot, enc, PsiEnclosure(robot), cover, sample


def _same(a, b) -> bool:
    """Equal bit for bit (arrays or tuples of arrays)."""
    a, b = (x if isinstance(x, tuple) else (x,) for x in (a, b))
    return len(a) == len(b) and all(
        x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("grow", [0.0, 0.01])
def test_b_ij_of_chunks_equal_one_evaluation(branch, grow) -> None:
    _, _, psi, cover, _ = branch
    lo, hi = cover.lower, cover.upper
    whole = cell_b_upper(psi, lo, hi, grow, rows=len(lo))
    assert np.isfinite(whole).all()
    # every row is its own: no two cells share their b_ij
    assert len(np.unique(whole.reshape(len(lo), -1), axis=0)) == len(lo)
    for rows in (1, 3):
        assert _same(cell_b_upper(psi, lo, hi, grow, rows=rows), whole), rows


def test_b_ij_bound_the_gradient_norms_at_branch_points(branch) -> None:
    robot, _, psi, cover, _ = branch
    b = cell_b_upper(psi, cover.lower, cover.upper, rows=1)
    # sigma at 5 x 5 points of each cell (Newton from the cell's enclosure)
    t = np.linspace(0.0, 1.0, 5)
    for k in range(len(cover)):
        u = np.stack(np.meshgrid(t, t, indexing="ij"), axis=-1).reshape(-1, 2)
        q = cover.x_lower[k] + u * (cover.x_upper[k] - cover.x_lower[k])
        p0 = np.repeat((0.5 * (cover.p_lower[k] + cover.p_upper[k]))[None], len(q), axis=0)
        qf, ok = ac._solve_points(robot, q, p0)
        assert ok.all()
        assert np.all((qf[:, 2:] >= cover.p_lower[k]) & (qf[:, 2:] <= cover.p_upper[k]))
        f = gradient_norms(psi, qf)
        assert np.all(f <= b[k][None]), k
        assert _same(gradient_norms(psi, qf, rows=3), gradient_norms(psi, qf, rows=len(qf)))


def test_inverse_bounds_and_tuples_of_chunks_equal_one_evaluation(branch) -> None:
    _, enc, psi, cover, _ = branch
    idx = np.arange(len(cover))
    def fn(r):
        return inverse_norm_upper(psi, enc, cover.rows(r))
    whole = fn(idx)
    assert np.isfinite(whole).all() and len(np.unique(whole)) == len(whole)
    lo, hi = cover.lower, cover.upper
    enclose = enc.phi.enclose_centered_smear                 # a tuple of three arrays
    for rows in (1, 3, len(idx)):
        assert _same(ac.in_row_chunks(fn, idx, rows=rows), whole), rows
        assert _same(ac.in_row_chunks(enclose, lo, hi, rows=rows), enclose(lo, hi)), rows
    # a mapper sees the chunks in order and its outputs are joined in that order
    seen = []
    def mapper(f, chunks):
        seen.append([len(c[0]) for c in chunks])
        return [f(*c) for c in chunks]
    assert _same(ac.in_row_chunks(fn, idx, rows=4, mapper=mapper), whole)
    assert seen == [[4, 4, 1]]


def test_cover_is_the_same_with_one_cell_per_nearest_sample_step(branch, monkeypatch) -> None:
    robot, enc, _, cover, sample = branch
    monkeypatch.setattr(ac, "_NEAR_PAIRS", 1)
    again, _ = ac.cover_branch(robot, X_LO, X_HI, WIDTH, encloser=enc)
    for f in ac._ROW_FIELDS:
        assert _same(getattr(again, f), getattr(cover, f)), f
