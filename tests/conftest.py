"""Shared fixtures: agents and a recursive grammar defined here only; grammar acceptors."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import pytest

from minions.core import nodes
from minions.core.grammar import Grammar
from minions.core.primitives import actuator_action, condition, state_action
from minions.core.tree import Node


class Rover:
    """A test agent with its own primitives (not the library's robot)."""

    def __init__(self) -> None:
        self.log: list[str] = []
        self.flags: dict[str, bool] = {}

    def _cond(self, name: str) -> bool:
        self.log.append(name)
        return self.flags.get(name, False)

    @condition(technical="a rock is in view", spoonfed="If you can see a rock")
    def sees_rock(self) -> bool:
        return self._cond("sees_rock")

    @condition
    def battery_low(self) -> bool:
        """Battery below 20 percent."""
        return self._cond("battery_low")

    def at_dock(self) -> bool:
        """
        Node Type: Condition
        Description: True when the rover is on its charging dock.
        """
        return self._cond("at_dock")

    @actuator_action(technical="drill the rock", spoonfed="drill into the rock")
    def drill(self) -> bool:
        self.log.append("drill")
        return True

    def helper(self) -> None:
        """Not a primitive: no Node Type line."""

    @state_action(technical="drive to the dock")
    def go_dock(self) -> None:
        self.log.append("go_dock")

    @state_action
    def wander(self) -> None:
        self.log.append("wander")


@pytest.fixture
def rover() -> type[Rover]:
    return Rover


def _llguidance_accepts() -> Callable[[str, str], bool]:
    import llguidance as llg

    tok = llg.LLTokenizer("byte")
    cache: dict[str, object] = {}

    def accepts(lark: str, text: str) -> bool:
        grammar = cache.get(lark)
        if grammar is None:
            grammar = cache[lark] = llg.grammar_from("lark", lark)
        matcher = llg.LLMatcher(tok, grammar, log_level=0)  # type: ignore[arg-type]
        return bool(
            matcher.consume_tokens(tok.tokenize_bytes(text.encode())) and matcher.is_accepting()
        )

    return accepts


def _xgrammar_accepts() -> Callable[[str, str], bool]:
    import xgrammar
    from xgrammar.testing import _is_grammar_accept_string

    cache: dict[str, object] = {}

    def accepts(gbnf: str, text: str) -> bool:
        grammar = cache.get(gbnf)
        if grammar is None:
            grammar = cache[gbnf] = xgrammar.Grammar.from_ebnf(gbnf)
        return bool(_is_grammar_accept_string(grammar, text))

    return accepts


@pytest.fixture(scope="session")
def lark_accepts() -> Callable[[str, str], bool]:
    """``accepts(lark_text, string)`` by llguidance, byte by byte."""
    return _llguidance_accepts()


@pytest.fixture(scope="session")
def gbnf_accepts() -> Callable[[str, str], bool]:
    """``accepts(gbnf_text, string)`` by xgrammar's GBNF engine."""
    return _xgrammar_accepts()


class Scout:
    """A second test agent with no StateAction at all (a leaf kind the grammars use)."""

    @condition(technical="an obstacle is ahead")
    def obstacle_ahead(self) -> bool:
        return False

    @condition(technical="the target is in view")
    def target_seen(self) -> bool:
        return True

    @actuator_action(technical="turn left")
    def turn_left(self) -> bool:
        return True

    @actuator_action(technical="take a photo")
    def photograph(self) -> bool:
        return True


def _invert(children: Sequence[Node], tick: Callable[[Node], bool]) -> bool:
    return not tick(children[0])


RECURSIVE_RULES = {
    "B": [["b", ["NODE"]]],
    "NODE": [["sel", ["NODEn"]], ["seq", ["NODEn"]], ["inv", ["NODE"]], ["LEAF"]],
    "NODEn": [["NODE", "NODEn"], ["NODE"]],
    "LEAF": [["p"], ["aa"], ["sa"]],
    "b": ["BehaviorTree", ["children_nodes"]],
    "sel": ["Selector", ["children_nodes"]],
    "seq": ["Sequence", ["children_nodes"]],
    "inv": ["Inverter", ["children_nodes"]],
    "p": ["Condition"],
    "aa": ["ActuatorAction"],
    "sa": ["StateAction"],
}
"""A recursive grammar: any node nests in a Selector, a Sequence or an Inverter, to any depth."""


def recursive_grammar() -> Grammar:
    """:data:`RECURSIVE_RULES` over a private registry with an ``Inverter`` (one child)."""
    registry = nodes.registry.copy()
    registry.register(
        nodes.NodeKind("Inverter", "composite", _invert, min_children=1, max_children=1)
    )
    return Grammar.from_dict(RECURSIVE_RULES, name="recursive", registry=registry)
