"""Figures of a closed-loop run (:class:`robocert.dynamics.simulate.SimulationResult`).

* :func:`plot_simulation` - q against q_d, the error and the inputs, one column
  per joint;
* :func:`plot_figures` - the figures of the ``robocert simulate`` stage:
  simulation.png, for 2-dof closed chains simulation_sigma.png in the layout of
  Figs. 5.5-5.7 of seed 000, for adaptive laws simulation_parameters.png
  (parameter errors and the error state trajectory, Figs. 5-6 of section 5.6 of
  seed 001).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from robocert.dynamics.simulation_result import SimulationResult
from robocert.report.figures import figure, save

__all__ = ["plot_simulation", "plot_figures"]


def plot_simulation(res: SimulationResult, path: str | Path, degrees: bool = True) -> Path:
    """q (dashed) against q_d (solid), the error and the inputs, one column per joint."""
    scale = 180.0 / math.pi if degrees else 1.0
    unit = "deg" if degrees else "rad"
    n = res.q.shape[1]
    fig, axes = figure(3, n, figsize=(4.5 * n, 7.5), squeeze=False, sharex=True)
    for j in range(n):
        ax = axes[0, j]
        ax.plot(res.t, scale * res.q_d[:, j], "k-", lw=1.2, label=f"$q_{j + 1}^d$")
        ax.plot(res.t, scale * res.q[:, j], "r--", lw=1.2, label=f"$q_{j + 1}$")
        ax.set_ylabel(f"q{j + 1} [{unit}]")
        ax.legend(loc="best", fontsize=8)
        axes[1, j].plot(res.t, scale * res.error[:, j], "b-", lw=1.0)
        axes[1, j].set_ylabel(f"error {j + 1} [{unit}]")
        axes[2, j].step(res.t_u, res.u[:, j], "g-", where="post", lw=1.0)
        axes[2, j].set_ylabel(f"u{j + 1}")
        axes[2, j].set_xlabel("t [s]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    fig.suptitle(str(res.meta.get("title", res.meta.get("controller", ""))))
    return save(fig, path, dpi=110)


def _plot_sigma(res: SimulationResult, path: Path, scale: float, unit: str) -> None:
    """q against q_d and the passive sigma errors before / after the iterations (a-f)."""
    fig, ax = figure(3, 2, figsize=(10, 9))
    for j in range(2):
        ax[0, j].plot(res.t, scale * res.q_d[:, j], "k-", label="desired")
        ax[0, j].plot(res.t, scale * res.q[:, j], "r--", label="actual")
        ax[0, j].set_ylabel(f"q{j + 1} [{unit}]")
        ax[0, j].legend(fontsize=8)
        for row, arr, lab in ((1, res.sigma_error_before, "before"),
                              (2, res.sigma_error_after, "after")):
            ok = ~np.isnan(arr[:, j])
            ax[row, j].plot(res.t_u[ok], arr[ok, j], "b.", ms=2)
            ax[row, j].set_ylabel(f"q{j + 3}' error {lab} [rad]")
    for a, letter in zip(ax.ravel(), "abcdef", strict=True):
        a.set_title(f"({letter})", fontsize=9)
        a.grid(True, alpha=0.3)
        a.set_xlabel("t [s]")
    save(fig, path, dpi=110)


def _plot_parameters(res: SimulationResult, path: Path, theta_true: Any, scale: float,
                     unit: str) -> None:
    """Parameter errors over time and the error state trajectory (q~, q~')."""
    fig, ax = figure(1, 2, figsize=(10, 4))
    for j in range(res.z.shape[1]):
        ax[0].plot(res.t, res.z[:, j] - theta_true[j], label=f"theta~{j + 1}")
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("parameter error")
    ax[0].legend()
    de = res.dq_d[:, 0] - res.dq[:, 0]
    ax[1].plot(scale * res.error[:, 0], scale * de, "b-", lw=0.8)
    ax[1].set_xlabel(f"q~ [{unit}]")
    ax[1].set_ylabel(f"q~' [{unit}/s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    save(fig, path, dpi=110)


def plot_figures(res: SimulationResult, out_dir: str | Path, degrees: bool = True,
                 theta_true: Any = None) -> list[str]:
    """simulation.png (q vs q_d, error, u); for closed chains simulation_sigma.png in the
    layout of Figs. 5.5-5.7 of seed 000; for adaptive laws simulation_parameters.png
    (parameter errors and the error state trajectory, Figs. 5-6 of section 5.6 of seed 001).

    Returns the file names written in ``out_dir``.
    """
    out_dir = Path(out_dir)
    names = [plot_simulation(res, out_dir / "simulation.png", degrees).name]
    scale = 180.0 / math.pi if degrees else 1.0
    unit = "deg" if degrees else "rad"
    if res.sigma_error_before.shape[1] == 2 and res.q.shape[1] == 2:
        _plot_sigma(res, out_dir / "simulation_sigma.png", scale, unit)
        names.append("simulation_sigma.png")
    if res.z.shape[1] and theta_true is not None and res.z.shape[1] == len(theta_true):
        _plot_parameters(res, out_dir / "simulation_parameters.png", theta_true, scale, unit)
        names.append("simulation_parameters.png")
    return names
