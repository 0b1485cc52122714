"""The Markdown report of a serial-robot certificate (``report.md`` of ``robocert certify``).

:func:`render_serial_report` renders ``templates/serial_certificate.md.j2`` from a
:class:`~robocert.certifier.serial_certificate.SerialCertificate`: classes and their
witnesses, the bounds table with each bound's argument, candidates and branch-and-bound
summary, what the bounds mean for control, how the numbers were obtained, the plots and,
when the robot is one of the seed's cases (:mod:`robocert.report.seeds`), the numbers the
seed prints beside ours.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robocert.certifier.serial_certificate import SerialCertificate
from robocert.report.render import fmt_number, render
from robocert.report.seeds import SeedValue, matching_cases, values_for

__all__ = ["render_serial_report", "report_context", "seed_rows", "seed_value"]

# Report numbers have 6 significant digits, percentages 3 (as in the certificate's notes).
_DIGITS = 6


def _rounded(values: Any, decimals: int) -> str:
    """A list of numbers rounded to ``decimals`` (the form the report prints lists in)."""
    return str(np.round(np.asarray(values, dtype=float), decimals).tolist())


def _witness_view(w: dict[str, Any] | None) -> dict[str, Any] | None:
    if not w:
        return None
    return {"joints": str(w["joints"]), "q": _rounded(w["q"], 4),
            "qdot": str(w["qdot"]) if "qdot" in w else None, "quantity": w["quantity"],
            "value": fmt_number(w["value"], _DIGITS), "threshold": fmt_number(
                float(w["threshold"]), _DIGITS), "explanation": w["explanation"]}


def _end(b: dict[str, Any]) -> str:
    if b.get("lower") is not None:
        return f"lower {fmt_number(b['lower'], _DIGITS)}"
    if b.get("upper") is not None:
        return f"upper {fmt_number(b['upper'], _DIGITS)}"
    return "-"


def _bound_view(name: str, b: dict[str, Any]) -> dict[str, Any]:
    det = b.get("details", {})
    gap = b.get("gap")
    cands = det.get("proven_candidates")
    bnb = det.get("branch_and_bound")
    chris = None
    if "gamma_from_christoffel_maxima" in det:
        chris = {"status": det["christoffel_maxima_status"],
                 "value": fmt_number(det["gamma_from_christoffel_maxima"], _DIGITS)}
    return {
        "name": name, "value": fmt_number(b.get("value"), _DIGITS),
        "proven": fmt_number(b.get("proven")), "end": _end(b), "scope": b.get("scope"),
        "attained": fmt_number(b.get("attained"), _DIGITS),
        "gap": fmt_number(gap, _DIGITS), "formula": fmt_number(b.get("formula"), _DIGITS),
        "method": b["method"], "status": b.get("status", ""),
        "witness": _rounded(b["witness"], 5) if b.get("witness") is not None else None,
        "qdot": _rounded(det["witness_qdot"], 5) if "witness_qdot" in det else None,
        "limits": str(b["limits"]) if b.get("limits") else None,
        "candidates": [(k, fmt_number(float(v), _DIGITS)) for k, v in cands.items()]
        if cands else None,
        "value_from": det.get("value_from") or None,
        "value_from_method": det["candidate_methods"][det["value_from"]]
        if det.get("value_from") else None,
        "gap_percent": fmt_number(100 * gap, 3) if gap is not None else None,
        "bnb": None if not bnb else {
            "bound": fmt_number(bnb["bound"], _DIGITS),
            "attained": fmt_number(bnb["attained"], _DIGITS),
            "gap_percent": fmt_number(100 * bnb["gap"], 3), "status": bnb["status"],
            "boxes": bnb["boxes_processed"]},
        "christoffel": chris,
    }


def _tightness(bounds: dict[str, Any]) -> dict[str, str] | None:
    """How far b of Lemma 3.5 lies above the largest ||dg/dq|| found."""
    beta = bounds.get("beta", {})
    if beta.get("formula") is None or not beta.get("attained"):
        return None
    return {"formula": fmt_number(beta["formula"], _DIGITS),
            "percent": fmt_number(100 * (beta["formula"] / beta["attained"] - 1), 3),
            "attained": fmt_number(beta["attained"], _DIGITS),
            "witness": _rounded(beta["witness"], 4)}


def _at(doc: Any, path: str) -> Any:
    for part in path.split("."):
        if not isinstance(doc, dict) or part not in doc:
            return None
        doc = doc[part]
    return doc


def _ours(value: Any, unit: str) -> str:
    """Our number at a seed row's path, in the row's unit (angles stored in radians)."""
    if value is None:
        return "-"
    if unit == "deg":
        value = np.degrees(np.asarray(value, dtype=float)).tolist()
    if isinstance(value, list):  # + 0.0: no "-0.0" beside a printed 0
        return str((np.round(np.asarray(value, dtype=float), 2 if unit == "deg" else 4)
                    + 0.0).tolist())
    if isinstance(value, float):
        value = 0.0 if value == 0 else value
        return fmt_number(value, _DIGITS) if math.isfinite(value) else str(value)
    return fmt_number(value)


def _cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell (``|`` escaped)."""
    return text.replace("|", "\\|")


def _printed(value: Any) -> str:
    if isinstance(value, bool):
        return fmt_number(value)
    return str(value)


def seed_rows(cert: dict[str, Any], robot: str) -> list[dict[str, str]]:
    """The seed's printed numbers for this certificate, each beside ours.

    A value of a matching case (:func:`robocert.report.seeds.matching_cases`) whose key is
    ``<case>:<dotted path>`` is joined to the number at that path of ``cert`` (the
    certificate's ``to_dict()``).
    """
    rows = []
    for case in matching_cases(cert, robot):
        for v in values_for(case.id):
            _, sep, path = v.key.partition(":")
            if not sep:
                continue
            rows.append({"quantity": _cell(v.quantity), "seed": _cell(v.seed),
                         "section": _cell(v.section), "equation": _cell(v.equation),
                         "printed": _cell(_printed(v.printed)), "unit": _cell(v.unit),
                         "ours": _ours(_at(cert, path), v.unit),
                         "explanation": _cell(v.explanation)})
    return rows


def seed_value(cert: dict[str, Any], robot: str, path: str) -> SeedValue | None:
    """The seed's printed value for the number at ``path`` of ``cert`` (a certificate's
    ``to_dict()``), when the robot is one of the seed's cases; else None."""
    for case in matching_cases(cert, robot):
        for v in values_for(case.id):
            if v.key == f"{case.id}:{path}":
                return v
    return None


def report_context(cert: SerialCertificate, plots: dict[str, str] | None = None
                   ) -> dict[str, Any]:
    """What the template needs: the certificate's numbers, formatted."""
    data = cert.to_dict()
    cl = data["classes"]
    ctrl = data["control"]
    return {
        "robot": cert.robot, "robot_file": cert.robot_file, "n": cert.n,
        "joint_types": cert.joint_types,
        "bd": fmt_number(cl["BD"]), "bgj": fmt_number(cl["BGJ"]), "method": cl["method"],
        "witnesses": [(key[:-8], _witness_view(cl.get(key)))
                      for key in ("BD_witness", "BGJ_witness") if cl.get(key)],
        "bounds": [_bound_view(name, b) for name, b in data["bounds"].items()],
        "tightness": _tightness(data["bounds"]),
        "seeds": seed_rows(data, cert.robot),
        "pd": {"kp_min": fmt_number(ctrl["pd_gravity_compensation"]["kp_min"], _DIGITS),
               "global": ctrl["pd_gravity_compensation"]["global"]},
        "tomei_global": ctrl["tomei_adaptive_pd"]["global"],
        "sigma_margin_percent": fmt_number(100 * cert.options.sigma_margin, _DIGITS),
        "verify_samples": cert.options.verify_samples,
        "plots": list((plots or {}).items()),
    }


def render_serial_report(cert: SerialCertificate, plots: dict[str, str] | None = None) -> str:
    """``report.md`` of a serial certificate (``plots``: PNG file name by bound)."""
    return render("serial_certificate.md.j2", **report_context(cert, plots))
