"""Sampling trees from a grammar by the paper's genotype method.

A genotype is a list of integers (codons) ``N_i`` in ``[0, codon_max]`` (the paper: 9). Each
time the derivation meets a rule with ``O`` options it takes the next codon and picks option
``N_i mod O``. Codons are drawn from a seeded :class:`numpy.random.Generator` as the derivation
needs them, so a long tree never wraps around a short genotype (which made the reference's
trees periodic); the codons used are returned with the tree so a sample can be replayed.

Per-rule parameters (:class:`GenotypeParams`), for every rule as the paper describes them:

* ``list_max`` (list rules ``Xn``): at most this many items in the list;
* ``list_always`` (list rules): exactly this many items;
* ``only``: always the option at this index;
* ``exclude``: never the options at these indices;
* ``parent``: ``{"SYMBOL": index}`` — when the immediate parent (the enclosing node's terminal,
  e.g. ``"sel"``, or the rule whose option holds the reference, e.g. ``"SEL"``) is ``SYMBOL``,
  the option at ``index``.

Trees come with placeholder leaves (``...``, for Method B) or populated with random primitives
of the right node type (Method A). For an agent that lacks a leaf kind the grammar uses, only
the options the agent can complete are drawn from (:func:`minions.core.analysis.analyze`, the same
analysis the compiler writes its grammar from), so the derivation never stops half-way.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import analyze
from .errors import ConfigError
from .grammar import Elem, Grammar, Item, Ref, default_grammar
from .primitives import PrimitiveSet, primitives_of
from .tree import DEFAULT_LIMITS, Node

PLACEHOLDER = "..."
_RULE_KEYS = {"list_max", "list_always", "only", "exclude", "parent"}


@dataclass(frozen=True)
class RuleParams:
    list_max: int | None = None
    list_always: int | None = None
    only: int | None = None
    exclude: tuple[int, ...] = ()
    parent: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class GenotypeParams:
    """How the genotype sampler derives trees: per-rule constraints plus global bounds (not to
    be confused with :class:`~minions.generation.backends.base.DecodingParams`, how an LLM picks
    tokens)."""

    rules: Mapping[str, RuleParams] = field(default_factory=dict)
    codon_max: int = 9
    max_nodes: int = 60
    max_depth: int = 12
    max_attempts: int = 200

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GenotypeParams:
        """From ``{"rules": {"SEQn": {"list_max": 3}}, "codon_max": 9, ...}``.

        A flat ``{"SEQn": {"list_max": 3}}`` (rule names at the top) is accepted too.
        """
        if not isinstance(data, Mapping):
            raise ConfigError("sampling parameters must be a JSON object")
        known = {"rules", "codon_max", "max_nodes", "max_depth", "max_attempts"}
        if "rules" in data or not data or set(data) <= known:
            extra = set(data) - known
            if extra:
                raise ConfigError(
                    f"unknown sampling parameter(s): {', '.join(sorted(extra))};"
                    f" allowed: {', '.join(sorted(known))}"
                )
            rules_raw = data.get("rules", {})
            glob = {k: data[k] for k in known - {"rules"} if k in data}
        else:
            rules_raw, glob = data, {}
        if not isinstance(rules_raw, Mapping):
            raise ConfigError("'rules' must map rule names to parameter objects")
        rules = {}
        for rule, params in rules_raw.items():
            if not isinstance(params, Mapping):
                raise ConfigError(f"parameters of rule {rule!r} must be an object")
            unknown = set(params) - _RULE_KEYS
            if unknown:
                raise ConfigError(
                    f"rule {rule!r}: unknown parameter(s) "
                    f"{', '.join(sorted(unknown))}; allowed: "
                    f"{', '.join(sorted(_RULE_KEYS))}"
                )
            rules[str(rule)] = RuleParams(
                list_max=_int(rule, "list_max", params.get("list_max"), 1),
                list_always=_int(rule, "list_always", params.get("list_always"), 0),
                only=_int(rule, "only", params.get("only"), 0),
                exclude=tuple(
                    _int(rule, "exclude", v, 0) or 0
                    for v in _as_list(rule, params.get("exclude", []))
                ),
                parent=_parent(rule, params.get("parent", {})),
            )
        for key in ("codon_max", "max_nodes", "max_depth", "max_attempts"):
            if key in glob:
                glob[key] = _int("(global)", key, glob[key], 1)
        return cls(rules=rules, **glob)

    @classmethod
    def load(cls, path: str | Path) -> GenotypeParams:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read sampling parameters {str(path)!r}: {exc}") from None
        return cls.from_dict(data)


def _int(rule: str, key: str, value: Any, minimum: int) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"rule {rule!r}: {key} must be an integer >= {minimum}, got {value!r}")
    return value


def _as_list(rule: str, value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise ConfigError(f"rule {rule!r}: exclude must be a list of option indices")
    return value


def _parent(rule: str, value: Any) -> dict[str, int]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"rule {rule!r}: parent must map a parent symbol to an option index")
    return {str(k): _int(rule, f"parent[{k}]", v, 0) or 0 for k, v in value.items()}


@dataclass(frozen=True)
class Sample:
    """A sampled tree and the codons that derived it."""

    tree: Node
    genotype: tuple[int, ...]
    seed: int | None = None

    def to_dict(self, *, pretty: bool = False) -> dict[str, Any]:
        return {
            "tree": self.tree.to_xml(pretty=pretty),
            "genotype": list(self.genotype),
            "seed": self.seed,
            "nodes": self.tree.size,
            "depth": self.tree.depth,
        }


class _TooBig(Exception):
    pass


class Sampler:
    """Derives random trees from a grammar; one instance per grammar, params and agent."""

    def __init__(
        self,
        grammar: Grammar | None = None,
        params: GenotypeParams | None = None,
        primitives: PrimitiveSet | type | object | None = None,
    ) -> None:
        self.grammar = grammar or default_grammar()
        self.params = params or GenotypeParams()
        self.primitives = None if primitives is None else primitives_of(primitives)
        self.analysis = analyze(self.grammar, self.primitives)
        self.analysis.check()
        self._options = {rule: self.analysis.options(rule) for rule in self.analysis.productive}
        self._check_params()

    def _check_params(self) -> None:
        g = self.grammar
        if self.params.max_depth > DEFAULT_LIMITS.max_depth:
            raise ConfigError(
                f"max_depth {self.params.max_depth} exceeds the parse limit of "
                f"{DEFAULT_LIMITS.max_depth} levels: deeper trees could not be read back"
            )
        for rule, rp in self.params.rules.items():
            if rule in g.terminals:
                raise ConfigError(f"rule {rule!r} is a terminal; it has no options to choose")
            if rule not in g.rules:
                raise ConfigError(
                    f"rule {rule!r} is not in grammar {g.name}; rules: {', '.join(g.rules)}"
                )
            n = len(g.rules[rule])
            for label, idx in [
                ("only", rp.only),
                *[("exclude", e) for e in rp.exclude],
                *[(f"parent[{k}]", v) for k, v in rp.parent.items()],
            ]:
                if idx is not None and idx >= n:
                    raise ConfigError(
                        f"rule {rule!r}: {label} option {idx} is out of range "
                        f"(the rule has {n} options)"
                    )
            for parent in rp.parent:
                if parent not in g.source:
                    raise ConfigError(f"rule {rule!r}: parent {parent!r} is not a grammar symbol")
            if len(rp.exclude) >= n and rp.only is None:
                raise ConfigError(f"rule {rule!r}: exclude removes every option")
            usable = self._options.get(rule, ())
            if rp.only is not None and rp.only not in usable:
                raise ConfigError(
                    f"rule {rule!r}: only option {rp.only} needs a leaf kind "
                    f"{self.analysis.owner} has no primitive for "
                    f"({', '.join(self.analysis.missing_kinds)})"
                )
            if rp.list_max is not None or rp.list_always is not None:
                shape = g.lists.get(rule)
                if shape is None:
                    raise ConfigError(
                        f"rule {rule!r}: list_max / list_always apply to list "
                        "rules (Xn with options [X, Xn] and [X])"
                    )
                if rp.list_always == 0 and not shape.empty:
                    raise ConfigError(f"rule {rule!r}: list_always 0 needs an empty option")
                if rp.list_always is not None and rp.list_always > self.params.max_nodes:
                    raise ConfigError(f"rule {rule!r}: list_always exceeds max_nodes")

    def sample(
        self, rng: np.random.Generator | int | None = None, *, placeholders: bool | None = None
    ) -> Sample:
        """One tree. ``placeholders`` defaults to True when the sampler has no primitives."""
        seed = rng if isinstance(rng, int) else None
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        fill = placeholders if placeholders is not None else self.primitives is None
        if not fill and self.primitives is None:
            raise ConfigError("populating leaves needs an agent's primitives")
        for _ in range(self.params.max_attempts):
            codons: list[int] = []
            try:
                nodes = self._expand_seq(
                    (self.grammar.start_item,), gen, codons, None, None, 0, [0]
                )
            except _TooBig:
                continue
            tree = nodes[0]
            if not fill:
                tree = self._populate(tree, gen)
            return Sample(tree, tuple(codons), seed)
        raise ConfigError(
            f"no tree within max_nodes={self.params.max_nodes} and max_depth="
            f"{self.params.max_depth} after {self.params.max_attempts} attempts; "
            "raise the bounds or constrain the lists"
        )

    def sample_many(
        self, n: int, seed: int | None = 0, *, placeholders: bool | None = None
    ) -> list[Sample]:
        """``n`` trees; each records its own seed, so ``sample(that_seed)`` replays it."""
        seeds = np.random.default_rng(seed).integers(0, 2**63 - 1, size=n)
        return [self.sample(int(s), placeholders=placeholders) for s in seeds]

    # -- derivation ------------------------------------------------------------------------

    def _choose(
        self,
        rule: str,
        gen: np.random.Generator,
        codons: list[int],
        parents: tuple[str | None, str | None],
        count: int,
    ) -> int:
        alts = self.grammar.rules[rule]
        rp = self.params.rules.get(rule)
        options = list(range(len(alts)))
        shape = self.grammar.lists.get(rule)
        if rp is not None:
            forced = None
            for parent in parents:
                if parent is not None and parent in rp.parent:
                    forced = rp.parent[parent]
                    break
            if forced is None:
                forced = rp.only
            if forced is not None:
                options = [forced]
            else:
                options = [o for o in options if o not in rp.exclude]
            if shape is not None and rp.list_always is not None:
                want = rp.list_always
                if want == 0:
                    options = list(shape.empty)
                elif count + 1 < want:
                    options = list(shape.recursive)
                else:
                    options = list(shape.single)
            elif shape is not None and rp.list_max is not None and count + 1 >= rp.list_max:
                options = [o for o in options if o not in shape.recursive] or list(shape.single)
        usable = self._options.get(rule, ())
        if len(usable) < len(alts):
            options = [o for o in options if o in usable]
            if not options:
                raise ConfigError(
                    f"rule {rule!r}: the sampling parameters leave only options that need a "
                    f"leaf kind {self.analysis.owner} has no primitive for "
                    f"({', '.join(self.analysis.missing_kinds)})"
                )
        codon = int(gen.integers(0, self.params.codon_max + 1))
        codons.append(codon)
        return options[codon % len(options)]

    def _expand_seq(
        self,
        seq: tuple[Item, ...],
        gen: np.random.Generator,
        codons: list[int],
        elem_parent: str | None,
        rule_parent: str | None,
        depth: int,
        budget: list[int],
    ) -> list[Node]:
        out: list[Node] = []
        for item in seq:
            out.extend(self._expand(item, gen, codons, elem_parent, rule_parent, depth, budget, 0))
        return out

    def _expand(
        self,
        item: Item,
        gen: np.random.Generator,
        codons: list[int],
        elem_parent: str | None,
        rule_parent: str | None,
        depth: int,
        budget: list[int],
        count: int,
    ) -> list[Node]:
        if isinstance(item, Elem):
            budget[0] += 1
            if budget[0] > self.params.max_nodes or depth >= self.params.max_depth:
                raise _TooBig
            if item.children is None:
                return [Node(item.kind, (), PLACEHOLDER)]
            children = self._expand_seq(
                item.children, gen, codons, item.terminal, rule_parent, depth + 1, budget
            )
            return [Node(item.kind, tuple(children))]
        assert isinstance(item, Ref)
        rule = item.symbol
        choice = self._choose(rule, gen, codons, (elem_parent, rule_parent), count)
        alt = self.grammar.rules[rule][choice]
        out: list[Node] = []
        shape = self.grammar.lists.get(rule)
        for sub in alt:
            if shape is not None and sub == Ref(rule):
                out.extend(
                    self._expand(sub, gen, codons, elem_parent, rule, depth, budget, count + 1)
                )
            else:
                out.extend(self._expand(sub, gen, codons, elem_parent, rule, depth, budget, 0))
        return out

    def _populate(self, tree: Node, gen: np.random.Generator) -> Node:
        assert self.primitives is not None
        if not tree.children and self.grammar.registry[tree.kind].is_leaf:
            names = self.primitives.names(tree.kind)
            if not names:
                raise ConfigError(
                    f"{self.primitives.owner} has no {tree.kind} primitive, but "
                    "the sampled tree needs one"
                )
            return tree.with_text(names[int(gen.integers(len(names)))])
        return tree.with_children(tuple(self._populate(c, gen) for c in tree.children))


def sample_trees(
    n: int,
    *,
    seed: int | None = 0,
    grammar: Grammar | None = None,
    params: GenotypeParams | None = None,
    primitives: PrimitiveSet | type | object | None = None,
    placeholders: bool | None = None,
) -> list[Sample]:
    """``n`` sampled trees (see :class:`Sampler`)."""
    return Sampler(grammar, params, primitives).sample_many(n, seed, placeholders=placeholders)
