"""Output folders: never half-written, clear errors when they cannot be written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from robocert.cli import main
from robocert.errors import OutputError, RobotFileError
from robocert.io import MANIFEST, output_dir, read_json, write_json


def test_success_moves_files_and_keeps_others(tmp_path: Path) -> None:
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "certificate.json").write_text("{}")
    with output_dir(dest) as stage:
        write_json(stage / "plan.json", {"duration": 0.5, "nan": float("nan")})
    assert read_json(dest / "plan.json") == {"duration": 0.5, "nan": None}
    assert (dest / "certificate.json").read_text() == "{}"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging folder left
    assert sorted(p.name for p in dest.iterdir()) == ["certificate.json", "plan.json", MANIFEST]
    assert list(read_json(dest / MANIFEST)["files"]) == ["plan.json"]  # what was committed
    old = os.umask(0o022)
    try:
        with output_dir(dest) as stage:
            write_json(stage / "plan.json", {"duration": 0.25})
    finally:
        os.umask(old)
    assert (dest / "plan.json").stat().st_mode & 0o777 == 0o644  # like the other outputs


def test_failure_leaves_nothing_behind(tmp_path: Path) -> None:
    dest = tmp_path / "new" / "deeper" / "out"
    with pytest.raises(RobotFileError), output_dir(dest) as stage:
        (stage / "half.json").write_text("{")
        raise RobotFileError("x.toml", "link 1", "mass", "boom")
    assert list(tmp_path.iterdir()) == []


def test_out_is_a_file_or_unwritable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "afile"
    afile.write_text("")
    with pytest.raises(OutputError, match=r"afile: cannot write the outputs here: it is a file"):
        with output_dir(afile):
            pass
    assert main(["certify", "examples/robots/rr.toml", "--out", str(afile / "sub")]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and "Traceback" not in err
    assert main(["certify", "examples/robots/rr.toml", "--out", str(afile)]) == 2
    assert "it is a file, not a folder" in capsys.readouterr().err


def test_stages_record_their_names_in_the_manifest(tmp_path: Path) -> None:
    # certify, plan and simulate commit under their own names, and the JSON they write
    # carries its digest (simulation.json naming simulation.npz)
    from robocert.io import read_stage_json

    out = tmp_path / "out"
    assert main(["certify", "examples/robots/rr.toml", "--out", str(out)]) == 0
    files = read_json(out / MANIFEST)["files"]
    assert files["certificate.json"]["stage"] == "certify"
    sim_out = tmp_path / "sim"
    assert main(["simulate", "examples/tasks/pendulum_pd_ff.toml", "--out", str(sim_out),
                 "--set", "simulate.t_end=1.0"]) == 0
    files = read_json(sim_out / MANIFEST)["files"]
    assert files["simulation.json"]["stage"] == files["simulation.npz"]["stage"] == "simulate"
    sim = read_stage_json(sim_out / "simulation.json")
    assert sim["digest"]["files"]["simulation.npz"] == files["simulation.npz"]["sha256"]
