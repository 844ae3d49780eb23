"""Many ``(tree, seed)`` simulations of one environment in one batched world.

An environment whose world holds a batch of independent simulations in flat arrays (each with its
own generator; :class:`~sim.envs.foraging.world.ForagingWorld`,
:class:`~sim.envs.zones.world.ZonesWorld`) runs a batch through :func:`run_batch`: one compiled
mask program per distinct tree over the robots of its simulations, so every simulation's metrics
equal those of a lone ``env_cls(seed=seed).run(tree)``. The world gives ``agents`` (robots per
simulation), ``set_executor``, the tick protocol (``begin_tick``, ``end_tick``, ``advance``) and
``metrics(s)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from minions.core.errors import ExecutionError

from .env import Env, TreeLike, as_tree
from .masks import range_mask
from .vectorized import NotVectorizable, Program, check_tree, compile_tree

Result = dict[str, Any] | BaseException


def run_batch(
    jobs: Sequence[tuple[TreeLike, int]],
    params: Mapping[str, Any],
    *,
    env_cls: type[Env],
    make_world: Callable[..., Any],
    impls: Callable[[type, Any], dict[str, Program]],
    env_id: str,
    finish: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> list[Result]:
    """Simulate ``jobs`` with the same ``params``: ``make_world(generators, **proto.params())``
    builds the batched world, ``impls(agent, world)`` its vectorised primitives, ``finish`` adds
    to each simulation's metrics (``env_id`` names the env when the class has no spec).

    A tree that fails to parse or check gives its exception; a tree that cannot be vectorised
    runs alone on the reference interpreter; if the batch raises while running, every job is
    rerun alone so that only the failing ones fail.
    """
    proto: Any = env_cls(**{**params, "seed": 0})
    results: list[Result | None] = [None] * len(jobs)
    batch: list[tuple[int, Any, int]] = []
    for k, (tree, seed) in enumerate(jobs):
        try:
            node = as_tree(tree)
            check_tree(node, proto.primitives)
            batch.append((k, node, seed))
        except Exception as exc:
            results[k] = exc
    if batch:
        try:
            done = _run_world(batch, proto, env_cls, params, make_world, impls, env_id, finish)
        except Exception:
            done = {k: _run_alone(env_cls, params, node, seed) for k, node, seed in batch}
        for k, result in done.items():
            results[k] = result
    return [r if r is not None else ExecutionError("job did not run") for r in results]


def _run_alone(env_cls: type[Env], params: Mapping[str, Any], tree: Any, seed: int) -> Result:
    try:
        return env_cls(**{**params, "seed": seed}).run(tree)
    except Exception as exc:
        return exc


def _run_world(
    batch: list[tuple[int, Any, int]],
    proto: Any,
    env_cls: type[Env],
    params: Mapping[str, Any],
    make_world: Callable[..., Any],
    impls: Callable[[type, Any], dict[str, Program]],
    env_id: str,
    finish: Callable[[dict[str, Any]], dict[str, Any]] | None,
) -> dict[int, Result]:
    world = make_world([np.random.default_rng(seed) for _, _, seed in batch], **proto.params())
    world.set_executor("vector")
    primitives = impls(proto.agent, world)
    programs: dict[Any, tuple[Program, int]] = {}
    alone: list[int] = []
    n = world.agents
    for s, (_k, node, _seed) in enumerate(batch):
        mask = range_mask(s * n, (s + 1) * n)
        if node in programs:
            prog, m = programs[node]
            programs[node] = (prog, m | mask)
            continue
        try:
            programs[node] = (compile_tree(node, proto.primitives, primitives), mask)
        except NotVectorizable:
            alone.append(s)
    ticks = list(programs.values())
    for _ in range(proto.steps):
        world.begin_tick()
        for prog, mask in ticks:
            prog(mask)
        world.end_tick()
        world.advance()
    spec_id = proto.spec.id if proto.spec else env_id
    out: dict[int, Result] = {}
    for s, (k, node, seed) in enumerate(batch):
        if s in alone:
            out[k] = _run_alone(env_cls, params, node, seed)
            continue
        metrics = world.metrics(s)
        metrics["env"] = spec_id
        metrics["seed"] = seed
        out[k] = finish(metrics) if finish is not None else metrics
    return out
