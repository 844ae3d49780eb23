"""Prompt overlap: exact and near-duplicate prompts, shared word runs, and the evaluation
prompts (the paper's nine and every benchmark suite's hand-written test prompts).

Two prompts are compared on their normalised tokens (lower case, letters and digits only):
their similarity is the larger of difflib's ratio over the token sequences and the Jaccard index
of the token sets. At or above :data:`NEAR` (0.8) they are near-duplicates. The paper's nine
prompts (``minions/data/paper_prompts.json``) are evaluation data: no dataset prompt may be a
near-duplicate of any of them, whatever task it is labelled with.

Stricter, and for every evaluation prompt (:func:`held_out`: the paper's nine and the test
prompts of every registered suite, :mod:`sim.suites`): no training prompt may share a run of
:data:`RUN` (5) normalised words with one (:func:`shared_run`). A word run of a primitive's
name counts as its words (``is_agent_in_waste_area`` is five).
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from difflib import SequenceMatcher
from functools import cache
from importlib import resources

NEAR = 0.8
"""Similarity at or above which two prompts are near-duplicates."""
RUN = 5
"""No training prompt shares a run of this many words with an evaluation prompt."""

_TOKEN = re.compile(r"[a-z0-9]+")


def tokens(text: str) -> tuple[str, ...]:
    """The normalised tokens of ``text``."""
    return tuple(_TOKEN.findall(text.lower()))


def normalise(text: str) -> str:
    return " ".join(tokens(text))


def _toks(text: str | Sequence[str]) -> tuple[str, ...]:
    return tokens(text) if isinstance(text, str) else tuple(text)


def similarity(a: str | Sequence[str], b: str | Sequence[str]) -> float:
    """In [0, 1]: max(difflib ratio of the token sequences, Jaccard index of the token sets)."""
    ta, tb = _toks(a), _toks(b)
    if not ta and not tb:
        return 1.0
    sa, sb = set(ta), set(tb)
    jaccard = len(sa & sb) / len(sa | sb)
    return max(jaccard, SequenceMatcher(None, ta, tb, autojunk=False).ratio())


def is_near(a: str | Sequence[str], b: str | Sequence[str], threshold: float = NEAR) -> bool:
    """``similarity(a, b) >= threshold``, skipping the full ratio where a bound rules it out."""
    ta, tb = _toks(a), _toks(b)
    if not ta and not tb:
        return True
    sa, sb = set(ta), set(tb)
    if len(sa & sb) / len(sa | sb) >= threshold:
        return True
    matcher = SequenceMatcher(None, ta, tb, autojunk=False)
    if matcher.real_quick_ratio() < threshold or matcher.quick_ratio() < threshold:
        return False
    return matcher.ratio() >= threshold


@dataclass(frozen=True)
class HeldOut:
    """One evaluation prompt: its task, style and text."""

    task: str
    style: str
    text: str


@cache
def paper_prompts() -> tuple[HeldOut, ...]:
    """The paper's nine evaluation prompts (three tasks x three styles)."""
    raw = resources.files("minions").joinpath("data/paper_prompts.json").read_text("utf-8")
    data = json.loads(raw)
    return tuple(
        HeldOut(task, style, text)
        for task, spec in data["tasks"].items()
        for style, text in spec["prompts"].items()
    )


def leaks(text: str, held_out: Iterable[HeldOut] | None = None) -> HeldOut | None:
    """The evaluation prompt ``text`` copies or nearly copies (the closest), or None."""
    toks = tokens(text)
    near = [
        item
        for item in (paper_prompts() if held_out is None else held_out)
        if is_near(toks, tokens(item.text))
    ]
    return max(near, key=lambda item: similarity(toks, item.text), default=None)


@cache
def held_out() -> tuple[HeldOut, ...]:
    """Every evaluation prompt: the paper's nine and the test prompts of every registered suite
    (``task`` is the suite task's name, ``style`` the prompt's register)."""
    from sim.suites import get_suite, list_suites

    out = list(paper_prompts())
    for name in list_suites():
        for task, prompt in get_suite(name).test_prompts():
            out.append(HeldOut(task.name, prompt.register, prompt.text))
    return tuple(out)


def runs(text: str | Sequence[str], n: int = RUN) -> set[tuple[str, ...]]:
    """The runs of ``n`` consecutive normalised words of ``text`` (underscores split words)."""
    toks = tokens(text.replace("_", " ")) if isinstance(text, str) else tuple(text)
    return {toks[i : i + n] for i in range(len(toks) - n + 1)}


@cache
def _held_runs() -> dict[tuple[str, ...], HeldOut]:
    out: dict[tuple[str, ...], HeldOut] = {}
    for item in held_out():
        for run in runs(item.text):
            out.setdefault(run, item)
    return out


def shared_run(text: str) -> tuple[str, HeldOut] | None:
    """A run of :data:`RUN` words ``text`` shares with an evaluation prompt (the words and the
    prompt), or None."""
    held = _held_runs()
    for run in sorted(runs(text)):
        if run in held:
            return " ".join(run), held[run]
    return None


def without_held_out(prompts: Mapping[str, str]) -> dict[str, str]:
    """``prompts`` (by style) without those that copy an evaluation prompt or share a run of
    :data:`RUN` words with one: a generated description ("... and you are in the waste area")
    often does, and such a row would be evaluation text in training data."""
    return {
        style: text
        for style, text in prompts.items()
        if leaks(text, held_out()) is None and shared_run(text) is None
    }
