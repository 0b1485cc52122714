"""The ``## Simulation`` section of report.md, from a verification result.

:func:`simulation_section` renders ``templates/simulation_section.md.j2`` from a
:class:`robocert.certifier.verification.Verification`; :func:`guarantee_status`
says where the run stands with respect to the controller's certified condition.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robocert.certifier.controllers import NOT_EXACT_MODEL
from robocert.certifier.verification_result import POST_RUN_SPEED, Verification
from robocert.report.render import render

__all__ = ["simulation_section", "guarantee_status", "format_values"]


def format_values(x: Any, scale: float = 1.0, digits: int = 4) -> str:
    """A number or a vector with ``digits`` significant digits, times ``scale``.

    None is "-"; a diagonal matrix is written as its diagonal; a vector of more than one
    entry in parentheses.
    """
    if x is None:
        return "-"
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 2 and np.allclose(arr, np.diag(np.diag(arr))):
        arr = np.diag(arr)
    arr = np.atleast_1d(arr).ravel() * scale
    txt = ", ".join(f"{v:.{digits}g}" for v in arr)
    return txt if arr.size == 1 else f"({txt})"


def guarantee_status(v: Verification) -> str:
    """Where the run stands with respect to the controller's certified condition."""
    post = v.checks.get(POST_RUN_SPEED)
    if post is not None and not post.holds:
        return ("OUTSIDE the guarantee: the simulated ||qdot|| exceeded r / T_i (eq. 5.23, "
                "post-run check)")
    failed = [k for k, c in v.checks.items() if c.kind == "guarantee" and not c.holds]
    within = v.within_guarantee
    if within:
        return "within the guarantee"
    if failed:
        return f"OUTSIDE the guarantee: {', '.join(failed)} failed"
    if within is False:
        return "OUTSIDE the guarantee (override)"
    if not v.guarantee.proven:
        return "not certified: the bound the condition uses is not proven"
    if v.guarantee.note.startswith(NOT_EXACT_MODEL):
        return v.guarantee.note.split(". ", 1)[0]
    return "no certified condition checked"


def simulation_section(v: Verification, pngs: list[str], degrees: bool = True) -> str:
    """The ``## Simulation`` section of report.md (angles in degrees unless ``degrees`` is
    False), with the figures ``pngs`` (file names beside the report)."""
    scale, unit = (180.0 / math.pi, "deg") if degrees else (1.0, "rad")
    checks = list(v.checks.items())
    return render("simulation_section.md.j2", v=v, m=v.metrics,
                  status=guarantee_status(v), pngs=list(pngs), scale=scale, unit=unit,
                  fmt=format_values,
                  spec_checks=[(k, c) for k, c in checks if c.kind != "guarantee"],
                  guarantee_checks=[(k, c, _unit_of(k)) for k, c in checks
                                    if c.kind == "guarantee"])


def _unit_of(check: str) -> str:
    """The unit a guarantee check's numbers are in (D' margins in rad, speeds in rad/s)."""
    return "rad" if "D'" in check else "rad/s"
