"""Sections 1.1, 2.3, 3.2.5 and 3.4.2 of the Gunawardana thesis: the RP robots.

Run: ``python examples/serial_rp_classes.py``. For each RP robot file prints the classes
BD / BGJ, the unboundedness witnesses of the robots outside a class, and for the robot of
Fig. 3.2 the local bound c4 of Theorem 3.3 against the true maximum of ||dg/dq|| over
|q2| <= 1.5 m (the thesis prints c4 = 78.97, eq. 3.48).
"""

from __future__ import annotations

from pathlib import Path

from certifier.serial_certificate import certify_robot
from dynamics import load_robot

ROBOTS = Path(__file__).resolve().parent / "robots"


def main() -> None:
    for name in ("rp_fig1_2", "rp_fig2_2", "rp_fig3_2", "rp_fig3_3", "rp_fig3_4"):
        robot = load_robot(ROBOTS / f"{name}.toml")
        cert, _ = certify_robot(robot)
        cl = cert["classes"]
        print(f"{robot.name}: BD = {cl['BD']}, BGJ = {cl['BGJ']}  ({cl['method']})")
        for key in ("BD_witness", "BGJ_witness"):
            if cl[key]:
                print(f"    {key}: {cl[key]['explanation']}")
        b = cert["bounds"]
        if "c4" in b:
            c4 = b["c4"]
            print(f"    c4 (Theorem 3.3) = {c4['formula']:.4f}, asserted (proven, local "
                  f"{c4['limits']}) = {c4['value']:.4f}, true max = {c4['attained']:.4f}")
        if b["gamma"]["value"] is not None:
            print(f"    gamma = {b['gamma']['value']:.6g}, beta = {b['beta']['value']:.6g}")


if __name__ == "__main__":
    main()
