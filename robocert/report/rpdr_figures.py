"""The singularity map of the Rice Planar Delta Robot (Fig. 4.4 of the Gunawardana thesis).

The numbers come from :func:`robocert.dynamics.rpdr.rpdr_singularity_map`; this
module only draws them (matplotlib is imported when a figure is made).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robocert.dynamics.rpdr import REGION_D_DEG, RPDRParams, rpdr_singularity_map
from robocert.report.figures import figure, save

__all__ = ["plot_singularity_map"]


def plot_singularity_map(p: RPDRParams, path: str | Path, n_grid: int = 361,
                         region_deg: tuple[tuple[float, float], tuple[float, float]]
                         = REGION_D_DEG) -> Path:
    """Write a PNG in the style of Fig. 4.4: |det psi_q'| over q1, q2 for both
    assembly modes, the type-1 curve, the type-2 points and the region D.

    Args:
        p: the RPDR parameters (e.g. ``rpdr_params_from_robot(robot)``).
        path: the image file to write (format from the suffix).
        n_grid: grid points per axis over [-180, 180] deg.
        region_deg: the box drawn dashed, ((q1 lo, q1 hi), (q2 lo, q2 hi)) in degrees.

    Returns:
        the path written.
    """
    from matplotlib.patches import Rectangle

    data = rpdr_singularity_map(p, n_grid)
    fig, axes = figure(1, 2, figsize=(12, 5.4))
    ext = (-180.0, 180.0, -180.0, 180.0)
    (r1, r2) = region_deg
    for ax, key, sign in zip(axes, ("det_plus", "det_minus"), ("+", "-"), strict=True):
        img = ax.imshow(np.abs(data[key]) / (p.a3 * p.a4), origin="lower", extent=ext,
                        cmap="viridis", vmin=0.0, vmax=1.0, aspect="equal")
        ax.contour(data["q1_deg"], data["q2_deg"], data["reach"], levels=[0.0],
                   colors="red", linewidths=1.5)
        t2 = data["type2_deg"]
        ax.plot(t2[:, 0], t2[:, 1], "o", ms=9, mfc="none", mec="magenta", mew=2)
        ax.add_patch(Rectangle((r1[0], r2[0]), r1[1] - r1[0], r2[1] - r2[0], fill=False,
                               ec="white", lw=2, ls="--"))
        ax.text(r1[0], r2[1] + 4, "D", color="white", fontsize=12, weight="bold")
        ax.set_title(f"assembly mode {sign} (sign of the root in eq. 4.23)")
        ax.set_xlabel("q1 [deg]")
        ax.set_ylabel("q2 [deg]")
        ax.set_facecolor("0.85")
        ax.set_xticks(np.arange(-180, 181, 60))
        ax.set_yticks(np.arange(-180, 181, 60))
    fig.colorbar(img, ax=axes, label="|det psi_q'| / (a3 a4) = |sin(q1+q3-q2-q4)|")
    fig.suptitle("RPDR singularities: red = type 1 (n odd, workspace boundary), "
                 "magenta = type 2 (n even, elbows coincide); grey = no assembly")
    return save(fig, path, dpi=110)
