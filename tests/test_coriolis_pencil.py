"""gamma as the largest norm of the Christoffel pencil (:mod:`robocert.certifier.proven.pencil`)
and as the largest Coriolis torque at unit speed (:mod:`robocert.certifier.proven.torque`).

* the identity max over unit y of ||Gamma(q, y)||_2 = max over unit w of ||C(q, w)||_2,
  against the model's own C (``robot.C``) at random points of a random 5-joint arm: each
  side reaches the other (the eigenvector of Gamma gives a w, the singular vectors of C a
  y), and Gamma's matrices are symmetric;
* the torque h(q, x) against the model's C(q, x) x, and its largest norm reaching every
  ||C(q, w)||_2 through the pencil's eigenvector;
* the Bernstein norm forms (matrix and vector) against dense sampling (vertices included)
  on boxes of several widths;
* the RR arm against its closed form (1.6445 m2 a1 lc2, below the Frobenius sqrt(3)), by
  both searches;
* random 5-joint R-P-P-P-P arm 4, whose Gram bound of ||C||_F is 26 % above max ||C||_2:
  both searches are proven within 1 % of the certificate's multi-start maximum and above a
  dense sample of the model's C; without the witness, 200 boxes leave the incumbent low
  while the bound still holds (a budget stop keeps the largest live bound);
* the certificate: with the spectral search left out, gamma of the RR arm comes from
  ``coriolis_torque`` (with the torque left out too, from ``coriolis_pencil``, and with
  the pencil left out as well, from ``coriolis_faces``),
  ``robocert check`` confirms it, and edits of a recorded leaf, enclosure value or form,
  or a claim one ulp tighter, make the check fail;
* the inverse of the hyperspherical map, and the split rule (polynomial variables of
  degree 1 never split).
"""

from __future__ import annotations

import numpy as np
import pytest

from robocert.certifier.bounds import BoundContext, BoundOptions, GammaBound
from robocert.certifier.classes import classify
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proven.coriolis import prove_coriolis_gram
from robocert.certifier.proven.enclosures import FORMS
from robocert.certifier.proven.faces import FACE_FORM
from robocert.certifier.proven.pencil import (
    PENCIL_FORM,
    christoffel_pencil,
    pencil_split,
    prove_coriolis_pencil,
    sphere_angles,
)
from robocert.certifier.proven.spectral import ANGLE_HI, spectral_root, sphere_point
from robocert.certifier.proven.torque import (
    TORQUE_FORM,
    coriolis_torque,
    prove_coriolis_torque,
    torque_angles,
    torque_root,
)
from robocert.certifier.proven.trig_poly import trig_structure
from robocert.dynamics import load_robot
from tests.conftest import ROBOTS
from tests.random_serial import robot_from_seed, write_robot
from tests.test_coriolis_spectral import _rr_closed_form, leaf_and_value_forgeries
from tests.test_proof_check import _certify, _check, _copy, _failed, _forge, claim_one_ulp_tighter


@pytest.fixture(scope="module")
def arm4(tmp_path_factory: pytest.TempPathFactory):
    """Random arm 4 (R-P-P-P-P) and its local box W (class BD fails: joint limits)."""
    robot = load_robot(write_robot(robot_from_seed(4), tmp_path_factory.mktemp("arm4")),
                       compiled=False)
    ctx = BoundContext(robot, classify(robot, seed=0), BoundOptions())
    return robot, ctx


def _eig_norms(values: np.ndarray, n: int) -> np.ndarray:
    return np.abs(np.linalg.eigvalsh(values.reshape(-1, n, n))).max(axis=1)


def _vec_norms(values: np.ndarray, n: int) -> np.ndarray:
    return np.linalg.norm(values.reshape(-1, n), axis=1)


#: The two searches over (joints, angles of a unit vector): function, form, its norm on
#: the function's values (rows), the search.
SEARCHES = {
    "pencil": (christoffel_pencil, PENCIL_FORM, _eig_norms, prove_coriolis_pencil,
               spectral_root),
    "torque": (coriolis_torque, TORQUE_FORM, _vec_norms, prove_coriolis_torque, torque_root),
}


def _point(theta: np.ndarray, n: int) -> np.ndarray:
    import casadi as ca
    return np.asarray(ca.DM(sphere_point(ca.DM(theta), n))).ravel()


def test_identity_against_the_model(arm4) -> None:
    robot, ctx = arm4
    n = robot.n
    f, variables = christoffel_pencil(robot)
    rng = np.random.default_rng(3)
    lo, hi = ctx.ws_bd.lower, ctx.ws_bd.upper
    for _ in range(20):
        q = rng.uniform(lo, hi)
        theta = rng.uniform(0, np.pi, n - 1)
        g = np.asarray(f(np.concatenate([q[variables], theta])))
        np.testing.assert_array_equal(g, g.T)
        y = _point(theta, n)
        # Gamma(q, y) = sum_a y_a Gamma_a with Gamma_a[i, b] = c_iba: w^T Gamma x = y^T C(w) x
        w, x = rng.standard_normal(n), rng.standard_normal(n)
        assert w @ g @ x == pytest.approx(y @ robot.C(q, w) @ x, rel=1e-9, abs=1e-12)
        # the top eigenvector v of Gamma: ||C(q, v)||_2 >= |lambda|
        lam, vec = np.linalg.eigh(g)
        k = int(np.argmax(np.abs(lam)))
        assert np.linalg.norm(robot.C(q, vec[:, k]), 2) >= abs(lam[k]) * (1 - 1e-12)
        # a unit w: y the left singular vector of C(q, w) gives ||Gamma(q, y)|| >= ||C||
        w /= np.linalg.norm(w)
        u, s, _ = np.linalg.svd(robot.C(q, w))
        angles = sphere_angles(u[:, 0])
        gy = np.asarray(f(np.concatenate([q[variables], angles])))
        assert np.abs(np.linalg.eigvalsh(gy)).max() >= s[0] * (1 - 1e-12)


def test_torque_identity_against_the_model(arm4) -> None:
    """h(q, phi, theta_2, ...) is C(q, x) x of the model at the unit x of the angles (phi
    = 2 theta_1, the angles of ``torque_angles``), and its largest
    norm reaches every ||C(q, w)||_2: with y the left singular vector of C(q, w) and v
    the top eigenvector of Gamma(q, y), ||C(q, v) v|| >= |v^T Gamma(q, y) v| >= ||C(q, w)||
    (the reverse ||C(q, x) x|| <= ||C(q, x)||_2 holds for every unit x)."""
    robot, ctx = arm4
    n = robot.n
    h, variables = coriolis_torque(robot)
    g, pencil_vars = christoffel_pencil(robot)
    assert variables == pencil_vars
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(ctx.ws_bd.lower, ctx.ws_bd.upper)
        theta = rng.uniform(0, np.pi, n - 1)
        x = _point(theta, n)
        np.testing.assert_allclose(torque_angles(x), theta * ((np.arange(n - 1) == 0) + 1.0),
                                   atol=1e-12)
        value = np.asarray(h(np.concatenate([q[variables], torque_angles(x)]))).ravel()
        np.testing.assert_allclose(value, robot.C(q, x) @ x, rtol=1e-9, atol=1e-12)
        assert np.linalg.norm(value) <= np.linalg.norm(robot.C(q, x), 2) * (1 + 1e-12)
        w = rng.standard_normal(n)
        w /= np.linalg.norm(w)
        u = np.linalg.svd(robot.C(q, w))[0][:, 0]
        lam, vec = np.linalg.eigh(np.asarray(g(np.concatenate([q[variables],
                                                                sphere_angles(u)]))))
        v = vec[:, int(np.argmax(np.abs(lam)))]
        hv = np.asarray(h(np.concatenate([q[variables], torque_angles(v)]))).ravel()
        assert np.linalg.norm(hv) >= np.linalg.norm(robot.C(q, w), 2) * (1 - 1e-12)


def test_sphere_angles_invert_the_map() -> None:
    rng = np.random.default_rng(0)
    for n in (2, 3, 5):
        for _ in range(10):
            y = rng.standard_normal(n)
            theta = sphere_angles(y)
            assert ((theta >= 0) & (theta <= np.pi)).all()
            back = _point(theta, n)
            np.testing.assert_allclose(back, np.sign(y[-1]) * y / np.linalg.norm(y),
                                       atol=1e-12)


@pytest.mark.parametrize("search", sorted(SEARCHES))
@pytest.mark.parametrize("width", [0.1, 0.5, 1.5, 3.2])
def test_norm_form_against_dense_sampling(arm4, width: float, search: str) -> None:
    """Boxes of the pencil (and of the torque C(q, x) x) of arm 4 about random centres
    (angle sides of 3.2 rad take the centred fallback): the bound is above the norm at
    every sample and vertex, and within 5 % of it on the narrow boxes (10 % for the
    torque at 0.5)."""
    robot, ctx = arm4
    build, form, norms, _, root_of = SEARCHES[search]
    f, variables = build(robot)
    root = root_of(ctx.ws_bd.lower, ctx.ws_bd.upper, variables, robot.n)
    bound = FORMS[form].bounder(IntervalFunction(f))
    rng = np.random.default_rng(int(width * 10))
    centre = rng.uniform(root[0], root[1], (12, root[0].size))
    half = 0.5 * width * (root[1] - root[0]) / (root[1] - root[0]).max()
    half[len(variables):] = 0.5 * width
    lo, hi = centre - half, centre + half
    b = bound(lo, hi)
    m = lo.shape[1]
    corners = ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1).astype(float)
    s = np.concatenate([np.broadcast_to(corners, (12,) + corners.shape),
                        rng.uniform(0, 1, (12, 200, m))], axis=1)
    pts = (lo[:, None] + s * (hi - lo)[:, None]).reshape(-1, m)
    values = np.asarray(f.map(pts.shape[0])(pts.T)).T
    sampled = norms(values, robot.n).reshape(12, -1).max(axis=1)
    assert (b >= sampled).all()
    if width <= 0.5:   # the torque is of degree 2 in the angles, the pencil of degree 1
        assert (b <= (1.05 if width < 0.5 or search == "pencil" else 1.1) * sampled).all()


@pytest.mark.parametrize("search", sorted(SEARCHES))
def test_rr_arm_against_its_closed_form(search: str) -> None:
    robot = load_robot(ROBOTS / "rr.toml")
    h = 0.25 * 0.7 * 3.0  # m2 a1 lc2 of examples/robots/rr.toml (kg m^2)
    exact = _rr_closed_form() * h
    res = SEARCHES[search][3](robot, rel_gap=0.005)
    assert res.status == "converged" and res.variables == (1,)
    assert exact <= res.upper <= 1.01 * exact
    assert res.attained <= exact * (1 + 1e-12)


def sampled_gamma(robot, box: tuple[np.ndarray, np.ndarray], count: int = 3000,
                  seed: int = 5) -> float:
    """max ||C(q, w)||_2 of the model over a seeded sample of q in the box and unit w."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(box[0], box[1], (count, robot.n))
    w = rng.standard_normal((count, robot.n))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    return max(np.linalg.norm(robot.C(a, b), 2) for a, b in zip(q, w, strict=True))


@pytest.mark.parametrize("search", sorted(SEARCHES))
def test_arm4_within_one_percent_of_the_maximum(arm4, search: str) -> None:
    robot, ctx = arm4
    prove = SEARCHES[search][3]
    att = GammaBound()._attained(ctx)
    box = (ctx.ws_bd.lower, ctx.ws_bd.upper)
    res = prove(robot, box, witness=(np.array(att["witness"]), np.array(att["qdot"])))
    assert res.status == "converged"
    assert att["attained"] <= res.upper <= 1.01 * att["attained"]
    assert sampled_gamma(robot, box) <= res.upper
    assert prove_coriolis_gram(robot, box).upper > 1.2 * res.upper
    # without the witness, 200 boxes leave the incumbent low; the bound holds all the same
    blind = prove(robot, box, max_boxes=200)
    assert blind.status == "budget" and blind.attained < 0.99 * att["attained"]
    assert blind.upper >= res.upper > att["attained"]


def test_degree_one_offsets_are_never_split(arm4) -> None:
    """Arm 4's pencil is of degree 1 in its four prismatic offsets: their score is 0, the
    angles wider than 2 pi / 3 come first, then the smear of the other angles."""
    robot, ctx = arm4
    f, variables = christoffel_pencil(robot)
    root = spectral_root(ctx.ws_bd.lower, ctx.ws_bd.upper, variables, robot.n)
    split = pencil_split(IntervalFunction(f), trig_structure(f))
    score = split(root[0][None], root[1][None])[0]
    assert (score[:len(variables)] == 0).all() and (score[len(variables):] >= 1e100).all()
    narrow_hi = root[1].copy()
    narrow_hi[len(variables):] = 1.0
    score = split(root[0][None], narrow_hi[None])[0]
    assert (score[:len(variables)] == 0).all() and (score[len(variables):] > 0).all()
    assert root[1][-1] == ANGLE_HI


# ------------------------------------------------------------------------ the certificate
def _certify_without(tmp_path_factory: pytest.TempPathFactory, name: str, *left_out: str):
    """The RR arm certified with the searches ``left_out`` of GammaBound replaced by None."""
    import robocert.certifier.bounds.gamma as gamma_bound

    with pytest.MonkeyPatch.context() as mp:
        for search in left_out:
            mp.setattr(gamma_bound, search, lambda *args, **kwargs: None)
        return _certify(tmp_path_factory.mktemp(name), "rr.toml")


@pytest.fixture(scope="module")
def rr_pencil(tmp_path_factory: pytest.TempPathFactory):
    """The RR arm certified with the spectral and torque searches left out: gamma from the
    pencil."""
    return _certify_without(tmp_path_factory, "rr_pencil", "prove_coriolis_spectral",
                            "prove_coriolis_torque")


@pytest.fixture(scope="module")
def rr_torque(tmp_path_factory: pytest.TempPathFactory):
    """The RR arm certified with the spectral search left out: gamma from the torque."""
    return _certify_without(tmp_path_factory, "rr_torque", "prove_coriolis_spectral")


@pytest.fixture(scope="module")
def rr_faces(tmp_path_factory: pytest.TempPathFactory):
    """The RR arm certified with the spectral, torque and pencil searches left out: gamma
    from the faces of the cube of velocities."""
    return _certify_without(tmp_path_factory, "rr_faces", "prove_coriolis_spectral",
                            "prove_coriolis_torque", "prove_coriolis_pencil")


#: Per certificate: its candidate, the unit vector of its angles, its form, the quantity
#: the check names when the form is forged.
CERTIFICATES = {"rr_pencil": ("coriolis_pencil", "y", PENCIL_FORM, "||Gamma(q, y)||_2"),
                "rr_torque": ("coriolis_torque", "x", TORQUE_FORM, "||C(q, x) x||_2"),
                "rr_faces": ("coriolis_faces", "x", FACE_FORM,
                             "||C(q, x) x||_2 / ||x||^2")}


@pytest.mark.parametrize("cert_name", sorted(CERTIFICATES))
def test_certificate_proof_round_trip_and_forgeries(cert_name, request, tmp_path,
                                                    capsys) -> None:
    cert = request.getfixturevalue(cert_name)
    candidate, unit, form, what = CERTIFICATES[cert_name]
    entry = leaf_and_value_forgeries(cert, tmp_path, capsys, candidate, unit)
    assert entry["covers"]["search"]["form"] == form
    out = _copy(cert, tmp_path / "form")
    _forge(out, proofs=lambda d: d["gamma"]["covers"]["search"].__setitem__(
        "form", "sym_norm_upper_centred"))
    code, text = _check(out, capsys)
    assert code == 1 and f"does not bound {what}" in text, text


@pytest.mark.parametrize("cert_name", sorted(CERTIFICATES))
def test_certificate_claim_one_ulp_tighter_fails(cert_name, request, tmp_path,
                                                 capsys) -> None:
    """The claimed gamma is the largest leaf bound itself: one ulp below it fails."""
    cert = request.getfixturevalue(cert_name)
    code, text = claim_one_ulp_tighter(cert, tmp_path, "gamma", capsys)
    assert code == 1 and _failed("gamma", text), text
    assert "max of the leaf bounds" in text and "is above the claimed bound" in text, text
