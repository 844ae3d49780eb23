"""What a grammar can derive for one agent: the productive options, the depth, the tags.

A grammar names node kinds; an agent fills leaves with its primitives. An option of a rule that
needs a leaf kind the agent has no primitive for can never be part of a tree the validator
accepts for that agent, and neither can an option that needs a rule all of whose options are
such. :func:`analyze` computes, once per grammar and set of leaf kinds, which rules and options
remain (the *productive* ones), and everything derived from them:

* the sampler picks only among productive options (so it never stops half-way through a tree);
* the compiler writes only productive options into the GBNF / Lark grammar;
* the generator tells the decoder which tags open nesting, which are leaves and which leaves
  can close a composite, for this agent.

:meth:`GrammarAnalysis.max_depth` is the depth of the deepest tree, or ``None`` when a rule can
reach itself through a node's children (a recursive grammar: an Inverter holding any node,
Selectors nested in Selectors), where trees of any depth exist.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from .errors import GrammarError
from .grammar import Elem, Grammar, Item, Ref
from .primitives import PrimitiveSet


@dataclass(frozen=True)
class GrammarAnalysis:
    """The part of ``grammar`` that trees for an agent with ``leaf_kinds`` can use."""

    grammar: Grammar
    leaf_kinds: frozenset[str]
    """Leaf kinds the agent can fill (has at least one primitive of)."""
    productive: frozenset[str]
    """Non-terminals that derive at least one sequence of fillable nodes."""
    owner: str = "the agent"

    # -- productive options ----------------------------------------------------------------

    def seq_ok(self, seq: tuple[Item, ...]) -> bool:
        """Whether every item of ``seq`` can be derived for this agent."""
        return _seq_ok(seq, self.productive, self.leaf_kinds)

    def options(self, rule: str) -> tuple[int, ...]:
        """Indices of the options of ``rule`` that the agent can complete."""
        return tuple(i for i, alt in enumerate(self.grammar.rules[rule]) if self.seq_ok(alt))

    def alternatives(self, rule: str) -> tuple[tuple[Item, ...], ...]:
        """The productive options of ``rule`` themselves."""
        alts = self.grammar.rules[rule]
        return tuple(alts[i] for i in self.options(rule))

    @property
    def complete(self) -> bool:
        """Whether the agent can write every option of every rule."""
        return all(len(self.options(r)) == len(alts) for r, alts in self.grammar.rules.items())

    @property
    def missing_kinds(self) -> tuple[str, ...]:
        """Leaf kinds the grammar uses that the agent has no primitive for."""
        return tuple(k for k in self.grammar.leaf_kinds() if k not in self.leaf_kinds)

    def check(self) -> None:
        """Raise :class:`GrammarError` when the agent cannot write any tree of the grammar."""
        if not self.seq_ok((self.grammar.start_item,)):
            raise GrammarError(
                f"{self.grammar.name}: no tree of this grammar can be written with the "
                f"primitives of {self.owner} (it has none of the leaf kinds some node needs: "
                f"{', '.join(self.missing_kinds)})"
            )

    # -- what the productive part contains -------------------------------------------------

    def elems(self) -> Iterator[Elem]:
        """Every node item reachable from the start through productive options."""
        seen_rules: set[str] = set()
        seen: set[Elem] = set()
        stack: list[tuple[Item, ...]] = [(self.grammar.start_item,)]
        while stack:
            for item in stack.pop():
                if isinstance(item, Ref):
                    if item.symbol not in seen_rules:
                        seen_rules.add(item.symbol)
                        stack.extend(self.alternatives(item.symbol))
                elif item not in seen:
                    seen.add(item)
                    yield item
                    if item.children is not None:
                        stack.append(item.children)

    def kinds(self) -> tuple[str, ...]:
        """Node kinds the agent's trees can contain, sorted."""
        return tuple(sorted({e.kind for e in self.elems()}))

    def leaf_tags(self) -> tuple[str, ...]:
        return tuple(sorted({e.kind for e in self.elems() if e.children is None}))

    def root_kinds(self) -> tuple[str, ...]:
        """Kinds of the root node (``BehaviorTree`` in the paper's grammar)."""
        heads = self._heads((self.grammar.start_item,))
        return tuple(sorted({e.kind for e in heads if e is not None}))

    def nesting_tags(self) -> tuple[str, ...]:
        """Composite kinds below the root: the tags that open nested structure."""
        roots = set(self.root_kinds())
        return tuple(sorted({e.kind for e in self.elems() if e.children is not None} - roots))

    def closing_leaf_tags(self) -> tuple[str, ...]:
        """Leaf kinds that can be the last child of a composite (actions, in the paper's)."""
        rules = self._reachable_rules()
        nullable: set[str] = set()
        last: dict[str, set[Elem]] = {rule: set() for rule in rules}

        def seq_last(items: tuple[Item, ...]) -> tuple[set[Elem], bool]:
            found: set[Elem] = set()
            for it in reversed(items):
                if isinstance(it, Elem):
                    return found | {it}, False
                found |= last[it.symbol]
                if it.symbol not in nullable:
                    return found, False
            return found, True

        changed = True
        while changed:  # grows monotonically within finite sets, so it ends
            changed = False
            for rule in rules:
                for alt in self.alternatives(rule):
                    found, empty = seq_last(alt)
                    if not found <= last[rule] or (empty and rule not in nullable):
                        last[rule] |= found
                        nullable.update([rule] if empty else [])
                        changed = True
        kinds = {
            e.kind
            for elem in self.elems()
            if elem.children is not None
            for e in seq_last(elem.children)[0]
            if e.children is None
        }
        return tuple(sorted(kinds))

    def _heads(self, config: tuple[Item, ...]) -> set[Elem | None]:
        """The nodes that can come first in ``config`` over productive options (``None`` among
        them when it can be empty); ends since the grammar has no left recursion."""
        out: set[Elem | None] = set()
        seen: set[tuple[Item, ...]] = set()
        stack = [config]
        while stack:
            cfg = stack.pop()
            if cfg in seen:
                continue
            seen.add(cfg)
            if not cfg:
                out.add(None)
            elif isinstance(cfg[0], Ref):
                stack.extend(alt + cfg[1:] for alt in self.alternatives(cfg[0].symbol))
            else:
                out.add(cfg[0])
        return out

    # -- depth -----------------------------------------------------------------------------

    def max_depth(self) -> int | None:
        """Depth of the deepest tree (the root counts 1), or ``None`` when unbounded.

        Depth grows only inside a node's children, so a list rule calling itself at the same
        level (``SEQn -> SEQ SEQn``) adds nothing, while a rule that reaches itself through a
        node (``NODE -> inv [NODE]``) derives trees of every depth. The longest-path values are
        relaxed to a fixed point over the rules reachable through productive options: without
        a cycle through a node they settle within one round per rule; still growing after
        that means such a cycle exists.
        """
        rules = self._reachable_rules()
        depth = dict.fromkeys(rules, 0)

        def seq(items: tuple[Item, ...]) -> int:
            return max((item(i) for i in items), default=0)

        def item(it: Item) -> int:
            if isinstance(it, Ref):
                return depth[it.symbol]
            return 1 if it.children is None else 1 + seq(it.children)

        for _ in range(len(rules) + 1):
            changed = False
            for rule in rules:
                best = max((seq(alt) for alt in self.alternatives(rule)), default=0)
                if best > depth[rule]:
                    depth[rule] = best
                    changed = True
            if not changed:
                return item(self.grammar.start_item)
        return None

    def _reachable_rules(self) -> list[str]:
        found: list[str] = []
        seen: set[str] = set()

        def refs(items: Iterable[Item]) -> Iterator[str]:
            for it in items:
                if isinstance(it, Ref):
                    yield it.symbol
                elif it.children is not None:
                    yield from refs(it.children)

        stack = list(refs((self.grammar.start_item,)))
        while stack:
            rule = stack.pop()
            if rule in seen:
                continue
            seen.add(rule)
            found.append(rule)
            for alt in self.alternatives(rule):
                stack.extend(refs(alt))
        return found


def _seq_ok(seq: tuple[Item, ...], ok: frozenset[str] | set[str], leaves: frozenset[str]) -> bool:
    for item in seq:
        if isinstance(item, Ref):
            if item.symbol not in ok:
                return False
        elif item.children is None:
            if item.kind not in leaves:
                return False
        elif not _seq_ok(item.children, ok, leaves):
            return False
    return True


def analyze(grammar: Grammar, primitives: PrimitiveSet | None = None) -> GrammarAnalysis:
    """The productive part of ``grammar`` for an agent (every leaf kind when ``None``)."""
    if primitives is None:
        leaves = frozenset(grammar.leaf_kinds())
        owner = "any agent"
    else:
        leaves = frozenset(k for k in grammar.leaf_kinds() if primitives.names(k))
        owner = primitives.owner
    cache = grammar._productive_cache
    productive = cache.get(leaves)
    if productive is None:
        ok: set[str] = set()
        changed = True
        while changed:
            changed = False
            for key, alts in grammar.rules.items():
                if key not in ok and any(_seq_ok(alt, ok, leaves) for alt in alts):
                    ok.add(key)
                    changed = True
        productive = cache[leaves] = frozenset(ok)
    return GrammarAnalysis(grammar, leaves, productive, owner)
