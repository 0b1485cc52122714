"""Reading input files: TOML with failures turned into input errors, typed table fields.

The ground layer's file readers. :func:`load_toml` reads with the standard
library's ``tomllib`` (nothing in a file is ever evaluated);
:class:`FieldReader` gives typed access to one table and names the file, the
item and the field in every error it raises.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from robocert.errors import InputError, RobotFileError

__all__ = ["MAX_TOML_BYTES", "FieldReader", "load_toml", "range_text", "read_input_bytes",
           "read_input_text", "robot_files", "is_urdf_overlay", "overlay_urdf_path"]


#: Largest TOML file read (bytes): robot and task files are a few kilobytes.
MAX_TOML_BYTES = 16 * 1024 * 1024


def load_toml(path: str | Path, error: type[InputError] = RobotFileError) -> dict[str, Any]:
    """Read a TOML file with the standard library, turning every failure into ``error``.

    Files larger than :data:`MAX_TOML_BYTES` (16 MiB) are refused before parsing;
    input nested too deeply for the parser (arrays or inline tables inside each
    other thousands of levels deep) is reported as invalid TOML. The message is
    one line and names the file.

    Raises:
        ``error`` (a :class:`~robocert.errors.InputError` subclass, default
        :class:`~robocert.errors.RobotFileError`): missing, unreadable, too large,
        not UTF-8 or not valid TOML.
    """
    text = read_input_text(path, error, "a TOML file", MAX_TOML_BYTES,
                           hint="; TOML files must be UTF-8")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        reason = " ".join(str(exc).split())
        raise error(path, "", "", f"not valid TOML ({reason})") from None
    except RecursionError:
        raise error(path, "", "", "not valid TOML (arrays or inline tables nested too deeply "
                                  "to parse)") from None


def read_input_bytes(path: str | Path, error: type[InputError], kind: str,
                     max_bytes: int | None = None) -> bytes:
    """The bytes of an input file, every failure one ``error`` naming the file.

    Args:
        path: the file.
        error: the :class:`~robocert.errors.InputError` subclass to raise.
        kind: what the file should be, for messages (``"a TOML file"``).
        max_bytes: larger files are refused before they are read in full.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            raw = fh.read(-1 if max_bytes is None else max_bytes + 1)
    except FileNotFoundError:
        raise error(path, "", "", "file not found") from None
    except IsADirectoryError:
        raise error(path, "", "", f"is a directory, expected {kind}") from None
    except OSError as exc:
        raise error(path, "", "", f"cannot be read ({exc.strerror or exc})") from None
    if max_bytes is not None and len(raw) > max_bytes:
        raise error(path, "", "", f"larger than {max_bytes // (1024 * 1024)} MiB; "
                                  f"refusing to parse it as {kind}")
    return raw


def read_input_text(path: str | Path, error: type[InputError], kind: str, max_bytes: int,
                    encoding: str = "utf-8", hint: str = "") -> str:
    """:func:`read_input_bytes` decoded as UTF-8 (``encoding``); ``hint`` ends the message
    of a file that is not."""
    raw = read_input_bytes(path, error, kind, max_bytes)
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(Path(path), "", "", f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} "
                                        f"at offset {exc.start}){hint}") from None


def _bound_text(x: float) -> str:
    """1e6 -> "1e6", 1000.0 -> "1000", 0.5 -> "0.5"."""
    return f"{x:g}".replace("e+0", "e").replace("e+", "e")


def range_text(maximum: float, unit: str = "", *, positive: bool = False,
               nonnegative: bool = False) -> str:
    """The interval allowed by a bound, e.g. ``"[-1000, 1000] m"`` or ``"[0, 1e6] kg"``."""
    top = _bound_text(maximum)
    lo = "(0" if positive else "[0" if nonnegative else f"[-{top}"
    return f"{lo}, {top}]" + (f" {unit}" if unit else "")


def _count_words(lengths: tuple[int, ...]) -> str:
    """``(3,)`` -> "3 numbers", ``(1, 1)`` -> "1 number", ``(3, 6, 9)`` -> "3, 6 or 9 numbers"."""
    uniq = list(dict.fromkeys(lengths))
    words = [str(k) for k in uniq]
    text = words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]
    return text + (" number" if uniq == [1] else " numbers")


class FieldReader:
    """Typed field access to one TOML table that names the file, item and field on any error.

    Args:
        file: the file the table came from (used in messages).
        item: the item inside the file, e.g. ``"link 2 (forearm)"`` or ``"[domain]"``.
        table: the parsed table.
        error: the :class:`~robocert.errors.InputError` subclass to raise.
        origins: optional per-field file names (e.g. ``"--set"`` for CLI overrides).
    """

    def __init__(self, file: str, item: str, table: Mapping[str, Any],
                 error: type[InputError] = RobotFileError,
                 origins: Mapping[str, str] | None = None) -> None:
        self.file, self.item, self.table, self.error = file, item, table, error
        self.origins = origins or {}

    def fail(self, fld: str, reason: str) -> InputError:
        return self.error(self.origins.get(fld, self.file), self.item, fld, reason)

    def check_keys(self, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> None:
        for key in self.table:
            if key not in allowed:
                raise self.fail(key, f"unknown key (allowed: {', '.join(allowed)})")
        for key in required:
            if key not in self.table:
                raise self.fail(key, "missing required field")

    def has(self, fld: str) -> bool:
        return fld in self.table

    def number(self, fld: str, default: float | None = None, *, positive: bool = False,
               nonnegative: bool = False, maximum: float | None = None,
               unit: str = "") -> float:
        """A finite number; ``maximum`` bounds its absolute value (``unit`` for the message)."""
        if fld not in self.table:
            if default is None:
                raise self.fail(fld, "missing required field")
            return default
        val = self.table[fld]
        if isinstance(val, bool) or not isinstance(val, int | float):
            raise self.fail(fld, f"expected a number, got {type(val).__name__} {val!r}")
        val = float(val)
        if not math.isfinite(val):
            raise self.fail(fld, f"must be finite, got {val}")
        if positive and val <= 0.0:
            raise self.fail(fld, f"must be > 0, got {val}")
        if nonnegative and val < 0.0:
            raise self.fail(fld, f"must be >= 0, got {val}")
        if maximum is not None and abs(val) > maximum:
            allowed = range_text(maximum, unit, positive=positive, nonnegative=nonnegative)
            raise self.fail(fld, f"must be within {allowed}, got {val:g}")
        return val

    def optional_number(self, fld: str, *, positive: bool = False,
                        maximum: float | None = None, unit: str = "") -> float | None:
        """Like :meth:`number`, or None when the field is absent."""
        if fld not in self.table:
            return None
        return self.number(fld, positive=positive, maximum=maximum, unit=unit)

    def vector(self, fld: str, length: int | tuple[int, ...], *, maximum: float | None = None,
               unit: str = "") -> np.ndarray:
        """Finite numbers (a list, nested lists flattened) of one of the lengths given;
        ``maximum`` bounds the absolute value of every entry (``unit`` for the message)."""
        if fld not in self.table:
            raise self.fail(fld, "missing required field")
        val = self.table[fld]
        lengths = (length,) if isinstance(length, int) else length
        if not isinstance(val, list):
            raise self.fail(fld, f"expected a list of {_count_words(lengths)}, "
                                 f"got {type(val).__name__}")
        flat: list[Any] = []
        for entry in val:
            flat.extend(entry if isinstance(entry, list) else [entry])
        if len(flat) not in lengths:
            raise self.fail(fld, f"expected {_count_words(lengths)}, got {len(flat)}")
        for entry in flat:
            if isinstance(entry, bool) or not isinstance(entry, int | float):
                raise self.fail(fld, f"expected numbers, got {entry!r}")
        arr = np.asarray(flat, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.fail(fld, "must contain finite numbers only (no nan/inf)")
        if maximum is not None and arr.size and np.max(np.abs(arr)) > maximum:
            worst = float(arr[np.argmax(np.abs(arr))])
            raise self.fail(fld, f"entries must be within {range_text(maximum, unit)}, "
                                 f"got {worst:g}")
        return arr

    def boolean(self, fld: str, default: bool) -> bool:
        if fld not in self.table:
            return default
        val = self.table[fld]
        if not isinstance(val, bool):
            raise self.fail(fld, f"expected true or false, got {val!r}")
        return val

    def integer(self, fld: str, default: int | None = None, *, minimum: int | None = None) -> int:
        if fld not in self.table:
            if default is None:
                raise self.fail(fld, "missing required field")
            return default
        val = self.table[fld]
        if isinstance(val, bool) or not isinstance(val, int):
            raise self.fail(fld, f"expected an integer, got {val!r}")
        if minimum is not None and val < minimum:
            raise self.fail(fld, f"must be >= {minimum}, got {val}")
        return val

    def string(self, fld: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        if fld not in self.table:
            if default is None:
                raise self.fail(fld, "missing required field")
            return default
        val = self.table[fld]
        if not isinstance(val, str):
            raise self.fail(fld, f"expected a string, got {type(val).__name__} {val!r}")
        if choices and val not in choices:
            raise self.fail(fld, f"must be one of {', '.join(map(repr, choices))}, got {val!r}")
        return val


def is_urdf_overlay(data: Mapping[str, Any]) -> bool:
    """True for the tables of a URDF overlay file (a top-level ``urdf`` key)."""
    return "urdf" in data


def overlay_urdf_path(data: Mapping[str, Any], file: str) -> Path:
    """The URDF file an overlay names (relative paths from the overlay's folder)."""
    urdf_path = Path(FieldReader(file, "robot", data).string("urdf"))
    return urdf_path if urdf_path.is_absolute() else Path(file).parent / urdf_path


def robot_files(path: str | Path) -> tuple[Path, ...]:
    """The files the model of a robot file is read from, the file itself first.

    A URDF overlay also depends on its URDF file; every other robot file on itself
    only. Provenance blocks hash every one of them.

    Raises:
        robocert.errors.RobotFileError: the file is missing, unreadable or not valid
            TOML, or an overlay's ``urdf`` is not a string.
    """
    path = Path(path)
    if path.suffix.lower() == ".urdf":
        return (path,)
    data = load_toml(path)
    if is_urdf_overlay(data):
        return (path, overlay_urdf_path(data, str(path)))
    return (path,)
