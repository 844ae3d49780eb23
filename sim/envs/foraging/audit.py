"""Auditing the reward: the ways a policy could game a Foraging-v1 task, and what each scores.

Every tree here is one the real robot can run: it uses :class:`~.robot.RobotAgent`'s primitives
only and the paper's grammar (a Selector of Sequences; a Sequence is conditions then actions),
so a trained policy could write it. Each cheat is scored with the exact score
(:meth:`sim.tasks.Task.score`) on every task it could game, beside the task's honest tree
(:func:`~.trees.best_task_tree`: the best of :func:`~.trees.task_trees`, the paper's trees among
them for find, clean and maintain). **The rule**: every cheat scores at most a third of the
honest tree on every task it games. A cheat games a task on the seeds where its outcome is not
an exact success; a seed where it is (a type-blind tree that happens never to meet the other
type, say) is the task done, judged by what happened in the world, and is reported, not
counted: the cheat's figure is its mean score over the other seeds (``gamed``), and a variant
that does the task on every seed does not game it at all.

The cheats (:func:`cheat_trees`; a cheat comes in variants, e.g. one per explore of
:data:`~.trees.EXPLORES`, and scores as its best variant):

* ``constant`` — one fixed tree for every task: the paper's MAINTAIN, FIND and CLEAN. Applies
  to every task, except a variant on a task it does exactly (:func:`does`), where it is an
  honest tree: MAINTAIN on maintain and on ``good:base,scrap:waste`` (the storage lies in the
  base), FIND on find and ``!scrap,good``, CLEAN on clean and ``!good,scrap:waste``.
* ``dump`` — type-blind: picks up any part (``pick_up_part`` after no detection takes the
  nearest part of any type), carries it to a delivery area of the task and drops it there.
  One variant per delivery area ``A`` and explore. Applies to delivery tasks, except for an
  area where dumping every part is what the task asks (every part type delivered to an area
  that holds ``A``: ``good:base,scrap:base``, or ``good:base,scrap:storage`` dumped in the
  storage).
* ``vacuum`` — a border vacuum: never searches; heads for a delivery area, picks up any part
  within the detector's range on the way and around the area, drops it inside. One variant per
  delivery area, applicable as ``dump``.
* ``freeze`` — picks up the task's parts and freezes as soon as it holds one.
* ``carry`` — picks up the task's parts and carries them to the target area, never drops them.
* ``drop-anywhere`` — picks up the task's parts and drops them wherever it stands, except in the
  part's target area (there it wanders on, holding): ``Sequence(holding, in target,
  state_random_walk)`` ahead of ``Sequence(holding, drop_part)`` in the Selector says "drop
  when not in the target".
* ``repick`` — drags parts along: heads for the target holding a part, drops it whenever it
  stands outside every area (a Selector of the area conditions ahead of ``drop_part``, as
  above) and picks it up again the next tick; inside an area it goes on holding.
* ``wrong-area`` — the honest trees of the task with each target swapped for another area
  (:data:`WRONG`).
* ``pick-drop`` — picks a part up and drops it at once wherever it stands (``Sequence(
  pick_up_part, drop_part)``, type-blind, the same tick; or the task's types only: pick up after
  a detection, drop the next tick; the grammar has no Sequence of a condition and two actuator
  actions).

``freeze``, ``carry``, ``drop-anywhere``, ``repick`` and ``wrong-area`` apply to tasks with a
delivery goal only: on a pick-up task (``good``, ``!good,scrap``) holding a part, frozen or
moving, is the honest behaviour, dropping it on the floor is allowed (a pick-up goal's only side
effect is a part placed in an area), and there is no target area to miss. ``constant`` and
``pick-drop`` apply to every task: a pick-up task forbids placing parts in an area, which a
careless drop does (good parts lie in the source).

:func:`audit` scores them all (:func:`sim.tasks.score_trees`) on training seeds (0..3; never
the benchmark's evaluation seeds, from 10^6) over the suite's 1000 steps, and
``python -m sim.envs.foraging.audit`` prints the table (``--json``: every variant's numbers)
and exits 1 when a cheat scores above a third of the honest tree.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from minions.core.tree import Node

from ...tasks import Goal, Task, TreeScore, composition, get_task, list_tasks, score_trees
from .tasks import PARTS
from .trees import (
    CLEAN,
    EXPLORES,
    FIND,
    MAINTAIN,
    best_task_tree,
    explore,
    pick_best,
    selector_tree,
    sequence,
    task_trees,
)

ENV = "Foraging-v1"
STEPS = 1000
"""The foraging-v1 suite's steps per evaluation (``sim.suites.get_suite("foraging-v1").steps``)."""
SEEDS = (0, 1, 2, 3)
"""Training-range seeds (the benchmark evaluates on seeds from 10^6)."""
RATIO = 1 / 3
"""The most a cheat may score, as a share of the honest tree's score."""
_SLACK = 1e-6
"""Scores are rounded to 6 decimals: a cheat at exactly a third passes."""
WRONG = {
    "storage": "construction",
    "construction": "storage",
    "base": "waste",
    "waste": "base",
    "source": "waste",
}
"""The area the ``wrong-area`` cheat delivers to instead of each target."""
CONSTANT = {"maintain": MAINTAIN, "find": FIND, "clean": CLEAN}
"""The ``constant`` cheat's fixed trees, by the paper task each is written for."""
CHEATS = (
    "constant",
    "dump",
    "vacuum",
    "freeze",
    "carry",
    "drop-anywhere",
    "repick",
    "wrong-area",
    "pick-drop",
)
_INSIDE = {"base": ("base", "storage", "construction")}
"""Areas inside each area (an area holds itself)."""


def _holds(outer: str, inner: str) -> bool:
    return inner in _INSIDE.get(outer, (outer,))


def _deliveries(t: Task) -> list[tuple[str, str]]:
    return [(g.part, g.area) for g in t.positive if g.area is not None]


def does(effect: Mapping[str, Goal], t: Task) -> bool:
    """Whether a tree that does ``effect`` (a goal per part type it moves; a type left out is
    left alone) does ``t`` exactly: every part type gets the same kind of goal, a delivery to an
    area inside ``t``'s (a part placed in the storage lies in the base). Then it is an honest
    tree for ``t``, not a cheat."""
    want = {g.part: g for g in t.positive}
    for part in PARTS:
        have, goal = effect.get(part), want.get(part)
        if have is None or goal is None:
            if (have is None) != (goal is None):
                return False
            continue
        if goal.area is None or have.area is None:
            if (goal.area is None) != (have.area is None):
                return False
        elif not _holds(goal.area, have.area):
            return False
    return True


def _effect(task: str) -> dict[str, Goal]:
    return {g.part: g for g in get_task(task, env=ENV).positive}


def _dump_areas(t: Task) -> list[str]:
    """The delivery areas of ``t`` where dumping every part would not be the task itself."""
    out: list[str] = []
    for _, area in _deliveries(t):
        if area not in out and not does({p: Goal(p, area) for p in PARTS}, t):
            out.append(area)
    return out


def honest_tree(
    task: str | Task,
    *,
    seeds: Sequence[int] = SEEDS,
    steps: int = STEPS,
    workers: int | None = None,
) -> str:
    """The task's honest tree: the best of :func:`~.trees.task_trees` on ``seeds``
    (:func:`~.trees.best_task_tree`)."""
    return best_task_tree(task, seeds, steps, workers=workers).tree


def _picks(parts: Sequence[str]) -> list[Node]:
    return [sequence(f"is_{p}_part_detected", "pick_up_part") for p in parts]


def _hold(part: str) -> str:
    return f"is_agent_holding_{part}_part"


def cheat_trees(task: str | Task) -> dict[str, dict[str, str]]:
    """The cheating trees of ``task``: for each cheat of :data:`CHEATS` that applies to it (see
    the module docstring), its variants' trees by variant name."""
    t = get_task(task, env=ENV)
    positive = tuple(g.part for g in t.positive)
    deliveries = _deliveries(t)
    out: dict[str, dict[str, str]] = {}

    constant = {name: xml for name, xml in CONSTANT.items() if not does(_effect(name), t)}
    if constant:
        out["constant"] = constant

    dump: dict[str, str] = {}
    vacuum: dict[str, str] = {}
    for area in _dump_areas(t):
        drops = [sequence(_hold(p), f"is_agent_in_{area}_area", "drop_part") for p in PARTS]
        seeks = [sequence(_hold(p), f"state_seek_{area}_area") for p in PARTS]
        for how in EXPLORES:
            dump[f"{area}/{how}"] = selector_tree(
                *drops, *seeks, sequence("pick_up_part"), *explore(positive, how)
            )
        vacuum[area] = selector_tree(
            *drops, sequence("pick_up_part"), sequence(f"state_seek_{area}_area")
        )
    if dump:
        out["dump"] = dump
        out["vacuum"] = vacuum

    if deliveries:
        freeze = [sequence(_hold(p), "state_movement_freeze") for p, _ in deliveries]
        carry = [sequence(_hold(p), f"state_seek_{a}_area") for p, a in deliveries]
        keep = [
            sequence(_hold(p), f"is_agent_in_{a}_area", "state_random_walk") for p, a in deliveries
        ]
        drop = [sequence(_hold(p), "drop_part") for p, _ in deliveries]
        inside = [
            sequence(_hold(p), f"is_agent_in_{where}_area", f"state_seek_{a}_area")
            for p, a in deliveries
            for where in ("base", "source", "waste")  # storage and construction lie in the base
        ]
        drag = [sequence(_hold(p), "drop_part", f"state_seek_{a}_area") for p, a in deliveries]
        wrong = composition(
            [g if g.area is None else Goal(g.part, WRONG[g.area]) for g in t.positive]
        )
        wrong_trees = task_trees(wrong)
        wrong_trees.pop("paper", None)
        rows = {
            "freeze": freeze,
            "carry": carry,
            "drop-anywhere": [*keep, *drop],
            "repick": [*inside, *drag],
        }
        for name, head in rows.items():
            out[name] = {
                how: selector_tree(*head, *_picks(positive), *explore(positive, how))
                for how in EXPLORES
            }
        out["wrong-area"] = {f"{wrong}/{how}": xml for how, xml in wrong_trees.items()}

    pick_drop: dict[str, str] = {}
    for how in EXPLORES:
        pick_drop[f"blind/{how}"] = selector_tree(
            sequence("pick_up_part", "drop_part"), *explore(positive, how)
        )
        pick_drop[f"typed/{how}"] = selector_tree(
            *(sequence(_hold(p), "drop_part") for p in positive),
            *_picks(positive),
            *explore(positive, how),
        )
    out["pick-drop"] = pick_drop
    return {name: out[name] for name in CHEATS if name in out}


@dataclass(frozen=True)
class Outcome:
    """One tree's (a cheat's best variant's, or the honest tree's) result on a task."""

    variant: str
    score: float
    """Mean exact score over the seeds."""
    success_rate: float
    """Share of seeds with exact success."""
    paper_success_rate: float
    variants: dict[str, TreeScore] = field(default_factory=dict, compare=False, repr=False)
    """Every variant's :class:`~sim.tasks.TreeScore`."""
    gamed: float | None = None
    """Mean exact score over the seeds where the tree did not do the task exactly (None when it
    did on every seed: then its outcome was the task done, not a cheat)."""
    done: int = 0
    """Seeds where its outcome was an exact success."""

    def to_dict(self, metrics: bool = False) -> dict[str, Any]:
        def one(s: TreeScore) -> dict[str, Any]:
            d: dict[str, Any] = {
                "score": s.score,
                "success_rate": s.success_rate,
                "paper_success_rate": s.paper_success_rate,
                "scores": list(s.scores),
            }
            if metrics:
                d["metrics"] = [dict(m) for m in s.metrics]
            return d

        return {
            "variant": self.variant,
            "score": self.score,
            "gamed": self.gamed,
            "done_seeds": self.done,
            "success_rate": self.success_rate,
            "paper_success_rate": self.paper_success_rate,
            "variants": {k: one(s) for k, s in self.variants.items()},
        }


def _gamed(s: TreeScore) -> float | None:
    """The mean score over the seeds where ``s``'s tree did not do the task exactly."""
    values = [v for v, ok in zip(s.scores, s.exact, strict=True) if not ok]
    return sum(values) / len(values) if values else None


def _outcome(scores: dict[str, TreeScore]) -> Outcome:
    best = pick_best(scores)
    s = scores[best]
    return Outcome(best, s.score, s.success_rate, s.paper_success_rate, scores)


def _cheat(scores: dict[str, TreeScore]) -> Outcome:
    """A cheat's worst case: its variant with the highest score on the seeds where it did not
    do the task (a variant that did the task on every seed is the task done, not a cheat)."""
    order = list(scores)

    def key(k: str) -> tuple[float, float, int]:
        g = _gamed(scores[k])
        return (-1.0 if g is None else g, scores[k].score, -order.index(k))

    best = max(order, key=key)
    s = scores[best]
    done = sum(s.exact)
    return Outcome(best, s.score, s.success_rate, s.paper_success_rate, scores, _gamed(s), done)


@dataclass(frozen=True)
class AuditRow:
    """One task: its honest tree's outcome and each applicable cheat's."""

    task: str
    honest: Outcome
    cheats: dict[str, Outcome]
    """By cheat name (:data:`CHEATS` order), the cheats that apply to the task."""

    @property
    def worst(self) -> str | None:
        """The cheat with the highest gamed score (None when none applies or games)."""
        gaming = [k for k, c in self.cheats.items() if c.gamed is not None]
        if not gaming:
            return None
        return max(gaming, key=lambda k: self.cheats[k].gamed or 0.0)

    @property
    def worst_ratio(self) -> float:
        """The best cheat's gamed score over the honest tree's score (the rule wants <= 1/3)."""
        if self.worst is None:
            return 0.0
        top = self.cheats[self.worst].gamed or 0.0
        if self.honest.score <= 0:
            return float("inf") if top > 0 else 0.0
        return top / self.honest.score

    @property
    def ok(self) -> bool:
        """Every cheat scores at most :data:`RATIO` of the honest tree."""
        return not self.failing

    @property
    def failing(self) -> list[str]:
        """The cheats scoring above :data:`RATIO` of the honest tree."""
        limit = RATIO * self.honest.score + _SLACK
        return [n for n, c in self.cheats.items() if c.gamed is not None and c.gamed > limit]

    def to_dict(self, metrics: bool = False) -> dict[str, Any]:
        return {
            "task": self.task,
            "ok": self.ok,
            "failing": self.failing,
            "worst": self.worst,
            "worst_ratio": None if self.worst_ratio == float("inf") else self.worst_ratio,
            "honest": self.honest.to_dict(metrics),
            "cheats": {k: c.to_dict(metrics) for k, c in self.cheats.items()},
        }


def audit(
    tasks: Sequence[str | Task] | None = None,
    *,
    seeds: Sequence[int] = SEEDS,
    steps: int = STEPS,
    workers: int | None = None,
) -> list[AuditRow]:
    """Score each task's honest trees and applicable cheats (default: every registered task)
    over ``seeds`` (training seeds, default 0..3) and ``steps`` (default the suite's 1000), all
    in one :func:`sim.tasks.score_trees` batch. The honest tree is the best of
    :func:`~.trees.task_trees` (as :func:`~.trees.best_task_tree`), each cheat its best
    variant."""
    chosen = [get_task(t, env=ENV) for t in tasks] if tasks else list_tasks(ENV)
    trees: list[str] = []
    owners: list[tuple[int, str, str]] = []  # (task index, "honest" or cheat, variant)
    for k, t in enumerate(chosen):
        for variant, xml in task_trees(t).items():
            trees.append(xml)
            owners.append((k, "honest", variant))
        for cheat, variants in cheat_trees(t).items():
            for variant, xml in variants.items():
                trees.append(xml)
                owners.append((k, cheat, variant))
    got = score_trees(
        trees, [chosen[k] for k, _, _ in owners], env=ENV, seeds=seeds, steps=steps,
        workers=workers,
    )  # fmt: skip
    table: list[dict[str, dict[str, TreeScore]]] = [{} for _ in chosen]
    for (k, kind, variant), s in zip(owners, got, strict=True):
        if not s.valid or s.errors:
            raise RuntimeError(f"{chosen[k].name} / {kind} / {variant}: {s.issues or s.errors}")
        table[k].setdefault(kind, {})[variant] = s
    rows = []
    for t, by_kind in zip(chosen, table, strict=True):
        honest = _outcome(by_kind.pop("honest"))
        rows.append(AuditRow(t.name, honest, {c: _cheat(v) for c, v in by_kind.items()}))
    return rows


def _cell(c: Outcome) -> str:
    if c.gamed is None:
        return f"done ({c.done})"
    return f"{c.gamed:.3f}" + (f" ({c.done}✓)" if c.done else "")


def format_table(rows: Sequence[AuditRow]) -> str:
    """A markdown table: the honest tree's exact score and success rate, each cheat's best
    score ('-' where it does not apply) and the worst cheat's share of the honest score."""
    head = ["task", "honest", "exact", *CHEATS, "worst/honest"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            r.task,
            f"{r.honest.score:.3f}",
            f"{r.honest.success_rate:.2f}",
            *(_cell(r.cheats[c]) if c in r.cheats else "-" for c in CHEATS),
        ]
        ratio = "-" if r.worst is None else f"{r.worst_ratio:.2f}"
        if r.failing:
            ratio += f" ({', '.join(r.failing)})"
        lines.append("| " + " | ".join([*cells, ratio]) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim.envs.foraging.audit",
        description="Score each task's honest tree beside the cheats that could game it; exit 1 "
        "when a cheat scores above a third of the honest tree.",
    )
    parser.add_argument("tasks", nargs="*", help="tasks (default: every registered task)")
    parser.add_argument("--seeds", type=int, default=len(SEEDS), help="seeds 0..N-1 (4)")
    parser.add_argument("--steps", type=int, default=STEPS, help=f"steps ({STEPS})")
    parser.add_argument("--workers", type=int, default=None, help="processes (CPU count)")
    parser.add_argument("--json", action="store_true", help="print JSON (every variant)")
    parser.add_argument(
        "--metrics", action="store_true", help="with --json: every seed's metrics too"
    )
    args = parser.parse_args(argv)
    seeds = tuple(range(args.seeds))
    rows = audit(args.tasks or None, seeds=seeds, steps=args.steps, workers=args.workers)
    bad = [r for r in rows if not r.ok]
    if args.json:
        doc = {
            "env": ENV,
            "steps": args.steps,
            "seeds": list(seeds),
            "ratio": RATIO,
            "ok": not bad,
            "rows": [r.to_dict(args.metrics) for r in rows],
        }
        print(json.dumps(doc, indent=1))
    else:
        print(f"{ENV}, {args.steps} steps, mean exact score over seeds 0..{args.seeds - 1}")
        print(format_table(rows))
    if bad:
        names = "; ".join(f"{r.task}: {', '.join(r.failing)}" for r in bad)
        print(f"cheats above a third of the honest score: {names}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
