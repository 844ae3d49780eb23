"""``sim``'s curated surface: a sorted, complete ``__all__``; ``import sim`` stays light."""

from __future__ import annotations

import subprocess
import sys
import types

import sim


def test_all_is_sorted_and_complete() -> None:
    assert sim.__all__ == sorted(sim.__all__)
    public = {
        name
        for name, value in vars(sim).items()
        if not name.startswith("_")
        and not isinstance(value, types.ModuleType)
        and name != "annotations"
    }
    assert public == set(sim.__all__)
    assert "Foraging-v1" in sim.list_envs()


def test_import_is_light() -> None:
    code = (
        "import sys, sim; bad = [m for m in ('PIL', 'pymunk', 'tqdm', 'torch') "
        "if m in sys.modules]; print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == "[]"
