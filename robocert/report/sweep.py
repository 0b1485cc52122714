"""sweep.html of ``robocert sweep``: the certified quantities against the varied parameters.

:func:`write_sweep_report` draws one PNG per quantity that the sweep's rows
hold (``DIR/sweep_<quantity>.png``): a line plot against the parameter when one
parameter is varied (or several zipped, plotted against the first), a heat map
when two are varied on a grid, and the value per variant otherwise. It then
renders ``templates/sweep.html.j2`` (Jinja2, HTML autoescaping on) into
``DIR/sweep.html``, one self-contained page with the figures as ``data:`` URIs,
the best variant (:func:`best_row`) with a link to its folder's ``report.md``,
and the table of every variant.

"Best" is an :class:`Objective`: ``min:COLUMN`` or ``max:COLUMN`` over the rows
that succeeded (a plan: only verified plans; a simulation: only passed runs
when any passed). :func:`default_objective` picks one from the sweep's stages:
the shortest certified plan duration, else the largest certified radius r of
the restart block (the certified speed r / T_i at any fixed T_i), else the
smallest tracking error.
"""

from __future__ import annotations

import base64
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robocert.errors import TaskFileError
from robocert.report.figures import figure, save
from robocert.report.render import fmt_number, render_html

__all__ = ["Objective", "parse_objective", "default_objective", "best_row", "QUANTITIES",
           "write_sweep_report", "sweep_figures", "render_sweep_html"]

#: Numbers a sweep plots, with their labels, in the order shown.
QUANTITIES: dict[str, str] = {
    "c1": "c1 (bound on ||psi_q'^-1||)", "c2": "c2 (bound on ||B||)",
    "r": "r (certified radius, rad)", "r_restart": "r* (restart radius, rad)",
    "m": "m (iterations)", "Ti_max": "T_i max (s)",
    "beta": "beta", "gamma": "gamma",
    "plan_duration": "plan duration (s)", "v_max": "v_max (rad/s)",
    "tracking_error_max": "max tracking error", "tracking_error_rms": "rms tracking error",
    "steady_state_error": "steady-state error",
}


@dataclass(frozen=True)
class Objective:
    """Best = the smallest (``sense="min"``) or largest value of ``column``."""

    sense: str
    column: str

    @property
    def text(self) -> str:
        return f"{'smallest' if self.sense == 'min' else 'largest'} {self.column}"


def parse_objective(text: str, columns: list[str]) -> Objective:
    """``"min:COLUMN"`` / ``"max:COLUMN"`` checked against the table's columns.

    Raises:
        TaskFileError: not of that form, or no such column.
    """
    sense, _, column = text.partition(":")
    if sense not in ("min", "max") or not column:
        raise TaskFileError("--best", text, "", "expected min:COLUMN or max:COLUMN, e.g. "
                                                "min:plan_duration")
    if column not in columns:
        raise TaskFileError("--best", text, column, f"no such column (the table has: "
                                                    f"{', '.join(columns)})")
    return Objective(sense, column)


def default_objective(stages: tuple[str, ...], robot_kind: str) -> Objective | None:
    """What "best" means for a sweep of these stages (None: nothing to rank)."""
    if "plan" in stages:
        return Objective("min", "plan_duration")
    if "certify" in stages and robot_kind == "closed_chain":
        return Objective("max", "r_restart")
    if "simulate" in stages:
        return Objective("min", "tracking_error_rms")
    if "certify" in stages:
        return Objective("min", "beta")
    return None


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def best_row(rows: list[dict[str, Any]], goal: Objective) -> dict[str, Any] | None:
    """The best successful row under ``goal`` (ties: the smallest id); None when none has
    a value."""
    ok = [r for r in rows if r.get("status") == "ok" and _finite(r.get(goal.column))]
    if any("plan_verified" in r for r in ok):
        ok = [r for r in ok if r.get("plan_verified") is True]
    passed = [r for r in ok if r.get("verdict") == "pass"]
    if passed:
        ok = passed
    if not ok:
        return None
    sign = 1.0 if goal.sense == "min" else -1.0
    return min(ok, key=lambda r: (sign * float(r[goal.column]), str(r["id"])))


# ---------------------------------------------------------------------------- figures


def _label(key: str) -> str:
    return QUANTITIES.get(key, key)


def _line(rows: list[dict[str, Any]], x: str, others: list[str], y: str, path: Path) -> Path:
    pts = sorted((float(r[x]), float(r[y])) for r in rows if _finite(r.get(y))
                 and _finite(r.get(x)))
    fails = sorted(float(r[x]) for r in rows if not _finite(r.get(y)) and _finite(r.get(x)))
    fig, ax = figure(figsize=(6.0, 3.6))
    if pts:
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color="#1f6feb")
    if fails:
        ax.plot(fails, [0.0] * len(fails) if not pts else [min(p[1] for p in pts)] * len(fails),
                "x", color="#b3261e", label="failed / no value")
        ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(" = ".join([x, *others]) if others else x)
    ax.set_ylabel(_label(y))
    ax.grid(True, alpha=0.3)
    return save(fig, path)


def _heat(rows: list[dict[str, Any]], x: str, yk: str, q: str, path: Path) -> Path:
    import numpy as np

    xs = sorted({r[x] for r in rows})
    ys = sorted({r[yk] for r in rows})
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        if _finite(r.get(q)):
            grid[ys.index(r[yk]), xs.index(r[x])] = float(r[q])
    fig, ax = figure(figsize=(6.4, 4.6))
    from matplotlib import colormaps

    cmap = colormaps["viridis"].with_extremes(bad="#d0d7de")
    img = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap)
    ax.set_xticks(range(len(xs)), [fmt_number(v, 4) for v in xs], rotation=45, fontsize=8)
    ax.set_yticks(range(len(ys)), [fmt_number(v, 4) for v in ys], fontsize=8)
    ax.set_xlabel(x)
    ax.set_ylabel(yk)
    fig.colorbar(img, ax=ax, label=_label(q))
    if np.isnan(grid).any():
        ax.set_title("grey: failed or no value", fontsize=8)
    return save(fig, path)


def _per_variant(rows: list[dict[str, Any]], q: str, path: Path) -> Path:
    fig, ax = figure(figsize=(6.4, 3.6))
    vals = [float(r[q]) if _finite(r.get(q)) else float("nan") for r in rows]
    ax.plot(range(1, len(rows) + 1), vals, "o", color="#1f6feb")
    ax.set_xlabel("variant (sorted by id)")
    ax.set_ylabel(_label(q))
    ax.grid(True, alpha=0.3)
    return save(fig, path)


def sweep_figures(rows: list[dict[str, Any]], keys: list[str], zipped: bool,
                  dest: Path) -> dict[str, Path]:
    """One PNG per quantity with a value in some row: quantity -> path."""
    out: dict[str, Path] = {}
    numeric = [k for k in keys if all(_finite(r.get(k)) for r in rows)]
    for q in QUANTITIES:
        if not any(_finite(r.get(q)) for r in rows):
            continue
        path = dest / f"sweep_{q}.png"
        if numeric and (len(keys) == 1 or zipped) and numeric[0] == keys[0]:
            out[q] = _line(rows, keys[0], keys[1:], q, path)
        elif len(keys) == 2 and len(numeric) == 2 and not zipped:
            out[q] = _heat(rows, keys[0], keys[1], q, path)
        else:
            out[q] = _per_variant(rows, q, path)
    return out


# ------------------------------------------------------------------------------- page


def _cell(x: Any) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return fmt_number(x, 6)


def render_sweep_html(rows: list[dict[str, Any]], definition: dict[str, Any],
                      keys: list[str], goal: Objective | None, best: dict[str, Any] | None,
                      figures: dict[str, bytes]) -> str:
    """sweep.html as one string."""
    quantities = [q for q in QUANTITIES if any(_finite(r.get(q)) for r in rows)]
    flags = [c for c in ("plan_verified", "verdict", "within_guarantee")
             if any(c in r for r in rows)]
    columns = [*keys, *quantities, *flags]
    table = [{"id": r["id"], "link": f"variants/{r['id']}/out/report.md",
              "cells": [_cell(r.get(c)) for c in columns], "status": str(r.get("status")),
              "ok": r.get("status") == "ok"} for r in rows]
    figs = [{"name": f"sweep_{q}.png", "label": _label(q),
             "uri": "data:image/png;base64," + base64.b64encode(data).decode("ascii")}
            for q, data in figures.items()]
    best_view = None
    if best is not None and goal is not None:
        best_view = {"id": best["id"], "link": f"variants/{best['id']}/out/report.md",
                     "value": _cell(best.get(goal.column)), "objective": goal.text,
                     "params": [(k, _cell(best.get(k))) for k in keys]}
    n_ok = sum(1 for r in rows if r.get("status") == "ok")
    return render_html("sweep.html.j2",
        definition=definition, keys=keys, columns=columns, rows=table, figures=figs,
        best=best_view, goal=None if goal is None else goal.text, n_ok=n_ok,
        n_failed=len(rows) - n_ok)


def write_sweep_report(dest: str | Path, rows: list[dict[str, Any]],
                       definition: dict[str, Any], keys: list[str], goal: Objective | None,
                       best: dict[str, Any] | None) -> Path:
    """Write the PNGs and ``dest/sweep.html`` (atomically); returns the page's path."""
    dest = Path(dest)
    paths = sweep_figures(rows, keys, bool(definition.get("zip")), dest)
    figures = {q: p.read_bytes() for q, p in paths.items()}
    page = render_sweep_html(rows, definition, keys, goal, best, figures)
    out = dest / "sweep.html"
    tmp = dest / ".sweep.html.tmp"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, out)
    return out
