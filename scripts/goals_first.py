"""Goals first, then a tree: the test split when the model only names the goals.

``scripts/spec_probe.py`` trains an adapter that answers a task's goal string from template
prompts alone. This script puts it in front of the simulator: for every hand-written test
prompt of a suite, the adapter writes the goal string; each distinct goal string it writes is
searched for once (the simulator-guided search of ``minions dataset search``, on training seeds
0-3 and the search's own final seeds, never an evaluation seed; no hand-written tree); the best
tree found for the written goals is the prompt's answer, simulated on the suite's evaluation
seeds and judged by the exact rule of the prompt's *true* task. Beside it, the same with the
true goal string (the design's ceiling with these searched trees), and the written goals'
accuracy.

    python scripts/goals_first.py --adapter runs/spec-probe/adapter --env Zones-v0 \\
        --suite zones-v0 --json runs/spec-probe/goals_first.json

The answer here is the searched tree for the goals, not a tree the model writes: the figure says
how far a model that names the goals, and a tree writer that is right for every goal string, get.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

from spec_probe import answers, canonical

from sim.suites import get_suite
from trainers.datasets.search import Search, SearchConfig
from trainers.evaluate import simulate_all, task_scorer
from trainers.experiment import stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--adapter", type=Path, required=True, help="spec_probe.py's adapter")
    ap.add_argument("--model", default="smollm2-135m")
    ap.add_argument("--env", default="Zones-v0")
    ap.add_argument("--suite", default="zones-v0")
    ap.add_argument("--seeds", type=int, default=3, help="evaluation seeds per prompt")
    ap.add_argument("--generations", type=int, default=80)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    from peft import PeftModel

    from minions.generation.backends.hf import load_pretrained

    suite = get_suite(args.suite)
    pairs = suite.test_prompts()
    tok, lm = load_pretrained(args.model)
    lm = PeftModel.from_pretrained(lm, str(args.adapter)).eval()
    written = answers(lm, tok, [p.text for _, p in pairs], "goals")
    named = [canonical(w, args.env) for w in written]
    truth = [str(canonical(t.name, args.env)) for t, _ in pairs]

    specs = sorted({n for n in named if n} | set(truth))
    config = SearchConfig(
        steps=suite.steps,
        seeds=(0, 1, 2, 3),
        initial=800,
        generations=args.generations,
        children=32,
        keep=1,
    )
    started = time.perf_counter()
    result = Search(specs, env=args.env, config=config, specs=True, progress=True).run()
    search_s = time.perf_counter() - started
    library = {
        spec: max(found, key=lambda f: (f.success_rate, f.score)).xml
        for spec, found in result.found.items()
        if found
    }
    seeds = suite.seeds(args.seeds)
    scorer = task_scorer(args.env)
    trees = sorted(library.values())
    sims = dict(zip(trees, simulate_all(trees, seeds, suite.steps, args.env), strict=True))

    def exact(tree: str | None, task: str) -> float | None:
        if tree is None:
            return 0.0
        runs = sims[tree]
        wins = [0.0 if (m := stats.ran(r)) is None else float(scorer(task, m)[0]) for r in runs]
        return sum(wins) / len(wins)

    rows = []
    for (st, prompt), name, true, text in zip(pairs, named, truth, written, strict=True):
        rows.append(
            {
                "task": st.name,
                "kind": st.kind,
                "prompt": prompt.text,
                "wrote": text,
                "goals_right": name == true,
                "exact": exact(library.get(name) if name else None, st.name),
                "exact_true_goals": exact(library.get(true), st.name),
            }
        )
    by_kind: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        by_kind[r["kind"]].append(float(r["exact"] or 0.0))
    overall = stats.bootstrap_mean([r["exact"] for r in rows])  # over prompts, not stratified
    mean, lo, hi = (100 * (v or 0.0) for v in (overall.mean, overall.lo, overall.hi))
    ceiling = stats.mean_over(r["exact_true_goals"] for r in rows)
    goals = sum(r["goals_right"] for r in rows) / len(rows)
    print(f"\nsearch: {len(specs)} goal strings in {search_s:.0f} s")
    print(f"goals right: {100 * goals:.1f}% of {len(rows)} hand-written test prompts")
    print(
        f"exact success, written goals -> searched tree: {mean:.1f}% [{lo:.1f}, {hi:.1f}]; "
        f"with the true goals: {100 * ceiling:.1f}%"
    )
    for kind, values in sorted(by_kind.items()):
        print(f"  {kind}: {100 * sum(values) / len(values):.1f}% ({len(values)} prompts)")
    per_spec = {spec: exact(tree, spec) for spec, tree in library.items()}
    print("searched trees on the evaluation seeds, their own task's exact success:")
    for spec, value in per_spec.items():
        print(f"  {spec}: {100 * (value or 0):.0f}%")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "args": {k: str(v) for k, v in vars(args).items()},
                    "goals_right": goals,
                    "exact": {"mean": overall.mean, "lo": overall.lo, "hi": overall.hi},
                    "exact_true_goals": ceiling,
                    "by_kind": {k: sum(v) / len(v) for k, v in by_kind.items()},
                    "search_seconds": search_s,
                    "library": library,
                    "per_spec": per_spec,
                    "rows": rows,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
