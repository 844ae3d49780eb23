"""Prompts: the paper's modular format, styles and shots, exactly the agent's primitives."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from minions.core.errors import ConfigError
from minions.core.primitives import load_agent, primitives_of, state_action
from minions.core.validate import validate
from minions.generation.prompts import (
    EXAMPLES_PATH,
    MAX_SHOTS,
    REQUEST,
    STYLES,
    ExampleSet,
    PromptBuilder,
    system_prompt,
)
from tests.llm_support import Picker

ROBOT = "sim.robot:RobotAgent"
_IDENT = re.compile(r"\b[a-z]+(?:_[a-z]+)+\b")


def _prompt_identifiers(text: str) -> set[str]:
    return set(_IDENT.findall(text))


def _all_robot_names() -> set[str]:
    return set(primitives_of(load_agent(ROBOT)).names())


@pytest.mark.parametrize("agent", [ROBOT, "tests.llm_support:Picker", "tests.conftest:Rover"])
@pytest.mark.parametrize("shots", [0, 1, 2])
def test_prompt_lists_exactly_the_agents_primitives(agent: str, shots: int) -> None:
    prims = primitives_of(load_agent(agent))
    if agent != ROBOT and shots:
        with pytest.raises(ConfigError, match="examples that use only the agent's primitives"):
            PromptBuilder(prims, shots=shots)
        return
    builder = PromptBuilder(prims, shots=shots)
    text = builder.text("do the job")
    for name in prims.names():
        assert f"- {name}:" in builder.system
    # no primitive of another agent leaks in (from the examples or the system prompt)
    foreign = (_all_robot_names() | {"is_part_near", "grab", "go_home"}) - set(prims.names())
    assert not (_prompt_identifiers(text) & foreign)
    listed = re.findall(r"^- ([A-Za-z_][A-Za-z0-9_]*):", builder.system, re.MULTILINE)
    assert sorted(listed) == sorted(prims.names())


def test_system_prompt_describes_environment_and_kinds() -> None:
    text = system_prompt(load_agent(ROBOT), environment="A test arena.")
    assert "ENVIRONMENT: A test arena." in text
    for tag in (
        "<BehaviorTree>",
        "<Selector>",
        "<Sequence>",
        "<Condition>",
        "<ActuatorAction>",
        "<StateAction>",
    ):
        assert tag in text


def test_leaf_kinds_without_primitives_are_not_offered() -> None:
    class Walker:
        @state_action
        def wander(self) -> None:
            """Wander around."""

    text = system_prompt(Walker, environment="x")
    assert "<StateAction>" in text
    assert "<ActuatorAction>" not in text
    assert "<Condition>" not in text
    assert "- wander: Wander around." in text
    assert "<ActuatorAction>" in system_prompt(Picker, environment="x")


def test_modular_format_follows_the_paper_listing() -> None:
    builder = PromptBuilder(load_agent(ROBOT), shots=2)
    text = builder.text("Find the parts")
    blocks = text.split("\n\n")
    assert text.startswith(builder.system)
    requests = re.findall(
        r'USER REQUEST: Generate behavior tree to "([^"]*)"\. Output only the '
        r"XML behavior tree without extra text or explanations of the tree\.",
        text,
    )
    assert requests[0] == "Find any part in the environment and pick it up"
    assert requests[-1] == "Find the parts"
    assert len(requests) == 3
    assert text.endswith("RESPONSE: ")
    assert blocks[-1] == "RESPONSE: "
    responses = re.findall(r"RESPONSE: (<BehaviorTree>.*?</BehaviorTree>)", text)
    assert len(responses) == 2
    for tree in responses:
        assert validate(tree, primitives=load_agent(ROBOT)).valid


def test_chat_messages_alternate_with_shots() -> None:
    builder = PromptBuilder(load_agent(ROBOT), shots=2, style="technical")
    msgs = builder.messages("  Find \n the parts ")
    assert [m["role"] for m in msgs] == ["system", "user", "assistant", "user", "assistant", "user"]
    assert msgs[-1]["content"] == REQUEST.format(task="Find the parts")
    assert msgs[1]["content"].startswith('Generate behavior tree to "Your task is')
    assert msgs[2]["content"].startswith("<BehaviorTree>")


@pytest.mark.parametrize("style", STYLES)
def test_styles_phrase_the_examples(style: str) -> None:
    builder = PromptBuilder(load_agent(ROBOT), shots=1, style=style)
    shot_task = builder.shot_examples[0][0]
    if style == "layman":
        assert shot_task == "Find any part in the environment and pick it up"
    elif style == "technical":
        assert shot_task.startswith("Your task is to")
    else:
        assert "If you" in shot_task or "Your task is" in shot_task


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"style": "pirate"}, "unknown prompt style 'pirate'; choose one of: layman"),
        ({"shots": -1}, "shots must be between 0 and"),
        ({"shots": MAX_SHOTS + 1}, "shots must be between 0 and"),
    ],
)
def test_bad_prompt_options(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        PromptBuilder(load_agent(ROBOT), **kwargs)  # type: ignore[arg-type]


def test_empty_task_is_refused() -> None:
    with pytest.raises(ConfigError, match="task text is empty"):
        PromptBuilder(load_agent(ROBOT)).messages("   ")


def test_examples_file_shipped_and_valid() -> None:
    examples = ExampleSet.load()
    assert len(examples.examples) >= MAX_SHOTS
    robot = load_agent(ROBOT)
    for example in examples.examples:
        assert validate(example.tree, primitives=robot).valid, example.tree


def test_custom_examples_file(tmp_path: Path) -> None:
    path = tmp_path / "ex.json"
    path.write_text(
        json.dumps(
            {
                "environment": "A rover on a plain.",
                "examples": [
                    {
                        "task": {
                            "layman": "drill rocks",
                            "technical": "drill the rock if you see one",
                        },
                        "tree": "<BehaviorTree><Selector><Sequence><Condition>sees_rock</Condition>"
                        "<ActuatorAction>drill</ActuatorAction></Sequence><StateAction>wander"
                        "</StateAction></Selector></BehaviorTree>",
                    }
                ],
            }
        )
    )
    from tests.conftest import Rover

    builder = PromptBuilder(Rover, shots=1, style="technical", examples=path)
    assert "A rover on a plain." in builder.system
    assert builder.shot_examples[0][0] == "drill the rock if you see one"


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"examples": {}}, "'examples' must be a list"),
        ({"examples": [{"tree": "<BehaviorTree/>"}]}, "needs 'task' and 'tree'"),
        ({"examples": [], "extra": 1}, "unknown keys"),
        ({"examples": [{"task": {"casual": "x"}, "tree": "<BehaviorTree/>"}]}, "unknown styles"),
    ],
)
def test_bad_examples(data: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ExampleSet.from_dict(data)


@pytest.mark.parametrize("shots", [0, 1, 2])
def test_compact_format_is_short_and_keeps_the_shots(shots: int) -> None:
    builder = PromptBuilder(load_agent(ROBOT), shots=shots)
    messages = builder.build("take scrap to the waste", format="compact")
    assert isinstance(messages, list)
    assert [m["role"] for m in messages] == ["system"] + ["user", "assistant"] * shots + ["user"]
    assert messages[-1]["content"] == "take scrap to the waste"  # the task only, no request text
    for tag in ("BehaviorTree", "Selector", "Sequence", "Condition", "ActuatorAction"):
        assert tag in messages[0]["content"]
    assert len(messages[0]["content"]) < len(builder.system) / 10
    assert [m["content"] for m in messages[2:-1:2]] == [t for _, t in builder.shot_examples]


def test_unknown_prompt_format_lists_the_formats() -> None:
    with pytest.raises(ConfigError, match="chat, modular, compact"):
        PromptBuilder(load_agent(ROBOT)).build("x", format="long")


def test_the_environment_describes_itself() -> None:
    import sim
    from sim.envs.foraging.env import ForagingEnv

    shipped = json.loads(EXAMPLES_PATH.read_text(encoding="utf-8"))
    assert "environment" not in shipped  # the examples do not describe the arena; the env does
    text = ForagingEnv.prompt_description
    assert text.startswith("A swarm of robots works in a walled arena.")
    assert sim.registry["Foraging-v1"].prompt_description == text
    assert f"ENVIRONMENT: {text}\n" in PromptBuilder(load_agent(ROBOT)).system


def test_another_environment_gives_its_own_description() -> None:
    import sim
    from tests.conftest import Rover

    class Plain(sim.Env):
        agent_class = Rover
        prompt_description = "A rover crosses a rocky plain."

    sim.register("PromptPlain-v0", Plain, replace=True)
    builder = PromptBuilder(Rover, env="PromptPlain-v0")
    assert "ENVIRONMENT: A rover crosses a rocky plain.\n" in builder.system
    # an explicit description wins
    assert (
        "ENVIRONMENT: Mars.\n"
        in PromptBuilder(Rover, env="PromptPlain-v0", environment="Mars.").system
    )
    with pytest.raises(ConfigError, match="unknown environment 'Nowhere-v0'"):
        PromptBuilder(Rover, env="Nowhere-v0")
