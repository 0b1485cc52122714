"""Section 3.3.3 of the Gunawardana thesis: the PUMA 560 certificate.

Run: ``python examples/serial_puma560_certificate.py [OUT_DIR]`` (default
``puma560`` in $ROBOCERT_EXAMPLE_OUT, else ``out/puma560``; the same as ``robocert
certify examples/robots/puma560.toml --out out/puma560``). Prints beta of Lemma 3.5 beside
the thesis' printed value, the true maximum of ||dg/dq|| and where it is attained,
||dg/dq|| at the thesis' maximiser (q2 = q3 = 90 deg, q4 = q5 = 180 deg, found there by
enumeration at about 7 degrees), and sigma1, sigma2, gamma.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from robocert.certifier.bounds import gravity_jacobian_norm
from robocert.dynamics import load_robot
from robocert.pipeline.certify_serial import certify
from robocert.report.serial import seed_value
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parent


def main() -> None:
    default = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", "out")) / "puma560"
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    task = load_task(ROOT / "robots" / "puma560.toml")
    robot = load_robot(task.robot_path)
    cert = certify(robot, task, out)
    beta = cert.beta
    seed = seed_value(cert.to_dict(), cert.robot, "bounds.beta.formula")
    thesis = f" (thesis {seed.printed})" if seed is not None else ""
    print(f"beta, Lemma 3.5 closed form: {beta.formula:.4f}{thesis}")
    print(f"beta asserted (proven={beta.proven}): {beta.value:.4f}")
    print(f"max ||dg/dq|| = {beta.attained:.4f} at q = "
          f"{np.round(np.degrees(beta.witness), 2).tolist()} deg "
          f"(closed form {100 * (beta.formula / beta.attained - 1):.2f} % above)")
    # the thesis' maximiser: q2 = q3 = 90 deg, q4 = q5 = 180 deg (q1, q6 do not matter)
    seed_q = np.radians([0.0, 90.0, 90.0, 180.0, 180.0, 0.0])
    print(f"||dg/dq|| at the thesis' maximiser: {gravity_jacobian_norm(robot, seed_q):.4f}")
    for r in (cert.sigma1, cert.sigma2, cert.gamma):
        print(f"{r.name}: value {r.value:.5g} (proven={r.proven}), attained {r.attained:.5g}")
    print(f"certificate, report and plots in {out}")


if __name__ == "__main__":
    main()
