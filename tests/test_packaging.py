"""The wheel installs one import name, ``robocert``, plus the ``robocert`` console script."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # Build from a copy of the sources: a build/ folder left in the checkout would
    # otherwise lend the wheel stale files.
    src = tmp_path_factory.mktemp("src") / "robocert"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "out", "__pycache__", "*.egg-info", ".*_cache", ".hypothesis"))
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                           "--wheel-dir", str(out), str(src)],
                          capture_output=True, text=True, check=False, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (whl,) = out.glob("robocert-*.whl")
    return whl


def test_wheel_holds_only_robocert(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    dist_info = {t for t in tops if t.endswith(".dist-info")}
    assert tops - dist_info == {"robocert"}
    for expected in ("robocert/dynamics/serial.py", "robocert/certifier/domain.py",
                     "robocert/planner/timing.py", "robocert/py.typed",
                     "robocert/report/seeds.toml"):
        assert expected in names, expected
    assert any(n.startswith("robocert/report/templates/") and n.endswith(".j2") for n in names)
    # every source module and data file of the checkout is in the wheel (no forgotten package)
    folders = {"robocert": "robocert", "dynamics": "robocert/dynamics",
               "certifier": "robocert/certifier", "planner": "robocert/planner"}
    for folder, inside in folders.items():
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".j2", ".toml") and "__pycache__" not in path.parts:
                rel = path.relative_to(ROOT / folder).as_posix()
                assert f"{inside}/{rel}" in names, f"{folder}/{rel} is missing from the wheel"
    (info,) = dist_info
    entry = zipfile.ZipFile(wheel).read(f"{info}/entry_points.txt").decode()
    assert "robocert = robocert.cli:main" in entry
    top_level = [n for n in names if n.endswith("top_level.txt")]
    if top_level:
        assert zipfile.ZipFile(wheel).read(top_level[0]).decode().split() == ["robocert"]


def test_installed_wheel_imports_from_its_own_folder(wheel: Path, tmp_path: Path) -> None:
    target = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet",
                           "--target", str(target), str(wheel)],
                          capture_output=True, text=True, check=False, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    installed = {p.name for p in target.iterdir()} - {"bin"}
    assert {n for n in installed if not n.endswith(".dist-info")} == {"robocert"}
    assert (target / "bin" / "robocert").exists()
    code = ("import robocert.dynamics.serial as s, robocert.certifier.domain as d, "
            "robocert.planner.timing as t, robocert.report.seeds as r, "
            "robocert.demo as m, robocert.tasks as k; "
            "print(s.__file__); print(d.__file__); print(t.__file__); "
            "print(m.DEMO_TASK); print(k.load_task(m.DEMO_TASK).robot_path); "
            "print(len(r.load_seeds()[1]))")
    env = dict(os.environ, PYTHONPATH=str(target))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    *files, n_values = proc.stdout.split()
    assert all(Path(f).is_relative_to(target) for f in files), files
    assert all(Path(f).is_file() for f in files), files
    assert int(n_values) > 0
