"""Closed-chain model: file validation, the reduced model against an independent
constrained simulation (IDAS), energy finite differences and skew symmetry."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robocert.dynamics import load_robot
from robocert.dynamics.closed import ClosedChainRobot, parse_closed_chain
from robocert.dynamics.rpdr import (
    TABLE_4_1,
    rpdr_g_full,
    rpdr_psi_jac,
    rpdr_sigma_analytic,
)
from robocert.errors import RobotFileError, SigmaError

RPDR = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"
Q0 = np.radians([-120.0, -130.0])   # inside the region D of section 4.3


@pytest.fixture(scope="module")
def robot() -> ClosedChainRobot:
    return load_robot(RPDR, compiled=False)


def _variant(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    text = RPDR.read_text()
    for old, new in edits:
        assert old in text, old  # guards the test itself, not the code under test
        text = text.replace(old, new, 1)
    out = tmp_path / "variant.toml"
    out.write_text(text)
    return out


# ----------------------------------------------------------------------- file format
def test_coordinates_and_attributes(robot: ClosedChainRobot) -> None:
    assert robot.n == 2 and robot.n_full == 4
    assert robot.actuated_names == ("left.link1", "right.link2")
    assert robot.full_names == ("left.link1", "right.link2", "left.link3", "right.link4")
    assert robot.assembly_mode == "-"
    assert len(robot.chains) == 2 and robot.chains[1].desc.base_position[0] == 0.3048
    assert np.all(np.isinf(robot.lower_full)) and np.all(robot.upper_full == np.inf)
    # alpha = [I 0] (eq. 4.16): the last n rows of psi_q' select the actuated joints.
    jac = robot.psi_jac(robot.reference)
    np.testing.assert_array_equal(jac[2:], np.array([[1, 0, 0, 0], [0, 1, 0, 0]]))
    np.testing.assert_allclose(robot.phi(robot.reference), 0.0, atol=1e-12)


@pytest.mark.parametrize("edits, match", [
    ((('chain_b = "right"', 'chain_b = "middle"'),),
     r"rpdr.toml|variant.toml: closure 1 \(end effector\): field 'chain_b': no chain named "
     r"'middle' \(chains: left, right\)"),
    ((('actuated = ["left.link1", "right.link2"]', 'actuated = ["left.link1"]'),),
     r"robot: field 'actuated': expected 2 actuated joints for the mobility n' - equations "
     r"= 4 - 2 = 2, got 1"),
    ((('actuated = ["left.link1", "right.link2"]', 'actuated = ["left.link1", "right.elbow"]'),),
     r"robot: field 'actuated': no joint named 'right.elbow'"),
    ((('actuated = ["left.link1", "right.link2"]', 'actuated = ["left.link1", "left.link1"]'),),
     r"field 'actuated': joint 'left.link1' listed twice"),
    ((('name = "link3"\njoint = "R"\nalpha = 0.0', 'name = "link3"\njoint = "R"\nalpha = 90.0'),),
     r"closure 1 \(end effector\): field 'type': planar closure on a non-planar chain 'left': "
     r"joint 2 \(link3\) has axis"),
    ((('type = "planar"', 'type = "spatial"'),),
     r"field 'actuated': expected 1 actuated joints for the mobility n' - equations = "
     r"4 - 3 = 1, got 2"),
    ((('type = "planar"', 'type = "planer"'),),
     r"closure 1 \(end effector\): field 'type': must be one of 'planar', 'spatial'"),
    ((('[[chain]]\nname = "right"', '[[chain]]\nname = "left"'),),
     r"chain 2 \(left\): field 'name': duplicate chain name 'left'"),
    ((('mode = "-"', 'mode = "+"'),),
     r"assembly: field 'analytic': the reference configuration is not in assembly mode '\+'"),
    ((('reference = [0.0, 180.0, 120.0, -120.0]', 'reference = [180.0, 0.0, 120.0, -120.0]'),),
     r"assembly: field 'reference': cannot be brought onto the constraints"),
    ((('reference = [0.0, 180.0, 120.0, -120.0]', 'reference = [0.0, 180.0, 120.0]'),),
     r"assembly: field 'reference': expected 4 numbers, got 3"),
    ((('[assembly]\n', '[assembly]\ncolour = "red"\n'),),
     r"assembly: field 'colour': unknown key"),
    ((('name = "left"\n', 'name = "left"\ngravity = [0.0, 0.0, -9.81]\n'),),
     r"chain 1 \(left\): field 'gravity': gravity is set once, at the top level"),
    # physical ranges (robocert.dynamics.description)
    ((('point_a = [0.3048, 0.0, 0.0]', 'point_a = [1e308, 0.0, 0.0]'),),
     r"closure 1 \(end effector\): field 'point_a': entries must be within \[-1000, 1000\] m, "
     r"got 1e\+308"),
    ((('reference = [0.0, 180.0, 120.0, -120.0]', 'reference = [0.0, 1e300, 120.0, -120.0]'),),
     r"assembly: field 'reference': entry 2 \(right\.link2\) must be within "
     r"\[-3600, 3600\] deg, got 1e\+300"),
    ((('gravity = [0.0, -9.81, 0.0]', 'gravity = [0.0, -1e308, 0.0]'),),
     r"robot: field 'gravity': entries must be within \[-1000, 1000\] m/s\^2, got -1e\+308"),
    ((('gravity = [0.0, -9.81, 0.0]', 'gravity = [800.0, -800.0, 0.0]'),),
     r"robot: field 'gravity': norm must be <= 1000 m/s\^2, got 1131\.37"),
    ((('position = [0.3048, 0.0, 0.0]', 'position = [1e308, 0.0, 0.0]'),),
     r"chain 2 \(right\) base: field 'position': entries must be within \[-1000, 1000\] m"),
])
def test_file_errors(tmp_path: Path, edits: tuple, match: str) -> None:
    with pytest.raises(RobotFileError, match=match):
        load_robot(_variant(tmp_path, *edits), compiled=False)


def test_missing_closure_table(tmp_path: Path) -> None:
    text = RPDR.read_text().split("[[closure]]")[0]
    path = tmp_path / "open.toml"
    path.write_text(text)
    with pytest.raises(RobotFileError, match=r"robot: field 'closure': missing required field"):
        load_robot(path, compiled=False)


def test_closed_chain_must_join_two_chains(tmp_path: Path) -> None:
    path = _variant(tmp_path, ('chain_b = "right"', 'chain_b = "left"'))
    with pytest.raises(RobotFileError, match=r"field 'chain_b': a closure must join two "
                                             r"different chains"):
        load_robot(path, compiled=False)


def test_sigma_errors(robot: ClosedChainRobot) -> None:
    # q1 = 180, q2 = 0 puts the elbows 0.8636 m apart > a3 + a4 = 0.6096 m.
    far = np.radians([180.0, 0.0])
    with pytest.raises(SigmaError, match=r"RPDR: no assembly at q = \[180.0, 0.0\] deg"):
        robot.sigma(far)
    with pytest.raises(SigmaError, match=r"did not converge|singular"):
        robot.sigma(far, method="newton")
    with pytest.raises(SigmaError, match=r"unknown sigma method 'bisection'"):
        robot.sigma(Q0, method="bisection")
    with pytest.raises(SigmaError, match=r"q must have 2 entries, got shape \(3,\)"):
        robot.sigma([0.0, 1.0, 2.0])


# ------------------------------------------------------------- a generic closed chain
FOURBAR = """
name = "four-bar"
kind = "closed_chain"
gravity = [0.0, -9.81, 0.0]
actuated = ["crank.crank"]
[assembly]
mode = "open"
reference = [60.0, -40.0, 100.0]
[[chain]]
name = "crank"
[[chain.link]]
name = "crank"
joint = "R"
alpha = 0.0
a = 0.0
d = 0.0
theta = 0.0
mass = 0.5
com = [0.05, 0.0, 0.0]
inertia = [0.0, 1e-3, 1e-3]
[[chain.link]]
name = "coupler"
joint = "R"
alpha = 0.0
a = 0.1
d = 0.0
theta = 0.0
mass = 0.8
com = [0.15, 0.01, 0.0]
inertia = [0.0, 4e-3, 4e-3]
[[chain]]
name = "rocker"
[chain.base]
position = [0.25, 0.0, 0.0]
rpy = [0.0, 0.0, 30.0]
[[chain.link]]
name = "rocker"
joint = "R"
alpha = 0.0
a = 0.0
d = 0.0
theta = 0.0
mass = 0.6
com = [0.1, 0.0, 0.0]
inertia = [0.0, 2e-3, 2e-3]
[[closure]]
chain_a = "crank"
point_a = [0.3, 0.0, 0.0]
chain_b = "rocker"
point_b = [0.2, 0.0, 0.0]
type = "planar"
"""


def test_four_bar_reduced_model(tmp_path: Path) -> None:
    """A one-dof four-bar (no closed form): Newton sigma, D and g against energy FDs."""
    path = tmp_path / "fourbar.toml"
    path.write_text(FOURBAR)
    fb = load_robot(path, compiled=False)
    assert (fb.n, fb.n_full, fb.full_names) == (1, 3, ("crank.crank", "crank.coupler",
                                                        "rocker.rocker"))
    q = np.array([0.9])
    res = fb.sigma(q)
    assert res.converged and res.residual < 1e-10
    h = 1e-5
    sig = [fb.sigma(q + s * h, res.q_full).q_full for s in (-1.0, 1.0)]
    dqf = (sig[1] - sig[0]) / (2 * h)
    np.testing.assert_allclose(fb.rho(res.q_full)[:, 0], dqf, rtol=1e-7, atol=1e-9)
    d_fd = dqf @ fb.D_full(res.q_full) @ dqf
    np.testing.assert_allclose(fb.D(q)[0, 0], d_fd, rtol=1e-7)
    g_fd = (fb.V(sig[1]) - fb.V(sig[0])) / (2 * h)
    np.testing.assert_allclose(fb.g(q)[0], g_fd, rtol=1e-7)
    # the iteration of eq. 5.3 from a nearby solution agrees with Newton
    it = fb.sigma(q + 0.01, res.q_full, method="iteration", m=12)
    np.testing.assert_allclose(it.q_full, fb.sigma(q + 0.01).q_full, atol=1e-10)
    assert parse_closed_chain({"kind": "closed_chain"} | _toml(FOURBAR), "x").n == 1


def _toml(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


# ------------------------------------------------- reduced model vs constrained system
def _constrained_simulation(robot: ClosedChainRobot, qf0: np.ndarray, dqf0: np.ndarray,
                            grid: np.ndarray) -> np.ndarray:
    """Free system + Lagrange multipliers, index reduced to 1, integrated by IDAS.

    D' a + C' v + g' = phi_q'^T lambda,  phi_q' a + (d/dt phi_q') v = 0.
    """
    nf, nc = robot.n_full, robot.n_full - robot.n
    qf, v = ca.SX.sym("qf", nf), ca.SX.sym("v", nf)
    a, lam = ca.SX.sym("a", nf), ca.SX.sym("lam", nc)
    phi = robot.sym.phi(qf)
    phi_q = ca.jacobian(phi, qf)
    gamma = ca.jacobian(ca.jtimes(phi, qf, v), qf) @ v
    alg = ca.vertcat(robot.sym.D_full(qf) @ a + robot.sym.C_full(qf, v) @ v
                     + robot.sym.g_full(qf) - phi_q.T @ lam, phi_q @ a + gamma)
    dae = {"x": ca.vertcat(qf, v), "z": ca.vertcat(a, lam), "ode": ca.vertcat(v, a),
           "alg": alg}
    integ = ca.integrator("constrained", "idas", dae, 0.0, grid,
                          {"abstol": 1e-11, "reltol": 1e-11, "max_num_steps": 100000})
    out = integ(x0=np.concatenate([qf0, dqf0]), z0=np.zeros(nf + nc))
    return np.asarray(out["xf"]).T   # (len(grid), 2 n')


def test_reduced_model_matches_constrained_simulation(robot: ClosedChainRobot) -> None:
    dq0 = np.array([1.5, -1.0])
    qf0 = robot.sigma(Q0).q_full
    dqf0 = robot.rho(qf0) @ dq0
    grid = np.linspace(0.1, 1.0, 10)
    dae = _constrained_simulation(robot, qf0, dqf0, grid)

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:   # eq. 4.10 with u = 0
        return np.concatenate([x[2:], robot.forward_dynamics(x[:2], x[2:], np.zeros(2))])

    red = solve_ivp(rhs, (0.0, 1.0), np.concatenate([Q0, dq0]), method="DOP853",
                    t_eval=grid, rtol=1e-12, atol=1e-12)
    assert red.success
    q_red = red.y[:2].T
    # the motion is substantial and stays away from singular configurations
    assert np.max(np.abs(q_red - Q0)) > 0.5
    dets = [robot.det_psi_jac(robot.sigma(q).q_full) for q in q_red]
    assert min(abs(d) for d in dets) > 1e-2
    np.testing.assert_allclose(dae[:, :2], q_red, atol=1e-8)
    np.testing.assert_allclose(dae[:, 4:6], red.y[2:].T, atol=1e-7)
    for row, q in zip(dae, q_red, strict=True):
        np.testing.assert_allclose(row[2:4], robot.sigma(q).q_full[2:], atol=1e-8)
        assert np.max(np.abs(robot.phi(row[:4]))) < 1e-8


# ------------------------------------------------------ energies and skew symmetry
def _sigma_fd(robot: ClosedChainRobot, q: np.ndarray, dq: np.ndarray, h: float) -> np.ndarray:
    plus = robot.sigma(q + h * dq).q_full
    minus = robot.sigma(q - h * dq).q_full
    return (plus - minus) / (2 * h)


@pytest.mark.parametrize("q_deg", [(-120.0, -130.0), (-95.0, -150.0), (10.0, 175.0)])
def test_reduced_D_g_from_energy_fd(robot: ClosedChainRobot, q_deg: tuple) -> None:
    """D from the kinetic energy 1/2 dq'^T D' dq' with dq' = d sigma/dt by central
    differences of the closed-form sigma; g from dV(sigma(q))/dq."""
    q = np.radians(q_deg)
    qf = robot.sigma(q).q_full
    dfull = robot.D_full(qf)
    h = 1e-5

    def kinetic(dq: np.ndarray) -> float:
        dqf = _sigma_fd(robot, q, dq, h)
        return 0.5 * dqf @ dfull @ dqf

    e = np.eye(2)
    d_fd = np.array([[kinetic(e[i] + e[j]) - kinetic(e[i]) - kinetic(e[j])
                      if i != j else 2 * kinetic(e[i]) for j in range(2)] for i in range(2)])
    np.testing.assert_allclose(robot.D(q), d_fd, rtol=1e-7, atol=1e-10)
    g_fd = np.array([(robot.V(robot.sigma(q + h * e[i]).q_full)
                      - robot.V(robot.sigma(q - h * e[i]).q_full)) / (2 * h) for i in range(2)])
    np.testing.assert_allclose(robot.g(q), g_fd, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(robot.rho(qf), np.column_stack(
        [_sigma_fd(robot, q, e[i], h) for i in range(2)]), rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("q_deg, dq", [((-120.0, -130.0), (0.7, -1.3)),
                                       ((-140.0, -110.0), (-2.0, 0.4))])
def test_skew_symmetry_and_christoffel_form(robot: ClosedChainRobot, q_deg: tuple,
                                            dq: tuple) -> None:
    """Ddot - 2C is skew (property 1.2 for the reduced model, [22]) and C dq equals
    Ddot dq - 1/2 d/dq (dq^T D dq), both with D(q) differentiated numerically."""
    q, dq = np.radians(q_deg), np.asarray(dq)
    h = 1e-5
    d_dot = (robot.D(q + h * dq) - robot.D(q - h * dq)) / (2 * h)
    cmat = robot.C(q, dq)
    n_mat = d_dot - 2 * cmat
    np.testing.assert_allclose(n_mat + n_mat.T, 0.0, atol=1e-8)
    grad = np.array([(dq @ robot.D(q + h * e) @ dq - dq @ robot.D(q - h * e) @ dq) / (2 * h)
                     for e in np.eye(2)])
    np.testing.assert_allclose(cmat @ dq, d_dot @ dq - 0.5 * grad, atol=1e-8)
    # symbolic Ddot along dq' = rho dq: exact skew symmetry
    qf_s, dqf_s = robot.sym.D.sx_in(0), ca.SX.sym("dqf", 4)
    ddot = ca.Function("ddot", [qf_s, dqf_s],
                       [ca.jtimes(robot.sym.D(qf_s), qf_s, dqf_s)])
    qf = robot.sigma(q).q_full
    dqf = robot.rho(qf) @ dq
    n_sym = np.asarray(ddot(qf, dqf)) - 2 * cmat
    np.testing.assert_allclose(n_sym + n_sym.T, 0.0, atol=1e-12)
    # inverse and forward dynamics are consistent
    ddq = np.array([0.3, -0.8])
    u = robot.inverse_dynamics(q, dq, ddq)
    np.testing.assert_allclose(u, robot.D(q) @ ddq + cmat @ dq + robot.g(q), atol=1e-12)
    np.testing.assert_allclose(robot.forward_dynamics(q, dq, u), ddq, atol=1e-9)
    np.testing.assert_allclose(robot.rhodot(qf, dqf), np.column_stack(
        [(robot.rho(qf + h * dqf)[:, i] - robot.rho(qf - h * dqf)[:, i]) / (2 * h)
         for i in range(2)]), atol=1e-7)


@pytest.mark.parametrize("q_deg", [(-120.0, -130.0), (-95.0, -150.0), (10.0, 175.0)])
def test_reduced_dg_against_printed_closed_forms(robot: ClosedChainRobot,
                                                 q_deg: tuple) -> None:
    """dg/dq of the reduced model against central differences of g(q) = rho^T g'(sigma(q))
    built only from the printed closed forms (4.17), (4.22), (4.23)-(4.24)."""
    def g_printed(q: np.ndarray) -> np.ndarray:
        qf = rpdr_sigma_analytic(q, -1, TABLE_4_1)[0]   # the file's mode "-"
        jac = rpdr_psi_jac(qf, TABLE_4_1)
        rho = np.vstack([np.eye(2), -np.linalg.solve(jac[:2, 2:], jac[:2, :2])])  # eq. 4.9
        return rho.T @ rpdr_g_full(qf, TABLE_4_1)                                 # eq. 4.14

    q, h = np.radians(q_deg), 1e-6
    np.testing.assert_allclose(robot.g(q), g_printed(q), rtol=1e-9, atol=1e-12)
    fd = np.column_stack([(g_printed(q + h * e) - g_printed(q - h * e)) / (2 * h)
                          for e in np.eye(2)])
    dg = robot.dg(q)
    assert dg.shape == (2, 2)
    np.testing.assert_allclose(dg, dg.T, atol=1e-12)
    np.testing.assert_allclose(dg, fd, rtol=1e-6, atol=1e-7)
