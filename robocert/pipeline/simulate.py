"""The ``robocert simulate`` stage: verify the task's controller by simulation.

Reads the task's ``[simulate]`` section and, from the output folder,
certificate.json and trajectory.npz / plan.json when present
(:func:`robocert.certifier.verification.setup_from_task`), runs the
verification (:func:`robocert.certifier.verification.verify_setup`) and writes
``simulation.npz`` (the time series), ``simulation.json`` (the
:class:`~robocert.certifier.verification.Verification`, with a digest naming
simulation.npz's SHA-256), the figures and the simulation section of ``report.md``.

The files of the output folder are read with their digests and the folder's
manifest checked; an edited, damaged or replaced file is refused with exit 2,
naming it (:mod:`robocert.certifier.verification_task`). With ``require_checked =
true`` in ``[simulate]`` the certificate's proofs must first all be confirmed
(:func:`robocert.pipeline.check.task_requires_checked`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from robocert.certifier.verification import setup_from_task, verify_setup
from robocert.errors import TaskFileError
from robocert.io import append_report_section, write_stage_json
from robocert.pipeline.check import task_requires_checked
from robocert.report.simulation import simulation_section
from robocert.report.simulation_figures import plot_figures

__all__ = ["run"]


def run(robot: Any, task: Any, stage_dir: Path, dest_dir: Path) -> dict[str, Any]:
    """``robocert simulate``: simulation.npz/.json, plots and report.md in ``stage_dir``.

    Reads certificate.json and trajectory.npz from ``dest_dir`` when present;
    report.md of ``dest_dir`` is kept and its simulation section replaced. Returns
    the content of simulation.json.

    Raises:
        TaskFileError: bad ``[simulate]`` section.
        ControllerGainError: gains violate the certified condition (no override).
        CertificateError: ``require_checked = true`` and the certificate in
            ``dest_dir`` is missing or not all confirmed by ``robocert check``.
    """
    if not task.has("simulate"):
        raise TaskFileError(task.source, "[simulate]", "", "the task has no [simulate] section")
    stage_dir, dest_dir = Path(stage_dir), Path(dest_dir)
    task_requires_checked(task, "simulate", dest_dir)
    setup = setup_from_task(robot, task, dest_dir)
    result = verify_setup(setup)
    res = result.simulation
    res.save(stage_dir / "simulation.npz")
    theta = getattr(robot, "theta", None) if setup.controller.n_state == 2 else None
    pngs = plot_figures(res, stage_dir, setup.degrees, theta)
    result.plots = pngs
    result.task = task.source
    summary = result.to_dict()
    write_stage_json(stage_dir / "simulation.json", summary, files=("simulation.npz",))
    append_report_section(dest_dir, stage_dir, "## Simulation",
                          simulation_section(result, pngs, setup.degrees), task.name)
    return summary
