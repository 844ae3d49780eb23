"""Frames that join an environment's clauses into a prompt, in the three styles.

An environment's words (:mod:`sim.envs.zones.phrases`, :mod:`sim.envs.foraging.phrases`) write
one clause per goal of a task; the frames here put the clauses into a sentence (layman: "Please
{g}.", technical: "Objective: {g}.") or a list of steps (spoon-fed: an intro, the clauses, an
outro). :func:`from_clauses` is the whole of it for an environment with a task model of its own
(:class:`sim.tasks.TaskSpace` ``clauses``); the dataset templates
(:mod:`trainers.datasets.templates`) check what comes out against the evaluation prompts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from minions.core.errors import ConfigError

STYLES = ("layman", "technical", "spoonfed")
EXTRA_STYLES = ("terse", "chatty")
"""Registers beyond the paper's three that an environment's writer may also give (short forms;
talk with a distractor clause and the odd typo). The goals-first rows train on them
(:func:`sim.tasks.prompt_styles`); dataset rows and the benchmark's conditions keep to
:data:`STYLES`."""

LAYMAN_ONE = (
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

LAYMAN_MANY = (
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

TECH_ONE = (
    "Objective: {g}.",
    "Behaviour wanted: {g}.",
    "The swarm's job: {g}.",
    "Task: {g}.",
    "Required behaviour: {g}.",
)

TECH_MANY = (
    "Objective: {g1}; also {g2}.",
    "Behaviour wanted: {g1}, and {g2}.",
    "The swarm's job: {g1}; in addition, {g2}.",
    "Task: {g1}; and {g2}.",
    "Two behaviours: {g1}; {g2}.",
    "Required behaviour: {g1}; then also {g2}.",
)

SPOON_INTRO = (
    "Steps for each robot.",
    "Follow these steps.",
    "Here is what to do, step by step.",
    "Do the following.",
    "Read these steps carefully.",
    "Each robot should do this.",
)

SPOON_OUTRO = ("", "Repeat this until the end.", "Keep doing this.", "Then start again.")


def cap(text: str) -> str:
    """``text`` with its first letter upper-case."""
    return text[:1].upper() + text[1:]


@dataclass
class Pick:
    """One of several options, drawn with a seeded generator."""

    rng: np.random.Generator

    def __call__(self, options: Sequence[str]) -> str:
        return options[int(self.rng.integers(len(options)))]


def frame(pick: Pick, one: Sequence[str], many: Sequence[str], clauses: list[str]) -> str:
    """``clauses`` in a frame of ``one`` (a single clause) or ``many``."""
    # a clause that opens with a condition cannot follow "to": "Your task is to if ..."
    conditional = clauses[0].startswith(("if ", "when "))
    if len(clauses) == 1:
        frames = [f for f in one if not (conditional and "to {g}" in f)] or list(one)
        return pick(frames).format(g=clauses[0], G=cap(clauses[0]))
    head = ", ".join(clauses[:-1])
    frames = [f for f in many if not (conditional and "to {g1}" in f)] or list(many)
    return pick(frames).format(g1=head, G1=cap(head), g2=clauses[-1])


def check_style(style: str, allowed: Sequence[str] = STYLES) -> None:
    if style not in allowed:
        raise ConfigError(f"unknown prompt style {style!r}; choose one of: {', '.join(allowed)}")


TERSE_MANY = ("{g1}, {g2}.", "{g1}; {g2}.", "{G1}. {G2}.", "{G1} and {g2}.", "{G1}, then {g2}.")

CHATTY_OPEN = (
    "Hey team,",
    "Okay swarm, here is the plan:",
    "Morning, robots!",
    "Quick one for today:",
    "Right, listen up:",
    "So, about today's shift:",
    "Hi all,",
)
CHATTY_CLOSE = (
    "Thanks!",
    "Cheers.",
    "No rush.",
    "That's all for now.",
    "Keep it tidy out there.",
    "Ping me if anything breaks.",
    "",
)
CHATTY_ASIDE = (
    "The floor was swept yesterday.",
    "Batteries look fine.",
    "We have visitors later, so no collisions please.",
    "The light is working again.",
    "Nothing else is planned.",
    "",
)


def typo(text: str, rng: np.random.Generator, rate: float = 0.3) -> str:
    """``text`` with two adjacent letters of one longer word swapped, with probability
    ``rate`` (people type fast)."""
    if rng.random() >= rate:
        return text
    words = text.split(" ")
    long = [i for i, w in enumerate(words) if len(w) >= 6 and w.isalpha()]
    if not long:
        return text
    i = long[int(rng.integers(len(long)))]
    w = words[i]
    j = int(rng.integers(1, len(w) - 2))
    words[i] = w[:j] + w[j + 1] + w[j] + w[j + 2 :]
    return " ".join(words)


def chatty(pick: Pick, body: str, rng: np.random.Generator) -> str:
    """``body`` (a sentence) between an opener, maybe an aside, and a closer."""
    parts = [pick(CHATTY_OPEN), body, pick(CHATTY_ASIDE), pick(CHATTY_CLOSE)]
    if rng.random() < 0.5:
        parts[1], parts[2] = parts[2], parts[1]
    return typo(" ".join(p for p in parts if p), rng)


def from_clauses(clauses: Sequence[str], style: str, rng: np.random.Generator) -> str:
    """One prompt from an environment's clauses (one per goal), in a random order, in
    ``style``'s frames."""
    check_style(style)
    if not clauses:
        raise ConfigError("a task needs at least one goal")
    pick = Pick(rng)
    order = [clauses[i] for i in rng.permutation(len(clauses))]
    if style == "spoonfed":
        steps = [pick(SPOON_INTRO), *order, pick(SPOON_OUTRO)]
        return " ".join(cap(s) for s in steps if s)
    if style == "layman":
        return frame(pick, LAYMAN_ONE, LAYMAN_MANY, order)
    return frame(pick, TECH_ONE, TECH_MANY, order)
