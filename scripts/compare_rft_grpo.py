"""RFT against GRPO at equal wall-clock, from one start model on the same training prompts.

The protocol, one command:

1. ``minions train rft`` — one iteration (K samples per prompt under the grammar, simulate,
   keep, train the start model's adapter on) with ``--rft-config``'s settings;
2. ``minions train grpo`` from the same start model on the same prompts (the same split into
   training and dev prompts) with ``--time-budget`` set to the RFT iteration's measured time
   (sampling + simulation + training; its dev evaluation excluded);
3. the start model, the RFT model and the GRPO model evaluated alike: the paper's 27 trials
   (``--eval paper``) or the first ``--dev-trees`` rows of a dev file (``--eval FILE``), greedy
   and grammar-constrained on llama.cpp, ``--seeds``, 1000 steps.

It prints a table and writes it (with every figure) to ``OUT/compare.md`` / ``compare.json``.
The runs are resumable (each goes on where it stopped when run again). Run it with nothing else
on the machine: the two trainings see the same cores one after the other.

    python scripts/compare_rft_grpo.py -o runs/cmp --model runs/sft-compose-heldout \\
        --prompts prompts.jsonl --rft-config rft.toml --grpo-config grpo.toml --eval paper

The TOML files hold the two loops' own settings (``minions train rft|grpo --config``); this
script sets their model, prompts and output directories and GRPO's time budget.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from trainers.config import GRPOConfig, RFTConfig, load_toml, make_config


def _evaluate(model: str, how: str, args: argparse.Namespace) -> dict[str, Any]:
    from trainers.evaluate import evaluate_paper, evaluate_rows

    if how == "paper":
        r = evaluate_paper(model, steps=1000, seeds=args.seeds, progress=False)
        return {
            "success": r["success"],
            "validity": r["validity"],
            "per_task": dict(r["by_task"]),
            "good_in_storage": r["good_in_storage"],
            "scrap_in_waste": r["scrap_in_waste"],
        }
    from trainers.data import read_rows

    rows = read_rows(how)[: args.dev_trees]
    r = evaluate_rows(model, rows, shots=(0, 0, 1, 2), steps=1000, seeds=args.seeds, progress=False)
    return {"success": r["success"], "validity": r["validity"], "score": r["score"]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", required=True)
    parser.add_argument("--model", required=True, help="the start model (both loops)")
    parser.add_argument("--prompts", required=True, help="training prompts JSONL")
    parser.add_argument("--rft-config", default=None, metavar="TOML")
    parser.add_argument("--grpo-config", default=None, metavar="TOML")
    parser.add_argument("--eval", default="paper", help="'paper' or a dev rows JSONL file")
    parser.add_argument("--dev-trees", type=int, default=24)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()

    from trainers.grpo import run_grpo
    from trainers.rft import run_rft

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    common = {"model": args.model, "prompts": args.prompts}
    rft_values = load_toml(args.rft_config) if args.rft_config else {}
    rft = make_config(
        RFTConfig, {**rft_values, **common, "output_dir": str(out / "rft"), "iterations": 1}
    )
    table = run_rft(rft, resume=True)
    seconds = table["rows"][0]["seconds"]
    budget = seconds["sample"] + seconds["simulate"] + seconds["train"]
    grpo_values = load_toml(args.grpo_config) if args.grpo_config else {}
    grpo = make_config(
        GRPOConfig,
        {**grpo_values, **common, "output_dir": str(out / "grpo"), "time_budget": budget},
    )
    grpo = dataclasses.replace(grpo, max_steps=max(grpo.max_steps, 1000))  # the budget decides
    summary = run_grpo(grpo, resume=(out / "grpo").is_dir())
    results = []
    for label, model, train_seconds in (
        ("start", args.model, 0.0),
        ("RFT, 1 iteration", str(out / "rft" / "model"), budget),
        (f"GRPO, {summary['steps']} steps", summary["model"], summary["train_seconds"]),
    ):
        ev = _evaluate(model, args.eval, args)
        results.append({"label": label, "model": model, "train_seconds": train_seconds, **ev})
        print(label, json.dumps(ev), flush=True)
    lines = [
        f"Evaluation: {args.eval} (seeds {', '.join(map(str, args.seeds))}, 1000 steps)",
        "",
        "| model | training s | valid | success | detail |",
        "|---|---|---|---|---|",
    ]
    for r in results:
        if "per_task" in r:
            detail = ", ".join(f"{t} {v:.0%}" for t, v in r["per_task"].items())
            detail += f"; good→storage {r['good_in_storage']:.0%}"
            detail += f", scrap→waste {r['scrap_in_waste']:.0%}"
        else:
            detail = f"mean task score {r['score']:.3f}"
        lines.append(
            f"| {r['label']} | {r['train_seconds']:.0f} | {r['validity']:.0%} "
            f"| {r['success']:.1%} | {detail} |"
        )
    text = "\n".join(lines) + "\n"
    (out / "compare.md").write_text(text)
    (out / "compare.json").write_text(json.dumps({"budget": budget, "rows": results}, indent=2))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
