"""An agent and a grammar defined only here: everything adapts with no library change."""

from __future__ import annotations

from collections.abc import Callable

from minions.core.compile import compile_grammar
from minions.core.describe import describe
from minions.core.execute import TreeRunner
from minions.core.grammar import Grammar
from minions.core.primitives import actuator_action, condition, primitives_of, state_action
from minions.core.sampling import Sampler
from minions.core.tree import to_xml
from minions.core.validate import Validator


class Drone:
    """A delivery drone: nothing in the library knows it."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    @condition(technical="a parcel is waiting", spoonfed="If a parcel is waiting")
    def parcel_waiting(self) -> bool:
        self.calls.append("parcel_waiting")
        return True

    @condition(technical="the wind is strong")
    def windy(self) -> bool:
        self.calls.append("windy")
        return False

    @actuator_action(technical="grab the parcel", spoonfed="grab the parcel with the claw")
    def grab(self) -> bool:
        self.calls.append("grab")
        return True

    @state_action(technical="fly home", spoonfed="fly back to the hangar")
    def fly_home(self) -> None:
        self.calls.append("fly_home")

    @state_action(technical="hover")
    def hover(self) -> None:
        self.calls.append("hover")


GRAMMAR = {
    "ROOT": [["bt", ["CHOICE"]]],
    "CHOICE": [["fallback", ["STEPn", "s"]]],
    "STEPn": [["STEP", "STEPn"], ["STEP"]],
    "STEP": [["seq", ["c", "ACT"]]],
    "ACT": [["a"], ["s"]],
    "bt": ["BehaviorTree", ["children_nodes"]],
    "fallback": ["Selector", ["children_nodes"]],
    "seq": ["Sequence", ["children_nodes"]],
    "c": ["Condition"],
    "a": ["ActuatorAction"],
    "s": ["StateAction"],
}


def test_drone_end_to_end(
    gbnf_accepts: Callable[[str, str], bool], lark_accepts: Callable[[str, str], bool]
) -> None:
    grammar = Grammar.from_dict(GRAMMAR, name="drone")
    prims = primitives_of(Drone)
    assert prims.names() == ["parcel_waiting", "windy", "grab", "fly_home", "hover"]
    gbnf = compile_grammar(grammar, Drone, format="gbnf").text
    lark = compile_grammar(grammar, Drone, format="lark").text
    for name in prims.names():
        assert f'"{name}"' in gbnf and f'"{name}"' in lark
    validator = Validator(grammar, Drone)
    for sample in Sampler(grammar, primitives=Drone).sample_many(200, seed=1):
        tree = sample.tree
        assert tree.children[0].kind == "Selector"
        assert tree.children[0].children[-1].kind == "StateAction"
        assert validator.validate(tree).valid
        text = to_xml(tree, pretty=False)
        assert gbnf_accepts(gbnf, text) and lark_accepts(lark, text)
        for style in ("technical", "spoonfed"):
            prompt = describe(tree, Drone, style)
            leaves = {leaf.text for leaf in tree.leaves()}
            assert prompt.startswith("Your task is")
            assert ("parcel" in prompt) == ("parcel_waiting" in leaves or "grab" in leaves)
        drone = Drone()
        assert TreeRunner(tree, drone).tick() is True
        assert drone.calls[0] == tree.leaves()[0].text


def test_drone_tree_the_paper_grammar_rejects() -> None:
    # a Selector whose last child is a StateAction is fine for both; a bare Sequence root is
    # legal in the paper's grammar but not in the drone's
    text = (
        "<BehaviorTree><Sequence><Condition>windy</Condition>"
        "<StateAction>hover</StateAction></Sequence></BehaviorTree>"
    )
    assert Validator(None, Drone).validate(text).valid
    report = Validator(Grammar.from_dict(GRAMMAR), Drone).validate(text)
    assert report.codes() == ["unexpected-node", "missing-node"] or report.codes() == [
        "missing-node",
        "unexpected-node",
    ]
