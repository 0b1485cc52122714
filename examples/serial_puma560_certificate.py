"""Section 3.3.3 of the Gunawardana thesis: the PUMA 560 certificate.

Run: ``python examples/serial_puma560_certificate.py [OUT_DIR]`` (default
``out/puma560``; the same as ``robocert certify examples/robots/puma560.toml --out
out/puma560``). Prints beta of Lemma 3.5 (the thesis: 47.92), the true maximum of
||dg/dq|| and where it is attained, ||dg/dq|| at the thesis' maximiser (q2 = q3 = 90 deg,
q4 = q5 = 180 deg, found there by enumeration at about 7 degrees), and sigma1, sigma2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from certifier.bounds import gravity_jacobian_norm
from certifier.serial_certificate import run
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parent


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/puma560")
    task = load_task(ROOT / "robots" / "puma560.toml")
    robot = task.robot()
    cert = run(robot, task, out)
    b = cert["bounds"]
    beta = b["beta"]
    print(f"beta, Lemma 3.5 closed form: {beta['formula']:.4f} (thesis 47.92)")
    print(f"beta asserted (proven={beta['proven']}): {beta['value']:.4f}")
    print(f"max ||dg/dq|| = {beta['attained']:.4f} at q = "
          f"{np.round(np.degrees(beta['witness']), 2).tolist()} deg "
          f"(closed form {100 * (beta['formula'] / beta['attained'] - 1):.2f} % above)")
    seed_q = np.radians([0.0, 90.0, 90.0, 180.0, 180.0, 0.0])
    print(f"||dg/dq|| at the thesis' maximiser: {gravity_jacobian_norm(robot, seed_q):.4f}")
    for name in ("sigma1", "sigma2", "gamma"):
        r = b[name]
        print(f"{name}: value {r['value']:.5g} (proven={r['proven']}), attained "
              f"{r['attained']:.5g}")
    print(f"certificate, report and plots in {out}")


if __name__ == "__main__":
    main()
