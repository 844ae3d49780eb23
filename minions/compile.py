"""Compiling a grammar and an agent's primitives into decoder grammars: GBNF and Lark.

The compiled grammar accepts exactly the trees the validator accepts, serialised canonically
(pretty or compact): every node of the grammar becomes a rule, every leaf's text is one of the
agent's primitive names of the leaf's node type (so a hallucinated primitive cannot be decoded),
whitespace between tags is bounded, and the root closes the text: nothing may follow
``</BehaviorTree>``. Grammar alternatives that need a leaf kind for which the agent has no
primitive are dropped, since the validator could never accept them.

* GBNF, for llama.cpp: rule names ``[a-zA-Z][a-zA-Z0-9-]*``, XML tags as quoted literals.
* Lark, for llguidance (and outlines): lowercase rules, one lexeme per tag and primitive.

Output is deterministic: the same grammar and primitives give the same text, byte for byte.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from .errors import GrammarError
from .grammar import Elem, Grammar, Item, Ref, default_grammar
from .primitives import PrimitiveSet, primitives_of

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


def whitespace_bound(grammar: Grammar) -> int:
    """Longest run of whitespace between two tags that a pretty tree of this grammar needs."""
    return 2 + INDENT * min(grammar.max_depth(cap=24), 24)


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
    def __init__(self, grammar: Grammar, prims: PrimitiveSet, fmt: Format) -> None:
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
        self.bound = whitespace_bound(grammar)
        self.productive = self._productive()

    # which rules can produce a tree the agent can run
    def _productive(self) -> set[str]:
        ok: set[str] = set()
        changed = True
        while changed:
            changed = False
            for key, alts in self.g.rules.items():
                if key not in ok and any(self._seq_ok(alt, ok) for alt in alts):
                    ok.add(key)
                    changed = True
        return ok

    def _seq_ok(self, seq: tuple[Item, ...], ok: set[str]) -> bool:
        for item in seq:
            if isinstance(item, Ref):
                if item.symbol not in ok:
                    return False
            elif item.children is None:
                if not self.prims.names(item.kind):
                    return False
            elif not self._seq_ok(item.children, ok):
                return False
        return True

    def lit(self, text: str) -> str:
        return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'

    def compile(self) -> str:
        start = self.g.start_item
        if not self._seq_ok((start,), self.productive):
            raise GrammarError(
                f"{self.g.name}: no tree of this grammar can be written with the primitives of "
                f"{self.prims.owner} (it has none of the leaf kinds some node needs: "
                f"{', '.join(k for k in self.g.leaf_kinds() if not self.prims.names(k))})"
            )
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
            if not isinstance(item, Ref) or item.symbol in self.productive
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
            alts = [
                self.seq(alt) for alt in self.g.rules[symbol] if self._seq_ok(alt, self.productive)
            ]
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
) -> CompiledGrammar:
    """Compile ``grammar`` (default: the paper's) for an agent's primitives."""
    if format not in FORMATS:
        raise GrammarError(f"unknown grammar format {format!r}; choose one of {', '.join(FORMATS)}")
    if primitives is None:
        raise GrammarError("compiling needs the agent's primitives (the leaf texts)")
    gram = grammar or default_grammar()
    prims = primitives_of(primitives)
    compiler = _Compiler(gram, prims, format)
    text = compiler.compile()
    return CompiledGrammar(format, text, gram.name, tuple(p.name for p in prims), compiler.bound)


def to_gbnf(grammar: Grammar | None, primitives: PrimitiveSet | type | object) -> str:
    return compile_grammar(grammar, primitives, format="gbnf").text


def to_lark(grammar: Grammar | None, primitives: PrimitiveSet | type | object) -> str:
    return compile_grammar(grammar, primitives, format="lark").text
