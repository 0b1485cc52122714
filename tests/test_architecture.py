"""The layers of robocert: every import points down, and no module imports itself back.

Layers, lowest first (README, "Layout"):

0. ground: errors, file readers, task files, provenance, progress, output files, budgets;
1. ``robocert.dynamics``: descriptions, symbolic models, sigma solvers, backend, simulator;
2. ``robocert.certifier``: classes, bounds, domain certificates, controllers, verification;
3. ``robocert.planner``: paths, timing, the continuous-time guarantee;
4. ``robocert.report``: report text and figures, read from result objects;
5. the pipeline: ``robocert.pipeline``, the Python API, the CLI.

Imports are read from the source (the AST), function-local and ``TYPE_CHECKING``
imports included, so a lazy import cannot hide an upward dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Folder of the repository -> the dotted package it installs as (pyproject.toml).
PACKAGE_DIRS = {
    "robocert": ROOT / "robocert",
    "robocert.dynamics": ROOT / "dynamics",
    "robocert.certifier": ROOT / "certifier",
    "robocert.planner": ROOT / "planner",
}

GROUND = ("robocert.errors", "robocert.fields", "robocert.io", "robocert.tasks",
          "robocert.provenance", "robocert.progress", "robocert.budget")
PIPELINE = ("robocert", "robocert.pipeline", "robocert.stages", "robocert.cli",
            "robocert.demo", "robocert.api", "robocert.__main__")
LAYERS = {"ground": 0, "dynamics": 1, "certifier": 2, "planner": 3, "presentation": 4,
          "pipeline": 5}


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def layer_of(module: str) -> str:
    """The layer a robocert module belongs to (every module must have one)."""
    if any(_under(module, g) for g in GROUND):
        return "ground"
    for sub in ("dynamics", "certifier", "planner"):
        if _under(module, f"robocert.{sub}"):
            return sub
    if _under(module, "robocert.report"):
        return "presentation"
    if module == "robocert" or any(_under(module, p) for p in PIPELINE[1:]):
        return "pipeline"
    raise AssertionError(f"{module} belongs to no layer: add it to tests/test_architecture.py")


def _module_files() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg, folder in PACKAGE_DIRS.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts])
            if pkg == "robocert" and parts and parts[0] in ("dynamics", "certifier", "planner"):
                raise AssertionError(f"{path}: robocert/{parts[0]} would shadow {parts[0]}/")
            mods[name] = path
    return mods


MODULES = _module_files()


def _resolve(name: str) -> str | None:
    """The robocert module an imported name refers to (longest existing prefix)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def imports_in(source: str, module: str, is_pkg: bool = False) -> set[str]:
    """The robocert modules that ``source`` (the text of ``module``) imports, anywhere."""
    tree = ast.parse(source)
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = module if is_pkg else module.rpartition(".")[0]
                for _ in range(node.level - 1):
                    pkg = pkg.rpartition(".")[0]
                base = f"{pkg}.{base}" if base else pkg
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        for name in names:
            if not _under(name, "robocert"):
                continue
            target = _resolve(name)
            if target is not None and target != module:
                found.add(target)
    return found


GRAPH = {m: imports_in(p.read_text(encoding="utf-8"), m, p.name == "__init__.py")
         for m, p in MODULES.items()}


def test_every_module_has_a_layer() -> None:
    for module in MODULES:
        layer_of(module)


def test_old_top_level_names_are_gone() -> None:
    for path in MODULES.values():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and not node.level:
                top = (node.module or "").split(".")[0]
            elif isinstance(node, ast.Import):
                top = node.names[0].name.split(".")[0]
            else:
                continue
            assert top not in ("dynamics", "certifier", "planner"), (
                f"{path}:{node.lineno} imports the old top-level package {top!r}")


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module: str) -> None:
    mine = LAYERS[layer_of(module)]
    up = sorted(t for t in GRAPH[module] if LAYERS[layer_of(t)] > mine)
    assert not up, f"{module} ({layer_of(module)}) imports from layers above it: {up}"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles() -> None:
    assert _cycles(GRAPH) == []


def test_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]


def test_lazy_and_relative_imports_are_seen() -> None:
    src = ("from typing import TYPE_CHECKING\n"
           "if TYPE_CHECKING:\n    from robocert.certifier import domain\n"
           "def f():\n    from robocert.planner.paths import circle\n    return circle\n"
           "from .. import errors\n")
    found = imports_in(src, "robocert.dynamics.serial")
    assert {"robocert.planner.paths", "robocert.certifier.domain"} <= found
    assert "robocert.errors" in found   # ".." from robocert.dynamics.serial is robocert
    assert LAYERS[layer_of("robocert.planner.paths")] > LAYERS[layer_of("robocert.dynamics")]


def test_layer_names() -> None:
    assert layer_of("robocert.report.figures") == "presentation"
    assert layer_of("robocert.fields") == "ground"
    assert layer_of("robocert.cli") == "pipeline"
    with pytest.raises(AssertionError, match="belongs to no layer"):
        layer_of("robocert.somewhere")


def test_no_module_too_long() -> None:
    long = {m: n for m, p in MODULES.items()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 650}
    assert not long, f"modules over 650 lines: {long}"
