"""Floors and the ceiling of a benchmark split: what a figure must beat, and what is reachable.

* **Best constant tree**: the one tree that maximises mean exact success over the split's tasks,
  searched on *training* seeds (0..) among every reference-tree variant of every registered task,
  the paper's trees and random grammar samples, then scored on the evaluation seeds. A model
  that writes one tree for every prompt scores this; a model's figure means something only above.
* **Random trees**: samples of the grammar (the agent's primitives), each scored on every task.
* **Oracle** (the ceiling): per task, the best reference-tree variant, chosen on training seeds,
  scored on the evaluation seeds.

:func:`compute_floors` writes nothing; ``run_experiment`` stores its result in
``DIR/floors.json`` for the tables. (The untrained base is a model of the grid, not a floor here.)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

TRAIN_SEEDS = (0, 1, 2)
"""Seeds the constant tree and the oracle are chosen on (never evaluation seeds)."""
RANDOM_TREES = 40


def _rates(scores: Sequence[Any]) -> dict[str, float]:
    from .stats import mean_over

    return {
        "exact": mean_over([float(s.success_rate) for s in scores]),
        "paper": mean_over([float(s.paper_success_rate) for s in scores]),
        "score": mean_over([float(s.score) for s in scores]),
    }


def _pick_best(scores: Any) -> str:
    """The best variant: the highest mean exact score, then the highest exact success rate,
    then the first in ``scores``' order."""
    order = list(scores)
    return str(max(order, key=lambda k: (scores[k].score, scores[k].success_rate, -order.index(k))))


def compute_floors(
    suite: Any,
    split: str,
    *,
    seeds: Sequence[int],
    steps: int,
    train_seeds: Sequence[int] = TRAIN_SEEDS,
    random_trees: int = RANDOM_TREES,
    workers: int | None = None,
    executor: str = "process",
) -> dict[str, Any]:
    """The floors and ceiling of ``suite``'s ``split`` (see the module docstring)."""
    from minions import default_grammar, primitives_of, sample_trees
    from sim.env import registry
    from sim.tasks import list_tasks, score_trees

    from ..datasets import tasks as T

    T.check_seeds(train_seeds, what="floor search seeds")
    env = suite.env
    tasks = [t.task for t in suite.split(split)]
    kinds = {t.name: t.kind for t in suite.split(split)}
    env_class = registry[env].env_class()
    agent = primitives_of(env_class.agent_class)
    task_trees = env_class.reference_trees

    def score(trees: list[str], task_list: list[Any], on: Sequence[int]) -> list[Any]:
        return score_trees(
            trees, task_list, env=env, seeds=on, steps=steps, workers=workers, executor=executor
        )

    # the oracle: each task's best variant on training seeds, then on the evaluation seeds
    oracle: dict[str, Any] = {}
    variants = {t.name: task_trees(t) for t in tasks}
    flat = [(t, v) for t in tasks for v in variants[t.name]]
    got = score([variants[t.name][v] for t, v in flat], [t for t, _ in flat], train_seeds)
    by_task: dict[str, dict[str, Any]] = {t.name: {} for t in tasks}
    for (t, v), s in zip(flat, got, strict=True):
        by_task[t.name][v] = s
    known = [t for t in tasks if variants[t.name]]  # a world without hand-written trees: none
    chosen = [variants[t.name][_pick_best(by_task[t.name])] for t in known]
    for t, x, s in zip(known, chosen, score(chosen, known, seeds) if known else [], strict=True):
        oracle[t.name] = {"tree": x, **_rates([s])}

    # the constant tree: every variant of every registered task, the paper's trees, samples
    pool: dict[str, None] = {}
    for task in list_tasks(env):  # the reference trees include the paper's, where they exist
        for x in task_trees(task).values():
            pool[x] = None
    samples = [
        s.tree.to_xml(pretty=False)
        for s in sample_trees(random_trees, seed=0, grammar=default_grammar(), primitives=agent)
    ]
    for x in samples:
        pool[x] = None
    candidates = list(pool)
    flat2 = [(x, t) for x in candidates for t in tasks]
    got2 = score([x for x, _ in flat2], [t for _, t in flat2], train_seeds)
    n = len(tasks)
    means: dict[str, list[float]] = {}
    for k, x in enumerate(candidates):
        block = got2[k * n : (k + 1) * n]
        means[x] = [sum(s.success_rate for s in block) / n, sum(s.score for s in block) / n]
    constant = max(candidates, key=lambda x: (means[x][0], means[x][1], -candidates.index(x)))
    constant_eval = score([constant] * n, tasks, seeds)

    # random trees on the evaluation seeds
    flat3 = [(x, t) for x in samples for t in tasks]
    got3 = score([x for x, _ in flat3], [t for _, t in flat3], seeds)
    random_by_task: dict[str, list[Any]] = {t.name: [] for t in tasks}
    for (_, t), s in zip(flat3, got3, strict=True):
        random_by_task[t.name].append(s)

    return {
        "suite": suite.name,
        "split": split,
        "seeds": list(seeds),
        "steps": steps,
        "train_seeds": list(train_seeds),
        "kinds": kinds,
        "constant": {
            "tree": constant,
            "candidates": len(candidates),
            "train_exact": means[constant][0],
            "tasks": {t.name: _rates([s]) for t, s in zip(tasks, constant_eval, strict=True)},
        },
        "random": {
            "trees": len(samples),
            "tasks": {name: _rates(v) for name, v in random_by_task.items()},
        },
        "oracle": {"tasks": oracle} if oracle else None,
    }
