"""Turning a behavior tree into the paper's technical and spoon-fed task prompts.

The paper pairs every dataset tree with prompts in three styles; two of them are written by
program from the tree (its section "Prompting Styles"):

* **technical** — one sentence in logical language:
  ``Your task is to pick up the part if you detect a good part; otherwise seek the source area.``
* **spoon-fed** — the same, verbose, one sentence per step:
  ``Your task is as follows. If you detect a good part, pick up the part. Otherwise, seek the
  source area.``

The text follows the paper's execution semantics, read in priority order:

* a Selector (connector ``or``) lists alternatives: ``X; otherwise Y`` /
  ``X. Otherwise, Y.``; nested, ``either X or Y``;
* a Sequence (connector ``and``, and the root) is read left to right as steps; a run of
  conditions guards the steps after it: ``A if C`` / ``If C, A.``; conditions with nothing after
  them are checks: ``check that C``; later steps follow with ``then``;
* a composite nested in one of its own connector (a Selector in a Selector, a Sequence in a
  Sequence) says the same as its children spliced in, and a one-child composite says the same as
  its child, so both are flattened first — no child is ever dropped, no sentence is ever empty;
* a composite of conditions only is itself a condition: ``C1 or C2``, ``both C1 and C2``;
* a kind a user registered is phrased by its ``connector`` word when it has one (``and`` and
  ``or`` read like a Sequence and a Selector), otherwise as ``apply Kind to (...)``.

Each leaf is phrased by its primitive: the ``technical`` phrasing for the technical style and the
``spoonfed`` one for the spoon-fed style, each falling back to the other, then to the name with
underscores as spaces. A condition's phrasing is a clause ("you detect a good part"); a leading
"If" or "When" in it is dropped, since the connectives supply it. (Descriptions are written for
the system prompt — "Checks whether the agent is in the base area." — and do not compose into
sentences, so they are not used here.)

The output is deterministic: the same tree and primitives always give the same text.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from . import nodes
from .errors import ConfigError
from .primitives import PrimitiveSet, primitives_of
from .tree import Node

Style = Literal["technical", "spoonfed"]
STYLES: tuple[Style, ...] = ("technical", "spoonfed")
"""The prompt styles :func:`describe` writes."""

_CONDITION = "Condition"
_PREFIXES = {"Condition": "is_", "StateAction": "state_"}
_LEAD_IF = re.compile(r"^(?:if|when)\s+(?=\S)", re.IGNORECASE)


# -- a small intermediate form: the tree with its connectives made explicit ---------------------


@dataclass(frozen=True)
class _Leaf:
    phrase: str
    condition: bool


@dataclass(frozen=True)
class _Group:
    """A composite: ``op`` is ``and``, ``or`` or another connector word ('' for none)."""

    op: str
    items: tuple[_Part, ...]
    kind: str = ""

    @property
    def condition(self) -> bool:
        return bool(self.op) and bool(self.items) and all(i.condition for i in self.items)


_Part = _Leaf | _Group


def describe(
    tree: Node,
    primitives: PrimitiveSet | type | object | None = None,
    style: str = "technical",
    *,
    registry: nodes.NodeRegistry | None = None,
) -> str:
    """The ``style`` prompt (``technical`` or ``spoonfed``) of ``tree``.

    ``primitives`` is the agent's :class:`~minions.core.primitives.PrimitiveSet`, an agent class or
    instance, or None to phrase every leaf by its primitive's name.
    """
    if style not in STYLES:
        raise ConfigError(f"unknown prompt style {style!r}; choose one of: {', '.join(STYLES)}")
    pset = None if primitives is None else primitives_of(primitives)
    part = _build(tree, pset, style, registry or nodes.registry)
    if style == "technical":
        body = _technical(part, top=True)
        if body.startswith("if "):
            return f"Your task is as follows: {body}."
        return f"Your task is to {body}."
    sentences = _spoonfed(part)
    first, rest = sentences[0], sentences[1:]
    lead = (
        f"Your task is as follows. {_cap(first)}"
        if first.startswith("if ")
        else f"Your task is to {first}"
    )
    return " ".join([f"{lead}.", *(f"{_cap(s)}." for s in rest)])


def describe_all(
    tree: Node,
    primitives: PrimitiveSet | type | object | None = None,
    *,
    registry: nodes.NodeRegistry | None = None,
) -> dict[str, str]:
    """Every style's prompt of ``tree``, by style name."""
    return {style: describe(tree, primitives, style, registry=registry) for style in STYLES}


def leaf_phrase(
    name: str, primitives: PrimitiveSet | None, style: str = "technical", kind: str = ""
) -> str:
    """How ``style`` phrases the primitive ``name`` of node kind ``kind``.

    Without a phrasing the name is put in words, less the naming convention's prefix
    (``is_`` of a Condition, ``state_`` of a StateAction): ``is_good_part_detected`` reads
    ``good part detected``.
    """
    prim = primitives.get(name) if primitives is not None else None
    if prim is not None:
        first, second = (
            (prim.technical, prim.spoonfed)
            if style == "technical"
            else (prim.spoonfed, prim.technical)
        )
        for candidate in (first, second):
            text = _clean(candidate)
            if text and (kind or prim.node_type) == _CONDITION:
                text = _LEAD_IF.sub("", text)  # the connectives supply the "if"
            if text:
                return text
    prefix = _PREFIXES.get(kind or (prim.node_type if prim is not None else ""), "")
    if prefix and name.startswith(prefix) and len(name) > len(prefix):
        name = name[len(prefix) :]
    return _words(name)


# -- building -----------------------------------------------------------------------------------


def _build(
    node: Node, pset: PrimitiveSet | None, style: str, registry: nodes.NodeRegistry
) -> _Part:
    kind = registry.get(node.kind)
    leaf = kind.is_leaf if kind is not None else not node.children
    if leaf:
        text = (node.text or "").strip()
        phrase = leaf_phrase(text, pset, style, node.kind) if text else _words(node.kind)
        return _Leaf(phrase, node.kind == _CONDITION)
    if node.kind == "BehaviorTree":
        op = "and"  # the root ticks its children like a Sequence
    else:
        op = (kind.connector if kind is not None else "").strip().lower()
    items: list[_Part] = []
    for child in node.children:
        part = _build(child, pset, style, registry)
        if op in ("and", "or") and isinstance(part, _Group) and part.op == op:
            items.extend(part.items)  # same connective: associative, splice it in
        else:
            items.append(part)
    if op in ("and", "or") and len(items) == 1:
        return items[0]
    return _Group(op, tuple(items), node.kind)


# -- conditions (shared by both styles) ---------------------------------------------------------


def _cond(part: _Part, *, inner: bool = False) -> str:
    if isinstance(part, _Leaf):
        return part.phrase
    words = [_cond(item, inner=True) for item in part.items]
    if part.op == "and":
        text = _join(words, "and")
        return f"both {text}" if inner and len(words) > 1 else text
    if part.op == "or":
        text = _join(words, "or")
        return f"either {text}" if inner and len(words) > 1 else text
    return _other(part.op, part.kind, words)


def _other(op: str, kind: str, words: list[str]) -> str:
    if not words:
        return f"apply {kind}"
    if op:
        return f"{op} {words[0]}" if len(words) == 1 else f" {op} ".join(words)
    return f"apply {kind} to ({'; '.join(words)})"


def _segments(items: Sequence[_Part]) -> list[tuple[list[_Part], list[_Part]]]:
    """Split a sequence's steps into ``(guarding conditions, steps)`` runs, in order."""
    out: list[tuple[list[_Part], list[_Part]]] = []
    i = 0
    while i < len(items):
        conds: list[_Part] = []
        while i < len(items) and items[i].condition:
            conds.append(items[i])
            i += 1
        acts: list[_Part] = []
        while i < len(items) and not items[i].condition:
            acts.append(items[i])
            i += 1
        out.append((conds, acts))
    return out


def _conds(conds: list[_Part]) -> str:
    words = [_cond(c, inner=len(conds) > 1) for c in conds]
    return _join(words, "and")


# -- technical: one sentence --------------------------------------------------------------------


def _technical(part: _Part, *, top: bool = False) -> str:
    if isinstance(part, _Leaf):
        return f"check that {part.phrase}" if part.condition else part.phrase
    if not part.items:
        return "do nothing" if part.op in ("and", "or") else _other(part.op, part.kind, [])
    if part.op == "or":
        alts = [_technical(item) for item in part.items]
        if top:
            return "; otherwise ".join(alts)
        return f"either {_join(alts, 'or')}"
    if part.op == "and":
        if part.condition:
            return f"check that {_cond(part)}"
        pieces = []
        for conds, acts in _segments(part.items):
            if not acts:
                pieces.append(f"check that {_conds(conds)}")
                continue
            steps = _join([_technical(a) for a in acts], "and then")
            if not conds:
                pieces.append(steps)
            elif all(isinstance(a, _Leaf) for a in acts):
                pieces.append(f"{steps} if {_conds(conds)}")
            else:
                pieces.append(f"if {_conds(conds)}, {steps}")
        return ", then ".join(pieces)
    if part.condition:
        return f"check that {_cond(part)}"
    return _other(part.op, part.kind, [_technical(item) for item in part.items])


# -- spoon-fed: a sentence per step -------------------------------------------------------------


def _spoonfed(part: _Part) -> list[str]:
    """Sentences without their final full stop, first letters as written."""
    if isinstance(part, _Group) and part.items and part.op == "or":
        sentences: list[str] = []
        for index, item in enumerate(part.items):
            own = _spoonfed(item)
            if index:
                own[0] = f"otherwise, {own[0]}"
            sentences.extend(own)
        return sentences
    if isinstance(part, _Group) and part.items and part.op == "and" and not part.condition:
        sentences = []
        for index, (conds, acts) in enumerate(_segments(part.items)):
            if not acts:
                text = f"check that {_conds(conds)}"
            else:
                steps = _join([_inline(a) for a in acts], "then", comma=True)
                text = f"if {_conds(conds)}, {steps}" if conds else steps
            sentences.append(f"then, {text}" if index else text)
        return sentences
    return [_inline(part)]


def _inline(part: _Part) -> str:
    """A step inside a spoon-fed sentence."""
    if isinstance(part, _Leaf):
        return f"check that {part.phrase}" if part.condition else part.phrase
    if part.condition:
        return f"check that {_cond(part)}"
    if not part.items:
        return "do nothing" if part.op in ("and", "or") else _other(part.op, part.kind, [])
    if part.op == "or":
        return f"either {_join([_inline(i) for i in part.items], 'or', comma=True)}"
    if part.op == "and":
        pieces = []
        for conds, acts in _segments(part.items):
            if not acts:
                pieces.append(f"check that {_conds(conds)}")
                continue
            steps = _join([_inline(a) for a in acts], "then", comma=True)
            pieces.append(f"if {_conds(conds)}, {steps}" if conds else steps)
        return ", then ".join(pieces)
    return _other(part.op, part.kind, [_inline(item) for item in part.items])


# -- words --------------------------------------------------------------------------------------


def _join(words: Sequence[str], last: str, *, comma: bool = False) -> str:
    """``a``; ``a and b``; ``a, b and c`` (``a, b, and c`` with ``comma``)."""
    if len(words) <= 1:
        return "".join(words)
    if len(words) == 2:
        return f"{words[0]}{',' if comma else ''} {last} {words[1]}"
    return f"{', '.join(words[:-1])}{',' if comma else ''} {last} {words[-1]}"


def _clean(text: str) -> str:
    return " ".join(text.split()).rstrip(" .;,")


def _words(name: str) -> str:
    return " ".join(name.replace("_", " ").split()) or name


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]
