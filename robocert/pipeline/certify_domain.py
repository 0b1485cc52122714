"""The ``certify`` stage for a closed-chain robot: the domain certificate of chapter 5.

Reads the task's ``[domain]`` section, computes the certificate
(:func:`robocert.certifier.domain.certify_domain`) and, when ``[domain] cells`` asks for
one, the certified speed map (:func:`robocert.certifier.speed_map.certify_speed_map`,
written under the ``speed_map`` key; an adaptive one is refined for the task's [plan]
path, :func:`robocert.planner.speed_map_refine.task_refinement`), and writes
certificate.json (with the task and its ``source`` block), report.md
(:mod:`robocert.report.domain`), domain_manifold.png
(:mod:`robocert.report.domain_figures`) and, for the proven bounds (of a full or an
actuated cover), their proofs ``proofs.npz`` and ``proofs.json``
(:mod:`robocert.certifier.proof_record`), which ``robocert check`` verifies.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

from robocert.certifier.actuated_domain import branch_manifold_sample
from robocert.certifier.domain import DomainCertificate, DomainSpec, certify_domain
from robocert.certifier.manifold import sample_manifold
from robocert.certifier.proof_record import write_proofs
from robocert.certifier.speed_map import certify_speed_map
from robocert.io import read_json, write_stage_json
from robocert.planner.speed_map_refine import task_refinement
from robocert.provenance import source_block
from robocert.report.domain import report
from robocert.report.domain_figures import plot_manifold

__all__ = ["run", "write_outputs", "PLOT_GRID"]

#: Grid points per actuated coordinate of the covering drawn in domain_manifold.png (at
#: least; the spec's grid when finer).
PLOT_GRID = 61


def write_outputs(robot: Any, task: Any, cert: DomainCertificate, spec: DomainSpec,
                  out: Path) -> dict[str, Any]:
    """Write certificate.json, report.md, domain_manifold.png and the proofs (when the
    certificate has any) for ``cert`` into ``out``; returns the JSON dict."""
    out = Path(out)
    if spec.cover == "actuated":   # q' has too many coordinates for a grid over all of it
        sample = branch_manifold_sample(robot, spec.lower, spec.upper, n_grid=spec.n_grid)
    else:
        sample = sample_manifold(robot, spec.lower, spec.upper,
                                 n_grid=max(spec.n_grid, PLOT_GRID))
    png = plot_manifold(robot, cert, sample, out / "domain_manifold.png")
    data = {"task": task.source, **cert.to_dict(), "source": source_block(task)}
    path = write_stage_json(out / "certificate.json", data)
    proofs = cert.proofs or {}
    if proofs:
        write_proofs(out, proofs, {name: getattr(cert, name).value for name in proofs})
    (out / "report.md").write_text(report(cert, task.source, png.name))
    return read_json(path)  # the document as written, digest included


def run(robot: Any, task: Any, out: Path) -> dict[str, Any]:
    """``robocert certify`` for a closed-chain robot: certificate.json, report.md and
    domain_manifold.png in ``out``; returns the certificate as a dict (the JSON content).

    With ``[domain] cells`` the certificate also carries the speed map (key
    ``speed_map``). When c1 or c2 is not proven the certificate is still written (with
    ``proven = false``) and one warning line goes to stderr.

    Raises:
        TaskFileError: the ``[domain]`` section is missing or invalid.
        DomainRefusedError: D' misses the manifold or holds a singular configuration.
    """
    spec = DomainSpec.from_task(task, robot)
    cert = certify_domain(robot, spec)
    if spec.cells is not None:
        # an adaptive map is refined where the task's [plan] path needs it (if any)
        refine = task_refinement(robot, task) if spec.cells == "adaptive" else None
        smap = certify_speed_map(robot, spec, cert=cert, workers=spec.workers, refine=refine)
        cert = dataclasses.replace(cert, speed_map=smap)
    data = write_outputs(robot, task, cert, spec, out)
    if not cert.proven:
        which = " and ".join(k for k, b in (("c1", cert.c1), ("c2", cert.c2)) if not b.proven)
        rest = ("upper bounds on the branch followed from the reference, see their status"
                if spec.cover == "actuated" else "attained values")
        print(f"robocert: warning: {task.source}: {which} not proven; certificate.json has "
              f"proven = false (r, Ti_max and m rest on {rest})", file=sys.stderr)
    return data
