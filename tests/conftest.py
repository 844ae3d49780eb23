"""Shared fixtures: an agent defined here only, and grammar acceptance checkers."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from minions.primitives import actuator_action, condition, state_action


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
