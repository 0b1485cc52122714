"""The CLI checks --out before any computation, and Ctrl-C / SIGTERM end it cleanly."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from robocert import stages
from robocert.cli import main
from robocert.errors import OutputError, StageFileError
from robocert.io import (
    MANIFEST,
    STAGING_PREFIX,
    check_output_dir,
    output_dir,
    read_stage_json,
    write_stage_json,
)

ROOT = Path(__file__).resolve().parents[1]
RR = str(ROOT / "examples" / "robots" / "rr.toml")


@pytest.fixture
def no_stage(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """Replace the certify stage by a recorder: a refused --out must never reach it."""
    calls: list[Path] = []
    monkeypatch.setattr(stages, "certify", lambda task, out: calls.append(out))
    return calls


def _refused(out: str, message: str, capsys: pytest.CaptureFixture[str],
             calls: list[Path]) -> None:
    assert main(["certify", RR, "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err
    assert calls == []


def test_empty_and_root_out_are_refused(capsys: pytest.CaptureFixture[str],
                                        no_stage: list[Path]) -> None:
    _refused("", "robocert: error: --out '': cannot write the outputs here: an empty folder "
                 "name", capsys, no_stage)
    _refused("/", "robocert: error: /: cannot write the outputs here: it is the root folder /",
             capsys, no_stage)
    _refused("/tmp/..", "it is the root folder /", capsys, no_stage)
    with pytest.raises(OutputError, match="empty folder name"):
        check_output_dir("")


def test_dangling_symlink_and_file_are_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               no_stage: list[Path]) -> None:
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "gone")
    _refused(str(link), f"{link}: cannot write the outputs here: it is a symbolic link to "
                        f"{tmp_path / 'gone'}, which does not exist", capsys, no_stage)
    _refused(str(link / "sub"), "which does not exist", capsys, no_stage)
    afile = tmp_path / "afile"
    afile.write_text("")
    _refused(str(afile), "it is a file, not a folder", capsys, no_stage)
    assert not (tmp_path / "gone").exists()
    good = tmp_path / "real"
    good.mkdir()
    (tmp_path / "good_link").symlink_to(good)
    assert main(["certify", RR, "--out", str(tmp_path / "good_link")]) == 0
    assert no_stage == [tmp_path / "good_link"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  no_stage: list[Path]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _refused(str(ro), f"{ro} is not writable", capsys, no_stage)
        _refused(str(ro / "sub"), f"{ro} is not writable", capsys, no_stage)
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("folder", ["/proc/self", "/sys"])
def test_unwritable_file_system_is_refused_even_for_root(
        folder: str, capsys: pytest.CaptureFixture[str], no_stage: list[Path]) -> None:
    if not Path(folder).is_dir():
        pytest.skip(f"no {folder}")
    try:
        fd = os.open(Path(folder) / f"probe-{uuid.uuid4().hex}", os.O_CREAT | os.O_WRONLY)
    except OSError:
        pass
    else:  # pragma: no cover - a writable /proc or /sys
        os.close(fd)
        pytest.skip(f"{folder} is writable here")
    _refused(folder, f"{folder}: cannot write the outputs here: {folder} is not writable",
             capsys, no_stage)
    _refused(f"{folder}/robocert-out", "is not writable", capsys, no_stage)


def test_out_on_another_file_system_never_renames_across(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    shm = Path("/dev/shm")
    if not shm.is_dir() or os.stat(shm).st_dev == os.stat(tmp_path).st_dev:
        pytest.skip("no second file system at /dev/shm")
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # temp files elsewhere must not matter
    real = os.replace

    def same_device(src: str | Path, dst: str | Path) -> None:
        assert os.stat(src).st_dev == os.stat(Path(dst).parent).st_dev, (src, dst)
        real(src, dst)

    monkeypatch.setattr(os, "replace", same_device)
    target = shm / f"robocert-test-{uuid.uuid4().hex}"
    # a new folder on the other file system, and an existing one reached through a link
    # from this one (its parent is then on another file system than itself)
    link = tmp_path / "out"
    try:
        for dest in (target / "new", link):
            check_output_dir(dest)
            with output_dir(dest, stage="certify") as stage:
                write_stage_json(stage / "certificate.json", {"r": 0.5})
                (stage / "report.md").write_text("# Report\n")
            assert read_stage_json(dest / "certificate.json")["r"] == 0.5
            assert sorted(p.name for p in dest.iterdir()) == [
                "certificate.json", "report.md", MANIFEST]
            if not link.exists():
                (target / "linked").mkdir()
                link.symlink_to(target / "linked")
        assert (target / "linked" / "certificate.json").is_file()
    finally:
        shutil.rmtree(target, ignore_errors=True)


def test_stage_file_errors_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "certificate.json").write_bytes(b'{"r": 0.5, "dig')

    def stage(task: object, dest: Path) -> None:
        read_stage_json(dest / "certificate.json")

    monkeypatch.setattr(stages, "plan", stage)
    assert main(["plan", RR, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"robocert: error: {out / 'certificate.json'}: truncated (Unterminated "
                   "string starting at: line 1 column 12); run the stage again\n")
    with pytest.raises(StageFileError):
        stage(None, out)


def test_keyboard_interrupt_exits_130_with_one_line(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"

    def interrupted(task: object, dest: Path) -> None:
        with output_dir(dest, stage="certify") as stage:
            write_stage_json(stage / "certificate.json", {"r": 0.5})
            raise KeyboardInterrupt

    monkeypatch.setattr(stages, "certify", interrupted)
    assert main(["certify", RR, "--out", str(out)]) == 130
    assert capsys.readouterr().err == "robocert: interrupted\n"
    assert not out.exists()


SLOW_STAGE = """
import sys, time
from pathlib import Path
from robocert import cli, io, stages

def slow(task, out):
    with io.output_dir(out, stage="certify") as stage:
        io.write_stage_json(stage / "certificate.json", {"r": 0.25})
        print("ready", flush=True)
        time.sleep(120)

stages.certify = slow
sys.exit(cli.main(["certify", sys.argv[1], "--out", sys.argv[2]]))
"""


@pytest.mark.parametrize(("sig", "code", "line"), [
    (signal.SIGINT, 130, "robocert: interrupted\n"),
    (signal.SIGTERM, 143, "robocert: terminated\n"),
])
def test_signal_during_a_long_stage(tmp_path: Path, sig: signal.Signals, code: int,
                                    line: str) -> None:
    out = tmp_path / "out"
    with output_dir(out, stage="certify") as stage:
        write_stage_json(stage / "certificate.json", {"r": 0.5})
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    script = tmp_path / "slow.py"
    script.write_text(SLOW_STAGE)
    # the default SIGINT disposition in the child even when this run ignores SIGINT (as
    # a shell does for background jobs; Python then installs no handler of its own)
    proc = subprocess.Popen([sys.executable, str(script), RR, str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        assert len(list(out.glob(STAGING_PREFIX + "*"))) == 1
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert err == line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # staging removed
    assert read_stage_json(out / "certificate.json")["r"] == 0.5
