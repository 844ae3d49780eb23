"""The foraging world's words: part nouns, area names, a clause per goal in each style.

A task is a tuple of goals ``(part, area)`` (area None: pick the part up; otherwise deliver it
there). :func:`write_prompt` assembles a prompt from word lists (part nouns, area names), a
clause per goal (a verb phrase in layman style, a logical clause in technical style, a few steps
in spoon-fed style) and a frame that joins the clauses (:mod:`sim.phrases`), all drawn with a
seeded generator. Goals of a task are written in a random order; a part type the task leaves
alone (``!scrap``) gets a clause of its own ("leave the scrap alone"); in the extra registers a
part type the task does not name sometimes does too, since moving it is a side effect. The
frames do not reuse the paper's sentences ("Your task is to ...", "If you are holding a ... and
you are in ...").

Two extra registers (:data:`sim.phrases.EXTRA_STYLES`), which the goals-first rows train on
(:func:`sim.tasks.prompt_styles`): ``terse`` (short forms: "scrap -> the dump, leave good
parts") and ``chatty`` (talk around the clauses, an aside, the odd swapped letter), both with
more part and area words (the areas also by where they lie: "the left half of the base").
The three styles' prompts do not use the extra words, so the dataset recipes' rows are as they
were.

Words for parts and areas the tables do not know come from their names (``"widget"`` →
``"widget parts"``, ``"dock"`` → ``"the dock area"``), so any environment with (part, area)
goals gets prompts too: it is the writer :func:`sim.tasks.prompt_writer` gives them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from minions.core.errors import ConfigError

from ...phrases import (
    EXTRA_STYLES,
    LAYMAN_MANY,
    LAYMAN_ONE,
    SPOON_INTRO,
    SPOON_OUTRO,
    STYLES,
    TECH_MANY,
    TECH_ONE,
    TERSE_MANY,
    Pick,
    cap,
    chatty,
    check_style,
    frame,
    typo,
)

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


# more words, used by the extra registers only (the three styles' prompts stay as they were)
_PLURAL_MORE = {
    "good": ("usable parts", "working parts", "undamaged pieces", "the good ones", "good stuff"),
    "scrap": ("junk", "debris", "broken bits", "the scrap", "damaged parts", "the bad ones"),
}
_SHORT = {
    "good": ("good", "good parts", "good ones", "intact parts", "usable parts"),
    "scrap": ("scrap", "scrap parts", "junk", "broken parts", "debris"),
}
_AREA_MORE = {
    "base": ("home", "the start area", "the base at the bottom", "the bottom centre"),
    "storage": ("the store", "the left half of the base", "the left part of home", "storage"),
    "construction": (
        "the build site",
        "the right half of the base",
        "the right part of home",
        "construction",
    ),
    "source": ("the light", "the lit area on the left", "where the good parts appear", "source"),
    "waste": ("the far right", "the area away from the light", "the waste heap", "waste"),
}
_AREA_SHORT = {
    "base": ("base", "home", "the base"),
    "storage": ("storage", "the store", "left of base"),
    "construction": ("construction", "the build site", "right of base"),
    "source": ("source", "the light", "the source"),
    "waste": ("waste", "the dump", "the waste"),
}

_TERSE_DELIVER = (
    "{pl} to {area}",
    "{pl} -> {area}",
    "{pl}: {area}",
    "{pl} into {area}",
    "move {pl} to {area}",
    "{area} gets the {pl}",
    "{area}: {pl}",
)
_TERSE_PICK = ("collect {pl}", "{pl}: pick up and hold", "grab {pl}, keep them", "hold {pl}")
_TERSE_LEAVE = (
    "leave {pl}",
    "skip {pl}",
    "no {pl}",
    "ignore {pl}",
    "{pl}: leave",
    "hands off {pl}",
    "{pl} stay",
    "{pl} stay put",
    "{pl} untouched",
    "don't lift {pl}",
    "{pl} off limits",
    "keep off {pl}",
    "{pl}: don't touch",
)

_CHATTY_DELIVER = (
    "{pl} belong in {area}",
    "{pl} should end up in {area}",
    "make sure {pl} end up in {area}",
    "{area} needs {pl}, so carry them there",
    "the place for {pl} is {area}",
    "could you haul {pl} over to {area}",
    "take {pl} to {area}, one at a time",
)
_CHATTY_PICK = (
    "pick up {pl} and just hold on to them",
    "grab {pl} and keep them, no need to drop them anywhere",
    "hang on to {pl} once you have them",
)
_CHATTY_LEAVE = (
    "don't bother with {pl}",
    "{pl} can stay where they are",
    "no need to move {pl}",
    "nobody touches {pl}",
    "{pl} are fine where they are",
    "leave {pl} lying around",
    "please keep away from {pl}",
    "{pl} should stay untouched",
    "don't pick up any {pl}",
    "steer clear of {pl}",
    "hands off {pl}, please",
    "{pl} are off limits today",
    "{pl} should be left exactly where they are",
    "there's no need to handle {pl}",
)
_SAY_OTHERS = 0.35
"""How often an extra register says that a part type the task does not name stays where it is
(true of every task: moving it is a side effect)."""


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


def _words(pick: Pick, part: str, area: str | None) -> dict[str, str]:
    return {
        "pl": pick(_plural(part)),
        "sg": pick(_singular(part)),
        "area": pick(_area(area)) if area is not None else "",
    }


def _extra(pick: Pick, part: str, area: str | None, short: bool) -> dict[str, str]:
    """Words of the extra registers: the three styles' and more."""
    plural = (_SHORT if short else _PLURAL_MORE).get(part, ()) + _plural(part)
    areas = (_AREA_SHORT if short else _AREA_MORE).get(area or "", ())
    return {"pl": pick(plural), "area": pick(areas + _area(area)) if area is not None else ""}


def _extra_prompt(
    order: Sequence[tuple[str, str | None]],
    style: str,
    pick: Pick,
    rng: np.random.Generator,
    leave: Sequence[str],
    others: Sequence[str] = (),
) -> str:
    short = style == "terse"
    deliver, pick_up, keep_off = (
        (_TERSE_DELIVER, _TERSE_PICK, _TERSE_LEAVE)
        if short
        else (_CHATTY_DELIVER, _CHATTY_PICK, _CHATTY_LEAVE)
    )
    clauses = [
        pick(pick_up if area is None else deliver).format(**_extra(pick, part, area, short))
        for part, area in order
    ]
    said = [*leave, *(part for part in others if rng.random() < _SAY_OTHERS)]
    clauses += [pick(keep_off).format(**_extra(pick, part, None, short)) for part in said]
    clauses = [clauses[i] for i in rng.permutation(len(clauses))]
    if short:
        text = cap(clauses[0]) + "." if len(clauses) == 1 else _terse_join(pick, clauses)
        return typo(text if rng.random() < 0.8 else text.lower().rstrip("."), rng, 0.15)
    return chatty(pick, frame(pick, LAYMAN_ONE, LAYMAN_MANY, clauses), rng)


def _terse_join(pick: Pick, clauses: list[str]) -> str:
    head = ", ".join(clauses[:-1])
    return pick(TERSE_MANY).format(g1=head, G1=cap(head), g2=clauses[-1], G2=cap(clauses[-1]))


def write_prompt(
    goals: Sequence[tuple[str, str | None]],
    style: str,
    rng: np.random.Generator,
    leave: Sequence[str] = (),
    others: Sequence[str] = (),
) -> str:
    """One prompt for ``goals`` in ``style`` (one of the three, or an extra register of
    :data:`sim.phrases.EXTRA_STYLES`), drawn with ``rng``; ``leave`` names part types the task
    says to leave alone, ``others`` the world's part types it does not name (which must stay
    where they are too: the extra registers now and then say so)."""
    check_style(style, STYLES + EXTRA_STYLES)
    if not goals:
        raise ConfigError("a task needs at least one goal")
    pick = Pick(rng)
    order = [goals[i] for i in rng.permutation(len(goals))]
    if style in EXTRA_STYLES:
        return _extra_prompt(order, style, pick, rng, leave, others)
    if style == "spoonfed":
        steps = [pick(SPOON_INTRO), pick(_SPOON_EXPLORE)]
        for part, area in order:
            w = _words(pick, part, area)
            steps.append(pick(_SPOON_PICK).format(**w))
            if area is not None:
                steps.append(pick(_SPOON_CARRY).format(**w))
                steps.append(pick(_SPOON_DROP).format(**w))
        steps.extend(pick(_SPOON_LEAVE).format(**_words(pick, part, None)) for part in leave)
        steps.append(pick(SPOON_OUTRO))
        return " ".join(cap(s) for s in steps if s)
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
        return frame(pick, LAYMAN_ONE, LAYMAN_MANY, clauses)
    return frame(pick, TECH_ONE, TECH_MANY, clauses)
