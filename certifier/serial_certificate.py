"""Certificate of a serial robot: classes BD / BGJ and the bounds of eq. 1.2-1.4.

:func:`certify_serial` classifies the robot (:mod:`robocert.certifier.classes`), computes
the bounds (:mod:`robocert.certifier.bounds`) and returns a :class:`SerialCertificate`;
it reads no task and writes no file. ``SerialCertificate.to_dict()`` is the content of
``certificate.json``: robot, kind ``"serial"``, classes, bounds (each with value, attained,
witness, method, proven, formula where a closed form exists, scope, limits), workspace,
the control laws whose global stability is guaranteed, and the settings.

Every bound states which argument gave its value and the gap to the attained extreme.
Naming: for a robot outside class BD, sigma1, sigma2 and gamma carry no value (no uniform
bound, Theorem 2.2) and the local bounds c1, c2, c3 of eq. 1.4 are given; outside class
BGJ, beta carries no value and c4 (Theorem 3.3) is given, all valid only inside the
stated prismatic limits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

from robocert.certifier.bounds import (
    BetaBound,
    Bound,
    BoundContext,
    BoundOptions,
    BoundResult,
    C4Bound,
    GammaBound,
    Sigma1Bound,
    Sigma2Bound,
)
from robocert.certifier.classes import Classification, classify
from robocert.certifier.json_fields import typed
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError

__all__ = ["SerialCertificate", "AbsentBound", "certify_serial", "control_summary",
           "progress_steps", "LOCAL_NAMES"]

#: The local bound of eq. 1.4 that replaces each uniform one outside class BD.
LOCAL_NAMES = {"sigma1": "c1", "sigma2": "c2", "gamma": "c3"}

_OUTSIDE_BD = "outside class BD (Theorem 2.2; D and C grow with prismatic variables)"

#: Settings of the ``settings`` block that are not :class:`BoundOptions` fields.
_NOT_RECORDED = ("bnb_processes",)  # results do not depend on it


class AbsentBound(BoundResult):
    """A uniform bound that does not exist (sigma1, sigma2, gamma outside class BD).

    It carries no value, no attained extreme and no witness; ``method`` says why and which
    local bound replaces it.
    """

    @classmethod
    def of(cls, name: str, reason: str, local: str) -> AbsentBound:
        """The absent bound ``name``: ``reason`` it does not exist, ``local`` replaces it."""
        return cls(name, None, None, None, f"no uniform bound: {reason}; see {local}", False,
                   scope="none", status="not applicable")

    def to_dict(self) -> dict[str, Any]:
        return {"value": None, "attained": None, "witness": None, "proven": False,
                "scope": self.scope, "method": self.method, "status": self.status}

    @classmethod
    def from_dict(cls, name: str, data: Any) -> AbsentBound:
        where = f"bounds.{name}"
        if not isinstance(data, dict):
            raise CertificateError(f"{where}: expected a table, got {type(data).__name__}")
        for key in ("value", "attained", "witness"):
            if key not in data:
                raise CertificateError(f"{where}: missing field '{key}'")
            if data[key] is not None:
                raise CertificateError(f"{where}: field '{key}' must be null (no uniform "
                                       "bound outside class BD)")
        return cls(name, None, None, None, typed(data, "method", str, where), False,
                   scope=typed(data, "scope", str, where),
                   status=typed(data, "status", str, where))


def _settings(options: BoundOptions, c_threshold: float) -> dict[str, Any]:
    return {"starts": options.starts, "seed": options.seed,
            "samples": options.samples, "verify_samples": options.verify_samples,
            "sigma_margin": options.sigma_margin, "grid_points": options.grid_points,
            "christoffel_starts": options.christoffel_starts,
            "c_threshold": c_threshold,
            "branch_and_bound": options.branch_and_bound,
            "bnb_rel_gap": options.bnb_rel_gap, "bnb_max_boxes": options.bnb_max_boxes,
            "bnb_christoffel_boxes": options.bnb_christoffel_boxes}


@dataclass
class SerialCertificate:
    """The certificate of one serial robot (``to_dict()`` is ``certificate.json``).

    Attributes:
        robot: the robot's name.
        robot_file: the robot file it was read from.
        n: number of joints.
        joint_types: e.g. ``"RRRRRR"``.
        classes: classes BD / BGJ with their decisions and witnesses.
        bounds: every bound by name, in the order of the file: sigma1, sigma2, gamma (or,
            outside class BD, each followed by its local c1, c2, c3), beta, then c4
            outside class BGJ.
        workspace: the workspace W (revolute joints free, prismatic limits).
        control: which control laws have a global guarantee, and their gain conditions.
        options: the bound settings; ``bnb_processes`` is not recorded in the file
            (results do not depend on it) and comes back from :meth:`from_dict` as its
            default.
        c_threshold: the number a class witness must exceed.
        kind: ``"serial"``.
        plots: the PNG file of each plotted bound, once a stage has drawn them.
        source: the provenance block (:mod:`robocert.provenance`) a stage adds.
    """

    robot: str
    robot_file: str
    n: int
    joint_types: str
    classes: Classification
    bounds: dict[str, BoundResult]
    workspace: dict[str, Any]
    control: dict[str, Any]
    options: BoundOptions = field(default_factory=BoundOptions)
    c_threshold: float = 1000.0
    kind: str = "serial"
    plots: dict[str, str] | None = None
    source: dict[str, Any] | None = None

    # ------------------------------------------------------------- typed accessors
    def bound(self, name: str) -> BoundResult | None:
        """The bound ``name`` (None when the certificate has none of that name)."""
        return self.bounds.get(name)

    @property
    def sigma1(self) -> BoundResult:
        """sigma1 of eq. 1.2 (absent outside class BD: see :attr:`c1`)."""
        return self.bounds["sigma1"]

    @property
    def sigma2(self) -> BoundResult:
        """sigma2 of eq. 1.2 (absent outside class BD: see :attr:`c2`)."""
        return self.bounds["sigma2"]

    @property
    def gamma(self) -> BoundResult:
        """gamma of eq. 1.3 (absent outside class BD: see :attr:`c3`)."""
        return self.bounds["gamma"]

    @property
    def beta(self) -> BoundResult:
        """beta of eq. 1.2 (no value outside class BGJ: see :attr:`c4`)."""
        return self.bounds["beta"]

    @property
    def c1(self) -> BoundResult | None:
        """Local c1 of eq. 1.4 (robots outside class BD), else None."""
        return self.bounds.get("c1")

    @property
    def c2(self) -> BoundResult | None:
        """Local c2 of eq. 1.4 (robots outside class BD), else None."""
        return self.bounds.get("c2")

    @property
    def c3(self) -> BoundResult | None:
        """Local c3 of eq. 1.4 (robots outside class BD), else None."""
        return self.bounds.get("c3")

    @property
    def c4(self) -> BoundResult | None:
        """Local c4 of Theorem 3.3 (robots outside class BGJ), else None."""
        return self.bounds.get("c4")

    def proofs(self) -> dict[str, Any]:
        """The proof (:class:`robocert.certifier.proof_record.BoundProof`) of every proven
        bound that carries one, by name (none after :meth:`from_dict`)."""
        return {name: b.proof for name, b in self.bounds.items()
                if b.proven and b.value is not None and b.proof is not None}

    @property
    def settings(self) -> dict[str, Any]:
        """The ``settings`` block of the file."""
        return _settings(self.options, self.c_threshold)

    # ------------------------------------------------------------------ conversion
    def to_dict(self) -> dict[str, Any]:
        """The content of ``certificate.json``."""
        out: dict[str, Any] = {
            "robot": self.robot, "robot_file": self.robot_file, "kind": self.kind,
            "n": self.n, "joint_types": self.joint_types,
            "classes": self.classes.to_dict(),
            "bounds": {name: b.to_dict() for name, b in self.bounds.items()},
            "workspace": self.workspace,
            "control": self.control,
            "settings": self.settings,
        }
        if self.plots is not None:
            out["plots"] = self.plots
        if self.source is not None:
            out["source"] = self.source
        return out

    @classmethod
    def from_dict(cls, data: Any) -> SerialCertificate:
        """Rebuild a certificate from :meth:`to_dict` (a parsed ``certificate.json``).

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field),
                or the file is not a serial certificate.
        """
        if not isinstance(data, dict):
            raise CertificateError(f"certificate: expected a table, got {type(data).__name__}")
        kind = typed(data, "kind", str, "certificate")
        if kind != "serial":
            raise CertificateError(f"certificate: field 'kind' is {kind!r}, not 'serial'")
        classes = Classification.from_dict(typed(data, "classes", dict, "certificate"))
        bounds: dict[str, BoundResult] = {}
        for name, entry in typed(data, "bounds", dict, "certificate").items():
            absent = not classes.bd and name in LOCAL_NAMES
            bounds[name] = (AbsentBound if absent else BoundResult).from_dict(name, entry)
        for name in ("sigma1", "sigma2", "gamma", "beta"):
            if name not in bounds:
                raise CertificateError(f"certificate: bounds: missing field '{name}'")
        settings = dict(typed(data, "settings", dict, "certificate"))
        c_threshold = settings.pop("c_threshold", None)
        if isinstance(c_threshold, bool) or not isinstance(c_threshold, int | float):
            raise CertificateError("settings: field 'c_threshold' must be a number")
        known = {f.name for f in fields(BoundOptions)} - set(_NOT_RECORDED)
        unknown = set(settings) - known
        if unknown:
            raise CertificateError(f"settings: unknown field '{sorted(unknown)[0]}'")
        missing = known - set(settings)
        if missing:
            raise CertificateError(f"settings: missing field '{sorted(missing)[0]}'")
        plots = data.get("plots")
        if plots is not None and not isinstance(plots, dict):
            raise CertificateError("certificate: field 'plots' must be a table")
        source = data.get("source")
        if source is not None and not isinstance(source, dict):
            raise CertificateError("certificate: field 'source' must be a table")
        return cls(
            robot=typed(data, "robot", str, "certificate"),
            robot_file=typed(data, "robot_file", str, "certificate"),
            n=typed(data, "n", int, "certificate"),
            joint_types=typed(data, "joint_types", str, "certificate"),
            classes=classes, bounds=bounds,
            workspace=typed(data, "workspace", dict, "certificate"),
            control=typed(data, "control", dict, "certificate"),
            options=BoundOptions(**settings), c_threshold=c_threshold, kind=kind,
            plots=plots, source=source)


# ------------------------------------------------------------------------ certify
def control_summary(bd: bool, bgj: bool, bounds: dict[str, Any]) -> dict[str, Any]:
    """Which control laws the bounds make global (``bounds``: the JSON form by name)."""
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


def progress_steps(classes: Classification, options: BoundOptions) -> int:
    """Units of work :func:`certify_serial` reports for a robot of these classes."""
    total = 4 * options.starts + 1 + (0 if classes.bgj else options.starts) + 3
    if options.branch_and_bound:
        total += 4 + (0 if classes.bgj else 1)
    return total


#: Progress callback: (units done, units in all, short note), after each unit of work.
ProgressCallback = Callable[[int, int, str], None]


def certify_serial(robot: SerialRobot, options: BoundOptions | None = None, *,
                   c_threshold: float = 1000.0,
                   progress: ProgressCallback | None = None) -> SerialCertificate:
    """Classify and bound ``robot``.

    Args:
        robot: the robot.
        options: the bound settings (defaults of :class:`BoundOptions` when None).
        c_threshold: the number a class witness must exceed.
        progress: called after each unit of work with (done, total, note).

    Raises:
        CertificateError: a prismatic joint needed for a local bound has no limits.
    """
    options = options or BoundOptions()
    classes = classify(robot, c_threshold=c_threshold, seed=options.seed)
    total = progress_steps(classes, options)
    done = 0

    def step(note: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(min(done, total), total, note)

    ctx = BoundContext(robot, classes, options, progress=step)
    kinds: list[Bound] = [Sigma1Bound(), Sigma2Bound(), GammaBound(), BetaBound()]
    if not classes.bgj:
        kinds.append(C4Bound())
    results = {b.name: b.compute(ctx) for b in kinds}
    bounds: dict[str, BoundResult] = {}
    for name in ("sigma1", "sigma2", "gamma"):
        res = results[name]
        if classes.bd:
            bounds[name] = res
            continue
        local = LOCAL_NAMES[name]
        res.name, res.scope = local, "local"
        res.limits = ctx.ws_bd.limits_dict()
        res.method = "local (inside the prismatic limits, eq. 1.4): " + res.method
        bounds[name] = AbsentBound.of(name, _OUTSIDE_BD, local)
        bounds[local] = res
    bounds["beta"] = results["beta"]
    if not classes.bgj:
        bounds["c4"] = results["c4"]
    return SerialCertificate(
        robot=robot.name, robot_file=robot.desc.source, n=robot.n,
        joint_types=robot.joint_types, classes=classes, bounds=bounds,
        workspace={"revolute": "free (functions are 2 pi periodic; box [-pi, pi])",
                   "prismatic_limits": {**ctx.ws_bd.limits_dict(),
                                        **ctx.ws_bgj.limits_dict()}},
        control=control_summary(classes.bd, classes.bgj,
                                {k: b.to_dict() for k, b in bounds.items()}),
        options=options, c_threshold=c_threshold)
