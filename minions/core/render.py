"""Pictures of behavior trees: ASCII (box drawing), Graphviz DOT and Mermaid flowcharts.

Every picture names each node's kind and, for a leaf, its primitive; the output depends on the
tree only (nodes are numbered depth first), so pictures can be checked in and compared. Labels
are escaped for their format: DOT's quoted strings, Mermaid's ``#quot;``-style entities.

:func:`to_rich` builds a coloured :class:`rich.tree.Tree` for terminals; rich is imported only
there.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from . import nodes
from .tree import Node

if TYPE_CHECKING:
    from rich.tree import Tree as RichTree

Format = Literal["ascii", "dot", "mermaid"]
FORMATS: tuple[Format, ...] = ("ascii", "dot", "mermaid")
"""The formats :func:`render` writes."""

_UNICODE = ("├── ", "└── ", "│   ", "    ")
_ASCII = ("|-- ", "`-- ", "|   ", "    ")

_STYLE = {  # kind: (rich colour, DOT shape, DOT fill, Mermaid class)
    "BehaviorTree": ("bold", "box", "#eeeeee", "root"),
    "Selector": ("bold magenta", "box", "#f3e5f5", "selector"),
    "Sequence": ("bold blue", "box", "#e3f2fd", "sequence"),
    "Condition": ("yellow", "ellipse", "#fff9c4", "condition"),
    "ActuatorAction": ("green", "box", "#c8e6c9", "actuator"),
    "StateAction": ("cyan", "box", "#b2ebf2", "state"),
}
_SYMBOL = {"or": "?", "and": "→"}
_MERMAID_CLASSES = (
    ("root", "fill:#eeeeee,stroke:#616161"),
    ("selector", "fill:#f3e5f5,stroke:#8e24aa"),
    ("sequence", "fill:#e3f2fd,stroke:#1e88e5"),
    ("condition", "fill:#fff9c4,stroke:#f9a825"),
    ("actuator", "fill:#c8e6c9,stroke:#43a047"),
    ("state", "fill:#b2ebf2,stroke:#00acc1"),
    ("other", "fill:#ffffff,stroke:#9e9e9e"),
)


def render(tree: Node, fmt: str = "ascii", *, registry: nodes.NodeRegistry | None = None) -> str:
    """``tree`` as a picture in ``fmt`` (``ascii``, ``dot`` or ``mermaid``)."""
    if fmt == "ascii":
        return to_ascii(tree, registry=registry)
    if fmt == "dot":
        return to_dot(tree, registry=registry)
    if fmt == "mermaid":
        return to_mermaid(tree, registry=registry)
    from .errors import ConfigError

    raise ConfigError(f"unknown picture format {fmt!r}; choose one of: {', '.join(FORMATS)}")


def label(node: Node, registry: nodes.NodeRegistry | None = None) -> str:
    """``Kind: primitive`` for a leaf, ``Kind`` for a composite, attributes in brackets."""
    text = f"{node.kind}: {node.text}" if _is_leaf(node, registry) and node.text else node.kind
    if node.attrs:
        text += " [" + " ".join(f"{k}={v}" for k, v in node.attrs) + "]"
    return text


def to_ascii(
    tree: Node, *, unicode: bool = True, registry: nodes.NodeRegistry | None = None
) -> str:
    """An indented tree drawn with box-drawing characters (``unicode=False``: plain ASCII)."""
    tee, last, bar, gap = _UNICODE if unicode else _ASCII
    lines = [_one_line(label(tree, registry))]

    def walk(node: Node, prefix: str) -> None:
        for index, child in enumerate(node.children):
            final = index == len(node.children) - 1
            lines.append(f"{prefix}{last if final else tee}{_one_line(label(child, registry))}")
            walk(child, prefix + (gap if final else bar))

    walk(tree, "")
    return "\n".join(lines)


def to_dot(
    tree: Node, *, name: str = "BehaviorTree", registry: nodes.NodeRegistry | None = None
) -> str:
    """A Graphviz ``digraph``: composites as boxes (``?`` Selector, ``→`` Sequence), conditions as
    ellipses, actions as rounded boxes, children left to right in tick order."""
    out = [
        f"digraph {_dot_quote(name)} {{",
        "  rankdir=TB;",
        "  ordering=out;",
        '  node [fontname="Helvetica", style="filled", fillcolor="#ffffff"];',
    ]
    edges: list[str] = []
    for index, (node, parent) in enumerate(_numbered(tree)):
        _, shape, fill, _ = _STYLE.get(node.kind, ("", "box", "#ffffff", ""))
        text = label(node, registry)
        symbol = _symbol(node, registry)
        if symbol:
            text = f"{symbol} {text}"
        extra = ', style="filled,rounded"' if node.kind.endswith("Action") else ""
        out.append(
            f'  n{index} [label={_dot_quote(text)}, shape={shape}, fillcolor="{fill}"{extra}];'
        )
        if parent is not None:
            edges.append(f"  n{parent} -> n{index};")
    out.extend(edges)
    out.append("}")
    return "\n".join(out)


def to_mermaid(tree: Node, *, registry: nodes.NodeRegistry | None = None) -> str:
    """A Mermaid ``flowchart TD``: conditions as hexagons, actions as rounded boxes."""
    out = ["flowchart TD"]
    edges: list[str] = []
    members: dict[str, list[str]] = {}
    for index, (node, parent) in enumerate(_numbered(tree)):
        text = label(node, registry)
        symbol = _symbol(node, registry)
        if symbol:
            text = f"{symbol} {text}"
        quoted = f'"{_mermaid_escape(text)}"'
        if node.kind == "Condition":
            shape = "{{" + quoted + "}}"
        elif _is_leaf(node, registry):
            shape = "(" + quoted + ")"
        else:
            shape = "[" + quoted + "]"
        out.append(f"    n{index}{shape}")
        if parent is not None:
            edges.append(f"    n{parent} --> n{index}")
        css = _STYLE.get(node.kind, ("", "", "", "other"))[3]
        members.setdefault(css, []).append(f"n{index}")
    out.extend(edges)
    for css, style in _MERMAID_CLASSES:
        if css in members:
            out.append(f"    classDef {css} {style}")
            out.append(f"    class {','.join(members[css])} {css}")
    return "\n".join(out)


def to_rich(tree: Node, *, registry: nodes.NodeRegistry | None = None) -> RichTree:
    """A coloured :class:`rich.tree.Tree` of ``tree`` for printing to a terminal."""
    from rich.text import Text
    from rich.tree import Tree

    def text_of(node: Node) -> Text:
        colour = _STYLE.get(node.kind, ("",))[0] or "white"
        out = Text(node.kind, style=colour)
        if _is_leaf(node, registry) and node.text:
            out.append(": ")
            out.append(_one_line(node.text), style="bold")
        if node.attrs:
            out.append(" [" + " ".join(f"{k}={v}" for k, v in node.attrs) + "]", style="dim")
        return out

    root = Tree(text_of(tree), guide_style="dim")

    def walk(node: Node, branch: Tree) -> None:
        for child in node.children:
            walk(child, branch.add(text_of(child)))

    walk(tree, root)
    return root


# -- helpers ------------------------------------------------------------------------------------


def _is_leaf(node: Node, registry: nodes.NodeRegistry | None) -> bool:
    kind = (registry or nodes.registry).get(node.kind)
    return kind.is_leaf if kind is not None else not node.children


def _symbol(node: Node, registry: nodes.NodeRegistry | None) -> str:
    kind = (registry or nodes.registry).get(node.kind)
    return _SYMBOL.get(kind.connector, "") if kind is not None else ""


def _numbered(tree: Node) -> list[tuple[Node, int | None]]:
    """Every node with its parent's number, depth first (a node's number is its index)."""
    out: list[tuple[Node, int | None]] = []
    stack: list[tuple[Node, int | None]] = [(tree, None)]
    while stack:
        node, parent = stack.pop()
        index = len(out)
        out.append((node, parent))
        stack.extend((child, index) for child in reversed(node.children))
    return out


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _dot_quote(text: str) -> str:
    escaped = _one_line(text).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


_MERMAID_ENTITIES = {
    '"': "#quot;",
    "#": "#35;",
    "<": "#lt;",
    ">": "#gt;",
    "&": "#amp;",
    "`": "#96;",
    "|": "#124;",
    "[": "#91;",
    "]": "#93;",
    "{": "#123;",
    "}": "#125;",
}


def _mermaid_escape(text: str) -> str:
    return "".join(_MERMAID_ENTITIES.get(ch, ch) for ch in _one_line(text))
