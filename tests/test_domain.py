"""Domain-of-validity certificate (Lemmas 5.1-5.2, Theorems 5.1-5.2 of the Gunawardana thesis).

Independent references: the closed forms of section 4.2 in dynamics/rpdr.py (sigma of
eqs. 4.23-4.24, psi_q' of eq. 4.17, det psi_q'), dense sampling of the manifold and of
the box, central finite differences, and the iteration (5.3) itself run against the
closed-form sigma. The seed's printed numbers (section 5.7) come from
robocert/report/seeds.toml; the files of the stage from robocert.pipeline.certify_domain.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from robocert.certifier.domain import (
    DomainBound,
    DomainCertificate,
    DomainSpec,
    certify_domain,
    iterations,
    radii,
    restart_radii,
)
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.dynamics.rpdr import (
    TABLE_4_1,
    rpdr_det_psi_jac,
    rpdr_psi_jac,
    rpdr_sigma_analytic,
    rpdr_type2_points,
)
from robocert.dynamics.sigma import fixed_matrix_iteration, psi_jac_inverse, psibar
from robocert.errors import CertificateError, DomainRefusedError, TaskFileError
from robocert.io import output_dir
from robocert.pipeline.certify_domain import run as certify_run
from robocert.report.domain import report_section, seed_case, seed_consistency
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
RPDR = ROOT / "examples" / "robots" / "rpdr.toml"
TASK = ROOT / "examples" / "tasks" / "rpdr_circle.toml"
LO_DEG = np.array([-30.0, 150.0, 95.0, -151.0])
HI_DEG = np.array([30.0, 210.0, 151.0, -95.0])


@pytest.fixture(scope="module")
def robot():
    return load_robot(RPDR)


@pytest.fixture(scope="module")
def cert(robot) -> DomainCertificate:
    return certify_domain(robot, DomainSpec.from_task(load_task(TASK), robot))


def _manifold_points(lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """Closed-form points of phi = 0 in the box: both branches of eq. 4.23, passive
    angles shifted by 2 pi into the box where possible (an independent covering)."""
    g1, g2 = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    q = np.stack([g1.ravel(), g2.ravel()], axis=1)
    out = []
    for mode in (1, -1):
        qf, ok = rpdr_sigma_analytic(q, mode, TABLE_4_1)
        for k in (2, 3):
            qf[:, k] += np.ceil((lo[k] - qf[:, k]) / (2 * np.pi)) * 2 * np.pi
        out.append(qf[ok & np.all((qf >= lo) & (qf <= hi), axis=1)])
    return np.concatenate(out)


def _inv_norm_closed_form(qf: np.ndarray) -> np.ndarray:
    jac = np.stack([rpdr_psi_jac(x, TABLE_4_1) for x in qf])
    return 1.0 / np.linalg.svd(jac, compute_uv=False)[:, -1]


# ------------------------------------------------------------------------ the numbers
def test_c1_bounds_every_sampled_point_and_is_attained(cert: DomainCertificate) -> None:
    lo, hi = np.radians(LO_DEG), np.radians(HI_DEG)
    pts = _manifold_points(lo, hi, 301)
    assert len(pts) > 40_000
    vals = _inv_norm_closed_form(pts)
    assert vals.max() <= cert.c1.value
    # the maximum sits at the corner q1 = -30, q2 = 210 deg of the actuated range
    assert cert.c1.attained >= vals.max() - 1e-9
    assert np.allclose(np.degrees(cert.c1.witness[:2]), [-30.0, 210.0], atol=1e-6)
    assert _inv_norm_closed_form(cert.c1.witness[None])[0] == pytest.approx(
        cert.c1.attained, rel=1e-9)
    assert cert.c1.proven and cert.c1.upper == cert.c1.value
    assert cert.c1.attained <= cert.c1.value <= cert.c1.attained * 1.01
    # the seed's c1 = 5.7 is the value near the middle of the circle, not the maximum
    assert cert.centre["inv_norm"] == pytest.approx(5.70, abs=0.01)
    assert cert.c1.attained == pytest.approx(8.0787, abs=1e-4)
    # proven by robocert.certifier.proven.prove_c1 at the spec's rel_gap (0.2%): 8.0850
    assert cert.c1.value == pytest.approx(8.0850, abs=2e-3)
    assert cert.c1.gap == pytest.approx((cert.c1.value - cert.c1.attained) / cert.c1.attained,
                                        rel=1e-12)
    assert 0.0 <= cert.c1.gap <= 0.002 and "prove_c1" in cert.c1.method


def test_b_ij_bound_every_sampled_derivative(cert: DomainCertificate) -> None:
    rng = np.random.default_rng(3)
    box = cert.c2_box
    pts = rng.uniform(box.lower, box.upper, (4000, 4))
    corners = np.array([[box.upper[0], box.lower[1], box.lower[2], box.upper[3]],
                        [box.lower[0], box.upper[1], box.upper[2], box.lower[3]]])
    pts = np.vstack([pts, box.lower, box.upper, corners])
    h = 1e-5
    grads = np.zeros((len(pts), 4, 4, 4))
    for k in range(4):
        step = np.zeros(4)
        step[k] = h
        grads[..., k] = np.stack([(rpdr_psi_jac(x + step, TABLE_4_1)
                                   - rpdr_psi_jac(x - step, TABLE_4_1)) / (2 * h) for x in pts])
    b_sampled = np.linalg.norm(grads, axis=-1).max(axis=0)
    assert np.all(b_sampled <= cert.B + 1e-8)
    assert np.allclose(b_sampled, cert.B_attained, atol=5e-3)
    assert np.linalg.norm(b_sampled, 2) <= cert.c2.value
    for c2 in (cert.c2, cert.c2_domain):
        assert c2.proven and c2.upper == c2.value and "prove_b" in c2.method
        assert 0.0 <= c2.gap == pytest.approx((c2.value - c2.attained) / c2.attained, rel=1e-12)
        assert c2.gap <= 1e-3
    # c2 over D' (eq. 5.17-5.18) and over D' grown by r'_0 (the value used)
    assert cert.c2_domain.value == pytest.approx(1.2166, abs=1e-3)
    assert cert.c2.value == pytest.approx(1.2439, abs=1e-3)
    # row 1 agrees with the seed's printed B (0.39, 0.39, 0.43, 0.43) over D'
    assert np.allclose(cert.B_domain[0], [0.3925, 0.3925, 0.4311, 0.4311], atol=1e-3)
    assert np.all(cert.B_domain[2:] == 0.0)
    assert np.all(box.lower < cert.domain.lower) and np.all(box.upper > cert.domain.upper)
    assert box.lower[0] == pytest.approx(cert.domain.lower[0] - cert.r_prime, rel=0.05)


def test_radii_period_and_iterations_follow_the_equations(cert: DomainCertificate) -> None:
    c1, c2, z = cert.c1.value, cert.c2.value, cert.zeta1
    assert cert.r_prime == pytest.approx(z / (c1 * c2), rel=1e-14)          # eq. 5.16
    assert cert.zeta2 == pytest.approx((1 - z) * cert.r_prime, rel=1e-14)   # eq. 5.22
    assert cert.r == pytest.approx(z * (1 - z) / (c1 ** 2 * c2), rel=1e-12)  # eq. 5.19
    assert cert.Ti == cert.Ti_max == pytest.approx(cert.r / 6.0, rel=1e-14)  # eq. 5.23
    assert cert.f_i_min == pytest.approx(1.0 / cert.Ti_max, rel=1e-14)
    # m is the smallest integer with zeta1^m c1 r / (1 - zeta1) <= e (eq. 5.25)
    assert z ** cert.m * c1 * cert.r / (1 - z) <= cert.e
    assert z ** (cert.m - 1) * c1 * cert.r / (1 - z) > cert.e
    # r' grows with the box for the b_ij: the ball B_r'(q'_*) fits in the grown box
    assert cert.c2_box.lower[0] <= cert.domain.lower[0] - cert.r_prime


def test_seed_numbers_checked_against_their_own_equations(cert: DomainCertificate) -> None:
    case = seed_case(cert)
    assert case is not None and case.id == "rpdr_domain_5_7"
    chk = seed_consistency(case)
    assert chk["r_prime_516"] == pytest.approx(0.5 / (5.7 * 1.17))           # 0.0750, not 0.0154
    assert chk["r_prime_if_c1_squared"] == pytest.approx(0.0154, abs=5e-5)
    assert chk["r_519"] == pytest.approx(0.0066, abs=5e-5)
    assert chk["Ti_523"] == pytest.approx(1.1e-3, abs=1e-5)
    assert chk["f_i_523"] == pytest.approx(6.0 / 0.0066, rel=1e-12)         # 909 Hz, printed 910
    assert chk["m_bound_524"] == pytest.approx(7.23, abs=5e-3) and chk["m_524"] == 8
    assert chk["B_norm"] == pytest.approx(1.17, abs=5e-3)
    assert radii(2.0, 0.5, 0.5) == pytest.approx((0.5, 0.25, 0.125))
    assert iterations(1.0, 1.0, 0.5, 1.0) == (1, pytest.approx(1.0))
    # constant psi_q' (c2 = 0): every radius is infinite and one step of eq. 5.3 is exact
    assert radii(2.0, 0.0, 0.5) == (math.inf, math.inf, math.inf)
    assert iterations(2.0, math.inf, 0.5, 1e-3) == (1, -math.inf)


# ---------------------------------------------------------------- the guarantee itself
def _stars(n: int, seed: int) -> np.ndarray:
    lo, hi = np.radians(LO_DEG), np.radians(HI_DEG)
    rng = np.random.default_rng(seed)
    qf, ok = rpdr_sigma_analytic(rng.uniform(lo[:2], hi[:2], (20 * n, 2)), -1, TABLE_4_1)
    return qf[ok & np.all((qf >= lo) & (qf <= hi), axis=1)][:n]


def _run_iteration(robot, star: np.ndarray, q: np.ndarray, m: int):
    res = fixed_matrix_iteration(robot, q, star, m)
    true, ok = rpdr_sigma_analytic(q, -1, TABLE_4_1)
    true[2:] = star[2:] + (true[2:] - star[2:] + np.pi) % (2 * np.pi) - np.pi
    estimate = (0.5 ** m / 0.5) * np.linalg.norm(
        psi_jac_inverse(robot, star) @ psibar(robot, star, q))                # eq. 5.4
    return bool(ok), np.linalg.norm(res.q_full - true), estimate, true


def test_iteration_converges_inside_the_ball(robot, cert: DomainCertificate) -> None:
    """Random q'_* on the manifold in D', random q in B_r(q_*) (half on its sphere):
    m steps of eq. 5.3 from q'_* satisfy eq. 5.4 and reach e; sigma(q) is in B_r'(q'_*)."""
    rng = np.random.default_rng(11)
    stars = np.vstack([_stars(150, 5), cert.c1.witness])
    assert cert.zeta1 == 0.5
    for k, star in enumerate(stars):
        u = rng.normal(size=2)
        q = star[:2] + cert.r * (1.0 if k % 2 else rng.uniform()) * u / np.linalg.norm(u)
        ok, err, estimate, true = _run_iteration(robot, star, q, cert.m)
        assert ok
        assert err <= estimate + 1e-14
        assert estimate <= cert.e
        assert np.linalg.norm(true - star) <= cert.r_prime


def test_contraction_condition_of_lemma_5_2_holds_on_the_ball(robot,
                                                              cert: DomainCertificate) -> None:
    """||psi_q'(q'_*)^-1 (psi_q'(q') - psi_q'(q'_*))|| <= zeta1 on B_r'(q'_*), including
    balls around the witness corner that leave D'."""
    rng = np.random.default_rng(2)
    worst = 0.0
    for star in np.vstack([_stars(40, 9), cert.c1.witness]):
        inv = np.linalg.inv(rpdr_psi_jac(star, TABLE_4_1))
        for _ in range(50):
            u = rng.normal(size=4)
            qp = star + cert.r_prime * u / np.linalg.norm(u)
            diff = rpdr_psi_jac(qp, TABLE_4_1) - rpdr_psi_jac(star, TABLE_4_1)
            worst = max(worst, float(np.linalg.norm(inv @ diff, 2)))
    assert worst <= cert.zeta1


def test_outside_the_ball_the_guarantee_is_lost(robot, cert: DomainCertificate) -> None:
    """Far outside B_r(q_*) the m iterations no longer reach e (100 r), and at 200 r
    even the error estimate (5.4), proven only inside the ball, fails at some points.
    Close outside (3 r) it still works: Theorem 5.2 is sufficient, not necessary."""
    rng = np.random.default_rng(4)
    stars = _stars(120, 21)
    results = {}
    for factor in (3.0, 100.0, 200.0):
        errs, ests = [], []
        for star in stars:
            u = rng.normal(size=2)
            q = star[:2] + factor * cert.r * u / np.linalg.norm(u)
            ok, err, est, _ = _run_iteration(robot, star, q, cert.m)
            if ok:
                errs.append(err)
                ests.append(est)
        results[factor] = (np.array(errs), np.array(ests))
    errs, _ = results[3.0]
    assert errs.max() <= cert.e
    errs, _ = results[100.0]
    assert (errs > cert.e).mean() > 0.05
    errs, ests = results[200.0]
    assert (errs > ests).any()


def test_restart_radii_closed_form_and_limits() -> None:
    # c1 = 2, c2 = 1, zeta1 = 0.5, e = 0.01: c1* = 2 / 0.98, r'* = 0.245,
    # r* = (0.5 * 0.245 - 1.5 * 0.01) / c1* = 0.052675, m* >= ln(0.01 / 0.245) / ln 0.5
    rs = restart_radii(2.0, 1.0, 0.5, 0.01, r0=1.0, qdot_max=2.0)
    assert rs["valid"] and rs["c1"] == pytest.approx(2.0408163265306123, rel=1e-14)
    assert rs["r_prime"] == pytest.approx(0.245, rel=1e-14)
    assert rs["r"] == pytest.approx(0.052675, rel=1e-14)
    assert rs["m_bound"] == pytest.approx(4.61470984, rel=1e-8) and rs["m"] == 5
    assert rs["Ti_max"] == pytest.approx(0.052675 / 2.0, rel=1e-14)
    assert restart_radii(2.0, 1.0, 0.5, 0.6, 1.0, 2.0) == {
        "valid": False, "reason": "c1 c2 e = 1.2 >= 1"}
    assert re.match(r"\(1 \+ zeta1\) e = 0\.15 rad is not below \(1 - zeta1\) r'\* = 0\.1 ",
                    restart_radii(2.0, 1.0, 0.5, 0.1, 1.0, 2.0)["reason"])
    assert re.match(r"r'\* \+ e = 0\.275 rad exceeds 0\.2 rad, the growth of the box of c2",
                    restart_radii(2.0, 1.0, 0.5, 0.05, 0.2, 2.0)["reason"])
    flat = restart_radii(2.0, 0.0, 0.5, 0.01, 0.0, Ti=1e-3)       # psi_q' constant
    assert flat["valid"] and flat["r"] == math.inf and flat["m"] == 1


def test_restarted_iteration_converges(robot, cert: DomainCertificate) -> None:
    """A real-time initiation: the start is the previous iterate, its passive joints up to
    e off sigma(q_prev) (so off the manifold); q moves by r* (half on the sphere): m*
    steps of eq. 5.3 with the matrix at that start still reach e."""
    rs = cert.restart
    assert rs["valid"] and rs["r"] < cert.r and rs["m"] >= 1
    assert cert.to_dict()["restart"] == rs
    rng = np.random.default_rng(17)
    worst = 0.0
    for k, exact in enumerate(np.vstack([_stars(150, 6), cert.c1.witness])):
        start = exact.copy()
        v = rng.normal(size=2)
        start[2:] += cert.e * v / np.linalg.norm(v)
        u = rng.normal(size=2)
        q = exact[:2] + rs["r"] * (1.0 if k % 2 else rng.uniform()) * u / np.linalg.norm(u)
        res = fixed_matrix_iteration(robot, q, start, rs["m"])
        true, ok = rpdr_sigma_analytic(q, -1, TABLE_4_1)
        true[2:] = exact[2:] + (true[2:] - exact[2:] + np.pi) % (2 * np.pi) - np.pi
        assert ok
        worst = max(worst, float(np.linalg.norm(res.q_full - true)))
    assert worst <= cert.e


# ----------------------------------------------------------------------- refusals
def test_refuses_a_box_with_a_singular_configuration(robot) -> None:
    """A box around a type-2 singularity (elbows coincide, section 4.3), offset so that
    the singular point is not a grid point of the covering."""
    t2 = rpdr_type2_points(TABLE_4_1)[0]
    c = np.array([t2[0], t2[1], math.radians(30.0), t2[0] + math.radians(30.0) - t2[1]])
    lo = c - np.radians([2.1, 3.3, 5.7, 4.4])
    hi = c + np.radians([3.4, 2.2, 4.9, 6.1])
    with pytest.raises(DomainRefusedError, match="singular configuration of the constraint") \
            as info:
        certify_domain(robot, DomainSpec(lo, hi, e=5e-4, qdot_max=6.0, prove=False))
    w = info.value.witness
    assert abs(rpdr_det_psi_jac(w, TABLE_4_1)) < 1e-8
    assert np.all(w >= lo) and np.all(w <= hi)
    assert np.linalg.norm(robot.phi(w)) < 1e-8


def test_refuses_a_box_without_the_manifold(robot) -> None:
    lo, hi = np.radians([-30.0, 150.0, -20.0, -20.0]), np.radians([30.0, 210.0, -10.0, -10.0])
    with pytest.raises(DomainRefusedError, match=r"no point of the constraint manifold.*"
                                                 r"\|\|phi\|\| = 0\.67") as info:
        certify_domain(robot, DomainSpec(lo, hi, e=5e-4, qdot_max=6.0))
    assert np.all(info.value.witness >= lo) and np.all(info.value.witness <= hi)


def test_same_spec_same_certificate_and_unproven_mode(robot) -> None:
    spec = DomainSpec(np.radians(LO_DEG), np.radians(HI_DEG), e=5e-4, Ti=1e-3, prove=False)
    a, b = certify_domain(robot, spec), certify_domain(robot, spec)
    assert a.c1.attained == b.c1.attained and np.array_equal(a.c1.witness, b.c1.witness)
    assert not a.c1.proven and a.c1.value == a.c1.attained and a.c1.upper is None
    assert not a.c2.proven and a.c2.value == a.c2.attained
    assert a.given == "Ti" and a.Ti == 1e-3
    assert a.qdot_max == pytest.approx(a.r / 1e-3)
    assert any("not proven" in note for note in a.notes)
    assert a.proven is False and a.to_dict()["proven"] is False
    assert isinstance(a.c1, DomainBound)
    assert "Status: **NOT proven**" in report_section(a)


def _certify_files(robot, out: Path, overrides: tuple[str, ...] = ()) -> dict:
    """The certify stage on the circle task: certificate.json, report.md, PNG in ``out``."""
    with output_dir(out) as stage:
        return certify_run(robot, load_task(TASK, overrides), stage)


def test_stage_warns_when_not_proven(tmp_path: Path, capsys, robot,
                                     cert: DomainCertificate) -> None:
    assert cert.proven is True and cert.to_dict()["proven"] is True
    assert "Status: **proven**" in report_section(cert)
    out = tmp_path / "out"
    _certify_files(robot, out, ("domain.prove=false",))
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert re.fullmatch(r"robocert: warning: .*rpdr_circle\.toml: c1 and c2 not proven; "
                        r"certificate\.json has proven = false .*\n", err)
    data = json.loads((out / "certificate.json").read_text())
    assert data["proven"] is False and data["c1"]["proven"] is False
    assert "Status: **NOT proven**" in (out / "report.md").read_text()


# ------------------------------------------------------------------ task validation
def _task(tmp_path: Path, body: str, overrides: tuple[str, ...] = ()):
    path = tmp_path / "task.toml"
    path.write_text(f'robot = "{RPDR}"\n\n[domain]\n{body}\n')
    return load_task(path, overrides)


_GOOD = ("lower = [-30, 150, 95, -151]\nupper = [30, 210, 151, -95]\n"
         "e = 0.0005\nqdot_max = 6.0\n")


@pytest.mark.parametrize(("body", "message"), [
    (_GOOD + "foo = 1", r"field 'foo': unknown key"),
    (_GOOD + 'zeta1 = "half"', r"field 'zeta1': expected a number, got str"),
    (_GOOD + "zeta1 = 1.5", r"field 'zeta1': must satisfy 0 < zeta1 < 1"),
    (_GOOD + "Ti = 0.001", r"field 'Ti': give either qdot_max or Ti, not both"),
    (_GOOD.replace("qdot_max = 6.0", ""), r"field 'qdot_max': missing: give qdot_max"),
    (_GOOD.replace("qdot_max = 6.0", "qdot_max = 0"), r"field 'qdot_max': must be > 0"),
    (_GOOD.replace("e = 0.0005", "e = -1"), r"field 'e': must be > 0"),
    (_GOOD.replace("e = 0.0005", ""), r"field 'e': missing required field"),
    (_GOOD.replace("upper = [30,", "upper = [-40,"),
     r"field 'upper': entry 1: lower -30 >= upper -40"),
    (_GOOD.replace("lower = [-30, 150, 95, -151]", "lower = [-30, 150, 95]"),
     r"field 'lower': expected 4 numbers, got 3"),
    (_GOOD.replace("lower = [-30,", 'lower = ["a",'), r"field 'lower': expected numbers"),
    (_GOOD + 'prove = "yes"', r"field 'prove': expected true or false"),
    (_GOOD + "starts = 0", r"field 'starts': must be >= 1"),
    (_GOOD + "gap = 2", r"field 'gap': must be < 1"),
])
def test_domain_section_validation(tmp_path: Path, robot, body: str, message: str) -> None:
    with pytest.raises(TaskFileError, match=r"task\.toml: \[domain\]: " + message):
        DomainSpec.from_task(_task(tmp_path, body), robot)


def test_override_errors_name_set(tmp_path: Path, robot) -> None:
    with pytest.raises(TaskFileError, match=r"^--set: \[domain\]: field 'Ti': give either"):
        DomainSpec.from_task(_task(tmp_path, _GOOD, ("domain.Ti=0.001",)), robot)
    with pytest.raises(TaskFileError, match=r"^--set: \[domain\]: field 'zeta1': expected a "):
        DomainSpec.from_task(_task(tmp_path, _GOOD, ("domain.zeta1=[1]",)), robot)
    spec = DomainSpec.from_task(_task(tmp_path, _GOOD, ("domain.qdot_max=3",)), robot)
    assert spec.qdot_max == 3.0
    assert np.allclose(spec.lower, np.radians(LO_DEG))


def test_robot_file_without_domain_section(robot) -> None:
    with pytest.raises(TaskFileError, match=r"rpdr\.toml: \[domain\]: field 'lower': missing "
                                            r"\[domain\] section"):
        DomainSpec.from_task(load_task(RPDR), robot)


def test_spec_api_validation() -> None:
    lo, hi = np.radians(LO_DEG), np.radians(HI_DEG)
    with pytest.raises(TaskFileError, match=r"DomainSpec: field 'Ti': give either"):
        DomainSpec(lo, hi, e=1e-3, qdot_max=1.0, Ti=1e-3)
    with pytest.raises(TaskFileError, match=r"field 'upper': entry 2: lower"):
        DomainSpec(lo, np.where(np.arange(4) == 1, lo, hi), e=1e-3, Ti=1e-3)


# ------------------------------------------------------------------------------ CLI
@pytest.mark.parametrize(("sets", "message"), [
    (["domain.Ti=0.001"], r"^--set: \[domain\]: field 'Ti': give either qdot_max or Ti"),
    (["domain.zeta1=\"half\""], r"^--set: \[domain\]: field 'zeta1': expected a number, got str"),
    (["domain.lower=[40, 150, 95, -151]"],
     r"\[domain\]: field 'upper': entry 1: lower 40 >= upper 30"),
    (["domain.colour=1"], r"^--set: \[domain\]: field 'colour': unknown key"),
    (["domain.upper=[30, 210]"], r"^--set: \[domain\]: field 'upper': expected 4 numbers, got 2"),
])
def test_cli_bad_domain_exit_code_2_one_line(tmp_path: Path, capsys, sets: list[str],
                                             message: str) -> None:
    out = tmp_path / "out"
    code = main(["certify", str(TASK), "--out", str(out),
                 *[a for s in sets for a in ("--set", s)]])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("robocert: error: ")
    assert re.search(message, err.removeprefix("robocert: error: "))
    assert not out.exists()


def test_stage_writes_certificate_report_and_png(tmp_path: Path, robot,
                                                 cert: DomainCertificate) -> None:
    out = tmp_path / "out"
    returned = _certify_files(robot, out)
    data = json.loads((out / "certificate.json").read_text())
    assert returned == data
    assert data["kind"] == "parallel"
    for key in ("domain", "c1", "c2", "zeta1", "zeta2", "r_prime", "r", "qdot_max",
                "Ti_max", "f_i_min", "e", "m"):
        assert key in data
    assert set(data["domain"]) >= {"lower", "upper"}
    assert set(data["c1"]) >= {"value", "attained", "witness", "proven", "upper", "status",
                               "gap", "method"}
    assert {"gap", "method", "upper"} <= set(data["c2"])
    assert set(data["c2"]) >= {"value", "B", "proven"}
    assert data["c1"]["value"] == pytest.approx(cert.c1.value, rel=1e-12)
    assert data["m"] == cert.m
    assert data["task"].endswith("rpdr_circle.toml")
    assert set(data["source"]) >= {"robot_file", "robot_sha256", "sections"}
    report = (out / "report.md").read_text()
    assert report.startswith("# Certificate: Rice Planar Delta Robot\n\nTask: ")
    assert "| 2 | c1 = max ||psi_q'^-1|| on phi = 0 | 5.7 |" in report
    assert "Certificate computed in" in report
    assert (out / "domain_manifold.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the file holds the certificate: read back, it writes the same content
    back = DomainCertificate.from_dict(data)
    skip = ("task", "source", "digest")
    assert back.to_dict() == {k: v for k, v in data.items() if k not in skip}
    assert back.c1.value == cert.c1.value and back.B.shape == (4, 4)


# ------------------------------------------------------------------- result object
def test_to_dict_from_dict_round_trip(cert: DomainCertificate) -> None:
    d = cert.to_dict()
    back = DomainCertificate.from_dict(d)
    assert back == cert and back.to_dict() == d
    assert json.loads(json.dumps(d)) == d                      # JSON-ready as it stands
    assert np.array_equal(back.B, cert.B) and np.array_equal(back.c1.witness, cert.c1.witness)
    assert np.array_equal(back.revolute, [True] * 4)
    assert back.m == cert.m and isinstance(back.m, int) and back.restart == cert.restart
    assert back.proven is cert.proven and back.Ti == cert.Ti
    # a constant psi_q' (c2 = 0): infinite radii are written as null and read back as inf
    flat = dataclasses.replace(cert, r_prime=math.inf, zeta2=math.inf, r=math.inf,
                               qdot_max=6.0, Ti_max=math.inf, f_i_min=0.0, m=1,
                               m_bound=-math.inf)
    fd = flat.to_dict()
    assert fd["r"] is None and fd["m_bound"] is None and fd["e_over_r_prime"] == 0.0
    again = DomainCertificate.from_dict(fd)
    assert again.r == math.inf and again.m_bound == -math.inf and again == flat


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.pop("r"), r"field 'r': missing"),
    (lambda d: d["c1"].pop("proven"), r"field 'c1\.proven': missing"),
    (lambda d: d.update(m=7.0), r"field 'm': expected int, got float"),
    (lambda d: d["c2"]["on_domain"].update(B="x"), r"field 'c2\.on_domain\.B': expected a list"),
    (lambda d: d["domain"].update(lower=[1.0, "a"]), r"field 'domain\.lower': expected a list"),
    (lambda d: d.update(kind="serial"), r"field 'kind': expected 'parallel'"),
    (lambda d: d.update(zeta1=True), r"field 'zeta1': expected a number, got bool"),
])
def test_from_dict_names_the_bad_field(cert: DomainCertificate, edit, message: str) -> None:
    d = cert.to_dict()
    edit(d)
    with pytest.raises(CertificateError, match=r"^domain certificate: " + message):
        DomainCertificate.from_dict(d)


def test_spec_from_python_without_a_task(robot) -> None:
    """Keyword arguments in radians give the same spec as the task file in degrees."""
    spec = DomainSpec(lower=np.radians(LO_DEG), upper=np.radians(HI_DEG), e=5e-4,
                      qdot_max=6.0)
    from_task = DomainSpec.from_task(load_task(TASK), robot)
    assert np.allclose(spec.lower, from_task.lower, rtol=0, atol=1e-15)
    assert np.allclose(spec.upper, from_task.upper, rtol=0, atol=1e-15)
    assert (spec.e, spec.zeta1, spec.qdot_max, spec.Ti) == (from_task.e, from_task.zeta1,
                                                             from_task.qdot_max, from_task.Ti)
    reader = load_task(TASK).reader("domain")
    assert DomainSpec.from_reader(reader, robot, "x.toml").source == "x.toml"


# --------------------------------------------------------------------------- report
_SEED_NUMBERS = ("5.7", "1.17", "0.0154", "0.0066", "1.1", "910", "7.23", "0.39", "0.40",
                 "1.168", "0.0750", "0.00658", "909.1")


def _has_number(text: str, number: str) -> bool:
    return re.search(r"(?<![\d.])" + re.escape(number) + r"(?![\d])", text) is not None


def test_report_of_the_seed_case_compares_with_the_seed(cert: DomainCertificate) -> None:
    text = report_section(cert, "domain_manifold.png")
    assert "| step | quantity | seed (section 5.7) | ours, used | ours, attained |" in text
    for row in ("| 1 | D' (deg / m) | same box |", "| 4 | r' (eq. 5.16), rad | 0.0154 |",
                "| 4 | r (eq. 5.19), rad | 0.0066 |", "| 5 | Ti_max = r / ||qdot||max, ms | 1.1 |",
                "| 5 | f_i >= 1 / Ti_max, Hz | 910 |", "| 5 | m (eq. 5.24) | 8 (7.23) |",
                "| 3 | c2 = ||B||, b_ij over D' (eqs. 5.17-5.18) | 1.17 |"):
        assert row in text
    assert all(_has_number(text, n) for n in _SEED_NUMBERS)
    # the seed's own numbers through eqs. 5.16, 5.19, 5.23, 5.24, recomputed here
    assert f"eq. 5.16 with the printed c1, c2 = {0.5 / (5.7 * 1.17):.4f} rad" in text
    assert f"zeta1 / c1^2 = {0.5 / 5.7 ** 2:.4f} rad" in text
    assert f"eq. 5.19 with the printed c1, c2 = {0.25 / (5.7 ** 2 * 1.17):.5f} rad" in text
    assert f"printed r / 6 rad/s = {1e3 * 0.0066 / 6:.3f} ms" in text
    bound = math.log(5e-4 * 0.5 / (5.7 * 0.0066)) / math.log(0.5)
    assert f"eq. 5.24 with the printed c1, r = {bound:.2f}" in text
    assert "Theorem 5.2 does NOT cover it" in text
    assert f"covers ||qdot|| <= {cert.r / 1e-3:.2f} rad/s" in text
    assert "near 1e-6 rad even at Ti = 10 ms" in text
    assert f"||psi_q'^-1|| there = {cert.centre['inv_norm']:.4f}" in text


def test_report_of_another_box_has_no_seed_numbers(robot) -> None:
    lo = np.radians(LO_DEG + [10.0, 0.0, 0.0, 0.0])             # q1 >= -20 deg
    other = certify_domain(robot, DomainSpec(lo, np.radians(HI_DEG), e=5e-4, qdot_max=6.0,
                                             prove=False))
    assert seed_case(other) is None
    text = report_section(other)
    assert "| step | quantity | ours, used | ours, attained |" in text
    assert "seed" not in text.lower()
    for n in ("5.7", "1.17", "0.0154", "0.0066", "910", "7.23", "0.0750", "0.00658"):
        assert not _has_number(text, n), n
    assert _has_number(text, "-20")
