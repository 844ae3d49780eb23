"""Ticking a behavior tree against one agent, with the paper's semantics.

Every tick runs the whole tree from the root; every node returns True or False. Composites
combine their children by their node kind's rule (Selector = OR, Sequence = AND, both with
short-circuit); a leaf calls the agent's primitive named by its text, through the agent's
:class:`~minions.core.primitives.PrimitiveSet` only. A StateAction sets a sticky mode on the
agent and an ActuatorAction acts at once; both are the agent's business. A primitive that
returns None counts as success.

This is the reference interpreter: the simulator's vectorised execution is tested against it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from . import nodes
from .errors import ExecutionError
from .primitives import PrimitiveSet, primitives_of
from .tree import Node


class TreeRunner:
    """A tree bound to one agent; checks once that every leaf can run, then ticks fast."""

    def __init__(
        self,
        tree: Node,
        agent: object,
        *,
        primitives: PrimitiveSet | None = None,
        registry: nodes.NodeRegistry | None = None,
    ) -> None:
        self.tree = tree
        self.agent = agent
        self._registry = registry or nodes.registry
        pset = primitives or primitives_of(agent)
        calls = pset.bind(agent)
        self._program = self._compile(tree, "/" + tree.kind, pset, calls)

    def _compile(
        self, node: Node, path: str, pset: PrimitiveSet, calls: dict[str, Callable[[], Any]]
    ) -> Callable[[], bool]:
        kind = self._registry.get(node.kind)
        if kind is None:
            raise ExecutionError(
                f"{path}: unknown node kind {node.kind!r}; "
                f"known: {', '.join(self._registry.names())}"
            )
        if kind.is_leaf:
            name = (node.text or "").strip()
            prim = pset.get(name)
            if prim is None:
                raise ExecutionError(f"{path}: {pset.owner} has no primitive {name!r}")
            if prim.node_type != node.kind:
                raise ExecutionError(f"{path}: {name} is {_a(prim.node_type)}, not {_a(node.kind)}")
            call = calls[name]

            def leaf() -> bool:
                result = call()
                return True if result is None else bool(result)

            return leaf
        from .tree import child_paths

        programs = [
            self._compile(child, child_path, pset, calls)
            for child_path, child in zip(child_paths(node, path), node.children, strict=True)
        ]
        by_node = dict(zip((id(c) for c in node.children), programs, strict=True))
        rule = kind.rule
        assert rule is not None
        children = node.children

        def composite() -> bool:
            return rule(children, lambda child: by_node[id(child)]())

        return composite

    def tick(self) -> bool:
        """Run the tree once from the root."""
        return self._program()


def _a(word: str) -> str:
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def tick(tree: Node, agent: object) -> bool:
    """Tick ``tree`` once against ``agent`` (builds a :class:`TreeRunner` each call)."""
    return TreeRunner(tree, agent).tick()
