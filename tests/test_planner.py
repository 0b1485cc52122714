"""Time parameterisation with toppra and the continuous-time guarantee."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from robocert.dynamics import load_robot
from robocert.errors import (
    BranchSwitchError,
    CertificateError,
    DomainExitError,
    InfeasibleDurationError,
    LimitViolationError,
    PlanningError,
)
from robocert.planner.guarantee import ManifoldBounds, plan_path
from robocert.planner.ik import ClosedChainIK
from robocert.planner.paths import circle, via_points
from robocert.planner.timing import limits_from_robot

# the seed's D' of section 5.7 (deg) and the certificate's r at f_i = 1 kHz (rad/s, exact
# starts; any speed limit would do for these tests)
D_SEED = (np.radians([-30.0, 150.0, 95.0, -151.0]), np.radians([30.0, 210.0, 151.0, -95.0]))
V_MAX = 3.0741
FREE = [np.inf, np.inf]  # no torque limit
TORQUE = 0.706 * 4.222   # N m, 100 oz-in motor through the 38/9 sprockets
# proven constants of the manifold in the seed's D' (test_domain.py: c1 = 8.0850 proven,
# r' = 0.0497, zeta1 = 0.5); a larger c1 and a smaller r' are valid as well
MANIFOLD = ManifoldBounds(c1=8.09, r_prime=0.049, zeta1=0.5)


@pytest.fixture(scope="module")
def rpdr():
    return load_robot("examples/robots/rpdr.toml")


@pytest.fixture(scope="module")
def rr():
    return load_robot("examples/robots/rr.toml")


@pytest.fixture(scope="module")
def circle_path(rpdr):
    return ClosedChainIK(rpdr).joint_path(circle((0.1524, 0.254), 0.0762,
                                                 start_angle=-math.pi / 2))


def test_straight_line_matches_trapezoid(rr):
    """q = a + s u, |u| = 1: ||qdot|| <= v and |qddot_j| <= A give the trapezoidal profile
    T = L / v + v / alpha with alpha = min_j A / |u_j| (hand computed)."""
    path = via_points([[0.0, 0.0], [1.2, -0.5]])
    v, acc = 1.5, 4.0
    lim = limits_from_robot(rr, v_norm=v, acceleration=[acc, acc])
    plan = plan_path(rr, path, lim, n_grid=2000)
    length = 1.3
    alpha = acc / (1.2 / length)
    assert length > v ** 2 / alpha
    assert plan.duration == pytest.approx(length / v + v / alpha, rel=2e-3)
    assert plan.verification.qdot_norm_upper <= v
    assert plan.verification.qdot_norm_attained == pytest.approx(v, rel=1e-3)


def test_short_line_is_bang_bang(rr):
    path = via_points([[0.0, 0.0], [0.3, 0.4]])
    lim = limits_from_robot(rr, v_norm=10.0, acceleration=[5.0, 5.0])
    plan = plan_path(rr, path, lim, n_grid=2000)
    alpha = 5.0 / 0.8
    assert plan.duration == pytest.approx(2 * math.sqrt(0.5 / alpha), rel=2e-3)


def test_min_time_circle_norm_bound_dense(rpdr, circle_path):
    jp, _ = circle_path
    plan = plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=V_MAX, torque=FREE), domain=D_SEED)
    # independent dense sampling of the continuous trajectory
    t = np.linspace(0.0, plan.duration, 20001)
    s, sd, _ = plan.timing.at(t)
    vn = np.linalg.norm(jp(s, 1), axis=1) * sd
    assert vn.max() <= V_MAX
    assert vn.max() <= plan.verification.qdot_norm_upper <= V_MAX
    # the exact 2-norm constraint is active: at its bound over most of the circle
    assert np.mean(vn > 0.99 * V_MAX) > 0.9
    # minimum time vs the constant-speed bound: sum of ds / (V / ||q_s||)
    ss = np.linspace(*jp.path_interval, 20001)
    t_speed = np.trapezoid(np.linalg.norm(jp(ss, 1), axis=1), ss) / V_MAX
    assert t_speed < plan.duration < 1.05 * t_speed
    assert plan.verification.domain_margin_min > 0.0


def test_requested_duration(rpdr, circle_path):
    jp, _ = circle_path
    lim = limits_from_robot(rpdr, v_norm=V_MAX, torque=FREE)
    with pytest.raises(InfeasibleDurationError, match="shorter than the minimum time") as info:
        plan_path(rpdr, jp, lim, mode="duration", duration=0.5, domain=D_SEED)
    t_min = plan_path(rpdr, jp, lim, domain=D_SEED).duration
    assert info.value.excess == pytest.approx(t_min - 0.5, rel=1e-9)
    plan = plan_path(rpdr, jp, lim, mode="duration", duration=1.5, domain=D_SEED)
    assert plan.duration == pytest.approx(1.5, rel=1e-12)
    assert plan.verification.qdot_norm_upper < V_MAX


def test_seed_half_second_circle(rpdr, circle_path):
    """Constant speed over 0.5 s (section 5.7): ||qdot|| = ||q_s|| L / T, with q_s from the
    differentiated constraints at the IK samples; the seed read 6.0 rad/s off its plot."""
    jp, smp = circle_path
    plan = plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=7.0, torque=FREE),
                     mode="duration", duration=0.5, profile="uniform", domain=D_SEED)
    exact = np.linalg.norm(smp.q_full_s[:, :2], axis=1).max() * smp.s[-1] / 0.5
    assert plan.verification.qdot_norm_attained == pytest.approx(exact, rel=1e-4)
    assert 5.4 < exact < 5.7   # 6.03 with the centre at 9 in (see the report)
    # The robot file's motors (100 oz-in through 38/9 sprockets) cannot do it continuously.
    assert limits_from_robot(rpdr).torque == pytest.approx([TORQUE, TORQUE])
    with pytest.raises(LimitViolationError, match=r"torque\[1\] exceeds its limit 2\.98"):
        plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=7.0), mode="duration", duration=0.5,
                  profile="uniform", domain=D_SEED)


def test_torque_limited_circle(rpdr, circle_path):
    from robocert.dynamics.path import path_state

    jp, _ = circle_path
    lim = limits_from_robot(rpdr, v_norm=V_MAX, torque=[TORQUE, TORQUE])
    estimated = plan_path(rpdr, jp, lim, domain=D_SEED).verification
    assert estimated.ok and not estimated.torque_proven   # no c1: the D' box is estimated
    plan = plan_path(rpdr, jp, lim, domain=D_SEED, manifold=MANIFOLD)
    ver = plan.verification
    assert ver.ok and ver.torque_proven and plan.replans == 0
    assert np.all(ver.torque_upper <= TORQUE)
    assert ver.torque_attained.max() > 0.999 * TORQUE      # torque limit active
    # the sampled torques agree with the reduced model evaluated point by point
    d = plan.dense
    a, b, c = d.tau_terms
    for k in range(0, len(d.s), 997):
        tau = rpdr.inverse_dynamics(d.q[k], d.dq[k], d.ddq[k])
        np.testing.assert_allclose(a[k] * d.u[k] + b[k] * d.x[k] + c[k], tau, rtol=1e-9,
                                   atol=1e-12)
    # the proven bound holds at 200 001 instants of the continuous trajectory, 40 per piece
    s, sd, sdd = plan.timing.at(np.linspace(0.0, plan.duration, 200_001))
    st = path_state(rpdr, jp(s), jp(s, 1), jp(s, 2), jp.full_guess(s)[0])
    dense_max = np.max(np.abs(st.a * sdd[:, None] + st.b * (sd ** 2)[:, None] + st.c), axis=0)
    assert np.all(dense_max <= ver.torque_upper)
    assert np.all(ver.torque_upper - dense_max < 1e-4 * TORQUE)


@pytest.mark.parametrize("name", ["rr", "rpdr"])
def test_torque_curvature_against_second_differences(name):
    """d^2 tau / ds^2 along a timed path against central differences of the model's torque."""
    from robocert.dynamics.path import path_torque_curvature_function
    from robocert.dynamics.sigma import newton

    robot = load_robot(f"examples/robots/{name}.toml")
    rng = np.random.default_rng(7)
    coef = rng.uniform(-0.5, 0.5, (4, robot.n))          # q(s), a cubic (rad)
    q0 = robot.reference[:robot.n] if name == "rpdr" else np.array([0.3, -0.7])
    x0, u = 1.3, -0.4                                     # x = sdot^2 = x0 + 2 u s (1/s^2)

    def state(s: float):
        q = q0 + coef[0] * s + coef[1] * s ** 2 + coef[2] * s ** 3
        qs = coef[0] + 2 * coef[1] * s + 3 * coef[2] * s ** 2
        qss = 2 * coef[1] + 6 * coef[2] * s
        return q, qs, qss, 6 * coef[2], x0 + 2 * u * s

    def torque(s: float) -> np.ndarray:
        q, qs, qss, _, x = state(s)
        return robot.inverse_dynamics(q, qs * math.sqrt(x), qs * u + qss * x)

    f = path_torque_curvature_function(robot)
    e = 1e-3
    for s in (0.0, 0.05, 0.1):
        q, qs, qss, qsss, x = state(s)
        qf = newton(robot, q, robot.reference).q_full if name == "rpdr" else q
        curv = f(qf, qs, qss, qsss, x, u).full().ravel()
        diff = (torque(s + e) - 2 * torque(s) + torque(s - e)) / e ** 2
        np.testing.assert_allclose(curv, diff, rtol=1e-4, atol=1e-4 * np.abs(diff).max())


def test_circle_at_nine_inches_leaves_seed_domain(rpdr):
    jp, _ = ClosedChainIK(rpdr).joint_path(circle((0.1524, 0.2286), 0.0762))
    with pytest.raises(DomainExitError, match=r"leaves D' .*left.link1") as info:
        plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=V_MAX), domain=D_SEED)
    assert math.degrees(info.value.excess) == pytest.approx(0.56, abs=0.05)


def test_bad_mode_is_refused(rr):
    lim = limits_from_robot(rr, v_norm=1.0)
    with pytest.raises(PlanningError, match="unknown mode 'fast'"):
        plan_path(rr, via_points([[0, 0], [1, 1]]), lim, mode="fast")


def test_cli_pick_and_place(tmp_path):
    from robocert.cli import main

    assert main(["plan", "examples/tasks/rpdr_pick_place.toml", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "plan.json").read_text())
    for key in ("duration", "qdot_norm_max", "v_max", "domain_margin_min", "torque_max",
                "verified"):
        assert key in summary
    cert = json.loads((tmp_path / "certificate.json").read_text())
    # the loop restarts from the previous iterate: r* of the certificate's restart block
    assert cert["restart"]["valid"] and cert["restart"]["r"] < cert["r"]
    assert summary["v_max"] == pytest.approx(cert["restart"]["r"] * 1000.0, rel=1e-12)
    assert summary["verified"] and summary["qdot_norm_max"] <= summary["v_max"]
    data = np.load(tmp_path / "trajectory.npz")
    np.testing.assert_allclose(np.degrees(data["q"][0]), [-150.0, -160.0], atol=1e-9)
    np.testing.assert_allclose(np.degrees(data["q"][-1]), [-90.0, -100.0], atol=1e-9)
    assert np.linalg.norm(data["dq"], axis=1).max() <= summary["v_max"]
    # report.md: the certificate's section, then the plan's with the same numbers
    report = (tmp_path / "report.md").read_text()
    assert report.index("## Domain of validity") < report.index("## Plan: joint")
    assert f"| duration | {summary['duration']:.4g} s" in report
    assert f"{summary['v_max']:.4g} rad/s from r* * f_i, proven" in report
    # the certificate's proven c1 makes the D' margin and the torque bound proven
    assert summary["domain_margin_proven"] and summary["torque_upper_proven"]
    assert np.all(np.array(summary["torque_upper"]) <= np.array(summary["torque_limit"]))
    assert "N m (proven between samples)" in report


def test_cli_straight_segment_between_working_modes(tmp_path, capsys):
    from robocert.cli import main

    code = main(["plan", "examples/tasks/rpdr_pick_place.toml", "--out", str(tmp_path),
                 "--set", "plan.path=segments", "--set", "plan.via=[[0,0],[1,1]]",
                 "--set", "plan.points_q=[[-150.0,-160.0],[-90.0,-100.0]]"])
    assert code == 2
    assert "different working modes" in capsys.readouterr().err


def test_sigma_along_matches_newton_and_refuses_other_branch(rpdr, circle_path):
    from robocert.dynamics.sigma import newton
    from robocert.planner.guarantee import sigma_along

    jp, _ = circle_path
    s = np.linspace(*jp.path_interval, 7)
    guess = jp.full_guess(s)[0]
    qf = sigma_along(rpdr, jp(s), guess)
    for k in range(len(s)):
        ref = newton(rpdr, jp(s)[k], guess[k]).q_full
        np.testing.assert_allclose(qf[k], ref, atol=1e-11)
        assert np.linalg.norm(rpdr.phi(qf[k])) < 1e-10
    # a guess 0.05 rad off in the passive joints: Newton lands back on the path's q',
    # 0.05 rad from its guess, which is refused as a jump
    off = guess.copy()
    off[3, 2:] += 0.05
    with pytest.raises(BranchSwitchError, match="leaves the path's branch at sample 3.*jumped"):
        sigma_along(rpdr, jp(s), off)


def test_closed_chain_path_state_and_its_fallback(rpdr, circle_path, monkeypatch):
    """One compiled call gives sigma, det psi_q' and the torque terms; stragglers re-solve."""
    import robocert.planner.dense as dense
    from robocert.dynamics.sigma import newton

    jp, _ = circle_path
    s = np.linspace(*jp.path_interval, 9)
    q, qs, qss = jp(s), jp(s, 1), jp(s, 2)
    guess = jp.full_guess(s)[0]
    guess[:, 2:] += 5e-4      # passive joints 5e-4 rad off: two Newton steps still converge
    calls = []
    real = dense.path_state

    def first_call_misses_row_4(*args):
        st = real(*args)
        if not calls:
            st.residual[4] = 1e-6   # as if the two steps had not converged there
        calls.append(len(args[1]))
        return st

    monkeypatch.setattr(dense, "path_state", first_call_misses_row_4)
    st = dense.closed_chain_state(rpdr, q, qs, qss, guess)
    monkeypatch.undo()
    assert calls == [9, 1]        # only the straggler is solved again
    x, u = 1.7, -0.6              # sdot^2 and sddot (1/s^2)
    for k in range(len(s)):
        ref = newton(rpdr, q[k], guess[k]).q_full
        np.testing.assert_allclose(st.q_full[k], ref, atol=1e-11)
        assert st.det_psi[k] == pytest.approx(rpdr.det_psi_jac(ref), rel=1e-12)
        np.testing.assert_allclose(st.q_full_s[k], rpdr.rho(ref) @ qs[k], atol=1e-12)
        tau = rpdr.inverse_dynamics(q[k], qs[k] * math.sqrt(x), qs[k] * u + qss[k] * x)
        np.testing.assert_allclose(st.a[k] * u + st.b[k] * x + st.c[k], tau, rtol=1e-9,
                                   atol=1e-12)
    assert st.residual.max() <= 1e-10


def test_dense_passive_curvature_is_that_of_sigma(rpdr, circle_path):
    """q'_ss = rho q_ss + rhodot(q', q'_s) q_s against central differences of sigma(q(s))."""
    from robocert.planner.guarantee import dense_samples, sigma_along
    from robocert.planner.ik import attach_full
    from robocert.planner.timing import uniform_timing

    # a straight line of the actuated joints: q(s) is exactly linear, so sigma(q(s)) is
    # smooth in s (no spline knots) and the differences are accurate
    line = attach_full(rpdr, via_points([[-150.0, -160.0], [-120.0, -110.0]], degrees=True))
    s_end = line.path_interval[1]
    d = dense_samples(rpdr, line, uniform_timing(np.linspace(0.0, s_end, 41), 1.0), 2)
    k = np.arange(2, len(d.s) - 2, 5)
    h = 1e-4

    def sig(e: float) -> np.ndarray:
        return sigma_along(rpdr, line(d.s[k] + e), line.full_guess(d.s[k] + e)[0])

    lo, mid, hi = sig(-h), sig(0.0), sig(h)
    np.testing.assert_allclose(d.q_full_s[k], (hi - lo) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(d.q_full_ss[k], (hi - 2 * mid + lo) / h ** 2, rtol=0, atol=1e-4)
    assert np.abs(d.q_full_ss[k, 2:]).max() > 0.3   # the passive joints do curve (rad)

    # for a closed chain the between-sample part of the D' margin is an estimate ...
    jp, _ = circle_path
    plan = plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=V_MAX, torque=FREE),
                     domain=D_SEED, n_grid=200)
    ver = plan.verification
    assert not ver.domain_margin_proven
    # ... that stays below the margin of 20001 samples of the continuous trajectory
    ss = np.linspace(*jp.path_interval, 20001)
    qf = sigma_along(rpdr, jp(ss), jp.full_guess(ss)[0])
    low, high = D_SEED
    dense_margin = float(np.min(np.minimum(high - qf, qf - low)))
    assert dense_margin - 1e-4 <= ver.domain_margin_min <= dense_margin
    # ... and with c1 >= ||psi_q'^-1|| on D' (proven by the domain certificate) a
    # proven bound, below the sampled margin by at most c1 max ||q_s|| h / 2
    proven = plan_path(rpdr, jp, limits_from_robot(rpdr, v_norm=V_MAX, torque=FREE),
                       domain=D_SEED, n_grid=200, manifold=MANIFOLD).verification
    assert proven.domain_margin_proven
    d = plan.dense
    loss = MANIFOLD.c1 * np.max(np.linalg.norm(d.qs, axis=1)) * np.max(np.diff(d.s)) / 2
    assert dense_margin - loss <= proven.domain_margin_min < dense_margin


def test_passive_boxes_need_the_smallest_margin_and_a_continuing_branch():
    """The induction of robocert.planner.domain_margin: the first passive face reached
    decides."""
    from types import SimpleNamespace

    from robocert.planner.domain_margin import passive_boxes

    lo, hi = np.zeros(3), np.full(3, 10.0)                 # q' = (actuated, two passive)
    m = ManifoldBounds(c1=1.0, r_prime=2.0, zeta1=0.5)

    def boxes(qa, qb, h=1.0, manifold=m):
        d = SimpleNamespace(q_full=np.array([qa, qb], dtype=float), residual=np.zeros(2))
        return passive_boxes(d, np.array([h]), np.array([1.0]), 1, lo, hi, manifold)

    # each passive coordinate has room at one end only: the path may leave through one
    # face and come back through the other, so nothing is proven (L h = 5 > m_a = 0.1)
    assert boxes([5, 0.1, 5], [5, 5, 0.1], h=5.0) is None
    low, up = boxes([5, 5, 5], [5, 5.5, 5.5])               # m_a = 5 > L h = 1
    np.testing.assert_allclose(low, [[4.75, 4.75]])
    np.testing.assert_allclose(up, [[5.75, 5.75]])
    assert boxes([5, 5, 5], [5, 7, 5]) is None              # q'_b is not the continuation
    assert boxes([5, 5, 5], [5, 5.5, 5.5], manifold=ManifoldBounds(1.0, 0.5, 0.5)) is None


def test_serial_domain_margin_is_proven(rr):
    lim = limits_from_robot(rr, v_norm=1.5, acceleration=[4.0, 4.0])
    box = (np.array([-0.5, -1.0]), np.array([1.5, 0.5]))
    plan = plan_path(rr, via_points([[0.0, 0.0], [1.2, -0.5]]), lim, domain=box)
    assert plan.verification.domain_margin_proven
    # q = (0, 0) + s (1.2, -0.5) / 1.3: closest face is q1 = 1.5 at the end, 0.3 away
    assert plan.verification.domain_margin_min == pytest.approx(0.3, abs=1e-9)


def test_serial_torque_bound_is_proven_and_holds_densely(rr):
    lim = limits_from_robot(rr, v_norm=2.0, torque=[30.0, 8.0])     # N m
    plan = plan_path(rr, via_points([[0.0, 0.0], [0.8, 0.9], [1.5, -0.3]]), lim, n_grid=300)
    ver = plan.verification
    assert ver.ok and ver.torque_proven and ver.torque_attained[1] > 0.999 * 8.0
    # RNEA at 100 001 instants of the continuous trajectory stays below the bound
    s, sd, sdd = plan.timing.at(np.linspace(0.0, plan.duration, 100_001))
    p = plan.path
    tau = rr.fast("inverse_dynamics").batch(p(s), p(s, 1) * sd[:, None],
                                           p(s, 1) * sdd[:, None] + p(s, 2) * (sd ** 2)[:, None])
    assert np.all(np.abs(tau).max(axis=0) <= ver.torque_upper)
    assert np.all(ver.torque_upper <= [30.0, 8.0])


def _curvature_case(m: float, tau: float) -> tuple[float, bool]:
    """One piece of length h = 2 (h^2 / 8 = 0.5), end torques ``tau``, a torque limit of 10
    and an enclosure that returns M = ``m``: (its proven upper bound, resolved)."""
    from types import SimpleNamespace

    from robocert.planner import torque_bound

    class Robot:  # a weakly referencable key for the enclosure cache
        pass

    class Enclosure:
        def enclose(self, lo, hi):
            return np.full((len(lo), 1), -m), np.full((len(lo), 1), m)

    robot = Robot()
    torque_bound._CURVATURE_ENCLOSURES[robot] = Enclosure()
    one = np.ones((2, 1))
    d = SimpleNamespace(qs=one, qss=one, x=np.ones(2), u=np.zeros(2))
    upper, resolved = torque_bound.torque_upper_proven(
        robot, d, np.array([2.0]), np.zeros((1, 1)), np.zeros((1, 1)), one[:1], one[:1],
        np.full((1, 1), tau), np.full((1, 1), tau), np.array([10.0]))
    return float(upper[0, 0]), bool(resolved[0])


def test_torque_enclosure_resolves_a_piece_unless_its_allowance_exceeds_the_limit():
    # the allowance M h^2 / 8 equal to the limit: resolved; one ulp more: unresolved
    assert _curvature_case(20.0, 0.0) == (10.0, True)
    upper, resolved = _curvature_case(np.nextafter(20.0, np.inf), 0.0)
    assert upper > 10.0 and not resolved
    # above the limit with an allowance below it: a proven violation tightening can cure
    upper, resolved = _curvature_case(18.0, 5.0)
    assert upper == pytest.approx(14.0, rel=1e-11) and resolved


def test_unresolved_torque_enclosure_falls_back_to_the_estimate(rr, monkeypatch):
    from robocert.planner import guarantee
    from robocert.planner.torque_bound import end_torques, torque_upper_estimated

    calls = []

    def loose(*args):
        upper, resolved = proven(*args)
        calls.append(len(resolved))
        return upper, np.r_[False, resolved[1:]]

    proven = guarantee.torque_upper_proven
    monkeypatch.setattr(guarantee, "torque_upper_proven", loose)
    lim = limits_from_robot(rr, v_norm=2.0, torque=[30.0, 8.0])     # N m
    plan = plan_path(rr, via_points([[0.0, 0.0], [0.8, 0.9], [1.5, -0.3]]), lim, n_grid=50)
    ver = plan.verification
    # one piece left unresolved: the whole path is estimated, and stays so after re-plans
    assert plan.replans >= 1 and len(calls) == 1
    assert not ver.torque_proven and ver.torque_unresolved == 0 and ver.ok
    est = torque_upper_estimated(plan.dense, *end_torques(plan.dense)).max(axis=0)
    np.testing.assert_array_equal(ver.torque_upper, est)
    first, _ = guarantee.verify(rr, plan.path, plan.timing, lim, subdivisions=4)
    assert first.torque_unresolved == 1 and not first.torque_proven


def test_toppra_log_level_is_restored(rr):
    import logging

    logger = logging.getLogger("toppra")
    before = logger.level
    try:
        logger.setLevel(logging.DEBUG)
        plan_path(rr, via_points([[0.0, 0.0], [0.3, 0.4]]),
                  limits_from_robot(rr, v_norm=10.0, acceleration=[5.0, 5.0]), n_grid=50)
        assert logger.level == logging.DEBUG
    finally:
        logger.setLevel(before)


def test_cli_plan_checks_certificate_source(tmp_path, capsys):
    from robocert.cli import main

    out = tmp_path / "shared"
    assert main(["certify", "examples/tasks/rpdr_circle.toml", "--out", str(out)]) == 0
    assert main(["plan", "examples/tasks/rpdr_pick_place.toml", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "certificate.json: was computed with other [certify], [domain] settings" in err
    assert len(err.strip().splitlines()) == 1
    assert not (out / "plan.json").exists()


def test_cli_plan_reuses_matching_certificate_and_rejects_null_r(tmp_path, capsys):
    from robocert.cli import main

    task = "examples/tasks/rpdr_pick_place.toml"
    assert main(["plan", task, "--out", str(tmp_path)]) == 0
    cert = json.loads((tmp_path / "certificate.json").read_text())
    assert cert["source"]["robot_file"].endswith("examples/robots/rpdr.toml")
    first = json.loads((tmp_path / "plan.json").read_text())
    proven = cert.get("proven", cert["c1"]["proven"] and cert["c2"]["proven"])
    assert first["v_max_proven"] is proven and first["r_proven"] is proven
    # the certificate proves c1, which bounds the passive joints' speed between samples
    assert cert["c1"]["proven"] and first["domain_margin_proven"] is True
    # the certificate now in the folder matches this task: used as it is
    assert main(["plan", task, "--out", str(tmp_path)]) == 0
    again = json.loads((tmp_path / "plan.json").read_text())
    assert again["v_max"] == first["v_max"] == pytest.approx(cert["restart"]["r"] * 1000.0,
                                                             rel=1e-12)
    # a hand-edited certificate (an invalid restart block, r written as null) no longer
    # matches its digest: refused with one line naming the file and the field. The
    # fallback to r f_i and the reading of r = null are checked on plain dicts below.
    for edited in ({**cert, "restart": {"valid": False, "reason": "c1 c2 e = 1.2 >= 1"}},
                   {**cert, "r": None}):
        (tmp_path / "certificate.json").write_text(json.dumps(edited))
        capsys.readouterr()
        assert main(["plan", task, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "certificate.json: field 'digest'" in err


def test_certified_rate_reads_null_as_unbounded_only_for_c2_zero():
    from robocert.certifier.domain import certified_rate

    assert certified_rate({"r": 0.0031}, "r", "c.json") == 0.0031
    assert certified_rate({"r": None, "c2": {"value": 0.0}}, "r", "c.json") == math.inf
    with pytest.raises(CertificateError, match=r"c\.json: 'qdot_max' is null but c2 = 2\.5"):
        certified_rate({"qdot_max": None, "c2": {"value": 2.5}}, "qdot_max", "c.json")
    # restarts: the restart block when valid, else the printed theorem's value
    both = {"r": 0.0031, "restart": {"valid": True, "r": 0.0029}}
    assert certified_rate(both, "r", "c.json", restarts=True) == 0.0029
    assert certified_rate(both, "r", "c.json") == 0.0031
    both["restart"] = {"valid": False, "reason": "c1 c2 e = 1.2 >= 1"}
    assert certified_rate(both, "r", "c.json", restarts=True) == 0.0031


def _rr_task(tmp_path, link2_limits: str, via: str) -> str:
    """The RR arm with only link 2 limited, and a joint-space [plan] on it."""
    text = Path("examples/robots/rr.toml").read_text()
    head, link2 = text.split('name = "link 2"')
    robot = head + 'name = "link 2"\nlimits = ' + link2_limits + link2
    (tmp_path / "rr_limited.toml").write_text(robot)
    task = tmp_path / "task.toml"
    task.write_text(f'robot = "rr_limited.toml"\n\n[plan]\npath = "joint"\nvia = {via}\n'
                    'v_max = 1.0\ngridpoints = 200\n')
    return str(task)


def test_serial_joint_limits_apply_joint_by_joint(tmp_path, capsys):
    """A joint without limits is unbounded; the other joints keep theirs: with link 2 of
    the RR arm limited to [-10, 10] deg, a path from q = 0 to q2 = -90 deg leaves D'
    by 80 deg, and one to q2 = -5 deg stays 5 deg inside (link 1 has no face)."""
    from robocert.cli import main

    out = tmp_path / "out"
    task = _rr_task(tmp_path, "[-10.0, 10.0]", "[[0.0, 0.0], [0.0, -90.0]]")
    assert main(["plan", task, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"leaves D' .*bounds \[-10\.0000, 10\.0000\] deg, outside by "
                     r"80\.0000 deg", err)
    assert not (out / "plan.json").exists()
    task = _rr_task(tmp_path, "[-10.0, 10.0]", "[[0.0, 0.0], [0.0, -5.0]]")
    assert main(["plan", task, "--out", str(out)]) == 0
    summary = json.loads((out / "plan.json").read_text())
    assert summary["verified"] and summary["domain_margin_proven"]
    assert summary["domain_margin_min"] == pytest.approx(math.radians(5.0), abs=1e-9)
    data = np.load(out / "trajectory.npz")
    np.testing.assert_array_equal(data["lower"], [-np.inf, math.radians(-10.0)])
    np.testing.assert_array_equal(data["upper"], [np.inf, math.radians(10.0)])


def test_plan_keeps_each_joint_limit_of_a_serial_robot(tmp_path):
    """robocert.planner.plan on the RR arm with only link 2 limited to [-10, 10] deg: D' is
    (-inf, inf) x [-10, 10] deg, and the path to q2 = -90 deg is refused, 80 deg outside at
    its end."""
    from robocert.planner import plan
    from robocert.planner.planning import joint_limit_box

    _rr_task(tmp_path, "[-10.0, 10.0]", "[[0.0, 0.0]]")
    robot = load_robot(tmp_path / "rr_limited.toml")
    lo, hi = joint_limit_box(robot)
    np.testing.assert_array_equal(lo, [-np.inf, math.radians(-10.0)])
    np.testing.assert_array_equal(hi, [np.inf, math.radians(10.0)])
    path = via_points([[0.0, 0.0], [0.0, -90.0]], degrees=True)
    with pytest.raises(DomainExitError, match=r"q2 = .* deg, bounds \[-10\.0000, "
                                              r"10\.0000\] deg, outside by 80\.0000 deg") as info:
        plan(robot, path, v_max=1.0, gridpoints=200)
    assert info.value.constraint == "domain[q2]"
    assert info.value.excess == pytest.approx(math.radians(80.0), abs=1e-9)
    # without any joint limit there is no box: nothing to leave
    assert joint_limit_box(load_robot("examples/robots/rr.toml")) is None


def _to_json(d):
    from robocert.io import to_jsonable

    return json.loads(json.dumps(to_jsonable(d), allow_nan=False))


def test_plan_result_round_trip(rr):
    """PlanResult.from_dict(to_dict()) gives the same result, also from plan.json's JSON
    (null read back as inf where a number has no bound); bad fields are named."""
    from robocert.planner import PlanResult, plan

    lim = limits_from_robot(rr, acceleration=[4.0, 4.0], torque=[30.0, np.inf])
    res = plan(rr, [via_points([[0.0, 0.0], [0.6, -0.25]]), via_points([[0.6, -0.25],
                                                                      [1.2, -0.5]])],
               limits=lim, v_max=1.5, mode="duration", duration=3.0, gridpoints=200)
    d = res.to_dict()
    assert res.legs == 2 and res.verified and res.v_max_from == "plan.v_max"
    assert res.duration == pytest.approx(3.0, rel=1e-12)
    assert res.qdot_norm_max <= 1.5 and res.trajectory.duration == pytest.approx(3.0)
    back = PlanResult.from_dict(d)
    assert back == res and back.trajectory is None
    assert _to_json(back.to_dict()) == _to_json(d)
    assert list(back.to_dict()) == list(d)
    # through JSON: torque_limit [30, inf] is written [30, null] and read back as inf
    js = _to_json(d)
    assert js["torque_limit"] == [30.0, None] and js["r"] is None
    again = PlanResult.from_dict(js)
    assert again == res
    assert again.torque_limit[1] == np.inf and again.v_max == 1.5
    # the report section reads the result: the same text from plan.json's content
    from robocert.report.plan import plan_section

    text = plan_section(again)
    assert text == plan_section(res)
    assert f"| duration | {res.duration:.4g} s (minimum time {res.t_min:.4g} s) |" in text
    assert "limits 30, inf |" in text
    assert "| 1.5 rad/s from plan.v_max, not from a certificate |" in text
    with pytest.raises(CertificateError, match="field 'qdot_norm_max' is missing"):
        PlanResult.from_dict({k: v for k, v in js.items() if k != "qdot_norm_max"})
    with pytest.raises(CertificateError, match="field 'verified' must be a bool"):
        PlanResult.from_dict({**js, "verified": "yes"})
    with pytest.raises(CertificateError, match="field 'torque_max' must be a list"):
        PlanResult.from_dict({**js, "torque_max": 3.0})


def test_plan_takes_a_certificate_object(rpdr):
    """robocert.planner.plan with a DomainCertificate: v_max = r* f_i (the loop restarts
    from the previous iterate), D' from the certificate, its proven c1 making the D'
    margin and the torque bound proven."""
    from robocert.certifier.domain import DomainSpec, certify_domain
    from robocert.planner import plan
    from robocert.planner.ik import attach_full
    from robocert.tasks import load_task

    task = load_task("examples/tasks/rpdr_pick_place.toml")
    cert = certify_domain(rpdr, DomainSpec.from_task(task, rpdr))
    path = attach_full(rpdr, via_points([[-150.0, -160.0], [-90.0, -100.0]], degrees=True))
    res = plan(rpdr, path, certificate=cert, f_i=1000.0)
    assert res.v_max_from == "r* * f_i" and cert.restart["valid"]
    assert res.v_max == pytest.approx(cert.restart["r"] * 1000.0, rel=1e-12)
    assert res.r == cert.r and res.r_restart == cert.restart["r"]
    assert res.v_max_proven is cert.proven is res.r_proven is True
    assert res.verified and res.qdot_norm_max <= res.v_max
    assert res.domain_margin_proven and res.torque_upper_proven
    np.testing.assert_array_equal(res.trajectory.lower, cert.domain.lower)
    np.testing.assert_array_equal(res.trajectory.upper, cert.domain.upper)
    # the same from the certificate's dict, as certificate.json holds it
    again = plan(rpdr, path, certificate=cert.to_dict(), f_i=1000.0)
    assert again == res
    with pytest.raises(PlanningError, match="give either v_max or f_i, not both"):
        plan(rpdr, path, certificate=cert, f_i=1000.0, v_max=1.0)
