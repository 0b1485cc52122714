"""Which robot and settings a stage's file was computed for.

Every ``certificate.json`` carries a ``source`` block: the robot file, the
SHA-256 of its bytes and of the task sections it depends on. A later stage
reading a certificate from the output folder checks the block against its own
task and refuses a certificate computed for another robot or other settings,
instead of silently certifying against the wrong numbers.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from robocert.errors import CertificateError
from robocert.tasks import Task

__all__ = ["source_block", "check_source", "CERTIFY_SECTIONS"]

#: Task sections a certificate depends on.
CERTIFY_SECTIONS = ("certify", "domain")


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def source_block(task: Task, sections: tuple[str, ...] = CERTIFY_SECTIONS) -> dict[str, Any]:
    """The ``source`` block for a file computed from ``task``'s robot and ``sections``."""
    settings = {name: task.sections.get(name, {}) for name in sections}
    return {
        "robot_file": str(Path(task.robot_path).resolve()),
        "robot_sha256": _sha(Path(task.robot_path).read_bytes()),
        "sections": list(sections),
        "settings_sha256": _sha(json.dumps(settings, sort_keys=True, default=str).encode()),
    }


def check_source(doc: dict[str, Any], task: Task, path: str | Path) -> None:
    """Raise :class:`CertificateError` unless ``doc`` was computed for this task's robot.

    Args:
        doc: the parsed JSON (a certificate).
        task: the task of the stage that wants to use it.
        path: where ``doc`` was read from (for the message).
    """
    src = doc.get("source")
    if not isinstance(src, dict):
        raise CertificateError(f"{path}: has no 'source' block, so it cannot be matched to "
                               f"{task.robot_path}; run robocert certify into this folder again")
    want = source_block(task, tuple(src.get("sections", CERTIFY_SECTIONS)))
    if src.get("robot_sha256") != want["robot_sha256"]:
        raise CertificateError(
            f"{path}: certifies the robot file {src.get('robot_file')}, not {want['robot_file']} "
            "(or that file changed since); use another --out folder or certify again")
    if src.get("settings_sha256") != want["settings_sha256"]:
        raise CertificateError(
            f"{path}: was computed with other [{'], ['.join(want['sections'])}] settings than "
            f"{task.source}; use another --out folder or certify again")
