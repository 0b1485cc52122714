"""The ``## Plan`` section of report.md, from a :class:`robocert.planner.PlanResult`."""

from __future__ import annotations

from typing import Any

from robocert.planner.plan_result import PlanResult
from robocert.report.render import fmt_number, render

__all__ = ["plan_section"]


def _box(cell: dict[str, Any] | None) -> str:
    """A cell's box as ``[lo, hi] x [lo, hi]`` (rad), "-" when unknown."""
    if cell is None:
        return "-"
    return " x ".join(f"[{fmt_number(lo)}, {fmt_number(hi)}]"
                      for lo, hi in zip(cell["lower"], cell["upper"], strict=True))


def _speed_map_context(result: PlanResult) -> dict[str, Any] | None:
    """The ``speed_map`` block of the plan with each stretch's cell box and R(K)."""
    smap = result.speed_map
    if smap is None:
        return None
    cells = {c["index"]: c for c in smap["cells"]}
    pieces = [dict(r, box=_box(cells.get(r["cell"])),
                   radius=cells[r["cell"]]["radius"] if r["cell"] in cells else None)
              for r in smap["pieces"]]
    return dict(smap, pieces=pieces)


def plan_section(result: PlanResult) -> str:
    """The ``## Plan`` section (template ``plan_section.md.j2``): duration, the speed
    bound v_max and what it rests on (with a speed map, the bound of every stretch of
    the path and its cell), the proven ||qdot|| bound, the D' margin, the torques and
    whether the trajectory is verified, then the figures."""
    return render("plan_section.md.j2", p=result, smap=_speed_map_context(result),
                  torque_max=[float(x) for x in result.torque_max],
                  torque_upper=[float(x) for x in result.torque_upper],
                  torque_limit=[float(x) for x in result.torque_limit])
