"""Inverse kinematics of closed-chain robots along end-effector paths.

For a closed-chain robot with n actuated joints whose end effector has n
coordinates in the plane (or space) of motion, the full coordinates q' of an
end-effector position p solve the square system

    F(q', p) = [phi(q'); e(q') - p] = 0,            (phi of eq. 4.1, e the end effector)

of n' equations. Along a path p(s) the derivatives follow from differentiating
F(q'(s), p(s)) = 0 once and twice (J = dF/dq'):

    J q'_s = [0; p_s],     J q'_ss = [0; p_ss] - (d/dq' (J q'_s)) q'_s,

and the actuated part q(s) = q'(s)[:n] is the joint path (q = alpha(q'),
eq. 4.16 of the Gunawardana thesis).

Branch continuity: the solution is continued from the robot's reference
configuration (its assembly mode) by predictor-corrector steps. The working
mode (branch of the inverse kinematics) is the sign of det J, the assembly
mode the sign of det psi_q' (eq. 4.6; zero at the singularities of section
4.3). Neither may change along the path: a path that would need a change is
refused with :class:`~robocert.errors.BranchSwitchError` at the place where
it happens, a point with no solution at all with
:class:`~robocert.errors.UnreachablePathError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robocert.dynamics.backend import FastFunction
from robocert.errors import BranchSwitchError, ModelError, UnreachablePathError
from robocert.planner.paths import CartesianPath, JointPath

__all__ = ["ClosedChainIK", "IKSamples"]

_NEWTON_TOL = 1e-12
_MAX_NEWTON = 25
_MAX_HALVINGS = 8
_DET_TOL = 1e-9
_N_RESTARTS = 24


@dataclass(frozen=True)
class IKSamples:
    """q' and its path derivatives at arc lengths s (from :meth:`ClosedChainIK.solve_path`).

    Attributes:
        s: arc lengths (m), shape (K,).
        q_full, q_full_s, q_full_ss: q' (rad / m) and its first two derivatives
            in s, shape (K, n').
        det_ik: det J at the samples (working mode = its sign).
        det_psi: det psi_q' at the samples (assembly mode = its sign).
        residual: ||F(q', p)|| at the samples.
    """

    s: np.ndarray
    q_full: np.ndarray
    q_full_s: np.ndarray
    q_full_ss: np.ndarray
    det_ik: np.ndarray
    det_psi: np.ndarray
    residual: np.ndarray


class ClosedChainIK:
    """Inverse kinematics F(q', p) = 0 of a closed-chain robot (built once per robot).

    Args:
        robot: a :class:`robocert.dynamics.closed.ClosedChainRobot` (``robot.sym.phi``,
            ``robot.sym.end_effector``, ``robot.reference``).

    Raises:
        ModelError: the end effector does not have n coordinates (the system is
            not square, so q' is not locally determined by p).
    """

    def __init__(self, robot: object) -> None:
        self.robot = robot
        n, nf = robot.n, robot.n_full  # type: ignore[attr-defined]
        sym = robot.sym  # type: ignore[attr-defined]
        qf = ca.SX.sym("qf", nf)
        v = ca.SX.sym("v", nf)
        ee = sym.end_effector(qf)
        if ee.numel() != n:
            raise ModelError(f"end-effector paths need an end effector with n = {n} coordinates "
                             f"(got {ee.numel()}): q' is not determined by the end effector")
        self.basis = robot.desc.closures[0].basis  # type: ignore[attr-defined]
        big_f = ca.vertcat(sym.phi(qf), ee)
        jac = ca.jacobian(big_f, qf)
        curv = ca.jtimes(ca.jtimes(big_f, qf, v), qf, v)
        opts = {"cse": True}
        self._fast_terms = FastFunction(ca.Function("ik_terms", [qf], [big_f, jac, ca.det(jac),
                                               sym.det_psi_jac(qf)], ["qf"],
                                               ["F", "J", "detJ", "det_psi"], opts))
        self._curv = FastFunction(ca.Function("ik_curv", [qf, v], [curv], ["qf", "v"], ["w"],
                                              opts))
        self.n, self.n_full = n, nf
        self._zeros = np.zeros(nf - n)
        ref = np.asarray(robot.reference, dtype=float)  # type: ignore[attr-defined]
        _, _, det_j, det_p = self._terms(ref)
        self.reference = ref
        self._ref_mode_ik = float(np.sign(det_j))
        self.mode_ik = self._ref_mode_ik
        self.mode_assembly = float(np.sign(det_p))

    # ------------------------------------------------------------------ pieces
    def _terms(self, qf: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        f, jac, det_j, det_p = self._fast_terms(qf)
        return f, jac, float(np.ravel(det_j)[0]), float(np.ravel(det_p)[0])

    def _newton(self, qf: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float, bool]:
        for _ in range(_MAX_NEWTON):
            f, jac, _, _ = self._terms(qf)
            res = f - target
            nrm = float(np.linalg.norm(res))
            if nrm <= _NEWTON_TOL:
                return qf, nrm, True
            try:
                qf = qf - np.linalg.solve(jac, res)
            except np.linalg.LinAlgError:
                return qf, nrm, False
            if not np.all(np.isfinite(qf)):
                return qf, np.inf, False
        f = self._terms(qf)[0]
        nrm = float(np.linalg.norm(f - target))
        return qf, nrm, nrm <= 1e3 * _NEWTON_TOL

    def _derivatives(self, qf: np.ndarray, ps: np.ndarray,
                     pss: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        jac = self._terms(qf)[1]
        qs = np.linalg.solve(jac, np.concatenate([self._zeros, ps]))
        w = self._curv(qf, qs)
        qss = np.linalg.solve(jac, np.concatenate([self._zeros, pss]) - w)
        return qs, qss

    def _reachable_elsewhere(self, target: np.ndarray, seed: int = 0) -> np.ndarray | None:
        """A solution of F = target in any branch from seeded random starts, or None."""
        rng = np.random.default_rng(seed)
        for _ in range(_N_RESTARTS):
            start = self.reference + rng.uniform(-np.pi, np.pi, self.n_full)
            qf, _, ok = self._newton(start, target)
            if ok:
                return qf
        return None

    def _refuse(self, s: float, point: np.ndarray, target: np.ndarray, why: str,
                residual: float) -> None:
        where = f"s = {s:.6g} m, p = {np.round(point, 6).tolist()} m"
        other = self._reachable_elsewhere(target)
        if other is None:
            raise UnreachablePathError(
                f"end-effector path point unreachable at {where}: {why} (no configuration "
                f"reaches it; residual {residual:.3g} m)", constraint="reachability",
                where=s, excess=residual)
        raise BranchSwitchError(
            f"path needs a change of working mode at {where}: {why}; it is reachable only in "
            f"another branch (det J sign {np.sign(self._terms(other)[2]):+.0f}, path branch "
            f"{self.mode_ik:+.0f})", constraint="branch", where=s, excess=residual)

    def _check_branch(self, s: float, point: np.ndarray, det_j: float, det_p: float) -> None:
        where = f"s = {s:.6g} m, p = {np.round(point, 6).tolist()} m"
        if np.sign(det_p) != self.mode_assembly or abs(det_p) < _DET_TOL:
            raise BranchSwitchError(
                f"path crosses a singularity of psi_q' (change of assembly mode) at {where}: "
                f"det psi_q' = {det_p:.3g}, assembly-mode sign {self.mode_assembly:+.0f}",
                constraint="assembly_mode", where=s, excess=abs(det_p))
        if np.sign(det_j) != self.mode_ik or abs(det_j) < _DET_TOL:
            raise BranchSwitchError(
                f"path needs a change of working mode at {where}: det J = {det_j:.3g} "
                f"(inverse-kinematics singularity), path branch {self.mode_ik:+.0f}",
                constraint="branch", where=s, excess=abs(det_j))

    def _approach(self, p0: np.ndarray, step: float = 5e-3) -> np.ndarray:
        """q' at p0, continued along the straight line from the reference's end effector."""
        start = self._terms(self.reference)[0][self.n_full - self.n:]
        dist = float(np.linalg.norm(p0 - start))
        k = max(1, int(np.ceil(dist / step)))
        qf = self.reference.copy()
        for lam in np.linspace(0.0, 1.0, k + 1)[1:]:
            target = np.concatenate([self._zeros, start + lam * (p0 - start)])
            qf, res, ok = self._newton(qf, target)
            if not ok:
                point = start + lam * (p0 - start)
                self._refuse(0.0, point, target, "cannot reach the path start from the "
                             "reference configuration in its branch", res)
            _, _, det_j, det_p = self._terms(qf)
            self._check_branch(0.0, start + lam * (p0 - start), float(det_j), float(det_p))
        return qf

    # -------------------------------------------------------------------- public
    def solve_path(self, path: CartesianPath, n_samples: int,
                   start: np.ndarray | None = None) -> IKSamples:
        """q' and derivatives at ``n_samples`` equally spaced arc lengths of ``path``.

        Args:
            path: the end-effector curve.
            n_samples: number of samples (>= 2).
            start: q' at the path start fixing the working mode (it must be in
                the robot's assembly mode); default: continue from the robot's
                reference configuration along a straight line to the start.

        Raises:
            UnreachablePathError: a path point has no configuration at all.
            BranchSwitchError: continuing the path would need a change of working
                or assembly mode (the message gives s and the point).
        """
        s_all = np.linspace(0.0, path.length, n_samples)
        p3, ps3, pss3 = path.evaluate(s_all)
        p, ps, pss = p3 @ self.basis.T, ps3 @ self.basis.T, pss3 @ self.basis.T
        nf = self.n_full
        out = {k: np.zeros((n_samples, nf)) for k in ("q", "qs", "qss")}
        det_ik, det_psi, resid = (np.zeros(n_samples) for _ in range(3))
        if start is None:
            self.mode_ik = self._ref_mode_ik
            qf = self._approach(p[0])
        else:
            qf, res, ok = self._newton(np.asarray(start, dtype=float),
                                       np.concatenate([self._zeros, p[0]]))
            if not ok:
                self._refuse(0.0, p3[0], np.concatenate([self._zeros, p[0]]),
                             "the given start configuration is not at the path start", res)
            self.mode_ik = float(np.sign(self._terms(qf)[2]))
            self._check_branch(0.0, p[0], self._terms(qf)[2], self._terms(qf)[3])
        qs, qss = self._derivatives(qf, ps[0], pss[0])
        s_prev = 0.0
        for k in range(n_samples):
            s_k = s_all[k]
            if k > 0:
                qf, qs, qss = self._continue(path, s_prev, s_k, qf, qs, qss)
            f, _, det_j, det_p = self._terms(qf)
            out["q"][k], out["qs"][k], out["qss"][k] = qf, qs, qss
            det_ik[k], det_psi[k] = det_j, det_p
            resid[k] = np.linalg.norm(f - np.concatenate([self._zeros, p[k]]))
            s_prev = s_k
        return IKSamples(s_all, out["q"], out["qs"], out["qss"], det_ik, det_psi, resid)

    def _continue(self, path: CartesianPath, s0: float, s1: float, qf: np.ndarray,
                  qs: np.ndarray, qss: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predictor-corrector from s0 to s1, halving the step where Newton fails."""
        s_cur, h = s0, s1 - s0
        halvings = 0
        while s_cur < s1:
            h = min(h, s1 - s_cur)
            s_new = s_cur + h
            p3, ps3, pss3 = path.evaluate(s_new)
            pt, pst, psst = (a[0] @ self.basis.T for a in (p3, ps3, pss3))
            target = np.concatenate([self._zeros, pt])
            guess = qf + qs * h + 0.5 * qss * h * h
            cand, res, ok = self._newton(guess, target)
            step_ok = ok and np.linalg.norm(cand - guess) <= 0.5 * np.linalg.norm(qs * h) + 1e-9
            if not step_ok:
                if halvings >= _MAX_HALVINGS:
                    self._refuse(s_new, pt, target, "the continuation does not converge in "
                                 "the path's branch", res)
                h *= 0.5
                halvings += 1
                continue
            _, _, det_j, det_p = self._terms(cand)
            self._check_branch(s_new, pt, float(det_j), float(det_p))
            qf = cand
            qs, qss = self._derivatives(qf, pst, psst)
            s_cur = s_new
        return qf, qs, qss

    def joint_path(self, path: CartesianPath, n_samples: int = 0,
                   start: np.ndarray | None = None) -> tuple[JointPath, IKSamples]:
        """The actuated joint path of an end-effector path (cubic splines through IK samples).

        Args:
            path: the end-effector curve.
            n_samples: IK samples; 0 picks one per 2 mm of arc, at least 64.
            start: q' at the path start (see :meth:`solve_path`).

        Returns:
            (JointPath in s = arc length (m), with the q' spline attached; the samples).
        """
        if n_samples <= 0:
            n_samples = max(64, int(np.ceil(path.length / 2e-3)) + 1)
        smp = self.solve_path(path, n_samples, start)
        n = self.n
        from scipy.interpolate import CubicSpline

        full = CubicSpline(smp.s, smp.q_full, axis=0,
                           bc_type=((1, smp.q_full_s[0]), (1, smp.q_full_s[-1])))
        jp = JointPath(smp.s, smp.q_full[:, :n],
                       bc_type=((1, smp.q_full_s[0, :n]), (1, smp.q_full_s[-1, :n])),
                       full=full, label=f"{path.kind} of length {path.length:.4g} m")
        return jp, smp


def attach_full(robot: object, path: JointPath, n_samples: int = 201) -> JointPath:
    """A joint path of a closed chain with its q' spline: q' = sigma(q(s)) (eq. 1.9) in the
    robot's assembly mode at ``n_samples`` points, q'_s = rho(q') q_s at the ends.

    Raises:
        BranchSwitchError: sigma jumps (a branch change) or psi_q' turns singular.
    """
    from scipy.interpolate import CubicSpline

    s = np.linspace(*path.path_interval, n_samples)
    q = path(s)
    qf = np.array([robot.sigma(x).q_full for x in q])  # type: ignore[attr-defined]
    det = np.array([robot.det_psi_jac(x) for x in qf])  # type: ignore[attr-defined]
    step = np.linalg.norm(np.diff(qf, axis=0), axis=1)
    dq = np.linalg.norm(np.diff(q, axis=0), axis=1)
    bad = (step > 5.0 * dq + 1e-9) | (np.sign(det[1:]) != np.sign(det[0]))
    if bad.any():
        k = int(np.argmax(bad)) + 1
        raise BranchSwitchError(
            f"q' = sigma(q) changes branch on the joint path at s = {s[k]:.6g} (q = "
            f"{np.degrees(q[k]).round(4).tolist()} deg, det psi_q' = {det[k]:.3g})",
            constraint="assembly_mode", where=float(s[k]), excess=float(step[k - 1]))
    rho0 = robot.rho(qf[0]) @ path(s[0], 1)  # type: ignore[attr-defined]
    rho1 = robot.rho(qf[-1]) @ path(s[-1], 1)  # type: ignore[attr-defined]
    full = CubicSpline(s, qf, axis=0, bc_type=((1, rho0), (1, rho1)))
    return JointPath(path.knots, path(path.knots), path.spline_bc, full=full, label=path.label)
