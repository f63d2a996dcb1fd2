"""The code's shape, as issue 17's refactor left it: no module imports another's private names, the
packages' imports form no cycle, the loop and the collector stay below 600 lines and the functions
that were split stay at most 80. A change that breaks one of these fails here, not in a review."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rlrn_common", "rlrn_data", "rlrn_model")
MAX_MODULE_LINES = {"rlrn_data/loop.py": 600, "rlrn_data/collector.py": 600}
MAX_FUNCTION_LINES = 80
SPLIT_MODULES = ("rlrn_model/drive.py", "rlrn_model/report.py", "rlrn_data/card.py", "rlrn_data/loop.py",
                 "rlrn_data/collector.py")


@functools.lru_cache(maxsize=1)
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


def _imports_of(module: str, source: str) -> list[tuple[str, str | None, str | None]]:
    """(imported module, imported name or None, local alias) of every import in ``source``, at any depth
    (in a function and under ``if TYPE_CHECKING:`` too: an import there still ties the two modules)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            src = _resolve(module, node)
            out += [(src, a.name, a.asname or a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, None, a.asname or a.name) for a in node.names]
    return out


def _ours(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of a chain of attributes on a name, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    return ".".join([node.id, *reversed(parts)]) if isinstance(node, ast.Name) else None


def private_uses(module: str, source: str, modules: dict[str, Path]) -> list[str]:
    """Where ``source`` (of ``module``) takes a private name of another module of ours: ``from x import _y``,
    or ``x._y`` on an imported module of ours (``import a.b`` then ``a.b._y`` too). A private *module*
    (``from pkg import _mod``) is a file of its own, not a name hidden in one, and is allowed."""
    found = []
    imports = _imports_of(module, source)
    for src, name, _ in imports:
        if _ours(src) and name is not None and _private(name) and f"{src}.{name}" not in modules:
            found.append(f"{module}: from {src} import {name}")
    aliases = {alias: (f"{src}.{name}" if name else alias) for src, name, alias in imports
               if _ours(src) and (name is None or f"{src}.{name}" in modules)}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            owner = _dotted(node.value)
            if owner is not None and (owner in modules or owner in aliases):
                found.append(f"{module}: {owner}.{node.attr}")
    return found


def test_no_module_imports_another_modules_private_names():
    modules = _modules()
    assert [f for module, path in modules.items() for f in private_uses(module, path.read_text(), modules)] == []


@pytest.mark.parametrize("source, found", [
    ("from .reader import _flat", ["rlrn_data.loop: from rlrn_data.reader import _flat"]),
    ("from rlrn_data.reader import _flat", ["rlrn_data.loop: from rlrn_data.reader import _flat"]),
    ("from . import reader as R\nR._flat(1)", ["rlrn_data.loop: R._flat"]),
    ("import rlrn_data.reader\nrlrn_data.reader._flat(1)", ["rlrn_data.loop: rlrn_data.reader._flat"]),
    ("from .reader import flat as _flat\n_flat(1)", []),  # a public name under a private alias
    ("import numpy as np\nnp._x", []),  # not ours
    ("def _own(): pass\n_own()", []),
])
def test_the_private_name_check_finds_each_form(source, found):
    modules = _modules()
    assert private_uses("rlrn_data.loop", source, modules) == found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        for src, name, _ in _imports_of(module, path.read_text()):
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
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in functions
            if n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == [], name
