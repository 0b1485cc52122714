"""The RP robots of Fig. 1.2, 2.2, 3.2, 3.3, 3.4 reproduce the thesis' printed closed forms.

Values of section 3.4.2: m1 = 5, m2 = 4, c1y (= lc1) = 0.25, c2z (= lc2) = 0.2; a1 = 0.5 m
and the inertias are the files' own.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robocert.dynamics import load_robot
from tests.conftest import ROBOTS

M1, M2, LC1, LC2, A1, G = 5.0, 4.0, 0.25, 0.2, 0.5, 9.81
I1, I2_FIG12, I2_FIG22 = 0.03, 0.05, 0.01
ANG = st.floats(-np.pi, np.pi, allow_nan=False)
STROKE = st.floats(-1.5, 1.5, allow_nan=False)
VEL = st.floats(-3, 3, allow_nan=False)
R = {name: load_robot(ROBOTS / f"{name}.toml")
     for name in ("rp_fig1_2", "rp_fig2_2", "rp_fig3_2", "rp_fig3_3", "rp_fig3_4")}


@settings(max_examples=60, deadline=None)
@given(ANG, STROKE, VEL, VEL)
def test_fig1_2_section_1_1(q1, q2, v1, v2):
    r = R["rp_fig1_2"]
    q, qd = np.array([q1, q2]), np.array([v1, v2])
    d11 = M1 * LC1 ** 2 + M2 * (q2 + LC2) ** 2 + I1 + I2_FIG12
    np.testing.assert_allclose(r.D(q), np.diag([d11, M2]), atol=1e-12)
    k = M2 * (LC2 + q2)
    np.testing.assert_allclose(r.C(q, qd), [[v2 * k, v1 * k], [-v1 * k, 0.0]], atol=1e-12)
    h11 = -(M1 * LC1 + M2 * (q2 + LC2)) * G * np.sin(q1)
    np.testing.assert_allclose(r.dg(q), [[h11, M2 * G * np.cos(q1)],
                                         [M2 * G * np.cos(q1), 0.0]], atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(ANG, STROKE, VEL, VEL)
def test_fig2_2_and_3_3_parallel_axes(q1, q2, v1, v2):
    q, qd = np.array([q1, q2]), np.array([v1, v2])
    for name in ("rp_fig2_2", "rp_fig3_3"):
        r = R[name]
        d11 = M1 * LC1 ** 2 + M2 * A1 ** 2 + I1 + I2_FIG22
        np.testing.assert_allclose(r.D(q), np.diag([d11, M2]), atol=1e-12)
        np.testing.assert_allclose(r.C(q, qd), np.zeros((2, 2)), atol=1e-12)
        np.testing.assert_allclose(r.dg(q), [[-(M1 * LC1 + M2 * A1) * G * np.cos(q1), 0],
                                             [0, 0]], atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(ANG, STROKE)
def test_fig3_2_eq_3_40_and_fig3_4(q1, q2):
    q = np.array([q1, q2])
    r = R["rp_fig3_2"]
    v = M1 * G * LC1 * np.cos(q1) + M2 * G * (q2 + LC2) * np.cos(q1)
    assert r.V(q) == pytest.approx(v, abs=1e-10)
    h11 = -M1 * G * LC1 * np.cos(q1) - M2 * G * (q2 + LC2) * np.cos(q1)
    h12 = -M2 * G * np.sin(q1)
    np.testing.assert_allclose(r.dg(q), [[h11, h12], [h12, 0.0]], atol=1e-10)
    # Fig. 3.4: same robot with z_1 vertical, constant potential energy.
    np.testing.assert_allclose(R["rp_fig3_4"].dg(q), np.zeros((2, 2)), atol=1e-10)
