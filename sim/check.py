"""A conformance checker for environments (like Gymnasium's ``check_env``).

``check_env("Foraging-v1")`` runs every check and returns a :class:`CheckReport`; raising is
the caller's choice (``report.raise_for_issues()``). Checks: the API shapes (``reset`` returns
``(observation, info)``, a ``numpy.random.Generator``, an agent with primitives), episodes end
after ``steps`` steps, metrics are JSON-able, same seed + same tree → same metrics, and, where
the environment has vectorised primitives, vectorised = reference interpreter.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from minions.core.errors import ConfigError
from minions.core.primitives import PrimitiveSet
from minions.core.tree import Node

from .env import Env, make


@dataclass
class CheckReport:
    """What :func:`check_env` found."""

    env: str
    issues: list[str] = field(default_factory=list)
    checks: int = 0

    @property
    def ok(self) -> bool:
        return not self.issues

    def raise_for_issues(self) -> None:
        if self.issues:
            raise ConfigError(f"{self.env} fails conformance:\n  " + "\n  ".join(self.issues))


def probe_tree(primitives: PrimitiveSet) -> Node:
    """A tree that ticks every primitive: a Selector of Sequences (condition → actions)."""
    conds = [Node.leaf(p.node_type, p.name) for p in primitives if p.node_type == "Condition"]
    acts = [Node.leaf(p.node_type, p.name) for p in primitives if p.node_type != "Condition"]
    children = [Node.composite("Sequence", c, a) for c, a in zip(conds, acts, strict=False)]
    children += [Node.composite("Sequence", c) for c in conds[len(acts) :]]
    children += acts[len(conds) :]
    children += acts[:1]
    return Node.composite("BehaviorTree", Node.composite("Selector", *children))


def check_env(
    env: str | Callable[..., Env],
    *,
    tree: Node | str | None = None,
    steps: int = 60,
    seed: int = 0,
    **params: Any,
) -> CheckReport:
    """Run every conformance check on a registered id or an Env factory (class)."""
    name = env if isinstance(env, str) else getattr(env, "__name__", repr(env))
    report = CheckReport(name)

    def build() -> Env:
        built = (
            make(env, steps=steps, seed=seed, **params)
            if isinstance(env, str)
            else env(steps=steps, seed=seed, **params)
        )
        if not isinstance(built, Env):
            raise TypeError(f"{name} did not build an Env (got {type(built).__name__})")
        return built

    def check(label: str, fn: Callable[[], str | None]) -> None:
        report.checks += 1
        try:
            problem = fn()
        except Exception as exc:
            problem = f"raised {type(exc).__name__}: {exc}"
        if problem:
            report.issues.append(f"{label}: {problem}")

    try:
        first = build()
    except Exception as exc:
        report.issues.append(f"build: raised {type(exc).__name__}: {exc}")
        return report
    probe = tree if tree is not None else probe_tree(first.primitives)
    results: dict[str, Any] = {}

    def api() -> str | None:
        if len(first.primitives) == 0:
            return "the agent declares no primitives"
        out = first.reset(seed=seed)
        if not (
            isinstance(out, tuple)
            and len(out) == 2
            and isinstance(out[0], dict)
            and isinstance(out[1], dict)
        ):
            return "reset() must return (observation: dict, info: dict)"
        if not isinstance(first.np_random, np.random.Generator):
            return "np_random must be a numpy.random.Generator"
        obs2, _ = build().reset(seed=seed)
        for key, value in out[0].items():
            if key not in obs2 or np.shape(value) != np.shape(obs2[key]):
                return f"observation {key!r} changes shape between resets"
        return None

    def episode() -> str | None:
        e = build()
        e.reset(seed=seed)
        metrics = e.run(probe)
        if e.t != steps:
            return f"run() stopped after {e.t} steps, not {steps}"
        if not isinstance(metrics, dict) or not metrics:
            return "run() must return a non-empty dict of metrics"
        json.dumps(metrics)
        results["first"] = metrics
        e.reset(seed=seed)
        e.load(probe)
        ended = [e.step() for _ in range(steps)]
        if not ended[-1] or any(ended[:-1]):
            return "step() must return True exactly at the last step"
        return None

    def determinism() -> str | None:
        again = build()
        again.reset(seed=seed)
        metrics = again.run(probe)
        if "first" in results and json.dumps(metrics, sort_keys=True) != json.dumps(
            results["first"], sort_keys=True
        ):
            return "same seed and tree gave different metrics"
        other = build()
        other.reset(seed=seed + 1)
        other.run(probe)
        return None

    def executors() -> str | None:
        e = build()
        if e.vector_primitives() is None:
            return None
        e.reset(seed=seed)
        vec = e.run(probe, executor="vector")
        e.reset(seed=seed)
        ref = e.run(probe, executor="reference")
        if json.dumps(vec, sort_keys=True) != json.dumps(ref, sort_keys=True):
            return "vectorised and reference executors disagree"
        return None

    check("api", api)
    check("episode", episode)
    check("determinism", determinism)
    check("executors", executors)
    return report
