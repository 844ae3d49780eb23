"""One-call entry points: simulate a tree."""

from __future__ import annotations

from typing import Any

from .env import TreeLike, make


def simulate(
    tree: TreeLike,
    *,
    env: str = "Foraging-v1",
    seed: int = 0,
    executor: str = "auto",
    **params: Any,
) -> dict[str, Any]:
    """Run ``tree`` (a Node or XML) once in ``env`` and return its metrics.

    ``params`` are the environment's (``agents``, ``parts``, ``steps``, ...). Raises
    ``TreeParseError`` for bad XML, ``ExecutionError`` for a tree the agent cannot run.
    """
    instance = make(env, seed=seed, **params)
    instance.reset(seed=seed)
    return instance.run(tree, executor=executor)  # type: ignore[arg-type]
