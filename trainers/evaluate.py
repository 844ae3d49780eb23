"""Evaluating a model by the trees it writes: validity, simulator score, the paper's success rule.

* :func:`evaluate_rows` — dev rows (task text + task name): one greedy constrained tree per row
  through the llama.cpp backend (the serving path: the adapter over the shipped Q4_1 base),
  simulated on the given seeds and scored for the row's task.
* :func:`evaluate_paper` — the paper's nine prompts (``minions/data/paper_prompts.json``, three
  tasks × three styles) with 0, 1 and 2 shots: 27 trials, each tree simulated on every seed;
  success is the paper's rule (each of the task's metrics above zero).

Every mean is :func:`trainers.experiment.stats.mean_over`, the experiment tables' rule: a failed
simulation seed (None, or ``{"error": ...}``) counts 0 on every measure, a trial whose seeds all
failed counts 0, and nothing leaves a denominator.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import minions

from .data import Row
from .experiment import stats

MetricsScore = Callable[[str, dict[str, Any]], tuple[bool, float]]


def task_scorer(env: str = "Foraging-v1") -> MetricsScore:
    """``score(task, metrics) -> (exact success, exact score)`` for a task name or composition
    of ``env``."""
    from sim.tasks import get_task

    def score(task: str, metrics: dict[str, Any]) -> tuple[bool, float]:
        t = get_task(task, env=env)
        return bool(t.exact_success(metrics)), float(t.score(metrics))

    return score


def simulate_all(
    trees: Sequence[str | None], seeds: Sequence[int], steps: int, env: str = "Foraging-v1"
) -> list[list[dict[str, Any] | None]]:
    """Every valid tree on every seed in one batch; None for an invalid tree or a failed run."""
    from sim.env import registry

    jobs, owner = [], []
    for i, tree in enumerate(trees):
        if tree is None:
            continue
        for seed in seeds:
            jobs.append((tree, seed))
            owner.append(i)
    out: list[list[dict[str, Any] | None]] = [[] for _ in trees]
    if not jobs:
        return [[None] * len(seeds) for _ in trees]
    spec = registry[env]
    results = spec.env_class().run_many(jobs, {**spec.kwargs, "steps": steps})
    for i, result in zip(owner, results, strict=True):
        out[i].append(result if isinstance(result, dict) else None)
    return [o if o else [None] * len(seeds) for o in out]


def _generator(model: str, backend: str = "llama", env: str = "Foraging-v1", **kw: Any) -> Any:
    """A generator for ``model`` under the grammar of ``env``'s robot."""
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator

    from .datasets.tasks import agent_of

    return TreeGenerator(load_backend(backend, model, **kw), agent=agent_of(env), env=env)


def evaluate_rows(
    model: str,
    rows: Sequence[Row],
    *,
    shots: Sequence[int] = (0,),
    steps: int = 500,
    seeds: Sequence[int] = (0,),
    generator: Any = None,
    progress: bool = True,
    env: str = "Foraging-v1",
) -> dict[str, Any]:
    """Greedy trees for dev rows (tasks of ``env``), simulated; validity, mean score, success
    rate."""
    gen = generator or _generator(model, env=env)
    scorer = task_scorer(env)
    made = []
    started = time.perf_counter()
    for i, row in enumerate(rows):
        g = gen.generate(row.prompt, style=row.style, shots=shots[i % len(shots)])
        made.append(g)
        if progress:
            print(f"dev {i + 1}/{len(rows)}: valid={g.valid} {g.seconds:.1f}s", flush=True)
    gen_seconds = time.perf_counter() - started
    trees = [g.xml if g.valid else None for g in made]
    sims = simulate_all(trees, seeds, steps, env)
    per = []
    for row, g, runs in zip(rows, made, sims, strict=True):
        results = [None if (m := stats.ran(r)) is None else scorer(row.task, m) for r in runs]
        per.append(
            {
                "prompt": row.prompt,
                "task": row.task,
                "valid": g.valid,
                "tree": g.xml,
                "score": stats.mean_over(None if r is None else r[1] for r in results),
                "success": stats.mean_over(None if r is None else r[0] for r in results),
            }
        )
    tokens = sum(g.tokens_generated for g in made)
    return {
        "model": model,
        "n": len(per),
        "validity": stats.mean_over(p["valid"] for p in per),
        "score": stats.mean_over(p["score"] for p in per),
        "success": stats.mean_over(p["success"] for p in per),
        "distinct_trees": len({p["tree"] for p in per if p["valid"]}),
        "generation_seconds": round(gen_seconds, 2),
        "sampling_tokens_per_second": round(tokens / gen_seconds, 2) if gen_seconds else 0.0,
        "rows": per,
    }


def paper_prompts() -> dict[str, Any]:
    path = Path(minions.__file__).parent / "data" / "paper_prompts.json"
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def evaluate_paper(
    model: str,
    *,
    shots: Sequence[int] = (0, 1, 2),
    steps: int = 1000,
    seeds: Sequence[int] = (0, 1, 2),
    backend: str = "llama",
    progress: bool = True,
) -> dict[str, Any]:
    """The paper's nine prompts × ``shots``: validity, success (paper's rule), metrics."""
    gen = _generator(model, backend)
    data = paper_prompts()
    trials = []
    started = time.perf_counter()
    for task, spec in data["tasks"].items():
        for style, prompt in spec["prompts"].items():
            for k in shots:
                g = gen.generate(prompt, style=style, shots=k)
                trials.append({"task": task, "style": style, "shots": k, "gen": g})
                if progress:
                    print(
                        f"{task:8s} {style:9s} {k}-shot valid={g.valid} "
                        f"{g.tokens_generated} tok {g.seconds:.1f}s",
                        flush=True,
                    )
    gen_seconds = time.perf_counter() - started
    trees = [t["gen"].xml if t["gen"].valid else None for t in trials]
    sims = simulate_all(trees, seeds, steps)
    rows = []
    for t, runs in zip(trials, sims, strict=True):
        keys = data["tasks"][t["task"]]["success"]
        rows.append(
            {
                "task": t["task"],
                "style": t["style"],
                "shots": t["shots"],
                "valid": t["gen"].valid,
                "tree": t["gen"].xml,
                "success": stats.seed_share(runs, keys),
                "good_in_storage": stats.seed_share(runs, ["good_parts_in_storage"]),
                "scrap_in_waste": stats.seed_share(runs, ["scrap_parts_in_waste"]),
                "metrics": [{k: m.get(k) for k in keys} if m is not None else None for m in runs],
            }
        )
    n = len(rows)
    tokens = sum(t["gen"].tokens_generated for t in trials)

    def mean(key: str, where: str = "", equals: Any = None) -> float:
        """The mean of ``key`` over the rows whose ``where`` is ``equals`` (or one of a list)."""
        wanted = equals if isinstance(equals, list) else [equals]
        chosen = [r[key] for r in rows if not where or r[where] in wanted]
        return round(stats.mean_over(chosen), 4)

    def asked(key: str, metric: str) -> float:
        tasks = [t for t, spec in data["tasks"].items() if metric in spec["success"]]
        return mean(key, "task", tasks)

    return {
        "model": model,
        "trials": n,
        "seeds": list(seeds),
        "steps": steps,
        "validity": mean("valid"),
        "success": mean("success"),
        "by_task": {task: mean("success", "task", task) for task in data["tasks"]},
        "by_shots": {str(k): mean("success", "shots", k) for k in shots},
        # the share of the trials whose task asks for it (maintain; clean and maintain), the
        # paper's per-task metric; a find trial has no reason to store anything
        "good_in_storage": asked("good_in_storage", "good_parts_in_storage"),
        "scrap_in_waste": asked("scrap_in_waste", "scrap_parts_in_waste"),
        "distinct_trees": len({r["tree"] for r in rows if r["valid"]}),
        "generation_seconds": round(gen_seconds, 2),
        "sampling_tokens_per_second": round(tokens / gen_seconds, 2) if gen_seconds else 0.0,
        "rows": rows,
    }


def format_table(results: Sequence[dict[str, Any]]) -> str:
    """A Markdown table: one line per model, a column per task and per shot count of the
    prompts file (the paper's: its three tasks), then the delivery shares."""
    if not results:
        return ""
    tasks = list(results[0]["by_task"])
    shots = list(results[0]["by_shots"])
    head = (
        "| model | trials | valid | success | "
        + " | ".join(tasks)
        + " | "
        + " | ".join(f"{k}-shot" for k in shots)
        + " | good→storage (asked) | scrap→waste (asked) | distinct trees |"
    )
    lines = [head, "|" + "---|" * (8 + len(tasks) + len(shots))]
    for r in results:
        bt, bs = r["by_task"], r["by_shots"]
        cells = [f"{bt.get(t, 0):.0%}" for t in tasks] + [f"{bs.get(k, 0):.0%}" for k in shots]
        lines.append(
            f"| {r['model']} | {r['trials']} | {r['validity']:.0%} | {r['success']:.1%} | "
            + " | ".join(cells)
            + f" | {r['good_in_storage']:.0%} | {r['scrap_in_waste']:.0%} | {r['distinct_trees']} |"
        )
    return "\n".join(lines)
