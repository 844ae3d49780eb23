from __future__ import annotations

import pytest

from minions.core import nodes
from minions.core.errors import ExecutionError
from minions.core.execute import TreeRunner, tick
from minions.core.grammar import Grammar
from minions.core.tree import parse_xml
from minions.core.validate import validate
from tests.conftest import Rover

TREE = (
    "<BehaviorTree><Selector>"
    "<Sequence><Condition>sees_rock</Condition><ActuatorAction>drill</ActuatorAction></Sequence>"
    "<Sequence><Condition>battery_low</Condition><StateAction>go_dock</StateAction></Sequence>"
    "<StateAction>wander</StateAction>"
    "</Selector></BehaviorTree>"
)


@pytest.mark.parametrize(
    ("flags", "log", "result"),
    [
        ({}, ["sees_rock", "battery_low", "wander"], True),
        ({"sees_rock": True}, ["sees_rock", "drill"], True),
        ({"battery_low": True}, ["sees_rock", "battery_low", "go_dock"], True),
    ],
)
def test_selector_and_sequence_short_circuit(
    flags: dict[str, bool], log: list[str], result: bool
) -> None:
    agent = Rover()
    agent.flags = flags
    assert tick(parse_xml(TREE), agent) is result
    assert agent.log == log


def test_sequence_fails_when_a_condition_fails() -> None:
    agent = Rover()
    tree = parse_xml(
        "<BehaviorTree><Sequence><Condition>sees_rock</Condition>"
        "<ActuatorAction>drill</ActuatorAction></Sequence></BehaviorTree>"
    )
    assert TreeRunner(tree, agent).tick() is False
    assert agent.log == ["sees_rock"]


@pytest.mark.parametrize(
    ("leaf", "match"),
    [
        ("<Condition>helper</Condition>", "no primitive 'helper'"),
        ("<Condition>__init__</Condition>", "no primitive '__init__'"),
        ("<Condition>_cond</Condition>", "no primitive '_cond'"),
        ("<Condition>drill</Condition>", "drill is an ActuatorAction, not a Condition"),
        ("<Teleport>x</Teleport>", "unknown node kind 'Teleport'"),
    ],
)
def test_dispatch_only_through_declared_primitives(leaf: str, match: str) -> None:
    tree = parse_xml(f"<BehaviorTree><Sequence>{leaf}</Sequence></BehaviorTree>")
    with pytest.raises(ExecutionError, match=match):
        TreeRunner(tree, Rover())


def test_user_registered_inverter_runs_and_validates() -> None:
    nodes.register_composite(
        "Inverter", lambda children, tick: not tick(children[0]), max_children=1, connector="not"
    )
    try:
        grammar = Grammar.from_dict(
            {
                "B": [["b", ["I"]]],
                "I": [["inv", ["p"]]],
                "b": ["BehaviorTree", ["children_nodes"]],
                "inv": ["Inverter", ["children_nodes"]],
                "p": ["Condition"],
            }
        )
        tree = parse_xml(
            "<BehaviorTree><Inverter><Condition>sees_rock</Condition></Inverter></BehaviorTree>"
        )
        assert validate(tree, grammar=grammar, primitives=Rover).valid
        agent = Rover()
        assert tick(tree, agent) is True
        agent.flags["sees_rock"] = True
        assert tick(tree, agent) is False
    finally:
        nodes.registry.unregister("Inverter")
