"""Figures without pyplot: nothing global (backend, state) is touched.

Every plot of the toolkit is a :class:`matplotlib.figure.Figure` created here
and written with :func:`save`; matplotlib is imported only when a figure is
made, never at import time of the core modules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["figure", "save"]


def figure(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] = (7.0, 4.5),
           **subplots: Any) -> tuple[Any, Any]:
    """A new figure and its axes (``Figure.subplots``), in constrained layout."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **subplots)


def save(fig: Any, path: str | Path, dpi: int = 120) -> Path:
    """Write the figure (format from the suffix) and return its path."""
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path
