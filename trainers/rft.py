"""Rejection-sampling fine-tuning (expert iteration) with the simulator as the reward.

Each iteration ``i`` (files under ``DIR/iter-i/``; a phase whose file exists is not redone, so
``resume=True`` continues a killed run where it stopped):

1. **sample** (``samples.jsonl``) — K trees per training prompt from the current model under the
   grammar (the llama.cpp backend: the adapter over the shipped quantised base, the serving
   path; ``sample_batch`` samples decoded together), temperature sampling, one seed per sample;
2. **simulate** (``scored.jsonl``) — every valid tree on every seed, one batch; the reward is
   the task's score (invalid: 0);
   **search** (``searched.jsonl``, ``search.json``; with ``search_generations``) — the tasks no
   kept row solves on every seed yet (in this iteration's samples or an earlier iteration's
   rows) get a simulator-guided search (:mod:`trainers.datasets.search`) whose first population is
   their sampled trees: the model's near misses, mutated and recombined by the simulator's
   score on ``seeds``; a tree it finds is kept for each of the task's prompts when it succeeds
   on ``min_success`` of ``seeds`` and of four fresh training seeds (``source: search``);
3. **select** (``kept.jsonl``) — per prompt, the best distinct trees whose reward is at least
   ``threshold`` and above that prompt's mean and that succeed on ``min_success`` of the seeds
   (at most ``keep_per_prompt``); with ``simplify`` (adapt's default) each cut down to the
   smallest tree that does as well on the seeds (:mod:`trainers.datasets.simplify`); merged
   with what earlier iterations kept (deduplicated: replay), at most ``max_rows``;
4. **train** (``train.jsonl``, ``model/``) — LoRA SFT on the merged rows (with
   ``trees_per_task``: each task's best few trees, shortest first among equals, paired with
   every prompt of the task, :func:`task_rows`, and with ``row_prompts_per_style`` with more
   prompts than were sampled, :func:`row_prompts`) plus ``replay_rows``
   rows of ``replay`` (a dataset the start model was trained on, so the tasks not sampled keep
   their trees; marked ``replay``), with ``regularize`` their trees shared across sibling
   tasks first (:func:`regularized`): a fresh adapter on the base model each iteration
   (``restart_from_base``, as in ReST-EM), or the current model's adapter trained on
   (``restart_from_base = false``: cheaper, and what a loop started from a trained model wants);
5. **evaluate** (``eval.json``) — greedy trees for the dev prompts: validity, score, success.

**Task-adaptive** (:class:`~trainers.config.AdaptConfig`, ``minions train adapt``): the same
loop given task specs only; the specs may be a benchmark's test tasks, whose hand-written prompts
and evaluation seeds stay out of reach (:func:`~trainers.data.check_not_evaluation`), and the
trained model's ``minions.json`` lists them as ``adapted_tasks``.

``DIR/iterations.json``, ``iterations.md`` and ``iterations.png`` hold the table: per iteration,
mean reward, task success and validity of the samples, distinct trees (to catch collapse),
rows kept, the dev score, and seconds per phase. ``DIR/model`` is the last iteration's model.
"""

from __future__ import annotations

import json
import random
import shutil
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from minions.core.errors import ConfigError

from .config import EvalSettings, GRPOConfig, RFTConfig, SFTConfig, dump_toml
from .data import Row, check_not_evaluation, read_rows, split_dev
from .datasets.io import write_rows
from .evaluate import evaluate_rows

DEV_FRACTION = 0.15
"""Share of the training prompts kept for the dev evaluation (split by prompt text)."""


def training_prompts(cfg: RFTConfig | GRPOConfig) -> list[Row]:
    """Prompts to sample for: ``cfg.prompts``, else ``cfg.data``'s, else ``cfg.prompts_per_style``
    per style for every task (``cfg.tasks``, default every registered Foraging-v1 task), written
    from the templates (:mod:`trainers.datasets.templates`) with seeds of their own, so they are
    not the default dataset recipe's prompts."""
    if cfg.prompts:
        rows = read_rows_loose(cfg.prompts)
    elif cfg.data:
        rows = read_rows(cfg.data)
    else:
        from .datasets import tasks as T
        from .datasets.recipe import task_seed
        from .datasets.templates import STYLES, prompts_for

        names = list(cfg.tasks) or [t.name for t in T.train_tasks(cfg.env)]
        rows = []
        for name in names:
            task = T.get_task(name, cfg.env)
            for style in STYLES:
                seed = task_seed(cfg.seed, f"rft/{task.name}/{style}")
                found = prompts_for(task, style, cfg.prompts_per_style, env=cfg.env, seed=seed)
                for p in found:
                    rows.append(Row(prompt=p, tree=_EMPTY, style=style, task=task.name))
    if cfg.tasks:
        from .datasets import tasks as T

        wanted = {T.get_task(t, cfg.env).name for t in cfg.tasks}
        rows = [r for r in rows if r.task in wanted]
    seen: set[str] = set()
    unique = []
    for r in rows:
        if r.prompt not in seen and r.task:
            seen.add(r.prompt)
            unique.append(r)
    if not unique:
        raise ConfigError("no training prompts (with a task) for the rejection-sampling loop")
    check_not_evaluation(unique, specs=_specs(cfg), env=cfg.env)
    return unique


def _specs(cfg: RFTConfig | GRPOConfig) -> tuple[str, ...]:
    """The task specs a task-adaptive run may train on though a suite holds them out."""
    return tuple(cfg.tasks) if getattr(cfg, "specs_only", False) else ()


def replay_rows(cfg: RFTConfig, iteration: int) -> list[dict[str, Any]]:
    """``cfg.replay_rows`` rows of ``cfg.replay`` (none without one), drawn with a seed of the
    iteration's own, as kept rows (``replay: true``, reward 1) for the iteration's training."""
    if not cfg.replay or cfg.replay_rows == 0:
        return []
    rows = read_rows(cfg.replay)
    check_not_evaluation(rows, env=cfg.env)  # a replay is training data: never a test task's rows
    picked = random.Random(cfg.seed * 7919 + iteration).sample(
        rows, min(cfg.replay_rows, len(rows))
    )
    return [
        {"prompt": r.prompt, "tree": r.tree, "style": r.style, "task": r.task, "reward": 1.0,
         "replay": True}
        for r in picked
    ]  # fmt: skip


_EMPTY = "<BehaviorTree><Sequence/></BehaviorTree>"


def read_rows_loose(path: str) -> list[Row]:
    """Prompt rows: ``prompt`` and ``task`` needed, ``tree`` optional."""
    out = []
    for n, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            item = json.loads(line)
            out.append(
                Row(
                    prompt=" ".join(str(item["prompt"]).split()),
                    tree=item.get("tree") or _EMPTY,
                    style=str(item.get("style") or "layman"),
                    task=str(item["task"]),
                )
            )
        except (ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"prompts {path}: line {n}: {exc}") from None
    return out


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line]


def sample(
    model: str, prompts: Sequence[Row], cfg: RFTConfig, iteration: int, *, progress: bool = False
) -> list[dict[str, Any]]:
    """K constrained samples per prompt (shots drawn from ``cfg.shots``)."""
    from tqdm import tqdm

    from minions.generation.backends import DecodingParams, load_backend
    from minions.generation.backends.llamacpp import LlamaCppBackend
    from minions.generation.generate import TreeGenerator

    backend = load_backend("llama", model)
    from .datasets.tasks import agent_of

    # the prompt format and decoding defaults are the model's; the grammar is the env's robot's
    gen = TreeGenerator(backend, agent=agent_of(cfg.env), env=cfg.env)
    if cfg.sample_batch > 1 and isinstance(backend, LlamaCppBackend):
        gen.backend = backend.batching(max_batch=cfg.sample_batch)  # K samples decoded together
    rng = random.Random(cfg.seed * 1000 + iteration)
    out: list[dict[str, Any]] = []
    valid = 0
    bar = tqdm(total=len(prompts) * cfg.k, desc=f"sample {iteration}", disable=not progress)
    for i, row in enumerate(prompts):
        shots = rng.choice(list(cfg.shots))
        params = DecodingParams(
            temperature=cfg.temperature,
            top_p=cfg.top_p,
            max_tokens=cfg.max_tokens,
            repetition_penalty=gen.params.repetition_penalty,
            seed=cfg.seed * 100_000 + iteration * 10_000 + i * cfg.k,
        )
        made = gen.generate_many([row.prompt] * cfg.k, style=row.style, shots=shots, params=params)
        for j, g in enumerate(made):
            out.append(
                {
                    "prompt": row.prompt,
                    "task": row.task,
                    "style": row.style,
                    "shots": shots,
                    "sample": j,
                    "valid": g.valid,
                    "tree": g.xml if g.valid else None,
                    "tokens": g.tokens_generated,
                    "seconds": g.seconds,
                }
            )
        valid += sum(g.valid for g in made)
        bar.update(len(made))
        bar.set_postfix_str(f"valid {valid}/{len(out)}", refresh=False)
    bar.close()
    return out


def score(samples: list[dict[str, Any]], cfg: RFTConfig | GRPOConfig) -> list[dict[str, Any]]:
    """Every sample's reward (mean task score over ``cfg.seeds``) and success, one batch
    through ``sim.tasks.score_trees`` (an invalid tree scores 0 and is not simulated)."""
    from minions.core.tree import parse_xml, to_xml
    from sim.tasks import score_trees

    trees = [to_xml(parse_xml(s["tree"]), pretty=False) if s["tree"] else None for s in samples]
    results = score_trees(
        trees,
        [s["task"] for s in samples],
        seeds=cfg.seeds,
        steps=cfg.steps,
        workers=1,
        env=cfg.env,
    )
    return [
        {**s, "tree": tree, "reward": r.score, "success": r.success_rate}
        for s, tree, r in zip(samples, trees, results, strict=True)
    ]


def select(scored: list[dict[str, Any]], cfg: RFTConfig) -> list[dict[str, Any]]:
    """Per prompt: distinct trees at or above the threshold and above the prompt's mean."""
    by_prompt: dict[str, list[dict[str, Any]]] = {}
    for s in scored:
        by_prompt.setdefault(s["prompt"], []).append(s)
    kept = []
    for items in by_prompt.values():
        mean = sum(i["reward"] for i in items) / len(items)
        good = sorted(
            (
                i
                for i in items
                if i["tree"]
                and i["reward"] >= cfg.threshold
                and i["reward"] > mean
                and i["success"] >= cfg.min_success
            ),
            key=lambda i: -i["reward"],
        )
        seen: set[str] = set()
        for i in good:
            if i["tree"] in seen:
                continue
            seen.add(i["tree"])
            kept.append(i)
            if len(seen) >= cfg.keep_per_prompt:
                break
    return kept


SEARCH_FRESH_SEEDS = 4
"""Fresh training seeds a searched tree must also succeed on (a tree fitted to ``seeds``)."""
SEARCH_SEEDS_PER_TASK = 16
"""Distinct sampled trees per task, best first, in the search's first population."""


def search_unsolved(
    scored: Sequence[dict[str, Any]],
    solved: set[str],
    prompts: Sequence[Row],
    cfg: RFTConfig,
    iteration: int,
    *,
    donors: Sequence[str] = (),
    cache: Path | None = None,
    progress: bool = False,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Rows for the prompts' tasks outside ``solved`` (see the module doc's **search**) and a
    summary (tasks searched, trees found per task, simulations); none when
    ``cfg.search_generations`` is 0 or every task is solved. ``donors``: trees that solve
    other tasks (the rows kept so far), in the first population too, so their rules can be
    recombined into the unsolved tasks' trees."""
    from minions.core.tree import parse_xml

    from .datasets import tasks as T
    from .datasets.mutate import Mutator
    from .datasets.search import Search, SearchConfig, resolve

    todo = sorted({r.task for r in prompts} - solved)
    if not todo or cfg.search_generations == 0:
        return [], {"tasks": [], "found": {}, "simulations": 0, "seconds": 0.0}
    _, grammar, primitives = resolve(None, None, cfg.env)
    mutator = Mutator(grammar, primitives)
    by_task: dict[str, dict[str, float]] = {}
    for s in scored:
        if s["tree"] and s["task"] in todo:
            best = by_task.setdefault(s["task"], {})
            best[s["tree"]] = max(best.get(s["tree"], 0.0), float(s["reward"]))
    initial: list[str] = []
    for task in todo:
        ranked = sorted(by_task.get(task, {}).items(), key=lambda kv: (-kv[1], len(kv[0]), kv[0]))
        initial += [x for x, _ in ranked if mutator.valid(parse_xml(x))][:SEARCH_SEEDS_PER_TASK]
    initial += [x for x in dict.fromkeys(donors) if mutator.valid(parse_xml(x))]
    fresh = tuple(range(10_000 + 100 * iteration, 10_000 + 100 * iteration + SEARCH_FRESH_SEEDS))
    config = SearchConfig(
        steps=cfg.steps,
        seeds=cfg.seeds,
        select_seeds=(),
        final_seeds=fresh,
        initial=cfg.search_initial,
        generations=cfg.search_generations,
        children=cfg.search_children,
        keep=cfg.keep_per_prompt,
    )
    search = Search(
        todo,
        env=cfg.env,
        config=config,
        seed=cfg.seed * 1000 + iteration,
        cache=cache,
        progress=progress,
        initial_trees=list(dict.fromkeys(initial)),
        specs=True,
    )
    result = search.run()
    rows: list[dict[str, Any]] = []
    found: dict[str, int] = {}
    for task, t in zip(todo, search.tasks, strict=True):
        trees = []
        for f in result.found.get(task, []):
            on_seeds = search.sims.run([f.xml], cfg.seeds)[0] or []  # from the memo
            on_training = T.success_rate(t, on_seeds) if on_seeds else 0.0
            if (
                f.score >= cfg.threshold
                and f.success_rate >= cfg.min_success
                and on_training >= cfg.min_success
                and on_training > 0
            ):
                trees.append(f)
        found[task] = len(trees)
        for row in (r for r in prompts if r.task == task):
            rows += [
                {"prompt": row.prompt, "task": task, "style": row.style, "tree": f.xml,
                 "reward": f.score, "success": f.success_rate, "source": "search"}
                for f in trees
            ]  # fmt: skip
    summary = {
        "tasks": todo,
        "found": found,
        "simulations": result.simulations,
        "seconds": round(result.seconds, 1),
    }
    return rows, summary


def simplify_kept(
    items: Sequence[dict[str, Any]], cfg: RFTConfig, *, progress: bool = True
) -> list[dict[str, Any]]:
    """With ``cfg.simplify``: each kept tree replaced by its simplification on ``cfg.seeds``
    (:func:`trainers.datasets.simplify.simplify`; it succeeds as often, so it still passes
    ``min_success``), with its reward and success there and ``simplified_from`` the tree
    it was cut from; without, ``items`` as they are."""
    if not cfg.simplify or not items:
        return list(items)
    from .datasets.simplify import simplify

    done = simplify(
        [(i["task"], i["tree"]) for i in items],
        env=cfg.env,
        seeds=cfg.seeds,
        steps=cfg.steps,
        tolerance=cfg.simplify_tolerance,
        workers=1,
        progress=progress,
    )
    return [
        {**i, "tree": d.xml, "reward": d.score, "success": d.success_rate,
         "simplified_from": d.original} if d.changed else dict(i)
        for i, d in zip(items, done, strict=True)
    ]  # fmt: skip


def regularized(cfg: RFTConfig, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """With ``cfg.regularize``: ``rows`` with trees shared across sibling tasks
    (:func:`trainers.datasets.regularize.regularize_rows` on ``cfg.seeds``); without, as they
    are."""
    if not cfg.regularize or not rows:
        return rows
    from .datasets.regularize import regularize_rows

    out, _ = regularize_rows(
        rows,
        env=cfg.env,
        seeds=cfg.seeds,
        steps=cfg.steps,
        tolerance=cfg.simplify_tolerance,
        workers=1,
    )
    return out


def merge(
    earlier: list[dict[str, Any]],
    new: list[dict[str, Any]],
    limit: int,
    margin: float = 1.0,
) -> list[dict[str, Any]]:
    """Earlier kept rows plus new ones, deduplicated by (prompt, tree); best first up to limit.

    Per task, only the rows that succeed as often as the task's best row does and whose reward
    is within ``margin`` of that row's are kept (1: every row): once a tree that always succeeds
    is found, the trees that succeeded on half the seeds stop teaching the model their half
    measures."""
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    for r in [*earlier, *new]:
        key = (r["prompt"], r["tree"])
        if key not in rows or r["reward"] > rows[key]["reward"]:
            rows[key] = r
    if margin < 1.0:
        best: dict[str, tuple[float, float]] = {}
        for r in rows.values():
            mine = (float(r.get("success", 0.0)), float(r["reward"]))
            best[r["task"]] = max(best.get(r["task"], mine), mine)
        rows = {
            key: r
            for key, r in rows.items()
            if float(r.get("success", 0.0)) >= best[r["task"]][0]
            and float(r["reward"]) >= best[r["task"]][1] - margin
        }
    return sorted(rows.values(), key=lambda r: -r["reward"])[:limit]


def task_rows(
    kept: Sequence[dict[str, Any]], prompts: Sequence[Row], per_task: int
) -> list[dict[str, Any]]:
    """The training rows of the kept trees, one answer per task: each task's ``per_task``
    best distinct trees (most successful, highest reward, then fewest nodes), each paired with
    every one of the task's ``prompts``. Every prompt of a task then teaches the same tree and
    every task gets as many rows as the next: no task's trees outnumber another's, and no
    prompt's lucky sample decides what its wording means. 0: ``kept`` as it is."""
    if per_task == 0:
        return list(kept)
    from minions.core.tree import parse_xml

    best: dict[str, dict[str, dict[str, Any]]] = {}
    for r in kept:
        mine = best.setdefault(r["task"], {})
        if r["tree"] not in mine or r["reward"] > mine[r["tree"]]["reward"]:
            mine[r["tree"]] = r
    out: list[dict[str, Any]] = []
    for task, trees in best.items():
        ranked = sorted(
            trees.values(),
            key=lambda r: (
                -float(r.get("success", 0.0)),
                -round(float(r["reward"]), 2),
                parse_xml(r["tree"]).size,
                r["tree"],
            ),
        )[:per_task]
        for row in (p for p in prompts if p.task == task):
            out += [{**r, "prompt": row.prompt, "style": row.style, "task": task} for r in ranked]
    return out


def sft_config(cfg: RFTConfig, out: Path, model: str, init_adapter: str = "") -> SFTConfig:
    """One iteration's SFT, field by field: ``cfg``'s LoRA and optimiser settings and its SFT
    fields, training ``model`` into ``out`` from a fresh adapter or from ``init_adapter``'s. Its
    rows come from the loop (no ``data``, no dev split) and its dev evaluation is the loop's own
    (``dev_trees = 0``)."""
    return SFTConfig(
        output_dir=str(out),
        model=model,
        init_adapter=init_adapter,
        prompt_format=cfg.prompt_format,
        shots=cfg.shots,
        seed=cfg.seed,
        env=cfg.env,
        epochs=cfg.epochs,
        max_steps=cfg.max_steps,
        batch_size=cfg.batch_size,
        grad_accum=cfg.grad_accum,
        max_length=cfg.max_length,
        loss_on=cfg.loss_on,
        save_steps=cfg.save_steps,
        save_total_limit=cfg.save_total_limit,
        logging_steps=cfg.logging_steps,
        threads=cfg.threads,
        device=cfg.device,
        lora=cfg.lora,
        optim=cfg.optim,
        dev_fraction=0.0,
        dev=EvalSettings(trees=0),
    )


def _rows(items: Sequence[dict[str, Any]]) -> list[Row]:
    return [
        Row(prompt=i["prompt"], tree=i["tree"], style=i["style"], task=i["task"]) for i in items
    ]


def prompt_split(cfg: RFTConfig | GRPOConfig) -> tuple[list[Row], list[Row]]:
    """The training prompts and (at most ``cfg.dev.trees``) dev prompts, split by text; ``rft``
    and ``grpo`` split alike, so both train on the same prompts."""
    prompts = training_prompts(cfg)
    if cfg.dev.trees == 0:  # no dev evaluation: every prompt is a training prompt
        return prompts, []
    train, dev = split_dev(prompts, DEV_FRACTION if len(prompts) > 6 else 0.0, cfg.seed)
    return train, dev[: cfg.dev.trees]


def row_prompts(cfg: RFTConfig, sampled: Sequence[Row], dev: Sequence[Row]) -> list[Row]:
    """The prompts :func:`task_rows` pairs each task's best trees with: ``sampled`` and, with
    ``cfg.row_prompts_per_style`` above ``cfg.prompts_per_style`` (and prompts written from the
    tasks, not read from a file), that many written per task and style, none of them a dev
    prompt."""
    if cfg.row_prompts_per_style <= cfg.prompts_per_style or cfg.prompts or cfg.data:
        return list(sampled)
    held = {r.prompt for r in dev}
    more = training_prompts(replace(cfg, prompts_per_style=cfg.row_prompts_per_style))
    seen = {r.prompt for r in sampled}
    return [*sampled, *(r for r in more if r.prompt not in seen and r.prompt not in held)]


def prepare_output(cfg: RFTConfig | GRPOConfig, resume: bool) -> Path:
    """``cfg.output_dir``, created, with the run's ``config.toml``; a non-empty one only when
    resuming."""
    if not cfg.output_dir:
        raise ConfigError("an output directory is needed (-o DIR)")
    out = Path(cfg.output_dir)
    if out.exists() and any(out.iterdir()) and not resume:
        raise ConfigError(f"{out} is not empty; pass --resume to continue the run there")
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(dump_toml(cfg))
    return out


def run_rft(cfg: RFTConfig, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """The loop (see the module doc); returns the table written to ``iterations.json``."""
    out = prepare_output(cfg, resume)
    train_prompts, dev = prompt_split(cfg)
    table_path = out / "iterations.json"
    table: dict[str, Any] = (
        json.loads(table_path.read_text()) if resume and table_path.is_file() else {"rows": []}
    )
    done = {r["iteration"] for r in table["rows"]}
    kept_all: list[dict[str, Any]] = []
    current = cfg.model  # sampled from; a trained model starts the loop where its SFT ended
    base = _trainable_base(cfg.model)  # trained from
    if cfg.data:  # seed rows: an SFT before the first sampling
        seed_dir = out / "iter-0" / "model"
        if not (seed_dir / "minions.json").is_file():
            from .sft import train_sft

            train_sft(
                sft_config(cfg, seed_dir, base),
                rows=read_rows(cfg.data),
                dev_rows=[],
                resume=resume,
                evaluate=False,
                progress=progress,
            )
        current = str(seed_dir)

    def dev_eval(model: str) -> dict[str, Any]:
        return evaluate_rows(
            model,
            dev,
            shots=cfg.shots,
            steps=cfg.dev.steps,
            seeds=cfg.dev.seeds,
            progress=progress,
            env=cfg.env,
        )

    if dev and "baselines" not in table:  # the curve starts from the untrained and start models
        starts = [("untrained base", base)] + ([("start", current)] if current != base else [])
        table["baselines"] = []
        for label, model in starts:
            start_ev = dev_eval(model)
            table["baselines"].append(
                {
                    "label": label,
                    "model": model,
                    "dev_score": start_ev["score"],
                    "dev_success": start_ev["success"],
                    "dev_validity": start_ev["validity"],
                }
            )
        _write_table(out, table)
    for it in range(1, cfg.iterations + 1):
        folder = out / f"iter-{it}"
        folder.mkdir(exist_ok=True)
        times: dict[str, float] = {}
        if it in done:
            kept_all = _read_jsonl(folder / "kept.jsonl")
            current = str(folder / "model")
            continue
        t = time.perf_counter()
        if not (folder / "samples.jsonl").is_file():
            made = sample(current, train_prompts, cfg, it, progress=progress)
            # wall time of the phase: a batch's samples each carry the whole batch's seconds
            (folder / "sample.json").write_text(json.dumps({"seconds": time.perf_counter() - t}))
            write_rows(folder / "samples.jsonl", made)
        samples = _read_jsonl(folder / "samples.jsonl")
        times["sample"] = time.perf_counter() - t
        t = time.perf_counter()
        if not (folder / "scored.jsonl").is_file():
            write_rows(folder / "scored.jsonl", score(samples, cfg))
        scored = _read_jsonl(folder / "scored.jsonl")
        times["simulate"] = time.perf_counter() - t
        t = time.perf_counter()
        picked = select(scored, cfg)
        if cfg.search_generations and not (folder / "searched.jsonl").is_file():
            solved = {r["task"] for r in [*kept_all, *picked] if r["success"] >= 1.0}
            kept_trees = [r["tree"] for r in [*kept_all, *picked]]
            found, summary = search_unsolved(
                scored, solved, train_prompts, cfg, it, donors=kept_trees,
                cache=folder / "search-cache.jsonl", progress=progress,
            )  # fmt: skip
            (folder / "search.json").write_text(json.dumps(summary, indent=2) + "\n")
            write_rows(folder / "searched.jsonl", found)
        searched = (
            _read_jsonl(folder / "searched.jsonl") if (folder / "searched.jsonl").is_file() else []
        )
        times["search"] = time.perf_counter() - t
        if not (folder / "kept.jsonl").is_file():
            new = simplify_kept(picked + searched, cfg, progress=progress)
            merged = merge(kept_all, new, cfg.max_rows, cfg.best_margin)
            write_rows(folder / "kept.jsonl", merged)
        kept_all = _read_jsonl(folder / "kept.jsonl")
        t = time.perf_counter()
        model_dir = folder / "model"
        if kept_all and not (folder / "train.jsonl").is_file():
            paired = row_prompts(cfg, train_prompts, dev)
            rows = task_rows(kept_all, paired, cfg.trees_per_task)
            both = regularized(cfg, [*rows, *replay_rows(cfg, it)])
            write_rows(folder / "train.jsonl", both)
        if kept_all and not (model_dir / "minions.json").is_file():
            from .sft import train_sft

            goes_on = not cfg.restart_from_base and current != base
            train_sft(
                sft_config(cfg, model_dir, base, current if goes_on else ""),
                rows=_rows(_read_jsonl(folder / "train.jsonl")),
                dev_rows=[],
                resume=resume,
                evaluate=False,
                progress=progress,
                specs=_specs(cfg),
            )
            _record_specs(model_dir, cfg)
        times["train"] = time.perf_counter() - t
        if kept_all:
            current = str(model_dir)
        t = time.perf_counter()
        ev = dev_eval(current) if dev else None
        if ev is not None:
            (folder / "eval.json").write_text(json.dumps(ev, indent=2))
        times["evaluate"] = time.perf_counter() - t
        n = max(1, len(scored))
        tokens = sum(s["tokens"] for s in samples)
        wall = folder / "sample.json"
        sample_seconds = (
            float(json.loads(wall.read_text())["seconds"]) if wall.is_file() else times["sample"]
        )
        table["rows"].append(
            {
                "iteration": it,
                "model": current,
                "samples": len(scored),
                "validity": round(sum(s["valid"] for s in scored) / n, 4),
                "mean_reward": round(sum(s["reward"] for s in scored) / n, 4),
                "success": round(sum(s["success"] for s in scored) / n, 4),
                "distinct_trees": len({s["tree"] for s in scored if s["tree"]}),
                "kept_new": len(picked),
                "searched_tasks": len(_search_summary(folder).get("tasks", [])),
                "search_solved": len({r["task"] for r in searched}),
                "searched_rows": len(searched),
                "rows": len(kept_all),
                "replay_rows": sum(
                    1 for r in _read_jsonl(folder / "train.jsonl") if r.get("replay")
                )
                if (folder / "train.jsonl").is_file()
                else 0,
                "distinct_per_task": _distinct_per_task(scored),
                "dev_score": ev["score"] if ev else None,
                "dev_success": ev["success"] if ev else None,
                "dev_validity": ev["validity"] if ev else None,
                "sampling_tokens_per_second": round(tokens / sample_seconds, 1)
                if sample_seconds
                else 0.0,
                "seconds": {k: round(v, 1) for k, v in times.items()},
            }
        )
        _write_table(out, table)
    final = Path(current)
    if final != out / "model" and (final / "minions.json").is_file():
        shutil.rmtree(out / "model", ignore_errors=True)
        shutil.copytree(final, out / "model", ignore=shutil.ignore_patterns("checkpoints"))
    return table


def _search_summary(folder: Path) -> dict[str, Any]:
    path = folder / "search.json"
    return dict(json.loads(path.read_text())) if path.is_file() else {}


def _distinct_per_task(scored: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Distinct valid trees sampled per task (1 everywhere: the policy collapsed)."""
    trees: dict[str, set[str]] = {}
    for s in scored:
        if s["tree"]:
            trees.setdefault(s["task"], set()).add(s["tree"])
    return {task: len(found) for task, found in sorted(trees.items())}


def _record_specs(model_dir: Path, cfg: RFTConfig) -> None:
    """Write the specs a task-adaptive run trained on into the model's ``minions.json``
    (``adapted_tasks``), so a benchmark of it can say which test tasks it adapted to."""
    specs = _specs(cfg)
    meta_path = model_dir / "minions.json"
    if not specs or not meta_path.is_file():
        return
    meta = json.loads(meta_path.read_text())
    meta["adapted_tasks"] = sorted({*meta.get("adapted_tasks", []), *specs})
    meta_path.write_text(json.dumps(meta, indent=2))


def _trainable_base(model: str) -> str:
    """The base model a trained model (``default``, a trained directory) was trained from; any
    other model is its own base."""
    from minions.generation.models import resolve_model

    ref = resolve_model(model)
    return str(ref.base_name) if ref.adapter is not None and ref.base_name else model


def _write_table(out: Path, table: dict[str, Any]) -> None:
    (out / "iterations.json").write_text(json.dumps(table, indent=2))
    head = (
        "| iteration | samples | validity | mean reward | success | distinct trees | kept "
        "| searched (solved) | rows | dev score | dev success | sample s | simulate s "
        "| search s | train s | eval s |"
    )
    lines = [head, "|" + "---|" * 16]
    for b in table.get("baselines", []):
        lines.append(
            f"| {b['label']} ({b['model']}) | | | | | | | | | {b['dev_score']:.3f} "
            f"| {b['dev_success']:.0%} | | | | | |"
        )
    for r in table["rows"]:
        s = r["seconds"]
        dev_score = "" if r["dev_score"] is None else f"{r['dev_score']:.3f}"
        dev_success = "" if r["dev_success"] is None else f"{r['dev_success']:.0%}"
        lines.append(
            f"| {r['iteration']} | {r['samples']} | {r['validity']:.0%} | {r['mean_reward']:.3f} "
            f"| {r['success']:.0%} | {r['distinct_trees']} | {r['kept_new']} "
            f"| {r.get('searched_tasks', 0)} ({r.get('search_solved', 0)}) | {r['rows']} "
            f"| {dev_score} | {dev_success} | {s.get('sample', 0)} | {s.get('simulate', 0)} "
            f"| {s.get('search', 0)} | {s.get('train', 0)} | {s.get('evaluate', 0)} |"
        )
    (out / "iterations.md").write_text("\n".join(lines) + "\n")
    _plot(out / "iterations.png", table["rows"], table.get("baselines", []))


def _plot(
    path: Path, rows: Sequence[dict[str, Any]], baselines: Sequence[dict[str, Any]] = ()
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [r["iteration"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=110)
    for key, label in (
        ("mean_reward", "samples: mean reward"),
        ("success", "samples: success"),
        ("validity", "samples: validity"),
        ("dev_score", "dev: score"),
    ):
        ys = [r[key] for r in rows]
        xs = list(its)
        start = [b for b in baselines if b["label"] == "start"]
        if key == "dev_score" and start:  # iteration 0: the model the loop started from
            xs, ys = [0, *xs], [start[0]["dev_score"], *ys]
        if ys and all(y is not None for y in ys):
            ax.plot(xs, ys, marker="o", label=label)
    for b in baselines:
        if b["label"] == "untrained base":
            ax.axhline(b["dev_score"], ls="--", color="grey", label="dev: untrained base")
    ax.set_xlabel("iteration (0: the start model)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
