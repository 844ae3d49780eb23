from __future__ import annotations

import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from minions.core.errors import TreeValidationError
from minions.core.sampling import Sampler
from minions.core.tree import to_xml
from minions.core.validate import CODES, Validator, validate
from tests.conftest import Rover, recursive_grammar

CORPUS = Path(__file__).parent / "corpus"
EXPECTED = json.loads((CORPUS / "expected.json").read_text())


@pytest.mark.parametrize("path", sorted((CORPUS / "valid").glob("*.xml")), ids=lambda p: p.stem)
def test_valid_corpus(path: Path) -> None:
    report = validate(path.read_text(), primitives=Rover)
    assert report.valid, report.summary()


@pytest.mark.parametrize("path", sorted((CORPUS / "invalid").glob("*.xml")), ids=lambda p: p.stem)
def test_invalid_corpus_gives_the_expected_issues(path: Path) -> None:
    report = validate(path.read_text(), primitives=Rover)
    assert not report.valid
    assert [[i.code, i.path] for i in report.issues] == EXPECTED[path.stem]
    for issue in report.issues:
        assert issue.code in CODES
        assert issue.code == "xml" or issue.line is not None or issue.path == "/"


def test_every_invalid_file_has_an_expectation() -> None:
    assert sorted(p.stem for p in (CORPUS / "invalid").glob("*.xml")) == sorted(EXPECTED)


MESSAGES = [
    (
        "unknown_primitive",
        "'sees_gold' is not a primitive of Rover; Condition primitives: "
        "sees_rock, battery_low, at_dock",
    ),
    ("wrong_node_type", "'drill' is an ActuatorAction, not a Condition"),
    ("empty_leaf", "<Condition> must name a primitive"),
    (
        "unknown_tag",
        "<Parallel> is not a node kind; allowed here: <ActuatorAction>, <Condition>, <StateAction>",
    ),
    (
        "selector_in_sequence",
        "<Selector> is not allowed as the 1st child of <Sequence>; "
        "allowed here: <ActuatorAction>, <Condition>, <StateAction>",
    ),
    (
        "missing_action",
        "<Sequence> is incomplete: expected <ActuatorAction>, <Condition>, "
        "<StateAction> after <Condition>",
    ),
    (
        "two_root_children",
        "<Sequence> is not allowed as the 2nd child of <BehaviorTree>; allowed here: nothing more",
    ),
    (
        "wrong_root",
        "<Selector> is not allowed as the 1st child of the document root; "
        "allowed here: <BehaviorTree>",
    ),
    ("attribute", "attribute 'name' is not allowed on <Sequence>"),
    ("stray_text", "text 'do this' is not allowed inside <BehaviorTree>"),
    ("leaf_with_children", "<StateAction> is a leaf and cannot hold child nodes"),
    ("dtd", "documents with a DTD or entity declarations are refused"),
]


@pytest.mark.parametrize(("name", "message"), MESSAGES)
def test_error_messages(name: str, message: str) -> None:
    report = validate((CORPUS / "invalid" / f"{name}.xml").read_text(), primitives=Rover)
    assert message in [i.message for i in report.issues]


def test_issue_details_found_and_allowed() -> None:
    report = validate((CORPUS / "invalid" / "unknown_primitive.xml").read_text(), primitives=Rover)
    (issue,) = report.issues
    assert issue.found == "sees_gold"
    assert issue.allowed == ("sees_rock", "battery_low", "at_dock")
    assert issue.line == 1
    data = report.to_dict()
    assert data["valid"] is False and data["issues"][0]["allowed"] == list(issue.allowed)


def test_line_numbers_in_pretty_xml() -> None:
    text = (
        "<BehaviorTree>\n  <Sequence>\n    <Condition>sees_rock</Condition>\n"
        "    <ActuatorAction>fly</ActuatorAction>\n  </Sequence>\n</BehaviorTree>"
    )
    (issue,) = validate(text, primitives=Rover).issues
    assert issue.line == 4 and issue.path == "/BehaviorTree/Sequence/ActuatorAction"


def test_structure_only_without_an_agent() -> None:
    text = (CORPUS / "invalid" / "unknown_primitive.xml").read_text()
    assert validate(text).valid
    assert not validate(text, primitives=Rover).valid


def test_raise_for_issues() -> None:
    report = Validator(primitives=Rover).validate("<BehaviorTree></BehaviorTree>")
    with pytest.raises(TreeValidationError, match="missing-node"):
        report.raise_for_issues()
    Validator(primitives=Rover).validate(
        (CORPUS / "valid" / "one_action.xml").read_text()
    ).raise_for_issues()


def test_child_counts_of_the_kinds_are_enforced() -> None:
    report = validate("<BehaviorTree></BehaviorTree>", primitives=Rover)
    few = report.issues[0]
    assert (few.code, few.path, few.found) == ("too-few-children", "/BehaviorTree", "0")
    assert few.message == "<BehaviorTree> holds 0 child node(s); it needs at least 1"
    inverter = (
        "<BehaviorTree><Inverter><Condition>sees_rock</Condition>"
        "<Condition>at_dock</Condition></Inverter></BehaviorTree>"
    )
    report = Validator(recursive_grammar(), Rover).validate(inverter)
    many = [i for i in report.issues if i.code == "too-many-children"]
    assert [(i.path, i.found) for i in many] == [("/BehaviorTree/Inverter", "2")]
    assert many[0].message == "<Inverter> holds 2 child nodes; it takes at most 1"
    one = "<BehaviorTree><Inverter><Condition>at_dock</Condition></Inverter></BehaviorTree>"
    assert Validator(recursive_grammar(), Rover).validate(one).valid


def _corrupt(text: str, rng: np.random.Generator) -> str:
    """A tree text with one tag renamed, so that about half the inputs are invalid."""
    tags = ["Condition", "Selector", "Sequence", "Inverter", "StateAction"]
    old, new = (tags[int(i)] for i in rng.choice(len(tags), 2, replace=False))
    return text.replace(f"<{old}>", f"<{new}>", 1).replace(f"</{old}>", f"</{new}>", 1)


def test_one_validator_serves_many_threads_with_the_serial_results() -> None:
    grammar = recursive_grammar()
    validator = Validator(grammar, Rover)
    rng = np.random.default_rng(5)
    texts = [
        _corrupt(to_xml(s.tree), rng) if i % 2 else to_xml(s.tree)
        for i, s in enumerate(Sampler(grammar, primitives=Rover).sample_many(400, seed=8))
    ]
    serial = [validator.validate(text).to_dict() for text in texts]
    assert 50 < sum(r["valid"] for r in serial) < 350  # both verdicts are exercised
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
    try:
        with ThreadPoolExecutor(max_workers=16) as pool:
            for _ in range(3):
                threaded = list(pool.map(lambda t: validator.validate(t).to_dict(), texts))
                assert threaded == serial
    finally:
        sys.setswitchinterval(interval)


def test_validating_leaves_the_instance_untouched() -> None:
    validator = Validator(recursive_grammar(), Rover)
    before = {name: (id(value), repr(value)) for name, value in vars(validator).items()}
    for text in ("<BehaviorTree><Condition>at_dock</Condition></BehaviorTree>", "<x/>", "<"):
        validator.validate(text)
    after = {name: (id(value), repr(value)) for name, value in vars(validator).items()}
    assert after == before  # nothing of a call stays on the shared instance
