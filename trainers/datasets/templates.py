"""Task prompts written from a task's composition, in the three styles, many phrasings each.

A task is a tuple of goals ``(part, area)`` (area None: pick the part up; otherwise deliver it
there). A prompt is assembled from word lists (part nouns, area names), a clause per goal (a verb
phrase in layman style, a logical clause in technical style, a few steps in spoon-fed style) and
a frame that joins the clauses, all drawn with a seeded generator. Goals of a task are written in
a random order; a part type the task leaves alone (``!scrap``) gets a clause of its own ("leave
the scrap alone"). Every prompt is checked against the evaluation prompts
(:mod:`trainers.datasets.leakage`: the paper's nine and the benchmark suites' test prompts) and
dropped when it is a near-copy of one or shares a run of five words with one. The frames do not
reuse the paper's sentences ("Your task is to ...", "If you are holding a ... and you are in
...").

Words for parts and areas the tables do not know come from their names (``"widget"`` →
``"widget parts"``, ``"dock"`` → ``"the dock area"``), so tasks of other environments get
prompts too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from minions import ConfigError

from . import leakage

STYLES = ("layman", "technical", "spoonfed")

# -- words -------------------------------------------------------------------------------------

_PLURAL = {
    "good": ("good parts", "good pieces", "the good parts", "good items", "intact parts"),
    "scrap": ("scrap parts", "the scrap parts", "scrap pieces", "pieces of scrap", "broken parts"),
}
_SINGULAR = {
    "good": ("a good part", "a good piece", "a good item"),
    "scrap": ("a scrap part", "a piece of scrap", "a scrap piece"),
}
_AREA = {
    "base": ("the base", "the base area", "the home base"),
    "storage": ("the storage", "the storage area", "the storage zone"),
    "construction": ("the construction area", "the construction site", "the construction zone"),
    "source": ("the source", "the source area", "the area around the light"),
    "waste": ("the waste", "the waste area", "the waste zone", "the dump"),
}


def _plural(part: str) -> tuple[str, ...]:
    return _PLURAL.get(part, (f"{part} parts", f"the {part} parts"))


def _singular(part: str) -> tuple[str, ...]:
    return _SINGULAR.get(part, (f"a {part} part",))


def _area(area: str) -> tuple[str, ...]:
    return _AREA.get(area, (f"the {area} area", f"the {area}"))


# -- clauses per goal: (part, area) -> text, with {pl} {sg} {area} filled in --------------------

_LAYMAN_PICK = (
    "pick up {pl}",
    "collect {pl}",
    "grab any {pl} you come across",
    "go looking for {pl} and lift them",
    "gather up {pl}",
    "get hold of {pl}",
    "locate {pl} and grab them",
    "search for {pl} and collect them",
)
_LAYMAN_DELIVER = (
    "bring {pl} to {area}",
    "carry {pl} to {area}",
    "take {pl} over to {area}",
    "move {pl} into {area}",
    "collect {pl} and drop them off in {area}",
    "gather {pl} and leave them in {area}",
    "haul {pl} to {area}",
    "deliver {pl} to {area}",
    "put {pl} in {area}",
    "get {pl} into {area}",
    "pick up {pl} and unload them at {area}",
)
_LAYMAN_ONE = (
    "{G}.",
    "Please {g}.",
    "I want you to {g}.",
    "Can you {g}?",
    "The job: {g}.",
    "{G}, as many as you can.",
    "Robots, {g}.",
    "Go and {g}.",
    "{G} and keep at it.",
    "We need you to {g}.",
)
_LAYMAN_MANY = (
    "{G1} and {g2}.",
    "{G1}, and also {g2}.",
    "Please {g1}; meanwhile, {g2}.",
    "Two jobs: {g1}, and {g2}.",
    "I need you to {g1} and to {g2}.",
    "{G1}. Also {g2}.",
    "{G1}, and at the same time {g2}.",
    "The job: {g1} and {g2}.",
    "Robots, {g1}, and {g2} too.",
)

_TECH_PICK = (
    "run pick-up on the part if {sg} is detected",
    "on detecting {sg}, pick up the part",
    "search for {pl} and pick up the part when {sg} is detected",
    "pick up {sg} whenever one is detected",
    "detect {pl} and pick them up",
)
_TECH_DELIVER = (
    "pick up {sg} when one is detected, seek {area} while holding it, and drop the part in {area}",
    "if {sg} is detected pick up the part; if holding {sg}, seek {area}; "
    "if holding {sg} and in {area}, drop the part",
    "when holding {sg}, seek {area} and drop the part once in {area}; "
    "otherwise pick up {sg} if one is detected",
    "collect {pl} and, whenever the agent holds one, seek {area} and drop it in {area}",
    "pick up detected {pl}, then seek {area} and drop each part there",
    "transport {pl} to {area}: pick up when detected, seek {area} when holding, "
    "drop when inside {area}",
)
_TECH_ONE = (
    "Objective: {g}.",
    "Behaviour wanted: {g}.",
    "The swarm's job: {g}.",
    "Task: {g}.",
    "Required behaviour: {g}.",
)
_TECH_MANY = (
    "Objective: {g1}; also {g2}.",
    "Behaviour wanted: {g1}, and {g2}.",
    "The swarm's job: {g1}; in addition, {g2}.",
    "Task: {g1}; and {g2}.",
    "Two behaviours: {g1}; {g2}.",
    "Required behaviour: {g1}; then also {g2}.",
)

_SPOON_INTRO = (
    "Steps for each robot.",
    "Follow these steps.",
    "Here is what to do, step by step.",
    "Do the following.",
    "Read these steps carefully.",
    "Each robot should do this.",
)
_SPOON_EXPLORE = (
    "Move around the arena to look for parts.",
    "Explore the environment.",
    "Search the arena for parts.",
    "Look around for parts.",
    "Keep moving to find parts.",
    "",
)
_SPOON_PICK = (
    "Spot {sg}? Lift it.",
    "When you see {sg}, lift it.",
    "Whenever {sg} is close to you, grab it.",
    "Pick up {sg} as soon as you detect one.",
    "As soon as {sg} is in range, take it.",
)
_SPOON_CARRY = (
    "Holding {sg} means heading for {area}.",
    "While you carry {sg}, head for {area}.",
    "Once you have {sg}, go to {area}.",
    "Carrying {sg}? Travel to {area}.",
    "With {sg} in your gripper, make your way to {area}.",
)
_SPOON_DROP = (
    "Inside {area} with {sg}, release it.",
    "When you reach {area} with {sg}, drop it there.",
    "Drop the part once you are inside {area}.",
    "Inside {area}, let go of the part.",
    "Put the part down when you arrive in {area}.",
)
_LAYMAN_LEAVE = (
    "leave {pl} alone",
    "do not touch {pl}",
    "ignore {pl}",
    "keep your hands off {pl}",
    "let {pl} be",
)
_TECH_LEAVE = (
    "never pick up {sg}",
    "pick-up is forbidden for {pl}",
    "{pl} must never be picked up",
    "do not pick up {pl}",
)
_SPOON_LEAVE = (
    "Never pick up {sg}.",
    "Leave {pl} where they lie.",
    "Do not touch {pl}.",
    "Ignore {pl} completely.",
)
_SPOON_OUTRO = ("", "Repeat this until the end.", "Keep doing this.", "Then start again.")


# -- assembling ---------------------------------------------------------------------------------


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


@dataclass
class _Pick:
    rng: np.random.Generator

    def __call__(self, options: Sequence[str]) -> str:
        return options[int(self.rng.integers(len(options)))]


def _words(pick: _Pick, part: str, area: str | None) -> dict[str, str]:
    return {
        "pl": pick(_plural(part)),
        "sg": pick(_singular(part)),
        "area": pick(_area(area)) if area is not None else "",
    }


def _frame(pick: _Pick, one: Sequence[str], many: Sequence[str], clauses: list[str]) -> str:
    # a clause that opens with a condition cannot follow "to": "Your task is to if ..."
    conditional = clauses[0].startswith(("if ", "when "))
    if len(clauses) == 1:
        frames = [f for f in one if not (conditional and "to {g}" in f)] or list(one)
        return pick(frames).format(g=clauses[0], G=_cap(clauses[0]))
    head = ", ".join(clauses[:-1])
    frames = [f for f in many if not (conditional and "to {g1}" in f)] or list(many)
    return pick(frames).format(g1=head, G1=_cap(head), g2=clauses[-1])


def write_prompt(
    goals: Sequence[tuple[str, str | None]],
    style: str,
    rng: np.random.Generator,
    leave: Sequence[str] = (),
) -> str:
    """One prompt for ``goals`` in ``style``, drawn with ``rng``; ``leave`` names part types
    the task says to leave alone."""
    if style not in STYLES:
        raise ConfigError(f"unknown prompt style {style!r}; choose one of: {', '.join(STYLES)}")
    if not goals:
        raise ConfigError("a task needs at least one goal")
    pick = _Pick(rng)
    order = [goals[i] for i in rng.permutation(len(goals))]
    if style == "spoonfed":
        steps = [pick(_SPOON_INTRO), pick(_SPOON_EXPLORE)]
        for part, area in order:
            w = _words(pick, part, area)
            steps.append(pick(_SPOON_PICK).format(**w))
            if area is not None:
                steps.append(pick(_SPOON_CARRY).format(**w))
                steps.append(pick(_SPOON_DROP).format(**w))
        steps.extend(pick(_SPOON_LEAVE).format(**_words(pick, part, None)) for part in leave)
        steps.append(pick(_SPOON_OUTRO))
        return " ".join(_cap(s) for s in steps if s)
    pick_clauses, deliver_clauses, leave_clauses = (
        (_LAYMAN_PICK, _LAYMAN_DELIVER, _LAYMAN_LEAVE)
        if style == "layman"
        else (_TECH_PICK, _TECH_DELIVER, _TECH_LEAVE)
    )
    clauses = [
        pick(pick_clauses if area is None else deliver_clauses).format(**_words(pick, part, area))
        for part, area in order
    ]
    clauses += [pick(leave_clauses).format(**_words(pick, part, None)) for part in leave]
    if style == "layman":
        return _frame(pick, _LAYMAN_ONE, _LAYMAN_MANY, clauses)
    return _frame(pick, _TECH_ONE, _TECH_MANY, clauses)


def task_prompts(
    goals: Sequence[tuple[str, str | None]],
    style: str,
    n: int,
    *,
    seed: int = 0,
    avoid: Sequence[str] = (),
    attempts: int = 50,
    leave: Sequence[str] = (),
) -> list[str]:
    """Up to ``n`` distinct prompts for ``goals`` in ``style``; never a near-copy of one of the
    paper's nine evaluation prompts, nor of a text in ``avoid``, and never sharing a run of five
    words with an evaluation prompt (the paper's nine, every suite's test prompts:
    :func:`~trainers.datasets.leakage.shared_run`).

    Deterministic for a seed; fewer than ``n`` only when the templates run out of distinct
    texts within ``attempts * n`` draws.
    """
    return _distinct(
        lambda rng: write_prompt(goals, style, rng, leave), n, seed, avoid, attempts
    )


def write_clauses(clauses: Sequence[str], style: str, rng: np.random.Generator) -> str:
    """One prompt from an environment's clauses (one per goal), in a random order, in
    ``style``'s frames."""
    if style not in STYLES:
        raise ConfigError(f"unknown prompt style {style!r}; choose one of: {', '.join(STYLES)}")
    if not clauses:
        raise ConfigError("a task needs at least one goal")
    pick = _Pick(rng)
    order = [clauses[i] for i in rng.permutation(len(clauses))]
    if style == "spoonfed":
        steps = [pick(_SPOON_INTRO), *order, pick(_SPOON_OUTRO)]
        return " ".join(_cap(s) for s in steps if s)
    if style == "layman":
        return _frame(pick, _LAYMAN_ONE, _LAYMAN_MANY, order)
    return _frame(pick, _TECH_ONE, _TECH_MANY, order)


def prompts_for(
    task: Any,
    style: str,
    n: int,
    *,
    env: str = "Foraging-v1",
    seed: int = 0,
    avoid: Sequence[str] = (),
    attempts: int = 50,
) -> list[str]:
    """Up to ``n`` distinct prompts for ``task`` (a name or a task of ``env``) in ``style``,
    checked as :func:`task_prompts` checks them: (part, area) goals in this module's words, or,
    for an environment with a task model of its own, its clauses
    (:class:`sim.tasks.TaskSpace`) in this module's frames."""
    from . import tasks as T

    t = T.get_task(task, env)
    space = T.api().task_space(env)
    if space is None:
        return task_prompts(
            T.goals_of(t), style, n, seed=seed, avoid=avoid, attempts=attempts,
            leave=T.left_alone(t),
        )  # fmt: skip
    if space.clauses is None:
        raise ConfigError(f"{env} gives no words for its tasks; prompts cannot be written")
    clauses = space.clauses

    def write(rng: np.random.Generator) -> str:
        return write_clauses(clauses(t, style, _Pick(rng)), style, rng)

    return _distinct(write, n, seed, avoid, attempts)


def _distinct(
    write: Callable[[np.random.Generator], str],
    n: int,
    seed: int,
    avoid: Sequence[str],
    attempts: int,
) -> list[str]:
    rng = np.random.default_rng(seed)
    out: list[str] = []
    seen: set[str] = set()
    blocked = [leakage.tokens(t) for t in avoid]
    for _ in range(max(1, attempts) * max(1, n)):
        if len(out) >= n:
            break
        text = write(rng)
        key = leakage.normalise(text)
        if key in seen:
            continue
        seen.add(key)
        if leakage.leaks(text) is not None or leakage.shared_run(text) is not None:
            continue
        toks = leakage.tokens(text)
        if any(leakage.is_near(toks, b) for b in blocked):
            continue
        out.append(text)
    return out
