"""Grammars of behavior trees: the paper's dict format, checked, as one model for every use.

The dict format (``paper/minionsllm.tex``, "Standardized Formal Grammar Definition"):

* keys starting with an uppercase letter are non-terminals; their value is a list of options,
  each a list of symbols (logical AND); ``[]`` is the empty option;
* keys starting with a lowercase letter are terminals; their value names a node kind,
  ``["Selector", ["children_nodes"]]`` for a composite or ``["Condition"]`` for a leaf;
* inside an option, a list right after a composite terminal holds that node's children;
* keys ending in ``n`` are lists (``"Pn": [["p", "Pn"], ["p"], []]``);
* the first key is the start symbol.

:class:`Grammar` turns the dict into items — :class:`Ref` to a non-terminal and :class:`Elem`
for a node with its children pattern — that the sampler, the validator and the compilers share,
so all three accept the same language. Loading checks the grammar and names the rule at fault.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import nodes
from .errors import GrammarError


@dataclass(frozen=True)
class Ref:
    """A reference to a non-terminal rule."""

    symbol: str


@dataclass(frozen=True)
class Elem:
    """A node of kind ``kind`` from terminal ``terminal``; ``children`` is None for a leaf."""

    terminal: str
    kind: str
    children: tuple[Item, ...] | None = None

    @property
    def is_leaf(self) -> bool:
        return self.children is None


Item = Ref | Elem
Alternative = tuple[Item, ...]


@dataclass(frozen=True)
class Terminal:
    symbol: str
    kind: str
    composite: bool


@dataclass(frozen=True)
class ListShape:
    """A list rule ``Xn``: the recursive, single and (optional) empty options' indices."""

    recursive: tuple[int, ...]
    single: tuple[int, ...]
    empty: tuple[int, ...]


@dataclass
class Grammar:
    """A checked grammar. Build with :meth:`from_dict` or :func:`load_grammar`."""

    source: dict[str, Any]
    name: str
    start: str
    rules: dict[str, tuple[Alternative, ...]]
    terminals: dict[str, Terminal]
    registry: nodes.NodeRegistry
    lists: dict[str, ListShape] = field(default_factory=dict)
    _closure_cache: dict[tuple[Item, ...], tuple[tuple[Item, ...], ...]] = field(
        default_factory=dict, repr=False
    )
    _productive_cache: dict[frozenset[str], frozenset[str]] = field(
        default_factory=dict, repr=False
    )  # leaf kinds -> productive rules, filled by minions.core.analysis.analyze

    @classmethod
    def from_dict(
        cls,
        rules: Mapping[str, Any],
        *,
        name: str = "grammar",
        registry: nodes.NodeRegistry | None = None,
    ) -> Grammar:
        reg = registry or nodes.registry
        if not isinstance(rules, Mapping) or not rules:
            raise GrammarError(f"{name}: a grammar is a non-empty dict of rules")
        source = {str(k): v for k, v in rules.items()}
        terminals: dict[str, Terminal] = {}
        nonterminal_keys: list[str] = []
        for key, value in source.items():
            if not isinstance(key, str) or not key or not key[0].isalpha():
                raise GrammarError(f"{name}: rule name {key!r} must start with a letter")
            if key[0].islower():
                terminals[key] = _terminal(name, key, value, reg)
            else:
                nonterminal_keys.append(key)
        parsed: dict[str, tuple[Alternative, ...]] = {}
        for key in nonterminal_keys:
            value = source[key]
            if not isinstance(value, list):
                raise GrammarError(
                    f"{name}: rule {key!r} must be a list of options, got {type(value).__name__}"
                )
            alts = []
            for index, option in enumerate(value):
                if not isinstance(option, list):
                    raise GrammarError(
                        f"{name}: rule {key!r} option {index} must be a list, got {option!r}"
                    )
                alts.append(_items(name, key, index, option, source, terminals))
            parsed[key] = tuple(alts)
        start = next(iter(source))
        grammar = cls(source, name, start, parsed, terminals, reg)
        grammar._check()
        return grammar

    # -- structure -------------------------------------------------------------------------

    def items(self) -> Iterator[tuple[str, Item]]:
        """Every item of every rule (children patterns included), with its rule's name."""

        def walk(seq: tuple[Item, ...], rule: str) -> Iterator[tuple[str, Item]]:
            for item in seq:
                yield rule, item
                if isinstance(item, Elem) and item.children is not None:
                    yield from walk(item.children, rule)

        if self.start in self.terminals:
            yield self.start, self.start_item
        for rule, alts in self.rules.items():
            for alt in alts:
                yield from walk(alt, rule)

    @property
    def start_item(self) -> Item:
        if self.start in self.rules:
            return Ref(self.start)
        term = self.terminals[self.start]
        if term.composite:
            raise GrammarError(
                f"{self.name}: start rule {self.start!r} is a composite terminal without children"
            )
        return Elem(term.symbol, term.kind)

    def kinds(self) -> list[str]:
        """Node kinds the grammar can produce."""
        return sorted({t.kind for t in self.terminals.values()})

    def leaf_kinds(self) -> list[str]:
        return sorted({t.kind for t in self.terminals.values() if not t.composite})

    def closure(self, config: tuple[Item, ...]) -> tuple[tuple[Item, ...], ...]:
        """All configurations reachable from ``config`` by expanding leading references.

        The result holds configurations that are empty (the sequence may end) or start
        with an :class:`Elem`. Memoised; the grammar has no left recursion, so it ends.
        """
        cached = self._closure_cache.get(config)
        if cached is not None:
            return cached
        out: dict[tuple[Item, ...], None] = {}
        stack = [config]
        seen: set[tuple[Item, ...]] = set()
        while stack:
            cfg = stack.pop()
            if cfg in seen:
                continue
            seen.add(cfg)
            if cfg and isinstance(cfg[0], Ref):
                rest = cfg[1:]
                for alt in self.rules[cfg[0].symbol]:
                    stack.append(alt + rest)
            else:
                out[cfg] = None
        result = tuple(out)
        if len(self._closure_cache) < 100_000:
            self._closure_cache[config] = result
        return result

    # -- checks ----------------------------------------------------------------------------

    def _check(self) -> None:
        self._check_reachable()
        nullable = self._nullable()
        self._check_left_recursion(nullable)
        self._check_productive()
        self._check_root()
        self._check_child_counts()
        self._find_lists()

    def _refs(self, seq: tuple[Item, ...]) -> Iterator[str]:
        for item in seq:
            if isinstance(item, Ref):
                yield item.symbol
            elif item.children is not None:
                yield from self._refs(item.children)

    def _terminals_in(self, seq: tuple[Item, ...]) -> Iterator[str]:
        for item in seq:
            if isinstance(item, Elem):
                yield item.terminal
                if item.children is not None:
                    yield from self._terminals_in(item.children)

    def _check_reachable(self) -> None:
        reached = {self.start}
        stack = [self.start]
        while stack:
            sym = stack.pop()
            for alt in self.rules.get(sym, ()):
                for ref in (*self._refs(alt), *self._terminals_in(alt)):
                    if ref not in reached:
                        reached.add(ref)
                        stack.append(ref)
        unreachable = [k for k in self.source if k not in reached]
        if unreachable:
            raise GrammarError(
                f"{self.name}: rule {unreachable[0]!r} is unreachable from the start rule "
                f"{self.start!r}"
                + (f" (also: {', '.join(unreachable[1:])})" if len(unreachable) > 1 else "")
            )

    def _nullable(self) -> set[str]:
        nullable: set[str] = set()
        changed = True
        while changed:
            changed = False
            for key, alts in self.rules.items():
                if key in nullable:
                    continue
                if any(
                    all(isinstance(i, Ref) and i.symbol in nullable for i in alt) for alt in alts
                ):
                    nullable.add(key)
                    changed = True
        return nullable

    def _check_left_recursion(self, nullable: set[str]) -> None:
        # edges: X -> Y when Y can be the first thing X expands to (after nullable prefixes)
        first: dict[str, set[str]] = {k: set() for k in self.rules}
        for key, alts in self.rules.items():
            for alt in alts:
                for item in alt:
                    if isinstance(item, Elem):
                        break
                    first[key].add(item.symbol)
                    if item.symbol not in nullable:
                        break
        for key in self.rules:
            stack = list(first[key])
            seen: set[str] = set()
            while stack:
                sym = stack.pop()
                if sym == key:
                    raise GrammarError(
                        f"{self.name}: rule {key!r} is left-recursive (it can expand to itself "
                        "before any node); write the list right-recursive, e.g. "
                        '"Xn": [["X", "Xn"], ["X"]]'
                    )
                if sym not in seen:
                    seen.add(sym)
                    stack.extend(first.get(sym, ()))

    def _check_productive(self) -> None:
        productive: set[str] = set()

        def seq_ok(seq: tuple[Item, ...]) -> bool:
            for item in seq:
                if isinstance(item, Ref):
                    if item.symbol not in productive:
                        return False
                elif item.children is not None and not seq_ok(item.children):
                    return False
            return True

        changed = True
        while changed:
            changed = False
            for key, alts in self.rules.items():
                if key not in productive and any(seq_ok(alt) for alt in alts):
                    productive.add(key)
                    changed = True
        stuck = [k for k in self.rules if k not in productive]
        # name first the rules stuck on their own, not just through another stuck rule
        stuck_set = set(stuck)
        stuck.sort(
            key=lambda k: any(
                r != k and r in stuck_set for alt in self.rules[k] for r in self._refs(alt)
            )
        )
        if stuck:
            raise GrammarError(
                f"{self.name}: rule {stuck[0]!r} can never finish (every option "
                "needs a rule that never finishes)"
                + (f"; also: {', '.join(stuck[1:])}" if len(stuck) > 1 else "")
            )

    def _check_root(self) -> None:
        lo, hi = self.length_bounds(self.start_item)
        if lo != 1 or hi != 1:
            raise GrammarError(
                f"{self.name}: the start rule {self.start!r} must derive exactly "
                f"one root node, but it derives {lo} to "
                f"{'many' if hi > 1 else hi}"
            )

    def _check_child_counts(self) -> None:
        """Each composite's children pattern stays within its kind's ``min/max_children``."""
        for rule, item in self.items():
            if not isinstance(item, Elem) or item.children is None:
                continue
            kind = self.registry[item.kind]
            most = kind.max_children
            lo, hi = self.length_bounds(item.children, cap=(most or kind.min_children) + 1)
            if lo < kind.min_children:
                need, got = f"at least {kind.min_children}", f"only {lo}"
            elif most is not None and hi > most:
                need, got = f"at most {most}", f"more than {most}"
            else:
                continue
            raise GrammarError(
                f"{self.name}: rule {rule!r}: <{kind.name}> (terminal {item.terminal!r}) takes "
                f"{need} child node(s), but its children pattern can give it {got}"
            )

    def length_bounds(self, item: Item | tuple[Item, ...], cap: int = 2) -> tuple[int, int]:
        """Minimum and maximum (capped at ``cap``) number of sibling nodes ``item`` derives."""
        bounds: dict[str, tuple[int, int]] = {k: (10**9, 0) for k in self.rules}

        def seq(items: tuple[Item, ...]) -> tuple[int, int]:
            lo = hi = 0
            for it in items:
                a, b = (1, 1) if isinstance(it, Elem) else bounds[it.symbol]
                lo, hi = lo + a, min(cap, hi + b)
            return lo, hi

        changed = True
        while changed:
            changed = False
            for key, alts in self.rules.items():
                pairs = [seq(alt) for alt in alts]
                new = (min(p[0] for p in pairs), max(p[1] for p in pairs)) if pairs else (0, 0)
                new = (min(new[0], bounds[key][0]), max(new[1], bounds[key][1]))
                if new != bounds[key]:
                    bounds[key] = new
                    changed = True
        return seq(item if isinstance(item, tuple) else (item,))

    def _find_lists(self) -> None:
        for key, alts in self.rules.items():
            if not key.endswith("n"):
                continue
            rec, single, empty = [], [], []
            for index, alt in enumerate(alts):
                if not alt:
                    empty.append(index)
                elif len(alt) >= 2 and alt[-1] == Ref(key) and Ref(key) not in alt[:-1]:
                    rec.append(index)
                elif Ref(key) not in alt:
                    single.append(index)
            if rec and len(rec) + len(single) + len(empty) == len(alts):
                self.lists[key] = ListShape(tuple(rec), tuple(single), tuple(empty))

    def to_dict(self) -> dict[str, Any]:
        return dict(self.source)


def _terminal(name: str, key: str, value: Any, reg: nodes.NodeRegistry) -> Terminal:
    if not isinstance(value, list) or not value or not isinstance(value[0], str) or len(value) > 2:
        raise GrammarError(
            f'{name}: terminal {key!r} must be ["NodeKind"] or '
            f'["NodeKind", ["children_nodes"]], got {value!r}'
        )
    kind = reg.get(value[0]) or reg.by_symbol(value[0])
    if kind is None:
        raise GrammarError(
            f"{name}: terminal {key!r} names {value[0]!r}, which is not a node "
            f"kind; registered kinds: {', '.join(reg.names())}"
        )
    composite = len(value) == 2
    if composite and value[1] != ["children_nodes"]:
        raise GrammarError(
            f"{name}: terminal {key!r}: the second element must be "
            f'["children_nodes"], got {value[1]!r}'
        )
    if composite and kind.is_leaf:
        raise GrammarError(
            f"{name}: terminal {key!r}: {kind.name} is a leaf kind and cannot have children_nodes"
        )
    if not composite and not kind.is_leaf:
        raise GrammarError(
            f"{name}: terminal {key!r}: {kind.name} is a composite kind; write "
            f'[{kind.name!r}, ["children_nodes"]]'
        )
    return Terminal(key, kind.name, composite)


def _items(
    name: str,
    rule: str,
    index: int,
    option: list[Any],
    source: dict[str, Any],
    terminals: dict[str, Terminal],
) -> tuple[Item, ...]:
    where = f"{name}: rule {rule!r} option {index}"
    out: list[Item] = []
    i = 0
    while i < len(option):
        sym = option[i]
        if isinstance(sym, list):
            raise GrammarError(
                f"{where}: a children list must follow a composite terminal, "
                f"found {sym!r} after {option[i - 1] if i else 'nothing'!r}"
            )
        if not isinstance(sym, str):
            raise GrammarError(f"{where}: symbols are strings, got {sym!r}")
        if sym not in source:
            raise GrammarError(f"{where}: symbol {sym!r} is not defined")
        if sym in terminals:
            term = terminals[sym]
            has_children = i + 1 < len(option) and isinstance(option[i + 1], list)
            if term.composite and not has_children:
                raise GrammarError(
                    f"{where}: terminal {sym!r} ({term.kind}) needs a children "
                    'list after it, e.g. ["sel", ["SEQn"]]'
                )
            if not term.composite and has_children:
                raise GrammarError(
                    f"{where}: terminal {sym!r} ({term.kind}) is a leaf and takes no children list"
                )
            if has_children:
                children = _items(name, rule, index, option[i + 1], source, terminals)
                out.append(Elem(sym, term.kind, children))
                i += 2
                continue
            out.append(Elem(sym, term.kind))
        else:
            out.append(Ref(sym))
        i += 1
    return tuple(out)


def load_grammar(
    spec: str | Path | Mapping[str, Any] | Grammar | None = None,
    *,
    registry: nodes.NodeRegistry | None = None,
) -> Grammar:
    """A grammar from a JSON file, a ``package.module:attr`` dict, a dict, or the default."""
    if isinstance(spec, Grammar):
        return spec
    if spec is None:
        import grammars

        spec = grammars.path()
    if isinstance(spec, Mapping):
        return Grammar.from_dict(spec, registry=registry)
    text = str(spec)
    path = Path(text)
    if path.suffix == ".json" or path.is_file():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise GrammarError(f"grammar file {text!r} does not exist") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise GrammarError(f"grammar file {text!r} is not valid JSON: {exc}") from None
        return Grammar.from_dict(data, name=path.stem, registry=registry)
    module_name, sep, attr = text.partition(":")
    if not sep:
        raise GrammarError(f"grammar must be a .json file or package.module:attr, got {text!r}")
    try:
        module = importlib.import_module(module_name)
        data = getattr(module, attr)
    except (ImportError, AttributeError) as exc:
        raise GrammarError(f"cannot load grammar {text!r}: {exc}") from None
    if isinstance(data, Grammar):
        return data
    return Grammar.from_dict(data, name=attr, registry=registry)


def default_grammar() -> Grammar:
    """The paper's grammar (``grammars/default.json``), loaded once."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_grammar(None)
    return _DEFAULT


_DEFAULT: Grammar | None = None
