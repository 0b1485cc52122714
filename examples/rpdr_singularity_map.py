"""Singularity map of the Rice Planar Delta Robot (Fig. 4.4 of the Gunawardana thesis).

For every (q1, q2) in [-180, 180] deg and each assembly mode of eq. 4.23 the
closed-form sigma gives q', and |det psi_q'| / (a3 a4) = |sin(q1 + q3 - q2 - q4)|
is drawn; grey marks actuated positions with no assembly. The red curve is the
type-1 singular set (n odd: links 3 and 4 stretched, the edge of the
workspace), the magenta circles the two type-2 singularities (n even: the
elbows coincide), the dashed box the PD region D of section 4.3. The
parameters are read from examples/robots/rpdr.toml.

Run: python examples/rpdr_singularity_map.py [output.png] [--grid 361]
(default output: rpdr_singularity_map.png in $ROBOCERT_EXAMPLE_OUT, else here)
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):
    sys.path.insert(0, str(ROOT))

from robocert.dynamics import ClosedChainRobot, load_robot  # noqa: E402
from robocert.dynamics.rpdr import rpdr_params_from_robot  # noqa: E402
from robocert.report.rpdr_figures import plot_singularity_map  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", ".")) / "rpdr_singularity_map.png"
    parser.add_argument("output", nargs="?", default=str(default))
    parser.add_argument("--grid", type=int, default=361, help="grid points per axis")
    args = parser.parse_args()
    robot = load_robot(ROOT / "examples" / "robots" / "rpdr.toml", compiled=False)
    if not isinstance(robot, ClosedChainRobot):
        raise SystemExit(f"expected a closed-chain robot, got {type(robot).__name__}")
    path = plot_singularity_map(rpdr_params_from_robot(robot), args.output, n_grid=args.grid)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
