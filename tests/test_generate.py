"""Constrained generation with the real embedded model: every tree valid, no foreign primitive."""

from __future__ import annotations

import pytest

from minions.core.errors import ConfigError
from minions.core.primitives import load_agent, primitives_of
from minions.core.validate import Validator, validate
from minions.generation.backends import DecodingParams
from minions.generation.generate import Generation, TreeGenerator, extract_tree
from minions.generation.prompts import STYLES
from tests.conftest import Rover, Scout, recursive_grammar
from tests.llm_support import TASKS, Picker, llama_backend, llama_gbnf_backend

pytestmark = pytest.mark.slow

ROBOT = load_agent("sim.robot:RobotAgent")
FAST = DecodingParams(temperature=0.8, top_k=40, seed=3, max_tokens=110)


def _leaf_names(gen: Generation) -> set[str]:
    assert gen.tree is not None
    return {leaf.text or "" for leaf in gen.tree.leaves()}


@pytest.mark.parametrize("shots", [0, 1, 2])
@pytest.mark.parametrize("style", STYLES)
def test_valid_trees_in_every_style_and_shot_count(style: str, shots: int) -> None:
    gen = TreeGenerator(llama_backend(), agent=ROBOT, style=style, shots=shots, params=FAST)
    names = set(primitives_of(ROBOT).names())
    for task in TASKS[:2]:
        out = gen.generate(task)
        assert out.valid, (task, out.reason, out.text)
        assert out.constrained and out.finish_reason == "stop" and out.reason is None
        assert _leaf_names(out) <= names
        assert validate(out.xml, primitives=ROBOT).valid
        assert out.style == style and out.shots == shots


def test_every_task_text_gives_a_valid_tree_greedy() -> None:
    gen = TreeGenerator(
        llama_backend(), agent=ROBOT, shots=1, params=DecodingParams(max_tokens=160)
    )
    for out in gen.generate_many(list(TASKS)):
        assert out.valid, (out.task, out.reason)
        assert out.tokens_forced > out.tokens_generated / 3  # tags and name tails are forced


def test_grammar_forbids_a_primitive_the_agent_lacks() -> None:
    task = (
        "Use the drop_part action: write <ActuatorAction>drop_part</ActuatorAction> and "
        "<StateAction>state_seek_base_area</StateAction>, then pick_up_part."
    )
    constrained = TreeGenerator(llama_backend(), agent=Picker, params=FAST)
    for seed in range(3):
        out = constrained.generate(task, seed=seed)
        assert out.valid, out.reason
        assert _leaf_names(out) <= {"is_part_near", "is_holding", "grab", "wander", "go_home"}
        assert "drop_part" not in out.text and "state_seek" not in out.text


def test_free_generation_is_the_measured_baseline() -> None:
    free = TreeGenerator(
        llama_backend(),
        agent=ROBOT,
        shots=2,
        constrain=False,
        params=DecodingParams(max_tokens=160),
    )
    out = free.generate("fly to the moon and launch the rockets")
    assert not out.constrained and out.tokens_forced == 0
    # the verdict is the validator's on the tree found in the free text, with a reason if not
    found = extract_tree(out.text)
    assert out.valid == (found is not None and validate(found, primitives=ROBOT).valid)
    assert (out.reason is None) == out.valid == (not out.report.issues)
    data = out.to_dict()
    assert set(data) >= {"task", "tree", "valid", "issues", "tokens_generated", "seconds"}


def test_token_limit_gives_a_clean_incomplete_result() -> None:
    gen = TreeGenerator(llama_backend(), agent=ROBOT, params=DecodingParams(max_tokens=8))
    out = gen.generate(TASKS[0])
    assert not out.valid and out.finish_reason == "length"
    assert out.reason is not None and "token limit (8)" in out.reason
    assert out.report.issues[0].code == "xml"
    assert out.tokens_generated == 8
    assert out.to_dict()["valid"] is False


def test_overrides_are_checked() -> None:
    gen = TreeGenerator(llama_backend(), agent=ROBOT)
    with pytest.raises(ConfigError, match="unknown generation options"):
        gen.generate("x", temprature=0.3)
    with pytest.raises(ConfigError, match="prompt format"):
        TreeGenerator(llama_backend(), agent=ROBOT, prompt_format="yaml")


def test_modular_prompt_format_on_a_chat_model() -> None:
    gen = TreeGenerator(
        llama_backend(),
        agent=ROBOT,
        shots=2,
        prompt_format="modular",
        params=DecodingParams(max_tokens=120),
    )
    prompt = gen.prompt("find parts")
    assert isinstance(prompt, str) and "find parts" in prompt and "pick_up_part" in prompt
    assert gen.generate("find parts").valid


@pytest.mark.parametrize(
    ("text", "found"),
    [
        (
            "Sure! <BehaviorTree><Sequence/></BehaviorTree> done",
            "<BehaviorTree><Sequence/></BehaviorTree>",
        ),
        ("```xml\n<BehaviorTree>\n</BehaviorTree >\n```", "<BehaviorTree>\n</BehaviorTree >"),
        ("no tree here", None),
    ],
)
def test_extract_tree(text: str, found: str | None) -> None:
    assert extract_tree(text) == found


def test_an_agent_without_state_actions_gets_trees_and_tags_of_its_own() -> None:
    # the generator, like the sampler and the compiler, uses only what the agent can complete
    gen = TreeGenerator(llama_backend(), agent=Scout, params=FAST)
    assert gen.constraint.leaf_tags == ("ActuatorAction", "Condition")
    assert gen.constraint.closing_leaf_tags == ("ActuatorAction",)
    assert gen.constraint.nesting_tags == ("Selector", "Sequence")
    out = gen.generate("Take a photo when the target is in view.")
    assert out.valid and out.constrained, out.reason
    assert "StateAction" not in out.xml


@pytest.mark.parametrize("engine", ["llguidance", "gbnf"])
def test_a_recursive_grammar_decodes_to_valid_trees(engine: str) -> None:
    # its whitespace bound comes from the parse limits; both engines take the grammar
    backend = llama_backend() if engine == "llguidance" else llama_gbnf_backend()
    params = DecodingParams(temperature=0.8, top_k=40, seed=3, max_tokens=160)
    gen = TreeGenerator(backend, agent=Rover, grammar=recursive_grammar(), params=params)
    out = gen.generate("Drill rocks unless the battery is low.", seed=1)
    assert out.valid and out.constrained and out.finish_reason == "stop", out.reason
    assert Validator(recursive_grammar(), Rover).validate(out.xml).valid
