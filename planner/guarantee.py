"""Continuous-time checks of a timed path, and planning with automatic re-planning.

toppra imposes its constraints at grid points only. :func:`verify` checks the
trajectory the controller will follow, s(t) with x = sdot^2 linear and
u = sddot constant on every toppra interval, on a dense grid (every interval
cut into ``subdivisions`` pieces, spline knots included) and bounds what
happens between the dense samples:

* ||qdot||^2 = ||q_s||^2 x (eq. 5.23 of the Gunawardana thesis asks
  ||qdot|| <= r / T_i): on a piece [a, b] of width h its derivative in s is
  2 (q_s . q_ss) x + 2 ||q_s||^2 u, bounded by L = 2 Q M X + 2 Q^2 |u| with
  M >= ||q_ss|| (linear on a spline piece, so its larger end value),
  Q = (||q_s(a)|| + ||q_s(b)|| + h M) / 2 >= ||q_s|| and X = max(x_a, x_b);
  an L-Lipschitz function is at most (f_a + f_b + L h) / 2 on [a, b]. The
  result, :attr:`Verification.qdot_norm_upper`, is an upper bound of
  ||qdot(t)|| for every t (s(t) is monotone), not a sampled value. The same
  bound is used per joint.
* qddot_j = q_s,j u + q_ss,j x has d/ds = 3 q_ss,j u + q_sss,j x (q_sss
  constant on a spline piece): same Lipschitz bound.
* q'(t) in D' (eq. 5.14's interval D'): q' = sigma(q) is solved at every
  dense sample (Newton from the q' spline, same branch), and each coordinate
  is bounded between samples by the smaller of the Lipschitz bound with
  |q'_s,j| <= (|q'_s,j(a)| + |q'_s,j(b)| + h M')/2 and the chord bound
  max(q'_a, q'_b) + M' h^2 / 8, M' the larger end value of |q'_ss,j|. For
  serial robots q' = q is the cubic spline, q_ss is linear on a piece and the
  margin is a proven bound. For closed chains q'_s = rho q_s (eq. 1.9) and
  q'_ss = rho q_ss + rhodot(q', q'_s) q_s (eq. 4.19 with s for t) are exact at
  the samples, but sigma(q(s)) has no linear q'_ss, so its end values only
  estimate M' on the piece: without more, that margin is approximate
  (:attr:`Verification.domain_margin_proven` is False), accurate to O(h^3)
  q'_sss (pieces are short: ``subdivisions`` per toppra interval). With
  ``manifold`` (:class:`ManifoldBounds`: c1 >= ||psi_q'^{-1}|| on the manifold in
  D', Definition 5.1, and r' and zeta1 of Lemma 5.2, all from a proven domain
  certificate) the passive joints get a proven bound instead. While q' is in D',
  q'_s = rho q_s with rho = psi_q'^{-1} [0; I], so ||q'_s|| <= c1 ||q_s|| <= c1 Q
  =: L. Piece by piece from the start: if the continuation of q'_a has its
  smallest distance m_a to a passive face of D' above L h, it cannot reach a
  face within the piece (it would need a time m_a / L > h), so it stays in D'
  and ends within L h of q'_a. With L h <= r' and ||q'_b - q'_a|| + 2 pad <= r'
  (checked; pad = c1 res / (1 - zeta1), res the samples' residual, the
  first-order distance of a sample to its exact root, not separately proven),
  the continuation and the root near q'_b both solve psi(q') = [0; q(b)] in the
  ball B_r' around the exact point at a (on the manifold), where the chord map
  of eq. 5.3 contracts (Lemma 5.2): they are the same point, and the induction
  goes on from q'_b. On a piece proven in D', q'_j lies within
  (q'_a,j + q'_b,j)/2 +- L h / 2 (Lipschitz from both ends), which gives the
  margin. The margin loses about L h / 2 against the estimate (first order
  instead of third); where a piece cannot be proven this way, the estimate is
  kept and the margin is reported as not proven. sigma, its derivatives,
  det psi_q' and the torque terms come from one compiled call per dense grid
  (two Newton steps from the spline; stragglers are re-solved).
* no singularity: det psi_q' keeps the sign of the robot's assembly mode at
  the samples; with ``manifold``, psi_q' is invertible everywhere on the
  manifold in D' (c1 is finite), so a trajectory proven to stay in D' meets
  no singularity.
* torques tau = D qddot + C qdot + g (eq. 4.10), written as a u + b x + c
  (:mod:`dynamics.path`), are evaluated at both ends of every piece with the
  piece's own u (u jumps between toppra intervals). Between the ends, when
  the box of states of the piece is proven (serial robots; closed chains with
  ``manifold`` and every piece proven in D') and a torque limit is finite,
  |tau| <= max(|tau_a|, |tau_b|) + M h^2 / 8 with M an interval bound of
  d^2 tau / ds^2 over that box (:func:`_torque_upper_proven`): a proven bound
  (up to the samples' residual, about 1e-16 here, and floating-point
  evaluation of the end torques, padded by 1e-12 relative). Otherwise an allowance of
  |second difference| / 8 is added (exact for quadratics, an estimate), and
  :attr:`Verification.torque_proven` is False.

:func:`plan_path` times a path with toppra, verifies it, and when a limit
fails between grid points tightens that limit by the ratio found and times it
again, at most ``max_replans`` times, before raising a
:class:`~robocert.errors.PlanningError` subclass.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dynamics.path import PathState, path_dynamics, path_state
from planner.paths import JointPath
from planner.timing import (
    Limits,
    Timing,
    check_duration,
    parameterize,
    path_data,
    path_grid,
    uniform_timing,
)
from robocert.errors import BranchSwitchError, DomainExitError, LimitViolationError, PlanningError

__all__ = ["Dense", "ManifoldBounds", "Verification", "Failure", "Plan", "sigma_along",
           "closed_chain_state", "dense_samples", "verify", "plan_path"]

_TIGHTEN = 1e-3
#: Relative reduction of the acceleration and torque limits handed to toppra on the
#: first pass: its LP solutions and its small reductions of x leave violations of
#: order 1e-6 relative at the grid points, which would otherwise cost a re-plan.
_SOLVER_MARGIN = 1e-4


@dataclass(frozen=True)
class Failure:
    """One failed check: constraint name, time (s), path parameter, bound found, limit."""

    constraint: str
    t: float
    s: float
    value: float
    limit: float

    @property
    def excess(self) -> float:
        return self.value - self.limit


@dataclass(frozen=True)
class ManifoldBounds:
    """Proven constants of the manifold phi(q') = 0 in D' (from a domain certificate).

    Attributes:
        c1: upper bound of ||psi_q'^{-1}||_2 on the manifold in D' (Definition 5.1).
        r_prime: a radius around every point of it within which the chord map of
            eq. 5.3 contracts (r' of eq. 5.16, or smaller).
        zeta1: the contraction factor on that ball (Lemma 5.2).
    """

    c1: float
    r_prime: float
    zeta1: float

    @classmethod
    def from_certificate(cls, cert: dict[str, Any]) -> ManifoldBounds | None:
        """From certificate.json: None unless c1 and c2 are proven (r' needs both)."""
        from certifier.domain import certificate_proven

        if not cert or not certificate_proven(cert) or cert.get("r_prime") is None:
            return None
        return cls(float(cert["c1"]["value"]), float(cert["r_prime"]), float(cert["zeta1"]))


@dataclass
class Dense:
    """The trajectory at dense samples (shape (M,) or (M, n) / (M, n')).

    Attributes:
        s, t: path parameters and times of the samples.
        x, u: sdot^2 and sddot.
        q, qs, qss: actuated position and its first two path derivatives.
        dq, ddq: actuated velocity and acceleration.
        q_full, q_full_s, q_full_ss: q' = sigma(q) and its path derivatives (q, q_s,
            q_ss for serial robots).
        dq_full: qdot' = rho qdot (dq for serial robots).
        det_psi: det psi_q' at the samples (closed chains), else None.
        residual: ||phi(q')|| at the samples (closed chains), else None.
        tau_terms: (a, b, c) of tau = a u + b x + c (:mod:`dynamics.path`), each (M, n).
        interval: index of the toppra interval of each piece between samples (M-1,).
    """

    s: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    q: np.ndarray
    qs: np.ndarray
    qss: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_full: np.ndarray
    q_full_s: np.ndarray
    q_full_ss: np.ndarray
    dq_full: np.ndarray
    det_psi: np.ndarray | None
    residual: np.ndarray | None
    tau_terms: tuple[np.ndarray, np.ndarray, np.ndarray]
    interval: np.ndarray


@dataclass
class Verification:
    """Outcome of :func:`verify` (radians, seconds, N m).

    Attributes:
        qdot_norm_upper: proven upper bound of ||qdot(t)|| over the whole trajectory.
        qdot_norm_attained: largest ||qdot|| at the dense samples.
        velocity_upper, acceleration_upper: per-joint upper bounds (n,).
        torque_attained: per-joint max |tau| at the samples (n,).
        torque_upper: upper bound of |tau_j| over each piece, maxed (n,): proven when
            ``torque_proven``, else torque_attained plus a between-sample allowance.
        domain_margin_min: smallest distance of q'(t) to the faces of D' (rad/m;
            bound including the gaps), inf without a domain.
        domain_margin_proven: True when domain_margin_min is a proven lower bound
            (serial robots, no domain, or closed chains with ``manifold`` whose every
            piece is proven in D'); False when the curvature of sigma(q(s)) between
            samples is estimated from its end values (see the module docstring).
        det_psi_min: smallest |det psi_q'| at the samples (closed chains), else None.
        torque_proven: True when torque_upper rests on an interval enclosure over
            proven boxes of the trajectory's states (a finite torque limit and, for
            closed chains, the D' margin proven), False when it is an estimate.
        failures: the failed checks, worst first per constraint.
        n_samples: number of dense samples.
    """

    qdot_norm_upper: float
    qdot_norm_attained: float
    velocity_upper: np.ndarray
    acceleration_upper: np.ndarray
    torque_attained: np.ndarray
    torque_upper: np.ndarray
    domain_margin_min: float
    det_psi_min: float | None
    failures: list[Failure] = field(default_factory=list)
    n_samples: int = 0
    domain_margin_proven: bool = True
    torque_proven: bool = False

    @property
    def ok(self) -> bool:
        return not self.failures


def _branch_check(qf: np.ndarray, res: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """Rows where sigma did not converge (residual > 1e-10) or left the guess's branch."""
    return ~(res <= 1e-10) | ~(np.linalg.norm(qf - guess, axis=1) <= 1e-3)


def sigma_along(robot: Any, q: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """q' = sigma(q) at many points of a path, on the branch of ``guess`` (rad / m).

    Batched Newton on psibar (eq. 4.7; :func:`dynamics.sigma.newton_batch`) from
    ``guess`` (the q' spline through the inverse-kinematics samples, within
    ~1e-8 rad, so a few quadratically convergent steps reach rounding level).

    Args:
        robot: closed-chain robot.
        q: actuated coordinates, shape (M, n).
        guess: q' near sigma(q) on the wanted branch, shape (M, n').

    Returns:
        q', shape (M, n').

    Raises:
        BranchSwitchError: a point does not converge (residual > 1e-10), or its
            solution is more than 1e-3 (rad / m) from its guess (another branch).
    """
    from dynamics.sigma import newton_batch

    q = np.asarray(q, dtype=float).reshape(-1, robot.n)
    guess = np.asarray(guess, dtype=float).reshape(len(q), robot.n_full)
    sol = newton_batch(robot, q, guess, tol=1e-11, max_iter=6)  # accepted below at 1e-10
    res, qf = sol.residual, sol.q_full
    bad = _branch_check(qf, res, guess)
    if bad.any():
        k = int(np.argmax(bad))
        raise BranchSwitchError(
            f"q' = sigma(q) leaves the path's branch at sample {k} (q = "
            f"{np.degrees(q[k]).round(4).tolist()} deg): Newton from the path's q' "
            f"{'did not converge' if not res[k] <= 1e-10 else 'jumped'}",
            constraint="sigma", where=k, excess=float(res[k]))
    return qf


def closed_chain_state(robot: Any, q: np.ndarray, qs: np.ndarray, qss: np.ndarray,
                        guess: np.ndarray) -> PathState:
    """q', its path derivatives, det psi_q' and (a, b, c) on the branch of ``guess``.

    Two Newton steps from the q' spline in one compiled call
    (:func:`dynamics.path.path_state`); points where they do not reach the
    acceptance test of :func:`sigma_along` are solved again by it (which raises
    when they still fail) and evaluated from that solution.
    """
    st = path_state(robot, q, qs, qss, guess)
    bad = _branch_check(st.q_full, st.residual, guess)
    if bad.any():
        exact = sigma_along(robot, q[bad], guess[bad])
        st.take(bad, path_state(robot, q[bad], qs[bad], qss[bad], exact))
    return st


def dense_samples(robot: Any, path: JointPath, timing: Timing, subdivisions: int = 4) -> Dense:
    """The trajectory at ``subdivisions`` samples per toppra interval (plus the end point)."""
    s_grid = timing.s
    frac = np.arange(subdivisions) / subdivisions
    h = np.diff(s_grid)
    s = np.concatenate([(s_grid[:-1, None] + h[:, None] * frac).ravel(), s_grid[-1:]])
    idx = np.minimum(np.arange(len(s)) // subdivisions, len(h) - 1)
    ds = s - s_grid[idx]
    u = timing.u[idx]
    x = np.maximum(timing.x[idx] + 2.0 * u * ds, 0.0)
    x[-1] = timing.x[-1]
    sd0 = np.sqrt(timing.x[idx])
    sd = np.sqrt(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(ds > 0.0, 2.0 * ds / (sd0 + sd), 0.0)
    t = timing.t[idx] + tau
    t[-1] = timing.t[-1]
    q, qs, qss = path(s), path(s, 1), path(s, 2)
    dq = qs * sd[:, None]
    ddq = qs * u[:, None] + qss * x[:, None]
    full = path.full_guess(s)
    if full is None:
        qf, qfs, qfss, det, res = q, qs, qss, None, None
        abc = path_dynamics(robot, q, qs, qs, qss)
    else:
        st = closed_chain_state(robot, q, qs, qss, full[0])
        qf, qfs, qfss, det, res = st.q_full, st.q_full_s, st.q_full_ss, st.det_psi, st.residual
        abc = (st.a, st.b, st.c)
    return Dense(s, t, x, u, q, qs, qss, dq, ddq, qf, qfs, qfss, qfs * sd[:, None], det, res,
                 abc, idx[:-1])


def _piece_upper(fa: np.ndarray, fb: np.ndarray, lip: np.ndarray, h: np.ndarray) -> np.ndarray:
    """max of an L-Lipschitz function on [a, b]: at most (f(a) + f(b) + L h) / 2."""
    return 0.5 * (fa + fb + lip * h)


def _worst(name: str, upper: np.ndarray, limit: float, d: Dense) -> Failure | None:
    """A Failure at the worst piece if upper (per piece) exceeds limit."""
    k = int(np.argmax(upper))
    if not upper[k] > limit:
        return None
    return Failure(name, float(d.t[k]), float(d.s[k]), float(upper[k]), float(limit))


def verify(robot: Any, path: JointPath, timing: Timing, limits: Limits,
           domain: tuple[np.ndarray, np.ndarray] | None = None, subdivisions: int = 4,
           dense: Dense | None = None, manifold: ManifoldBounds | None = None
           ) -> tuple[Verification, Dense]:
    """Check the continuous trajectory against ``limits`` and D' (see the module docstring).

    Args:
        robot: the robot (``robot.fast``; closed chains also sigma pieces).
        path: the joint path.
        timing: its timing (toppra grid, x, u).
        limits: the limits to check (the original ones, not tightened targets).
        domain: (lower, upper) of q' (rad / m), or None.
        subdivisions: dense samples per toppra interval.
        dense: precomputed samples (recomputed when None).
        manifold: for closed chains, proven constants of the manifold in D' (from
            the domain certificate); they make the passive joints' D' margin, and
            with it the torque bound, proven.

    Returns:
        (Verification, Dense samples).

    Raises:
        BranchSwitchError: q' = sigma(q) leaves the branch, or det psi_q' changes sign.
        DomainExitError: a sample, or the estimate between samples, is outside D'.
        PlanningError: a spline knot of the path is not a grid point of the timing
            (the bounds need q_ss linear on every piece).
    """
    if not np.all(np.isin(path.knots, timing.s)):
        raise PlanningError("the timing's grid must contain every spline knot of the path "
                            "(planner.timing.path_grid)", constraint="grid")
    d = dense if dense is not None else dense_samples(robot, path, timing, subdivisions)
    h = np.diff(d.s)
    u = d.u[:-1]
    xa, xb = d.x[:-1], d.x[1:]
    xmax = np.maximum(xa, xb)
    qs_a, qs_b = d.qs[:-1], d.qs[1:]
    mss_j = np.maximum(np.abs(d.qss[:-1]), np.abs(d.qss[1:]))
    mid = 0.5 * (d.s[:-1] + d.s[1:])
    q3 = path(mid, 3)          # constant on a spline piece
    m3_j = np.abs(q3)
    failures: list[Failure] = []

    # ||qdot||_2
    na, nb = np.linalg.norm(qs_a, axis=1), np.linalg.norm(qs_b, axis=1)
    mss = np.maximum(np.linalg.norm(d.qss[:-1], axis=1), np.linalg.norm(d.qss[1:], axis=1))
    qn = 0.5 * (na + nb + h * mss)
    lip = 2.0 * qn * mss * xmax + 2.0 * qn ** 2 * np.abs(u)
    f_up = _piece_upper(na ** 2 * xa, nb ** 2 * xb, lip, h)
    vn_upper = np.sqrt(np.maximum(f_up, 0.0))
    vn_att = float(np.max(np.linalg.norm(d.dq, axis=1)))
    if np.isfinite(limits.v_norm):
        fail = _worst("qdot_norm", vn_upper, limits.v_norm, d)
        if fail:
            failures.append(fail)

    # per-joint velocity and acceleration
    qj = 0.5 * (np.abs(qs_a) + np.abs(qs_b) + h[:, None] * mss_j)
    lip_v = 2.0 * qj * mss_j * xmax[:, None] + 2.0 * qj ** 2 * np.abs(u)[:, None]
    v_up = np.sqrt(np.maximum(_piece_upper(qs_a ** 2 * xa[:, None], qs_b ** 2 * xb[:, None],
                                           lip_v, h[:, None]), 0.0))
    acc_a = np.abs(qs_a * u[:, None] + d.qss[:-1] * xa[:, None])
    acc_b = np.abs(qs_b * u[:, None] + d.qss[1:] * xb[:, None])
    lip_a = 3.0 * mss_j * np.abs(u)[:, None] + m3_j * xmax[:, None]
    a_up = _piece_upper(acc_a, acc_b, lip_a, h[:, None])
    for j in range(path.dof):
        for name, arr, lim in (("velocity", v_up, limits.velocity[j]),
                               ("acceleration", a_up, limits.acceleration[j])):
            if np.isfinite(lim):
                fail = _worst(f"{name}[{j + 1}]", arr[:, j], lim, d)
                if fail:
                    failures.append(fail)

    # the domain D' (a box of q' on every piece) and singularities
    low, up = _q_full_boxes(d, h)
    box_proven = d.det_psi is None
    margin = np.inf
    if domain is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in domain)
        gap = np.minimum(hi - up, low - lo)
        k, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
        margin = float(gap[k, j])
        if margin < 0.0:
            names = getattr(robot, "full_names", None) or [f"q{i + 1}" for i in range(len(lo))]
            raise DomainExitError(
                f"the path leaves D' at t = {d.t[k]:.6g} s (s = {d.s[k]:.6g}): "
                f"{names[j]} = {np.degrees(d.q_full[k, j]):.4f} deg, bounds "
                f"[{np.degrees(lo[j]):.4f}, {np.degrees(hi[j]):.4f}] deg, outside by "
                f"{np.degrees(-margin):.4f} deg", constraint=f"domain[{names[j]}]",
                where=float(d.t[k]), excess=-margin)
        if d.det_psi is not None and manifold is not None:
            proven = _passive_boxes(d, h, qn, path.dof, lo, hi, manifold)
            if proven is not None:
                n = path.dof
                low[:, n:], up[:, n:] = proven
                margin = float(np.min(np.minimum(hi - up, low - lo)))
                box_proven = True
    det_min = None
    if d.det_psi is not None:
        ref_sign = np.sign(float(np.ravel(robot.det_psi_jac(robot.reference))[0]))
        bad = np.sign(d.det_psi) != ref_sign
        if bad.any():
            k = int(np.argmax(bad))
            raise BranchSwitchError(
                f"singular configuration on the path at t = {d.t[k]:.6g} s: det psi_q' = "
                f"{d.det_psi[k]:.3g} changes sign", constraint="singularity",
                where=float(d.t[k]), excess=float(abs(d.det_psi[k])))
        det_min = float(np.min(np.abs(d.det_psi)))

    # torques at both ends of every piece with the piece's own u (u jumps between toppra
    # intervals); between them an interval enclosure over the piece's box of states when
    # that box is proven and a torque limit is finite, else a curvature allowance
    a, b, c = d.tau_terms
    tau_a = a[:-1] * u[:, None] + b[:-1] * xa[:, None] + c[:-1]
    tau_b = a[1:] * u[:, None] + b[1:] * xb[:, None] + c[1:]
    t_att = np.maximum(np.max(np.abs(tau_a), axis=0), np.max(np.abs(tau_b), axis=0))
    torque_proven = box_proven and bool(np.isfinite(limits.torque).any())
    if torque_proven:
        t_up_k = _torque_upper_proven(robot, d, h, low, up, mss_j, q3, tau_a, tau_b,
                                      limits.torque)
    else:
        rise = tau_b - tau_a
        same = (d.interval[1:] == d.interval[:-1])[:, None]
        bend = np.where(same, np.abs(rise[1:] - rise[:-1]) / 8.0, 0.0)
        allow = np.zeros_like(rise)
        allow[1:] = bend
        allow[:-1] = np.maximum(allow[:-1], bend)
        t_up_k = np.maximum(np.abs(tau_a), np.abs(tau_b)) + allow
    for j in range(path.dof):
        if np.isfinite(limits.torque[j]):
            fail = _worst(f"torque[{j + 1}]", t_up_k[:, j], limits.torque[j], d)
            if fail:
                failures.append(fail)
    ver = Verification(float(np.max(vn_upper)), vn_att, np.max(v_up, axis=0),
                       np.max(a_up, axis=0), t_att, np.max(t_up_k, axis=0), margin, det_min,
                       failures, len(d.s), domain is None or box_proven, torque_proven)
    return ver, d


def _q_full_boxes(d: Dense, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ends of q' on every piece between dense samples, (M-1, n') each:
    the smaller of the Lipschitz bound and the chord plus M' h^2 / 8 (proven for the
    spline coordinates, estimated for sigma's; module docstring)."""
    qa, qb = d.q_full[:-1], d.q_full[1:]
    m2 = np.maximum(np.abs(d.q_full_ss[:-1]), np.abs(d.q_full_ss[1:]))
    lj = 0.5 * (np.abs(d.q_full_s[:-1]) + np.abs(d.q_full_s[1:]) + h[:, None] * m2)
    curv = m2 * h[:, None] ** 2 / 8.0
    up = np.minimum(0.5 * (qa + qb + lj * h[:, None]), np.maximum(qa, qb) + curv)
    low = np.maximum(0.5 * (qa + qb - lj * h[:, None]), np.minimum(qa, qb) - curv)
    return low, up


def _passive_boxes(d: Dense, h: np.ndarray, qn: np.ndarray, n: int, lo: np.ndarray,
                   hi: np.ndarray, manifold: ManifoldBounds
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """Proven (low, up) of the passive coordinates on every piece, or None when the
    induction of the module docstring does not go through on some piece."""
    res = 0.0 if d.residual is None else float(np.max(d.residual))
    pad = manifold.c1 * res / (1.0 - manifold.zeta1)
    reach = manifold.c1 * qn * h                       # L h per piece
    qf = d.q_full[:, n:]
    m = np.min(np.minimum(hi[n:] - qf, qf - lo[n:]), axis=1) - pad
    step = np.linalg.norm(d.q_full[1:] - d.q_full[:-1], axis=1)
    ok = ((m[:-1] > reach) & (reach <= manifold.r_prime)
          & (step + 2.0 * pad <= manifold.r_prime)
          & (step <= reach + 2.0 * pad))      # what the identification implies: a check
    if not ok.all():
        return None
    mid = 0.5 * (qf[:-1] + qf[1:])
    half = (0.5 * reach + pad)[:, None]
    return np.maximum(mid - half, lo[n:]), np.minimum(mid + half, hi[n:])


#: Interval versions of :func:`dynamics.path.path_torque_curvature_function`, per robot.
_CURVATURE_ENCLOSURES: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()
#: Pieces per box on the successive passes of the torque curvature bound.
_CURVATURE_GROUPS = (64, 8, 1)


def _torque_upper_proven(robot: Any, d: Dense, h: np.ndarray, low: np.ndarray, up: np.ndarray,
                         mss_j: np.ndarray, q3: np.ndarray, tau_a: np.ndarray,
                         tau_b: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Proven upper bounds of |tau_j| on every piece, (M-1, n).

    tau(s) is smooth on a piece [a, b] (one spline piece, one toppra
    interval), so |tau(s) - its chord| <= M (s - a)(b - s) / 2 <= M h^2 / 8 with
    M >= |d^2 tau / ds^2| on the piece, and |tau| <= max(|tau_a|, |tau_b|) +
    M h^2 / 8. M is an interval enclosure
    (:class:`certifier.interval.IntervalFunction` of
    :func:`dynamics.path.path_torque_curvature_function`) over a box holding
    every state of the piece: q' in [low, up] (:func:`_q_full_boxes`, proven),
    q_s,j within (q_s,j(a) + q_s,j(b))/2 +- M_j h / 2 (M_j >= |q_ss,j|),
    q_ss and x between their end values (linear), q_sss and u constant. Boxes
    first span ``_CURVATURE_GROUPS[0]`` consecutive pieces; where the bound
    exceeds a finite limit, the next, smaller group size is tried. The end
    values get a relative 1e-12 for rounding.
    """
    from certifier.interval import IntervalFunction
    from dynamics.path import path_torque_curvature_function

    enc = _CURVATURE_ENCLOSURES.get(robot)
    if enc is None:
        enc = IntervalFunction(path_torque_curvature_function(robot))
        _CURVATURE_ENCLOSURES[robot] = enc
    qs_mid = 0.5 * (d.qs[:-1] + d.qs[1:])
    qs_half = 0.5 * mss_j * h[:, None]
    qss, x, u = (d.qss[:-1], d.qss[1:]), (d.x[:-1, None], d.x[1:, None]), d.u[:-1, None]
    lo = np.hstack([low, qs_mid - qs_half, np.minimum(*qss), q3, np.minimum(*x), u])
    hi = np.hstack([up, qs_mid + qs_half, np.maximum(*qss), q3, np.maximum(*x), u])
    ends = np.maximum(np.abs(tau_a), np.abs(tau_b)) * (1.0 + 1e-12)
    upper = np.full_like(ends, np.inf)
    todo = np.ones(len(lo), dtype=bool)
    fin = np.isfinite(limit)
    for size in _CURVATURE_GROUPS:
        rows = np.flatnonzero(todo)
        # groups of `size` consecutive pieces among the rows still to do
        starts = rows[np.r_[0, np.flatnonzero((np.diff(rows) != 1)
                                              | (np.diff(rows // size) != 0)) + 1]]
        group = np.searchsorted(starts, rows, side="right") - 1
        glo = np.minimum.reduceat(lo[rows], np.r_[0, np.flatnonzero(np.diff(group)) + 1])
        ghi = np.maximum.reduceat(hi[rows], np.r_[0, np.flatnonzero(np.diff(group)) + 1])
        cl, ch = enc.enclose(glo, ghi)
        m = np.nan_to_num(np.maximum(np.abs(cl), np.abs(ch)), nan=np.inf)
        upper[rows] = np.nan_to_num(ends[rows] + m[group] * (h[rows, None] ** 2 / 8.0),
                                    nan=np.inf)
        todo = np.zeros(len(lo), dtype=bool)
        todo[rows] = np.any(upper[rows][:, fin] > limit[fin], axis=1)
        if not todo.any():
            break
    return upper


@dataclass
class Plan:
    """A planned, verified trajectory (before sampling), and how it was obtained.

    Attributes:
        path: the joint path; timing: its timing; limits: the limits checked.
        verification: the checks of the final timing; dense: its dense samples.
        targets: the (possibly tightened) limits given to toppra last.
        replans: how many times the limits were tightened.
        t_min: minimum time under the targets (s); mode: "min_time" or "duration".
    """

    path: JointPath
    timing: Timing
    limits: Limits
    verification: Verification
    dense: Dense
    targets: Limits
    replans: int
    t_min: float
    mode: str

    @property
    def duration(self) -> float:
        return self.timing.duration


def _tighten(targets: Limits, failures: list[Failure]) -> Limits:
    vals = {"v_norm": targets.v_norm, "velocity": targets.velocity.copy(),
            "acceleration": targets.acceleration.copy(), "torque": targets.torque.copy()}
    for f in failures:
        ratio = f.limit / f.value * (1.0 - _TIGHTEN)
        if f.constraint == "qdot_norm":
            vals["v_norm"] *= ratio
        else:
            name, j = f.constraint.rstrip("]").split("[")
            vals[name][int(j) - 1] *= ratio
    return Limits(**vals)


def plan_path(robot: Any, path: JointPath, limits: Limits, *, mode: str = "min_time",
              duration: float | None = None, profile: str = "scaled",
              domain: tuple[np.ndarray, np.ndarray] | None = None, n_grid: int = 1000,
              subdivisions: int = 4, max_replans: int = 4,
              manifold: ManifoldBounds | None = None) -> Plan:
    """Time a path under ``limits`` and verify it in continuous time, re-planning if needed.

    Args:
        robot: serial or closed-chain robot.
        path: the joint path.
        limits: the limits the trajectory must satisfy.
        mode: ``"min_time"`` or ``"duration"``.
        duration: the requested duration (s) for ``mode="duration"``.
        profile: for ``"duration"``: ``"scaled"`` (the minimum-time timing slowed
            down uniformly, rest to rest) or ``"uniform"`` (constant path speed,
            as for periodic tracking; not re-timed).
        domain: (lower, upper) of q' (rad / m) that the trajectory must stay in.
        n_grid: toppra grid points (plus the spline knots).
        subdivisions: dense verification samples per toppra interval.
        max_replans: how often limits may be tightened after a failed check.
        manifold: proven constants of the manifold in D' (closed chains; see :func:`verify`).

    Raises:
        InfeasibleDurationError: the duration is below the minimum time.
        DomainExitError, BranchSwitchError: the path itself leaves D' / crosses
            a singularity (no timing can help).
        LimitViolationError: a limit still fails after ``max_replans`` re-plans
            (constraint, time and excess attached).
        PlanningError: bad mode or toppra finds no timing.
    """
    if mode not in ("min_time", "duration"):
        raise PlanningError(f"unknown mode {mode!r} (min_time, duration)", constraint="mode")
    if mode == "duration" and (duration is None or not duration > 0.0):
        raise PlanningError(f"mode 'duration' needs a duration > 0, got {duration!r}",
                            constraint="duration")
    if profile not in ("scaled", "uniform"):
        raise PlanningError(f"unknown profile {profile!r} (scaled, uniform)",
                            constraint="profile")
    s = path_grid(path, n_grid)
    data = path_data(path, s)
    targets = limits.scaled(acceleration=1.0 - _SOLVER_MARGIN, torque=1.0 - _SOLVER_MARGIN)
    failures: list[Failure] = []
    for attempt in range(max_replans + 1):
        if mode == "duration" and profile == "uniform":
            timing = uniform_timing(s, float(duration))  # type: ignore[arg-type]
            t_min = float("nan")
        else:
            timing = parameterize(robot, path, data, targets)
            t_min = timing.duration
            if mode == "duration":
                timing = timing.scaled(check_duration(timing, float(duration)))  # type: ignore
        ver, dense = verify(robot, path, timing, limits, domain, subdivisions,
                            manifold=manifold)
        if ver.ok:
            return Plan(path, timing, limits, ver, dense, targets, attempt, t_min, mode)
        failures = ver.failures
        for f in failures:
            if not np.isfinite(f.value):   # tightening cannot help an unbounded enclosure
                raise LimitViolationError(
                    f"{f.constraint} has no finite bound between the samples near t = "
                    f"{f.t:.6g} s, s = {f.s:.6g} (the interval enclosure diverges there)",
                    constraint=f.constraint, where=f.t, excess=f.excess)
        if profile == "uniform" and mode == "duration":
            break
        targets = _tighten(targets, failures)
    worst = max(failures, key=lambda f: f.excess / f.limit)
    raise LimitViolationError(
        f"{worst.constraint} exceeds its limit {worst.limit:.6g} by {worst.excess:.3g} "
        f"(bound {worst.value:.6g}) at t = {worst.t:.6g} s, s = {worst.s:.6g}"
        + ("" if profile == "uniform" and mode == "duration" else
           f", after {max_replans} re-plans"),
        constraint=worst.constraint, where=worst.t, excess=worst.excess)
