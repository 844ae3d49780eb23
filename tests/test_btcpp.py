"""BehaviorTree.CPP v4 export and import (minions.core.btcpp)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lxml import etree

from minions.core import nodes
from minions.core.btcpp import BUILTINS, METADATA_KEY, from_btcpp, is_btcpp, to_btcpp
from minions.core.errors import ConfigError, TreeParseError
from minions.core.primitives import actuator_action, condition, state_action
from minions.core.tree import Node, ParseLimits, parse_xml


class Picker:
    """An agent of this test file only."""

    @condition
    def is_good_part_detected(self) -> bool:
        return True

    @actuator_action
    def pick_up_part(self) -> None:
        pass

    @state_action
    def state_seek_source_area(self) -> None:
        pass


PAPER = parse_xml(
    "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_seek_source_area</StateAction></Selector></BehaviorTree>"
)

PAPER_BTCPP = """\
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Fallback>
      <Sequence>
        <Condition ID="is_good_part_detected"/>
        <Action ID="pick_up_part"/>
      </Sequence>
      <Action ID="state_seek_source_area"/>
    </Fallback>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="pick_up_part">
      <MetadataFields>
        <Metadata minions_node_type="ActuatorAction"/>
      </MetadataFields>
    </Action>
    <Action ID="state_seek_source_area">
      <MetadataFields>
        <Metadata minions_node_type="StateAction"/>
      </MetadataFields>
    </Action>
    <Condition ID="is_good_part_detected">
      <MetadataFields>
        <Metadata minions_node_type="Condition"/>
      </MetadataFields>
    </Condition>
  </TreeNodesModel>
</root>
"""


def test_paper_tree_export() -> None:
    assert to_btcpp(PAPER) == PAPER_BTCPP


def test_paper_tree_round_trip() -> None:
    assert from_btcpp(PAPER_BTCPP) == PAPER
    assert from_btcpp(PAPER_BTCPP.encode()) == PAPER


def test_every_custom_node_is_in_the_model() -> None:
    """What Groot2 and BehaviorTree.CPP's schematron require: a model entry per custom node."""
    root = etree.fromstring(to_btcpp(PAPER).encode())
    declared = {e.get("ID") for e in root.find("TreeNodesModel")}  # type: ignore[union-attr]
    for elem in root.find("BehaviorTree").iter():  # type: ignore[union-attr]
        if elem.tag in ("Action", "Condition"):
            assert elem.get("ID") in declared
        elif elem.tag != "BehaviorTree":
            assert elem.tag in BUILTINS or elem.tag in declared


# -- round trip over random trees ----------------------------------------------------------------

NAMES = st.from_regex(r"[a-z][a-z0-9_]{0,12}", fullmatch=True)
LEAF_KINDS = ("Condition", "ActuatorAction", "StateAction")


def _leaf_for(kind: str) -> st.SearchStrategy[Node]:
    # one node type per primitive name, as in a valid tree: the kind is part of the name
    return NAMES.map(lambda name: Node.leaf(kind, f"{kind[0].lower()}_{name}"))


LEAVES = st.one_of(*(_leaf_for(kind) for kind in LEAF_KINDS))
TREES = st.recursive(
    LEAVES,
    lambda kids: st.builds(
        lambda kind, children: Node(kind, tuple(children)),
        st.sampled_from(["Selector", "Sequence"]),
        st.lists(kids, min_size=1, max_size=4),
    ),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None)
@given(TREES)
def test_round_trip_property(child: Node) -> None:
    tree = Node.composite("BehaviorTree", child)
    text = to_btcpp(tree)
    assert from_btcpp(text) == tree
    assert to_btcpp(from_btcpp(text)) == text
    assert is_btcpp(text)


@pytest.fixture
def user_kinds() -> Iterator[None]:
    nodes.register_composite(
        "Inverter", lambda children, tick: not tick(children[0]), max_children=1
    )
    nodes.register_composite("Gate", lambda children, tick: all(tick(c) for c in children))
    nodes.register_composite("Once", lambda children, tick: tick(children[0]), max_children=1)
    nodes.register_leaf("Wait")
    yield
    for name in ("Inverter", "Gate", "Once", "Wait"):
        nodes.registry.unregister(name)


@pytest.mark.usefixtures("user_kinds")
def test_user_kinds_round_trip() -> None:
    tree = Node.composite(
        "BehaviorTree",
        Node.composite(
            "Gate",
            Node.composite("Inverter", Node.leaf("Condition", "is_good_part_detected")),
            Node.composite("Once", Node.leaf("Wait", "wait_a_bit")),
            Node("StateAction", (), "state_seek_source_area", (("speed", "2"),)),
        ),
    )
    text = to_btcpp(tree)
    assert "<Inverter>" in text and "<Gate>" in text
    model = etree.fromstring(text.encode()).find("TreeNodesModel")
    assert model is not None
    entries = {(e.tag, e.get("ID")) for e in model}
    assert ("Control", "Gate") in entries
    assert ("Decorator", "Once") in entries
    assert not any(ident == "Inverter" for _, ident in entries)  # built into BT.CPP
    assert ("Action", "wait_a_bit") in entries
    port = model.find("Action[@ID='state_seek_source_area']/input_port")
    assert port is not None and port.get("name") == "speed"
    assert from_btcpp(text) == tree


def test_attributes_round_trip() -> None:
    tree = Node(
        "BehaviorTree",
        (Node("Selector", (Node.leaf("Condition", "c"),), None, (("name", 'odd "name" <&>'),)),),
        None,
        (("x", "1"),),
    )
    assert from_btcpp(to_btcpp(tree)) == tree


@pytest.mark.parametrize(
    ("tree", "match"),
    [
        (
            Node.composite("BehaviorTree", Node("Condition", (), "c", (("ID", "x"),))),
            "attribute 'ID' is BehaviorTree.CPP's own",
        ),
        (
            Node.composite("BehaviorTree", Node.composite("Action", Node.leaf("Condition", "c"))),
            "a node kind named 'Action' cannot be exported",
        ),
    ],
)
def test_export_errors(tree: Node, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        to_btcpp(tree)


def test_bare_subtree_is_wrapped() -> None:
    sub = Node.composite("Sequence", Node.leaf("ActuatorAction", "pick_up_part"))
    assert from_btcpp(to_btcpp(sub)) == Node.composite("BehaviorTree", sub)


def test_custom_tree_id() -> None:
    text = to_btcpp(PAPER, tree_id="Forage")
    assert 'main_tree_to_execute="Forage"' in text and '<BehaviorTree ID="Forage">' in text
    assert from_btcpp(text) == PAPER


# -- import of what Groot2 and BehaviorTree.CPP write ---------------------------------------------

GROOT = """<?xml version="1.0" encoding="UTF-8"?>
<!-- saved by Groot2 -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <ReactiveFallback>
      <SubTree ID="Pick"/>
      <state_seek_source_area/>
    </ReactiveFallback>
  </BehaviorTree>
  <BehaviorTree ID="Pick">
    <ReactiveSequence>
      <is_good_part_detected/>
      <pick_up_part/>
    </ReactiveSequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Condition ID="is_good_part_detected" editable="true"/>
    <Action ID="pick_up_part" editable="true"/>
    <Action ID="state_seek_source_area" editable="true"/>
  </TreeNodesModel>
</root>
"""


def test_groot_compact_notation_with_subtree_and_agent() -> None:
    assert from_btcpp(GROOT, primitives=Picker) == PAPER


def test_without_metadata_or_agent_actions_are_actuator_actions() -> None:
    tree = from_btcpp(GROOT)
    assert [leaf.kind for leaf in tree.leaves()] == [
        "Condition",
        "ActuatorAction",
        "ActuatorAction",
    ]


def test_version_3_without_model() -> None:
    text = (
        '<root main_tree_to_execute="T"><BehaviorTree ID="T"><Fallback>'
        '<Condition ID="is_good_part_detected"/><Action ID="state_seek_source_area"/>'
        "</Fallback></BehaviorTree></root>"
    )
    tree = from_btcpp(text, primitives=Picker)
    assert tree == Node.composite(
        "BehaviorTree",
        Node.composite(
            "Selector",
            Node.leaf("Condition", "is_good_part_detected"),
            Node.leaf("StateAction", "state_seek_source_area"),
        ),
    )


def test_single_tree_without_main_and_tree_id_choice() -> None:
    text = '<root><BehaviorTree ID="Only"><Action ID="a"/></BehaviorTree></root>'
    assert from_btcpp(text) == Node.composite("BehaviorTree", Node.leaf("ActuatorAction", "a"))
    two = (
        '<root><BehaviorTree ID="A"><Action ID="a"/></BehaviorTree>'
        '<BehaviorTree ID="B"><Condition ID="b"/></BehaviorTree></root>'
    )
    assert from_btcpp(two, tree_id="B").leaves()[0] == Node.leaf("Condition", "b")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "<BehaviorTree><Selector/></BehaviorTree>",
            r"root element is <root>, found <BehaviorTree>",
        ),
        ("<root/>", "needs a <BehaviorTree> under <root>"),
        ("", "empty document"),
        ("<root><BehaviorTree ID='A'>", "malformed XML"),
        (
            '<root main_tree_to_execute="X"><BehaviorTree ID="A"><Action ID="a"/></BehaviorTree>'
            "</root>",
            "no <BehaviorTree ID='X'>; the document has: A",
        ),
        (
            '<root><BehaviorTree ID="A"><Action ID="a"/></BehaviorTree><BehaviorTree ID="B">'
            '<Action ID="b"/></BehaviorTree></root>',
            r"has 2 trees \(A, B\) and no main_tree",
        ),
        ('<root><BehaviorTree ID="A"><Action/></BehaviorTree></root>', "<Action> needs an ID"),
        (
            '<root><BehaviorTree ID="A"><SubTree ID="Z"/></BehaviorTree></root>',
            "<SubTree ID='Z'> names no tree",
        ),
        (
            '<root main_tree_to_execute="A"><BehaviorTree ID="A"><SubTree ID="B"/></BehaviorTree>'
            '<BehaviorTree ID="B"><SubTree ID="A"/></BehaviorTree></root>',
            "SubTree 'A' includes itself: A -> B -> A",
        ),
        (
            '<root><BehaviorTree ID="A"><x:y xmlns:x="urn:x"/></BehaviorTree></root>',
            "namespaced tag",
        ),
    ],
)
def test_import_errors(text: str, match: str) -> None:
    with pytest.raises(TreeParseError, match=match):
        from_btcpp(text)


def test_import_error_has_line() -> None:
    with pytest.raises(TreeParseError, match=r"^line 3: <Condition> needs an ID"):
        from_btcpp('<root>\n<BehaviorTree ID="A">\n<Condition/>\n</BehaviorTree>\n</root>')


# -- hostile input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        '<?xml version="1.0"?>\n<!DOCTYPE root [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
        '<root><BehaviorTree ID="A"><Action ID="&x;"/></BehaviorTree></root>',
        '<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;">]>'
        '<root><BehaviorTree ID="A"><Action ID="&b;"/></BehaviorTree></root>',
    ],
    ids=["external-entity", "entity-bomb"],
)
def test_dtd_refused(text: str) -> None:
    with pytest.raises(TreeParseError, match="DTD or entity declarations are refused") as info:
        from_btcpp(text)
    assert "root:" not in str(info.value)


def test_deep_nesting_refused_fast() -> None:
    text = (
        '<root><BehaviorTree ID="A">'
        + "<Sequence>" * 20000
        + "</Sequence>" * 20000
        + "</BehaviorTree></root>"
    )
    start = time.perf_counter()
    with pytest.raises(TreeParseError):
        from_btcpp(text)
    assert time.perf_counter() - start < 1.0


def test_limits() -> None:
    text = to_btcpp(PAPER)
    with pytest.raises(TreeParseError, match="bytes; the limit is 100"):
        from_btcpp(text, limits=ParseLimits(max_bytes=100))
    with pytest.raises(TreeParseError, match="more than 3 nodes"):
        from_btcpp(text, limits=ParseLimits(max_nodes=3))
    with pytest.raises(TreeParseError, match="nesting deeper than 3 levels"):
        from_btcpp(text, limits=ParseLimits(max_depth=3))


def test_subtree_bomb_is_bounded() -> None:
    """Each tree calls the next one twice: inlining would double 40 times; the node limit stops
    it."""
    trees = [
        f'<BehaviorTree ID="T{i}"><Sequence><SubTree ID="T{i + 1}"/><SubTree ID="T{i + 1}"/>'
        "</Sequence></BehaviorTree>"
        for i in range(40)
    ]
    text = (
        '<root main_tree_to_execute="T0">'
        + "".join(trees)
        + '<BehaviorTree ID="T40"><Action ID="a"/></BehaviorTree></root>'
    )
    start = time.perf_counter()
    with pytest.raises(TreeParseError):
        from_btcpp(text)
    assert time.perf_counter() - start < 2.0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (PAPER_BTCPP, True),
        ('\ufeff<?xml version="1.0"?>\n<!-- c -->\n<root>', True),
        ("  <root/>", True),
        ("<BehaviorTree><Selector/></BehaviorTree>", False),
        ("<rootless/>", False),
        ("", False),
    ],
)
def test_is_btcpp(text: str, expected: bool) -> None:
    assert is_btcpp(text) is expected


def test_metadata_key_is_documented() -> None:
    assert f'<Metadata {METADATA_KEY}="StateAction"/>' in PAPER_BTCPP


def test_sampled_trees_of_the_default_grammar_round_trip() -> None:
    from minions.core.sampling import sample_trees

    for sample in sample_trees(500, seed=3, primitives=Picker):
        assert from_btcpp(to_btcpp(sample.tree)) == sample.tree
