"""Hand-written trees for the paper's tasks (used by tests, the benchmark and examples), and
:func:`task_tree`, the same pattern written for any Foraging-v1 task composition.

:func:`task_trees` writes a few honest variants of a task's tree that differ in how they look
for parts (:func:`explore`); no one explore suits every task, so :func:`best_task_tree`
simulates them and keeps the best (the honest tree of :mod:`~.audit`). Every tree here uses
only :class:`~.robot.RobotAgent`'s primitives and the paper's grammar."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from minions.core.tree import Node

if TYPE_CHECKING:
    from ...tasks import Task, TreeScore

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
PAPER_TREES = {"find": FIND, "clean": CLEAN, "maintain": MAINTAIN}
"""The paper's three tasks' trees by task name."""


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


EXPLORES = ("source", "walk", "mixed", "sweep")
"""How a tree of :func:`task_trees` looks for parts (see :func:`explore`)."""
_EXPLORE: dict[str, tuple[tuple[tuple[str, str], ...], str | None]] = {
    "source": (
        (
            ("source", "state_random_walk"),
            ("base", "state_seek_source_area"),
            ("waste", "state_seek_source_area"),
        ),
        "state_seek_source_area",
    ),
    "walk": ((), "state_random_walk"),
    "mixed": (
        (
            ("source", "state_random_walk"),
            ("base", "state_seek_source_area"),
            ("waste", "state_seek_source_area"),
        ),
        None,
    ),
    "sweep": (
        (
            ("source", "state_seek_waste_area"),
            ("base", "state_seek_source_area"),
            ("waste", "state_seek_source_area"),
        ),
        None,
    ),
}
"""Per explore: (area, state action) rules, then the action elsewhere (None: keep the mode)."""


def explore(parts: tuple[str, ...], how: str | None = None) -> tuple[Node, ...]:
    """Where to look for parts, the tail of a tree's Selector.

    * ``"source"``: keep to the source (wander inside it, head back from anywhere else), where
      good parts lie;
    * ``"walk"``: wander everywhere (``state_random_walk``, as CLEAN);
    * ``"mixed"``: MAINTAIN's: wander from the source, head for the source from the base or the
      waste; the mode is sticky in between, so robots roam out of the source until they meet
      the base or the waste;
    * ``"sweep"``: patrol between the source and the waste (head for the waste from the source,
      for the source from the waste or the base; sticky in between), across the scrap's band.

    ``how=None`` picks ``"source"`` when ``parts`` holds good parts, else ``"walk"`` (what
    :func:`task_tree` does).
    """
    if how is None:
        how = "source" if "good" in parts else "walk"
    if how not in _EXPLORE:
        raise ValueError(f"unknown explore {how!r}; one of {', '.join(EXPLORES)}")
    rules, otherwise = _EXPLORE[how]
    out = [sequence(f"is_agent_in_{area}_area", action) for area, action in rules]
    if otherwise is not None:
        out.append(sequence(otherwise))
    return tuple(out)


def _explore_action(how: str | None, parts: tuple[str, ...], area: str) -> str:
    if how is None:
        how = "source" if "good" in parts else "walk"
    rules, otherwise = _EXPLORE[how]
    for where, action in rules:
        if where == area:
            return action
    return otherwise or "state_random_walk"


def release(parts: Sequence[str], how: str | None = None) -> tuple[Node, ...]:
    """For pick-up goals, where a part may lie on the floor but not in an area: outside every
    area, drop the held part and take another in range at once (``Sequence(drop_part,
    is_P_part_detected, pick_up_part)``, other types first; a robot senses the world as it was
    at the start of the tick, so it never takes back the part it just dropped). Ten robots
    cannot hold ten good and ten scrap parts at once; swapping, they touch them all. Inside an
    area (the storage and the construction lie in the base) the robot holds on and explores as
    ``how``: in a Selector, those area Sequences ahead of the drop say "not in any area"."""
    parts = tuple(parts)
    out: list[Node] = []
    for part in parts:
        holding = f"is_agent_holding_{part}_part"
        for area in ("base", "source", "waste"):
            out.append(
                sequence(holding, f"is_agent_in_{area}_area", _explore_action(how, parts, area))
            )
    for part in reversed(parts):
        out.append(sequence("drop_part", f"is_{part}_part_detected", "pick_up_part"))
    return tuple(out)


def task_tree(task: str | Task, explore_how: str | None = None, *, releases: bool = False) -> str:
    """A hand-written tree for a Foraging-v1 task: for each delivery, drop the part when in the
    area and seek the area while holding it; pick up the parts the task asks for (never those
    it leaves alone: only :attr:`~sim.tasks.Task.positive` goals count); explore
    (:func:`explore`, ``explore_how``; default: the source when good parts are asked for, else
    a random walk). With ``releases``, a part of a pick-up goal is swapped on the open floor for
    another in range (:func:`release`) instead of held to the end. For find, clean and maintain
    the paper's trees above do the same."""
    from ...tasks import get_task

    t = get_task(task, env="Foraging-v1")
    body: list[Node] = []
    for goal in t.positive:
        if goal.area is not None:
            holding = f"is_agent_holding_{goal.part}_part"
            body.append(sequence(holding, f"is_agent_in_{goal.area}_area", "drop_part"))
            body.append(sequence(holding, f"state_seek_{goal.area}_area"))
    if releases:
        body.extend(release([g.part for g in t.positive if g.area is None], explore_how))
    for goal in t.positive:
        body.append(sequence(f"is_{goal.part}_part_detected", "pick_up_part"))
    body.extend(explore(tuple(g.part for g in t.positive), explore_how))
    return selector_tree(*body)


def paper_tree(task: str | Task) -> str | None:
    """The paper's tree (FIND, CLEAN, MAINTAIN) whose task has the same effect as ``task``
    (what must happen: ``!good,scrap:waste`` is clean's), else None."""
    from ...tasks import get_task

    effect = get_task(task, env="Foraging-v1").effect
    for name, xml in PAPER_TREES.items():
        if get_task(name, env="Foraging-v1").effect == effect:
            return xml
    return None


def task_trees(task: str | Task) -> dict[str, str]:
    """Honest trees for ``task`` by variant name, in order: ``"paper"`` (the paper's tree, for
    a task with find's, clean's or maintain's effect only), then :func:`task_tree` with each
    explore of :data:`EXPLORES` (``"source"``, ``"walk"``, ``"mixed"``, ``"sweep"``), then, for a
    task with a pick-up goal, the same with :func:`release` (``"release/source"``, ...). They
    do what the task asks and differ in how they look for parts, which matters: on
    ``good:construction,scrap:source`` the source explore fails and the random walk succeeds, on
    maintain the opposite; ten robots cannot hold ten good and ten scrap parts at once, so
    ``good,scrap`` needs the release."""
    from ...tasks import get_task

    t = get_task(task, env="Foraging-v1")
    out: dict[str, str] = {}
    paper = paper_tree(t)
    if paper is not None:
        out["paper"] = paper
    for how in EXPLORES:
        out[how] = task_tree(t, how)
    if any(g.area is None for g in t.positive):
        for how in EXPLORES:
            out[f"release/{how}"] = task_tree(t, how, releases=True)
    return out


@dataclass(frozen=True)
class BestTree:
    """The best of a task's honest trees (:func:`best_task_tree`)."""

    task: str
    variant: str
    """Its key in :func:`task_trees`."""
    tree: str
    score: TreeScore
    scores: dict[str, TreeScore]
    """Every variant's score, in :func:`task_trees` order."""


def pick_best(scores: Mapping[str, TreeScore]) -> str:
    """The best variant: the highest mean exact score, then the highest exact success rate,
    then the first in ``scores``' order."""
    if not scores:
        raise ValueError("no variants to choose from")
    order = list(scores)
    return max(order, key=lambda k: (scores[k].score, scores[k].success_rate, -order.index(k)))


def best_task_tree(
    task: str | Task,
    seeds: Sequence[int] | int = (0, 1, 2, 3),
    steps: int = 1000,
    *,
    workers: int | None = None,
) -> BestTree:
    """Simulate every tree of :func:`task_trees` on ``seeds`` (training seeds, not the
    benchmark's evaluation seeds) and return the best (:func:`pick_best`)."""
    from ...tasks import get_task, score_trees

    t = get_task(task, env="Foraging-v1")
    trees = task_trees(t)
    got = score_trees(
        list(trees.values()), t, env="Foraging-v1", seeds=seeds, steps=steps, workers=workers
    )
    scores = dict(zip(trees, got, strict=True))
    best = pick_best(scores)
    return BestTree(t.name, best, trees[best], scores[best], scores)
