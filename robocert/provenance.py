"""Which robot and settings a stage's file was computed for, that it is intact, its fields.

Every ``certificate.json`` carries a ``source`` block: the robot file, the
SHA-256 of its bytes and of the task sections it depends on. A later stage
reading a certificate from the output folder checks the block against its own
task and refuses a certificate computed for another robot or other settings,
instead of silently certifying against the wrong numbers.

A stage file also carries a ``digest`` block (:func:`digest_block`)::

    "digest": {"algorithm": "sha256", "value": "<hex>",
               "files": {"trajectory.npz": "<hex SHA-256 of its bytes>"}}

``value`` is the SHA-256 of ``DIGEST_TAG``, the canonical JSON of the document
without its ``digest`` key (:func:`canonical_json`: sorted keys, no spaces,
ASCII, floats in Python's shortest round-trip repr, integers as integers), a
newline, and the canonical JSON of ``files``: the SHA-256 of the bytes of
every array file the document names, by file name in the same folder. A
reader re-computes both (:func:`check_digest`) and so refuses an edited, a
truncated or a mismatched file, and a ``plan.json`` whose ``trajectory.npz``
was replaced.

:func:`parse_stage_bytes` turns a stage file's bytes into its JSON object
(refusing empty, binary, non-UTF-8, truncated and non-object files) and
:class:`StageDoc` gives typed access to its fields, naming file and field in
every error. :func:`robocert.io.read_stage_json` combines them with the
digest and the output folder's manifest.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from robocert.errors import CertificateError, StageFileError
from robocert.fields import robot_files
from robocert.tasks import Task

__all__ = ["source_block", "check_source", "CERTIFY_SECTIONS", "DIGEST_ALGORITHM",
           "DIGEST_TAG", "canonical_json", "file_sha256", "digest_value", "digest_block",
           "check_digest", "parse_stage_bytes", "StageDoc"]

#: Task sections a certificate depends on.
CERTIFY_SECTIONS = ("certify", "domain")

#: The hash of every digest and manifest entry.
DIGEST_ALGORITHM = "sha256"

#: Prefix of the hashed bytes; changes if the digest's definition ever changes.
DIGEST_TAG = b"robocert stage digest 1\n"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def robot_sha256(path: str | Path) -> str:
    """SHA-256 of a robot: of the file's bytes, or, for a URDF overlay, of the
    overlay's bytes followed by the URDF file's (an edit of either changes it)."""
    files = robot_files(path)
    if len(files) == 1:
        return _sha(Path(files[0]).read_bytes())
    return _sha(b"".join(Path(f).read_bytes() for f in files))


def source_block(task: Task, sections: tuple[str, ...] = CERTIFY_SECTIONS) -> dict[str, Any]:
    """The ``source`` block for a file computed from ``task``'s robot and ``sections``."""
    settings = {name: task.sections.get(name, {}) for name in sections}
    return {
        "robot_file": str(Path(task.robot_path).resolve()),
        "robot_sha256": robot_sha256(task.robot_path),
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


def _check_canonical(obj: Any, where: str) -> None:
    """Raise TypeError/ValueError unless ``obj`` is plain JSON data with finite floats."""
    if isinstance(obj, dict):
        for key, val in obj.items():
            if not isinstance(key, str):
                raise TypeError(f"{where}: key {key!r} is not a string")
            _check_canonical(val, f"{where}.{key}")
    elif isinstance(obj, list):
        for i, val in enumerate(obj):
            _check_canonical(val, f"{where}[{i}]")
    elif isinstance(obj, float):
        if not math.isfinite(obj):
            raise ValueError(f"{where}: {obj} has no JSON form")
    elif obj is not None and not isinstance(obj, str | int | bool):
        raise TypeError(f"{where}: {type(obj).__name__} is not JSON data")


def canonical_json(obj: Any) -> bytes:
    """The one byte form of JSON data that digests hash.

    Sorted keys, ``,`` and ``:`` separators without spaces, ASCII escapes,
    floats as Python's shortest repr that reads back to the same float (so a
    value written and read again hashes the same), integers and booleans as
    themselves. Only dicts with string keys, lists, str, int, float, bool and
    None are accepted (convert with :func:`robocert.io.to_jsonable` first).
    """
    _check_canonical(obj, "$")
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes, read in blocks."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def digest_value(doc: Mapping[str, Any], files: Mapping[str, str]) -> str:
    """Hex digest of ``doc`` (its ``digest`` key left out) and the named files' SHA-256."""
    body = {k: v for k, v in doc.items() if k != "digest"}
    return _sha(DIGEST_TAG + canonical_json(body) + b"\n" + canonical_json(dict(files)))


def _named_file(folder: Path, name: Any, path: str | Path) -> Path:
    """``folder / name`` for a plain file name (no folders, no ``..``)."""
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name \
            or "\\" in name or "\0" in name:
        raise StageFileError(path, "", "digest.files",
                             f"{name!r} is not the name of a file beside it")
    return folder / name


def digest_block(doc: Mapping[str, Any], folder: str | Path,
                 files: Iterable[str] = ()) -> dict[str, Any]:
    """The ``digest`` block of ``doc``, with the array files ``files`` of ``folder``.

    ``doc`` must be plain JSON data (:func:`canonical_json`). The files must be
    written (completely) before the block is made.
    """
    folder = Path(folder)
    shas = {name: file_sha256(_named_file(folder, name, folder / "?"))
            for name in sorted(set(files))}
    return {"algorithm": DIGEST_ALGORITHM, "value": digest_value(doc, shas), "files": shas}


def check_digest(doc: Mapping[str, Any], path: str | Path) -> dict[str, str]:
    """Re-compute the digest of ``doc`` read from ``path``; return its files' SHA-256.

    Raises:
        StageFileError: no or a malformed ``digest`` block, a named file missing
            or changed, or a document that does not match its digest.
    """
    path = Path(path)
    block = doc.get("digest")
    if block is None:
        raise StageFileError(path, "", "digest",
                             "missing: the file was not written by this version of robocert "
                             "or was edited; run the stage that writes it again")
    if not isinstance(block, dict) or block.get("algorithm") != DIGEST_ALGORITHM \
            or not isinstance(block.get("value"), str) \
            or not isinstance(block.get("files", {}), dict):
        raise StageFileError(path, "", "digest", "expected {\"algorithm\": \"sha256\", "
                                                 "\"value\": ..., \"files\": {...}}")
    shas: dict[str, str] = {}
    for name, want in block.get("files", {}).items():
        file = _named_file(path.parent, name, path)
        try:
            got = file_sha256(file)
        except FileNotFoundError:
            raise StageFileError(path, "", "digest.files",
                                 f"{name} is missing beside it; run the stage again") from None
        except OSError as exc:
            raise StageFileError(path, "", "digest.files",
                                 f"{name} cannot be read ({exc.strerror or exc})") from None
        if got != want:
            raise StageFileError(path, "", "digest.files",
                                 f"{name} is not the file it was written with (changed or "
                                 "replaced since); run the stage again")
        shas[name] = got
    try:
        value = digest_value(doc, shas)
    except (TypeError, ValueError) as exc:
        raise StageFileError(path, "", "", f"not plain JSON data ({exc})") from None
    if value != block["value"]:
        raise StageFileError(path, "", "digest",
                             "the content does not match its digest (edited or damaged since "
                             "it was written); run the stage that writes it again")
    return shas


def parse_stage_bytes(path: Path, raw: bytes) -> dict[str, Any]:
    """The JSON object in the bytes ``raw`` of ``path``, or a :class:`StageFileError`.

    Refused: empty, binary (a NUL byte), not UTF-8, truncated or invalid JSON
    (``NaN``/``Infinity`` included), and JSON that is not an object.
    """
    if not raw.strip():
        raise StageFileError(path, "", "", "is empty (its stage was interrupted?); "
                                           "run the stage again")
    if b"\0" in raw:
        raise StageFileError(path, "", "", "is a binary file, not JSON text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StageFileError(path, "", "", f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                                           f"offset {exc.start})") from None

    def no_constant(word: str) -> None:
        raise ValueError(f"{word} is not JSON")

    try:
        doc = json.loads(text, parse_constant=no_constant)
    except json.JSONDecodeError as exc:
        body = text.strip()
        cut = exc.msg != "Extra data" and (exc.pos >= len(text.rstrip())
                                           or (body.startswith("{") and not body.endswith("}")))
        what = "truncated" if cut else "not valid JSON"
        raise StageFileError(path, "", "", f"{what} ({exc.msg}: line {exc.lineno} column "
                                           f"{exc.colno}); run the stage again") from None
    except (ValueError, RecursionError) as exc:
        raise StageFileError(path, "", "", f"not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise StageFileError(path, "", "", f"expected a JSON object, got {_json_type(doc)}")
    return doc


def _got(val: Any) -> str:
    """``str 'fast'``, ``null``: a wrong value for a message."""
    return "null" if val is None else f"{type(val).__name__} {val!r}"


def _json_type(val: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(val), "a number")


class StageDoc(dict):  # type: ignore[type-arg]
    """A stage file's JSON object with typed field access naming file and field.

    Fields are dotted paths into nested objects (``"restart.r"``). Errors are
    :class:`StageFileError`, e.g. ``plan.json: field 'restart.r': expected a
    number, got str 'fast'``.

    Args:
        data: the parsed object.
        path: the file it was read from (for messages).
        prefix: dotted path of ``data`` inside the file (see :meth:`section`).
    """

    def __init__(self, data: dict[str, Any], path: str | Path, prefix: str = "") -> None:
        super().__init__(data)
        self.path = Path(path)
        self.prefix = prefix

    def _name(self, fld: str) -> str:
        return f"{self.prefix}.{fld}" if self.prefix else fld

    def fail(self, fld: str, reason: str) -> StageFileError:
        """The error for field ``fld`` (relative to this object)."""
        return StageFileError(self.path, "", self._name(fld), reason)

    def lookup(self, fld: str, default: Any = ...) -> Any:
        """The value at dotted ``fld``; ``default`` (if given) when a key is absent."""
        node: Any = self
        done: list[str] = []
        for key in fld.split("."):
            if not isinstance(node, dict):
                raise self.fail(".".join(done), f"expected an object, got {_json_type(node)}")
            if key not in node:
                if default is ...:
                    raise self.fail(fld, "missing field")
                return default
            node = node[key]
            done.append(key)
        return node

    def has(self, fld: str) -> bool:
        """Whether dotted ``fld`` is present (null counts as present)."""
        return self.lookup(fld, _ABSENT) is not _ABSENT

    def number(self, fld: str, *, positive: bool = False, nonnegative: bool = False) -> float:
        """A finite number (int or float, not a boolean, not null)."""
        val = self.lookup(fld)
        if val is None:
            raise self.fail(fld, "expected a number, got null (not finite when written)")
        if isinstance(val, bool) or not isinstance(val, int | float):
            raise self.fail(fld, f"expected a number, got {_got(val)}")
        out = float(val)
        if not math.isfinite(out):
            raise self.fail(fld, f"must be finite, got {out}")
        if positive and out <= 0.0:
            raise self.fail(fld, f"must be > 0, got {out}")
        if nonnegative and out < 0.0:
            raise self.fail(fld, f"must be >= 0, got {out}")
        return out

    def optional_number(self, fld: str, **checks: bool) -> float | None:
        """Like :meth:`number`, or None when the field is absent or null."""
        if self.lookup(fld, None) is None:
            return None
        return self.number(fld, **checks)

    def integer(self, fld: str, *, minimum: int | None = None) -> int:
        """An integer (not a boolean)."""
        val = self.lookup(fld)
        if isinstance(val, bool) or not isinstance(val, int):
            raise self.fail(fld, f"expected an integer, got {_got(val)}")
        if minimum is not None and val < minimum:
            raise self.fail(fld, f"must be >= {minimum}, got {val}")
        return val

    def boolean(self, fld: str, default: bool | None = None) -> bool:
        """true or false; ``default`` when absent (required when None)."""
        val = self.lookup(fld, ...) if default is None else self.lookup(fld, default)
        if not isinstance(val, bool):
            raise self.fail(fld, f"expected true or false, got {_got(val)}")
        return val

    def string(self, fld: str) -> str:
        """A string."""
        val = self.lookup(fld)
        if not isinstance(val, str):
            raise self.fail(fld, f"expected a string, got {_got(val)}")
        return val

    def vector(self, fld: str, length: int | None = None, *,
               allow_null: bool = False) -> np.ndarray:
        """A list of numbers as a float array (null entries -> nan when ``allow_null``)."""
        val = self.lookup(fld)
        if not isinstance(val, list):
            raise self.fail(fld, f"expected a list of numbers, got {type(val).__name__}")
        if length is not None and len(val) != length:
            raise self.fail(fld, f"expected {length} numbers, got {len(val)}")
        for i, entry in enumerate(val):
            if entry is None and allow_null:
                continue
            if isinstance(entry, bool) or not isinstance(entry, int | float):
                raise self.fail(f"{fld}[{i}]", f"expected a number, got {_got(entry)}")
        return np.array([math.nan if v is None else float(v) for v in val], dtype=float)

    def section(self, fld: str) -> StageDoc:
        """The object at dotted ``fld``, with the same typed access."""
        val = self.lookup(fld)
        if not isinstance(val, dict):
            raise self.fail(fld, f"expected an object, got {_json_type(val)}")
        return StageDoc(val, self.path, self._name(fld))


_ABSENT = object()
