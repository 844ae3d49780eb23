"""Compiling a grammar and an agent's primitives into decoder grammars: GBNF and Lark.

The compiled grammar accepts exactly the trees the validator accepts, serialised canonically
(pretty or compact): every node of the grammar becomes a rule, every leaf's text is one of the
agent's primitive names of the leaf's node type (so a hallucinated primitive cannot be decoded),
whitespace between tags is bounded (:func:`whitespace_bound`), and the root closes the text:
nothing may follow ``</BehaviorTree>``. Only the options that the agent can complete are
written (:func:`minions.core.analysis.analyze`, the analysis the sampler and the generator use too):
an option that needs a leaf kind the agent has no primitive for could never be accepted by
the validator.

* GBNF, for llama.cpp: rule names ``[a-zA-Z][a-zA-Z0-9-]*``, XML tags as quoted literals.
* Lark, for llguidance (and outlines): lowercase rules, one lexeme per tag and primitive.

Output is deterministic: the same grammar and primitives give the same text, byte for byte.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from .analysis import GrammarAnalysis, analyze
from .errors import GrammarError
from .grammar import Elem, Grammar, Item, Ref, default_grammar
from .primitives import PrimitiveSet, primitives_of
from .tree import DEFAULT_LIMITS, ParseLimits

Format = Literal["gbnf", "lark"]
FORMATS: tuple[Format, ...] = ("gbnf", "lark")
INDENT = 4


@dataclass(frozen=True)
class CompiledGrammar:
    """Decoder grammar text plus what it was made from."""

    format: Format
    text: str
    grammar: str
    primitives: tuple[str, ...]
    max_whitespace: int

    def __str__(self) -> str:
        return self.text


def whitespace_bound(
    grammar: Grammar,
    primitives: PrimitiveSet | None = None,
    *,
    limits: ParseLimits = DEFAULT_LIMITS,
) -> int:
    """The longest run of whitespace allowed between two tags.

    A pretty tree puts a newline and ``INDENT`` spaces per level before a tag, so a tree of
    depth ``d`` needs up to ``1 + INDENT * (d - 1)`` characters in one gap; the bound is
    ``2 + INDENT * d`` (room for ``\\r\\n``). ``d`` is the depth of the deepest tree the
    grammar derives for this agent (:meth:`~minions.core.analysis.GrammarAnalysis.max_depth`).
    A recursive grammar derives trees of every depth, and a bound taken from any finite
    depth of the grammar would make the decoder refuse deeper trees that the sampler and the
    validator accept; there the depth is ``limits.max_depth``, the deepest document the
    parser (hence the validator) accepts at all. So every tree the validator accepts from
    text parsed under ``limits`` fits, and the bound still stops a decoder that emits
    nothing but whitespace.
    """
    depth = analyze(grammar, primitives).max_depth()
    return 2 + INDENT * (limits.max_depth if depth is None else depth)


class _Namer:
    def __init__(self, pattern: str, sep: str, lower: bool) -> None:
        self._bad = re.compile(pattern)
        self._sep = sep
        self._lower = lower
        self._used: set[str] = set()
        self._names: dict[object, str] = {}

    def name(self, key: object, prefix: str, label: str) -> str:
        if key in self._names:
            return self._names[key]
        base = self._bad.sub(self._sep, f"{prefix}{self._sep}{label}")
        base = base.lower() if self._lower else base
        candidate, n = base, 2
        while candidate.lower() in self._used:
            candidate, n = f"{base}{self._sep}{n}", n + 1
        self._used.add(candidate.lower())
        self._names[key] = candidate
        return candidate


class _Compiler:
    def __init__(
        self, grammar: Grammar, prims: PrimitiveSet, fmt: Format, limits: ParseLimits
    ) -> None:
        self.g = grammar
        self.prims = prims
        self.fmt = fmt
        self.gbnf = fmt == "gbnf"
        sep = "-" if self.gbnf else "_"
        bad = r"[^a-zA-Z0-9]" if self.gbnf else r"[^a-zA-Z0-9_]"
        self.namer = _Namer(bad + "+", sep, lower=not self.gbnf)
        self.rules: list[tuple[str, str]] = []
        self.emitted: set[str] = set()
        self.ws = "ws" if self.gbnf else "WS"
        self.analysis: GrammarAnalysis = analyze(grammar, prims)
        self.bound = whitespace_bound(grammar, prims, limits=limits)

    def lit(self, text: str) -> str:
        return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'

    def compile(self) -> str:
        start = self.g.start_item
        self.analysis.check()
        top = self.item(start, leading_ws=False)
        head = "root" if self.gbnf else "start"
        self.rules.insert(0, (head, top))
        if self.gbnf:
            self.rules.append((self.ws, f"[ \\t\\r\\n]{{1,{self.bound}}}"))
        else:
            self.rules.append((self.ws, f"/[ \\t\\r\\n]{{1,{self.bound}}}/"))
        arrow = " ::= " if self.gbnf else ": "
        header = (
            "# GBNF for llama.cpp" if self.gbnf else "// Lark for llguidance"
        ) + f", compiled by minions from grammar {self.g.name!r} for {self.prims.owner}"
        comment = "#" if self.gbnf else "//"
        body = "\n".join(f"{name}{arrow}{rhs}" for name, rhs in self.rules)
        return (
            f"{header}\n{comment} do not edit: regenerate with `minions grammar compile`\n{body}\n"
        )

    def gap(self) -> str:
        return f"{self.ws}?"

    def seq(self, seq: tuple[Item, ...]) -> str:
        parts = [
            self.item(item)
            for item in seq
            if not isinstance(item, Ref) or item.symbol in self.analysis.productive
        ]
        return " ".join(p for p in parts if p) if parts else '""'

    def item(self, item: Item, *, leading_ws: bool = True) -> str:
        if isinstance(item, Ref):
            return self.rule_ref(item.symbol)
        name = self.elem_rule(item)
        return f"{self.gap()} {name}" if leading_ws else name

    def rule_ref(self, symbol: str) -> str:
        name = self.namer.name(("nt", symbol), "nt", symbol)
        if name not in self.emitted:
            self.emitted.add(name)
            index = len(self.rules)
            self.rules.append((name, ""))
            alts = [self.seq(alt) for alt in self.analysis.alternatives(symbol)]
            rhs = " | ".join(alts) if self.gbnf else "\n    | ".join(alts)
            self.rules[index] = (name, rhs)
        return name

    def elem_rule(self, elem: Elem) -> str:
        if elem.children is None:
            return self.leaf_rule(elem.kind)
        name = self.namer.name(("el", elem), "el", elem.terminal)
        if name not in self.emitted:
            self.emitted.add(name)
            index = len(self.rules)
            self.rules.append((name, ""))
            inner = self.seq(elem.children)
            rhs = f"{self.lit(f'<{elem.kind}>')} {inner} {self.gap()} {self.lit(f'</{elem.kind}>')}"
            self.rules[index] = (name, re.sub(r' ""(?= )', "", rhs))
        return name

    def leaf_rule(self, kind: str) -> str:
        name = self.namer.name(("leaf", kind), "leaf", kind)
        if name not in self.emitted:
            self.emitted.add(name)
            prim = self.namer.name(("prim", kind), "prim", kind)
            self.emitted.add(prim)
            self.rules.append((name, f"{self.lit(f'<{kind}>')} {prim} {self.lit(f'</{kind}>')}"))
            names = " | ".join(self.lit(n) for n in self.prims.names(kind))
            self.rules.append((prim, names))
        return name


def compile_grammar(
    grammar: Grammar | None = None,
    primitives: PrimitiveSet | type | object | None = None,
    *,
    format: Format = "gbnf",
    limits: ParseLimits = DEFAULT_LIMITS,
) -> CompiledGrammar:
    """Compile ``grammar`` (default: the paper's) for an agent's primitives.

    ``limits`` are the parse limits of the validator the output must agree with: they bound
    the whitespace of a recursive grammar (:func:`whitespace_bound`).
    """
    if format not in FORMATS:
        raise GrammarError(f"unknown grammar format {format!r}; choose one of {', '.join(FORMATS)}")
    if primitives is None:
        raise GrammarError("compiling needs the agent's primitives (the leaf texts)")
    gram = grammar or default_grammar()
    prims = primitives_of(primitives)
    compiler = _Compiler(gram, prims, format, limits)
    text = compiler.compile()
    return CompiledGrammar(format, text, gram.name, tuple(p.name for p in prims), compiler.bound)


def to_gbnf(grammar: Grammar | None, primitives: PrimitiveSet | type | object) -> str:
    return compile_grammar(grammar, primitives, format="gbnf").text


def to_lark(grammar: Grammar | None, primitives: PrimitiveSet | type | object) -> str:
    return compile_grammar(grammar, primitives, format="lark").text
