"""Reward benchmark: trees/s that ``sim.tasks.score_trees`` scores, in worker processes and in
one process (the baseline), on the same random trees in the same run.

Run: ``.venv/bin/python scripts/bench_reward.py [--trees 1000] [--steps 500] [--workers 2]
[--task maintain] [--json]``. The trees are sampled from the paper's grammar with the robot's
primitives (``minions.sample_trees``, seed 0), each scored for one seed; the validation time
(parse + grammar + primitives) is reported on its own line, and CPU time beside wall time (on a
busy machine the wall-clock speedup of the workers says little; trees per CPU-second does not
depend on the load).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

from minions import Validator, default_grammar, sample_trees, to_xml
from sim.envs.foraging.robot import RobotAgent
from sim.tasks import score_trees


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trees", type=int, default=1000, help="random trees (1000)")
    parser.add_argument("--steps", type=int, default=500, help="steps per simulation (500)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--task", default="maintain", help="the task scored (maintain)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)

    trees = [
        to_xml(s.tree, pretty=False)
        for s in sample_trees(args.trees, seed=0, primitives=RobotAgent)
    ]
    validator = Validator(default_grammar(), RobotAgent)
    start = time.perf_counter()
    assert all(validator.validate(t).valid for t in trees)
    validate_s = time.perf_counter() - start

    runs = {}
    for label, workers in ((f"{args.workers} workers", args.workers), ("1 process", 1)):
        start, cpu = time.perf_counter(), _cpu()
        got = score_trees(trees, args.task, seeds=(0,), steps=args.steps, workers=workers)
        seconds, cpu_s = time.perf_counter() - start, _cpu() - cpu
        runs[label] = {
            "seconds": round(seconds, 3),
            "trees_per_s": round(len(trees) / seconds, 1),
            "cpu_seconds": round(cpu_s, 3),
            "trees_per_cpu_s": round(len(trees) / cpu_s, 1),
            "errors": sum(bool(s.errors) for s in got),
            "mean_score": round(sum(s.score for s in got) / len(got), 4),
        }
    parallel, serial = runs[f"{args.workers} workers"], runs["1 process"]
    out = {
        "trees": len(trees),
        "distinct_trees": len(set(trees)),
        "steps": args.steps,
        "seeds": 1,
        "task": args.task,
        "validate_trees_per_s": round(len(trees) / validate_s, 1),
        "runs": runs,
        "speedup": round(serial["seconds"] / parallel["seconds"], 2),
        "load_average": round(os.getloadavg()[0], 1),
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"{len(trees)} random trees ({out['distinct_trees']} distinct) x 1 seed x {args.steps} "
        f"steps, task {args.task}, Foraging-v1"
    )
    for label, run in runs.items():
        print(
            f"  {label:>10}: {run['trees_per_s']:8.1f} trees/s  ({run['seconds']:.1f} s wall, "
            f"{run['trees_per_cpu_s']:.1f} trees per CPU-second, {run['errors']} failed, "
            f"mean score {run['mean_score']})"
        )
    print(f"  speedup over 1 process: {out['speedup']}x (load average {out['load_average']})")
    print(f"  validation alone: {out['validate_trees_per_s']:.0f} trees/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
