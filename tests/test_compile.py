from __future__ import annotations

import re
from collections.abc import Callable

import pytest

import grammars
from minions.core.compile import compile_grammar
from minions.core.errors import GrammarError
from minions.core.grammar import Grammar, default_grammar
from minions.core.primitives import actuator_action, condition
from tests.conftest import Rover

Accepts = Callable[[str, str], bool]
GOOD = (
    "<BehaviorTree><Sequence><Condition>sees_rock</Condition>"
    "<ActuatorAction>drill</ActuatorAction></Sequence></BehaviorTree>"
)


def test_output_is_deterministic() -> None:
    for fmt in ("gbnf", "lark"):
        texts = {compile_grammar(default_grammar(), Rover, format=fmt).text for _ in range(3)}
        assert len(texts) == 1


def test_gbnf_rule_names_and_quoted_tags() -> None:
    text = compile_grammar(default_grammar(), Rover, format="gbnf").text
    rules = [
        line.split(" ::= ")[0] for line in text.splitlines() if line and not line.startswith("#")
    ]
    assert rules[0] == "root"
    assert all(re.fullmatch(r"[a-zA-Z][a-zA-Z0-9-]*", name) for name in rules)
    assert len(rules) == len(set(rules))
    assert '"<Sequence>"' in text and '"</BehaviorTree>"' in text
    assert re.search(r"^ws ::= \[ \\t\\r\\n\]\{1,\d+\}$", text, re.M)


def test_only_the_agents_primitives_are_leaf_texts(
    gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    gbnf = compile_grammar(None, Rover, format="gbnf").text
    lark = compile_grammar(None, Rover, format="lark").text
    assert gbnf_accepts(gbnf, GOOD) and lark_accepts(lark, GOOD)
    for bad in ("sees_gold", "helper", "drill", "sees_roc", "sees_rockx", " sees_rock"):
        text = GOOD.replace(">sees_rock<", f">{bad}<")
        assert not gbnf_accepts(gbnf, text), bad
        assert not lark_accepts(lark, text), bad


def test_leaf_kinds_the_agent_lacks_drop_alternatives(gbnf_accepts: Accepts) -> None:
    class NoStates:
        @condition
        def ready(self) -> bool:
            return True

        @actuator_action
        def go(self) -> bool:
            return True

    gbnf = compile_grammar(None, NoStates, format="gbnf").text
    assert "StateAction" not in gbnf
    ok = (
        "<BehaviorTree><Sequence><Condition>ready</Condition><ActuatorAction>go"
        "</ActuatorAction></Sequence></BehaviorTree>"
    )
    assert gbnf_accepts(gbnf, ok)


def test_agent_without_any_usable_leaf_is_an_error() -> None:
    class OnlyConditions:
        @condition
        def ready(self) -> bool:
            return True

    with pytest.raises(GrammarError, match="no tree of this grammar can be written"):
        compile_grammar(None, OnlyConditions)


def test_unknown_format_and_missing_primitives() -> None:
    with pytest.raises(GrammarError, match="unknown grammar format 'ebnf'"):
        compile_grammar(None, Rover, format="ebnf")  # type: ignore[arg-type]
    with pytest.raises(GrammarError, match="needs the agent's primitives"):
        compile_grammar(None, None)


def test_whitespace_is_bounded(gbnf_accepts: Accepts, lark_accepts: Accepts) -> None:
    compiled = compile_grammar(None, Rover, format="gbnf")
    lark = compile_grammar(None, Rover, format="lark").text
    fine = GOOD.replace("<Sequence>", "<Sequence>\n" + " " * (compiled.max_whitespace - 1))
    endless = GOOD.replace("<Sequence>", "<Sequence>" + " " * (compiled.max_whitespace + 1))
    assert gbnf_accepts(compiled.text, fine) and lark_accepts(lark, fine)
    assert not gbnf_accepts(compiled.text, endless) and not lark_accepts(lark, endless)


def test_custom_grammar_with_symbol_names_that_need_escaping(
    gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    grammar = Grammar.from_dict(
        {
            "Root_1": [["b", ["SEQ_x"]]],
            "SEQ_x": [["seq", ["P_n", "aa"]]],
            "P_n": [["p", "P_n"], []],
            "b": ["BehaviorTree", ["children_nodes"]],
            "seq": ["Sequence", ["children_nodes"]],
            "p": ["Condition"],
            "aa": ["ActuatorAction"],
        },
        name="custom",
    )
    gbnf = compile_grammar(grammar, Rover, format="gbnf").text
    lark = compile_grammar(grammar, Rover, format="lark").text
    assert gbnf_accepts(gbnf, GOOD) and lark_accepts(lark, GOOD)
    no_cond = GOOD.replace("<Condition>sees_rock</Condition>", "")
    assert gbnf_accepts(gbnf, no_cond) and lark_accepts(lark, no_cond)


@pytest.mark.parametrize("fmt", ["gbnf", "lark"])
def test_checked_in_grammars_match_the_compiler(fmt: str) -> None:
    from sim.envs.foraging.robot import RobotAgent

    shipped = grammars.path(f"default.{fmt}").read_text(encoding="utf-8")
    assert shipped == compile_grammar(default_grammar(), RobotAgent, format=fmt).text, (
        f"grammars/default.{fmt} is stale: run `minions grammar compile --format {fmt} "
        f"-o grammars/default.{fmt}`"
    )
