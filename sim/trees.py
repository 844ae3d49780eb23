"""Hand-written trees for the paper's tasks (used by tests, the benchmark and examples)."""

from __future__ import annotations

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
    <StateAction>state_movement_freeze</StateAction>
</BehaviorTree>"""
"""A swarm that never moves."""

TREES = {"find": FIND, "clean": CLEAN, "maintain": MAINTAIN, "freeze": FREEZE}
