"""The PNG plots of a serial-robot certificate, in the style of Fig. 2.4, 3.6 and 3.7 of
the Gunawardana thesis: each bound as a horizontal line against the true quantity along
the slice through its witness in the joint that varies it most.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from robocert.certifier.bounds import BoundResult, c_matrix_norm, gravity_jacobian_norm
from robocert.certifier.serial_certificate import SerialCertificate
from robocert.dynamics.serial import SerialRobot
from robocert.report.figures import figure, save

__all__ = ["plot_bounds", "plot_bound", "slice_axis", "plot_box"]


def plot_box(robot: SerialRobot) -> tuple[np.ndarray, np.ndarray]:
    """The box the slices run over: revolute joints [-pi, pi], prismatic joints their
    limits ([-1, 1] m where a prismatic joint has none)."""
    revolute = np.array([link.revolute for link in robot.desc.links])
    lo = np.where(revolute, -np.pi, np.where(np.isfinite(robot.lower), robot.lower, -1.0))
    hi = np.where(revolute, np.pi, np.where(np.isfinite(robot.upper), robot.upper, 1.0))
    return lo, hi


def slice_axis(robot: SerialRobot, lo: np.ndarray, hi: np.ndarray, witness: np.ndarray,
               fn: Callable[[np.ndarray], float]) -> tuple[int, np.ndarray, np.ndarray]:
    """The joint along which ``fn`` varies most through ``witness``, and the slice."""
    best: tuple[float, int, np.ndarray, np.ndarray] | None = None
    for k in range(robot.n):
        t = np.linspace(lo[k], hi[k], 181)
        vals = []
        for tk in t:
            q = witness.copy()
            q[k] = tk
            vals.append(fn(q))
        vals = np.array(vals)
        rng = float(vals.max() - vals.min())
        if best is None or rng > best[0]:
            best = (rng, k, t, vals)
    assert best is not None  # robot.n >= 1
    return best[1], best[2], best[3]


def _axis_unit(robot: SerialRobot, k: int) -> tuple[float, str]:
    return (180 / np.pi, "deg") if robot.desc.links[k].revolute else (1.0, "m")


def plot_bound(robot: SerialRobot, res: BoundResult, lo: np.ndarray, hi: np.ndarray,
               fn: Callable[[np.ndarray], float], ylabel: str, path: Path, title: str) -> str:
    """One bound against ``fn`` along the slice through its witness; returns the file name."""
    witness = np.array(res.witness, dtype=float)
    k, t, vals = slice_axis(robot, lo, hi, witness, fn)
    scale, unit = _axis_unit(robot, k)
    fig, ax = figure(figsize=(6.4, 4.0))
    ax.plot(t * scale, vals, "k-", label="true value along the slice")
    if res.value is not None:
        tag = "proven" if res.proven else "NOT proven"
        ax.axhline(res.value, color="C3", ls="--", label=f"{res.name} = {res.value:.4g} ({tag})")
    if res.formula is not None and res.value is not None and \
            abs(res.formula - res.value) > 1e-9 * max(1.0, abs(res.value)):
        ax.axhline(res.formula, color="C0", ls=":", label=f"closed form = {res.formula:.4g}")
    ax.plot([witness[k] * scale], [res.attained], "o", color="C2",
            label=f"attained = {res.attained:.4g}")
    others = ", ".join(f"q{j + 1}={witness[j] * _axis_unit(robot, j)[0]:.3g}"
                       for j in range(robot.n) if j != k)
    ax.set_xlabel(f"q{k + 1} [{unit}]" + (f"   ({others})" if others else ""), fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    save(fig, path, dpi=110)
    return path.name


def plot_bounds(robot: SerialRobot, cert: SerialCertificate, out: Path) -> dict[str, str]:
    """Every plottable bound of ``cert`` as ``out/<name>.png``; returns file name by bound."""
    out = Path(out)
    lo, hi = plot_box(robot)
    results = cert.bounds
    files: dict[str, str] = {}
    for name in ("gamma", "c3"):
        res = results.get(name)
        if res is not None and res.witness is not None and res.attained is not None:
            qd = np.array(res.details["witness_qdot"])
            files[name] = plot_bound(robot, res, lo, hi,
                                     lambda q, qd=qd: c_matrix_norm(robot, q, qd),
                                     "||C(q, qdot)|| / ||qdot||", out / f"{name}.png",
                                     f"{robot.name}: {name} (Theorem 2.1) and ||C(q, qdot*)||")
    for name in ("beta", "c4"):
        res = results.get(name)
        if res is not None and res.value is not None and res.witness is not None:
            files[name] = plot_bound(robot, res, lo, hi,
                                     lambda q: gravity_jacobian_norm(robot, q),
                                     "||dg/dq||", out / f"{name}.png",
                                     f"{robot.name}: {name} and ||dg/dq||")
    for name, idx in (("sigma1", 0), ("sigma2", -1), ("c1", 0), ("c2", -1)):
        res = results.get(name)
        if res is not None and res.witness is not None and res.attained is not None:
            files[name] = plot_bound(robot, res, lo, hi,
                                     lambda q, i=idx: float(np.linalg.eigvalsh(robot.D(q))[i]),
                                     "lambda_min(D)" if idx == 0 else "lambda_max(D)",
                                     out / f"{name}.png", f"{robot.name}: {name} and the "
                                     f"{'smallest' if idx == 0 else 'largest'} eigenvalue of D(q)")
    return files
