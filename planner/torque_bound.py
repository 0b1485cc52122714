"""|tau| between dense samples: a proven bound from an interval enclosure, or an estimate.

Torques tau = D qddot + C qdot + g (eq. 4.10 of the Gunawardana thesis),
written as a u + b x + c (:mod:`robocert.dynamics.path`), are evaluated at
both ends of every piece between dense samples with the piece's own u (u
jumps between toppra intervals; :func:`end_torques`). Between the ends, when
the box of states of the piece is proven (serial robots; closed chains with
proven manifold constants and every piece proven in D',
:mod:`robocert.planner.domain_margin`) and a torque limit is finite,
|tau| <= max(|tau_a|, |tau_b|) + M h^2 / 8 with M an interval bound of
d^2 tau / ds^2 over that box (:func:`torque_upper_proven`): a proven bound
(up to the samples' residual, about 1e-16 here, and floating-point evaluation
of the end torques, padded by 1e-12 relative). Otherwise an allowance of
|second difference| / 8 is added (:func:`torque_upper_estimated`; exact for
quadratics, an estimate).

An interval enclosure can fail to resolve a piece: for closed chains with many
passive joints the curvature of tau goes through the symbolic solve of
psi_p (eq. 4.9) twice differentiated, whose natural interval evaluation
grows by orders of magnitude even on boxes a few micro-radians wide. A piece
whose allowance M h^2 / 8 alone exceeds a finite limit after the smallest
group is reported as unresolved (:func:`torque_upper_proven`; tightening the limits
cannot help there, as M is set by the box and not by the timing, and would only
ask toppra for torques the robot cannot hold against gravity), and the caller
falls back to the estimate for it and calls the torque check estimated.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from robocert.planner.dense import Dense

__all__ = ["end_torques", "torque_upper_proven", "torque_upper_estimated"]


def end_torques(d: Dense) -> tuple[np.ndarray, np.ndarray]:
    """tau at the start and at the end of every piece with the piece's own u, (M-1, n) each."""
    a, b, c = d.tau_terms
    u = d.u[:-1]
    tau_a = a[:-1] * u[:, None] + b[:-1] * d.x[:-1, None] + c[:-1]
    tau_b = a[1:] * u[:, None] + b[1:] * d.x[1:, None] + c[1:]
    return tau_a, tau_b


def torque_upper_estimated(d: Dense, tau_a: np.ndarray, tau_b: np.ndarray) -> np.ndarray:
    """Upper bounds of |tau_j| on every piece, (M-1, n): the larger end value plus
    |second difference| / 8 of neighbouring pieces in the same toppra interval (an
    estimate, exact for quadratics)."""
    rise = tau_b - tau_a
    same = (d.interval[1:] == d.interval[:-1])[:, None]
    bend = np.where(same, np.abs(rise[1:] - rise[:-1]) / 8.0, 0.0)
    allow = np.zeros_like(rise)
    allow[1:] = bend
    allow[:-1] = np.maximum(allow[:-1], bend)
    return np.maximum(np.abs(tau_a), np.abs(tau_b)) + allow


#: Interval versions of :func:`robocert.dynamics.path.path_torque_curvature_function`, per robot.
_CURVATURE_ENCLOSURES: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()
#: Pieces per box on the successive passes of the torque curvature bound.
_CURVATURE_GROUPS = (64, 8, 1)


def torque_upper_proven(robot: Any, d: Dense, h: np.ndarray, low: np.ndarray, up: np.ndarray,
                        mss_j: np.ndarray, q3: np.ndarray, tau_a: np.ndarray,
                        tau_b: np.ndarray, limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proven upper bounds of |tau_j| on every piece, (M-1, n), and which pieces they
    resolve, (M-1,) bool.

    tau(s) is smooth on a piece [a, b] (one spline piece, one toppra
    interval), so |tau(s) - its chord| <= M (s - a)(b - s) / 2 <= M h^2 / 8 with
    M >= |d^2 tau / ds^2| on the piece, and |tau| <= max(|tau_a|, |tau_b|) +
    M h^2 / 8. M is an interval enclosure
    (:class:`robocert.certifier.interval.IntervalFunction` of
    :func:`robocert.dynamics.path.path_torque_curvature_function`) over a box holding
    every state of the piece: q' in [low, up]
    (:func:`robocert.planner.domain_margin.q_full_boxes`, proven),
    q_s,j within (q_s,j(a) + q_s,j(b))/2 +- M_j h / 2 (M_j >= |q_ss,j|),
    q_ss and x between their end values (linear), q_sss and u constant. Boxes
    first span ``_CURVATURE_GROUPS[0]`` consecutive pieces; where the bound
    exceeds a finite limit, the next, smaller group size is tried. The end
    values get a relative 1e-12 for rounding. A piece is unresolved when its
    allowance M h^2 / 8 alone exceeds a finite limit (module docstring); its bound
    is still a proven one, only too loose to act on.
    """
    from robocert.certifier.interval import IntervalFunction
    from robocert.dynamics.path import path_torque_curvature_function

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
    allowance = np.full_like(ends, np.inf)  # M h^2 / 8 of each piece's last box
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
        allowance[rows] = np.nan_to_num(m[group] * (h[rows, None] ** 2 / 8.0), nan=np.inf)
        upper[rows] = np.nan_to_num(ends[rows] + allowance[rows], nan=np.inf)
        todo = np.zeros(len(lo), dtype=bool)
        todo[rows] = np.any(upper[rows][:, fin] > limit[fin], axis=1)
        if not todo.any():
            break
    resolved = ~np.any(allowance[:, fin] > limit[fin], axis=1)
    return upper, resolved


