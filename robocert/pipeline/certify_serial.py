"""The ``certify`` stage for a serial robot: certificate.json, report.md and the plots.

``run(robot, task, out)`` reads the task's ``[certify]`` settings, certifies the robot
(:func:`robocert.certifier.serial_certificate.certify_serial`) and writes into ``out``:

* ``certificate.json``: the certificate's ``to_dict()`` with the names of the plots and
  the ``source`` block of :mod:`robocert.provenance`;
* ``report.md``: the same for a control engineer (:mod:`robocert.report.serial`);
* PNG plots of every bound (:mod:`robocert.report.serial_figures`);
* ``proofs.npz`` and ``proofs.json``: the proof of every proven bound
  (:mod:`robocert.certifier.proof_record`), which ``robocert check`` verifies.

Settings, all optional, from the task's ``[certify]`` section: ``starts`` (IPOPT starts per
problem, 12), ``seed`` (0), ``samples`` (4000), ``verify_samples`` (20000),
``sigma_margin`` (0.02), ``grid_points`` (100000), ``christoffel_starts`` (2),
``c_threshold`` (1000: the number a class witness must exceed), ``plots`` (true), and the
interval branch and bound (:mod:`robocert.certifier.proven`) that adds a proven candidate to
each bound: ``branch_and_bound`` (true), ``bnb_rel_gap`` (0.01, in (0, 1)),
``bnb_max_boxes`` (150000: box budget of the searches for beta or c4, sigma1 and sigma2),
``bnb_christoffel_boxes`` (10000: budget per Christoffel symbol, one pass) and
``bnb_processes`` (2). The defaults keep the full PUMA 560 certificate near 40 s on two
cores.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from robocert.certifier.bounds import BoundOptions
from robocert.certifier.proof_record import write_proofs
from robocert.certifier.serial_certificate import SerialCertificate, certify_serial
from robocert.dynamics.serial import SerialRobot
from robocert.io import write_stage_json
from robocert.progress import Progress
from robocert.provenance import source_block
from robocert.report.serial import render_serial_report
from robocert.report.serial_figures import plot_bounds
from robocert.tasks import Task

__all__ = ["run", "read_options", "CERTIFY_KEYS"]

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


class _Bar:
    """A :class:`Progress` bar (on a terminal only) opened at the first report of work."""

    def __init__(self) -> None:
        self.bar: Progress | None = None

    def __call__(self, done: int, total: int, note: str) -> None:
        if self.bar is None:
            self.bar = Progress(total, "certify").__enter__()
        self.bar.update(done - self.bar.count, note)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)


def certify(robot: SerialRobot, task: Task, out: Path) -> SerialCertificate:
    """Certify ``robot`` with the task's settings and write the stage's files into ``out``.

    Returns the certificate with its ``plots`` and ``source``.
    """
    options, threshold, plots_on = read_options(task)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bar = _Bar()
    try:
        cert = certify_serial(robot, options, c_threshold=threshold, progress=bar)
    finally:
        bar.close()
    cert.plots = plot_bounds(robot, cert, out) if plots_on else {}
    cert.source = source_block(task)
    write_stage_json(out / "certificate.json", cert.to_dict())
    proofs = cert.proofs()
    write_proofs(out, proofs, {name: cert.bounds[name].value for name in proofs})
    (out / "report.md").write_text(render_serial_report(cert, cert.plots))
    return cert


def run(robot: SerialRobot, task: Task, out: Path) -> dict[str, Any]:
    """Certify ``robot`` with the [certify] settings of ``task``; write into ``out``.

    Writes ``certificate.json``, ``proofs.npz``, ``proofs.json``, ``report.md`` and the
    PNG plots in ``out`` (a staging folder) and returns the certificate dict (the content
    of ``certificate.json``).

    Raises:
        TaskFileError: bad [certify] settings.
        CertificateError: a prismatic joint needed for a local bound has no limits.
    """
    return certify(robot, task, out).to_dict()
