"""Every example script listed in examples/README.md runs to completion."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LISTED = re.findall(r"`(examples/[\w/]+\.py)`", (ROOT / "examples" / "README.md").read_text())


def test_every_script_is_listed() -> None:
    scripts = {str(p.relative_to(ROOT)) for p in (ROOT / "examples").glob("*.py")}
    assert scripts == set(LISTED)


@pytest.mark.parametrize("script", LISTED)
def test_example_runs(script: str, tmp_path: Path) -> None:
    env = dict(os.environ, MPLBACKEND="Agg", ROBOCERT_EXAMPLE_OUT=str(tmp_path),
               PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(ROOT / script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip(), "an example prints what it shows"
