"""The robot's primitives as mask programs over a whole batch of robots (the fast executor).

Each program takes the set of robots that reach the leaf this tick (a bit mask, see
:mod:`sim.masks`) and returns those for which it succeeded, acting on them only. Sensing
(area membership, detection) is computed once per tick for every robot and cached by the
world; holding, pick-up claims, drops and modes are masks updated in place during the tick and
written back to the world's arrays by :meth:`~.world.ForagingWorld.end_tick`. The same
semantics, one robot at a time, are :class:`sim.robot.RobotAgent`'s; tests check that both give
the same worlds step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...vectorized import Program
from .geometry import AREA_NAMES
from .motion import N_MODES, STATE_MODES

if TYPE_CHECKING:
    from .world import ForagingWorld


def vector_primitives(world: ForagingWorld) -> dict[str, Program]:
    """The 18 primitives of :class:`~sim.robot.RobotAgent` as programs over ``world``."""
    w = world
    prims: dict[str, Program] = {}

    def area(k: int) -> Program:
        def in_area(active: int) -> int:
            return active & w._v_areas()[k]

        return in_area

    for k, name in enumerate(AREA_NAMES):
        prims[f"is_agent_in_{name}_area"] = area(k)

    def holding_good(active: int) -> int:
        return active & w.v_hold_g

    def holding_scrap(active: int) -> int:
        return active & w.v_hold_s

    def good_detected(active: int) -> int:
        found = active & w._v_detect()[0]
        if found:
            w.v_last_g |= found
            w.v_last_s &= ~found
        return found

    def scrap_detected(active: int) -> int:
        found = active & w._v_detect()[1]
        if found:
            w.v_last_s |= found
            w.v_last_g &= ~found
        return found

    def pick_up(active: int) -> int:
        free = active & ~(w.v_hold_g | w.v_hold_s | w.v_picked)
        if not free:
            return 0
        det_g, det_s = w._v_detect()
        last_g, last_s = w.v_last_g, w.v_last_s
        take_g = free & last_g & det_g
        take_s = free & last_s & det_s
        rest = free & ~(last_g | last_s) & (det_g | det_s)
        if rest:
            near = w._v_nearest_good(rest)
            take_g |= near
            take_s |= rest & ~near
        ok = take_g | take_s
        if ok:
            w.v_claim_g |= take_g
            w.v_claim_s |= take_s
            w.v_hold_g |= take_g
            w.v_hold_s |= take_s
            w.v_picked |= ok
        return ok

    def drop(active: int) -> int:
        ok = active & (w.v_hold_g | w.v_hold_s)
        if ok:
            w.v_drop_claim |= ok & w.v_picked
            w.v_drop_init |= ok & ~w.v_picked
            w.v_hold_g &= ~ok
            w.v_hold_s &= ~ok
        return ok

    prims["is_agent_holding_good_part"] = holding_good
    prims["is_agent_holding_scrap_part"] = holding_scrap
    prims["is_good_part_detected"] = good_detected
    prims["is_scrap_part_detected"] = scrap_detected
    prims["pick_up_part"] = pick_up
    prims["drop_part"] = drop

    def set_mode(mode: int) -> Program:
        def state(active: int) -> int:
            modes = w.v_modes
            keep = ~active
            for k in range(N_MODES):
                modes[k] &= keep
            modes[mode] |= active
            return active

        return state

    for name, mode in STATE_MODES.items():
        prims[name] = set_mode(mode)
    return prims
