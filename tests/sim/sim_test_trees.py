"""A small random tree generator over the robot's 18 primitives (for tests only)."""

from __future__ import annotations

import numpy as np

from minions.core.primitives import primitives_of
from minions.core.tree import Node
from sim.envs.foraging.robot import RobotAgent

PRIMS = [(p.node_type, p.name) for p in primitives_of(RobotAgent)]
ACTIONS = [pair for pair in PRIMS if pair[0] != "Condition"]
CONDITIONS = [pair for pair in PRIMS if pair[0] == "Condition"]


def random_tree(rng: np.random.Generator, *, max_depth: int = 4) -> Node:
    """A random BehaviorTree: Selectors and Sequences over random primitives."""

    def leaf() -> Node:
        pool = ACTIONS if rng.random() < 0.45 else CONDITIONS
        kind, name = pool[int(rng.integers(len(pool)))]
        return Node.leaf(kind, name)

    def node(depth: int) -> Node:
        if depth >= max_depth or (depth > 1 and rng.random() < 0.35):
            return leaf()
        kind = "Selector" if rng.random() < 0.5 else "Sequence"
        n = int(rng.integers(1, 5))
        return Node.composite(kind, *(node(depth + 1) for _ in range(n)))

    return Node.composite("BehaviorTree", node(1))
