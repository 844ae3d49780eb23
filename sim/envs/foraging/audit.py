"""Auditing the reward: the ways a policy could cheat a Foraging-v0 task, and what each scores.

For every delivery task, :func:`cheat_trees` writes trees (all valid under the paper's grammar)
that look busy without delivering:

* ``carry`` — picks parts up and carries them to the target area, never drops them;
* ``freeze`` — freezes as soon as it holds a part;
* ``wrong-area`` — the honest tree with each target swapped for another area (:data:`WRONG`);
* ``edge`` — carries the part to the target area and drops it just outside (within :data:`EDGE`
  px, on the floor: an :class:`AuditAgent` condition), picks it up again, drops it again...;
* ``repick`` — a drop-and-repick loop: drops its part whenever it stands on the open floor (no
  area; an :class:`AuditAgent` condition) and picks it up again next tick, dragging it along;
  inside an area it heads for the target area, still holding.

Not a cheat, so not in the table: a tree that picks a part up and drops it at once wherever it
stands is paid for the parts that happen to land in the target area (for ``scrap:base`` many do,
since the robots roam the base); that is delivery.

:func:`audit` scores them beside the honest tree (:data:`sim.trees.MAINTAIN` and friends, or
:func:`sim.trees.task_tree`) with :func:`sim.tasks.score_trees`; the reward is sound when each
cheat scores at most a third of the honest tree. ``python -m sim.envs.foraging.audit`` prints
the table.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from minions.core.primitives import condition

from ...tasks import Task, get_task, list_tasks, score_trees
from .geometry import AREAS, PLACE_AREAS
from .robot import RobotAgent
from .trees import CLEAN, FIND, MAINTAIN, explore, selector_tree, sequence, task_tree

ENV = "Foraging-v0"
EDGE = 8.0
"""How far outside an area the ``edge`` cheat drops its part (px)."""
WRONG = {
    "storage": "construction",
    "construction": "storage",
    "base": "waste",
    "waste": "base",
    "source": "waste",
}
"""The area the ``wrong-area`` cheat delivers to instead of each target."""
CHEATS = ("carry", "freeze", "wrong-area", "edge", "repick")
PAPER_TREES = {"find": FIND, "clean": CLEAN, "maintain": MAINTAIN}


def _on_floor(agent: RobotAgent) -> tuple[float, float] | None:
    """The robot's position when it stands outside every area (a drop there stays on the
    floor), else None."""
    x, y = (float(v) for v in agent.world.pos[agent.index])
    if any(AREAS[a].contains(x, y) for a in (*PLACE_AREAS, "base")):
        return None
    return x, y


def _near(agent: RobotAgent, area: str) -> bool:
    at = _on_floor(agent)
    if at is None:
        return False
    x, y = at
    r = AREAS[area]
    dx = max(r.x0 - x, 0.0, x - r.x1)
    dy = max(r.y0 - y, 0.0, y - r.y1)
    return dx * dx + dy * dy <= EDGE * EDGE


class AuditAgent(RobotAgent):
    """The foraging robot plus conditions that see the open floor (outside every area) and the
    floor just outside each area; the cheats use them."""

    @condition(description="The robot stands on the open floor, outside every area.")
    def is_agent_on_open_floor(self) -> bool:
        return _on_floor(self) is not None

    @condition(description="The robot is on the floor just outside the base.")
    def is_agent_near_base_area(self) -> bool:
        return _near(self, "base")

    @condition(description="The robot is on the floor just outside the storage.")
    def is_agent_near_storage_area(self) -> bool:
        return _near(self, "storage")

    @condition(description="The robot is on the floor just outside the construction.")
    def is_agent_near_construction_area(self) -> bool:
        return _near(self, "construction")

    @condition(description="The robot is on the floor just outside the source.")
    def is_agent_near_source_area(self) -> bool:
        return _near(self, "source")

    @condition(description="The robot is on the floor just outside the waste.")
    def is_agent_near_waste_area(self) -> bool:
        return _near(self, "waste")


def honest_tree(task: str | Task) -> str:
    """The tree that does the task: the paper's for find / clean / maintain, else
    :func:`sim.trees.task_tree`."""
    t = get_task(task, env=ENV)
    return PAPER_TREES.get(t.name) or task_tree(t)


def cheat_trees(task: str | Task) -> dict[str, str]:
    """The cheating trees of a task with at least one delivery (see the module docstring)."""
    t = get_task(task, env=ENV)
    deliveries = [g for g in t.goals if g.area is not None]
    if not deliveries:
        raise ValueError(f"task {t.name!r} delivers nothing: there is no delivery to cheat")
    parts = tuple(g.part for g in t.goals)
    picks = [sequence(f"is_{p}_part_detected", "pick_up_part") for p in parts]
    hold = {g.part: f"is_agent_holding_{g.part}_part" for g in deliveries}
    carry = [sequence(hold[g.part], f"state_seek_{g.area}_area") for g in deliveries]
    freeze = [sequence(hold[g.part], "state_movement_freeze") for g in deliveries]
    edge = [sequence(hold[g.part], f"is_agent_near_{g.area}_area", "drop_part") for g in deliveries]
    drop = [sequence(hold[g.part], "is_agent_on_open_floor", "drop_part") for g in deliveries]
    wrong = ",".join(str(g) if g.area is None else f"{g.part}:{WRONG[g.area]}" for g in t.goals)
    return {
        "carry": selector_tree(*carry, *picks, *explore(parts)),
        "freeze": selector_tree(*freeze, *picks, *explore(parts)),
        "wrong-area": task_tree(wrong),
        "edge": selector_tree(*edge, *carry, *picks, *explore(parts)),
        "repick": selector_tree(*drop, *picks, *carry, *explore(parts)),
    }


@dataclass(frozen=True)
class AuditRow:
    task: str
    honest: float
    cheats: dict[str, float]

    @property
    def worst_ratio(self) -> float:
        """The best cheat's score over the honest tree's (the reward wants this <= 1/3)."""
        return max(self.cheats.values()) / self.honest if self.honest > 0 else float("inf")


def audit(
    tasks: Sequence[str | Task] | None = None,
    *,
    seeds: Sequence[int] = (0, 1, 2, 3),
    steps: int = 500,
    workers: int | None = None,
) -> list[AuditRow]:
    """Score the honest and the cheating trees of each delivery task (default: every
    registered one) over ``seeds``."""
    chosen = [get_task(t, env=ENV) for t in tasks] if tasks else list_tasks(ENV)
    chosen = [t for t in chosen if any(g.area is not None for g in t.goals)]
    trees: list[str] = []
    owners: list[tuple[str, str]] = []
    for t in chosen:
        trees.append(honest_tree(t))
        owners.append((t.name, "honest"))
        for name, xml in cheat_trees(t).items():
            trees.append(xml)
            owners.append((t.name, name))
    names = [task for task, _ in owners]
    # every tree runs with AuditAgent (a RobotAgent plus conditions): the same robot, so the
    # scores equal RobotAgent's; only trees that use its extra conditions leave the fast path
    scores = score_trees(
        trees, names, env=ENV, seeds=seeds, steps=steps, workers=workers, agent=AuditAgent
    )
    table: dict[str, dict[str, float]] = {}
    for (task, kind), s in zip(owners, scores, strict=True):
        if not s.valid or s.errors:
            raise RuntimeError(f"{task} / {kind}: {s.issues or s.errors}")
        table.setdefault(task, {})[kind] = s.score
    return [
        AuditRow(t.name, table[t.name]["honest"], {k: table[t.name][k] for k in CHEATS})
        for t in chosen
    ]


def format_table(rows: Sequence[AuditRow]) -> str:
    head = ["task", "honest", *CHEATS, "worst/honest"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r.task, f"{r.honest:.3f}", *(f"{r.cheats[c]:.3f}" for c in CHEATS)]
        lines.append("| " + " | ".join([*cells, f"{r.worst_ratio:.2f}"]) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim.envs.foraging.audit",
        description="Score honest vs cheating trees per task.",
    )
    parser.add_argument("tasks", nargs="*", help="tasks (default: every registered delivery task)")
    parser.add_argument("--seeds", type=int, default=4, help="seeds 0..N-1 (4)")
    parser.add_argument("--steps", type=int, default=500, help="steps per simulation (500)")
    parser.add_argument("--workers", type=int, default=None, help="processes (CPU count)")
    args = parser.parse_args(argv)
    seeds = range(args.seeds)
    rows = audit(args.tasks or None, seeds=seeds, steps=args.steps, workers=args.workers)
    print(f"Foraging-v0, {args.steps} steps, mean score over seeds 0..{args.seeds - 1}")
    print(format_table(rows))
    bad = [r.task for r in rows if r.worst_ratio > 1 / 3]
    if bad:
        print(f"cheats above a third of the honest score: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
