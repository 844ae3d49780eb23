"""The task interface the datasets use: ``sim.tasks`` (issue 8 §3), or a stand-in until it lands.

Everything here goes through :func:`api`, which returns the module that provides ``Goal``,
``Task``, ``get_task``, ``list_tasks`` and ``score_trees``: ``sim.tasks`` when it has them,
else :mod:`trainers.datasets._tasks` (the same names and rules, over the metrics the foraging
environment reports today). Scores in rows always come from ``task.score(metrics)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

from minions.errors import ConfigError


def api() -> ModuleType:
    """The module holding the task interface."""
    import sim.tasks as tasks

    if all(hasattr(tasks, n) for n in ("get_task", "list_tasks", "score_trees", "Goal")):
        return tasks
    from . import _tasks

    return _tasks


def get_task(name: Any) -> Any:
    """A task by name or composition (``"find"``, ``"good:construction,scrap:waste"``)."""
    if not isinstance(name, str):
        return name
    try:
        return api().get_task(name)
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
