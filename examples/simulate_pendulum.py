"""The pendulum experiments of section 4.6 of the Rueda Meza thesis (seed 001).

Computed feedforward alone (eq. 4.5) and PD plus computed feedforward (eq. 4.7)
with m = l = 1, g = 10, Kv = 1, q(0) = -3.43 rad: q_d = pi/2 with Kp = 0.1 and
10 (Figs. 3-4), q_d = sin t with Kp = 0.1 and 5 (Figs. 5-6). Writes plots to
``pendulum/`` in $ROBOCERT_EXAMPLE_OUT (default ``out/`` of the repository) and
prints where each run ends.

    python examples/simulate_pendulum.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robocert.certifier.controllers import ComputedFeedforward, PDComputedFeedforward
from robocert.dynamics import load_robot
from robocert.dynamics.simulate import SetPoint, Sinusoid, simulate
from robocert.report.simulation_figures import plot_simulation

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    robot = load_robot(ROOT / "examples" / "robots" / "pendulum.toml")
    out = Path(os.environ.get("ROBOCERT_EXAMPLE_OUT", ROOT / "out")) / "pendulum"
    out.mkdir(parents=True, exist_ok=True)
    res = simulate(robot, ComputedFeedforward(robot), SetPoint([0.0]), 20.0, [1.0], f_s=None,
                   meta={"title": "feedforward, q_d = 0, q(0) = 1"})
    plot_simulation(res, out / "feedforward.png", degrees=False)
    print(f"feedforward, q_d = 0, q(0) = 1: swings in [{res.q[:, 0].min():.4f}, "
          f"{res.q[:, 0].max():.4f}] rad (free pendulum, eq. 4.6)")
    runs = [("pi/2", SetPoint([np.pi / 2]), 0.1, "seed: q -> 69.44, q~ = -67.87"),
            ("pi/2", SetPoint([np.pi / 2]), 10.0, "seed: q -> q_d"),
            ("sin t", Sinusoid(1.0), 0.1, "seed: q~ regulates around 6.3"),
            ("sin t", Sinusoid(1.0), 5.0, "seed: q~ -> 0")]
    for label, ref, kp, seed in runs:
        res = simulate(robot, PDComputedFeedforward(robot, kp, 1.0), ref, 100.0, [-3.43],
                       f_s=None, meta={"title": f"PD + feedforward, q_d = {label}, Kp = {kp}"})
        plot_simulation(res, out / f"pd_ff_{label.replace('/', '_').replace(' ', '')}"
                                   f"_kp{kp:g}.png", degrees=False)
        tail = res.error[res.t > 80.0, 0]
        print(f"q_d = {label:5s} Kp = {kp:4g}: q(100) = {res.q[-1, 0]:9.4f}, "
              f"q~ over t > 80 in [{tail.min():.4f}, {tail.max():.4f}]   ({seed})")


if __name__ == "__main__":
    main()
