"""The controller family: gain validation, certified conditions (refusal and override),
and closed loops against closed forms and an independent scipy model."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robocert.certifier.controllers import (
    CONTROLLERS,
    NOT_EXACT_MODEL,
    InverseDynamics,
    PDAdaptiveFeedforward,
    PDComputedFeedforward,
    PDGravity,
    TomeiAdaptivePD,
    Unmodelled,
    enforce,
)
from robocert.certifier.domain import DomainSpec, certify_domain
from robocert.certifier.domain_spec import Box
from robocert.certifier.speed_map_result import SpeedCell, SpeedMap
from robocert.certifier.verification import verify
from robocert.certifier.verification_map import MAP_SPEED_PLANNED, map_speed_along
from robocert.dynamics import load_robot
from robocert.dynamics.plants import DCMotor, load_dc_motor
from robocert.dynamics.simulate import SetPoint, Sinusoid, simulate
from robocert.errors import ControllerGainError, ModelError, RobotFileError
from robocert.tasks import load_task

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
TASKS = ROBOTS.parent / "tasks"


@pytest.fixture(scope="module")
def rr():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "rr.toml")


@pytest.fixture(scope="module")
def pendulum():  # type: ignore[no-untyped-def]
    return load_robot(ROBOTS / "pendulum.toml")


def test_family_names() -> None:
    assert set(CONTROLLERS) == {"pd_gravity", "feedforward", "pd_feedforward",
                                "inverse_dynamics", "tomei", "pd_adaptive_ff"}


def test_gain_validation(rr) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ControllerGainError, match="Kv positive definite"):
        PDGravity(rr, 10.0, [1.0, -1.0])
    with pytest.raises(ControllerGainError, match="Kp is a scalar, 2 numbers or 2x2"):
        PDGravity(rr, [1.0, 2.0, 3.0], 1.0)
    with pytest.raises(ControllerGainError, match="Kd positive definite"):
        InverseDynamics(rr, 100.0, 0.0)
    with pytest.raises(ControllerGainError, match="delta > 0"):
        TomeiAdaptivePD(rr, 30.0, 5.0, delta=-1.0, omega=1.0)


def test_pd_gravity_refused_and_override(pendulum) -> None:  # type: ignore[no-untyped-def]
    # beta = m g l = 10 for the pendulum: Kp = 9 violates eq. 1.5, Kp = 11 satisfies it.
    good = PDGravity(pendulum, 11.0, 1.0).guarantee(beta=10.0)
    assert good.holds is True and good.values["beta"] == 10.0
    bad = PDGravity(pendulum, 9.0, 1.0).guarantee(beta=10.0)
    assert bad.holds is False
    with pytest.raises(ControllerGainError, match=r"k_pi > beta .*lambda_min\(Kp\)=9.0, "
                                                  r"beta=10.0 \(refused; set override"):
        enforce(bad)
    assert enforce(bad, override=True).holds is False
    assert PDGravity(pendulum, 9.0, 1.0).guarantee().holds is None
    # An unproven beta (an attained value, i.e. a lower estimate of the maximum) certifies
    # nothing when Kp exceeds it, and still refutes Kp below it (every proven bound is
    # at least as large).
    est = PDGravity(pendulum, 11.0, 1.0).guarantee(beta=10.0, beta_note="sampled",
                                                   beta_proven=False)
    assert est.holds is None and est.proven is False and est.note.startswith("not certified")
    assert est.values == {"lambda_min(Kp)": 11.0, "beta": 10.0}
    enforce(est)
    low = PDGravity(pendulum, 9.0, 1.0).guarantee(beta=10.0, beta_proven=False)
    assert low.holds is False and "lower estimate" in low.note


def test_pd_gravity_puma_and_rr_reach_set_point() -> None:
    # Theorem 4.1 / Takegaki-Arimoto: with exact g(q_d) the only equilibrium for
    # lambda_min(Kp) > beta is q = q_d.
    for name, kp, kv, t_end in (("rr.toml", 40.0, 8.0, 12.0), ("puma560.toml", 400.0, 30.0,
                                                                4.0)):
        robot = load_robot(ROBOTS / name)
        qd = np.linspace(0.3, -0.4, robot.n)
        res = simulate(robot, PDGravity(robot, kp, kv), SetPoint(qd), t_end,
                       np.zeros(robot.n), f_s=None, record_dt=0.05)
        assert np.max(np.abs(res.error[-1])) < 1e-3, name


def test_inverse_dynamics_closed_form(rr) -> None:  # type: ignore[no-untyped-def]
    # Exact model: e'' + Kd e' + Kp e = 0. Kp = 100, Kd = 20 (critically damped,
    # double root -10) from e(0) = e0, e'(0) = 0: e = e0 (1 + 10 t) exp(-10 t).
    ref = Sinusoid([0.5, 0.3], [1.0, 2.0])
    e0 = np.array([0.05, -0.02])
    qd0, dqd0, _ = ref.at(np.zeros(1))
    res = simulate(rr, InverseDynamics(rr, 100.0, 20.0), ref, 1.0, qd0[0] - e0, dqd0[0],
                   f_s=None, record_dt=0.01)
    expect = e0[None, :] * ((1 + 10 * res.t) * np.exp(-10 * res.t))[:, None]
    np.testing.assert_allclose(res.error, expect, atol=1e-7)


def test_inverse_dynamics_with_friction_is_not_certified(rr) -> None:  # type: ignore[no-untyped-def]
    # Viscous friction F_v = 0.5 N m s/rad on joint 2, which the law does not compensate:
    # the plant is D qdd + C qd + g + F_v qd = u, so qdd = v - D^-1 F_v qd and the error
    # leaves the exact-model closed form e0 (1 + 10 t) exp(-10 t). The run is compared
    # with that equation solved by scipy, and the guarantee says the exact-model
    # condition does not apply.
    ref = Sinusoid([0.5, 0.3], [1.0, 2.0])
    e0 = np.array([0.05, -0.02])
    qd0, dqd0, _ = ref.at(np.zeros(1))
    kp, kd, fv = 100.0, 20.0, np.array([0.0, 0.5])
    ctrl = InverseDynamics(rr, kp, kd)
    run = verify(rr, ctrl, ref, t_end=1.0, q0=qd0[0] - e0, dq0=dqd0[0], f_s=None,
                 record_dt=0.01, viscous=fv)
    res = run.simulation
    assert res is not None and res.meta["viscous"].tolist() == fv.tolist()

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:2], x[2:]
        qd, dqd, ddqd = (a[0] for a in ref.at(np.array([t])))
        v = ddqd + kd * (dqd - dq) + kp * (qd - q)
        return np.concatenate([dq, v - np.linalg.solve(rr.D(q), fv * dq)])

    sol = solve_ivp(rhs, (0.0, 1.0), np.concatenate([qd0[0] - e0, dqd0[0]]), t_eval=res.t,
                    rtol=1e-11, atol=1e-12, method="DOP853")
    np.testing.assert_allclose(res.q, sol.y[:2].T, atol=1e-7)
    exact = e0[None, :] * ((1 + 10 * res.t) * np.exp(-10 * res.t))[:, None]
    assert np.max(np.abs(res.error - exact)) > 0.01     # 0.012 and 0.015 rad here
    g = run.guarantee
    assert g.holds is None and g.proven is True and run.within_guarantee is None
    assert g.note.startswith(NOT_EXACT_MODEL + ": the simulated loop has viscous friction "
                             "F_v = 0.5 N m s/rad at joint 2 (")
    assert g.values["viscous"].tolist() == [0.0, 0.5]
    assert "exact model" in g.condition and g.values["lambda_min(Kd)"] == kd
    # the same law on the plant without friction: the exact model, certified
    free = verify(rr, ctrl, ref, t_end=0.1, q0=qd0[0] - e0, dq0=dqd0[0], f_s=None,
                  record_dt=0.01)
    assert free.guarantee.holds is True and free.within_guarantee is True
    assert ctrl.guarantee(unmodelled=Unmodelled()).holds is True


def test_inverse_dynamics_theorem_5_2() -> None:
    # The seed's printed constants (r = 0.0066 rad, Ti_max = 1.1 ms, m = 8), taken as a
    # proven certificate only to exercise the comparisons; the real ones follow below.
    robot = load_robot(ROBOTS / "rpdr.toml")
    ctrl = InverseDynamics(robot, 900.0, 60.0)
    seed = {"Ti_max": 1.1e-3, "m": 8, "r": 0.0066}
    dom = {**seed, "proven": True, "restart": {"valid": True, **seed}}
    ok = ctrl.guarantee(T_i=1e-3, m=8, domain=dom, qdot_peak=6.0, qdot_source="the test")
    assert ok.holds is True and "||qdot_d|| from the test" in ok.condition
    assert ok.values["r_over_T_i"] == pytest.approx(6.6)
    late = ctrl.guarantee(T_i=1e-2, m=8, domain=dom, qdot_peak=6.0)
    assert late.holds is False
    with pytest.raises(ControllerGainError, match=r"m >= m_cert \(eq. 5.24\) and max "
                                                  r"\|\|qdot_d\|\| <= r / T_i.*T_i=0.01"):
        enforce(late)
    # A plant term the law does not model leaves a passed comparison uncertified and a
    # failed one refused.
    coulomb = Unmodelled(("Coulomb friction F_c = 0.1 N m at q'_1 (link1)",),
                         {"coulomb": [0.1, 0.0, 0.0, 0.0]})
    off = ctrl.guarantee(T_i=1e-3, m=8, domain=dom, qdot_peak=6.0, qdot_source="the test",
                         unmodelled=coulomb)
    assert off.holds is None and off.condition == ok.condition
    assert off.values == {**ok.values, "coulomb": [0.1, 0.0, 0.0, 0.0]}
    assert off.note.startswith(f"{NOT_EXACT_MODEL}: the simulated loop has Coulomb "
                               "friction F_c = 0.1 N m at q'_1 (link1), which the law")
    assert off.note.endswith("The comparison of Theorem 5.2 (the iteration (5.3) then "
                             "reaches the tolerance e of the certificate) holds, for "
                             "information")
    with pytest.raises(ControllerGainError, match=r"T_i=0.01"):
        enforce(ctrl.guarantee(T_i=1e-2, m=8, domain=dom, qdot_peak=6.0, unmodelled=coulomb))
    # Without the reference's speed, eq. 5.23 is checked with the certificate's Ti_max.
    slow = ctrl.guarantee(T_i=2e-3, m=8, domain=dom)
    assert slow.holds is False and slow.values["Ti_max"] == 1.1e-3
    assert "assumed by the certificate" in slow.condition
    assert ctrl.guarantee(T_i=1e-3, m=8, domain=dom).holds is True
    assert ctrl.guarantee(T_i=1e-3, m=7, domain=dom).holds is False
    assert ctrl.guarantee(T_i=1e-3, m=8).holds is None
    # a domain dict without proven flags counts as not proven
    bare = ctrl.guarantee(T_i=1e-3, m=8, domain=seed)
    assert bare.holds is None and bare.proven is False
    # proven, but without a restart block: the loop's restarts are not covered
    exact = ctrl.guarantee(T_i=1e-3, m=8, domain={**seed, "proven": True}, qdot_peak=1.0)
    assert exact.holds is None and "Theorem 5.2 as printed (exact starts) does not cover" \
        in exact.note


def _two_cell_map(r2: float = 0.01) -> SpeedMap:
    """Cells q1 in [-1, 0] (r*(K) = 0.004 rad, m* = 7) and [0, 1] (``r2`` rad, m* = 9) of
    the box [-1, 1]^2, global r* = 0.003 rad (m* = 6): R(K) = 0.004 and r2 rad."""
    def cell(lo: float, hi: float, r: float, m: int) -> SpeedCell:
        box = Box(np.array([lo, -1.0]), np.array([hi, 1.0]))
        return SpeedCell(box.lower, box.upper, 2.0, 2.0, 1.0, 1.0, box.grown(0.1), 0.1, 0.1,
                         r, m, {"valid": True, "r": r, "m": m}, True, "test")

    return SpeedMap("test", (2, 1), Box(-np.ones(2), np.ones(2)), 2, 0.5, 1e-3, 1e-3, 0.003,
                    6, {"valid": True, "r": 0.003, "m": 6}, 2.0, 1.0, True,
                    (cell(-1.0, 0.0, 0.004, 7), cell(0.0, 1.0, r2, 9)), 0.0)


def _crossing_rule(q1: np.ndarray) -> np.ndarray:
    """L(q) of :func:`_two_cell_map` written out: 0.004 rad in the first cell and within
    0.004 rad of it (the second cell's R = 0.01 never bounds below that), else 0.01."""
    return np.where(q1 <= 0.004, 0.004, 0.01)


def test_inverse_dynamics_condition_reads_the_speed_map() -> None:
    # q1 = 0.8 sin(t - 1) crosses from the first cell into the second at t = 1 s, where
    # it is fastest (0.8 rad/s). Theorem 5.2K: ||qdot_d|| <= L(q_d) / T_i, so T_i <=
    # 0.004 / 0.8 = 5 ms; the reference visits both cells, so m >= 9.
    smap, robot = _two_cell_map(), load_robot(ROBOTS / "rpdr.toml")
    ref = Sinusoid([0.8, 0.0], 1.0, -1.0, n=2)
    along = map_speed_along(smap, True, ref, 3.0)
    ts = np.unique(np.linspace(0.0, 3.0, 2001))
    q1, speed = 0.8 * np.sin(ts - 1.0), np.abs(0.8 * np.cos(ts - 1.0))
    k = int(np.argmax(speed / _crossing_rule(q1)))
    assert along.peak == pytest.approx(np.max(speed), rel=1e-12)
    assert along.speed == pytest.approx(speed[k], rel=1e-12) and along.radius == 0.004
    assert along.cell == 0 and along.m_required == 9 and along.where == f"t = {ts[k]:.6g} s"
    ctrl = InverseDynamics(robot, 900.0, 60.0)
    dom = {"Ti_max": 1e-3, "m": 6, "r": 0.003, "proven": True,
           "restart": {"valid": True, "Ti_max": 1e-3, "m": 6, "r": 0.003}}
    ok = ctrl.guarantee(T_i=4.9e-3, m=9, domain=dom, speed_along=along)
    assert ok.holds is True and "speed map (r*(K), m*(K); Theorem 5.2K)" in ok.condition
    # qdot_peak is the reference's own peak speed, not r* times the largest ratio (0.6)
    assert ok.values["qdot_peak"] == along.peak and along.peak > 0.799
    assert ok.values["qdot_limit_tightest"] == pytest.approx(0.004 / 4.9e-3, rel=1e-12)
    assert ok.values["m_required"] == 9 and ok.values["cell_tightest"] == 0
    assert ctrl.guarantee(T_i=5.1e-3, m=9, domain=dom, speed_along=along).holds is False
    assert ctrl.guarantee(T_i=4.9e-3, m=8, domain=dom, speed_along=along).holds is False
    # staying in the first cell needs only its m* = 7
    left = map_speed_along(smap, True, Sinusoid([0.3, 0.0], 1.0, offset=[-0.5, 0.0], n=2),
                           3.0)
    assert left.m_required == 7 and left.radius == 0.004
    # the plan's stretches: radius v_bound / (f_i (1 - margin)), capped by R(K) of the cell
    pieces = [{"cell": 0, "v_bound": 3.8, "qdot_norm_max": 3.5, "t_start": 0.0, "t_end": 1.0},
              {"cell": 1, "v_bound": 9.5, "qdot_norm_max": 9.4, "t_start": 1.0, "t_end": 2.0},
              {"cell": 0, "v_bound": 9.5, "qdot_norm_max": 3.0, "t_start": 2.0, "t_end": 3.0}]
    plan = {"f_i": 1000.0, "speed_margin": 0.05, "pieces": pieces}
    along = map_speed_along(smap, True, ref, 3.0, plan)
    assert along.source == MAP_SPEED_PLANNED and along.peak == 9.4
    assert (along.speed, along.cell) == (9.4, 1)          # 9.4 / 0.01 > 3.5 / 0.004
    assert along.radius == pytest.approx(9.5 / 950.0, rel=1e-12)
    assert along.where == "stretch 2 of plan.json (t = 1 to 2 s)"
    assert ctrl.guarantee(T_i=1e-3, m=9, domain=dom, speed_along=along).holds is True
    pieces[2]["qdot_norm_max"] = 4.5                      # above R(K) / T_i = 4 rad/s
    along = map_speed_along(smap, True, ref, 3.0, plan)
    assert (along.speed, along.radius, along.cell) == (4.5, 0.004, 0)
    assert ctrl.guarantee(T_i=1e-3, m=9, domain=dom, speed_along=along).holds is False


@pytest.fixture(scope="module")
def rpdr_certificates():  # type: ignore[no-untyped-def]
    """Domain certificates of the box of rpdr_circle.toml, proven and with prove = false."""
    task = load_task(TASKS / "rpdr_circle.toml")
    robot = load_robot(task.robot_path)
    spec = DomainSpec.from_task(task, robot)
    return (robot, certify_domain(robot, spec).to_dict(),
            certify_domain(robot, dataclasses.replace(spec, prove=False)).to_dict())


def test_inverse_dynamics_with_real_certificates(  # type: ignore[no-untyped-def]
        rpdr_certificates) -> None:
    # Recomputed: r = 0.003075 rad and m = 7 (the seed prints 0.0066 and 8, see
    # tests/test_domain.py), so at T_i = 1 ms eq. 5.23 allows ||qdot|| <= 3.07 rad/s
    # with exact starts, not the 6 rad/s the seed assumes.
    robot, proven, unproven = rpdr_certificates
    assert proven["proven"] is True and unproven["proven"] is False
    r, m_cert = proven["r"], proven["m"]
    c1, c2 = proven["c1"]["value"], proven["c2"]["value"]
    assert r == pytest.approx(0.5 * 0.5 / (c1 ** 2 * c2), rel=1e-12)          # eq. 5.19
    assert r == pytest.approx(0.003075, abs=2e-6) and m_cert == 7
    # the simulated loop restarts from the previous iterate: r* = 0.0029516 rad and m* = 7
    # (robocert.certifier.domain.restart_radii), so 3.0 rad/s is covered only with exact starts
    rs = proven["restart"]
    assert rs["valid"] and rs["r"] == pytest.approx(0.0029516, abs=2e-6) and rs["m"] == 7
    ctrl = InverseDynamics(robot, 900.0, 60.0)
    g = ctrl.guarantee(T_i=1e-3, m=m_cert, domain=proven, qdot_peak=2.9)
    assert g.holds is True and g.values["r"] == rs["r"] and g.values["restarts_covered"]
    assert "with restarts from the previous iterate" in g.condition
    assert ctrl.guarantee(T_i=1e-3, m=m_cert, domain=proven, qdot_peak=3.0).holds is False
    exact = {**proven, "restart": {"valid": False, "reason": "c1 c2 e = 1.2 >= 1"}}
    g = ctrl.guarantee(T_i=1e-3, m=m_cert, domain=exact, qdot_peak=3.0)
    assert g.holds is None and g.values["r"] == r and not g.values["restarts_covered"]
    assert "(c1 c2 e = 1.2 >= 1); certify again" in g.note
    assert ctrl.guarantee(T_i=1e-3, m=m_cert, domain=proven, qdot_peak=6.0).holds is False
    assert ctrl.guarantee(T_i=1e-3, m=m_cert - 1, domain=proven, qdot_peak=1.0).holds is False
    # Ti_max* = r* / 6 rad/s = 0.49 ms: the 1 ms of section 5.8 fails the certificate's speed
    assert rs["Ti_max"] == pytest.approx(rs["r"] / 6.0, rel=1e-12)
    assert ctrl.guarantee(T_i=1e-3, m=m_cert, domain=proven).holds is False
    assert ctrl.guarantee(T_i=4.9e-4, m=m_cert, domain=proven).holds is True
    assert ctrl.guarantee(T_i=5e-4, m=m_cert, domain=proven).holds is False
    # prove = false: c1 and c2 are attained values, so the same numbers certify nothing
    g = ctrl.guarantee(T_i=1e-3, m=m_cert, domain=unproven, qdot_peak=1.0)
    assert g.holds is None and g.proven is False
    assert "c1 and/or c2 of the domain certificate are not proven" in g.note
    assert g.values["r"] == unproven["restart"]["r"]
    enforce(g)


def test_tomei_condition_numbers(rr) -> None:  # type: ignore[no-untyped-def]
    ctrl = TomeiAdaptivePD(rr, 30.0, 5.0, delta=10.0, omega=1.0)
    s1, s2, gam, beta = 0.1, 2.0, 1.0, 20.0
    dmin = max(2 * s2 / np.sqrt(s1 * 30.0), (25.0 / 60.0 + 4 * s2 + gam / np.sqrt(2)) / 5.0)
    ok = ctrl.guarantee(sigma1=s1, sigma2=s2, gamma=gam, beta=beta)
    assert ok.holds is True and ok.values["delta_min"] == pytest.approx(dmin)
    low = TomeiAdaptivePD(rr, 30.0, 5.0, delta=0.5 * dmin, omega=1.0)
    with pytest.raises(ControllerGainError, match=r"delta > max.*\(eq. 1.6\)"):
        enforce(low.guarantee(sigma1=s1, sigma2=s2, gamma=gam, beta=beta))
    with pytest.raises(ModelError, match="needs a serial robot"):
        TomeiAdaptivePD(DCMotor(0.1, 1.0), 1.0, 1.0, 1.0, 1.0)


def test_tomei_learns_gravity(rr) -> None:  # type: ignore[no-untyped-def]
    # Starting from half the true parameters, the estimate E(q) p converges to g(q_d)
    # and q -> q_d (Tomei's adaptive PD, section 1.1 of seed 000).
    qd = np.array([0.6, -0.3])
    ctrl = TomeiAdaptivePD(rr, 40.0, 8.0, delta=3.0, omega=2.0, p0_scale=0.5)
    res = simulate(rr, ctrl, SetPoint(qd), 40.0, [0.0, 0.0], f_s=None, record_dt=0.1)
    assert np.max(np.abs(res.error[-1])) < 2e-3
    g_est = rr.regressor(res.q[-1], np.zeros(2), np.zeros(2)) @ res.z[-1]
    np.testing.assert_allclose(g_est, rr.g(qd), atol=0.05)


def test_pd_feedforward_uniqueness_note(pendulum) -> None:  # type: ignore[no-untyped-def]
    g = PDComputedFeedforward(pendulum, 0.1, 1.0).guarantee(beta=10.0)
    assert g.holds is None and "may have several equilibria" in g.note
    assert "has a unique equilibrium" in PDComputedFeedforward(
        pendulum, 12.0, 1.0).guarantee(beta=10.0).note


def test_dc_motor_file_and_condition(tmp_path: Path) -> None:
    motor = load_dc_motor(ROBOTS / "dc_motor.toml")
    assert (motor.tau, motor.K) == (0.1, 1.0)
    np.testing.assert_allclose(motor.theta, [1.0, 0.1])
    ctrl = PDAdaptiveFeedforward(motor, 0.25, 1.0, 0.5, 10.0, motor.theta + 2)
    assert ctrl.guarantee().holds is True and ctrl.lambda_max == pytest.approx(20.0)
    with pytest.raises(ControllerGainError, match=r"lambda < \(1 \+ K_min Kv\) / tau_max "
                                                  r"\(eq. 5.6\).*lambda=25.0"):
        enforce(PDAdaptiveFeedforward(motor, 0.25, 1.0, 0.5, 25.0, motor.theta).guarantee())
    bad = tmp_path / "m.toml"
    bad.write_text('kind = "dc_motor"\ntau = -1.0\nK = 1.0\n')
    with pytest.raises(RobotFileError, match="field 'tau': must be > 0"):
        load_dc_motor(bad)


def test_dc_motor_adaptive_matches_eq_5_10() -> None:
    # The closed loop written independently in error coordinates (eq. 5.10 with the
    # adaptation eqs. 5.4-5.5), solved by scipy, against the simulator's plant + law.
    tau, K, kp, kv, gam, lam = 0.1, 1.0, 0.25, 1.0, 0.5, 10.0
    motor = DCMotor(tau, K)
    ctrl = PDAdaptiveFeedforward(motor, kp, kv, gam, lam, motor.theta + 2.0)
    res = simulate(motor, ctrl, Sinusoid(1.0), 30.0, [-2.0], [1.0], f_s=None, record_dt=0.1)

    def rhs(t: float, x: np.ndarray) -> list[float]:
        e, de, t1, t2 = x
        dqd, ddqd = np.cos(t), -np.sin(t)
        dde = -((1 + K * kv) * de + K * kp * e + K * (t1 * dqd + t2 * ddqd)) / tau
        s = de + lam * e
        return [de, dde, gam * dqd * s, gam * ddqd * s]

    ref = solve_ivp(rhs, (0.0, 30.0), [2.0, 0.0, 2.0, 2.0], t_eval=res.t, rtol=1e-11,
                    atol=1e-11, method="DOP853")
    np.testing.assert_allclose(res.error[:, 0], ref.y[0], atol=1e-6)
    np.testing.assert_allclose(res.z - motor.theta, ref.y[2:].T, atol=1e-6)
