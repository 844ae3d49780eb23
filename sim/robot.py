"""The foraging robot: the paper's 18 primitives, and a per-robot view of a world.

``RobotAgent`` is the CLI's default agent (``--agent sim.robot:RobotAgent``). Its primitive set
(names, node types, descriptions, technical and spoon-fed phrasings) is what prompts, grammars
and the validator read. An instance is a view of robot ``index`` of a
:class:`~sim.world.ForagingWorld`; the reference interpreter ticks a tree against it with
:class:`minions.execute.TreeRunner`. The simulator's vectorised executor runs the same primitives
as mask operations (:meth:`sim.world.ForagingWorld.vector_primitives`), and tests check that the
two agree step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from minions.errors import ExecutionError
from minions.primitives import actuator_action, condition, state_action

from .motion import Mode

if TYPE_CHECKING:
    from .world import ForagingWorld

_GOOD, _SCRAP = 0, 1
_BASE, _STORAGE, _CONSTRUCTION, _SOURCE, _WASTE = range(5)


class RobotAgent:
    """A robot with a light sensor, a part detector (radius) and a gripper for one part."""

    def __init__(self, world: ForagingWorld | None = None, index: int = 0) -> None:
        self._world = world
        self.index = index

    @property
    def world(self) -> ForagingWorld:
        if self._world is None:
            raise ExecutionError("this RobotAgent is not attached to a world; "
                                 "make it with RobotAgent(world, index)")
        return self._world

    # -- conditions -------------------------------------------------------------------------

    @condition(description="The robot is inside the base area.",
               technical="the agent is in the base area",
               spoonfed="If you are in the base area")
    def is_agent_in_base_area(self) -> bool:
        return self.world.ref_in_area(self.index, _BASE)

    @condition(description="The robot is in the storage half of the base.",
               technical="the agent is in the storage area",
               spoonfed="If you are in the storage area")
    def is_agent_in_storage_area(self) -> bool:
        return self.world.ref_in_area(self.index, _STORAGE)

    @condition(description="The robot is in the construction half of the base.",
               technical="the agent is in the construction area",
               spoonfed="If you are in the construction area")
    def is_agent_in_construction_area(self) -> bool:
        return self.world.ref_in_area(self.index, _CONSTRUCTION)

    @condition(description="The robot is in the source area, where good parts lie.",
               technical="the agent is in the source area",
               spoonfed="If you are in the source area")
    def is_agent_in_source_area(self) -> bool:
        return self.world.ref_in_area(self.index, _SOURCE)

    @condition(description="The robot is in the waste area.",
               technical="the agent is in the waste area",
               spoonfed="If you are in the waste area")
    def is_agent_in_waste_area(self) -> bool:
        return self.world.ref_in_area(self.index, _WASTE)

    @condition(description="The robot is carrying a good part.",
               technical="the agent is holding a good part",
               spoonfed="If you are holding a good part")
    def is_agent_holding_good_part(self) -> bool:
        return self.world.ref_holding(self.index, _GOOD)

    @condition(description="The robot is carrying a scrap part.",
               technical="the agent is holding a scrap part",
               spoonfed="If you are holding a scrap part")
    def is_agent_holding_scrap_part(self) -> bool:
        return self.world.ref_holding(self.index, _SCRAP)

    @condition(description="A good part lies within the robot's pick-up range.",
               technical="a good part is detected",
               spoonfed="If you detect a good part")
    def is_good_part_detected(self) -> bool:
        return self.world.ref_detect(self.index, _GOOD)

    @condition(description="A scrap part lies within the robot's pick-up range.",
               technical="a scrap part is detected",
               spoonfed="If you detect a scrap part")
    def is_scrap_part_detected(self) -> bool:
        return self.world.ref_detect(self.index, _SCRAP)

    # -- actuator actions -------------------------------------------------------------------

    @actuator_action(description="Pick up a part in range if the robot holds none (after a "
                                 "detection, a part of the detected type).",
                     technical="pick up the part",
                     spoonfed="pick up the part")
    def pick_up_part(self) -> bool:
        return self.world.ref_pick(self.index)

    @actuator_action(description="Drop the carried part where the robot is.",
                     technical="drop the part",
                     spoonfed="drop the part you are holding")
    def drop_part(self) -> bool:
        return self.world.ref_drop(self.index)

    # -- state actions ----------------------------------------------------------------------

    @state_action(description="Head for the base.",
                  technical="seek the base area",
                  spoonfed="move towards the base area")
    def state_seek_base_area(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.BASE)

    @state_action(description="Head for the storage half of the base.",
                  technical="seek the storage area",
                  spoonfed="move towards the storage area")
    def state_seek_storage_area(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.STORAGE)

    @state_action(description="Head for the construction half of the base.",
                  technical="seek the construction area",
                  spoonfed="move towards the construction area")
    def state_seek_construction_area(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.CONSTRUCTION)

    @state_action(description="Head toward the light, which marks the source area.",
                  technical="seek the source area",
                  spoonfed="move towards the source area")
    def state_seek_source_area(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.SOURCE)

    @state_action(description="Head away from the light, toward the waste area.",
                  technical="seek the waste area",
                  spoonfed="move towards the waste area")
    def state_seek_waste_area(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.WASTE)

    @state_action(description="Wander: a new random heading every 20 steps.",
                  technical="walk randomly",
                  spoonfed="walk around randomly")
    def state_random_walk(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.WALK)

    @state_action(description="Stop moving.",
                  technical="freeze movement",
                  spoonfed="stop moving")
    def state_movement_freeze(self) -> bool:
        return self.world.ref_set_mode(self.index, Mode.FREEZE)
