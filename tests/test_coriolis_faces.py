"""gamma as the largest Coriolis torque over the faces of the cube of velocities
(:mod:`robocert.certifier.proven.faces`,
:func:`robocert.certifier.proven.torque.prove_coriolis_faces`).

* the slots of v = u_1 + 2 k: the root, the slot of a side (its ends, a side over two
  slots), and the search point of a direction (its face and back);
* the stacked torques against the model's C(q, x) x at random points of random arm 4, and
  ||h_k|| / (1 + ||u||^2) as the torque of the unit velocity;
* the rational Bernstein bound against dense sampling (vertices included) on boxes inside
  the faces, some straddling u = 0 (where the weights d_alpha may not be positive), +inf
  over two slots and -inf in the slots without a face;
* arm 4: proven within 1 % of the certificate's multi-start maximum and above a dense
  sample of the model's C; arm 8 (R-R-P-R-R), whose torque form has too many terms: the
  form applies there, as tight on small boxes;
* the split rule: v first while a box spans two slots.

The certificate of the RR arm with gamma from these faces, its check and its forgeries are
in ``tests/test_coriolis_pencil.py`` with the other norm searches.
"""

from __future__ import annotations

import numpy as np
import pytest

from robocert.certifier.bounds import BoundContext, BoundOptions, GammaBound
from robocert.certifier.classes import classify
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.faces import (
    FACE_FORM,
    FaceBound,
    face_of,
    face_point,
    face_root,
    face_slots,
)
from robocert.certifier.proven.reduction import serial_box
from robocert.certifier.proven.torque import (
    _face_split,
    coriolis_faces,
    prove_coriolis_faces,
    prove_coriolis_torque,
)
from robocert.dynamics import load_robot
from tests.random_serial import robot_from_seed, write_robot
from tests.test_coriolis_pencil import sampled_gamma


def _arm(seed: int, tmp_path_factory: pytest.TempPathFactory):
    robot = load_robot(write_robot(robot_from_seed(seed), tmp_path_factory.mktemp(f"a{seed}")),
                       compiled=False)
    return robot, BoundContext(robot, classify(robot, seed=0), BoundOptions())


@pytest.fixture(scope="module")
def arm4(tmp_path_factory: pytest.TempPathFactory):
    """Random arm 4 (R-P-P-P-P), its context and its stacked face torques."""
    robot, ctx = _arm(4, tmp_path_factory)
    f, variables = coriolis_faces(robot)
    return robot, ctx, f, variables


def test_the_slots_of_v() -> None:
    assert [face_slots(n) for n in (1, 2, 3, 4, 5, 7, 8, 9)] == [1, 2, 4, 4, 8, 8, 8, 16]
    lo, hi = face_root(np.array([-1.0, 0.0, -3.0]), np.array([1.0, 0.5, 3.0]), [1, 2], 3)
    np.testing.assert_array_equal(lo, [0.0, -3.0, -1.0, -1.0])
    np.testing.assert_array_equal(hi, [0.5, 3.0, 7.0, 1.0])
    sides = np.array([[-1.0, 1.0], [1.0, 3.0], [2.5, 3.0], [0.5, 1.5], [5.0, 7.0],
                      [-1.0, 7.0], [2.999, 3.001]])
    np.testing.assert_array_equal(face_of(sides[:, 0], sides[:, 1]), [0, 1, 1, -1, 3, -1, -1])
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.standard_normal(4)
        z = face_point(x, np.array([0.3]))
        k = int(np.argmax(np.abs(x)))
        assert face_of(z[1:2], z[1:2])[0] == k
        u = z[1:].copy()
        u[0] -= 2 * k
        assert np.abs(u).max() <= 1.0
        np.testing.assert_allclose(np.insert(u, k, 1.0), x / x[k], atol=1e-15)


def test_identity_against_the_model(arm4) -> None:
    """Block k of F at (q, u) is C(q, x) x at x = u with 1 inserted at k, and
    ||h_k|| / ||x||^2 is ||C(q, x^) x^|| of the unit x^ (at most ||C(q, x^)||_2)."""
    robot, ctx, f, variables = arm4
    n = robot.n
    bound = FaceBound(IntervalFunction(f))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(ctx.ws_bd.lower, ctx.ws_bd.upper)
        x = rng.standard_normal(n)
        z = face_point(x, q[variables])
        k, flo, _ = bound.local(z[None], z[None])
        h = np.asarray(f(flo[0])).ravel()[k[0] * n:(k[0] + 1) * n]
        xk = x / x[k[0]]
        np.testing.assert_allclose(h, robot.C(q, xk) @ xk, rtol=1e-9, atol=1e-12)
        unit = x / np.linalg.norm(x)
        ratio = np.linalg.norm(h) / (xk @ xk)
        assert ratio == pytest.approx(np.linalg.norm(robot.C(q, unit) @ unit), rel=1e-9)
        assert ratio <= np.linalg.norm(robot.C(q, unit), 2) * (1 + 1e-12)


def _face_boxes(root, dq: int, face: int, width: float, count: int, rng, straddle: bool):
    """Boxes of the given width (u sides, joint sides scaled to the root) inside one face,
    in search coordinates; with ``straddle`` every u side holds 0."""
    m = root[0].size
    half = np.empty(m)
    half[:dq] = 0.5 * width * (root[1][:dq] - root[0][:dq]) / 2.0
    half[dq:] = 0.5 * width
    lo_c = np.concatenate([root[0][:dq], -np.ones(m - dq)]) + half
    hi_c = np.concatenate([root[1][:dq], np.ones(m - dq)]) - half
    centre = rng.uniform(lo_c, hi_c, (count, m))
    if straddle:
        centre[:, dq:] = rng.uniform(-0.4, 0.4, (count, m - dq)) * width
    lo, hi = centre - half, centre + half
    lo[:, dq] += 2 * face
    hi[:, dq] += 2 * face
    return lo, hi


def _sampled_ratio(f, bound: FaceBound, lo, hi, samples: int, rng) -> np.ndarray:
    n, m = bound.n, lo.shape[1]
    k, flo, fhi = bound.local(lo, hi)
    corners = ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1).astype(float)
    s = np.concatenate([np.broadcast_to(corners, (lo.shape[0],) + corners.shape),
                        rng.uniform(0, 1, (lo.shape[0], samples, m))], axis=1)
    pts = (flo[:, None] + s * (fhi - flo)[:, None])
    out = np.empty(lo.shape[0])
    for i in range(lo.shape[0]):
        values = np.asarray(f.map(pts.shape[1])(pts[i].T)).T
        h = values[:, k[i] * n:(k[i] + 1) * n]
        u = pts[i][:, bound.dq:]
        out[i] = (np.linalg.norm(h, axis=1) / (1 + (u * u).sum(axis=1))).max()
    return out


@pytest.mark.parametrize("width", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("straddle", [False, True])
def test_ratio_form_against_dense_sampling(arm4, width: float, straddle: bool) -> None:
    """Boxes inside each face of arm 4: the bound is above ||h_k|| / (1 + ||u||^2) at every
    sample and vertex, and within 5 % of it on the boxes of 0.1 (with u = 0 inside: 10 %)."""
    robot, ctx, f, variables = arm4
    dq = len(variables)
    root = face_root(ctx.ws_bd.lower, ctx.ws_bd.upper, variables, robot.n)
    bound = FORMS[FACE_FORM].bounder(IntervalFunction(f))
    assert bound.applies
    rng = np.random.default_rng(int(width * 10) + 7 * straddle)
    for face in range(robot.n):
        lo, hi = _face_boxes(root, dq, face, width, 6, rng, straddle)
        b = bound(lo, hi)
        sampled = _sampled_ratio(f, bound, lo, hi, 150, rng)
        assert (b >= sampled).all()
        if width == 0.1:
            assert (b <= (1.1 if straddle else 1.05) * sampled).all(), (face, b / sampled)


def test_boxes_over_two_slots_and_slots_without_a_face(arm4) -> None:
    robot, ctx, f, variables = arm4
    dq = len(variables)
    root = face_root(ctx.ws_bd.lower, ctx.ws_bd.upper, variables, robot.n)
    bound = FaceBound(IntervalFunction(f))
    lo = np.tile(root[0], (4, 1))
    hi = np.tile(root[1], (4, 1))
    lo[:, :dq] = hi[:, :dq] = 0.5 * (root[0][:dq] + root[1][:dq])
    lo[:, dq], hi[:, dq] = [0.5, 9.0, 11.0, -1.0], [1.5, 11.0, 13.0, 1.0]
    b = bound(lo, hi)
    assert b[0] == np.inf and b[1] == b[2] == -np.inf and np.isfinite(b[3])
    score = _face_split(bound, f)(lo, hi)
    assert np.argmax(score[0]) == dq and score[0, dq] >= 1e200


def test_arm4_within_one_percent_of_the_maximum(arm4) -> None:
    robot, ctx, _, _ = arm4
    att = GammaBound()._attained(ctx)
    box = (ctx.ws_bd.lower, ctx.ws_bd.upper)
    res = prove_coriolis_faces(robot, box, witness=(np.array(att["witness"]),
                                                     np.array(att["qdot"])), processes=2)
    assert res.status == "converged"
    assert att["attained"] <= res.upper <= 1.01 * att["attained"]
    assert sampled_gamma(robot, box) <= res.upper
    blind = prove_coriolis_faces(robot, box, max_boxes=200)
    assert blind.status == "budget" and blind.upper >= res.upper


def test_the_form_applies_where_the_torque_form_has_too_many_terms(tmp_path_factory) -> None:
    """Arm 8 (R-R-P-R-R): the torque form in hyperspherical angles has 140 625 terms per
    entry (above MAX_VEC_TERMS), each face 30 375; on boxes of 0.2 inside the faces the
    bound is above the sampled ratio and within 5 % of it."""
    robot = load_robot(write_robot(robot_from_seed(8), tmp_path_factory.mktemp("a8")),
                       compiled=False)
    lo, hi = serial_box(robot)
    assert prove_coriolis_torque(robot, (lo, hi)) is None
    f, variables = coriolis_faces(robot)
    bound = FaceBound(IntervalFunction(f))
    assert bound.applies and [p.terms for p in bound.polys] == [30_375] * robot.n
    root = face_root(lo, hi, variables, robot.n)
    rng = np.random.default_rng(8)
    for face in range(robot.n):
        blo, bhi = _face_boxes(root, len(variables), face, 0.2, 2, rng, False)
        b = bound(blo, bhi)
        sampled = _sampled_ratio(f, bound, blo, bhi, 100, rng)
        assert (sampled <= b).all() and (b <= 1.05 * sampled).all(), (face, b / sampled)
