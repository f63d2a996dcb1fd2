"""The code's shape, as issue 17's refactor left it: no module imports another's private names, the
packages' imports form no cycle, the loop and the collector stay below 600 lines and the functions
that were split stay at most 80. A change that breaks one of these fails here, not in a review."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rlrn_common", "rlrn_data", "rlrn_model")
MAX_MODULE_LINES = {"rlrn_data/loop.py": 600, "rlrn_data/collector.py": 600}
MAX_FUNCTION_LINES = 80
SPLIT_MODULES = ("rlrn_model/drive.py", "rlrn_model/report.py", "rlrn_data/card.py", "rlrn_data/loop.py",
                 "rlrn_data/collector.py")


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the three packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` in ``module`` names."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    base = base[: len(base) - node.level + (1 if _is_package(module) else 0)]
    return ".".join(base + ([node.module] if node.module else []))


def _is_package(module: str) -> bool:
    return _modules()[module].name == "__init__.py"


def _imports(module: str, path: Path) -> list[tuple[str, str | None, str | None]]:
    """(imported module, imported name or None, local alias) of every import in ``path``, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            src = _resolve(module, node)
            out += [(src, a.name, a.asname or a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, None, a.asname or a.name.split(".")[0]) for a in node.names]
    return out


def _ours(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_module_imports_another_modules_private_names():
    modules = _modules()
    found = []
    for module, path in modules.items():
        imports = _imports(module, path)
        for src, name, _ in imports:
            if _ours(src) and name is not None and _private(name) and f"{src}.{name}" not in modules:
                found.append(f"{module}: from {src} import {name}")
        # attributes read off an imported module of ours (``T._at``)
        aliases = {alias for src, name, alias in imports
                   if _ours(src) and (name is None or f"{src}.{name}" in modules)}
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and _private(node.attr)):
                found.append(f"{module}: {node.value.id}.{node.attr}")
    assert found == []


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        for src, name, _ in _imports(module, path):
            target = f"{src}.{name}" if name and f"{src}.{name}" in modules else src
            if target in modules and target != module and not _is_package(target):
                graph[module].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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


def test_the_imports_form_no_cycle():
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("name, limit", sorted(MAX_MODULE_LINES.items()))
def test_the_loop_and_the_collector_stay_below_600_lines(name, limit):
    assert len((ROOT / name).read_text().splitlines()) < limit, name


@pytest.mark.parametrize("name", SPLIT_MODULES)
def test_no_function_of_the_split_modules_is_over_80_lines(name):
    tree = ast.parse((ROOT / name).read_text())
    functions = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in functions if n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == [], name
