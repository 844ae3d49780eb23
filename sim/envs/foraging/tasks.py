"""The tasks of ``Foraging-v0``: the paper's find, clean and maintain, and other compositions.

Part types: good, scrap. Areas: base (storage ∪ construction), storage, construction, source,
waste; every pair has its metrics (``good_parts_in_construction``, ``scrap_progress_to_base``,
...; see :mod:`~.metrics`). Any composition parses (``sim.tasks.get_task("scrap:source")``);
these are the registered ones, with the metrics their success needs (each above zero):

========================================  ====================================================
task                                      success metrics
========================================  ====================================================
find (``good``)                           good_parts_picked_up
clean (``scrap:waste``)                   scrap_parts_picked_up, scrap_parts_in_waste
maintain (``good:storage,scrap:waste``)   good_parts_picked_up, good_parts_in_storage,
                                          scrap_parts_picked_up, scrap_parts_in_waste
``scrap``                                 scrap_parts_picked_up
``good,scrap``                            good_parts_picked_up, scrap_parts_picked_up
``good:storage``                          good_parts_picked_up, good_parts_in_storage
``good:construction``                     good_parts_picked_up, good_parts_in_construction
``good:base``                             good_parts_picked_up, good_parts_in_base
``scrap:base``                            scrap_parts_picked_up, scrap_parts_in_base
``scrap:construction``                    scrap_parts_picked_up, scrap_parts_in_construction
``scrap:source``                          scrap_parts_picked_up, scrap_parts_in_source
``good:construction,scrap:waste``         good_parts_picked_up, good_parts_in_construction,
                                          scrap_parts_picked_up, scrap_parts_in_waste
``good:base,scrap:waste``                 good_parts_picked_up, good_parts_in_base,
                                          scrap_parts_picked_up, scrap_parts_in_waste
``good:storage,scrap:construction``       good_parts_picked_up, good_parts_in_storage,
                                          scrap_parts_picked_up, scrap_parts_in_construction
``good:storage,scrap:storage``            good_parts_picked_up, good_parts_in_storage,
                                          scrap_parts_picked_up, scrap_parts_in_storage
``good:waste,scrap:waste``                good_parts_picked_up, good_parts_in_waste,
                                          scrap_parts_picked_up, scrap_parts_in_waste
========================================  ====================================================

Left out on purpose: ``good:source`` (good parts spawn inside the source, so picking one up and
dropping it at once "delivers" it) and compositions mixing a pick-up goal with a delivery (the
pick-up half is done honestly by any tree that grabs parts, so it would pay half the score for
holding parts).

:func:`annotate` adds the paper's three to every metrics dict (``task_success``, ``task_score``),
which the CLI and the README show.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ...tasks import Goal, Task, get_task, register_goals, register_task

ENV = "Foraging-v0"
PARTS = ("good", "scrap")
AREAS = ("base", "storage", "construction", "source", "waste")
PAPER_TASKS = ("find", "clean", "maintain")

register_goals(ENV, parts=PARTS, areas=AREAS)

_TASKS = (
    Task("find", (Goal("good"),), "Find a good part and pick it up."),
    Task(
        "clean",
        (Goal("scrap", "waste"),),
        "Find as many scrap parts as you can and bring them to the waste.",
    ),
    Task(
        "maintain",
        (Goal("good", "storage"), Goal("scrap", "waste")),
        "Find as many parts as you can, bring good parts to the storage, while taking any scrap "
        "parts you find to the waste.",
    ),
    Task("scrap", (Goal("scrap"),), "Find scrap parts and pick them up."),
    Task("good,scrap", (Goal("good"), Goal("scrap")), "Pick up every part you find."),
    Task("good:storage", (Goal("good", "storage"),), "Bring the good parts to the storage."),
    Task(
        "good:construction",
        (Goal("good", "construction"),),
        "Bring the good parts to the construction site.",
    ),
    Task("good:base", (Goal("good", "base"),), "Bring the good parts home to the base."),
    Task("scrap:base", (Goal("scrap", "base"),), "Collect the scrap parts in the base."),
    Task(
        "scrap:construction",
        (Goal("scrap", "construction"),),
        "Bring the scrap parts to the construction site to be recycled.",
    ),
    Task(
        "scrap:source",
        (Goal("scrap", "source"),),
        "Take the scrap parts over to the source, by the light.",
    ),
    Task(
        "good:construction,scrap:waste",
        (Goal("good", "construction"), Goal("scrap", "waste")),
        "Bring good parts to the construction site and take the scrap to the waste.",
    ),
    Task(
        "good:base,scrap:waste",
        (Goal("good", "base"), Goal("scrap", "waste")),
        "Bring good parts back to the base and scrap parts to the waste.",
    ),
    Task(
        "good:storage,scrap:construction",
        (Goal("good", "storage"), Goal("scrap", "construction")),
        "Store the good parts, and bring the scrap to the construction site for recycling.",
    ),
    Task(
        "good:storage,scrap:storage",
        (Goal("good", "storage"), Goal("scrap", "storage")),
        "Gather every part you find, good or scrap, in the storage.",
    ),
    Task(
        "good:waste,scrap:waste",
        (Goal("good", "waste"), Goal("scrap", "waste")),
        "Clear the arena: take every part, good or scrap, to the waste.",
    ),
)

for _task in _TASKS:
    register_task(_task, env=ENV)


def task_success(metrics: Mapping[str, Any]) -> dict[str, bool]:
    """The paper's three tasks: each of its metrics above zero."""
    return {name: get_task(name, env=ENV).success(metrics) for name in PAPER_TASKS}


def task_score(metrics: Mapping[str, Any]) -> dict[str, float]:
    """The paper's three tasks' scores in [0, 1] (see :mod:`sim.tasks`)."""
    return {name: get_task(name, env=ENV).score(metrics) for name in PAPER_TASKS}


def annotate(metrics: dict[str, Any]) -> dict[str, Any]:
    """Add ``task_success`` and ``task_score`` (the paper's three) to a metrics dict, in place."""
    metrics["task_success"] = task_success(metrics)
    metrics["task_score"] = task_score(metrics)
    return metrics
