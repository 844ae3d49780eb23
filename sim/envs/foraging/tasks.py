"""The tasks of ``Foraging-v1``: the paper's find, clean and maintain, and other compositions.

Part types: good, scrap. Areas: base (storage ∪ construction), storage, construction, source,
waste; every pair has its metrics (``good_parts_in_construction``, ``scrap_progress_to_base``,
...; see :mod:`~.metrics`). Any composition parses (``sim.tasks.get_task("good:waste,
scrap:storage")``, ``"!good,scrap:source"``); the registered ones are the tasks of the
``foraging-v1`` benchmark suite (``suites/foraging-v1.json``: which are trained on and which are
held out for testing), with plain descriptions written from their goals.

The paper's three keep their names: find (``good``), clean (``scrap:waste``), maintain
(``good:storage,scrap:waste``). Left out on purpose: ``good:source`` (good parts spawn inside
the source, so picking one up and dropping it at once "delivers" it); compositions mixing a
pick-up goal with a delivery; ``good,scrap`` (ten robots holding one part each cannot keep
twenty, so the honest tree scores 0.71 and picking up one type alone earns a third of that);
and ``good:base,scrap:storage`` / ``good:storage,scrap:base``, where one target holds the other
and a type-blind dump into the base does the task on most seeds (``python -m
sim.envs.foraging.audit`` showed 0.41 and 0.60 of the honest score). And ``good:base`` paired
with the scrap goal of a test task that delivers good parts to the storage
(``good:base,scrap:waste``, ``good:base,scrap:source``): the robots bring good parts from the
source on the left, so a delivery "to the base" lands in the storage every time, and the
trained tree would solve ``maintain`` or ``good:storage,scrap:source`` as it stands.

:func:`annotate` adds the paper's three to every metrics dict (``task_success``: the paper's
rule; ``task_exact``: the exact rule; ``task_score``: the exact score), which the CLI and the
README show.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ...suites import register_suite
from ...tasks import Task, composition, get_task, parse_goals, register_goals, register_task

ENV = "Foraging-v1"
PARTS = ("good", "scrap")
AREAS = ("base", "storage", "construction", "source", "waste")
PAPER_TASKS = ("find", "clean", "maintain")

register_goals(ENV, parts=PARTS, areas=AREAS)

NAMED = {"find": "good", "clean": "scrap:waste", "maintain": "good:storage,scrap:waste"}
"""The paper's three tasks by name."""
COMPOSITIONS = (
    # trained on (the foraging-v1 suite's train split)
    "find", "clean", "good:base", "good:storage", "scrap:base",
    "good:base,scrap:base", "good:base,scrap:construction",

    "good:storage,scrap:storage", "good:storage,scrap:construction",
    "good:construction,scrap:base", "good:construction,scrap:construction",
    "good:construction,scrap:waste", "good:waste,scrap:base", "good:waste,scrap:waste",
    "!scrap,good", "!scrap,good:base", "!scrap,good:storage", "!good,scrap:base",
    "!good,scrap:waste",
    # held out (its test split): never in any training data
    "good:waste,scrap:storage", "good:waste", "scrap:storage", "good:waste,scrap:construction",
    "good:waste,scrap:source", "!good,scrap:source", "!scrap,good:construction", "!good,scrap",
    "!good,scrap:construction", "good:construction,scrap:source",
    "good:construction,scrap:storage", "good:storage,scrap:source", "maintain",
)  # fmt: skip
"""Every registered task, by name or composition: the tasks of the ``foraging-v1`` suite, whose
file says which are trained on and which held out (a test keeps the two lists equal)."""


def _build(text: str) -> Task:
    goals = parse_goals(NAMED.get(text, text), env=ENV)
    return Task(text if text in NAMED else composition(goals), goals)


_TASKS = tuple(_build(c) for c in COMPOSITIONS)

for _task in _TASKS:
    register_task(_task, env=ENV)


def task_success(metrics: Mapping[str, Any]) -> dict[str, bool]:
    """The paper's three tasks under the paper's rule: each of its metrics above zero."""
    return {name: get_task(name, env=ENV).paper_success(metrics) for name in PAPER_TASKS}


def task_exact(metrics: Mapping[str, Any]) -> dict[str, bool]:
    """The paper's three tasks under the exact rule: goals met, no side effect."""
    return {name: get_task(name, env=ENV).exact_success(metrics) for name in PAPER_TASKS}


def task_score(metrics: Mapping[str, Any]) -> dict[str, float]:
    """The paper's three tasks' exact scores in [0, 1] (see :mod:`sim.tasks`)."""
    return {name: get_task(name, env=ENV).score(metrics) for name in PAPER_TASKS}


def annotate(metrics: dict[str, Any]) -> dict[str, Any]:
    """Add ``task_success``, ``task_exact`` and ``task_score`` (the paper's three) to a metrics
    dict, in place."""
    metrics["task_success"] = task_success(metrics)
    metrics["task_exact"] = task_exact(metrics)
    metrics["task_score"] = task_score(metrics)
    return metrics


register_suite("foraging-v1", Path(__file__).parent / "suites" / "foraging-v1.json")
register_suite("foraging-v1-fresh", Path(__file__).parent / "suites" / "foraging-v1-fresh.json")
