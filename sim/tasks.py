"""The paper's tasks (Find, Clean, Maintain): success as the paper counts it, and a score.

Success is the paper's: every metric of the task above zero.

* **find** — good parts picked up;
* **clean** — scrap parts picked up, scrap parts dropped in the waste;
* **maintain** — good parts picked up, good parts dropped in the storage, scrap parts picked up,
  scrap parts dropped in the waste.

The score in [0, 1] rewards progress, for training: the share of parts picked up, how far the
picked-up parts were carried toward their target area, and the share delivered.

:func:`reward` has trl's reward shape, ``reward(completions, **kwargs) -> list[float]``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

TASKS = ("find", "clean", "maintain")


@dataclass(frozen=True)
class Task:
    """A task: the metrics that must be above zero for success."""

    name: str
    metrics: tuple[str, ...]
    description: str


TASK_SPECS: dict[str, Task] = {
    "find": Task("find", ("good_parts_picked_up",), "Find a good part and pick it up."),
    "clean": Task(
        "clean",
        ("scrap_parts_picked_up", "scrap_parts_in_waste"),
        "Find as many scrap parts as you can and bring them to the waste.",
    ),
    "maintain": Task(
        "maintain",
        (
            "good_parts_picked_up",
            "good_parts_in_storage",
            "scrap_parts_picked_up",
            "scrap_parts_in_waste",
        ),
        "Find as many parts as you can, bring good parts to the storage, while "
        "taking any scrap parts you find to the waste.",
    ),
}


def _share(metrics: Mapping[str, Any], key: str, kind: str) -> float:
    n = int(metrics.get("n_parts", 0)) // 2
    return min(1.0, float(metrics.get(key, 0)) / n) if n else 0.0


def _deliver(
    metrics: Mapping[str, Any], kind: str, picked: str, target: str, delivered: str
) -> float:
    return (
        0.25 * _share(metrics, picked, kind)
        + 0.25 * float(metrics.get(f"{kind}_progress_to_{target}", 0.0))
        + 0.5 * _share(metrics, delivered, kind)
    )


def task_success(metrics: Mapping[str, Any]) -> dict[str, bool]:
    """Per task: every one of its metrics is above zero."""
    return {
        name: all(float(metrics.get(key, 0)) > 0 for key in task.metrics)
        for name, task in TASK_SPECS.items()
    }


def task_score(metrics: Mapping[str, Any]) -> dict[str, float]:
    """Per task, a progress score in [0, 1]."""
    find = _share(metrics, "good_parts_picked_up", "good")
    good = _deliver(metrics, "good", "good_parts_picked_up", "storage", "good_parts_in_storage")
    scrap = _deliver(metrics, "scrap", "scrap_parts_picked_up", "waste", "scrap_parts_in_waste")
    scores = {"find": find, "clean": scrap, "maintain": (good + scrap) / 2}
    return {k: round(min(1.0, max(0.0, v)), 6) for k, v in scores.items()}


def annotate(metrics: dict[str, Any]) -> dict[str, Any]:
    """Add ``task_success`` and ``task_score`` to a metrics dict (in place) and return it."""
    metrics["task_success"] = task_success(metrics)
    metrics["task_score"] = task_score(metrics)
    return metrics


def _text(completion: Any) -> str:
    if isinstance(completion, str):
        return completion
    if isinstance(completion, Mapping):
        return str(completion.get("content", ""))
    if isinstance(completion, Sequence) and completion:
        return _text(completion[-1])
    return ""


def extract_xml(text: str) -> str | None:
    """The ``<BehaviorTree>...</BehaviorTree>`` part of a completion, or None."""
    start = text.find("<BehaviorTree")
    end = text.rfind("</BehaviorTree>")
    if start < 0 or end < start:
        return None
    return text[start : end + len("</BehaviorTree>")]


def make_reward(
    task: str | None = None,
    *,
    env: str = "Foraging-v0",
    seeds: Sequence[int] = (0,),
    steps: int = 500,
    **params: Any,
) -> Callable[..., list[float]]:
    """A trl-shaped reward: the mean task score over ``seeds`` (invalid trees score 0.0).

    The task comes from ``task`` or, per completion, from a ``task`` column in ``kwargs``
    (what trl passes from the dataset); by default ``maintain``.
    """
    if task is not None and task not in TASK_SPECS:
        raise ValueError(f"unknown task {task!r}; tasks: {', '.join(TASKS)}")

    def reward(completions: Sequence[Any], **kwargs: Any) -> list[float]:
        from .env import registry

        tasks = kwargs.get("task")
        names: list[str | None] = []
        jobs: list[tuple[str, int]] = []
        owner: list[int] = []
        for i, completion in enumerate(completions):
            name = task
            if name is None:
                picked: Any = tasks
                if isinstance(tasks, Sequence) and not isinstance(tasks, str):
                    picked = tasks[i] if i < len(tasks) else None
                name = picked if isinstance(picked, str) else "maintain"
            names.append(name)
            try:
                xml = extract_xml(_text(completion))
            except Exception:
                xml = None
            if xml is None or name not in TASK_SPECS:
                continue
            for seed in seeds:
                jobs.append((xml, seed))
                owner.append(i)
        totals = [0.0] * len(completions)
        if jobs:
            try:  # all completions and seeds as one batch (Foraging: one vectorised world)
                spec = registry[env]
                outcomes = spec.env_class().run_many(
                    jobs, {**spec.kwargs, **params, "steps": steps}
                )
            except Exception:
                outcomes = [RuntimeError("batch failed")] * len(jobs)
            for i, outcome in zip(owner, outcomes, strict=True):
                if isinstance(outcome, dict):
                    name = names[i]
                    assert name is not None
                    totals[i] += float(outcome.get("task_score", {}).get(name, 0.0))
        return [total / len(seeds) for total in totals]

    reward.__name__ = f"sim_reward_{task or 'task'}"
    return reward


reward = make_reward()
"""The default reward: maintain (or each row's ``task``), seed 0, 500 steps."""
