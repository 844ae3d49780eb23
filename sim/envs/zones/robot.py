"""The zones robot: its sensors and motions as primitives, one robot at a time (the reference).

``ZoneRobot`` (``sim.envs.zones.robot:ZoneRobot``) has 13 conditions (where it is, what its
neighbour, hazard, wall and beacon sensors report), 2 actuator actions (``stop``,
``turn_around``: this step only) and 12 state actions (sticky motion modes, see
:mod:`~.motion`). Its primitive set (names, node types, descriptions, technical and spoon-fed
phrasings) is what prompts, grammars and the validator read; the project's default grammar
works with it unchanged. An instance is a view of robot ``index`` of a
:class:`~.world.ZonesWorld`; its methods are the reference semantics, computed for that robot
alone. The fast executor runs the same primitives as mask programs over every robot
(:mod:`~.swarm`); tests check that the two agree step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from minions.core.errors import ExecutionError
from minions.core.primitives import actuator_action, condition, state_action

from .geometry import AREAS, HAZARD, SIDE
from .motion import (
    BEACON_NEAR,
    BEACON_RANGE,
    HAZARD_MARGIN,
    LOOKAHEAD,
    NEAR_RADIUS,
    SENSE_RADIUS,
    Mode,
)

if TYPE_CHECKING:
    from .world import ZonesWorld


class ZoneRobot:
    """A robot with a position and heading sensor, a neighbour sensor (range
    :data:`~.motion.SENSE_RADIUS`), a forward hazard and wall sensor and a beacon receiver."""

    def __init__(self, world: ZonesWorld | None = None, index: int = 0) -> None:
        self._world = world
        self.index = index

    @property
    def world(self) -> ZonesWorld:
        if self._world is None:
            raise ExecutionError(
                "this ZoneRobot is not attached to a world; make it with ZoneRobot(world, index)"
            )
        return self._world

    # -- the reference semantics, for robot ``index`` ---------------------------------------

    def _xy(self) -> tuple[float, float]:
        z = self.world.z[self.index]
        return float(z.real), float(z.imag)

    def _heading(self) -> tuple[float, float]:
        h = self.world.h[self.index]
        return float(h.real), float(h.imag)

    def _in(self, name: str) -> bool:
        x, y = self._xy()
        return bool(AREAS[name].contains(np.array([x]), np.array([y]))[0])

    def _neighbour_d2(self) -> npt.NDArray[np.float64]:
        """Squared distances to the robots of this one's simulation (infinite to itself)."""
        w, g = self.world, self.index
        mates = w.z[w.sim_slice(g // w.agents)]
        x, y = self._xy()
        dx = mates.real - x
        dy = mates.imag - y
        d2 = dx * dx + dy * dy
        d2[g % w.agents] = np.inf
        return d2

    def _beacon_d2(self) -> float:
        w = self.world
        b = w.beacon[self.index // w.agents]
        x, y = self._xy()
        dx = float(b.real) - x
        dy = float(b.imag) - y
        return dx * dx + dy * dy

    def _set_mode(self, mode: Mode) -> bool:
        self.world.ref_set_mode(self.index, mode)
        return True

    # -- conditions -------------------------------------------------------------------------

    @condition(
        description="Another robot is very close (within 8 units, about two robot lengths).",
        technical="a neighbour is near",
        spoonfed="If another robot is right next to you",
    )
    def is_neighbour_near(self) -> bool:
        return bool((self._neighbour_d2() <= NEAR_RADIUS * NEAR_RADIUS).any())

    @condition(
        description="No other robot is within the neighbour sensor's range (40 units).",
        technical="the agent is alone",
        spoonfed="If you see no other robot around you",
    )
    def is_alone(self) -> bool:
        return not bool((self._neighbour_d2() <= SENSE_RADIUS * SENSE_RADIUS).any())

    @condition(
        description="The robot is in the north zone (the middle of the top edge).",
        technical="the agent is in the north zone",
        spoonfed="If you are in the north zone",
    )
    def is_in_north_zone(self) -> bool:
        return self._in("north")

    @condition(
        description="The robot is in the south zone (the middle of the bottom edge).",
        technical="the agent is in the south zone",
        spoonfed="If you are in the south zone",
    )
    def is_in_south_zone(self) -> bool:
        return self._in("south")

    @condition(
        description="The robot is in the east zone (the middle of the right edge).",
        technical="the agent is in the east zone",
        spoonfed="If you are in the east zone",
    )
    def is_in_east_zone(self) -> bool:
        return self._in("east")

    @condition(
        description="The robot is in the west zone (the middle of the left edge).",
        technical="the agent is in the west zone",
        spoonfed="If you are in the west zone",
    )
    def is_in_west_zone(self) -> bool:
        return self._in("west")

    @condition(
        description="The robot is at home, the round nest in the south-west corner.",
        technical="the agent is at home",
        spoonfed="If you are at home",
    )
    def is_at_home(self) -> bool:
        return self._in("home")

    @condition(
        description="The robot is inside the hazard, the round danger area in the centre of "
        "the arena.",
        technical="the agent is in the hazard",
        spoonfed="If you are inside the hazard",
    )
    def is_in_hazard(self) -> bool:
        return self._in("hazard")

    @condition(
        description="The robot is within 10 units of the hazard's edge, or inside it.",
        technical="the agent is near the hazard",
        spoonfed="If you are close to the hazard",
    )
    def is_near_hazard(self) -> bool:
        x, y = self._xy()
        dx = x - HAZARD.cx
        dy = y - HAZARD.cy
        reach = HAZARD.r + HAZARD_MARGIN
        return dx * dx + dy * dy < reach * reach

    @condition(
        description="The hazard lies on the robot's path within the next 15 units (true inside "
        "it too).",
        technical="the hazard is ahead",
        spoonfed="If the hazard is in front of you",
    )
    def is_hazard_ahead(self) -> bool:
        x, y = self._xy()
        hx, hy = self._heading()
        s = min(max(hx * (HAZARD.cx - x) + hy * (HAZARD.cy - y), 0.0), LOOKAHEAD)
        qx = x + s * hx - HAZARD.cx
        qy = y + s * hy - HAZARD.cy
        return qx * qx + qy * qy < HAZARD.r * HAZARD.r

    @condition(
        description="A wall lies on the robot's path within the next 15 units.",
        technical="a wall is ahead",
        spoonfed="If a wall is in front of you",
    )
    def is_wall_ahead(self) -> bool:
        x, y = self._xy()
        hx, hy = self._heading()
        ax = x + LOOKAHEAD * hx
        ay = y + LOOKAHEAD * hy
        return ax < 0.0 or ax > SIDE or ay < 0.0 or ay > SIDE

    @condition(
        description="The beacon (in one of the corners home leaves free) is within the "
        "receiver's range of 100 units.",
        technical="the beacon is visible",
        spoonfed="If you can see the beacon",
    )
    def is_beacon_visible(self) -> bool:
        return self._beacon_d2() <= BEACON_RANGE * BEACON_RANGE

    @condition(
        description="The robot is at the beacon (within 15 units of it).",
        technical="the agent is at the beacon",
        spoonfed="If you are at the beacon",
    )
    def is_at_beacon(self) -> bool:
        return self._beacon_d2() <= BEACON_NEAR * BEACON_NEAR

    # -- actuator actions -------------------------------------------------------------------

    @actuator_action(
        description="Brake: do not move this step (the motion mode is kept).",
        technical="stop",
        spoonfed="stop where you are",
    )
    def stop(self) -> bool:
        self.world.ref_brake(self.index)
        return True

    @actuator_action(
        description="Turn around: reverse the heading before this step's motion.",
        technical="turn around",
        spoonfed="turn around",
    )
    def turn_around(self) -> bool:
        self.world.ref_flip(self.index)
        return True

    # -- state actions ----------------------------------------------------------------------

    @state_action(
        description="Head for the centre of the north zone.",
        technical="seek the north zone",
        spoonfed="move towards the north zone",
    )
    def state_seek_north_zone(self) -> bool:
        return self._set_mode(Mode.NORTH)

    @state_action(
        description="Head for the centre of the south zone.",
        technical="seek the south zone",
        spoonfed="move towards the south zone",
    )
    def state_seek_south_zone(self) -> bool:
        return self._set_mode(Mode.SOUTH)

    @state_action(
        description="Head for the centre of the east zone.",
        technical="seek the east zone",
        spoonfed="move towards the east zone",
    )
    def state_seek_east_zone(self) -> bool:
        return self._set_mode(Mode.EAST)

    @state_action(
        description="Head for the centre of the west zone.",
        technical="seek the west zone",
        spoonfed="move towards the west zone",
    )
    def state_seek_west_zone(self) -> bool:
        return self._set_mode(Mode.WEST)

    @state_action(
        description="Head for the centre of home.",
        technical="seek home",
        spoonfed="go home",
    )
    def state_seek_home(self) -> bool:
        return self._set_mode(Mode.HOME)

    @state_action(
        description="Head for the beacon while it is visible; keep going straight otherwise.",
        technical="seek the beacon",
        spoonfed="move towards the beacon",
    )
    def state_seek_beacon(self) -> bool:
        return self._set_mode(Mode.BEACON)

    @state_action(
        description="Head for the centroid of the neighbours in range; keep going straight "
        "when there are none.",
        technical="move toward the neighbours",
        spoonfed="move towards the other robots",
    )
    def state_move_toward_neighbours(self) -> bool:
        return self._set_mode(Mode.TOWARD)

    @state_action(
        description="Move straight away from the centroid of the neighbours in range; stand "
        "still when there are none.",
        technical="move away from the neighbours",
        spoonfed="move away from the other robots",
    )
    def state_move_away_from_neighbours(self) -> bool:
        return self._set_mode(Mode.AWAY)

    @state_action(
        description="Steer to the mean heading of the robot and its neighbours in range.",
        technical="align with the neighbours",
        spoonfed="move in the same direction as the robots around you",
    )
    def state_align_with_neighbours(self) -> bool:
        return self._set_mode(Mode.ALIGN)

    @state_action(
        description="Run clockwise along the nearest wall (going to it first).",
        technical="follow the wall",
        spoonfed="follow the wall",
    )
    def state_follow_wall(self) -> bool:
        return self._set_mode(Mode.WALL)

    @state_action(
        description="Wander: a new random heading every 20 steps, bouncing off the walls.",
        technical="walk randomly",
        spoonfed="walk around randomly",
    )
    def state_random_walk(self) -> bool:
        return self._set_mode(Mode.WALK)

    @state_action(
        description="Move away from the hazard, veering to the side the robot was heading, so "
        "that it skirts the hazard.",
        technical="flee the hazard",
        spoonfed="move away from the hazard",
    )
    def state_flee_hazard(self) -> bool:
        return self._set_mode(Mode.FLEE)
