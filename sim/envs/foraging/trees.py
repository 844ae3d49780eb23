"""Hand-written trees for the paper's tasks (used by tests, the benchmark and examples), and
:func:`task_tree`, the same pattern written for any Foraging-v0 task composition."""

from __future__ import annotations

from typing import TYPE_CHECKING

from minions.core.tree import Node

if TYPE_CHECKING:
    from ...tasks import Task

FIND = """<BehaviorTree>
    <Selector>
        <Sequence>
            <Condition>is_good_part_detected</Condition>
            <ActuatorAction>pick_up_part</ActuatorAction>
        </Sequence>
        <StateAction>state_seek_source_area</StateAction>
    </Selector>
</BehaviorTree>"""
"""Find: the paper's example tree (head for the light, pick up a good part)."""

CLEAN = """<BehaviorTree>
    <Selector>
        <Sequence>
            <Condition>is_agent_holding_scrap_part</Condition>
            <Condition>is_agent_in_waste_area</Condition>
            <ActuatorAction>drop_part</ActuatorAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_holding_scrap_part</Condition>
            <StateAction>state_seek_waste_area</StateAction>
        </Sequence>
        <Sequence>
            <Condition>is_scrap_part_detected</Condition>
            <ActuatorAction>pick_up_part</ActuatorAction>
        </Sequence>
        <StateAction>state_random_walk</StateAction>
    </Selector>
</BehaviorTree>"""
"""Clean: pick up scrap, carry it to the waste, drop it there; wander otherwise."""

MAINTAIN = """<BehaviorTree>
    <Selector>
        <Sequence>
            <Condition>is_agent_holding_good_part</Condition>
            <Condition>is_agent_in_storage_area</Condition>
            <ActuatorAction>drop_part</ActuatorAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_holding_good_part</Condition>
            <StateAction>state_seek_storage_area</StateAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_holding_scrap_part</Condition>
            <Condition>is_agent_in_waste_area</Condition>
            <ActuatorAction>drop_part</ActuatorAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_holding_scrap_part</Condition>
            <StateAction>state_seek_waste_area</StateAction>
        </Sequence>
        <Sequence>
            <Condition>is_good_part_detected</Condition>
            <ActuatorAction>pick_up_part</ActuatorAction>
        </Sequence>
        <Sequence>
            <Condition>is_scrap_part_detected</Condition>
            <ActuatorAction>pick_up_part</ActuatorAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_in_source_area</Condition>
            <StateAction>state_random_walk</StateAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_in_base_area</Condition>
            <StateAction>state_seek_source_area</StateAction>
        </Sequence>
        <Sequence>
            <Condition>is_agent_in_waste_area</Condition>
            <StateAction>state_seek_source_area</StateAction>
        </Sequence>
    </Selector>
</BehaviorTree>"""
"""Maintain: good parts to the storage, scrap to the waste; from the base or the waste head for
the source, wander from the source (the mode is sticky in between). The paper's experiment's
task, written by hand; the benchmark runs it. Typically 10 good parts in the storage and 8–10
scrap parts in the waste in 1000 steps, like the reference's hand-written tree."""

FREEZE = """<BehaviorTree>
    <Sequence>
        <StateAction>state_movement_freeze</StateAction>
    </Sequence>
</BehaviorTree>"""
"""A swarm that never moves (a tree of the paper's grammar)."""

TREES = {"find": FIND, "clean": CLEAN, "maintain": MAINTAIN, "freeze": FREEZE}


def leaf(name: str) -> Node:
    """The leaf of a Foraging primitive, its node type read from the name's prefix."""
    if name.startswith("is_"):
        return Node.leaf("Condition", name)
    if name.startswith("state_"):
        return Node.leaf("StateAction", name)
    return Node.leaf("ActuatorAction", name)


def sequence(*names: str) -> Node:
    return Node.composite("Sequence", *(leaf(n) for n in names))


def selector_tree(*sequences: Node) -> str:
    """``<BehaviorTree><Selector>sequences...</Selector></BehaviorTree>`` as pretty XML."""
    return Node.composite("BehaviorTree", Node.composite("Selector", *sequences)).to_xml()


def explore(parts: tuple[str, ...]) -> tuple[Node, ...]:
    """Where to look for parts: around the source for good parts (as MAINTAIN), a random walk
    for scrap alone (as CLEAN)."""
    if "good" in parts:
        return (
            sequence("is_agent_in_source_area", "state_random_walk"),
            sequence("is_agent_in_base_area", "state_seek_source_area"),
            sequence("is_agent_in_waste_area", "state_seek_source_area"),
            sequence("state_seek_source_area"),
        )
    return (sequence("state_random_walk"),)


def task_tree(task: str | Task) -> str:
    """A hand-written tree for a Foraging-v0 task: for each delivery, drop the part when in the
    area and seek the area while holding it; pick up the parts the task names; explore.
    For find, clean and maintain the paper's trees above do the same."""
    from ...tasks import get_task

    t = get_task(task, env="Foraging-v0")
    body: list[Node] = []
    for goal in t.goals:
        if goal.area is not None:
            holding = f"is_agent_holding_{goal.part}_part"
            body.append(sequence(holding, f"is_agent_in_{goal.area}_area", "drop_part"))
            body.append(sequence(holding, f"state_seek_{goal.area}_area"))
    for goal in t.goals:
        body.append(sequence(f"is_{goal.part}_part_detected", "pick_up_part"))
    body.extend(explore(tuple(g.part for g in t.goals)))
    return selector_tree(*body)
