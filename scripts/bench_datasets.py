"""Method A benchmark: candidate trees per second sampled, populated, described, simulated and
filtered (``trainers.datasets.method_a``), against the bare simulation of the same trees
(``sim.tasks.score_trees``, the baseline) in the same run, and the acceptance rate of each rule.

Run: ``.venv/bin/python scripts/bench_datasets.py [--trees 1000] [--steps 500] [--workers 2]
[--json]``. Method A runs with no rule (every candidate is kept, so exactly ``--trees``
candidates are simulated, one seed each, no teacher); each rule of ``RULES`` is then applied
to the same simulated metrics, which is what the filter does. CPU time (this process and its
workers) is printed beside wall time: on a busy machine trees per CPU-second says more.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

from trainers.datasets.filters import Filter
from trainers.datasets.io import read_rows
from trainers.datasets.method_a import method_a

RULES = (
    "good_parts_picked_up>0",
    "scrap_parts_picked_up>0",
    "good_parts_in_storage>0",
    "scrap_parts_in_waste>0",
    "success(find)==1",
    "success(clean)==1",
    "success(maintain)==1",
    "score(maintain)>=0.3",
)


def _cpu() -> float:
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trees", type=int, default=1000, help="candidate trees (1000)")
    parser.add_argument("--steps", type=int, default=500, help="steps per simulation (500)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)

    from sim.tasks import score_trees

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "a.jsonl"
        wall, cpu = time.perf_counter(), _cpu()
        stats = method_a(
            args.trees,
            out,
            steps=args.steps,
            chunk=250,
            attempts=1,
            workers=args.workers,
            progress=not args.json,
        )
        a_wall, a_cpu = time.perf_counter() - wall, _cpu() - cpu
        rows = [r for r in read_rows(out) if r["style"] == "technical"]
    trees = [r["tree"] for r in rows]
    runs = [r["metrics"] for r in rows]
    wall, cpu = time.perf_counter(), _cpu()
    score_trees(trees, "maintain", steps=args.steps, workers=args.workers)
    b_wall, b_cpu = time.perf_counter() - wall, _cpu() - cpu
    acceptance = {}
    for rule in RULES:
        f = Filter.parse([rule])
        acceptance[rule] = sum(f.accepts(m) for m in runs) / len(runs)
    result = {
        "candidates": stats.candidates,
        "steps": args.steps,
        "workers": args.workers,
        "method_a_trees_per_s": round(stats.candidates / a_wall, 1),
        "method_a_trees_per_cpu_s": round(stats.candidates / a_cpu, 1),
        "baseline_trees_per_s": round(len(trees) / b_wall, 1),
        "baseline_trees_per_cpu_s": round(len(trees) / b_cpu, 1),
        "ratio_wall": round(b_wall / a_wall, 3),
        "acceptance": acceptance,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"Method A: {result['method_a_trees_per_s']} candidate trees/s "
        f"({result['method_a_trees_per_cpu_s']} per CPU-s), {stats.candidates} trees, "
        f"{args.steps} steps, {args.workers} workers"
    )
    print(
        f"baseline (score_trees on the same trees): {result['baseline_trees_per_s']} trees/s "
        f"({result['baseline_trees_per_cpu_s']} per CPU-s); Method A runs at "
        f"{result['ratio_wall']:.2f}x the baseline's wall-clock rate"
    )
    print("acceptance per rule (share of candidates kept):")
    for rule, share in acceptance.items():
        print(f"  {rule:28s} {share:7.2%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
