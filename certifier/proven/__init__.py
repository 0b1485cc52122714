"""Proven (interval branch-and-bound) values of every optimisation-based certificate quantity.

Each function returns the two numbers the certificates must keep apart: ``attained`` (a
value reached at a witness, a lower bound of the sup) and ``upper`` (a proven bound of the
sup, from interval enclosures, :mod:`robocert.certifier.interval`, over every box the search
did not discard, :mod:`robocert.certifier.globalopt`).  ``upper >= attained`` always holds;
``status`` is ``"converged"`` when the relative gap is reached and ``"budget"`` otherwise
(the bound is then still proven, only looser).

Quantities, all over a box of joint coordinates (rad for revolute joints, m for prismatic):

* :func:`prove_christoffel_maxima`: c_bar_{ijk} >= max |c_{ijk}(q)| (eq. 2.23 and 2.25 of the
  Gunawardana thesis), and :func:`prove_gamma`: gamma = ||P_bar|| (Theorem 2.1, eq. 2.26 and
  2.28) from them (:mod:`~robocert.certifier.proven.christoffel`), and
  :func:`prove_coriolis_spectral`: gamma >= max ||C(q, qdot)||_2 over unit qdot itself, by a
  search over the joints and the hyperspherical angles of qdot
  (:mod:`~robocert.certifier.proven.spectral`);
* :func:`prove_hessian_norm`: beta >= max ||dg/dq(q)||_2 (eq. 1.2 and 3.9);
* :func:`prove_inertia_eigs`: sigma1 <= min lambda_min(D(q)) (a :class:`ProvenMin`, field
  ``lower``; never below :func:`rotor_floor`, the smallest rotor inertia when every link's
  spatial inertia is positive semidefinite), sigma2 >= max lambda_max(D(q)) (eq. 1.2)
  (:mod:`~robocert.certifier.proven.inertia_gravity`);
* :func:`prove_c1`: c1 >= max ||psi_q'(q')^{-1}||_2 over the part of a box D' where
  phi(q') = 0 (Definition 5.1), and :func:`prove_b`: b_ij >= max ||d[psi_q']_ij / dq'|| and
  c2 >= ||B|| (eq. 5.17-5.18) (:mod:`~robocert.certifier.proven.closed_chain`).

The result types are in :mod:`~robocert.certifier.proven.results`; the search boxes and the
structural dimension reduction (:func:`serial_box`, :func:`reduced_inertia`,
:func:`reduced_christoffel`) in :mod:`~robocert.certifier.proven.reduction`.
"""

from __future__ import annotations

from robocert.certifier.proven.christoffel import prove_christoffel_maxima, prove_gamma
from robocert.certifier.proven.closed_chain import prove_b, prove_c1
from robocert.certifier.proven.inertia_gravity import (
    prove_hessian_norm,
    prove_inertia_eigs,
    rotor_floor,
)
from robocert.certifier.proven.reduction import (
    reduced_christoffel,
    reduced_inertia,
    serial_box,
)
from robocert.certifier.proven.results import (
    BMatrix,
    ChristoffelMaxima,
    GammaResult,
    InertiaEigs,
    ProvenMin,
    ProvenResult,
)
from robocert.certifier.proven.spectral import prove_coriolis_spectral

__all__ = [
    "ProvenResult",
    "ProvenMin",
    "ChristoffelMaxima",
    "GammaResult",
    "InertiaEigs",
    "BMatrix",
    "serial_box",
    "reduced_inertia",
    "reduced_christoffel",
    "prove_christoffel_maxima",
    "prove_gamma",
    "prove_coriolis_spectral",
    "prove_hessian_norm",
    "prove_inertia_eigs",
    "rotor_floor",
    "prove_c1",
    "prove_b",
]
