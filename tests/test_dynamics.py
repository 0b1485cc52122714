"""The serial model against closed forms, finite differences, AD and Pinocchio."""

from __future__ import annotations

import ast
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robocert.dynamics import load_robot
from robocert.dynamics.description import Link, SerialDescription
from robocert.dynamics.model import FunctionNamespace, Robot
from robocert.dynamics.serial import SerialRobot
from tests.pinocchio_ref import pinocchio_model

RNG = np.random.default_rng(20261213)
DYNAMICS = Path(__file__).resolve().parents[1] / "dynamics"


def random_description(data: st.DataObject, n: int) -> SerialDescription:
    """A random serial robot: joint types, twists, offsets, masses and inertias."""
    links = []
    for i in range(n):
        joint = data.draw(st.sampled_from("RP"), label=f"joint{i}")
        alpha = data.draw(st.sampled_from([0.0, np.pi / 2, -np.pi / 2, 0.37, -1.1]))
        floats = st.floats(-0.8, 0.8, allow_nan=False)
        a, d, theta = data.draw(floats), data.draw(floats), data.draw(floats)
        mass = data.draw(st.floats(0.05, 5.0))
        com = np.array([data.draw(floats) for _ in range(3)])
        root = np.array([[data.draw(floats) for _ in range(3)] for _ in range(3)])
        inertia = root @ root.T * 0.1 + 1e-3 * np.eye(3)
        rotor = data.draw(st.floats(0.0, 0.5))
        links.append(Link(f"l{i}", joint, alpha, a, d, theta, mass, com, inertia,
                          rotor_inertia=rotor))
    grav = np.array([data.draw(st.floats(-10, 10)) for _ in range(3)])
    return SerialDescription("random", tuple(links), grav)


def pin_reference(model: pin.Model, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray):
    data = model.createData()
    dmat = pin.crba(model, data, q)
    dmat = np.triu(dmat) + np.triu(dmat, 1).T
    grav = pin.computeGeneralizedGravity(model, data, q)
    cdq = pin.rnea(model, data, q, dq, np.zeros_like(q)) - grav
    tau = pin.rnea(model, data, q, dq, ddq)
    return dmat, cdq, grav, tau


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.fixture(scope="module")
def puma() -> SerialRobot:
    return load_robot("examples/robots/puma560.toml")


@pytest.fixture(scope="module")
def rr() -> SerialRobot:
    return load_robot("examples/robots/rr.toml")


def test_puma_against_pinocchio(puma: SerialRobot) -> None:
    model = pinocchio_model(puma.desc)
    for _ in range(200):
        q, dq, ddq = (RNG.uniform(-np.pi, np.pi, 6) for _ in range(3))
        dmat, cdq, grav, tau = pin_reference(model, q, dq, ddq)
        assert rel_err(puma.D(q), dmat) < 1e-9
        assert rel_err(puma.C(q, dq) @ dq, cdq) < 1e-9
        assert rel_err(puma.g(q), grav) < 1e-9
        assert rel_err(puma.inverse_dynamics(q, dq, ddq), tau) < 1e-9


def test_path_dynamics_terms_against_pinocchio(puma: SerialRobot) -> None:
    """tau = a u + b x + c along a path equals RNEA at qdot = q_s sdot, qddot = q_s u + q_ss x."""
    from robocert.dynamics.path import path_dynamics

    model = pinocchio_model(puma.desc)
    q, qs, qss = (RNG.uniform(-np.pi, np.pi, (50, 6)) for _ in range(3))
    x, u = RNG.uniform(0.0, 4.0, 50), RNG.uniform(-5.0, 5.0, 50)
    a, b, c = path_dynamics(puma, q, qs, qs, qss)
    for k in range(50):
        *_, tau = pin_reference(model, q[k], qs[k] * np.sqrt(x[k]), qs[k] * u[k] + qss[k] * x[k])
        assert rel_err(a[k] * u[k] + b[k] * x[k] + c[k], tau) < 1e-9


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), n=st.integers(1, 4))
def test_random_robots_against_pinocchio(data: st.DataObject, n: int) -> None:
    desc = random_description(data, n)
    robot = SerialRobot(desc, compiled=False)
    model = pinocchio_model(desc)
    for _ in range(5):
        q, dq, ddq = (RNG.uniform(-2, 2, n) for _ in range(3))
        dmat, cdq, grav, tau = pin_reference(model, q, dq, ddq)
        assert rel_err(robot.D(q), dmat) < 1e-9
        assert rel_err(robot.C(q, dq) @ dq, cdq) < 1e-9
        assert rel_err(robot.g(q), grav) < 1e-9
        assert rel_err(robot.inverse_dynamics(q, dq, ddq), tau) < 1e-9


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), n=st.integers(1, 4))
def test_structural_properties(data: st.DataObject, n: int) -> None:
    """D = D^T > 0 (1.3), Ddot - 2C skew (1.2), dg = FD of g, dg = dg^T, FD of the energies."""
    robot = SerialRobot(random_description(data, n), compiled=False)
    h = 1e-6
    for _ in range(4):
        q, dq = RNG.uniform(-2, 2, n), RNG.uniform(-2, 2, n)
        dmat = robot.D(q)
        assert np.allclose(dmat, dmat.T, atol=1e-12)
        assert np.linalg.eigvalsh(dmat).min() > 0
        ddot = (robot.D(q + h * dq) - robot.D(q - h * dq)) / (2 * h)
        skew = ddot - 2 * robot.C(q, dq)
        assert np.max(np.abs(skew + skew.T)) < 1e-6 * max(1.0, np.abs(ddot).max())
        fd = np.column_stack([(robot.g(q + h * e) - robot.g(q - h * e)) / (2 * h)
                              for e in np.eye(n)])
        assert np.allclose(robot.dg(q), fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
        grad_v = np.array([(robot.V(q + h * e) - robot.V(q - h * e)) / (2 * h) for e in np.eye(n)])
        assert np.allclose(robot.g(q), grad_v, atol=1e-6 * max(1.0, np.abs(grad_v).max()))


def test_christoffel_form_equals_lagrangian_ad(puma: SerialRobot) -> None:
    """tau from the Christoffel symbols (2.2) equals Lagrange's equations by AD."""
    s = puma.symbols
    kin = puma.sym.kinetic_energy(s.q, s.dq)
    pot = puma.sym.V(s.q)
    p = ca.gradient(kin, s.dq)
    tau_l = (ca.jacobian(p, s.q) @ s.dq + ca.jacobian(p, s.dq) @ s.ddq
             - ca.gradient(kin, s.q) + ca.gradient(pot, s.q))
    f_l = ca.Function("tau_l", [s.q, s.dq, s.ddq], [tau_l])
    for _ in range(50):
        q, dq, ddq = (RNG.uniform(-np.pi, np.pi, 6) for _ in range(3))
        ref = np.asarray(f_l(q, dq, ddq)).ravel()
        christoffel_form = puma.D(q) @ ddq + puma.C(q, dq) @ dq + puma.g(q)
        assert rel_err(christoffel_form, ref) < 1e-10
        # inverse_dynamics uses Newton-Euler, a third independent route.
        assert rel_err(puma.inverse_dynamics(q, dq, ddq), ref) < 1e-10
        # The matrix C itself from the Christoffel array, eq. 2.2: C[k, j] = sum_i c_ijk dq_i.
        chris = puma.christoffel(q)
        assert np.allclose(np.einsum("ijk,i->kj", chris, dq), puma.C(q, dq), atol=1e-12)


def test_rr_closed_forms(rr: SerialRobot) -> None:
    """The RR arm of Fig. 2.3: D, C (section 2.4), g and the Christoffel symbols in closed form."""
    m1, lc1, i1 = 1.0, 0.35, 0.04
    m2, a1, lc2, i2 = 0.25, 0.7, 3.0, 0.75
    grav = 9.81
    for _ in range(50):
        q, dq = RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-3, 3, 2)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        d11 = m1 * lc1**2 + m2 * (a1**2 + lc2**2 + 2 * a1 * lc2 * c2) + i1 + i2
        d12 = m2 * (lc2**2 + a1 * lc2 * c2) + i2
        d22 = m2 * lc2**2 + i2
        h = -m2 * a1 * lc2 * s2
        cmat = np.array([[h * dq[1], h * (dq[0] + dq[1])], [-h * dq[0], 0.0]])
        gvec = np.array([(m1 * lc1 + m2 * a1) * grav * np.cos(q[0])
                         + m2 * lc2 * grav * np.cos(q[0] + q[1]),
                         m2 * lc2 * grav * np.cos(q[0] + q[1])])
        assert np.allclose(rr.D(q), [[d11, d12], [d12, d22]], atol=1e-12)
        assert np.allclose(rr.C(q, dq), cmat, atol=1e-12)
        assert np.allclose(rr.g(q), gvec, atol=1e-12)
        chris = rr.christoffel(q)
        k = m2 * a1 * lc2 * s2
        # Section 2.4 (1-based): c112 = k, c121 = c211 = c221 = -k, all others zero.
        expected = np.zeros((2, 2, 2))
        expected[0, 0, 1] = k
        expected[0, 1, 0] = expected[1, 0, 0] = expected[1, 1, 0] = -k
        assert np.allclose(chris, expected, atol=1e-12)


def test_pendulum_closed_form() -> None:
    """Eq. 4.4 of the Rueda Meza thesis: m l^2 qdd + m g l sin q = tau with m = l = 1, g = 10."""
    pend = load_robot("examples/robots/pendulum.toml")
    for q in RNG.uniform(-np.pi, np.pi, 20):
        assert np.allclose(pend.D([q]), [[1.0]], atol=1e-12)
        assert np.allclose(pend.g([q]), [10.0 * np.sin(q)], atol=1e-12)
        assert np.allclose(pend.forward_dynamics([q], [0.3], [1.0]), [1.0 - 10.0 * np.sin(q)])


def test_regressor_is_linear_in_parameters(puma: SerialRobot) -> None:
    """Property 1.4: Y does not depend on the parameters, so Y theta_B = tau_B for another robot."""
    links = tuple(
        Link(l.name, l.joint, l.alpha, l.a, l.d, l.theta, l.mass * f, l.com * (2 - f),
             l.inertia * f + 0.01 * np.eye(3), rotor_inertia=l.rotor_inertia * f)
        for l, f in zip(puma.desc.links, [1.3, 0.7, 1.1, 0.5, 1.9, 1.2], strict=True)
    )
    other = SerialRobot(SerialDescription("B", links, puma.desc.gravity), compiled=False)
    for _ in range(10):
        q, dq, ddq = (RNG.uniform(-np.pi, np.pi, 6) for _ in range(3))
        y = puma.regressor(q, dq, ddq)
        assert y.shape == (6, puma.parameters.size)
        assert rel_err(y @ puma.parameters, puma.inverse_dynamics(q, dq, ddq)) < 1e-10
        assert rel_err(y @ other.parameters, other.inverse_dynamics(q, dq, ddq)) < 1e-10


def test_forward_inverse_roundtrip_and_batch(puma: SerialRobot) -> None:
    q, dq, u = (RNG.uniform(-1, 1, 6) for _ in range(3))
    ddq = puma.forward_dynamics(q, dq, u)
    assert np.allclose(puma.inverse_dynamics(q, dq, ddq), u, atol=1e-10)
    qs = RNG.uniform(-np.pi, np.pi, (64, 6))
    batch = puma.fast("D").batch(qs)
    assert batch.shape == (64, 6, 6)
    assert np.allclose(batch, np.stack([puma.D(x) for x in qs]), atol=1e-13)
    gb = puma.fast("g").batch(qs)
    assert np.allclose(gb, np.stack([puma.g(x) for x in qs]), atol=1e-13)


def test_compiled_and_virtual_machine_agree(puma: SerialRobot) -> None:
    vm = SerialRobot(puma.desc, compiled=False)
    assert puma.fast("inverse_dynamics").is_compiled
    assert not vm.fast("inverse_dynamics").is_compiled
    q, dq, ddq = (RNG.uniform(-1, 1, 6) for _ in range(3))
    assert np.allclose(vm.inverse_dynamics(q, dq, ddq), puma.inverse_dynamics(q, dq, ddq),
                       rtol=1e-13, atol=1e-12)


def test_frames_and_com_match_pinocchio(puma: SerialRobot) -> None:
    model = pinocchio_model(puma.desc)
    data = model.createData()
    q = RNG.uniform(-np.pi, np.pi, 6)
    pin.forwardKinematics(model, data, q)
    frames = puma.frames(q)
    for i in range(6):
        assert np.allclose(frames[i, :3, :3], data.oMi[i + 1].rotation, atol=1e-12)
        assert np.allclose(frames[i, :3, 3], data.oMi[i + 1].translation, atol=1e-12)
    com = puma.com(q)
    for i in range(6):
        ref = data.oMi[i + 1].act(model.inertias[i + 1].lever)
        assert np.allclose(com[i], ref, atol=1e-12)


def _dynamics_imports() -> dict[str, set[str]]:
    """Module -> the robocert.dynamics modules it imports anywhere in its body (also inside
    functions and ``if TYPE_CHECKING``); the package itself is ``robocert.dynamics``."""
    names = {f.stem: "robocert.dynamics" + ("" if f.stem == "__init__" else f".{f.stem}")
             for f in DYNAMICS.glob("*.py")}
    known = set(names.values())
    graph: dict[str, set[str]] = {}
    for stem, mod in names.items():
        edges: set[str] = set()
        for node in ast.walk(ast.parse((DYNAMICS / f"{stem}.py").read_text())):
            if isinstance(node, ast.Import):
                edges |= {a.name for a in node.names if a.name in known}
            elif isinstance(node, ast.ImportFrom) and node.module:
                if node.module in known:
                    edges.add(node.module)
                edges |= {f"{node.module}.{a.name}" for a in node.names} & known
        graph[mod] = edges - {mod}
    return graph


def test_no_import_cycle_in_the_dynamics_package() -> None:
    graph = _dynamics_imports()
    assert "robocert.dynamics.closed" in graph and "robocert.dynamics.sigma" in graph
    done: set[str] = set()

    def visit(mod: str, path: tuple[str, ...]) -> None:
        assert mod not in path, "import cycle: " + " -> ".join(path + (mod,))
        if mod in done:
            return
        for dep in sorted(graph[mod]):
            visit(dep, path + (mod,))
        done.add(mod)

    for mod in sorted(graph):
        visit(mod, ())
    # the solvers and the closed forms sit below the closed-chain model
    for low in ("sigma", "rpdr", "sigma_result", "model", "closed_description"):
        assert "robocert.dynamics.closed" not in graph[f"robocert.dynamics.{low}"]


def test_dynamics_draws_no_figures() -> None:
    for f in DYNAMICS.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                    [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for mod in mods:
                assert not mod.startswith(("matplotlib", "robocert.report")), (f.name, mod)


def test_serial_robot_satisfies_robot_protocol(puma: SerialRobot) -> None:
    assert isinstance(puma, Robot)
    assert isinstance(puma.sym, FunctionNamespace)
    assert dict(puma.sym)["D"] is puma.sym.D
    with pytest.raises(AttributeError, match=r"no Function named 'E' \(available: D, V, g, dg"):
        _ = puma.sym.E
