"""Node kinds: the registry of XML tags a behavior tree may use and how each one ticks.

A node kind is either a *composite* (it has child nodes and combines their results) or a *leaf*
(its text names one of the agent's primitives, whose declared node type must equal the kind's
name). The defaults are the paper's: ``BehaviorTree`` (the root), ``Selector``, ``Sequence``,
``Condition``, ``ActuatorAction`` and ``StateAction``. Users add kinds without editing the
library::

    from minions.core.nodes import register_composite

    register_composite("Inverter", lambda children, tick: not tick(children[0]), min_children=1,
                       max_children=1)

after which a grammar may use ``"inv": ["Inverter", ["children_nodes"]]``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from .errors import ConfigError

if TYPE_CHECKING:
    from .tree import Node

Tick = Callable[["Node"], bool]
"""Ticks one child node and returns its result."""

CompositeRule = Callable[[Sequence["Node"], Tick], bool]
"""How a composite combines its children: ``rule(children, tick) -> bool``."""


@dataclass(frozen=True)
class NodeKind:
    """One XML tag of the behavior-tree language.

    ``name`` is the tag. ``symbol`` is the grammar's name for the kind (the first element of a
    terminal rule, e.g. ``"sel": ["Selector", ["children_nodes"]]``); it defaults to ``name``.
    A composite carries ``rule``; a leaf carries nothing: its text is a primitive of the agent
    whose node type is ``name``.
    """

    name: str
    category: Literal["composite", "leaf"]
    rule: CompositeRule | None = None
    symbol: str = ""
    min_children: int = 0
    max_children: int | None = None
    description: str = ""
    connector: str = field(default="")

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ConfigError(f"node kind name must be an identifier, got {self.name!r}")
        if self.category not in ("composite", "leaf"):
            raise ConfigError(f"node kind {self.name}: category must be 'composite' or 'leaf'")
        if self.category == "composite" and self.rule is None:
            raise ConfigError(f"composite node kind {self.name} needs an execution rule")
        if not self.symbol:
            object.__setattr__(self, "symbol", self.name)

    @property
    def is_leaf(self) -> bool:
        return self.category == "leaf"


def _root(children: Sequence[Node], tick: Tick) -> bool:
    return all(tick(child) for child in children)


def _selector(children: Sequence[Node], tick: Tick) -> bool:
    return any(tick(child) for child in children)


def _sequence(children: Sequence[Node], tick: Tick) -> bool:
    return all(tick(child) for child in children)


class NodeRegistry:
    """A mutable mapping from tag to :class:`NodeKind`."""

    def __init__(self, kinds: Sequence[NodeKind] = ()) -> None:
        self._kinds: dict[str, NodeKind] = {}
        for kind in kinds:
            self.register(kind)

    def register(self, kind: NodeKind, *, replace: bool = False) -> NodeKind:
        if kind.name in self._kinds and not replace:
            raise ConfigError(f"node kind {kind.name!r} is already registered")
        self._kinds[kind.name] = kind
        return kind

    def unregister(self, name: str) -> None:
        self._kinds.pop(name, None)

    def get(self, name: str) -> NodeKind | None:
        return self._kinds.get(name)

    def __getitem__(self, name: str) -> NodeKind:
        try:
            return self._kinds[name]
        except KeyError:
            raise ConfigError(
                f"unknown node kind {name!r}; registered: {', '.join(sorted(self._kinds))}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._kinds

    def __iter__(self) -> Iterator[NodeKind]:
        return iter(self._kinds.values())

    def names(self) -> list[str]:
        return sorted(self._kinds)

    def leaf_names(self) -> list[str]:
        return sorted(k.name for k in self._kinds.values() if k.is_leaf)

    def by_symbol(self, symbol: str) -> NodeKind | None:
        for kind in self._kinds.values():
            if kind.symbol == symbol:
                return kind
        return None

    def copy(self) -> NodeRegistry:
        return NodeRegistry(list(self._kinds.values()))


DEFAULT_KINDS = (
    NodeKind(
        "BehaviorTree",
        "composite",
        _root,
        min_children=1,
        max_children=1,
        description="the root; holds exactly one node",
    ),
    NodeKind(
        "Selector",
        "composite",
        _selector,
        min_children=1,
        description="ticks children in order until one succeeds (OR)",
        connector="or",
    ),
    NodeKind(
        "Sequence",
        "composite",
        _sequence,
        min_children=1,
        description="ticks children in order until one fails (AND)",
        connector="and",
    ),
    NodeKind("Condition", "leaf", description="checks the agent or its surroundings"),
    NodeKind("ActuatorAction", "leaf", description="acts on the world at once"),
    NodeKind("StateAction", "leaf", description="sets the agent's sticky motion mode"),
)

registry = NodeRegistry(DEFAULT_KINDS)
"""The process-wide registry that parsing, grammars and execution use by default."""


def register_composite(
    name: str,
    rule: CompositeRule,
    *,
    symbol: str = "",
    min_children: int = 1,
    max_children: int | None = None,
    description: str = "",
    connector: str = "",
    replace: bool = False,
) -> NodeKind:
    """Add a composite node kind (e.g. an Inverter or a Parallel) to the default registry."""
    kind = NodeKind(
        name,
        "composite",
        rule,
        symbol=symbol,
        min_children=min_children,
        max_children=max_children,
        description=description,
        connector=connector,
    )
    return registry.register(kind, replace=replace)


def register_leaf(
    name: str, *, symbol: str = "", description: str = "", replace: bool = False
) -> NodeKind:
    """Add a leaf node kind; primitives declared with ``Node Type: <name>`` fill it."""
    return registry.register(
        NodeKind(name, "leaf", symbol=symbol, description=description), replace=replace
    )
