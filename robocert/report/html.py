"""report.html of ``robocert run``: one self-contained page, and the run's five-line summary.

:func:`render_report` renders ``templates/report.html.j2`` (Jinja2 with HTML
autoescaping on) from the stage results read back from an output folder
(:class:`ReportInputs`: the dicts of certificate.json, plan.json and
simulation.json, the robot file's parameters and the figure files' bytes).
Figures are embedded as ``data:`` URIs (PNG) or inline ``<svg>``; the CSS is
inline and the page loads nothing, so it reads the same offline.

The page shows a verdict table first (:func:`verdict_rows`), then the robot's
parameter table, the certificate (serial: classes and each bound with its
proof status; closed chain: the domain certificate), the plan (||qdot||
against its bound, torques), the simulation with its verdict and, where a
result is a seed's case (:mod:`robocert.report.seeds`), the seed's printed
numbers beside ours. :func:`summary_lines` gives the same verdicts as five
lines of text for the terminal.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robocert.report.render import fmt_number, render, render_html

__all__ = ["ReportInputs", "render_report", "summary_lines", "verdict_rows", "robot_tables",
           "bound_rows", "seed_rows_html", "figure_views"]

#: Significant digits of the report's numbers.
DIGITS = 6
#: Bounds of a serial certificate, in the order they are shown.
SERIAL_BOUNDS = ("sigma1", "sigma2", "gamma", "beta", "c4")


@dataclass
class ReportInputs:
    """What the report shows, as read back from an output folder.

    Attributes:
        certificate, plan, simulation: the stage files' JSON objects (None: not run).
        figures: figure file name -> bytes (PNG or SVG), in the order shown.
        robot_file: the robot description file, when known.
        robot_params: that file's TOML content (None: not a TOML file or unknown).
        task: the task file the results were computed for, when known.
    """

    certificate: dict[str, Any] | None = None
    plan: dict[str, Any] | None = None
    simulation: dict[str, Any] | None = None
    figures: dict[str, bytes] = field(default_factory=dict)
    robot_file: str | None = None
    robot_params: dict[str, Any] | None = None
    task: str | None = None

    @property
    def robot_name(self) -> str:
        """The robot's name from the results, else from its file."""
        for doc in (self.certificate, self.plan):
            if doc and isinstance(doc.get("robot"), str):
                return str(doc["robot"])
        if self.robot_params and isinstance(self.robot_params.get("name"), str):
            return str(self.robot_params["name"])
        return self.robot_file.rsplit("/", 1)[-1] if self.robot_file else "robot"

    @property
    def is_domain(self) -> bool:
        """The certificate is a closed chain's domain certificate."""
        return bool(self.certificate) and "c1" in (self.certificate or {})


def _num(x: Any, digits: int = DIGITS) -> str:
    if isinstance(x, list):
        return "[" + ", ".join(_num(v, digits) for v in x) + "]"
    if isinstance(x, float) and x == 0.0:
        x = 0.0
    return fmt_number(x, digits)


def _proof(proven: bool) -> str:
    return "proven" if proven else "NOT PROVEN"


def _yes(x: Any) -> str:
    return {True: "yes", False: "no", None: "-"}.get(x, str(x))


# ------------------------------------------------------------------------------ robot


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """Scalars and lists of scalars of ``d`` (nested tables as dotted keys), as text."""
    out: dict[str, str] = {}
    for key, val in d.items():
        name = f"{prefix}{key}"
        if isinstance(val, dict):
            out.update(_flat(val, f"{name}."))
        elif isinstance(val, list) and val and all(isinstance(v, dict) for v in val):
            continue
        else:
            out[name] = _num(val) if isinstance(val, int | float | list) else str(val)
    return out


def robot_tables(params: dict[str, Any] | None) -> tuple[list[tuple[str, str]],
                                                           list[dict[str, Any]]]:
    """The robot file as (properties, tables): top-level settings as (key, value) rows and
    one table per array of tables (``link``, ``chain.link``, ``closure``...), its columns
    the union of the keys, an array nested in another naming its parent's ``name``."""
    if not params:
        return [], []
    tables: dict[str, dict[str, Any]] = {}

    def collect(title: str, items: list[dict[str, Any]], parent: tuple[str, str] | None) -> None:
        table = tables.setdefault(title, {"title": title, "columns": [], "rows": []})
        for i, item in enumerate(items):
            row = ({parent[0]: parent[1]} if parent else {}) | _flat(item)
            for col in row:
                if col not in table["columns"]:
                    table["columns"].append(col)
            table["rows"].append(row)
            for key, val in item.items():
                if isinstance(val, list) and val and all(isinstance(v, dict) for v in val):
                    label = str(item.get("name", i + 1))
                    collect(f"{title}.{key}", val, (title, label))

    for key, val in params.items():
        if isinstance(val, list) and val and all(isinstance(v, dict) for v in val):
            collect(key, val, None)
    props = list(_flat(params).items())
    views = [{"title": t["title"], "columns": t["columns"],
              "rows": [[row.get(c, "") for c in t["columns"]] for row in t["rows"]]}
             for t in tables.values()]
    return props, views


# ------------------------------------------------------------------------ certificates


def _bound_row(name: str, b: dict[str, Any]) -> dict[str, Any]:
    """One bound: value, proof status, proven end, attained, gap, scope, method."""
    value = b.get("value")
    proven = bool(b.get("proven")) and value is not None
    end = "-"
    if b.get("lower") is not None:
        end = f"lower {_num(b['lower'])}"
    elif b.get("upper") is not None:
        end = f"upper {_num(b['upper'])}"
    gap = b.get("gap")
    return {"name": name, "value": _num(value), "proven": proven,
            "status_text": "proven" if proven else (
                "not computed" if value is None else "NOT PROVEN"),
            "end": end, "attained": _num(b.get("attained")),
            "gap": "-" if gap is None else f"{_num(100 * float(gap), 3)} %",
            "scope": b.get("scope") or "-", "method": b.get("method") or b.get("status") or "-",
            "status": b.get("status") or "", "formula": _num(b.get("formula"))}


def bound_rows(cert: dict[str, Any]) -> list[dict[str, Any]]:
    """The bounds of a certificate (serial: ``bounds``; domain: c1 and c2) as table rows."""
    if "c1" in cert:
        return [_bound_row(k, cert[k]) for k in ("c1", "c2") if isinstance(cert.get(k), dict)]
    bounds = cert.get("bounds") or {}
    names = [k for k in SERIAL_BOUNDS if k in bounds] + [k for k in bounds
                                                          if k not in SERIAL_BOUNDS]
    return [_bound_row(k, bounds[k]) for k in names if isinstance(bounds[k], dict)]


def _serial_view(cert: dict[str, Any]) -> dict[str, Any]:
    cl = cert.get("classes") or {}
    ctrl = cert.get("control") or {}
    pd = ctrl.get("pd_gravity_compensation") or {}
    witnesses = []
    for key in ("BD_witness", "BGJ_witness"):
        w = cl.get(key)
        if isinstance(w, dict):
            witnesses.append({"cls": key[:-8], "joints": str(w.get("joints")),
                              "q": _num(w.get("q"), 4), "quantity": w.get("quantity", ""),
                              "value": _num(w.get("value")),
                              "threshold": _num(w.get("threshold")),
                              "explanation": w.get("explanation", "")})
    return {"n": cert.get("n"), "joint_types": cert.get("joint_types", ""),
            "bd": _yes(cl.get("BD")), "bgj": _yes(cl.get("BGJ")),
            "method": cl.get("method", ""), "witnesses": witnesses,
            "kp_min": _num(pd.get("kp_min")), "pd_global": _yes(pd.get("global")),
            "pd_condition": pd.get("condition", ""),
            "tomei_global": _yes((ctrl.get("tomei_adaptive_pd") or {}).get("global"))}


def _domain_view(cert: dict[str, Any]) -> dict[str, Any]:
    dom = cert.get("domain") or {}
    lo, hi = dom.get("lower_file_units") or [], dom.get("upper_file_units") or []
    rs = cert.get("restart") or {}
    keys = (("zeta1", "zeta1 (eq. 5.3)", ""), ("zeta2", "zeta2", ""),
            ("r_prime", "r' (eq. 5.16)", "rad"), ("r", "r (eq. 5.19)", "rad"),
            ("qdot_max", "||qdot||max", "rad/s"), ("Ti_max", "Ti_max (eq. 5.23)", "s"),
            ("f_i_min", "f_i min", "Hz"), ("e", "e (tolerance)", "rad"),
            ("m", "m (iterations, eq. 5.24)", ""), ("m_bound", "bound of eq. 5.24", ""))
    return {"box": [(i + 1, _num(a), _num(b)) for i, (a, b) in enumerate(zip(lo, hi,
                                                                             strict=False))],
            "numbers": [(label, _num(cert.get(k)), unit) for k, label, unit in keys
                        if k in cert],
            "proven": bool(cert.get("proven")),
            "restart": [(k, _num(v)) for k, v in rs.items()] if rs else [],
            "restart_valid": rs.get("valid"), "notes": list(cert.get("notes") or [])}


# -------------------------------------------------------------------------- plan, run


def _speed_map_view(block: Any) -> dict[str, Any] | None:
    """A map plan's stretches: each one's proven max ||qdot|| against its own bound
    (plan.json ``speed_map.pieces``; a null bound is none), and whether all are within."""
    pieces = block.get("pieces") if isinstance(block, dict) else None
    if not isinstance(pieces, list) or not pieces:
        return None
    rows, below = [], True
    for p in pieces:
        bound, qmax = p.get("v_bound"), p.get("qdot_norm_max")
        ok = qmax is not None and (bound is None or float(qmax) <= float(bound))
        below = below and ok
        rows.append((p.get("leg"), _num(p.get("t_start"), 4), _num(p.get("t_end"), 4),
                     p.get("cell"), _num(qmax), _num(bound), "yes" if ok else "NO"))
    return {"below": below, "rows": rows, "n": len(pieces),
            "v_min": _num(block.get("v_max_min")), "v_max": _num(block.get("v_max_max")),
            "m": _num(block.get("m"))}


def _plan_view(plan: dict[str, Any]) -> dict[str, Any]:
    vmax, qmax = plan.get("v_max"), plan.get("qdot_norm_max")
    smap = _speed_map_view(plan.get("speed_map"))
    below = None if vmax is None or qmax is None else float(qmax) <= float(vmax)
    if smap is not None:        # a path-dependent bound: compared stretch by stretch
        below = smap["below"]
    rows = [("path", str(plan.get("path")), ""), ("mode", str(plan.get("mode")), ""),
            ("duration", _num(plan.get("duration")), "s"),
            ("v_max" + (f" ({plan['v_max_from']})" if plan.get("v_max_from") else ""),
             _num(vmax), "rad/s"),
            ("v_max proven", _yes(plan.get("v_max_proven")), ""),
            ("max ||qdot|| (proven bound over continuous time)", _num(qmax), "rad/s"),
            ("max ||qdot|| attained (samples)", _num(plan.get("qdot_norm_attained")), "rad/s"),
            ("D' margin (min)", _num(plan.get("domain_margin_min")), "rad"),
            ("D' margin proven", _yes(plan.get("domain_margin_proven")), ""),
            ("verified", _yes(plan.get("verified")), "")]
    tmax = plan.get("torque_max") or []
    tup, tlim = plan.get("torque_upper") or [], plan.get("torque_limit") or []
    torques = [(j + 1, _num(t), _num(tup[j]) if j < len(tup) else "-",
                _num(tlim[j]) if j < len(tlim) else "-") for j, t in enumerate(tmax)]
    return {"rows": rows, "below": below, "qmax": _num(qmax), "vmax": _num(vmax),
            "torques": torques, "torque_upper_proven": _yes(plan.get("torque_upper_proven")),
            "notes": list(plan.get("notes") or []), "verified": plan.get("verified"),
            "speed_map": smap}


def _guarantee_text(sim: dict[str, Any]) -> str:
    from robocert.certifier.verification_result import Verification
    from robocert.errors import RobocertError
    from robocert.report.simulation import guarantee_status

    try:
        return guarantee_status(Verification.from_dict(sim))
    except (RobocertError, KeyError, TypeError, ValueError):
        return {True: "within the guarantee", False: "OUTSIDE the guarantee",
                None: "not certified"}[sim.get("within_guarantee")]


def _gains(gains: Any) -> list[tuple[str, str]]:
    out = []
    for k, v in (gains or {}).items():
        arr = np.asarray(v, dtype=float) if isinstance(v, list | int | float) else None
        if arr is not None and arr.ndim == 2 and np.allclose(arr, np.diag(np.diag(arr))):
            out.append((k, "diag " + _num(np.diag(arr).tolist())))
        else:
            out.append((k, _num(v) if arr is not None else str(v)))
    return out


def _simulation_view(sim: dict[str, Any]) -> dict[str, Any]:
    checks = [{"name": k, "value": _num(c.get("value")), "limit": _num(c.get("limit")),
               "holds": c.get("holds")} for k, c in (sim.get("checks") or {}).items()
              if isinstance(c, dict)]
    g = sim.get("guarantee") or {}
    keys = (("max_tracking_error", "max tracking error"), ("rms_tracking_error", "rms "
            "tracking error"), ("settling_time", "settling time (s)"),
            ("steady_state_error", "steady-state error"), ("torque_peak", "torque peak (N m)"),
            ("max_sigma_error_before", "sigma error before the iterations (rad)"),
            ("max_sigma_error_after", "sigma error after the iterations (rad)"),
            ("f_s", "f_s (Hz)"), ("T_i", "T_i (s)"), ("m", "m"), ("t_end", "t_end (s)"))
    return {"title": sim.get("title", ""), "controller": sim.get("controller", ""),
            "verdict": sim.get("verdict", "-"), "gains": _gains(sim.get("gains")),
            "checks": checks, "status": _guarantee_text(sim),
            "within": sim.get("within_guarantee"),
            "guarantee": {"condition": g.get("condition", ""), "holds": g.get("holds"),
                          "proven": g.get("proven"), "note": g.get("note", ""),
                          "quantities": [(k, _num(v)) for k, v in
                                         (g.get("values") or {}).items()]},
            "numbers": [(label, _num(sim.get(k))) for k, label in keys if k in sim],
            "integrator": sim.get("integrator", ""), "seed_note": sim.get("seed_note", ""),
            "diverged": sim.get("diverged")}


# ------------------------------------------------------------------------------ seeds


def seed_rows_html(cert: dict[str, Any] | None) -> tuple[str, list[dict[str, str]]]:
    """(description, rows) of the seed's printed numbers beside ours, when the certificate
    is a seed's case (:func:`robocert.report.seeds.matching_cases`); ("", []) otherwise."""
    if not cert or not isinstance(cert.get("robot"), str):
        return "", []
    if "c1" in cert:
        return _domain_seed_rows(cert)
    from robocert.report.seeds import matching_cases
    from robocert.report.serial import seed_rows

    rows = [{k: str(v).replace("\\|", "|") for k, v in row.items()}
            for row in seed_rows(cert, cert["robot"])]
    cases = matching_cases(cert, cert["robot"])
    text = cases[0].description or cases[0].robot if cases and rows else ""
    return text, [{"quantity": r["quantity"], "where": _where(r["seed"], r["section"],
                   r["equation"]), "printed": r["printed"], "unit": r["unit"] or "-",
                   "ours": r["ours"], "seed_own": "", "explanation": r["explanation"]}
                  for r in rows]


def _where(seed: str, section: str, equation: str) -> str:
    return f"{seed}, section {section}" + (f", {equation}" if equation else "")


def _entries(items: list[dict[str, Any]]) -> str:
    return "; ".join(f"{e['label']}{e['sep']}{e['fmt'] % (e['value'],)}{e['unit']}"
                     for e in items)


def _domain_seed_rows(cert: dict[str, Any]) -> tuple[str, list[dict[str, str]]]:
    from robocert.certifier.domain_certificate import DomainCertificate
    from robocert.errors import RobocertError
    from robocert.report.domain import seed_case, seed_comparison

    try:
        obj = DomainCertificate.from_dict(cert)
        case = seed_case(obj)
        items = seed_comparison(obj, case) if case else []
    except (RobocertError, KeyError, TypeError, ValueError):
        return "", []
    if case is None:
        return "", []
    rows = []
    for item in items:
        v = item["value"]
        eq = f"eq. {v.equation}" if v.equation[:1].isdigit() else v.equation
        rows.append({"quantity": v.quantity, "where": _where(v.seed, v.section, eq),
                     "printed": _num(v.printed, 4), "unit": v.unit or "-",
                     "ours": _entries(item["ours"]), "seed_own": _entries(item["seed_own"]),
                     "explanation": v.explanation})
    return case.description, rows


# ---------------------------------------------------------------------------- verdicts


def verdict_rows(inp: ReportInputs) -> list[dict[str, Any]]:
    """One row per stage: ``stage``, ``verdict`` (text), ``ok`` (True, False or None) and
    ``detail``."""
    rows: list[dict[str, Any]] = []
    cert = inp.certificate
    if cert is None:
        rows.append({"stage": "certificate", "verdict": "not run", "ok": None,
                     "detail": "the task has no [certify] or [domain] section"})
    else:
        bounds = bound_rows(cert)
        open_ = [b["name"] for b in bounds if not b["proven"]]
        numbers = ", ".join(f"{b['name']} = {b['value']} {_proof(b['proven'])}"
                            for b in bounds)
        if inp.is_domain:
            ok = bool(cert.get("proven")) and not open_
            detail = f"{numbers}; r = {_num(cert.get('r'), 4)} rad, m = {_num(cert.get('m'))}"
        else:
            cl = cert.get("classes") or {}
            ok = not open_
            detail = f"BD {_yes(cl.get('BD'))}, BGJ {_yes(cl.get('BGJ'))}; {numbers}"
        rows.append({"stage": "certificate", "ok": ok, "detail": detail,
                     "verdict": "proven" if ok else "NOT PROVEN: " + ", ".join(open_ or
                                                                             ["domain"])})
    plan = inp.plan
    if plan is None:
        rows.append({"stage": "plan", "verdict": "not run", "ok": None,
                     "detail": "the task has no [plan] section"})
    else:
        ok = bool(plan.get("verified"))
        block = plan.get("speed_map")
        bound = (f"v_max = {_num(plan.get('v_max'), 4)} rad/s" if not isinstance(block, dict)
                 else f"v_max(q) of the speed map, {_num(block.get('v_max_min'), 4)} to "
                      f"{_num(block.get('v_max_max'), 4)} rad/s")
        rows.append({"stage": "plan", "ok": ok, "verdict": "verified" if ok else "NOT verified",
                     "detail": f"duration {_num(plan.get('duration'), 4)} s, max ||qdot|| <= "
                               f"{_num(plan.get('qdot_norm_max'), 4)} rad/s ({bound})"})
    sim = inp.simulation
    if sim is None:
        rows.append({"stage": "simulation", "verdict": "not run", "ok": None,
                     "detail": "the task has no [simulate] section"})
    else:
        verdict = str(sim.get("verdict", "-"))
        within = sim.get("within_guarantee")
        rows.append({"stage": "simulation", "verdict": verdict,
                     "ok": verdict == "pass" and within is not False,
                     "detail": _guarantee_text(sim)})
    return rows


def summary_lines(inp: ReportInputs, report_path: str) -> list[str]:
    """The run's five lines: robot, certificate, plan, simulation, report path."""
    text = render("run_summary.txt.j2", robot=inp.robot_name, robot_file=inp.robot_file,
                  rows={r["stage"]: r for r in verdict_rows(inp)}, report=report_path)
    return text.splitlines()


# ------------------------------------------------------------------------------- page


def figure_views(figures: dict[str, bytes]) -> dict[str, dict[str, Any]]:
    """Figure name -> {"name", "svg" (inline markup) or "uri" (a base64 ``data:`` URI)}."""
    from markupsafe import Markup

    out: dict[str, dict[str, Any]] = {}
    for name, data in figures.items():
        if name.lower().endswith(".svg"):
            text = data.decode("utf-8")
            start = text.find("<svg")
            out[name] = {"name": name, "svg": Markup(text[start:] if start >= 0 else text)}
        else:
            kind = "jpeg" if name.lower().endswith((".jpg", ".jpeg")) else "png"
            out[name] = {"name": name, "uri": f"data:image/{kind};base64,"
                                              + base64.b64encode(data).decode("ascii")}
    return out


def _plots(doc: dict[str, Any] | None, key: str = "plots") -> list[str]:
    plots = (doc or {}).get(key)
    if isinstance(plots, dict):
        return [str(v) for v in plots.values()]
    return [str(v) for v in plots or []]


def render_report(inp: ReportInputs) -> str:
    """report.html: the whole page as one string (see the module docstring)."""
    figs = figure_views(inp.figures)
    cert, plan, sim = inp.certificate, inp.plan, inp.simulation
    props, tables = robot_tables(inp.robot_params)
    seed_text, seeds = seed_rows_html(cert)
    cert_figs = [figs[n] for n in _plots(cert) if n in figs]
    if inp.is_domain and "domain_manifold.png" in figs:
        cert_figs.append(figs["domain_manifold.png"])
    context = {
        "robot": inp.robot_name, "robot_file": inp.robot_file or "-",
        "task": inp.task or next((d["task"] for d in (cert, plan, sim)
                                  if d and isinstance(d.get("task"), str)), None),
        "verdicts": verdict_rows(inp), "props": props, "tables": tables,
        "cert": cert, "is_domain": inp.is_domain,
        "bounds": bound_rows(cert) if cert else [],
        "serial": _serial_view(cert) if cert and not inp.is_domain else None,
        "domain": _domain_view(cert) if cert and inp.is_domain else None,
        "cert_figures": cert_figs,
        "plan": _plan_view(plan) if plan else None,
        "plan_figures": [figs[n] for n in _plots(plan) if n in figs],
        "sim": _simulation_view(sim) if sim else None,
        "sim_figures": [figs[n] for n in _plots(sim) if n in figs],
        "seed_text": seed_text, "seeds": seeds,
    }
    return render_html("report.html.j2", **context)
