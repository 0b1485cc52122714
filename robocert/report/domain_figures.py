"""The figure of a domain certificate: the manifold phi(q') = 0 inside D'.

:func:`plot_manifold` draws a covering of the manifold
(:func:`robocert.certifier.manifold.sample_manifold`) coloured by ||psi_q'^{-1}||, with
the box D' and the witness of c1 of a
:class:`robocert.certifier.domain.DomainCertificate`, and, when the certificate carries a
speed map, its cells on the actuated coordinates coloured by the radius R(K)
(:func:`draw_speed_map`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from robocert.certifier.domain import DomainCertificate
from robocert.certifier.domain_spec import file_units
from robocert.certifier.manifold import ManifoldSample, revolute_mask
from robocert.report.figures import figure, save

__all__ = ["plot_manifold", "draw_speed_map"]


def draw_speed_map(ax: Any, smap: Any, rev: np.ndarray, i: int, j: int) -> Any:
    """Draw the cells of ``smap`` (a :class:`robocert.certifier.speed_map.SpeedMap`) on the
    axes of q'_i, q'_j (file units): actuated coordinate ``i`` against ``j`` (the actuated
    ``j`` when j < n, else the passive range of D'). Each cell is filled by its radius
    R(K) (r* when the real-time loop restarts from the previous iterate) and labelled in
    mrad. Returns the ScalarMappable for a colour bar."""
    import matplotlib as mpl
    from matplotlib.patches import Rectangle

    restarts = smap.realtime_restarts
    radii = np.array([smap.radius(k, restarts) for k in range(len(smap.cells))])
    norm = mpl.colors.Normalize(vmin=float(radii.min()), vmax=float(max(radii.max(),
                                                                        radii.min() + 1e-12)))
    cmap = mpl.colormaps["YlOrRd_r"]
    dom_lo, dom_hi = file_units(smap.domain.lower, rev), file_units(smap.domain.upper, rev)
    for cell, rk in zip(smap.cells, radii, strict=True):
        lo_a = file_units(cell.lower, rev[:smap.n])
        hi_a = file_units(cell.upper, rev[:smap.n])
        x0, x1 = lo_a[i], hi_a[i]
        y0, y1 = (lo_a[j], hi_a[j]) if j < smap.n else (dom_lo[j], dom_hi[j])
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc=cmap(norm(rk)), alpha=0.9,
                               ec="0.3", lw=0.6, zorder=0))
        ax.text(0.5 * (x0 + x1), 0.5 * (y0 + y1), f"{1e3 * rk:.2f}", ha="center", va="center",
                fontsize=8, zorder=3)
    return mpl.cm.ScalarMappable(norm=norm, cmap=cmap)


def plot_manifold(robot: Any, cert: DomainCertificate, sample: ManifoldSample,
                  path: str | Path) -> Path:
    """PNG of the covering of the manifold in D', coloured by ||psi_q'^-1||, witness marked.

    Left: the first two actuated coordinates; right: the first two passive ones (when
    there are two of each), in file units, with the box D' drawn. When ``cert`` carries a
    speed map, a last panel draws its cells on the actuated coordinates coloured by
    R(K), with the covering in grey over them.
    """
    from matplotlib.patches import Rectangle

    rev = revolute_mask(robot)
    pts = file_units(sample.points.T, rev[:, None]).T
    lo, hi = file_units(cert.domain.lower, rev), file_units(cert.domain.upper, rev)
    pairs = [(0, 1)] if robot.n >= 2 else [(0, robot.n)]
    if robot.n_full - robot.n >= 2:
        pairs.append((robot.n, robot.n + 1))
    smap = getattr(cert, "speed_map", None)
    panels = len(pairs) + (smap is not None)
    fig, axes = figure(1, panels, figsize=(6.2 * panels, 5.2), squeeze=False)
    wit = None if cert.c1.witness is None else file_units(cert.c1.witness, rev)
    for ax, (i, j) in zip(axes[0][:len(pairs)], pairs, strict=True):
        sc = ax.scatter(pts[:, i], pts[:, j], c=sample.inv_norm, s=9, cmap="viridis")
        ax.add_patch(Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j], fill=False,
                               ec="k", ls="--", lw=1.2))
        if wit is not None:
            ax.plot(wit[i], wit[j], marker="*", ms=16, mfc="red", mec="k",
                    label=f"witness, ||psi_q'^-1|| = {cert.c1.attained:.3f}")
            ax.legend(loc="best", fontsize=8)
        ax.set_xlabel(f"{robot.full_names[i]} [{'deg' if rev[i] else 'm'}]")
        ax.set_ylabel(f"{robot.full_names[j]} [{'deg' if rev[j] else 'm'}]")
    fig.colorbar(sc, ax=axes[0][:len(pairs)].tolist(), label="||psi_q'(q')^-1||_2")
    if smap is not None:
        ax = axes[0][-1]
        i, j = pairs[0]
        mappable = draw_speed_map(ax, smap, rev, i, j)
        ax.scatter(pts[:, i], pts[:, j], s=2, c="0.35", alpha=0.35, lw=0, zorder=1)
        ax.add_patch(Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j], fill=False,
                               ec="k", ls="--", lw=1.2))
        ax.set_xlim(lo[i] - 0.03 * (hi[i] - lo[i]), hi[i] + 0.03 * (hi[i] - lo[i]))
        ax.set_ylim(lo[j] - 0.03 * (hi[j] - lo[j]), hi[j] + 0.03 * (hi[j] - lo[j]))
        ax.set_xlabel(f"{robot.full_names[i]} [{'deg' if rev[i] else 'm'}]")
        ax.set_ylabel(f"{robot.full_names[j]} [{'deg' if rev[j] else 'm'}]")
        which = "r*(K)" if smap.realtime_restarts else "r(K)"
        ax.set_title(f"speed map: ||qdot|| <= L(q) / T_i ({which}, mrad)", fontsize=9)
        fig.colorbar(mappable, ax=ax, label=f"R(K) = max({which}, global), rad")
    fig.suptitle(f"{robot.name}: constraint manifold phi(q') = 0 inside D' "
                 f"(c1 = {cert.c1.value:.3f}, {'proven' if cert.c1.proven else 'not proven'})")
    return save(fig, path, dpi=100)
