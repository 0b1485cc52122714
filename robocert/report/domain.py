"""The report section of a domain certificate (Theorems 5.1-5.2), and its seed comparison.

:func:`report_section` renders ``templates/domain_section.md.j2`` from a
:class:`robocert.certifier.domain.DomainCertificate`: the steps of section 5.5 with our
numbers. When the certificate is a seed's case of ``seeds.toml`` (the RPDR box of
section 5.7 of the Gunawardana thesis, :func:`robocert.report.seeds.matching_cases`),
the seed's printed numbers join the table and ``templates/domain_seed.md.j2`` lists
each of them with the seed's own numbers run through its equations
(:func:`seed_consistency`, with :func:`robocert.certifier.domain.radii` and
:func:`robocert.certifier.domain.iterations`), ours, and our explanation. When the
certificate carries a speed map (``[domain] cells``), ``templates/domain_speed_map.md.j2``
follows the section (:func:`speed_map_section`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robocert.certifier.domain import DomainCertificate, iterations, radii
from robocert.certifier.domain_spec import file_units
from robocert.report.render import render
from robocert.report.seeds import SeedCase, SeedValue, matching_cases, values_for

__all__ = ["report", "report_section", "seed_case", "seed_values", "seed_consistency",
           "seed_comparison", "speed_map_section"]

#: The printed values a seed case of the domain certificate must give (key suffixes).
SEED_KEYS = ("c1", "B", "c2", "r_prime", "r", "Ti_max", "f_i_min", "m_bound", "m",
             "Ti_experiment")
#: Seconds per unit of a printed period.
_SECONDS = {"s": 1.0, "ms": 1e-3}


def _short(value: SeedValue) -> str:
    return value.key.rsplit(".", 1)[-1]


def seed_values(case: str) -> dict[str, SeedValue]:
    """The printed values of a seed case by key suffix (``"c1"``, ``"r_prime"``, ...)."""
    return {_short(v): v for v in values_for(case)}


def seed_case(cert: DomainCertificate) -> SeedCase | None:
    """The seed case of ``seeds.toml`` that ``cert`` is (robot and settings), if any, among
    those that print every value the domain report compares (:data:`SEED_KEYS`)."""
    data = cert.to_dict()
    for case in matching_cases(data, cert.robot):
        if set(SEED_KEYS) <= set(seed_values(case.id)):
            return case
    return None


def _si(value: SeedValue) -> float:
    return float(value.printed) * _SECONDS.get(value.unit, 1.0)


def seed_consistency(case: SeedCase) -> dict[str, float]:
    """The seed's own printed numbers run through eqs. 5.16, 5.19, 5.23, 5.24 and 5.17.

    Inputs: the printed c1, c2, r and B, and zeta1, e, ||qdot||max of the case's
    settings. Returns r' (eq. 5.16), r (eq. 5.19), zeta1 / c1^2, Ti = r / ||qdot||max
    (eq. 5.23, with the printed r), 1 / Ti, the bound and m of eq. 5.24 (with the printed
    r) and ||B|| of the printed B (eq. 5.17).
    """
    s = seed_values(case.id)
    zeta1, e, qdot_max = (float(case.when[k]) for k in ("zeta1", "e", "qdot_max"))
    c1, c2, r = float(s["c1"].printed), float(s["c2"].printed), _si(s["r"])
    r_prime, _, r_eq = radii(c1, c2, zeta1)
    m, m_bound = iterations(c1, r, zeta1, e)
    return {"r_prime_516": r_prime, "r_519": r_eq, "r_prime_if_c1_squared": zeta1 / c1 ** 2,
            "Ti_523": r / qdot_max, "f_i_523": qdot_max / r, "m_bound_524": m_bound,
            "m_524": m, "B_norm": float(np.linalg.norm(np.array(s["B"].printed, float), 2))}


def _entry(label: str, value: Any, fmt: str, unit: str = "", sep: str = " = ") -> dict[str, Any]:
    """One number of a comparison item: ``label``, ``sep``, ``value`` (as ``fmt``), ``unit``."""
    return {"label": label, "value": value, "fmt": fmt, "unit": unit, "sep": sep}


def seed_comparison(cert: DomainCertificate, case: SeedCase) -> list[dict[str, Any]]:
    """One item per printed value of ``case`` (file order): the value, what the seed's
    own numbers give through its equation (``seed_own``), ours, and our explanation."""
    chk = seed_consistency(case)
    s = seed_values(case.id)
    exp = _si(s["Ti_experiment"])
    qd = float(case.when["qdot_max"])
    w = cert.c1.witness
    own: dict[str, list[dict[str, Any]]] = {
        "c2": [_entry("||B|| of the printed b_ij", chk["B_norm"], "%.3f")],
        "r_prime": [_entry("eq. 5.16 with the printed c1, c2", chk["r_prime_516"], "%.4f",
                           " rad"),
                    _entry("zeta1 / c1^2", chk["r_prime_if_c1_squared"], "%.4f", " rad")],
        "r": [_entry("eq. 5.19 with the printed c1, c2", chk["r_519"], "%.5f", " rad")],
        "Ti_max": [_entry(f"printed r / {qd:g} rad/s", 1e3 * chk["Ti_523"], "%.3f", " ms")],
        "f_i_min": [_entry(f"{qd:g} rad/s / printed r", chk["f_i_523"], "%.1f", " Hz")],
        "m_bound": [_entry("eq. 5.24 with the printed c1, r", chk["m_bound_524"], "%.2f")],
        "m": [_entry("eq. 5.24 with the printed c1, r", chk["m_524"], "%d")],
    }
    a_c = cert.c1.attained
    ours: dict[str, list[dict[str, Any]]] = {
        "c1": ([_entry("maximum on the manifold in D'", a_c, "%.4f")]
               + ([_entry("at q' (deg)", np.round(np.degrees(w), 3).tolist(), "%s")]
                  if w is not None else [])
               + ([_entry("near the centre of D', at q' (deg)",
                          np.round(np.degrees(cert.centre["q"]), 3).tolist(), "%s"),
                   _entry("||psi_q'^-1|| there", cert.centre["inv_norm"], "%.4f")]
                  if "q" in cert.centre else [])),
        "B": [_entry("b_ij over D'", np.round(cert.B_domain, 2).tolist(), "%s")],
        "c2": [_entry("over D'", cert.c2_domain.value, "%.4g")],
        "r_prime": [_entry("r'", cert.r_prime, "%.4g", " rad")],
        "r": [_entry("r", cert.r, "%.4g", " rad")],
        "Ti_max": [_entry("Ti_max", 1e3 * cert.Ti_max, "%.4g", " ms")],
        "f_i_min": [_entry("f_i", cert.f_i_min, "%.4g", " Hz")],
        "m_bound": [_entry("bound", cert.m_bound, "%.3f")],
        "m": [_entry("m", cert.m, "%d")],
        "Ti_experiment": [
            _entry("Theorem 5.2", "covers it" if exp <= cert.Ti_max else "does NOT cover it",
                   "%s", sep=" "),
            _entry("Ti_max", 1e3 * cert.Ti_max, "%.3f", f" ms at ||qdot|| <= {cert.qdot_max:g}"
                   " rad/s"),
            _entry("f_i", cert.f_i_min, "%.0f", " Hz", sep=" >= "),
            _entry(f"at Ti = {1e3 * exp:g} ms the theorem covers ||qdot||", cert.r / exp, "%.2f",
                   " rad/s", sep=" <= ")],
    }
    return [{"value": v, "seed_own": own.get(k, []), "ours": ours.get(k, [])}
            for k, v in s.items()]


def _context(cert: DomainCertificate, png_name: str | None) -> dict[str, Any]:
    rev = cert.revolute if cert.revolute is not None else np.ones(cert.domain.lower.size, bool)
    lo, hi = file_units(cert.domain.lower, rev), file_units(cert.domain.upper, rev)
    w = cert.c1.witness
    case = seed_case(cert)
    return {
        "cert": cert, "box": list(zip(lo.tolist(), hi.tolist(), strict=True)),
        "witness": None if w is None else file_units(np.asarray(w, float), rev).tolist(),
        "b_used": np.round(cert.B, 4).tolist(), "b_domain": np.round(cert.B_domain, 4).tolist(),
        "case": case, "seed": seed_values(case.id) if case else None,
        "comparison": seed_comparison(cert, case) if case else None, "png_name": png_name,
    }


def _num(v: float | None, digits: int = 4) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def _speed_map_context(cert: DomainCertificate) -> dict[str, Any]:
    smap = cert.speed_map
    assert smap is not None
    rev = (smap.revolute if smap.revolute is not None
           else np.ones(smap.domain.lower.size, bool))[:smap.n]
    rows = []
    for k, c in enumerate(smap.cells):
        lo, hi = file_units(c.lower, rev), file_units(c.upper, rev)
        box = " x ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(lo, hi, strict=True))
        rs = c.restart.get("r") if c.proven and c.restart.get("valid") else None
        rows.append({"index": k + 1, "box": box, "c1": _num(c.c1, 5), "c2": _num(c.c2),
                     "r_prime": _num(c.r_prime) if c.proven else "-",
                     "r": _num(c.r) if c.proven else "0", "m": c.m if c.m is not None else "-",
                     "rs": _num(rs), "ms": c.restart.get("m", "-") if rs is not None else "-",
                     "speed": _num(smap.radius(k, smap.realtime_restarts) / smap.Ti),
                     "proven": "inherited" if c.inherited else ("yes" if c.proven else "NO")})
    radii_ = [smap.radius(k) for k in range(len(smap.cells))]
    rs_ = [smap.radius(k, True) for k in range(len(smap.cells))]
    spec = smap.cells_spec
    cells_text = ("adaptive" if isinstance(spec, str)
                  else " x ".join(str(v) for v in spec) + " grid")
    units = ", ".join("deg" if r else "m" for r in rev)
    used = rs_ if smap.realtime_restarts else radii_
    return {"smap": smap, "rows": rows, "cells_text": cells_text, "units": units,
            "r_min": min(radii_), "r_max": max(radii_),
            "rs_min": min(rs_) if smap.realtime_restarts else None,
            "rs_max": max(rs_) if smap.realtime_restarts else None,
            "m_max": smap.m_max(), "ms_max": smap.m_max(True)
            if smap.realtime_restarts else None,
            "speed_min": min(used) / smap.Ti, "speed_max": max(used) / smap.Ti,
            "speed_label": "R*(K) / Ti" if smap.realtime_restarts else "R(K) / Ti"}


def speed_map_section(cert: DomainCertificate) -> str:
    """Markdown subsection of the certified speed map ("" when the certificate has none)."""
    if cert.speed_map is None:
        return ""
    return render("domain_speed_map.md.j2", **_speed_map_context(cert))


def report_section(cert: DomainCertificate, png_name: str | None = None) -> str:
    """Markdown section: the steps of section 5.5 with our numbers (and the seed's when the
    certificate is a seed's case); ``png_name`` links the manifold figure. The speed map
    follows when the certificate has one."""
    return render("domain_section.md.j2", **_context(cert, png_name)) + speed_map_section(cert)


def report(cert: DomainCertificate, task_source: str, png_name: str | None = None) -> str:
    """report.md of ``robocert certify`` for a closed chain: title, task, the section (and
    the speed map when the certificate has one)."""
    return (render("domain_report.md.j2", task_source=task_source, **_context(cert, png_name))
            + speed_map_section(cert))
