from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import grammars
from grammars.paper_listing import grammar_rules
from minions.core.analysis import analyze
from minions.core.errors import GrammarError
from minions.core.grammar import Grammar, default_grammar, load_grammar

ROOT = {"b": ["BehaviorTree", ["children_nodes"]], "p": ["Condition"]}
SEQ = {"seq": ["Sequence", ["children_nodes"]]}


def test_default_is_the_papers_listing() -> None:
    data = json.loads(grammars.path("default.json").read_text())
    assert data == grammar_rules
    assert list(data) == list(grammar_rules)
    grammar = default_grammar()
    assert grammar.start == "B"
    assert set(grammar.lists) == {"SEQn", "Pn"}
    assert analyze(grammar).max_depth() == 4
    assert load_grammar("grammars.paper_listing:grammar_rules").source == grammar.source


def test_grammars_found_from_any_directory(tmp_path: Path) -> None:
    code = "import grammars, minions.core.grammar as g; print(g.default_grammar().start)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": ""},
    )
    assert out.stdout.strip() == "B"


@pytest.mark.parametrize(
    ("rules", "match"),
    [
        ({}, "non-empty dict"),
        ({"B": [["b", ["X"]]], **ROOT}, "symbol 'X' is not defined"),
        ({"B": [["b", ["p"]]], "Q": [["p"]], **ROOT}, "rule 'Q' is unreachable"),
        ({"B": [["b", ["S"]]], "S": [["p", "S"]], **ROOT}, "rule 'S' can never finish"),
        ({"B": [["b", ["S", "p"]]], "S": [], **ROOT}, "rule 'S' can never finish"),
        ({"B": [["b", ["S"]]], "S": [["S", "p"], ["p"]], **ROOT}, "rule 'S' is left-recursive"),
        (
            {"B": [["b", ["S"]]], "S": [["E", "S"], ["p"]], "E": [[]], **ROOT},
            "rule 'S' is left-recursive",
        ),
        (
            {"B": [["b", ["p"]]], "b": ["BehaviorTree", ["children_nodes"]], "p": ["Teleport"]},
            "terminal 'p' names 'Teleport', which is not a node kind",
        ),
        ({"B": [["b"]], **ROOT}, "terminal 'b' \\(BehaviorTree\\) needs a children list"),
        ({"B": [["b", ["p", ["p"]]]], **ROOT}, "is a leaf and takes no children list"),
        ({"B": [["b", ["p"]]], "b": ["Selector"], "p": ["Condition"]}, "is a composite kind"),
        (
            {
                "B": [["b", ["p"]]],
                "b": ["BehaviorTree", ["children_nodes"]],
                "p": ["Condition", ["children_nodes"]],
            },
            "is a leaf kind",
        ),
        (
            {"B": [["b", ["p"]]], "b": ["BehaviorTree", ["kids"]], "p": ["Condition"]},
            "second element must be",
        ),
        ({"B": "b", **ROOT}, "rule 'B' must be a list of options"),
        ({"B": ["b"], **ROOT}, "rule 'B' option 0 must be a list"),
        ({"B": [["b", ["p"]], ["p", "p"]], **ROOT}, "the start rule 'B' must derive exactly one"),
        ({"B": [["p", "p"]], **ROOT, "b": ["Selector", ["children_nodes"]]}, "unreachable"),
        ({"B": [["b", [7]]], **ROOT}, "symbols are strings"),
        ({"1B": [["b"]], **ROOT}, "must start with a letter"),
        (
            {"B": [["b", ["p", "p"]]], **ROOT},
            r"rule 'B': <BehaviorTree> \(terminal 'b'\) takes at most 1 child node\(s\), but "
            "its children pattern can give it more than 1",
        ),
        (
            {"B": [["b", ["seq", ["Pn"]]]], "Pn": [["p", "Pn"], []], **ROOT, **SEQ},
            r"<Sequence> \(terminal 'seq'\) takes at least 1 child node\(s\), but its "
            "children pattern can give it only 0",
        ),
    ],
)
def test_broken_grammars_name_the_rule(rules: dict[str, Any], match: str) -> None:
    with pytest.raises(GrammarError, match=match):
        Grammar.from_dict(rules)


def test_load_from_json_file_and_errors(tmp_path: Path) -> None:
    good = tmp_path / "g.json"
    rules = {"B": [["b", ["seq", ["Pn"]]]], "Pn": [["p", "Pn"], ["p"]], **ROOT, **SEQ}
    good.write_text(json.dumps(rules))
    grammar = load_grammar(str(good))
    assert grammar.name == "g" and "Pn" in grammar.lists
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(GrammarError, match="not valid JSON"):
        load_grammar(str(bad))
    with pytest.raises(GrammarError, match="does not exist"):
        load_grammar(str(tmp_path / "missing.json"))
    with pytest.raises(GrammarError, match="cannot load grammar"):
        load_grammar("grammars.paper_listing:nope")
    with pytest.raises(GrammarError, match=r"\.json file or package\.module:attr"):
        load_grammar("whatever")
