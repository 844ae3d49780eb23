"""Validating a tree against a grammar and an agent's primitives: every issue, with its place.

A tree is valid when its node structure is derived by the grammar and every leaf names a
primitive of the agent whose node type is the leaf's kind. The structural check walks each
node's children through the grammar's configurations (:meth:`Grammar.closure`), so it accepts
exactly the trees the grammar derives — the same language the compiled GBNF / Lark grammars
accept. Validation collects every issue; raising is the caller's choice
(:meth:`ValidationReport.raise_for_issues`).

Issue codes: ``xml`` (not parseable or unsafe), ``unknown-tag``, ``unexpected-node``,
``missing-node``, ``leaf-has-children``, ``empty-leaf``, ``unknown-primitive``,
``wrong-node-type``, ``unexpected-attribute``, ``unexpected-text``, ``too-few-children`` and
``too-many-children`` (a composite outside its kind's ``min_children`` / ``max_children``;
a grammar that could derive such a node is refused when it is loaded, so these come with a
structural issue and say the reason in the kind's own terms).

A :class:`Validator` holds no state between calls (each call's memo is its own), so one
instance can serve many threads at once, as the server does.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from .errors import TreeParseError, TreeValidationError
from .grammar import Elem, Grammar, Item, default_grammar, load_grammar
from .nodes import NodeKind
from .primitives import PrimitiveSet, primitives_of
from .tree import Node, ParseLimits, child_paths, parse_xml

_Memo = dict[tuple[int, int], bool]
"""Whether a node matched a grammar item, keyed by their ids; one per validation call."""

CODES = (
    "xml",
    "unknown-tag",
    "unexpected-node",
    "missing-node",
    "leaf-has-children",
    "empty-leaf",
    "unknown-primitive",
    "wrong-node-type",
    "unexpected-attribute",
    "unexpected-text",
    "too-few-children",
    "too-many-children",
)


@dataclass(frozen=True)
class Issue:
    """One problem, where it is, what was found and what was allowed there."""

    code: str
    message: str
    path: str = ""
    line: int | None = None
    found: str | None = None
    allowed: tuple[str, ...] = ()

    def __str__(self) -> str:
        where = f"line {self.line}, " if self.line is not None else ""
        return f"{where}{self.path or '/'}: {self.message} [{self.code}]"

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["allowed"] = list(self.allowed)
        return data


@dataclass(frozen=True)
class ValidationReport:
    """The outcome of validating one tree."""

    issues: tuple[Issue, ...] = ()
    tree: Node | None = field(default=None, compare=False)

    @property
    def valid(self) -> bool:
        return not self.issues

    def __bool__(self) -> bool:
        return self.valid

    def codes(self) -> list[str]:
        return [issue.code for issue in self.issues]

    def summary(self) -> str:
        if self.valid:
            return "valid"
        return f"{len(self.issues)} issue(s): " + "; ".join(str(i) for i in self.issues)

    def raise_for_issues(self) -> None:
        if self.issues:
            raise TreeValidationError(self)

    def to_dict(self) -> dict[str, Any]:
        return {"valid": self.valid, "issues": [issue.to_dict() for issue in self.issues]}


class Validator:
    """Validates trees against one grammar and (optionally) one primitive set.

    Without primitives only the structure is checked (placeholder trees).
    """

    def __init__(
        self,
        grammar: Grammar | None = None,
        primitives: PrimitiveSet | type | object | None = None,
        *,
        limits: ParseLimits | None = None,
    ) -> None:
        self.grammar = grammar or default_grammar()
        self.primitives = None if primitives is None else primitives_of(primitives)
        self.limits = limits or ParseLimits()
        self._root_patterns: tuple[tuple[Item, ...], ...] = ((self.grammar.start_item,),)

    def __call__(self, tree: Node | str | bytes) -> ValidationReport:
        return self.validate(tree)

    def validate(self, tree: Node | str | bytes) -> ValidationReport:
        if not isinstance(tree, Node):
            try:
                tree = parse_xml(tree, limits=self.limits)
            except TreeParseError as exc:
                return ValidationReport((Issue("xml", exc.reason, "", exc.line),))
        issues: list[Issue] = []
        memo: _Memo = {}  # this call's only: the instance stays shareable between threads
        root_path = f"/{tree.kind}"
        self._local(tree, root_path, issues)
        holder = Node("", (tree,))
        self._children(holder, "", self._root_patterns, issues, memo, [root_path])
        issues.sort(key=lambda i: (i.line or 0, _order(i.path)))
        return ValidationReport(tuple(issues), tree)

    # -- local checks: independent of the node's position ----------------------------------

    def _local(self, node: Node, path: str, issues: list[Issue]) -> None:
        kind = self.grammar.registry.get(node.kind)
        for name, _value in node.attrs:
            issues.append(
                Issue(
                    "unexpected-attribute",
                    f"attribute {name!r} is not allowed on <{node.kind}>",
                    path,
                    node.line,
                    name,
                    (),
                )
            )
        if kind is not None and kind.is_leaf:
            if node.children:
                issues.append(
                    Issue(
                        "leaf-has-children",
                        f"<{node.kind}> is a leaf and cannot hold child nodes",
                        path,
                        node.line,
                        node.children[0].kind,
                        (),
                    )
                )
            self._leaf_text(node, path, issues)
        elif kind is not None:
            self._child_count(node, kind, path, issues)
        if kind is not None and not kind.is_leaf and node.text:
            issues.append(
                Issue(
                    "unexpected-text",
                    f"text {_clip(node.text)!r} is not allowed inside <{node.kind}>",
                    path,
                    node.line,
                    _clip(node.text),
                    (),
                )
            )
        if kind is None or not kind.is_leaf:
            for child_path, child in zip(child_paths(node, path), node.children, strict=True):
                self._local(child, child_path, issues)

    @staticmethod
    def _child_count(node: Node, kind: NodeKind, path: str, issues: list[Issue]) -> None:
        count = len(node.children)
        if count < kind.min_children:
            issues.append(
                Issue(
                    "too-few-children",
                    f"<{node.kind}> holds {count} child node(s); it needs at least "
                    f"{kind.min_children}",
                    path,
                    node.line,
                    str(count),
                    (),
                )
            )
        elif kind.max_children is not None and count > kind.max_children:
            issues.append(
                Issue(
                    "too-many-children",
                    f"<{node.kind}> holds {count} child nodes; it takes at most "
                    f"{kind.max_children}",
                    path,
                    node.line,
                    str(count),
                    (),
                )
            )

    def _leaf_text(self, node: Node, path: str, issues: list[Issue]) -> None:
        name = (node.text or "").strip()
        allowed = tuple(self.primitives.names(node.kind)) if self.primitives else ()
        if not name:
            issues.append(
                Issue(
                    "empty-leaf",
                    f"<{node.kind}> must name a primitive",
                    path,
                    node.line,
                    "",
                    allowed,
                )
            )
            return
        if self.primitives is None:
            return
        prim = self.primitives.get(name)
        if prim is None:
            issues.append(
                Issue(
                    "unknown-primitive",
                    f"{name!r} is not a primitive of {self.primitives.owner}; "
                    f"{node.kind} primitives: {', '.join(allowed) or 'none'}",
                    path,
                    node.line,
                    name,
                    allowed,
                )
            )
        elif prim.node_type != node.kind:
            issues.append(
                Issue(
                    "wrong-node-type",
                    f"{name!r} is {_a(prim.node_type)}, not {_a(node.kind)}",
                    path,
                    node.line,
                    f"{name} ({prim.node_type})",
                    allowed,
                )
            )

    # -- structure: children sequences against the grammar ---------------------------------

    def _matches(self, node: Node, elem: Elem, memo: _Memo) -> bool:
        if node.kind != elem.kind:
            return False
        if elem.children is None:
            return True
        key = (id(node), id(elem))
        hit = memo.get(key)
        if hit is None:
            hit = self._seq_matches(node.children, (elem.children,), memo)
            memo[key] = hit
        return hit

    def _seq_matches(
        self, children: tuple[Node, ...], patterns: Iterable[tuple[Item, ...]], memo: _Memo
    ) -> bool:
        grammar = self.grammar
        configs: set[tuple[Item, ...]] = set()
        for pattern in patterns:
            configs.update(grammar.closure(pattern))
        for child in children:
            nxt: set[tuple[Item, ...]] = set()
            for cfg in configs:
                if cfg:
                    head = cfg[0]
                    assert isinstance(head, Elem)
                    if self._matches(child, head, memo):
                        nxt.update(grammar.closure(cfg[1:]))
            if not nxt:
                return False
            configs = nxt
        return () in configs

    def _children(
        self,
        node: Node,
        path: str,
        patterns: Iterable[tuple[Item, ...]],
        issues: list[Issue],
        memo: _Memo,
        paths: list[str] | None = None,
    ) -> None:
        grammar = self.grammar
        configs: set[tuple[Item, ...]] = set()
        for pattern in patterns:
            configs.update(grammar.closure(pattern))
        paths = paths or child_paths(node, path)
        where = f"<{node.kind}>" if node.kind else "the document root"
        last_ok: str | None = None
        for position, (child_path, child) in enumerate(zip(paths, node.children, strict=True)):
            allowed = _next_kinds(configs)
            heads = [cfg for cfg in configs if cfg and _head(cfg).kind == child.kind]
            if child.kind not in grammar.registry:
                issues.append(
                    Issue(
                        "unknown-tag",
                        f"<{child.kind}> is not a node kind; allowed here: {_list(allowed)}",
                        child_path,
                        child.line,
                        child.kind,
                        allowed,
                    )
                )
                continue
            good = [cfg for cfg in heads if self._matches(child, _head(cfg), memo)]
            if good or heads:
                last_ok = child.kind
            if good:
                configs = {c for cfg in good for c in grammar.closure(cfg[1:])}
                continue
            if heads:
                inner = [c for c in (_head(cfg).children for cfg in heads) if c is not None]
                if inner and not grammar.registry[child.kind].is_leaf:
                    self._children(child, child_path, inner, issues, memo)
                configs = {c for cfg in heads for c in grammar.closure(cfg[1:])}
                continue
            ordinal = _ordinal(position + 1)
            issues.append(
                Issue(
                    "unexpected-node",
                    f"<{child.kind}> is not allowed as the {ordinal} child of {where}; "
                    f"allowed here: {_list(allowed)}",
                    child_path,
                    child.line,
                    child.kind,
                    allowed,
                )
            )
        if () not in configs:
            allowed = _next_kinds(configs)
            after = f" after <{last_ok}>" if last_ok else ""
            issues.append(
                Issue(
                    "missing-node",
                    f"{where} is incomplete: expected {_list(allowed)}{after}",
                    path or "/",
                    node.line,
                    None,
                    allowed,
                )
            )


def _head(config: tuple[Item, ...]) -> Elem:
    """The first item of a closed configuration, which is always a node."""
    head = config[0]
    assert isinstance(head, Elem)
    return head


def _next_kinds(configs: Iterable[tuple[Item, ...]]) -> tuple[str, ...]:
    kinds = {cfg[0].kind for cfg in configs if cfg and isinstance(cfg[0], Elem)}
    return tuple(sorted(kinds))


def _a(word: str) -> str:
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def _list(kinds: tuple[str, ...]) -> str:
    return ", ".join(f"<{k}>" for k in kinds) if kinds else "nothing more"


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _clip(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _order(path: str) -> int:
    return path.count("/")


def validate(
    tree: Node | str | bytes,
    *,
    grammar: Grammar | str | None = None,
    primitives: PrimitiveSet | type | object | None = None,
) -> ValidationReport:
    """Validate one tree (a :class:`Node` or XML text); see :class:`Validator`."""
    gram = (
        grammar
        if isinstance(grammar, Grammar)
        else (load_grammar(grammar) if grammar is not None else None)
    )
    return Validator(gram, primitives).validate(tree)
