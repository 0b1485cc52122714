"""Exact Fourier (revolute) x Chebyshev (prismatic) expansions of functions of q.

Revolute variables enter the model only through cos(theta_l + q_l) and sin(theta_l + q_l),
each rotation once per product, and prismatic variables polynomially, so D(q), the
Christoffel symbols (degree <= 2 per variable) and dg/dq (degree <= 1) are recovered
exactly from a tensor grid of 2 d + 1 equispaced angles (d + 1 Chebyshev nodes on a
prismatic stroke); the sum of the absolute coefficients bounds the function over the box.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from robocert.certifier.bounds.rounding import REL
from robocert.certifier.multistart import sample_box
from robocert.dynamics.serial import SerialRobot
from robocert.errors import ModelError

__all__ = ["TrigExpansion", "expand"]


@dataclass
class TrigExpansion:
    """Exact Fourier (revolute) x Chebyshev (prismatic) expansion of a function of q.

    Attributes:
        coeffs: complex coefficients, shape (N_1, ..., N_n, m) for m outputs.
        modes: per joint, the frequency (revolute) or Chebyshev degree of each index.
        revolute: joint types.
        lower, upper: the box of the prismatic variables.
        out_shape: shape of one output.
        grid: the interpolation nodes (rows of q), and ``values`` the function there.
        check_error: largest mismatch at the random off-grid check points.
    """

    coeffs: np.ndarray
    modes: list[np.ndarray]
    revolute: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    out_shape: tuple[int, ...]
    grid: np.ndarray
    values: np.ndarray
    check_error: float

    def _flat(self) -> np.ndarray:
        return self.coeffs.reshape(-1, self.coeffs.shape[-1])

    def sup_bound(self) -> np.ndarray:
        """Sound bound of |f_entry(q)| over the box, per output entry."""
        s = np.abs(self._flat()).sum(axis=0)
        return (s * (1 + REL) + REL * s.max(initial=0.0)).reshape(self.out_shape)

    def _mode_weights(self, k: int) -> np.ndarray:
        """|d basis / d q_k| bound per index along axis k."""
        m = self.modes[k].astype(float)
        if self.revolute[k]:
            return np.abs(m)
        half = 0.5 * (self.upper[k] - self.lower[k])
        return m ** 2 / half if half > 0 else np.zeros_like(m)

    def deriv_bound(self, k: int) -> np.ndarray:
        """Sound bound of |d f_entry / d q_k| over the box, per output entry."""
        shape = [1] * (self.coeffs.ndim - 1) + [1]
        shape[k] = -1
        w = self._mode_weights(k).reshape(shape)
        s = (np.abs(self.coeffs) * w).reshape(-1, self.coeffs.shape[-1]).sum(axis=0)
        return (s * (1 + REL) + REL * s.max(initial=0.0)).reshape(self.out_shape)

    def matrix_split(self) -> tuple[np.ndarray, float, np.ndarray]:
        """For a square-matrix output: (A_0, sum_{m != 0} ||A_m||_2, ||A_m||_2 per index)."""
        n = self.out_shape[0]
        flat = self._flat().reshape(-1, n, n)
        norms = np.linalg.svd(flat, compute_uv=False)[:, 0]
        a0 = np.real(flat[0])
        rho = float(norms[1:].sum())
        return 0.5 * (a0 + a0.T), rho * (1 + REL) + REL * float(norms.max()), norms

    def matrix_deriv_norm(self, k: int, norms: np.ndarray) -> float:
        """Bound of ||d M / d q_k||_2 from the per-index coefficient norms."""
        w = np.ones(self.coeffs.shape[:-1])
        shape = [1] * w.ndim
        shape[k] = -1
        w = w * self._mode_weights(k).reshape(shape)
        return float((w.ravel() * norms).sum()) * (1 + REL)

    def depends_on(self, k: int, tol: float = 1e-12) -> bool:
        """Whether any coefficient with a non-zero mode along joint k is above ``tol``."""
        c = np.moveaxis(np.abs(self.coeffs), k, 0)[1:]
        scale = max(float(np.abs(self.coeffs).max(initial=0.0)), 1e-300)
        return bool(c.size and c.max() > tol * scale)


def _basis(exp_modes: np.ndarray, revolute: bool, x: float, lo: float, hi: float) -> np.ndarray:
    """The basis functions of one joint at x: e^{i m x}, or T_k on the stroke [lo, hi]."""
    if revolute:
        return np.exp(1j * exp_modes * x)
    t = 0.0 if hi == lo else (2 * x - lo - hi) / (hi - lo)
    return np.cos(exp_modes * np.arccos(np.clip(t, -1.0, 1.0)))


def expand(robot: SerialRobot, name: str, degree: int, box_lower: np.ndarray,
           box_upper: np.ndarray, checks: int = 8, seed: int = 0,
           max_values: int = 50_000_000) -> TrigExpansion:
    """Expand ``robot.sym.<name>(q)`` exactly (see the module docstring of
    :mod:`robocert.certifier.bounds`).

    The interpolation grid has (2 degree + 1) nodes per revolute joint the
    expression depends on (degree + 1 per prismatic one), so its size grows
    geometrically with the number of joints: 5^7 = 78 125 points for the
    Christoffel symbols of a 7-joint chain (343 entries each, 27 million values).

    Args:
        robot: the robot.
        name: ``"D"``, ``"christoffel"`` or ``"dg"``.
        degree: per-variable degree bound (2 for D and Christoffel symbols, 1 for dg).
        box_lower, box_upper: the prismatic strokes (revolute entries ignored).
        checks: random off-grid points where the expansion is compared with the model.
        seed: seed of those points.
        max_values: refuse grids with more than this many values (points x entries).

    Raises:
        ModelError: the expansion does not reproduce the model (degree bound
            violated), or its grid would exceed ``max_values``.
    """
    fun = getattr(robot.sym, name)
    q = robot.symbols.q
    expr = fun(q)
    revolute = np.array([l.revolute for l in robot.desc.links])
    nodes_per, modes, node_vals = [], [], []
    for k in range(robot.n):
        if not ca.depends_on(expr, q[k]):
            nodes_per.append(1)
            modes.append(np.zeros(1, dtype=int))
            node_vals.append(np.array([0.0 if revolute[k] else 0.5 * (box_lower[k]
                                                                        + box_upper[k])]))
            continue
        if revolute[k]:
            n_k = 2 * degree + 1
            node_vals.append(2 * np.pi * np.arange(n_k) / n_k)
            modes.append(np.rint(np.fft.fftfreq(n_k) * n_k).astype(int))
        else:
            n_k = degree + 1
            t = np.cos(np.pi * (np.arange(n_k) + 0.5) / n_k)
            mid, half = 0.5 * (box_lower[k] + box_upper[k]), 0.5 * (box_upper[k] - box_lower[k])
            node_vals.append(mid + half * t)
            modes.append(np.arange(n_k))
        nodes_per.append(n_k)
    size = math.prod(nodes_per) * int(expr.numel())
    if size > max_values:
        raise ModelError(
            f"{robot.name}: the exact expansion of {name} needs "
            f"{' x '.join(map(str, nodes_per))} grid points x {expr.numel()} entries = "
            f"{size:.3g} values (limit {max_values:.3g}); a chain of 7 revolute joints fits")
    grid = np.array(list(itertools.product(*node_vals)))
    out = np.asarray(robot.fast(name).batch(grid))
    out_shape = out.shape[1:]
    vals = out.reshape(grid.shape[0], -1)
    coeffs = vals.reshape(*nodes_per, vals.shape[1]).astype(complex)
    for k in range(robot.n):
        if nodes_per[k] == 1:
            continue
        if revolute[k]:
            coeffs = np.fft.fft(coeffs, axis=k) / nodes_per[k]
        else:
            n_k = nodes_per[k]
            j = np.arange(n_k)[:, None]
            i = np.arange(n_k)[None, :]
            mat = (2.0 / n_k) * np.cos(j * np.pi * (i + 0.5) / n_k)
            mat[0] *= 0.5
            coeffs = np.moveaxis(np.tensordot(mat, np.moveaxis(coeffs, k, 0), axes=1), 0, k)
    exp = TrigExpansion(coeffs, modes, revolute, np.asarray(box_lower, float),
                        np.asarray(box_upper, float), out_shape, grid, vals, 0.0)
    rng = np.random.default_rng(seed)
    lo = np.where(revolute, -np.pi, box_lower)
    hi = np.where(revolute, np.pi, box_upper)
    pts = sample_box(rng, lo, hi, checks)
    exact = np.asarray(robot.fast(name).batch(pts)).reshape(checks, -1)
    err = 0.0
    for row, qq in enumerate(pts):
        c = coeffs
        for k in range(robot.n):
            b = _basis(modes[k], bool(revolute[k]), qq[k], box_lower[k], box_upper[k])
            c = np.tensordot(b, c, axes=([0], [0]))
        err = max(err, float(np.abs(np.real(c) - exact[row]).max(initial=0.0)))
    scale = max(1.0, float(np.abs(vals).max(initial=0.0)))
    exp.check_error = err
    if err > 1e-7 * scale:
        raise ModelError(f"expansion of {name} does not reproduce the model (error {err:.3g});"
                         f" its degree exceeds {degree} in some joint variable")
    return exp

