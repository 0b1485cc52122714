"""Section 2.4 of the Gunawardana thesis: gamma of the RR arm of Fig. 2.3 (Theorem 2.1).

Run: ``python examples/serial_rr_gamma.py [OUT_DIR]`` (default ``rr`` in
$ROBOCERT_EXAMPLE_OUT, else ``out/rr``). Prints Theorem 2.1's proven ||P_bar|| next to
the closed form 1.8478 m2 a1 lc2, the certified gamma (the tighter Frobenius bound
sqrt(3) m2 a1 lc2, also proven) and the attained max ||C(q, qdot)|| over unit qdot, and
writes the full certificate with its plots.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from robocert.dynamics import load_robot
from robocert.pipeline.certify_serial import certify
from robocert.report.serial import seed_value
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parent


def main() -> None:
    default = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", "out")) / "rr"
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    task = load_task(ROOT / "robots" / "rr.toml")
    cert = certify(load_robot(task.robot_path), task, out)
    gam = cert.gamma
    m2, a1, lc2 = 0.25, 0.7, 3.0  # examples/robots/rr.toml, as in section 2.4
    seed = seed_value(cert.to_dict(), cert.robot, "bounds.gamma.formula")
    printed = seed.printed if seed is not None else "-"
    print(f"closed form ||P_bar|| = sqrt(2 + sqrt(2)) m2 a1 lc2 (thesis: {printed}) = "
          f"{np.sqrt(2 + np.sqrt(2)) * m2 * a1 * lc2:.6f}; Theorem 2.1 (proven) "
          f"= {gam.formula:.6f}")
    print(f"certified gamma (proven={gam.proven}, {gam.details.get('value_from', '')}) = "
          f"{gam.value:.6f}; the Frobenius bound sqrt(3) m2 a1 lc2 = "
          f"{np.sqrt(3.0) * m2 * a1 * lc2:.6f}")
    print(f"attained max ||C(q, qdot)||, ||qdot|| = 1: {gam.attained:.6f} at q = "
          f"{np.round(gam.witness, 4).tolist()}, qdot = "
          f"{np.round(gam.details['witness_qdot'], 4).tolist()}")
    print(f"certificate and plots in {out}")


if __name__ == "__main__":
    main()
