"""A goals-first model's ceiling: each test task's true goal string, then the library's tree.

A goals-first model (``minions train goals``) answers with its library's tree for the goals it
names, so no prompt can do better than the library's tree for the prompt's true goals. This
prints that figure per test task and overall (every test task has the same number of prompts,
so the mean over tasks is the mean over prompts), on the suite's evaluation seeds, judged by the
exact rule, as ``minions experiment run`` scores the model:

    python scripts/goals_ceiling.py minions/data/adapters/zones-goals-smollm2
    python scripts/goals_ceiling.py minions/data/adapters/foraging-goals-smollm2
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

from minions.generation.goals import GoalLibrary
from sim.suites import get_suite, suites_of
from trainers.evaluate import simulate_all, task_scorer
from trainers.goals import canonical


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", type=Path, help="a goals-first model directory (goals.json)")
    ap.add_argument("--suite", default="", help="default: the library's world's first suite")
    ap.add_argument("--seeds", type=int, default=3, help="evaluation seeds per task")
    args = ap.parse_args()

    library = GoalLibrary.of_model(args.model)
    if library is None:
        raise SystemExit(f"{args.model} has no goals.json: not a goals-first model")
    suite = get_suite(args.suite or suites_of(library.env)[0].name)
    if suite.env != library.env:
        raise SystemExit(f"suite {suite.name} is for {suite.env}; this library is {library.env}'s")
    tasks = list(suite.split("test"))
    trees = [library.tree(canonical(t.name, library.env) or "") for t in tasks]
    runs = simulate_all(trees, suite.seeds(args.seeds), suite.steps, library.env)
    scorer = task_scorer(library.env)
    by_kind: dict[str, list[float]] = defaultdict(list)
    for task, tree, metrics in zip(tasks, trees, runs, strict=True):
        wins = [bool(m is not None and scorer(task.name, m)[0]) for m in metrics]
        value = sum(wins) / len(wins) if tree is not None else 0.0
        by_kind[task.kind].append(value)
        print(f"{task.name:34s} {task.kind:20s} {100 * value:5.1f}%")
    for kind, values in sorted(by_kind.items()):
        print(f"{kind}: {100 * sum(values) / len(values):.1f}%")
    every = [v for values in by_kind.values() for v in values]
    print(f"all: {100 * sum(every) / len(every):.1f}% ({len(every)} tasks)")


if __name__ == "__main__":
    main()
