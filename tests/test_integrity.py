"""Outputs that cannot pass a wrong result as guaranteed.

* the simulate stage checks the reference it flies (in D', slow enough) and flies the
  folder's trajectory.npz only when plan.json's digest names it;
* edited, damaged or swapped stage files are refused (exit 2, one line naming the file
  and the field), also when the editor recomputed the digest and the manifest, for
  what does not depend on them (derived numbers recomputed, bounds checked against
  their attained values and the robot);
* a property test: random corruptions of each stage file never yield a guarantee.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robocert.certifier import verification
from robocert.certifier.realtime_radii import radii, restart_radii
from robocert.certifier.verification_setup import (
    REFERENCE_IN_DOMAIN,
    REFERENCE_SPEED,
    recheck_domain_certificate,
    reference_checks,
)
from robocert.cli import main
from robocert.dynamics import load_robot
from robocert.dynamics.references import SampledReference
from robocert.errors import StageFileError
from robocert.io import MANIFEST, read_stage_json, write_stage_json
from robocert.provenance import file_sha256
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "examples" / "tasks"
ROBOTS = ROOT / "examples" / "robots"
CIRCLE = TASKS / "rpdr_circle.toml"
PICK = TASKS / "rpdr_pick_place.toml"
PENDULUM = TASKS / "pendulum_pd_ff.toml"
#: a short run: the checks are made before it, the run only has to exist
SHORT = ["--set", "simulate.t_end=0.05"]
#: PD plus gravity on the pendulum (beta = m g l = 10): Kp = 12 is within the guarantee
PD12 = ["--set", "simulate.controller=pd_gravity", "--set", "simulate.Kp=12",
        "--set", "simulate.t_end=1.0"]


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def circle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The RPDR circle certified and planned (certificate.json, plan.json, trajectory.npz)."""
    out = tmp_path_factory.mktemp("circle") / "out"
    assert main(["plan", str(CIRCLE), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def pick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The RPDR pick-and-place move certified and planned (q1 from -150 to -90 deg)."""
    out = tmp_path_factory.mktemp("pick") / "out"
    assert main(["plan", str(PICK), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def pendulum(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The pendulum's serial certificate (beta = m g l = 10 N m / rad)."""
    out = tmp_path_factory.mktemp("pendulum") / "out"
    assert main(["certify", str(PENDULUM), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def rr_arm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The RR arm's serial certificate (beta = 17.73 N m / rad) and a PD task for it."""
    out = tmp_path_factory.mktemp("rr") / "out"
    assert main(["certify", str(ROBOTS / "rr.toml"), "--out", str(out)]) == 0
    (out.parent / "pd.toml").write_text(
        f'robot = "{ROBOTS / "rr.toml"}"\n[simulate]\ncontroller = "pd_gravity"\n'
        'Kp = 10.0\nKv = 2.0\nq_d = [10.0, 10.0]\nq0 = [0.0, 0.0]\nt_end = 0.5\n'
        'f_s = 500.0\n')
    return out


def _copy(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def _sim(folder: Path) -> dict[str, Any]:
    return dict(read_stage_json(folder / "simulation.json"))


def _forge(folder: Path, name: str, edit: Callable[[dict[str, Any]], Any]) -> None:
    """Edit a stage JSON file and recompute its digest and its manifest entry: what an
    editor who has read robocert.io can do."""
    doc = json.loads((folder / name).read_text())
    files = list((doc.pop("digest", None) or {}).get("files", {}))
    edit(doc)
    write_stage_json(folder / name, doc, files=files)
    _reseal(folder, name)


def _reseal(folder: Path, *names: str) -> None:
    """Record the current bytes of ``names`` in the manifest (digest recomputed)."""
    man = json.loads((folder / MANIFEST).read_text())
    man.pop("digest")
    for name in names:
        man["files"][name].update(sha256=file_sha256(folder / name),
                                  bytes=(folder / name).stat().st_size)
    write_stage_json(folder / MANIFEST, man)


# ------------------------------------------------------ 1. the guarantee is on what is flown
def test_plan_json_names_the_trajectory(circle: Path) -> None:
    plan = read_stage_json(circle / "plan.json")
    assert plan["digest"]["files"] == {"trajectory.npz": file_sha256(circle / "trajectory.npz")}
    man = json.loads((circle / MANIFEST).read_text())["files"]
    assert man["plan.json"]["stage"] == man["trajectory.npz"]["stage"] == "plan"
    # the plan certified first, so its commit holds the certificate too
    assert man["certificate.json"]["stage"] == "plan"


def test_another_tasks_trajectory_named_in_the_task_gets_no_guarantee(
        circle: Path, pick: Path, tmp_path: Path) -> None:
    # The pick-and-place move (q1 from -150 to -90 deg) flown beside the circle's
    # certificate (D': q1 in -30..30 deg): the run is made, but outside the guarantee.
    out = _copy(circle, tmp_path / "out")
    assert main(["simulate", str(CIRCLE), "--out", str(out), "--set",
                 f'simulate.trajectory="{pick / "trajectory.npz"}"']) == 0
    sim = _sim(out)
    assert sim["within_guarantee"] is False
    box = sim["checks"][REFERENCE_IN_DOMAIN]
    assert box["holds"] is False and box["kind"] == "guarantee"
    # it starts at q = (-150, -160) deg: q2 is 310 deg below the box's 150 deg (angles
    # are compared as the numbers flown, not modulo 360 deg), q1 120 deg below -30 deg
    assert box["limit"] == pytest.approx(-math.radians(310.0), abs=1e-9)
    assert "t = 0 s" in box["condition"]
    # not the planner's bound: no plan.json vouches for that file
    assert "plan.json" not in sim["guarantee"]["condition"]


def test_another_tasks_trajectory_copied_into_the_folder_is_refused(
        circle: Path, pick: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path / "out")
    shutil.copyfile(pick / "trajectory.npz", out / "trajectory.npz")
    capsys.readouterr()
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 2
    err = _err(capsys)
    assert f"{out / 'plan.json'}: field 'digest.files': trajectory.npz is not the file" in err
    assert "run robocert plan again" in err
    assert not (out / "simulation.json").exists()
    # the same with plan.json's digest and the manifest made to match the new file: the
    # reference itself leaves D'
    plan = json.loads((out / "plan.json").read_text())
    plan.pop("digest")
    write_stage_json(out / "plan.json", plan, files=("trajectory.npz",))
    _reseal(out, "plan.json", "trajectory.npz")
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 0
    sim = _sim(out)
    assert sim["within_guarantee"] is False
    assert sim["checks"][REFERENCE_IN_DOMAIN]["holds"] is False


def test_planned_circle_is_within_the_guarantee(circle: Path, tmp_path: Path) -> None:
    out = _copy(circle, tmp_path / "out")
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 0
    sim = _sim(out)
    assert sim["within_guarantee"] is True and sim["guarantee"]["proven"] is True
    cert = read_stage_json(out / "certificate.json")
    speed, box = sim["checks"][REFERENCE_SPEED], sim["checks"][REFERENCE_IN_DOMAIN]
    assert speed["holds"] and speed["limit"] == pytest.approx(cert["restart"]["r"] / 1e-3)
    # the margin c1 d / (1 - zeta1) + e, d = the largest move of the interpolated
    # reference in one sample period (1 ms) during the run (t_end = 0.05 s)
    ref = SampledReference.from_npz(out / "trajectory.npz")
    seg = ref.t[:-1] < 0.05
    slope = np.max(np.linalg.norm(np.diff(ref.q, axis=0), axis=1)[seg] / np.diff(ref.t)[seg])
    d = max(slope, speed["value"]) * 1e-3
    want = cert["c1"]["value"] * d / (1 - cert["zeta1"]) + cert["e"]
    assert box["value"] == pytest.approx(want, rel=1e-12) and box["holds"]
    # the circle comes closest to D' at q1 = 24 deg (printed in the task) or q3/q4
    assert 0.05 < box["limit"] < math.radians(7.0)


def test_reference_checks_margin_and_speed(circle: Path) -> None:
    # A reference at rest at a point of the circle's box, then the same path flown
    # twice as fast; the numbers against the certificate, independently recomputed.
    robot = load_robot(ROBOTS / "rpdr.toml")
    cert = recheck_domain_certificate(read_stage_json(circle / "certificate.json"))
    ref = SampledReference.from_npz(circle / "trajectory.npz")
    r_star = restart_radii(cert["c1"]["value"], cert["c2"]["value"], cert["zeta1"], cert["e"],
                           cert["zeta1"] / (cert["c1"]["value"]
                                            * cert["c2"]["on_domain"]["attained"])
                           + cert["e"], qdot_max=6.0)["r"]
    checks = reference_checks(robot, ref, float(ref.t[-1]), 1000.0, cert, 1e-3)
    assert checks[REFERENCE_SPEED].limit == pytest.approx(r_star / 1e-3, rel=1e-12)
    assert checks[REFERENCE_SPEED].holds and checks[REFERENCE_IN_DOMAIN].holds
    fast = SampledReference(ref.t / 2, ref.q, 2 * ref.dq, 4 * ref.ddq, ref.q_full)
    checks = reference_checks(robot, fast, float(fast.t[-1]), 1000.0, cert, 1e-3)
    assert not checks[REFERENCE_SPEED].holds
    assert checks[REFERENCE_SPEED].value > r_star / 1e-3
    # a dq column that lies (all zero) does not hide the speed of the positions flown
    still = SampledReference(fast.t, fast.q, 0 * fast.dq, 0 * fast.ddq, fast.q_full)
    checks = reference_checks(robot, still, float(still.t[-1]), 1000.0, cert, 1e-3)
    assert not checks[REFERENCE_SPEED].holds and "||q_d(t + T_s) - q_d(t)||" in \
        checks[REFERENCE_SPEED].condition


# -------------------------------------------------- 2. derived numbers recomputed, not read
def test_domain_certificate_recomputed(circle: Path) -> None:
    cert = read_stage_json(circle / "certificate.json")
    out = recheck_domain_certificate(cert, circle / "certificate.json")
    r_prime, _, r = radii(cert["c1"]["value"], cert["c2"]["value"], cert["zeta1"])
    assert out["r"] == pytest.approx(r, rel=1e-15) and out["r_prime"] == pytest.approx(r_prime)
    assert out["restart"] == cert["restart"] and out["m"] == cert["m"] == 7
    edited = {**cert, "r": 2 * cert["r"]}
    with pytest.raises(StageFileError, match=r"certificate\.json: field 'r': states .* but c1, "
                                             r"c2, zeta1 and e give .*eq\. 5\.19"):
        recheck_domain_certificate(edited, circle / "certificate.json")
    with pytest.raises(StageFileError, match=r"field 'restart\.r': states 'fast'"):
        recheck_domain_certificate({**cert, "restart": {**cert["restart"], "r": "fast"}})
    with pytest.raises(StageFileError, match=r"field 'c2\.value': .* below the attained"):
        recheck_domain_certificate({**cert, "c2": {**cert["c2"], "value": 0.5
                                                   * cert["c2"]["attained"]}})


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d["domain"].update(lower=[v - 0.2 for v in d["domain"]["lower"]]), "domain"),
    (lambda d: d.update(r=10 * d["r"]), "r"),
    (lambda d: d["restart"].update(r=10 * d["restart"]["r"]), "restart.r"),
    (lambda d: d["restart"].update(m=2), "restart.m"),
    (lambda d: d["restart"].update(r="fast"), "restart.r"),
    (lambda d: d["source"].update(sections=5), "source.sections"),
    (lambda d: d["c1"].update(value=0.9 * d["c1"]["attained"]), "c1.value"),
    (lambda d: d.update(proven=True, c1={**d["c1"], "proven": False}), "proven"),
])
def test_edited_domain_certificate_refused(circle: Path, tmp_path: Path, edit: Any, field: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path / "out")
    doc = json.loads((out / "certificate.json").read_text())
    edit(doc)
    (out / "certificate.json").write_text(json.dumps(doc, indent=2))
    capsys.readouterr()
    # edited by hand: the digest refuses it, for both later stages
    for stage in ("simulate", "plan"):
        assert main([stage, str(CIRCLE), "--out", str(out), *SHORT * (stage == "simulate")]) \
            == 2
        err = _err(capsys)
        assert f"{out / 'certificate.json'}: field 'digest': the content does not match" in err
        assert "run robocert certify again" in err
    # digest and manifest recomputed: refused by what does not depend on them
    shutil.copyfile(circle / "certificate.json", out / "certificate.json")
    _forge(out, "certificate.json", edit)
    for stage in ("simulate", "plan"):
        assert main([stage, str(CIRCLE), "--out", str(out), *SHORT * (stage == "simulate")]) \
            == 2
        assert f"certificate.json: field '{field}'" in _err(capsys)
    assert not (out / "simulation.json").exists()


def test_serial_beta_edited_by_hand_or_forged(rr_arm: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    # RR arm: beta = 17.73 N m / rad refuses Kp = 10 (eq. 1.5).
    out = _copy(rr_arm, tmp_path / "out")
    task = str(rr_arm.parent / "pd.toml")
    capsys.readouterr()
    assert main(["simulate", task, "--out", str(out)]) == 2
    assert "k_pi > beta" in _err(capsys)
    beta = json.loads((out / "certificate.json").read_text())["bounds"]["beta"]
    assert beta["value"] == pytest.approx(17.7278, abs=1e-4)
    # a hand-set beta = 1.0: the digest refuses the file
    doc = json.loads((out / "certificate.json").read_text())
    doc["bounds"]["beta"]["value"] = 1.0
    (out / "certificate.json").write_text(json.dumps(doc))
    assert main(["simulate", task, "--out", str(out)]) == 2
    assert "certificate.json: field 'digest'" in _err(capsys)
    # the same with the digest and the manifest recomputed: value below attained
    shutil.copyfile(rr_arm / "certificate.json", out / "certificate.json")
    _forge(out, "certificate.json", lambda d: d["bounds"]["beta"].update(value=1.0))
    assert main(["simulate", task, "--out", str(out)]) == 2
    assert "field 'bounds.beta.value': 1.0 is below the attained 17.72" in _err(capsys)

    # ... and with value, upper, attained and the candidates all set to 1.0: beta is
    # compared with ||dg/dq|| of the robot itself (17.73 at q = (-90, 0) deg)
    def all_one(d: dict[str, Any]) -> None:
        b = d["bounds"]["beta"]
        b.update(value=1.0, upper=1.0, attained=1.0, witness=[0.0, 0.0])
        b["details"]["proven_candidates"] = {k: 1.0 for k in b["details"]["proven_candidates"]}

    shutil.copyfile(rr_arm / "certificate.json", out / "certificate.json")
    _reseal(out, "certificate.json")
    _forge(out, "certificate.json", all_one)
    assert main(["simulate", task, "--out", str(out)]) == 2
    err = _err(capsys)
    assert "field 'bounds.beta.value': 1.0 is below ||dg/dq|| = 17.7" in err
    # proven without its proven bound equal to the value
    shutil.copyfile(rr_arm / "certificate.json", out / "certificate.json")
    _reseal(out, "certificate.json")
    _forge(out, "certificate.json", lambda d: d["bounds"]["beta"].update(value=20.0))
    assert main(["simulate", task, "--out", str(out)]) == 2
    assert "field 'bounds.beta.upper'" in _err(capsys)
    assert not (out / "simulation.json").exists()


# -------------------------------------------------------- 3. broken files: exit 2, one line
def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])


@pytest.mark.parametrize(("name", "damage", "says"), [
    ("certificate.json", _truncate, "field 'digest'|truncated"),
    ("certificate.json", lambda p: p.write_bytes(b"\x00\x01\x02binary"), "is a binary file"),
    ("certificate.json", lambda p: p.write_text("[1, 2, 3]\n"), "expected a JSON object, got "
                                                                 "a list"),
    ("certificate.json", lambda p: p.write_text(p.read_text().replace(
        '"sections": [', '"sections": 5, "x": [')), "field 'digest'"),
    ("certificate.json", lambda p: p.write_text(json.dumps({**json.loads(p.read_text()),
                                                           "restart": {"r": "fast"}})),
     "field 'digest'"),
    ("plan.json", _truncate, "truncated"),
    ("plan.json", lambda p: p.write_text("[]"), "expected a JSON object, got a list"),
    ("trajectory.npz", _truncate, "field 'digest.files': trajectory.npz is not the file"),
    ("certificate.json", lambda p: p.unlink(), None),
])
def test_broken_files_name_the_file(circle: Path, tmp_path: Path, name: str, damage: Any,
                                    says: str | None,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path / "out")
    damage(out / name)
    capsys.readouterr()
    if says is None:        # no certificate: not a guarantee, the run is made
        assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 0
        assert _sim(out)["within_guarantee"] is None
        return
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 2
    err = _err(capsys)
    blamed = "plan.json" if name == "trajectory.npz" else name
    assert f"{out / blamed}: " in err
    assert re.search(says, err), err


def test_forged_truncated_trajectory_names_it(circle: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path / "out")
    _truncate(out / "trajectory.npz")
    plan = json.loads((out / "plan.json").read_text())
    plan.pop("digest")
    write_stage_json(out / "plan.json", plan, files=("trajectory.npz",))
    _reseal(out, "plan.json", "trajectory.npz")
    capsys.readouterr()
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 2
    err = _err(capsys)
    assert f"{out / 'trajectory.npz'}: not a readable trajectory file" in err
    # a truncated file named by the task: the task's field is named
    assert main(["simulate", str(CIRCLE), "--out", str(out), "--set",
                 f'simulate.trajectory="{out / "trajectory.npz"}"']) == 2
    assert "field 'trajectory': " in _err(capsys)


def test_restart_r_fast_forged_names_the_field(circle: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path / "out")
    _forge(out, "certificate.json", lambda d: d["restart"].update(r="fast"))
    capsys.readouterr()
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 2
    assert "certificate.json: field 'restart.r': states 'fast'" in _err(capsys)


# ---------------------------------------------------------------------- 4. the right hints
def test_plan_of_other_settings_says_plan_again(circle: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path / "out")
    capsys.readouterr()
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT,
                 "--set", "plan.speed_margin=0.1"]) == 2
    err = _err(capsys)
    assert f"{out / 'plan.json'}: was planned with other [certify], [domain], [plan] " in err
    assert "run robocert plan into this folder again" in err and "certify" not in \
        err.split("settings than")[1]
    (out / "plan.json").unlink()
    assert main(["simulate", str(CIRCLE), "--out", str(out), *SHORT]) == 2
    assert "no plan.json beside it" in (err := _err(capsys)) and "run robocert plan" in err


def test_replanning_keeps_the_certificate_committed(circle: Path, tmp_path: Path) -> None:
    # plan certified first (its commit holds certificate.json); planning again must
    # keep it in the manifest, else every later reader would refuse it
    out = _copy(circle, tmp_path / "out")
    assert main(["plan", str(CIRCLE), "--out", str(out)]) == 0
    assert read_stage_json(out / "certificate.json")["kind"] == "parallel"
    assert (out / "certificate.json").read_bytes() == (circle / "certificate.json").read_bytes()


# --------------------------------------------------------------- 6. random corruptions
def _corrupt(data: bytes, how: str, draw: Any, other: bytes, is_json: bool) -> bytes:
    if how == "truncate":
        return data[:draw(st.integers(0, len(data) - 1))]
    if how == "flip":
        i = draw(st.integers(0, len(data) - 1))
        return data[:i] + bytes([data[i] ^ draw(st.integers(1, 255))]) + data[i + 1:]
    if how == "swap":
        return other
    # edit a number by a factor
    if not is_json:
        return data[:-1] + bytes([data[-1] ^ 1])
    doc = json.loads(data)
    paths: list[tuple[Any, Any]] = []

    def walk(node: Any) -> None:
        items = node.items() if isinstance(node, dict) else enumerate(node) \
            if isinstance(node, list) else ()
        for k, v in items:
            if isinstance(v, int | float) and not isinstance(v, bool) and v != 0:
                paths.append((node, k))
            else:
                walk(v)

    walk(doc)
    node, key = draw(st.sampled_from(paths))
    node[key] = node[key] * draw(st.sampled_from([0.5, 0.9, 0.999, 1.001, 1.1, 2.0, -1.0]))
    return json.dumps(doc, indent=2).encode()


#: What a stage's output says when it reports a guarantee.
_GUARANTEES = {"plan": ("plan.json", ("verified", "v_max_proven", "r_proven")),
               "simulate": ("simulation.json", ("within_guarantee",))}


def _no_guarantee(out: Path, stage: str, rc: int, err: str) -> None:
    """A corrupted input either refused in one line or used without any guarantee."""
    if rc == 2:
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert err.startswith(f"robocert: error: {out}/"), err     # names the file
        return
    assert rc == 0, err
    name, keys = _GUARANTEES[stage]
    doc = json.loads((out / name).read_text())
    assert not any(doc.get(k) is True for k in keys), (name, doc)
    assert (doc.get("guarantee") or {}).get("proven") is not True


_CORRUPTIONS = st.sampled_from(["truncate", "flip", "number", "swap"])


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(name=st.sampled_from(["certificate.json", "plan.json", "trajectory.npz", MANIFEST]),
       how=_CORRUPTIONS, data=st.data())
def test_corrupted_closed_chain_files_never_guarantee(
        circle: Path, pick: Path, tmp_path_factory: pytest.TempPathFactory, name: str,
        how: str, data: Any, capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(circle, tmp_path_factory.mktemp("corrupt") / "out")
    before = (out / name).read_bytes()
    after = _corrupt(before, how, data.draw, (pick / name).read_bytes(),
                     name.endswith(".json"))
    if after == before:
        return
    (out / name).write_bytes(after)
    capsys.readouterr()
    if name in ("certificate.json", MANIFEST):
        rc = main(["plan", str(CIRCLE), "--out", str(out)])
        _no_guarantee(out, "plan", rc, capsys.readouterr().err)
        if rc == 0:
            return   # planned again from what it accepted; not the corrupted input anymore
    rc = main(["simulate", str(CIRCLE), "--out", str(out), *SHORT])
    _no_guarantee(out, "simulate", rc, capsys.readouterr().err)


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(how=_CORRUPTIONS, data=st.data())
def test_corrupted_serial_certificate_never_guarantees(
        pendulum: Path, rr_arm: Path, tmp_path_factory: pytest.TempPathFactory, how: str,
        data: Any, capsys: pytest.CaptureFixture[str]) -> None:
    out = _copy(pendulum, tmp_path_factory.mktemp("corrupt") / "out")
    before = (out / "certificate.json").read_bytes()
    after = _corrupt(before, how, data.draw, (rr_arm / "certificate.json").read_bytes(),
                     True)
    if after == before:
        return
    (out / "certificate.json").write_bytes(after)
    capsys.readouterr()
    rc = main(["simulate", str(PENDULUM), "--out", str(out), *PD12])
    _no_guarantee(out, "simulate", rc, capsys.readouterr().err)


def test_library_verify_checks_the_reference(circle: Path, pick: Path) -> None:
    # verify() with a domain certificate dict: the same checks of the reference
    from robocert.certifier.controllers import InverseDynamics
    from robocert.dynamics.simulate import SigmaSchedule

    robot = load_robot(ROBOTS / "rpdr.toml")
    cert = dict(read_stage_json(circle / "certificate.json"))
    ref = SampledReference.from_npz(pick / "trajectory.npz")
    v = verification.verify(robot, InverseDynamics(robot, 900.0, 60.0), ref, t_end=0.02,
                            certificate=cert, sigma=SigmaSchedule(1e-3, 8), integrator="rk")
    assert v.within_guarantee is False and not v.checks[REFERENCE_IN_DOMAIN].holds
    with pytest.raises(StageFileError, match=r"field 'r': states"):
        verification.verify(robot, InverseDynamics(robot, 900.0, 60.0), ref, t_end=0.02,
                            certificate={**cert, "r": 1.0}, sigma=SigmaSchedule(1e-3, 8))


def test_uncorrupted_serial_certificate_guarantees(pendulum: Path, tmp_path: Path) -> None:
    # the property above is not empty: the same run from the intact files is guaranteed
    out = _copy(pendulum, tmp_path / "out")
    assert main(["simulate", str(PENDULUM), "--out", str(out), *PD12]) == 0
    assert _sim(out)["within_guarantee"] is True
    task = load_task(PENDULUM, PD12[1::2])
    setup = verification.setup_from_task(load_robot(task.robot_path), task, out)
    assert setup.guarantee.values["beta"] == pytest.approx(10.0, rel=1e-6)
