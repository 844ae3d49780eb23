"""Composed trees kept only when the simulator says they work: the ``compose`` recipe.

The search (:mod:`trainers.datasets.search`) finds high-scoring trees, but many of them are
exploits a person would not write and a small model cannot map from a task's words. An
environment that can write readable trees for its tasks (:meth:`sim.env.Env.composed_trees`:
foraging's composer, :mod:`sim.envs.foraging.compose`) gives a few variants per task; this module
simulates them on several seeds, keeps a variant when the task succeeds on most seeds, and ranks
the kept ones by the task's score. An environment without a composer has none: its trees come
from the search.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from minions import ConfigError, parse_xml

from . import tasks as T
from .search import Found, Simulations, resolve


def has_composer(env: str) -> bool:
    """Whether ``env`` writes readable trees for its tasks (:meth:`sim.env.Env.composed_trees`)."""
    import sim
    from sim.env import Env

    cls = sim.registry[env].env_class()
    return cls.composed_trees.__func__ is not Env.composed_trees.__func__  # type: ignore[attr-defined]


def candidates(task: Any, primitives: Any, env: str = "Foraging-v1") -> list[str]:
    """The environment's composed trees for ``task`` (canonical first), written with
    ``primitives``; a :class:`~minions.ConfigError` when it has no composer or lacks a
    primitive they need."""
    import sim

    t = T.get_task(task, env)
    trees = sim.registry[env].env_class().composed_trees(t, primitives)
    if trees is None:
        raise ConfigError(f"{env} has no composer of readable trees; use the search recipe")
    return list(trees)


def compose(
    tasks: Sequence[Any],
    *,
    env: str = "Foraging-v1",
    seeds: Sequence[int] = (100, 101, 102, 103),
    steps: int = 500,
    keep: int = 1,
    min_success: float = 0.5,
    agent: Any = None,
    sims: Simulations | None = None,
) -> dict[str, list[Found]]:
    """Per task name, up to ``keep`` composed trees that succeed on at least ``min_success`` of
    the seeds, best first (ties: the canonical variant first); ``[]`` when none does.

    These are dataset rows: a benchmark suite's test task, or a seed in the evaluation range,
    is a :class:`~minions.ConfigError`."""
    resolved = [T.get_task(t, env) for t in tasks]
    T.refuse_test(resolved, env, what="composed dataset")
    T.check_seeds(seeds, what="compose seeds")
    _, _, prims = resolve(agent, None, env)
    sims = sims or Simulations(env=env, steps=steps, agent=agent)
    per_task = {t.name: candidates(t, prims, env) for t in resolved}
    everything = list(dict.fromkeys(x for xs in per_task.values() for x in xs))
    runs = dict(zip(everything, sims.run(everything, seeds), strict=True))
    out: dict[str, list[Found]] = {}
    for task in resolved:
        kept = []
        for rank, xml in enumerate(per_task[task.name]):
            metrics = runs[xml]
            if metrics is None:
                continue
            rate = T.success_rate(task, metrics)
            if rate < min_success:
                continue
            score = T.mean_score(task, metrics)
            found = Found(
                task=task.name,
                xml=xml,
                score=score,
                success_rate=rate,
                seeds=tuple(seeds),
                metrics=tuple(metrics),
                nodes=parse_xml(xml).size,  # as the search counts them
                search_score=score,
            )
            kept.append((-round(score, 3), rank, found))
        out[task.name] = [f for _, _, f in sorted(kept, key=lambda k: k[:2])[:keep]]
    return out
