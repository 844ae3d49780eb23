"""Hand-written trees, one per ``Zones-v0`` task, that prove each task solvable (the ceiling).

**Not training data.** These trees exist so that the tests and :mod:`~.floors` can show that
every task, the suite's test tasks above all, can be done exactly with the robot's primitives
and the project's default grammar; a dataset or trainer must not read them (the suite's test
tasks are held out, see :mod:`~.suite`).

Every tree is a rule list (the default grammar's shape): a Selector of Sequences, each some
conditions then actions, with an optional last action. :func:`rules` writes one.
"""

from __future__ import annotations

from collections.abc import Sequence

from minions.core.primitives import primitives_of
from minions.core.tree import Node, to_xml

from .robot import ZoneRobot

Rule = tuple[Sequence[str], Sequence[str]]
"""(conditions, actions) of one Sequence."""

_TYPES = {p.name: p.node_type for p in primitives_of(ZoneRobot)}


def rules(*rows: Rule, default: str | None = None) -> str:
    """The XML of a Selector of ``rows`` (each a Sequence of conditions then actions) and an
    optional ``default`` action last."""
    kids = [
        Node.composite("Sequence", *(Node.leaf(_TYPES[n], n) for n in (*conds, *acts)))
        for conds, acts in rows
    ]
    if default is not None:
        kids.append(Node.leaf(_TYPES[default], default))
    return to_xml(Node.composite("BehaviorTree", Node.composite("Selector", *kids)))


AVOID: Rule = (("is_near_hazard",), ("state_flee_hazard",))
"""Skirt the hazard: near it, flee (sideways and away); the other rules run elsewhere."""
ESCAPE: Rule = (("is_in_hazard",), ("state_flee_hazard",))
"""Leave the hazard when in it (no task may end with robots there)."""


def _aggregate(target: str, avoid: bool) -> str:
    first = [AVOID] if avoid else []
    if target == "beacon":
        return rules(
            *first,
            (("is_beacon_visible",), ("state_seek_beacon",)),
            ((), ("state_follow_wall",)),
        )
    seek = "state_seek_home" if target == "home" else f"state_seek_{target}_zone"
    return rules(*first, ((), (seek,)))


def _cover(target: str, avoid: bool) -> str:
    first = [AVOID] if avoid else []
    if target == "arena":
        first = first or [ESCAPE]
        return rules(
            *first,
            (("is_alone",), ("state_random_walk",)),
            ((), ("state_move_away_from_neighbours",)),
        )
    return rules(
        *first,
        ((f"is_in_{target}_zone",), ("state_random_walk",)),
        ((), (f"state_seek_{target}_zone",)),
    )


def _disperse(avoid: bool) -> str:
    first = [AVOID] if avoid else [ESCAPE]
    return rules(*first, (("is_alone",), ("stop",)), ((), ("state_move_away_from_neighbours",)))


def _flock(avoid: bool) -> str:
    first = [AVOID] if avoid else []
    return rules(
        *first,
        (("is_neighbour_near",), ("state_align_with_neighbours",)),
        ((), ("state_move_toward_neighbours",)),
    )


def oracle(task: str) -> str:
    """The hand-written tree for a task name (see :mod:`~.tasks`)."""
    from .tasks import get_task

    t = get_task(task)
    goal, avoid = t.positive, bool(t.constraints)
    if goal.kind == "aggregate":
        return _aggregate(goal.target or "", avoid)
    if goal.kind == "cover":
        return _cover(goal.target or "", avoid)
    if goal.kind == "disperse":
        return _disperse(avoid)
    return _flock(avoid)


def oracles() -> dict[str, str]:
    """Every registered task's hand-written tree, by task name."""
    from .tasks import list_tasks

    return {t.name: oracle(t.name) for t in list_tasks()}
