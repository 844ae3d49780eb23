"""The grammar analysis: productive options per agent, depth, and the tags the decoder needs."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from minions.core import nodes
from minions.core.analysis import analyze
from minions.core.compile import compile_grammar, whitespace_bound
from minions.core.errors import ConfigError, GrammarError
from minions.core.grammar import Grammar, default_grammar
from minions.core.primitives import primitives_of
from minions.core.sampling import GenotypeParams, Sampler
from minions.core.tree import Node, ParseLimits, to_xml
from minions.core.validate import Validator
from tests.conftest import RECURSIVE_RULES, Rover, Scout, recursive_grammar

Accepts = Callable[[str, str], bool]
ROOT = {"b": ["BehaviorTree", ["children_nodes"]], "sel": ["Selector", ["children_nodes"]]}


@pytest.mark.parametrize(
    ("rules", "depth"),
    [
        ({"B": [["b", ["p"]]], "b": ROOT["b"], "p": ["Condition"]}, 2),
        # a list calling itself on one level adds no depth
        ({"B": [["b", ["S"]]], "S": [["sel", ["Pn"]]], "Pn": [["p", "Pn"], ["p"]], **ROOT,
          "p": ["Condition"]}, 3),
        # a Selector inside a Selector: every depth
        ({"B": [["b", ["S"]]], "S": [["sel", ["S"]], ["sel", ["p"]]], **ROOT,
          "p": ["Condition"]}, None),
        # recursion through a rule between two nodes
        ({"B": [["b", ["S"]]], "S": [["sel", ["T"]], ["p"]], "T": [["S", "p"]], **ROOT,
          "p": ["Condition"]}, None),
    ],
)  # fmt: skip
def test_max_depth(rules: dict[str, list[object]], depth: int | None) -> None:
    assert analyze(Grammar.from_dict(rules)).max_depth() == depth


def test_max_depth_of_the_papers_grammar_and_a_recursive_one() -> None:
    assert analyze(default_grammar()).max_depth() == 4
    assert analyze(recursive_grammar()).max_depth() is None


def test_recursion_the_agent_cannot_complete_adds_no_depth() -> None:
    # the nesting option needs a StateAction, which Scout lacks: for Scout the depth is finite
    rules = {
        "B": [["b", ["S"]]],
        "S": [["sel", ["S", "sa"]], ["p"]],
        **ROOT,
        "p": ["Condition"],
        "sa": ["StateAction"],
    }
    grammar = Grammar.from_dict(rules)
    assert analyze(grammar).max_depth() is None
    assert analyze(grammar, primitives_of(Scout)).max_depth() == 2


def test_whitespace_bound_of_a_recursive_grammar_comes_from_the_parse_limits() -> None:
    grammar = recursive_grammar()
    assert whitespace_bound(default_grammar()) == 2 + 4 * 4
    assert whitespace_bound(grammar) == 2 + 4 * ParseLimits().max_depth
    deep = ParseLimits(max_depth=100)
    compiled = compile_grammar(grammar, Rover, limits=deep)
    assert compiled.max_whitespace == 2 + 4 * 100
    assert "{1,402}" in compiled.text


def test_deep_trees_of_a_recursive_grammar_are_accepted_by_the_compiled_grammars(
    gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    # before the fix the bound came from a depth of 2, and 103 of these 300 trees were refused
    grammar = recursive_grammar()
    gbnf = compile_grammar(grammar, Rover, format="gbnf").text
    lark = compile_grammar(grammar, Rover, format="lark").text
    samples = Sampler(grammar, primitives=Rover).sample_many(300, seed=0)
    assert max(s.tree.depth for s in samples) >= 10
    validator = Validator(grammar, Rover)
    for sample in samples:
        assert validator.validate(sample.tree).valid
        text = to_xml(sample.tree, pretty=True)
        assert gbnf_accepts(gbnf, text), text
        assert lark_accepts(lark, text), text


def test_a_tree_at_the_parse_limit_fits_and_one_deeper_does_not_parse(
    gbnf_accepts: Accepts,
) -> None:
    grammar = recursive_grammar()
    gbnf = compile_grammar(grammar, Rover, format="gbnf").text
    limit = ParseLimits().max_depth
    leaf = Node.leaf("Condition", "sees_rock")
    node = leaf
    for _ in range(limit - 2):  # the root and the leaf are two of the levels
        node = Node.composite("Inverter", node)
    tree = Node.composite("BehaviorTree", node)
    assert tree.depth == limit
    text = to_xml(tree, pretty=True)
    assert Validator(grammar, Rover).validate(text).valid
    assert gbnf_accepts(gbnf, text)
    deeper = to_xml(Node.composite("BehaviorTree", Node.composite("Inverter", node)))
    assert Validator(grammar, Rover).validate(deeper).codes() == ["xml"]


def test_productive_options_for_an_agent_without_state_actions() -> None:
    grammar = default_grammar()
    full = analyze(grammar, primitives_of(Rover))
    scout = analyze(grammar, primitives_of(Scout))
    assert full.complete and full.missing_kinds == ()
    assert not scout.complete and scout.missing_kinds == ("StateAction",)
    assert full.options("A") == (0, 1, 2) and scout.options("A") == (1,)
    assert scout.options("As") == (0,)
    assert scout.leaf_tags() == ("ActuatorAction", "Condition")
    assert scout.closing_leaf_tags() == ("ActuatorAction",)
    assert scout.nesting_tags() == full.nesting_tags() == ("Selector", "Sequence")
    assert full.closing_leaf_tags() == ("ActuatorAction", "StateAction")
    assert full.root_kinds() == ("BehaviorTree",)


def test_one_analysis_serves_sampler_and_compiler(
    gbnf_accepts: Accepts, lark_accepts: Accepts
) -> None:
    for grammar in (default_grammar(), recursive_grammar()):
        gbnf = compile_grammar(grammar, Scout, format="gbnf").text
        lark = compile_grammar(grammar, Scout, format="lark").text
        assert "StateAction" not in gbnf and "StateAction" not in lark
        validator = Validator(grammar, Scout)
        # before: the sampler raised "Scout has no StateAction primitive" mid-derivation
        samples = Sampler(grammar, primitives=Scout).sample_many(300, seed=4)
        for sample in samples:
            assert "StateAction" not in {n.kind for n in sample.tree.walk()}
            assert validator.validate(sample.tree).valid
            for pretty in (True, False):
                text = to_xml(sample.tree, pretty=pretty)
                assert gbnf_accepts(gbnf, text), text
                assert lark_accepts(lark, text), text


def test_sampling_options_the_agent_cannot_complete_is_refused_up_front() -> None:
    params = GenotypeParams.from_dict({"As": {"only": 1}})  # As option 1 is a StateAction
    with pytest.raises(ConfigError, match=r"rule 'As': only option 1 needs a leaf kind Scout"):
        Sampler(params=params, primitives=Scout)
    Sampler(params=params, primitives=Rover).sample(0)  # Rover has one


def test_no_tree_for_the_agent_is_the_same_error_for_sampler_and_compiler() -> None:
    rules = {"B": [["b", ["sa"]]], "b": ROOT["b"], "sa": ["StateAction"]}
    grammar = Grammar.from_dict(rules)
    message = r"no tree of this grammar can be written with the primitives of Scout.*StateAction"
    with pytest.raises(GrammarError, match=message):
        Sampler(grammar, primitives=Scout)
    with pytest.raises(GrammarError, match=message):
        compile_grammar(grammar, Scout)
    Sampler(grammar).sample(0, placeholders=True)  # without an agent every leaf kind counts


def test_the_recursive_grammar_keeps_its_inverter_private() -> None:
    grammar = recursive_grammar()
    assert set(grammar.rules) == {k for k in RECURSIVE_RULES if k[0].isupper()}
    assert "Inverter" in grammar.registry and "Inverter" not in nodes.registry
