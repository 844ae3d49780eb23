from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import minions


def test_all_is_sorted_and_complete() -> None:
    assert minions.__all__ == sorted(minions.__all__)
    # the names load on first use: the typed imports, the lazy table and __all__ must agree
    source = ast.parse(Path(minions.__file__).read_text(encoding="utf-8"))
    typed = {
        alias.asname or alias.name
        for node in ast.walk(source)
        if isinstance(node, ast.ImportFrom) and node.level == 1
        for alias in node.names
    }
    assert typed == set(minions.__all__) == set(minions._EXPORTS)
    for name in minions.__all__:
        value = getattr(minions, name)
        assert getattr(value, "__name__", name) == name, name
    assert set(minions.__all__) <= set(dir(minions))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        minions.nope  # noqa: B018


def test_import_stays_light() -> None:
    code = (
        "import sys, minions, minions.cli; minions.cli.build_parser(); "
        "heavy = [m for m in ('torch', 'transformers', 'llama_cpp', 'fastapi', 'xgrammar', "
        "'llguidance') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
