"""Property tests: the sampler, the validator and the compiled grammars agree.

For the paper's grammar and several parameter presets, 2,000 sampled trees each validate,
round-trip through XML and are accepted by the compiled GBNF (xgrammar's engine) and Lark
(llguidance) grammars, pretty and compact; mutated trees are judged the same way by all three.
The same holds for a recursive grammar (any node inside a Selector, a Sequence or an Inverter,
to any depth) and for a second agent that lacks a leaf kind the grammars use (no StateAction).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from minions.core.compile import compile_grammar
from minions.core.grammar import Grammar, default_grammar
from minions.core.primitives import primitives_of
from minions.core.sampling import GenotypeParams, Sampler
from minions.core.tree import Node, parse_xml, to_xml
from minions.core.validate import Validator
from tests.conftest import Rover, Scout, recursive_grammar

PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "short-lists": {"SEQn": {"list_max": 2}, "Pn": {"list_max": 2}},
    "exact-lists": {"SEQn": {"list_always": 3}, "Pn": {"list_always": 1}},
    "selector-root": {"B": {"only": 0}, "SEL": {"only": 0}, "As": {"parent": {"sel": 1}}},
    "no-pairs": {"A": {"exclude": [0]}, "SEQ": {"only": 1}},
    "long": {"SEQn": {"list_always": 6}, "Pn": {"list_max": 4}},
}
N = 2000
Accepts = Callable[[str, str], bool]


@pytest.fixture(scope="module")
def compiled() -> tuple[str, str]:
    grammar = default_grammar()
    return (
        compile_grammar(grammar, Rover, format="gbnf").text,
        compile_grammar(grammar, Rover, format="lark").text,
    )


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_sampled_trees_validate_round_trip_and_compile(
    preset: str, compiled: tuple[str, str], gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    sampler = Sampler(params=GenotypeParams.from_dict(PRESETS[preset]), primitives=Rover)
    validator = Validator(primitives=Rover)
    samples = sampler.sample_many(N, seed=7)
    texts: set[str] = set()
    for sample in samples:
        tree = sample.tree
        report = validator.validate(tree)
        assert report.valid, (to_xml(tree), report.summary())
        for pretty in (True, False):
            text = to_xml(tree, pretty=pretty)
            assert parse_xml(text) == tree
            texts.add(text)
    gbnf, lark = compiled
    for text in texts:
        assert gbnf_accepts(gbnf, text), text
        assert lark_accepts(lark, text), text


def test_placeholder_trees_validate_structurally() -> None:
    validator = Validator()
    for sample in Sampler().sample_many(N, seed=3, placeholders=True):
        assert validator.validate(sample.tree).valid
        assert all(leaf.text == "..." for leaf in sample.tree.leaves())


def _leaves(tree: Node, path: tuple[int, ...] = ()) -> list[tuple[int, ...]]:
    if not tree.children:
        return [path]
    return [p for i, c in enumerate(tree.children) for p in _leaves(c, (*path, i))]


def _composites(tree: Node, path: tuple[int, ...] = ()) -> list[tuple[int, ...]]:
    if not tree.children:
        return []
    return [path] + [p for i, c in enumerate(tree.children) for p in _composites(c, (*path, i))]


def _get(tree: Node, path: tuple[int, ...]) -> Node:
    for i in path:
        tree = tree.children[i]
    return tree


def _replace(tree: Node, path: tuple[int, ...], new: Node) -> Node:
    if not path:
        return new
    kids = list(tree.children)
    kids[path[0]] = _replace(kids[path[0]], path[1:], new)
    return tree.with_children(tuple(kids))


def _wrong_type(tree: Node, rng: np.random.Generator, agent: type = Rover) -> Node:
    prims = primitives_of(agent)
    paths = _leaves(tree)
    path = paths[int(rng.integers(len(paths)))]
    leaf = _get(tree, path)
    wrong = [p.name for p in prims if p.node_type != leaf.kind]
    return _replace(tree, path, leaf.with_text(wrong[int(rng.integers(len(wrong)))]))


def _forbidden_kind(tree: Node, rng: np.random.Generator) -> Node:
    # the paper's grammar never puts a Selector inside a Sequence
    seqs = [p for p in _composites(tree) if _get(tree, p).kind == "Sequence"]
    path = seqs[int(rng.integers(len(seqs)))]
    seq = _get(tree, path)
    inner = Node.composite(
        "Selector", Node.composite("Sequence", Node.leaf("StateAction", "wander"))
    )
    return _replace(tree, path, seq.with_children((inner, *seq.children)))


def _extra_root_child(tree: Node, rng: np.random.Generator) -> Node:
    return tree.with_children((*tree.children, tree.children[0]))


def _hallucinated(tree: Node, rng: np.random.Generator) -> Node:
    paths = _leaves(tree)
    path = paths[int(rng.integers(len(paths)))]
    return _replace(tree, path, _get(tree, path).with_text("self_destruct"))


MUTATIONS = {
    "wrong-type": _wrong_type,
    "forbidden-kind": _forbidden_kind,
    "extra-child": _extra_root_child,
    "hallucinated": _hallucinated,
}


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
def test_mutated_trees_are_rejected_by_all(
    mutation: str, compiled: tuple[str, str], gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    rng = np.random.default_rng(11)
    validator = Validator(primitives=Rover)
    gbnf, lark = compiled
    for preset in sorted(PRESETS):
        sampler = Sampler(params=GenotypeParams.from_dict(PRESETS[preset]), primitives=Rover)
        for sample in sampler.sample_many(60, seed=5):
            bad = MUTATIONS[mutation](sample.tree, rng)
            assert not validator.validate(bad).valid
            for pretty in (True, False):
                text = to_xml(bad, pretty=pretty)
                assert not gbnf_accepts(gbnf, text), text
                assert not lark_accepts(lark, text), text


KINDS = ["Selector", "Sequence", "Condition", "ActuatorAction", "StateAction"]


def _random_mutation(tree: Node, rng: np.random.Generator, kinds: list[str] | None = None) -> Node:
    kinds = kinds or KINDS
    nodes = _leaves(tree) + _composites(tree)[1:]
    path = nodes[int(rng.integers(len(nodes)))]
    node = _get(tree, path)
    op = int(rng.integers(4))
    if op == 0:  # change the kind, keep the content
        return _replace(
            tree, path, Node(kinds[int(rng.integers(len(kinds)))], node.children, node.text)
        )
    parent_path = path[:-1]
    parent = _get(tree, parent_path)
    kids = list(parent.children)
    if op == 1:  # delete
        del kids[path[-1]]
    elif op == 2:  # duplicate
        kids.insert(path[-1], node)
    else:  # swap with a sibling
        j = int(rng.integers(len(kids)))
        kids[path[-1]], kids[j] = kids[j], kids[path[-1]]
    return _replace(tree, parent_path, parent.with_children(tuple(kids)))


def test_random_mutations_get_the_same_verdict_everywhere(
    compiled: tuple[str, str], gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    rng = np.random.default_rng(2)
    validator = Validator(primitives=Rover)
    gbnf, lark = compiled
    verdicts = {True: 0, False: 0}
    for sample in Sampler(primitives=Rover).sample_many(600, seed=9):
        tree = _random_mutation(sample.tree, rng)
        text = to_xml(tree, pretty=bool(rng.integers(2)))
        valid = validator.validate(text).valid
        verdicts[valid] += 1
        assert gbnf_accepts(gbnf, text) == valid, text
        assert lark_accepts(lark, text) == valid, text
    assert verdicts[True] > 20 and verdicts[False] > 20  # both sides were exercised


def test_compiled_grammar_closes_after_the_root(
    compiled: tuple[str, str], gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    tree = Sampler(primitives=Rover).sample(0).tree
    text = to_xml(tree, pretty=False)
    gbnf, lark = compiled
    for suffix in (" ", "\n", "x", "<BehaviorTree>"):
        assert not gbnf_accepts(gbnf, text + suffix)
        assert not lark_accepts(lark, text + suffix)
    assert not gbnf_accepts(gbnf, text[:-1])
    assert not lark_accepts(lark, text[:-1])


# -- a recursive grammar and a second agent ---------------------------------------------------

GRAMMARS: dict[str, Callable[[], Grammar]] = {
    "paper": default_grammar,
    "recursive": recursive_grammar,
}
CASES = [("paper", Scout), ("recursive", Rover), ("recursive", Scout)]
CASE_IDS = [f"{g}-{a.__name__}" for g, a in CASES]
M = 400


@pytest.fixture(scope="module")
def cases() -> dict[tuple[str, type], tuple[Grammar, str, str]]:
    out = {}
    for name, agent in CASES:
        grammar = GRAMMARS[name]()
        out[name, agent] = (
            grammar,
            compile_grammar(grammar, agent, format="gbnf").text,
            compile_grammar(grammar, agent, format="lark").text,
        )
    return out


@pytest.mark.parametrize(("grammar_name", "agent"), CASES, ids=CASE_IDS)
def test_other_grammars_and_agents_agree_on_sampled_trees(
    grammar_name: str,
    agent: type,
    cases: dict[tuple[str, type], tuple[Grammar, str, str]],
    gbnf_accepts: Accepts,
    lark_accepts: Accepts,
) -> None:
    grammar, gbnf, lark = cases[grammar_name, agent]
    validator = Validator(grammar, agent)
    depths = []
    for sample in Sampler(grammar, primitives=agent).sample_many(M, seed=13):
        tree = sample.tree
        depths.append(tree.depth)
        assert validator.validate(tree).valid, to_xml(tree)
        for pretty in (True, False):
            text = to_xml(tree, pretty=pretty)
            assert parse_xml(text) == tree
            assert gbnf_accepts(gbnf, text), text
            assert lark_accepts(lark, text), text
    if grammar_name == "recursive":
        assert max(depths) >= 10  # deeper than any bound a finite depth would give


def _two_child_inverter(tree: Node, rng: np.random.Generator, agent: type) -> Node:
    # the recursive grammar's Inverter holds exactly one node
    leaf = Node.leaf("Condition", primitives_of(agent).names("Condition")[0])
    return tree.with_children((Node.composite("Inverter", tree.children[0], leaf),))


def _missing_kind(tree: Node, rng: np.random.Generator, agent: type) -> Node:
    # a StateAction for an agent that has none, with a name another agent has
    extra = Node.leaf("StateAction", "wander")
    return tree.with_children((Node.composite("Sequence", extra, tree.children[0]),))


OTHER_MUTATIONS: dict[str, Callable[[Node, np.random.Generator, type], Node]] = {
    "wrong-type": _wrong_type,
    "extra-child": lambda tree, rng, agent: _extra_root_child(tree, rng),
    "hallucinated": lambda tree, rng, agent: _hallucinated(tree, rng),
    "two-child-inverter": _two_child_inverter,
    "missing-kind": _missing_kind,
}


MUTATION_CASES = [
    (g, a, m)
    for g, a in CASES
    for m in sorted(OTHER_MUTATIONS)
    if m != "missing-kind" or a is Scout  # only Scout lacks a leaf kind
]


@pytest.mark.parametrize(
    ("grammar_name", "agent", "mutation"),
    MUTATION_CASES,
    ids=[f"{g}-{a.__name__}-{m}" for g, a, m in MUTATION_CASES],
)
def test_other_grammars_and_agents_reject_mutations(
    grammar_name: str,
    agent: type,
    mutation: str,
    cases: dict[tuple[str, type], tuple[Grammar, str, str]],
    gbnf_accepts: Accepts,
    lark_accepts: Accepts,
) -> None:
    grammar, gbnf, lark = cases[grammar_name, agent]
    validator = Validator(grammar, agent)
    rng = np.random.default_rng(17)
    for sample in Sampler(grammar, primitives=agent).sample_many(40, seed=19):
        bad = OTHER_MUTATIONS[mutation](sample.tree, rng, agent)
        assert not validator.validate(bad).valid, to_xml(bad)
        for pretty in (True, False):
            text = to_xml(bad, pretty=pretty)
            assert not gbnf_accepts(gbnf, text), text
            assert not lark_accepts(lark, text), text


@pytest.mark.parametrize(("grammar_name", "agent"), CASES, ids=CASE_IDS)
def test_other_grammars_and_agents_judge_random_mutations_alike(
    grammar_name: str,
    agent: type,
    cases: dict[tuple[str, type], tuple[Grammar, str, str]],
    gbnf_accepts: Accepts,
    lark_accepts: Accepts,
) -> None:
    grammar, gbnf, lark = cases[grammar_name, agent]
    validator = Validator(grammar, agent)
    rng = np.random.default_rng(23)
    verdicts = {True: 0, False: 0}
    for sample in Sampler(grammar, primitives=agent).sample_many(300, seed=29):
        tree = _random_mutation(sample.tree, rng, [*KINDS, "Inverter"])
        text = to_xml(tree, pretty=bool(rng.integers(2)))
        valid = validator.validate(text).valid
        verdicts[valid] += 1
        assert gbnf_accepts(gbnf, text) == valid, text
        assert lark_accepts(lark, text) == valid, text
    assert verdicts[True] > 10 and verdicts[False] > 10  # both sides were exercised
