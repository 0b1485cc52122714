"""Checkable proofs: ``robocert certify`` keeps the proof of every proven bound beside the
certificate and ``robocert check DIR`` verifies it without searching.

* round trip: every proven bound of the RP arm of Fig. 3.2 (branch-and-bound covers of
  lambda_min and lambda_max of D and of ||dg/dq||, Christoffel covers of c3) and of the RR
  arm (closed forms and expansion bounds, computed again) is confirmed; the recorded
  covers tile W (checked against exact rational volumes) and the claims bound dense
  samples of the model; the proof files are the same bytes on a second run;
* a forged proof (its digest and the manifest recomputed) fails the mathematics: a
  leaf shrunk so that the cover has a hole, one enclosure value changed, the claimed
  bound made one ulp tighter, a recomputed value changed;
* a hand edit fails the digest; a missing proof is reported as such (exit 3); bad input
  exits 2 with one line;
* :func:`tiling_defect` against exact rational arithmetic, and a branch and bound with
  an unsound pruning rule caught by re-evaluating its cover;
* ``--require-checked`` refuses a certificate whose proofs are not all confirmed.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

import robocert.certifier.globalopt as gopt
from robocert.certifier.bounds import Workspace
from robocert.certifier.bounds.proofs import search_proof
from robocert.certifier.interval import IntervalFunction
from robocert.certifier.proof_check import tiling_defect
from robocert.certifier.proof_record import PROOFS_JSON, PROOFS_NPZ
from robocert.certifier.proven import prove_hessian_norm, prove_inertia_eigs
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.io import MANIFEST, write_stage_json
from robocert.pipeline.check import check_folder
from robocert.provenance import file_sha256
from tests.conftest import ROBOTS

#: Small searches: the certificates take a few seconds.
SMALL = ("starts = 2\nsamples = 200\nverify_samples = 200\ngrid_points = 2000\n"
         "christoffel_starts = 1\nplots = false\n")


def _certify(folder: Path, robot: str, extra: str = "") -> Path:
    """Certify ``robot`` (a bundled robot file, or an absolute path) with :data:`SMALL`."""
    task = folder / "task.toml"
    task.write_text(f'robot = "{ROBOTS / robot}"\n\n[certify]\n{SMALL}{extra}')
    assert main(["certify", str(task), "--out", str(folder / "out")]) == 0
    return folder / "out"


@pytest.fixture(scope="module")
def rp32(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The RP arm of Fig. 3.2 (outside BD and BGJ): local c1, c2, c3, c4."""
    return _certify(tmp_path_factory.mktemp("rp32"), "rp_fig3_2.toml")


@pytest.fixture(scope="module")
def rp32_christoffel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same arm with gamma by Theorem 2.1 on proven Christoffel maxima (the Coriolis
    Gram and norm searches, which are tighter on it, left out)."""
    import robocert.certifier.bounds.gamma as gamma_bound

    with pytest.MonkeyPatch.context() as mp:
        for search in ("prove_coriolis_gram", "prove_coriolis_spectral",
                       "prove_coriolis_torque", "prove_coriolis_pencil",
                       "prove_coriolis_faces"):
            mp.setattr(gamma_bound, search, lambda *args, **kwargs: None)
        return _certify(tmp_path_factory.mktemp("rp32c"), "rp_fig3_2.toml")


@pytest.fixture(scope="module")
def rr(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The RR arm, with a PD task (Kp = 25 > beta = 17.73) in ``out/../task.toml``."""
    sim = ('\n[simulate]\ncontroller = "pd_gravity"\nKp = 25.0\nKv = 2.0\n'
           'q_d = [10.0, 10.0]\nq0 = [0.0, 0.0]\nt_end = 0.05\nf_s = 500.0\n')
    return _certify(tmp_path_factory.mktemp("rr"), "rr.toml", sim)


def _copy(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def _proofs(folder: Path) -> dict[str, Any]:
    return json.loads((folder / PROOFS_JSON).read_text())["bounds"]


def _reseal(folder: Path) -> None:
    """Record the current bytes of every file in the manifest (digest recomputed)."""
    man = json.loads((folder / MANIFEST).read_text())
    man.pop("digest")
    for name, entry in man["files"].items():
        entry.update(sha256=file_sha256(folder / name), bytes=(folder / name).stat().st_size)
    write_stage_json(folder / MANIFEST, man)


def _forge(folder: Path, arrays: Callable[[dict[str, np.ndarray]], Any] | None = None,
           proofs: Callable[[dict[str, Any]], Any] | None = None,
           certificate: Callable[[dict[str, Any]], Any] | None = None) -> None:
    """Edit the proof arrays, proofs.json and certificate.json, then recompute every
    digest and the manifest: what an editor who has read robocert.io can do."""
    if arrays is not None:
        with np.load(folder / PROOFS_NPZ) as z:
            data = {k: z[k].copy() for k in z.files}
        arrays(data)
        np.savez(folder / PROOFS_NPZ, **data)
    if certificate is not None:
        doc = json.loads((folder / "certificate.json").read_text())
        doc.pop("digest")
        certificate(doc)
        write_stage_json(folder / "certificate.json", doc)
    doc = json.loads((folder / PROOFS_JSON).read_text())
    doc.pop("digest")
    if proofs is not None:
        proofs(doc["bounds"])
    write_stage_json(folder / PROOFS_JSON, doc, files=(PROOFS_NPZ, "certificate.json"))
    _reseal(folder)


def _failed(name: str, text: str) -> bool:
    """Whether the report ``text`` has the line of ``name`` as FAILED."""
    return re.search(rf"^  {name} +FAILED ", text, re.M) is not None


def _check(folder: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["check", str(folder), "--processes", "1"])
    out = capsys.readouterr()
    return code, out.out + out.err


# ------------------------------------------------------------------------- exact tiling
def _exact_tiling(root_lo: np.ndarray, root_hi: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray) -> bool:
    """Reference: boxes inside the root, with pairwise disjoint interiors and exact
    (rational) volumes summing to the root's, tile it."""
    def vol(a: np.ndarray, b: np.ndarray) -> Fraction:
        out = Fraction(1)
        for x, y in zip(a, b, strict=True):
            out *= Fraction(float(y)) - Fraction(float(x))
        return out

    if (lo < root_lo).any() or (hi > root_hi).any() or (lo > hi).any():
        return False
    for i in range(lo.shape[0]):
        inter = (np.minimum(hi[i], hi[i + 1:]) > np.maximum(lo[i], lo[i + 1:])).all(axis=1)
        if inter.any():
            return False
    return sum((vol(a, b) for a, b in zip(lo, hi, strict=True)), Fraction(0)) == \
        vol(root_lo, root_hi)


def _bisection(rng: np.random.Generator, root_lo: np.ndarray, root_hi: np.ndarray,
               splits: int) -> tuple[np.ndarray, np.ndarray]:
    """Leaves of a random bisection tree (float midpoints, as the branch and bound)."""
    boxes = [(root_lo.copy(), root_hi.copy())]
    for _ in range(splits):
        i = int(rng.integers(len(boxes)))
        lo, hi = boxes.pop(i)
        a = int(rng.integers(lo.size))
        mid = 0.5 * lo[a] + 0.5 * hi[a]
        lo_b, hi_a = lo.copy(), hi.copy()
        hi_a[a] = lo_b[a] = mid
        boxes += [(lo, hi_a), (lo_b, hi)]
    return np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes])


@pytest.mark.parametrize("seed", range(6))
def test_tiling_defect_against_exact_rational_volumes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 2 + seed % 2
    root_lo = np.array([-np.pi, 0.1, -1.5][:n])
    root_hi = np.array([np.pi, 0.7, 1.5][:n])
    lo, hi = _bisection(rng, root_lo, root_hi, 60)
    assert _exact_tiling(root_lo, root_hi, lo, hi)
    order = rng.permutation(lo.shape[0])  # any order of the leaves
    assert tiling_defect(root_lo, root_hi, lo[order], hi[order], tuple(range(n))) is None
    k = int(rng.integers(lo.shape[0]))
    shrunk_hi = hi.copy()
    a = int(np.argmax(hi[k] - lo[k]))
    shrunk_hi[k, a] = 0.5 * lo[k, a] + 0.5 * hi[k, a]
    # a non-midpoint cut of one leaf: still a tiling, but not a bisection
    offcut_lo, offcut_hi = np.vstack([lo, lo[k]]), np.vstack([hi, hi[k]])
    cut = lo[k, a] + 0.3 * (hi[k, a] - lo[k, a])
    offcut_hi[k, a] = offcut_lo[-1, a] = cut
    mutants = {
        "dropped leaf": (np.delete(lo, k, 0), np.delete(hi, k, 0)),
        "duplicated leaf": (np.vstack([lo, lo[k]]), np.vstack([hi, hi[k]])),
        "shrunk leaf": (lo, shrunk_hi),
        "leaf one ulp short": (lo, np.where(np.arange(lo.shape[0])[:, None] == k,
                                            np.nextafter(hi, -np.inf), hi)),
        "off-midpoint cut": (offcut_lo, offcut_hi),
    }
    for what, (mlo, mhi) in mutants.items():
        defect = tiling_defect(root_lo, root_hi, mlo, mhi, tuple(range(n)))
        if what == "off-midpoint cut":
            assert _exact_tiling(root_lo, root_hi, mlo, mhi)
            assert defect is not None and "not a bisection" in defect  # conservative
        else:
            assert not _exact_tiling(root_lo, root_hi, mlo, mhi), what
            assert defect is not None, what


# --------------------------------------------------------------------------- round trip
def test_round_trip_confirms_every_bound(rp32: Path, rr: Path, rp32_christoffel: Path,
                                         tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    kinds = {}
    for folder in (rp32, rr, rp32_christoffel):
        code, out = _check(folder, capsys)
        assert code == 0, out
        report = check_folder(folder, processes=2)
        cert = json.loads((folder / "certificate.json").read_text())
        proven = [k for k, b in cert["bounds"].items() if b["proven"]]
        assert [c.name for c in report.checks if c.status == "confirmed"] == proven
        assert all(c.status == "not proven" for c in report.checks if c.name not in proven)
        for name, entry in _proofs(folder).items():
            kinds[name, folder.parent.name] = entry["kind"]
            assert entry["claimed"] == cert["bounds"][name]["value"]
            assert entry["candidate"] == cert["bounds"][name]["details"]["value_from"]
    assert set(kinds.values()) == {"cover", "christoffel_covers", "recompute"}
    assert kinds[("c2", rp32.parent.name)] == "cover"
    assert kinds[("c3", rp32.parent.name)] == "cover"   # the Coriolis Gram search
    assert kinds[("c3", rp32_christoffel.parent.name)] == "christoffel_covers"
    # the recorded covers tile W exactly (rational volumes), every leaf within the claim
    with np.load(rp32 / PROOFS_NPZ) as z:
        for name, entry in _proofs(rp32).items():
            for key, cov in entry.get("covers", {}).items():
                lo, hi = z[cov["arrays"]["lo"]], z[cov["arrays"]["hi"]]
                root = np.array(cov["root"]["lower"]), np.array(cov["root"]["upper"])
                assert lo.shape[0] == cov["leaves"] and _exact_tiling(*root, lo, hi), key
                bound = z[cov["arrays"]["bound"]]
                if name == "c3":   # gamma by the Coriolis Gram matrix: sqrt of lambda_max(G)
                    bound = np.nextafter(np.sqrt(bound), np.inf)
                sense = 1 if entry["sense"] == "upper" else -1
                assert (sense * (entry["claimed"] - bound) >= 0).all()
    # the claims bound the model: D's eigenvalues and ||dg/dq|| on a dense grid of W
    robot = load_robot(ROBOTS / "rp_fig3_2.toml")
    cert = json.loads((rp32 / "certificate.json").read_text())["bounds"]
    q1, q2 = np.meshgrid(np.linspace(-np.pi, np.pi, 61), np.linspace(-1.5, 1.5, 61))
    lam = np.array([np.linalg.eigvalsh(robot.D(q)) for q in np.c_[q1.ravel(), q2.ravel()]])
    dg = np.array([np.abs(np.linalg.eigvalsh(robot.dg(q))).max()
                   for q in np.c_[q1.ravel(), q2.ravel()]])
    assert cert["c1"]["value"] <= lam[:, 0].min() < 1.01 * cert["c1"]["value"]
    assert lam[:, -1].max() <= cert["c2"]["value"] < 1.01 * lam[:, -1].max()
    assert dg.max() <= cert["c4"]["value"]
    # the same certificate, the same proof bytes
    again = _certify(tmp_path, "rp_fig3_2.toml")
    for name in (PROOFS_NPZ, PROOFS_JSON):
        assert (again / name).read_bytes() == (rp32 / name).read_bytes()


def test_proofs_of_the_earlier_forms_still_check(rp32: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A certificate whose sigma covers name the forms the search used before
    (``sym_eig_*_taylor2``, without the trigonometric Hessian) and whose c4 cover names the
    centred form of the dg/dq search before the Bernstein one is confirmed, its covers
    re-evaluated with the form they name; a form accepted for no quantity fails, named."""
    import robocert.certifier.bounds.gravity_jacobian as gj
    import robocert.certifier.proven.inertia_gravity as ig

    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(ig.EIG_FORMS, "min", "sym_eig_lower_taylor2")
        mp.setitem(ig.EIG_FORMS, "max", "sym_eig_upper_taylor2")
        for module in (ig, gj):
            mp.setattr(module, "HESSIAN_FORM", "sym_norm_upper_centred")
        (tmp_path / "old").mkdir()
        old = _certify(tmp_path / "old", "rp_fig3_2.toml")
    forms = {n: e["covers"]["search"]["form"] for n, e in _proofs(old).items()
             if n in ("c1", "c2", "c4")}
    assert forms == {"c1": "sym_eig_lower_taylor2", "c2": "sym_eig_upper_taylor2",
                     "c4": "sym_norm_upper_centred"}
    code, out = _check(old, capsys)
    assert code == 0, out
    now = _proofs(rp32)["c4"]["covers"]["search"]["form"]
    assert now == ig.HESSIAN_FORM == "sym_norm_upper_bernstein"
    # the upper form named for the lower bound c1
    bad = _copy(old, tmp_path / "bad")
    _forge(bad, proofs=lambda p: p["c1"]["covers"]["search"].update(
        form="sym_eig_upper_taylor2"))
    code, out = _check(bad, capsys)
    assert code == 1 and _failed("c1", out)
    assert "the enclosure form 'sym_eig_upper_taylor2' does not bound the reduced D" in out


# ---------------------------------------------------------------- forged: the mathematics
def _edit(name: str, key: str, part: str, k: int,
          change: Callable[[np.ndarray], Any]) -> Callable[[dict[str, np.ndarray]], None]:
    """An edit of entry ``k`` of the array ``part`` of a cover."""
    def edit(arrays: dict[str, np.ndarray]) -> None:
        arr = arrays[f"{name}.{key}.{part}"]
        arr[k] = change(arr[k])
    return edit


@pytest.mark.parametrize(("folder", "name", "key"), [
    ("rp32", "c4", "search"), ("rp32", "c1", "search"), ("rp32", "c3", "search"),
    ("rp32_christoffel", "c3", "c_1_1_2")])
def test_forged_leaf_or_value_fails(request: pytest.FixtureRequest, tmp_path: Path,
                                    folder: str, name: str, key: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    rp32 = request.getfixturevalue(folder)
    cov = _proofs(rp32)[name]["covers"][key]
    last = cov["leaves"] - 1
    # the last leaf's upper end in its first coordinate moved one ulp down: a sliver of W
    # is covered by no leaf
    out = _copy(rp32, tmp_path / "hole")
    _forge(out, arrays=_edit(name, key, "hi", last,
                             lambda row: np.r_[np.nextafter(row[0], -np.inf), row[1:]]))
    code, text = _check(out, capsys)
    assert code == 1 and _failed(name, text), text
    assert f"leaf {last} (q" in text and "the leaves do not tile W" in text
    assert "(a hole in the cover)" in text
    # the largest recorded enclosure value halved (the bound would still hold with it)
    with np.load(rp32 / PROOFS_NPZ) as z:
        k = int(np.argmax(np.abs(z[cov["arrays"]["bound"]])))
    out = _copy(rp32, tmp_path / "value")
    _forge(out, arrays=_edit(name, key, "bound", k, lambda v: 0.5 * v))
    code, text = _check(out, capsys)
    assert code == 1 and _failed(name, text)
    assert f"leaf {k} (q" in text and "recorded enclosure value" in text, text


@pytest.mark.parametrize(("name", "word"), [("c2", "exceeds the claimed bound"),
                                            ("c1", "is below the claimed bound"),
                                            ("c4", "exceeds the claimed bound"),
                                            ("c3", "above the claimed bound")])
def test_claim_one_ulp_tighter_fails(rp32: Path, tmp_path: Path, name: str, word: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    code, text = claim_one_ulp_tighter(rp32, tmp_path, name, capsys)
    assert code == 1 and _failed(name, text) and word in text, text
    if name != "c3":
        assert "leaf " in text and " in [" in text  # names the box


def claim_one_ulp_tighter(folder: Path, tmp_path: Path, name: str,
                          capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """``robocert check`` of a copy of ``folder`` whose bound ``name`` claims one ulp
    tighter, in the certificate and the proofs alike: (exit code, report)."""
    entry = _proofs(folder)[name]
    toward = np.inf if entry["sense"] == "lower" else -np.inf
    tighter = float(np.nextafter(entry["claimed"], toward))
    out = _copy(folder, tmp_path / "ulp")

    def cert(doc: dict[str, Any]) -> None:
        b = doc["bounds"][name]
        b["value"] = b["upper" if entry["sense"] == "upper" else "lower"] = tighter

    def proofs(doc: dict[str, Any]) -> None:
        doc[name].update(claimed=tighter, value=tighter)

    _forge(out, proofs=proofs, certificate=cert)
    return _check(out, capsys)


def test_forged_recomputed_value_fails(rr: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    name = next(k for k, v in _proofs(rr).items() if v["kind"] == "recompute")
    out = _copy(rr, tmp_path / "rec")
    _forge(out, proofs=lambda d: d[name].update(value=0.999 * d[name]["value"]))
    code, text = _check(out, capsys)
    assert code == 1 and _failed(name, text) and "computed again gives" in text, text


# ------------------------------------------------------------------------ digest, input
def test_hand_edits_fail_the_digest(rp32: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(rp32, tmp_path / "json")
    doc = json.loads((out / PROOFS_JSON).read_text())
    doc["bounds"]["c2"]["claimed"] *= 1.5
    (out / PROOFS_JSON).write_text(json.dumps(doc, indent=2))
    code, text = _check(out, capsys)
    assert code == 1 and text.count("FAILED") == 4
    assert "proofs.json: field 'digest': the content does not match its digest" in text
    out = _copy(rp32, tmp_path / "npz")
    with np.load(out / PROOFS_NPZ) as z:
        data = {k: z[k] * (1.0 if "bound" not in k else 0.5) for k in z.files}
    np.savez(out / PROOFS_NPZ, **data)
    code, text = _check(out, capsys)
    assert code == 1 and "proofs.npz is not the file it was written with" in text, text


def test_missing_proof_and_bad_input(rp32: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(rp32, tmp_path / "nojson")
    (out / PROOFS_JSON).unlink()
    code, text = _check(out, capsys)
    assert code == 3 and text.count("no proof (") == 4
    assert "no proofs.json beside the certificate" in text
    out = _copy(rp32, tmp_path / "nonpz")
    (out / PROOFS_NPZ).unlink()
    code, text = _check(out, capsys)
    assert code == 1 and "proofs.npz is missing beside it" in text
    for folder, message in ((tmp_path / "none", "not a folder"),
                            (tmp_path / "nojson" / "certificate.json", "not a folder"),
                            (tmp_path / "empty", "certificate.json: file not found")):
        (tmp_path / "empty").mkdir(exist_ok=True)
        code, text = _check(folder, capsys)
        assert code == 2 and text.count("\n") == 1 and message in text, text
    out = _copy(rp32, tmp_path / "edited")
    doc = json.loads((out / "certificate.json").read_text())
    doc["bounds"]["c2"]["value"] = 1.0
    (out / "certificate.json").write_text(json.dumps(doc))
    code, text = _check(out, capsys)
    assert code == 2 and "certificate.json: field 'digest'" in text


# -------------------------------------------------------- an unsound search is caught
_x = ca.SX.sym("x", 2)
_BUMPS = ca.Function("bumps", [_x], [ca.sin(3 * _x[0]) * ca.cos(2 * _x[1]) + 0.3 * _x[0] * _x[1]])


def _cover_max(res: gopt.GlobalMaxResult) -> float:
    c = res.cover
    assert tiling_defect(c.root_lo, c.root_hi, c.lo, c.hi, (0, 1)) is None
    again = gopt.box_upper_bounds(c.lo, c.hi, f=IntervalFunction(_BUMPS))
    assert np.array_equal(again, c.bound)
    return float(again.max())


@pytest.mark.parametrize("mutant", ["discard within 5%", "final bound one ulp low"])
def test_unsound_branch_and_bound_fails_its_check(mutant: str,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    box = (np.array([-1.5, -1.5]), np.array([1.5, 1.5]))
    g = np.linspace(-1.5, 1.5, 601)
    true_max = float(np.asarray(_BUMPS.map(g.size ** 2)(
        np.array(np.meshgrid(g, g)).reshape(2, -1))).max())
    kwargs = {"rel_gap": 1e-4, "max_boxes": 3000, "seed": 1, "n_starts": 2, "record": True}
    sound = gopt.global_max(_BUMPS, box, **kwargs)
    assert true_max <= sound.upper and _cover_max(sound) <= sound.upper
    plain = gopt.global_max(_BUMPS, box, **{**kwargs, "record": False})  # same search
    assert plain.cover is None and (plain.upper, plain.attained, plain.boxes_processed) == \
        (sound.upper, sound.attained, sound.boxes_processed)
    low = gopt.global_min(_BUMPS, box, **kwargs)  # a cover of lower bounds
    assert low.cover.sense == -1 and (low.cover.bound >= low.upper).all()
    assert low.cover.bound.min() <= low.attained
    if mutant == "discard within 5%":
        monkeypatch.setattr(gopt, "_kept",
                            lambda ub, inc: np.flatnonzero(ub > inc + 0.05 * abs(inc)))
    else:
        monkeypatch.setattr(gopt, "_proven_upper",
                            lambda top, att: float(np.nextafter(max(top, att), -np.inf)))
    bad = gopt.global_max(_BUMPS, box, **kwargs)
    assert _cover_max(bad) > bad.upper  # its cover does not prove the bound it returns


# ------------------------------------------------ the rotor floor, a structural zero
def test_rotor_floor_and_structural_zero_proofs(rr: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """sigma1 of the RR arm with 0.01 kg m^2 rotors is at least 0.01 (the rotor floor);
    with gravity along the joint axes dg/dq is a structural zero (beta = 0).  The
    certificates take their values from tighter or equal candidates, so the proofs of
    these two kinds are written here as certify would write them and checked."""
    text = (ROBOTS / "rr.toml").read_text()
    (tmp_path / "rotor.toml").write_text(text.replace(
        "inertia = [0.0, 0.04, 0.04]", "inertia = [0.0, 0.04, 0.04]\nrotor_inertia = 0.01")
        .replace("inertia = [0.0, 0.75, 0.75]", "inertia = [0.0, 0.75, 0.75]\n"
                 "rotor_inertia = 0.01"))
    (tmp_path / "flat.toml").write_text(text.replace("gravity = [0.0, -9.81, 0.0]",
                                                     "gravity = [0.0, 0.0, -9.81]"))
    rotor, flat = load_robot(tmp_path / "rotor.toml"), load_robot(tmp_path / "flat.toml")
    eigs = prove_inertia_eigs(rotor, max_boxes=1, record=True)
    floor = search_proof("sigma1", eigs.sigma1, "sym_eig_lower_centred", -1,
                         eigs.sigma1.lower, Workspace.from_robot(rotor, False))
    zero = search_proof("beta", prove_hessian_norm(flat, record=True),
                        "sym_norm_upper_centred", 1, 0.0, Workspace.from_robot(flat, False))
    assert (floor.kind, floor.value, zero.kind, zero.value) == \
        ("rotor_floor", 0.01, "structural_zero", 0.0)
    q = np.c_[np.zeros(361), np.linspace(-np.pi, np.pi, 361)]
    assert 0.01 < min(np.linalg.eigvalsh(rotor.D(p))[0] for p in q)
    assert max(np.abs(flat.dg(p)).max() for p in q) == 0.0

    def as_proof(name: str, proof: Any, value: float) -> tuple[Callable, Callable]:
        def cert(doc: dict[str, Any]) -> None:
            b = doc["bounds"][name]
            b["value"] = b["lower" if name == "sigma1" else "upper"] = value
            b["details"]["value_from"] = "branch_and_bound"

        def proofs(doc: dict[str, Any]) -> None:
            doc[name] = {"claimed": value, "quantity": name, "candidate": "branch_and_bound",
                         "kind": proof.kind, "sense": "lower" if name == "sigma1" else
                         "upper", "value": proof.value, "inputs": {},
                         "box": {"lower": list(proof.box[0]), "upper": list(proof.box[1])}}
        return cert, proofs

    for robot, name, proof, claims in (("rotor.toml", "sigma1", floor, (0.01, 0.0100001)),
                                       ("flat.toml", "beta", zero, (0.0, -1e-300))):
        (tmp_path / name).mkdir()
        folder = _certify(tmp_path / name, str(tmp_path / robot))  # ROBOTS / absolute path
        for claim, ok in zip(claims, (True, False), strict=True):
            out = _copy(folder, tmp_path / f"{robot}-{claim}")
            cert, proofs = as_proof(name, proof, claim)
            _forge(out, proofs=proofs, certificate=cert)
            code, report = _check(out, capsys)
            assert (code == 0) == ok and _failed(name, report) != ok, report
    # the proof of a structural zero does not hold where dg/dq is not one
    out = _copy(rr, tmp_path / "not-zero")
    cert, proofs = as_proof("beta", zero, 0.0)
    _forge(out, proofs=proofs, certificate=cert)
    code, report = _check(out, capsys)
    assert code == 1 and "dg/dq is not a structural zero" in report


# ------------------------------------------------------------------- --require-checked
def test_require_checked(rr: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    task = str(rr.parent / "task.toml")
    out = _copy(rr, tmp_path / "ok")
    assert main(["simulate", task, "--out", str(out), "--require-checked"]) == 0
    assert (out / "simulation.json").is_file()
    forged = _copy(rr, tmp_path / "forged")
    _forge(forged, proofs=lambda d: d["beta"].update(value=0.999 * d["beta"]["value"]))
    capsys.readouterr()
    assert main(["simulate", task, "--out", str(forged), "--require-checked"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not checked (--require-checked): beta failed" in err
    assert not (forged / "simulation.json").exists()
    capsys.readouterr()
    assert main(["plan", task, "--out", str(tmp_path / "empty"), "--require-checked"]) == 2
    assert "no certificate.json to check" in capsys.readouterr().err
