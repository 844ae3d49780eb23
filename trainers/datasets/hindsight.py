"""Hindsight labels: the tasks a simulated tree actually accomplishes.

A task is accomplished when it succeeds (the exact rule: goals met, no side effect) on every
seed and scores at least ``min_score`` on average. Of the accomplished tasks only the most
specific are kept: a tree that delivers good parts to the storage accomplishes "pick up good
parts" too, but is labelled with the delivery, since that is what it shows. Tasks with the same
effect (``clean`` and ``!good,scrap:waste``) are one label, the first of the pool (the
registered name). A benchmark suite's test tasks are never labels (a label is training data). A
task ``A`` is implied by ``B`` when each goal of ``A`` is met by a goal of ``B`` (same part, and
the same area or none asked for).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from . import tasks as T


def implies(general: Any, specific: Any) -> bool:
    """Whether accomplishing ``specific`` accomplishes ``general`` too."""
    goals = T.goals_of(specific)
    return all(
        any(p == part and (area is None or area == a) for p, a in goals)
        for part, area in T.goals_of(general)
    )


def _held_out(task: Any, env: str) -> bool:
    try:
        T.refuse_test([task], env)
    except Exception:
        return True
    return False


def labels(
    runs: Sequence[Mapping[str, Any]],
    tasks: Sequence[Any] | None = None,
    *,
    min_score: float = 0.3,
    env: str = "Foraging-v1",
) -> list[tuple[str, float]]:
    """``(task name, mean score)`` of the most specific tasks the runs accomplish, best first."""
    if not runs:
        return []
    pool = [T.get_task(t, env) for t in tasks] if tasks is not None else T.train_tasks(env)
    pool = [t for t in pool if not _held_out(t, env)]
    # one task per effect: same-effect tasks imply each other and would rule each other out
    by_effect: dict[str, Any] = {}
    for t in pool:
        by_effect.setdefault(t.effect, t)
    pool = list(by_effect.values())
    done = [
        (t, T.mean_score(t, runs))
        for t in pool
        if T.success_rate(t, runs) == 1.0 and T.mean_score(t, runs) >= min_score
    ]
    kept = [
        (t, s)
        for t, s in done
        if not any(o is not t and o.name != t.name and implies(t, o) for o, _ in done)
    ]
    kept.sort(key=lambda ts: (-ts[1], ts[0].name))
    return [(t.name, round(s, 6)) for t, s in kept]
