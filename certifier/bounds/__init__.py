"""Bounds sigma1, sigma2, gamma, beta and c4 of a serial robot (chapters 2-3 of the
Gunawardana thesis), each as a :class:`BoundResult` that keeps apart

* ``value``: the number the certificate asserts and later stages use;
* ``attained``: the extreme actually reached at ``witness`` (found by seeded multi-start
  IPOPT, started from the best of a seeded random sample);
* ``proven``: True only when ``value`` follows from a sound argument;
* ``upper`` / ``lower``: the proven end of the enclosure, ``upper`` for the maximised
  quantities (sigma2, gamma, beta, c4) and ``lower`` for the minimised one (sigma1); the
  other one is None.

Sound arguments used (all evaluated in floating point, with a relative margin of 1e-9):

* **Trigonometric expansion.** Revolute variables enter the model only through
  cos(theta_l + q_l) and sin(theta_l + q_l), each rotation once per product, and prismatic
  variables polynomially. D(q) and the Christoffel symbols (eq. 2.23) are therefore
  trigonometric polynomials of degree <= 2 in every revolute variable and polynomials of
  degree <= 2 in every prismatic variable; V(q) and dg/dq (eq. 3.9) have degree <= 1.
  Sampling on a tensor grid of 2 d + 1 equispaced angles (and d + 1 Chebyshev nodes on a
  prismatic stroke) recovers the Fourier/Chebyshev coefficients exactly, which is checked
  at random off-grid points. Since |e^{i m q}| = 1 and |T_k| <= 1, the sum of the absolute
  coefficients bounds the function over the workspace: this is the argument of section 2.4
  (sines and cosines bounded by 1), applied to the exact expansion. It gives the
  Christoffel bounds c_bar_{kji} of eq. 2.25, hence gamma = ||P_bar|| (Theorem 2.1,
  eq. 2.26-2.28); entry-wise bounds of D and dg/dq (used through Lemma 2.4); and a
  Weyl-type bound ||M(q) - A_0|| <= sum_{m != 0} ||A_m|| on the eigenvalues.
* **Lipschitz grid.** The coefficient sums also bound every partial derivative, so
  ||M(q) - M(q')|| <= sum_k |q_k - q'_k| L_k; the extreme eigenvalue (or norm) over a
  cell-centred grid, minus (plus) sum_k L_k h_k / 2, bounds it over the whole box.
* **Closed forms.** b of Lemma 3.5 / Theorem 3.2 (eq. 3.17-3.21) and c4 of Theorem 3.3
  (eq. 3.42-3.44, 3.31).
* **Branch and bound** (:mod:`robocert.certifier.proven`, with ``BoundOptions.branch_and_bound``):
  interval enclosures of dg/dq (beta, c4), of D (sigma1 / sigma2) and of every Christoffel
  symbol (c_bar of eq. 2.25, hence gamma by Theorem 2.1) over boxes of W that the search
  has not discarded. The expansion bounds are global sums and lose where many terms
  cannot peak together (the PUMA sigma1: 0.053 against 0.166 by branch and bound); the
  branch and bound stops at a relative gap or a box budget and is then looser where the
  expansion is exact (the PUMA beta and sigma2).

Every proven argument is a candidate: ``value`` is the tightest of them (the smallest
upper bound; the largest lower bound for sigma1), never beyond ``attained``;
``details["proven_candidates"]`` and ``details["candidate_methods"]`` hold them all and
``details["value_from"]`` names the winner. ``attained`` is the better of the multi-start
IPOPT extreme and the branch-and-bound witness (for gamma only the former: the branch and
bound attains Christoffel maxima, not a value of ||C(q, qdot)|| / ||qdot||).

The workspace W of eq. 1.4 has revolute joints free (the functions are 2 pi periodic, so
the box [-pi, pi] covers R) and prismatic joints within their limits. Bounds over W are
uniform (valid on all of R^n) when the robot is in class BD (sigma1, sigma2, gamma:
Lemma 2.2 makes D independent of the prismatic variables) or BGJ (beta: Lemma 3.7).

When no sound argument yields a value (sigma1 when every proven lower bound is <= 0),
``value`` is the attained minimum reduced by a stated margin (default 2 %), checked
against a dense seeded sample, and ``proven`` is False.

One bound per module: :mod:`.sigma1`, :mod:`.sigma2`, :mod:`.gamma`, :mod:`.beta` and
:mod:`.c4`, on the shared :mod:`.base` (result, options, context, the choice among proven
candidates), :mod:`.workspace`, :mod:`.expansion`, :mod:`.lipschitz`, :mod:`.inertia`
(sigma1 and sigma2), :mod:`.gravity_jacobian` and :mod:`.geometry` (beta and c4). New bound
computations plug in by subclassing :class:`Bound` (one ``compute`` method).
"""

from __future__ import annotations

from robocert.certifier.bounds.base import (
    CANDIDATE_METHODS,
    Bound,
    BoundContext,
    BoundOptions,
    BoundResult,
)
from robocert.certifier.bounds.beta import BetaBound, lemma35_b
from robocert.certifier.bounds.c4 import C4Bound, theorem33_c4
from robocert.certifier.bounds.expansion import TrigExpansion, expand
from robocert.certifier.bounds.gamma import (
    GammaBound,
    c_matrix_norm,
    christoffel_sound_bounds,
    p_bar,
)
from robocert.certifier.bounds.gravity_jacobian import gravity_jacobian_norm
from robocert.certifier.bounds.sigma1 import Sigma1Bound
from robocert.certifier.bounds.sigma2 import Sigma2Bound
from robocert.certifier.bounds.workspace import Workspace

__all__ = [
    "BoundResult",
    "BoundOptions",
    "BoundContext",
    "Bound",
    "CANDIDATE_METHODS",
    "Workspace",
    "TrigExpansion",
    "expand",
    "Sigma1Bound",
    "Sigma2Bound",
    "GammaBound",
    "BetaBound",
    "C4Bound",
    "christoffel_sound_bounds",
    "p_bar",
    "lemma35_b",
    "theorem33_c4",
    "gravity_jacobian_norm",
    "c_matrix_norm",
]
