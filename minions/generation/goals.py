"""Goals first: a model that names a task's goals, and a library of searched trees for them.

A goals-first model directory (``minions train goals``, :mod:`trainers.goals`) holds a LoRA
adapter trained to answer a task's *goal string* (``cover:east``,
``aggregate:beacon,avoid:hazard``) and ``goals.json``, a :class:`GoalLibrary`: for each goal
string, the tree the simulator-guided search found for it on training seeds. A
:class:`~minions.generation.generate.TreeGenerator` whose backend carries such a model decodes
in two steps: the goal string, under a grammar that admits exactly the library's goal strings,
then the library's tree for it, checked by the validator like any other tree. So the model's
only choice is which goals the task names; the tree is the simulator's answer to those goals.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError
from .decoding.constraint import Constraint

LIBRARY_FILE = "goals.json"
SYSTEM = "You read a task for a robot swarm and answer with its goal string only."
"""The system message the goals adapter was trained under (its user message is the task)."""
GOAL_TOKENS = 48
"""The token budget of a goal string (the longest of a world's is under 20 tokens)."""


@dataclass(frozen=True)
class GoalLibrary:
    """Goal strings → the searched tree for each, for one environment."""

    env: str
    trees: dict[str, str]
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not self.trees:
            raise ConfigError("a goal library needs at least one goal string")
        bad = [g for g in self.trees if not g or not all(c.isalnum() or c in ":,!_-" for c in g)]
        if bad:
            raise ConfigError(f"goal strings may hold letters, digits and ':,!_-' only: {bad[:3]}")
        empty = [g for g, t in self.trees.items() if not isinstance(t, str) or not t.strip()]
        if empty:
            raise ConfigError(f"goal library: no tree for {empty[:3]}")

    @cached_property
    def constraint(self) -> Constraint:
        """A grammar whose sentences are exactly the library's goal strings (built once: every
        generation of a goals-first model asks for it)."""
        options = " | ".join(json.dumps(goal) for goal in sorted(self.trees))
        return Constraint(lark=f"start: {options}\n")

    def tree(self, goals: str) -> str | None:
        return self.trees.get(goals.strip())

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(
            json.dumps({"env": self.env, "trees": self.trees, "info": self.info}, indent=1)
        )
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> GoalLibrary:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read the goal library: {exc}") from None
        if not isinstance(data, dict) or not isinstance(data.get("trees"), dict):
            raise ConfigError(f"{path}: a goal library is an object with 'env' and 'trees'")
        if not isinstance(data.get("env"), str):
            raise ConfigError(f"{path}: the goal library names no environment ('env')")
        info = data.get("info")
        return cls(
            env=data["env"],
            trees=dict(data["trees"]),
            info=dict(info) if isinstance(info, dict) else {},
        )

    @classmethod
    def of_model(cls, directory: str | Path | None) -> GoalLibrary | None:
        """The library of a model directory, None when it has none (a tree-writing model)."""
        if directory is None:
            return None
        path = Path(directory) / LIBRARY_FILE
        return cls.load(path) if path.is_file() else None


def goal_messages(task: str) -> list[dict[str, str]]:
    """The chat prompt the goals adapter reads."""
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": task}]
