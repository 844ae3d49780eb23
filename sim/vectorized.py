"""Compiling a behavior tree once into mask operations over every agent.

A compiled program is ``program(active) -> succeeded``: ``active`` is the set of agents (a bit
mask, see :mod:`sim.masks`) that reach the node this tick, the result the subset for which the
node returned True. Composites short-circuit per agent exactly as the per-agent reference
interpreter (:class:`minions.core.execute.TreeRunner`) does:

* Sequence: ``active &= child(active)`` child after child (an agent stops at its first failure);
* Selector: ``done |= r; active &= ~r`` child after child (an agent stops at its first success);
* BehaviorTree: its single child.

A leaf is the agent world's vectorised primitive, ``impl(active) -> succeeded``, which acts on
the agents in ``active`` only. A user's composite node kind (an Inverter, ...) runs its scalar
rule once per agent over single-agent masks (exact, since within a tick an agent's actions never
change what another agent senses), or, faster, a mask rule registered with
:func:`register_vector_rule`. A tree that uses a primitive with no vectorised form raises
:class:`NotVectorizable`, and environments fall back to the reference interpreter.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from minions.core import nodes
from minions.core.errors import ExecutionError
from minions.core.primitives import PrimitiveSet
from minions.core.tree import Node, child_paths

Program = Callable[[int], int]
"""A compiled node: ``program(active_mask) -> success_mask`` (a subset of ``active_mask``)."""

VectorRule = Callable[[Sequence[Program], int], int]
"""How a composite combines compiled children over a mask: ``rule(children, active)``."""


class NotVectorizable(ExecutionError):
    """The tree can run, but not vectorised (a kind or primitive has no vector form)."""


def _sequence(children: Sequence[Program], active: int) -> int:
    for child in children:
        if not active:
            return 0
        active = child(active)
    return active


def _selector(children: Sequence[Program], active: int) -> int:
    done = 0
    for child in children:
        if not active:
            break
        succeeded = child(active)
        done |= succeeded
        active &= ~succeeded
    return done


VECTOR_RULES: dict[str, VectorRule] = {
    "BehaviorTree": _sequence,
    "Sequence": _sequence,
    "Selector": _selector,
}
"""Vector rules by node-kind name."""


def register_vector_rule(name: str, rule: VectorRule, *, replace: bool = False) -> None:
    """Vectorise a composite node kind, e.g. an Inverter: ``lambda ch, a: a & ~ch[0](a)``."""
    if name in VECTOR_RULES and not replace:
        raise ExecutionError(f"a vector rule for {name!r} is already registered")
    VECTOR_RULES[name] = rule


def check_tree(
    tree: Node, primitives: PrimitiveSet, *, registry: nodes.NodeRegistry | None = None
) -> None:
    """Raise :class:`ExecutionError` (with the node path) if the agent cannot run ``tree``."""
    reg = registry or nodes.registry
    for path, node in tree.walk_paths():
        kind = reg.get(node.kind)
        if kind is None:
            raise ExecutionError(
                f"{path}: unknown node kind {node.kind!r}; known: {', '.join(reg.names())}"
            )
        if kind.is_leaf:
            name = (node.text or "").strip()
            prim = primitives.get(name)
            if prim is None:
                allowed = ", ".join(primitives.names(node.kind)) or "none"
                raise ExecutionError(
                    f"{path}: {primitives.owner} has no {node.kind} {name!r}; allowed: {allowed}"
                )
            if prim.node_type != node.kind:
                raise ExecutionError(f"{path}: {name} is a {prim.node_type}, not a {node.kind}")
        elif not node.children:
            raise ExecutionError(f"{path}: a {node.kind} needs at least one child")


def compile_tree(
    tree: Node,
    primitives: PrimitiveSet,
    impls: Mapping[str, Program],
    *,
    registry: nodes.NodeRegistry | None = None,
) -> Program:
    """Compile ``tree`` into one program over agent masks (checks the tree first)."""
    check_tree(tree, primitives, registry=registry)
    reg = registry or nodes.registry
    return _compile(tree, "/" + tree.kind, reg, impls)


def _compile(
    node: Node, path: str, reg: nodes.NodeRegistry, impls: Mapping[str, Program]
) -> Program:
    kind = reg[node.kind]
    if kind.is_leaf:
        name = (node.text or "").strip()
        impl = impls.get(name)
        if impl is None:
            raise NotVectorizable(f"{path}: primitive {name!r} has no vectorised form")
        return impl
    rule = VECTOR_RULES.get(node.kind)
    children = [
        _compile(child, child_path, reg, impls)
        for child_path, child in zip(child_paths(node, path), node.children, strict=True)
    ]
    if rule is None:
        assert kind.rule is not None
        return _per_agent(kind.rule, node.children, children)
    if len(children) == 1 and rule in (_sequence, _selector):
        return children[0]
    if rule is _sequence:
        return _make_sequence(children)
    if rule is _selector:
        return _make_selector(children)
    kids = tuple(children)
    return lambda active: rule(kids, active) & active


def _per_agent(
    rule: nodes.CompositeRule, nodes_: Sequence[Node], children: list[Program]
) -> Program:
    """A composite's scalar rule, run for one agent after another (bit by bit)."""
    by_node = {id(child): prog for child, prog in zip(nodes_, children, strict=True)}

    def run(active: int) -> int:
        done = 0
        rest = active
        while rest:
            bit = rest & -rest
            rest ^= bit

            def tick(child: Node, bit: int = bit) -> bool:
                return bool(by_node[id(child)](bit))

            if rule(nodes_, tick):
                done |= bit
        return done

    return run


def _make_sequence(children: list[Program]) -> Program:
    kids = tuple(children)
    if len(kids) == 2:
        first, second = kids

        def seq2(active: int) -> int:
            active = first(active)
            return second(active) if active else 0

        return seq2

    def seq(active: int) -> int:
        for child in kids:
            if not active:
                return 0
            active = child(active)
        return active

    return seq


def _make_selector(children: list[Program]) -> Program:
    kids = tuple(children)

    def sel(active: int) -> int:
        done = 0
        for child in kids:
            succeeded = child(active)
            done |= succeeded
            active &= ~succeeded
            if not active:
                break
        return done

    return sel
