"""The ``plan`` stage: ``robocert plan TASK --out DIR``, a certified trajectory for [plan].

Reads the task's [plan] section (:mod:`robocert.planner.plan_section`), plans
with :func:`robocert.planner.plan` and writes trajectory.npz (t, q, dq, ddq,
q_full, dq_full, ee; SI units and radians), trajectory.csv, plan.json, the
trajectory_*.png figures (:mod:`robocert.report.plan_figures`) and the
``## Plan`` section of report.md (:mod:`robocert.report.plan`).

Closed-chain robots take D' and r from DIR/certificate.json, computing the
certificate first when it is missing (:func:`robocert.pipeline.certify_domain.run`,
which writes certificate.json, report.md and its figure into the staging
folder); a certificate found there must have been computed for this task's
robot file and [certify]/[domain] settings (its ``source`` block,
:mod:`robocert.provenance`), else the plan is refused; it is read with its digest
and the folder's manifest checked, and r, r', m and the restart block (hence
v_max = r f_i) are recomputed from its c1, c2, zeta1 and e, not read.
plan.json is written with a digest that names trajectory.npz's SHA-256
(:func:`robocert.io.write_stage_json`), so ``simulate`` flies only the
trajectory that was planned. Serial robots use their joint limits as the box,
each joint on its own. plan.json records whether r,
hence v_max, is proven (``r_proven``, ``v_max_proven``), whether the D' margin
is (``domain_margin_proven``) and whether the torque bound between samples is
(``torque_upper_proven``).
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

from robocert.certifier.domain_spec import DomainSpec
from robocert.certifier.verification_setup import recheck_domain_certificate
from robocert.certifier.verification_task import read_certificate
from robocert.errors import StageFileError, TaskFileError
from robocert.io import (
    MANIFEST,
    append_report_section,
    read_stage_json,
    verified_file,
    write_stage_json,
)
from robocert.pipeline.certify_domain import run as certify_domain
from robocert.pipeline.check import task_requires_checked
from robocert.planner import plan
from robocert.planner.plan_section import (
    PLAN_KEYS,
    PLAN_SECTIONS,
    build_paths,
    plan_options,
    read_limits,
)
from robocert.provenance import source_block
from robocert.report.plan import plan_section
from robocert.report.plan_figures import trajectory_figures

__all__ = ["run", "domain_certificate"]


def domain_certificate(robot: Any, task: Any, stage_dir: Path,
                       dest_dir: Path) -> dict[str, Any]:
    """The domain certificate (certificate.json dict) of a closed chain; {} for serial robots.

    Reads ``dest_dir/certificate.json`` (digest and manifest checked, its derived
    numbers r', r, m, Ti_max and ``restart``, and those of every cell of a ``speed_map``
    block, recomputed from c1, c2 (c1(K), c2(K)), zeta1 and e,
    :func:`robocert.certifier.verification_task.read_certificate`), or certifies the
    task's [domain] first (writing certificate.json, with its ``source`` block, into
    ``stage_dir``).

    Raises:
        StageFileError: certificate.json is edited, damaged, not the committed file or
            contradicts its own numbers (names the file and the field).
        CertificateError: the certificate in ``dest_dir`` was computed for another
            robot file or other [certify]/[domain] settings (see
            :func:`robocert.provenance.check_source`).
        TaskFileError: the file is not a domain certificate.
    """
    if not hasattr(robot, "n_full"):
        return {}
    cert_path = Path(dest_dir) / "certificate.json"
    if cert_path.is_file():
        cert = read_certificate(Path(dest_dir), task, robot) or {}
        _keep_certify_outputs(Path(dest_dir), Path(stage_dir))
    else:
        cert = certify_domain(robot, task, Path(stage_dir))  # certificate.json, report.md, PNG
        cert = recheck_domain_certificate(cert, Path(stage_dir) / "certificate.json",
                                          DomainSpec.from_task(task, robot))
    if "r" not in cert or "domain" not in cert:
        raise TaskFileError(cert_path, "", "r", "not a domain certificate (no 'r' or 'domain')")
    return cert


#: Files of the domain certificate that ``plan`` writes when it certifies first.
CERTIFY_OUTPUTS = ("certificate.json", "domain_manifold.png", "proofs.npz", "proofs.json")


def _keep_certify_outputs(dest_dir: Path, stage_dir: Path) -> None:
    """Stage again the certificate files an earlier ``plan`` run wrote (it certified first).

    The manifest records each file with the stage that committed it, and a stage's
    commit drops its own earlier files that it does not write again; the certificate
    an earlier plan wrote would otherwise leave the manifest (and be refused by every
    later reader). Its bytes, checked against the manifest, are copied unchanged.
    """
    try:
        entries = read_stage_json(dest_dir / MANIFEST, committed=False).get("files", {})
    except StageFileError:
        return
    for name in CERTIFY_OUTPUTS:
        entry = entries.get(name) if isinstance(entries, dict) else None
        if isinstance(entry, dict) and entry.get("stage") == "plan" \
                and (dest_dir / name).is_file():
            shutil.copyfile(verified_file(dest_dir / name), stage_dir / name)


def run(robot: Any, task: Any, stage_dir: Path, dest_dir: Path) -> dict[str, Any]:
    """Plan, verify and write the trajectory of ``task`` (see the module docstring);
    returns plan.json's content.

    Raises:
        TaskFileError: no [plan] section, or a bad field in it.
        CertificateError: the certificate in ``dest_dir`` belongs to another task or
            has no readable r.
        PlanningError: the path cannot be planned (it leaves D', crosses a
            singularity, or a limit fails), see :func:`robocert.planner.plan`.

    With ``require_checked = true`` in [plan], the certificate in ``dest_dir`` must be
    there with every proof confirmed (:func:`robocert.pipeline.check.task_requires_checked`;
    CertificateError otherwise).
    """
    reader = task.reader("plan")
    if not task.has("plan"):
        raise reader.fail("path", "missing [plan] section (see examples/tasks/rpdr_circle.toml)")
    reader.check_keys(PLAN_KEYS, ("path",))
    stage_dir = Path(stage_dir)
    task_requires_checked(task, "plan", Path(dest_dir))
    cert = domain_certificate(robot, task, stage_dir, dest_dir)
    options = plan_options(reader, has_certificate=bool(cert))
    limits = read_limits(robot, reader)
    paths = build_paths(robot, reader)
    result = plan(robot, paths, certificate=cert, limits=limits,
                  certificate_source=str(Path(dest_dir) / "certificate.json"), **options)
    result = replace(result, source=source_block(task, PLAN_SECTIONS), task=task.source)
    traj = result.trajectory
    assert traj is not None   # plan() always samples its trajectory
    traj.save_npz(stage_dir / "trajectory.npz")
    traj.save_csv(stage_dir / "trajectory.csv")
    result.plots = [png.name for png in trajectory_figures(
        traj, stage_dir, speed_limit=result.speed_limit_steps())]
    summary = result.to_dict()
    write_stage_json(stage_dir / "plan.json", summary, files=("trajectory.npz",))
    append_report_section(dest_dir, stage_dir, "## Plan", plan_section(result), task.name)
    return summary
