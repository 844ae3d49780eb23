"""Grammar sources shipped with minions (the paper's default and others) and their compiled forms.

``grammars.path(name)`` finds a shipped file whatever the working directory, in an editable
install and a plain ``pip install .`` alike.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

DEFAULT = "default.json"


def path(name: str = DEFAULT) -> Path:
    """The path of a shipped grammar file, e.g. ``path("default.json")``."""
    return Path(str(files(__name__).joinpath(name)))


def available() -> list[str]:
    """Names of the shipped grammar files."""
    return sorted(
        p.name
        for p in Path(str(files(__name__))).iterdir()
        if p.suffix in {".json", ".gbnf", ".lark"}
    )
