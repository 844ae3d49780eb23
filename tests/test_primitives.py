from __future__ import annotations

from pathlib import Path

import pytest

from minions.core.errors import AgentError
from minions.core.primitives import (
    PrimitiveSet,
    load_agent,
    parse_docstring,
    primitive,
    primitives_of,
    state_action,
)
from tests.conftest import Rover


def test_docstring_standard_and_decorators_mix(rover: type[Rover]) -> None:
    prims = primitives_of(rover)
    assert prims.names() == ["sees_rock", "battery_low", "at_dock", "drill", "go_dock", "wander"]
    assert prims.names("Condition") == ["sees_rock", "battery_low", "at_dock"]
    assert prims["at_dock"].description == "True when the rover is on its charging dock."
    assert prims["battery_low"].description == "Battery below 20 percent."
    assert prims["sees_rock"].technical == "a rock is in view"
    assert prims["sees_rock"].spoonfed == "If you can see a rock"
    assert "helper" not in prims and "_cond" not in prims


def test_paper_docstring_multiline_description() -> None:
    doc = """
        Node Type: Condition
        Description: Checks whether the agent is in the base
        area. Returns True if the agent is within the base,
        and False otherwise.
        """
    fields = parse_docstring(doc)
    assert fields is not None
    assert fields["node_type"] == "Condition"
    assert fields["description"].endswith("and False otherwise.")


@pytest.mark.parametrize(
    "doc", [None, "", "Just a method.", "Node Type: Condition", "Description: only a description"]
)
def test_docstrings_that_declare_nothing(doc: str | None) -> None:
    assert parse_docstring(doc) is None


def test_primitives_are_inherited_and_overridable(rover: type[Rover]) -> None:
    class Child(rover):  # type: ignore[valid-type,misc]
        def drill(self) -> bool:  # undocumented override: still the primitive, runs this body
            self.log.append("child-drill")
            return False

        @state_action(description="hold still")
        def freeze(self) -> None: ...

    prims = primitives_of(Child)
    assert prims.names("StateAction") == ["go_dock", "wander", "freeze"]
    agent = Child()
    assert prims.bind(agent)["drill"]() is False
    assert agent.log == ["child-drill"]


def test_unknown_node_type_is_an_error() -> None:
    class Bad:
        @primitive("Teleport")
        def beam(self) -> None: ...

    with pytest.raises(AgentError, match=r"Bad\.beam: node type 'Teleport' is not a leaf"):
        primitives_of(Bad)


def test_duplicate_names_are_an_error() -> None:
    class Dup:
        @primitive("Condition", name="x")
        def a(self) -> bool:
            return True

        @primitive("Condition", name="x")
        def b(self) -> bool:
            return True

    with pytest.raises(AgentError, match="declared twice"):
        PrimitiveSet.from_class(Dup)


def test_load_agent_module_and_file(tmp_path: Path) -> None:
    assert load_agent("tests.conftest:Rover").__name__ == "Rover"
    file = tmp_path / "my_agent.py"
    file.write_text(
        "from minions.core.primitives import condition\n"
        "class Cat:\n    @condition\n    def hungry(self):\n        return True\n"
    )
    cls = load_agent(f"{file}:Cat")
    assert primitives_of(cls).names() == ["hungry"]


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("nocolon", "package.module:Class"),
        ("no_such_module_xyz:Foo", "cannot import module"),
        ("tests.conftest:Nope", "has no attribute"),
        ("tests.conftest:pytest", "not a class"),
        ("/does/not/exist.py:Foo", "does not exist"),
        ("minions.core.tree:Node", "declares no primitives"),
    ],
)
def test_load_agent_errors(spec: str, match: str) -> None:
    with pytest.raises(AgentError, match=match):
        load_agent(spec)


def test_file_agent_that_fails_to_import(tmp_path: Path) -> None:
    file = tmp_path / "broken.py"
    file.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(AgentError, match="boom"):
        load_agent(f"{file}:X")
