"""Adaptation, measured on hidden prompts: ``minions train adapt`` on a family of task specs, the
benchmark's test prompts after every iteration.

The protocol, one command:

1. the start model (trained without the family) on the ``foraging-v1`` test split: iteration 0;
2. ``minions train adapt`` on the family's specs (goal strings only: the loop writes its own
   prompts, samples, simulates on training seeds, keeps, trains beside a replay of ``--replay``),
   one iteration at a time (``--iterations i --resume``);
   a spec no sample solves gets the loop's simulator-guided search, seeded with its samples
   (``--search-generations``);
3. after each iteration, the iteration's model on the same test split: the family's tasks (whose
   hand-written prompts the loop never read) and the other test tasks (which must not regress),
   greedy, grammar-constrained, evaluation seeds from 10^6, 1000 steps.

It writes ``OUT/adaptation.md`` / ``adaptation.json`` / ``adaptation.png`` (exact success on the
family and on the other tasks per iteration, with each iteration's wall time and peak memory) and
prints the table. Every stage resumes where it stopped when run again.

    python scripts/adapt_experiment.py -o runs/adapt-waste --start runs/sft-v2 \\
        --specs "good:waste,scrap:storage;good:waste;good:waste,scrap:construction;\\
good:waste,scrap:source" --replay runs/ds-v2/train.jsonl --iterations 3 -k 4
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from minions.cli import main as cli
from trainers.experiment import stats
from trainers.experiment.store import load_trials


def _evaluate(model: str, out: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Exact success of ``model`` on the family's test prompts and on the other test tasks'."""
    floors = Path("docs/benchmark/foraging-v1/floors.json")
    out.mkdir(parents=True, exist_ok=True)
    if floors.is_file() and not (out / "floors.json").exists():
        shutil.copy(floors, out / "floors.json")  # same seeds and steps: not recomputed
    argv = ["experiment", "run", "-o", str(out), "--suite", "foraging-v1", "--split", "test"]
    argv += ["--models", model, "--conditions", "constrained", "--shots", "0"]
    argv += ["--seeds", str(args.seeds), "--no-progress"]
    if args.family_only:
        argv += ["--tasks", ";".join(args.family)]
    if cli(argv) != 0:
        raise SystemExit(f"the evaluation of {model} failed")
    rows = load_trials(out)
    family = [r for r in rows if r["task"] in args.family]
    others = [r for r in rows if r["task"] not in args.family]
    return {
        "family": stats.mean_over([stats.exact(r) for r in family]) if family else None,
        "others": stats.mean_over([stats.exact(r) for r in others]) if others else None,
        "family_trials": len(family),
        "other_trials": len(others),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", required=True, type=Path)
    ap.add_argument("--start", required=True, help="the model to adapt (trained without them)")
    ap.add_argument("--specs", required=True, help="the family's task specs, ';'-separated")
    ap.add_argument("--replay", default="", help="rows the start model was trained on")
    ap.add_argument("--replay-rows", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("-k", type=int, default=4, help="samples per prompt")
    ap.add_argument("--epochs", default="1")
    ap.add_argument("--learning-rate", default="1e-3", help="the adapter's (1e-3)")
    ap.add_argument("--threads", default="2")
    ap.add_argument("--seeds", type=int, default=3, help="evaluation seeds per trial")
    ap.add_argument("--family-only", action="store_true", help="evaluate the family's tasks only")
    ap.add_argument(
        "--search-generations",
        default="20",
        help="generations of the loop's search for the specs no sample solves (0: none)",
    )
    args = ap.parse_args()
    args.family = [s.strip() for s in args.specs.split(";") if s.strip()]
    args.out.mkdir(parents=True, exist_ok=True)
    table_path = args.out / "adaptation.json"
    table: dict[str, Any] = (
        json.loads(table_path.read_text()) if table_path.is_file() else {"rows": []}
    )
    done = {r["iteration"] for r in table["rows"]}
    if 0 not in done:
        table["rows"].append({"iteration": 0, **_evaluate(args.start, args.out / "eval-0", args)})
        _write(args.out, table)
    loop = args.out / "adapt"
    for it in range(1, args.iterations + 1):
        if it in done:
            continue
        argv = ["train", "adapt", "-o", str(loop), "--model", args.start, "--tasks", args.specs]
        argv += ["-k", str(args.k), "--iterations", str(it), "--epochs", args.epochs]
        argv += ["--threads", args.threads, "--dev-trees", "0"]
        argv += ["--learning-rate", args.learning_rate]
        argv += ["--search-generations", args.search_generations]
        if args.replay:
            argv += ["--replay", args.replay, "--replay-rows", str(args.replay_rows)]
        if loop.exists():
            argv.append("--resume")
        start = time.perf_counter()
        if cli(argv) != 0:
            raise SystemExit(f"adapt iteration {it} failed")
        seconds = time.perf_counter() - start
        peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        model = loop / f"iter-{it}" / "model"
        if not (model / "minions.json").is_file():
            raise SystemExit(f"iteration {it} kept no tree, so it trained no model")
        adapt_row = json.loads((loop / "iterations.json").read_text())["rows"][-1]
        row = {
            "iteration": it,
            **_evaluate(str(model), args.out / f"eval-{it}", args),
            "adapt_seconds": round(seconds, 1),
            "peak_rss_gb": round(peak_gb, 2),
            "kept_new": adapt_row["kept_new"],
            "searched_tasks": adapt_row.get("searched_tasks", 0),
            "search_solved": adapt_row.get("search_solved", 0),
            "searched_rows": adapt_row.get("searched_rows", 0),
            "rows": adapt_row["rows"],
            "replay_rows": adapt_row.get("replay_rows"),
            "distinct_per_task": adapt_row.get("distinct_per_task"),
            "sample_success": adapt_row["success"],
        }
        table["rows"].append(row)
        _write(args.out, table)
    print((args.out / "adaptation.md").read_text())
    return 0


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f}"


def _searched(row: dict[str, Any]) -> str:
    if "searched_tasks" not in row:
        return ""
    return f"{row['searched_tasks']} ({row['search_solved']})"


def _write(out: Path, table: dict[str, Any]) -> None:
    (out / "adaptation.json").write_text(json.dumps(table, indent=2) + "\n")
    lines = [
        "| iteration | family exact % | other test tasks exact % | samples' success | kept "
        "| specs searched (solved) | rows | replay | min distinct trees per task | adapt s "
        "| peak RSS GB |",
        "|" + " --- |" * 11,
    ]
    for r in table["rows"]:
        distinct = r.get("distinct_per_task") or {}
        lines.append(
            f"| {r['iteration']} | {_pct(r['family'])} ({r['family_trials']}) "
            f"| {_pct(r['others'])} ({r['other_trials']}) "
            f"| {_pct(r.get('sample_success'))} | {r.get('kept_new', '')} "
            f"| {_searched(r)} | {r.get('rows', '')} "
            f"| {r.get('replay_rows', '')} | {min(distinct.values()) if distinct else ''} "
            f"| {r.get('adapt_seconds', '')} | {r.get('peak_rss_gb', '')} |"
        )
    (out / "adaptation.md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [r["iteration"] for r in table["rows"]]
    fig, ax = plt.subplots(figsize=(5.5, 3.2), dpi=110)
    for key, label in (("family", "adapted family (hidden prompts)"), ("others", "other tasks")):
        ys = [r[key] for r in table["rows"]]
        if all(y is not None for y in ys):
            ax.plot(its, [100 * y for y in ys], marker="o", label=label)
    ax.set_xlabel("adapt iteration (0: the start model)")
    ax.set_ylabel("exact success %")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "adaptation.png")
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
