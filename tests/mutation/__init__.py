"""Mutation tests: each rule of the proof engine, broken on purpose, must be caught."""

from __future__ import annotations

import inspect
import sys
import types


def mutant_namespace(module: types.ModuleType, *edits: tuple[str, str]) -> dict:
    """The namespace of a copy of ``module`` with each source text ``old`` of ``edits``
    (present once) replaced by its ``new`` (registered in ``sys.modules`` while it runs,
    for its dataclasses)."""
    src = inspect.getsource(module)
    for old, new in edits:
        assert src.count(old) == 1, old
        src = src.replace(old, new)
    mod = types.ModuleType(module.__name__ + "_mutant")
    sys.modules[mod.__name__] = mod
    try:
        exec(compile(src, module.__file__, "exec"), mod.__dict__)
    finally:
        del sys.modules[mod.__name__]
    return mod.__dict__
