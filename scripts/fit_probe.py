"""Does a trained model write what it was taught? Greedy constrained trees for a sample of its own
training prompts, compared with the trees its rows teach for each prompt.

A model that writes its taught tree for few of its training prompts is underfit at the tokens
that decide the tree, however low its mean training loss (most tree tokens are forced by the
grammar and easy); such a model cannot be expected to generalise to new wordings. Nothing is
simulated: a written tree counts when it equals (compact XML) one of the prompt's taught trees.

    python scripts/fit_probe.py --model runs/zchoice/model --env Zones-v0 \\
        --rows runs/zchoice/iter-1/train.jsonl -n 60

prints the share reproduced, overall and per task, and writes ``--json``.
"""

from __future__ import annotations

import argparse
import json
import random
from collections import defaultdict
from pathlib import Path

from minions import parse_xml, to_xml
from minions.generation.backends import load_backend
from minions.generation.generate import TreeGenerator
from trainers.datasets.tasks import agent_of
from trainers.rft import read_rows_loose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--env", default="Foraging-v1")
    ap.add_argument("--rows", required=True, help="the model's training rows (JSONL)")
    ap.add_argument("-n", type=int, default=60, help="training prompts sampled (0: all)")
    ap.add_argument("--seed", type=int, default=0, help="which prompts are sampled")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    taught: dict[str, set[str]] = defaultdict(set)
    style: dict[str, str] = {}
    task: dict[str, str] = {}
    for row in read_rows_loose(args.rows):
        if row.tree and row.task:
            taught[row.prompt].add(to_xml(parse_xml(row.tree), pretty=False))
            style.setdefault(row.prompt, row.style)
            task.setdefault(row.prompt, row.task)
    prompts = sorted(taught)
    random.Random(args.seed).shuffle(prompts)
    if args.n:
        prompts = prompts[: args.n]
    backend = load_backend("llama", args.model)
    gen = TreeGenerator(backend, agent=agent_of(args.env), env=args.env)
    per_task: dict[str, list[int]] = defaultdict(list)
    for prompt in prompts:
        made = gen.generate(prompt, style=style[prompt], shots=0, temperature=0.0)  # greedy
        tree = to_xml(parse_xml(made.xml), pretty=False) if made.valid and made.xml else ""
        per_task[task[prompt]].append(int(tree in taught[prompt]))
    hits = sum(sum(v) for v in per_task.values())
    print(f"{args.model}: {hits}/{len(prompts)} training prompts get a taught tree")
    for name, got in sorted(per_task.items()):
        print(f"  {name}: {sum(got)}/{len(got)}")
    if args.json:
        report = {"args": vars(args) | {"json": str(args.json)}, "reproduced": hits,
                  "prompts": len(prompts), "per_task": dict(per_task)}  # fmt: skip
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
