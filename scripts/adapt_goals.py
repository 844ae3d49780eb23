"""Adaptation of a goals-first model to a family of tasks it was built without, measured on the
benchmark's hidden test prompts (issue 17's protocol for ``minions train goals --adapt-from``).

1. The start model: ``minions train goals --tasks <the other test tasks>``, a goals-first model
   built without the family. Its library takes ``--library-from``'s searched trees for the goal
   strings it keeps (default: the shipped ``foraging-goals``, whose trees the same search found;
   this saves the search's time, and the family's trees are not among them), so its grammar
   cannot name the family's goal strings at all.
2. The adapted model: ``minions train goals --adapt-from <start> --tasks <family>``: the search
   finds trees for the family's goal strings on training seeds (from random trees and the start
   model's own), and the start adapter trains on on template rows for them beside a replay of its
   own goal strings' rows. No hand-written prompt, no evaluation seed, no answer tree from
   outside the simulator goes into it.
3. Both on the suite's test split, 0-shot, constrained, greedy, 3 evaluation seeds: the family's
   tasks and the other test tasks (which must not lose more than 3 points).

Writes ``OUT/adaptation.md`` and ``OUT/adaptation.json`` and prints the table; every stage resumes
when run again::

    python scripts/adapt_goals.py -o runs/adapt-goals-waste \\
        --family "good:waste,scrap:storage;good:waste;good:waste,scrap:construction;\\
good:waste,scrap:source"
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from minions.cli import main as cli
from sim.suites import get_suite
from trainers.experiment import stats
from trainers.experiment.store import load_trials


def _evaluate(model: Path, out: Path, args: argparse.Namespace) -> dict[str, Any]:
    argv = ["experiment", "run", "-o", str(out), "--suite", args.suite, "--split", "test"]
    argv += ["--models", str(model), "--conditions", "constrained", "--shots", "0"]
    argv += ["--seeds", str(args.seeds), "--no-progress", "--env", args.env]
    if cli(argv) != 0:  # a finished grid is read back, a killed one resumes
        raise SystemExit(f"the evaluation of {model} failed")
    rows = load_trials(out)
    family = [r for r in rows if r["task"] in args.family]
    others = [r for r in rows if r["task"] not in args.family]
    return {
        "family": stats.mean_over([stats.exact(r) for r in family]),
        "others": stats.mean_over([stats.exact(r) for r in others]),
        "family_trials": len(family),
        "other_trials": len(others),
    }


def _build(argv: list[str], out: Path) -> dict[str, Any]:
    started = time.perf_counter()
    if cli([*argv, "-o", str(out), *(["--resume"] if out.exists() else [])]) != 0:
        raise SystemExit(f"`minions {' '.join(argv)}` failed")
    build = json.loads((out / "goals-build.json").read_text())
    return {
        "seconds": round(time.perf_counter() - started, 1),
        "build_seconds": build.get("seconds"),
        "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
        "train": json.loads((out / "goals-train.json").read_text()) | {"losses": None},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", required=True, type=Path)
    ap.add_argument("--family", required=True, help="the family's test tasks, ';'-separated")
    ap.add_argument("--env", default="Foraging-v1")
    ap.add_argument("--suite", default="foraging-v1")
    ap.add_argument("--library-from", default="foraging-goals", help="the start model's trees")
    ap.add_argument("--epochs", default="2", help="both adapters' epochs")
    ap.add_argument("--replay", default="1.0", help="replayed rows per new row")
    ap.add_argument("--seeds", type=int, default=3, help="evaluation seeds per prompt")
    args = ap.parse_args()
    suite = get_suite(args.suite)
    test = [t.name for t in suite.split("test")]
    args.family = [s.strip() for s in args.family.split(";") if s.strip()]
    unknown = sorted(set(args.family) - set(test))
    if unknown:
        raise SystemExit(f"not test tasks of {args.suite}: {', '.join(unknown)}")
    others = [t for t in test if t not in args.family]
    args.out.mkdir(parents=True, exist_ok=True)
    common = ["train", "goals", "--env", args.env, "--suite", args.suite, "--epochs", args.epochs]

    table: dict[str, Any] = {"family": args.family, "rows": []}
    start = args.out / "start"
    built = _build(
        [*common, "--tasks", ";".join(others), "--library-from", args.library_from], start
    )
    table["rows"].append({"model": "start", **built, **_evaluate(start, args.out / "eval-0", args)})
    adapted = args.out / "adapted"
    argv = [*common, "--tasks", ";".join(args.family), "--adapt-from", str(start)]
    built = _build([*argv, "--replay", args.replay], adapted)
    table["rows"].append(
        {"model": "adapted", **built, **_evaluate(adapted, args.out / "eval-1", args)}
    )
    (args.out / "adaptation.json").write_text(json.dumps(table, indent=2) + "\n")
    lines = [
        "| model | family exact % (trials) | other test tasks exact % (trials) | build s "
        "| rows (replayed) | peak RSS GB |",
        "|" + " --- |" * 6,
    ]
    for r in table["rows"]:
        lines.append(
            f"| {r['model']} | {100 * r['family']:.1f} ({r['family_trials']}) "
            f"| {100 * r['others']:.1f} ({r['other_trials']}) | {r['build_seconds']} "
            f"| {r['train']['rows']} ({r['train'].get('replay_rows', 0)}) | {r['peak_rss_gb']} |"
        )
    (args.out / "adaptation.md").write_text("\n".join(lines) + "\n")
    print((args.out / "adaptation.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
