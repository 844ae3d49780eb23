"""Shot examples for benchmark trials that never give the answer.

A suite trial with k shots shows the model k (task, tree) pairs before its task. Each shot is
a *training* task of the suite (:func:`pool`): its prompt a template phrasing, its tree the
environment's reference tree for that task. A shot is usable for an evaluated task only when

* its goals are disjoint from the evaluated task's (no goal, part and area, in common), and
* its tree does not succeed (exact rule) on the evaluated task on any of the trial's seeds —
  checked by simulation (:func:`usable`), so no shot can be copied as the answer.

Which shots a trial gets is drawn from a seed of the trial (:func:`choose`) and recorded in its
row (``shots_used``).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Shot:
    task: str
    prompt: str
    tree: str

    def to_dict(self) -> dict[str, str]:
        return {"task": self.task, "prompt": self.prompt}


def _seed(text: str) -> int:
    return zlib.crc32(text.encode("utf-8"))


def pool(suite: Any) -> list[Shot]:
    """A shot for every training task of ``suite``: a template prompt and the reference tree."""
    from minions.core.tree import parse_xml, to_xml
    from sim.envs.foraging.trees import paper_tree, task_tree

    from ..datasets import tasks as T
    from ..datasets.templates import task_prompts

    shots = []
    for item in suite.split("train"):
        task = item.task
        texts = task_prompts(
            T.goals_of(task),
            "layman",
            1,
            seed=_seed(f"shot/{task.name}"),
            leave=T.left_alone(task),
        )
        if not texts:
            continue
        xml = paper_tree(task) or task_tree(task)
        shots.append(Shot(task.name, texts[0], to_xml(parse_xml(xml), pretty=False)))
    return shots


def _disjoint(a: Any, b: Any) -> bool:
    return not ({(g.part, g.area) for g in a.positive} & {(g.part, g.area) for g in b.positive})


def usable(
    shots: Sequence[Shot],
    tasks: Sequence[Any],
    *,
    env: str,
    seeds: Sequence[int],
    steps: int,
    workers: int | None = None,
    executor: str = "process",
) -> dict[str, list[Shot]]:
    """Per evaluated task, the shots with disjoint goals whose trees fail it on every seed
    (one batch of simulations for all pairs)."""
    from sim.tasks import score_trees

    pairs = [(t, s) for t in tasks for s in shots if _disjoint(t, _task(s.task, env))]
    scores = score_trees(
        [s.tree for _, s in pairs],
        [t for t, _ in pairs],
        env=env,
        seeds=seeds,
        steps=steps,
        workers=workers,
        executor=executor,
    )
    out: dict[str, list[Shot]] = {t.name: [] for t in tasks}
    for (t, s), got in zip(pairs, scores, strict=True):
        if got.valid and not any(got.exact):
            out[t.name].append(s)
    return out


def _task(name: str, env: str) -> Any:
    from sim.tasks import get_task

    return get_task(name, env=env)


def choose(options: Mapping[str, Sequence[Shot]], task: str, k: int, key: str) -> list[Shot]:
    """``k`` shots for ``task`` drawn without replacement with a seed from ``key`` (the trial)."""
    if k == 0:
        return []
    items = list(options.get(task, ()))
    if len(items) < k:
        raise ValueError(f"{task}: {k} shots asked, {len(items)} usable")
    rng = np.random.default_rng(_seed(key))
    return [items[i] for i in rng.choice(len(items), size=k, replace=False)]


def example_set(shots: Sequence[Shot]) -> Any:
    """The shots as an :class:`~minions.generation.prompts.ExampleSet`, in order."""
    from minions.generation.prompts import Example, ExampleSet

    return ExampleSet(
        tuple(Example(tree=s.tree, task={"layman": s.prompt}) for s in shots),
        None,
        "benchmark shots",
    )
