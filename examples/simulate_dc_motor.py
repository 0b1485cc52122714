"""PD plus adaptive feedforward for a DC motor, section 5.6 of the Rueda Meza thesis.

tau = 0.1, K = 1, Kp = 1/4, Kv = 1, gamma = 1/2, lambda = 10, q_d = sin t,
q~(0) = 2, q~'(0) = 0, theta~(0) = (2, 2). Prints the position and parameter
errors over time and writes plots to ``dc_motor/`` in $ROBOCERT_EXAMPLE_OUT (default
``out/`` of the repository).

    python examples/simulate_dc_motor.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robocert.certifier.controllers import PDAdaptiveFeedforward, enforce
from robocert.dynamics.plants import load_dc_motor
from robocert.dynamics.simulate import Sinusoid, simulate
from robocert.report.simulation_figures import plot_figures

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    motor = load_dc_motor(ROOT / "examples" / "robots" / "dc_motor.toml")
    ctrl = PDAdaptiveFeedforward(motor, 0.25, 1.0, 0.5, 10.0, motor.theta + 2.0)
    print(enforce(ctrl.guarantee()))
    res = simulate(motor, ctrl, Sinusoid(1.0), 150.0, [-2.0], [1.0], f_s=None,
                   meta={"title": "DC motor, PD + adaptive feedforward"})
    out = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", ROOT / "out")) / "dc_motor"
    out.mkdir(parents=True, exist_ok=True)
    plot_figures(res, out, degrees=False, theta_true=motor.theta)
    for t in (0, 10, 25, 50, 100, 150):
        k = min(int(np.searchsorted(res.t, t)), len(res.t) - 1)
        th = res.z[k] - motor.theta
        print(f"t = {t:5.1f}: q~ = {res.error[k, 0]: .5f}, theta~ = ({th[0]: .5f}, "
              f"{th[1]: .5f})")


if __name__ == "__main__":
    main()
