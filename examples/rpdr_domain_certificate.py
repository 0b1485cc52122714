"""Domain-of-validity certificate of the Rice Planar Delta Robot (section 5.7 of the
Gunawardana thesis), through the Python API.

Reads examples/tasks/rpdr_circle.toml, certifies its box D', prints the steps of
section 5.5 next to the seed's numbers and writes certificate.json, report.md and
domain_manifold.png to the folder given (default ``rpdr_domain`` in
$ROBOCERT_EXAMPLE_OUT, else ``out/rpdr_domain``).

Run from the repository root: ``python examples/rpdr_domain_certificate.py [OUT]``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

if __name__ == "__main__":  # run as a script: import the packages of the repository root
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from robocert.certifier.domain import DomainSpec, certify_domain  # noqa: E402
from robocert.dynamics import load_robot  # noqa: E402
from robocert.io import output_dir  # noqa: E402
from robocert.pipeline.certify_domain import write_outputs  # noqa: E402
from robocert.report.domain import report_section  # noqa: E402
from robocert.tasks import load_task  # noqa: E402

TASK = Path(__file__).resolve().parent / "tasks" / "rpdr_circle.toml"


def main(out: Path) -> None:
    task = load_task(TASK)
    robot = load_robot(task.robot_path)
    spec = DomainSpec.from_task(task, robot)
    cert = certify_domain(robot, spec)
    print(report_section(cert))
    print(f"planner inputs: qdot_max = {cert.qdot_max:g} rad/s, r = {cert.r:.5g} rad, "
          f"Ti = {1e3 * cert.Ti:.4g} ms; simulator: m = {cert.m}")
    with output_dir(out) as stage:
        write_outputs(robot, task, cert, spec, stage)
    print(f"wrote {out}/certificate.json, report.md, domain_manifold.png")


if __name__ == "__main__":
    default = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", "out")) / "rpdr_domain"
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else default)
