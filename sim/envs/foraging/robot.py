"""The foraging robot: the paper's 18 primitives, one robot at a time (the reference).

``RobotAgent`` is the CLI's default agent (``--agent sim.robot:RobotAgent``). Its primitive set
(names, node types, descriptions, technical and spoon-fed phrasings) is what prompts, grammars
and the validator read. An instance is a view of robot ``index`` of a
:class:`~.world.ForagingWorld`; the reference interpreter ticks a tree against it with
:class:`minions.core.execute.TreeRunner`, and its methods are the reference semantics (see
:mod:`~.world` for the rules). The simulator's fast executor runs the same primitives as mask
programs over every robot (:mod:`~.swarm`); tests check that the two agree step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from minions.core.errors import ExecutionError
from minions.core.primitives import actuator_action, condition, state_action

from .motion import Mode
from .parts import FLOOR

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
            raise ExecutionError(
                "this RobotAgent is not attached to a world; make it with RobotAgent(world, index)"
            )
        return self._world

    # -- the reference semantics, for robot ``index`` ---------------------------------------

    def _in_area(self, k: int) -> bool:
        from .world import AREA_FLAT

        w = self.world
        x, y = w.pos[self.index]
        cell = min(max(int(y) * 501 + int(x), 0), AREA_FLAT.size - 1)  # as world.area_flags
        return bool(AREA_FLAT[cell] >> k & 1)

    def _holding(self, kind: int) -> bool:
        return bool(self.world.th[self.index] == kind + 1)

    def _scan(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.int8]]:
        """Distances to the parts of this robot's simulation, which are in range on the floor,
        and their types."""
        w, g = self.world, self.index
        s = g // w.agents
        sl = slice(s * w.P, (s + 1) * w.P)
        z = w.pos.view(np.complex128)[g, 0]
        dist = np.abs(z - w.part_pos.view(np.complex128)[sl, 0])
        inr = (dist <= w.detection_radius) & (w.part_state[sl] == FLOOR)
        return dist, inr, w.part_type[sl]

    def _detect(self, kind: int) -> bool:
        _dist, inr, types = self._scan()
        found = bool((inr & (types == kind)).any())
        if found:
            self.world.tlast[self.index] = kind + 1
        return found

    def _pick(self) -> bool:
        w, g = self.world, self.index
        if w.th[g] or w.tpicked[g]:
            return False
        dist, inr, types = self._scan()
        want = int(w.tlast[g])
        if want:
            if not (inr & (types == want - 1)).any():
                return False
        else:
            if not inr.any():
                return False
            want = int(types[int(np.where(inr, dist, np.inf).argmin())]) + 1
        w.th[g] = want
        w.tclaim[g] = want
        w.tpicked[g] = True
        w.ref_mark()
        return True

    def _drop(self) -> bool:
        w, g = self.world, self.index
        if not w.th[g]:
            return False
        if w.tpicked[g]:
            w.tdrop_claim[g] = True
        else:
            w.tdrop_init[g] = True
        w.th[g] = 0
        w.ref_mark()
        return True

    def _set_mode(self, mode: int) -> bool:
        return self.world.ref_set_mode(self.index, mode)

    # -- conditions -------------------------------------------------------------------------

    @condition(
        description="The robot is inside the base area.",
        technical="the agent is in the base area",
        spoonfed="If you are in the base area",
    )
    def is_agent_in_base_area(self) -> bool:
        return self._in_area(_BASE)

    @condition(
        description="The robot is in the storage half of the base.",
        technical="the agent is in the storage area",
        spoonfed="If you are in the storage area",
    )
    def is_agent_in_storage_area(self) -> bool:
        return self._in_area(_STORAGE)

    @condition(
        description="The robot is in the construction half of the base.",
        technical="the agent is in the construction area",
        spoonfed="If you are in the construction area",
    )
    def is_agent_in_construction_area(self) -> bool:
        return self._in_area(_CONSTRUCTION)

    @condition(
        description="The robot is in the source area, where good parts lie.",
        technical="the agent is in the source area",
        spoonfed="If you are in the source area",
    )
    def is_agent_in_source_area(self) -> bool:
        return self._in_area(_SOURCE)

    @condition(
        description="The robot is in the waste area.",
        technical="the agent is in the waste area",
        spoonfed="If you are in the waste area",
    )
    def is_agent_in_waste_area(self) -> bool:
        return self._in_area(_WASTE)

    @condition(
        description="The robot is carrying a good part.",
        technical="the agent is holding a good part",
        spoonfed="If you are holding a good part",
    )
    def is_agent_holding_good_part(self) -> bool:
        return self._holding(_GOOD)

    @condition(
        description="The robot is carrying a scrap part.",
        technical="the agent is holding a scrap part",
        spoonfed="If you are holding a scrap part",
    )
    def is_agent_holding_scrap_part(self) -> bool:
        return self._holding(_SCRAP)

    @condition(
        description="A good part lies within the robot's pick-up range.",
        technical="a good part is detected",
        spoonfed="If you detect a good part",
    )
    def is_good_part_detected(self) -> bool:
        return self._detect(_GOOD)

    @condition(
        description="A scrap part lies within the robot's pick-up range.",
        technical="a scrap part is detected",
        spoonfed="If you detect a scrap part",
    )
    def is_scrap_part_detected(self) -> bool:
        return self._detect(_SCRAP)

    # -- actuator actions -------------------------------------------------------------------

    @actuator_action(
        description="Pick up a part in range if the robot holds none (after a "
        "detection, a part of the detected type).",
        technical="pick up the part",
        spoonfed="pick up the part",
    )
    def pick_up_part(self) -> bool:
        return self._pick()

    @actuator_action(
        description="Drop the carried part where the robot is.",
        technical="drop the part",
        spoonfed="drop the part you are holding",
    )
    def drop_part(self) -> bool:
        return self._drop()

    # -- state actions ----------------------------------------------------------------------

    @state_action(
        description="Head for the base.",
        technical="seek the base area",
        spoonfed="move towards the base area",
    )
    def state_seek_base_area(self) -> bool:
        return self._set_mode(Mode.BASE)

    @state_action(
        description="Head for the storage half of the base.",
        technical="seek the storage area",
        spoonfed="move towards the storage area",
    )
    def state_seek_storage_area(self) -> bool:
        return self._set_mode(Mode.STORAGE)

    @state_action(
        description="Head for the construction half of the base.",
        technical="seek the construction area",
        spoonfed="move towards the construction area",
    )
    def state_seek_construction_area(self) -> bool:
        return self._set_mode(Mode.CONSTRUCTION)

    @state_action(
        description="Head toward the light, which marks the source area.",
        technical="seek the source area",
        spoonfed="move towards the source area",
    )
    def state_seek_source_area(self) -> bool:
        return self._set_mode(Mode.SOURCE)

    @state_action(
        description="Head away from the light, toward the waste area.",
        technical="seek the waste area",
        spoonfed="move towards the waste area",
    )
    def state_seek_waste_area(self) -> bool:
        return self._set_mode(Mode.WASTE)

    @state_action(
        description="Wander: a new random heading every 20 steps.",
        technical="walk randomly",
        spoonfed="walk around randomly",
    )
    def state_random_walk(self) -> bool:
        return self._set_mode(Mode.WALK)

    @state_action(description="Stop moving.", technical="freeze movement", spoonfed="stop moving")
    def state_movement_freeze(self) -> bool:
        return self._set_mode(Mode.FREEZE)
