"""The behavior-tree model and its XML form.

A :class:`Node` is an immutable value: its kind (the XML tag), its children, and for leaves the
text (a primitive's name). Equality and hashing ignore where a node came from (its line).

XML from LLMs and users is parsed with lxml, safely: documents with a DTD are refused (so no
entities, external or expanding), the network is never touched, and size, depth and node count
are bounded (:class:`ParseLimits`). Parsing keeps every tag, attribute and stray text so that the
validator can report them; it does not judge the tree.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from xml.sax.saxutils import escape, quoteattr

from lxml import etree

from .errors import TreeParseError


@dataclass(frozen=True)
class Node:
    """One node of a behavior tree."""

    kind: str
    children: tuple[Node, ...] = ()
    text: str | None = None
    attrs: tuple[tuple[str, str], ...] = ()
    line: int | None = field(default=None, compare=False, repr=False)

    @classmethod
    def leaf(cls, kind: str, text: str) -> Node:
        return cls(kind, (), text)

    @classmethod
    def composite(cls, kind: str, *children: Node) -> Node:
        return cls(kind, tuple(children))

    def walk(self) -> Iterator[Node]:
        """Every node, depth first, parents before children."""
        yield self
        for child in self.children:
            yield from child.walk()

    def walk_paths(self, path: str | None = None) -> Iterator[tuple[str, Node]]:
        """``(path, node)`` pairs, paths like ``/BehaviorTree/Selector/Sequence[2]``."""
        path = path or f"/{self.kind}"
        yield path, self
        for child_path, child in zip(child_paths(self, path), self.children, strict=True):
            yield from child.walk_paths(child_path)

    @property
    def size(self) -> int:
        return sum(1 for _ in self.walk())

    @property
    def depth(self) -> int:
        return 1 + max((child.depth for child in self.children), default=0)

    def leaves(self) -> list[Node]:
        return [node for node in self.walk() if not node.children]

    def with_children(self, children: tuple[Node, ...]) -> Node:
        return Node(self.kind, children, self.text, self.attrs, self.line)

    def with_text(self, text: str | None) -> Node:
        return Node(self.kind, self.children, text, self.attrs, self.line)

    def to_xml(self, *, pretty: bool = True, indent: int = 4) -> str:
        return to_xml(self, pretty=pretty, indent=indent)

    def __str__(self) -> str:
        return to_xml(self, pretty=False)


def child_paths(node: Node, path: str) -> list[str]:
    """The paths of ``node``'s children, with ``[k]`` where a tag repeats among siblings."""
    counts: dict[str, int] = {}
    for child in node.children:
        counts[child.kind] = counts.get(child.kind, 0) + 1
    seen: dict[str, int] = {}
    out = []
    for child in node.children:
        seen[child.kind] = seen.get(child.kind, 0) + 1
        suffix = f"[{seen[child.kind]}]" if counts[child.kind] > 1 else ""
        out.append(f"{path}/{child.kind}{suffix}")
    return out


def to_xml(node: Node, *, pretty: bool = True, indent: int = 4) -> str:
    """Canonical XML: pretty (one node per line, ``indent`` spaces a level) or compact."""
    lines: list[str] = []
    _emit(node, 0, " " * indent if pretty else "", lines)
    return ("\n" if pretty else "").join(lines)


def _open(node: Node) -> str:
    attrs = "".join(f" {name}={quoteattr(value)}" for name, value in node.attrs)
    return f"<{node.kind}{attrs}>"


def _emit(node: Node, level: int, unit: str, lines: list[str]) -> None:
    pad = unit * level
    text = escape(node.text) if node.text else ""
    if not node.children:
        lines.append(f"{pad}{_open(node)}{text}</{node.kind}>")
        return
    lines.append(f"{pad}{_open(node)}{text}")
    for child in node.children:
        _emit(child, level + 1, unit, lines)
    lines.append(f"{pad}</{node.kind}>")


@dataclass(frozen=True)
class ParseLimits:
    """Bounds on untrusted XML. lxml itself refuses nesting deeper than 256."""

    max_bytes: int = 1_000_000
    max_depth: int = 64
    max_nodes: int = 10_000

    def __post_init__(self) -> None:
        if min(self.max_bytes, self.max_depth, self.max_nodes) <= 0:
            raise ValueError("parse limits must be positive")


DEFAULT_LIMITS = ParseLimits()
_DTD = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


def _parser() -> etree.XMLParser:
    return etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
        collect_ids=False,
    )


def safe_root(
    text: str | bytes, *, limits: ParseLimits = DEFAULT_LIMITS, root: str = "BehaviorTree"
) -> tuple[etree._Element, int]:
    """The root element of an untrusted XML document, and the blank lines stripped before it.

    Refuses documents over ``limits.max_bytes``, any DTD or entity declaration, and malformed
    XML, each as a :class:`TreeParseError` with a line; ``root`` only names the expected root
    in the message for an empty document. Depth and node count are the caller's to bound.
    """
    data = text.encode("utf-8") if isinstance(text, str) else text
    if len(data) > limits.max_bytes:
        raise TreeParseError(f"document is {len(data):,} bytes; the limit is {limits.max_bytes:,}")
    match = _DTD.search(data)
    if match:
        line = data.count(b"\n", 0, match.start()) + 1
        raise TreeParseError("documents with a DTD or entity declarations are refused", line=line)
    stripped = data.strip()
    if not stripped:
        raise TreeParseError(f"empty document: expected <{root}>...</{root}>")
    try:
        element = etree.fromstring(stripped, _parser())
    except etree.XMLSyntaxError as exc:
        message = str(exc.msg if getattr(exc, "msg", None) else exc)
        raise TreeParseError(f"malformed XML: {message}", line=exc.lineno) from None
    if element is None:
        raise TreeParseError("no root element")
    return element, data[: len(data) - len(data.lstrip())].count(b"\n")


def parse_xml(text: str | bytes, *, limits: ParseLimits = DEFAULT_LIMITS) -> Node:
    """Parse one behavior-tree document; raise :class:`TreeParseError` with a line if unsafe."""
    root, lead = safe_root(text, limits=limits)
    return _convert(root, 1, limits, [0], lead)


def _convert(
    elem: etree._Element, depth: int, limits: ParseLimits, count: list[int], lead: int
) -> Node:
    count[0] += 1
    source_line = elem.sourceline
    line = (source_line if isinstance(source_line, int) else 1) + lead
    if count[0] > limits.max_nodes:
        raise TreeParseError(f"more than {limits.max_nodes:,} nodes", line=line)
    if depth > limits.max_depth:
        raise TreeParseError(f"nesting deeper than {limits.max_depth} levels", line=line)
    tag = elem.tag
    if not isinstance(tag, str):
        raise TreeParseError("unsupported XML construct", line=line)
    if tag.startswith("{"):
        raise TreeParseError(f"namespaced tag {tag!r} is not a node kind", line=line)
    children = tuple(_convert(child, depth + 1, limits, count, lead) for child in elem)
    pieces = [elem.text or ""] + [child.tail or "" for child in elem]
    joined = "".join(pieces).strip()
    attrs = tuple(sorted((str(k), str(v)) for k, v in elem.attrib.items()))
    return Node(str(tag), children, joined or None, attrs, line)


def parse_file(path: str, *, limits: ParseLimits = DEFAULT_LIMITS) -> Node:
    """Read and parse a file, refusing to read more than ``limits.max_bytes`` bytes."""
    with open(path, "rb") as handle:
        data = handle.read(limits.max_bytes + 1)
    return parse_xml(data, limits=limits)
