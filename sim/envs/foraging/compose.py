"""Readable foraging trees composed from a task's goals: the foraging robot's composer.

For a task's (part, area) goals this writes the trees a person would: one Selector whose
children are, for each goal in the task's order,

* a delivery goal ``(part, area)``: ``holding part & in area → drop`` and ``holding part → seek
  area``;
* every goal: ``part detected → pick up``;
* last, a way to look for parts (:data:`TAILS`: a random walk, heading for the source, both by
  where the robot is, or a sweep between the source and the waste),

so trees of different tasks share their pieces and a task's words name them. Names come from the
agent's primitives through patterns (:class:`Names`), so another agent that names its
primitives the same way gets trees too; one that does not gets a :class:`~minions.ConfigError`
naming the missing primitive. ``ForagingEnv.composed_trees``
serves them to the datasets (:mod:`trainers.datasets.compose` simulates them and keeps those
that work).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from minions.core.errors import ConfigError

Tail = tuple[tuple[str, ...], ...]
"""The last children of a composed tree: Sequences of leaf names (a one-name Sequence is written
as the bare leaf)."""

TAILS: tuple[Tail, ...] = (
    (("state_random_walk",),),
    (
        ("is_agent_in_source_area", "state_random_walk"),
        ("is_agent_in_base_area", "state_seek_source_area"),
        ("is_agent_in_waste_area", "state_seek_source_area"),
    ),
    (("state_seek_source_area",),),
    (
        ("is_agent_in_source_area", "state_seek_waste_area"),
        ("is_agent_in_base_area", "state_seek_source_area"),
        ("is_agent_in_waste_area", "state_seek_source_area"),
    ),
)
"""How to look for parts, tried in this order (ties go to the earlier one, so tasks share tails):
wander; wander around the source and head back to it from the base or the waste (the hand-written
maintain tree's explore, ``sim/envs/foraging/trees.py``); head for the source; sweep between the
source and the waste, across the scrap's band (what a task with both part types and a base
target needs to find its scrap). A tail the agent lacks a primitive of is skipped."""


@dataclass(frozen=True)
class Names:
    """Primitive name patterns (``{part}``, ``{area}`` filled in)."""

    holding: str = "is_agent_holding_{part}_part"
    inside: str = "is_agent_in_{area}_area"
    seek: str = "state_seek_{area}_area"
    detected: str = "is_{part}_part_detected"
    pick: str = "pick_up_part"
    drop: str = "drop_part"


def _leaf(kind: str, name: str) -> str:
    return f"<{kind}>{name}</{kind}>"


def _seq(*leaves: str) -> str:
    return "<Sequence>" + "".join(leaves) + "</Sequence>"


def candidates(
    goals: Sequence[tuple[str, str | None]],
    primitives: Any,
    *,
    names: Names = Names(),
    tails: Sequence[Tail] = TAILS,
) -> list[str]:
    """Compact XML trees for ``goals`` (see the module docstring), the canonical one first:
    goals in order, pick-ups in goal order, the first tail the agent has."""
    if not goals:
        raise ConfigError("a task with no goals has no composed tree")

    def need(name: str) -> str:
        prim = primitives.get(name)
        if prim is None:
            raise ConfigError(f"composed trees need the primitive {name!r}; the agent lacks it")
        return _leaf(prim.node_type, name)

    deliver, picks = [], []
    for part, area in goals:
        if area is not None:
            hold = need(names.holding.format(part=part))
            deliver.append(_seq(hold, need(names.inside.format(area=area)), need(names.drop)))
            deliver.append(_seq(hold, need(names.seek.format(area=area))))
        picks.append(_seq(need(names.detected.format(part=part)), need(names.pick)))
    moves = []
    for tail in tails:
        if all(primitives.get(n) is not None for seq in tail for n in seq):
            moves.append(
                "".join(
                    need(seq[0]) if len(seq) == 1 else _seq(*(need(n) for n in seq)) for seq in tail
                )
            )
    if not moves:
        names_ = sorted({n for tail in tails for seq in tail for n in seq})
        raise ConfigError(f"composed trees need the primitives of one tail among {names_}")
    orders = [picks] if len(picks) < 2 else [picks, picks[::-1]]
    out: list[str] = []
    for move in moves:
        for order in orders:
            body = "".join([*deliver, *order, move])
            xml = f"<BehaviorTree><Selector>{body}</Selector></BehaviorTree>"
            if xml not in out:
                out.append(xml)
    return out
