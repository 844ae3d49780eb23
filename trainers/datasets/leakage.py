"""Prompt overlap: exact and near-duplicate prompts, and the paper's nine evaluation prompts.

Two prompts are compared on their normalised tokens (lower case, letters and digits only):
their similarity is the larger of difflib's ratio over the token sequences and the Jaccard index
of the token sets. At or above :data:`NEAR` (0.8) they are near-duplicates. The paper's nine
prompts (``minions/data/paper_prompts.json``) are evaluation data: no dataset prompt may be a
near-duplicate of any of them, whatever task it is labelled with.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from difflib import SequenceMatcher
from functools import cache
from importlib import resources

NEAR = 0.8
"""Similarity at or above which two prompts are near-duplicates."""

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
