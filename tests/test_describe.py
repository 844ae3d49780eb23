"""Trees to the paper's technical and spoon-fed prompts (minions.core.describe)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from minions.core import nodes
from minions.core.describe import STYLES, describe, describe_all, leaf_phrase
from minions.core.errors import ConfigError
from minions.core.primitives import (
    actuator_action,
    condition,
    primitives_of,
    state_action,
)
from minions.core.tree import Node, parse_xml


class Forager:
    """An agent of this test file only: phrasings from decorators and from docstrings."""

    @condition(technical="a good part is detected", spoonfed="you detect a good part")
    def is_good_part_detected(self) -> bool:
        return True

    @condition(technical="you are in the base", spoonfed="you are inside the base area")
    def is_in_base(self) -> bool:
        return True

    @condition(technical="you hold a part", spoonfed="If you are holding a part")
    def is_holding(self) -> bool:
        return False

    @actuator_action(technical="pick it up", spoonfed="pick it up")
    def pick_up_part(self) -> None:
        pass

    @actuator_action(technical="drop it", spoonfed="drop the part")
    def drop_part(self) -> None:
        pass

    @state_action(technical="seek the source", spoonfed="head towards the source area")
    def state_seek_source(self) -> None:
        pass

    @state_action(technical="seek the base", spoonfed="head to the base area")
    def state_seek_base(self) -> None:
        pass

    def state_random_walk(self) -> None:
        """
        Node Type: StateAction
        Description: Walks at random.
        Technical: walk at random.
        """

    def is_night(self) -> bool:
        """
        Node Type: Condition
        Description: Checks whether it is night.
        """
        return False


PRIMS = primitives_of(Forager)


def C(name: str) -> Node:
    return Node.leaf("Condition", name)


def AA(name: str) -> Node:
    return Node.leaf("ActuatorAction", name)


def SA(name: str) -> Node:
    return Node.leaf("StateAction", name)


def SEL(*children: Node) -> Node:
    return Node.composite("Selector", *children)


def SEQ(*children: Node) -> Node:
    return Node.composite("Sequence", *children)


def BT(child: Node) -> Node:
    return Node.composite("BehaviorTree", child)


PAPER = BT(SEL(SEQ(C("is_good_part_detected"), AA("pick_up_part")), SA("state_seek_source")))

CASES = [
    pytest.param(
        PAPER,
        "Your task is to pick it up if a good part is detected; otherwise seek the source.",
        "Your task is as follows. If you detect a good part, pick it up. "
        "Otherwise, head towards the source area.",
        id="paper-example",
    ),
    pytest.param(
        BT(SA("state_seek_source")),
        "Your task is to seek the source.",
        "Your task is to head towards the source area.",
        id="single-action",
    ),
    pytest.param(
        BT(SEL(SA("state_seek_source"))),
        "Your task is to seek the source.",
        "Your task is to head towards the source area.",
        id="one-child-selector",
    ),
    pytest.param(
        BT(SEQ(AA("pick_up_part"))),
        "Your task is to pick it up.",
        "Your task is to pick it up.",
        id="one-child-sequence",
    ),
    pytest.param(
        BT(SEQ(AA("pick_up_part"), SA("state_seek_base"))),
        "Your task is to pick it up and then seek the base.",
        "Your task is to pick it up, then head to the base area.",
        id="sequence-zero-conditions",
    ),
    pytest.param(
        BT(SEQ(SA("state_seek_base"), C("is_in_base"), AA("drop_part"))),
        "Your task is to seek the base, then drop it if you are in the base.",
        "Your task is to head to the base area. Then, if you are inside the base area, "
        "drop the part.",
        id="action-then-guarded-action",
    ),
    pytest.param(
        BT(SEQ(C("is_holding"), C("is_in_base"), AA("drop_part"), SA("state_seek_source"))),
        "Your task is to drop it and then seek the source if you hold a part and you are in "
        "the base.",
        "Your task is as follows. If you are holding a part and you are inside the base area, "
        "drop the part, then head towards the source area.",
        id="two-conditions-two-actions",
    ),
    pytest.param(
        BT(SEQ(C("is_holding"))),
        "Your task is to check that you hold a part.",
        "Your task is to check that you are holding a part.",
        id="condition-only",
    ),
    pytest.param(
        BT(
            SEL(
                SEL(
                    SEQ(C("is_good_part_detected"), AA("pick_up_part")),
                    SEQ(C("is_in_base"), AA("drop_part")),
                ),
                SA("state_random_walk"),
            )
        ),
        "Your task is to pick it up if a good part is detected; otherwise drop it if you are in "
        "the base; otherwise walk at random.",
        "Your task is as follows. If you detect a good part, pick it up. Otherwise, if you are "
        "inside the base area, drop the part. Otherwise, walk at random.",
        id="nested-selector-keeps-last-child",
    ),
    pytest.param(
        BT(
            SEL(
                SEQ(
                    C("is_holding"),
                    SEL(SEQ(C("is_in_base"), AA("drop_part")), SA("state_seek_base")),
                ),
                SA("state_seek_source"),
            )
        ),
        "Your task is as follows: if you hold a part, either drop it if you are in the base or "
        "seek the base; otherwise seek the source.",
        "Your task is as follows. If you are holding a part, either if you are inside the base "
        "area, drop the part, or head to the base area. Otherwise, head towards the source area.",
        id="selector-inside-sequence",
    ),
    pytest.param(
        BT(SEQ(SEL(C("is_in_base"), C("is_holding")), AA("drop_part"))),
        "Your task is to drop it if you are in the base or you hold a part.",
        "Your task is as follows. If you are inside the base area or you are holding a part, "
        "drop the part.",
        id="condition-selector-as-guard",
    ),
    pytest.param(
        BT(SEQ(C("is_night"), AA("mystery_move"))),
        "Your task is to mystery move if night.",
        "Your task is as follows. If night, mystery move.",
        id="fallback-to-names",
    ),
]


@pytest.mark.parametrize(("tree", "technical", "spoonfed"), CASES)
def test_describe_table(tree: Node, technical: str, spoonfed: str) -> None:
    assert describe(tree, PRIMS, "technical") == technical
    assert describe(tree, PRIMS, "spoonfed") == spoonfed


@pytest.mark.parametrize(("tree", "technical", "spoonfed"), CASES)
def test_no_empty_sentences(tree: Node, technical: str, spoonfed: str) -> None:
    for text in (technical, spoonfed):
        assert ". ." not in text and ".." not in text and not text.startswith(".")
        assert " ," not in text and "  " not in text
        assert text.endswith(".")


def test_nested_selectors_mention_every_leaf() -> None:
    """The reference dropped the last child of nested selectors: every leaf must be named."""
    leaves = ["state_seek_source", "state_seek_base", "pick_up_part", "drop_part"]
    tree = BT(SEL(SEL(SEL(SA(leaves[0]), SA(leaves[1])), AA(leaves[2])), AA(leaves[3])))
    for style in STYLES:
        text = describe(tree, None, style)
        for leaf in tree.leaves():
            assert leaf.text is not None
            assert leaf_phrase(leaf.text, None, style, leaf.kind) in text, (style, leaf)
    assert describe(tree, PRIMS, "technical") == (
        "Your task is to seek the source; otherwise seek the base; otherwise pick it up; "
        "otherwise drop it."
    )


def _deep(depth: int) -> Node:
    node: Node = AA("pick_up_part")
    for level in range(depth):
        pair = (C("is_holding"), node) if level % 2 else (node, SA("state_seek_base"))
        node = SEQ(*pair) if level % 2 else SEL(*pair)
    return BT(node)


@pytest.mark.parametrize("depth", [1, 5, 20, 60])
def test_deep_nesting(depth: int) -> None:
    for style in STYLES:
        text = describe(_deep(depth), PRIMS, style)
        assert text.startswith("Your task is")
        assert "pick it up" in text


def test_paper_xml_and_agent_class() -> None:
    xml = (
        "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
        "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
        "<StateAction>state_seek_source</StateAction></Selector></BehaviorTree>"
    )
    assert describe(parse_xml(xml), Forager) == describe(PAPER, PRIMS)
    assert describe(parse_xml(xml), Forager()) == describe(PAPER, PRIMS)


def test_describe_all() -> None:
    out = describe_all(PAPER, PRIMS)
    assert list(out) == list(STYLES)
    assert out["spoonfed"] == describe(PAPER, PRIMS, "spoonfed")


def test_deterministic() -> None:
    assert {describe(_deep(9), PRIMS, "spoonfed") for _ in range(5)} == {
        describe(_deep(9), PRIMS, "spoonfed")
    }


def test_unknown_style() -> None:
    with pytest.raises(ConfigError, match=r"unknown prompt style 'layman'.*technical, spoonfed"):
        describe(PAPER, PRIMS, "layman")


@pytest.mark.parametrize(
    ("name", "style", "kind", "expected"),
    [
        ("state_random_walk", "technical", "StateAction", "walk at random"),
        ("state_random_walk", "spoonfed", "StateAction", "walk at random"),  # falls back
        ("is_night", "technical", "Condition", "night"),  # no phrasing: the name
        ("pick_up_part", "spoonfed", "ActuatorAction", "pick it up"),
        ("not_a_primitive", "technical", "ActuatorAction", "not a primitive"),
        ("is_", "technical", "Condition", "is"),
        ("is_holding", "spoonfed", "Condition", "you are holding a part"),  # "If" dropped
        ("is_holding", "spoonfed", "", "you are holding a part"),  # kind from the primitive
    ],
)
def test_leaf_phrase(name: str, style: str, kind: str, expected: str) -> None:
    assert leaf_phrase(name, PRIMS, style, kind) == expected


@pytest.fixture
def user_kinds() -> Iterator[None]:
    added = ["Inverter", "Parallel", "Repeat", "Wait"]
    nodes.register_composite(
        "Inverter", lambda children, tick: not tick(children[0]), max_children=1, connector="not"
    )
    nodes.register_composite(
        "Parallel", lambda children, tick: all([tick(c) for c in children]), connector="and"
    )
    nodes.register_composite("Repeat", lambda children, tick: tick(children[0]))
    nodes.register_leaf("Wait")
    yield
    for name in added:
        nodes.registry.unregister(name)


@pytest.mark.usefixtures("user_kinds")
@pytest.mark.parametrize(
    ("tree", "technical"),
    [
        (
            BT(SEQ(Node.composite("Inverter", C("is_holding")), AA("pick_up_part"))),
            "Your task is to pick it up if not you hold a part.",
        ),
        (
            BT(SEL(Node.composite("Inverter", AA("pick_up_part")), SA("state_seek_base"))),
            "Your task is to not pick it up; otherwise seek the base.",
        ),
        (
            BT(Node.composite("Parallel", AA("pick_up_part"), SA("state_seek_base"))),
            "Your task is to pick it up and then seek the base.",
        ),
        (
            BT(Node.composite("Repeat", AA("pick_up_part"), AA("drop_part"))),
            "Your task is to apply Repeat to (pick it up; drop it).",
        ),
        (
            BT(SEQ(C("is_in_base"), Node.leaf("Wait", "wait_a_bit"))),
            "Your task is to wait a bit if you are in the base.",
        ),
        (
            BT(Node.composite("Unregistered", AA("pick_up_part"))),
            "Your task is to apply Unregistered to (pick it up).",
        ),
    ],
)
def test_user_registered_kinds(tree: Node, technical: str) -> None:
    assert describe(tree, PRIMS, "technical") == technical
    assert describe(tree, PRIMS, "spoonfed").endswith(".")


@pytest.mark.parametrize(
    "tree",
    [
        Node("BehaviorTree"),
        BT(SEQ()),
        BT(SEL()),
        BT(Node("Condition")),
        Node.composite("BehaviorTree", SA("state_seek_base"), AA("pick_up_part")),
        SEL(AA("pick_up_part"), SA("state_seek_base")),  # no root
    ],
    ids=["empty-root", "empty-seq", "empty-sel", "empty-leaf", "two-root-children", "no-root"],
)
def test_shapes_the_grammar_forbids_do_not_crash(tree: Node) -> None:
    for style in STYLES:
        text = describe(tree, PRIMS, style)
        assert text.startswith("Your task is") and text.endswith(".")
        assert "  " not in text


def test_every_sampled_tree_of_the_default_grammar() -> None:
    """Every shape the paper's grammar derives: each leaf is phrased, no sentence is empty."""
    from minions.core.sampling import sample_trees

    for sample in sample_trees(1000, seed=7, primitives=Forager):
        for style in STYLES:
            text = describe(sample.tree, PRIMS, style)
            assert text.startswith("Your task is") and text.endswith(".")
            assert ". ." not in text and ".." not in text and "  " not in text
            for leaf in sample.tree.leaves():
                assert leaf.text is not None
                assert leaf_phrase(leaf.text, PRIMS, style, leaf.kind) in text, (style, leaf)
