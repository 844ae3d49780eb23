"""The installed package finds its grammars from any directory, editable or not."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBE = (
    "import grammars, minions.core.grammar as g, minions.core.compile as c, sys;"
    "print(grammars.path().parent);"
    "print(g.default_grammar().start, sorted(grammars.available()))"
)


def _run(cwd: Path, env: dict[str, str]) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], cwd=cwd, capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.splitlines()


def test_editable_install_from_another_directory(tmp_path: Path) -> None:
    lines = _run(tmp_path, {**os.environ, "PYTHONPATH": ""})
    assert lines[1].startswith("B ") and "'default.json'" in lines[1]


@pytest.mark.slow
def test_plain_install_from_another_directory(tmp_path: Path) -> None:
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # the copy under target comes first on the path, so the repo's sources are not used
    lines = _run(elsewhere, {**os.environ, "PYTHONPATH": str(target)})
    assert Path(lines[0]).is_relative_to(target)
    assert lines[1].startswith("B ")
    assert "'default.gbnf'" in lines[1] and "'default.lark'" in lines[1]
