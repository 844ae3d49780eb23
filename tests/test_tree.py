from __future__ import annotations

import time

import pytest

from minions.core.errors import TreeParseError
from minions.core.tree import Node, ParseLimits, parse_file, parse_xml, to_xml

PAPER = """<BehaviorTree>
    <Selector>

        <Sequence>
            <Condition>is_good_part_detected</Condition>
            <ActuatorAction>pick_up_part</ActuatorAction>
        </Sequence>

        <StateAction>state_seek_source_area</StateAction>

    </Selector>
</BehaviorTree>"""


def test_parse_paper_example() -> None:
    tree = parse_xml(PAPER)
    assert tree.kind == "BehaviorTree"
    sel = tree.children[0]
    assert [c.kind for c in sel.children] == ["Sequence", "StateAction"]
    assert sel.children[0].children[0] == Node.leaf("Condition", "is_good_part_detected")
    assert sel.children[1].line == 9


def test_round_trip_pretty_and_compact() -> None:
    tree = parse_xml(PAPER)
    for pretty in (True, False):
        text = to_xml(tree, pretty=pretty)
        assert parse_xml(text) == tree
    assert to_xml(tree, pretty=False).startswith("<BehaviorTree><Selector><Sequence><Condition>")
    assert to_xml(tree).splitlines()[2] == "        <Sequence>"


def test_equality_ignores_line_and_hashes() -> None:
    a = parse_xml(PAPER)
    b = parse_xml(to_xml(a, pretty=False))
    assert a == b and hash(a) == hash(b)
    assert a != a.children[0]


def test_paths_index_repeated_siblings() -> None:
    tree = parse_xml(
        "<BehaviorTree><Selector><Sequence><Condition>a</Condition></Sequence>"
        "<Sequence><Condition>b</Condition></Sequence></Selector></BehaviorTree>"
    )
    paths = [p for p, _ in tree.walk_paths()]
    assert "/BehaviorTree/Selector/Sequence[2]/Condition" in paths
    assert "/BehaviorTree/Selector" in paths


def test_text_is_escaped() -> None:
    tree = Node.composite("BehaviorTree", Node.leaf("Condition", "a<b&c"))
    assert parse_xml(to_xml(tree)) == tree
    assert "a&lt;b&amp;c" in to_xml(tree)


def test_attributes_and_stray_text_are_kept_for_the_validator() -> None:
    tree = parse_xml('<BehaviorTree x="1">hello<Selector/></BehaviorTree>')
    assert tree.attrs == (("x", "1"),)
    assert tree.text == "hello"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty document"),
        ("   \n ", "empty document"),
        ("<BehaviorTree>", "malformed XML"),
        ("<BehaviorTree></Selector>", "malformed XML"),
        ("not xml at all", "malformed XML"),
        ("<a:BehaviorTree xmlns:a='urn:x'/>", "namespaced"),
    ],
)
def test_malformed(text: str, match: str) -> None:
    with pytest.raises(TreeParseError, match=match):
        parse_xml(text)


def test_error_has_line() -> None:
    with pytest.raises(TreeParseError) as info:
        parse_xml("<BehaviorTree>\n<Selector>\n</BehaviorTree>")
    assert info.value.line == 3


SECRET = "TOP-SECRET-CONTENT-42"


@pytest.fixture
def secret_file(tmp_path):  # type: ignore[no-untyped-def]
    path = tmp_path / "secret.txt"
    path.write_text(SECRET)
    return path


def test_external_entity_is_refused_without_leaking(secret_file) -> None:  # type: ignore[no-untyped-def]
    xxe = (
        f'<?xml version="1.0"?><!DOCTYPE t [<!ENTITY x SYSTEM "file://{secret_file}">]>'
        "<BehaviorTree><Condition>&x;</Condition></BehaviorTree>"
    )
    with pytest.raises(TreeParseError, match="DTD") as info:
        parse_xml(xxe)
    assert SECRET not in str(info.value)


def test_billion_laughs_is_refused_fast() -> None:
    lol = "".join(f'<!ENTITY l{i} "' + f"&l{i - 1};" * 10 + '">' for i in range(1, 10))
    bomb = f'<!DOCTYPE t [<!ENTITY l0 "lol">{lol}]><BehaviorTree>&l9;</BehaviorTree>'
    start = time.perf_counter()
    with pytest.raises(TreeParseError):
        parse_xml(bomb)
    assert time.perf_counter() - start < 1.0


def test_deep_nesting_is_refused_fast() -> None:
    deep = "<Selector>" * 20_000 + "</Selector>" * 20_000
    start = time.perf_counter()
    with pytest.raises(TreeParseError):
        parse_xml(deep)
    assert time.perf_counter() - start < 2.0


def test_depth_limit_is_configurable() -> None:
    text = "<BehaviorTree>" + "<Selector>" * 10 + "</Selector>" * 10 + "</BehaviorTree>"
    with pytest.raises(TreeParseError, match="deeper than 5"):
        parse_xml(text, limits=ParseLimits(max_depth=5))
    assert parse_xml(text).depth == 11


def test_node_count_limit() -> None:
    text = "<BehaviorTree>" + "<Condition>a</Condition>" * 50 + "</BehaviorTree>"
    with pytest.raises(TreeParseError, match="more than 20 nodes"):
        parse_xml(text, limits=ParseLimits(max_nodes=20))


def test_huge_file_is_refused_fast(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "huge.xml"
    path.write_bytes(b"<BehaviorTree>" + b"<Condition>a</Condition>" * 200_000 + b"</BehaviorTree>")
    start = time.perf_counter()
    with pytest.raises(TreeParseError, match="limit"):
        parse_file(str(path))
    assert time.perf_counter() - start < 1.0


def test_limits_must_be_positive() -> None:
    with pytest.raises(ValueError):
        ParseLimits(max_depth=0)
