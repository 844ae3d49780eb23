from __future__ import annotations

import subprocess
import sys

import minions


def test_all_is_sorted_and_complete() -> None:
    assert minions.__all__ == sorted(minions.__all__)
    public = {name for name in vars(minions) if not name.startswith("_")}
    modules = {name for name in public if type(getattr(minions, name)).__name__ == "module"}
    assert public - modules == set(minions.__all__)


def test_import_stays_light() -> None:
    code = (
        "import sys, minions, minions.cli; minions.cli.build_parser(); "
        "heavy = [m for m in ('torch', 'transformers', 'llama_cpp', 'fastapi', 'xgrammar', "
        "'llguidance') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
