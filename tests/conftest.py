"""Shared fixtures: paths of the bundled examples and a per-session compile cache.

Property tests draw their examples deterministically (the hypothesis profile ``default``:
same checkout, same examples, no example database), so a run of the suite is reproducible;
``ROBOCERT_HYPOTHESIS=explore`` draws new examples on every run and keeps the failing ones.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("ROBOCERT_HYPOTHESIS", "default"))

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "examples" / "robots"
TASKS = ROOT / "examples" / "tasks"


def pytest_configure(config: pytest.Config) -> None:
    # Compiled model code goes to a cache inside the checkout's ignored build folder.
    os.environ.setdefault("ROBOCERT_CACHE", str(ROOT / "build" / "cache"))
    os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def robots_dir() -> Path:
    return ROBOTS


@pytest.fixture(scope="session")
def tasks_dir() -> Path:
    return TASKS
