"""Checkable proofs of a domain certificate (closed chain, the RPDR of rpdr_circle.toml).

* ``robocert run`` of a task with ``require_checked = true`` in [plan] certifies, checks
  and plans; ``robocert check`` confirms c1, c2, c2 over D' and the derived radii; the
  searches that record their covers give bitwise the numbers of prove_c1 and prove_b;
* the recorded c1 cover is checked against independent references: its leaves' exact
  rational volumes add up to D', every point of a dense covering of the manifold
  (Newton solves) lies in a leaf that is not discarded and whose bound is at least
  ||psi_q'^{-1}|| there;
* a forged proof (digests and manifest recomputed) fails the bound it belongs to: a leaf
  moved one ulp inward or dropped, a recorded value changed by one ulp, a kept leaf
  recorded as discarded, an entry of B or the claimed c1 one ulp tighter, a derived
  number changed;
* a certificate of an actuated cover (the RPDR on 2 x 2 deg of the shoulders) is
  confirmed, with and without cells dropped because their branch leaves D'_p; its
  recorded leaves hold every point of the manifold in D' that a full covering finds,
  with bounds above the values there; a forgery fails the bounds it belongs to: a cell,
  a sub-box of the exclusion or a leaf moved one ulp inward or dropped, a recorded value
  or Krawczyk margin changed one ulp, a rule relabelled, a kept leaf recorded as
  dropped, an enclosure P shrunk, the growth of c2 changed;
* ``require_checked`` in [plan] and [simulate] refuses an unchecked certificate with a
  message naming the task file, the section and the key; a bad value is refused.
"""

from __future__ import annotations

import json
import re
import shutil
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from robocert import stages
from robocert.certifier.actuated_b import gradient_norms
from robocert.certifier.branch_exclusion import RULES
from robocert.certifier.branch_inverse import PsiEnclosure
from robocert.certifier.domain import B_REL_GAP, FEASIBLE_TOL, DomainCertificate, DomainSpec
from robocert.certifier.manifold import inverse_norms, sample_manifold
from robocert.certifier.proof_record import read_proofs
from robocert.certifier.proven import prove_b, prove_c1
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.errors import CertificateError, TaskFileError
from robocert.pipeline.check import require_checked
from robocert.tasks import load_task
from tests.test_proof_check import _check, _failed, _forge

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "tasks" / "rpdr_circle.toml"


def _task(folder: Path, plan_key: str = "", simulate: bool = False, sim_key: str = "",
          domain: str = "") -> Path:
    """rpdr_circle.toml with its robot path made absolute, ``plan_key`` / ``sim_key``
    lines added to [plan] / [simulate] (the latter kept only with ``simulate``),
    ``domain`` lines replacing the [domain] box, and a coarser toppra grid (200 points)."""
    text = EXAMPLE.read_text().replace('robot = "../robots/rpdr.toml"',
                                       f'robot = "{EXAMPLE.parents[1] / "robots" / "rpdr.toml"}"')
    head, sim = text.split("\n[simulate]\n")
    if domain:
        head = re.sub(r"lower = \[.*\]\nupper = \[.*\]\n", domain, head)
    head = head.replace("\n[plan]\n", f"\n[plan]\n{plan_key}\ngridpoints = 200\n")
    head = head.replace("\ngridpoints = 1000\n", "\n")
    body = head + (f"\n[simulate]\n{sim_key}\n{sim}" if simulate else "")
    path = folder / "task.toml"
    path.write_text(body)
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``robocert run`` of the RPDR circle with ``require_checked = true`` in [plan]."""
    folder = tmp_path_factory.mktemp("rpdr")
    task = _task(folder, "require_checked = true")
    assert main(["run", str(task), "--out", str(folder / "out")]) == 0
    return folder / "out"


def _copy(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def test_run_with_the_key_checks_and_plans(run_dir: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert (run_dir / "plan.json").is_file() and (run_dir / "proofs.npz").is_file()
    code, text = _check(run_dir, capsys)
    assert code == 0, text
    for name in ("c1", "c2", "c2_domain", "radii"):
        assert re.search(rf"^  {name} +confirmed ", text, re.M), text
    assert "4 confirmed, 0 failed" in text
    # the proofs are of the certificate's own numbers
    cert = json.loads((run_dir / "certificate.json").read_text())
    proofs = read_proofs(run_dir)
    assert proofs["c1"][1] == cert["c1"]["value"] == cert["c1"]["upper"]
    assert proofs["c2"][1] == cert["c2"]["value"]
    assert proofs["c2_domain"][1] == cert["c2"]["on_domain"]["value"]


def _volume(a: np.ndarray, b: np.ndarray) -> Fraction:
    """The exact volume of the box [a, b]."""
    out = Fraction(1)
    for x, y in zip(a, b, strict=True):
        out *= Fraction(float(y)) - Fraction(float(x))
    return out


def test_c1_cover_against_exact_volumes_and_the_manifold(run_dir: Path) -> None:
    robot = load_robot(EXAMPLE.parents[1] / "robots" / "rpdr.toml")
    cert = json.loads((run_dir / "certificate.json").read_text())
    rec = read_proofs(run_dir)["c1"][0].covers["search"]
    c = rec.cover
    lo, hi = np.array(cert["domain"]["lower"]), np.array(cert["domain"]["upper"])
    assert np.array_equal(c.root_lo, lo) and np.array_equal(c.root_hi, hi)
    assert (c.lo >= lo).all() and (c.hi <= hi).all() and (c.lo <= c.hi).all()

    assert sum(_volume(a, b) for a, b in zip(c.lo, c.hi, strict=True)) == _volume(lo, hi)
    excluded = c.bound == -np.inf
    assert 0 < excluded.sum() < c.bound.size
    # every manifold point of D' lies in a kept leaf whose bound holds there
    sample = sample_manifold(robot, lo, hi, n_grid=21)
    assert len(sample.points) > 250
    inv = inverse_norms(robot, sample.points)
    inside = ((sample.points[:, None, :] >= c.lo[None]) &
              (sample.points[:, None, :] <= c.hi[None])).all(axis=2)
    assert inside.any(axis=1).all()
    assert not (inside & excluded[None]).any()
    kept_bound = np.where(inside, c.bound[None], np.inf).min(axis=1)
    assert (inv <= kept_bound).all() and inv.max() <= cert["c1"]["value"]


def _ulp_in(arr: np.ndarray, k: int, column: int) -> None:
    """Move the lower end of leaf ``k`` in ``column`` one ulp into the leaf."""
    arr[k, column] = np.nextafter(arr[k, column], np.inf)


def _drop(data: dict[str, np.ndarray], prefix: str, k: int) -> None:
    for part in ("lo", "hi", "bound"):
        data[f"{prefix}.{part}"] = np.delete(data[f"{prefix}.{part}"], k, axis=0)


def _one_ulp(arr: np.ndarray, k: int, target: float) -> None:
    arr[k] = np.nextafter(arr[k], target)


def _leaves(data: dict[str, np.ndarray]) -> None:
    """A c1 leaf one ulp smaller, a b_11 leaf of c2 dropped, a recorded b_22 value of
    c2_domain one ulp larger."""
    _ulp_in(data["c1.search.lo"], 5, 0)
    _drop(data, "c2.b_1_1", 3)
    _one_ulp(data["c2_domain.b_2_2.bound"], 0, np.inf)


def _kept_as_excluded(data: dict[str, np.ndarray]) -> None:
    """A c1 leaf bounded by its enclosure recorded as holding no manifold point."""
    k = int(np.flatnonzero(np.isfinite(data["c1.search.bound"]))[0])
    data["c1.search.bound"][k] = -np.inf


def _largest_value(data: dict[str, np.ndarray]) -> None:
    """The largest recorded c1 value (the claim) one ulp smaller."""
    _one_ulp(data["c1.search.bound"], int(np.argmax(data["c1.search.bound"])), 0.0)


def _smaller_b11(cert: dict) -> None:
    cert["c2"]["B"][0][0] = float(np.nextafter(cert["c2"]["B"][0][0], 0.0))


#: name: (arrays edit, proofs.json edit, certificate.json edit, {FAILED bound: message})
FORGERIES = {
    "leaves": (
        _leaves, lambda d: d["c2"]["covers"]["b_1_1"].update(
            leaves=d["c2"]["covers"]["b_1_1"]["leaves"] - 1),
        lambda d: d.update(r=float(np.nextafter(d["r"], 0.0))),
        {"c1": r"c1: the leaves do not tile D': .*\(a hole in the cover\)",
         "c2": r"c2: b_1_1: the leaves do not tile the box of c2: .*hole",
         "c2_domain": r"c2_domain: b_2_2: leaf 0 \(q2 in .*\): recorded enclosure value "
                      r"\S+, re-evaluated",
         "radii": r"radii: r computed again from c1 = \S+, c2 = \S+ is \S+, the certificate "
                  r"states"}),
    "tests": (
        _kept_as_excluded, None, _smaller_b11,
        {"c1": r"c1: leaf \d+ \(.*\) is recorded as holding no point of the manifold, but "
               r"the enclosure of phi contains 0 there",
         "c2": r"c2: b_1_1: leaf \d+ \(.*\): enclosure \S+ of the squared norm gives "
               r"b_ij >= \S+, above the certificate's"}),
    "value": (
        _largest_value, None, None,
        {"c1": r"c1: leaf \d+ \(.*\): recorded enclosure value \S+, re-evaluated \S+"}),
}


@pytest.mark.parametrize("what", sorted(FORGERIES))
def test_forged_proof_fails_its_bound(run_dir: Path, tmp_path: Path, what: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    arrays, proofs, certificate, failures = FORGERIES[what]
    out = _copy(run_dir, tmp_path / what)
    _forge(out, arrays=arrays, proofs=proofs, certificate=certificate)
    code, text = _check(out, capsys)
    assert code == 1, text
    for name, message in failures.items():
        assert _failed(name, text), text
        assert re.search(message, text), (message, text)
    for name in sorted({"c1", "c2", "c2_domain", "radii"} - set(failures)):
        assert re.search(rf"^  {name} +confirmed ", text, re.M), text


def _fail_c1(run_dir: Path, out: Path) -> float:
    """Copy ``run_dir`` to ``out`` with the claimed c1 one ulp tighter (certificate and
    proof agreeing); returns that claim."""
    tight = float(np.nextafter(json.loads((run_dir / "certificate.json").read_text())
                               ["c1"]["value"], 0.0))
    _copy(run_dir, out)
    _forge(out, proofs=lambda d: d["c1"].update(claimed=tight, value=tight),
           certificate=lambda d: d["c1"].update(value=tight, upper=tight))
    return tight


def test_claimed_c1_one_ulp_tighter_is_refused(run_dir: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tight"
    tight = _fail_c1(run_dir, out)
    code, text = _check(out, capsys)
    assert code == 1 and _failed("c1", text) and _failed("radii", text), text
    assert re.search(r"c1: leaf \d+ \(.*\): enclosure \S+ exceeds the claimed bound "
                     + re.escape(repr(tight)), text), text
    # the task key refuses it in [plan] and [simulate], naming the file, section and key
    task = _task(tmp_path, "require_checked = true", simulate=True,
                 sim_key="require_checked = true")
    where = re.escape(f"{task}: [plan]: field 'require_checked' = true")
    with pytest.raises(CertificateError, match=rf"not checked \({where}\): c1 failed: c1: "):
        stages.plan(load_task(task), out)
    where = re.escape(f"{task}: [simulate]: field 'require_checked' = true")
    with pytest.raises(CertificateError, match=rf"not checked \({where}\): c1 failed"):
        stages.simulate(load_task(task), out)
    capsys.readouterr()
    assert main(["plan", str(task), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[plan]: field 'require_checked' = true" in err, err
    assert not (out / "simulation.json").exists()


@pytest.mark.parametrize(("line", "message"), [
    ('require_checked = "yes"', r"\[plan\]: field 'require_checked': expected true or false"),
    ("require_check = true", r"\[plan\]: field 'require_check': unknown key \(allowed: .*"
                             r"require_checked"),
])
def test_task_key_validation(run_dir: Path, tmp_path: Path, line: str, message: str) -> None:
    task = _task(tmp_path, line)
    with pytest.raises(TaskFileError, match=re.escape(str(task)) + ": " + message):
        stages.plan(load_task(task), _copy(run_dir, tmp_path / "out"))


#: An actuated cover of the RPDR: shoulders 2 x 2 deg (one cell), a passive box wide
#: enough that the exclusion of other branches uses the rules excluded, krawczyk, regular.
ACTUATED_BOX = ('lower = [-1.0, 179.0, 80.0, -151.0]\nupper = [1.0, 181.0, 200.0, -95.0]\n'
                'cover = "actuated"\ngap = 0.05\n')
#: The same with the passive box cutting the branch (q3 <= 114.6 deg of 113.4..115.8):
#: cells whose branch leaves it are dropped.
CUT_BOX = ACTUATED_BOX.replace("200.0", "114.6")
BOUNDS = ("c1", "c2", "c2_domain", "radii")


def _certify(folder: Path, box: str) -> Path:
    task = _task(folder, "require_checked = true", domain=box)
    assert main(["certify", str(task), "--out", str(folder / "out")]) == 0
    return folder / "out"


@pytest.fixture(scope="module")
def actuated_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``robocert certify`` of the RPDR on :data:`ACTUATED_BOX`."""
    return _certify(tmp_path_factory.mktemp("actuated"), ACTUATED_BOX)


@pytest.mark.parametrize("box", [ACTUATED_BOX, CUT_BOX], ids=["wide", "cut"])
def test_actuated_cover_is_checked(actuated_dir: Path, tmp_path: Path, box: str,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = actuated_dir if box == ACTUATED_BOX else _certify(tmp_path, box)
    code, text = _check(out, capsys)
    assert code == 0, text
    for name in BOUNDS:
        assert re.search(rf"^  {name} +confirmed ", text, re.M), text
    require_checked(out, 1)    # what require_checked = true in [plan] asks
    cert = json.loads((out / "certificate.json").read_text())
    assert cert["proven"] is True
    proofs = read_proofs(out)
    assert proofs["c1"][1] == cert["c1"]["value"]
    assert proofs["c2"][1] == cert["c2"]["value"]
    assert proofs["c2_domain"][1] == cert["c2"]["on_domain"]["value"]
    c1 = proofs["c1"][0]
    rules = c1.covers["exclusion"].data["rule"]
    dropped = int((c1.covers["leaves"].cover.bound == -np.inf).sum())
    if box == ACTUATED_BOX:    # every rule but 'inside' clears a sub-box
        assert {RULES[r] for r in rules[rules >= 0]} == {"excluded", "krawczyk", "regular"}
        assert dropped == 0
    else:                      # leaves whose branch misses D'_p, confirmed as such
        assert dropped > 0


def test_actuated_leaves_against_the_manifold(actuated_dir: Path) -> None:
    """Every point of the manifold in D' found by the full covering (grid of the shoulders
    times 3 x 3 passive starts, every branch) lies in a leaf X x P with its bounds: of
    ||psi_q'^{-1}|| for c1, of ||d[psi_q']_ij / dq'|| (CasADi at the point) for c2 over
    D'; the leaves' exact rational volumes add up to D'_q."""
    robot = load_robot(EXAMPLE.parents[1] / "robots" / "rpdr.toml")
    cert = json.loads((actuated_dir / "certificate.json").read_text())
    lo, hi = np.array(cert["domain"]["lower"]), np.array(cert["domain"]["upper"])
    proofs = read_proofs(actuated_dir)
    sample = sample_manifold(robot, lo, hi, n_grid=21)
    assert len(sample.points) > 250
    q, p = sample.points[:, :2], sample.points[:, 2:]
    grads = gradient_norms(PsiEnclosure(robot), sample.points)
    for name, values in (("c1", sample.inv_norm[:, None]), ("c2_domain", None)):
        rec = proofs[name][0].covers["leaves"]
        c = rec.cover
        assert sum(_volume(a, b) for a, b in zip(c.lo, c.hi, strict=True)) == \
            _volume(lo[:2], hi[:2])
        inside = ((q[:, None, :] >= c.lo[None]) & (q[:, None, :] <= c.hi[None])).all(axis=2) \
            & ((p[:, None, :] >= rec.data["p_lo"][None])
               & (p[:, None, :] <= rec.data["p_hi"][None])).all(axis=2)
        assert inside.any(axis=1).all() and not (inside & (c.bound == -np.inf)[None]).any()
        if values is None:     # each recorded b_ij at least the gradient norm there
            entries = proofs[name][0].inputs["entries"]
            values = grads[:, [i for i, _ in entries], [j for _, j in entries]]
            bound = rec.data["b"]
        else:
            bound = c.bound[:, None]
        k = np.argmax(inside, axis=1)
        assert (values <= bound[k]).all()
    assert sample.inv_norm.max() <= cert["c1"]["value"]


def _rows(data: dict[str, np.ndarray], prefix: str) -> list[str]:
    return [k for k in data if k.startswith(prefix + ".")]


def _drop_leaf(data: dict[str, np.ndarray]) -> None:
    """Leaf 3 of c2 dropped from all its arrays."""
    for key in _rows(data, "c2.leaves"):
        data[key] = np.delete(data[key], 3, axis=0)


def _rule(data: dict[str, np.ndarray], old: str, new: str) -> None:
    rule = data["c1.exclusion.rule"]
    rule[int(np.flatnonzero(rule == RULES.index(old))[0])] = RULES.index(new)


def _leaf_inward(data: dict[str, np.ndarray]) -> None:
    """A cleared sub-box of the exclusion one ulp smaller."""
    k = int(np.flatnonzero(data["c1.exclusion.rule"] >= 0)[0])
    _ulp_in(data["c1.exclusion.lo"], k, 2)


def _point_p(data: dict[str, np.ndarray]) -> None:
    """The P of c1 leaf 0 shrunk to its lower corner (it no longer encloses p_X)."""
    data["c1.leaves.p_hi"][0] = data["c1.leaves.p_lo"][0]


#: name: (arrays edit, proofs.json edit, {FAILED bound: message}) on actuated_dir
ACTUATED_FORGERIES = {
    "cell inward": (lambda d: _ulp_in(d["c1.cells.lo"], 0, 0), None, {
        name: rf"{name}: cells: the leaves do not tile D'_q: .*hole" for name in BOUNDS[:3]}),
    "cell margin": (lambda d: _one_ulp(d["c1.cells.bound"], 0, 0.0), None, {
        name: rf"{name}: cells: leaf 0 \(.*\): recorded enclosure value \S+, re-evaluated"
        for name in BOUNDS[:3]}),
    "sub-box inward": (_leaf_inward, None, {
        name: rf"{name}: exclusion: the half .* of sub-box \d+ is not recorded \(a hole"
        for name in BOUNDS[:3]}),
    "krawczyk relabelled": (lambda d: _rule(d, "krawczyk", "excluded"), None, {
        name: rf"{name}: exclusion: sub-box \d+ \(.*\) of cell 0 is recorded as cleared by "
              r"'excluded', but the enclosure of phi on X' x S contains 0"
        for name in BOUNDS[:3]}),
    "regular relabelled": (lambda d: _rule(d, "regular", "inside"), None, {
        name: rf"{name}: exclusion: .* cleared by 'inside', but S .* is not inside the "
              "cell's U" for name in BOUNDS[:3]}),
    "leaf dropped": (_drop_leaf, lambda d: d["c2"]["covers"]["leaves"].update(
        leaves=d["c2"]["covers"]["leaves"]["leaves"] - 1), {
        "c2": r"c2: leaves: the leaves do not tile D'_q: .*hole"}),
    "values": (lambda d: (_one_ulp(d["c1.leaves.bound"], 2, np.inf),
                          _one_ulp(d["c2_domain.leaves.b"][0], 0, 0.0)), None, {
        "c1": r"c1: leaves: leaf 2 \(.*\): recorded enclosure value \S+, re-evaluated",
        "c2_domain": r"c2_domain: leaves: leaf 0 \(.*\): recorded b_\d_\d \S+, re-evaluated"}),
    "kept as dropped": (lambda d: d["c1.leaves.bound"].__setitem__(1, -np.inf), None, {
        "c1": r"c1: leaves: leaf 1 \(.*\) is recorded as holding no point of the manifold in "
              "D', but its P meets D'_p"}),
    "enclosure": (_point_p, None, {
        "c1": r"c1: leaves: leaf 0 \(.*\): its P is not proven to enclose the branch"}),
    "growth": (None, lambda d: d["c2"]["inputs"].update(grow=d["c2"]["inputs"]["grow"] / 2), {
        "c2": r"c2: the input 'grow' = \S+ is not the growth \S+ the certificate gives"}),
}


@pytest.mark.parametrize("what", sorted(ACTUATED_FORGERIES))
def test_forged_actuated_proof_fails_its_bound(actuated_dir: Path, tmp_path: Path, what: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    arrays, proofs, failures = ACTUATED_FORGERIES[what]
    out = _copy(actuated_dir, tmp_path / "out")
    _forge(out, arrays=arrays, proofs=proofs)
    code, text = _check(out, capsys)
    assert code == 1, text
    for name, message in failures.items():
        assert _failed(name, text), text
        assert re.search(message, text), (message, text)
    for name in sorted(set(BOUNDS) - set(failures)):
        assert re.search(rf"^  {name} +confirmed ", text, re.M), text


def test_recorded_searches_give_the_numbers_of_prove_c1_and_prove_b(run_dir: Path) -> None:
    """The certificate's searches keep their covers and give bitwise the numbers of
    robocert.certifier.proven.prove_c1 and prove_b with the same settings."""
    robot = load_robot(EXAMPLE.parents[1] / "robots" / "rpdr.toml")
    spec = DomainSpec.from_task(load_task(EXAMPLE), robot)
    cert = DomainCertificate.from_dict(json.loads((run_dir / "certificate.json").read_text()))
    box = (cert.domain.lower, cert.domain.upper)
    ref = prove_c1(robot, box, rel_gap=spec.rel_gap, seed=spec.seed, feas_tol=FEASIBLE_TOL)
    assert ref.upper == cert.c1.upper == cert.c1.value
    b_dom = prove_b(robot, box, rel_gap=B_REL_GAP, seed=spec.seed).upper
    b_grown = prove_b(robot, (cert.c2_box.lower, cert.c2_box.upper), rel_gap=B_REL_GAP,
                      seed=spec.seed).upper
    assert np.array_equal(b_dom, cert.B_domain)
    assert np.array_equal(np.maximum(b_grown, b_dom), cert.B)


def test_unproven_certificate_is_not_a_checked_one(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Bounds with nothing to check (``prove = false``) do not pass ``require_checked``."""
    task = _task(tmp_path, "require_checked = true")
    task.write_text(task.read_text().replace("\n[domain]\n", "\n[domain]\nprove = false\n"))
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", str(task), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"\[plan\]: field 'require_checked' = true\): c1 not proven: nothing "
                     r"to check", err), err
    assert not (out / "plan.json").exists()
    assert json.loads((out / "certificate.json").read_text())["proven"] is False
