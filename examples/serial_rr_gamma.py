"""Section 2.4 of the Gunawardana thesis: gamma of the RR arm of Fig. 2.3 (Theorem 2.1).

Run: ``python examples/serial_rr_gamma.py [OUT_DIR]`` (default ``out/rr``). Prints the
proven gamma = ||P_bar|| next to the closed form 1.8478 m2 a1 lc2 and the attained
max ||C(q, qdot)|| over unit qdot, and writes the full certificate with its plots.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from certifier.serial_certificate import run
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parent


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/rr")
    task = load_task(ROOT / "robots" / "rr.toml")
    cert = run(task.robot(), task, out)
    gam = cert["bounds"]["gamma"]
    m2, a1, lc2 = 0.25, 0.7, 3.0
    print(f"closed form  1.8478 m2 a1 lc2 = {np.sqrt(2 + np.sqrt(2)) * m2 * a1 * lc2:.6f}")
    print(f"certified gamma (proven={gam['proven']}) = {gam['value']:.6f}")
    print(f"attained max ||C(q, qdot)||, ||qdot|| = 1: {gam['attained']:.6f} at q = "
          f"{np.round(gam['witness'], 4).tolist()}, qdot = "
          f"{np.round(gam['details']['witness_qdot'], 4).tolist()}")
    print(f"certificate and plots in {out}")


if __name__ == "__main__":
    main()
