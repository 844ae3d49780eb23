"""The real embedded model, loaded once per test session, and the agents the LLM tests use."""

from __future__ import annotations

import functools
from typing import Any

from minions.core.primitives import actuator_action, condition, state_action

TASKS = (
    "Find good parts and pick them up.",
    "Collect the scrap and bring it to the waste area",
    "stay in the base and do nothing",
    "Bring every good part you find to the storage area, and drop scrap in the waste.",
    "fly to the moon and launch the rockets!!!",
)
"""Task texts of every kind: plain, multi-step, odd, impossible."""

TRAIN_PROMPTS = [
    {"prompt": f"Grab the good parts you {verb}.", "task": "good"}
    for verb in ("see", "find", "meet", "spot")
] + [
    {"prompt": f"Put the scrap parts you {verb} in the dump.", "task": "clean"}
    for verb in ("see", "find", "meet", "spot")
]
"""Training prompts of the RFT and GRPO tests: find and clean, both training tasks of the
benchmark (picking up scrap alone, ``!good,scrap``, is one of its test tasks)."""


@functools.cache
def llama_backend() -> Any:
    from minions.generation.backends import load_backend

    return load_backend("llama", "smollm2-135m")


@functools.cache
def llama_gbnf_backend() -> Any:
    from minions.generation.backends import load_backend

    return load_backend("llama", "smollm2-135m", engine="gbnf")


class Picker:
    """A small agent without ``drop_part`` or any seek behaviour but the base."""

    @condition(description="A part is within reach.")
    def is_part_near(self) -> bool:
        return True

    @condition(description="The agent carries a part.")
    def is_holding(self) -> bool:
        return False

    @actuator_action(description="Pick up the part within reach.")
    def grab(self) -> bool:
        return True

    @state_action(description="Wander around.")
    def wander(self) -> None:
        return None

    @state_action(description="Head for the base.")
    def go_home(self) -> None:
        return None
