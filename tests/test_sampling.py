from __future__ import annotations

from typing import Any

import pytest

from minions.core.errors import ConfigError, GrammarError
from minions.core.grammar import Grammar
from minions.core.sampling import PLACEHOLDER, GenotypeParams, Sampler
from minions.core.tree import Node
from tests.conftest import Rover


def _sampler(params: dict[str, Any], placeholders: bool = False) -> Sampler:
    return Sampler(
        params=GenotypeParams.from_dict(params), primitives=None if placeholders else Rover
    )


def _sequences(tree: Node) -> list[Node]:
    return [n for n in tree.walk() if n.kind == "Sequence"]


def test_same_seed_same_trees_and_replay() -> None:
    a = _sampler({}).sample_many(50, seed=1)
    b = _sampler({}).sample_many(50, seed=1)
    assert [s.tree for s in a] == [s.tree for s in b]
    assert [s.tree for s in a] != [s.tree for s in _sampler({}).sample_many(50, seed=2)]
    for sample in a[:10]:
        assert sample.seed is not None
        assert _sampler({}).sample(sample.seed).tree == sample.tree


def test_genotype_is_drawn_as_needed_not_wrapped() -> None:
    # the reference wrapped a 10-codon genotype: a long list repeated the same few choices
    for sample in _sampler({"SEQn": {"list_always": 8}, "B": {"only": 0}}).sample_many(50, 3):
        assert len(sample.genotype) > 10
        assert all(0 <= c <= 9 for c in sample.genotype)
    trees = [
        s.tree for s in _sampler({"SEQn": {"list_always": 8}, "B": {"only": 0}}).sample_many(50, 3)
    ]
    distinct = [len({str(seq) for seq in _sequences(t)}) for t in trees]
    assert sum(d > 2 for d in distinct) > 40


def test_list_max_bounds_every_list() -> None:
    for sample in _sampler({"SEQn": {"list_max": 2}, "Pn": {"list_max": 1}}).sample_many(300):
        root = sample.tree.children[0]
        if root.kind == "Selector":
            assert sum(c.kind == "Sequence" for c in root.children) <= 2
        for seq in _sequences(sample.tree):
            assert sum(c.kind == "Condition" for c in seq.children) <= 1


def test_list_always_gives_exact_lengths() -> None:
    sampler = _sampler({"B": {"only": 0}, "SEQn": {"list_always": 3}, "Pn": {"list_always": 2}})
    for sample in sampler.sample_many(300):
        sel = sample.tree.children[0]
        assert sel.kind == "Selector"
        assert sum(c.kind == "Sequence" for c in sel.children) == 3
        for seq in _sequences(sample.tree):
            assert sum(c.kind == "Condition" for c in seq.children) == 2


def test_list_always_zero_uses_the_empty_option() -> None:
    for sample in _sampler({"Pn": {"list_always": 0}}).sample_many(200):
        assert all(n.kind != "Condition" for n in sample.tree.walk())


def test_only_and_exclude() -> None:
    for sample in _sampler({"B": {"only": 1}, "A": {"exclude": [0, 1]}}).sample_many(300):
        assert sample.tree.children[0].kind == "Sequence"
        seq = sample.tree.children[0]
        assert seq.children[-1].kind == "StateAction"  # A is always its option 2, ["sa"]


def test_parent_forces_an_option_by_the_immediate_parent() -> None:
    # As directly under the Selector is always a StateAction; As starting a Sequence is free
    sampler = _sampler({"B": {"only": 0}, "SEL": {"only": 0}, "As": {"parent": {"sel": 1}}})
    firsts = set()
    for sample in sampler.sample_many(400):
        sel = sample.tree.children[0]
        assert sel.children[-1].kind == "StateAction"
        firsts.update(seq.children[0].kind for seq in _sequences(sample.tree))
    assert "ActuatorAction" in firsts


def test_parent_by_rule_name() -> None:
    sampler = _sampler({"As": {"parent": {"SEQ": 0}}, "B": {"only": 1}, "SEQ": {"only": 1}})
    for sample in sampler.sample_many(200):
        assert sample.tree.children[0].children[0].kind == "ActuatorAction"


def test_placeholders_and_populated_leaves() -> None:
    for sample in _sampler({}, placeholders=True).sample_many(50):
        assert {leaf.text for leaf in sample.tree.leaves()} == {PLACEHOLDER}
    names = {
        "Condition": {"sees_rock", "battery_low", "at_dock"},
        "ActuatorAction": {"drill"},
        "StateAction": {"go_dock", "wander"},
    }
    for sample in _sampler({}).sample_many(200):
        for leaf in sample.tree.leaves():
            assert leaf.text in names[leaf.kind]


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"Nope": {"only": 0}}, "rule 'Nope' is not in grammar"),
        ({"p": {"only": 0}}, "is a terminal"),
        ({"B": {"only": 5}}, "only option 5 is out of range"),
        ({"A": {"exclude": [0, 1, 2]}}, "exclude removes every option"),
        ({"SEL": {"list_max": 2}}, "apply to list rules"),
        ({"SEQn": {"list_always": 0}}, "needs an empty option"),
        ({"As": {"parent": {"zzz": 0}}}, "parent 'zzz' is not a grammar symbol"),
        ({"As": {"parent": {"sel": 9}}}, "out of range"),
    ],
)
def test_bad_parameters_for_the_grammar(params: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        _sampler(params)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"SEQn": {"list_max": 0}}, "list_max must be an integer >= 1"),
        ({"SEQn": {"list_max": "3"}}, "list_max must be an integer"),
        ({"SEQn": {"list_max": True}}, "list_max must be an integer"),
        ({"SEQn": {"lst_max": 3}}, "unknown parameter"),
        ({"SEQn": 3}, "must be an object"),
        ({"A": {"exclude": 1}}, "exclude must be a list"),
        ({"As": {"parent": ["sel"]}}, "parent must map"),
        ({"rules": {}, "bogus": 1}, "unknown sampling parameter"),
        ({"rules": {}, "max_nodes": 0}, "max_nodes must be an integer >= 1"),
    ],
)
def test_bad_parameter_files(data: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GenotypeParams.from_dict(data)


def test_bounds_that_cannot_be_met_give_a_clear_error() -> None:
    sampler = Sampler(
        params=GenotypeParams.from_dict(
            {"rules": {"SEQn": {"list_always": 5}}, "max_nodes": 8, "max_attempts": 5}
        ),
        primitives=Rover,
    )
    with pytest.raises(ConfigError, match="no tree within max_nodes=8"):
        sampler.sample(0)


def test_populating_needs_primitives_of_each_kind() -> None:
    grammar = Grammar.from_dict(
        {"B": [["b", ["p"]]], "b": ["BehaviorTree", ["children_nodes"]], "p": ["StateAction"]}
    )

    class NoStates:
        def look(self) -> bool:
            """
            Node Type: Condition
            Description: looks.
            """
            return True

    with pytest.raises(GrammarError, match=r"primitives of NoStates .*: StateAction"):
        Sampler(grammar, primitives=NoStates)
