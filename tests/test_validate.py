from __future__ import annotations

import json
from pathlib import Path

import pytest

from minions.errors import TreeValidationError
from minions.validate import CODES, Validator, validate
from tests.conftest import Rover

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
