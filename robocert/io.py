"""Outputs that are never half-written, and JSON a person can read.

A stage (certify, plan, simulate) writes every file into a staging folder
made by :func:`output_dir` and commits them all at once when it succeeds; on
an error (or Ctrl-C) the staging folder is removed and the output folder is
left as it was.

How a stage's result becomes visible all at once. The staging folder lies
INSIDE the output folder (``<out>/.robocert-staging-...``), so no rename ever
crosses a file system. The folder keeps one manifest, ``robocert.manifest.json``
(:data:`MANIFEST`): every committed file with its SHA-256, its size and the
stage that wrote it (the stages share ``report.md``, and ``plan`` may write
``certificate.json``, so one manifest per folder, not per stage). A commit

1. hashes the staged files and writes the merged manifest INTO the staging
   folder; the rename that puts it there is the commit point: a staging
   folder holding a manifest is committed, one without is abandoned;
2. renames the staged files into the output folder one at a time, the file
   names users read (certificate.json, report.md, plan.json, trajectory.npz,
   trajectory.csv, simulation.json, simulation.npz, the PNGs) at the top of
   ``--out`` as before;
3. renames the manifest into the output folder, last, and removes the
   staging folder.

A process killed (SIGKILL) at any rename leaves either no committed staging
folder (the old result is intact and matches the old manifest) or a committed
one; :func:`recover_output_dir`, which every later run and reader calls first,
then finishes its renames (roll forward). Readers (:func:`read_stage_json`,
:func:`verified_file`, :func:`check_stage`) require the manifest and check
every file they use against it, so without that recovery (a read-only folder)
a half-moved result is refused, never mixed. Commits and recovery hold an
exclusive ``flock`` on the output folder. Abandoned staging folders are
removed when their process is gone (pid and process start time in the name).

Stage JSON files also carry their own ``digest`` block
(:mod:`robocert.provenance`), written by :func:`write_stage_json`; typed
access to their fields with messages naming file and field is
:class:`StageDoc`.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from robocert.errors import OutputError, StageFileError
from robocert.fields import read_input_bytes
from robocert.provenance import (
    DIGEST_ALGORITHM,
    StageDoc,
    check_digest,
    digest_block,
    file_sha256,
    parse_stage_bytes,
)

__all__ = ["output_dir", "check_output_dir", "write_json", "read_json", "to_jsonable",
           "append_report_section", "write_stage_json", "read_stage_json", "verified_file",
           "check_stage", "recover_output_dir", "StageDoc", "MANIFEST", "STAGING_PREFIX"]

#: The manifest of an output folder: every committed file, its SHA-256 and stage.
MANIFEST = "robocert.manifest.json"
#: Name prefix of staging folders inside an output folder.
STAGING_PREFIX = ".robocert-staging-"
#: Format tag of the manifest.
MANIFEST_FORMAT = "robocert-manifest/1"
#: Staging folders of another host are removed only when older than this (s).
FOREIGN_MAX_AGE = 24 * 3600.0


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


def _file_mode() -> int:
    """Permission bits of a newly created file under the current umask (0644 under 022)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (atomically: temp file then rename), mode as ``open``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _file_mode())
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(to_jsonable(obj), fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_json(path: str | Path) -> Any:
    """Parse a JSON file (no digest or manifest check: see :func:`read_stage_json`)."""
    with Path(path).open(encoding="utf-8") as fh:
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


# --------------------------------------------------------------------- stage JSON files


def write_stage_json(path: str | Path, obj: Any, files: Iterable[str] = ()) -> Path:
    """Write a stage JSON file with its ``digest`` block (:mod:`robocert.provenance`).

    Args:
        path: e.g. ``stage / "plan.json"``.
        obj: the document (converted with :func:`to_jsonable`; a ``digest`` key is replaced).
        files: names of array files beside ``path`` that the document names, written
            completely before this call (e.g. ``("trajectory.npz",)``).
    """
    path = Path(path)
    doc = to_jsonable(obj)
    if not isinstance(doc, dict):
        raise TypeError(f"{path.name}: a stage file holds a JSON object, not "
                        f"{type(doc).__name__}")
    doc.pop("digest", None)
    doc["digest"] = digest_block(doc, path.parent, files)
    return write_json(path, doc)


def _read_bytes(path: Path) -> bytes:
    return read_input_bytes(path, StageFileError, "a JSON file")


def read_stage_json(path: str | Path, *, committed: bool = True) -> StageDoc:
    """Read a stage JSON file and check it: UTF-8 JSON object, digest, manifest.

    Args:
        path: e.g. ``out / "plan.json"``.
        committed: also require the folder's :data:`MANIFEST` to list the file and the
            array files its digest names, with the same SHA-256 (after finishing an
            interrupted commit, :func:`recover_output_dir`). False checks the digest only.

    Raises:
        StageFileError: missing, empty, binary, not UTF-8, truncated, not an object,
            no or a wrong digest, or not the committed file; the message names the file.
    """
    path = Path(path)
    if committed:
        recover_output_dir(path.parent)
    raw = _read_bytes(path)
    doc = parse_stage_bytes(path, raw)
    shas = check_digest(doc, path)
    if committed:
        entries = _committed_entries(path.parent, path)
        _match_entry(entries, path, hashlib.sha256(raw).hexdigest())
        for name, sha in shas.items():
            _match_entry(entries, path.parent / name, sha)
    return StageDoc(doc, path)


def _committed_entries(folder: Path, path: Path) -> dict[str, Any]:
    """The ``files`` of ``folder``'s manifest (``path`` names the file asked for)."""
    man = folder / MANIFEST
    if not man.is_file():
        raise StageFileError(path, "", "", f"no {MANIFEST} beside it, so it cannot be told "
                                           "from a half-written or edited file; run the "
                                           "stage that writes it again")
    doc = read_stage_json(man, committed=False)
    files = doc.get("files")
    if not isinstance(files, dict):
        raise StageFileError(man, "", "files", "expected an object")
    return files


def _match_entry(entries: dict[str, Any], path: Path, sha: str, key: str = "") -> None:
    """Raise unless the manifest ``entries`` record ``path`` (as ``key``) with ``sha``."""
    entry = entries.get(key or path.name)
    if not isinstance(entry, dict):
        raise StageFileError(path, "", "", f"not recorded in {MANIFEST}; run the stage that "
                                           "writes it again")
    if entry.get("sha256") != sha:
        raise StageFileError(path, "", "", f"does not match {MANIFEST} (changed since, or its "
                                           "stage was interrupted); run that stage again")


def verified_file(path: str | Path) -> Path:
    """``path`` after checking it against its folder's manifest (e.g. a trajectory.npz).

    Raises:
        StageFileError: missing, not recorded in the manifest, or changed.
    """
    path = Path(path)
    recover_output_dir(path.parent)
    entries = _committed_entries(path.parent, path)
    try:
        sha = file_sha256(path)
    except FileNotFoundError:
        raise StageFileError(path, "", "", "file not found") from None
    except OSError as exc:
        raise StageFileError(path, "", "", f"cannot be read ({exc.strerror or exc})") from None
    _match_entry(entries, path, sha)
    return path


def check_stage(folder: str | Path, stage: str, *, recover: bool = True) -> list[str]:
    """Check every file the manifest of ``folder`` gives to ``stage``; return their names.

    Raises:
        StageFileError: no manifest, or a file of the stage is missing or changed.
    """
    folder = Path(folder)
    if recover:
        recover_output_dir(folder)
    entries = _committed_entries(folder, folder / MANIFEST)
    names = sorted(k for k, v in entries.items() if isinstance(v, dict)
                   and v.get("stage") == stage)
    for name in names:
        try:
            sha = file_sha256(folder / name)
        except OSError:
            raise StageFileError(folder / name, "", "", "file not found or unreadable; run "
                                                        f"robocert {stage} again") from None
        _match_entry(entries, folder / name, sha, name)
    return names


# ------------------------------------------------------------------- output folders


def _checked_dest(dest: str | Path) -> tuple[Path, list[Path]]:
    """``dest`` as a Path and the missing folders to create for it, innermost first.

    Raises:
        OutputError: empty name, the root folder, a dangling symbolic link, a file,
            or a file where a parent folder should be.
    """
    if isinstance(dest, str) and not dest:
        raise OutputError("--out ''", "an empty folder name; give a folder, e.g. --out out/rr")
    try:
        return _inspect_dest(Path(dest))
    except (OSError, RuntimeError) as exc:  # e.g. no permission to look, a symlink loop
        raise OutputError(dest, getattr(exc, "strerror", None) or str(exc)) from None


def _inspect_dest(dest: Path) -> tuple[Path, list[Path]]:
    if dest.is_symlink() and not dest.exists():
        raise OutputError(dest, f"it is a symbolic link to {os.readlink(dest)}, which does not "
                                "exist")
    resolved = dest.resolve()
    if resolved == Path(resolved.anchor):
        raise OutputError(dest, f"it is the root folder {resolved}; give a folder of its own, "
                                "e.g. --out out/rr")
    if dest.exists() and not dest.is_dir():
        raise OutputError(dest, "it is a file, not a folder")
    missing = [] if dest.exists() else [dest]
    parent = dest.parent
    while not parent.exists():
        if parent.is_symlink():
            raise OutputError(dest, f"{parent} is a symbolic link to {os.readlink(parent)}, "
                                    "which does not exist")
        missing.append(parent)
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(dest, f"{parent} is a file, not a folder")
    return dest, missing


def _probe_writable(folder: Path, dest: Path) -> None:
    """Create and remove a file in ``folder`` (permission bits do not stop root)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".robocert-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(dest, f"{folder} is not writable "
                                f"({exc.strerror or exc})") from None


def check_output_dir(dest: str | Path) -> None:
    """Fail early (before any computation) when ``dest`` cannot be an output folder.

    Refused: ``''``, ``/``, a dangling symbolic link, an existing file (or a file
    as a parent), and a folder in which a file cannot actually be created (a
    read-only folder or file system). Stages stage inside ``dest`` itself, so the
    final renames never cross file systems.

    Raises:
        OutputError: naming the folder and why.
    """
    dest, missing = _checked_dest(dest)
    _probe_writable(missing[-1].parent if missing else dest, dest)


def _proc_start(pid: int) -> str:
    """Start time of process ``pid`` in clock ticks since boot ("" when unknown)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return ""
    return stat[stat.rindex(")") + 2:].split()[19]


def _host_id() -> str:
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def _staging_owner_alive(name: str, path: Path) -> bool:
    """Whether the process that made staging folder ``name`` may still be running."""
    try:
        host, pid_text, start = name[len(STAGING_PREFIX):].split("-")[:3]
        pid = int(pid_text)
    except ValueError:
        host, pid, start = "", -1, ""
    if host != _host_id() or pid <= 0:
        try:
            return time.time() - path.stat().st_mtime < FOREIGN_MAX_AGE
        except OSError:
            return False
    if pid == os.getpid():
        return name in _OWN_STAGING
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    now = _proc_start(pid)
    return not (start and now and start != now)  # same pid, other process: gone


#: Names of the staging folders this process is using now.
_OWN_STAGING: set[str] = set()


@contextmanager
def _folder_lock(folder: Path) -> Iterator[bool]:
    """Hold an exclusive flock on ``folder``; yields False when it cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:  # a file system without locks: go on unlocked
            yield False
            return
        yield True
    finally:
        os.close(fd)


def _committed(staging: Path) -> dict[str, Any] | None:
    """The manifest that commits ``staging``, None when it holds no (valid) manifest."""
    if not (staging / MANIFEST).is_file():
        return None
    try:
        man = read_stage_json(staging / MANIFEST, committed=False)
    except StageFileError:
        return None
    commit = man.get("commit")
    if man.get("format") != MANIFEST_FORMAT or not isinstance(commit, dict) \
            or not isinstance(commit.get("entries"), list):
        return None
    return man


def _roll_forward(dest: Path, staging: Path) -> None:
    """Move a committed staging folder's files into ``dest``, the manifest last."""
    man = _committed(staging)
    if man is None:
        return
    for name in man["commit"]["entries"]:
        if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
            continue
        src, target = staging / name, dest / name
        if not (src.exists() or src.is_symlink()):
            continue  # moved before the interruption
        if src.is_dir() and not src.is_symlink() and target.is_dir() \
                and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(src, target)
    os.replace(staging / MANIFEST, dest / MANIFEST)
    shutil.rmtree(staging, ignore_errors=True)


def _recover_locked(dest: Path) -> None:
    for item in sorted(dest.glob(STAGING_PREFIX + "*")):
        if not item.is_dir() or item.is_symlink() or item.name in _OWN_STAGING:
            continue
        if _committed(item) is not None:
            _roll_forward(dest, item)
        elif not _staging_owner_alive(item.name, item):
            shutil.rmtree(item, ignore_errors=True)


def recover_output_dir(dest: str | Path) -> None:
    """Finish commits a killed stage left in ``dest``; remove its abandoned staging folders.

    Does nothing in a folder that cannot be written (readers then refuse a
    half-moved result through the manifest).
    """
    dest = Path(dest)
    if not dest.is_dir() or not any(dest.glob(STAGING_PREFIX + "*")) \
            or not os.access(dest, os.W_OK):
        return
    with _folder_lock(dest) as locked:
        if locked:
            with contextlib.suppress(OSError, StageFileError, ValueError):
                _recover_locked(dest)


def _staged_entries(staging: Path) -> dict[str, str]:
    """SHA-256 of every staged file, by path relative to ``staging``."""
    shas = {}
    for path in sorted(staging.rglob("*")):
        if path.is_file():
            shas[path.relative_to(staging).as_posix()] = file_sha256(path)
    return shas


def _old_manifest_files(dest: Path) -> dict[str, Any]:
    """The ``files`` of ``dest``'s manifest, {} when there is none or it is damaged."""
    try:
        doc = read_stage_json(dest / MANIFEST, committed=False)
    except StageFileError:
        return {}
    files = doc.get("files")
    return dict(files) if isinstance(files, dict) else {}


def _commit(dest: Path, staging: Path, stage: str) -> None:
    """Write the manifest into ``staging`` (the commit point), then roll it forward."""
    if (staging / MANIFEST).exists():
        raise OutputError(dest, f"a stage may not write {MANIFEST} itself")
    staged = _staged_entries(staging)
    entries = sorted({name.split("/")[0] for name in staged}
                     | {p.name for p in staging.iterdir()})
    files = {k: v for k, v in _old_manifest_files(dest).items()
             if not (stage and isinstance(v, dict) and v.get("stage") == stage)
             and k.split("/")[0] not in entries}
    for name, sha in staged.items():
        files[name] = {"sha256": sha, "bytes": (staging / name).stat().st_size,
                       "stage": stage or None}
    manifest = {"format": MANIFEST_FORMAT, "algorithm": DIGEST_ALGORITHM,
                "files": dict(sorted(files.items())),
                "commit": {"stage": stage or None, "entries": entries,
                           "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}}
    write_stage_json(staging / MANIFEST, manifest)  # its rename is the commit point
    _roll_forward(dest, staging)


@contextmanager
def output_dir(dest: str | Path, *, stage: str = "") -> Iterator[Path]:
    """Stage a stage's outputs; commit them into ``dest`` only if the block succeeds.

    Yields the staging folder (inside ``dest``): write every output there.
    Files already in ``dest`` that the stage does not write are kept (so
    ``plan`` can add to the folder holding the certificate). On failure the
    staging folder and any folders created for it are removed. See the module
    docstring for the commit and :func:`recover_output_dir` for what a later
    run does after a kill.

    Args:
        dest: the output folder.
        stage: the stage's name (``"certify"``, ``"plan"``, ``"simulate"``), recorded in
            the manifest; files the same stage committed before and does not write
            again leave the manifest.

    Raises:
        OutputError: ``dest`` cannot be an output folder (:func:`check_output_dir`),
            or its files could not be moved into place.
    """
    dest, created = _checked_dest(dest)
    try:
        dest.mkdir(parents=True, exist_ok=True)
        recover_output_dir(dest)
        prefix = f"{STAGING_PREFIX}{_host_id()}-{os.getpid()}-{_proc_start(os.getpid())}-"
        staging = Path(tempfile.mkdtemp(prefix=prefix, dir=dest))
    except OSError as exc:
        _remove_created(created)
        raise OutputError(dest, exc.strerror or str(exc)) from None
    _OWN_STAGING.add(staging.name)
    try:
        yield staging
        with _folder_lock(dest):
            try:
                _commit(dest, staging, stage)
            except OSError as exc:
                raise OutputError(dest, f"the outputs could not be moved into place "
                                        f"({exc.strerror or exc}); the next robocert run "
                                        "into this folder finishes or discards them") from exc
    finally:
        _OWN_STAGING.discard(staging.name)
        if _committed(staging) is not None:  # finish now if possible, else the next run does
            with contextlib.suppress(OSError, ValueError), _folder_lock(dest):
                _roll_forward(dest, staging)
        else:
            shutil.rmtree(staging, ignore_errors=True)
            _remove_created(created)


def _remove_created(created: list[Path]) -> None:
    """Remove the folders made for a stage that failed (innermost first, if empty)."""
    for folder in created:
        with contextlib.suppress(OSError):
            folder.rmdir()

