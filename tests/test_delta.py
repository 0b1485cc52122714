"""The spatial Delta (examples/robots/delta.toml): the closed-form sigma against Newton and
the fixed-matrix iteration (5.3), the reduced model against an independent Pinocchio model
(constraint-Jacobian reduction and constraintDynamics with 3-D point constraints), the
reduced forward dynamics against a Lagrange-multiplier DAE integrated by IDAS, and the
closed form over random Delta geometries."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from robocert.dynamics import load_robot, realtime
from robocert.dynamics.closed import ClosedChainRobot
from robocert.dynamics.delta import (
    DeltaChain,
    delta_chain_passive,
    delta_params_from_robot,
    delta_sigma_analytic,
)
from robocert.dynamics.description import parse_serial
from robocert.dynamics.serial import chain_kinematics
from robocert.errors import RobotFileError, SigmaError

DELTA = Path(__file__).resolve().parents[1] / "examples" / "robots" / "delta.toml"
# The stated design of the file, written out again for the independent models.
R_BASE, R_PLATFORM, L_UP, L_FORE = 0.2, 0.05, 0.3, 0.8
M_UP, M_FORE, M_PLATFORM, J_MOTOR, GEAR = 0.9, 0.25, 0.5, 1.0e-4, 25.0
AZIMUTH = np.radians([0.0, 120.0, 240.0])
ACT, PAS = [0, 3, 6], [1, 2, 4, 5, 7, 8]      # Pinocchio coordinates: chain by chain


@pytest.fixture(scope="module")
def robot() -> ClosedChainRobot:
    return load_robot(DELTA, compiled=False)


def _workspace(robot: ClosedChainRobot, count: int, seed: int) -> list[np.ndarray]:
    """Random shoulder angles in [-20, 70] deg with an assembly, away from singularities."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < count:
        q = np.radians(rng.uniform(-20.0, 70.0, 3))
        try:
            qf = robot.sigma(q).q_full
        except SigmaError:
            continue
        if np.linalg.cond(robot.psi_jac(qf)[:6, 3:]) < 1e3:
            out.append(q)
    return out


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def _symmetric_platform(theta: float, mode: int, r_eff: float = R_BASE - R_PLATFORM,
                        l_up: float = L_UP, l_fore: float = L_FORE) -> tuple[float, float]:
    """All shoulders at theta: the platform height on the axis and the elbow angle."""
    rho = r_eff + l_up * math.cos(theta)
    h = math.sqrt(l_fore ** 2 - rho ** 2)
    return -l_up * math.sin(theta) + mode * h, math.atan2(-mode * h, -rho) - theta


# ------------------------------------------------------------------------ the file
def test_file_coordinates_and_reference(robot: ClosedChainRobot) -> None:
    assert (robot.n, robot.n_full, robot.assembly_mode) == (3, 9, "below")
    assert robot.full_names == ("arm1.shoulder", "arm2.shoulder", "arm3.shoulder",
                                "arm1.elbow", "arm1.forearm", "arm2.elbow", "arm2.forearm",
                                "arm3.elbow", "arm3.forearm")
    assert robot.has_analytic_sigma
    z, elbow = _symmetric_platform(math.radians(30.0), -1)
    np.testing.assert_allclose(robot.end_effector(robot.reference), [0.0, 0.0, z], atol=1e-12)
    np.testing.assert_allclose(robot.reference[3:], [elbow, 0.0] * 3, atol=1e-12)
    links = robot.desc.chains[0].links
    assert links[0].rotor_inertia == pytest.approx(GEAR ** 2 * J_MOTOR)
    assert links[0].torque_max == pytest.approx(60.0)
    # forearm with a third of the platform at its tip: mass, centre of mass, inertia
    m3 = M_FORE + M_PLATFORM / 3
    c3 = (M_FORE * L_FORE / 2 + M_PLATFORM / 3 * L_FORE) / m3
    i3 = (M_FORE * L_FORE ** 2 / 12 + M_FORE * (L_FORE / 2 - c3) ** 2
          + M_PLATFORM / 3 * (L_FORE - c3) ** 2)
    assert links[2].mass == pytest.approx(m3, rel=1e-15)
    np.testing.assert_allclose(links[2].com, [c3, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(np.diag(links[2].inertia), [0.0, i3, i3], rtol=1e-15)
    for c, gam in enumerate(AZIMUTH):
        np.testing.assert_allclose(robot.desc.chains[c].base_position,
                                   0.15 * np.array([math.cos(gam), math.sin(gam), 0.0]),
                                   atol=1e-15)


@pytest.mark.parametrize("theta_deg", [-10.0, 30.0, 65.0])
def test_symmetric_configurations_both_modes(robot: ClosedChainRobot, theta_deg: float) -> None:
    theta = math.radians(theta_deg)
    q = np.full(3, theta)
    params = delta_params_from_robot(robot)
    for mode in (-1, 1):
        z, elbow = _symmetric_platform(theta, mode)
        qf = delta_sigma_analytic(q, mode, params)
        assert qf is not None
        np.testing.assert_allclose(robot.end_effector(qf), [0.0, 0.0, z], atol=1e-12)
        np.testing.assert_allclose(qf[3:], [elbow, 0.0] * 3, atol=1e-12)
    below = robot.sigma(q).q_full
    assert robot.end_effector(below)[2] < -L_UP * math.sin(theta)


def test_sigma_three_ways(robot: ClosedChainRobot) -> None:
    for q in _workspace(robot, 12, seed=3):
        exact = robot.sigma(q, method="analytic")
        assert exact.converged and exact.residual < 1e-13
        np.testing.assert_allclose(robot.phi(exact.q_full), 0.0, atol=1e-13)
        newton = robot.sigma(q, method="newton")
        np.testing.assert_allclose(newton.q_full, exact.q_full, atol=1e-10)
        start = robot.sigma(q - np.radians([1.0, -0.8, 0.6])).q_full
        it = robot.sigma(q, start, method="iteration", m=8)
        assert it.converged
        np.testing.assert_allclose(it.q_full, exact.q_full, atol=1e-10)
        np.testing.assert_allclose(robot.phi(it.q_full), 0.0, atol=1e-10)


def test_universal_joint_inverse_kinematics_general_rows() -> None:
    """Chains with arbitrary DH rows (elbow offsets, skewed axes, tip off the forearm
    axis, rotated bases): one of the two branches returns the joint angles that the
    serial forward kinematics put the tip at, the other reaches the same point."""
    rng = np.random.default_rng(0)
    for _ in range(40):
        alpha, theta = rng.uniform(-170.0, 170.0, 3), rng.uniform(-170.0, 170.0, 3)
        alpha[2] = rng.choice([-1.0, 1.0]) * rng.uniform(20.0, 160.0)
        a, d = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        a[2] = d[2] = 0.0
        tip = rng.uniform(-1.0, 1.0, 3)
        links = [{"name": f"j{i}", "joint": "R", "alpha": float(alpha[i]), "a": float(a[i]),
                  "d": float(d[i]), "theta": float(theta[i]), "mass": 0.0,
                  "com": [0.0, 0.0, 0.0], "inertia": [0.0, 0.0, 0.0]} for i in range(3)]
        desc = parse_serial({"gravity": [0.0, 0.0, -9.81], "link": links,
                             "base": {"position": rng.uniform(-1, 1, 3).tolist(),
                                      "rpy": rng.uniform(-170, 170, 3).tolist()}}, "random")
        qs = ca.SX.sym("q", 3)
        rots, origins, _ = chain_kinematics(desc, qs)
        forward = ca.Function("tip", [qs], [origins[-1] + rots[-1] @ ca.DM(tip)])
        chain = DeltaChain(desc.base_position, desc.base_rotation, np.radians(alpha), a, d,
                           np.radians(theta), tip)
        q = rng.uniform(-3.0, 3.0, 3)
        point = np.asarray(forward(q)).ravel()
        sols = [delta_chain_passive(chain, float(q[0]), point, b) for b in (1, -1)]
        assert all(x is not None for x in sols)
        for x in sols:
            np.testing.assert_allclose(np.asarray(forward(np.r_[q[0], x])).ravel(), point,
                                       atol=1e-12)
        assert min(np.max(np.abs(_wrap(x - q[1:]))) for x in sols) < 1e-9


def test_unrolled_iteration_function(robot: ClosedChainRobot) -> None:
    """The unrolled eq. 5.3 of the real-time code (the Function the generated C comes
    from) along a warm-started path, against the closed form."""
    solve = realtime.sigma_iteration_function(robot, 8)
    s = np.linspace(0.0, 1.0, 40)
    path = np.radians([25.0, 35.0, 45.0]) + 0.2 * np.column_stack(
        [np.sin(3 * s), np.sin(4 * s), np.cos(5 * s) - 1.0])
    qf = robot.sigma(path[0]).q_full
    for q in path[1:]:
        out, res = solve(q, qf)
        qf = np.asarray(out).ravel()
        assert float(res) < 1e-12
        np.testing.assert_allclose(qf, robot.sigma(q).q_full, atol=1e-10)


def test_reduced_model_skew_symmetry(robot: ClosedChainRobot) -> None:
    """Ddot - 2C is skew (property 1.2 for the reduced model) with Ddot by central
    differences of D(sigma(q)) along dq; inverse and forward dynamics agree."""
    rng = np.random.default_rng(2)
    for q in _workspace(robot, 3, seed=4):
        dq, h = rng.uniform(-2.0, 2.0, 3), 1e-6
        d_dot = (robot.D(q + h * dq) - robot.D(q - h * dq)) / (2 * h)
        n_mat = d_dot - 2 * robot.C(q, dq)
        np.testing.assert_allclose(n_mat + n_mat.T, 0.0, atol=1e-7)
        ddq = rng.uniform(-5.0, 5.0, 3)
        u = robot.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(robot.forward_dynamics(q, dq, u), ddq, atol=1e-9)


def test_branch_nearest_to_start(robot: ClosedChainRobot) -> None:
    q = np.radians([20.0, 35.0, 45.0])
    params = delta_params_from_robot(robot)
    below = robot.sigma(q).q_full
    above = delta_sigma_analytic(q, 1, params)
    assert above is not None and robot.end_effector(above)[2] > robot.end_effector(below)[2]
    np.testing.assert_allclose(robot.sigma(q, above + 0.01, method="analytic").q_full, above,
                               atol=1e-12)
    # the other universal-joint solution of chain 2, shifted by 2 pi: kept when started there
    other = below.copy()
    other[5:7] = [below[5] + math.pi, math.pi - below[6]]
    other[3] += 2.0 * math.pi
    near = robot.sigma(q, other, method="analytic")
    assert near.residual < 1e-13
    np.testing.assert_allclose(near.q_full, other, atol=1e-12)
    np.testing.assert_allclose(robot.end_effector(near.q_full), robot.end_effector(below),
                               atol=1e-12)
    with pytest.raises(SigmaError, match=r"Delta: no assembly at q = \[180.0, 0.0, 0.0\] deg"):
        robot.sigma(np.radians([180.0, 0.0, 0.0]))


def _variant(tmp_path: Path, old: str, new: str, source: Path = DELTA) -> Path:
    text = source.read_text()
    assert old in text, old  # guards the test itself, not the code under test
    out = tmp_path / "variant.toml"
    out.write_text(text.replace(old, new, 1))
    return out


@pytest.mark.parametrize("old, new, match", [
    ('mode = "below"', 'mode = "sideways"',
     r"assembly: field 'analytic': the delta closed form needs assembly.mode 'below' or "
     r"'above'"),
    ('mode = "below"', 'mode = "above"',
     r"assembly: field 'analytic': the reference configuration is not in assembly mode "
     r"'above'"),
    ('analytic = "delta"', 'analytic = "hexapod"',
     r"assembly: field 'analytic': must be one of 'rpdr', 'delta'"),
    ('chain_a = "arm1"\npoint_a = [0.8, 0.0, 0.0]\nchain_b = "arm3"',
     'chain_a = "arm1"\npoint_a = [0.7, 0.0, 0.0]\nchain_b = "arm3"',
     r"field 'analytic': the delta closures must use one tip point per chain; chain 'arm1'"),
    ("alpha = 90.0\na = 0.0\nd = 0.0", "alpha = 90.0\na = 0.0\nd = 0.01",
     r"needs a = d = 0 for the third joint \(intersecting universal-joint axes\), chain "
     r"'arm1'"),
])
def test_closed_form_file_errors(tmp_path: Path, old: str, new: str, match: str) -> None:
    with pytest.raises(RobotFileError, match=match):
        load_robot(_variant(tmp_path, old, new), compiled=False)


def test_delta_closed_form_refuses_the_rpdr(tmp_path: Path) -> None:
    rpdr = DELTA.parent / "rpdr.toml"
    with pytest.raises(RobotFileError, match=r"field 'analytic': the delta closed form needs "
                                             r"three RRR chains"):
        load_robot(_variant(tmp_path, 'analytic = "rpdr"', 'analytic = "delta"', rpdr),
                   compiled=False)


# ---------------------------------------------------- an independent Pinocchio model
def _rod(mass: float, length: float) -> pin.Inertia:
    return pin.Inertia(mass, np.array([length / 2, 0.0, 0.0]),
                       np.diag([0.0, mass * length ** 2 / 12, mass * length ** 2 / 12]))


class PinDelta:
    """The design built from its geometry, not from the file: shoulder and first elbow
    axis about the local y (the tangent), second elbow axis about the local z; the whole
    platform mass on the tip of chain 1."""

    TIP = pin.SE3(np.eye(3), np.array([L_FORE, 0.0, 0.0]))

    def __init__(self) -> None:
        model = pin.Model()
        model.gravity.linear = np.array([0.0, 0.0, -9.81])
        self.tips = []
        for i, gam in enumerate(AZIMUTH):
            c, s = math.cos(gam), math.sin(gam)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            shoulder = model.addJoint(0, pin.JointModelRY(),
                                      pin.SE3(rot, (R_BASE - R_PLATFORM) * rot[:, 0]),
                                      f"shoulder{i}")
            model.appendBodyToJoint(shoulder, _rod(M_UP, L_UP), pin.SE3.Identity())
            elbow = model.addJoint(shoulder, pin.JointModelRY(),
                                   pin.SE3(np.eye(3), np.array([L_UP, 0.0, 0.0])), f"elbow{i}")
            fore = model.addJoint(elbow, pin.JointModelRZ(), pin.SE3.Identity(), f"forearm{i}")
            model.appendBodyToJoint(fore, _rod(M_FORE, L_FORE), pin.SE3.Identity())
            if i == 0:
                model.appendBodyToJoint(fore, pin.Inertia(M_PLATFORM, self.TIP.translation,
                                                          np.zeros((3, 3))), pin.SE3.Identity())
            self.tips.append(fore)
        armature = np.zeros(9)
        armature[ACT] = GEAR ** 2 * J_MOTOR
        model.armature = armature
        self.model, self.data = model, model.createData()

    def constraints(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Platform point of chain 1, phi = [p1 - p2; p1 - p3] and its Jacobian."""
        pin.computeJointJacobians(self.model, self.data, q)
        pts, jacs = [], []
        for j in self.tips:
            placement = self.data.oMi[j]
            point = (placement * self.TIP).translation
            jac = pin.getJointJacobian(self.model, self.data, j, pin.LOCAL_WORLD_ALIGNED)
            pts.append(point)
            jacs.append(jac[:3] - pin.skew(point - placement.translation) @ jac[3:])
        phi = np.concatenate([pts[0] - pts[1], pts[0] - pts[2]])
        return pts[0], phi, np.vstack([jacs[0] - jacs[1], jacs[0] - jacs[2]])

    def assemble(self, qa: np.ndarray) -> np.ndarray:
        """Newton on the passive joints, continued from the symmetric 30 deg pose."""
        theta = math.radians(30.0)
        q = np.zeros(9)
        q[ACT] = theta
        q[[1, 4, 7]] = _symmetric_platform(theta, -1)[1]
        for s in np.linspace(0.0, 1.0, 6)[1:]:
            q[ACT] = theta + s * (qa - theta)
            for _ in range(30):
                _, phi, jac = self.constraints(q)
                if np.linalg.norm(phi) < 1e-14:
                    break
                q[PAS] -= np.linalg.solve(jac[:, PAS], phi)
        assert np.linalg.norm(self.constraints(q)[1]) < 1e-13
        return q

    def reduction(self, q: np.ndarray) -> np.ndarray:
        """W = [I; -phi_p^{-1} phi_a] in Pinocchio's coordinates (9 x 3)."""
        jac = self.constraints(q)[2]
        w = np.zeros((9, 3))
        w[ACT] = np.eye(3)
        w[PAS] = -np.linalg.solve(jac[:, PAS], jac[:, ACT])
        return w


@pytest.fixture(scope="module")
def pin_delta() -> PinDelta:
    return PinDelta()


def test_reduced_D_g_against_pinocchio(robot: ClosedChainRobot, pin_delta: PinDelta) -> None:
    model, data = pin_delta.model, pin_delta.data
    for qa in _workspace(robot, 6, seed=5):
        q = pin_delta.assemble(qa)
        point = pin_delta.constraints(q)[0]
        np.testing.assert_allclose(robot.end_effector(robot.sigma(qa).q_full), point,
                                   atol=1e-12)
        w = pin_delta.reduction(q)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        grav = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(robot.D(qa), w.T @ mass @ w, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(robot.g(qa), w.T @ grav, rtol=1e-12, atol=1e-12)


def test_forward_dynamics_against_pinocchio_constraint_dynamics(
        robot: ClosedChainRobot, pin_delta: PinDelta) -> None:
    model, data = pin_delta.model, pin_delta.data
    tip = pin_delta.TIP
    cmodels = pin.StdVec_RigidConstraintModel()
    for j in pin_delta.tips[1:]:
        cmodels.append(pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model,
                                                pin_delta.tips[0], tip, j, tip,
                                                pin.ReferenceFrame.LOCAL))
    cdatas = pin.StdVec_RigidConstraintData()
    for cm in cmodels:
        cdatas.append(cm.createData())
    pin.initConstraintDynamics(model, data, cmodels, cdatas)
    prox = pin.ProximalSettings(1e-14, 1e-12, 100)
    rng = np.random.default_rng(7)
    for qa in _workspace(robot, 6, seed=6):
        q = pin_delta.assemble(qa)
        dq, u = rng.uniform(-2.0, 2.0, 3), rng.uniform(-30.0, 30.0, 3)
        tau = np.zeros(9)
        tau[ACT] = u
        acc = pin.constraintDynamics(model, data, q, pin_delta.reduction(q) @ dq, tau,
                                     cmodels, cdatas, prox)
        np.testing.assert_allclose(robot.forward_dynamics(qa, dq, u), acc[ACT], atol=1e-8)


# ------------------------------------------------------ the DAE with multipliers
def test_reduced_forward_dynamics_against_idas(robot: ClosedChainRobot) -> None:
    """D' a + C' v + g' = [u; 0] + phi_q'^T lambda with phi_q' a + (d/dt phi_q') v = 0."""
    nf, nc = robot.n_full, robot.n_full - robot.n
    u = np.array([2.0, -1.0, 0.5])
    qf, v = ca.SX.sym("qf", nf), ca.SX.sym("v", nf)
    a, lam = ca.SX.sym("a", nf), ca.SX.sym("lam", nc)
    phi = robot.sym.phi(qf)
    phi_q = ca.jacobian(phi, qf)
    gamma = ca.jacobian(ca.jtimes(phi, qf, v), qf) @ v
    force = ca.vertcat(ca.DM(u), ca.DM.zeros(nc))
    alg = ca.vertcat(robot.sym.D_full(qf) @ a + robot.sym.C_full(qf, v) @ v
                     + robot.sym.g_full(qf) - force - phi_q.T @ lam, phi_q @ a + gamma)
    grid = np.linspace(0.02, 0.2, 10)
    integ = ca.integrator("delta_dae", "idas", {"x": ca.vertcat(qf, v), "z": ca.vertcat(a, lam),
                                                "ode": ca.vertcat(v, a), "alg": alg},
                          0.0, grid, {"abstol": 1e-12, "reltol": 1e-12,
                                      "max_num_steps": 100000})
    q0, dq0 = np.radians([20.0, 35.0, 45.0]), np.array([1.0, -0.5, 0.8])
    qf0 = robot.sigma(q0).q_full
    dae = np.asarray(integ(x0=np.concatenate([qf0, robot.rho(qf0) @ dq0]),
                           z0=np.zeros(nf + nc))["xf"]).T

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[3:], robot.forward_dynamics(x[:3], x[3:], u)])

    red = solve_ivp(rhs, (0.0, 0.2), np.concatenate([q0, dq0]), method="DOP853",
                    t_eval=grid, rtol=1e-12, atol=1e-12)
    assert red.success
    q_red = red.y[:3].T
    assert np.max(np.abs(q_red - q0)) > 0.2          # a substantial motion
    np.testing.assert_allclose(dae[:, :3], q_red, atol=1e-8)
    np.testing.assert_allclose(dae[:, nf:nf + 3], red.y[3:].T, atol=1e-8)
    for row, q in zip(dae, q_red, strict=True):
        np.testing.assert_allclose(row[3:nf], robot.sigma(q).q_full[3:], atol=1e-8)
        assert np.max(np.abs(robot.phi(row[:nf]))) < 1e-9


# ------------------------------------------------------- random Delta geometries
def delta_text(r_eff: float, l_up: float, l_fore: float, mode: str, theta: float) -> str:
    """A Delta file with effective base radius r_eff (R - r), arms l_up, l_fore and its
    reference at all shoulders = theta (rad), elbow angle from :func:`_symmetric_platform`."""
    elbow = math.degrees(_symmetric_platform(theta, -1 if mode == "below" else 1, r_eff,
                                             l_up, l_fore)[1])
    ref = [math.degrees(theta)] * 3 + [elbow, 0.0] * 3
    parts = [f'name = "random delta"\nkind = "closed_chain"\ngravity = [0.0, 0.0, -9.81]\n'
             f'actuated = ["c1.s", "c2.s", "c3.s"]\n[assembly]\nmode = "{mode}"\n'
             f'reference = {ref!r}\nanalytic = "delta"\n']
    link = ('[[chain.link]]\nname = "{name}"\njoint = "R"\nalpha = {alpha}\na = {a!r}\n'
            'd = 0.0\ntheta = 0.0\nmass = 0.5\ncom = [{c!r}, 0.0, 0.0]\n'
            'inertia = [0.0, 0.01, 0.01]\n')
    for i, gam in enumerate(AZIMUTH):
        parts.append(f'[[chain]]\nname = "c{i + 1}"\n[chain.base]\n'
                     f'position = [{r_eff * math.cos(gam)!r}, {r_eff * math.sin(gam)!r}, 0.0]\n'
                     f'rpy = [-90.0, 0.0, {math.degrees(gam)!r}]\n')
        parts.append(link.format(name="s", alpha=0.0, a=0.0, c=l_up / 2))
        parts.append(link.format(name="e", alpha=0.0, a=l_up, c=0.0))
        parts.append(link.format(name="f", alpha=90.0, a=0.0, c=l_fore / 2))
    for other in ("c2", "c3"):
        parts.append(f'[[closure]]\nchain_a = "c1"\npoint_a = [{l_fore!r}, 0.0, 0.0]\n'
                     f'chain_b = "{other}"\npoint_b = [{l_fore!r}, 0.0, 0.0]\n'
                     'type = "spatial"\n')
    return "".join(parts)


@settings(max_examples=15, deadline=None)
@given(base=st.floats(0.05, 0.5), platform=st.floats(0.0, 0.9), l_up=st.floats(0.1, 0.6),
       reach=st.floats(1.15, 2.5), theta=st.floats(-0.3, 1.2),
       mode=st.sampled_from(["below", "above"]), seed=st.integers(0, 2 ** 16))
def test_closed_form_against_newton_random_geometry(
        tmp_path_factory: pytest.TempPathFactory, base: float, platform: float, l_up: float,
        reach: float, theta: float, mode: str, seed: int) -> None:
    """Platform radius a fraction of the base radius; the forearm longer than the largest
    elbow radius, so every symmetric pose has an assembly (a non-empty workspace)."""
    r_eff = base * (1.0 - platform)
    l_fore = reach * (r_eff + l_up)
    path = tmp_path_factory.mktemp("delta") / "random.toml"
    path.write_text(delta_text(r_eff, l_up, l_fore, mode, theta))
    rd = load_robot(path, compiled=False)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        q = theta + rng.uniform(-0.3, 0.3, 3)
        exact = rd.sigma(q, method="analytic")
        assert exact.residual < 1e-12 * max(1.0, l_fore)
        newton = rd.sigma(q, method="newton")      # continued from the reference
        # the closed form returns angles in (-pi, pi]; Newton may end 2 pi away
        np.testing.assert_allclose(_wrap(newton.q_full - exact.q_full), 0.0, atol=1e-9)
        np.testing.assert_allclose(rd.sigma(q, newton.q_full, method="analytic").q_full,
                                   newton.q_full, atol=1e-9)
