"""PUMA 560 dynamics at a configuration, checked against Newton-Euler and energy.

Loads ``examples/robots/puma560.toml`` (Table 3.3 of the Gunawardana thesis),
evaluates D(q), C(q, qdot), g(q) and dg/dq, and shows three properties the
control results rely on: D symmetric positive definite (property 1.3),
Ddot - 2C skew symmetric (property 1.2) and tau linear in the parameters
(property 1.4, via the regressor).

Run: ``python examples/dynamics_puma560.py``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robocert.dynamics import SerialRobot, load_robot


def main() -> None:
    robot = load_robot(Path(__file__).parent / "robots" / "puma560.toml")
    if not isinstance(robot, SerialRobot):
        raise SystemExit(f"expected a serial robot, got {type(robot).__name__}")
    print(robot)
    q = np.radians([10.0, -45.0, 60.0, 20.0, 30.0, -15.0])  # rad
    dq = np.array([0.5, -0.3, 0.8, 1.0, -0.6, 0.2])  # rad/s
    ddq = np.array([1.0, 0.5, -0.5, 0.2, 0.1, -0.3])  # rad/s^2

    dmat = robot.D(q)  # kg m^2
    eig = np.linalg.eigvalsh(dmat)
    print(f"\neigenvalues of D(q) [kg m^2]: {np.round(eig, 4)}")

    h = 1e-6
    ddot = (robot.D(q + h * dq) - robot.D(q - h * dq)) / (2 * h)
    skew = ddot - 2 * robot.C(q, dq)
    print(f"max |N + N^T| for N = Ddot - 2C: {np.abs(skew + skew.T).max():.2e}")

    tau = robot.inverse_dynamics(q, dq, ddq)  # N m, Newton-Euler
    tau_lagrange = dmat @ ddq + robot.C(q, dq) @ dq + robot.g(q)
    tau_regressor = robot.regressor(q, dq, ddq) @ robot.parameters
    print(f"tau (Newton-Euler)       [N m]: {np.round(tau, 4)}")
    print(f"|tau_NE - tau_Lagrange|       : {np.abs(tau - tau_lagrange).max():.2e}")
    print(f"|tau_NE - Y theta|            : {np.abs(tau - tau_regressor).max():.2e}")
    print(f"||dg/dq(q)|| [N m/rad]        : {np.abs(np.linalg.eigvalsh(robot.dg(q))).max():.4f}")


if __name__ == "__main__":
    main()
