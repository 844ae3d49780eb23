"""The zones world's words: how a prompt may name its places and ask for each goal.

The dataset templates (:mod:`trainers.datasets.templates`) know no environment; they put the
clauses written here into their frames. :func:`clauses` writes one clause per goal of a task in
a prompt style, choosing among the phrasings below; places are named by the arena's geography as
well as by name (the north zone is also "the zone along the top edge"), since a user describes
where things are as often as they name them. These are words, not trees: nothing here says which
primitives a goal needs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from ...phrases import check_style

Pick = Callable[[Sequence[str]], str]

PLACES: dict[str, tuple[str, ...]] = {
    "north": (
        "the north zone",
        "the northern zone",
        "the zone at the top",
        "the zone along the top edge",
        "the north area",
        "the zone up north",
    ),
    "south": (
        "the south zone",
        "the southern zone",
        "the zone at the bottom",
        "the zone along the bottom edge",
        "the south area",
        "the zone down south",
    ),
    "east": (
        "the east zone",
        "the eastern zone",
        "the zone on the right",
        "the zone along the right-hand edge",
        "the east area",
        "the zone out east",
    ),
    "west": (
        "the west zone",
        "the western zone",
        "the zone on the left",
        "the zone along the left-hand edge",
        "the west area",
        "the zone out west",
    ),
    "home": (
        "home",
        "the nest",
        "the home nest",
        "the round nest in the south-west corner",
        "the home area",
        "the corner nest",
    ),
    "beacon": ("the beacon", "the beacon in the corner", "the light of the beacon"),
    "arena": ("the whole arena", "the entire arena", "every part of the arena", "the full arena"),
    "hazard": (
        "the hazard",
        "the hazard zone",
        "the danger area in the centre",
        "the dangerous middle of the arena",
        "the central hazard",
        "the round hazard",
    ),
}
"""Names of each place a goal may target."""

_AT = {"home": "at home"}
"""Where a plain "in {place}" reads wrong."""

# clause templates per (kind, style); {p} is a place's name, {at} "in {p}" (or "at home")
_CLAUSES: dict[tuple[str, str], tuple[str, ...]] = {
    ("aggregate", "layman"): (
        "gather {at}",
        "meet up {at}",
        "all go to {p} and stay there",
        "come together {at}",
        "assemble {at}",
        "group up {at} and wait",
        "crowd together {at}",
        "head for {p} and huddle there",
    ),
    ("aggregate", "technical"): (
        "aggregate {at}",
        "converge on {p} and hold position",
        "every agent ends {at}, clustered and stopped",
        "seek {p}, then remain stationary there",
        "aggregation target: {p}",
    ),
    ("aggregate", "spoonfed"): (
        "Head for {p}. Once there, stay put.",
        "Drive to {p}. Wait there with the others.",
        "Go to {p} and do not leave it.",
        "Make your way to {p}. Stop when you get there.",
    ),
    ("disperse", "layman"): (
        "spread out",
        "scatter and stay where you end up",
        "get away from each other and then stop",
        "fan out across the arena and hold still",
        "keep your distance from one another",
        "spread apart and park",
    ),
    ("disperse", "technical"): (
        "disperse: maximise the distance to the nearest neighbour, then hold position",
        "dispersion with every agent stationary at the end",
        "increase the spacing between agents, then stop",
        "move away from neighbours until isolated, then remain still",
    ),
    ("disperse", "spoonfed"): (
        "If another robot is close, move away from it. When nobody is near, stop.",
        "Back away from your neighbours. Once you are on your own, stay still.",
        "Keep away from the others. Stop moving when you are alone.",
    ),
    ("cover", "layman"): (
        "patrol {p}",
        "keep roaming around {p}",
        "sweep {p} again and again",
        "wander all over {p}",
        "keep watch over {p} by moving through it",
        "go over every bit of {p}",
    ),
    ("cover", "technical"): (
        "cover {p}: visit all of it and remain inside",
        "patrol {p} with a random walk inside it",
        "coverage of {p}, agents kept within it",
        "visit every cell of {p} and stay there",
    ),
    ("cover", "spoonfed"): (
        "Go to {p}. Inside it, wander about at random. Do not leave it.",
        "Head for {p}. Once inside, keep moving around it.",
        "Reach {p}, then roam around inside it without stopping.",
    ),
    ("explore", "layman"): (
        "explore {p}",
        "roam everywhere",
        "visit every corner of the arena",
        "search {p} from end to end",
        "wander across {p}",
        "go all over the place",
    ),
    ("explore", "technical"): (
        "cover {p}: maximise the share of cells visited",
        "exploration of {p}",
        "visit as much of {p} as possible",
        "arena coverage: spread out and keep moving",
    ),
    ("explore", "spoonfed"): (
        "Move around at random. When another robot is close, go the other way.",
        "Keep wandering. Stay apart from the others so you see different places.",
        "Roam about. Do not follow the others; go where they are not.",
    ),
    ("flock", "layman"): (
        "move together as a flock",
        "stay together and keep moving as one group",
        "travel as a pack",
        "swarm around together, all heading the same way",
        "flock like birds",
        "keep the group tight and on the move",
    ),
    ("flock", "technical"): (
        "flocking: align headings, keep cohesion, keep moving",
        "move as one cohesive, aligned group",
        "collective motion with aligned headings",
        "align with neighbours and stay close while moving",
    ),
    ("flock", "spoonfed"): (
        "Stay close to your neighbours. Face the way they are heading. Keep moving.",
        "Steer toward the others. Match their direction. Never stop.",
        "Keep near the group. Turn the same way as your neighbours and keep going.",
    ),
    ("avoid", "layman"): (
        "never enter {p}",
        "keep clear of {p}",
        "keep away from {p}",
        "do not drive into {p}",
        "steer around {p}",
        "never set a wheel in {p}",
        "do not go anywhere near {p}",
    ),
    ("avoid", "technical"): (
        "constraint: zero entries into {p}",
        "{p} is forbidden",
        "no agent may enter {p} at any time",
        "avoid {p} throughout",
    ),
    ("avoid", "spoonfed"): (
        "If {p} is close, turn away from it.",
        "Never go inside {p}. Turn around when it is near.",
        "When you get near {p}, move away from it.",
    ),
}


def _kind(goal: Any) -> str:
    return "explore" if goal.kind == "cover" and goal.target == "arena" else goal.kind


def clause(goal: Any, style: str, pick: Pick) -> str:
    """One clause asking for ``goal`` (a :class:`~.tasks.ZoneGoal`) in ``style``."""
    check_style(style)
    options = _CLAUSES[(_kind(goal), style)]
    place = pick(PLACES[goal.target]) if goal.target else ""
    at = _AT.get(goal.target or "", f"in {place}")
    if (goal.target == "home" and place != "home") or goal.target == "beacon":
        at = f"at {place}"
    elif place == "home":
        place = "the home area"
    return pick(options).format(p=place, at=at)


def clauses(task: Any, style: str, pick: Pick) -> list[str]:
    """One clause per goal of ``task`` (a :class:`~.tasks.ZoneTask`; the positive goal first)
    in ``style``."""
    return [clause(g, style, pick) for g in (task.positive, *task.constraints)]


def subtasks(task: Any) -> list[str]:
    """The simpler tasks a composed task (a :class:`~.tasks.ZoneTask`) is made of: its
    positive goal alone."""
    return [str(task.positive)] if task.constraints else []
