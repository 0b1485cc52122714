"""Stage files: digests, typed fields, and a commit that is all-or-nothing at every rename."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robocert import io
from robocert.errors import OutputError, StageFileError
from robocert.io import (
    MANIFEST,
    STAGING_PREFIX,
    StageDoc,
    check_stage,
    output_dir,
    read_stage_json,
    recover_output_dir,
    verified_file,
    write_json,
    write_stage_json,
)
from robocert.provenance import DIGEST_TAG, canonical_json

ROOT = Path(__file__).resolve().parents[1]


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write_plan(stage: Path, version: int) -> None:
    """A plan-like stage: arrays first, then the JSON naming them, report and a PNG."""
    np.savez(stage / "trajectory.npz", t=np.linspace(0.0, 1.0, 5) * version)
    (stage / "trajectory.csv").write_text(f"t,q\n0,{version}\n")
    (stage / "plan_q.png").write_bytes(b"\x89PNG" + bytes([version]) * 10)
    (stage / "report.md").write_text(f"# Report\n\n## Plan\nversion {version}\n")
    write_stage_json(stage / "plan.json", {"version": version, "duration": 0.1 * version,
                                           "restart": {"r": 0.25, "valid": True}},
                     files=["trajectory.npz"])


PLAN_FILES = ("plan.json", "plan_q.png", "report.md", "trajectory.csv", "trajectory.npz")


def _snapshot(dest: Path) -> dict[str, bytes]:
    return {name: (dest / name).read_bytes() for name in PLAN_FILES if (dest / name).exists()}


# ------------------------------------------------------------------------- digests


def test_canonical_json_is_sorted_compact_and_round_trips_floats() -> None:
    doc = {"b": 0.1, "a": [1, 2.0, -0.0, 1e-300, True, None], "é": "ü"}
    assert canonical_json(doc) == (b'{"a":[1,2.0,-0.0,1e-300,true,null],"b":0.1,'
                                   b'"\\u00e9":"\\u00fc"}')
    again = json.loads(json.dumps(doc, indent=4))
    assert canonical_json(again) == canonical_json(doc)
    with pytest.raises(ValueError, match="no JSON form"):
        canonical_json({"x": float("nan")})
    with pytest.raises(TypeError, match="not JSON data"):
        canonical_json({"x": np.float64(1.0).view(np.int64)})


def test_digest_block_is_the_documented_hash(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", np.arange(4.0))
    write_stage_json(tmp_path / "s.json", {"x": np.float64(1.5), "n": np.int64(3),
                                           "v": np.array([1.0, np.inf])}, files=["a.npy"])
    doc = json.loads((tmp_path / "s.json").read_text())
    npy_sha = _sha((tmp_path / "a.npy").read_bytes())
    body = b'{"n":3,"v":[1.0,null],"x":1.5}'
    files = b'{"a.npy":"' + npy_sha.encode() + b'"}'
    assert doc["digest"] == {"algorithm": "sha256", "files": {"a.npy": npy_sha},
                             "value": _sha(DIGEST_TAG + body + b"\n" + files)}
    # key order and indentation do not matter, values do
    (tmp_path / "s.json").write_text(json.dumps(dict(reversed(list(doc.items())))))
    assert read_stage_json(tmp_path / "s.json", committed=False)["x"] == 1.5


@pytest.mark.parametrize(("content", "message"), [
    (b"", r"s\.json: is empty"),
    (b'{"x": 1, "digest": {"alg', r"s\.json: truncated \(.*: line 1 column 21\)"),
    (b"\x89PNG\r\n\x1a\n\x00\x00", r"s\.json: is a binary file"),
    ('{"x": "caf\u00e9"}'.encode("latin-1"), r"s\.json: not UTF-8 text \(byte 0xe9 at offset 10\)"),
    (b"[1, 2]", r"s\.json: expected a JSON object, got a list"),
    (b'{"x": NaN}', r"s\.json: not valid JSON \(NaN is not JSON\)"),
    (b'{"x": 1} x', r"s\.json: not valid JSON \(Extra data"),
    (b'{"x": 1}', r"s\.json: field 'digest': missing"),
    (b'{"x": 1, "digest": {"algorithm": "md5", "value": "0"}}', r"field 'digest': expected"),
])
def test_damaged_files_are_refused(tmp_path: Path, content: bytes, message: str) -> None:
    (tmp_path / "s.json").write_bytes(content)
    with pytest.raises(StageFileError, match=message):
        read_stage_json(tmp_path / "s.json", committed=False)


def test_an_edit_or_a_replaced_array_is_refused(tmp_path: Path) -> None:
    _write_plan(tmp_path, 1)
    path = tmp_path / "plan.json"
    assert read_stage_json(path, committed=False)["version"] == 1
    doc = json.loads(path.read_text())
    doc["duration"] = 0.2
    path.write_text(json.dumps(doc))
    with pytest.raises(StageFileError, match=r"plan\.json: field 'digest': the content does "
                                             r"not match its digest"):
        read_stage_json(path, committed=False)
    _write_plan(tmp_path, 1)
    np.savez(tmp_path / "trajectory.npz", t=np.zeros(5))
    with pytest.raises(StageFileError, match=r"plan\.json: field 'digest\.files': "
                                             r"trajectory\.npz is not the file it was written"):
        read_stage_json(path, committed=False)
    (tmp_path / "trajectory.npz").unlink()
    with pytest.raises(StageFileError, match=r"trajectory\.npz is missing beside it"):
        read_stage_json(path, committed=False)


def test_named_files_must_be_plain_names(tmp_path: Path) -> None:
    with pytest.raises(StageFileError, match=r"'\.\./x' is not the name of a file beside it"):
        write_stage_json(tmp_path / "s.json", {}, files=["../x"])


def test_typed_fields_name_file_and_field() -> None:
    doc = StageDoc({"restart": {"r": "fast", "m": 3, "valid": True}, "r": 0.5, "big": None,
                    "domain": {"lower": [0, -1.5, None]}, "flag": 1}, "out/plan.json")
    with pytest.raises(StageFileError, match=r"^out/plan\.json: field 'restart\.r': expected "
                                             r"a number, got str 'fast'$"):
        doc.number("restart.r")
    assert doc.number("r", positive=True) == 0.5
    assert doc.section("restart").integer("m", minimum=1) == 3
    assert doc.boolean("restart.valid") is True and doc.boolean("restart.other", False) is False
    assert doc.optional_number("big") is None and doc.optional_number("absent") is None
    np.testing.assert_array_equal(doc.vector("domain.lower", 3, allow_null=True)[:2], [0, -1.5])
    with pytest.raises(StageFileError, match=r"field 'domain\.lower\[2\]': expected a number, "
                                             r"got null"):
        doc.vector("domain.lower")
    with pytest.raises(StageFileError, match=r"field 'big': expected a number, got null"):
        doc.number("big")
    with pytest.raises(StageFileError, match=r"field 'restart\.c1': missing field"):
        doc.section("restart").number("c1")
    with pytest.raises(StageFileError, match=r"field 'r': expected an object, got a number"):
        doc.number("r.value")
    with pytest.raises(StageFileError, match=r"field 'flag': expected true or false, got int 1"):
        doc.boolean("flag")
    with pytest.raises(StageFileError, match=r"field 'r': expected an integer, got float 0\.5"):
        doc.integer("r")
    with pytest.raises(StageFileError, match=r"field 'restart\.m': must be >= 4, got 3"):
        doc.integer("restart.m", minimum=4)


# -------------------------------------------------------------------------- commit


def test_commit_writes_a_manifest_of_every_file(tmp_path: Path) -> None:
    dest = tmp_path / "out"
    old = os.umask(0o022)
    try:
        with output_dir(dest, stage="plan") as stage:
            assert stage.parent == dest and stage.name.startswith(STAGING_PREFIX)
            _write_plan(stage, 1)
    finally:
        os.umask(old)
    man = json.loads((dest / MANIFEST).read_text())
    assert sorted(man["files"]) == sorted(PLAN_FILES)
    for name in PLAN_FILES:
        data = (dest / name).read_bytes()
        assert man["files"][name] == {"sha256": _sha(data), "bytes": len(data), "stage": "plan"}
    assert (dest / "plan.json").stat().st_mode & 0o777 == 0o644
    assert (dest / MANIFEST).stat().st_mode & 0o777 == 0o644
    assert check_stage(dest, "plan") == sorted(PLAN_FILES)
    assert read_stage_json(dest / "plan.json").number("restart.r") == 0.25
    assert verified_file(dest / "trajectory.npz") == dest / "trajectory.npz"
    assert sorted(p.name for p in dest.iterdir()) == sorted((*PLAN_FILES, MANIFEST))


def test_readers_require_the_manifest(tmp_path: Path) -> None:
    _write_plan(tmp_path, 1)
    with pytest.raises(StageFileError, match=rf"plan\.json: no {MANIFEST} beside it"):
        read_stage_json(tmp_path / "plan.json")
    dest = tmp_path / "out"
    with output_dir(dest, stage="plan") as stage:
        _write_plan(stage, 1)
    (dest / "trajectory.csv").write_text("t,q\n0,9\n")
    with pytest.raises(StageFileError, match=rf"trajectory\.csv: does not match {MANIFEST}"):
        check_stage(dest, "plan")
    (dest / "extra.json").write_bytes((dest / "plan.json").read_bytes())
    with pytest.raises(StageFileError, match=rf"extra\.json: not recorded in {MANIFEST}"):
        read_stage_json(dest / "extra.json")


def test_stages_share_the_folder_and_report(tmp_path: Path) -> None:
    dest = tmp_path / "out"
    with output_dir(dest, stage="certify") as stage:
        write_stage_json(stage / "certificate.json", {"r": 0.5})
        (stage / "report.md").write_text("# Report\n\n## Certificate\n")
        (stage / "domain.png").write_bytes(b"png1")
    with output_dir(dest, stage="plan") as stage:
        _write_plan(stage, 1)
    with output_dir(dest, stage="certify") as stage:  # again, without its PNG
        write_stage_json(stage / "certificate.json", {"r": 0.4})
    assert check_stage(dest, "certify") == ["certificate.json"]
    assert check_stage(dest, "plan") == sorted(PLAN_FILES)  # report.md: written by plan
    assert read_stage_json(dest / "certificate.json")["r"] == 0.4
    assert (dest / "domain.png").read_bytes() == b"png1"  # kept, as before, but unlisted
    with pytest.raises(StageFileError, match="not recorded"):
        verified_file(dest / "domain.png")


def test_failure_and_interrupt_leave_the_old_result(tmp_path: Path) -> None:
    dest = tmp_path / "out"
    with output_dir(dest, stage="plan") as stage:
        _write_plan(stage, 1)
    before = _snapshot(dest) | {MANIFEST: (dest / MANIFEST).read_bytes()}
    for exc in (ValueError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), output_dir(dest, stage="plan") as stage:
            _write_plan(stage, 2)
            raise exc
        assert _snapshot(dest) | {MANIFEST: (dest / MANIFEST).read_bytes()} == before
        assert not list(dest.glob(STAGING_PREFIX + "*"))


def _old_and_new(tmp_path: Path) -> tuple[dict[str, bytes], dict[str, bytes]]:
    """The snapshots of version 1 and version 2 of the plan stage."""
    snaps = []
    for version in (1, 2):
        ref = tmp_path / f"ref{version}"
        with output_dir(ref, stage="plan") as stage:
            _write_plan(stage, version)
        snaps.append(_snapshot(ref))
    return snaps[0], snaps[1]


#: Renames of one commit of the plan stage: manifest into staging, 5 files, manifest out.
N_RENAMES = 1 + len(PLAN_FILES) + 1


def _assert_old_or_new(dest: Path, k: int, old: dict[str, bytes],
                       new: dict[str, bytes]) -> None:
    # without recovery a reader either sees the complete old result or refuses
    try:
        check_stage(dest, "plan", recover=False)
        assert _snapshot(dest) in (old, new), f"mixed result after interruption at {k}"
    except StageFileError as exc:
        assert "does not match" in str(exc)
    # the next reader (or run) finishes the commit, or the old result stays
    doc = read_stage_json(dest / "plan.json")
    assert check_stage(dest, "plan") == sorted(PLAN_FILES)
    assert _snapshot(dest) == (old if k == 0 else new), f"interrupted at rename {k}"
    assert doc["version"] == (1 if k == 0 else 2)
    assert not list(dest.glob(STAGING_PREFIX + "*"))


@pytest.mark.parametrize("k", range(N_RENAMES + 1))
def test_failure_at_every_rename(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                 k: int) -> None:
    old, new = _old_and_new(tmp_path)
    dest = tmp_path / "out"
    with output_dir(dest, stage="plan") as stage:
        _write_plan(stage, 1)
    real = os.replace
    calls = []

    def failing(src: str | Path, dst: str | Path) -> None:
        calls.append(dst)
        if len(calls) > k:
            raise OSError(5, "Input/output error")
        real(src, dst)

    def commit() -> None:
        with output_dir(dest, stage="plan") as stage:
            _write_plan(stage, 2)
            monkeypatch.setattr(os, "replace", failing)

    if k < N_RENAMES:
        with pytest.raises(OutputError, match="could not be moved into place"):
            commit()
    else:
        commit()
    monkeypatch.setattr(os, "replace", real)
    assert len(calls) >= min(k + 1, N_RENAMES)
    _assert_old_or_new(dest, k, old, new)


KILLER = """
import os, signal, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_io_commit import _write_plan
from robocert import io
k = int(sys.argv[2])
real, count = os.replace, [0]

def killing(src, dst):
    if count[0] == k:
        os.kill(os.getpid(), signal.SIGKILL)
    count[0] += 1
    real(src, dst)

with io.output_dir(sys.argv[1], stage="plan") as stage:
    _write_plan(stage, 2)
    if k < 0:
        print("ready", flush=True)
        signal.pause()
    os.replace = killing
"""


def _killer(tmp_path: Path) -> Path:
    script = tmp_path / "killer.py"
    script.write_text(KILLER.format(tests=str(Path(__file__).parent)))
    return script


@pytest.mark.parametrize("k", range(N_RENAMES + 1))
def test_sigkill_at_every_rename(tmp_path: Path, k: int) -> None:
    old, new = _old_and_new(tmp_path)
    dest = tmp_path / "out"
    with output_dir(dest, stage="plan") as stage:
        _write_plan(stage, 1)
    proc = subprocess.run([sys.executable, str(_killer(tmp_path)), str(dest), str(k)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == (-signal.SIGKILL if k < N_RENAMES else 0), proc.stderr
    if k < N_RENAMES:
        assert list(dest.glob(STAGING_PREFIX + "*"))  # left behind by the kill
    _assert_old_or_new(dest, k, old, new)


def test_leftovers_of_a_killed_stage_are_removed_by_the_next_run(tmp_path: Path) -> None:
    dest = tmp_path / "out"
    with output_dir(dest, stage="plan") as stage:
        _write_plan(stage, 1)
    before = _snapshot(dest)
    proc = subprocess.Popen([sys.executable, str(_killer(tmp_path)), str(dest), "-1"],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        busy = list(dest.glob(STAGING_PREFIX + "*"))
        assert len(busy) == 1
        recover_output_dir(dest)  # its process is alive: kept
        with output_dir(dest, stage="certify") as stage:
            write_stage_json(stage / "certificate.json", {"r": 0.5})
        assert busy[0].is_dir()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert busy[0].is_dir() and _snapshot(dest) == before
    with output_dir(dest, stage="certify") as stage:
        write_stage_json(stage / "certificate.json", {"r": 0.5})
    assert not busy[0].exists() and _snapshot(dest) == before
    assert check_stage(dest, "plan") == sorted(PLAN_FILES)


def test_write_json_mode_follows_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o640
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "b.json", {"x": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "b.json").stat().st_mode & 0o777 == 0o644


def test_a_stage_may_not_write_the_manifest(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match=f"may not write {MANIFEST}"), \
            output_dir(tmp_path / "out") as stage:
        (stage / MANIFEST).write_text("{}")
    assert not (tmp_path / "out").exists()
    assert io.MANIFEST == MANIFEST


def test_staging_folders_of_another_host_are_kept_until_old(tmp_path: Path) -> None:
    dest = tmp_path / "out"
    dest.mkdir()
    foreign = dest / f"{STAGING_PREFIX}00000000-1-5-abcdef"
    foreign.mkdir()
    (foreign / "plan.json").write_text("{}")
    recover_output_dir(dest)
    assert foreign.is_dir()
    old = foreign.stat().st_mtime - io.FOREIGN_MAX_AGE - 10.0
    os.utime(foreign, (old, old))
    recover_output_dir(dest)
    assert not foreign.exists()
