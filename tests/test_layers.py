"""The layers the file tree shows: core < sim < generation < trainers, server < cli.

A module may import only modules of its own layer or of a lower rank (trainers and the server
share a rank: neither imports the other; the CLI, on top, runs both), and no two files import
each other through a chain (a cycle), with imports inside functions counted: a deferred import
that hides a cycle is still one. Imports under ``if TYPE_CHECKING:`` only name types and are
left out of the cycle check (they never run), but they too must respect the layers. Each layer
is also imported alone in a fresh interpreter, which must load nothing of a layer it may not use.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("grammars", "minions", "sim", "trainers")

LAYERS: tuple[tuple[str, int, tuple[str, ...]], ...] = (
    ("core", 0, ("grammars", "minions.core")),
    ("sim", 1, ("sim",)),
    ("generation", 2, ("minions", "minions.generation")),
    ("trainers", 3, ("trainers",)),
    ("server", 3, ("minions.server",)),
    ("cli", 4, ("minions.cli", "minions.commands")),
)
"""(name, rank, module prefixes), lowest rank first. ``minions`` itself (the public names) sits
with generation: it re-exports core and generation names."""


def layer_of(module: str) -> int:
    """The index in LAYERS of the most specific prefix that names ``module``."""
    best, best_len = -1, -1
    for index, (_, _, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = index, len(prefix)
    return best


@dataclass(frozen=True)
class Import:
    source: str
    target: str
    line: int
    type_only: bool


def _modules() -> dict[str, tuple[Path, bool]]:
    found: dict[str, tuple[Path, bool]] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts = parts[:-1]
            found[".".join(parts)] = (path, is_package)
    return found


MODULES = _modules()


def _is_type_checking(test: ast.expr) -> bool:
    return isinstance(test, ast.Name | ast.Attribute) and ast.unparse(test).endswith(
        "TYPE_CHECKING"
    )


def _walk(node: ast.AST, type_only: bool = False) -> Iterator[tuple[ast.AST, bool]]:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child.test):
            for stmt in child.body:
                yield stmt, True
                yield from _walk(stmt, True)
            for stmt in child.orelse:
                yield stmt, type_only
                yield from _walk(stmt, type_only)
            continue
        yield child, type_only
        yield from _walk(child, type_only)


def imports_of(module: str) -> list[Import]:
    """Every import of a first-party module in ``module``'s file, resolved to a module name."""
    path, is_package = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[Import] = []
    for node, type_only in _walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            # ``from pkg import mod`` imports the module pkg.mod; ``from mod import x`` imports mod
            targets = [
                f"{name}.{alias.name}" if f"{name}.{alias.name}" in MODULES else name
                for alias in node.names
            ]
        for target in targets:
            if target in MODULES:
                found.append(Import(module, target, getattr(node, "lineno", 0), type_only))
    return found


IMPORTS = [imp for module in MODULES for imp in imports_of(module)]


def test_every_module_has_a_layer() -> None:
    assert [m for m in MODULES if layer_of(m) < 0] == []
    # the parser sees the imports it should (a broken walker would make the tests below vacuous)
    assert "minions.core.execute" in {imp.target for imp in IMPORTS if imp.source == "sim.env"}
    assert any(imp.type_only for imp in IMPORTS)
    assert any(imp.source.startswith("minions.commands") for imp in IMPORTS)


def rank_of(module: str) -> int:
    return LAYERS[layer_of(module)][1]


def allowed(source: str, target: str) -> bool:
    """``source`` may import ``target``: its own layer, or a layer of a lower rank."""
    return layer_of(source) == layer_of(target) or rank_of(target) < rank_of(source)


def test_layer_rule() -> None:
    assert allowed("sim.env", "minions.core.tree")
    assert allowed("minions.commands.run", "trainers")
    assert not allowed("minions.core.tree", "sim.env")
    assert not allowed("trainers", "minions.server.app")
    assert not allowed("minions.server.app", "trainers")


def test_no_lower_layer_imports_a_higher_one() -> None:
    upward = [
        f"{imp.source} (line {imp.line}, layer {LAYERS[layer_of(imp.source)][0]}) imports "
        f"{imp.target} (layer {LAYERS[layer_of(imp.target)][0]})"
        for imp in IMPORTS
        if not allowed(imp.source, imp.target)
    ]
    assert upward == []


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one file (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(edges):
        if root in index:
            continue
        work: list[tuple[str, Iterator[str]]] = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_between_files() -> None:
    edges: dict[str, set[str]] = {module: set() for module in MODULES}
    for imp in IMPORTS:
        if not imp.type_only and imp.target != imp.source:
            edges[imp.source].add(imp.target)
    assert _cycles(edges) == []


@pytest.mark.parametrize("layer", range(len(LAYERS)), ids=[name for name, _, _ in LAYERS])
def test_each_layer_imports_alone(layer: int) -> None:
    # every module of the layer and of the layers it may use, in a fresh interpreter; nothing
    # else of ours may load
    name = LAYERS[layer][0]
    usable = {i for i in range(len(LAYERS)) if i == layer or LAYERS[i][1] < LAYERS[layer][1]}
    own = sorted(m for m in MODULES if layer_of(m) in usable and m != "minions")
    code = (
        "import importlib, json, sys\n"
        f"for name in {own!r}:\n"
        "    importlib.import_module(name)\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
        f"{list(PACKAGES)!r})))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert out.returncode == 0, out.stderr[-2000:]
    loaded = [m for m in json.loads(out.stdout) if m in MODULES]
    foreign = [m for m in loaded if layer_of(m) not in usable and m != "minions"]
    assert foreign == [], f"importing {name} loaded {foreign}"
