"""Pictures of trees (minions.core.render): ASCII, Graphviz DOT, Mermaid, rich."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from minions.core.errors import ConfigError
from minions.core.render import FORMATS, label, render, to_ascii, to_dot, to_mermaid, to_rich
from minions.core.tree import Node, parse_xml

PAPER = parse_xml(
    "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_seek_source_area</StateAction></Selector></BehaviorTree>"
)

ASCII = """\
BehaviorTree
└── Selector
    ├── Sequence
    │   ├── Condition: is_good_part_detected
    │   └── ActuatorAction: pick_up_part
    └── StateAction: state_seek_source_area"""

PLAIN = """\
BehaviorTree
`-- Selector
    |-- Sequence
    |   |-- Condition: is_good_part_detected
    |   `-- ActuatorAction: pick_up_part
    `-- StateAction: state_seek_source_area"""

DOT = """\
digraph "BehaviorTree" {
  rankdir=TB;
  ordering=out;
  node [fontname="Helvetica", style="filled", fillcolor="#ffffff"];
  n0 [label="BehaviorTree", shape=box, fillcolor="#eeeeee"];
  n1 [label="? Selector", shape=box, fillcolor="#f3e5f5"];
  n2 [label="→ Sequence", shape=box, fillcolor="#e3f2fd"];
  n3 [label="Condition: is_good_part_detected", shape=ellipse, fillcolor="#fff9c4"];
  n4 [label="ActuatorAction: pick_up_part", shape=box, fillcolor="#c8e6c9", style="filled,rounded"];
  n5 [label="StateAction: state_seek_source_area", shape=box, fillcolor="#b2ebf2", \
style="filled,rounded"];
  n0 -> n1;
  n1 -> n2;
  n2 -> n3;
  n2 -> n4;
  n1 -> n5;
}"""

MERMAID_HEAD = """\
flowchart TD
    n0["BehaviorTree"]
    n1["? Selector"]
    n2["→ Sequence"]
    n3{{"Condition: is_good_part_detected"}}
    n4("ActuatorAction: pick_up_part")
    n5("StateAction: state_seek_source_area")
    n0 --> n1
    n1 --> n2
    n2 --> n3
    n2 --> n4
    n1 --> n5
"""


@pytest.mark.parametrize(
    ("fmt", "expected"),
    [("ascii", ASCII), ("dot", DOT)],
)
def test_paper_tree_pictures(fmt: str, expected: str) -> None:
    assert render(PAPER, fmt) == expected


def test_plain_ascii() -> None:
    assert to_ascii(PAPER, unicode=False) == PLAIN


def test_mermaid() -> None:
    out = to_mermaid(PAPER)
    assert out.startswith(MERMAID_HEAD)
    assert "    class n3 condition" in out
    assert "    class n4 actuator" in out
    assert "    class n5 state" in out


@pytest.mark.parametrize("fmt", FORMATS)
def test_deterministic_and_every_node_drawn(fmt: str) -> None:
    out = render(PAPER, fmt)
    assert out == render(parse_xml(PAPER.to_xml(pretty=True)), fmt)
    for node in PAPER.walk():
        assert (node.text or node.kind) in out


def test_unknown_format() -> None:
    with pytest.raises(ConfigError, match="unknown picture format 'svg'; choose one of: ascii"):
        render(PAPER, "svg")


HOSTILE = Node.composite(
    "BehaviorTree",
    Node(
        "Sequence",
        (Node.leaf("Condition", 'say "hi" \\ <b>&amp; #x [1] {y} |z|'),),
        None,
        (("note", 'a"b'),),
    ),
)


def test_dot_escaping() -> None:
    out = to_dot(HOSTILE)
    assert 'label="Condition: say \\"hi\\" \\\\ <b>&amp; #x [1] {y} |z|"' in out
    assert 'label="→ Sequence [note=a\\"b]"' in out
    # every label is one well-formed quoted string
    for line in out.splitlines():
        if "[label=" in line:
            assert re.fullmatch(r'  n\d+ \[label="(?:[^"\\]|\\.)*", .*\];', line), line


def test_mermaid_escaping() -> None:
    out = to_mermaid(HOSTILE)
    line = next(x for x in out.splitlines() if x.startswith("    n2"))
    assert line == (
        '    n2{{"Condition: say #quot;hi#quot; \\ #lt;b#gt;#amp;amp; #35;x #91;1#93; '
        '#123;y#125; #124;z#124;"}}'
    )
    inner = line[len('    n2{{"') : -len('"}}')]
    assert not set(inner) & set('"<>[]{}|`')


def test_newlines_in_names_stay_on_one_line() -> None:
    tree = Node.composite("BehaviorTree", Node.leaf("StateAction", "two\nlines"))
    for fmt in FORMATS:
        assert "two lines" in render(tree, fmt)
    assert len(to_ascii(tree).splitlines()) == 2


@pytest.mark.parametrize(
    ("node", "expected"),
    [
        (Node.leaf("Condition", "x"), "Condition: x"),
        (Node.composite("Selector"), "Selector"),
        (Node("Selector", (), None, (("a", "1"), ("b", "2"))), "Selector [a=1 b=2]"),
        (Node("Condition"), "Condition"),
        (Node("UserKind", (), "t"), "UserKind: t"),
    ],
)
def test_label(node: Node, expected: str) -> None:
    assert label(node) == expected


def test_unknown_kinds_render() -> None:
    tree = Node.composite("BehaviorTree", Node.composite("Inverter", Node.leaf("Wait", "nap")))
    assert to_ascii(tree) == "BehaviorTree\n└── Inverter\n    └── Wait: nap"
    assert 'n1["Inverter"]' in to_mermaid(tree)
    assert "class n1,n2 other" in to_mermaid(tree)


def test_deep_tree_renders() -> None:
    node = Node.leaf("ActuatorAction", "pick_up_part")
    for _ in range(300):
        node = Node.composite("Sequence", node)
    tree = Node.composite("BehaviorTree", node)
    assert len(to_ascii(tree).splitlines()) == 302
    assert to_dot(tree).count(" -> ") == 301
    assert to_mermaid(tree).count(" --> ") == 301


def test_rich_tree() -> None:
    from rich.console import Console

    console = Console(width=100, record=True, color_system=None)
    console.print(to_rich(PAPER))
    assert console.export_text().rstrip("\n") == ASCII


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")
def test_graphviz_accepts_dot() -> None:
    for tree in (PAPER, HOSTILE):
        done = subprocess.run(
            ["dot", "-Tsvg"], input=to_dot(tree), capture_output=True, text=True, check=False
        )
        assert done.returncode == 0, done.stderr
