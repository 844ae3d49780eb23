"""The zones robot's primitives as mask programs over a whole batch of robots (the fast executor).

Each program takes the set of robots that reach the leaf this tick (a bit mask, see
:mod:`sim.masks`) and returns those for which it succeeded, acting on them only. A condition's
mask is computed once per tick for every robot and cached by the world; modes, brakes and
turns are masks updated during the tick and written back to the world's arrays by
:meth:`~.world.ZonesWorld.end_tick`. The same semantics, one robot at a time, are
:class:`~.robot.ZoneRobot`'s; tests check that both give the same worlds step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...vectorized import Program
from .motion import N_MODES, STATE_MODES

if TYPE_CHECKING:
    from .world import ZonesWorld

CONDITIONS: dict[str, str] = {
    "is_neighbour_near": "near",
    "is_alone": "alone",
    "is_in_north_zone": "north",
    "is_in_south_zone": "south",
    "is_in_east_zone": "east",
    "is_in_west_zone": "west",
    "is_at_home": "home",
    "is_in_hazard": "hazard",
    "is_near_hazard": "near_hazard",
    "is_hazard_ahead": "hazard_ahead",
    "is_wall_ahead": "wall_ahead",
    "is_beacon_visible": "beacon_visible",
    "is_at_beacon": "at_beacon",
}
"""Condition primitive → the world's sensor (:meth:`~.world.ZonesWorld.sense_mask`)."""


def vector_primitives(world: ZonesWorld) -> dict[str, Program]:
    """The 27 primitives of :class:`~.robot.ZoneRobot` as programs over ``world``."""
    w = world
    prims: dict[str, Program] = {}

    def sensor(name: str) -> Program:
        def sense(active: int) -> int:
            return active & w.sense_mask(name)

        return sense

    for prim, name in CONDITIONS.items():
        prims[prim] = sensor(name)

    def stop(active: int) -> int:
        w.v_brake |= active
        return active

    def turn_around(active: int) -> int:
        w.v_flip |= active
        return active

    prims["stop"] = stop
    prims["turn_around"] = turn_around

    def set_mode(mode: int) -> Program:
        others = [k for k in range(N_MODES) if k != mode]

        def state(active: int) -> int:
            modes = w.v_modes
            keep = ~active
            for k in others:
                modes[k] &= keep
            modes[mode] |= active
            return active

        return state

    for name, mode in STATE_MODES.items():
        prims[name] = set_mode(mode)
    return prims
