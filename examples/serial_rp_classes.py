"""Sections 1.1, 2.3, 3.2.5 and 3.4.2 of the Gunawardana thesis: the RP robots.

Run: ``python examples/serial_rp_classes.py``. For each RP robot file prints the classes
BD / BGJ, the unboundedness witnesses of the robots outside a class, and for the robot of
Fig. 3.2 the local bound c4 of Theorem 3.3 against the true maximum of ||dg/dq|| over
|q2| <= 1.5 m, beside the value the thesis prints (eq. 3.48).
"""

from __future__ import annotations

from pathlib import Path

from robocert.certifier.serial_certificate import certify_serial
from robocert.dynamics import load_robot
from robocert.report.serial import seed_value

ROBOTS = Path(__file__).resolve().parent / "robots"


def main() -> None:
    for name in ("rp_fig1_2", "rp_fig2_2", "rp_fig3_2", "rp_fig3_3", "rp_fig3_4"):
        robot = load_robot(ROBOTS / f"{name}.toml")
        cert = certify_serial(robot)
        cl = cert.classes
        print(f"{robot.name}: BD = {cl.bd}, BGJ = {cl.bgj}  ({cl.method})")
        for key, witness in (("BD_witness", cl.bd_witness), ("BGJ_witness", cl.bgj_witness)):
            if witness:
                print(f"    {key}: {witness['explanation']}")
        c4 = cert.c4
        if c4 is not None:
            seed = seed_value(cert.to_dict(), cert.robot, "bounds.c4.formula")
            thesis = f" (thesis {seed.printed})" if seed is not None else ""
            print(f"    c4 (Theorem 3.3) = {c4.formula:.4f}{thesis}, asserted "
                  f"(proven, local {c4.limits}) = {c4.value:.4f}, true max = "
                  f"{c4.attained:.4f}")
        if cert.gamma.value is not None:
            print(f"    gamma = {cert.gamma.value:.6g}, beta = {cert.beta.value:.6g}")


if __name__ == "__main__":
    main()
