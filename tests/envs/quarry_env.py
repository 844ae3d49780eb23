"""A user's environment in a file of its own: ``--env tests/envs/quarry_env.py:QuarryEnv``.

What a user writes to bring their own robot: an agent class with primitives, an :class:`Env`
subclass, the part types and areas its tasks may name, its tasks and a benchmark suite (a JSON
file beside it). Nothing in the library is edited. The world is counters, so a simulation is
microseconds: ``ore`` lumps lie in the mine; the hauler mines one, carries it, and unloads it
at the depot or at the dump (a lump unloaded where no area is falls on the floor).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

from minions.core.primitives import actuator_action, condition
from sim import Env
from sim.suites import register_suite
from sim.tasks import Goal, Task, register_goals, register_task

ENV_ID = "Quarry-v0"


class Hauler:
    """One robot that mines ore and unloads it at the depot or at the dump."""

    def __init__(self, env: QuarryEnv) -> None:
        self.env = env

    @condition(description="Ore is left in the mine.")
    def is_ore_left(self) -> bool:
        return self.env.mined < self.env.ore

    @condition(description="The hauler carries a lump of ore.")
    def is_holding_ore(self) -> bool:
        return self.env.holding

    @actuator_action(description="Mine one lump of ore (when not carrying one).")
    def mine(self) -> bool:
        if self.env.holding or self.env.mined >= self.env.ore:
            return False
        self.env.mined += 1
        self.env.holding = True
        return True

    @actuator_action(description="Unload the lump at the depot.")
    def unload_at_depot(self) -> bool:
        return self.env.unload("depot")

    @actuator_action(description="Unload the lump at the dump.")
    def unload_at_dump(self) -> bool:
        return self.env.unload("dump")

    @actuator_action(description="Drop the lump where the hauler stands.")
    def drop(self) -> bool:
        return self.env.unload("")


class QuarryEnv(Env):
    """The hauler's world (see the module docstring)."""

    env_id: ClassVar[str] = ENV_ID
    agent_class: ClassVar[type] = Hauler
    prompt_description: ClassVar[str] = (
        "A hauler robot mines lumps of ore and can unload them at the depot or at the dump."
    )

    def __init__(self, *, ore: int = 5, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.ore = ore

    def setup(self) -> None:
        self.mined = 0
        self.holding = False
        self.placed = {"depot": 0, "dump": 0}
        self.floor = 0

    def unload(self, area: str) -> bool:
        if not self.holding:
            return False
        self.holding = False
        if area:
            self.placed[area] += 1
        else:
            self.floor += 1
        return True

    def agent_views(self) -> Sequence[object]:
        return [self.agent(self)]

    def advance(self) -> None:
        return None

    def metrics(self) -> dict[str, Any]:
        n = self.ore
        return {
            "n_ore_parts": n,
            "ore_parts_picked_up": self.mined,
            "ore_parts_in_depot": self.placed["depot"],
            "ore_parts_in_dump": self.placed["dump"],
            "ore_progress_to_depot": self.placed["depot"] / n,
            "ore_progress_to_dump": self.placed["dump"] / n,
            "ore_parts_placed": sum(self.placed.values()),
            "ore_parts_on_floor": self.floor,
            "ore_parts_carried": int(self.holding),
        }


register_goals(ENV_ID, parts=("ore",), areas=("depot", "dump"))
for _task in (
    Task("haul", (Goal("ore", "depot"),), "Haul the ore to the depot."),
    Task("mine", (Goal("ore"),), "Mine the ore."),
    Task("dispose", (Goal("ore", "dump"),), "Take the ore to the dump."),
):
    register_task(_task, env=ENV_ID)
register_suite("quarry-v0", Path(__file__).with_name("quarry-v0.json"))
