"""Task prompts for training, in the three styles, many phrasings each, none an evaluation's.

The words are the environment's (:func:`sim.tasks.prompt_writer`: the (part, area) writer of
:mod:`sim.envs.foraging.phrases`, or the clauses of an environment's own task model put into
:mod:`sim.phrases`'s frames); this module draws distinct prompts with a seed and checks each
against the evaluation prompts (:mod:`trainers.datasets.leakage`: the paper's nine and the
benchmark suites' test prompts), dropping a near-copy of one or a prompt that shares a run of
five words with one. It names no environment's parts, areas or primitives.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sim.phrases import STYLES

from . import leakage

__all__ = ["STYLES", "prompts_for", "task_prompts"]


def task_prompts(
    goals: Sequence[tuple[str, str | None]],
    style: str,
    n: int,
    *,
    seed: int = 0,
    avoid: Sequence[str] = (),
    attempts: int = 50,
    leave: Sequence[str] = (),
) -> list[str]:
    """Up to ``n`` distinct prompts for ``goals`` in ``style``; never a near-copy of one of the
    paper's nine evaluation prompts, nor of a text in ``avoid``, and never sharing a run of five
    words with an evaluation prompt (the paper's nine, every suite's test prompts:
    :func:`~trainers.datasets.leakage.shared_run`).

    Deterministic for a seed; fewer than ``n`` only when the templates run out of distinct
    texts within ``attempts * n`` draws.
    """
    from sim.tasks import write_goals_prompt

    def write(rng: np.random.Generator) -> str:
        return write_goals_prompt(goals, style, rng, leave)

    return _distinct(write, n, seed, avoid, attempts)


def prompts_for(
    task: Any,
    style: str,
    n: int,
    *,
    env: str = "Foraging-v1",
    seed: int = 0,
    avoid: Sequence[str] = (),
    attempts: int = 50,
) -> list[str]:
    """Up to ``n`` distinct prompts for ``task`` (a name or a task of ``env``) in ``style``, in
    the environment's words (:func:`sim.tasks.prompt_writer`), checked as :func:`task_prompts`
    checks them."""
    from . import tasks as T

    t = T.get_task(task, env)
    write = T.api().prompt_writer(env)
    return _distinct(lambda rng: write(t, style, rng), n, seed, avoid, attempts)


def _distinct(
    write: Callable[[np.random.Generator], str],
    n: int,
    seed: int,
    avoid: Sequence[str],
    attempts: int,
) -> list[str]:
    rng = np.random.default_rng(seed)
    out: list[str] = []
    seen: set[str] = set()
    blocked = [leakage.tokens(t) for t in avoid]
    for _ in range(max(1, attempts) * max(1, n)):
        if len(out) >= n:
            break
        text = write(rng)
        key = leakage.normalise(text)
        if key in seen:
            continue
        seen.add(key)
        if leakage.leaks(text) is not None or leakage.shared_run(text) is not None:
            continue
        toks = leakage.tokens(text)
        if any(leakage.is_near(toks, b) for b in blocked):
            continue
        out.append(text)
    return out
