"""Closed-chain (parallel) robots: a free system of serial chains plus loop closures.

The model follows section 4.1.1 of the Gunawardana thesis (seed 000). The
robot is cut open into serial chains, the *free system* (eq. 1.7) with
coordinates q' (n' of them), and the cuts are closed again by holonomic
constraints phi(q') = 0 (eq. 4.1). The actuated coordinates q = alpha(q')
(eq. 4.16) are the first n entries of q', so alpha = [I 0]. With
psi = [phi; alpha] (eq. 4.5) and its Jacobian psi_q' (eq. 4.6),

    rho    = psi_q'^{-1} [0; I]                    (eq. 4.9)
    rhodot = -psi_q'^{-1} psi_q'dot rho             (eq. 4.19)
    D = rho^T D' rho,  C = rho^T C' rho + rho^T D' rhodot,  g = rho^T g'   (eqs. 4.12-4.14)

and the reduced model D(q') qdd + C(q', qd') qd + g(q') = u (eq. 4.10/4.11)
holds along q' = sigma(q), qd' = rho(q') qd (eq. 1.9).

Ordering of q': the actuated joints first, in the order the file names them,
then the remaining (passive) joints chain by chain, each chain base to tip.

Because psi_q' = [[phi_a, phi_p], [I, 0]] (phi_a, phi_p the constraint
Jacobian columns of the actuated and passive coordinates), its inverse is
[[0, I], [phi_p^{-1}, -phi_p^{-1} phi_a]] and det psi_q' = +-det phi_p. The
symbolic rho and rhodot use that block form (same values as eqs. 4.9, 4.19,
smaller expressions): rho = [I; -phi_p^{-1} phi_a] and
rhodot = [0; -phi_p^{-1} phi_q'dot rho].

The robot file format (``kind = "closed_chain"``) and its validation are in
:mod:`robocert.dynamics.closed_description`; the solvers of q' = sigma(q) in
:mod:`robocert.dynamics.sigma`, the closed forms named by ``assembly.analytic``
in :mod:`robocert.dynamics.rpdr` (``"rpdr"``) and :mod:`robocert.dynamics.delta`
(``"delta"``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.backend import FastEvaluators
from robocert.dynamics.closed_description import (
    ClosedChainDescription,
    Closure,
    parse_closed_chain,
)
from robocert.dynamics.delta import DeltaSigma
from robocert.dynamics.model import FunctionNamespace
from robocert.dynamics.rpdr import RPDRSigma
from robocert.dynamics.serial import SerialRobot, chain_kinematics
from robocert.dynamics.sigma import fixed_matrix_iteration, newton, newton_continuation
from robocert.dynamics.sigma_result import SigmaResult
from robocert.errors import RobotFileError, SigmaError

__all__ = [
    "Closure",
    "ClosedChainDescription",
    "ClosedChainRobot",
    "SigmaResult",
    "parse_closed_chain",
]

#: The closed forms of sigma, by the value of ``assembly.analytic`` in the file.
_CLOSED_FORMS: dict[str, type[RPDRSigma] | type[DeltaSigma]] = {
    "rpdr": RPDRSigma,
    "delta": DeltaSigma,
}


# ------------------------------------------------------------------------------ model
class ClosedChainRobot(FastEvaluators):
    """A closed-chain robot: symbolic reduced dynamics and numeric evaluation.

    ``robot.sym`` holds named ``casadi.Function`` objects of the full
    coordinates q' (``qf``): ``phi(qf)``, ``psi(qf)``, ``psi_jac(qf)``,
    ``rho(qf)``, ``rhodot(qf, dqf)``, the free system ``D_full(qf)``,
    ``C_full(qf, dqf)``, ``g_full(qf)``, ``V(qf)``, ``kinetic_energy_full(qf,
    dqf)``, the reduced ``D(qf)``, ``C(qf, dqf)``, ``g(qf)``, ``dg(qf)`` (dg/dq
    of g(sigma(q)), the Hessian of the potential energy along the manifold),
    ``inverse_dynamics(qf, dqf, ddq)`` (tau = D ddq + C dq + g with dq =
    dqf[:n]), ``forward_dynamics(qf, dqf, u)``, ``det_psi_jac(qf)`` and
    ``end_effector(qf)`` (the point of the first closure, chain a side; in the
    plane coordinates for a planar closure).

    Numeric methods named like the reduced quantities take the actuated
    coordinates q, solve q' = sigma(q) in the file's assembly mode and set
    dq' = rho dq; the ``*_full`` methods and ``phi``/``psi_jac``/``rho`` take q'.

    Args:
        desc: validated description (:func:`parse_closed_chain`).
        compiled: compile numeric functions to C when a compiler exists.

    Raises:
        RobotFileError: the reference configuration cannot be brought onto the
            constraint manifold, or the closed form named does not fit the robot.
    """

    def __init__(self, desc: ClosedChainDescription, compiled: bool = True) -> None:
        self.desc = desc
        self.name = desc.name
        self.n = desc.n
        self.n_full = desc.n_full
        self.chains = [SerialRobot(c, compiled=compiled) for c in desc.chains]
        self.assembly_mode = desc.assembly_mode
        self.actuated_names = desc.full_names[:desc.n]
        self.full_names = desc.full_names
        self._compiled = compiled
        self._build()
        self._analytic: RPDRSigma | DeltaSigma | None = None
        self.reference = self._project_reference()
        if desc.analytic is not None:
            try:
                self._analytic = _CLOSED_FORMS[desc.analytic].from_robot(self, self.reference)
            except ValueError as exc:
                raise RobotFileError(desc.source, "assembly", "analytic", str(exc)) from None

    # --------------------------------------------------------------------- symbolic
    def _build(self) -> None:
        d = self.desc
        n, nf = self.n, self.n_full
        qf = ca.SX.sym("qf", nf)
        dqf = ca.SX.sym("dqf", nf)
        ddq = ca.SX.sym("ddq", n)
        u = ca.SX.sym("u", n)
        # positions of each chain's joints inside q'
        pos: list[list[int]] = [[0] * c.n for c in d.chains]
        for k, (c, j) in enumerate(d.full_index):
            pos[c][j] = k
        self.chain_slices = [tuple(p) for p in pos]
        dfull = ca.SX.zeros(nf, nf)
        cfull = ca.SX.zeros(nf, nf)
        gfull = ca.SX.zeros(nf, 1)
        pot = ca.SX(0)
        tips: list[tuple[ca.SX, ca.SX]] = []
        for c, chain in enumerate(self.chains):
            idx = list(pos[c])
            qc, dqc = qf[idx], dqf[idx]
            dfull[idx, idx] = chain.sym.D(qc)
            cfull[idx, idx] = chain.sym.C(qc, dqc)
            gfull[idx] = chain.sym.g(qc)
            pot += chain.sym.V(qc)
            rots, origins, _ = chain_kinematics(d.chains[c], qc)
            tips.append((rots[-1], origins[-1]))
        eqs = []
        for cl in d.closures:
            ra, oa = tips[cl.chain_a]
            rb, ob = tips[cl.chain_b]
            pa = oa + ra @ ca.SX(cl.point_a)
            pb = ob + rb @ ca.SX(cl.point_b)
            eqs.append(ca.SX(cl.basis) @ (pa - pb))  # eq. 4.15 for the RPDR
        first = d.closures[0]
        ra, oa = tips[first.chain_a]
        tip = ca.SX(first.basis) @ (oa + ra @ ca.SX(first.point_a))
        phi = ca.vertcat(*eqs)
        psi = ca.vertcat(phi, qf[:n])                                   # eq. 4.5
        psi_jac = ca.jacobian(psi, qf)                                  # eq. 4.6
        phi_q = ca.jacobian(phi, qf)
        phi_a, phi_p = phi_q[:, :n], phi_q[:, n:]
        y = -ca.solve(phi_p, phi_a)
        rho = ca.vertcat(ca.SX.eye(n), y)                               # eq. 4.9
        phi_q_dot = ca.jacobian(ca.jtimes(phi, qf, dqf), qf)
        rhodot = ca.vertcat(ca.SX.zeros(n, n), -ca.solve(phi_p, phi_q_dot @ rho))  # eq. 4.19
        dred = rho.T @ dfull @ rho                                      # eq. 4.12
        cred = rho.T @ cfull @ rho + rho.T @ dfull @ rhodot             # eq. 4.13
        gred = rho.T @ gfull                                            # eq. 4.14
        # dg/dq of g(sigma(q)): the chain rule with d sigma / dq = rho (eq. 1.9)
        dgred = ca.jacobian(gred, qf) @ rho
        dgred = 0.5 * (dgred + dgred.T)
        dq = dqf[:n]
        tau = dred @ ddq + cred @ dq + gred
        qdd = ca.solve(dred, u - cred @ dq - gred)
        kin = 0.5 * ca.dot(dqf, dfull @ dqf)
        self._expr = {"qf": qf, "dqf": dqf, "phi": phi, "phi_q": phi_q, "rho": rho,
                      "D_full": dfull, "g_full": gfull, "V": pot}
        opts = {"cse": True}
        F = ca.Function
        self.sym = FunctionNamespace(
            phi=F("phi", [qf], [phi], ["qf"], ["phi"], opts),
            psi=F("psi", [qf], [psi], ["qf"], ["psi"], opts),
            psi_jac=F("psi_jac", [qf], [psi_jac], ["qf"], ["psi_jac"], opts),
            det_psi_jac=F("det_psi_jac", [qf], [ca.det(psi_jac)], ["qf"], ["det"], opts),
            rho=F("rho", [qf], [rho], ["qf"], ["rho"], opts),
            rhodot=F("rhodot", [qf, dqf], [rhodot], ["qf", "dqf"], ["rhodot"], opts),
            D_full=F("D_full", [qf], [dfull], ["qf"], ["D"], opts),
            C_full=F("C_full", [qf, dqf], [cfull], ["qf", "dqf"], ["C"], opts),
            g_full=F("g_full", [qf], [gfull], ["qf"], ["g"], opts),
            V=F("V", [qf], [pot], ["qf"], ["V"], opts),
            kinetic_energy_full=F("kinetic_energy_full", [qf, dqf], [kin], ["qf", "dqf"],
                                  ["T"], opts),
            D=F("D", [qf], [dred], ["qf"], ["D"], opts),
            C=F("C", [qf, dqf], [cred], ["qf", "dqf"], ["C"], opts),
            g=F("g", [qf], [gred], ["qf"], ["g"], opts),
            dg=F("dg", [qf], [dgred], ["qf"], ["dg"], opts),
            inverse_dynamics=F("inverse_dynamics", [qf, dqf, ddq], [tau],
                               ["qf", "dqf", "ddq"], ["tau"], opts),
            forward_dynamics=F("forward_dynamics", [qf, dqf, u], [qdd], ["qf", "dqf", "u"],
                               ["ddq"], opts),
            end_effector=F("end_effector", [qf], [tip], ["qf"], ["p"], opts),
        )

    def _project_reference(self) -> np.ndarray:
        """The file's reference q' with its passive part corrected onto phi = 0."""
        ref = self.desc.reference
        try:
            res = newton(self, ref[:self.n], ref, tol=1e-14)
        except SigmaError as exc:
            raise RobotFileError(self.desc.source, "assembly", "reference",
                                 f"cannot be brought onto the constraints phi(q') = 0 with "
                                 f"the actuated joints held ({exc})") from None
        return res.q_full

    # ---------------------------------------------------------------------- numeric
    @property
    def has_analytic_sigma(self) -> bool:
        """True when a closed-form sigma is available (``analytic`` in the file)."""
        return self._analytic is not None

    def sigma(self, q: Any, q_start: Any = None, method: str | None = None, m: int = 8,
              tol: float = 1e-10) -> SigmaResult:
        """Solve psi(q') = [0; q] for q' (eq. 5.1) in the file's assembly mode.

        Args:
            q: actuated coordinates (n,), rad / m.
            q_start: previous solution q' (n',). ``"newton"`` starts there;
                ``"iteration"`` fixes the matrix psi_q'(q_start)^{-1} and runs m
                steps of eq. 5.3 (q_start must satisfy the constraints, as the
                seed's q'_*); ``"analytic"`` picks the branch and the 2 pi shift
                of the passive angles nearest to it. Without it, the reference
                configuration of the file is used: Newton continues along the
                segment from it to q, the iteration starts from it, the closed
                form uses the file's assembly mode.
            method: ``"newton"``, ``"iteration"`` or ``"analytic"``; default
                ``"analytic"`` when the file names a closed form, else ``"newton"``.
            m: number of iterations of eq. 5.3 for ``"iteration"``.
            tol: residual below which the result counts as converged.

        Raises:
            SigmaError: no solution found (no assembly at q, singular psi_q',
                Newton not converged, iteration diverged).
        """
        q = np.atleast_1d(np.asarray(q, dtype=float))
        if q.shape != (self.n,):
            raise SigmaError(f"q must have {self.n} entries, got shape {q.shape}", q=q)
        method = method or ("analytic" if self.has_analytic_sigma else "newton")
        start = None if q_start is None else np.asarray(q_start, dtype=float)
        if method == "analytic":
            if self._analytic is None:
                raise SigmaError(f"{self.name}: no closed-form sigma (set assembly.analytic "
                                 "in the robot file)", q=q)
            return self._analytic.solve(self, q, start, tol)
        if method == "newton":
            if start is None:
                return newton_continuation(self, q, self.reference, tol=tol)
            return newton(self, q, start, tol=tol)
        if method == "iteration":
            return fixed_matrix_iteration(self, q, self.reference if start is None else start,
                                          m, tol=tol)
        raise SigmaError(f"unknown sigma method {method!r} (newton, iteration, analytic)", q=q)

    def _state(self, q: Any, dq: Any | None = None,
               q_start: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
        qf = self.sigma(q, q_start).q_full
        if dq is None:
            return qf, None
        return qf, self.fast("rho")(qf) @ np.atleast_1d(np.asarray(dq, dtype=float))

    def D(self, q: Any, q_start: Any = None) -> np.ndarray:
        """Reduced inertia matrix D (eq. 4.12) at q' = sigma(q), n x n."""
        qf, _ = self._state(q, None, q_start)
        return np.atleast_2d(self.fast("D")(qf))

    def C(self, q: Any, dq: Any, q_start: Any = None) -> np.ndarray:
        """Reduced Coriolis matrix C (eq. 4.13) at q' = sigma(q), dq' = rho dq, n x n."""
        qf, dqf = self._state(q, dq, q_start)
        return np.atleast_2d(self.fast("C")(qf, dqf))

    def g(self, q: Any, q_start: Any = None) -> np.ndarray:
        """Reduced gravity vector g = rho^T g' (eq. 4.14) at q' = sigma(q), n."""
        qf, _ = self._state(q, None, q_start)
        return np.atleast_1d(self.fast("g")(qf))

    def dg(self, q: Any, q_start: Any = None) -> np.ndarray:
        """dg/dq of the reduced gravity vector g(sigma(q)) (eq. 4.14), n x n symmetric:
        the Hessian of the potential energy V(sigma(q)) (cf. eq. 3.9 for serial robots)."""
        qf, _ = self._state(q, None, q_start)
        return np.atleast_2d(self.fast("dg")(qf))

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any, q_start: Any = None) -> np.ndarray:
        """u = D ddq + C dq + g of the reduced model (eq. 4.10), no friction."""
        qf, dqf = self._state(q, dq, q_start)
        return np.atleast_1d(self.fast("inverse_dynamics")(qf, dqf, ddq))

    def forward_dynamics(self, q: Any, dq: Any, u: Any, q_start: Any = None) -> np.ndarray:
        """ddq = D^{-1} (u - C dq - g) of the reduced model (eq. 4.10), no friction."""
        qf, dqf = self._state(q, dq, q_start)
        return np.atleast_1d(self.fast("forward_dynamics")(qf, dqf, u))

    def D_full(self, qf: Any) -> np.ndarray:
        """Free-system inertia matrix D'(q') (eq. 1.7), n' x n'."""
        return np.atleast_2d(self.fast("D_full")(qf))

    def C_full(self, qf: Any, dqf: Any) -> np.ndarray:
        """Free-system Coriolis matrix C'(q', dq') (eq. 1.7), n' x n'."""
        return np.atleast_2d(self.fast("C_full")(qf, dqf))

    def g_full(self, qf: Any) -> np.ndarray:
        """Free-system gravity vector g'(q') (eq. 1.7), n'."""
        return np.atleast_1d(self.fast("g_full")(qf))

    def V(self, qf: Any) -> float:
        """Potential energy of the free system at q' (J)."""
        return float(np.asarray(self.fast("V")(qf)).item())

    def phi(self, qf: Any) -> np.ndarray:
        """Constraint residual phi(q') (eq. 4.1), n' - n (m)."""
        return np.atleast_1d(self.fast("phi")(qf))

    def psi_jac(self, qf: Any) -> np.ndarray:
        """psi_q'(q') (eq. 4.6), n' x n'."""
        return np.atleast_2d(self.fast("psi_jac")(qf))

    def det_psi_jac(self, qf: Any) -> float:
        """det psi_q'(q'); zero at singular configurations (section 4.3)."""
        return float(np.asarray(self.fast("det_psi_jac")(qf)).item())

    def rho(self, qf: Any) -> np.ndarray:
        """rho(q') = psi_q'^{-1} [0; I] (eq. 4.9), n' x n."""
        return np.atleast_2d(self.fast("rho")(qf)).reshape(self.n_full, self.n)

    def rhodot(self, qf: Any, dqf: Any) -> np.ndarray:
        """d rho / dt (eq. 4.19), n' x n."""
        return np.atleast_2d(self.fast("rhodot")(qf, dqf)).reshape(self.n_full, self.n)

    def end_effector(self, qf: Any) -> np.ndarray:
        """Point of the first closure at q' (plane coordinates for a planar closure, m)."""
        return np.atleast_1d(self.fast("end_effector")(qf))

    @property
    def lower_full(self) -> np.ndarray:
        """Lower limits of q' (-inf where none)."""
        return np.array([self._limit(c, j, 0, -np.inf) for c, j in self.desc.full_index])

    @property
    def upper_full(self) -> np.ndarray:
        """Upper limits of q' (+inf where none)."""
        return np.array([self._limit(c, j, 1, np.inf) for c, j in self.desc.full_index])

    def _limit(self, c: int, j: int, side: int, default: float) -> float:
        lim = self.desc.chains[c].links[j].limits
        return default if lim is None else lim[side]

    def __repr__(self) -> str:
        chains = ", ".join(f"{nm} ({c.joint_types})"
                           for nm, c in zip(self.desc.chain_names, self.desc.chains, strict=True))
        return (f"ClosedChainRobot({self.name!r}, n={self.n}, n'={self.n_full}, chains: "
                f"{chains}, q' = ({', '.join(self.full_names)}), mode "
                f"{self.assembly_mode!r}, source={self.desc.source!r})")
