"""The closed-loop simulator against independent references: energy of the free
pendulum, a fine-step scipy solve of the same ODE, the linearised decay rate,
zero-order-hold convergence, encoder quantisation, and the closed-chain plant."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robocert.certifier.controllers import ComputedFeedforward, PDComputedFeedforward, PDGravity
from robocert.dynamics import load_robot
from robocert.dynamics.simulate import (
    Measurement,
    SetPoint,
    SetPointSchedule,
    SigmaSchedule,
    SimulationResult,
    Sinusoid,
    simulate,
)
from robocert.dynamics.simulation_result import ARRAY_FIELDS
from robocert.errors import CertificateError, SimulationError
from robocert.report.simulation_figures import plot_simulation

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"


@pytest.fixture(scope="module")
def pendulum():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "pendulum.toml")


@pytest.fixture(scope="module")
def rpdr():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "rpdr.toml")


def test_free_pendulum_energy(pendulum) -> None:  # type: ignore[no-untyped-def]
    # Feedforward with q_d = 0 leaves the free pendulum of eq. 4.6 (seed 001):
    # E = qd^2 / 2 + 10 (1 - cos q) is conserved.
    res = simulate(pendulum, ComputedFeedforward(pendulum), SetPoint([0.0]), 10.0, [2.0],
                   f_s=None, record_dt=0.01)
    energy = 0.5 * res.dq[:, 0] ** 2 + 10.0 * (1.0 - np.cos(res.q[:, 0]))
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * energy[0]
    assert not res.diverged


def test_feedforward_equilibria_two_n_pi(pendulum) -> None:  # type: ignore[no-untyped-def]
    # eq. 4.5: q~ = 2 n pi are equilibria for any constant q_d.
    qd = 0.7
    res = simulate(pendulum, ComputedFeedforward(pendulum), SetPoint([qd]), 5.0,
                   [qd - 2 * np.pi], f_s=None)
    np.testing.assert_allclose(res.error[:, 0], 2 * np.pi, atol=1e-9)


def test_analog_matches_scipy(pendulum) -> None:  # type: ignore[no-untyped-def]
    # PD + computed feedforward, q_d = sin t (eq. 4.11 written by hand) by a fine-step
    # scipy integration versus the CasADi CVODES run.
    kp, kv = 5.0, 1.0
    ctrl = PDComputedFeedforward(pendulum, kp, kv)
    res = simulate(pendulum, ctrl, Sinusoid(1.0), 8.0, [-3.43], f_s=None, record_dt=0.05)

    def rhs(t: float, x: np.ndarray) -> list[float]:
        qd, dqd, ddqd = np.sin(t), np.cos(t), -np.sin(t)
        tau = ddqd + 10 * np.sin(qd) + kp * (qd - x[0]) + kv * (dqd - x[1])
        return [x[1], tau - 10 * np.sin(x[0])]

    ref = solve_ivp(rhs, (0.0, 8.0), [-3.43, 0.0], t_eval=res.t, rtol=1e-12, atol=1e-12,
                    method="DOP853")
    np.testing.assert_allclose(res.q[:, 0], ref.y[0], atol=1e-6)
    np.testing.assert_allclose(res.u[:, 0], [
        -np.sin(t) + 10 * np.sin(np.sin(t)) + kp * (np.sin(t) - q) + kv * (np.cos(t) - dq)
        for t, q, dq in zip(res.t, res.q[:, 0], res.dq[:, 0], strict=True)], atol=1e-9)


def test_zero_order_hold_converges_to_analog(pendulum) -> None:  # type: ignore[no-untyped-def]
    # The sampled loop differs from the analog one by O(T_s): halving T_s halves the gap.
    ctrl = PDComputedFeedforward(pendulum, 10.0, 1.0)
    ana = simulate(pendulum, ctrl, SetPoint([np.pi / 2]), 2.0, [0.0], f_s=None,
                   record_dt=0.01)
    gaps = []
    for fs in (200.0, 400.0):
        dig = simulate(pendulum, ctrl, SetPoint([np.pi / 2]), 2.0, [0.0], f_s=fs)
        step = int(fs * 0.01)
        gaps.append(np.max(np.abs(dig.q[::step, 0] - ana.q[:, 0])))
    assert 1.7 < gaps[0] / gaps[1] < 2.3
    assert gaps[1] < 3e-2


def test_linearised_decay_rate(pendulum) -> None:  # type: ignore[no-untyped-def]
    # Near q_d = pi/2 eq. 4.11 linearises to s'' + Kv s' + (Kp + 10 cos(pi/2)) s = 0:
    # with Kp = 10, Kv = 1 the envelope decays like exp(-t / 2).
    res = simulate(pendulum, PDComputedFeedforward(pendulum, 10.0, 1.0),
                   SetPoint([np.pi / 2]), 30.0, [np.pi / 2 - 0.01], f_s=None, record_dt=0.01)
    t, e = res.t, res.error[:, 0]
    late = (t > 10.0) & (t < 25.0)
    peaks = [i for i in np.flatnonzero(late)[1:-1] if abs(e[i]) >= abs(e[i - 1])
             and abs(e[i]) >= abs(e[i + 1])]
    rate = np.polyfit(t[peaks], np.log(np.abs(e[peaks])), 1)[0]
    assert rate == pytest.approx(-0.5, abs=0.01)


def test_pd_feedforward_seed_figure_3(pendulum) -> None:  # type: ignore[no-untyped-def]
    # Fig. 3 of section 4.6 of seed 001: Kp = 0.1 ends at q = 69.44, an equilibrium
    # of eq. 4.12 (K_p s + 10 (sin q_d - sin(q_d - s)) = 0 with s = q_d - q).
    res = simulate(pendulum, PDComputedFeedforward(pendulum, 0.1, 1.0),
                   SetPoint([np.pi / 2]), 100.0, [-3.43], f_s=None, record_dt=0.05)
    s = res.error[-1, 0]
    assert res.q[-1, 0] == pytest.approx(69.44, abs=0.01)
    assert 0.1 * s + 10 * (np.sin(np.pi / 2) - np.sin(np.pi / 2 - s)) == pytest.approx(
        0.0, abs=1e-6)
    assert abs(s) <= 2 * 10 / 0.1      # eq. 4.13


def test_encoder_quantisation(pendulum) -> None:  # type: ignore[no-untyped-def]
    res = simulate(pendulum, PDComputedFeedforward(pendulum, 10.0, 1.0),
                   SetPoint([0.3]), 0.5, [0.123456], f_s=500.0,
                   measurement=Measurement(encoder_cpr=4000, velocity="filtered",
                                           cutoff=50.0))
    step = 2 * np.pi / 4000
    counts = res.q_meas[:, 0] / step
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.max(np.abs(res.q_meas[:, 0] - res.q[:-1, 0])) <= step / 2 + 1e-12


def test_save_load_roundtrip(pendulum, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    res = simulate(pendulum, PDGravity(pendulum, 20.0, 2.0), SetPoint([1.0]), 0.2, [0.0],
                   f_s=100.0, meta={"note": "x"})
    back = SimulationResult.load(res.save(tmp_path / "s.npz"))
    np.testing.assert_array_equal(back.q, res.q)
    np.testing.assert_array_equal(back.u, res.u)
    assert back.meta["note"] == "x" and back.meta["f_s"] == 100.0
    assert plot_simulation(res, tmp_path / "s.png").stat().st_size > 1000


def test_result_dict_round_trip(rpdr, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # A closed chain in "hold" mode: the sigma errors are nan between initiations, which
    # the dict writes as null and from_dict reads back as nan.
    q0 = np.radians([-120.0, -130.0])
    res = simulate(rpdr, PDGravity(rpdr, 11.0, 1.0), SetPoint(q0 + 0.01), 0.02, q0,
                   f_s=1000.0, sigma=SigmaSchedule(0.002, 4, "hold"), integrator="rk",
                   meta={"note": "x"})
    data = res.to_dict()
    assert data["sigma_error_before"][1] == [None, None]          # no initiation at k = 1
    assert data["meta"]["T_i"] == 0.002 and data["meta"]["m"] == 4
    back = SimulationResult.from_dict(json.loads(json.dumps(data)))
    for name in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name), err_msg=name)
    assert back.sigma_initiated.dtype == bool and back.sigma_initiated[::2].all()
    assert not back.sigma_initiated[1::2].any()
    assert back.to_dict() == data and back.meta["note"] == "x"
    # the .npz holds the same
    assert SimulationResult.load(res.save(tmp_path / "s.npz")).to_dict() == data
    broken = dict(data)
    broken.pop("q_d")
    with pytest.raises(CertificateError, match=r"^simulation result: missing field 'q_d'$"):
        SimulationResult.from_dict(broken)
    with pytest.raises(CertificateError, match=r"field 'diverged' must be true or false"):
        SimulationResult.from_dict({**data, "diverged": "no"})
    with pytest.raises(CertificateError, match=r"field 't' must be a 1-dimensional array"):
        SimulationResult.from_dict({**data, "t": data["q"]})


def test_schedule_reference() -> None:
    ref = SetPointSchedule([[0.0, 1.0], [2.0, 3.0]], hold=0.5)
    q, dq, _ = ref.at(np.array([0.0, 0.49, 0.5, 1.2, 1.6]))
    np.testing.assert_array_equal(q[:, 0], [0.0, 0.0, 2.0, 0.0, 2.0])
    assert not dq.any()


def test_input_errors(pendulum) -> None:  # type: ignore[no-untyped-def]
    ctrl = PDGravity(pendulum, 20.0, 2.0)
    with pytest.raises(SimulationError, match="t_end must be > 0"):
        simulate(pendulum, ctrl, SetPoint([0.0]), 0.0, [0.0])
    with pytest.raises(SimulationError, match="the reference has 2 joints"):
        simulate(pendulum, ctrl, SetPoint([0.0, 1.0]), 1.0, [0.0])
    with pytest.raises(SimulationError, match="need a sampled controller"):
        simulate(pendulum, ctrl, SetPoint([0.0]), 1.0, [0.0], f_s=None,
                 measurement=Measurement(encoder_cpr=1000))
    with pytest.raises(SimulationError, match="velocity must be 'exact' or 'filtered'"):
        Measurement(velocity="magic")
    with pytest.raises(SimulationError, match="integrator must be 'cvodes' or 'rk'"):
        simulate(pendulum, ctrl, SetPoint([0.0]), 0.1, [0.0], integrator="euler")


def test_closed_chain_plant_stays_on_manifold(rpdr) -> None:  # type: ignore[no-untyped-def]
    # PD + gravity on the RPDR: the plant's q' keeps phi(q') = 0, the controller's
    # sigma (eq. 5.3, T_i = T_s) agrees with Newton's, and the set point is reached.
    q0, qd = np.radians([-150.0, -160.0]), np.radians([-90.0, -100.0])
    res = simulate(rpdr, PDGravity(rpdr, 11.0, [0.65, 0.6]), SetPoint(qd), 0.6, q0,
                   f_s=2000.0, integrator="rk")
    phi = np.array([np.linalg.norm(rpdr.phi(x)) for x in res.q_full])
    assert phi.max() < 1e-10
    exact = rpdr.sigma(res.q[-1], res.q_full[-1], method="newton").q_full
    np.testing.assert_allclose(res.q_full[-1], exact, atol=1e-10)
    assert np.max(np.abs(res.error[-1])) < np.radians(0.2)
    assert np.nanmax(np.abs(res.sigma_error_after)) < 1e-12


def test_closed_chain_energy_balance(rpdr) -> None:  # type: ignore[no-untyped-def]
    # Feedforward with a fixed q_d applies the constant u = g(sigma(q_d)); without
    # friction the change of kinetic + potential energy of the free system equals the
    # work u . (q - q0) of that torque (power balance of eq. 1.7 under the constraints).
    qd = np.radians([-120.0, -130.0])
    res = simulate(rpdr, ComputedFeedforward(rpdr), SetPoint(qd), 0.3, qd + 0.05,
                   f_s=1000.0, integrator="cvodes")
    u = res.u[0]
    energy = np.array([rpdr.V(x) + rpdr.sym.kinetic_energy_full(
        x, rpdr.rho(x) @ dq).full().item() for x, dq in zip(res.q_full, res.dq, strict=True)])
    work = (res.q - res.q[0]) @ u
    np.testing.assert_allclose(energy - energy[0], work, atol=1e-7)


def test_sigma_schedule_errors(rpdr) -> None:  # type: ignore[no-untyped-def]
    q0 = np.radians([-120.0, -130.0])
    ctrl = PDGravity(rpdr, 11.0, 1.0)
    with pytest.raises(SimulationError, match="whole multiple of the sampling period"):
        simulate(rpdr, ctrl, SetPoint(q0), 0.01, q0, f_s=1000.0,
                 sigma=SigmaSchedule(0.0015, 8))
    with pytest.raises(SimulationError, match="sigma mode must be"):
        SigmaSchedule(0.001, 8, "sometimes")
    with pytest.raises(SimulationError, match="not available for closed chains"):
        simulate(rpdr, ctrl, SetPoint(q0), 0.01, q0, f_s=None)
