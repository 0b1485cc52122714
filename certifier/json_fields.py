"""Typed reading of result dicts read back from JSON (the ``from_dict`` of result objects).

Two message styles, as the results have always written them:

* :func:`typed` names the object and the field (``"<where>: missing field 'key'"``),
  used by the serial certificate and its classification;
* :func:`get`, :func:`number` and :func:`of_type` name the dotted path inside a domain
  certificate (``"domain certificate: field 'c1.value': missing"``), used by the domain
  certificate and its speed map.

A bool is never accepted where a number or another type is asked for.
"""

from __future__ import annotations

import math
from typing import Any

from robocert.errors import CertificateError

__all__ = ["typed", "domain_fail", "get", "number", "of_type"]


def typed(data: dict[str, Any], key: str, kind: type, where: str) -> Any:
    """``data[key]``, which must be a ``kind`` (a CertificateError naming the field if not)."""
    if key not in data:
        raise CertificateError(f"{where}: missing field '{key}'")
    value = data[key]
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise CertificateError(f"{where}: field '{key}' must be {kind.__name__}, got "
                               f"{type(value).__name__}")
    return value


def domain_fail(where: str, reason: str) -> CertificateError:
    """The error of a domain certificate's field at the dotted path ``where``."""
    return CertificateError(f"domain certificate: field '{where}': {reason}")


def _path(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def get(d: Any, key: str, where: str = "") -> Any:
    """``d[key]``; ``where`` is the dotted path of ``d`` (for messages)."""
    if not isinstance(d, dict):
        raise domain_fail(where or "<root>", f"expected an object, got {type(d).__name__}")
    if key not in d:
        raise domain_fail(_path(where, key), "missing")
    return d[key]


def number(d: Any, key: str, where: str = "", null: float | None = math.inf) -> Any:
    """A number; JSON null (a non-finite value when written) reads as ``null``."""
    v = get(d, key, where)
    if v is None:
        return null
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise domain_fail(_path(where, key), f"expected a number, got {type(v).__name__}")
    return float(v)


def of_type(d: Any, key: str, types: type | tuple[type, ...], where: str = "") -> Any:
    """``d[key]`` checked to be of ``types`` (a bool is not an int here)."""
    v = get(d, key, where)
    kinds = types if isinstance(types, tuple) else (types,)
    if not isinstance(v, kinds) or (isinstance(v, bool) and bool not in kinds):
        raise domain_fail(_path(where, key), f"expected "
                          f"{' or '.join(t.__name__ for t in kinds)}, got {type(v).__name__}")
    return v
