"""Certificate of a serial robot: classes BD / BGJ and the bounds of eq. 1.2-1.4.

``run(robot, task, out)`` classifies the robot (:mod:`certifier.classes`), computes the
bounds (:mod:`certifier.bounds`) and writes into ``out``:

* ``certificate.json``: robot, kind ``"serial"``, classes, bounds (each with value,
  attained, witness, method, proven, formula where a closed form exists, scope, limits);
* ``report.md``: the same for a control engineer, with the control laws whose global
  stability is guaranteed;
* PNG plots in the style of Fig. 2.4, 3.6 and 3.7 of the Gunawardana thesis: each bound
  as a horizontal line against the true quantity along the slice through its witness in
  the joint that varies it most.

Settings, all optional, from the task's ``[certify]`` section: ``starts`` (IPOPT starts per
problem, 12), ``seed`` (0), ``samples`` (4000), ``verify_samples`` (20000),
``sigma_margin`` (0.02), ``grid_points`` (100000), ``christoffel_starts`` (2),
``c_threshold`` (1000: the number a class witness must exceed), ``plots`` (true), and the
interval branch and bound (:mod:`certifier.proven`) that adds a proven candidate to each
bound: ``branch_and_bound`` (true), ``bnb_rel_gap`` (0.01, in (0, 1)), ``bnb_max_boxes``
(150000: box budget of the searches for beta or c4, sigma1 and sigma2),
``bnb_christoffel_boxes`` (10000: budget per Christoffel symbol, one pass) and
``bnb_processes`` (2). The defaults keep the full PUMA 560 certificate near 40 s on two
cores; every bound states which argument gave its value and the gap to the attained
extreme.
Naming: for a robot outside class BD, sigma1, sigma2 and gamma carry no value (no uniform
bound, Theorem 2.2) and the local bounds c1, c2, c3 of eq. 1.4 are given; outside class
BGJ, beta carries no value and c4 (Theorem 3.3) is given, all valid only inside the
stated prismatic limits.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from certifier.bounds import (
    BetaBound,
    BoundContext,
    BoundOptions,
    BoundResult,
    C4Bound,
    GammaBound,
    Sigma1Bound,
    Sigma2Bound,
    c_matrix_norm,
    gravity_jacobian_norm,
)
from certifier.classes import classify
from dynamics.serial import SerialRobot
from robocert.io import write_json
from robocert.progress import Progress
from robocert.provenance import source_block
from robocert.tasks import Task

__all__ = ["run", "read_options", "certify_robot", "CERTIFY_KEYS"]

CERTIFY_KEYS = ("starts", "seed", "samples", "verify_samples", "sigma_margin", "grid_points",
                "christoffel_starts", "c_threshold", "plots", "branch_and_bound",
                "bnb_rel_gap", "bnb_max_boxes", "bnb_christoffel_boxes", "bnb_processes")


def read_options(task: Task) -> tuple[BoundOptions, float, bool]:
    """The [certify] settings: (bound options, witness threshold, plots on/off).

    Raises:
        TaskFileError: unknown key or bad value (names the file, [certify] and the key).
    """
    r = task.reader("certify")
    r.check_keys(CERTIFY_KEYS)
    margin = r.number("sigma_margin", 0.02, positive=True)
    if margin >= 0.5:
        raise r.fail("sigma_margin", f"must be < 0.5, got {margin}")
    bnb_gap = r.number("bnb_rel_gap", 0.01, positive=True)
    if bnb_gap >= 1.0:
        raise r.fail("bnb_rel_gap", f"must be < 1 (a relative gap), got {bnb_gap}")
    opts = BoundOptions(
        starts=r.integer("starts", 12, minimum=1), seed=r.integer("seed", 0, minimum=0),
        samples=r.integer("samples", 4000, minimum=10),
        verify_samples=r.integer("verify_samples", 20000, minimum=100),
        sigma_margin=margin, grid_points=r.integer("grid_points", 100_000, minimum=100),
        christoffel_starts=r.integer("christoffel_starts", 2, minimum=1),
        branch_and_bound=r.boolean("branch_and_bound", True), bnb_rel_gap=bnb_gap,
        bnb_max_boxes=r.integer("bnb_max_boxes", 150_000, minimum=1),
        bnb_christoffel_boxes=r.integer("bnb_christoffel_boxes", 10_000, minimum=1),
        bnb_processes=r.integer("bnb_processes", 2, minimum=1))
    return opts, r.number("c_threshold", 1000.0, positive=True), r.boolean("plots", True)


def _absent(name: str, reason: str, local: str) -> dict[str, Any]:
    return {"value": None, "attained": None, "witness": None, "proven": False,
            "scope": "none", "method": f"no uniform bound: {reason}; see {local}",
            "status": "not applicable"}


def certify_robot(robot: SerialRobot, options: BoundOptions | None = None,
                  c_threshold: float = 1000.0,
                  show_progress: bool = False) -> tuple[dict[str, Any], dict[str, BoundResult]]:
    """Classify and bound ``robot``; returns (certificate dict, bound results by name)."""
    options = options or BoundOptions()
    classes = classify(robot, c_threshold=c_threshold, seed=options.seed)
    total = 4 * options.starts + 1 + (0 if classes.bgj else options.starts) + 3
    if options.branch_and_bound:
        total += 3 + (0 if classes.bgj else 1)
    results: dict[str, BoundResult] = {}
    with Progress(total, "certify", force=show_progress) as bar:
        ctx = BoundContext(robot, classes, options, progress=lambda note: bar.update(1, note))
        bounds: list[Any] = [Sigma1Bound(), Sigma2Bound(), GammaBound(), BetaBound()]
        if not classes.bgj:
            bounds.append(C4Bound())
        for b in bounds:
            results[b.name] = b.compute(ctx)
    out: dict[str, Any] = {}
    if classes.bd:
        for name in ("sigma1", "sigma2", "gamma"):
            out[name] = results[name].to_dict()
    else:
        reason = "outside class BD (Theorem 2.2; D and C grow with prismatic variables)"
        for name, local in (("sigma1", "c1"), ("sigma2", "c2"), ("gamma", "c3")):
            res = results.pop(name)
            res.name, res.scope = local, "local"
            res.limits = ctx.ws_bd.limits_dict()
            res.method = "local (inside the prismatic limits, eq. 1.4): " + res.method
            results[local] = res
            out[name] = _absent(name, reason, local)
            out[local] = res.to_dict()
    out["beta"] = results["beta"].to_dict()
    if not classes.bgj:
        out["c4"] = results["c4"].to_dict()
    cert = {
        "robot": robot.name, "robot_file": robot.desc.source, "kind": "serial", "n": robot.n,
        "joint_types": robot.joint_types,
        "classes": classes.to_dict(),
        "bounds": out,
        "workspace": {"revolute": "free (functions are 2 pi periodic; box [-pi, pi])",
                      "prismatic_limits": {**ctx.ws_bd.limits_dict(),
                                           **ctx.ws_bgj.limits_dict()}},
        "control": _control_summary(classes.bd, classes.bgj, out),
        "settings": {"starts": options.starts, "seed": options.seed,
                     "samples": options.samples, "verify_samples": options.verify_samples,
                     "sigma_margin": options.sigma_margin, "grid_points": options.grid_points,
                     "christoffel_starts": options.christoffel_starts,
                     "c_threshold": c_threshold,
                     "branch_and_bound": options.branch_and_bound,
                     "bnb_rel_gap": options.bnb_rel_gap, "bnb_max_boxes": options.bnb_max_boxes,
                     "bnb_christoffel_boxes": options.bnb_christoffel_boxes},
    }
    return cert, results


def _control_summary(bd: bool, bgj: bool, bounds: dict[str, Any]) -> dict[str, Any]:
    def usable(name: str) -> bool:
        b = bounds.get(name, {})
        return b.get("value") is not None and b.get("proven", False) and \
            b.get("scope") == "global"

    beta = bounds["beta"].get("value")
    return {
        "pd_gravity_compensation": {
            "global": bool(bgj and usable("beta")),
            "condition": "k_pi > beta (eq. 1.5, Theorem 4.1)",
            "kp_min": beta if bgj else bounds.get("c4", {}).get("value")},
        "tomei_adaptive_pd": {
            "global": bool(bd and bgj and all(usable(k) for k in
                                              ("sigma1", "sigma2", "gamma", "beta"))),
            "condition": "eq. 1.5 and eq. 1.6 with sigma1, sigma2, gamma, beta"},
    }


# ------------------------------------------------------------------------------ plots
def _slice_axis(robot: SerialRobot, lo: np.ndarray, hi: np.ndarray, witness: np.ndarray,
                fn: Any) -> tuple[int, np.ndarray, np.ndarray]:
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
    return best[1], best[2], best[3]  # type: ignore[index]


def _axis_unit(robot: SerialRobot, k: int) -> tuple[float, str]:
    return (180 / np.pi, "deg") if robot.desc.links[k].revolute else (1.0, "m")


def _plot(robot: SerialRobot, res: BoundResult, lo: np.ndarray, hi: np.ndarray, fn: Any,
          ylabel: str, path: Path, title: str) -> str:
    from robocert.plotting import figure, save

    witness = np.array(res.witness, dtype=float)
    k, t, vals = _slice_axis(robot, lo, hi, witness, fn)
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


def _plots(robot: SerialRobot, results: dict[str, BoundResult], out: Path,
           lo: np.ndarray, hi: np.ndarray) -> dict[str, str]:
    files: dict[str, str] = {}
    for name in ("gamma", "c3"):
        res = results.get(name)
        if res is not None and res.witness is not None and res.attained is not None:
            qd = np.array(res.details["witness_qdot"])
            files[name] = _plot(robot, res, lo, hi, lambda q, qd=qd: c_matrix_norm(robot, q, qd),
                                "||C(q, qdot)|| / ||qdot||", out / f"{name}.png",
                                f"{robot.name}: {name} (Theorem 2.1) and ||C(q, qdot*)||")
    for name in ("beta", "c4"):
        res = results.get(name)
        if res is not None and res.value is not None and res.witness is not None:
            files[name] = _plot(robot, res, lo, hi, lambda q: gravity_jacobian_norm(robot, q),
                                "||dg/dq||", out / f"{name}.png",
                                f"{robot.name}: {name} and ||dg/dq||")
    for name, idx in (("sigma1", 0), ("sigma2", -1), ("c1", 0), ("c2", -1)):
        res = results.get(name)
        if res is not None and res.witness is not None and res.attained is not None:
            files[name] = _plot(robot, res, lo, hi,
                                lambda q, i=idx: float(np.linalg.eigvalsh(robot.D(q))[i]),
                                "lambda_min(D)" if idx == 0 else "lambda_max(D)",
                                out / f"{name}.png", f"{robot.name}: {name} and the "
                                f"{'smallest' if idx == 0 else 'largest'} eigenvalue of D(q)")
    return files


# ----------------------------------------------------------------------------- report
def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def _report(cert: dict[str, Any], results: dict[str, BoundResult], plots: dict[str, str]) -> str:
    cl = cert["classes"]
    lines = [f"# Certificate: {cert['robot']}", "",
             f"Robot file `{cert['robot_file']}`, {cert['n']} joints ({cert['joint_types']}).", "",
             "## Classes", "",
             f"* **BD** (section 2.2, Theorem 2.2: D and C(q, qdot) uniformly bounded): "
             f"**{_fmt(cl['BD'])}**",
             f"* **BGJ** (Definition 3.2, Theorem 3.1: dg/dq uniformly bounded): "
             f"**{_fmt(cl['BGJ'])}**",
             f"* How \"always parallel\" was decided: {cl['method']}. A structural zero of "
             "the CasADi cross product is exact; otherwise the cross product is a "
             "trigonometric polynomial of degree <= 2 per joint, identically zero exactly "
             "when it vanishes on the 5-point-per-joint interpolation grid (threshold 1e-9).",
             ""]
    for key in ("BD_witness", "BGJ_witness"):
        w = cl.get(key)
        if w:
            lines += [f"Witness that the robot is outside {key[:-8]}: joints {w['joints']}, "
                      f"q = {np.round(w['q'], 4).tolist()}"
                      + (f", qdot = {w['qdot']}" if "qdot" in w else "")
                      + f": {w['quantity']} = {w['value']:.6g} > {w['threshold']:g}. "
                      + w["explanation"] + ".", ""]
    lines += ["## Bounds", "",
              "| bound | value (asserted) | proven | proven end | scope | attained | gap | "
              "closed form |",
              "|---|---|---|---|---|---|---|---|"]
    for name, b in cert["bounds"].items():
        end = (f"lower {_fmt(b['lower'])}" if b.get("lower") is not None else
               f"upper {_fmt(b['upper'])}" if b.get("upper") is not None else "-")
        lines.append(f"| {name} | {_fmt(b.get('value'))} | {_fmt(b.get('proven'))} | {end} | "
                     f"{b.get('scope')} | {_fmt(b.get('attained'))} | {_fmt(b.get('gap'))} | "
                     f"{_fmt(b.get('formula'))} |")
    lines += ["", "Units: sigma1, sigma2 in kg m^2 (kg for prismatic rows), gamma in kg m^2, "
              "beta and c4 in N m / rad. `attained` is the extreme actually reached at the "
              "witness (largest; smallest for sigma1); `value` is what the certificate "
              "asserts and later stages use; `proven end` is the proven side of the "
              "enclosure: a lower bound for sigma1 (minimised), an upper bound for the "
              "others (maximised).", ""]
    for name, b in cert["bounds"].items():
        lines.append(f"* **{name}**: {b['method']}. Status: {b.get('status', '')}.")
        if b.get("witness") is not None:
            lines.append(f"  Witness q = {np.round(b['witness'], 5).tolist()}"
                         + (f", qdot = {np.round(b['details']['witness_qdot'], 5).tolist()}"
                            if "witness_qdot" in b.get("details", {}) else "") + ".")
        if b.get("limits"):
            lines.append(f"  Valid only inside the prismatic limits {b['limits']} (m).")
        det = b.get("details", {})
        cands = det.get("proven_candidates")
        if cands:
            lines.append("  Proven candidates: " + ", ".join(f"{k} = {v:.6g}"
                                                           for k, v in cands.items()) + ".")
        if det.get("value_from"):
            gap = b.get("gap")
            lines.append(f"  Value from **{det['value_from']}** "
                         f"({det['candidate_methods'][det['value_from']]})"
                         + (f", {100 * gap:.3g} % from the attained extreme" if gap is not None
                            else "") + ".")
        bnb = det.get("branch_and_bound")
        if bnb:
            lines.append(f"  Branch and bound: bound {bnb['bound']:.6g}, attained "
                         f"{bnb['attained']:.6g}, its own gap {100 * bnb['gap']:.3g} %, status "
                         f"{bnb['status']}, {bnb['boxes_processed']} boxes.")
        if "gamma_from_christoffel_maxima" in b.get("details", {}):
            d = b["details"]
            lines.append(f"  Theorem 2.1 with the Christoffel maxima found by IPOPT "
                         f"({d['christoffel_maxima_status']}): "
                         f"{d['gamma_from_christoffel_maxima']:.6g} (not proven: local "
                         "optima).")
    beta = cert["bounds"].get("beta", {})
    if beta.get("formula") is not None and beta.get("attained"):
        lines += ["", f"Tightness of the closed form: b of Lemma 3.5 = {beta['formula']:.6g} "
                  f"is {100 * (beta['formula'] / beta['attained'] - 1):.3g} % above the "
                  f"largest ||dg/dq|| found ({beta['attained']:.6g}, at q = "
                  f"{np.round(beta['witness'], 4).tolist()} rad)."]
    ctrl = cert["control"]
    pd, tm = ctrl["pd_gravity_compensation"], ctrl["tomei_adaptive_pd"]
    lines += ["", "## What this means for control", "",
              f"* PD + gravity compensation (eq. 1.10, Theorem 4.1): choose every k_pi > "
              f"{_fmt(pd['kp_min'])}. Stability is "
              + ("**global** (uniform, proven beta)." if pd["global"] else
                 "**only local** (no uniform bound of dg/dq: keep the prismatic joints inside "
                 "the limits, and the domain of attraction is not characterised)."),
              "* Tomei's adaptive PD (eq. 1.5, 1.6): "
              + ("**global**, with delta from sigma1, sigma2, gamma, beta above "
                 "(`certifier.gains.tomei_delta`)." if tm["global"] else
                 "**no global guarantee** (needs proven uniform sigma1, sigma2, gamma, beta)."),
              "* Any other law that needs a uniform bound (1.2)-(1.3) keeps its global "
              "conclusion exactly for the bounds marked proven with scope global.", "",
              "## How the numbers were obtained", "",
              "* Christoffel symbols, D and dg/dq are trigonometric polynomials of bounded "
              "degree in the revolute variables (polynomials in the prismatic ones). They are "
              "expanded exactly by interpolation (checked at random points); the sum of "
              "absolute coefficients bounds each entry (the seed's 'sine and cosine bounded "
              "by 1' argument, section 2.4). This gives the proven c_bar of eq. 2.25, hence "
              "gamma, and entry-wise bounds used through Lemma 2.4.",
              "* Lipschitz grid: the same coefficients bound every partial derivative; the "
              "extreme over a cell-centred grid plus the Lipschitz margin bounds the extreme "
              "over the whole workspace.",
              "* Branch and bound (when `branch_and_bound` is on): interval enclosures of "
              "dg/dq, D and each Christoffel symbol over the boxes of the workspace that the "
              "search did not discard give a further proven candidate per bound; it stops at "
              "a relative gap or a box budget (still proven, then looser). Each bound's value "
              "is the tightest proven candidate; the line 'Value from' names it.",
              "* attained: seeded multi-start IPOPT (CasADi) started at the best points of a "
              "seeded random sample; failed starts are discarded and counted in the status.",
              f"* A value marked NOT proven (if any) is an attained extreme moved by "
              f"{100 * cert['settings']['sigma_margin']:g} % and checked against "
              f"{cert['settings']['verify_samples']} random configurations.",
              "* Eq. 3.17 is used with the factor 2 of its proof (eq. 3.23, and the PUMA "
              "example eq. 3.41). In eq. 3.44 the (j, k) entry with k < i uses mu_{k,i} as "
              "Lemma 3.6 E proves; mu_{k,i} of eq. 3.31 is evaluated as ||z_k x z_i||, which "
              "is constant in that case.", ""]
    if plots:
        lines += ["## Plots", "", "Each plot shows the bound as a line and the true quantity "
                  "along the slice through the witness in the joint that changes it most "
                  "(style of Fig. 2.4, 3.6, 3.7 of the Gunawardana thesis).", ""]
        lines += [f"![{name}]({fname})" for name, fname in plots.items()]
        lines.append("")
    return "\n".join(lines)


def run(robot: SerialRobot, task: Task, out: Path) -> dict[str, Any]:
    """Certify ``robot`` with the [certify] settings of ``task``; write into ``out``.

    Writes ``certificate.json``, ``report.md`` and the PNG plots in ``out`` (a staging
    folder) and returns the certificate dict.

    Raises:
        TaskFileError: bad [certify] settings.
        CertificateError: a prismatic joint needed for a local bound has no limits.
    """
    options, threshold, plots_on = read_options(task)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cert, results = certify_robot(robot, options, threshold, show_progress=False)
    revolute = np.array([l.revolute for l in robot.desc.links])
    lo = np.where(revolute, -np.pi, np.where(np.isfinite(robot.lower), robot.lower, -1.0))
    hi = np.where(revolute, np.pi, np.where(np.isfinite(robot.upper), robot.upper, 1.0))
    plots = _plots(robot, results, out, lo, hi) if plots_on else {}
    cert["plots"] = plots
    cert["source"] = source_block(task)
    write_json(out / "certificate.json", cert)
    (out / "report.md").write_text(_report(cert, results, plots))
    return cert
