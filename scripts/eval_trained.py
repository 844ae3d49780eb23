"""The shipped trained model against the untrained base on the paper's nine prompts.

Nine prompts (three tasks × three styles, ``minions/data/paper_prompts.json``) × 0, 1 and 2
shots = 27 trials per model, greedy and grammar-constrained on llama.cpp, each tree simulated
for 1000 steps on seeds 0, 1 and 2; success is the paper's rule (each of the task's metrics
above zero), averaged over trials and seeds. Each model is prompted in its own format (the
untrained base in the chat format, a trained model in the compact format it was trained on).

    python scripts/eval_trained.py                       # default vs smollm2-135m
    python scripts/eval_trained.py --models DIR smollm2-135m --out results.json
    python scripts/eval_trained.py --dev-data data.jsonl   # the held-out dev prompts instead

``--dev-data`` splits the dataset as training did (10% of its prompts, seed 0) and evaluates the
dev rows 0-shot (validity, mean task score, success) instead of the paper's prompts.
``--dev-file`` evaluates the first ``--dev-trees`` rows of a dev file as ``minions train sft``
does at its end (shots cycling through ``--dev-shots``), so the untrained base gets the SFT
run's own dev figure:

    python scripts/eval_trained.py --models smollm2-135m --dev-file runs/ds-compose/dev.jsonl \
        --dev-trees 24 --dev-shots 0 0 1 2 --seeds 0 1
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from trainers.evaluate import evaluate_paper, format_table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["default", "smollm2-135m"])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--shots", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", default=None, help="write the full results as JSON")
    parser.add_argument("--dev-data", default=None, metavar="FILE", help="dataset to split")
    parser.add_argument("--dev-file", default=None, metavar="FILE", help="dev rows to evaluate")
    parser.add_argument("--dev-trees", type=int, default=24, help="rows of --dev-file (24)")
    parser.add_argument("--dev-shots", type=int, nargs="+", default=[0, 0, 1, 2])
    args = parser.parse_args()
    if args.dev_file:
        from trainers.data import read_rows
        from trainers.evaluate import evaluate_rows

        rows = read_rows(args.dev_file)[: args.dev_trees]
        for model in args.models:
            r = evaluate_rows(
                model,
                rows,
                shots=args.dev_shots,
                steps=args.steps,
                seeds=args.seeds,
                progress=False,
            )
            print(
                f"{model}: {r['n']} dev prompts, valid {r['validity']:.0%}, "
                f"success {r['success']:.1%}, score {r['score']:.3f}"
            )
        return 0
    if args.dev_data:
        from trainers.data import read_rows, split_dev
        from trainers.evaluate import evaluate_rows

        _, dev = split_dev(read_rows(args.dev_data), 0.1, 0)
        for model in args.models:
            r = evaluate_rows(model, dev, steps=args.steps, seeds=args.seeds, progress=False)
            print(
                f"{model}: {r['n']} dev prompts, valid {r['validity']:.0%}, "
                f"success {r['success']:.1%}, score {r['score']:.3f}"
            )
        return 0
    results = []
    for model in args.models:
        results.append(evaluate_paper(model, shots=args.shots, steps=args.steps, seeds=args.seeds))
        print(format_table(results[-1:]), flush=True)
    print()
    print(format_table(results))
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
