"""The ``zones-v0`` suite's floors and ceiling: what a constant tree, random trees and the
hand-written oracles do on the test split, under the exact rule.

* **best constant tree**: one tree for every test task. Candidates are :data:`CONSTANT_TREES`,
  every task's oracle (:mod:`~.oracles`) and random trees of the default grammar; the best is
  chosen on training seeds (0 ..) and reported on evaluation seeds (10^6 ..), beside the best
  any candidate reaches on the evaluation seeds themselves (an upper bound of the floor);
* **random trees**: the mean (and the best) exact success of random grammar trees;
* **oracle ceiling**: each test task's oracle on the evaluation seeds (proof it is solvable);
* **plain**: for a test task with ``avoid:hazard``, how often the oracle of its positive goal
  alone (which ignores the hazard) already passes: the seeds where the constraint never bit;
* **from training**: the best any training task's oracle does on the test task (what a model
  that only reproduces trained behaviours would reach).

Metrics do not depend on the task, so each (tree, seed) is simulated once and every task read
off it. ``python -m sim.envs.zones.floors [--seeds 10] [--random 100] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

from ...suites import Suite, get_suite
from .env import run_batch
from .oracles import oracle, oracles, rules
from .tasks import ZoneTask, get_task

SUITE = "zones-v0"

CONSTANT_TREES: dict[str, str] = {
    "stand still": rules(((), ("stop",))),
    "random walk": rules(((), ("state_random_walk",))),
    "follow the wall": rules(((), ("state_follow_wall",))),
    "walk, skirt the hazard": rules(
        (("is_near_hazard",), ("state_flee_hazard",)), ((), ("state_random_walk",))
    ),
    "wall, then the beacon": rules(
        (("is_beacon_visible",), ("state_seek_beacon",)), ((), ("state_follow_wall",))
    ),
    "flock, skirt the hazard, walk when alone": rules(
        (("is_near_hazard",), ("state_flee_hazard",)),
        (("is_alone",), ("state_random_walk",)),
        (("is_neighbour_near",), ("state_align_with_neighbours",)),
        ((), ("state_move_toward_neighbours",)),
    ),
    "explore dispersed, then hold in the east": rules(
        (("is_near_hazard",), ("state_flee_hazard",)),
        (("is_in_east_zone", "is_alone"), ("stop",)),
        (("is_alone",), ("state_random_walk",)),
        ((), ("state_move_away_from_neighbours",)),
    ),
}
"""Hand-picked candidates for one tree that does many tasks (beside every oracle)."""

CHUNK = 256
"""Simulations per batched world."""


def simulate(
    trees: Mapping[str, str], seeds: Sequence[int], *, steps: int
) -> dict[str, list[dict[str, Any]]]:
    """Metrics of every tree on every seed (one batched world per :data:`CHUNK` runs)."""
    jobs = [(name, tree, seed) for name, tree in trees.items() for seed in seeds]
    out: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for start in range(0, len(jobs), CHUNK):
        chunk = jobs[start : start + CHUNK]
        results = run_batch([(tree, seed) for _, tree, seed in chunk], {"steps": steps})
        for (name, _, _), result in zip(chunk, results, strict=True):
            if isinstance(result, BaseException):
                raise result
            out[name].append(result)
    return out


def success(runs: Sequence[Mapping[str, Any]], task: ZoneTask) -> float:
    """The share of runs that do ``task`` exactly."""
    return sum(task.exact_success(m) for m in runs) / len(runs) if runs else 0.0


def split_success(runs: Sequence[Mapping[str, Any]], tasks: Sequence[ZoneTask]) -> float:
    """Mean exact success over ``tasks`` x runs (one constant tree for every task)."""
    return sum(success(runs, t) for t in tasks) / len(tasks)


def random_trees(n: int, *, seed: int = 0) -> dict[str, str]:
    """``n`` trees sampled from the default grammar for the zones robot."""
    from minions.core.grammar import default_grammar
    from minions.core.sampling import Sampler
    from minions.core.tree import to_xml

    from .robot import ZoneRobot

    sampler = Sampler(default_grammar(), primitives=ZoneRobot)
    return {
        f"random {k}": to_xml(s.tree, pretty=False)
        for k, s in enumerate(sampler.sample_many(n, seed=seed))
    }


def measure(*, seeds: int = 10, random: int = 100, suite: Suite | None = None) -> dict[str, Any]:
    """Every figure of the module docstring, JSON-able."""
    s = suite or get_suite(SUITE)
    test = [get_task(t.name) for t in s.split("test")]  # as ZoneTasks
    eval_seeds = s.seeds(seeds)
    select_seeds = tuple(range(seeds))
    fixed = {**CONSTANT_TREES, **{f"oracle {k}": v for k, v in oracles().items()}}
    trained = [f"oracle {t.name}" for t in s.split("train")]
    rand = random_trees(random)
    plain = {
        t.name: oracle(str(t.positive)) for t in test if t.constraints
    }  # the positive goal's own oracle
    trees = {**fixed, **rand, **{f"plain {k}": v for k, v in plain.items()}}
    start = time.perf_counter()
    on_eval = simulate(trees, eval_seeds, steps=s.steps)
    on_select = simulate({**fixed, **rand}, select_seeds, steps=s.steps)
    elapsed = time.perf_counter() - start

    select_score = {name: split_success(runs, test) for name, runs in on_select.items()}
    eval_score = {name: split_success(on_eval[name], test) for name in select_score}
    best = max(select_score, key=lambda name: (select_score[name], name))
    best_eval = max(eval_score, key=lambda name: (eval_score[name], name))
    rand_scores = [eval_score[name] for name in rand]
    per_task = []
    for task in test:
        row: dict[str, Any] = {
            "task": task.name,
            "oracle": success(on_eval[f"oracle {task.name}"], task),
            "best_constant_tree": success(on_eval[best], task),
            "random_trees": sum(success(on_eval[n], task) for n in rand) / max(1, len(rand)),
            "from_training": max(success(on_eval[n], task) for n in trained),
        }
        if task.name in plain:
            row["plain"] = success(on_eval[f"plain {task.name}"], task)
        per_task.append(row)
    return {
        "suite": s.name,
        "steps": s.steps,
        "eval_seeds": [eval_seeds[0], eval_seeds[-1]],
        "selection_seeds": [select_seeds[0], select_seeds[-1]],
        "candidates": len(fixed) + len(rand),
        "best_constant_tree": {
            "name": best,
            "xml": trees[best],
            "test_exact_success": eval_score[best],
            "selection_exact_success": select_score[best],
        },
        "best_on_eval_seeds": {"name": best_eval, "test_exact_success": eval_score[best_eval]},
        "random_trees": {
            "n": len(rand),
            "mean_test_exact_success": sum(rand_scores) / max(1, len(rand_scores)),
            "best_test_exact_success": max(rand_scores, default=0.0),
        },
        "oracle_ceiling": sum(r["oracle"] for r in per_task) / len(per_task),
        "per_task": per_task,
        "simulations": sum(len(v) for v in on_eval.values())
        + sum(len(v) for v in on_select.values()),
        "seconds": elapsed,
    }


def report(f: Mapping[str, Any]) -> str:
    """The figures as text."""
    b, r = f["best_constant_tree"], f["random_trees"]
    lines = [
        f"{f['suite']}: test split, exact success, {f['steps']} steps, evaluation seeds "
        f"{f['eval_seeds'][0]:,}..{f['eval_seeds'][1]:,}",
        f"best constant tree (chosen on seeds {f['selection_seeds'][0]}..{f['selection_seeds'][1]}"
        f" among {f['candidates']}): {b['name']!r}  {b['test_exact_success']:.1%}",
        f"best of any candidate on the evaluation seeds: {f['best_on_eval_seeds']['name']!r}  "
        f"{f['best_on_eval_seeds']['test_exact_success']:.1%}",
        f"random grammar trees ({r['n']}): mean {r['mean_test_exact_success']:.1%}, best "
        f"{r['best_test_exact_success']:.1%}",
        f"oracle ceiling: {f['oracle_ceiling']:.1%}",
        "",
        f"{'test task':32s} {'oracle':>7s} {'const':>7s} {'random':>7s} {'plain':>7s} "
        f"{'train':>7s}",
    ]
    for row in f["per_task"]:
        plain = f"{row['plain']:7.0%}" if "plain" in row else f"{'-':>7s}"
        lines.append(
            f"{row['task']:32s} {row['oracle']:7.0%} {row['best_constant_tree']:7.0%} "
            f"{row['random_trees']:7.0%} {plain} {row['from_training']:7.0%}"
        )
    lines.append(f"({f['simulations']} simulations in {f['seconds']:.0f} s)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.envs.zones.floors", description=__doc__)
    parser.add_argument("--seeds", type=int, default=10, help="evaluation (and selection) seeds")
    parser.add_argument("--random", type=int, default=100, help="random grammar trees")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    figures = measure(seeds=args.seeds, random=args.random)
    print(json.dumps(figures, indent=1) if args.json else report(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
