"""The task interface the datasets use: ``sim.tasks`` (issue 8 §3), in one place.

Tasks resolve against an environment's registered tasks (``Foraging-v0`` by default; an
environment registers its own with ``sim.tasks.register_goals`` / ``register_task``). Scores in
rows always come from ``task.score(metrics)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

from minions import ConfigError


def api() -> ModuleType:
    """The module holding the task interface (``sim.tasks``)."""
    import sim.tasks as tasks

    return tasks


def get_task(name: Any, env: str = "Foraging-v0") -> Any:
    """A task by name or composition (``"find"``, ``"good:construction,scrap:waste"``)."""
    if not isinstance(name, str):
        return name
    try:
        return api().get_task(name, env=env)
    except ConfigError as exc:
        raise ConfigError(f"unknown task {name!r}: {exc}") from None
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"unknown task {name!r}: {exc}") from None


def list_tasks(env: str = "Foraging-v0") -> list[Any]:
    """Every registered task of ``env``."""
    return list(api().list_tasks(env=env))


def goals_of(task: Any) -> tuple[tuple[str, str | None], ...]:
    """A task's goals as ``(part, area)`` pairs, in the task's order."""
    return tuple((str(g.part), None if g.area is None else str(g.area)) for g in task.goals)


def score(task: Any, metrics: Mapping[str, Any]) -> float:
    return float(task.score(metrics))


def success(task: Any, metrics: Mapping[str, Any]) -> bool:
    return bool(task.success(metrics))


def mean_score(task: Any, runs: Sequence[Mapping[str, Any]]) -> float:
    return sum(score(task, m) for m in runs) / len(runs) if runs else 0.0


def success_rate(task: Any, runs: Sequence[Mapping[str, Any]]) -> float:
    return sum(success(task, m) for m in runs) / len(runs) if runs else 0.0
