"""The extras in pyproject.toml: ``dev`` installs what the tests import, ``all`` every extra."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
EXTRAS: dict[str, list[str]] = PROJECT["optional-dependencies"]
OURS = {"minions", "sim", "grammars", "trainers", "scripts", "tests"}
NO_DEPS = {"xgrammar", "apache-tvm-ffi"}
"""Installed with ``--no-deps`` by the Makefile (xgrammar's requirements pull triton)."""


def _name(requirement: str) -> str:
    match = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement)
    assert match, requirement
    return match.group(0).lower().replace("_", "-").replace(".", "-")


def _extra_closure(extra: str) -> set[str]:
    """Distribution names an extra asks for, through ``minions[...]`` references."""
    names: set[str] = set()
    for req in EXTRAS[extra]:
        if _name(req) == "minions":
            inner = re.search(r"\[(.*)\]", req)
            assert inner, req
            for ref in inner.group(1).split(","):
                names |= _extra_closure(ref.strip())
        else:
            names.add(_name(req))
    return names


def _installed_closure(names: set[str]) -> set[str]:
    """``names`` with every dependency they pull (no optional extras), as installed here."""
    seen: set[str] = set()
    stack = list(names)
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = metadata.requires(name) or []
        except metadata.PackageNotFoundError:
            continue
        stack.extend(_name(r) for r in requires if "extra ==" not in r)
    return seen


def _imported_by_tests() -> set[str]:
    local = {p.stem for p in (ROOT / "tests").rglob("*.py")}
    modules: set[str] = set()
    for path in (ROOT / "tests").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                modules |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                modules.add(node.module.split(".")[0])
    return {m for m in modules if m not in sys.stdlib_module_names | OURS | local}


def test_all_includes_every_extra_train_too() -> None:
    others = set(EXTRAS) - {"all"}
    assert "train" in others
    for extra in others:
        assert _extra_closure(extra) <= _extra_closure("all"), extra


def test_dev_installs_every_package_the_tests_import() -> None:
    wanted = _extra_closure("dev") | {_name(r) for r in PROJECT["dependencies"]}
    provided = _installed_closure(wanted) | NO_DEPS
    dists = metadata.packages_distributions()
    missing = {}
    for module in sorted(_imported_by_tests()):
        names = {_name(d) for d in dists.get(module, [module])}
        if not names & provided:
            missing[module] = sorted(names)
    assert not missing, f"tests import these, which the dev extra does not install: {missing}"
    assert {"pytest", "hypothesis", "llama-cpp-python", "torch", "peft"} <= provided
