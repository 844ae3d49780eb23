"""The task interface the datasets use: ``sim.tasks`` (issue 8 §3), in one place.

Tasks resolve against an environment's registered tasks (``Foraging-v1`` by default; an
environment registers its own with ``sim.tasks.register_goals`` / ``register_task``). Scores in
rows always come from ``task.score(metrics)`` (the exact score) and success is the exact rule;
the paper's rule is :func:`paper_success`.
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


def get_task(name: Any, env: str = "Foraging-v1") -> Any:
    """A task by name or composition (``"find"``, ``"good:construction,scrap:waste"``)."""
    if not isinstance(name, str):
        return name
    try:
        return api().get_task(name, env=env)
    except ConfigError as exc:
        raise ConfigError(f"unknown task {name!r}: {exc}") from None
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"unknown task {name!r}: {exc}") from None


def list_tasks(env: str = "Foraging-v1") -> list[Any]:
    """Every registered task of ``env`` (test tasks of its benchmark suites included: training
    takes :func:`train_tasks`)."""
    return list(api().list_tasks(env=env))


def train_tasks(env: str = "Foraging-v1") -> list[Any]:
    """The registered tasks of ``env`` that no benchmark suite holds out: every default task
    list of a dataset recipe or trainer."""
    from sim.suites import train_tasks as suite_train_tasks

    return list(suite_train_tasks(env))


def cover_tasks(env: str = "Foraging-v1") -> list[Any]:
    """Every composition of the goal vocabulary of ``env`` whose effect no suite holds out
    (:func:`sim.suites.cover_tasks`): registered or not, for a dataset that covers the task
    space."""
    from sim.suites import cover_tasks as suite_cover_tasks

    return list(suite_cover_tasks(env))


def solved_tests(
    runs: Sequence[Mapping[str, Any]], env: str = "Foraging-v1", *, min_success: float = 0.5
) -> list[str]:
    """The test tasks of the suites of ``env`` that a tree's runs solve exactly on at least
    ``min_success`` of them: a training tree that does a test task's job (whatever its own
    task says) leaks that task, so datasets drop it."""
    from sim.suites import test_tasks

    if not runs:
        return []
    return [t.name for t in test_tasks(env) if success_rate(t, runs) >= min_success]


def refuse_test(tasks: Sequence[Any], env: str = "Foraging-v1", *, what: str = "training") -> None:
    """Raise :class:`ConfigError` when a task is held out by a benchmark suite of ``env``."""
    from sim.suites import refuse_test_tasks

    refuse_test_tasks([get_task(t, env) for t in tasks], env, what=what)


def is_test(task: Any, env: str = "Foraging-v1") -> bool:
    """Whether ``task`` is held out by a benchmark suite of ``env`` (compared by effect)."""
    from sim.suites import suites_of

    t = get_task(task, env)
    return any(s.is_test(t) for s in suites_of(env))


def check_seeds(seeds: Sequence[int], *, what: str = "seeds") -> None:
    """Raise :class:`ConfigError` for seeds in the benchmark's evaluation range (10^6 up)."""
    from sim.suites import check_train_seeds

    check_train_seeds(seeds, what=what)


def goals_of(task: Any) -> tuple[tuple[str, str | None], ...]:
    """A task's positive goals (what must happen) as ``(part, area)`` pairs, in the task's
    order; the part types it leaves alone are :func:`left_alone`."""
    return tuple(
        (str(g.part), None if g.area is None else str(g.area))
        for g in task.goals
        if not getattr(g, "never", False)
    )


def subtasks(task: Any, env: str = "Foraging-v1") -> list[str]:
    """The simpler tasks a composed task is made of (each goal alone, for (part, area) goals;
    the environment's own answer where it has a task model, :class:`sim.tasks.TaskSpace`)."""
    t = get_task(task, env)
    space = api().task_space(env)
    if space is not None:
        return list(space.subtasks(t)) if space.subtasks is not None else []
    goals = goals_of(t)
    if len(goals) < 2:
        return []
    return [part if area is None else f"{part}:{area}" for part, area in goals]


def agent_of(env: str = "Foraging-v1") -> str:
    """The import path (``module:Class``) of the robot ``env`` runs by default: what rows and
    trainers record as their agent."""
    from sim.env import registry

    if env not in registry:
        raise ConfigError(f"unknown environment {env!r}")
    from minions.core.primitives import class_spec, load_agent

    cls = registry[env].env_class().agent_class
    if cls is load_agent("sim.robot:RobotAgent"):
        return "sim.robot:RobotAgent"  # the recorded name of the foraging robot
    return class_spec(cls)


def left_alone(task: Any) -> tuple[str, ...]:
    """The part types a task names only to leave them alone (``!scrap``)."""
    return tuple(str(g.part) for g in task.goals if getattr(g, "never", False))


def score(task: Any, metrics: Mapping[str, Any]) -> float:
    """The exact score (goals minus side effects) in [0, 1]."""
    return float(task.score(metrics))


def success(task: Any, metrics: Mapping[str, Any]) -> bool:
    """Exact success: goals met and no side effect."""
    return bool(task.exact_success(metrics))


def paper_success(task: Any, metrics: Mapping[str, Any]) -> bool:
    """The paper's rule (each of the task's metrics above zero)."""
    return bool(task.paper_success(metrics))


def mean_score(task: Any, runs: Sequence[Mapping[str, Any]]) -> float:
    return sum(score(task, m) for m in runs) / len(runs) if runs else 0.0


def success_rate(task: Any, runs: Sequence[Mapping[str, Any]]) -> float:
    return sum(success(task, m) for m in runs) / len(runs) if runs else 0.0
