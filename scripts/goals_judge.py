"""A goal library's trees on training seeds: the judge seeds and seeds no build looks at.

``minions train goals`` searches on seeds 0-7, keeps trees by the final seeds 100-103 and judges
later rounds on 200-211 (:data:`trainers.goals.JUDGE_SEEDS`). This prints each goal string's
tree's exact success on those judge seeds and on seeds 212-231, which neither the search nor the
choice of a tree used, so the second column says how well the kept trees hold up on new seeds
without touching an evaluation seed:

    python scripts/goals_judge.py minions/data/adapters/zones-goals-smollm2
    python scripts/goals_judge.py minions/data/adapters/foraging-goals-smollm2
"""

from __future__ import annotations

import argparse
from pathlib import Path

from minions.generation.goals import GoalLibrary
from trainers.evaluate import simulate_all, task_scorer
from trainers.goals import JUDGE_SEEDS

FRESH = tuple(range(212, 232))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", type=Path, help="a goals-first model directory (goals.json)")
    args = ap.parse_args()
    library = GoalLibrary.of_model(args.model)
    if library is None:
        raise SystemExit(f"{args.model} has no goals.json: not a goals-first model")
    steps = int(library.info.get("steps") or 0)
    if steps < 1:
        raise SystemExit(f"{args.model}/goals.json does not say its simulation steps")
    specs = sorted(library.trees)
    seeds = (*JUDGE_SEEDS, *FRESH)
    runs = simulate_all([library.trees[s] for s in specs], seeds, steps, library.env)
    scorer = task_scorer(library.env)
    totals = [0, 0]
    judged, new = f"{JUDGE_SEEDS[0]}-{JUDGE_SEEDS[-1]}", f"{FRESH[0]}-{FRESH[-1]}"
    print(f"{'goal string':40s} judge {judged}   new {new}")
    for spec, metrics in zip(specs, runs, strict=True):
        wins = [bool(m is not None and scorer(spec, m)[0]) for m in metrics]
        judge, fresh = sum(wins[: len(JUDGE_SEEDS)]), sum(wins[len(JUDGE_SEEDS) :])
        totals[0] += judge
        totals[1] += fresh
        print(f"{spec:40s} {judge:5d}/{len(JUDGE_SEEDS)}   {fresh:9d}/{len(FRESH)}")
    n = len(specs)
    print(
        f"all {n} trees: judge seeds {100 * totals[0] / (n * len(JUDGE_SEEDS)):.1f}%, "
        f"new seeds {100 * totals[1] / (n * len(FRESH)):.1f}%"
    )


if __name__ == "__main__":
    main()
