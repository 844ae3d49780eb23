"""Is a test-split miss the wording or the tree? A model adapted to task specs, read on fresh
template prompts for those specs (the loop's own kind of wording, written with other seeds and
none of them a prompt it trained on) beside the suite's hand-written test prompts, with the same
greedy decoding, evaluation seeds and steps.

With ``--taught train.jsonl`` (the loop's last training rows) a third column: how often the
trees it was taught for each task succeed on the same seeds, the ceiling of what it can write.
High on the template prompts and low on the hand-written ones: the model has the trees and
misses the words. Low on both while the taught trees succeed: it memorised its training
prompts rather than the templates' language. Low taught trees: the teacher's trees are at fault.

    python scripts/template_probe.py --model minions/data/adapters/zones-smollm2 \\
        --env Zones-v0 --suite zones-v0 --per-style 2 --exclude runs/zadapt-s/iter-*/train.jsonl \\
        --taught runs/zadapt-s/iter-3/train.jsonl

prints a table (exact success % per task, template vs hand-written) and writes ``--json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from sim.suites import get_suite
from trainers.data import Row
from trainers.datasets.recipe import task_seed
from trainers.datasets.templates import STYLES, prompts_for
from trainers.evaluate import evaluate_rows, simulate_all, task_scorer
from trainers.experiment import stats
from trainers.rft import read_rows_loose


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs) if xs else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--env", default="Foraging-v1")
    ap.add_argument("--suite", default="foraging-v1")
    ap.add_argument("--per-style", type=int, default=2, help="template prompts per task and style")
    ap.add_argument("--seeds", type=int, default=3, help="evaluation seeds per prompt")
    ap.add_argument("--seed", type=int, default=777, help="the template prompts' seed")
    ap.add_argument("--exclude", nargs="*", default=[], help="JSONL rows whose prompts to skip")
    ap.add_argument("--taught", default="", help="JSONL rows: the trees the model was taught")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    suite = get_suite(args.suite)
    seen = {r.prompt for path in args.exclude for r in read_rows_loose(path)}
    hand = [
        Row(prompt=p.text, tree="", style="layman", task=t.name) for t, p in suite.test_prompts()
    ]
    seen |= {r.prompt for r in hand}
    written = []
    for st in suite.split("test"):
        for style in STYLES:
            seed = task_seed(args.seed, f"probe/{st.name}/{style}")
            for text in prompts_for(st.task, style, args.per_style, env=args.env, seed=seed):
                if text not in seen:
                    written.append(Row(prompt=text, tree="", style=style, task=st.name))
    seeds = suite.seeds(args.seeds)
    result = evaluate_rows(  # one model load for both sets, split back by position
        args.model, [*written, *hand], steps=suite.steps, seeds=seeds, progress=False, env=args.env
    )
    figures: dict[str, dict[str, Any]] = {}
    for label, part in (
        ("template", result["rows"][: len(written)]),
        ("hand-written", result["rows"][len(written) :]),
    ):
        per_task: dict[str, list[float]] = {}
        for row in part:
            if row["success"] is not None:  # as evaluate_rows' mean: a row with no run is left out
                per_task.setdefault(row["task"], []).append(float(row["success"]))
        success = stats.mean_over(row["success"] for row in part)
        figures[label] = {"success": success, "per_task": per_task, "n": len(part)}
    taught: dict[str, list[float]] = {}
    if args.taught:
        trees = sorted({(r.task, r.tree) for r in read_rows_loose(args.taught) if r.tree})
        test_names = {r.task for r in hand}
        trees = [(task, tree) for task, tree in trees if task in test_names]
        scorer = task_scorer(args.env)
        sims = simulate_all([tree for _, tree in trees], seeds, suite.steps, args.env)
        for (task, _), runs in zip(trees, sims, strict=True):
            wins = [0.0 if (m := stats.ran(r)) is None else float(scorer(task, m)[0]) for r in runs]
            taught.setdefault(task, []).append(sum(wins) / len(wins))
        figures["taught"] = {"per_task": taught}
    head = ["template prompts", "hand-written prompts"] + (["taught trees"] if taught else [])
    print(f"| task | {' | '.join(head)} |\n|{' --- |' * (len(head) + 1)}")
    for st in suite.split("test"):
        cells = []
        for label in figures:
            got = figures[label]["per_task"].get(st.name, [])
            cells.append(f"{100 * _mean(got):.1f} ({len(got)})")
        print(f"| {st.name} | {' | '.join(cells)} |")
    t, h = figures["template"], figures["hand-written"]
    row = f"| all | {100 * t['success']:.1f} ({t['n']}) | {100 * h['success']:.1f} ({h['n']}) |"
    if taught:
        row += f" {100 * _mean([_mean(v) for v in taught.values()]):.1f} (task mean) |"
    print(row)
    if args.json:
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, **figures}))


if __name__ == "__main__":
    main()
