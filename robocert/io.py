"""Outputs that are never half-written, and JSON a person can read.

:func:`output_dir` stages every file of a stage in a temporary folder next to
the destination and moves them into place only when the stage succeeds; on an
error the staging folder is removed and the destination is left as it was.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from robocert.errors import OutputError

__all__ = ["output_dir", "check_output_dir", "write_json", "read_json", "to_jsonable",
           "append_report_section"]


def to_jsonable(obj: Any) -> Any:
    """Convert numpy values, tuples and paths; non-finite floats become None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        val = float(obj)
        return val if math.isfinite(val) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (atomically: temp file then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(to_jsonable(obj), fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_json(path: str | Path) -> Any:
    with Path(path).open() as fh:
        return json.load(fh)


def append_report_section(dest: str | Path, stage: str | Path, heading: str, section: str,
                          title: str) -> Path:
    """Write ``stage/report.md``: the current report cut at ``heading``, then ``section``.

    The current report is ``stage/report.md`` when this stage already wrote one
    (e.g. the plan certified its domain first), else ``dest/report.md``.

    Stages run in the order of the data flow (certify, plan, simulate), so a
    stage's section replaces its own earlier one and drops those of the stages
    after it, which were computed from what it replaces.
    """
    old_path = Path(stage) / "report.md"
    if not old_path.is_file():
        old_path = Path(dest) / "report.md"
    old = old_path.read_text() if old_path.is_file() else f"# Report: {title}\n\n"
    if heading in old:
        old = old[:old.index(heading)].rstrip() + "\n\n"
    out = Path(stage) / "report.md"
    out.write_text(old + section)
    return out


def _check_writable(dest: Path) -> list[Path]:
    """Check ``dest`` can become an output folder; return the parents that must be created."""
    if dest.exists() and not dest.is_dir():
        raise OutputError(dest, "it is a file, not a folder")
    missing = []
    parent = dest.parent
    while not parent.exists():
        missing.append(parent)
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(dest, f"{parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(dest, f"{parent} is not writable")
    return missing


def check_output_dir(dest: str | Path) -> None:
    """Fail early (before any computation) when ``dest`` cannot be written."""
    _check_writable(Path(dest))


@contextmanager
def output_dir(dest: str | Path) -> Iterator[Path]:
    """Stage a stage's outputs; move them into ``dest`` only if the block succeeds.

    Yields the staging folder: write every output there. Files already in
    ``dest`` that the stage does not write are kept (so ``plan`` can add to the
    folder holding the certificate). On failure the staging folder and any
    parent folders created for it are removed.

    Raises:
        OutputError: ``dest`` is a file, or its parent cannot be written.
    """
    dest = Path(dest)
    created = _check_writable(dest)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    except OSError as exc:
        raise OutputError(dest, exc.strerror or str(exc)) from None
    done = False
    try:
        yield stage
        dest.mkdir(parents=True, exist_ok=True)
        for item in sorted(stage.iterdir()):
            target = dest / item.name
            if item.is_dir() and target.exists():
                shutil.rmtree(target)
            os.replace(item, target)
        done = True
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if not done:
            for folder in created:  # innermost first
                with contextlib.suppress(OSError):
                    folder.rmdir()
