"""sigma(q) solvers: the fixed-matrix iteration (5.3), Newton, batches and the
generated real-time C, all against the closed form (4.23)-(4.24)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robocert.dynamics import load_robot, realtime
from robocert.dynamics.backend import compiler_available
from robocert.dynamics.closed import ClosedChainRobot
from robocert.dynamics.model import ConstrainedSystem
from robocert.dynamics.rpdr import TABLE_4_1, rpdr_sigma_analytic
from robocert.dynamics.sigma import (
    SigmaResult,
    fixed_matrix_iteration,
    fixed_matrix_iteration_batch,
    newton,
    newton_batch,
    newton_continuation,
    psi_jac_inverse,
    psibar,
)
from robocert.errors import ModelError, SigmaError

RPDR = Path(__file__).resolve().parents[1] / "examples" / "robots" / "rpdr.toml"
MODE = -1   # the file's assembly mode


@pytest.fixture(scope="module")
def robot() -> ClosedChainRobot:
    return load_robot(RPDR, compiled=False)


def _path(n: int, step: float = 2e-3) -> np.ndarray:
    """q along a smooth curve in the region D, ``step`` rad apart (like 1 kHz sampling)."""
    s = np.arange(n) * step
    return np.radians([-120.0, -130.0]) + 0.4 * np.column_stack([np.sin(s), np.sin(1.3 * s)])


def test_block_inverse(robot: ClosedChainRobot) -> None:
    qf = robot.sigma(np.radians([-110.0, -140.0])).q_full
    np.testing.assert_allclose(psi_jac_inverse(robot, qf), np.linalg.inv(robot.psi_jac(qf)),
                               atol=1e-12)
    np.testing.assert_allclose(robot.rho(qf), np.linalg.inv(robot.psi_jac(qf))[:, 2:],
                               atol=1e-12)   # eq. 4.9


def test_iteration_tracks_closed_form(robot: ClosedChainRobot) -> None:
    """Warm-started from the previous solution, 8 steps of (5.3) reach the closed
    form to 1e-12 along a path sampled like a 1 kHz controller."""
    qs = _path(200)
    exact, ok = rpdr_sigma_analytic(qs, MODE, TABLE_4_1)
    assert ok.all()
    prev = exact[0]
    for q, ref in zip(qs[1:], exact[1:], strict=True):
        res = fixed_matrix_iteration(robot, q, prev, m=8)
        assert res.converged and res.residual < 1e-12 and res.iterations == 8
        np.testing.assert_allclose(res.q_full, ref, atol=1e-12)
        prev = res.q_full


def test_iteration_contracts_linearly(robot: ClosedChainRobot) -> None:
    """Error after m steps decreases geometrically (Lemma 5.1, eq. 5.4), while
    Newton converges quadratically in a handful of steps."""
    q0 = np.radians([-120.0, -130.0])
    start = robot.sigma(q0).q_full
    q = q0 + np.radians([4.0, -3.0])
    exact = robot.sigma(q).q_full
    inv = psi_jac_inverse(robot, start)
    errs = [np.linalg.norm(fixed_matrix_iteration(robot, q, start, m, J0inv=inv).q_full - exact)
            for m in range(1, 9)]
    ratios = np.array(errs[1:]) / np.array(errs[:-1])
    # zeta_1 of Lemma 5.1 (condition 5.2) over the segment start -> exact
    zeta = max(np.linalg.norm(inv @ (robot.psi_jac(start + t * (exact - start))
                                     - robot.psi_jac(start)), 2) for t in np.linspace(0, 1, 21))
    assert zeta < 0.5
    assert np.all(ratios <= 1.05 * zeta) and errs[-1] < 1e-9
    nw = newton(robot, q, start, tol=1e-14)
    assert nw.iterations <= 5
    np.testing.assert_allclose(nw.q_full, exact, atol=1e-13)


def test_batches_match_single_solves(robot: ClosedChainRobot) -> None:
    qs = _path(50, step=0.02)
    exact, _ = rpdr_sigma_analytic(qs, MODE, TABLE_4_1)
    starts = np.vstack([exact[:1], exact[:-1]])
    it = fixed_matrix_iteration_batch(robot, qs, starts, m=10)
    assert it.converged.all() and it.residual.max() < 1e-10
    np.testing.assert_allclose(it.q_full, exact, atol=1e-10)
    nb = newton_batch(robot, qs, starts + 0.05)
    assert nb.converged.all() and nb.iterations.max() <= 6
    np.testing.assert_allclose(nb.q_full, exact, atol=1e-12)
    single = fixed_matrix_iteration(robot, qs[7], starts[7], m=10)
    np.testing.assert_allclose(it.q_full[7], single.q_full, atol=1e-14)


def test_singular_start_and_divergence(robot: ClosedChainRobot) -> None:
    # elbows coincide (type-2 singularity): psi_q' is singular there
    q1 = np.arccos(TABLE_4_1.c / (2 * TABLE_4_1.a1))
    singular = np.array([q1, np.pi - q1, 0.3 - q1, 0.3 - np.pi + q1])
    with pytest.raises(SigmaError, match=r"psi_q' is singular at q'"):
        fixed_matrix_iteration(robot, singular[:2], singular, m=8)
    batch = fixed_matrix_iteration_batch(robot, singular[None, :2], singular[None], m=8)
    assert not batch.converged[0]
    with pytest.raises(SigmaError, match=r"did not converge at q = .* after 3 steps"):
        newton(robot, np.radians([-100.0, -150.0]), robot.reference, max_iter=3)
    start = robot.sigma(np.radians([-120.0, -130.0])).q_full
    with pytest.raises(SigmaError, match=r"fixed-matrix iteration \(eq. 5.3\) diverged"):
        fixed_matrix_iteration(robot, np.radians([-90.0, -170.0]), start, m=8)


class _Circle:
    """A ConstrainedSystem without CasADi: q' = (x, y) on the unit circle, x actuated.

    phi(q') = x^2 + y^2 - 1, so sigma(q) = (q, sqrt(1 - q^2)) on the upper branch.
    """

    n, n_full = 1, 2

    def phi(self, qf: np.ndarray) -> np.ndarray:
        return np.array([qf[0] ** 2 + qf[1] ** 2 - 1.0])

    def psi_jac(self, qf: np.ndarray) -> np.ndarray:
        return np.array([[2.0 * qf[0], 2.0 * qf[1]], [1.0, 0.0]])

    def fast(self, name: str) -> _CircleBatch:
        return _CircleBatch(self, name)


class _CircleBatch:
    def __init__(self, model: _Circle, name: str) -> None:
        self.f = getattr(model, name)

    def batch(self, qf: np.ndarray) -> np.ndarray:
        return np.stack([self.f(x) for x in qf])


def test_solvers_take_any_constrained_system() -> None:
    """The solvers need only the ConstrainedSystem protocol; a hand-written model with a
    known sigma checks every one of them."""
    model = _Circle()
    assert isinstance(model, ConstrainedSystem)
    q = np.array([0.6])
    exact = np.array([0.6, 0.8])
    assert psibar(model, exact, q) == pytest.approx([0.0, 0.0], abs=1e-15)
    np.testing.assert_allclose(psi_jac_inverse(model, exact),
                               np.linalg.inv(model.psi_jac(exact)), atol=1e-15)
    nw = newton(model, q, np.array([0.5, 0.9]))
    assert nw.converged and nw.iterations <= 6
    np.testing.assert_allclose(nw.q_full, exact, atol=1e-12)
    cont = newton_continuation(model, q, np.array([0.0, 1.0]))
    np.testing.assert_allclose(cont.q_full, exact, atol=1e-12)
    it = fixed_matrix_iteration(model, q, np.array([0.58, np.sqrt(1 - 0.58 ** 2)]), m=30)
    assert it.converged
    np.testing.assert_allclose(it.q_full, exact, atol=1e-10)
    qs = np.array([[0.6], [-0.28]])
    exacts = np.array([[0.6, 0.8], [-0.28, 0.96]])
    nb = newton_batch(model, qs, exacts + 0.05)
    assert nb.converged.all()
    np.testing.assert_allclose(nb.q_full, exacts, atol=1e-12)
    fb = fixed_matrix_iteration_batch(model, qs, exacts + [0.0, 0.01], m=30)
    assert fb.converged.all()
    np.testing.assert_allclose(fb.q_full, exacts, atol=1e-10)
    with pytest.raises(SigmaError, match=r"psi_q' is singular"):
        psi_jac_inverse(model, np.array([1.0, 0.0]))    # y = 0: the circle's turning point


def test_closed_chain_robot_is_a_constrained_system(robot: ClosedChainRobot) -> None:
    assert isinstance(robot, ConstrainedSystem)
    res = robot.sigma(np.radians([-120.0, -130.0]))
    assert isinstance(res, SigmaResult) and res.converged


# -------------------------------------------------------------------- generated C
@pytest.fixture(scope="module")
def compiled_robot() -> ClosedChainRobot:
    return load_robot(RPDR, compiled=True)


@pytest.mark.parametrize("compiled", [True, False])
def test_realtime_iteration_equals_numpy(compiled_robot: ClosedChainRobot,
                                         compiled: bool) -> None:
    solver = realtime.RealtimeSolver(realtime.sigma_iteration_function(compiled_robot, 8),
                                     compiled=compiled)
    assert solver.is_compiled == (compiled and compiler_available() is not None)
    qs = _path(300)
    exact, _ = rpdr_sigma_analytic(qs, MODE, TABLE_4_1)
    solver.reset(exact[0])
    prev = exact[0]
    for q, ref in zip(qs[1:], exact[1:], strict=True):
        qf = solver.step(q)
        np.testing.assert_allclose(qf, ref, atol=1e-12)
        assert solver.residual < 1e-12
        ref_np = fixed_matrix_iteration(compiled_robot, q, prev, m=8).q_full
        np.testing.assert_allclose(qf, ref_np, atol=1e-14)
        prev = qf.copy()


def test_realtime_newton_and_inverse_dynamics(compiled_robot: ClosedChainRobot) -> None:
    q = np.radians([-131.0, -118.0])
    start = compiled_robot.sigma(q + 0.05).q_full
    nw = realtime.RealtimeSolver(realtime.sigma_newton_function(compiled_robot, 6))
    qf, res = nw.solve(q, start)
    np.testing.assert_allclose(qf, compiled_robot.sigma(q).q_full, atol=1e-13)
    assert res[0] < 1e-13
    idyn = realtime.RealtimeSolver(realtime.inverse_dynamics_function(compiled_robot, 8))
    dq, ddq = np.array([0.4, -1.1]), np.array([2.0, 0.5])
    qf, res, tau = idyn.solve(q, compiled_robot.sigma(q + 0.01).q_full, dq, ddq)
    np.testing.assert_allclose(tau, compiled_robot.inverse_dynamics(q, dq, ddq), atol=1e-11)
    with pytest.raises(ModelError, match=r"m must be >= 1, got 0"):
        realtime.sigma_iteration_function(compiled_robot, 0)


def test_no_compiler_fallback(compiled_robot: ClosedChainRobot,
                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROBOCERT_NO_CC", "1")
    solver = realtime.RealtimeSolver(realtime.sigma_iteration_function(compiled_robot, 8))
    assert not solver.is_compiled
    q = np.radians([-120.0, -130.0])
    qf, _ = solver.solve(q, compiled_robot.sigma(q + 0.01).q_full)
    np.testing.assert_allclose(qf, compiled_robot.sigma(q).q_full, atol=1e-12)
    with pytest.raises(ModelError, match=r"no C compiler available"):
        realtime.c_loop_benchmark(realtime.sigma_iteration_function(compiled_robot, 8), q, qf,
                                  [1e-4, 1e-4], calls=10, repeats=1)


@pytest.mark.skipif(compiler_available() is None, reason="needs a C compiler")
def test_c_loop_harness_runs(compiled_robot: ClosedChainRobot) -> None:
    q = np.radians([-120.0, -130.0])
    start = compiled_robot.sigma(q + np.radians([-512, -512]) * 1e-4).q_full
    times = realtime.c_loop_benchmark(realtime.sigma_iteration_function(compiled_robot, 8),
                                      q, start, [1e-4, 1e-4], calls=5000, repeats=2)
    assert times.shape == (2,) and np.all(np.isfinite(times)) and np.all(times > 0)
